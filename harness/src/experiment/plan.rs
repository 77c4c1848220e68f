//! Experiment configs (TOML) and their expansion into runs.
//!
//! A config names the experiment (which fixes the table and figure layout of the report), the
//! number of seeds per cell and one or more `[[grid]]` blocks. Each block is a Cartesian product of
//! environments × methods × demo counts × demo noise × feedback noise; the seeds `seed_base ..
//! seed_base + seeds` are crossed with every cell. Noise values are a level name (`"none"`: no
//! noise; `"low"`, `"medium"`, `"high"`: σ of the level with p = 1), a magnitude σ (p = 1) or a
//! table `{ sigma = 0.3, p = 0.25 }` ([`NoiseSpec`](crate::noise::NoiseSpec)), or a human-like
//! error model by name (`"lag"`) or table (`{ model = "lag", steps = 5 }`, [`Noise`]). A `[settings]` table (and one per block,
//! `[grid.settings]`) overrides settings by the names of the result's `settings`
//! (`rule.tau_sim = 0.97`); every run records them in its config. A block's `rules` and
//! `noise_semantics` lists cross the filtering methods with rule families and the online methods
//! with feedback-noise semantics; methods they do not apply to run once. Unknown keys are errors.
//!
//! ```
//! use harness::experiment::{ExperimentKind, ExperimentPlan};
//! use harness::run::Profile;
//! let plan = ExperimentPlan::builtin(ExperimentKind::Ablation)?;
//! // BC once, then ThriftyDAgger, the oracle and 3 variants x 2 rule families, each under 2 noise
//! // semantics: 17 arms x 2 environments x 10 seeds.
//! assert_eq!(plan.runs(None, Profile::Quick).len(), 340);
//! assert_eq!(plan.runs(Some(1), Profile::Quick).len(), 34);
//! # Ok::<(), harness::experiment::PlanError>(())
//! ```

use crate::env::EnvKind;
use crate::names::UnknownName;
use crate::noise::Noise;
use crate::run::{
    requery, Method, NoiseSemantics, Profile, RuleFamily, RunConfig, SettingOverrides, Settings,
};
use consistency_core::RequeryPolicy;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

crate::named_enum! {
    /// The four experiments of the paper; each fixes a report layout (tables and figures).
    pub enum ExperimentKind("experiment", PlanError) {
        /// Component ablation at medium noise (Table 2, Figure 1).
        Ablation = "ablation",
        /// Demo noise × feedback noise grid (Table 3, Figure 2).
        NoiseGrid = "noise-grid",
        /// Feedback-noise probability sweep at σ = 0.3 (Table 4, Figure 3).
        Frequency = "frequency",
        /// Bootstrap demonstration count sweep (Table 5, Figure 4).
        DemoCount = "demo-count",
    }
}

impl ExperimentKind {
    /// The embedded default config (the files in `harness/configs/`).
    pub fn default_config(self) -> &'static str {
        match self {
            ExperimentKind::Ablation => include_str!("../../configs/ablation.toml"),
            ExperimentKind::NoiseGrid => include_str!("../../configs/noise-grid.toml"),
            ExperimentKind::Frequency => include_str!("../../configs/frequency.toml"),
            ExperimentKind::DemoCount => include_str!("../../configs/demo-count.toml"),
        }
    }
}

impl From<UnknownName> for PlanError {
    fn from(e: UnknownName) -> Self {
        PlanError::UnknownExperiment(e.given)
    }
}

