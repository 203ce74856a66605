//! Monte Carlo study of the calibration of R_TI (paper section 5, figure 4;
//! [`doc::model`, "Monte Carlo"](crate::doc::model#monte-carlo)).
//!
//! For every posture count N, with and without the mechanical adjustment, each trial
//! draws every error source afresh ([`simulate`](super::simulate): the levelled plane —
//! hence the tilt of H — once per trial, common to its postures), runs resection of
//! every posture ([`CalibrationProblem::from_dataset`]), adds the tilt of H as a common
//! error ([`CalibrationProblem::with_horizontal_tilt`], with the rig's analytic
//! covariance), calibrates with each requested backend, and records the errors of the
//! ZYX roll, pitch and yaw of R_TI against the truth (differences wrapped to (−π, π]).
//!
//! Each row of the result gives the spread (sample standard deviation) and mean of
//! those errors, the mean σ the backend predicted, and the Cramér–Rao bound: the
//! covariance of the maximum-likelihood estimate of the same model evaluated at the
//! true R_TI for the trial's geometry (with the real noise levels and common errors),
//! averaged over trials.
//!
//! # Any backend
//! The built-in backends are chosen by [`MonteCarloConfig::backends`] (the closed
//! [`Backend`] enum); any other [`CalibrationBackend`] — one written outside the crate —
//! joins them through [`MonteCarloConfig::custom_backends`] (or the builder
//! [`MonteCarloConfig::with_backend`]), wrapped in a [`NamedBackend`]. Both kinds run on
//! the same trials by the same path ([`MonteCarloConfig::trial_backends`],
//! [`run_prepared_trial`]) and are told apart in the rows by a [`BackendId`]: the
//! built-in enum or the backend's [`name`](CalibrationBackend::name), which must be
//! unique in a run (it labels the CSV's rows).
//!
//! ```no_run
//! use std::sync::Arc;
//! use wmps::calibration::{Backend, Optimal};
//! use wmps::sim::montecarlo::{run, MonteCarloConfig};
//! // `Optimal` stands in for a user's backend here: any `CalibrationBackend` will do
//! // (it is labelled by its name, so not alongside the built-in `optimal` itself).
//! let cfg = MonteCarloConfig {
//!     backends: vec![Backend::Linear],
//!     trials: 200,
//!     ..MonteCarloConfig::default()
//! }
//! .with_backend(Arc::new(Optimal::default()));
//! let table = run(&cfg, &|_, _| {})?;
//! print!("{}", table.to_csv());
//! # Ok::<(), wmps::sim::SimError>(())
//! ```
//!
//! # Determinism
//! Trial `k` of cell `(N, mechanical)` draws from a [`ChaCha8Rng`] seeded by
//! [`trial_seed`]`(seed, N, mechanical, k)`; all backends of a trial see the same data.
//! Trials run in parallel (rayon) and are reduced in a fixed order, so a seed gives
//! bit-identical numbers whatever the thread count.

use super::rig::{RigConfig, RigSetup};
use super::SimError;
use crate::calibration::{
    calibrate, Backend, CalibrationBackend, CalibrationError, CalibrationProblem,
};
use crate::frames::{Rotation, I, T};
use nalgebra::Matrix3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
#[cfg(feature = "parallel")]
use rayon::prelude::*;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// Three angles (roll, pitch, yaw), radians: a spread, a mean or a σ of the ZYX Euler
/// angles of R_TI — the crate's one roll/pitch/yaw type, [`EulerZyx`](crate::frames::EulerZyx).
pub type Rpy = crate::frames::EulerZyx;

/// Which backend a row or outcome belongs to: a built-in one, or one supplied by the
/// user ([`NamedBackend::new`]), known by its [`name`](CalibrationBackend::name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BackendId {
    /// A built-in backend.
    BuiltIn(Backend),
    /// A user's backend, by its name.
    Custom(&'static str),
}

impl BackendId {
    /// The name used in the tables and the CSV: the built-in backend's
    /// ([`Backend::name`]) or the user's backend's.
    pub fn name(&self) -> &'static str {
        match self {
            BackendId::BuiltIn(b) => b.name(),
            BackendId::Custom(n) => n,
        }
    }
}

