//! Posture planning for the calibration of R_TI (issue 14): which N tilts of the stand
//! to calibrate with, as an optimal experimental design over a candidate set.
//!
//! # Per-posture information (the proxy model)
//! A posture is the direction of H's up vector in T, `u_T = (sin t cos a, sin t sin a,
//! cos t)` ([`Posture`]). At the nominal rotation `R = R_TI` its misfit
//! `ρ_c = B_cᵀ (R u_T,c − u_I,c)` (`B_c` a basis of the plane orthogonal to
//! `u_I,c = R u_T,c`) has the Jacobian `D_c = −B_cᵀ [R u_T,c]×` with respect to the left
//! perturbation δ of R_TI and the covariance
//! `C_c = B_cᵀ (Σ_uI,c + R Σ_uT,c Rᵀ) B_c`: `Σ_uI,c` the reading's (`J Σ_αβ Jᵀ`,
//! paper eq. 2–3) and `Σ_uT,c = [u_T]× Σ_δ [u_T]×ᵀ` the resection's, with `Σ_δ` the
//! covariance of the transmitter's rotation from resection. Its Fisher information is
//! `M_c = D_cᵀ C_c⁻¹ D_c` (3×3, rank 2). `Σ_δ` is taken from a noise-free simulated
//! plumb posture of the rig ([`PostureModel::from_rig`]) and held the same at every
//! tilt (the tilts are a few degrees: the targets' geometry in T hardly changes). The
//! mechanical adjustment (paper eq. 5) adds `M_ca` with `u_T = e_z` exactly and the
//! adjustment's σ; postures already measured add their `M_c`. These fixed parts form
//! `F`.
//!
//! The proxy leaves out the errors common to all postures (targets, tilt of H): the
//! exact prediction ([`exact_sigma`]) is the Cramér–Rao bound of the calibration model
//! ([`covariance_at`](crate::calibration::backends::optimal::covariance_at)) for a
//! noise-free simulated dataset of the design, common errors included. Both are
//! reported.
//!
//! # The convex design
//! Weights `w_c ≥ 0`, `Σ w_c = 1`, information `M(w) = F + N Σ_c w_c M_c`, and the
//! criteria on the ZYX Euler angles (Jacobian `J` of
//! [`EulerZyx::jacobian_left`](crate::frames::EulerZyx::jacobian_left) at R_TI, rows
//! `c_kᵀ`):
//! - c-optimal ([`Criterion::Yaw`]): `φ = c_yawᵀ M(w)⁻¹ c_yaw`, the yaw variance;
//! - A-optimal ([`Criterion::A`]): `φ = tr(J M(w)⁻¹ Jᵀ) = Σ_k c_kᵀ M(w)⁻¹ c_k`;
//! - D-optimal ([`Criterion::D`]): `φ = −log det M(w)`.
//!
//! **c and A as one SOCP** (Sagnol 2011, "Computing optimal designs of multiresponse
//! experiments reduces to second-order cone programming", with a fixed part added):
//! with `M_c = A_c A_cᵀ` (`A_c` 3×2), `F = A_F A_Fᵀ` and `C = [c_1 … c_m]`,
//! `Σ_k c_kᵀ M(w)⁻¹ c_k = min ‖Z_F‖² + Σ_c ‖Z_c‖² / (N w_c)` over
//! `A_F Z_F + Σ_c A_c Z_c = C`, so the design is
//!
//! ```text
//!   minimise   u + (1/N) Σ_c τ_c
//!   subject to Σ_c w_c = 1,   A_F Z_F + Σ_c A_c Z_c = C,
//!              ‖(2 vec Z_c, τ_c − w_c)‖ ≤ τ_c + w_c      (‖Z_c‖² ≤ τ_c w_c, so w_c ≥ 0)
//!              ‖(2 vec Z_F, u − 1)‖ ≤ u + 1               (‖Z_F‖² ≤ u)
//! ```
//!
//! solved by Clarabel (one second-order cone of dimension 2 + 2m per candidate).
//! **D** by the multiplicative algorithm of Titterington (1976) / Silvey, Titterington
//! & Torsney (1978), `w_c ← w_c g_c / Σ w g`, `g_c = N tr(M(w)⁻¹ M_c)`, until
//! `max g / Σ w g − 1 < 1e-4` or 1000 iterations (the bound below is certified either
//! way). Over many candidates the relaxation is solved by column generation: an
//! evenly strided subset of 96, then the 32 candidates of largest `g_c` added per round
//! until none outside beats the active ones.
//!
//! Optimality is checked by the general equivalence theorem (Kiefer–Wolfowitz): with
//! `g_c = −∂φ/∂w_c` (`N tr(M⁻¹ K M⁻¹ M_c)`, `K = Σ c_k c_kᵀ`, for c and A),
//! `max_c g_c ≤ Σ_c w_c g_c` at the optimum ([`PosturePlan::kkt_violation`]).
//!
//! # Rounding and polish
//! The weights are rounded to N postures by efficient rounding (Pukelsheim & Rieder
//! 1992, "Efficient rounding of approximate designs"), then polished by exchange moves
//! (Fedorov) against the exact N-point criterion `φ(F + Σ_i M_{c_i})`. The relaxation's
//! optimum `φ*` is a lower bound on every N-point design (an N-point design is a
//! feasible `w`), and by convexity of φ any `w` gives the certified bound
//! `φ* ≥ φ(w) − (max_c g_c − Σ_c w_c g_c)` ([`PosturePlan::bound`]): the reported
//! [`gap`](PosturePlan::gap) against it (`φ(design)/bound − 1` for c and A,
//! `exp((φ(design) − bound)/3) − 1` for D, i.e. `(det M_bound / det M)^{1/3} − 1`) is
//! never negative, whatever the solver's tolerance.
//!
//! # Sequential mode
//! [`next_posture`]: given the postures measured so far (and the mechanical
//! adjustment, if made), the candidate that minimises the criterion of the design with it
//! added (a one-point exact search).
//!
//! # Network design
//! [`network`]: the predicted 1σ positioning uncertainty and GDOP of a network of
//! transmitters over a grid of the workspace, `Σ = (Σ g gᵀ/σ²)⁻¹ + Σ_j A_j Σ_j A_jᵀ`
//! (scan angles and the transmitters' pose covariances), with its CSV and, with the
//! feature `plot`, its heat map (`planning::plot`).
//!
//! # Reference receiver placement
//! [`ReferenceDesign`]: which K of the candidate reference locations minimise the
//! tracked pose's predicted σ (heading, position), as Sagnol's SOCP over weights
//! `w_k ∈ [0, 1]`, `Σ w_k = K`, rounded and polished, with a certified bound.

