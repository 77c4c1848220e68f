//! Verdicts for the paper's hypotheses H1–H4 (§5.1), with the numbers behind each.
//!
//! Each hypothesis is reduced to comparisons that it predicts to be positive (differences of mean
//! success rate, with a 95% bootstrap interval over runs). The verdict is judged on PandaPickAndPlace
//! (the paper's informative domain) when it has runs, else on the lander; the other environment's
//! comparisons are listed as context. Verdicts: **supported** (every predicted difference positive
//! and its interval above 0), **direction only** (every difference positive, some interval includes
//! 0), **not supported** (some difference ≤ 0), **no data** (the experiment was not run).

use super::stats::{bootstrap, difference, Summary, RESAMPLES, SEED};
use super::tables::{env_label, method_label, values, NoiseKey};
use crate::env::EnvKind;
use crate::experiment::ExperimentKind;
use crate::run::{Method, RunResult};
use serde::Serialize;
use std::fmt::Write as _;

/// A verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum VerdictKind {
    /// Every predicted difference is positive with its interval above 0.
    Supported,
    /// Every predicted difference is positive, but some interval includes 0.
    DirectionOnly,
    /// Some predicted difference is ≤ 0.
    NotSupported,
    /// The experiment behind the hypothesis has no runs.
    NoData,
}

impl VerdictKind {
    /// Display text.
    pub fn label(self) -> &'static str {
        match self {
            VerdictKind::Supported => "supported",
            VerdictKind::DirectionOnly => "direction only (some 95% intervals include 0)",
            VerdictKind::NotSupported => "not supported",
            VerdictKind::NoData => "no data",
        }
    }
}

/// One predicted-positive comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// What is compared.
    pub label: String,
    /// The difference in success rate (fraction; shown in percentage points) with its interval.
    pub diff: Summary,
}

/// A hypothesis with its verdict and evidence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// `H1` … `H4`.
    pub id: &'static str,
    /// The hypothesis as stated in the paper.
    pub statement: &'static str,
    /// The verdict.
    pub verdict: VerdictKind,
    /// The environment the verdict was judged on.
    pub env: Option<EnvKind>,
    /// The comparisons the verdict is based on.
    pub comparisons: Vec<Comparison>,
    /// Further numbers (other environment, expert steps), not used for the verdict.
    pub context: Vec<String>,
}

fn judge(c: &[Comparison]) -> VerdictKind {
    if c.is_empty() {
        VerdictKind::NoData
    } else if c.iter().all(|c| c.diff.lo > 0.0) {
        VerdictKind::Supported
    } else if c.iter().all(|c| c.diff.mean > 0.0) {
        VerdictKind::DirectionOnly
    } else {
        VerdictKind::NotSupported
    }
}

fn pts(s: &Summary) -> String {
    // Rounded first, then `+ 0.0` turns −0.0 into 0.0: a zero difference never prints as "-0.0".
    let p = |v: f64| (1000.0 * v).round() / 10.0 + 0.0;
    format!(
        "{:+.1} pts [{:+.1}, {:+.1}] (n={})",
        p(s.mean),
        p(s.lo),
        p(s.hi),
        s.n
    )
}

impl Verdict {
    /// The verdict in markdown.
    pub fn to_markdown(&self) -> String {
        let env = self
            .env
            .map(|e| format!(" (judged on {})", env_label(e)))
            .unwrap_or_default();
        let mut s = format!(
            "### {}: {}\n\n**Verdict: {}**{env}\n\n",
            self.id,
            self.statement,
            self.verdict.label()
        );
        for c in &self.comparisons {
            let _ = writeln!(s, "- {}: {}", c.label, pts(&c.diff));
        }
        for c in &self.context {
            let _ = writeln!(s, "- (context) {c}");
        }
        s
    }
}

/// Runs of each experiment, as the report loaded them.
pub struct Inputs<'a> {
    /// `(kind, runs)` for every loaded experiment folder.
    pub experiments: Vec<(ExperimentKind, &'a [RunResult])>,
}

impl Inputs<'_> {
    fn runs(&self, kind: ExperimentKind) -> Vec<RunResult> {
        self.experiments
            .iter()
            .filter(|(k, _)| *k == kind)
            .flat_map(|(_, r)| r.iter().cloned())
            .collect()
    }
}

fn envs_primary_first(runs: &[RunResult]) -> Vec<EnvKind> {
    let mut e: Vec<EnvKind> = runs.iter().map(|r| r.config.env).collect();
    e.sort_by_key(|e| (*e != EnvKind::Panda, *e));
    e.dedup();
    e
}

fn succ(r: &RunResult) -> f64 {
    r.success_rate
}

fn is_noisy_feedback(r: &RunResult) -> bool {
    f64::from(r.config.feedback_noise.sigma) * f64::from(r.config.feedback_noise.p) >= 0.3 - 1e-6
}

fn diff_of(label: String, a: &[f64], b: &[f64]) -> Option<Comparison> {
    difference(a, b).map(|diff| Comparison { label, diff })
}

