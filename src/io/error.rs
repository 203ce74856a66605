use thiserror::Error;

/// Errors of the file formats: one message that names the item and the reason.
///
/// Item indices in messages are **1-based** (posture 1 is the first posture of the
/// file, "transmitter plane 2" the second plane), as a person counts entries in a file;
/// target ids are quoted as written (`target "P07"`).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum IoError {
    /// The file could not be read or written.
    #[error("{path}: {reason}")]
    File {
        /// The path.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
    /// The text is not JSON (or a number is out of range).
    #[error("{what}: JSON syntax error at line {line}, column {column}: {reason}")]
    Syntax {
        /// Which document ("dataset", "truth", "calibration", "reference", …).
        what: &'static str,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde_json's reason.
        reason: String,
    },
    /// Two paths (outputs, or an output and an input) name the same file.
    #[error("{first} and {second} name the same file")]
    SameFile {
        /// The first, with its label (`--out data.json`).
        first: String,
        /// The second, with its label.
        second: String,
    },
    /// A dataset of a model the original reader ([`read_dataset`](super::read_dataset):
    /// two flat fans, an inclinometer) does not take, refused before the rest is read:
    /// [`read_any_dataset`](super::read_any_dataset) reads it
    /// ([`doc::formats`, "Other models"](crate::doc::formats#other-models)). Each field is `Some` where the file departs from the original format.
    #[error("{}", other_model_message(.transmitter.as_deref(), *.planes, .tilt_sensor.as_deref()))]
    OtherModel {
        /// The transmitter model the file names where it is not the original two flat
        /// fans: `"lighthouse-v2"`, or `"fan-plane"` with another number of planes.
        transmitter: Option<String>,
        /// The number of planes of a `"fan-plane"` transmitter that has not two.
        planes: Option<usize>,
        /// The tilt-sensor model the file names where it is not the inclinometer
        /// (`"accelerometer"`).
        tilt_sensor: Option<String>,
    },
    /// A well-formed document with an item that is missing, of the wrong type or
    /// invalid.
    #[error("{item}: {reason}")]
    Invalid {
        /// The item (`posture 3, observation 2`, `target "P07"`, …).
        item: String,
        /// Why it was refused.
        reason: String,
    },
}

impl IoError {
    pub(crate) fn invalid(item: impl Into<String>, reason: impl Into<String>) -> Self {
        IoError::Invalid {
            item: one_line(item.into()),
            reason: one_line(reason.into()),
        }
    }

    /// A serde error (from a [`serde_json::Value`]) attributed to an item, with serde's
    /// wording made file-oriented ("missing key", "expected a number").
    pub(crate) fn serde(item: impl Into<String>, e: &serde_json::Error) -> Self {
        Self::invalid(item, humanize(&e.to_string()))
    }

    pub(crate) fn syntax(what: &'static str, e: &serde_json::Error) -> Self {
        let full = e.to_string();
        // serde_json appends " at line L column C"; keep only the reason.
        let reason = match full.rfind(" at line ") {
            Some(k) => full[..k].to_string(),
            None => full,
        };
        IoError::Syntax {
            what,
            line: e.line(),
            column: e.column(),
            reason,
        }
    }

    pub(crate) fn file(path: &std::path::Path, e: &std::io::Error) -> Self {
        IoError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        }
    }
}

/// The one line of [`IoError::OtherModel`]: the transmitter's departure first, as the
/// file lists it.
fn other_model_message(
    transmitter: Option<&str>,
    planes: Option<usize>,
    tilt_sensor: Option<&str>,
) -> String {
    let first = match (transmitter, planes) {
        (_, Some(n)) => {
            format!("transmitter: {n} planes given, exactly 2 needed in the original format")
        }
        (Some(m), None) => {
            format!("transmitter: model \"{m}\" is not the original format (two fan planes)")
        }
        (None, None) => String::new(),
    };
    let tilt = match (first.is_empty(), tilt_sensor) {
        (true, Some(t)) => {
            format!("tilt_sensor: model \"{t}\" is not the original format (an inclinometer)")
        }
        (false, Some(t)) => format!(", nor is tilt_sensor model \"{t}\" (an inclinometer)"),
        (_, None) => String::new(),
    };
    one_line(format!("{first}{tilt}; read it with read_any_dataset"))
}

/// A message that echoes text of the file (a target id, a model, a key) kept on one
/// line: line breaks and other control characters (and U+2028, U+2029) written as
/// escapes (`\n`, `\u{1b}`), so that a hostile name cannot break a message over lines
/// or send a terminal its controls.
pub(crate) fn one_line(s: String) -> String {
    let bad = |c: char| c.is_control() || matches!(c, '\u{2028}' | '\u{2029}');
    if !s.contains(bad) {
        return s;
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if bad(c) => out.extend(c.escape_unicode()),
            c => out.push(c),
        }
    }
    out
}

/// serde's messages in the words of a file format.
fn humanize(msg: &str) -> String {
    let mut m = msg.to_string();
    if let Some(rest) = m.strip_prefix("missing field `") {
        if let Some(name) = rest.strip_suffix('`') {
            return format!("missing key \"{name}\"");
        }
    }
    if let Some(k) = m.find("expected struct ") {
        m.truncate(k);
        m.push_str("expected an object");
    }
    for (from, to) in [
        ("expected f64", "expected a number"),
        ("expected a sequence", "expected an array"),
        ("expected a tuple", "expected an array"),
    ] {
        m = m.replace(from, to);
    }
    m
}
