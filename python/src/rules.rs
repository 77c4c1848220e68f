//! Admission rules, segment encoders and the context standardizer.
//!
//! Each rule is a subclass of `AdmissionRule` (which holds the core rule and decides), each encoder
//! a subclass of `SegmentEncoder`. Thresholds are keyword arguments named as the core's config
//! fields (the `rule.*` and `consensus.*` keys of `consistency-il filter --set`); a name not given
//! keeps the core's default, an unknown name is an error.

use crate::convert::{rows as read_rows, to_python, to_rows, vector, Steps};
use crate::memory::PyCosineMemory;
use crate::{core_err, input_err};
use consistency_core::consensus::{FlatConsensus, Preset};
pub(crate) use consistency_core::AnyRule;
use consistency_core::{
    AdmissionRule, AdmitAll, ConsensusConfig, ConsensusRule, ConsistencyConfig, ConsistencyRule,
    ContextEncoder, MeanPoolEncoder, Origin, RuleConfig, Segment, SegmentEncoder, SimilarityGate,
    Standardizer,
};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt};
use serde::{de::DeserializeOwned, Serialize};

/// `defaults` with the keyword arguments applied, through the core's serde form (so names, types
/// and unknown keys are checked by the core's own definitions). `optional` names settings that the
/// serde form leaves out at their default (the core's `exempt_dims`).
pub(crate) fn configured<T: Serialize + DeserializeOwned>(
    defaults: T,
    kwargs: Option<&Bound<'_, PyDict>>,
    what: &str,
    optional: &[&str],
) -> PyResult<T> {
    let mut tree = serde_json::to_value(defaults).map_err(|e| input_err(e.to_string()))?;
    let obj = tree
        .as_object_mut()
        .ok_or_else(|| input_err(format!("{what} did not serialise to an object")))?;
    for (key, value) in kwargs.into_iter().flatten() {
        let key: String = key.extract()?;
        if !obj.contains_key(&key) && !optional.contains(&key.as_str()) {
            let mut known: Vec<&str> = obj.keys().map(String::as_str).collect();
            known.extend(optional);
            return Err(PyTypeError::new_err(format!(
                "{what} has no setting {key:?} (known: {known:?})"
            )));
        }
        let json = if value.is_none() {
            serde_json::Value::Null
        } else if value.is_instance_of::<PyBool>() {
            return Err(PyTypeError::new_err(format!(
                "{what}.{key} must be a number"
            )));
        } else if value.is_instance_of::<PyInt>() {
            serde_json::Value::from(value.extract::<i64>()?)
        } else if value.is_instance_of::<PyFloat>() || value.hasattr("__float__")? {
            let x: f64 = value.extract()?;
            serde_json::Number::from_f64(x)
                .map(serde_json::Value::Number)
                .ok_or_else(|| input_err(format!("invalid config: {key} = {x} (a finite value)")))?
        } else if let Ok(list) = value.extract::<Vec<i64>>() {
            serde_json::Value::from(list)
        } else {
            return Err(PyTypeError::new_err(format!(
                "{what}.{key} must be a number, a list of integers or None"
            )));
        };
        obj.insert(key, json);
    }
    serde_json::from_value(tree).map_err(|e| input_err(format!("{what}: {e}")))
}

/// The base class of the admission rules: decides a candidate segment against a memory.
#[pyclass(module = "consistency_il", name = "AdmissionRule", subclass, frozen)]
pub struct PyAdmissionRule {
    pub(crate) rule: AnyRule,
}

#[pymethods]
impl PyAdmissionRule {
    /// Decides the candidate (`states` L × S, `actions` L × A, embedded as `embedding`) against
    /// `memory`, without changing it. The GIL is released while deciding.
    #[pyo3(signature = (memory, states, actions, embedding, rewards=None, contexts=None))]
    #[allow(clippy::too_many_arguments)]
    fn decide(
        &self,
        py: Python<'_>,
        memory: PyRef<'_, PyCosineMemory>,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        embedding: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<crate::objects::PyDecision> {
        let seg = Steps::read(states, actions, rewards, contexts)?.segment(Origin::default())?;
        let z = vector(embedding, "embedding")?;
        let rule = self.rule;
        let memory = &memory.inner;
        let decision = py
            .detach(|| rule.decide(&seg, &z, memory))
            .map_err(core_err)?;
        Ok(crate::objects::PyDecision {
            inner: decision,
            action_dim: seg.action_dim(),
        })
    }

