//! The post-episode filter pipeline (the paper's Algorithm 1).

use crate::decision::Decision;
use crate::encoder::SegmentEncoder;
use crate::error::{Error, Result};
use crate::memory::{CosineMemory, MemorySnapshot, SegmentId, SegmentMemory, SnapshotSettings};
use crate::requery::{resolve, Outcome, RequeryOracle, RequeryPolicy};
use crate::rule::AdmissionRule;
use crate::segment::{Admission, Episode, Segment, Source};

/// Configuration of a [`ConsistencyFilter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct FilterConfig {
    /// Segment length L ≥ 1: expert blocks shorter than this pass through unfiltered; longer ones
    /// are cut into candidates of L ≤ length < 2L steps ([`Episode::expert_segments`]); bootstrap
    /// demos seed the memory in windows of this length.
    pub segment_len: usize,
    /// How requery decisions are resolved.
    pub requery: RequeryPolicy,
}

impl Default for FilterConfig {
    /// L = 8, requery by substitution.
    fn default() -> Self {
        FilterConfig {
            segment_len: 8,
            requery: RequeryPolicy::Substitute,
        }
    }
}

/// Counts of what the filter did. Each filtered block is counted once, in one of the first five
/// fields; `requeried` counts every Requery decision however it was resolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FilterStats {
    /// Blocks kept unchanged.
    pub kept: u64,
    /// Blocks with a few steps corrected.
    pub corrected: u64,
    /// Blocks that got a Requery decision (substituted, answered or dropped).
    pub requeried: u64,
    /// Blocks discarded.
    pub discarded: u64,
    /// Expert blocks shorter than the segment length, admitted unfiltered.
    pub passed_through: u64,
    /// Steps whose admitted action differs from the candidate's.
    pub steps_changed: u64,
    /// Requeried blocks that were dropped (policy `Drop`, or the oracle declined).
    pub requery_dropped: u64,
    /// Steps the expert labelled again through the requery oracle.
    pub requery_expert_steps: u64,
}

impl FilterStats {
    /// Adds `other` into `self`.
    pub fn add(&mut self, other: &FilterStats) {
        self.kept += other.kept;
        self.corrected += other.corrected;
        self.requeried += other.requeried;
        self.discarded += other.discarded;
        self.passed_through += other.passed_through;
        self.steps_changed += other.steps_changed;
        self.requery_dropped += other.requery_dropped;
        self.requery_expert_steps += other.requery_expert_steps;
    }

    pub(crate) fn count(&mut self, outcome: Outcome, steps_changed: usize, len: usize) {
        match outcome {
            Outcome::Kept => self.kept += 1,
            Outcome::Corrected => self.corrected += 1,
            Outcome::RequerySubstituted => self.requeried += 1,
            Outcome::RequeryAnswered => {
                self.requeried += 1;
                self.requery_expert_steps += len as u64;
            }
            Outcome::RequeryDropped => {
                self.requeried += 1;
                self.requery_dropped += 1;
            }
            Outcome::Discarded => self.discarded += 1,
            Outcome::PassedThrough => self.passed_through += 1,
        }
        self.steps_changed += steps_changed as u64;
    }
}

/// One candidate segment decided, resolved and (when admitted) stored: the result of
/// [`ConsistencyFilter::admit`].
#[derive(Debug, Clone, PartialEq)]
pub struct Admitted {
    /// The rule's decision, with its evidence.
    pub decision: Decision,
    /// What became of the candidate.
    pub outcome: Outcome,
    /// The admitted segment (its actions as they reach the human buffer), `None` when dropped.
    pub segment: Option<Segment>,
    /// Per-step flags: whether the admitted action differs from the candidate's (all false when
    /// dropped).
    pub changed: Vec<bool>,
    /// Memory id of the stored segment (`None` when dropped).
    pub stored_as: Option<SegmentId>,
}

/// One expert-labelled step that reaches the human buffer.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct AdmittedStep {
    /// Index of the step in the episode.
    pub index: usize,
    /// The admitted action (length A): the expert's own, or the filter's replacement.
    pub action: Vec<f32>,
    /// Whether the filter changed the action.
    pub changed: bool,
}

/// What happened to one expert block of an episode.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct BlockReport {
    /// First step of the block in the episode.
    pub start: usize,
    /// Number of steps.
    pub len: usize,
    /// The rule's decision (`None` for a block that passed through unfiltered).
    pub decision: Option<Decision>,
    /// What became of the block.
    pub outcome: Outcome,
    /// Memory id of the admitted block (`None` when dropped or passed through).
    pub stored_as: Option<SegmentId>,
}

