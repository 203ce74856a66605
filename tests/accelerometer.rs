//! The three-axis accelerometer and the tilt-sensor model trait, through the public
//! API: up vector and covariance against a seeded Monte Carlo, the attitude family and
//! the predicted reading, faults, and one conformance suite both sensors pass.

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;
use wmps::frames::{Rotation, H, I};
use wmps::sensors::{
    Accelerometer, AccelerometerReading, Inclinometer, SensorError, SensorReading, TiltReading,
    TiltSensorModel, ARCSEC,
};

fn is_rotation(m: &Matrix3<f64>) -> bool {
    (m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12
        && (m.determinant() - 1.0).abs() < 1e-12
}

/// The contract of `TiltSensorModel`, for any sensor and a valid reading.
fn conformance<S: TiltSensorModel>(s: &S, r: &S::Reading) {
    let up = s.up_vector(r).unwrap();
    let u = up.direction;
    assert!((u.norm() - 1.0).abs() < 1e-14);
    // Covariance: symmetric, orthogonal to u, J Σ_r Jᵀ.
    let c = up.covariance;
    assert!((c - c.transpose()).abs().max() <= 1e-15 * c.norm());
    assert!((c * u).norm() < 1e-12 * c.norm());
    let j = s.up_jacobian(r).unwrap();
    assert_eq!(j.ncols(), S::Reading::AXES.len());
    let jcj = &j * s.reading_covariance() * j.transpose();
    assert!((Matrix3::from_fn(|i, k| jcj[(i, k)]) - c).abs().max() < 1e-12 * c.norm());
    // Jacobian against central differences.
    let comps = r.components();
    for k in 0..comps.len() {
        let h = 1e-7;
        let mut a = comps.clone();
        let mut b = comps.clone();
        a[k] += h;
        b[k] -= h;
        let ua = s
            .up_vector(&S::Reading::from_components(s.name(), &a).unwrap())
            .unwrap()
            .direction;
        let ub = s
            .up_vector(&S::Reading::from_components(s.name(), &b).unwrap())
            .unwrap()
            .direction;
        assert!(((ua - ub) / (2.0 * h) - j.column(k)).norm() < 1e-7);
    }
    // The attitude family: R(ψ) e_z = u for every ψ, R(ψ) = R(0) Rz(ψ); predict ∘ attitude
    // is the noise-free reading with that up vector.
    let r0 = s.attitude(r, 0.0).unwrap();
    for psi in [0.0, 0.7, -2.5, PI] {
        let att = s.attitude(r, psi).unwrap();
        assert!(is_rotation(att.matrix()));
        assert!((att.z_image() - u).norm() < 1e-14);
        let expect = r0 * Rotation::<H, H>::rz(psi);
        assert!((att.matrix() - expect.matrix()).abs().max() < 1e-14);
        let pred = s.predict(&att).unwrap();
        let pu = s.up_vector(&pred).unwrap().direction;
        assert!((pu - u).norm() < 1e-14);
        let from_up = s.reading_from_up(&u).unwrap().components();
        for (a, b) in pred.components().iter().zip(&from_up) {
            assert!((a - b).abs() < 1e-14);
        }
    }
    assert!(s.attitude(r, f64::NAN).is_err());
    assert!(s.reading_from_up(&Vector3::zeros()).is_err());
    assert!(s
        .reading_from_up(&Vector3::new(f64::NAN, 0.0, 1.0))
        .is_err());
}

#[test]
fn both_sensors_pass_the_conformance_suite() {
    let acc = Accelerometer::with_axis_sigmas([1e-4, 2e-4, 3e-4]);
    for a in [
        [0.01, -0.02, 0.999],
        [0.3, 0.4, 0.85],
        [-0.7, 0.1, -0.7], // on its side and upside down: the accelerometer reads it
        [0.0, 1.0, 0.0],
        [0.0, 0.0, -1.03],
    ] {
        conformance(&acc, &AccelerometerReading::from_g(a));
    }
    let inc = Inclinometer::default();
    for r in [
        TiltReading::new(0.0, 0.0),
        TiltReading::new(30.0 * ARCSEC, -12.0 * ARCSEC),
        TiltReading::new(0.1, -0.05),
    ] {
        conformance(&inc, &r);
    }
}

#[test]
fn upright_attitude_is_the_inclinometers_member() {
    // For u_z > 0 the fixed rotation R_0 is the inclinometer's Ry(γ)Rx(−β): both sensors
    // give the same attitude for the same up vector and heading.
    let inc = Inclinometer::default();
    let acc = Accelerometer::default();
    let r = TiltReading::new(0.04, -0.07);
    let u = TiltSensorModel::up_vector(&inc, &r).unwrap().direction;
    let a = acc.reading_from_up(&u).unwrap();
    let ra = acc.attitude(&a, 1.3).unwrap();
    let ri = TiltSensorModel::attitude(&inc, &r, 1.3).unwrap();
    assert!((ra.matrix() - ri.matrix()).abs().max() < 1e-15);
}

#[test]
fn up_vector_and_covariance_match_a_seeded_monte_carlo() {
    // Noise per axis as given, a tilted sensor 2 % off 1 g. 20000 draws: the sample
    // covariance's standard error is ≈ √(2/N) ≈ 1 % of each variance; the first-order
    // model's bias is O(σ²) ≈ 1e-5 relative, far below.
    let sigma = [1.0e-3, 2.0e-3, 0.5e-3];
    let acc = Accelerometer::with_axis_sigmas(sigma);
    let att: Rotation<H, I> = Rotation::from_euler_zyx(0.2, -0.35, 0.9);
    let a0 = att.z_image() * 1.02;
    let truth = acc.up_vector(&AccelerometerReading::from(a0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(20261215);
    let noise: Vec<Normal<f64>> = sigma
        .iter()
        .map(|s| Normal::new(0.0, *s).unwrap())
        .collect();
    let n = 20_000;
    let mut us = Vec::with_capacity(n);
    for _ in 0..n {
        let a = a0
            + Vector3::new(
                noise[0].sample(&mut rng),
                noise[1].sample(&mut rng),
                noise[2].sample(&mut rng),
            );
        us.push(
            acc.up_vector(&AccelerometerReading::from(a))
                .unwrap()
                .direction,
        );
    }
    let mean = us.iter().sum::<Vector3<f64>>() / n as f64;
    let mut cov = Matrix3::zeros();
    for u in &us {
        let d = u - mean;
        cov += d * d.transpose();
    }
    cov /= (n - 1) as f64;
    let c = truth.covariance;
    for i in 0..3 {
        // the mean is u_S within 4 standard errors
        let se_mean = (c[(i, i)] / n as f64).sqrt();
        assert!(
            (mean[i] - truth.direction[i]).abs() < 4.0 * se_mean,
            "mean[{i}]"
        );
        for k in 0..3 {
            // standard error of a sample covariance of normal data
            let se = ((c[(i, i)] * c[(k, k)] + c[(i, k)].powi(2)) / n as f64).sqrt();
            assert!(
                (cov[(i, k)] - c[(i, k)]).abs() < 4.0 * se,
                "cov[{i}{k}] {} vs {} (se {se})",
                cov[(i, k)],
                c[(i, k)]
            );
        }
    }
    // It is the projected noise over |a|²: the largest variance is not σ_y² itself.
    assert!((c[(1, 1)] - sigma[1].powi(2)).abs() > 0.01 * sigma[1].powi(2));
}

#[test]
fn faults_and_bad_readings_are_named_errors() {
    let acc = Accelerometer::default();
    let e = acc
        .up_vector(&AccelerometerReading::new(0.0, 0.0, 1.06))
        .unwrap_err();
    assert!(matches!(e, SensorError::Shock { .. }));
    assert!(e.to_string().contains("exceeds 1 g"), "{e}");
    for a in [0.94, 0.3, 0.0] {
        let e = acc
            .up_vector(&AccelerometerReading::new(0.0, 0.0, a))
            .unwrap_err();
        assert!(matches!(e, SensorError::FreeFall { .. }), "{e}");
    }
    // Within the tolerance on either side.
    assert!(acc
        .validate(&AccelerometerReading::new(0.0, 0.0, 1.049))
        .is_ok());
    assert!(acc
        .validate(&AccelerometerReading::new(0.0, 0.0, 0.951))
        .is_ok());
    // Saturation names the axis, before the magnitude.
    let e = acc
        .validate(&AccelerometerReading::new(0.1, -2.0, 0.3))
        .unwrap_err();
    assert!(matches!(e, SensorError::Saturated { axis: "ay", .. }));
    assert_eq!(
        e.to_string(),
        "accelerometer reading: ay = -2.000000 g is at or beyond the full scale ±2.0000 g (saturated)"
    );
    let e = acc
        .validate(&AccelerometerReading::new(0.0, 0.0, f64::NAN))
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "accelerometer reading az: not a finite number"
    );
    assert!(acc
        .attitude(&AccelerometerReading::new(0.0, 0.0, 1.5), 0.0)
        .is_err());
    // Bad parameters are named.
    let bad = Accelerometer::new(-1.0);
    let e = bad
        .validate(&AccelerometerReading::new(0.0, 0.0, 1.0))
        .unwrap_err();
    assert!(
        e.to_string().starts_with("accelerometer noise σ of ax"),
        "{e}"
    );
    let bad = Accelerometer {
        magnitude_tolerance: 1.5,
        ..Default::default()
    };
    assert!(bad
        .validate(&AccelerometerReading::new(0.0, 0.0, 1.0))
        .is_err());
    // Readings from lists (io).
    assert_eq!(
        AccelerometerReading::from_components("accelerometer", &[0.1, 0.2, 0.9]).unwrap(),
        AccelerometerReading::from_g([0.1, 0.2, 0.9])
    );
    let e = AccelerometerReading::from_components("accelerometer", &[0.1, 0.2]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "accelerometer reading: expected 3 components (ax, ay, az), got 2"
    );
}

#[test]
fn predict_gives_one_g_along_the_up_vector() {
    let acc = Accelerometer::default();
    let r = AccelerometerReading::new(0.12, -0.2, 0.99);
    let att = acc.attitude(&r, -0.4).unwrap();
    let p = acc.predict(&att).unwrap();
    assert!((p.magnitude() - 1.0).abs() < 1e-15);
    assert!((p.vector() - r.vector() / r.magnitude()).norm() < 1e-15);
    assert_eq!(acc.reading_covariance()[(0, 0)], 1e-8);
    assert_eq!(acc.name(), "accelerometer");
}

fn unit_vector() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0f64..1.0, -PI..PI).prop_map(|(z, phi): (f64, f64)| {
        let s = (1.0 - z * z).sqrt();
        Vector3::new(s * phi.cos(), s * phi.sin(), z)
    })
}

