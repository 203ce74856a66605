//! Smoothing of the live readings: a running median that a spike does not drag, and a
//! first-order low-pass.

use crate::sensors::{SensorReading, MAX_READING_AXES};
use std::fmt;
use std::str::FromStr;

/// The largest median window (samples).
pub const MAX_MEDIAN_WINDOW: usize = 31;

/// How readings are smoothed before the tilt change is judged (paper section 2: the
/// inclinometer's bandwidth is 5 Hz, the stand moves much more slowly).
///
/// Each component of the reading is filtered on its own (α and β for the
/// inclinometer, `a_x, a_y, a_z` for the accelerometer; the sensor then turns the
/// filtered reading into its up vector):
///
/// * the **median** of the last `window` readings (each axis) ignores a spike of up to
///   `(window − 1)/2` consecutive samples entirely — a mean would be dragged by it;
/// * the **low-pass** `y ← y + (1 − e^(−Δt/τ)) (x − y)` (first order, time constant τ,
///   exact for irregular sampling) averages the remaining noise, reducing its variance
///   by about `Δt / 2τ` for a sample interval `Δt ≪ τ`, at the price of a lag τ.
///
/// Until a median window has filled, the median of the samples so far is used (the
/// mean of the middle two for an even count), so a spike among the first two samples
/// is only halved. The filter restarts after a gap
/// ([`MonitorSettings::max_gap`](super::MonitorSettings::max_gap)).
///
/// Parsed from the command line's `--filter`: `none`, `median` or `median:N`,
/// `lowpass` or `lowpass:TAU` (seconds), `median-lowpass` or `median-lowpass:N:TAU`.
///
/// ```
/// use wmps::compensation::Filter;
/// assert_eq!("none".parse::<Filter>()?, Filter::None);
/// assert_eq!("median:7".parse::<Filter>()?, Filter::Median { window: 7 });
/// assert!("median:4".parse::<Filter>().is_err()); // the window must be odd
/// # Ok::<(), wmps::compensation::ParseFilterError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Filter {
    /// Each reading as it comes. The stable threshold's false-alarm rate is exact only
    /// with this filter (the others lower the noise, so the stated rate is then an
    /// upper bound).
    None,
    /// Running median over an odd `window` (1..=31) of samples.
    Median {
        /// Samples, odd.
        window: usize,
    },
    /// First-order low-pass with this time constant (seconds, > 0).
    LowPass {
        /// τ, seconds.
        time_constant: f64,
    },
    /// A running median followed by a first-order low-pass. The default, with a window
    /// of 5 (a lone spike, even two in a row, is ignored; at 10 Hz the window spans
    /// 0.5 s) and τ = 1 s (the stand's settling and thermal motion take seconds to
    /// hours).
    MedianLowPass {
        /// Samples, odd.
        window: usize,
        /// τ, seconds.
        time_constant: f64,
    },
}

/// The default median window (samples).
pub const DEFAULT_MEDIAN_WINDOW: usize = 5;
/// The default low-pass time constant (seconds).
pub const DEFAULT_TIME_CONSTANT: f64 = 1.0;

impl Default for Filter {
    fn default() -> Self {
        Filter::MedianLowPass {
            window: DEFAULT_MEDIAN_WINDOW,
            time_constant: DEFAULT_TIME_CONSTANT,
        }
    }
}

impl Filter {
    /// Checks the parameters.
    ///
    /// # Errors
    /// A window that is even, zero or above [`MAX_MEDIAN_WINDOW`]; a time constant
    /// that is not positive and finite.
    pub fn validate(&self) -> Result<(), FilterError> {
        let win = |w: usize| {
            if w == 0 || w % 2 == 0 || w > MAX_MEDIAN_WINDOW {
                Err(FilterError::MedianWindow { window: w })
            } else {
                Ok(())
            }
        };
        let tau = |t: f64| {
            if t > 0.0 && t.is_finite() {
                Ok(())
            } else {
                Err(FilterError::TimeConstant { time_constant: t })
            }
        };
        match *self {
            Filter::None => Ok(()),
            Filter::Median { window } => win(window),
            Filter::LowPass { time_constant } => tau(time_constant),
            Filter::MedianLowPass {
                window,
                time_constant,
            } => win(window).and(tau(time_constant)),
        }
    }
}

