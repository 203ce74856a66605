//! Network orientation (bundle adjustment) of rotary-laser transmitters, with tilt
//! sensors as vertical constraints (issue 13; [`doc::model`, "Network orientation"](crate::doc::model#network-orientation)).
//!
//! # Model
//! Unknowns: the poses `p_T = R_HT,j p_H + t_HT,j` of the `M` transmitters and the
//! positions `p_H,k` of the `K` points. Observations, each weighted by its σ:
//!
//! ```text
//!   scan angle     θ_jkm = θ_m(R_j p_k + t_j)          (any SweepModel, σ_θ)
//!   scale bar      L_kl  = ‖p_k − p_l‖                  (σ_L)
//!   control        c_k,a = p_k,a   for each given axis a (σ_a)
//!   tilt reading   u_S,j = R_TS,j R_HT,j e_z            (its covariance, + R_TS's)
//! ```
//!
//! A scan-angle residual is `wrap(θ̂ − θ)` in `(−π, π]`; a tilt residual is projected on
//! the plane orthogonal to the observed `u_S` (two components, whitened by the
//! covariance there, which is rank 2): a bad sensor shows in its residuals rather than
//! being forced. The poses are updated by the crate's left perturbation on SE(3),
//! `(R, t) ⊞ (δ, ε) = (exp([δ]×) R, t + ε)` (δ in T), the points additively.
//!
//! # Solver
//! Levenberg–Marquardt with the points eliminated. Points joined by scale bars form a
//! rigid *group* (a bar couples its two ends) and are eliminated together: a group of
//! `n` points has a `3n × 3n` block `U` (3×3 for a free point, 6×6 for the two ends of
//! a bar), so the normal matrix is
//!
//! ```text
//!   [ A   W ] [Δc]     [b_c]            S = A − Σ_g W_g U_g⁻¹ W_gᵀ   (6M × 6M)
//!   [ Wᵀ  U ] [Δp] = − [b_p]    ⇒       S Δc = −(b_c − Σ_g W_g U_g⁻¹ b_p)
//!                                       Δp_g = −U_g⁻¹ (b_p,g + W_gᵀ Δc)
//! ```
//!
//! `A` is block diagonal (every observation involves one transmitter). The reduced
//! camera system `S` is solved dense (Cholesky after Jacobi scaling, refused below a
//! scaled pivot of 1e-12): its size is `6M`, 48 for eight transmitters, so the cost of
//! an iteration is linear in the number of points (the groups are linearised and
//! eliminated in parallel; only the upper blocks of each group's `W U⁻¹ Wᵀ` are
//! formed). A sparse solve of `S` for networks of hundreds of transmitters is not
//! implemented.
//!
//! The crate's engine [`lsq::solve`](crate::lsq::solve) takes a `LeastSquares<D>` with a
//! compile-time dimension `D`; a network's dimension (`6M`, and `6M + 3K` before the
//! reduction) is known only at run time, so the iterations are driven here with the
//! engine's [`Options`] (iteration limit, initial and maximum
//! damping, step and cost tolerances) and its [`Termination`](crate::Termination): Marquardt's damping
//! `λ diag(N)` on both blocks before the reduction, Nielsen's update of λ, the gain
//! ratio against the model cost `‖r + JΔ‖²` (acceptance above 1e-4). The step size
//! compared with `step_tolerance` is `max(|δ|∞, |ε|∞ / ℓ, |Δp|∞ / ℓ)`, ℓ the rms
//! distance of the points from their centroid.
//!
//! # Datum (exactly how it is imposed)
//! Without tilt sensors the network has 7 free degrees of freedom (translation,
//! rotation, scale); with a tilt sensor on at least one transmitter gravity fixes two
//! rotations and 5 remain (translation, heading, scale). Scale bars or control points
//! always give the scale (the fans' millimetre offsets do not, usefully).
//! - [`Datum::Control`]: the control points are weighted observations in H; nothing is
//!   held. They must fix what gravity does not (with tilt sensors the control frame
//!   must have z up). A deficient control gives [`OrientError::Datum`].
//! - [`Datum::Transmitter`]: without tilt sensors its six pose parameters are held at
//!   `R_HT = I`, `t_HT = 0` (removed from the unknowns); H is its frame. With tilt
//!   sensors its translation is held at `t_HT = 0` and its rotation may change only
//!   by tilting: the step is restricted to `ε = 0`, `δ ⊥ u_T` (`u_T = R_HT e_z`, two
//!   unknowns remain), and after every step the whole network is turned about z_H so
//!   that the transmitter's x_T, seen in H, has no y component (a pure gauge move, no
//!   residual changes): H has z up, its origin at the transmitter's centre and x_H the
//!   horizontal direction of its x_T.
//! - [`Datum::Free`]: inner constraints on the transmitter poses. The gauge directions
//!   `G` (three translations of H, and its three rotations — only the one about z_H
//!   with tilt sensors) are written in the metric `ℓ²|δ|² + |ε|²`; each step solves
//!   `(S̃ + k G Gᵀ) Δ̃ = −g̃` and is projected orthogonal to `G`, so the poses move by
//!   the least (minimum-trace) amount relative to the start, and the covariance is the
//!   pseudo-inverse `S̃⁺ = (S̃ + k G Gᵀ)⁻¹ − G Gᵀ / k` (minimum trace of the poses'
//!   covariance in that metric). Control points are refused with this datum.
//!
//! # Start (no guess from the user)
//! 1. Each transmitter's two fan planes at the observed angles
//!    ([`local_plane`](crate::sensors::SweepModel::local_plane)) meet in a line through
//!    (within millimetres of) its centre: a bearing `b` to the point, on the fans' side.
//! 2. The two transmitters with the most common bearings give the relative orientation
//!    from the epipolar constraint `b_jᵀ [t]× R b_i = 0` (eight-point algorithm on the
//!    9×9 moment matrix, its smallest eigenvector; the nearest essential matrix; of its
//!    four decompositions the one that puts the points in front of both). At least
//!    [`MIN_COMMON_POINTS`]; refused below [`MIN_RELATIVE_CONDITIONING`] (points in a
//!    plane, coincident transmitters). When both have tilt sensors, gravity is used
//!    first: in frames levelled by their readings `p_Lj = R_z(ψ) p_Li + t_L` has three
//!    unknowns; for each heading ψ the constraint `t_L · (R_z(ψ) b_i × b_j) = 0` is
//!    linear in `t_L` (the smallest eigenvector of its 3×3 moment matrix), and ψ
//!    minimises that eigenvalue (a scan of 720 headings, local minima refined; the
//!    candidate that puts the points in front of both). It stays well conditioned for
//!    (nearly) planar points, where the eight-point algorithm is refused; it is refused
//!    below a median parallax of [`MIN_PARALLAX`] (coincident transmitters), and the
//!    eight-point algorithm is the fallback (the levelled start's reason is reported
//!    when both fail).
//! 3. Points seen by both are intersected ([`locate`](crate::network::locate)), the
//!    scale is taken from the median ratio of the scale bars located (or a similarity
//!    to three control points), and the other transmitters are resected
//!    ([`resect`](crate::network::resect)) outward, most located points first, with
//!    more points intersected after each.
//! 4. The datum: a similarity to the control points; the datum transmitter's frame
//!    (levelled by the mean vertical of the tilt readings, x_H from its x_T); for a free
//!    network the first transmitter of the pair (levelled likewise).
//!
//! # Gross errors
//! After each adjustment every used observation is tested (data snooping of every
//! kind): scan angles, scale bars, control coordinates, each by its standardised
//! residual `w = v / σ_v` (`σ_v² = σ² r_i`, `r_i = 1 − (J N⁻¹ Jᵀ)_ii` its redundancy
//! number, from the pose covariance, the group's covariance and their cross terms —
//! per observation through the Schur structure, never the dense `Q_v`), and each tilt
//! reading as a block, `T = vᵀ Q_v⁻¹ v` with `Q_v = I − J Σ_δ Jᵀ` (whitened, 2×2),
//! against χ² with 2 degrees of freedom. One significance for the whole search
//! ([`OrientOptions::tests`]): Šidák's per-test level `α₀ = 1 − (1 − α)^{1/m}` over
//! the `m` tests ([`item_critical`], `k₁ = χ²_{1, 1−α₀}`, `k₂ = χ²_{2, 1−α₀}`). The
//! candidate with the largest `T / k` (`T = w²` for a scalar) is removed when
//! `T > k · max(1, (Ω − T) / (r − dof))` (the guard keeps a too-small declared σ from
//! being "found" one observation at a time) and the network re-adjusted from the
//! current state (warm start), at most `tests.max_rejections` times. A removal that
//! would leave the datum deficient (the last scale bar of a network scaled by bars,
//! control below what the control datum needs, the last tilt reading), a point with
//! fewer than two transmitters or three angles, a probe with fewer than six angles,
//! or a singular normal matrix is refused: the observation is named with the reason in
//! [`NetworkSolution::kept_suspects`] (and the model test then fails). Removed
//! observations are named by kind and id in [`NetworkSolution::rejected`].
//!
//! # Probes
//! A [`Probe`] is one rigid pose `p_H,k = R_HP o_k + t_HP` of receivers at known
//! offsets `o_k` (a Crazyflie Lighthouse deck: four receivers). Its six unknowns
//! (`R_HP ← exp([δ]×) R_HP`, δ in H; `t_HP ← t_HP + ε`) replace its points' `3n` in
//! the group it forms (with any scale bars to its points), eliminated by the Schur
//! complement like a bar's ends: a point's Jacobian `J_p` becomes
//! `(a × J_p, J_p)`, `a = R_HP o_k`. The points' positions and covariance
//! (`[−[a]×, I] Σ_P [−[a]×, I]ᵀ`) are reported from the pose, the pose itself in
//! [`NetworkSolution::probes`]. The offsets fix the scale like a bar. Start: the
//! receivers intersected as points (their distances give the scale with the bars'),
//! then each probe's pose fitted rigidly to them (Kabsch, at least three receivers
//! located, not on a line).
//!
//! # Example
//! See `tests/orient.rs`: four fan-plane transmitters around a 10 m × 6 m floor and a
//! scale bar at 150 places.

