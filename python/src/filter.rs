//! The episode-level filter (the core's `ConsistencyFilter`) with a Python callable as the requery
//! oracle.

use crate::convert::{flags, flat, Steps};
use crate::memory::{read_file, write_file, PyCosineMemory};
use crate::objects::{PyAdmitted, PyDecision, PyFilterOutput, PyFilterStats, PySegment};
use crate::rules::{py_encoder, py_rule, AnyEncoder, AnyRule, PyAdmissionRule, PySegmentEncoder};
use crate::{core_err, input_err};
use consistency_core::{
    ConsistencyFilter, CosineMemory, Diagnostic, Episode, FilterConfig, FilterStats,
    MemorySnapshot, Origin, RequeryOracle, RequeryPolicy, RuleConfig, Segment, SegmentEncoder,
    SegmentMemory, Source,
};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use std::path::PathBuf;

type Filter = ConsistencyFilter<AnyEncoder, CosineMemory, AnyRule>;

/// The requery names of `consistency-il filter` and `run` (`requery = "proposal"|"expert"|"drop"`).
fn requery_policy(name: &str) -> PyResult<RequeryPolicy> {
    match name {
        "proposal" => Ok(RequeryPolicy::Substitute),
        "expert" => Ok(RequeryPolicy::AskExpert),
        "drop" => Ok(RequeryPolicy::Drop),
        other => Err(input_err(format!(
            "requery must be \"proposal\", \"expert\" or \"drop\", got {other:?}"
        ))),
    }
}

fn requery_name(policy: RequeryPolicy) -> &'static str {
    match policy {
        RequeryPolicy::Substitute => "proposal",
        RequeryPolicy::AskExpert => "expert",
        RequeryPolicy::Drop => "drop",
    }
}

/// A Python callable `oracle(segment, proposal) -> actions | None` as the core's requery oracle.
/// Called with the GIL re-acquired. If it raises (or returns something that is not an array of
/// numbers), the exception is kept and the core is handed an empty answer, which it rejects
/// (`BadRequery`) before storing or counting anything; the caller then raises the kept exception.
struct PyOracle {
    callable: Option<Py<PyAny>>,
    error: Option<PyErr>,
}

impl PyOracle {
    /// The oracle, checked to be callable up front (a `TypeError` otherwise, not only when a
    /// requery happens).
    fn new(callable: Option<Bound<'_, PyAny>>) -> PyResult<PyOracle> {
        let callable = callable.filter(|c| !c.is_none());
        if let Some(c) = &callable {
            if !c.is_callable() {
                return Err(PyTypeError::new_err(format!(
                    "oracle must be callable as oracle(segment, proposal) -> actions or None, got {}",
                    c.get_type().name()?
                )));
            }
        }
        Ok(PyOracle {
            callable: callable.map(Bound::unbind),
            error: None,
        })
    }

    /// The core's result, with an oracle exception taking precedence over the error it caused.
    fn finish<T>(self, result: consistency_core::Result<T>) -> PyResult<T> {
        match (self.error, result) {
            (Some(e), _) => Err(e),
            (None, r) => r.map_err(core_err),
        }
    }
}

impl RequeryOracle for PyOracle {
    fn is_available(&self) -> bool {
        self.callable.is_some()
    }

    fn requery(&mut self, segment: &Segment, proposal: &[f32]) -> Option<Vec<f32>> {
        let callable = self.callable.as_ref()?;
        let answer = Python::attach(|py| -> PyResult<Option<Vec<f32>>> {
            let seg = Bound::new(
                py,
                PySegment {
                    inner: segment.clone(),
                },
            )?;
            let proposal = crate::convert::to_rows(py, proposal, segment.action_dim())?;
            let out = callable.bind(py).call1((seg, proposal))?;
            if out.is_none() {
                return Ok(None);
            }
            Ok(Some(flat(&out, "oracle answer")?))
        });
        match answer {
            Ok(a) => a,
            Err(e) => {
                self.error = Some(e);
                Some(Vec::new())
            }
        }
    }
}

/// Encoder + memory + admission rule + requery policy: the post-episode filter.
///
/// After each episode call `filter_episode` with its states, actions and per-step "expert in
/// control" flags, and add the returned labels to the human buffer instead of the raw ones.
#[pyclass(module = "consistency_il", name = "ConsistencyFilter")]
pub struct PyConsistencyFilter {
    inner: Filter,
}

