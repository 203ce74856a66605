//! Space resection through the public API only, on a small seeded simulation of its own.

use nalgebra::{Matrix6, Vector3, Vector6};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::{PI, TAU};
use wmps::calibration::resection::{ObservationResidual, MIN_TARGETS};
use wmps::calibration::{resect, Observation, ResectionError, ResectionOptions, Target};
use wmps::frames::{Point, Pose, Rotation, H, T};
use wmps::quality::TestOptions;
use wmps::sensors::{FanPlane, FanTransmitter, SensorError, SweepModel, ARCSEC};
use wmps::sim::RigConfig;
use wmps::Termination;

const SIGMA_THETA: f64 = 2.6 / 3.0 * ARCSEC;
const SIGMA_TARGET: f64 = 25e-6;

/// A random pose: any heading, tilts within ±2°, the origin within ±0.5 m.
fn random_pose(rng: &mut ChaCha8Rng) -> Pose<H, T> {
    let deg = PI / 180.0;
    let roll = (rng.random::<f64>() - 0.5) * 4.0 * deg;
    let pitch = (rng.random::<f64>() - 0.5) * 4.0 * deg;
    let yaw = rng.random::<f64>() * TAU;
    let t = Vector3::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    );
    Pose::new(Rotation::from_euler_zyx(roll, pitch, yaw), t)
}

/// `k` targets at 3–8 m horizontal range around the transmitter's origin, heights
/// within ±1.5 m, spread in azimuth.
fn random_targets(rng: &mut ChaCha8Rng, pose: &Pose<H, T>, k: usize) -> Vec<Target> {
    let origin_h = pose.inverse().translation;
    (0..k)
        .map(|i| {
            let az = (i as f64 + rng.random::<f64>()) * TAU / k as f64;
            let rho = 3.0 + 5.0 * rng.random::<f64>();
            let z = (rng.random::<f64>() - 0.5) * 3.0;
            let p = origin_h + Vector3::new(rho * az.cos(), rho * az.sin(), z);
            Target {
                id: format!("P{i:02}"),
                position: Point::from_nalgebra(p),
            }
        })
        .collect()
}

/// The scan angles of every target at `pose`, with optional Gaussian noise.
fn observe(
    tx: &FanTransmitter,
    pose: &Pose<H, T>,
    targets: &[Target],
    noise: Option<(&mut ChaCha8Rng, f64)>,
) -> Vec<Observation> {
    let mut noise = noise;
    targets
        .iter()
        .enumerate()
        .map(|(k, tg)| {
            let p = pose.transform(tg.position.coords());
            let mut angles = [tx.scan_angle(0, &p).ok(), tx.scan_angle(1, &p).ok()];
            if let Some((rng, s)) = noise.as_mut() {
                let nd = Normal::new(0.0, *s).unwrap();
                for a in angles.iter_mut().flatten() {
                    *a = (*a + nd.sample(*rng)).rem_euclid(TAU);
                }
            }
            Observation { target: k, angles }
        })
        .collect()
}

/// `(δ, ε)` of `est` relative to `truth`: `R_est = exp([δ]×) R_true`, `t_est = t_true + ε`.
fn pose_error(truth: &Pose<H, T>, est: &Pose<H, T>) -> Vector6<f64> {
    let d = truth.rotation.local(&est.rotation);
    let e = est.translation - truth.translation;
    Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z)
}

fn noisy_options() -> ResectionOptions {
    ResectionOptions {
        scan_angle_sigma: SIGMA_THETA,
        target_sigma: SIGMA_TARGET,
        ..ResectionOptions::default()
    }
}

#[test]
fn noise_free_recovery_is_exact() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..200 {
        let truth = random_pose(&mut rng);
        let targets = random_targets(&mut rng, &truth, 10);
        let obs = observe(&tx, &truth, &targets, None);
        let rep = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap();
        assert!(rep.pose.rotation.angle_to(&truth.rotation) < 1e-9);
        assert!((rep.pose.translation - truth.translation).norm() < 1e-9);
        assert!(rep.termination.converged(), "{}", rep.termination);
        assert!(rep.rejected.is_empty());
        assert!(rep.rms_residual < 1e-10);
    }
}

#[test]
fn forward_model_round_trip() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let truth = random_pose(&mut rng);
    let targets = random_targets(&mut rng, &truth, 8);
    let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
    let rep = resect(&tx, &targets, &obs, &noisy_options()).unwrap();
    // The forward model at the solved pose reproduces the observations up to the
    // reported residuals.
    assert_eq!(rep.residuals.len(), 16);
    for r in &rep.residuals {
        let ObservationResidual {
            target, fan, angle, ..
        } = r;
        let p = rep.pose.transform(targets[*target].position.coords());
        let model = tx.scan_angle(*fan, &p).unwrap();
        let observed = obs[*target].angles[*fan].unwrap();
        let d = (observed - model + PI).rem_euclid(TAU) - PI;
        assert!((d - angle).abs() < 1e-12);
        assert!(angle.abs() < 6.0 * SIGMA_THETA * 3.0);
        // Metres at range: the plane distance is the angle times about the range.
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        assert!(r.distance.abs() <= angle.abs() * rho * 1.5 + 1e-12);
        assert!(r.used);
    }
    // And the truth's angles, re-resected, give the truth.
    let clean = observe(&tx, &truth, &targets, None);
    let rep2 = resect(&tx, &targets, &clean, &ResectionOptions::default()).unwrap();
    assert!(rep2.pose.rotation.angle_to(&truth.rotation) < 1e-9);
}

#[test]
fn target_sensitivity_matches_finite_differences() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let truth = random_pose(&mut rng);
    let targets = random_targets(&mut rng, &truth, 9);
    let obs = observe(&tx, &truth, &targets, None);
    let opts = noisy_options();
    let rep = resect(&tx, &targets, &obs, &opts).unwrap();
    let h = 1e-6;
    for k in [0usize, 4, 8] {
        for c in 0..3 {
            let mut moved = targets.clone();
            let mut p = *moved[k].position.coords();
            p[c] += h;
            moved[k].position = Point::from_nalgebra(p);
            let a = resect(&tx, &moved, &obs, &opts).unwrap();
            p[c] -= 2.0 * h;
            moved[k].position = Point::from_nalgebra(p);
            let b = resect(&tx, &moved, &obs, &opts).unwrap();
            let fd = (pose_error(&rep.pose, &a.pose) - pose_error(&rep.pose, &b.pose)) / (2.0 * h);
            let col = rep.target_sensitivity.column(3 * k + c);
            for i in 0..6 {
                assert!(
                    (fd[i] - col[i]).abs() < 1e-5 * col.amax().max(1e-3),
                    "target {k} coord {c} row {i}: fd {} vs analytic {}",
                    fd[i],
                    col[i]
                );
            }
        }
    }
}

#[test]
fn unused_targets_have_zero_sensitivity() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let truth = random_pose(&mut rng);
    let targets = random_targets(&mut rng, &truth, 9);
    let mut obs = observe(&tx, &truth, &targets, None);
    obs.remove(3);
    let rep = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap();
    assert_eq!(rep.target_sensitivity.ncols(), 27);
    for c in 9..12 {
        assert!(rep.target_sensitivity.column(c).amax() == 0.0);
    }
}

#[test]
fn gross_error_is_found_named_and_removed() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for trial in 0..20 {
        let truth = random_pose(&mut rng);
        let targets = random_targets(&mut rng, &truth, 10);
        let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
        // The receiver on target `bad` was knocked 5 mm off its nest after the tracker
        // measured it: its angles belong to another point. (Sideways: a move along the
        // line of sight changes no scan angle and is harmless.)
        let bad = trial % 10;
        let mut given = targets.clone();
        let radial = given[bad].position.coords() - truth.inverse().translation;
        let dir = Vector3::z().cross(&radial).normalize();
        given[bad].position = Point::from_nalgebra(given[bad].position.coords() + dir * 5e-3);
        let rep = resect(&tx, &given, &obs, &noisy_options()).unwrap();
        assert_eq!(rep.rejected.len(), 1, "trial {trial}: {:?}", rep.rejected);
        assert_eq!(rep.rejected[0].target, bad);
        assert_eq!(rep.rejected[0].id, targets[bad].id);
        assert!(rep.rejected[0].normalised_residual > rep.rejected[0].threshold);
        assert!(rep
            .residuals
            .iter()
            .filter(|r| r.target == bad)
            .all(|r| !r.used));
        // The pose is as good as without the bad target.
        let e = pose_error(&truth, &rep.pose);
        let chi2 = e.dot(&(rep.covariance.try_inverse().unwrap() * e));
        assert!(chi2 < 30.0, "trial {trial}: chi2 {chi2}");
        // Without rejection the bad target spoils the pose.
        let keep = ResectionOptions {
            reject_gross_errors: false,
            ..noisy_options()
        };
        let rep2 = resect(&tx, &given, &obs, &keep).unwrap();
        assert!(rep2.rejected.is_empty());
        assert!(rep2.rms_residual > 10.0 * rep.rms_residual);
    }
}

