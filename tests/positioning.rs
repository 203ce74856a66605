//! Receiver positioning through the public API only, on a small seeded simulation.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::{PI, TAU};
use wmps::frames::{Pose, Rotation, H, T};
use wmps::positioning::{locate, PositioningError, PositioningOptions, Sighting};
use wmps::sensors::{FanTransmitter, SensorError, SweepModel, ARCSEC};
use wmps::Termination;

const SIGMA_THETA: f64 = 2.6 / 3.0 * ARCSEC;

/// Four transmitters near the corners of a 10 m square, any heading, tilts within ±2°.
fn network(rng: &mut ChaCha8Rng) -> Vec<Pose<H, T>> {
    let deg = PI / 180.0;
    [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
        .iter()
        .map(|&(x, y)| {
            let r: Rotation<H, T> = Rotation::from_euler_zyx(
                (rng.random::<f64>() - 0.5) * 4.0 * deg,
                (rng.random::<f64>() - 0.5) * 4.0 * deg,
                rng.random::<f64>() * TAU,
            );
            let centre = Vector3::new(
                x + rng.random::<f64>() - 0.5,
                y + rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            );
            Pose::new(r, -(r.matrix() * centre))
        })
        .collect()
}

fn receiver(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        2.0 + 6.0 * rng.random::<f64>(),
        2.0 + 6.0 * rng.random::<f64>(),
        (rng.random::<f64>() - 0.5) * 2.0,
    )
}

fn sightings<'a>(
    tx: &'a FanTransmitter,
    poses: &[Pose<H, T>],
    p: &Vector3<f64>,
    mut noise: Option<&mut ChaCha8Rng>,
) -> Vec<Sighting<'a>> {
    let nd = Normal::new(0.0, SIGMA_THETA).unwrap();
    poses
        .iter()
        .map(|pose| {
            let p_t = pose.transform(p);
            let mut angles = [tx.scan_angle(0, &p_t).ok(), tx.scan_angle(1, &p_t).ok()];
            if let Some(rng) = noise.as_deref_mut() {
                for a in angles.iter_mut().flatten() {
                    *a = (*a + nd.sample(rng)).rem_euclid(TAU);
                }
            }
            Sighting {
                transmitter: tx,
                pose: *pose,
                angles,
                pose_covariance: None,
            }
        })
        .collect()
}

#[test]
fn noise_free_recovery_is_exact() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..200 {
        let poses = network(&mut rng);
        let p = receiver(&mut rng);
        let s = sightings(&tx, &poses, &p, None);
        let rep = locate(&s, &PositioningOptions::default()).unwrap();
        assert!((rep.position.coords() - p).norm() < 1e-9);
        assert!(rep.termination.converged(), "{}", rep.termination);
        assert!(rep.rms_residual < 1e-11);
        assert_eq!(rep.residuals.len(), 8);
        // Two transmitters are enough.
        let rep2 = locate(&s[1..3], &PositioningOptions::default()).unwrap();
        assert!((rep2.position.coords() - p).norm() < 1e-9);
    }
}

#[test]
fn forward_model_round_trip() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let poses = network(&mut rng);
    let p = receiver(&mut rng);
    let s = sightings(&tx, &poses, &p, Some(&mut rng));
    let rep = locate(&s, &PositioningOptions::default()).unwrap();
    for r in &rep.residuals {
        let pose = &poses[r.transmitter];
        let p_t = pose.transform(rep.position.coords());
        let model = tx.scan_angle(r.fan, &p_t).unwrap();
        let obs = s[r.transmitter].angles[r.fan].unwrap();
        let d = (obs - model + PI).rem_euclid(TAU) - PI;
        assert!((d - r.angle).abs() < 1e-12, "{d} vs {}", r.angle);
        let plane = tx.local_plane(r.fan, obs).unwrap().unwrap();
        assert!((plane.residual(&p_t) - r.distance).abs() < 1e-12);
    }
    // The linear intersection is close, the refinement closer to the maximum of the
    // likelihood: its residuals are smaller in the weighted sense.
    assert!((rep.linear.coords() - rep.position.coords()).norm() < 1e-3);
    assert!(rep.condition >= 1.0 && rep.condition < 100.0);
}

