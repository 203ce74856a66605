//! Space resection of a transmitter from known targets (paper section 3.3, ref. 11;
//! [`doc::model`, "Space resection"](crate::doc::model#space-resection)).
//!
//! Given targets `p_H,k` (known in H) and the scan angles `θ_k,m` at which fan `m` of the
//! transmitter swept each of them, [`resect`] finds the pose `(R_HT, t_HT)`,
//! `p_T = R_HT p_H + t_HT`, such that every target lies on its swept surface: for flat
//! fans its swept plane (paper eq. 6, [`doc::model`](crate::doc::model#space-resection))
//!
//! ```text
//! (Rz(θ_k,m) n_m) · (R_HT p_H,k + t_HT) + d_m = 0,
//! ```
//!
//! and for any model `θ_m(R_HT p_H,k + t_HT) = θ_k,m`.
//!
//! # The transmitter model
//!
//! The transmitter is any [`SweepModel`] (issue 10), reached only through the trait and
//! monomorphised (`&dyn SweepModel` works too): the linear start uses its
//! [`local_plane`](SweepModel::local_plane) at each observed angle (`a`, `d_m` below;
//! exact for flat fans and the Lighthouse station without gibbous terms, approximate
//! with them, and a plane fitted to points of the swept surface for a model with none),
//! and the refinement, the model test, snooping and the uncertainty use
//! [`scan_angle_with_gradient`](SweepModel::scan_angle_with_gradient). A model whose
//! fans are exactly flat says so ([`SweepModel::flat_fans`]) and gets the flat-fan
//! kernel of the same numbers without transcendental calls. Up to [`MAX_FANS`] fans;
//! two-fan [`Observation`]s or [`MultiFanObservation`](super::MultiFanObservation)s
//! for more.
//!
//! # Method
//!
//! 1. **Linear start.** The plane equation is linear in `(vec R, t)`. With the targets
//!    centred and scaled (`p = c + s p'`, Hartley normalisation) each observation gives
//!    one row of the homogeneous 13-column system
//!    `[a ⊗ p', a, κ d_m] · [vec R; t'; 1 / (κ s)] = 0`, `a = Rz(θ) n_m`,
//!    `t' = (R c + t) / s`, with `κ` bringing the offset column to unit rms. Solving the homogeneous system, rather than the
//!    12-unknown system with `−d_m` on the right, fixes the scale by the rotation
//!    itself, so it works as well when the offsets `d_m` are a few millimetres or
//!    exactly zero (where the inhomogeneous system is singular). `(t', w)` are
//!    eliminated from the 13×13 Gram matrix by its Schur complement `M` (9×9, fixed
//!    size), whose null vector — found by shifted inverse iteration — is `vec R` up to
//!    scale; the 3×3 block `M_R = λ R` becomes `R = nearest(sign(det M_R) M_R)` (the
//!    orthogonal polar factor, by Newton's iteration; [`Rotation::nearest`] as the
//!    fallback), and `t` is re-solved by least squares with `R` held. (A dense faer SVD of the stacked
//!    system gives the same start but costs 35 µs for ten targets, against the 10 µs
//!    budget of the whole resection; faer computes the exact eigenvalues of `M` when
//!    the fast estimate is near the threshold.) The conditioning
//!    [`linear_conditioning`](ResectionReport::linear_conditioning) measures how well
//!    the targets determine the solution: coplanar or collinear targets (or targets
//!    seen by one fan only) make it vanish, and below
//!    [`ResectionOptions::degeneracy_threshold`] the solve is refused with
//!    [`ResectionError::DegenerateGeometry`].
//! 2. **Maximum likelihood.** Levenberg–Marquardt on SE(3) with the left perturbation
//!    `R ← exp([δ]×) R` (δ in T) and `t ← t + ε` minimises
//!    `Σ_k r_kᵀ C_k⁻¹ r_k`, `r_k = wrap(θ_k − θ̂_k)` (the two fans' residuals, wrapped
//!    to (−π, π]), where `θ̂` is the model scan angle of `p_T = R p_H + t`. The
//!    Jacobians are analytic: `∂θ̂/∂p_T = g` (the model's gradient),
//!    `∂p_T/∂δ = −[R p_H]×`, `∂p_T/∂ε = I`. The target positions are uncertain too
//!    (errors in variables, to first order): `C_k = σ_θ² I₂ + σ_p² G_k G_kᵀ` with
//!    `G_k = ∂(θ_1, θ_2)/∂p_H`, re-evaluated at each iterate. The normal equations are
//!    fixed-size 6×6; the inner loop does not allocate, and needs one `atan2` per scan
//!    angle and no other transcendental function (the observed angles' sines and
//!    cosines are computed once). It stops when an undamped step is shorter than
//!    [`ResectionOptions::step_tolerance`] (that step is applied).
//! 3. **Model test and gross errors** (next section): after each solve the global
//!    model test; when it fails, data snooping names the worst scan angle or target,
//!    removes it and re-solves from the current pose, one item at a time.
//!
//! # Model test, data snooping and reliability
//!
//! The method is that of [`crate::quality`] (Baarda 1968; Teunissen 2000). At the
//! solution, with `v` the residuals of the `n` scan angles used (`v_k = r_k`, per
//! target), `J` their Jacobian, `W = blockdiag(C_k⁻¹)` the errors-in-variables weights
//! of the **declared** σ (`C_k = σ_θ² I + σ_p² G_k G_kᵀ`, above) and
//! `N = JᵀWJ`:
//!
//! - **Global test** ([`ResectionReport::fit`]): `Ω = vᵀWv = Σ_k r_kᵀ C_k⁻¹ r_k` is
//!   χ² with redundancy `r = n − 6` when the model and the declared noise hold; the
//!   test fails at significance α (default 0.1 %, [`ResectionOptions::tests`]) when
//!   `Ω > χ²_{r,1−α}`. `σ̂₀² = Ω / r` is the a-posteriori variance factor, and
//!   [`covariance_posterior`](ResectionReport::covariance_posterior) `= σ̂₀² N⁻¹`
//!   beside the a-priori [`covariance`](ResectionReport::covariance) `= N⁻¹`.
//! - **Item tests.** `Q_v = W⁻¹ − J N⁻¹ Jᵀ` is the cofactor matrix of the residuals.
//!   Its blocks are needed only per target, `Q_v,kk = C_k − J_k N⁻¹ J_kᵀ`, so every
//!   statistic costs a 2×6·6×6·6×2 product per target (no n×n matrix: memory and
//!   time linear in the number of targets). With `g_k = W_k r_k` and
//!   `A_k = W_k Q_v,kk W_k = W_k − W_k J_k N⁻¹ J_kᵀ W_k`:
//!   - one scan angle (fan m of target k, `C = e_m`): Baarda's w-test
//!     `w = g_m / √A_mm` (standard normal when the angle is sound), `T = w²` with
//!     `q = 1`, estimated error `∇̂ = g_m / A_mm` (radians, `θ_obs − θ_true`);
//!   - a whole target (its `q = 2` observed angles: a moved receiver, a wrong target
//!     position — whose effect `G_k δp_H` spans the two angles): `T = g_kᵀ A_k⁻¹ g_k`,
//!     χ² with 2 dof, `∇̂ = A_k⁻¹ g_k`. (A target seen by one fan is the same item as
//!     its angle, and is tested once.)
//! - **Search** ([`ResectionReport::gross_errors`]): when the global test fails, every
//!   candidate's `T` is compared with its Šidák critical value
//!   `k_q = χ²_{q, 1−α₀}`, `α₀ = 1 − (1 − α)^{1/m}` for the `m` candidates
//!   ([`item_critical`](crate::quality::item_critical)), so that the whole search
//!   keeps the level α; the candidate with the largest `T / k_q` is named. If it is
//!   significant it is removed (one angle, or the whole target) and the pose
//!   re-solved, and the global test repeated — at most
//!   [`TestOptions::max_rejections`] times, never below [`MIN_TARGETS`] targets or
//!   [`MIN_OBSERVATIONS`] angles, and not at all when
//!   [`ResectionOptions::reject_gross_errors`] or `tests.reject` is off (then the
//!   item is only named). When the global test still fails at the end, `resect`
//!   returns the report with `fit.passed == false` and the item most at odds with the
//!   model in [`ResectionReport::worst`]: a caller must not take that pose as
//!   measured.
//! - **Scale guard.** A failed global test has two explanations: a gross error, or
//!   declared σ that are too small (or a wrong model). In the second every `w` is
//!   inflated and the largest would be "found" and removed, one after another, until
//!   the test passes by luck with σ still too small — a confident wrong answer. So
//!   an item is significant only when `T > k_q · max(1, s)`, with
//!   `s = min(σ̂₀²(−i), ŝ²(−i))` two estimates of the variance factor *with the item
//!   removed*: `σ̂₀²(−i) = (Ω − T) / (r − q)` (`Ω − T` is exactly the linearised
//!   `Ω` without the item) and the robust `ŝ²(−i) = (1.4826 · median_j |w_j(−i)|)²`
//!   over the other targets' angles, their residuals updated by the deletion formula
//!   `v(−i) = v − Q_v W C ∇̂` (unmoved by a second or third gross error, which
//!   inflates `σ̂₀²(−i)`). With one real gross error both are ≈ 1 and the guard costs
//!   nothing; with σ declared 3× too small both are ≈ 9 and nothing is removed. In
//!   simulation (the rig's ten targets, tests/resection.rs): a 10σ_θ error in one
//!   random angle is named (target and fan) and removed in 99.6 % of trials; on clean
//!   data the global test fails at the rate α and snooping removes something less
//!   often (1.2 % at α = 5 %, 0.05 % at α = 1 %); with σ 3× too small 199 of 200
//!   fits fail.
//! - **Reliability** (per used angle, in [`ResectionReport::residuals`]): the
//!   redundancy number `r_i = (Q_v W)_ii = 1 − (J_k N⁻¹ J_kᵀ W_k)_mm` (they sum to `r`)
//!   and the minimal detectable bias `∇_i = δ₀ / √(W Q_v W)_ii` — which is
//!   `σ_i δ₀ / √r_i` for uncorrelated weights
//!   ([`minimal_detectable_bias`]) —
//!   `δ₀ = z_{1−α₀/2} + z_γ` at the search's α₀ and the power γ (default 80 %): the
//!   smallest error in that angle the search finds with probability γ. For the rig's
//!   ten targets `r_i` ≈ 0.5–0.8 and `∇_i` ≈ 5.5–7 σ_θ ≈ 5–6″.
//!
//! # Degeneracy
//!
//! Two scaled measures, each compared with a threshold well above rounding noise and
//! named in [`ResectionError::DegenerateGeometry`] when it fails: the conditioning of
//! the linear start ([`linear_conditioning`](ResectionReport::linear_conditioning),
//! against [`ResectionOptions::degeneracy_threshold`], default 1e-6; coplanar and
//! collinear targets fall to ~1e-8), and that of the normal matrix at the solution,
//! [`normal_conditioning`](ResectionReport::normal_conditioning)
//! `= 1 / √(max_i N_ii (N⁻¹)_ii)` (one over the root of the largest variance-inflation
//! factor: unit-free, 1 for independently determined parameters), against
//! `max(degeneracy_threshold, MIN_NORMAL_CONDITIONING)`. Between the thresholds and
//! well-spread sets the solve goes on and the covariance carries the weakness: ten
//! targets within ±2.5 cm of a line give `normal_conditioning` ≈ 1e-2 and a mean NEES
//! of 6.0 (honest σ); at ±2.5 mm (≈ 1e-3) the linear start refuses most sets and the
//! rest give a mean NEES of ≈ 8 (σ some 15 % optimistic: the linearisation shows).
//!
//! # Speed
//!
//! Ten targets, linear start, refinement, model test and reliability (`cargo bench
//! --bench resection`): about 46 thousand instructions per call with flat fans and
//! 85 thousand with the Lighthouse station (callgrind, `benches/resection_profile.rs`;
//! 60 and 98 thousand before the fixed-size post-processing and the compact Gram sums,
//! 49.6 and 85.2 thousand before the two-fan targets' sums were kept in registers),
//! some 7 µs idle on the 2-core machine; snooping runs only when the global test fails.
//! The per-target blocks are fixed-size (2 or 4 fans), the inner loop does not
//! allocate. 1,000 and 10,000 targets: linear in the number.
//!
//! # Uncertainty
//!
//! With `J = ∂θ̂/∂(δ, ε)`, `W = blockdiag(C_k⁻¹)`, `N = JᵀWJ`:
//! - [`covariance`](ResectionReport::covariance) `= N⁻¹` (scan angles and targets);
//! - [`covariance_scan`](ResectionReport::covariance_scan)
//!   `= N⁻¹ JᵀW Σ_θ W J N⁻¹`, `Σ_θ = σ_θ² I` (scan-angle noise alone);
//! - [`target_sensitivity`](ResectionReport::target_sensitivity)
//!   `= ∂(δ, ε)/∂p_H = −N⁻¹ JᵀW J_p`, `J_p = ∂θ̂/∂p_H`, so that
//!   `covariance = covariance_scan + S (σ_p² I) Sᵀ`.
//!
//! ```
//! use wmps::calibration::{resect, Observation, ResectionOptions, Target};
//! use wmps::frames::{Point, Pose, Rotation, H, T};
//! use wmps::sensors::{FanTransmitter, SweepModel};
//! let tx = FanTransmitter::typical();
//! let truth: Pose<H, T> =
//!     Pose::new(Rotation::from_euler_zyx(0.01, -0.02, 0.7), nalgebra::Vector3::new(0.1, -0.2, 0.05));
//! let pts = [(4.0, 0.5, 0.3), (-3.0, 2.5, -0.6), (0.5, -5.0, 1.0), (5.0, 4.0, -0.8),
//!            (-4.0, -3.5, 0.9), (2.0, 6.0, 0.1), (-6.0, 1.0, 1.5), (3.5, -2.0, -1.2)];
//! let targets: Vec<Target> = pts.iter().enumerate()
//!     .map(|(k, &(x, y, z))| Target { id: format!("P{k}"), position: Point::new(x, y, z) })
//!     .collect();
//! let observations: Vec<Observation> = targets.iter().enumerate().map(|(k, t)| {
//!     let p_t = truth.transform(t.position.coords());
//!     Observation { target: k, angles: [tx.scan_angle(0, &p_t).ok(), tx.scan_angle(1, &p_t).ok()] }
//! }).collect();
//! let report = resect(&tx, &targets, &observations, &ResectionOptions::default())?;
//! assert!(report.fit.passed); // the model test: trust the pose only when it passes
//! assert!(report.pose.rotation.angle_to(&truth.rotation) < 1e-9);
//! assert!((report.pose.translation - truth.translation).norm() < 1e-9);
//! # Ok::<(), wmps::calibration::ResectionError>(())
//! ```

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose throughout.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Fan loops index several per-fan arrays and matrices by the same `m`: clearer so.
#![allow(clippy::needless_range_loop)]