#[test]
fn rejection_never_goes_below_six_targets() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let truth = random_pose(&mut rng);
    let targets = random_targets(&mut rng, &truth, MIN_TARGETS);
    let obs = observe(&tx, &truth, &targets, None);
    let mut given = targets.clone();
    given[2].position = Point::from_nalgebra(given[2].position.coords() + Vector3::x() * 5e-3);
    let rep = resect(&tx, &given, &obs, &noisy_options()).unwrap();
    assert!(rep.rejected.is_empty());
}

/// Mean NEES over `trials` seeded noisy resections.
fn mean_nees(
    trials: usize,
    seed: u64,
    covariance: impl Fn(&wmps::calibration::ResectionReport) -> Matrix6<f64>,
    target_noise: bool,
) -> f64 {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nd = Normal::new(0.0, SIGMA_TARGET).unwrap();
    let mut sum = 0.0;
    for _ in 0..trials {
        let truth = random_pose(&mut rng);
        let targets = random_targets(&mut rng, &truth, 10);
        let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
        let given: Vec<Target> = targets
            .iter()
            .map(|t| {
                let mut p = *t.position.coords();
                if target_noise {
                    for c in 0..3 {
                        p[c] += nd.sample(&mut rng);
                    }
                }
                Target {
                    id: t.id.clone(),
                    position: Point::from_nalgebra(p),
                }
            })
            .collect();
        let rep = resect(&tx, &given, &obs, &noisy_options()).unwrap();
        let e = pose_error(&truth, &rep.pose);
        let cov = covariance(&rep);
        sum += e.dot(&(cov.try_inverse().unwrap() * e));
    }
    sum / trials as f64
}

#[test]
fn nees_is_chi_square_with_six_dof() {
    let n = 400;
    let band = 3.0 * (12.0 / n as f64).sqrt();
    // Scan-angle and target noise: the total covariance.
    let m = mean_nees(n, 7, |r| r.covariance, true);
    eprintln!("mean NEES {m}");
    assert!((m - 6.0).abs() < band, "mean NEES {m} outside 6 ± {band}");
    // Scan-angle noise alone: the scan covariance.
    let m = mean_nees(n, 8, |r| r.covariance_scan, false);
    eprintln!("mean NEES (scan) {m}");
    assert!(
        (m - 6.0).abs() < band,
        "mean NEES (scan) {m} outside 6 ± {band}"
    );
}

#[test]
fn options_change_iterations_and_termination() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let truth = random_pose(&mut rng);
    let targets = random_targets(&mut rng, &truth, 10);
    let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
    let rep = resect(&tx, &targets, &obs, &noisy_options()).unwrap();
    assert!(matches!(rep.termination, Termination::StepSmall { .. }));
    assert!(rep.iterations >= 1 && rep.iterations < 10);
    let one = ResectionOptions {
        max_iterations: 1,
        step_tolerance: 1e-300,
        ..noisy_options()
    };
    let rep1 = resect(&tx, &targets, &obs, &one).unwrap();
    assert_eq!(rep1.termination, Termination::MaxIterations { limit: 1 });
    assert!(rep.linear_conditioning > 1e-4);
}

// ---- errors -------------------------------------------------------------------------

fn clean_case(seed: u64, k: usize) -> (FanTransmitter, Vec<Target>, Vec<Observation>, Pose<H, T>) {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth = random_pose(&mut rng);
    let targets = random_targets(&mut rng, &truth, k);
    let obs = observe(&tx, &truth, &targets, None);
    (tx, targets, obs, truth)
}

#[test]
fn too_few_targets() {
    let (tx, targets, obs, _) = clean_case(10, 5);
    let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    assert_eq!(e, ResectionError::TooFewTargets { needed: 6, got: 5 });
    assert!(e.to_string().contains("5 usable targets"));
}

#[test]
fn too_few_observations() {
    let (tx, targets, mut obs, _) = clean_case(11, 6);
    obs[0].angles[1] = None;
    let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    assert_eq!(
        e,
        ResectionError::TooFewObservations {
            needed: 12,
            got: 11
        }
    );
}

#[test]
fn coplanar_and_collinear_targets_are_degenerate() {
    let tx = FanTransmitter::typical();
    let truth: Pose<H, T> = Pose::new(Rotation::from_euler_zyx(0.01, 0.02, 0.5), Vector3::zeros());
    let plane: Vec<Target> = (0..10)
        .map(|i| {
            let az = i as f64 * 0.6;
            let rho = 3.0 + 0.4 * i as f64;
            Target {
                id: format!("Q{i}"),
                position: Point::new(rho * az.cos(), rho * az.sin(), 0.4),
            }
        })
        .collect();
    let obs = observe(&tx, &truth, &plane, None);
    let e = resect(&tx, &plane, &obs, &ResectionOptions::default()).unwrap_err();
    match e {
        ResectionError::DegenerateGeometry {
            value, threshold, ..
        } => assert!(value < threshold),
        other => panic!("{other:?}"),
    }
    let line: Vec<Target> = (0..8)
        .map(|i| Target {
            id: format!("L{i}"),
            position: Point::new(3.0 + i as f64, 1.0 + 0.5 * i as f64, 0.2 * i as f64),
        })
        .collect();
    let obs = observe(&tx, &truth, &line, None);
    let e = resect(&tx, &line, &obs, &ResectionOptions::default()).unwrap_err();
    assert!(
        matches!(e, ResectionError::DegenerateGeometry { .. }),
        "{e:?}"
    );
    assert!(e.to_string().contains("degenerate"));
    // The message names the measured quantity and the threshold.
    assert!(e.to_string().contains("conditioning") && e.to_string().contains("below"));
}

#[test]
fn non_finite_input_names_the_target() {
    let (tx, mut targets, obs, _) = clean_case(12, 8);
    targets[3].position = Point::new(f64::NAN, 0.0, 0.0);
    let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    assert!(
        matches!(&e, ResectionError::NonFinite { item } if item.contains("P03")),
        "{e}"
    );
    let (tx, targets, mut obs, _) = clean_case(12, 8);
    obs[5].angles[0] = Some(f64::INFINITY);
    let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    assert!(
        matches!(&e, ResectionError::NonFinite { item } if item.contains("P05")),
        "{e}"
    );
}

#[test]
fn target_index_out_of_range_and_duplicates() {
    let (tx, targets, mut obs, _) = clean_case(13, 8);
    obs[2].target = 8;
    let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    assert_eq!(
        e,
        ResectionError::TargetOutOfRange {
            observation: 2,
            target: 8,
            count: 8
        }
    );
    let (tx, targets, mut obs, _) = clean_case(13, 8);
    obs[4].target = 1;
    let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    assert!(matches!(
        e,
        ResectionError::DuplicateTarget {
            first: 1,
            second: 4,
            ..
        }
    ));
    // An observation with no angle is ignored, and does not count as a duplicate.
    let (tx, targets, mut obs, _) = clean_case(13, 8);
    obs.push(Observation {
        target: 1,
        angles: [None, None],
    });
    assert!(resect(&tx, &targets, &obs, &ResectionOptions::default()).is_ok());
}

#[test]
fn angles_outside_the_turn() {
    for bad in [-1e-9, TAU, 7.0] {
        let (tx, targets, mut obs, _) = clean_case(14, 8);
        obs[6].angles[1] = Some(bad);
        let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
        assert!(
            matches!(&e, ResectionError::AngleOutOfRange { id, fan: 1, .. } if id == "P06"),
            "{e:?}"
        );
    }
}