proptest! {
    #[test]
    fn attitude_family_carries_e_z_to_the_up_vector(
        u in unit_vector(), scale in 0.96f64..1.04, psi in -PI..PI
    ) {
        let acc = Accelerometer::default();
        let r = AccelerometerReading::from(u * scale);
        let att = acc.attitude(&r, psi).unwrap();
        prop_assert!(is_rotation(att.matrix()));
        prop_assert!((att.z_image() - u).norm() < 1e-12);
        // The family is R_0(u_S) Rz(ψ) with u_S the sensor's own (normalised) up vector;
        // R_0 near a horizontal u amplifies the last bit of u, so compare at u_S, not u.
        let u_s = acc.up_vector(&r).unwrap().direction;
        let base = Accelerometer::base_attitude(&u_s);
        prop_assert!((att.matrix() - (base * Rotation::<H, H>::rz(psi)).matrix()).abs().max() < 1e-14);
        let p = acc.predict(&att).unwrap();
        prop_assert!((p.vector() - u).norm() < 1e-12);
    }

    #[test]
    fn covariance_is_psd_orthogonal_and_scales_with_magnitude(
        u in unit_vector(), scale in 0.96f64..1.04
    ) {
        let acc = Accelerometer::with_axis_sigmas([1e-4, 3e-4, 2e-4]);
        let up1 = acc.up_vector(&AccelerometerReading::from(u)).unwrap();
        let up = acc.up_vector(&AccelerometerReading::from(u * scale)).unwrap();
        prop_assert!((up.covariance * u).norm() < 1e-20);
        let ev = up.covariance.symmetric_eigen().eigenvalues;
        prop_assert!(ev.min() > -1e-22);
        prop_assert!((up.covariance * scale * scale - up1.covariance).abs().max() < 1e-20);
    }
}

