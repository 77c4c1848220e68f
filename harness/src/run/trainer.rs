//! The round-level API of the interactive loop: [`Trainer`].

use super::alternatives::{clip_rows, InverseDynamics, Update, UpdateWeights};
use super::buffers::{l2, push_transitions, HumanBuffer};
use super::evaluation::Evaluation;
use super::filter_hook::{Admitted, EncoderLoss, LabelGate, Relabel, Transitions};
use super::progress::{ProgressEvent, Stage};
use super::rollout::{EnvDriver, Rollout};
use super::seeds::{derive_seed, rng, stream};
use super::switching::{SwitchLog, Switching, Thresholds};
use super::training::{bootstrap_policy, retrain_policy, Critic};
use super::{
    Diagnostics, IterationRecord, LabelQuality, Method, NoiseSemantics, ResolvedRun, RuleFamily,
    RunError, RunResult, Switches,
};
use crate::env::{Env, Expert};
use crate::models::{EnsemblePolicy, QData, TwinCritic};
use consistency_core::FilterStats;
use rand::rngs::StdRng;
use std::time::Instant;

/// The interactive learner of one run, driven round by round.
///
/// [`Trainer::bootstrap`] does iteration 0 (bootstrap demos, encoder and filter memory for the
/// consistency methods, BC, the first thresholds, evaluation, the critic's first training). Each
/// round then collects episodes with ThriftyDAgger switching ([`Trainer::collect_episode`]), sends
/// each episode's expert labels through the filter hook into the human buffer
/// ([`Trainer::admit_episode`]) and, once the round's step budget is spent, retrains and evaluates
/// ([`Trainer::end_round`]). [`Trainer::round`] does one whole round and [`super::execute_with`] the
/// whole run; another driver can interleave its own logic between the calls.
///
/// ```no_run
/// use harness::env::{make_env, make_expert, EnvKind};
/// use harness::run::{Method, RunConfig, Trainer};
///
/// let config = RunConfig::new(EnvKind::Lander, Method::Full);
/// let (mut env, expert) = (make_env(EnvKind::Lander)?, make_expert(EnvKind::Lander)?);
/// let mut trainer = Trainer::bootstrap(config.resolve()?, env.as_mut(), expert.as_ref(), &|_| {})?;
/// while trainer.rounds_left() > 0 {
///     // One round by hand: collect and admit until the budget is spent, then retrain.
///     while !trainer.round_budget_spent() {
///         let episode = trainer.collect_episode()?;
///         let labels = trainer.admit_episode(&episode)?;
///         println!("{} of {} steps admitted", labels.admitted, episode.len());
///     }
///     let record = trainer.end_round()?;
///     println!("round {}: success {}", record.iteration, record.eval_success_rate);
/// }
/// let result = trainer.finish()?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Trainer<'a> {
    run: ResolvedRun,
    driver: EnvDriver<'a>,
    progress: &'a dyn Fn(ProgressEvent),
    started: Instant,
    human: HumanBuffer,
    critic_data: QData,
    gate: LabelGate,
    policy: EnsemblePolicy,
    /// The critic and the feedback-noise generator (online methods only).
    online: Option<Online>,
    thresholds: Thresholds,
    evaluation: Evaluation,
    /// The round in progress, if any.
    round: Option<RoundLog>,
    rounds_done: usize,
    online_episodes: u64,
    iterations: Vec<IterationRecord>,
    totals: Totals,
    bc_losses: (f32, f32),
    encoder_loss: EncoderLoss,
    success_rate: f64,
    mean_return: f64,
    /// Every online label, when [`Trainer::record_labels`] asked for them.
    label_records: Option<Vec<crate::labels::LabelRecord>>,
    /// Whether `probe_label_epsilon` has been applied (it is, to one label per run).
    probed: bool,
    /// `huber`, `small-loss`, `ensemble-weight`: how each retraining treats the online labels.
    update: Option<Update>,
    /// What the last such retraining did.
    update_weights: Option<UpdateWeights>,
    /// `idm-relabel`: the inverse-dynamics model and its training generator.
    idm: Option<(InverseDynamics, StdRng)>,
    /// `auto.transition_relabel_buffer`: the online labels admitted before the transition check
    /// opened, to be judged when it does.
    unjudged: Vec<Unjudged>,
}

struct Online {
    critic: Critic,
    feedback_rng: StdRng,
}

/// Counts of the round in progress.
#[derive(Debug, Default)]
struct RoundLog {
    log: SwitchLog,
    filter: FilterStats,
    episodes: u64,
    successes: u64,
    steps: usize,
}

