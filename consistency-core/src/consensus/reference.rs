//! The consensus rule's straightforward implementation (the code before the latency work of
//! issue 10), kept for tests: the optimised [`ConsensusRule::decide`](super::ConsensusRule) must
//! return exactly the same decisions, evidence and corrected actions.

use super::stats::median;
use super::{ConsensusRule, Fit};
use crate::decision::{Decision, Neighbour};
use crate::error::{Error, Result};
use crate::memory::SegmentMemory;
use crate::rule::retrieve;
use crate::segment::Segment;

/// Squared Euclidean distance in f64, or `None` as soon as it exceeds `r2`.
fn dist2_within(a: &[f32], b: &[f32], r2: f64) -> Option<f64> {
    let mut acc = 0f64;
    for (&x, &y) in a.iter().zip(b) {
        acc += (f64::from(x) - f64::from(y)).powi(2);
        if acc > r2 {
            return None;
        }
    }
    Some(acc)
}

/// The reference decision of `rule` (the original `decide`, verbatim).
pub(super) fn decide(
    rule: &ConsensusRule,
    candidate: &Segment,
    embedding: &[f32],
    memory: &dyn SegmentMemory,
) -> Result<Decision> {
    let c = &rule.flat;
    c.exempt_dims.check(candidate.action_dim())?;
    let (retrieved, mut evidence) = match retrieve(memory, embedding, c.k_segments)? {
        Ok(hits) => hits,
        Err(keep) => return Ok(keep),
    };
    let (l, a_dim, c_dim) = (
        candidate.len(),
        candidate.action_dim(),
        candidate.context_dim(),
    );
    let exempt = c.exempt_dims;
    // (1) the reference pool.
    let mut pool: Vec<(u64, &Segment)> = Vec::with_capacity(retrieved.len());
    let cand_mean_a = candidate.mean_action();
    let cand_mean_r = candidate.mean_reward();
    for &(id, similarity) in retrieved.iter().take_while(|(_, s)| *s >= c.tau_sim) {
        let Some(seg) = memory.get(id) else { continue };
        if seg.action_dim() != a_dim {
            return Err(Error::IncompatibleSegment {
                what: "action",
                expected: seg.action_dim(),
                got: a_dim,
            });
        }
        if seg.context_dim() != c_dim {
            return Err(Error::IncompatibleSegment {
                what: "context",
                expected: seg.context_dim(),
                got: c_dim,
            });
        }
        if !seg.admission().is_reference() {
            continue;
        }
        evidence.neighbours.push(Neighbour {
            id,
            similarity,
            action_gap: exempt.l2(&cand_mean_a, &seg.mean_action()),
            reward_gap: (cand_mean_r - seg.mean_reward()).abs(),
            conflicting: false,
        });
        pool.push((id.0, seg));
    }
    // (2) per-step consensus.
    let r2 = f64::from(c.radius).powi(2);
    let mut near: Vec<(f64, u64, usize, usize)> = Vec::new();
    let mut column: Vec<f32> = Vec::with_capacity(c.k_steps);
    let mut dev: Vec<f32> = Vec::with_capacity(c.k_steps);
    let (mut xs, mut ys, mut fit) = (Vec::new(), Vec::new(), Fit::default());
    let mut consensus = Vec::with_capacity(l * a_dim);
    let mut outliers = Vec::new();
    let mut supported = Vec::new();
    for t in 0..l {
        let x_t = candidate.context(t);
        near.clear();
        for (p, &(id, seg)) in pool.iter().enumerate() {
            for (j, x_j) in seg.contexts().chunks_exact(c_dim).enumerate() {
                if let Some(d2) = dist2_within(x_t, x_j, r2) {
                    near.push((d2, id, p, j));
                }
            }
        }
        let n = near.len().min(c.k_steps);
        let a_t = candidate.action(t);
        if n < c.min_support {
            evidence.step_support.push(n as u32);
            evidence.step_gaps.push(0.0);
            evidence.step_thresholds.push(0.0);
            consensus.extend_from_slice(a_t);
            continue;
        }
        if near.len() > n {
            near.select_nth_unstable_by(n - 1, |a, b| {
                a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.3.cmp(&b.3))
            });
            near.truncate(n);
        }
        let start = consensus.len();
        let mut fitted = None;
        if let Some(lambda) = c.ridge {
            xs.clear();
            ys.clear();
            for &(_, _, p, j) in &near {
                let seg = pool[p].1;
                xs.extend(
                    seg.context(j)
                        .iter()
                        .zip(x_t)
                        .map(|(&v, &o)| f64::from(v) - f64::from(o)),
                );
                ys.extend(seg.action(j).iter().map(|&v| f64::from(v)));
            }
            fitted = fit.solve(&xs, &ys, n, c_dim, a_dim, f64::from(lambda) * n as f64);
        }
        let se = match fitted {
            Some((intercept, leverage, scale)) => {
                consensus.extend(intercept.iter().map(|&v| v as f32));
                let spread2: f64 = scale
                    .iter()
                    .enumerate()
                    .filter(|&(d, _)| !exempt.contains(d))
                    .map(|(_, s)| s * s)
                    .sum();
                spread2.sqrt() * leverage.max(0.0).sqrt()
            }
            None => {
                let mut spread2 = 0f64;
                for d in 0..a_dim {
                    column.clear();
                    column.extend(near.iter().map(|&(_, _, p, j)| pool[p].1.action(j)[d]));
                    let med = median(&mut column);
                    dev.clear();
                    dev.extend(column.iter().map(|&v| (v - med).abs()));
                    let sigma = 1.4826 * f64::from(median(&mut dev));
                    if !exempt.contains(d) {
                        spread2 += sigma * sigma;
                    }
                    consensus.push(med);
                }
                spread2.sqrt() * 1.2533 / (n as f64).sqrt()
            }
        };
        for d in exempt.iter() {
            consensus[start + d] = a_t[d];
        }
        let tau = match c.tau_a {
            Some(tau) => tau,
            None => ((f64::from(c.z) * se) as f32).max(c.tau_floor),
        };
        let gap = exempt.l2(a_t, &consensus[start..start + a_dim]);
        evidence.step_support.push(n as u32);
        evidence.step_gaps.push(gap);
        evidence.step_thresholds.push(tau);
        supported.push(t);
        let agreeing = || {
            near.iter()
                .filter(|&&(_, _, p, j)| exempt.l2(a_t, pool[p].1.action(j)) <= tau)
                .count()
        };
        if gap > tau && (c.min_agree == 0 || agreeing() < c.min_agree) {
            outliers.push(t);
        }
    }
    // (3)-(5): the block's decision, shared with `decide`.
    Ok(super::block::judge(
        candidate, evidence, consensus, &supported, outliers, None, c,
    ))
}