mod design;
mod exact;
pub mod network;
#[cfg(feature = "plot")]
pub mod plot;
mod references;

pub use exact::{baseline_postures, baseline_sigma, exact_sigma, monte_carlo_spread};
pub use references::{
    ReferenceCriterion, ReferenceDesign, ReferencePlan, ReferenceSigma, TiltInformation,
};

use crate::calibration::CalibrationError;
use crate::frames::{skew, EulerZyx, Rotation, I, T};
use crate::sensors::{Inclinometer, SensorError, TiltReading, TiltSensorModel};
use crate::sim::{RigConfig, SimError};
use crate::Invalid;
use design::Design;
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use std::f64::consts::{PI, TAU};

/// Why a plan could not be made: each names the item and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanningError {
    /// The maximum tilt is not in (0, 90°).
    #[error("max tilt: {0} rad is not in (0, π/2)")]
    BadMaxTilt(f64),
    /// Fewer than 3 postures requested (or more than 1000).
    #[error("postures: {0} must lie in 3..=1000")]
    BadPostureCount(usize),
    /// A value that is not finite (NaN or infinite), named.
    #[error("{0}: not finite")]
    NotFinite(&'static str),
    /// A bad candidate set or grid, with the reason.
    #[error("candidates: {0}")]
    BadCandidates(String),
    /// A bad model setting, named, with the reason.
    #[error("{item}: {reason}")]
    BadSetting {
        /// The setting.
        item: &'static str,
        /// Why (boxed: the error stays small).
        reason: Box<Invalid>,
    },
    /// The tilt sensor refuses the attitude at the design's pose.
    #[error("tilt sensor: {source}")]
    TiltSensor {
        /// The sensor's reason.
        source: SensorError,
    },
    /// The candidates (with the fixed parts) do not determine R_TI.
    #[error("the candidates and fixed postures do not determine R_TI ({0})")]
    Undetermined(&'static str),
    /// The conic solver failed (its status).
    #[error("design solver: {0}")]
    Solver(SolverFailure),
    /// The exact prediction's calibration problem failed.
    #[error("exact prediction: {0}")]
    Calibration(#[from] CalibrationError),
    /// The simulated rig failed.
    #[error("rig: {0}")]
    Simulation(#[from] SimError),
    /// A network to be mapped, or its grid, cannot be used: the item and the reason.
    #[error("{item}: {reason}")]
    Network {
        /// The item (a transmitter, the grid…).
        item: String,
        /// Why.
        reason: String,
    },
}

/// Why the conic solver (Clarabel) gave no design: [`PlanningError::Solver`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SolverFailure {
    /// The problem could not be set up (bad dimensions or data).
    #[error("setup failed")]
    SetupFailed,
    /// The solver stopped with a status other than solved.
    #[error("{0}")]
    Stopped(ConicStatus),
    /// The solver returned a non-finite point.
    #[error("non-finite solution")]
    NonFiniteSolution,
    /// The solution's design weights sum to zero.
    #[error("zero weights")]
    ZeroWeights,
    /// The information matrix of the solution's design is singular.
    #[error("singular information at the solution")]
    SingularInformation,
}

/// The conic solver's termination status (Clarabel's `SolverStatus`, mirrored so that
/// the crate's API does not depend on the solver's version); `Display` is its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ConicStatus {
    /// Not solved yet.
    #[error("Unsolved")]
    Unsolved,
    /// Solved to the tolerances.
    #[error("Solved")]
    Solved,
    /// The primal problem is infeasible.
    #[error("PrimalInfeasible")]
    PrimalInfeasible,
    /// The dual problem is infeasible.
    #[error("DualInfeasible")]
    DualInfeasible,
    /// Solved to reduced tolerances.
    #[error("AlmostSolved")]
    AlmostSolved,
    /// Primal infeasible to reduced tolerances.
    #[error("AlmostPrimalInfeasible")]
    AlmostPrimalInfeasible,
    /// Dual infeasible to reduced tolerances.
    #[error("AlmostDualInfeasible")]
    AlmostDualInfeasible,
    /// The iteration limit was reached.
    #[error("MaxIterations")]
    MaxIterations,
    /// The time limit was reached.
    #[error("MaxTime")]
    MaxTime,
    /// A numerical error stopped the solver.
    #[error("NumericalError")]
    NumericalError,
    /// The solver made too little progress.
    #[error("InsufficientProgress")]
    InsufficientProgress,
    /// A user callback stopped the solver.
    #[error("CallbackTerminated")]
    CallbackTerminated,
}

impl ConicStatus {
    /// Clarabel's status in the crate's terms.
    pub(crate) fn from_clarabel(s: clarabel::solver::SolverStatus) -> Self {
        use clarabel::solver::SolverStatus as S;
        match s {
            S::Unsolved => Self::Unsolved,
            S::Solved => Self::Solved,
            S::PrimalInfeasible => Self::PrimalInfeasible,
            S::DualInfeasible => Self::DualInfeasible,
            S::AlmostSolved => Self::AlmostSolved,
            S::AlmostPrimalInfeasible => Self::AlmostPrimalInfeasible,
            S::AlmostDualInfeasible => Self::AlmostDualInfeasible,
            S::MaxIterations => Self::MaxIterations,
            S::MaxTime => Self::MaxTime,
            S::NumericalError => Self::NumericalError,
            S::InsufficientProgress => Self::InsufficientProgress,
            S::CallbackTerminated => Self::CallbackTerminated,
        }
    }
}

/// A posture: the tilt `t` of the spin axis from the vertical and its azimuth `a`, so
/// that H's up vector in T is `u_T = (sin t cos a, sin t sin a, cos t)` ([`doc::formats`](crate::doc::formats),
/// `wmps plan postures`). Radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Posture {
    /// Tilt from the vertical, radians.
    pub tilt: f64,
    /// Azimuth, radians.
    pub azimuth: f64,
}

