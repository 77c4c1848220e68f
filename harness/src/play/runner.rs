//! A session with its learner and its dataset: what a clock (the web server, a test, the bench)
//! drives, one [`Runner::tick`] per control step.

use super::dataset::{
    DecisionRecord, EpisodeRecord, LabelCounts, Record, RoundRecord, SessionHeader, SessionWriter,
    SupervisorRecord, FORMAT,
};
use super::input::{Command, RobotSupervisor, Supervisor};
use super::learner::{Learner, LearnerEvent};
use super::relabel::Relabelling;
use super::session::{Frame, Session};
use super::PlayError;
use crate::noise::Noise;
use crate::run::RunConfig;
use consistency_core::FilterStats;
use serde::Serialize;
use std::path::PathBuf;

/// How to start a session.
#[derive(Debug, Clone)]
pub struct RunnerConfig {
    /// The learner's run config (method, rule, seed, demos, profile, settings).
    pub config: RunConfig,
    /// `None`: a person; `Some(noise)`: the robot supervisor with this feedback noise, drawn as
    /// a run of `config` draws its feedback noise ([`RobotSupervisor`]).
    pub robot: Option<Noise>,
    /// The session file (must not exist).
    pub out: PathBuf,
    /// Wait for the learner after every episode (filtering, and retraining when a round ends)
    /// before the next one starts: the same session every time for a robot supervisor (tests);
    /// a person's session runs with `false`, training in the background.
    pub synchronous: bool,
}

/// One step of a takeover as the page shows it: the supervisor's action beside the admitted
/// one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepView {
    /// Step index in the episode.
    pub step: usize,
    /// The supervisor's action.
    pub supervisor: Vec<f32>,
    /// The admitted action (`None`: dropped).
    pub admitted: Option<Vec<f32>>,
    /// Whether the filter changed it.
    pub changed: bool,
}

/// The filter's decisions on one episode, for the page.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DecisionView {
    /// The episode.
    pub index: u64,
    /// How it ended and its return.
    pub ended: super::dataset::Ended,
    /// Success.
    pub success: bool,
    /// The return.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// Label counts.
    pub labels: LabelCounts,
    /// The filter's counts.
    pub filter: FilterStats,
    /// The block reports (decision, evidence, outcome), as in the dataset.
    pub blocks: Vec<serde_json::Value>,
    /// Every supervised step.
    pub steps: Vec<StepView>,
}

/// A message for the page.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Message {
    /// The state after a step.
    Frame(Frame),
    /// An episode ended (before its filtering).
    Episode {
        /// The episode.
        index: u64,
        /// Supervised steps.
        supervised: usize,
        /// Steps.
        steps: usize,
        /// The return.
        #[serde(rename = "return")]
        episode_return: f64,
        /// Success.
        success: bool,
    },
    /// The filter's decisions on an episode.
    Decisions(DecisionView),
    /// A training round ended.
    Round(RoundRecord),
    /// The learner's state.
    Status {
        /// `training` (the bootstrap), `ready`, `retraining`, or `failed: ...`.
        learner: String,
    },
}

/// Session totals.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Totals {
    /// Finished episodes.
    pub episodes: u64,
    /// Filtered episodes.
    pub filtered: u64,
    /// Label counts.
    pub labels: LabelCounts,
    /// The filter's counts.
    pub filter: FilterStats,
    /// Rounds trained.
    pub rounds: u64,
}

/// A session, its learner and its dataset.
pub struct Runner {
    session: Session,
    learner: Learner,
    writer: SessionWriter,
    header: SessionHeader,
    synchronous: bool,
    /// Finished episodes waiting for their decisions (for the page's view and replays).
    waiting: Vec<EpisodeRecord>,
    /// Episodes handed to the learner and not filtered yet.
    outstanding: usize,
    /// A round's end announced and not reported yet.
    round_pending: bool,
    /// A requeried block being replayed for the supervisor.
    relabel: Option<Relabelling>,
    config: RunConfig,
    totals: Totals,
    learner_state: String,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("session", &self.session)
            .field("out", &self.writer.path())
            .finish_non_exhaustive()
    }
}

fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

