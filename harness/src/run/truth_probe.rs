//! Truth-based probes of what a filter's decisions could buy (issue 30 item 3; not methods): each
//! replaces or removes admitted online labels using the ground truth a real system never has, so
//! that a learning run measures the success of a *decision* made perfectly
//! (docs/notebook/2026-12-25-auto-mode.md). Set with [`Settings::probe_truth`](super::Settings).
//! The label metrics of the run describe the labels admitted after the probe; the filter's memory
//! is not changed.

use super::filter_hook::Admitted;
use super::rollout::Rollout;
use serde::{Deserialize, Serialize};

/// Which truth-based probe replaces the admitted labels of every online episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum TruthProbe {
    /// No probe (the default).
    #[default]
    Off,
    /// Drop exactly the labels the noise corrupted (the ceiling of a perfect *discard*: no wrong
    /// label admitted, every corrupted step's data lost).
    DropCorrupted,
    /// Replace every admitted label's last action dimension (Panda's gripper) by its clean value,
    /// the others left as admitted: how much of the oracle's gain that one dimension carries.
    CleanLastDim,
    /// Replace every admitted label's dimensions but the last by their clean values (Panda's hand).
    CleanButLastDim,
    /// Replace every admitted label whose step the consensus supported by that consensus (the
    /// ceiling of "correct every label to the consensus"; a consensus filter only).
    Consensus,
}

impl TruthProbe {
    pub(crate) fn is_off(&self) -> bool {
        *self == TruthProbe::Off
    }

    /// Applies the probe to `admitted`, the labels admitted from `r` (`a_dim` values each).
    pub(crate) fn apply(self, r: &Rollout, a_dim: usize, admitted: &mut Admitted) {
        let raw_of = |t: usize| r.actions.get(t * a_dim..(t + 1) * a_dim);
        match self {
            TruthProbe::Off => {}
            TruthProbe::DropCorrupted => admitted
                .steps
                .retain(|s| !r.corrupted.get(s.index).copied().unwrap_or(false)),
            TruthProbe::CleanLastDim | TruthProbe::CleanButLastDim => {
                let last = a_dim.saturating_sub(1);
                for s in &mut admitted.steps {
                    let Some(clean) = r.clean.get(s.index * a_dim..(s.index + 1) * a_dim) else {
                        continue;
                    };
                    for (d, (a, c)) in s.action.iter_mut().zip(clean).enumerate() {
                        if (d == last) == (self == TruthProbe::CleanLastDim) {
                            *a = *c;
                        }
                    }
                    s.changed = raw_of(s.index) != Some(&s.action[..]);
                }
            }
            TruthProbe::Consensus => {
                for s in &mut admitted.steps {
                    if let Some(Some(c)) = admitted.consensus.get(s.index) {
                        s.action.clone_from(c);
                        s.changed = raw_of(s.index) != Some(&s.action[..]);
                    }
                }
            }
        }
    }
}
