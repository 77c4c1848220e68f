//! Budgets, thresholds and model sizes of a run: per-environment, per-profile defaults
//! ([`Settings::defaults`]) plus the config's [`SettingOverrides`]. The resolved [`Settings`] are
//! written into every result.
//!
//! Every setting has one name, its path in the result's `settings`: `iterations`,
//! `rule.tau_sim`, `encoder.temperature`... The same name is a `--set` key
//! (`--set rule.tau_sim=0.97`) and a key of an experiment config's `[settings]` table
//! (`rule.tau_sim = 0.97`, or `tau_sim = 0.97` under `[settings.rule]`). Adding a field to
//! [`Settings`] (and its default to [`Settings::defaults`]) is all it takes to add a setting.

use super::auto::AutoSettings;
use super::truth_probe::TruthProbe;
use super::{Profile, RunError};
use crate::env::panda::PandaApproach;
use crate::env::{EnvKind, Wind};
use crate::models::{CriticConfig, EnsembleConfig, LstmEncoderConfig};
use consistency_core::consensus::FlatConsensus;
use consistency_core::ConsistencyConfig;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// κ of the consensus rule's noise-aware mode, the harness default on both environments
/// (docs/consensus.md, "Noise-aware mode").
pub const NOISE_KAPPA: f32 = 2.0;
/// The noise-aware mode's block gate, the harness default on both environments: a block is altered
/// only when its squared residuals exceed 120 times what clean labels are expected to have.
/// Calibrated in the learning loop on seeds 1000-1004 for each environment (docs/consensus.md,
/// "Raising the lander's block gate" and "Raising Panda's block gate"): against the earlier 30 it
/// met the clean-feedback targets on the lander (admitted error 0.005, 0.5% of clean labels altered,
/// against 0.024 and 5.5%) and made sparse noise less harmful on both (admitted/raw at p 0.25: lander
/// 1.07 against 1.17, Panda 1.02 against 1.10), at the price of hardly altering noisy labels at p 1.
pub const NOISE_GATE: f32 = 120.0;

/// Panda's default [`Settings::noise_scale`] on every action dimension: a noise level's σ is in
/// units of one third of panda-gym's action unit, so the medium level (σ 0.3) moves the hand by
/// 0.5 cm per step instead of 1.5 cm. At scale 1 the noise crosses the scripted expert's 1 cm
/// precision every step and every arm, the clean-label oracle included, ends at 0% under executed
/// noise (docs/notebook/2026-12-24-dart-check.md); at 1/3 ThriftyDAgger at medium demo and
/// feedback noise sits in the paper's band (docs/notebook/2026-12-24-panda-regime.md, seeds
/// 1000-1004, `harness/configs/calibration/panda-regime.toml`).
pub const PANDA_NOISE_SCALE: f32 = 1.0 / 3.0;
/// The lander's default wind: Gymnasium's own default with `enable_wind=True` (`wind_power` 15,
/// `turbulence_power` 1.5), under which ThriftyDAgger with 10 medium-noise demos and medium executed
/// feedback lands 71.6% on calibration seeds 1000-1004 (the clean-label oracle 71.6%; calm, v3.2: 99.2%),
/// against 86.0% at 10 / 1.0 and 54.8% at 20 / 2.0 (`harness/configs/calibration/lander-wind.toml`,
/// docs/notebook/2026-12-25-lander-wind.md). Gymnasium's heuristic lands 82% there, 99% calm, so
/// the learner has room below the expert. The calm lander is `lander.wind_power=0
/// lander.turbulence_power=0`.
pub const LANDER_WIND: Wind = Wind {
    wind_power: 15.0,
    turbulence_power: 1.5,
};

