//! # consistency-core
//!
//! The embeddable part of **Consistency-IL**: a consistency-aware filter for interactive imitation
//! learning from noisy demonstrations. After each episode of an interactive learner (DAgger,
//! ThriftyDAgger, HG-DAgger...), every contiguous block of expert control is encoded, compared with
//! similar accepted segments, and **kept**, **discarded**, **corrected** or **re-queried** when its
//! actions conflict with how the expert acted in similar contexts.
//!
//! The crate is for authors of imitation-learning systems who want that filter without adopting a
//! framework: it depends only on `thiserror` (`serde` behind the `serde` feature, `proptest`
//! behind `testing`), knows nothing
//! about tensors or simulators, and speaks in plain `f32` slices.
//!
//! ## Pieces
//! - [`Segment`] and [`Episode`]: checked containers of states, actions, rewards (flat, row-major).
//!   Segments may carry per-step *context features* (task-relative, standardised with a
//!   [`Standardizer`]); without them the states are the context.
//! - [`SegmentEncoder`]: segments → embeddings. [`ContextEncoder`] embeds the context only (never
//!   the labels under test); [`MeanPoolEncoder`] is a simple non-learned one; the harness's LSTM
//!   encoder (the paper's) implements the same trait.
//! - [`SegmentMemory`] and [`CosineMemory`]: top-k retrieval by cosine similarity (highest first, ties
//!   by lower id), optional capacity with oldest-first eviction, snapshots with `serde`.
//! - [`AdmissionRule`]: [`AdmitAll`] (ThriftyDAgger), [`SimilarityGate`] (the "similarity only"
//!   ablation), [`ConsistencyRule`] (the paper's rule, literally) and [`ConsensusRule`] (the
//!   project's default: each step against a robust consensus of the memory steps nearest in
//!   context, with explicit support). Each [`Decision`] carries its [`Evidence`]. [`RuleConfig`]
//!   names any of them with its thresholds and builds it ([`AnyRule`]); the [`consensus`] module
//!   holds the consensus rule's typed configuration ([`ConsensusConfig`], its
//!   [`presets`](consensus::Preset)) and its noise tools.
//! - [`resolve`] applies a decision with the caller's [`RequeryPolicy`] and [`RequeryOracle`].
//! - [`calibrate`](mod@calibrate) tunes the consensus rule on the caller's own task: it injects a
//!   known noise into trusted labels, sweeps a small grid of thresholds and reports precision,
//!   recall, clean labels altered, admitted/raw error and the label ceiling per setting, with the
//!   chosen config (actions scaled to [−1, 1] by [`ActionBounds`](calibrate::ActionBounds)).
//! - [`ConsistencyFilter`] runs the whole post-episode pipeline: it cuts expert blocks into
//!   candidates ([`Episode::expert_segments`]) and [`admit`](ConsistencyFilter::admit)s each one
//!   (decide → resolve → re-embed → store, tagged with its [`Admission`]). Its output carries
//!   [`Diagnostic`]s for calls that are legal but probably not meant (an empty memory, an unused
//!   or missing oracle, takeovers shorter than the segment length), and its
//!   [`snapshot`](ConsistencyFilter::snapshot) records the rule, encoder and segment length that
//!   [`load_snapshot`](ConsistencyFilter::load_snapshot) checks.
//! - `testing` (feature `testing`): proptest strategies and the invariants the crate checks on
//!   its own rules, as functions that return a structured `InvariantViolation`, to property-test
//!   an [`AdmissionRule`] of one's own (`consistency_core::testing`; the crate's own property
//!   tests call the same functions).
//!
//! ## Calling the filter after each episode
//!
//! ```
//! use consistency_core::*;
//!
//! # fn main() -> Result<()> {
//! // Set up once: an encoder of the context, a memory, the rule and the requery policy.
//! let (state_dim, action_dim) = (2, 1);
//! let encoder = ContextEncoder::new(state_dim, 1.4)?;
//! let memory = CosineMemory::with_capacity(encoder.dim(), 10_000)?;
//! let rule = ConsensusRule::new(ConsensusConfig::default())?;
//! let config = FilterConfig { segment_len: 4, requery: RequeryPolicy::AskExpert };
//! let mut filter = ConsistencyFilter::new(encoder, memory, rule, config)?;
//!
//! // Seed the memory with bootstrap demonstrations (every step is the expert's).
//! let demo_states: Vec<f32> = (0..12).flat_map(|t| [t as f32 * 0.1, 1.0]).collect();
//! filter.seed_demo(&Episode::demonstration(0, demo_states.clone(), state_dim, vec![0.5; 12], action_dim, vec![0.0; 12])?)?;
//!
//! // ... your learner runs an episode; the expert takes over for steps 4..12 ...
//! let expert_in_control: Vec<bool> = (0..12).map(|t| t >= 4).collect();
//! let mut actions = vec![0.5; 12];
//! (4..12).for_each(|t| actions[t] = (t % 2) as f32); // jittery labels: 0, 1, 0, 1, ...
//! let episode = Episode::new(1, demo_states, state_dim, actions, action_dim, vec![0.0; 12], expert_in_control)?;
//!
//! // Filter it: the takeover is cut into two candidates of 4 steps. Every label is far from the
//! // well-supported consensus (0.5), much further than a clean label there would be, so the
//! // default (noise-aware) consensus rule shrinks each one to the consensus. A rule that
//! // re-asks the expert (e.g. the paper's) calls `ask_expert` instead; this one never needs to.
//! let mut expert_steps = 0;
//! let mut ask_expert = |seg: &Segment, _proposal: &[f32]| {
//!     expert_steps += seg.len();
//!     Some(vec![0.5; seg.len() * seg.action_dim()])
//! };
//! let out = filter.filter_episode(&episode, &mut ask_expert)?;
//! for step in &out.admitted {
//!     // human_buffer.push(state_at(step.index), step.action.clone());
//!     assert!((step.action[0] - 0.5).abs() < 1e-6);
//! }
//! assert_eq!((out.stats.corrected, out.stats.steps_changed), (2, 8));
//! assert_eq!(expert_steps, 0);
//! # Ok(()) }
//! ```
//!
//! ## Stability
//! The decision rules are specified exactly (see [`ConsistencyRule`]) and property-tested; their
//! semantics only change with a major version. Error enums are `#[non_exhaustive]`.
#![warn(missing_docs)]
#![deny(unsafe_op_in_unsafe_fn)]
#![deny(unsafe_code)]

