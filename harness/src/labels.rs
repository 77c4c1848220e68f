//! Label quality: how the online expert labels that reach the human buffer compare with the clean
//! expert actions (ground truth the filter never sees).
//!
//! A label is *corrupted* when the noise moved it by more than δ = 0.1·√A (L2, after clipping; A
//! action dimensions) and *flagged* when the filter changed or dropped it (corrected, substituted
//! or discarded). Precision and recall of the flags are measured against corruption.

use serde::{Deserialize, Serialize};

/// Running counts over online labels; [`LabelTally::metrics`] turns them into rates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelTally {
    /// Online expert labels seen.
    pub labels: u64,
    /// Labels moved by more than δ by the noise.
    pub corrupted: u64,
    /// Labels the noise changed at all.
    pub changed_by_noise: u64,
    /// Labels the filter changed or dropped.
    pub flagged: u64,
    /// Flagged labels that were corrupted.
    pub flagged_corrupted: u64,
    /// Flagged labels that the noise had changed at all.
    pub flagged_changed: u64,
    /// Uncorrupted labels that were changed or dropped.
    pub clean_altered: u64,
    /// Labels admitted to the human buffer.
    pub admitted: u64,
    /// Σ ‖raw − clean‖ over every label.
    pub raw_error_sum: f64,
    /// Σ ‖admitted − clean‖ over admitted labels.
    pub admitted_error_sum: f64,
    /// Error correlation of consecutive labels ([`LabelTally::push_consecutive`]): for the raw
    /// labels, the admitted ones and those the filter changed, Σ e_{t−1}·e_t and
    /// Σ (‖e_{t−1}‖² + ‖e_t‖²) / 2 over pairs of consecutive steps (e = label − clean).
    #[serde(default)]
    pub lag: [ErrorPairs; 3],
}

/// Sums over pairs of consecutive label errors (see [`LabelTally::lag`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorPairs {
    /// Σ e_{t−1}·e_t.
    pub cross: f64,
    /// Σ (‖e_{t−1}‖² + ‖e_t‖²) / 2.
    pub energy: f64,
    /// Pairs counted.
    pub pairs: u64,
}

impl ErrorPairs {
    fn push(&mut self, prev: &[f32], prev_clean: &[f32], cur: &[f32], cur_clean: &[f32]) {
        let (mut cross, mut energy) = (0f64, 0f64);
        for (((&p, &pc), &c), &cc) in prev.iter().zip(prev_clean).zip(cur).zip(cur_clean) {
            let (a, b) = (f64::from(p) - f64::from(pc), f64::from(c) - f64::from(cc));
            cross += a * b;
            energy += 0.5 * (a * a + b * b);
        }
        self.cross += cross;
        self.energy += energy;
        self.pairs += 1;
    }

    /// Σ e_{t−1}·e_t / Σ (‖e_{t−1}‖² + ‖e_t‖²) / 2, in [−1, 1] (`None` without error energy).
    fn correlation(&self) -> Option<f64> {
        (self.pairs > 0 && self.energy > 0.0).then(|| self.cross / self.energy)
    }
}

/// One online label for [`LabelTally::push_consecutive`]: the raw label, the clean action and
/// what was admitted (`None`: dropped).
pub type LabelTriple<'a> = (&'a [f32], &'a [f32], Option<&'a [f32]>);

/// Rates derived from a [`LabelTally`] (`None` where the denominator is 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LabelMetrics {
    /// Online expert labels seen.
    pub online_labels_seen: u64,
    /// Labels moved by more than δ by the noise.
    pub corrupted: u64,
    /// Share of flagged labels that were corrupted.
    pub detection_precision: Option<f64>,
    /// Share of corrupted labels that were flagged.
    pub detection_recall: Option<f64>,
    /// Share of labels the noise changed at all that were flagged.
    pub detection_recall_any: Option<f64>,
    /// Mean ‖raw − clean‖ over every online label.
    pub online_error_raw: Option<f64>,
    /// Mean ‖admitted − clean‖ over admitted online labels.
    pub online_error_admitted: Option<f64>,
    /// Share of uncorrupted online labels that were changed or dropped.
    pub clean_labels_altered: Option<f64>,
    /// Share of online labels admitted.
    pub admitted_share: Option<f64>,
    /// How much the errors (label − clean action) of labels at consecutive steps of an episode
    /// agree: Σ e_{t−1}·e_t / Σ (‖e_{t−1}‖² + ‖e_t‖²) / 2 over such pairs, for the raw labels.
    /// Independent noise gives about 0; an error that persists from step to step, which a
    /// learner cannot average out, up to 1 (docs/consensus.md, "A transition-aware context").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_correlation_raw: Option<f64>,
    /// The same over pairs of admitted labels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_correlation_admitted: Option<f64>,
    /// The same over pairs of labels both changed by the filter.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_correlation_changed: Option<f64>,
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// How far the noise moved a label, ‖raw − clean‖, and whether that makes it *corrupted*
/// (more than δ = 0.1·√A): the core's definition, which its calibration scores with too.
pub use consistency_core::calibrate::label_noise;

