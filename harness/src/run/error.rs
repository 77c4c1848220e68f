//! Errors of a run.

use crate::env::EnvError;
use crate::models::ModelError;
use crate::noise::NoiseError;

/// Why a run could not be configured or completed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The configuration is invalid (message names the field).
    #[error("invalid run config: {0}")]
    Config(String),
    /// A noise specification is invalid.
    #[error("invalid {which} noise: {source}")]
    Noise {
        /// `demo` or `feedback`.
        which: &'static str,
        /// The problem.
        source: NoiseError,
    },
    /// The environment rejected an action.
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    /// A model failed.
    #[error("model: {0}")]
    Model(#[from] ModelError),
    /// The consistency filter failed.
    #[error("consistency filter: {0}")]
    Filter(#[from] consistency_core::Error),
    /// A setting override names no setting or has the wrong type.
    #[error("setting {key}: {message}")]
    Setting {
        /// The dotted name(s).
        key: String,
        /// The problem.
        message: String,
    },
    /// A round-level call on an offline method (BC has no online rounds).
    #[error("method {0} has no online rounds")]
    Offline(super::Method),
    /// `end_round` without an episode collected since the last round ended.
    #[error("no round in progress: collect an episode first")]
    NoRound,
    /// The environment produced an observation of the wrong size.
    #[error("environment returned an observation of {got} values, expected {expected}")]
    Observation {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}