mod adjust;
mod problem;
mod solution;
mod start;

pub use problem::{
    ControlPoint, Datum, NetworkPoint, NetworkProblem, NetworkTransmitter, PointObservation, Probe,
    ScaleBar, TiltObservation,
};
pub use solution::{
    KeptSuspect, NetworkSolution, ObservationKind, PointSolution, ProbeSolution,
    RejectedObservation, Residual, TransmitterSolution,
};
pub use start::{MIN_COMMON_POINTS, MIN_PARALLAX, MIN_RELATIVE_CONDITIONING};

use crate::frames::{Pose, H, T};
use crate::lsq::Options;
use crate::quality::{item_critical, TestOptions};
use adjust::{iterate, Iterated, Solver, St, Used};
use nalgebra::Vector3;
use problem::{DatumIx, Net};
use thiserror::Error;

/// Why a network could not be oriented. Each names the item and the reason.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum OrientError {
    /// No transmitters or no points.
    #[error("orient: the network has no {what}")]
    Empty {
        /// What is missing.
        what: &'static str,
    },
    /// Fewer than two transmitters.
    #[error("orient: {got} transmitter(s); a network needs at least two")]
    TooFewTransmitters {
        /// How many.
        got: usize,
    },
    /// Two items of one kind share an id.
    #[error("orient: two {kind}s are named {id}")]
    DuplicateId {
        /// "transmitter" or "point".
        kind: &'static str,
        /// The id.
        id: String,
    },
    /// A reference to an id that does not exist.
    #[error("orient: {item}: there is no {kind} {id}")]
    UnknownId {
        /// The referring item.
        item: String,
        /// "transmitter" or "point".
        kind: &'static str,
        /// The id.
        id: String,
    },
    /// A NaN or infinite value.
    #[error("orient: {item} is not a finite number")]
    NonFinite {
        /// The item.
        item: String,
    },
    /// A value out of its domain.
    #[error("orient: {item}: {reason}")]
    Invalid {
        /// The item.
        item: String,
        /// Why.
        reason: String,
    },
    /// A point the observations cannot fix.
    #[error("orient: point {point} is not determined: {reason}")]
    PointUndetermined {
        /// The point's id.
        point: String,
        /// Why.
        reason: String,
    },
    /// The datum is missing or deficient.
    #[error("orient: datum: {reason}")]
    Datum {
        /// Why.
        reason: String,
    },
    /// The start could not be built (weak geometry).
    #[error("orient: start: {reason}")]
    Start {
        /// Why.
        reason: String,
    },
    /// The normal matrix is singular at the solution.
    #[error("orient: {reason}")]
    Singular {
        /// Why.
        reason: String,
    },
    /// An option out of its domain.
    #[error("orient: option {option}: {reason}")]
    InvalidOptions {
        /// The option.
        option: &'static str,
        /// Why.
        reason: String,
    },
    /// The given state does not match the problem.
    #[error("orient: the state has {got} {what}, the problem {expected}")]
    StateShape {
        /// "poses" or "points".
        what: &'static str,
        /// In the state.
        got: usize,
        /// In the problem.
        expected: usize,
    },
}