impl Runner {
    /// Starts the learner, waits for its bootstrap (demos, BC, critic: seconds to minutes by
    /// profile), writes the session header and starts the first episode. A robot supervisor's
    /// noise is checked first, before the bootstrap.
    pub fn start(rc: RunnerConfig) -> Result<Self, PlayError> {
        let kind = rc.config.env;
        let (supervisor, record) = match rc.robot {
            None => (Supervisor::Person, SupervisorRecord::Person),
            Some(noise) => (
                Supervisor::Robot(Box::new(RobotSupervisor::new(
                    &rc.config.resolve()?,
                    noise,
                )?)),
                SupervisorRecord::Robot { noise },
            ),
        };
        let learner = Learner::start(rc.config.clone())?;
        let (snapshot, segment_len) = match learner.wait_event() {
            Some(LearnerEvent::Ready {
                snapshot,
                segment_len,
                ..
            }) => (snapshot, segment_len),
            Some(LearnerEvent::Failed(e)) => return Err(PlayError::Learner(e)),
            _ => {
                return Err(PlayError::Learner(
                    "the learner stopped during bootstrap".into(),
                ))
            }
        };
        let header = SessionHeader {
            format: FORMAT.into(),
            env: kind,
            config: rc.config.clone(),
            supervisor: record,
            step_hz: super::step_hz(kind),
            started_unix_ms: unix_ms(),
            harness_version: env!("CARGO_PKG_VERSION").into(),
        };
        let writer = SessionWriter::create(&rc.out, &header)?;
        let session = Session::new(rc.config.clone(), snapshot, supervisor, segment_len)?;
        Ok(Runner {
            session,
            learner,
            writer,
            header,
            synchronous: rc.synchronous,
            waiting: Vec::new(),
            outstanding: 0,
            round_pending: false,
            relabel: None,
            config: rc.config,
            totals: Totals::default(),
            learner_state: "ready".into(),
        })
    }

    /// The session file's header.
    pub fn header(&self) -> &SessionHeader {
        &self.header
    }

