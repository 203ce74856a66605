//! The sweep kernels of resection and positioning: what the solvers ask of a
//! transmitter, answered either by the fast flat-fan kernel or by any
//! [`SweepModel`] (issue 10).
//!
//! * [`FlatKernel`]: the fans of a model that declares them flat
//!   ([`SweepModel::flat_fans`]), with the constants of the scan-angle formula cached
//!   ([`Fan`]): one `atan2` per residual and no other transcendental function.
//! * [`ModelKernel`]: any model, through
//!   [`scan_angle_with_gradient`](SweepModel::scan_angle_with_gradient) for the
//!   refinement and [`local_plane`](SweepModel::local_plane) for the linear start (a
//!   plane fitted to points of the swept surface where the model has none,
//!   [`fitted_plane`]).
//!
//! Also the observation type of a resection with any number of fans,
//! [`MultiFanObservation`], and the trait [`FanAngles`] that resection reads
//! observations through.

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose throughout.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::calibration::Observation;
use crate::sensors::{FanPlane, SensorError, SweepModel};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::{PI, TAU};

/// The most fans a transmitter may have in [`resect`](super::resect): the per-target
/// blocks are fixed-size (2 for transmitters of one or two fans, 4 otherwise).
pub const MAX_FANS: usize = 4;

/// The scan angles one receiver on one target recorded, as resection reads them:
/// implemented by the two-fan [`Observation`] and by [`MultiFanObservation`] (any
/// number of fans).
pub trait FanAngles {
    /// Index of the target in the target list.
    fn target(&self) -> usize;
    /// The scan angle of each fan in fan order, radians in `[0, 2π)`; `None` where that
    /// fan was not seen.
    fn angles(&self) -> &[Option<f64>];
}

impl<A: AsRef<[Option<f64>]>> FanAngles for Observation<A> {
    fn target(&self) -> usize {
        self.target
    }
    fn angles(&self) -> &[Option<f64>] {
        self.angles.as_ref()
    }
}

/// The scan angles of one target for a transmitter of any number of fans (e.g. the
/// three-fan [`MultiFanTransmitter`](crate::sensors::MultiFanTransmitter)).
#[derive(Debug, Clone, PartialEq)]
pub struct MultiFanObservation {
    /// Index of the target in the target list.
    pub target: usize,
    /// The scan angle of each fan, radians in `[0, 2π)`; `None` where that fan was not
    /// seen.
    pub angles: Vec<Option<f64>>,
}

impl FanAngles for MultiFanObservation {
    fn target(&self) -> usize {
        self.target
    }
    fn angles(&self) -> &[Option<f64>] {
        &self.angles
    }
}

impl<A: FanAngles + ?Sized> FanAngles for &A {
    fn target(&self) -> usize {
        (**self).target()
    }
    fn angles(&self) -> &[Option<f64>] {
        (**self).angles()
    }
}

/// An observed scan angle with its cosine and sine (computed once).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Seen {
    pub theta: f64,
    pub cs: (f64, f64),
}

impl Seen {
    #[inline]
    pub(crate) fn new(theta: f64) -> Self {
        let (s, c) = sin_cos(theta);
        Self { theta, cs: (c, s) }
    }

    /// The angle alone, for a kernel that never reads `cs` ([`Kernel::USES_CS`]
    /// false): `cs` is left at `(1, 0)` and must not be used.
    pub(crate) fn angle_only(theta: f64) -> Self {
        Self {
            theta,
            cs: (1.0, 0.0),
        }
    }

    /// [`new`](Self::new) where the kernel reads `cs`, else [`angle_only`](Self::angle_only).
    #[inline]
    pub(crate) fn for_kernel<K: Kernel + ?Sized>(theta: f64) -> Self {
        if K::USES_CS {
            Self::new(theta)
        } else {
            Self::angle_only(theta)
        }
    }
}

impl Default for Seen {
    fn default() -> Self {
        Self {
            theta: 0.0,
            cs: (1.0, 0.0),
        }
    }
}

