//! The filter hook: which expert labels of a finished episode reach the human buffer.
//!
//! [`LabelGate::AdmitAll`] admits every expert step as labelled (BC's demos, ThriftyDAgger);
//! [`LabelGate::Oracle`] admits the clean expert action instead (the ceiling). The consistency
//! methods send the episode through [`consistency_core::ConsistencyFilter::filter_episode`], which
//! cuts every takeover into candidates of L ≤ length < 2L steps (shorter takeovers pass through;
//! paper §3). Rule family `paper`: the LSTM + SupCon encoder over states and actions with
//! `SimilarityGate` / `ConsistencyRule`. Rule family `consensus`: per-step context features from
//! [`Env::context`], standardised on the bootstrap demos, the [`ContextEncoder`] (which never reads
//! the labels) and `SimilarityGate` / [`ConsensusRule`]; with
//! [`Settings::transition_context_gain`] each step's context is followed by its change over the
//! step ([`ContextMap`]). A requery asks the caller's `relabel` function for fresh (noisy) labels.

use super::auto::{AutoState, Replace};
use super::rollout::Rollout;
use super::seeds::{rng, stream};
use super::settings::{ChangedLabels, CleanLabelProbe, Settings};
use super::{FilterKind, Method, RuleFamily, RunConfig, RunError};
use crate::env::{Env, Expert};
use crate::models::LstmEncoder;
use consistency_core::{
    AdmittedStep, AnyRule, BlockReport, ConsensusRule, ConsistencyFilter, ConsistencyRule,
    ContextEncoder, CosineMemory, Episode, FilterConfig, FilterStats, RequeryOracle, RequeryPolicy,
    ResidualTally, Segment, SegmentEncoder, SimilarityGate, Source, Standardizer,
};

type Filter = ConsistencyFilter<Box<dyn SegmentEncoder>, CosineMemory, AnyRule>;

/// The gate in front of the human buffer.
pub(crate) enum LabelGate {
    /// Every expert label is admitted unchanged.
    AdmitAll,
    /// Every expert step is admitted with its clean expert action (the ceiling of any filter).
    Oracle,
    /// Every takeover segment goes through the consistency filter; with `contexts`, segments carry
    /// standardised context features.
    Filter {
        /// The filter.
        filter: Box<Filter>,
        /// The per-step contexts (rule family `consensus`).
        contexts: Option<ContextMap>,
        /// The run-level noise gate ([`super::settings::RunGate`]), when on.
        run_gate: Option<RunGateState>,
        /// [`Settings::probe_clean_labels`].
        probe: CleanLabelProbe,
        /// [`Settings::changed_labels`].
        changed: ChangedLabels,
        /// `--rule auto`: the configuration chosen from the data ([`super::auto`]).
        auto: Option<Box<AutoState>>,
    },
}

/// The transition evidence of every step of an episode (flat, step-major), from the run's
/// dynamics models ([`super::alternatives::InverseDynamics`]).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Transitions {
    /// The action each observed transition implies (inverse dynamics), `a_dim` values a step.
    pub(crate) implied: Vec<f32>,
    /// How badly the recorded label explains the transition (forward-model error), one a step.
    pub(crate) label_fit: Vec<f32>,
    /// The same for the executed action, one a step.
    pub(crate) executed_fit: Vec<f32>,
    /// The same for the implied action, one a step.
    pub(crate) implied_fit: Vec<f32>,
}

impl Transitions {
    /// How much worse step `t`'s recorded label explains its transition than the implied action
    /// (`auto`'s h_t).
    pub(crate) fn label_contrast(&self, t: usize) -> Option<f32> {
        Some(self.label_fit.get(t)? - self.implied_fit.get(t)?)
    }

    /// The squared distance of step `t`'s label (`labels`, `a_dim` values a step as
    /// [`Transitions::implied`]) to the implied action.
    pub(crate) fn label_distance(&self, t: usize, labels: &[f32]) -> Option<f32> {
        let a_dim = self.implied.len().checked_div(self.label_fit.len())?;
        let row = t * a_dim..(t + 1) * a_dim;
        let (l, i) = (labels.get(row.clone())?, self.implied.get(row)?);
        Some(l.iter().zip(i).map(|(l, i)| (l - i) * (l - i)).sum())
    }

    /// The same for the executed action (`auto`'s e_t on the robot's steps).
    pub(crate) fn executed_contrast(&self, t: usize) -> Option<f32> {
        Some(self.executed_fit.get(t)? - self.implied_fit.get(t)?)
    }
}

