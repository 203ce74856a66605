//! The geometry of a network of rotary-laser transmitters: space resection of a
//! transmitter from known targets ([`resection`]) and positioning of a receiver from
//! transmitters of known pose ([`positioning`]) — used by calibration, compensation and
//! the network work to come (issue 10, "Rooms").
//!
//! Both reach a transmitter only through the sweep model
//! [`SweepModel`](crate::sensors::SweepModel): the scan angle, its gradient and, where
//! the model has one, its local plane for the linear start. They are generic over the
//! model and monomorphised; a model whose every sweep is a flat fan says so
//! ([`SweepModel::flat_fans`](crate::sensors::SweepModel::flat_fans)) and gets the fast
//! flat-fan kernel (one `atan2` per scan angle and no other transcendental function).
//!
//! The old paths `wmps::calibration::resection` and `wmps::positioning` re-export these
//! modules.

pub(crate) mod kernel;
pub mod positioning;
pub mod resection;

pub use kernel::{FanAngles, MultiFanObservation, MAX_FANS};
pub use positioning::{locate, PositionReport, PositioningError, PositioningOptions, Sighting};
pub use resection::{resect, ResectionError, ResectionOptions, ResectionReport};
