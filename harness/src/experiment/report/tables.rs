//! Tables laid out like the paper's Tables 2–5, plus the filter's label-quality table.
//!
//! Every cell is a [`Summary`]: mean over runs, 95% bootstrap interval and n. Success rates are
//! shown in percent.

use super::stats::{summarize, Summary};
use crate::env::EnvKind;
use crate::noise::{NoiseLevel, NoiseSpec};
use crate::run::{Method, RunResult};
use std::cmp::Ordering;
use std::fmt::Write as _;

/// How a column's values are shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// A rate in [0, 1], shown in percent with one decimal.
    Success,
    /// A return, one decimal.
    Return,
    /// A count or other quantity, one decimal.
    Count,
    /// A label error (action distance), three decimals.
    Error,
}

impl Metric {
    /// Formats a value of this metric (success in percent).
    pub fn format(self, v: f64) -> String {
        let v = v + 0.0; // −0.0 prints as 0.0
        match self {
            Metric::Success => format!("{:.1}", 100.0 * v),
            Metric::Return | Metric::Count => format!("{v:.1}"),
            Metric::Error => format!("{v:.3}"),
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Metric::Success => "%",
            _ => "",
        }
    }

    fn scale(self) -> f64 {
        match self {
            Metric::Success => 100.0,
            _ => 1.0,
        }
    }
}

/// Formats a summary as `mean [lo, hi] (n=..)`.
pub fn format_cell(s: &Summary, metric: Metric) -> String {
    format!(
        "{}{} [{}, {}] (n={})",
        metric.format(s.mean),
        metric.unit(),
        metric.format(s.lo),
        metric.format(s.hi),
        s.n
    )
}

/// One column of a table.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Header text.
    pub name: String,
    /// CSV key (snake case); the CSV has `<key>_mean`, `<key>_lo`, `<key>_hi`, `<key>_n`.
    pub key: String,
    /// How values are shown.
    pub metric: Metric,
}

/// A table of summaries.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// File stem of the CSV (`<id>.csv`).
    pub id: String,
    /// Title shown above the markdown table.
    pub title: String,
    /// Notes shown below it.
    pub notes: Vec<String>,
    /// Header of the row-label column.
    pub row_header: String,
    /// Row labels.
    pub rows: Vec<String>,
    /// Columns.
    pub columns: Vec<Column>,
    /// `cells[row][column]`; `None` where no run exists.
    pub cells: Vec<Vec<Option<Summary>>>,
}

impl Table {
    /// The table in GitHub markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("#### {}\n\n| {} |", self.title, self.row_header);
        for c in &self.columns {
            let _ = write!(s, " {} |", c.name);
        }
        s.push_str("\n|---|");
        for _ in &self.columns {
            s.push_str("---|");
        }
        s.push('\n');
        for (label, row) in self.rows.iter().zip(&self.cells) {
            let _ = write!(s, "| {label} |");
            for (c, cell) in self.columns.iter().zip(row) {
                match cell {
                    Some(v) => {
                        let _ = write!(s, " {} |", format_cell(v, c.metric));
                    }
                    None => s.push_str(" — |"),
                }
            }
            s.push('\n');
        }
        for n in &self.notes {
            let _ = write!(s, "\n{n}\n");
        }
        s
    }

    /// The table as CSV (success in percent; empty fields where no run exists).
    pub fn to_csv(&self) -> String {
        let mut s = csv_field(&self.row_header);
        for c in &self.columns {
            let _ = write!(s, ",{0}_mean,{0}_lo,{0}_hi,{0}_n", c.key);
        }
        s.push('\n');
        for (label, row) in self.rows.iter().zip(&self.cells) {
            s.push_str(&csv_field(label));
            for (c, cell) in self.columns.iter().zip(row) {
                match cell {
                    Some(v) => {
                        let k = c.metric.scale();
                        let _ = write!(s, ",{},{},{},{}", k * v.mean, k * v.lo, k * v.hi, v.n);
                    }
                    None => s.push_str(",,,,0"),
                }
            }
            s.push('\n');
        }
        s
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The paper's name of a method.
pub fn method_label(m: Method) -> &'static str {
    match m {
        Method::Bc => "BC",
        Method::Thrifty => "ThriftyDAgger",
        Method::SimilarityOnly => "Consistency-IL similarity only",
        Method::NoRequery => "Consistency-IL no requery",
        Method::Full => "Consistency-IL full",
        Method::Oracle => "Oracle (clean labels)",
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
    }
}

/// The paper's name of an environment.
pub fn env_label(e: EnvKind) -> &'static str {
    match e {
        EnvKind::Lander => "Lunar",
        EnvKind::Panda => "Panda",
    }
}

/// A noise specification as an orderable key (σ, then p).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseKey(pub NoiseSpec);

impl NoiseKey {
    fn effective(self) -> (f32, f32) {
        // σ = 0 or p = 0 are the same (clean) process.
        if self.0.sigma == 0.0 || self.0.p == 0.0 {
            (0.0, 0.0)
        } else {
            (self.0.sigma, self.0.p)
        }
    }

