//! Rotary-laser transmitters: fan planes, scan angles and timing (paper eq. 6;
//! [`doc::model`, "Rotary-laser transmitter"](crate::doc::model#rotary-laser-transmitter)).

use super::{SensorError, ARCSEC};
use crate::frames::rz;
use crate::Invalid;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// One fan-shaped laser plane of a transmitter head, at head angle 0, in T:
/// the plane `{p : n · p + d = 0}` (`‖n‖ = 1`, `n` not parallel to `z_T`) and the
/// fan direction `f` — unit, horizontal, in the plane — on whose side the module emits.
/// The fan is the half-plane `{p : n·p + d = 0, f·p > 0}`.
///
/// At head angle θ (counter-clockwise about `+z_T`) the plane is
/// `{p : (Rz(θ) n) · p + d = 0}`. Writing `n = (s cos μ, s sin μ, c)` and
/// `p = (ρ cos ϕ, ρ sin ϕ, z)`, the plane passes through `p` where
/// `s ρ cos(ϕ − θ − μ) = −(c z + d)`; of the two roots per turn, the one with
/// `f · Rz(−θ) p > 0` is on the fan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FanPlane {
    normal: Vector3<f64>,
    offset: f64,
    fan: Vector3<f64>,
    // cached: s = ‖n_xy‖, μ = atan2(n_y, n_x), c = n_z, sign with f = sign (e_z × n)/s
    s: f64,
    mu: f64,
    sign: f64,
}

/// Tolerance on unit length, horizontality and in-plane-ness ([`doc::formats`](crate::doc::formats): 1e-9).
pub const PLANE_TOLERANCE: f64 = 1e-9;

impl FanPlane {
    /// A fan plane from its normal, offset (metres) and fan direction. The normal is
    /// normalised when within 1e-9 of unit length.
    ///
    /// # Errors
    /// Non-finite values; a normal not unit within 1e-9 or parallel to `z_T`; a fan
    /// direction not unit, horizontal and in the plane within 1e-9.
    pub fn new(normal: Vector3<f64>, offset: f64, fan: Vector3<f64>) -> Result<Self, SensorError> {
        Self::new_indexed(0, normal, offset, fan)
    }

    /// As [`new`](Self::new), naming the fan's index in errors.
    pub fn new_indexed(
        index: usize,
        normal: Vector3<f64>,
        offset: f64,
        fan: Vector3<f64>,
    ) -> Result<Self, SensorError> {
        let bad = |reason: Invalid| SensorError::InvalidPlane {
            fan: index,
            reason: Box::new(reason),
        };
        if normal.iter().chain(fan.iter()).any(|x| !x.is_finite()) || !offset.is_finite() {
            return Err(bad(Invalid::Required(
                "normal, offset and fan must be finite",
            )));
        }
        let nn = normal.norm();
        if !((nn - 1.0).abs() <= PLANE_TOLERANCE) {
            return Err(bad(Invalid::NotUnitWithin {
                what: "normal",
                norm: nn,
                tolerance: PLANE_TOLERANCE,
            }));
        }
        // Keep a normal that is unit to round-off bit for bit (exact file round trips).
        let n = if (nn - 1.0).abs() <= 4.0 * f64::EPSILON {
            normal
        } else {
            normal / nn
        };
        let s = (n.x * n.x + n.y * n.y).sqrt();
        if !(s > 1e-6) {
            return Err(bad(Invalid::Required(
                "normal is parallel to the spin axis z_T: the plane never sweeps",
            )));
        }
        let fnorm = fan.norm();
        if !((fnorm - 1.0).abs() <= PLANE_TOLERANCE) {
            return Err(bad(Invalid::NotUnitWithin {
                what: "fan direction",
                norm: fnorm,
                tolerance: PLANE_TOLERANCE,
            }));
        }
        if !(fan.z.abs() <= PLANE_TOLERANCE) {
            return Err(bad(Invalid::Deviation {
                what: "fan direction",
                rule: "horizontal",
                symbol: "f_z",
                value: fan.z,
            }));
        }
        if !(fan.dot(&n).abs() <= PLANE_TOLERANCE) {
            return Err(bad(Invalid::Deviation {
                what: "fan direction",
                rule: "in the plane",
                symbol: "f·n",
                value: fan.dot(&n),
            }));
        }
        let e = Vector3::z().cross(&n) / s;
        let sign = if fan.dot(&e) >= 0.0 { 1.0 } else { -1.0 };
        Ok(Self {
            normal: n,
            offset,
            fan: if (fnorm - 1.0).abs() <= 4.0 * f64::EPSILON {
                fan
            } else {
                fan / fnorm
            },
            s,
            mu: n.y.atan2(n.x),
            sign,
        })
    }