#[test]
fn nees_is_chi_square_with_three_dof() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 500;
    let mut sum = 0.0;
    for _ in 0..n {
        let poses = network(&mut rng);
        let p = receiver(&mut rng);
        let s = sightings(&tx, &poses, &p, Some(&mut rng));
        let rep = locate(&s, &PositioningOptions::default()).unwrap();
        let e = rep.position.coords() - p;
        sum += e.dot(&(rep.covariance.try_inverse().unwrap() * e));
    }
    let mean = sum / n as f64;
    let band = 3.0 * (6.0 / n as f64).sqrt();
    assert!(
        (mean - 3.0).abs() < band,
        "mean NEES {mean} outside 3 ± {band}"
    );
}

#[test]
fn iteration_limit_is_reported() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let poses = network(&mut rng);
    let p = receiver(&mut rng);
    let s = sightings(&tx, &poses, &p, Some(&mut rng));
    let o = PositioningOptions {
        max_iterations: 1,
        step_tolerance: 1e-300,
        ..PositioningOptions::default()
    };
    let rep = locate(&s, &o).unwrap();
    assert_eq!(rep.termination, Termination::MaxIterations { limit: 1 });
    assert_eq!(rep.iterations, 1);
    // An explicit σ scales the covariance.
    let o2 = PositioningOptions {
        scan_angle_sigma: Some(2.0 * tx.scan_angle_sigma()),
        ..PositioningOptions::default()
    };
    let a = locate(&s, &PositioningOptions::default()).unwrap();
    let b = locate(&s, &o2).unwrap();
    assert!((b.covariance[(0, 0)] / a.covariance[(0, 0)] - 4.0).abs() < 1e-6);
}

// ---- errors -------------------------------------------------------------------------

fn case(seed: u64) -> (FanTransmitter, Vec<Pose<H, T>>, Vector3<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = network(&mut rng);
    let p = receiver(&mut rng);
    (FanTransmitter::typical(), poses, p)
}

#[test]
fn too_few_transmitters_and_planes() {
    let (tx, poses, p) = case(10);
    let s = sightings(&tx, &poses, &p, None);
    let e = locate(&s[..1], &PositioningOptions::default()).unwrap_err();
    assert_eq!(
        e,
        PositioningError::TooFewTransmitters { needed: 2, got: 1 }
    );
    let mut s2 = s[..2].to_vec();
    s2[0].angles[1] = None;
    s2[1].angles[1] = None;
    let e = locate(&s2, &PositioningOptions::default()).unwrap_err();
    assert_eq!(e, PositioningError::TooFewPlanes { needed: 3, got: 2 });
    // A sighting with no angle does not count.
    let mut s3 = s[..2].to_vec();
    s3[1].angles = [None, None];
    assert!(matches!(
        locate(&s3, &PositioningOptions::default()).unwrap_err(),
        PositioningError::TooFewTransmitters { got: 1, .. }
    ));
}

#[test]
fn parallel_planes_are_refused() {
    let (tx, poses, p) = case(11);
    let s = sightings(&tx, &poses, &p, None);
    // The same transmitter twice: four planes, only two distinct.
    let e = locate(&[s[0], s[0]], &PositioningOptions::default()).unwrap_err();
    match e {
        PositioningError::NearParallelPlanes {
            condition,
            threshold,
        } => assert!(condition > threshold),
        other => panic!("{other:?}"),
    }
    assert!(e_string(&[s[0], s[0]]).contains("nearly parallel"));
}

