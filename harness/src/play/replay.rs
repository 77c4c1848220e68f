//! Offline replay of a recorded session: any rule on the recorded takeovers.
//!
//! The filter is rebuilt as the session's learner built it (the same bootstrap demos from the
//! config's seed, encoder and memory), then every finished episode goes through it in recorded
//! order with its recorded episode id: with the recorded config the decisions are the recorded
//! ones exactly (the memory grows by the same admitted segments), with another rule they are what
//! that rule would have done with the same takeovers. A requeried block (`requery = expert`) is
//! answered with the supervisor's recorded new labels for it, or dropped when the session has
//! none (another rule may requery blocks nobody relabelled). Only what is knowable without
//! ground truth is reported: the filter's counts and how many labels were admitted, changed or
//! dropped.

use super::dataset::{DecisionRecord, Label, LabelCounts, SessionData};
use super::learner::check_config;
use super::session::rollout_of;
use super::PlayError;
use crate::run::{label_gate, RunConfig, RunError};
use consistency_core::FilterStats;
use serde::Serialize;

/// How the replay's decisions compare with the recorded ones.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Comparison {
    /// Episodes with recorded decisions that were compared.
    pub compared: u64,
    /// Episodes whose decisions (block reports, admitted labels, counts) are identical.
    pub identical: u64,
    /// The first episode whose decisions differ.
    pub first_difference: Option<u64>,
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The config replayed.
    pub config: RunConfig,
    /// Episodes replayed.
    pub episodes: u64,
    /// Episodes with at least one supervised step.
    pub with_takeovers: u64,
    /// Label counts over the session.
    pub labels: LabelCounts,
    /// The filter's counts over the session.
    pub filter: FilterStats,
    /// The decisions on every episode.
    pub decisions: Vec<DecisionRecord>,
    /// Requeries answered from the session's relabel records (`requery = expert`).
    pub relabels: RelabelCounts,
    /// Against the recorded decisions, when the config is the recorded one.
    pub recorded: Option<Comparison>,
}

/// How the replay's requeries were answered.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RelabelCounts {
    /// Blocks the filter requeried (and asked the supervisor about).
    pub asked: u64,
    /// Answered with the supervisor's recorded new labels.
    pub answered: u64,
    /// Declined by the supervisor (recorded without labels): dropped.
    pub declined: u64,
    /// Without a relabel record (another rule requeries other blocks, or the session stopped
    /// during the replay): dropped.
    pub unrecorded: u64,
}

/// Reruns the filter of `config` on the finished episodes of `data` (`config.env` must be the
/// session's). Partial episodes are skipped: they were never filtered.
pub fn replay(data: &SessionData, config: &RunConfig) -> Result<ReplayReport, PlayError> {
    if config.env != data.header.env {
        return Err(PlayError::Config(format!(
            "the session is on {}, the config on {}",
            data.header.env, config.env
        )));
    }
    check_config(config)?;
    let run = config.resolve()?;
    let (mut env, expert) = crate::run::environment_for(&run)?;
    let (s_dim, a_dim) = (env.policy_obs_dim(), env.act_dim());
    let mut gate = label_gate(&run, env.as_mut(), expert.as_ref())?;
    let mut report = ReplayReport {
        config: config.clone(),
        episodes: 0,
        with_takeovers: 0,
        labels: LabelCounts::default(),
        filter: FilterStats::default(),
        decisions: Vec::new(),
        relabels: RelabelCounts::default(),
        recorded: None,
    };
    for ep in &data.episodes {
        let rollout = rollout_of(ep, s_dim)?;
        let counts = &mut report.relabels;
        let mut relabel = |start: usize, len: usize| -> Result<Option<Vec<f32>>, RunError> {
            counts.asked += 1;
            let found = data
                .relabels
                .iter()
                .find(|r| r.index == ep.index && r.start == start && r.len == len);
            let labels = found.and_then(|r| r.labels(a_dim));
            match (found, &labels) {
                (None, _) => counts.unrecorded += 1,
                (Some(_), None) => counts.declined += 1,
                (Some(_), Some(_)) => counts.answered += 1,
            }
            Ok(labels)
        };
        let admitted = gate.admit(
            &rollout,
            ep.episode_id,
            (s_dim, a_dim),
            env.as_ref(),
            &mut relabel,
            // No inverse-dynamics model in a replay: `auto`'s transition check stays unchecked.
            None,
        )?;
        let offered = ep.supervised_steps() as u64;
        let labels = LabelCounts {
            offered,
            admitted: admitted.steps.len() as u64,
            changed: admitted.steps.iter().filter(|s| s.changed).count() as u64,
            dropped: offered.saturating_sub(admitted.steps.len() as u64),
        };
        let blocks = super::dataset::block_values(&admitted.blocks)?;
        report.episodes += 1;
        report.with_takeovers += u64::from(offered > 0);
        report.labels.add(&labels);
        report.filter.add(&admitted.stats);
        report.decisions.push(DecisionRecord {
            index: ep.index,
            episode_id: ep.episode_id,
            blocks,
            admitted: admitted
                .steps
                .iter()
                .map(|s| Label {
                    step: s.index,
                    action: s.action.clone(),
                    changed: s.changed,
                })
                .collect(),
            labels,
            filter: admitted.stats,
        });
    }
    if *config == data.header.config {
        let mut c = Comparison {
            compared: 0,
            identical: 0,
            first_difference: None,
        };
        for recorded in &data.decisions {
            let Some(mine) = report.decisions.iter().find(|d| d.index == recorded.index) else {
                continue;
            };
            c.compared += 1;
            if mine == recorded {
                c.identical += 1;
            } else if c.first_difference.is_none() {
                c.first_difference = Some(recorded.index);
            }
        }
        report.recorded = Some(c);
    }
    Ok(report)
}
