//! One vocabulary for every rule the crate provides: [`RuleConfig`] names a rule with its
//! thresholds, [`AnyRule`] is the built rule. The harness, the filter service and the Python
//! binding all build their rules through it.

use crate::consensus::{ConsensusConfig, ConsensusRule};
use crate::decision::Decision;
use crate::error::Result;
use crate::memory::SegmentMemory;
use crate::rule::{AdmissionRule, AdmitAll, ConsistencyConfig, ConsistencyRule, SimilarityGate};
use crate::segment::Segment;

/// A rule and its thresholds. The default is the consensus rule at its measured-safe default.
///
/// With the `serde` feature it reads and writes as `{"rule": "consensus", ...thresholds}`
/// (`admit-all`, `similarity` with `tau_sim`, `paper` with the paper rule's thresholds,
/// `consensus` with [`ConsensusConfig`]'s tree).
///
/// ```
/// use consistency_core::{AdmissionRule, RuleConfig};
/// let rule = RuleConfig::default().build()?;
/// assert_eq!(rule.name(), "consensus");
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "rule", rename_all = "kebab-case", deny_unknown_fields)
)]
#[non_exhaustive]
pub enum RuleConfig {
    /// [`AdmitAll`]: no filtering (ThriftyDAgger).
    AdmitAll,
    /// [`SimilarityGate`]: the similarity-only ablation.
    Similarity {
        /// τ_sim ∈ [−1, 1].
        tau_sim: f32,
    },
    /// [`ConsistencyRule`]: the paper's rule as written.
    Paper(ConsistencyConfig),
    /// [`ConsensusRule`]: the project's rule (the default).
    Consensus(ConsensusConfig),
}

impl Default for RuleConfig {
    fn default() -> Self {
        RuleConfig::Consensus(ConsensusConfig::default())
    }
}

impl RuleConfig {
    /// A canonical one-line description of the rule and every threshold it reads (the consensus
    /// rule's in its flat layout, only those of the active test), e.g. `consensus mode=noise-aware
    /// k_segments=32 ...`. Snapshots record it ([`SnapshotSettings`](crate::memory::SnapshotSettings))
    /// so that a memory is not loaded into a filter with another rule without a word.
    ///
    /// ```
    /// use consistency_core::RuleConfig;
    /// assert_eq!(RuleConfig::AdmitAll.describe(), "admit-all");
    /// assert!(RuleConfig::default().describe().starts_with("consensus mode=noise-aware k_segments=32"));
    /// ```
    pub fn describe(&self) -> String {
        let opt = |v: Option<f32>| v.map_or("none".to_string(), |x| x.to_string());
        match self {
            RuleConfig::AdmitAll => "admit-all".into(),
            RuleConfig::Similarity { tau_sim } => format!("similarity tau_sim={tau_sim}"),
            RuleConfig::Paper(c) => format!(
                "paper tau_sim={} tau_a={} tau_frac={} k={} rho={} tau_r={}",
                c.tau_sim,
                c.tau_a,
                c.tau_frac,
                c.k,
                c.rho,
                opt(c.tau_r)
            ),
            RuleConfig::Consensus(c) => {
                let f = crate::consensus::FlatConsensus::from(c);
                let all: [(&str, String); 17] = [
                    ("k_segments", f.k_segments.to_string()),
                    ("tau_sim", f.tau_sim.to_string()),
                    ("k_steps", f.k_steps.to_string()),
                    ("radius", f.radius.to_string()),
                    ("min_support", f.min_support.to_string()),
                    ("z", f.z.to_string()),
                    ("tau_floor", f.tau_floor.to_string()),
                    ("tau_a", opt(f.tau_a)),
                    ("chunk_frac", f.chunk_frac.to_string()),
                    ("chunk_support", f.chunk_support.to_string()),
                    ("min_agree", f.min_agree.to_string()),
                    ("ridge", opt(f.ridge)),
                    ("noise_kappa", f.noise_kappa.to_string()),
                    ("noise_min_weight", f.noise_min_weight.to_string()),
                    ("noise_demo_var", f.noise_demo_var.to_string()),
                    ("noise_gate", f.noise_gate.to_string()),
                    (
                        "exempt_dims",
                        format!("{:?}", f.exempt_dims.iter().collect::<Vec<_>>()),
                    ),
                ];
                let mut out = format!("consensus mode={}", c.mode());
                for (k, v) in all.iter().filter(|(k, _)| !f.unused().contains(k)) {
                    out.push_str(&format!(" {k}={v}"));
                }
                out
            }
        }
    }

