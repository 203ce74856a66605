//! Simulation of the calibration rig, the Monte Carlo study of the calibration and the
//! verification experiment (paper sections 5–6), with their plots.
//!
//! - [`rig`]: the simulated rig of MODEL.md — targets, laser tracker, automatic level,
//!   the horizontal frame, postures through a levelling base, the mechanical
//!   adjustment — with every noise source of the paper (section 5).
//! - [`montecarlo`]: the paper's figure 4 — spread of roll, pitch and yaw of R_TI
//!   against the number of postures, with and without the mechanical adjustment, for
//!   any backend, beside the Cramér–Rao bound; parallel and deterministic.
//! - [`verification`](mod@verification): the paper's section 6 and figure 7, simulated — R_HT from
//!   resection beside its compensation by eq. 15.
//! - [`plot`]: PNG and SVG figures of both.
//!
//! Nothing here prints; long runs report progress through a callback.

mod error;
pub mod montecarlo;
pub mod plot;
pub mod rig;
pub mod verification;

pub use error::SimError;
pub use montecarlo::{Findings, MonteCarloConfig, MonteCarloRow, MonteCarloTable, Rpy};
pub use rig::{
    simulate, simulate_seeded, LevelConfig, Rig, RigConfig, RotationTruth, SimulatedCalibration,
    StandConfig, TargetSpec, TrackerConfig, Truth,
};
pub use verification::{verification, VerificationConfig, VerificationRow, VerificationTable};
