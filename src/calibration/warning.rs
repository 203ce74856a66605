//! The typed results of a calibration: the warnings of a report, why a problem is
//! degenerate, and the conic solver's status. Each carries its data (the measured
//! value and its threshold, the item, the backend); its `Display` is the sentence the
//! CLI prints and the calibration JSON's `warnings` strings hold ([`doc::formats`](crate::doc::formats)).

use super::backends::Relaxation;
use super::report::{Rejection, TestedItem};
use crate::lsq::LsqError;
use crate::quality::ModelTest;
use crate::sensors::ARCSEC;
use crate::termination::Termination;
use std::fmt;

/// A warning of a [`CalibrationReport`](super::CalibrationReport): something a user
/// should read before using the estimate. Angles in radians (the sentence gives
/// arc-seconds).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Warning {
    /// The postures' tilt spread (rms of the spin axes about their mean,
    /// [`Observability::tilt_spread`](super::Observability::tilt_spread)) is below
    /// [`WARN_TILT_SPREAD`](super::WARN_TILT_SPREAD): yaw is poorly determined.
    SmallTiltSpread {
        /// The spread, rad.
        spread: f64,
        /// The threshold, rad.
        threshold: f64,
    },
    /// With this tilt geometry the tilt sensor's noise alone leaves a yaw σ above
    /// [`WARN_YAW_SIGMA`](super::WARN_YAW_SIGMA)
    /// ([`Observability::yaw_sigma_floor`](super::Observability::yaw_sigma_floor)).
    PoorlyDeterminedYaw {
        /// The floor of σ_yaw, rad.
        sigma_yaw: f64,
        /// The threshold, rad.
        threshold: f64,
        /// The tilt sensor's name ([`CalibrationSensor`](super::CalibrationSensor)).
        sensor: &'static str,
    },
    /// The backend's iteration ended without converging.
    NotConverged {
        /// The backend.
        backend: &'static str,
        /// How it ended.
        termination: Termination,
    },
    /// The maximum-likelihood solution of the data does not exist, so the model test
    /// (and the item tests) could not be made.
    NoModelTest,
    /// The global model test failed ([`CalibrationReport::fit`](super::CalibrationReport::fit)).
    ModelTestFailed(ModelTest),
    /// The backend's estimate is further from the maximum-likelihood one than their σ
    /// explain ([`CalibrationReport::ml_agreement`](super::CalibrationReport::ml_agreement)).
    MlDisagreement {
        /// The backend.
        backend: &'static str,
        /// The angle between the two estimates, rad (NaN when not known).
        angle: f64,
        /// The agreement test.
        test: ModelTest,
    },
    /// The mechanical adjustment is held as a (near-)hard constraint, which pins roll
    /// and pitch to that one reading's error.
    HardConstraintPinsRollPitch {
        /// The declared σ of the mechanical adjustment per axis, rad.
        sigma: f64,
    },
    /// The `constrained` backend could not certify its result as the global optimum.
    NotCertified {
        /// The relaxation that was not tight.
        relaxation: Relaxation,
        /// The distance of the disk relaxation's optimum to the circle of rotations
        /// (0 where unknown).
        relaxation_distance: f64,
        /// The duality gap.
        gap: f64,
        /// The certificate's tolerance on the gap.
        tolerance: f64,
    },
    /// A gross error found by data snooping ([`calibrate`](super::calibrate)): the
    /// rejection, as in [`CalibrationReport::rejections`](super::CalibrationReport::rejections).
    GrossError(Box<Rejection>),
    /// The model test fails and the search for gross errors is off
    /// (`tests.max_rejections = 0`).
    SearchOff,
    /// The model test still fails after the maximum number of rejections.
    StillFailing {
        /// How many items were rejected.
        rejections: usize,
    },
    /// The model test failed but no single item exceeds its critical value.
    NoItemStandsOut {
        /// The item with the largest statistic.
        item: TestedItem,
        /// Its statistic `T`.
        statistic: f64,
        /// The critical value.
        critical: f64,
    },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::SmallTiltSpread { spread, threshold } => write!(
                f,
                "yaw is poorly determined: the postures' tilt spread is {:.1}″ (rms), below {:.0}″; tilt the levelling base further",
                spread / ARCSEC,
                threshold / ARCSEC
            ),
            Warning::PoorlyDeterminedYaw {
                sigma_yaw,
                threshold,
                sensor,
            } => write!(
                f,
                "yaw is poorly determined: with this tilt geometry the {sensor} noise alone leaves σ_yaw ≥ {:.0}″ (above {:.0}″); add postures or tilt further",
                sigma_yaw / ARCSEC,
                threshold / ARCSEC
            ),
            Warning::NotConverged {
                backend,
                termination,
            } => write!(f, "the {backend} backend did not converge: {termination}"),
            Warning::NoModelTest => f.write_str(
                "the model test could not be made: the maximum-likelihood solution of these data does not exist",
            ),
            Warning::ModelTestFailed(fit) => write!(
                f,
                "the model test failed ({fit}): the misfits are {:.1} times the declared noise; the a-posteriori σ (σ̂₀ × σ) is the one to use, and a gross error or a wrong noise model is likely",
                fit.sigma_factor()
            ),
            Warning::MlDisagreement {
                backend,
                angle,
                test,
            } => write!(
                f,
                "the {backend} estimate is {:.0}″ from the maximum-likelihood estimate of the same data, more than their σ explain ({test}); use the optimal backend",
                angle / ARCSEC
            ),
            Warning::HardConstraintPinsRollPitch { sigma } => write!(
                f,
                "the mechanical adjustment is held as a constraint: roll and pitch are pinned to that one reading's error (σ {:.1}″ per axis) whatever the postures give; the optimal backend weights it instead",
                sigma / ARCSEC
            ),
            Warning::NotCertified {
                relaxation,
                relaxation_distance,
                gap,
                tolerance,
            } => {
                f.write_str("constrained: global optimality not certified (")?;
                match relaxation {
                    Relaxation::Disk => write!(
                        f,
                        "the disk relaxation's optimum lies {relaxation_distance:.2e} inside the circle of rotations"
                    )?,
                    Relaxation::ConvSo3 => {
                        f.write_str("the conv(SO(3)) relaxation is not tight here")?
                    }
                }
                write!(
                    f,
                    "; duality gap {gap:.3e} above {tolerance:.1e}): the result is a local optimum of the robust cost"
                )
            }
            Warning::GrossError(r) => r.fmt(f),
            Warning::SearchOff => f.write_str(
                "the model test fails and the search for gross errors is off (tests.max_rejections = 0)",
            ),
            Warning::StillFailing { rejections } => write!(
                f,
                "the model test still fails after {rejections} rejections: the data are not a few gross errors (check the noise model)"
            ),
            Warning::NoItemStandsOut {
                item,
                statistic,
                critical,
            } => write!(
                f,
                "the model test failed but no single tilt reading stands out (largest item statistic {statistic:.1} for {item}, critical {critical:.1}): the declared noise is too small or the model is wrong"
            ),
        }
    }
}

