use thiserror::Error;

/// Errors of the `sensors` layer: each names the item and the reason.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SensorError {
    /// A value is NaN or infinite.
    #[error("{item}: not a finite number")]
    NonFinite {
        /// What was not finite.
        item: String,
    },
    /// A tilt reading lies outside the sensor's range.
    #[error(
        "inclinometer reading: {axis} = {value:.6e} rad is outside the range ±{range:.6e} rad"
    )]
    OutOfRange {
        /// "alpha" or "beta".
        axis: &'static str,
        /// The reading.
        value: f64,
        /// The range's half-width.
        range: f64,
    },
    /// `sin²α + sin²β ≥ 1`: no up vector has these inclinations.
    #[error(
        "inclinometer reading: sin²α + sin²β = {sum:.6} ≥ 1, no attitude has these inclinations"
    )]
    ImpossibleReading {
        /// `sin²α + sin²β`.
        sum: f64,
    },
    /// An attitude whose up vector points down or outside the range.
    #[error("attitude: {reason}")]
    BadAttitude {
        /// Why the attitude has no valid reading.
        reason: String,
    },
    /// A fan plane's parameters are invalid.
    #[error("fan plane {fan}: {reason}")]
    InvalidPlane {
        /// Index of the fan (0-based).
        fan: usize,
        /// Why.
        reason: String,
    },
    /// A fan never sweeps the point.
    #[error("fan {fan}: never reaches point ({x:.4}, {y:.4}, {z:.4}) m in T ({reason})")]
    Unreachable {
        /// Index of the fan (0-based).
        fan: usize,
        /// The point, in T.
        x: f64,
        /// The point, in T.
        y: f64,
        /// The point, in T.
        z: f64,
        /// Why.
        reason: &'static str,
    },
    /// A fan index beyond the transmitter's fans.
    #[error("fan {fan}: the transmitter has only {count} fans")]
    NoSuchFan {
        /// The index asked for.
        fan: usize,
        /// How many fans there are.
        count: usize,
    },
    /// A sensor parameter that cannot be used.
    #[error("{item}: {reason}")]
    InvalidParameter {
        /// Which parameter.
        item: String,
        /// Why.
        reason: String,
    },
    /// Timing parameters or times that cannot be converted.
    #[error("timing: {reason}")]
    InvalidTiming {
        /// Why.
        reason: String,
    },
}