/// Everything a run needs beyond [`super::RunConfig`]'s experimental factors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Online iterations after the bootstrap iteration 0.
    pub iterations: usize,
    /// Environment steps collected per online iteration (the episode in progress is finished).
    pub steps_per_iteration: usize,
    /// Robot-only evaluation episodes after each iteration's training (same seeds every iteration;
    /// their rollouts feed the critic).
    pub eval_episodes: usize,
    /// Episodes of the final evaluation of the trained policy, on layouts not solved at reset.
    pub final_eval_episodes: usize,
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
    /// The consensus rule's thresholds (rule family `consensus`; its radius also sets the
    /// similarity gate of `similarity-only` there).
    pub consensus: FlatConsensus,
    /// The run-level gate of the consensus rule's noise-aware mode (off when `ratio` is 0).
    #[serde(default)]
    pub run_gate: RunGate,
    /// Ensemble policy.
    pub ensemble: EnsembleConfig,
    /// Risk critic.
    pub critic: CriticConfig,
    /// Segment encoder.
    pub encoder: LstmEncoderConfig,
    /// A probe, not part of any method (0, the default, is off): this much is added to the first
    /// action dimension of the run's first admitted online label on its way into the training
    /// buffer (subtracted instead when adding would leave the action bounds). The label metrics
    /// still describe the filter's output. A run with a tiny ε against the same run without it
    /// measures how far a run's outcome moves when one label changes by an amount too small to
    /// matter (docs/REPRODUCTION.md, "The chaos floor").
    #[serde(default, skip_serializing_if = "is_zero")]
    pub probe_label_epsilon: f32,
    /// Rule family `consensus`: a transition-aware context (0, the default, is off). Each step's
    /// context features are followed by their change over the step, `context(o_{t+1}) −
    /// context(o_t)`, standardised on the demos and multiplied by this gain, so that the
    /// consensus asks "was the expert in the same situation, and did the same thing happen?".
    /// Meant for feedback noise that is `recorded` (the clean action ran): there the change
    /// tells what was executed and the nearest steps' labels form an inverse-dynamics reference.
    /// Under `executed` noise the change follows the noisy label under test, so the consensus
    /// agrees with it and the filter alters nothing; leave it off there (docs/consensus.md,
    /// "A transition-aware context").
    #[serde(default, skip_serializing_if = "is_zero")]
    pub transition_context_gain: f32,
    /// A probe, not part of any method ([`CleanLabelProbe::Off`], the default, is off): a
    /// consensus filter's admitted labels are replaced by the clean expert action on the steps
    /// where its consensus was supported, or on those where it was not. The two arms split the
    /// oracle's gain by where a memory-based filter can act (docs/consensus.md, "A
    /// transition-aware context"). The label metrics describe the labels admitted, probe
    /// included; the filter's memory is not changed.
    #[serde(default, skip_serializing_if = "CleanLabelProbe::is_off")]
    pub probe_clean_labels: CleanLabelProbe,
    /// An ablation of the consistency methods ([`ChangedLabels::Admit`], the default, is the
    /// method): what becomes of the labels the filter changed (corrected steps, the steps of a
    /// substituted or re-asked chunk, shrunk labels). With [`ChangedLabels::Drop`] only the labels
    /// the filter left as they were reach the human buffer, so the filter acts by detection
    /// alone and adds no label of its own. With [`ChangedLabels::Ask`] each of them is replaced by
    /// a fresh label from the (noisy) expert at the same state, counted as an expert step. The
    /// filter's memory stores what the filter admitted either way. It asks whether a filter's
    /// corrections or its detection carry its effect (docs/consensus.md, "What to do with a
    /// flagged label").
    #[serde(default, skip_serializing_if = "ChangedLabels::is_admit")]
    pub changed_labels: ChangedLabels,
    /// Panda only: how the scripted expert approaches the cube ([`PandaApproach::Switch`], the
    /// default, or [`PandaApproach::Funnel`], whose clean labels stay continuous under executed
    /// noise; docs/environments.md). Setting it on the lander is an error.
    #[serde(default, skip_serializing_if = "PandaApproach::is_switch")]
    pub panda_approach: PandaApproach,
    /// Per-action-dimension multipliers of the σ of every noise process (bootstrap demos and
    /// online feedback): dimension `d` gets `N(0, (σ · noise_scale[d])²)`. Empty is 1 on every
    /// dimension (the lander's default); Panda's default is [`PANDA_NOISE_SCALE`] on every
    /// dimension, `[1, 1, 1, 1]` is the regime of reproduction v3.2. Set to the clean expert's
    /// per-dimension action standard deviation, it
    /// reads σ as "on the normalised action" (actions standardised per dimension, as
    /// imitation-learning pipelines do): `cargo run --release -p harness --example
    /// expert_action_scale -- panda` prints those (docs/environments.md).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub noise_scale: Vec<f32>,
    /// The lander's wind (`lander.wind_power`, `lander.turbulence_power`; Gymnasium's
    /// `enable_wind`, see [`Wind`]). The lander's default is [`LANDER_WIND`]; both 0 is the calm
    /// lander (every other environment's only value), which leaves the key out of the result.
    #[serde(default, skip_serializing_if = "Wind::is_calm")]
    pub lander: Wind,
    /// Method `huber`: the Huber threshold δ on the norm of an online label's action error
    /// (action units; > 0): squared error up to δ, linear beyond (docs/method.md, "The
    /// alternatives"). Written in a result only when it is not the default [`HUBER_DELTA`].
    #[serde(default = "huber_delta", skip_serializing_if = "is_huber_delta")]
    pub huber_delta: f32,
    /// Method `small-loss`: the fraction q of online labels, in [0, 1), left out of each update,
    /// those with the highest squared error under the policy before the update. Written only when
    /// not the default [`SMALL_LOSS_FRACTION`].
    #[serde(
        default = "small_loss_fraction",
        skip_serializing_if = "is_small_loss_fraction"
    )]
    pub small_loss_fraction: f32,
    /// Method `ensemble-weight`: the radius r (action units; ≥ 0) within which an ensemble
    /// member agrees with an online label; the label's weight at each update is the share of
    /// members that agree. Written only when not the default [`ENSEMBLE_WEIGHT_RADIUS`].
    #[serde(
        default = "ensemble_weight_radius",
        skip_serializing_if = "is_ensemble_weight_radius"
    )]
    pub ensemble_weight_radius: f32,
    /// Method `idm-relabel`: an online label is replaced by the inverse-dynamics model's action
    /// for its transition when the two differ by more than τ (action units; ≥ 0; 0 relabels
    /// every label). Written only when not the default [`IDM_RELABEL_TAU`].
    #[serde(
        default = "idm_relabel_tau",
        skip_serializing_if = "is_idm_relabel_tau"
    )]
    pub idm_relabel_tau: f32,
    /// A probe, not part of any method ([`TruthProbe::Off`], the default, is off): a truth-based
    /// ceiling of one filter decision applied to every online episode's admitted labels (drop
    /// exactly the corrupted labels, clean one action dimension, every supported label to its
    /// consensus; [`TruthProbe`]).
    #[serde(default, skip_serializing_if = "TruthProbe::is_off")]
    pub probe_truth: TruthProbe,
    /// `--rule auto`'s decision table (`auto.tail_share`, …; [`AutoSettings`]); read by that rule
    /// only.
    #[serde(default, skip_serializing_if = "AutoSettings::is_default")]
    pub auto: AutoSettings,
}

