//! numpy ↔ core conversions: array-likes in (cast to float32, any layout), numpy arrays out.

use crate::{core_err, input_err};
use consistency_core::{Episode, Origin, Segment, Source};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLikeDyn, PyArrayMethods};
use pyo3::prelude::*;

/// An array-like as flat row-major values and its shape, checked to have `ndim` dimensions.
pub(crate) fn array(
    obj: &Bound<'_, PyAny>,
    what: &str,
    ndim: usize,
) -> PyResult<(Vec<f32>, Vec<usize>)> {
    let arr = obj
        .extract::<PyArrayLikeDyn<'_, f32, AllowTypeChange>>()
        .map_err(|e| input_err(format!("{what} is not an array of numbers: {e}")))?;
    let view = arr.as_array();
    if view.ndim() != ndim {
        let shape = match ndim {
            1 => "(steps,)",
            _ => "(steps, dim)",
        };
        return Err(input_err(format!(
            "{what} must be a {ndim}-D array {shape}, got shape {:?}",
            view.shape()
        )));
    }
    Ok((view.iter().copied().collect(), view.shape().to_vec()))
}

/// An array-like of any shape as flat row-major float32 values.
pub(crate) fn flat(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f32>> {
    let arr = obj
        .extract::<PyArrayLikeDyn<'_, f32, AllowTypeChange>>()
        .map_err(|e| input_err(format!("{what} is not an array of numbers: {e}")))?;
    Ok(arr.as_array().iter().copied().collect())
}

/// A 2-D array-like as (flat values, rows, columns).
pub(crate) fn rows(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<f32>, usize, usize)> {
    let (v, shape) = array(obj, what, 2)?;
    Ok((v, shape[0], shape[1]))
}

/// A 1-D array-like of float32.
pub(crate) fn vector(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f32>> {
    Ok(array(obj, what, 1)?.0)
}

/// A 1-D array-like of booleans: a bool array, or integers that are all 0 or 1. Floats are
/// refused (a `TypeError`): 0.7 has no meaning as "expert in control", and casting it to True
/// would hide the mistake.
pub(crate) fn flags(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<bool>> {
    let np = obj.py().import("numpy")?;
    let asarray = np.call_method1("asarray", (obj,))?;
    let dtype = asarray.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let empty = asarray.getattr("size")?.extract::<usize>()? == 0;
    match kind.as_str() {
        _ if empty => {}
        "b" => {}
        "i" | "u" => {
            let binary: bool = np
                .call_method1("isin", (&asarray, (0, 1)))?
                .call_method0("all")?
                .extract()?;
            if !binary {
                return Err(input_err(format!(
                    "{what} must be booleans; integer flags must be 0 or 1"
                )));
            }
        }
        _ => {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "{what} must be booleans (or integers 0/1), got dtype {}: convert with `flags > 0.5` or `flags.astype(bool)` if that is what you mean",
                dtype.str()?
            )))
        }
    }
    let arr = obj
        .extract::<PyArrayLikeDyn<'_, bool, AllowTypeChange>>()
        .map_err(|e| input_err(format!("{what} is not an array of booleans: {e}")))?;
    let view = arr.as_array();
    if view.ndim() != 1 {
        return Err(input_err(format!(
            "{what} must be a 1-D array (steps,), got shape {:?}",
            view.shape()
        )));
    }
    Ok(view.iter().copied().collect())
}

/// Flat row-major values as a (rows × dim) float32 array (dim 0 is treated as 1).
pub(crate) fn to_rows<'py>(
    py: Python<'py>,
    values: &[f32],
    dim: usize,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let dim = dim.max(1);
    PyArray1::from_slice(py, values).reshape([values.len() / dim, dim])
}

/// The per-step inputs shared by segments and episodes, read from Python.
pub(crate) struct Steps {
    pub states: Vec<f32>,
    pub state_dim: usize,
    pub actions: Vec<f32>,
    pub action_dim: usize,
    pub rewards: Vec<f32>,
    pub contexts: Option<(Vec<f32>, usize)>,
}

