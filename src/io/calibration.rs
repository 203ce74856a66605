//! The output of `wmps calibrate` ([`doc::formats`](crate::doc::formats#calibration-output)), the reference state read by
//! `wmps compensate`, and the versioned persistence files of the compensation layer
//! ([`StoredCalibration`], [`ReferenceState::to_json`]): the one place where
//! calibrations and references are written and read.

use super::error::one_line;
use super::write_file_atomic;
use super::{matrix_rows, parse_value, rotation_from_rows, rows, IoError};
use crate::calibration::resection::ResectionReport;
use crate::calibration::{CalibrationReport, EulerSigma, TestedItem};
use crate::compensation::{PersistError, ReferenceState};
use crate::frames::{Pose, Rotation, H, I, T};
use crate::quality::ModelTest;
use crate::sensors::{
    Accelerometer, AccelerometerReading, Inclinometer, SensorReading, TiltReading, TiltSensorModel,
};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// The JSON that `wmps calibrate` prints ([`doc::formats`](crate::doc::formats#calibration-output)):
///
/// ```text
/// { "backend": "optimal", "rotation": R_TI, "roll": r, "pitch": p, "yaw": y,
///   "sigma": { "roll": s, "pitch": s, "yaw": s } | null,
///   "covariance": Σ | absent, "warnings": [ … ],
///   "postures": [ { "rotation": R_HT, "translation": t_HT, "rms_residual": r }, … ] }
/// ```
///
/// Angles in radians; `rotation` is `R_TI` (`p_I = R_TI p_T`) as three rows; roll, pitch
/// and yaw are its ZYX Euler angles ([`doc::model`](crate::doc::model)). `sigma` is `null` when the backend
/// gives no covariance. Two keys beyond [`doc::formats`](crate::doc::formats#calibration-output) (a writer may add keys):
/// `covariance`, the 3×3 covariance of the left perturbation of `R_TI` (rad², in I),
/// which `wmps compensate` uses for the recalibration limit, and `warnings`.
///
/// The model test and gross errors (issue 9; all optional on reading, so older files
/// stay readable):
///
/// ```text
///   "fit": { "weighted_sum": Ω, "redundancy": r, "variance_factor": Ω/r,
///            "p_value": p, "significance": α, "critical": χ²_{r,1−α}, "passed": bool },
///   "agreement": { …the same keys… },      // this backend's R_TI against the ML one
///   "sigma_posterior": { "roll", "pitch", "yaw" } | null,   // σ̂₀ × sigma
///   "rejected": [ { "kind": "posture", "posture": n, "axis": "alpha" | "beta" | null,
///                   "statistic": T, "critical": c, "removed": bool, "message": "…" }
///               | { "kind": "mechanical_adjustment", … }, … ],
///   "reliability": [ { "posture": n, "redundancy": [r_α, r_β], "mdb": [∇_α, ∇_β] }, … ],
///   "postures": [ { …, "fit": { … }, "used": bool,
///                   "rejected": [ { "target": "P03", "fan": m | null, "statistic": T,
///                                   "critical": c, "bias": [b1, b2] } ] }, … ]
/// ```
///
/// Postures are numbered from 1 and fans from 1; `mdb` (minimal detectable bias) and
/// `bias` are radians; `fan: null` names a whole target (a moved receiver or a wrong
/// target position). `used: false` marks a posture the calibration removed.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[non_exhaustive]
pub struct CalibrationOutput {
    /// The backend's name.
    pub backend: String,
    /// `R_TI`, three rows.
    pub rotation: [[f64; 3]; 3],
    /// ZYX roll of `R_TI`, radians.
    pub roll: f64,
    /// ZYX pitch of `R_TI`, radians.
    pub pitch: f64,
    /// ZYX yaw of `R_TI`, radians.
    pub yaw: f64,
    /// 1σ of roll, pitch and yaw, or `None` (`null`) where the backend has none.
    pub sigma: Option<SigmaOutput>,
    /// Covariance of the left perturbation of `R_TI` (rad², in I), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<[[f64; 3]; 3]>,
    /// The report's warnings (poorly determined yaw, …).
    #[serde(default)]
    pub warnings: Vec<String>,
    /// The resection of each posture.
    pub postures: Vec<PostureOutput>,
    /// The global model test of the calibration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<ModelTest>,
    /// The test of this backend's estimate against the maximum-likelihood one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agreement: Option<ModelTest>,
    /// The a-posteriori 1σ (`σ̂₀ ×` [`sigma`](Self::sigma)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_posterior: Option<SigmaOutput>,
    /// Gross errors found by data snooping of the calibration.
    #[serde(default)]
    pub rejected: Vec<RejectionOutput>,
    /// Internal reliability of each posture used.
    #[serde(default)]
    pub reliability: Vec<ReliabilityOutput>,
    /// The tilt sensor's model (`{"model": "accelerometer"}`), for a sensor other
    /// than the default inclinometer; absent for the inclinometer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tilt_sensor: Option<TiltSensorOutput>,
}