/// Something about a [`filter_episode`](ConsistencyFilter::filter_episode) call the caller
/// probably did not intend, returned with its output ([`FilterOutput::diagnostics`]) instead of
/// logged: the filter never prints.
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(tag = "kind", rename_all = "snake_case"))]
#[non_exhaustive]
pub enum Diagnostic {
    /// The memory was empty when the episode was filtered, so its candidates were judged against
    /// nothing (the consensus rule keeps them all) or against the episode's own earlier blocks:
    /// seed the memory ([`ConsistencyFilter::seed_demo`]) first.
    EmptyMemory,
    /// An oracle was passed, but the requery policy never asks it.
    UnusedOracle {
        /// The policy in use.
        policy: RequeryPolicy,
    },
    /// The policy asks the expert ([`RequeryPolicy::AskExpert`]) but no oracle was passed
    /// ([`NoOracle`](crate::NoOracle)): every requeried block is dropped.
    NoOracle,
    /// An expert block shorter than the segment length, admitted unfiltered.
    ShortTakeover {
        /// First step of the block.
        start: usize,
        /// Its length.
        len: usize,
        /// The filter's segment length L.
        segment_len: usize,
    },
}

impl std::fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Diagnostic::EmptyMemory => write!(
                f,
                "the memory is empty: the episode was judged against nothing but its own blocks (seed the memory with demos first)"
            ),
            Diagnostic::UnusedOracle { policy } => write!(
                f,
                "an oracle was passed but the requery policy {:?} never calls it (use requery \"expert\" to ask it)",
                policy.name()
            ),
            Diagnostic::NoOracle => write!(
                f,
                "requery policy \"expert\" without an oracle: every requeried block is dropped"
            ),
            Diagnostic::ShortTakeover {
                start,
                len,
                segment_len,
            } => write!(
                f,
                "the expert block at step {start} has {len} steps, fewer than segment_len {segment_len}: admitted unfiltered"
            ),
        }
    }
}

/// The filter's output for one episode.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct FilterOutput {
    /// The admitted expert steps, in episode order. Robot-controlled steps never appear.
    pub admitted: Vec<AdmittedStep>,
    /// One report per expert block, in episode order.
    pub blocks: Vec<BlockReport>,
    /// This episode's counts.
    pub stats: FilterStats,
    /// What the caller probably did not intend (empty memory, an unused or missing oracle,
    /// takeovers shorter than the segment length), in that order.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Vec::is_empty"))]
    pub diagnostics: Vec<Diagnostic>,
}

/// Encoder + memory + admission rule + requery policy: the post-episode filter of Consistency-IL.
///
/// After each episode, call [`filter_episode`](ConsistencyFilter::filter_episode) with the episode's
/// steps and per-step "expert in control" flags; add the returned
/// [`admitted`](FilterOutput::admitted) steps to the human buffer instead of the raw expert labels.
///
/// ```
/// use consistency_core::*;
///
/// // Bootstrap demo: 1-D state, 1-D action; the expert pushes +1 everywhere.
/// let demo = Episode::demonstration(0, vec![0.5; 16], 1, vec![1.0; 16], 1, vec![0.0; 16])?;
/// let rule = ConsistencyRule::new(ConsistencyConfig { tau_sim: 0.9, tau_a: 0.3, tau_frac: 0.5, k: 5, rho: 0.25, tau_r: None })?;
/// let encoder = MeanPoolEncoder::new(1, 1).with_action_weight(0.0)?; // embed the context only
/// let mut filter = ConsistencyFilter::new(encoder, CosineMemory::new(2)?, rule, FilterConfig { segment_len: 8, requery: RequeryPolicy::Substitute })?;
/// assert_eq!(filter.seed_demo(&demo)?, 2); // two windows of 8 steps
///
/// // An online episode: robot for 2 steps, then the expert for 8 steps, one of them a noisy label.
/// let mut actions = vec![1.0; 10];
/// actions[0] = 0.0;
/// actions[1] = 0.0;
/// actions[6] = -1.0;
/// let expert: Vec<bool> = (0..10).map(|t| t >= 2).collect();
/// let episode = Episode::new(1, vec![0.5; 10], 1, actions, 1, vec![0.0; 10], expert)?;
/// let out = filter.filter_episode(&episode, &mut NoOracle)?;
/// assert_eq!(out.stats.corrected, 1);
/// assert_eq!(out.admitted.len(), 8);                     // robot steps are not labels
/// assert!(out.admitted.iter().all(|s| s.action == [1.0])); // the -1.0 became the reference's 1.0
/// assert_eq!(out.admitted.iter().filter(|s| s.changed).map(|s| s.index).collect::<Vec<_>>(), vec![6]);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct ConsistencyFilter<E, M, R> {
    encoder: E,
    memory: M,
    rule: R,
    config: FilterConfig,
    stats: FilterStats,
}