mod any_rule;
pub mod auto;
pub mod calibrate;
pub mod consensus;
mod context;
mod decision;
mod encoder;
mod error;
mod filter;
// The SIMD scoring kernels are the only place with `unsafe` (target-feature intrinsics).
#[allow(unsafe_code)]
mod kernel;
pub mod memory;
mod requery;
pub mod rule;
mod segment;
#[cfg(feature = "testing")]
pub mod testing;

pub use any_rule::{AnyRule, RuleConfig};
pub use consensus::{
    estimate_label_noise, ActionDims, ConsensusConfig, ConsensusRule, FlatConsensus, LabelNoise,
    ResidualTally,
};
pub use context::{ContextEncoder, Standardizer};
pub use decision::{Decision, DecisionKind, DiscardReason, Evidence, KeepReason, Neighbour};
pub use encoder::{MeanPoolEncoder, SegmentEncoder};
pub use error::{Error, Result};
pub use filter::{
    Admitted, AdmittedStep, BlockReport, ConsistencyFilter, Diagnostic, FilterConfig, FilterOutput,
    FilterStats,
};
pub use memory::{
    cosine_similarity, CosineMemory, MemorySnapshot, ScanStrategy, SegmentId, SegmentMemory,
    SnapshotEntry,
};
pub use requery::{resolve, NoOracle, Outcome, RequeryOracle, RequeryPolicy, Resolved};
pub use rule::{AdmissionRule, AdmitAll, ConsistencyConfig, ConsistencyRule, SimilarityGate};
pub use segment::{Admission, Episode, Origin, Segment, Source};

/// What an imitation-learning loop that embeds the filter needs, in one import:
/// `use consistency_core::prelude::*;`. The specialised names live in their modules
/// ([`consensus`], [`memory`], [`rule`]); the crate root re-exports them too, as in v0.1.
///
/// ```
/// use consistency_core::prelude::*;
/// let rule = RuleConfig::default().build()?; // the consensus rule at its measured-safe default
/// assert_eq!(rule.name(), "consensus");
/// # Ok::<(), Error>(())
/// ```
pub mod prelude {
    pub use crate::{
        AdmissionRule, AnyRule, ConsensusConfig, ConsensusRule, ConsistencyFilter, ContextEncoder,
        CosineMemory, Decision, DecisionKind, Episode, Error, Evidence, FilterConfig, FilterOutput,
        RequeryPolicy, Result, RuleConfig, Segment, SegmentEncoder, SegmentMemory, Standardizer,
    };
}