mod snooping;

pub use snooping::GrossError;

use super::kernel::{name_fan, FanAngles, FlatKernel, Kernel, ModelKernel, Seen, MAX_FANS};
#[cfg(doc)]
use crate::calibration::Observation;
use crate::calibration::Target;
use crate::frames::{Pose, Rotation, H, T};
use crate::lsq;
use crate::quality::{item_significance, minimal_detectable_bias, ModelTest, TestOptions};
use crate::sensors::{SensorError, SweepModel};
use crate::stats::chi2_upper_quantile;
use crate::termination::Termination;
use nalgebra::{DMatrix, Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};
use std::f64::consts::TAU;
use thiserror::Error;

type Matrix9 = SMatrix<f64, 9, 9>;

/// The distinct entries `(r, q)`, `r ≤ q`, of a symmetric 3×3 matrix, in the order of
/// [`sym3`].
const SYM3: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// The index in [`SYM3`] of entry `(r, q)` (either order) of a symmetric 3×3 matrix.
#[inline]
fn sym3(r: usize, q: usize) -> usize {
    const IDX: [[usize; 3]; 3] = [[0, 1, 2], [1, 3, 4], [2, 4, 5]];
    IDX[r][q]
}

/// The fewest targets a resection uses: six targets in general position give the twelve
/// equations the linear start needs ([`doc::model`](crate::doc::model#space-resection)), and gross-error rejection never goes
/// below it.
pub const MIN_TARGETS: usize = 6;

/// Below this conditioning of the linear start (see
/// [`ResectionReport::linear_conditioning`]) a start that leaves a target out of its
/// fan's reach, or from which the refinement does not converge, is reported as
/// [`ResectionError::DegenerateGeometry`] rather than as [`ResectionError::Unreachable`]
/// or a non-converged report: in simulation, well-spread sets of eight or more
/// targets stay above 1e-3, while nearly coplanar sets fall to the 1e-6 level.
pub const WEAK_CONDITIONING: f64 = 1e-4;

/// The smallest [`ResectionReport::normal_conditioning`] accepted whatever
/// [`ResectionOptions::degeneracy_threshold`] says: below it the inversion of the
/// normal matrix loses more than about 2 % of the covariance to rounding
/// (relative error ≈ ε_machine / c² = 2.2e-16 / 1e-14), so its σ would be noise —
/// a near-singular normal matrix would otherwise give σ of 1e10 rad as though
/// they were measured.
pub const MIN_NORMAL_CONDITIONING: f64 = 1e-7;

/// The fewest scan angles the linear start needs (12 unknowns `vec R, t` up to the
/// homogeneous scale: 12 equations for the 13 columns).
pub const MIN_OBSERVATIONS: usize = 12;

/// Errors of resection: the solve could not run. Each names the item and the reason.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ResectionError {
    /// Fewer usable targets than needed.
    #[error("resection: {got} usable targets, at least {needed} needed")]
    TooFewTargets {
        /// Needed.
        needed: usize,
        /// Given (after removing misses and rejected gross errors).
        got: usize,
    },
    /// Fewer scan angles than the linear start needs.
    #[error("resection: {got} scan angles, at least {needed} needed for the linear start")]
    TooFewObservations {
        /// Needed ([`MIN_OBSERVATIONS`]).
        needed: usize,
        /// Given.
        got: usize,
    },
    /// The targets do not determine the pose (coplanar, collinear, or seen by one fan
    /// only), measured by `quantity` against `threshold`.
    #[error("resection: degenerate target geometry: {quantity} = {value:.3e} is below {threshold:.1e} (coplanar or collinear targets, or too few fans seen)")]
    DegenerateGeometry {
        /// What was measured.
        quantity: &'static str,
        /// Its value.
        value: f64,
        /// The threshold it fell below.
        threshold: f64,
    },
    /// A target position or a scan angle is NaN or infinite.
    #[error("resection: {item} is not a finite number")]
    NonFinite {
        /// What was not finite (e.g. "position of target P03").
        item: String,
    },
    /// An observation refers to a target beyond the target list.
    #[error("resection: observation {observation} refers to target {target}, but only {count} targets are given")]
    TargetOutOfRange {
        /// Index of the observation.
        observation: usize,
        /// The target index it gives.
        target: usize,
        /// How many targets there are.
        count: usize,
    },
    /// Two observations (each with an angle) of the same target.
    #[error("resection: target {id} is observed twice (observations {first} and {second})")]
    DuplicateTarget {
        /// The target's id.
        id: String,
        /// The first observation.
        first: usize,
        /// The second.
        second: usize,
    },
    /// A scan angle outside `[0, 2π)`.
    #[error("resection: target {id}, fan {}: scan angle {angle} rad is outside [0, 2π)", .fan + 1)]
    AngleOutOfRange {
        /// The target's id.
        id: String,
        /// The fan (0-based).
        fan: usize,
        /// The angle given.
        angle: f64,
    },
    /// At the solved pose (or an iterate of it) a fan cannot reach a target it saw.
    #[error("resection: target {id}: {source}")]
    Unreachable {
        /// The target's id.
        id: String,
        /// The sensor model's error.
        #[source]
        source: SensorError,
    },
    /// An option that cannot be used.
    #[error("resection: option {option} = {value} is invalid: {reason}")]
    InvalidOptions {
        /// The option's name.
        option: &'static str,
        /// Its value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
    /// A sensor-model error (e.g. a fan the transmitter does not have).
    #[error("resection: {0}")]
    Sensor(#[from] SensorError),
    /// The transmitter has more fans than resection handles.
    #[error("resection: the transmitter has {count} fans, at most {max} are supported")]
    TooManyFans {
        /// Its fans.
        count: usize,
        /// [`MAX_FANS`].
        max: usize,
    },
}

/// Settings of [`resect`]. Every default is documented with its reason.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResectionOptions {
    /// 1σ of a scan angle, radians. Default 2.6″/3 ≈ 0.87″ ([`doc::model`](crate::doc::model#space-resection); the paper's 2.6″
    /// is a 3σ figure).
    pub scan_angle_sigma: f64,
    /// 1σ of each target coordinate, metres. Default 0 (targets taken as exact; the
    /// calibration sets the dataset's value, 25 µm by [`doc::model`](crate::doc::model#space-resection)).
    pub target_sigma: f64,
    /// Iteration limit of the refinement (each solve). Default 50: from the linear start
    /// Gauss–Newton converges in 2–5 iterations; the limit only catches pathologies.
    pub max_iterations: usize,
    /// The refinement stops when `max(‖δ‖, ‖ε‖ / L)` of a step is below this (radians;
    /// `L` the rms target range); that last step is applied. Default 1e-8 rad, ≈ 1/400
    /// of σ_θ: Gauss–Newton converges at least linearly at a rate far below 1 here, so
    /// the error left after the applied step is orders of magnitude smaller still.
    pub step_tolerance: f64,
    /// The linear start is refused when its conditioning
    /// ([`ResectionReport::linear_conditioning`]) is below this, and the solution when
    /// the conditioning of its normal matrix
    /// ([`ResectionReport::normal_conditioning`]) is below the larger of this and
    /// [`MIN_NORMAL_CONDITIONING`] ([`ResectionError::DegenerateGeometry`]). Default
    /// 1e-6: exactly coplanar or collinear targets give ~1e-8 or less; in simulation
    /// (targets at 3–8 m, heights ±1.5 m) random minimal sets of six targets fall
    /// below 1e-6 about 0.1 % of the time, sets of eight or more never below 1e-3,
    /// and the refinement converged from every start above 1e-6 (5000 noisy
    /// six-target sets).
    pub degeneracy_threshold: f64,
    /// Whether gross errors are removed. Default `true`; `false` turns removal off
    /// whatever [`tests`](Self::tests)`.reject` says (the model test is still made and
    /// the worst item still named).
    pub reject_gross_errors: bool,
    /// **Deprecated, ignored.** The old rejection threshold (a multiple of a robust
    /// scale). Gross errors are now found by data snooping at the significance of
    /// [`tests`](Self::tests) (module docs), which keeps the stated false-alarm rate;
    /// a σ-multiple cannot. Kept so that code setting it still compiles; it is no
    /// longer validated.
    pub gross_error_threshold: f64,
    /// The model test and data snooping: significance α of the global test and of the
    /// whole search (default 0.1 %), power of the minimal detectable biases (80 %),
    /// whether found items are removed (`true`) and at most how many (3).
    pub tests: TestOptions,
}

impl Default for ResectionOptions {
    fn default() -> Self {
        Self {
            scan_angle_sigma: 2.6 / 3.0 * crate::sensors::ARCSEC,
            target_sigma: 0.0,
            max_iterations: 50,
            step_tolerance: 1e-8,
            degeneracy_threshold: 1e-6,
            reject_gross_errors: true,
            gross_error_threshold: 5.0,
            tests: TestOptions::default(),
        }
    }
}

