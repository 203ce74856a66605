//! The `parallel` feature changes how the Monte Carlo runs, not what it finds: each trial
//! is seeded by its own index and the trials are folded in order, so the table is the
//! same to the bit with rayon and without. This test compares a seeded table with the
//! figures committed in `tests/data/montecarlo-seed-77.txt`; CI runs it in both builds
//! (`cargo test --release --test features` and the same with `--no-default-features`).
//! After an intended change of the Monte Carlo's figures, rewrite the file with
//! `WMPS_BLESS=1 cargo test --release --test features` and run both builds again.

use std::path::Path;
use wmps::calibration::Backend;
use wmps::sim::montecarlo::{run, MonteCarloConfig};

const FIGURES: &str = "tests/data/montecarlo-seed-77.txt";

#[test]
fn montecarlo_figures_do_not_depend_on_the_parallel_feature() {
    let cfg = MonteCarloConfig {
        postures: vec![4, 9],
        backends: vec![Backend::Linear, Backend::Optimal],
        trials: 24,
        seed: 77,
        ..MonteCarloConfig::default()
    };
    let table = run(&cfg, &|_, _| {}).unwrap();
    assert_eq!(table.rows.len(), 2 * 2 * 2);
    assert!(table.rows.iter().all(|r| r.trials == 24));
    // Debug of f64 is the shortest text that reads back to the same bits.
    let got = format!("{table:#?}\n");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(FIGURES);
    if std::env::var_os("WMPS_BLESS").is_some() {
        std::fs::write(&path, &got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap();
    assert!(
        got == want,
        "the Monte Carlo table (parallel = {}) differs from {FIGURES}:\n{got}",
        cfg!(feature = "parallel")
    );
}
