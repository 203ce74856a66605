//! Space resection, and calibration of the transmitter-to-inclinometer rotation R_TI
//! (paper sections 3.1–3.4).
//!
//! Data flows: scan angles of known targets → [`resection`] → `R_HT,n` with covariance,
//! one per posture; with the inclinometer readings they make a [`CalibrationProblem`],
//! which any [`CalibrationBackend`] solves into a [`CalibrationReport`].

pub mod backends;
pub mod conformance;
pub mod data;
mod error;
mod misfit;
pub(crate) use misfit::tangent_basis;
mod problem;
mod report;
mod warning;
pub use crate::network::resection;

pub use backends::{
    calibrate, check_problem, covariance_at, influence_covariance, report_from_estimate, Backend,
    CalibrationBackend, Certificate, Chain, Constrained, Linear, MechanicalMode, Optimal,
    ParseBackendError, PenaltyLm, Relaxation, HUBER_95,
};
pub use data::{
    AnyDataset, CalibrationDataset, FanAngles, NoiseModel, Observation, ObservationAngles, Posture,
    Target,
};
pub use error::CalibrationError;
pub use problem::{
    CalibrationProblem, CalibrationSensor, CommonErrors, Observability, PostureData,
    PostureEstimate, MIN_TILT_SPREAD, WARN_TILT_SPREAD,
};
pub use report::{
    AxisTests, CalibrationReport, EulerSigma, ItemTest, Rejection, TestedItem, WARN_YAW_SIGMA,
};
pub use resection::{resect, ResectionError, ResectionOptions, ResectionReport};
pub use warning::{ConicStatus, DegeneracyReason, Warning};
