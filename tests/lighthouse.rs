//! The Lighthouse v2 base station and the sweep-model trait, through the public API:
//! agreement with the committed reference vectors (cflib's ideal sweeps and the
//! Crazyflie firmware's LH2 model, from `scripts/lighthouse_reference.py`), the analytic
//! gradient against finite differences, reachability errors, the local plane, and the
//! flat-fan models behind the same trait.

use nalgebra::Vector3;
use proptest::prelude::*;
use serde_json::Value;
use std::f64::consts::{PI, TAU};
use wmps::sensors::{
    FanPlane, FanTransmitter, FieldOfView, LighthouseV2, MultiFanTransmitter, SensorError,
    SweepCalibration, SweepModel,
};

fn wrapped(d: f64) -> f64 {
    let d = d.rem_euclid(TAU);
    if d > PI {
        d - TAU
    } else {
        d
    }
}

fn vectors() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/lighthouse_v2_vectors.json"
    ))
    .expect("the reference vectors are committed");
    serde_json::from_str(&text).expect("valid JSON")
}

fn point(v: &Value) -> Vector3<f64> {
    let a: Vec<f64> = serde_json::from_value(v.clone()).unwrap();
    Vector3::new(a[0], a[1], a[2])
}

fn station(v: &Value) -> LighthouseV2 {
    let sweeps: Vec<SweepCalibration> = serde_json::from_value(v["sweeps"].clone()).unwrap();
    LighthouseV2::from_sweeps(&sweeps).unwrap()
}

