//! Rigid poses `p_B = R_AB · p_A + t_AB` with their frames in the type.

use super::rotation::{matrix_from_rows, matrix_rows};
use super::{Frame, FrameError, Rotation, Vector};
use approx::{AbsDiffEq, RelativeEq, UlpsEq};
use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::marker::PhantomData;
use std::ops::{Mul, Sub};

/// A point expressed in frame `F`.
#[derive(Clone, Copy, PartialEq)]
pub struct Point<F: Frame> {
    p: Vector3<f64>,
    _frame: PhantomData<F>,
}

impl<F: Frame> Point<F> {
    /// The point with these coordinates in `F` (metres).
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Self::from_nalgebra(Vector3::new(x, y, z))
    }
    /// Wraps nalgebra coordinates, declaring them to be in `F`.
    pub fn from_nalgebra(p: Vector3<f64>) -> Self {
        Self {
            p,
            _frame: PhantomData,
        }
    }
    /// The coordinates.
    pub fn coords(&self) -> &Vector3<f64> {
        &self.p
    }
    /// The origin of `F`.
    pub fn origin() -> Self {
        Self::from_nalgebra(Vector3::zeros())
    }
    /// Whether all coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.p.iter().all(|x| x.is_finite())
    }
}

impl<F: Frame> fmt::Debug for Point<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Point<{}>({}, {}, {})",
            F::NAME,
            self.p.x,
            self.p.y,
            self.p.z
        )
    }
}

impl<F: Frame> Sub for Point<F> {
    type Output = Vector<F>;
    fn sub(self, rhs: Self) -> Vector<F> {
        Vector::from_nalgebra(self.p - rhs.p)
    }
}

impl<F: Frame> From<Point<F>> for Vector3<f64> {
    fn from(p: Point<F>) -> Self {
        p.p
    }
}

/// A rigid pose from `A` to `B`: `p_B = R_AB · p_A + t_AB`, `t_AB` being the origin of
/// `A` seen in `B` ([`doc::model`](crate::doc::model#frames-and-rotations)).
pub struct Pose<A: Frame, B: Frame> {
    /// `R_AB`.
    pub rotation: Rotation<A, B>,
    /// `t_AB`, metres.
    pub translation: Vector3<f64>,
}

impl<A: Frame, B: Frame> Clone for Pose<A, B> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<A: Frame, B: Frame> Copy for Pose<A, B> {}
impl<A: Frame, B: Frame> PartialEq for Pose<A, B> {
    fn eq(&self, o: &Self) -> bool {
        self.rotation == o.rotation && self.translation == o.translation
    }
}
impl<A: Frame, B: Frame> fmt::Debug for Pose<A, B> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Pose")
            .field("rotation", &self.rotation)
            .field("translation", &self.translation)
            .finish()
    }
}
impl<A: Frame, B: Frame> Default for Pose<A, B> {
    fn default() -> Self {
        Self::identity()
    }
}

