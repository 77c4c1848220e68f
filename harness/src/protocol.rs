//! The `consistency-il filter` JSON Lines protocol, so IL systems in any language can use the filter.
//!
//! One request per input line, one response per output line, in order:
//!
//! - `{"op":"insert","states":[[..],..],"actions":[[..],..],"rewards":[..],"embedding":[..]}` stores a
//!   trusted segment and answers `{"ok":true,"stored_as":N,"memory_size":M}` (N is the memory's
//!   segment id; `id` is reserved for the caller's request id).
//! - `{"op":"decide", ...same fields..., "admit":false}` decides the segment against the memory and
//!   answers `{"decision":"keep|discard|correct|requery","reason":..,"evidence":{..},"actions":[[..]]|null,
//!   "steps_changed":[..],"stored_as":N|null}`. `actions` are the resulting labels after the decision
//!   and the requery policy (`null` when dropped). With `"admit":true` an admitted segment is also
//!   stored in memory.
//! - `{"op":"stats"}` answers the memory size and the counts of decisions so far.
//!
//! `embedding` may be omitted when a built-in encoder is configured (`--encoder mean-pool`).
//! `rewards` defaults to zeros. Every request may carry an `"id"` (any JSON value), echoed in its
//! response. A line that is not UTF-8, not JSON or not a valid request gets
//! `{"error":"...","line":N}` (with the `id` when one could be read) and the stream goes on; a
//! rejected request changes nothing (the memory is created by the first *successful* insert).
//! `stats` answers the protocol `version` too.

use consistency_core::{
    resolve, AdmissionRule, AdmitAll, ConsensusConfig, ConsensusRule, ConsistencyConfig,
    ConsistencyRule, ContextEncoder, CosineMemory, MeanPoolEncoder, NoOracle, Origin,
    RequeryPolicy, Segment, SegmentEncoder, SegmentMemory, SimilarityGate, Source,
};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};

/// Which admission rule the service applies (the `admission` key; `--rule` on the command line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum RuleKind {
    /// [`ConsistencyRule`], the paper's rule (thresholds under `rule`).
    #[default]
    Consistency,
    /// [`ConsensusRule`], the project's rule (thresholds under `consensus`; give it context
    /// features in which distance means "the same situation", e.g. standardised states).
    Consensus,
    /// [`SimilarityGate`], the similarity-only ablation.
    Similarity,
    /// [`AdmitAll`], no filtering.
    AdmitAll,
}

/// Which embedding the service uses when a request has none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum EncoderKind {
    /// Requests must carry an `embedding`.
    #[default]
    None,
    /// [`MeanPoolEncoder`] over states only (the action weight is 0): the context, not the labels.
    MeanPool,
    /// [`ContextEncoder`] over the states (length scale √S): the consensus rule's encoder.
    Context,
}

/// Settings of the filter service. Every setting has one name, the same in a TOML file and in
/// `--set NAME=VALUE` (dotted for tables), and the threshold tables are named as in a run's
/// `settings`: `rule.tau_sim` is the paper rule's τ_sim in `consistency-il run --set` and in
/// `consistency-il filter --set` alike. Tables may be partial: unnamed keys keep their defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSettings {
    /// Which admission rule (`--rule`).
    pub admission: RuleKind,
    /// The paper rule's thresholds (τ_sim is also the similarity gate's threshold).
    pub rule: ConsistencyConfig,
    /// The consensus rule's thresholds.
    pub consensus: ConsensusConfig,
    /// Built-in encoder for requests without an embedding.
    pub encoder: EncoderKind,
    /// Memory capacity (oldest-first eviction); none = unbounded.
    pub capacity: Option<usize>,
    /// Requery resolution: `proposal` (substitute the rule's proposal) or `drop`. (Asking an
    /// expert again is the caller's business: drop, then re-label on your side.)
    #[serde(with = "crate::run::requery")]
    pub requery: RequeryPolicy,
}

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            admission: RuleKind::Consistency,
            rule: ConsistencyConfig::default(),
            consensus: ConsensusConfig::default(),
            encoder: EncoderKind::None,
            capacity: None,
            requery: RequeryPolicy::Substitute,
        }
    }
}

