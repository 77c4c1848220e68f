use super::settings::Settings;
use super::RunError;
use crate::env::EnvKind;
use crate::noise::{NoiseLevel, NoiseSpec};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The compared methods (paper §5.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Behavioural cloning on the bootstrap demonstrations only.
    Bc,
    /// ThriftyDAgger: novelty/risk switching, every expert label admitted.
    Thrifty,
    /// Consistency-IL with `SimilarityGate` (similarity only, no conflict handling).
    SimilarityOnly,
    /// Consistency-IL with `ConsistencyRule`, requeried blocks dropped.
    NoRequery,
    /// Consistency-IL with `ConsistencyRule`, requery substitutes the memory proposal.
    Full,
    /// The ceiling: ThriftyDAgger whose human buffer receives the clean expert action for every
    /// expert step (ground truth no filter sees), the upper bound of any label filter.
    Oracle,
}

impl Method {
    /// Every method, in the paper's table order.
    pub const ALL: [Method; 6] = [
        Method::Bc,
        Method::Thrifty,
        Method::SimilarityOnly,
        Method::NoRequery,
        Method::Full,
        Method::Oracle,
    ];

    /// The command-line / config name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Bc => "bc",
            Method::Thrifty => "thrifty",
            Method::SimilarityOnly => "similarity-only",
            Method::NoRequery => "no-requery",
            Method::Full => "full",
            Method::Oracle => "oracle",
        }
    }

    /// Whether the method collects online feedback (everything but BC).
    pub fn is_online(self) -> bool {
        !matches!(self, Method::Bc)
    }

    /// The filter between the expert's labels and the human buffer (`None`: every label admitted).
    pub fn filter(self) -> Option<FilterKind> {
        match self {
            Method::Bc | Method::Thrifty | Method::Oracle => None,
            Method::SimilarityOnly => Some(FilterKind::Similarity),
            Method::NoRequery => Some(FilterKind::Consistency { requery: false }),
            Method::Full => Some(FilterKind::Consistency { requery: true }),
        }
    }
}

/// Which admission rule a filtering method puts in front of the human buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FilterKind {
    /// `SimilarityGate(τ_sim)`.
    Similarity,
    /// `ConsistencyRule`; with `requery`, requeried segments follow the config's requery mode,
    /// otherwise they are dropped.
    Consistency {
        /// Whether a Requery decision is resolved (true) or dropped (false).
        requery: bool,
    },
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown method name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method {0:?} (expected bc, thrifty, similarity-only, no-requery, full or oracle)")]
pub struct UnknownMethod(pub String);

impl FromStr for Method {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownMethod(s.to_string()))
    }
}

/// Budget profile: `paper` is the documented default budget; `quick` shrinks budgets and episode
/// counts for smoke runs and CI.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// Small budgets for smoke runs.
    Quick,
    /// The documented default budget.
    #[default]
    Paper,
}

impl Profile {
    /// The command-line / config name.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Quick => "quick",
            Profile::Paper => "paper",
        }
    }
}

impl FromStr for Profile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "quick" => Ok(Profile::Quick),
            "paper" => Ok(Profile::Paper),
            other => Err(format!(
                "unknown profile {other:?} (expected quick or paper)"
            )),
        }
    }
}

/// How a `Requery` decision is resolved in the `full` method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RequeryMode {
    /// Substitute the memory's proposed chunk (the paper's automatic requery).
    #[default]
    Proposal,
    /// Ask the (noisy) expert again; those steps count as expert steps.
    Expert,
}

impl RequeryMode {
    /// The core's requery policy for this mode.
    pub fn policy(self) -> consistency_core::RequeryPolicy {
        match self {
            RequeryMode::Proposal => consistency_core::RequeryPolicy::Substitute,
            RequeryMode::Expert => consistency_core::RequeryPolicy::AskExpert,
        }
    }
}

/// Which rule family the consistency methods (`similarity-only`, `no-requery`, `full`) use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RuleFamily {
    /// The paper's rule, literally: LSTM + SupCon encoder, `SimilarityGate` / `ConsistencyRule`.
    Paper,
    /// The project's rule: context features, `ContextEncoder`, `SimilarityGate` on it /
    /// `ConsensusRule`.
    #[default]
    Consensus,
}

impl RuleFamily {
    /// The command-line / config name.
    pub fn name(self) -> &'static str {
        match self {
            RuleFamily::Paper => "paper",
            RuleFamily::Consensus => "consensus",
        }
    }
}

