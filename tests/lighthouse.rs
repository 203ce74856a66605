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
    FanPlane, FanTransmitter, FieldOfView, LighthouseV2, MultiFanTransmitter,
    RotaryLaserTransmitter, SensorError, SweepCalibration, SweepModel,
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
    // The three-fan head gives the old trait's numbers too.
    for m in 0..3 {
        assert_eq!(
            SweepModel::scan_angle(&three, m, &p).unwrap(),
            RotaryLaserTransmitter::scan_angle(&three, m, &p).unwrap()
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
