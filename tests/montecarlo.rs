//! The Monte Carlo study (paper section 5, figure 4), through the public API only.

use wmps::calibration::Backend;
use wmps::sensors::ARCSEC;
use wmps::sim::montecarlo::{run, MonteCarloConfig, MonteCarloTable};

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
}

#[test]
fn bit_identical_whatever_the_thread_count() {
    let cfg = MonteCarloConfig {
        postures: vec![4, 9],
        backends: vec![Backend::Linear, Backend::Optimal],
        trials: 24,
        seed: 77,
        ..MonteCarloConfig::default()
    };
    let one: MonteCarloTable = pool(1).install(|| run(&cfg, &|_, _| {})).unwrap();
    let two: MonteCarloTable = pool(2).install(|| run(&cfg, &|_, _| {})).unwrap();
    assert_eq!(format!("{one:?}"), format!("{two:?}"));
    assert_eq!(one.to_csv(), two.to_csv());
    assert_eq!(one.rows.len(), 2 * 2 * 2);
    for r in &one.rows {
        assert_eq!(r.trials + r.failures, 24);
        for (x, y) in r.std.to_array().iter().zip(
            two.row(r.postures, r.mechanical, r.backend)
                .unwrap()
                .std
                .to_array(),
        ) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }
    // Another seed gives other numbers.
    let other = run(
        &MonteCarloConfig {
            seed: 78,
            ..cfg.clone()
        },
        &|_, _| {},
    )
    .unwrap();
    assert_ne!(other.to_csv(), one.to_csv());
}

#[test]
fn progress_reaches_the_total() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let cfg = MonteCarloConfig {
        postures: vec![5],
        mechanical: vec![true],
        backends: vec![Backend::Optimal],
        trials: 10,
        crlb: false,
        ..MonteCarloConfig::default()
    };
    let max = AtomicUsize::new(0);
    let calls = AtomicUsize::new(0);
    let t = run(&cfg, &|d, total| {
        assert_eq!(total, 10);
        max.fetch_max(d, Ordering::Relaxed);
        calls.fetch_add(1, Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(max.load(Ordering::Relaxed), 10);
    assert_eq!(calls.load(Ordering::Relaxed), 10);
    assert!(t.rows[0].crlb.is_none());
    assert!(t.to_csv().lines().nth(1).unwrap().ends_with(",,,"));
}

#[test]
fn bad_configurations_are_errors() {
    let bad = |c: MonteCarloConfig| run(&c, &|_, _| {}).unwrap_err().to_string();
    assert!(bad(MonteCarloConfig {
        postures: vec![2],
        ..Default::default()
    })
    .contains("postures"));
    assert!(bad(MonteCarloConfig {
        postures: vec![],
        ..Default::default()
    })
    .contains("postures"));
    assert!(bad(MonteCarloConfig {
        backends: vec![],
        ..Default::default()
    })
    .contains("backend"));
    assert!(bad(MonteCarloConfig {
        trials: 1,
        ..Default::default()
    })
    .contains("trials"));
}

/// Optimal's spread matches its predicted σ within 15 % and is not worse than any
/// other backend's (paired: every backend sees the same trials).
#[test]
fn optimal_spread_matches_its_sigma_and_beats_the_others() {
    let trials = 300;
    let cfg = MonteCarloConfig {
        postures: vec![6, 14],
        backends: Backend::ALL.to_vec(),
        trials,
        seed: 2017,
        ..MonteCarloConfig::default()
    };
    let t = run(&cfg, &|_, _| {}).unwrap();
    let names = ["roll", "pitch", "yaw"];
    for r in t.rows.iter().filter(|r| r.backend == Backend::Optimal) {
        assert_eq!(r.failures, 0, "{:?}", r.first_failure);
        let sigma = r.mean_sigma.expect("optimal gives σ").to_array();
        let std = r.std.to_array();
        let crlb = r.crlb.expect("crlb").to_array();
        for k in 0..3 {
            let ratio = std[k] / sigma[k];
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "N = {}, mech = {}: {} spread {:.3}″ vs predicted σ {:.3}″",
                r.postures,
                r.mechanical,
                names[k],
                std[k] / ARCSEC,
                sigma[k] / ARCSEC
            );
            let ratio = std[k] / crlb[k];
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "N = {}, mech = {}: {} spread {:.3}″ vs CRLB {:.3}″",
                r.postures,
                r.mechanical,
                names[k],
                std[k] / ARCSEC,
                crlb[k] / ARCSEC
            );
        }
        // Not worse than any other backend, within the statistical tolerance of a
        // paired comparison (1/√(2M) ≈ 4 % per spread).
        for o in t.rows.iter().filter(|o| {
            o.backend != Backend::Optimal
                && o.postures == r.postures
                && o.mechanical == r.mechanical
        }) {
            if o.trials < trials / 2 {
                continue; // a backend that refuses this case (e.g. needs the adjustment)
            }
            let os = o.std.to_array();
            for k in 0..3 {
                assert!(
                    std[k] <= os[k] * 1.08,
                    "N = {}, mech = {}: optimal {} spread {:.3}″ worse than {}'s {:.3}″",
                    r.postures,
                    r.mechanical,
                    names[k],
                    std[k] / ARCSEC,
                    o.backend,
                    os[k] / ARCSEC
                );
            }
        }
    }
}

