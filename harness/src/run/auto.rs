//! `--rule auto`: the consensus rule with its configuration chosen per run from the data
//! ([`consistency_core::auto`]). The filter starts in the run's consensus settings with the radius
//! `auto.radius`, in the transition-aware context of gain `auto.transition_context_gain`, and its
//! block gate closed ([`AutoPolicy::observing`]: no label altered), observes every decision, and before each episode takes the
//! configuration [`AutoPolicy::choose`] returns; the run's result records every choice's branch
//! and the last choice's statistics ([`AutoRecord`]). With `auto.transition_check` (the default)
//! the run also fits `idm-relabel`'s inverse-dynamics model and a forward model to the
//! demonstrations' and the robot's own steps, gives the core's transition check every online
//! episode's evidence ([`super::filter_hook::Transitions`]) and, when the check finds labels that
//! do not explain their transitions, replaces them by the implied action. The decision table and its measurements:
//! docs/consensus.md ("Settings chosen from the data") and docs/notebook/2026-12-25-auto-mode.md.

use super::filter_hook::{LabelGate, Transitions};
use super::rollout::Rollout;
use super::settings::Settings;
use super::RunError;
use consistency_core::auto::{
    AutoBranch, AutoChoice, AutoPolicy, AutoStats, AutoTally, TransitionBranch, TransitionStats,
};
use consistency_core::{BlockReport, ConsensusConfig, ConsensusRule};
use serde::{Deserialize, Serialize};

/// The thresholds of `auto`'s decision table (`auto.*` settings; read by `--rule auto` only).
/// Defaults: [`AutoPolicy::default`], measured on calibration seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutoSettings {
    /// The transition-aware context's gain `auto` filters with (as
    /// [`Settings::transition_context_gain`] for `--rule consensus`; > 0): the residuals'
    /// tail separates sparse gross errors from dense noise only there
    /// (docs/notebook/2026-12-25-auto-mode.md).
    pub transition_context_gain: f32,
    /// The consensus radius `auto` filters with (replaces `consensus.radius`; the transition-aware
    /// context has twice the features, so its distances are larger).
    pub radius: f32,
    /// [`AutoPolicy::min_supported`].
    pub min_supported: usize,
    /// [`AutoPolicy::tail_factor`].
    pub tail_factor: f32,
    /// [`AutoPolicy::tail_share`].
    pub tail_share: f32,
    /// [`AutoPolicy::max_lag1`].
    pub max_lag1: f32,
    /// [`AutoPolicy::min_tau_a`].
    pub min_tau_a: f32,
    /// The transition check ([`consistency_core::auto`]): an inverse-dynamics model (as
    /// `idm-relabel`'s) and a forward model of the demonstrations' and the robot's own steps say
    /// how much worse each online label explains its transition than the implied action does;
    /// when labels that explain it worse outnumber those that explain it better (beyond the
    /// thresholds below), the worse ones are replaced by the implied action. `false` is `auto`
    /// without it.
    pub transition_check: bool,
    /// [`AutoPolicy::min_references`].
    pub min_references: usize,
    /// [`AutoPolicy::transition_quantile`].
    pub transition_quantile: f32,
    /// [`AutoPolicy::transition_factor`].
    pub transition_factor: f32,
    /// [`AutoPolicy::transition_replace_factor`].
    pub transition_replace_factor: f32,
    /// [`AutoPolicy::transition_excess`].
    pub transition_excess: f32,
    /// When the check first finds labels inconsistent, also replace the online labels admitted
    /// before it opened (in the human buffer) whose transition residual exceeds τ by the implied
    /// action of the models at that moment (on by default: +24.0 points over the observing `auto`
    /// on average over the recorded rows of the calibration seeds, against +16.2 without;
    /// docs/notebook/2026-12-25-transition-check.md).
    pub transition_relabel_buffer: bool,
    /// The margin k of a replacement (≥ 0): once the check says to replace, a label is replaced
    /// only if its squared distance to the implied action exceeds k × the median of that distance
    /// over the labels that explain their transitions (transition residual ≤ τ), whose distance is
    /// the models' own error there. 0 (the default) replaces every label past τ: on the
    /// calibration seeds k = 4 changed success by −0.2 (lander) and +0.3 (Panda) points on
    /// average over the recorded rows, k = 8 by +1.6 and −2.3 (Panda's recorded lag −12.4;
    /// docs/notebook/2026-12-25-auto-margin-huber.md).
    pub transition_margin: f32,
    /// When > 0, the online labels' BC loss is the Huber function of threshold δ of the action
    /// error's norm (as method `huber`'s, `huber_delta`), after the filter has judged them: a
    /// bounded loss for the gross errors the filter cannot see (slips that were executed) and for
    /// the errors its replacements make. 0: the squared error, as ThriftyDAgger's. Default 1.0
    /// (method `huber`'s calibrated δ): on the calibration seeds +5.8 points on average over ten
    /// rows of both environments, none below −2.0 (docs/notebook/2026-12-25-auto-margin-huber.md).
    pub huber_delta: f32,
}