/// Run totals.
#[derive(Debug, Default)]
struct Totals {
    expert_steps: u64,
    robot_steps: u64,
    switches: Switches,
    filter: FilterStats,
    labels: LabelQuality,
    raw_error_sum: f64,
    raw_labels: u64,
    tally: crate::labels::LabelTally,
    ceiling: crate::labels::CeilingTally,
    /// The same ceiling with the learner's own prediction as the reference.
    policy_ceiling: crate::labels::CeilingTally,
}

/// What [`Trainer::admit_episode`] did with one episode's expert labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub struct EpisodeLabels {
    /// Expert-controlled steps of the episode.
    pub expert_steps: u64,
    /// Labels that reached the human buffer (changed or not).
    pub admitted: u64,
    /// Of those, labels the filter changed.
    pub changed: u64,
    /// The filter's counts for this episode (zero without a filter).
    pub filter: FilterStats,
}

impl<'a> Trainer<'a> {
    /// Iteration 0 of `run` on `env` and `expert`: records the bootstrap demos, builds the filter
    /// hook (encoder pre-training and memory for the consistency methods), trains the first policy,
    /// sets the first thresholds, evaluates, and trains the critic (online methods). `progress`
    /// receives a report at every stage of this and later calls. `env` gets the run's wind
    /// (`lander.*` settings, [`Env::set_wind`]) first, so every episode of the run blows it.
    pub fn bootstrap(
        run: ResolvedRun,
        env: &'a mut dyn Env,
        expert: &'a dyn Expert,
        progress: &'a dyn Fn(ProgressEvent),
    ) -> Result<Self, RunError> {
        let started = Instant::now();
        let mut driver = run_driver(&run, env, expert)?;
        let dims = (driver.s_dim, driver.a_dim);
        let (config, settings) = (run.config(), run.settings());
        let (seed, online) = (config.seed, config.method.is_online());
        let iterations = if online { settings.iterations } else { 0 };
        let report = |stage, success_rate| {
            progress(ProgressEvent {
                stage,
                iteration: 0,
                iterations,
                success_rate,
            })
        };

        report(Stage::Demos, None);
        let demos = bootstrap_demos(&mut driver, config)?;
        let mut human = HumanBuffer::default();
        let mut critic_data = QData::default();
        for d in &demos {
            human.push_demo(d, dims.0, dims.1);
            push_transitions(&mut critic_data, d, dims.0, dims.1);
        }
        if human.len() == 0 {
            return Err(RunError::Config(
                "the bootstrap demonstrations contain no steps".into(),
            ));
        }

        if config.method.filter().is_some() {
            report(Stage::Encoder, None);
        }
        let (gate, encoder_loss) =
            LabelGate::build(config, settings, &demos, &*driver.env, expert, dims)?;

        report(Stage::Train, None);
        let boot = bootstrap_policy(
            seed,
            online,
            settings,
            &human,
            (&driver.low, &driver.high),
            dims,
        )?;

        let update = match config.method {
            Method::Huber => Some(Update::Huber(settings.huber_delta)),
            Method::SmallLoss => Some(Update::SmallLoss(settings.small_loss_fraction)),
            Method::EnsembleWeight => Some(Update::EnsembleWeight(settings.ensemble_weight_radius)),
            m if m.filter().is_some() && config.rule == RuleFamily::Auto => {
                let d = settings.auto.huber_delta;
                (d > 0.0).then_some(Update::Huber(d))
            }
            _ => None,
        };
        // `idm-relabel` relabels with the inverse-dynamics model; `auto`'s transition check
        // compares labels with it.
        let mut idm = if config.method == Method::IdmRelabel || gate.checks_transitions() {
            let mut m = InverseDynamics::new(
                dims.0,
                dims.1,
                (&driver.low, &driver.high),
                settings.ensemble,
                &mut rng(seed, stream::IDM_INIT, 0),
            )?;
            if gate.checks_transitions() {
                m = m.with_forward(
                    settings.ensemble,
                    &mut rng(seed, stream::FORWARD_INIT, 0),
                    rng(seed, stream::FORWARD_TRAIN, 0),
                )?;
            }
            Some((m, rng(seed, stream::IDM_TRAIN, 0)))
        } else {
            None
        };

        if let Some((m, _)) = idm.as_mut() {
            for d in &demos {
                m.push_demo(d);
            }
        }

        let evaluation = Evaluation::new(seed, settings.eval_episodes);
        report(Stage::Evaluate, None);
        let (sr0, ret0) = evaluation.run(
            &mut driver,
            &boot.policy,
            online.then_some(&mut critic_data),
            idm.as_mut().map(|(m, _)| m),
        )?;
        if let Some((m, r)) = idm.as_mut() {
            m.train(settings.bc_initial_steps, r)?;
        }
        let record = IterationRecord {
            iteration: 0,
            episodes: config.demos as u64,
            successes: demos.iter().filter(|d| d.success).count() as u64,
            expert_steps: 0,
            robot_steps: 0,
            switches: Switches::default(),
            filter: FilterStats::default(),
            eval_success_rate: sr0,
            eval_mean_return: ret0,
        };

        let online = if online {
            let mut critic = Critic::new(seed, settings, dims)?;
            report(Stage::Train, Some(sr0));
            critic.train(&critic_data, &boot.policy, settings.critic_initial_steps)?;
            Some(Online {
                critic,
                feedback_rng: rng(seed, stream::FEEDBACK_NOISE, 0),
            })
        } else {
            None
        };

        Ok(Trainer {
            driver,
            progress,
            started,
            human,
            critic_data,
            gate,
            policy: boot.policy,
            online,
            thresholds: boot.thresholds,
            evaluation,
            round: None,
            rounds_done: 0,
            online_episodes: 0,
            iterations: vec![record],
            totals: Totals::default(),
            bc_losses: (
                boot.losses.first().copied().unwrap_or(0.0),
                boot.losses.last().copied().unwrap_or(0.0),
            ),
            encoder_loss,
            success_rate: sr0,
            mean_return: ret0,
            label_records: None,
            probed: false,
            update,
            update_weights: None,
            idm,
            unjudged: Vec::new(),
            run,
        })
    }

