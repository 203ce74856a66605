//! `wmps demo`, section 8: the tracking scenario of issue 12 (four transmitters whose
//! stands drift, one knocked, one reference receiver moved), shortened to five
//! simulated minutes at the full 50 rev/s so that the demo stays quick; the test
//! suite runs ten minutes and the hour (`tests/tracking_scenario.rs`).

use crate::DemoArgs;
use std::time::Instant;
use wmps::sensors::ARCSEC;
use wmps::sim::scenario::{run_tracking_scenario, TrackingScenario};
use wmps::tracking::plot::plot_scenario;

/// Runs the section.
pub fn run(args: &DemoArgs) -> Result<(), String> {
    let sc = TrackingScenario::issue12_for(300.0);
    outln!(
        "\n8. Tracking the whole pose (issue 12): 4 transmitters, 3 reference receivers each, {} s at {} rev/s, output at 1 Hz",
        sc.duration,
        sc.rate
    );
    outln!("   stands drift 60″/h in tilt and heading, 200 µm/h in position; T2 knocked by 0.1°, T3.R2 moved by 1 mm");
    let t0 = Instant::now();
    let run = run_tracking_scenario(&sc, |_| {}).map_err(|e| format!("demo, tracking: {e}"))?;
    let secs = t0.elapsed().as_secs_f64();
    let s = run.summary();
    outln!(
        "   receiver positioning error, rms over a grid of {} × {} receivers and over the epochs:",
        sc.grid.0,
        sc.grid.1
    );
    for (m, v) in &s.receiver_rms {
        outln!("     {:<16} {:>10.1} µm", m.as_str(), v * 1e6);
    }
    outln!(
        "   fused / true poses: worst epoch {:.3} (t = {} s; target ≤ 1.2) outside {} s after the knock",
        s.worst_ratio.0,
        s.worst_ratio.1,
        sc.settle
    );
    for (j, (h, sh, p, sp)) in s.fused_spread.iter().enumerate() {
        outln!(
            "   {} fused: heading rms {:.2}″ (reported σ {:.2}″, steady state {:.2}″), position rms {:.1} µm (σ {:.1}, steady state {:.1})",
            run.transmitters[j],
            h / ARCSEC,
            sh / ARCSEC,
            run.steady_state[j].0 / ARCSEC,
            p * 1e6,
            sp * 1e6,
            run.steady_state[j].1 * 1e6
        );
    }
    let show = |d: Option<f64>| {
        d.map(|v| format!("{v:.2} s"))
            .unwrap_or_else(|| "not detected".into())
    };
    outln!(
        "   moved reference declared after {}; knock re-initialised after {}; false alarms {} (the options imply {:.1e} in this run)",
        show(s.detection_delay),
        show(s.knock_delay),
        s.false_alarms.len(),
        s.expected_false_alarms
    );
    let csv = args.out.join("tracking.csv");
    let mut bytes = Vec::new();
    run.write_csv(&mut bytes).map_err(|e| e.to_string())?;
    wmps::io::write_file_atomic(&csv, &bytes).map_err(|e| e.to_string())?;
    let plots =
        plot_scenario(&run, &args.out.join("tracking")).map_err(|e| format!("demo, plot: {e}"))?;
    outln!(
        "   {} tracker updates in {:.1} s; written:",
        8.0 * sc.duration * sc.rate,
        secs
    );
    outln!("   {}", csv.display());
    for p in &plots {
        outln!("   {}", p.display());
    }
    Ok(())
}
