//! The tilt-sensor model: what every sensor of gravity is to calibration, compensation
//! and monitoring (issue 10;
//! [`doc::model`, "Two-axis inclinometer"](crate::doc::model#two-axis-inclinometer), [`doc::model`, "Three-axis accelerometer"](crate::doc::model#three-axis-accelerometer)).
//! (documented on [`TiltSensorModel`]).

use super::SensorError;
use crate::frames::{Rotation, H, I};
use nalgebra::{DMatrix, Matrix3, Matrix3xX, Vector3};
use std::fmt::Debug;

/// The up vector (unit, against gravity) seen in the sensor frame, with its 3×3
/// covariance (rank 2: it lies in the plane orthogonal to the vector): what
/// [`TiltSensorModel::up_vector`] gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpVector {
    /// `u_I`, unit.
    pub direction: Vector3<f64>,
    /// Covariance of `u_I`, first-order from the reading noise: `J Σ_r Jᵀ`.
    pub covariance: Matrix3<f64>,
}

/// A sensor reading with named components (radians for an inclinometer, g for an
/// accelerometer): what io parses and the monitor records.
pub trait SensorReading: Copy + Debug + PartialEq + Send + Sync + 'static {
    /// The component names, in order (e.g. `["alpha", "beta"]`, `["ax", "ay", "az"]`).
    /// At most [`MAX_READING_AXES`] for the monitor's filter.
    const AXES: &'static [&'static str];

    /// The kind of sensor that reads it, in messages and as the reading's key in the
    /// reference file of `wmps compensate` (`"inclinometer"`, `"accelerometer"`;
    /// [`doc::formats`](crate::doc::formats)). Default `"tilt sensor"`.
    const SENSOR: &'static str = "tilt sensor";

    /// The unit of the components in messages (`"rad"`, `"g"`). Default empty.
    const UNIT: &'static str = "";

    /// The components, in the order of [`AXES`](Self::AXES).
    fn components(&self) -> Vec<f64>;

    /// Component `k` (in the order of [`AXES`](Self::AXES)); NaN for `k` beyond them.
    /// The default goes through [`components`](Self::components) (allocating);
    /// the crate's readings override it without allocation, as a reading read at a
    /// high rate should.
    fn component(&self, k: usize) -> f64 {
        self.components().get(k).copied().unwrap_or(f64::NAN)
    }

    /// A reading from its components, in the order of [`AXES`](Self::AXES).
    ///
    /// # Errors
    /// [`SensorError::ReadingLength`] for a slice of another length. Values are not
    /// checked here (that is the sensor's [`TiltSensorModel::validate`]).
    fn from_components(sensor: &'static str, values: &[f64]) -> Result<Self, SensorError>;
}

/// The most components a [`SensorReading`] may have for the monitor's filter and the
/// readings stream.
pub const MAX_READING_AXES: usize = 8;

