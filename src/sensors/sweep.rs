//! The sweep model: what every rotary-laser transmitter is to the solvers (issue 10).
//! (documented on [`SweepModel`]).

use super::{FanPlane, FanTransmitter, ScanTiming, SensorError, ARCSEC};
use crate::frames::rz;
use crate::Invalid;
use nalgebra::Vector3;

/// The plane a fan occupies at one head angle θ, in T: `{p : n · p + d = 0}`, with the
/// fan on the side `f · p > 0` (`f` unit, in the plane, horizontal).
///
/// For a flat fan it is exact: `n = Rz(θ) n₀`, `d = d₀`, `f = Rz(θ) f₀`
/// (`angle_error_bound = 0`). A model whose swept surface is not a plane gives the plane
/// of its nearest flat sweep and bounds, in `angle_error_bound`, how far (radians of scan
/// angle) the true surface can lie from it — good for a linear start, not for a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct SweepPlane {
    /// Unit normal `n` at this head angle, in T.
    pub normal: Vector3<f64>,
    /// Offset `d`, metres.
    pub offset: f64,
    /// Unit fan direction `f` at this head angle, in T (horizontal, in the plane).
    pub fan: Vector3<f64>,
    /// Upper bound on `|θ_model(p) − θ_plane(p)|` for points `p` the fan reaches,
    /// radians; 0 when the plane is exact.
    pub angle_error_bound: f64,
}

impl SweepPlane {
    /// A plane from its normal (made unit), offset (metres), fan direction (made unit)
    /// and angle error bound (radians).
    pub fn new(
        normal: Vector3<f64>,
        offset: f64,
        fan: Vector3<f64>,
        angle_error_bound: f64,
    ) -> Self {
        Self {
            normal: normal.normalize(),
            offset,
            fan: fan.normalize(),
            angle_error_bound,
        }
    }

    /// `n · p + d`, metres: zero on the plane.
    pub fn residual(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) + self.offset
    }
}

/// A rotary-laser transmitter as a sweep model (issue 10;
/// [`doc::model`, "Rotary-laser transmitter"](crate::doc::model#rotary-laser-transmitter), [`doc::model`, "Lighthouse v2 base station"](crate::doc::model#lighthouse-v2-base-station)).
///
/// A transmitter sweeps its surroundings with a number of fans (sweeps) about its spin
/// axis `z_T`. For fan `m` and a point `p_T` (in T) the model gives
///
/// * the scan angle `θ_m(p_T) ∈ [0, 2π)` at which the fan sweeps the point, or an error
///   naming the fan and the reason where it never does (never a NaN);
/// * its gradient `∂θ_m/∂p_T` (a row, stored as a [`Vector3`]), computed with the angle
///   in one call ([`SweepModel::scan_angle_with_gradient`]) because every Gauss–Newton
///   step wants both;
/// * where the model has one, the plane `{p : n · p + d = 0}` that fan `m` occupies at a
///   given head angle ([`SweepModel::local_plane`]), for linear (direct) starts.
///
/// Hot loops take the model as a generic parameter (`fn f<M: SweepModel>(tx: &M, …)`),
/// so each model is monomorphised and the flat-fan path keeps its speed. The trait is
/// also object-safe: a network of mixed models can hold `Box<dyn SweepModel>`, and
/// `&M`, `Box<M>` forward to `M`.
///
/// Models: [`FanTransmitter`] (two flat fans, [`doc::model`, "Rotary-laser transmitter"](crate::doc::model#rotary-laser-transmitter)),
/// [`MultiFanTransmitter`] (any number of flat fans) and
/// [`LighthouseV2`](super::LighthouseV2).
///
/// Fans are numbered `m = 0 … fan_count() − 1` in the API and `1 …` in messages.
/// Scan angles lie in `[0, 2π)`; differences of scan angles must be wrapped into
/// `(−π, π]` by the caller.
///
/// # Contract
/// * `scan_angle(m, p)` and `scan_angle_with_gradient(m, p).0` are the same number;
/// * the gradient is the derivative of the angle (checked against finite differences in
///   the crate's tests for every model);
/// * no method panics or returns a NaN: non-finite points, unknown fans and unreachable
///   points are [`SensorError`]s.
pub trait SweepModel: Send + Sync {
    /// The number of fans (sweeps) `M`.
    fn fan_count(&self) -> usize;

    /// 1σ of one scan angle, radians.
    fn scan_angle_sigma(&self) -> f64;

