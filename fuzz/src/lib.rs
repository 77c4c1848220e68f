//! Fuzz-target bodies, shared by the cargo-fuzz binaries and by the stable corpus-replay test
//! (which includes this file with `#[path]`).

/// The target bodies for the core (decisions, snapshots).
pub mod targets;

/// The target bodies for the harness (JSON Lines protocol, experiment and filter TOML configs).
pub mod harness_targets;