    /// The rule's thresholds as a dict (empty for `AdmitAll`).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match self.rule {
            AnyRule::Paper(r) => to_python(py, r.config()),
            AnyRule::Consensus(r) => to_python(py, r.flat()),
            AnyRule::Similarity(r) => to_python(py, &serde_json::json!({"tau_sim": r.tau_sim()})),
            _ => to_python(py, &serde_json::json!({})),
        }
    }

    /// The rule's name, its test mode for the consensus rule, and the thresholds it reads, as
    /// keyword arguments.
    fn __repr__(&self) -> String {
        let kwargs = |v: serde_json::Value| -> String {
            v.as_object()
                .map(|o| {
                    o.iter()
                        .map(|(k, v)| format!("{k}={}", py_literal(v)))
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_default()
        };
        match self.rule {
            AnyRule::Consensus(r) => format!(
                "ConsensusRule(mode='{}', {})",
                r.config().mode(),
                kwargs(consensus_keys(r.config()))
            ),
            AnyRule::Paper(r) => format!(
                "ConsistencyRule({})",
                kwargs(serde_json::to_value(r.config()).unwrap_or_default())
            ),
            AnyRule::Similarity(g) => format!("SimilarityGate(tau_sim={})", g.tau_sim()),
            _ => "AdmitAll()".into(),
        }
    }

    /// Pickling and `copy.deepcopy`: rebuilt from the rule's config (the core's `RuleConfig` as
    /// JSON).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let json =
            serde_json::to_string(&self.rule.config()).map_err(|e| input_err(e.to_string()))?;
        Ok((
            py.import("consistency_il._core")?
                .getattr("_rule_from_json")?,
            (json,),
        ))
    }
}

/// What `__reduce__` returns: a callable and its arguments.
pub(crate) type Reduced<'py, A> = (Bound<'py, PyAny>, A);

/// A JSON value written as a Python literal (None, True/False, numbers as they are, lists).
fn py_literal(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => "None".into(),
        serde_json::Value::Bool(b) => if *b { "True" } else { "False" }.into(),
        other => other.to_string(),
    }
}

/// A core rule as its Python class (`ConsensusRule`, `ConsistencyRule`, `SimilarityGate`,
/// `AdmitAll`).
pub(crate) fn py_rule(py: Python<'_>, rule: AnyRule) -> PyResult<Py<PyAny>> {
    let base = PyClassInitializer::from(PyAdmissionRule { rule });
    Ok(match rule {
        AnyRule::Consensus(_) => Py::new(py, base.add_subclass(PyConsensusRule))?.into_any(),
        AnyRule::Paper(_) => Py::new(py, base.add_subclass(PyConsistencyRule))?.into_any(),
        AnyRule::Similarity(_) => Py::new(py, base.add_subclass(PySimilarityGate))?.into_any(),
        _ => Py::new(py, base.add_subclass(PyAdmitAll))?.into_any(),
    })
}

/// A rule from its `RuleConfig` JSON (what `__reduce__` writes).
#[pyfunction]
pub fn _rule_from_json(py: Python<'_>, text: &str) -> PyResult<Py<PyAny>> {
    let config: RuleConfig =
        serde_json::from_str(text).map_err(|e| input_err(format!("rule config: {e}")))?;
    py_rule(py, config.build().map_err(core_err)?)
}

/// The paper's consistency rule (one time-aligned reference per candidate).
///
/// Keyword arguments: `tau_sim`, `tau_a`, `tau_frac`, `k`, `rho`, `tau_r` (the core's
/// `ConsistencyConfig`; unnamed ones keep the core's defaults).
#[pyclass(module = "consistency_il", name = "ConsistencyRule", extends = PyAdmissionRule, frozen)]
pub struct PyConsistencyRule;

#[pymethods]
impl PyConsistencyRule {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<PyClassInitializer<Self>> {
        let config = configured(ConsistencyConfig::default(), kwargs, "ConsistencyRule", &[])?;
        let rule = ConsistencyRule::new(config).map_err(core_err)?;
        Ok(PyClassInitializer::from(PyAdmissionRule {
            rule: AnyRule::Paper(rule),
        })
        .add_subclass(PyConsistencyRule))
    }
}

