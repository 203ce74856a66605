//! The output of `wmps calibrate` (INTERFACE.md) and the reference state read by
//! `wmps compensate`.

use super::{matrix_rows, parse_value, rotation_from_rows, rows, IoError};
use crate::calibration::resection::ResectionReport;
use crate::calibration::{CalibrationReport, EulerSigma, TestedItem};
use crate::compensation::ReferenceState;
use crate::frames::{Pose, Rotation, H, I, T};
use crate::quality::ModelTest;
use crate::sensors::{Inclinometer, TiltReading, TiltSensor};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The JSON that `wmps calibrate` prints (INTERFACE.md):
///
/// ```text
/// { "backend": "optimal", "rotation": R_TI, "roll": r, "pitch": p, "yaw": y,
///   "sigma": { "roll": s, "pitch": s, "yaw": s } | null,
///   "covariance": Σ | absent, "warnings": [ … ],
///   "postures": [ { "rotation": R_HT, "translation": t_HT, "rms_residual": r }, … ] }
/// ```
///
/// Angles in radians; `rotation` is `R_TI` (`p_I = R_TI p_T`) as three rows; roll, pitch
/// and yaw are its ZYX Euler angles (MODEL.md). `sigma` is `null` when the backend
/// gives no covariance. Two keys beyond INTERFACE.md (a writer may add keys):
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
        warnings: report.warnings.clone(),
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
                    axis: r
                        .test
                        .dominant_axis()
                        .map(|a| if a == "α" { "alpha" } else { "beta" }.to_string()),
                    statistic: r.test.statistic,
                    critical: r.critical,
                    removed: r.removed,
                    message: r.message.clone(),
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

#[derive(Serialize, Deserialize)]
struct ReferenceRead {
    rotation: [[f64; 3]; 3],
    inclinometer: [f64; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    translation: Option<[f64; 3]>,
}

/// Reads the reference state of `wmps compensate` (INTERFACE.md):
/// `{ "rotation": R_HT_old, "inclinometer": [alpha, beta] }`, plus an optional
/// `"translation": t_HT_old` (metres) for the position correction about a pivot.
/// The rotation must be one within 1e-9; the reading must be valid for
/// [`Inclinometer::default`].
///
/// # Errors
/// [`IoError::Syntax`], or [`IoError::Invalid`] naming `reference rotation`,
/// `reference inclinometer` or `reference translation`.
pub fn read_reference(text: &str) -> Result<ReferenceState, IoError> {
    let v = parse_value("reference", text)?;
    if !v.is_object() {
        return Err(IoError::invalid("reference", "expected a JSON object"));
    }
    for (key, item) in [
        ("rotation", "reference rotation"),
        ("inclinometer", "reference inclinometer"),
    ] {
        match v.get(key) {
            None => {
                return Err(IoError::invalid(
                    "reference",
                    format!("missing key \"{key}\""),
                ))
            }
            Some(x) => {
                let r = if key == "rotation" {
                    <[[f64; 3]; 3]>::deserialize(x).map(|_| ())
                } else {
                    <[f64; 2]>::deserialize(x).map(|_| ())
                };
                if let Err(e) = r {
                    return Err(IoError::serde(item, &e));
                }
            }
        }
    }
    let r = ReferenceRead::deserialize(&v).map_err(|e| IoError::serde("reference", &e))?;
    let rotation = rotation_from_rows("reference rotation", &r.rotation)?;
    let reading = TiltReading::new(r.inclinometer[0], r.inclinometer[1]);
    Inclinometer::default()
        .validate(&reading)
        .map_err(|e| IoError::invalid("reference inclinometer", e.to_string()))?;
    let translation = match r.translation {
        None => None,
        Some(t) if t.iter().all(|x| x.is_finite()) => Some(Vector3::from(t)),
        Some(_) => {
            return Err(IoError::invalid(
                "reference translation",
                "not a finite number",
            ))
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

/// Writes a reference state in the format [`read_reference`] reads (bit-exact).
pub fn write_reference(reference: &ReferenceState) -> String {
    let r = ReferenceRead {
        rotation: rows(&reference.rotation),
        inclinometer: [reference.reading.alpha, reference.reading.beta],
        translation: reference.translation.map(|t| [t.x, t.y, t.z]),
    };
    serde_json::to_string_pretty(&r).unwrap_or_default()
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