impl ResectionOptions {
    fn validate(&self) -> Result<(), ResectionError> {
        let bad = |option, value, reason| {
            Err(ResectionError::InvalidOptions {
                option,
                value,
                reason,
            })
        };
        if !(self.scan_angle_sigma > 0.0 && self.scan_angle_sigma.is_finite()) {
            return bad(
                "scan_angle_sigma",
                self.scan_angle_sigma,
                "must be positive and finite",
            );
        }
        if !(self.target_sigma >= 0.0 && self.target_sigma.is_finite()) {
            return bad(
                "target_sigma",
                self.target_sigma,
                "must be non-negative and finite",
            );
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "must be at least 1");
        }
        if !(self.step_tolerance > 0.0 && self.step_tolerance.is_finite()) {
            return bad(
                "step_tolerance",
                self.step_tolerance,
                "must be positive and finite",
            );
        }
        if !(self.degeneracy_threshold >= 0.0 && self.degeneracy_threshold < 1.0) {
            return bad(
                "degeneracy_threshold",
                self.degeneracy_threshold,
                "must lie in [0, 1)",
            );
        }
        if let Err((name, _)) = self.tests.validate() {
            let (option, value) = if name == "power" {
                ("tests.power", self.tests.power)
            } else {
                ("tests.significance", self.tests.significance)
            };
            return bad(option, value, "must be a probability in (0, 1)");
        }
        Ok(())
    }

    /// Whether found gross errors are removed.
    fn rejects(&self) -> bool {
        self.reject_gross_errors && self.tests.reject
    }
}

/// The residual of one scan angle at the solved pose, with its test and reliability.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ObservationResidual {
    /// Index of the observation in the slice given to [`resect`].
    pub observation: usize,
    /// Index of the target (its id is `targets[target].id`).
    pub target: usize,
    /// The fan (0-based).
    pub fan: usize,
    /// `wrap(θ_obs − θ̂)`, radians in (−π, π].
    pub angle: f64,
    /// The signed distance of the target from the plane of the fan at the observed
    /// angle, `(Rz(θ_obs) n_m) · p_T + d_m`, metres (paper eq. 6): the residual in
    /// metres at the target's range. From the model's local plane (fitted to its swept
    /// surface where it has none; NaN where none could be had).
    pub distance: f64,
    /// `angle` divided by its effective σ, `√(C_k)_mm` (scan angle and target).
    pub normalised: f64,
    /// Baarda's w-test statistic `w_i = (Wv)_i / √(W Q_v W)_ii` (module docs):
    /// standard normal when the angle is sound. NaN for an angle not used, or one the
    /// fit cannot check (redundancy number ≈ 0).
    pub w: f64,
    /// The redundancy number `r_i = (Q_v W)_ii` in [0, 1]: the share of a gross error
    /// in this angle that shows in its residual (the `r_i` of the used angles sum to
    /// the redundancy). NaN for an angle not used.
    pub redundancy_number: f64,
    /// The minimal detectable bias of this angle, radians: `∇_i = δ₀ / √(W Q_v W)_ii`
    /// (`= σ_i δ₀ / √r_i` for uncorrelated weights), `δ₀ = z_{1−α₀/2} + z_γ` at the
    /// per-item significance α₀ of the search and the power γ of
    /// [`ResectionOptions::tests`]. Infinite where the fit cannot check the angle; NaN
    /// for an angle not used.
    pub mdb: f64,
    /// Whether the observation was used in the final solve (false for angles and
    /// targets removed as gross errors).
    pub used: bool,
}

/// A target removed as a gross error: the whole target (both of its angles, as a
/// receiver knocked off its nest), or the last of its angles. Kept for compatibility;
/// [`ResectionReport::gross_errors`] has the full account.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct RejectedTarget {
    /// Index of the target.
    pub target: usize,
    /// Its id.
    pub id: String,
    /// `√T` of the item that removed it ([`GrossError::statistic`]).
    pub normalised_residual: f64,
    /// `√critical` of that item ([`GrossError::critical`]): the threshold `√T`
    /// exceeded.
    pub threshold: f64,
}

/// The result of [`resect`].
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ResectionReport {
    /// `p_T = R_HT p_H + t_HT`.
    pub pose: Pose<H, T>,
    /// 6×6 a-priori covariance of `(δ, ε)`: `R ← exp([δ]×) R` (δ in T), `t ← t + ε`;
    /// `(JᵀWJ)⁻¹` (scan angles and target positions, under the declared σ). See
    /// [`covariance_posterior`](Self::covariance_posterior) for the covariance scaled
    /// by what the residuals say.
    pub covariance: Matrix6<f64>,
    /// Covariance from the scan-angle noise alone,
    /// `(JᵀWJ)⁻¹ JᵀW Σ_θ W J (JᵀWJ)⁻¹` (a-priori).
    pub covariance_scan: Matrix6<f64>,
    /// `∂(δ, ε) / ∂p_H`, 6 × 3K for the K targets given (zero columns for unused
    /// ones): `−(JᵀWJ)⁻¹ JᵀW J_p`.
    pub target_sensitivity: DMatrix<f64>,
    /// Scan-angle rms residual of the observations used, radians.
    pub rms_residual: f64,
    /// Iterations of the refinement (summed over the re-solves after rejections).
    pub iterations: usize,
    /// How the (last) refinement ended.
    pub termination: Termination,
    /// Every scan angle's residual at the solved pose, in the order of the observations
    /// and fans (removed angles and targets included, marked `used: false`).
    pub residuals: Vec<ObservationResidual>,
    /// Targets removed as gross errors (whole, or their last angle), in the order
    /// removed. Every removal is also in [`gross_errors`](Self::gross_errors).
    pub rejected: Vec<RejectedTarget>,
    /// The conditioning of the linear start, `κ = √(λ₂ / tr M)`: `M` is the 9×9 Schur
    /// complement of the normalised Gram matrix after eliminating `(t', w)`, `λ₂` its
    /// second-smallest eigenvalue (the smallest belongs to the solution), so `κ` is
    /// the second-smallest singular value of the reduced system relative to its rms
    /// scale. Zero for coplanar or collinear targets; compared with
    /// [`ResectionOptions::degeneracy_threshold`]. Computed by deflated inverse
    /// iteration, and exactly (faer eigenvalues) when below 10× the threshold.
    pub linear_conditioning: f64,
    /// The conditioning of the normal matrix `N = JᵀWJ` at the solution, on scaled
    /// quantities: `c = 1 / √(max_i N_ii (N⁻¹)_ii)` — one over the square root of the
    /// largest variance-inflation factor, 1 when the six parameters are determined
    /// independently, 0 when the targets leave a combination of them undetermined.
    /// Unlike a pivot of the Cholesky factor it does not depend on the units of the
    /// parameters. The solve is refused below
    /// `max(degeneracy_threshold, MIN_NORMAL_CONDITIONING)`.
    pub normal_conditioning: f64,
    /// The global model test (module docs): `Ω = vᵀWv` of the used scan angles under
    /// the declared noise (`W` the errors-in-variables weights of
    /// [`ResectionOptions::scan_angle_sigma`] and
    /// [`target_sigma`](ResectionOptions::target_sigma)), redundancy `r` = (scan
    /// angles used) − 6, its p-value and pass/fail at the significance of
    /// [`ResectionOptions::tests`]. **When `fit.passed` is false the pose and its
    /// covariance are not to be trusted**: see [`worst`](Self::worst).
    pub fit: ModelTest,
    /// Gross errors found by data snooping, in the order found: those removed
    /// (`removed: true`), then possibly one that was significant but could not be
    /// removed (removal off, [`TestOptions::max_rejections`] reached, or it would
    /// leave fewer than [`MIN_TARGETS`] targets or [`MIN_OBSERVATIONS`] angles).
    pub gross_errors: Vec<GrossError>,
    /// When the final model test fails: the candidate with the largest
    /// `statistic / critical` at the final solution (significant or not, never
    /// removed) — the item most at odds with the model. `None` when the test passes.
    pub worst: Option<GrossError>,
}

impl ResectionReport {
    /// The a-posteriori covariance `σ̂₀² · (JᵀWJ)⁻¹`, `σ̂₀² = Ω / r` the variance factor
    /// of [`fit`](Self::fit): the a-priori [`covariance`](Self::covariance) rescaled to
    /// the noise the residuals show. Both estimate the same thing when the model test
    /// passes; `σ̂₀²` itself is uncertain (relative σ `√(2/r)`, 38 % for ten targets),
    /// so the a-priori covariance is the better one for a passing fit, and this one
    /// says how far off a failing fit's σ is.
    pub fn covariance_posterior(&self) -> Matrix6<f64> {
        self.covariance * self.fit.variance_factor
    }

    /// Whether the pose can be used: the model test passed.
    pub fn is_trusted(&self) -> bool {
        self.fit.passed && self.termination.converged()
    }
}

/// One usable observation, validated, for a transmitter of at most `F` fans.
#[derive(Debug, Clone, Copy)]
pub(super) struct Obs<const F: usize> {
    /// Index in the observation slice.
    index: usize,
    /// Index of the target.
    pub(super) target: usize,
    /// `p_H`.
    p: Vector3<f64>,
    /// Which fans were seen.
    pub(super) seen: [bool; F],
    /// Each observed angle with its cosine and sine.
    ang: [Seen; F],
    /// The plane `(n, d)` of each seen fan at its observed angle (the model's local
    /// plane, or one fitted to its surface), for the linear start and the distances.
    plane: [Option<(Vector3<f64>, f64)>; F],
}

impl<const F: usize> Obs<F> {
    /// The number of fans seen.
    pub(super) fn count(&self) -> usize {
        self.seen.iter().filter(|&&s| s).count()
    }
}

/// The normal equations at one pose.
#[derive(Debug, Clone, Copy)]
struct Normal {
    n: Matrix6<f64>,
    b: Vector6<f64>,
    cost: f64,
}

/// Per target: the F×6 Jacobian `∂θ̂/∂(δ, ε)`, the F×3 `∂θ̂/∂p_T`, residuals, and the
/// weight `C_k⁻¹` (zero rows/columns for a fan not seen).
#[derive(Debug, Clone, Copy)]
pub(super) struct TargetTerms<const F: usize> {
    pub(super) j: SMatrix<f64, F, 6>,
    /// `∂θ̂/∂p_T` (rows); `∂θ̂/∂p_H = g R`.
    g: SMatrix<f64, F, 3>,
    pub(super) r: SVector<f64, F>,
    pub(super) w: SMatrix<f64, F, F>,
    /// The diagonal of `C_k`.
    c: SVector<f64, F>,
}

impl<const F: usize> TargetTerms<F> {
    fn zeros() -> Self {
        Self {
            j: SMatrix::zeros(),
            g: SMatrix::zeros(),
            r: SVector::zeros(),
            w: SMatrix::zeros(),
            c: SVector::zeros(),
        }
    }
}

fn target_terms<K: Kernel, const F: usize>(
    kernel: &K,
    r_ht: &Matrix3<f64>,
    t: &Vector3<f64>,
    o: &Obs<F>,
    var_theta: f64,
    var_p: f64,
) -> Result<TargetTerms<F>, SensorError> {
    let mut tt = TargetTerms::zeros();
    target_terms_into(kernel, r_ht, t, o, var_theta, var_p, &mut tt)?;
    Ok(tt)
}

