//! Segments (contiguous blocks of expert control) and episodes, with checked construction.

use crate::error::{check_finite, Error, Result};

/// Where a segment's labels came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Source {
    /// A bootstrap demonstration collected before online learning.
    #[default]
    Bootstrap,
    /// Online expert feedback during a takeover.
    Online,
}

/// Provenance of a segment: the episode it was cut from, its first step and its source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Origin {
    /// Episode identifier chosen by the caller.
    pub episode: u64,
    /// Index of the segment's first step within the episode.
    pub start: usize,
    /// Bootstrap demonstration or online feedback.
    pub source: Source,
}

/// How a stored segment was admitted to memory: memory entries carry it so that a rule can decide
/// which of them to trust as references.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
#[non_exhaustive]
pub enum Admission {
    /// Stored without a decision (a bootstrap window, or a segment the caller inserted directly).
    #[default]
    Unfiltered,
    /// Admitted unchanged by a Keep decision.
    Kept,
    /// Admitted with a few steps corrected.
    Corrected,
    /// Its actions are the filter's proposal (a requery substitution): derived from memory, so the
    /// consensus rule never uses it as a reference.
    Substituted,
    /// Labelled again by the expert after a requery.
    Relabelled,
}

impl Admission {
    /// Whether the consensus rule may use the segment's steps as references (everything but a
    /// substituted chunk, whose labels came from memory itself).
    pub fn is_reference(self) -> bool {
        !matches!(self, Admission::Substituted)
    }
}

/// Checks a flat row-major buffer of `rows × dim` values.
fn check_flat(what: &'static str, values: &[f32], rows: usize, dim: usize) -> Result<()> {
    let expected = rows.checked_mul(dim).ok_or(Error::LengthMismatch {
        what,
        expected: usize::MAX,
        got: values.len(),
    })?;
    if values.len() != expected {
        return Err(Error::LengthMismatch {
            what,
            expected,
            got: values.len(),
        });
    }
    check_finite(what, values)
}

/// Checks per-step context features: a non-zero dimension and `rows × dim` finite values.
fn check_contexts(contexts: &[f32], rows: usize, dim: usize) -> Result<()> {
    if dim == 0 {
        return Err(Error::ZeroDim {
            what: "context_dim",
        });
    }
    check_flat("contexts", contexts, rows, dim)
}

/// Checks the shared shape of a segment or an episode (`what`): at least one step, non-zero
/// dimensions, `rewards.len()` rows of states and actions, finite values. Returns the step count.
fn check_steps(
    what: &'static str,
    states: &[f32],
    state_dim: usize,
    actions: &[f32],
    action_dim: usize,
    rewards: &[f32],
) -> Result<usize> {
    let len = rewards.len();
    if len == 0 {
        return Err(Error::Empty { what });
    }
    if state_dim == 0 {
        return Err(Error::ZeroDim { what: "state_dim" });
    }
    if action_dim == 0 {
        return Err(Error::ZeroDim { what: "action_dim" });
    }
    check_flat("states", states, len, state_dim)?;
    check_flat("actions", actions, len, action_dim)?;
    check_finite("rewards", rewards)?;
    Ok(len)
}

/// Flattens rows, checking that they all have the length of the first.
fn flatten(what: &'static str, rows: &[Vec<f32>]) -> Result<(Vec<f32>, usize)> {
    let dim = rows.first().map_or(0, Vec::len);
    let mut flat = Vec::with_capacity(rows.len() * dim);
    for (row, r) in rows.iter().enumerate() {
        if r.len() != dim {
            return Err(Error::RaggedRows {
                what,
                row,
                expected: dim,
                got: r.len(),
            });
        }
        flat.extend_from_slice(r);
    }
    Ok((flat, dim))
}