impl Default for AutoSettings {
    fn default() -> Self {
        let p = AutoPolicy::default();
        AutoSettings {
            transition_context_gain: 2.0,
            radius: 4.0,
            min_supported: p.min_supported,
            tail_factor: p.tail_factor,
            tail_share: p.tail_share,
            max_lag1: p.max_lag1,
            min_tau_a: p.min_tau_a,
            transition_check: true,
            min_references: p.min_references,
            transition_quantile: p.transition_quantile,
            transition_factor: p.transition_factor,
            transition_replace_factor: p.transition_replace_factor,
            transition_excess: p.transition_excess,
            transition_relabel_buffer: true,
            transition_margin: 0.0,
            huber_delta: 1.0,
        }
    }
}

impl AutoSettings {
    pub(crate) fn is_default(&self) -> bool {
        *self == AutoSettings::default()
    }

    /// The policy with `base` as its base configuration, checked.
    pub(crate) fn policy(&self, mut base: ConsensusConfig) -> Result<AutoPolicy, RunError> {
        if !(self.transition_context_gain.is_finite() && self.transition_context_gain > 0.0) {
            return Err(RunError::Config(format!(
                "auto.transition_context_gain: must be finite and > 0, got {}",
                self.transition_context_gain
            )));
        }
        if !(self.transition_margin.is_finite() && self.transition_margin >= 0.0) {
            return Err(RunError::Config(format!(
                "auto.transition_margin: must be finite and >= 0, got {}",
                self.transition_margin
            )));
        }
        if !(self.huber_delta.is_finite() && self.huber_delta >= 0.0) {
            return Err(RunError::Config(format!(
                "auto.huber_delta: must be finite and >= 0, got {}",
                self.huber_delta
            )));
        }
        base.retrieval.radius = self.radius;
        let p = AutoPolicy {
            base: AutoPolicy::observing(base),
            min_supported: self.min_supported,
            tail_factor: self.tail_factor,
            tail_share: self.tail_share,
            max_lag1: self.max_lag1,
            min_tau_a: self.min_tau_a,
            min_references: self.min_references,
            transition_quantile: self.transition_quantile,
            transition_factor: self.transition_factor,
            transition_replace_factor: self.transition_replace_factor,
            transition_excess: self.transition_excess,
        };
        p.validate()?;
        Ok(p)
    }
}

/// What `auto` chose over a run, in its result (`auto`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AutoRecord {
    /// The branch taken before each online episode, in order (`gathering`, `no-tail`,
    /// `biased-reference`, `gross-errors`).
    pub branches: Vec<String>,
    /// The last choice's branch with its comparison.
    pub last: Option<AutoBranch>,
    /// The statistics at the end of the run (over every decision).
    pub stats: Option<AutoStats>,
    /// The transition check's branch before each online episode (`unchecked`, `consistent`,
    /// `inconsistent`); empty without the check.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub transition_branches: Vec<String>,
    /// The last choice's transition branch with its comparison (without the check: `None`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transition_last: Option<TransitionBranch>,
    /// The transition check's statistics at the end of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transition_stats: Option<TransitionStats>,
    /// The last replacement's rule (with `auto.transition_margin` > 0: the squared distance to
    /// the implied action a label had to exceed as well).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transition_replace: Option<Replace>,
}

/// When `auto`'s transition check replaces a label by the action its transition implies: its
/// transition residual exceeds `tau` and its squared distance to the implied action exceeds
/// `min_distance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Replace {
    /// τ_h of the choice ([`AutoChoice::transition_tau`]).
    pub tau: f32,
    /// `auto.transition_margin` × the median squared distance of the consistent labels (0
    /// without a margin).
    pub min_distance: f32,
}

impl Replace {
    /// Whether a label of transition residual `h` and squared distance `distance` to its implied
    /// action is replaced.
    pub(crate) fn replaces(&self, h: f32, distance: f32) -> bool {
        h > self.tau && distance > self.min_distance
    }
}

/// `auto`'s state in a run's filter hook.
pub(crate) struct AutoState {
    policy: AutoPolicy,
    tally: AutoTally,
    record: AutoRecord,
    /// Whether the run feeds the transition check ([`AutoSettings::transition_check`]).
    pub(crate) check: bool,
    /// The current choice's replacement rule when it says to replace labels.
    replace: Option<Replace>,
    /// `auto.transition_margin`.
    margin: f32,
    /// Each label's transition residual h and squared distance to its implied action (kept only
    /// with a margin).
    distances: Vec<(f32, f32)>,
}

impl AutoState {
    /// The state of a run whose base consensus configuration is `base`.
    pub(crate) fn new(settings: &Settings, base: ConsensusConfig) -> Result<Self, RunError> {
        Ok(AutoState {
            policy: settings.auto.policy(base)?,
            tally: AutoTally::default(),
            record: AutoRecord {
                branches: Vec::new(),
                last: None,
                stats: None,
                transition_branches: Vec::new(),
                transition_last: None,
                transition_stats: None,
                transition_replace: None,
            },
            check: settings.auto.transition_check,
            replace: None,
            margin: settings.auto.transition_margin,
            distances: Vec::new(),
        })
    }