/// Why the postures do not determine `R_TI` ([`CalibrationError::Degenerate`](super::CalibrationError::Degenerate)),
/// with the measured value and its threshold where there is one. Angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum DegeneracyReason {
    /// The postures are all at one tilt: the rms spread of the spin axis is below
    /// [`MIN_TILT_SPREAD`](super::MIN_TILT_SPREAD), so the rotation about the vertical
    /// is not determined.
    OneTilt {
        /// The spread, rad.
        spread: f64,
        /// The threshold, rad.
        threshold: f64,
    },
    /// The spin axes `u_T` do not span R³ (the `linear` backend needs three
    /// directions): `λ_min/λ_max` of `Σ u_T u_Tᵀ` below its threshold (ten times their
    /// noise, or the setting). Its square root is the spread along the weakest
    /// direction.
    SpinAxesInPlane {
        /// The backend.
        backend: &'static str,
        /// `λ_min/λ_max` of `Σ u_T u_Tᵀ`.
        reciprocal_condition: f64,
        /// The threshold.
        threshold: f64,
    },
    /// A backend's normal matrix is singular.
    SingularNormalMatrix {
        /// The backend.
        backend: &'static str,
    },
    /// A backend's Jacobian is singular at its solution.
    SingularJacobian {
        /// The backend.
        backend: &'static str,
    },
    /// A backend's Hessian is singular: the postures do not determine `R_TI`.
    SingularHessian {
        /// The backend.
        backend: &'static str,
    },
    /// A backend's information matrix is singular at its solution.
    SingularInformation {
        /// The backend.
        backend: &'static str,
    },
    /// The information matrix `H = Jᵀ W J` of the maximum-likelihood misfit is
    /// singular: the postures do not determine `R_TI`.
    InformationSingular,
    /// The postures do not determine the rotation about the mechanical axis (a backend
    /// that holds the mechanical adjustment).
    MechanicalAxisUndetermined {
        /// The backend.
        backend: &'static str,
    },
    /// The covariance of the stacked pairs is not positive definite.
    PairsCovarianceNotPositiveDefinite,
    /// A pair's covariance is singular.
    PairCovarianceSingular,
    /// The mechanical pair's covariance is singular.
    MechanicalCovarianceSingular,
    /// A pair's weight is not finite.
    PairWeightNotFinite,
    /// The input directions are not finite.
    NotFinite {
        /// The backend.
        backend: &'static str,
    },
    /// The solution is not unique: the gap between the two leading eigenvalues of the
    /// backend's eigenproblem vanishes (e.g. Davenport's q-method).
    NotUnique {
        /// The backend.
        backend: &'static str,
        /// The gap.
        gap: f64,
    },
    /// The least-squares engine ([`crate::lsq`]) could not run the solve.
    Engine {
        /// The backend.
        backend: &'static str,
        /// The engine's error.
        error: LsqError,
    },
}