    /// Human-readable label: a level name when it is one (`medium (σ=0.3)`), else `σ=…, p=…`.
    pub fn label(self) -> String {
        let (sigma, p) = self.effective();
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

    /// Short label (level name, or `p=…` / `σ=…,p=…`).
    pub fn short(self) -> String {
        let (sigma, p) = self.effective();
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
        let (a, b) = (self.effective(), other.effective());
        a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1))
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

fn col(name: String, key: String, metric: Metric) -> Column {
    Column { name, key, metric }
}

fn snake(s: &str) -> String {
    s.to_lowercase().replace([' ', '-'], "_")
}

/// Table 2: success and return per method and environment.
pub fn ablation(runs: &[RunResult]) -> Vec<Table> {
    let methods = distinct(runs, |r| r.config.method);
    let envs = distinct(runs, |r| r.config.env);
    let mut columns = Vec::new();
    for &e in &envs {
        columns.push(col(
            format!("{} success", env_label(e)),
            format!("{}_success_pct", e.name()),
            Metric::Success,
        ));
        columns.push(col(
            format!("{} return", env_label(e)),
            format!("{}_return", e.name()),
            Metric::Return,
        ));
    }
    let cells = methods
        .iter()
        .map(|&m| {
            envs.iter()
                .flat_map(|&e| {
                    let keep = move |r: &RunResult| r.config.method == m && r.config.env == e;
                    [cell(runs, keep, success), cell(runs, keep, ret)]
                })
                .collect()
        })
        .collect();
    vec![Table {
        id: "table2_ablation".into(),
        title: "Table 2: ablation (success = robot-only evaluation success rate after training)"
            .into(),
        notes: vec![],
        row_header: "Method".into(),
        rows: methods
            .iter()
            .map(|&m| method_label(m).to_string())
            .collect(),
        columns,
        cells,
    }]
}

/// Methods of `runs` other than BC (the online methods), in table order.
fn online_methods(runs: &[RunResult]) -> Vec<Method> {
    distinct(runs, |r| r.config.method)
        .into_iter()
        .filter(|m| m.is_online())
        .collect()
}

/// Rows keyed by feedback noise; columns success per online method, then return per method.
fn by_feedback(
    runs: &[RunResult],
    env: EnvKind,
    id: String,
    title: String,
    note: &str,
    row_header: &str,
) -> Table {
    let methods = online_methods(runs);
    let env_runs: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.env == env && r.config.method.is_online())
        .cloned()
        .collect();
    let levels = distinct(&env_runs, |r| NoiseKey(r.config.feedback_noise));
    let mut columns = Vec::new();
    for &m in &methods {
        columns.push(col(
            format!("{} success", method_label(m)),
            format!("{}_success_pct", snake(m.name())),
            Metric::Success,
        ));
    }
    for &m in &methods {
        columns.push(col(
            format!("{} return", method_label(m)),
            format!("{}_return", snake(m.name())),
            Metric::Return,
        ));
    }
    let cells = levels
        .iter()
        .map(|&lv| {
            let mut row = Vec::new();
            for metric in [success as fn(&RunResult) -> f64, ret] {
                for &m in &methods {
                    row.push(cell(
                        &env_runs,
                        |r| r.config.method == m && NoiseKey(r.config.feedback_noise) == lv,
                        metric,
                    ));
                }
            }
            row
        })
        .collect();
    let notes = if note.is_empty() {
        vec![]
    } else {
        vec![note.to_string()]
    };
    Table {
        id,
        title,
        notes,
        row_header: row_header.into(),
        rows: levels.iter().map(|l| l.label()).collect(),
        columns,
        cells,
    }
}

