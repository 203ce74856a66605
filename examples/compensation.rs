//! Two networks of four transmitters, each with a tilt sensor; one stand tilts;
//! receivers positioned with the old orientation, with the compensated one (paper
//! eq. 15 through the monitor), and with the truth.
//!
//! * fan-plane transmitters (wMPS) with inclinometers: one stand tilts by 30″;
//! * Lighthouse v2 base stations (per-sweep OOTX calibration, gibbous terms included)
//!   with the accelerometer inside each station, at its default noise (1e-4 g ≈ 21″ of
//!   tilt per reading): one mount tilts by 5′. A 30″ tilt would stay below the
//!   monitor's stable threshold for this sensor (printed), so the bump is larger, as a
//!   knocked wall mount's is; the reference readings are averaged longer and the live
//!   readings filtered with τ = 30 s to bring the sensor's noise down; the stations
//!   look down 30°, so the compensation takes the no-twist gauge (a hinge tilt).
//!
//! `cargo run --release --example compensation`
//!
//! The scenario lives in [`run_network`] (generic over the sweep model `M` and the tilt
//! sensor `S`); [`run_scenario`] and [`run_lighthouse`] set up the two networks, and
//! `tests/compensation_e2e.rs` runs and checks both, so the example shows exactly what
//! the test asserts.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::TAU;
use wmps::compensation::{
    Compensator, CompensatorOptions, Filter, HeadingGauge, Monitor, MonitorSettings, Network,
    ReferenceState, Status,
};
use wmps::frames::{Point, Pose, Rotation, H, I, T};
use wmps::positioning::{PositioningOptions, Sighting};
use wmps::sensors::{
    Accelerometer, FanTransmitter, Inclinometer, LighthouseV2, SensorReading, SweepCalibration,
    SweepModel, TiltSensorModel, ARCSEC,
};

/// The index of the transmitter whose stand tilts.
pub const MOVED: usize = 1;

/// One network: the transmitters (sweep model `M`), their tilt sensors (`S`), where they
/// stand, the tilt of one stand, how the readings are taken and filtered, and the
/// receivers.
#[derive(Debug, Clone)]
pub struct Setup<M, S> {
    /// What the network is, for the printed heading.
    pub title: String,
    /// The prefix of the transmitter ids (`"T"` gives T1 … T4).
    pub prefix: &'static str,
    /// Each transmitter's sweep model (its own calibration).
    pub models: Vec<M>,
    /// The tilt sensor (the same kind in every transmitter).
    pub sensor: S,
    /// The true poses `H → T` before the move.
    pub poses: Vec<Pose<H, T>>,
    /// The true `R_TI` of each transmitter.
    pub r_ti: Vec<Rotation<T, I>>,
    /// The calibrated `R_TI` the compensators use.
    pub r_ti_cal: Vec<Rotation<T, I>>,
    /// Depth (m) of the pivot below each transmitter origin.
    pub pivot_depth: f64,
    /// The tilt of transmitter [`MOVED`]'s stand, rad.
    pub tilt: f64,
    /// Readings averaged into each reference reading at network calibration.
    pub reference_readings: usize,
    /// The monitor's reading filter.
    pub filter: Filter,
    /// The heading gauge of the compensation (eq. 15's same heading, or no twist).
    pub gauge: HeadingGauge,
    /// Readings (at 10 Hz) after the move before the orientations are taken.
    pub readings_after: usize,
    /// The receivers (true positions).
    pub receivers: Vec<Point<H>>,
}

