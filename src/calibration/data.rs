//! The measured data of a calibration: targets, postures, readings and noise — the core
//! form of the dataset of [`doc::formats`](crate::doc::formats#calibration-dataset) (the file format itself lives in [`crate::io`]).
//!
//! The dataset is generic over the transmitter model `M`, the tilt sensor `S` and the
//! form `A` of one observation's scan angles, with the defaults of the original format
//! (a [`FanTransmitter`] of two fans, an [`Inclinometer`], `[Option<f64>; 2]`), so
//! `CalibrationDataset` alone is today's type. A dataset of any model
//! ([`crate::io::read_any_dataset`]) is a
//! `CalibrationDataset<TransmitterModel, TiltSensorKind, FanAngles>`
//! ([`AnyDataset`]).

use crate::frames::{Point, H};
use crate::sensors::{
    FanTransmitter, Inclinometer, TiltReading, TiltSensorKind, TiltSensorModel, TransmitterModel,
    ARCSEC,
};
use serde::{Deserialize, Serialize};

/// A target point of known position in H.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// Its name ("P01").
    pub id: String,
    /// Its position in H, metres.
    pub position: Point<H>,
}

/// The scan angles of any number of fans, in fan order: the observation angles of a
/// dataset of any model ([`AnyDataset`]).
pub type FanAngles = Vec<Option<f64>>;

/// The scan angles of one observation, one per fan (`None` where that fan was not
/// seen): `[Option<f64>; N]` for a fixed number of fans, [`FanAngles`] for any.
pub trait ObservationAngles:
    AsRef<[Option<f64>]> + AsMut<[Option<f64>]> + Clone + std::fmt::Debug + PartialEq + Send + Sync
{
    /// `fans` angles, all `None`; `None` when this form cannot hold `fans` angles.
    fn unseen(fans: usize) -> Option<Self>;
}

impl<const N: usize> ObservationAngles for [Option<f64>; N] {
    fn unseen(fans: usize) -> Option<Self> {
        (fans == N).then_some([None; N])
    }
}

impl ObservationAngles for Vec<Option<f64>> {
    fn unseen(fans: usize) -> Option<Self> {
        Some(vec![None; fans])
    }
}

/// The scan angles one receiver, on one target, recorded in one posture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation<A = [Option<f64>; 2]> {
    /// Index of the target in the dataset's target list.
    pub target: usize,
    /// The scan angle of each fan, radians in [0, 2π); `None` where that fan was not
    /// seen.
    pub angles: A,
}

/// One posture of the transmitter: the scan angles of the targets and the tilt-sensor
/// reading taken there.
#[derive(Debug, Clone, PartialEq)]
pub struct Posture<R = TiltReading, A = [Option<f64>; 2]> {
    /// The targets seen.
    pub observations: Vec<Observation<A>>,
    /// The tilt-sensor reading (named after the default sensor, the inclinometer; an
    /// [`AccelerometerReading`](crate::sensors::AccelerometerReading) for an
    /// accelerometer).
    pub inclinometer: R,
}

/// 1σ noise of every measured quantity (radians, metres).
///
/// The σ of a tilt sensor other than the inclinometer is the sensor's own
/// ([`CalibrationDataset::tilt_sensor`], e.g. `Accelerometer::sigma`, from the file's
/// `noise.accelerometer`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    /// One scan angle. Default 2.6″/3 ≈ 0.87″ (the paper's 2.6″ is a 3σ figure).
    pub scan_angle: f64,
    /// Each inclinometer axis. Default 2″ (paper section 5).
    pub inclinometer: f64,
    /// Each axis of the mechanical-adjustment reading (level and tilt sensor
    /// combined), in the sensor's reading unit (rad for the inclinometer, g for the
    /// accelerometer). Default 2″ (paper section 5).
    pub mechanical_adjustment: f64,
    /// Each coordinate of a target's position in H. Default 25 µm: the [`doc::model`](crate::doc::model#rotation-between-transmitter-and-inclinometer)
    /// tracker's transverse σ, (15 µm + 6 µm/m · D)/2, at D ≈ 5 m.
    pub target: f64,
    /// The tilt of H itself about each horizontal axis (rad, 1σ): the levelled plane's
    /// error, common to every posture ([`doc::model`, "Horizontal reference frame"](crate::doc::model#horizontal-reference-frame);
    /// [`doc::formats`](crate::doc::formats#calibration-dataset) `noise.horizontal_frame`). Default 0: not declared — a dataset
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