/// Table 3 (per environment, Panda first as in the paper) and the full success grids.
pub fn noise_grid(runs: &[RunResult]) -> Vec<Table> {
    let mut envs = distinct(runs, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    let mut tables = Vec::new();
    for &e in &envs {
        tables.push(by_feedback(
            runs,
            e,
            format!("table3_noise_grid_{}", e.name()),
            format!(
                "Table 3 ({}): success and return by feedback noise, averaged over demo-noise levels",
                env_label(e)
            ),
            "Each cell pools every demo-noise level of the grid (n = levels × seeds).",
            "Feedback noise",
        ));
    }
    for &e in &envs {
        for m in distinct(runs, |r| r.config.method) {
            let sub: Vec<RunResult> = runs
                .iter()
                .filter(|r| r.config.env == e && r.config.method == m)
                .cloned()
                .collect();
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
                id: format!("table3_grid_{}_{}", e.name(), snake(m.name())),
                title: format!(
                    "Noise grid ({}, {}): success by demo noise (rows) × feedback noise",
                    env_label(e),
                    method_label(m)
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

/// Table 4 per environment (Panda first).
pub fn frequency(runs: &[RunResult]) -> Vec<Table> {
    let mut envs = distinct(runs, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    envs.iter()
        .map(|&e| {
            by_feedback(
                runs,
                e,
                format!("table4_frequency_{}", e.name()),
                format!(
                    "Table 4 ({}): feedback-noise probability sweep",
                    env_label(e)
                ),
                "",
                "Feedback noise",
            )
        })
        .collect()
}

/// Table 5 per environment (Panda first): success by demo count, and return by demo count.
pub fn demo_count(runs: &[RunResult]) -> Vec<Table> {
    let mut envs = distinct(runs, |r| r.config.env);
    envs.sort_by_key(|e| *e != EnvKind::Panda);
    let mut tables = Vec::new();
    for &e in &envs {
        let sub: Vec<RunResult> = runs.iter().filter(|r| r.config.env == e).cloned().collect();
        let methods = distinct(&sub, |r| r.config.method);
        let counts = distinct(&sub, |r| r.config.demos);
        for (what, metric, f) in [
            ("success", Metric::Success, success as fn(&RunResult) -> f64),
            ("return", Metric::Return, ret),
        ] {
            let suffix = if metric == Metric::Success {
                "_pct"
            } else {
                ""
            };
            let columns = counts
                .iter()
                .map(|&d| {
                    let name = if d == 1 {
                        "1 demo".to_string()
                    } else {
                        format!("{d} demos")
                    };
                    col(name, format!("demos_{d}_{what}{suffix}"), metric)
                })
                .collect();
            let cells = methods
                .iter()
                .map(|&m| {
                    counts
                        .iter()
                        .map(|&d| cell(&sub, |r| r.config.method == m && r.config.demos == d, f))
                        .collect()
                })
                .collect();
            tables.push(Table {
                id: format!("table5_demo_count_{}_{}", e.name(), what),
                title: format!(
                    "Table 5 ({}): {what} by number of bootstrap demonstrations",
                    env_label(e)
                ),
                notes: vec![],
                row_header: "Method".into(),
                rows: methods
                    .iter()
                    .map(|&m| method_label(m).to_string())
                    .collect(),
                columns,
                cells,
            });
        }
    }
    tables
}

fn online_diagnostics(r: &RunResult) -> Option<&crate::run::Diagnostics> {
    r.diagnostics
        .as_ref()
        .filter(|_| r.config.method.is_online())
}

/// The filter's label-quality table: per environment and method, label error of the human buffer,
/// noisy labels admitted / corrected / discarded and the filter's block decisions (means per run).
pub fn label_quality(experiment: &str, runs: &[RunResult]) -> Table {
    type Getter = fn(&RunResult) -> Option<f64>;
    let metrics: [(&str, &str, Metric, Getter); 12] = [
        ("Label error", "label_error", Metric::Error, |r| {
            Some(r.labels.label_error_mean)
        }),
        (
            "Online error, raw",
            "online_error_raw",
            Metric::Error,
            |r| online_diagnostics(r).map(|d| d.raw_online_label_error_mean),
        ),
        (
            "Online error, admitted",
            "online_error_admitted",
            Metric::Error,
            |r| online_diagnostics(r).map(|d| d.online_label_error_mean),
        ),
        ("Noisy labels", "noisy_labels", Metric::Count, |r| {
            Some(r.labels.noisy_labels as f64)
        }),
        ("Noisy admitted", "noisy_admitted", Metric::Count, |r| {
            Some(r.labels.noisy_admitted as f64)
        }),
        ("Noisy corrected", "noisy_corrected", Metric::Count, |r| {
            Some(r.labels.noisy_corrected as f64)
        }),
        ("Noisy discarded", "noisy_discarded", Metric::Count, |r| {
            Some(r.labels.noisy_discarded as f64)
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
        ("Expert steps", "expert_steps", Metric::Count, |r| {
            Some(r.expert_steps as f64)
        }),
    ];
    let pairs = distinct(runs, |r| (r.config.env, r.config.method));
    let cells = pairs
        .iter()
        .map(|&(e, m)| {
            metrics
                .iter()
                .map(|(_, _, _, f)| {
                    let v: Vec<f64> = runs
                        .iter()
                        .filter(|r| r.config.env == e && r.config.method == m)
                        .filter_map(f)
                        .collect();
                    summarize(&v)
                })
                .collect()
        })
        .collect();
    Table {
        id: format!("label_quality_{}", snake(experiment)),
        title: format!("Label quality of the human buffer ({experiment}, all cells pooled)"),
        notes: vec![
            "Label error: mean ‖admitted action − clean expert action‖₂ over the final human buffer (demos and \
             online labels). Online error, raw: the same over every online expert label before filtering (what \
             ThriftyDAgger admits); admitted: over the online labels in the final buffer (from the run's \
             diagnostics; online methods only). Noisy-label counts are corrupted online labels; blocks are the \
             filter's decisions (zero for BC and ThriftyDAgger)."
                .into(),
        ],
        row_header: "Env / method".into(),
        rows: pairs
            .iter()
            .map(|&(e, m)| format!("{} / {}", env_label(e), method_label(m)))
            .collect(),
        columns: metrics.iter().map(|&(n, k, m, _)| col(n.into(), k.into(), m)).collect(),
        cells,
    }
}
