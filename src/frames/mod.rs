//! Coordinate frames, rotations and poses with the frames in the type, and the
//! horizontal reference frame built from levelled targets.
//!
//! # Convention ([`doc::model`, "Frames and rotations"](crate::doc::model#frames-and-rotations))
//!
//! A [`Rotation<A, B>`] maps the coordinates of a vector from frame `A` to frame `B`:
//! `v_B = R_AB · v_A`, so that composition reads right to left,
//! `R_AC = R_BC · R_AB`. The paper writes `R_A^B` for the same matrix. A
//! [`Pose<A, B>`] maps points: `p_B = R_AB · p_A + t_AB`, where `t_AB` is the origin of
//! `A` seen in `B`.
//!
//! Because the frames are type parameters, the compiler checks the paper's chains:
//!
//! ```
//! use wmps::frames::{Rotation, H, T, I};
//! let r_ht: Rotation<H, T> = Rotation::rz(0.3);
//! let r_ti: Rotation<T, I> = Rotation::rx(0.01);
//! let r_hi: Rotation<H, I> = r_ti * r_ht; // eq. 1: R_H^I = R_T^I · R_H^T
//! # let _ = r_hi;
//! ```
//!
//! while the reversed product does not compile:
//!
//! ```compile_fail
//! use wmps::frames::{Rotation, H, T, I};
//! let r_ht: Rotation<H, T> = Rotation::rz(0.3);
//! let r_ti: Rotation<T, I> = Rotation::rx(0.01);
//! let wrong = r_ht * r_ti;
//! ```
//!
//! Elementary rotations are active and right-handed ([`rx`], [`ry`], [`rz`]); reported
//! Euler angles are ZYX, `R = Rz(yaw) · Ry(pitch) · Rx(roll)` ([`EulerZyx`]).
//!
//! Users can add frames of their own with [`Frame`]:
//!
//! ```
//! use wmps::frames::{Frame, Rotation, H};
//! #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
//! struct Robot;
//! impl Frame for Robot { const NAME: &'static str = "robot"; }
//! let r: Rotation<H, Robot> = Rotation::identity();
//! # let _ = r;
//! ```

mod error;
mod horizontal;
mod pose;
mod rotation;

pub use error::FrameError;
pub use horizontal::{HorizontalFrame, HorizontalFrameOptions, OriginChoice};
pub use pose::{Point, Pose};
pub(crate) use rotation::{matrix_from_rows, matrix_rows};
pub use rotation::{rx, ry, rz, skew, EulerZyx, Rotation, Vector, ROTATION_TOLERANCE};

use std::fmt::Debug;

/// A coordinate frame, used only as a type-level marker.
///
/// Implement it for a zero-sized type to add a frame of your own; [`NAME`](Frame::NAME)
/// appears in error messages and debug output.
pub trait Frame: Copy + Debug + Default + PartialEq + Send + Sync + 'static {
    /// Short human-readable name of the frame.
    const NAME: &'static str;
}

macro_rules! frame {
    ($(#[$doc:meta])* $name:ident, $text:expr) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
        pub struct $name;
        impl Frame for $name {
            const NAME: &'static str = $text;
        }
    };
}

frame!(
    /// Horizontal reference frame: `z_H` points up (against gravity), `x_H`, `y_H`
    /// horizontal ([`doc::model`](crate::doc::model#frames-and-rotations); paper section 3, `C_H`).
    H,
    "H"
);
frame!(
    /// Transmitter frame: origin on the spin axis, `z_T` along the spin axis, `x_T` the
    /// optical axis of laser module 1 at head angle 0 (paper section 2, `C_T`).
    T,
    "T"
);
frame!(
    /// Inclinometer frame: `x_I`, `y_I` its two sensitive axes, `z_I = x_I × y_I`
    /// (paper section 2, `C_I`).
    I,
    "I"
);
frame!(
    /// The frame of the instrument that measured the targets (the laser tracker).
    L,
    "L"
);