// ---------------------------------------------------------------------------------
// The accelerometer through compensation and monitoring (issue 10), with readings
// simulated from the public sensor API: predict, then noise per axis.

mod compensation {
    use super::*;
    use wmps::compensation::{
        Compensator, CompensatorOptions, Fault, Filter, HeadingGauge, Monitor, MonitorSettings,
        ReferenceState, Status, ThresholdBasis,
    };
    use wmps::frames::T;
    use wmps::sensors::ReadingFault;

    type Reading = AccelerometerReading;

    /// The noise-free reading at `R_HS = R_TI R_HT`, plus noise per axis.
    fn simulate(
        acc: &Accelerometer,
        r_ti: &Rotation<T, I>,
        r_ht: &Rotation<H, T>,
        rng: Option<&mut ChaCha8Rng>,
    ) -> Reading {
        let a = acc.predict(&(*r_ti * *r_ht)).unwrap().vector();
        let e = match rng {
            None => Vector3::zeros(),
            Some(rng) => {
                Vector3::from_fn(|k, _| Normal::new(0.0, acc.sigma[k]).unwrap().sample(&mut *rng))
            }
        };
        Reading::from(a + e)
    }

    fn compensator(
        acc: Accelerometer,
        r_ti: Rotation<T, I>,
        r_ht: Rotation<H, T>,
        reading: Reading,
        gauge: HeadingGauge,
    ) -> Compensator<Accelerometer> {
        let reference = ReferenceState {
            rotation: r_ht,
            reading,
            translation: None,
        };
        let options = CompensatorOptions {
            gauge,
            ..CompensatorOptions::with_sensor(acc)
        };
        Compensator::with_sensor(r_ti, None, reference, options).unwrap()
    }

