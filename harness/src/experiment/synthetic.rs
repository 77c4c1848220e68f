//! A deterministic synthetic learner: a test fixture for the runner and the report.
//!
//! [`synthetic_result`] builds a plausible [`RunResult`] from a [`RunConfig`] alone, in microseconds,
//! without any environment or model. Success probabilities follow a fixed made-up response surface
//! (online methods beat BC, the consistency filter loses less to feedback noise, more demos help)
//! and are sampled over 20 evaluation episodes with a generator seeded from the config hash, so the
//! same config always gives the same result. Its numbers mean nothing about Consistency-IL; the
//! binary uses it only when asked to (`reproduce --learner synthetic`, see `docs/cluster.md`), as a
//! [`SyntheticLearner`] that can also sleep and log, to test the runner's timing and resumption.

use super::runner::config_hash;
use crate::env::EnvKind;
use crate::run::{IterationRecord, LabelQuality, Method, RunConfig, RunResult, Switches};
use consistency_core::FilterStats;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

/// The synthetic learner as the runner sees it: [`synthetic_result`] after a sleep, with optional
/// `start <hash>` / `end <hash>` lines appended to a log file (to check what ran, and when).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SyntheticLearner {
    /// How long each run pretends to take.
    pub sleep: Duration,
    /// Where to append `start`/`end` lines, if anywhere.
    pub log: Option<PathBuf>,
}

impl Default for SyntheticLearner {
    /// 20 ms per run, no log.
    fn default() -> Self {
        SyntheticLearner {
            sleep: Duration::from_millis(20),
            log: None,
        }
    }
}

impl SyntheticLearner {
    fn note(&self, what: &str, hash: &str) -> Result<(), SyntheticError> {
        let Some(path) = &self.log else {
            return Ok(());
        };
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| SyntheticError(format!("synthetic log {}: {e}", path.display())))?;
        f.write_all(format!("{what} {hash}\n").as_bytes())
            .map_err(|e| SyntheticError(format!("synthetic log {}: {e}", path.display())))
    }

    /// One run: the synthetic result of `config` after the sleep; `wall_seconds` is the sleep.
    pub fn run(&self, config: &RunConfig) -> Result<RunResult, SyntheticError> {
        let hash = config_hash(config);
        self.note("start", &hash)?;
        std::thread::sleep(self.sleep);
        let mut r = synthetic_result(config)?;
        r.wall_seconds = self.sleep.as_secs_f64();
        self.note("end", &hash)?;
        Ok(r)
    }
}

/// Evaluation episodes the synthetic learner pretends to run.
pub const EVAL_EPISODES: u64 = 20;

fn seed_of(config: &RunConfig) -> u64 {
    u64::from_str_radix(&config_hash(config), 16).unwrap_or(0)
}

/// The synthetic result could not be assembled (only if [`RunResult`] gained a required field), or
/// its log could not be written.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("building the synthetic result: {0}")]
pub struct SyntheticError(pub String);

