//! The `consistency-il filter` JSON Lines protocol (version [`PROTOCOL_VERSION`]), so IL systems in
//! any language can use the filter. The reference is `docs/protocol.md`, with a JSON Schema per
//! request and response under `docs/protocol/schemas/`.
//!
//! One request per input line, one response per output line, in order. Ops: `insert` (store a
//! trusted segment), `decide` (decide a segment; `"admit":true` also resolves and stores it, the
//! core's [`ConsistencyFilter::admit`]), `seed_demo` (store a bootstrap demo in windows of
//! `segment_len`), `filter_episode` (the core's [`ConsistencyFilter::filter_episode`]: cut every
//! expert block, decide, resolve, store), `save`/`load` (the memory as a [`MemorySnapshot`] JSON
//! file) and `stats`. Every action buffer, in requests and responses, is rows of action values
//! (`[[..], [..]]`). Every request may carry an `"id"` (any JSON value), echoed in its response,
//! and a `"version"`, which must be the service's. A line that is not UTF-8, not JSON or not a valid
//! request gets `{"error":"...","line":N}` (with the `id` when one could be read) and the stream
//! goes on; a rejected request changes nothing (the memory is created by the first request that
//! stores a segment, with that request's embedding dimension).

use consistency_core::{
    resolve, AdmissionRule, AdmitAll, Admitted, ConsensusConfig, ConsensusRule, ConsistencyConfig,
    ConsistencyFilter, ConsistencyRule, ContextEncoder, CosineMemory, Decision, Episode,
    FilterConfig, MeanPoolEncoder, MemorySnapshot, NoOracle, Origin, RequeryPolicy, Segment,
    SegmentEncoder, SegmentMemory, SimilarityGate, Source,
};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::rc::Rc;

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
    /// expert again is the caller's business: `expert` drops too, as with an oracle that declines;
    /// re-label the `requery_dropped` blocks on your side.)
    #[serde(with = "crate::run::requery")]
    pub requery: RequeryPolicy,
    /// Segment length L of `filter_episode` (takeovers are cut into candidates of L..2L-1 steps;
    /// shorter blocks pass through) and `seed_demo` (windows of L steps).
    pub segment_len: usize,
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
            segment_len: FilterConfig::default().segment_len,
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

/// The per-step fields shared by the requests that carry steps (`insert`, `decide`, `seed_demo`,
/// `filter_episode`): rows of states and actions, optional rewards (zeros) and context rows.
struct Rows {
    states: Vec<Vec<f32>>,
    actions: Vec<Vec<f32>>,
    rewards: Option<Vec<f32>>,
    contexts: Option<Vec<Vec<f32>>>,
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

/// What the service's encoder embeds with: the request's own embedding when it carries one, else
/// the built-in encoder (built for the first segment that needs it).
#[derive(Default)]
struct EncoderState {
    given: Option<Vec<f32>>,
    builtin: Option<Box<dyn SegmentEncoder>>,
}

/// The encoder inside the service's [`ConsistencyFilter`], sharing [`EncoderState`] with the
/// service (which sets the request's embedding before each call).
struct ServiceEncoder {
    dim: usize,
    state: Rc<RefCell<EncoderState>>,
}

impl SegmentEncoder for ServiceEncoder {
    fn dim(&self) -> usize {
        self.dim
    }

    fn encode(&self, segment: &Segment) -> consistency_core::Result<Vec<f32>> {
        let state = self
            .state
            .try_borrow()
            .map_err(consistency_core::Error::encoder)?;
        match (&state.given, &state.builtin) {
            (Some(z), _) => Ok(z.clone()),
            (None, Some(e)) => e.encode(segment),
            (None, None) => Err(consistency_core::Error::encoder(NO_ENCODER)),
        }
    }
}

const NO_ENCODER: &str = "request has no \"embedding\" and no built-in encoder is configured (--encoder mean-pool or context)";

type Filter = ConsistencyFilter<ServiceEncoder, CosineMemory, Box<dyn AdmissionRule>>;

/// The filter behind the protocol: the core's [`ConsistencyFilter`] (created at the first
/// successful request that stores something, with the dimension of that request's embedding),
/// the settings and decision counts.
pub struct FilterService {
    settings: FilterSettings,
    filter: Option<Filter>,
    encoder: Rc<RefCell<EncoderState>>,
    counts: BTreeMap<&'static str, u64>,
    next_episode: u64,
    file_ops: bool,
}

/// Flattens rows, checking that they all have the length of the first.
fn flatten(what: &str, rows: &[Vec<f32>]) -> Result<(Vec<f32>, usize), String> {
    let dim = rows.first().map_or(0, Vec::len);
    if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != dim) {
        return Err(format!(
            "{what} row {row} has {} values, expected {dim}",
            r.len()
        ));
    }
    Ok((rows.concat(), dim))
}

