//! Calibration of the consensus rule on the caller's own task (the core's `calibrate` module).

use crate::convert::{flags, to_python, Steps};
use crate::rules::{
    consensus_keys, consensus_rule, AnyEncoder, PyAdmissionRule, PyConsensusRule, PySegmentEncoder,
};
use crate::{core_err, input_err};
use consistency_core::calibrate::{
    calibrate as core_calibrate, ActionBounds, Calibration, CalibrationConfig, CalibrationGrid,
    InjectedNoise, TrustedSource,
};
use consistency_core::consensus::Test;
use consistency_core::{AnyRule, ConsensusRule, ContextEncoder, Episode};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

/// One calibration episode from Python: a dict with `states`, `actions` and optional `contexts`,
/// `expert`, `rewards`, or a tuple `(states, actions)` / `(states, actions, contexts)`.
fn read_episode<'py>(item: &Bound<'py, PyAny>, index: usize) -> PyResult<Episode> {
    let py = item.py();
    let get = |d: &Bound<'py, PyDict>, key: &str| -> PyResult<Option<Bound<'py, PyAny>>> {
        Ok(d.get_item(key)?.filter(|v| !v.is_none()))
    };
    let (states, actions, contexts, expert, rewards) = if let Ok(d) = item.cast::<PyDict>() {
        for key in d.keys() {
            let key: String = key.extract()?;
            if !["states", "actions", "contexts", "expert", "rewards"].contains(&key.as_str()) {
                return Err(PyTypeError::new_err(format!(
                    "episodes[{index}]: unknown key {key:?} (states, actions, contexts, expert, rewards)"
                )));
            }
        }
        let need = |key: &str| {
            get(d, key)?
                .ok_or_else(|| PyTypeError::new_err(format!("episodes[{index}] has no {key:?}")))
        };
        (
            need("states")?,
            need("actions")?,
            get(d, "contexts")?,
            get(d, "expert")?,
            get(d, "rewards")?,
        )
    } else if let Ok(t) = item.cast::<PyTuple>() {
        match t.len() {
            2 | 3 => (
                t.get_item(0)?,
                t.get_item(1)?,
                if t.len() == 3 { Some(t.get_item(2)?) } else { None },
                None,
                None,
            ),
            n => {
                return Err(PyTypeError::new_err(format!(
                    "episodes[{index}] is a tuple of {n} items, expected (states, actions) or (states, actions, contexts)"
                )))
            }
        }
    } else {
        return Err(PyTypeError::new_err(format!(
            "episodes[{index}] must be a dict (states, actions, contexts, expert, rewards) or a tuple (states, actions[, contexts]), got {}",
            item.get_type().name()?
        )));
    };
    let steps = Steps::read(&states, &actions, rewards.as_ref(), contexts.as_ref())
        .map_err(|e| input_err(format!("episodes[{index}]: {}", e.value(py))))?;
    let t = steps.rewards.len();
    let expert = match expert {
        Some(e) => flags(&e, "expert")?,
        None => vec![true; t],
    };
    steps.episode(index as u64, expert)
}

fn noise(name: &str, sigma: Option<f32>, fraction: Option<f32>) -> PyResult<InjectedNoise> {
    match (name, fraction) {
        ("gaussian", None) => Ok(InjectedNoise::Gaussian {
            sigma: sigma.unwrap_or(0.3),
        }),
        ("gaussian", Some(_)) => Err(input_err(
            "fraction is a setting of noise=\"gross\" (gaussian noise hits every label)",
        )),
        ("gross", f) => Ok(InjectedNoise::Gross {
            sigma: sigma.unwrap_or(1.0),
            fraction: f.unwrap_or(0.1),
        }),
        (other, _) => Err(input_err(format!(
            "noise must be \"gaussian\" or \"gross\", got {other:?}"
        ))),
    }
}

fn grid(spec: Option<&Bound<'_, PyDict>>) -> PyResult<CalibrationGrid> {
    let mut g = CalibrationGrid::default();
    for (key, value) in spec.into_iter().flatten() {
        let key: String = key.extract()?;
        let values: Vec<f32> = value.extract().map_err(|_| {
            PyTypeError::new_err(format!("grid[{key:?}] must be a list of numbers"))
        })?;
        match key.as_str() {
            "radii" => g.radii = values,
            "kappas" => g.kappas = values,
            "gates" => g.gates = values,
            "tau_as" => g.tau_as = values,
            "zs" => g.zs = values,
            other => {
                return Err(PyTypeError::new_err(format!(
                    "grid has no list {other:?} (radii, kappas, gates, tau_as, zs)"
                )))
            }
        }
    }
    Ok(g)
}

