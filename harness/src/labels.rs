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
}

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
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn ratio(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

impl LabelTally {
    /// Counts one online label: its `raw` value (what the noisy expert gave), the `clean` expert
    /// action and what the filter `admitted` (`None` when dropped).
    pub fn push(&mut self, raw: &[f32], clean: &[f32], admitted: Option<&[f32]>) {
        let delta = 0.1 * (raw.len() as f64).sqrt();
        let noise = l2(raw, clean);
        let corrupted = noise > delta;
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
        }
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
}
