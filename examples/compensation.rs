//! A network of four transmitters; one stand tilts by 30″; receivers positioned with the
//! old orientation, with the compensated one (paper eq. 15 through the monitor), and
//! with the truth.
//!
//! `cargo run --release --example compensation`
//!
//! The scenario lives in [`run_scenario`], which `tests/compensation_e2e.rs` also runs
//! and checks, so the example shows exactly what the test asserts.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::compensation::{
    Compensator, CompensatorOptions, Monitor, MonitorSettings, Network, ReferenceState, Status,
};
use wmps::frames::{Point, Pose, Rotation, H, I, T};
use wmps::positioning::{PositioningOptions, Sighting};
use wmps::sensors::{
    FanTransmitter, Inclinometer, RotaryLaserTransmitter, TiltReading, TiltSensor, ARCSEC,
};

/// The id of the transmitter whose stand tilts.
pub const MOVED: usize = 1;

/// What the scenario found.
#[derive(Debug, Clone)]
pub struct ScenarioResult {
    /// Status of each transmitter's last update.
    pub status: Vec<Status>,
    /// The tilt change the moved transmitter's monitor saw, rad.
    pub tilt_change: f64,
    /// Its compensated up vector's error against the truth, rad.
    pub up_error: f64,
    /// Rms receiver error (m) with the old orientation of the moved transmitter.
    pub rms_old: f64,
    /// ... with the compensated orientation (and position about the pivot).
    pub rms_compensated: f64,
    /// ... with the true orientation (the scan-angle noise alone).
    pub rms_truth: f64,
    /// Per receiver: (old, compensated, truth) errors, m.
    pub receivers: Vec<(f64, f64, f64)>,
}

/// A receiver's position from its scan angles on every transmitter, by the crate's
/// calculation engine ([`wmps::positioning::locate`]: linear intersection of the swept
/// planes, then maximum likelihood).
pub fn locate(poses: &[Pose<H, T>], tx: &FanTransmitter, angles: &[[f64; 2]]) -> Option<Point<H>> {
    let sightings: Vec<Sighting<'_>> = poses
        .iter()
        .zip(angles)
        .map(|(pose, th)| Sighting {
            transmitter: tx,
            pose: *pose,
            angles: [Some(th[0]), Some(th[1])],
            pose_covariance: None,
        })
        .collect();
    wmps::positioning::locate(&sightings, &PositioningOptions::default())
        .ok()
        .map(|r| r.position)
}