/// Default of [`Settings::huber_delta`]: the best of 0.1, 0.3 and 1.0 by mean success on both
/// environments (recorded `mix` noise, seeds 1000-1001, harness/configs/calibration/alternatives.toml;
/// 56.0 / 58.0 / 58.5%, docs/notebook/2026-12-25-human-noise.md).
pub const HUBER_DELTA: f32 = 1.0;
/// Default of [`Settings::small_loss_fraction`]: the best of 0.1, 0.2 and 0.4 (56.5 / 40.5 /
/// 36.5%; calibrated likewise).
pub const SMALL_LOSS_FRACTION: f32 = 0.1;
/// Default of [`Settings::ensemble_weight_radius`]: the best of 0.2, 0.5 and 1.0 (33.0 / 36.0 /
/// 46.5%, below ThriftyDAgger's 50.0%; calibrated likewise).
pub const ENSEMBLE_WEIGHT_RADIUS: f32 = 1.0;
/// Default of [`Settings::idm_relabel_tau`]: the best of 0, 0.2 and 0.5 (62.0 / 65.5 / 67.0%;
/// calibrated likewise).
pub const IDM_RELABEL_TAU: f32 = 0.5;

fn huber_delta() -> f32 {
    HUBER_DELTA
}
fn is_huber_delta(v: &f32) -> bool {
    *v == HUBER_DELTA
}
fn small_loss_fraction() -> f32 {
    SMALL_LOSS_FRACTION
}
fn is_small_loss_fraction(v: &f32) -> bool {
    *v == SMALL_LOSS_FRACTION
}
fn ensemble_weight_radius() -> f32 {
    ENSEMBLE_WEIGHT_RADIUS
}
fn is_ensemble_weight_radius(v: &f32) -> bool {
    *v == ENSEMBLE_WEIGHT_RADIUS
}
fn idm_relabel_tau() -> f32 {
    IDM_RELABEL_TAU
}
fn is_idm_relabel_tau(v: &f32) -> bool {
    *v == IDM_RELABEL_TAU
}

/// What becomes of the labels a consistency filter changed ([`Settings::changed_labels`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum ChangedLabels {
    /// They reach the human buffer as the filter changed them (the method).
    #[default]
    Admit,
    /// They are left out of the human buffer.
    Drop,
    /// Each is replaced by a fresh label of the feedback expert (its noise drawn anew), which
    /// counts as an expert step of the round.
    Ask,
}

impl ChangedLabels {
    fn is_admit(&self) -> bool {
        *self == ChangedLabels::Admit
    }
}

/// Which admitted labels [`Settings::probe_clean_labels`] replaces by the clean expert action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum CleanLabelProbe {
    /// No label is replaced.
    #[default]
    Off,
    /// The labels of steps the consensus supported (at least `min_support` supporters).
    Supported,
    /// The labels of steps it did not support.
    Unsupported,
}