/// Errors in an experiment config.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The TOML does not parse or has unknown / missing / mistyped keys.
    #[error("invalid experiment config: {0}")]
    Toml(String),
    /// An experiment name that is not one of the four.
    #[error("unknown experiment {0:?} (expected ablation, noise-grid, frequency or demo-count)")]
    UnknownExperiment(String),
    /// `seeds` must be at least 1.
    #[error("seeds must be at least 1")]
    NoSeeds,
    /// The config has no `[[grid]]` block.
    #[error("the config has no [[grid]] block")]
    NoGrid,
    /// A list in a `[[grid]]` block is empty.
    #[error("grid block {block}: {field} is empty")]
    EmptyList {
        /// Index of the block (0-based).
        block: usize,
        /// The empty key.
        field: &'static str,
    },
    /// A demo count of zero.
    #[error("grid block {block}: demos must be at least 1")]
    ZeroDemos {
        /// Index of the block (0-based).
        block: usize,
    },
    /// More seeds per cell than a plan expands.
    #[error("seeds = {0} is more than a plan expands (at most {max} per cell)", max = MAX_SEEDS)]
    TooManySeeds(u64),
    /// A demo count no run can hold in memory.
    #[error("grid block {block}: demos = {demos} is more than a run holds (at most {max})", max = crate::run::MAX_DEMOS)]
    TooManyDemos {
        /// Index of the block (0-based).
        block: usize,
        /// The count.
        demos: usize,
    },
    /// A noise value with σ < 0, p outside [0, 1] or a non-finite number.
    #[error(
        "grid block {block}: invalid noise sigma = {sigma}, p = {p} (need sigma >= 0, 0 <= p <= 1)"
    )]
    BadNoise {
        /// Index of the block (0-based).
        block: usize,
        /// The given σ.
        sigma: f32,
        /// The given p.
        p: f32,
    },
    /// A human-like noise model with a parameter out of range, or one the block's environments
    /// cannot run (gripper timing on the lander).
    #[error("grid block {block}: {source}")]
    BadNoiseModel {
        /// Index of the block (0-based).
        block: usize,
        /// What is wrong.
        source: crate::noise::NoiseError,
    },
    /// A `[settings]` override names no setting, has the wrong type or is out of range.
    #[error("grid block {block}: {message}")]
    Settings {
        /// Index of the block (0-based).
        block: usize,
        /// The problem.
        message: String,
    },
    /// A `[settings]` override is `nan` or `±inf`. (Overrides are held as JSON, which has no
    /// non-finite numbers: such a value would silently read as "unset".)
    #[error("setting {0} is not a finite number (nan and inf cannot be overrides)")]
    NonFiniteSetting(String),
    /// A plan of more runs than [`MAX_PLAN_RUNS`] (counted before any run is listed).
    #[error(
        "the plan has {runs} runs, more than the {max} a plan may have (fewer seeds, or split it into several configs)",
        max = MAX_PLAN_RUNS
    )]
    TooManyRuns {
        /// The planned runs (an upper bound: identical configurations are counted once per
        /// block that lists them).
        runs: u64,
    },
    /// The folder name is empty or contains characters other than `[A-Za-z0-9_-]`.
    #[error("invalid experiment name {0:?}: use letters, digits, '-' and '_'")]
    BadName(String),
}

/// One `[[grid]]` block: a Cartesian product of run settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridBlock {
    /// Environments.
    pub envs: Vec<EnvKind>,
    /// Methods.
    pub methods: Vec<Method>,
    /// Bootstrap demonstration counts (episodes, ≥ 1).
    pub demos: Vec<usize>,
    /// Noise on the bootstrap demonstrations (level names, magnitudes σ or `{ sigma, p }`).
    pub demo_noise: Vec<Noise>,
    /// Noise on online feedback.
    pub feedback_noise: Vec<Noise>,
    /// Requery resolution for `full`: `proposal` (default), `expert` or `drop`.
    #[serde(with = "requery", default = "default_requery")]
    pub requery: RequeryPolicy,
    /// Setting overrides of this block's runs, on top of the config's `[settings]`.
    #[serde(default)]
    pub settings: SettingOverrides,
    /// Rule families of the consistency methods (default `["consensus"]`); methods without a
    /// filter run once whatever this lists.
    #[serde(default = "default_rules")]
    pub rules: Vec<RuleFamily>,
    /// Feedback-noise semantics (default `["executed"]`).
    #[serde(default = "default_semantics")]
    pub noise_semantics: Vec<NoiseSemantics>,
}