/// Settings of [`orient`]. Every default is documented with its reason.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct OrientOptions {
    /// The iterations (the engine's options; see the module docs for what is read):
    /// default 50 iterations (from the start Gauss–Newton converges in 3–6), initial
    /// damping 1e-9 (the start is good: nearly Gauss–Newton), maximum damping 1e10,
    /// step tolerance 1e-10 (relative to ℓ; ~1e-4 σ for σ_θ = 1″), cost tolerance
    /// 1e-13 (round-off of a cost summed over ~10⁴ terms).
    pub solver: Options,
    /// Significance of the model test and of data snooping (0.1 %), power, whether
    /// gross errors are removed (yes) and at most how many (3).
    pub tests: TestOptions,
    /// Whether [`NetworkSolution::pose_covariance`] is filled (default false).
    pub full_covariance: bool,
    /// How the reduced (poses') system is solved: default [`ReducedSolver::Auto`].
    pub reduced_solver: ReducedSolver,
}

/// How the reduced system of the poses, `S Δc = −g` (`6M × 6M` after the points'
/// elimination, `S_jk ≠ 0` only where transmitters `j` and `k` see a common point or
/// probe place), is solved. Both give the same step and covariance (to round-off).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum ReducedSolver {
    /// Sparse from 16 transmitters on where at most a quarter of the transmitter pairs
    /// share a point (`M ≥ 16` and `pairs ≤ 0.25 · M(M − 1)/2`), dense below: for fewer
    /// transmitters the whole matrix is at most 96 × 96 and a dense Cholesky costs less
    /// than the sparse one's bookkeeping.
    #[default]
    Auto,
    /// Dense Cholesky of the Jacobi-scaled `S` (a scaled pivot below 1e-12 is singular).
    Dense,
    /// Sparse Cholesky (faer, supernodal/simplicial with a fill-reducing ordering) of
    /// the Jacobi-scaled `Pᵀ S P` (`P` the datum's basis; for inner constraints the
    /// first transmitter's gauge held and the step and covariance projected on the
    /// constraints, `Π = I − G Gᵀ`, which gives the same minimum-norm solution and
    /// `S⁺`). Its sparsity comes from which transmitters share points; the symbolic
    /// factorisation is made once per adjustment, the numeric one per iteration. A
    /// pose covariance whose scaled diagonal exceeds 1e12 is singular.
    Sparse,
}

