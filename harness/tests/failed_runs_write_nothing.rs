//! A run that fails (error, panic, or a result for another config) writes no result; the other runs
//! go on, and a rerun retries exactly the failed ones.

use harness::experiment::synthetic::synthetic_result;
use harness::experiment::{config_hash, plan_jobs, run_jobs, ExperimentPlan, Shard, Silent};
use harness::run::{Method, Profile, RunConfig, RunResult};
use std::fs;
use std::path::Path;
use std::sync::Mutex;

/// Five methods on two environments, one seed: ten runs.
const GRID: &str = r#"
experiment = "ablation"
[[grid]]
envs = ["lander", "panda"]
methods = ["bc", "thrifty", "similarity-only", "no-requery", "full"]
demos = [10]
demo_noise = ["medium"]
feedback_noise = ["medium"]
"#;

#[test]
fn failures_are_reported_and_retried() {
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("failures-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let runs = ExperimentPlan::from_toml(GRID)
        .unwrap()
        .runs(Some(1), Profile::Quick);
    let jobs = plan_jobs(&dir, "ablation", &runs);
    let flaky = |c: &RunConfig| -> Result<RunResult, String> {
        match c.method {
            Method::Bc => Err("bc broke".into()),
            Method::Thrifty => panic!("thrifty panicked"),
            Method::SimilarityOnly => {
                let mut r = synthetic_result(c).unwrap();
                r.config.seed += 1;
                Ok(r)
            }
            _ => synthetic_result(c).map_err(|e| e.to_string()),
        }
    };
    let s = run_jobs(&jobs, 2, Shard::ALL, &flaky, &Silent).unwrap();
    assert_eq!(s.failures(), 6);
    assert_eq!(s.groups[0].finished, 4);
    let messages: Vec<&str> = s.groups[0].failed.iter().map(|(_, m)| m.as_str()).collect();
    assert!(messages.contains(&"bc broke"));
    assert!(messages
        .iter()
        .any(|m| m.contains("panicked: thrifty panicked")));
    assert!(messages.iter().any(|m| m.contains("differs")));
    for j in &jobs {
        let expect = matches!(j.config.method, Method::NoRequery | Method::Full);
        assert_eq!(j.path.exists(), expect, "{}", j.config.method);
    }
    let retried = Mutex::new(Vec::new());
    let good = |c: &RunConfig| -> Result<RunResult, String> {
        retried.lock().unwrap().push(c.method);
        synthetic_result(c).map_err(|e| e.to_string())
    };
    let s = run_jobs(&jobs, 2, Shard::ALL, &good, &Silent).unwrap();
    assert_eq!(
        (s.failures(), s.groups[0].skipped, s.groups[0].finished),
        (0, 4, 6)
    );
    let mut got = retried.lock().unwrap().clone();
    got.sort();
    assert_eq!(
        got,
        vec![
            Method::Bc,
            Method::Bc,
            Method::Thrifty,
            Method::Thrifty,
            Method::SimilarityOnly,
            Method::SimilarityOnly
        ]
    );
    // A file that is not a complete result for its config is rerun, not trusted.
    fs::write(&jobs[0].path, "{ truncated").unwrap();
    let s = run_jobs(&jobs, 1, Shard::ALL, &good, &Silent).unwrap();
    assert_eq!(s.groups[0].finished, 1);
    let back: RunResult =
        serde_json::from_str(&fs::read_to_string(&jobs[0].path).unwrap()).unwrap();
    assert_eq!(config_hash(&back.config), config_hash(&jobs[0].config));
    let _ = fs::remove_dir_all(&dir);
}
