//! One experiment run: configuration, the learning loop and its JSON result.
//!
//! [`execute_with`] runs the loop of docs/method.md on a given environment and expert:
//! bootstrap BC (iteration 0), then ThriftyDAgger iterations whose expert labels reach the human
//! buffer directly (`thrifty`) or through the [`consistency_core::ConsistencyFilter`]
//! (`similarity-only`, `no-requery`, `full`). Same config → same [`RunResult`] apart from
//! `wall_seconds`.

mod config;
mod error;
mod learner;
mod progress;
mod result;
mod settings;
mod thrifty;

pub use config::{Method, Profile, RequeryMode, RunConfig, UnknownMethod};
pub use error::RunError;
pub use learner::{derive_seed, execute_with};

use crate::env::{Env, Expert};
pub use progress::{ProgressEvent, Stage};
pub use result::{Diagnostics, FilterCounts, IterationRecord, LabelQuality, RunResult, Switches};
pub use settings::{Overrides, Settings};
pub use thrifty::{quantile, Thresholds};

/// Runs `config` with the default settings of its environment and profile, on the environment and
/// expert built from `config.env`. `progress` receives a report at every stage.
pub fn execute(
    config: &RunConfig,
    progress: &dyn Fn(ProgressEvent),
) -> Result<RunResult, RunError> {
    execute_with_overrides(config, &Overrides::default(), progress)
}

/// As [`execute`], with some settings overridden (budgets, thresholds; recorded in the result's
/// `settings`).
pub fn execute_with_overrides(
    config: &RunConfig,
    overrides: &Overrides,
    progress: &dyn Fn(ProgressEvent),
) -> Result<RunResult, RunError> {
    config.validate()?;
    let settings = config.settings().with_overrides(overrides);
    let (mut env, expert) = environment(config.env)?;
    execute_with(config, &settings, env.as_mut(), expert.as_ref(), progress)
}

/// An environment with its scripted expert.
pub type EnvPair = (Box<dyn Env>, Box<dyn Expert>);

/// The environment of `kind` and its scripted expert.
pub fn environment(kind: crate::env::EnvKind) -> Result<EnvPair, RunError> {
    Ok((crate::env::make_env(kind)?, crate::env::make_expert(kind)?))
}
