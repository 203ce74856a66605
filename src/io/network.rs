//! The network file of `wmps orient` ([`doc::formats`](crate::doc::formats), "wmps orient NETWORK"): a reader
//! to a [`NetworkProblem`] and a writer of a [`NetworkSolution`]. The transmitter and
//! tilt-sensor objects are read by the dataset reader's own code (`dataset.rs`).
//!
//! The format, with an example, is described in the [module docs](super#network-files).

// `!(x > 0.0)` rejects NaN as well as non-positive values: on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::dataset::{self, TiltSensorFile, TransmitterFile};
use super::{parse_value, read_text, rotation_from_rows, rows, write_text, IoError};
use crate::frames::{I, T};
use crate::orient::{
    ControlPoint, Datum, NetworkPoint, NetworkProblem, NetworkSolution, NetworkTransmitter,
    ObservationKind, PointObservation, Probe, ScaleBar, TiltObservation,
};
use crate::sensors::{TiltSensorKind, TransmitterModel};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

#[derive(Debug, Deserialize)]
struct TxFile {
    id: String,
    transmitter: TransmitterFile,
    #[serde(default)]
    tilt_sensor: Option<TiltSensorFile>,
    #[serde(default)]
    tilt: Option<Vec<f64>>,
    #[serde(default, rename = "R_TS")]
    r_ts: Option<[[f64; 3]; 3]>,
    #[serde(default, rename = "R_TS_sigma")]
    r_ts_sigma: Option<RpySigma>,
}

#[derive(Debug, Deserialize)]
struct RpySigma {
    roll: f64,
    pitch: f64,
    yaw: f64,
}

#[derive(Debug, Deserialize)]
struct ObsFile {
    transmitter: String,
    angles: Vec<Option<f64>>,
}

#[derive(Debug, Deserialize)]
struct BarFile {
    ends: [String; 2],
    length: f64,
    sigma: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProbeFile {
    points: Vec<String>,
    offsets: Vec<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
struct ControlFile {
    point: String,
    position: [f64; 3],
    sigma: [Option<f64>; 3],
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum DatumFile {
    Control,
    Transmitter { id: String },
    Free,
}

#[derive(Debug, Default, Deserialize)]
struct NoiseFile {
    #[serde(default)]
    scan_angle: Option<f64>,
    #[serde(default)]
    inclinometer: Option<f64>,
    #[serde(default)]
    accelerometer: Option<f64>,
}

/// Parses the `--datum` argument of `wmps orient`: `control`, `free` or
/// `transmitter:ID`.
///
/// # Errors
/// [`IoError::Invalid`] naming `--datum` for anything else.
pub fn parse_datum(text: &str) -> Result<Datum, IoError> {
    match text {
        "control" => Ok(Datum::Control),
        "free" => Ok(Datum::Free),
        _ => match text.strip_prefix("transmitter:") {
            Some(id) if !id.is_empty() => Ok(Datum::Transmitter { id: id.to_string() }),
            _ => Err(IoError::invalid(
                "--datum",
                format!(
                    "\"{text}\" is not one of control, free, transmitter:ID (e.g. transmitter:T1)"
                ),
            )),
        },
    }
}

fn item_of(v: &Value, kind: &str, n: usize, key: &str) -> String {
    match v.get(key).and_then(Value::as_str) {
        Some(id) => format!("{kind} \"{id}\""),
        None => format!("{kind} {}", n + 1),
    }
}

/// An array under `key` of the top-level object (absent: empty when `optional`).
fn array<'a>(
    obj: &'a serde_json::Map<String, Value>,
    key: &str,
    optional: bool,
) -> Result<&'a [Value], IoError> {
    match obj.get(key) {
        None if optional => Ok(&[]),
        None => Err(IoError::invalid(
            "network",
            format!("missing key \"{key}\""),
        )),
        Some(Value::Array(a)) => Ok(a),
        Some(_) => Err(IoError::invalid(key, "expected an array")),
    }
}

/// Deserialises one element, the error naming it; a `null` number (a NaN or infinity
/// written by a careless writer) is named as not finite.
fn element<'de, X: Deserialize<'de>>(v: &'de Value, item: &str) -> Result<X, IoError> {
    X::deserialize(v).map_err(|e| {
        let msg = e.to_string();
        if msg.contains("invalid type: null, expected f64") {
            IoError::invalid(item, "a number is not finite (null)")
        } else {
            IoError::serde(item, &e)
        }
    })
}

/// Prefixes an [`IoError::Invalid`] of a sub-reader with the network item it belongs to.
fn within(prefix: &str, e: IoError) -> IoError {
    match e {
        IoError::Invalid { item, reason } => IoError::invalid(format!("{prefix}, {item}"), reason),
        other => IoError::invalid(prefix, other.to_string()),
    }
}

fn positive(item: &str, v: f64) -> Result<f64, IoError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(IoError::invalid(
            item,
            format!("{v} is not a positive finite σ"),
        ))
    }
}