impl Posture {
    /// A posture of tilt `tilt` and azimuth `azimuth` (radians).
    pub fn new(tilt: f64, azimuth: f64) -> Self {
        Self { tilt, azimuth }
    }

    /// `u_T = (sin t cos a, sin t sin a, cos t)`.
    pub fn u_t(&self) -> Vector3<f64> {
        let (st, ct) = self.tilt.sin_cos();
        let (sa, ca) = self.azimuth.sin_cos();
        Vector3::new(st * ca, st * sa, ct)
    }

    fn check(&self, item: &'static str) -> Result<(), PlanningError> {
        if !self.tilt.is_finite() || !self.azimuth.is_finite() {
            return Err(PlanningError::NotFinite(item));
        }
        if !(self.tilt >= 0.0 && self.tilt < PI / 2.0) {
            return Err(PlanningError::BadCandidates(format!(
                "{item}: tilt {} rad is not in [0, π/2)",
                self.tilt
            )));
        }
        Ok(())
    }
}

/// The design criterion ([`doc::formats`](crate::doc::formats) `--criterion yaw|a|d`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Criterion {
    /// c-optimal: the yaw variance.
    #[default]
    Yaw,
    /// A-optimal: the sum of the roll, pitch and yaw variances.
    A,
    /// D-optimal: `−log det` of the information.
    D,
}

