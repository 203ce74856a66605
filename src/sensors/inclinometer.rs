//! The two-axis inclinometer as a tilt sensor (paper eq. 2–3;
//! [`doc::model`, "Two-axis inclinometer"](crate::doc::model#two-axis-inclinometer)).

use super::tilt::{reading_length_error, ReadingFault, SensorReading, TiltSensorModel};
use super::{SensorError, UpVector, ARCSEC};
use crate::frames::{Rotation, H, I};
use crate::Invalid;
use nalgebra::{DMatrix, Matrix2, Matrix3, Matrix3x2, Matrix3xX, Vector3};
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

/// The two-axis inclinometer of [`doc::model`](crate::doc::model#two-axis-inclinometer):
/// `sin α = e_x · u_I`, `sin β = e_y · u_I`, `u_I = (sin α, sin β, √(1 − sin²α − sin²β))`,
/// and the attitude family `R_HI(ψ) = Ry(γ) · Rx(θ) · Rz(ψ)`, `θ = −β`,
/// `γ = asin(sin α / cos β)` (paper eq. 2–3, with [`doc::model`](crate::doc::model#two-axis-inclinometer)'s axis labels).
///
/// ```
/// use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};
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

    /// `∂u_I/∂(α, β)` (3×2) at a valid reading: the fixed-size core of
    /// [`TiltSensorModel::up_jacobian`].
    pub(super) fn jacobian_2(&self, r: &TiltReading) -> Result<Matrix3x2<f64>, SensorError> {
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

    /// `Σ_αβ = σ² I₂`: the fixed-size core of [`TiltSensorModel::reading_covariance`].
    pub(super) fn covariance_2(&self) -> Matrix2<f64> {
        Matrix2::identity() * self.sigma * self.sigma
    }
}

/// `[alpha, beta]`, radians.
impl SensorReading for TiltReading {
    const AXES: &'static [&'static str] = &["alpha", "beta"];
    const SENSOR: &'static str = "inclinometer";
    const UNIT: &'static str = "rad";
    fn components(&self) -> Vec<f64> {
        vec![self.alpha, self.beta]
    }
    fn component(&self, k: usize) -> f64 {
        match k {
            0 => self.alpha,
            1 => self.beta,
            _ => f64::NAN,
        }
    }
    fn from_components(sensor: &'static str, values: &[f64]) -> Result<Self, SensorError> {
        match values {
            [a, b] => Ok(Self::new(*a, *b)),
            _ => Err(reading_length_error::<Self>(sensor, values.len())),
        }
    }
}

