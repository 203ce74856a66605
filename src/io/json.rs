//! JSON parsing that refuses a repeated key.
//!
//! serde_json (like most JSON parsers) keeps the last of two equal keys in an object
//! without a word, so `{ "offset": 0.003, …, "offset": 13.5 }` — an edit gone wrong, a
//! merge — reads as a plausible file with a wrong number in it. Every reader of the
//! crate parses through [`parse_checked`], which builds the [`Value`] itself (a
//! [`DeserializeSeed`] driven by serde_json's parser, so numbers are read exactly as
//! serde_json reads them) and refuses a key that appears twice in one object, naming
//! the object by its path (`transmitter, plane 1`, 1-based like every message) and the
//! key.

use serde::de::{DeserializeSeed, Error as _, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};
use std::cell::RefCell;
use std::fmt;

/// A key that appeared twice: the object's path and the key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct RepeatedKey {
    /// The object, as a path (`transmitter, plane 1`); empty for the top level.
    pub(crate) path: String,
    /// The key.
    pub(crate) key: String,
    /// Where (1-based line, column), as serde_json saw it.
    pub(crate) line: usize,
    /// Column.
    pub(crate) column: usize,
}

/// Why parsing failed.
#[derive(Debug)]
pub(crate) enum ParseError {
    /// Not JSON (serde_json's error, with its position).
    Syntax(serde_json::Error),
    /// Valid JSON with a repeated key.
    Repeated(RepeatedKey),
}

#[derive(Debug, Clone)]
enum Segment {
    Key(String),
    Index(usize),
}

/// The path as words: a key followed by an index becomes the key's singular and the
/// 1-based index (`postures`, 2 → `posture 3`); an index not under a key is `entry N`.
fn describe(path: &[Segment]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < path.len() {
        match (&path[k], path.get(k + 1)) {
            (Segment::Key(name), Some(Segment::Index(i))) => {
                let singular = match name.strip_suffix('s') {
                    Some(s) if !s.is_empty() => s,
                    _ => name.as_str(),
                };
                parts.push(format!("{singular} {}", i + 1));
                k += 2;
            }
            (Segment::Key(name), _) => {
                parts.push(name.clone());
                k += 1;
            }
            (Segment::Index(i), _) => {
                parts.push(format!("entry {}", i + 1));
                k += 1;
            }
        }
    }
    parts.join(", ")
}

struct Seed<'a> {
    path: &'a RefCell<Vec<Segment>>,
    repeated: &'a RefCell<Option<(String, String)>>,
}

impl<'de> DeserializeSeed<'de> for Seed<'_> {
    type Value = Value;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Seed<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        // JSON has no NaN or infinity: a parsed number is finite.
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_some<D: serde::Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        d.deserialize_any(self)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::new();
        loop {
            self.path.borrow_mut().push(Segment::Index(out.len()));
            let next = seq.next_element_seed(Seed {
                path: self.path,
                repeated: self.repeated,
            });
            self.path.borrow_mut().pop();
            match next? {
                Some(v) => out.push(v),
                None => break,
            }
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                let path = describe(&self.path.borrow());
                let msg = format!("key \"{key}\" appears twice");
                *self.repeated.borrow_mut() = Some((path, key));
                return Err(A::Error::custom(msg));
            }
            self.path.borrow_mut().push(Segment::Key(key.clone()));
            let v = map.next_value_seed(Seed {
                path: self.path,
                repeated: self.repeated,
            });
            self.path.borrow_mut().pop();
            out.insert(key, v?);
        }
        Ok(Value::Object(out))
    }
}

/// Parses JSON text into a [`Value`], refusing a key repeated within an object.
pub(crate) fn parse_checked(text: &str) -> Result<Value, ParseError> {
    let path = RefCell::new(Vec::new());
    let repeated = RefCell::new(None);
    let mut de = serde_json::Deserializer::from_str(text);
    let result = Seed {
        path: &path,
        repeated: &repeated,
    }
    .deserialize(&mut de)
    .and_then(|v| de.end().map(|()| v));
    match result {
        Ok(v) => Ok(v),
        Err(e) => match repeated.into_inner() {
            Some((path, key)) => Err(ParseError::Repeated(RepeatedKey {
                path,
                key,
                line: e.line(),
                column: e.column(),
            })),
            None => Err(ParseError::Syntax(e)),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_values_and_refused_repeats() {
        let text = r#"{ "a": [1, 2.5, -3, null, true, "x"], "b": { "c": 1e-300 } }"#;
        let ours = parse_checked(text).unwrap();
        let theirs: Value = serde_json::from_str(text).unwrap();
        assert_eq!(ours, theirs);
        let e = parse_checked(r#"{ "t": { "planes": [ {}, { "o": 1, "o": 2 } ] } }"#).unwrap_err();
        match e {
            ParseError::Repeated(r) => {
                assert_eq!(r.path, "t, plane 2");
                assert_eq!(r.key, "o");
                assert_eq!(r.line, 1);
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            parse_checked(r#"{ "a": 1, "a": 1 }"#),
            Err(ParseError::Repeated(RepeatedKey { ref path, .. })) if path.is_empty()
        ));
        assert!(matches!(
            parse_checked("[[{ \"k\": 0, \"k\": 0 }]]"),
            Err(ParseError::Repeated(RepeatedKey { ref path, .. })) if path == "entry 1, entry 1"
        ));
        assert!(matches!(
            parse_checked("{ \"a\": 1 } x"),
            Err(ParseError::Syntax(_))
        ));
        assert!(matches!(
            parse_checked("{ \"a\": "),
            Err(ParseError::Syntax(_))
        ));
        // Deep nesting is refused by serde_json's recursion limit, not a stack overflow.
        let deep = "[".repeat(100_000);
        assert!(matches!(parse_checked(&deep), Err(ParseError::Syntax(_))));
    }
}
