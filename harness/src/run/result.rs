use super::settings::Settings;
use super::switching::Thresholds;
use super::RunConfig;
use consistency_core::FilterStats;
use serde::{Deserialize, Serialize};

/// Switches between robot and expert control, summed over the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Switches {
    /// Switches to the expert because novelty exceeded its threshold.
    pub novelty: u64,
    /// Switches to the expert because the risk critic's Q fell below its threshold.
    pub risk: u64,
    /// Switches back to the robot.
    pub back: u64,
}

impl Switches {
    /// Adds `other` into `self`.
    pub fn add(&mut self, other: &Switches) {
        self.novelty += other.novelty;
        self.risk += other.risk;
        self.back += other.back;
    }
}

/// The JSON form of the filter's counts ([`FilterStats`]) in a result: the six published fields
/// `kept, corrected, requeried, discarded, passed_through, steps_changed`. The core's
/// `requery_dropped` and `requery_expert_steps` are not written (the latter is in `expert_steps`)
/// and read back as 0.
mod filter_counts {
    use consistency_core::FilterStats;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Counts {
        kept: u64,
        corrected: u64,
        requeried: u64,
        discarded: u64,
        passed_through: u64,
        steps_changed: u64,
    }

    pub(super) fn serialize<S: Serializer>(s: &FilterStats, ser: S) -> Result<S::Ok, S::Error> {
        Counts {
            kept: s.kept,
            corrected: s.corrected,
            requeried: s.requeried,
            discarded: s.discarded,
            passed_through: s.passed_through,
            steps_changed: s.steps_changed,
        }
        .serialize(ser)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(de: D) -> Result<FilterStats, D::Error> {
        let c = Counts::deserialize(de)?;
        Ok(FilterStats {
            kept: c.kept,
            corrected: c.corrected,
            requeried: c.requeried,
            discarded: c.discarded,
            passed_through: c.passed_through,
            steps_changed: c.steps_changed,
            ..FilterStats::default()
        })
    }
}

/// Quality of the labels admitted to the human buffer, measured against the clean expert action.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LabelQuality {
    /// Mean ‖admitted action − clean expert action‖₂ over every label in the human buffer.
    pub label_error_mean: f64,
    /// Online labels that were corrupted by noise.
    pub noisy_labels: u64,
    /// Corrupted online labels admitted unchanged.
    pub noisy_admitted: u64,
    /// Corrupted online labels whose action the filter changed.
    pub noisy_corrected: u64,
    /// Corrupted online labels the filter dropped.
    pub noisy_discarded: u64,
    /// Labels in the human buffer at the end of the run.
    pub buffer_size: u64,
    /// Detection precision/recall and raw vs admitted error of the online labels
    /// ([`crate::labels`]).
    #[serde(flatten)]
    pub online: crate::labels::LabelMetrics,
    /// Consensus rule only: the best any threshold on the residual to the rule's consensus
    /// could have done with these labels ([`crate::labels::CeilingMetrics`]; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ceiling: Option<crate::labels::CeilingMetrics>,
    /// Online methods: the same ceiling with the learner's own ensemble mean (the policy before
    /// this episode's labels were trained on) as the reference in place of a consensus — whether
    /// the policy would make a better reference than the memory (docs/consensus.md, "The
    /// learner's policy as the reference"). Absent for BC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy_ceiling: Option<crate::labels::CeilingMetrics>,
}

/// Training diagnostics of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Mean per-member BC loss of the first bootstrap gradient step.
    pub bc_loss_first: f32,
    /// Mean per-member BC loss of the last bootstrap gradient step.
    pub bc_loss_last: f32,
    /// Contrastive loss of the encoder's first pre-training step (consistency methods).
    pub encoder_loss_first: Option<f32>,
    /// Contrastive loss of the encoder's last pre-training step (consistency methods).
    pub encoder_loss_last: Option<f32>,
    /// Mean ‖admitted action − clean expert action‖₂ over the online labels of the human buffer only.
    pub online_label_error_mean: f64,
    /// Online labels in the human buffer at the end of the run.
    pub online_labels: u64,
    /// Mean ‖label − clean‖₂ over every online expert label before filtering (what ThriftyDAgger
    /// would have admitted).
    pub raw_online_label_error_mean: f64,
    /// Switching thresholds at the end of the run (online methods).
    pub final_thresholds: Option<Thresholds>,
    /// Methods `huber`, `small-loss` and `ensemble-weight`: what their last update did to the
    /// online labels, clean against corrupted (absent for every other method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub update_weights: Option<super::alternatives::UpdateWeights>,
}