/// What resection and positioning ask of a transmitter.
pub(crate) trait Kernel {
    /// Whether the kernel reads the cosine and sine of the observed angle
    /// ([`Seen::cs`]); where it does not, they are not computed.
    const USES_CS: bool;

    /// `wrap(θ_obs − θ̂_m(p))` in (−π, π] and `∂θ̂_m/∂p` at `p` (in T).
    fn residual(
        &self,
        m: usize,
        seen: &Seen,
        p: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError>;

    /// The plane `(n, d)`, `n · p + d = 0` (`n` unit), that fan `m` occupies at the
    /// observed angle, for linear starts; `None` where none can be had.
    fn plane(&self, m: usize, seen: &Seen) -> Option<(Vector3<f64>, f64)>;

    /// [`residual`](Self::residual) where it succeeds (the same numbers), `None` where
    /// it fails — for the refinement's inner loop, which asks `residual` for the error
    /// only then (cold): no error value is built or returned on the hot path.
    #[inline]
    fn try_residual(&self, m: usize, seen: &Seen, p: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        self.residual(m, seen, p).ok()
    }
}

/// The flat-fan kernel (module docs): the fans in a fixed array (no allocation per
/// solve); slots past the last fan repeat the first and are never read.
pub(crate) struct FlatKernel<'a> {
    pub fans: [Fan<'a>; MAX_FANS],
}

impl<'a> FlatKernel<'a> {
    /// `None` for no fans or more than [`MAX_FANS`].
    pub(crate) fn new(fans: &'a [FanPlane]) -> Option<Self> {
        let first = Fan::new(fans.first()?);
        if fans.len() > MAX_FANS {
            return None;
        }
        let mut out = [first; MAX_FANS];
        for (slot, plane) in out.iter_mut().zip(fans) {
            *slot = Fan::new(plane);
        }
        Some(Self { fans: out })
    }
}

impl Kernel for FlatKernel<'_> {
    const USES_CS: bool = true;
    #[inline]
    fn residual(
        &self,
        m: usize,
        seen: &Seen,
        p: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        self.fans[m].residual(m, seen, p)
    }
    #[inline]
    fn plane(&self, m: usize, seen: &Seen) -> Option<(Vector3<f64>, f64)> {
        let f = &self.fans[m];
        Some((f.normal_at(seen.cs), f.d))
    }
    #[inline(always)]
    fn try_residual(&self, m: usize, seen: &Seen, p: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let f = &self.fans[m];
        let cs = f.sweep(p)?;
        Some((angle_difference(seen.cs, cs), f.gradient(cs, p)))
    }
}

/// The kernel of any sweep model (module docs).
pub(crate) struct ModelKernel<'a, M: ?Sized>(pub &'a M);

impl<M: SweepModel + ?Sized> Kernel for ModelKernel<'_, M> {
    const USES_CS: bool = false;
    #[inline]
    fn residual(
        &self,
        m: usize,
        seen: &Seen,
        p: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        model_residual(self.0, m, seen, p)
    }
    fn plane(&self, m: usize, seen: &Seen) -> Option<(Vector3<f64>, f64)> {
        model_plane(self.0, m, seen.theta)
    }
    /// [`model_residual`] without its error values: the model's `Ok` numbers, `None`
    /// for its error or a non-finite angle or gradient.
    #[inline]
    fn try_residual(&self, m: usize, seen: &Seen, p: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let (theta, g) = self.0.scan_angle_with_gradient(m, p).ok()?;
        (theta.is_finite() && g.iter().all(|x| x.is_finite()))
            .then(|| (wrap(seen.theta - theta), g))
    }
}

/// [`Kernel::residual`] of any model.
#[inline]
pub(crate) fn model_residual<M: SweepModel + ?Sized>(
    tx: &M,
    m: usize,
    seen: &Seen,
    p: &Vector3<f64>,
) -> Result<(f64, Vector3<f64>), SensorError> {
    let (theta, g) = tx.scan_angle_with_gradient(m, p)?;
    if !(theta.is_finite() && g.iter().all(|x| x.is_finite())) {
        return Err(SensorError::NonFinite {
            item: format!("scan angle or gradient of fan {} given by the model", m + 1),
        });
    }
    Ok((wrap(seen.theta - theta), g))
}

