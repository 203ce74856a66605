//! The calibration dataset of [`doc::formats`](crate::doc::formats#calibration-dataset), with serde types of its own converted at the
//! boundary to and from [`CalibrationDataset`]: the original format (two flat fans, an
//! inclinometer; [`read_dataset`]) and every model a file may name ("Other models":
//! any number of flat fans, the Lighthouse v2 station, the accelerometer;
//! [`read_any_dataset`]).

use super::{parse_value, IoError};
use crate::calibration::{
    AnyDataset, CalibrationDataset, NoiseModel, Observation, ObservationAngles, Posture, Target,
};
use crate::frames::Point;
use crate::sensors::{
    Accelerometer, AccelerometerReading, FanPlane, FanTransmitter, Inclinometer, LighthouseV2,
    MultiFanTransmitter, SensorError, SweepCalibration, TiltReading, TiltSensorKind,
    TiltSensorModel, TiltSensorReading, TransmitterModel,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::HashMap;
use std::f64::consts::TAU;

#[derive(Debug, Serialize, Deserialize)]
struct DatasetFile {
    transmitter: TransmitterFile,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tilt_sensor: Option<TiltSensorFile>,
    targets: Vec<TargetFile>,
    postures: Vec<PostureFile>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mechanical_adjustment: Option<Vec<f64>>,
    #[serde(default)]
    noise: Option<NoiseFile>,
}

#[derive(Debug, Serialize, Deserialize)]
/// The `"transmitter"` object (private to io: `dataset` is a private module).
pub struct TransmitterFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    planes: Option<Vec<PlaneFile>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sweeps: Option<Vec<SweepFile>>,
}

#[derive(Debug, Serialize, Deserialize)]
struct PlaneFile {
    normal: [f64; 3],
    offset: f64,
    fan: [f64; 3],
}

#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(default)]
struct SweepFile {
    tilt: f64,
    phase: f64,
    gibphase: f64,
    gibmag: f64,
    curve: f64,
    ogeephase: f64,
    ogeemag: f64,
}

