//! Property tests of the foundation: rotation identities, the inclinometer round trip,
//! scan angles on the swept fan, timing ↔ angle. Public API only.

use approx::assert_relative_eq;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use wmps::frames::{EulerZyx, Rotation, H, I, L, T};
use wmps::sensors::{FanTransmitter, Inclinometer, ScanTiming, SweepModel, TiltSensorModel};

fn is_rotation(m: &Matrix3<f64>) -> bool {
    (m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12
        && (m.determinant() - 1.0).abs() < 1e-12
}

fn angles() -> impl Strategy<Value = (f64, f64, f64)> {
    (-PI..PI, -FRAC_PI_2 + 1e-3..FRAC_PI_2 - 1e-3, -PI..PI)
}

fn rot<A: wmps::frames::Frame, B: wmps::frames::Frame>(
    (r, p, y): (f64, f64, f64),
) -> Rotation<A, B> {
    Rotation::from_euler_zyx(r, p, y)
}

proptest! {
    #[test]
    fn composition_inverse_and_exp_stay_rotations(a in angles(), b in angles(), w in prop::array::uniform3(-3.0f64..3.0)) {
        let r1: Rotation<H, T> = rot(a);
        let r2: Rotation<T, I> = rot(b);
        let c = r2 * r1;
        prop_assert!(is_rotation(c.matrix()));
        prop_assert!(is_rotation(c.inverse().matrix()));
        let e = Rotation::<H, H>::exp(&Vector3::from(w));
        prop_assert!(is_rotation(e.matrix()));
        prop_assert!(is_rotation(r1.retract(&Vector3::from(w)).matrix()));
    }

    #[test]
    fn composition_is_associative(a in angles(), b in angles(), c in angles()) {
        let r1: Rotation<L, H> = rot(a);
        let r2: Rotation<H, T> = rot(b);
        let r3: Rotation<T, I> = rot(c);
        let left = (r3 * r2) * r1;
        let right = r3 * (r2 * r1);
        assert_relative_eq!(left, right, epsilon = 1e-14);
    }

    #[test]
    fn inverse_undoes(a in angles(), v in prop::array::uniform3(-10.0f64..10.0)) {
        let r: Rotation<H, T> = rot(a);
        let id = r.inverse() * r;
        assert_relative_eq!(id, Rotation::<H, H>::identity(), epsilon = 1e-14);
        let v = Vector3::from(v);
        assert_relative_eq!(r.inverse().transform(&r.transform(&v)), v, epsilon = 1e-12);
        prop_assert!(r.angle_to(&r) < 1e-7);
    }

    #[test]
    fn euler_round_trip_away_from_gimbal_lock(a in angles()) {
        let r: Rotation<T, I> = rot(a);
        let e = r.euler_zyx();
        prop_assert!((e.roll - a.0).abs() < 1e-9 || (e.roll - a.0).abs() > TAU - 1e-9);
        prop_assert!((e.pitch - a.1).abs() < 1e-9);
        prop_assert!((e.yaw - a.2).abs() < 1e-9 || (e.yaw - a.2).abs() > TAU - 1e-9);
        let back: Rotation<T, I> = Rotation::from_matrix(&EulerZyx::new(e.roll, e.pitch, e.yaw).matrix()).unwrap();
        prop_assert!(back.angle_to(&r) < 1e-9);
    }

    #[test]
    fn nearest_rotation_is_idempotent_and_fixes_rotations(a in angles(), noise in prop::array::uniform9(-0.1f64..0.1)) {
        let r: Rotation<H, T> = rot(a);
        let m = r.matrix() + Matrix3::from_row_slice(&noise);
        let n1 = Rotation::<H, T>::nearest(&m, "m").unwrap();
        prop_assert!(is_rotation(n1.matrix()));
        let n2 = Rotation::<H, T>::nearest(n1.matrix(), "n1").unwrap();
        assert_relative_eq!(n1, n2, epsilon = 1e-13);
        let n3 = Rotation::<H, T>::nearest(r.matrix(), "r").unwrap();
        assert_relative_eq!(n3, r, epsilon = 1e-13);
    }

    #[test]
    fn log_exp_round_trip(w in prop::array::uniform3(-1.5f64..1.5)) {
        let w = Vector3::from(w);
        let r = Rotation::<H, H>::exp(&w);
        assert_relative_eq!(r.log(), w, epsilon = 1e-10);
        prop_assert!((r.angle() - w.norm()).abs() < 1e-10);
    }

    #[test]
    fn inclinometer_round_trip_and_heading_blindness(
        roll in -0.1f64..0.1, pitch in -0.1f64..0.1, yaw in -PI..PI, psi in -PI..PI
    ) {
        let inc = Inclinometer::default();
        let att: Rotation<H, I> = Rotation::from_euler_zyx(roll, pitch, yaw);
        let reading = inc.predict(&att).unwrap();
        // attitude → reading → up vector
        let up = inc.up_vector(&reading).unwrap().direction;
        assert_relative_eq!(up, att.z_image(), epsilon = 1e-14);
        // reading → attitude(ψ) → reading, for any ψ
        let a2 = inc.attitude(&reading, psi).unwrap();
        let r2 = inc.predict(&a2).unwrap();
        prop_assert!((r2.alpha - reading.alpha).abs() < 1e-14 && (r2.beta - reading.beta).abs() < 1e-14);
        // a heading change about the vertical leaves the reading unchanged
        let turned = att * Rotation::<H, H>::rz(psi);
        let r3 = inc.predict(&turned).unwrap();
        prop_assert!((r3.alpha - reading.alpha).abs() < 1e-14 && (r3.beta - reading.beta).abs() < 1e-14);
    }

    #[test]
    fn scan_angles_put_the_point_on_the_swept_fan(
        rho in 0.5f64..20.0, phi in -PI..PI, z in -3.0f64..3.0
    ) {
        let tx = FanTransmitter::typical();
        let p = Vector3::new(rho * phi.cos(), rho * phi.sin(), z);
        for m in 0..2 {
            let fan = &tx.fan_planes()[m];
            match tx.scan_angle(m, &p) {
                Ok(th) => {
                    prop_assert!((0.0..TAU).contains(&th));
                    prop_assert!(fan.plane_residual(th, &p).abs() < 1e-12 * rho.max(1.0));
                    prop_assert!(fan.fan_side(th, &p) > 0.0, "on the other half-plane");
                }
                Err(_) => {
                    // unreachable exactly where |c z + d| ≥ s ρ
                    let n = fan.normal();
                    let s = (n.x * n.x + n.y * n.y).sqrt();
                    prop_assert!((n.z * z + fan.offset()).abs() >= s * rho * (1.0 - 1e-12));
                }
            }
        }
    }

    #[test]
    fn timing_and_angle_round_trip(t_sync in -100.0f64..100.0, theta in 0.0f64..TAU, period in 0.01f64..0.1) {
        let timing = ScanTiming { period };
        let t = timing.time(t_sync, theta).unwrap();
        let back = timing.angle(t_sync, t).unwrap();
        let d = (back - theta).abs();
        prop_assert!(d < 1e-9 || (TAU - d) < 1e-9, "{back} vs {theta}");
    }
}

#[test]
fn non_finite_and_degenerate_inputs_are_errors() {
    let inc = Inclinometer::default();
    assert!(inc
        .reading_from_up(&Vector3::new(f64::NAN, 0.0, 1.0))
        .is_err());
    assert!(inc
        .attitude(&wmps::sensors::TiltReading::new(0.0, f64::INFINITY), 0.0)
        .is_err());
    assert!(Rotation::<H, T>::from_matrix(&(Matrix3::identity() * 2.0)).is_err());
    let tx = FanTransmitter::typical();
    assert!(tx
        .scan_angle(0, &Vector3::new(f64::INFINITY, 0.0, 0.0))
        .is_err());
    assert!(ScanTiming { period: 0.0 }.angle(0.0, 1.0).is_err());
    assert!(ScanTiming { period: f64::NAN }.time(0.0, 1.0).is_err());
}

// A dataset of any model reads back bit for bit: a Lighthouse station with any
// supported calibration, an accelerometer with any reading it accepts, any angles.
proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn any_model_dataset_round_trips(
        sweeps in proptest::collection::vec((-0.01..0.01f64, -0.01..0.01f64, -PI..PI, -0.005..0.005f64), 2),
        readings in proptest::collection::vec((-0.03..0.03f64, -0.03..0.03f64, 0.98..1.02f64), 3),
        angles in proptest::collection::vec(proptest::option::of(0.0..TAU), 6),
        sigma in 1e-6..1e-3f64,
    ) {
        use wmps::calibration::{CalibrationDataset, NoiseModel, Observation, Posture, Target};
        use wmps::frames::Point;
        use wmps::sensors::{Accelerometer, AccelerometerReading, LighthouseV2, SweepCalibration};
        let lh = LighthouseV2::new([
            SweepCalibration::new(sweeps[0].0, sweeps[0].1, sweeps[0].2, sweeps[0].3),
            SweepCalibration::new(sweeps[1].0, sweeps[1].1, sweeps[1].2, sweeps[1].3),
        ]).unwrap();
        let r = |k: usize| AccelerometerReading::new(readings[k].0, readings[k].1, readings[k].2);
        let obs = |k: usize| Observation { target: k, angles: [angles[2 * k], angles[2 * k + 1]] };
        let d = CalibrationDataset {
            transmitter: lh,
            tilt_sensor: Accelerometer::new(sigma),
            targets: (0..3).map(|k| Target { id: format!("T{k}"), position: Point::new(k as f64, 1.0, 0.5) }).collect(),
            postures: vec![
                Posture { observations: vec![obs(0), obs(1)], inclinometer: r(0) },
                Posture { observations: vec![obs(2)], inclinometer: r(1) },
            ],
            mechanical_adjustment: Some(r(2)),
            noise: NoiseModel { mechanical_adjustment: sigma, scan_angle: 1e-5, ..NoiseModel::default() },
        };
        let mut any = d.into_any();
        // The reader sets the station's σ from noise.scan_angle (the format holds it there).
        any.transmitter.set_scan_angle_sigma(1e-5);
        let text = wmps::io::write_any_dataset(&any);
        let back = wmps::io::read_any_dataset(&text).unwrap();
        prop_assert_eq!(&back, &any);
        prop_assert_eq!(wmps::io::write_any_dataset(&back), text);
    }
}
