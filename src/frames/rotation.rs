//! Rotations with their source and target frames in the type.

use super::{Frame, FrameError};
use approx::{AbsDiffEq, RelativeEq, UlpsEq};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::marker::PhantomData;
use std::ops::{Add, Mul, Neg, Sub};

/// Elementary active right-handed rotation about x ([`doc::model`](crate::doc::model#frames-and-rotations)):
/// `Rx(t) = [1 0 0; 0 c −s; 0 s c]`.
pub fn rx(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Elementary active right-handed rotation about y ([`doc::model`](crate::doc::model#frames-and-rotations)):
/// `Ry(t) = [c 0 s; 0 1 0; −s 0 c]`.
pub fn ry(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Elementary active right-handed rotation about z ([`doc::model`](crate::doc::model#frames-and-rotations)):
/// `Rz(t) = [c −s 0; s c 0; 0 0 1]`.
pub fn rz(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The cross-product matrix `[v]×`, with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// ZYX Euler angles: `R = Rz(yaw) · Ry(pitch) · Rx(roll)` ([`doc::model`](crate::doc::model#frames-and-rotations); paper section 5:
/// roll about x, pitch about y, yaw about z). Radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EulerZyx {
    /// Rotation about x, applied first. Range (−π, π].
    pub roll: f64,
    /// Rotation about y, applied second. Range [−π/2, π/2].
    pub pitch: f64,
    /// Rotation about z, applied last. Range (−π, π].
    pub yaw: f64,
}

impl EulerZyx {
    /// The three angles.
    pub fn new(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self { roll, pitch, yaw }
    }

    /// As an array `[roll, pitch, yaw]`.
    pub fn to_array(&self) -> [f64; 3] {
        [self.roll, self.pitch, self.yaw]
    }

    /// From an array `[roll, pitch, yaw]`.
    pub fn from_array(a: [f64; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }

    /// The three values divided by one arc-second (for reports).
    pub fn to_arcsec(&self) -> Self {
        let s = std::f64::consts::PI / 648_000.0;
        Self::new(self.roll / s, self.pitch / s, self.yaw / s)
    }

    /// `Rz(yaw) · Ry(pitch) · Rx(roll)`.
    pub fn matrix(&self) -> Matrix3<f64> {
        rz(self.yaw) * ry(self.pitch) * rx(self.roll)
    }

    /// The Jacobian `∂(roll, pitch, yaw) / ∂δ` of these angles with respect to a
    /// small rotation `δ` applied on the left, `R' = exp([δ]×) · R` (the convention of
    /// [`Rotation::retract`]). Singular at gimbal lock (`|pitch| = π/2`), where it
    /// returns `None`.
    ///
    /// Used to turn the 3×3 covariance of a rotation into the σ of its Euler angles.
    pub fn jacobian_left(&self) -> Option<Matrix3<f64>> {
        // Angular velocity in the target frame: ω = ż e_z + Rz(y) ṗ e_y + Rz(y)Ry(p) ṙ e_x.
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        if cp.abs() < 1e-12 {
            return None;
        }
        // columns: d/d(roll), d/d(pitch), d/d(yaw)
        let e = Matrix3::new(cy * cp, -sy, 0.0, sy * cp, cy, 0.0, -sp, 0.0, 1.0);
        e.try_inverse()
    }
}

/// A vector expressed in frame `F` (a direction or displacement; translations do not
/// apply to it).
#[derive(Clone, Copy, PartialEq)]
pub struct Vector<F: Frame> {
    v: Vector3<f64>,
    _frame: PhantomData<F>,
}

impl<F: Frame> Vector<F> {
    /// The vector with these coordinates in `F`.
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Self::from_nalgebra(Vector3::new(x, y, z))
    }
    /// Wraps nalgebra coordinates, declaring them to be in `F`.
    pub fn from_nalgebra(v: Vector3<f64>) -> Self {
        Self {
            v,
            _frame: PhantomData,
        }
    }
    /// The coordinates.
    pub fn coords(&self) -> &Vector3<f64> {
        &self.v
    }
    /// The unit vector `e_z` of `F` (the "up" vector when `F` is `H`).
    pub fn z_axis() -> Self {
        Self::from_nalgebra(Vector3::z())
    }
}

impl<F: Frame> fmt::Debug for Vector<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Vector<{}>({}, {}, {})",
            F::NAME,
            self.v.x,
            self.v.y,
            self.v.z
        )
    }
}

impl<F: Frame> From<Vector<F>> for Vector3<f64> {
    fn from(v: Vector<F>) -> Self {
        v.v
    }
}

impl<F: Frame> Add for Vector<F> {
    type Output = Self;
    fn add(self, rhs: Self) -> Self {
        Self::from_nalgebra(self.v + rhs.v)
    }
}
impl<F: Frame> Sub for Vector<F> {
    type Output = Self;
    fn sub(self, rhs: Self) -> Self {
        Self::from_nalgebra(self.v - rhs.v)
    }
}
impl<F: Frame> Neg for Vector<F> {
    type Output = Self;
    fn neg(self) -> Self {
        Self::from_nalgebra(-self.v)
    }
}

/// A rotation `R_AB` from frame `A` to frame `B`: `v_B = R_AB · v_A`.
///
/// Always a proper rotation (orthonormal, determinant +1): every constructor either
/// builds one exactly or checks, and every operation preserves it.
pub struct Rotation<A: Frame, B: Frame> {
    m: Matrix3<f64>,
    _frames: PhantomData<fn(A) -> B>,
}

impl<A: Frame, B: Frame> Clone for Rotation<A, B> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<A: Frame, B: Frame> Copy for Rotation<A, B> {}
impl<A: Frame, B: Frame> PartialEq for Rotation<A, B> {
    fn eq(&self, other: &Self) -> bool {
        self.m == other.m
    }
}

impl<A: Frame, B: Frame> fmt::Debug for Rotation<A, B> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.m;
        write!(
            f,
            "Rotation<{}→{}>[[{}, {}, {}], [{}, {}, {}], [{}, {}, {}]]",
            A::NAME,
            B::NAME,
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 0)],
            m[(1, 1)],
            m[(1, 2)],
            m[(2, 0)],
            m[(2, 1)],
            m[(2, 2)]
        )
    }
}