/// What the scenario found.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct ScenarioResult {
    /// The transmitter ids.
    pub ids: Vec<String>,
    /// Status of each transmitter's last update.
    pub status: Vec<Status>,
    /// The stable threshold of the moved transmitter's monitor, rad.
    pub stable_threshold: f64,
    /// The tilt applied to the moved stand, rad.
    pub tilt: f64,
    /// The heading gauge of the compensation.
    pub gauge: HeadingGauge,
    /// The tilt change the moved transmitter's monitor saw, rad.
    pub tilt_change: f64,
    /// Its compensated up vector's error against the truth, rad.
    pub up_error: f64,
    /// The angle of its whole compensated orientation's error against the truth, rad:
    /// the up vector's and the heading's, which no tilt sensor observes (eq. 15 keeps it
    /// in the chosen gauge).
    pub rotation_error: f64,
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
pub fn locate<M: SweepModel>(
    poses: &[Pose<H, T>],
    models: &[M],
    angles: &[Vec<f64>],
) -> Option<Point<H>> {
    let sightings: Vec<Sighting<'_, Vec<Option<f64>>>> = poses
        .iter()
        .zip(models)
        .zip(angles)
        .map(|((pose, tx), th)| Sighting {
            transmitter: tx as &dyn SweepModel,
            pose: *pose,
            angles: th.iter().map(|a| Some(*a)).collect(),
            pose_covariance: None,
        })
        .collect();
    wmps::positioning::locate(&sightings, &PositioningOptions::default())
        .ok()
        .map(|r| r.position)
}

/// A pose `H → T` from the body's rotation in H (`R_TH`) and its origin in H.
fn pose_of(r_th: Rotation<T, H>, origin: Vector3<f64>) -> Pose<H, T> {
    let r_ht = r_th.inverse();
    Pose::new(r_ht, -(r_ht.matrix() * origin))
}

/// The wMPS network: four fan-plane transmitters at the corners of a 10 m square,
/// 1.5 m up, levelled to a few tenths of a degree; inclinometers; one stand tilts by
/// 30″ about its levelling base 25 cm below; the reference readings are means of 100.
pub fn fan_plane_network() -> Setup<FanTransmitter, Inclinometer> {
    let deg = std::f64::consts::PI / 180.0;
    let corners: [(f64, f64); 4] = [(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)];
    let mut poses = Vec::new();
    let mut r_ti = Vec::new();
    let mut r_ti_cal = Vec::new();
    for (k, (x, y)) in corners.iter().enumerate() {
        let heading = (-y).atan2(-x) + 0.3 * k as f64;
        let r_th = Rotation::from_euler_zyx(0.2 * deg, -0.1 * deg * k as f64, heading);
        poses.push(pose_of(r_th, Vector3::new(*x, *y, 1.5)));
        let truth: Rotation<T, I> = Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 1.0 + k as f64);
        // The calibration's error: ≈ 1″ in roll and pitch, ≈ 30″ in yaw (README of the
        // example datasets).
        r_ti.push(truth);
        r_ti_cal.push(truth.retract(&(Vector3::new(1.0, -1.0, 30.0) * ARCSEC)));
    }
    Setup {
        title: "Four fan-plane transmitters with inclinometers at the corners of a 10 m square"
            .into(),
        prefix: "T",
        models: vec![FanTransmitter::typical(); 4],
        sensor: Inclinometer::default(),
        poses,
        r_ti,
        r_ti_cal,
        pivot_depth: 0.25,
        tilt: 30.0 * ARCSEC,
        reference_readings: 100,
        filter: Filter::default(),
        gauge: HeadingGauge::SameHeading,
        readings_after: 100,
        receivers: vec![
            Point::new(0.0, 0.0, 1.0),
            Point::new(2.0, -1.5, 0.5),
            Point::new(-3.0, 2.0, 2.0),
            Point::new(3.5, 3.0, 1.2),
            Point::new(-1.0, -3.5, 0.8),
            Point::new(1.0, 2.5, 1.8),
        ],
    }
}

