//! Budgets, thresholds and model sizes of a run: per-environment, per-profile defaults plus optional
//! overrides from the config. The resolved [`Settings`] are written into every result.

use super::{Profile, RunError};
use crate::env::EnvKind;
use crate::models::{CriticConfig, EnsembleConfig, LstmEncoderConfig};
use consistency_core::{ConsensusConfig, ConsistencyConfig};
use serde::{Deserialize, Serialize};

/// Everything a run needs beyond [`super::RunConfig`]'s experimental factors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Online iterations after the bootstrap iteration 0.
    pub iterations: usize,
    /// Environment steps collected per online iteration (the episode in progress is finished).
    pub steps_per_iteration: usize,
    /// Robot-only evaluation episodes after each iteration's training (same seeds every iteration).
    pub eval_episodes: usize,
    /// BC gradient steps (per member) on the bootstrap demos.
    pub bc_initial_steps: usize,
    /// BC gradient steps (per member) after each online iteration (warm start).
    pub bc_steps_per_iteration: usize,
    /// Critic gradient steps after iteration 0.
    pub critic_initial_steps: usize,
    /// Critic gradient steps after each online iteration (warm start).
    pub critic_steps_per_iteration: usize,
    /// Supervised-contrastive pre-training steps of the segment encoder.
    pub encoder_steps: usize,
    /// Segment length L: minimum takeover length and the filter's segment length.
    pub segment_len: usize,
    /// Target intervention rate α (quantile level of the threshold refits).
    pub target_rate: f32,
    /// Fraction of bootstrap transitions held out to set the first novelty threshold.
    pub holdout_fraction: f32,
    /// Initial risk threshold ε_H (switch to the expert when Q < ε_H).
    pub initial_eps_h: f32,
    /// Initial switch-back threshold ε_R (return to the robot needs Q > ε_R).
    pub initial_eps_r: f32,
    /// Robot-mode samples needed in the current iteration before thresholds are refitted.
    pub refit_min_samples: usize,
    /// The consistency rule's thresholds (τ_sim also drives `similarity-only`).
    pub rule: ConsistencyConfig,
    /// The consensus rule's thresholds (rule family `consensus`; its τ_sim drives
    /// `similarity-only` there).
    pub consensus: ConsensusConfig,
    /// Ensemble policy.
    pub ensemble: EnsembleConfig,
    /// Risk critic.
    pub critic: CriticConfig,
    /// Segment encoder.
    pub encoder: LstmEncoderConfig,
}

/// Optional overrides of [`Settings`] fields (all `None` by default).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Overrides {
    /// Overrides [`Settings::iterations`].
    pub iterations: Option<usize>,
    /// Overrides [`Settings::steps_per_iteration`].
    pub steps_per_iteration: Option<usize>,
    /// Overrides [`Settings::eval_episodes`].
    pub eval_episodes: Option<usize>,
    /// Overrides [`Settings::bc_initial_steps`].
    pub bc_initial_steps: Option<usize>,
    /// Overrides [`Settings::bc_steps_per_iteration`].
    pub bc_steps_per_iteration: Option<usize>,
    /// Overrides [`Settings::critic_initial_steps`].
    pub critic_initial_steps: Option<usize>,
    /// Overrides [`Settings::critic_steps_per_iteration`].
    pub critic_steps_per_iteration: Option<usize>,
    /// Overrides [`Settings::encoder_steps`].
    pub encoder_steps: Option<usize>,
    /// Overrides [`Settings::segment_len`].
    pub segment_len: Option<usize>,
    /// Overrides [`Settings::target_rate`].
    pub target_rate: Option<f32>,
    /// Overrides [`ConsistencyConfig::tau_sim`].
    pub tau_sim: Option<f32>,
    /// Overrides [`ConsistencyConfig::tau_a`].
    pub tau_a: Option<f32>,
    /// Overrides [`ConsistencyConfig::tau_frac`].
    pub tau_frac: Option<f32>,
    /// Overrides [`ConsistencyConfig::k`].
    pub k: Option<usize>,
    /// Overrides [`ConsistencyConfig::rho`].
    pub rho: Option<f32>,
    /// Overrides [`LstmEncoderConfig::temperature`].
    pub encoder_temperature: Option<f32>,
    /// Overrides [`ConsensusConfig::radius`].
    pub radius: Option<f32>,
    /// Overrides [`ConsensusConfig::z`].
    pub z: Option<f32>,
    /// Overrides [`ConsensusConfig::min_support`].
    pub min_support: Option<usize>,
    /// Overrides [`ConsensusConfig::k_steps`].
    pub k_steps: Option<usize>,
}

impl Overrides {
    /// Whether nothing is overridden.
    pub fn is_empty(&self) -> bool {
        *self == Overrides::default()
    }
}

