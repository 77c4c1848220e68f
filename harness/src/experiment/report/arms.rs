//! The vocabulary of the report: method and environment labels, noise keys, the arms of an
//! experiment, and how runs of two arms are paired (the paired differences every table and
//! hypothesis uses).

use super::stats::{summarize, Summary};
use crate::env::EnvKind;
use crate::experiment::runner::config_hash;
use crate::noise::{Noise, NoiseLevel, NoiseSpec};
use crate::run::{Method, NoiseSemantics, RuleFamily, RunResult};
use std::cmp::Ordering;
use std::collections::HashMap;

/// The paper's name of a method.
pub fn method_label(m: Method) -> &'static str {
    match m {
        Method::Bc => "BC",
        Method::Thrifty => "ThriftyDAgger",
        Method::SimilarityOnly => "Consistency-IL similarity only",
        Method::NoRequery => "Consistency-IL no requery",
        Method::Full => "Consistency-IL full",
        Method::Oracle => "Oracle (clean labels)",
        Method::Huber => "Huber loss",
        Method::SmallLoss => "Small-loss selection",
        Method::EnsembleWeight => "Ensemble-agreement weights",
        Method::IdmRelabel => "Inverse-dynamics relabelling",
    }
}

/// Short method name for figure axes.
pub fn method_short(m: Method) -> &'static str {
    match m {
        Method::Bc => "BC",
        Method::Thrifty => "Thrifty",
        Method::SimilarityOnly => "Sim-only",
        Method::NoRequery => "No-requery",
        Method::Full => "Full",
        Method::Oracle => "Oracle",
        Method::Huber => "Huber",
        Method::SmallLoss => "Small-loss",
        Method::EnsembleWeight => "Ens-weight",
        Method::IdmRelabel => "IDM",
    }
}

/// The paper's name of an environment.
pub fn env_label(e: EnvKind) -> &'static str {
    match e {
        EnvKind::Lander => "Lunar",
        EnvKind::Panda => "Panda",
    }
}

/// A noise process as an orderable key: Gaussian ones by (σ, p), then the human-like models in
/// the order of [`HumanModel::ALL`](crate::noise::HumanModel) and by their parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseKey(pub Noise);

impl NoiseKey {
    /// (σ, p) of a Gaussian process, σ = 0 and p = 0 being the same (clean) process.
    fn effective(self) -> Option<(f32, f32)> {
        self.0.gaussian().map(|s| {
            if s.sigma == 0.0 || s.p == 0.0 {
                (0.0, 0.0)
            } else {
                (s.sigma, s.p)
            }
        })
    }

    /// Human-readable label: a level name when it is one (`medium (σ=0.3)`), else `σ=…, p=…`;
    /// a human-like model as its command-line form (`lag:steps=3`).
    pub fn label(self) -> String {
        let Some((sigma, p)) = self.effective() else {
            return self.0.to_string();
        };
        if sigma == 0.0 {
            return "none".to_string();
        }
        match NoiseLevel::ALL
            .into_iter()
            .find(|l| l.sigma() == sigma && p == 1.0)
        {
            Some(level) => format!("{} (σ={})", level.name(), level.sigma()),
            None => format!("σ={sigma}, p={p}"),
        }
    }

    /// Short label (level name, or `p=…` / `σ=…,p=…`; a model's command-line form).
    pub fn short(self) -> String {
        let Some((sigma, p)) = self.effective() else {
            return self.0.to_string();
        };
        if sigma == 0.0 {
            return "none".to_string();
        }
        match NoiseLevel::ALL
            .into_iter()
            .find(|l| l.sigma() == sigma && p == 1.0)
        {
            Some(level) => level.name().to_string(),
            None => format!("σ={sigma},p={p}"),
        }
    }
}

impl Eq for NoiseKey {}

