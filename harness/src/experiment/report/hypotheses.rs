//! Verdicts for the paper's hypotheses H1–H4 (§5.1), with the numbers behind each.
//!
//! Each hypothesis is reduced to comparisons that it predicts to be positive: mean **paired**
//! differences of success rate (runs of one seed and cell share demos, initial policy and evaluation
//! layouts; [`tables::pair_key`]), with a 95% bootstrap interval over the pairs. The arms compared
//! are the defaults (consensus rule, executed noise); the paper rule, recorded noise and the oracle
//! are listed as context where the experiment has them. The verdict is judged on PandaPickAndPlace
//! (the paper's informative domain) when it has runs with a signal, else on the lander; the other
//! environment's comparisons are listed as context. Verdicts: **supported** (every predicted difference positive
//! and its interval above 0), **direction only** (every difference positive, some interval includes
//! 0), **not supported** (some difference ≤ 0), **no signal** (every comparison has both arms at the
//! floor, mean success below [`FLOOR`]: the evaluation cannot separate methods there, so no
//! difference is evidence either way), **no data** (the experiment was not run).
//!
//! A comparison with both arms at the floor is listed but not judged. When the primary environment
//! has no signal, the verdict is judged on the next environment that has one, and says so.

use super::stats::{bootstrap, Summary, RESAMPLES, SEED};
use super::tables::{
    self, env_label, pair_key, pair_key_offline, paired, paired_values, values, Arm, NoiseKey,
};
use crate::env::EnvKind;
use crate::experiment::runner::config_hash;
use crate::experiment::ExperimentKind;
use crate::run::{Method, RuleFamily, RunResult};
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
    /// Every comparison has both arms at the floor ([`FLOOR`]): the runs cannot separate methods.
    NoSignal,
    /// The experiment behind the hypothesis has no runs.
    NoData,
    /// A smoke run (quick profile, or fewer than [`MIN_VERDICT_SEEDS`] seeds): the numbers are
    /// shown, the verdict is not given.
    HeldBack,
}

/// Seeds an experiment needs before its report gives verdicts and the paper's column (5): below
/// it, the chaos floor alone moves a cell by ±10 points or more (docs/results.md).
pub const MIN_VERDICT_SEEDS: usize = 5;

/// Mean success below which an arm is *at the floor*. A comparison whose two arms are both at the
/// floor carries no signal (every method fails: a difference of 0 is not evidence against the
/// hypothesis, and not for it).
pub const FLOOR: f64 = 0.05;

