use crate::Invalid;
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
        /// Why the attitude has no valid reading (boxed: the error stays small).
        reason: Box<Invalid>,
    },
    /// A fan plane's parameters are invalid.
    #[error("fan plane {}: {reason}", .fan + 1)]
    InvalidPlane {
        /// Index of the fan (0-based; 1-based in the message).
        fan: usize,
        /// Why (boxed: the error stays small).
        reason: Box<Invalid>,
    },
    /// A fan never sweeps the point.
    #[error("fan {}: never reaches point ({x:.4}, {y:.4}, {z:.4}) m in T ({reason})", .fan + 1)]
    Unreachable {
        /// Index of the fan (0-based; 1-based in the message).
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
    /// A sweep model refused a point for a reason of its own (the model's message
    /// wrapped so that it names the fan).
    #[error("fan {}: the model refuses point ({x:.4}, {y:.4}, {z:.4}) m in T: {reason}", .fan + 1)]
    FanModel {
        /// Index of the fan (0-based; 1-based in the message).
        fan: usize,
        /// The point, in T.
        x: f64,
        /// The point, in T.
        y: f64,
        /// The point, in T.
        z: f64,
        /// The model's own error.
        #[source]
        reason: Box<SensorError>,
    },
    /// A fan index beyond the transmitter's fans.
    #[error("fan {}: the transmitter has only {count} fans", .fan + 1)]
    NoSuchFan {
        /// The index asked for (0-based; 1-based in the message).
        fan: usize,
        /// How many fans there are.
        count: usize,
    },
    /// A sensor parameter that cannot be used.
    #[error("{item}: {reason}")]
    InvalidParameter {
        /// Which parameter.
        item: String,
        /// Why (boxed: the error stays small).
        reason: Box<Invalid>,
    },
    /// Timing parameters or times that cannot be converted.
    #[error("timing: {reason}")]
    InvalidTiming {
        /// Why (boxed: the error stays small).
        reason: Box<Invalid>,
    },
    /// A sweep of a transmitter model does not reach the point (the sweep number is
    /// 0-based here and 1-based in the message).
    #[error("sweep {}: never reaches point ({x:.4}, {y:.4}, {z:.4}) m in T ({reason})", .sweep + 1)]
    SweepUnreachable {
        /// Index of the sweep (0-based).
        sweep: usize,
        /// The point, in T.
        x: f64,
        /// The point, in T.
        y: f64,
        /// The point, in T.
        z: f64,
        /// Why.
        reason: &'static str,
    },
    /// The point lies outside the transmitter's stated field of view.
    #[error(
        "sweep {}: the point at azimuth {azimuth:.4} rad, elevation {elevation:.4} rad in T is \
         outside the field of view (±{half_azimuth:.4} rad, ±{half_elevation:.4} rad)",
        .sweep + 1
    )]
    OutsideFieldOfView {
        /// Index of the sweep (0-based).
        sweep: usize,
        /// `atan2(y, x)` of the point, radians.
        azimuth: f64,
        /// `atan2(z, √(x² + y²))` of the point, radians.
        elevation: f64,
        /// Half-width of the horizontal field of view, radians.
        half_azimuth: f64,
        /// Half-height of the vertical field of view, radians.
        half_elevation: f64,
    },
    /// A calibration parameter the model does not implement is non-zero.
    #[error(
        "sweep {}: calibration parameter {parameter} = {value:.6e} is not modelled ({reason}); \
         only zero is accepted",
        .sweep + 1
    )]
    UnsupportedCalibration {
        /// Index of the sweep (0-based).
        sweep: usize,
        /// The parameter's name as in the OOTX frame (`"curve"`, `"ogeemag"`, …).
        parameter: &'static str,
        /// Its value.
        value: f64,
        /// Why it is not modelled.
        reason: &'static str,
    },
    /// An accelerometer reading larger than 1 g beyond the tolerance: shock, vibration or
    /// an acceleration of the sensor, not gravity alone.
    #[error(
        "accelerometer reading: |a| = {magnitude:.6} g exceeds 1 g by more than {tolerance:.4} \
         (shock, vibration or acceleration)"
    )]
    Shock {
        /// `‖a_S‖`, in g.
        magnitude: f64,
        /// The relative tolerance on `|‖a_S‖ − 1|`.
        tolerance: f64,
    },
    /// An accelerometer reading smaller than 1 g beyond the tolerance: free fall, or the
    /// sensor accelerating downwards.
    #[error(
        "accelerometer reading: |a| = {magnitude:.6} g falls short of 1 g by more than \
         {tolerance:.4} (free fall or downward acceleration)"
    )]
    FreeFall {
        /// `‖a_S‖`, in g.
        magnitude: f64,
        /// The relative tolerance on `|‖a_S‖ − 1|`.
        tolerance: f64,
    },
    /// An accelerometer axis at or beyond its full scale: the reading is clipped.
    #[error(
        "accelerometer reading: {axis} = {value:.6} g is at or beyond the full scale \
         ±{full_scale:.4} g (saturated)"
    )]
    Saturated {
        /// `"ax"`, `"ay"` or `"az"`.
        axis: &'static str,
        /// The reading, in g.
        value: f64,
        /// The full scale, in g.
        full_scale: f64,
    },
    /// A reading given as a list of numbers has the wrong number of components.
    #[error("{sensor} reading: expected {expected} components ({}), got {got}", .axes.join(", "))]
    ReadingLength {
        /// The sensor model's name.
        sensor: &'static str,
        /// How many components it reads.
        expected: usize,
        /// Their names.
        axes: &'static [&'static str],
        /// How many were given.
        got: usize,
    },
}

#[cfg(test)]
mod tests {
    /// Errors travel inside the solvers' errors: keep them small (clippy's
    /// `result_large_err` on the layers above).
    #[test]
    fn sensor_error_stays_small() {
        assert!(std::mem::size_of::<super::SensorError>() <= 56);
    }

    /// Fans and sweeps are numbered from 1 in messages.
    #[test]
    fn messages_number_fans_from_one() {
        let e = super::SensorError::NoSuchFan { fan: 2, count: 2 };
        assert_eq!(e.to_string(), "fan 3: the transmitter has only 2 fans");
    }
}
