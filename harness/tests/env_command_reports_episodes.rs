//! `consistency-il env` runs episodes and reports them (text or JSON); unknown or missing
//! environments are errors.

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .args(args)
        .output()
        .expect("binary runs")
}

#[test]
fn json_report_has_the_documented_fields() {
    let out = run(&[
        "env",
        "lander",
        "--policy",
        "expert",
        "--episodes",
        "3",
        "--seed",
        "7",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for key in [
        "success_rate",
        "mean_return",
        "median_return",
        "mean_length",
        "steps_per_second",
        "episodes",
    ] {
        assert!(v[key].is_number(), "missing {key}: {v}");
    }
    assert_eq!(v["episodes"], 3);
    assert_eq!(v["seed"], 7);
    assert_eq!(v["env"], "lander");
    assert_eq!(v["policy"], "expert");
    let returns: Vec<f64> = v["returns"]
        .as_array()
        .expect("returns")
        .iter()
        .filter_map(|r| r.as_f64())
        .collect();
    assert_eq!(returns.len(), 3);
    let mean = returns.iter().sum::<f64>() / 3.0;
    assert!((mean - v["mean_return"].as_f64().expect("number")).abs() < 1e-9);
}

#[test]
fn same_command_twice_gives_the_same_returns() {
    let args = [
        "env",
        "lander",
        "--policy",
        "random",
        "--episodes",
        "4",
        "--seed",
        "11",
        "--json",
    ];
    let a: serde_json::Value = serde_json::from_slice(&run(&args).stdout).expect("JSON");
    let b: serde_json::Value = serde_json::from_slice(&run(&args).stdout).expect("JSON");
    assert_eq!(a["returns"], b["returns"]);
    assert_eq!(a["lengths"], b["lengths"]);
}

#[test]
fn text_report_and_errors() {
    let out = run(&["env", "lander", "--episodes", "2"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("success rate") && text.contains("steps per second"),
        "{text}"
    );

    let unknown = run(&["env", "cartpole"]);
    assert!(!unknown.status.success());
    let zero = run(&["env", "lander", "--episodes", "0"]);
    assert!(!zero.status.success());
    assert!(String::from_utf8_lossy(&zero.stderr).contains("at least one episode"));
}