impl Default for OrientOptions {
    fn default() -> Self {
        Self {
            solver: Options {
                max_iterations: 50,
                initial_damping: 1e-9,
                step_tolerance: 1e-10,
                cost_tolerance: 1e-13,
                ..Options::default()
            },
            tests: TestOptions::default(),
            full_covariance: false,
            reduced_solver: ReducedSolver::Auto,
        }
    }
}

impl OrientOptions {
    fn validate(&self) -> Result<(), OrientError> {
        self.solver
            .validate()
            .map_err(|e| OrientError::InvalidOptions {
                option: "solver",
                reason: e.to_string(),
            })?;
        self.tests
            .validate()
            .map_err(|(option, reason)| OrientError::InvalidOptions {
                option,
                reason: reason.to_string(),
            })?;
        Ok(())
    }
}

/// The unknowns of a network: the poses and points, in the problem's order (a start
/// for [`orient_from`], or the truth for the Cramér–Rao bound).
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkState {
    /// `p_T = R_HT p_H + t_HT`, one per transmitter.
    pub poses: Vec<Pose<H, T>>,
    /// The points in H, one per point.
    pub points: Vec<Vector3<f64>>,
}

impl NetworkState {
    fn to_st(&self, net: &Net<'_>) -> Result<St, OrientError> {
        if self.poses.len() != net.models.len() {
            return Err(OrientError::StateShape {
                what: "poses",
                got: self.poses.len(),
                expected: net.models.len(),
            });
        }
        if self.points.len() != net.pt_ids.len() {
            return Err(OrientError::StateShape {
                what: "points",
                got: self.points.len(),
                expected: net.pt_ids.len(),
            });
        }
        for (j, p) in self.poses.iter().enumerate() {
            let ok = p.rotation.matrix().iter().all(|x| x.is_finite())
                && p.translation.iter().all(|x| x.is_finite());
            if !ok {
                return Err(OrientError::NonFinite {
                    item: format!("pose of transmitter {}", net.tx_ids[j]),
                });
            }
        }
        for (k, p) in self.points.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(OrientError::NonFinite {
                    item: format!("position of point {}", net.pt_ids[k]),
                });
            }
        }
        let mut st = St {
            r: self.poses.iter().map(|p| *p.rotation.matrix()).collect(),
            t: self.poses.iter().map(|p| p.translation).collect(),
            p: self.points.clone(),
            probe: Vec::new(),
        };
        // A probe's pose: its points fitted rigidly to its offsets.
        start::fit_probes(net, &mut st, &vec![true; self.points.len()])?;
        Ok(st)
    }
}

