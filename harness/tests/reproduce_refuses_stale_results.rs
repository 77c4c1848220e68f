//! Every result records which code, settings and learner made it, and `reproduce` refuses to
//! reuse a result made by other code unless told `--reuse-stale` (the real binary, with the
//! synthetic learner).

mod support;

use serde_json::Value;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

const CONFIG: &str = r#"
experiment = "ablation"
name = "stale"
seeds = 2

[[grid]]
envs = ["lander"]
methods = ["bc", "thrifty"]
demos = [10]
demo_noise = ["medium"]
feedback_noise = ["medium"]
"#;

fn scratch() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("stale-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    fs::write(dir.join("stale.toml"), CONFIG).unwrap();
    dir
}

fn reproduce(dir: &Path, extra: &[&str]) -> Output {
    Command::new(BIN)
        .args(["reproduce", "--config"])
        .arg(dir.join("stale.toml"))
        .args(["--jobs", "1", "--profile", "quick", "--out"])
        .arg(dir.join("out"))
        .args(["--learner", "synthetic", "--synthetic-sleep-ms", "0"])
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn results_made_by_other_code_are_not_reused_silently() {
    let dir = scratch();
    assert!(reproduce(&dir, &[]).status.success());
    let files = support::result_files(&dir.join("out/stale"));
    assert_eq!(files.len(), 4);
    // Provenance is recorded.
    let mut r: Value = serde_json::from_slice(&fs::read(&files[0]).unwrap()).unwrap();
    let p = &r["provenance"];
    assert_eq!(p["crate_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(p["learner"], "synthetic");
    assert_eq!(p["settings_hash"].as_str().unwrap().len(), 16);
    // A rerun with the same binary reuses everything.
    let again = reproduce(&dir, &[]);
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("4 already done"));
    // The same file as if another commit had made it: refused, and the file is named.
    r["provenance"]["git_commit"] = Value::from("0000000000000000000000000000000000000000");
    fs::write(&files[0], serde_json::to_vec(&r).unwrap()).unwrap();
    let refused = reproduce(&dir, &[]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("different code"), "{err}");
    assert!(
        err.contains(&files[0].file_name().unwrap().to_string_lossy().to_string()),
        "{err}"
    );
    // Told to, it reuses the stale file and rewrites nothing.
    let reused = reproduce(&dir, &["--reuse-stale"]);
    assert!(reused.status.success());
    let kept: Value = serde_json::from_slice(&fs::read(&files[0]).unwrap()).unwrap();
    assert_eq!(
        kept["provenance"]["git_commit"],
        "0000000000000000000000000000000000000000"
    );
    let _ = fs::remove_dir_all(&dir);
}
