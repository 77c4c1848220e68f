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
pub use progress::{ProgressEvent, Stage};
pub use result::{Diagnostics, FilterCounts, IterationRecord, LabelQuality, RunResult, Switches};
pub use settings::{Overrides, Settings};
pub use thrifty::{quantile, Thresholds};
