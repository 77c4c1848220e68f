//! The learner on a background thread: a [`Trainer`] that takes finished episodes, filters their
//! takeovers, and retrains between rounds without stalling the session's stepping.

use super::dataset::{DecisionRecord, Label, LabelCounts, RoundRecord};
use super::session::{Finished, Snapshot};
use super::PlayError;
use crate::run::{ChangedLabels, CleanLabelProbe, Method, RunConfig, RunError, Trainer};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;

/// What the learner reports.
#[derive(Debug)]
#[non_exhaustive]
pub enum LearnerEvent {
    /// Bootstrap done: the first policy, critic and thresholds, and L.
    Ready {
        /// What to act with.
        snapshot: Snapshot,
        /// The segment length L (the minimum takeover before the switch-back test).
        segment_len: usize,
        /// Iteration 0's evaluation success rate.
        success_rate: f64,
    },
    /// One episode filtered; the thresholds refitted after it.
    Filtered {
        /// The filter's decisions and the admitted labels.
        decisions: DecisionRecord,
        /// The thresholds after the refit.
        thresholds: crate::run::Thresholds,
        /// Whether this episode spent the round's budget: a [`LearnerEvent::Round`] follows.
        round_follows: bool,
    },
    /// A round ended: the retrained policy and critic.
    Round {
        /// The round's record.
        record: RoundRecord,
        /// What to act with from the next episode on.
        snapshot: Snapshot,
    },
    /// A block of an episode was requeried (`requery = expert`): the learner waits for the
    /// supervisor's new labels on `reply` (`None`, or a dropped sender, declines: the block is
    /// dropped).
    Requery(RelabelRequest),
    /// The learner failed and stopped.
    Failed(String),
}

/// A requeried block waiting for the supervisor's new labels.
#[derive(Debug)]
pub struct RelabelRequest {
    /// The episode's index.
    pub index: u64,
    /// The filter's episode id.
    pub episode_id: u64,
    /// The block's first step.
    pub start: usize,
    /// Its steps.
    pub len: usize,
    /// Where the new labels go (flat, `len` × A; `None` declines).
    pub reply: Sender<Option<Vec<f32>>>,
}

/// Checks that `config` can run with a live supervisor: an online method that never needs the
/// expert's clean action (not `bc`, not `oracle`, no clean-label probe) and never asks the
/// supervisor about single changed labels (no `changed_labels = ask`). `requery = expert` is
/// allowed: a requeried block is replayed to the supervisor, who relabels it.
pub fn check_config(config: &RunConfig) -> Result<(), PlayError> {
    if matches!(config.method, Method::Bc | Method::Oracle) {
        return Err(PlayError::Config(format!(
            "method {} cannot take a live supervisor (use thrifty, similarity-only, no-requery or full)",
            config.method
        )));
    }
    let run = config.resolve()?;
    let s = run.settings();
    if s.changed_labels == ChangedLabels::Ask {
        return Err(PlayError::Config(
            "changed_labels = ask would ask the supervisor again; use admit or drop".into(),
        ));
    }
    if s.probe_clean_labels != CleanLabelProbe::Off || s.probe_label_epsilon != 0.0 {
        return Err(PlayError::Config(
            "the clean-label probes need the expert's clean action, unknown for a person".into(),
        ));
    }
    Ok(())
}

/// The learner thread's handle.
#[derive(Debug)]
pub struct Learner {
    episodes: Option<Sender<Box<Finished>>>,
    events: Receiver<LearnerEvent>,
    thread: Option<JoinHandle<()>>,
}

fn snapshot_of(trainer: &Trainer<'_>) -> Result<Snapshot, PlayError> {
    let critic = trainer
        .critic()
        .ok_or_else(|| PlayError::Config("an offline method has no critic".into()))?;
    Ok(Snapshot {
        policy: trainer.policy().snapshot()?,
        critic: critic.snapshot()?,
        thresholds: trainer.thresholds(),
    })
}

impl Learner {
    /// Starts the learner for `config` (checked by [`check_config`]): bootstrap (demos, encoder,
    /// BC, critic) on its own thread, then one [`LearnerEvent::Filtered`] per episode sent with
    /// [`Learner::send`], and a [`LearnerEvent::Round`] whenever a round's step budget is spent.
    pub fn start(config: RunConfig) -> Result<Self, PlayError> {
        check_config(&config)?;
        let run = config.resolve()?;
        let (ep_tx, ep_rx) = channel::<Box<Finished>>();
        let (ev_tx, ev_rx) = channel();
        let thread = std::thread::Builder::new()
            .name("play-learner".into())
            .spawn(move || {
                if let Err(e) = learn(run, &ep_rx, &ev_tx) {
                    let _ = ev_tx.send(LearnerEvent::Failed(e.to_string()));
                }
            })
            .map_err(|e| PlayError::Learner(format!("cannot start the learner thread: {e}")))?;
        Ok(Learner {
            episodes: Some(ep_tx),
            events: ev_rx,
            thread: Some(thread),
        })
    }

