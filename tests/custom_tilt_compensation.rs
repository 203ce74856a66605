//! A tilt sensor defined here, outside the crate, through the public API only:
//! compensated (eq. 14–15 from its own attitude family) and monitored (its own
//! checks, thresholds from its own up-vector covariance, its own reading filtered).
//!
//! The sensor is a two-axis *slope* sensor (an electrolytic bubble level read as
//! tangents): it reads `(p, q) = (u_x / u_z, u_y / u_z)` with noise σ on each, so
//!
//! ```text
//! u = (p, q, 1) / √(1 + p² + q²),   ∂u/∂(p, q) = (I − u uᵀ) [e_x e_y] / √(1 + p² + q²)
//! R_HS(ψ) = Ry(γ) Rx(θ) Rz(ψ),      θ = −asin(u_y),  γ = atan2(u_x, u_z)
//! ```
//!
//! It implements only the required methods of `TiltSensorModel`: the compensator and
//! the monitor then use the trait's provided `check`, `up_direction` and
//! `up_and_attitude` (the defaults through `validate`, `up_vector` and `attitude`).

use nalgebra::{DMatrix, Matrix3, Matrix3x2, Matrix3xX, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::compensation::{
    Compensator, CompensatorOptions, Fault, Filter, HeadingGauge, Monitor, MonitorSettings,
    Network, ReferenceState, Status, ThresholdBasis,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::{ReadingFault, SensorError, SensorReading, TiltSensorModel, UpVector};
use wmps::Invalid;

/// `(p, q)`: the slopes of the up vector, dimensionless.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Slopes {
    p: f64,
    q: f64,
}

impl SensorReading for Slopes {
    const AXES: &'static [&'static str] = &["p", "q"];
    const SENSOR: &'static str = "slope sensor";
    fn components(&self) -> Vec<f64> {
        vec![self.p, self.q]
    }
    fn from_components(sensor: &'static str, values: &[f64]) -> Result<Self, SensorError> {
        match values {
            [p, q] => Ok(Self { p: *p, q: *q }),
            _ => Err(SensorError::ReadingLength {
                sensor,
                expected: 2,
                axes: Self::AXES,
                got: values.len(),
            }),
        }
    }
}

/// The slope sensor: noise σ per slope, slopes beyond ±`max_slope` are out of range.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SlopeSensor {
    sigma: f64,
    max_slope: f64,
}

impl SlopeSensor {
    fn new() -> Self {
        Self {
            sigma: 1e-5,
            max_slope: 0.1,
        }
    }
    fn jacobian(&self, r: &Slopes) -> Matrix3x2<f64> {
        let n = (1.0 + r.p * r.p + r.q * r.q).sqrt();
        let u = Vector3::new(r.p, r.q, 1.0) / n;
        let proj = (Matrix3::identity() - u * u.transpose()) / n;
        proj.fixed_view::<3, 2>(0, 0).into_owned()
    }
}

impl TiltSensorModel for SlopeSensor {
    type Reading = Slopes;
    fn name(&self) -> &'static str {
        "slope sensor"
    }
    fn validate(&self, r: &Slopes) -> Result<(), SensorError> {
        for (axis, v) in [("p", r.p), ("q", r.q)] {
            if !v.is_finite() {
                return Err(SensorError::NonFinite {
                    item: format!("slope sensor reading {axis}"),
                });
            }
            if v.abs() > self.max_slope {
                return Err(SensorError::OutOfRange {
                    axis,
                    value: v,
                    range: self.max_slope,
                });
            }
        }
        Ok(())
    }
    fn up_vector(&self, r: &Slopes) -> Result<UpVector, SensorError> {
        self.validate(r)?;
        let n = (1.0 + r.p * r.p + r.q * r.q).sqrt();
        let j = self.jacobian(r);
        Ok(UpVector {
            direction: Vector3::new(r.p, r.q, 1.0) / n,
            covariance: j * j.transpose() * self.sigma * self.sigma,
        })
    }
    fn up_jacobian(&self, r: &Slopes) -> Result<Matrix3xX<f64>, SensorError> {
        self.validate(r)?;
        let j = self.jacobian(r);
        Ok(Matrix3xX::from_fn(2, |i, k| j[(i, k)]))
    }
    fn reading_covariance(&self) -> DMatrix<f64> {
        DMatrix::identity(2, 2) * self.sigma * self.sigma
    }
    fn attitude(&self, r: &Slopes, psi: f64) -> Result<Rotation<H, I>, SensorError> {
        let u = self.up_vector(r)?.direction;
        let theta = -u.y.asin();
        let gamma = u.x.atan2(u.z);
        Ok(Rotation::<H, I>::ry(gamma) * Rotation::<H, H>::rx(theta) * Rotation::<H, H>::rz(psi))
    }
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<Slopes, SensorError> {
        if up.z.is_nan() || up.z <= 0.0 {
            return Err(SensorError::BadAttitude {
                reason: Box::new(Invalid::Required("the slope sensor reads only upright")),
            });
        }
        let r = Slopes {
            p: up.x / up.z,
            q: up.y / up.z,
        };
        self.validate(&r)?;
        Ok(r)
    }
}

