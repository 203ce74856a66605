//! Online compensation of a transmitter's orientation from its inclinometer (paper
//! section 2 and section 4, eq. 14–15; [`doc::model`, "Compensation"](crate::doc::model#compensation)), or from any tilt
//! sensor: the [`Compensator`], [`Monitor`] and [`Network`] are generic over
//! [`TiltSensorModel`](crate::sensors::TiltSensorModel) with the
//! [`Inclinometer`](crate::sensors::Inclinometer) as the default type parameter
//! ([`Compensator::with_sensor`]; the [`Accelerometer`](crate::sensors::Accelerometer)
//! runs through the same code, monomorphised). Eq. 14–15 take the sensor's attitude
//! family, the monitor its checks and the covariance of its up vector.
//!
//! At network calibration a transmitter's orientation `R_HT,old` is measured (space
//! resection) together with its inclinometer reading `(α, β)_old`. Later the stand
//! settles or is bumped; the inclinometer sees the new tilt and the [`Compensator`]
//! gives (eq. 15, [`doc::model`](crate::doc::model#compensation)'s form)
//!
//! ```text
//! R_HT,new = R_TIᵀ · ΔR_I · R_TI · R_HT,old ,   ΔR_I = R_HI,new(ψ) · R_HI,old(ψ)ᵀ
//! ```
//!
//! Exact in the tilt, `u_T,new = R_HT,new e_z = R_TIᵀ u_I,new`; the heading is not
//! observed (paper section 6) and is fixed by a [`HeadingGauge`] that every result
//! names ([`HeadingStatus`]). Compare tilts (`u_T`), not the ZYX roll/pitch of `R_HT`,
//! which mix in heading.
//!
//! The [`Monitor`] classifies each timestamped reading (paper section 2) as
//! [`Status::Stable`] (below a noise threshold with a stated false-alarm rate),
//! [`Status::Compensated`], [`Status::Recalibrate`] (beyond the tilt the calibration's
//! uncertainty allows) or [`Status::Fault`] (a reading or time that cannot be used,
//! which never corrupts the state), after a [`Filter`] that a spike does not drag. A
//! glitch of the clock (a time out of order, or a jump far ahead and back) costs one
//! fault, then the monitor resynchronises (the rule is in [`Monitor`]'s doc);
//! [`crate::io::compensate_stream`] runs a monitor over a CSV stream. A
//! [`Network`] holds one monitor per transmitter. [`StoredCalibration`] and
//! [`ReferenceState`] save to and load from versioned JSON, written and read in one
//! place, [`crate::io`] (with the plain reference file of `wmps compensate`).
//!
//! ```
//! use wmps::compensation::*;
//! use wmps::frames::{Rotation, H, T, I};
//! use wmps::sensors::{Inclinometer, TiltSensorModel, ARCSEC};
//! let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.001, 0.002, 0.5);
//! let r_ht: Rotation<H, T> = Rotation::from_euler_zyx(0.004, -0.002, 2.0);
//! let inc = Inclinometer::default();
//! let reference = ReferenceState { rotation: r_ht, reading: inc.predict(&(r_ti * r_ht))?, translation: None };
//! let mut monitor = Monitor::new(
//!     Compensator::new(r_ti, None, reference, CompensatorOptions::default())?,
//!     MonitorSettings::default(),
//! )?;
//! let moved = r_ht * Rotation::<H, H>::ry(100.0 * ARCSEC);
//! let u = monitor.update(0.0, &inc.predict(&(r_ti * moved))?);
//! assert_eq!(u.status, Status::Compensated);
//! let up = u.rotation.unwrap().z_image();
//! assert!((up - moved.z_image()).norm() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod compensator;
mod error;
mod filter;
mod monitor;
mod network;

/// The versioned persistence files are written and read in one place, [`crate::io`].
pub use crate::io::{StoredCalibration, PERSIST_VERSION};
pub use compensator::{
    Compensation, Compensator, CompensatorOptions, HeadingGauge, HeadingStatus, ReferenceState,
    TiltUncertainty,
};
pub use error::{CompensationError, PersistError};
pub use filter::{
    Filter, FilterError, ParseFilterError, DEFAULT_MEDIAN_WINDOW, DEFAULT_TIME_CONSTANT,
    MAX_MEDIAN_WINDOW,
};
pub use monitor::{
    Fault, Monitor, MonitorSettings, Status, ThresholdBasis, Thresholds, Update,
    DEFAULT_FALSE_ALARM_RATE, DEFAULT_MAX_GAP, DEFAULT_MAX_LIMIT,
};
pub use network::Network;
