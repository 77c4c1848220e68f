//! The core's outputs as Python objects: read-only, with numpy arrays for per-step values,
//! `__repr__` and `to_dict()` (the core's serde form, which is also the JSON Lines protocol's).

use crate::convert::{name, to_python, to_rows};
use consistency_core::{
    Admitted, BlockReport, Decision, Evidence, FilterOutput, FilterStats, Neighbour, Segment,
};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyList;

fn opt_f32(v: Option<f32>) -> String {
    v.map_or("None".into(), |x| format!("{x:.4}"))
}

fn opt_u64(v: Option<u64>) -> String {
    v.map_or("None".into(), |x| x.to_string())
}

/// A contiguous block of steps: states (L × S), actions (L × A), rewards (L), optional context
/// features (L × C), and where it came from.
#[pyclass(module = "consistency_il", name = "Segment", frozen)]
#[derive(Clone)]
pub struct PySegment {
    pub(crate) inner: Segment,
}

#[pymethods]
impl PySegment {
    /// States, float32 (L × S).
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        to_rows(py, self.inner.states(), self.inner.state_dim())
    }
    /// Actions, float32 (L × A).
    #[getter]
    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        to_rows(py, self.inner.actions(), self.inner.action_dim())
    }
    /// Rewards, float32 (L).
    #[getter]
    fn rewards<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.inner.rewards())
    }
    /// Context features (L × C): the attached ones, or the states when none are attached.
    #[getter]
    fn contexts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        to_rows(py, self.inner.contexts(), self.inner.context_dim())
    }
    /// Whether context features are attached.
    #[getter]
    fn has_contexts(&self) -> bool {
        self.inner.has_contexts()
    }
    /// The caller's episode id.
    #[getter]
    fn episode(&self) -> u64 {
        self.inner.origin().episode
    }
    /// Index of the first step within the episode.
    #[getter]
    fn start(&self) -> usize {
        self.inner.origin().start
    }
    /// `"bootstrap"` or `"online"`.
    #[getter]
    fn source(&self) -> String {
        name(&self.inner.origin().source)
    }
    /// How it was admitted to memory: `unfiltered`, `kept`, `corrected`, `substituted`, `relabelled`.
    #[getter]
    fn admission(&self) -> String {
        name(&self.inner.admission())
    }
    fn __len__(&self) -> usize {
        self.inner.len()
    }
    fn __repr__(&self) -> String {
        format!(
            "Segment(len={}, state_dim={}, action_dim={}, episode={}, start={}, source='{}', admission='{}')",
            self.inner.len(),
            self.inner.state_dim(),
            self.inner.action_dim(),
            self.episode(),
            self.start(),
            self.source(),
            self.admission()
        )
    }
}

/// One retrieved neighbour and how the candidate compares with it.
#[pyclass(module = "consistency_il", name = "Neighbour", frozen, get_all)]
#[derive(Clone)]
pub struct PyNeighbour {
    /// Memory id of the stored segment.
    id: u64,
    /// Cosine similarity of the embeddings, in [-1, 1].
    similarity: f32,
    /// L2 distance of the mean actions.
    action_gap: f32,
    /// Absolute difference of the mean rewards.
    reward_gap: f32,
    /// Whether the gap exceeds the action threshold.
    conflicting: bool,
}

impl From<&Neighbour> for PyNeighbour {
    fn from(n: &Neighbour) -> Self {
        PyNeighbour {
            id: n.id.0,
            similarity: n.similarity,
            action_gap: n.action_gap,
            reward_gap: n.reward_gap,
            conflicting: n.conflicting,
        }
    }
}

#[pymethods]
impl PyNeighbour {
    fn __repr__(&self) -> String {
        format!(
            "Neighbour(id={}, similarity={:.4}, action_gap={:.4}, reward_gap={:.4}, conflicting={})",
            self.id,
            self.similarity,
            self.action_gap,
            self.reward_gap,
            if self.conflicting { "True" } else { "False" }
        )
    }
}

/// What a rule saw when it decided.
#[pyclass(module = "consistency_il", name = "Evidence", frozen)]
#[derive(Clone)]
pub struct PyEvidence {
    pub(crate) inner: Evidence,
    pub(crate) action_dim: usize,
}

