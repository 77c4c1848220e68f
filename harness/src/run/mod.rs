//! One experiment run: configuration, the interactive loop and its JSON result.
//!
//! Two layers, as imitation's `DAggerTrainer` under `SimpleDAggerTrainer`:
//!
//! - [`Trainer`] is the round-level API: [`Trainer::bootstrap`] (iteration 0), then per round
//!   [`Trainer::collect_episode`] (ThriftyDAgger switching), [`Trainer::admit_episode`] (the filter
//!   hook in front of the human buffer) and [`Trainer::end_round`] (retrain, evaluate). Any
//!   [`Env`] and [`Expert`] can be driven this way.
//! - [`execute`] / [`execute_with`] run a whole config: bootstrap, every planned round, result.
//!
//! Methods: `bc` stops after iteration 0; `thrifty` admits every expert label; `similarity-only`,
//! `no-requery` and `full` send each takeover through the [`consistency_core::ConsistencyFilter`]
//! (docs/method.md); `huber`, `small-loss`, `ensemble-weight` and `idm-relabel` are the
//! alternatives a user would try instead of a filter ([`alternatives`]). Same config → same [`RunResult`] apart from `wall_seconds`.
//!
//! Layout: `config` (what is run) and `settings` (budgets, thresholds), `seeds` (random
//! streams), `rollout` (recorded episodes), `switching` (thresholds, the switching episode),
//! `buffers` (human buffer, critic data), `filter_hook` (which labels are admitted), `training`,
//! `evaluation`, `trainer` (the round-level API) and `result`.

pub mod alternatives;
mod auto;
mod buffers;
mod config;
mod error;
mod evaluation;
mod filter_hook;
mod progress;
mod result;
mod rollout;
mod seeds;
mod settings;
mod switching;
mod trainer;
mod training;
mod truth_probe;

pub use auto::{AutoRecord, AutoSettings, Replace};
pub use config::{
    requery, FilterKind, Method, NoiseSemantics, Profile, ResolvedRun, RuleFamily, RunConfig,
    MAX_DEMOS,
};
pub use error::RunError;
pub(crate) use filter_hook::Relabel;
pub use filter_hook::{scale_transition, transition_rows};
pub use progress::{ProgressEvent, Stage};
pub use result::{
    Diagnostics, FinalEvaluation, IterationRecord, LabelQuality, RunResult, Switches,
};
pub(crate) use rollout::ExpertLabels;
pub use rollout::Rollout;
pub use seeds::derive_seed;
pub(crate) use seeds::{rng, stream};
pub use settings::{
    ChangedLabels, CleanLabelProbe, RunGate, SettingOverrides, Settings, ENSEMBLE_WEIGHT_RADIUS,
    HUBER_DELTA, IDM_RELABEL_TAU, LANDER_WIND, PANDA_NOISE_SCALE, SMALL_LOSS_FRACTION,
};
pub(crate) use switching::SwitchLog;
pub use switching::{quantile, Thresholds};
pub(crate) use trainer::label_gate;
pub use trainer::{EpisodeLabels, Trainer};
pub use truth_probe::TruthProbe;

use crate::env::{Env, Expert};

/// Runs `config` (resolved once by [`RunConfig::resolve`]) on the environment and expert built from
/// `config.env`. `progress` receives a report at every stage.
pub fn execute(
    config: &RunConfig,
    progress: &dyn Fn(ProgressEvent),
) -> Result<RunResult, RunError> {
    let run = config.resolve()?;
    let (mut env, expert) = environment_for(&run)?;
    execute_with(run, env.as_mut(), expert.as_ref(), progress)
}

/// [`execute`], also returning a [`crate::labels::LabelRecord`] of every online label (what
/// `consistency-il run --dump-labels` writes). The result is the one [`execute`] gives.
pub fn execute_recording_labels(
    config: &RunConfig,
    progress: &dyn Fn(ProgressEvent),
) -> Result<(RunResult, Vec<crate::labels::LabelRecord>), RunError> {
    let run = config.resolve()?;
    let (mut env, expert) = environment_for(&run)?;
    drive(run, env.as_mut(), expert.as_ref(), progress, true)
}

/// Runs a resolved run on the given environment and expert (the same pair every time for a
/// reproducible result): iteration 0, then every planned round.
pub fn execute_with(
    run: ResolvedRun,
    env: &mut dyn Env,
    expert: &dyn Expert,
    progress: &dyn Fn(ProgressEvent),
) -> Result<RunResult, RunError> {
    Ok(drive(run, env, expert, progress, false)?.0)
}

/// Iteration 0, every planned round and the final evaluation, with the online labels' records
/// when `record_labels` (empty otherwise).
fn drive(
    run: ResolvedRun,
    env: &mut dyn Env,
    expert: &dyn Expert,
    progress: &dyn Fn(ProgressEvent),
    record_labels: bool,
) -> Result<(RunResult, Vec<crate::labels::LabelRecord>), RunError> {
    let mut trainer = Trainer::bootstrap(run, env, expert, progress)?;
    if record_labels {
        trainer.record_labels();
    }
    while trainer.rounds_left() > 0 {
        trainer.round()?;
    }
    let records = trainer.take_label_records();
    Ok((trainer.finish()?, records))
}

/// An environment with its scripted expert.
pub type EnvPair = (Box<dyn Env>, Box<dyn Expert>);

/// The environment of `kind` and its scripted expert (at the default settings).
pub fn environment(kind: crate::env::EnvKind) -> Result<EnvPair, RunError> {
    Ok((crate::env::make_env(kind)?, crate::env::make_expert(kind)?))
}

/// The environment and scripted expert of a resolved run: [`environment`] with the expert the
/// run's settings select ([`Settings::panda_approach`]).
pub fn environment_for(run: &ResolvedRun) -> Result<EnvPair, RunError> {
    let kind = run.config().env;
    let expert: Box<dyn Expert> = match kind {
        crate::env::EnvKind::Panda => Box::new(crate::env::PandaExpert::with_approach(
            run.settings().panda_approach,
        )),
        _ => crate::env::make_expert(kind)?,
    };
    Ok((crate::env::make_env(kind)?, expert))
}