impl fmt::Display for DegeneracyReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DegeneracyReason::OneTilt { spread, threshold } => write!(
                f,
                "the postures are all at one tilt (rms spread of the spin axis {:.2}″ below {:.1}″): the rotation about the vertical is not determined",
                spread / ARCSEC,
                threshold / ARCSEC
            ),
            DegeneracyReason::SpinAxesInPlane {
                backend,
                reciprocal_condition: rc,
                threshold,
            } => write!(
                f,
                "{backend}: the spin axes u_T do not span R³: along their weakest direction they vary by {:.1}″ rms (λ_min/λ_max of Σ u_T u_Tᵀ {rc:.3e}), below {:.1}″ (ten times their noise, or the setting); tilt the postures in two directions, or use the optimal backend, which needs only two distinct spin axes",
                rc.max(0.0).sqrt() / ARCSEC,
                threshold.sqrt() / ARCSEC
            ),
            DegeneracyReason::SingularNormalMatrix { backend } => {
                write!(f, "{backend}: singular normal matrix")
            }
            DegeneracyReason::SingularJacobian { backend } => {
                write!(f, "{backend}: singular Jacobian at the solution")
            }
            DegeneracyReason::SingularHessian { backend } => write!(
                f,
                "{backend}: the postures do not determine R_TI (singular Hessian)"
            ),
            DegeneracyReason::SingularInformation { backend } => write!(
                f,
                "{backend}: singular information matrix: the postures do not determine R_TI"
            ),
            DegeneracyReason::InformationSingular => f.write_str(
                "the information matrix of R_TI is singular: the postures do not determine it",
            ),
            DegeneracyReason::MechanicalAxisUndetermined { backend } => write!(
                f,
                "{backend}: the postures do not determine the rotation about the mechanical axis"
            ),
            DegeneracyReason::PairsCovarianceNotPositiveDefinite => {
                f.write_str("the covariance of the pairs is not positive definite")
            }
            DegeneracyReason::PairCovarianceSingular => {
                f.write_str("a pair's covariance is singular")
            }
            DegeneracyReason::MechanicalCovarianceSingular => {
                f.write_str("the mechanical pair's covariance is singular")
            }
            DegeneracyReason::PairWeightNotFinite => f.write_str("a pair's weight is not finite"),
            DegeneracyReason::NotFinite { backend } => {
                write!(f, "{backend}: the tilt directions are not finite")
            }
            DegeneracyReason::NotUnique { backend, gap } => write!(
                f,
                "{backend}: the solution is not unique (eigenvalue gap {gap:.3e})"
            ),
            DegeneracyReason::Engine { backend, error } => write!(f, "{backend}: {error}"),
        }
    }
}

/// How the conic solver of the `constrained` backend (Clarabel) failed
/// ([`CalibrationError::Solver`](super::CalibrationError::Solver)); the solver's own
/// statuses mapped, so that its type is not part of this API.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ConicStatus {
    /// The solver could not be set up for the program.
    SetupFailed,
    /// The program is (almost) primal infeasible.
    PrimalInfeasible,
    /// The program is (almost) dual infeasible.
    DualInfeasible,
    /// The solver's iteration limit was reached.
    MaxIterations,
    /// The solver's time limit was reached.
    MaxTime,
    /// A numerical error.
    NumericalError,
    /// Insufficient progress.
    InsufficientProgress,
    /// Another status without a solution.
    Unsolved,
    /// The solver reported a solution that is not finite.
    NonFiniteSolution,
}

impl fmt::Display for ConicStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ConicStatus::SetupFailed => "setup failed",
            ConicStatus::PrimalInfeasible => "primal infeasible",
            ConicStatus::DualInfeasible => "dual infeasible",
            ConicStatus::MaxIterations => "iteration limit reached",
            ConicStatus::MaxTime => "time limit reached",
            ConicStatus::NumericalError => "numerical error",
            ConicStatus::InsufficientProgress => "insufficient progress",
            ConicStatus::Unsolved => "unsolved",
            ConicStatus::NonFiniteSolution => "non-finite solution",
        })
    }
}