/// Runs the scenario with this seed.
pub fn run_scenario(seed: u64) -> Result<ScenarioResult, Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inc = Inclinometer::default();
    let tx = FanTransmitter::typical();
    let reading_noise = Normal::new(0.0, inc.sigma)?;
    let scan_noise = Normal::new(0.0, tx.sigma)?;
    let deg = std::f64::consts::PI / 180.0;

    // Four transmitters at the corners of a 10 m square, 1.5 m up, each levelled to
    // within a few tenths of a degree, heading towards the middle.
    let corners: [(f64, f64); 4] = [(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)];
    let mut poses = Vec::new();
    let mut r_ti_true = Vec::new();
    let mut r_ti_cal = Vec::new();
    for (k, (x, y)) in corners.iter().enumerate() {
        let heading = (-y).atan2(-x) + 0.3 * k as f64;
        // R_TH: the body in H; R_HT its inverse.
        let r_th: Rotation<T, H> =
            Rotation::from_euler_zyx(0.2 * deg, -0.1 * deg * k as f64, heading);
        let r_ht = r_th.inverse();
        let origin = Vector3::new(*x, *y, 1.5);
        poses.push(Pose::new(r_ht, -(r_ht.matrix() * origin)));
        let truth: Rotation<T, I> = Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 1.0 + k as f64);
        // The calibration's error: ≈ 1″ in roll and pitch, ≈ 30″ in yaw (README of the
        // example datasets).
        let err = Vector3::new(1.0, -1.0, 30.0) * ARCSEC;
        r_ti_true.push(truth);
        r_ti_cal.push(truth.retract(&err));
    }
    // The reading of transmitter k at orientation r_ht, with noise.
    let read = |k: usize,
                r_ht: &Rotation<H, T>,
                rng: &mut ChaCha8Rng|
     -> Result<TiltReading, Box<dyn std::error::Error>> {
        let mut r = inc.predict(&(r_ti_true[k] * *r_ht))?;
        r.alpha += reading_noise.sample(rng);
        r.beta += reading_noise.sample(rng);
        Ok(r)
    };

    // Network calibration: each reference reading is the mean of 100 readings.
    let mut network: Network = Network::new();
    let pivot_depth = 0.25; // the levelling base, 25 cm below the transmitter origin
    for k in 0..4 {
        let mut mean = TiltReading::new(0.0, 0.0);
        for _ in 0..100 {
            let r = read(k, &poses[k].rotation, &mut rng)?;
            mean.alpha += r.alpha / 100.0;
            mean.beta += r.beta / 100.0;
        }
        let origin = poses[k].inverse().translation;
        let reference = ReferenceState {
            rotation: poses[k].rotation,
            reading: mean,
            translation: Some(poses[k].translation),
        };
        let options = CompensatorOptions {
            pivot: Some(Point::from_nalgebra(
                origin - Vector3::new(0.0, 0.0, pivot_depth),
            )),
            reference_sigma: Some(inc.sigma / 10.0),
            ..Default::default()
        };
        let c = Compensator::new(r_ti_cal[k], None, reference, options)?;
        network.insert(
            format!("T{}", k + 1),
            Monitor::new(c, MonitorSettings::default())?,
        );
    }

    // The stand of one transmitter tilts by 30″ about a horizontal hinge through its
    // levelling base: R_TH,new = Q R_TH,old, o ↦ c + Q (o − c).
    let old = poses[MOVED];
    let q = Rotation::<H, H>::from_axis_angle(
        &Vector3::new(40f64.to_radians().cos(), 40f64.to_radians().sin(), 0.0),
        30.0 * ARCSEC,
    );
    let o_old = old.inverse().translation;
    let c = o_old - Vector3::new(0.0, 0.0, pivot_depth);
    let o_new = c + q.matrix() * (o_old - c);
    let r_new = old.rotation * q.inverse();
    let moved = Pose::new(r_new, -(r_new.matrix() * o_new));
    let mut truth = poses.clone();
    truth[MOVED] = moved;

    // Ten seconds of readings at 10 Hz after the move; the monitor filters them.
    let mut last = Vec::new();
    for (k, pose) in truth.iter().enumerate() {
        let id = format!("T{}", k + 1);
        let mut u = None;
        for s in 0..100 {
            let r = read(k, &pose.rotation, &mut rng)?;
            u = Some(network.update(id.as_str(), s as f64 * 0.1, &r)?);
        }
        last.push(u.ok_or("no update")?);
    }
    let mut compensated = poses.clone();
    for (k, u) in last.iter().enumerate() {
        if let (Some(r), Some(t)) = (u.rotation, u.translation) {
            compensated[k] = Pose::new(r, t);
        }
    }
    let up_error = {
        let a = compensated[MOVED].rotation.z_image();
        let b = moved.rotation.z_image();
        a.cross(&b).norm().atan2(a.dot(&b))
    };

    // Receivers inside the square at several heights; scan angles from the truth.
    let receivers = [
        Point::<H>::new(0.0, 0.0, 1.0),
        Point::new(2.0, -1.5, 0.5),
        Point::new(-3.0, 2.0, 2.0),
        Point::new(3.5, 3.0, 1.2),
        Point::new(-1.0, -3.5, 0.8),
        Point::new(1.0, 2.5, 1.8),
    ];
    let mut per = Vec::new();
    for p in &receivers {
        let mut angles = Vec::new();
        for pose in &truth {
            let p_t = pose.transform(p.coords());
            let th = tx.scan_angles(&p_t)?;
            angles.push([
                th[0] + scan_noise.sample(&mut rng),
                th[1] + scan_noise.sample(&mut rng),
            ]);
        }
        let err = |ps: &[Pose<H, T>]| -> Result<f64, Box<dyn std::error::Error>> {
            let x = locate(ps, &tx, &angles).ok_or("degenerate planes")?;
            Ok((x.coords() - p.coords()).norm())
        };
        per.push((err(&poses)?, err(&compensated)?, err(&truth)?));
    }
    let rms = |f: fn(&(f64, f64, f64)) -> f64| {
        (per.iter().map(|e| f(e).powi(2)).sum::<f64>() / per.len() as f64).sqrt()
    };
    Ok(ScenarioResult {
        status: last.iter().map(|u| u.status).collect(),
        tilt_change: last[MOVED].tilt_change.unwrap_or(f64::NAN),
        up_error,
        rms_old: rms(|e| e.0),
        rms_compensated: rms(|e| e.1),
        rms_truth: rms(|e| e.2),
        receivers: per,
    })
}

#[allow(dead_code)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let r = run_scenario(2017)?;
    println!("Four transmitters at the corners of a 10 m square; T{} tilts by 30″ about its levelling base.\n", MOVED + 1);
    for (k, s) in r.status.iter().enumerate() {
        println!("  T{}: {s}", k + 1);
    }
    println!(
        "\n  T{}: tilt change seen {:.2}″, compensated spin axis off the truth by {:.2}″ (heading not observed)",
        MOVED + 1,
        r.tilt_change / ARCSEC,
        r.up_error / ARCSEC
    );
    println!("\n  receiver   error with old R_HT   compensated   truth (noise only)   [µm]");
    for (k, (a, b, c)) in r.receivers.iter().enumerate() {
        println!(
            "  {:>8}   {:>19.1}   {:>11.1}   {:>18.1}",
            k + 1,
            a * 1e6,
            b * 1e6,
            c * 1e6
        );
    }
    println!(
        "  {:>8}   {:>19.1}   {:>11.1}   {:>18.1}",
        "rms",
        r.rms_old * 1e6,
        r.rms_compensated * 1e6,
        r.rms_truth * 1e6
    );
    Ok(())
}