/// Replaces each of `steps` whose recorded label explains its transition worse than the implied
/// action by more than the rule's τ ([`Transitions::label_contrast`]), and lies farther from it
/// than its minimum distance, by the implied action.
fn replace_by_implied(
    steps: &mut [AdmittedStep],
    evidence: &Transitions,
    r: &Rollout,
    a_dim: usize,
    rule: Replace,
) {
    for s in steps.iter_mut() {
        let row = s.index * a_dim..(s.index + 1) * a_dim;
        let (Some(fit), Some(distance), Some(implied), Some(raw)) = (
            evidence.label_contrast(s.index),
            evidence.label_distance(s.index, &r.actions),
            evidence.implied.get(row.clone()),
            r.actions.get(row),
        ) else {
            continue;
        };
        if rule.replaces(fit, distance) {
            s.changed = implied != raw;
            s.action = implied.to_vec();
        }
    }
}

/// The state of a run-level noise gate: the configured block gate, the gate's thresholds and the
/// tally of every decision so far (the rest of the rule's config lives in the rule).
pub(crate) struct RunGateState {
    block_gate: f32,
    ratio: f64,
    open: f32,
    tally: ResidualTally,
}

impl RunGateState {
    /// The block gate for the next episode: the configured one before any evidence, then `open`
    /// while the run's residual ratio exceeds `ratio` and closed (`f32::MAX`) otherwise.
    fn block_gate(&self) -> f32 {
        match self.tally.ratio() {
            None => self.block_gate,
            Some(r) if r > self.ratio => self.open,
            Some(_) => f32::MAX,
        }
    }
}

/// How a consensus filter's per-step contexts are made from a rollout: the environment's
/// features ([`Env::context`]), with a transition-aware context
/// ([`Settings::transition_context_gain`]) followed by their change over the step, standardised on
/// the bootstrap demos; the change's columns are then multiplied by the gain.
pub(crate) struct ContextMap {
    scaler: Standardizer,
    /// 0: the environment's features alone.
    transition_gain: f32,
}

impl ContextMap {
    /// The map standardised on `demos`.
    fn fit(demos: &[Rollout], env: &dyn Env, transition_gain: f32) -> Result<Self, RunError> {
        let rows: Vec<f32> = demos
            .iter()
            .flat_map(|d| context_rows(d, env, transition_gain != 0.0))
            .collect();
        let dim = env.context_dim() * if transition_gain != 0.0 { 2 } else { 1 };
        Ok(ContextMap {
            scaler: Standardizer::fit(&rows, dim)?,
            transition_gain,
        })
    }

    /// Context features per step.
    pub(crate) fn dim(&self) -> usize {
        self.scaler.dim()
    }

    /// The contexts of `r`'s steps, T × [`ContextMap::dim`].
    pub(crate) fn contexts(&self, r: &Rollout, env: &dyn Env) -> Result<Vec<f32>, RunError> {
        let transition = self.transition_gain != 0.0;
        let mut out = Vec::with_capacity(r.len() * self.dim());
        self.scaler
            .apply_into(&context_rows(r, env, transition), &mut out)?;
        if transition {
            scale_transition(&mut out, self.dim(), self.transition_gain);
        }
        Ok(out)
    }
}

/// Context rows of `r`'s steps, T × C as the environment gives them; with `transition`, T × 2C
/// ([`transition_rows`]).
fn context_rows(r: &Rollout, env: &dyn Env, transition: bool) -> Vec<f32> {
    let observed = (r.len() + usize::from(transition)).min(r.full_obs.len());
    let rows: Vec<f32> = r.full_obs[..observed]
        .iter()
        .flat_map(|obs| env.context(obs))
        .collect();
    if transition {
        transition_rows(&rows, env.context_dim())
    } else {
        rows
    }
}

/// The transition-aware context rows ([`Settings::transition_context_gain`]) of T + 1 per-
/// observation context rows `contexts` (flat, `c` values each): T rows of 2`c` values, each
/// observation's context followed by its change over the step, context(o_{t+1}) − context(o_t).
pub fn transition_rows(contexts: &[f32], c: usize) -> Vec<f32> {
    if c == 0 {
        return Vec::new();
    }
    let rows: Vec<&[f32]> = contexts.chunks_exact(c).collect();
    rows.windows(2)
        .flat_map(|w| {
            let (now, next) = (w[0], w[1]);
            now.iter()
                .copied()
                .chain(next.iter().zip(now).map(|(n, c)| n - c))
        })
        .collect()
}

