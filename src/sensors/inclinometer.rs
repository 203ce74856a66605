//! Tilt sensors and the two-axis inclinometer (paper eq. 2–3; MODEL.md, "Two-axis
//! inclinometer").

use super::{SensorError, ARCSEC};
use crate::frames::{Rotation, H, I};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use serde::{Deserialize, Serialize};

/// A two-angle tilt reading `(α, β)`, radians: the inclinations of the sensor's x and y
/// sensitive axes above the horizontal plane.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TiltReading {
    /// Inclination of `x_I` above the horizontal, radians.
    pub alpha: f64,
    /// Inclination of `y_I` above the horizontal, radians.
    pub beta: f64,
}

impl TiltReading {
    /// A reading from its two angles (radians).
    pub fn new(alpha: f64, beta: f64) -> Self {
        Self { alpha, beta }
    }
}

impl From<[f64; 2]> for TiltReading {
    fn from(a: [f64; 2]) -> Self {
        Self::new(a[0], a[1])
    }
}

/// The up vector (unit, against gravity) seen in the sensor frame, with its 3×3
/// covariance (rank 2: it lies in the plane orthogonal to the vector).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpVector {
    /// `u_I`, unit.
    pub direction: Vector3<f64>,
    /// Covariance of `u_I`, first-order from the reading noise: `J Σ_αβ Jᵀ`.
    pub covariance: Matrix3<f64>,
}

/// A sensor of the direction of gravity in its own frame I.
///
/// A tilt sensor fixes the attitude `R_HI` only up to the heading ψ about the
/// vertical: the family `R_HI(ψ)`.
pub trait TiltSensor {
    /// Checks a reading: finite, inside the sensor's range, geometrically possible.
    fn validate(&self, reading: &TiltReading) -> Result<(), SensorError>;

    /// The up vector `u_I` the reading implies, with its covariance.
    fn up_vector(&self, reading: &TiltReading) -> Result<UpVector, SensorError>;

    /// The Jacobian `∂u_I / ∂(α, β)` at a reading (3×2).
    fn jacobian(&self, reading: &TiltReading) -> Result<Matrix3x2<f64>, SensorError>;

    /// The reading's covariance `Σ_αβ` (2×2).
    fn reading_covariance(&self) -> Matrix2<f64>;

    /// One member of the attitude family: `R_HI(ψ)` for heading `psi`.
    fn attitude(&self, reading: &TiltReading, psi: f64) -> Result<Rotation<H, I>, SensorError>;

    /// The reading the sensor gives at attitude `R_HI` (heading-blind).
    fn predict(&self, attitude: &Rotation<H, I>) -> Result<TiltReading, SensorError> {
        self.reading_from_up(&attitude.z_image())
    }

    /// The reading whose up vector is `u_I` (any non-zero length).
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<TiltReading, SensorError>;
}

/// The two-axis inclinometer of MODEL.md:
/// `sin α = e_x · u_I`, `sin β = e_y · u_I`, `u_I = (sin α, sin β, √(1 − sin²α − sin²β))`,
/// and the attitude family `R_HI(ψ) = Ry(γ) · Rx(θ) · Rz(ψ)`, `θ = −β`,
/// `γ = asin(sin α / cos β)` (paper eq. 2–3, with MODEL.md's axis labels).
///
/// ```
/// use wmps::sensors::{Inclinometer, TiltReading, TiltSensor, ARCSEC};
/// let inc = Inclinometer::default();
/// let r = TiltReading::new(30.0 * ARCSEC, -12.0 * ARCSEC);
/// let att = inc.attitude(&r, 0.7)?;          // any heading
/// let back = inc.predict(&att)?;
/// assert!((back.alpha - r.alpha).abs() < 1e-15 && (back.beta - r.beta).abs() < 1e-15);
/// # Ok::<(), wmps::sensors::SensorError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Inclinometer {
    /// Half-width of the measuring range, radians, on each axis. Default 10°: wider than
    /// any precision inclinometer, so only nonsense is refused.
    pub range: f64,
    /// 1σ of each reading, radians. Default 2″ (the paper's nominal uncertainty,
    /// section 5), independent between axes.
    pub sigma: f64,
}

impl Default for Inclinometer {
    fn default() -> Self {
        Self {
            range: 10f64.to_radians(),
            sigma: 2.0 * ARCSEC,
        }
    }
}

impl Inclinometer {
    /// An inclinometer with this range and noise (radians).
    pub fn new(range: f64, sigma: f64) -> Self {
        Self { range, sigma }
    }
}