/// The paper's findings (section 5): the spreads shrink with N, yaw is the largest,
/// and the mechanical adjustment (weighted, as `optimal` uses it) makes them smaller.
#[test]
fn paper_findings_are_visible() {
    let trials = 400;
    let cfg = MonteCarloConfig {
        postures: vec![4, 8, 14],
        backends: vec![Backend::Optimal],
        trials,
        seed: 1,
        crlb: false,
        ..MonteCarloConfig::default()
    };
    let t = run(&cfg, &|_, _| {}).unwrap();
    let tol = 1.0 + 3.0 / (2.0 * trials as f64).sqrt(); // 3σ of a spread's ratio
    let s = |n, m| t.row(n, m, Backend::Optimal).unwrap().std.to_array();
    for m in [false, true] {
        // Shrink with N.
        for k in 0..3 {
            assert!(s(8, m)[k] < s(4, m)[k], "mech {m}, angle {k}: N 4→8");
            assert!(
                s(14, m)[k] < s(8, m)[k] * tol,
                "mech {m}, angle {k}: N 8→14"
            );
            assert!(s(14, m)[k] < s(4, m)[k], "mech {m}, angle {k}: N 4→14");
        }
        // Yaw largest.
        for n in [4, 8, 14] {
            let v = s(n, m);
            assert!(v[2] > v[0] && v[2] > v[1], "N {n}, mech {m}: {v:?}");
        }
    }
    let f = t.findings(Backend::Optimal).unwrap();
    assert_eq!(f.shrinks_with_n, [true; 3]);
    assert!(f.yaw_largest);
    assert_eq!(f.compared, 3);
    // The mechanical adjustment helps roll and pitch. The two settings are paired (trial
    // k sees the same rig and postures with and without it), so the small gain — a 2″
    // reading beside postures worth ≈ 0.6–1.2″ — shows without a statistical margin.
    for n in [4, 8, 14] {
        for k in 0..2 {
            assert!(s(n, true)[k] < s(n, false)[k], "N {n}, angle {k}");
        }
    }
}

#[test]
fn text_table_has_a_row_per_cell() {
    let cfg = MonteCarloConfig {
        postures: vec![5],
        backends: vec![Backend::Linear, Backend::Optimal],
        trials: 4,
        ..MonteCarloConfig::default()
    };
    let t = run(&cfg, &|_, _| {}).unwrap();
    let text = t.to_text();
    assert_eq!(text.lines().count(), 1 + 4);
    assert!(text.lines().nth(1).unwrap().contains("linear"));
}

// ── a user's backends, through the same path as the built-in ones ──────────────────

