//! A tilt sensor defined here, through the public API only, calibrated like the
//! crate's own: a "direction-cosine" sensor that reads the first two components
//! `(x, y)` of the up vector in its frame, `u = (x, y, √(1 − x² − y²))`, with σ per
//! axis. Datasets from the crate's rig (its truth), the readings this sensor's.

use nalgebra::{DMatrix, Matrix3xX, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wmps::calibration::{calibrate, Backend, CalibrationDataset, CalibrationProblem, Posture};
use wmps::frames::{Rotation, H, I};
use wmps::sensors::{SensorError, SensorReading, TiltSensorModel, UpVector, ARCSEC};
use wmps::sim::{simulate_seeded, RigConfig};
use wmps::stats::chi2_upper_quantile;
use wmps::Invalid;

#[derive(Debug, Clone, Copy, PartialEq)]
struct DirCos {
    x: f64,
    y: f64,
}

impl SensorReading for DirCos {
    const AXES: &'static [&'static str] = &["x", "y"];
    fn components(&self) -> Vec<f64> {
        vec![self.x, self.y]
    }
    fn from_components(_sensor: &'static str, v: &[f64]) -> Result<Self, SensorError> {
        match v {
            [x, y] => Ok(Self { x: *x, y: *y }),
            _ => Err(SensorError::BadAttitude {
                reason: Box::new(Invalid::Required("two components")),
            }),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct DirCosSensor {
    sigma: f64,
}

impl DirCosSensor {
    fn up(&self, r: &DirCos) -> Result<Vector3<f64>, SensorError> {
        let z2 = 1.0 - r.x * r.x - r.y * r.y;
        if !(r.x.is_finite() && r.y.is_finite()) {
            return Err(SensorError::NonFinite {
                item: "direction-cosine reading".into(),
            });
        }
        if z2.is_nan() || z2 <= 0.0 {
            return Err(SensorError::ImpossibleReading { sum: 1.0 - z2 });
        }
        Ok(Vector3::new(r.x, r.y, z2.sqrt()))
    }
}

impl TiltSensorModel for DirCosSensor {
    type Reading = DirCos;
    fn name(&self) -> &'static str {
        "direction-cosine"
    }
    fn validate(&self, r: &DirCos) -> Result<(), SensorError> {
        self.up(r).map(|_| ())
    }
    fn up_vector(&self, r: &DirCos) -> Result<UpVector, SensorError> {
        let u = self.up(r)?;
        let j = self.up_jacobian(r)?;
        let c = &j * j.transpose() * (self.sigma * self.sigma);
        Ok(UpVector {
            direction: u,
            covariance: nalgebra::Matrix3::from_fn(|a, b| c[(a, b)]),
        })
    }
    fn up_jacobian(&self, r: &DirCos) -> Result<Matrix3xX<f64>, SensorError> {
        let u = self.up(r)?;
        Ok(Matrix3xX::from_column_slice(&[
            1.0,
            0.0,
            -u.x / u.z,
            0.0,
            1.0,
            -u.y / u.z,
        ]))
    }
    fn reading_covariance(&self) -> DMatrix<f64> {
        DMatrix::identity(2, 2) * (self.sigma * self.sigma)
    }
    fn attitude(&self, r: &DirCos, psi: f64) -> Result<Rotation<H, I>, SensorError> {
        let u = self.up(r)?;
        // The rotation taking e_z to u, after a heading ψ about e_z.
        let axis = Vector3::z().cross(&u);
        let tilt = Rotation::<H, I>::exp(&(axis.normalize() * axis.norm().asin()));
        let tilt = if axis.norm() > 0.0 {
            tilt
        } else {
            Rotation::exp(&Vector3::zeros())
        };
        let heading = Rotation::<H, H>::exp(&(Vector3::z() * psi));
        Ok(tilt * heading)
    }
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<DirCos, SensorError> {
        let u = up.try_normalize(0.0).ok_or(SensorError::BadAttitude {
            reason: Box::new(Invalid::Required("zero up vector")),
        })?;
        if u.z.is_nan() || u.z <= 0.0 {
            return Err(SensorError::BadAttitude {
                reason: Box::new(Invalid::Required("up vector points down")),
            });
        }
        Ok(DirCos { x: u.x, y: u.y })
    }
}

/// The rig's dataset with this sensor's readings of the true attitudes (σ 3″ each).
fn dataset(
    seed: u64,
    sensor: &DirCosSensor,
) -> (
    CalibrationDataset<wmps::sensors::FanTransmitter, DirCosSensor>,
    Rotation<wmps::frames::T, I>,
) {
    let s = simulate_seeded(&RigConfig::default().with_postures(12), seed).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n01 = Normal::new(0.0, 1.0).unwrap();
    let mut read = |att: &Rotation<H, I>| {
        let r = sensor.predict(att).unwrap();
        DirCos {
            x: r.x + sensor.sigma * n01.sample(&mut rng),
            y: r.y + sensor.sigma * n01.sample(&mut rng),
        }
    };
    let postures = s
        .dataset
        .postures
        .iter()
        .zip(&s.truth.postures)
        .map(|(p, pose)| Posture {
            observations: p.observations.clone(),
            inclinometer: read(&(s.truth.r_ti * pose.rotation)),
        })
        .collect();
    let d = CalibrationDataset {
        transmitter: s.dataset.transmitter.clone(),
        tilt_sensor: sensor.clone(),
        targets: s.dataset.targets.clone(),
        postures,
        mechanical_adjustment: None,
        noise: s.dataset.noise,
    };
    (d, s.truth.r_ti)
}

#[test]
fn a_sensor_defined_outside_the_crate_calibrates_within_its_sigma() {
    let sensor = DirCosSensor {
        sigma: 3.0 * ARCSEC,
    };
    let n = 20u64;
    let mut sum = 0.0;
    let mut failed = 0;
    for seed in 0..n {
        let (d, truth) = dataset(500 + seed, &sensor);
        let problem = CalibrationProblem::from_dataset(&d).unwrap();
        assert_eq!(problem.sensor().name(), "direction-cosine");
        let report = calibrate(&problem, Backend::Optimal.instance().as_ref()).unwrap();
        let delta = (report.rotation * truth.inverse()).log();
        let c = report.covariance.unwrap();
        sum += (delta.transpose() * c.try_inverse().unwrap() * delta)[(0, 0)];
        failed += usize::from(!report.fit.passed);
    }
    let k = 3.0 * n as f64;
    let (lo, hi) = (
        chi2_upper_quantile(1.0 - 1e-4, k),
        chi2_upper_quantile(1e-4, k),
    );
    assert!(
        (lo..=hi).contains(&sum),
        "Σ e = {sum:.1} outside [{lo:.1}, {hi:.1}]"
    );
    assert!(failed <= 2, "{failed} of {n} model tests failed");
}

#[test]
fn a_bad_reading_of_the_custom_sensor_is_an_error_naming_the_posture() {
    let sensor = DirCosSensor {
        sigma: 3.0 * ARCSEC,
    };
    let (mut d, _) = dataset(9, &sensor);
    d.postures[4].inclinometer = DirCos { x: 0.9, y: 0.9 };
    let e = CalibrationProblem::from_dataset(&d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("posture 5"), "{e}");
}