#[test]
fn unreachable_target_is_an_error() {
    let (tx, mut targets, mut obs, truth) = clean_case(15, 9);
    // A target on the spin axis, 2 m above the transmitter: no fan ever sweeps it.
    let above = truth.inverse().transform(&Vector3::new(0.0, 0.0, 2.0));
    targets.push(Target {
        id: "ZENITH".into(),
        position: Point::from_nalgebra(above),
    });
    obs.push(Observation {
        target: 9,
        angles: [Some(1.0), Some(2.0)],
    });
    let e = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    match &e {
        ResectionError::Unreachable { id, source } => {
            assert_eq!(id, "ZENITH");
            assert!(matches!(source, SensorError::Unreachable { .. }));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn invalid_options() {
    let (tx, targets, obs, _) = clean_case(16, 8);
    let cases = [
        ResectionOptions {
            scan_angle_sigma: 0.0,
            ..ResectionOptions::default()
        },
        ResectionOptions {
            target_sigma: -1.0,
            ..ResectionOptions::default()
        },
        ResectionOptions {
            max_iterations: 0,
            ..ResectionOptions::default()
        },
        ResectionOptions {
            step_tolerance: f64::NAN,
            ..ResectionOptions::default()
        },
        ResectionOptions {
            degeneracy_threshold: 1.5,
            ..ResectionOptions::default()
        },
        with_tests(|t| t.significance = 0.0),
        with_tests(|t| t.significance = 1.0),
        with_tests(|t| t.power = f64::NAN),
    ];
    for o in cases {
        let e = resect(&tx, &targets, &obs, &o).unwrap_err();
        assert!(matches!(e, ResectionError::InvalidOptions { .. }), "{e:?}");
    }
}

/// The default options with their test settings changed by `f`.
fn with_tests(f: impl Fn(&mut TestOptions)) -> ResectionOptions {
    let mut o = ResectionOptions::default();
    f(&mut o.tests);
    o
}

/// A transmitter with a single fan.
struct OneFan([FanPlane; 1]);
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
fn a_fan_the_transmitter_lacks_is_a_sensor_error() {
    let (tx, targets, obs, _) = clean_case(17, 8);
    let one = OneFan([tx.fan_planes()[0]]);
    let e = resect(&one, &targets, &obs, &ResectionOptions::default()).unwrap_err();
    assert_eq!(
        e,
        ResectionError::Sensor(SensorError::NoSuchFan { fan: 1, count: 1 })
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn any_sane_noise_free_configuration_is_recovered(
        roll in -0.05f64..0.05, pitch in -0.05f64..0.05, yaw in 0.0f64..TAU,
        tx_ in -1.0f64..1.0, ty in -1.0f64..1.0, tz in -0.5f64..0.5,
        k in 6usize..16, seed in 0u64..1000,
    ) {
        let tx = FanTransmitter::typical();
        let truth: Pose<H, T> = Pose::new(Rotation::from_euler_zyx(roll, pitch, yaw), Vector3::new(tx_, ty, tz));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let targets = random_targets(&mut rng, &truth, k);
        let obs = observe(&tx, &truth, &targets, None);
        let rep = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap();
        prop_assert!(rep.pose.rotation.angle_to(&truth.rotation) < 1e-9);
        prop_assert!((rep.pose.translation - truth.translation).norm() < 1e-9);
    }
}

/// The distribution of the linear start's conditioning over random target sets: the
/// evidence behind the default `degeneracy_threshold` (1e-6) and `WEAK_CONDITIONING`
/// (1e-4). Run with `cargo test --release --test resection -- --ignored --nocapture`.
#[test]
#[ignore = "experiment: prints the conditioning distribution"]
fn conditioning_distribution() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for k in [6usize, 7, 8, 10, 14] {
        let mut v = Vec::new();
        for _ in 0..2000 {
            let truth = random_pose(&mut rng);
            let targets = random_targets(&mut rng, &truth, k);
            let obs = observe(&tx, &truth, &targets, None);
            let o = ResectionOptions {
                degeneracy_threshold: 0.0,
                ..ResectionOptions::default()
            };
            if let Ok(r) = resect(&tx, &targets, &obs, &o) {
                v.push(r.linear_conditioning);
            }
        }
        v.sort_by(|a, b| a.total_cmp(b));
        eprintln!(
            "k={k} n={} min {:.2e} p0.1% {:.2e} p1% {:.2e} p10% {:.2e} median {:.2e}",
            v.len(),
            v[0],
            v[v.len() / 1000],
            v[v.len() / 100],
            v[v.len() / 10],
            v[v.len() / 2]
        );
    }
}

/// Noisy minimal (six-target) sets with no degeneracy threshold: the refinement
/// converges to a pose consistent with its covariance from every start (prints any
/// with χ² > 40, and the count of errors).
#[test]
#[ignore = "experiment: 5000 noisy six-target resections"]
fn noisy_minimal_sets() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(98);
    let mut bad = Vec::new();
    let mut errs = 0;
    let mut n = 0;
    for _ in 0..5000 {
        let truth = random_pose(&mut rng);
        let targets = random_targets(&mut rng, &truth, 6);
        let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
        let o = ResectionOptions {
            degeneracy_threshold: 0.0,
            ..noisy_options()
        };
        match resect(&tx, &targets, &obs, &o) {
            Ok(r) => {
                n += 1;
                let e = pose_error(&truth, &r.pose);
                let chi2 = e.dot(&(r.covariance.try_inverse().unwrap() * e));
                if chi2 > 40.0 {
                    bad.push((r.linear_conditioning, chi2));
                }
            }
            Err(_) => errs += 1,
        }
    }
    eprintln!("ok {n} err {errs} bad {:?}", bad);
}

/// Nearly coplanar targets (one height, measured with 25 µm noise): the linear start is
/// weak; the solve either succeeds (the refined pose is consistent with its covariance)
/// or says the geometry is degenerate — never blames a target.
#[test]
fn nearly_coplanar_targets_succeed_or_are_degenerate() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(97);
    let nd = Normal::new(0.0, SIGMA_TARGET).unwrap();
    let (mut ok, mut degenerate) = (0, 0);
    for _ in 0..40 {
        let truth = random_pose(&mut rng);
        let mut targets = random_targets(&mut rng, &truth, 10);
        for t in targets.iter_mut() {
            let mut p = *t.position.coords();
            p.z = 0.3 + nd.sample(&mut rng);
            t.position = Point::from_nalgebra(p);
        }
        let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
        match resect(&tx, &targets, &obs, &noisy_options()) {
            Ok(r) => {
                let e = pose_error(&truth, &r.pose);
                let chi2 = e.dot(&(r.covariance.try_inverse().unwrap() * e));
                assert!(
                    chi2 < 40.0,
                    "chi2 {chi2} rms {:.3e} ratio {:.3e} it {} {} rej {:?}",
                    r.rms_residual,
                    r.linear_conditioning,
                    r.iterations,
                    r.termination,
                    r.rejected
                );
                ok += 1;
            }
            Err(ResectionError::DegenerateGeometry { .. }) => degenerate += 1,
            Err(e) => panic!("{e}"),
        }
    }
    assert!(ok > 0 && degenerate > 0, "ok {ok}, degenerate {degenerate}");
}

/// The homogeneous linear start does not need the offsets: zero, tiny and large `d`
/// all give exact recovery.
#[test]
fn any_offset_including_zero_works() {
    let deg = PI / 180.0;
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    for (d1, d2) in [(0.0, 0.0), (1e-9, -1e-9), (0.003, -0.002), (0.05, 0.08)] {
        let tx = FanTransmitter::new([
            FanPlane::typical(0.0, 30.0 * deg, d1).unwrap(),
            FanPlane::typical(90.0 * deg, -30.0 * deg, d2).unwrap(),
        ]);
        for _ in 0..20 {
            let truth = random_pose(&mut rng);
            let targets = random_targets(&mut rng, &truth, 8);
            let obs = observe(&tx, &truth, &targets, None);
            let rep = resect(&tx, &targets, &obs, &ResectionOptions::default())
                .unwrap_or_else(|e| panic!("d = {d1}: {e}"));
            assert!(
                rep.pose.rotation.angle_to(&truth.rotation) < 1e-9,
                "d = {d1}"
            );
            assert!((rep.pose.translation - truth.translation).norm() < 1e-9);
        }
    }
}

// ---- model test, data snooping, reliability ---------------------------------------

/// The ten targets of the simulated rig (`RigConfig::default()`, site coordinates: H
/// up to the level's small tilt), seen from a random pose (tilts ±2°, any heading,
/// origin within ±0.5 m of the nominal).
fn rig_targets() -> Vec<Target> {
    RigConfig::default()
        .targets
        .iter()
        .map(|t| Target {
            id: t.id.clone(),
            position: Point::from_nalgebra(t.position),
        })
        .collect()
}

/// Scan-angle noise only, declared exactly.
fn scan_options() -> ResectionOptions {
    ResectionOptions {
        scan_angle_sigma: SIGMA_THETA,
        target_sigma: 0.0,
        ..ResectionOptions::default()
    }
}

/// The targets with 25 µm noise on every coordinate (what the tracker gives).
fn perturbed(rng: &mut ChaCha8Rng, targets: &[Target]) -> Vec<Target> {
    let nd = Normal::new(0.0, SIGMA_TARGET).unwrap();
    targets
        .iter()
        .map(|t| {
            let mut p = *t.position.coords();
            for c in 0..3 {
                p[c] += nd.sample(rng);
            }
            Target {
                id: t.id.clone(),
                position: Point::from_nalgebra(p),
            }
        })
        .collect()
}

/// One gross error of 10σ_θ (σ_θ = 2.6″/3; random sign) in one random scan angle of a
/// random target of the rig's ten, with scan-angle noise: the search names that
/// angle (target and fan) first and removes it, and the fit then passes, in at least
/// 99 % of 1500 seeded trials. (Its minimal detectable bias at α₀ = 3.3e-5, γ = 80 %,
/// is about 6σ_θ for a typical redundancy number of 0.7, so 10σ_θ is well above it;
/// the cases lost are the angles with the smallest redundancy numbers, where a
/// neighbour's w-test is close to its own. Measured: 1494 of 1500, 99.6 %.)
#[test]
fn a_gross_scan_angle_error_is_named_and_removed() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    let targets = rig_targets();
    let trials = 1500;
    let mut named = 0;
    let mut misses = Vec::new();
    for trial in 0..trials {
        let truth = random_pose(&mut rng);
        let mut obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
        let k = rng.random_range(0..targets.len());
        let m = rng.random_range(0..2usize);
        let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
        let bias = sign * 10.0 * SIGMA_THETA;
        let a = obs[k].angles[m].unwrap();
        obs[k].angles[m] = Some((a + bias).rem_euclid(TAU));
        let rep = resect(&tx, &targets, &obs, &scan_options()).unwrap();
        let first = rep.gross_errors.first();
        let ok = first.is_some_and(|g| {
            g.target == k && g.id == targets[k].id && g.fan == Some(m) && g.removed
        }) && rep.fit.passed;
        if ok {
            named += 1;
            let g = &rep.gross_errors[0];
            // The estimated size is the bias within the noise (σ of ∇̂ is σ/√r_i).
            let est = g.bias[m].unwrap();
            assert!((est - bias).abs() < 6.0 * SIGMA_THETA, "∇̂ {est} vs {bias}");
            // w carries the sign of the error put in.
            assert_eq!(g.w().unwrap().signum(), bias.signum(), "{g}");
            assert!(g.to_string().contains(&format!("fan {}", m + 1)), "{g}");
            assert!(g.to_string().contains(&targets[k].id), "{g}");
            // The removed angle is reported unused; the rest used.
            for r in &rep.residuals {
                assert_eq!(r.used, !(r.target == k && r.fan == m));
            }
        } else if misses.len() < 10 {
            misses.push(format!(
                "trial {trial}: target {k} fan {m}: found {:?}, worst {:?}",
                rep.gross_errors, rep.worst
            ));
        }
    }
    let rate = named as f64 / trials as f64;
    eprintln!("named {named} of {trials} ({:.2} %)", 100.0 * rate);
    assert!(rate >= 0.99, "named {rate}: {misses:#?}");
}