/// Reads a network file ([`doc::formats`](crate::doc::formats), "wmps orient NETWORK"; the format in the
/// [module docs](super#network-files)) into a validated [`NetworkProblem`].
///
/// `datum`, when given, replaces the file's `"datum"` (the `--datum` option); one of
/// the two is required. The problem is checked by
/// [`NetworkProblem::validate`] before it is returned, so every refusal of the input
/// comes from here, in one line naming the item.
///
/// ```
/// // A calibration dataset given by mistake is refused by name.
/// let text = r#"{ "transmitter": { "planes": [] }, "targets": [], "postures": [] }"#;
/// let e = wmps::io::read_network(text, None).unwrap_err();
/// assert!(e.to_string().starts_with("network: this is a calibration dataset"));
/// // A datum is required (in the file, or as `--datum`).
/// let e = wmps::io::read_network(r#"{ "transmitters": [], "points": [] }"#, None).unwrap_err();
/// assert!(e.to_string().starts_with("network: missing key \"datum\""));
/// let d = wmps::io::parse_datum("transmitter:T1")?;
/// assert_eq!(d, wmps::orient::Datum::Transmitter { id: "T1".into() });
/// # Ok::<(), wmps::io::IoError>(())
/// ```
///
/// # Errors
/// [`IoError::Syntax`] for text that is not JSON (a `NaN` is not JSON: its line and
/// column); [`IoError::Invalid`] naming the item for the rest, including a calibration
/// dataset given by mistake, a missing datum and whatever [`NetworkProblem::validate`] refuses.
pub fn read_network(text: &str, datum: Option<Datum>) -> Result<NetworkProblem, IoError> {
    let v = parse_value("network", text)?;
    let Some(obj) = v.as_object() else {
        return Err(IoError::invalid("network", "expected a JSON object"));
    };
    if !obj.contains_key("points") && (obj.contains_key("postures") || obj.contains_key("targets"))
    {
        return Err(IoError::invalid(
            "network",
            "this is a calibration dataset (it has \"postures\"/\"targets\"), not a network \
             file: give it to wmps calibrate, or write the network format (\"transmitters\", \
             \"points\")",
        ));
    }
    let datum = match datum {
        Some(d) => d,
        None => match obj.get("datum") {
            None | Some(Value::Null) => {
                return Err(IoError::invalid(
                    "network",
                    "missing key \"datum\" (or give --datum control|free|transmitter:ID)",
                ))
            }
            Some(d) => match element::<DatumFile>(d, "datum")? {
                DatumFile::Control => Datum::Control,
                DatumFile::Free => Datum::Free,
                DatumFile::Transmitter { id } => Datum::Transmitter { id },
            },
        },
    };
    let mut problem = NetworkProblem::new(datum);

    let noise: NoiseFile = match obj.get("noise") {
        None | Some(Value::Null) => NoiseFile::default(),
        Some(n) => element(n, "noise")?,
    };
    if let Some(s) = noise.scan_angle {
        problem.scan_angle_sigma = Some(positive("noise.scan_angle", s)?);
    }
    let inclinometer = noise
        .inclinometer
        .map(|s| positive("noise.inclinometer", s))
        .transpose()?;
    let accelerometer = noise
        .accelerometer
        .map(|s| positive("noise.accelerometer", s))
        .transpose()?;

    for (j, t) in array(obj, "transmitters", false)?.iter().enumerate() {
        let item = item_of(t, "transmitter", j, "id");
        let f: TxFile = element(t, &item)?;
        problem
            .transmitters
            .push(network_transmitter(&item, f, inclinometer, accelerometer)?);
    }
    for (k, p) in array(obj, "points", false)?.iter().enumerate() {
        let item = item_of(p, "point", k, "id");
        let Some(po) = p.as_object() else {
            return Err(IoError::invalid(item, "expected an object"));
        };
        let id: String = match po.get("id") {
            None => return Err(IoError::invalid(item, "missing key \"id\"")),
            Some(i) => element(i, &format!("{item}, id"))?,
        };
        let obs = match po.get("observations") {
            None => return Err(IoError::invalid(item, "missing key \"observations\"")),
            Some(Value::Array(a)) => a,
            Some(_) => {
                return Err(IoError::invalid(
                    format!("{item}, observations"),
                    "expected an array",
                ))
            }
        };
        let mut observations = Vec::with_capacity(obs.len());
        for (n, o) in obs.iter().enumerate() {
            let o: ObsFile = element(o, &format!("{item}, observation {}", n + 1))?;
            observations.push(PointObservation {
                transmitter: o.transmitter,
                angles: o.angles,
            });
        }
        problem.points.push(NetworkPoint { id, observations });
    }
    for (i, b) in array(obj, "scale_bars", true)?.iter().enumerate() {
        let b: BarFile = element(b, &format!("scale bar {}", i + 1))?;
        problem.scale_bars.push(ScaleBar {
            ends: b.ends,
            length: b.length,
            sigma: b.sigma,
        });
    }
    for (i, p) in array(obj, "probes", true)?.iter().enumerate() {
        let p: ProbeFile = element(p, &format!("probe {}", i + 1))?;
        problem.probes.push(Probe {
            points: p.points,
            offsets: p.offsets.into_iter().map(Vector3::from).collect(),
        });
    }
    for (i, c) in array(obj, "control", true)?.iter().enumerate() {
        let item = item_of(c, "control point", i, "point");
        let c: ControlFile = element(c, &item)?;
        problem.control.push(ControlPoint {
            point: c.point,
            position: Vector3::from(c.position),
            sigma: c.sigma,
        });
    }
    problem.validate().map_err(|e| {
        let msg = e.to_string();
        let reason = msg.strip_prefix("orient: ").unwrap_or(&msg).to_string();
        IoError::invalid("network", reason)
    })?;
    Ok(problem)
}