/// [`target_terms`] written in place (the normal equations' loop fills its terms
/// without moving them).
#[inline]
fn target_terms_into<K: Kernel, const F: usize>(
    kernel: &K,
    r_ht: &Matrix3<f64>,
    t: &Vector3<f64>,
    o: &Obs<F>,
    var_theta: f64,
    var_p: f64,
    out: &mut TargetTerms<F>,
) -> Result<(), SensorError> {
    let q = r_ht * o.p;
    let p_t = q + t;
    // Written in place (no assembled copy): rows of unseen fans stay zero.
    out.j = SMatrix::zeros();
    out.g = SMatrix::zeros();
    out.r = SVector::zeros();
    out.w = SMatrix::zeros();
    out.c = SVector::zeros();
    let mut nseen = 0usize;
    for m in 0..F {
        if !o.seen[m] {
            continue;
        }
        nseen += 1;
        let (res, gm) = kernel
            .residual(m, &o.ang[m], &p_t)
            .map_err(|e| name_fan(m, &p_t, e))?;
        out.r[m] = res;
        // ∂θ/∂δ = gᵀ(−[q]×) = (q × g)ᵀ ; ∂θ/∂ε = gᵀ ; ∂θ/∂p_H = gᵀ R.
        let qg = q.cross(&gm);
        out.j[(m, 0)] = qg.x;
        out.j[(m, 1)] = qg.y;
        out.j[(m, 2)] = qg.z;
        out.j[(m, 3)] = gm.x;
        out.j[(m, 4)] = gm.y;
        out.j[(m, 5)] = gm.z;
        out.g[(m, 0)] = gm.x;
        out.g[(m, 1)] = gm.y;
        out.g[(m, 2)] = gm.z;
    }
    // C_k = σ_θ² I + σ_p² G Gᵀ (R drops out: G = [gᵀR], G Gᵀ = [g_i · g_j]).
    let gt = &out.g;
    if var_p == 0.0 || nseen == 1 {
        for m in 0..F {
            if o.seen[m] {
                let g2 =
                    gt[(m, 0)] * gt[(m, 0)] + gt[(m, 1)] * gt[(m, 1)] + gt[(m, 2)] * gt[(m, 2)];
                out.c[m] = var_theta + var_p * g2;
                out.w[(m, m)] = 1.0 / out.c[m];
            }
        }
    } else if F == 2 {
        // Both fans seen: the 2×2 inverse in closed form.
        let dot = |a: usize, b: usize| {
            gt[(a, 0)] * gt[(b, 0)] + gt[(a, 1)] * gt[(b, 1)] + gt[(a, 2)] * gt[(b, 2)]
        };
        let c00 = var_theta + var_p * dot(0, 0);
        let c11 = var_theta + var_p * dot(1, 1);
        let c01 = var_p * dot(0, 1);
        let inv_det = 1.0 / (c00 * c11 - c01 * c01);
        out.c[0] = c00;
        out.c[1] = c11;
        out.w[(0, 0)] = c11 * inv_det;
        out.w[(1, 1)] = c00 * inv_det;
        out.w[(0, 1)] = -c01 * inv_det;
        out.w[(1, 0)] = -c01 * inv_det;
    } else {
        // Unseen rows of G are zero, so their part of C is the unit diagonal here.
        let mut cm = gt * gt.transpose() * var_p;
        for m in 0..F {
            if o.seen[m] {
                cm[(m, m)] += var_theta;
                out.c[m] = cm[(m, m)];
            } else {
                cm[(m, m)] = 1.0;
            }
        }
        let mut w = cm.try_inverse().ok_or_else(|| SensorError::NonFinite {
            item: "weight matrix of a target's scan angles".into(),
        })?;
        for m in 0..F {
            if !o.seen[m] {
                w[(m, m)] = 0.0;
            }
        }
        out.w = w;
    }
    Ok(())
}

/// The error of fan `m` at `p_t` where [`Kernel::try_residual`] failed (cold): the
/// kernel's own, named by [`name_fan`].
#[cold]
#[inline(never)]
fn residual_error<K: Kernel>(kernel: &K, m: usize, seen: &Seen, p_t: &Vector3<f64>) -> SensorError {
    match kernel.residual(m, seen, p_t) {
        Err(e) => name_fan(m, p_t, e),
        Ok(_) => SensorError::NonFinite {
            item: format!(
                "scan angle of fan {} (the kernel's residual is unstable)",
                m + 1
            ),
        },
    }
}

struct Problem<'a, K> {
    targets: &'a [Target],
    kernel: &'a K,
    var_theta: f64,
    var_p: f64,
}

