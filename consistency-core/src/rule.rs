//! Admission rules: decide one candidate segment against a memory.

use crate::decision::{Decision, DiscardReason, Evidence, KeepReason, Neighbour};
use crate::error::{Error, Result};
use crate::memory::{SegmentId, SegmentMemory};
use crate::segment::Segment;

/// Decides whether a candidate segment (with its embedding) enters the human buffer, given the
/// memory of accepted segments.
pub trait AdmissionRule {
    /// Decides `candidate` (embedded as `embedding`) against `memory`.
    ///
    /// # Errors
    /// An embedding the memory rejects (wrong dimension, zero norm, non-finite), or a candidate whose
    /// action dimension differs from the stored segments'.
    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision>;

    /// A canonical description of the rule and its thresholds, recorded in filter snapshots and
    /// compared on load ([`ConsistencyFilter::load_snapshot`](crate::ConsistencyFilter::load_snapshot)).
    /// The crate's rules give [`RuleConfig::describe`](crate::RuleConfig::describe); the default,
    /// `None`, is not checked.
    fn describe(&self) -> Option<String> {
        None
    }
}

impl<T: AdmissionRule + ?Sized> AdmissionRule for &T {
    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        (**self).decide(candidate, embedding, memory)
    }
    fn describe(&self) -> Option<String> {
        (**self).describe()
    }
}

impl<T: AdmissionRule + ?Sized> AdmissionRule for Box<T> {
    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        (**self).decide(candidate, embedding, memory)
    }
    fn describe(&self) -> Option<String> {
        (**self).describe()
    }
}

/// Admits every segment unchanged: ThriftyDAgger's behaviour, and the baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct AdmitAll;

impl AdmissionRule for AdmitAll {
    fn decide(
        &self,
        _candidate: &Segment,
        _embedding: &[f32],
        _memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        Ok(Decision::Keep {
            reason: KeepReason::AdmitAll,
            evidence: Evidence::default(),
        })
    }
    fn describe(&self) -> Option<String> {
        Some(crate::RuleConfig::AdmitAll.describe())
    }
}

/// The retrieval every memory-based rule starts with: the top-`k` neighbours of `embedding` and
/// evidence holding ŝ, or `Err` with the decision for an empty memory (Keep, nothing to compare
/// with).
pub(crate) type Retrieved = std::result::Result<(Vec<(SegmentId, f32)>, Evidence), Decision>;

pub(crate) fn retrieve(
    memory: &dyn SegmentMemory,
    embedding: &[f32],
    k: usize,
) -> Result<Retrieved> {
    let retrieved = memory.top_k(embedding, k)?;
    let Some(&(_, s_hat)) = retrieved.first() else {
        return Ok(Err(Decision::Keep {
            reason: KeepReason::EmptyMemory,
            evidence: Evidence::default(),
        }));
    };
    let evidence = Evidence {
        max_similarity: Some(s_hat),
        ..Evidence::default()
    };
    Ok(Ok((retrieved, evidence)))
}

pub(crate) fn check_tau_sim(tau_sim: f32) -> Result<()> {
    if !(-1.0..=1.0).contains(&tau_sim) {
        return Err(Error::config("tau_sim", tau_sim, "a value in [-1, 1]"));
    }
    Ok(())
}

/// The paper's "similarity only" ablation.
///
/// Interpretation (the paper gives no formula): the encoder's similarity is used as a trust gate and
/// nothing else. A candidate whose highest similarity to memory is below τ_sim has no trusted context
/// and is **discarded**; every other candidate is **kept unchanged**. Actions are never compared, so
/// there is no correction and no requery. With an empty memory the candidate is kept (there is nothing
/// to gate against; in the harness the memory is seeded from bootstrap demos, so this does not arise).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SimilarityGate {
    tau_sim: f32,
}

