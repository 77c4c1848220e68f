//! Admission decisions and the evidence behind them.

use crate::memory::SegmentId;

/// The four outcomes of an admission rule, without their evidence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum DecisionKind {
    /// Admit the segment unchanged.
    Keep,
    /// Drop the whole segment.
    Discard,
    /// Replace a few outlier steps' actions, then admit.
    Correct,
    /// Re-label the whole segment (see [`RequeryPolicy`](crate::RequeryPolicy)).
    Requery,
}

impl DecisionKind {
    /// Lower-case name: `keep`, `discard`, `correct`, `requery`.
    pub fn name(self) -> &'static str {
        match self {
            DecisionKind::Keep => "keep",
            DecisionKind::Discard => "discard",
            DecisionKind::Correct => "correct",
            DecisionKind::Requery => "requery",
        }
    }
}

/// Why a segment was kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
#[non_exhaustive]
pub enum KeepReason {
    /// The rule admits everything ([`AdmitAll`](crate::AdmitAll)).
    AdmitAll,
    /// The memory is empty: no reference to compare with.
    EmptyMemory,
    /// No stored segment is similar enough (ŝ < τ_sim): a novel context.
    NovelContext,
    /// Similar context, and every step agrees with the reference within τ_a.
    Consistent,
    /// A conflict exists but the candidate's mean reward beats the reference's by more than τ_r.
    RewardJustified,
    /// [`SimilarityGate`](crate::SimilarityGate): the context is supported by memory (ŝ ≥ τ_sim).
    SupportedContext,
    /// [`ConsensusRule`](crate::ConsensusRule): no step has `min_support` supporting memory steps,
    /// so there is no consensus to compare with.
    Unsupported,
}

/// Why a segment was discarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
#[non_exhaustive]
pub enum DiscardReason {
    /// A fraction ≥ τ_frac of similar neighbours have a mean action gap above τ_a.
    Conflict,
    /// [`SimilarityGate`](crate::SimilarityGate): no trusted context (ŝ < τ_sim).
    Unsupported,
    /// [`ConsensusRule`](crate::ConsensusRule): most steps are outliers against a well-supported
    /// consensus and the block's mean action differs from the consensus mean by more than the
    /// threshold (a systematic disagreement, not jitter).
    Disagrees,
}

/// One retrieved neighbour and how the candidate compares with it.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Neighbour {
    /// The stored segment.
    pub id: SegmentId,
    /// Cosine similarity of the embeddings, in [−1, 1].
    pub similarity: f32,
    /// ‖mean_t a_cand − mean_t a_nbr‖₂ (over the tested dimensions when the consensus rule
    /// exempts some).
    pub action_gap: f32,
    /// |mean_t r_cand − mean_t r_nbr|.
    pub reward_gap: f32,
    /// Whether `action_gap` exceeds τ_a (paper rule) or the median of the steps' thresholds
    /// (consensus rule).
    pub conflicting: bool,
}