fn ratio(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

impl LabelTally {
    /// Counts one online label: its `raw` value (what the noisy expert gave), the `clean` expert
    /// action and what the filter `admitted` (`None` when dropped).
    pub fn push(&mut self, raw: &[f32], clean: &[f32], admitted: Option<&[f32]>) {
        let (noise, corrupted) = label_noise(raw, clean);
        let changed = raw != clean;
        let flagged = admitted != Some(raw);
        self.labels += 1;
        self.corrupted += u64::from(corrupted);
        self.changed_by_noise += u64::from(changed);
        self.raw_error_sum += noise;
        if flagged {
            self.flagged += 1;
            self.flagged_corrupted += u64::from(corrupted);
            self.flagged_changed += u64::from(changed);
            self.clean_altered += u64::from(!corrupted);
        }
        if let Some(a) = admitted {
            self.admitted += 1;
            self.admitted_error_sum += l2(a, clean);
        }
    }

    /// Counts the pair of labels at consecutive steps t − 1 and t of one episode, for the error
    /// correlations ([`LabelMetrics::error_correlation_raw`] and its siblings). Call it once per
    /// such pair, next to [`LabelTally::push`] for each label.
    pub fn push_consecutive(&mut self, prev: LabelTriple<'_>, cur: LabelTriple<'_>) {
        let ((p_raw, p_clean, p_adm), (c_raw, c_clean, c_adm)) = (prev, cur);
        self.lag[0].push(p_raw, p_clean, c_raw, c_clean);
        if let (Some(pa), Some(ca)) = (p_adm, c_adm) {
            self.lag[1].push(pa, p_clean, ca, c_clean);
            if pa != p_raw && ca != c_raw {
                self.lag[2].push(pa, p_clean, ca, c_clean);
            }
        }
    }

    /// The rates.
    pub fn metrics(&self) -> LabelMetrics {
        LabelMetrics {
            online_labels_seen: self.labels,
            corrupted: self.corrupted,
            detection_precision: ratio(self.flagged_corrupted, self.flagged),
            detection_recall: ratio(self.flagged_corrupted, self.corrupted),
            detection_recall_any: ratio(self.flagged_changed, self.changed_by_noise),
            online_error_raw: (self.labels > 0).then(|| self.raw_error_sum / self.labels as f64),
            online_error_admitted: (self.admitted > 0)
                .then(|| self.admitted_error_sum / self.admitted as f64),
            clean_labels_altered: ratio(self.clean_altered, self.labels - self.corrupted),
            admitted_share: ratio(self.admitted, self.labels),
            error_correlation_raw: self.lag[0].correlation(),
            error_correlation_admitted: self.lag[1].correlation(),
            error_correlation_changed: self.lag[2].correlation(),
        }
    }
}

/// One online expert label as the run saw it, for per-label analysis outside the run
/// (`consistency-il run --dump-labels`, [`crate::run::Trainer::record_labels`]): the label, the
/// clean action it stands for, what the filter admitted, and the two references a filter could
/// judge it by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct LabelRecord {
    /// The filter's id of the online episode.
    pub episode: u64,
    /// Step index in the episode.
    pub step: usize,
    /// ‖raw − clean‖ after clipping.
    pub noise: f64,
    /// Whether the noise moved the label by more than δ = 0.1·√A ([`label_noise`]).
    pub corrupted: bool,
    /// The label as recorded (the feedback, noisy or not).
    pub raw: Vec<f32>,
    /// The scripted expert's clean action (ground truth the filter never sees).
    pub clean: Vec<f32>,
    /// What reached the human buffer (`None`: dropped).
    pub admitted: Option<Vec<f32>>,
    /// The consensus rule's supported consensus at this step (`None`: another rule, or fewer
    /// than `min_support` supporters).
    pub consensus: Option<Vec<f32>>,
    /// The learner's ensemble mean at this step, before it trained on the episode.
    pub policy: Vec<f32>,
    /// The ensemble's novelty (mean member variance) at this step.
    pub novelty: f32,
}

