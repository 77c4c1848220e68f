//! A person in the loop: ThriftyDAgger with a live supervisor, the filter's decisions on their
//! takeovers, and the session kept as a dataset (`consistency-il play` and `replay`, docs/play.md).
//!
//! Layers, each usable without the next:
//!
//! - [`session::Session`] steps one environment under ThriftyDAgger's switching, one step per
//!   [`Session::tick`](session::Session::tick): the learner acts; when it asks for help (novelty
//!   above β_H, or risk: Q below ε_H) control passes to the supervisor, a person sending
//!   [`Command`]s or a [`RobotSupervisor`] (the scripted expert with a noise model). The
//!   supervisor can also take over, hand back and reset. It knows nothing of threads or clocks.
//! - [`learner::Learner`] owns a [`crate::run::Trainer`] on a background thread: each finished
//!   episode is counted (critic data, threshold refits), sent through the filter hook and, once the
//!   round's step budget is spent, the policy is retrained and evaluated, without stalling the
//!   stepping; the new policy and thresholds reach the session at its next episode.
//! - [`runner::Runner`] joins the two and writes the [`dataset`] (JSON Lines, one record per line,
//!   flushed per episode). A clock that calls [`Runner::tick`](runner::Runner::tick) at the
//!   environment's rate (50 Hz lander, 25 Hz Panda) is the web server's job (`server`, feature
//!   `play`), or a test's.
//! - [`relabel::Relabelling`] replays a requeried block (`requery = expert`) for the supervisor
//!   to relabel, while the live episode holds still.
//! - [`replay`] reruns any rule on the takeovers of a recorded session, relabelled blocks
//!   answered from the file.

#[cfg(feature = "play")]
pub mod bench;
pub mod dataset;
pub mod input;
pub mod learner;
pub mod relabel;
pub mod replay;
pub mod runner;
pub mod scene;
#[cfg(feature = "play")]
pub mod server;
pub mod session;

pub use dataset::{Record, SessionHeader, FORMAT};
pub use input::{Command, Input, RobotSupervisor, Supervisor};

use crate::env::EnvKind;

/// Errors of a play session. Never a panic.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlayError {
    /// The learning loop failed (environment, model, filter).
    #[error(transparent)]
    Run(#[from] crate::run::RunError),
    /// A model failed outside the learning loop (a snapshot, the learner's action).
    #[error(transparent)]
    Model(#[from] crate::models::ModelError),
    /// The environment refused an action.
    #[error(transparent)]
    Env(#[from] crate::env::EnvError),
    /// The method cannot run with a live supervisor.
    #[error("play: {0}")]
    Config(String),
    /// Reading or writing the session file.
    #[error("session file {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A line of a session file is not a record of this format.
    #[error("session file {path}, line {line}: {message}")]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The background learner stopped (its error, or a closed channel).
    #[error("the learner stopped: {0}")]
    Learner(String),
}

/// The environment's control rate in steps per second: 50 (lander, Gymnasium's FPS) or 25 (Panda,
/// one 0.04 s control step).
pub fn step_hz(kind: EnvKind) -> f64 {
    match kind {
        EnvKind::Lander => f64::from(crate::env::lander::FPS),
        // 1/0.04 in f32 is 25 exactly; in f64, from the f32 0.04, it is 25.0000006.
        EnvKind::Panda => f64::from(1.0 / crate::env::panda::STEP_SECONDS),
    }
}
