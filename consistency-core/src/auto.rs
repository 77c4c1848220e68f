//! The consensus rule's configuration chosen from the data (`auto`): per run, from statistics of
//! the online labels' residuals against their consensus that any caller can see, with no
//! knowledge of the noise model.
//!
//! A caller runs the rule in its measured-safe base configuration ([`AutoPolicy::base`]), feeds
//! every decision to an [`AutoTally`] ([`AutoTally::observe`]) and, between episodes, sets the
//! rule's configuration to the one [`AutoPolicy::choose`] returns
//! ([`ConsistencyFilter::rule_mut`](crate::ConsistencyFilter::rule_mut) and
//! [`ConsensusRule::set_config`](crate::ConsensusRule::set_config)). Every choice carries its
//! evidence: the statistics it was made from and the thresholds they were compared with
//! ([`AutoChoice`]).
//!
//! The statistics, over the supported steps seen so far (a step is supported when its consensus
//! had at least `min_support` supporters; its residual is g_t = ‖a_t − c_t‖):
//!
//! - the **median residual** m, the scale of what the consensus and the bulk of the labels
//!   disagree by (context bias, plus the label noise when every label is noisy);
//! - the **tail share**: the share of residuals above [`AutoPolicy::tail_factor`] × m. Gaussian
//!   noise on every label, and clean labels, put a few percent there; sparse gross errors put
//!   their own share there;
//! - the **lag-1 correlation** of consecutive residual vectors within a block: near 0 when the
//!   residuals are label noise drawn per step, near 1 when they are the consensus's own bias
//!   (which persists along a trajectory); reported, and used by the table to refuse a correction
//!   whose residuals are mostly the reference's bias;
//! - the **support share**: supported steps over every step seen.
//!
//! **The transition check** (optional: only a caller with models of its dynamics feeds it). Its
//! residual h_t says how much worse a label a_t explains its step's observed transition
//! o_t → o_{t+1} than the action â_t that transition implies does. The harness uses
//! h_t = F(a_t) − F(â_t) with F(a) = ‖(o_{t+1} − o_t) − f(o_t, a)‖ for a forward model f and â_t
//! an inverse-dynamics model's action, both fitted to the transitions whose executed actions are
//! known (the demonstrations' and the robot's own): the contrast cancels what f gets wrong about
//! the state, which is large where a person takes over. The models' own error e_t is the same
//! quantity for the executed action of steps whose executed action is known exactly and that
//! neither model was fitted to (the robot's latest steps); it sets the scale:
//! τ_h = [`AutoPolicy::transition_factor`] × the [`AutoPolicy::transition_quantile`] quantile of
//! |e_t|. Where labels are what was executed, a label explains its transition better than the
//! implied action (h_t < −τ_h) about as often as worse (h_t > τ_h), or more often; wrongly
//! recorded labels (a logging lag, a mistimed or slipped record) only add to the worse side. When
//! the worse share exceeds the better share by more than [`AutoPolicy::transition_excess`], the
//! caller replaces each label whose h_t exceeds [`AutoPolicy::transition_replace_factor`] × the
//! quantile by â_t ([`TransitionBranch::Inconsistent`]); else every label stays as it came. (A
//! one-sided test against the e_t alone mistook executed overshoot, whose large actions neither
//! model has seen, for wrong records; docs/notebook/2026-12-25-transition-check.md.)
//!
//! The decision table and the measurements behind each branch are in docs/consensus.md ("auto")
//! and docs/notebook/2026-12-25-auto-mode.md.

use crate::consensus::{ConsensusConfig, FixedTest, NoiseAwareTest, Test};
use crate::decision::Evidence;
use crate::error::{Error, Result};

/// Residual statistics of the decisions of one run (see the [module docs](self)).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AutoTally {
    /// Residuals g_t of the supported steps seen, in the order seen.
    gaps: Vec<f32>,
    /// Steps seen, supported or not.
    steps: usize,
    /// Σ r_t · r_{t+1}, Σ ‖r_t‖², Σ ‖r_{t+1}‖² over consecutive supported steps of a block.
    lag: [f64; 3],
    /// Transition residuals h_t of the labels seen ([`AutoTally::observe_transitions`]).
    transitions: Vec<f32>,
    /// The reference's errors e_t on exactly known steps
    /// ([`AutoTally::observe_reference_errors`]).
    reference_errors: Vec<f32>,
}