/// The detection ceiling of a reference action (a run's `labels.ceiling`: the consensus rule's
/// consensus; `labels.policy_ceiling`: the learner's own prediction): the best that any
/// threshold τ on the residual ‖raw − reference‖ could do, τ chosen knowing which labels are
/// corrupted, when every supported label above τ is flagged and replaced by its reference. A
/// label without a reference (for the consensus: fewer than `min_support` supporters) cannot be
/// flagged. See docs/consensus.md, "The ceiling of the consensus reference".
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CeilingMetrics {
    /// Share of online labels with a supported consensus.
    pub supported_share: f64,
    /// Median of ‖consensus − clean‖ over supported labels.
    pub reference_error_q50: f64,
    /// 90th percentile of ‖consensus − clean‖ over supported labels.
    pub reference_error_q90: f64,
    /// Highest recall of any τ whose flags have precision ≥ 0.9 (0 when none has, and when no
    /// label is corrupted: see the run's `corrupted`).
    pub recall_at_precision_0_9: f64,
    /// Highest precision of any τ whose flags have recall ≥ 0.8 (0 when none has, and when no
    /// label is corrupted).
    pub precision_at_recall_0_8: f64,
    /// Lowest mean admitted error over mean raw error of any τ (1 = no τ helps).
    pub admitted_ratio_best: Option<f64>,
    /// The same when each supported label independently keeps the better of raw and consensus:
    /// the bound of any keep-or-replace filter with this reference.
    pub admitted_ratio_oracle: Option<f64>,
}

/// Each step's consensus action in the consensus rule's decisions on an episode of `steps` steps
/// (`a_dim` action dimensions): `Some` where the step had at least `min_support` supporters, `None`
/// elsewhere (unsupported steps, unfiltered blocks, other rules' evidence).
pub fn supported_consensus(
    blocks: &[consistency_core::BlockReport],
    steps: usize,
    a_dim: usize,
    min_support: usize,
) -> Vec<Option<Vec<f32>>> {
    let mut out = vec![None; steps];
    for b in blocks {
        let Some(d) = &b.decision else { continue };
        let e = d.evidence();
        for (i, &n) in e.step_support.iter().enumerate().take(b.len) {
            if n as usize >= min_support {
                if let (Some(slot), Some(c)) = (
                    out.get_mut(b.start + i),
                    e.consensus.get(i * a_dim..(i + 1) * a_dim),
                ) {
                    *slot = Some(c.to_vec());
                }
            }
        }
    }
    out
}

/// One online label for [`CeilingTally`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct CeilingStep {
    corrupted: bool,
    raw_error: f64,
    /// (‖raw − consensus‖, ‖consensus − clean‖) when supported.
    supported: Option<(f64, f64)>,
}

/// Collects online labels with their reference action (a consensus, or the policy's prediction) for
/// [`CeilingMetrics`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CeilingTally {
    steps: Vec<CeilingStep>,
}

/// One threshold τ of [`CeilingTally::sweep`]: what flagging every supported label whose
/// residual exceeds it (and replacing it by its consensus) gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Threshold {
    /// Flagged labels that are corrupted.
    pub flagged_corrupted: usize,
    /// Flagged labels that are not.
    pub flagged_clean: usize,
    /// Σ ‖admitted − clean‖ over every label, the flagged ones replaced by their consensus.
    pub admitted_error: f64,
}

impl CeilingTally {
    /// Counts one online label: its `raw` value, the `clean` expert action and the rule's
    /// `consensus` when the step was supported.
    pub fn push(&mut self, raw: &[f32], clean: &[f32], consensus: Option<&[f32]>) {
        let (raw_error, corrupted) = label_noise(raw, clean);
        self.steps.push(CeilingStep {
            corrupted,
            raw_error,
            supported: consensus.map(|c| (l2(raw, c), l2(c, clean))),
        });
    }

    /// Labels counted.
    pub fn labels(&self) -> usize {
        self.steps.len()
    }

    /// Corrupted labels counted.
    pub fn corrupted(&self) -> usize {
        self.steps.iter().filter(|s| s.corrupted).count()
    }

    /// Σ ‖raw − clean‖ over every label.
    pub fn raw_error(&self) -> f64 {
        self.steps.iter().map(|s| s.raw_error).sum()
    }