#[pymethods]
impl PyEvidence {
    /// Highest similarity to any stored segment (None when the memory is empty or the rule does
    /// not look).
    #[getter]
    fn max_similarity(&self) -> Option<f32> {
        self.inner.max_similarity
    }
    /// The neighbours considered, most similar first.
    #[getter]
    fn neighbours(&self) -> Vec<PyNeighbour> {
        self.inner
            .neighbours
            .iter()
            .map(PyNeighbour::from)
            .collect()
    }
    /// Paper rule: fraction of similar neighbours that conflict; consensus rule: outlier share.
    #[getter]
    fn conflict_fraction(&self) -> f32 {
        self.inner.conflict_fraction
    }
    /// Memory id of the reference segment, when one was used.
    #[getter]
    fn reference(&self) -> Option<u64> {
        self.inner.reference.map(|r| r.0)
    }
    /// Per-step distance to the reference or consensus action (L; empty without one).
    #[getter]
    fn step_gaps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.inner.step_gaps)
    }
    /// Consensus rule: per-step number of supporting memory steps (L; empty for other rules).
    #[getter]
    fn step_support<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        PyArray1::from_slice(py, &self.inner.step_support)
    }
    /// Consensus rule: per-step outlier threshold (L; empty for other rules).
    #[getter]
    fn step_thresholds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.inner.step_thresholds)
    }
    /// Consensus rule, noise-aware mode: per-step squared residual a clean label is expected to
    /// have, V_t (L; empty otherwise).
    #[getter]
    fn step_expected<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.inner.step_expected)
    }
    /// Consensus rule, noise-aware mode: per-step shrinkage weight w_t towards the consensus (L;
    /// empty otherwise).
    #[getter]
    fn step_weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.inner.step_weights)
    }
    /// Consensus rule: per-step consensus action (L × A; 0 rows for other rules).
    #[getter]
    fn consensus<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        to_rows(py, &self.inner.consensus, self.action_dim)
    }
    /// The core's serde form (flat per-step actions).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner)
    }
    fn __repr__(&self) -> String {
        format!(
            "Evidence(max_similarity={}, neighbours={}, conflict_fraction={:.4}, reference={}, steps={})",
            opt_f32(self.inner.max_similarity),
            self.inner.neighbours.len(),
            self.inner.conflict_fraction,
            opt_u64(self.inner.reference.map(|r| r.0)),
            self.inner.step_gaps.len()
        )
    }
}

/// The decision of a rule for one candidate segment, with its evidence.
///
/// `kind` is `keep`, `discard`, `correct` or `requery`; `reason` names why for keep and discard.
/// A correction carries `steps` and their `replacement` actions; a requery carries its
/// `outliers` and the `proposal` chunk. Fields that do not apply are None.
#[pyclass(module = "consistency_il", name = "Decision", frozen)]
#[derive(Clone)]
pub struct PyDecision {
    pub(crate) inner: Decision,
    pub(crate) action_dim: usize,
}

#[pymethods]
impl PyDecision {
    /// `keep`, `discard`, `correct` or `requery`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind().name()
    }
    /// Why it was kept or discarded (`consistent`, `novel_context`, `conflict`, ...); None for
    /// correct and requery.
    #[getter]
    fn reason(&self) -> Option<String> {
        match &self.inner {
            Decision::Keep { reason, .. } => Some(name(reason)),
            Decision::Discard { reason, .. } => Some(name(reason)),
            _ => None,
        }
    }
    /// What the rule saw.
    #[getter]
    fn evidence(&self) -> PyEvidence {
        PyEvidence {
            inner: self.inner.evidence().clone(),
            action_dim: self.action_dim,
        }
    }
    /// Correct: indices of the replaced steps, ascending.
    #[getter]
    fn steps(&self) -> Option<Vec<usize>> {
        match &self.inner {
            Decision::Correct { steps, .. } => Some(steps.clone()),
            _ => None,
        }
    }
    /// Correct: the new actions of `steps` (len(steps) × A).
    #[getter]
    fn replacement<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        match &self.inner {
            Decision::Correct { replacement, .. } => {
                to_rows(py, replacement, self.action_dim).map(Some)
            }
            _ => Ok(None),
        }
    }
    /// Requery: the outlier steps, ascending.
    #[getter]
    fn outliers(&self) -> Option<Vec<usize>> {
        match &self.inner {
            Decision::Requery { outliers, .. } => Some(outliers.clone()),
            _ => None,
        }
    }
    /// Requery: the proposed chunk (L × A).
    #[getter]
    fn proposal<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        match &self.inner {
            Decision::Requery { proposal, .. } => to_rows(py, proposal, self.action_dim).map(Some),
            _ => Ok(None),
        }
    }
    /// The core's serde form: `{"decision": kind, ...}` with flat action buffers.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner)
    }
    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
    fn __repr__(&self) -> String {
        let detail = match &self.inner {
            Decision::Keep { reason, .. } => format!("reason='{}'", name(reason)),
            Decision::Discard { reason, .. } => format!("reason='{}'", name(reason)),
            Decision::Correct { steps, .. } => format!("steps={steps:?}"),
            Decision::Requery { outliers, .. } => format!("outliers={outliers:?}"),
        };
        let e = self.inner.evidence();
        format!(
            "Decision(kind='{}', {detail}, max_similarity={}, conflict_fraction={:.4})",
            self.kind(),
            opt_f32(e.max_similarity),
            e.conflict_fraction
        )
    }
}