impl Criterion {
    /// Its name: `yaw`, `a` or `d`.
    pub fn name(&self) -> &'static str {
        match self {
            Criterion::Yaw => "yaw",
            Criterion::A => "a",
            Criterion::D => "d",
        }
    }
}

impl std::str::FromStr for Criterion {
    type Err = PlanningError;
    fn from_str(s: &str) -> Result<Self, PlanningError> {
        match s.to_ascii_lowercase().as_str() {
            "yaw" | "c" => Ok(Criterion::Yaw),
            "a" => Ok(Criterion::A),
            "d" => Ok(Criterion::D),
            other => Err(PlanningError::BadSetting {
                item: "criterion",
                reason: Box::new(Invalid::UnknownName {
                    given: other.to_string(),
                    choices: "yaw, a or d",
                }),
            }),
        }
    }
}

/// The noise and geometry the per-posture information needs (the proxy model of the
/// module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PostureModel {
    /// The nominal R_TI (the criterion's Euler Jacobian and `u_I = R_TI u_T`).
    pub r_ti: Rotation<T, I>,
    /// `Σ_δ`: covariance (rad²) of the transmitter's rotation from resection (left
    /// perturbation in T), the same at every posture.
    pub rotation_covariance: Matrix3<f64>,
    /// The inclinometer (its σ per axis, radians).
    pub inclinometer: Inclinometer,
    /// σ per axis of the mechanical adjustment's reading, radians.
    pub mechanical_sigma: f64,
}

impl PostureModel {
    /// The model of a rig: its R_TI (a noise-free draw), inclinometer and mechanical σ,
    /// and `Σ_δ` from the resection of a noise-free simulated plumb posture with the
    /// rig's declared noise.
    ///
    /// # Errors
    /// An invalid rig; a failed resection.
    pub fn from_rig(rig: &RigConfig) -> Result<Self, PlanningError> {
        let problem = exact::noise_free_problem(rig, &[Posture::new(0.0, 0.0)], false)?;
        let (problem, r_ti) = problem;
        let cov = problem.postures()[0].estimate.covariance;
        let inclinometer = Inclinometer {
            sigma: problem.reading_sigma(),
            ..rig.inclinometer
        };
        Self::new(
            r_ti,
            cov,
            inclinometer,
            problem.noise().mechanical_adjustment,
        )
    }

