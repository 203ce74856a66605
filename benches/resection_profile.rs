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
use nalgebra::Vector3;
use std::hint::black_box;
use wmps::calibration::{resect, ResectionOptions};
use wmps::frames::{Pose, Rotation, H, T};
use wmps::positioning::{locate, PositioningOptions, Sighting};
use wmps::sensors::{FanTransmitter, SweepModel, ARCSEC};

#[path = "common/resection_problems.rs"]
mod problems;
use problems::{lighthouse_problem, resection_problem, resection_problem_of};

/// Four transmitters at the corners of a 10 m square, one receiver inside.
fn positioning_case(n: usize) -> Result<(), String> {
    let tx = FanTransmitter::typical();
    let receiver = Vector3::new(3.5, 6.0, 0.7);
    let poses: Vec<Pose<H, T>> = [
        (0.0, 0.0, 0.3),
        (10.0, 0.0, 2.0),
        (10.0, 10.0, -1.5),
        (0.0, 10.0, 4.0),
    ]
    .iter()
    .map(|&(x, y, yaw)| {
        let r: Rotation<H, T> = Rotation::from_euler_zyx(0.01, -0.005, yaw);
        Pose::new(r, -(r.matrix() * Vector3::new(x, y, 0.1)))
    })
    .collect();
    let sightings: Vec<Sighting> = poses
        .iter()
        .enumerate()
        .map(|(j, pose)| {
            let p_t = pose.transform(&receiver);
            let e = |m: usize| ((j * 2 + m) as f64 * 2.3).sin() * ARCSEC;
            Sighting {
                transmitter: &tx,
                pose: *pose,
                angles: [
                    tx.scan_angle(0, &p_t).ok().map(|a| a + e(0)),
                    tx.scan_angle(1, &p_t).ok().map(|a| a + e(1)),
                ],
                pose_covariance: None,
            }
        })
        .collect();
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
