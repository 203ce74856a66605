//! Instruction counts of resection and positioning, for callgrind: the same problems as
//! `benches/resection.rs` (10 targets with flat fans, a Lighthouse v2 station, 1,000
//! targets; one receiver from 4 transmitters), solved `N` times with nothing else
//! around them (no timing harness), so that
//!
//! ```text
//! cargo build --release --bench resection_profile
//! valgrind --tool=callgrind target/release/deps/resection_profile-<hash> flat 101
//! valgrind --tool=callgrind target/release/deps/resection_profile-<hash> flat 1
//! ```
//!
//! give the instructions of 100 solves as the difference. Modes `flat`, `lh`, `k1000`,
//! `pos`; also `trial` (a whole Monte Carlo trial of `benches/montecarlo.rs`: 14
//! postures with the mechanical adjustment, the optimal backend and the CRLB, on a
//! prepared rig) and `sim` (its simulation alone); `dump` prints the full reports of
//! `flat`, `lh`, `k1000` and of ten trials (`{:?}`, every number to the last bit), to
//! compare two builds by `diff`. Without arguments (as `cargo bench`
//! runs it) each mode once. Arguments that start with `-` (cargo's `--bench`) are
//! ignored.
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::sync::Arc;
use wmps::calibration::Backend;
use wmps::calibration::{resect, ResectionOptions};
use wmps::positioning::{locate, PositioningOptions};
use wmps::sensors::FanTransmitter;
use wmps::sim::montecarlo::{run_prepared_trial, trial_seed};
use wmps::sim::{RigConfig, RigSetup};

#[path = "common/resection_problems.rs"]
mod problems;
use problems::{lighthouse_problem, positioning_problem, resection_problem, resection_problem_of};

/// Four transmitters at the corners of a 10 m square, one receiver inside.
fn positioning_case(n: usize) -> Result<(), String> {
    let tx = FanTransmitter::typical();
    let sightings = positioning_problem(&tx);
    let opts = PositioningOptions::default();
    for _ in 0..n {
        black_box(locate(black_box(&sightings), &opts)).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Monte Carlo trials (`sim` false) or their simulation alone, seeds as the bench's.
fn trial_case(n: usize, sim_only: bool) -> Result<(), String> {
    let rig = RigConfig::default().with_postures(14).with_mechanical(true);
    let setup = Arc::new(RigSetup::new(&rig).map_err(|e| e.to_string())?);
    let backends = vec![(Backend::Optimal, Backend::Optimal.instance())];
    for k in 0..n {
        let seed = trial_seed(1, 14, true, k);
        if sim_only {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            black_box(setup.simulate(&mut rng)).map_err(|e| e.to_string())?;
        } else {
            let out = run_prepared_trial(&setup, &backends, seed, true);
            if let Some(f) = black_box(out).failure {
                return Err(format!("trial {k}: {f:?}"));
            }
        }
    }
    Ok(())
}

/// The reports of the resection problems and of ten trials, in full (`dump`).
fn dump() -> Result<(), String> {
    let opts = ResectionOptions {
        target_sigma: 25e-6,
        ..ResectionOptions::default()
    };
    let (tx, t, o) = resection_problem();
    println!("flat {:?}", resect(&tx, &t, &o, &opts));
    println!(
        "flat-exact-targets {:?}",
        resect(&tx, &t, &o, &ResectionOptions::default())
    );
    let (tx, t, o) = resection_problem_of(1000);
    println!("k1000 {:?}", resect(&tx, &t, &o, &opts));
    let (tx, t, o) = lighthouse_problem();
    println!("lh {:?}", resect(&tx, &t, &o, &opts));
    let rig = RigConfig::default().with_postures(14).with_mechanical(true);
    let setup = Arc::new(RigSetup::new(&rig).map_err(|e| e.to_string())?);
    let backends = vec![(Backend::Optimal, Backend::Optimal.instance())];
    for k in 0..10 {
        let out = run_prepared_trial(&setup, &backends, trial_seed(1, 14, true, k), true);
        println!("trial {k} {out:?}");
    }
    Ok(())
}

fn run(which: &str, n: usize) -> Result<(), String> {
    let opts = ResectionOptions {
        target_sigma: 25e-6,
        ..ResectionOptions::default()
    };
    let problem = match which {
        "flat" => resection_problem(),
        "k1000" => resection_problem_of(1000),
        "lh" => {
            let (tx, t, o) = lighthouse_problem();
            for _ in 0..n {
                black_box(resect(black_box(&tx), black_box(&t), black_box(&o), &opts))
                    .map_err(|e| e.to_string())?;
            }
            return Ok(());
        }
        "pos" => return positioning_case(n),
        "trial" => return trial_case(n, false),
        "sim" => return trial_case(n, true),
        "dump" => return dump(),
        other => {
            return Err(format!(
                "unknown mode {other:?} (flat, lh, k1000, pos, trial, sim, dump)"
            ))
        }
    };
    let (tx, t, o) = problem;
    for _ in 0..n {
        black_box(resect(black_box(&tx), black_box(&t), black_box(&o), &opts))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let result = match args.as_slice() {
        [] => ["flat", "lh", "k1000", "pos", "trial", "sim"]
            .iter()
            .try_for_each(|m| run(m, 1)),
        [mode] => run(mode, 1),
        [mode, n, ..] => n
            .parse()
            .map_err(|e| format!("count {n:?}: {e}"))
            .and_then(|n| run(mode, n)),
    };
    if let Err(e) = result {
        eprintln!("resection_profile: {e}");
        std::process::exit(1);
    }
}
