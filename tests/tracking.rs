//! Six-degree-of-freedom tracking (issue 12), through the public API only. Seeded: every
//! figure below is reproducible; the seeds are stated in each test.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use wmps::frames::{Point, Pose, Rotation, H, T};
use wmps::nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use wmps::sensors::{
    Accelerometer, AccelerometerReading, FanTransmitter, Inclinometer, SweepModel, ARCSEC,
};
use wmps::sim::stand::{DriftingStand, Knock, ReferenceMove, StandScenario};
use wmps::stats::chi2_upper_quantile;
use wmps::tracking::*;

/// The stand's drift of issue 12: 60″ in tilt and heading, 200 µm in position, per hour.
fn motion() -> StandMotion {
    StandMotion::from_drift(60.0 * ARCSEC, 60.0 * ARCSEC, 200e-6, 3600.0)
}

/// Reference receivers at 3–8 m around the transmitter (which stands near the origin).
fn references(k: usize) -> Vec<ReferenceReceiver> {
    let all = [
        ("R1", [5.0, 1.0, 0.8]),
        ("R2", [-2.0, 6.0, -0.5]),
        ("R3", [-4.0, -5.0, 1.2]),
        ("R4", [6.5, -3.0, 0.3]),
    ];
    all[..k]
        .iter()
        .map(|(id, p)| ReferenceReceiver::new(*id, Point::new(p[0], p[1], p[2]), Matrix3::zeros()))
        .collect()
}

/// The true pose at t = 0: tilted by a few tenths of a degree, heading 40°, origin at
/// (0.2, −0.1, 0) in H.
fn initial_truth() -> Pose<H, T> {
    let deg = std::f64::consts::PI / 180.0;
    let r_th: Rotation<T, H> = Rotation::from_euler_zyx(0.3 * deg, -0.2 * deg, 40.0 * deg);
    let r_ht = r_th.inverse();
    let o = Vector3::new(0.2, -0.1, 0.0);
    Pose::new(r_ht, -(r_ht.transform(&o)))
}

fn r_ts() -> Rotation<T, wmps::frames::I> {
    let deg = std::f64::consts::PI / 180.0;
    Rotation::from_euler_zyx(0.4 * deg, -0.7 * deg, 12.0 * deg)
}

/// The initial covariance (σ = 1″ per rotation, 10 µm per coordinate) and an initial
/// estimate drawn from it around the truth.
fn initial_estimate(truth: &Pose<H, T>, rng: &mut ChaCha8Rng) -> InitialPose {
    let s_r = ARCSEC;
    let s_t = 10e-6;
    let cov = Matrix6::from_diagonal(&Vector6::new(
        s_r * s_r,
        s_r * s_r,
        s_r * s_r,
        s_t * s_t,
        s_t * s_t,
        s_t * s_t,
    ));
    let z: Vec<f64> = (0..6).map(|_| StandardNormal.sample(&mut *rng)).collect();
    let d = Vector3::new(z[0], z[1], z[2]) * s_r;
    let e = Vector3::new(z[3], z[4], z[5]) * s_t;
    // truth = exp(d) est → est = exp(−d) truth.
    let est = Pose::new(truth.rotation.retract(&(-d)), truth.translation - e);
    InitialPose::new(est, cov, 0.0)
}

struct Run {
    stand: DriftingStand<FanTransmitter, Inclinometer>,
    tracker: Tracker<FanTransmitter, Inclinometer>,
}

fn run_setup(
    k: usize,
    seed: u64,
    edit: impl FnOnce(&mut StandScenario<FanTransmitter, Inclinometer>),
) -> Run {
    let truth = initial_truth();
    let mut sc = StandScenario::new(
        FanTransmitter::typical(),
        Inclinometer::default(),
        r_ts(),
        references(k),
        truth,
        motion(),
        1.0,
    );
    edit(&mut sc);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let tracker = Tracker::new(
        FanTransmitter::typical(),
        Inclinometer::default(),
        TiltCalibration::new(r_ts(), Matrix3::zeros()),
        initial_estimate(&truth, &mut rng),
        references(k),
        motion(),
        TrackerOptions::default(),
    )
    .unwrap();
    let stand = DriftingStand::new(sc, seed).unwrap();
    Run { stand, tracker }
}

