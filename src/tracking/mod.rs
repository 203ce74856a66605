//! Six-degree-of-freedom tracking of a transmitter's pose from reference receivers
//! fused with its tilt sensor (issue 12;
//! [`doc::model`, "Reference receivers and the whole pose"](crate::doc::model#reference-receivers-and-the-whole-pose)).
//!
//! # Model
//! A [`Tracker`] estimates `(R_HT, t_HT)` at every [`Epoch`]. The state is the pose with
//! the crate's left perturbation `(δ, ε)`: `R_HT = exp([δ]×) R̂_HT`, `t_HT = t̂_HT + ε`
//! (δ in T). Between epochs the stand drifts ([`StandMotion`]): the transmitter's
//! rotation in H about its origin (tilt about `x_H`, `y_H`, heading about `z_H`) and its
//! origin's position in H are random walks,
//!
//! ```text
//!   R_TH ← exp([ω]×) R_TH,  o_H ← o_H + Δo,   ω ~ N(0, diag(q_t, q_t, q_h) Δt),  Δo ~ N(0, q_p Δt I)
//!   δ = −R_HT ω,   ε = [t_HT]× R_HT ω − R_HT Δo            (G, so Q = G Q_c Gᵀ Δt)
//! ```
//!
//! # Estimator (an iterated EKF)
//! Each epoch solves, on [`crate::lsq`] over SE(3), the MAP of
//!
//! ```text
//!   ‖x ⊟ x⁻‖²_{(P + Q)⁻¹}                                   prior: last estimate, propagated
//! + Σ_k Σ_m wrap(θ_m(R_HT p_k + t_HT) − θ_km)² / σ²_km       scan angles of the references
//! + ‖(b₁, b₂)ᵀ R_TS R_HT e_z‖²_{Σ_u⁻¹}                       tilt reading, u_S = R_TS R_HT e_z
//! ```
//!
//! with `σ²_km = σ_θ² + gᵀ R_HT Σ_k R_HTᵀ g` (`g = ∂θ/∂p_T`: the survey covariance of
//! reference k carried into its angle) and `b₁, b₂` a basis orthogonal to the measured
//! `u_S` (two equations; `Σ_u` the sensor's up-vector covariance plus
//! `[u]× Σ_TS [u]×ᵀ` from R_TS's). Jacobians: `∂θ/∂δ = (R p) × g`, `∂θ/∂ε = g`,
//! `∂u_S/∂δ = −R_TS [u_T]×`. The a-posteriori covariance is the inverse Hessian.
//!
//! # Survey and calibration errors
//! The weights above take the survey covariances of the references and R_TS's as new
//! at every epoch: right for each epoch's tests, but a survey error is the same at
//! every epoch, a bias that averaging does not remove. The reported covariance
//! ([`TrackedPose::covariance`], [`Tracker::covariance`]) is therefore not the
//! filter's `P` but the covariance of the estimate's actual error with those errors
//! `b` constant (a consider covariance): with `J`, `G = ∂r/∂b` the whitened rows of the
//! items used, `D` the rows' own noise (`σ_θ² / σ²_km` per angle, the reading's part of
//! `Σ_u`), `M = P⁺ (P + Q)⁻¹` (zero for an epoch solved without its prior) and
//! `U = P⁺ Jᵀ G`,
//!
//! ```text
//!   e⁺ = M e⁻ − U b + P⁺ Jᵀ n
//!   A⁺ = M A⁻ Mᵀ + P⁺JᵀDJP⁺ + U Σ_b Uᵀ − M X⁻ Uᵀ − U X⁻ᵀ Mᵀ,   X⁺ = M X⁻ − U Σ_b
//! ```
//!
//! (`A = E[e eᵀ]`, `A⁻ = A + Q`; `X = E[e bᵀ]`, 6 × (3K + 3); `Σ_b` the survey
//! covariances and R_TS's). With every such covariance zero, `A = P`. Re-admitting a
//! re-surveyed reference or a recalibrated sensor starts its part of `X` at zero.
//! Checked by a seeded NEES over runs that draw the survey and R_TS errors once each
//! (`tests/tracking_consider.rs`): without it the NEES was 26–28 instead of 6 at 30 µm
//! of survey error.
//!
//! # Tests (Teunissen 2000; [`crate::quality`])
//! - The epoch's model test: `Ω` = the MAP cost, the normalised innovation squared,
//!   χ² with `n` degrees of freedom (`n` the epoch's equations) under the model.
//! - Each item (the angles of one reference, the tilt reading) is tested by
//!   `T = vᵀ Q_v⁻¹ v` (χ² with `q` = its equations), `Q_v = Σ − J P Jᵀ` (whitened), at
//!   the per-item significance `α₀ = 1 − (1 − α)^{1/m}` (Šidák, `m` items).
//! - When the global test fails and the epoch has redundancy (K ≥ 3 references with
//!   the tilt sensor), the item with the largest `T / T_crit` above 1 is left out and
//!   the epoch solved again ([`TrackerOptions::max_rejections`]). An item whose test
//!   exceeds its critical value (or that is left out) in
//!   [`TrackerOptions::persistence`] consecutive epochs is declared faulty: a reference
//!   *moved* (excluded from then on, [`TrackingStatus::ReferenceMoved`]), the tilt
//!   sensor *faulty* ([`TrackingStatus::TiltSensorFault`]). The false alarms per hour
//!   at `f` epochs per second are about `3600 f m (1 − α₀) α₀^P`
//!   ([`TrackerOptions::false_alarms_per_hour`]; epochs taken as independent).
//! - Without redundancy of its own (K = 3 without the tilt sensor, K = 2 with it) the
//!   epoch is still tested by the prior: when its global test fails, each item is left
//!   out in turn; a reference whose exclusion alone makes the rest consistent with the
//!   prediction (MAP cost within `χ²_{n', 1−α}`) and whose own prediction test
//!   exceeds its critical value is rejected (and counts towards its persistence, as
//!   above). No exclusion making the rest consistent points to a knock (below); several
//!   leave the fault unnamed.
//! - A knock: when the global test fails, every reference disagrees with the
//!   prediction (its prediction test, `Q_v = Σ + J P⁻ Jᵀ`, exceeds its critical value)
//!   and the epoch alone (no prior) fits — its own test (`n − 6` dof) and every item
//!   test pass — the stand moved as a whole; the tracker re-initialises there
//!   ([`TrackingStatus::Reinitialised`]). With K = 2 the epoch alone has no
//!   redundancy: both references disagreeing is then taken as a knock. A
//!   re-initialisation from an epoch with no redundancy of its own is tested by nothing:
//!   the following epochs report [`TrackingStatus::Degraded`] until one with redundancy
//!   of its own passes its test.
//! - A global test that fails with no item to name is reported in the epoch's
//!   `model_test`; in `P` consecutive epochs it makes the status
//!   [`TrackingStatus::Fault`].
//!
//! # Observability ([`Observability`], [`Determined`])
//! K references with all their angles, and the tilt sensor:
//! K = 0: tilt only (eq. 15); K = 1: tilt and heading, the position held by the prior;
//! K = 2: all six, just (no fault can be named); K ≥ 3: all six with redundancy. With
//! fewer than six determined the status is [`TrackingStatus::Degraded`] and the σ of
//! the prior's components grow as `√(q t)` ([`TrackedPose::sigma`] in the stand's
//! terms). [`Tracker::steady_state`] gives the filter's steady-state covariance (the
//! bound for the configuration with exact surveys; with survey errors the floor their
//! bias sets comes on top, see above).
//!
//! # Example
//! ```
//! use wmps::frames::{Point, Pose, Rotation};
//! use wmps::nalgebra::{Matrix3, Matrix6, Vector3};
//! use wmps::sensors::{FanTransmitter, Inclinometer};
//! use wmps::tracking::*;
//! let truth = Pose::new(Rotation::identity(), Vector3::new(0.1, -0.2, -1.0));
//! let refs = vec![
//!     ReferenceReceiver::new("R1", Point::new(4.0, 0.5, 1.5), Matrix3::zeros()),
//!     ReferenceReceiver::new("R2", Point::new(-1.0, 5.0, 0.5), Matrix3::zeros()),
//!     ReferenceReceiver::new("R3", Point::new(-3.0, -4.0, 1.0), Matrix3::zeros()),
//! ];
//! let tx = FanTransmitter::typical();
//! let mut tracker = Tracker::new(
//!     tx.clone(),
//!     Inclinometer::default(),
//!     TiltCalibration::new(Rotation::identity(), Matrix3::zeros()),
//!     InitialPose::new(truth, Matrix6::identity() * 1e-8, 0.0),
//!     refs.clone(),
//!     StandMotion::from_drift(2.9e-4, 2.9e-4, 2e-4, 3600.0),
//!     TrackerOptions::default(),
//! )?;
//! // One noise-free epoch.
//! use wmps::sensors::{SweepModel, TiltSensorModel};
//! let sweeps = refs.iter().map(|r| {
//!     let p = truth.transform(r.position.coords());
//!     Sweep::new(r.id.clone(), vec![tx.scan_angle(0, &p).ok(), tx.scan_angle(1, &p).ok()])
//! }).collect();
//! let tilt = Inclinometer::default().reading_from_up(&Vector3::z())?;
//! let out = tracker.update(&Epoch::new(1.0, sweeps, Some(tilt)))?;
//! assert_eq!(out.status, TrackingStatus::Tracking);
//! assert!(out.model_test.passed);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod network;
#[cfg(feature = "plot")]
pub mod plot;
mod tracker;
mod types;

pub use network::TrackedNetwork;
pub use tracker::{InitialPose, SteadyState, TiltCalibration, Tracker, MAX_FANS};
pub(crate) use types::stand_jacobian;
pub use types::{
    stand_covariance, stand_error, Determined, Epoch, ItemTest, NoSteadyState, Observability,
    ReferenceReceiver, StandMotion, StandSigma, Sweep, TiltFailure, TiltUse, TrackedPose,
    TrackerError, TrackerOptions, TrackingStatus,
};