impl SimilarityGate {
    /// A gate at similarity threshold `tau_sim` ∈ [−1, 1].
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] outside [−1, 1] or NaN.
    pub fn new(tau_sim: f32) -> Result<Self> {
        check_tau_sim(tau_sim)?;
        Ok(SimilarityGate { tau_sim })
    }

    /// The threshold τ_sim.
    pub fn tau_sim(&self) -> f32 {
        self.tau_sim
    }
}

impl AdmissionRule for SimilarityGate {
    fn describe(&self) -> Option<String> {
        Some(
            crate::RuleConfig::Similarity {
                tau_sim: self.tau_sim,
            }
            .describe(),
        )
    }

    fn decide(
        &self,
        _candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        let (_, evidence) = match retrieve(memory, embedding, 1)? {
            Ok(hits) => hits,
            Err(keep) => return Ok(keep),
        };
        if evidence.max_similarity.unwrap_or(-1.0) < self.tau_sim {
            Ok(Decision::Discard {
                reason: DiscardReason::Unsupported,
                evidence,
            })
        } else {
            Ok(Decision::Keep {
                reason: KeepReason::SupportedContext,
                evidence,
            })
        }
    }
}

/// Thresholds of [`ConsistencyRule`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ConsistencyConfig {
    /// Similarity threshold τ_sim ∈ [−1, 1]: neighbours at or above it count as the same context.
    pub tau_sim: f32,
    /// Action threshold τ_a > 0 (L2 distance in action units).
    pub tau_a: f32,
    /// Conflict fraction τ_frac ∈ (0, 1] at or above which the segment is discarded.
    pub tau_frac: f32,
    /// Neighbours retrieved, k ≥ 1.
    pub k: usize,
    /// Fraction ρ ∈ [0, 1] of steps correctable: up to max(1, ⌊ρ·L⌋) outliers are corrected.
    pub rho: f32,
    /// Optional reward exemption τ_r (finite): a conflict is justified when the candidate's mean
    /// reward exceeds the reference's by more than τ_r. Off (`None`) by default.
    #[cfg_attr(feature = "serde", serde(default))]
    pub tau_r: Option<f32>,
}

impl Default for ConsistencyConfig {
    /// τ_sim 0.9, τ_a 0.3, τ_frac 0.5, k 5, ρ 0.25, no reward exemption.
    fn default() -> Self {
        ConsistencyConfig {
            tau_sim: 0.9,
            tau_a: 0.3,
            tau_frac: 0.5,
            k: 5,
            rho: 0.25,
            tau_r: None,
        }
    }
}

impl ConsistencyConfig {
    /// Checks every field's range.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        check_tau_sim(self.tau_sim)?;
        if !(self.tau_a.is_finite() && self.tau_a > 0.0) {
            return Err(Error::config("tau_a", self.tau_a, "a finite value > 0"));
        }
        if !(self.tau_frac > 0.0 && self.tau_frac <= 1.0) {
            return Err(Error::config(
                "tau_frac",
                self.tau_frac,
                "a value in (0, 1]",
            ));
        }
        if self.k == 0 || self.k > crate::consensus::MAX_NEIGHBOURS {
            return Err(Error::config(
                "k",
                self.k,
                format!("1 <= k <= {}", crate::consensus::MAX_NEIGHBOURS),
            ));
        }
        if !(0.0..=1.0).contains(&self.rho) {
            return Err(Error::config("rho", self.rho, "a value in [0, 1]"));
        }
        if let Some(t) = self.tau_r {
            if !t.is_finite() {
                return Err(Error::config("tau_r", t, "a finite value"));
            }
        }
        Ok(())
    }
}

