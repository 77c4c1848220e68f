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

/// A 1-D array-like of booleans.
pub(crate) fn flags(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<bool>> {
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
    /// `states` (T × S), `actions` (T × A), optional `rewards` (T, zeros by default) and optional
    /// `contexts` (T × C).
    pub(crate) fn read(
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Steps> {
        let (states, steps, state_dim) = rows(states, "states")?;
        let (actions, action_rows, action_dim) = rows(actions, "actions")?;
        if action_rows != steps {
            return Err(input_err(format!(
                "actions has {action_rows} rows, states has {steps}"
            )));
        }
        let rewards = match rewards {
            Some(r) if !r.is_none() => vector(r, "rewards")?,
            _ => vec![0.0; steps],
        };
        let contexts = match contexts {
            Some(c) if !c.is_none() => {
                let (v, _, dim) = rows(c, "contexts")?;
                Some((v, dim))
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