/// One transmitter: its model and tilt sensor by the dataset reader, its reading
/// checked by the sensor.
fn network_transmitter(
    item: &str,
    f: TxFile,
    inclinometer: Option<f64>,
    accelerometer: Option<f64>,
) -> Result<NetworkTransmitter, IoError> {
    let model: TransmitterModel =
        dataset::transmitter(&f.transmitter).map_err(|e| within(item, e))?;
    let mut t = NetworkTransmitter::new(f.id.clone(), model);
    let Some(tilt) = f.tilt else {
        if f.r_ts.is_some() || f.r_ts_sigma.is_some() {
            return Err(IoError::invalid(
                item,
                "\"R_TS\" given without a \"tilt\" reading",
            ));
        }
        return Ok(t);
    };
    let mut sensor = dataset::tilt_sensor(f.tilt_sensor.as_ref()).map_err(|e| within(item, e))?;
    match &mut sensor {
        TiltSensorKind::Inclinometer(s) => {
            if let Some(v) = inclinometer {
                s.sigma = v;
            }
        }
        TiltSensorKind::Accelerometer(s) => {
            if let Some(v) = accelerometer {
                s.sigma = [v; 3];
            }
        }
        #[allow(unreachable_patterns)]
        _ => {}
    }
    let tilt_item = format!("{item}, tilt");
    let (inc, acc) = match (&sensor, tilt.as_slice()) {
        (TiltSensorKind::Accelerometer(_), [x, y, z]) => (None, Some([*x, *y, *z])),
        (TiltSensorKind::Accelerometer(_), _) => {
            return Err(IoError::invalid(
                tilt_item,
                format!("{} values given, an accelerometer reads 3 (g)", tilt.len()),
            ))
        }
        (_, [a, b]) => (Some([*a, *b]), None),
        _ => {
            return Err(IoError::invalid(
                tilt_item,
                format!(
                    "{} values given, an inclinometer reads 2 [alpha, beta]",
                    tilt.len()
                ),
            ))
        }
    };
    let reading = dataset::reading(&sensor, &tilt_item, inc, acc)?;
    let Some(r) = f.r_ts else {
        return Err(IoError::invalid(
            item,
            "missing key \"R_TS\" (required with \"tilt\")",
        ));
    };
    let r_ts = rotation_from_rows::<T, I>(&format!("{item}, R_TS"), &r)?;
    let mut obs = TiltObservation::from_reading(&sensor, &reading, r_ts)
        .map_err(|e| IoError::invalid(&tilt_item, e.to_string()))?;
    if let Some(s) = f.r_ts_sigma {
        let name = |k: &str| format!("{item}, R_TS_sigma.{k}");
        let d = Vector3::new(
            positive(&name("roll"), s.roll)?,
            positive(&name("pitch"), s.pitch)?,
            positive(&name("yaw"), s.yaw)?,
        );
        obs.r_ts_covariance = Some(Matrix3::from_diagonal(&d.component_mul(&d)));
    }
    t = t.with_tilt(obs);
    Ok(t)
}