/// The consensus rule (each step against a robust consensus of the memory steps nearest in
/// context): the project's default.
///
/// The default is the measured-safe noise-aware mode (`noise_kappa` 2, `noise_gate` 120,
/// `noise_demo_var` 0). Keyword arguments (the core's flat `FlatConsensus` names; unnamed ones keep
/// the default): retrieval `k_segments`, `tau_sim`, `k_steps`, `radius` (context units),
/// `min_support`, `min_agree`, `ridge`, `exempt_dims` (a list of action dimensions left to the
/// label, e.g. `[3]` for a gripper command); the noise-aware test (`noise_kappa` > 0):
/// `noise_min_weight`, `noise_demo_var`, `noise_gate`, `tau_floor`; with `noise_kappa=0` the fixed
/// test `tau_a` (action units), `chunk_frac`, `chunk_support`, or without `tau_a` the noise-scaled
/// test `z`, `tau_floor`, `chunk_frac`, `chunk_support`. A keyword of a test that is not active is
/// a `ValueError` naming it. `ConsensusRule.preset(name)` gives a measured configuration.
#[pyclass(module = "consistency_il", name = "ConsensusRule", extends = PyAdmissionRule, frozen)]
pub struct PyConsensusRule;

#[pymethods]
impl PyConsensusRule {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<PyClassInitializer<Self>> {
        let flat = configured(
            FlatConsensus::from(&ConsensusConfig::default()),
            kwargs,
            "ConsensusRule",
            &["exempt_dims"],
        )?;
        let mut keys = Vec::new();
        for key in kwargs.into_iter().flat_map(|d| d.keys()) {
            keys.push(key.extract::<String>()?);
        }
        flat.check_keys(keys.iter().map(String::as_str))
            .map_err(core_err)?;
        let rule = ConsensusRule::from_flat(flat).map_err(core_err)?;
        Ok(PyClassInitializer::from(PyAdmissionRule {
            rule: AnyRule::Consensus(rule),
        })
        .add_subclass(PyConsensusRule))
    }

    /// A measured configuration (the core's `ConsensusConfig::preset`):
    ///
    /// - `"safe"`, the default (`ConsensusRule()`): noise-aware shrinkage, κ 2, block gate 120, no
    ///   demo variance. Measured in the harness's learning loop (Panda and the lander, seeds
    ///   1000-1004 to choose, 0-9 to evaluate): it alters about 0.5% of clean labels, and under
    ///   Gaussian noise on every label it leaves them about as noisy as they came (admitted/raw
    ///   about 1.00): no harm.
    /// - `"panda"` and `"lander"`: `"safe"` with the demo label variance the pair estimate gives
    ///   on those environments' noisy demos (0.09, 0.06): the harness's defaults there.
    /// - `"gross-errors-recorded"`: recorded labels with occasional gross errors: a fixed τ_a of
    ///   0.75 and radius 4, for transition-aware contexts (`TransitionContexts`). On Panda (σ 1.0
    ///   on 25% of the labels, seeds 0-9) it made labels much cleaner (admitted/raw 0.41), but its
    ///   success gain did not hold on a second seed block (+5.6 points, interval [-2.2, +13.6]):
    ///   calibrate it on your task (`calibrate`).
    /// - `"noise-scaled"`: v0.1's default (the noise-scaled z test), kept for comparison; measured
    ///   to make labels worse under Gaussian noise on every label.
    #[staticmethod]
    fn preset(py: Python<'_>, name: &str) -> PyResult<Py<PyConsensusRule>> {
        let preset = match name {
            "safe" => Preset::Safe,
            "panda" => Preset::Panda,
            "lander" => Preset::Lander,
            "gross-errors-recorded" => Preset::GrossErrorsRecorded,
            "noise-scaled" => Preset::NoiseScaled,
            other => {
                return Err(input_err(format!(
                    "unknown preset {other:?} (expected safe, panda, lander, gross-errors-recorded or noise-scaled)"
                )))
            }
        };
        let rule = ConsensusRule::new(ConsensusConfig::preset(preset)).map_err(core_err)?;
        consensus_rule(py, rule)
    }
}

/// The flat keyword arguments of `ConsensusRule` that `config`'s test reads (the others left out,
/// so `ConsensusRule(**keys)` rebuilds it).
pub(crate) fn consensus_keys(config: &ConsensusConfig) -> serde_json::Value {
    let flat = FlatConsensus::from(config);
    let mut v = serde_json::to_value(flat).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        for k in flat.unused() {
            o.remove(*k);
        }
    }
    v
}

/// A core consensus rule as a Python `ConsensusRule`.
pub(crate) fn consensus_rule(py: Python<'_>, rule: ConsensusRule) -> PyResult<Py<PyConsensusRule>> {
    Py::new(
        py,
        PyClassInitializer::from(PyAdmissionRule {
            rule: AnyRule::Consensus(rule),
        })
        .add_subclass(PyConsensusRule),
    )
}