    /// The replacement rule when the current choice says to replace labels that disagree with
    /// their transitions.
    pub(crate) fn replace(&self) -> Option<Replace> {
        self.replace
    }

    /// Adds an episode's transition evidence (every step of `r`): expert steps give the labels'
    /// residuals, robot steps (executed actions known exactly, not yet fitted) the model's errors.
    pub(crate) fn observe_transitions(&mut self, r: &Rollout, evidence: &Transitions) {
        let (mut labels, mut errors) = (Vec::new(), Vec::new());
        for t in 0..r.len() {
            match r.expert.get(t) {
                Some(true) => {
                    if let Some(h) = evidence.label_contrast(t) {
                        labels.push(h);
                        // Read only by a margin (`consistent_distance`).
                        if self.margin > 0.0 {
                            self.distances
                                .extend(evidence.label_distance(t, &r.actions).map(|d| (h, d)));
                        }
                    }
                }
                Some(false) => errors.extend(evidence.executed_contrast(t)),
                None => {}
            }
        }
        self.tally.observe_transitions(&labels);
        self.tally.observe_reference_errors(&errors);
        self.record.transition_stats = self.tally.transition_stats(
            self.policy.transition_quantile,
            self.policy.transition_factor,
        );
    }

    /// Sets `rule`'s configuration for the next episode.
    pub(crate) fn configure(&mut self, rule: &mut ConsensusRule) -> Result<(), RunError> {
        let choice = self.policy.choose(&self.tally);
        let AutoChoice {
            branch,
            config,
            transition,
            ..
        } = choice;
        self.record.branches.push(branch_name(&branch).into());
        self.record.last = Some(branch);
        if self.check {
            self.record
                .transition_branches
                .push(transition_name(&transition).into());
            self.record.transition_last = Some(transition);
            self.replace = choice.transition_tau().map(|tau| Replace {
                tau,
                min_distance: self.margin * self.consistent_distance(tau),
            });
            if self.replace.is_some() {
                self.record.transition_replace = self.replace;
            }
        }
        rule.set_config(config)?;
        Ok(())
    }

    /// The median squared distance to the implied action of the labels seen whose transition
    /// residual is at most `tau` (0 when there are none or without a margin).
    fn consistent_distance(&self, tau: f32) -> f32 {
        if self.margin == 0.0 {
            return 0.0;
        }
        let mut d: Vec<f32> = self
            .distances
            .iter()
            .filter(|(h, _)| *h <= tau)
            .map(|&(_, d)| d)
            .collect();
        if d.is_empty() {
            return 0.0;
        }
        let mid = d.len() / 2;
        *d.select_nth_unstable_by(mid, f32::total_cmp).1
    }

    /// Adds an episode's decisions (`r`'s labels as judged, `a_dim` values a step).
    pub(crate) fn observe(
        &mut self,
        r: &Rollout,
        a_dim: usize,
        blocks: &[BlockReport],
    ) -> Result<(), RunError> {
        for b in blocks {
            if let (Some(d), Some(actions)) = (
                b.decision.as_ref(),
                r.actions.get(b.start * a_dim..(b.start + b.len) * a_dim),
            ) {
                self.tally.observe(actions, d.evidence())?;
            }
        }
        self.record.stats = Some(self.tally.stats(self.policy.tail_factor));
        Ok(())
    }
}

fn branch_name(b: &AutoBranch) -> &'static str {
    match b {
        AutoBranch::Gathering { .. } => "gathering",
        AutoBranch::NoTail { .. } => "no-tail",
        AutoBranch::BiasedReference { .. } => "biased-reference",
        AutoBranch::GrossErrors { .. } => "gross-errors",
        _ => "other",
    }
}

fn transition_name(b: &TransitionBranch) -> &'static str {
    match b {
        TransitionBranch::Unchecked { .. } => "unchecked",
        TransitionBranch::Consistent { .. } => "consistent",
        TransitionBranch::Inconsistent { .. } => "inconsistent",
        _ => "other",
    }
}

impl LabelGate {
    /// What `auto` chose over the run (`None` for every other rule).
    pub(crate) fn auto_record(&self) -> Option<AutoRecord> {
        match self {
            LabelGate::Filter { auto: Some(a), .. } => Some(a.record.clone()),
            _ => None,
        }
    }

    /// The replacement rule of `auto`'s current choice when its transition check replaces labels
    /// (`None` otherwise, and for every other rule).
    pub(crate) fn transition_replace(&self) -> Option<Replace> {
        match self {
            LabelGate::Filter { auto: Some(a), .. } => a.replace,
            _ => None,
        }
    }

    /// Whether this gate's `auto` feeds the transition check (it needs every online episode's
    /// references, [`LabelGate::admit`]).
    pub(crate) fn checks_transitions(&self) -> bool {
        matches!(self, LabelGate::Filter { auto: Some(a), .. } if a.check)
    }
}