impl From<Backend> for BackendId {
    fn from(b: Backend) -> Self {
        BackendId::BuiltIn(b)
    }
}

impl PartialEq<Backend> for BackendId {
    fn eq(&self, other: &Backend) -> bool {
        *self == BackendId::BuiltIn(*other)
    }
}

impl std::fmt::Display for BackendId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A backend shared by the trials of a run, with the [`BackendId`] that labels its
/// rows: a built-in one ([`NamedBackend::built_in`], or `From<Backend>`) or any
/// [`CalibrationBackend`] ([`NamedBackend::new`]).
///
/// Two `NamedBackend`s are equal when their ids are and they share the same instance
/// (`Arc::ptr_eq`), so a cloned configuration equals its original.
#[derive(Clone)]
pub struct NamedBackend {
    id: BackendId,
    backend: Arc<dyn CalibrationBackend>,
}

impl NamedBackend {
    /// A user's backend, labelled by its [`name`](CalibrationBackend::name).
    pub fn new(backend: Arc<dyn CalibrationBackend>) -> Self {
        Self {
            id: BackendId::Custom(backend.name()),
            backend,
        }
    }

    /// A built-in backend with its default settings ([`Backend::instance`]).
    pub fn built_in(backend: Backend) -> Self {
        Self {
            id: BackendId::BuiltIn(backend),
            backend: Arc::from(backend.instance()),
        }
    }

    /// Its id.
    pub fn id(&self) -> BackendId {
        self.id
    }

    /// The backend itself.
    pub fn backend(&self) -> &dyn CalibrationBackend {
        self.backend.as_ref()
    }
}

impl From<Backend> for NamedBackend {
    fn from(b: Backend) -> Self {
        Self::built_in(b)
    }
}

impl std::fmt::Debug for NamedBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("NamedBackend").field(&self.id).finish()
    }
}

impl PartialEq for NamedBackend {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id && Arc::ptr_eq(&self.backend, &other.backend)
    }
}

/// What a trial needs of a backend: its label and the backend. Implemented by
/// [`NamedBackend`] and by the pairs `(Backend, Box<dyn CalibrationBackend>)` that
/// [`run_trial`] took before user backends were accepted.
pub trait TrialBackend: Sync {
    /// The label of its outcomes.
    fn id(&self) -> BackendId;
    /// The backend.
    fn backend(&self) -> &dyn CalibrationBackend;
}

impl TrialBackend for NamedBackend {
    fn id(&self) -> BackendId {
        self.id
    }
    fn backend(&self) -> &dyn CalibrationBackend {
        self.backend.as_ref()
    }
}

impl TrialBackend for (Backend, Box<dyn CalibrationBackend>) {
    fn id(&self) -> BackendId {
        BackendId::BuiltIn(self.0)
    }
    fn backend(&self) -> &dyn CalibrationBackend {
        self.1.as_ref()
    }
}

/// The settings of a Monte Carlo run.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloConfig {
    /// The rig (its `postures` and `mechanical` are overridden per cell). Default: the
    /// rig of [`doc::model`](crate::doc::model#monte-carlo) with the paper's noise.
    pub rig: RigConfig,
    /// The posture counts N. Default 4..=14 (the paper's figure 4).
    pub postures: Vec<usize>,
    /// With and/or without the mechanical adjustment. Default `[false, true]`.
    pub mechanical: Vec<bool>,
    /// The built-in backends, each run on the same trials. Default `[Optimal]`.
    pub backends: Vec<Backend>,
    /// Further backends, any [`CalibrationBackend`] (e.g. one written outside the
    /// crate), run on the same trials after the built-in ones, in this order. Default
    /// none. See [`with_backend`](Self::with_backend).
    pub custom_backends: Vec<NamedBackend>,
    /// Trials per (N, mechanical). Default 1000: the spread is then known to about
    /// 2 % (1/√(2M)).
    pub trials: usize,
    /// The seed. Default 2017 (the paper's year).
    pub seed: u64,
    /// Whether to evaluate the Cramér–Rao bound in each trial. Default true.
    pub crlb: bool,
}

impl Default for MonteCarloConfig {
    fn default() -> Self {
        Self {
            rig: RigConfig::default(),
            postures: (4..=14).collect(),
            mechanical: vec![false, true],
            backends: vec![Backend::Optimal],
            custom_backends: Vec::new(),
            trials: 1000,
            seed: 2017,
            crlb: true,
        }
    }
}