/// The tilt sensor a calibration was made with (`"tilt_sensor"` of the output).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct TiltSensorOutput {
    /// The model's name, as in a dataset (`"accelerometer"`).
    pub model: String,
}

impl TiltSensorOutput {
    /// The output naming the model `model`.
    pub fn new(model: impl Into<String>) -> Self {
        Self {
            model: model.into(),
        }
    }
}

/// A gross error found by the calibration's data snooping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct RejectionOutput {
    /// `"posture"` or `"mechanical_adjustment"`.
    pub kind: String,
    /// The posture, numbered from 1 (absent for the mechanical adjustment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posture: Option<usize>,
    /// `"alpha"` or `"beta"` when one reading axis dominates the misfit.
    pub axis: Option<String>,
    /// The item's χ² statistic `T`.
    pub statistic: f64,
    /// The critical value it exceeded.
    pub critical: f64,
    /// Whether it was removed and the calibration repeated.
    pub removed: bool,
    /// A sentence for the user.
    pub message: String,
}

/// Internal reliability of one posture's tilt reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ReliabilityOutput {
    /// The posture, numbered from 1.
    pub posture: usize,
    /// Redundancy numbers of the α and β axes, in [0, 1].
    pub redundancy: [f64; 2],
    /// Minimal detectable biases of the α and β axes, radians.
    pub mdb: [f64; 2],
}

/// A gross error found by a posture's resection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ResectionRejectionOutput {
    /// The target's id.
    pub target: String,
    /// The fan, numbered from 1; `None` (`null`) for the whole target.
    pub fan: Option<usize>,
    /// The item's χ² statistic.
    pub statistic: f64,
    /// The critical value it exceeded.
    pub critical: f64,
    /// The estimated error of each fan's scan angle, radians (`null` where the fan is
    /// not in the item).
    pub bias: [Option<f64>; 2],
    /// Whether it was removed and the pose re-estimated.
    pub removed: bool,
}

/// 1σ of the ZYX Euler angles, radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SigmaOutput {
    /// σ of roll.
    pub roll: f64,
    /// σ of pitch.
    pub pitch: f64,
    /// σ of yaw.
    pub yaw: f64,
}

/// One posture's resection in [`CalibrationOutput`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[non_exhaustive]
pub struct PostureOutput {
    /// `R_HT`, three rows.
    pub rotation: [[f64; 3]; 3],
    /// `t_HT`, metres.
    pub translation: [f64; 3],
    /// Scan-angle rms residual of the resection, radians.
    pub rms_residual: f64,
    /// The resection's model test.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<ModelTest>,
    /// Whether the calibration used this posture (false: removed as a gross error).
    #[serde(default = "yes")]
    pub used: bool,
    /// Gross errors the resection found.
    #[serde(default)]
    pub rejected: Vec<ResectionRejectionOutput>,
}

