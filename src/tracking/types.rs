//! The tracker's inputs, settings, errors and report (documented in the module docs).

use crate::frames::{Point, Pose, H, T};
use crate::quality::{ModelTest, DEFAULT_SIGNIFICANCE};
use crate::sensors::{ReadingFault, SensorError};
use crate::Invalid;
use nalgebra::{Matrix3, Matrix6, Vector3};
use std::fmt;
use std::sync::Arc;

/// A reference receiver: fixed in the workspace at a surveyed position in H, with the
/// 3×3 covariance of that survey (m²).
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceReceiver {
    /// Its name (unique among a tracker's references; in messages and reports).
    pub id: Arc<str>,
    /// Surveyed position `p_H`, metres.
    pub position: Point<H>,
    /// Covariance of `p_H`, m² (symmetric positive semidefinite; zero for a point
    /// taken as exact).
    pub covariance: Matrix3<f64>,
}

impl ReferenceReceiver {
    /// A reference receiver named `id` at `position` (H, metres) with the covariance of
    /// its survey (m²).
    pub fn new(id: impl Into<Arc<str>>, position: Point<H>, covariance: Matrix3<f64>) -> Self {
        Self {
            id: id.into(),
            position,
            covariance,
        }
    }

    /// Checks the receiver: a non-empty id, a finite position, a finite symmetric
    /// positive semidefinite covariance.
    ///
    /// # Errors
    /// [`TrackerError::BadReference`] naming the receiver and the reason.
    pub fn validate(&self) -> Result<(), TrackerError> {
        let bad = |reason: Invalid| TrackerError::BadReference {
            id: self.id.to_string(),
            reason,
        };
        if self.id.trim().is_empty() {
            return Err(bad(Invalid::Required("empty id")));
        }
        if !self.position.is_finite() {
            return Err(bad(Invalid::NotFinite { what: "position" }));
        }
        check_psd(&self.covariance, "covariance").map_err(bad)
    }
}

/// `Ok` for a finite, symmetric, positive semidefinite 3×3 matrix; the reason about
/// `what` (empty: the item the error names) otherwise.
pub(crate) fn check_psd(c: &Matrix3<f64>, what: &'static str) -> Result<(), Invalid> {
    if c.iter().any(|v| !v.is_finite()) {
        return Err(Invalid::NotFinite { what });
    }
    let scale = c.abs().max().max(f64::MIN_POSITIVE);
    if (c - c.transpose()).abs().max() > 1e-9 * scale {
        return Err(Invalid::Lacks {
            what,
            property: "symmetric",
        });
    }
    let min = c.symmetric_eigenvalues().min();
    if min < -1e-9 * scale {
        return Err(Invalid::NotPositiveSemidefinite {
            what,
            eigenvalue: Some(min),
        });
    }
    Ok(())
}

/// The stand's motion model: independent random walks (white rates) of the
/// transmitter's rotation in H about its origin — tilt about `x_H` and `y_H`, heading
/// about `z_H` — and of its origin's position in H. Spectral densities: over `Δt` each
/// tilt component gains variance `tilt · Δt` (rad²), the heading `heading · Δt`, and
/// each coordinate of the origin `position · Δt` (m²).
///
/// A drift of `d` (1σ) over a time `τ` is the density `d² / τ`: 60″ per hour is
/// `(60″)² / 3600 s ≈ 2.35e-11 rad²/s`; 200 µm per hour `1.1e-11 m²/s`
/// ([`StandMotion::from_drift`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct StandMotion {
    /// Density of each tilt component, rad²/s.
    pub tilt: f64,
    /// Density of the heading, rad²/s.
    pub heading: f64,
    /// Density of each coordinate of the position, m²/s.
    pub position: f64,
}

impl StandMotion {
    /// From the densities (rad²/s, rad²/s, m²/s).
    pub fn new(tilt: f64, heading: f64, position: f64) -> Self {
        Self {
            tilt,
            heading,
            position,
        }
    }

    /// The densities of random walks that drift by these 1σ amounts (rad, rad, m) over
    /// `duration` seconds: `q = d² / duration`.
    pub fn from_drift(tilt: f64, heading: f64, position: f64, duration: f64) -> Self {
        Self::new(
            tilt * tilt / duration,
            heading * heading / duration,
            position * position / duration,
        )
    }