/// A flat buffer as rows of `dim` values (the protocol's one action shape).
fn nested(flat: &[f32], dim: usize) -> Vec<Vec<f32>> {
    flat.chunks(dim.max(1)).map(<[f32]>::to_vec).collect()
}

/// A decision in the protocol's form: the core's serde form with every action buffer
/// (`replacement`, `proposal`, `evidence.consensus`) nested in rows.
fn decision_json(decision: &Decision, action_dim: usize) -> Result<Value, String> {
    fn nest(obj: &mut Value, key: &str, dim: usize) {
        if let Some(Value::Array(flat)) = obj.get_mut(key) {
            let rows: Vec<Value> = flat
                .chunks(dim.max(1))
                .map(|c| Value::Array(c.to_vec()))
                .collect();
            *flat = rows;
        }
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
fn to_json<T: Serialize + ?Sized>(value: &T) -> Result<Value, String> {
    let text = serde_json::to_string(value).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| e.to_string())
}

impl FilterService {
    /// A service with validated settings.
    ///
    /// # Errors
    /// [`ServiceError::Core`] for thresholds out of range.
    pub fn new(settings: FilterSettings) -> Result<Self, ServiceError> {
        Self::rule(&settings)?;
        if settings.capacity == Some(0) {
            return Err(ServiceError::Core(consistency_core::Error::ZeroDim {
                what: "capacity",
            }));
        }
        if settings.segment_len == 0 {
            return Err(ServiceError::Core(consistency_core::Error::ZeroDim {
                what: "segment_len",
            }));
        }
        Ok(FilterService {
            settings,
            filter: None,
            encoder: Rc::default(),
            counts: BTreeMap::new(),
            next_episode: 0,
            file_ops: true,
        })
    }

    /// Allows or refuses the `save` and `load` ops (allowed by default; a refused op is an error
    /// line). The fuzz targets refuse them, so that fuzzed paths are never written.
    pub fn with_file_ops(mut self, allowed: bool) -> Self {
        self.file_ops = allowed;
        self
    }

    fn rule(settings: &FilterSettings) -> Result<Box<dyn AdmissionRule>, ServiceError> {
        Ok(match settings.admission {
            RuleKind::Consistency => Box::new(ConsistencyRule::new(settings.rule)?),
            RuleKind::Consensus => Box::new(ConsensusRule::new(settings.consensus)?),
            RuleKind::Similarity => Box::new(SimilarityGate::new(settings.rule.tau_sim)?),
            RuleKind::AdmitAll => Box::new(AdmitAll),
        })
    }

    /// The memory, once a request stored something.
    pub fn memory(&self) -> Option<&CosineMemory> {
        self.filter.as_ref().map(ConsistencyFilter::memory)
    }

    fn origin(&self) -> Origin {
        Origin {
            episode: self.next_episode,
            start: 0,
            source: Source::Online,
        }
    }

    fn segment(&self, rows: Rows) -> Result<Segment, String> {
        let (states, state_dim) = flatten("states", &rows.states)?;
        let (actions, action_dim) = flatten("actions", &rows.actions)?;
        let rewards = rows.rewards.unwrap_or_else(|| vec![0.0; rows.states.len()]);
        let seg = Segment::new(
            states,
            state_dim,
            actions,
            action_dim,
            rewards,
            self.origin(),
        )
        .map_err(|e| e.to_string())?;
        match rows.contexts {
            Some(c) => {
                let (c, dim) = flatten("contexts", &c)?;
                seg.with_contexts(c, dim).map_err(|e| e.to_string())
            }
            None => Ok(seg),
        }
    }

    fn episode(&self, rows: Rows, expert: Option<Vec<bool>>) -> Result<Episode, String> {
        let (states, state_dim) = flatten("states", &rows.states)?;
        let (actions, action_dim) = flatten("actions", &rows.actions)?;
        let steps = rows.states.len();
        let rewards = rows.rewards.unwrap_or_else(|| vec![0.0; steps]);
        let expert = expert.unwrap_or_else(|| vec![true; steps]);
        let id = self.next_episode;
        let ep = Episode::new(id, states, state_dim, actions, action_dim, rewards, expert)
            .map_err(|e| e.to_string())?;
        match rows.contexts {
            Some(c) => {
                let (c, dim) = flatten("contexts", &c)?;
                ep.with_contexts(c, dim).map_err(|e| e.to_string())
            }
            None => Ok(ep),
        }
    }

    /// Sets the embedding the filter's encoder answers for this request, building the built-in
    /// encoder for `dims` (state, action, context) when the request has none. Returns the
    /// embedding dimension a new memory would get.
    fn prepare(
        &mut self,
        given: Option<Vec<f32>>,
        dims: (usize, usize, usize),
    ) -> Result<usize, String> {
        let mut state = self.encoder.try_borrow_mut().map_err(|e| e.to_string())?;
        state.given = None;
        if let Some(z) = given {
            let dim = z.len();
            state.given = Some(z);
            return Ok(dim);
        }
        if state.builtin.is_none() {
            let (s, a, c) = dims;
            // Built for the first segment's dimensions; later segments of other shapes are errors.
            let built: Box<dyn SegmentEncoder> = match self.settings.encoder {
                EncoderKind::None => return Err(NO_ENCODER.into()),
                // The constant component keeps segments whose states average to zero embeddable.
                EncoderKind::MeanPool => Box::new(
                    MeanPoolEncoder::new(s, a)
                        .with_action_weight(0.0)
                        .and_then(|e| e.with_bias(1.0))
                        .map_err(|e| e.to_string())?,
                ),
                EncoderKind::Context => {
                    Box::new(ContextEncoder::new(c, (c as f32).sqrt()).map_err(|e| e.to_string())?)
                }
            };
            state.builtin = Some(built);
        }
        Ok(state.builtin.as_ref().map_or(0, |e| e.dim()))
    }

    fn new_filter(&self, dim: usize) -> Result<Filter, String> {
        let memory = match self.settings.capacity {
            Some(c) => CosineMemory::with_capacity(dim, c),
            None => CosineMemory::new(dim),
        }
        .map_err(|e| e.to_string())?;
        let encoder = ServiceEncoder {
            dim,
            state: Rc::clone(&self.encoder),
        };
        let config = FilterConfig {
            segment_len: self.settings.segment_len,
            requery: self.settings.requery,
        };
        let rule = Self::rule(&self.settings).map_err(|e| e.to_string())?;
        ConsistencyFilter::new(encoder, memory, rule, config).map_err(|e| e.to_string())
    }

    /// Runs `op` on the filter, or on a new one of dimension `dim` that is kept only when `op`
    /// succeeds and `keep` is set (a rejected request, or a read-only one, creates nothing).
    fn with_filter<T>(
        &mut self,
        dim: usize,
        keep: bool,
        op: impl FnOnce(&mut Filter) -> Result<T, String>,
    ) -> Result<T, String> {
        if let Some(f) = self.filter.as_mut() {
            return op(f);
        }
        let mut fresh = self.new_filter(dim)?;
        let out = op(&mut fresh)?;
        if keep {
            self.filter = Some(fresh);
        }
        Ok(out)
    }

    fn count(&mut self, decision: &Decision) {
        *self.counts.entry(decision.kind().name()).or_default() += 1;
    }

    fn handle(&mut self, mut value: Value) -> Result<Value, String> {
        if let Some(obj) = value.as_object_mut() {
            obj.remove("id");
            if let Some(v) = obj.remove("version") {
                if v != json!(PROTOCOL_VERSION) {
                    return Err(format!(
                        "protocol version {v} is not supported (this service speaks {PROTOCOL_VERSION})"
                    ));
                }
            }
        }
        let request: Request =
            serde_json::from_value(value).map_err(|e| format!("invalid request: {e}"))?;
        match request {
            Request::Insert {
                states,
                actions,
                rewards,
                contexts,
                embedding,
            } => {
                let seg = self.segment(Rows {
                    states,
                    actions,
                    rewards,
                    contexts,
                })?;
                let dim = self.prepare(embedding, dims(&seg))?;
                let (id, size) = self.with_filter(dim, true, |f| {
                    let id = f.seed_segment(seg).map_err(|e| e.to_string())?;
                    Ok((id, f.memory().len()))
                })?;
                self.next_episode += 1;
                Ok(json!({"op": "insert", "ok": true, "stored_as": id.0, "memory_size": size}))
            }
            Request::Decide {
                states,
                actions,
                rewards,
                contexts,
                embedding,
                admit,
            } => {
                let seg = self.segment(Rows {
                    states,
                    actions,
                    rewards,
                    contexts,
                })?;
                let dim = self.prepare(embedding, dims(&seg))?;
                let policy = self.settings.requery;
                let admitted = self.with_filter(dim, admit, |f| {
                    if admit {
                        return f.admit(&seg, &mut NoOracle).map_err(|e| e.to_string());
                    }
                    // Not admitting: the same decision and resolution, nothing stored.
                    let decision = f.decide(&seg).map_err(|e| e.to_string())?;
                    let resolved = resolve(&decision, &seg, policy, &mut NoOracle)
                        .map_err(|e| e.to_string())?;
                    Ok(Admitted {
                        decision,
                        outcome: resolved.outcome,
                        segment: resolved.segment,
                        changed: resolved.changed,
                        stored_as: None,
                    })
                })?;
                self.count(&admitted.decision);
                if admitted.stored_as.is_some() {
                    self.next_episode += 1;
                }
                let a_dim = seg.action_dim();
                let mut response = decision_json(&admitted.decision, a_dim)?;
                let obj = response
                    .as_object_mut()
                    .ok_or("decision did not serialise to an object")?;
                let steps_changed: Vec<usize> = (0..admitted.changed.len())
                    .filter(|&t| admitted.changed[t])
                    .collect();
                obj.insert("op".into(), json!("decide"));
                obj.insert("outcome".into(), to_json(&admitted.outcome)?);
                obj.insert(
                    "actions".into(),
                    json!(admitted
                        .segment
                        .as_ref()
                        .map(|s| nested(s.actions(), a_dim))),
                );
                obj.insert("steps_changed".into(), json!(steps_changed));
                obj.insert("stored_as".into(), json!(admitted.stored_as.map(|s| s.0)));
                Ok(response)
            }
            Request::SeedDemo {
                states,
                actions,
                rewards,
                contexts,
            } => {
                let demo = self.episode(
                    Rows {
                        states,
                        actions,
                        rewards,
                        contexts,
                    },
                    None,
                )?;
                let probe = demo
                    .segment(0, 1, Source::Bootstrap)
                    .map_err(|e| e.to_string())?;
                let dim = self.prepare(None, dims(&probe))?;
                let (stored, size) = self.with_filter(dim, true, |f| {
                    let n = f.seed_demo(&demo).map_err(|e| e.to_string())?;
                    Ok((n, f.memory().len()))
                })?;
                self.next_episode += 1;
                Ok(json!({"op": "seed_demo", "ok": true, "stored": stored, "memory_size": size}))
            }
            Request::FilterEpisode {
                states,
                actions,
                expert,
                rewards,
                contexts,
            } => {
                let ep = self.episode(
                    Rows {
                        states,
                        actions,
                        rewards,
                        contexts,
                    },
                    Some(expert),
                )?;
                let probe = ep
                    .segment(0, 1, Source::Online)
                    .map_err(|e| e.to_string())?;
                let dim = self.prepare(None, dims(&probe))?;
                let out = self.with_filter(dim, true, |f| {
                    f.filter_episode(&ep, &mut NoOracle)
                        .map_err(|e| e.to_string())
                })?;
                self.next_episode += 1;
                let a_dim = ep.action_dim();
                let mut blocks = Vec::with_capacity(out.blocks.len());
                for b in &out.blocks {
                    let decision = match &b.decision {
                        Some(d) => {
                            self.count(d);
                            decision_json(d, a_dim)?
                        }
                        None => Value::Null,
                    };
                    blocks.push(json!({
                        "start": b.start,
                        "len": b.len,
                        "decision": decision,
                        "outcome": to_json(&b.outcome)?,
                        "stored_as": b.stored_as.map(|s| s.0),
                    }));
                }
                Ok(json!({
                    "op": "filter_episode",
                    "indices": out.admitted.iter().map(|s| s.index).collect::<Vec<_>>(),
                    "actions": to_json(&out.admitted.iter().map(|s| &s.action).collect::<Vec<_>>())?,
                    "changed": out.admitted.iter().map(|s| s.changed).collect::<Vec<_>>(),
                    "blocks": blocks,
                    "stats": to_json(&out.stats)?,
                    "memory_size": self.memory().map_or(0, |m| m.len()),
                }))
            }
            Request::Save { path } => {
                self.check_file_ops()?;
                let memory = self.memory().ok_or(
                    "nothing to save: the memory is created by the first request that stores a segment",
                )?;
                let text = serde_json::to_string(&MemorySnapshot::from(memory))
                    .map_err(|e| e.to_string())?;
                let size = memory.len();
                // Written aside and renamed, so a reader never sees half a snapshot.
                let tmp = path.with_extension("partial");
                std::fs::write(&tmp, text)
                    .and_then(|()| std::fs::rename(&tmp, &path))
                    .map_err(|e| format!("writing {}: {e}", path.display()))?;
                Ok(
                    json!({"op": "save", "ok": true, "path": path.display().to_string(), "memory_size": size}),
                )
            }
            Request::Load { path } => {
                self.check_file_ops()?;
                let text = std::fs::read_to_string(&path)
                    .map_err(|e| format!("reading {}: {e}", path.display()))?;
                let snapshot: MemorySnapshot = serde_json::from_str(&text)
                    .map_err(|e| format!("invalid memory snapshot {}: {e}", path.display()))?;
                let memory = CosineMemory::try_from(snapshot).map_err(|e| e.to_string())?;
                let dim = memory.dim();
                let size = memory.len();
                self.with_filter(dim, true, |f| {
                    if f.encoder().dim() != dim {
                        return Err(format!(
                            "the snapshot's embedding dimension {dim} is not the memory's {}",
                            f.encoder().dim()
                        ));
                    }
                    *f.memory_mut() = memory;
                    Ok(())
                })?;
                Ok(
                    json!({"op": "load", "ok": true, "path": path.display().to_string(), "memory_size": size}),
                )
            }
            Request::Stats {} => Ok(json!({
                "op": "stats",
                "version": PROTOCOL_VERSION,
                "crate_version": env!("CARGO_PKG_VERSION"),
                "memory_size": self.memory().map_or(0, |m| m.len()),
                "decisions": self.counts,
                "filter": to_json(&self.filter.as_ref().map(|f| f.stats()).unwrap_or_default())?,
                "settings": to_json(&self.settings)?,
            })),
        }
    }

    fn check_file_ops(&self) -> Result<(), String> {
        if self.file_ops {
            Ok(())
        } else {
            Err("save and load are disabled in this service".into())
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

/// (state, action, context) dimensions of a segment.
fn dims(seg: &Segment) -> (usize, usize, usize) {
    (seg.state_dim(), seg.action_dim(), seg.context_dim())
}

impl std::fmt::Debug for FilterService {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FilterService")
            .field("settings", &self.settings)
            .field("memory_size", &self.memory().map(|m| m.len()))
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
        // A list: the action dimensions the consensus rule leaves to the label.
        let s = FilterSettings::default()
            .with_pairs(&["consensus.exempt_dims=[3, 1]"])
            .unwrap();
        assert_eq!(
            s.consensus.exempt_dims.iter().collect::<Vec<_>>(),
            vec![1, 3]
        );
        assert_eq!(
            s,
            FilterSettings::from_toml("[consensus]\nexempt_dims = [1, 3]\n").unwrap()
        );
        assert!(FilterSettings::default()
            .with_pairs(&["consensus.exempt_dims=[99]"])
            .is_err());
    }
}