impl<K: Kernel> Problem<'_, K> {
    fn unreachable<const F: usize>(&self, o: &Obs<F>, source: SensorError) -> ResectionError {
        ResectionError::Unreachable {
            id: self.targets[o.target].id.clone(),
            source,
        }
    }

    /// `JᵀWJ`, `JᵀWr` and the cost at a pose. No allocation.
    fn normal<const F: usize>(
        &self,
        obs: &[Obs<F>],
        r_ht: &Matrix3<f64>,
        t: &Vector3<f64>,
        terms: &mut Vec<TargetTerms<F>>,
    ) -> Result<Normal, ResectionError> {
        let mut n = Matrix6::zeros();
        let mut b = Vector6::zeros();
        let mut cost = 0.0;
        // Filled in place: after the first call the length is already right.
        terms.resize(obs.len(), TargetTerms::zeros());
        for (o, tt) in obs.iter().zip(terms.iter_mut()) {
            if F == 2 && o.seen[0] && o.seen[1] {
                // The common case, two fans both seen: the same operations in the same
                // order as below (the same bits), with the terms kept in registers.
                self.both_fans(o, r_ht, t, tt, &mut n, &mut b, &mut cost)
                    .map_err(|e| self.unreachable(o, e))?;
                continue;
            }
            target_terms_into(self.kernel, r_ht, t, o, self.var_theta, self.var_p, tt)
                .map_err(|e| self.unreachable(o, e))?;
            let tt = &*tt;
            // W J and W r by fixed-size loops; the lower triangle of JᵀWJ only
            // (entry (a, c), c ≥ a, at (c, a): column a, contiguous), mirrored below.
            let mut wj = [[0.0f64; 6]; F];
            let mut wr = [0.0f64; F];
            for m in 0..F {
                for l in 0..F {
                    let w = tt.w[(m, l)];
                    for a in 0..6 {
                        wj[m][a] += w * tt.j[(l, a)];
                    }
                    wr[m] += w * tt.r[l];
                }
            }
            for a in 0..6 {
                for c in a..6 {
                    let mut sum = 0.0;
                    for m in 0..F {
                        sum += tt.j[(m, a)] * wj[m][c];
                    }
                    n[(c, a)] += sum;
                }
                let mut sum = 0.0;
                for m in 0..F {
                    sum += tt.j[(m, a)] * wr[m];
                }
                b[a] += sum;
            }
            for m in 0..F {
                cost += tt.r[m] * wr[m];
            }
        }
        for a in 0..6 {
            for c in 0..a {
                n[(c, a)] = n[(a, c)];
            }
        }
        Ok(Normal { n, b, cost })
    }

    /// One target of a two-fan transmitter seen by both fans: its terms
    /// ([`target_terms_into`]) written to `out` and its part of `JᵀWJ`, `JᵀWr` and the
    /// cost added, by exactly the operations of [`target_terms_into`] and the generic
    /// loop of [`normal`](Self::normal) in their order (so the same numbers, to the
    /// last bit but for the sign of a zero), without reading the terms back from
    /// memory. `F ≥ 2`, fans 0 and 1 seen.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn both_fans<const F: usize>(
        &self,
        o: &Obs<F>,
        r_ht: &Matrix3<f64>,
        t: &Vector3<f64>,
        out: &mut TargetTerms<F>,
        n: &mut Matrix6<f64>,
        b: &mut Vector6<f64>,
        cost: &mut f64,
    ) -> Result<(), SensorError> {
        let q = r_ht * o.p;
        let p_t = q + t;
        let Some((r0, g0)) = self.kernel.try_residual(0, &o.ang[0], &p_t) else {
            return Err(residual_error(self.kernel, 0, &o.ang[0], &p_t));
        };
        let Some((r1, g1)) = self.kernel.try_residual(1, &o.ang[1], &p_t) else {
            return Err(residual_error(self.kernel, 1, &o.ang[1], &p_t));
        };
        let qg0 = q.cross(&g0);
        let qg1 = q.cross(&g1);
        let j0 = [qg0.x, qg0.y, qg0.z, g0.x, g0.y, g0.z];
        let j1 = [qg1.x, qg1.y, qg1.z, g1.x, g1.y, g1.z];
        let (var_theta, var_p) = (self.var_theta, self.var_p);
        let d00 = g0.x * g0.x + g0.y * g0.y + g0.z * g0.z;
        let d11 = g1.x * g1.x + g1.y * g1.y + g1.z * g1.z;
        // The weights, as target_terms_into: diagonal without target noise, else the
        // 2×2 inverse in closed form.
        let (c00, c11, w00, w11, w01) = if var_p == 0.0 {
            let c00 = var_theta + var_p * d00;
            let c11 = var_theta + var_p * d11;
            (c00, c11, 1.0 / c00, 1.0 / c11, 0.0)
        } else {
            let d01 = g0.x * g1.x + g0.y * g1.y + g0.z * g1.z;
            let c00 = var_theta + var_p * d00;
            let c11 = var_theta + var_p * d11;
            let c01 = var_p * d01;
            let inv_det = 1.0 / (c00 * c11 - c01 * c01);
            (c00, c11, c11 * inv_det, c00 * inv_det, -c01 * inv_det)
        };
        // W J and W r: the generic loop's sums in its order (it starts them from
        // zero, `0 + x = x` but for the sign of a zero result).
        let mut wj0 = [0.0f64; 6];
        let mut wj1 = [0.0f64; 6];
        for a in 0..6 {
            wj0[a] = w00 * j0[a] + w01 * j1[a];
            wj1[a] = w01 * j0[a] + w11 * j1[a];
        }
        let wr0 = w00 * r0 + w01 * r1;
        let wr1 = w01 * r0 + w11 * r1;
        // Entry (a, c), c ≥ a, is summed into the lower triangle, at (c, a): column a
        // of the column-major matrix, contiguous (the caller mirrors it).
        for a in 0..6 {
            for c in a..6 {
                n[(c, a)] += j0[a] * wj0[c] + j1[a] * wj1[c];
            }
            b[a] += j0[a] * wr0 + j1[a] * wr1;
        }
        *cost += r0 * wr0;
        *cost += r1 * wr1;
        // The terms, for what follows the solve (unseen rows: none).
        for a in 0..6 {
            out.j[(0, a)] = j0[a];
            out.j[(1, a)] = j1[a];
        }
        for c in 0..3 {
            out.g[(0, c)] = j0[3 + c];
            out.g[(1, c)] = j1[3 + c];
        }
        out.r[0] = r0;
        out.r[1] = r1;
        out.c[0] = c00;
        out.c[1] = c11;
        out.w[(0, 0)] = w00;
        out.w[(1, 1)] = w11;
        out.w[(0, 1)] = w01;
        out.w[(1, 0)] = w01;
        Ok(())
    }

    /// The homogeneous linear start (see the module docs). Returns the pose and the
    /// conditioning `κ` of the reduced system.
    fn linear_start<const F: usize>(
        &self,
        obs: &[Obs<F>],
        threshold: f64,
    ) -> Result<(Matrix3<f64>, Vector3<f64>, f64), ResectionError> {
        let nt = obs.len() as f64;
        let c = obs.iter().fold(Vector3::zeros(), |a, o| a + o.p) / nt;
        let s = (obs.iter().map(|o| (o.p - c).norm_squared()).sum::<f64>() / nt).sqrt();
        let s = if s > 0.0 { s } else { 1.0 };
        // The offset column's scale is free in the homogeneous system: it is brought to
        // unit rms (its entries are ±d_m / s, a few 1e-3 or less, and would otherwise
        // make G_tt below nearly singular).
        let (mut rows, mut dsum) = (0usize, 0.0);
        for o in obs {
            for m in 0..F {
                if let (true, Some((_, d))) = (o.seen[m], o.plane[m]) {
                    rows += 1;
                    dsum += d * d;
                }
            }
        }
        let kappa = if dsum > 0.0 {
            (rows as f64 / dsum).sqrt()
        } else {
            0.0
        };
        // Gram matrix G = AᵀA of the 13 columns [a ⊗ p', a, κ d], target by target:
        // with S = Σ_m a_m a_mᵀ, u = Σ_m κ d_m a_m and e = Σ_m κ² d_m² over its fans,
        // G_rr += S ⊗ p'p'ᵀ, G_rt += S ⊗ p', G_rw += u ⊗ p', G_tt += S, G_tw += u,
        // G_ww += e. Only the distinct entries are summed (S and p'p'ᵀ symmetric: 6
        // each, so 36 of G_rr, 18 of G_rt, 6 of G_tt), and G is filled from them once.
        let mut acc_rr = [0.0f64; 36];
        let mut acc_rt = [0.0f64; 18];
        let mut acc_tt = [0.0f64; 6];
        let mut acc_rw = [0.0f64; 9];
        let mut acc_tw = [0.0f64; 3];
        let mut acc_ww = 0.0f64;
        for o in obs {
            let mut s6 = [0.0f64; 6];
            let mut u = [0.0f64; 3];
            let mut e = 0.0;
            let mut any = false;
            for m in 0..F {
                if !o.seen[m] {
                    continue;
                }
                let Some((an, d)) = o.plane[m] else { continue };
                any = true;
                let kd = kappa * d;
                for (i, &(r, q)) in SYM3.iter().enumerate() {
                    s6[i] += an[r] * an[q];
                }
                for r in 0..3 {
                    u[r] += kd * an[r];
                }
                e += kd * kd;
            }
            if !any {
                continue;
            }
            let pv = (o.p - c) / s;
            let pp = [pv.x, pv.y, pv.z];
            let mut p6 = [0.0f64; 6];
            for (j, &(cc, ee)) in SYM3.iter().enumerate() {
                p6[j] = pp[cc] * pp[ee];
            }
            for i in 0..6 {
                for j in 0..6 {
                    acc_rr[6 * i + j] += s6[i] * p6[j];
                }
                for cc in 0..3 {
                    acc_rt[3 * i + cc] += s6[i] * pp[cc];
                }
                acc_tt[i] += s6[i];
            }
            for r in 0..3 {
                for cc in 0..3 {
                    acc_rw[3 * r + cc] += u[r] * pp[cc];
                }
                acc_tw[r] += u[r];
            }
            acc_ww += e;
        }
        // The blocks of G from the sums, as the Schur complements below read them
        // (no 13×13 matrix): the kept block G_kept (rows and columns 0–8: vec R as
        // (r, cc) ↦ 3r + cc; 9: w), its coupling to t', G_kept,t (10×3), and
        // G_tt = acc_tt (the same numbers, copied once).
        let mut gk = [[0.0f64; 10]; 10];
        let mut gt = [[0.0f64; 3]; 10];
        for r in 0..3 {
            for cc in 0..3 {
                let i = 3 * r + cc;
                for q in 0..3 {
                    let srq = 6 * sym3(r, q);
                    for ee in 0..3 {
                        gk[i][3 * q + ee] = acc_rr[srq + sym3(cc, ee)];
                    }
                    gt[i][q] = acc_rt[3 * sym3(r, q) + cc];
                }
                gk[i][9] = acc_rw[i];
                gk[9][i] = acc_rw[i];
            }
        }
        gt[9] = acc_tw;
        gk[9][9] = acc_ww;
        let degenerate = |value: f64| {
            ResectionError::DegenerateGeometry {
            quantity: "conditioning of the linear start (relative second-smallest singular value after eliminating t)",
            value,
            threshold,
        }
        };
        // Eliminate t' by the Schur complement over its 3×3 block, then w the same
        // way: M = G_rr − G_rt G_tt⁻¹ G_tr, whose null vector is vec R. The offsets
        // matter only through their part not explained by a shift of the origin along
        // z_T (d_m ∝ n_z,m is such a shift); where that part vanishes (e.g. every
        // d_m = 0) the w column carries nothing and is dropped.
        // By fixed-size loops over plain arrays (nalgebra's copies of strided views
        // iterate element by element, ~15 instructions each). Kept columns: vec R
        // (0–8) and w (9); X = G_tt⁻¹ G_t,kept; G₁₀ = G_kept − G_kept,t X.
        let g_aa = Matrix3::from_fn(|i, j| acc_tt[sym3(i, j)]);
        let ch_a = cholesky_lower(&g_aa).ok_or_else(|| degenerate(0.0))?;
        let mut x_a = [[0.0f64; 3]; 10];
        for (x, gc) in x_a.iter_mut().zip(&gt) {
            let sol = cholesky_solve(&ch_a, &Vector3::new(gc[0], gc[1], gc[2]));
            *x = [sol.x, sol.y, sol.z];
        }
        let mut g10 = [[0.0f64; 10]; 10];
        for ((row, gi), gki) in g10.iter_mut().zip(&gt).zip(&gk) {
            for ((v, xj), gij) in row.iter_mut().zip(&x_a).zip(gki) {
                let p = gi[0] * xj[0] + gi[1] * xj[1] + gi[2] * xj[2];
                *v = gij - p;
            }
        }
        // M = G_rr − g_rw g_rwᵀ / g_ww (w eliminated where it carries anything),
        // symmetrised.
        let g_ww = g10[9][9];
        let use_w = g_ww > 1e-10 * rows as f64;
        let mut mr = [[0.0f64; 9]; 9];
        for i in 0..9 {
            for j in 0..9 {
                mr[i][j] = if use_w {
                    g10[i][j] - g10[i][9] * g10[j][9] / g_ww
                } else {
                    g10[i][j]
                };
            }
        }
        let m_red = Matrix9::from_fn(|i, j| (mr[i][j] + mr[j][i]) * 0.5);
        let trace = m_red.trace();
        if !(trace > 0.0) || !trace.is_finite() {
            return Err(degenerate(0.0));
        }
        // Smallest eigenvector by shifted inverse iteration; the second-smallest
        // eigenvalue by inverse iteration deflated against it (a Rayleigh quotient, an
        // upper bound that converges fast).
        let shifted = m_red + Matrix9::identity() * (1e-13 * trace);
        let ch = cholesky_lower(&shifted).ok_or_else(|| degenerate(0.0))?;
        let mut x = SVector::<f64, 9>::from_fn(|i, _| 1.0 + 0.1 * i as f64);
        for _ in 0..2 {
            x = cholesky_solve(&ch, &x);
            x /= x.norm();
        }
        let mut y = SVector::<f64, 9>::from_fn(|i, _| if i % 2 == 0 { 1.0 } else { -0.7 });
        for _ in 0..3 {
            y -= x * x.dot(&y);
            y /= y.norm();
            y = cholesky_solve(&ch, &y);
            y -= x * x.dot(&y);
            y /= y.norm();
        }
        let mut lambda1 = y.dot(&(m_red * y)).max(0.0);
        let mut ratio = (lambda1 / trace).sqrt();
        if !(ratio >= 10.0 * threshold) {
            // Near or below the threshold: the exact eigenvalues (faer).
            if let Some(ev) = symmetric_eigenvalues(&m_red) {
                lambda1 = ev[1].max(0.0);
                ratio = (lambda1 / trace).sqrt();
            }
        }
        if !(ratio >= threshold) || !ratio.is_finite() {
            return Err(degenerate(ratio));
        }
        let mut mm = Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]);
        if mm.determinant() < 0.0 {
            mm = -mm;
        }
        let r_ht = match polar_rotation(&mm) {
            Some(r) => r,
            None => *Rotation::<H, T>::nearest(&mm, "linear-start rotation")
                .map_err(|_| degenerate(ratio))?
                .matrix(),
        };
        let t = self.solve_translation(obs, &r_ht, ratio, threshold)?;
        Ok((r_ht, t, ratio))
    }

    /// `t` by least squares with `R` held: `Σ a aᵀ t = −Σ a (d + a · R p)`.
    fn solve_translation<const F: usize>(
        &self,
        obs: &[Obs<F>],
        r_ht: &Matrix3<f64>,
        ratio: f64,
        threshold: f64,
    ) -> Result<Vector3<f64>, ResectionError> {
        let mut ata = Matrix3::zeros();
        let mut atb = Vector3::zeros();
        for o in obs {
            let q = r_ht * o.p;
            for m in 0..F {
                if !o.seen[m] {
                    continue;
                }
                let Some((an, d)) = o.plane[m] else { continue };
                for i in 0..3 {
                    for j in i..3 {
                        ata[(i, j)] += an[i] * an[j];
                    }
                }
                atb -= an * (d + an.dot(&q));
            }
        }
        for i in 0..3 {
            for j in 0..i {
                ata[(i, j)] = ata[(j, i)];
            }
        }
        cholesky_lower(&ata)
            .map(|ch| cholesky_solve(&ch, &atb))
            .ok_or(ResectionError::DegenerateGeometry {
                quantity: "conditioning of the linear start (the translation is undetermined)",
                value: ratio,
                threshold,
            })
    }

    /// Levenberg–Marquardt from `(r, t)` on the crate's engine ([`crate::lsq`]; see
    /// [`RefineProblem`]). Returns the final pose, its normal equations, iterations and
    /// termination.
    #[allow(clippy::type_complexity)]
    fn refine<const F: usize>(
        &self,
        obs: &[Obs<F>],
        r_ht: Matrix3<f64>,
        t: Vector3<f64>,
        opts: &ResectionOptions,
        start_conditioning: Option<f64>,
        terms: &mut Vec<TargetTerms<F>>,
    ) -> Result<(Matrix3<f64>, Vector3<f64>, Normal, usize, Termination), ResectionError> {
        let nt = obs.len() as f64;
        let scale = (obs
            .iter()
            .map(|o| (r_ht * o.p + t).norm_squared())
            .sum::<f64>()
            / nt)
            .sqrt()
            .max(1e-3);
        let trial = Vec::with_capacity(obs.len());
        let mut lsq = RefineProblem {
            problem: self,
            obs,
            current: terms,
            trial,
            scale,
            error: None,
        };
        match lsq::solve(&mut lsq, PoseParam { r: r_ht, t }, &refine_options(opts)) {
            Ok(sol) => {
                let ne = sol.normal;
                // The engine's g = Jᵀ W (−r) for r = θ_obs − θ̂ (see `RefineProblem`).
                let normal = Normal {
                    n: ne.hessian,
                    b: -ne.gradient,
                    cost: ne.cost,
                };
                Ok((sol.x.r, sol.x.t, normal, sol.iterations, sol.termination))
            }
            Err(_) => {
                let e = lsq
                    .error
                    .take()
                    .unwrap_or_else(|| ResectionError::NonFinite {
                        item: "normal equations of the refinement at its start".into(),
                    });
                Err(match (e, start_conditioning) {
                    // A linear start that puts a target out of its fan's reach comes from
                    // weak geometry (nearly coplanar targets): say so rather than blame
                    // the target.
                    (ResectionError::Unreachable { .. }, Some(c)) if c < WEAK_CONDITIONING => {
                        ResectionError::DegenerateGeometry {
                            quantity: "conditioning of the linear start (it leaves a target out of its fan's reach)",
                            value: c,
                            threshold: WEAK_CONDITIONING,
                        }
                    }
                    (e, _) => e,
                })
            }
        }
    }
}

/// The settings of resection's Levenberg–Marquardt on the engine: λ from 1e-9 scaled by
/// `diag(N)`, ÷10 (floor 1e-15) on a step that does not increase the cost, ×10 (from at
/// least 1e-6) otherwise, up to 1e10 (`NoProgress`); a step below the tolerance is
/// convergence only while λ < 1e-3 (heavy damping also makes steps short), and it is
/// then applied without a new evaluation (residuals to first order).
fn refine_options(opts: &ResectionOptions) -> lsq::Options {
    lsq::Options {
        max_iterations: opts.max_iterations,
        initial_damping: 1e-9,
        max_damping: 1e10,
        damping_update: lsq::DampingUpdate::Factors {
            decrease: 0.1,
            increase: 10.0,
            min: 1e-15,
            restart: 1e-6,
        },
        acceptance: lsq::Acceptance::CostNotIncreased,
        scaling: lsq::Scaling::Diagonal,
        step_tolerance: opts.step_tolerance,
        // λ < 1e-3: the largest double below it.
        converged_max_damping: f64::from_bits(1e-3f64.to_bits() - 1),
        apply_converged_step: true,
        ..lsq::Options::default()
    }
}

/// The pose `(R_HT, t)` as the engine's parameter: `(R, t) ⊞ (δ, ε) = (exp([δ]×) R, t + ε)`
/// (the rotation kept as a matrix, as the normal equations read it).
#[derive(Debug, Clone, Copy)]
struct PoseParam {
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

impl lsq::Manifold<6> for PoseParam {
    #[inline]
    fn retract(&self, dx: &Vector6<f64>) -> Self {
        let delta = Vector3::new(dx[0], dx[1], dx[2]);
        Self {
            r: *Rotation::<T, T>::exp(&delta).matrix() * self.r,
            t: self.t + Vector3::new(dx[3], dx[4], dx[5]),
        }
    }
    fn scale(&self) -> f64 {
        1.0 + self.t.norm()
    }
}

/// Resection's refinement as a problem of the engine. Its residuals are `−r` with
/// `r = wrap(θ_obs − θ̂)` and Jacobian `J = ∂θ̂/∂(δ, ε)`, so the engine's `g = −JᵀWr`
/// and its step `−(N + λD)⁻¹ g` is the step `(N + λD)⁻¹ JᵀWr` of the normal equations
/// (negation is exact: the same bits). The per-target terms are kept in two buffers,
/// the current pose's (`current`, the caller's) and the trial's, swapped on acceptance.
struct RefineProblem<'p, 'a, K, const F: usize> {
    problem: &'p Problem<'a, K>,
    obs: &'p [Obs<F>],
    current: &'p mut Vec<TargetTerms<F>>,
    trial: Vec<TargetTerms<F>>,
    /// RMS distance of the targets from the transmitter (≥ 1 mm): the translation's
    /// part of the step is measured in units of it.
    scale: f64,
    /// The error of the last evaluation that failed.
    error: Option<ResectionError>,
}

impl<K: Kernel, const F: usize> lsq::LeastSquares<6> for RefineProblem<'_, '_, K, F> {
    type Param = PoseParam;