/// Multiplies the change half of every standardised [`transition_rows`] row (width `dim`) by
/// `gain`.
pub fn scale_transition(rows: &mut [f32], dim: usize, gain: f32) {
    for row in rows.chunks_exact_mut(dim.max(1)) {
        for x in &mut row[dim / 2..] {
            *x *= gain;
        }
    }
}

/// Episode `id` of `r` as the filter sees it (with contexts when `contexts` is given).
fn filter_episode_of(
    r: &Rollout,
    id: u64,
    (s_dim, a_dim): (usize, usize),
    env: &dyn Env,
    contexts: Option<&ContextMap>,
) -> Result<Episode, RunError> {
    let ep = r.episode(id, s_dim, a_dim)?;
    Ok(match contexts {
        Some(map) => ep.with_contexts(map.contexts(r, env)?, map.dim())?,
        None => ep,
    })
}

/// Fresh labels for steps `start..start + len` of an episode (flat, `len` × A), or `None` to
/// decline: what [`LabelGate::admit`] asks when it requeries.
pub(crate) type Relabel<'a> = dyn FnMut(usize, usize) -> Result<Option<Vec<f32>>, RunError> + 'a;

/// The expert labels of one episode that reach the human buffer, with the filter's counts.
#[derive(Debug, Default)]
pub(crate) struct Admitted {
    /// Admitted steps in episode order (indices into the episode).
    pub(crate) steps: Vec<AdmittedStep>,
    /// The filter's counts for this episode (zero for [`LabelGate::AdmitAll`]).
    pub(crate) stats: FilterStats,
    /// Consensus rule only: each step's consensus action where it was supported, by episode
    /// index (empty otherwise; for the label ceiling, [`crate::labels::CeilingTally`]).
    pub(crate) consensus: Vec<Option<Vec<f32>>>,
    /// The filter's report of every expert block, in episode order (empty without a filter).
    pub(crate) blocks: Vec<BlockReport>,
}

/// The contrastive loss of the encoder's first and last pre-training steps.
pub(crate) type EncoderLoss = Option<(f32, f32)>;