fn step(run: &mut Run) -> (TrackedPose, Pose<H, T>) {
    let (epoch, truth) = run.stand.next_epoch().unwrap();
    (run.tracker.update(&epoch).unwrap(), truth)
}

/// The NEES of the pose over 1000 epochs (K = 3 with the tilt sensor, 1 Hz, seed 1):
/// its mean lies in the two-sided 0.1 % band of χ²₆₀₀₀ / 1000; every epoch passes its
/// model test at α = 0.1 % but for at most a few (expected 1).
#[test]
fn nees_over_1000_epochs_is_in_its_chi2_band() {
    let mut run = run_setup(3, 1, |_| {});
    let n = 1000;
    let mut sum = 0.0;
    let mut failed = 0;
    let mut iterations = 0;
    for _ in 0..n {
        let (out, truth) = step(&mut run);
        iterations += out.iterations;
        assert_eq!(out.status, TrackingStatus::Tracking, "t = {}", out.time);
        assert_eq!(out.observability.determined, Determined::AllRedundant);
        assert_eq!(out.model_test.redundancy, 8);
        failed += usize::from(!out.model_test.passed);
        sum += out.nees(&truth);
    }
    let mean = sum / n as f64;
    let lo = chi2_upper_quantile(1.0 - 5e-4, 6.0 * n as f64) / n as f64;
    let hi = chi2_upper_quantile(5e-4, 6.0 * n as f64) / n as f64;
    println!(
        "mean NEES {mean:.3} in [{lo:.3}, {hi:.3}], model tests failed {failed}/{n}, {:.2} iterations per epoch",
        iterations as f64 / n as f64
    );
    assert!(
        mean > lo && mean < hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
    assert!(failed <= 5, "{failed} model tests failed");
}

/// Degradation by the number K of references (tilt sensor always there, 1 Hz, 900 s,
/// seed 7 + K): what each epoch determines, the status, the σ of the unobserved
/// components growing as √(σ₀² + q t), the observed ones bounded, and the estimate
/// within 5σ of the truth at every epoch.
#[test]
fn degradation_by_the_number_of_references() {
    let q = motion();
    let (s0_r, s0_t) = (ARCSEC, 10e-6);
    for k in 0..=3 {
        let mut run = run_setup(k, 7 + k as u64, |_| {});
        let mut early = None;
        let mut last = None;
        for i in 1..=900 {
            let (out, truth) = step(&mut run);
            let expected = [
                Determined::Tilt,
                Determined::TiltAndHeading,
                Determined::All,
                Determined::AllRedundant,
            ][k];
            assert_eq!(out.observability.determined, expected, "K = {k}");
            let status = if k >= 2 {
                TrackingStatus::Tracking
            } else {
                TrackingStatus::Degraded
            };
            assert_eq!(out.status, status, "K = {k}, t = {}", out.time);
            let e = out.stand_error(&truth);
            let c = out.stand_covariance();
            for j in 0..6 {
                let s = c[(j, j)].sqrt();
                assert!(
                    e[j].abs() < 5.0 * s,
                    "K = {k}, t = {}: component {j} error {:e} beyond 5σ = {:e}",
                    out.time,
                    e[j],
                    5.0 * s
                );
            }
            if i == 100 {
                early = Some(out.sigma());
            }
            last = Some(out);
        }
        let (early, last) = (early.unwrap(), last.unwrap());
        let t = last.time;
        let s = last.sigma();
        let free_heading = (s0_r * s0_r + q.heading * t).sqrt();
        let free_position = (s0_t * s0_t + q.position * t).sqrt();
        println!(
            "K = {k}: σ roll {:.3}″ pitch {:.3}″ heading {:.3}″ (free {:.3}″), position {:.2?} µm (free {:.2} µm)",
            s.roll / ARCSEC,
            s.pitch / ARCSEC,
            s.heading / ARCSEC,
            free_heading / ARCSEC,
            (s.position * 1e6).as_slice(),
            free_position * 1e6
        );
        // Tilt: observed in every case, bounded (≤ the sensor's 2″ over √2 per axis
        // once averaged, and not growing).
        assert!(s.roll < 2.0 * ARCSEC && s.pitch < 2.0 * ARCSEC, "K = {k}");
        assert!(
            s.roll < 1.05 * early.roll && s.pitch < 1.05 * early.pitch,
            "K = {k}"
        );
        match k {
            0 => {
                // Heading and position held by the prior: σ = √(σ₀² + q t) (to 1 %).
                assert!(
                    (s.heading / free_heading - 1.0).abs() < 0.01,
                    "K = 0 heading"
                );
                for j in 0..3 {
                    assert!(
                        (s.position[j] / free_position - 1.0).abs() < 0.01,
                        "K = 0 position {j}"
                    );
                }
            }
            1 => {
                // The heading is seen (far below its free growth), the position is held
                // by the prior: its largest σ grows nearly freely.
                assert!(s.heading < 0.2 * free_heading, "K = 1 heading");
                let max = s.position.max();
                assert!(max > 0.8 * free_position, "K = 1 position {max:e}");
                assert!(max > 2.0 * early.position.max(), "K = 1 position grows");
            }
            _ => {
                // All six observed: bounded by the steady state the crate computes
                // (reached from below), which exists for K ≥ 2 only.
                let ss = run
                    .tracker
                    .steady_state(1.0, true)
                    .unwrap()
                    .sigma(run.tracker.pose());
                println!(
                    "K = {k}: steady state heading {:.3}″, position {:.2?} µm",
                    ss.heading / ARCSEC,
                    (ss.position * 1e6).as_slice()
                );
                assert!(s.heading <= 1.01 * ss.heading, "K = {k} heading");
                assert!(
                    s.roll <= 1.01 * ss.roll && s.pitch <= 1.01 * ss.pitch,
                    "K = {k}"
                );
                for j in 0..3 {
                    assert!(
                        s.position[j] <= 1.01 * ss.position[j],
                        "K = {k} position {j}"
                    );
                }
            }
        }
        if k < 2 {
            assert!(matches!(
                run.tracker.steady_state(1.0, true),
                Err(TrackerError::NoSteadyState { .. })
            ));
        }
    }
}

/// The steady-state covariance the crate computes (Riccati) beside the seeded spread
/// of the error over 2000 epochs (K = 3 with tilt, 1 Hz, seed 3; the first 100 epochs
/// left out): each of the six components' rms error within 15 % of its σ.
#[test]
fn steady_state_covariance_matches_the_spread() {
    let mut run = run_setup(3, 3, |_| {});
    let ss = run.tracker.steady_state(1.0, true).unwrap();
    let sigma = ss.sigma(run.tracker.pose());
    let sig = [
        sigma.roll,
        sigma.pitch,
        sigma.heading,
        sigma.position[0],
        sigma.position[1],
        sigma.position[2],
    ];
    let mut sq = [0.0; 6];
    let mut n = 0.0;
    let mut reported = Matrix6::zeros();
    for i in 1..=2000 {
        let (out, truth) = step(&mut run);
        if i > 100 {
            let e = out.stand_error(&truth);
            for j in 0..6 {
                sq[j] += e[j] * e[j];
            }
            n += 1.0;
            reported = out.stand_covariance();
        }
    }
    for j in 0..6 {
        let rms = (sq[j] / n).sqrt();
        let ratio = rms / sig[j];
        println!(
            "component {j}: rms {rms:.3e}, steady-state σ {:.3e}, reported σ {:.3e}, ratio {ratio:.3}",
            sig[j],
            reported[(j, j)].sqrt()
        );
        assert!((ratio - 1.0).abs() < 0.15, "component {j}: ratio {ratio}");
        // The filter's own σ has reached the steady state.
        assert!((reported[(j, j)].sqrt() / sig[j] - 1.0).abs() < 0.05);
    }
    // Without any reference the heading is not observed: no steady state.
    let none = run_setup(0, 3, |_| {});
    assert!(matches!(
        none.tracker.steady_state(1.0, true),
        Err(TrackerError::NoSteadyState { .. })
    ));
}

fn first_declaration(run: &mut Run, epochs: usize) -> Vec<(f64, TrackingStatus)> {
    let mut out = Vec::new();
    for _ in 0..epochs {
        let (p, _) = step(run);
        if !matches!(
            p.status,
            TrackingStatus::Tracking | TrackingStatus::Degraded
        ) {
            out.push((p.time, p.status));
        }
    }
    out
}

/// No false alarm over a simulated hour (K = 3 with tilt, 1 Hz, 3600 epochs, seeds
/// 11 and 12); the stated rate at these settings is ≈ 6e-7 per hour.
#[test]
fn no_false_alarm_in_an_hour() {
    let opts = TrackerOptions::default();
    let rate = opts.false_alarms_per_hour(4, 1.0);
    println!("stated false alarms per hour: {rate:.2e}");
    assert!(rate < 1e-5);
    for seed in [11, 12] {
        let mut run = run_setup(3, seed, |_| {});
        let alarms = first_declaration(&mut run, 3600);
        assert!(alarms.is_empty(), "seed {seed}: {alarms:?}");
    }
}

/// A reference receiver moved by 1 mm (horizontally, across its line of sight) at
/// t = 600 s is declared moved within 10 s at 1 Hz (seed 21), named, excluded, and the
/// tracker goes on with the other two, within its σ.
#[test]
fn a_moved_reference_is_found_named_and_excluded() {
    let dir = Vector3::new(-1.0, 5.0, 0.0).normalize();
    let mut run = run_setup(3, 21, |sc| {
        sc.moved_reference = Some(ReferenceMove {
            id: "R1".into(),
            time: 600.0,
            shift: dir * 1e-3,
        });
    });
    let events = first_declaration(&mut run, 700);
    println!("{events:?}");
    assert_eq!(events.len(), 1, "{events:?}");
    let (t, status) = &events[0];
    assert_eq!(*status, TrackingStatus::ReferenceMoved { id: "R1".into() });
    assert!(*t >= 600.0 && *t < 610.0, "declared at {t}");
    assert_eq!(
        run.tracker.excluded(),
        vec![std::sync::Arc::<str>::from("R1")]
    );
    let (out, truth) = step(&mut run);
    assert_eq!(out.status, TrackingStatus::Tracking);
    assert_eq!(out.observability.references, 2);
    assert_eq!(out.excluded.len(), 1);
    let e = out.stand_error(&truth);
    let c = out.stand_covariance();
    for j in 0..6 {
        assert!(e[j].abs() < 5.0 * c[(j, j)].sqrt(), "component {j}");
    }
}

/// A tilt sensor biased by 20″ is flagged within the persistence (seed 31) and left
/// out; no reference is blamed.
#[test]
fn a_biased_tilt_sensor_is_flagged() {
    let mut run = run_setup(3, 31, |sc| {
        sc.tilt_bias = Vector3::new(20.0 * ARCSEC, 0.0, 0.0)
    });
    let events = first_declaration(&mut run, 60);
    println!("{events:?}");
    assert_eq!(
        events.first().map(|e| &e.1),
        Some(&TrackingStatus::TiltSensorFault)
    );
    assert!(events[0].0 <= 3.0, "flagged at {}", events[0].0);
    assert_eq!(events.len(), 1, "{events:?}");
    assert!(run.tracker.tilt_sensor_excluded());
    let (out, truth) = step(&mut run);
    assert_eq!(out.tilt, TiltUse::Excluded);
    let e = out.stand_error(&truth);
    let c = out.stand_covariance();
    for j in 0..6 {
        assert!(e[j].abs() < 5.0 * c[(j, j)].sqrt(), "component {j}");
    }
}

/// A knock of 0.1° (and 50 µm) at t = 100 s is recovered at once: the epoch says
/// `Reinitialised`, and the estimate is within its σ from then on (seed 41).
#[test]
fn a_knock_is_recovered() {
    let deg = std::f64::consts::PI / 180.0;
    let mut run = run_setup(3, 41, |sc| {
        sc.knock = Some(Knock {
            time: 100.0,
            rotation: Vector3::new(0.06, -0.05, 0.06).normalize() * 0.1 * deg,
            shift: Vector3::new(50e-6, 0.0, -20e-6),
        });
    });
    for i in 1..=200 {
        let (out, truth) = step(&mut run);
        if i == 100 {
            assert_eq!(
                out.status,
                TrackingStatus::Reinitialised,
                "t = {}",
                out.time
            );
        } else {
            assert_eq!(out.status, TrackingStatus::Tracking, "t = {}", out.time);
        }
        let e = out.stand_error(&truth);
        let c = out.stand_covariance();
        for j in 0..6 {
            assert!(
                e[j].abs() < 5.0 * c[(j, j)].sqrt(),
                "t = {}: component {j}",
                out.time
            );
        }
    }
}

/// Bad input: errors that name the item, the tracker left as it was; an empty epoch and
/// an unusable tilt reading are outcomes, not errors.
#[test]
fn bad_epochs_are_errors_that_name_the_item() {
    let mut run = run_setup(3, 51, |_| {});
    let (mut epoch, _) = run.stand.next_epoch().unwrap();
    let before = *run.tracker.pose();
    // A NaN scan angle.
    let mut bad = epoch.clone();
    bad.sweeps[1].angles[1] = Some(f64::NAN);
    let e = run.tracker.update(&bad).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("fan 2") && msg.contains("R2"), "{msg}");
    // An unknown reference.
    let mut bad = epoch.clone();
    bad.sweeps[0].id = "R9".into();
    let e = run.tracker.update(&bad).unwrap_err();
    assert!(
        matches!(&e, TrackerError::UnknownReference { id, .. } if id == "R9"),
        "{e}"
    );
    // Twice the same reference, a wrong number of angles, a non-finite time.
    let mut bad = epoch.clone();
    bad.sweeps[2].id = "R1".into();
    assert!(matches!(
        run.tracker.update(&bad),
        Err(TrackerError::DuplicateReference { .. })
    ));
    let mut bad = epoch.clone();
    bad.sweeps[0].angles.push(None);
    assert!(matches!(
        run.tracker.update(&bad),
        Err(TrackerError::FanCount { got: 3, .. })
    ));
    let mut bad = epoch.clone();
    bad.time = f64::NAN;
    assert!(run.tracker.update(&bad).is_err());
    assert_eq!(*run.tracker.pose(), before);
    // A good epoch, then one earlier.
    run.tracker.update(&epoch).unwrap();
    epoch.time -= 0.5;
    assert!(matches!(
        run.tracker.update(&epoch),
        Err(TrackerError::TimeNotIncreasing { .. })
    ));
    // An empty epoch: the prior alone.
    let out = run.tracker.update(&Epoch::new(2.0, vec![], None)).unwrap();
    assert_eq!(out.status, TrackingStatus::Degraded);
    assert_eq!(out.observability.determined, Determined::Nothing);
    assert_eq!(out.model_test.redundancy, 0);
    // All angles missing: the same.
    let sweeps = vec![Sweep::new("R1", vec![None, None])];
    let out = run.tracker.update(&Epoch::new(3.0, sweeps, None)).unwrap();
    assert_eq!(out.observability.references, 0);
}

