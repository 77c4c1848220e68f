//! The live session: one environment stepped under ThriftyDAgger's switching, one step per
//! [`Session::tick`], with a person or a robot supervisor.
//!
//! In learner control, each step computes the learner's action, novelty and Q(s, π̄(s)); the
//! learner asks for help when novelty > β_H (novelty switch) or else Q < ε_H (risk switch), as in
//! `consistency-il run`. A robot supervisor answers at once; for a person the environment holds
//! still (frames keep coming, with `control: "asking"`) until their first command, so nobody has to
//! react within one 20 ms step. The supervisor's action is executed and recorded as the label; a
//! person hands back with [`Command::HandBack`], the robot supervisor by the switch-back test
//! (after at least L steps, ‖π̄(s) − label‖² < β_R and Q > ε_R). A person may also take over unasked
//! ([`Command::Take`]) and end the episode ([`Command::Reset`]).

use super::dataset::{Ended, EpisodeRecord, LearnerTrace, SwitchEvent, SwitchKind, Truth};
use super::input::{action_of, Command, Input, Supervisor};
use super::scene::{PlayEnv, Scene};
use super::PlayError;
use crate::env::{EnvKind, Step};
use crate::models::{EnsemblePolicy, TwinCritic};
use crate::run::{derive_seed, Rollout, RunConfig, SwitchLog, Thresholds};
use serde::Serialize;
use std::time::Instant;

/// What the session acts with: copies of the learner's policy and critic and the thresholds.
#[derive(Debug)]
pub struct Snapshot {
    /// The policy.
    pub policy: EnsemblePolicy,
    /// The risk critic.
    pub critic: TwinCritic,
    /// The switching thresholds.
    pub thresholds: Thresholds,
}

/// Who is in control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    /// The learner.
    Learner,
    /// The learner asked for help and waits for the person.
    Asking,
    /// The supervisor.
    Supervisor,
    /// A requeried block of a finished episode is replayed for the supervisor to relabel (the
    /// live episode holds still).
    Relabel,
}

/// The learner's view of the current step.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LearnerView {
    /// The ensemble's mean action.
    pub action: Vec<f32>,
    /// Novelty.
    pub novelty: f32,
    /// Q(s, π̄(s)).
    pub q: f32,
}

/// One frame for the page: the state after the latest step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Milliseconds since the session started.
    pub t_ms: f64,
    /// Episode index.
    pub episode: u64,
    /// Steps taken in the episode.
    pub step: usize,
    /// Who is in control.
    pub control: Control,
    /// Why the learner asked for help, while it asks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub asking: Option<SwitchKind>,
    /// The scene.
    pub scene: Scene,
    /// The action executed at the latest step.
    pub action: Vec<f32>,
    /// The learner at the latest step.
    pub learner: LearnerView,
    /// The thresholds in use.
    pub thresholds: Thresholds,
    /// The highest command `seq` a step has used.
    pub ack: u64,
    /// Return so far.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// Supervised steps so far in the episode.
    pub supervised: usize,
    /// While a requeried block is replayed ([`Control::Relabel`]): which, and how far.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relabel: Option<RelabelView>,
}

/// The replay of a requeried block, for the page.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RelabelView {
    /// The episode.
    pub episode: u64,
    /// The block's first step.
    pub start: usize,
    /// Its steps.
    pub len: usize,
    /// Steps relabelled so far.
    pub done: usize,
    /// Whether the replay waits for the person to start it.
    pub waiting: bool,
    /// The original label at the step shown.
    pub original: Vec<f32>,
}

/// A finished (or stopped) episode: its record, and the rollout and switching statistics the
/// learner takes.
#[derive(Debug)]
pub struct Finished {
    /// The dataset record.
    pub record: EpisodeRecord,
    /// The same episode as the learning loop's rollout ([`rollout_of`] of the record).
    pub rollout: Rollout,
    /// Switching statistics for the threshold refits.
    pub(crate) log: SwitchLog,
}

