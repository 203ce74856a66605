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
//! `pos`; without arguments (as `cargo bench` runs it) each mode once. Arguments that
//! start with `-` (cargo's `--bench`) are ignored.
use std::hint::black_box;
use wmps::calibration::{resect, ResectionOptions};
use wmps::positioning::{locate, PositioningOptions};
use wmps::sensors::FanTransmitter;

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
        other => return Err(format!("unknown mode {other:?} (flat, lh, k1000, pos)")),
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
        [] => ["flat", "lh", "k1000", "pos"]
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