fn setup() -> (Rotation<T, I>, Rotation<H, T>) {
    (
        Rotation::from_euler_zyx(0.004, -0.002, 0.7),
        Rotation::from_euler_zyx(0.003, 0.001, -1.3),
    )
}

fn predict(s: &SlopeSensor, r_ti: &Rotation<T, I>, r_ht: &Rotation<H, T>) -> Slopes {
    s.predict(&(*r_ti * *r_ht)).unwrap()
}

fn compensator(gauge: HeadingGauge) -> Compensator<SlopeSensor> {
    let s = SlopeSensor::new();
    let (r_ti, r_ht) = setup();
    let reference = ReferenceState {
        rotation: r_ht,
        reading: predict(&s, &r_ti, &r_ht),
        translation: None,
    };
    let options = CompensatorOptions {
        gauge,
        ..CompensatorOptions::with_sensor(s)
    };
    Compensator::with_sensor(r_ti, None, reference, options).unwrap()
}

/// Noise-free: the compensated tilt is the true one (1e-9 rad) in both gauges, for
/// tilts and turns of the stand; for a hinge the no-twist gauge gives the whole R_HT.
#[test]
fn a_custom_sensor_is_compensated_exactly() {
    let s = SlopeSensor::new();
    let (r_ti, r_ht) = setup();
    for gauge in [HeadingGauge::SameHeading, HeadingGauge::NoTwist] {
        let c = compensator(gauge);
        for k in 0..24 {
            let az = k as f64 * 0.27;
            let angle = 1e-4 * (1 + k) as f64 * 20.0;
            let hinge =
                Rotation::<H, H>::from_axis_angle(&Vector3::new(az.cos(), az.sin(), 0.0), angle);
            for (q, hinge_only) in [
                (hinge, true),
                (Rotation::<H, H>::rz(0.1 * az) * hinge, false),
            ] {
                let truth = r_ht * q.inverse();
                let out = c.compensate(&predict(&s, &r_ti, &truth)).unwrap();
                let e = out.rotation.z_image().cross(&truth.z_image()).norm();
                assert!(e < 1e-9, "{gauge:?} {k}: {e}");
                assert!((out.tilt_change - angle).abs() < 1e-9);
                if hinge_only && gauge == HeadingGauge::NoTwist {
                    assert!(out.rotation.angle_to(&truth) < 1e-9);
                }
            }
        }
    }
    // The sensor's own checks refuse a reading, naming it.
    let c = compensator(HeadingGauge::SameHeading);
    let e = c
        .compensate(&Slopes { p: 0.5, q: 0.0 })
        .unwrap_err()
        .to_string();
    assert!(e.contains("p = 5.0"), "{e}");
}