    /// A fan plane from its normal and offset, with the fan on the side
    /// `sign · (e_z × n)` (`sign` ≥ 0 means +).
    pub fn from_normal(normal: Vector3<f64>, offset: f64, sign: f64) -> Result<Self, SensorError> {
        let n = normal.normalize();
        let e = Vector3::z().cross(&n);
        let en = e.norm();
        if !(en > 1e-6) || !en.is_finite() {
            return Err(SensorError::InvalidPlane {
                fan: 0,
                reason: Box::new(Invalid::Required(
                    "normal is parallel to the spin axis z_T or not finite",
                )),
            });
        }
        let f = e / en * if sign >= 0.0 { 1.0 } else { -1.0 };
        Self::new(n, offset, f)
    }

    /// The typical fan of [`doc::model`](crate::doc::model#rotary-laser-transmitter): fan direction `f = (cos ζ, sin ζ, 0)`, the plane
    /// containing the spin axis tilted by τ about `f`:
    /// `n = normalize(f × Rot(f, τ) e_z)`, offset `d` (metres).
    pub fn typical(zeta: f64, tau: f64, offset: f64) -> Result<Self, SensorError> {
        let f = Vector3::new(zeta.cos(), zeta.sin(), 0.0);
        let axis = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(f), tau)
            * Vector3::z();
        let n = f.cross(&axis).normalize();
        Self::new(n, offset, f)
    }

    /// The unit normal `n` at head angle 0.
    pub fn normal(&self) -> &Vector3<f64> {
        &self.normal
    }
    /// The offset `d`, metres.
    pub fn offset(&self) -> f64 {
        self.offset
    }
    /// The fan direction `f` at head angle 0.
    pub fn fan(&self) -> &Vector3<f64> {
        &self.fan
    }

    /// The normal at head angle θ, `Rz(θ) n`.
    pub fn normal_at(&self, theta: f64) -> Vector3<f64> {
        rz(theta) * self.normal
    }

    /// The plane equation's value `(Rz(θ) n) · p + d` (metres): zero when the plane at
    /// head angle θ passes through `p` (in T).
    pub fn plane_residual(&self, theta: f64, p: &Vector3<f64>) -> f64 {
        self.normal_at(theta).dot(p) + self.offset
    }

    /// `f · Rz(−θ) p`: positive when `p` is on the fan side of the plane at head angle θ.
    pub fn fan_side(&self, theta: f64, p: &Vector3<f64>) -> f64 {
        (rz(theta) * self.fan).dot(p)
    }

    /// The scan angle θ ∈ [0, 2π) at which the fan sweeps `p` (in T):
    /// `θ = ϕ − μ − sign · acos(κ)`, `κ = −(c z + d) / (s ρ)`.
    ///
    /// # Errors
    /// Non-finite `p`; `|c z + d| ≥ s ρ` (the fan never reaches `p`; includes `ρ = 0`).
    pub fn scan_angle(&self, p: &Vector3<f64>) -> Result<f64, SensorError> {
        self.scan_angle_indexed(0, p)
    }

    pub(crate) fn scan_angle_indexed(
        &self,
        fan: usize,
        p: &Vector3<f64>,
    ) -> Result<f64, SensorError> {
        let polar = FanPolar::of(fan, p)?;
        self.scan_angle_polar(fan, p, &polar)
    }

    /// The scan angles of every fan of `fans` at `p`, handed to `each(m, θ_m)` in fan
    /// order, with one `atan2` and one `√` for all of them: bit for bit
    /// `fans[m].scan_angle(p)` for each fan (errors included, the first fan's first).
    pub(crate) fn scan_angles_each(
        fans: &[FanPlane],
        p: &Vector3<f64>,
        mut each: impl FnMut(usize, f64),
    ) -> Result<(), SensorError> {
        if fans.is_empty() {
            return Ok(());
        }
        let polar = FanPolar::of(0, p)?;
        for (m, f) in fans.iter().enumerate() {
            each(m, f.scan_angle_polar(m, p, &polar)?);
        }
        Ok(())
    }

    /// The scan angle from the point's shared [`FanPolar`] (ρ, ϕ): bit for bit
    /// [`scan_angle_indexed`](Self::scan_angle_indexed), with one `atan2` for every fan
    /// that sweeps the same point.
    fn scan_angle_polar(
        &self,
        fan: usize,
        p: &Vector3<f64>,
        polar: &FanPolar,
    ) -> Result<f64, SensorError> {
        let rho = polar.rho;
        let rhs = -(self.normal.z * p.z + self.offset);
        let kappa = rhs / (self.s * rho);
        if !(kappa.abs() < 1.0) {
            return Err(SensorError::Unreachable {
                fan,
                x: p.x,
                y: p.y,
                z: p.z,
                reason: "the plane passes above or below it at every head angle",
            });
        }
        let theta = (polar.phi - self.mu - self.sign * kappa.acos()).rem_euclid(TAU);
        // rem_euclid can round up to TAU itself.
        Ok(if theta >= TAU { 0.0 } else { theta })
    }

    /// The gradient `∂θ/∂p` of the scan angle with respect to the point (in T), at the
    /// scan angle θ that sweeps it (implicit differentiation of the plane equation):
    /// `∂θ/∂p = −Rz(θ) n / (s ρ sin(ϕ − θ − μ))`.
    pub fn scan_angle_gradient(&self, theta: f64, p: &Vector3<f64>) -> Vector3<f64> {
        let q = rz(-theta) * p;
        // ∂g/∂θ = s ρ sin(ϕ − θ − μ) = s · sign · (f · q)
        let dg_dtheta = self.s * self.sign * self.fan.dot(&q);
        -self.normal_at(theta) / dg_dtheta
    }
}

