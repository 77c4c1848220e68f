//! The learning loop: bootstrap BC, ThriftyDAgger collection with novelty/risk switching, and the
//! Consistency-IL post-episode filter in front of the human buffer.

use super::progress::{ProgressEvent, Stage};
use super::settings::Settings;
use super::thrifty::{quantile, Thresholds};
use super::{
    FilterCounts, IterationRecord, LabelQuality, Method, RequeryMode, RunConfig, RunError,
    RunResult, Switches,
};
use crate::env::{Env, Expert, Step};
use crate::models::{EnsemblePolicy, LstmEncoder, QData, TwinCritic};
use crate::noise::NoiseSpec;
use consistency_core::{
    AdmissionRule, ConsistencyFilter, ConsistencyRule, CosineMemory, Episode, FilterConfig,
    FilterStats, RequeryOracle, RequeryPolicy, Segment, SimilarityGate,
};
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::time::Instant;

/// Independent random streams of a run, derived from the run seed.
mod stream {
    pub const DEMO_ENV: u64 = 1;
    pub const DEMO_NOISE: u64 = 2;
    pub const FEEDBACK_NOISE: u64 = 3;
    pub const ONLINE_ENV: u64 = 4;
    pub const EVAL_ENV: u64 = 5;
    pub const POLICY_INIT: u64 = 6;
    pub const POLICY_TRAIN: u64 = 7;
    pub const CRITIC_INIT: u64 = 8;
    pub const CRITIC_TRAIN: u64 = 9;
    pub const ENCODER: u64 = 10;
    pub const HOLDOUT: u64 = 11;
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A 64-bit seed for item `index` of random stream `stream` of run `seed`.
pub fn derive_seed(seed: u64, stream: u64, index: u64) -> u64 {
    splitmix64(splitmix64(seed ^ splitmix64(stream)) ^ index)
}

fn rng(seed: u64, stream: u64, index: u64) -> StdRng {
    StdRng::seed_from_u64(derive_seed(seed, stream, index))
}

/// One recorded episode.
#[derive(Debug, Default, Clone)]
struct Rollout {
    /// Full observations o_0..o_T (T + 1 rows).
    full_obs: Vec<Vec<f32>>,
    /// Policy observations, flat (T + 1) × S.
    pobs: Vec<f32>,
    /// Executed actions, flat T × A (the label for expert steps).
    actions: Vec<f32>,
    /// Clean expert actions, flat T × A (zeros on robot steps).
    clean: Vec<f32>,
    /// Whether the label at t was corrupted by noise.
    corrupted: Vec<bool>,
    /// Expert in control at t.
    expert: Vec<bool>,
    /// Rewards, T.
    rewards: Vec<f32>,
    /// Return.
    ret: f64,
    /// Episode-level success.
    success: bool,
    /// Ended by termination (not truncation).
    terminated: bool,
}

impl Rollout {
    fn len(&self) -> usize {
        self.rewards.len()
    }

    fn start(&mut self, obs: Vec<f32>, s_dim: usize) -> Result<(), RunError> {
        if obs.len() < s_dim {
            return Err(RunError::Observation {
                expected: s_dim,
                got: obs.len(),
            });
        }
        self.pobs.extend_from_slice(&obs[..s_dim]);
        self.full_obs.push(obs);
        Ok(())
    }

    fn push(
        &mut self,
        action: &[f32],
        clean: &[f32],
        corrupted: bool,
        expert: bool,
        step: &Step,
        s_dim: usize,
    ) -> Result<(), RunError> {
        self.actions.extend_from_slice(action);
        self.clean.extend_from_slice(clean);
        self.corrupted.push(corrupted);
        self.expert.push(expert);
        self.rewards.push(step.reward);
        self.ret += step.reward as f64;
        self.start(step.obs.clone(), s_dim)
    }

