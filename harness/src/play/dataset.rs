//! The session file: JSON Lines, one [`Record`] per line, each with a `type` field.
//!
//! The first line is the [`SessionHeader`] (format [`FORMAT`], environment, the run config the
//! learner was built from, who supervised). Then, in the order they happened: an [`EpisodeRecord`]
//! per finished episode (states, the supervisor's raw inputs, executed actions, who was in control,
//! the learner's action, novelty and risk, switches, timestamps), a [`DecisionRecord`] per
//! filtered episode (the filter's report of every takeover and the admitted labels), a
//! [`RelabelRecord`] per requeried block the supervisor relabelled on a replay (format version 2)
//! and a [`RoundRecord`] per training round. The file is flushed and synced after every episode, so a
//! closed tab, a dropped connection or a killed server loses no finished episode; an episode
//! still running when the session stops is written with `partial: true` (it was never filtered,
//! and [`read_session`] keeps it apart). Numbers are written by serde_json: an `f32` reads back
//! bit for bit. docs/play.md describes every field.

use super::input::Input;
use super::PlayError;
use crate::env::EnvKind;
use crate::noise::Noise;
use crate::run::{IterationRecord, RunConfig, Thresholds};
use consistency_core::FilterStats;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// The format name in [`SessionHeader::format`]. Version 2 added [`RelabelRecord`]s (a requery
/// answered by the supervisor on a replay); [`read_session`] also reads version 1 files
/// ([`FORMAT_V1`]), which have none.
pub const FORMAT: &str = "consistency-il-play/2";

/// The first version of the format (no relabel records), still read.
pub const FORMAT_V1: &str = "consistency-il-play/1";

/// One line of a session file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
#[allow(clippy::large_enum_variant)]
#[non_exhaustive]
pub enum Record {
    /// The first line.
    Session(SessionHeader),
    /// One episode.
    Episode(EpisodeRecord),
    /// The filter's decisions on one episode's takeovers.
    Decisions(DecisionRecord),
    /// One training round.
    Round(RoundRecord),
    /// A requeried block relabelled (or declined) by the supervisor on a replay.
    Relabel(RelabelRecord),
}

/// Who supervised the session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum SupervisorRecord {
    /// A person at the page.
    Person,
    /// The scripted expert with feedback noise `noise` (drawn as a run of the header's config
    /// draws its feedback noise, `noise_scale` included).
    Robot {
        /// The noise model: Gaussian `{ sigma, p }` or a human-like model's table
        /// (`{ model, <its parameters> }`), as a run's `feedback_noise`.
        noise: Noise,
    },
}

/// The session file's first line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionHeader {
    /// [`FORMAT`].
    pub format: String,
    /// The environment.
    pub env: EnvKind,
    /// The run config the learner was bootstrapped from (method, rule, seed, demos, settings);
    /// online episode `i` has core episode id `demos + i` and environment seed
    /// `derive_seed(seed, 4, i)`, as in a run.
    pub config: RunConfig,
    /// Who supervised.
    pub supervisor: SupervisorRecord,
    /// Control steps per second.
    pub step_hz: f64,
    /// Wall-clock start, milliseconds since the Unix epoch.
    pub started_unix_ms: u64,
    /// The harness version that wrote the file.
    pub harness_version: String,
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Ended {
    /// By the task's rules (landed, crashed, ...).
    Terminated,
    /// By the time limit.
    Truncated,
    /// The supervisor reset it.
    Reset,
    /// The session stopped while it ran (a partial episode).
    Stopped,
}

/// Why control changed hands at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum SwitchKind {
    /// The learner asked for help: novelty above β_H.
    Novelty,
    /// The learner asked for help: Q below ε_H.
    Risk,
    /// The supervisor took over unasked.
    Take,
    /// Control returned by ThriftyDAgger's switch-back test (robot supervisor).
    Back,
    /// The supervisor handed back.
    HandBack,
}

/// A change of control: before step `step` runs (`Novelty`, `Risk`, `Take`) or after it
/// (`Back`, `HandBack`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SwitchEvent {
    /// Step index in the episode.
    pub step: usize,
    /// Why.
    pub kind: SwitchKind,
}

/// The learner's view at every step, as the switching rule computed it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerTrace {
    /// The ensemble's mean action, T rows.
    pub action: Vec<Vec<f32>>,
    /// Novelty (across-member variance), T.
    pub novelty: Vec<f32>,
    /// Q(s, π̄(s)), T.
    pub q: Vec<f32>,
}

/// Ground truth a robot supervisor knows and a person does not (absent for a person).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// The expert's clean action, T rows (zeros on learner steps).
    pub clean: Vec<Vec<f32>>,
    /// Whether the noise corrupted the label, T (false on learner steps).
    pub corrupted: Vec<bool>,
}

