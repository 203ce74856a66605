//! The three-axis accelerometer as a tilt sensor
//! ([`doc::model`, "Three-axis accelerometer"](crate::doc::model#three-axis-accelerometer); issue 10).
//! (the model is documented on [`Accelerometer`]).

use super::tilt::{reading_length_error, ReadingFault, SensorReading, TiltSensorModel};
use super::{SensorError, UpVector};
use crate::frames::{Rotation, H, I};
use crate::Invalid;
use nalgebra::{DMatrix, Matrix3, Matrix3xX, Vector3};
use serde::{Deserialize, Serialize};

/// An accelerometer reading `a_S = (a_x, a_y, a_z)`: the specific force in the sensor
/// frame, in units of g (1 at rest, pointing up).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AccelerometerReading {
    /// `a_x`, g.
    pub ax: f64,
    /// `a_y`, g.
    pub ay: f64,
    /// `a_z`, g.
    pub az: f64,
}

impl AccelerometerReading {
    /// A reading from its three components, in g.
    pub fn new(ax: f64, ay: f64, az: f64) -> Self {
        Self { ax, ay, az }
    }

    /// A reading from `[ax, ay, az]` in g (the dataset's `"accelerometer"` array).
    pub fn from_g(a: [f64; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }

    /// The reading as a vector, g.
    pub fn vector(&self) -> Vector3<f64> {
        Vector3::new(self.ax, self.ay, self.az)
    }

    /// `‖a_S‖`, g.
    pub fn magnitude(&self) -> f64 {
        self.vector().norm()
    }
}

impl From<[f64; 3]> for AccelerometerReading {
    fn from(a: [f64; 3]) -> Self {
        Self::from_g(a)
    }
}

impl From<Vector3<f64>> for AccelerometerReading {
    fn from(a: Vector3<f64>) -> Self {
        Self::new(a.x, a.y, a.z)
    }
}

/// `[ax, ay, az]`, g.
impl SensorReading for AccelerometerReading {
    const AXES: &'static [&'static str] = &["ax", "ay", "az"];
    const SENSOR: &'static str = "accelerometer";
    const UNIT: &'static str = "g";
    fn components(&self) -> Vec<f64> {
        vec![self.ax, self.ay, self.az]
    }
    fn component(&self, k: usize) -> f64 {
        match k {
            0 => self.ax,
            1 => self.ay,
            2 => self.az,
            _ => f64::NAN,
        }
    }
    fn from_components(sensor: &'static str, values: &[f64]) -> Result<Self, SensorError> {
        match values {
            [x, y, z] => Ok(Self::new(*x, *y, *z)),
            _ => Err(reading_length_error::<Self>(sensor, values.len())),
        }
    }
}