impl MonteCarloConfig {
    /// Adds a user's backend (to [`custom_backends`](Self::custom_backends)), labelled by
    /// its name.
    pub fn with_backend(mut self, backend: Arc<dyn CalibrationBackend>) -> Self {
        self.custom_backends.push(NamedBackend::new(backend));
        self
    }

    /// Every backend of the run, in the order of the rows: the built-in ones
    /// ([`backends`](Self::backends), with their default settings), then
    /// [`custom_backends`](Self::custom_backends).
    pub fn trial_backends(&self) -> Vec<NamedBackend> {
        self.backends
            .iter()
            .map(|&b| NamedBackend::built_in(b))
            .chain(self.custom_backends.iter().cloned())
            .collect()
    }

    /// Checks the settings.
    ///
    /// # Errors
    /// [`SimError::BadConfig`] naming the setting: no posture counts, or one below 3 or
    /// above 1000; no backend; two backends of the same name (built-in or custom: the
    /// name labels the rows); no mechanical choice; fewer than 2 or more than 10⁹
    /// trials; an invalid rig.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.postures.is_empty() {
            return Err(SimError::config("montecarlo.postures", "no posture count"));
        }
        if let Some(&n) = self.postures.iter().find(|&&n| !(3..=1000).contains(&n)) {
            return Err(SimError::config(
                "montecarlo.postures",
                format!("{n} postures: must lie in 3..=1000"),
            ));
        }
        if self.backends.is_empty() && self.custom_backends.is_empty() {
            return Err(SimError::config("montecarlo.backends", "no backend"));
        }
        let names: Vec<&'static str> = self
            .backends
            .iter()
            .map(|b| b.name())
            .chain(self.custom_backends.iter().map(|b| b.id().name()))
            .collect();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(SimError::config(
                    "montecarlo.backends",
                    format!("two backends named \"{n}\": the name labels the rows"),
                ));
            }
        }
        if self.mechanical.is_empty() {
            return Err(SimError::config(
                "montecarlo.mechanical",
                "neither with nor without the mechanical adjustment",
            ));
        }
        if !(2..=1_000_000_000).contains(&self.trials) {
            return Err(SimError::config(
                "montecarlo.trials",
                format!(
                    "{} trials: at least 2 are needed for a spread, at most 10⁹",
                    self.trials
                ),
            ));
        }
        self.rig.validate()
    }
}

/// One row of the table: one (N, mechanical, backend).
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloRow {
    /// N, the number of postures.
    pub postures: usize,
    /// With the mechanical adjustment.
    pub mechanical: bool,
    /// The backend (compares equal to a [`Backend`] for a built-in one).
    pub backend: BackendId,
    /// Trials that produced an estimate.
    pub trials: usize,
    /// Trials that failed (simulation, resection or this backend).
    pub failures: usize,
    /// The first failure, if any (its `Display`: `"trial k: reason"`, k counted from
    /// 0, the index of [`trial_seed`]).
    pub first_failure: Option<FirstFailure>,
    /// Mean error (estimate − truth) of roll, pitch, yaw, radians.
    pub mean: Rpy,
    /// Sample standard deviation of the errors, radians.
    pub std: Rpy,
    /// The rms of the σ the backend predicted, `√(mean σ²)`, radians — comparable with
    /// the spread over trials of varying geometry (`None` for a backend without
    /// covariance).
    pub mean_sigma: Option<Rpy>,
    /// The Cramér–Rao bound (1σ, radians) of the calibration model: `√` of the
    /// trial-averaged variances of the ML estimate at the truth, with the errors the
    /// problem declares (scan angles, readings, targets as independent σ, the tilt of
    /// H). It treats the tilt of H and the levelled targets' errors as independent,
    /// which the simulated physics correlates; the spreads show the difference is
    /// small. `None` when not computed.
    pub crlb: Option<Rpy>,
}

/// The result of [`run`]: one row per (N, mechanical, backend), in the order N,
/// then mechanical (as configured), then backend.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloTable {
    /// The rows.
    pub rows: Vec<MonteCarloRow>,
    /// The seed used.
    pub seed: u64,
}

