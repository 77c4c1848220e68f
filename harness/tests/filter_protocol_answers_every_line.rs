//! `consistency-il filter` answers the JSON Lines protocol, one response per request, errors inline.

use serde_json::Value;
use std::io::Write;
use std::process::{Command, Stdio};

fn serve(args: &[&str], input: &str) -> Vec<Value> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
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
        .write_all(input.as_bytes())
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
fn decisions_evidence_and_actions_follow_the_rule() {
    let same = r#""states":[[0.5,1],[0.5,1],[0.5,1],[0.5,1],[0.5,1],[0.5,1],[0.5,1],[0.5,1]]"#;
    let input = [
        format!(r#"{{"op":"insert",{same},"actions":[[1],[1],[1],[1],[1],[1],[1],[1]]}}"#),
        // One outlier in eight steps: corrected to the reference.
        format!(r#"{{"op":"decide",{same},"actions":[[1],[1],[1],[-1],[1],[1],[1],[1]]}}"#),
        // Jitter on every step with the same mean: requery, proposal substituted.
        format!(r#"{{"op":"decide",{same},"actions":[[0.5],[1.5],[0.5],[1.5],[0.5],[1.5],[0.5],[1.5]]}}"#),
        // A whole block far away: discarded.
        format!(r#"{{"op":"decide",{same},"actions":[[-1],[-1],[-1],[-1],[-1],[-1],[-1],[-1]]}}"#),
        // Consistent: kept, and stored because admit is set.
        format!(r#"{{"op":"decide",{same},"actions":[[1],[1],[1],[1],[1],[1],[1],[1]],"admit":true}}"#),
        r#"{"op":"stats"}"#.to_string(),
    ]
    .join("\n");
    let out = serve(
        &[
            "--rule",
            "paper",
            "--encoder",
            "mean-pool",
            "--set",
            "rule.tau_sim=0.9",
            "--set",
            "rule.tau_a=0.3",
            "--set",
            "rule.rho=0.25",
        ],
        &input,
    );
    assert_eq!(out.len(), 6);
    assert_eq!(out[0]["stored_as"], 0);
    assert_eq!(out[1]["decision"], "correct");
    assert_eq!(out[1]["steps"], serde_json::json!([3]));
    assert_eq!(out[1]["steps_changed"], serde_json::json!([3]));
    assert_eq!(out[1]["actions"][3][0], 1.0);
    assert_eq!(out[2]["decision"], "requery");
    assert_eq!(out[2]["outcome"], "requery_substituted");
    assert!(out[2]["actions"]
        .as_array()
        .unwrap()
        .iter()
        .all(|a| a[0] == 1.0));
    assert_eq!(out[3]["decision"], "discard");
    assert_eq!(out[3]["evidence"]["conflict_fraction"], 1.0);
    assert!(out[3]["actions"].is_null());
    assert_eq!(out[4]["decision"], "keep");
    assert_eq!(out[4]["reason"], "consistent");
    assert_eq!(out[4]["stored_as"], 1);
    assert_eq!(out[5]["memory_size"], 2);
    assert_eq!(out[5]["decisions"]["correct"], 1);
}

#[test]
fn bad_lines_get_error_lines_and_the_stream_goes_on() {
    let input = [
        "this is not json",
        r#"{"op":"fly"}"#,
        r#"{"op":"insert","states":[[0.0]],"actions":[[1.0]],"embedding":[1.0, 0.0]}"#,
        r#"{"op":"insert","states":[[0.0]],"actions":[[1.0]],"embedding":[0.0, 0.0]}"#,
        r#"{"op":"decide","states":[[0.0],[1.0]],"actions":[[1.0]],"embedding":[1.0, 0.0]}"#,
        r#"{"op":"decide","states":[[0.0]],"actions":[[1.0]],"embedding":[1.0, 0.0, 2.0]}"#,
        r#"{"op":"decide","states":[[0.0]],"actions":[[1.0]]}"#,
        r#"{"op":"decide","states":[[0.0]],"actions":[[1.0]],"embedding":[1.0, 0.0],"extra":1}"#,
        r#"{"op":"decide","states":[[0.0]],"actions":[[1.0]],"embedding":[1.0, 0.0]}"#,
    ]
    .join("\n");
    let out = serve(&[], &input);
    assert_eq!(out.len(), 9);
    for (i, line) in out.iter().enumerate() {
        let is_error = line.get("error").is_some();
        let expected_error = !matches!(i, 2 | 8);
        assert_eq!(is_error, expected_error, "line {i}: {line}");
    }
    assert!(out[3]["error"].as_str().unwrap().contains("zero norm"));
    assert!(out[6]["error"].as_str().unwrap().contains("embedding"));
    assert_eq!(out[8]["decision"], "keep");
}

#[test]
fn unknown_settings_keys_are_rejected() {
    let dir = std::env::temp_dir().join(format!("cil-filter-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "admission = \"consistency\"\ntau_sim = 0.5\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .args(["filter", "--config"])
        .arg(&bad)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("tau_sim"));
    let good = dir.join("good.toml");
    // Tables may be partial: the unnamed thresholds keep their defaults.
    std::fs::write(&good, "admission = \"similarity\"\n[rule]\ntau_sim = 0.5\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .args(["filter", "--config"])
        .arg(&good)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(out.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}