impl<E: SegmentEncoder, M: SegmentMemory, R: AdmissionRule> ConsistencyFilter<E, M, R> {
    /// Assembles a filter.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for `segment_len` 0, [`Error::DimensionMismatch`] when the encoder's
    /// and the memory's dimensions differ.
    pub fn new(encoder: E, memory: M, rule: R, config: FilterConfig) -> Result<Self> {
        if config.segment_len == 0 {
            return Err(Error::config("segment_len", 0, "segment_len >= 1"));
        }
        if encoder.dim() != memory.dim() {
            return Err(Error::DimensionMismatch {
                what: "encoder output",
                expected: memory.dim(),
                got: encoder.dim(),
            });
        }
        Ok(ConsistencyFilter {
            encoder,
            memory,
            rule,
            config,
            stats: FilterStats::default(),
        })
    }

    /// The memory of accepted segments.
    pub fn memory(&self) -> &M {
        &self.memory
    }

    /// Mutable access to the memory (for example to load a snapshot into it).
    pub fn memory_mut(&mut self) -> &mut M {
        &mut self.memory
    }

    /// The encoder.
    pub fn encoder(&self) -> &E {
        &self.encoder
    }

    /// The encoder, mutably (e.g. to install an encoder built after the filter).
    pub fn encoder_mut(&mut self) -> &mut E {
        &mut self.encoder
    }

    /// The admission rule.
    pub fn rule(&self) -> &R {
        &self.rule
    }

    /// The admission rule, mutable: for state kept across episodes by the caller, e.g. a
    /// [`ResidualTally`](crate::ResidualTally) that opens or closes the consensus rule's noise gate
    /// ([`NoiseAwareTest::gate`](crate::consensus::NoiseAwareTest::gate)) between episodes.
    pub fn rule_mut(&mut self) -> &mut R {
        &mut self.rule
    }

    /// The configuration.
    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    /// Counts summed over every [`filter_episode`](ConsistencyFilter::filter_episode) call.
    pub fn stats(&self) -> FilterStats {
        self.stats
    }

    /// Replaces the summed counts (e.g. when rebuilding a filter from a saved state).
    pub fn set_stats(&mut self, stats: FilterStats) {
        self.stats = stats;
    }

    /// Stores a trusted segment in memory without deciding it.
    ///
    /// # Errors
    /// Encoder and memory errors.
    pub fn seed_segment(&mut self, segment: Segment) -> Result<SegmentId> {
        let z = self.encoder.encode(&segment)?;
        self.memory.insert(segment, &z)
    }

    /// Seeds the memory from a bootstrap demonstration: every window of `segment_len` steps, back to
    /// back from step 0 (a final remainder shorter than L is not stored). Every step is used whatever
    /// the episode's expert flags say. Returns the number of windows stored.
    ///
    /// # Errors
    /// Encoder and memory errors.
    pub fn seed_demo(&mut self, demo: &Episode) -> Result<usize> {
        let l = self.config.segment_len;
        let windows: Vec<Segment> = (0..demo.len() / l)
            .map(|w| demo.segment(w * l, l, Source::Bootstrap))
            .collect::<Result<_>>()?;
        let embeddings = self.encoder.encode_batch(&windows)?;
        if embeddings.len() != windows.len() {
            return Err(Error::encoder(format!(
                "encode_batch returned {} embeddings for {} segments",
                embeddings.len(),
                windows.len()
            )));
        }
        let n = windows.len();
        for (seg, z) in windows.into_iter().zip(embeddings) {
            self.memory.insert(seg, &z)?;
        }
        Ok(n)
    }

    /// Decides one candidate segment against the memory without changing anything.
    ///
    /// # Errors
    /// Encoder, memory and rule errors.
    pub fn decide(&self, candidate: &Segment) -> Result<Decision> {
        let z = self.encoder.encode(candidate)?;
        self.rule.decide(candidate, &z, &self.memory)
    }