impl LabelGate {
    /// The gate of `config.method`. A filtering method pre-trains the segment encoder on phase-labelled
    /// windows of the bootstrap `demos` and seeds the filter's memory with every demo.
    pub(crate) fn build(
        config: &RunConfig,
        settings: &Settings,
        demos: &[Rollout],
        env: &dyn Env,
        expert: &dyn Expert,
        (s_dim, a_dim): (usize, usize),
    ) -> Result<(LabelGate, EncoderLoss), RunError> {
        let consensus_filter = matches!(
            (config.rule, config.method.filter()),
            (
                RuleFamily::Consensus | RuleFamily::Auto,
                Some(FilterKind::Consistency { .. })
            )
        );
        if settings.probe_clean_labels != CleanLabelProbe::Off && !consensus_filter {
            return Err(RunError::Config(
                "probe_clean_labels: needs a consensus filter (method no-requery or full, rule consensus)"
                    .into(),
            ));
        }
        if settings.changed_labels != ChangedLabels::Admit
            && !matches!(config.method.filter(), Some(FilterKind::Consistency { .. }))
        {
            return Err(RunError::Config(
                "changed_labels: needs a filter that changes labels (method no-requery or full)"
                    .into(),
            ));
        }
        use super::settings::{
            ENSEMBLE_WEIGHT_RADIUS, HUBER_DELTA, IDM_RELABEL_TAU, SMALL_LOSS_FRACTION,
        };
        for (name, changed, method) in [
            (
                "huber_delta",
                settings.huber_delta != HUBER_DELTA,
                Method::Huber,
            ),
            (
                "small_loss_fraction",
                settings.small_loss_fraction != SMALL_LOSS_FRACTION,
                Method::SmallLoss,
            ),
            (
                "ensemble_weight_radius",
                settings.ensemble_weight_radius != ENSEMBLE_WEIGHT_RADIUS,
                Method::EnsembleWeight,
            ),
            (
                "idm_relabel_tau",
                settings.idm_relabel_tau != IDM_RELABEL_TAU,
                Method::IdmRelabel,
            ),
        ] {
            if changed && config.method != method {
                return Err(RunError::Config(format!(
                    "{name}: a setting of method {method}, not {}",
                    config.method
                )));
            }
        }
        let Some(kind) = config.method.filter() else {
            let gate = match config.method {
                Method::Oracle => LabelGate::Oracle,
                _ => LabelGate::AdmitAll,
            };
            return Ok((gate, None));
        };
        let requery = match kind {
            FilterKind::Consistency { requery: true } => config.requery,
            _ => RequeryPolicy::Drop,
        };
        let config_of = FilterConfig {
            segment_len: settings.segment_len,
            requery,
        };
        let (mut f, contexts, encoder_loss) = match config.rule {
            RuleFamily::Paper => {
                let mut enc_rng = rng(config.seed, stream::ENCODER, 0);
                let mut encoder = LstmEncoder::new(s_dim, a_dim, settings.encoder, &mut enc_rng)?;
                let (segs, labels) =
                    phase_segments(demos, expert, settings.segment_len, s_dim, a_dim)?;
                let mut encoder_loss = None;
                if segs.len() >= 2 {
                    let losses =
                        encoder.pretrain(&segs, &labels, settings.encoder_steps, &mut enc_rng)?;
                    encoder_loss = Some((
                        losses.first().copied().unwrap_or(0.0),
                        losses.last().copied().unwrap_or(0.0),
                    ));
                }
                let rule = match kind {
                    FilterKind::Similarity => {
                        AnyRule::Similarity(SimilarityGate::new(settings.rule.tau_sim)?)
                    }
                    FilterKind::Consistency { .. } => {
                        AnyRule::Paper(ConsistencyRule::new(settings.rule)?)
                    }
                };
                let dim = encoder.dim();
                let encoder: Box<dyn SegmentEncoder> = Box::new(encoder);
                let f = ConsistencyFilter::new(encoder, CosineMemory::new(dim)?, rule, config_of)?;
                (f, None, encoder_loss)
            }
            RuleFamily::Consensus | RuleFamily::Auto => {
                let gain = match config.rule {
                    RuleFamily::Auto => settings.auto.transition_context_gain,
                    _ => settings.transition_context_gain,
                };
                let map = ContextMap::fit(demos, env, gain)?;
                let c_dim = map.dim();
                let length_scale = (c_dim as f32).sqrt();
                let encoder = ContextEncoder::new(c_dim, length_scale)?;
                let c = settings.consensus;
                let rule = match kind {
                    // The gate at the similarity of two contexts `radius` apart near the mean:
                    // cos = 1 − 2 (radius / length_scale)² (the lift's formula, |x| ≈ 0).
                    FilterKind::Similarity => AnyRule::Similarity(SimilarityGate::new(
                        (1.0 - 2.0 * (c.radius / length_scale).powi(2)).max(-1.0),
                    )?),
                    FilterKind::Consistency { .. } => {
                        AnyRule::Consensus(ConsensusRule::from_flat(c)?)
                    }
                };
                let dim = encoder.dim();
                let encoder: Box<dyn SegmentEncoder> = Box::new(encoder);
                let f = ConsistencyFilter::new(encoder, CosineMemory::new(dim)?, rule, config_of)?;
                (f, Some(map), None)
            }
        };
        let run_gate = match (config.rule, kind) {
            (RuleFamily::Consensus, FilterKind::Consistency { .. })
                if settings.consensus.noise_kappa > 0.0 && settings.run_gate.ratio > 0.0 =>
            {
                Some(RunGateState {
                    block_gate: settings.consensus.noise_gate,
                    ratio: f64::from(settings.run_gate.ratio),
                    open: settings.run_gate.open,
                    tally: ResidualTally::default(),
                })
            }
            _ => None,
        };
        let auto = match (config.rule, kind, f.rule().as_consensus()) {
            (RuleFamily::Auto, FilterKind::Consistency { .. }, Some(rule)) => {
                Some(Box::new(AutoState::new(settings, *rule.config())?))
            }
            _ => None,
        };
        for (i, d) in demos.iter().enumerate() {
            f.seed_demo(&filter_episode_of(
                d,
                i as u64,
                (s_dim, a_dim),
                env,
                contexts.as_ref(),
            )?)?;
        }
        Ok((
            LabelGate::Filter {
                filter: Box::new(f),
                contexts,
                run_gate,
                probe: settings.probe_clean_labels,
                changed: settings.changed_labels,
                auto,
            },
            encoder_loss,
        ))
    }

