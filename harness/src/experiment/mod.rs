//! Reproducing the paper: experiment plans, the resumable parallel runner and the report.
//!
//! The flow is `config (TOML) → ExperimentPlan → jobs → one JSON result per run → report`:
//!
//! - [`plan`] parses an experiment config (one per paper table, embedded in the binary as the
//!   defaults, see [`ExperimentKind::default_config`]) into a typed [`ExperimentPlan`] and expands it
//!   into [`RunConfig`](crate::run::RunConfig)s.
//! - [`runner`] executes runs in parallel. Each result is written atomically to
//!   `<out>/<experiment>/<hash>.json`, where `<hash>` is [`config_hash`] of the run's configuration, so
//!   a rerun skips finished runs and a killed grid loses nothing. `--shard I/N` splits a plan across
//!   machines that share one output folder. The runner only needs a closure from
//!   [`RunConfig`](crate::run::RunConfig) to [`RunResult`](crate::run::RunResult): it knows nothing
//!   about the learning loop.
//! - [`report`] reads every result under a folder and writes tables (mean, 95% bootstrap confidence
//!   interval, n), figures and hypothesis verdicts.
//! - [`synthetic`] is a deterministic stand-in learner used as a test fixture; [`Learner`] says
//!   which one a grid runs.
//! - [`cost`] estimates how long a run takes, so the runner starts the longest runs first.
//! - [`calibrate`] is the calibration procedure of α, L, τ_sim and τ_a.

pub mod calibrate;
pub mod cost;
pub mod plan;
pub mod report;
pub mod runner;
pub mod synthetic;

pub use plan::{ExperimentConfig, ExperimentKind, ExperimentPlan, PlanError};
pub use runner::{
    config_hash, digest_mismatch, edited_results, is_done, plan_jobs, result_digest, run_jobs,
    sealed_json, stale_results, write_atomic, write_manifest, Expected, GridObserver, GridSummary,
    GroupSummary, Job, JobOutcome, RunnerError, Shard, ShardError, Silent,
};

/// Which learner a grid runs.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Learner {
    /// The learning loop ([`crate::run::execute`]).
    #[default]
    Real,
    /// The synthetic test fixture (its numbers mean nothing).
    Synthetic(synthetic::SyntheticLearner),
}