/// The paper's consistency rule (§4.3), exactly:
///
/// 1. memory empty → **Keep** (no reference);
/// 2. retrieve the top-k; ŝ = max similarity; ŝ < τ_sim → **Keep** (novel context);
/// 3. neighbours N = retrieved with similarity ≥ τ_sim; for each, the mean action gap
///    g = ‖mean_t a_cand − mean_t a_nbr‖₂ and reward gap |mean_t r_cand − mean_t r_nbr|;
///    f = fraction of N with g > τ_a; f ≥ τ_frac → **Discard**;
/// 4. reference = the most similar neighbour (length L*); align by proportional time index:
///    ref_t = a_ref\[round(t·(L*−1)/(L−1))\] for L > 1 (round half up), ref_0 = a_ref\[0\] for L = 1;
///    outlier steps O = {t : ‖a_t − ref_t‖₂ > τ_a};
/// 5. O empty → **Keep** (consistent); |O| ≤ max(1, ⌊ρ·L⌋) → **Correct** (those steps' actions become
///    ref_t); otherwise → **Requery** with the proposed chunk ref_t for every t;
/// 6. optional reward exemption τ_r: where step 3 or 5 finds a conflict and the candidate's mean reward
///    exceeds the reference's by more than τ_r, the conflict is justified → **Keep**.
///
/// ```
/// use consistency_core::*;
/// let seg = |a: f32| Segment::from_rows(&vec![vec![0.0]; 4], &vec![vec![a]; 4], &[0.0; 4], Origin::default());
/// let mut memory = CosineMemory::new(2)?;
/// memory.insert(seg(0.0)?, &[1.0, 0.0])?;
/// let rule = ConsistencyRule::new(ConsistencyConfig { tau_sim: 0.9, tau_a: 0.3, tau_frac: 0.5, k: 5, rho: 0.25, tau_r: None })?;
/// // Same context, actions 1.0 apart: every neighbour conflicts → discard.
/// assert_eq!(rule.decide(&seg(1.0)?, &[1.0, 0.01], &memory)?.kind(), DecisionKind::Discard);
/// // Same context, same actions → keep.
/// assert_eq!(rule.decide(&seg(0.0)?, &[1.0, 0.01], &memory)?.kind(), DecisionKind::Keep);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ConsistencyRule {
    config: ConsistencyConfig,
}

/// ‖a − b‖₂ accumulated in f64.
pub(crate) fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        .sqrt() as f32
}

/// Index of the reference step aligned with candidate step `t` (candidate length `l`, reference `l_ref`).
pub(crate) fn aligned_index(t: usize, l: usize, l_ref: usize) -> usize {
    if l <= 1 || l_ref <= 1 {
        return 0;
    }
    // round(t·(L*−1)/(L−1)), half up, in exact integer arithmetic.
    let (num, den) = (t as u128 * (l_ref as u128 - 1), l as u128 - 1);
    ((2 * num + den) / (2 * den)) as usize
}

impl ConsistencyRule {
    /// A rule with a validated config.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`ConsistencyConfig::validate`].
    pub fn new(config: ConsistencyConfig) -> Result<Self> {
        config.validate()?;
        Ok(ConsistencyRule { config })
    }

    /// The rule's thresholds.
    pub fn config(&self) -> &ConsistencyConfig {
        &self.config
    }

    fn justified(&self, candidate: &Segment, reference: &Segment) -> bool {
        self.config
            .tau_r
            .is_some_and(|tau_r| candidate.mean_reward() - reference.mean_reward() > tau_r)
    }
}

