//! # wmps — rotary-laser scanning measurement systems
//!
//! (crate documentation: see below)

pub mod calibration;
pub mod compensation;
pub mod frames;
pub mod io;
pub mod positioning;
pub mod sensors;
pub mod sim;
pub mod termination;

pub use termination::Termination;
