//! The monitor of paper section 2: each timestamped reading is stable, compensated,
//! a warning that recalibration is needed, or a fault.

use super::compensator::sigma_max;
use super::filter::FilterState;
use super::{CompensationError, Compensator, Filter, HeadingStatus};
use crate::frames::{Rotation, H, T};
use crate::sensors::{Inclinometer, ReadingFault, SensorReading, TiltReading, TiltSensorModel};
use crate::Invalid;
use nalgebra::Vector3;
use std::fmt;

/// Default false-alarm probability of the stable threshold, per reading: 1e-3.
///
/// Stated for both of the crate's sensors and checked by seeded tests (the count of
/// alarms within 4 binomial σ of `n · p_fa`, unfiltered readings): the inclinometer
/// (σ = 2″ per axis: with a single reference reading `s = 2√2″`, threshold
/// `s √(−2 ln 1e-3)` ≈ 10.5″) and the accelerometer (1e-4 g per axis, tangential
/// σ_u = 1e-4 rad ≈ 20.6″ at 1 g: `s` ≈ 29.2″, threshold ≈ 108″).
pub const DEFAULT_FALSE_ALARM_RATE: f64 = 1e-3;

/// Default cap on the recalibration limit: 1°. The calibration's postures span the
/// tilts a levelling base allows, 0.5–2° ([`doc::model`](crate::doc::model#compensation), paper section 5); beyond about a
/// degree the compensation extrapolates the calibrated range, and the unobserved
/// heading's gauge error (second order in the tilt change, 0.2–2″ at 0.5°, four times
/// that at 1°) exceeds the sensor's 2″ noise.
pub const DEFAULT_MAX_LIMIT: f64 = std::f64::consts::PI / 180.0;

/// Default longest interval between readings before the filter restarts: 5 s (fifty
/// samples at 10 Hz; a longer silence means the stream was interrupted and the stand may
/// have moved meanwhile).
pub const DEFAULT_MAX_GAP: f64 = 5.0;

/// Settings of a [`Monitor`]. Thresholds left `None` are derived (see
/// [`Monitor::thresholds`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorSettings {
    /// Tilt change (rad) at or below which the transmitter is stable. `None`: the
    /// tilt change that noise alone exceeds with probability
    /// [`false_alarm_rate`](Self::false_alarm_rate).
    pub stable_threshold: Option<f64>,
    /// Tilt change (rad) above which recalibration is needed. `None`: derived from the
    /// calibration's covariance and [`allowed_error`](Self::allowed_error), capped at
    /// [`max_limit`](Self::max_limit).
    pub recalibrate_limit: Option<f64>,
    /// False-alarm probability per reading of the derived stable threshold. Default
    /// [`DEFAULT_FALSE_ALARM_RATE`].
    pub false_alarm_rate: f64,
    /// The 1σ compensation error (rad) the calibration's uncertainty may add before
    /// recalibration is called for. `None`: the sensor's own tilt noise, the larger
    /// tangential σ of one reading's up vector at the reference (the inclinometer's σ;
    /// the calibration may add as much error as the sensor's own noise).
    pub allowed_error: Option<f64>,
    /// Upper bound of the derived recalibration limit (rad). Default
    /// [`DEFAULT_MAX_LIMIT`].
    pub max_limit: f64,
    /// The reading filter. Default [`Filter::default`] (median 5, then τ = 1 s).
    pub filter: Filter,
    /// Longest interval (s) between readings over which the filter's memory is kept;
    /// after a longer one the filter restarts with the reading (which is used, and
    /// flagged by [`Update::filter_restarted`]). Default [`DEFAULT_MAX_GAP`].
    pub max_gap: f64,
}

impl Default for MonitorSettings {
    fn default() -> Self {
        Self {
            stable_threshold: None,
            recalibrate_limit: None,
            false_alarm_rate: DEFAULT_FALSE_ALARM_RATE,
            allowed_error: None,
            max_limit: DEFAULT_MAX_LIMIT,
            filter: Filter::default(),
            max_gap: DEFAULT_MAX_GAP,
        }
    }
}

