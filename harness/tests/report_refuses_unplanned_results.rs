//! `report` refuses a result that is not in its folder's plan (here a paper-profile file dropped
//! into a quick folder), naming it and writing nothing, unless `--allow-unplanned`.

mod support;

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

fn run(args: &[&str], dir: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn a_foreign_result_is_refused_before_anything_is_written() {
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("unplanned-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    let synthetic = [
        "--learner",
        "synthetic",
        "--synthetic-sleep-ms",
        "0",
        "--jobs",
        "1",
    ];
    for (profile, out) in [("quick", "quick"), ("paper", "paper")] {
        let mut args = vec![
            "reproduce",
            "ablation",
            "--seeds",
            "1",
            "--profile",
            profile,
            "--out",
            out,
        ];
        args.extend(synthetic);
        assert!(run(&args, &dir).status.success());
    }
    let stranger = support::result_files(&dir.join("paper/ablation"))[0].clone();
    let dropped = dir
        .join("quick/ablation")
        .join(stranger.file_name().unwrap());
    fs::copy(&stranger, &dropped).unwrap();
    let refused = run(&["report", "quick"], &dir);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains(&*dropped.file_name().unwrap().to_string_lossy()),
        "{err}"
    );
    assert!(
        !dir.join("quick/report").exists(),
        "nothing written before refusing"
    );
    let allowed = run(
        &["report", "quick", "--allow-unplanned", "--allow-synthetic"],
        &dir,
    );
    assert!(
        allowed.status.success(),
        "{}",
        String::from_utf8_lossy(&allowed.stderr)
    );
    assert!(dir.join("quick/report/report.md").is_file());
    let _ = fs::remove_dir_all(&dir);
}