/// What one tick did.
#[derive(Debug)]
pub struct Tick {
    /// Whether the environment stepped (false while the learner waits for a person).
    pub stepped: bool,
    /// An episode that ended at this tick.
    pub finished: Option<Finished>,
}

struct Running {
    record: EpisodeRecord,
    log: SwitchLog,
    takeover: usize,
    /// The learner's view of the step about to run, once computed.
    pending: Option<LearnerView>,
    last_step: Option<Step>,
}

/// The live session.
pub struct Session {
    kind: EnvKind,
    env: PlayEnv,
    config: RunConfig,
    bounds: (Vec<f32>, Vec<f32>),
    s_dim: usize,
    snapshot: Snapshot,
    next: Option<Snapshot>,
    min_takeover: usize,
    supervisor: Supervisor,
    control: Control,
    asking: Option<SwitchKind>,
    input: Input,
    take: bool,
    hand_back: bool,
    reset: bool,
    received: u64,
    ack: u64,
    ep: Running,
    clock: Instant,
    /// Thresholds refitted after an episode, installed at the next one.
    pending_thresholds: Option<Thresholds>,
    /// The learner's view at the latest step (for frames).
    last_view: LearnerView,
    /// An episode ended; the next starts at the next tick.
    between: bool,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("kind", &self.kind)
            .field("episode", &self.ep.record.index)
            .field("control", &self.control)
            .finish_non_exhaustive()
    }
}

impl Session {
    /// A session of `config.env` acting with `snapshot`, supervised by `supervisor`; L (the
    /// minimum takeover before the robot's switch-back test) is `min_takeover`. The first episode
    /// starts now.
    pub fn new(
        config: RunConfig,
        snapshot: Snapshot,
        supervisor: Supervisor,
        min_takeover: usize,
    ) -> Result<Self, PlayError> {
        let kind = config.env;
        let env = PlayEnv::for_config(&config)?;
        let bounds = env.env().action_bounds();
        let s_dim = env.env().policy_obs_dim();
        let mut s = Session {
            kind,
            env,
            config,
            bounds,
            s_dim,
            snapshot,
            next: None,
            min_takeover: min_takeover.max(1),
            supervisor,
            control: Control::Learner,
            asking: None,
            input: Input::default(),
            take: false,
            hand_back: false,
            reset: false,
            received: 0,
            ack: 0,
            ep: Running {
                record: empty_record(0, 0, 0),
                log: SwitchLog::default(),
                takeover: 0,
                pending: None,
                last_step: None,
            },
            clock: Instant::now(),
            pending_thresholds: None,
            last_view: LearnerView::default(),
            between: false,
        };
        s.start_episode(0);
        Ok(s)
    }

    /// The environment.
    pub fn kind(&self) -> EnvKind {
        self.kind
    }

    /// Who is in control.
    pub fn control(&self) -> Control {
        self.control
    }

    /// The running episode's index.
    pub fn episode_index(&self) -> u64 {
        self.ep.record.index
    }

    /// The thresholds in use.
    pub fn thresholds(&self) -> Thresholds {
        self.snapshot.thresholds
    }

    /// Installs a newer policy, critic and thresholds from the next episode on.
    pub fn update(&mut self, snapshot: Snapshot) {
        self.next = Some(snapshot);
    }

    /// Installs newer thresholds from the next episode on (keeping the policy and critic of the
    /// pending update, if any).
    pub fn update_thresholds(&mut self, thresholds: Thresholds) {
        match self.next.as_mut() {
            Some(next) => next.thresholds = thresholds,
            None => self.pending_thresholds = Some(thresholds),
        }
    }