/// The start of [`orient`] alone (module docs, "Start").
///
/// # Errors
/// As [`orient`].
pub fn initial_state(problem: &NetworkProblem) -> Result<NetworkState, OrientError> {
    let net = Net::new(problem)?;
    let st = start::start(&net, problem.scan_angle_sigma)?;
    Ok(to_state(&st))
}

fn to_state(st: &St) -> NetworkState {
    NetworkState {
        poses: st
            .r
            .iter()
            .zip(&st.t)
            .map(|(r, t)| Pose::new(crate::frames::Rotation::from_matrix_unchecked(*r), *t))
            .collect(),
        points: st.p.clone(),
    }
}

/// Orients the network: the start (no guess needed), the bundle adjustment, the model
/// test and data snooping (module docs).
///
/// **Check [`NetworkSolution::fit`]**: with `fit.passed == false` the data do not fit
/// the model even after the gross errors that could be removed; the poses and their
/// covariance are then not to be trusted.
///
/// # Errors
/// Invalid problem or options (naming the item); a single transmitter; a point seen
/// by fewer than two transmitters; no scale; a start refused for weak geometry
/// ([`OrientError::Start`]); a datum that does not fix the network; a singular normal
/// matrix at the solution.
pub fn orient(
    problem: &NetworkProblem,
    options: &OrientOptions,
) -> Result<NetworkSolution, OrientError> {
    options.validate()?;
    let net = Net::new(problem)?;
    let st = start::start(&net, problem.scan_angle_sigma)?;
    run(&net, st, options)
}

/// [`orient`] from a given state (no automatic start). With
/// `options.solver.max_iterations = 0` it evaluates the covariance — the inverse
/// normal matrix, the Cramér–Rao bound when the state is the truth — and the residuals
/// at the state itself (set `options.tests.reject = false` to keep every observation).
/// For the datum [`Datum::Transmitter`] the datum transmitter's pose is held at its
/// value in the state (and, with tilt sensors, the network turned about z_H as the
/// module docs say).
///
/// # Errors
/// As [`orient`]; a state of the wrong shape or with non-finite values.
pub fn orient_from(
    problem: &NetworkProblem,
    state: &NetworkState,
    options: &OrientOptions,
) -> Result<NetworkSolution, OrientError> {
    options.validate()?;
    let net = Net::new(problem)?;
    let st = state.to_st(&net)?;
    run(&net, st, options)
}