/// A three-axis accelerometer used as a tilt sensor: the kind in a Lighthouse base
/// station or a MEMS IMU.
///
/// At rest it reads the specific force in its frame S (written `I` in the crate's types,
/// see [`TiltSensorModel`]), in units of g:
///
/// ```text
/// a_S = R_HS e_z + ε,   ε ~ N(0, diag(σ_x², σ_y², σ_z²))
/// u_S = a_S / ‖a_S‖,    ∂u_S/∂a_S = (I − u_S u_Sᵀ) / ‖a_S‖
/// Σ_u = (I − u uᵀ) Σ_a (I − u uᵀ) / ‖a_S‖²
/// ```
///
/// A reading whose magnitude differs from 1 g by more than the tolerance is a fault
/// ([`SensorError::Shock`] above, [`SensorError::FreeFall`] below), and so is an axis at
/// its full scale ([`SensorError::Saturated`]). The attitude family is
/// `R_HS(ψ) = R_0(u_S) · Rz(ψ)` with the fixed
///
/// ```text
/// R_0(u) = Ry(γ) · Rx(θ),   θ = −asin(u_y),   γ = atan2(u_x, u_z)
/// ```
///
/// which carries `e_z` to `u` (`Ry(γ)Rx(θ)e_z = (sin γ cos θ, −sin θ, cos γ cos θ)`,
/// `cos θ = √(u_x² + u_z²)`), is defined for every direction (also upside down), and for
/// `u_z > 0` is the inclinometer's `Ry(γ) Rx(−β)` of the same up vector
/// (`γ = asin(u_x / cos β)`), so both sensors give the same member at the same ψ.
///
/// # Example
///
/// ```
/// use wmps::sensors::{Accelerometer, AccelerometerReading, TiltSensorModel};
/// let acc = Accelerometer::default();
/// let r = AccelerometerReading::new(0.01, -0.02, 0.999);
/// let u = acc.up_vector(&r)?.direction;
/// let att = acc.attitude(&r, 0.3)?;
/// assert!((att.z_image() - u).norm() < 1e-15);
/// assert!(acc.up_vector(&AccelerometerReading::new(0.0, 0.0, 1.2)).is_err()); // shock
/// # Ok::<(), wmps::sensors::SensorError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Accelerometer {
    /// 1σ of each axis `(σ_x, σ_y, σ_z)`, g, independent. Default 1e-4 g on each
    /// ([`doc::model`](crate::doc::model#three-axis-accelerometer): a good MEMS part, about 20″ of tilt).
    pub sigma: [f64; 3],
    /// Largest accepted `|‖a_S‖ − 1|`, g (relative to 1 g). Default 0.05 ([`doc::model`](crate::doc::model#three-axis-accelerometer)'s
    /// 5 %): beyond it the sensor is not reading gravity alone.
    pub magnitude_tolerance: f64,
    /// Full scale of each axis, g: `|a_k| ≥ full_scale` is saturation. Default 2 g, the
    /// smallest range common in MEMS parts, so only a clipped axis is refused.
    pub full_scale: f64,
}

impl Default for Accelerometer {
    fn default() -> Self {
        Self {
            sigma: [1e-4; 3],
            magnitude_tolerance: 0.05,
            full_scale: 2.0,
        }
    }
}

const AXES: [&str; 3] = ["ax", "ay", "az"];

impl Accelerometer {
    /// An accelerometer with the same 1σ on every axis (g) and the default tolerance
    /// and full scale.
    pub fn new(sigma: f64) -> Self {
        Self {
            sigma: [sigma; 3],
            ..Self::default()
        }
    }

    /// An accelerometer with a 1σ per axis (g).
    pub fn with_axis_sigmas(sigma: [f64; 3]) -> Self {
        Self {
            sigma,
            ..Self::default()
        }
    }

    fn check_parameters(&self) -> Result<(), SensorError> {
        for (k, s) in self.sigma.iter().enumerate() {
            if !(*s > 0.0 && s.is_finite()) {
                return Err(SensorError::InvalidParameter {
                    item: format!("accelerometer noise σ of {}", AXES[k]),
                    reason: Box::new(Invalid::NotPositiveAndFinite {
                        what: "",
                        value: *s,
                        unit: "g",
                    }),
                });
            }
        }
        if !(self.magnitude_tolerance > 0.0 && self.magnitude_tolerance < 1.0) {
            return Err(SensorError::InvalidParameter {
                item: "accelerometer magnitude tolerance".into(),
                reason: Box::new(Invalid::Breaks {
                    what: "",
                    value: self.magnitude_tolerance,
                    unit: "",
                    rule: "not in (0, 1)",
                }),
            });
        }
        if !(self.full_scale > 0.0 && self.full_scale.is_finite()) {
            return Err(SensorError::InvalidParameter {
                item: "accelerometer full scale".into(),
                reason: Box::new(Invalid::NotPositiveAndFinite {
                    what: "",
                    value: self.full_scale,
                    unit: "g",
                }),
            });
        }
        Ok(())
    }

