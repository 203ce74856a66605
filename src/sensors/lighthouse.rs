//! The Lighthouse v2 base station as a sweep model
//! ([`doc::model`, "Lighthouse v2 base station"](crate::doc::model#lighthouse-v2-base-station); issue 10).
//! (the model is documented on [`LighthouseV2`]).

use super::sweep::{check_fan, SweepModel, SweepPlane};
use super::{FanPlane, FanTransmitter, SensorError, ARCSEC};
use crate::Invalid;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, PI, TAU};

/// The nominal tilts `t_m` of the two sweep planes, radians: `(−30°, +30°)`.
pub const SWEEP_PLANE_TILTS: [f64; 2] = [-FRAC_PI_6, FRAC_PI_6];

/// The per-sweep calibration a Lighthouse v2 base station broadcasts in its OOTX frame
/// (radians; `gibmag` is a scan-angle amplitude in radians). Keys as in [`doc::formats`](crate::doc::formats);
/// each is optional in a file and defaults to 0.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepCalibration {
    /// Tilt correction: the sweep plane's tilt is `t_m − tilt`.
    pub tilt: f64,
    /// Phase: subtracted from the scan angle.
    pub phase: f64,
    /// Phase of the gibbous term.
    pub gibphase: f64,
    /// Amplitude of the gibbous term `gibmag · cos(a + gibphase)`.
    pub gibmag: f64,
    /// Curvature of the sweep (not modelled: must be 0).
    pub curve: f64,
    /// Phase of the ogee term (used only with `ogeemag`).
    pub ogeephase: f64,
    /// Amplitude of the ogee term (not modelled: must be 0).
    pub ogeemag: f64,
}

impl SweepCalibration {
    /// A sweep with phase, tilt and gibbous terms (curve and ogee zero).
    pub fn new(tilt: f64, phase: f64, gibphase: f64, gibmag: f64) -> Self {
        Self {
            tilt,
            phase,
            gibphase,
            gibmag,
            ..Self::default()
        }
    }
}

/// The field of view a station sweeps: points with `|atan2(y, x)| ≤ half_azimuth` and
/// `|atan2(z, √(x² + y²))| ≤ half_elevation` (radians, in T).
///
/// Default 75° × 55° (half-widths of 150° horizontal × 110° vertical, the field of view
/// Valve publishes for the SteamVR Base Station 2.0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FieldOfView {
    /// Half-width in azimuth, radians, in `(0, π]`.
    pub half_azimuth: f64,
    /// Half-height in elevation, radians, in `(0, π/2]`.
    pub half_elevation: f64,
}

impl Default for FieldOfView {
    fn default() -> Self {
        Self {
            half_azimuth: 75f64.to_radians(),
            half_elevation: 55f64.to_radians(),
        }
    }
}