/// Calibrates the consensus rule on trusted episodes of your own task (the core's
/// `consistency_core::calibrate`).
///
/// `episodes`: a list of dicts (`states`, `actions`, optional `contexts`, `expert`, `rewards`) or
/// tuples `(states, actions[, contexts])` whose labels are right (a scripted or known-good
/// expert; with `source="demos"` your demos). `action_low`/`action_high` bound each action
/// dimension: every action unit of the calibration is the action scaled to [-1, 1] by them
/// (`scale_actions`), including `sigma`, the reported errors and the returned rule's `tau_a`,
/// `tau_floor` and `noise_demo_var`, so filter scaled actions with the rule it returns.
///
/// The first `memory_share` of the episodes seed the memory with their clean labels (with
/// `noisy_memory=True`, with the same noise: demos of a noisy expert); the others
/// get the noise (`noise="gaussian"`: σ `sigma` (0.3) on every label; `"gross"`: σ `sigma` (1.0)
/// on a `fraction` (0.1) of them; seeded by `seed`) and are filtered with each setting of the
/// grid (`grid`: lists `radii`, `kappas`, `gates`, `tau_as`, `zs` replacing the defaults). The
/// choice: the lowest admitted label error among the settings that alter at most
/// `max_clean_altered` of the clean labels. `encoder` defaults to `ContextEncoder(C, sqrt(C))`
/// of the contexts (or states).
#[pyfunction]
#[pyo3(signature = (episodes, action_low, action_high, *, noise="gaussian", sigma=None, fraction=None, seed=1000, segment_len=8, memory_share=0.5, max_clean_altered=0.01, encoder=None, base=None, grid=None, source="labels", noisy_memory=false))]
#[allow(clippy::too_many_arguments)]
pub fn calibrate(
    py: Python<'_>,
    episodes: &Bound<'_, PyAny>,
    action_low: Vec<f32>,
    action_high: Vec<f32>,
    noise: &str,
    sigma: Option<f32>,
    fraction: Option<f32>,
    seed: u64,
    segment_len: usize,
    memory_share: f32,
    max_clean_altered: f64,
    encoder: Option<PyRef<'_, PySegmentEncoder>>,
    base: Option<PyRef<'_, PyAdmissionRule>>,
    grid: Option<&Bound<'_, PyDict>>,
    source: &str,
    noisy_memory: bool,
) -> PyResult<PyCalibration> {
    let list = episodes.cast::<PyList>().map_err(|_| {
        PyTypeError::new_err("episodes must be a list of dicts or tuples (one per episode)")
    })?;
    let episodes = list
        .iter()
        .enumerate()
        .map(|(i, item)| read_episode(&item, i))
        .collect::<PyResult<Vec<_>>>()?;
    let bounds = ActionBounds::new(action_low, action_high).map_err(core_err)?;
    let base = match base.map(|b| b.rule) {
        None => consistency_core::ConsensusConfig::default(),
        Some(AnyRule::Consensus(r)) => *r.config(),
        Some(other) => {
            return Err(PyTypeError::new_err(format!(
                "base must be a ConsensusRule, got the {} rule",
                other.name()
            )))
        }
    };
    let config = CalibrationConfig {
        noise: self::noise(noise, sigma, fraction)?,
        seed,
        segment_len,
        memory_share,
        max_clean_altered,
        base,
        grid: self::grid(grid)?,
        source: match source {
            "labels" => TrustedSource::Labels,
            "demos" => TrustedSource::Demos,
            other => {
                return Err(input_err(format!(
                    "source must be \"labels\" or \"demos\", got {other:?}"
                )))
            }
        },
        noisy_memory,
    };
    let encoder = match encoder {
        Some(e) => e.encoder.clone(),
        None => {
            let c = episodes.first().map_or(1, Episode::context_dim);
            AnyEncoder::Context(ContextEncoder::new(c, (c as f32).sqrt()).map_err(core_err)?)
        }
    };
    let report = py
        .detach(|| core_calibrate(&episodes, &bounds, &encoder, &config))
        .map_err(core_err)?;
    Ok(PyCalibration { inner: report })
}

