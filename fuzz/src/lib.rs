//! Fuzz-target bodies, shared by the cargo-fuzz binaries and by the stable corpus-replay test
//! (which includes this file with `#[path]`).

/// The target bodies.
pub mod targets;