    /// Appends this rollout's transitions with the reference's success backup: reward 1 and done on
    /// the last transition of a successful episode, done without reward on other terminations.
    fn add_to(&self, q: &mut QData, s_dim: usize, a_dim: usize) {
        let t_len = self.len();
        for t in 0..t_len {
            let last = t + 1 == t_len;
            let reward = if last && self.success { 1.0 } else { 0.0 };
            let done = last && (self.success || self.terminated);
            q.push(
                &self.pobs[t * s_dim..(t + 1) * s_dim],
                &self.actions[t * a_dim..(t + 1) * a_dim],
                reward,
                &self.pobs[(t + 1) * s_dim..(t + 2) * s_dim],
                done,
            );
        }
    }

    /// Steps `start..start + len` as an all-expert episode (one filter candidate).
    fn chunk(
        &self,
        id: u64,
        start: usize,
        len: usize,
        s_dim: usize,
        a_dim: usize,
    ) -> Result<Episode, RunError> {
        Ok(Episode::demonstration(
            id,
            self.pobs[start * s_dim..(start + len) * s_dim].to_vec(),
            s_dim,
            self.actions[start * a_dim..(start + len) * a_dim].to_vec(),
            a_dim,
            self.rewards[start..start + len].to_vec(),
        )?)
    }

    fn episode(&self, id: u64, s_dim: usize, a_dim: usize) -> Result<Episode, RunError> {
        let t = self.len();
        Ok(Episode::new(
            id,
            self.pobs[..t * s_dim].to_vec(),
            s_dim,
            self.actions.clone(),
            a_dim,
            self.rewards.clone(),
            self.expert.clone(),
        )?)
    }
}

/// The human buffer: policy observations and admitted labels, with the clean expert action beside
/// every label.
#[derive(Debug, Default)]
struct HumanBuffer {
    obs: Vec<f32>,
    labels: Vec<f32>,
    clean: Vec<f32>,
    online: Vec<bool>,
}

impl HumanBuffer {
    fn push(&mut self, obs: &[f32], label: &[f32], clean: &[f32], online: bool) {
        self.obs.extend_from_slice(obs);
        self.labels.extend_from_slice(label);
        self.clean.extend_from_slice(clean);
        self.online.push(online);
    }

    fn len(&self) -> usize {
        self.online.len()
    }

    /// (mean error over all labels, mean error over online labels, online count).
    fn errors(&self, a_dim: usize) -> (f64, f64, u64) {
        let (mut all, mut online, mut n_online) = (0.0, 0.0, 0u64);
        for i in 0..self.len() {
            let e = l2(
                &self.labels[i * a_dim..(i + 1) * a_dim],
                &self.clean[i * a_dim..(i + 1) * a_dim],
            );
            all += e;
            if self.online[i] {
                online += e;
                n_online += 1;
            }
        }
        let n = self.len().max(1) as f64;
        (
            all / n,
            if n_online > 0 {
                online / n_online as f64
            } else {
                0.0
            },
            n_online,
        )
    }
}

struct Ctx<'a> {
    env: &'a mut dyn Env,
    expert: &'a dyn Expert,
    s_dim: usize,
    a_dim: usize,
    low: Vec<f32>,
    high: Vec<f32>,
    max_steps: usize,
}