    /// A model from its parts.
    ///
    /// # Errors
    /// A non-finite or non-positive-semidefinite `Σ_δ`; a σ that is not positive and
    /// finite.
    pub fn new(
        r_ti: Rotation<T, I>,
        rotation_covariance: Matrix3<f64>,
        inclinometer: Inclinometer,
        mechanical_sigma: f64,
    ) -> Result<Self, PlanningError> {
        if rotation_covariance.iter().any(|x| !x.is_finite()) {
            return Err(PlanningError::NotFinite("rotation covariance"));
        }
        let e = rotation_covariance.symmetric_eigen().eigenvalues;
        if e.min() < -1e-12 * e.amax().max(1e-300) {
            return Err(PlanningError::BadSetting {
                item: "rotation covariance",
                reason: Box::new(Invalid::Lacks {
                    what: "",
                    property: "positive semidefinite",
                }),
            });
        }
        for (item, s) in [
            ("inclinometer sigma", inclinometer.sigma),
            ("mechanical sigma", mechanical_sigma),
        ] {
            if !s.is_finite() {
                return Err(PlanningError::NotFinite(item));
            }
            if !(s > 0.0) {
                return Err(PlanningError::BadSetting {
                    item,
                    reason: Box::new(Invalid::Breaks {
                        what: "",
                        value: s,
                        unit: "",
                        rule: "not a positive σ",
                    }),
                });
            }
        }
        Ok(Self {
            r_ti,
            rotation_covariance,
            inclinometer,
            mechanical_sigma,
        })
    }

    /// `M_c = D_cᵀ C_c⁻¹ D_c` of one posture, with a factor `A_c` (`A_c A_cᵀ = M_c`).
    ///
    /// # Errors
    /// A reading the inclinometer refuses (tilt beyond its range).
    pub fn information(&self, posture: &Posture) -> Result<Matrix3<f64>, PlanningError> {
        posture.check("posture")?;
        Ok(self
            .factor(&posture.u_t(), &self.rotation_covariance, None)?
            .0)
    }

    /// The information of the mechanical adjustment (`u_T = e_z` exact).
    pub fn mechanical_information(&self) -> Result<Matrix3<f64>, PlanningError> {
        Ok(self
            .factor(
                &Vector3::z(),
                &Matrix3::zeros(),
                Some(self.mechanical_sigma),
            )?
            .0)
    }

    /// The proxy σ (radians) of roll, pitch, yaw of R_TI calibrated from `postures`
    /// (with the mechanical adjustment if `mechanical`): `J (Σ_c M_c + M_ca)⁻¹ Jᵀ`, the
    /// per-posture model the design optimises (common errors left out).
    ///
    /// # Errors
    /// A bad posture; postures that do not determine R_TI.
    pub fn proxy_sigma(
        &self,
        postures: &[Posture],
        mechanical: bool,
    ) -> Result<EulerZyx, PlanningError> {
        let mut m = if mechanical {
            self.mechanical_information()?
        } else {
            Matrix3::zeros()
        };
        for p in postures {
            m += self.information(p)?;
        }
        let cov = m
            .try_inverse()
            .filter(|c| c.iter().all(|x| x.is_finite()))
            .ok_or(PlanningError::Undetermined("the postures' information"))?;
        euler_sigma(&self.r_ti, &cov).ok_or(PlanningError::Undetermined("the postures' covariance"))
    }

    fn factor(
        &self,
        u_t: &Vector3<f64>,
        sigma_delta: &Matrix3<f64>,
        reading_sigma: Option<f64>,
    ) -> Result<(Matrix3<f64>, Matrix3x2<f64>), PlanningError> {
        let r = self.r_ti.matrix();
        let u_i = r * u_t;
        let reading = TiltReading::new(u_i.x.asin(), u_i.y.asin());
        let inc = Inclinometer {
            sigma: reading_sigma.unwrap_or(self.inclinometer.sigma),
            ..self.inclinometer
        };
        let up = inc
            .up_vector(&reading)
            .map_err(|e| PlanningError::BadCandidates(format!("posture reading: {e}")))?;
        // The calibration's own misfit basis (B_c of the module docs).
        let b = crate::calibration::tangent_basis(&u_i);
        let s_ut = skew(u_t) * sigma_delta * skew(u_t).transpose();
        let cov3 = up.covariance + r * s_ut * r.transpose();
        let c: Matrix2<f64> = b.transpose() * cov3 * b;
        let d = -(b.transpose() * skew(&u_i));
        let chol = c.cholesky().ok_or(PlanningError::Undetermined(
            "a posture's misfit covariance is singular",
        ))?;
        // A = Dᵀ L⁻ᵀ: A Aᵀ = Dᵀ (L Lᵀ)⁻¹ D
        let linv = chol.l().try_inverse().ok_or(PlanningError::Undetermined(
            "a posture's misfit covariance is singular",
        ))?;
        let a: Matrix3x2<f64> = d.transpose() * linv.transpose();
        Ok((a * a.transpose(), a))
    }
}