/// One iteration of the interactive loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Iteration index (0 = after bootstrap training).
    pub iteration: usize,
    /// Episodes collected in this iteration.
    pub episodes: u64,
    /// Of those, successful ones.
    pub successes: u64,
    /// Expert-labelled steps in this iteration.
    pub expert_steps: u64,
    /// Robot-controlled steps in this iteration.
    pub robot_steps: u64,
    /// Switches in this iteration.
    pub switches: Switches,
    /// Filter counts in this iteration (all zero for BC and ThriftyDAgger).
    #[serde(with = "filter_counts")]
    pub filter: FilterStats,
    /// Robot-only evaluation success rate after this iteration's training.
    pub eval_success_rate: f64,
    /// Robot-only evaluation mean return after this iteration's training.
    pub eval_mean_return: f64,
}

/// The final evaluation of a run's policy (robot only, on layouts not solved at reset).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FinalEvaluation {
    /// Episodes evaluated.
    pub episodes: u64,
    /// Layouts drawn but skipped because they were already solved at reset.
    pub skipped_solved_at_reset: u64,
    /// Successful episodes.
    pub successes: u64,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Wilson 95% interval of the success rate.
    pub success_ci: [f64; 2],
    /// Mean return over the episodes.
    pub mean_return: f64,
}

/// The JSON result of one run. Same config and seed give the same result apart from `wall_seconds`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The resolved configuration.
    pub config: RunConfig,
    /// Success rate of the final evaluation ([`RunResult::final_eval`]) of the trained policy, in
    /// [0, 1].
    pub success_rate: f64,
    /// Robot-only evaluation mean return at the end of the run.
    pub mean_return: f64,
    /// Expert-labelled steps during online collection (plus requery steps with `requery = expert`).
    pub expert_steps: u64,
    /// Robot-controlled steps during online collection.
    pub robot_steps: u64,
    /// Switches, summed.
    pub switches: Switches,
    /// Filter counts, summed (all zero for BC and ThriftyDAgger).
    #[serde(with = "filter_counts")]
    pub filter: FilterStats,
    /// Label quality of the final human buffer.
    pub labels: LabelQuality,
    /// Per-iteration records.
    pub iterations: Vec<IterationRecord>,
    /// Training diagnostics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
    /// The resolved budgets, thresholds and model sizes of the run. Reading a result written by
    /// an older version whose settings no longer parse (a setting added since) gives `None`
    /// rather than an unreadable result; the run's `config` still says what it was.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "settings_or_none"
    )]
    pub settings: Option<Settings>,
    /// The final evaluation (`success_rate` and `mean_return` above are its values).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_eval: Option<FinalEvaluation>,
    /// Expert-labelled share of the online environment steps, expert / (expert + robot).
    #[serde(default)]
    pub expert_share: f64,
    /// Which code, settings and learner made the result ([`crate::provenance`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<crate::provenance::Provenance>,
    /// `--rule auto` only: the branch of its decision table taken before each online episode and
    /// the last statistics ([`super::AutoRecord`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto: Option<super::AutoRecord>,
    /// Wall-clock seconds of the run (the only field that differs between identical runs).
    pub wall_seconds: f64,
}

/// `settings` of a result: the settings if they parse as this version's, else `None`.
fn settings_or_none<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Settings>, D::Error> {
    let value = <Option<serde_json::Value> as Deserialize>::deserialize(d)?;
    Ok(value.and_then(|v| serde_json::from_value(v).ok()))
}
