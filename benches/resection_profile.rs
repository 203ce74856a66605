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
use wmps::calibration::{resect, Observation, ResectionOptions, Target};
use wmps::frames::{Point, Pose, Rotation, H, T};
use wmps::positioning::{locate, PositioningOptions, Sighting};
use wmps::sensors::{FanTransmitter, LighthouseV2, SweepCalibration, SweepModel, ARCSEC};

/// Ten targets at 3–8 m around a slightly tilted transmitter, with small deterministic
/// angle errors (≈ 1″).
fn resection_problem() -> (FanTransmitter, Vec<Target>, Vec<Observation>) {
    resection_problem_of(10)
}

/// `k` targets at 3–8 m around a slightly tilted transmitter, spread in azimuth and
/// height, with deterministic angle errors of a fraction of σ_θ (so that the model
/// test passes and snooping has nothing to do).
fn resection_problem_of(k: usize) -> (FanTransmitter, Vec<Target>, Vec<Observation>) {
    let tx = FanTransmitter::typical();
    let truth: Pose<H, T> = Pose::new(
        Rotation::from_euler_zyx(0.012, -0.02, 1.1),
        Vector3::new(0.2, -0.3, 0.1),
    );
    let targets: Vec<Target> = (0..k)
        .map(|i| {
            let az = i as f64 * 0.63 + 0.1;
            let rho = 3.0 + 0.5 * (i % 11) as f64;
            let z = ((i * 7) % 5) as f64 * 0.5 - 1.0;
            Target {
                id: format!("P{i:02}"),
                position: Point::new(rho * az.cos(), rho * az.sin(), z),
            }
        })
        .collect();
    let obs = targets
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let p = truth.transform(t.position.coords());
            let e = |m: usize| ((k * 2 + m) as f64 * 1.7).sin() * 0.8 * ARCSEC;
            Observation {
                target: k,
                angles: [
                    tx.scan_angle(0, &p).ok().map(|a| a + e(0)),
                    tx.scan_angle(1, &p).ok().map(|a| a + e(1)),
                ],
            }
        })
        .collect();
    (tx, targets, obs)
}

/// Ten targets in the field of view of a calibrated Lighthouse v2 station (gibbous
/// terms included), 1.5–6 m, with deterministic angle errors of a fraction of σ_θ.
fn lighthouse_problem() -> (LighthouseV2, Vec<Target>, Vec<Observation>) {
    let lh = LighthouseV2::new([
        SweepCalibration::new(-0.004, 0.002, 1.1, 0.003),
        SweepCalibration::new(0.005, -0.001, -0.4, -0.002),
    ])
    .unwrap();
    let truth: Pose<H, T> = Pose::new(
        Rotation::from_euler_zyx(0.1, -0.2, 1.1),
        Vector3::new(0.2, -0.3, 0.1),
    );
    let targets: Vec<Target> = (0..10)
        .map(|i| {
            let az = (-55.0 + 12.0 * i as f64).to_radians();
            let el = (((i * 7) % 5) as f64 * 15.0 - 30.0).to_radians();
            let rho = 1.5 + 0.5 * (i % 9) as f64;
            let p_t = Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin()) * rho;
            let p_h = truth.rotation.matrix().transpose() * (p_t - truth.translation);
            Target {
                id: format!("L{i:02}"),
                position: Point::new(p_h.x, p_h.y, p_h.z),
            }
        })
        .collect();
    let obs = targets
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let p = truth.transform(t.position.coords());
            let e = |m: usize| ((k * 2 + m) as f64 * 1.7).sin() * 0.8 * ARCSEC;
            Observation {
                target: k,
                angles: [
                    lh.scan_angle(0, &p)
                        .ok()
                        .map(|a| (a + e(0)).rem_euclid(std::f64::consts::TAU)),
                    lh.scan_angle(1, &p)
                        .ok()
                        .map(|a| (a + e(1)).rem_euclid(std::f64::consts::TAU)),
                ],
            }
        })
        .collect();
    (lh, targets, obs)
}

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