/// Where a threshold came from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ThresholdBasis {
    /// Given in the settings.
    Given,
    /// `s · √(−2 ln p_fa)`: the tilt change between two noisy up vectors is Rayleigh
    /// distributed with scale `s = √(σ_I² + σ_ref²)` (σ per axis of the new and the
    /// reference reading's up vector), so noise alone exceeds it with probability
    /// `p_fa`. From the sensor's up-vector covariances at the reference,
    /// `s² = λ_max(Σ_u,new + Σ_u,ref)` (rad²): exact for a sensor whose tilt noise is
    /// the same in every direction (the inclinometer, an accelerometer with one σ on
    /// every axis), conservative otherwise (the larger variance on both axes).
    ///
    /// `p_fa` is for unfiltered readings and averaged over the reference reading's own
    /// error (drawn once, at network calibration): a filter lowers the noise of the
    /// readings it compares, so with one the real false-alarm rate is lower and the
    /// threshold conservative (a median of 5 passes ≈ π/10 of the variance, the
    /// low-pass g/(2 − g)); averaging the reference reading lowers `σ_ref` as 1/√n.
    FalseAlarm {
        /// `p_fa`.
        rate: f64,
        /// The Rayleigh scale `s`, rad.
        scale: f64,
    },
    /// `allowed / σ_max`: the compensation error due to the uncertainty of `R_TI` grows
    /// as `tilt change × σ_max` (σ_max = √λ_max of its covariance, see
    /// [`TiltUncertainty`](super::TiltUncertainty)); the limit is where it reaches the
    /// allowed error.
    CalibrationError {
        /// The allowed 1σ error, rad.
        allowed: f64,
        /// σ_max of `R_TI`, rad.
        sigma_max: f64,
    },
    /// The cap [`MonitorSettings::max_limit`] (no covariance, or the derived limit was
    /// larger).
    Cap,
}

/// The thresholds a monitor uses, with their basis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Stable threshold on the tilt change, rad.
    pub stable: f64,
    /// Why.
    pub stable_basis: ThresholdBasis,
    /// Recalibration limit on the tilt change, rad.
    pub limit: f64,
    /// Why.
    pub limit_basis: ThresholdBasis,
}

/// The classification of one reading (paper section 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Status {
    /// Tilt change ≤ the stable threshold: the transmitter has not moved; `R_HT,old`.
    Stable,
    /// Above the threshold, up to the limit: eq. 15's `R_HT,new`.
    Compensated,
    /// Above the limit: eq. 15's `R_HT,new`, but the calibration no longer holds —
    /// recalibrate.
    Recalibrate,
    /// The reading cannot be used ([`Update::fault`] says why); the state is unchanged.
    Fault,
}

impl Status {
    /// The name used in the CSV of `wmps compensate`.
    pub fn name(&self) -> &'static str {
        match self {
            Status::Stable => "stable",
            Status::Compensated => "compensated",
            Status::Recalibrate => "recalibrate",
            Status::Fault => "fault",
        }
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a reading was a fault. Plain data (no allocation), so a stream of faults costs
/// no more than a stream of good readings. `R` is the sensor's reading (the
/// inclinometer's by default).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Fault<R = TiltReading> {
    /// A component (of the sensor's [`SensorReading::AXES`]) is NaN or infinite.
    NotFinite {
        /// The reading.
        reading: R,
    },
    /// A component lies outside the sensor's range ±`range`.
    OutOfRange {
        /// The reading.
        reading: R,
        /// The component, by the sensor's name for it (one of
        /// [`SensorReading::AXES`]: `"alpha"`, `"beta"` for the inclinometer).
        axis: &'static str,
        /// The range's half-width, in the reading's unit.
        range: f64,
    },
    /// No attitude gives the reading (the sensor's [`ReadingFault::Impossible`];
    /// inclinometer: `sin²α + sin²β ≥ 1`).
    Impossible {
        /// The reading.
        reading: R,
    },
    /// The sensor refuses the reading for another reason: an accelerometer's shock,
    /// free fall or saturation, a custom sensor's own check
    /// ([`TiltSensorModel::check`]).
    Sensor {
        /// The reading.
        reading: R,
        /// Why.
        fault: ReadingFault,
    },
    /// The time is not finite.
    BadTime {
        /// The time given.
        time: f64,
    },
    /// The time is not after the previous accepted reading's (backwards or repeated).
    TimeNotIncreasing {
        /// The time given.
        time: f64,
        /// The previous accepted time.
        previous: f64,
    },
    /// The time lies before the previous accepted reading's, which had jumped forward
    /// by more than [`MonitorSettings::max_gap`], and after the one before the jump: the
    /// jump was a glitch of the clock. The monitor goes back to the time base (and the
    /// filter state) it had before the jump; this reading is not used.
    TimeGlitch {
        /// The time given.
        time: f64,
        /// The time of the jump (the previous accepted reading).
        jump: f64,
        /// The time before the jump, which the stream continues from.
        resumed: f64,
    },
}