fn default_rules() -> Vec<RuleFamily> {
    vec![RuleFamily::Consensus]
}

fn default_semantics() -> Vec<NoiseSemantics> {
    vec![NoiseSemantics::Executed]
}

fn default_requery() -> RequeryPolicy {
    RequeryPolicy::Substitute
}

/// The most seeds per cell a plan expands (`seeds` in a config and `--seeds`).
pub const MAX_SEEDS: u64 = 100_000;

/// The most runs one plan (one config, with its seeds) may have: 200,000. Checked by
/// [`ExperimentPlan::new`] for the config's own seeds and by [`ExperimentPlan::checked_runs`] for
/// others, from the sizes of the grid's axes, before any run is listed (a plan of that size
/// takes about 100 MB to list; the paper's largest grid has a few thousand runs).
pub const MAX_PLAN_RUNS: u64 = 200_000;

/// An experiment config file, as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Which paper experiment this is (fixes the report layout).
    pub experiment: ExperimentKind,
    /// Output folder name under the results directory (default: the experiment's name).
    #[serde(default)]
    pub name: Option<String>,
    /// Seeds per cell (default [`DEFAULT_SEEDS`]; `--seeds` overrides).
    #[serde(default = "default_seeds")]
    pub seeds: u64,
    /// First seed (default 0): cells use seeds `seed_base .. seed_base + seeds`.
    #[serde(default)]
    pub seed_base: u64,
    /// Setting overrides of every run (names as in the result's `settings`, e.g.
    /// `rule.tau_sim = 0.97`); recorded in each run's config, so they change its hash.
    #[serde(default)]
    pub settings: SettingOverrides,
    /// The grid blocks.
    pub grid: Vec<GridBlock>,
}

/// Seeds per cell of a config that names none (the paper used 3; ten give intervals half as wide).
pub const DEFAULT_SEEDS: u64 = 10;

/// Seeds per cell of the quick (smoke) profile unless `--seeds` says otherwise: at most this many.
pub const QUICK_SEEDS: u64 = 2;

fn default_seeds() -> u64 {
    DEFAULT_SEEDS
}

/// A validated experiment config, ready to expand into runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentPlan {
    config: ExperimentConfig,
    name: String,
}

impl ExperimentPlan {
    /// Parses and validates a TOML config.
    pub fn from_toml(text: &str) -> Result<Self, PlanError> {
        let config: ExperimentConfig =
            toml::from_str(text).map_err(|e| PlanError::Toml(e.to_string()))?;
        // TOML has no null: a null among the overrides is a nan/inf that JSON could not hold.
        let tables = std::iter::once(("settings".to_string(), &config.settings)).chain(
            config
                .grid
                .iter()
                .enumerate()
                .map(|(i, g)| (format!("grid[{i}].settings"), &g.settings)),
        );
        for (prefix, overrides) in tables {
            if let Some(key) = null_leaf(overrides.as_map()) {
                return Err(PlanError::NonFiniteSetting(format!("{prefix}.{key}")));
            }
        }
        Self::new(config)
    }

    /// The embedded default plan of an experiment.
    pub fn builtin(kind: ExperimentKind) -> Result<Self, PlanError> {
        Self::from_toml(kind.default_config())
    }