#[derive(Debug, Serialize, Deserialize)]
/// The `"tilt_sensor"` object (private to io).
pub struct TiltSensorFile {
    model: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct TargetFile {
    id: String,
    position: [f64; 3],
}

#[derive(Debug, Serialize, Deserialize)]
struct PostureFile {
    observations: Vec<ObservationFile>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    inclinometer: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    accelerometer: Option<[f64; 3]>,
}

#[derive(Debug, Serialize, Deserialize)]
struct ObservationFile {
    target: String,
    angles: Vec<Option<f64>>,
}

#[derive(Debug, Default, Serialize, Deserialize)]
struct NoiseFile {
    #[serde(default)]
    scan_angle: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    inclinometer: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    accelerometer: Option<f64>,
    #[serde(default)]
    mechanical_adjustment: Option<f64>,
    #[serde(default)]
    target: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    horizontal_frame: Option<f64>,
}

/// Reads a calibration dataset of the original format
/// ([`doc::formats`, "Calibration dataset"](crate::doc::formats#calibration-dataset)) from JSON text: two flat fans (`"model": "fan-plane"` or no model) and an
/// inclinometer (no `"tilt_sensor"`, or `"inclinometer"`). A file naming another model
/// is refused in one line naming it; [`read_any_dataset`] reads every model.
///
/// Checks, each refused with one [`IoError`] naming the item (1-based indices) and the
/// reason: JSON syntax (line and column), keys repeated within an object, missing keys
/// and wrong types, exactly two transmitter planes each valid by
/// [`FanPlane::new_indexed`] (unit normal within 1e-9, normalised; fan unit, horizontal
/// and in the plane within 1e-9), unique non-empty target ids, finite positions, every
/// observation naming a known target at most once per posture with one angle per fan,
/// scan angles in `[0, 2π)` or `null` for a missed fan, and every inclinometer reading
/// (postures and mechanical adjustment) valid for [`Inclinometer::default`] (finite,
/// within ±10°, `sin²α + sin²β < 1`).
///
/// Keys not in the format are ignored. `noise` is optional, and so is each of its keys:
/// what is absent takes the value of [`NoiseModel::default`]; a present σ must be finite
/// and non-negative.
///
/// The transmitter gets the default [`ScanTiming`](crate::sensors::ScanTiming) and σ of
/// [`FanTransmitter::new`]: the format holds the scan-angle σ in `noise.scan_angle`.
/// The tilt sensor is [`Inclinometer::default`].
///
/// ```
/// let text = r#"{ "transmitter": { "planes": [
///   { "normal": [0, -0.8660254037844387, -0.5], "offset": 0.003, "fan": [1, 0, 0] },
///   { "normal": [0.8660254037844387, 0, 0.5], "offset": -0.002, "fan": [0, 1, 0] } ] },
///   "targets": [ { "id": "P01", "position": [3, 1, 0.5] } ],
///   "postures": [ { "observations": [ { "target": "P01", "angles": [1.0, null] } ],
///                   "inclinometer": [1e-4, -2e-4] } ] }"#;
/// let d = wmps::io::read_dataset(text)?;
/// assert_eq!(d.postures[0].observations[0].angles, [Some(1.0), None]);
/// let bad = text.replace("\"target\": \"P01\"", "\"target\": \"P11\"");
/// let e = wmps::io::read_dataset(&bad).unwrap_err();
/// assert_eq!(e.to_string(), "posture 1, observation 1: unknown target \"P11\"");
/// # Ok::<(), wmps::io::IoError>(())
/// ```
///
/// # Errors
/// [`IoError::Syntax`] for text that is not JSON; [`IoError::OtherModel`] for a file
/// of another model (a Lighthouse station, other than two planes, an accelerometer);
/// [`IoError::Invalid`] for the rest.
pub fn read_dataset(text: &str) -> Result<CalibrationDataset, IoError> {
    let file = parse_file(text)?;
    narrow(to_core(file, Reader::Original)?)
}

/// Reads a calibration dataset of any model ([`doc::formats`, "Other models"](crate::doc::formats#other-models)) from JSON
/// text:
///
/// * `"transmitter"`: `"model": "fan-plane"` (or no model) with any number (≥ 1) of
///   `"planes"`, checked as by [`read_dataset`], giving
///   [`TransmitterModel::FanPlane`]; or `"model": "lighthouse-v2"` with two
///   `"sweeps"` (keys `tilt`, `phase`, `gibphase`, `gibmag`, `curve`, `ogeephase`,
///   `ogeemag`, each optional, default 0; checked by [`LighthouseV2::from_sweeps`],
///   which refuses a non-zero `curve` or `ogeemag`), giving
///   [`TransmitterModel::LighthouseV2`];
/// * `"tilt_sensor"`: absent or `{"model": "inclinometer"}` — postures and
///   `mechanical_adjustment` carry `"inclinometer": [alpha, beta]` (rad), σ
///   `noise.inclinometer`; or `{"model": "accelerometer"}` — they carry
///   `"accelerometer": [ax, ay, az]` (g), each reading checked by
///   [`Accelerometer`]'s `validate` (finite, not saturated, magnitude within 5 % of
///   1 g), σ per axis `noise.accelerometer` (g, positive; default 1e-4 g), and
///   `noise.mechanical_adjustment` in g (default: the accelerometer's σ);
/// * every observation has one angle per fan (`null` for a missed fan).
///
/// Every other check is that of [`read_dataset`]; errors name the item (posture k,
/// target id, key) and the reason.
///
/// ```
/// let text = r#"{ "transmitter": { "model": "lighthouse-v2",
///                                  "sweeps": [ { "phase": 0.001 }, { "tilt": 0.002 } ] },
///   "tilt_sensor": { "model": "accelerometer" },
///   "targets": [ { "id": "P01", "position": [3, 1, 0.5] } ],
///   "postures": [ { "observations": [ { "target": "P01", "angles": [1.0, null] } ],
///                   "accelerometer": [0.001, -0.002, 1.0] } ],
///   "noise": { "accelerometer": 2e-4 } }"#;
/// let d = wmps::io::read_any_dataset(text)?;
/// assert_eq!(d.transmitter.name(), "lighthouse-v2");
/// assert_eq!(d.postures[0].observations[0].angles, vec![Some(1.0), None]);
/// // The original reader names the model it does not take.
/// let e = wmps::io::read_dataset(text).unwrap_err().to_string();
/// assert!(e.starts_with("transmitter: model \"lighthouse-v2\""), "{e}");
/// # Ok::<(), wmps::io::IoError>(())
/// ```
///
/// # Errors
/// [`IoError::Syntax`] for text that is not JSON, [`IoError::Invalid`] for the rest.
pub fn read_any_dataset(text: &str) -> Result<AnyDataset, IoError> {
    to_core(parse_file(text)?, Reader::Any)
}

/// [`read_dataset`] from a file.
///
/// # Errors
/// [`IoError::File`] when the file cannot be read; otherwise as [`read_dataset`].
pub fn read_dataset_file(path: &std::path::Path) -> Result<CalibrationDataset, IoError> {
    read_dataset(&super::read_text(path)?)
}

/// [`read_any_dataset`] from a file.
///
/// # Errors
/// [`IoError::File`] when the file cannot be read; otherwise as [`read_any_dataset`].
pub fn read_any_dataset_file(path: &std::path::Path) -> Result<AnyDataset, IoError> {
    read_any_dataset(&super::read_text(path)?)
}

fn parse_file(text: &str) -> Result<DatasetFile, IoError> {
    let value = parse_value("dataset", text)?;
    match DatasetFile::deserialize(&value) {
        Ok(f) => Ok(f),
        Err(e) => Err(locate(&value, &e)),
    }
}

/// A transmitter model the dataset writer knows (sealed): what it writes under
/// `"transmitter"`.
pub trait DatasetTransmitter: private::Sealed {
    /// The fan count the observations must have.
    #[doc(hidden)]
    fn file_fans(&self) -> usize;
}

/// A tilt sensor the dataset writer knows (sealed): what it writes under
/// `"tilt_sensor"`, in the postures and in `noise`.
pub trait DatasetTiltSensor: TiltSensorModel + private::SealedSensor {}

mod private {
    use super::*;

