//! The stale guard recomputes what it checks from the result's own content instead of trusting
//! the hashes stored in it: an edited `settings` body is stale even with the stored
//! `settings_hash` left alone, and an edited metric does not match the content digest the runner
//! wrote, so it is never reused. Results without a digest (written before it existed) are still
//! reused when their settings match. `report` refuses, unless told, results without a plan, of
//! several code versions, marked synthetic, and edited ones always (issue 32, defect 6).

mod support;

use serde_json::Value;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

/// One short real run (the lander, BC, one seed, a few gradient steps): results with settings.
const REAL: &str = r#"
experiment = "ablation"
name = "guard"
seeds = 1

[settings]
iterations = 2
steps_per_iteration = 300
eval_episodes = 2
bc_initial_steps = 40
bc_steps_per_iteration = 20
critic_initial_steps = 20
critic_steps_per_iteration = 10
encoder_steps = 10

[[grid]]
envs = ["lander"]
methods = ["bc"]
demos = [2]
demo_noise = ["none"]
feedback_noise = ["none"]
"#;

const SYNTHETIC: &str = r#"
experiment = "ablation"
name = "fixture"
seeds = 2

[[grid]]
envs = ["lander"]
methods = ["bc", "thrifty"]
demos = [10]
demo_noise = ["medium"]
feedback_noise = ["medium"]
"#;