/// [`Kernel::plane`] of any model: its local plane, or one fitted to its surface.
pub(crate) fn model_plane<M: SweepModel + ?Sized>(
    tx: &M,
    m: usize,
    theta: f64,
) -> Option<(Vector3<f64>, f64)> {
    match tx.local_plane(m, theta) {
        Ok(Some(pl)) if pl.normal.iter().all(|x| x.is_finite()) && pl.offset.is_finite() => {
            Some((pl.normal, pl.offset))
        }
        _ => fitted_plane(tx, m, theta),
    }
}

/// A sensor error that names fan `m`: the model's own where it does, else wrapped in
/// [`SensorError::FanModel`].
pub(crate) fn name_fan(m: usize, p: &Vector3<f64>, e: SensorError) -> SensorError {
    match e {
        SensorError::Unreachable { .. }
        | SensorError::SweepUnreachable { .. }
        | SensorError::OutsideFieldOfView { .. }
        | SensorError::NoSuchFan { .. }
        | SensorError::FanModel { .. } => e,
        other => SensorError::FanModel {
            fan: m,
            x: p.x,
            y: p.y,
            z: p.z,
            reason: Box::new(other),
        },
    }
}

/// `(sin x, cos x)` without the library call for `|x| < 16` (every observed scan
/// angle, in `[0, 2π)`): Cody–Waite reduction by `π/2` in two parts (fdlibm's
/// `pio2_1`, 33 bits, so `k · pio2_1` is exact, and `pio2_1t`) and fdlibm's minimax
/// kernels `__kernel_sin` / `__kernel_cos` on `|r| ≤ π/4` (error below one ulp; the
/// reduction's tail is dropped, another half ulp). Within 3e-16 of `f64::sin_cos`
/// (tested); elsewhere it is `f64::sin_cos`.
#[inline]
// fdlibm's constants as it publishes them (the digits name the same doubles).
#[allow(clippy::excessive_precision)]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
    const PIO2_1: f64 = 1.57079632673412561417e+00;
    const PIO2_1T: f64 = 6.07710050650619224932e-11;
    const S1: f64 = -1.66666666666666324348e-01;
    const S2: f64 = 8.33333333332248946124e-03;
    const S3: f64 = -1.98412698298579493134e-04;
    const S4: f64 = 2.75573137070700676789e-06;
    const S5: f64 = -2.50507602534068634195e-08;
    const S6: f64 = 1.58969099521155010221e-10;
    const C1: f64 = 4.16666666666666019037e-02;
    const C2: f64 = -1.38888888888741095749e-03;
    const C3: f64 = 2.48015872894767294178e-05;
    const C4: f64 = -2.75573143513906633035e-07;
    const C5: f64 = 2.08757232129817482790e-09;
    const C6: f64 = -1.13596475577881948265e-11;
    if !(x.abs() < 16.0) {
        return x.sin_cos();
    }
    let kf = x * INV_PIO2;
    // Round half away from zero by truncation (one instruction, no libm call).
    let k = (kf + if kf >= 0.0 { 0.5 } else { -0.5 }) as i64;
    let kd = k as f64;
    let r = (x - kd * PIO2_1) - kd * PIO2_1T;
    let z = r * r;
    let sr = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    let s = r + z * r * (S1 + z * sr);
    let cr = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c = w + (((1.0 - w) - hz) + z * cr);
    match k & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// Wraps an angle to (−π, π].
#[inline]
pub(crate) fn wrap(x: f64) -> f64 {
    // `rem_euclid` without its `fmod` call where |x| < 2π (every difference of two
    // angles in [0, 2π)): there `x % 2π = x` exactly, so this is the same number.
    let y = if x.abs() < TAU {
        if x < 0.0 {
            x + TAU
        } else {
            x
        }
    } else {
        x.rem_euclid(TAU)
    };
    if y > PI {
        y - TAU
    } else {
        y
    }
}