/// The similarity-only ablation: discard below `tau_sim`, keep otherwise.
#[pyclass(module = "consistency_il", name = "SimilarityGate", extends = PyAdmissionRule, frozen)]
pub struct PySimilarityGate;

#[pymethods]
impl PySimilarityGate {
    #[new]
    fn new(tau_sim: f32) -> PyResult<PyClassInitializer<Self>> {
        let rule = SimilarityGate::new(tau_sim).map_err(core_err)?;
        Ok(PyClassInitializer::from(PyAdmissionRule {
            rule: AnyRule::Similarity(rule),
        })
        .add_subclass(PySimilarityGate))
    }
}

/// Admits everything unchanged (ThriftyDAgger's behaviour; the baseline).
#[pyclass(module = "consistency_il", name = "AdmitAll", extends = PyAdmissionRule, frozen)]
pub struct PyAdmitAll;

#[pymethods]
impl PyAdmitAll {
    #[new]
    fn new() -> PyClassInitializer<Self> {
        PyClassInitializer::from(PyAdmissionRule {
            rule: AnyRule::AdmitAll(AdmitAll),
        })
        .add_subclass(PyAdmitAll)
    }
}

/// One of the core's encoders.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum AnyEncoder {
    Context(ContextEncoder),
    MeanPool(MeanPoolEncoder),
}

impl SegmentEncoder for AnyEncoder {
    fn dim(&self) -> usize {
        match self {
            AnyEncoder::Context(e) => e.dim(),
            AnyEncoder::MeanPool(e) => e.dim(),
        }
    }
    fn encode(&self, segment: &Segment) -> consistency_core::Result<Vec<f32>> {
        match self {
            AnyEncoder::Context(e) => e.encode(segment),
            AnyEncoder::MeanPool(e) => e.encode(segment),
        }
    }
    fn describe(&self) -> Option<String> {
        match self {
            AnyEncoder::Context(e) => e.describe(),
            AnyEncoder::MeanPool(e) => e.describe(),
        }
    }
}

/// A core encoder as its Python class.
pub(crate) fn py_encoder(py: Python<'_>, encoder: AnyEncoder) -> PyResult<Py<PyAny>> {
    let base = PyClassInitializer::from(PySegmentEncoder {
        encoder: encoder.clone(),
    });
    Ok(match encoder {
        AnyEncoder::Context(_) => Py::new(py, base.add_subclass(PyContextEncoder))?.into_any(),
        AnyEncoder::MeanPool(_) => Py::new(py, base.add_subclass(PyMeanPoolEncoder))?.into_any(),
    })
}

/// An encoder from its JSON (what `__reduce__` writes).
#[pyfunction]
pub fn _encoder_from_json(py: Python<'_>, text: &str) -> PyResult<Py<PyAny>> {
    let encoder: AnyEncoder =
        serde_json::from_str(text).map_err(|e| input_err(format!("encoder: {e}")))?;
    py_encoder(py, encoder)
}

/// The base class of the encoders: segments → embeddings compared by cosine similarity.
#[pyclass(module = "consistency_il", name = "SegmentEncoder", subclass, frozen)]
pub struct PySegmentEncoder {
    pub(crate) encoder: AnyEncoder,
}

#[pymethods]
impl PySegmentEncoder {
    /// Embedding dimension D.
    #[getter]
    fn dim(&self) -> usize {
        self.encoder.dim()
    }

    /// The embedding (D) of one segment.
    #[pyo3(signature = (states, actions, rewards=None, contexts=None))]
    fn encode<'py>(
        &self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
        actions: &Bound<'py, PyAny>,
        rewards: Option<&Bound<'py, PyAny>>,
        contexts: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let seg = Steps::read(states, actions, rewards, contexts)?.segment(Origin::default())?;
        let z = self.encoder.encode(&seg).map_err(core_err)?;
        Ok(PyArray1::from_vec(py, z))
    }

    fn __repr__(&self) -> String {
        match &self.encoder {
            AnyEncoder::Context(e) => format!(
                "ContextEncoder(context_dim={}, length_scale={})",
                e.context_dim(),
                e.length_scale()
            ),
            AnyEncoder::MeanPool(e) => format!("MeanPoolEncoder(dim={})", e.dim()),
        }
    }

    /// Pickling and `copy.deepcopy`.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let json = serde_json::to_string(&self.encoder).map_err(|e| input_err(e.to_string()))?;
        Ok((
            py.import("consistency_il._core")?
                .getattr("_encoder_from_json")?,
            (json,),
        ))
    }
}