impl AutoTally {
    /// Adds one decision: `actions` are the candidate's labels as judged (L × A, flat) and
    /// `evidence` the decision's evidence. A decision without per-step consensus (not made by the
    /// consensus rule) adds nothing.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] when `actions` does not have the evidence's L × A values.
    pub fn observe(&mut self, actions: &[f32], evidence: &Evidence) -> Result<()> {
        let len = evidence.step_support.len();
        if len == 0 || evidence.consensus.is_empty() {
            return Ok(());
        }
        if actions.len() != evidence.consensus.len()
            || !evidence.consensus.len().is_multiple_of(len)
        {
            return Err(Error::config(
                "actions",
                actions.len(),
                "the candidate's L x A labels, as many as the evidence's consensus",
            ));
        }
        let a_dim = evidence.consensus.len() / len;
        let residual = |t: usize| -> Vec<f32> {
            actions[t * a_dim..(t + 1) * a_dim]
                .iter()
                .zip(&evidence.consensus[t * a_dim..(t + 1) * a_dim])
                .map(|(a, c)| a - c)
                .collect()
        };
        self.steps += len;
        let supported = |t: usize| {
            evidence.step_thresholds.get(t).is_some_and(|&x| x > 0.0)
                || evidence.step_expected.get(t).is_some_and(|&v| v > 0.0)
                || evidence.step_gaps.get(t).is_some_and(|&g| g > 0.0)
        };
        let mut prev: Option<Vec<f32>> = None;
        for t in 0..len {
            if !supported(t) {
                prev = None;
                continue;
            }
            let r = residual(t);
            self.gaps.push(norm(&r));
            if let Some(p) = &prev {
                let dot: f64 = p.iter().zip(&r).map(|(a, b)| f64::from(a * b)).sum();
                self.lag[0] += dot;
                self.lag[1] += p.iter().map(|a| f64::from(a * a)).sum::<f64>();
                self.lag[2] += r.iter().map(|b| f64::from(b * b)).sum::<f64>();
            }
            prev = Some(r);
        }
        Ok(())
    }

    /// Adds the transition residuals h_t of labels (one per label: how much worse each label
    /// explains its step's observed transition than the implied action does, in the unit of
    /// [`AutoTally::observe_reference_errors`]). Non-finite values are skipped.
    pub fn observe_transitions(&mut self, residuals: &[f32]) {
        self.transitions
            .extend(residuals.iter().copied().filter(|v| v.is_finite()));
    }

    /// Adds the models' errors e_t: the same residual for the executed actions of steps whose
    /// executed actions are known exactly and that the models were not fitted to (one per step,
    /// the unit of
    /// [`AutoTally::observe_transitions`]). Non-finite values are skipped.
    pub fn observe_reference_errors(&mut self, errors: &[f32]) {
        self.reference_errors
            .extend(errors.iter().copied().filter(|v| v.is_finite()));
    }

    /// The transition check's statistics with τ_h `factor` × the `quantile` quantile of the
    /// models' absolute errors (`None` before any label and any model error were observed).
    pub fn transition_stats(&self, quantile: f32, factor: f32) -> Option<TransitionStats> {
        if self.transitions.is_empty() || self.reference_errors.is_empty() {
            return None;
        }
        let mut errors: Vec<f32> = self.reference_errors.iter().map(|e| e.abs()).collect();
        errors.sort_unstable_by(f32::total_cmp);
        let n = errors.len();
        let k = ((quantile.clamp(0.0, 1.0) as f64 * n as f64).ceil() as usize).clamp(1, n) - 1;
        let tau = factor * errors[k];
        let m = self.transitions.len() as f32;
        let share = |keep: &dyn Fn(f32) -> bool| {
            self.transitions.iter().filter(|&&h| keep(h)).count() as f32 / m
        };
        Some(TransitionStats {
            labels: self.transitions.len(),
            references: n,
            tau,
            worse_share: share(&|h| h > tau),
            better_share: share(&|h| h < -tau),
        })
    }

    /// The statistics so far, the tail taken beyond `tail_factor` × the median residual.
    pub fn stats(&self, tail_factor: f32) -> AutoStats {
        let mut sorted = self.gaps.clone();
        sorted.sort_unstable_by(f32::total_cmp);
        let n = sorted.len();
        let median = if n == 0 { 0.0 } else { sorted[n / 2] };
        let cut = tail_factor * median;
        let tail = sorted.iter().filter(|&&g| g > cut).count();
        let lag1 = (self.lag[1] > 0.0 && self.lag[2] > 0.0)
            .then(|| (self.lag[0] / (self.lag[1] * self.lag[2]).sqrt()) as f32);
        AutoStats {
            steps: self.steps,
            supported: n,
            median_residual: median,
            tail_cut: cut,
            tail_share: if n == 0 { 0.0 } else { tail as f32 / n as f32 },
            lag1,
        }
    }
}

