//! Sensor models behind traits.
//!
//! * Transmitters: the sweep model [`SweepModel`] (number of fans, scan angle and its
//!   gradient, the local plane), implemented by the flat-fan [`FanTransmitter`] (two
//!   [`FanPlane`]s), the [`MultiFanTransmitter`] (any number) and the Lighthouse v2 base
//!   station [`LighthouseV2`]; the older fan-plane trait [`RotaryLaserTransmitter`] and
//!   the head timing [`ScanTiming`].
//! * Tilt sensors: the model [`TiltSensorModel`] with an associated
//!   [`SensorReading`], implemented by the two-axis [`Inclinometer`] ([`TiltReading`])
//!   and the three-axis [`Accelerometer`] ([`AccelerometerReading`]); the older
//!   inclinometer trait [`TiltSensor`].
//!
//! A new sensor model is a new type implementing the trait; nothing here needs editing.
//!
//! # Retiring the older traits
//! [`SweepModel`] and [`TiltSensorModel`] are written to replace
//! [`RotaryLaserTransmitter`] and [`TiltSensor`]: once every solver is generic over the
//! new traits (issue 10), the old impls for [`FanTransmitter`] and [`Inclinometer`] are
//! deleted (the new impls carry the same numbers: the tilt one delegates today and takes
//! the bodies over), and the old traits with them. Until then a module that imports
//! both traits of a pair calls the shared method names through the trait
//! (`SweepModel::scan_angle(&tx, m, &p)`).

mod accelerometer;
mod error;
mod inclinometer;
mod lighthouse;
mod models;
mod sweep;
mod tilt;
mod transmitter;

pub use accelerometer::{Accelerometer, AccelerometerReading};
pub use error::SensorError;
pub use inclinometer::{Inclinometer, TiltReading, TiltSensor, UpVector};
pub use lighthouse::{FieldOfView, LighthouseV2, SweepCalibration, SWEEP_PLANE_TILTS};
pub use models::{TiltSensorKind, TiltSensorReading, TransmitterModel};
pub use sweep::{MultiFanTransmitter, SweepModel, SweepPlane};
pub use tilt::{ReadingFault, SensorReading, TiltSensorModel, MAX_READING_AXES};
pub use transmitter::{FanPlane, FanTransmitter, RotaryLaserTransmitter, ScanTiming};

/// One arc-second in radians (`π / 648000`). Reports use arc-seconds; code and files use
/// radians.
pub const ARCSEC: f64 = std::f64::consts::PI / 648_000.0;