/// A plane fitted to the surface fan `m` sweeps at head angle `theta`, for a model
/// without a [`local_plane`](SweepModel::local_plane): points of the surface at ranges
/// 1 m and 5 m and elevations ±0.15 and ±0.4 rad, found by Newton's method on the
/// azimuth (the scan angle grows with it at about one to one), and the plane of least
/// squares through them (normal: the eigenvector of the scatter matrix of least
/// eigenvalue). `None` when fewer than four points are found. Good for a linear start,
/// which the maximum-likelihood refinement then corrects through the model itself.
pub(crate) fn fitted_plane<M: SweepModel + ?Sized>(
    tx: &M,
    m: usize,
    theta: f64,
) -> Option<(Vector3<f64>, f64)> {
    let mut pts = [Vector3::zeros(); 8];
    let mut n = 0;
    for &rho in &[1.0, 5.0] {
        for &el in &[-0.4f64, -0.15, 0.15, 0.4] {
            let (se, ce) = el.sin_cos();
            let at = |a: f64| Vector3::new(a.cos() * ce, a.sin() * ce, se) * rho;
            let mut a = wrap(theta);
            let mut found = false;
            for _ in 0..12 {
                let p = at(a);
                let Ok((th, g)) = tx.scan_angle_with_gradient(m, &p) else {
                    break;
                };
                let dp = Vector3::new(-a.sin() * ce, a.cos() * ce, 0.0) * rho;
                let slope = g.dot(&dp);
                if !(slope.abs() > 1e-6) || !slope.is_finite() {
                    break;
                }
                let step = wrap(theta - th) / slope;
                a += step.clamp(-0.5, 0.5);
                if step.abs() < 1e-12 {
                    found = true;
                    break;
                }
            }
            if found {
                pts[n] = at(a);
                n += 1;
            }
        }
    }
    if n < 4 {
        return None;
    }
    let pts = &pts[..n];
    let c = pts.iter().sum::<Vector3<f64>>() / n as f64;
    let scatter: Matrix3<f64> = pts.iter().map(|p| (p - c) * (p - c).transpose()).sum();
    let eig = scatter.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let normal: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    let normal = normal.try_normalize(1e-12)?;
    Some((normal, -normal.dot(&c)))
}

/// A fan with the constants of its scan-angle formula cached, so that the inner loop
/// needs no trigonometric call but one `atan2` per residual.
///
/// With `n = (s cos μ, s sin μ, c)`, `p = (ρ cos ϕ, ρ sin ϕ, z)` and
/// `κ = −(c z + d)/(s ρ)`, the scan angle is `θ = (ϕ − μ) − sign · acos κ`
/// ([`FanPlane::scan_angle`]); its cosine and sine follow by the angle-difference
/// formulas from `cos ϕ = x/ρ`, `cos(acos κ) = κ`, `sin(acos κ) = √(1 − κ²)`. The gradient
/// is [`FanPlane::scan_angle_gradient`], `∂θ/∂p = −a / ((e_z × a) · p)` with
/// `a = Rz(θ) n` (the denominator `s ρ sin(ϕ − θ − μ)` rewritten).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fan<'a> {
    plane: &'a FanPlane,
    n: Vector3<f64>,
    pub(crate) d: f64,
    s: f64,
    cmu: f64,
    smu: f64,
    sign: f64,
}

impl<'a> Fan<'a> {
    pub(crate) fn new(plane: &'a FanPlane) -> Self {
        let n = *plane.normal();
        let s = (n.x * n.x + n.y * n.y).sqrt();
        let f = plane.fan();
        let sign = if f.y * n.x - f.x * n.y >= 0.0 {
            1.0
        } else {
            -1.0
        };
        Self {
            plane,
            n,
            d: plane.offset(),
            s,
            cmu: n.x / s,
            smu: n.y / s,
            sign,
        }
    }