/// A target whose receiver moved 4 mm across the line of sight, in a random direction
/// (its angles belong to another point; scan-angle and target noise, both declared):
/// the search names that target and nothing else — as a whole, or one or both of its
/// angles (a move within one fan's plane changes only the other fan's angle) — in every
/// one of 200 seeded trials; the fit then passes in all but at most 4 (measured: 1 —
/// the angle left may carry a bias too small to name, and the test is at α = 0.1 %).
#[test]
fn a_moved_target_is_named() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let nominal = rig_targets();
    let mut unfit = 0;
    for trial in 0..200 {
        let truth = random_pose(&mut rng);
        let k = rng.random_range(0..nominal.len());
        let obs = observe(&tx, &truth, &nominal, Some((&mut rng, SIGMA_THETA)));
        let mut given = perturbed(&mut rng, &nominal);
        let radial = given[k].position.coords() - truth.inverse().translation;
        let side = Vector3::z().cross(&radial).normalize();
        let up = radial.cross(&side).normalize();
        let phi = rng.random::<f64>() * TAU;
        let dir = side * phi.cos() + up * phi.sin();
        given[k].position = Point::from_nalgebra(given[k].position.coords() + dir * 4e-3);
        let rep = resect(&tx, &given, &obs, &noisy_options()).unwrap();
        assert!(
            !rep.gross_errors.is_empty()
                && rep.gross_errors.iter().all(|g| g.target == k && g.removed),
            "trial {trial}, target {k}: {:?}",
            rep.gross_errors
        );
        if !rep.fit.passed {
            // The angle left after one was removed may carry a bias too small to name.
            unfit += 1;
            assert!(
                rep.worst.as_ref().is_some_and(|w| w.target == k),
                "trial {trial}: {}",
                rep.fit
            );
        }
        // A move within one fan's plane biases only the other fan's angle: then that
        // angle alone is named, and the target stays with the other one.
        assert!(rep
            .rejected
            .iter()
            .all(|r| r.target == k && r.id == nominal[k].id));
        assert!(rep.residuals.iter().all(|r| r.used || r.target == k));
    }
    eprintln!("moved target: {unfit} of 200 fits failed after the removal");
    assert!(unfit <= 4, "{unfit}");
}

/// Clean data (scan-angle and target noise, both declared): the global test rejects at
/// its significance α, and data snooping (which runs only when it does) removes
/// something at most as often. Binomial 3σ bands (`3 √(α(1−α)/N)`): α = 5 %, N = 4000:
/// 5 % ± 1.03 %; α = 1 %, N = 4000: 1 % ± 0.47 %; α = 0.1 % (the default), N = 20000:
/// 0.1 % ± 0.067 %. Measured (seed 42): the global test failed in 5.25 %, 1.00 % and
/// 0.09 % of the trials; snooping removed something in 1.20 %, 0.05 % and 0.01 % —
/// below α, because a failed global test need not have an item above its Šidák
/// critical value (and the scale guard, module docs, asks for more).
#[test]
fn clean_data_fail_at_the_stated_rate() {
    let tx = FanTransmitter::typical();
    let nominal = rig_targets();
    for (alpha, trials) in [(0.05, 4000usize), (0.01, 4000), (1e-3, 20000)] {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut opts = noisy_options();
        opts.tests.significance = alpha;
        let (mut failed, mut removed) = (0usize, 0usize);
        for _ in 0..trials {
            let truth = random_pose(&mut rng);
            let obs = observe(&tx, &truth, &nominal, Some((&mut rng, SIGMA_THETA)));
            let given = perturbed(&mut rng, &nominal);
            // The first solve's test: with removal off the fit is that of all angles.
            let mut keep = opts;
            keep.reject_gross_errors = false;
            let all = resect(&tx, &given, &obs, &keep).unwrap();
            assert_eq!(all.fit.redundancy, 14);
            failed += usize::from(!all.fit.passed);
            assert_eq!(all.worst.is_some(), !all.fit.passed);
            let rep = resect(&tx, &given, &obs, &opts).unwrap();
            removed += usize::from(rep.gross_errors.iter().any(|g| g.removed));
        }
        let n = trials as f64;
        let band = 3.0 * (alpha * (1.0 - alpha) / n).sqrt();
        let (rf, rr) = (failed as f64 / n, removed as f64 / n);
        eprintln!(
            "α = {alpha}: global test failed {rf:.4}, snooping removed {rr:.4} (band ±{band:.4})"
        );
        assert!((rf - alpha).abs() < band, "α = {alpha}: failed {rf}");
        assert!(rr <= alpha + band, "α = {alpha}: removed {rr}");
    }
}

