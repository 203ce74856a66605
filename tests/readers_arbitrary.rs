//! Every reader of the crate fed arbitrary bytes and mutated valid files (the property
//! the fuzz targets in `fuzz/` check at length, kept in the ordinary test suite with a
//! bounded number of cases): no reader panics, and a refusal is one non-empty line that
//! names the item (`item: reason`).
//!
//! The valid files are those of tests/data and the seeds of fuzz/corpus; a mutation is
//! a few of: a byte flipped, the text cut short, a span duplicated or deleted, a number
//! replaced by an extreme (the limits of f64, a subnormal, an overflow, a non-number).

use proptest::prelude::*;
use std::path::PathBuf;
use wmps::compensation::{
    Compensator, CompensatorOptions, Monitor, MonitorSettings, ReferenceState,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::io::{self, StoredCalibration};
use wmps::sensors::{
    Accelerometer, AccelerometerReading, Inclinometer, TiltReading, TiltSensorModel,
};

/// A reader: the bytes in, its refusal's message out (`None`: accepted).
type Reader = fn(&[u8]) -> Vec<String>;

fn text(b: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(b)
}

fn err<T, E: std::fmt::Display>(r: Result<T, E>) -> Vec<String> {
    r.err().map(|e| e.to_string()).into_iter().collect()
}

/// The readings stream of `wmps compensate` with a monitor of `sensor`: the refusal of
/// the stream, and the first fault row's reason (which names its line).
fn stream<S: TiltSensorModel + Clone>(sensor: S, input: &[u8]) -> Vec<String> {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.002, -0.001, 1.2);
    let r_ht: Rotation<H, T> = Rotation::rz(0.4);
    let reading = sensor.predict(&(r_ti * r_ht)).unwrap();
    let reference = ReferenceState {
        rotation: r_ht,
        reading,
        translation: None,
    };
    let options = CompensatorOptions::with_sensor(sensor);
    let c = Compensator::with_sensor(r_ti, None, reference, options).unwrap();
    let mut m = Monitor::new(c, MonitorSettings::default()).unwrap();
    let mut out = Vec::new();
    match io::compensate_stream(&mut m, input, &mut out) {
        Ok(s) => {
            assert!(s.faults <= s.readings);
            let rows = out.iter().filter(|&&b| b == b'\n').count() as u64;
            assert_eq!(rows, s.readings + 1, "one output row per reading");
            s.first_fault.into_iter().collect()
        }
        Err(e) => vec![e.to_string()],
    }
}

/// The epochs stream of `wmps track` with the fuzz target's state: the refusal of the
/// stream, and the first fault row's reason (which names its line). A bad row never
/// ends the stream: a valid row appended is always the last output row.
fn epochs(input: &[u8]) -> Vec<String> {
    thread_local!(static STATE: io::TrackingState =
        io::read_tracking_state(include_str!("../fuzz/fuzz_targets/epochs_state.json")).unwrap());
    let mut input = input.to_vec();
    input.extend_from_slice(b"\n1e300,T2,sweep,R4,0.5,1.5,\n");
    let mut out = Vec::new();
    match STATE.with(|s| io::track_stream(s, &input[..], &mut out)) {
        Ok(s) => {
            assert!(s.faults <= s.readings);
            let out = String::from_utf8(out).unwrap();
            let rows: Vec<&str> = out.lines().collect();
            assert_eq!(
                rows.len() as u64,
                s.readings + 1,
                "one output row per epoch"
            );
            let last: Vec<&str> = rows.last().unwrap().split(',').collect();
            assert_eq!(
                (last[0].parse::<f64>().ok(), last[1]),
                (Some(1e300), "T2"),
                "the stream ended early: {rows:?}"
            );
            s.first_fault.into_iter().collect()
        }
        Err(e) => vec![e.to_string()],
    }
}

/// Every reader, by name (the fuzz target's).
fn readers() -> Vec<(&'static str, Reader)> {
    vec![
        ("dataset", |b| err(io::read_dataset(&text(b)))),
        ("any_dataset", |b| err(io::read_any_dataset(&text(b)))),
        ("calibration", |b| err(io::read_calibration(&text(b)))),
        ("reference", |b| {
            let t = text(b);
            let mut e = err(io::read_reference(&t));
            e.extend(err(io::read_reference_for(&t, &Accelerometer::default())));
            e
        }),
        ("sensor_reference", |b| {
            err(io::read_sensor_reference(&text(b)))
        }),
        ("truth", |b| err(io::read_truth(&text(b)))),
        ("readings_inclinometer", |b| {
            stream(Inclinometer::default(), b)
        }),
        ("readings_accelerometer", |b| {
            stream(Accelerometer::default(), b)
        }),
        ("network", |b| err(io::read_network(&text(b), None))),
        ("tracking_state", |b| err(io::read_tracking_state(&text(b)))),
        ("epochs", epochs),
        ("stored_calibration", |b| {
            err(StoredCalibration::from_json(&text(b)))
        }),
        ("stored_reference", |b| {
            let t = text(b);
            let mut e = err(ReferenceState::<TiltReading>::from_json_of(&t));
            e.extend(err(ReferenceState::<AccelerometerReading>::from_json_of(
                &t,
            )));
            e
        }),
    ]
}

