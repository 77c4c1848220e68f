//! Tables laid out like the paper's Tables 2–5, plus the filter's label-quality table.
//!
//! Every cell is a [`Summary`]: mean over runs, 95% bootstrap interval and n. Success rates are
//! shown in percent.

pub use super::arms::*;
pub use super::table::*;

use super::arms::snake;
use super::paper;
use super::stats::{summarize, Summary};
use crate::env::EnvKind;
use crate::run::{NoiseSemantics, RunResult};

fn col(name: String, key: String, metric: Metric) -> Column {
    Column { name, key, metric }
}

/// Table 2 per environment (Panda first): success, its paired difference to ThriftyDAgger under
/// the same semantics, return, expert steps and share per arm, with the paper's success.
pub fn ablation(runs: &[RunResult]) -> Vec<Table> {
    let mut envs = distinct(runs, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    envs.iter()
        .map(|&e| {
            let sub: Vec<RunResult> = runs.iter().filter(|r| r.config.env == e).cloned().collect();
            let arms = arms(&sub);
            let columns = vec![
                col("Success".into(), "success_pct".into(), Metric::Success),
                col(
                    "Δ success vs ThriftyDAgger (paired)".into(),
                    "delta_vs_thrifty_pts".into(),
                    Metric::Points,
                ),
                col("Return".into(), "return".into(), Metric::Return),
                col("Expert steps".into(), "expert_steps".into(), Metric::Count),
                col("Expert share".into(), "expert_share_pct".into(), Metric::Share),
                col("Paper success".into(), "paper_success_pct".into(), Metric::Success),
            ];
            let cells = arms
                .iter()
                .map(|&arm| {
                    let keep = |r: &RunResult| arm.matches(r);
                    vec![
                        cell(&sub, keep, success),
                        delta_vs_baseline(&sub, arm, |_| true),
                        cell(&sub, keep, ret),
                        cell(&sub, keep, expert_steps),
                        cell(&sub, keep, expert_share),
                        paper::ablation(e, arm).map(Summary::published),
                    ]
                })
                .collect();
            Table {
                id: format!("table2_ablation_{}", e.name()),
                title: format!(
                    "Table 2 ({}): ablation (success = robot-only evaluation success after training)",
                    env_label(e)
                ),
                notes: vec![PAIRED_NOTE.into()],
                row_header: "Method".into(),
                rows: arms.iter().map(|a| a.label()).collect(),
                columns,
                cells,
            }
        })
        .collect()
}

/// How the tables' paired differences are made.
pub const PAIRED_NOTE: &str = "Δ: mean over seeds (and cells) of the paired difference to \
    ThriftyDAgger under the same noise semantics; runs are paired when everything but the method \
    and rule is equal (same seed: same demos, initial policy and evaluation layouts); 95% bootstrap \
    interval over pairs, n = pairs. Paper: the paper's published value (no interval).";

/// The paired difference of `arm` to its baseline over the runs matching `keep` (none for the
/// baseline itself and for offline arms).
fn delta_vs_baseline(
    runs: &[RunResult],
    arm: Arm,
    keep: impl Fn(&RunResult) -> bool + Copy,
) -> Option<Summary> {
    if !arm.method.is_online() || arm == arm.baseline() {
        return None;
    }
    let base = arm.baseline();
    paired(
        runs,
        |r| arm.matches(r) && keep(r),
        |r| base.matches(r) && keep(r),
        pair_key,
        success,
    )
}

/// An arm's short name within a table of one semantics: the method and a rule other than the
/// default (`Full (auto)`, `Full (paper)`), so two rules of one method get two column names.
fn rule_short(a: Arm) -> String {
    a.short().trim_end_matches(", rec.").to_string()
}

/// Rows keyed by feedback noise, for the online arms of one semantics: success per arm, paired
/// differences to ThriftyDAgger, expert share and return per arm, and the paper's success.
#[allow(clippy::too_many_arguments)]
fn by_feedback(
    runs: &[RunResult],
    env: EnvKind,
    semantics: NoiseSemantics,
    id: String,
    title: String,
    note: &str,
    published: impl Fn(Arm, NoiseKey) -> Option<f64>,
) -> Table {
    let env_runs: Vec<RunResult> = runs
        .iter()
        .filter(|r| {
            r.config.env == env && r.config.method.is_online() && Arm::of(r).semantics == semantics
        })
        .cloned()
        .collect();
    let arms = arms(&env_runs);
    let levels = distinct(&env_runs, |r| NoiseKey(r.config.feedback_noise));
    let mut columns = Vec::new();
    for &a in &arms {
        columns.push(col(
            format!("{} success", a.label()),
            format!("{}_success_pct", a.key()),
            Metric::Success,
        ));
    }
    let compared: Vec<Arm> = arms
        .iter()
        .copied()
        .filter(|a| *a != a.baseline())
        .collect();
    for &a in &compared {
        columns.push(col(
            format!("Δ {} − ThriftyDAgger", rule_short(a)),
            format!("{}_delta_pts", a.key()),
            Metric::Points,
        ));
    }
    for &a in &arms {
        columns.push(col(
            format!("{} expert share", rule_short(a)),
            format!("{}_expert_share_pct", a.key()),
            Metric::Share,
        ));
    }
    for &a in &arms {
        columns.push(col(
            format!("{} return", rule_short(a)),
            format!("{}_return", a.key()),
            Metric::Return,
        ));
    }
    let with_paper: Vec<Arm> = arms
        .iter()
        .copied()
        .filter(|&a| levels.iter().any(|&l| published(a, l).is_some()))
        .collect();
    for &a in &with_paper {
        columns.push(col(
            format!("Paper {}", method_short(a.method)),
            format!("{}_paper_success_pct", a.key()),
            Metric::Success,
        ));
    }
    let cells = levels
        .iter()
        .map(|&lv| {
            let at = move |r: &RunResult| NoiseKey(r.config.feedback_noise) == lv;
            let mut row = Vec::new();
            for &a in &arms {
                row.push(cell(&env_runs, |r| a.matches(r) && at(r), success));
            }
            for &a in &compared {
                row.push(delta_vs_baseline(&env_runs, a, at));
            }
            for &a in &arms {
                row.push(cell(&env_runs, |r| a.matches(r) && at(r), expert_share));
            }
            for &a in &arms {
                row.push(cell(&env_runs, |r| a.matches(r) && at(r), ret));
            }
            for &a in &with_paper {
                row.push(published(a, lv).map(Summary::published));
            }
            row
        })
        .collect();
    let mut notes = Vec::new();
    if !note.is_empty() {
        notes.push(note.to_string());
    }
    notes.push(PAIRED_NOTE.into());
    Table {
        id,
        title,
        notes,
        row_header: "Feedback noise".into(),
        rows: levels.iter().map(|l| l.label()).collect(),
        columns,
        cells,
    }
}

fn semantics_suffix(all: &[NoiseSemantics], s: NoiseSemantics) -> (String, String) {
    if all.len() > 1 || s != NoiseSemantics::default() {
        (format!("_{}", s.name()), format!(", {} noise", s.name()))
    } else {
        (String::new(), String::new())
    }
}

fn online_semantics(runs: &[RunResult]) -> Vec<NoiseSemantics> {
    distinct(runs, |r| Arm::of(r).semantics)
}

/// One [`by_feedback`] table per environment (Panda first) and noise semantics: ids
/// `<stem>_<env>[_<semantics>]`, titles `<name> (<env>[, <semantics> noise])<rest>`.
fn feedback_tables(
    runs: &[RunResult],
    (stem, name, rest): (&str, &str, &str),
    note: &str,
    published: fn(EnvKind, Arm, NoiseKey) -> Option<f64>,
) -> Vec<Table> {
    let mut envs = distinct(runs, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    let sems = online_semantics(runs);
    let mut tables = Vec::new();
    for &e in &envs {
        for &sem in &sems {
            let (id, title) = semantics_suffix(&sems, sem);
            tables.push(by_feedback(
                runs,
                e,
                sem,
                format!("{stem}_{}{id}", e.name()),
                format!("{name} ({}{title}){rest}", env_label(e)),
                note,
                |a, l| published(e, a, l),
            ));
        }
    }
    tables
}

/// Table 3 (per environment, Panda first) and the full success grids.
pub fn noise_grid(runs: &[RunResult]) -> Vec<Table> {
    let mut envs = distinct(runs, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    let mut tables = feedback_tables(
        runs,
        (
            "table3_noise_grid",
            "Table 3",
            ": success and return by feedback noise, averaged over demo-noise levels",
        ),
        "Each cell pools every demo-noise level of the grid (n = levels × seeds).",
        paper::noise_grid,
    );
    for &e in &envs {
        for a in arms(runs) {
            let sub: Vec<RunResult> = runs
                .iter()
                .filter(|r| r.config.env == e && a.matches(r))
                .cloned()
                .collect();
            if sub.is_empty() {
                continue;
            }
            let demo_levels = distinct(&sub, |r| NoiseKey(r.config.demo_noise));
            let fb_levels = distinct(&sub, |r| NoiseKey(r.config.feedback_noise));
            let columns = fb_levels
                .iter()
                .map(|l| {
                    col(
                        format!("feedback {}", l.short()),
                        format!("feedback_{}_success_pct", snake(&l.short())),
                        Metric::Success,
                    )
                })
                .collect();
            let cells = demo_levels
                .iter()
                .map(|&d| {
                    fb_levels
                        .iter()
                        .map(|&f| {
                            cell(
                                &sub,
                                |r| {
                                    NoiseKey(r.config.demo_noise) == d
                                        && NoiseKey(r.config.feedback_noise) == f
                                },
                                success,
                            )
                        })
                        .collect()
                })
                .collect();
            tables.push(Table {
                id: format!("table3_grid_{}_{}", e.name(), a.key()),
                title: format!(
                    "Noise grid ({}, {}): success by demo noise (rows) × feedback noise",
                    env_label(e),
                    a.label()
                ),
                notes: vec![],
                row_header: "Demo noise".into(),
                rows: demo_levels.iter().map(|l| l.label()).collect(),
                columns,
                cells,
            });
        }
    }
    tables
}

/// Whether a frequency experiment sweeps the human-like error models rather than the Gaussian
/// probability p: some feedback noise is not Gaussian (its keys are then categories, not levels).
pub fn model_sweep(runs: &[RunResult]) -> bool {
    runs.iter()
        .any(|r| r.config.feedback_noise.gaussian().is_none())
}

/// Table 4 per environment (Panda first) and noise semantics (titled and with rows headed by error
/// model for a [`model_sweep`]).
pub fn frequency(runs: &[RunResult]) -> Vec<Table> {
    let models = model_sweep(runs);
    let rest = if models {
        ": success by feedback error model"
    } else {
        ": feedback-noise probability sweep"
    };
    let mut tables = feedback_tables(
        runs,
        ("table4_frequency", "Table 4", rest),
        "",
        paper::frequency,
    );
    if models {
        for t in &mut tables {
            t.row_header = "Feedback error model".into();
        }
    }
    tables
}

/// Table 5 per environment (Panda first): success (with the paper's rows), the paired difference
/// to ThriftyDAgger, expert share and return, each by demo count.
pub fn demo_count(runs: &[RunResult]) -> Vec<Table> {
    let mut envs = distinct(runs, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    let mut tables = Vec::new();
    for &e in &envs {
        let sub: Vec<RunResult> = runs.iter().filter(|r| r.config.env == e).cloned().collect();
        let arms = arms(&sub);
        let counts = distinct(&sub, |r| r.config.demos);
        let columns = |what: &str, suffix: &str, metric: Metric| -> Vec<Column> {
            counts
                .iter()
                .map(|&d| {
                    let name = if d == 1 {
                        "1 demo".to_string()
                    } else {
                        format!("{d} demos")
                    };
                    col(name, format!("demos_{d}_{what}{suffix}"), metric)
                })
                .collect()
        };
        type Get = fn(&RunResult) -> f64;
        let views: [(&str, &str, Metric, Get); 3] = [
            ("success", "_pct", Metric::Success, success),
            ("expert_share", "_pct", Metric::Share, expert_share),
            ("return", "", Metric::Return, ret),
        ];
        for (what, suffix, metric, f) in views {
            let mut rows: Vec<String> = arms.iter().map(|a| a.label()).collect();
            let mut cells: Vec<Vec<Option<Summary>>> = arms
                .iter()
                .map(|&a| {
                    counts
                        .iter()
                        .map(|&d| cell(&sub, |r| a.matches(r) && r.config.demos == d, f))
                        .collect()
                })
                .collect();
            let mut notes = vec![];
            if what == "success" {
                for &a in &arms {
                    let published: Vec<Option<Summary>> = counts
                        .iter()
                        .map(|&d| paper::demo_count(e, a, d).map(Summary::published))
                        .collect();
                    if published.iter().any(Option::is_some) {
                        rows.push(format!("Paper: {}", method_label(a.method)));
                        cells.push(published);
                    }
                }
                for &a in arms
                    .iter()
                    .filter(|a| a.method.is_online() && **a != a.baseline())
                {
                    rows.push(format!(
                        "Δ {} − ThriftyDAgger (paired; percentage points)",
                        a.label()
                    ));
                    cells.push(
                        counts
                            .iter()
                            .map(|&d| delta_vs_baseline(&sub, a, |r| r.config.demos == d))
                            .collect(),
                    );
                }
                notes.push(PAIRED_NOTE.into());
            }
            tables.push(Table {
                id: format!("table5_demo_count_{}_{}", e.name(), what),
                title: format!(
                    "Table 5 ({}): {} by number of bootstrap demonstrations",
                    env_label(e),
                    what.replace('_', " ")
                ),
                notes,
                row_header: "Method".into(),
                rows,
                columns: columns(what, suffix, metric),
                cells,
            });
        }
    }
    tables
}

/// The filter's label-quality table: per environment, arm and feedback noise, how well the
/// admitted online labels match the clean expert actions (the `labels.online` metrics of each run)
/// and the filter's block decisions; means per run.
pub fn label_quality(experiment: &str, runs: &[RunResult]) -> Table {
    type Getter = fn(&RunResult) -> Option<f64>;
    let metrics: [(&str, &str, Metric, Getter); 14] = [
        (
            "Detection precision",
            "detection_precision",
            Metric::Share,
            |r| r.labels.online.detection_precision,
        ),
        ("Detection recall", "detection_recall", Metric::Share, |r| {
            r.labels.online.detection_recall
        }),
        (
            "Recall, any change",
            "detection_recall_any",
            Metric::Share,
            |r| r.labels.online.detection_recall_any,
        ),
        (
            "Online error, raw",
            "online_error_raw",
            Metric::Error,
            |r| r.labels.online.online_error_raw,
        ),
        (
            "Online error, admitted",
            "online_error_admitted",
            Metric::Error,
            |r| r.labels.online.online_error_admitted,
        ),
        (
            "Admitted / raw",
            "admitted_over_raw",
            Metric::Ratio,
            admitted_over_raw,
        ),
        (
            "Clean labels altered",
            "clean_labels_altered",
            Metric::Share,
            |r| r.labels.online.clean_labels_altered,
        ),
        ("Admitted share", "admitted_share", Metric::Share, |r| {
            r.labels.online.admitted_share
        }),
        ("Expert steps", "expert_steps", Metric::Count, |r| {
            Some(r.expert_steps as f64)
        }),
        ("Expert share", "expert_share", Metric::Share, |r| {
            Some(r.expert_share)
        }),
        ("Blocks kept", "blocks_kept", Metric::Count, |r| {
            Some(r.filter.kept as f64)
        }),
        ("Blocks corrected", "blocks_corrected", Metric::Count, |r| {
            Some(r.filter.corrected as f64)
        }),
        ("Blocks requeried", "blocks_requeried", Metric::Count, |r| {
            Some(r.filter.requeried as f64)
        }),
        ("Blocks discarded", "blocks_discarded", Metric::Count, |r| {
            Some(r.filter.discarded as f64)
        }),
    ];
    let online: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.method.is_online())
        .cloned()
        .collect();
    // A demo-count sweep gets a row per demo count; elsewhere the demo count is fixed.
    let many_demos = distinct(&online, |r| r.config.demos).len() > 1;
    let demos_of = |r: &RunResult| if many_demos { r.config.demos } else { 0 };
    let rows_of = distinct(&online, |r| {
        (
            r.config.env,
            Arm::of(r),
            NoiseKey(r.config.feedback_noise),
            demos_of(r),
        )
    });
    let cells = rows_of
        .iter()
        .map(|&(e, a, f, d)| {
            metrics
                .iter()
                .map(|(_, _, _, get)| {
                    let v: Vec<f64> = online
                        .iter()
                        .filter(|r| {
                            r.config.env == e
                                && a.matches(r)
                                && NoiseKey(r.config.feedback_noise) == f
                                && demos_of(r) == d
                        })
                        .filter_map(get)
                        .collect();
                    summarize(&v)
                })
                .collect()
        })
        .collect();
    Table {
        id: format!("label_quality_{}", snake(experiment)),
        title: format!("Label quality of the online labels ({experiment})"),
        notes: vec![
            "Per run, over its online expert labels: a label is corrupted when the noise moved it by more than \
             δ = 0.1·√A (A action dimensions) and flagged when the filter corrected, substituted or discarded it. \
             Precision = corrupted share of the flagged labels, recall = flagged share of the corrupted ones (any \
             change: of every label the noise changed at all). Online error: mean ‖label − clean expert action‖₂, \
             raw over every online label, admitted over those in the final buffer; admitted / raw is taken per run. \
             Clean labels altered: share of uncorrupted labels changed or dropped. Expert share: expert steps over \
             all environment steps. Rows pool demo-noise levels and seeds (and have one row per demo count \
             when the experiment varies it)."
                .into(),
        ],
        row_header: if many_demos {
            "Env / method / feedback noise / demos".into()
        } else {
            "Env / method / feedback noise".into()
        },
        rows: rows_of
            .iter()
            .map(|&(e, a, f, d)| {
                let row = format!("{} / {} / {}", env_label(e), a.label(), f.short());
                if many_demos {
                    format!("{row} / {d} demo{}", if d == 1 { "" } else { "s" })
                } else {
                    row
                }
            })
            .collect(),
        columns: metrics.iter().map(|&(n, k, m, _)| col(n.into(), k.into(), m)).collect(),
        cells,
    }
}

/// Admitted over raw online label error of a run (`None` when either is missing or raw is 0).
pub fn admitted_over_raw(r: &RunResult) -> Option<f64> {
    let o = &r.labels.online;
    match (o.online_error_admitted, o.online_error_raw) {
        (Some(a), Some(raw)) if raw > 0.0 => Some(a / raw),
        _ => None,
    }
}

/// A row of the headroom table: the cell's demo count, demo noise and feedback noise.
type HeadroomRow = (usize, NoiseKey, NoiseKey);

fn headroom_row(r: &RunResult) -> HeadroomRow {
    (
        r.config.demos,
        NoiseKey(r.config.demo_noise),
        NoiseKey(r.config.feedback_noise),
    )
}

/// The paired differences behind one headroom table: one environment and noise semantics.
#[derive(Debug, Clone)]
pub struct HeadroomPanel {
    /// The environment.
    pub env: EnvKind,
    /// The noise semantics.
    pub semantics: NoiseSemantics,
    /// Row labels (the feedback noise; demo noise and count where the experiment varies them).
    pub rows: Vec<String>,
    /// The oracle's paired difference to ThriftyDAgger per row.
    pub headroom: Vec<Option<Summary>>,
    /// Every other online arm with its paired difference to ThriftyDAgger per row.
    pub arms: Vec<(Arm, Vec<Option<Summary>>)>,
}

/// The headroom panels of `runs` (Panda first, then by semantics): only environment and
/// semantics pairs with both ThriftyDAgger and the oracle.
pub fn headroom_panels(runs: &[RunResult]) -> Vec<HeadroomPanel> {
    use crate::run::Method;
    let online: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.method.is_online())
        .cloned()
        .collect();
    let mut envs = distinct(&online, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    let mut panels = Vec::new();
    for &env in &envs {
        for semantics in online_semantics(&online) {
            let sub: Vec<RunResult> = online
                .iter()
                .filter(|r| r.config.env == env && Arm::of(r).semantics == semantics)
                .cloned()
                .collect();
            let all = arms(&sub);
            let Some(&oracle) = all.iter().find(|a| a.method == Method::Oracle) else {
                continue;
            };
            if !all.iter().any(|a| a.method == Method::Thrifty) {
                continue;
            }
            let rows = distinct(&sub, headroom_row);
            let vary = |f: fn(&HeadroomRow) -> String| {
                let mut v: Vec<String> = rows.iter().map(f).collect();
                v.dedup();
                v.len() > 1
            };
            let (vary_demos, vary_demo_noise) = (vary(|r| r.0.to_string()), vary(|r| r.1.label()));
            let row_name = |r: &HeadroomRow| {
                let mut s = r.2.label();
                if vary_demo_noise {
                    s = format!("{s}; demo noise {}", r.1.short());
                }
                if vary_demos {
                    s = format!("{s}; {} demos", r.0);
                }
                s
            };
            let deltas = |a: Arm| -> Vec<Option<Summary>> {
                rows.iter()
                    .map(|&row| delta_vs_baseline(&sub, a, move |r| headroom_row(r) == row))
                    .collect()
            };
            panels.push(HeadroomPanel {
                env,
                semantics,
                rows: rows.iter().map(row_name).collect(),
                headroom: deltas(oracle),
                arms: all
                    .iter()
                    .copied()
                    .filter(|a| !matches!(a.method, Method::Thrifty | Method::Oracle))
                    .map(|a| (a, deltas(a)))
                    .collect(),
            });
        }
    }
    panels
}

/// The oracle's headroom over ThriftyDAgger, per environment (Panda first) and noise semantics,
/// and how much of it each other online method captures ([`headroom_panels`]): one row per cell
/// (feedback noise, and demo count and demo noise where the experiment varies them), columns the
/// headroom (the oracle's paired difference to ThriftyDAgger), then per method its paired
/// difference and its share of the headroom (mean difference / mean headroom, shown only where
/// the headroom's interval excludes 0). Only for experiments with both ThriftyDAgger and the
/// oracle. Ids `headroom_<experiment>_<env>[_<semantics>]`.
pub fn headroom(experiment: &str, runs: &[RunResult]) -> Vec<Table> {
    let online: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.method.is_online())
        .cloned()
        .collect();
    let sems = online_semantics(&online);
    headroom_panels(runs)
        .into_iter()
        .map(|p| {
            let mut columns = vec![col(
                "Headroom: oracle − ThriftyDAgger".into(),
                "headroom_pts".into(),
                Metric::Points,
            )];
            for (a, _) in &p.arms {
                columns.push(col(
                    format!("Δ {}", a.short()),
                    format!("{}_delta_pts", a.key()),
                    Metric::Points,
                ));
                columns.push(col(
                    format!("{} share of headroom", a.short()),
                    format!("{}_share_of_headroom_pct", a.key()),
                    Metric::Share,
                ));
            }
            let cells = (0..p.rows.len())
                .map(|i| {
                    let head = p.headroom[i];
                    let mut out = vec![head];
                    for (_, d) in &p.arms {
                        let share = match (d[i], head) {
                            (Some(d), Some(h)) if h.lo > 0.0 => {
                                Some(Summary::published(d.mean / h.mean))
                            }
                            _ => None,
                        };
                        out.push(d[i]);
                        out.push(share);
                    }
                    out
                })
                .collect();
            let (id, title) = semantics_suffix(&sems, p.semantics);
            Table {
                id: format!("headroom_{}_{}{id}", snake(experiment), p.env.name()),
                title: format!(
                    "Headroom captured ({}{title}): the oracle's gain over ThriftyDAgger and each method's share of it",
                    env_label(p.env)
                ),
                notes: vec![
                    PAIRED_NOTE.into(),
                    "Share of headroom: the method's mean paired difference over the oracle's \
                     (no interval), shown only where the oracle's interval excludes 0; 100% is \
                     all of it, below 0 worse than ThriftyDAgger."
                        .into(),
                ],
                row_header: "Feedback noise".into(),
                rows: p.rows,
                columns,
                cells,
            }
        })
        .collect()
}