/// A Lighthouse v2 base station: two sweeps with their OOTX calibration, a field of view
/// and the scan-angle noise.
///
/// # Frame
/// The base station's frame is the crate's T: `z_T` the rotor axis, `x_T` straight
/// ahead (the direction of scan angle 0 of the ideal station), `y_T = z_T × x_T`. It is
/// the frame of the Crazyflie firmware's model (`x` forward, `z` the rotor axis), so
/// points pass unchanged.
///
/// # Forward model
/// For `p_T = (x, y, z)` and sweep `m` (0-based here, 1-based in messages) with the
/// nominal plane tilts `t₀ = −30°`, `t₁ = +30°` ([`SWEEP_PLANE_TILTS`]):
///
/// ```text
/// a = atan2(y, x),   r = √(x² + y²),   k_m = tan(t_m − tilt_m),   w = z k_m / r
/// θ_m = a + asin(w) − phase_m + gibmag_m · cos(a + gibphase_m)      (mod 2π, in [0, 2π))
/// ```
///
/// which is the firmware's `lighthouseCalibrationMeasurementModelLh2`
/// (`base − (phase + compGib)`, `compGib = −gibmag · cos(a + gibphase)`). With every
/// parameter zero each sweep is the flat fan `n_m ∝ (0, cos t_m, sin t_m)`, `d = 0`,
/// `f = +x_T` ([`doc::model`](crate::doc::model#lighthouse-v2-base-station)); with only `phase` and `tilt` it is still a flat fan
/// ([`LighthouseV2::as_fan_transmitter`]); the gibbous term bends it.
///
/// Gradient (1/m):
///
/// ```text
/// ∂a/∂p = (−y, x, 0) / r²,    ∂w/∂p = k_m (−z x / r³, −z y / r³, 1 / r)
/// ∂θ_m/∂p = (1 − gibmag_m sin(a + gibphase_m)) ∂a/∂p + ∂w/∂p / √(1 − w²)
/// ```
///
/// # Reach
/// A point is refused (the firmware clips; the crate refuses) where `r = 0`, where it lies
/// outside the stated field of view ([`FieldOfView`], default 150° × 110°, Valve's
/// published figure for the SteamVR Base Station 2.0), or where `|w| ≥ 1`.
///
/// # `curve` and `ogee`
/// The OOTX frame also carries `curve`, `ogeephase`, `ogeemag`. The firmware's LH2 model,
/// the reference named by the issue, does not use them (its source leaves them as a
/// to-do), so there is no independent reference to test a model of them against:
/// [`LighthouseV2::new`] refuses a non-zero `curve` or `ogeemag` with
/// [`SensorError::UnsupportedCalibration`] naming the sweep and the parameter
/// (`ogeephase` is harmless while `ogeemag` is zero and is accepted).
///
/// # cflib
/// cflib's `LighthouseBsVector.from_cart(p)` gives the ideal sweeps as
/// `h + asin(q · tan(∓30°))` with `h = atan2(y, x)`, `q = tan(v)/√(1 + tan² h)`,
/// `v = atan2(z, x)`. For `x > 0` this is `q = z / r` and the angle equals the ideal
/// `θ_m` wrapped into `(−π, π]` (ours is the same number mod 2π); for `x < 0` cflib's `q`
/// changes sign and differs from the firmware formula — such points are behind the
/// station, outside its field of view, and refused here. `scripts/lighthouse_reference.py`
/// checks this mapping and writes the test vectors.
///
/// # Example
///
/// ```
/// use wmps::sensors::{LighthouseV2, SweepCalibration, SweepModel};
/// let lh = LighthouseV2::new([
///     SweepCalibration::new(-0.004, 0.002, 1.1, 0.003),
///     SweepCalibration::new(0.005, -0.001, -0.4, -0.002),
/// ])?;
/// let (theta, grad) = lh.scan_angle_with_gradient(0, &nalgebra::Vector3::new(3.0, 0.5, 0.8))?;
/// assert!((0.0..std::f64::consts::TAU).contains(&theta) && grad.norm() > 0.0);
/// # Ok::<(), wmps::sensors::SensorError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LighthouseV2 {
    sweeps: [SweepCalibration; 2],
    fov: FieldOfView,
    // cached k_m = tan(t_m − tilt_m)
    k: [f64; 2],
    // cached tan(half_elevation) (for the field-of-view test without an atan2)
    tan_el: f64,
    /// 1σ of a scan angle, radians. Default 2.6″/3 ≈ 0.87″, as for the fan-plane model
    /// ([`doc::model`](crate::doc::model#lighthouse-v2-base-station): "as for the fan-plane model unless stated").
    pub sigma: f64,
}

impl Default for LighthouseV2 {
    fn default() -> Self {
        Self::ideal()
    }
}

impl LighthouseV2 {
    /// The ideal station: every calibration parameter zero.
    pub fn ideal() -> Self {
        Self {
            sweeps: [SweepCalibration::default(); 2],
            fov: FieldOfView::default(),
            k: [SWEEP_PLANE_TILTS[0].tan(), SWEEP_PLANE_TILTS[1].tan()],
            tan_el: FieldOfView::default().half_elevation.tan(),
            sigma: 2.6 / 3.0 * ARCSEC,
        }
    }