/// What to plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// The largest tilt the stand reaches, radians, in (0, π/2).
    pub max_tilt: f64,
    /// N, the postures to propose (3..=1000).
    pub postures: usize,
    /// The criterion. Default yaw.
    pub criterion: Criterion,
    /// The candidates; empty for the grid of [`tilt_levels`](Self::tilt_levels) ×
    /// [`azimuths`](Self::azimuths). Each must have a tilt ≤ `max_tilt`.
    pub candidates: Vec<Posture>,
    /// Grid tilts `max · k / levels`, `k = 1..=levels`. Default 4.
    pub tilt_levels: usize,
    /// Grid azimuths `2π j / azimuths` (or, with [`allowed_azimuths`](Self::allowed_azimuths),
    /// those). Default 72 (5°).
    pub azimuths: usize,
    /// Azimuths the stand allows (radians); empty for the full circle.
    pub allowed_azimuths: Vec<f64>,
    /// Plan for a calibration with the mechanical adjustment. Default false.
    pub mechanical: bool,
    /// Postures already measured (their information is fixed).
    pub measured: Vec<Posture>,
}

impl PlanRequest {
    /// A request for `postures` postures up to `max_tilt` (radians), yaw criterion,
    /// the default grid.
    pub fn new(max_tilt: f64, postures: usize) -> Self {
        Self {
            max_tilt,
            postures,
            criterion: Criterion::Yaw,
            candidates: Vec::new(),
            tilt_levels: 4,
            azimuths: 72,
            allowed_azimuths: Vec::new(),
            mechanical: false,
            measured: Vec::new(),
        }
    }

    /// Checks the request.
    ///
    /// # Errors
    /// [`PlanningError::NotFinite`] for a NaN, [`PlanningError::BadMaxTilt`],
    /// [`PlanningError::BadPostureCount`], [`PlanningError::BadCandidates`].
    pub fn validate(&self) -> Result<(), PlanningError> {
        if !self.max_tilt.is_finite() {
            return Err(PlanningError::NotFinite("max tilt"));
        }
        if !(self.max_tilt > 0.0 && self.max_tilt < PI / 2.0) {
            return Err(PlanningError::BadMaxTilt(self.max_tilt));
        }
        if !(3..=1000).contains(&self.postures) {
            return Err(PlanningError::BadPostureCount(self.postures));
        }
        for c in &self.candidates {
            c.check("candidate")?;
            if c.tilt > self.max_tilt * (1.0 + 1e-12) {
                return Err(PlanningError::BadCandidates(format!(
                    "candidate tilt {} rad above the maximum {} rad",
                    c.tilt, self.max_tilt
                )));
            }
        }
        for m in &self.measured {
            m.check("measured posture")?;
        }
        if self.allowed_azimuths.iter().any(|a| !a.is_finite()) {
            return Err(PlanningError::NotFinite("allowed azimuth"));
        }
        if self.candidates.is_empty()
            && (self.tilt_levels == 0
                || (self.allowed_azimuths.is_empty() && self.azimuths < 3)
                || self.tilt_levels * self.azimuths.max(self.allowed_azimuths.len()) > 1_000_000)
        {
            return Err(PlanningError::BadCandidates(format!(
                "grid of {} tilts × {} azimuths: need ≥ 1 tilt, ≥ 3 azimuths, ≤ 10⁶ points",
                self.tilt_levels, self.azimuths
            )));
        }
        Ok(())
    }

    /// The candidate set: [`candidates`](Self::candidates), or the grid.
    pub fn candidate_set(&self) -> Vec<Posture> {
        if !self.candidates.is_empty() {
            return self.candidates.clone();
        }
        let az: Vec<f64> = if self.allowed_azimuths.is_empty() {
            (0..self.azimuths)
                .map(|j| TAU * j as f64 / self.azimuths as f64)
                .collect()
        } else {
            self.allowed_azimuths.clone()
        };
        (1..=self.tilt_levels)
            .flat_map(|k| {
                let t = self.max_tilt * k as f64 / self.tilt_levels as f64;
                az.iter().map(move |&a| Posture::new(t, a))
            })
            .collect()
    }
}