impl Steps {
    /// `states` (T × S, or T + 1 rows as a Gymnasium rollout records them: the observation after
    /// the last step is dropped), `actions` (T × A, or (T,) for a 1-D action space), optional
    /// `rewards` (T, zeros by default) and optional `contexts` (T × C, or T + 1 rows likewise).
    /// The number of steps T is the actions'; every error names the argument, its shape and the
    /// shape expected.
    pub(crate) fn read(
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Steps> {
        let (actions, steps, action_dim) = action_rows(actions)?;
        let (states, state_rows, state_dim) = rows(states, "states")?;
        let states = per_step(states, state_rows, state_dim, steps, "states")?;
        let rewards = match rewards {
            Some(r) if !r.is_none() => {
                let v = vector(r, "rewards")?;
                if v.len() != steps {
                    return Err(input_err(format!(
                        "rewards has {} values, expected {steps} (one per step; actions has {steps} rows)",
                        v.len()
                    )));
                }
                v
            }
            _ => vec![0.0; steps],
        };
        let contexts = match contexts {
            Some(c) if !c.is_none() => {
                let (v, n, dim) = rows(c, "contexts")?;
                Some((per_step(v, n, dim, steps, "contexts")?, dim))
            }
            _ => None,
        };
        Ok(Steps {
            states,
            state_dim,
            actions,
            action_dim,
            rewards,
            contexts,
        })
    }

    /// A checked segment.
    pub(crate) fn segment(self, origin: Origin) -> PyResult<Segment> {
        let seg = Segment::new(
            self.states,
            self.state_dim,
            self.actions,
            self.action_dim,
            self.rewards,
            origin,
        )
        .map_err(core_err)?;
        match self.contexts {
            Some((c, dim)) => seg.with_contexts(c, dim).map_err(core_err),
            None => Ok(seg),
        }
    }

    /// A checked episode with per-step expert flags.
    pub(crate) fn episode(self, id: u64, expert: Vec<bool>) -> PyResult<Episode> {
        let ep = Episode::new(
            id,
            self.states,
            self.state_dim,
            self.actions,
            self.action_dim,
            self.rewards,
            expert,
        )
        .map_err(core_err)?;
        match self.contexts {
            Some((c, dim)) => ep.with_contexts(c, dim).map_err(core_err),
            None => Ok(ep),
        }
    }
}

/// Actions as (flat values, steps, dim): 2-D (T × A), or 1-D (T,) for a 1-D action space.
pub(crate) fn action_rows(obj: &Bound<'_, PyAny>) -> PyResult<(Vec<f32>, usize, usize)> {
    let arr = obj
        .extract::<PyArrayLikeDyn<'_, f32, AllowTypeChange>>()
        .map_err(|e| input_err(format!("actions is not an array of numbers: {e}")))?;
    let view = arr.as_array();
    let shape = view.shape().to_vec();
    let values: Vec<f32> = view.iter().copied().collect();
    match shape[..] {
        [n] => Ok((values, n, 1)),
        [n, d] => Ok((values, n, d)),
        _ => Err(input_err(format!(
            "actions must be a 2-D array (steps, dim) or, for a 1-D action space, (steps,); got shape {shape:?}"
        ))),
    }
}

/// Per-step rows of `what`: `n` rows of `dim` values for `steps` steps, or `steps + 1` rows (a
/// Gymnasium rollout's observations, with the one after the last step), the last then dropped.
fn per_step(mut v: Vec<f32>, n: usize, dim: usize, steps: usize, what: &str) -> PyResult<Vec<f32>> {
    if n == steps + 1 {
        v.truncate(steps * dim);
        return Ok(v);
    }
    if n != steps {
        return Err(input_err(format!(
            "{what} has {n} rows, expected {steps} (one per step, as actions has) or {} (with the \
             observation after the last step)",
            steps + 1
        )));
    }
    Ok(v)
}

/// A segment's source from its name (`"bootstrap"` or `"online"`).
pub(crate) fn source(name: &str) -> PyResult<Source> {
    match name {
        "bootstrap" => Ok(Source::Bootstrap),
        "online" => Ok(Source::Online),
        other => Err(input_err(format!(
            "source must be \"bootstrap\" or \"online\", got {other:?}"
        ))),
    }
}

/// The serde name of a unit enum value of the core (`keep`, `novel_context`, `requery_dropped`...).
pub(crate) fn name<T: serde::Serialize>(value: &T) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(e) => format!("<{e}>"),
    }
}

/// A serialisable core value as a Python object (through JSON: dicts, lists, floats, ints).
pub(crate) fn to_python<'py, T: serde::Serialize>(
    py: Python<'py>,
    value: &T,
) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| input_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}