impl FromStr for RuleFamily {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(RuleFamily::Paper),
            "consensus" => Ok(RuleFamily::Consensus),
            other => Err(format!(
                "unknown rule family {other:?} (expected paper or consensus)"
            )),
        }
    }
}

/// Whether online feedback noise changes what the robot does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseSemantics {
    /// The noisy label is what the robot executes (a noisy person drives).
    #[default]
    Executed,
    /// The clean expert action is executed; only the recorded label (what reaches the buffers and
    /// the filter) is noisy.
    Recorded,
}

impl NoiseSemantics {
    /// The command-line / config name.
    pub fn name(self) -> &'static str {
        match self {
            NoiseSemantics::Executed => "executed",
            NoiseSemantics::Recorded => "recorded",
        }
    }
}

impl FromStr for NoiseSemantics {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "executed" => Ok(NoiseSemantics::Executed),
            "recorded" => Ok(NoiseSemantics::Recorded),
            other => Err(format!(
                "unknown noise semantics {other:?} (expected executed or recorded)"
            )),
        }
    }
}

/// The complete, resolved configuration of one run. Serialised in full into the result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Environment.
    pub env: EnvKind,
    /// Method.
    pub method: Method,
    /// Number of bootstrap demonstrations (episodes).
    pub demos: usize,
    /// Noise on bootstrap demonstration labels.
    pub demo_noise: NoiseSpec,
    /// Noise on online expert feedback.
    pub feedback_noise: NoiseSpec,
    /// Requery resolution (used by `full`).
    pub requery: RequeryMode,
    /// Rule family of the consistency methods.
    #[serde(default)]
    pub rule: RuleFamily,
    /// Whether feedback noise is executed or only recorded.
    #[serde(default)]
    pub noise_semantics: NoiseSemantics,
    /// Budget profile.
    pub profile: Profile,
    /// Seed fixing every random choice of the run.
    pub seed: u64,
}

impl RunConfig {
    /// A config with the documented defaults: 10 demos, medium noise (σ = 0.3, p = 1) on demos and
    /// feedback, requery by proposal, profile `paper`, seed 0.
    pub fn new(env: EnvKind, method: Method) -> Self {
        RunConfig {
            env,
            method,
            demos: 10,
            demo_noise: NoiseSpec::level(NoiseLevel::Medium),
            feedback_noise: NoiseSpec::level(NoiseLevel::Medium),
            requery: RequeryMode::Proposal,
            rule: RuleFamily::Consensus,
            noise_semantics: NoiseSemantics::Executed,
            profile: Profile::Paper,
            seed: 0,
        }
    }

    /// Checks the config: valid noise specs, at least one demo (online methods also need the demos to
    /// train the first policy and to set the first thresholds), valid resolved settings.
    pub fn validate(&self) -> Result<(), RunError> {
        self.demo_noise
            .validate()
            .map_err(|source| RunError::Noise {
                which: "demo",
                source,
            })?;
        self.feedback_noise
            .validate()
            .map_err(|source| RunError::Noise {
                which: "feedback",
                source,
            })?;
        if self.demos == 0 {
            return Err(RunError::Config(if self.method.is_online() {
                format!(
                    "method {} is online and needs at least one bootstrap demo (demos = 0)",
                    self.method
                )
            } else {
                "bc needs at least one bootstrap demo (demos = 0)".to_string()
            }));
        }
        self.settings().validate()
    }

    /// The default settings of this config's environment and profile.
    pub fn settings(&self) -> Settings {
        Settings::defaults(self.env, self.profile)
    }

    /// Checks the config and resolves its settings (the defaults of its environment and profile).
    pub fn resolve(&self) -> Result<ResolvedRun, RunError> {
        self.resolve_with(&super::Overrides::default())
    }

    /// As [`RunConfig::resolve`], with some settings overridden.
    pub fn resolve_with(&self, overrides: &super::Overrides) -> Result<ResolvedRun, RunError> {
        self.validate()?;
        let settings = self.settings().with_overrides(overrides);
        settings.validate()?;
        Ok(ResolvedRun {
            config: self.clone(),
            settings,
        })
    }
}

/// A checked run: its config and resolved settings. The only way into the
/// [`Trainer`](super::Trainer).
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedRun {
    config: RunConfig,
    settings: Settings,
}

impl ResolvedRun {
    /// The run's config.
    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// The run's resolved settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
}