/// The synthetic result of `config` (deterministic; `wall_seconds` is 0).
pub fn synthetic_result(config: &RunConfig) -> Result<RunResult, SyntheticError> {
    let mut rng = StdRng::seed_from_u64(seed_of(config));
    let demo = nominal(&config.demo_noise).0;
    let fb = nominal(&config.feedback_noise).0;
    let filtered = matches!(config.method, Method::NoRequery | Method::Full);
    let base = match config.env {
        EnvKind::Lander => 0.7,
        EnvKind::Panda => 0.4,
    };
    let method_gain = match config.method {
        Method::Bc => -0.3,
        Method::Thrifty => 0.0,
        Method::SimilarityOnly => 0.02,
        Method::NoRequery => 0.08,
        Method::Full => 0.1,
        Method::Oracle => 0.15,
        Method::Huber | Method::SmallLoss | Method::EnsembleWeight | Method::IdmRelabel => 0.03,
    };
    let fb_cost = if config.method.is_online() {
        if filtered {
            0.5
        } else {
            1.0
        }
    } else {
        0.0
    };
    let demo_gain = 0.05 * (config.demos as f64).ln();
    let p = (base + method_gain + demo_gain - 0.3 * demo - fb_cost * fb).clamp(0.02, 0.98);
    let successes = (0..EVAL_EPISODES)
        .filter(|_| rng.random::<f64>() < p)
        .count() as u64;
    let success_rate = successes as f64 / EVAL_EPISODES as f64;
    let mean_return = match config.env {
        EnvKind::Lander => -150.0 + 400.0 * success_rate + rng.random_range(-20.0..20.0),
        EnvKind::Panda => -50.0 + 20.0 * success_rate + rng.random_range(-2.0..2.0),
    };
    let (expert_steps, robot_steps): (u64, u64) = if config.method.is_online() {
        (rng.random_range(400..800), rng.random_range(3000..5000))
    } else {
        (0, 0)
    };
    let switches = if config.method.is_online() {
        Switches {
            novelty: rng.random_range(5..30),
            risk: rng.random_range(5..30),
            back: rng.random_range(10..60),
        }
    } else {
        Switches::default()
    };
    let blocks = expert_steps / 10;
    let filter = match config.method {
        Method::Bc | Method::Thrifty => FilterStats::default(),
        _ => {
            let discarded = (blocks as f64 * fb * 0.4) as u64;
            let corrected = if filtered {
                (blocks as f64 * fb * 0.3) as u64
            } else {
                0
            };
            let requeried = if config.method == Method::Full {
                rng.random_range(0..3)
            } else {
                0
            };
            FilterStats {
                kept: blocks.saturating_sub(discarded + corrected + requeried),
                corrected,
                requeried,
                discarded,
                passed_through: rng.random_range(0..5),
                steps_changed: corrected * 3,
                ..FilterStats::default()
            }
        }
    };
    let noisy = (expert_steps as f64 * nominal(&config.feedback_noise).1.min(1.0)) as u64;
    let noisy = if fb > 0.0 { noisy } else { 0 };
    let (noisy_discarded, noisy_corrected) =
        if config.method.is_online() && config.method != Method::Thrifty {
            (
                (noisy as f64 * 0.3) as u64,
                if filtered {
                    (noisy as f64 * 0.2) as u64
                } else {
                    0
                },
            )
        } else {
            (0, 0)
        };
    let buffer = expert_steps.saturating_sub(filter.discarded * 10);
    let labels = LabelQuality {
        label_error_mean: fb
            * if filtered { 0.6 } else { 1.0 }
            * (1.0 + rng.random_range(-0.1..0.1)),
        noisy_labels: noisy,
        noisy_admitted: noisy - noisy_discarded - noisy_corrected,
        noisy_corrected,
        noisy_discarded,
        buffer_size: buffer,
        online: Default::default(),
        ceiling: None,
        policy_ceiling: None,
    };
    let iterations: Vec<IterationRecord> = (0..3)
        .map(|i| IterationRecord {
            iteration: i,
            episodes: if i == 0 { 0 } else { 5 },
            successes: if i == 0 { 0 } else { rng.random_range(0..=5) },
            expert_steps: expert_steps / 3,
            robot_steps: robot_steps / 3,
            switches: Switches::default(),
            filter: FilterStats::default(),
            eval_success_rate: success_rate * (i as f64 + 1.0) / 3.0,
            eval_mean_return: mean_return,
        })
        .collect();
    // Built through JSON so that result fields added later (all optional) default instead of
    // breaking this fixture.
    let value = serde_json::json!({
        "config": config,
        "success_rate": success_rate,
        "mean_return": mean_return,
        "expert_steps": expert_steps,
        "robot_steps": robot_steps,
        "expert_share": if expert_steps + robot_steps > 0 {
            expert_steps as f64 / (expert_steps + robot_steps) as f64
        } else {
            0.0
        },
        "switches": switches,
        "filter": filter,
        "labels": labels,
        "iterations": iterations,
        "provenance": crate::provenance::Provenance::current(&config.settings, "synthetic"),
        "wall_seconds": 0.0,
    });
    serde_json::from_value(value).map_err(|e| SyntheticError(e.to_string()))
}

/// (σ·p, p) of a Gaussian process; a human-like model counts as the medium level it was
/// calibrated against (0.3, 1).
fn nominal(n: &crate::noise::Noise) -> (f64, f64) {
    match n.gaussian() {
        Some(s) => (f64::from(s.sigma) * f64::from(s.p), f64::from(s.p)),
        None => (0.3, 1.0),
    }
}