    /// A station from its two sweeps' OOTX calibration, with the default field of view
    /// and noise.
    ///
    /// # Errors
    /// [`SensorError::NonFinite`] naming the sweep and parameter;
    /// [`SensorError::UnsupportedCalibration`] for a non-zero `curve` or `ogeemag`;
    /// [`SensorError::InvalidParameter`] for a tilt that turns the plane to vertical
    /// (`|t_m − tilt_m| ≥ π/2`).
    pub fn new(sweeps: [SweepCalibration; 2]) -> Result<Self, SensorError> {
        let mut k = [0.0; 2];
        for (m, s) in sweeps.iter().enumerate() {
            let named = [
                ("tilt", s.tilt),
                ("phase", s.phase),
                ("gibphase", s.gibphase),
                ("gibmag", s.gibmag),
                ("curve", s.curve),
                ("ogeephase", s.ogeephase),
                ("ogeemag", s.ogeemag),
            ];
            for (name, v) in named {
                if !v.is_finite() {
                    return Err(SensorError::NonFinite {
                        item: format!("Lighthouse sweep {} parameter {name}", m + 1),
                    });
                }
            }
            for (parameter, value) in [("curve", s.curve), ("ogeemag", s.ogeemag)] {
                if value != 0.0 {
                    return Err(SensorError::UnsupportedCalibration {
                        sweep: m,
                        parameter,
                        value,
                        reason: "the Crazyflie firmware's LH2 model, the crate's reference, \
                                 does not define it",
                    });
                }
            }
            let t = SWEEP_PLANE_TILTS[m] - s.tilt;
            if !(t.abs() < FRAC_PI_2 - 1e-6) {
                return Err(SensorError::InvalidParameter {
                    item: format!("Lighthouse sweep {} parameter tilt", m + 1),
                    reason: Box::new(Invalid::VerticalSweepPlane { tilt: s.tilt, t }),
                });
            }
            k[m] = t.tan();
        }
        Ok(Self {
            sweeps,
            k,
            ..Self::ideal()
        })
    }

    /// As [`new`](Self::new) from a list (a dataset's `"sweeps"`), which must hold two.
    ///
    /// # Errors
    /// [`SensorError::InvalidParameter`] for a list not of length 2; those of `new`.
    pub fn from_sweeps(sweeps: &[SweepCalibration]) -> Result<Self, SensorError> {
        match sweeps {
            [a, b] => Self::new([*a, *b]),
            _ => Err(SensorError::InvalidParameter {
                item: "Lighthouse v2 sweeps".into(),
                reason: Box::new(Invalid::CountGiven {
                    rule: "a base station has 2 sweeps",
                    found: sweeps.len(),
                }),
            }),
        }
    }

    /// The same station with another field of view.
    ///
    /// # Errors
    /// [`SensorError::InvalidParameter`] unless `0 < half_azimuth ≤ π` and
    /// `0 < half_elevation ≤ π/2`.
    pub fn with_field_of_view(mut self, fov: FieldOfView) -> Result<Self, SensorError> {
        let azimuth_ok = fov.half_azimuth > 0.0 && fov.half_azimuth <= PI;
        let elevation_ok = fov.half_elevation > 0.0 && fov.half_elevation <= FRAC_PI_2;
        if !(azimuth_ok && elevation_ok) {
            return Err(SensorError::InvalidParameter {
                item: "Lighthouse field of view".into(),
                reason: Box::new(Invalid::FieldOfView {
                    half_azimuth: fov.half_azimuth,
                    half_elevation: fov.half_elevation,
                }),
            });
        }
        self.fov = fov;
        self.tan_el = fov.half_elevation.tan();
        Ok(self)
    }

    /// The two sweeps' calibration.
    pub fn sweeps(&self) -> &[SweepCalibration; 2] {
        &self.sweeps
    }

    /// The field of view.
    pub fn field_of_view(&self) -> FieldOfView {
        self.fov
    }

