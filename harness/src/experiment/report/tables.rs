//! Tables laid out like the paper's Tables 2–5, plus the filter's label-quality table.
//!
//! Every cell is a [`Summary`]: mean over runs, 95% bootstrap interval and n. Success rates are
//! shown in percent.

use super::paper;
use super::stats::{summarize, Summary};
use crate::env::EnvKind;
use crate::experiment::runner::config_hash;
use crate::noise::{NoiseLevel, NoiseSpec};
use crate::run::{Method, NoiseSemantics, RuleFamily, RunResult};
use std::cmp::Ordering;
use std::collections::HashMap;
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
    /// A share in [0, 1] (precision, recall, expert share), in percent with one decimal.
    Share,
    /// A paired difference of success rates, in percentage points with a sign.
    Points,
    /// A ratio (admitted / raw label error), two decimals.
    Ratio,
}

impl Metric {
    /// Formats a value of this metric (success in percent).
    pub fn format(self, v: f64) -> String {
        let v = v + 0.0; // −0.0 prints as 0.0
        match self {
            Metric::Success | Metric::Share => format!("{:.1}", 100.0 * v + 0.0),
            Metric::Points => format!("{:+.1}", (1000.0 * v).round() / 10.0 + 0.0),
            Metric::Return | Metric::Count => format!("{v:.1}"),
            Metric::Error => format!("{v:.3}"),
            Metric::Ratio => format!("{v:.2}"),
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Metric::Success | Metric::Share => "%",
            Metric::Points => " pts",
            _ => "",
        }
    }

    fn scale(self) -> f64 {
        match self {
            Metric::Success | Metric::Share | Metric::Points => 100.0,
            _ => 1.0,
        }
    }
}

/// Formats a summary as `mean [lo, hi] (n=..)`; a published value ([`Summary::published`], n = 0)
/// as its value alone.
pub fn format_cell(s: &Summary, metric: Metric) -> String {
    if s.n == 0 {
        return format!("{}{}", metric.format(s.mean), metric.unit());
    }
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

impl Table {
    /// The table in long format, one line per cell: `table,row,column,mean,lo,hi,n` (success in
    /// percent; published values have n = 0 and no interval of their own; empty cells are left out).
    pub fn to_long_csv(&self) -> String {
        let mut s = String::from("table,row,column,mean,lo,hi,n\n");
        for (label, row) in self.rows.iter().zip(&self.cells) {
            for (c, cell) in self.columns.iter().zip(row) {
                if let Some(v) = cell {
                    let k = c.metric.scale();
                    let _ = writeln!(
                        s,
                        "{},{},{},{},{},{},{}",
                        csv_field(&self.id),
                        csv_field(label),
                        csv_field(&c.key),
                        k * v.mean,
                        k * v.lo,
                        k * v.hi,
                        v.n
                    );
                }
            }
        }
        s
    }
}

/// Quotes a CSV field when it holds a comma, quote or newline.
pub fn csv_field(s: &str) -> String {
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
    s.to_lowercase()
        .replace([' ', '-', '.'], "_")
        .replace(['(', ')', ','], "")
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
    c.feedback_noise = NoiseSpec::CLEAN;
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
            format!("Δ {} − ThriftyDAgger", method_short(a.method)),
            format!("{}_delta_pts", a.key()),
            Metric::Points,
        ));
    }
    for &a in &arms {
        columns.push(col(
            format!("{} expert share", method_short(a.method)),
            format!("{}_expert_share_pct", a.key()),
            Metric::Share,
        ));
    }
    for &a in &arms {
        columns.push(col(
            format!("{} return", method_short(a.method)),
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

/// Table 4 per environment (Panda first) and noise semantics.
pub fn frequency(runs: &[RunResult]) -> Vec<Table> {
    feedback_tables(
        runs,
        (
            "table4_frequency",
            "Table 4",
            ": feedback-noise probability sweep",
        ),
        "",
        paper::frequency,
    )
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
