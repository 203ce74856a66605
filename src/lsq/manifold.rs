//! Parameter spaces with their retraction `x ⊞ δ`.
//!
//! A [`Manifold<D>`] is a parameter type with a `D`-dimensional tangent space and the
//! update the solver applies to it. The conventions are the crate's ([`doc::model`](crate::doc::model#frames-and-rotations)):
//!
//! ```text
//!   Rⁿ:     x ⊞ δ = x + δ
//!   SO(3):  R ⊞ δ = exp([δ]×) R                  (left update, δ in the image frame)
//!   SE(3):  (R, t) ⊞ (δ, ε) = (exp([δ]×) R, t + ε)   (resection's convention)
//!   A × B:  (a, b) ⊞ (δ_a, δ_b) = (a ⊞ δ_a, b ⊞ δ_b)
//! ```
//!
//! Every retraction is exact at `δ = 0` (`x ⊞ 0 = x`) and, on SO(3), `R ⊞ δ ⊞ (−δ) = R`
//! (the exponential of a fixed axis composes additively): `tests/lsq.rs` checks both.

use crate::frames::{Frame, Pose, Rotation};
use nalgebra::{Rotation3, SVector, Vector3};

/// A parameter space of dimension `D` with its retraction (see the module docs).
pub trait Manifold<const D: usize>: Clone {
    /// `x ⊞ δ`: the point reached from `self` along the tangent vector `delta`.
    fn retract(&self, delta: &SVector<f64, D>) -> Self;

    /// A size of the point, for relative step tests (`‖x‖` on Rⁿ; 1 on SO(3); the
    /// translation's norm plus 1 on SE(3)).
    fn scale(&self) -> f64;
}

impl<const N: usize> Manifold<N> for SVector<f64, N> {
    fn retract(&self, delta: &SVector<f64, N>) -> Self {
        self + delta
    }
    fn scale(&self) -> f64 {
        self.norm()
    }
}

/// `exp([δ]×)` (Rodrigues), exact for every δ.
fn exp_so3(delta: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::new(*delta)
}

impl Manifold<3> for Rotation3<f64> {
    fn retract(&self, delta: &SVector<f64, 3>) -> Self {
        exp_so3(delta) * self
    }
    fn scale(&self) -> f64 {
        1.0
    }
}

impl<A: Frame, B: Frame> Manifold<3> for Rotation<A, B> {
    /// `R_AB ⊞ δ = exp([δ]×) R_AB`, δ a small rotation of frame `B`.
    fn retract(&self, delta: &SVector<f64, 3>) -> Self {
        Rotation::<B, B>::exp(delta) * *self
    }
    fn scale(&self) -> f64 {
        1.0
    }
}

impl<A: Frame, B: Frame> Manifold<6> for Pose<A, B> {
    /// `(R, t) ⊞ (δ, ε) = (exp([δ]×) R, t + ε)`: the first three components rotate, the
    /// last three translate (resection's order and convention).
    fn retract(&self, delta: &SVector<f64, 6>) -> Self {
        let d = Vector3::new(delta[0], delta[1], delta[2]);
        let e = Vector3::new(delta[3], delta[4], delta[5]);
        Pose::new(self.rotation.retract(&d), self.translation + e)
    }
    fn scale(&self) -> f64 {
        1.0 + self.translation.norm()
    }
}

/// The product of two manifolds, `A × B`, of dimension `D = DA + DB` (checked at
/// compile time): the tangent vector is `(δ_a, δ_b)`, `δ_a` first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Product<A, B, const DA: usize, const DB: usize> {
    /// The first factor.
    pub a: A,
    /// The second factor.
    pub b: B,
}

impl<A, B, const DA: usize, const DB: usize> Product<A, B, DA, DB> {
    /// The pair `(a, b)`.
    pub fn new(a: A, b: B) -> Self {
        Self { a, b }
    }
}

impl<A, B, const D: usize, const DA: usize, const DB: usize> Manifold<D> for Product<A, B, DA, DB>
where
    A: Manifold<DA>,
    B: Manifold<DB>,
{
    fn retract(&self, delta: &SVector<f64, D>) -> Self {
        const { assert!(DA + DB == D, "Product<A, B, DA, DB> has dimension DA + DB") };
        let da = SVector::<f64, DA>::from_fn(|i, _| delta[i]);
        let db = SVector::<f64, DB>::from_fn(|i, _| delta[DA + i]);
        Self {
            a: self.a.retract(&da),
            b: self.b.retract(&db),
        }
    }
    fn scale(&self) -> f64 {
        self.a.scale().max(self.b.scale())
    }
}