    /// Every threshold that flags a different set of labels, from the highest (one residual
    /// flagged, or several equal ones together) to the lowest (every supported label).
    pub fn sweep(&self) -> Vec<Threshold> {
        let mut sup: Vec<(f64, f64, bool, f64)> = self
            .steps
            .iter()
            .filter_map(|s| s.supported.map(|(r, e)| (r, e, s.corrupted, s.raw_error)))
            .collect();
        sup.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut t = Threshold {
            flagged_corrupted: 0,
            flagged_clean: 0,
            admitted_error: self.raw_error(),
        };
        let mut out = Vec::new();
        for (i, &(r, e, bad, raw)) in sup.iter().enumerate() {
            t.flagged_corrupted += usize::from(bad);
            t.flagged_clean += usize::from(!bad);
            t.admitted_error += e - raw;
            if sup.get(i + 1).is_none_or(|next| next.0 != r) {
                out.push(t);
            }
        }
        out
    }

    /// The ceiling, or `None` when no label had a supported consensus.
    pub fn metrics(&self) -> Option<CeilingMetrics> {
        let mut errors: Vec<f64> = self
            .steps
            .iter()
            .filter_map(|s| s.supported.map(|(_, e)| e))
            .collect();
        if errors.is_empty() {
            return None;
        }
        errors.sort_by(f64::total_cmp);
        let q = |p: f64| errors[((errors.len() - 1) as f64 * p).round() as usize];
        let corrupted = self.corrupted();
        let raw_total = self.raw_error();
        let oracle: f64 = raw_total
            - self
                .steps
                .iter()
                .filter_map(|s| s.supported.map(|(_, e)| (s.raw_error - e).max(0.0)))
                .sum::<f64>();
        let mut m = CeilingMetrics {
            supported_share: errors.len() as f64 / self.steps.len() as f64,
            reference_error_q50: q(0.5),
            reference_error_q90: q(0.9),
            ..CeilingMetrics::default()
        };
        let mut best = 1.0f64;
        for t in self.sweep() {
            let precision =
                t.flagged_corrupted as f64 / (t.flagged_corrupted + t.flagged_clean) as f64;
            let recall = ratio(t.flagged_corrupted as u64, corrupted as u64).unwrap_or(0.0);
            if precision >= 0.9 {
                m.recall_at_precision_0_9 = m.recall_at_precision_0_9.max(recall);
            }
            if recall >= 0.8 {
                m.precision_at_recall_0_8 = m.precision_at_recall_0_8.max(precision);
            }
            if raw_total > 0.0 {
                best = best.min(t.admitted_error / raw_total);
            }
        }
        m.admitted_ratio_best = (raw_total > 0.0).then_some(best);
        m.admitted_ratio_oracle = (raw_total > 0.0).then(|| oracle / raw_total);
        Some(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_flags_against_corruption() {
        let mut t = LabelTally::default();
        // Corrupted (moved 0.5 > δ = 0.1) and corrected back to clean: a true positive.
        t.push(&[0.5], &[0.0], Some(&[0.0]));
        // Clean and left alone.
        t.push(&[0.2], &[0.2], Some(&[0.2]));
        // Clean but dropped: a false positive that alters a clean label.
        t.push(&[0.2], &[0.2], None);
        // Moved by 0.05 < δ: not corrupted, but changed by the noise; left alone.
        t.push(&[0.25], &[0.2], Some(&[0.25]));
        let m = t.metrics();
        assert_eq!((m.online_labels_seen, m.corrupted), (4, 1));
        assert_eq!(m.detection_precision, Some(0.5));
        assert_eq!(m.detection_recall, Some(1.0));
        assert_eq!(m.detection_recall_any, Some(0.5));
        assert_eq!(m.clean_labels_altered, Some(1.0 / 3.0));
        let raw = (0.5 + 0.0 + 0.0 + 0.05f32 as f64) / 4.0;
        assert!((m.online_error_raw.unwrap() - raw).abs() < 1e-6);
        assert!((m.online_error_admitted.unwrap() - 0.05 / 3.0).abs() < 1e-6);
        assert_eq!(m.admitted_share, Some(0.75));
    }

    #[test]
    fn error_correlation_tells_a_persistent_error_from_independent_noise() {
        let mut t = LabelTally::default();
        let clean = [0.0f32, 0.0];
        // Raw noise alternating in sign (correlation −1); the filter replaces both labels of a
        // pair by the same biased value (correlation +1); a dropped label takes no admitted pair.
        let (a, b, bias) = ([0.3f32, 0.0], [-0.3f32, 0.0], [0.1f32, 0.1]);
        for _ in 0..5 {
            t.push_consecutive((&a, &clean, Some(&bias)), (&b, &clean, Some(&bias)));
        }
        t.push_consecutive((&a, &clean, Some(&a)), (&b, &clean, None));
        let m = t.metrics();
        assert_eq!(m.error_correlation_raw, Some(-1.0));
        assert_eq!(m.error_correlation_changed, Some(1.0));
        assert!((m.error_correlation_admitted.unwrap() - 1.0).abs() < 1e-12);
        // Labels left as they were: the admitted pairs are the raw ones; none was changed.
        let mut u = LabelTally::default();
        u.push_consecutive((&a, &clean, Some(&a)), (&a, &clean, Some(&a)));
        let m = u.metrics();
        assert_eq!(m.error_correlation_raw, m.error_correlation_admitted);
        assert_eq!(m.error_correlation_raw, Some(1.0));
        assert_eq!(m.error_correlation_changed, None);
        // Clean labels carry no error energy: no correlation to report.
        let mut z = LabelTally::default();
        z.push_consecutive(
            (&clean, &clean, Some(&clean)),
            (&clean, &clean, Some(&clean)),
        );
        assert_eq!(z.metrics().error_correlation_raw, None);
    }

    #[test]
    fn ceiling_of_a_perfect_reference_separates_every_label() {
        let mut t = CeilingTally::default();
        // Consensus = clean action: every corrupted label has residual ≥ its noise, every clean
        // label residual 0, so one τ flags exactly the corrupted ones and repairs them.
        for i in 0..10 {
            let clean = [0.1 * i as f32];
            t.push(&[clean[0] + 0.5], &clean, Some(&clean));
            t.push(&clean, &clean, Some(&clean));
        }
        let m = t.metrics().unwrap();
        assert_eq!(m.supported_share, 1.0);
        assert_eq!(m.recall_at_precision_0_9, 1.0);
        assert_eq!(m.precision_at_recall_0_8, 1.0);
        assert!(m.admitted_ratio_best.unwrap().abs() < 1e-12);
        assert!(m.admitted_ratio_oracle.unwrap().abs() < 1e-12);
        assert_eq!((m.reference_error_q50, m.reference_error_q90), (0.0, 0.0));
    }

    #[test]
    fn ceiling_of_a_useless_reference_helps_nothing() {
        let mut t = CeilingTally::default();
        // The consensus sits at the clean labels' side for corrupted labels and 1.0 away from the
        // clean ones: the clean labels always have the larger residual.
        for _ in 0..10 {
            t.push(&[0.5], &[0.0], Some(&[0.4]));
            t.push(&[0.0], &[0.0], Some(&[1.0]));
        }
        // An unsupported label counts in the recall's denominator but cannot be flagged.
        t.push(&[0.5], &[0.0], None);
        let m = t.metrics().unwrap();
        assert_eq!(m.supported_share, 20.0 / 21.0);
        assert_eq!(m.recall_at_precision_0_9, 0.0);
        // Recall 10/11 ≥ 0.8 needs τ below 0.1, which flags all 20: precision 0.5.
        assert_eq!(m.precision_at_recall_0_8, 0.5);
        // Flagging only the clean labels (τ in (0.1, 1.0)) makes things worse; flagging all
        // replaces 0.5 by 0.4 ten times and 0 by 1.0 ten times: no τ beats admitting raw.
        assert_eq!(m.admitted_ratio_best, Some(1.0));
        // Per-label oracle: only the corrupted labels improve (0.5 → 0.4).
        let oracle = (11.0 * 0.5 - 10.0 * 0.1) / (11.0 * 0.5);
        assert!((m.admitted_ratio_oracle.unwrap() - oracle).abs() < 1e-6);
        // Equal residuals are flagged together: the ten clean labels (residual 1.0), then the
        // ten supported corrupted ones (0.1).
        let flags: Vec<(usize, usize)> = t
            .sweep()
            .iter()
            .map(|t| (t.flagged_corrupted, t.flagged_clean))
            .collect();
        assert_eq!(flags, vec![(0, 10), (10, 10)]);
        assert_eq!(CeilingTally::default().metrics(), None);
    }
}