fn yes() -> bool {
    true
}

/// Builds `calibrate`'s output from a calibration report and the resection of each
/// posture (`(pose, rms residual)` in posture order).
pub fn calibration_output(
    report: &CalibrationReport,
    postures: &[(Pose<H, T>, f64)],
) -> CalibrationOutput {
    let sigma = |s: &EulerSigma| SigmaOutput {
        roll: s.roll,
        pitch: s.pitch,
        yaw: s.yaw,
    };
    let used: Vec<bool> = (0..postures.len())
        .map(|n| report.posture_labels.contains(&n))
        .collect();
    CalibrationOutput {
        backend: report.backend.to_string(),
        rotation: rows(&report.rotation),
        roll: report.euler.roll,
        pitch: report.euler.pitch,
        yaw: report.euler.yaw,
        sigma: report.sigma.as_ref().map(sigma),
        covariance: report.covariance.map(|c| matrix_rows(&c)),
        warnings: report.warnings.iter().map(ToString::to_string).collect(),
        postures: postures
            .iter()
            .zip(&used)
            .map(|((p, rms), used)| PostureOutput {
                rotation: rows(&p.rotation),
                translation: [p.translation.x, p.translation.y, p.translation.z],
                rms_residual: *rms,
                fit: None,
                used: *used,
                rejected: Vec::new(),
            })
            .collect(),
        fit: Some(report.fit),
        agreement: Some(report.ml_agreement),
        sigma_posterior: report.posterior_sigma.as_ref().map(sigma),
        rejected: report
            .rejections
            .iter()
            .map(|r| {
                let (kind, posture) = match r.test.item {
                    TestedItem::Posture(n) => ("posture", Some(n + 1)),
                    _ => ("mechanical_adjustment", None),
                };
                RejectionOutput {
                    kind: kind.to_string(),
                    posture,
                    axis: r.test.dominant_axis().map(|a| match a {
                        "α" => "alpha".to_string(),
                        "β" => "beta".to_string(),
                        other => other.to_string(), // another sensor's axis ("az")
                    }),
                    statistic: r.test.statistic,
                    critical: r.critical,
                    removed: r.removed,
                    message: r.to_string(),
                }
            })
            .collect(),
        reliability: report
            .posture_tests
            .iter()
            .filter_map(|t| match t.item {
                TestedItem::Posture(n) => Some(ReliabilityOutput {
                    posture: n + 1,
                    redundancy: t.redundancy,
                    mdb: t.mdb,
                }),
                _ => None,
            })
            .collect(),
        tilt_sensor: None,
    }
}

/// Adds each posture's resection model test and gross errors to `output` (in posture
/// order, as [`calibration_output`] lists them).
pub fn add_resection_tests(output: &mut CalibrationOutput, reports: &[ResectionReport]) {
    for (p, r) in output.postures.iter_mut().zip(reports) {
        p.fit = Some(r.fit);
        p.rejected = r
            .gross_errors
            .iter()
            .map(|g| ResectionRejectionOutput {
                target: g.id.clone(),
                fan: g.fan.map(|m| m + 1),
                statistic: g.statistic,
                critical: g.critical,
                bias: g.bias,
                removed: g.removed,
            })
            .collect();
    }
}

/// `calibrate`'s output as pretty JSON (bit-exact numbers).
pub fn write_calibration_output(output: &CalibrationOutput) -> String {
    serde_json::to_string_pretty(output).unwrap_or_default()
}

/// What `wmps compensate` takes from a calibration: `R_TI` and, when present, its
/// covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationFile {
    /// `R_TI`.
    pub rotation: Rotation<T, I>,
    /// Covariance of its left perturbation (rad², in I), from the optional
    /// `covariance` key.
    pub covariance: Option<Matrix3<f64>>,
}

