//! The one dotted-settings engine of the project: `KEY=VALUE` pairs (`--set rule.tau_sim=0.97`)
//! and tables (an experiment config's `[settings]`, the service's TOML file) become a nested
//! JSON object that is overlaid on the serialised defaults of any settings type and read back
//! through that type's own serde definition, so that names, types and unknown keys are checked
//! by the settings' definitions and nowhere else. `consistency-il run`, `reproduce`, `filter` and
//! the probes all go through it.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// A setting that could not be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("setting {key}: {message}")]
#[non_exhaustive]
pub struct OverrideError {
    /// The dotted name (several, comma-separated, when the settings type refused a combination).
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl OverrideError {
    fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        OverrideError {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Overrides of a settings type, nested as its serde form (`{"rule": {"tau_sim": 0.97}}`).
/// Parsed from any serde format or from dotted `KEY=VALUE` pairs ([`Overrides::set_pair`]);
/// checked against the settings type when applied ([`Overrides::apply`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Overrides(Map<String, Value>);

impl Overrides {
    /// Whether nothing is overridden.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The overrides as a nested JSON object.
    pub fn as_map(&self) -> &Map<String, Value> {
        &self.0
    }

    /// Overrides from a TOML table (a settings file). A non-finite float is refused, naming its
    /// key (JSON has no NaN, and a NaN must never read as "unset").
    ///
    /// # Errors
    /// [`OverrideError`] for a non-finite float or a date.
    pub fn from_toml(table: toml::Table) -> Result<Self, OverrideError> {
        fn convert(v: toml::Value, path: &str) -> Result<Value, OverrideError> {
            Ok(match v {
                toml::Value::String(s) => Value::String(s),
                toml::Value::Integer(i) => Value::from(i),
                toml::Value::Float(f) => serde_json::Number::from_f64(f)
                    .map(Value::Number)
                    .ok_or_else(|| {
                        OverrideError::new(path, format!("{f} is not a finite number"))
                    })?,
                toml::Value::Boolean(b) => Value::Bool(b),
                toml::Value::Datetime(d) => {
                    return Err(OverrideError::new(
                        path,
                        format!("{d}: dates are not settings"),
                    ))
                }
                toml::Value::Array(a) => Value::Array(
                    a.into_iter()
                        .map(|v| convert(v, path))
                        .collect::<Result<_, _>>()?,
                ),
                toml::Value::Table(t) => {
                    let mut m = Map::new();
                    for (k, v) in t {
                        let p = if path.is_empty() {
                            k.clone()
                        } else {
                            format!("{path}.{k}")
                        };
                        m.insert(k, convert(v, &p)?);
                    }
                    Value::Object(m)
                }
            })
        }
        match convert(toml::Value::Table(table), "")? {
            Value::Object(m) => Ok(Overrides(m)),
            _ => Ok(Overrides::default()),
        }
    }

    /// Sets the setting at dotted path `key` (`rule.tau_sim`) to `value`, replacing an earlier
    /// value.
    ///
    /// # Errors
    /// [`OverrideError`] for an empty name part.
    pub fn set(&mut self, key: &str, value: Value) -> Result<(), OverrideError> {
        let parts: Vec<&str> = key.split('.').map(str::trim).collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(OverrideError::new(key, "empty name"));
        }
        let (last, init) = parts
            .split_last()
            .ok_or_else(|| OverrideError::new(key, "empty name"))?;
        let mut map = &mut self.0;
        for part in init {
            let entry = map
                .entry(part.to_string())
                .or_insert_with(|| Value::Object(Map::new()));
            if !entry.is_object() {
                *entry = Value::Object(Map::new());
            }
            map = entry
                .as_object_mut()
                .ok_or_else(|| OverrideError::new(key, "is not a table of settings"))?;
        }
        map.insert(last.to_string(), value);
        Ok(())
    }

    /// Parses `KEY=VALUE` (as given to `--set`): the value is JSON (`0.97`, `2`, `true`, `null`,
    /// `"text"`, `[3]`) or, when it is not, a bare string (`paper`; `nan` is then a string, which
    /// a number setting refuses).
    ///
    /// # Errors
    /// [`OverrideError`] for a pair without `=` or an empty name part.
    pub fn set_pair(&mut self, pair: &str) -> Result<(), OverrideError> {
        let Some((k, v)) = pair.split_once('=') else {
            return Err(OverrideError::new(pair, "expected KEY=VALUE"));
        };
        let v = v.trim();
        let value = serde_json::from_str(v).unwrap_or_else(|_| Value::String(v.to_string()));
        self.set(k.trim(), value)
    }

    /// Overrides from `KEY=VALUE` pairs, later pairs winning.
    ///
    /// # Errors
    /// As [`Overrides::set_pair`].
    pub fn from_pairs<S: AsRef<str>>(pairs: &[S]) -> Result<Self, OverrideError> {
        let mut o = Overrides::default();
        for p in pairs {
            o.set_pair(p.as_ref())?;
        }
        Ok(o)
    }

    /// `other` applied on top of `self` (nested tables merge; values of `other` win).
    pub fn merged(&self, other: &Overrides) -> Overrides {
        let mut out = self.0.clone();
        merge_into(&mut out, &other.0);
        Overrides(out)
    }

    /// The dotted names of every value set (`["consensus.radius", "iterations"]`).
    pub fn leaf_keys(&self) -> Vec<String> {
        leaf_keys(&self.0, "")
    }

    /// The names set inside table `table` (`keys_in("consensus")` → `["radius"]`), one level
    /// deep.
    pub fn keys_in(&self, table: &str) -> Vec<String> {
        match self.0.get(table) {
            Some(Value::Object(m)) => m.keys().cloned().collect(),
            _ => Vec::new(),
        }
    }

    /// `base` with these overrides applied: every overridden name must exist in `base`'s serde
    /// form (nested tables recurse) and the result must deserialise as `T`.
    ///
    /// # Errors
    /// [`OverrideError`] naming an unknown setting (with the names known there) or a value `T`
    /// refuses.
    pub fn apply<T: Serialize + DeserializeOwned>(&self, base: T) -> Result<T, OverrideError> {
        self.apply_with(base, &[])
    }

    /// [`Overrides::apply`] for settings types that leave some fields out of their serde form at
    /// their default (so that older files stay byte-identical): `omitted` gives each such field's
    /// dotted path and value, added to the serialised base when absent so that it can be set.
    ///
    /// # Errors
    /// As [`Overrides::apply`].
    pub fn apply_with<T: Serialize + DeserializeOwned>(
        &self,
        base: T,
        omitted: &[(&str, Value)],
    ) -> Result<T, OverrideError> {
        if self.is_empty() {
            return Ok(base);
        }
        let mut tree =
            serde_json::to_value(&base).map_err(|e| OverrideError::new("", e.to_string()))?;
        for (path, value) in omitted {
            let parts: Vec<&str> = path.split('.').collect();
            let (last, init) = parts.split_last().unwrap_or((&"", &[]));
            let slot = init
                .iter()
                .try_fold(&mut tree, |slot, part| slot.get_mut(*part));
            if let Some(Value::Object(m)) = slot {
                m.entry(last.to_string()).or_insert_with(|| value.clone());
            }
        }
        overlay(&mut tree, &self.0, "")?;
        serde_json::from_value(tree)
            .map_err(|e| OverrideError::new(leaf_keys(&self.0, "").join(", "), e.to_string()))
    }
}

fn merge_into(into: &mut Map<String, Value>, from: &Map<String, Value>) {
    for (k, v) in from {
        match (into.get_mut(k), v) {
            (Some(Value::Object(a)), Value::Object(b)) => merge_into(a, b),
            _ => {
                into.insert(k.clone(), v.clone());
            }
        }
    }
}

fn overlay(tree: &mut Value, over: &Map<String, Value>, prefix: &str) -> Result<(), OverrideError> {
    let Value::Object(target) = tree else {
        return Err(OverrideError::new(
            prefix.trim_end_matches('.'),
            "is not a table of settings",
        ));
    };
    for (k, v) in over {
        let path = format!("{prefix}{k}");
        let Some(slot) = target.get_mut(k) else {
            let mut known: Vec<&str> = target.keys().map(String::as_str).collect();
            known.sort_unstable();
            return Err(OverrideError::new(
                path,
                format!("unknown setting (known here: {})", known.join(", ")),
            ));
        };
        match v {
            Value::Object(inner) => overlay(slot, inner, &format!("{path}."))?,
            other => *slot = other.clone(),
        }
    }
    Ok(())
}

fn leaf_keys(map: &Map<String, Value>, prefix: &str) -> Vec<String> {
    map.iter()
        .flat_map(|(k, v)| match v {
            Value::Object(inner) => leaf_keys(inner, &format!("{prefix}{k}.")),
            _ => vec![format!("{prefix}{k}")],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        a: f32,
        b: Option<u32>,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        n: usize,
        inner: Inner,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        list: Vec<u32>,
    }

    fn base() -> Outer {
        Outer {
            n: 1,
            inner: Inner { a: 0.5, b: None },
            list: vec![],
        }
    }

    #[test]
    fn pairs_and_toml_name_the_same_settings() {
        let pairs = Overrides::from_pairs(&["n=3", "inner.b=7"]).unwrap();
        let table: toml::Table = toml::from_str("n = 3\n[inner]\nb = 7\n").unwrap();
        let toml = Overrides::from_toml(table).unwrap();
        assert_eq!(pairs, toml);
        let out = pairs.apply(base()).unwrap();
        assert_eq!((out.n, out.inner.b, out.inner.a), (3, Some(7), 0.5));
        assert_eq!(pairs.leaf_keys(), vec!["inner.b", "n"]);
        assert_eq!(pairs.keys_in("inner"), vec!["b"]);
    }

    #[test]
    fn unknown_names_mistyped_values_and_non_finite_floats_are_errors_naming_the_key() {
        let e = Overrides::from_pairs(&["inner.c=1"])
            .unwrap()
            .apply(base())
            .unwrap_err();
        assert_eq!(e.key, "inner.c");
        assert!(e.message.contains("known here: a, b"), "{e}");
        let e = Overrides::from_pairs(&["n=many"])
            .unwrap()
            .apply(base())
            .unwrap_err();
        assert_eq!(e.key, "n");
        let e = Overrides::from_pairs(&["inner.a=nan"])
            .unwrap()
            .apply(base())
            .unwrap_err();
        assert_eq!(e.key, "inner.a");
        let table: toml::Table = toml::from_str("[inner]\na = nan\n").unwrap();
        assert_eq!(Overrides::from_toml(table).unwrap_err().key, "inner.a");
        assert!(Overrides::from_pairs(&["novalue"]).is_err());
        assert!(Overrides::from_pairs(&["a..b=1"]).is_err());
    }

    #[test]
    fn omitted_fields_can_be_set_and_later_values_win() {
        let o = Overrides::from_pairs(&["list=[1, 2]"]).unwrap();
        assert!(o.apply(base()).is_err(), "absent from the serde form");
        let out = o
            .apply_with(base(), &[("list", Value::Array(vec![]))])
            .unwrap();
        assert_eq!(out.list, vec![1, 2]);
        let merged = Overrides::from_pairs(&["n=2"])
            .unwrap()
            .merged(&Overrides::from_pairs(&["n=5"]).unwrap());
        assert_eq!(merged.apply(base()).unwrap().n, 5);
    }
}