    /// The scan angle `θ_m(p_T) ∈ [0, 2π)` at which fan `m` sweeps `p_T`.
    ///
    /// # Errors
    /// [`SensorError::NoSuchFan`] for `m ≥ fan_count()`; [`SensorError::NonFinite`] for a
    /// non-finite point; the model's reachability errors where the fan never sweeps
    /// `p_T`.
    fn scan_angle(&self, m: usize, p_t: &Vector3<f64>) -> Result<f64, SensorError>;

    /// The scan angle and its gradient `∂θ_m/∂p_T` (1/m) together, for the hot loops.
    ///
    /// # Errors
    /// As [`scan_angle`](Self::scan_angle).
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p_t: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError>;

    /// The gradient `∂θ_m/∂p_T` alone (1/m).
    ///
    /// # Errors
    /// As [`scan_angle`](Self::scan_angle).
    fn scan_angle_gradient(
        &self,
        m: usize,
        p_t: &Vector3<f64>,
    ) -> Result<Vector3<f64>, SensorError> {
        Ok(self.scan_angle_with_gradient(m, p_t)?.1)
    }

    /// The plane fan `m` occupies at head angle `theta`, where the model has one
    /// (`Ok(None)` where it has none). See [`SweepPlane`].
    ///
    /// # Errors
    /// [`SensorError::NoSuchFan`]; [`SensorError::NonFinite`] for a non-finite angle.
    fn local_plane(&self, m: usize, theta: f64) -> Result<Option<SweepPlane>, SensorError> {
        check_fan(m, self.fan_count())?;
        check_angle(theta)?;
        Ok(None)
    }

    /// The fans as flat [`FanPlane`]s, where every sweep of the model is exactly a flat
    /// fan; `None` (the default) otherwise. Solvers then use their fast flat-fan kernel
    /// (one `atan2` per scan angle) in place of
    /// [`scan_angle_with_gradient`](Self::scan_angle_with_gradient).
    ///
    /// # Contract
    /// `Some(fans)` only with `fans.len() == fan_count()` and
    /// `scan_angle(m, p) == fans[m].scan_angle(p)` for every fan and point (errors
    /// included): a model that overrides the scan angle returns `None`.
    fn flat_fans(&self) -> Option<&[FanPlane]> {
        None
    }

    /// The scan angles of every fan at `p_T`, in fan order.
    ///
    /// # Errors
    /// The first fan's error.
    fn scan_angles(&self, p_t: &Vector3<f64>) -> Result<Vec<f64>, SensorError> {
        (0..self.fan_count())
            .map(|m| self.scan_angle(m, p_t))
            .collect()
    }
}

/// `NoSuchFan` unless `m < count`.
pub(crate) fn check_fan(m: usize, count: usize) -> Result<(), SensorError> {
    if m < count {
        Ok(())
    } else {
        Err(SensorError::NoSuchFan { fan: m, count })
    }
}

fn check_angle(theta: f64) -> Result<(), SensorError> {
    if theta.is_finite() {
        Ok(())
    } else {
        Err(SensorError::NonFinite {
            item: "head angle".into(),
        })
    }
}

/// Angle and gradient of one flat fan: today's [`FanPlane::scan_angle`] and
/// [`FanPlane::scan_angle_gradient`], bit for bit.
#[inline]
fn flat_fan_with_gradient(
    fan: &FanPlane,
    m: usize,
    p: &Vector3<f64>,
) -> Result<(f64, Vector3<f64>), SensorError> {
    let theta = fan.scan_angle_indexed(m, p)?;
    Ok((theta, fan.scan_angle_gradient(theta, p)))
}

/// The exact plane of a flat fan at head angle θ.
fn flat_fan_plane(fan: &FanPlane, theta: f64) -> Result<Option<SweepPlane>, SensorError> {
    check_angle(theta)?;
    let r = rz(theta);
    Ok(Some(SweepPlane {
        normal: r * fan.normal(),
        offset: fan.offset(),
        fan: r * fan.fan(),
        angle_error_bound: 0.0,
    }))
}