    /// Validates a parsed config.
    pub fn new(config: ExperimentConfig) -> Result<Self, PlanError> {
        if config.seeds == 0 {
            return Err(PlanError::NoSeeds);
        }
        if config.seeds > MAX_SEEDS {
            return Err(PlanError::TooManySeeds(config.seeds));
        }
        if config.grid.is_empty() {
            return Err(PlanError::NoGrid);
        }
        for (block, g) in config.grid.iter().enumerate() {
            // Every axis, `rules` and `noise_semantics` included: an empty one would make the
            // block's product empty and drop even the methods it does not apply to.
            let lists: [(&'static str, bool); 7] = [
                ("envs", g.envs.is_empty()),
                ("methods", g.methods.is_empty()),
                ("demos", g.demos.is_empty()),
                ("demo_noise", g.demo_noise.is_empty()),
                ("feedback_noise", g.feedback_noise.is_empty()),
                ("rules", g.rules.is_empty()),
                ("noise_semantics", g.noise_semantics.is_empty()),
            ];
            if let Some((field, _)) = lists.iter().find(|(_, empty)| *empty) {
                return Err(PlanError::EmptyList { block, field });
            }
            if g.demos.contains(&0) {
                return Err(PlanError::ZeroDemos { block });
            }
            if let Some(&demos) = g.demos.iter().find(|&&d| d > crate::run::MAX_DEMOS) {
                return Err(PlanError::TooManyDemos { block, demos });
            }
            for noise in g.demo_noise.iter().chain(&g.feedback_noise) {
                if let Some(s) = noise.gaussian() {
                    if s.validate().is_err() {
                        return Err(PlanError::BadNoise {
                            block,
                            sigma: s.sigma,
                            p: s.p,
                        });
                    }
                }
                for &env in &g.envs {
                    noise
                        .validate_for(env)
                        .map_err(|source| PlanError::BadNoiseModel { block, source })?;
                }
            }
            // The same resolve step as a run's, so a misspelt or mistyped setting fails here.
            let settings = config.settings.merged(&g.settings);
            for &env in &g.envs {
                for profile in Profile::ALL {
                    Settings::resolve(env, profile, &settings).map_err(|e| {
                        PlanError::Settings {
                            block,
                            message: e.to_string(),
                        }
                    })?;
                }
            }
        }
        let name = config
            .name
            .clone()
            .unwrap_or_else(|| config.experiment.name().to_string());
        let valid = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !valid || name == "report" {
            return Err(PlanError::BadName(name));
        }
        let plan = ExperimentPlan { config, name };
        plan.check_size(None)?;
        Ok(plan)
    }

    /// How many runs [`runs`](ExperimentPlan::runs) lists for `seeds` (as there), counted from the
    /// sizes of the axes without listing them: per block and method, environments × demo counts
    /// × demo noise × feedback noise × rules (filtering methods only) × noise semantics (online
    /// methods only) × seeds. An upper bound: a configuration listed by two blocks, or twice in
    /// one list, is counted each time (and listed once). Saturates instead of overflowing.
    pub fn planned_runs(&self, seeds: Option<u64>) -> u64 {
        let seeds = seeds.unwrap_or(self.config.seeds).clamp(1, MAX_SEEDS);
        let n = |len: usize| len as u64;
        self.config
            .grid
            .iter()
            .flat_map(|g| {
                g.methods.iter().map(move |m| {
                    let rules = if m.filter().is_some() {
                        n(g.rules.len())
                    } else {
                        1
                    };
                    let semantics = if m.is_online() {
                        n(g.noise_semantics.len())
                    } else {
                        1
                    };
                    [
                        n(g.envs.len()),
                        n(g.demos.len()),
                        n(g.demo_noise.len()),
                        n(g.feedback_noise.len()),
                        rules,
                        semantics,
                        seeds,
                    ]
                    .into_iter()
                    .fold(1u64, u64::saturating_mul)
                })
            })
            .fold(0u64, u64::saturating_add)
    }

    /// [`PlanError::TooManyRuns`] when the plan for `seeds` has more than [`MAX_PLAN_RUNS`] runs.
    fn check_size(&self, seeds: Option<u64>) -> Result<(), PlanError> {
        let runs = self.planned_runs(seeds);
        if runs > MAX_PLAN_RUNS {
            return Err(PlanError::TooManyRuns { runs });
        }
        Ok(())
    }

    /// [`runs`](ExperimentPlan::runs), after checking that the plan for `seeds` has at most
    /// [`MAX_PLAN_RUNS`] runs ([`PlanError::TooManyRuns`] otherwise, before anything is listed).
    /// `reproduce` plans through this.
    pub fn checked_runs(
        &self,
        seeds: Option<u64>,
        profile: Profile,
    ) -> Result<Vec<RunConfig>, PlanError> {
        self.check_size(seeds)?;
        Ok(self.runs(seeds, profile))
    }

    /// The experiment (report layout).
    pub fn kind(&self) -> ExperimentKind {
        self.config.experiment
    }

    /// The output folder name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The config's own seeds per cell.
    pub fn default_seeds(&self) -> u64 {
        self.config.seeds
    }

    /// The parsed config.
    pub fn config(&self) -> &ExperimentConfig {
        &self.config
    }

    /// Expands the plan into runs, in a fixed order (blocks, then env, method, demos, demo noise,
    /// feedback noise, seed). `seeds` overrides the config's seeds per cell (`None`: the config's;
    /// `Some(0)` is treated as 1). Identical configurations are listed once. Lists whatever the
    /// size; [`checked_runs`](ExperimentPlan::checked_runs) refuses a plan above [`MAX_PLAN_RUNS`]
    /// first.
    pub fn runs(&self, seeds: Option<u64>, profile: Profile) -> Vec<RunConfig> {
        let seeds = seeds.unwrap_or(self.config.seeds).clamp(1, MAX_SEEDS);
        let mut seen = HashSet::new();
        let mut out = Vec::new();
        for g in &self.config.grid {
            let settings = self.config.settings.merged(&g.settings);
            for &env in &g.envs {
                for &method in &g.methods {
                    for &demos in &g.demos {
                        for dn in &g.demo_noise {
                            for fb in &g.feedback_noise {
                                for (&rule, &sem, s) in g.rules.iter().flat_map(|r| {
                                    g.noise_semantics
                                        .iter()
                                        .flat_map(move |m| (0..seeds).map(move |s| (r, m, s)))
                                }) {
                                    let cfg = RunConfig {
                                        env,
                                        method,
                                        demos,
                                        demo_noise: *dn,
                                        feedback_noise: *fb,
                                        requery: g.requery,
                                        // Only the filtering methods have a rule.
                                        rule: if method.filter().is_some() {
                                            rule
                                        } else {
                                            RuleFamily::default()
                                        },
                                        // Only the online methods get feedback.
                                        noise_semantics: if method.is_online() {
                                            sem
                                        } else {
                                            NoiseSemantics::default()
                                        },
                                        profile,
                                        seed: self.config.seed_base.wrapping_add(s),
                                        settings: settings.clone(),
                                    };
                                    if seen.insert(super::config_hash(&cfg)) {
                                        out.push(cfg);
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

/// The dotted key of the first null value in `map` (nested tables and arrays included).
fn null_leaf(map: &serde_json::Map<String, serde_json::Value>) -> Option<String> {
    fn in_value(v: &serde_json::Value) -> Option<String> {
        match v {
            serde_json::Value::Null => Some(String::new()),
            serde_json::Value::Object(m) => null_leaf(m),
            serde_json::Value::Array(a) => a.iter().enumerate().find_map(|(i, x)| {
                in_value(x).map(|rest| {
                    if rest.is_empty() {
                        format!("[{i}]")
                    } else {
                        format!("[{i}].{rest}")
                    }
                })
            }),
            _ => None,
        }
    }
    map.iter().find_map(|(k, v)| {
        in_value(v).map(|rest| match rest.as_str() {
            "" => k.clone(),
            r if r.starts_with('[') => format!("{k}{r}"),
            r => format!("{k}.{r}"),
        })
    })
}

/// The plan written beside the results (`<out>/<name>/plan.json`) so the report knows the layout and
/// which runs to expect.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanManifest {
    /// The experiment (report layout).
    pub experiment: ExperimentKind,
    /// The folder name.
    pub name: String,
    /// Seeds per cell used for this plan.
    pub seeds: u64,
    /// The budget profile.
    pub profile: Profile,
    /// Config hashes of every planned run (all shards), in plan order.
    pub runs: Vec<String>,
}