/// Ω / r on clean data averages to 1 within 3 standard errors (`√(2 / (r N))`, N = 2000,
/// r = 14: ±0.025; measured 0.994); with the declared σ 3× too small it is ≈ 9 and the fit fails
/// (snooping removes up to three angles, and still fails), and the a-posteriori
/// covariance is then ≈ 9× the a-priori one.
#[test]
fn the_variance_factor_is_one_on_clean_data_and_nine_for_a_third_of_the_sigma() {
    let tx = FanTransmitter::typical();
    let nominal = rig_targets();
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let trials = 2000;
    let mut sum = 0.0;
    for _ in 0..trials {
        let truth = random_pose(&mut rng);
        let obs = observe(&tx, &truth, &nominal, Some((&mut rng, SIGMA_THETA)));
        let given = perturbed(&mut rng, &nominal);
        let mut keep = noisy_options();
        keep.reject_gross_errors = false;
        let rep = resect(&tx, &given, &obs, &keep).unwrap();
        sum += rep.fit.variance_factor;
    }
    let mean = sum / trials as f64;
    let se = (2.0 / (14.0 * trials as f64)).sqrt();
    eprintln!("mean Ω/r {mean} ± {se}");
    assert!((mean - 1.0).abs() < 3.0 * se, "mean Ω/r {mean}");

    // σ 3× too small: Ω / r = 9 on average (3 standard errors: ±0.72 over 200
    // trials); the test fails unless Ω falls below a ninth of its 99.9 % point,
    // P(χ²₁₄ < 36.1 / 9) = 0.4 % — and snooping, which may remove up to three angles,
    // rescues few more (measured: mean Ω/r 9.30; 200 of 200 fail, 199 of 200 after
    // snooping).
    let small = ResectionOptions {
        scan_angle_sigma: SIGMA_THETA / 3.0,
        target_sigma: SIGMA_TARGET / 3.0,
        ..ResectionOptions::default()
    };
    let mut keep = small;
    keep.reject_gross_errors = false;
    let (trials, mut sum, mut failed, mut failed_snooping) = (200, 0.0, 0, 0);
    for _ in 0..trials {
        let truth = random_pose(&mut rng);
        let obs = observe(&tx, &truth, &nominal, Some((&mut rng, SIGMA_THETA)));
        let given = perturbed(&mut rng, &nominal);
        let all = resect(&tx, &given, &obs, &keep).unwrap();
        sum += all.fit.variance_factor;
        failed += usize::from(!all.fit.passed);
        let post = all.covariance_posterior();
        assert!((post[(0, 0)] / all.covariance[(0, 0)] - all.fit.variance_factor).abs() < 1e-9);
        let rep = resect(&tx, &given, &obs, &small).unwrap();
        if !rep.fit.passed {
            failed_snooping += 1;
            assert!(rep.fit.p_value < 1e-3);
            assert!(rep.worst.is_some());
        }
    }
    let mean = sum / trials as f64;
    eprintln!("σ/3: mean Ω/r {mean}, failed {failed}, with snooping {failed_snooping} of {trials}");
    assert!(
        (mean - 9.0).abs() < 3.0 * 9.0 * (2.0 / (14.0 * trials as f64)).sqrt(),
        "{mean}"
    );
    assert!(
        // P(pass) ≈ 0.4 % per trial: ~199.2 of 200 expected to fail.
        failed >= 197 && failed_snooping >= 196,
        "{failed}, {failed_snooping}"
    );
}

/// The transmitter model with one fan's side (`sign`) or tilt flipped: the data do not
/// fit it. Every resection ends in an error or a failed model test — never a pose
/// that passes. (Measured: of 60, 35 errors — a target out of the wrong fan's reach —
/// and 25 failed fits.)
#[test]
fn a_flipped_fan_never_passes() {
    let deg = PI / 180.0;
    let good = FanTransmitter::typical();
    let [f1, f2] = *good.fan_planes();
    let side = FanTransmitter::new([
        f1,
        FanPlane::from_normal(*f2.normal(), f2.offset(), -1.0).unwrap(),
    ]);
    let tilt = FanTransmitter::new([
        f1,
        FanPlane::typical(90.0 * deg, 30.0 * deg, -0.002).unwrap(),
    ]);
    let nominal = rig_targets();
    let mut rng = ChaCha8Rng::seed_from_u64(44);
    let (mut errors, mut failed) = (0, 0);
    for (name, wrong) in [("side", &side), ("tilt", &tilt)] {
        for trial in 0..30 {
            let truth = random_pose(&mut rng);
            let obs = observe(&good, &truth, &nominal, Some((&mut rng, SIGMA_THETA)));
            match resect(wrong, &nominal, &obs, &scan_options()) {
                Ok(rep) => {
                    assert!(!rep.fit.passed, "{name} trial {trial}: {}", rep.fit);
                    assert!(rep.worst.is_some());
                    failed += 1;
                }
                Err(_) => errors += 1,
            }
        }
    }
    eprintln!("flipped fan: {errors} errors, {failed} failed fits");
}

/// Reliability: the redundancy numbers of the used angles sum to the redundancy, each
/// lies in [0, 1], and the minimal detectable bias is `δ₀ σ / √r_i` with
/// `δ₀ = z_{1−α₀/2} + z_γ` (scan-angle noise only: uncorrelated weights).
#[test]
fn redundancy_numbers_and_minimal_detectable_biases() {
    let tx = FanTransmitter::typical();
    let nominal = rig_targets();
    let mut rng = ChaCha8Rng::seed_from_u64(45);
    let truth = random_pose(&mut rng);
    let obs = observe(&tx, &truth, &nominal, Some((&mut rng, SIGMA_THETA)));
    let rep = resect(&tx, &nominal, &obs, &scan_options()).unwrap();
    assert!(rep.fit.passed && rep.worst.is_none() && rep.gross_errors.is_empty());
    let sum: f64 = rep.residuals.iter().map(|r| r.redundancy_number).sum();
    assert!((sum - 14.0).abs() < 1e-9, "Σ r_i = {sum}");
    // 20 angles and 10 two-angle targets: 30 candidates.
    let a0 = wmps::quality::item_significance(1e-3, 30);
    for r in &rep.residuals {
        assert!(r.redundancy_number > 0.0 && r.redundancy_number <= 1.0);
        let mdb = wmps::quality::minimal_detectable_bias(SIGMA_THETA, r.redundancy_number, a0, 0.8);
        assert!((r.mdb - mdb).abs() < 1e-9 * mdb, "{} vs {mdb}", r.mdb);
        assert!((r.w - r.angle / SIGMA_THETA / r.redundancy_number.sqrt()).abs() < 1e-6);
    }
    // The ten targets of the rig: every MDB between 4σ and 10σ.
    let worst = rep.residuals.iter().map(|r| r.mdb).fold(0.0, f64::max);
    assert!(
        worst < 10.0 * SIGMA_THETA && worst > 4.0 * SIGMA_THETA,
        "{worst}"
    );
}

/// Targets near a line (within ±2.5 cm of it, ten of them 3–8 m away): the normal
/// matrix is weak (its scaled conditioning is ~1e-2: one combination of the pose is
/// determined 100× worse than any parameter alone), and the σ says so honestly — the
/// mean NEES over the solves is 6 within 3 standard errors (`√(12 / n)`). Measured
/// (seed 95, 200 trials): none refused, mean NEES ≈ 6.0. (At ±2.5 mm, conditioning
/// ~1e-3, most are refused by the linear start and the rest give a mean NEES of ≈ 8:
/// the linearisation starts to show; it is not tested.)
#[test]
fn nearly_collinear_targets_give_an_honest_sigma() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(95);
    let (mut sum, mut n, mut refused) = (0.0, 0usize, 0usize);
    for _ in 0..200 {
        let truth = random_pose(&mut rng);
        let o = truth.inverse().translation;
        let targets: Vec<Target> = (0..10)
            .map(|i| {
                let jitter = Vector3::new(
                    rng.random::<f64>() - 0.5,
                    rng.random::<f64>() - 0.5,
                    rng.random::<f64>() - 0.5,
                ) * 0.05;
                let p =
                    o + Vector3::new(3.0 + 0.5 * i as f64, 1.0 + 0.3 * i as f64, 0.1 * i as f64);
                Target {
                    id: format!("L{i}"),
                    position: Point::from_nalgebra(p + jitter),
                }
            })
            .collect();
        let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
        match resect(&tx, &targets, &obs, &scan_options()) {
            Ok(r) => {
                assert!(r.normal_conditioning < 0.1, "{}", r.normal_conditioning);
                if r.fit.passed {
                    let e = pose_error(&truth, &r.pose);
                    sum += e.dot(&(r.covariance.try_inverse().unwrap() * e));
                    n += 1;
                }
            }
            Err(ResectionError::DegenerateGeometry { .. }) => refused += 1,
            Err(e) => panic!("{e}"),
        }
    }
    let mean = sum / n as f64;
    eprintln!("nearly collinear: {n} passing, {refused} refused, mean NEES {mean}");
    assert!(n >= 150, "{n} passing, {refused} refused");
    assert!(
        (mean - 6.0).abs() < 3.0 * (12.0 / n as f64).sqrt(),
        "mean NEES {mean}"
    );
}

