//! The resection problems of `benches/resection.rs` and `benches/resection_profile.rs`
//! (one copy: the criterion times and the callgrind counts are of the same problems).
//! Included by both with `#[path]`.

use nalgebra::Vector3;
use wmps::calibration::{Observation, Target};
use wmps::frames::{Point, Pose, Rotation, H, T};
use wmps::positioning::Sighting;
use wmps::sensors::{FanTransmitter, LighthouseV2, SweepCalibration, SweepModel, ARCSEC};

/// Ten targets at 3–8 m around a slightly tilted transmitter, with small deterministic
/// angle errors (≈ 1″).
pub fn resection_problem() -> (FanTransmitter, Vec<Target>, Vec<Observation>) {
    resection_problem_of(10)
}

/// `k` targets at 3–8 m around a slightly tilted transmitter, spread in azimuth and
/// height, with deterministic angle errors of a fraction of σ_θ (so that the model
/// test passes and snooping has nothing to do).
pub fn resection_problem_of(k: usize) -> (FanTransmitter, Vec<Target>, Vec<Observation>) {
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
pub fn lighthouse_problem() -> (LighthouseV2, Vec<Target>, Vec<Observation>) {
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

/// Four transmitters at the corners of a 10 m square, one receiver inside: its
/// sightings, with deterministic angle errors of about 1″.
pub fn positioning_problem(tx: &FanTransmitter) -> Vec<Sighting<'_>> {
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
    poses
        .iter()
        .enumerate()
        .map(|(j, pose)| {
            let p_t = pose.transform(&receiver);
            let e = |m: usize| ((j * 2 + m) as f64 * 2.3).sin() * ARCSEC;
            Sighting {
                transmitter: tx,
                pose: *pose,
                angles: [
                    tx.scan_angle(0, &p_t).ok().map(|a| a + e(0)),
                    tx.scan_angle(1, &p_t).ok().map(|a| a + e(1)),
                ],
                pose_covariance: None,
            }
        })
        .collect()
}
