use crate::Invalid;
use thiserror::Error;

/// Errors of the `frames` layer: each names the item and the reason.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum FrameError {
    /// An input value is NaN or infinite.
    #[error("{item}: not a finite number")]
    NonFinite {
        /// What was not finite (e.g. "levelled point 3").
        item: String,
    },
    /// A matrix is too far from a rotation (orthonormal, determinant +1).
    #[error("{item}: not a rotation (orthonormality error {error:.3e} exceeds {tolerance:.1e})")]
    NotARotation {
        /// What was being converted.
        item: String,
        /// max |RᵀR − I| or |det R − 1|, whichever is larger.
        error: f64,
        /// The tolerance it exceeded.
        tolerance: f64,
    },
    /// A matrix has no unique nearest rotation (rank below 2).
    #[error("{item}: rank-deficient matrix has no unique nearest rotation (singular values {singular_values:?})")]
    RankDeficient {
        /// What was being converted.
        item: String,
        /// Its singular values, largest first.
        singular_values: [f64; 3],
    },
    /// Fewer points than the construction needs.
    #[error("{item}: {got} points given, at least {needed} needed")]
    TooFewPoints {
        /// What the points were for.
        item: String,
        /// How many were needed.
        needed: usize,
        /// How many were given.
        got: usize,
    },
    /// The points do not define a plane.
    #[error("{item}: points are collinear or coincident (second-smallest spread {spread:.3e} m ≤ {threshold:.1e} m)")]
    Collinear {
        /// What the points were for.
        item: String,
        /// The rms spread of the points along their second principal axis, metres.
        spread: f64,
        /// The threshold below which the plane is undetermined.
        threshold: f64,
    },
    /// A direction is zero or parallel to another it must be independent of.
    #[error("{item}: {reason}")]
    DegenerateDirection {
        /// Which direction.
        item: String,
        /// Why it cannot be used (boxed: the error stays small).
        reason: Box<Invalid>,
    },
}
