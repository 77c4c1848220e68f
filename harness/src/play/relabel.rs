//! A requeried block replayed for the supervisor to relabel (`requery = expert`).
//!
//! When the filter requeries a block of a finished episode, the learner waits for new labels
//! ([`LearnerEvent::Requery`](super::learner::LearnerEvent::Requery)). The session then holds the
//! live episode still and replays the block: a second environment is reset with the episode's
//! seed and driven by its recorded actions up to the block's start, then shows the recorded
//! states one per tick, at the session's rate. At each shown state the supervisor's command is
//! the new label of that step: a person's held keys or gamepad (mapped as in the live episode),
//! or the robot supervisor's noisy expert action. A person first sees the block's first state and
//! starts the replay with `T` or a control key, or declines with `H` (the block is dropped). The
//! labels go back to the learner and into the session file as a
//! [`RelabelRecord`]; the episode's record keeps the originals.

use super::dataset::{EpisodeRecord, RelabelRecord, Truth};
use super::input::{action_of, Command, Input};
use super::learner::RelabelRequest;
use super::scene::PlayEnv;
use super::session::{Control, Frame, LearnerView, RelabelView, Session};
use super::PlayError;
use crate::env::EnvKind;
use crate::run::RunConfig;

/// A block being replayed and relabelled.
pub struct Relabelling {
    request: RelabelRequest,
    kind: EnvKind,
    env: PlayEnv,
    person: bool,
    /// The recorded full observations o_start .. o_{start+len−1}.
    obs: Vec<Vec<f32>>,
    /// The observation before the block, o_{start−1} (`None` when the block starts the episode).
    before: Option<Vec<f32>>,
    /// The recorded (original) actions of the block.
    originals: Vec<Vec<f32>>,
    /// The learner's recorded view at each step of the block.
    learner: Vec<LearnerView>,
    waiting: bool,
    declined: bool,
    input: Input,
    received: u64,
    ack: u64,
    /// Whether every state the replay environment reached equals the recorded one.
    exact: bool,
    labels: Vec<Vec<f32>>,
    inputs: Vec<Option<Input>>,
    time_ms: Vec<f64>,
    truth: Option<Truth>,
}

impl std::fmt::Debug for Relabelling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Relabelling")
            .field("episode", &self.request.index)
            .field("start", &self.request.start)
            .field("len", &self.request.len)
            .field("done", &self.labels.len())
            .finish_non_exhaustive()
    }
}

impl Relabelling {
    /// The replay of `request`'s block of the recorded `episode` (with its observations), in an
    /// environment built as the session's from `config`; `person`: a person relabels (the replay
    /// waits for them to start it), else the robot supervisor (it starts at once).
    pub fn start(
        request: RelabelRequest,
        episode: &EpisodeRecord,
        config: &RunConfig,
        person: bool,
    ) -> Result<Self, PlayError> {
        let (start, len) = (request.start, request.len);
        if len == 0 || start + len > episode.len() || episode.obs.len() != episode.len() + 1 {
            return Err(PlayError::Config(format!(
                "requery of steps {start}..{} outside episode {} ({} steps, {} observations)",
                start + len,
                episode.index,
                episode.len(),
                episode.obs.len()
            )));
        }
        let mut env = PlayEnv::for_config(config)?;
        let first = env.env_mut().reset(episode.seed);
        let mut exact = first == episode.obs[0];
        for t in 0..start {
            let step = env.env_mut().step(&episode.actions[t])?;
            exact &= step.obs == episode.obs[t + 1];
        }
        let block = start..start + len;
        let learner = block
            .clone()
            .map(|t| LearnerView {
                action: episode.learner.action[t].clone(),
                novelty: episode.learner.novelty[t],
                q: episode.learner.q[t],
            })
            .collect();
        Ok(Relabelling {
            kind: config.env,
            env,
            person,
            obs: episode.obs[block.clone()].to_vec(),
            before: start.checked_sub(1).map(|t| episode.obs[t].clone()),
            originals: episode.actions[block].to_vec(),
            learner,
            waiting: person,
            declined: false,
            input: Input::default(),
            received: 0,
            ack: 0,
            exact,
            labels: Vec::new(),
            inputs: Vec::new(),
            time_ms: Vec::new(),
            truth: (!person).then(Truth::default),
            request,
        })
    }