    /// The tangential error of a compensated up vector, in the plane orthogonal to the
    /// true one.
    fn tangent_error(got: &Vector3<f64>, truth: &Vector3<f64>) -> Vector3<f64> {
        let d = got - truth;
        d - truth * truth.dot(&d)
    }

    proptest! {
        /// Noise-free: the tilt is exact (1e-9 rad) in both gauges whatever the motion,
        /// and for a hinge the no-twist gauge gives the whole R_HT. Up to 30° of tilt,
        /// and upside down: the accelerometer reads every attitude.
        #[test]
        fn noise_free_accelerometer_compensation_is_exact(
            ti in (-0.5f64..0.5, -0.5f64..0.5, -3.1f64..3.1),
            ht in (-0.5f64..0.5, -0.5f64..0.5, -3.1f64..3.1),
            flip in prop::bool::ANY,
            azimuth in -3.1f64..3.1,
            angle in -0.02f64..0.02,
            turn in -0.5f64..0.5,
        ) {
            let acc = Accelerometer::default();
            let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(ti.0, ti.1, ti.2);
            let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(ht.0 + if flip { PI } else { 0.0 }, ht.1, ht.2);
            let hinge = Rotation::<H, H>::from_axis_angle(&Vector3::new(azimuth.cos(), azimuth.sin(), 0.0), angle);
            for (q, exact_all) in [(hinge, true), (Rotation::<H, H>::rz(turn) * hinge, false)] {
                let truth = r_ht * q.inverse();
                for gauge in [HeadingGauge::SameHeading, HeadingGauge::NoTwist] {
                    let c = compensator(acc, r_ti, r_ht, simulate(&acc, &r_ti, &r_ht, None), gauge);
                    let out = c.compensate(&simulate(&acc, &r_ti, &truth, None)).unwrap();
                    let e = out.rotation.z_image().cross(&truth.z_image()).norm();
                    prop_assert!(e < 1e-9, "{gauge:?}: tilt error {e}");
                    prop_assert!((out.tilt_change - angle.abs()).abs() < 1e-9);
                    if exact_all && gauge == HeadingGauge::NoTwist {
                        prop_assert!(out.rotation.angle_to(&truth) < 1e-9);
                    }
                }
            }
        }
    }