/// An accelerometer reading in a shock is a fault of that epoch, not an error.
#[test]
fn an_unusable_tilt_reading_is_a_fault_of_the_epoch() {
    let truth = initial_truth();
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    let mut tracker = Tracker::new(
        tx.clone(),
        Accelerometer::default(),
        TiltCalibration::new(r_ts(), Matrix3::zeros()),
        initial_estimate(&truth, &mut rng),
        references(3),
        motion(),
        TrackerOptions::default(),
    )
    .unwrap();
    let sweeps = references(3)
        .iter()
        .map(|r| {
            let p = truth.transform(r.position.coords());
            Sweep::new(
                r.id.clone(),
                vec![tx.scan_angle(0, &p).ok(), tx.scan_angle(1, &p).ok()],
            )
        })
        .collect();
    let out = tracker
        .update(&Epoch::new(
            1.0,
            sweeps,
            Some(AccelerometerReading::new(0.0, 0.0, 1.3)),
        ))
        .unwrap();
    assert!(
        matches!(out.status, TrackingStatus::TiltReadingFault(_)),
        "{:?}",
        out.status
    );
    assert!(matches!(out.tilt, TiltUse::Unusable(_)));
    assert_eq!(out.status.as_str(), "fault");
    assert!(!out.observability.tilt);
}