impl PyConsistencyFilter {
    fn steps(
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Steps> {
        Steps::read(states, actions, rewards, contexts)
    }
}

#[pymethods]
impl PyConsistencyFilter {
    /// A filter over `encoder` and `rule`. `segment_len` is L (takeovers are cut into candidates
    /// of L..2L-1 steps, demos seed the memory in windows of L); `requery` is how a requery
    /// decision is resolved: `"proposal"` (substitute the rule's proposal), `"expert"` (ask the
    /// `oracle` given to `filter_episode`/`admit`; no oracle or None drops) or `"drop"`. The memory
    /// starts empty (unbounded, or bounded by `capacity`) or as a copy of `memory`.
    #[new]
    #[pyo3(signature = (encoder, rule, segment_len=None, requery="proposal", capacity=None, memory=None))]
    fn new(
        encoder: PyRef<'_, PySegmentEncoder>,
        rule: PyRef<'_, PyAdmissionRule>,
        segment_len: Option<usize>,
        requery: &str,
        capacity: Option<usize>,
        memory: Option<PyRef<'_, PyCosineMemory>>,
    ) -> PyResult<Self> {
        let encoder = encoder.encoder.clone();
        let memory = match (memory, capacity) {
            (Some(_), Some(_)) => {
                return Err(input_err(
                    "give a memory or a capacity, not both (the memory has its own capacity)",
                ))
            }
            (Some(m), None) => m.inner.clone(),
            (None, Some(c)) => CosineMemory::with_capacity(encoder.dim(), c).map_err(core_err)?,
            (None, None) => CosineMemory::new(encoder.dim()).map_err(core_err)?,
        };
        let config = FilterConfig {
            segment_len: segment_len.unwrap_or(FilterConfig::default().segment_len),
            requery: requery_policy(requery)?,
        };
        let inner = ConsistencyFilter::new(encoder, memory, rule.rule, config).map_err(core_err)?;
        Ok(PyConsistencyFilter { inner })
    }

    /// Seeds the memory from a bootstrap demonstration (every window of `segment_len` steps from
    /// step 0; a shorter remainder is not stored). Returns the number of windows stored.
    #[pyo3(signature = (states, actions, rewards=None, contexts=None, episode=0))]
    fn seed_demo(
        &mut self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
        episode: i64,
    ) -> PyResult<usize> {
        let steps = Self::steps(states, actions, rewards, contexts)?;
        let expert = vec![true; steps.rewards.len()];
        let demo = steps.episode(episode_id(episode)?, expert)?;
        let filter = &mut self.inner;
        py.detach(|| filter.seed_demo(&demo)).map_err(core_err)
    }

    /// Stores one trusted segment without deciding it; returns its memory id.
    #[pyo3(signature = (states, actions, rewards=None, contexts=None, episode=0, start=0))]
    #[allow(clippy::too_many_arguments)]
    fn seed_segment(
        &mut self,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
        episode: i64,
        start: usize,
    ) -> PyResult<u64> {
        let origin = Origin {
            episode: episode_id(episode)?,
            start,
            source: Source::Bootstrap,
        };
        let seg = Self::steps(states, actions, rewards, contexts)?.segment(origin)?;
        Ok(self.inner.seed_segment(seg).map_err(core_err)?.0)
    }

    /// Filters one episode: every run of expert control (`expert`, T booleans) is cut into
    /// candidates (`expert_segments`), each decided, resolved (requery through `oracle` under
    /// `requery="expert"`) and stored, in episode order. The GIL is released while deciding; it
    /// is re-acquired to call the oracle.
    ///
    /// `oracle(segment, proposal)` gets the candidate `Segment` and the rule's proposal (L × A) and
    /// returns fresh actions (L × A) or None to drop the block; a non-callable oracle is a
    /// `TypeError` up front. If it raises, the exception propagates; candidates before that block
    /// stay admitted (as for any error of the core). `expert` must be booleans (or integers 0/1;
    /// floats are a `TypeError`).
    ///
    /// Calls that are legal but probably not meant raise a `ConsistencyWarning` (and are listed
    /// in the output's `diagnostics`): an empty memory (no `seed_demo` yet), an oracle under a
    /// requery policy that never calls it, `requery="expert"` without an oracle (requeried blocks
    /// are dropped), takeovers shorter than `segment_len` (admitted unfiltered).
    #[pyo3(signature = (states, actions, expert, rewards=None, contexts=None, oracle=None, episode=0))]
    #[allow(clippy::too_many_arguments)]
    fn filter_episode(
        &mut self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        expert: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
        oracle: Option<Bound<'_, PyAny>>,
        episode: i64,
    ) -> PyResult<PyFilterOutput> {
        let steps = Self::steps(states, actions, rewards, contexts)?;
        let action_dim = steps.action_dim;
        let ep = steps.episode(episode_id(episode)?, flags(expert, "expert")?)?;
        let mut oracle = PyOracle::new(oracle)?;
        let filter = &mut self.inner;
        let result = py.detach(|| filter.filter_episode(&ep, &mut oracle));
        let inner = oracle.finish(result)?;
        warn(py, &inner.diagnostics)?;
        Ok(PyFilterOutput { inner, action_dim })
    }