/// A posture plan: the N postures, the convex bound, the rounding's gap and the
/// predicted σ of the proxy model. The exact σ (common errors included) is
/// [`exact_sigma`] of [`postures`](Self::postures).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct PosturePlan {
    /// The criterion.
    pub criterion: Criterion,
    /// The N postures (repetitions possible).
    pub postures: Vec<Posture>,
    /// The candidates of the convex design.
    pub candidates: Vec<Posture>,
    /// The convex weights, one per candidate (sum 1).
    pub weights: Vec<f64>,
    /// The certified lower bound on `φ*` (rad² for yaw and A; `−log det` for D): the
    /// criterion at the convex weights minus the equivalence-theorem slack; no N-point
    /// design does better.
    pub bound: f64,
    /// The criterion at the convex weights (same units; ≥ `bound`).
    pub relaxed_value: f64,
    /// The criterion of the planned N postures (same units).
    pub value: f64,
    /// The optimality gap of the rounded and polished design (≥ 0; see the module docs).
    pub gap: f64,
    /// The gap of the efficient rounding alone, before the polish.
    pub rounding_gap: f64,
    /// Exchange moves made by the polish.
    pub exchanges: usize,
    /// `max_c g_c / Σ w g − 1` at the convex solution (≈ 0 at the optimum).
    pub kkt_violation: f64,
    /// Solver iterations (Clarabel's, or the multiplicative algorithm's).
    pub iterations: usize,
    /// The proxy model's 1σ of roll, pitch, yaw for the planned postures, radians.
    pub proxy_sigma: EulerZyx,
}

fn fixed_information(
    model: &PostureModel,
    measured: &[Posture],
    mechanical: bool,
) -> Result<Matrix3<f64>, PlanningError> {
    let mut f = Matrix3::zeros();
    if mechanical {
        f += model.mechanical_information()?;
    }
    for p in measured {
        f += model.information(p)?;
    }
    Ok(f)
}

/// The criterion's columns `c_k` (rows of the Euler Jacobian at R_TI).
fn criterion_columns(
    model: &PostureModel,
    criterion: Criterion,
) -> Result<Vec<Vector3<f64>>, PlanningError> {
    let j = model
        .r_ti
        .euler_zyx()
        .jacobian_left()
        .ok_or_else(|| PlanningError::BadSetting {
            item: "r_ti",
            reason: Box::new(Invalid::Required("at gimbal lock (pitch ±90°)")),
        })?;
    let row = |k: usize| j.row(k).transpose();
    Ok(match criterion {
        Criterion::Yaw => vec![row(2)],
        Criterion::A => vec![row(0), row(1), row(2)],
        Criterion::D => Vec::new(),
    })
}

/// Euler σ of a 3×3 covariance of δ at R_TI.
fn euler_sigma(r_ti: &Rotation<T, I>, cov: &Matrix3<f64>) -> Option<EulerZyx> {
    let j = r_ti.euler_zyx().jacobian_left()?;
    let v = j * cov * j.transpose();
    let d = [v[(0, 0)], v[(1, 1)], v[(2, 2)]];
    d.iter()
        .all(|x| x.is_finite() && *x >= 0.0)
        .then(|| EulerZyx::from_array(d.map(f64::sqrt)))
}

struct Prepared {
    candidates: Vec<Posture>,
    infos: Vec<Matrix3<f64>>,
    factors: Vec<Matrix3x2<f64>>,
    fixed: Matrix3<f64>,
    scale: f64,
    columns: Vec<Vector3<f64>>,
}

fn prepare(model: &PostureModel, req: &PlanRequest) -> Result<Prepared, PlanningError> {
    req.validate()?;
    let candidates = req.candidate_set();
    let mut infos = Vec::with_capacity(candidates.len());
    let mut factors = Vec::with_capacity(candidates.len());
    for p in &candidates {
        let (m, a) = model.factor(&p.u_t(), &model.rotation_covariance, None)?;
        infos.push(m);
        factors.push(a);
    }
    let fixed = fixed_information(model, &req.measured, req.mechanical)?;
    // scale: 1/σ_I² makes the information O(1)
    let scale = 1.0 / (model.inclinometer.sigma * model.inclinometer.sigma);
    let s = 1.0 / scale;
    let rs = s.sqrt();
    infos.iter_mut().for_each(|m| *m *= s);
    factors.iter_mut().for_each(|a| *a *= rs);
    Ok(Prepared {
        candidates,
        infos,
        factors,
        fixed: fixed * s,
        scale,
        columns: criterion_columns(model, req.criterion)?,
    })
}