/// `(c1, c2, …)` of a reading, each with `precision` digits in scientific notation
/// when given.
struct Shown<'a, R>(&'a R, Option<usize>);

impl<R: SensorReading> fmt::Display for Shown<'_, R> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("(")?;
        for k in 0..R::AXES.len() {
            if k > 0 {
                f.write_str(", ")?;
            }
            let v = self.0.component(k);
            match self.1 {
                Some(p) => write!(f, "{v:.p$e}")?,
                None => write!(f, "{v}")?,
            }
        }
        f.write_str(")")
    }
}

/// The unit after a number, with its space (none when the reading has no unit).
fn unit<R: SensorReading>() -> String {
    if R::UNIT.is_empty() {
        String::new()
    } else {
        format!(" {}", R::UNIT)
    }
}

impl<R: SensorReading> fmt::Display for Fault<R> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sensor = R::SENSOR;
        match self {
            Fault::NotFinite { reading } => write!(
                f,
                "{sensor} reading {} is not finite",
                Shown(reading, None)
            ),
            Fault::OutOfRange {
                reading,
                axis,
                range,
            } => write!(
                f,
                "{sensor} reading {}{u}: {axis} is outside the range ±{range:.6e}{u}",
                Shown(reading, Some(6)),
                u = unit::<R>()
            ),
            Fault::Impossible { reading } => write!(
                f,
                "{sensor} reading {}: no attitude gives it",
                Shown(reading, None)
            ),
            Fault::Sensor { reading, fault } => write!(
                f,
                "{sensor} reading {}{}: {fault}",
                Shown(reading, None),
                unit::<R>()
            ),
            Fault::BadTime { time } => write!(f, "time {time} is not finite"),
            Fault::TimeNotIncreasing { time, previous } => {
                write!(
                    f,
                    "time {time} s is not after the previous reading's {previous} s"
                )
            }
            Fault::TimeGlitch { time, jump, resumed } => write!(
                f,
                "time {time} s is before the previous reading's {jump} s: that jump was a glitch, the stream goes on from {resumed} s"
            ),
        }
    }
}

/// The monitor's verdict on one reading (`R`: the sensor's reading, the inclinometer's
/// by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Update<R = TiltReading> {
    /// The reading's time, seconds.
    pub time: f64,
    /// The classification.
    pub status: Status,
    /// The filtered tilt change (rad) from the reference; `None` for a fault.
    pub tilt_change: Option<f64>,
    /// The filtered reading; `None` for a fault.
    pub filtered: Option<R>,
    /// `R_HT`: `R_HT,old` when stable, eq. 15's `R_HT,new` when compensated or
    /// recalibrate, `None` for a fault.
    pub rotation: Option<Rotation<H, T>>,
    /// `t_HT` when the position correction is on (`t_HT,old` when stable).
    pub translation: Option<Vector3<f64>>,
    /// The heading is never observed (the gauge used); `None` for a fault.
    pub heading: Option<HeadingStatus>,
    /// Why the reading was a fault.
    pub fault: Option<Fault<R>>,
    /// Whether the filter restarted with this reading (after a gap longer than
    /// [`MonitorSettings::max_gap`], or a clock set back; see [`Monitor`]): it then
    /// carries no memory of earlier readings.
    pub filter_restarted: bool,
}