/// A contiguous block of `L ≥ 1` steps: states (L × S), actions (L × A) and rewards (L), stored flat
/// and row-major, plus where it came from.
///
/// A `Segment` cannot exist with zero steps, zero dimensions, mismatched lengths or non-finite values:
/// [`Segment::new`] and [`Segment::from_rows`] check all of them.
///
/// ```
/// use consistency_core::{Origin, Segment};
/// let seg = Segment::from_rows(
///     &[vec![0.0, 1.0], vec![0.5, 1.0]],   // 2 steps × 2 state values
///     &[vec![1.0], vec![0.8]],             // 2 steps × 1 action value
///     &[0.0, 1.0],
///     Origin::default(),
/// )?;
/// assert_eq!((seg.len(), seg.state_dim(), seg.action_dim()), (2, 2, 1));
/// assert_eq!(seg.mean_action(), vec![0.9]);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "RawSegment", into = "RawSegment"))]
pub struct Segment {
    states: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    state_dim: usize,
    action_dim: usize,
    origin: Origin,
    /// Optional per-step context features (L × `context_dim`); empty when the states are the context.
    contexts: Vec<f32>,
    /// 0 when `contexts` is empty.
    context_dim: usize,
    admission: Admission,
}

/// The unchecked wire form of a [`Segment`]; deserialisation goes through [`Segment::new`].
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegment {
    state_dim: usize,
    action_dim: usize,
    states: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    #[serde(default)]
    origin: Origin,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    contexts: Vec<f32>,
    #[serde(default, skip_serializing_if = "is_zero")]
    context_dim: usize,
    #[serde(default, skip_serializing_if = "is_unfiltered")]
    admission: Admission,
}

#[cfg(feature = "serde")]
fn is_zero(v: &usize) -> bool {
    *v == 0
}

#[cfg(feature = "serde")]
fn is_unfiltered(a: &Admission) -> bool {
    *a == Admission::Unfiltered
}

#[cfg(feature = "serde")]
impl TryFrom<RawSegment> for Segment {
    type Error = Error;
    fn try_from(r: RawSegment) -> Result<Self> {
        let seg = Segment::new(
            r.states,
            r.state_dim,
            r.actions,
            r.action_dim,
            r.rewards,
            r.origin,
        )?
        .with_admission(r.admission);
        if r.context_dim == 0 && r.contexts.is_empty() {
            return Ok(seg);
        }
        seg.with_contexts(r.contexts, r.context_dim)
    }
}

#[cfg(feature = "serde")]
impl From<Segment> for RawSegment {
    fn from(s: Segment) -> Self {
        RawSegment {
            state_dim: s.state_dim,
            action_dim: s.action_dim,
            states: s.states,
            actions: s.actions,
            rewards: s.rewards,
            origin: s.origin,
            contexts: s.contexts,
            context_dim: s.context_dim,
            admission: s.admission,
        }
    }
}

impl Segment {
    /// Builds a segment from flat row-major buffers: `states` is L × `state_dim`, `actions` is
    /// L × `action_dim`, `rewards` has L values, where L = `rewards.len()`.
    ///
    /// # Errors
    /// [`Error::Empty`] for zero steps, [`Error::ZeroDim`] for a zero dimension,
    /// [`Error::LengthMismatch`] when a buffer is not L rows long, [`Error::NonFinite`] for NaN or ±∞.
    pub fn new(
        states: Vec<f32>,
        state_dim: usize,
        actions: Vec<f32>,
        action_dim: usize,
        rewards: Vec<f32>,
        origin: Origin,
    ) -> Result<Self> {
        check_steps(
            "segment", &states, state_dim, &actions, action_dim, &rewards,
        )?;
        Ok(Segment {
            states,
            actions,
            rewards,
            state_dim,
            action_dim,
            origin,
            contexts: Vec::new(),
            context_dim: 0,
            admission: Admission::Unfiltered,
        })
    }

    /// Attaches per-step context features (flat L × `context_dim`): what the
    /// [`ConsensusRule`](crate::ConsensusRule) and the [`ContextEncoder`](crate::ContextEncoder)
    /// compare instead of the states. Use features in which Euclidean distance means "the same
    /// situation" (task-relative, standardised: see [`Standardizer`](crate::Standardizer)).
    ///
    /// # Errors
    /// [`Error::ZeroDim`], [`Error::LengthMismatch`] or [`Error::NonFinite`] for a buffer that is
    /// not L × `context_dim` finite values.
    pub fn with_contexts(mut self, contexts: Vec<f32>, context_dim: usize) -> Result<Segment> {
        check_contexts(&contexts, self.len(), context_dim)?;
        self.contexts = contexts;
        self.context_dim = context_dim;
        Ok(self)
    }

