//! The calibration of α, L, τ_sim and τ_a (docs/method.md, "Calibration"), on seeds ≥ 1000 only.
//!
//! Stage 1 (α, L): ThriftyDAgger under the given noise, every pair of candidate target rates and
//! segment lengths; the highest mean success wins, ties broken by fewer expert steps. Stage 2
//! (τ_sim, τ_a, with τ_frac, k, ρ at their defaults): `full` under the same noise with stage 1's α
//! and L; the highest mean success wins, ties broken by lower label error. Each candidate is scored
//! by the means over the calibration seeds of the runs' success rate, label error and expert steps.

use crate::env::EnvKind;
use crate::noise::Noise;
use crate::noise::NoiseLevel;
use crate::run::{execute, Method, Profile, RunConfig, RunError, SettingOverrides};
use serde_json::json;

/// Calibration seeds start at or above this (evaluation uses seeds 0, 1, 2, ...).
pub const FIRST_CALIBRATION_SEED: u64 = 1000;

/// What to calibrate and on which candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Environment.
    pub env: EnvKind,
    /// First calibration seed (≥ [`FIRST_CALIBRATION_SEED`]).
    pub first_seed: u64,
    /// Number of calibration seeds (≥ 1).
    pub seeds: u64,
    /// Budget profile of the calibration runs.
    pub profile: Profile,
    /// Bootstrap-demo noise of the calibration runs.
    pub demo_noise: Noise,
    /// Online-feedback noise of the calibration runs.
    pub feedback_noise: Noise,
    /// Candidate target intervention rates α (stage 1).
    pub rates: Vec<f32>,
    /// Candidate segment lengths L (stage 1).
    pub lens: Vec<usize>,
    /// Candidate similarity thresholds τ_sim (stage 2).
    pub tau_sims: Vec<f32>,
    /// Candidate action thresholds τ_a (stage 2).
    pub tau_as: Vec<f32>,
}

impl Calibration {
    /// The documented procedure for `env`: seeds 1000 and 1001, paper budget, medium noise,
    /// α ∈ {0.02, 0.05, 0.1}, L ∈ {5, 8}, τ_sim ∈ {0.9, 0.97, 0.99}, τ_a ∈ {0.3, 0.5}.
    pub fn new(env: EnvKind) -> Self {
        Calibration {
            env,
            first_seed: FIRST_CALIBRATION_SEED,
            seeds: 2,
            profile: Profile::Paper,
            demo_noise: NoiseLevel::Medium.spec().into(),
            feedback_noise: NoiseLevel::Medium.spec().into(),
            rates: vec![0.02, 0.05, 0.1],
            lens: vec![5, 8],
            tau_sims: vec![0.9, 0.97, 0.99],
            tau_as: vec![0.3, 0.5],
        }
    }

    /// The config of the stage's runs (seed 0; each candidate runs every calibration seed).
    pub fn base(&self, method: Method) -> RunConfig {
        let mut c = RunConfig::new(self.env, method);
        c.profile = self.profile;
        c.demo_noise = self.demo_noise;
        c.feedback_noise = self.feedback_noise;
        c
    }

    /// Checks the seeds and that both stages have candidates (done by each stage, too).
    pub fn validate(&self) -> Result<(), CalibrationError> {
        if self.first_seed < FIRST_CALIBRATION_SEED {
            return Err(CalibrationError::Seeds(self.first_seed));
        }
        if self.seeds == 0 {
            return Err(CalibrationError::NoSeeds);
        }
        if self.rates.is_empty() || self.lens.is_empty() {
            return Err(CalibrationError::NoCandidates { stage: 1 });
        }
        if self.tau_sims.is_empty() || self.tau_as.is_empty() {
            return Err(CalibrationError::NoCandidates { stage: 2 });
        }
        Ok(())
    }

    fn score(&self, mut config: RunConfig) -> Result<Score, CalibrationError> {
        let (mut success, mut label_error, mut expert_steps) = (0.0, 0.0, 0.0);
        for seed in self.first_seed..self.first_seed + self.seeds {
            config.seed = seed;
            let r = execute(&config, &|_| {})?;
            success += r.success_rate;
            label_error += r.labels.label_error_mean;
            expert_steps += r.expert_steps as f64;
        }
        let n = self.seeds as f64;
        Ok(Score {
            success: success / n,
            label_error: label_error / n,
            expert_steps: expert_steps / n,
        })
    }