/// The Lighthouse network: four v2 base stations in the corners of a 6 m × 6 m room,
/// 2.2–2.6 m up, looking down ≈ 30° towards the middle, each with its own OOTX sweep
/// calibration (tilt, phase and gibbous terms non-zero); the accelerometer inside each
/// station at its default noise, mounted to within a degree of the body axes. One wall
/// mount tilts by 5′ about its pivot 10 cm below the rotor. The reference readings are
/// means of 10 000 (≈ 17 min at 10 Hz, during the network's calibration); the live
/// readings are filtered with a median of 5 and τ = 30 s (three minutes of readings
/// after the bump, 6τ: the step has settled to 0.25 % of itself). The compensation
/// uses the no-twist gauge: the station looks down 30°, so eq. 15's same heading (about
/// the sensor's z, 30° off the vertical) would turn it by ≈ 5″ under this tilt, while
/// a mount tilting about a horizontal hinge does not turn (the no-twist motion).
///
/// # Errors
/// A refused sweep calibration (none: the terms are valid).
pub fn lighthouse_network() -> Result<Setup<LighthouseV2, Accelerometer>, wmps::sensors::SensorError>
{
    let deg = std::f64::consts::PI / 180.0;
    let corners: [(f64, f64, f64); 4] = [
        (-3.0, -3.0, 2.5),
        (3.0, -3.0, 2.2),
        (3.0, 3.0, 2.6),
        (-3.0, 3.0, 2.3),
    ];
    let mut poses = Vec::new();
    let mut r_ti = Vec::new();
    let mut r_ti_cal = Vec::new();
    let mut models = Vec::new();
    for (k, (x, y, z)) in corners.iter().enumerate() {
        let s = 1.0 + 0.25 * k as f64;
        models.push(LighthouseV2::new([
            SweepCalibration::new(-0.004 * s, 0.002 * s, 1.1 + 0.4 * k as f64, 0.003 / s),
            SweepCalibration::new(0.005 / s, -0.001 * s, -0.4 + 0.3 * k as f64, -0.002 * s),
        ])?);
        // x_T forward, pitched down by 28–32°, a little off the middle.
        let heading = (-y).atan2(-x) + 0.05 * (k as f64 - 1.5);
        let pitch = (30.0 + 1.5 * (k as f64 - 1.5)) * deg;
        let r_th = Rotation::from_euler_zyx(0.3 * deg * (k as f64 - 1.0), pitch, heading);
        poses.push(pose_of(r_th, Vector3::new(*x, *y, *z)));
        let truth: Rotation<T, I> =
            Rotation::from_euler_zyx(0.6 * deg, -0.4 * deg * k as f64, 0.8 * deg);
        r_ti.push(truth);
        r_ti_cal.push(truth.retract(&(Vector3::new(1.0, -1.0, 30.0) * ARCSEC)));
    }
    Ok(Setup {
        title: "Four Lighthouse v2 base stations with accelerometers in the corners of a 6 m room"
            .into(),
        prefix: "LH",
        models,
        sensor: Accelerometer::default(),
        poses,
        r_ti,
        r_ti_cal,
        pivot_depth: 0.10,
        tilt: 300.0 * ARCSEC,
        reference_readings: 10_000,
        filter: Filter::MedianLowPass {
            window: 5,
            time_constant: 30.0,
        },
        gauge: HeadingGauge::NoTwist,
        readings_after: 1800,
        receivers: vec![
            Point::new(0.0, 0.0, 1.0),
            Point::new(1.2, -0.9, 0.4),
            Point::new(-1.8, 1.2, 1.4),
            Point::new(2.0, 1.8, 0.8),
            Point::new(-0.6, -2.0, 0.6),
            Point::new(0.6, 1.5, 1.6),
        ],
    })
}

