//! Careless or hostile inputs get a clear error at once, not an abort or a failure after the work:
//! counts that cannot fit in memory, an `--out` that cannot be written, a zero step budget, empty or
//! corrupt result folders, and zero-mean states for the mean-pool encoder.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

fn cil(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn huge_counts_are_rejected_with_the_limit() {
    let o = cil(&[
        "run",
        "--env",
        "lander",
        "--method",
        "bc",
        "--demos",
        "1000000000000",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("at most 100000"), "{}", stderr(&o));
    let o = cil(&["env", "lander", "--episodes", "1000000000000"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("at most 10000000"), "{}", stderr(&o));
    let dir = scratch("huge");
    let cfg = dir.join("huge.toml");
    fs::write(
        &cfg,
        "experiment = \"demo-count\"\n[[grid]]\nenvs = [\"lander\"]\nmethods = [\"bc\"]\ndemos = [1, 1000000000000]\ndemo_noise = [\"medium\"]\nfeedback_noise = [\"medium\"]\n",
    )
    .unwrap();
    let o = Command::new(BIN)
        .args(["reproduce", "--config"])
        .arg(&cfg)
        .args(["--learner", "synthetic", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("at most 100000"), "{}", stderr(&o));
    assert!(
        !dir.join("out").exists(),
        "rejected before any run or manifest"
    );
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn a_zero_step_budget_and_an_unwritable_out_fail_before_the_run() {
    let o = cil(&[
        "run",
        "--env",
        "lander",
        "--method",
        "thrifty",
        "--set",
        "steps_per_iteration=0",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("steps_per_iteration"), "{}", stderr(&o));
    let missing = std::env::temp_dir().join(format!("no-such-dir-{}/r.json", std::process::id()));
    let o = Command::new(BIN)
        .args(["run", "--env", "lander", "--method", "bc", "--out"])
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("does not exist"), "{err}");
    assert!(!err.contains("success"), "failed before running: {err}");
}

#[test]
fn report_refuses_empty_folders_and_corrupt_plans_without_writing() {
    let dir = scratch("emptyreport");
    let o = Command::new(BIN).arg("report").arg(&dir).output().unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("nothing to report"), "{}", stderr(&o));
    assert!(!dir.join("report").exists());
    fs::create_dir_all(dir.join("ablation")).unwrap();
    fs::write(dir.join("ablation/plan.json"), "{ not a plan").unwrap();
    let o = Command::new(BIN).arg("report").arg(&dir).output().unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("not a valid plan"), "{}", stderr(&o));
    assert!(!dir.join("report").exists());
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn mean_pool_embeds_states_that_average_to_zero() {
    let mut svc = harness::protocol::FilterService::new(
        harness::protocol::FilterSettings::default()
            .with_pairs(&["encoder=mean-pool"])
            .unwrap(),
    )
    .unwrap();
    let r = svc.handle_line(r#"{"op":"insert","states":[[1,-1],[-1,1]],"actions":[[0.5],[0.5]]}"#);
    assert!(r.contains("\"ok\":true"), "{r}");
}

#[test]
fn filter_thresholds_take_negative_values_through_set() {
    let o = Command::new(BIN)
        .args(["filter", "--rule", "paper", "--set", "rule.tau_sim=-0.5"])
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = Command::new(BIN)
        .args(["filter", "--rule", "paper", "--set", "rule.tau_sim=-1.5"])
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("tau_sim"), "{}", stderr(&o));
    // A threshold of a rule that is not in use would be ignored: refused, naming it.
    let o = Command::new(BIN)
        .args(["filter", "--set", "rule.tau_sim=-0.5"])
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("rule.tau_sim"), "{}", stderr(&o));
    let o = Command::new(BIN)
        .args(["filter", "--rule", "paper", "--set", "consensus.radius=0.8"])
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("consensus.radius"), "{}", stderr(&o));
}