    /// From now on, keep a [`crate::labels::LabelRecord`] of every online label that
    /// [`Trainer::admit_episode`] sees (for analysis outside the run; nothing the run computes
    /// changes).
    pub fn record_labels(&mut self) {
        self.label_records.get_or_insert_with(Vec::new);
    }

    /// Hands over the online labels recorded since [`Trainer::record_labels`] (or since the last
    /// call), in admission order; empty when recording was never asked for. Recording goes on.
    pub fn take_label_records(&mut self) -> Vec<crate::labels::LabelRecord> {
        self.label_records
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// The run being trained.
    pub fn run(&self) -> &ResolvedRun {
        &self.run
    }

    /// Planned online rounds not done yet (0 for BC).
    pub fn rounds_left(&self) -> usize {
        if self.online.is_none() {
            return 0;
        }
        self.run
            .settings()
            .iterations
            .saturating_sub(self.rounds_done)
    }

    /// The current switching thresholds.
    pub fn thresholds(&self) -> Thresholds {
        self.thresholds
    }

    /// Labels in the human buffer.
    pub fn human_buffer_len(&self) -> usize {
        self.human.len()
    }

    /// The current policy.
    pub fn policy(&self) -> &EnsemblePolicy {
        &self.policy
    }

    /// Whether the round in progress has collected its `steps_per_iteration` environment steps (an
    /// episode in progress is always finished; true before a round has started is false).
    pub fn round_budget_spent(&self) -> bool {
        self.round
            .as_ref()
            .is_some_and(|r| r.steps >= self.run.settings().steps_per_iteration.max(1))
    }

    fn report(&self, stage: Stage, iteration: usize) {
        (self.progress)(ProgressEvent {
            stage,
            iteration,
            iterations: if self.online.is_some() {
                self.run.settings().iterations
            } else {
                0
            },
            success_rate: Some(self.success_rate),
        })
    }

    /// One online episode with ThriftyDAgger switching (starting a round if none is in progress).
    /// Its transitions join the critic's data and the thresholds are refitted from the round's
    /// robot-mode statistics; its expert labels wait for [`Trainer::admit_episode`].
    ///
    /// # Errors
    /// [`RunError::Offline`] for BC, environment and model errors.
    pub fn collect_episode(&mut self) -> Result<Rollout, RunError> {
        self.start_round()?;
        let seed = self.online_seed();
        let Some(online) = self.online.as_mut() else {
            return Err(RunError::Offline(self.run.config().method));
        };
        let settings = self.run.settings();
        let sw = Switching {
            policy: &self.policy,
            critic: &online.critic.net,
            thresholds: &self.thresholds,
            min_takeover: settings.segment_len,
            noise: &self.run.config().feedback_noise,
            recorded: self.run.config().noise_semantics == NoiseSemantics::Recorded,
        };
        let mut log = SwitchLog::default();
        let r = self
            .driver
            .switching_episode(seed, &sw, &mut online.feedback_rng, &mut log)?;
        self.absorb_episode(&r, log)?;
        Ok(r)
    }

    /// Starts a round (and reports its collection stage) unless one is in progress.
    fn start_round(&mut self) -> Result<(), RunError> {
        if self.online.is_none() {
            return Err(RunError::Offline(self.run.config().method));
        }
        if self.round.is_none() {
            self.report(Stage::Collect, self.rounds_done + 1);
            self.round = Some(RoundLog::default());
        }
        Ok(())
    }

    /// The environment seed of the next online episode.
    pub(crate) fn online_seed(&self) -> u64 {
        derive_seed(
            self.run.config().seed,
            stream::ONLINE_ENV,
            self.online_episodes,
        )
    }

    /// Counts an online episode collected by a switching loop (this trainer's own, or a live one
    /// such as [`crate::play`]'s) with its switching statistics `log`: starts a round if none is in
    /// progress, adds the episode's transitions to the critic's data and refits the thresholds
    /// from the round's robot-mode statistics. Its expert labels wait for
    /// [`Trainer::admit_episode`].
    pub(crate) fn absorb_episode(&mut self, r: &Rollout, log: SwitchLog) -> Result<(), RunError> {
        self.start_round()?;
        let settings = self.run.settings();
        let round = self.round.get_or_insert_with(RoundLog::default);
        round.log.merge(log);
        if let Some((m, _)) = self.idm.as_mut() {
            m.push_robot_steps(r);
        }
        self.online_episodes += 1;
        round.episodes += 1;
        round.successes += r.success as u64;
        round.steps += r.len();
        push_transitions(
            &mut self.critic_data,
            r,
            self.driver.s_dim,
            self.driver.a_dim,
        );
        if round.log.robot_novelty.len() > settings.refit_min_samples {
            self.thresholds.refit(
                &round.log.robot_novelty,
                &round.log.robot_q,
                settings.target_rate,
            );
        }
        Ok(())
    }

    /// `auto.transition_relabel_buffer`: while the transition check has not opened, remembers the
    /// online labels just admitted (from buffer index `start`); when it first opens, replaces
    /// each remembered label whose transition residual under the current models exceeds τ_h by
    /// the implied action, and forgets them (each label is judged once). The run's label metrics
    /// count labels as they were admitted; the buffer's errors
    /// (`diagnostics.online_label_error_mean`) see the replacements.
    fn judge_buffer(
        &mut self,
        r: &Rollout,
        admitted: &Admitted,
        start: usize,
    ) -> Result<(), RunError> {
        if !self.gate.checks_transitions() || !self.run.settings().auto.transition_relabel_buffer {
            return Ok(());
        }
        let (s_dim, a_dim) = (self.driver.s_dim, self.driver.a_dim);
        let rule = match self.gate.transition_replace() {
            None => {
                for (k, step) in admitted.steps.iter().enumerate() {
                    let t = step.index;
                    let rows = r.pobs.get(t * s_dim..(t + 2) * s_dim).ok_or_else(|| {
                        RunError::Config(format!(
                            "transition check: step {t} has no next observation"
                        ))
                    })?;
                    self.unjudged.push(Unjudged {
                        index: start + k,
                        o: rows[..s_dim].to_vec(),
                        next: rows[s_dim..].to_vec(),
                        raw: r.actions[t * a_dim..(t + 1) * a_dim].to_vec(),
                    });
                }
                return Ok(());
            }
            Some(rule) if !self.unjudged.is_empty() => rule,
            Some(_) => return Ok(()),
        };
        let Some((idm, _)) = self.idm.as_ref() else {
            return Ok(());
        };
        let pending = std::mem::take(&mut self.unjudged);
        let o: Vec<f32> = pending.iter().flat_map(|u| u.o.iter().copied()).collect();
        let next: Vec<f32> = pending
            .iter()
            .flat_map(|u| u.next.iter().copied())
            .collect();
        let raw: Vec<f32> = pending.iter().flat_map(|u| u.raw.iter().copied()).collect();
        let bounds = (&self.driver.low[..], &self.driver.high[..]);
        let Some(evidence) = transition_evidence(idm, (&o, &next), &raw, None, bounds)? else {
            return Ok(());
        };
        for (k, u) in pending.iter().enumerate() {
            let replaces = match (evidence.label_contrast(k), evidence.label_distance(k, &raw)) {
                (Some(h), Some(d)) => rule.replaces(h, d),
                _ => false,
            };
            if replaces {
                let dst = u.index * a_dim..(u.index + 1) * a_dim;
                if let Some(slot) = self.human.labels.get_mut(dst) {
                    slot.copy_from_slice(&evidence.implied[k * a_dim..(k + 1) * a_dim]);
                }
            }
        }
        Ok(())
    }

    /// The evaluation success rate of the latest round (iteration 0's after the bootstrap).
    pub(crate) fn success_rate(&self) -> f64 {
        self.success_rate
    }

    /// The risk critic (online methods only).
    pub(crate) fn critic(&self) -> Option<&TwinCritic> {
        self.online.as_ref().map(|o| &o.critic.net)
    }

    /// Sends the expert labels of `episode` (from [`Trainer::collect_episode`]) through the filter
    /// hook and appends the admitted ones to the human buffer. A requery with `requery = expert`
    /// asks the noisy expert again; those steps count as expert steps of the round.
    ///
    /// # Errors
    /// [`RunError::Offline`] for BC, filter and noise errors.
    pub fn admit_episode(&mut self, r: &Rollout) -> Result<EpisodeLabels, RunError> {
        Ok(self.admit_episode_reporting(r, None)?.0)
    }

    /// [`Trainer::admit_episode`], also returning what the filter hook admitted: the labels and
    /// the filter's report of every expert block (its decision with the evidence; no blocks
    /// without a filter). A requery asks `relabel` when given (a live supervisor), else the
    /// run's noisy expert.
    pub(crate) fn admit_episode_reporting(
        &mut self,
        r: &Rollout,
        relabel: Option<&mut Relabel<'_>>,
    ) -> Result<(EpisodeLabels, Admitted), RunError> {
        let Some(online) = self.online.as_mut() else {
            return Err(RunError::Offline(self.run.config().method));
        };
        let (s_dim, a_dim) = (self.driver.s_dim, self.driver.a_dim);
        let labels = &mut self.totals.labels;
        let noisy = r
            .corrupted
            .iter()
            .zip(&r.expert)
            .filter(|(c, e)| **c && **e)
            .count() as u64;
        labels.noisy_labels += noisy;
        let expert_steps: Vec<usize> = (0..r.len()).filter(|&t| r.expert[t]).collect();
        for &t in &expert_steps {
            self.totals.raw_error_sum += l2(
                &r.actions[t * a_dim..(t + 1) * a_dim],
                &r.clean[t * a_dim..(t + 1) * a_dim],
            );
            self.totals.raw_labels += 1;
        }
        let episode_id = self.run.config().demos as u64 + self.online_episodes.saturating_sub(1);
        let (driver, feedback) = (&self.driver, &self.run.config().feedback_noise);
        let rng = &mut online.feedback_rng;
        let mut expert = |start: usize, len: usize| -> Result<Option<Vec<f32>>, RunError> {
            let mut labels = Vec::with_capacity(len * a_dim);
            for t in start..start + len {
                let obs = r.full_obs.get(t).ok_or_else(|| {
                    RunError::Config(format!("requery of step {t} outside the episode"))
                })?;
                // Asking again is a fresh one-step takeover of the feedback noise.
                let noise_error = |source| RunError::Noise {
                    which: "feedback",
                    source,
                };
                let mut process = feedback.start(driver.gripper, rng).map_err(noise_error)?;
                let prev = t.checked_sub(1).and_then(|p| r.full_obs.get(p));
                let robot = r.policy.get(t * a_dim..(t + 1) * a_dim);
                labels.extend(
                    driver
                        .label(
                            obs,
                            prev.map(Vec::as_slice),
                            robot,
                            &mut process,
                            "feedback",
                            rng,
                        )?
                        .1,
                );
            }
            Ok(Some(labels))
        };
        let relabel: &mut Relabel<'_> = match relabel {
            Some(f) => f,
            None => &mut expert,
        };
        let references = match self.idm.as_ref() {
            Some((idm, _)) if self.gate.checks_transitions() => {
                transition_references(idm, r, (s_dim, a_dim), (&driver.low, &driver.high))?
            }
            _ => None,
        };
        let mut admitted = self.gate.admit(
            r,
            episode_id,
            (s_dim, a_dim),
            &*driver.env,
            relabel,
            references.as_ref(),
        )?;
        if let Some((idm, _)) = self
            .idm
            .as_ref()
            .filter(|_| self.run.config().method == Method::IdmRelabel)
        {
            let tau = self.run.settings().idm_relabel_tau;
            idm_relabel(
                idm,
                r,
                &mut admitted.steps,
                tau,
                (s_dim, a_dim),
                (&driver.low, &driver.high),
            )?;
        }
        self.run
            .settings()
            .probe_truth
            .apply(r, a_dim, &mut admitted);
        let mut admitted_at: Vec<Option<&[f32]>> = vec![None; r.len()];
        for step in &admitted.steps {
            admitted_at[step.index] = Some(&step.action);
        }
        for (i, &t) in expert_steps.iter().enumerate() {
            let row = t * a_dim..(t + 1) * a_dim;
            let (raw, clean) = (&r.actions[row.clone()], &r.clean[row.clone()]);
            self.totals.tally.push(raw, clean, admitted_at[t]);
            if let Some(&p) = i.checked_sub(1).and_then(|j| expert_steps.get(j)) {
                if p + 1 == t {
                    let prev = p * a_dim..(p + 1) * a_dim;
                    self.totals.tally.push_consecutive(
                        (&r.actions[prev.clone()], &r.clean[prev], admitted_at[p]),
                        (raw, clean, admitted_at[t]),
                    );
                }
            }
            // Every label counts (an unsupported one cannot be flagged); without a consensus
            // rule no label has a consensus and the run records no ceiling.
            let consensus = admitted.consensus.get(t).and_then(Option::as_deref);
            self.totals.ceiling.push(raw, clean, consensus);
            // The reference of `labels.policy_ceiling`: the policy's mean action as the
            // switching rule computed it during the episode (the policy has not been trained on
            // the episode's labels yet).
            let policy = r.policy.get(row);
            self.totals.policy_ceiling.push(raw, clean, policy);
            if let Some(records) = self.label_records.as_mut() {
                let (noise, corrupted) = crate::labels::label_noise(raw, clean);
                records.push(crate::labels::LabelRecord {
                    episode: episode_id,
                    step: t,
                    noise,
                    corrupted,
                    raw: raw.to_vec(),
                    clean: clean.to_vec(),
                    admitted: admitted_at[t].map(<[f32]>::to_vec),
                    consensus: consensus.map(<[f32]>::to_vec),
                    policy: policy.map(<[f32]>::to_vec).unwrap_or_default(),
                    novelty: r.novelty.get(t).copied().unwrap_or(f32::NAN),
                });
            }
        }
        let mut out = EpisodeLabels {
            expert_steps: expert_steps.len() as u64,
            filter: admitted.stats,
            ..Default::default()
        };
        let mut kept = vec![false; r.len()];
        let buffer_start = self.human.len();
        let epsilon = self.run.settings().probe_label_epsilon;
        for step in &admitted.steps {
            let t = step.index;
            kept[t] = true;
            let probed_action = (epsilon != 0.0 && !self.probed).then(|| {
                self.probed = true;
                nudge_first(&step.action, epsilon, &self.driver.env.action_bounds())
            });
            self.human.push(
                &r.pobs[t * s_dim..(t + 1) * s_dim],
                probed_action.as_deref().unwrap_or(&step.action),
                &r.clean[t * a_dim..(t + 1) * a_dim],
                true,
            );
            out.admitted += 1;
            out.changed += step.changed as u64;
            if r.corrupted[t] {
                if step.changed {
                    labels.noisy_corrected += 1;
                } else {
                    labels.noisy_admitted += 1;
                }
            }
        }
        labels.noisy_discarded += expert_steps
            .iter()
            .filter(|&&t| r.corrupted[t] && !kept[t])
            .count() as u64;
        self.judge_buffer(r, &admitted, buffer_start)?;
        if let Some(round) = self.round.as_mut() {
            round.filter.add(&admitted.stats);
        }
        Ok((out, admitted))
    }

