//! # wmps — rotary-laser scanning measurement systems
//!
//! (crate documentation: see below)

// `!(x > 0.0)` is how this crate refuses NaN together with the out-of-domain values;
// clippy's suggestion (partial_cmp) would hide that intent.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod calibration;
pub mod compensation;
pub mod frames;
pub mod io;
mod linalg;
pub mod positioning;
pub mod sensors;
pub mod sim;
pub mod termination;

pub use termination::Termination;