/// The two-fan transmitter: fan `m`'s scan angle is
/// `θ = ϕ − μ − sign · acos(−(c z + d) / (s ρ))` and its gradient
/// `∂θ/∂p = −Rz(θ) n / (s ρ sin(ϕ − θ − μ))` ([`FanPlane::scan_angle`],
/// [`FanPlane::scan_angle_gradient`]; paper eq. 6); the local plane is exact.
impl SweepModel for FanTransmitter {
    fn fan_count(&self) -> usize {
        2
    }
    fn scan_angle_sigma(&self) -> f64 {
        self.sigma
    }
    #[inline]
    fn scan_angle(&self, m: usize, p_t: &Vector3<f64>) -> Result<f64, SensorError> {
        let fans = self.fan_planes();
        fans.get(m)
            .ok_or(SensorError::NoSuchFan { fan: m, count: 2 })?
            .scan_angle_indexed(m, p_t)
    }
    #[inline]
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p_t: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        let fans = self.fan_planes();
        let fan = fans
            .get(m)
            .ok_or(SensorError::NoSuchFan { fan: m, count: 2 })?;
        flat_fan_with_gradient(fan, m, p_t)
    }
    fn local_plane(&self, m: usize, theta: f64) -> Result<Option<SweepPlane>, SensorError> {
        check_fan(m, 2)?;
        flat_fan_plane(&self.fan_planes()[m], theta)
    }
    fn flat_fans(&self) -> Option<&[FanPlane]> {
        Some(self.fan_planes())
    }
}

/// A flat-fan transmitter with any number of fans (one or more), e.g. a three-fan head.
/// Each fan is a [`FanPlane`]; everything of [`FanTransmitter`] holds fan by fan.
///
/// ```
/// use wmps::sensors::{FanPlane, MultiFanTransmitter, SweepModel};
/// let deg = std::f64::consts::PI / 180.0;
/// let fans = vec![
///     FanPlane::typical(0.0, 30.0 * deg, 0.0)?,
///     FanPlane::typical(120.0 * deg, -30.0 * deg, 0.0)?,
///     FanPlane::typical(240.0 * deg, 20.0 * deg, 0.0)?,
/// ];
/// let tx = MultiFanTransmitter::new(fans)?;
/// let (theta, grad) = tx.scan_angle_with_gradient(2, &nalgebra::Vector3::new(3.0, 1.0, 0.5))?;
/// assert!((0.0..std::f64::consts::TAU).contains(&theta) && grad.norm() > 0.0);
/// # Ok::<(), wmps::sensors::SensorError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct MultiFanTransmitter {
    fans: Vec<FanPlane>,
    /// Head timing.
    pub timing: ScanTiming,
    /// 1σ of a scan angle, radians. Default 2.6″/3 ≈ 0.87″, as [`FanTransmitter`].
    pub sigma: f64,
}

impl MultiFanTransmitter {
    /// A transmitter with these fans, the default timing and noise.
    ///
    /// # Errors
    /// [`SensorError::InvalidParameter`] for an empty list.
    pub fn new(fans: Vec<FanPlane>) -> Result<Self, SensorError> {
        if fans.is_empty() {
            return Err(SensorError::InvalidParameter {
                item: "transmitter fans".into(),
                reason: Box::new(Invalid::Required("a transmitter needs at least one fan")),
            });
        }
        Ok(Self {
            fans,
            timing: ScanTiming::default(),
            sigma: 2.6 / 3.0 * ARCSEC,
        })
    }

    /// The fans, in order.
    pub fn fan_planes(&self) -> &[FanPlane] {
        &self.fans
    }
}

impl From<FanTransmitter> for MultiFanTransmitter {
    fn from(tx: FanTransmitter) -> Self {
        Self {
            fans: tx.fan_planes().to_vec(),
            timing: tx.timing,
            sigma: tx.sigma,
        }
    }
}

/// Fan by fan as for [`FanTransmitter`].
impl SweepModel for MultiFanTransmitter {
    fn fan_count(&self) -> usize {
        self.fans.len()
    }
    fn scan_angle_sigma(&self) -> f64 {
        self.sigma
    }
    #[inline]
    fn scan_angle(&self, m: usize, p_t: &Vector3<f64>) -> Result<f64, SensorError> {
        self.fans
            .get(m)
            .ok_or(SensorError::NoSuchFan {
                fan: m,
                count: self.fans.len(),
            })?
            .scan_angle_indexed(m, p_t)
    }
    #[inline]
    fn scan_angle_with_gradient(
        &self,
        m: usize,
        p_t: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        let fan = self.fans.get(m).ok_or(SensorError::NoSuchFan {
            fan: m,
            count: self.fans.len(),
        })?;
        flat_fan_with_gradient(fan, m, p_t)
    }
    fn local_plane(&self, m: usize, theta: f64) -> Result<Option<SweepPlane>, SensorError> {
        check_fan(m, self.fans.len())?;
        flat_fan_plane(&self.fans[m], theta)
    }
    fn flat_fans(&self) -> Option<&[FanPlane]> {
        Some(&self.fans)
    }
}