/// Errors setting up the service.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// The settings file could not be parsed.
    #[error("invalid filter settings: {0}")]
    Settings(String),
    /// A threshold is out of range.
    #[error(transparent)]
    Core(#[from] consistency_core::Error),
    /// Reading or writing the stream failed.
    #[error("i/o error: {0}")]
    Io(#[from] std::io::Error),
}

impl FilterSettings {
    /// Parses TOML settings on top of the defaults (unknown keys are errors; tables may be
    /// partial).
    ///
    /// # Errors
    /// [`ServiceError::Settings`] for malformed TOML, unknown keys or values of the wrong type.
    pub fn from_toml(text: &str) -> Result<Self, ServiceError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| ServiceError::Settings(e.to_string()))?;
        FilterSettings::default().overlaid(table)
    }

    /// These settings with `NAME=VALUE` pairs applied (`--set rule.tau_sim=0.95`; the value is
    /// read as a TOML value, else taken as a string).
    ///
    /// # Errors
    /// [`ServiceError::Settings`] for a pair without `=`, an unknown name or a mistyped value.
    pub fn with_pairs<S: AsRef<str>>(self, pairs: &[S]) -> Result<Self, ServiceError> {
        let mut over = toml::Table::new();
        for pair in pairs {
            let pair = pair.as_ref();
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| ServiceError::Settings(format!("{pair:?} is not NAME=VALUE")))?;
            let value = toml::from_str::<toml::Table>(&format!("v = {}", value.trim()))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(value.trim().to_string()));
            let parts: Vec<&str> = key.trim().split('.').collect();
            let mut slot = &mut over;
            for part in &parts[..parts.len() - 1] {
                slot = slot
                    .entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| {
                        ServiceError::Settings(format!("{key}: {part} is not a table"))
                    })?;
            }
            slot.insert(parts[parts.len() - 1].to_string(), value);
        }
        self.overlaid(over)
    }

    /// `over` applied on top of `self` (nested tables merge); unknown names and mistyped values
    /// are errors. Works on TOML values, so NaN and ±∞ survive to validation instead of turning
    /// into "unset".
    fn overlaid(&self, over: toml::Table) -> Result<Self, ServiceError> {
        fn merge(into: &mut toml::Table, from: toml::Table) {
            for (k, v) in from {
                match (into.get_mut(&k), v) {
                    (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
                    (_, v) => {
                        into.insert(k, v);
                    }
                }
            }
        }
        let mut tree =
            toml::Table::try_from(self).map_err(|e| ServiceError::Settings(e.to_string()))?;
        merge(&mut tree, over);
        tree.try_into()
            .map_err(|e: toml::de::Error| ServiceError::Settings(e.to_string()))
    }
}

#[derive(Debug, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
enum Request {
    Insert {
        states: Vec<Vec<f32>>,
        actions: Vec<Vec<f32>>,
        #[serde(default)]
        rewards: Option<Vec<f32>>,
        #[serde(default)]
        embedding: Option<Vec<f32>>,
    },
    Decide {
        states: Vec<Vec<f32>>,
        actions: Vec<Vec<f32>>,
        #[serde(default)]
        rewards: Option<Vec<f32>>,
        #[serde(default)]
        embedding: Option<Vec<f32>>,
        #[serde(default)]
        admit: bool,
    },
    Stats {},
}

/// The protocol's version, answered by `stats`.
pub const PROTOCOL_VERSION: u32 = 1;

/// The filter behind the protocol: a memory created lazily at the first request (its dimension is
/// the first embedding's), a rule and counters.
pub struct FilterService {
    settings: FilterSettings,
    rule: Box<dyn AdmissionRule>,
    memory: Option<CosineMemory>,
    encoder: Option<Box<dyn SegmentEncoder>>,
    counts: BTreeMap<&'static str, u64>,
    next_episode: u64,
}

impl FilterService {
    /// A service with validated settings.
    ///
    /// # Errors
    /// [`ServiceError::Core`] for thresholds out of range.
    pub fn new(settings: FilterSettings) -> Result<Self, ServiceError> {
        let rule: Box<dyn AdmissionRule> = match settings.admission {
            RuleKind::Consistency => Box::new(ConsistencyRule::new(settings.rule)?),
            RuleKind::Consensus => Box::new(ConsensusRule::new(settings.consensus)?),
            RuleKind::Similarity => Box::new(SimilarityGate::new(settings.rule.tau_sim)?),
            RuleKind::AdmitAll => Box::new(AdmitAll),
        };
        if settings.capacity == Some(0) {
            return Err(ServiceError::Core(consistency_core::Error::ZeroDim {
                what: "capacity",
            }));
        }
        Ok(FilterService {
            settings,
            rule,
            memory: None,
            encoder: None,
            counts: BTreeMap::new(),
            next_episode: 0,
        })
    }

    fn segment(
        &mut self,
        states: &[Vec<f32>],
        actions: &[Vec<f32>],
        rewards: Option<Vec<f32>>,
    ) -> Result<Segment, String> {
        let rewards = rewards.unwrap_or_else(|| vec![0.0; states.len()]);
        let origin = Origin {
            episode: self.next_episode,
            start: 0,
            source: Source::Online,
        };
        Segment::from_rows(states, actions, &rewards, origin).map_err(|e| e.to_string())
    }