/// One candidate decided, resolved and (when admitted) stored: the result of
/// `ConsistencyFilter.admit`.
#[pyclass(module = "consistency_il", name = "Admitted", frozen)]
pub struct PyAdmitted {
    pub(crate) inner: Admitted,
    pub(crate) action_dim: usize,
}

#[pymethods]
impl PyAdmitted {
    /// The rule's decision.
    #[getter]
    fn decision(&self) -> PyDecision {
        PyDecision {
            inner: self.inner.decision.clone(),
            action_dim: self.action_dim,
        }
    }
    /// What became of the candidate: `kept`, `corrected`, `requery_substituted`,
    /// `requery_answered`, `requery_dropped` or `discarded`.
    #[getter]
    fn outcome(&self) -> String {
        name(&self.inner.outcome)
    }
    /// The admitted actions (L × A), None when dropped.
    #[getter]
    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        self.inner
            .segment
            .as_ref()
            .map(|s| to_rows(py, s.actions(), s.action_dim()))
            .transpose()
    }
    /// Per-step flags (L): whether the admitted action differs from the candidate's.
    #[getter]
    fn changed<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.inner.changed)
    }
    /// Memory id of the stored segment, None when dropped.
    #[getter]
    fn stored_as(&self) -> Option<u64> {
        self.inner.stored_as.map(|s| s.0)
    }
    fn __repr__(&self) -> String {
        format!(
            "Admitted(outcome='{}', decision='{}', steps_changed={}, stored_as={})",
            self.outcome(),
            self.inner.decision.kind().name(),
            self.inner.changed.iter().filter(|&&c| c).count(),
            opt_u64(self.stored_as())
        )
    }
}

/// What happened to one expert block of an episode.
#[pyclass(module = "consistency_il", name = "BlockReport", frozen)]
pub struct PyBlockReport {
    inner: BlockReport,
    action_dim: usize,
}

#[pymethods]
impl PyBlockReport {
    /// First step of the block in the episode.
    #[getter]
    fn start(&self) -> usize {
        self.inner.start
    }
    /// Number of steps.
    #[getter]
    fn len(&self) -> usize {
        self.inner.len
    }
    /// The rule's decision; None for a block shorter than the segment length (passed through).
    #[getter]
    fn decision(&self) -> Option<PyDecision> {
        self.inner.decision.as_ref().map(|d| PyDecision {
            inner: d.clone(),
            action_dim: self.action_dim,
        })
    }
    /// What became of the block (as `Admitted.outcome`, or `passed_through`).
    #[getter]
    fn outcome(&self) -> String {
        name(&self.inner.outcome)
    }
    /// Memory id of the stored block, None when dropped or passed through.
    #[getter]
    fn stored_as(&self) -> Option<u64> {
        self.inner.stored_as.map(|s| s.0)
    }
    fn __repr__(&self) -> String {
        format!(
            "BlockReport(start={}, len={}, decision={}, outcome='{}', stored_as={})",
            self.inner.start,
            self.inner.len,
            self.inner
                .decision
                .as_ref()
                .map_or("None".into(), |d| format!("'{}'", d.kind().name())),
            self.outcome(),
            opt_u64(self.stored_as())
        )
    }
}