    /// Ends the round in progress: trains the policy `bc_steps_per_iteration` more steps on the whole
    /// human buffer, evaluates it robot-only (the rollouts join the critic's data) and, unless this
    /// was the last planned round, trains the critic `critic_steps_per_iteration` steps.
    ///
    /// # Errors
    /// [`RunError::Offline`] for BC, [`RunError::NoRound`] when no episode was collected since the
    /// last round ended, model and environment errors.
    pub fn end_round(&mut self) -> Result<IterationRecord, RunError> {
        if self.online.is_none() {
            return Err(RunError::Offline(self.run.config().method));
        }
        let Some(round) = self.round.take() else {
            return Err(RunError::NoRound);
        };
        let it = self.rounds_done + 1;
        let seed = self.run.config().seed;
        let settings = self.run.settings().clone();
        self.report(Stage::Train, it);
        let weights = retrain_policy(
            &mut self.policy,
            &self.human,
            self.update,
            (
                settings.bc_steps_per_iteration,
                (self.driver.s_dim, self.driver.a_dim),
            ),
            seed,
            it,
        )?;
        if weights.is_some() {
            self.update_weights = weights;
        }
        self.report(Stage::Evaluate, it);
        let (sr, ret) = self.evaluation.run(
            &mut self.driver,
            &self.policy,
            Some(&mut self.critic_data),
            self.idm.as_mut().map(|(m, _)| m),
        )?;
        if it < settings.iterations {
            if let Some((m, r)) = self.idm.as_mut() {
                m.train(settings.bc_steps_per_iteration, r)?;
            }
        }
        if it < settings.iterations {
            if let Some(online) = self.online.as_mut() {
                online.critic.train(
                    &self.critic_data,
                    &self.policy,
                    settings.critic_steps_per_iteration,
                )?;
            }
        }
        let requery_steps = round.filter.requery_expert_steps;
        let expert_steps = round.log.expert_steps + requery_steps;
        let t = &mut self.totals;
        t.expert_steps += expert_steps;
        t.robot_steps += round.log.robot_steps;
        t.switches.add(&round.log.switches);
        t.filter.add(&round.filter);
        let record = IterationRecord {
            iteration: it,
            episodes: round.episodes,
            successes: round.successes,
            expert_steps,
            robot_steps: round.log.robot_steps,
            switches: round.log.switches,
            filter: round.filter,
            eval_success_rate: sr,
            eval_mean_return: ret,
        };
        self.iterations.push(record.clone());
        self.rounds_done = it;
        self.success_rate = sr;
        self.mean_return = ret;
        Ok(record)
    }