/// Settings and setups refused with the item named.
#[test]
fn bad_setups_are_refused() {
    let truth = initial_truth();
    let mk = |refs: Vec<ReferenceReceiver>, motion: StandMotion, options: TrackerOptions| {
        Tracker::new(
            FanTransmitter::typical(),
            Inclinometer::default(),
            TiltCalibration::new(r_ts(), Matrix3::zeros()),
            InitialPose::new(truth, Matrix6::identity() * 1e-10, 0.0),
            refs,
            motion,
            options,
        )
    };
    let mut o = TrackerOptions::default();
    o.persistence = 0;
    assert!(matches!(
        mk(references(3), motion(), o),
        Err(TrackerError::BadOption {
            item: "persistence",
            ..
        })
    ));
    let mut o = TrackerOptions::default();
    o.significance = 1.5;
    assert!(matches!(
        mk(references(3), motion(), o),
        Err(TrackerError::BadOption {
            item: "significance",
            ..
        })
    ));
    assert!(matches!(
        mk(
            references(3),
            StandMotion::new(-1.0, 0.0, 0.0),
            TrackerOptions::default()
        ),
        Err(TrackerError::BadMotion { item: "tilt", .. })
    ));
    let mut refs = references(3);
    refs[2].id = "R1".into();
    assert!(matches!(
        mk(refs, motion(), TrackerOptions::default()),
        Err(TrackerError::DuplicateReference { .. })
    ));
    let mut refs = references(3);
    refs[1].covariance = Matrix3::from_diagonal(&Vector3::new(1e-8, -1e-6, 1e-8));
    let e = mk(refs, motion(), TrackerOptions::default()).unwrap_err();
    assert!(e.to_string().contains("R2"), "{e}");
}