    /// Decides one candidate segment, resolves the decision and, when admitted, stores it: the
    /// step `filter_episode` applies to each candidate, for callers that cut their own.
    #[pyo3(signature = (states, actions, rewards=None, contexts=None, oracle=None, episode=0, start=0))]
    #[allow(clippy::too_many_arguments)]
    fn admit(
        &mut self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
        oracle: Option<Bound<'_, PyAny>>,
        episode: i64,
        start: usize,
    ) -> PyResult<PyAdmitted> {
        let origin = Origin {
            episode: episode_id(episode)?,
            start,
            source: Source::Online,
        };
        let seg = Self::steps(states, actions, rewards, contexts)?.segment(origin)?;
        let mut oracle = PyOracle::new(oracle)?;
        let filter = &mut self.inner;
        let result = py.detach(|| filter.admit(&seg, &mut oracle));
        Ok(PyAdmitted {
            inner: oracle.finish(result)?,
            action_dim: seg.action_dim(),
        })
    }

    /// Decides one candidate against the memory without changing anything.
    #[pyo3(signature = (states, actions, rewards=None, contexts=None))]
    fn decide(
        &self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyDecision> {
        let seg = Self::steps(states, actions, rewards, contexts)?.segment(Origin::default())?;
        let filter = &self.inner;
        let decision = py.detach(|| filter.decide(&seg)).map_err(core_err)?;
        Ok(PyDecision {
            inner: decision,
            action_dim: seg.action_dim(),
        })
    }

    /// Counts summed over every `filter_episode` and `admit` call.
    #[getter]
    fn stats(&self) -> PyFilterStats {
        PyFilterStats {
            inner: self.inner.stats(),
        }
    }

    /// The segment length L.
    #[getter]
    fn segment_len(&self) -> usize {
        self.inner.config().segment_len
    }

    /// The requery policy's name (`proposal`, `expert` or `drop`).
    #[getter]
    fn requery(&self) -> &'static str {
        requery_name(self.inner.config().requery)
    }

    /// The consensus rule's noise-aware block gate, or None for another rule or test.
    #[getter]
    fn noise_gate(&self) -> Option<f32> {
        self.inner
            .rule()
            .as_consensus()
            .and_then(|r| r.config().noise_gate())
    }

    /// Sets the noise-aware block gate between episodes (e.g. from a `ResidualTally`'s ratio); a
    /// `ConsistencyError` for another rule or test.
    fn set_noise_gate(&mut self, gate: f32) -> PyResult<()> {
        let Some(rule) = self.inner.rule_mut().as_consensus_mut() else {
            return Err(input_err(
                "noise_gate is a setting of the consensus rule's noise-aware test; this filter has another rule",
            ));
        };
        let mut config = *rule.config();
        config.set_noise_gate(gate).map_err(core_err)?;
        rule.set_config(config).map_err(core_err)
    }

    /// A copy of the memory.
    #[getter]
    fn memory(&self) -> PyCosineMemory {
        PyCosineMemory {
            inner: self.inner.memory().clone(),
        }
    }

    /// Writes the memory's snapshot JSON to `path` (the format of `CosineMemory.save` and of the
    /// `filter` service's `save` op) with this filter's settings: its rule, its encoder and its
    /// segment length, which `load` checks.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let text =
            serde_json::to_string(&self.inner.snapshot()).map_err(|e| input_err(e.to_string()))?;
        write_file(py, path, text)
    }

    /// Replaces the memory with the snapshot at `path`. A snapshot a filter saved records its rule,
    /// encoder and segment length: one made with other settings is a `ConsistencyError` naming the
    /// setting and both values (a memory saved on its own, or by the service, records none and
    /// loads unchecked). Its dimension must be the encoder's. Counts are kept; on error the memory
    /// is unchanged.
    fn load(&mut self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let snapshot = parse_snapshot(&read_file(py, path)?)?;
        self.inner.load_snapshot(snapshot).map_err(core_err)
    }