/// What a rule saw when it decided. Each rule fills the fields it uses; the rest keep their
/// defaults (empty, `None` or 0):
///
/// | field | [`AdmitAll`](crate::AdmitAll) | [`SimilarityGate`](crate::SimilarityGate) | [`ConsistencyRule`](crate::ConsistencyRule) (paper) | [`ConsensusRule`](crate::ConsensusRule) |
/// |---|---|---|---|---|
/// | `max_similarity` | – | ŝ | ŝ | ŝ |
/// | `neighbours` | – | – | N: similarity ≥ τ_sim, with mean-action gaps | the reference pool: the retrieved segments with similarity ≥ τ_sim that may serve as references, with mean-action gaps |
/// | `conflict_fraction` | – | – | share of N whose mean action gap exceeds τ_a | share of the candidate's steps that are outliers |
/// | `reference` | – | – | the time-aligned reference | – |
/// | `step_gaps` | – | – | ‖a_t − ref_t‖ | ‖a_t − c_t‖ to the step's consensus (0 unsupported) |
/// | `step_support`, `step_thresholds`, `consensus` | – | – | – | per step |
/// | `step_expected`, `step_weights` | – | – | – | noise-aware test only |
///
/// A neighbour's `conflicting` flag is its mean action gap against τ_a (paper rule) or against the
/// median of the steps' thresholds (consensus rule).
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Evidence {
    /// ŝ, the highest similarity to any stored segment (`None` when the memory is empty or the rule
    /// does not look).
    pub max_similarity: Option<f32>,
    /// Paper rule: the similar neighbours N (similarity ≥ τ_sim), most similar first. Consensus
    /// rule: the reference pool (retrieved segments at or above τ_sim that may serve as
    /// references, most similar first). Empty for the other rules.
    pub neighbours: Vec<Neighbour>,
    /// Paper rule: fraction of N whose mean action gap exceeds τ_a (0 when N is empty). Consensus
    /// rule: fraction of the candidate's steps that are outliers. 0 for the other rules.
    pub conflict_fraction: f32,
    /// Paper rule: the reference segment (most similar neighbour), when one was used. `None` for
    /// the other rules.
    pub reference: Option<SegmentId>,
    /// Per-step distance ‖a_t − ref_t‖₂ to the time-aligned reference (paper rule) or to the
    /// step's consensus (consensus rule; 0 for an unsupported step). Empty without a reference.
    pub step_gaps: Vec<f32>,
    /// Consensus rule: per-step number of supporting memory steps (context within the radius,
    /// at most `k_steps`). Empty for other rules.
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Vec::is_empty")
    )]
    pub step_support: Vec<u32>,
    /// Consensus rule: per-step outlier threshold τ_a,t (0 for an unsupported step).
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Vec::is_empty")
    )]
    pub step_thresholds: Vec<f32>,
    /// Consensus rule: the per-step consensus action, flat (L × A; the candidate's own action for
    /// an unsupported step).
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Vec::is_empty")
    )]
    pub consensus: Vec<f32>,
    /// Consensus rule, noise-aware mode only: per-step expected squared residual V_t of a clean
    /// label (context bias + consensus error; 0 for an unsupported step). Empty otherwise.
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Vec::is_empty")
    )]
    pub step_expected: Vec<f32>,
    /// Consensus rule, noise-aware mode only: per-step shrinkage weight w_t applied to the label
    /// (0 for a step left alone). Empty otherwise.
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Vec::is_empty")
    )]
    pub step_weights: Vec<f32>,
}

/// The decision of an [`AdmissionRule`](crate::AdmissionRule) for one candidate segment, with its
/// evidence. A table row or a log line can be built from it without recomputing anything.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(tag = "decision", rename_all = "snake_case"))]
pub enum Decision {
    /// Admit unchanged.
    Keep {
        /// Why.
        reason: KeepReason,
        /// What the rule saw.
        evidence: Evidence,
    },
    /// Drop the whole segment.
    Discard {
        /// Why.
        reason: DiscardReason,
        /// What the rule saw.
        evidence: Evidence,
    },
    /// Replace the actions of `steps` with `replacement`, then admit.
    Correct {
        /// What the rule saw.
        evidence: Evidence,
        /// Indices of the replaced steps, ascending.
        steps: Vec<usize>,
        /// The new actions of those steps, flat (|steps| × A), in the order of `steps`.
        replacement: Vec<f32>,
    },
    /// Too many outliers to correct: re-label the whole segment.
    Requery {
        /// What the rule saw.
        evidence: Evidence,
        /// The outlier steps, ascending.
        outliers: Vec<usize>,
        /// The proposed chunk, flat (L × A): the reference's `ref_t` for every step (paper rule)
        /// or the per-step consensus (consensus rule; an unsupported step keeps its own action).
        proposal: Vec<f32>,
    },
}

impl Decision {
    /// The outcome without its evidence.
    pub fn kind(&self) -> DecisionKind {
        match self {
            Decision::Keep { .. } => DecisionKind::Keep,
            Decision::Discard { .. } => DecisionKind::Discard,
            Decision::Correct { .. } => DecisionKind::Correct,
            Decision::Requery { .. } => DecisionKind::Requery,
        }
    }

    /// The evidence behind the decision.
    pub fn evidence(&self) -> &Evidence {
        match self {
            Decision::Keep { evidence, .. }
            | Decision::Discard { evidence, .. }
            | Decision::Correct { evidence, .. }
            | Decision::Requery { evidence, .. } => evidence,
        }
    }
}
