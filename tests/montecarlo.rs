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