    /// Returns the segment with its admission tag set (the filter sets it when it stores a block).
    pub fn with_admission(mut self, admission: Admission) -> Segment {
        self.admission = admission;
        self
    }

    /// How the segment was admitted to memory.
    pub fn admission(&self) -> Admission {
        self.admission
    }

    /// Whether explicit context features are attached (otherwise the states are the context).
    pub fn has_contexts(&self) -> bool {
        self.context_dim > 0
    }

    /// Context dimension C: the attached features' dimension, or S when there are none.
    pub fn context_dim(&self) -> usize {
        if self.context_dim > 0 {
            self.context_dim
        } else {
            self.state_dim
        }
    }

    /// Context of step `t`: the attached features, or the state when there are none (empty when
    /// `t ≥ L`).
    pub fn context(&self, t: usize) -> &[f32] {
        if self.context_dim > 0 {
            row(&self.contexts, self.context_dim, t)
        } else {
            self.state(t)
        }
    }

    /// All contexts, flat (L × C): the attached features, or the states.
    pub fn contexts(&self) -> &[f32] {
        if self.context_dim > 0 {
            &self.contexts
        } else {
            &self.states
        }
    }

    /// Builds a segment from one row per step. Rows must all have the same length.
    ///
    /// # Errors
    /// As [`Segment::new`], plus [`Error::RaggedRows`] for rows of different lengths.
    pub fn from_rows(
        states: &[Vec<f32>],
        actions: &[Vec<f32>],
        rewards: &[f32],
        origin: Origin,
    ) -> Result<Self> {
        let (s, state_dim) = flatten("states", states)?;
        let (a, action_dim) = flatten("actions", actions)?;
        // The states give the step count; actions and rewards are checked against them.
        if actions.len() != states.len() {
            return Err(Error::LengthMismatch {
                what: "actions rows",
                expected: states.len(),
                got: actions.len(),
            });
        }
        if rewards.len() != states.len() {
            return Err(Error::LengthMismatch {
                what: "rewards",
                expected: states.len(),
                got: rewards.len(),
            });
        }
        Segment::new(s, state_dim, a, action_dim, rewards.to_vec(), origin)
    }

    /// Number of steps L (always ≥ 1).
    #[allow(clippy::len_without_is_empty)]
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// State dimension S.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// Action dimension A.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// All states, flat row-major (L × S).
    pub fn states(&self) -> &[f32] {
        &self.states
    }

    /// All actions, flat row-major (L × A).
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }

    /// Rewards (L).
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// State at step `t`. Returns an empty slice when `t ≥ L`.
    pub fn state(&self, t: usize) -> &[f32] {
        row(&self.states, self.state_dim, t)
    }

    /// Action at step `t`. Returns an empty slice when `t ≥ L`.
    pub fn action(&self, t: usize) -> &[f32] {
        row(&self.actions, self.action_dim, t)
    }

    /// Where the segment came from.
    pub fn origin(&self) -> Origin {
        self.origin
    }

    /// Mean action over the segment's steps (length A).
    pub fn mean_action(&self) -> Vec<f32> {
        mean_rows(&self.actions, self.action_dim)
    }

    /// Mean state over the segment's steps (length S).
    pub fn mean_state(&self) -> Vec<f32> {
        mean_rows(&self.states, self.state_dim)
    }

    /// Mean reward over the segment's steps.
    pub fn mean_reward(&self) -> f32 {
        (self.rewards.iter().map(|&r| f64::from(r)).sum::<f64>() / self.len() as f64) as f32
    }

    /// Returns a copy with the given actions (flat L × A) in place of the segment's own.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] or [`Error::NonFinite`] when `actions` is not a valid L × A buffer.
    pub fn with_actions(&self, actions: Vec<f32>) -> Result<Segment> {
        check_flat("actions", &actions, self.len(), self.action_dim)?;
        Ok(Segment {
            actions,
            ..self.clone()
        })
    }
}

