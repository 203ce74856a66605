//! The measured data of a calibration: targets, postures, readings and noise — the core
//! form of the dataset of INTERFACE.md (the file format itself lives in [`crate::io`]).

use crate::frames::{Point, H};
use crate::sensors::{FanTransmitter, TiltReading, ARCSEC};
use serde::{Deserialize, Serialize};

/// A target point of known position in H.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// Its name ("P01").
    pub id: String,
    /// Its position in H, metres.
    pub position: Point<H>,
}

/// The scan angles one receiver, on one target, recorded in one posture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Index of the target in the dataset's target list.
    pub target: usize,
    /// The scan angle of each fan, radians in [0, 2π); `None` where that fan was not
    /// seen.
    pub angles: [Option<f64>; 2],
}

/// One posture of the transmitter: the scan angles of the targets and the inclinometer
/// reading taken there.
#[derive(Debug, Clone, PartialEq)]
pub struct Posture {
    /// The targets seen.
    pub observations: Vec<Observation>,
    /// The inclinometer reading.
    pub inclinometer: TiltReading,
}

/// 1σ noise of every measured quantity (radians, metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    /// One scan angle. Default 2.6″/3 ≈ 0.87″ (the paper's 2.6″ is a 3σ figure).
    pub scan_angle: f64,
    /// Each inclinometer axis. Default 2″ (paper section 5).
    pub inclinometer: f64,
    /// Each axis of the mechanical-adjustment reading (level and inclinometer
    /// combined). Default 2″ (paper section 5).
    pub mechanical_adjustment: f64,
    /// Each coordinate of a target's position in H. Default 25 µm: the MODEL.md
    /// tracker's transverse σ, (15 µm + 6 µm/m · D)/2, at D ≈ 5 m.
    pub target: f64,
    /// The tilt of H itself about each horizontal axis (rad, 1σ): the levelled plane's
    /// error, common to every posture (MODEL.md, "Horizontal reference frame";
    /// INTERFACE.md `noise.horizontal_frame`). Default 0: not declared — a dataset
    /// that leaves it out gets a σ of R_TI optimistic by that much in roll and pitch.
    pub horizontal_frame: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        Self {
            scan_angle: 2.6 / 3.0 * ARCSEC,
            inclinometer: 2.0 * ARCSEC,
            mechanical_adjustment: 2.0 * ARCSEC,
            target: 25e-6,
            horizontal_frame: 0.0,
        }
    }
}

/// A whole calibration dataset: the transmitter model, the targets in H, the postures,
/// the optional mechanical-adjustment reading and the noise model (INTERFACE.md).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationDataset {
    /// The transmitter's fan planes (and default timing).
    pub transmitter: FanTransmitter,
    /// Targets, with unique ids.
    pub targets: Vec<Target>,
    /// Postures in the order measured.
    pub postures: Vec<Posture>,
    /// The reading taken with the spin axis made plumb (paper section 3.2, eq. 5).
    pub mechanical_adjustment: Option<TiltReading>,
    /// The noise model.
    pub noise: NoiseModel,
}

impl CalibrationDataset {
    /// Index of the target named `id`.
    pub fn target_index(&self, id: &str) -> Option<usize> {
        self.targets.iter().position(|t| t.id == id)
    }
}