/// The CSV header of [`doc::formats`](crate::doc::formats#monte-carlo-table).
pub const CSV_HEADER: &str =
    "postures,mechanical,backend,trials,std_roll,std_pitch,std_yaw,crlb_roll,crlb_pitch,crlb_yaw";

impl MonteCarloTable {
    /// The row of `(postures, mechanical, backend)`; `backend` a [`Backend`] or a
    /// [`BackendId`].
    pub fn row(
        &self,
        postures: usize,
        mechanical: bool,
        backend: impl Into<BackendId>,
    ) -> Option<&MonteCarloRow> {
        let backend = backend.into();
        self.rows
            .iter()
            .find(|r| r.postures == postures && r.mechanical == mechanical && r.backend == backend)
    }

    /// The table as aligned text (arc-seconds): N, mechanical, backend, trials, the
    /// spreads, the mean predicted σ (`-` where the backend gives none) and the bound.
    pub fn to_text(&self) -> String {
        let mut s = String::from(
            " N  mech   backend      trials   spread roll  pitch     yaw   σ roll  pitch     yaw   CRLB roll  pitch     yaw\n",
        );
        let f = |v: Option<Rpy>| match v {
            Some(v) => {
                let v = v.to_arcsec();
                format!("{:>7.3} {:>6.3} {:>7.2}", v.roll, v.pitch, v.yaw)
            }
            None => format!("{:>7} {:>6} {:>7}", "-", "-", "-"),
        };
        for r in &self.rows {
            let _ = writeln!(
                s,
                "{:>2}  {:<5}  {:<11} {:>6}   {}   {}   {}",
                r.postures,
                r.mechanical,
                r.backend.name(),
                r.trials,
                f(Some(r.std)),
                f(r.mean_sigma),
                f(r.crlb)
            );
        }
        s
    }

    /// The table as the CSV of [`doc::formats`](crate::doc::formats#monte-carlo-table): header [`CSV_HEADER`], one row per
    /// (N, mechanical, backend), angles in arc-seconds; an empty field where the bound
    /// was not computed.
    pub fn to_csv(&self) -> String {
        let mut s = String::new();
        s.push_str(CSV_HEADER);
        s.push('\n');
        for r in &self.rows {
            let std = r.std.to_arcsec();
            let _ = write!(
                s,
                "{},{},{},{},{:.6},{:.6},{:.6}",
                r.postures,
                r.mechanical,
                r.backend.name(),
                r.trials,
                std.roll,
                std.pitch,
                std.yaw
            );
            match r.crlb {
                Some(c) => {
                    let c = c.to_arcsec();
                    let _ = writeln!(s, ",{:.6},{:.6},{:.6}", c.roll, c.pitch, c.yaw);
                }
                None => s.push_str(",,,\n"),
            }
        }
        s
    }
}

/// The paper's three findings (section 5) as one backend's rows show them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Findings {
    /// The backend.
    pub backend: BackendId,
    /// Per angle (roll, pitch, yaw): the spread at the largest N is below the spread
    /// at the smallest N, with and without the adjustment alike ("all three shrink as
    /// N grows").
    pub shrinks_with_n: [bool; 3],
    /// Yaw's spread is the largest of the three in every row ("yaw is largest").
    pub yaw_largest: bool,
    /// Per angle: for how many N the spread with the adjustment is below the spread
    /// without it ("the mechanical adjustment makes all three smaller").
    pub mechanical_helps: [usize; 3],
    /// For how many N both settings were run (the denominator of
    /// [`mechanical_helps`](Self::mechanical_helps)).
    pub compared: usize,
}

impl std::fmt::Display for Findings {
    /// One line: "spreads shrink with N (roll/pitch/yaw): yes/yes/yes; yaw largest: yes;
    /// smaller with the mechanical adjustment at a/b/c of n N".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let yn = |b: bool| if b { "yes" } else { "no" };
        write!(
            f,
            "spreads shrink with N (roll/pitch/yaw): {}/{}/{}; yaw largest: {}; smaller with the mechanical adjustment at {}/{}/{} of {} N",
            yn(self.shrinks_with_n[0]),
            yn(self.shrinks_with_n[1]),
            yn(self.shrinks_with_n[2]),
            yn(self.yaw_largest),
            self.mechanical_helps[0],
            self.mechanical_helps[1],
            self.mechanical_helps[2],
            self.compared
        )
    }
}