/// Exactly collinear targets with the linear start's threshold turned off: the normal
/// matrix at whatever pose the refinement reaches is singular to rounding, and the
/// solve is refused (`DegenerateGeometry`, with the measured conditioning below its
/// threshold — at least `MIN_NORMAL_CONDITIONING` for the normal matrix) rather than
/// reported with a σ of 1e10 rad. Exactly
/// coplanar targets, which do determine the pose, are solved with an honest σ or
/// refused; never passed with a wrong pose.
#[test]
fn degenerate_sets_are_refused_even_without_the_linear_threshold() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(94);
    let opts = ResectionOptions {
        degeneracy_threshold: 0.0,
        ..scan_options()
    };
    for _ in 0..20 {
        let truth = random_pose(&mut rng);
        let o = truth.inverse().translation;
        let line: Vec<Target> = (0..8)
            .map(|i| Target {
                id: format!("L{i}"),
                position: Point::from_nalgebra(
                    o + Vector3::new(3.0 + i as f64, 1.0 + 0.5 * i as f64, 0.2 * i as f64),
                ),
            })
            .collect();
        let obs = observe(&tx, &truth, &line, Some((&mut rng, SIGMA_THETA)));
        match resect(&tx, &line, &obs, &opts) {
            Err(ResectionError::DegenerateGeometry {
                value, threshold, ..
            }) => assert!(value < threshold || value.is_nan()),
            Err(e) => panic!("{e}"),
            Ok(r) => panic!(
                "collinear targets gave a pose: conditioning {:e}, σ {:e} rad",
                r.normal_conditioning,
                r.covariance[(0, 0)].sqrt()
            ),
        }
        let plane: Vec<Target> = random_targets(&mut rng, &truth, 10)
            .into_iter()
            .map(|mut t| {
                let mut p = *t.position.coords();
                p.z = o.z + 0.4;
                t.position = Point::from_nalgebra(p);
                t
            })
            .collect();
        let obs = observe(&tx, &truth, &plane, Some((&mut rng, SIGMA_THETA)));
        match resect(&tx, &plane, &obs, &opts) {
            Ok(r) if r.fit.passed => {
                let e = pose_error(&truth, &r.pose);
                let chi2 = e.dot(&(r.covariance.try_inverse().unwrap() * e));
                assert!(chi2 < 30.0, "coplanar: χ² {chi2}, {}", r.fit);
            }
            Ok(_) | Err(ResectionError::DegenerateGeometry { .. }) => {}
            Err(ResectionError::Unreachable { .. }) => {}
            Err(e) => panic!("{e}"),
        }
    }
}

/// Experiment: the normal matrix's scaled conditioning on random, nearly coplanar and
/// nearly collinear sets, and what the solve does.
#[test]
#[ignore = "experiment: prints normal_conditioning"]
fn normal_conditioning_distribution() {
    let tx = FanTransmitter::typical();
    let mut rng = ChaCha8Rng::seed_from_u64(96);
    for case in ["random", "plane", "line(5cm)", "line(5mm)", "sector"] {
        let mut v = Vec::new();
        let mut errs = std::collections::BTreeMap::new();
        let mut worst_chi2: f64 = 0.0;
        let (mut sum_chi2, mut n_pass) = (0.0, 0);
        for _ in 0..300 {
            let truth = random_pose(&mut rng);
            let mut targets = random_targets(&mut rng, &truth, 10);
            let o = truth.inverse().translation;
            for (i, t) in targets.iter_mut().enumerate() {
                let mut p = *t.position.coords();
                match case {
                    "plane" => p.z = 0.3 + 1e-4 * rng.random::<f64>(),
                    "line(5cm)" | "line(5mm)" => {
                        let s = if case == "line(5cm)" { 0.05 } else { 0.005 };
                        p =
                            o + Vector3::new(
                                3.0 + 0.5 * i as f64,
                                1.0 + 0.3 * i as f64,
                                0.1 * i as f64,
                            ) + Vector3::new(
                                rng.random::<f64>() - 0.5,
                                rng.random::<f64>() - 0.5,
                                rng.random::<f64>() - 0.5,
                            ) * s;
                    }
                    "sector" => {
                        let az = 0.3 * i as f64 / 10.0;
                        let rho = 4.0 + i as f64 * 0.3;
                        p = o + Vector3::new(
                            rho * az.cos(),
                            rho * az.sin(),
                            (rng.random::<f64>() - 0.5) * 2.0,
                        );
                    }
                    _ => {}
                }
                t.position = Point::from_nalgebra(p);
            }
            let obs = observe(&tx, &truth, &targets, Some((&mut rng, SIGMA_THETA)));
            match resect(&tx, &targets, &obs, &scan_options()) {
                Ok(r) => {
                    v.push(r.normal_conditioning);
                    let e = pose_error(&truth, &r.pose);
                    let chi2 = e.dot(&(r.covariance.try_inverse().unwrap() * e));
                    if r.fit.passed {
                        worst_chi2 = worst_chi2.max(chi2);
                        sum_chi2 += chi2;
                        n_pass += 1;
                    }
                }
                Err(e) => {
                    *errs
                        .entry(format!("{e}").chars().take(90).collect::<String>())
                        .or_insert(0) += 1
                }
            }
        }
        v.sort_by(|a, b| a.total_cmp(b));
        if v.is_empty() {
            eprintln!("{case}: none ok, {errs:?}");
        } else {
            eprintln!("{case}: ok {} min {:.2e} median {:.2e}, passing {n_pass}: mean χ² {:.2}, worst {worst_chi2:.1}; {errs:?}", v.len(), v[0], v[v.len() / 2], sum_chi2 / n_pass as f64);
        }
    }
}

/// The three-fan head of the examples: ζ = 0°, 120°, 240°, τ = +30°, −30°, +20°.
fn three_fans() -> wmps::sensors::MultiFanTransmitter {
    let deg = PI / 180.0;
    wmps::sensors::MultiFanTransmitter::new(vec![
        FanPlane::typical(0.0, 30.0 * deg, 0.003).unwrap(),
        FanPlane::typical(120.0 * deg, -30.0 * deg, -0.002).unwrap(),
        FanPlane::typical(240.0 * deg, 20.0 * deg, 0.001).unwrap(),
    ])
    .unwrap()
}

fn observe_three(
    tx: &wmps::sensors::MultiFanTransmitter,
    pose: &Pose<H, T>,
    targets: &[Target],
    mut noise: Option<&mut ChaCha8Rng>,
) -> Vec<wmps::network::MultiFanObservation> {
    use wmps::sensors::SweepModel;
    let nd = Normal::new(0.0, SIGMA_THETA).unwrap();
    targets
        .iter()
        .enumerate()
        .map(|(k, tg)| {
            let p = pose.transform(tg.position.coords());
            let angles = (0..3)
                .map(|m| {
                    let a = SweepModel::scan_angle(tx, m, &p).ok()?;
                    Some(match noise.as_deref_mut() {
                        Some(rng) => (a + nd.sample(rng)).rem_euclid(TAU),
                        None => a,
                    })
                })
                .collect();
            wmps::network::MultiFanObservation { target: k, angles }
        })
        .collect()
}

#[test]
fn three_fan_transmitter_is_resected_exactly_without_noise() {
    let tx = three_fans();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    for _ in 0..20 {
        let truth = Pose::new(
            Rotation::from_euler_zyx(
                rng.random_range(-0.05..0.05),
                rng.random_range(-0.05..0.05),
                rng.random_range(0.0..TAU),
            ),
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                0.1,
            ),
        );
        let targets = random_targets(&mut rng, &truth, 8);
        let obs = observe_three(&tx, &truth, &targets, None);
        let rep = resect(&tx, &targets, &obs, &ResectionOptions::default()).unwrap();
        assert!(rep.is_trusted(), "{}", rep.fit);
        assert!(rep.pose.rotation.angle_to(&truth.rotation) < 1e-9);
        assert!((rep.pose.translation - truth.translation).norm() < 1e-9);
        let angles: usize = obs.iter().map(|o| o.angles.iter().flatten().count()).sum();
        assert_eq!(rep.fit.redundancy, angles - 6);
        assert!(rep.residuals.iter().any(|r| r.fan == 2));
    }
}

/// Seeded: 200 noisy resections of the three-fan head with target noise: mean NEES
/// (6 dof) within 4σ of 6; model test failures at most 3 (α = 0.1 %); and a 12σ error
/// in a third-fan angle is named (target and fan 3) and removed.
#[test]
fn three_fan_resection_spread_and_snooping() {
    let tx = three_fans();
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let opts = ResectionOptions {
        target_sigma: 25e-6,
        ..ResectionOptions::default()
    };
    let n = 200;
    let (mut nees, mut failed, mut named) = (0.0, 0, 0);
    for i in 0..n {
        let truth = Pose::new(
            Rotation::from_euler_zyx(0.02, -0.01, rng.random_range(0.0..TAU)),
            Vector3::new(0.3, -0.2, 0.05),
        );
        let mut targets = random_targets(&mut rng, &truth, 10);
        let mut obs = observe_three(&tx, &truth, &targets, Some(&mut rng));
        // The targets as measured: 25 µm per coordinate.
        let nt = Normal::new(0.0, opts.target_sigma).unwrap();
        for t in targets.iter_mut() {
            let p = t.position.coords()
                + Vector3::new(
                    nt.sample(&mut rng),
                    nt.sample(&mut rng),
                    nt.sample(&mut rng),
                );
            t.position = Point::from_nalgebra(p);
        }
        let rep = resect(&tx, &targets, &obs, &opts).unwrap();
        failed += usize::from(!rep.fit.passed);
        let d = truth.rotation.local(&rep.pose.rotation);
        let e = rep.pose.translation - truth.translation;
        let x = Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z);
        nees += x.dot(&(rep.covariance.try_inverse().unwrap() * x));
        if i % 10 == 0 {
            let k = i % 7;
            if let Some(a) = obs[k].angles[2].as_mut() {
                *a = (*a + 12.0 * SIGMA_THETA).rem_euclid(TAU);
                let rep = resect(&tx, &targets, &obs, &opts).unwrap();
                let g = &rep.gross_errors[0];
                assert!(g.removed && g.target == k && g.fan == Some(2), "{g}");
                assert!(g.to_string().contains("fan 3"), "{g}");
                assert!(rep.fit.passed);
                named += 1;
            }
        }
    }
    let mean = nees / n as f64;
    eprintln!("three fans: mean NEES {mean:.3} (6 expected), {failed} of {n} model tests failed, {named} gross errors named");
    assert!(
        (mean - 6.0).abs() < 4.0 * (12.0 / n as f64).sqrt(),
        "mean NEES {mean}"
    );
    assert!(failed <= 3);
    assert!(named >= 15);
}