    /// Checks the densities: finite and ≥ 0.
    ///
    /// # Errors
    /// [`TrackerError::BadMotion`] naming the density.
    pub fn validate(&self) -> Result<(), TrackerError> {
        for (item, value) in [
            ("tilt", self.tilt),
            ("heading", self.heading),
            ("position", self.position),
        ] {
            if !(value >= 0.0) || !value.is_finite() {
                return Err(TrackerError::BadMotion { item, value });
            }
        }
        Ok(())
    }
}

/// Settings of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct TrackerOptions {
    /// Significance α of each epoch's global model test and of its search for a faulty
    /// item (a reference receiver or the tilt reading) over the `m` items of the epoch:
    /// each item test is made at `α₀ = 1 − (1 − α)^{1/m}` (Šidák). Default 0.1 %
    /// ([`DEFAULT_SIGNIFICANCE`]).
    pub significance: f64,
    /// Persistence `P`: an item is declared faulty (a reference moved, the tilt sensor
    /// off) when its test exceeds its critical value in `P` consecutive epochs. With
    /// independent epochs at rate `f` (Hz) the false alarms per hour are about
    /// `3600 · f · m · (1 − α₀) · α₀^P` ([`TrackerOptions::false_alarms_per_hour`]).
    /// Default 3: at α = 0.1 %, 4 items, 1 Hz, `≈ 6e-7` per hour, and a fault detected
    /// within 3 epochs once it exceeds its minimal detectable size.
    pub persistence: usize,
    /// Most items left out of one epoch by the search, one at a time. Default 1 (a
    /// second simultaneous fault leaves three references too few to isolate it).
    pub max_rejections: usize,
    /// Iteration limit of each epoch's solve. Default 20 (it converges in 2–3).
    pub max_iterations: usize,
    /// Whether a failing epoch whose references (and tilt) agree on a new pose
    /// re-initialises the tracker there (a knock of the stand). Default true.
    pub reinitialise_on_knock: bool,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        Self {
            significance: DEFAULT_SIGNIFICANCE,
            persistence: 3,
            max_rejections: 1,
            max_iterations: 20,
            reinitialise_on_knock: true,
        }
    }
}

impl TrackerOptions {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`TrackerError::BadOption`] naming the setting and the reason.
    pub fn validate(&self) -> Result<(), TrackerError> {
        crate::quality::check_significance(self.significance).map_err(|reason| {
            TrackerError::BadOption {
                item: "significance",
                reason: Invalid::NotProbability {
                    value: reason.value,
                },
            }
        })?;
        if self.persistence == 0 {
            return Err(TrackerError::BadOption {
                item: "persistence",
                reason: Invalid::Required("must be at least 1 epoch"),
            });
        }
        if self.max_iterations == 0 {
            return Err(TrackerError::BadOption {
                item: "max_iterations",
                reason: Invalid::Required("must be at least 1"),
            });
        }
        Ok(())
    }

    /// The per-item significance `α₀ = 1 − (1 − α)^{1/m}` of an epoch with `items` items.
    pub fn item_significance(&self, items: usize) -> f64 {
        crate::quality::item_significance(self.significance, items)
    }

    /// The expected number of false alarms per hour for `items` items tested at
    /// `epoch_rate` epochs per second, epochs taken as independent:
    /// `3600 · f · m · (1 − α₀) · α₀^P` (a run of `P` exceedances starting at an epoch).
    pub fn false_alarms_per_hour(&self, items: usize, epoch_rate: f64) -> f64 {
        let a0 = self.item_significance(items);
        3600.0 * epoch_rate * items as f64 * (1.0 - a0) * a0.powi(self.persistence as i32)
    }
}

/// One reference receiver's sweep in an epoch: its scan angles, one per fan (`None`
/// where the fan missed it), radians.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// The reference receiver's id.
    pub id: Arc<str>,
    /// Scan angle per fan, radians (`None` where missed).
    pub angles: Vec<Option<f64>>,
}

impl Sweep {
    /// The sweep of reference `id` with these angles (one per fan).
    pub fn new(id: impl Into<Arc<str>>, angles: Vec<Option<f64>>) -> Self {
        Self {
            id: id.into(),
            angles,
        }
    }
}