    /// Pickling and `copy.deepcopy`: the encoder, the rule, the settings, the memory's snapshot
    /// and the counts, as JSON.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let state = serde_json::json!({
            "encoder": self.inner.encoder(),
            "rule": self.inner.rule().config(),
            "segment_len": self.inner.config().segment_len,
            "requery": self.requery(),
            "snapshot": self.inner.snapshot(),
            "stats": self.inner.stats(),
        });
        Ok((
            py.import("consistency_il._core")?
                .getattr("_filter_from_json")?,
            (state.to_string(),),
        ))
    }

    fn __len__(&self) -> usize {
        self.inner.memory().len()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let rule = py_rule(py, *self.inner.rule())?
            .bind(py)
            .repr()?
            .to_string();
        let encoder = py_encoder(py, self.inner.encoder().clone())?
            .bind(py)
            .repr()?
            .to_string();
        Ok(format!(
            "ConsistencyFilter(rule={rule}, encoder={encoder}, segment_len={}, requery='{}', memory={})",
            self.inner.config().segment_len,
            self.requery(),
            self.inner.memory().len()
        ))
    }
}

/// A snapshot from JSON (checked when loaded).
fn parse_snapshot(text: &str) -> PyResult<MemorySnapshot> {
    serde_json::from_str(text).map_err(|e| input_err(format!("invalid memory snapshot: {e}")))
}

/// A filter from the state `__reduce__` writes.
#[pyfunction]
pub fn _filter_from_json(text: &str) -> PyResult<PyConsistencyFilter> {
    #[derive(serde::Deserialize)]
    struct State {
        encoder: AnyEncoder,
        rule: RuleConfig,
        segment_len: usize,
        requery: String,
        snapshot: MemorySnapshot,
        stats: FilterStats,
    }
    let s: State =
        serde_json::from_str(text).map_err(|e| input_err(format!("filter state: {e}")))?;
    let memory = CosineMemory::new(s.encoder.dim()).map_err(core_err)?;
    let config = FilterConfig {
        segment_len: s.segment_len,
        requery: requery_policy(&s.requery)?,
    };
    let rule = s.rule.build().map_err(core_err)?;
    let mut inner = ConsistencyFilter::new(s.encoder, memory, rule, config).map_err(core_err)?;
    inner.load_snapshot(s.snapshot).map_err(core_err)?;
    inner.set_stats(s.stats);
    Ok(PyConsistencyFilter { inner })
}

/// The filter's candidates for per-step "expert in control" flags: every maximal run of `True`
/// cut into pieces of `segment_len` steps (the remainder joined to the last piece); a run shorter
/// than `segment_len` stays whole. Returns `(start, len)` pairs in episode order.
#[pyfunction]
pub fn expert_segments(
    expert: &Bound<'_, PyAny>,
    segment_len: usize,
) -> PyResult<Vec<(usize, usize)>> {
    let expert = flags(expert, "expert")?;
    let t = expert.len();
    let ep = Episode::new(0, vec![0.0; t], 1, vec![0.0; t], 1, vec![0.0; t], expert)
        .map_err(core_err)?;
    Ok(ep.expert_segments(segment_len))
}

/// The core's diagnostics as `ConsistencyWarning`s: one per kind, short takeovers in one.
fn warn(py: Python<'_>, diagnostics: &[Diagnostic]) -> PyResult<()> {
    let category = py.get_type::<crate::ConsistencyWarning>();
    let short: Vec<(usize, usize, usize)> = diagnostics
        .iter()
        .filter_map(|d| match *d {
            Diagnostic::ShortTakeover {
                start,
                len,
                segment_len,
            } => Some((start, len, segment_len)),
            _ => None,
        })
        .collect();
    for d in diagnostics {
        if !matches!(d, Diagnostic::ShortTakeover { .. }) {
            PyErr::warn(py, &category, &std::ffi::CString::new(d.to_string())?, 2)?;
        }
    }
    // One message per segment length (the blocks are in `diagnostics`), so that Python's default
    // filter shows it once instead of once per episode.
    if let Some(&(_, _, l)) = short.first() {
        let message = format!(
            "expert blocks shorter than segment_len {l} were admitted unfiltered (their steps are in \
             FilterOutput.diagnostics); a smaller segment_len filters them"
        );
        PyErr::warn(py, &category, &std::ffi::CString::new(message)?, 2)?;
    }
    Ok(())
}

/// An episode id from Python: a negative one is a `ConsistencyError` (a `ValueError`) naming it,
/// not an `OverflowError`.
fn episode_id(episode: i64) -> PyResult<u64> {
    u64::try_from(episode).map_err(|_| {
        crate::input_err(format!(
            "episode must be a non-negative integer, got {episode}"
        ))
    })
}
