//! Simulation of the calibration rig, the Monte Carlo study of the calibration and the
//! verification experiment (paper sections 5–6), with their plots.
//!
//! - [`rig`]: the simulated rig of [`doc::model`](crate::doc::model) — targets, laser tracker, automatic level,
//!   the horizontal frame, postures through a levelling base, the mechanical
//!   adjustment — with every noise source of the paper (section 5).
//! - [`montecarlo`]: the paper's figure 4 — spread of roll, pitch and yaw of R_TI
//!   against the number of postures, with and without the mechanical adjustment, for
//!   any backend, beside the Cramér–Rao bound; parallel and deterministic.
//! - [`verification`](mod@verification): the paper's section 6 and figure 7, simulated — R_HT from
//!   resection beside its compensation by eq. 15.
//! - `plot` (feature `plot`, on by default): PNG and SVG figures of both.
//!
//! Nothing here prints; long runs report progress through a callback.
//!
//! ```
//! use wmps::calibration::{calibrate, Backend, CalibrationProblem};
//! use wmps::sim::{simulate_seeded, RigConfig};
//!
//! // The rig of docs/model.md, 10 postures, with the mechanical adjustment, seed 7.
//! let sim = simulate_seeded(&RigConfig::default().with_postures(10), 7)?;
//! // What a user would do with the dataset: resection of every posture, the tilt of H
//! // as a common error, the optimal backend.
//! let problem = CalibrationProblem::from_dataset(&sim.dataset)
//!     .and_then(|p| p.with_horizontal_tilt(&sim.horizontal_tilt_covariance))
//!     .expect("a valid dataset");
//! let report = calibrate(&problem, Backend::Optimal.instance().as_ref()).expect("solved");
//! // The error against the truth is about the predicted σ (≈ 0.7″ roll and pitch,
//! // ≈ 30″ yaw at N = 10).
//! let sigma = report.sigma.expect("optimal gives σ");
//! let err = wmps::sim::montecarlo::euler_errors(&report.rotation, &sim.truth.r_ti);
//! assert!(err.roll.abs() < 6.0 * sigma.roll && err.yaw.abs() < 6.0 * sigma.yaw);
//! # Ok::<(), wmps::sim::SimError>(())
//! ```

mod error;
pub mod montecarlo;
pub mod network;
#[cfg(feature = "plot")]
pub mod plot;
pub mod rig;
pub mod scenario;
pub mod stand;
pub mod verification;

pub use error::SimError;
pub use montecarlo::{Findings, MonteCarloConfig, MonteCarloRow, MonteCarloTable, Rpy};
pub use rig::{
    simulate, simulate_seeded, LevelConfig, Rig, RigConfig, RigSetup, RotationTruth, SimTiltSensor,
    SimTransmitter, SimulatedCalibration, StandConfig, TargetSpec, TrackerConfig, Truth,
};
pub use verification::{verification, VerificationConfig, VerificationRow, VerificationTable};