    /// `(cos θ, sin θ)` of the scan angle at which the fan sweeps `p` (in T), or `None`
    /// where it never does.
    #[inline(always)]
    pub(crate) fn sweep(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        if !(rho > 0.0) {
            return None;
        }
        // One division: 1/ρ, then products.
        let inv_rho = 1.0 / rho;
        let kappa = -(self.n.z * p.z + self.d) * inv_rho / self.s;
        if !(kappa.abs() < 1.0) {
            return None;
        }
        let (cphi, sphi) = (p.x * inv_rho, p.y * inv_rho);
        let ca = cphi * self.cmu + sphi * self.smu;
        let sa = sphi * self.cmu - cphi * self.smu;
        let sb = self.sign * (1.0 - kappa * kappa).sqrt();
        Some((ca * kappa + sa * sb, sa * kappa - ca * sb))
    }

    /// `wrap(θ_obs − θ̂)` and `∂θ̂/∂p`, or the sensor model's error.
    #[inline]
    pub(crate) fn residual(
        &self,
        m: usize,
        seen: &Seen,
        p: &Vector3<f64>,
    ) -> Result<(f64, Vector3<f64>), SensorError> {
        let Some(cs) = self.sweep(p) else {
            return Err(self.sweep_error(m, p));
        };
        Ok((angle_difference(seen.cs, cs), self.gradient(cs, p)))
    }

    /// The error the sensor model gives for a point [`sweep`](Self::sweep) refused.
    #[cold]
    pub(crate) fn sweep_error(&self, m: usize, p: &Vector3<f64>) -> SensorError {
        self.plane
            .scan_angle_indexed(m, p)
            .err()
            .unwrap_or(SensorError::Unreachable {
                fan: m,
                x: p.x,
                y: p.y,
                z: p.z,
                reason: "at the edge of the fan's reach",
            })
    }

    /// The normal `Rz(θ) n` from `(cos θ, sin θ)`.
    #[inline]
    pub(crate) fn normal_at(&self, (c, s): (f64, f64)) -> Vector3<f64> {
        Vector3::new(
            c * self.n.x - s * self.n.y,
            s * self.n.x + c * self.n.y,
            self.n.z,
        )
    }

    /// `∂θ/∂p` at the scan angle `(cos θ, sin θ)` that sweeps `p`.
    #[inline(always)]
    pub(crate) fn gradient(&self, cs: (f64, f64), p: &Vector3<f64>) -> Vector3<f64> {
        let a = self.normal_at(cs);
        a * (-1.0 / (a.x * p.y - a.y * p.x))
    }
}