/// Two transmitters tracked at once (a `TrackedNetwork`, seeds 71–75), and a receiver
/// positioned from the tracked poses with their covariance through `locate`: its
/// error's Mahalanobis distance under the reported covariance (pose part included)
/// stays below χ²₃ at 0.1 %, and the pose part is a real share of it.
#[test]
fn a_tracked_network_positions_receivers_with_the_poses_covariance() {
    use wmps::positioning::{locate, PositioningOptions, Sighting};
    let tx = FanTransmitter::typical();
    for seed in 71..76u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let deg = std::f64::consts::PI / 180.0;
        let origins = [Vector3::new(0.2, -0.1, 0.0), Vector3::new(1.5, 2.0, 0.1)];
        let headings = [40.0 * deg, -75.0 * deg];
        let mut net: TrackedNetwork<FanTransmitter> = TrackedNetwork::new();
        let mut stands = Vec::new();
        for (j, (o, h)) in origins.iter().zip(headings).enumerate() {
            let r_th: Rotation<T, H> = Rotation::from_euler_zyx(0.2 * deg, 0.1 * deg, h);
            let r_ht = r_th.inverse();
            let truth = Pose::new(r_ht, -(r_ht.transform(o)));
            let sc = StandScenario::new(
                tx.clone(),
                Inclinometer::default(),
                r_ts(),
                references(3),
                truth,
                motion(),
                1.0,
            );
            stands.push(DriftingStand::new(sc, seed * 10 + j as u64).unwrap());
            let tracker = Tracker::new(
                tx.clone(),
                Inclinometer::default(),
                TiltCalibration::new(r_ts(), Matrix3::zeros()),
                initial_estimate(&truth, &mut rng),
                references(3),
                motion(),
                TrackerOptions::default(),
            )
            .unwrap();
            net.insert(format!("T{}", j + 1), tracker).unwrap();
        }
        assert!(matches!(
            net.insert("T1", net.get("T2").unwrap().clone()),
            Err(TrackerError::DuplicateTransmitter { .. })
        ));
        assert!(matches!(
            net.update("T9", &Epoch::new(1.0, vec![], None)),
            Err(TrackerError::UnknownTransmitter { .. })
        ));
        let mut truths = Vec::new();
        for _ in 0..30 {
            truths.clear();
            for (j, stand) in stands.iter_mut().enumerate() {
                let (epoch, truth) = stand.next_epoch().unwrap();
                let out = net.update(&format!("T{}", j + 1), &epoch).unwrap();
                assert_eq!(out.status, TrackingStatus::Tracking);
                truths.push(truth);
            }
        }
        assert_eq!(net.len(), 2);
        // A receiver at 4–5 m from both.
        let p = Vector3::new(3.0, 3.5, 0.6);
        let sigma = tx.scan_angle_sigma();
        let mut noisy = |a: f64| {
            let z: f64 = StandardNormal.sample(&mut rng);
            (a + sigma * z).rem_euclid(std::f64::consts::TAU)
        };
        let sightings: Vec<Sighting> = truths
            .iter()
            .enumerate()
            .map(|(j, truth)| {
                let pt = truth.transform(&p);
                let angles = [
                    tx.scan_angle(0, &pt).ok().map(&mut noisy),
                    tx.scan_angle(1, &pt).ok().map(&mut noisy),
                ];
                net.sighting(&format!("T{}", j + 1), angles).unwrap()
            })
            .collect();
        let rep = locate(&sightings, &PositioningOptions::default()).unwrap();
        let e = rep.position.coords() - p;
        let d2 = e.dot(&(rep.covariance.try_inverse().unwrap() * e));
        let pose_share = rep.covariance.trace() / rep.covariance_scan.trace();
        println!(
            "seed {seed}: error {:.2?} µm, Mahalanobis² {d2:.2}, covariance / scan part {pose_share:.2}",
            (e * 1e6).as_slice()
        );
        assert!(d2 < chi2_upper_quantile(1e-3, 3.0), "seed {seed}: {d2}");
        assert!(
            pose_share > 1.2,
            "seed {seed}: the poses' covariance is carried"
        );
    }
}

