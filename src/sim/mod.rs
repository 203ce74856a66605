//! Simulation of the calibration rig, the Monte Carlo study of the calibration and the
//! verification experiment (paper sections 5–6), with their plots.
//!
//! - [`rig`]: the simulated rig of MODEL.md — targets, laser tracker, automatic level,
//!   the horizontal frame, postures through a levelling base, the mechanical
//!   adjustment — with every noise source of the paper (section 5).
//!
//! Nothing here prints; long runs report progress through a callback.

mod error;
pub mod rig;

pub use error::SimError;
pub use rig::{
    simulate, simulate_seeded, LevelConfig, Rig, RigConfig, RotationTruth, SimulatedCalibration,
    StandConfig, TargetSpec, TrackerConfig, Truth,
};