fn datum_text(net: &Net<'_>) -> String {
    match (net.datum, net.has_tilt) {
        (DatumIx::Control, _) => "control points (weighted observations in H)".into(),
        (DatumIx::Transmitter(k), false) => format!(
            "transmitter {}: R_HT = I, t_HT = 0 held; scale from the scale bars",
            net.tx_ids[k]
        ),
        (DatumIx::Transmitter(k), true) => format!(
            "transmitter {}: t_HT = 0 and its heading held (x_T horizontal along x_H); \
             z_H up from the tilt sensors; scale from the scale bars",
            net.tx_ids[k]
        ),
        (DatumIx::Free, false) => {
            "free network: inner constraints (translation, rotation) on the poses".into()
        }
        (DatumIx::Free, true) => {
            "free network: inner constraints (translation, heading) on the poses; z_H up \
             from the tilt sensors"
                .into()
        }
    }
}

/// Number of used angles of a point and of distinct transmitters among them.
fn point_support(net: &Net<'_>, used: &Used, pt: usize) -> (usize, usize) {
    let mut txs: Vec<usize> = Vec::new();
    let mut n = 0;
    for &i in &net.groups[net.slot[pt].0].angles {
        let a = &net.angles[i];
        if a.pt == pt && used.ang[i] {
            n += 1;
            if !txs.contains(&a.tx) {
                txs.push(a.tx);
            }
        }
    }
    (n, txs.len())
}

/// One candidate of data snooping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Obs {
    Angle(usize),
    Bar(usize),
    Ctrl(usize),
    Tilt(usize),
}

fn obs_kind(net: &Net<'_>, o: Obs) -> ObservationKind {
    match o {
        Obs::Angle(i) => {
            let a = &net.angles[i];
            ObservationKind::ScanAngle {
                point: net.pt_ids[a.pt].to_string(),
                transmitter: net.tx_ids[a.tx].to_string(),
                fan: a.fan,
            }
        }
        Obs::Bar(i) => ObservationKind::ScaleBar { index: i },
        Obs::Ctrl(i) => ObservationKind::Control {
            point: net.pt_ids[net.ctrl[i].pt].to_string(),
            axis: net.ctrl[i].axis,
        },
        Obs::Tilt(j) => ObservationKind::TiltReading {
            transmitter: net.tx_ids[j].to_string(),
        },
    }
}

fn set_used(used: &mut Used, o: Obs, v: bool) {
    match o {
        Obs::Angle(i) => used.ang[i] = v,
        Obs::Bar(i) => used.bar[i] = v,
        Obs::Ctrl(i) => used.ctrl[i] = v,
        Obs::Tilt(j) => used.tilt[j] = v,
    }
}

/// The test statistic (`w²`, or `T` for a tilt reading), its degrees of freedom and
/// the residual value reported for `o` at the evaluated state.
fn statistic(ev: &solution::Evaluated, o: Obs) -> (f64, usize, f64) {
    let scalar = |ix: usize| {
        let r = &ev.residuals[ix];
        (r.w * r.w, 1, r.value)
    };
    match o {
        Obs::Angle(i) => scalar(ev.angle_residual[i]),
        Obs::Bar(i) => scalar(ev.bar_residual[i]),
        Obs::Ctrl(i) => scalar(ev.ctrl_residual[i]),
        Obs::Tilt(j) => (ev.tilt_test[j].0, 2, ev.tilt_test[j].1),
    }
}