fn step_without_tilt(run: &mut Run) -> (TrackedPose, Pose<H, T>) {
    let (mut epoch, truth) = run.stand.next_epoch().unwrap();
    epoch.tilt = None;
    (run.tracker.update(&epoch).unwrap(), truth)
}

fn within(out: &TrackedPose, truth: &Pose<H, T>, k: f64) -> bool {
    let e = out.stand_error(truth);
    let c = out.stand_covariance();
    (0..6).all(|j| e[j].abs() < k * c[(j, j)].sqrt())
}

/// Three references without the tilt sensor: no redundancy of their own, but the prior
/// names the reference that moves by 1 mm at t = 600 s (its exclusion makes the others
/// agree with the prediction), declared within the persistence and never re-initialised
/// onto; wherever the status is `tracking` the pose is within 5σ (seed 22).
#[test]
fn references_only_name_a_moved_reference_by_the_prior() {
    let dir = Vector3::new(-1.0, 5.0, 0.0).normalize();
    let mut run = run_setup(3, 22, |sc| {
        sc.moved_reference = Some(ReferenceMove {
            id: "R1".into(),
            time: 600.0,
            shift: dir * 1e-3,
        });
    });
    let mut declared = None;
    for _ in 1..=700 {
        let (out, truth) = step_without_tilt(&mut run);
        assert_ne!(
            out.status,
            TrackingStatus::Reinitialised,
            "t = {}",
            out.time
        );
        assert!(
            out.status != TrackingStatus::Tracking || within(&out, &truth, 5.0),
            "t = {}: tracking beyond 5σ",
            out.time
        );
        if out.time < 600.0 {
            assert_eq!(out.status, TrackingStatus::Tracking, "t = {}", out.time);
            assert_eq!(out.observability.determined, Determined::All);
        }
        if let TrackingStatus::ReferenceMoved { id } = &out.status {
            assert!(declared.is_none(), "declared twice");
            assert_eq!(&**id, "R1");
            declared = Some(out.time);
        }
        assert!(within(&out, &truth, 5.0), "t = {}: beyond 5σ", out.time);
    }
    let t = declared.expect("R1 declared moved");
    assert!((600.0..610.0).contains(&t), "declared at {t}");
}

/// Three references without the tilt sensor, the stand knocked by 0.1° at t = 100 s:
/// no exclusion explains the epoch, so it re-initialises there; that epoch had no
/// redundancy (nothing tested the new pose), so every later epoch says `Degraded`, not
/// `Tracking` (seed 42). The pose stays within 5σ.
#[test]
fn an_untested_reinitialisation_is_degraded() {
    let deg = std::f64::consts::PI / 180.0;
    let mut run = run_setup(3, 42, |sc| {
        sc.knock = Some(Knock {
            time: 100.0,
            rotation: Vector3::new(0.06, -0.05, 0.06).normalize() * 0.1 * deg,
            shift: Vector3::new(50e-6, 0.0, -20e-6),
        });
    });
    for i in 1..=200 {
        let (out, truth) = step_without_tilt(&mut run);
        let expected = match i {
            ..=99 => TrackingStatus::Tracking,
            100 => TrackingStatus::Reinitialised,
            _ => TrackingStatus::Degraded,
        };
        assert_eq!(out.status, expected, "t = {}", out.time);
        assert_eq!(out.observability.determined, Determined::All);
        assert!(within(&out, &truth, 5.0), "t = {}: beyond 5σ", out.time);
    }
}