    /// One whole round: episodes until the round's step budget is spent, each collected and
    /// admitted, then [`Trainer::end_round`].
    pub fn round(&mut self) -> Result<IterationRecord, RunError> {
        loop {
            let episode = self.collect_episode()?;
            self.admit_episode(&episode)?;
            if self.round_budget_spent() {
                break;
            }
        }
        self.end_round()
    }

    /// Evaluates the trained policy on `final_eval_episodes` layouts not solved at reset and
    /// returns the run's result (final success with its interval, label quality of the final human
    /// buffer, totals, per-iteration records).
    ///
    /// # Errors
    /// Environment and model errors of the final evaluation.
    pub fn finish(mut self) -> Result<RunResult, RunError> {
        self.report(Stage::Evaluate, self.rounds_done);
        let final_eval = super::evaluation::final_evaluation(
            &mut self.driver,
            &self.policy,
            self.run.config().seed,
            self.run.settings().final_eval_episodes,
        )?;
        let (err_all, err_online, n_online) = self.human.errors(self.driver.a_dim);
        let mut labels = self.totals.labels;
        labels.label_error_mean = err_all;
        labels.buffer_size = self.human.len() as u64;
        labels.online = self.totals.tally.metrics();
        labels.ceiling = self.totals.ceiling.metrics();
        labels.policy_ceiling = self.totals.policy_ceiling.metrics();
        self.report(Stage::Done, self.rounds_done);
        let totals = self.totals;
        Ok(RunResult {
            config: self.run.config().clone(),
            success_rate: final_eval.success_rate,
            mean_return: final_eval.mean_return,
            expert_steps: totals.expert_steps,
            robot_steps: totals.robot_steps,
            switches: totals.switches,
            filter: totals.filter,
            labels,
            iterations: self.iterations,
            diagnostics: Some(Diagnostics {
                bc_loss_first: self.bc_losses.0,
                bc_loss_last: self.bc_losses.1,
                encoder_loss_first: self.encoder_loss.map(|l| l.0),
                encoder_loss_last: self.encoder_loss.map(|l| l.1),
                online_label_error_mean: err_online,
                online_labels: n_online,
                raw_online_label_error_mean: totals.raw_error_sum / totals.raw_labels.max(1) as f64,
                final_thresholds: self.online.is_some().then_some(self.thresholds),
                update_weights: self.update_weights,
            }),
            settings: Some(self.run.settings().clone()),
            final_eval: Some(final_eval),
            expert_share: totals.expert_steps as f64
                / (totals.expert_steps + totals.robot_steps).max(1) as f64,
            provenance: Some(crate::provenance::Provenance::current(
                self.run.settings(),
                "real",
            )),
            auto: self.gate.auto_record(),
            wall_seconds: self.started.elapsed().as_secs_f64(),
        })
    }
}