/// One episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Online episode index in the session (0, 1, ...).
    pub index: u64,
    /// The filter's episode id (`config.demos + index`).
    pub episode_id: u64,
    /// Environment seed.
    pub seed: u64,
    /// Still running when the session stopped: never filtered.
    #[serde(default)]
    pub partial: bool,
    /// How it ended.
    pub ended: Ended,
    /// Episode-level success by the environment's rule (false for a partial or reset episode).
    pub success: bool,
    /// Undiscounted return.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// Full observations o_0..o_T, T + 1 rows.
    pub obs: Vec<Vec<f32>>,
    /// Executed actions, T rows: the label on supervised steps.
    pub actions: Vec<Vec<f32>>,
    /// Whether the supervisor was in control at each step, T.
    pub supervised: Vec<bool>,
    /// The person's raw input on each supervised step (`null` on learner steps and for a robot
    /// supervisor), T.
    pub inputs: Vec<Option<Input>>,
    /// Rewards, T.
    pub rewards: Vec<f32>,
    /// When each step ran, milliseconds since the session started, T.
    pub time_ms: Vec<f64>,
    /// The learner's action, novelty and risk at each step.
    pub learner: LearnerTrace,
    /// Changes of control, in order.
    pub switches: Vec<SwitchEvent>,
    /// Robot supervisor only: clean actions and corruption flags.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<Truth>,
}

impl EpisodeRecord {
    /// Steps T.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether the episode has no steps.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Supervised steps.
    pub fn supervised_steps(&self) -> usize {
        self.supervised.iter().filter(|&&s| s).count()
    }

    /// Checks that the per-step columns agree in length (what [`read_session`] requires).
    pub fn check(&self) -> Result<(), String> {
        let t = self.len();
        let columns = [
            ("supervised", self.supervised.len()),
            ("inputs", self.inputs.len()),
            ("rewards", self.rewards.len()),
            ("time_ms", self.time_ms.len()),
            ("learner.action", self.learner.action.len()),
            ("learner.novelty", self.learner.novelty.len()),
            ("learner.q", self.learner.q.len()),
        ];
        if self.obs.len() != t + 1 {
            return Err(format!(
                "episode {}: {} observations for {t} steps (expected {})",
                self.index,
                self.obs.len(),
                t + 1
            ));
        }
        for (name, n) in columns {
            if n != t {
                return Err(format!(
                    "episode {}: {name} has {n} entries for {t} steps",
                    self.index
                ));
            }
        }
        Ok(())
    }
}

/// One admitted label.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Label {
    /// Step index in the episode.
    pub step: usize,
    /// The action that reached the learner's buffer.
    pub action: Vec<f32>,
    /// Whether the filter changed it.
    pub changed: bool,
}

/// Label counts of one episode or a session: only what is knowable without ground truth.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelCounts {
    /// Supervised steps (labels offered).
    pub offered: u64,
    /// Labels that reached the buffer.
    pub admitted: u64,
    /// Of those, labels the filter changed.
    pub changed: u64,
    /// Labels dropped (offered − admitted).
    pub dropped: u64,
}

impl LabelCounts {
    /// Adds `other` into `self`.
    pub fn add(&mut self, other: &LabelCounts) {
        self.offered += other.offered;
        self.admitted += other.admitted;
        self.changed += other.changed;
        self.dropped += other.dropped;
    }
}

/// The filter's decisions on one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord {
    /// The episode's index.
    pub index: u64,
    /// The filter's episode id.
    pub episode_id: u64,
    /// The filter's report of every supervised block, in order: start, length, the decision
    /// with its evidence (`null` for a block shorter than L, passed through), outcome and memory
    /// id (`consistency_core::BlockReport` as JSON).
    pub blocks: Vec<serde_json::Value>,
    /// The admitted labels, in step order.
    pub admitted: Vec<Label>,
    /// Counts.
    pub labels: LabelCounts,
    /// The filter's counts.
    pub filter: FilterStats,
}

/// The filter's block reports as the JSON values of [`DecisionRecord::blocks`]: each written with
/// its `f32`s in their shortest form and read back, so that a value from a session file and a
/// value computed now compare equal exactly when the reports are equal.
pub fn block_values(
    blocks: &[consistency_core::BlockReport],
) -> Result<Vec<serde_json::Value>, PlayError> {
    blocks
        .iter()
        .map(|b| {
            serde_json::to_string(b)
                .and_then(|text| serde_json::from_str(&text))
                .map_err(|e| PlayError::Config(format!("a block report as JSON: {e}")))
        })
        .collect()
}

/// A requeried block of a finished episode, replayed to the supervisor, and their new labels:
/// steps `start..start + len` of episode `index`, the recorded states shown again at the
/// session's rate, and what the supervisor commanded at each. The episode's own record keeps
/// the original labels; the filter admitted these instead (outcome `requery_answered`), or
/// dropped the block when the supervisor declined (`actions` is `None`, outcome
/// `requery_dropped`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelabelRecord {
    /// The episode's index.
    pub index: u64,
    /// The filter's episode id.
    pub episode_id: u64,
    /// The block's first step in the episode.
    pub start: usize,
    /// Its steps.
    pub len: usize,
    /// The new labels, `len` rows (`None`: declined).
    pub actions: Option<Vec<Vec<f32>>>,
    /// The person's raw input at each relabelled step (`null` for a robot), as many as labelled.
    pub inputs: Vec<Option<Input>>,
    /// When each step was labelled, ms since the session started.
    pub time_ms: Vec<f64>,
    /// Robot supervisor only: the clean actions and corruption flags of the new labels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<Truth>,
}