#[derive(Deserialize)]
struct CalibrationRead {
    rotation: [[f64; 3]; 3],
    #[serde(default)]
    covariance: Option<[[f64; 3]; 3]>,
}

/// Reads a calibration (the output of `calibrate`): only `rotation` is required and
/// checked (a rotation within 1e-9); `covariance`, if present, must be finite and
/// symmetric with a non-negative diagonal. Every other key is ignored.
///
/// # Errors
/// [`IoError::Syntax`], or [`IoError::Invalid`] naming `calibration rotation` or
/// `calibration covariance`.
pub fn read_calibration(text: &str) -> Result<CalibrationFile, IoError> {
    let v = parse_value("calibration", text)?;
    if !v.is_object() {
        return Err(IoError::invalid("calibration", "expected a JSON object"));
    }
    let Some(rv) = v.get("rotation") else {
        return Err(IoError::invalid("calibration", "missing key \"rotation\""));
    };
    if let Err(e) = <[[f64; 3]; 3]>::deserialize(rv) {
        return Err(IoError::serde("calibration rotation", &e));
    }
    let c = CalibrationRead::deserialize(&v).map_err(|e| IoError::serde("calibration", &e))?;
    let rotation = rotation_from_rows("calibration rotation", &c.rotation)?;
    let covariance = match c.covariance {
        None => None,
        Some(r) => Some(check_covariance("calibration covariance", &r)?),
    };
    Ok(CalibrationFile {
        rotation,
        covariance,
    })
}

/// [`read_calibration`] from a file.
///
/// # Errors
/// [`IoError::File`] when it cannot be read; otherwise as [`read_calibration`].
pub fn read_calibration_file(path: &std::path::Path) -> Result<CalibrationFile, IoError> {
    read_calibration(&super::read_text(path)?)
}

/// The reading of a reference state under its key (`"inclinometer": [α, β]`,
/// `"accelerometer": [ax, ay, az]`: [`SensorReading::SENSOR`]). The reason for a
/// missing key starts with "missing".
fn reading_under_key<R: SensorReading>(
    v: &serde_json::Value,
) -> Result<Result<R, String>, serde_json::Error> {
    let key = R::SENSOR;
    let Some(x) = v.get(key) else {
        return Ok(Err(format!("missing key \"{key}\"")));
    };
    let values = Vec::<f64>::deserialize(x)?;
    Ok(R::from_components(R::SENSOR, &values).map_err(|e| e.to_string()))
}

/// A reference state as written, keys in this order (the one writer of both formats:
/// [`write_reference`] and [`ReferenceState::to_json`]): the version header when
/// given, `rotation`, the reading under its key, `translation` (omitted when `None`
/// unless `null_translation`).
struct ReferenceOut<'a, R> {
    header: Option<(u64, &'static str)>,
    reference: &'a ReferenceState<R>,
    null_translation: bool,
}

impl<R: SensorReading> Serialize for ReferenceOut<'_, R> {
    fn serialize<Z: serde::Serializer>(&self, z: Z) -> Result<Z::Ok, Z::Error> {
        use serde::ser::SerializeMap;
        let r = self.reference;
        let mut m = z.serialize_map(None)?;
        if let Some((version, kind)) = self.header {
            m.serialize_entry("version", &version)?;
            m.serialize_entry("kind", kind)?;
        }
        m.serialize_entry("rotation", &rows(&r.rotation))?;
        m.serialize_entry(R::SENSOR, &r.reading.components())?;
        match r.translation {
            Some(t) => m.serialize_entry("translation", &[t.x, t.y, t.z])?,
            None if self.null_translation => m.serialize_entry("translation", &None::<()>)?,
            None => {}
        }
        m.end()
    }
}