/// The bootstrap demonstrations of `config` (iteration 0's, the same every time).
fn bootstrap_demos(
    driver: &mut EnvDriver<'_>,
    config: &super::RunConfig,
) -> Result<Vec<Rollout>, RunError> {
    let mut demo_noise_rng = rng(config.seed, stream::DEMO_NOISE, 0);
    (0..config.demos)
        .map(|i| {
            driver.demo(
                derive_seed(config.seed, stream::DEMO_ENV, i as u64),
                &config.demo_noise,
                &mut demo_noise_rng,
            )
        })
        .collect()
}

/// The driver of `run` on `env`: the run's wind set on the environment ([`Env::set_wind`]), its
/// noise scale on every noisy label and the environment's gripper dimension for the noise
/// processes, as the bootstrap demos and every later episode use them.
fn run_driver<'a>(
    run: &ResolvedRun,
    env: &'a mut dyn Env,
    expert: &'a dyn Expert,
) -> Result<EnvDriver<'a>, RunError> {
    env.set_wind(run.settings().lander)?;
    let mut driver = EnvDriver::new(env, expert);
    driver.noise_scale.clone_from(&run.settings().noise_scale);
    driver.gripper = crate::noise::gripper_dim(run.config().env);
    Ok(driver)
}

/// The filter hook of `run` as [`Trainer::bootstrap`] builds it (the same bootstrap demos, encoder
/// and memory), without training a policy: what an offline replay of recorded episodes needs.
pub(crate) fn label_gate(
    run: &ResolvedRun,
    env: &mut dyn Env,
    expert: &dyn Expert,
) -> Result<LabelGate, RunError> {
    let mut driver = run_driver(run, env, expert)?;
    let dims = (driver.s_dim, driver.a_dim);
    let demos = bootstrap_demos(&mut driver, run.config())?;
    Ok(LabelGate::build(
        run.config(),
        run.settings(),
        &demos,
        &*driver.env,
        expert,
        dims,
    )?
    .0)
}