/// `wrap(α − β)` in (−π, π] from `(cos, sin)` of both angles: one `atan2`, or for a
/// small difference (`|tan| < 10⁻³`, every residual of a converging fit) its series
/// `atan x = x − x³/3 + x⁵/5` (the next term is below 10⁻²¹ of `x`: exact to
/// rounding).
#[inline(always)]
pub(crate) fn angle_difference((ca, sa): (f64, f64), (cb, sb): (f64, f64)) -> f64 {
    let s = sa * cb - ca * sb;
    let c = ca * cb + sa * sb;
    if c > 0.0 && s.abs() < 1e-3 * c {
        let x = s / c;
        let x2 = x * x;
        return x * (1.0 - x2 * (1.0 / 3.0 - x2 * 0.2));
    }
    let d = s.atan2(c);
    // atan2 returns −π for a negative-zero sine; the convention is (−π, π].
    if d <= -PI {
        PI
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::{FanTransmitter, LighthouseV2, SweepCalibration};
    use approx::assert_relative_eq;

    #[test]
    fn fast_sin_cos_is_the_library_one() {
        let mut worst = 0.0f64;
        for i in 0..200_001 {
            // [−16, 16] with the quadrant boundaries and [0, 2π) densely.
            for x in [
                i as f64 * 32.0 / 200_000.0 - 16.0,
                i as f64 * TAU / 200_000.0,
            ] {
                let (s, c) = sin_cos(x);
                let (s0, c0) = x.sin_cos();
                worst = worst.max((s - s0).abs()).max((c - c0).abs());
            }
        }
        for k in -10..=10 {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            for d in [-1e-9, -1e-15, 0.0, 1e-15, 1e-9] {
                let (s, c) = sin_cos(x + d);
                let (s0, c0) = (x + d).sin_cos();
                worst = worst.max((s - s0).abs()).max((c - c0).abs());
            }
        }
        assert!(worst <= 3e-16, "{worst:e}");
        assert_eq!(sin_cos(100.0), 100.0f64.sin_cos());
        assert!(sin_cos(f64::NAN).0.is_nan());
    }

    #[test]
    fn angle_difference_is_wrapped() {
        let cs = |a: f64| (a.cos(), a.sin());
        for (a, b) in [
            (0.1, 6.2),
            (6.2, 0.1),
            (3.0, -0.1),
            (1.0, 1.0),
            (1.0, 1.0 + 1e-5),
            (6.2, 6.2 - 9.9e-4),
            (0.5, 0.5 + 1.01e-3),
            (2.0, 2.0 - 1e-9),
        ] {
            assert_relative_eq!(angle_difference(cs(a), cs(b)), wrap(a - b), epsilon = 1e-14);
            // The series branch against atan2 itself, to rounding.
            let (ca, sa) = cs(a);
            let (cb, sb) = cs(b);
            let exact = (sa * cb - ca * sb).atan2(ca * cb + sa * sb);
            assert_relative_eq!(angle_difference(cs(a), cs(b)), exact, max_relative = 4e-16);
        }
        assert_eq!(angle_difference((-1.0, 0.0), (1.0, -0.0)), PI);
        assert_relative_eq!(wrap(PI), PI);
        assert_relative_eq!(wrap(-PI), PI);
        assert_relative_eq!(wrap(TAU - 1e-3), -1e-3, epsilon = 1e-15);
    }

    #[test]
    fn cached_fan_matches_the_sensor_model() {
        let tx = FanTransmitter::typical();
        let k = FlatKernel::new(tx.fan_planes()).unwrap();
        for p in [
            Vector3::new(2.0, -3.0, 0.7),
            Vector3::new(-5.0, 1.0, -1.3),
            Vector3::new(0.3, 6.0, 2.0),
            Vector3::new(-2.0, -2.0, 0.0),
        ] {
            for (m, (plane, fan)) in tx.fan_planes().iter().zip(&k.fans).enumerate() {
                let th = plane.scan_angle(&p).unwrap();
                let (c, s) = fan.sweep(&p).unwrap();
                assert_relative_eq!(c, th.cos(), epsilon = 1e-14);
                assert_relative_eq!(s, th.sin(), epsilon = 1e-14);
                assert_relative_eq!(
                    fan.gradient((c, s), &p),
                    plane.scan_angle_gradient(th, &p),
                    max_relative = 1e-12
                );
                assert_relative_eq!(fan.normal_at((c, s)), plane.normal_at(th), epsilon = 1e-15);
                // The flat kernel and the model kernel agree.
                let seen = Seen::new((th + 1e-5).rem_euclid(TAU));
                let (r1, g1) = k.residual(m, &seen, &p).unwrap();
                let (r2, g2) = ModelKernel(&tx).residual(m, &seen, &p).unwrap();
                assert_relative_eq!(r1, r2, epsilon = 1e-13);
                assert_relative_eq!(g1, g2, max_relative = 1e-10);
            }
        }
        let above = Vector3::new(0.0, 0.0, 1.0);
        assert!(k.fans[0].sweep(&above).is_none());
        assert!(matches!(
            k.fans[0].sweep_error(0, &above),
            SensorError::Unreachable { fan: 0, .. }
        ));
    }

    #[test]
    fn fitted_plane_is_the_local_plane_of_a_flat_model() {
        let lh = LighthouseV2::new([
            SweepCalibration::new(-0.004, 0.002, 0.0, 0.0),
            SweepCalibration::new(0.005, -0.001, 0.0, 0.0),
        ])
        .unwrap();
        for m in 0..2 {
            for theta in [0.3, 6.0, 1.0] {
                let exact = lh.local_plane(m, theta).unwrap().unwrap();
                let (n, d) = fitted_plane(&lh, m, theta).unwrap();
                assert!(n.cross(&exact.normal).norm() < 1e-9, "{n} {}", exact.normal);
                assert!(d.abs() < 1e-9);
            }
        }
    }
}