    /// Stage 1: every (α, L) with ThriftyDAgger; `on_row` sees each candidate as it is scored.
    /// Returns the chosen pair.
    pub fn stage1(
        &self,
        on_row: &mut dyn FnMut(&Stage1Row),
    ) -> Result<(f32, usize), CalibrationError> {
        self.validate()?;
        let mut best: Option<Stage1Row> = None;
        for &rate in &self.rates {
            for &len in &self.lens {
                let mut c = self.base(Method::Thrifty);
                c.settings =
                    overrides(&[("target_rate", json!(rate)), ("segment_len", json!(len))])?;
                let row = Row {
                    values: (rate, len),
                    score: self.score(c)?,
                };
                on_row(&row);
                let better = best.as_ref().is_none_or(|b| {
                    let (s, b) = (&row.score, &b.score);
                    s.success > b.success
                        || (s.success == b.success && s.expert_steps < b.expert_steps)
                });
                if better {
                    best = Some(row);
                }
            }
        }
        best.map(|b| b.values)
            .ok_or(CalibrationError::NoCandidates { stage: 1 })
    }

    /// Stage 2: every (τ_sim, τ_a) with `full` at stage 1's `(rate, len)`; returns the chosen pair.
    pub fn stage2(
        &self,
        (rate, len): (f32, usize),
        on_row: &mut dyn FnMut(&Stage2Row),
    ) -> Result<(f32, f32), CalibrationError> {
        self.validate()?;
        let mut best: Option<Stage2Row> = None;
        for &tau_sim in &self.tau_sims {
            for &tau_a in &self.tau_as {
                let mut c = self.base(Method::Full);
                c.settings = overrides(&[
                    ("target_rate", json!(rate)),
                    ("segment_len", json!(len)),
                    ("rule.tau_sim", json!(tau_sim)),
                    ("rule.tau_a", json!(tau_a)),
                ])?;
                let row = Row {
                    values: (tau_sim, tau_a),
                    score: self.score(c)?,
                };
                on_row(&row);
                let better = best.as_ref().is_none_or(|b| {
                    let (s, b) = (&row.score, &b.score);
                    s.success > b.success
                        || (s.success == b.success && s.label_error < b.label_error)
                });
                if better {
                    best = Some(row);
                }
            }
        }
        best.map(|b| b.values)
            .ok_or(CalibrationError::NoCandidates { stage: 2 })
    }
}

fn overrides(pairs: &[(&str, serde_json::Value)]) -> Result<SettingOverrides, RunError> {
    let mut o = SettingOverrides::default();
    for (k, v) in pairs {
        o.set(k, v.clone())?;
    }
    Ok(o)
}

/// The means of one candidate over the calibration seeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Mean final success rate.
    pub success: f64,
    /// Mean `labels.label_error_mean`.
    pub label_error: f64,
    /// Mean expert steps.
    pub expert_steps: f64,
}

/// One scored candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row<T> {
    /// The candidate's values: (α, L) in stage 1, (τ_sim, τ_a) in stage 2.
    pub values: T,
    /// Its score.
    pub score: Score,
}

/// A stage-1 row: (α, L) and its score.
pub type Stage1Row = Row<(f32, usize)>;
/// A stage-2 row: (τ_sim, τ_a) and its score.
pub type Stage2Row = Row<(f32, f32)>;

/// Why a calibration could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// The first seed is below [`FIRST_CALIBRATION_SEED`].
    #[error("calibration seeds must be >= 1000 (evaluation uses 0, 1, 2, ...), got {0}")]
    Seeds(u64),
    /// Zero calibration seeds.
    #[error("calibration needs at least one seed")]
    NoSeeds,
    /// A stage has no candidates.
    #[error("no stage-{stage} candidates")]
    NoCandidates {
        /// 1 or 2.
        stage: u8,
    },
    /// A calibration run failed.
    #[error(transparent)]
    Run(#[from] RunError),
}