impl<A: Frame, B: Frame> Pose<A, B> {
    /// A pose from its rotation and translation.
    pub fn new(rotation: Rotation<A, B>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }
    /// The identity pose.
    pub fn identity() -> Self {
        Self::new(Rotation::identity(), Vector3::zeros())
    }
    /// `p_A ↦ R_AB p_A + t_AB`.
    pub fn transform_point(&self, p: &Point<A>) -> Point<B> {
        Point::from_nalgebra(self.rotation.matrix() * p.coords() + self.translation)
    }
    /// Raw-coordinate version of [`transform_point`](Self::transform_point).
    pub fn transform(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.matrix() * p + self.translation
    }
    /// Vectors are only rotated.
    pub fn transform_vector(&self, v: &Vector<A>) -> Vector<B> {
        self.rotation * *v
    }
    /// The inverse pose `(R_ABᵀ, −R_ABᵀ t_AB)`.
    pub fn inverse(&self) -> Pose<B, A> {
        let ri = self.rotation.inverse();
        Pose::new(ri, -(ri.matrix() * self.translation))
    }
    /// As an nalgebra isometry.
    pub fn to_nalgebra(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.translation),
            self.rotation.to_unit_quaternion(),
        )
    }
    /// From an nalgebra isometry.
    pub fn from_nalgebra(iso: &Isometry3<f64>) -> Self {
        Self::new(
            Rotation::from_unit_quaternion(&iso.rotation),
            iso.translation.vector,
        )
    }
    /// The homogeneous 4×4 matrix `[R t; 0 1]`.
    pub fn to_homogeneous(&self) -> nalgebra::Matrix4<f64> {
        let mut h = nalgebra::Matrix4::identity();
        h.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(self.rotation.matrix());
        h.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        h
    }
    /// Checked construction from raw parts (rotation within 1e-9 of orthonormal, finite
    /// translation).
    pub fn from_parts(
        rotation: &Matrix3<f64>,
        translation: &Vector3<f64>,
    ) -> Result<Self, FrameError> {
        if translation.iter().any(|x| !x.is_finite()) {
            return Err(FrameError::NonFinite {
                item: "pose translation".into(),
            });
        }
        Ok(Self::new(Rotation::from_matrix(rotation)?, *translation))
    }
    /// The origin of `A` in `B` (the translation, as a point).
    pub fn origin(&self) -> Point<B> {
        Point::from_nalgebra(self.translation)
    }
}

impl<A: Frame, B: Frame, C: Frame> Mul<Pose<A, B>> for Pose<B, C> {
    type Output = Pose<A, C>;
    fn mul(self, rhs: Pose<A, B>) -> Pose<A, C> {
        Pose::new(
            self.rotation * rhs.rotation,
            self.rotation.matrix() * rhs.translation + self.translation,
        )
    }
}

impl<A: Frame, B: Frame> Mul<Point<A>> for Pose<A, B> {
    type Output = Point<B>;
    fn mul(self, rhs: Point<A>) -> Point<B> {
        self.transform_point(&rhs)
    }
}

impl<A: Frame, B: Frame> AbsDiffEq for Pose<A, B> {
    type Epsilon = f64;
    fn default_epsilon() -> f64 {
        f64::default_epsilon()
    }
    fn abs_diff_eq(&self, o: &Self, e: f64) -> bool {
        self.rotation.abs_diff_eq(&o.rotation, e) && self.translation.abs_diff_eq(&o.translation, e)
    }
}
impl<A: Frame, B: Frame> RelativeEq for Pose<A, B> {
    fn default_max_relative() -> f64 {
        f64::default_max_relative()
    }
    fn relative_eq(&self, o: &Self, e: f64, r: f64) -> bool {
        self.rotation.relative_eq(&o.rotation, e, r)
            && self.translation.relative_eq(&o.translation, e, r)
    }
}
impl<A: Frame, B: Frame> UlpsEq for Pose<A, B> {
    fn default_max_ulps() -> u32 {
        f64::default_max_ulps()
    }
    fn ulps_eq(&self, o: &Self, e: f64, u: u32) -> bool {
        self.rotation.ulps_eq(&o.rotation, e, u) && self.translation.ulps_eq(&o.translation, e, u)
    }
}

#[derive(Serialize, Deserialize)]
struct PoseRepr {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
}

/// Serialised as `{ "rotation": rows, "translation": [x, y, z] }` ([`doc::formats`](crate::doc::formats)).
impl<A: Frame, B: Frame> Serialize for Pose<A, B> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        PoseRepr {
            rotation: matrix_rows(self.rotation.matrix()),
            translation: [self.translation.x, self.translation.y, self.translation.z],
        }
        .serialize(s)
    }
}
impl<'de, A: Frame, B: Frame> Deserialize<'de> for Pose<A, B> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = PoseRepr::deserialize(d)?;
        Self::from_parts(
            &matrix_from_rows(&r.rotation),
            &Vector3::from(r.translation),
        )
        .map_err(serde::de::Error::custom)
    }
}