/// Counts of what the filter did (per episode, or summed over a filter's life).
#[pyclass(module = "consistency_il", name = "FilterStats", frozen)]
pub struct PyFilterStats {
    pub(crate) inner: FilterStats,
}

#[pymethods]
impl PyFilterStats {
    /// Blocks kept unchanged.
    #[getter]
    fn kept(&self) -> u64 {
        self.inner.kept
    }
    /// Blocks with a few steps corrected.
    #[getter]
    fn corrected(&self) -> u64 {
        self.inner.corrected
    }
    /// Blocks that got a requery decision (substituted, answered or dropped).
    #[getter]
    fn requeried(&self) -> u64 {
        self.inner.requeried
    }
    /// Blocks discarded.
    #[getter]
    fn discarded(&self) -> u64 {
        self.inner.discarded
    }
    /// Expert blocks shorter than the segment length, admitted unfiltered.
    #[getter]
    fn passed_through(&self) -> u64 {
        self.inner.passed_through
    }
    /// Steps whose admitted action differs from the candidate's.
    #[getter]
    fn steps_changed(&self) -> u64 {
        self.inner.steps_changed
    }
    /// Requeried blocks that were dropped.
    #[getter]
    fn requery_dropped(&self) -> u64 {
        self.inner.requery_dropped
    }
    /// Steps the expert labelled again through the oracle.
    #[getter]
    fn requery_expert_steps(&self) -> u64 {
        self.inner.requery_expert_steps
    }
    /// The counts as a dict (the core's serde form).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner)
    }
    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "FilterStats(kept={}, corrected={}, requeried={}, discarded={}, passed_through={}, steps_changed={}, requery_dropped={}, requery_expert_steps={})",
            s.kept, s.corrected, s.requeried, s.discarded, s.passed_through, s.steps_changed, s.requery_dropped, s.requery_expert_steps
        )
    }
}

/// The filter's output for one episode: the admitted expert labels (add them to your buffer
/// instead of the raw ones), one report per block, and the episode's counts.
///
/// Row i of `actions` is the admitted label of episode step `indices[i]`; `changed[i]` says
/// whether the filter replaced it. Robot-controlled steps never appear.
#[pyclass(module = "consistency_il", name = "FilterOutput", frozen)]
pub struct PyFilterOutput {
    pub(crate) inner: FilterOutput,
    pub(crate) action_dim: usize,
}

#[pymethods]
impl PyFilterOutput {
    /// Episode step of each admitted label (int64, ascending).
    #[getter]
    fn indices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_iter(py, self.inner.admitted.iter().map(|s| s.index as i64))
    }
    /// The admitted labels (n × A).
    #[getter]
    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let flat: Vec<f32> = self
            .inner
            .admitted
            .iter()
            .flat_map(|s| s.action.iter().copied())
            .collect();
        to_rows(py, &flat, self.action_dim)
    }
    /// Whether the filter changed each admitted label (n).
    #[getter]
    fn changed<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_iter(py, self.inner.admitted.iter().map(|s| s.changed))
    }
    /// One report per expert block, in episode order.
    #[getter]
    fn blocks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items: Vec<PyBlockReport> = self
            .inner
            .blocks
            .iter()
            .map(|b| PyBlockReport {
                inner: b.clone(),
                action_dim: self.action_dim,
            })
            .collect();
        PyList::new(py, items)
    }
    /// This episode's counts.
    #[getter]
    fn stats(&self) -> PyFilterStats {
        PyFilterStats {
            inner: self.inner.stats,
        }
    }
    /// What the call probably did not intend, as dicts with a `kind` (`empty_memory`,
    /// `unused_oracle`, `no_oracle`, `short_takeover`) and its fields; each also raised a
    /// `ConsistencyWarning`.
    #[getter]
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.diagnostics)
    }
    /// The core's serde form (`admitted`, `blocks`, `stats`, and `diagnostics` when there are any).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner)
    }
    fn __len__(&self) -> usize {
        self.inner.admitted.len()
    }
    fn __repr__(&self) -> String {
        let s = &self.inner.stats;
        format!(
            "FilterOutput(admitted={}, blocks={}, kept={}, corrected={}, requeried={}, discarded={}, passed_through={})",
            self.inner.admitted.len(),
            self.inner.blocks.len(),
            s.kept,
            s.corrected,
            s.requeried,
            s.discarded,
            s.passed_through
        )
    }
}