    pub trait Sealed {
        fn file(&self) -> TransmitterFile;
    }

    pub trait SealedSensor: TiltSensorModel {
        /// `Some` for a model other than the default inclinometer.
        fn file(&self) -> Option<TiltSensorFile>;
        /// (inclinometer, accelerometer) arrays of a reading.
        fn arrays(r: &Self::Reading) -> (Option<[f64; 2]>, Option<[f64; 3]>);
        /// (noise.inclinometer, noise.accelerometer) given the noise model's.
        fn noise(&self, inclinometer: f64) -> (Option<f64>, Option<f64>);
    }

    pub(super) fn plane_files(fans: &[FanPlane]) -> TransmitterFile {
        let arr3 = |v: &Vector3<f64>| [v.x, v.y, v.z];
        TransmitterFile {
            model: None,
            planes: Some(
                fans.iter()
                    .map(|p| PlaneFile {
                        normal: arr3(p.normal()),
                        offset: p.offset(),
                        fan: arr3(p.fan()),
                    })
                    .collect(),
            ),
            sweeps: None,
        }
    }

    impl Sealed for FanTransmitter {
        fn file(&self) -> TransmitterFile {
            plane_files(self.fan_planes())
        }
    }
    impl Sealed for MultiFanTransmitter {
        fn file(&self) -> TransmitterFile {
            plane_files(self.fan_planes())
        }
    }
    impl Sealed for LighthouseV2 {
        fn file(&self) -> TransmitterFile {
            TransmitterFile {
                model: Some("lighthouse-v2".into()),
                planes: None,
                sweeps: Some(
                    self.sweeps()
                        .iter()
                        .map(|s| SweepFile {
                            tilt: s.tilt,
                            phase: s.phase,
                            gibphase: s.gibphase,
                            gibmag: s.gibmag,
                            curve: s.curve,
                            ogeephase: s.ogeephase,
                            ogeemag: s.ogeemag,
                        })
                        .collect(),
                ),
            }
        }
    }
    impl Sealed for TransmitterModel {
        fn file(&self) -> TransmitterFile {
            match self {
                TransmitterModel::FanPlane(t) => t.file(),
                TransmitterModel::LighthouseV2(t) => t.file(),
            }
        }
    }