    /// The rule, with its thresholds validated.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`](crate::Error::InvalidConfig) naming the first threshold out of
    /// range.
    pub fn build(&self) -> Result<AnyRule> {
        Ok(match *self {
            RuleConfig::AdmitAll => AnyRule::AdmitAll(AdmitAll),
            RuleConfig::Similarity { tau_sim } => {
                AnyRule::Similarity(SimilarityGate::new(tau_sim)?)
            }
            RuleConfig::Paper(c) => AnyRule::Paper(ConsistencyRule::new(c)?),
            RuleConfig::Consensus(c) => AnyRule::Consensus(ConsensusRule::new(c)?),
        })
    }

    /// The names [`RuleConfig::from_name`] accepts (besides `consistency`, the filter service's
    /// v0.1 name of `paper`).
    pub const NAMES: [&'static str; 4] = ["consensus", "paper", "similarity", "admit-all"];

    /// The rule called `name` ([`RuleConfig::NAMES`]), with the paper rule's thresholds `paper`
    /// (whose τ_sim is also the similarity gate's) or the consensus rule's `consensus`; the
    /// thresholds of the rules not named are not used.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`](crate::Error::InvalidConfig) for an unknown name.
    pub fn from_name(
        name: &str,
        paper: ConsistencyConfig,
        consensus: ConsensusConfig,
    ) -> Result<Self> {
        Ok(match name {
            "consensus" => RuleConfig::Consensus(consensus),
            "paper" | "consistency" => RuleConfig::Paper(paper),
            "similarity" => RuleConfig::Similarity {
                tau_sim: paper.tau_sim,
            },
            "admit-all" => RuleConfig::AdmitAll,
            other => {
                return Err(crate::Error::config(
                    "rule",
                    other,
                    "one of consensus, paper (or consistency), similarity, admit-all",
                ))
            }
        })
    }

    /// The rule's name: `admit-all`, `similarity`, `paper` or `consensus`.
    pub fn name(&self) -> &'static str {
        match self {
            RuleConfig::AdmitAll => "admit-all",
            RuleConfig::Similarity { .. } => "similarity",
            RuleConfig::Paper(_) => "paper",
            RuleConfig::Consensus(_) => "consensus",
        }
    }
}

/// A built rule of any kind ([`RuleConfig::build`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum AnyRule {
    /// No filtering.
    AdmitAll(AdmitAll),
    /// The similarity-only ablation.
    Similarity(SimilarityGate),
    /// The paper's rule.
    Paper(ConsistencyRule),
    /// The consensus rule.
    Consensus(ConsensusRule),
}

impl Default for AnyRule {
    /// The consensus rule at its default.
    fn default() -> Self {
        AnyRule::Consensus(ConsensusRule::default())
    }
}

impl AnyRule {
    /// The rule's name, as [`RuleConfig::name`].
    pub fn name(&self) -> &'static str {
        self.config().name()
    }

    /// The rule's thresholds.
    pub fn config(&self) -> RuleConfig {
        match self {
            AnyRule::AdmitAll(_) => RuleConfig::AdmitAll,
            AnyRule::Similarity(g) => RuleConfig::Similarity {
                tau_sim: g.tau_sim(),
            },
            AnyRule::Paper(r) => RuleConfig::Paper(*r.config()),
            AnyRule::Consensus(r) => RuleConfig::Consensus(*r.config()),
        }
    }

    /// The consensus rule, when this is one.
    pub fn as_consensus(&self) -> Option<&ConsensusRule> {
        match self {
            AnyRule::Consensus(r) => Some(r),
            _ => None,
        }
    }

    /// The consensus rule, mutably (e.g. to move its noise gate between episodes).
    pub fn as_consensus_mut(&mut self) -> Option<&mut ConsensusRule> {
        match self {
            AnyRule::Consensus(r) => Some(r),
            _ => None,
        }
    }
}

impl AdmissionRule for AnyRule {
    fn describe(&self) -> Option<String> {
        Some(self.config().describe())
    }

    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        match self {
            AnyRule::AdmitAll(r) => r.decide(candidate, embedding, memory),
            AnyRule::Similarity(r) => r.decide(candidate, embedding, memory),
            AnyRule::Paper(r) => r.decide(candidate, embedding, memory),
            AnyRule::Consensus(r) => r.decide(candidate, embedding, memory),
        }
    }
}