impl<A: Frame, B: Frame> Default for Rotation<A, B> {
    fn default() -> Self {
        Self::identity()
    }
}

/// Tolerance used by [`Rotation::from_matrix`] for orthonormality.
pub const ROTATION_TOLERANCE: f64 = 1e-9;

impl<A: Frame, B: Frame> Rotation<A, B> {
    /// Wraps a matrix known to be a rotation. Crate-internal: callers outside go through
    /// a checked constructor.
    pub(crate) fn from_matrix_unchecked(m: Matrix3<f64>) -> Self {
        Self {
            m,
            _frames: PhantomData,
        }
    }

    /// The identity (frames `A` and `B` coincide in orientation).
    pub fn identity() -> Self {
        Self::from_matrix_unchecked(Matrix3::identity())
    }

    /// Elementary rotation about x ([`rx`]).
    pub fn rx(t: f64) -> Self {
        Self::from_matrix_unchecked(rx(t))
    }
    /// Elementary rotation about y ([`ry`]).
    pub fn ry(t: f64) -> Self {
        Self::from_matrix_unchecked(ry(t))
    }
    /// Elementary rotation about z ([`rz`]).
    pub fn rz(t: f64) -> Self {
        Self::from_matrix_unchecked(rz(t))
    }

    /// `Rz(yaw) · Ry(pitch) · Rx(roll)` ([`EulerZyx`]).
    pub fn from_euler_zyx(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self::from_matrix_unchecked(EulerZyx::new(roll, pitch, yaw).matrix())
    }

    /// Rotation by `angle` about the unit `axis` (right-handed). A zero axis gives the
    /// identity.
    pub fn from_axis_angle(axis: &Vector3<f64>, angle: f64) -> Self {
        let n = axis.norm();
        if !(n > 0.0) || !n.is_finite() {
            return Self::identity();
        }
        Self::exp(&(axis * (angle / n)))
    }

    /// The exponential map `exp([ω]×)` (Rodrigues' formula): rotation by `‖ω‖` about
    /// `ω/‖ω‖`. Non-finite `ω` gives the identity.
    pub fn exp(omega: &Vector3<f64>) -> Self {
        let th2 = omega.norm_squared();
        if !th2.is_finite() {
            return Self::identity();
        }
        let k = skew(omega);
        let (a, b) = if th2 < 1e-8 {
            // Taylor series, error O(θ⁴) relative.
            (1.0 - th2 / 6.0, 0.5 - th2 / 24.0)
        } else {
            let th = th2.sqrt();
            (th.sin() / th, (1.0 - th.cos()) / th2)
        };
        Self::from_matrix_unchecked(Matrix3::identity() + k * a + k * k * b)
    }