    /// The robot supervisor's label at full observation `obs` (`None` for a person): what it
    /// answers when a requeried block is replayed, a fresh one-step takeover as a run's requery
    /// is. `prev` is the observation before `obs` in the episode, `robot` the learner's recorded
    /// action at `obs`.
    pub fn robot_label(
        &mut self,
        obs: &[f32],
        prev: Option<&[f32]>,
        robot: Option<&[f32]>,
    ) -> Option<Result<super::input::RobotLabel, PlayError>> {
        match &mut self.supervisor {
            Supervisor::Robot(supervisor) => {
                supervisor.start_takeover();
                Some(supervisor.label(obs, prev, robot, (&self.bounds.0, &self.bounds.1)))
            }
            Supervisor::Person => None,
        }
    }

    /// Milliseconds since the session started.
    pub fn elapsed_ms(&self) -> f64 {
        self.clock.elapsed().as_secs_f64() * 1e3
    }

    /// Keeps the person's held `input` (while a replay takes the commands) without answering a
    /// request for help.
    pub fn hold(&mut self, input: Input) {
        self.input = input;
    }

    /// Applies a supervisor's command (it takes effect at the next tick). Any command answers a
    /// request for help.
    pub fn command(&mut self, command: Command) {
        self.received = self.received.max(command.seq());
        if self.control == Control::Asking {
            self.take = true;
        }
        match command {
            Command::Input { input, .. } => self.input = input,
            Command::Take { .. } => self.take = true,
            Command::HandBack { .. } => self.hand_back = true,
            Command::Reset { .. } => self.reset = true,
        }
    }

    fn start_episode(&mut self, index: u64) {
        if let Some(next) = self.next.take() {
            self.snapshot = next;
        }
        if let Some(t) = self.pending_thresholds.take() {
            self.snapshot.thresholds = t;
        }
        let seed = derive_seed(self.config.seed, crate::run::stream::ONLINE_ENV, index);
        let obs = self.env.env_mut().reset(seed);
        let mut record = empty_record(index, self.config.demos as u64 + index, seed);
        record.obs.push(obs);
        if matches!(self.supervisor, Supervisor::Robot(_)) {
            record.truth = Some(Truth::default());
        }
        self.ep = Running {
            record,
            log: SwitchLog::default(),
            takeover: 0,
            pending: None,
            last_step: None,
        };
        self.control = Control::Learner;
        self.asking = None;
        self.take = false;
        self.hand_back = false;
    }

    fn obs(&self) -> &[f32] {
        self.ep.record.obs.last().map(Vec::as_slice).unwrap_or(&[])
    }