    /// The equivalent flat-fan transmitter when both gibbous amplitudes are zero:
    /// fan `m` has `n_m = Rz(phase_m) (0, −1, −k_m) / √(1 + k_m²)`, `d_m = 0`,
    /// `f_m = Rz(phase_m) e_x` (the surface `x sin θ' − y cos θ' − k_m z = 0`,
    /// `θ' = θ + phase_m`). Same scan angles inside the field of view (the flat fans have
    /// none, so they also reach points outside it); `None` with a gibbous term.
    pub fn as_fan_transmitter(&self) -> Option<FanTransmitter> {
        if self.sweeps.iter().any(|s| s.gibmag != 0.0) {
            return None;
        }
        let fan = |m: usize| {
            let (s, c) = self.sweeps[m].phase.sin_cos();
            let k = self.k[m];
            let h = (1.0 + k * k).sqrt();
            let n = Vector3::new(s, -c, -k) / h;
            FanPlane::new_indexed(m, n, 0.0, Vector3::new(c, s, 0.0)).ok()
        };
        let mut tx = FanTransmitter::new([fan(0)?, fan(1)?]);
        tx.sigma = self.sigma;
        Some(tx)
    }

    /// Checks the point and returns `(a, r, w)` for sweep `m`.
    #[inline]
    fn reach(&self, m: usize, p: &Vector3<f64>) -> Result<(f64, f64, f64), SensorError> {
        check_fan(m, 2)?;
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(SensorError::NonFinite {
                item: format!("point swept by Lighthouse sweep {}", m + 1),
            });
        }
        let r = (p.x * p.x + p.y * p.y).sqrt();
        if !(r > 0.0) {
            return Err(SensorError::SweepUnreachable {
                sweep: m,
                x: p.x,
                y: p.y,
                z: p.z,
                reason: "the point lies on the rotor axis",
            });
        }
        let a = p.y.atan2(p.x);
        // |atan2(z, r)| ≤ h ⟺ |z| ≤ r tan h (r > 0, h ≤ π/2); the angle itself only for
        // the message.
        let inside_elevation = self.fov.half_elevation >= FRAC_PI_2 || p.z.abs() <= r * self.tan_el;
        if !(a.abs() <= self.fov.half_azimuth && inside_elevation) {
            return Err(SensorError::OutsideFieldOfView {
                sweep: m,
                azimuth: a,
                elevation: p.z.atan2(r),
                half_azimuth: self.fov.half_azimuth,
                half_elevation: self.fov.half_elevation,
            });
        }
        let w = p.z * self.k[m] / r;
        if !(w.abs() < 1.0) {
            return Err(SensorError::SweepUnreachable {
                sweep: m,
                x: p.x,
                y: p.y,
                z: p.z,
                reason: "|z·tan(t − tilt)/r| ≥ 1: the tilted plane passes above or below it",
            });
        }
        Ok((a, r, w))
    }

    #[inline]
    fn angle_from(&self, m: usize, a: f64, w: f64) -> f64 {
        let s = &self.sweeps[m];
        // sin_cos, as scan_angle_with_gradient: the same number bit for bit.
        let gc = if s.gibmag != 0.0 {
            (a + s.gibphase).sin_cos().1
        } else {
            0.0
        };
        let th = (a + w.asin() - s.phase + s.gibmag * gc).rem_euclid(TAU);
        if th >= TAU {
            0.0
        } else {
            th
        }
    }
}