/// Whether removing `o` (already marked unused in `used`) leaves the network
/// determined by counting: `Err(reason)` where it does not.
fn removable(net: &Net<'_>, used: &Used, o: Obs) -> Result<(), String> {
    let controlled = |pt: usize| {
        net.ctrl
            .iter()
            .zip(&used.ctrl)
            .filter(|(c, u)| **u && c.pt == pt)
            .count()
            >= 3
    };
    let bars = used.bar.iter().filter(|u| **u).count();
    let ctrl = used.ctrl.iter().filter(|u| **u).count();
    let scale = bars > 0 || !net.probes.is_empty();
    match o {
        Obs::Angle(i) => {
            let a = &net.angles[i];
            if let Some(pr) = net.probe_of[a.pt] {
                let n = net.probes[pr]
                    .points
                    .iter()
                    .map(|&k| point_support(net, used, k).0)
                    .sum::<usize>();
                if n < 6 {
                    return Err(format!(
                        "its probe would keep {n} scan angles (at least 6 fix its pose)"
                    ));
                }
                return Ok(());
            }
            let (n, ntx) = point_support(net, used, a.pt);
            if (n < 3 || ntx < 2) && !controlled(a.pt) {
                return Err(format!(
                    "point {} would keep {n} scan angles from {ntx} transmitters (at least 3 \
                     from 2)",
                    net.pt_ids[a.pt]
                ));
            }
        }
        Obs::Bar(_) => {
            if !scale && net.datum != DatumIx::Control && ctrl < 4 {
                return Err("it is the last scale bar: nothing else gives the scale".into());
            }
        }
        Obs::Ctrl(i) => {
            let c = &net.ctrl[i];
            let (n, ntx) = point_support(net, used, c.pt);
            if (n < 3 || ntx < 2) && net.probe_of[c.pt].is_none() && !controlled(c.pt) {
                return Err(format!(
                    "point {} is fixed by its control alone",
                    net.pt_ids[c.pt]
                ));
            }
            if net.datum == DatumIx::Control {
                let need = 3 + if net.has_tilt { 1 } else { 3 } + usize::from(!scale);
                let axes_ok = (0..3).all(|a| {
                    net.ctrl
                        .iter()
                        .zip(&used.ctrl)
                        .any(|(c, u)| *u && c.axis == a)
                });
                if ctrl < need || !axes_ok {
                    return Err(format!(
                        "the control datum would keep {ctrl} controlled coordinates (at \
                         least {need}, every axis among them)"
                    ));
                }
            } else if !scale && ctrl < 4 {
                return Err("the control left would not give the scale".into());
            }
        }
        Obs::Tilt(_) => {
            if !used.tilt.iter().any(|u| *u) {
                return Err("it is the last tilt reading: the datum's vertical rests on it".into());
            }
        }
    }
    Ok(())
}