impl TiltSensor for Inclinometer {
    fn validate(&self, r: &TiltReading) -> Result<(), SensorError> {
        if !r.alpha.is_finite() || !r.beta.is_finite() {
            return Err(SensorError::NonFinite {
                item: "inclinometer reading".into(),
            });
        }
        if !(self.range > 0.0) || !self.range.is_finite() {
            return Err(SensorError::InvalidParameter {
                item: "inclinometer range".into(),
                reason: format!("{} is not a positive finite angle", self.range),
            });
        }
        for (axis, v) in [("alpha", r.alpha), ("beta", r.beta)] {
            if v.abs() > self.range {
                return Err(SensorError::OutOfRange {
                    axis,
                    value: v,
                    range: self.range,
                });
            }
        }
        let sum = r.alpha.sin().powi(2) + r.beta.sin().powi(2);
        if !(sum < 1.0) {
            return Err(SensorError::ImpossibleReading { sum });
        }
        Ok(())
    }

    fn up_vector(&self, r: &TiltReading) -> Result<UpVector, SensorError> {
        self.validate(r)?;
        let (sa, sb) = (r.alpha.sin(), r.beta.sin());
        let direction = Vector3::new(sa, sb, (1.0 - sa * sa - sb * sb).sqrt());
        let j = self.jacobian(r)?;
        let covariance = j * self.reading_covariance() * j.transpose();
        Ok(UpVector {
            direction,
            covariance,
        })
    }

    fn jacobian(&self, r: &TiltReading) -> Result<Matrix3x2<f64>, SensorError> {
        self.validate(r)?;
        let (sa, ca) = r.alpha.sin_cos();
        let (sb, cb) = r.beta.sin_cos();
        let uz = (1.0 - sa * sa - sb * sb).sqrt();
        Ok(Matrix3x2::new(
            ca,
            0.0,
            0.0,
            cb,
            -sa * ca / uz,
            -sb * cb / uz,
        ))
    }

    fn reading_covariance(&self) -> Matrix2<f64> {
        Matrix2::identity() * self.sigma * self.sigma
    }

    fn attitude(&self, r: &TiltReading, psi: f64) -> Result<Rotation<H, I>, SensorError> {
        self.validate(r)?;
        if !psi.is_finite() {
            return Err(SensorError::NonFinite {
                item: "heading ψ".into(),
            });
        }
        let theta = -r.beta;
        let gamma = (r.alpha.sin() / r.beta.cos()).clamp(-1.0, 1.0).asin();
        Ok(Rotation::<H, I>::ry(gamma) * Rotation::<H, H>::rx(theta) * Rotation::<H, H>::rz(psi))
    }

    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<TiltReading, SensorError> {
        if up.iter().any(|x| !x.is_finite()) {
            return Err(SensorError::NonFinite {
                item: "up vector".into(),
            });
        }
        let n = up.norm();
        if !(n > 0.0) {
            return Err(SensorError::BadAttitude {
                reason: "zero up vector".into(),
            });
        }
        let u = up / n;
        if !(u.z > 0.0) {
            return Err(SensorError::BadAttitude {
                reason: format!(
                    "the sensor is upside down or on its side (u_z = {:.6})",
                    u.z
                ),
            });
        }
        let r = TiltReading::new(u.x.clamp(-1.0, 1.0).asin(), u.y.clamp(-1.0, 1.0).asin());
        self.validate(&r)?;
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn attitude_up_vector_is_reading() {
        let inc = Inclinometer::default();
        let r = TiltReading::new(0.02, -0.013);
        let u = inc.up_vector(&r).unwrap().direction;
        let a = inc.attitude(&r, 1.1).unwrap();
        assert_relative_eq!(a.z_image(), u, epsilon = 1e-15);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let inc = Inclinometer::default();
        let r = TiltReading::new(0.05, 0.03);
        let j = inc.jacobian(&r).unwrap();
        let h = 1e-7;
        let up = |a, b| inc.up_vector(&TiltReading::new(a, b)).unwrap().direction;
        let da = (up(r.alpha + h, r.beta) - up(r.alpha - h, r.beta)) / (2.0 * h);
        let db = (up(r.alpha, r.beta + h) - up(r.alpha, r.beta - h)) / (2.0 * h);
        assert_relative_eq!(da, j.column(0).into_owned(), epsilon = 1e-8);
        assert_relative_eq!(db, j.column(1).into_owned(), epsilon = 1e-8);
    }

    #[test]
    fn bad_readings_are_errors() {
        let inc = Inclinometer::default();
        assert!(matches!(
            inc.up_vector(&TiltReading::new(f64::NAN, 0.0)),
            Err(SensorError::NonFinite { .. })
        ));
        assert!(matches!(
            inc.up_vector(&TiltReading::new(0.3, 0.0)),
            Err(SensorError::OutOfRange { axis: "alpha", .. })
        ));
        let wide = Inclinometer::new(2.0, 1e-5);
        assert!(matches!(
            wide.up_vector(&TiltReading::new(1.0, 1.0)),
            Err(SensorError::ImpossibleReading { .. })
        ));
        assert!(inc.reading_from_up(&Vector3::new(0.0, 0.0, -1.0)).is_err());
        assert!(inc.reading_from_up(&Vector3::zeros()).is_err());
    }
}
