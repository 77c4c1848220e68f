//! Noise tools of the consensus rule: the residual tally of the noise-aware mode and the label
//! noise estimate from stored segments.

use crate::decision::Evidence;
use crate::error::{Error, Result};
use crate::segment::Segment;

/// Residuals of the noise-aware consensus rule accumulated over decisions (e.g. over the episodes
/// of one run): Σ_t ‖a_t − c_t‖² against Σ_t V_t over every supported step seen. A ratio near
/// what clean feedback gives means the residuals are explained by the context bias; a larger one
/// that the feedback is noisier than that. Feed it every decision with [`observe`](Self::observe)
/// and set [`NoiseAwareTest::gate`](super::NoiseAwareTest::gate) from [`ratio`](Self::ratio) between episodes
/// ([`ConsistencyFilter::rule_mut`](crate::ConsistencyFilter::rule_mut) and
/// [`ConsensusRule::set_config`](super::ConsensusRule::set_config)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResidualTally {
    /// Σ ‖a_t − c_t‖² over the supported steps observed.
    pub residual2: f64,
    /// Σ V_t over the same steps.
    pub expected: f64,
    /// Steps observed (supported steps of noise-aware decisions).
    pub steps: usize,
}

impl ResidualTally {
    /// Adds the supported steps of a decision's evidence (nothing for a decision without
    /// `step_expected`, i.e. not made in the noise-aware mode).
    pub fn observe(&mut self, evidence: &Evidence) {
        // An unsupported step has gap 0 and V 0: it adds nothing and is not counted.
        for (t, &v) in evidence.step_expected.iter().enumerate() {
            let g = f64::from(evidence.step_gaps.get(t).copied().unwrap_or(0.0));
            if g > 0.0 || v > 0.0 {
                self.residual2 += g * g;
                self.expected += f64::from(v);
                self.steps += 1;
            }
        }
    }

    /// Σ residual² / Σ V (`None` before any step with V > 0).
    pub fn ratio(&self) -> Option<f64> {
        (self.expected > 0.0).then(|| self.residual2 / self.expected)
    }
}

/// Label noise estimated from pairs of stored steps: see [`estimate_label_noise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelNoise {
    /// Per-dimension label variance σ² = mean over the pairs of ‖y_j − y_k‖² / (2A).
    pub var: f32,
    /// Pairs it was estimated from.
    pub pairs: usize,
}

/// Estimates the per-dimension label noise σ² of stored segments (for
/// [`NoiseAwareTest::demo_var`](super::NoiseAwareTest::demo_var)) from every pair of steps of *different* episodes
/// ([`Origin::episode`](crate::Origin)) whose contexts lie within `radius` of each other: at
/// nearly the same context the expert's clean action is nearly the same, so
/// E‖y_j − y_k‖² ≈ 2A σ² (any context bias left inflates the estimate, so keep `radius` small).
/// `None` when no pair is that close. Cost: quadratic in the number of steps.
///
/// # Errors
/// [`Error::InvalidConfig`] for a `radius` that is not finite and > 0;
/// [`Error::IncompatibleSegment`] when the segments' action or context dimensions differ.
pub fn estimate_label_noise<'a>(
    segments: impl IntoIterator<Item = &'a Segment>,
    radius: f32,
) -> Result<Option<LabelNoise>> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Error::config("radius", radius, "a finite value > 0"));
    }
    let segs: Vec<&Segment> = segments.into_iter().collect();
    let Some(first) = segs.first() else {
        return Ok(None);
    };
    let (a_dim, c_dim) = (first.action_dim(), first.context_dim());
    for s in &segs {
        if s.action_dim() != a_dim {
            return Err(Error::IncompatibleSegment {
                what: "action",
                expected: a_dim,
                got: s.action_dim(),
            });
        }
        if s.context_dim() != c_dim {
            return Err(Error::IncompatibleSegment {
                what: "context",
                expected: c_dim,
                got: s.context_dim(),
            });
        }
    }
    let steps: Vec<(u64, &[f32], &[f32])> = segs
        .iter()
        .flat_map(|s| (0..s.len()).map(move |t| (s.origin().episode, s.context(t), s.action(t))))
        .collect();
    let r2 = f64::from(radius).powi(2);
    let sq = |x: &[f32], y: &[f32]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (f64::from(*p) - f64::from(*q)).powi(2))
            .sum::<f64>()
    };
    let (mut sum, mut pairs) = (0f64, 0usize);
    for (i, &(ei, xi, yi)) in steps.iter().enumerate() {
        for &(ej, xj, yj) in &steps[i + 1..] {
            if ei != ej && sq(xi, xj) <= r2 {
                sum += sq(yi, yj);
                pairs += 1;
            }
        }
    }
    Ok((pairs > 0).then(|| LabelNoise {
        var: (sum / (2.0 * a_dim as f64 * pairs as f64)) as f32,
        pairs,
    }))
}