    fn embed(&mut self, seg: &Segment, given: Option<Vec<f32>>) -> Result<Vec<f32>, String> {
        if let Some(z) = given {
            return Ok(z);
        }
        if self.encoder.is_none() {
            // Built for the first segment's dimensions; later segments of other shapes are errors.
            let built: Box<dyn SegmentEncoder> = match self.settings.encoder {
                EncoderKind::None => return Err("request has no \"embedding\" and no built-in encoder is configured (--encoder mean-pool or context)".into()),
                // The constant component keeps segments whose states average to zero embeddable.
                EncoderKind::MeanPool => Box::new(
                    MeanPoolEncoder::new(seg.state_dim(), seg.action_dim())
                        .with_action_weight(0.0)
                        .and_then(|e| e.with_bias(1.0))
                        .map_err(|e| e.to_string())?,
                ),
                EncoderKind::Context => Box::new(
                    ContextEncoder::new(seg.context_dim(), (seg.context_dim() as f32).sqrt())
                        .map_err(|e| e.to_string())?,
                ),
            };
            self.encoder = Some(built);
        }
        let enc = self.encoder.as_ref().ok_or("encoder missing")?;
        enc.encode(seg).map_err(|e| e.to_string())
    }

    /// The memory, once the first insert succeeded.
    pub fn memory(&self) -> Option<&CosineMemory> {
        self.memory.as_ref()
    }

    fn new_memory(&self, dim: usize) -> Result<CosineMemory, String> {
        match self.settings.capacity {
            Some(c) => CosineMemory::with_capacity(dim, c),
            None => CosineMemory::new(dim),
        }
        .map_err(|e| e.to_string())
    }

    fn handle(&mut self, mut value: Value) -> Result<Value, String> {
        if let Some(obj) = value.as_object_mut() {
            obj.remove("id");
        }
        let request: Request =
            serde_json::from_value(value).map_err(|e| format!("invalid request: {e}"))?;
        match request {
            Request::Insert {
                states,
                actions,
                rewards,
                embedding,
            } => {
                let seg = self.segment(&states, &actions, rewards)?;
                let z = self.embed(&seg, embedding)?;
                // A rejected first insert must not fix the memory's dimension: build it aside.
                let mut fresh = None;
                let memory = match self.memory.as_mut() {
                    Some(m) => m,
                    None => fresh.insert(self.new_memory(z.len())?),
                };
                let id = memory.insert(seg, &z).map_err(|e| e.to_string())?;
                let size = memory.len();
                self.next_episode += 1;
                if let Some(m) = fresh {
                    self.memory = Some(m);
                }
                Ok(json!({"ok": true, "stored_as": id.0, "memory_size": size}))
            }
            Request::Decide {
                states,
                actions,
                rewards,
                embedding,
                admit,
            } => {
                let seg = self.segment(&states, &actions, rewards)?;
                let z = self.embed(&seg, embedding)?;
                // Deciding against no memory yet uses an empty one aside (it still checks `z`).
                let empty;
                let memory = match self.memory.as_ref() {
                    Some(m) => m,
                    None => {
                        empty = self.new_memory(z.len())?;
                        &empty
                    }
                };
                let decision = self
                    .rule
                    .decide(&seg, &z, memory)
                    .map_err(|e| e.to_string())?;
                let policy = self.settings.requery;
                let resolved =
                    resolve(&decision, &seg, policy, &mut NoOracle).map_err(|e| e.to_string())?;
                let kind = decision.kind().name();
                *self.counts.entry(kind).or_default() += 1;
                let actions: Option<Vec<Vec<f32>>> = resolved
                    .segment
                    .as_ref()
                    .map(|s| (0..s.len()).map(|t| s.action(t).to_vec()).collect());
                let steps_changed: Vec<usize> = resolved
                    .changed
                    .iter()
                    .enumerate()
                    .filter(|(_, &c)| c)
                    .map(|(t, _)| t)
                    .collect();
                let stored_as = match (admit, resolved.segment) {
                    (true, Some(s)) => {
                        let z = if steps_changed.is_empty() {
                            z
                        } else {
                            self.embed(&s, None).unwrap_or(z)
                        };
                        let mut fresh = None;
                        let memory = match self.memory.as_mut() {
                            Some(m) => m,
                            None => fresh.insert(self.new_memory(z.len())?),
                        };
                        let id = memory.insert(s, &z).map_err(|e| e.to_string())?.0;
                        self.next_episode += 1;
                        if let Some(m) = fresh {
                            self.memory = Some(m);
                        }
                        Some(id)
                    }
                    _ => None,
                };
                let mut response = serde_json::to_value(&decision).map_err(|e| e.to_string())?;
                let obj = response
                    .as_object_mut()
                    .ok_or("decision did not serialise to an object")?;
                obj.insert(
                    "outcome".into(),
                    serde_json::to_value(resolved.outcome).map_err(|e| e.to_string())?,
                );
                obj.insert("actions".into(), json!(actions));
                obj.insert("steps_changed".into(), json!(steps_changed));
                obj.insert("stored_as".into(), json!(stored_as));
                Ok(response)
            }
            Request::Stats {} => Ok(json!({
                "version": PROTOCOL_VERSION,
                "crate_version": env!("CARGO_PKG_VERSION"),
                "memory_size": self.memory.as_ref().map_or(0, |m| m.len()),
                "decisions": self.counts,
            })),
        }
    }