/// A point's polar coordinates about the spin axis, `ρ = √(x² + y²) > 0` and
/// `ϕ = atan2(y, x)`, shared by every flat fan that sweeps it (the same numbers for
/// each fan, so sharing them changes no scan angle).
#[derive(Debug, Clone, Copy)]
struct FanPolar {
    rho: f64,
    phi: f64,
}

impl FanPolar {
    /// The polar coordinates of `p`, with fan `fan`'s errors for a non-finite point or
    /// one on the spin axis.
    #[inline]
    fn of(fan: usize, p: &Vector3<f64>) -> Result<Self, SensorError> {
        if p.iter().any(|x| !x.is_finite()) {
            return Err(SensorError::NonFinite {
                item: format!("point swept by fan {}", fan + 1),
            });
        }
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        if !(rho > 0.0) {
            return Err(SensorError::Unreachable {
                fan,
                x: p.x,
                y: p.y,
                z: p.z,
                reason: "the point lies on the spin axis",
            });
        }
        Ok(Self {
            rho,
            phi: p.y.atan2(p.x),
        })
    }
}

/// Head timing: a sync pulse at head angle 0, one revolution every `period` seconds;
/// `θ = 2π (t − t_sync) / T_rev mod 2π` ([`doc::model`](crate::doc::model#rotary-laser-transmitter)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScanTiming {
    /// Seconds per revolution. Default 1/30 s (1800 rpm), a typical head speed; set the
    /// instrument's own.
    pub period: f64,
}