/// Classifies each timestamped reading of one transmitter and compensates its
/// orientation (paper section 2 and section 4), over the tilt sensor `S` of its
/// [`Compensator`] (the inclinometer by default; monomorphised).
///
/// For a reading at time `t`: faults first (non-finite time, time not after the last
/// accepted reading, a reading the sensor refuses — [`TiltSensorModel::check`]: for
/// the inclinometer non-finite, out of range or impossible, for the accelerometer also
/// shock, free fall or saturation); a fault
/// leaves the state exactly as it was, so the next good reading is handled as if the
/// bad one never came. After a gap above [`MonitorSettings::max_gap`] the filter
/// restarts with the reading, which is used.
///
/// # Time glitches and resynchronisation
/// With `t_last` the last accepted time and `g` = [`MonitorSettings::max_gap`]:
/// * `t > t_last`: accepted; if `t − t_last > g` the filter restarts (a slow stream, or
///   a stream resumed after an interruption), and the monitor remembers the time base
///   and filter state before this jump until the next reading.
/// * `t ≤ t_last`, directly after such a jump, with `t` after the time before it: the
///   jump was a clock glitch ([`Fault::TimeGlitch`]). This reading is a fault, and the
///   monitor returns to the time base and filter state it had before the jump: from the
///   next reading on the stream goes on as if the glitched reading had not come. A
///   forward glitch thus costs one fault row (and the glitched reading, used when it
///   came, with a restarted filter).
/// * `t < t_last − g` (the clock was set back): a fault, remembered; if the next
///   reading follows it (after it, within `g`) and also lies before `t_last − g`, the
///   new time base is accepted and the filter restarts — one fault row.
/// * otherwise (`t_last − g ≤ t ≤ t_last`: a repeated or slightly early time):
///   [`Fault::TimeNotIncreasing`]; the stream goes on when times pass `t_last` again.
///
/// A good reading is filtered (each component); the tilt change `τ` = angle between
/// `u_I,old` and the filtered reading's up vector `u_I,new` is compared with the [`Thresholds`]:
/// `τ ≤ stable` → [`Status::Stable`] (`R_HT,old`), `stable < τ ≤ limit` →
/// [`Status::Compensated`], `τ > limit` → [`Status::Recalibrate`] (both with eq. 15's
/// `R_HT,new` from the filtered reading).
///
/// ```
/// use wmps::compensation::*;
/// use wmps::frames::{Rotation, H, T, I};
/// use wmps::sensors::{Inclinometer, TiltReading, TiltSensorModel, ARCSEC};
/// let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.002, -0.001, 1.2);
/// let r_ht: Rotation<H, T> = Rotation::rz(0.4);
/// let inc = Inclinometer::default();
/// let reference = ReferenceState { rotation: r_ht, reading: inc.predict(&(r_ti * r_ht))?, translation: None };
/// let comp = Compensator::new(r_ti, None, reference, CompensatorOptions::default())?;
/// let settings = MonitorSettings { filter: Filter::None, ..Default::default() };
/// let mut m = Monitor::new(comp, settings)?;
/// assert_eq!(m.update(0.0, &reference.reading).status, Status::Stable);
/// let tilted = inc.predict(&(r_ti * r_ht * Rotation::<H, H>::rx(60.0 * ARCSEC)))?;
/// assert_eq!(m.update(0.1, &tilted).status, Status::Compensated);
/// assert_eq!(m.update(0.1, &tilted).status, Status::Fault); // repeated time
/// assert_eq!(m.update(0.2, &TiltReading::new(f64::NAN, 0.0)).status, Status::Fault);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Monitor<S: TiltSensorModel = Inclinometer> {
    compensator: Compensator<S>,
    settings: MonitorSettings,
    thresholds: Thresholds,
    filter: FilterState<S::Reading>,
    last_time: Option<f64>,
    /// After an accepted forward jump beyond `max_gap`: the time and filter state
    /// before it (to go back to if the jump proves a glitch).
    before_jump: Option<(f64, FilterState<S::Reading>)>,
    /// The last rejected time more than `max_gap` before the last accepted one (a clock
    /// set back, if the next reading follows it).
    set_back: Option<f64>,
}

