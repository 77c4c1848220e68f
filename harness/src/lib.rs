//! # harness
//!
//! Everything needed to run Consistency-IL experiments end to end: Rapier environments (lunar lander,
//! Panda pick-and-place) with scripted experts, Candle models, the ThriftyDAgger loop with the
//! consistency filter from [`consistency_core`], the experiment runner and the report generator.
//!
//! The `consistency-il` binary is a thin command-line layer over this library.
#![warn(missing_docs)]

pub mod bench;
pub mod env;
pub mod experiment;
pub mod labels;
pub mod models;
pub mod names;
pub mod noise;
pub mod play;
/// The filter service, its own crate since v0.2 (re-exported under its old path).
pub use consistency_service as protocol;
pub mod provenance;
pub mod run;