#[test]
fn too_many_fans_and_a_missing_fan_are_errors() {
    let deg = PI / 180.0;
    let fans: Vec<FanPlane> = (0..5)
        .map(|i| FanPlane::typical(i as f64 * 72.0 * deg, 25.0 * deg, 0.0).unwrap())
        .collect();
    let five = wmps::sensors::MultiFanTransmitter::new(fans).unwrap();
    let (_, targets, obs, _) = clean_case(3, 8);
    assert_eq!(
        resect(&five, &targets, &obs, &ResectionOptions::default()).unwrap_err(),
        ResectionError::TooManyFans { count: 5, max: 4 }
    );
    let tx = three_fans();
    let mut o = observe_three(&tx, &Pose::identity(), &targets, None);
    o[0].angles.push(Some(1.0));
    let e = resect(&tx, &targets, &o, &ResectionOptions::default()).unwrap_err();
    assert_eq!(
        e,
        ResectionError::Sensor(SensorError::NoSuchFan { fan: 3, count: 3 })
    );
}

// ---------------------------------------------------------------------------------------
// The resection kernel against an independent slow reference.
//
// Tolerance rule (issue 10, "Speed", 2026-12-17): the fast kernel may change the order of
// floating-point operations, so it is held not to its own earlier bits but to an
// independent reference written here with plain nalgebra dynamic matrices (the stacked
// Jacobian, the dense n×n weight and cofactor matrices, Gauss–Newton to convergence), on
// ≥ 25 seeded scenarios (flat fans, Lighthouse v2 with gibbous terms, three fans, a
// custom transmitter model; with and without gross errors):
// - pose and covariance within 1e-9 relative (or 1e-12 absolute in their units);
// - residuals within 1e-6·σ_θ absolute; w-tests, redundancy numbers and MDBs within
//   1e-9 relative (1e-9 absolute where near zero); the model test's Ω and p within
//   1e-9 relative;
// - the injected gross error named and removed (and nothing removed on clean data).
// ---------------------------------------------------------------------------------------

/// A flat-fan transmitter behind the trait only: no `flat_fans`, no `local_plane`, so
/// the solve takes the model kernel with fitted planes (a custom model's path).
struct OpaqueFans(FanTransmitter);

impl SweepModel for OpaqueFans {
    fn fan_count(&self) -> usize {
        2
    }
    fn scan_angle_sigma(&self) -> f64 {
        self.0.scan_angle_sigma()
    }
    fn scan_angle(&self, m: usize, p: &Vector3<f64>) -> Result<f64, SensorError> {
        SweepModel::scan_angle(&self.0, m, p)
    }
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        self.0.scan_angle_with_gradient(m, p)
    }
}

/// One used scan angle of the reference: target index, fan, observed angle.
#[derive(Clone, Copy)]
struct RefAngle {
    target: usize,
    fan: usize,
    theta: f64,
}

/// The reference's results at its converged pose.
struct Reference {
    rotation: nalgebra::Matrix3<f64>,
    translation: Vector3<f64>,
    covariance: nalgebra::DMatrix<f64>,
    /// Per used angle: residual, w, redundancy number, √(W Q_v W)_ii.
    residual: Vec<f64>,
    w: Vec<f64>,
    redundancy: Vec<f64>,
    wqw: Vec<f64>,
    omega: f64,
    /// Testable angles plus targets with two or more testable angles.
    candidates: usize,
}

fn wrap_pi(x: f64) -> f64 {
    let y = x.rem_euclid(TAU);
    if y > PI {
        y - TAU
    } else {
        y
    }
}

/// The stacked residuals, Jacobian (n×6, `R ← exp([δ]×) R`, `t ← t + ε`) and dense
/// weight matrix at a pose.
fn stacked(
    model: &dyn SweepModel,
    targets: &[Target],
    used: &[RefAngle],
    r: &nalgebra::Matrix3<f64>,
    t: &Vector3<f64>,
    var_theta: f64,
    var_p: f64,
) -> (
    nalgebra::DVector<f64>,
    nalgebra::DMatrix<f64>,
    nalgebra::DMatrix<f64>,
) {
    use nalgebra::{DMatrix, DVector};
    let n = used.len();
    let mut v = DVector::zeros(n);
    let mut j = DMatrix::zeros(n, 6);
    let mut g = DMatrix::zeros(n, 3);
    for (i, a) in used.iter().enumerate() {
        let q = r * targets[a.target].position.coords();
        let (th, grad) = model.scan_angle_with_gradient(a.fan, &(q + t)).unwrap();
        v[i] = wrap_pi(a.theta - th);
        let qg = q.cross(&grad);
        for c in 0..3 {
            j[(i, c)] = qg[c];
            j[(i, 3 + c)] = grad[c];
            g[(i, c)] = grad[c];
        }
    }
    // C = σ_θ² I + σ_p² G Gᵀ within a target (∂θ/∂p_H = g R, and R Rᵀ = I).
    let mut c = DMatrix::identity(n, n) * var_theta;
    for i in 0..n {
        for k in 0..n {
            if used[i].target == used[k].target {
                c[(i, k)] += var_p * g.row(i).dot(&g.row(k));
            }
        }
    }
    (v, j, c.try_inverse().unwrap())
}

/// Gauss–Newton from `start` to convergence, then the statistics, all dense.
fn reference_solution(
    model: &dyn SweepModel,
    targets: &[Target],
    used: &[RefAngle],
    start: &Pose<H, T>,
    opts: &ResectionOptions,
) -> Reference {
    use nalgebra::DMatrix;
    let (vt, vp) = (opts.scan_angle_sigma.powi(2), opts.target_sigma.powi(2));
    let mut r = *start.rotation.matrix();
    let mut t = start.translation;
    for _ in 0..30 {
        let (v, j, w) = stacked(model, targets, used, &r, &t, vt, vp);
        let n = j.transpose() * &w * &j;
        let dx = n.try_inverse().unwrap() * (j.transpose() * &w * &v);
        r = *Rotation::<T, T>::exp(&Vector3::new(dx[0], dx[1], dx[2])).matrix() * r;
        t += Vector3::new(dx[3], dx[4], dx[5]);
        if dx.norm() < 1e-15 {
            break;
        }
    }
    let (v, j, w) = stacked(model, targets, used, &r, &t, vt, vp);
    let n_inv = (j.transpose() * &w * &j).try_inverse().unwrap();
    let q_v = w.clone().try_inverse().unwrap() - &j * &n_inv * j.transpose();
    let wv = &w * &v;
    let wqw: DMatrix<f64> = &w * &q_v * &w;
    let qw = &q_v * &w;
    let n = used.len();
    let mut out = Reference {
        rotation: r,
        translation: t,
        covariance: n_inv,
        residual: v.iter().copied().collect(),
        w: (0..n).map(|i| wv[i] / wqw[(i, i)].sqrt()).collect(),
        redundancy: (0..n).map(|i| qw[(i, i)]).collect(),
        wqw: (0..n).map(|i| wqw[(i, i)].sqrt()).collect(),
        omega: v.dot(&wv),
        candidates: 0,
    };
    let mut per_target = std::collections::BTreeMap::<usize, usize>::new();
    for (i, a) in used.iter().enumerate() {
        if wqw[(i, i)] > 1e-10 * w[(i, i)] {
            out.candidates += 1;
            *per_target.entry(a.target).or_default() += 1;
        }
    }
    out.candidates += per_target.values().filter(|&&k| k >= 2).count();
    out
}

fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + abs
}

/// A seeded scenario: the model, its targets, the observations (as `angles[k][m]`), the
/// truth and the injected gross error `(target, fan)`.
struct Scenario {
    name: String,
    model: Box<dyn SweepModel>,
    targets: Vec<Target>,
    angles: Vec<Vec<Option<f64>>>,
    truth: Pose<H, T>,
    gross: Option<(usize, usize)>,
}