use std::sync::Arc;
use wmps::calibration::{
    CalibrationBackend, CalibrationError, CalibrationProblem, CalibrationReport, Optimal,
};
use wmps::frames::{Rotation, I, T};
use wmps::sensors::Inclinometer;
use wmps::sim::montecarlo::{BackendId, NamedBackend};

/// A user's wrapper around `Optimal`, under its own name.
struct Wrapped(Optimal);

impl CalibrationBackend<Inclinometer> for Wrapped {
    fn name(&self) -> &'static str {
        "wrapped-optimal"
    }
    fn solve_from(
        &self,
        problem: &CalibrationProblem<Inclinometer>,
        start: Option<&Rotation<T, I>>,
    ) -> Result<CalibrationReport, CalibrationError> {
        self.0.solve_from(problem, start)
    }
}

/// Davenport's q-method: the backend of examples/custom_backend.rs itself (a user's own).
#[allow(dead_code)]
#[path = "../examples/custom_backend.rs"]
mod custom_backend;
use custom_backend::QMethod;

/// A user's backend runs through Monte Carlo beside the built-in ones: a wrapper of
/// `optimal` gives `optimal`'s rows to the bit (same trials, same path), and a backend of
/// its own (the q-method) predicts its own spread and comes near `optimal`'s.
#[test]
fn user_backends_run_through_monte_carlo() {
    let trials = 300;
    let cfg = MonteCarloConfig {
        postures: vec![6, 14],
        backends: vec![Backend::Optimal],
        trials,
        seed: 2017,
        crlb: false,
        ..MonteCarloConfig::default()
    }
    .with_backend(Arc::new(Wrapped(Optimal::default())))
    .with_backend(Arc::new(QMethod));
    assert_eq!(cfg.trial_backends().len(), 3);
    let t = run(&cfg, &|_, _| {}).unwrap();
    assert_eq!(t.rows.len(), 2 * 2 * 3);
    let names = ["roll", "pitch", "yaw"];
    for r in t.rows.iter().filter(|r| r.backend == Backend::Optimal) {
        let (n, m) = (r.postures, r.mechanical);
        let w = t.row(n, m, BackendId::Custom("wrapped-optimal")).unwrap();
        assert_eq!(w.trials, r.trials);
        assert_eq!(w.failures, 0, "{:?}", w.first_failure);
        for k in 0..3 {
            assert_eq!(w.std.to_array()[k].to_bits(), r.std.to_array()[k].to_bits());
            assert_eq!(
                w.mean.to_array()[k].to_bits(),
                r.mean.to_array()[k].to_bits()
            );
            assert_eq!(
                w.mean_sigma.unwrap().to_array()[k].to_bits(),
                r.mean_sigma.unwrap().to_array()[k].to_bits()
            );
        }
        let q = t.row(n, m, BackendId::Custom("q-method")).unwrap();
        assert_eq!(q.failures, 0, "{:?}", q.first_failure);
        let (qs, qsig) = (
            q.std.to_array(),
            q.mean_sigma.expect("q-method gives σ").to_array(),
        );
        let (os, osig) = (r.std.to_array(), r.mean_sigma.unwrap().to_array());
        for k in 0..3 {
            let what = format!(
                "N = {n}, mech = {m}, {}: q-method spread {:.3}″ σ {:.3}″, optimal spread {:.3}″ σ {:.3}″",
                names[k],
                qs[k] / ARCSEC,
                qsig[k] / ARCSEC,
                os[k] / ARCSEC,
                osig[k] / ARCSEC
            );
            // Its σ is honest (as optimal's, within 15 %: 4 % per spread of 300 trials
            // and the trial-to-trial variation of σ) ...
            assert!((qs[k] / qsig[k] - 1.0).abs() < 0.15, "{what}");
            // ... and, paired on the same trials, both spread and σ agree with
            // optimal's within 10 % (equal weights lose a few % against ML).
            assert!((qs[k] / os[k] - 1.0).abs() < 0.10, "{what}");
            assert!((qsig[k] / osig[k] - 1.0).abs() < 0.10, "{what}");
        }
    }
    // Both labels in the CSV, and a user's backend has findings as a built-in one.
    let csv = t.to_csv();
    assert!(csv.contains(",wrapped-optimal,") && csv.contains(",q-method,"));
    assert!(t.findings(BackendId::Custom("q-method")).is_some());
}