/// What one revolution (or output interval) gives: the time, the reference receivers'
/// scan angles and an optional tilt reading.
#[derive(Debug, Clone, PartialEq)]
pub struct Epoch<R> {
    /// Time, seconds (not decreasing from epoch to epoch).
    pub time: f64,
    /// The references seen, each at most once.
    pub sweeps: Vec<Sweep>,
    /// The tilt sensor's reading, if any.
    pub tilt: Option<R>,
}

impl<R> Epoch<R> {
    /// An epoch at `time` with these sweeps and tilt reading.
    pub fn new(time: f64, sweeps: Vec<Sweep>, tilt: Option<R>) -> Self {
        Self { time, sweeps, tilt }
    }
}

/// What the epoch's observations determine on their own
/// ([`doc::model`, "Reference receivers and the whole pose"](crate::doc::model#reference-receivers-and-the-whole-pose)); the prior carries the rest, its σ growing with the random walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Determined {
    /// Nothing: the prior only (no usable observation).
    Nothing,
    /// The tilt (two rotations), from the tilt sensor alone (K = 0; paper eq. 15).
    Tilt,
    /// Tilt and heading, the position held by the prior (K = 1 with the tilt sensor).
    /// The heading is then known only as well as the prior holds the reference's
    /// bearing: its σ grows as the lateral σ of the position over the distance.
    TiltAndHeading,
    /// Some but not all of the six without the tilt sensor (K = 1 or 2, or angles
    /// missing).
    Partial,
    /// All six, just (K = 2 with the tilt sensor, or 3 without): no redundancy to find
    /// a faulty item, though the prior still tests the whole.
    All,
    /// All six with redundancy (K ≥ 3 with the tilt sensor): a faulty reference or
    /// tilt reading can be named.
    AllRedundant,
}

/// Observability of an epoch: what was used and what it determines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub struct Observability {
    /// Reference receivers used (with at least one scan angle).
    pub references: usize,
    /// Scan angles used.
    pub angles: usize,
    /// Whether the tilt reading was used.
    pub tilt: bool,
    /// What these determine.
    pub determined: Determined,
}

impl Observability {
    /// The classification of `references` references with `angles` angles in all and a
    /// tilt reading or not (see [`Determined`]).
    pub fn classify(references: usize, angles: usize, tilt: bool) -> Self {
        let equations = angles + if tilt { 2 } else { 0 };
        let determined = match (references, tilt) {
            (0, false) => Determined::Nothing,
            (0, true) => Determined::Tilt,
            (1, true) => Determined::TiltAndHeading,
            _ if equations > 6 && references >= 3 => Determined::AllRedundant,
            _ if equations >= 6 && references >= 2 => Determined::All,
            _ => Determined::Partial,
        };
        Self {
            references,
            angles,
            tilt,
            determined,
        }
    }

    /// Whether a faulty item can be named (redundancy with at least three references).
    pub fn can_isolate(&self) -> bool {
        self.determined == Determined::AllRedundant
    }
}

/// How the epoch's tilt reading was used.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum TiltUse {
    /// No reading in the epoch.
    Absent,
    /// Used.
    Used,
    /// Unusable by the sensor's own check (a fault of this epoch).
    Unusable(ReadingFault),
    /// Left out of this epoch by the search for a faulty item.
    Rejected,
    /// Left out: the tilt sensor was declared faulty.
    Excluded,
}