/// Row `t` of a flat row-major buffer of rows of `dim` values; empty when out of range (including
/// an index so large that `t · dim` overflows).
fn row(values: &[f32], dim: usize, t: usize) -> &[f32] {
    let start = t.checked_mul(dim);
    let range = start.and_then(|a| Some(a..a.checked_add(dim)?));
    range.and_then(|r| values.get(r)).unwrap_or(&[])
}

/// Column means of a flat row-major buffer, accumulated in f64.
pub(crate) fn mean_rows(values: &[f32], dim: usize) -> Vec<f32> {
    let mut mean = Vec::with_capacity(dim);
    mean_rows_into(values, dim, &mut Vec::with_capacity(dim), &mut mean);
    mean
}

/// [`mean_rows`] into `out`, with `acc` as scratch (both reused across calls).
pub(crate) fn mean_rows_into(values: &[f32], dim: usize, acc: &mut Vec<f64>, out: &mut Vec<f32>) {
    let rows = values.len() / dim.max(1);
    acc.clear();
    acc.resize(dim, 0.0);
    for row in values.chunks_exact(dim.max(1)) {
        for (a, &v) in acc.iter_mut().zip(row) {
            *a += f64::from(v);
        }
    }
    out.clear();
    out.extend(acc.iter().map(|&a| (a / rows.max(1) as f64) as f32));
}

/// One episode as the filter sees it: T steps of states (T × S), actions (T × A), rewards (T) and a
/// per-step flag saying whether the expert was in control (its action is a human label).
///
/// ```
/// use consistency_core::Episode;
/// let ep = Episode::new(7, vec![0.0, 0.1, 0.2], 1, vec![1.0, 1.0, -1.0], 1, vec![0.0; 3], vec![false, true, true])?;
/// assert_eq!(ep.len(), 3);
/// assert_eq!(ep.expert_blocks(), vec![(1, 2)]);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Episode {
    id: u64,
    pub(crate) states: Vec<f32>,
    pub(crate) actions: Vec<f32>,
    rewards: Vec<f32>,
    expert: Vec<bool>,
    state_dim: usize,
    action_dim: usize,
    pub(crate) contexts: Vec<f32>,
    pub(crate) context_dim: usize,
}

impl Episode {
    /// Builds an episode from flat row-major buffers; T = `rewards.len()`.
    ///
    /// # Errors
    /// [`Error::Empty`], [`Error::ZeroDim`], [`Error::LengthMismatch`] (including an `expert` flag
    /// vector that is not T long) and [`Error::NonFinite`].
    pub fn new(
        id: u64,
        states: Vec<f32>,
        state_dim: usize,
        actions: Vec<f32>,
        action_dim: usize,
        rewards: Vec<f32>,
        expert: Vec<bool>,
    ) -> Result<Self> {
        let len = check_steps(
            "episode", &states, state_dim, &actions, action_dim, &rewards,
        )?;
        if expert.len() != len {
            return Err(Error::LengthMismatch {
                what: "expert flags",
                expected: len,
                got: expert.len(),
            });
        }
        Ok(Episode {
            id,
            states,
            actions,
            rewards,
            expert,
            state_dim,
            action_dim,
            contexts: Vec::new(),
            context_dim: 0,
        })
    }

    /// Attaches per-step context features (flat T × `context_dim`); segments cut from the episode
    /// carry their rows (see [`Segment::with_contexts`]).
    ///
    /// # Errors
    /// [`Error::ZeroDim`], [`Error::LengthMismatch`] or [`Error::NonFinite`] for a buffer that is
    /// not T × `context_dim` finite values.
    pub fn with_contexts(mut self, contexts: Vec<f32>, context_dim: usize) -> Result<Episode> {
        check_contexts(&contexts, self.len(), context_dim)?;
        self.contexts = contexts;
        self.context_dim = context_dim;
        Ok(self)
    }