/// Builds a verdict: comparisons per environment from `per_env`; the first environment's decide.
fn verdict(
    id: &'static str,
    statement: &'static str,
    runs: &[RunResult],
    per_env: impl Fn(&[RunResult], EnvKind) -> (Vec<Comparison>, Vec<String>),
) -> Verdict {
    let envs = envs_primary_first(runs);
    let mut out = Verdict {
        id,
        statement,
        verdict: VerdictKind::NoData,
        env: envs.first().copied(),
        comparisons: vec![],
        context: vec![],
    };
    for (i, &e) in envs.iter().enumerate() {
        let (comparisons, context) = per_env(runs, e);
        if i == 0 {
            out.verdict = judge(&comparisons);
            out.comparisons = comparisons;
            out.context.extend(context);
        } else {
            out.context.extend(
                comparisons
                    .iter()
                    .map(|c| format!("{}: {}", c.label, pts(&c.diff))),
            );
            out.context.extend(context);
        }
    }
    out
}

fn mean_of(v: &[f64]) -> Option<f64> {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        None
    } else {
        Some(v.iter().sum::<f64>() / v.len() as f64)
    }
}

fn expert_steps_line(
    runs: &[RunResult],
    env: EnvKind,
    methods: &[Method],
    what: &str,
) -> Option<String> {
    let parts: Vec<String> = methods
        .iter()
        .filter_map(|&m| {
            let v = values(
                runs,
                |r| r.config.env == env && r.config.method == m,
                |r| r.expert_steps as f64,
            );
            mean_of(&v).map(|x| format!("{} {x:.0}", method_label(m)))
        })
        .collect();
    if parts.is_empty() {
        None
    } else {
        Some(format!(
            "{}, {what}: mean expert steps per run: {}",
            env_label(env),
            parts.join(", ")
        ))
    }
}

/// H1: the full filter beats BC and ThriftyDAgger under noisy feedback (noise grid at medium and
/// high feedback noise, pooled over demo noise; and the ablation).
pub fn h1(inputs: &Inputs<'_>) -> Verdict {
    let grid = inputs.runs(ExperimentKind::NoiseGrid);
    let abl = inputs.runs(ExperimentKind::Ablation);
    let all: Vec<RunResult> = grid.iter().chain(&abl).cloned().collect();
    verdict(
        "H1",
        "Consistency-aware filtering improves robustness relative to BC and ThriftyDAgger when feedback is noisy.",
        &all,
        |_, e| {
            let mut c = Vec::new();
            let g = |m: Method, noisy: bool| {
                values(&grid, |r| r.config.env == e && r.config.method == m && (!noisy || is_noisy_feedback(r)), succ)
            };
            let full_noisy = g(Method::Full, true);
            c.extend(diff_of(
                format!("{}, noise grid, feedback σ·p ≥ 0.3, all demo levels: full − ThriftyDAgger", env_label(e)),
                &full_noisy,
                &g(Method::Thrifty, true),
            ));
            c.extend(diff_of(
                format!("{}, noise grid, full at feedback σ·p ≥ 0.3 − BC (all demo levels)", env_label(e)),
                &full_noisy,
                &g(Method::Bc, false),
            ));
            let a = |m: Method| values(&abl, |r| r.config.env == e && r.config.method == m, succ);
            c.extend(diff_of(
                format!("{}, ablation: full − ThriftyDAgger", env_label(e)),
                &a(Method::Full),
                &a(Method::Thrifty),
            ));
            c.extend(diff_of(format!("{}, ablation: full − BC", env_label(e)), &a(Method::Full), &a(Method::Bc)));
            let ctx = expert_steps_line(&all, e, &[Method::Thrifty, Method::Full], "noise grid + ablation")
                .into_iter()
                .collect();
            (c, ctx)
        },
    )
}