/// One transmitter entry of a network file — its model, tilt sensor, reading and
/// `R_TS` checked as [`read_network`] checks them (also read by the tracking state).
pub(super) fn transmitter_entry(item: &str, v: &Value) -> Result<NetworkTransmitter, IoError> {
    let f: TxFile = element(v, item)?;
    network_transmitter(item, f, None, None)
}

/// Reads a network file; see [`read_network`].
///
/// # Errors
/// [`IoError::File`] when it cannot be read; as [`read_network`].
pub fn read_network_file(path: &Path, datum: Option<Datum>) -> Result<NetworkProblem, IoError> {
    read_network(&read_text(path)?, datum)
}

#[derive(Serialize)]
struct TxOut {
    id: String,
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
    covariance: Vec<[f64; 6]>,
    sigma: TxSigmaOut,
}

#[derive(Serialize)]
struct TxSigmaOut {
    rotation: [f64; 3],
    translation: [f64; 3],
    centre: [f64; 3],
    heading: f64,
}

#[derive(Serialize)]
struct PointOut {
    id: String,
    position: [f64; 3],
    sigma: [f64; 3],
}

#[derive(Serialize)]
struct FitOut {
    weighted_sum: f64,
    redundancy: usize,
    variance_factor: f64,
    p_value: f64,
    significance: f64,
    critical: f64,
    passed: bool,
}

#[derive(Serialize)]
struct RejectedOut {
    kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    point: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    transmitter: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fan: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    bar: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    axis: Option<&'static str>,
    w: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    value: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
}

impl RejectedOut {
    fn new(kind: &ObservationKind, w: f64, value: Option<f64>, reason: Option<String>) -> Self {
        let mut o = Self {
            kind: "scan_angle",
            point: None,
            transmitter: None,
            fan: None,
            bar: None,
            axis: None,
            w,
            value,
            reason,
        };
        match kind {
            ObservationKind::ScanAngle {
                point,
                transmitter,
                fan,
            } => {
                o.point = Some(point.clone());
                o.transmitter = Some(transmitter.clone());
                o.fan = Some(fan + 1);
            }
            ObservationKind::ScaleBar { index } => {
                o.kind = "scale_bar";
                o.bar = Some(index + 1);
            }
            ObservationKind::Control { point, axis } => {
                o.kind = "control";
                o.point = Some(point.clone());
                o.axis = Some(["x", "y", "z"][*axis % 3]);
            }
            ObservationKind::Tilt { transmitter, .. }
            | ObservationKind::TiltReading { transmitter } => {
                o.kind = "tilt";
                o.transmitter = Some(transmitter.clone());
            }
        }
        o
    }
}

#[derive(Serialize)]
struct ProbeSigmaOut {
    rotation: [f64; 3],
    translation: [f64; 3],
}

#[derive(Serialize)]
struct ProbeOut {
    points: Vec<String>,
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
    covariance: Vec<[f64; 6]>,
    sigma: ProbeSigmaOut,
}