impl CleanLabelProbe {
    fn is_off(&self) -> bool {
        *self == CleanLabelProbe::Off
    }
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

impl Settings {
    /// The documented defaults for an environment and profile (see docs/method.md).
    pub fn defaults(env: EnvKind, profile: Profile) -> Settings {
        // τ_frac, k, ρ and τ_r at the core's defaults; τ_sim and τ_a per environment below.
        let rule = ConsistencyConfig::default();
        // Panda defaults; the lander (saturated by BC on clean demos, longer episodes) gets fewer,
        // longer iterations and fewer gradient steps to stay within its time budget.
        let base = Settings {
            iterations: 6,
            steps_per_iteration: 400,
            eval_episodes: 10,
            final_eval_episodes: 50,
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
            consensus: FlatConsensus::default(),
            run_gate: RunGate::default(),
            ensemble: EnsembleConfig::default(),
            critic: CriticConfig::default(),
            encoder: LstmEncoderConfig::default(),
            probe_label_epsilon: 0.0,
            transition_context_gain: 0.0,
            probe_clean_labels: CleanLabelProbe::Off,
            changed_labels: ChangedLabels::Admit,
            panda_approach: PandaApproach::Switch,
            noise_scale: Vec::new(),
            lander: Wind::CALM,
            huber_delta: HUBER_DELTA,
            small_loss_fraction: SMALL_LOSS_FRACTION,
            ensemble_weight_radius: ENSEMBLE_WEIGHT_RADIUS,
            idm_relabel_tau: IDM_RELABEL_TAU,
            probe_truth: TruthProbe::Off,
            auto: AutoSettings::default(),
        };
        // α, L, τ_sim and τ_a: `consistency-il calibrate` on seeds 1000-1001 (docs/method.md); the
        // consensus radius and z: scripts/calibrate-consensus.sh on seeds 1000-1002; the consensus
        // rule's noise-aware mode (κ, σ_d², gate): docs/consensus.md, "Noise-aware mode" (σ_d² is
        // the probe's pair estimate per environment, the gate from the loop on seeds 1000-1004).
        let mut s = match env {
            EnvKind::Panda => Settings {
                target_rate: 0.1,
                segment_len: 5,
                rule: ConsistencyConfig {
                    tau_sim: 0.99,
                    tau_a: 0.3,
                    ..rule
                },
                consensus: FlatConsensus {
                    radius: 1.5,
                    z: 3.0,
                    noise_kappa: NOISE_KAPPA,
                    noise_demo_var: 0.09,
                    noise_gate: NOISE_GATE,
                    ..FlatConsensus::default()
                },
                noise_scale: vec![PANDA_NOISE_SCALE; crate::env::panda::ACT_DIM],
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
                consensus: FlatConsensus {
                    radius: 1.5,
                    z: 5.0,
                    noise_kappa: NOISE_KAPPA,
                    noise_demo_var: 0.06,
                    noise_gate: NOISE_GATE,
                    ..FlatConsensus::default()
                },
                iterations: 3,
                steps_per_iteration: 1000,
                eval_episodes: 5,
                bc_initial_steps: 400,
                bc_steps_per_iteration: 150,
                critic_initial_steps: 200,
                critic_steps_per_iteration: 100,
                lander: LANDER_WIND,
                ..base
            },
        };
        if profile == Profile::Quick {
            s.iterations = 2;
            s.steps_per_iteration /= 2;
            s.eval_episodes = s.eval_episodes.div_ceil(2);
            s.final_eval_episodes = 10;
            s.bc_initial_steps /= 2;
            s.bc_steps_per_iteration /= 2;
            s.critic_initial_steps /= 2;
            s.critic_steps_per_iteration /= 2;
            s.encoder_steps /= 2;
        }
        s
    }

    /// The one way from defaults and overrides to the settings of a run: the defaults of `env` and
    /// `profile` with `overrides` applied (unknown names and mistyped values are errors), checked by
    /// [`Settings::validate`].
    pub fn resolve(
        env: EnvKind,
        profile: Profile,
        overrides: &SettingOverrides,
    ) -> Result<Settings, RunError> {
        let settings = apply_overrides(overrides, Settings::defaults(env, profile))?;
        settings.validate()?;
        if env != EnvKind::Lander && !settings.lander.is_calm() {
            return Err(RunError::Setting {
                key: "lander".into(),
                message: format!("{env} has no wind; lander.* settings are for the lander"),
            });
        }
        // An exempt action dimension the environment does not have would only fail at the first
        // filter decision, after the demos: refuse it here.
        if let Some(d) = settings.consensus.exempt_dims.iter().last() {
            let a_dim = crate::env::make_env(env)
                .map_err(|e| RunError::Config(e.to_string()))?
                .act_dim();
            if d >= a_dim {
                return Err(RunError::Config(format!(
                    "consensus.exempt_dims: {env} has {a_dim} action dimensions (0..{a_dim}), not {d}"
                )));
            }
        }
        if !settings.noise_scale.is_empty() {
            let a_dim = crate::env::make_env(env)
                .map_err(|e| RunError::Config(e.to_string()))?
                .act_dim();
            if settings.noise_scale.len() != a_dim {
                return Err(RunError::Config(format!(
                    "noise_scale: {env} has {a_dim} action dimensions, got {} scales",
                    settings.noise_scale.len()
                )));
            }
        }
        if env != EnvKind::Panda && !settings.panda_approach.is_switch() {
            return Err(RunError::Config(format!(
                "panda_approach: the {env} environment has no Panda expert (leave it at switch)"
            )));
        }
        Ok(settings)
    }