/// Reads the reference state of `wmps compensate` ([`doc::formats`](crate::doc::formats#calibration-output)):
/// `{ "rotation": R_HT_old, "inclinometer": [alpha, beta] }`, plus an optional
/// `"translation": t_HT_old` (metres) for the position correction about a pivot.
/// The rotation must be one within 1e-9; the reading must be valid for
/// [`Inclinometer::default`]. Another sensor: [`read_reference_for`].
///
/// # Errors
/// [`IoError::Syntax`], or [`IoError::Invalid`] naming `reference rotation`,
/// `reference inclinometer` or `reference translation`.
pub fn read_reference(text: &str) -> Result<ReferenceState, IoError> {
    read_reference_for(text, &Inclinometer::default())
}

/// Reads a reference state whose reading is the sensor's ([`doc::formats`](crate::doc::formats#calibration-output)): under the key
/// [`SensorReading::SENSOR`] of its reading type — `"inclinometer": [alpha, beta]`
/// (rad), `"accelerometer": [ax, ay, az]` (g) — checked by the sensor's
/// [`TiltSensorModel::validate`].
///
/// # Errors
/// [`IoError::Syntax`], or [`IoError::Invalid`] naming `reference rotation`,
/// `reference <sensor>` or `reference translation`.
pub fn read_reference_for<S: TiltSensorModel>(
    text: &str,
    sensor: &S,
) -> Result<ReferenceState<S::Reading>, IoError> {
    let v = parse_value("reference", text)?;
    reference_from_value(&v, sensor)
}

fn reference_from_value<S: TiltSensorModel>(
    v: &serde_json::Value,
    sensor: &S,
) -> Result<ReferenceState<S::Reading>, IoError> {
    if !v.is_object() {
        return Err(IoError::invalid("reference", "expected a JSON object"));
    }
    let key = S::Reading::SENSOR;
    let item = format!("reference {key}");
    let Some(rv) = v.get("rotation") else {
        return Err(IoError::invalid("reference", "missing key \"rotation\""));
    };
    let rot =
        <[[f64; 3]; 3]>::deserialize(rv).map_err(|e| IoError::serde("reference rotation", &e))?;
    let reading = match reading_under_key::<S::Reading>(v) {
        Err(e) => return Err(IoError::serde(item, &e)),
        Ok(Err(reason)) if reason.starts_with("missing") => {
            return Err(IoError::invalid("reference", reason))
        }
        Ok(Err(reason)) => return Err(IoError::invalid(item, reason)),
        Ok(Ok(r)) => r,
    };
    let rotation = rotation_from_rows("reference rotation", &rot)?;
    sensor
        .validate(&reading)
        .map_err(|e| IoError::invalid(item, e.to_string()))?;
    let translation = match v.get("translation") {
        None | Some(serde_json::Value::Null) => None,
        Some(x) => {
            let t = <[f64; 3]>::deserialize(x)
                .map_err(|e| IoError::serde("reference translation", &e))?;
            if !t.iter().all(|x| x.is_finite()) {
                return Err(IoError::invalid(
                    "reference translation",
                    "not a finite number",
                ));
            }
            Some(Vector3::from(t))
        }
    };
    Ok(ReferenceState {
        rotation,
        reading,
        translation,
    })
}

/// [`read_reference`] from a file.
///
/// # Errors
/// [`IoError::File`] when it cannot be read; otherwise as [`read_reference`].
pub fn read_reference_file(path: &std::path::Path) -> Result<ReferenceState, IoError> {
    read_reference(&super::read_text(path)?)
}

/// A reference state of either of the crate's tilt sensors, as `wmps compensate`
/// reads it: the key present (`"inclinometer"` or `"accelerometer"`) says which.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum SensorReference {
    /// `"inclinometer": [alpha, beta]` (rad), checked by [`Inclinometer::default`].
    Inclinometer(ReferenceState<TiltReading>),
    /// `"accelerometer": [ax, ay, az]` (g), checked by [`Accelerometer::default`].
    Accelerometer(ReferenceState<AccelerometerReading>),
}

