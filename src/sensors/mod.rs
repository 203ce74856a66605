//! Sensor models behind traits: one trait per plug-in point.
//!
//! * **Transmitters** — [`SweepModel`]: the number of fans, the scan angle of a point
//!   and its gradient, and where the model has one the plane a fan occupies at a head
//!   angle. Models: the flat-fan [`FanTransmitter`] (two [`FanPlane`]s, paper eq. 6),
//!   the [`MultiFanTransmitter`] (any number) and the Lighthouse v2 base station
//!   [`LighthouseV2`]; [`TransmitterModel`] dispatches among them for files. Head
//!   timing: [`ScanTiming`].
//! * **Tilt sensors** — [`TiltSensorModel`], with an associated [`SensorReading`]: the
//!   up vector in the sensor frame with its covariance, the attitude family `R_HS(ψ)`,
//!   the predicted reading, range and fault checks. Models: the two-axis
//!   [`Inclinometer`] ([`TiltReading`], paper eq. 2–3) and the three-axis
//!   [`Accelerometer`] ([`AccelerometerReading`]); [`TiltSensorKind`] dispatches among
//!   them for files.
//!
//! Resection and positioning ([`crate::network`]), calibration ([`crate::calibration`]),
//! compensation and monitoring ([`crate::compensation`]) and the simulator reach
//! sensors only through these two traits, generic (monomorphised) over the model, so a
//! new model is a new type implementing the trait; nothing in the crate needs editing.
//!
//! # Plugging in a transmitter
//! Implement [`SweepModel`]: the fan count, the scan-angle σ, and for fan `m` the scan
//! angle `θ_m(p_T) ∈ [0, 2π)` with its gradient `∂θ_m/∂p_T` (an error, never a NaN,
//! where the fan does not sweep `p_T`). Optional: [`SweepModel::local_plane`] (the
//! plane for linear starts; without it the solvers fit one to the swept surface) and
//! [`SweepModel::flat_fans`] (for a model that is exactly flat fans, the fast kernel).
//! A one-fan head whose fan is the vertical half-plane through the spin axis
//! (`θ = atan2(y, x)`):
//!
//! ```
//! use std::f64::consts::TAU;
//! use wmps::nalgebra::Vector3;
//! use wmps::sensors::{SensorError, SweepModel, ARCSEC};
//!
//! struct VerticalFan;
//!
//! impl SweepModel for VerticalFan {
//!     fn fan_count(&self) -> usize {
//!         1
//!     }
//!     fn scan_angle_sigma(&self) -> f64 {
//!         ARCSEC
//!     }
//!     fn scan_angle(&self, m: usize, p: &Vector3<f64>) -> Result<f64, SensorError> {
//!         Ok(self.scan_angle_with_gradient(m, p)?.0)
//!     }
//!     fn scan_angle_with_gradient(
//!         &self,
//!         m: usize,
//!         p: &Vector3<f64>,
//!     ) -> Result<(f64, Vector3<f64>), SensorError> {
//!         if m != 0 {
//!             return Err(SensorError::NoSuchFan { fan: m, count: 1 });
//!         }
//!         if !p.iter().all(|x| x.is_finite()) {
//!             return Err(SensorError::NonFinite { item: "point".into() });
//!         }
//!         let rho2 = p.x * p.x + p.y * p.y;
//!         if !(rho2 > 0.0) {
//!             let (x, y, z) = (p.x, p.y, p.z);
//!             return Err(SensorError::Unreachable { fan: 0, x, y, z, reason: "on the spin axis" });
//!         }
//!         let theta = p.y.atan2(p.x).rem_euclid(TAU);
//!         let theta = if theta >= TAU { 0.0 } else { theta };
//!         Ok((theta, Vector3::new(-p.y / rho2, p.x / rho2, 0.0)))
//!     }
//! }
//!
//! // Every solver takes it as `M: SweepModel` (or `&dyn SweepModel` in a mixed network).
//! fn first_angle<M: SweepModel + ?Sized>(tx: &M, p: &Vector3<f64>) -> Result<f64, SensorError> {
//!     tx.scan_angle(0, p)
//! }
//! let p = Vector3::new(0.0, 2.0, 0.5);
//! assert!((first_angle(&VerticalFan, &p)? - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
//! let boxed: Box<dyn SweepModel> = Box::new(VerticalFan);
//! assert!(first_angle(boxed.as_ref(), &Vector3::new(0.0, 0.0, 1.0)).is_err());
//! # Ok::<(), SensorError>(())
//! ```
//!
//! A complete model with three curved sweeps, resected and positioned through the
//! public API, is `tests/custom_transmitter.rs`.
//!
//! # Plugging in a tilt sensor
//! Implement [`TiltSensorModel`] with a reading type (any [`SensorReading`]; a new
//! one names its components): `validate`, the up vector with its covariance and its
//! Jacobian, the reading covariance, the attitude family `R_HS(ψ)` and the reading of
//! an up vector. The checks of the contract on [`TiltSensorModel`] are what
//! calibration and compensation rely on. A sensor that reads the up vector itself (a
//! plumb-line camera, σ per component), compensating a 60″ tilt:
//!
//! ```
//! use wmps::compensation::{Compensator, CompensatorOptions, ReferenceState};
//! use wmps::frames::{Rotation, H, I, T};
//! use wmps::nalgebra::{DMatrix, Matrix3, Matrix3xX, Vector3};
//! use wmps::sensors::{Accelerometer, AccelerometerReading, SensorError, TiltSensorModel};
//! use wmps::sensors::{UpVector, ARCSEC};
//! use wmps::Invalid;
//!
//! #[derive(Debug, Clone)]
//! struct Plumb {
//!     sigma: f64,
//! }
//!
//! impl TiltSensorModel for Plumb {
//!     type Reading = AccelerometerReading;
//!     fn name(&self) -> &'static str {
//!         "plumb"
//!     }
//!     fn validate(&self, r: &AccelerometerReading) -> Result<(), SensorError> {
//!         let n = r.magnitude();
//!         if !(n.is_finite() && (n - 1.0).abs() < 1e-3 && r.az > 0.0) {
//!             let reason = Box::new(Invalid::Required("an upright unit vector"));
//!             return Err(SensorError::BadAttitude { reason });
//!         }
//!         Ok(())
//!     }
//!     fn up_vector(&self, r: &AccelerometerReading) -> Result<UpVector, SensorError> {
//!         let j = self.up_jacobian(r)?;
//!         let c = &j * self.reading_covariance() * j.transpose();
//!         let covariance = Matrix3::from_fn(|i, k| c[(i, k)]);
//!         Ok(UpVector { direction: r.vector().normalize(), covariance })
//!     }
//!     fn up_jacobian(&self, r: &AccelerometerReading) -> Result<Matrix3xX<f64>, SensorError> {
//!         self.validate(r)?;
//!         let (n, u) = (r.magnitude(), r.vector().normalize());
//!         let j = (Matrix3::identity() - u * u.transpose()) / n; // ∂(a/‖a‖)/∂a
//!         Ok(Matrix3xX::from_fn(3, |i, k| j[(i, k)]))
//!     }
//!     fn reading_covariance(&self) -> DMatrix<f64> {
//!         DMatrix::identity(3, 3) * self.sigma * self.sigma
//!     }
//!     fn attitude(&self, r: &AccelerometerReading, psi: f64) -> Result<Rotation<H, I>, SensorError> {
//!         if !psi.is_finite() {
//!             return Err(SensorError::NonFinite { item: "heading".into() });
//!         }
//!         let u = self.up_vector(r)?.direction;
//!         Ok(Accelerometer::base_attitude(&u) * Rotation::<H, H>::rz(psi))
//!     }
//!     fn reading_from_up(&self, up: &Vector3<f64>) -> Result<AccelerometerReading, SensorError> {
//!         let r = AccelerometerReading::from(up.normalize());
//!         self.validate(&r)?;
//!         Ok(r)
//!     }
//! }
//!
//! let plumb = Plumb { sigma: 1e-5 };
//! let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.002, -0.001, 1.2);
//! let r_ht: Rotation<H, T> = Rotation::rz(0.4);
//! let reading = plumb.predict(&(r_ti * r_ht))?;
//! let reference = ReferenceState { rotation: r_ht, reading, translation: None };
//! let options = CompensatorOptions::with_sensor(plumb.clone());
//! let compensator = Compensator::with_sensor(r_ti, None, reference, options)?;
//! let moved = r_ht * Rotation::<H, H>::rx(60.0 * ARCSEC); // the stand tilts
//! let c = compensator.compensate(&plumb.predict(&(r_ti * moved))?)?;
//! assert!((c.tilt_change - 60.0 * ARCSEC).abs() < 1e-9);
//! assert!((c.rotation.z_image() - moved.z_image()).norm() < 1e-12); // the tilt is exact
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `tests/custom_tilt_compensation.rs` and `tests/custom_tilt_calibration.rs` calibrate
//! and compensate a sensor of their own (with a reading type of its own) the same way.
//!
//! # Deprecated names (removed in the next release)
//! The first release had a second trait at each plug-in point, `RotaryLaserTransmitter`
//! (fan planes only) and `TiltSensor` (inclinometer readings only). Nothing in the
//! crate takes them any more; they remain, deprecated and out of these docs, so that
//! code written against them compiles with a warning. Move such code to the traits
//! above: the methods `scan_angle`, `scan_angles`, `scan_angle_sigma`, `validate`,
//! `up_vector`, `attitude`, `predict` and `reading_from_up` have the same names and
//! numbers; `TiltSensor::jacobian` is [`TiltSensorModel::up_jacobian`] (3 × n),
//! `RotaryLaserTransmitter::plane_at` is [`SweepModel::local_plane`], and for the
//! flat-fan types `fans()` is the inherent `fan_planes()` and `timing()` the public
//! `timing` field.

mod accelerometer;
mod deprecated;
mod error;
mod inclinometer;
mod lighthouse;
mod models;
mod sweep;
mod tilt;
mod transmitter;

pub use accelerometer::{Accelerometer, AccelerometerReading};
#[allow(deprecated)]
pub use deprecated::{RotaryLaserTransmitter, TiltSensor};
pub use error::SensorError;
pub use inclinometer::{Inclinometer, TiltReading};
pub use lighthouse::{FieldOfView, LighthouseV2, SweepCalibration, SWEEP_PLANE_TILTS};
pub use models::{TiltSensorKind, TiltSensorReading, TransmitterModel};
pub use sweep::{MultiFanTransmitter, SweepModel, SweepPlane};
pub use tilt::{ReadingFault, SensorReading, TiltSensorModel, UpVector, MAX_READING_AXES};
pub use transmitter::{FanPlane, FanTransmitter, ScanTiming};

/// One arc-second in radians (`π / 648000`). Reports use arc-seconds; code and files use
/// radians.
pub const ARCSEC: f64 = std::f64::consts::PI / 648_000.0;