fn run(net: &Net<'_>, st: St, options: &OrientOptions) -> Result<NetworkSolution, OrientError> {
    if net.datum == DatumIx::Free && !net.ctrl.is_empty() {
        return Err(OrientError::Datum {
            reason: "a free network takes no control points (use the control datum)".into(),
        });
    }
    let mut used = Used::all(net);
    let mut rejected: Vec<(Obs, RejectedObservation)> = Vec::new();
    let mut kept: Vec<KeptSuspect> = Vec::new();
    let sv = Solver::new(net, options.reduced_solver).ok_or_else(|| OrientError::Singular {
        reason: "the sparse factorisation of the poses' system cannot be set up".into(),
    })?;
    let mut it: Iterated = iterate(net, st, &used, &options.solver, &sv)?;
    let mut iterations = it.iterations;
    let alpha = options.tests.significance;
    let mut ev = solution::evaluate(net, &it, &used, alpha, &sv)?;
    loop {
        let may_reject = options.tests.reject && rejected.len() < options.tests.max_rejections;
        let mut accepted = false;
        kept.clear();
        if ev.fit.redundancy > 2 {
            // Every used observation is a candidate: one test each (a tilt reading one
            // 2-dof test), Šidák's per-test level over their number.
            let mut cands: Vec<(Obs, f64, usize)> = Vec::new();
            let mut push = |o: Obs| {
                let (t, dof, _) = statistic(&ev, o);
                if t.is_finite() {
                    cands.push((o, t, dof));
                }
            };
            (0..net.angles.len())
                .filter(|&i| used.ang[i])
                .for_each(|i| push(Obs::Angle(i)));
            (0..net.bars.len())
                .filter(|&i| used.bar[i])
                .for_each(|i| push(Obs::Bar(i)));
            (0..net.ctrl.len())
                .filter(|&i| used.ctrl[i])
                .for_each(|i| push(Obs::Ctrl(i)));
            (0..net.tilt.len())
                .filter(|&j| used.tilt[j])
                .for_each(|j| push(Obs::Tilt(j)));
            let n = cands.len().max(1);
            let crit = [item_critical(alpha, n, 1), item_critical(alpha, n, 2)];
            let mut order: Vec<(Obs, f64, usize, f64)> = cands
                .into_iter()
                .map(|(o, t, dof)| (o, t, dof, t / crit[dof - 1]))
                .collect();
            order.sort_by(|a, b| b.3.total_cmp(&a.3));
            let r = ev.fit.redundancy as f64;
            for (o, t, dof, _) in order {
                // The guard keeps a too-small declared σ from being "found" one
                // observation at a time: the rest must fit too.
                let guard = ((ev.fit.weighted_sum - t) / (r - dof as f64)).max(1.0);
                if !(t > crit[dof - 1] * guard) {
                    break;
                }
                let w = t.sqrt() * statistic(&ev, o).2.signum();
                let w = if dof == 2 { t.sqrt() } else { w };
                if !may_reject {
                    kept.push(KeptSuspect {
                        kind: obs_kind(net, o),
                        w,
                        reason: if options.tests.reject {
                            format!(
                                "at most {} observations are removed",
                                options.tests.max_rejections
                            )
                        } else {
                            "removal is switched off".into()
                        },
                    });
                    break;
                }
                set_used(&mut used, o, false);
                if let Err(reason) = removable(net, &used, o) {
                    set_used(&mut used, o, true);
                    kept.push(KeptSuspect {
                        kind: obs_kind(net, o),
                        w,
                        reason,
                    });
                    continue;
                }
                // Re-adjusted from the current solution (warm start).
                let tried =
                    iterate(net, it.st.clone(), &used, &options.solver, &sv).and_then(|it2| {
                        solution::evaluate(net, &it2, &used, alpha, &sv).map(|e| (it2, e))
                    });
                match tried {
                    Ok((it2, ev2)) => {
                        iterations += it2.iterations;
                        rejected.push((
                            o,
                            RejectedObservation {
                                kind: obs_kind(net, o),
                                point: String::new(),
                                transmitter: String::new(),
                                fan: 0,
                                w,
                                value: f64::NAN,
                            },
                        ));
                        it = it2;
                        ev = ev2;
                        accepted = true;
                    }
                    Err(e) => {
                        set_used(&mut used, o, true);
                        kept.push(KeptSuspect {
                            kind: obs_kind(net, o),
                            w,
                            reason: format!("without it the network is not determined: {e}"),
                        });
                        continue;
                    }
                }
                break;
            }
        }
        if accepted {
            continue;
        }
        // A rejected observation's residual at the final solution (without it): its
        // estimated error.
        let rejected = rejected
            .into_iter()
            .map(|(o, mut r)| {
                r.value = statistic(&ev, o).2;
                match o {
                    Obs::Angle(i) => {
                        let a = &net.angles[i];
                        r.point = net.pt_ids[a.pt].to_string();
                        r.transmitter = net.tx_ids[a.tx].to_string();
                        r.fan = a.fan;
                    }
                    Obs::Ctrl(i) => r.point = net.pt_ids[net.ctrl[i].pt].to_string(),
                    Obs::Tilt(j) => r.transmitter = net.tx_ids[j].to_string(),
                    Obs::Bar(_) => {}
                }
                r
            })
            .collect();
        return Ok(NetworkSolution {
            transmitters: ev.transmitters,
            points: ev.points,
            probes: ev.probes,
            pose_covariance: options.full_covariance.then_some(ev.pose_covariance),
            fit: ev.fit,
            residuals: ev.residuals,
            rejected,
            kept_suspects: kept,
            iterations,
            termination: it.termination,
            datum: datum_text(net),
        });
    }
}
