//! Posture planning for the R_TI calibration (issue 14): the planned design against
//! Monte Carlo and against the paper's random tilts; the convex step's optimality; the
//! refusals.

use wmps::planning::{
    baseline_sigma, exact_sigma, monte_carlo_spread, next_posture, plan, Criterion, PlanRequest,
    PlanningError, Posture, PostureModel,
};
use wmps::sensors::ARCSEC;
use wmps::sim::RigConfig;

const DEG: f64 = std::f64::consts::PI / 180.0;
/// The default rig's stand reaches 2°.
const MAX_TILT: f64 = 2.0 * DEG;

fn model() -> PostureModel {
    PostureModel::from_rig(&RigConfig::default()).unwrap()
}

#[test]
fn planned_yaw_sigma_agrees_with_monte_carlo() {
    let rig = RigConfig::default();
    let m = model();
    for n in [6, 14] {
        let p = plan(&m, &PlanRequest::new(MAX_TILT, n)).unwrap();
        let predicted = exact_sigma(&rig, &p.postures, false).unwrap();
        // 1000 trials: the spread is known to 1/√2000 ≈ 2.2 % (1σ)
        let spread = monte_carlo_spread(&rig, &p.postures, false, 1000, 2017).unwrap();
        let ratio = spread.yaw / predicted.yaw;
        println!(
            "N = {n}: yaw predicted {:.2}″ (proxy {:.2}″), Monte Carlo {:.2}″, ratio {ratio:.3}",
            predicted.yaw / ARCSEC,
            p.proxy_sigma.yaw / ARCSEC,
            spread.yaw / ARCSEC
        );
        assert!((ratio - 1.0).abs() < 0.10, "N = {n}: ratio {ratio}");
        // the proxy leaves out the common errors: it can only be optimistic
        assert!(p.proxy_sigma.yaw <= predicted.yaw * 1.001);
    }
}

#[test]
fn planned_yaw_beats_the_papers_random_tilts() {
    let rig = RigConfig::default();
    let m = model();
    for n in [6, 14] {
        let p = plan(&m, &PlanRequest::new(MAX_TILT, n)).unwrap();
        let planned = exact_sigma(&rig, &p.postures, false).unwrap();
        let base = baseline_sigma(&rig, n, MAX_TILT, false, 1, 8).unwrap();
        // postures the baseline needs for the planned yaw σ
        let mut equal = None;
        for k in n..=(6 * n) {
            if baseline_sigma(&rig, k, MAX_TILT, false, 1, 8).unwrap().yaw <= planned.yaw {
                equal = Some(k);
                break;
            }
        }
        println!(
            "N = {n}: planned yaw {:.2}″, baseline {:.2}″; the baseline needs {:?} postures",
            planned.yaw / ARCSEC,
            base.yaw / ARCSEC,
            equal
        );
        assert!(planned.yaw < base.yaw, "N = {n}");
        let saved = equal.map_or(5 * n, |k| k - n);
        assert!(saved >= 1, "N = {n}: no posture saved");
    }
}

#[test]
fn the_convex_design_is_optimal_and_the_gap_small() {
    let m = model();
    for criterion in [Criterion::Yaw, Criterion::A, Criterion::D] {
        for n in [4, 6, 14] {
            let req = PlanRequest {
                criterion,
                ..PlanRequest::new(MAX_TILT, n)
            };
            let p = plan(&m, &req).unwrap();
            let sum: f64 = p.weights.iter().sum();
            println!(
                "{} N = {n}: gap {:.4} (rounding {:.4}), kkt {:.2e}, {} exchanges, {} iterations",
                criterion.name(),
                p.gap,
                p.rounding_gap,
                p.kkt_violation,
                p.exchanges,
                p.iterations
            );
            assert!((sum - 1.0).abs() < 1e-9, "weights sum {sum}");
            assert!(p.weights.iter().all(|&w| w >= 0.0));
            assert_eq!(p.weights.len(), p.candidates.len());
            assert_eq!(p.postures.len(), n);
            assert!(p
                .postures
                .iter()
                .all(|q| q.tilt <= MAX_TILT * (1.0 + 1e-12)));
            // equivalence theorem: max_c g_c ≤ Σ w g at the optimum (solver tolerance)
            assert!(p.kkt_violation < 1e-3, "kkt {}", p.kkt_violation);
            assert!(p.gap >= -1e-6, "gap {}", p.gap);
            assert!(p.gap <= p.rounding_gap + 1e-12);
            assert!(p.gap < 0.05, "{} N = {n}: gap {}", criterion.name(), p.gap);
        }
    }
}

#[test]
fn sequential_mode_picks_the_best_next_posture() {
    let m = model();
    let req = PlanRequest {
        measured: vec![Posture::new(MAX_TILT, 0.0), Posture::new(MAX_TILT, 1.6)],
        ..PlanRequest::new(MAX_TILT, 3)
    };
    let (next, sigma) = next_posture(&m, &req).unwrap();
    // the yaw information grows with sin² t: the next posture is at the largest tilt
    assert!((next.tilt - MAX_TILT).abs() < 1e-12, "{next:?}");
    // and no candidate does better (the exact one-point search)
    for c in req.candidate_set() {
        let mut f =
            m.information(&req.measured[0]).unwrap() + m.information(&req.measured[1]).unwrap();
        f += m.information(&c).unwrap();
        let j = m.r_ti.euler_zyx().jacobian_left().unwrap();
        if let Some(inv) = f.try_inverse() {
            let v = (j * inv * j.transpose())[(2, 2)];
            assert!(v.sqrt() >= sigma.yaw * (1.0 - 1e-9), "{c:?}");
        }
    }
    // with nothing measured and no adjustment, one posture cannot determine R_TI
    let none = PlanRequest::new(MAX_TILT, 3);
    assert!(matches!(
        next_posture(&m, &none),
        Err(PlanningError::Undetermined(_))
    ));
}