impl fmt::Display for Filter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Filter::None => write!(f, "none"),
            Filter::Median { window } => write!(f, "median:{window}"),
            Filter::LowPass { time_constant } => write!(f, "lowpass:{time_constant}"),
            Filter::MedianLowPass {
                window,
                time_constant,
            } => write!(f, "median-lowpass:{window}:{time_constant}"),
        }
    }
}

/// A filter's parameter out of its domain ([`Filter::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FilterError {
    /// A median window that is even, zero or above [`MAX_MEDIAN_WINDOW`].
    #[error("median window {window} must be odd and between 1 and {MAX_MEDIAN_WINDOW}")]
    MedianWindow {
        /// The window given.
        window: usize,
    },
    /// A low-pass time constant that is not positive and finite (s).
    #[error("low-pass time constant {time_constant} s must be positive and finite")]
    TimeConstant {
        /// The time constant given, s.
        time_constant: f64,
    },
}

/// A filter specification that cannot be parsed ([`Filter::from_str`]); each names the
/// specification given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseFilterError {
    /// Not a filter's name, or the wrong number of arguments.
    #[error(
        "unknown filter \"{given}\" (none, median[:N], lowpass[:TAU], median-lowpass[:N:TAU])"
    )]
    Unknown {
        /// The specification.
        given: String,
    },
    /// The window is not a count.
    #[error("filter \"{given}\": window \"{text}\" is not a count")]
    Window {
        /// The specification.
        given: String,
        /// The window's text.
        text: String,
    },
    /// The time constant is not a number.
    #[error("filter \"{given}\": time constant \"{text}\" is not a number")]
    TimeConstant {
        /// The specification.
        given: String,
        /// The time constant's text.
        text: String,
    },
    /// A parameter out of its domain.
    #[error("filter \"{given}\": {reason}")]
    Invalid {
        /// The specification.
        given: String,
        /// Which parameter, and why.
        reason: FilterError,
    },
}

impl FromStr for Filter {
    type Err = ParseFilterError;
    fn from_str(s: &str) -> Result<Self, ParseFilterError> {
        let mut parts = s.trim().split(':');
        let name = parts.next().unwrap_or("");
        let args: Vec<&str> = parts.collect();
        let given = || s.to_string();
        let window = |a: Option<&&str>| -> Result<usize, ParseFilterError> {
            match a {
                None => Ok(DEFAULT_MEDIAN_WINDOW),
                Some(t) => t.parse::<usize>().map_err(|_| ParseFilterError::Window {
                    given: given(),
                    text: t.to_string(),
                }),
            }
        };
        let tau = |a: Option<&&str>| -> Result<f64, ParseFilterError> {
            match a {
                None => Ok(DEFAULT_TIME_CONSTANT),
                Some(t) => t
                    .parse::<f64>()
                    .map_err(|_| ParseFilterError::TimeConstant {
                        given: given(),
                        text: t.to_string(),
                    }),
            }
        };
        let f = match (name, args.len()) {
            ("none", 0) => Filter::None,
            ("median", 0 | 1) => Filter::Median {
                window: window(args.first())?,
            },
            ("lowpass", 0 | 1) => Filter::LowPass {
                time_constant: tau(args.first())?,
            },
            ("median-lowpass" | "median+lowpass", 0 | 2) => Filter::MedianLowPass {
                window: window(args.first())?,
                time_constant: tau(args.get(1))?,
            },
            _ => return Err(ParseFilterError::Unknown { given: given() }),
        };
        f.validate().map_err(|reason| ParseFilterError::Invalid {
            given: given(),
            reason,
        })?;
        Ok(f)
    }
}