/// The state of the tracking after an epoch.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum TrackingStatus {
    /// All six degrees of freedom observed this epoch, the tests passed, and the
    /// estimate is tested: it does not rest on an unverified re-initialisation (see
    /// [`TrackingStatus::Degraded`]). The pose is then within its reported σ of the
    /// truth as the model says (`δᵀ P⁻¹ δ ~ χ²₆`).
    Tracking,
    /// The σ are the model's but the estimate is weaker than `Tracking`: fewer than six
    /// degrees of freedom observed this epoch ([`Determined`] says which; the σ show
    /// it), or the estimate rests on a re-initialisation ([`TrackingStatus::Reinitialised`])
    /// from an epoch with no redundancy of its own (six equations for six unknowns:
    /// nothing tested it, a moved reference among them would go unseen) and no epoch
    /// with redundancy of its own (`Determined::AllRedundant`) has passed its test since.
    Degraded,
    /// A reference receiver was declared moved at this epoch (its test failed in
    /// [`TrackerOptions::persistence`] consecutive epochs): it is excluded from now on.
    ReferenceMoved {
        /// The receiver.
        id: Arc<str>,
    },
    /// The tilt sensor was declared faulty at this epoch (its readings disagree with
    /// the references): it is left out from now on (R_TS or the sensor wants a
    /// recalibration).
    TiltSensorFault,
    /// The stand was knocked: the epoch's references agreed on a new pose far from the
    /// prediction, and the tracker re-initialised there.
    Reinitialised,
    /// The tilt reading of this epoch was unusable (the sensor's own check); the epoch
    /// went on without it.
    TiltReadingFault(ReadingFault),
    /// The epoch's model test failed in [`TrackerOptions::persistence`] consecutive
    /// epochs and no item could be named: the estimate is reported with that failed
    /// test and must not be trusted. (A single failure is seen in the report's
    /// `model_test`; at α it is the test's own false alarm.)
    Fault,
}

impl TrackingStatus {
    /// The status word of `wmps track` ([`doc::formats`](crate::doc::formats)): `tracking`, `degraded`,
    /// `reference-moved`, `recalibrate` (the tilt sensor declared faulty) or `fault` (a
    /// knock, an unusable tilt reading, a failed test).
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Tracking => "tracking",
            Self::Degraded => "degraded",
            Self::ReferenceMoved { .. } => "reference-moved",
            Self::TiltSensorFault => "recalibrate",
            Self::Reinitialised | Self::TiltReadingFault(_) | Self::Fault => "fault",
        }
    }
}

impl fmt::Display for TrackingStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ReferenceMoved { id } => write!(f, "reference {id} moved"),
            Self::TiltSensorFault => write!(f, "tilt sensor disagrees with the references"),
            Self::Reinitialised => write!(f, "stand knocked: re-initialised"),
            Self::TiltReadingFault(e) => write!(f, "tilt reading unusable: {e}"),
            s => f.write_str(s.as_str()),
        }
    }
}

/// The test of one item (a reference's scan angles, or the tilt reading) in an epoch:
/// `T = vᵀ Q_v⁻¹ v`, χ² with `dof` degrees of freedom under the null (`Q_v = Σ − J P Jᵀ`
/// for an item in the solution, `Σ + J P Jᵀ` for one left out: its prediction test).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ItemTest {
    /// The item: a reference's id, or `"tilt"`.
    pub id: Arc<str>,
    /// The statistic `T`.
    pub statistic: f64,
    /// Its degrees of freedom (1 or 2).
    pub dof: usize,
    /// Its critical value at the per-item significance `α₀`.
    pub critical: f64,
    /// Whether the item was in the epoch's solution.
    pub used: bool,
}

impl ItemTest {
    /// `T > critical`.
    pub fn exceeded(&self) -> bool {
        !(self.statistic <= self.critical)
    }
}

/// 1σ of a pose in the stand's terms: rotations of T about `x_H` (roll), `y_H` (pitch),
/// `z_H` (heading), radians, and the origin of T in H, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct StandSigma {
    /// About `x_H`, rad.
    pub roll: f64,
    /// About `y_H`, rad.
    pub pitch: f64,
    /// About `z_H`, rad.
    pub heading: f64,
    /// The origin's position in H, m.
    pub position: Vector3<f64>,
}