    impl SealedSensor for Inclinometer {
        fn file(&self) -> Option<TiltSensorFile> {
            None
        }
        fn arrays(r: &TiltReading) -> (Option<[f64; 2]>, Option<[f64; 3]>) {
            (Some([r.alpha, r.beta]), None)
        }
        fn noise(&self, inclinometer: f64) -> (Option<f64>, Option<f64>) {
            (Some(inclinometer), None)
        }
    }
    impl SealedSensor for Accelerometer {
        fn file(&self) -> Option<TiltSensorFile> {
            Some(TiltSensorFile {
                model: "accelerometer".into(),
            })
        }
        fn arrays(r: &AccelerometerReading) -> (Option<[f64; 2]>, Option<[f64; 3]>) {
            (None, Some([r.ax, r.ay, r.az]))
        }
        fn noise(&self, _inclinometer: f64) -> (Option<f64>, Option<f64>) {
            // One σ per axis in the format: the largest (conservative) of the three.
            (None, Some(self.sigma.iter().copied().fold(0.0, f64::max)))
        }
    }
    impl SealedSensor for TiltSensorKind {
        fn file(&self) -> Option<TiltSensorFile> {
            match self {
                TiltSensorKind::Inclinometer(s) => s.file(),
                TiltSensorKind::Accelerometer(s) => s.file(),
            }
        }
        fn arrays(r: &TiltSensorReading) -> (Option<[f64; 2]>, Option<[f64; 3]>) {
            match r {
                TiltSensorReading::Inclinometer(r) => Inclinometer::arrays(r),
                TiltSensorReading::Accelerometer(r) => Accelerometer::arrays(r),
            }
        }
        fn noise(&self, inclinometer: f64) -> (Option<f64>, Option<f64>) {
            match self {
                TiltSensorKind::Inclinometer(s) => s.noise(inclinometer),
                TiltSensorKind::Accelerometer(s) => s.noise(inclinometer),
            }
        }
    }
}

impl DatasetTransmitter for FanTransmitter {
    fn file_fans(&self) -> usize {
        2
    }
}
impl DatasetTransmitter for MultiFanTransmitter {
    fn file_fans(&self) -> usize {
        self.fan_planes().len()
    }
}
impl DatasetTransmitter for LighthouseV2 {
    fn file_fans(&self) -> usize {
        2
    }
}
impl DatasetTransmitter for TransmitterModel {
    fn file_fans(&self) -> usize {
        crate::sensors::SweepModel::fan_count(self)
    }
}
impl DatasetTiltSensor for Inclinometer {}
impl DatasetTiltSensor for Accelerometer {}
impl DatasetTiltSensor for TiltSensorKind {}

/// Writes a dataset as JSON ([`doc::formats`](crate::doc::formats#calibration-dataset)), pretty-printed. Numbers are written in the
/// shortest form that reads back to the same `f64`, so
/// `read_dataset(&write_dataset(&d)) == d` for every dataset the reader produced
/// (timing and σ of the transmitter aside, which the format does not hold).
///
/// The reader stores each plane normal and fan direction as the vector (within a few
/// ulps of the file's, normalised) whose computed norm is exactly 1, a fixed point of
/// [`FanPlane`]'s normalisation. A dataset built in code whose unit vectors are not such
/// fixed points reads back with those vectors changed in the last bits (≤ 1e-15).
///
/// An observation whose target index lies beyond the target list is written with the
/// id `"#k"` (k its 0-based index), which the reader refuses.
pub fn write_dataset(dataset: &CalibrationDataset) -> String {
    write_any_dataset(dataset)
}

/// Writes a dataset of any model the format knows ([`doc::formats`, "Other models"](crate::doc::formats#other-models)): as
/// [`write_dataset`], with `"model"` keys only for a model other than the default
/// (`"lighthouse-v2"`, `"tilt_sensor": {"model": "accelerometer"}`), so a dataset of
/// the default models is written exactly as by [`write_dataset`]. An accelerometer's σ
/// is written as one `noise.accelerometer`, the largest of its three axes.
/// [`read_any_dataset`] reads it back.
pub fn write_any_dataset<M, S, A>(dataset: &CalibrationDataset<M, S, A>) -> String
where
    M: DatasetTransmitter,
    S: DatasetTiltSensor,
    A: ObservationAngles,
{
    let file = from_core(dataset);
    serde_json::to_string_pretty(&file).unwrap_or_default()
}

/// [`write_dataset`] to a file.
///
/// # Errors
/// [`IoError::File`] when the file cannot be written.
pub fn write_dataset_file(
    dataset: &CalibrationDataset,
    path: &std::path::Path,
) -> Result<(), IoError> {
    super::write_text(path, &write_dataset(dataset))
}

/// [`write_any_dataset`] to a file.
///
/// # Errors
/// [`IoError::File`] when the file cannot be written.
pub fn write_any_dataset_file<M, S, A>(
    dataset: &CalibrationDataset<M, S, A>,
    path: &std::path::Path,
) -> Result<(), IoError>
where
    M: DatasetTransmitter,
    S: DatasetTiltSensor,
    A: ObservationAngles,
{
    super::write_text(path, &write_any_dataset(dataset))
}

fn from_core<M, S, A>(d: &CalibrationDataset<M, S, A>) -> DatasetFile
where
    M: DatasetTransmitter,
    S: DatasetTiltSensor,
    A: ObservationAngles,
{
    use private::{Sealed, SealedSensor};
    let arr3 = |v: &Vector3<f64>| [v.x, v.y, v.z];
    let targets = d
        .targets
        .iter()
        .map(|t| TargetFile {
            id: t.id.clone(),
            position: arr3(t.position.coords()),
        })
        .collect();
    let postures = d
        .postures
        .iter()
        .map(|p| {
            let (inclinometer, accelerometer) = S::arrays(&p.inclinometer);
            PostureFile {
                observations: p
                    .observations
                    .iter()
                    .map(|o| ObservationFile {
                        target: d
                            .targets
                            .get(o.target)
                            .map(|t| t.id.clone())
                            .unwrap_or_else(|| format!("#{}", o.target)),
                        angles: o.angles.as_ref().to_vec(),
                    })
                    .collect(),
                inclinometer,
                accelerometer,
            }
        })
        .collect();
    let mechanical_adjustment = d.mechanical_adjustment.map(|r| match S::arrays(&r) {
        (Some(a), _) => a.to_vec(),
        (None, Some(a)) => a.to_vec(),
        (None, None) => Vec::new(),
    });
    let (inclinometer, accelerometer) = d.tilt_sensor.noise(d.noise.inclinometer);
    DatasetFile {
        transmitter: Sealed::file(&d.transmitter),
        tilt_sensor: SealedSensor::file(&d.tilt_sensor),
        targets,
        postures,
        mechanical_adjustment,
        noise: Some(NoiseFile {
            scan_angle: Some(d.noise.scan_angle),
            inclinometer,
            accelerometer,
            mechanical_adjustment: Some(d.noise.mechanical_adjustment),
            target: Some(d.noise.target),
            horizontal_frame: (d.noise.horizontal_frame > 0.0).then_some(d.noise.horizontal_frame),
        }),
    }
}

/// Within 1e-9 of unit length: the nearest vector (a few ulps away at most) whose
/// computed norm is exactly 1.0, so that [`FanPlane::new_indexed`]'s normalisation
/// leaves it unchanged and a written dataset reads back bit for bit. Other vectors are
/// returned as given (the plane then refuses them, naming their length).
fn unit_fixed_point(v: Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n.is_nan() || (n - 1.0).abs() > 1e-9 {
        return v;
    }
    let mut w = v;
    for _ in 0..4 {
        let n = w.norm();
        if n == 1.0 {
            return w;
        }
        w /= n;
    }
    // Nudge the components, largest first, by a few ulps of magnitude.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| w[b].abs().total_cmp(&w[a].abs()));
    for k in 1..=8u64 {
        for &i in &order {
            if w[i] == 0.0 {
                continue;
            }
            for bits in [
                w[i].to_bits().wrapping_add(k),
                w[i].to_bits().wrapping_sub(k),
            ] {
                let mut t = w;
                t[i] = f64::from_bits(bits);
                if t.norm() == 1.0 {
                    return t;
                }
            }
        }
    }
    w
}

/// Which reader: the original format only, or every model.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Reader {
    Original,
    Any,
}

