//! The service: the core's filter behind the protocol's requests.

use crate::settings::{EncoderKind, FilterSettings, ServiceError};
use crate::wire::{decision_json, flatten, nested, to_json, Request, Rows, PROTOCOL_VERSION};
use consistency_core::{
    resolve, Admitted, AnyRule, ConsistencyFilter, ContextEncoder, CosineMemory, Decision, Episode,
    FilterConfig, MeanPoolEncoder, MemorySnapshot, NoOracle, Origin, Segment, SegmentEncoder,
    SegmentMemory, Source,
};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};

/// The encoder inside the service's [`ConsistencyFilter`]: the built-in encoder, once a request
/// without an `embedding` needed it (requests with one go through the filter's `*_with_embedding`
/// calls and never reach it).
struct ServiceEncoder {
    dim: usize,
    builtin: Option<Box<dyn SegmentEncoder>>,
}

impl SegmentEncoder for ServiceEncoder {
    fn dim(&self) -> usize {
        self.dim
    }

    fn encode(&self, segment: &Segment) -> consistency_core::Result<Vec<f32>> {
        match &self.builtin {
            Some(e) => e.encode(segment),
            None => Err(consistency_core::Error::encoder(NO_ENCODER)),
        }
    }
}

/// How a request's segments are embedded.
enum Embedding {
    /// The request's own embedding.
    Given(Vec<f32>),
    /// The built-in encoder's.
    Builtin,
}

const NO_ENCODER: &str = "request has no \"embedding\" and no built-in encoder is configured (--encoder mean-pool or context)";

type Filter = ConsistencyFilter<ServiceEncoder, CosineMemory, AnyRule>;

/// The filter behind the protocol: the core's [`ConsistencyFilter`] (created at the first
/// successful request that stores something, with the dimension of that request's embedding),
/// the settings and decision counts.
pub struct FilterService {
    settings: FilterSettings,
    filter: Option<Filter>,
    /// The built-in encoder while there is no filter to hold it.
    builtin: Option<Box<dyn SegmentEncoder>>,
    counts: BTreeMap<&'static str, u64>,
    next_episode: u64,
    file_ops: bool,
}