impl Ctx<'_> {
    fn reset(&mut self, seed: u64) -> Result<Rollout, RunError> {
        let mut r = Rollout::default();
        let obs = self.env.reset(seed);
        r.start(obs, self.s_dim)?;
        Ok(r)
    }

    /// One expert-controlled step: the clean expert action at `obs`, corrupted by `noise` (`which`
    /// names the noise in errors), executed, and recorded in `r` with the clean action beside it.
    /// Returns the executed (noisy) label and the step.
    fn expert_step(
        &mut self,
        r: &mut Rollout,
        obs: &[f32],
        noise: &NoiseSpec,
        which: &'static str,
        rng: &mut StdRng,
    ) -> Result<(Vec<f32>, Step), RunError> {
        let clean = self.expert.act(obs);
        let label = noise
            .corrupt(&clean, &self.low, &self.high, rng)
            .map_err(|source| RunError::Noise { which, source })?;
        let step = self.env.step(&label.action)?;
        r.push(
            &label.action,
            &clean,
            label.corrupted,
            true,
            &step,
            self.s_dim,
        )?;
        Ok((label.action, step))
    }

    fn finish(&self, r: &mut Rollout, last: &Step) {
        r.terminated = last.terminated;
        r.success = self.env.episode_success(r.ret, last);
    }

    /// An expert demonstration; the executed action is the (noisy) label.
    fn demo(
        &mut self,
        seed: u64,
        noise: &NoiseSpec,
        rng: &mut StdRng,
    ) -> Result<Rollout, RunError> {
        let mut r = self.reset(seed)?;
        for _ in 0..self.max_steps {
            let obs = r.full_obs.last().cloned().unwrap_or_default();
            let (_, step) = self.expert_step(&mut r, &obs, noise, "demo", rng)?;
            if step.terminated || step.truncated {
                self.finish(&mut r, &step);
                break;
            }
        }
        Ok(r)
    }

    /// A robot-only episode with the ensemble mean.
    fn evaluate(&mut self, seed: u64, policy: &EnsemblePolicy) -> Result<Rollout, RunError> {
        let mut r = self.reset(seed)?;
        let zeros = vec![0.0; self.a_dim];
        for t in 0..self.max_steps {
            let (action, _) = policy.act(&r.pobs[t * self.s_dim..(t + 1) * self.s_dim])?;
            let step = self.env.step(&action)?;
            r.push(&action, &zeros, false, false, &step, self.s_dim)?;
            if step.terminated || step.truncated {
                self.finish(&mut r, &step);
                break;
            }
        }
        Ok(r)
    }
}

/// Per-iteration switching state and statistics.
#[derive(Debug, Default)]
struct SwitchLog {
    switches: Switches,
    robot_novelty: Vec<f32>,
    robot_q: Vec<f32>,
    expert_steps: u64,
    robot_steps: u64,
}

impl Ctx<'_> {
    /// One online episode with ThriftyDAgger switching.
    #[allow(clippy::too_many_arguments)]
    fn online(
        &mut self,
        seed: u64,
        policy: &EnsemblePolicy,
        critic: &TwinCritic,
        th: &Thresholds,
        min_takeover: usize,
        noise: &NoiseSpec,
        rng: &mut StdRng,
        log: &mut SwitchLog,
    ) -> Result<Rollout, RunError> {
        let mut r = self.reset(seed)?;
        let mut expert_mode = false;
        let mut takeover = 0usize;
        let zeros = vec![0.0; self.a_dim];
        for t in 0..self.max_steps {
            let s = r.pobs[t * self.s_dim..(t + 1) * self.s_dim].to_vec();
            let (robot_action, novelty) = policy.act(&s)?;
            let q = critic.q(&s, &robot_action)?;
            if !expert_mode {
                log.robot_novelty.push(novelty);
                log.robot_q.push(q);
                if novelty > th.beta_h {
                    log.switches.novelty += 1;
                    expert_mode = true;
                    takeover = 0;
                } else if q < th.eps_h {
                    log.switches.risk += 1;
                    expert_mode = true;
                    takeover = 0;
                }
            }
            let step = if expert_mode {
                let obs = r.full_obs[t].clone();
                let (label, step) = self.expert_step(&mut r, &obs, noise, "feedback", rng)?;
                log.expert_steps += 1;
                takeover += 1;
                let gap: f32 = robot_action
                    .iter()
                    .zip(&label)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum();
                if takeover >= min_takeover && gap < th.beta_r && q > th.eps_r {
                    log.switches.back += 1;
                    expert_mode = false;
                }
                step
            } else {
                let step = self.env.step(&robot_action)?;
                r.push(&robot_action, &zeros, false, false, &step, self.s_dim)?;
                log.robot_steps += 1;
                step
            };
            if step.terminated || step.truncated {
                self.finish(&mut r, &step);
                break;
            }
        }
        Ok(r)
    }
}