/// The monitor over the custom sensor: thresholds from its up-vector covariance, the
/// statuses where the thresholds say, faults from its own validate (through the
/// trait's default check), and its two-component reading filtered.
#[test]
fn a_custom_sensor_is_monitored() {
    let s = SlopeSensor::new();
    let (r_ti, r_ht) = setup();
    let c = compensator(HeadingGauge::SameHeading);
    let settings = MonitorSettings {
        filter: Filter::None,
        ..Default::default()
    };
    let mut m = Monitor::new(c.clone(), settings).unwrap();
    let th = *m.thresholds();
    // s = √2 σ_u, σ_u = σ / (1 + p² + q²) on the larger tangent axis ≈ σ near level.
    match th.stable_basis {
        ThresholdBasis::FalseAlarm { scale, .. } => {
            assert!((scale / (2f64.sqrt() * 1e-5) - 1.0).abs() < 1e-4, "{scale}")
        }
        other => panic!("{other:?}"),
    }
    let tilt = |angle: f64| predict(&s, &r_ti, &(r_ht * Rotation::<H, H>::rx(angle).inverse()));
    let cases = [
        (0.5 * th.stable, Status::Stable),
        (2.0 * th.stable, Status::Compensated),
        (0.5 * (th.stable + th.limit), Status::Compensated),
        (1.5 * th.limit, Status::Recalibrate),
    ];
    let mut t = 0.0;
    for (angle, want) in cases {
        t += 0.1;
        let u = m.update(t, &tilt(angle));
        assert_eq!(u.status, want, "{angle}");
        assert!((u.tilt_change.unwrap() - angle).abs() < 1e-9);
    }
    // Faults: its own range and NaN; the state is unchanged.
    let before = m.clone();
    let f = m.update(t + 0.1, &Slopes { p: 0.2, q: 0.0 });
    assert_eq!(f.status, Status::Fault);
    assert!(matches!(
        f.fault,
        Some(Fault::OutOfRange { range, axis: "p", .. }) if range == 0.1
    ));
    assert!(f
        .fault
        .unwrap()
        .to_string()
        .starts_with("slope sensor reading (2.000000e-1, 0.000000e0): p is outside"));
    // The monitor names the sensor's own axis (its `AXES`), not alpha or beta.
    let f = m.update(t + 0.1, &Slopes { p: 0.0, q: -0.3 });
    let msg = f.fault.unwrap().to_string();
    assert!(
        matches!(f.fault, Some(Fault::OutOfRange { axis: "q", .. })),
        "{msg}"
    );
    assert!(
        msg.contains(": q is outside") && !msg.contains("alpha") && !msg.contains("beta"),
        "{msg}"
    );
    let f = m.update(
        t + 0.2,
        &Slopes {
            p: f64::NAN,
            q: 0.0,
        },
    );
    assert!(matches!(f.fault, Some(Fault::NotFinite { .. })));
    assert_eq!(m, before);
    // The median works on its components: a one-sample spike leaves it stable.
    let mut m = Monitor::new(c.clone(), MonitorSettings::default()).unwrap();
    let still = tilt(0.0);
    for k in 0..20 {
        let r = if k == 10 { tilt(0.01) } else { still };
        let u = m.update(k as f64 * 0.1, &r);
        assert_eq!(u.status, Status::Stable, "{k}");
        assert_eq!(u.filtered, Some(still));
    }
    // A network of monitors over the custom sensor.
    let mut net: Network<String, SlopeSensor> = Network::new();
    net.insert(
        "T1".into(),
        Monitor::new(c, MonitorSettings::default()).unwrap(),
    );
    assert_eq!(
        net.update("T1", 0.0, &still).unwrap().status,
        Status::Stable
    );
    // The default check maps the sensor's error to plain data.
    assert_eq!(
        s.check(&Slopes { p: 0.0, q: -0.3 }),
        Err(ReadingFault::OutOfRange {
            axis: "q",
            range: 0.1
        })
    );
}

/// The false-alarm rate of the derived stable threshold with the custom sensor
/// (isotropic near level: the Rayleigh statement holds). Seeded; within 4 binomial
/// standard deviations.
#[test]
fn a_custom_sensors_false_alarm_rate_matches_its_statement() {
    let s = SlopeSensor::new();
    let (r_ti, r_ht) = setup();
    let truth = predict(&s, &r_ti, &r_ht);
    let noise = Normal::new(0.0, s.sigma).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let p = 1e-2;
    let n = 50_000;
    let c = compensator(HeadingGauge::SameHeading);
    let options = CompensatorOptions {
        reference_sigma: Some(0.0),
        ..*c.options()
    };
    let c = Compensator::with_sensor(r_ti, None, *c.reference(), options).unwrap();
    let settings = MonitorSettings {
        filter: Filter::None,
        false_alarm_rate: p,
        ..Default::default()
    };
    let mut m = Monitor::new(c, settings).unwrap();
    let mut alarms = 0;
    for k in 0..n {
        let r = Slopes {
            p: truth.p + noise.sample(&mut rng),
            q: truth.q + noise.sample(&mut rng),
        };
        if m.update(k as f64 * 0.01, &r).status != Status::Stable {
            alarms += 1;
        }
    }
    let mean = n as f64 * p;
    let sd = (mean * (1.0 - p)).sqrt();
    assert!(
        (alarms as f64 - mean).abs() < 4.0 * sd,
        "{alarms} alarms in {n}, expected {mean} ± {sd}"
    );
}
