//! The service's bounds, in one place, and the input and output helpers that enforce them: a
//! bounded line reader, a JSON parser that refuses duplicate keys, a check that every number of a
//! response is finite, and an atomic save that touches no other file.
//!
//! Memory use of the service is bounded by `MAX_LINE_BYTES` of input buffer, the parsed request
//! (at most [`MAX_STEPS`] steps of at most [`MAX_WIDTH`] values in each of states, actions and
//! contexts) with its response, plus the memory: `capacity` segments of 2 · `segment_len` − 1
//! steps at most each (unbounded without a `capacity`).

use consistency_core::Decision;
use serde::de::{self, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};
use std::collections::HashSet;
use std::fmt;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// The longest request line the service reads (8 MiB); a longer line is answered with an error
/// and skipped without being buffered. Parsed, a line of numbers takes about ten times its size.
pub const MAX_LINE_BYTES: usize = 8 << 20;

/// The most steps one request may carry (50,000).
pub const MAX_STEPS: usize = 50_000;

/// The most values in one row of states, actions or contexts, and in an embedding (4,096).
pub const MAX_WIDTH: usize = 4096;

/// One line of input: its bytes (without the line end), or the count of bytes of a line longer
/// than [`MAX_LINE_BYTES`] (read and dropped). `None` at the end of the input.
pub(crate) enum Line {
    Text(Vec<u8>),
    TooLong(usize),
}

/// Reads one line of at most `max` bytes into `buf`; a longer line is consumed to its end
/// without being kept.
pub(crate) fn read_line(
    input: &mut impl BufRead,
    buf: &mut Vec<u8>,
    max: usize,
) -> std::io::Result<Option<Line>> {
    buf.clear();
    let mut total = 0usize;
    let mut read_any = false;
    loop {
        let chunk = input.fill_buf()?;
        if chunk.is_empty() {
            return Ok(match (read_any, total > max) {
                (false, _) => None,
                (true, true) => Some(Line::TooLong(total)),
                (true, false) => Some(Line::Text(std::mem::take(buf))),
            });
        }
        read_any = true;
        let (part, done) = match chunk.iter().position(|&b| b == b'\n') {
            Some(i) => (&chunk[..i], Some(i + 1)),
            None => (chunk, None),
        };
        total += part.len();
        if total <= max {
            buf.extend_from_slice(part);
        } else {
            buf.clear();
        }
        let used = done.unwrap_or(chunk.len());
        input.consume(used);
        if done.is_some() {
            return Ok(Some(if total > max {
                Line::TooLong(total)
            } else {
                Line::Text(std::mem::take(buf))
            }));
        }
    }
}

/// Parses JSON text into a value, refusing an object with the same key twice (serde_json keeps
/// the last one silently).
pub(crate) fn parse_json(text: &str) -> Result<Value, String> {
    let mut de = serde_json::Deserializer::from_str(text);
    let v = UniqueKeys.deserialize(&mut de).map_err(|e| e.to_string())?;
    de.end().map_err(|e| e.to_string())?;
    Ok(v)
}

struct UniqueKeys;

impl<'de> DeserializeSeed<'de> for UniqueKeys {
    type Value = Value;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for UniqueKeys {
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
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Value, E> {
        serde_json::Number::from_f64(v)
            .map(Value::Number)
            .ok_or_else(|| E::custom(format!("{v} is not a finite number")))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_string()))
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
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
        while let Some(v) = seq.next_element_seed(UniqueKeys)? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        let mut seen = HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            if !seen.insert(key.clone()) {
                return Err(de::Error::custom(format!("duplicate key {key:?}")));
            }
            let v = map.next_value_seed(UniqueKeys)?;
            out.insert(key, v);
        }
        Ok(Value::Object(out))
    }
}