macro_rules! forward_sweep_model {
    ($($ty:ty),*) => {$(
        /// Forwards to the model it points to.
        impl<M: SweepModel + ?Sized> SweepModel for $ty {
            fn fan_count(&self) -> usize {
                (**self).fan_count()
            }
            fn scan_angle_sigma(&self) -> f64 {
                (**self).scan_angle_sigma()
            }
            #[inline]
            fn scan_angle(&self, m: usize, p_t: &Vector3<f64>) -> Result<f64, SensorError> {
                (**self).scan_angle(m, p_t)
            }
            #[inline]
            fn scan_angle_with_gradient(
                &self,
                m: usize,
                p_t: &Vector3<f64>,
            ) -> Result<(f64, Vector3<f64>), SensorError> {
                (**self).scan_angle_with_gradient(m, p_t)
            }
            fn scan_angle_gradient(
                &self,
                m: usize,
                p_t: &Vector3<f64>,
            ) -> Result<Vector3<f64>, SensorError> {
                (**self).scan_angle_gradient(m, p_t)
            }
            fn local_plane(
                &self,
                m: usize,
                theta: f64,
            ) -> Result<Option<SweepPlane>, SensorError> {
                (**self).local_plane(m, theta)
            }
            fn flat_fans(&self) -> Option<&[FanPlane]> {
                (**self).flat_fans()
            }
            fn scan_angles(&self, p_t: &Vector3<f64>) -> Result<Vec<f64>, SensorError> {
                (**self).scan_angles(p_t)
            }
        }
    )*};
}
forward_sweep_model!(&M, Box<M>, std::sync::Arc<M>);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fan_transmitter_matches_fan_plane_bit_for_bit() {
        let tx = FanTransmitter::typical();
        for p in [
            Vector3::new(2.0, -3.0, 0.7),
            Vector3::new(-4.0, 1.0, -0.3),
            Vector3::new(0.5, 6.0, 1.2),
        ] {
            for m in 0..2 {
                let f = &tx.fan_planes()[m];
                let th = f.scan_angle(&p).unwrap();
                let (a, g) = SweepModel::scan_angle_with_gradient(&tx, m, &p).unwrap();
                assert_eq!(a, th);
                assert_eq!(g, f.scan_angle_gradient(th, &p));
                assert_eq!(SweepModel::scan_angle(&tx, m, &p).unwrap(), th);
            }
        }
        assert!(matches!(
            SweepModel::scan_angle(&tx, 2, &Vector3::x()),
            Err(SensorError::NoSuchFan { fan: 2, count: 2 })
        ));
    }

    #[test]
    fn local_plane_of_a_flat_fan_contains_the_swept_point() {
        let tx = FanTransmitter::typical();
        let p = Vector3::new(2.0, -3.0, 0.7);
        for m in 0..2 {
            let th = SweepModel::scan_angle(&tx, m, &p).unwrap();
            let pl = tx.local_plane(m, th).unwrap().unwrap();
            assert!(pl.residual(&p).abs() < 1e-12);
            assert!(pl.fan.dot(&p) > 0.0);
            assert_eq!(pl.angle_error_bound, 0.0);
        }
        assert!(tx.local_plane(0, f64::NAN).is_err());
        assert!(tx.local_plane(5, 0.0).is_err());
    }

    #[test]
    fn multi_fan_from_two_fans_is_the_same_model() {
        let tx = FanTransmitter::typical();
        let multi = MultiFanTransmitter::from(tx.clone());
        let p = Vector3::new(1.5, 2.5, -0.4);
        for m in 0..2 {
            assert_eq!(
                multi.scan_angle_with_gradient(m, &p).unwrap(),
                tx.scan_angle_with_gradient(m, &p).unwrap()
            );
        }
        assert!(MultiFanTransmitter::new(vec![]).is_err());
        let boxed: Box<dyn SweepModel> = Box::new(multi);
        assert_eq!(boxed.fan_count(), 2);
        assert_eq!(
            boxed.scan_angles(&p).unwrap(),
            SweepModel::scan_angles(&tx, &p).unwrap()
        );
    }
}