/// The valid files: tests/data and fuzz/corpus (every seed of every target, so that
/// each reader also sees the other formats).
fn seeds() -> Vec<Vec<u8>> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    let mut dirs = vec![root.join("tests/data")];
    for d in std::fs::read_dir(root.join("fuzz/corpus")).unwrap() {
        dirs.push(d.unwrap().path());
    }
    for dir in dirs {
        let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file() && p.extension().is_none_or(|e| e != "md"))
            .collect();
        names.sort();
        for p in names {
            let b = std::fs::read(&p).unwrap();
            if b.len() <= 64 * 1024 {
                files.push(b);
            }
        }
    }
    assert!(files.len() >= 20, "only {} seed files", files.len());
    files
}

/// A refusal's message: one line, `item: reason`, both parts non-empty.
fn check_message(reader: &str, m: &str) {
    assert!(
        !m.contains(['\n', '\r']),
        "{reader}: message of more than one line: {m:?}"
    );
    let (item, reason) = m
        .split_once(": ")
        .unwrap_or_else(|| panic!("{reader}: message names no item: {m:?}"));
    assert!(
        !item.trim().is_empty() && !reason.trim().is_empty(),
        "{reader}: message {m:?}"
    );
}

/// The extremes a number is replaced by.
const EXTREMES: &[&str] = &[
    "1.7976931348623157e308",
    "-1.7976931348623157e308",
    "5e-324",
    "0",
    "-0",
    "1e999",
    "-1",
    "18446744073709551616",
    "4294967297",
    "NaN",
    "\"x\"",
    "null",
    "[]",
];

#[derive(Debug, Clone)]
enum Mutation {
    Flip { at: usize, mask: u8 },
    Cut { at: usize },
    Duplicate { from: usize, len: usize, to: usize },
    Delete { from: usize, len: usize },
    Number { which: usize, by: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        1 => (any::<usize>(), 1u8..).prop_map(|(at, mask)| Mutation::Flip { at, mask }),
        1 => any::<usize>().prop_map(|at| Mutation::Cut { at }),
        1 => (any::<usize>(), 1usize..200, any::<usize>())
            .prop_map(|(from, len, to)| Mutation::Duplicate { from, len, to }),
        1 => (any::<usize>(), 1usize..200).prop_map(|(from, len)| Mutation::Delete { from, len }),
        3 => (any::<usize>(), 0..EXTREMES.len()).prop_map(|(which, by)| Mutation::Number { which, by }),
    ]
}

/// The spans of the numbers in `b` (a digit run with its sign, point and exponent).
fn numbers(b: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut k = 0;
    while k < b.len() {
        if b[k].is_ascii_digit() || (b[k] == b'-' && b.get(k + 1).is_some_and(u8::is_ascii_digit)) {
            let start = k;
            k += 1;
            while k < b.len() && (b[k].is_ascii_digit() || b"+-.eE".contains(&b[k])) {
                k += 1;
            }
            spans.push((start, k));
        } else {
            k += 1;
        }
    }
    spans
}

fn apply(b: &mut Vec<u8>, m: &Mutation) {
    if b.is_empty() {
        return;
    }
    let n = b.len();
    match *m {
        Mutation::Flip { at, mask } => b[at % n] ^= mask,
        Mutation::Cut { at } => b.truncate(at % n),
        Mutation::Duplicate { from, len, to } => {
            let from = from % n;
            let span = b[from..(from + len).min(n)].to_vec();
            let to = to % (n + 1);
            b.splice(to..to, span);
        }
        Mutation::Delete { from, len } => {
            let from = from % n;
            b.drain(from..(from + len).min(n));
        }
        Mutation::Number { which, by } => {
            let spans = numbers(b);
            if !spans.is_empty() {
                let (s, e) = spans[which % spans.len()];
                b.splice(s..e, EXTREMES[by].bytes());
            }
        }
    }
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 256,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config())]

    /// Arbitrary bytes (up to 4 kB): no reader panics, and a refusal says something.
    #[test]
    fn no_reader_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..4096)) {
        for (name, read) in readers() {
            for m in read(&bytes) {
                prop_assert!(!m.trim().is_empty(), "{}: empty message", name);
                prop_assert!(!m.contains(['\n', '\r']), "{}: {:?}", name, m);
            }
        }
    }

    /// Arbitrary text of the characters JSON and CSV are made of (more of it reaches
    /// past the syntax than random bytes do).
    #[test]
    fn no_reader_panics_on_json_like_text(s in "[\\[\\]{}\":,0-9.eE+\\- a-z\\n]{0,400}") {
        for (name, read) in readers() {
            for m in read(s.as_bytes()) {
                prop_assert!(!m.trim().is_empty(), "{}: empty message", name);
                prop_assert!(!m.contains(['\n', '\r']), "{}: {:?}", name, m);
            }
        }
    }

    /// A valid file with a few mutations: every reader either accepts it or refuses it
    /// with one line naming the item.
    #[test]
    fn a_mutated_file_is_read_or_refused_naming_the_item(
        seed in any::<prop::sample::Index>(),
        mutations in prop::collection::vec(mutation(), 1..5),
    ) {
        thread_local!(static SEEDS: Vec<Vec<u8>> = seeds());
        let mut bytes = SEEDS.with(|s| s[seed.index(s.len())].clone());
        for m in &mutations {
            apply(&mut bytes, m);
        }
        for (name, read) in readers() {
            for m in read(&bytes) {
                check_message(name, &m);
            }
        }
    }
}