    /// A bootstrap demonstration: every step is expert-controlled.
    ///
    /// # Errors
    /// As [`Episode::new`].
    pub fn demonstration(
        id: u64,
        states: Vec<f32>,
        state_dim: usize,
        actions: Vec<f32>,
        action_dim: usize,
        rewards: Vec<f32>,
    ) -> Result<Self> {
        let expert = vec![true; rewards.len()];
        Episode::new(id, states, state_dim, actions, action_dim, rewards, expert)
    }

    /// The dimension C of the steps' contexts: that of the attached context features, or the
    /// state dimension when none are attached (the states are then the context).
    pub fn context_dim(&self) -> usize {
        if self.context_dim == 0 {
            self.state_dim
        } else {
            self.context_dim
        }
    }

    /// The caller's episode identifier.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Number of steps T (always ≥ 1).
    #[allow(clippy::len_without_is_empty)]
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// State dimension S.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// Action dimension A.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Per-step "expert in control" flags (T).
    pub fn expert_flags(&self) -> &[bool] {
        &self.expert
    }

    /// Action at step `t` (empty when out of range).
    pub fn action(&self, t: usize) -> &[f32] {
        row(&self.actions, self.action_dim, t)
    }

    /// State at step `t` (empty when out of range).
    pub fn state(&self, t: usize) -> &[f32] {
        row(&self.states, self.state_dim, t)
    }

    /// Rewards (T).
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// The maximal runs of expert control as `(start, len)`, in order.
    pub fn expert_blocks(&self) -> Vec<(usize, usize)> {
        let mut blocks = Vec::new();
        let mut start = None;
        for (t, &e) in self
            .expert
            .iter()
            .chain(std::iter::once(&false))
            .enumerate()
        {
            match (e, start) {
                (true, None) => start = Some(t),
                (false, Some(s)) => {
                    blocks.push((s, t - s));
                    start = None;
                }
                _ => {}
            }
        }
        blocks
    }

    /// The filter's candidate segments: every maximal run of expert control, cut into pieces of
    /// `segment_len` steps with the remainder joined to the last piece, so that every piece has
    /// L ≤ length < 2L steps; a run shorter than L stays whole (it passes through the filter).
    /// Returns `(start, len)` in episode order. `segment_len` 0 is treated as 1.
    ///
    /// ```
    /// use consistency_core::Episode;
    /// let expert = [false, true, true, true, true, true, true, true, false, true];
    /// let ep = Episode::new(0, vec![0.0; 10], 1, vec![0.0; 10], 1, vec![0.0; 10], expert.to_vec())?;
    /// // A run of 7 steps at L = 3 → pieces of 3 and 4; the final run of 1 stays whole.
    /// assert_eq!(ep.expert_segments(3), vec![(1, 3), (4, 4), (9, 1)]);
    /// # Ok::<(), consistency_core::Error>(())
    /// ```
    pub fn expert_segments(&self, segment_len: usize) -> Vec<(usize, usize)> {
        let l = segment_len.max(1);
        let mut out = Vec::new();
        for (start, run) in self.expert_blocks() {
            if run < l {
                out.push((start, run));
                continue;
            }
            let pieces = run / l;
            for p in 0..pieces {
                let len = if p + 1 == pieces { run - p * l } else { l };
                out.push((start + p * l, len));
            }
        }
        out
    }

    /// The steps `start .. start + len` as a segment (no bounds beyond the episode).
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] when the range is empty or leaves the episode.
    pub fn segment(&self, start: usize, len: usize, source: Source) -> Result<Segment> {
        let end = start
            .checked_add(len)
            .filter(|&e| e <= self.len() && len > 0);
        let Some(end) = end else {
            return Err(Error::LengthMismatch {
                what: "segment range",
                expected: self.len(),
                got: start.saturating_add(len),
            });
        };
        let seg = Segment::new(
            self.states[start * self.state_dim..end * self.state_dim].to_vec(),
            self.state_dim,
            self.actions[start * self.action_dim..end * self.action_dim].to_vec(),
            self.action_dim,
            self.rewards[start..end].to_vec(),
            Origin {
                episode: self.id,
                start,
                source,
            },
        )?;
        if self.context_dim == 0 {
            return Ok(seg);
        }
        let c = self.context_dim;
        seg.with_contexts(self.contexts[start * c..end * c].to_vec(), c)
    }
}
