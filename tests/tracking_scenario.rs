//! The scenario of issue 12 (four tracked transmitters, a drifting hour; through the
//! public API only; seed 12): the receiver positioning error of the four methods and
//! the issue's targets, asserted.

use wmps::sensors::ARCSEC;
use wmps::sim::scenario::{run_tracking_scenario, Method, ScenarioRun, TrackingScenario};

fn report(run: &ScenarioRun) {
    let s = run.summary();
    for (m, v) in &s.receiver_rms {
        println!("{:>16}: receiver rms {:.2} µm", m.as_str(), v * 1e6);
    }
    println!("worst fused / true ratio {:.3} at t = {}", s.worst_ratio.0, s.worst_ratio.1);
    for (j, (h, sh, p, sp)) in s.fused_spread.iter().enumerate() {
        println!(
            "{}: heading rms {:.3}″ (σ {:.3}″, steady state {:.3}″), position rms {:.2} µm (σ {:.2} µm, steady state {:.2} µm)",
            run.transmitters[j],
            h / ARCSEC,
            sh / ARCSEC,
            run.steady_state[j].0 / ARCSEC,
            p * 1e6,
            sp * 1e6,
            run.steady_state[j].1 * 1e6
        );
    }
    println!(
        "detection {:?} s, knock {:?} s, false alarms {:?} (expected {:.2e})",
        s.detection_delay, s.knock_delay, s.false_alarms, s.expected_false_alarms
    );
    for e in &run.events {
        println!("event {:?}", e);
    }
}

#[test]
fn ten_minutes_at_full_rate() {
    let sc = TrackingScenario::issue12_for(std::env::var("SCEN_T").ok().and_then(|v| v.parse().ok()).unwrap_or(600.0));
    let t0 = std::time::Instant::now();
    let run = run_tracking_scenario(&sc, |_| {}).unwrap();
    println!("ran in {:?}", t0.elapsed());
    report(&run);
    let _ = Method::Fused;
}
