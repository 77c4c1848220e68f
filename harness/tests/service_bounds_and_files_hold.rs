//! The filter service's bounds and file handling (issue 32, defects 2, 3 and 7): a line longer
//! than the service reads is refused without being buffered (peak memory stays bounded), a request
//! of too many steps is refused, `save` never touches another file, a decision whose arithmetic
//! overflowed is an error instead of a `null` the schemas forbid, duplicate keys are refused, and
//! the version check agrees with the schema (`2.0` is 2).

use harness::protocol::{MAX_LINE_BYTES, MAX_STEPS};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

// The 50 MB line below is over the bound.
const _: () = assert!(MAX_LINE_BYTES < 50 << 20);

fn serve(input: &[u8], args: &[&str]) -> Vec<Value> {
    let mut child = Command::new(BIN)
        .arg("filter")
        .args(args)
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

/// The peak resident set of a process, from /proc (Linux), in bytes.
fn peak_rss(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[test]
fn a_line_longer_than_the_bound_is_refused_without_being_buffered() {
    let mut child = Command::new(BIN)
        .arg("filter")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("binary starts");
    let mut stdin = child.stdin.take().expect("stdin");
    let mut stdout = BufReader::new(child.stdout.take().expect("stdout"));
    // 50 MB of one line, written in pieces, then a valid request.
    let piece = vec![b'1'; 1 << 20];
    stdin.write_all(b"{\"op\":\"stats\",\"pad\":\"").unwrap();
    for _ in 0..50 {
        stdin.write_all(&piece).unwrap();
    }
    stdin.write_all(b"\"}\n{\"op\":\"stats\"}\n").unwrap();
    stdin.flush().unwrap();
    let mut first = String::new();
    stdout.read_line(&mut first).unwrap();
    let mut second = String::new();
    stdout.read_line(&mut second).unwrap();
    let peak = peak_rss(child.id());
    drop(stdin);
    assert!(child.wait().unwrap().success());
    let first: Value = serde_json::from_str(&first).unwrap();
    assert!(
        first["error"]
            .as_str()
            .unwrap()
            .contains("longer than the service reads"),
        "{first}"
    );
    assert_eq!(first["line"], 1);
    let second: Value = serde_json::from_str(&second).unwrap();
    assert_eq!(second["op"], "stats");
    if let Some(peak) = peak {
        assert!(peak <= 200 << 20, "peak RSS {} MB", peak >> 20);
    }
}

#[test]
fn a_request_of_too_many_steps_is_refused_and_the_service_goes_on() {
    let n = MAX_STEPS + 1;
    let states = vec!["[0]"; n].join(",");
    let actions = vec!["[0]"; n].join(",");
    let expert = vec!["true"; n].join(",");
    let line = format!(
        "{{\"op\":\"filter_episode\",\"states\":[{states}],\"actions\":[{actions}],\"expert\":[{expert}]}}\n{{\"op\":\"stats\"}}\n"
    );
    let out = serve(line.as_bytes(), &["--encoder", "context"]);
    assert!(
        out[0]["error"]
            .as_str()
            .unwrap()
            .contains("more than a request may carry"),
        "{}",
        out[0]
    );
    assert_eq!(out[1]["op"], "stats");
}

#[test]
fn save_never_touches_another_file_and_a_failed_save_leaves_nothing() {
    let dir = std::env::temp_dir().join(format!("cil-svc-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let target = dir.join("data.json");
    let neighbour = dir.join("data.partial");
    std::fs::write(&neighbour, "unrelated").unwrap();
    let sub = dir.join("a-directory");
    std::fs::create_dir_all(&sub).unwrap();
    let input = format!(
        "{}\n{}\n{}\n",
        r#"{"op":"insert","states":[[0]],"actions":[[1]],"embedding":[1,0]}"#,
        serde_json::json!({"op": "save", "path": target}),
        serde_json::json!({"op": "save", "path": sub}),
    );
    let out = serve(input.as_bytes(), &[]);
    assert_eq!(out[1]["ok"], true, "{}", out[1]);
    assert!(out[2]["error"].is_string(), "{}", out[2]);
    assert_eq!(std::fs::read_to_string(&neighbour).unwrap(), "unrelated");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["a-directory", "data.json", "data.partial"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every number in a response, recursively, is a number (never `null` where a float was).
fn no_null_numbers(v: &Value, path: &str) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                // The fields that are null on purpose: an absent reference or stored id, and
                // `actions` of a dropped block.
                if x.is_null()
                    && ["reference", "stored_as", "actions", "max_similarity"].contains(&k.as_str())
                {
                    continue;
                }
                assert!(!x.is_null(), "null at {path}.{k}");
                no_null_numbers(x, &format!("{path}.{k}"));
            }
        }
        Value::Array(a) => a.iter().for_each(|x| {
            assert!(!x.is_null(), "null in {path}");
            no_null_numbers(x, path)
        }),
        _ => {}
    }
}

#[test]
fn overflowing_inputs_are_an_error_never_a_null() {
    let big = 3.0e38f32;
    let mut input = String::new();
    for a in [big, -big] {
        input.push_str(
            &serde_json::json!({"op": "insert", "states": vec![[0.0]; 4], "actions": vec![[a]; 4], "embedding": [1.0, 0.0]})
                .to_string(),
        );
        input.push('\n');
    }
    for a in [-big, 0.5] {
        input.push_str(
            &serde_json::json!({"op": "decide", "states": vec![[0.0]; 4], "actions": vec![[a]; 4], "embedding": [1.0, 0.0]})
                .to_string(),
        );
        input.push('\n');
    }
    for (rule, set) in [
        ("paper", "rule.tau_sim=0.5"),
        ("consensus", "consensus.min_support=1"),
    ] {
        let out = serve(input.as_bytes(), &["--rule", rule, "--set", set]);
        for (i, r) in out.iter().enumerate() {
            if let Some(e) = r["error"].as_str() {
                assert!(e.contains("non-finite"), "{rule} line {i}: {e}");
            } else {
                no_null_numbers(r, &format!("{rule} line {i}"));
            }
        }
        assert!(
            out.iter().any(|r| r["error"]
                .as_str()
                .is_some_and(|e| e.contains("non-finite"))),
            "{rule}: no overflow reached a decision: {out:?}"
        );
    }
}

#[test]
fn duplicate_keys_are_refused_and_version_2_0_is_2() {
    let input = concat!(
        r#"{"op":"stats","op":"insert"}"#,
        "\n",
        r#"{"op":"stats","version":2.0}"#,
        "\n",
        r#"{"op":"stats","version":3}"#,
        "\n"
    );
    let out = serve(input.as_bytes(), &[]);
    assert!(
        out[0]["error"].as_str().unwrap().contains("duplicate key"),
        "{}",
        out[0]
    );
    assert_eq!(out[1]["op"], "stats", "{}", out[1]);
    assert!(
        out[2]["error"].as_str().unwrap().contains("version"),
        "{}",
        out[2]
    );
}