#[test]
fn reference_vectors_agree_to_1e_12_rad() {
    let v = vectors();
    let fov = FieldOfView::default();
    assert_eq!(
        v["field_of_view"]["half_azimuth"].as_f64(),
        Some(fov.half_azimuth)
    );
    assert_eq!(
        v["field_of_view"]["half_elevation"].as_f64(),
        Some(fov.half_elevation)
    );
    let stations = v["stations"].as_array().unwrap();
    assert_eq!(stations.len(), 5);
    let mut checked = 0;
    for st in stations {
        let lh = station(st);
        for case in st["cases"].as_array().unwrap() {
            let p = point(&case["point"]);
            let want: Vec<f64> = serde_json::from_value(case["angles"].clone()).unwrap();
            for (m, w) in want.iter().enumerate() {
                let got = lh.scan_angle(m, &p).unwrap();
                assert!((0.0..TAU).contains(&got));
                let (a, _) = lh.scan_angle_with_gradient(m, &p).unwrap();
                assert_eq!(a, got);
                assert!(
                    wrapped(got - w).abs() < 1e-12,
                    "station {}, sweep {}, point {p:?}: {got} vs {w}",
                    st["name"],
                    m + 1
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 5 * 45 * 2);
}

#[test]
fn refused_reference_points_are_errors_naming_the_sweep() {
    let v = vectors();
    let lh = LighthouseV2::ideal();
    for case in v["refused"].as_array().unwrap() {
        let p = point(&case["point"]);
        for m in 0..2 {
            let e = lh.scan_angle(m, &p).unwrap_err();
            match case["error"].as_str().unwrap() {
                "outside_field_of_view" => {
                    assert!(
                        matches!(e, SensorError::OutsideFieldOfView { sweep, .. } if sweep == m)
                    )
                }
                "on_rotor_axis" => {
                    assert!(matches!(e, SensorError::SweepUnreachable { sweep, .. } if sweep == m))
                }
                other => panic!("unknown case {other}"),
            }
            assert!(
                e.to_string().starts_with(&format!("sweep {}:", m + 1)),
                "{e}"
            );
            assert!(lh.scan_angle_with_gradient(m, &p).is_err());
        }
    }
}

#[test]
fn asin_beyond_one_and_bad_input_are_errors() {
    // With the field of view opened to the zenith, a point 70° up is beyond the 30° planes.
    let wide = LighthouseV2::ideal()
        .with_field_of_view(FieldOfView {
            half_azimuth: PI,
            half_elevation: PI / 2.0,
        })
        .unwrap();
    let p = Vector3::new(1.0, 0.0, 70f64.to_radians().tan());
    for m in 0..2 {
        let e = wide.scan_angle(m, &p).unwrap_err();
        assert!(matches!(e, SensorError::SweepUnreachable { sweep, .. } if sweep == m));
        assert!(e.to_string().contains("≥ 1"), "{e}");
    }
    // 20° up is reachable by both.
    assert!(wide
        .scan_angles(&Vector3::new(1.0, 0.0, 20f64.to_radians().tan()))
        .is_ok());
    let lh = LighthouseV2::ideal();
    assert!(matches!(
        lh.scan_angle(0, &Vector3::new(f64::NAN, 0.0, 0.0)),
        Err(SensorError::NonFinite { .. })
    ));
    assert!(matches!(
        lh.scan_angle(2, &Vector3::x()),
        Err(SensorError::NoSuchFan { fan: 2, count: 2 })
    ));
    assert!(lh.local_plane(0, f64::INFINITY).is_err());
    assert!(LighthouseV2::ideal()
        .with_field_of_view(FieldOfView {
            half_azimuth: 0.0,
            half_elevation: 0.5
        })
        .is_err());
    let bad = SweepCalibration {
        tilt: f64::NAN,
        ..Default::default()
    };
    let e = LighthouseV2::new([SweepCalibration::default(), bad]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "Lighthouse sweep 2 parameter tilt: not a finite number"
    );
}

#[test]
fn sweeps_parse_with_the_interface_keys_and_defaults() {
    let s: SweepCalibration = serde_json::from_str(r#"{"tilt": 0.01, "gibmag": -0.002}"#).unwrap();
    assert_eq!(s, SweepCalibration::new(0.01, 0.0, 0.0, -0.002));
    let all: SweepCalibration = serde_json::from_str(
        r#"{"tilt":1,"phase":2,"gibphase":3,"gibmag":4,"curve":0,"ogeephase":6,"ogeemag":0}"#,
    )
    .unwrap();
    assert_eq!(all.ogeephase, 6.0);
    assert!(serde_json::from_str::<SweepCalibration>(r#"{"tilts": 0.01}"#).is_err());
}

#[test]
fn phase_and_tilt_only_is_a_flat_fan_transmitter() {
    let lh = LighthouseV2::new([
        SweepCalibration::new(-0.0047, 0.0123, 0.0, 0.0),
        SweepCalibration::new(0.0061, -0.0089, 0.0, 0.0),
    ])
    .unwrap();
    let tx = lh.as_fan_transmitter().unwrap();
    for st in vectors()["stations"].as_array().unwrap() {
        for case in st["cases"].as_array().unwrap() {
            let p = point(&case["point"]);
            for m in 0..2 {
                let (a, ga) = lh.scan_angle_with_gradient(m, &p).unwrap();
                let (b, gb) = SweepModel::scan_angle_with_gradient(&tx, m, &p).unwrap();
                assert!(wrapped(a - b).abs() < 1e-12);
                assert!((ga - gb).norm() < 1e-12 * (1.0 + ga.norm()));
                // The exact local plane holds the point at its scan angle.
                let pl = lh.local_plane(m, a).unwrap().unwrap();
                assert_eq!(pl.angle_error_bound, 0.0);
                assert!(pl.residual(&p).abs() < 1e-12 * p.norm());
                assert!(pl.fan.dot(&p) > 0.0);
            }
        }
    }
    let gib = LighthouseV2::new([SweepCalibration::new(0.0, 0.0, 0.3, 0.001); 2]).unwrap();
    assert!(gib.as_fan_transmitter().is_none());
}

#[test]
fn mixed_network_through_the_trait() {
    let deg = PI / 180.0;
    let three = MultiFanTransmitter::new(vec![
        FanPlane::typical(0.0, 30.0 * deg, 0.002).unwrap(),
        FanPlane::typical(120.0 * deg, -30.0 * deg, -0.001).unwrap(),
        FanPlane::typical(240.0 * deg, 25.0 * deg, 0.0).unwrap(),
    ])
    .unwrap();
    let network: Vec<Box<dyn SweepModel>> = vec![
        Box::new(FanTransmitter::typical()),
        Box::new(LighthouseV2::ideal()),
        Box::new(three.clone()),
    ];
    let p = Vector3::new(3.0, 0.8, 0.6);
    let counts: Vec<usize> = network.iter().map(|t| t.fan_count()).collect();
    assert_eq!(counts, vec![2, 2, 3]);
    for tx in &network {
        let angles = tx.scan_angles(&p).unwrap();
        assert_eq!(angles.len(), tx.fan_count());
        for (m, a) in angles.iter().enumerate() {
            assert_eq!(tx.scan_angle_with_gradient(m, &p).unwrap().0, *a);
            assert_eq!(tx.scan_angle_gradient(m, &p).unwrap(), gradient(tx, m, &p));
        }
    }
    // The three-fan head gives its flat fans' numbers.
    for m in 0..3 {
        assert_eq!(
            SweepModel::scan_angle(&three, m, &p).unwrap(),
            three.fan_planes()[m].scan_angle(&p).unwrap()
        );
    }
}

/// Generic (monomorphised) use, as the hot loops will.
fn gradient<M: SweepModel + ?Sized>(tx: &M, m: usize, p: &Vector3<f64>) -> Vector3<f64> {
    tx.scan_angle_with_gradient(m, p).unwrap().1
}

fn central_difference<M: SweepModel>(tx: &M, m: usize, p: &Vector3<f64>) -> Vector3<f64> {
    let h = 1e-6 * p.norm();
    let mut g = Vector3::zeros();
    for k in 0..3 {
        let mut dp = Vector3::zeros();
        dp[k] = h;
        let a = tx.scan_angle(m, &(p + dp)).unwrap();
        let b = tx.scan_angle(m, &(p - dp)).unwrap();
        g[k] = wrapped(a - b) / (2.0 * h);
    }
    g
}

fn sweep_strategy() -> impl Strategy<Value = SweepCalibration> {
    (-0.05f64..0.05, -0.3f64..0.3, -PI..PI, -0.02f64..0.02)
        .prop_map(|(t, p, gp, gm)| SweepCalibration::new(t, p, gp, gm))
}

fn point_in_view() -> impl Strategy<Value = Vector3<f64>> {
    // azimuth within 70°, elevation within 50°, 0.3 to 8 m
    (-1.2f64..1.2, -0.87f64..0.87, 0.3f64..8.0).prop_map(|(az, el, d)| {
        Vector3::new(
            d * el.cos() * az.cos(),
            d * el.cos() * az.sin(),
            d * el.sin(),
        )
    })
}

proptest! {
    #[test]
    fn lighthouse_gradient_matches_finite_differences(
        s0 in sweep_strategy(), s1 in sweep_strategy(), p in point_in_view()
    ) {
        let lh = LighthouseV2::new([s0, s1]).unwrap();
        for m in 0..2 {
            let g = gradient(&lh, m, &p);
            let fd = central_difference(&lh, m, &p);
            prop_assert!((g - fd).norm() < 1e-6 * (1.0 + g.norm()), "sweep {}: {g} vs {fd}", m + 1);
        }
    }

    #[test]
    fn lighthouse_local_plane_bounds_the_gibbous_term(
        s0 in sweep_strategy(), s1 in sweep_strategy(), p in point_in_view()
    ) {
        let lh = LighthouseV2::new([s0, s1]).unwrap();
        let flat = LighthouseV2::new([
            SweepCalibration { gibmag: 0.0, ..s0 },
            SweepCalibration { gibmag: 0.0, ..s1 },
        ]).unwrap();
        for m in 0..2 {
            let th = lh.scan_angle(m, &p).unwrap();
            let th_flat = flat.scan_angle(m, &p).unwrap();
            let pl = lh.local_plane(m, th_flat).unwrap().unwrap();
            // The plane at the flat angle holds the point; the model's angle is within the bound.
            prop_assert!(pl.residual(&p).abs() < 1e-12 * p.norm());
            prop_assert!(wrapped(th - th_flat).abs() <= pl.angle_error_bound + 1e-14);
        }
    }

    #[test]
    fn flat_fan_gradient_through_the_trait_matches_finite_differences(
        p in point_in_view()
    ) {
        let tx = FanTransmitter::typical();
        for m in 0..2 {
            if let Ok((_, g)) = SweepModel::scan_angle_with_gradient(&tx, m, &p) {
                let fd = central_difference(&tx, m, &p);
                prop_assert!((g - fd).norm() < 1e-6 * (1.0 + g.norm()));
            }
        }
    }
}

// ---------------------------------------------------------------------------------
// Resection and positioning with Lighthouse v2 stations (issue 10).

mod network {
    use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};
    use std::f64::consts::TAU;
    use wmps::calibration::{resect, Observation, ResectionError, ResectionOptions, Target};
    use wmps::frames::{Point, Pose, Rotation, H, T};
    use wmps::positioning::{locate, PositioningOptions, Sighting};
    use wmps::sensors::{LighthouseV2, SweepCalibration, SweepModel};

    /// A calibrated station, gibbous terms included (its local plane is then only
    /// approximate: the linear start is refined through the model).
    fn station() -> LighthouseV2 {
        LighthouseV2::new([
            SweepCalibration::new(-0.004, 0.002, 1.1, 0.003),
            SweepCalibration::new(0.005, -0.001, -0.4, -0.002),
        ])
        .unwrap()
    }

    fn truth(rng: &mut ChaCha8Rng) -> Pose<H, T> {
        Pose::new(
            Rotation::from_euler_zyx(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(0.0..TAU),
            ),
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.5..0.5),
            ),
        )
    }

    /// `k` targets in the station's field of view: azimuth ±60°, elevation ±35°,
    /// 1.5–6 m (in T), given in H.
    fn targets(rng: &mut ChaCha8Rng, pose: &Pose<H, T>, k: usize) -> Vec<Target> {
        (0..k)
            .map(|i| {
                let az = (-60.0 + 120.0 * (i as f64 + rng.random_range(0.0..0.9)) / k as f64)
                    .to_radians();
                let el = rng.random_range(-35f64..35.0).to_radians();
                let rho = rng.random_range(1.5..6.0);
                let p_t = Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin()) * rho;
                let p_h = pose.rotation.matrix().transpose() * (p_t - pose.translation);
                Target {
                    id: format!("L{i:02}"),
                    position: Point::new(p_h.x, p_h.y, p_h.z),
                }
            })
            .collect()
    }

    fn observe(
        lh: &LighthouseV2,
        pose: &Pose<H, T>,
        targets: &[Target],
        noise: Option<&mut ChaCha8Rng>,
    ) -> Vec<Observation> {
        let nd = Normal::new(0.0, lh.sigma).unwrap();
        let mut noise = noise;
        targets
            .iter()
            .enumerate()
            .map(|(k, tg)| {
                let p = pose.transform(tg.position.coords());
                let mut angles = [lh.scan_angle(0, &p).ok(), lh.scan_angle(1, &p).ok()];
                if let Some(rng) = noise.as_deref_mut() {
                    for a in angles.iter_mut().flatten() {
                        *a = (*a + nd.sample(rng)).rem_euclid(TAU);
                    }
                }
                Observation { target: k, angles }
            })
            .collect()
    }

    #[test]
    fn noise_free_lighthouse_resection_is_exact() {
        let lh = station();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let pose = truth(&mut rng);
            let tg = targets(&mut rng, &pose, 10);
            let obs = observe(&lh, &pose, &tg, None);
            let rep = resect(&lh, &tg, &obs, &ResectionOptions::default()).unwrap();
            assert!(rep.is_trusted(), "{}", rep.fit);
            assert!(rep.pose.rotation.angle_to(&pose.rotation) < 1e-9);
            assert!((rep.pose.translation - pose.translation).norm() < 1e-9);
            // The same through `&dyn SweepModel`.
            let dynamic: &dyn SweepModel = &lh;
            let again = resect(dynamic, &tg, &obs, &ResectionOptions::default()).unwrap();
            assert_eq!(again.pose, rep.pose);
        }
    }

    /// Seeded: 200 noisy resections of a calibrated station (gibbous terms included).
    /// The spread of the pose error matches the reported covariance: mean NEES (6 dof)
    /// within 4σ of 6 (σ = √(12/200) ≈ 0.24); the model test fails at most 3 times
    /// (α = 0.1 %, 0.2 expected).
    #[test]
    fn lighthouse_resection_spread_matches_its_covariance() {
        let lh = station();
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let opts = ResectionOptions {
            scan_angle_sigma: lh.sigma,
            ..ResectionOptions::default()
        };
        let n = 200;
        let (mut nees, mut failed) = (0.0, 0);
        for _ in 0..n {
            let pose = truth(&mut rng);
            let tg = targets(&mut rng, &pose, 10);
            let obs = observe(&lh, &pose, &tg, Some(&mut rng));
            let rep = resect(&lh, &tg, &obs, &opts).unwrap();
            failed += usize::from(!rep.fit.passed);
            let d = pose.rotation.local(&rep.pose.rotation);
            let e = rep.pose.translation - pose.translation;
            let x = Vector6::new(d.x, d.y, d.z, e.x, e.y, e.z);
            let ci: Matrix6<f64> = rep.covariance.try_inverse().unwrap();
            nees += x.dot(&(ci * x));
        }
        let mean = nees / n as f64;
        eprintln!("Lighthouse resection: mean NEES {mean:.3} (6 expected), {failed} of {n} model tests failed");
        assert!(
            (mean - 6.0).abs() < 4.0 * (12.0 / n as f64).sqrt(),
            "mean NEES {mean}"
        );
        assert!(failed <= 3, "{failed} model tests failed");
    }

    /// A target outside the field of view at the solved pose: the error names the
    /// target and the sweep (from 1).
    #[test]
    fn a_target_behind_the_station_is_named() {
        let lh = station();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let pose = truth(&mut rng);
        let mut tg = targets(&mut rng, &pose, 10);
        let mut obs = observe(&lh, &pose, &tg, None);
        let p_t = Vector3::new(-3.0, 0.5, 0.2);
        let p_h = pose.rotation.matrix().transpose() * (p_t - pose.translation);
        tg.push(Target {
            id: "BEHIND".into(),
            position: Point::new(p_h.x, p_h.y, p_h.z),
        });
        obs.push(Observation {
            target: 10,
            angles: [Some(3.0), None],
        });
        let e = resect(&lh, &tg, &obs, &ResectionOptions::default()).unwrap_err();
        assert!(matches!(e, ResectionError::Unreachable { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("target BEHIND") && msg.contains("sweep 1"),
            "{msg}"
        );
    }

    /// Four stations facing a 6 m × 6 m area (poses from resection covariances left
    /// out: exact), 200 receivers: mean NEES (3 dof) within 4σ of 3.
    #[test]
    fn lighthouse_positioning_spread_matches_its_covariance() {
        let lh = station();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let nd = Normal::new(0.0, lh.sigma).unwrap();
        // Stations at the corners, 2.5 m up, facing the centre (3, 3, 0.5), tilted down.
        let centre = Vector3::new(3.0, 3.0, 0.5);
        let poses: Vec<Pose<H, T>> = [(0.0, 0.0), (6.0, 0.0), (6.0, 6.0), (0.0, 6.0)]
            .iter()
            .map(|&(x, y)| {
                let c = Vector3::new(x, y, 2.5);
                let d: Vector3<f64> = centre - c;
                let yaw = d.y.atan2(d.x);
                let pitch = -(d.z.atan2((d.x * d.x + d.y * d.y).sqrt()));
                // R_TH: the station's x axis along d.
                let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.0, pitch, yaw).inverse();
                Pose::new(r_ht, -(r_ht.matrix() * c))
            })
            .collect();
        let n = 200;
        let mut nees = 0.0;
        for _ in 0..n {
            let receiver = Vector3::new(
                rng.random_range(1.5..4.5),
                rng.random_range(1.5..4.5),
                rng.random_range(0.0..1.2),
            );
            let sightings: Vec<Sighting> = poses
                .iter()
                .map(|pose| {
                    let p_t = pose.transform(&receiver);
                    let angles = [0, 1].map(|m| {
                        lh.scan_angle(m, &p_t)
                            .ok()
                            .map(|a| (a + nd.sample(&mut rng)).rem_euclid(TAU))
                    });
                    assert!(angles.iter().all(Option::is_some), "in view");
                    Sighting {
                        transmitter: &lh,
                        pose: *pose,
                        angles,
                        pose_covariance: None,
                    }
                })
                .collect();
            let rep = locate(&sightings, &PositioningOptions::default()).unwrap();
            assert!(rep.termination.converged());
            let e = rep.position.coords() - receiver;
            let ci: Matrix3<f64> = rep.covariance.try_inverse().unwrap();
            nees += e.dot(&(ci * e));
        }
        let mean = nees / n as f64;
        eprintln!("Lighthouse positioning: mean NEES {mean:.3} (3 expected)");
        assert!(
            (mean - 3.0).abs() < 4.0 * (6.0 / n as f64).sqrt(),
            "mean NEES {mean}"
        );
    }
}