/// The Lighthouse v2 forward model of [`LighthouseV2`].
impl SweepModel for LighthouseV2 {
    fn fan_count(&self) -> usize {
        2
    }
    fn scan_angle_sigma(&self) -> f64 {
        self.sigma
    }
    #[inline]
    fn scan_angle(&self, m: usize, p_t: &Vector3<f64>) -> Result<f64, SensorError> {
        let (a, _, w) = self.reach(m, p_t)?;
        Ok(self.angle_from(m, a, w))
    }
    #[inline]
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p_t: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        let (a, r, w) = self.reach(m, p_t)?;
        let s = &self.sweeps[m];
        let (x, y, z) = (p_t.x, p_t.y, p_t.z);
        let r2 = r * r;
        // One sin_cos for the gibbous term of the angle and of its gradient.
        let (gs, gc) = if s.gibmag != 0.0 {
            (a + s.gibphase).sin_cos()
        } else {
            (0.0, 0.0)
        };
        let ga = 1.0 - s.gibmag * gs;
        let kq = self.k[m] / (r * (1.0 - w * w).sqrt());
        let zr2 = z / r2;
        let grad = Vector3::new(-y / r2 * ga - kq * zr2 * x, x / r2 * ga - kq * zr2 * y, kq);
        let th = (a + w.asin() - s.phase + s.gibmag * gc).rem_euclid(TAU);
        Ok((if th >= TAU { 0.0 } else { th }, grad))
    }
    /// The plane `x sin θ' − y cos θ' − k_m z = 0` (`θ' = θ + phase_m`), normalised, with
    /// `f = (cos θ', sin θ', 0)`: exact without the gibbous term, and within
    /// `|gibmag_m|` of the model's scan angle with it.
    fn local_plane(&self, m: usize, theta: f64) -> Result<Option<SweepPlane>, SensorError> {
        check_fan(m, 2)?;
        if !theta.is_finite() {
            return Err(SensorError::NonFinite {
                item: "head angle".into(),
            });
        }
        let (s, c) = (theta + self.sweeps[m].phase).sin_cos();
        Ok(Some(SweepPlane::new(
            Vector3::new(s, -c, -self.k[m]),
            0.0,
            Vector3::new(c, s, 0.0),
            self.sweeps[m].gibmag.abs(),
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_station_is_the_flat_fan_of_model_md() {
        let lh = LighthouseV2::ideal();
        let tx = lh.as_fan_transmitter().unwrap();
        for (m, t) in SWEEP_PLANE_TILTS.iter().enumerate() {
            let n = tx.fan_planes()[m].normal();
            // n ∝ (0, cos t, sin t) up to sign
            assert!((n.cross(&Vector3::new(0.0, t.cos(), t.sin()))).norm() < 1e-15);
        }
    }

    #[test]
    fn angle_with_gradient_is_the_angle_bit_for_bit() {
        let lh = LighthouseV2::new([
            SweepCalibration::new(-0.004, 0.002, 1.1, 0.003),
            SweepCalibration::new(0.005, -0.001, -0.4, -0.002),
        ])
        .unwrap();
        for i in 0..200 {
            let f = i as f64;
            let p = Vector3::new(
                1.0 + (f * 0.37).sin().abs() * 4.0,
                (f * 0.91).cos() * 3.0,
                (f * 1.3).sin() * 1.5,
            );
            for m in 0..2 {
                match (lh.scan_angle(m, &p), lh.scan_angle_with_gradient(m, &p)) {
                    (Ok(a), Ok((b, _))) => assert_eq!(a.to_bits(), b.to_bits()),
                    (Err(e1), Err(e2)) => assert_eq!(e1, e2),
                    other => panic!("{other:?}"),
                }
            }
        }
        // The field-of-view test without atan2 agrees with the angles at its edge.
        let fov = lh.field_of_view();
        let r = 3.0;
        let inside = Vector3::new(r, 0.0, r * (fov.half_elevation - 1e-9).tan());
        let outside = Vector3::new(r, 0.0, r * (fov.half_elevation + 1e-9).tan());
        assert!(lh.scan_angle(1, &inside).is_ok() || lh.scan_angle(0, &inside).is_ok());
        assert!(matches!(
            lh.scan_angle(0, &outside),
            Err(SensorError::OutsideFieldOfView { .. })
        ));
    }

    #[test]
    fn curve_and_ogee_are_refused_by_name() {
        let mut s = SweepCalibration {
            ogeemag: 1e-3,
            ..Default::default()
        };
        let e = LighthouseV2::new([SweepCalibration::default(), s]).unwrap_err();
        assert!(matches!(
            e,
            SensorError::UnsupportedCalibration {
                sweep: 1,
                parameter: "ogeemag",
                ..
            }
        ));
        assert!(e
            .to_string()
            .starts_with("sweep 2: calibration parameter ogeemag"));
        s = SweepCalibration {
            curve: -2e-3,
            ..Default::default()
        };
        let e = LighthouseV2::new([s, SweepCalibration::default()]).unwrap_err();
        assert!(e
            .to_string()
            .contains("sweep 1: calibration parameter curve"));
        // ogeephase alone changes nothing and is accepted.
        s = SweepCalibration {
            ogeephase: 0.7,
            ..Default::default()
        };
        assert!(LighthouseV2::new([s, s]).is_ok());
        assert!(LighthouseV2::from_sweeps(&[s]).is_err());
    }
}