    /// The reading's covariance `Σ_a = diag(σ_x², σ_y², σ_z²)`, g².
    pub fn covariance(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::from(self.sigma).component_mul(&Vector3::from(self.sigma)))
    }

    /// The fixed rotation `R_0(u) = Ry(atan2(u_x, u_z)) · Rx(−asin(u_y))` of the module
    /// documentation, for a unit `u`: `R_0(u) e_z = u`.
    pub fn base_attitude(u: &Vector3<f64>) -> Rotation<H, I> {
        let theta = -u.y.clamp(-1.0, 1.0).asin();
        let gamma = u.x.atan2(u.z);
        Rotation::<H, I>::ry(gamma) * Rotation::<H, H>::rx(theta)
    }
}

impl TiltSensorModel for Accelerometer {
    type Reading = AccelerometerReading;

    fn name(&self) -> &'static str {
        "accelerometer"
    }

    /// Finite on every axis (else [`SensorError::NonFinite`] naming it), no axis at full
    /// scale ([`SensorError::Saturated`]), `1 − tol ≤ ‖a‖ ≤ 1 + tol`
    /// ([`SensorError::FreeFall`] / [`SensorError::Shock`]).
    fn validate(&self, r: &AccelerometerReading) -> Result<(), SensorError> {
        let a = [r.ax, r.ay, r.az];
        for (k, v) in a.iter().enumerate() {
            if !v.is_finite() {
                return Err(SensorError::NonFinite {
                    item: format!("accelerometer reading {}", AXES[k]),
                });
            }
        }
        self.check_parameters()?;
        for (k, v) in a.iter().enumerate() {
            if v.abs() >= self.full_scale {
                return Err(SensorError::Saturated {
                    axis: AXES[k],
                    value: *v,
                    full_scale: self.full_scale,
                });
            }
        }
        let magnitude = r.magnitude();
        let tolerance = self.magnitude_tolerance;
        if magnitude > 1.0 + tolerance {
            return Err(SensorError::Shock {
                magnitude,
                tolerance,
            });
        }
        if magnitude < 1.0 - tolerance {
            return Err(SensorError::FreeFall {
                magnitude,
                tolerance,
            });
        }
        Ok(())
    }

    /// `u = a/‖a‖`, `Σ_u = P Σ_a P / ‖a‖²`, `P = I − u uᵀ`.
    fn up_vector(&self, r: &AccelerometerReading) -> Result<UpVector, SensorError> {
        self.validate(r)?;
        let a = r.vector();
        let n = a.norm();
        let u = a / n;
        let j = (Matrix3::identity() - u * u.transpose()) / n;
        let c = j * self.covariance() * j.transpose();
        Ok(UpVector {
            direction: u,
            // symmetric to the last bit
            covariance: (c + c.transpose()) * 0.5,
        })
    }

    /// `∂u/∂a = (I − u uᵀ) / ‖a‖` (3 × 3, 1/g).
    fn up_jacobian(&self, r: &AccelerometerReading) -> Result<Matrix3xX<f64>, SensorError> {
        self.validate(r)?;
        let a = r.vector();
        let n = a.norm();
        let u = a / n;
        let j = (Matrix3::identity() - u * u.transpose()) / n;
        Ok(Matrix3xX::from_fn(3, |i, k| j[(i, k)]))
    }

    fn reading_covariance(&self) -> DMatrix<f64> {
        let c = self.covariance();
        DMatrix::from_fn(3, 3, |i, k| c[(i, k)])
    }

    /// `R_HS(ψ) = R_0(u_S) · Rz(ψ)` ([`Accelerometer::base_attitude`]).
    fn attitude(&self, r: &AccelerometerReading, psi: f64) -> Result<Rotation<H, I>, SensorError> {
        let u = self.up_vector(r)?.direction;
        if !psi.is_finite() {
            return Err(SensorError::NonFinite {
                item: "heading ψ".into(),
            });
        }
        Ok(Self::base_attitude(&u) * Rotation::<H, H>::rz(psi))
    }

    /// The noise-free reading `a = u / ‖u‖` (1 g along the up vector).
    fn reading_from_up(&self, up: &Vector3<f64>) -> Result<AccelerometerReading, SensorError> {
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
        let r = AccelerometerReading::from(up / n);
        self.validate(&r)?;
        Ok(r)
    }

    /// As [`validate`](TiltSensorModel::validate), without allocation.
    #[inline]
    fn check(&self, r: &AccelerometerReading) -> Result<(), ReadingFault> {
        let a = [r.ax, r.ay, r.az];
        if a.iter().any(|v| !v.is_finite()) {
            return Err(ReadingFault::NotFinite);
        }
        if self.check_parameters().is_err() {
            return Err(ReadingFault::Refused);
        }
        for (k, v) in a.iter().enumerate() {
            if v.abs() >= self.full_scale {
                return Err(ReadingFault::Saturated {
                    axis: AXES[k],
                    full_scale: self.full_scale,
                });
            }
        }
        let magnitude = r.magnitude();
        let tolerance = self.magnitude_tolerance;
        if magnitude > 1.0 + tolerance {
            return Err(ReadingFault::Shock {
                magnitude,
                tolerance,
            });
        }
        if magnitude < 1.0 - tolerance {
            return Err(ReadingFault::FreeFall {
                magnitude,
                tolerance,
            });
        }
        Ok(())
    }

    #[inline]
    fn up_direction(&self, r: &AccelerometerReading) -> Option<Vector3<f64>> {
        self.check(r).ok()?;
        Some(r.vector().normalize())
    }

    /// `u = a/‖a‖` and `R_0(u)` ([`Accelerometer::base_attitude`]) without
    /// trigonometry: `cos θ = √(u_x² + u_z²)`, `sin θ = −u_y`, `sin γ = u_x / cos θ`,
    /// `cos γ = u_z / cos θ` (γ = 0 where `cos θ = 0`, as `atan2(0, 0)`).
    #[inline]
    fn up_and_attitude(&self, r: &AccelerometerReading) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let u = self.up_direction(r)?;
        let ct = (u.x * u.x + u.z * u.z).sqrt();
        let st = -u.y;
        let (sg, cg) = if ct > 0.0 {
            (u.x / ct, u.z / ct)
        } else {
            (0.0, 1.0)
        };
        let a = Matrix3::new(cg, sg * st, sg * ct, 0.0, ct, -st, -sg, cg * st, cg * ct);
        Some((u, a))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_attitude_agrees_with_the_inclinometer_when_upright() {
        use crate::sensors::{Inclinometer, TiltReading};
        let inc = Inclinometer::default();
        let r = TiltReading::new(0.03, -0.05);
        let u = inc.up_vector(&r).unwrap().direction;
        let a = Accelerometer::base_attitude(&u) * Rotation::<H, H>::rz(0.8);
        let b = inc.attitude(&r, 0.8).unwrap();
        assert!((a.matrix() - b.matrix()).norm() < 1e-15);
    }

    #[test]
    fn fast_attitude_is_the_base_attitude() {
        let acc = Accelerometer::default();
        for a in [
            Vector3::new(0.01, -0.02, 0.999),
            Vector3::new(0.5, 0.3, -0.8),
            Vector3::new(-0.7, 0.7, 0.1),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
        ] {
            let r = AccelerometerReading::from(a.normalize());
            let (u, m) = acc.up_and_attitude(&r).unwrap();
            let b = Accelerometer::base_attitude(&u);
            assert!((m - b.matrix()).abs().max() < 1e-15, "{a}");
            assert!((m * Vector3::z() - u).norm() < 1e-15);
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let acc = Accelerometer::default();
        let r = AccelerometerReading::new(0.2, -0.3, 0.93);
        let j = acc.up_jacobian(&r).unwrap();
        let h = 1e-7;
        for k in 0..3 {
            let mut p = r.components();
            let mut m = r.components();
            p[k] += h;
            m[k] -= h;
            let up = |v: &[f64]| {
                acc.up_vector(&AccelerometerReading::from_components("accelerometer", v).unwrap())
                    .unwrap()
                    .direction
            };
            let d = (up(&p) - up(&m)) / (2.0 * h);
            assert!((d - j.column(k)).norm() < 1e-8);
        }
    }
}