impl MonteCarloTable {
    /// The paper's findings for `backend` (a [`Backend`] or a [`BackendId`]; `None`
    /// without rows for it). Spreads are compared as they are, without a statistical
    /// margin: read them beside the table.
    pub fn findings(&self, backend: impl Into<BackendId>) -> Option<Findings> {
        let backend = backend.into();
        let rows: Vec<&MonteCarloRow> = self
            .rows
            .iter()
            .filter(|r| r.backend == backend && r.trials >= 2)
            .collect();
        if rows.is_empty() {
            return None;
        }
        let mut shrinks = [true; 3];
        for mech in [false, true] {
            let mut these: Vec<&&MonteCarloRow> =
                rows.iter().filter(|r| r.mechanical == mech).collect();
            these.sort_by_key(|r| r.postures);
            if let (Some(first), Some(last)) = (these.first(), these.last()) {
                if first.postures < last.postures {
                    for (k, s) in shrinks.iter_mut().enumerate() {
                        *s &= last.std.to_array()[k] < first.std.to_array()[k];
                    }
                }
            }
        }
        let yaw_largest = rows
            .iter()
            .all(|r| r.std.yaw > r.std.roll && r.std.yaw > r.std.pitch);
        let mut helps = [0usize; 3];
        let mut compared = 0;
        for r in rows.iter().filter(|r| r.mechanical) {
            if let Some(o) = rows
                .iter()
                .find(|o| !o.mechanical && o.postures == r.postures)
            {
                compared += 1;
                for (k, h) in helps.iter_mut().enumerate() {
                    if r.std.to_array()[k] < o.std.to_array()[k] {
                        *h += 1;
                    }
                }
            }
        }
        Some(Findings {
            backend,
            shrinks_with_n: shrinks,
            yaw_largest,
            mechanical_helps: helps,
            compared,
        })
    }
}

/// The seed of trial `trial` of cell `(postures, mechanical)`: SplitMix64 mixing of
/// the seed, N and the trial number, so neighbouring trials and cells get unrelated
/// streams. `mechanical` is deliberately left out: the rig draws the mechanical reading
/// last, so trial k with and without the adjustment sees the same targets, postures and
/// readings — a paired comparison, whose difference is not swamped by sampling noise.
pub fn trial_seed(seed: u64, postures: usize, mechanical: bool, trial: usize) -> u64 {
    let _ = mechanical;
    let mut h = splitmix(seed ^ 0x5745_4d50_5331_3730); // "WEMPS170"
    h = splitmix(h ^ postures as u64);
    splitmix(h ^ trial as u64)
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

pub use crate::linalg::wrap_angle;

/// The errors of one estimate: ZYX Euler angles of `estimate` minus those of `truth`,
/// wrapped.
pub fn euler_errors(estimate: &Rotation<T, I>, truth: &Rotation<T, I>) -> Rpy {
    let e = estimate.euler_zyx();
    let t = truth.euler_zyx();
    Rpy::new(
        wrap_angle(e.roll - t.roll),
        wrap_angle(e.pitch - t.pitch),
        wrap_angle(e.yaw - t.yaw),
    )
}

/// What one backend gave in one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct BackendOutcome {
    /// The backend.
    pub backend: BackendId,
    /// The errors (estimate − truth), or why the backend failed.
    pub result: Result<BackendEstimate, CalibrationError>,
}

/// Why a trial, or one backend in it, gave no estimate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrialFailure {
    /// The simulation of the trial failed.
    #[error("simulation: {0}")]
    Simulation(SimError),
    /// Building the calibration problem failed (resection of a posture, the tilt of H).
    #[error("resection: {0}")]
    Resection(CalibrationError),
    /// The backend failed on the trial's problem.
    #[error("{0}")]
    Backend(CalibrationError),
    /// The trial has no outcome for the backend.
    #[error("no outcome")]
    NoOutcome,
}

/// The first failing trial of a row ([`MonteCarloRow::first_failure`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trial {trial}: {failure}")]
#[non_exhaustive]
pub struct FirstFailure {
    /// The trial, counted from 0 (the index of [`trial_seed`]).
    pub trial: usize,
    /// Why it failed.
    pub failure: TrialFailure,
}