/// `idm-relabel`: each admitted online label of `r` is replaced by `idm`'s action for its
/// observed transition (clipped to the bounds) when the two differ by more than `tau`. Before the
/// model's first training the labels stay as they are.
fn idm_relabel(
    idm: &InverseDynamics,
    r: &Rollout,
    steps: &mut [consistency_core::AdmittedStep],
    tau: f32,
    (s_dim, a_dim): (usize, usize),
    (low, high): (&[f32], &[f32]),
) -> Result<(), RunError> {
    let mut o = Vec::with_capacity(steps.len() * s_dim);
    let mut next = Vec::with_capacity(steps.len() * s_dim);
    for step in steps.iter() {
        let t = step.index;
        let rows = r.pobs.get(t * s_dim..(t + 2) * s_dim).ok_or_else(|| {
            RunError::Config(format!("idm-relabel: step {t} has no next observation"))
        })?;
        o.extend_from_slice(&rows[..s_dim]);
        next.extend_from_slice(&rows[s_dim..]);
    }
    let Some(mut guess) = idm.predict(&o, &next)? else {
        return Ok(());
    };
    clip_rows(&mut guess, (low, high));
    for (step, g) in steps.iter_mut().zip(guess.chunks(a_dim)) {
        if l2(g, &step.action) > f64::from(tau) {
            let raw = &r.actions[step.index * a_dim..(step.index + 1) * a_dim];
            step.changed = g != raw;
            step.action = g.to_vec();
        }
    }
    Ok(())
}