impl FilterService {
    /// A service with validated settings.
    ///
    /// # Errors
    /// [`ServiceError::Core`] for thresholds out of range.
    pub fn new(settings: FilterSettings) -> Result<Self, ServiceError> {
        settings.rule_config()?.build()?;
        // Both threshold tables are checked, the one not in use too (it could only hold its
        // defaults through `overlaid`, but settings may also be built in code).
        settings.rule.validate()?;
        consistency_core::ConsensusRule::from_flat(settings.consensus)?;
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
            builtin: None,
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

    /// How this request is embedded, building the built-in encoder for `dims` (state, action,
    /// context) when the request has no embedding and none is built yet. Returns the embedding
    /// dimension a new memory would get.
    fn prepare(
        &mut self,
        given: Option<Vec<f32>>,
        dims: (usize, usize, usize),
    ) -> Result<(Embedding, usize), String> {
        if let Some(z) = given {
            let dim = z.len();
            if dim > crate::limits::MAX_WIDTH {
                return Err(format!(
                    "embedding has {dim} values, more than the service takes ({})",
                    crate::limits::MAX_WIDTH
                ));
            }
            return Ok((Embedding::Given(z), dim));
        }
        let slot = match self.filter.as_mut() {
            Some(f) => &mut f.encoder_mut().builtin,
            None => &mut self.builtin,
        };
        if slot.is_none() {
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
            *slot = Some(built);
        }
        Ok((Embedding::Builtin, slot.as_ref().map_or(0, |e| e.dim())))
    }

    fn new_filter(
        &self,
        dim: usize,
        builtin: Option<Box<dyn SegmentEncoder>>,
    ) -> Result<Filter, String> {
        let memory = match self.settings.capacity {
            Some(c) => CosineMemory::with_capacity(dim, c),
            None => CosineMemory::new(dim),
        }
        .map_err(|e| e.to_string())?;
        let encoder = ServiceEncoder { dim, builtin };
        let config = FilterConfig {
            segment_len: self.settings.segment_len,
            requery: self.settings.requery,
        };
        let rule = self
            .settings
            .rule_config()
            .and_then(|r| Ok(r.build()?))
            .map_err(|e| e.to_string())?;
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
        let builtin = self.builtin.take();
        let mut fresh = self.new_filter(dim, builtin)?;
        let out = op(&mut fresh);
        if keep && out.is_ok() {
            self.filter = Some(fresh);
        } else {
            self.builtin = fresh.encoder_mut().builtin.take();
        }
        out
    }

    fn count(&mut self, decision: &Decision) {
        *self.counts.entry(decision.kind().name()).or_default() += 1;
    }

    fn handle(&mut self, mut value: Value) -> Result<Value, String> {
        // Without a memory, a built-in encoder left by an earlier request (read-only or rejected,
        // which keep nothing) must not fix this request's dimensions (issue 32, defect 8).
        if self.filter.is_none() {
            self.builtin = None;
        }
        if let Some(obj) = value.as_object_mut() {
            obj.remove("id");
            if let Some(v) = obj.remove("version") {
                // A number equal to the version (2 or 2.0), as the schema's `const` reads it.
                if v.as_f64() != Some(f64::from(PROTOCOL_VERSION)) {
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
                let (embed, dim) = self.prepare(embedding, dims(&seg))?;
                let (id, size) = self.with_filter(dim, true, |f| {
                    let id = match embed {
                        Embedding::Given(z) => f.seed_segment_with_embedding(seg, &z),
                        Embedding::Builtin => f.seed_segment(seg),
                    }
                    .map_err(|e| e.to_string())?;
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
                let (embed, dim) = self.prepare(embedding, dims(&seg))?;
                let policy = self.settings.requery;
                let admitted = self.with_filter(dim, admit, |f| {
                    if admit {
                        return match embed {
                            Embedding::Given(z) => f.admit_with_embedding(&seg, z, &mut NoOracle),
                            Embedding::Builtin => f.admit(&seg, &mut NoOracle),
                        }
                        .map_err(|e| e.to_string());
                    }
                    // Not admitting: the same decision and resolution, nothing stored.
                    let decision = match &embed {
                        Embedding::Given(z) => f.decide_with_embedding(&seg, z),
                        Embedding::Builtin => f.decide(&seg),
                    }
                    .map_err(|e| e.to_string())?;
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
                let (_, dim) = self.prepare(None, dims(&probe))?;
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
                let (_, dim) = self.prepare(None, dims(&probe))?;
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
                // Written aside under a name of its own and renamed, so a reader never sees half a
                // snapshot and no other file is touched.
                crate::limits::save_atomically(&path, text.as_bytes())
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
                crate::limits::parse_json(text).map_err(|e| format!("malformed JSON: {e}"))
            });
        // The id of a refused line too, when it can be read (e.g. a request with a duplicate key
        // is refused, and its error still carries the id).
        let id = match &parsed {
            Ok(v) => v.get("id").cloned(),
            Err(_) => std::str::from_utf8(bytes)
                .ok()
                .and_then(|text| serde_json::from_str::<Value>(text).ok())
                .and_then(|v| v.get("id").cloned()),
        };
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
        while let Some(line) =
            crate::limits::read_line(&mut input, &mut buf, crate::limits::MAX_LINE_BYTES)?
        {
            number += 1;
            let response = match line {
                crate::limits::Line::TooLong(n) => json!({
                    "error": format!(
                        "line of {n} bytes is longer than the service reads ({} bytes)",
                        crate::limits::MAX_LINE_BYTES
                    ),
                    "line": number,
                })
                .to_string(),
                crate::limits::Line::Text(bytes) => {
                    let line = bytes.strip_suffix(b"\r").unwrap_or(&bytes);
                    if line.iter().all(u8::is_ascii_whitespace) {
                        continue;
                    }
                    self.respond(line, Some(number))
                }
            };
            writeln!(output, "{response}")?;
            output.flush()?;
        }
        Ok(())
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