fn norm(v: &[f32]) -> f32 {
    v.iter().map(|x| x * x).sum::<f32>().sqrt()
}

/// The transition check's statistics ([`AutoTally::transition_stats`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TransitionStats {
    /// Labels seen with a reference.
    pub labels: usize,
    /// Model errors seen (exactly known steps).
    pub references: usize,
    /// τ_h: [`AutoPolicy::transition_factor`] × the quantile of the models' absolute errors (the
    /// residuals' unit).
    pub tau: f32,
    /// Share of the labels that explain their transitions worse than the implied action by more
    /// than τ_h (h_t > τ_h), in [0, 1].
    pub worse_share: f32,
    /// Share of the labels that explain them better by more than τ_h (h_t < −τ_h), in [0, 1].
    pub better_share: f32,
}

impl TransitionStats {
    /// `worse_share − better_share`. Where labels are what was executed, a label explains its
    /// transition better than the models' guess about as often as worse (more often, measured),
    /// so this is at most a few percent; wrongly recorded labels add to the first share only.
    pub fn excess(&self) -> f32 {
        self.worse_share - self.better_share
    }
}

/// The transition check's branch ([`AutoChoice::transition`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(tag = "branch", rename_all = "kebab-case"))]
#[non_exhaustive]
pub enum TransitionBranch {
    /// No references observed, or too few of either kind to judge: no label is replaced.
    Unchecked {
        /// Labels seen with a reference.
        labels: usize,
        /// Reference errors seen.
        references: usize,
        /// Of each, the number needed ([`AutoPolicy::min_references`]).
        needed: usize,
    },
    /// The labels disagree with their transitions no more than the reference's error explains:
    /// no label is replaced.
    Consistent {
        /// The excess share seen ([`TransitionStats::excess`]).
        excess: f32,
        /// The excess above which labels count as inconsistent.
        threshold: f32,
    },
    /// More labels disagree with their transitions than the model's error explains: replace each
    /// label whose transition residual exceeds `tau` by the action its transition implies.
    /// (`tau` is [`AutoPolicy::transition_replace_factor`] × the quantile.)
    Inconsistent {
        /// The excess share seen.
        excess: f32,
        /// τ_h.
        tau: f32,
    },
}

/// What [`AutoTally::stats`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct AutoStats {
    /// Steps seen, supported or not.
    pub steps: usize,
    /// Supported steps seen (the residuals the statistics are over).
    pub supported: usize,
    /// The median residual m (action units).
    pub median_residual: f32,
    /// The tail's lower edge, `tail_factor` × m.
    pub tail_cut: f32,
    /// Share of the supported residuals above the tail's edge, in [0, 1].
    pub tail_share: f32,
    /// Lag-1 correlation of consecutive residual vectors within blocks (`None` before two
    /// consecutive supported steps).
    pub lag1: Option<f32>,
}

/// Which branch of the decision table a choice took, with the comparison that decided it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(tag = "branch", rename_all = "kebab-case"))]
#[non_exhaustive]
pub enum AutoBranch {
    /// Too few supported steps to judge: the base configuration.
    Gathering {
        /// Supported steps seen.
        supported: usize,
        /// Supported steps needed.
        needed: usize,
    },
    /// No tail beyond what clean or densely noisy labels give: the base configuration, which
    /// leaves such labels about as they came.
    NoTail {
        /// The tail share seen.
        tail_share: f32,
        /// The share above which the tail counts.
        threshold: f32,
    },
    /// A tail, but consecutive residuals are so correlated that the consensus's own bias, not
    /// the labels, explains them: the base configuration.
    BiasedReference {
        /// The lag-1 correlation seen.
        lag1: f32,
        /// The correlation above which a tail is attributed to the reference.
        threshold: f32,
    },
    /// Sparse gross errors: a tail beyond what clean labels give. The fixed test at the tail's
    /// edge corrects (or discards) exactly the labels in the tail.
    GrossErrors {
        /// The tail share seen.
        tail_share: f32,
        /// The fixed τ_a chosen (the tail's edge, at least [`AutoPolicy::min_tau_a`]).
        tau_a: f32,
    },
}

