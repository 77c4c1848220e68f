//! Applying a decision to its segment, including the caller's requery policy.

use crate::decision::Decision;
use crate::error::{Error, Result};
use crate::segment::Segment;

/// How a [`Decision::Requery`] is resolved. This is the caller's policy, not the rule's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum RequeryPolicy {
    /// Substitute the rule's proposed chunk (the paper's automatic requery).
    #[default]
    Substitute,
    /// Ask the expert again through a [`RequeryOracle`]; an oracle that declines drops the segment.
    AskExpert,
    /// Drop the segment (the paper's "no requery" ablation).
    Drop,
}

impl RequeryPolicy {
    /// The configuration names of the policies, in declaration order: `proposal` (substitute the
    /// rule's proposal), `expert` (ask again), `drop`.
    pub const NAMES: [&'static str; 3] = ["proposal", "expert", "drop"];

    /// The configuration name (`proposal`, `expert` or `drop`), as the harness, the service and
    /// the Python binding write it.
    pub fn name(self) -> &'static str {
        match self {
            RequeryPolicy::Substitute => "proposal",
            RequeryPolicy::AskExpert => "expert",
            RequeryPolicy::Drop => "drop",
        }
    }

    /// The policy of a configuration name ([`RequeryPolicy::NAMES`]).
    pub fn from_name(name: &str) -> Option<Self> {
        [
            RequeryPolicy::Substitute,
            RequeryPolicy::AskExpert,
            RequeryPolicy::Drop,
        ]
        .into_iter()
        .find(|p| p.name() == name)
    }
}

/// Asks the expert to label a segment's states again (for [`RequeryPolicy::AskExpert`]).
pub trait RequeryOracle {
    /// Fresh actions for every step of `segment`, flat (L × A), or `None` to drop it. `proposal` is the
    /// rule's proposed chunk (L × A), offered as a hint.
    fn requery(&mut self, segment: &Segment, proposal: &[f32]) -> Option<Vec<f32>>;

    /// Whether this oracle can answer at all ([`NoOracle`] cannot). The filter uses it for its
    /// diagnostics: an oracle passed under a policy that never asks it, or none under
    /// [`RequeryPolicy::AskExpert`] ([`Diagnostic`](crate::Diagnostic)). Defaults to true.
    fn is_available(&self) -> bool {
        true
    }
}

impl<F: FnMut(&Segment, &[f32]) -> Option<Vec<f32>>> RequeryOracle for F {
    fn requery(&mut self, segment: &Segment, proposal: &[f32]) -> Option<Vec<f32>> {
        self(segment, proposal)
    }
}

/// An oracle that always declines (requeried segments are dropped under `AskExpert`).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoOracle;

impl RequeryOracle for NoOracle {
    fn requery(&mut self, _segment: &Segment, _proposal: &[f32]) -> Option<Vec<f32>> {
        None
    }
    fn is_available(&self) -> bool {
        false
    }
}

/// What became of a filtered block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
#[non_exhaustive]
pub enum Outcome {
    /// Admitted unchanged (a Keep decision).
    Kept,
    /// Admitted with some steps replaced (a Correct decision).
    Corrected,
    /// Requery: the proposal was substituted.
    RequerySubstituted,
    /// Requery: the expert labelled the block again.
    RequeryAnswered,
    /// Requery: dropped (policy `Drop`, or the oracle declined).
    RequeryDropped,
    /// Dropped (a Discard decision).
    Discarded,
    /// Shorter than the segment length: admitted unfiltered.
    PassedThrough,
}

impl Outcome {
    /// Whether the block reaches the human buffer.
    pub fn admitted(self) -> bool {
        !matches!(self, Outcome::RequeryDropped | Outcome::Discarded)
    }
}

/// A decision applied to its segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// What became of the segment.
    pub outcome: Outcome,
    /// The admitted segment (with its new actions), or `None` when dropped.
    pub segment: Option<Segment>,
    /// Per-step flags: whether the admitted action differs from the candidate's (L; all false when
    /// dropped).
    pub changed: Vec<bool>,
}