/// Embeds a segment's context only (its mean context row lifted onto the unit sphere; D = C + 1),
/// never its actions: the consensus rule's encoder. `length_scale` ≈ √C for standardised contexts.
#[pyclass(module = "consistency_il", name = "ContextEncoder", extends = PySegmentEncoder, frozen)]
pub struct PyContextEncoder;

#[pymethods]
impl PyContextEncoder {
    #[new]
    fn new(context_dim: usize, length_scale: f32) -> PyResult<PyClassInitializer<Self>> {
        let e = ContextEncoder::new(context_dim, length_scale).map_err(core_err)?;
        Ok(PyClassInitializer::from(PySegmentEncoder {
            encoder: AnyEncoder::Context(e),
        })
        .add_subclass(PyContextEncoder))
    }
}

/// Mean state and (weighted) mean action, concatenated, plus an optional constant `bias`
/// component (D = S + A, + 1 with a bias). `action_weight=0` embeds the states only.
#[pyclass(module = "consistency_il", name = "MeanPoolEncoder", extends = PySegmentEncoder, frozen)]
pub struct PyMeanPoolEncoder;

#[pymethods]
impl PyMeanPoolEncoder {
    #[new]
    #[pyo3(signature = (state_dim, action_dim, action_weight=1.0, bias=0.0))]
    fn new(
        state_dim: usize,
        action_dim: usize,
        action_weight: f32,
        bias: f32,
    ) -> PyResult<PyClassInitializer<Self>> {
        if state_dim == 0 || action_dim == 0 {
            return Err(core_err(consistency_core::Error::ZeroDim {
                what: if state_dim == 0 {
                    "state_dim"
                } else {
                    "action_dim"
                },
            }));
        }
        let e = MeanPoolEncoder::new(state_dim, action_dim)
            .with_action_weight(action_weight)
            .and_then(|e| e.with_bias(bias))
            .map_err(core_err)?;
        Ok(PyClassInitializer::from(PySegmentEncoder {
            encoder: AnyEncoder::MeanPool(e),
        })
        .add_subclass(PyMeanPoolEncoder))
    }
}

/// Per-dimension standardisation `(x - mean) / scale` of context features.
#[pyclass(module = "consistency_il", name = "Standardizer", frozen)]
pub struct PyStandardizer {
    inner: Standardizer,
}

#[pymethods]
impl PyStandardizer {
    /// A standardizer with the given per-dimension `mean` and `scale` (> 0).
    #[new]
    fn new(mean: &Bound<'_, PyAny>, scale: &Bound<'_, PyAny>) -> PyResult<Self> {
        let inner =
            Standardizer::new(vector(mean, "mean")?, vector(scale, "scale")?).map_err(core_err)?;
        Ok(PyStandardizer { inner })
    }

    /// Fits mean and standard deviation of each column of `rows` (n × C); constant columns get
    /// scale 1.
    #[staticmethod]
    fn fit(rows: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (v, _, dim) = read_rows(rows, "rows")?;
        let inner = Standardizer::fit(&v, dim).map_err(core_err)?;
        Ok(PyStandardizer { inner })
    }

    /// `rows` (n × C) standardised.
    fn apply<'py>(
        &self,
        py: Python<'py>,
        rows: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (v, _, dim) = read_rows(rows, "rows")?;
        if dim != self.inner.dim() {
            return Err(core_err(consistency_core::Error::DimensionMismatch {
                what: "context row",
                expected: self.inner.dim(),
                got: dim,
            }));
        }
        let mut out = Vec::with_capacity(v.len());
        self.inner.apply_into(&v, &mut out).map_err(core_err)?;
        to_rows(py, &out, self.inner.dim())
    }

    /// Per-dimension means (C).
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.inner.mean())
    }

    /// Per-dimension scales (C).
    #[getter]
    fn scale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.inner.scale())
    }

    /// Dimension C.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn __repr__(&self) -> String {
        format!("Standardizer(dim={})", self.inner.dim())
    }

    /// Pickling and `copy.deepcopy`: `Standardizer(mean, scale)`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py, (Vec<f32>, Vec<f32>)>> {
        let s = slf.get();
        Ok((
            slf.get_type().into_any(),
            (s.inner.mean().to_vec(), s.inner.scale().to_vec()),
        ))
    }
}