    /// The logarithm map: the rotation vector `ω` with `exp([ω]×) = R`, `‖ω‖ ≤ π`.
    pub fn log(&self) -> Vector3<f64> {
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.m))
            .scaled_axis()
    }

    /// Checked construction from a matrix: refused when non-finite or farther than
    /// [`ROTATION_TOLERANCE`] from orthonormal with determinant +1; otherwise the matrix
    /// is kept exactly as given (so a file round trip is bit-exact). Use
    /// [`nearest`](Self::nearest) to re-orthonormalise.
    pub fn from_matrix(m: &Matrix3<f64>) -> Result<Self, FrameError> {
        Self::from_matrix_with_tolerance(m, ROTATION_TOLERANCE, "matrix")
    }

    /// [`from_matrix`](Self::from_matrix) with an explicit tolerance and a name for the
    /// error message.
    pub fn from_matrix_with_tolerance(
        m: &Matrix3<f64>,
        tolerance: f64,
        item: &str,
    ) -> Result<Self, FrameError> {
        if m.iter().any(|x| !x.is_finite()) {
            return Err(FrameError::NonFinite { item: item.into() });
        }
        let orth = (m.transpose() * m - Matrix3::identity()).abs().max();
        let det = (m.determinant() - 1.0).abs();
        let error = orth.max(det);
        if !(error <= tolerance) {
            return Err(FrameError::NotARotation {
                item: item.into(),
                error,
                tolerance,
            });
        }
        Ok(Self::from_matrix_unchecked(*m))
    }

    /// The rotation nearest to `m` in the Frobenius norm (orthogonal Procrustes,
    /// `U · diag(1, 1, det(U Vᵀ)) · Vᵀ` from the SVD `m = U Σ Vᵀ`).
    ///
    /// # Errors
    /// Non-finite entries; rank below 2 (the nearest rotation is then not unique).
    pub fn nearest(m: &Matrix3<f64>, item: &str) -> Result<Self, FrameError> {
        if m.iter().any(|x| !x.is_finite()) {
            return Err(FrameError::NonFinite { item: item.into() });
        }
        let scale = m.abs().max();
        if !(scale > 0.0) {
            return Err(FrameError::RankDeficient {
                item: item.into(),
                singular_values: [0.0; 3],
            });
        }
        let ms = m / scale;
        let svd = nalgebra::SVD::try_new(ms, true, true, 1e-15, 200).ok_or_else(|| {
            FrameError::RankDeficient {
                item: item.into(),
                singular_values: [f64::NAN; 3],
            }
        })?;
        let (u, vt) = match (svd.u, svd.v_t) {
            (Some(u), Some(vt)) => (u, vt),
            _ => {
                return Err(FrameError::RankDeficient {
                    item: item.into(),
                    singular_values: [f64::NAN; 3],
                })
            }
        };
        let mut sv = [
            svd.singular_values[0] * scale,
            svd.singular_values[1] * scale,
            svd.singular_values[2] * scale,
        ];
        sv.sort_by(|a, b| b.total_cmp(a));
        if sv[1] <= sv[0] * 1e-12 {
            return Err(FrameError::RankDeficient {
                item: item.into(),
                singular_values: sv,
            });
        }
        // Put the correction on the smallest singular value.
        let imin = (0..3)
            .min_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]))
            .unwrap_or(2);
        let d = (u * vt).determinant().signum();
        let mut dm = Matrix3::identity();
        dm[(imin, imin)] = d;
        let r = u * dm * vt;
        Ok(Self::from_matrix_unchecked(r))
    }

    /// The matrix `R_AB`.
    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.m
    }

    /// As an nalgebra rotation.
    pub fn to_nalgebra(&self) -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(self.m)
    }

    /// As a unit quaternion.
    pub fn to_unit_quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.to_nalgebra())
    }

    /// From an nalgebra rotation (re-orthonormalised).
    pub fn from_nalgebra(r: &Rotation3<f64>) -> Result<Self, FrameError> {
        Self::from_matrix(r.matrix())
    }

    /// From a unit quaternion.
    pub fn from_unit_quaternion(q: &UnitQuaternion<f64>) -> Self {
        Self::from_matrix_unchecked(*q.to_rotation_matrix().matrix())
    }

    /// `R_BA = R_ABᵀ`.
    pub fn inverse(&self) -> Rotation<B, A> {
        Rotation::from_matrix_unchecked(self.m.transpose())
    }

    /// Re-labels the frames. Use only where a rotation is known to hold between other
    /// frames (e.g. a nominal value).
    pub fn cast<C: Frame, D: Frame>(&self) -> Rotation<C, D> {
        Rotation::from_matrix_unchecked(self.m)
    }

    /// Applies to raw coordinates in `A`, giving coordinates in `B`.
    pub fn transform(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.m * v
    }

    /// ZYX Euler angles ([`EulerZyx`]). At gimbal lock (`|pitch| = π/2`) roll is set to
    /// zero and yaw absorbs the remaining rotation.
    pub fn euler_zyx(&self) -> EulerZyx {
        let m = &self.m;
        let sp = (-m[(2, 0)]).clamp(-1.0, 1.0);
        let pitch = sp.asin();
        let cp = (m[(0, 0)].powi(2) + m[(1, 0)].powi(2)).sqrt();
        if cp > 1e-12 {
            let roll = m[(2, 1)].atan2(m[(2, 2)]);
            let yaw = m[(1, 0)].atan2(m[(0, 0)]);
            EulerZyx { roll, pitch, yaw }
        } else {
            let yaw = (-m[(0, 1)]).atan2(m[(1, 1)]);
            EulerZyx {
                roll: 0.0,
                pitch: pitch.signum() * std::f64::consts::FRAC_PI_2,
                yaw,
            }
        }
    }

    /// The angle of the rotation `R_selfᵀ · R_other`, in [0, π]: how far apart the two
    /// rotations are.
    pub fn angle_to(&self, other: &Self) -> f64 {
        let d = self.m.transpose() * other.m;
        // atan2 of the axis magnitude and cos is accurate at small and large angles.
        let c = (d.trace() - 1.0) / 2.0;
        let s = 0.5
            * Vector3::new(
                d[(2, 1)] - d[(1, 2)],
                d[(0, 2)] - d[(2, 0)],
                d[(1, 0)] - d[(0, 1)],
            )
            .norm();
        s.atan2(c)
    }

    /// The rotation angle `‖log R‖`, in [0, π].
    pub fn angle(&self) -> f64 {
        Self::identity().angle_to(self)
    }

    /// Left retraction `exp([δ]×) · R`: a small rotation `δ` expressed in the target
    /// frame `B`. This is the perturbation convention of every covariance of a rotation
    /// in this crate.
    pub fn retract(&self, delta: &Vector3<f64>) -> Self {
        Rotation::<B, B>::exp(delta) * *self
    }

    /// The inverse of [`retract`](Self::retract): `δ = log(R_other · R_selfᵀ)`.
    pub fn local(&self, other: &Self) -> Vector3<f64> {
        (*other * self.inverse()).log()
    }

    /// The image of the z axis of `A` in `B`: the third column `R_AB e_z`. For `R_HT`
    /// this is `u_T`, the up vector seen in T; for `R_HI` it is `u_I` ([`doc::model`](crate::doc::model#frames-and-rotations)).
    pub fn z_image(&self) -> Vector3<f64> {
        self.m.column(2).into_owned()
    }
}

