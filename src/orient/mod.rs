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
//! eliminated in parallel). A sparse solve of `S` for networks of hundreds of
//! transmitters is not implemented.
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
//!    plane, coincident transmitters).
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
//! After each adjustment the global model test ([`ModelTest`](crate::quality::ModelTest))
//! at the significance of [`OrientOptions::tests`]. When it fails, every used scan
//! angle's standardised residual `w = r̃ / √r_i` (`r_i = 1 − (J N⁻¹ Jᵀ)_ii` its
//! redundancy number, from the pose covariance, the points' and their cross terms) is
//! compared with the Šidák critical value `k = χ²_{1, 1−α₀}`, `α₀ = 1 − (1 − α)^{1/m}`
//! over the `m` candidates ([`item_critical`]); the
//! largest is removed when `w² > k · max(1, (Ω − w²) / (r − 1))` (the guard keeps a
//! too-small declared σ from being "found" one angle at a time) and the network
//! re-adjusted from the current state, at most `tests.max_rejections` times, never
//! leaving a point with fewer than two transmitters or three angles. Removed angles are
//! named (point, transmitter, fan) in [`NetworkSolution::rejected`].
//!
//! # Example
//! See `tests/orient.rs`: four fan-plane transmitters around a 10 m × 6 m floor and a
//! scale bar at 150 places.

mod adjust;
mod problem;
mod solution;
mod start;

pub use problem::{
    ControlPoint, Datum, NetworkPoint, NetworkProblem, NetworkTransmitter, PointObservation,
    ScaleBar, TiltObservation,
};
pub use solution::{
    NetworkSolution, ObservationKind, PointSolution, RejectedObservation, Residual,
    TransmitterSolution,
};
pub use start::{MIN_COMMON_POINTS, MIN_RELATIVE_CONDITIONING};

use crate::frames::{Pose, H, T};
use crate::lsq::Options;
use crate::quality::{item_critical, TestOptions};
use adjust::{iterate, Iterated, St};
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
        Ok(St {
            r: self.poses.iter().map(|p| *p.rotation.matrix()).collect(),
            t: self.poses.iter().map(|p| p.translation).collect(),
            p: self.points.clone(),
        })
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
fn point_support(net: &Net<'_>, used: &[bool], pt: usize) -> (usize, usize) {
    let mut txs: Vec<usize> = Vec::new();
    let mut n = 0;
    for &i in &net.groups[net.slot[pt].0].angles {
        let a = &net.angles[i];
        if a.pt == pt && used[i] {
            n += 1;
            if !txs.contains(&a.tx) {
                txs.push(a.tx);
            }
        }
    }
    (n, txs.len())
}

fn run(net: &Net<'_>, st: St, options: &OrientOptions) -> Result<NetworkSolution, OrientError> {
    if net.datum == DatumIx::Free && !net.ctrl.is_empty() {
        return Err(OrientError::Datum {
            reason: "a free network takes no control points (use the control datum)".into(),
        });
    }
    let mut used = vec![true; net.angles.len()];
    let mut rejected: Vec<RejectedObservation> = Vec::new();
    let mut rejected_index: Vec<usize> = Vec::new();
    let mut it: Iterated = iterate(net, st, &used, &options.solver)?;
    let mut iterations = it.iterations;
    let alpha = options.tests.significance;
    loop {
        let ev = solution::evaluate(net, &it, &used, alpha)?;
        let may_reject = options.tests.reject && rejected.len() < options.tests.max_rejections;
        let mut chosen: Option<(usize, f64)> = None;
        if !ev.fit.passed && may_reject && ev.fit.redundancy > 1 {
            let cands: Vec<usize> = (0..net.angles.len())
                .filter(|&i| used[i] && ev.residuals[ev.angle_residual[i]].w.is_finite())
                .collect();
            let crit = item_critical(alpha, cands.len().max(1), 1);
            let mut order: Vec<(usize, f64)> = cands
                .iter()
                .map(|&i| (i, ev.residuals[ev.angle_residual[i]].w))
                .collect();
            order.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
            let r = ev.fit.redundancy as f64;
            for (i, w) in order {
                let w2 = w * w;
                let guard = ((ev.fit.weighted_sum - w2) / (r - 1.0)).max(1.0);
                if !(w2 > crit * guard) {
                    break;
                }
                let a = &net.angles[i];
                used[i] = false;
                let (n, ntx) = point_support(net, &used, a.pt);
                let controlled = net.ctrl.iter().filter(|c| c.pt == a.pt).count() >= 3;
                if (n < 3 || ntx < 2) && !controlled {
                    used[i] = true;
                    continue;
                }
                chosen = Some((i, w));
                break;
            }
        }
        let Some((i, w)) = chosen else {
            // A rejected angle's residual at the final solution (without it): its
            // estimated error.
            for (r, &i) in rejected.iter_mut().zip(&rejected_index) {
                r.value = ev.residuals[ev.angle_residual[i]].value;
            }
            return Ok(NetworkSolution {
                transmitters: ev.transmitters,
                points: ev.points,
                pose_covariance: options.full_covariance.then_some(ev.pose_covariance),
                fit: ev.fit,
                residuals: ev.residuals,
                rejected,
                iterations,
                termination: it.termination,
                datum: datum_text(net),
            });
        };
        let a = &net.angles[i];
        rejected.push(RejectedObservation {
            point: net.pt_ids[a.pt].to_string(),
            transmitter: net.tx_ids[a.tx].to_string(),
            fan: a.fan,
            w,
            value: ev.residuals[ev.angle_residual[i]].value,
        });
        rejected_index.push(i);
        it = iterate(net, it.st, &used, &options.solver)?;
        iterations += it.iterations;
    }
}