impl Settings {
    /// The documented defaults for an environment and profile (see docs/method.md).
    pub fn defaults(env: EnvKind, profile: Profile) -> Settings {
        let rule = ConsistencyConfig {
            tau_sim: 0.9,
            tau_a: 0.3,
            tau_frac: 0.5,
            k: 5,
            rho: 0.25,
            tau_r: None,
        };
        // Panda defaults; the lander (saturated by BC on clean demos, longer episodes) gets fewer,
        // longer iterations and fewer gradient steps to stay within its time budget.
        let base = Settings {
            iterations: 6,
            steps_per_iteration: 400,
            eval_episodes: 10,
            bc_initial_steps: 500,
            bc_steps_per_iteration: 250,
            critic_initial_steps: 200,
            critic_steps_per_iteration: 100,
            encoder_steps: 150,
            segment_len: 8,
            target_rate: 0.05,
            holdout_fraction: 0.1,
            initial_eps_h: 0.48,
            initial_eps_r: 0.495,
            refit_min_samples: 25,
            rule,
            consensus: ConsensusConfig::default(),
            ensemble: EnsembleConfig::default(),
            critic: CriticConfig::default(),
            encoder: LstmEncoderConfig::default(),
        };
        // α, L, τ_sim and τ_a: `consistency-il calibrate` on seeds 1000-1001 (docs/method.md); the
        // consensus radius and z: scripts/calibrate-consensus.sh on seeds 1000-1002.
        let mut s = match env {
            EnvKind::Panda => Settings {
                target_rate: 0.1,
                segment_len: 5,
                rule: ConsistencyConfig {
                    tau_sim: 0.99,
                    tau_a: 0.3,
                    ..rule
                },
                consensus: ConsensusConfig {
                    radius: 1.5,
                    z: 3.0,
                    ..ConsensusConfig::default()
                },
                ..base
            },
            EnvKind::Lander => Settings {
                target_rate: 0.02,
                segment_len: 8,
                rule: ConsistencyConfig {
                    tau_sim: 0.99,
                    tau_a: 0.3,
                    ..rule
                },
                consensus: ConsensusConfig {
                    radius: 1.5,
                    z: 5.0,
                    ..ConsensusConfig::default()
                },
                iterations: 3,
                steps_per_iteration: 1000,
                eval_episodes: 5,
                bc_initial_steps: 400,
                bc_steps_per_iteration: 150,
                critic_initial_steps: 200,
                critic_steps_per_iteration: 100,
                ..base
            },
        };
        if profile == Profile::Quick {
            s.iterations = 2;
            s.steps_per_iteration /= 2;
            s.eval_episodes = s.eval_episodes.div_ceil(2);
            s.bc_initial_steps /= 2;
            s.bc_steps_per_iteration /= 2;
            s.critic_initial_steps /= 2;
            s.critic_steps_per_iteration /= 2;
            s.encoder_steps /= 2;
        }
        s
    }

    /// Applies `overrides` on top of `self`.
    pub fn with_overrides(mut self, o: &Overrides) -> Settings {
        macro_rules! set {
            ($($field:ident),*) => { $( if let Some(v) = o.$field { self.$field = v; } )* };
        }
        set!(
            iterations,
            steps_per_iteration,
            eval_episodes,
            bc_initial_steps,
            bc_steps_per_iteration,
            critic_initial_steps,
            critic_steps_per_iteration,
            encoder_steps,
            segment_len,
            target_rate
        );
        if let Some(v) = o.tau_sim {
            self.rule.tau_sim = v;
        }
        if let Some(v) = o.tau_a {
            self.rule.tau_a = v;
        }
        if let Some(v) = o.tau_frac {
            self.rule.tau_frac = v;
        }
        if let Some(v) = o.k {
            self.rule.k = v;
        }
        if let Some(v) = o.rho {
            self.rule.rho = v;
        }
        if let Some(v) = o.encoder_temperature {
            self.encoder.temperature = v;
        }
        if let Some(v) = o.radius {
            self.consensus.radius = v;
        }
        if let Some(v) = o.z {
            self.consensus.z = v;
        }
        if let Some(v) = o.min_support {
            self.consensus.min_support = v;
        }
        if let Some(v) = o.k_steps {
            self.consensus.k_steps = v;
        }
        self
    }

    /// Checks ranges that would make a run meaningless.
    pub fn validate(&self) -> Result<(), RunError> {
        let bad = |what: &str, why: String| Err(RunError::Config(format!("{what}: {why}")));
        if self.segment_len == 0 {
            return bad("segment_len", "must be >= 1".into());
        }
        if !(self.target_rate > 0.0 && self.target_rate < 1.0) {
            return bad(
                "target_rate",
                format!("must be in (0, 1), got {}", self.target_rate),
            );
        }
        if !(0.0..0.9).contains(&self.holdout_fraction) {
            return bad(
                "holdout_fraction",
                format!("must be in [0, 0.9), got {}", self.holdout_fraction),
            );
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "must be >= 1".into());
        }
        if self.bc_initial_steps == 0 {
            return bad("bc_initial_steps", "must be >= 1".into());
        }
        self.rule
            .validate()
            .map_err(|e| RunError::Config(format!("consistency rule: {e}")))?;
        self.consensus
            .validate()
            .map_err(|e| RunError::Config(format!("consensus rule: {e}")))?;
        Ok(())
    }
}
