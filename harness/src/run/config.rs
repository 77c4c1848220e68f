//! What one run is: [`RunConfig`] (the experimental factors plus optional setting overrides) and its
//! one resolve-and-validate step, [`RunConfig::resolve`], which gives the [`ResolvedRun`] the
//! [`Trainer`](super::Trainer) takes.

use super::settings::{SettingOverrides, Settings};
use super::RunError;
use crate::env::EnvKind;
use crate::noise::{Noise, NoiseLevel};
use consistency_core::RequeryPolicy;
use serde::{Deserialize, Serialize};

crate::named_enum! {
    /// The compared methods (paper §5.3). A new method is one line here, one arm in
    /// [`Method::filter`] (and [`Method::is_online`] if it is offline).
    pub enum Method("method") {
        /// Behavioural cloning on the bootstrap demonstrations only.
        Bc = "bc",
        /// ThriftyDAgger: novelty/risk switching, every expert label admitted.
        Thrifty = "thrifty",
        /// Consistency-IL with `SimilarityGate` (similarity only, no conflict handling).
        SimilarityOnly = "similarity-only",
        /// Consistency-IL with `ConsistencyRule`, requeried blocks dropped.
        NoRequery = "no-requery",
        /// Consistency-IL with `ConsistencyRule`, requery resolved by the config's requery mode.
        Full = "full",
        /// The ceiling: ThriftyDAgger whose human buffer receives the clean expert action for
        /// every expert step (ground truth no filter sees), the upper bound of any label filter.
        Oracle = "oracle",
        /// ThriftyDAgger with a Huber loss on the online labels (threshold `huber_delta`).
        Huber = "huber",
        /// ThriftyDAgger leaving out, at each update, the fraction `small_loss_fraction` of online
        /// labels with the highest loss.
        SmallLoss = "small-loss",
        /// ThriftyDAgger weighting each online label, at each update, by the share of ensemble
        /// members within `ensemble_weight_radius` of it.
        EnsembleWeight = "ensemble-weight",
        /// ThriftyDAgger relabelling each online label from its observed transition with an
        /// inverse-dynamics model of the robot's own steps (threshold `idm_relabel_tau`).
        IdmRelabel = "idm-relabel",
    }
}

impl Method {
    /// Whether the method collects online feedback (everything but BC).
    pub fn is_online(self) -> bool {
        !matches!(self, Method::Bc)
    }