/// Runs the scenario on a network with this seed: network calibration (reference
/// readings), the tilt of stand [`MOVED`] about its pivot, the monitors' updates, and the
/// receivers located with the old, the compensated and the true orientations.
pub fn run_network<M: SweepModel, S: TiltSensorModel + Clone>(
    setup: &Setup<M, S>,
    seed: u64,
) -> Result<ScenarioResult, Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sensor = &setup.sensor;
    let n_tx = setup.poses.len();
    if n_tx <= MOVED
        || setup.models.len() != n_tx
        || setup.r_ti.len() != n_tx
        || setup.r_ti_cal.len() != n_tx
    {
        return Err("setup: poses, models and R_TI must be given for every transmitter".into());
    }
    // 1σ of each reading component (the sensor's independent per-axis noise).
    let cov = sensor.reading_covariance();
    let noise: Vec<Normal<f64>> = (0..cov.nrows())
        .map(|i| Normal::new(0.0, cov[(i, i)].sqrt()))
        .collect::<Result<_, _>>()?;
    let sigma = (0..cov.nrows())
        .map(|i| cov[(i, i)].sqrt())
        .fold(0.0, f64::max);
    // The reading of transmitter k at orientation r_ht, with noise.
    let read = |k: usize,
                r_ht: &Rotation<H, T>,
                rng: &mut ChaCha8Rng|
     -> Result<S::Reading, Box<dyn std::error::Error>> {
        let clean = sensor.predict(&(setup.r_ti[k] * *r_ht))?;
        let v: Vec<f64> = clean
            .components()
            .iter()
            .zip(&noise)
            .map(|(c, n)| c + n.sample(rng))
            .collect();
        Ok(S::Reading::from_components(S::Reading::SENSOR, &v)?)
    };
    let ids: Vec<String> = (1..=n_tx).map(|k| format!("{}{k}", setup.prefix)).collect();

    // Network calibration: each reference reading is the mean of the readings then.
    let mut network: Network<String, S> = Network::new();
    let n_ref = setup.reference_readings.max(1);
    for (k, id) in ids.iter().enumerate() {
        let mut mean = vec![0.0; cov.nrows()];
        for _ in 0..n_ref {
            let r = read(k, &setup.poses[k].rotation, &mut rng)?;
            for (m, c) in mean.iter_mut().zip(r.components()) {
                *m += c / n_ref as f64;
            }
        }
        let origin = setup.poses[k].inverse().translation;
        let reference = ReferenceState {
            rotation: setup.poses[k].rotation,
            reading: S::Reading::from_components(S::Reading::SENSOR, &mean)?,
            translation: Some(setup.poses[k].translation),
        };
        let mut options = CompensatorOptions::with_sensor(sensor.clone());
        options.pivot = Some(Point::from_nalgebra(
            origin - Vector3::new(0.0, 0.0, setup.pivot_depth),
        ));
        options.gauge = setup.gauge;
        options.reference_sigma = Some(sigma / (n_ref as f64).sqrt());
        let c = Compensator::with_sensor(setup.r_ti_cal[k], None, reference, options)?;
        let settings = MonitorSettings {
            filter: setup.filter,
            ..Default::default()
        };
        network.insert(id.clone(), Monitor::new(c, settings)?);
    }
    let stable_threshold = network
        .get(ids[MOVED].as_str())
        .ok_or("no monitor")?
        .thresholds()
        .stable;

    // The stand of one transmitter tilts about a horizontal hinge through its pivot:
    // R_TH,new = Q R_TH,old, o ↦ c + Q (o − c).
    let old = setup.poses[MOVED];
    let q = Rotation::<H, H>::from_axis_angle(
        &Vector3::new(40f64.to_radians().cos(), 40f64.to_radians().sin(), 0.0),
        setup.tilt,
    );
    let o_old = old.inverse().translation;
    let c = o_old - Vector3::new(0.0, 0.0, setup.pivot_depth);
    let o_new = c + q.matrix() * (o_old - c);
    let r_new = old.rotation * q.inverse();
    let moved = Pose::new(r_new, -(r_new.matrix() * o_new));
    let mut truth = setup.poses.clone();
    truth[MOVED] = moved;

    // Readings at 10 Hz after the move; the monitor filters them.
    let mut last = Vec::new();
    for (k, pose) in truth.iter().enumerate() {
        let mut u = None;
        for s in 0..setup.readings_after {
            let r = read(k, &pose.rotation, &mut rng)?;
            u = Some(network.update(ids[k].as_str(), s as f64 * 0.1, &r)?);
        }
        last.push(u.ok_or("no update")?);
    }
    let mut compensated = setup.poses.clone();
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
    let rotation_error = {
        let m = compensated[MOVED].rotation.matrix() * moved.rotation.matrix().transpose();
        let w = Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        ) * 0.5;
        w.norm().atan2((m.trace() - 1.0) * 0.5)
    };

    // Scan angles from the truth, with the transmitters' noise (kept in [0, 2π)).
    let mut per = Vec::new();
    for p in &setup.receivers {
        let mut angles = Vec::new();
        for (pose, tx) in truth.iter().zip(&setup.models) {
            let scan = Normal::new(0.0, tx.scan_angle_sigma())?;
            let th = tx.scan_angles(&pose.transform(p.coords()))?;
            angles.push(
                th.iter()
                    .map(|a| (a + scan.sample(&mut rng)).rem_euclid(TAU))
                    .collect::<Vec<_>>(),
            );
        }
        let err = |ps: &[Pose<H, T>]| -> Result<f64, Box<dyn std::error::Error>> {
            let x = locate(ps, &setup.models, &angles).ok_or("positioning failed")?;
            Ok((x.coords() - p.coords()).norm())
        };
        per.push((err(&setup.poses)?, err(&compensated)?, err(&truth)?));
    }
    let rms = |f: fn(&(f64, f64, f64)) -> f64| {
        (per.iter().map(|e| f(e).powi(2)).sum::<f64>() / per.len() as f64).sqrt()
    };
    Ok(ScenarioResult {
        ids,
        status: last.iter().map(|u| u.status).collect(),
        stable_threshold,
        tilt: setup.tilt,
        gauge: setup.gauge,
        tilt_change: last[MOVED].tilt_change.unwrap_or(f64::NAN),
        up_error,
        rotation_error,
        rms_old: rms(|e| e.0),
        rms_compensated: rms(|e| e.1),
        rms_truth: rms(|e| e.2),
        receivers: per,
    })
}

