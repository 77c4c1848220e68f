//! The `consistency-il filter` JSON Lines protocol, so IL systems in any language can use the filter.
//!
//! One request per input line, one response per output line, in order:
//!
//! - `{"op":"insert","states":[[..],..],"actions":[[..],..],"rewards":[..],"embedding":[..]}` stores a
//!   trusted segment and answers `{"ok":true,"id":N,"memory_size":M}`.
//! - `{"op":"decide", ...same fields..., "admit":false}` decides the segment against the memory and
//!   answers `{"decision":"keep|discard|correct|requery","reason":..,"evidence":{..},"actions":[[..]]|null,
//!   "steps_changed":[..],"stored_as":N|null}`. `actions` are the resulting labels after the decision
//!   and the requery policy (`null` when dropped). With `"admit":true` an admitted segment is also
//!   stored in memory.
//! - `{"op":"stats"}` answers the memory size and the counts of decisions so far.
//!
//! `embedding` may be omitted when a built-in encoder is configured (`--encoder mean-pool`).
//! `rewards` defaults to zeros. A malformed or invalid line gets `{"error":"..."}` and the stream goes on.

use consistency_core::{
    resolve, AdmissionRule, AdmitAll, ConsistencyConfig, ConsistencyRule, CosineMemory,
    MeanPoolEncoder, NoOracle, Origin, RequeryPolicy, Segment, SegmentEncoder, SegmentMemory,
    SimilarityGate, Source,
};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};

/// Which admission rule the service applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum RuleKind {
    /// [`ConsistencyRule`], the paper's rule.
    #[default]
    Consistency,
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
}

/// Requery resolution offered by the service (asking an expert again is the caller's business: use
/// `drop` or `substitute` and re-label on your side).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ServiceRequery {
    /// Substitute the rule's proposal.
    #[default]
    Substitute,
    /// Drop requeried segments.
    Drop,
}

/// Settings of the filter service, from a TOML file and/or command-line flags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSettings {
    /// The rule.
    pub rule: RuleKind,
    /// The rule's thresholds (τ_sim is also the similarity gate's threshold).
    pub consistency: ConsistencyConfig,
    /// Built-in encoder for requests without an embedding.
    pub encoder: EncoderKind,
    /// Memory capacity (oldest-first eviction); none = unbounded.
    pub capacity: Option<usize>,
    /// Requery resolution.
    pub requery: ServiceRequery,
}

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            rule: RuleKind::Consistency,
            consistency: ConsistencyConfig::default(),
            encoder: EncoderKind::None,
            capacity: None,
            requery: ServiceRequery::Substitute,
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
    /// Parses TOML settings (unknown keys are errors).
    ///
    /// # Errors
    /// [`ServiceError::Settings`] for malformed TOML or unknown keys.
    pub fn from_toml(text: &str) -> Result<Self, ServiceError> {
        toml::from_str(text).map_err(|e| ServiceError::Settings(e.to_string()))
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
    Stats,
}

/// The filter behind the protocol: a memory created lazily at the first request (its dimension is
/// the first embedding's), a rule and counters.
pub struct FilterService {
    settings: FilterSettings,
    rule: Box<dyn AdmissionRule>,
    memory: Option<CosineMemory>,
    encoder: Option<MeanPoolEncoder>,
    counts: BTreeMap<&'static str, u64>,
    next_episode: u64,
}

impl FilterService {
    /// A service with validated settings.
    ///
    /// # Errors
    /// [`ServiceError::Core`] for thresholds out of range.
    pub fn new(settings: FilterSettings) -> Result<Self, ServiceError> {
        let rule: Box<dyn AdmissionRule> = match settings.rule {
            RuleKind::Consistency => Box::new(ConsistencyRule::new(settings.consistency)?),
            RuleKind::Similarity => Box::new(SimilarityGate::new(settings.consistency.tau_sim)?),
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
        self.next_episode += 1;
        Segment::from_rows(states, actions, &rewards, origin).map_err(|e| e.to_string())
    }

    fn embed(&mut self, seg: &Segment, given: Option<Vec<f32>>) -> Result<Vec<f32>, String> {
        if let Some(z) = given {
            return Ok(z);
        }
        match self.settings.encoder {
            EncoderKind::None => Err("request has no \"embedding\" and no built-in encoder is configured (--encoder mean-pool)".into()),
            EncoderKind::MeanPool => {
                let enc = self.encoder.get_or_insert_with(|| {
                    MeanPoolEncoder::new(seg.state_dim(), seg.action_dim()).with_action_weight(0.0).expect("0 is a valid weight")
                });
                enc.encode(seg).map_err(|e| e.to_string())
            }
        }
    }

    fn memory_for(&mut self, dim: usize) -> Result<&mut CosineMemory, String> {
        if self.memory.is_none() {
            let m = match self.settings.capacity {
                Some(c) => CosineMemory::with_capacity(dim, c),
                None => CosineMemory::new(dim),
            };
            self.memory = Some(m.map_err(|e| e.to_string())?);
        }
        Ok(self.memory.as_mut().expect("just created"))
    }

    fn handle(&mut self, line: &str) -> Result<Value, String> {
        let request: Request =
            serde_json::from_str(line).map_err(|e| format!("malformed request: {e}"))?;
        match request {
            Request::Insert {
                states,
                actions,
                rewards,
                embedding,
            } => {
                let seg = self.segment(&states, &actions, rewards)?;
                let z = self.embed(&seg, embedding)?;
                let memory = self.memory_for(z.len())?;
                let id = memory.insert(seg, &z).map_err(|e| e.to_string())?;
                Ok(json!({"ok": true, "id": id.0, "memory_size": memory.len()}))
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
                self.memory_for(z.len())?;
                let memory = self.memory.as_ref().ok_or("memory missing")?;
                let decision = self
                    .rule
                    .decide(&seg, &z, memory)
                    .map_err(|e| e.to_string())?;
                let policy = match self.settings.requery {
                    ServiceRequery::Substitute => RequeryPolicy::Substitute,
                    ServiceRequery::Drop => RequeryPolicy::Drop,
                };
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
                        let memory = self.memory_for(z.len())?;
                        Some(memory.insert(s, &z).map_err(|e| e.to_string())?.0)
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
            Request::Stats => Ok(json!({
                "memory_size": self.memory.as_ref().map_or(0, |m| m.len()),
                "decisions": self.counts,
            })),
        }
    }

    /// Answers one request line with one response line (without the newline). Never fails: errors
    /// become `{"error": "..."}`.
    pub fn handle_line(&mut self, line: &str) -> String {
        match self.handle(line) {
            Ok(v) => v.to_string(),
            Err(e) => json!({ "error": e }).to_string(),
        }
    }

    /// Serves a whole stream: every non-blank input line gets one output line, flushed at once.
    ///
    /// # Errors
    /// [`ServiceError::Io`] when reading or writing fails.
    pub fn serve(
        &mut self,
        input: impl BufRead,
        mut output: impl Write,
    ) -> Result<(), ServiceError> {
        for line in input.lines() {
            let line = line?;
            if line.trim().is_empty() {
                continue;
            }
            writeln!(output, "{}", self.handle_line(&line))?;
            output.flush()?;
        }
        Ok(())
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