/// Why a reading cannot be used, as plain data (no allocation): what the monitor
/// reports per reading, so that a stream of faults costs no more than one of good
/// readings. [`TiltSensorModel::check`] gives it; it agrees with
/// [`TiltSensorModel::validate`] (`check` is `Ok` exactly when `validate` is).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ReadingFault {
    /// A component is NaN or infinite.
    NotFinite,
    /// A component lies outside the sensor's range `±range` (inclinometer).
    OutOfRange {
        /// The component's name.
        axis: &'static str,
        /// The half-width of the range, in the reading's unit.
        range: f64,
    },
    /// No attitude gives this reading (an inclinometer's `sin²α + sin²β ≥ 1`).
    Impossible,
    /// An axis at or beyond its full scale (accelerometer).
    Saturated {
        /// The component's name.
        axis: &'static str,
        /// The full scale, in the reading's unit.
        full_scale: f64,
    },
    /// `‖a‖` exceeds 1 g by more than the tolerance (accelerometer).
    Shock {
        /// `‖a‖`, g.
        magnitude: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// `‖a‖` falls short of 1 g by more than the tolerance (accelerometer).
    FreeFall {
        /// `‖a‖`, g.
        magnitude: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// Another reason the sensor's [`validate`](TiltSensorModel::validate) gives (an
    /// invalid sensor parameter, a reading of the wrong length, …).
    Refused,
}

impl From<&SensorError> for ReadingFault {
    fn from(e: &SensorError) -> Self {
        match *e {
            SensorError::NonFinite { .. } => Self::NotFinite,
            SensorError::OutOfRange { axis, range, .. } => Self::OutOfRange { axis, range },
            SensorError::ImpossibleReading { .. } => Self::Impossible,
            SensorError::Saturated {
                axis, full_scale, ..
            } => Self::Saturated { axis, full_scale },
            SensorError::Shock {
                magnitude,
                tolerance,
            } => Self::Shock {
                magnitude,
                tolerance,
            },
            SensorError::FreeFall {
                magnitude,
                tolerance,
            } => Self::FreeFall {
                magnitude,
                tolerance,
            },
            _ => Self::Refused,
        }
    }
}

impl std::fmt::Display for ReadingFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "not finite"),
            Self::OutOfRange { axis, range } => {
                write!(f, "{axis} is outside the range ±{range:.6e}")
            }
            Self::Impossible => write!(f, "no attitude gives this reading"),
            Self::Saturated { axis, full_scale } => {
                write!(
                    f,
                    "{axis} is at or beyond the full scale ±{full_scale:.4} (saturated)"
                )
            }
            Self::Shock {
                magnitude,
                tolerance,
            } => write!(
                f,
                "|a| = {magnitude:.6} g exceeds 1 g by more than {tolerance:.4} (shock)"
            ),
            Self::FreeFall {
                magnitude,
                tolerance,
            } => write!(
                f,
                "|a| = {magnitude:.6} g falls short of 1 g by more than {tolerance:.4} (free fall)"
            ),
            Self::Refused => write!(f, "refused by the sensor model"),
        }
    }
}

/// Builds the length error of [`SensorReading::from_components`].
pub(crate) fn reading_length_error<R: SensorReading>(
    sensor: &'static str,
    got: usize,
) -> SensorError {
    SensorError::ReadingLength {
        sensor,
        expected: R::AXES.len(),
        axes: R::AXES,
        got,
    }
}

/// A sensor of the direction of gravity in its own frame, with an associated reading
/// type. Generic code takes `S: TiltSensorModel` (monomorphised); with the inclinometer
/// as the default type parameter existing code keeps compiling.
///
/// A tilt sensor reads something from which the up vector in its own frame follows,
/// `u = R_H→sensor e_z`, with a covariance; it fixes the attitude only up to the heading
/// ψ about the vertical, the family `R_HS(ψ)`; and from an attitude it predicts its
/// (noise-free) reading. Range and validity checks belong to the sensor.
///
/// The sensor frame is written `I` in the types for every model ([`Rotation<H, I>`]): it
/// is "the tilt sensor's frame", the inclinometer's I or the accelerometer's S of
/// [`doc::model`](crate::doc::model), so that the calibrated rotation stays `R_TI` whatever the sensor
/// ([`doc::model`](crate::doc::model): "Everything written above for I holds for S").
///
/// # Contract (checked for every model in the crate's tests)
/// * `attitude(r, ψ) · e_z = up_vector(r).direction` for every ψ (the heading is
///   unobservable);
/// * `predict(attitude(r, ψ))` is the noise-free reading with the same up vector, and
///   `reading_from_up(u)` is that reading for the up vector `u`;
/// * `up_jacobian(r)` is `∂u/∂r` (3 × `Reading::AXES.len()`), and
///   `up_vector(r).covariance = J Σ_r Jᵀ` with `Σ_r = reading_covariance()`;
/// * a reading the sensor cannot have produced, or a faulty one, is an error naming the
///   axis or the reason — never a NaN.
pub trait TiltSensorModel: Send + Sync {
    /// What the sensor reads.
    type Reading: SensorReading;

    /// The model's name in messages and files (`"inclinometer"`, `"accelerometer"`).
    fn name(&self) -> &'static str;

    /// Checks a reading: finite, inside the sensor's range, physically possible, not
    /// faulty.
    ///
    /// # Errors
    /// The sensor's range and fault errors.
    fn validate(&self, reading: &Self::Reading) -> Result<(), SensorError>;

    /// The up vector `u` (unit, in the sensor frame) the reading implies, with its
    /// first-order covariance `J Σ_r Jᵀ` (rank 2: orthogonal to `u`).
    ///
    /// # Errors
    /// As [`validate`](Self::validate).
    fn up_vector(&self, reading: &Self::Reading) -> Result<UpVector, SensorError>;