impl<A: Frame, B: Frame, C: Frame> Mul<Rotation<A, B>> for Rotation<B, C> {
    type Output = Rotation<A, C>;
    fn mul(self, rhs: Rotation<A, B>) -> Rotation<A, C> {
        Rotation::from_matrix_unchecked(self.m * rhs.m)
    }
}

impl<A: Frame, B: Frame> Mul<Vector<A>> for Rotation<A, B> {
    type Output = Vector<B>;
    fn mul(self, rhs: Vector<A>) -> Vector<B> {
        Vector::from_nalgebra(self.m * rhs.coords())
    }
}

impl<A: Frame, B: Frame> From<Rotation<A, B>> for Matrix3<f64> {
    fn from(r: Rotation<A, B>) -> Self {
        r.m
    }
}
impl<A: Frame, B: Frame> From<Rotation<A, B>> for Rotation3<f64> {
    fn from(r: Rotation<A, B>) -> Self {
        r.to_nalgebra()
    }
}
impl<A: Frame, B: Frame> From<Rotation<A, B>> for UnitQuaternion<f64> {
    fn from(r: Rotation<A, B>) -> Self {
        r.to_unit_quaternion()
    }
}
impl<A: Frame, B: Frame> From<UnitQuaternion<f64>> for Rotation<A, B> {
    fn from(q: UnitQuaternion<f64>) -> Self {
        Self::from_unit_quaternion(&q)
    }
}
impl<A: Frame, B: Frame> TryFrom<Matrix3<f64>> for Rotation<A, B> {
    type Error = FrameError;
    fn try_from(m: Matrix3<f64>) -> Result<Self, FrameError> {
        Self::from_matrix(&m)
    }
}