impl Default for ScanTiming {
    fn default() -> Self {
        Self { period: 1.0 / 30.0 }
    }
}

impl ScanTiming {
    fn check(&self) -> Result<(), SensorError> {
        if !(self.period > 0.0) || !self.period.is_finite() {
            return Err(SensorError::InvalidTiming {
                reason: Box::new(Invalid::NotPositiveAndFinite {
                    what: "revolution period",
                    value: self.period,
                    unit: "s",
                }),
            });
        }
        Ok(())
    }

    /// Scan angle from the sync time and the sweep time, `2π (t − t_sync) / T mod 2π`.
    pub fn angle(&self, t_sync: f64, t: f64) -> Result<f64, SensorError> {
        self.check()?;
        if !t_sync.is_finite() || !t.is_finite() {
            return Err(SensorError::InvalidTiming {
                reason: Box::new(Invalid::Required("sync or sweep time is not finite")),
            });
        }
        let th = (TAU * (t - t_sync) / self.period).rem_euclid(TAU);
        Ok(if th >= TAU { 0.0 } else { th })
    }

    /// The first sweep time at or after `t_sync` at which the head is at angle θ.
    pub fn time(&self, t_sync: f64, theta: f64) -> Result<f64, SensorError> {
        self.check()?;
        if !t_sync.is_finite() || !theta.is_finite() {
            return Err(SensorError::InvalidTiming {
                reason: Box::new(Invalid::Required("sync time or angle is not finite")),
            });
        }
        Ok(t_sync + theta.rem_euclid(TAU) / TAU * self.period)
    }

    /// 1σ of a scan angle from a timing jitter of `sigma_t` seconds: `2π σ_t / T`.
    pub fn angle_sigma(&self, sigma_t: f64) -> f64 {
        TAU * sigma_t / self.period
    }
}

/// The fan-plane transmitter of [`doc::model`](crate::doc::model#rotary-laser-transmitter): two fans, timing and scan-angle noise.
#[derive(Debug, Clone, PartialEq)]
pub struct FanTransmitter {
    fans: [FanPlane; 2],
    /// Head timing.
    pub timing: ScanTiming,
    /// 1σ of a scan angle, radians. Default 2.6″/3 ≈ 0.87″ (the paper's 2.6″ is 3σ).
    pub sigma: f64,
}

impl FanTransmitter {
    /// A transmitter with these two fans and the default timing and noise.
    pub fn new(fans: [FanPlane; 2]) -> Self {
        Self {
            fans,
            timing: ScanTiming::default(),
            sigma: 2.6 / 3.0 * ARCSEC,
        }
    }

    /// The typical transmitter of [`doc::model`](crate::doc::model#rotary-laser-transmitter): `ζ = (0°, 90°)`, `τ = (+30°, −30°)`,
    /// `d = (+3, −2)` mm.
    ///
    /// ```
    /// use wmps::sensors::{FanTransmitter, SweepModel};
    /// let tx = FanTransmitter::typical();
    /// let th = tx.scan_angles(&nalgebra::Vector3::new(3.0, 1.0, 0.5))?;
    /// assert_eq!(th.len(), 2);
    /// # Ok::<(), wmps::sensors::SensorError>(())
    /// ```
    pub fn typical() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        // The typical geometry is valid by construction: these cannot fail.
        let f1 = FanPlane::typical(0.0, 30.0 * deg, 0.003);
        let f2 = FanPlane::typical(90.0 * deg, -30.0 * deg, -0.002);
        match (f1, f2) {
            (Ok(a), Ok(b)) => Self::new([a, b]),
            _ => unreachable!("the typical fan geometry is valid"),
        }
    }

    /// The two fans.
    pub fn fan_planes(&self) -> &[FanPlane; 2] {
        &self.fans
    }
}

