//! A grid killed with SIGKILL at several moments and restarted loses no run and repeats none.
//!
//! Drives the real `consistency-il` binary with the synthetic learner (`--learner synthetic`,
//! a documented test fixture) sleeping 120 ms per run, so kills land while runs are in flight.

mod support;

use std::collections::{BTreeSet, HashSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

const CONFIG: &str = r#"
experiment = "ablation"
name = "killgrid"
seeds = 4

[[grid]]
envs = ["lander", "panda"]
methods = ["bc", "thrifty", "similarity-only", "no-requery", "full"]
demos = [10]
demo_noise = ["medium"]
feedback_noise = ["medium"]
"#;
const TOTAL: usize = 40;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn command(dir: &Path, log: &Path) -> Command {
    let mut c = Command::new(BIN);
    c.args(["reproduce", "--config"])
        .arg(dir.join("killgrid.toml"))
        .args(["--jobs", "2", "--profile", "quick", "--out"])
        .arg(dir.join("out"))
        .args([
            "--learner",
            "synthetic",
            "--synthetic-sleep-ms",
            "120",
            "--synthetic-log",
        ])
        .arg(log)
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    c
}

/// Hashes of complete result files (`<hash>.json`, not the manifest, not temporary files).
fn finished(dir: &Path) -> BTreeSet<String> {
    let Ok(rd) = fs::read_dir(dir.join("out/killgrid")) else {
        return BTreeSet::new();
    };
    rd.filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json") && !n.starts_with('.') && n != "plan.json")
        .map(|n| n.trim_end_matches(".json").to_string())
        .collect()
}

fn started(log: &Path) -> Vec<String> {
    fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.strip_prefix("start ").map(str::to_string))
        .collect()
}

fn kill_after(mut child: Child, dir: &Path, at_least: usize) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while finished(dir).len() < at_least {
        assert!(Instant::now() < deadline, "grid made no progress");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the grid finished before it could be killed"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
}

fn planned(dir: &Path) -> BTreeSet<String> {
    let out = Command::new(BIN)
        .args(["reproduce", "--dry-run", "--profile", "quick", "--config"])
        .arg(dir.join("killgrid.toml"))
        .output()
        .unwrap();
    assert!(out.status.success());
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| {
            l.strip_prefix("killgrid ")
                .and_then(|r| r.split_whitespace().next())
                .map(str::to_string)
        })
        .collect()
}

#[test]
fn killed_grid_restarts_without_losing_or_repeating_runs() {
    let dir = scratch("resume");
    fs::write(dir.join("killgrid.toml"), CONFIG).unwrap();
    let plan = planned(&dir);
    assert_eq!(plan.len(), TOTAL);

    let mut done_before: BTreeSet<String> = BTreeSet::new();
    let mut starts_total = 0;
    for (pass, at_least) in [3usize, 12, 25].into_iter().enumerate() {
        let log = dir.join(format!("log{pass}"));
        kill_after(command(&dir, &log).spawn().unwrap(), &dir, at_least);
        let done_now = finished(&dir);
        assert!(
            done_now.len() < TOTAL,
            "pass {pass}: killed too late to test anything"
        );
        // Every result present is complete and is the run its name says.
        for h in &done_now {
            let text = fs::read_to_string(dir.join(format!("out/killgrid/{h}.json"))).unwrap();
            let r: harness::run::RunResult = serde_json::from_str(&text).unwrap();
            assert_eq!(&harness::experiment::config_hash(&r.config), h);
        }
        assert!(
            done_now.is_superset(&done_before),
            "pass {pass}: a finished run disappeared"
        );
        let starts = started(&log);
        let again: Vec<&String> = starts.iter().filter(|h| done_before.contains(*h)).collect();
        assert!(
            again.is_empty(),
            "pass {pass}: finished runs were started again: {again:?}"
        );
        starts_total += starts.len();
        done_before = done_now;
    }

    let log = dir.join("log-final");
    let out = command(&dir, &log).output().unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let expected = format!(
        "{TOTAL} runs in shard 0/1: {} already done (skipped), {} finished now, 0 failed",
        done_before.len(),
        TOTAL - done_before.len()
    );
    assert!(stdout.contains(&expected), "{stdout}");
    let starts: HashSet<String> = started(&log).into_iter().collect();
    assert!(
        starts.is_disjoint(&done_before.iter().cloned().collect()),
        "the restart repeated finished runs"
    );
    assert_eq!(
        starts.len() + done_before.len(),
        TOTAL,
        "the restart skipped unfinished runs"
    );
    assert_eq!(finished(&dir), plan, "result files differ from the plan");
    // At most the runs in flight at each kill (2 workers) were started twice in all.
    assert!(
        starts_total + starts.len() <= TOTAL + 3 * 2,
        "{starts_total} + {} starts",
        starts.len()
    );

    // A third invocation has nothing to do.
    let log = dir.join("log-noop");
    assert!(command(&dir, &log).status().unwrap().success());
    assert!(started(&log).is_empty());

    // The report sees every run exactly once.
    let text = support::report_complete(&dir.join("out"));
    assert!(
        text.contains("coverage killgrid (ablation): planned 40, found 40, missing 0, unplanned 0, duplicates 0, misnamed 0, unreadable 0"),
        "{text}"
    );
    let _ = fs::remove_dir_all(&dir);
}