    /// The admitted labels of episode `r` (core id `episode_id`). `relabel(start, len)` gives
    /// fresh labels for steps `start..start + len` (flat, `len` × A) when a segment is requeried
    /// with [`RequeryPolicy::AskExpert`] or a changed label is asked again
    /// ([`ChangedLabels::Ask`], one step at a time); `None` declines (the segment, or the
    /// label, is dropped); its first error ends the call. `references` (when
    /// [`LabelGate::checks_transitions`]) is every step's transition evidence: `auto`'s transition
    /// check observes it and, when its choice says so, replaces each admitted label that explains
    /// its transition worse than τ_h by the action the transition implies.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn admit(
        &mut self,
        r: &Rollout,
        episode_id: u64,
        (s_dim, a_dim): (usize, usize),
        env: &dyn Env,
        relabel: &mut Relabel<'_>,
        references: Option<&Transitions>,
    ) -> Result<Admitted, RunError> {
        let mut out = Admitted::default();
        let expert_steps = (0..r.len()).filter(|&t| r.expert[t]);
        let (f, contexts, run_gate, probe, changed, auto) = match self {
            LabelGate::AdmitAll | LabelGate::Oracle => {
                let labels = if matches!(self, LabelGate::Oracle) {
                    &r.clean
                } else {
                    &r.actions
                };
                out.steps = expert_steps
                    .map(|t| {
                        let action = labels[t * a_dim..(t + 1) * a_dim].to_vec();
                        AdmittedStep {
                            changed: action[..] != r.actions[t * a_dim..(t + 1) * a_dim],
                            index: t,
                            action,
                        }
                    })
                    .collect();
                return Ok(out);
            }
            LabelGate::Filter {
                filter,
                contexts,
                run_gate,
                probe,
                changed,
                auto,
            } => (filter, contexts.as_ref(), run_gate, *probe, *changed, auto),
        };
        if let (Some(a), Some(rule)) = (auto.as_mut(), f.rule_mut().as_consensus_mut()) {
            a.configure(rule)?;
        }
        if let (Some(g), Some(rule)) = (run_gate.as_ref(), f.rule_mut().as_consensus_mut()) {
            let mut config = *rule.config();
            config.set_noise_gate(g.block_gate())?;
            rule.set_config(config)?;
        }
        let episode = filter_episode_of(r, episode_id, (s_dim, a_dim), env, contexts)?;
        let mut failure: Option<RunError> = None;
        let mut oracle = |seg: &Segment, _proposal: &[f32]| -> Option<Vec<f32>> {
            match relabel(seg.origin().start, seg.len()) {
                Ok(labels) => labels,
                Err(e) => {
                    failure = Some(e);
                    None
                }
            }
        };
        let filtered = f.filter_episode(&episode, &mut oracle as &mut dyn RequeryOracle)?;
        if let Some(e) = failure {
            return Err(e);
        }
        if let Some(g) = run_gate.as_mut() {
            for d in filtered.blocks.iter().filter_map(|b| b.decision.as_ref()) {
                g.tally.observe(d.evidence());
            }
        }
        let mut replace = None;
        if let Some(a) = auto.as_mut() {
            a.observe(r, a_dim, &filtered.blocks)?;
            if let Some(refs) = references.filter(|_| a.check) {
                replace = a.replace();
                a.observe_transitions(r, refs);
            }
        }
        if let Some(rule) = f.rule().as_consensus() {
            out.consensus = crate::labels::supported_consensus(
                &filtered.blocks,
                r.len(),
                a_dim,
                rule.config().retrieval.min_support,
            );
        }
        out.stats = filtered.stats;
        out.steps = filtered.admitted;
        out.blocks = filtered.blocks;
        if let (Some(rule), Some(refs)) = (replace, references) {
            replace_by_implied(&mut out.steps, refs, r, a_dim, rule);
        }
        match changed {
            ChangedLabels::Admit => {}
            ChangedLabels::Drop => out.steps.retain(|s| !s.changed),
            ChangedLabels::Ask => {
                let mut declined = Vec::new();
                for s in out.steps.iter_mut().filter(|s| s.changed) {
                    let Some(fresh) = relabel(s.index, 1)? else {
                        declined.push(s.index);
                        continue;
                    };
                    s.changed =
                        r.actions.get(s.index * a_dim..(s.index + 1) * a_dim) != Some(&fresh[..]);
                    s.action = fresh;
                    out.stats.requery_expert_steps += 1;
                }
                out.steps.retain(|s| !declined.contains(&s.index));
            }
        }
        if probe != CleanLabelProbe::Off {
            let want_supported = probe == CleanLabelProbe::Supported;
            for s in &mut out.steps {
                let supported = out.consensus.get(s.index).is_some_and(Option::is_some);
                let row = s.index * a_dim..(s.index + 1) * a_dim;
                if let (true, Some(clean), Some(raw)) = (
                    supported == want_supported,
                    r.clean.get(row.clone()),
                    r.actions.get(row),
                ) {
                    s.action = clean.to_vec();
                    s.changed = clean != raw;
                }
            }
        }
        Ok(out)
    }
}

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
            segs.push(ep.segment(start, len, Source::Bootstrap)?);
            labels.push(best);
            start += stride;
        }
    }
    Ok((segs, labels))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(residual2: f64, expected: f64) -> RunGateState {
        RunGateState {
            block_gate: 10.0,
            ratio: 2.0,
            open: 0.5,
            tally: ResidualTally {
                residual2,
                expected,
                steps: 1,
            },
        }
    }

    #[test]
    fn the_run_gate_uses_the_block_gate_first_then_opens_only_for_a_noisy_run() {
        // No evidence yet: the configured block gate.
        assert_eq!(state(0.0, 0.0).block_gate(), 10.0);
        // Residuals 3x what clean labels explain: open (block gate `open`).
        assert_eq!(state(3.0, 1.0).block_gate(), 0.5);
        // At or below the ratio: closed, so no block can pass the gate.
        assert_eq!(state(2.0, 1.0).block_gate(), f32::MAX);
        assert_eq!(state(1.0, 1.0).block_gate(), f32::MAX);
    }

    #[test]
    fn a_transition_aware_context_appends_the_change_over_each_step_scaled_by_the_gain() {
        use super::super::rollout::EnvDriver;
        use crate::env::{make_env, make_expert, EnvKind};
        use crate::noise::NoiseSpec;
        use rand::SeedableRng;
        let mut env = make_env(EnvKind::Panda).unwrap();
        let expert = make_expert(EnvKind::Panda).unwrap();
        let noise: crate::noise::Noise = NoiseSpec { sigma: 0.3, p: 1.0 }.into();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut driver = EnvDriver::new(env.as_mut(), expert.as_ref());
        let demos: Vec<Rollout> = (0..3)
            .map(|i| driver.demo(100 + i, &noise, &mut rng).unwrap())
            .collect();
        let env = make_env(EnvKind::Panda).unwrap();
        let c = env.context_dim();
        let r = &demos[0];
        let t = r.len();
        assert!(t > 2);

        // Raw rows: each step's features, then context(o_{t+1}) − context(o_t).
        let plain = context_rows(r, env.as_ref(), false);
        let rows = context_rows(r, env.as_ref(), true);
        assert_eq!((plain.len(), rows.len()), (t * c, t * 2 * c));
        for step in 0..t {
            let (now, next) = (
                env.context(&r.full_obs[step]),
                env.context(&r.full_obs[step + 1]),
            );
            let row = &rows[step * 2 * c..(step + 1) * 2 * c];
            assert_eq!(&row[..c], &now[..]);
            assert_eq!(&plain[step * c..(step + 1) * c], &now[..]);
            for k in 0..c {
                assert_eq!(row[c + k], next[k] - now[k]);
            }
        }

        // Standardised: the features' columns are those of the plain map, the change's columns
        // scale with the gain.
        let off = ContextMap::fit(&demos, env.as_ref(), 0.0).unwrap();
        let one = ContextMap::fit(&demos, env.as_ref(), 1.0).unwrap();
        let two = ContextMap::fit(&demos, env.as_ref(), 2.0).unwrap();
        assert_eq!((off.dim(), one.dim(), two.dim()), (c, 2 * c, 2 * c));
        let (off, one, two) = (
            off.contexts(r, env.as_ref()).unwrap(),
            one.contexts(r, env.as_ref()).unwrap(),
            two.contexts(r, env.as_ref()).unwrap(),
        );
        for step in 0..t {
            let (o, a, b) = (
                &off[step * c..(step + 1) * c],
                &one[step * 2 * c..(step + 1) * 2 * c],
                &two[step * 2 * c..(step + 1) * 2 * c],
            );
            assert_eq!(&a[..c], o);
            assert_eq!(&b[..c], o);
            for k in c..2 * c {
                assert_eq!(b[k], 2.0 * a[k]);
            }
        }
        // The change is not constant: the expert moves the gripper.
        assert!(one
            .chunks_exact(2 * c)
            .any(|row| row[c..].iter().any(|&x| x.abs() > 0.5)));
    }
}