#[test]
fn invalid_input_is_refused_by_name() {
    let m = model();
    for t in [0.0, -DEG, 90.0 * DEG, 100.0 * DEG] {
        assert!(matches!(
            plan(&m, &PlanRequest::new(t, 6)),
            Err(PlanningError::BadMaxTilt(_))
        ));
    }
    assert!(matches!(
        plan(&m, &PlanRequest::new(f64::NAN, 6)),
        Err(PlanningError::NotFinite("max tilt"))
    ));
    for n in [0, 1, 2] {
        assert!(matches!(
            plan(&m, &PlanRequest::new(MAX_TILT, n)),
            Err(PlanningError::BadPostureCount(_))
        ));
    }
    let nan = PlanRequest {
        candidates: vec![Posture::new(f64::NAN, 0.0)],
        ..PlanRequest::new(MAX_TILT, 6)
    };
    assert!(matches!(
        plan(&m, &nan),
        Err(PlanningError::NotFinite("candidate"))
    ));
    let high = PlanRequest {
        candidates: vec![Posture::new(3.0 * DEG, 0.0)],
        ..PlanRequest::new(MAX_TILT, 6)
    };
    assert!(matches!(
        plan(&m, &high),
        Err(PlanningError::BadCandidates(_))
    ));
    // one candidate only: R_TI undetermined, refused (not a wrong answer)
    let line = PlanRequest {
        candidates: vec![Posture::new(MAX_TILT, 0.0)],
        ..PlanRequest::new(MAX_TILT, 6)
    };
    assert!(matches!(
        plan(&m, &line),
        Err(PlanningError::Undetermined(_))
    ));
    assert!("q".parse::<Criterion>().is_err());
    assert_eq!("yaw".parse::<Criterion>().unwrap(), Criterion::Yaw);
}

/// The baseline's yaw σ curve (exact, rms over 16 seeded draws of the paper's tilts).
fn baseline_yaw(rig: &RigConfig, k: usize) -> f64 {
    baseline_sigma(rig, k, MAX_TILT, false, 1, 16).unwrap().yaw
}

/// The number of postures the baseline needs for the yaw σ `target`, interpolated
/// between the two integer N around it on the log-log curve (σ ∝ N^(−1/2) locally).
fn baseline_equivalent(rig: &RigConfig, from: usize, target: f64) -> f64 {
    let mut prev = (from as f64, baseline_yaw(rig, from));
    assert!(
        prev.1 > target,
        "the baseline at N = {from} already reaches it"
    );
    for k in (from + 1)..=(8 * from) {
        let s = baseline_yaw(rig, k);
        if s <= target {
            let (l0, l1) = (prev.1.ln(), s.ln());
            let f = (l0 - target.ln()) / (l0 - l1);
            return (prev.0.ln() + f * ((k as f64).ln() - prev.0.ln())).exp();
        }
        prev = (k as f64, s);
    }
    panic!(
        "the baseline does not reach {target} within {} postures",
        8 * from
    );
}

/// The README's figures for N = 4..14 (max tilt 2°, no mechanical adjustment, seeded):
/// the planned design's exact yaw σ and its Monte Carlo spread over 1000 trials (the
/// spread's relative standard error 1/√2000 ≈ 2.2 %, so the 10 % band is 4.5 standard
/// errors), the baseline's exact yaw σ, and the postures the baseline needs for the
/// planned yaw σ (interpolated). `cargo test --release --test planning figures -- --nocapture`.
#[test]
fn figures_for_4_to_14_postures() {
    let rig = RigConfig::default();
    let m = model();
    println!("| N | planned yaw σ (exact) | planned yaw σ (MC, 1000) | baseline yaw σ (exact) | baseline N for the planned σ | postures saved |");
    for n in 4..=14 {
        let p = plan(&m, &PlanRequest::new(MAX_TILT, n)).unwrap();
        let predicted = exact_sigma(&rig, &p.postures, false).unwrap();
        let spread = monte_carlo_spread(&rig, &p.postures, false, 1000, 4000 + n as u64).unwrap();
        let base = baseline_yaw(&rig, n);
        let equiv = baseline_equivalent(&rig, n, predicted.yaw);
        println!(
            "| {n} | {:.2}″ | {:.2}″ | {:.2}″ | {:.1} | {:.1} |",
            predicted.yaw / ARCSEC,
            spread.yaw / ARCSEC,
            base / ARCSEC,
            equiv,
            equiv - n as f64
        );
        let ratio = spread.yaw / predicted.yaw;
        assert!(
            (ratio - 1.0).abs() < 0.10,
            "N = {n}: MC / predicted {ratio}"
        );
        assert!(predicted.yaw < base, "N = {n}");
        assert!(equiv - n as f64 >= 1.0, "N = {n}: {equiv}");
    }
}