/// One backend's estimate in one trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackendEstimate {
    /// Estimate − truth of roll, pitch, yaw (wrapped), radians.
    pub error: Rpy,
    /// The σ the backend predicted, if it gives one.
    pub sigma: Option<Rpy>,
}

/// One trial: each backend's outcome and the Cramér–Rao variances.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialOutcome {
    /// Per backend, in the order requested; empty if the trial itself failed.
    pub backends: Vec<BackendOutcome>,
    /// Variances (rad²) of roll, pitch, yaw of the ML estimate at the truth, if
    /// computed.
    pub crlb_variance: Option<Rpy>,
    /// Why the trial failed before any backend ran (simulation or resection).
    pub failure: Option<TrialFailure>,
}

/// Runs one trial: simulates `rig` from `seed`, resects, adds the tilt of H, and
/// calibrates with each backend — any [`TrialBackend`]: [`NamedBackend`]s (built-in or
/// the user's, e.g. [`MonteCarloConfig::trial_backends`]) or
/// `(Backend, Box<dyn CalibrationBackend>)` pairs.
///
/// Failures of a backend are recorded in the outcome, not returned: an `Err` is only
/// for an invalid configuration.
///
/// # Errors
/// [`SimError::BadConfig`] for an invalid rig.
pub fn run_trial(
    rig: &RigConfig,
    backends: &[impl TrialBackend],
    seed: u64,
    crlb: bool,
) -> Result<TrialOutcome, SimError> {
    Ok(run_prepared_trial(
        &Arc::new(RigSetup::new(rig)?),
        backends,
        seed,
        crlb,
    ))
}

/// [`run_trial`] on a rig checked and prepared once ([`RigSetup::new`]): what [`run`]
/// does for every trial of a cell. The same seed gives the same outcome as
/// [`run_trial`].
pub fn run_prepared_trial(
    setup: &Arc<RigSetup>,
    backends: &[impl TrialBackend],
    seed: u64,
    crlb: bool,
) -> TrialOutcome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let fail = |failure: TrialFailure| TrialOutcome {
        backends: Vec::new(),
        crlb_variance: None,
        failure: Some(failure),
    };
    let mut sim = match setup.simulate(&mut rng) {
        Ok(s) => s,
        Err(e) => return fail(TrialFailure::Simulation(e)),
    };
    // The tilt of H enters once, with the rig's analytic covariance: not also as the
    // isotropic σ the dataset declares (`from_dataset` would add that one too).
    sim.dataset.noise.horizontal_frame = 0.0;
    let problem = match CalibrationProblem::from_dataset(&sim.dataset)
        .and_then(|p| p.with_horizontal_tilt(&sim.horizontal_tilt_covariance))
    {
        Ok(p) => p,
        Err(e) => return fail(TrialFailure::Resection(e)),
    };
    let truth = sim.truth.r_ti;
    let outcomes = backends
        .iter()
        .map(|b| BackendOutcome {
            backend: b.id(),
            result: calibrate(&problem, b.backend()).map(|rep| BackendEstimate {
                error: euler_errors(&rep.rotation, &truth),
                sigma: rep.sigma.map(|s| Rpy::new(s.roll, s.pitch, s.yaw)),
            }),
        })
        .collect();
    let crlb_variance = if crlb {
        crlb_covariance(&problem, &truth)
            .ok()
            .and_then(|c| euler_variances(&truth, &c))
    } else {
        None
    };
    TrialOutcome {
        backends: outcomes,
        crlb_variance,
        failure: None,
    }
}

/// Variances of the Euler angles of `r` from the covariance of its left perturbation.
fn euler_variances(r: &Rotation<T, I>, c: &Matrix3<f64>) -> Option<Rpy> {
    let j = r.euler_zyx().jacobian_left()?;
    let v = j * c * j.transpose();
    let d = [v[(0, 0)], v[(1, 1)], v[(2, 2)]];
    d.iter()
        .all(|x| x.is_finite() && *x >= 0.0)
        .then(|| Rpy::from_array(d))
}