/// The seeds are valid: each target's own seeds are accepted by its reader (so the
/// mutations start from files that reach past the syntax).
#[test]
fn every_corpus_seed_is_read_by_its_reader() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    for (name, read) in readers() {
        let dir = root.join(name);
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            let file = p.file_name().unwrap().to_string_lossy().into_owned();
            // Seeds named `bad-*` or found by the fuzzer (hex names) are refusals.
            if file.starts_with("bad-") || file.len() == 40 {
                continue;
            }
            let errors = read(&std::fs::read(&p).unwrap());
            if name == "epochs" {
                assert!(
                    errors
                        .iter()
                        .all(|m| m.starts_with("epochs line ") && !m.contains("header")),
                    "{name}/{file}: {errors:?}"
                );
            } else if name.starts_with("readings") {
                // Streams: a header accepted (their seeds hold fault rows on purpose).
                assert!(
                    errors
                        .iter()
                        .all(|m| m.starts_with("readings line ") && !m.contains("header")),
                    "{name}/{file}: {errors:?}"
                );
            } else if name == "reference" {
                // One of the two sensors' readers takes it.
                assert!(errors.len() <= 1, "{name}/{file}: {errors:?}");
            } else if name == "stored_reference" {
                assert!(errors.len() <= 1, "{name}/{file}: {errors:?}");
            } else {
                assert!(errors.is_empty(), "{name}/{file}: {errors:?}");
            }
            n += 1;
        }
        assert!(n > 0, "{name}: no valid seed");
    }
}

/// A name the file gives (a target id, a model, a key) is echoed in messages; one with
/// a line break or a control character (`"P\n01"` in JSON) must not break the message
/// over lines (found while writing the fuzz targets: a duplicate id echoed raw).
#[test]
fn a_name_with_a_line_break_keeps_the_message_on_one_line() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let good =
        std::fs::read_to_string(root.join("tests/data/rig-6-postures-noise-free.json")).unwrap();
    let bad = "P\n01\r\u{1b}[2J\u{7f}\u{85}\u{2028}";
    let mut cases: Vec<(String, String)> = Vec::new();
    let v: serde_json::Value = serde_json::from_str(&good).unwrap();
    // A duplicate target id, an unknown target, an unknown transmitter and sensor model.
    let mut dup = v.clone();
    dup["targets"][0]["id"] = bad.into();
    dup["targets"][1]["id"] = bad.into();
    cases.push(("duplicate id".into(), dup.to_string()));
    let mut unknown = v.clone();
    unknown["postures"][0]["observations"][0]["target"] = bad.into();
    cases.push(("unknown target".into(), unknown.to_string()));
    let mut model = v.clone();
    model["transmitter"]["model"] = bad.into();
    cases.push(("transmitter model".into(), model.to_string()));
    let mut sensor = v.clone();
    sensor["tilt_sensor"] = serde_json::json!({ "model": bad });
    cases.push(("tilt-sensor model".into(), sensor.to_string()));
    // A key repeated, a key unknown (as raw text: serde_json would merge them).
    let key = serde_json::to_string(bad).unwrap();
    cases.push((
        "repeated key".into(),
        good.replacen('{', &format!("{{{key}: 1, {key}: 2, "), 1),
    ));
    cases.push((
        "unknown key".into(),
        good.replacen('{', &format!("{{{key}: 1, "), 1),
    ));
    let stored =
        format!("{{\"version\": 1, \"kind\": {key}, \"rotation\": [[1,0,0],[0,1,0],[0,0,1]]}}");
    cases.push(("stored kind".into(), stored));
    for (case, text) in &cases {
        let mut messages = 0;
        for (name, read) in readers() {
            for m in read(text.as_bytes()) {
                check_message(&format!("{name} ({case})"), &m);
                assert!(
                    !m.contains(['\u{1b}', '\u{7f}', '\u{85}', '\u{2028}']),
                    "{name} ({case}): control character in {m:?}"
                );
                messages += 1;
            }
        }
        assert!(messages > 0, "{case}: refused by no reader");
    }
}