fn lighthouse_model() -> wmps::sensors::LighthouseV2 {
    use wmps::sensors::{LighthouseV2, SweepCalibration};
    LighthouseV2::new([
        SweepCalibration::new(-0.004, 0.002, 1.1, 0.003),
        SweepCalibration::new(0.005, -0.001, -0.4, -0.002),
    ])
    .unwrap()
}

fn scenario(kind: usize, seed: u64, gross: bool) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
    let model: Box<dyn SweepModel> = match kind {
        0 => Box::new(FanTransmitter::typical()),
        1 => Box::new(lighthouse_model()),
        2 => Box::new(three_fans()),
        _ => Box::new(OpaqueFans(FanTransmitter::typical())),
    };
    let k = 8 + (seed as usize % 5);
    let (truth, targets) = if kind == 1 {
        // In the station's field of view: azimuth ±60°, elevation ±35°, 1.5–6 m.
        let truth = Pose::new(
            Rotation::from_euler_zyx(
                0.1 * rng.random::<f64>(),
                -0.1 * rng.random::<f64>(),
                rng.random::<f64>() * TAU,
            ),
            Vector3::new(rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5, 0.2),
        );
        let targets = (0..k)
            .map(|i| {
                let az = (-60.0 + 120.0 * (i as f64 + rng.random::<f64>()) / k as f64).to_radians();
                let el = ((rng.random::<f64>() - 0.5) * 70.0).to_radians();
                let rho = 1.5 + 4.5 * rng.random::<f64>();
                let p_t = Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin()) * rho;
                let p_h = truth.rotation.matrix().transpose() * (p_t - truth.translation);
                Target {
                    id: format!("L{i:02}"),
                    position: Point::from_nalgebra(p_h),
                }
            })
            .collect();
        (truth, targets)
    } else {
        let truth = random_pose(&mut rng);
        let targets = random_targets(&mut rng, &truth, k);
        (truth, targets)
    };
    let nd = Normal::new(0.0, SIGMA_THETA).unwrap();
    let nf = model.fan_count();
    let mut angles: Vec<Vec<Option<f64>>> = targets
        .iter()
        .map(|tg| {
            let p = truth.transform(tg.position.coords());
            (0..nf)
                .map(|m| {
                    let a = model.scan_angle(m, &p).ok()?;
                    Some((a + nd.sample(&mut rng)).rem_euclid(TAU))
                })
                .collect()
        })
        .collect();
    let gross = gross.then(|| {
        let kk = rng.random_range(0..k);
        let m = (0..nf).find(|&m| angles[kk][m].is_some()).unwrap();
        let a = angles[kk][m].as_mut().unwrap();
        *a = (*a + 40.0 * SIGMA_THETA).rem_euclid(TAU);
        (kk, m)
    });
    Scenario {
        name: format!("kind {kind} seed {seed} gross {gross:?}"),
        model,
        targets,
        angles,
        truth,
        gross,
    }
}

#[test]
fn resection_matches_a_dense_reference() {
    let opts = noisy_options();
    let tight = ResectionOptions {
        step_tolerance: 1e-10,
        ..opts
    };
    let mut checked = 0;
    for kind in 0..4 {
        for seed in 0..8u64 {
            let sc = scenario(kind, seed, seed % 2 == 1);
            let obs: Vec<wmps::network::MultiFanObservation> = sc
                .angles
                .iter()
                .enumerate()
                .map(|(k, a)| wmps::network::MultiFanObservation {
                    target: k,
                    angles: a.clone(),
                })
                .collect();
            // At the default options: the decisions (and, printed, the iteration
            // counts, to compare between versions of the kernel).
            let rep = resect(&*sc.model, &sc.targets, &obs, &opts).unwrap();
            let name = &sc.name;
            // Decisions: on clean data nothing removed; the injected error named first
            // and removed.
            let removed: Vec<_> = rep.gross_errors.iter().filter(|g| g.removed).collect();
            match sc.gross {
                Some((k, m)) => {
                    let g = removed
                        .first()
                        .unwrap_or_else(|| panic!("{name}: not found"));
                    assert_eq!(g.target, k, "{name}");
                    assert!(g.fan == Some(m) || g.fan.is_none(), "{name}: {g}");
                }
                None => assert!(removed.is_empty(), "{name}: {removed:?}"),
            }
            println!(
                "{name}: iterations {}, passed {}, removed {:?}, termination {:?}",
                rep.iterations,
                rep.fit.passed,
                removed
                    .iter()
                    .map(|g| (g.target, g.fan))
                    .collect::<Vec<_>>(),
                rep.termination
            );
            // The numbers at a step tolerance of 1e-10 rad (the default 1e-8 stops
            // within one short step of the optimum, where the covariance of the last
            // evaluation differs from the optimum's by ~1e-9 relative: the comparison is
            // of the kernel's arithmetic, not of where the stopping rule stops). Not
            // tighter: a model's scan angle (the model kernel, kind 3) is noisy in its
            // last bits, and below ~1e-11 rad the damped steps wander in that noise
            // until the iteration limit.
            let decisions: Vec<_> = removed.iter().map(|g| (g.target, g.fan)).collect();
            let rep = resect(&*sc.model, &sc.targets, &obs, &tight).unwrap();
            let again: Vec<_> = rep
                .gross_errors
                .iter()
                .filter(|g| g.removed)
                .map(|g| (g.target, g.fan))
                .collect();
            assert_eq!(decisions, again, "{name}");
            assert!(
                matches!(rep.termination, Termination::StepSmall { .. }),
                "{name}: {:?}",
                rep.termination
            );
            // The reference on the angles the report used.
            let used: Vec<RefAngle> = rep
                .residuals
                .iter()
                .filter(|r| r.used)
                .map(|r| RefAngle {
                    target: r.target,
                    fan: r.fan,
                    theta: sc.angles[r.target][r.fan].unwrap(),
                })
                .collect();
            let re = reference_solution(&*sc.model, &sc.targets, &used, &sc.truth, &opts);
            let rm = rep.pose.rotation.matrix();
            for i in 0..3 {
                for j in 0..3 {
                    let (a, b) = (rm[(i, j)], re.rotation[(i, j)]);
                    assert!(
                        close(a, b, 1e-9, 1e-12),
                        "{name}: R {a} {b} ({:?}, {} iterations)",
                        rep.termination,
                        rep.iterations
                    );
                }
                let (a, b) = (rep.pose.translation[i], re.translation[i]);
                assert!(
                    close(a, b, 1e-9, 1e-12),
                    "{name}: t {a} {b} ({:?})",
                    rep.termination
                );
            }
            for i in 0..6 {
                for j in 0..6 {
                    let scale = (re.covariance[(i, i)] * re.covariance[(j, j)]).sqrt();
                    let d = (rep.covariance[(i, j)] - re.covariance[(i, j)]).abs();
                    assert!(d <= 1e-9 * scale, "{name}: covariance ({i}, {j}) {d:e}");
                }
            }
            let alpha = opts.tests.significance;
            let delta0 = wmps::quality::minimal_detectable_bias(
                1.0,
                1.0,
                wmps::quality::item_significance(alpha, re.candidates),
                opts.tests.power,
            );
            let fit = wmps::quality::ModelTest::new(re.omega, used.len() - 6, alpha);
            assert!(
                close(rep.fit.weighted_sum, fit.weighted_sum, 1e-9, 0.0),
                "{name}: Ω"
            );
            assert!(
                close(rep.fit.p_value, fit.p_value, 1e-9, 1e-300),
                "{name}: p"
            );
            assert_eq!(rep.fit.passed, fit.passed, "{name}");
            for (i, r) in rep.residuals.iter().filter(|r| r.used).enumerate() {
                let ctx = format!("{name}: target {} fan {}", r.target, r.fan);
                assert!(
                    (r.angle - re.residual[i]).abs() <= 1e-6 * SIGMA_THETA,
                    "{ctx}: v"
                );
                assert!(
                    close(r.w, re.w[i], 1e-9, 1e-9),
                    "{ctx}: w {} {}",
                    r.w,
                    re.w[i]
                );
                assert!(
                    close(r.redundancy_number, re.redundancy[i], 1e-9, 1e-9),
                    "{ctx}: redundancy {} {}",
                    r.redundancy_number,
                    re.redundancy[i]
                );
                let mdb = delta0 / re.wqw[i];
                assert!(close(r.mdb, mdb, 1e-9, 0.0), "{ctx}: MDB {} {mdb}", r.mdb);
            }
            checked += 1;
        }
    }
    assert!(checked >= 25);
}