impl RelabelRecord {
    /// The new labels flat (`len` × A), as the filter takes them; `None` when declined or when
    /// the rows do not make `len` labels of `a_dim` values.
    pub fn labels(&self, a_dim: usize) -> Option<Vec<f32>> {
        let rows = self.actions.as_ref()?;
        (rows.len() == self.len && rows.iter().all(|r| r.len() == a_dim)).then(|| rows.concat())
    }
}

/// One training round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// The round, as a run records it (episodes, switches, the filter's counts, evaluation).
    pub round: IterationRecord,
    /// The switching thresholds after the round.
    pub thresholds: Thresholds,
    /// Labels in the learner's buffer after the round.
    pub buffer: usize,
}

/// Appends records to a session file, flushed after each.
#[derive(Debug)]
pub struct SessionWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
}

impl SessionWriter {
    /// Creates `path` (it must not exist: a session is never overwritten) and writes `header`.
    pub fn create(path: &Path, header: &SessionHeader) -> Result<Self, PlayError> {
        let io = |source| PlayError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(io)?;
        let mut w = SessionWriter {
            path: path.to_path_buf(),
            out: std::io::BufWriter::new(file),
        };
        w.write(&Record::Session(header.clone()))?;
        Ok(w)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one record and flushes it to the operating system.
    pub fn write(&mut self, record: &Record) -> Result<(), PlayError> {
        let io = |source| PlayError::Io {
            path: self.path.clone(),
            source,
        };
        serde_json::to_writer(&mut self.out, record).map_err(|e| io(e.into()))?;
        self.out.write_all(b"\n").map_err(io)?;
        self.out.flush().map_err(io)
    }

    /// Asks the operating system to put what was written on disk (after each episode).
    pub fn sync(&mut self) -> Result<(), PlayError> {
        self.out
            .get_ref()
            .sync_data()
            .map_err(|source| PlayError::Io {
                path: self.path.clone(),
                source,
            })
    }
}

/// A session file read back.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionData {
    /// The header.
    pub header: SessionHeader,
    /// Finished episodes, in order.
    pub episodes: Vec<EpisodeRecord>,
    /// Episodes still running when the session stopped (never filtered).
    pub partial: Vec<EpisodeRecord>,
    /// Decisions, in order.
    pub decisions: Vec<DecisionRecord>,
    /// Training rounds, in order.
    pub rounds: Vec<RoundRecord>,
    /// Requeried blocks relabelled (or declined) by the supervisor, in order.
    pub relabels: Vec<RelabelRecord>,
}

/// Reads a session file. A last line without its newline (a write cut short) is ignored; any
/// other line that is not a record is an error.
pub fn read_session(path: &Path) -> Result<SessionData, PlayError> {
    let io = |source| PlayError::Io {
        path: path.to_path_buf(),
        source,
    };
    let format = |line: usize, message: String| PlayError::Format {
        path: path.to_path_buf(),
        line,
        message,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut reader = std::io::BufReader::new(file);
    let (mut header, mut data) = (None, None::<SessionData>);
    let mut buf = String::new();
    let mut line = 0;
    loop {
        buf.clear();
        if reader.read_line(&mut buf).map_err(io)? == 0 {
            break;
        }
        line += 1;
        if !buf.ends_with('\n') {
            break;
        }
        let record: Record =
            serde_json::from_str(buf.trim_end()).map_err(|e| format(line, e.to_string()))?;
        match (record, data.as_mut()) {
            (Record::Session(h), None) if header.is_none() => {
                if h.format != FORMAT && h.format != FORMAT_V1 {
                    return Err(format(
                        line,
                        format!(
                            "format {:?}, expected {FORMAT:?} or {FORMAT_V1:?}",
                            h.format
                        ),
                    ));
                }
                header = Some(h.clone());
                data = Some(SessionData {
                    header: h,
                    episodes: Vec::new(),
                    partial: Vec::new(),
                    decisions: Vec::new(),
                    rounds: Vec::new(),
                    relabels: Vec::new(),
                });
            }
            (Record::Session(_), _) => return Err(format(line, "a second session header".into())),
            (_, None) => {
                return Err(format(
                    line,
                    "the first line is not a session header".into(),
                ))
            }
            (Record::Episode(e), Some(d)) => {
                e.check().map_err(|m| format(line, m))?;
                if e.partial {
                    d.partial.push(e);
                } else {
                    d.episodes.push(e);
                }
            }
            (Record::Decisions(r), Some(d)) => d.decisions.push(r),
            (Record::Round(r), Some(d)) => d.rounds.push(r),
            (Record::Relabel(r), Some(d)) => d.relabels.push(r),
        }
    }
    data.ok_or_else(|| format(1, "an empty file".into()))
}