    /// One control step (or, while the learner waits for a person, none). The episode after a
    /// finished one starts at the next tick, with the updates installed by then.
    pub fn tick(&mut self) -> Result<Tick, PlayError> {
        if std::mem::take(&mut self.between) {
            self.start_episode(self.ep.record.index);
        }
        if std::mem::take(&mut self.reset) && !self.ep.record.is_empty() {
            return Ok(Tick {
                stepped: false,
                finished: Some(self.finish(Ended::Reset)?),
            });
        }
        let t = self.ep.record.len();
        if self.ep.pending.is_none() {
            let s = self.obs().get(..self.s_dim).unwrap_or(&[]).to_vec();
            let (action, novelty) = self.snapshot.policy.act(&s)?;
            let q = self.snapshot.critic.q(&s, &action)?;
            self.ep.pending = Some(LearnerView { action, novelty, q });
            if self.control == Control::Learner {
                self.ep.log.robot_novelty.push(novelty);
                self.ep.log.robot_q.push(q);
                let th = self.snapshot.thresholds;
                let switch = if std::mem::take(&mut self.take) {
                    Some(SwitchKind::Take)
                } else if novelty > th.beta_h {
                    self.ep.log.switches.novelty += 1;
                    Some(SwitchKind::Novelty)
                } else if q < th.eps_h {
                    self.ep.log.switches.risk += 1;
                    Some(SwitchKind::Risk)
                } else {
                    None
                };
                if let Some(kind) = switch {
                    self.ep.record.switches.push(SwitchEvent { step: t, kind });
                    self.ep.takeover = 0;
                    self.control = match (&self.supervisor, kind) {
                        (Supervisor::Person, SwitchKind::Novelty | SwitchKind::Risk) => {
                            self.asking = Some(kind);
                            Control::Asking
                        }
                        _ => Control::Supervisor,
                    };
                }
            }
        }
        if self.control == Control::Asking {
            if !std::mem::take(&mut self.take) {
                return Ok(Tick {
                    stepped: false,
                    finished: None,
                });
            }
            self.control = Control::Supervisor;
            self.asking = None;
        }
        self.hand_back &= self.control == Control::Supervisor;
        self.take = false;
        let view = self.ep.pending.take().unwrap_or_default();
        let supervised = self.control == Control::Supervisor;
        let (action, input, truth) = match (&mut self.supervisor, supervised) {
            (_, false) => (view.action.clone(), None, None),
            (Supervisor::Person, true) => (
                action_of(self.kind, &self.input),
                Some(self.input.clone()),
                None,
            ),
            (Supervisor::Robot(robot), true) => {
                // A run's switching episode: the first step of a takeover starts its noise
                // process; the previous observation and the learner's action are the references.
                if self.ep.takeover == 0 {
                    robot.start_takeover();
                }
                let obs = &self.ep.record.obs;
                let prev = obs.len().checked_sub(2).map(|i| obs[i].as_slice());
                let now = obs.last().map(Vec::as_slice).unwrap_or(&[]);
                let bounds = (self.bounds.0.as_slice(), self.bounds.1.as_slice());
                let l = robot.label(now, prev, Some(&view.action), bounds)?;
                (l.action, None, Some((l.clean, l.corrupted)))
            }
        };
        let step = self.env.env_mut().step(&action)?;
        self.ack = self.received;
        let r = &mut self.ep.record;
        if let Some(tr) = r.truth.as_mut() {
            let (clean, corrupted) = truth.unwrap_or((vec![0.0; action.len()], false));
            tr.clean.push(clean);
            tr.corrupted.push(corrupted);
        }
        r.actions.push(action.clone());
        r.supervised.push(supervised);
        r.inputs.push(input);
        r.rewards.push(step.reward);
        r.episode_return += f64::from(step.reward);
        r.time_ms.push(self.clock.elapsed().as_secs_f64() * 1e3);
        r.learner.action.push(view.action.clone());
        r.learner.novelty.push(view.novelty);
        r.learner.q.push(view.q);
        r.obs.push(step.obs.clone());
        let done = step.terminated || step.truncated;
        let th = self.snapshot.thresholds;
        if supervised {
            self.ep.log.expert_steps += 1;
            self.ep.takeover += 1;
            let back = match self.supervisor {
                Supervisor::Person => {
                    std::mem::take(&mut self.hand_back).then_some(SwitchKind::HandBack)
                }
                Supervisor::Robot(_) => {
                    let gap: f32 = view
                        .action
                        .iter()
                        .zip(&action)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum();
                    (self.ep.takeover >= self.min_takeover && gap < th.beta_r && view.q > th.eps_r)
                        .then_some(SwitchKind::Back)
                }
            };
            if let Some(kind) = back {
                self.ep.log.switches.back += 1;
                r.switches.push(SwitchEvent { step: t, kind });
                self.control = Control::Learner;
            }
        } else {
            self.ep.log.robot_steps += 1;
        }
        self.ep.last_step = Some(step.clone());
        self.ep.pending = None;
        self.last_view = view;
        let finished = if done {
            Some(self.finish(if step.terminated {
                Ended::Terminated
            } else {
                Ended::Truncated
            })?)
        } else {
            None
        };
        Ok(Tick {
            stepped: true,
            finished,
        })
    }