/// The pose after an epoch, with its covariance and tests.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct TrackedPose {
    /// The epoch's time, s.
    pub time: f64,
    /// `(R_HT, t_HT)`.
    pub pose: Pose<H, T>,
    /// 6×6 covariance of the left perturbation `(δ, ε)`, `R = exp([δ]×) R̂`,
    /// `t = t̂ + ε` (δ in T; the crate's convention): of the estimate's actual error,
    /// the references' survey errors and R_TS's error taken as constant over time
    /// (the consider covariance; module docs of [`crate::tracking`]).
    pub covariance: Matrix6<f64>,
    /// The epoch's model test: `Ω` = the MAP cost (prior term plus observations), the
    /// normalised innovation squared, χ² with as many degrees of freedom as the epoch
    /// has equations.
    pub model_test: ModelTest,
    /// The test of every reference receiver seen (in the epoch's order) and of the tilt
    /// reading (id `"tilt"`, last) where one was usable.
    pub item_tests: Vec<ItemTest>,
    /// The status.
    pub status: TrackingStatus,
    /// What the epoch determined.
    pub observability: Observability,
    /// How the tilt reading was used.
    pub tilt: TiltUse,
    /// References left out of this epoch by the search for a faulty item.
    pub rejected: Vec<Arc<str>>,
    /// References excluded (declared moved), this epoch's included.
    pub excluded: Vec<Arc<str>>,
    /// Iterations of the epoch's solve.
    pub iterations: usize,
}

impl TrackedPose {
    /// The covariance in the stand's terms `(ω, Δo)`: ω a small rotation of T in H
    /// (`R_TH ← exp([ω]×) R_TH`), Δo the shift of T's origin in H. With `A = G⁻¹`,
    /// `ω = −R_HTᵀ δ`, `Δo = −R_HTᵀ (ε + [t]× δ)`.
    pub fn stand_covariance(&self) -> Matrix6<f64> {
        stand_covariance(&self.pose, &self.covariance)
    }

    /// 1σ in the stand's terms ([`StandSigma`]).
    pub fn sigma(&self) -> StandSigma {
        let c = self.stand_covariance();
        StandSigma {
            roll: c[(0, 0)].max(0.0).sqrt(),
            pitch: c[(1, 1)].max(0.0).sqrt(),
            heading: c[(2, 2)].max(0.0).sqrt(),
            position: Vector3::new(
                c[(3, 3)].max(0.0).sqrt(),
                c[(4, 4)].max(0.0).sqrt(),
                c[(5, 5)].max(0.0).sqrt(),
            ),
        }
    }

    /// The error of this estimate against a true pose in the stand's terms `(ω, Δo)`
    /// (true ⊟ estimate).
    pub fn stand_error(&self, truth: &Pose<H, T>) -> nalgebra::Vector6<f64> {
        let e = pose_error(&self.pose, truth);
        stand_jacobian(&self.pose) * e
    }

    /// The normalised estimation error squared `eᵀ P⁻¹ e` of this estimate against a
    /// true pose (e = true ⊟ estimate); NaN where the covariance is singular.
    pub fn nees(&self, truth: &Pose<H, T>) -> f64 {
        let e = pose_error(&self.pose, truth);
        match self.covariance.cholesky() {
            Some(ch) => e.dot(&ch.solve(&e)),
            None => f64::NAN,
        }
    }
}

/// The error of a pose `estimate` against a true pose in the stand's terms `(ω, Δo)`
/// (true ⊟ estimate, as [`TrackedPose::stand_error`]): ω the small rotation of T in H,
/// Δo the shift of T's origin in H.
pub fn stand_error(estimate: &Pose<H, T>, truth: &Pose<H, T>) -> nalgebra::Vector6<f64> {
    stand_jacobian(estimate) * pose_error(estimate, truth)
}

/// `truth ⊟ estimate = (log(R_true R̂ᵀ), t_true − t̂)`.
pub(crate) fn pose_error(est: &Pose<H, T>, truth: &Pose<H, T>) -> nalgebra::Vector6<f64> {
    let d = est.rotation.local(&truth.rotation);
    let e = truth.translation - est.translation;
    nalgebra::Vector6::new(d[0], d[1], d[2], e[0], e[1], e[2])
}

/// `A`, from `(δ, ε)` to the stand's `(ω, Δo)`.
pub(crate) fn stand_jacobian(pose: &Pose<H, T>) -> Matrix6<f64> {
    let rt = pose.rotation.matrix().transpose();
    let tx = crate::frames::skew(&pose.translation);
    let mut a = Matrix6::zeros();
    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-rt));
    a.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-rt * tx));
    a.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-rt));
    a
}

/// The covariance of `(δ, ε)` in the stand's terms.
pub fn stand_covariance(pose: &Pose<H, T>, covariance: &Matrix6<f64>) -> Matrix6<f64> {
    let a = stand_jacobian(pose);
    a * covariance * a.transpose()
}