/// Applies `decision` to `candidate` under `policy`, calling `oracle` for a requery with
/// [`RequeryPolicy::AskExpert`].
///
/// ```
/// use consistency_core::*;
/// let seg = Segment::from_rows(&[vec![0.0], vec![0.0]], &[vec![1.0], vec![0.0]], &[0.0, 0.0], Origin::default())?;
/// let decision = Decision::Correct { evidence: Evidence::default(), steps: vec![0], replacement: vec![0.0] };
/// let r = resolve(&decision, &seg, RequeryPolicy::Substitute, &mut NoOracle)?;
/// assert_eq!(r.outcome, Outcome::Corrected);
/// assert_eq!(r.segment.unwrap().actions(), &[0.0, 0.0]);
/// assert_eq!(r.changed, vec![true, false]);
/// # Ok::<(), consistency_core::Error>(())
/// ```
///
/// # Errors
/// [`Error::BadRequery`] when the oracle's actions are not L × A values,
/// [`Error::NonFiniteRequery`] when one is NaN or infinite, or a decision whose
/// step indices or replacement do not fit the candidate ([`Error::LengthMismatch`]).
pub fn resolve(
    decision: &Decision,
    candidate: &Segment,
    policy: RequeryPolicy,
    oracle: &mut dyn RequeryOracle,
) -> Result<Resolved> {
    let l = candidate.len();
    let a_dim = candidate.action_dim();
    let dropped = |outcome| {
        Ok(Resolved {
            outcome,
            segment: None,
            changed: vec![false; l],
        })
    };
    let admit = |outcome, actions: Vec<f32>| -> Result<Resolved> {
        let seg = candidate.with_actions(actions)?;
        let changed = (0..l)
            .map(|t| seg.action(t) != candidate.action(t))
            .collect();
        Ok(Resolved {
            outcome,
            segment: Some(seg),
            changed,
        })
    };
    match decision {
        Decision::Keep { .. } => Ok(Resolved {
            outcome: Outcome::Kept,
            segment: Some(candidate.clone()),
            changed: vec![false; l],
        }),
        Decision::Discard { .. } => dropped(Outcome::Discarded),
        Decision::Correct {
            steps, replacement, ..
        } => {
            if replacement.len() != steps.len() * a_dim {
                return Err(Error::LengthMismatch {
                    what: "correction replacement",
                    expected: steps.len() * a_dim,
                    got: replacement.len(),
                });
            }
            let mut actions = candidate.actions().to_vec();
            for (i, &t) in steps.iter().enumerate() {
                let Some(dst) = actions.get_mut(t * a_dim..(t + 1) * a_dim) else {
                    return Err(Error::LengthMismatch {
                        what: "correction step index",
                        expected: l,
                        got: t,
                    });
                };
                dst.copy_from_slice(&replacement[i * a_dim..(i + 1) * a_dim]);
            }
            admit(Outcome::Corrected, actions)
        }
        Decision::Requery { proposal, .. } => match policy {
            RequeryPolicy::Drop => dropped(Outcome::RequeryDropped),
            RequeryPolicy::Substitute => {
                if proposal.len() != l * a_dim {
                    return Err(Error::LengthMismatch {
                        what: "requery proposal",
                        expected: l * a_dim,
                        got: proposal.len(),
                    });
                }
                admit(Outcome::RequerySubstituted, proposal.clone())
            }
            RequeryPolicy::AskExpert => match oracle.requery(candidate, proposal) {
                None => dropped(Outcome::RequeryDropped),
                Some(actions) => {
                    if actions.len() != l * a_dim {
                        return Err(Error::BadRequery {
                            expected: l * a_dim,
                            got: actions.len(),
                        });
                    }
                    if let Some(i) = actions.iter().position(|v| !v.is_finite()) {
                        return Err(Error::NonFiniteRequery {
                            step: i / a_dim,
                            dim: i % a_dim,
                            value: actions[i].to_string(),
                        });
                    }
                    admit(Outcome::RequeryAnswered, actions)
                }
            },
        },
    }
}