    /// Ends the running episode as `ended` and starts the next one.
    fn finish(&mut self, ended: Ended) -> Result<Finished, PlayError> {
        let next = self.ep.record.index + 1;
        // Until the next tick starts episode `next`, the frame shows the last state.
        let mut waiting = empty_record(next, 0, 0);
        waiting.obs.push(self.obs().to_vec());
        let mut record = std::mem::replace(&mut self.ep.record, waiting);
        let log = std::mem::take(&mut self.ep.log);
        record.ended = ended;
        record.success = match (&self.ep.last_step, ended) {
            (Some(last), Ended::Terminated | Ended::Truncated) => {
                self.env.env().episode_success(record.episode_return, last)
            }
            _ => false,
        };
        let rollout = rollout_of(&record, self.s_dim)?;
        self.between = true;
        self.control = Control::Learner;
        self.asking = None;
        Ok(Finished {
            record,
            rollout,
            log,
        })
    }

    /// The running episode as a partial record (for a session that stops now; no steps between
    /// episodes).
    pub fn partial(&self) -> EpisodeRecord {
        let mut r = self.ep.record.clone();
        r.partial = true;
        r.ended = Ended::Stopped;
        r
    }

    /// The frame of the current state.
    pub fn frame(&self) -> Frame {
        let r = &self.ep.record;
        Frame {
            t_ms: self.clock.elapsed().as_secs_f64() * 1e3,
            episode: r.index,
            step: r.len(),
            control: self.control,
            asking: self.asking,
            scene: self.env.scene(self.obs()),
            action: r.actions.last().cloned().unwrap_or_default(),
            learner: self.last_view.clone(),
            thresholds: self.snapshot.thresholds,
            ack: self.ack,
            episode_return: r.episode_return,
            supervised: r.supervised_steps(),
            relabel: None,
        }
    }
}

fn empty_record(index: u64, episode_id: u64, seed: u64) -> EpisodeRecord {
    EpisodeRecord {
        index,
        episode_id,
        seed,
        partial: false,
        ended: Ended::Stopped,
        success: false,
        episode_return: 0.0,
        obs: Vec::new(),
        actions: Vec::new(),
        supervised: Vec::new(),
        inputs: Vec::new(),
        rewards: Vec::new(),
        time_ms: Vec::new(),
        learner: LearnerTrace::default(),
        switches: Vec::new(),
        truth: None,
    }
}

/// The learning loop's rollout of a recorded episode: what the live session hands the learner
/// and what a replay hands the filter, built the same way so that both see the same episode.
/// `s_dim` is the policy observation's length. Errors when the record's columns disagree.
pub fn rollout_of(r: &EpisodeRecord, s_dim: usize) -> Result<Rollout, PlayError> {
    r.check().map_err(PlayError::Config)?;
    let t = r.len();
    let a_dim = r.actions.first().map_or(0, Vec::len);
    if r.actions.iter().any(|a| a.len() != a_dim)
        || r.learner.action.iter().any(|a| a.len() != a_dim)
    {
        return Err(PlayError::Config(format!(
            "episode {}: actions of different lengths",
            r.index
        )));
    }
    let mut out = Rollout::default();
    out.start(r.obs[0].clone(), s_dim)?;
    let zeros = vec![0.0; a_dim];
    for i in 0..t {
        let (clean, corrupted) = match &r.truth {
            Some(tr) => (
                tr.clean.get(i).map_or(&zeros[..], Vec::as_slice),
                tr.corrupted.get(i).copied().unwrap_or(false),
            ),
            None => (&zeros[..], false),
        };
        let step = Step {
            obs: r.obs[i + 1].clone(),
            reward: r.rewards[i],
            terminated: false,
            truncated: false,
            success: false,
        };
        out.push(
            &r.actions[i],
            &r.actions[i],
            clean,
            corrupted,
            r.supervised[i],
            &step,
            s_dim,
        )?;
        out.policy.extend_from_slice(&r.learner.action[i]);
        out.novelty.push(r.learner.novelty[i]);
    }
    out.success = r.success;
    out.terminated = r.ended == Ended::Terminated;
    Ok(out)
}