fn e_string(s: &[Sighting<'_>]) -> String {
    locate(s, &PositioningOptions::default())
        .unwrap_err()
        .to_string()
}

#[test]
fn non_finite_and_out_of_range_input() {
    let (tx, poses, p) = case(12);
    let mut s = sightings(&tx, &poses, &p, None);
    s[2].angles[0] = Some(f64::NAN);
    assert!(matches!(
        locate(&s, &PositioningOptions::default()).unwrap_err(),
        PositioningError::NonFinite { item } if item.contains("transmitter 2")
    ));
    let mut s = sightings(&tx, &poses, &p, None);
    s[1].pose.translation.x = f64::INFINITY;
    assert!(matches!(
        locate(&s, &PositioningOptions::default()).unwrap_err(),
        PositioningError::NonFinite { item } if item.contains("pose of transmitter 1")
    ));
    for bad in [-0.1, TAU, 10.0] {
        let mut s = sightings(&tx, &poses, &p, None);
        s[3].angles[1] = Some(bad);
        assert!(matches!(
            locate(&s, &PositioningOptions::default()).unwrap_err(),
            PositioningError::AngleOutOfRange {
                transmitter: 3,
                fan: 1,
                ..
            }
        ));
    }
}

#[test]
fn unreachable_receiver_is_a_sensor_error() {
    let tx = FanTransmitter::typical();
    // The receiver is 3 m almost straight above transmitter 0 (elevation 84°, beyond
    // the 60° its fans reach); transmitter 0 nevertheless reports an angle (a stray
    // pulse), with so large a σ that the others pull the solution to the truth.
    let mut blind = FanTransmitter::typical();
    blind.sigma = 1.0;
    let q = Vector3::new(0.3, 0.0, 3.0);
    let at = |x: f64, y: f64| -> Pose<H, T> {
        Pose::new(Rotation::identity(), Vector3::new(-x, -y, 0.0))
    };
    let mut s = sightings(&tx, &[at(6.0, 0.0), at(0.0, 6.0), at(-6.0, 0.0)], &q, None);
    s.insert(
        0,
        Sighting {
            transmitter: &blind,
            pose: at(0.0, 0.0),
            angles: [Some(1.0), None],
            pose_covariance: None,
        },
    );
    match locate(&s, &PositioningOptions::default()).unwrap_err() {
        PositioningError::Sensor {
            transmitter: 0,
            source: SensorError::Unreachable { fan: 0, .. },
        } => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn invalid_options() {
    let (tx, poses, p) = case(13);
    let s = sightings(&tx, &poses, &p, None);
    for o in [
        PositioningOptions {
            scan_angle_sigma: Some(0.0),
            ..PositioningOptions::default()
        },
        PositioningOptions {
            max_iterations: 0,
            ..PositioningOptions::default()
        },
        PositioningOptions {
            step_tolerance: -1.0,
            ..PositioningOptions::default()
        },
        PositioningOptions {
            max_condition: f64::NAN,
            ..PositioningOptions::default()
        },
    ] {
        assert!(matches!(
            locate(&s, &o).unwrap_err(),
            PositioningError::InvalidOptions { .. }
        ));
    }
}

/// A transmitter with a single fan.
struct OneFan([wmps::sensors::FanPlane; 1]);
impl wmps::sensors::SweepModel for OneFan {
    fn fan_count(&self) -> usize {
        1
    }
    fn scan_angle_sigma(&self) -> f64 {
        SIGMA_THETA
    }
    fn scan_angle(&self, m: usize, p: &Vector3<f64>) -> Result<f64, SensorError> {
        if m > 0 {
            return Err(SensorError::NoSuchFan { fan: m, count: 1 });
        }
        self.0[0].scan_angle(p)
    }
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        let th = wmps::sensors::SweepModel::scan_angle(self, m, p)?;
        Ok((th, self.0[0].scan_angle_gradient(th, p)))
    }
}

#[test]
fn a_fan_the_transmitter_lacks() {
    let (tx, poses, p) = case(14);
    let one = OneFan([tx.fan_planes()[0]]);
    let mut s = sightings(&tx, &poses, &p, None);
    s[1].transmitter = &one;
    assert_eq!(
        locate(&s, &PositioningOptions::default()).unwrap_err(),
        PositioningError::Sensor {
            transmitter: 1,
            source: SensorError::NoSuchFan { fan: 1, count: 1 }
        }
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]
    /// Any receiver inside the network, seen noise-free by any tilted network, is
    /// recovered.
    #[test]
    fn any_sane_noise_free_receiver_is_recovered(
        x in 1.0f64..9.0, y in 1.0f64..9.0, z in -1.5f64..1.5, seed in 0u64..1000,
    ) {
        let tx = FanTransmitter::typical();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let poses = network(&mut rng);
        let p = Vector3::new(x, y, z);
        let s = sightings(&tx, &poses, &p, None);
        let rep = locate(&s, &PositioningOptions::default()).unwrap();
        proptest::prop_assert!((rep.position.coords() - p).norm() < 1e-9);
    }
}

#[test]
fn pose_uncertainty_enters_the_covariance_consistently() {
    // Each transmitter's pose is known only to σ = 2″ in rotation and 20 µm in position
    // (what resection gives); the scan angles are noisy too. Over 400 seeded trials the
    // normalised squared error of the position with the full covariance is χ²(3), and
    // with the scan-only covariance it is far too large.
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let (s_rot, s_pos) = (2.0 * ARCSEC, 20e-6);
    let mut cp = nalgebra::Matrix6::<f64>::zeros();
    for k in 0..3 {
        cp[(k, k)] = s_rot * s_rot;
        cp[(3 + k, 3 + k)] = s_pos * s_pos;
    }
    let n01 = Normal::new(0.0, 1.0).unwrap();
    let trials = 400;
    let (mut nees_full, mut nees_scan) = (0.0, 0.0);
    for _ in 0..trials {
        let poses = network(&mut rng);
        let p = receiver(&mut rng);
        // the angles come from the true poses; the engine is handed perturbed ones
        let mut s = sightings(&tx, &poses, &p, Some(&mut rng));
        for sg in s.iter_mut() {
            let d = Vector3::new(
                n01.sample(&mut rng),
                n01.sample(&mut rng),
                n01.sample(&mut rng),
            ) * s_rot;
            let e = Vector3::new(
                n01.sample(&mut rng),
                n01.sample(&mut rng),
                n01.sample(&mut rng),
            ) * s_pos;
            sg.pose = Pose::new(sg.pose.rotation.retract(&d), sg.pose.translation + e);
            sg.pose_covariance = Some(cp);
        }
        let rep = locate(&s, &PositioningOptions::default()).unwrap();
        let err = rep.position.coords() - p;
        nees_full +=
            (err.transpose() * rep.covariance.try_inverse().unwrap() * err)[(0, 0)] / trials as f64;
        nees_scan += (err.transpose() * rep.covariance_scan.try_inverse().unwrap() * err)[(0, 0)]
            / trials as f64;
    }
    let band = 3.0 * (6.0 / trials as f64).sqrt();
    assert!(
        (nees_full - 3.0).abs() < band,
        "NEES {nees_full:.3}, expected 3 ± {band:.3}"
    );
    assert!(
        nees_scan > 6.0,
        "scan-only NEES {nees_scan:.3} should be far above 3"
    );
}

/// Seeded: a receiver positioned from four three-fan transmitters (angles as
/// `[Option<f64>; 3]`), 200 trials: mean NEES (3 dof) within 4σ of 3, and all twelve
/// angles used.
#[test]
fn three_fan_transmitters_position_within_their_covariance() {
    use wmps::sensors::{FanPlane, MultiFanTransmitter, SweepModel};
    let deg = PI / 180.0;
    let tx = MultiFanTransmitter::new(vec![
        FanPlane::typical(0.0, 30.0 * deg, 0.003).unwrap(),
        FanPlane::typical(120.0 * deg, -30.0 * deg, -0.002).unwrap(),
        FanPlane::typical(240.0 * deg, 20.0 * deg, 0.001).unwrap(),
    ])
    .unwrap();
    let (_, poses, _) = case(21);
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let nd = Normal::new(0.0, tx.sigma).unwrap();
    let n = 200;
    let mut nees = 0.0;
    for _ in 0..n {
        let p = Vector3::new(
            rng.random_range(2.0..7.0),
            rng.random_range(2.0..7.0),
            rng.random_range(-0.5..1.0),
        );
        let s: Vec<Sighting<'_, [Option<f64>; 3]>> = poses
            .iter()
            .map(|pose| {
                let p_t = pose.transform(&p);
                Sighting {
                    transmitter: &tx,
                    pose: *pose,
                    angles: [0, 1, 2].map(|m| {
                        SweepModel::scan_angle(&tx, m, &p_t)
                            .ok()
                            .map(|a| (a + nd.sample(&mut rng)).rem_euclid(TAU))
                    }),
                    pose_covariance: None,
                }
            })
            .collect();
        let used: usize = s.iter().map(|x| x.angles.iter().flatten().count()).sum();
        let rep = locate(&s, &PositioningOptions::default()).unwrap();
        assert_eq!(rep.residuals.len(), used);
        assert!(rep.residuals.iter().any(|r| r.fan == 2));
        let e = rep.position.coords() - p;
        nees += e.dot(&(rep.covariance.try_inverse().unwrap() * e));
    }
    let mean = nees / n as f64;
    eprintln!("three fans, positioning: mean NEES {mean:.3} (3 expected)");
    assert!(
        (mean - 3.0).abs() < 4.0 * (6.0 / n as f64).sqrt(),
        "mean NEES {mean}"
    );
}