impl AdmissionRule for ConsistencyRule {
    fn describe(&self) -> Option<String> {
        Some(crate::RuleConfig::Paper(self.config).describe())
    }

    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        let c = &self.config;
        // (a) empty memory.
        let (retrieved, mut evidence) = match retrieve(memory, embedding, c.k)? {
            Ok(hits) => hits,
            Err(keep) => return Ok(keep),
        };
        // (b) novel context.
        if evidence.max_similarity.unwrap_or(-1.0) < c.tau_sim {
            return Ok(Decision::Keep {
                reason: KeepReason::NovelContext,
                evidence,
            });
        }
        // (c) conflict fraction over the similar neighbours.
        let cand_mean_a = candidate.mean_action();
        let cand_mean_r = candidate.mean_reward();
        let mut reference: Option<&Segment> = None;
        for &(id, similarity) in retrieved.iter().take_while(|(_, s)| *s >= c.tau_sim) {
            let Some(nbr) = memory.get(id) else { continue };
            if nbr.action_dim() != candidate.action_dim() {
                return Err(Error::IncompatibleSegment {
                    what: "action",
                    expected: nbr.action_dim(),
                    got: candidate.action_dim(),
                });
            }
            let action_gap = l2(&cand_mean_a, &nbr.mean_action());
            let reward_gap = (cand_mean_r - nbr.mean_reward()).abs();
            reference.get_or_insert(nbr);
            evidence.neighbours.push(Neighbour {
                id,
                similarity,
                action_gap,
                reward_gap,
                conflicting: action_gap > c.tau_a,
            });
        }
        let Some(reference) = reference else {
            // Retrieved ids are always stored; this only guards a misbehaving custom memory.
            return Ok(Decision::Keep {
                reason: KeepReason::NovelContext,
                evidence,
            });
        };
        evidence.reference = evidence.neighbours.first().map(|n| n.id);
        let conflicts = evidence.neighbours.iter().filter(|n| n.conflicting).count();
        evidence.conflict_fraction = conflicts as f32 / evidence.neighbours.len() as f32;
        if evidence.conflict_fraction >= c.tau_frac {
            if self.justified(candidate, reference) {
                return Ok(Decision::Keep {
                    reason: KeepReason::RewardJustified,
                    evidence,
                });
            }
            return Ok(Decision::Discard {
                reason: DiscardReason::Conflict,
                evidence,
            });
        }
        // (d) time-aligned comparison with the reference.
        let (l, l_ref, a_dim) = (candidate.len(), reference.len(), candidate.action_dim());
        let mut proposal = Vec::with_capacity(l * a_dim);
        let mut outliers = Vec::new();
        for t in 0..l {
            let ref_t = reference.action(aligned_index(t, l, l_ref));
            let gap = l2(candidate.action(t), ref_t);
            if gap > c.tau_a {
                outliers.push(t);
            }
            evidence.step_gaps.push(gap);
            proposal.extend_from_slice(ref_t);
        }
        // (e) keep / correct / requery.
        if outliers.is_empty() {
            return Ok(Decision::Keep {
                reason: KeepReason::Consistent,
                evidence,
            });
        }
        if self.justified(candidate, reference) {
            return Ok(Decision::Keep {
                reason: KeepReason::RewardJustified,
                evidence,
            });
        }
        // ρ is a decimal fraction stored as f32 (0.7 is 0.699999988): round it to 6 decimals
        // before ⌊ρ·L⌋, so ρ 0.7 at L 10 gives 7, not 6.
        let rho = (f64::from(c.rho) * 1e6).round() / 1e6;
        let budget = ((rho * l as f64).floor() as usize).max(1);
        if outliers.len() <= budget {
            let replacement = outliers
                .iter()
                .flat_map(|&t| proposal[t * a_dim..(t + 1) * a_dim].iter().copied())
                .collect();
            Ok(Decision::Correct {
                evidence,
                steps: outliers,
                replacement,
            })
        } else {
            Ok(Decision::Requery {
                evidence,
                outliers,
                proposal,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::aligned_index;

    #[test]
    fn alignment_rounds_half_up_and_spans_the_reference() {
        // L = 3, L* = 2: t·1/2 → 0, 0.5 → 1 (half up), 1.
        assert_eq!(
            (0..3).map(|t| aligned_index(t, 3, 2)).collect::<Vec<_>>(),
            vec![0, 1, 1]
        );
        // Endpoints always map to endpoints.
        for (l, lr) in [(5, 9), (9, 5), (2, 2), (7, 1)] {
            assert_eq!(aligned_index(0, l, lr), 0);
            assert_eq!(aligned_index(l - 1, l, lr), lr - 1);
        }
        assert_eq!(aligned_index(0, 1, 8), 0);
    }
}