/// A user's backend named like a built-in one (or like another) is refused: the name
/// labels the rows.
#[test]
fn backend_names_are_unique() {
    struct Impostor;
    impl CalibrationBackend<Inclinometer> for Impostor {
        fn name(&self) -> &'static str {
            "optimal"
        }
        fn solve_from(
            &self,
            problem: &CalibrationProblem<Inclinometer>,
            start: Option<&Rotation<T, I>>,
        ) -> Result<CalibrationReport, CalibrationError> {
            Optimal::default().solve_from(problem, start)
        }
    }
    let cfg = MonteCarloConfig::default().with_backend(Arc::new(Impostor));
    let e = run(&cfg, &|_, _| {}).unwrap_err().to_string();
    assert!(e.contains("two backends named \"optimal\""), "{e}");
    // Alone, it runs (no built-in beside it), and so does a built-in given as a
    // NamedBackend.
    let alone = MonteCarloConfig {
        postures: vec![5],
        mechanical: vec![true],
        backends: vec![],
        custom_backends: vec![
            NamedBackend::new(Arc::new(Impostor)),
            Backend::Linear.into(),
        ],
        trials: 3,
        crlb: false,
        ..MonteCarloConfig::default()
    };
    let t = run(&alone, &|_, _| {}).unwrap();
    assert_eq!(t.rows.len(), 2);
    assert_eq!(t.rows[0].backend, BackendId::Custom("optimal"));
    assert!(t.rows[0].backend != Backend::Optimal);
    assert_eq!(t.rows[1].backend, Backend::Linear);
    let none = MonteCarloConfig {
        backends: vec![],
        ..MonteCarloConfig::default()
    };
    assert!(run(&none, &|_, _| {})
        .unwrap_err()
        .to_string()
        .contains("no backend"));
}

/// A backend that refuses every problem.
struct Refuses;

impl wmps::calibration::CalibrationBackend for Refuses {
    fn name(&self) -> &'static str {
        "refuses"
    }
    fn solve_from(
        &self,
        _problem: &wmps::calibration::CalibrationProblem,
        _start: Option<&wmps::frames::Rotation<wmps::frames::T, wmps::frames::I>>,
    ) -> Result<wmps::calibration::CalibrationReport, wmps::calibration::CalibrationError> {
        Err(refusal())
    }
}

fn refusal() -> wmps::calibration::CalibrationError {
    wmps::calibration::CalibrationError::Degenerate(
        wmps::calibration::DegeneracyReason::SingularNormalMatrix { backend: "refuses" },
    )
}

#[test]
fn a_failing_backend_is_counted_with_its_typed_error() {
    use wmps::sim::montecarlo::TrialFailure;
    let cfg = MonteCarloConfig {
        postures: vec![6],
        mechanical: vec![false],
        backends: vec![Backend::Linear],
        trials: 3,
        seed: 5,
        ..MonteCarloConfig::default()
    }
    .with_backend(std::sync::Arc::new(Refuses));
    let table = run(&cfg, &|_, _| {}).unwrap();
    let linear = table.row(6, false, Backend::Linear).unwrap();
    assert_eq!((linear.trials, linear.failures), (3, 0));
    assert!(linear.first_failure.is_none());
    let r = table
        .rows
        .iter()
        .find(|r| r.backend.name() == "refuses")
        .unwrap();
    assert_eq!((r.trials, r.failures), (0, 3));
    let first = r.first_failure.as_ref().unwrap();
    assert_eq!(first.trial, 0);
    assert_eq!(first.failure, TrialFailure::Backend(refusal()));
    assert_eq!(
        first.to_string(),
        "trial 0: calibration: refuses: singular normal matrix"
    );
}
