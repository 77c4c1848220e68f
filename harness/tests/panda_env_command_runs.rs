//! `consistency-il env panda` runs the Panda environment with its expert or random actions.

use std::process::Command;

fn report(policy: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .args([
            "env",
            "panda",
            "--policy",
            policy,
            "--episodes",
            "4",
            "--seed",
            "3",
            "--json",
        ])
        .output()
        .expect("binary runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn the_env_command_runs_panda_with_the_expert_and_random_actions() {
    let expert = report("expert");
    assert_eq!(expert["env"], "panda");
    assert_eq!(expert["episodes"], 4);
    assert!(
        expert["success_rate"].as_f64().expect("number") >= 0.75,
        "{expert}"
    );
    let mean_len = expert["mean_length"].as_f64().expect("number");
    assert!(mean_len > 1.0 && mean_len < 50.0, "{expert}");
    let random = report("random");
    assert_eq!(random["policy"], "random");
    assert!(
        random["mean_length"].as_f64().expect("number") > mean_len,
        "{random}"
    );
    // Same command, same returns.
    assert_eq!(report("expert")["returns"], expert["returns"]);
}