/// H2: feedback noise hurts more than demo noise (noise grid, online methods pooled): the success
/// drop from the cleanest to the noisiest feedback level exceeds the drop from the cleanest to the
/// noisiest demo level.
pub fn h2(inputs: &Inputs<'_>) -> Verdict {
    let grid: Vec<RunResult> = inputs
        .runs(ExperimentKind::NoiseGrid)
        .into_iter()
        .filter(|r| r.config.method.is_online())
        .collect();
    verdict(
        "H2",
        "Feedback noise during online takeover is more damaging than noise in the initial bootstrap demonstrations.",
        &grid,
        |runs, e| {
            let sub: Vec<&RunResult> = runs.iter().filter(|r| r.config.env == e).collect();
            let fb: Vec<NoiseKey> = {
                let mut v: Vec<NoiseKey> = sub.iter().map(|r| NoiseKey(r.config.feedback_noise)).collect();
                v.sort();
                v.dedup();
                v
            };
            let dm: Vec<NoiseKey> = {
                let mut v: Vec<NoiseKey> = sub.iter().map(|r| NoiseKey(r.config.demo_noise)).collect();
                v.sort();
                v.dedup();
                v
            };
            let (Some(f0), Some(f1), Some(d0), Some(d1)) = (fb.first(), fb.last(), dm.first(), dm.last()) else {
                return (vec![], vec![]);
            };
            if fb.len() < 2 || dm.len() < 2 {
                return (vec![], vec!["needs at least two feedback and two demo noise levels".into()]);
            }
            let sel = |f: &dyn Fn(&RunResult) -> bool| -> Vec<f64> {
                sub.iter().filter(|r| f(r)).map(|r| r.success_rate).collect()
            };
            let a = sel(&|r| NoiseKey(r.config.feedback_noise) == *f0);
            let b = sel(&|r| NoiseKey(r.config.feedback_noise) == *f1);
            let c = sel(&|r| NoiseKey(r.config.demo_noise) == *d0);
            let d = sel(&|r| NoiseKey(r.config.demo_noise) == *d1);
            let mut comps = Vec::new();
            if let Some(diff) = bootstrap(&[&a, &b, &c, &d], |m| (m[0] - m[1]) - (m[2] - m[3]), RESAMPLES, SEED) {
                comps.push(Comparison {
                    label: format!(
                        "{}, noise grid, online methods: (success drop feedback {} → {}) − (drop demo {} → {}); \
                         groups resampled independently",
                        env_label(e),
                        f0.short(),
                        f1.short(),
                        d0.short(),
                        d1.short()
                    ),
                    diff,
                });
            }
            let mut ctx = Vec::new();
            if let Some(s) = difference(&a, &b) {
                ctx.push(format!(
                    "{}: drop with feedback noise {} → {}: {}",
                    env_label(e),
                    f0.short(),
                    f1.short(),
                    pts(&s)
                ));
            }
            if let Some(s) = difference(&c, &d) {
                ctx.push(format!(
                    "{}: drop with demo noise {} → {}: {}",
                    env_label(e),
                    d0.short(),
                    d1.short(),
                    pts(&s)
                ));
            }
            (comps, ctx)
        },
    )
}

/// H3: similarity alone is not enough: full and no-requery beat similarity-only (ablation).
pub fn h3(inputs: &Inputs<'_>) -> Verdict {
    let abl = inputs.runs(ExperimentKind::Ablation);
    verdict(
        "H3",
        "Similarity-only filtering is insufficient; conflict detection plus correction or re-query is responsible for the main gain.",
        &abl,
        |runs, e| {
            let a = |m: Method| values(runs, |r| r.config.env == e && r.config.method == m, succ);
            let sim = a(Method::SimilarityOnly);
            let mut c = Vec::new();
            c.extend(diff_of(format!("{}, ablation: full − similarity only", env_label(e)), &a(Method::Full), &sim));
            c.extend(diff_of(format!("{}, ablation: no requery − similarity only", env_label(e)), &a(Method::NoRequery), &sim));
            let ctx = difference(&sim, &a(Method::Thrifty))
                .map(|s| format!("{}, ablation: similarity only − ThriftyDAgger: {}", env_label(e), pts(&s)))
                .into_iter()
                .collect();
            (c, ctx)
        },
    )
}

/// H4: more demos help every method (most vs fewest demos), and full beats ThriftyDAgger at every
/// demo count (demo-count sweep).
pub fn h4(inputs: &Inputs<'_>) -> Verdict {
    let dc = inputs.runs(ExperimentKind::DemoCount);
    verdict(
        "H4",
        "More bootstrap demonstrations improve performance, but Consistency-IL should remain better than ThriftyDAgger across demo counts.",
        &dc,
        |runs, e| {
            let sub: Vec<RunResult> = runs.iter().filter(|r| r.config.env == e).cloned().collect();
            let mut counts: Vec<usize> = sub.iter().map(|r| r.config.demos).collect();
            counts.sort();
            counts.dedup();
            let mut methods: Vec<Method> = sub.iter().map(|r| r.config.method).collect();
            methods.sort();
            methods.dedup();
            let mut c = Vec::new();
            let v = |m: Method, d: usize| values(&sub, |r| r.config.method == m && r.config.demos == d, succ);
            if let (Some(&lo), Some(&hi)) = (counts.first(), counts.last()) {
                if hi > lo {
                    for &m in &methods {
                        c.extend(diff_of(
                            format!("{}, {}: success at {hi} demos − at {lo}", env_label(e), method_label(m)),
                            &v(m, hi),
                            &v(m, lo),
                        ));
                    }
                }
            }
            for &d in &counts {
                c.extend(diff_of(
                    format!("{}, {d} demo{}: full − ThriftyDAgger", env_label(e), if d == 1 { "" } else { "s" }),
                    &v(Method::Full, d),
                    &v(Method::Thrifty, d),
                ));
            }
            (c, vec![])
        },
    )
}

/// All four verdicts.
pub fn all(inputs: &Inputs<'_>) -> Vec<Verdict> {
    vec![h1(inputs), h2(inputs), h3(inputs), h4(inputs)]
}