/// A configuration chosen by [`AutoPolicy::choose`], with its evidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoChoice {
    /// The branch of the decision table and the comparison that decided it.
    pub branch: AutoBranch,
    /// The statistics it was chosen from.
    pub stats: AutoStats,
    /// The rule's configuration for the next episode.
    pub config: ConsensusConfig,
    /// The transition check's branch (always [`TransitionBranch::Unchecked`] for a caller that
    /// feeds no references), with its statistics when there are any.
    pub transition: TransitionBranch,
    /// The transition check's statistics (`None` before references were observed).
    pub transition_stats: Option<TransitionStats>,
}

impl AutoChoice {
    /// τ_h when the transition check says to replace labels (the caller replaces each label whose
    /// transition residual exceeds it by its reference), `None` otherwise.
    pub fn transition_tau(&self) -> Option<f32> {
        match self.transition {
            TransitionBranch::Inconsistent { tau, .. } => Some(tau),
            _ => None,
        }
    }
}

/// The decision table of `auto` and its thresholds (defaults: measured on the harness's
/// calibration seeds, docs/notebook/2026-12-25-auto-mode.md).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct AutoPolicy {
    /// The configuration before any evidence and on every branch but
    /// [`AutoBranch::GrossErrors`]: by default the rule's default with its block gate closed
    /// ([`AutoPolicy::observing`]), which leaves every label as it came and still reports every
    /// step's residual. (The open gate 120 in the transition-aware context altered 1.2% of clean
    /// labels on a calibration seed; docs/notebook/2026-12-25-auto-mode.md.)
    #[cfg_attr(feature = "serde", serde(skip))]
    pub base: ConsensusConfig,
    /// Supported steps needed before the table leaves the base configuration (≥ 1).
    pub min_supported: usize,
    /// The tail's edge in multiples of the median residual (> 1).
    pub tail_factor: f32,
    /// The tail share above which the labels are taken to carry sparse gross errors, in (0, 1).
    pub tail_share: f32,
    /// The lag-1 correlation above which a tail is attributed to the reference's bias, in
    /// (0, 1]; 1 never refuses.
    pub max_lag1: f32,
    /// The smallest τ_a the gross-error branch uses (> 0, action units).
    pub min_tau_a: f32,
    /// Labels with a reference and reference errors needed (each) before the transition check
    /// judges (≥ 1).
    pub min_references: usize,
    /// The quantile of the models' absolute errors τ_h is a multiple of, in (0, 1).
    pub transition_quantile: f32,
    /// τ_h in multiples of that quantile (≥ 1).
    pub transition_factor: f32,
    /// Once labels are found inconsistent, those with h_t above this multiple of the quantile are
    /// replaced (in (0, `transition_factor`]): lower than τ_h, since under wrong records the
    /// implied action is the better label even where the contrast is small.
    pub transition_replace_factor: f32,
    /// The excess share ([`TransitionStats::excess`]) above which labels count as inconsistent
    /// with their transitions, in [0, 1).
    pub transition_excess: f32,
}

impl Default for AutoPolicy {
    /// Base [`AutoPolicy::observing`] of the rule's default; 200 supported steps; tail beyond 3×
    /// the median residual; gross errors above a 15% tail with a lag-1 correlation of at most 0.3;
    /// τ_a at least 0.1 (calibration seeds 1000-1002, Panda; docs/notebook/2026-12-25-auto-mode.md).
    /// The transition check: 200 of each kind of residual, τ_h = 4 × the 95th percentile of the
    /// models' absolute errors, labels inconsistent above an excess of 4%, then replaced above
    /// 1 × that percentile (the same seeds, every human-like error model under both semantics;
    /// docs/notebook/2026-12-25-transition-check.md).
    fn default() -> Self {
        AutoPolicy {
            base: AutoPolicy::observing(ConsensusConfig::default()),
            min_supported: 200,
            tail_factor: 3.0,
            tail_share: 0.15,
            max_lag1: 0.3,
            min_tau_a: 0.1,
            min_references: 200,
            transition_quantile: 0.95,
            transition_factor: 4.0,
            transition_replace_factor: 1.0,
            transition_excess: 0.04,
        }
    }
}

impl AutoPolicy {
    /// `config` with a noise-aware test whose block gate is closed (`f32::MAX`): the rule
    /// reports every supported step's residual and expected residual in its evidence and alters
    /// no label. A noise-aware test keeps its other thresholds; any other test becomes the
    /// default noise-aware one.
    pub fn observing(config: ConsensusConfig) -> ConsensusConfig {
        let aware = match config.test {
            Test::NoiseAware(t) => t,
            _ => NoiseAwareTest::default(),
        };
        ConsensusConfig {
            test: Test::NoiseAware(NoiseAwareTest {
                gate: f32::MAX,
                ..aware
            }),
            ..config
        }
    }