/// The running state of a [`Filter`] over readings `R`: fixed-size, no allocation per
/// sample.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FilterState<R> {
    filter: Filter,
    ring: [R; MAX_MEDIAN_WINDOW],
    len: usize,
    head: usize,
    low: Option<(f64, R)>,
    // The last (Δt, gain): readings mostly come at a fixed rate.
    gain: (f64, f64),
}

fn median(values: &mut [f64]) -> f64 {
    // Insertion sort: the window is small.
    for i in 1..values.len() {
        let x = values[i];
        let mut j = i;
        while j > 0 && values[j - 1] > x {
            values[j] = values[j - 1];
            j -= 1;
        }
        values[j] = x;
    }
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// A reading from its components, or `fallback` should the type refuse them (it never
/// does for a well-formed [`SensorReading`]: the length is its own).
#[inline]
fn from_values<R: SensorReading>(values: &[f64], fallback: R) -> R {
    R::from_components(R::SENSOR, values).unwrap_or(fallback)
}

impl<R: SensorReading> FilterState<R> {
    /// A filter state; the reading `init` only fills the ring (never read before it is
    /// overwritten).
    pub(crate) fn new(filter: Filter, init: R) -> Self {
        Self {
            filter,
            ring: [init; MAX_MEDIAN_WINDOW],
            len: 0,
            head: 0,
            low: None,
            gain: (-1.0, 0.0), // Δt > 0 always: never a hit
        }
    }

    pub(crate) fn reset(&mut self) {
        self.len = 0;
        self.head = 0;
        self.low = None;
    }

    fn push_median(&mut self, window: usize, x: R) -> R {
        let window = window.clamp(1, MAX_MEDIAN_WINDOW);
        self.ring[self.head] = x;
        self.head = (self.head + 1) % window;
        self.len = (self.len + 1).min(window);
        if self.len <= 8 {
            self.median_of::<8>(x)
        } else {
            self.median_of::<MAX_MEDIAN_WINDOW>(x)
        }
    }

    /// The per-axis median of the `len` samples, sorted in scratch arrays of `N`.
    fn median_of<const N: usize>(&self, fallback: R) -> R {
        let n = self.len.min(N);
        let axes = R::AXES.len().min(MAX_READING_AXES);
        let mut out = [0.0; MAX_READING_AXES];
        let mut a = [0.0; N];
        for (k, o) in out.iter_mut().enumerate().take(axes) {
            for (j, v) in a.iter_mut().enumerate().take(n) {
                *v = self.ring[j].component(k);
            }
            *o = median(&mut a[..n]);
        }
        from_values(&out[..axes], fallback)
    }

    fn push_low(&mut self, tau: f64, t: f64, x: R) -> R {
        let y = match self.low {
            None => x,
            Some((t0, y)) => {
                let dt = t - t0;
                // Timestamps of a fixed-rate stream differ in their last bits: reuse the
                // gain when Δt agrees within 1e-9 (relative), a gain error of ≤ 1e-9.
                let g = if (dt - self.gain.0).abs() <= 1e-9 * dt {
                    self.gain.1
                } else {
                    let g = -(-dt / tau).exp_m1();
                    self.gain = (dt, g);
                    g
                };
                let axes = R::AXES.len().min(MAX_READING_AXES);
                let mut out = [0.0; MAX_READING_AXES];
                for (k, o) in out.iter_mut().enumerate().take(axes) {
                    let (yk, xk) = (y.component(k), x.component(k));
                    *o = yk + g * (xk - yk);
                }
                from_values(&out[..axes], x)
            }
        };
        self.low = Some((t, y));
        y
    }

    /// Adds a (valid) sample at time `t` (strictly after the previous one) and returns
    /// the filtered reading.
    pub(crate) fn push(&mut self, t: f64, x: R) -> R {
        match self.filter {
            Filter::None => x,
            Filter::Median { window } => self.push_median(window, x),
            Filter::LowPass { time_constant } => self.push_low(time_constant, t, x),
            Filter::MedianLowPass {
                window,
                time_constant,
            } => {
                let m = self.push_median(window, x);
                self.push_low(time_constant, t, m)
            }
        }
    }
}