fn reading_error(item: &str, e: SensorError) -> IoError {
    IoError::invalid(item, e.to_string())
}

/// The transmitter of the file (any model: [`other_models`] has refused, for the
/// original reader, what it does not take).
pub(super) fn transmitter(t: &TransmitterFile) -> Result<TransmitterModel, IoError> {
    let model = t.model.as_deref().unwrap_or("fan-plane");
    match model {
        "fan-plane" => {}
        "lighthouse-v2" => {
            let Some(sweeps) = &t.sweeps else {
                return Err(IoError::invalid(
                    "transmitter",
                    "missing key \"sweeps\" (model \"lighthouse-v2\")",
                ));
            };
            let cal: Vec<SweepCalibration> = sweeps
                .iter()
                .map(|s| SweepCalibration {
                    curve: s.curve,
                    ogeephase: s.ogeephase,
                    ogeemag: s.ogeemag,
                    ..SweepCalibration::new(s.tilt, s.phase, s.gibphase, s.gibmag)
                })
                .collect();
            return LighthouseV2::from_sweeps(&cal)
                .map(TransmitterModel::LighthouseV2)
                .map_err(|e| IoError::invalid("transmitter", e.to_string()));
        }
        other => {
            return Err(IoError::invalid(
                "transmitter",
                format!("unknown model \"{other}\" (known: \"fan-plane\", \"lighthouse-v2\")"),
            ))
        }
    }
    let Some(planes) = &t.planes else {
        return Err(IoError::invalid("transmitter", "missing key \"planes\""));
    };
    if planes.is_empty() {
        return Err(IoError::invalid(
            "transmitter",
            "0 planes given, at least 1 needed",
        ));
    }
    let mut fans = Vec::with_capacity(planes.len());
    for (i, p) in planes.iter().enumerate() {
        let item = format!("transmitter plane {}", i + 1);
        let plane = FanPlane::new_indexed(
            i,
            unit_fixed_point(Vector3::from(p.normal)),
            p.offset,
            unit_fixed_point(Vector3::from(p.fan)),
        )
        .map_err(|e| match e {
            SensorError::InvalidPlane { reason, .. } => IoError::invalid(&item, reason.to_string()),
            other => IoError::invalid(&item, other.to_string()),
        })?;
        fans.push(plane);
    }
    MultiFanTransmitter::new(fans)
        .map(TransmitterModel::FanPlane)
        .map_err(|e| IoError::invalid("transmitter", e.to_string()))
}

/// The tilt sensor of the file (its σ set later from `noise`; any model, as for
/// [`transmitter`]).
pub(super) fn tilt_sensor(t: Option<&TiltSensorFile>) -> Result<TiltSensorKind, IoError> {
    match t.map(|t| t.model.as_str()).unwrap_or("inclinometer") {
        "inclinometer" => Ok(TiltSensorKind::Inclinometer(Inclinometer::default())),
        "accelerometer" => Ok(TiltSensorKind::Accelerometer(Accelerometer::default())),
        other => Err(IoError::invalid(
            "tilt_sensor",
            format!("unknown model \"{other}\" (known: \"inclinometer\", \"accelerometer\")"),
        )),
    }
}