#[derive(Serialize)]
struct NetworkOut {
    datum: String,
    transmitters: Vec<TxOut>,
    points: Vec<PointOut>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    probes: Vec<ProbeOut>,
    fit: FitOut,
    rejected: Vec<RejectedOut>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    kept_suspects: Vec<RejectedOut>,
    iterations: usize,
    termination: String,
}

fn sd(v: f64) -> f64 {
    v.max(0.0).sqrt()
}

/// The output JSON of `wmps orient` ([`doc::formats`](crate::doc::formats); the keys in the
/// [module docs](super#network-files)).
pub fn write_network_solution(solution: &NetworkSolution) -> String {
    let transmitters = solution
        .transmitters
        .iter()
        .map(|t| {
            let c = &t.covariance;
            let cc = t.centre_covariance();
            TxOut {
                id: t.id.clone(),
                rotation: rows(&t.pose.rotation),
                translation: [
                    t.pose.translation.x,
                    t.pose.translation.y,
                    t.pose.translation.z,
                ],
                covariance: (0..6)
                    .map(|i| {
                        [
                            c[(i, 0)],
                            c[(i, 1)],
                            c[(i, 2)],
                            c[(i, 3)],
                            c[(i, 4)],
                            c[(i, 5)],
                        ]
                    })
                    .collect(),
                sigma: TxSigmaOut {
                    rotation: [sd(c[(0, 0)]), sd(c[(1, 1)]), sd(c[(2, 2)])],
                    translation: [sd(c[(3, 3)]), sd(c[(4, 4)]), sd(c[(5, 5)])],
                    centre: [
                        centre_sigma(&cc, 0),
                        centre_sigma(&cc, 1),
                        centre_sigma(&cc, 2),
                    ],
                    heading: t.heading_sigma(),
                },
            }
        })
        .collect();
    let points = solution
        .points
        .iter()
        .map(|p| PointOut {
            id: p.id.clone(),
            position: (*p.position.coords()).into(),
            sigma: [
                sd(p.covariance[(0, 0)]),
                sd(p.covariance[(1, 1)]),
                sd(p.covariance[(2, 2)]),
            ],
        })
        .collect();
    let f = &solution.fit;
    let out = NetworkOut {
        datum: solution.datum.clone(),
        transmitters,
        points,
        fit: FitOut {
            weighted_sum: f.weighted_sum,
            redundancy: f.redundancy,
            variance_factor: f.variance_factor,
            p_value: f.p_value,
            significance: f.significance,
            critical: f.critical,
            passed: f.passed,
        },
        probes: solution
            .probes
            .iter()
            .map(|p| {
                let c = &p.covariance;
                let r = &p.rotation;
                ProbeOut {
                    points: p.points.clone(),
                    rotation: [
                        [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                        [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                        [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
                    ],
                    translation: p.translation.into(),
                    covariance: (0..6).map(|i| std::array::from_fn(|j| c[(i, j)])).collect(),
                    sigma: ProbeSigmaOut {
                        rotation: std::array::from_fn(|i| sd(c[(i, i)])),
                        translation: std::array::from_fn(|i| sd(c[(i + 3, i + 3)])),
                    },
                }
            })
            .collect(),
        rejected: solution
            .rejected
            .iter()
            .map(|r| RejectedOut::new(&r.kind, r.w, Some(r.value), None))
            .collect(),
        kept_suspects: solution
            .kept_suspects
            .iter()
            .map(|k| RejectedOut::new(&k.kind, k.w, None, Some(k.reason.clone())))
            .collect(),
        iterations: solution.iterations,
        termination: solution.termination.to_string(),
    };
    // Plain structs of numbers, strings and lists: serialisation cannot fail.
    serde_json::to_string_pretty(&out).unwrap_or_default()
}

fn centre_sigma(c: &Matrix3<f64>, i: usize) -> f64 {
    sd(c[(i, i)])
}

/// Writes [`write_network_solution`]'s JSON to `path`, completely or not at all
/// ([`AtomicFile`](super::AtomicFile)).
///
/// # Errors
/// [`IoError::File`] naming `path`; the target is then untouched.
pub fn write_network_solution_file(path: &Path, solution: &NetworkSolution) -> Result<(), IoError> {
    write_text(path, &write_network_solution(solution))
}