/// The report of `calibrate`: one row per setting (`table`), the chosen one (`chosen`, `rule`),
/// and what the injected noise did (`raw_error`, `ceiling`, `labels`, `corrupted`). Errors are in
/// scaled action units (actions scaled to [-1, 1] by the bounds).
#[pyclass(module = "consistency_il", name = "Calibration", frozen)]
pub struct PyCalibration {
    inner: Calibration,
}

/// A row's setting in a few flat columns: test mode, radius and the mode's swept thresholds.
fn setting(config: &consistency_core::ConsensusConfig) -> serde_json::Value {
    let mut row = serde_json::json!({
        "mode": config.mode(),
        "radius": config.retrieval.radius,
    });
    let extra = match config.test {
        Test::NoiseAware(t) => {
            serde_json::json!({"kappa": t.kappa, "gate": t.gate, "demo_var": t.demo_var})
        }
        Test::Fixed(t) => serde_json::json!({"tau_a": t.tau_a}),
        Test::NoiseScaled(t) => serde_json::json!({"z": t.z}),
        _ => serde_json::json!({}),
    };
    if let (Some(r), Some(e)) = (row.as_object_mut(), extra.as_object()) {
        r.extend(e.clone());
    }
    row
}

#[pymethods]
impl PyCalibration {
    /// One dict per setting, in the grid's order (row 0: the base config): `mode`, `radius` and
    /// the mode's thresholds, `precision`, `recall`, `clean_altered`, `admitted_error`,
    /// `admitted_over_raw`, `altered`, `admitted`, and `config` (the flat keyword arguments of
    /// `ConsensusRule`). None where a rate has no denominator.
    #[getter]
    fn table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<serde_json::Value> = self
            .inner
            .rows
            .iter()
            .map(|r| {
                let mut row = setting(&r.config);
                let rest = serde_json::json!({
                    "precision": r.precision,
                    "recall": r.recall,
                    "clean_altered": r.clean_altered,
                    "admitted_error": r.admitted_error,
                    "admitted_over_raw": r.admitted_over_raw,
                    "altered": r.altered,
                    "admitted": r.admitted,
                    "config": consensus_keys(&r.config),
                });
                if let (Some(o), Some(e)) = (row.as_object_mut(), rest.as_object()) {
                    o.extend(e.clone());
                }
                row
            })
            .collect();
        to_python(py, &rows)
    }

    /// Index of the chosen row in `table`.
    #[getter]
    fn chosen(&self) -> usize {
        self.inner.chosen
    }

    /// Whether the chosen row alters at most `max_clean_altered` of the clean labels (False:
    /// no row did, and the one altering the fewest was taken).
    #[getter]
    fn within_limit(&self) -> bool {
        self.inner.within_limit
    }

    /// The chosen setting as a `ConsensusRule` (for actions scaled to [-1, 1] by the bounds).
    #[getter]
    fn rule(&self, py: Python<'_>) -> PyResult<Py<PyConsensusRule>> {
        consensus_rule(
            py,
            ConsensusRule::new(self.inner.config()).map_err(core_err)?,
        )
    }

    /// Mean label error ‖raw − clean‖ over every label of the filtered episodes.
    #[getter]
    fn raw_error(&self) -> f64 {
        self.inner.raw_error
    }

    /// The label ceiling: the error left when exactly the corrupted labels are restored.
    #[getter]
    fn ceiling(&self) -> f64 {
        self.inner.ceiling
    }

    /// Labels (expert steps) of the filtered episodes.
    #[getter]
    fn labels(&self) -> u64 {
        self.inner.labels
    }

    /// Labels the noise moved by more than 0.1·√A.
    #[getter]
    fn corrupted(&self) -> u64 {
        self.inner.corrupted
    }

    /// The label variance estimated on the memory part (squared scaled units), or None.
    #[getter]
    fn demo_var(&self) -> Option<f32> {
        self.inner.demo_var
    }

    /// The core's serde form of the whole report.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner)
    }

    fn __repr__(&self) -> String {
        let row = self.inner.chosen_row();
        let f = |v: Option<f64>| v.map_or("None".into(), |x| format!("{x:.3}"));
        format!(
            "Calibration(settings={}, chosen={} {}, precision={}, recall={}, admitted/raw={}, clean_altered={}, raw_error={:.4}, ceiling={:.4})",
            self.inner.rows.len(),
            self.inner.chosen,
            setting(&row.config),
            f(row.precision),
            f(row.recall),
            f(row.admitted_over_raw),
            f(row.clean_altered),
            self.inner.raw_error,
            self.inner.ceiling
        )
    }
}