/// A reading of the sensor from the posture's arrays, checked by the sensor.
pub(super) fn reading(
    sensor: &TiltSensorKind,
    item: &str,
    inclinometer: Option<[f64; 2]>,
    accelerometer: Option<[f64; 3]>,
) -> Result<TiltSensorReading, IoError> {
    let r = match sensor {
        TiltSensorKind::Inclinometer(_) => match inclinometer {
            Some(a) => TiltSensorReading::Inclinometer(TiltReading::new(a[0], a[1])),
            None => return Err(IoError::invalid(item, "missing key \"inclinometer\"")),
        },
        TiltSensorKind::Accelerometer(_) => match accelerometer {
            Some(a) => TiltSensorReading::Accelerometer(AccelerometerReading::from_g(a)),
            None => {
                return Err(IoError::invalid(
                    item,
                    "missing key \"accelerometer\" (tilt_sensor model \"accelerometer\")",
                ))
            }
        },
    };
    sensor.validate(&r).map_err(|e| reading_error(item, e))?;
    Ok(r)
}

/// For the original reader, the [`IoError::OtherModel`] of a file whose models (both
/// known names) it does not take; `None` for a file of the original models, or one
/// naming an unknown model (refused by [`transmitter`] or [`tilt_sensor`]).
fn other_models(f: &DatasetFile) -> Option<IoError> {
    let tx = f.transmitter.model.as_deref().unwrap_or("fan-plane");
    let ts = f
        .tilt_sensor
        .as_ref()
        .map_or("inclinometer", |t| t.model.as_str());
    let planes = match (tx, &f.transmitter.planes) {
        ("fan-plane", Some(p)) if !p.is_empty() && p.len() != 2 => Some(p.len()),
        ("fan-plane" | "lighthouse-v2", _) => None,
        _ => return None,
    };
    let transmitter = (tx == "lighthouse-v2" || planes.is_some()).then(|| tx.to_string());
    let tilt_sensor = match ts {
        "inclinometer" => None,
        "accelerometer" => Some(ts.to_string()),
        _ => return None,
    };
    (transmitter.is_some() || tilt_sensor.is_some()).then_some(IoError::OtherModel {
        transmitter,
        planes,
        tilt_sensor,
    })
}