    /// Checks every threshold's range and the base configuration.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        self.base.validate()?;
        if self.min_supported == 0 {
            return Err(Error::config("min_supported", self.min_supported, ">= 1"));
        }
        if !(self.tail_factor.is_finite() && self.tail_factor > 1.0) {
            return Err(Error::config(
                "tail_factor",
                self.tail_factor,
                "finite and > 1",
            ));
        }
        if !(self.tail_share > 0.0 && self.tail_share < 1.0) {
            return Err(Error::config("tail_share", self.tail_share, "in (0, 1)"));
        }
        if !(self.max_lag1 > 0.0 && self.max_lag1 <= 1.0) {
            return Err(Error::config("max_lag1", self.max_lag1, "in (0, 1]"));
        }
        if !(self.min_tau_a.is_finite() && self.min_tau_a > 0.0) {
            return Err(Error::config("min_tau_a", self.min_tau_a, "finite and > 0"));
        }
        if self.min_references == 0 {
            return Err(Error::config("min_references", self.min_references, ">= 1"));
        }
        if !(self.transition_quantile > 0.0 && self.transition_quantile < 1.0) {
            return Err(Error::config(
                "transition_quantile",
                self.transition_quantile,
                "in (0, 1)",
            ));
        }
        if !(self.transition_factor.is_finite() && self.transition_factor >= 1.0) {
            return Err(Error::config(
                "transition_factor",
                self.transition_factor,
                "finite and >= 1",
            ));
        }
        if !(self.transition_replace_factor > 0.0
            && self.transition_replace_factor <= self.transition_factor)
        {
            return Err(Error::config(
                "transition_replace_factor",
                self.transition_replace_factor,
                "in (0, transition_factor]",
            ));
        }
        if !(self.transition_excess >= 0.0 && self.transition_excess < 1.0) {
            return Err(Error::config(
                "transition_excess",
                self.transition_excess,
                "in [0, 1)",
            ));
        }
        Ok(())
    }

    /// The configuration for the next episode from `tally`'s statistics (the table in the
    /// [module docs](self)).
    pub fn choose(&self, tally: &AutoTally) -> AutoChoice {
        let stats = tally.stats(self.tail_factor);
        let transition_stats =
            tally.transition_stats(self.transition_quantile, self.transition_factor);
        let transition = self.transition_branch(tally, transition_stats);
        let base = |branch| AutoChoice {
            branch,
            stats,
            config: self.base,
            transition,
            transition_stats,
        };
        if stats.supported < self.min_supported {
            return base(AutoBranch::Gathering {
                supported: stats.supported,
                needed: self.min_supported,
            });
        }
        if stats.tail_share <= self.tail_share {
            return base(AutoBranch::NoTail {
                tail_share: stats.tail_share,
                threshold: self.tail_share,
            });
        }
        if let Some(lag1) = stats.lag1.filter(|&l| l > self.max_lag1) {
            return base(AutoBranch::BiasedReference {
                lag1,
                threshold: self.max_lag1,
            });
        }
        let tau_a = stats.tail_cut.max(self.min_tau_a);
        AutoChoice {
            branch: AutoBranch::GrossErrors {
                tail_share: stats.tail_share,
                tau_a,
            },
            stats,
            config: ConsensusConfig {
                test: Test::Fixed(FixedTest {
                    tau_a,
                    ..FixedTest::default()
                }),
                ..self.base
            },
            transition,
            transition_stats,
        }
    }

    fn transition_branch(
        &self,
        tally: &AutoTally,
        stats: Option<TransitionStats>,
    ) -> TransitionBranch {
        let (labels, references) = (tally.transitions.len(), tally.reference_errors.len());
        let needed = self.min_references;
        match stats {
            Some(s) if labels >= needed && references >= needed => {
                let excess = s.excess();
                if excess > self.transition_excess {
                    TransitionBranch::Inconsistent {
                        excess,
                        tau: s.tau * self.transition_replace_factor / self.transition_factor,
                    }
                } else {
                    TransitionBranch::Consistent {
                        excess,
                        threshold: self.transition_excess,
                    }
                }
            }
            _ => TransitionBranch::Unchecked {
                labels,
                references,
                needed,
            },
        }
    }
}