/// The admitted steps of one episode after filtering all its segments.
struct FilterOutputSteps {
    admitted: Vec<consistency_core::AdmittedStep>,
}

/// Candidate segments of an episode: every maximal run of expert steps, cut into pieces of `len`
/// steps with the remainder joined to the last piece (runs shorter than `len` stay whole and pass
/// through the filter). Returns `(start, length)` pairs in episode order.
pub(crate) fn segments_of(expert: &[bool], len: usize) -> Vec<(usize, usize)> {
    let len = len.max(1);
    let mut out = Vec::new();
    let mut t = 0;
    while t < expert.len() {
        if !expert[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < expert.len() && expert[t] {
            t += 1;
        }
        let run = t - start;
        if run < len {
            out.push((start, run));
            continue;
        }
        let pieces = run / len;
        for p in 0..pieces {
            let piece_len = if p + 1 == pieces { run - p * len } else { len };
            out.push((start + p * len, piece_len));
        }
    }
    out
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn counts(s: &FilterStats) -> FilterCounts {
    FilterCounts {
        kept: s.kept,
        corrected: s.corrected,
        requeried: s.requeried,
        discarded: s.discarded,
        passed_through: s.passed_through,
        steps_changed: s.steps_changed,
    }
}

fn add_counts(a: &mut FilterCounts, b: &FilterCounts) {
    a.kept += b.kept;
    a.corrected += b.corrected;
    a.requeried += b.requeried;
    a.discarded += b.discarded;
    a.passed_through += b.passed_through;
    a.steps_changed += b.steps_changed;
}

fn add_switches(a: &mut Switches, b: &Switches) {
    a.novelty += b.novelty;
    a.risk += b.risk;
    a.back += b.back;
}

type Filter = ConsistencyFilter<LstmEncoder, CosineMemory, Box<dyn AdmissionRule>>;

/// Windows of `len` steps (stride ⌈len/2⌉) of the bootstrap demos, labelled with the majority expert
/// phase of their steps (ties → lowest phase index).
fn phase_segments(
    demos: &[Rollout],
    expert: &dyn Expert,
    len: usize,
    s_dim: usize,
    a_dim: usize,
) -> Result<(Vec<Segment>, Vec<usize>), RunError> {
    let stride = len.div_ceil(2).max(1);
    let (mut segs, mut labels) = (Vec::new(), Vec::new());
    for (i, d) in demos.iter().enumerate() {
        let ep = d.episode(i as u64, s_dim, a_dim)?;
        let mut start = 0;
        while start + len <= d.len() {
            let mut votes = vec![0usize; expert.phase_names().len().max(1)];
            for t in start..start + len {
                let p = expert.phase(&d.full_obs[t]);
                if p >= votes.len() {
                    votes.resize(p + 1, 0);
                }
                votes[p] += 1;
            }
            let best = votes
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
                .map(|(p, _)| p)
                .unwrap_or(0);
            segs.push(ep.segment(start, len, consistency_core::Source::Bootstrap)?);
            labels.push(best);
            start += stride;
        }
    }
    Ok((segs, labels))
}

/// Runs one experiment on the given environment and expert (the same pair every time for a
/// reproducible result). See [`super::execute`] for the entry point that builds them from the config.
pub fn execute_with(
    config: &RunConfig,
    settings: &Settings,
    env: &mut dyn Env,
    expert: &dyn Expert,
    progress: &dyn Fn(ProgressEvent),
) -> Result<RunResult, RunError> {
    let started = Instant::now();
    config.validate()?;
    settings.validate()?;
    let settings = settings.clone();
    let seed = config.seed;
    let (low, high) = env.action_bounds();
    let mut ctx = Ctx {
        s_dim: env.policy_obs_dim(),
        a_dim: env.act_dim(),
        max_steps: env.max_episode_steps().max(1),
        low,
        high,
        env,
        expert,
    };
    let (s_dim, a_dim) = (ctx.s_dim, ctx.a_dim);
    let online = config.method.is_online();
    let report = |stage, iteration, success_rate| {
        progress(ProgressEvent {
            stage,
            iteration,
            iterations: if online { settings.iterations } else { 0 },
            success_rate,
        })
    };

    // --- Iteration 0: bootstrap demonstrations.
    report(Stage::Demos, 0, None);
    let mut demo_noise_rng = rng(seed, stream::DEMO_NOISE, 0);
    let mut demos = Vec::with_capacity(config.demos);
    let mut human = HumanBuffer::default();
    let mut qdata = QData::default();
    for i in 0..config.demos {
        let d = ctx.demo(
            derive_seed(seed, stream::DEMO_ENV, i as u64),
            &config.demo_noise,
            &mut demo_noise_rng,
        )?;
        for t in 0..d.len() {
            human.push(
                &d.pobs[t * s_dim..(t + 1) * s_dim],
                &d.actions[t * a_dim..(t + 1) * a_dim],
                &d.clean[t * a_dim..(t + 1) * a_dim],
                false,
            );
        }
        d.add_to(&mut qdata, s_dim, a_dim);
        demos.push(d);
    }
    if human.len() == 0 {
        return Err(RunError::Config(
            "the bootstrap demonstrations contain no steps".into(),
        ));
    }

    // Encoder pre-training and filter memory for the consistency methods.
    let mut filter: Option<Filter> = None;
    let mut encoder_loss = None;
    if matches!(
        config.method,
        Method::SimilarityOnly | Method::NoRequery | Method::Full
    ) {
        report(Stage::Encoder, 0, None);
        let mut enc_rng = rng(seed, stream::ENCODER, 0);
        let mut encoder = LstmEncoder::new(s_dim, a_dim, settings.encoder, &mut enc_rng)?;
        let (segs, labels) = phase_segments(&demos, expert, settings.segment_len, s_dim, a_dim)?;
        if segs.len() >= 2 {
            let losses = encoder.pretrain(&segs, &labels, settings.encoder_steps, &mut enc_rng)?;
            encoder_loss = Some((
                losses.first().copied().unwrap_or(0.0),
                losses.last().copied().unwrap_or(0.0),
            ));
        }
        let rule: Box<dyn AdmissionRule> = match config.method {
            Method::SimilarityOnly => Box::new(SimilarityGate::new(settings.rule.tau_sim)?),
            _ => Box::new(ConsistencyRule::new(settings.rule)?),
        };
        let requery = match (config.method, config.requery) {
            (Method::Full, RequeryMode::Proposal) => RequeryPolicy::Substitute,
            (Method::Full, RequeryMode::Expert) => RequeryPolicy::AskExpert,
            _ => RequeryPolicy::Drop,
        };
        let dim = consistency_core::SegmentEncoder::dim(&encoder);
        let mut f = ConsistencyFilter::new(
            encoder,
            CosineMemory::new(dim)?,
            rule,
            FilterConfig {
                segment_len: settings.segment_len,
                requery,
            },
        )?;
        for (i, d) in demos.iter().enumerate() {
            f.seed_demo(&d.episode(i as u64, s_dim, a_dim)?)?;
        }
        filter = Some(f);
    }

    // Initial BC.
    report(Stage::Train, 0, None);
    let mut train_rng = rng(seed, stream::POLICY_TRAIN, 0);
    let mut policy = EnsemblePolicy::new(
        s_dim,
        a_dim,
        &ctx.low,
        &ctx.high,
        settings.ensemble,
        &mut rng(seed, stream::POLICY_INIT, 0),
    )?;
    let n0 = human.len();
    let mut holdout: Vec<usize> = Vec::new();
    let mut train_idx: Vec<usize> = (0..n0).collect();
    if online {
        let k = (settings.holdout_fraction * n0 as f32).floor() as usize;
        if k >= 1 && k < n0 {
            let mut hrng = rng(seed, stream::HOLDOUT, 0);
            rand::seq::SliceRandom::shuffle(train_idx.as_mut_slice(), &mut hrng);
            holdout = train_idx.split_off(n0 - k);
            train_idx.sort_unstable();
            holdout.sort_unstable();
        }
    }
    let gather = |idx: &[usize], data: &[f32], w: usize| -> Vec<f32> {
        idx.iter()
            .flat_map(|&i| data[i * w..(i + 1) * w].iter().copied())
            .collect()
    };
    let (tr_obs, tr_act) = (
        gather(&train_idx, &human.obs, s_dim),
        gather(&train_idx, &human.labels, a_dim),
    );
    let bc_losses = policy.train(&tr_obs, &tr_act, settings.bc_initial_steps, &mut train_rng)?;

    let mut thresholds = Thresholds {
        beta_h: f32::INFINITY,
        beta_r: 0.0,
        eps_h: settings.initial_eps_h,
        eps_r: settings.initial_eps_r,
    };
    if online {
        thresholds.beta_r = policy.mean_squared_error(&tr_obs, &tr_act)?;
        let novelty_obs = if holdout.is_empty() {
            tr_obs.clone()
        } else {
            gather(&holdout, &human.obs, s_dim)
        };
        let nov = policy.predict(&novelty_obs)?.novelty;
        thresholds.beta_h = quantile(&nov, 1.0 - settings.target_rate).unwrap_or(f32::INFINITY);
    }

    // Evaluation (same episode seeds after every iteration).
    let eval_seeds: Vec<u64> = (0..settings.eval_episodes as u64)
        .map(|j| derive_seed(seed, stream::EVAL_ENV, j))
        .collect();
    let evaluate = |ctx: &mut Ctx,
                    policy: &EnsemblePolicy,
                    qdata: &mut QData|
     -> Result<(f64, f64), RunError> {
        let (mut succ, mut ret) = (0usize, 0.0f64);
        for &s in &eval_seeds {
            let r = ctx.evaluate(s, policy)?;
            succ += r.success as usize;
            ret += r.ret;
            if online {
                r.add_to(qdata, s_dim, a_dim);
            }
        }
        Ok((
            succ as f64 / eval_seeds.len() as f64,
            ret / eval_seeds.len() as f64,
        ))
    };
    report(Stage::Evaluate, 0, None);
    let (sr0, ret0) = evaluate(&mut ctx, &policy, &mut qdata)?;
    let mut iterations = vec![IterationRecord {
        iteration: 0,
        episodes: config.demos as u64,
        successes: demos.iter().filter(|d| d.success).count() as u64,
        expert_steps: 0,
        robot_steps: 0,
        switches: Switches::default(),
        filter: FilterCounts::default(),
        eval_success_rate: sr0,
        eval_mean_return: ret0,
    }];
    let (mut success_rate, mut mean_return) = (sr0, ret0);

    let mut totals = Totals::default();
    if online {
        let mut critic = TwinCritic::new(
            s_dim,
            a_dim,
            settings.critic,
            &mut rng(seed, stream::CRITIC_INIT, 0),
        )?;
        let mut critic_rng = rng(seed, stream::CRITIC_TRAIN, 0);
        report(Stage::Train, 0, Some(sr0));
        critic.train(
            &qdata,
            &policy,
            settings.critic_initial_steps,
            &mut critic_rng,
        )?;
        let mut feedback_rng = rng(seed, stream::FEEDBACK_NOISE, 0);
        let mut episode_id = config.demos as u64;
        let mut online_episode = 0u64;
        for it in 1..=settings.iterations {
            report(Stage::Collect, it, Some(success_rate));
            let mut log = SwitchLog::default();
            let mut it_filter = FilterCounts::default();
            let (mut episodes, mut successes, mut requery_steps) = (0u64, 0u64, 0u64);
            let mut steps = 0usize;
            while steps < settings.steps_per_iteration.max(1) {
                let r = ctx.online(
                    derive_seed(seed, stream::ONLINE_ENV, online_episode),
                    &policy,
                    &critic,
                    &thresholds,
                    settings.segment_len,
                    &config.feedback_noise,
                    &mut feedback_rng,
                    &mut log,
                )?;
                online_episode += 1;
                episodes += 1;
                successes += r.success as u64;
                steps += r.len();
                r.add_to(&mut qdata, s_dim, a_dim);
                let noisy = r
                    .corrupted
                    .iter()
                    .zip(&r.expert)
                    .filter(|(c, e)| **c && **e)
                    .count() as u64;
                totals.labels.noisy_labels += noisy;
                for t in (0..r.len()).filter(|&t| r.expert[t]) {
                    totals.raw_error_sum += l2(
                        &r.actions[t * a_dim..(t + 1) * a_dim],
                        &r.clean[t * a_dim..(t + 1) * a_dim],
                    );
                    totals.raw_labels += 1;
                }
                match filter.as_mut() {
                    None => {
                        for t in (0..r.len()).filter(|&t| r.expert[t]) {
                            human.push(
                                &r.pobs[t * s_dim..(t + 1) * s_dim],
                                &r.actions[t * a_dim..(t + 1) * a_dim],
                                &r.clean[t * a_dim..(t + 1) * a_dim],
                                true,
                            );
                        }
                        totals.labels.noisy_admitted += noisy;
                    }
                    Some(f) => {
                        let mut out_admitted = Vec::new();
                        let mut asked = 0u64;
                        let (ctx_expert, low, high) =
                            (ctx.expert, ctx.low.clone(), ctx.high.clone());
                        let full_obs = &r.full_obs;
                        let fb = &config.feedback_noise;
                        // Each takeover is cut into segments of L steps (the last one takes the
                        // remainder, so L ≤ length < 2L); each segment is one candidate (paper §3).
                        for (offset, len) in segments_of(&r.expert, settings.segment_len) {
                            let chunk = r.chunk(episode_id, offset, len, s_dim, a_dim)?;
                            let frng = &mut feedback_rng;
                            let mut oracle = |seg: &Segment,
                                              _proposal: &[f32]|
                             -> Option<Vec<f32>> {
                                let start = offset + seg.origin().start;
                                let mut out = Vec::with_capacity(seg.len() * a_dim);
                                for t in start..start + seg.len() {
                                    let clean = ctx_expert.act(full_obs.get(t)?);
                                    out.extend(fb.corrupt(&clean, &low, &high, frng).ok()?.action);
                                    asked += 1;
                                }
                                Some(out)
                            };
                            let out =
                                f.filter_episode(&chunk, &mut oracle as &mut dyn RequeryOracle)?;
                            add_counts(&mut it_filter, &counts(&out.stats));
                            out_admitted.extend(out.admitted.into_iter().map(|mut a| {
                                a.index += offset;
                                a
                            }));
                        }
                        requery_steps += asked;
                        let out = FilterOutputSteps {
                            admitted: out_admitted,
                        };
                        let mut admitted = vec![false; r.len()];
                        for step in &out.admitted {
                            let t = step.index;
                            admitted[t] = true;
                            human.push(
                                &r.pobs[t * s_dim..(t + 1) * s_dim],
                                &step.action,
                                &r.clean[t * a_dim..(t + 1) * a_dim],
                                true,
                            );
                            if r.corrupted[t] {
                                if step.changed {
                                    totals.labels.noisy_corrected += 1;
                                } else {
                                    totals.labels.noisy_admitted += 1;
                                }
                            }
                        }
                        totals.labels.noisy_discarded += (0..r.len())
                            .filter(|&t| r.expert[t] && r.corrupted[t] && !admitted[t])
                            .count()
                            as u64;
                    }
                }
                episode_id += 1;
                if log.robot_novelty.len() > settings.refit_min_samples {
                    thresholds.refit(&log.robot_novelty, &log.robot_q, settings.target_rate);
                }
            }
            report(Stage::Train, it, Some(success_rate));
            policy.train(
                &human.obs,
                &human.labels,
                settings.bc_steps_per_iteration,
                &mut rng(seed, stream::POLICY_TRAIN, it as u64),
            )?;
            report(Stage::Evaluate, it, Some(success_rate));
            let (sr, ret) = evaluate(&mut ctx, &policy, &mut qdata)?;
            if it < settings.iterations {
                critic.train(
                    &qdata,
                    &policy,
                    settings.critic_steps_per_iteration,
                    &mut critic_rng,
                )?;
            }
            let expert_steps = log.expert_steps + requery_steps;
            totals.expert_steps += expert_steps;
            totals.robot_steps += log.robot_steps;
            add_switches(&mut totals.switches, &log.switches);
            add_counts(&mut totals.filter, &it_filter);
            iterations.push(IterationRecord {
                iteration: it,
                episodes,
                successes,
                expert_steps,
                robot_steps: log.robot_steps,
                switches: log.switches,
                filter: it_filter,
                eval_success_rate: sr,
                eval_mean_return: ret,
            });
            success_rate = sr;
            mean_return = ret;
        }
    }

    let (err_all, err_online, n_online) = human.errors(a_dim);
    let mut labels = totals.labels;
    labels.label_error_mean = err_all;
    labels.buffer_size = human.len() as u64;
    report(
        Stage::Done,
        if online { settings.iterations } else { 0 },
        Some(success_rate),
    );
    Ok(RunResult {
        config: config.clone(),
        success_rate,
        mean_return,
        expert_steps: totals.expert_steps,
        robot_steps: totals.robot_steps,
        switches: totals.switches,
        filter: totals.filter,
        labels,
        iterations,
        diagnostics: Some(super::Diagnostics {
            bc_loss_first: bc_losses.first().copied().unwrap_or(0.0),
            bc_loss_last: bc_losses.last().copied().unwrap_or(0.0),
            encoder_loss_first: encoder_loss.map(|l| l.0),
            encoder_loss_last: encoder_loss.map(|l| l.1),
            online_label_error_mean: err_online,
            online_labels: n_online,
            raw_online_label_error_mean: totals.raw_error_sum / totals.raw_labels.max(1) as f64,
            final_thresholds: online.then_some(thresholds),
        }),
        settings: Some(settings),
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

#[derive(Debug, Default)]
struct Totals {
    expert_steps: u64,
    robot_steps: u64,
    switches: Switches,
    filter: FilterCounts,
    labels: LabelQuality,
    raw_error_sum: f64,
    raw_labels: u64,
}

#[cfg(test)]
mod tests {
    use super::segments_of;

    #[test]
    fn takeovers_are_cut_into_segments_of_l_to_2l_steps() {
        let flags: Vec<bool> = "..EEE.EEEEEEEEEEEEE..EEEEEEEE"
            .chars()
            .map(|c| c == 'E')
            .collect();
        // Runs: 2..5 (3 steps, short), 6..19 (13 steps → 5 + 8), 21..29 (8 steps → 8).
        assert_eq!(
            segments_of(&flags, 5),
            vec![(2, 3), (6, 5), (11, 8), (21, 8)]
        );
        assert_eq!(segments_of(&flags, 100), vec![(2, 3), (6, 13), (21, 8)]);
        assert!(segments_of(&[false; 4], 3).is_empty());
    }
}