    #[inline]
    fn normal_equations(&mut self, x: &PoseParam) -> Option<lsq::NormalEquations<6>> {
        match self.problem.normal(self.obs, &x.r, &x.t, &mut self.trial) {
            Ok(Normal { n, b, cost }) => Some(lsq::NormalEquations::new(n, -b, cost)),
            Err(e) => {
                self.error = Some(e);
                None
            }
        }
    }

    #[inline]
    fn step_size(&self, _x: &PoseParam, dx: &Vector6<f64>) -> f64 {
        let delta = Vector3::new(dx[0], dx[1], dx[2]);
        let eps = Vector3::new(dx[3], dx[4], dx[5]);
        delta.norm().max(eps.norm() / self.scale)
    }

    /// The converged step applied without a new evaluation: the residuals follow to
    /// first order (`r ← r − J dx`, exact to `O(dx²)`); the Jacobians and weights,
    /// which change by `O(dx)`, are kept.
    #[inline]
    fn apply_first_order(&mut self, dx: &Vector6<f64>) {
        for tt in self.current.iter_mut() {
            tt.r -= tt.j * dx;
        }
    }

    #[inline]
    fn accept(&mut self) {
        std::mem::swap(self.current, &mut self.trial);
    }
}

/// The rotation nearest to `m` (det `m` > 0) by Newton's iteration for the polar
/// factor, `X ← (X + X⁻ᵀ) / 2` from `X = m / ∛det m` — the same rotation as
/// [`Rotation::nearest`] (orthogonal Procrustes), quadratically convergent and without an
/// SVD. `None` if it does not converge in 12 steps (then the SVD is used).
fn polar_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let det = m.determinant();
    if !(det > 0.0) || !det.is_finite() {
        return None;
    }
    let mut x = m / det.cbrt();
    for _ in 0..12 {
        let xi = x.try_inverse()?;
        let next = (x + xi.transpose()) * 0.5;
        let change = max_abs_difference(&next, &x);
        x = next;
        if change < 1e-15 {
            let orth = (x.transpose() * x - Matrix3::identity()).abs().max();
            return (orth < 1e-13).then_some(x);
        }
    }
    None
}

/// `max_ij |a_ij − b_ij|` by a plain loop (nalgebra's `(a − b).abs().max()`, the same
/// number, goes through simba's SIMD-generic comparisons at several times the cost).
#[inline]
fn max_abs_difference(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let mut m = 0.0f64;
    for (x, y) in a.iter().zip(b.iter()) {
        let d = (x - y).abs();
        if d > m {
            m = d;
        }
    }
    m
}

/// The eigenvalues (nondecreasing) of a symmetric 9×9 matrix, by faer.
fn symmetric_eigenvalues(m: &Matrix9) -> Option<Vec<f64>> {
    let a = faer::Mat::<f64>::from_fn(9, 9, |i, j| m[(i, j)]);
    a.self_adjoint_eigenvalues(faer::Side::Lower).ok()
}

/// Validates the input and builds the usable observations (`nf` fans, `nf ≤ F`).
fn collect<K: Kernel, O: FanAngles, const F: usize>(
    kernel: &K,
    nf: usize,
    targets: &[Target],
    observations: &[O],
) -> Result<Vec<Obs<F>>, ResectionError> {
    // Which targets were seen: a bit mask for up to 128 targets (no allocation), else
    // a zeroed vector; the first observation of a duplicate is looked up again (cold).
    let mut mask = 0u128;
    let mut seen_big: Vec<bool> = if targets.len() > 128 {
        vec![false; targets.len()]
    } else {
        Vec::new()
    };
    let mut out = Vec::with_capacity(observations.len());
    for (i, ob) in observations.iter().enumerate() {
        let k = ob.target();
        if k >= targets.len() {
            return Err(ResectionError::TargetOutOfRange {
                observation: i,
                target: k,
                count: targets.len(),
            });
        }
        let tg = &targets[k];
        let mut seen = [false; F];
        let mut ang = [Seen::default(); F];
        for (m, angle) in ob.angles().iter().enumerate() {
            let Some(a) = *angle else { continue };
            if !a.is_finite() {
                return Err(ResectionError::NonFinite {
                    item: format!("scan angle of fan {} on target {}", m + 1, tg.id),
                });
            }
            if !(0.0..TAU).contains(&a) {
                return Err(ResectionError::AngleOutOfRange {
                    id: tg.id.clone(),
                    fan: m,
                    angle: a,
                });
            }
            if m >= nf {
                return Err(SensorError::NoSuchFan { fan: m, count: nf }.into());
            }
            seen[m] = true;
            ang[m] = Seen::for_kernel::<K>(a);
        }
        if !seen.iter().any(|&s| s) {
            continue;
        }
        let twice = if targets.len() > 128 {
            std::mem::replace(&mut seen_big[k], true)
        } else {
            let bit = 1u128 << k;
            let was = mask & bit != 0;
            mask |= bit;
            was
        };
        if twice {
            let first = observations[..i]
                .iter()
                .position(|o| o.target() == k && o.angles().iter().any(Option::is_some))
                .unwrap_or(0);
            return Err(ResectionError::DuplicateTarget {
                id: tg.id.clone(),
                first,
                second: i,
            });
        }
        if !tg.position.is_finite() {
            return Err(ResectionError::NonFinite {
                item: format!("position of target {}", tg.id),
            });
        }
        let mut plane = [None; F];
        for m in 0..F {
            if seen[m] {
                plane[m] = kernel.plane(m, &ang[m]);
            }
        }
        out.push(Obs {
            index: i,
            target: k,
            p: *tg.position.coords(),
            seen,
            ang,
            plane,
        });
    }
    Ok(out)
}

/// Resection of one posture: the pose `p_T = R_HT p_H + t_HT` of the transmitter from
/// the scan angles of at least [`MIN_TARGETS`] known targets, by a linear start and
/// maximum-likelihood refinement, with the global model test, data snooping of single
/// scan angles and whole targets, and per-angle reliability (see the module docs).
///
/// The transmitter is any [`SweepModel`] (monomorphised; `&dyn SweepModel` works too)
/// with at most [`MAX_FANS`] fans: the linear start uses its
/// [`local_plane`](SweepModel::local_plane) at each observed angle (a plane fitted to
/// the swept surface where it has none), the refinement and everything after it
/// [`scan_angle_with_gradient`](SweepModel::scan_angle_with_gradient) — or the fast
/// flat-fan kernel where the model declares its fans flat
/// ([`SweepModel::flat_fans`]). The observations are two-fan [`Observation`]s or
/// [`MultiFanObservation`](super::MultiFanObservation)s (any [`FanAngles`]).
///
/// **Check [`ResectionReport::fit`]**: `Ok` with `fit.passed == false` means the data
/// do not fit the model at the stated significance even after removing what the
/// search could (the worst item is in [`ResectionReport::worst`]) — the pose and its
/// covariance are then not to be trusted.
///
/// `observations[i].target` indexes `targets`; an observation with no angle is
/// ignored, and so are targets not observed (their columns of
/// [`target_sensitivity`](ResectionReport::target_sensitivity) are zero).
///
/// # Requirements
/// At least six observed targets and twelve scan angles, in general position (not
/// coplanar, not collinear); every angle in `[0, 2π)`; each target observed at most
/// once.
///
/// # Reference
/// Paper section 3.3 (ref. 11), eq. 6 (the swept plane); [`doc::model`, "Space resection"](crate::doc::model#space-resection).
///
/// # Errors
/// Invalid options; a transmitter of more than [`MAX_FANS`] fans; an observation of a
/// target index out of range, or of the same target twice; a non-finite target
/// position or angle (naming the target); an angle outside `[0, 2π)`; an angle for a
/// fan the transmitter does not have; fewer than six targets or twelve angles;
/// degenerate geometry (the measured conditioning and its threshold); a fan that cannot
/// reach a target at the solved pose (naming the target and the fan); a singular
/// normal matrix at the solution.
pub fn resect<M: SweepModel + ?Sized, O: FanAngles>(
    transmitter: &M,
    targets: &[Target],
    observations: &[O],
    options: &ResectionOptions,
) -> Result<ResectionReport, ResectionError> {
    options.validate()?;
    let nf = transmitter.fan_count();
    match transmitter
        .flat_fans()
        .filter(|f| f.len() == nf)
        .and_then(FlatKernel::new)
    {
        Some(kernel) => resect_with(&kernel, nf, targets, observations, options),
        None => resect_with(
            &ModelKernel(transmitter),
            nf,
            targets,
            observations,
            options,
        ),
    }
}

/// [`resect`] with the kernel chosen: the per-target blocks sized for the fans.
fn resect_with<K: Kernel, O: FanAngles>(
    kernel: &K,
    nf: usize,
    targets: &[Target],
    observations: &[O],
    options: &ResectionOptions,
) -> Result<ResectionReport, ResectionError> {
    if nf <= 2 {
        solve::<K, O, 2>(kernel, nf, targets, observations, options)
    } else if nf <= MAX_FANS {
        solve::<K, O, MAX_FANS>(kernel, nf, targets, observations, options)
    } else {
        Err(ResectionError::TooManyFans {
            count: nf,
            max: MAX_FANS,
        })
    }
}