/// The two-axis inclinometer of [`doc::model`](crate::doc::model#two-axis-inclinometer) (paper eq. 2–3):
/// `u_I = (sin α, sin β, √(1 − sin²α − sin²β))`,
/// `R_HI(ψ) = Ry(γ) Rx(−β) Rz(ψ)`, `γ = asin(sin α / cos β)`,
/// `∂u/∂(α, β) = [cos α, 0; 0, cos β; −sin α cos α / u_z, −sin β cos β / u_z]`,
/// `Σ_r = σ² I₂`.
impl TiltSensorModel for Inclinometer {
    type Reading = TiltReading;
    fn name(&self) -> &'static str {
        "inclinometer"
    }
    fn validate(&self, r: &TiltReading) -> Result<(), SensorError> {
        if !r.alpha.is_finite() || !r.beta.is_finite() {
            return Err(SensorError::NonFinite {
                item: "inclinometer reading".into(),
            });
        }
        if !(self.range > 0.0) || !self.range.is_finite() {
            return Err(SensorError::InvalidParameter {
                item: "inclinometer range".into(),
                reason: Box::new(Invalid::NotPositiveFinite {
                    value: self.range,
                    what: "angle",
                }),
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
        let j = self.jacobian_2(r)?;
        let covariance = j * self.covariance_2() * j.transpose();
        Ok(UpVector {
            direction,
            covariance,
        })
    }
    fn up_jacobian(&self, r: &TiltReading) -> Result<Matrix3xX<f64>, SensorError> {
        let j = self.jacobian_2(r)?;
        Ok(Matrix3xX::from_fn(2, |i, k| j[(i, k)]))
    }
    fn reading_covariance(&self) -> DMatrix<f64> {
        let c = self.covariance_2();
        DMatrix::from_fn(2, 2, |i, k| c[(i, k)])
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
                reason: Box::new(Invalid::Required("zero up vector")),
            });
        }
        let u = up / n;
        if !(u.z > 0.0) {
            return Err(SensorError::BadAttitude {
                reason: Box::new(Invalid::UpsideDown { u_z: u.z }),
            });
        }
        let r = TiltReading::new(u.x.clamp(-1.0, 1.0).asin(), u.y.clamp(-1.0, 1.0).asin());
        self.validate(&r)?;
        Ok(r)
    }
    /// Without trigonometry when the range is below 45° (then `sin²α + sin²β < 1`
    /// always holds).
    #[inline]
    fn check(&self, r: &TiltReading) -> Result<(), ReadingFault> {
        let range = self.range;
        // The common case in four comparisons (false for NaN, so NaN goes on below).
        if r.alpha.abs() <= range
            && r.beta.abs() <= range
            && range > 0.0
            && range < std::f64::consts::FRAC_PI_4
        {
            return Ok(());
        }
        if !(r.alpha.is_finite() && r.beta.is_finite()) {
            return Err(ReadingFault::NotFinite);
        }
        if !(range > 0.0 && range.is_finite()) {
            return Err(ReadingFault::Refused);
        }
        for (axis, v) in [("alpha", r.alpha), ("beta", r.beta)] {
            if v.abs() > range {
                return Err(ReadingFault::OutOfRange { axis, range });
            }
        }
        if range < std::f64::consts::FRAC_PI_4 || r.alpha.sin().powi(2) + r.beta.sin().powi(2) < 1.0
        {
            Ok(())
        } else {
            Err(ReadingFault::Impossible)
        }
    }
    #[inline]
    fn up_direction(&self, r: &TiltReading) -> Option<Vector3<f64>> {
        inclinometer_up_and_attitude(r, self.range, false).map(|(u, _)| u)
    }
    #[inline]
    fn up_and_attitude(&self, r: &TiltReading) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        inclinometer_up_and_attitude(r, self.range, true)
    }
}

/// The inclinometer's up vector and eq. 2–3 attitude `Ry(γ)Rx(θ)` without allocation or
/// inverse trigonometry; `None` when the reading is unusable. (The zero matrix when
/// `need_attitude` is false.)
#[inline]
fn inclinometer_up_and_attitude(
    r: &TiltReading,
    range: f64,
    need_attitude: bool,
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    if !(r.alpha.abs() <= range && r.beta.abs() <= range) {
        return None; // also catches NaN
    }
    let sa = r.alpha.sin();
    let (sb, cb) = r.beta.sin_cos();
    let z2 = 1.0 - sa * sa - sb * sb;
    if z2.is_nan() || z2 <= 0.0 {
        return None;
    }
    let uz = z2.sqrt();
    let u = Vector3::new(sa, sb, uz);
    if !need_attitude {
        return Some((u, Matrix3::zeros()));
    }
    // R_HI(0) = Ry(γ) Rx(θ), θ = −β, sin γ = sin α / cos β (docs/model.md).
    let sg = (sa / cb).clamp(-1.0, 1.0);
    let cg = (1.0 - sg * sg).sqrt();
    let (st, ct) = (-sb, cb);
    let a = Matrix3::new(cg, sg * st, sg * ct, 0.0, ct, -st, -sg, cg * st, cg * ct);
    Some((u, a))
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
        let j = inc.jacobian_2(&r).unwrap();
        assert_eq!(
            inc.up_jacobian(&r).unwrap(),
            Matrix3xX::from_fn(2, |i, k| j[(i, k)])
        );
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
