//! Label noise injected into expert actions: with probability `p` each label gets N(0, σ²) added to
//! every action dimension, then is clipped to the action bounds.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The paper's named noise levels (magnitude σ with p = 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseLevel {
    /// σ = 0.0.
    None,
    /// σ = 0.1.
    Low,
    /// σ = 0.3.
    Medium,
    /// σ = 0.5.
    High,
}

impl NoiseLevel {
    /// Every level, from clean to noisiest.
    pub const ALL: [NoiseLevel; 4] = [
        NoiseLevel::None,
        NoiseLevel::Low,
        NoiseLevel::Medium,
        NoiseLevel::High,
    ];

    /// The level's magnitude σ.
    pub fn sigma(self) -> f32 {
        match self {
            NoiseLevel::None => 0.0,
            NoiseLevel::Low => 0.1,
            NoiseLevel::Medium => 0.3,
            NoiseLevel::High => 0.5,
        }
    }

    /// The command-line / config name.
    pub fn name(self) -> &'static str {
        match self {
            NoiseLevel::None => "none",
            NoiseLevel::Low => "low",
            NoiseLevel::Medium => "medium",
            NoiseLevel::High => "high",
        }
    }
}

impl fmt::Display for NoiseLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown noise-level name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown noise level {0:?} (expected none, low, medium or high)")]
pub struct UnknownNoiseLevel(pub String);

impl FromStr for NoiseLevel {
    type Err = UnknownNoiseLevel;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        NoiseLevel::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| UnknownNoiseLevel(s.to_string()))
    }
}

/// A resolved noise process: probability `p` of corrupting a label, magnitude `sigma`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation of the Gaussian added to each action dimension (≥ 0).
    pub sigma: f32,
    /// Probability that a given label is corrupted, in [0, 1].
    pub p: f32,
}

impl NoiseSpec {
    /// No noise.
    pub const CLEAN: NoiseSpec = NoiseSpec { sigma: 0.0, p: 0.0 };

    /// The named level: σ of the level with p = 1.
    pub fn level(level: NoiseLevel) -> Self {
        NoiseSpec {
            sigma: level.sigma(),
            p: 1.0,
        }
    }
}