    /// Checks ranges that would make a run meaningless.
    pub fn validate(&self) -> Result<(), RunError> {
        let bad = |what: &str, why: String| Err(RunError::Config(format!("{what}: {why}")));
        if self.segment_len == 0 {
            return bad("segment_len", "must be >= 1".into());
        }
        if let Some(v) = self
            .noise_scale
            .iter()
            .find(|v| !(v.is_finite() && **v >= 0.0))
        {
            return bad("noise_scale", format!("must be finite and >= 0, got {v}"));
        }
        if self.steps_per_iteration == 0 {
            return bad(
                "steps_per_iteration",
                "must be >= 1 (an online iteration collects at least one episode)".into(),
            );
        }
        for (what, v) in [
            ("iterations", self.iterations),
            ("steps_per_iteration", self.steps_per_iteration),
            ("eval_episodes", self.eval_episodes),
            ("final_eval_episodes", self.final_eval_episodes),
        ] {
            if v > 10_000_000 {
                return bad(
                    what,
                    format!("{v} is more than a run can hold (at most 10000000)"),
                );
            }
        }
        // Sizes that set allocations before anything runs: bounded here, so that no setting can
        // abort a process for memory (issue 32). Model widths and batches far beyond any use.
        for (what, v, max) in [
            ("segment_len", self.segment_len, 10_000),
            ("refit_min_samples", self.refit_min_samples, 10_000_000),
            ("bc_initial_steps", self.bc_initial_steps, 10_000_000),
            (
                "bc_steps_per_iteration",
                self.bc_steps_per_iteration,
                10_000_000,
            ),
            (
                "critic_initial_steps",
                self.critic_initial_steps,
                10_000_000,
            ),
            (
                "critic_steps_per_iteration",
                self.critic_steps_per_iteration,
                10_000_000,
            ),
            ("encoder_steps", self.encoder_steps, 10_000_000),
            ("ensemble.members", self.ensemble.members, 64),
            ("ensemble.hidden", self.ensemble.hidden, 4096),
            ("ensemble.batch", self.ensemble.batch, 65_536),
            ("critic.hidden", self.critic.hidden, 4096),
            ("critic.batch", self.critic.batch, 65_536),
            ("encoder.hidden", self.encoder.hidden, 4096),
            ("encoder.embed_dim", self.encoder.embed_dim, 4096),
            ("encoder.batch", self.encoder.batch, 65_536),
        ] {
            if v > max {
                return bad(
                    what,
                    format!("{v} is more than a run can hold (at most {max})"),
                );
            }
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
        if self.final_eval_episodes == 0 {
            return bad("final_eval_episodes", "must be >= 1".into());
        }
        if self.bc_initial_steps == 0 {
            return bad("bc_initial_steps", "must be >= 1".into());
        }
        if !self.probe_label_epsilon.is_finite() || self.probe_label_epsilon.abs() > 0.1 {
            return bad(
                "probe_label_epsilon",
                format!(
                    "must be finite and at most 0.1 in size (a probe of a negligible change), got {}",
                    self.probe_label_epsilon
                ),
            );
        }
        if !self.transition_context_gain.is_finite() || self.transition_context_gain < 0.0 {
            return bad(
                "transition_context_gain",
                format!(
                    "must be finite and >= 0, got {}",
                    self.transition_context_gain
                ),
            );
        }
        for (what, v, ok, expected) in [
            (
                "huber_delta",
                self.huber_delta,
                self.huber_delta > 0.0,
                "finite and > 0",
            ),
            (
                "small_loss_fraction",
                self.small_loss_fraction,
                (0.0..1.0).contains(&self.small_loss_fraction),
                "in [0, 1)",
            ),
            (
                "ensemble_weight_radius",
                self.ensemble_weight_radius,
                self.ensemble_weight_radius >= 0.0,
                "finite and >= 0",
            ),
            (
                "idm_relabel_tau",
                self.idm_relabel_tau,
                self.idm_relabel_tau >= 0.0,
                "finite and >= 0",
            ),
        ] {
            if !(ok && v.is_finite()) {
                return bad(what, format!("must be {expected}, got {v}"));
            }
        }
        self.rule
            .validate()
            .map_err(|e| RunError::Config(format!("consistency rule: {e}")))?;
        self.consensus
            .validate()
            .map_err(|e| RunError::Config(format!("consensus rule: {e}")))?;
        self.run_gate.validate()?;
        self.lander.validate().map_err(|e| match e {
            crate::env::EnvError::InvalidParameter { name, .. } => RunError::Setting {
                key: format!("lander.{name}"),
                message: e.to_string(),
            },
            other => RunError::Env(other),
        })?;
        Ok(())
    }
}

/// The run-level gate of the consensus rule's noise-aware mode
/// (`consensus.noise_kappa` > 0): whether this run's feedback is noisier than its
/// memory explains, judged from every decision so far.
///
/// The filter sums, over the supported steps of every decision of the run, the squared residual
/// to the consensus and the squared residual a clean label is expected to have
/// ([`consistency_core::ResidualTally`]). The first filtered episode uses the block gate
/// `consensus.noise_gate`. From then on the gate is *open* (block gate `open`) while the tally's
/// ratio exceeds `ratio`, and *closed* otherwise (no label is altered). A single block's ratio is
/// too noisy to tell clean from noisy feedback; the run's ratio is not (docs/consensus.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunGate {
    /// Tally ratio above which the gate is open; 0 switches the run-level gate off (the block gate
    /// `consensus.noise_gate` is then used for every episode).
    pub ratio: f32,
    /// The block gate (`consensus.noise_gate`'s meaning) while the run-level gate is open.
    pub open: f32,
}

impl Default for RunGate {
    fn default() -> Self {
        RunGate {
            ratio: 0.0,
            open: 0.0,
        }
    }
}

impl RunGate {
    /// Checks that both values are finite and non-negative.
    pub fn validate(&self) -> Result<(), RunError> {
        for (what, v) in [("run_gate.ratio", self.ratio), ("run_gate.open", self.open)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(RunError::Config(format!(
                    "{what}: must be finite and >= 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// Overrides of [`Settings`], nested as the result's `settings` (`{"rule": {"tau_sim": 0.97}}`):
/// the project's one dotted-settings engine ([`consistency_service::Overrides`]), parsed from any
/// serde format (an experiment config's `[settings]` table) or from dotted `KEY=VALUE` pairs;
/// checked against [`Settings`] by [`Settings::resolve`].
pub type SettingOverrides = consistency_service::Overrides;

impl From<consistency_service::OverrideError> for RunError {
    fn from(e: consistency_service::OverrideError) -> Self {
        RunError::Setting {
            key: e.key,
            message: e.message,
        }
    }
}

/// `base` with `overrides` applied (every overridden name must exist; the result must
/// deserialise as [`Settings`]), then the consensus keys set checked against the test they select
/// (a key that test does not read is an error naming it).
fn apply_overrides(overrides: &SettingOverrides, base: Settings) -> Result<Settings, RunError> {
    // Settings left out of the JSON at their default (so that results without them record the
    // same settings as before they existed) can still be set.
    let omitted = [
        ("probe_label_epsilon", Value::from(base.probe_label_epsilon)),
        (
            "transition_context_gain",
            Value::from(base.transition_context_gain),
        ),
        (
            "probe_clean_labels",
            serde_json::to_value(base.probe_clean_labels).unwrap_or(Value::Null),
        ),
        (
            "changed_labels",
            serde_json::to_value(base.changed_labels).unwrap_or(Value::Null),
        ),
        ("huber_delta", Value::from(base.huber_delta)),
        ("small_loss_fraction", Value::from(base.small_loss_fraction)),
        (
            "ensemble_weight_radius",
            Value::from(base.ensemble_weight_radius),
        ),
        ("idm_relabel_tau", Value::from(base.idm_relabel_tau)),
        (
            "consensus.exempt_dims",
            serde_json::to_value(base.consensus.exempt_dims).unwrap_or(Value::Null),
        ),
        (
            "panda_approach",
            serde_json::to_value(base.panda_approach).unwrap_or(Value::Null),
        ),
        (
            "noise_scale",
            serde_json::to_value(&base.noise_scale).unwrap_or(Value::Null),
        ),
        (
            "lander",
            serde_json::to_value(base.lander).unwrap_or(Value::Null),
        ),
        (
            "probe_truth",
            serde_json::to_value(base.probe_truth).unwrap_or(Value::Null),
        ),
        (
            "auto",
            serde_json::to_value(base.auto).unwrap_or(Value::Null),
        ),
    ];
    let settings = overrides.apply_with(base, &omitted)?;
    let keys = overrides.keys_in("consensus");
    settings
        .consensus
        .check_keys(keys.iter().map(String::as_str))
        .map_err(|e| match e {
            consistency_core::Error::InvalidConfig {
                field, expected, ..
            } => RunError::Setting {
                key: format!("consensus.{field}"),
                message: expected.into_owned(),
            },
            other => RunError::Config(other.to_string()),
        })?;
    Ok(settings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_consensus_defaults_are_the_cores_presets() {
        // One measured default (issue 31, item 1): the harness's consensus rule on each
        // environment is the core's preset of that name, so a user who takes
        // `ConsensusConfig::preset(Preset::Panda)` gets the rule the harness measured.
        use consistency_core::consensus::{ConsensusConfig, Preset};
        for (env, preset) in [
            (EnvKind::Panda, Preset::Panda),
            (EnvKind::Lander, Preset::Lander),
        ] {
            for profile in [Profile::Paper, Profile::Quick] {
                let d = Settings::resolve(env, profile, &SettingOverrides::default()).unwrap();
                assert_eq!(
                    ConsensusConfig::from(&d.consensus),
                    ConsensusConfig::preset(preset),
                    "{env:?} {profile:?}"
                );
            }
        }
    }

    #[test]
    fn dotted_names_reach_nested_settings() {
        let o = SettingOverrides::from_pairs(&["rule.tau_sim=0.97", "iterations=2"]).unwrap();
        let s = Settings::resolve(EnvKind::Lander, Profile::Paper, &o).unwrap();
        assert_eq!(s.rule.tau_sim, 0.97);
        assert_eq!(s.iterations, 2);
        let toml: SettingOverrides =
            toml::from_str("iterations = 2\n[rule]\ntau_sim = 0.97").unwrap();
        assert_eq!(toml, o);
    }

    #[test]
    fn the_consensus_noise_mode_is_set_by_name() {
        let o = SettingOverrides::from_pairs(&[
            "consensus.noise_kappa=2",
            "consensus.noise_demo_var=0.09",
            "consensus.noise_gate=10",
            "consensus.noise_min_weight=0.4",
        ])
        .unwrap();
        let s = Settings::resolve(EnvKind::Panda, Profile::Paper, &o).unwrap();
        assert_eq!(
            (
                s.consensus.noise_kappa,
                s.consensus.noise_demo_var,
                s.consensus.noise_gate,
                s.consensus.noise_min_weight
            ),
            (2.0, 0.09, 10.0, 0.4)
        );
        let toml: SettingOverrides = toml::from_str(
            "[consensus]\nnoise_kappa = 2\nnoise_demo_var = 0.09\nnoise_gate = 10\nnoise_min_weight = 0.4",
        )
        .unwrap();
        assert_eq!(toml, o);
        // On by default in the harness (off in the core), with each environment's demo label
        // variance; `noise_kappa=0` switches it off; a bad value is an error naming it.
        for (env, var, gate) in [
            (EnvKind::Panda, 0.09, NOISE_GATE),
            (EnvKind::Lander, 0.06, NOISE_GATE),
        ] {
            let d = Settings::resolve(env, Profile::Paper, &SettingOverrides::default()).unwrap();
            let c = d.consensus;
            assert_eq!(
                (c.noise_kappa, c.noise_demo_var, c.noise_gate),
                (NOISE_KAPPA, var, gate)
            );
            assert_eq!(d.run_gate, RunGate::default());
        }
        assert_eq!(FlatConsensus::default().noise_kappa, 0.0);
        let off = SettingOverrides::from_pairs(&["consensus.noise_kappa=0"]).unwrap();
        let d = Settings::resolve(EnvKind::Panda, Profile::Paper, &off).unwrap();
        assert_eq!(d.consensus.noise_kappa, 0.0);
        let rg = SettingOverrides::from_pairs(&["run_gate.ratio=2", "run_gate.open=0.5"]).unwrap();
        let d = Settings::resolve(EnvKind::Lander, Profile::Paper, &rg).unwrap();
        assert_eq!(
            d.run_gate,
            RunGate {
                ratio: 2.0,
                open: 0.5
            }
        );
        let bad_rg = SettingOverrides::from_pairs(&["run_gate.ratio=-1"]).unwrap();
        let e = Settings::resolve(EnvKind::Lander, Profile::Paper, &bad_rg).unwrap_err();
        assert!(e.to_string().contains("run_gate.ratio"), "{e}");
        let bad = SettingOverrides::from_pairs(&["consensus.noise_kappa=-1"]).unwrap();
        let e = Settings::resolve(EnvKind::Panda, Profile::Paper, &bad).unwrap_err();
        assert!(e.to_string().contains("noise_kappa"), "{e}");
    }

    #[test]
    fn exempt_action_dimensions_are_set_by_name_and_left_out_at_their_default() {
        let default =
            Settings::resolve(EnvKind::Panda, Profile::Paper, &SettingOverrides::default())
                .unwrap();
        let json = serde_json::to_string(&default).unwrap();
        assert!(!json.contains("exempt_dims"), "{json}");
        let o = SettingOverrides::from_pairs(&["consensus.exempt_dims=[3]"]).unwrap();
        let s = Settings::resolve(EnvKind::Panda, Profile::Paper, &o).unwrap();
        assert_eq!(s.consensus.exempt_dims.iter().collect::<Vec<_>>(), vec![3]);
        assert!(serde_json::to_string(&s)
            .unwrap()
            .contains("\"exempt_dims\":[3]"));
        let toml: SettingOverrides = toml::from_str("[consensus]\nexempt_dims = [3]").unwrap();
        assert_eq!(toml, o);
        for bad in ["consensus.exempt_dims=[64]", "consensus.exempt_dims=3"] {
            let o = SettingOverrides::from_pairs(&[bad]).unwrap();
            let e = Settings::resolve(EnvKind::Panda, Profile::Paper, &o).unwrap_err();
            assert!(e.to_string().contains("exempt_dims"), "{bad}: {e}");
        }
        // The lander's actions have two dimensions: dimension 3 is refused before any run.
        let e = Settings::resolve(EnvKind::Lander, Profile::Paper, &o).unwrap_err();
        assert!(
            e.to_string().contains("lander has 2 action dimensions"),
            "{e}"
        );
        let one = SettingOverrides::from_pairs(&["consensus.exempt_dims=[1]"]).unwrap();
        assert!(Settings::resolve(EnvKind::Lander, Profile::Paper, &one).is_ok());
    }

    #[test]
    fn the_landers_wind_is_set_by_name_checked_and_left_out_when_calm() {
        let resolve = |pairs: &[&str]| {
            let o = SettingOverrides::from_pairs(pairs).unwrap();
            Settings::resolve(EnvKind::Lander, Profile::Paper, &o).unwrap()
        };
        // The lander blows LANDER_WIND by default, and the result says so.
        let windy = resolve(&[]);
        assert_eq!(windy.lander, LANDER_WIND);
        assert!(!windy.lander.is_calm());
        assert!(serde_json::to_string(&windy)
            .unwrap()
            .contains("\"lander\":{\"wind_power\":15.0,\"turbulence_power\":1.5}"));
        // Panda is calm by default.
        let panda = Settings::resolve(EnvKind::Panda, Profile::Paper, &SettingOverrides::default())
            .unwrap();
        assert!(panda.lander.is_calm());
        // The calm lander is one setting away (both values), and leaves the key out of the result;
        // read back, the missing key is the calm again.
        let calm = resolve(&["lander.wind_power=0", "lander.turbulence_power=0"]);
        assert!(calm.lander.is_calm());
        let json = serde_json::to_string(&calm).unwrap();
        assert!(!json.contains("wind_power"), "{json}");
        let back: Settings = serde_json::from_str(&json).unwrap();
        assert_eq!(back, calm);
        // One value alone keeps the other's default.
        assert_eq!(
            resolve(&["lander.wind_power=0"]).lander,
            Wind::new(0.0, 1.5).unwrap()
        );
        let o =
            SettingOverrides::from_pairs(&["lander.wind_power=20", "lander.turbulence_power=2"])
                .unwrap();
        let s = Settings::resolve(EnvKind::Lander, Profile::Paper, &o).unwrap();
        assert_eq!(s.lander, Wind::new(20.0, 2.0).unwrap());
        let toml: SettingOverrides =
            toml::from_str("[lander]\nwind_power = 20\nturbulence_power = 2").unwrap();
        assert_eq!(toml, o);
        for (pair, key) in [
            ("lander.wind_power=-1", "lander.wind_power"),
            ("lander.turbulence_power=-0.5", "lander.turbulence_power"),
            ("lander.wind_power=1e9", "lander.wind_power"),
            ("lander.gust=1", "lander.gust"),
        ] {
            let o = SettingOverrides::from_pairs(&[pair]).unwrap();
            match Settings::resolve(EnvKind::Lander, Profile::Paper, &o) {
                Err(RunError::Setting { key: got, .. }) => assert_eq!(got, key, "{pair}"),
                other => panic!("{pair}: {other:?}"),
            }
        }
        // Panda has no wind.
        let e = Settings::resolve(EnvKind::Panda, Profile::Paper, &o).unwrap_err();
        assert!(e.to_string().contains("panda has no wind"), "{e}");
    }

    #[test]
    fn unknown_and_mistyped_settings_are_errors() {
        for (pair, needle) in [
            ("iteratons=2", "iteratons"),
            ("rule.tau_x=1", "rule.tau_x"),
            ("iterations=many", "iterations"),
            ("iterations.x=1", "iterations"),
        ] {
            let o = SettingOverrides::from_pairs(&[pair]).unwrap();
            let e = Settings::resolve(EnvKind::Panda, Profile::Quick, &o).unwrap_err();
            assert!(e.to_string().contains(needle), "{pair}: {e}");
        }
    }

    /// Every size-like setting, set absurdly large, is refused when the settings resolve, naming
    /// it, before anything is allocated (issue 32: `consensus.k_steps=1000000000000` used to abort
    /// the process).
    #[test]
    fn absurd_sizes_are_refused_before_any_allocation() {
        for key in [
            "iterations",
            "steps_per_iteration",
            "eval_episodes",
            "final_eval_episodes",
            "segment_len",
            "refit_min_samples",
            "bc_initial_steps",
            "bc_steps_per_iteration",
            "critic_initial_steps",
            "critic_steps_per_iteration",
            "encoder_steps",
            "rule.k",
            "consensus.k_segments",
            "consensus.k_steps",
            "ensemble.members",
            "ensemble.hidden",
            "ensemble.batch",
            "critic.hidden",
            "critic.batch",
            "encoder.hidden",
            "encoder.embed_dim",
            "encoder.batch",
        ] {
            let o = SettingOverrides::from_pairs(&[format!("{key}=1000000000000")]).unwrap();
            let e = Settings::resolve(EnvKind::Panda, Profile::Quick, &o)
                .expect_err(key)
                .to_string();
            let leaf = key.rsplit('.').next().unwrap();
            assert!(e.contains(leaf), "{key}: {e}");
        }
    }
}