fn scratch(tag: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{tag}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read(path: &Path) -> Value {
    serde_json::from_slice(&fs::read(path).unwrap()).unwrap()
}

fn write(path: &Path, v: &Value) {
    fs::write(path, serde_json::to_vec_pretty(v).unwrap()).unwrap();
}

#[test]
fn edited_settings_and_metrics_are_detected_on_reuse() {
    let dir = scratch("guard");
    fs::write(dir.join("real.toml"), REAL).unwrap();
    let args = [
        "reproduce",
        "--config",
        "real.toml",
        "--jobs",
        "1",
        "--profile",
        "quick",
        "--out",
        "out",
    ];
    let first = run(&dir, &args);
    assert!(first.status.success(), "{}", stderr(&first));
    let files = support::result_files(&dir.join("out/guard"));
    assert_eq!(files.len(), 1);
    let path = &files[0];
    let original = fs::read(path).unwrap();
    let r = read(path);
    let digest = r["provenance"]["result_digest"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(digest.len(), 16);
    assert_eq!(
        harness::experiment::result_digest(&r),
        digest,
        "the digest is over the file's content"
    );
    let again = run(&dir, &args);
    assert!(
        again.status.success() && stderr(&again).contains("1 already done"),
        "{}",
        stderr(&again)
    );

    // An edited metric: refused, even with --reuse-stale, and the file is named.
    let mut edited = r.clone();
    edited["success_rate"] = Value::from(1.0 - r["success_rate"].as_f64().unwrap());
    write(path, &edited);
    for extra in [&[][..], &["--reuse-stale"][..]] {
        let o = run(&dir, &[&args[..], extra].concat());
        assert!(!o.status.success(), "{extra:?}");
        let err = stderr(&o);
        assert!(
            err.contains("changed after their run")
                && err.contains(&*path.file_name().unwrap().to_string_lossy()),
            "{err}"
        );
    }
    assert_eq!(read(path), edited, "refused, not overwritten");

    // A result from before digests: its settings body is what is checked. Unedited: reused.
    let mut old = r.clone();
    old["provenance"]
        .as_object_mut()
        .unwrap()
        .remove("result_digest");
    write(path, &old);
    let o = run(&dir, &args);
    assert!(
        o.status.success() && stderr(&o).contains("1 already done"),
        "{}",
        stderr(&o)
    );
    // An edited settings body with the stored settings_hash left as it was: stale.
    let mut body = old.clone();
    let iterations = body["settings"]["iterations"].clone();
    assert!(
        iterations.is_u64(),
        "settings.iterations: {}",
        body["settings"]
    );
    body["settings"]["iterations"] = Value::from(iterations.as_u64().unwrap() + 5);
    assert_eq!(
        body["provenance"]["settings_hash"],
        r["provenance"]["settings_hash"]
    );
    write(path, &body);
    let o = run(&dir, &args);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("recomputed from the file's settings")
            && err.contains("first difference: iterations = 7 in the file, 2 now")
            && err.contains("different code, settings or learner"),
        "{err}"
    );
    // --reuse-stale still reuses a stale (not edited-against-its-digest) result.
    let o = run(&dir, &[&args[..], &["--reuse-stale"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));

    // The original bytes are reused again.
    fs::write(path, &original).unwrap();
    let o = run(&dir, &args);
    assert!(
        o.status.success() && stderr(&o).contains("1 already done"),
        "{}",
        stderr(&o)
    );
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn report_refuses_unplanned_mixed_synthetic_and_edited_results_unless_told() {
    let dir = scratch("refuse");
    fs::write(dir.join("fixture.toml"), SYNTHETIC).unwrap();
    let made = run(
        &dir,
        &[
            "reproduce",
            "--config",
            "fixture.toml",
            "--profile",
            "quick",
            "--out",
            "out",
            "--learner",
            "synthetic",
            "--synthetic-sleep-ms",
            "0",
        ],
    );
    assert!(made.status.success(), "{}", stderr(&made));
    let report = |extra: &[&str]| run(&dir, &[&["report", "out"][..], extra].concat());
    let written = || dir.join("out/report/report.md").exists();

    // Synthetic results: refused, then labelled.
    let o = report(&[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("marked synthetic") && stderr(&o).contains("--allow-synthetic"));
    assert!(!written(), "nothing written before refusing");
    let o = report(&["--allow-synthetic"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning: fixture: 4 result(s) marked synthetic"));
    let md = fs::read_to_string(dir.join("out/report/report.md")).unwrap();
    assert!(
        md.contains("## Result provenance") && md.contains("marked synthetic"),
        "{md}"
    );
    fs::remove_dir_all(dir.join("out/report")).unwrap();

    // Results of another commit mixed in: refused naming both versions, then labelled.
    let files = support::result_files(&dir.join("out/fixture"));
    let mut other = read(&files[0]);
    other["provenance"]["git_commit"] = Value::from("1111111111111111111111111111111111111111");
    write(&files[0], &other);
    let o = report(&["--allow-synthetic"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    // The versions are listed in hash order, so where the current commit falls depends on it
    // (and a dirty tree adds " (dirty)" after a hash).
    let other_count = err
        .split("1111111111111111111111111111111111111111")
        .nth(1)
        .and_then(|rest| rest.lines().next())
        .and_then(|line| line.split(',').next())
        .unwrap_or_default();
    assert!(
        err.contains("2 code versions: ") && other_count.trim_end().ends_with("(1)"),
        "{err}"
    );
    assert!(!written());
    let o = report(&["--allow-synthetic", "--allow-mixed-commits"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("the results come from 2 code versions"));
    assert!(fs::read_to_string(dir.join("out/report/report.md"))
        .unwrap()
        .contains("the results come from 2 code versions"));
    fs::remove_dir_all(dir.join("out/report")).unwrap();

    // An edited metric: refused whatever the flags.
    let mut edited = read(&files[1]);
    edited["success_rate"] = Value::from(0.999);
    write(&files[1], &edited);
    let all = [
        "--allow-synthetic",
        "--allow-mixed-commits",
        "--allow-unplanned",
    ];
    let o = report(&all);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("edited after its run")
            && stderr(&o).contains(&*files[1].file_name().unwrap().to_string_lossy()),
        "{}",
        stderr(&o)
    );
    assert!(!written());
    fs::remove_file(&files[1]).unwrap();

    // No plan.json: refused, then labelled.
    fs::remove_file(dir.join("out/fixture/plan.json")).unwrap();
    fs::rename(dir.join("out/fixture"), dir.join("out/ablation")).unwrap();
    let o = report(&["--allow-synthetic", "--allow-mixed-commits"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no plan.json"), "{}", stderr(&o));
    assert!(!written());
    let o = report(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("ablation: no plan.json"),
        "{}",
        stderr(&o)
    );
    let md = fs::read_to_string(dir.join("out/report/report.md")).unwrap();
    assert!(md.contains("| ablation | **no** |"), "{md}");
    let _ = fs::remove_dir_all(&dir);
}