impl<S: TiltSensorModel> Monitor<S> {
    /// A monitor over `compensator`.
    ///
    /// # Errors
    /// An invalid filter; a false-alarm rate outside (0, 1); thresholds, allowed error,
    /// cap or gap limit not positive and finite; a stable threshold not below the
    /// recalibration limit.
    pub fn new(
        compensator: Compensator<S>,
        settings: MonitorSettings,
    ) -> Result<Self, CompensationError> {
        let setting = |item: &'static str, reason: Invalid| CompensationError::Setting {
            item,
            reason: Box::new(reason),
        };
        settings
            .filter
            .validate()
            .map_err(|source| CompensationError::Filter { source })?;
        let p = settings.false_alarm_rate;
        if !(p > 0.0 && p < 1.0) {
            return Err(setting(
                "false-alarm rate",
                Invalid::NotProbability { value: p },
            ));
        }
        let positive = |item: &'static str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(v)
            } else {
                Err(setting(
                    item,
                    Invalid::NotPositiveAndFinite {
                        what: "",
                        value: v,
                        unit: "",
                    },
                ))
            }
        };
        positive("max gap", settings.max_gap)?;
        positive("max limit", settings.max_limit)?;
        let (stable, stable_basis) = match settings.stable_threshold {
            Some(s) => (positive("stable threshold", s)?, ThresholdBasis::Given),
            None => {
                let scale = sigma_max(
                    &(compensator.reading_up_covariance() + compensator.reference_up_covariance()),
                );
                let s = scale * (-2.0 * p.ln()).sqrt();
                (
                    positive("stable threshold (from the noise)", s)?,
                    ThresholdBasis::FalseAlarm { rate: p, scale },
                )
            }
        };
        let (limit, limit_basis) = match settings.recalibrate_limit {
            Some(l) => (positive("recalibration limit", l)?, ThresholdBasis::Given),
            None => {
                let allowed = positive(
                    "allowed error",
                    settings
                        .allowed_error
                        .unwrap_or_else(|| sigma_max(compensator.reading_up_covariance())),
                )?;
                match compensator.covariance() {
                    Some(c) => {
                        let sigma_max = sigma_max(c);
                        let derived = allowed / sigma_max;
                        if derived.is_finite() && derived < settings.max_limit {
                            (
                                derived,
                                ThresholdBasis::CalibrationError { allowed, sigma_max },
                            )
                        } else {
                            (settings.max_limit, ThresholdBasis::Cap)
                        }
                    }
                    None => (settings.max_limit, ThresholdBasis::Cap),
                }
            }
        };
        if stable >= limit {
            return Err(setting(
                "thresholds",
                Invalid::ThresholdOrder { stable, limit },
            ));
        }
        let init = compensator.reference().reading;
        Ok(Self {
            compensator,
            filter: FilterState::new(settings.filter, init),
            settings,
            thresholds: Thresholds {
                stable,
                stable_basis,
                limit,
                limit_basis,
            },
            last_time: None,
            before_jump: None,
            set_back: None,
        })
    }

    /// The thresholds in use, with their basis.
    pub fn thresholds(&self) -> &Thresholds {
        &self.thresholds
    }
    /// The settings.
    pub fn settings(&self) -> &MonitorSettings {
        &self.settings
    }
    /// The compensator.
    pub fn compensator(&self) -> &Compensator<S> {
        &self.compensator
    }
    /// The time of the last accepted reading.
    pub fn last_time(&self) -> Option<f64> {
        self.last_time
    }
    /// Forgets the filter's history and the last time (e.g. after maintenance).
    pub fn reset(&mut self) {
        self.filter.reset();
        self.last_time = None;
        self.before_jump = None;
        self.set_back = None;
    }

    fn fault(time: f64, fault: Fault<S::Reading>) -> Update<S::Reading> {
        Update {
            time,
            status: Status::Fault,
            tilt_change: None,
            filtered: None,
            rotation: None,
            translation: None,
            heading: None,
            fault: Some(fault),
            filter_restarted: false,
        }
    }

    /// Classifies the reading taken at `time` (seconds) and compensates the orientation.
    /// Never fails: an unusable input is a [`Status::Fault`] that leaves the state
    /// unchanged.
    pub fn update(&mut self, time: f64, reading: &S::Reading) -> Update<S::Reading> {
        if !time.is_finite() {
            return Self::fault(time, Fault::BadTime { time });
        }
        if let Err(why) = self.compensator.sensor().check(reading) {
            let reading = *reading;
            let fault = match why {
                ReadingFault::NotFinite => Fault::NotFinite { reading },
                ReadingFault::OutOfRange { axis, range } => Fault::OutOfRange {
                    reading,
                    axis,
                    range,
                },
                ReadingFault::Impossible => Fault::Impossible { reading },
                fault => Fault::Sensor { reading, fault },
            };
            // A bad reading leaves the state as it was, time bookkeeping included.
            if let Some(prev) = self.last_time {
                if time <= prev {
                    return Self::fault(
                        time,
                        Fault::TimeNotIncreasing {
                            time,
                            previous: prev,
                        },
                    );
                }
            }
            return Self::fault(time, fault);
        }
        let gap = self.settings.max_gap;
        // The time: in order, after a gap, or out of order (see the type's doc).
        let filter_restarted = match self.last_time {
            None => false,
            Some(prev) if time > prev => {
                self.set_back = None;
                if time - prev > gap {
                    self.before_jump = Some((prev, self.filter.clone()));
                    self.filter.reset();
                    true
                } else {
                    self.before_jump = None;
                    false
                }
            }
            Some(prev) => {
                if let Some((resumed, _)) = self.before_jump {
                    if time > resumed {
                        if let Some((t0, state)) = self.before_jump.take() {
                            self.last_time = Some(t0);
                            self.filter = state;
                        }
                        return Self::fault(
                            time,
                            Fault::TimeGlitch {
                                time,
                                jump: prev,
                                resumed,
                            },
                        );
                    }
                }
                let follows = self.set_back.is_some_and(|c| time > c && time - c <= gap);
                if time < prev - gap && follows {
                    // The clock was set back: the new time base.
                    self.set_back = None;
                    self.before_jump = None;
                    self.filter.reset();
                    true
                } else {
                    if time < prev - gap {
                        self.set_back = Some(time);
                    }
                    return Self::fault(
                        time,
                        Fault::TimeNotIncreasing {
                            time,
                            previous: prev,
                        },
                    );
                }
            }
        };
        let filtered = self.filter.push(time, *reading);
        self.last_time = Some(time);
        let Some(c) = self.compensator.compensate_fast(&filtered) else {
            // A median of valid inclinometer readings is valid; a filtered reading of
            // another sensor may not be (an accelerometer's near the magnitude limit).
            let fault = self
                .compensator
                .sensor()
                .check(&filtered)
                .err()
                .unwrap_or(ReadingFault::Refused);
            return Self::fault(
                time,
                Fault::Sensor {
                    reading: filtered,
                    fault,
                },
            );
        };
        let th = &self.thresholds;
        let (status, rotation, translation) = if c.tilt_change <= th.stable {
            let r = self.compensator.reference();
            let t = c.translation.and(r.translation);
            (Status::Stable, r.rotation, t)
        } else if c.tilt_change <= th.limit {
            (Status::Compensated, c.rotation, c.translation)
        } else {
            (Status::Recalibrate, c.rotation, c.translation)
        };
        Update {
            time,
            status,
            tilt_change: Some(c.tilt_change),
            filtered: Some(filtered),
            rotation: Some(rotation),
            translation,
            heading: Some(c.heading),
            fault: None,
            filter_restarted,
        }
    }
}
