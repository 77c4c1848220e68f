//! `run_jobs` starts the runs of a grid longest first (by the cost estimate), and the order changes
//! no result: the files equal those of the same runs executed one at a time in plan order.

use harness::env::EnvKind;
use harness::experiment::cost::estimated_seconds;
use harness::experiment::synthetic::synthetic_result;
use harness::experiment::{
    plan_jobs, run_jobs, ExperimentKind, ExperimentPlan, GridObserver, Job, Shard, Silent,
};
use harness::run::{Method, Profile, RunConfig, RunResult};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// Records the configs in the order their runs start.
struct StartOrder(Mutex<Vec<RunConfig>>);

impl GridObserver for StartOrder {
    fn started(&self, job: &Job) {
        self.0.lock().unwrap().push(job.config.clone());
    }
}

fn synthetic(c: &RunConfig) -> Result<RunResult, String> {
    synthetic_result(c).map_err(|e| e.to_string())
}

#[test]
fn runs_start_longest_first_and_results_do_not_depend_on_the_order() {
    let plan = ExperimentPlan::builtin(ExperimentKind::Ablation).unwrap();
    let runs = plan.runs(Some(2), Profile::Paper);
    // The plan puts lander cells before Panda cells, so plan order is not longest first.
    let plan_costs: Vec<f64> = runs.iter().map(estimated_seconds).collect();
    assert!(plan_costs.windows(2).any(|w| w[0] < w[1]));

    let dir = scratch("longest-first");
    let jobs = plan_jobs(&dir, "ablation", &runs);
    let order = StartOrder(Mutex::new(Vec::new()));
    let summary = run_jobs(&jobs, 1, Shard::ALL, &synthetic, &order).unwrap();
    assert_eq!(summary.failures(), 0);
    let started = order.0.into_inner().unwrap();
    assert_eq!(started.len(), runs.len());
    let costs: Vec<f64> = started.iter().map(estimated_seconds).collect();
    assert!(
        costs.windows(2).all(|w| w[0] >= w[1]),
        "not longest first: {costs:?}"
    );
    assert!(runs.iter().all(|r| started.contains(r)));
    let first = &started[0];
    assert_eq!(first.env, EnvKind::Panda, "{first:?}");
    assert_eq!(started.last().map(|c| c.method), Some(Method::Bc));
    // Equal estimates (the seeds of one cell) keep plan order.
    let cell: Vec<u64> = started
        .iter()
        .filter(|c| {
            RunConfig {
                seed: first.seed,
                ..(*c).clone()
            } == *first
        })
        .map(|c| c.seed)
        .collect();
    assert!(cell.windows(2).all(|w| w[0] < w[1]), "{cell:?}");

    // The same runs one at a time, in plan order, into another folder: the same bytes.
    let apart = scratch("plan-order");
    for job in plan_jobs(&apart, "ablation", &runs) {
        let one = run_jobs(
            std::slice::from_ref(&job),
            1,
            Shard::ALL,
            &synthetic,
            &Silent,
        )
        .unwrap();
        assert_eq!(one.failures(), 0);
    }
    for job in &jobs {
        let name = job.path.file_name().unwrap();
        let other = apart.join("ablation").join(name);
        assert_eq!(
            fs::read(&job.path).unwrap(),
            fs::read(&other).unwrap(),
            "{}",
            job.path.display()
        );
    }
}

#[test]
fn the_budget_scales_the_estimate() {
    let paper = RunConfig::new(EnvKind::Panda, Method::Full);
    let quick = RunConfig {
        profile: Profile::Quick,
        ..paper.clone()
    };
    let lander_bc = RunConfig::new(EnvKind::Lander, Method::Bc);
    assert!(estimated_seconds(&quick) < estimated_seconds(&paper));
    assert!(estimated_seconds(&paper) > estimated_seconds(&lander_bc));
}