    /// The session file.
    pub fn path(&self) -> &std::path::Path {
        self.writer.path()
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Totals so far.
    pub fn totals(&self) -> Totals {
        self.totals
    }

    /// The learner's state (`ready`, `retraining`, `failed: ...`).
    pub fn learner_state(&self) -> &str {
        &self.learner_state
    }

    /// Passes a supervisor's command to the session, or to the replay of a requeried block
    /// while one runs (the held input still reaches the session).
    pub fn command(&mut self, command: Command) {
        match self.relabel.as_mut() {
            Some(r) => {
                if let Command::Input { input, .. } = &command {
                    self.session.hold(input.clone());
                }
                r.command(&command);
            }
            None => self.session.command(command),
        }
    }

    /// Whether the learner has filtered every finished episode, retrained after every round
    /// that ended, and no requeried block waits for its replay.
    pub fn settled(&self) -> bool {
        self.outstanding == 0 && !self.round_pending && self.relabel.is_none()
    }

    /// Whether a requeried block is being replayed for the supervisor.
    pub fn relabelling(&self) -> bool {
        self.relabel.is_some()
    }

    /// The current frame (the replay's while a requeried block is replayed).
    pub fn frame(&self) -> Frame {
        match &self.relabel {
            Some(r) => r.frame(&self.session),
            None => self.session.frame(),
        }
    }

    /// Handles one learner event.
    fn handle(&mut self, event: LearnerEvent, out: &mut Vec<Message>) -> Result<(), PlayError> {
        match event {
            LearnerEvent::Filtered {
                decisions,
                thresholds,
                round_follows: r,
            } => {
                self.outstanding = self.outstanding.saturating_sub(1);
                self.round_pending |= r;
                self.session.update_thresholds(thresholds);
                self.writer.write(&Record::Decisions(decisions.clone()))?;
                self.totals.filtered += 1;
                self.totals.labels.add(&decisions.labels);
                self.totals.filter.add(&decisions.filter);
                if r {
                    self.learner_state = "retraining".into();
                    out.push(Message::Status {
                        learner: self.learner_state.clone(),
                    });
                }
                if let Some(pos) = self.waiting.iter().position(|e| e.index == decisions.index) {
                    let ep = self.waiting.remove(pos);
                    out.push(Message::Decisions(view(&ep, decisions)));
                }
            }
            LearnerEvent::Round { record, snapshot } => {
                self.round_pending = false;
                self.session.update(snapshot);
                self.writer.write(&Record::Round(record.clone()))?;
                self.writer.sync()?;
                self.totals.rounds += 1;
                self.learner_state = "ready".into();
                out.push(Message::Round(record));
                out.push(Message::Status {
                    learner: self.learner_state.clone(),
                });
            }
            LearnerEvent::Requery(request) => {
                let person = self.header.supervisor == SupervisorRecord::Person;
                // Without its episode (never the case) the request is dropped: declined.
                if let Some(ep) = self.waiting.iter().find(|e| e.index == request.index) {
                    self.relabel = Some(Relabelling::start(request, ep, &self.config, person)?);
                }
            }
            LearnerEvent::Ready { .. } => {}
            LearnerEvent::Failed(e) => {
                self.learner_state = format!("failed: {e}");
                return Err(PlayError::Learner(e));
            }
        }
        Ok(())
    }

    /// Handles the learner's events that have arrived.
    pub fn poll(&mut self) -> Result<Vec<Message>, PlayError> {
        let mut out = Vec::new();
        while let Some(e) = self.learner.try_event() {
            self.handle(e, &mut out)?;
        }
        Ok(out)
    }

    /// One control step: the learner's events, then the session's step; a finished episode is
    /// written (flushed and synced) and handed to the learner. While a requeried block is
    /// replayed, the tick is one step of the replay instead (the live episode holds still).
    /// Returns the messages for the page, the frame last.
    pub fn tick(&mut self) -> Result<Vec<Message>, PlayError> {
        let replaying = self.relabel.is_some();
        let mut out = self.poll()?;
        if self.synchronous && self.relabel.is_none() {
            self.settle(&mut out)?;
        }
        if let Some(r) = self.relabel.as_mut() {
            // A replay that starts now shows its first state first.
            let done = replaying && r.tick(&mut self.session)?;
            out.push(Message::Frame(r.frame(&self.session)));
            if done {
                if let Some(r) = self.relabel.take() {
                    let record = r.finish();
                    self.writer.write(&Record::Relabel(record))?;
                    self.writer.sync()?;
                }
            }
            return Ok(out);
        }
        let tick = self.session.tick()?;
        if let Some(finished) = tick.finished {
            let record = &finished.record;
            self.writer.write(&Record::Episode(record.clone()))?;
            self.writer.sync()?;
            self.totals.episodes += 1;
            out.push(Message::Episode {
                index: record.index,
                supervised: record.supervised_steps(),
                steps: record.len(),
                episode_return: record.episode_return,
                success: record.success,
            });
            self.waiting.push(record.clone());
            self.outstanding += 1;
            self.learner.send(finished)?;
            if self.synchronous {
                self.settle(&mut out)?;
            }
        }
        out.push(Message::Frame(self.frame()));
        Ok(out)
    }

    /// Waits for the learner to filter every episode sent (and to retrain when a round ended),
    /// or until it asks for a requeried block's new labels (the replay runs on the next ticks).
    fn settle(&mut self, out: &mut Vec<Message>) -> Result<(), PlayError> {
        while (self.outstanding > 0 || self.round_pending) && self.relabel.is_none() {
            let e = self
                .learner
                .wait_event()
                .ok_or_else(|| PlayError::Learner("the learner stopped".into()))?;
            self.handle(e, out)?;
        }
        Ok(())
    }

    /// Stops: the running episode is written as partial, the learner filters every finished
    /// episode it has (their decisions are written) and stops. Returns the totals.
    pub fn stop(mut self) -> Result<Totals, PlayError> {
        // A replay still running is declined (no record: a replay declines it too).
        self.relabel = None;
        let partial = self.session.partial();
        if !partial.is_empty() {
            self.writer.write(&Record::Episode(partial))?;
        }
        let Runner {
            learner,
            mut writer,
            mut totals,
            ..
        } = self;
        for e in learner.finish() {
            match e {
                LearnerEvent::Filtered { decisions, .. } => {
                    totals.filtered += 1;
                    totals.labels.add(&decisions.labels);
                    totals.filter.add(&decisions.filter);
                    writer.write(&Record::Decisions(decisions))?;
                }
                LearnerEvent::Round { record, .. } => {
                    totals.rounds += 1;
                    writer.write(&Record::Round(record))?;
                }
                LearnerEvent::Failed(e) => return Err(PlayError::Learner(e)),
                _ => {}
            }
        }
        writer.sync()?;
        Ok(totals)
    }
}

/// The page's view of `decisions` on episode `ep`.
fn view(ep: &EpisodeRecord, decisions: DecisionRecord) -> DecisionView {
    let mut admitted = decisions.admitted.iter().peekable();
    let mut steps = Vec::new();
    for (t, (&sup, action)) in ep.supervised.iter().zip(&ep.actions).enumerate() {
        if !sup {
            continue;
        }
        while admitted.peek().is_some_and(|l| l.step < t) {
            admitted.next();
        }
        let label = admitted.peek().filter(|l| l.step == t);
        steps.push(StepView {
            step: t,
            supervisor: action.clone(),
            admitted: label.map(|l| l.action.clone()),
            changed: label.is_some_and(|l| l.changed),
        });
    }
    DecisionView {
        index: ep.index,
        ended: ep.ended,
        success: ep.success,
        episode_return: ep.episode_return,
        labels: decisions.labels,
        filter: decisions.filter,
        blocks: decisions.blocks,
        steps,
    }
}