impl VerdictKind {
    /// Display text.
    pub fn label(self) -> &'static str {
        match self {
            VerdictKind::Supported => "supported",
            VerdictKind::DirectionOnly => "direction only (some 95% intervals include 0)",
            VerdictKind::NotSupported => "not supported",
            VerdictKind::NoSignal => "no signal (every compared arm at the floor)",
            VerdictKind::NoData => "no data",
            VerdictKind::HeldBack => "held back (smoke run: quick profile or too few seeds)",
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
    /// Mean success of the two arms (`a`, `b`) over their runs, where the comparison is between two
    /// arms (`None` for a difference of differences, which is always judged).
    pub means: Option<(f64, f64)>,
}

impl Comparison {
    /// Both arms are at the [`FLOOR`]: the comparison carries no signal.
    pub fn at_floor(&self) -> bool {
        self.means.is_some_and(|(a, b)| a < FLOOR && b < FLOOR)
    }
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

fn judge(all: &[Comparison]) -> VerdictKind {
    let c: Vec<&Comparison> = all.iter().filter(|c| !c.at_floor()).collect();
    if all.is_empty() {
        VerdictKind::NoData
    } else if c.is_empty() {
        VerdictKind::NoSignal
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
            let floor = if c.at_floor() {
                " — both arms at the floor, not judged"
            } else {
                ""
            };
            let _ = writeln!(s, "- {}: {}{floor}", c.label, pts(&c.diff));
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
    // The paper's grid is Gaussian; a human-like model is not part of it.
    r.config
        .feedback_noise
        .gaussian()
        .is_some_and(|s| f64::from(s.sigma) * f64::from(s.p) >= 0.3 - 1e-6)
}

/// The paired comparison `a − b` on `env` over the runs matching `keep`.
fn compare(
    label: String,
    runs: &[RunResult],
    env: EnvKind,
    (a, b): (Arm, Arm),
    keep: impl Fn(&RunResult) -> bool + Copy,
) -> Option<Comparison> {
    let key = if b.method.is_online() {
        pair_key
    } else {
        pair_key_offline
    };
    paired(
        runs,
        |r| r.config.env == env && a.matches(r) && keep(r),
        |r| r.config.env == env && b.matches(r) && keep(r),
        key,
        succ,
    )
    .map(|diff| {
        let mean = |m: Arm| {
            mean_of(&values(
                runs,
                |r| r.config.env == env && m.matches(r) && keep(r),
                succ,
            ))
            .unwrap_or(0.0)
        };
        Comparison {
            label,
            diff,
            means: Some((mean(a), mean(b))),
        }
    })
}

/// Builds a verdict: comparisons per environment from `per_env`; the first environment's decide.
fn verdict(
    id: &'static str,
    statement: &'static str,
    runs: &[RunResult],
    per_env: impl Fn(&[RunResult], EnvKind) -> (Vec<Comparison>, Vec<String>),
) -> Verdict {
    let envs = envs_primary_first(runs);
    // Each environment's comparisons, context and verdict.
    let per: Vec<(EnvKind, VerdictKind, Vec<Comparison>, Vec<String>)> = envs
        .iter()
        .map(|&e| {
            let (c, ctx) = per_env(runs, e);
            (e, judge(&c), c, ctx)
        })
        .collect();
    // Judged on the first environment with a signal; the primary one when none has.
    let judged = per
        .iter()
        .position(|(_, v, _, _)| !matches!(v, VerdictKind::NoSignal | VerdictKind::NoData))
        .unwrap_or(0);
    let mut out = Verdict {
        id,
        statement,
        verdict: VerdictKind::NoData,
        env: envs.get(judged).copied(),
        comparisons: vec![],
        context: vec![],
    };
    for (i, (e, kind, comparisons, context)) in per.into_iter().enumerate() {
        if i == judged {
            out.verdict = kind;
            out.comparisons = comparisons;
        } else {
            if kind == VerdictKind::NoSignal {
                out.context.push(format!(
                    "{}: no signal, every compared arm at the floor (mean success < {:.0}%): not judged here",
                    env_label(e),
                    100.0 * FLOOR
                ));
            }
            out.context.extend(comparisons.iter().map(|c| {
                let floor = if c.at_floor() {
                    " (both arms at the floor)"
                } else {
                    ""
                };
                format!("{}: {}{floor}", c.label, pts(&c.diff))
            }));
        }
        out.context.extend(context);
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

/// Mean expert steps and expert share per arm: the cost behind each success number.
fn expert_line(runs: &[RunResult], env: EnvKind, arms: &[Arm], what: &str) -> Option<String> {
    let parts: Vec<String> = arms
        .iter()
        .filter_map(|&a| {
            let keep = |r: &RunResult| r.config.env == env && a.matches(r);
            let steps = mean_of(&values(runs, keep, |r| r.expert_steps as f64))?;
            let share = mean_of(&values(runs, keep, |r| r.expert_share))?;
            Some(format!(
                "{} {steps:.0} ({:.0}% of steps)",
                a.label(),
                100.0 * share
            ))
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

fn arm(method: Method) -> Arm {
    Arm::default_of(method)
}

/// Context lines: the other arms of the ablation (paper rule, recorded noise, oracle) against
/// ThriftyDAgger under the same semantics.
fn other_arms(runs: &[RunResult], e: EnvKind, methods: &[Method]) -> Vec<String> {
    let mut out = Vec::new();
    for a in tables::arms(runs) {
        if !methods.contains(&a.method) || a == arm(a.method) || a == a.baseline() {
            continue;
        }
        let label = format!(
            "{}, ablation: {} − {}",
            env_label(e),
            a.label(),
            a.baseline().label()
        );
        if let Some(c) = compare(label, runs, e, (a, a.baseline()), |_| true) {
            out.push(format!("{}: {}", c.label, pts(&c.diff)));
        }
    }
    out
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
            let (full, thrifty, bc) = (arm(Method::Full), arm(Method::Thrifty), arm(Method::Bc));
            let mut c = Vec::new();
            c.extend(compare(
                format!("{}, noise grid, feedback σ·p ≥ 0.3, all demo levels: full − ThriftyDAgger", env_label(e)),
                &grid, e, (full, thrifty), is_noisy_feedback,
            ));
            c.extend(compare(
                format!("{}, noise grid, full at feedback σ·p ≥ 0.3 − BC (same demo noise and seed)", env_label(e)),
                &grid, e, (full, bc), |r| !r.config.method.is_online() || is_noisy_feedback(r),
            ));
            c.extend(compare(format!("{}, ablation: full − ThriftyDAgger", env_label(e)), &abl, e, (full, thrifty), |_| true));
            c.extend(compare(format!("{}, ablation: full − BC", env_label(e)), &abl, e, (full, bc), |_| true));
            let mut ctx: Vec<String> = expert_line(&all, e, &[thrifty, full], "noise grid + ablation")
                .into_iter()
                .collect();
            ctx.extend(other_arms(&abl, e, &[Method::Full, Method::Oracle]));
            (c, ctx)
        },
    )
}

/// The runs' config without its feedback noise: pairs one method, demo level and seed across
/// feedback levels.
fn key_but_feedback(r: &RunResult) -> String {
    let mut c = r.config.clone();
    c.feedback_noise = crate::noise::NoiseSpec::CLEAN.into();
    config_hash(&c)
}

/// The runs' config without its demo noise.
fn key_but_demo(r: &RunResult) -> String {
    let mut c = r.config.clone();
    c.demo_noise = crate::noise::NoiseSpec::CLEAN.into();
    config_hash(&c)
}

/// H2: feedback noise hurts more than demo noise (noise grid, online methods pooled): the paired
/// success drop from the cleanest to the noisiest feedback level (same method, demo level and seed)
/// exceeds the paired drop from the cleanest to the noisiest demo level (same method, feedback level
/// and seed).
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
            let sub: Vec<RunResult> = runs.iter().filter(|r| r.config.env == e).cloned().collect();
            let fb = tables::distinct(&sub, |r| NoiseKey(r.config.feedback_noise));
            let dm = tables::distinct(&sub, |r| NoiseKey(r.config.demo_noise));
            let (Some(&f0), Some(&f1), Some(&d0), Some(&d1)) = (fb.first(), fb.last(), dm.first(), dm.last()) else {
                return (vec![], vec![]);
            };
            if fb.len() < 2 || dm.len() < 2 {
                return (vec![], vec!["needs at least two feedback and two demo noise levels".into()]);
            }
            let drop_fb = paired_values(
                &sub,
                |r| NoiseKey(r.config.feedback_noise) == f0,
                |r| NoiseKey(r.config.feedback_noise) == f1,
                key_but_feedback,
                succ,
            );
            let drop_dm = paired_values(
                &sub,
                |r| NoiseKey(r.config.demo_noise) == d0,
                |r| NoiseKey(r.config.demo_noise) == d1,
                key_but_demo,
                succ,
            );
            let mut comps = Vec::new();
            if let Some(diff) = bootstrap(&[&drop_fb, &drop_dm], |m| m[0] - m[1], RESAMPLES, SEED) {
                comps.push(Comparison {
                    means: None,
                    label: format!(
                        "{}, noise grid, online methods: (paired success drop feedback {} → {}) − (paired drop demo {} → {}); \
                         the two sets of pairs resampled independently",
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
            for (what, v, a, b) in [("feedback", &drop_fb, f0, f1), ("demo", &drop_dm, d0, d1)] {
                if let Some(s) = super::stats::summarize(v) {
                    ctx.push(format!("{}: paired drop with {what} noise {} → {}: {}", env_label(e), a.short(), b.short(), pts(&s)));
                }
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
            let sim = arm(Method::SimilarityOnly);
            let mut c = Vec::new();
            c.extend(compare(format!("{}, ablation: full − similarity only", env_label(e)), runs, e, (arm(Method::Full), sim), |_| true));
            c.extend(compare(format!("{}, ablation: no requery − similarity only", env_label(e)), runs, e, (arm(Method::NoRequery), sim), |_| true));
            let mut ctx: Vec<String> = compare(format!("{}, ablation: similarity only − ThriftyDAgger", env_label(e)), runs, e, (sim, arm(Method::Thrifty)), |_| true)
                .map(|c| format!("{}: {}", c.label, pts(&c.diff)))
                .into_iter()
                .collect();
            // The same comparisons with the paper's rule.
            let with_paper = |m: Method| Arm { rule: Some(RuleFamily::Paper), ..arm(m) };
            for m in [Method::Full, Method::NoRequery] {
                if let Some(c) = compare(
                    format!("{}, ablation, paper rule: {} − similarity only", env_label(e), m.name()),
                    runs, e, (with_paper(m), with_paper(Method::SimilarityOnly)), |_| true,
                ) {
                    ctx.push(format!("{}: {}", c.label, pts(&c.diff)));
                }
            }
            (c, ctx)
        },
    )
}

/// H4: more demos help every method (most vs fewest demos, paired by seed), and full beats
/// ThriftyDAgger at every demo count (demo-count sweep, paired).
pub fn h4(inputs: &Inputs<'_>) -> Verdict {
    let dc = inputs.runs(ExperimentKind::DemoCount);
    verdict(
        "H4",
        "More bootstrap demonstrations improve performance, but Consistency-IL should remain better than ThriftyDAgger across demo counts.",
        &dc,
        |runs, e| {
            let sub: Vec<RunResult> = runs.iter().filter(|r| r.config.env == e).cloned().collect();
            let counts = tables::distinct(&sub, |r| r.config.demos);
            let arms = tables::arms(&sub);
            let mut c = Vec::new();
            fn key_but_demos(r: &RunResult) -> String {
                let mut c = r.config.clone();
                c.demos = 0;
                config_hash(&c)
            }
            if let (Some(&lo), Some(&hi)) = (counts.first(), counts.last()) {
                if hi > lo {
                    for &a in &arms {
                        if let Some(diff) = paired(
                            &sub,
                            |r| a.matches(r) && r.config.demos == hi,
                            |r| a.matches(r) && r.config.demos == lo,
                            key_but_demos,
                            succ,
                        ) {
                            let mean = |d: usize| {
                                mean_of(&values(&sub, |r| a.matches(r) && r.config.demos == d, succ))
                                    .unwrap_or(0.0)
                            };
                            c.push(Comparison {
                                means: Some((mean(hi), mean(lo))),
                                label: format!("{}, {}: success at {hi} demos − at {lo} (same seed)", env_label(e), a.label()),
                                diff,
                            });
                        }
                    }
                }
            }
            for &d in &counts {
                c.extend(compare(
                    format!("{}, {d} demo{}: full − ThriftyDAgger", env_label(e), if d == 1 { "" } else { "s" }),
                    &sub, e, (arm(Method::Full), arm(Method::Thrifty)), |r| r.config.demos == d,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn comparison(mean: f64, lo: f64, means: Option<(f64, f64)>) -> Comparison {
        Comparison {
            label: "x".into(),
            diff: Summary {
                mean,
                lo,
                hi: mean.max(lo) + 0.1,
                n: 10,
            },
            means,
        }
    }

    #[test]
    fn comparisons_with_both_arms_at_the_floor_are_not_judged() {
        let floor = comparison(0.0, 0.0, Some((0.0, 0.01)));
        let worse = comparison(-0.1, -0.2, Some((0.5, 0.6)));
        let better = comparison(0.1, 0.05, Some((0.6, 0.5)));
        assert!(floor.at_floor());
        assert!(!worse.at_floor());
        assert_eq!(judge(&[]), VerdictKind::NoData);
        assert_eq!(judge(std::slice::from_ref(&floor)), VerdictKind::NoSignal);
        assert_eq!(judge(&[floor.clone(), better]), VerdictKind::Supported);
        assert_eq!(judge(&[floor.clone(), worse]), VerdictKind::NotSupported);
        // One arm off the floor is a signal: a 0 difference there counts against the hypothesis.
        let one_off = comparison(0.0, 0.0, Some((0.2, 0.2)));
        assert_eq!(judge(&[floor, one_off]), VerdictKind::NotSupported);
        // A difference of differences (no arm means) is always judged.
        assert_eq!(
            judge(&[comparison(0.0, -0.1, None)]),
            VerdictKind::NotSupported
        );
    }
}