    /// Decides one candidate, resolves the decision (requery through `oracle` under
    /// [`RequeryPolicy::AskExpert`]) and, when admitted, re-embeds it if its actions changed and
    /// stores it in memory tagged with how it was admitted ([`Admission`]). The one admission step
    /// shared by [`filter_episode`](ConsistencyFilter::filter_episode) and callers that cut their
    /// own candidates. Counts into [`stats`](ConsistencyFilter::stats).
    ///
    /// # Errors
    /// Encoder, memory and rule errors; a misbehaving oracle ([`Error::BadRequery`]). Nothing is
    /// stored or counted on error.
    pub fn admit(
        &mut self,
        candidate: &Segment,
        oracle: &mut dyn RequeryOracle,
    ) -> Result<Admitted> {
        let z = self.encoder.encode(candidate)?;
        self.admit_embedded(candidate, z, true, oracle)
    }

    /// [`admit`](Self::admit) with the caller's embedding of `candidate` instead of the encoder's:
    /// for callers that embed segments themselves (the filter service's requests that carry an
    /// `embedding`). The admitted segment is stored under `embedding` as given, also when the
    /// decision changed its labels (an action-aware embedding is the caller's to recompute).
    ///
    /// # Errors
    /// As [`admit`](Self::admit), and an `embedding` the memory rejects (wrong dimension, zero
    /// norm, non-finite).
    pub fn admit_with_embedding(
        &mut self,
        candidate: &Segment,
        embedding: Vec<f32>,
        oracle: &mut dyn RequeryOracle,
    ) -> Result<Admitted> {
        self.admit_embedded(candidate, embedding, false, oracle)
    }

    /// [`decide`](Self::decide) with the caller's embedding (read-only).
    ///
    /// # Errors
    /// As [`decide`](Self::decide).
    pub fn decide_with_embedding(
        &self,
        candidate: &Segment,
        embedding: &[f32],
    ) -> Result<Decision> {
        self.rule.decide(candidate, embedding, &self.memory)
    }

    /// [`seed_segment`](Self::seed_segment) with the caller's embedding.
    ///
    /// # Errors
    /// An `embedding` the memory rejects.
    pub fn seed_segment_with_embedding(
        &mut self,
        segment: Segment,
        embedding: &[f32],
    ) -> Result<SegmentId> {
        self.memory.insert(segment, embedding)
    }

    fn admit_embedded(
        &mut self,
        candidate: &Segment,
        z: Vec<f32>,
        reembed: bool,
        oracle: &mut dyn RequeryOracle,
    ) -> Result<Admitted> {
        let decision = self.rule.decide(candidate, &z, &self.memory)?;
        let resolved = resolve(&decision, candidate, self.config.requery, oracle)?;
        let n_changed = resolved.changed.iter().filter(|&&c| c).count();
        let stored_as = match &resolved.segment {
            Some(seg) => {
                let admission = match resolved.outcome {
                    Outcome::Corrected => Admission::Corrected,
                    Outcome::RequerySubstituted => Admission::Substituted,
                    Outcome::RequeryAnswered => Admission::Relabelled,
                    _ => Admission::Kept,
                };
                // Changed actions change an action-aware embedding: re-encode before storing.
                let z = if n_changed > 0 && reembed {
                    self.encoder.encode(seg)?
                } else {
                    z
                };
                Some(
                    self.memory
                        .insert(seg.clone().with_admission(admission), &z)?,
                )
            }
            None => None,
        };
        self.stats
            .count(resolved.outcome, n_changed, candidate.len());
        Ok(Admitted {
            decision,
            outcome: resolved.outcome,
            segment: resolved.segment,
            changed: resolved.changed,
            stored_as,
        })
    }

