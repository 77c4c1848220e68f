//! An experiment config with an empty axis (`rules = []`, `noise_semantics = []`, or any other) is
//! an error naming the axis, and a plan of more than `MAX_PLAN_RUNS` runs is refused before it is
//! listed, in the library and by `reproduce` (issue 32, defect 5).

use harness::experiment::plan::{MAX_PLAN_RUNS, MAX_SEEDS};
use harness::experiment::{ExperimentKind, ExperimentPlan, PlanError};
use harness::run::Profile;
use std::process::Command;
use std::time::{Duration, Instant};

const GOOD: &str = r#"
experiment = "ablation"
name = "axes"
seeds = 2

[[grid]]
envs = ["lander"]
methods = ["bc", "thrifty", "full"]
demos = [1]
demo_noise = ["none"]
feedback_noise = ["low"]
rules = ["consensus", "paper"]
noise_semantics = ["executed", "recorded"]
"#;

#[test]
fn every_empty_axis_is_an_error_naming_it() {
    let plan = ExperimentPlan::from_toml(GOOD).unwrap();
    // BC once, ThriftyDAgger per semantics, full per rule and semantics: 7 arms x 2 seeds.
    assert_eq!(plan.runs(None, Profile::Quick).len(), 14);
    assert_eq!(plan.planned_runs(None), 14);
    for axis in [
        "envs",
        "methods",
        "demos",
        "demo_noise",
        "feedback_noise",
        "rules",
        "noise_semantics",
    ] {
        let line = GOOD
            .lines()
            .find(|l| l.starts_with(&format!("{axis} =")))
            .unwrap();
        let empty = GOOD.replace(line, &format!("{axis} = []"));
        let err = ExperimentPlan::from_toml(&empty).unwrap_err();
        assert_eq!(
            err,
            PlanError::EmptyList {
                block: 0,
                field: axis,
            },
            "{axis}"
        );
        assert!(err.to_string().contains(axis), "{err}");
    }
}

#[test]
fn the_planned_count_matches_the_listed_runs_of_every_builtin_plan() {
    for kind in ExperimentKind::ALL {
        let plan = ExperimentPlan::builtin(kind).unwrap();
        for seeds in [None, Some(1), Some(3)] {
            assert_eq!(
                plan.planned_runs(seeds),
                plan.runs(seeds, Profile::Quick).len() as u64,
                "{kind:?} {seeds:?}"
            );
        }
    }
}

#[test]
fn a_plan_above_the_cap_is_refused_before_it_is_listed() {
    let plan = ExperimentPlan::builtin(ExperimentKind::Ablation).unwrap();
    let start = Instant::now();
    let err = plan
        .checked_runs(Some(MAX_SEEDS), Profile::Quick)
        .unwrap_err();
    assert!(
        start.elapsed() < Duration::from_secs(1),
        "counted, not listed"
    );
    assert_eq!(
        err,
        PlanError::TooManyRuns {
            runs: 34 * MAX_SEEDS
        }
    );
    assert!(err.to_string().contains("200000"), "{err}");
    // Just at the cap and just above it.
    let per_seed = plan.planned_runs(Some(1));
    let most = MAX_PLAN_RUNS / per_seed;
    assert_eq!(plan.planned_runs(Some(most)), most * per_seed);
    assert!(plan.checked_runs(Some(most + 1), Profile::Quick).is_err());
    // A config whose own seeds make it too large is refused when parsed.
    let big = GOOD
        .replace("seeds = 2", "seeds = 100000")
        .replace("demos = [1]", "demos = [1, 2, 3]");
    assert!(matches!(
        ExperimentPlan::from_toml(&big),
        Err(PlanError::TooManyRuns { runs: 2_100_000 })
    ));
}

#[test]
fn reproduce_refuses_an_oversized_plan_quickly() {
    let out = std::env::temp_dir().join(format!("cil-cap-{}", std::process::id()));
    let start = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .args([
            "reproduce",
            "ablation",
            "--seeds",
            "100000",
            "--dry-run",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("3400000 runs") && err.contains("200000"),
        "{err}"
    );
    assert!(
        start.elapsed() < Duration::from_secs(20),
        "{:?}",
        start.elapsed()
    );
    assert!(!out.exists(), "nothing written");
    // And an empty axis in a config file, named.
    let cfg = out.with_extension("toml");
    std::fs::write(
        &cfg,
        GOOD.replace("rules = [\"consensus\", \"paper\"]", "rules = []"),
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .args(["reproduce", "--dry-run", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("rules is empty"),
        "{err}"
    );
    let _ = std::fs::remove_file(&cfg);
}