/// Reads a reference state of either sensor ([`SensorReference`]).
///
/// # Errors
/// As [`read_reference_for`]; a file with both keys or neither.
pub fn read_sensor_reference(text: &str) -> Result<SensorReference, IoError> {
    let v = parse_value("reference", text)?;
    let inc = v.get(TiltReading::SENSOR).is_some();
    let acc = v.get(AccelerometerReading::SENSOR).is_some();
    match (inc, acc) {
        (true, true) => Err(IoError::invalid(
            "reference",
            "both \"inclinometer\" and \"accelerometer\" are given; one sensor's reading is expected",
        )),
        (false, true) => Ok(SensorReference::Accelerometer(reference_from_value(
            &v,
            &Accelerometer::default(),
        )?)),
        (_, false) => {
            if v.is_object() && !inc {
                return Err(IoError::invalid(
                    "reference",
                    "missing key \"inclinometer\" (or \"accelerometer\")",
                ));
            }
            Ok(SensorReference::Inclinometer(reference_from_value(
                &v,
                &Inclinometer::default(),
            )?))
        }
    }
}

/// [`read_sensor_reference`] from a file.
///
/// # Errors
/// [`IoError::File`] when it cannot be read; otherwise as [`read_sensor_reference`].
pub fn read_sensor_reference_file(path: &std::path::Path) -> Result<SensorReference, IoError> {
    read_sensor_reference(&super::read_text(path)?)
}

/// Writes a reference state in the format [`read_reference`] (or, for another sensor,
/// [`read_reference_for`]) reads (bit-exact).
pub fn write_reference<R: SensorReading>(reference: &ReferenceState<R>) -> String {
    serde_json::to_string_pretty(&ReferenceOut {
        header: None,
        reference,
        null_translation: false,
    })
    .unwrap_or_default()
}

/// [`write_reference`] into a file, completely or not at all ([`write_file_atomic`]).
///
/// # Errors
/// [`IoError::File`] when it cannot be written.
pub fn write_reference_file<R: SensorReading>(
    path: &std::path::Path,
    reference: &ReferenceState<R>,
) -> Result<(), IoError> {
    super::write_text(path, &write_reference(reference))
}

fn check_covariance(item: &str, r: &[[f64; 3]; 3]) -> Result<Matrix3<f64>, IoError> {
    let m = Matrix3::from_fn(|i, j| r[i][j]);
    if m.iter().any(|x| !x.is_finite()) {
        return Err(IoError::invalid(item, "not a finite number"));
    }
    let scale = m.abs().max();
    if (m - m.transpose()).abs().max() > 1e-9 * scale {
        return Err(IoError::invalid(item, "not symmetric"));
    }
    if (0..3).any(|k| m[(k, k)] < 0.0) {
        return Err(IoError::invalid(item, "negative variance on the diagonal"));
    }
    Ok(m)
}

/// The version of the persistence format written by this build (and the only one it
/// reads).
pub const PERSIST_VERSION: u64 = 1;

const CAL_KIND: &str = "wmps-calibration";
const REF_KIND: &str = "wmps-reference";

/// A calibration as a compensator needs it, for saving: `R_TI`, its covariance and
/// free-form metadata (backend, date, instrument serial, …).
///
/// Stored as
/// `{ "version": 1, "kind": "wmps-calibration", "rotation": rows, "covariance": rows | null, "metadata": { … } }`.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredCalibration {
    /// `R_TI`: `p_I = R_TI p_T`.
    pub rotation: Rotation<T, I>,
    /// Covariance of the left perturbation of `R_TI` (rad², in I).
    pub covariance: Option<Matrix3<f64>>,
    /// Free-form key/value metadata.
    pub metadata: BTreeMap<String, String>,
}

#[derive(Serialize, Deserialize)]
struct CalFile {
    version: u64,
    kind: String,
    rotation: [[f64; 3]; 3],
    covariance: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    metadata: BTreeMap<String, String>,
}