/// Why the tracker could not be built or could not take an epoch. An epoch refused
/// leaves the tracker as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrackerError {
    /// A setting out of its domain.
    #[error("tracker option {item}: {reason}")]
    BadOption {
        /// The setting.
        item: &'static str,
        /// Why.
        reason: Invalid,
    },
    /// A motion density out of its domain.
    #[error("stand motion density {item}: {value} is not a finite number ≥ 0")]
    BadMotion {
        /// The density.
        item: &'static str,
        /// Its value.
        value: f64,
    },
    /// A reference receiver refused.
    #[error("reference receiver {id}: {reason}")]
    BadReference {
        /// The receiver.
        id: String,
        /// Why.
        reason: Invalid,
    },
    /// Two references (or two sweeps of one epoch) with one id.
    #[error("reference receiver {id} given twice")]
    DuplicateReference {
        /// The id.
        id: String,
    },
    /// An epoch names a reference the tracker does not know.
    #[error("epoch at t = {time}: reference receiver {id} is unknown")]
    UnknownReference {
        /// The id.
        id: String,
        /// The epoch's time.
        time: f64,
    },
    /// A sweep with another number of angles than the model has fans.
    #[error("epoch at t = {time}: reference receiver {id} has {got} scan angles, the transmitter {expected} fans")]
    FanCount {
        /// The reference.
        id: String,
        /// The epoch's time.
        time: f64,
        /// Fans of the model.
        expected: usize,
        /// Angles given.
        got: usize,
    },
    /// A non-finite value.
    #[error("{item}: not a finite number")]
    NonFinite {
        /// What.
        item: String,
    },
    /// An epoch earlier than the last.
    #[error("epoch at t = {time} is earlier than the last one (t = {last})")]
    TimeNotIncreasing {
        /// The epoch's time.
        time: f64,
        /// The last time.
        last: f64,
    },
    /// The initial pose or calibration refused.
    #[error("tracker {item}: {reason}")]
    BadSetup {
        /// What.
        item: &'static str,
        /// Why.
        reason: Invalid,
    },
    /// A network names a transmitter it does not have.
    #[error("transmitter {id} is not in the tracked network")]
    UnknownTransmitter {
        /// The id.
        id: String,
    },
    /// A network given one transmitter id twice.
    #[error("transmitter {id} is already in the tracked network")]
    DuplicateTransmitter {
        /// The id.
        id: String,
    },
    /// No steady state (some component is not observed: its variance grows without
    /// bound).
    #[error("no steady-state covariance: {reason}")]
    NoSteadyState {
        /// Why (boxed: the error stays small).
        reason: Box<NoSteadyState>,
    },
}

/// Why [`Tracker::steady_state`](super::Tracker::steady_state) finds no steady-state
/// covariance (the Riccati iteration `P ← ((P + Q)⁻¹ + Λ)⁻¹` has no fixed point or
/// cannot start).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NoSteadyState {
    /// The epoch interval is not positive (or not finite).
    #[error("dt = {dt} is not positive")]
    BadInterval {
        /// The interval given, seconds.
        dt: f64,
    },
    /// A reference receiver the transmitter's model does not reach.
    #[error("reference {id}: {source}")]
    Reference {
        /// The receiver.
        id: String,
        /// The model's reason.
        source: SensorError,
    },
    /// The tilt sensor gives no observation at the pose.
    #[error("tilt sensor: {reason}")]
    TiltSensor {
        /// The sensor's reason, as it prints.
        reason: TiltFailure,
    },
    /// An iterate lost positive definiteness.
    #[error("the covariance is not positive definite")]
    NotPositiveDefinite,
    /// The iteration does not converge: some component is not observed and its
    /// variance grows without bound.
    #[error("the Riccati iteration does not converge: some component is not observed")]
    NotConverging,
}

/// The tilt sensor's refusal in [`NoSteadyState::TiltSensor`]: an up vector it cannot
/// read, or a reading it faults.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TiltFailure {
    /// The up vector has no reading.
    #[error("{0}")]
    Reading(SensorError),
    /// The reading is faulted.
    #[error("{0}")]
    Fault(crate::sensors::ReadingFault),
}