fn solve<K: Kernel, O: FanAngles, const F: usize>(
    kernel: &K,
    nf: usize,
    targets: &[Target],
    observations: &[O],
    options: &ResectionOptions,
) -> Result<ResectionReport, ResectionError> {
    let mut obs = collect::<K, O, F>(kernel, nf, targets, observations)?;
    if obs.len() < MIN_TARGETS {
        return Err(ResectionError::TooFewTargets {
            needed: MIN_TARGETS,
            got: obs.len(),
        });
    }
    let n_angles: usize = obs.iter().map(Obs::count).sum();
    if n_angles < MIN_OBSERVATIONS {
        return Err(ResectionError::TooFewObservations {
            needed: MIN_OBSERVATIONS,
            got: n_angles,
        });
    }
    let problem = Problem {
        targets,
        kernel,
        var_theta: options.scan_angle_sigma.powi(2),
        var_p: options.target_sigma.powi(2),
    };
    let (r0, t0, ratio) = problem.linear_start(&obs, options.degeneracy_threshold)?;
    let alpha = options.tests.significance;
    let id_of = |k: usize| targets[k].id.clone();
    // Removed angles (an `Obs` with only the removed fans marked seen).
    let mut removed_obs: Vec<Obs<F>> = Vec::new();
    let mut rejected = Vec::new();
    let mut gross_errors: Vec<GrossError> = Vec::new();
    let mut worst = None;
    let mut total_iterations = 0;
    let (mut r_ht, mut t) = (r0, t0);
    let mut terms = Vec::with_capacity(obs.len());
    let mut first = true;
    let (termination, fit, n_inv, normal_conditioning) = loop {
        let start = first.then_some(ratio);
        first = false;
        let (r1, t1, normal, it, term) =
            problem.refine(&obs, r_ht, t, options, start, &mut terms)?;
        total_iterations += it;
        if let (Some(c), false) = (start, term.converged()) {
            if c < WEAK_CONDITIONING {
                return Err(ResectionError::DegenerateGeometry {
                    quantity:
                        "conditioning of the linear start (the refinement from it did not converge)",
                    value: c,
                    threshold: WEAK_CONDITIONING,
                });
            }
        }
        r_ht = r1;
        t = t1;
        let (n_inv, cond) = invert_normal(&normal.n, options.degeneracy_threshold)?;
        // Ω = Σ r_kᵀ W_k r_k is the engine's cost at the solution (the model cost of an
        // applied converged step: the same quadratic form of the first-order residuals).
        let omega = normal.cost;
        let used: usize = obs.iter().map(Obs::count).sum();
        let fit = model_test(omega, used.saturating_sub(6), alpha);
        if fit.passed {
            break (term, fit, n_inv, cond);
        }
        // Data snooping: the item most at odds with the model.
        let Some((pos, mut item)) = snooping::worst_item(&obs, &terms, &n_inv, alpha, id_of) else {
            break (term, fit, n_inv, cond);
        };
        let significant = item.is_significant();
        let removals = gross_errors.len();
        if !(options.rejects()
            && significant
            && removals < options.tests.max_rejections
            && keeps_minimum(&obs, pos, item.fan, used))
        {
            if significant {
                gross_errors.push(item.clone());
            }
            worst = Some(item);
            break (term, fit, n_inv, cond);
        }
        item.removed = true;
        let o = &mut obs[pos];
        let mut gone = *o;
        match item.fan {
            Some(m) => {
                gone.seen = [false; F];
                gone.seen[m] = true;
                o.seen[m] = false;
            }
            None => o.seen = [false; F],
        }
        removed_obs.push(gone);
        if obs[pos].count() == 0 {
            let o = obs.remove(pos);
            rejected.push(RejectedTarget {
                target: o.target,
                id: targets[o.target].id.clone(),
                normalised_residual: item.statistic.sqrt(),
                threshold: item.critical.sqrt(),
            });
        }
        gross_errors.push(item);
    };
    // Uncertainty, residuals and reliability at the solution, target by target from
    // K = N⁻¹ J_kᵀ: the blocks of W Q_v W, the sensitivity block −K W_k G_k R and
    // the scan-noise sum Σ (W_k J_k)ᵀ (W_k J_k) (its upper triangle).
    let k3 = 3 * targets.len();
    // Column-major 6 × 3K, zeroed by the allocator; each target's block is contiguous.
    let mut sens = vec![0.0f64; 6 * k3];
    let mut scan_u = [[0.0f64; 6]; 6];
    // The residuals with their reliability; the MDBs hold √(W Q_v W)_ii until δ₀,
    // which needs the number of candidates, is known (then δ₀ / that, below).
    let mut residuals = Vec::with_capacity(F * (obs.len() + removed_obs.len()));
    let mut candidates = 0usize;
    let mut sumsq = 0.0;
    let mut count = 0usize;
    for (o, tt) in obs.iter().zip(&terms) {
        let (b, kg) = snooping::blocks_and_gain(tt, &n_inv);
        candidates += snooping::target_candidates(o, &b, tt);
        push_residuals(&mut residuals, o, tt, &r_ht, &t, Some(&b));
        // W J (F×6) and the scan-noise sum.
        let mut wj = [[0.0f64; 6]; F];
        for m in 0..F {
            for a in 0..6 {
                let mut s = 0.0;
                for l in 0..F {
                    s += tt.w[(m, l)] * tt.j[(l, a)];
                }
                wj[m][a] = s;
            }
        }
        for a in 0..6 {
            for c in a..6 {
                let mut s = 0.0;
                for m in 0..F {
                    s += wj[m][a] * wj[m][c];
                }
                scan_u[a][c] += s;
            }
        }
        // W G R (F×3), then the block −K (W G R) (6×3).
        let mut gr = [[0.0f64; 3]; F];
        for m in 0..F {
            for c in 0..3 {
                gr[m][c] = tt.g[(m, 0)] * r_ht[(0, c)]
                    + tt.g[(m, 1)] * r_ht[(1, c)]
                    + tt.g[(m, 2)] * r_ht[(2, c)];
            }
        }
        let mut wgr = [[0.0f64; 3]; F];
        for m in 0..F {
            for c in 0..3 {
                let mut s = 0.0;
                for l in 0..F {
                    s += tt.w[(m, l)] * gr[l][c];
                }
                wgr[m][c] = s;
            }
        }
        let col = &mut sens[18 * o.target..18 * o.target + 18];
        for c in 0..3 {
            for i in 0..6 {
                let mut s = 0.0;
                for m in 0..F {
                    s += kg[i][m] * wgr[m][c];
                }
                col[6 * c + i] = -s;
            }
        }
        for m in 0..F {
            if o.seen[m] {
                sumsq += tt.r[m] * tt.r[m];
                count += 1;
            }
        }
    }
    let scan = Matrix6::from_fn(|i, j| if j >= i { scan_u[i][j] } else { scan_u[j][i] })
        * problem.var_theta;
    let sens = DMatrix::from_vec(6, k3, sens);
    // δ₀ = z_{1−α₀/2} + z_γ, once: the MDB of an item is δ₀ / √(W Q_v W)_ii.
    let delta0 = cached_delta0(item_significance(alpha, candidates), options.tests.power);
    for r in &mut residuals {
        if r.mdb != f64::INFINITY {
            r.mdb = delta0 / r.mdb;
        }
    }
    for o in &removed_obs {
        if let Ok(tt) = target_terms(kernel, &r_ht, &t, o, problem.var_theta, problem.var_p) {
            push_residuals(&mut residuals, o, &tt, &r_ht, &t, None);
        }
    }
    if !removed_obs.is_empty() {
        residuals.sort_by_key(|r| (r.observation, r.fan));
    }
    let covariance_scan = sandwich6(&n_inv, &scan);
    // A product of exact rotations (the nearest rotation, then exp-map updates).
    let rotation = Rotation::<H, T>::from_matrix_unchecked(r_ht);
    Ok(ResectionReport {
        pose: Pose::new(rotation, t),
        covariance: n_inv,
        covariance_scan,
        target_sensitivity: sens,
        rms_residual: (sumsq / count.max(1) as f64).sqrt(),
        iterations: total_iterations,
        termination,
        residuals,
        rejected,
        linear_conditioning: ratio,
        normal_conditioning,
        fit,
        gross_errors,
        worst,
    })
}

thread_local! {
    /// The last `(α, r) → χ²_{r,1−α}` and `(α₀, γ) → δ₀` computed on this thread: a
    /// resection repeated on like data (every posture of a calibration, a Monte Carlo
    /// run) needs the same quantiles each time, and each costs more than a tenth of
    /// the whole solve.
    static QUANTILES: std::cell::Cell<[(u64, u64, f64); 2]> =
        const { std::cell::Cell::new([(u64::MAX, u64::MAX, f64::NAN); 2]) };
}

/// A cached quantile: slot `i` of [`QUANTILES`], recomputed by `f` on a miss.
fn cached(i: usize, a: f64, b: f64, f: impl FnOnce() -> f64) -> f64 {
    let key = (a.to_bits(), b.to_bits());
    let mut q = QUANTILES.get();
    if (q[i].0, q[i].1) == key {
        return q[i].2;
    }
    let v = f();
    q[i] = (key.0, key.1, v);
    QUANTILES.set(q);
    v
}

/// [`ModelTest::new`] with the critical value cached ([`cached`]); the same numbers.
fn model_test(omega: f64, redundancy: usize, alpha: f64) -> ModelTest {
    if redundancy == 0 || !(alpha > 0.0 && alpha < 1.0) {
        return ModelTest::new(omega, redundancy, alpha);
    }
    let r = redundancy as f64;
    let critical = cached(0, alpha, r, || chi2_upper_quantile(alpha, r));
    ModelTest::with_critical(omega, redundancy, alpha, critical)
}

/// `δ₀ = z_{1−α₀/2} + z_γ` ([`minimal_detectable_bias`] of unit σ and redundancy
/// number), cached ([`cached`]).
fn cached_delta0(alpha0: f64, power: f64) -> f64 {
    cached(1, alpha0, power, || {
        minimal_detectable_bias(1.0, 1.0, alpha0, power)
    })
}

/// `Ω = Σ_k r_kᵀ W_k r_k` over the used angles, and their number.
pub(super) fn weighted_sum<const F: usize>(
    obs: &[Obs<F>],
    terms: &[TargetTerms<F>],
) -> (f64, usize) {
    let mut omega = 0.0;
    let mut n = 0;
    for (o, tt) in obs.iter().zip(terms) {
        omega += tt.r.dot(&(tt.w * tt.r));
        n += o.count();
    }
    (omega, n)
}

/// Whether removing the item (fan `Some(m)` of `obs[pos]`, or the whole target) leaves
/// at least [`MIN_TARGETS`] targets and [`MIN_OBSERVATIONS`] angles.
fn keeps_minimum<const F: usize>(
    obs: &[Obs<F>],
    pos: usize,
    fan: Option<usize>,
    used: usize,
) -> bool {
    let o = &obs[pos];
    let seen = o.count();
    let lost = if fan.is_some() { 1 } else { seen };
    let targets_left = obs.len() - usize::from(lost == seen);
    targets_left >= MIN_TARGETS && used - lost >= MIN_OBSERVATIONS
}

/// `N⁻¹` and the scaled conditioning `c = 1/√(max_i N_ii (N⁻¹)_ii)` of the normal
/// matrix ([`ResectionReport::normal_conditioning`]). `N` is inverted in its
/// Jacobi-scaled form `N̄ = D^{-1/2} N D^{-1/2}` (unit diagonal), whose inverse's
/// diagonal is the variance-inflation factors.
///
/// # Errors
/// [`ResectionError::DegenerateGeometry`] below `max(threshold, MIN_NORMAL_CONDITIONING)`
/// or when `N̄` is not positive definite.
fn invert_normal(n: &Matrix6<f64>, threshold: f64) -> Result<(Matrix6<f64>, f64), ResectionError> {
    let thr = threshold.max(MIN_NORMAL_CONDITIONING);
    let degenerate = |value| {
        ResectionError::DegenerateGeometry {
        quantity: "conditioning of the normal matrix JᵀWJ at the solution (one over the root of its largest variance-inflation factor)",
        value,
        threshold: thr,
    }
    };
    let mut s = Vector6::zeros();
    for i in 0..6 {
        let d = n[(i, i)];
        if !(d > 0.0 && d.is_finite()) {
            return Err(degenerate(0.0));
        }
        s[i] = 1.0 / d.sqrt();
    }
    let scaled = Matrix6::from_fn(|i, j| n[(i, j)] * s[i] * s[j]);
    let inv = spd_inverse6(&scaled).ok_or_else(|| degenerate(0.0))?;
    let max_vif = (0..6).map(|i| inv[(i, i)]).fold(0.0, f64::max);
    let c = 1.0 / max_vif.sqrt();
    if !(c >= thr) {
        return Err(degenerate(if c.is_finite() { c } else { 0.0 }));
    }
    let inv = Matrix6::from_fn(|i, j| inv[(i, j)] * s[i] * s[j]);
    Ok((inv, c))
}

/// The inverse of a symmetric positive definite 6×6 matrix (its lower triangle read)
/// by its Cholesky factor: `L Lᵀ = A`, `M = L⁻¹` (lower), `A⁻¹ = Mᵀ M` — symmetric by
/// construction. `None` where a pivot is not positive (or NaN).
fn spd_inverse6(a: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    let l = cholesky_lower(a)?;
    // M = L⁻¹, row by row: m_ii = 1 / l_ii, m_ij = −(Σ_{j ≤ k < i} l_ik m_kj) / l_ii.
    let mut m = [[0.0f64; 6]; 6];
    for i in 0..6 {
        let inv_lii = 1.0 / l[i][i];
        m[i][i] = inv_lii;
        for j in 0..i {
            let mut sum = 0.0;
            for k in j..i {
                sum += l[i][k] * m[k][j];
            }
            m[i][j] = -sum * inv_lii;
        }
    }
    let mut out = Matrix6::zeros();
    for j in 0..6 {
        for i in 0..=j {
            let mut sum = 0.0;
            for k in j..6 {
                sum += m[k][i] * m[k][j];
            }
            out[(i, j)] = sum;
            out[(j, i)] = sum;
        }
    }
    // Finite: a NaN or infinite entry reaches a later pivot as NaN or −∞.
    Some(out)
}