#[derive(Deserialize)]
struct RefFile {
    rotation: [[f64; 3]; 3],
    #[serde(default)]
    translation: Option<[f64; 3]>,
}

fn from_rows(r: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| r[i][j])
}

/// Parses, and checks version and kind before anything else.
fn header(kind: &'static str, expected: &'static str, text: &str) -> Result<Value, PersistError> {
    // A repeated key is refused (serde_json would keep the last one silently).
    let v: Value = crate::io::json::parse_checked(text).map_err(|e| match e {
        crate::io::json::ParseError::Syntax(e) => {
            let full = e.to_string();
            let reason = match full.rfind(" at line ") {
                Some(k) => full[..k].to_string(),
                None => full,
            };
            PersistError::Syntax {
                kind,
                line: e.line(),
                column: e.column(),
                reason,
            }
        }
        crate::io::json::ParseError::Repeated(r) => invalid(
            kind,
            if r.path.is_empty() {
                "top level"
            } else {
                &r.path
            },
            format!(
                "key \"{}\" appears twice (line {}, column {})",
                r.key, r.line, r.column
            ),
        ),
    })?;
    let version = match v.get("version") {
        None => {
            return Err(PersistError::NoVersion {
                kind,
                reason: "missing key \"version\" (not a wmps persistence file?)".into(),
            })
        }
        Some(x) => x.as_u64().ok_or_else(|| PersistError::NoVersion {
            kind,
            reason: format!("\"version\" is {x}, not a non-negative integer"),
        })?,
    };
    if version != PERSIST_VERSION {
        return Err(PersistError::Version {
            kind,
            found: version,
            supported: PERSIST_VERSION,
        });
    }
    match v.get("kind").and_then(Value::as_str) {
        Some(k) if k == expected => Ok(v),
        Some(k) => Err(PersistError::Kind {
            kind,
            found: one_line(k.to_string()),
            expected,
        }),
        None => Err(PersistError::Invalid {
            kind,
            item: "kind".into(),
            reason: "missing or not a string".into(),
        }),
    }
}

fn invalid(kind: &'static str, item: &str, reason: impl Into<String>) -> PersistError {
    PersistError::Invalid {
        kind,
        item: one_line(item.into()),
        reason: one_line(reason.into()),
    }
}

fn serde_err(kind: &'static str, e: &serde_json::Error) -> PersistError {
    let m = e.to_string();
    match m
        .strip_prefix("missing field `")
        .and_then(|r| r.strip_suffix('`'))
    {
        Some(k) => invalid(kind, k, "missing"),
        None => invalid(kind, "file", m),
    }
}

fn rotation<A: crate::frames::Frame, B: crate::frames::Frame>(
    kind: &'static str,
    r: &[[f64; 3]; 3],
) -> Result<Rotation<A, B>, PersistError> {
    Rotation::from_matrix(&from_rows(r)).map_err(|e| invalid(kind, "rotation", e.to_string()))
}

impl StoredCalibration {
    /// From a calibration report: its rotation and covariance, with the metadata
    /// `backend` and `termination`.
    pub fn from_report(report: &CalibrationReport) -> Self {
        let mut metadata = BTreeMap::new();
        metadata.insert("backend".to_string(), report.backend.to_string());
        metadata.insert("termination".to_string(), report.termination.to_string());
        Self {
            rotation: report.rotation,
            covariance: report.covariance,
            metadata,
        }
    }

    /// As versioned JSON (pretty; numbers bit-exact on loading).
    pub fn to_json(&self) -> String {
        let f = CalFile {
            version: PERSIST_VERSION,
            kind: CAL_KIND.into(),
            rotation: matrix_rows(self.rotation.matrix()),
            covariance: self.covariance.as_ref().map(matrix_rows),
            metadata: self.metadata.clone(),
        };
        serde_json::to_string_pretty(&f).unwrap_or_default()
    }