/// A whole calibration dataset: the transmitter model, the tilt sensor, the targets in
/// H, the postures, the optional mechanical-adjustment reading and the noise model
/// ([`doc::formats`](crate::doc::formats#calibration-dataset)).
///
/// `M` is the transmitter model, `S` the tilt sensor and `A` the form of one
/// observation's angles (see the [module documentation](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationDataset<
    M = FanTransmitter,
    S: TiltSensorModel = Inclinometer,
    A = [Option<f64>; 2],
> {
    /// The transmitter model (for the default, its fan planes and default timing).
    pub transmitter: M,
    /// The tilt sensor model (its range; for the accelerometer also its σ per axis).
    pub tilt_sensor: S,
    /// Targets, with unique ids.
    pub targets: Vec<Target>,
    /// Postures in the order measured.
    pub postures: Vec<Posture<S::Reading, A>>,
    /// The reading taken with the spin axis made plumb (paper section 3.2, eq. 5).
    pub mechanical_adjustment: Option<S::Reading>,
    /// The noise model.
    pub noise: NoiseModel,
}

/// A dataset of any model the files name ([`doc::formats`, "Other models"](crate::doc::formats#other-models)): what
/// [`crate::io::read_any_dataset`] returns.
pub type AnyDataset = CalibrationDataset<TransmitterModel, TiltSensorKind, FanAngles>;

impl<M, S: TiltSensorModel, A> CalibrationDataset<M, S, A> {
    /// Index of the target named `id`.
    pub fn target_index(&self, id: &str) -> Option<usize> {
        self.targets.iter().position(|t| t.id == id)
    }
}

impl<M, S: TiltSensorModel, A: ObservationAngles> CalibrationDataset<M, S, A> {
    /// The same dataset with every observation's angles as a [`FanAngles`] list.
    pub fn with_fan_angles(self) -> CalibrationDataset<M, S, FanAngles> {
        CalibrationDataset {
            transmitter: self.transmitter,
            tilt_sensor: self.tilt_sensor,
            targets: self.targets,
            postures: self
                .postures
                .into_iter()
                .map(|p| Posture {
                    observations: p
                        .observations
                        .into_iter()
                        .map(|o| Observation {
                            target: o.target,
                            angles: o.angles.as_ref().to_vec(),
                        })
                        .collect(),
                    inclinometer: p.inclinometer,
                })
                .collect(),
            mechanical_adjustment: self.mechanical_adjustment,
            noise: self.noise,
        }
    }
}

impl<M, S, A> CalibrationDataset<M, S, A>
where
    M: Into<TransmitterModel>,
    S: TiltSensorModel + Into<TiltSensorKind>,
    S::Reading: Into<crate::sensors::TiltSensorReading>,
    A: ObservationAngles,
{
    /// The same dataset as an [`AnyDataset`]: the models in their dispatch enums, the
    /// angles as [`FanAngles`] — what [`crate::io::read_any_dataset`] gives for the
    /// file [`crate::io::write_any_dataset`] writes of it.
    pub fn into_any(self) -> AnyDataset {
        let d = self.with_fan_angles();
        CalibrationDataset {
            transmitter: d.transmitter.into(),
            tilt_sensor: d.tilt_sensor.into(),
            targets: d.targets,
            postures: d
                .postures
                .into_iter()
                .map(|p| Posture {
                    observations: p.observations,
                    inclinometer: p.inclinometer.into(),
                })
                .collect(),
            mechanical_adjustment: d.mechanical_adjustment.map(Into::into),
            noise: d.noise,
        }
    }
}
