//! The protocol's wire types: requests as they are read, and the shapes of the responses.

use consistency_core::Decision;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::PathBuf;

/// The per-step fields shared by the requests that carry steps (`insert`, `decide`, `seed_demo`,
/// `filter_episode`): rows of states and actions, optional rewards (zeros) and context rows.
pub(crate) struct Rows {
    pub(crate) states: Vec<Vec<f32>>,
    pub(crate) actions: Vec<Vec<f32>>,
    pub(crate) rewards: Option<Vec<f32>>,
    pub(crate) contexts: Option<Vec<Vec<f32>>>,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum Request {
    Insert {
        states: Vec<Vec<f32>>,
        actions: Vec<Vec<f32>>,
        #[serde(default)]
        rewards: Option<Vec<f32>>,
        #[serde(default)]
        contexts: Option<Vec<Vec<f32>>>,
        #[serde(default)]
        embedding: Option<Vec<f32>>,
    },
    Decide {
        states: Vec<Vec<f32>>,
        actions: Vec<Vec<f32>>,
        #[serde(default)]
        rewards: Option<Vec<f32>>,
        #[serde(default)]
        contexts: Option<Vec<Vec<f32>>>,
        #[serde(default)]
        embedding: Option<Vec<f32>>,
        #[serde(default)]
        admit: bool,
    },
    SeedDemo {
        states: Vec<Vec<f32>>,
        actions: Vec<Vec<f32>>,
        #[serde(default)]
        rewards: Option<Vec<f32>>,
        #[serde(default)]
        contexts: Option<Vec<Vec<f32>>>,
    },
    FilterEpisode {
        states: Vec<Vec<f32>>,
        actions: Vec<Vec<f32>>,
        expert: Vec<bool>,
        #[serde(default)]
        rewards: Option<Vec<f32>>,
        #[serde(default)]
        contexts: Option<Vec<Vec<f32>>>,
    },
    Save {
        path: PathBuf,
    },
    Load {
        path: PathBuf,
    },
    Stats {},
}

/// The protocol's version: answered by `stats`, and checked when a request carries `"version"`.
/// Version 2 nests every action buffer in rows (`proposal`, `replacement`, `evidence.consensus`
/// like `actions`) and adds `seed_demo`, `filter_episode`, `save` and `load`.
pub const PROTOCOL_VERSION: u32 = 2;

/// Flattens rows, checking that they all have the length of the first.
pub(crate) fn flatten(what: &str, rows: &[Vec<f32>]) -> Result<(Vec<f32>, usize), String> {
    use crate::limits::{MAX_STEPS, MAX_WIDTH};
    if rows.len() > MAX_STEPS {
        return Err(format!(
            "{what} has {} rows, more than a request may carry ({MAX_STEPS})",
            rows.len()
        ));
    }
    let dim = rows.first().map_or(0, Vec::len);
    if dim > MAX_WIDTH {
        return Err(format!(
            "{what} rows have {dim} values, more than the service takes ({MAX_WIDTH})"
        ));
    }
    if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != dim) {
        return Err(format!(
            "{what} row {row} has {} values, expected {dim}",
            r.len()
        ));
    }
    Ok((rows.concat(), dim))
}

/// A flat buffer as rows of `dim` values (the protocol's one action shape).
pub(crate) fn nested(flat: &[f32], dim: usize) -> Vec<Vec<f32>> {
    flat.chunks(dim.max(1)).map(<[f32]>::to_vec).collect()
}

/// A decision in the protocol's form: the core's serde form with every action buffer
/// (`replacement`, `proposal`, `evidence.consensus`) nested in rows.
pub(crate) fn decision_json(decision: &Decision, action_dim: usize) -> Result<Value, String> {
    fn nest(obj: &mut Value, key: &str, dim: usize) {
        if let Some(Value::Array(flat)) = obj.get_mut(key) {
            let rows: Vec<Value> = flat
                .chunks(dim.max(1))
                .map(|c| Value::Array(c.to_vec()))
                .collect();
            *flat = rows;
        }
    }
    if let Some(field) = crate::limits::first_non_finite(decision) {
        return Err(format!(
            "the decision holds a non-finite {field} (inputs too large for f32 arithmetic); \
             scale states, actions or contexts to moderate values"
        ));
    }
    let mut v = to_json(decision)?;
    nest(&mut v, "replacement", action_dim);
    nest(&mut v, "proposal", action_dim);
    if let Some(e) = v.get_mut("evidence") {
        nest(e, "consensus", action_dim);
    }
    Ok(v)
}

/// A value as it goes on the wire: through JSON text, so that every f32 is written in its shortest
/// form (`0.3`, not the f64 `0.30000001192092896` of the same float).
pub(crate) fn to_json<T: Serialize + ?Sized>(value: &T) -> Result<Value, String> {
    let text = serde_json::to_string(value).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| e.to_string())
}
