//! One experiment run: configuration, the learning loop and its JSON result.
//!
//! (Interface fixed by the lead; the learning loop that fills [`RunResult`] lives in submodules.)

mod config;
mod result;

pub use config::{Method, Profile, RequeryMode, RunConfig};
pub use result::{FilterCounts, IterationRecord, LabelQuality, RunResult, Switches};