    /// Hands a finished episode to the learner.
    pub fn send(&self, episode: Finished) -> Result<(), PlayError> {
        self.episodes
            .as_ref()
            .and_then(|tx| tx.send(Box::new(episode)).ok())
            .ok_or_else(|| PlayError::Learner("the learner has stopped".into()))
    }

    /// The next event, if one is waiting.
    pub fn try_event(&self) -> Option<LearnerEvent> {
        self.events.try_recv().ok()
    }

    /// Waits for the next event (`None` once the learner has stopped and every event was read).
    pub fn wait_event(&self) -> Option<LearnerEvent> {
        self.events.recv().ok()
    }

    /// Stops taking episodes and waits until every episode sent so far is filtered; returns the
    /// events not read yet. A requery asked from now on is declined (its block dropped, as a
    /// replay does without a recorded relabel).
    pub fn finish(mut self) -> Vec<LearnerEvent> {
        self.episodes = None;
        let events = self.drain();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        events
    }

    /// Every event until the thread has stopped, requeries declined (their reply dropped).
    fn drain(&mut self) -> Vec<LearnerEvent> {
        let mut out = Vec::new();
        if self.thread.is_none() {
            return out;
        }
        while let Ok(e) = self.events.recv() {
            if !matches!(e, LearnerEvent::Requery(_)) {
                out.push(e);
            }
        }
        out
    }
}

impl Drop for Learner {
    fn drop(&mut self) {
        self.episodes = None;
        self.drain();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn learn(
    run: crate::run::ResolvedRun,
    episodes: &Receiver<Box<Finished>>,
    events: &Sender<LearnerEvent>,
) -> Result<(), PlayError> {
    let (mut env, expert) = crate::run::environment_for(&run)?;
    let segment_len = run.settings().segment_len;
    let progress = |_| {};
    let mut trainer = Trainer::bootstrap(run, env.as_mut(), expert.as_ref(), &progress)?;
    let success_rate = trainer.success_rate();
    let send = |e| {
        events
            .send(e)
            .map_err(|_| PlayError::Learner("nobody listens to the learner".into()))
    };
    send(LearnerEvent::Ready {
        snapshot: snapshot_of(&trainer)?,
        segment_len,
        success_rate,
    })?;
    while let Ok(finished) = episodes.recv() {
        let Finished {
            record,
            rollout,
            log,
        } = *finished;
        trainer.absorb_episode(&rollout, log)?;
        let mut relabel = |start: usize, len: usize| -> Result<Option<Vec<f32>>, RunError> {
            let (reply, answer) = channel();
            let asked = events.send(LearnerEvent::Requery(RelabelRequest {
                index: record.index,
                episode_id: record.episode_id,
                start,
                len,
                reply,
            }));
            // Nobody to ask (the session stopped): declined.
            Ok(asked.ok().and_then(|()| answer.recv().ok().flatten()))
        };
        let relabel: &mut crate::run::Relabel<'_> = &mut relabel;
        let (labels, report) = trainer.admit_episode_reporting(&rollout, Some(relabel))?;
        let admitted: Vec<Label> = report
            .steps
            .iter()
            .map(|s| Label {
                step: s.index,
                action: s.action.clone(),
                changed: s.changed,
            })
            .collect();
        let blocks = super::dataset::block_values(&report.blocks)?;
        let round_follows = trainer.round_budget_spent() && trainer.rounds_left() > 0;
        send(LearnerEvent::Filtered {
            decisions: DecisionRecord {
                index: record.index,
                episode_id: record.episode_id,
                blocks,
                admitted,
                labels: LabelCounts {
                    offered: labels.expert_steps,
                    admitted: labels.admitted,
                    changed: labels.changed,
                    dropped: labels.expert_steps.saturating_sub(labels.admitted),
                },
                filter: labels.filter,
            },
            thresholds: trainer.thresholds(),
            round_follows,
        })?;
        if round_follows {
            let round = trainer.end_round()?;
            send(LearnerEvent::Round {
                record: RoundRecord {
                    round,
                    thresholds: trainer.thresholds(),
                    buffer: trainer.human_buffer_len(),
                },
                snapshot: snapshot_of(&trainer)?,
            })?;
        }
    }
    Ok(())
}