/// The lower Cholesky factor `L` (`L Lᵀ = A`, row-major) of a symmetric positive
/// definite N×N matrix `A`, its lower triangle read: `l_jj = √(a_jj − Σ_{k<j} l_jk²)`,
/// `l_ij = (a_ij − Σ_{k<j} l_ik l_jk) / l_jj` (fixed-size loops, no allocation). `None`
/// where a pivot is not positive (or NaN: a NaN entry reaches a later pivot).
fn cholesky_lower<const N: usize>(a: &SMatrix<f64, N, N>) -> Option<[[f64; N]; N]> {
    let mut l = [[0.0f64; N]; N];
    for j in 0..N {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !(d > 0.0) {
            return None;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        let inv_ljj = 1.0 / ljj;
        for i in j + 1..N {
            let mut sum = a[(i, j)];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            l[i][j] = sum * inv_ljj;
        }
    }
    Some(l)
}

/// `x` with `L Lᵀ x = b` for the factor of [`cholesky_lower`]: `L y = b` forward, then
/// `Lᵀ x = y` back.
fn cholesky_solve<const N: usize>(l: &[[f64; N]; N], b: &SVector<f64, N>) -> SVector<f64, N> {
    let mut y = [0.0f64; N];
    for i in 0..N {
        let mut sum = b[i];
        for k in 0..i {
            sum -= l[i][k] * y[k];
        }
        y[i] = sum / l[i][i];
    }
    let mut x = SVector::<f64, N>::zeros();
    for i in (0..N).rev() {
        let mut sum = y[i];
        for k in i + 1..N {
            sum -= l[k][i] * x[k];
        }
        x[i] = sum / l[i][i];
    }
    x
}

/// `A S A` for symmetric `A` and `S`: `T = A S`, then the upper triangle of `T A`,
/// mirrored (symmetric by construction; fixed-size loops).
fn sandwich6(a: &Matrix6<f64>, s: &Matrix6<f64>) -> Matrix6<f64> {
    let mut t = [[0.0f64; 6]; 6];
    for i in 0..6 {
        for j in 0..6 {
            let mut sum = 0.0;
            for k in 0..6 {
                sum += a[(i, k)] * s[(k, j)];
            }
            t[i][j] = sum;
        }
    }
    let mut out = Matrix6::zeros();
    for i in 0..6 {
        for j in i..6 {
            let mut sum = 0.0;
            for k in 0..6 {
                sum += t[i][k] * a[(k, j)];
            }
            out[(i, j)] = sum;
            out[(j, i)] = sum;
        }
    }
    out
}

fn push_residuals<const F: usize>(
    out: &mut Vec<ObservationResidual>,
    o: &Obs<F>,
    tt: &TargetTerms<F>,
    r_ht: &Matrix3<f64>,
    t: &Vector3<f64>,
    reliability: Option<&snooping::Blocks<F>>,
) {
    let p_t = r_ht * o.p + t;
    for m in 0..F {
        if !o.seen[m] {
            continue;
        }
        let (w, redundancy_number, mdb) = match reliability {
            // The MDB as √(W Q_v W)_ii: the caller divides δ₀ by it.
            Some(b) => {
                let a = b.a[(m, m)];
                if snooping::testable(b, tt, m) {
                    (b.g[m] / a.sqrt(), 1.0 - b.hw[(m, m)], a.sqrt())
                } else {
                    (f64::NAN, (1.0 - b.hw[(m, m)]).max(0.0), f64::INFINITY)
                }
            }
            None => (f64::NAN, f64::NAN, f64::NAN),
        };
        out.push(ObservationResidual {
            observation: o.index,
            target: o.target,
            fan: m,
            angle: tt.r[m],
            distance: o.plane[m].map_or(f64::NAN, |(n, d)| n.dot(&p_t) + d),
            normalised: tt.r[m] / tt.c[m].sqrt(),
            w,
            redundancy_number,
            mdb,
            used: reliability.is_some(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::kernel::wrap as wrap_angle;
    use super::*;
    use crate::calibration::Observation;
    use crate::frames::Point;
    use crate::sensors::{FanTransmitter, SweepModel};
    use approx::assert_relative_eq;

    fn scene(truth: &Pose<H, T>) -> (FanTransmitter, Vec<Target>, Vec<Observation>) {
        let tx = FanTransmitter::typical();
        let pts = [
            (4.0, 0.5, 0.3),
            (-3.0, 2.5, -0.6),
            (0.5, -5.0, 1.0),
            (5.0, 4.0, -0.8),
            (-4.0, -3.5, 0.9),
            (2.0, 6.0, 0.1),
            (-6.0, 1.0, 1.5),
            (3.5, -2.0, -1.2),
            (-1.0, 4.5, -1.0),
            (6.5, -1.5, 0.6),
        ];
        let targets: Vec<Target> = pts
            .iter()
            .enumerate()
            .map(|(k, &(x, y, z))| Target {
                id: format!("P{k:02}"),
                position: Point::new(x, y, z),
            })
            .collect();
        let obs = targets
            .iter()
            .enumerate()
            .map(|(k, tg)| {
                let p = truth.transform(tg.position.coords());
                Observation {
                    target: k,
                    angles: [tx.scan_angle(0, &p).ok(), tx.scan_angle(1, &p).ok()],
                }
            })
            .collect();
        (tx, targets, obs)
    }

    fn truth() -> Pose<H, T> {
        Pose::new(
            Rotation::from_euler_zyx(0.02, -0.015, 2.1),
            Vector3::new(0.3, -0.1, -0.2),
        )
    }

    #[test]
    fn polar_rotation_is_the_nearest_rotation() {
        let m = Matrix3::new(0.9, -0.3, 0.1, 0.35, 1.1, 0.05, -0.1, 0.02, 0.95) * 2.5;
        let p = polar_rotation(&m).unwrap();
        let r = Rotation::<H, T>::nearest(&m, "m").unwrap();
        assert_relative_eq!(p, *r.matrix(), epsilon = 1e-12);
        assert!(polar_rotation(&-Matrix3::<f64>::identity()).is_none());
    }

    #[test]
    fn linear_start_is_exact_without_noise() {
        let truth = truth();
        let (tx, targets, obs) = scene(&truth);
        let kernel = FlatKernel::new(tx.fan_planes()).unwrap();
        let o = collect::<_, _, 2>(&kernel, 2, &targets, &obs).unwrap();
        let p = Problem {
            targets: &targets,
            kernel: &kernel,
            var_theta: 1e-12,
            var_p: 0.0,
        };
        let (r, t, ratio) = p.linear_start(&o, 1e-4).unwrap();
        assert!(ratio > 1e-3);
        assert_relative_eq!(r, *truth.rotation.matrix(), epsilon = 1e-10);
        assert_relative_eq!(t, truth.translation, epsilon = 1e-10);
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let truth = truth();
        let (tx, targets, obs) = scene(&truth);
        let fans = FlatKernel::new(tx.fan_planes()).unwrap();
        let o = collect::<_, _, 2>(&fans, 2, &targets, &obs).unwrap();
        let r = *truth.rotation.matrix();
        let t = truth.translation;
        let h = 1e-6;
        for ob in &o {
            let tt = target_terms(&fans, &r, &t, ob, 1e-12, 0.0).unwrap();
            for k in 0..6 {
                let mut d = Vector6::zeros();
                d[k] = h;
                let eval = |d: &Vector6<f64>| {
                    let rr = *Rotation::<T, T>::exp(&Vector3::new(d[0], d[1], d[2])).matrix() * r;
                    let tt2 = t + Vector3::new(d[3], d[4], d[5]);
                    target_terms(&fans, &rr, &tt2, ob, 1e-12, 0.0).unwrap()
                };
                let a = eval(&d);
                let b = eval(&-d);
                for m in 0..2 {
                    if ob.seen[m] {
                        let fd = wrap_angle(b.r[m] - a.r[m]) / (2.0 * h);
                        assert_relative_eq!(fd, tt.j[(m, k)], epsilon = 1e-6, max_relative = 1e-6);
                    }
                }
            }
            for k in 0..3 {
                let mut ob2 = *ob;
                ob2.p[k] += h;
                let a = target_terms(&fans, &r, &t, &ob2, 1e-12, 0.0).unwrap();
                ob2.p[k] -= 2.0 * h;
                let b = target_terms(&fans, &r, &t, &ob2, 1e-12, 0.0).unwrap();
                for m in 0..2 {
                    if ob.seen[m] {
                        let fd = wrap_angle(b.r[m] - a.r[m]) / (2.0 * h);
                        let jp = tt.g * r;
                        assert_relative_eq!(fd, jp[(m, k)], epsilon = 1e-6, max_relative = 1e-6);
                    }
                }
            }
        }
    }

    #[test]
    fn fixed_cholesky_solves_and_sandwich_is_the_product() {
        let b = SMatrix::<f64, 9, 9>::from_fn(|i, j| ((i * 5 + j * 11) % 7) as f64 - 2.9);
        let a = b * b.transpose() + Matrix9::identity() * 0.3;
        let l = cholesky_lower(&a).unwrap();
        let lm = SMatrix::<f64, 9, 9>::from_fn(|i, j| l[i][j]);
        assert_relative_eq!(lm * lm.transpose(), a, epsilon = 1e-11);
        let rhs = SVector::<f64, 9>::from_fn(|i, _| i as f64 - 3.5);
        assert_relative_eq!(a * cholesky_solve(&l, &rhs), rhs, epsilon = 1e-10);
        assert!(cholesky_lower(&-a).is_none());
        let s6 = Matrix6::from_fn(|i, j| 1.0 / (1.0 + i as f64 + j as f64));
        let a6 = Matrix6::from_fn(|i, j| {
            if i == j {
                2.0 + i as f64
            } else {
                0.1 * (i + j) as f64
            }
        });
        let out = sandwich6(&a6, &s6);
        assert_relative_eq!(out, a6 * s6 * a6, epsilon = 1e-13);
        assert_eq!(out, out.transpose());
    }

    #[test]
    fn spd_inverse_is_the_inverse() {
        let b = Matrix6::from_fn(|i, j| {
            ((i * 7 + j * 3) % 5) as f64 - 1.7 + if i == j { 4.0 } else { 0.0 }
        });
        let a = b * b.transpose() + Matrix6::identity() * 0.1;
        let inv = spd_inverse6(&a).unwrap();
        assert_relative_eq!(inv * a, Matrix6::identity(), epsilon = 1e-12);
        assert_eq!(inv, inv.transpose());
        assert!(spd_inverse6(&-a).is_none());
        let mut nan = a;
        nan[(2, 2)] = f64::NAN;
        assert!(spd_inverse6(&nan).is_none());
    }

    #[test]
    fn cached_model_test_is_the_model_test() {
        for (omega, r, a) in [
            (14.0, 14, 1e-3),
            (40.0, 14, 1e-3),
            (3.0, 8, 0.05),
            (9.0, 8, 0.05),
        ] {
            assert_eq!(model_test(omega, r, a), ModelTest::new(omega, r, a));
            // Twice: the second from the cache.
            assert_eq!(model_test(omega, r, a), ModelTest::new(omega, r, a));
        }
        // NaN ≠ NaN: compare the printed form.
        assert_eq!(
            format!("{:?}", model_test(f64::NAN, 14, 1e-3)),
            format!("{:?}", ModelTest::new(f64::NAN, 14, 1e-3))
        );
        assert_eq!(
            cached_delta0(1e-3, 0.8),
            minimal_detectable_bias(1.0, 1.0, 1e-3, 0.8)
        );
        assert_eq!(
            cached_delta0(1e-3, 0.8),
            minimal_detectable_bias(1.0, 1.0, 1e-3, 0.8)
        );
    }

    #[test]
    fn covariance_decomposes_into_scan_and_targets() {
        let truth = truth();
        let (tx, targets, obs) = scene(&truth);
        let opts = ResectionOptions {
            target_sigma: 25e-6,
            ..ResectionOptions::default()
        };
        let rep = resect(&tx, &targets, &obs, &opts).unwrap();
        let s = &rep.target_sensitivity;
        let tgt = s * s.transpose() * opts.target_sigma.powi(2);
        let sum = rep.covariance_scan + Matrix6::from_fn(|i, j| tgt[(i, j)]);
        assert_relative_eq!(sum, rep.covariance, max_relative = 1e-6, epsilon = 1e-20);
    }
}