/// An online label in the human buffer not yet judged by `auto`'s transition check
/// ([`Trainer::judge_buffer`]).
struct Unjudged {
    /// Its index in the human buffer.
    index: usize,
    /// Its step's observation and the next one.
    o: Vec<f32>,
    next: Vec<f32>,
    /// The label as recorded.
    raw: Vec<f32>,
}

/// `idm`'s transition evidence for every step of `r` (`None` before the models' first training):
/// the action each observed transition implies (clipped to the bounds) and how well the recorded
/// and the executed action explain it (forward-model errors).
fn transition_references(
    idm: &InverseDynamics,
    r: &Rollout,
    (s_dim, a_dim): (usize, usize),
    bounds: (&[f32], &[f32]),
) -> Result<Option<Transitions>, RunError> {
    let n = r.len();
    let rows = r.pobs.get(..(n + 1) * s_dim).ok_or_else(|| {
        RunError::Config("transition check: the episode has no final observation".into())
    })?;
    transition_evidence(
        idm,
        (&rows[..n * s_dim], &rows[s_dim..]),
        &r.actions[..n * a_dim],
        Some(&r.executed[..n * a_dim]),
        bounds,
    )
}

/// `idm`'s evidence for the transitions `o[i] → next[i]` (flat) recorded with `labels[i]` and,
/// when known, executed as `executed[i]` (without it, `executed_fit` is empty).
fn transition_evidence(
    idm: &InverseDynamics,
    (o, next): (&[f32], &[f32]),
    labels: &[f32],
    executed: Option<&[f32]>,
    bounds: (&[f32], &[f32]),
) -> Result<Option<Transitions>, RunError> {
    let Some(mut implied) = idm.predict(o, next)? else {
        return Ok(None);
    };
    clip_rows(&mut implied, bounds);
    let mut sets: Vec<&[f32]> = vec![labels, &implied];
    sets.extend(executed);
    let Some(mut fits) = idm.forward_errors(o, next, &sets)? else {
        return Ok(None);
    };
    let executed_fit = if executed.is_some() {
        fits.pop().unwrap_or_default()
    } else {
        Vec::new()
    };
    let implied_fit = fits.pop().unwrap_or_default();
    let label_fit = fits.pop().unwrap_or_default();
    Ok(Some(Transitions {
        implied,
        label_fit,
        executed_fit,
        implied_fit,
    }))
}

/// `action` with `epsilon` added to its first dimension, or subtracted when adding would leave
/// the bounds `(low, high)` (the `probe_label_epsilon` probe).
fn nudge_first(action: &[f32], epsilon: f32, (low, high): &(Vec<f32>, Vec<f32>)) -> Vec<f32> {
    let mut a = action.to_vec();
    if let (Some(v), Some(&lo), Some(&hi)) = (a.first_mut(), low.first(), high.first()) {
        *v = if (lo..=hi).contains(&(*v + epsilon)) {
            *v + epsilon
        } else {
            *v - epsilon
        };
    }
    a
}