/// The dataset of the file, every check made; the observations' angles in the form
/// `A` (one per fan: `[Option<f64>; 2]` for the original reader, a list for any model).
fn to_core<A: ObservationAngles>(
    f: DatasetFile,
    reader: Reader,
) -> Result<CalibrationDataset<TransmitterModel, TiltSensorKind, A>, IoError> {
    if reader == Reader::Original {
        if let Some(e) = other_models(&f) {
            return Err(e);
        }
    }
    let mut transmitter = transmitter(&f.transmitter)?;
    let fans = crate::sensors::SweepModel::fan_count(&transmitter);
    let mut sensor = tilt_sensor(f.tilt_sensor.as_ref())?;

    // Noise first: the accelerometer's σ belongs to the sensor.
    let mut noise = NoiseModel::default();
    let nf = f.noise.unwrap_or_default();
    let accelerometer = matches!(sensor, TiltSensorKind::Accelerometer(_));
    for (name, given, slot) in [
        ("noise.scan_angle", nf.scan_angle, &mut noise.scan_angle),
        (
            "noise.inclinometer",
            nf.inclinometer,
            &mut noise.inclinometer,
        ),
        (
            "noise.mechanical_adjustment",
            nf.mechanical_adjustment,
            &mut noise.mechanical_adjustment,
        ),
        ("noise.target", nf.target, &mut noise.target),
        (
            "noise.horizontal_frame",
            nf.horizontal_frame,
            &mut noise.horizontal_frame,
        ),
    ] {
        if let Some(v) = given {
            if !(v.is_finite() && v >= 0.0) {
                return Err(IoError::invalid(
                    name,
                    format!("{v} is not a non-negative finite σ"),
                ));
            }
            *slot = v;
        }
    }
    if let TiltSensorKind::Accelerometer(acc) = &mut sensor {
        if let Some(v) = nf.accelerometer {
            if !(v.is_finite() && v > 0.0) {
                return Err(IoError::invalid(
                    "noise.accelerometer",
                    format!("{v} is not a positive finite σ (g)"),
                ));
            }
            acc.sigma = [v; 3];
        }
        if nf.mechanical_adjustment.is_none() {
            noise.mechanical_adjustment = acc.sigma[0];
        }
    } else if nf.accelerometer.is_some() && reader == Reader::Any {
        return Err(IoError::invalid(
            "noise.accelerometer",
            "given, but the tilt sensor is an inclinometer (no tilt_sensor model \
             \"accelerometer\")",
        ));
    }
    if let TiltSensorKind::Inclinometer(inc) = &mut sensor {
        if reader == Reader::Any {
            inc.sigma = noise.inclinometer;
        }
    }
    if reader == Reader::Any {
        transmitter.set_scan_angle_sigma(noise.scan_angle);
    }

    // Targets.
    let mut index: HashMap<&str, usize> = HashMap::with_capacity(f.targets.len());
    let mut targets = Vec::with_capacity(f.targets.len());
    for (k, t) in f.targets.iter().enumerate() {
        if t.id.is_empty() {
            return Err(IoError::invalid(format!("target {}", k + 1), "empty id"));
        }
        if let Some(&first) = index.get(t.id.as_str()) {
            return Err(IoError::invalid(
                format!("target {}", k + 1),
                format!("duplicate id \"{}\" (also target {})", t.id, first + 1),
            ));
        }
        if t.position.iter().any(|x| !x.is_finite()) {
            return Err(IoError::invalid(
                format!("target \"{}\"", t.id),
                "position is not finite",
            ));
        }
        index.insert(&t.id, k);
        targets.push(Target {
            id: t.id.clone(),
            position: Point::from_nalgebra(Vector3::from(t.position)),
        });
    }

    // Postures.
    let mut postures = Vec::with_capacity(f.postures.len());
    for (n, p) in f.postures.into_iter().enumerate() {
        let mut seen: HashMap<usize, usize> = HashMap::with_capacity(p.observations.len());
        let mut observations = Vec::with_capacity(p.observations.len());
        for (k, o) in p.observations.into_iter().enumerate() {
            let item = format!("posture {}, observation {}", n + 1, k + 1);
            let Some(&target) = index.get(o.target.as_str()) else {
                return Err(IoError::invalid(
                    item,
                    format!("unknown target \"{}\"", o.target),
                ));
            };
            if let Some(&first) = seen.get(&target) {
                return Err(IoError::invalid(
                    item,
                    format!(
                        "target \"{}\" already observed (observation {})",
                        o.target,
                        first + 1
                    ),
                ));
            }
            seen.insert(target, k);
            if o.angles.len() != fans {
                return Err(IoError::invalid(
                    item,
                    format!(
                        "invalid length {}, expected {fans} angles (one per fan)",
                        o.angles.len()
                    ),
                ));
            }
            for (m, a) in o.angles.iter().enumerate() {
                if let Some(a) = a {
                    if !(a.is_finite() && *a >= 0.0 && *a < TAU) {
                        return Err(IoError::invalid(
                            item,
                            format!("angle of fan {} is {a} rad, outside [0, 2π)", m + 1),
                        ));
                    }
                }
            }
            let Some(mut angles) = A::unseen(fans) else {
                return Err(IoError::invalid(
                    item,
                    format!("{fans} angles (one per fan) do not fit this reader"),
                ));
            };
            for (slot, a) in angles.as_mut().iter_mut().zip(&o.angles) {
                *slot = *a;
            }
            observations.push(Observation { target, angles });
        }
        let r = reading(
            &sensor,
            &format!("posture {}", n + 1),
            p.inclinometer,
            p.accelerometer,
        )?;
        postures.push(Posture {
            observations,
            inclinometer: r,
        });
    }

    let mechanical_adjustment = match f.mechanical_adjustment {
        None => None,
        Some(v) => {
            let item = "mechanical_adjustment";
            let r = match (&sensor, v.as_slice()) {
                (TiltSensorKind::Inclinometer(_), &[a, b]) => {
                    reading(&sensor, item, Some([a, b]), None)?
                }
                (TiltSensorKind::Accelerometer(_), &[x, y, z]) => {
                    reading(&sensor, item, None, Some([x, y, z]))?
                }
                (s, v) => {
                    return Err(IoError::invalid(
                        item,
                        format!(
                            "invalid length {}, expected {} ({} reading)",
                            v.len(),
                            if accelerometer { 3 } else { 2 },
                            s.name()
                        ),
                    ))
                }
            };
            Some(r)
        }
    };

    Ok(CalibrationDataset {
        transmitter,
        tilt_sensor: sensor,
        targets,
        postures,
        mechanical_adjustment,
        noise,
    })
}

/// The original format's dataset (two flat fans, an inclinometer) from one read by
/// [`Reader::Original`], whose [`other_models`] check leaves no other model: the
/// models out of their dispatch enums, the readings with them.
fn narrow(
    d: CalibrationDataset<TransmitterModel, TiltSensorKind, [Option<f64>; 2]>,
) -> Result<CalibrationDataset, IoError> {
    let other = |transmitter: Option<&str>, tilt_sensor: Option<&str>| IoError::OtherModel {
        transmitter: transmitter.map(Into::into),
        planes: None,
        tilt_sensor: tilt_sensor.map(Into::into),
    };
    let transmitter = match &d.transmitter {
        TransmitterModel::FanPlane(t) => match t.fan_planes() {
            [a, b] => FanTransmitter::new([*a, *b]),
            _ => return Err(other(Some("fan-plane"), None)),
        },
        TransmitterModel::LighthouseV2(_) => return Err(other(Some("lighthouse-v2"), None)),
    };
    let tilt = |r: TiltSensorReading| match r {
        TiltSensorReading::Inclinometer(r) => Ok(r),
        TiltSensorReading::Accelerometer(_) => Err(other(None, Some("accelerometer"))),
    };
    let mut postures = Vec::with_capacity(d.postures.len());
    for p in d.postures {
        postures.push(Posture {
            observations: p.observations,
            inclinometer: tilt(p.inclinometer)?,
        });
    }
    Ok(CalibrationDataset {
        transmitter,
        tilt_sensor: Inclinometer::default(),
        targets: d.targets,
        postures,
        mechanical_adjustment: d.mechanical_adjustment.map(tilt).transpose()?,
        noise: d.noise,
    })
}