impl PartialOrd for NoiseKey {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for NoiseKey {
    fn cmp(&self, other: &Self) -> Ordering {
        match (self.effective(), other.effective()) {
            (Some(a), Some(b)) => a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)),
            (Some(_), None) => Ordering::Less,
            (None, Some(_)) => Ordering::Greater,
            (None, None) => {
                let model = |k: &NoiseKey| k.0.human().map(|h| h.model());
                model(self)
                    .cmp(&model(other))
                    .then_with(|| self.0.to_string().cmp(&other.0.to_string()))
            }
        }
    }
}

/// Sorted distinct values of a key over runs.
pub fn distinct<K: Ord + Clone>(runs: &[RunResult], key: impl Fn(&RunResult) -> K) -> Vec<K> {
    let mut v: Vec<K> = runs.iter().map(key).collect();
    v.sort();
    v.dedup();
    v
}

/// Summary of `metric` over the runs matching `keep`.
pub fn cell(
    runs: &[RunResult],
    keep: impl Fn(&RunResult) -> bool,
    metric: impl Fn(&RunResult) -> f64,
) -> Option<Summary> {
    let values: Vec<f64> = runs.iter().filter(|r| keep(r)).map(metric).collect();
    summarize(&values)
}

/// Values of `metric` over the runs matching `keep`.
pub fn values(
    runs: &[RunResult],
    keep: impl Fn(&RunResult) -> bool,
    metric: impl Fn(&RunResult) -> f64,
) -> Vec<f64> {
    runs.iter().filter(|r| keep(r)).map(metric).collect()
}

/// Success rate of a run.
pub fn success(r: &RunResult) -> f64 {
    r.success_rate
}

/// Mean return of a run.
pub fn ret(r: &RunResult) -> f64 {
    r.mean_return
}

/// One arm of an experiment: a method, the rule family of a filtering method, and the
/// feedback-noise semantics of an online method. Runs of one arm differ only in their cell and seed.
/// Arms sort by semantics, then method, then rule (the default rule first).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Arm {
    /// The method.
    pub method: Method,
    /// The rule family (filtering methods only).
    pub rule: Option<RuleFamily>,
    /// The feedback-noise semantics (the default for offline methods).
    pub semantics: NoiseSemantics,
}

impl Arm {
    /// The arm of a run.
    pub fn of(r: &RunResult) -> Arm {
        let c = &r.config;
        Arm {
            method: c.method,
            rule: c.method.filter().map(|_| c.rule),
            semantics: if c.method.is_online() {
                c.noise_semantics
            } else {
                NoiseSemantics::default()
            },
        }
    }

    /// `method` with the default rule and semantics.
    pub fn default_of(method: Method) -> Arm {
        Arm {
            method,
            rule: method.filter().map(|_| RuleFamily::default()),
            semantics: NoiseSemantics::default(),
        }
    }

    /// Whether `r` belongs to this arm.
    pub fn matches(self, r: &RunResult) -> bool {
        Arm::of(r) == self
    }

    /// ThriftyDAgger under the same semantics: the baseline paired differences are taken against.
    pub fn baseline(self) -> Arm {
        Arm {
            method: Method::Thrifty,
            rule: None,
            semantics: self.semantics,
        }
    }

    /// The arm as tables name it: the paper's method name, then in parentheses the rule of a
    /// filtering method and "recorded noise" when only the label is noisy (no commas, so the name
    /// is one plain CSV field).
    pub fn label(self) -> String {
        let mut parts = Vec::new();
        match self.rule {
            Some(RuleFamily::Paper) => parts.push("paper rule"),
            Some(RuleFamily::Consensus) => parts.push("consensus"),
            Some(RuleFamily::Auto) => parts.push("auto"),
            None => {}
        }
        if self.semantics == NoiseSemantics::Recorded {
            parts.push("recorded noise");
        }
        let name = method_label(self.method);
        match (parts.is_empty(), name.strip_suffix(')')) {
            (true, _) => name.to_string(),
            // "Oracle (clean labels)" → "Oracle (clean labels; recorded noise)".
            (false, Some(open)) => format!("{open}; {})", parts.join("; ")),
            (false, None) => format!("{name} ({})", parts.join("; ")),
        }
    }