impl Default for FanTransmitter {
    fn default() -> Self {
        Self::typical()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::SweepModel;
    use approx::assert_relative_eq;

    #[test]
    fn typical_matches_model_md() {
        let tx = FanTransmitter::typical();
        let n0 = tx.fans[0].normal();
        assert_relative_eq!(
            *n0,
            Vector3::new(0.0, -(3f64.sqrt()) / 2.0, -0.5),
            epsilon = 1e-15
        );
        let n1 = tx.fans[1].normal();
        assert_relative_eq!(
            *n1,
            Vector3::new(3f64.sqrt() / 2.0, 0.0, 0.5),
            epsilon = 1e-15
        );
    }

    #[test]
    fn scan_angle_gradient_matches_finite_differences() {
        let tx = FanTransmitter::typical();
        let p = Vector3::new(2.0, -3.0, 0.7);
        for m in 0..2 {
            let f = &tx.fans[m];
            let th = f.scan_angle(&p).unwrap();
            let g = f.scan_angle_gradient(th, &p);
            let h = 1e-6;
            for k in 0..3 {
                let mut dp = Vector3::zeros();
                dp[k] = h;
                let a = f.scan_angle(&(p + dp)).unwrap();
                let b = f.scan_angle(&(p - dp)).unwrap();
                let mut d = a - b;
                if d > std::f64::consts::PI {
                    d -= TAU;
                }
                if d < -std::f64::consts::PI {
                    d += TAU;
                }
                assert_relative_eq!(d / (2.0 * h), g[k], epsilon = 1e-6);
            }
        }
    }

    #[test]
    fn unreachable_points_are_errors() {
        let tx = FanTransmitter::typical();
        assert!(matches!(
            tx.scan_angle(0, &Vector3::new(0.0, 0.0, 1.0)),
            Err(SensorError::Unreachable { fan: 0, .. })
        ));
        // Far above: the 30° fans cannot reach 60° elevation.
        assert!(tx.scan_angle(1, &Vector3::new(1.0, 0.0, 5.0)).is_err());
        assert!(tx.scan_angle(2, &Vector3::new(1.0, 0.0, 0.0)).is_err());
        assert!(tx.scan_angle(0, &Vector3::new(f64::NAN, 0.0, 0.0)).is_err());
    }

    #[test]
    fn invalid_planes_are_errors() {
        assert!(FanPlane::new(Vector3::z(), 0.0, Vector3::x()).is_err());
        assert!(FanPlane::new(Vector3::new(0.0, 1.1, 0.0), 0.0, Vector3::x()).is_err());
        assert!(FanPlane::new(Vector3::y(), 0.0, Vector3::z()).is_err());
        assert!(FanPlane::new(Vector3::y(), 0.0, Vector3::y()).is_err());
        assert!(FanPlane::new(Vector3::y(), f64::NAN, Vector3::x()).is_err());
    }

    #[test]
    fn shared_polar_angles_are_the_per_fan_angles_bit_for_bit() {
        let tx = FanTransmitter::typical();
        let mut pts = vec![
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, 0.0, 5.0),
            Vector3::new(f64::NAN, 0.0, 0.0),
            Vector3::new(-3.0, -0.0, 0.2),
        ];
        for k in 0..500 {
            let a = k as f64 * 0.377;
            let r = 0.5 + (k % 13) as f64 * 0.7;
            pts.push(Vector3::new(
                r * a.cos(),
                r * a.sin(),
                (k % 9) as f64 * 0.6 - 2.4,
            ));
        }
        for p in pts {
            let mut got = Vec::new();
            let shared = FanPlane::scan_angles_each(&tx.fans, &p, |m, th| got.push((m, th)));
            let want: Vec<_> = (0..2).map(|m| tx.scan_angle(m, &p)).collect();
            match want.iter().position(|w| w.is_err()) {
                Some(first) => {
                    assert_eq!(shared.unwrap_err(), *want[first].as_ref().unwrap_err());
                    assert_eq!(got.len(), first);
                }
                None => {
                    assert!(shared.is_ok());
                    assert_eq!(got.len(), 2);
                }
            }
            for (m, th) in got {
                assert_eq!(th.to_bits(), want[m].as_ref().unwrap().to_bits(), "{p:?}");
            }
        }
    }
}