/// The name of the first field of `decision` that holds a non-finite number (inputs near
/// ±3.4e38 can overflow the rule's f32 distances), so that the service answers a clear error
/// instead of the `null` that JSON would write for it.
pub(crate) fn first_non_finite(decision: &Decision) -> Option<&'static str> {
    let e = decision.evidence();
    let bad = |v: &[f32]| v.iter().any(|x| !x.is_finite());
    if e.max_similarity.is_some_and(|s| !s.is_finite()) {
        return Some("evidence.max_similarity");
    }
    if !e.conflict_fraction.is_finite() {
        return Some("evidence.conflict_fraction");
    }
    for n in &e.neighbours {
        for (what, v) in [
            ("evidence.neighbours.similarity", n.similarity),
            ("evidence.neighbours.action_gap", n.action_gap),
            ("evidence.neighbours.reward_gap", n.reward_gap),
        ] {
            if !v.is_finite() {
                return Some(what);
            }
        }
    }
    for (what, v) in [
        ("evidence.step_gaps", &e.step_gaps),
        ("evidence.step_thresholds", &e.step_thresholds),
        ("evidence.consensus", &e.consensus),
        ("evidence.step_expected", &e.step_expected),
        ("evidence.step_weights", &e.step_weights),
    ] {
        if bad(v) {
            return Some(what);
        }
    }
    match decision {
        Decision::Correct { replacement, .. } if bad(replacement) => Some("replacement"),
        Decision::Requery { proposal, .. } if bad(proposal) => Some("proposal"),
        _ => None,
    }
}

/// Writes `bytes` to `path` atomically: into a new file beside it with a name no other file has
/// (created with `create_new`, so nothing existing is ever overwritten or removed), synced, then
/// renamed over `path`. On any failure the temporary file is removed; no other file is touched.
pub(crate) fn save_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut attempt = 0u32;
    let (tmp, mut file) = loop {
        let tmp = dir.join(format!(
            ".{name}.{}.{}.tmp",
            std::process::id(),
            unique_suffix(attempt)
        ));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 100 => {
                attempt += 1;
            }
            Err(e) => return Err(e),
        }
    };
    let written = file
        .write_all(bytes)
        .and_then(|()| file.sync_all())
        .and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

fn unique_suffix(attempt: u32) -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!(
        "{nanos:x}{:x}{attempt}",
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_lines_are_skipped_without_being_kept_and_the_next_line_reads() {
        let data = format!("{}\n{{\"op\":\"stats\"}}\nlast", "x".repeat(100));
        let mut input = std::io::BufReader::with_capacity(7, data.as_bytes());
        let mut buf = Vec::new();
        assert!(matches!(
            read_line(&mut input, &mut buf, 10).unwrap(),
            Some(Line::TooLong(100))
        ));
        assert!(buf.len() <= 10);
        match read_line(&mut input, &mut buf, 50).unwrap() {
            Some(Line::Text(t)) => assert_eq!(t, b"{\"op\":\"stats\"}"),
            _ => panic!("the next line"),
        }
        match read_line(&mut input, &mut buf, 50).unwrap() {
            Some(Line::Text(t)) => assert_eq!(t, b"last"),
            _ => panic!("a last line without a newline"),
        }
        assert!(read_line(&mut input, &mut buf, 50).unwrap().is_none());
    }

    #[test]
    fn duplicate_keys_are_refused_at_any_depth() {
        assert!(parse_json(r#"{"a":1,"b":{"c":[1,{"d":2}]}}"#).is_ok());
        let e = parse_json(r#"{"op":"stats","op":"save"}"#).unwrap_err();
        assert!(e.contains("duplicate key \"op\""), "{e}");
        assert!(parse_json(r#"{"a":[{"x":1,"x":2}]}"#).is_err());
        assert!(parse_json(r#"{"a":1} trailing"#).is_err());
        assert_eq!(parse_json("2.0").unwrap(), serde_json::json!(2.0));
    }

    #[test]
    fn save_writes_atomically_and_touches_no_other_file() {
        let dir = std::env::temp_dir().join(format!("cil-save-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("data.json");
        let neighbour = dir.join("data.partial");
        std::fs::write(&neighbour, "keep me").unwrap();
        save_atomically(&target, b"first").unwrap();
        save_atomically(&target, b"second").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"second");
        assert_eq!(std::fs::read_to_string(&neighbour).unwrap(), "keep me");
        // A failed save (the target is a directory) leaves nothing behind.
        let sub = dir.join("sub");
        std::fs::create_dir_all(&sub).unwrap();
        assert!(save_atomically(&sub, b"x").is_err());
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["data.json", "data.partial", "sub"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
