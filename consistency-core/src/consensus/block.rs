//! The block decision that follows the per-step tests (steps 3-5 of
//! [`ConsensusRule`](super::ConsensusRule)), shared by `decide` and its reference implementation.

use super::stats::median;
use super::FlatConsensus;
use crate::decision::{Decision, DiscardReason, Evidence, KeepReason};
use crate::segment::Segment;

/// The decision on `candidate` from its per-step results: the steps that were `supported` and the
/// `outliers` among them, the per-step `consensus` (rows of action values), the evidence so far
/// and, in the noise-aware mode, the candidate's actions with the altered steps `shrunk`.
pub(super) fn judge(
    candidate: &Segment,
    mut evidence: Evidence,
    consensus: Vec<f32>,
    supported: &[usize],
    outliers: Vec<usize>,
    shrunk: Option<&[f32]>,
    c: &FlatConsensus,
) -> Decision {
    let (l, a_dim) = (candidate.len(), candidate.action_dim());
    // (3) nothing to judge, or nothing wrong.
    if supported.is_empty() {
        evidence.consensus = consensus;
        return Decision::Keep {
            reason: KeepReason::Unsupported,
            evidence,
        };
    }
    let mut taus: Vec<f32> = supported
        .iter()
        .map(|&t| evidence.step_thresholds[t])
        .collect();
    let tau_med = median(&mut taus);
    for nb in &mut evidence.neighbours {
        nb.conflicting = nb.action_gap > tau_med;
    }
    evidence.conflict_fraction = outliers.len() as f32 / l as f32;
    if outliers.is_empty() {
        evidence.consensus = consensus;
        return Decision::Keep {
            reason: KeepReason::Consistent,
            evidence,
        };
    }
    if let Some(shrunk) = shrunk {
        let replacement = outliers
            .iter()
            .flat_map(|&t| shrunk[t * a_dim..(t + 1) * a_dim].iter().copied())
            .collect();
        evidence.consensus = consensus;
        return Decision::Correct {
            evidence,
            steps: outliers,
            replacement,
        };
    }
    // (4) a well-supported block that mostly disagrees.
    let mean_support = supported
        .iter()
        .map(|&t| f64::from(evidence.step_support[t]))
        .sum::<f64>()
        / supported.len() as f64;
    if outliers.len() as f64 > f64::from(c.chunk_frac) * l as f64
        && mean_support >= c.chunk_support as f64
    {
        let mut mean_res = vec![0f64; a_dim];
        for &t in supported {
            for (d, m) in mean_res.iter_mut().enumerate() {
                *m += f64::from(candidate.action(t)[d]) - f64::from(consensus[t * a_dim + d]);
            }
        }
        let norm = mean_res
            .iter()
            .map(|m| (m / supported.len() as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        evidence.consensus = consensus;
        if norm > f64::from(tau_med) {
            return Decision::Discard {
                reason: DiscardReason::Disagrees,
                evidence,
            };
        }
        let proposal = evidence.consensus.clone();
        return Decision::Requery {
            evidence,
            outliers,
            proposal,
        };
    }
    // (5) correct exactly the outliers.
    let replacement = outliers
        .iter()
        .flat_map(|&t| consensus[t * a_dim..(t + 1) * a_dim].iter().copied())
        .collect();
    evidence.consensus = consensus;
    Decision::Correct {
        evidence,
        steps: outliers,
        replacement,
    }
}