const REAL: &str = r#"
experiment = "ablation"
name = "realgrid"
seeds = 4

[[grid]]
envs = ["lander"]
methods = ["bc"]
demos = [1]
demo_noise = ["medium"]
feedback_noise = ["medium"]
"#;

fn real(dir: &Path, out: &str) -> Command {
    let mut c = Command::new(BIN);
    c.args(["reproduce", "--config"])
        .arg(dir.join("realgrid.toml"))
        .args(["--jobs", "2", "--profile", "quick", "--out"])
        .arg(dir.join(out))
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    c
}

fn results(dir: &Path) -> std::collections::BTreeMap<String, String> {
    let Ok(rd) = fs::read_dir(dir) else {
        return Default::default();
    };
    rd.filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json") && !n.starts_with('.') && n != "plan.json")
        .map(|n| (n.clone(), fs::read_to_string(dir.join(&n)).unwrap()))
        .collect()
}

fn without_wall_time(json: &str) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(json).unwrap();
    v.as_object_mut().unwrap().remove("wall_seconds");
    v
}

/// The real learner (`--profile quick`, four lander BC runs): a grid killed after its first result
/// and resumed keeps the finished results byte for byte and ends with the same results as an
/// uninterrupted grid (apart from wall-clock time).
#[test]
fn killed_real_grid_resumes_to_the_uninterrupted_results() {
    let dir = scratch("resume-real");
    fs::write(dir.join("realgrid.toml"), REAL).unwrap();
    let grid = dir.join("out/realgrid");
    let mut child = real(&dir, "out").spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while results(&grid).is_empty() {
        assert!(Instant::now() < deadline, "no result within 120 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = results(&grid);
    assert!(
        !before.is_empty() && before.len() < 4,
        "{} results at the kill",
        before.len()
    );

    let out = real(&dir, "out").output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let after = results(&grid);
    assert_eq!(after.len(), 4);
    for (name, text) in &before {
        assert_eq!(&after[name], text, "{name} was rewritten by the restart");
    }

    assert!(real(&dir, "clean").status().unwrap().success());
    let clean = results(&dir.join("clean/realgrid"));
    assert_eq!(
        clean.keys().collect::<Vec<_>>(),
        after.keys().collect::<Vec<_>>()
    );
    for (name, text) in &after {
        assert_eq!(
            without_wall_time(text),
            without_wall_time(&clean[name]),
            "{name} differs"
        );
    }
    let _ = fs::remove_dir_all(&dir);
}
