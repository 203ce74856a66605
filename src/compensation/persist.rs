//! Versioned JSON persistence of the calibration and the reference state.

use super::{PersistError, ReferenceState};
use crate::calibration::CalibrationReport;
use crate::frames::{Rotation, I, T};
use crate::sensors::TiltReading;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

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

#[derive(Serialize, Deserialize)]
struct RefFile {
    version: u64,
    kind: String,
    rotation: [[f64; 3]; 3],
    inclinometer: [f64; 2],
    translation: Option<[f64; 3]>,
}

use crate::frames::matrix_rows as rows;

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
        crate::io::json::ParseError::Repeated(r) => PersistError::Invalid {
            kind,
            item: if r.path.is_empty() {
                "top level".into()
            } else {
                r.path
            },
            reason: format!(
                "key \"{}\" appears twice (line {}, column {})",
                r.key, r.line, r.column
            ),
        },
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
            found: k.to_string(),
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
        item: item.into(),
        reason: reason.into(),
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
            rotation: rows(self.rotation.matrix()),
            covariance: self.covariance.as_ref().map(rows),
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

impl ReferenceState {
    /// As versioned JSON:
    /// `{ "version": 1, "kind": "wmps-reference", "rotation": R_HT_old, "inclinometer": [α, β], "translation": t | null }`.
    pub fn to_json(&self) -> String {
        let f = RefFile {
            version: PERSIST_VERSION,
            kind: REF_KIND.into(),
            rotation: rows(self.rotation.matrix()),
            inclinometer: [self.reading.alpha, self.reading.beta],
            translation: self.translation.map(|t| [t.x, t.y, t.z]),
        };
        serde_json::to_string_pretty(&f).unwrap_or_default()
    }

    /// From versioned JSON written by [`to_json`](Self::to_json): exact.
    ///
    /// # Errors
    /// As [`StoredCalibration::from_json`]; also a non-finite reading or translation.
    pub fn from_json(text: &str) -> Result<Self, PersistError> {
        let kind = "reference";
        let v = header(kind, REF_KIND, text)?;
        let f = RefFile::deserialize(&v).map_err(|e| serde_err(kind, &e))?;
        let rotation = rotation(kind, &f.rotation)?;
        if f.inclinometer.iter().any(|x| !x.is_finite()) {
            return Err(invalid(kind, "inclinometer", "not finite"));
        }
        if let Some(t) = f.translation {
            if t.iter().any(|x| !x.is_finite()) {
                return Err(invalid(kind, "translation", "not finite"));
            }
        }
        Ok(Self {
            rotation,
            reading: TiltReading::new(f.inclinometer[0], f.inclinometer[1]),
            translation: f.translation.map(Vector3::from),
        })
    }
}