    /// Whether the replay environment has reproduced every recorded state so far (the scene
    /// shown is the recorded one).
    pub fn exact(&self) -> bool {
        self.exact
    }

    /// Takes a person's command: held input (recorded with the next label; a control key also
    /// starts the replay), `Take` starts it, `HandBack` declines the block. A robot's replay
    /// takes no commands.
    pub fn command(&mut self, command: &Command) {
        if !self.person {
            return;
        }
        self.received = self.received.max(command.seq());
        match command {
            Command::Input { input, .. } => {
                if !input.keys.is_empty() || input.axes.iter().any(|a| a.abs() > 0.15) {
                    self.waiting = false;
                }
                self.input = input.clone();
            }
            Command::Take { .. } => self.waiting = false,
            Command::HandBack { .. } => self.declined = true,
            _ => {}
        }
    }

    /// One tick of the replay: labels the state shown with the supervisor's command and moves to
    /// the next recorded state (nothing while a person has not started it). Returns whether the
    /// replay is over (every step labelled, or declined).
    pub fn tick(&mut self, session: &mut Session) -> Result<bool, PlayError> {
        if self.declined {
            return Ok(true);
        }
        if self.waiting {
            return Ok(false);
        }
        let i = self.labels.len();
        let prev = match i.checked_sub(1) {
            Some(p) => Some(self.obs[p].as_slice()),
            None => self.before.as_deref(),
        };
        let robot = Some(self.learner[i].action.as_slice());
        let (label, input) = match session.robot_label(&self.obs[i], prev, robot) {
            Some(robot) => {
                let l = robot?;
                if let Some(tr) = self.truth.as_mut() {
                    tr.clean.push(l.clean);
                    tr.corrupted.push(l.corrupted);
                }
                (l.action, None)
            }
            None => (action_of(self.kind, &self.input), Some(self.input.clone())),
        };
        self.labels.push(label);
        self.inputs.push(input);
        self.time_ms.push(session.elapsed_ms());
        self.ack = self.received;
        if self.labels.len() < self.request.len {
            let step = self.env.env_mut().step(&self.originals[i])?;
            self.exact &= step.obs == self.obs[i + 1];
        }
        Ok(self.labels.len() == self.request.len)
    }

    /// The frame of the replay: the recorded state about to be labelled (the last one once every
    /// step is), with the learner's recorded view and the original label.
    pub fn frame(&self, session: &Session) -> Frame {
        let i = self.labels.len().min(self.request.len - 1);
        let mut f = session.frame();
        f.episode = self.request.index;
        f.step = self.request.start + i;
        f.control = Control::Relabel;
        f.asking = None;
        f.scene = self.env.scene(&self.obs[i]);
        f.action = self.labels.last().cloned().unwrap_or_default();
        f.learner = self.learner[i].clone();
        f.ack = self.ack;
        f.episode_return = 0.0;
        f.supervised = self.labels.len();
        f.relabel = Some(RelabelView {
            episode: self.request.index,
            start: self.request.start,
            len: self.request.len,
            done: self.labels.len(),
            waiting: self.waiting,
            original: self.originals[i].clone(),
        });
        f
    }

    /// Ends the replay: the record for the session file, and the answer sent to the learner
    /// (`None` when declined).
    pub fn finish(self) -> RelabelRecord {
        let complete = !self.declined && self.labels.len() == self.request.len;
        let answer = complete.then(|| self.labels.concat());
        // The learner may have stopped; then nobody waits for the answer.
        let _ = self.request.reply.send(answer);
        RelabelRecord {
            index: self.request.index,
            episode_id: self.request.episode_id,
            start: self.request.start,
            len: self.request.len,
            actions: complete.then_some(self.labels),
            inputs: self.inputs,
            time_ms: self.time_ms,
            truth: self.truth,
        }
    }
}
