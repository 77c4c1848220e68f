//! A report of a smoke run (the quick profile, or fewer than five seeds) says so in its first
//! lines and holds back the hypothesis verdicts and the paper's published values (issue 31): the
//! README's main job is a quick-profile run, and its report must not read as a verdict.

use std::fs;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

fn reproduce_and_report(tag: &str, profile: &str, seeds: &str) -> (String, String) {
    let dir = std::env::temp_dir().join(format!("cil-smoke-{tag}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args([
            "reproduce",
            "ablation",
            "--profile",
            profile,
            "--seeds",
            seeds,
            "--out",
            "out",
            "--learner",
            "synthetic",
            "--synthetic-sleep-ms",
            "0",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rep = Command::new(BIN)
        .current_dir(&dir)
        .args(["report", "out", "--allow-synthetic"])
        .output()
        .unwrap();
    assert!(
        rep.status.success(),
        "{}",
        String::from_utf8_lossy(&rep.stderr)
    );
    let md = fs::read_to_string(dir.join("out/report/report.md")).unwrap();
    let hyp = fs::read_to_string(dir.join("out/report/hypotheses.json")).unwrap();
    fs::remove_dir_all(&dir).unwrap();
    (md, hyp)
}

#[test]
fn a_quick_profile_report_is_marked_and_gives_no_verdict() {
    let (md, hyp) = reproduce_and_report("quick", "quick", "2");
    let head: String = md.lines().take(6).collect::<Vec<_>>().join("\n");
    assert!(head.contains("Smoke run, not a result"), "{head}");
    assert!(head.contains("quick profile"), "{head}");
    let v: serde_json::Value = serde_json::from_str(&hyp).unwrap();
    let verdicts: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["verdict"].as_str().unwrap())
        .collect();
    assert_eq!(verdicts.len(), 4);
    assert!(verdicts.iter().all(|v| *v == "held-back"), "{verdicts:?}");
    assert!(
        !md.contains("Paper success"),
        "the paper's column is held back"
    );
    assert!(md.contains("the paper's published values are held back"));
}

#[test]
fn a_paper_profile_report_with_enough_seeds_gives_verdicts_and_the_paper_column() {
    let (md, hyp) = reproduce_and_report("paper", "paper", "5");
    assert!(!md.contains("Smoke run"), "{}", &md[..400.min(md.len())]);
    assert!(!hyp.contains("held-back"), "{hyp}");
    assert!(md.contains("Paper success"));
}
