//! Nothing a client sends ends `consistency-il filter` except EOF, and a rejected request changes
//! nothing: invalid UTF-8, bad JSON and invalid requests get an error line (with the line number
//! and the request id) and the memory is exactly what the valid lines alone would have built.

use consistency_core::MemorySnapshot;
use harness::protocol::{FilterService, FilterSettings};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::Value;
use std::io::Write;
use std::process::{Command, Stdio};

fn serve_bytes(input: &[u8]) -> Vec<Value> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .arg("filter")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("binary starts");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input)
        .expect("write");
    let out = child.wait_with_output().expect("binary exits");
    assert!(out.status.success(), "exit status {:?}", out.status);
    String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .map(|l| serde_json::from_str(l).expect("every line is JSON"))
        .collect()
}

#[test]
fn invalid_utf8_is_answered_and_the_stream_goes_on() {
    let mut input = Vec::new();
    input.extend_from_slice(br#"{"op":"insert","states":[[0]],"actions":[[1]],"embedding":[1,0]}"#);
    input.push(b'\n');
    input.extend_from_slice(b"{\"op\":\"stats\",\"x\":\"\xe9\"}\n");
    input.extend_from_slice(br#"{"op":"stats","id":"s-1"}"#);
    input.push(b'\n');
    let out = serve_bytes(&input);
    assert_eq!(out.len(), 3, "{out:?}");
    assert!(out[1]["error"].as_str().unwrap().contains("UTF-8"));
    assert_eq!(out[1]["line"], 2);
    assert_eq!(out[2]["memory_size"], 1, "state survived the bad line");
    assert_eq!(out[2]["id"], "s-1");
    assert_eq!(out[2]["version"], 2);
}

#[test]
fn a_rejected_first_request_does_not_fix_the_embedding_dimension() {
    let lines = [
        // Zero-norm, wrong-length and empty-memory requests are all rejected or decided aside...
        r#"{"op":"insert","states":[[0]],"actions":[[1]],"embedding":[0,0]}"#,
        r#"{"op":"decide","states":[[0]],"actions":[[1]],"embedding":[1,0]}"#,
        // ...so a 3-D memory can still be started.
        r#"{"op":"insert","states":[[0]],"actions":[[1]],"embedding":[1,0,0],"id":7}"#,
        r#"{"op":"decide","states":[[0]],"actions":[[1]],"embedding":[1,0,0]}"#,
    ];
    let out = serve_bytes(lines.join("\n").as_bytes());
    assert!(out[0].get("error").is_some(), "{:?}", out[0]);
    assert_eq!(out[1]["decision"], "keep", "{:?}", out[1]);
    assert_eq!(out[2]["ok"], true, "{:?}", out[2]);
    assert_eq!(out[2]["id"], 7);
    assert_eq!(out[3]["decision"], "keep", "{:?}", out[3]);
    assert!(out[3]["evidence"]["max_similarity"].as_f64().unwrap() > 0.99);
}

/// One random request line: valid inserts/decides/stats, or one of many ways to be invalid.
fn random_line(rng: &mut StdRng) -> (Vec<u8>, bool) {
    let l = rng.random_range(1..4);
    let row = |rng: &mut StdRng, n: usize| -> String {
        let v: Vec<String> = (0..n)
            .map(|_| format!("{:.3}", rng.random_range(-1.0f32..1.0)))
            .collect();
        format!("[{}]", v.join(","))
    };
    let states: Vec<String> = (0..l).map(|_| row(rng, 2)).collect();
    let actions: Vec<String> = (0..l).map(|_| row(rng, 1)).collect();
    let emb = format!(
        "[{:.3},{:.3},1]",
        rng.random_range(-1.0f32..1.0),
        rng.random_range(-1.0f32..1.0)
    );
    let body = format!(
        r#""states":[{}],"actions":[{}],"embedding":{emb}"#,
        states.join(","),
        actions.join(",")
    );
    match rng.random_range(0..10) {
        0..=2 => (format!(r#"{{"op":"insert",{body}}}"#).into_bytes(), true),
        3..=4 => (
            format!(
                r#"{{"op":"decide",{body},"admit":true,"id":{}}}"#,
                rng.random_range(0..99)
            )
            .into_bytes(),
            true,
        ),
        5 => (br#"{"op":"stats"}"#.to_vec(), true),
        6 => (b"{\"op\":\"insert\",\xff\xfe}".to_vec(), false),
        7 => (
            format!(r#"{{"op":"insert",{body},"bogus":1}}"#).into_bytes(),
            false,
        ),
        8 => (
            br#"{"op":"insert","states":[[0]],"actions":[[1]],"embedding":[0,0,0]}"#.to_vec(),
            false,
        ),
        _ => (b"not json at all".to_vec(), false),
    }
}

#[test]
fn ten_thousand_mixed_lines_leave_the_memory_the_valid_lines_build() {
    let mut rng = StdRng::seed_from_u64(13);
    let lines: Vec<(Vec<u8>, bool)> = (0..10_000).map(|_| random_line(&mut rng)).collect();
    let mut all = FilterService::new(FilterSettings::default()).unwrap();
    let mut valid = FilterService::new(FilterSettings::default()).unwrap();
    let feed = |svc: &mut FilterService, lines: &mut dyn Iterator<Item = &Vec<u8>>| {
        let mut input = Vec::new();
        for l in lines {
            input.extend_from_slice(l);
            input.push(b'\n');
        }
        let mut out = Vec::new();
        svc.serve(&input[..], &mut out).unwrap();
        String::from_utf8(out).unwrap()
    };
    let out_all = feed(&mut all, &mut lines.iter().map(|(l, _)| l));
    let out_valid = feed(
        &mut valid,
        &mut lines.iter().filter(|(_, v)| *v).map(|(l, _)| l),
    );
    assert_eq!(out_all.lines().count(), 10_000, "one answer per line");
    let errors = out_all.lines().filter(|l| l.contains("\"error\"")).count();
    let invalid = lines.iter().filter(|(_, v)| !v).count();
    assert_eq!(errors, invalid, "exactly the invalid lines are errors");
    assert_eq!(
        out_valid
            .lines()
            .filter(|l| l.contains("\"error\""))
            .count(),
        0
    );
    let snap = |s: &FilterService| MemorySnapshot::from(s.memory().expect("memory exists"));
    let (a, v) = (snap(&all), snap(&valid));
    assert!(!v.entries.is_empty());
    assert!(
        a == v,
        "memories differ: {} vs {} entries",
        a.entries.len(),
        v.entries.len()
    );
}
