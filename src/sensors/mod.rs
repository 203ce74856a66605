//! Sensor models behind traits: tilt sensors ([`TiltSensor`], the two-axis
//! [`Inclinometer`]) and rotary-laser transmitters ([`RotaryLaserTransmitter`], the
//! [`FanTransmitter`] with its [`FanPlane`]s and [`ScanTiming`]).
//!
//! A new sensor model is a new type implementing the trait; nothing here needs editing.

mod error;
mod inclinometer;
mod transmitter;

pub use error::SensorError;
pub use inclinometer::{Inclinometer, TiltReading, TiltSensor, UpVector};
pub use transmitter::{FanPlane, FanTransmitter, RotaryLaserTransmitter, ScanTiming};

/// One arc-second in radians (`π / 648000`). Reports use arc-seconds; code and files use
/// radians.
pub const ARCSEC: f64 = std::f64::consts::PI / 648_000.0;