/// The covariance of the ML estimate of `problem` evaluated at `r_ti`: with the true
/// rotation and the trial's geometry and noise, the Cramér–Rao bound of the model.
fn crlb_covariance(
    problem: &CalibrationProblem,
    r_ti: &Rotation<T, I>,
) -> Result<Matrix3<f64>, CalibrationError> {
    crate::calibration::backends::optimal::covariance_at(problem, r_ti)
}

/// Runs the Monte Carlo study on all cores (rayon's current pool), calling
/// `progress(done, total)` after every trial (from worker threads; `total` = number of
/// posture counts × mechanical choices × trials).
///
/// ```no_run
/// use wmps::sim::montecarlo::{run, MonteCarloConfig};
/// let cfg = MonteCarloConfig { trials: 200, ..MonteCarloConfig::default() };
/// let table = run(&cfg, &|_, _| {})?;
/// print!("{}", table.to_csv());
/// # Ok::<(), wmps::sim::SimError>(())
/// ```
///
/// # Errors
/// An invalid configuration ([`MonteCarloConfig::validate`]). Failing trials are
/// counted in [`MonteCarloRow::failures`], not returned.
pub fn run(
    config: &MonteCarloConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MonteCarloTable, SimError> {
    config.validate()?;
    let instances = config.trial_backends();
    let cells: Vec<(usize, bool)> = config
        .postures
        .iter()
        .flat_map(|&n| config.mechanical.iter().map(move |&m| (n, m)))
        .collect();
    let rigs: Vec<Arc<RigSetup>> = cells
        .iter()
        .map(|&(n, m)| {
            RigSetup::new(&config.rig.clone().with_postures(n).with_mechanical(m)).map(Arc::new)
        })
        .collect::<Result<_, _>>()?;
    let m = config.trials;
    let total = cells
        .len()
        .checked_mul(m)
        .ok_or_else(|| SimError::config("montecarlo.trials", "too many trials in all"))?;
    let nb = instances.len();
    let mut acc: Vec<CellAccumulator> =
        (0..cells.len()).map(|_| CellAccumulator::new(nb)).collect();
    let done = AtomicUsize::new(0);
    // Trials run in parallel chunk by chunk (bounded memory) and are folded into the
    // accumulators sequentially, in trial order: the result does not depend on the
    // thread count.
    let mut start = 0usize;
    while start < total {
        let end = (start + CHUNK).min(total);
        #[cfg(feature = "parallel")]
        let trials = (start..end).into_par_iter().with_min_len(16);
        #[cfg(not(feature = "parallel"))]
        let trials = start..end;
        let outcomes: Vec<TrialOutcome> = trials
            .map(|i| {
                let (c, k) = (i / m, i % m);
                let (n, mech) = cells[c];
                let r = run_prepared_trial(
                    &rigs[c],
                    &instances,
                    trial_seed(config.seed, n, mech, k),
                    config.crlb,
                );
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress(d, total);
                r
            })
            .collect();
        for (i, o) in (start..end).zip(outcomes) {
            acc[i / m].add(&o, i % m);
        }
        start = end;
    }
    let mut rows = Vec::with_capacity(cells.len() * nb);
    for (a, &(n, mech)) in acc.into_iter().zip(&cells) {
        let crlb = (a.crlb_count > 0)
            .then(|| Rpy::from_array(a.crlb_sum.map(|s| (s / a.crlb_count as f64).sqrt())));
        for (b, ba) in instances.iter().zip(a.backends) {
            let mean_sigma = (ba.errors.n > 0 && ba.sigma_count == ba.errors.n)
                .then(|| Rpy::from_array(ba.sigma_sum.map(|x| (x / ba.sigma_count as f64).sqrt())));
            rows.push(MonteCarloRow {
                postures: n,
                mechanical: mech,
                backend: b.id(),
                trials: ba.errors.n,
                failures: ba.failures,
                first_failure: ba.first_failure,
                mean: Rpy::from_array(ba.errors.mean()),
                std: Rpy::from_array(ba.errors.std()),
                mean_sigma,
                crlb,
            });
        }
    }
    Ok(MonteCarloTable {
        rows,
        seed: config.seed,
    })
}

/// Trials computed in parallel before being folded into the accumulators.
const CHUNK: usize = 4096;

/// Running mean and sum of squared deviations (Welford) of three components, folded in
/// a fixed order.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    n: usize,
    mean: [f64; 3],
    m2: [f64; 3],
}