/// Plans N postures: the convex design over the candidates, efficient rounding, the
/// exchange polish (see the module docs).
///
/// # Errors
/// An invalid request ([`PlanRequest::validate`]); candidates that do not determine
/// R_TI; a solver failure.
pub fn plan(model: &PostureModel, req: &PlanRequest) -> Result<PosturePlan, PlanningError> {
    let p = prepare(model, req)?;
    let design = Design {
        factors: &p.factors,
        infos: &p.infos,
        fixed: p.fixed,
        n: req.postures as f64,
        columns: p.columns.clone(),
        criterion: req.criterion,
    };
    // the candidates must determine R_TI
    let uniform = vec![1.0 / p.infos.len().max(1) as f64; p.infos.len()];
    if p.infos.is_empty() || design.value(&design.moment(&uniform)).is_none() {
        return Err(PlanningError::Undetermined(
            "singular information on the candidates",
        ));
    }
    let relaxed = design.solve()?;
    let mut points = design.round(&relaxed.weights, req.postures);
    let rounded = design
        .exact_value(&points)
        .ok_or(PlanningError::Undetermined(
            "the rounded design is singular",
        ))?;
    let exchanges = design.polish(&mut points);
    let value = design
        .exact_value(&points)
        .ok_or(PlanningError::Undetermined(
            "the polished design is singular",
        ))?;
    let gap = |v: f64| match req.criterion {
        Criterion::D => ((v - relaxed.bound) / 3.0).exp() - 1.0,
        _ => v / relaxed.bound - 1.0,
    };
    let mut m = p.fixed;
    for &c in &points {
        m += p.infos[c];
    }
    let cov = (m * p.scale)
        .try_inverse()
        .ok_or(PlanningError::Undetermined(
            "the planned design is singular",
        ))?;
    let proxy_sigma = euler_sigma(&model.r_ti, &cov).ok_or(PlanningError::Undetermined(
        "the planned design's covariance",
    ))?;
    let unscale = |v: f64| match req.criterion {
        Criterion::D => v - 3.0 * p.scale.ln(),
        _ => v / p.scale,
    };
    Ok(PosturePlan {
        criterion: req.criterion,
        postures: points.iter().map(|&c| p.candidates[c]).collect(),
        weights: relaxed.weights.clone(),
        bound: unscale(relaxed.bound),
        relaxed_value: unscale(relaxed.value),
        value: unscale(value),
        gap: gap(value),
        rounding_gap: gap(rounded),
        exchanges,
        kkt_violation: relaxed.kkt_violation,
        iterations: relaxed.iterations,
        proxy_sigma,
        candidates: p.candidates,
    })
}

/// Sequential mode: the next best posture given `req.measured` (and the mechanical
/// adjustment if `req.mechanical`), by the exact one-point search over the candidates
/// (`req.postures` is ignored beyond its check). Returns the posture and the proxy σ
/// after it is measured.
///
/// # Errors
/// An invalid request; no candidate that makes R_TI determined with the measured ones.
pub fn next_posture(
    model: &PostureModel,
    req: &PlanRequest,
) -> Result<(Posture, EulerZyx), PlanningError> {
    let p = prepare(model, req)?;
    let design = Design {
        factors: &p.factors,
        infos: &p.infos,
        fixed: p.fixed,
        n: 1.0,
        columns: p.columns.clone(),
        criterion: req.criterion,
    };
    let best = (0..p.infos.len())
        .filter_map(|c| design.exact_value(&[c]).map(|v| (c, v)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(PlanningError::Undetermined(
            "no candidate determines R_TI with the measured postures",
        ))?;
    let cov = ((p.fixed + p.infos[best.0]) * p.scale)
        .try_inverse()
        .ok_or(PlanningError::Undetermined("singular information"))?;
    let sigma = euler_sigma(&model.r_ti, &cov).ok_or(PlanningError::Undetermined(
        "the covariance after the next posture",
    ))?;
    Ok((p.candidates[best.0], sigma))
}