    /// With noisy readings (1e-4 g per axis, new and reference) the compensated tilt of
    /// a 0.3° motion is within its stated σ: |e|²/σ² over the two tangent axes is χ²₂
    /// (mean 2, sd 2) per trial; the mean of 4000 seeded trials is 2 within 4 standard
    /// errors (4 · 2/√4000 = 0.13). And the stated σ is √2 · 1e-4 rad per axis.
    #[test]
    fn noisy_accelerometer_compensation_recovers_r_ht_within_sigma() {
        let acc = Accelerometer::default();
        let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.01, -0.02, 0.8);
        let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.004, 0.003, -1.1);
        let q =
            Rotation::<H, H>::from_axis_angle(&Vector3::new(0.6, 0.8, 0.0), 0.3f64.to_radians());
        let truth = r_ht * q.inverse();
        let mut rng = ChaCha8Rng::seed_from_u64(1015);
        let n = 4000;
        let mut z = 0.0;
        let mut sigma0 = 0.0;
        for _ in 0..n {
            let old = simulate(&acc, &r_ti, &r_ht, Some(&mut rng));
            let c = compensator(acc, r_ti, r_ht, old, HeadingGauge::SameHeading);
            let new = simulate(&acc, &r_ti, &truth, Some(&mut rng));
            let out = c.compensate(&new).unwrap();
            let sigma = c.tilt_uncertainty(&new).unwrap().from_readings;
            sigma0 = sigma;
            let e = tangent_error(&out.rotation.z_image(), &truth.z_image());
            z += e.norm_squared() / (sigma * sigma);
        }
        let mean = z / n as f64;
        assert!(
            (mean - 2.0).abs() < 4.0 * 2.0 / (n as f64).sqrt(),
            "mean χ² {mean}"
        );
        assert!(
            (sigma0 / (2f64.sqrt() * 1e-4) - 1.0).abs() < 0.01,
            "{sigma0}"
        );
    }

    /// The derived stable threshold's false-alarm rate with the accelerometer: the tilt
    /// change between two up vectors with isotropic tangential noise (one σ on every
    /// axis: σ_u = σ/‖a‖ rad per axis) is Rayleigh, so the stated p_fa holds. Seeded;
    /// the count is within 4 binomial standard deviations of n·p_fa.
    #[test]
    fn accelerometer_false_alarm_rate_matches_its_statement() {
        let acc = Accelerometer::default();
        let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.02, -0.01, 0.4);
        let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.003, 0.002, -0.7);
        let mut rng = ChaCha8Rng::seed_from_u64(2026);
        let check = |alarms: usize, n: usize, p: f64| {
            let mean = n as f64 * p;
            let sd = (n as f64 * p * (1.0 - p)).sqrt();
            eprintln!(
                "accelerometer false alarms: {alarms} in {n} at a stated rate {p} (expected {:.0} ± {:.1})",
                n as f64 * p,
                (n as f64 * p * (1.0 - p)).sqrt()
            );
            assert!(
                (alarms as f64 - mean).abs() < 4.0 * sd,
                "{alarms} alarms in {n}, expected {mean} ± {sd}"
            );
        };
        let settings = |p: f64| MonitorSettings {
            filter: Filter::None,
            false_alarm_rate: p,
            ..Default::default()
        };
        // (a) an exact reference (σ_ref = 0): s = σ_u, one monitor, many readings.
        let p = 1e-3;
        let reference = ReferenceState {
            rotation: r_ht,
            reading: simulate(&acc, &r_ti, &r_ht, None),
            translation: None,
        };
        let options = CompensatorOptions {
            reference_sigma: Some(0.0),
            ..CompensatorOptions::with_sensor(acc)
        };
        let c = Compensator::with_sensor(r_ti, None, reference, options).unwrap();
        let mut m = Monitor::new(c, settings(p)).unwrap();
        let th = *m.thresholds();
        match th.stable_basis {
            ThresholdBasis::FalseAlarm { rate, scale } => {
                assert_eq!(rate, p);
                assert!((scale / 1e-4 - 1.0).abs() < 1e-9, "{scale}");
            }
            other => panic!("{other:?}"),
        }
        let n = 200_000;
        let mut alarms = 0;
        for k in 0..n {
            let r = simulate(&acc, &r_ti, &r_ht, Some(&mut rng));
            let u = m.update(k as f64 * 0.01, &r);
            assert_ne!(u.status, Status::Fault);
            if u.status != Status::Stable {
                alarms += 1;
            }
        }
        check(alarms, n, p);
        // (b) a single noisy reference reading (σ_ref = σ): a new reference per trial.
        let p = 1e-2;
        let n = 20_000;
        let mut alarms = 0;
        for _ in 0..n {
            let old = simulate(&acc, &r_ti, &r_ht, Some(&mut rng));
            let c = compensator(acc, r_ti, r_ht, old, HeadingGauge::SameHeading);
            let mut m = Monitor::new(c, settings(p)).unwrap();
            let r = simulate(&acc, &r_ti, &r_ht, Some(&mut rng));
            if m.update(0.0, &r).status != Status::Stable {
                alarms += 1;
            }
        }
        check(alarms, n, p);
    }

    /// Shock, free fall, saturation and NaN are fault rows that leave the state as it
    /// was; the default filter (median 5, then τ = 1 s) works on the three components
    /// and a one-sample tilt spike of 1° (|a| = 1 g, not a fault) does not move it.
    #[test]
    fn accelerometer_faults_and_spikes_leave_the_monitor_unchanged() {
        let acc = Accelerometer::default();
        let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.002, -0.001, 1.2);
        let r_ht: Rotation<H, T> = Rotation::rz(0.4);
        let good = simulate(&acc, &r_ti, &r_ht, None);
        let c = compensator(acc, r_ti, r_ht, good, HeadingGauge::SameHeading);
        let mut m = Monitor::new(c, MonitorSettings::default()).unwrap();
        let mut clean = m.clone();
        let spike = simulate(
            &acc,
            &r_ti,
            &(r_ht * Rotation::<H, H>::rx(1f64.to_radians())),
            None,
        );
        let bad = [
            (Reading::new(0.0, 0.0, 1.2), "shock"),
            (Reading::new(0.0, 0.0, 0.5), "free fall"),
            (Reading::new(2.5, 0.0, 0.0), "saturated"),
            (Reading::new(f64::NAN, 0.0, 1.0), "not finite"),
        ];
        let mut t = 0.0;
        for k in 0..40 {
            t += 0.1;
            let u_clean = clean.update(t, &good);
            let r = if k == 20 { spike } else { good };
            let u = m.update(t, &r);
            assert_eq!(u.status, Status::Stable, "{k}");
            assert_eq!(u.rotation, u_clean.rotation);
            if k % 10 == 5 {
                let (reading, why) = bad[(k / 10) % 4];
                let f = m.update(t + 0.05, &reading);
                assert_eq!(f.status, Status::Fault);
                let fault = f.fault.unwrap();
                assert!(fault.to_string().contains(why), "{fault}");
                assert!(
                    fault.to_string().starts_with("accelerometer reading ("),
                    "{fault}"
                );
                match (why, fault) {
                    (
                        "shock",
                        Fault::Sensor {
                            fault: ReadingFault::Shock { magnitude, .. },
                            ..
                        },
                    ) => {
                        assert!((magnitude - 1.2).abs() < 1e-12)
                    }
                    (
                        "free fall",
                        Fault::Sensor {
                            fault: ReadingFault::FreeFall { .. },
                            ..
                        },
                    ) => {}
                    (
                        "saturated",
                        Fault::Sensor {
                            fault: ReadingFault::Saturated { axis: "ax", .. },
                            ..
                        },
                    ) => {}
                    ("not finite", Fault::NotFinite { .. }) => {}
                    other => panic!("{other:?}"),
                }
            }
        }
        // The spike left no trace either: the median pushed it out.
        assert_eq!(m, clean);
    }

    /// The reference state with an accelerometer reading: written and read back
    /// bit-exactly by both formats, with the reading under "accelerometer".
    #[test]
    fn accelerometer_reference_files_round_trip() {
        let reference = ReferenceState {
            rotation: Rotation::<H, T>::from_euler_zyx(0.01, -0.02, 1.0),
            reading: Reading::new(0.0123, -0.0045, 0.99991),
            translation: Some(Vector3::new(0.1, -0.2, 0.3)),
        };
        let plain = wmps::io::write_reference(&reference);
        assert!(plain.contains("\"accelerometer\"") && !plain.contains("inclinometer"));
        let back = wmps::io::read_reference_for(&plain, &Accelerometer::default()).unwrap();
        assert_eq!(back, reference);
        match wmps::io::read_sensor_reference(&plain).unwrap() {
            wmps::io::SensorReference::Accelerometer(r) => assert_eq!(r, reference),
            other => panic!("{other:?}"),
        }
        let versioned = reference.to_json();
        assert_eq!(
            ReferenceState::<Reading>::from_json_of(&versioned).unwrap(),
            reference
        );
        // An inclinometer file read as an accelerometer's names the missing key.
        let inc = ReferenceState {
            rotation: reference.rotation,
            reading: TiltReading::new(1e-3, 2e-3),
            translation: None,
        };
        let e = ReferenceState::<Reading>::from_json_of(&inc.to_json()).unwrap_err();
        assert_eq!(e.to_string(), "reference file: accelerometer: missing");
        // A shock in the reference is refused by the sensor, naming it.
        let shock = plain.replace("0.99991", "1.2");
        let e = wmps::io::read_sensor_reference(&shock)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("reference accelerometer: accelerometer reading: |a| = 1.2"),
            "{e}"
        );
        // Both keys: refused.
        let both = plain.replacen('{', "{ \"inclinometer\": [0, 0],", 1);
        let e = wmps::io::read_sensor_reference(&both)
            .unwrap_err()
            .to_string();
        assert!(e.contains("both"), "{e}");
        // Two components for three axes.
        let short = r#"{ "rotation": [[1,0,0],[0,1,0],[0,0,1]], "accelerometer": [0, 1] }"#;
        let e = wmps::io::read_sensor_reference(short)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "reference accelerometer: accelerometer reading: expected 3 components (ax, ay, az), got 2"
        );
    }
}