    /// Filters one episode (Algorithm 1): every expert block is cut into candidates of
    /// L ≤ length < 2L steps ([`Episode::expert_segments`]), each [`admit`](ConsistencyFilter::admit)ted
    /// in episode order (so a later candidate is compared with an earlier one admitted from the
    /// same episode). Blocks shorter than L pass through unfiltered. The output's
    /// [`diagnostics`](FilterOutput::diagnostics) name what the caller probably did not intend
    /// (an empty memory, an unused or missing oracle, short takeovers).
    ///
    /// # Errors
    /// Encoder, memory and rule errors; a misbehaving oracle ([`Error::BadRequery`]). On error,
    /// candidates before the failing one have already been stored in memory and counted.
    pub fn filter_episode(
        &mut self,
        episode: &Episode,
        oracle: &mut dyn RequeryOracle,
    ) -> Result<FilterOutput> {
        let mut out = FilterOutput::default();
        let a_dim = episode.action_dim();
        let candidates = episode.expert_segments(self.config.segment_len);
        let l = self.config.segment_len;
        if self.memory.is_empty() && candidates.iter().any(|&(_, len)| len >= l) {
            out.diagnostics.push(Diagnostic::EmptyMemory);
        }
        match (self.config.requery, oracle.is_available()) {
            (RequeryPolicy::AskExpert, false) => out.diagnostics.push(Diagnostic::NoOracle),
            (policy, true) if policy != RequeryPolicy::AskExpert => {
                out.diagnostics.push(Diagnostic::UnusedOracle { policy })
            }
            _ => {}
        }
        for (start, len) in candidates {
            if len < self.config.segment_len {
                out.diagnostics.push(Diagnostic::ShortTakeover {
                    start,
                    len,
                    segment_len: l,
                });
                out.admitted
                    .extend((start..start + len).map(|t| AdmittedStep {
                        index: t,
                        action: episode.action(t).to_vec(),
                        changed: false,
                    }));
                out.stats.count(Outcome::PassedThrough, 0, len);
                self.stats.count(Outcome::PassedThrough, 0, len);
                out.blocks.push(BlockReport {
                    start,
                    len,
                    decision: None,
                    outcome: Outcome::PassedThrough,
                    stored_as: None,
                });
                continue;
            }
            let candidate = episode.segment(start, len, Source::Online)?;
            let admitted = self.admit(&candidate, oracle)?;
            let n_changed = admitted.changed.iter().filter(|&&c| c).count();
            out.stats.count(admitted.outcome, n_changed, len);
            if let Some(seg) = &admitted.segment {
                out.admitted.extend((0..len).map(|i| AdmittedStep {
                    index: start + i,
                    action: seg.actions()[i * a_dim..(i + 1) * a_dim].to_vec(),
                    changed: admitted.changed[i],
                }));
            }
            out.blocks.push(BlockReport {
                start,
                len,
                decision: Some(admitted.decision),
                outcome: admitted.outcome,
                stored_as: admitted.stored_as,
            });
        }
        Ok(out)
    }
}

impl<E: SegmentEncoder, R: AdmissionRule> ConsistencyFilter<E, CosineMemory, R> {
    /// The settings a snapshot of this filter records: the rule's and the encoder's descriptions
    /// and the segment length.
    pub fn settings(&self) -> SnapshotSettings {
        SnapshotSettings {
            rule: self.rule.describe(),
            encoder: self.encoder.describe(),
            segment_len: self.config.segment_len,
        }
    }

    /// The memory's snapshot with this filter's [`settings`](Self::settings).
    pub fn snapshot(&self) -> MemorySnapshot {
        MemorySnapshot {
            settings: Some(self.settings()),
            ..MemorySnapshot::from(&self.memory)
        }
        .with_checksum()
    }

    /// Replaces the memory with a snapshot's, after checking it: the settings it records (if any)
    /// against this filter's ([`SnapshotSettings::check`]: a memory admitted under another rule,
    /// embedded by another encoder or cut to another segment length is refused), then everything
    /// [`CosineMemory::try_from`] checks, then its dimension against the encoder's. On error the
    /// memory is unchanged. Counts are kept.
    ///
    /// ```
    /// use consistency_core::*;
    /// let mut f = ConsistencyFilter::new(ContextEncoder::new(1, 1.0)?, CosineMemory::new(2)?, ConsensusRule::default(), FilterConfig::default())?;
    /// f.seed_demo(&Episode::demonstration(0, vec![0.5; 16], 1, vec![1.0; 16], 1, vec![0.0; 16])?)?;
    /// let snapshot = f.snapshot();
    /// let config = FilterConfig { segment_len: 4, ..FilterConfig::default() };
    /// let mut other = ConsistencyFilter::new(ContextEncoder::new(1, 1.0)?, CosineMemory::new(2)?, ConsensusRule::default(), config)?;
    /// let err = other.load_snapshot(snapshot.clone()).unwrap_err();
    /// assert_eq!(err.to_string(), "snapshot segment length mismatch: the snapshot was written with 8, this filter has 4");
    /// f.load_snapshot(snapshot)?; // the same settings load
    /// # Ok::<(), Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::SnapshotMismatch`], [`Error::InvalidSnapshot`] and the other errors of
    /// [`CosineMemory::try_from`], [`Error::DimensionMismatch`] for another embedding dimension.
    pub fn load_snapshot(&mut self, snapshot: MemorySnapshot) -> Result<()> {
        if let Some(saved) = &snapshot.settings {
            saved.check(&self.settings())?;
        }
        let memory = CosineMemory::try_from(snapshot)?;
        if memory.dim() != self.encoder.dim() {
            return Err(Error::DimensionMismatch {
                what: "memory snapshot",
                expected: self.encoder.dim(),
                got: memory.dim(),
            });
        }
        self.memory = memory;
        Ok(())
    }
}