    /// The Jacobian `∂u/∂r` of the up vector with respect to the reading,
    /// 3 × `Reading::AXES.len()`.
    ///
    /// # Errors
    /// As [`validate`](Self::validate).
    fn up_jacobian(&self, reading: &Self::Reading) -> Result<Matrix3xX<f64>, SensorError>;

    /// The reading's covariance `Σ_r` (square, `Reading::AXES.len()`, in the reading's
    /// units squared).
    fn reading_covariance(&self) -> DMatrix<f64>;

    /// One member of the attitude family: `R_HS(ψ)` for heading `psi`, with
    /// `R_HS(ψ) e_z = u`.
    ///
    /// # Errors
    /// As [`validate`](Self::validate); a non-finite ψ.
    fn attitude(&self, reading: &Self::Reading, psi: f64) -> Result<Rotation<H, I>, SensorError>;

    /// The noise-free reading the sensor gives at attitude `R_HS` (heading-blind).
    ///
    /// # Errors
    /// An attitude whose up vector the sensor cannot read (out of range).
    fn predict(&self, attitude: &Rotation<H, I>) -> Result<Self::Reading, SensorError> {
        self.reading_from_up(&attitude.z_image())
    }

    /// The noise-free reading whose up vector is `u` (any non-zero length).
    ///
    /// # Errors
    /// Non-finite or zero `u`; an up vector the sensor cannot read.
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<Self::Reading, SensorError>;

    /// [`validate`](Self::validate) as plain data, for the hot paths (the monitor):
    /// `Ok` exactly when `validate` is. The default maps `validate`'s error; the
    /// crate's sensors override it without allocation.
    ///
    /// # Errors
    /// The [`ReadingFault`] of an unusable reading.
    fn check(&self, reading: &Self::Reading) -> Result<(), ReadingFault> {
        self.validate(reading).map_err(|e| ReadingFault::from(&e))
    }

    /// The up vector alone (no covariance), `None` for an unusable reading. The default
    /// is [`up_vector`](Self::up_vector)'s direction; override it where that is cheaper.
    fn up_direction(&self, reading: &Self::Reading) -> Option<Vector3<f64>> {
        self.up_vector(reading).ok().map(|u| u.direction)
    }

    /// The up vector `u` and the member `R_HS(0)` of the attitude family (paper eq. 2–3
    /// for the inclinometer), `None` for an unusable reading: eq. 14–15's inputs. The
    /// default is [`attitude`](Self::attitude) at ψ = 0 (with `u = R_HS(0) e_z`);
    /// override it where that is cheaper.
    fn up_and_attitude(&self, reading: &Self::Reading) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let a = self.attitude(reading, 0.0).ok()?;
        Some((a.z_image(), *a.matrix()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `check` is `Ok` exactly when `validate` is, and classifies as `validate` does,
    /// at the range's edges, for NaN and infinities, and for a wide range.
    #[test]
    fn check_agrees_with_validate() {
        use crate::sensors::{Accelerometer, Inclinometer, TiltReading};
        let vals = [
            0.0,
            0.1,
            -0.1745,
            0.17453292519943295,
            0.1746,
            0.9,
            1.2,
            f64::NAN,
            f64::INFINITY,
        ];
        for inc in [Inclinometer::default(), Inclinometer::new(1.5, 1e-5)] {
            for a in vals {
                for b in vals {
                    let r = TiltReading::new(a, b);
                    let v = TiltSensorModel::validate(&inc, &r);
                    let c = TiltSensorModel::check(&inc, &r);
                    assert_eq!(
                        c,
                        v.as_ref().map(|_| ()).map_err(ReadingFault::from),
                        "{r:?}"
                    );
                }
            }
        }
        let acc = Accelerometer::default();
        for a in [0.0, 0.3, 0.96, 1.0, 1.04, 1.06, 2.0, f64::NAN] {
            for b in [0.0, 0.2, -0.99, 1.5] {
                let r = crate::sensors::AccelerometerReading::new(b, 0.1, a);
                let v = acc.validate(&r);
                assert_eq!(
                    acc.check(&r),
                    v.as_ref().map(|_| ()).map_err(ReadingFault::from),
                    "{r:?}"
                );
            }
        }
    }
}