impl Moments {
    fn add(&mut self, v: [f64; 3]) {
        self.n += 1;
        let n = self.n as f64;
        for ((x, mean), m2) in v.iter().zip(&mut self.mean).zip(&mut self.m2) {
            let d = x - *mean;
            *mean += d / n;
            *m2 += d * (x - *mean);
        }
    }
    /// The mean; NaN without values.
    fn mean(&self) -> [f64; 3] {
        if self.n == 0 {
            [f64::NAN; 3]
        } else {
            self.mean
        }
    }
    /// The sample standard deviation; NaN with fewer than two values.
    fn std(&self) -> [f64; 3] {
        if self.n < 2 {
            [f64::NAN; 3]
        } else {
            self.m2.map(|s| (s / (self.n - 1) as f64).sqrt())
        }
    }
}

#[derive(Debug, Default)]
struct BackendAccumulator {
    errors: Moments,
    sigma_sum: [f64; 3],
    sigma_count: usize,
    failures: usize,
    first_failure: Option<FirstFailure>,
}

#[derive(Debug)]
struct CellAccumulator {
    backends: Vec<BackendAccumulator>,
    crlb_sum: [f64; 3],
    crlb_count: usize,
}

impl CellAccumulator {
    fn new(backends: usize) -> Self {
        Self {
            backends: (0..backends)
                .map(|_| BackendAccumulator::default())
                .collect(),
            crlb_sum: [0.0; 3],
            crlb_count: 0,
        }
    }

    fn add(&mut self, t: &TrialOutcome, trial: usize) {
        if let Some(v) = t.crlb_variance {
            for (s, x) in self.crlb_sum.iter_mut().zip(v.to_array()) {
                *s += x;
            }
            self.crlb_count += 1;
        }
        for (bi, ba) in self.backends.iter_mut().enumerate() {
            let estimate = match (&t.failure, t.backends.get(bi)) {
                (None, Some(BackendOutcome { result: Ok(e), .. })) => Some(e),
                _ => None,
            };
            match estimate {
                Some(e) => {
                    ba.errors.add(e.error.to_array());
                    if let Some(s) = e.sigma {
                        // σ² is summed: the pooled spread over varying geometry is
                        // √E[σ²], the same way the bound is averaged.
                        for (a, x) in ba.sigma_sum.iter_mut().zip(s.to_array()) {
                            *a += x * x;
                        }
                        ba.sigma_count += 1;
                    }
                }
                None => {
                    ba.failures += 1;
                    if ba.first_failure.is_none() {
                        let failure = match (&t.failure, t.backends.get(bi)) {
                            (Some(f), _) => f.clone(),
                            (None, Some(BackendOutcome { result: Err(e), .. })) => {
                                TrialFailure::Backend(e.clone())
                            }
                            _ => TrialFailure::NoOutcome,
                        };
                        ba.first_failure = Some(FirstFailure { trial, failure });
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{PI, TAU};

    #[test]
    fn wrap_is_in_range() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.1) - 0.1).abs() < 1e-15);
        assert!((wrap_angle(TAU - 0.1) + 0.1).abs() < 1e-12);
    }

    #[test]
    fn mean_and_sample_std() {
        let mut m = Moments::default();
        assert!(m.mean()[0].is_nan() && m.std()[0].is_nan());
        m.add([1.0, 2.0, 3.0]);
        assert_eq!(m.mean(), [1.0, 2.0, 3.0]);
        assert!(m.std()[0].is_nan());
        m.add([3.0, 2.0, 5.0]);
        assert_eq!(m.mean(), [2.0, 2.0, 4.0]);
        let s = m.std();
        assert!((s[0] - 2f64.sqrt()).abs() < 1e-15 && s[1] == 0.0);
    }

    #[test]
    fn seeds_differ_but_pair_the_mechanical_settings() {
        let a = trial_seed(1, 4, false, 0);
        // paired: the same draws with and without the adjustment
        assert_eq!(a, trial_seed(1, 4, true, 0));
        assert_ne!(a, trial_seed(1, 5, false, 0));
        assert_ne!(a, trial_seed(1, 4, false, 1));
        assert_ne!(a, trial_seed(2, 4, false, 0));
    }
}