    /// Answers one request line with one response line (without the newline). Never fails: errors
    /// become `{"error": "..."}`; a request's `id` is echoed either way.
    pub fn handle_line(&mut self, line: &str) -> String {
        self.respond(line.as_bytes(), None)
    }

    /// The response to one raw input line (`number` is added to error responses).
    fn respond(&mut self, bytes: &[u8], number: Option<u64>) -> String {
        let parsed = std::str::from_utf8(bytes)
            .map_err(|e| format!("line is not valid UTF-8: {e}"))
            .and_then(|text| {
                serde_json::from_str::<Value>(text).map_err(|e| format!("malformed JSON: {e}"))
            });
        let id = parsed.as_ref().ok().and_then(|v| v.get("id")).cloned();
        let result = parsed.and_then(|v| self.handle(v));
        let mut response = match result {
            Ok(v) => v,
            Err(e) => {
                let mut err = json!({ "error": e });
                if let Some(n) = number {
                    err["line"] = json!(n);
                }
                err
            }
        };
        if let (Some(id), Some(obj)) = (id, response.as_object_mut()) {
            obj.insert("id".into(), id);
        }
        response.to_string()
    }

    /// Serves a whole stream: every non-blank input line gets one output line, flushed at once.
    /// Input is read as bytes, so a line that is not UTF-8 is answered with an error like any other
    /// bad line; only the end of the input (or a failing read/write) ends the stream.
    ///
    /// # Errors
    /// [`ServiceError::Io`] when reading or writing fails.
    pub fn serve(
        &mut self,
        mut input: impl BufRead,
        mut output: impl Write,
    ) -> Result<(), ServiceError> {
        let mut buf = Vec::new();
        let mut number = 0u64;
        loop {
            buf.clear();
            if input.read_until(b'\n', &mut buf)? == 0 {
                return Ok(());
            }
            number += 1;
            let line = buf.strip_suffix(b"\n").unwrap_or(&buf);
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            if line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            writeln!(output, "{}", self.respond(line, Some(number)))?;
            output.flush()?;
        }
    }
}

impl std::fmt::Debug for FilterService {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FilterService")
            .field("settings", &self.settings)
            .field("memory_size", &self.memory.as_ref().map(|m| m.len()))
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::{FilterSettings, RuleKind};
    use consistency_core::RequeryPolicy;

    #[test]
    fn one_name_per_setting_in_toml_and_set_pairs() {
        let from_toml = FilterSettings::from_toml(
            "admission = \"consensus\"\nrequery = \"drop\"\n[rule]\ntau_sim = -0.5\n[consensus]\nradius = 1.0\n",
        )
        .unwrap();
        let from_pairs = FilterSettings::default()
            .with_pairs(&[
                "admission=consensus",
                "requery=drop",
                "rule.tau_sim=-0.5",
                "consensus.radius=1.0",
            ])
            .unwrap();
        assert_eq!(from_toml, from_pairs);
        assert_eq!(from_toml.admission, RuleKind::Consensus);
        assert_eq!(from_toml.requery, RequeryPolicy::Drop);
        assert_eq!(from_toml.rule.tau_sim, -0.5);
        // Partial tables keep the other defaults.
        assert_eq!(from_toml.rule.k, FilterSettings::default().rule.k);
        assert_eq!(
            from_toml.consensus.k_steps,
            FilterSettings::default().consensus.k_steps
        );
        // An optional setting can be set, and names are checked.
        let s = FilterSettings::default()
            .with_pairs(&["capacity=10"])
            .unwrap();
        assert_eq!(s.capacity, Some(10));
        for bad in ["rule.tau_simm=0.5", "nonsense=1", "rule.k=many", "rule"] {
            assert!(
                FilterSettings::default().with_pairs(&[bad]).is_err(),
                "{bad}"
            );
        }
        assert!(FilterSettings::from_toml("[rule]\ntau_simm = 0.5\n").is_err());
    }
}