    /// From versioned JSON written by [`to_json`](Self::to_json): exact.
    ///
    /// # Errors
    /// [`PersistError::Syntax`] (damaged), [`PersistError::NoVersion`],
    /// [`PersistError::Version`] (another version), [`PersistError::Kind`] (another
    /// kind of file), [`PersistError::Invalid`] (a missing key, a matrix that is not a
    /// rotation within 1e-9, a covariance not finite).
    pub fn from_json(text: &str) -> Result<Self, PersistError> {
        let kind = "calibration";
        let v = header(kind, CAL_KIND, text)?;
        let f = CalFile::deserialize(&v).map_err(|e| serde_err(kind, &e))?;
        let rotation = rotation(kind, &f.rotation)?;
        let covariance = f.covariance.map(|r| from_rows(&r));
        if let Some(c) = &covariance {
            if c.iter().any(|x| !x.is_finite()) {
                return Err(invalid(kind, "covariance", "not finite"));
            }
        }
        Ok(Self {
            rotation,
            covariance,
            metadata: f.metadata,
        })
    }
}

impl<R: SensorReading> ReferenceState<R> {
    /// As versioned JSON:
    /// `{ "version": 1, "kind": "wmps-reference", "rotation": R_HT_old, "inclinometer": [α, β], "translation": t | null }`
    /// (for another sensor its reading under its key, e.g. `"accelerometer": [ax, ay, az]`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&ReferenceOut {
            header: Some((PERSIST_VERSION, REF_KIND)),
            reference: self,
            null_translation: true,
        })
        .unwrap_or_default()
    }

    /// From versioned JSON written by [`to_json`](Self::to_json), the reading under the
    /// key of `R` ([`SensorReading::SENSOR`]): exact.
    ///
    /// # Errors
    /// As [`StoredCalibration::from_json`]; also a missing, malformed or non-finite
    /// reading or translation.
    pub fn from_json_of(text: &str) -> Result<Self, PersistError> {
        let kind = "reference";
        let v = header(kind, REF_KIND, text)?;
        let f = RefFile::deserialize(&v).map_err(|e| serde_err(kind, &e))?;
        let rotation = rotation(kind, &f.rotation)?;
        let key = R::SENSOR;
        let reading: R = match reading_under_key::<R>(&v) {
            Err(e) => return Err(invalid(kind, key, e.to_string())),
            Ok(Err(reason)) if reason.starts_with("missing") => {
                return Err(invalid(kind, key, "missing"))
            }
            Ok(Err(reason)) => return Err(invalid(kind, key, reason)),
            Ok(Ok(r)) => r,
        };
        if (0..R::AXES.len()).any(|k| !reading.component(k).is_finite()) {
            return Err(invalid(kind, key, "not finite"));
        }
        if let Some(t) = f.translation {
            if t.iter().any(|x| !x.is_finite()) {
                return Err(invalid(kind, "translation", "not finite"));
            }
        }
        Ok(Self {
            rotation,
            reading,
            translation: f.translation.map(Vector3::from),
        })
    }
}

impl ReferenceState {
    /// From versioned JSON written by [`to_json`](Self::to_json), with the inclinometer
    /// reading (`"inclinometer": [α, β]`); another sensor's:
    /// [`from_json_of`](Self::from_json_of). Exact.
    ///
    /// # Errors
    /// As [`from_json_of`](Self::from_json_of).
    pub fn from_json(text: &str) -> Result<Self, PersistError> {
        Self::from_json_of(text)
    }
}

impl StoredCalibration {
    /// [`to_json`](Self::to_json) into a file, completely or not at all
    /// ([`write_file_atomic`]).
    ///
    /// # Errors
    /// [`IoError::File`] when it cannot be written.
    pub fn save(&self, path: &std::path::Path) -> Result<(), IoError> {
        write_file_atomic(path, self.to_json().as_bytes())
    }
}