    /// Short name for figure axes and legends.
    pub fn short(self) -> String {
        let mut s = method_short(self.method).to_string();
        if self.rule == Some(RuleFamily::Paper) {
            s.push_str(" (paper)");
        }
        if self.rule == Some(RuleFamily::Auto) {
            s.push_str(" (auto)");
        }
        if self.semantics == NoiseSemantics::Recorded {
            s.push_str(", rec.");
        }
        s
    }

    /// CSV key: `full_consensus`, `thrifty_recorded`, …
    pub fn key(self) -> String {
        let mut s = snake(self.method.name());
        if let Some(r) = self.rule {
            s = format!("{s}_{}", r.name());
        }
        if self.semantics == NoiseSemantics::Recorded {
            s.push_str("_recorded");
        }
        s
    }

    fn order(self) -> (NoiseSemantics, Method, bool) {
        (
            self.semantics,
            self.method,
            self.rule.is_some_and(|r| r != RuleFamily::default()),
        )
    }
}

impl PartialOrd for Arm {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Arm {
    fn cmp(&self, other: &Self) -> Ordering {
        self.order().cmp(&other.order())
    }
}

/// What pairs runs of two arms: the whole config but the method and rule (same environment,
/// demos, noise, semantics, settings and seed). Methods of one seed share demos, the initial
/// policy and the evaluation layouts, so their difference is free of the seed's luck.
pub fn pair_key(r: &RunResult) -> String {
    let mut c = r.config.clone();
    c.method = Method::Thrifty;
    c.rule = RuleFamily::default();
    config_hash(&c)
}

/// The pairing of an online run with an offline one (BC): also ignores the feedback noise and its
/// semantics, which BC never sees.
pub fn pair_key_offline(r: &RunResult) -> String {
    let mut c = r.config.clone();
    c.method = Method::Bc;
    c.rule = RuleFamily::default();
    c.feedback_noise = NoiseSpec::CLEAN.into();
    c.noise_semantics = NoiseSemantics::default();
    config_hash(&c)
}

/// Mean paired difference `metric(a) − metric(b)` over the pairs of runs matching `a` and `b` with
/// equal `key`, with its 95% bootstrap interval over pairs (n = pairs). `None` without pairs.
pub fn paired(
    runs: &[RunResult],
    a: impl Fn(&RunResult) -> bool,
    b: impl Fn(&RunResult) -> bool,
    key: fn(&RunResult) -> String,
    metric: impl Fn(&RunResult) -> f64,
) -> Option<Summary> {
    summarize(&paired_values(runs, a, b, key, metric))
}

/// The per-pair differences behind [`paired`], in run order.
pub fn paired_values(
    runs: &[RunResult],
    a: impl Fn(&RunResult) -> bool,
    b: impl Fn(&RunResult) -> bool,
    key: fn(&RunResult) -> String,
    metric: impl Fn(&RunResult) -> f64,
) -> Vec<f64> {
    let base: HashMap<String, f64> = runs
        .iter()
        .filter(|r| b(r))
        .map(|r| (key(r), metric(r)))
        .collect();
    runs.iter()
        .filter(|r| a(r))
        .filter_map(|r| base.get(&key(r)).map(|vb| metric(r) - vb))
        .collect()
}

/// Expert steps of a run.
pub fn expert_steps(r: &RunResult) -> f64 {
    r.expert_steps as f64
}

/// Expert share of a run's environment steps.
pub fn expert_share(r: &RunResult) -> f64 {
    r.expert_share
}

/// The arms of `runs`, in table order.
pub fn arms(runs: &[RunResult]) -> Vec<Arm> {
    distinct(runs, Arm::of)
}

/// A label as a snake_case column key.
pub(crate) fn snake(s: &str) -> String {
    s.to_lowercase()
        .replace([' ', '-', '.'], "_")
        .replace(['(', ')', ','], "")
}