impl<A: Frame, B: Frame> AbsDiffEq for Rotation<A, B> {
    type Epsilon = f64;
    fn default_epsilon() -> f64 {
        f64::default_epsilon()
    }
    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        self.m.abs_diff_eq(&other.m, epsilon)
    }
}
impl<A: Frame, B: Frame> RelativeEq for Rotation<A, B> {
    fn default_max_relative() -> f64 {
        f64::default_max_relative()
    }
    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        self.m.relative_eq(&other.m, epsilon, max_relative)
    }
}
impl<A: Frame, B: Frame> UlpsEq for Rotation<A, B> {
    fn default_max_ulps() -> u32 {
        f64::default_max_ulps()
    }
    fn ulps_eq(&self, other: &Self, epsilon: f64, max_ulps: u32) -> bool {
        self.m.ulps_eq(&other.m, epsilon, max_ulps)
    }
}

/// Serialised as an array of three rows ([`doc::formats`](crate::doc::formats)).
impl<A: Frame, B: Frame> Serialize for Rotation<A, B> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        matrix_rows(&self.m).serialize(s)
    }
}

/// Deserialised from an array of three rows and checked to be a rotation within 1e-9.
impl<'de, A: Frame, B: Frame> Deserialize<'de> for Rotation<A, B> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let rows = <[[f64; 3]; 3]>::deserialize(d)?;
        Self::from_matrix(&matrix_from_rows(&rows)).map_err(serde::de::Error::custom)
    }
}

/// A matrix as three rows.
pub(crate) fn matrix_rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// A matrix from three rows.
pub(crate) fn matrix_from_rows(r: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{H, I, T};
    use approx::assert_relative_eq;

    #[test]
    fn elementary_rotations_match_model_md() {
        let t = 0.3f64;
        let (s, c) = t.sin_cos();
        assert_relative_eq!(rx(t)[(1, 2)], -s);
        assert_relative_eq!(ry(t)[(0, 2)], s);
        assert_relative_eq!(rz(t)[(1, 0)], s);
        assert_relative_eq!(rz(t)[(0, 0)], c);
    }

    #[test]
    fn euler_round_trip_and_gimbal_lock() {
        let r: Rotation<T, I> = Rotation::from_euler_zyx(0.1, -0.2, 1.3);
        let e = r.euler_zyx();
        assert_relative_eq!(e.roll, 0.1, epsilon = 1e-14);
        assert_relative_eq!(e.pitch, -0.2, epsilon = 1e-14);
        assert_relative_eq!(e.yaw, 1.3, epsilon = 1e-14);
        let g: Rotation<T, I> = Rotation::from_euler_zyx(0.4, std::f64::consts::FRAC_PI_2, 0.2);
        let eg = g.euler_zyx();
        let back: Rotation<T, I> = Rotation::from_euler_zyx(eg.roll, eg.pitch, eg.yaw);
        assert!(back.angle_to(&g) < 1e-7);
    }

    #[test]
    fn euler_jacobian_matches_finite_differences() {
        let r: Rotation<H, T> = Rotation::from_euler_zyx(0.2, 0.3, -0.7);
        let j = r.euler_zyx().jacobian_left().unwrap();
        let h = 1e-7;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            let ep = r.retract(&d).euler_zyx();
            let em = r.retract(&-d).euler_zyx();
            let fd =
                Vector3::new(ep.roll - em.roll, ep.pitch - em.pitch, ep.yaw - em.yaw) / (2.0 * h);
            assert_relative_eq!(fd, j.column(k).into_owned(), epsilon = 1e-7);
        }
    }

    #[test]
    fn nearest_refuses_rank_deficient_and_nan() {
        let z = Matrix3::zeros();
        assert!(Rotation::<H, T>::nearest(&z, "z").is_err());
        let mut m = Matrix3::identity();
        m[(0, 0)] = f64::NAN;
        assert!(matches!(
            Rotation::<H, T>::nearest(&m, "m"),
            Err(FrameError::NonFinite { .. })
        ));
        let rank1 = Vector3::new(1.0, 2.0, 3.0) * Vector3::new(1.0, 0.0, 1.0).transpose();
        assert!(Rotation::<H, T>::nearest(&rank1, "r1").is_err());
        // A reflection maps to a proper rotation.
        let refl = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        let r = Rotation::<H, T>::nearest(&refl, "refl").unwrap();
        assert_relative_eq!(r.matrix().determinant(), 1.0, epsilon = 1e-12);
    }

    #[test]
    fn serde_rows() {
        let r: Rotation<H, T> = Rotation::from_euler_zyx(0.1, 0.2, 0.3);
        let s = serde_json::to_string(&r).unwrap();
        let back: Rotation<H, T> = serde_json::from_str(&s).unwrap();
        assert_eq!(back.matrix(), r.matrix());
        assert!(serde_json::from_str::<Rotation<H, T>>("[[1,0,0],[0,1,0],[0,0,2]]").is_err());
    }
}