    /// The filter between the expert's labels and the human buffer (`None`: every label admitted).
    pub fn filter(self) -> Option<FilterKind> {
        match self {
            Method::Bc
            | Method::Thrifty
            | Method::Oracle
            | Method::Huber
            | Method::SmallLoss
            | Method::EnsembleWeight
            | Method::IdmRelabel => None,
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
    /// `ConsistencyRule`; with `requery`, requeried segments follow the config's requery policy,
    /// otherwise they are dropped.
    Consistency {
        /// Whether a Requery decision follows [`RunConfig::requery`] (true) or is dropped (false).
        requery: bool,
    },
}

crate::named_enum! {
    /// Which rule family the consistency methods (`similarity-only`, `no-requery`, `full`) use.
    #[derive(Default)]
    pub enum RuleFamily("rule family") {
        /// The paper's rule, literally: LSTM + SupCon encoder, `SimilarityGate` /
        /// `ConsistencyRule`.
        Paper = "paper",
        /// The project's rule: environment context features, `ContextEncoder`, `SimilarityGate`
        /// on it / `ConsensusRule`.
        #[default]
        Consensus = "consensus",
        /// The project's rule with its configuration chosen per run from the data
        /// (`harness::run::auto`, [`consistency_core::auto`]).
        Auto = "auto",
    }
}

crate::named_enum! {
    /// Whether online feedback noise changes what the robot does.
    #[derive(Default)]
    pub enum NoiseSemantics("noise semantics") {
        /// The noisy label is what the robot executes (a noisy person drives).
        #[default]
        Executed = "executed",
        /// The clean expert action is executed; only the recorded label (what reaches the buffers
        /// and the filter) is noisy.
        Recorded = "recorded",
    }
}

crate::named_enum! {
    /// Budget profile: `paper` is the documented default budget; `quick` shrinks budgets and
    /// episode counts for smoke runs and CI.
    #[derive(Default)]
    pub enum Profile("profile") {
        /// Small budgets for smoke runs.
        Quick = "quick",
        /// The documented default budget.
        #[default]
        Paper = "paper",
    }
}

/// The names of the core's [`RequeryPolicy`] in configs and on the command line: `proposal`
/// (substitute the memory's proposed chunk, the paper's automatic requery), `expert` (ask the noisy
/// expert again; those steps count as expert steps) and `drop`.
pub mod requery {
    use crate::names::UnknownName;
    use consistency_core::RequeryPolicy;
    use serde::{Deserialize, Deserializer, Serializer};

    /// The config name of `policy`.
    pub fn name(policy: RequeryPolicy) -> &'static str {
        policy.name()
    }

    /// The policy named `s`.
    pub fn parse(s: &str) -> Result<RequeryPolicy, UnknownName> {
        RequeryPolicy::from_name(s).ok_or_else(|| UnknownName {
            kind: "requery mode",
            given: s.to_string(),
            expected: &RequeryPolicy::NAMES,
        })
    }

    pub(crate) fn serialize<S: Serializer>(p: &RequeryPolicy, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(name(*p))
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<RequeryPolicy, D::Error> {
        let s = String::deserialize(d)?;
        parse(&s).map_err(serde::de::Error::custom)
    }
}

fn default_requery() -> RequeryPolicy {
    RequeryPolicy::Substitute
}

/// The most bootstrap demonstrations a run accepts (every demo's steps are held in memory).
pub const MAX_DEMOS: usize = 100_000;

/// The complete configuration of one run. Serialised in full into the result; its
/// [`config_hash`](crate::experiment::config_hash) names the result file.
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
    pub demo_noise: Noise,
    /// Noise on online expert feedback.
    pub feedback_noise: Noise,
    /// How `full` resolves a Requery decision: `proposal` (default), `expert` or `drop`.
    #[serde(with = "requery", default = "default_requery")]
    pub requery: RequeryPolicy,
    /// Rule family of the consistency methods (default `consensus`).
    #[serde(default)]
    pub rule: RuleFamily,
    /// Whether feedback noise is executed (default) or only recorded.
    #[serde(default)]
    pub noise_semantics: NoiseSemantics,
    /// Budget profile.
    pub profile: Profile,
    /// Seed fixing every random choice of the run.
    pub seed: u64,
    /// Overrides of the profile's [`Settings`], nested as in the result's `settings` (omitted from
    /// the JSON, and so from the config hash, when empty).
    #[serde(default, skip_serializing_if = "SettingOverrides::is_empty")]
    pub settings: SettingOverrides,
}

impl RunConfig {
    /// A config with the documented defaults: 10 demos, medium noise (σ = 0.3, p = 1) on demos and
    /// feedback, requery by proposal, profile `paper`, seed 0, no setting overrides.
    pub fn new(env: EnvKind, method: Method) -> Self {
        RunConfig {
            env,
            method,
            demos: 10,
            demo_noise: NoiseLevel::Medium.spec().into(),
            feedback_noise: NoiseLevel::Medium.spec().into(),
            requery: RequeryPolicy::Substitute,
            rule: RuleFamily::Consensus,
            noise_semantics: NoiseSemantics::Executed,
            profile: Profile::Paper,
            seed: 0,
            settings: SettingOverrides::default(),
        }
    }

    /// The one resolve-and-validate step of a run: checks the noise processes (ranges, and gripper
    /// timing only where there is a gripper) and the demo count (online
    /// methods also need demos to train the first policy and to set the first thresholds), applies
    /// the setting overrides to the defaults of the environment and profile
    /// ([`Settings::resolve`]) and checks the result.
    pub fn resolve(&self) -> Result<ResolvedRun, RunError> {
        for (which, noise) in [
            ("demo", &self.demo_noise),
            ("feedback", &self.feedback_noise),
        ] {
            noise
                .validate_for(self.env)
                .map_err(|source| RunError::Noise { which, source })?;
        }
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
        if self.demos > MAX_DEMOS {
            return Err(RunError::Config(format!(
                "demos = {} is more bootstrap demonstrations than a run holds in memory (at most {MAX_DEMOS})",
                self.demos
            )));
        }
        let settings = Settings::resolve(self.env, self.profile, &self.settings)?;
        Ok(ResolvedRun {
            config: self.clone(),
            settings,
        })
    }
}

/// A checked run: its config and resolved settings. The only way into the
/// [`Trainer`](super::Trainer); made by [`RunConfig::resolve`].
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