/// The fan-plane network's scenario ([`fan_plane_network`]) with this seed.
pub fn run_scenario(seed: u64) -> Result<ScenarioResult, Box<dyn std::error::Error>> {
    run_network(&fan_plane_network(), seed)
}

/// The Lighthouse network's scenario ([`lighthouse_network`]) with this seed.
pub fn run_lighthouse(seed: u64) -> Result<ScenarioResult, Box<dyn std::error::Error>> {
    run_network(&lighthouse_network()?, seed)
}

/// Prints one network's figures.
#[allow(dead_code)]
fn print(title: &str, r: &ScenarioResult) {
    let moved = &r.ids[MOVED];
    let gauge = match r.gauge {
        HeadingGauge::SameHeading => "eq. 15, same heading",
        HeadingGauge::NoTwist => "no twist",
        _ => "another gauge",
    };
    println!(
        "{title}; {moved} tilts by {:.0}″ about its pivot (compensation gauge: {gauge}).\n",
        r.tilt / ARCSEC
    );
    for (id, s) in r.ids.iter().zip(&r.status) {
        println!("  {id}: {s}");
    }
    println!(
        "\n  {moved}: stable threshold {:.1}″, tilt change seen {:.2}″; compensated orientation off the truth by {:.2}″ in the spin axis, {:.2}″ in all (the heading is not observed)",
        r.stable_threshold / ARCSEC,
        r.tilt_change / ARCSEC,
        r.up_error / ARCSEC,
        r.rotation_error / ARCSEC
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
}

#[allow(dead_code)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let fan = fan_plane_network();
    print(&fan.title, &run_network(&fan, 2017)?);
    println!();
    let lh = lighthouse_network()?;
    print(&lh.title, &run_network(&lh, 2017)?);
    Ok(())
}