/// Finds the item that made the typed deserialisation fail, by deserialising the
/// parts one by one.
fn locate(v: &Value, whole: &serde_json::Error) -> IoError {
    let Some(obj) = v.as_object() else {
        return IoError::invalid("dataset", "expected a JSON object");
    };
    for key in ["transmitter", "targets", "postures"] {
        if !obj.contains_key(key) {
            return IoError::invalid("dataset", format!("missing key \"{key}\""));
        }
    }
    // Transmitter.
    let tx = &obj["transmitter"];
    let Some(txo) = tx.as_object() else {
        return IoError::invalid("transmitter", "expected an object");
    };
    if let Some(planes) = txo.get("planes") {
        match planes.as_array() {
            None => return IoError::invalid("transmitter planes", "expected an array"),
            Some(a) => {
                for (i, p) in a.iter().enumerate() {
                    if let Err(e) = PlaneFile::deserialize(p) {
                        return IoError::serde(format!("transmitter plane {}", i + 1), &e);
                    }
                }
            }
        }
    }
    if let Some(sweeps) = txo.get("sweeps") {
        match sweeps.as_array() {
            None => return IoError::invalid("transmitter sweeps", "expected an array"),
            Some(a) => {
                for (i, p) in a.iter().enumerate() {
                    if let Err(e) = SweepFile::deserialize(p) {
                        return IoError::serde(format!("transmitter sweep {}", i + 1), &e);
                    }
                }
            }
        }
    }
    if let Some(m) = txo.get("model") {
        if !m.is_string() {
            return IoError::invalid("transmitter model", "expected a string");
        }
    }
    if let Some(t) = obj.get("tilt_sensor") {
        if let Err(e) = <Option<TiltSensorFile>>::deserialize(t) {
            return IoError::serde("tilt_sensor", &e);
        }
    }
    // Targets.
    match obj["targets"].as_array() {
        None => return IoError::invalid("targets", "expected an array"),
        Some(a) => {
            for (k, t) in a.iter().enumerate() {
                if let Err(e) = TargetFile::deserialize(t) {
                    let item = match t.get("id").and_then(Value::as_str) {
                        Some(id) => format!("target \"{id}\""),
                        None => format!("target {}", k + 1),
                    };
                    // A NaN or infinity written by a careless writer comes out as null.
                    let has_null = t
                        .get("position")
                        .and_then(Value::as_array)
                        .is_some_and(|a| a.iter().any(Value::is_null));
                    if has_null {
                        return IoError::invalid(item, "position is not finite (null)");
                    }
                    return IoError::serde(item, &e);
                }
            }
        }
    }
    // Postures.
    match obj["postures"].as_array() {
        None => return IoError::invalid("postures", "expected an array"),
        Some(a) => {
            for (n, p) in a.iter().enumerate() {
                let item = format!("posture {}", n + 1);
                let Some(po) = p.as_object() else {
                    return IoError::invalid(item, "expected an object");
                };
                match po.get("observations") {
                    None => return IoError::invalid(item, "missing key \"observations\""),
                    Some(obs) => match obs.as_array() {
                        None => {
                            return IoError::invalid(
                                format!("{item}, observations"),
                                "expected an array",
                            )
                        }
                        Some(obs) => {
                            for (k, o) in obs.iter().enumerate() {
                                if let Err(e) = ObservationFile::deserialize(o) {
                                    return IoError::serde(
                                        format!("{item}, observation {}", k + 1),
                                        &e,
                                    );
                                }
                            }
                        }
                    },
                }
                if let Some(r) = po.get("inclinometer") {
                    if let Err(e) = <Option<[f64; 2]>>::deserialize(r) {
                        return IoError::serde(format!("{item}, inclinometer"), &e);
                    }
                }
                if let Some(r) = po.get("accelerometer") {
                    if let Err(e) = <Option<[f64; 3]>>::deserialize(r) {
                        return IoError::serde(format!("{item}, accelerometer"), &e);
                    }
                }
            }
        }
    }
    if let Some(m) = obj.get("mechanical_adjustment") {
        if let Err(e) = <Option<Vec<f64>>>::deserialize(m) {
            return IoError::serde("mechanical_adjustment", &e);
        }
    }
    if let Some(nv) = obj.get("noise") {
        if let Err(e) = <Option<NoiseFile>>::deserialize(nv) {
            return IoError::serde("noise", &e);
        }
    }
    IoError::serde("dataset", whole)
}
