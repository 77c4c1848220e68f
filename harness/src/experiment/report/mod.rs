//! `consistency-il report DIR`: tables, figures and hypothesis verdicts from the results under DIR.
//!
//! DIR holds one folder per experiment (`DIR/<name>/<hash>.json`, plus the `plan.json` manifest the
//! runner writes). Each folder's layout comes from its manifest, or from its name if it is one of
//! the four experiments; other folders are skipped. [`write_report`] writes, under the output
//! folder (default `DIR/report`):
//!
//! - `report.md`: coverage (planned / found / missing runs), Tables 2–5, the label-quality tables,
//!   verdicts for H1–H4 with the numbers behind them, and the list of figures;
//! - `runs.csv`: one row per run (config columns, seed, metrics, label quality, expert share, wall
//!   seconds, commit), see [`runs_csv`];
//! - `tables/<id>.csv`: every table, each cell as mean, 95% bootstrap interval and n; and
//!   `tables/long/<id>.csv`, the same in long format (one line per cell);
//! - `figures/<stem>.svg` and `.png`: Figures 1–4;
//! - `hypotheses.json`: the verdicts.

pub mod arms;
pub mod figures;
pub mod hypotheses;
mod load;
pub mod paper;
mod plots;
pub mod stats;
pub mod table;
pub mod tables;

pub use load::*;
use plots::*;

use super::plan::ExperimentKind;
use super::runner::{config_hash, write_atomic, RunnerError};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use tables::Table;

/// Errors that stop the report (unreadable single results do not: they are counted).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// Reading a folder failed.
    #[error("reading {path}: {source}")]
    Read {
        /// The folder or file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Writing an output failed.
    #[error(transparent)]
    Write(#[from] RunnerError),
    /// A `plan.json` exists but cannot be read as a plan.
    #[error("{path} is not a valid plan: {message}")]
    BadPlan {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The folder holds no experiment results.
    #[error("{0} holds no experiment folder (nothing to report)")]
    NoResults(PathBuf),
}

/// Tables of one experiment, in paper order, label-quality table last.
pub fn experiment_tables(e: &LoadedExperiment) -> Vec<Table> {
    let mut t = match e.kind {
        ExperimentKind::Ablation => tables::ablation(&e.runs),
        ExperimentKind::NoiseGrid => tables::noise_grid(&e.runs),
        ExperimentKind::Frequency => tables::frequency(&e.runs),
        ExperimentKind::DemoCount => tables::demo_count(&e.runs),
    };
    t.extend(tables::headroom(&e.name, &e.runs));
    if !e.runs.is_empty() {
        t.push(tables::label_quality(&e.name, &e.runs));
    }
    if e.name != e.kind.name() {
        for table in &mut t {
            table.id = format!("{}_{}", e.name, table.id);
            table.title = format!("[{}] {}", e.name, table.title);
        }
    }
    t
}

/// What [`write_report`] produced.
#[derive(Debug, Clone, Default)]
pub struct ReportSummary {
    /// `(folder name, layout, coverage)` per experiment.
    pub experiments: Vec<(String, ExperimentKind, Coverage)>,
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// Problems that did not stop the report (figures that failed, mixed profiles, no font).
    pub warnings: Vec<String>,
    /// The hypothesis verdicts.
    pub verdicts: Vec<hypotheses::Verdict>,
}

fn coverage_markdown(exps: &[LoadedExperiment]) -> String {
    let mut s = String::from(
        "| Experiment | Layout | Planned | Found | Missing | Unplanned | Duplicates | Misnamed | Unreadable |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for e in exps {
        let c = &e.coverage;
        let planned = c
            .planned
            .map(|p| p.to_string())
            .unwrap_or_else(|| "—".into());
        let _ = writeln!(
            s,
            "| {} | {} | {planned} | {} | {} | {} | {} | {} | {} |",
            e.name,
            e.kind,
            c.found,
            c.missing,
            c.unplanned,
            c.duplicates,
            c.misnamed,
            c.unreadable.len()
        );
    }
    s
}

/// The code versions of the results of every experiment, with their counts.
pub fn code_versions(exps: &[LoadedExperiment]) -> BTreeMap<String, usize> {
    let mut all = BTreeMap::new();
    for e in exps {
        for (v, n) in &e.coverage.code_versions {
            *all.entry(v.clone()).or_default() += n;
        }
    }
    all
}

/// The "Result provenance" section of `report.md` (plan, code versions, synthetic and edited
/// results per experiment) and a warning for each thing a reader should know: a folder without
/// `plan.json`, results of several code versions, synthetic results, edited results.
fn provenance_markdown(exps: &[LoadedExperiment]) -> (String, Vec<String>) {
    let mut s = String::from(
        "\n## Result provenance\n\n\
         | Experiment | plan.json | Code versions (results) | Synthetic | Edited after the run |\n\
         |---|---|---|---|---|\n",
    );
    let mut warnings = Vec::new();
    let counts = |m: &BTreeMap<String, usize>| {
        m.iter()
            .map(|(v, n)| format!("{v} ({n})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for e in exps {
        let c = &e.coverage;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            e.name,
            if c.planned.is_some() { "yes" } else { "**no**" },
            counts(&c.code_versions),
            c.synthetic_files.len(),
            c.edited_files.len()
        );
        if c.planned.is_none() {
            warnings.push(format!(
                "{}: no plan.json: the layout comes from the folder's name and no plan says which runs belong",
                e.name
            ));
        }
        if !c.synthetic_files.is_empty() {
            warnings.push(format!(
                "{}: {} result(s) marked synthetic (the test fixture; their numbers mean nothing)",
                e.name,
                c.synthetic_files.len()
            ));
        }
        if !c.edited_files.is_empty() {
            warnings.push(format!(
                "{}: {} result(s) do not match the content digest they record (edited after their run): {}",
                e.name,
                c.edited_files.len(),
                c.edited_files
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    let all = code_versions(exps);
    if all.len() > 1 {
        let w = format!(
            "the results come from {} code versions: {}",
            all.len(),
            counts(&all)
        );
        let _ = writeln!(s, "\nWarning: {w}.");
        warnings.push(w);
    }
    (s, warnings)
}

/// The columns of `runs.csv`, in order.
pub const RUNS_CSV_COLUMNS: [&str; 42] = [
    "experiment",
    "config_hash",
    "env",
    "method",
    "rule",
    "noise_semantics",
    "requery",
    "profile",
    "demos",
    "demo_sigma",
    "demo_p",
    "feedback_sigma",
    "feedback_p",
    "seed",
    "success_rate",
    "success_ci_lo",
    "success_ci_hi",
    "final_eval_episodes",
    "final_eval_skipped_solved_at_reset",
    "mean_return",
    "expert_steps",
    "robot_steps",
    "expert_share",
    "switches_novelty",
    "switches_risk",
    "switches_back",
    "blocks_kept",
    "blocks_corrected",
    "blocks_requeried",
    "blocks_discarded",
    "label_error_mean",
    "online_labels",
    "corrupted_labels",
    "detection_precision",
    "detection_recall",
    "detection_recall_any",
    "online_error_raw",
    "online_error_admitted",
    "clean_labels_altered",
    "admitted_share",
    "wall_seconds",
    "git_commit",
];

/// One row per run of every experiment (tidy: one column per config field and metric), for pandas
/// and R. Missing values are empty fields; rates are fractions, not percent.
pub fn runs_csv(exps: &[LoadedExperiment]) -> String {
    let mut s = RUNS_CSV_COLUMNS.join(",");
    s.push('\n');
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for e in exps {
        for r in &e.runs {
            let c = &r.config;
            let fe = r.final_eval.as_ref();
            let o = &r.labels.online;
            let fields: Vec<String> = vec![
                tables::csv_field(&e.name),
                config_hash(c),
                c.env.name().into(),
                c.method.name().into(),
                if c.method.filter().is_some() {
                    c.rule.name().into()
                } else {
                    String::new()
                },
                if c.method.is_online() {
                    c.noise_semantics.name().into()
                } else {
                    String::new()
                },
                crate::run::requery::name(c.requery).into(),
                c.profile.name().into(),
                c.demos.to_string(),
                noise_column(&c.demo_noise, true),
                noise_column(&c.demo_noise, false),
                noise_column(&c.feedback_noise, true),
                noise_column(&c.feedback_noise, false),
                c.seed.to_string(),
                r.success_rate.to_string(),
                opt(fe.map(|f| f.success_ci[0])),
                opt(fe.map(|f| f.success_ci[1])),
                fe.map(|f| f.episodes.to_string()).unwrap_or_default(),
                fe.map(|f| f.skipped_solved_at_reset.to_string())
                    .unwrap_or_default(),
                r.mean_return.to_string(),
                r.expert_steps.to_string(),
                r.robot_steps.to_string(),
                r.expert_share.to_string(),
                r.switches.novelty.to_string(),
                r.switches.risk.to_string(),
                r.switches.back.to_string(),
                r.filter.kept.to_string(),
                r.filter.corrected.to_string(),
                r.filter.requeried.to_string(),
                r.filter.discarded.to_string(),
                r.labels.label_error_mean.to_string(),
                o.online_labels_seen.to_string(),
                o.corrupted.to_string(),
                opt(o.detection_precision),
                opt(o.detection_recall),
                opt(o.detection_recall_any),
                opt(o.online_error_raw),
                opt(o.online_error_admitted),
                opt(o.clean_labels_altered),
                opt(o.admitted_share),
                r.wall_seconds.to_string(),
                r.provenance
                    .as_ref()
                    .and_then(|p| p.git_commit.clone())
                    .unwrap_or_default(),
            ];
            s.push_str(&fields.join(","));
            s.push('\n');
        }
    }
    s
}

/// Why a report is a smoke run, if it is: results of the quick profile, or an experiment with
/// fewer than [`hypotheses::MIN_VERDICT_SEEDS`] seeds.
fn smoke_reason(exps: &[LoadedExperiment]) -> Option<String> {
    let quick: Vec<&str> = exps
        .iter()
        .filter(|e| {
            e.runs
                .iter()
                .any(|r| r.config.profile == crate::run::Profile::Quick)
        })
        .map(|e| e.name.as_str())
        .collect();
    if !quick.is_empty() {
        return Some(format!(
            "results of the quick profile (a smoke budget) in {}",
            quick.join(", ")
        ));
    }
    let few: Vec<String> = exps
        .iter()
        .filter_map(|e| {
            let n = tables::distinct(&e.runs, |r| r.config.seed).len();
            (n < hypotheses::MIN_VERDICT_SEEDS).then(|| format!("{} ({n} seeds)", e.name))
        })
        .collect();
    (!few.is_empty()).then(|| {
        format!(
            "fewer than {} seeds in {}",
            hypotheses::MIN_VERDICT_SEEDS,
            few.join(", ")
        )
    })
}

/// Writes the report for the results under `dir` into `out` (see the module docs). A smoke run
/// (quick profile, or too few seeds) says so in its first lines and holds back the verdicts and
/// the paper's published values.
pub fn write_report(dir: &Path, out: &Path) -> Result<ReportSummary, ReportError> {
    let exps = load(dir)?;
    if exps.is_empty() {
        return Err(ReportError::NoResults(dir.to_path_buf()));
    }
    let mut summary = ReportSummary::default();
    let smoke = smoke_reason(&exps);
    let mut md = format!(
        "# Consistency-IL reproduction report\n\nResults read from `{}`.\n\n",
        dir.display()
    );
    if let Some(reason) = &smoke {
        let _ = writeln!(
            md,
            "> **Smoke run, not a result:** {reason}. The numbers below check that the pipeline \
             works; they cannot support or refute anything, so the hypothesis verdicts and the \
             paper's published values are held back. Run the paper profile with at least {} seeds \
             per cell (e.g. `reproduce all`) for a report to read.\n",
            hypotheses::MIN_VERDICT_SEEDS
        );
        summary
            .warnings
            .push(format!("smoke run: {reason}; verdicts held back"));
    }
    md.push_str(
        "Cells: mean over runs, 95% percentile-bootstrap confidence interval over runs \
         (2,000 resamples, fixed seed) and n = number of runs. Success = robot-only evaluation success \
         rate after training, in percent.\n\n## Coverage\n\n",
    );
    md.push_str(&coverage_markdown(&exps));
    let (provenance_md, provenance_warnings) = provenance_markdown(&exps);
    md.push_str(&provenance_md);
    summary.warnings.extend(provenance_warnings);
    for e in &exps {
        let profiles: BTreeSet<String> = e
            .runs
            .iter()
            .map(|r| format!("{:?}", r.config.profile))
            .collect();
        if profiles.len() > 1 {
            summary.warnings.push(format!(
                "{}: results of several profiles are mixed ({}); use one output folder per profile",
                e.name,
                profiles.into_iter().collect::<Vec<_>>().join(", ")
            ));
        }
        for p in &e.coverage.unreadable {
            summary
                .warnings
                .push(format!("{}: unreadable result {}", e.name, p.display()));
        }
        summary
            .experiments
            .push((e.name.clone(), e.kind, e.coverage.clone()));
    }

    let runs_path = out.join("runs.csv");
    write_atomic(&runs_path, runs_csv(&exps).as_bytes())?;
    summary.files.push(runs_path);

    let tables_dir = out.join("tables");
    let mut label_tables = Vec::new();
    md.push_str("\n## Tables\n\n");
    for e in &exps {
        for mut t in experiment_tables(e) {
            if smoke.is_some() {
                t.drop_published();
            }
            let path = tables_dir.join(format!("{}.csv", t.id));
            write_atomic(&path, t.to_csv().as_bytes())?;
            summary.files.push(path);
            let long = tables_dir.join("long").join(format!("{}.csv", t.id));
            write_atomic(&long, t.to_long_csv().as_bytes())?;
            summary.files.push(long);
            if t.id.contains("label_quality") {
                label_tables.push(t);
            } else {
                md.push_str(&t.to_markdown());
                md.push('\n');
            }
        }
    }
    md.push_str("## Label quality\n\n");
    for t in &label_tables {
        md.push_str(&t.to_markdown());
        md.push('\n');
    }

    let inputs = hypotheses::Inputs {
        experiments: exps.iter().map(|e| (e.kind, e.runs.as_slice())).collect(),
    };
    let mut verdicts = hypotheses::all(&inputs);
    if smoke.is_some() {
        for v in &mut verdicts {
            v.verdict = hypotheses::VerdictKind::HeldBack;
        }
    }
    md.push_str(
        "## Hypotheses\n\nEach hypothesis is reduced to differences of mean success it predicts to be positive \
         (percentage points, 95% bootstrap interval, n = runs in both groups). Judged on Panda when it has runs \
         with a signal, else on the lander; a comparison whose two arms both have mean success below 5% is at the \
         floor and is not judged (verdict *no signal* when every comparison is).\n\n",
    );
    for v in &verdicts {
        md.push_str(&v.to_markdown());
        md.push('\n');
    }
    let hyp_path = out.join("hypotheses.json");
    let hyp_json = serde_json::to_string_pretty(&verdicts).unwrap_or_else(|_| "[]".into());
    write_atomic(&hyp_path, hyp_json.as_bytes())?;
    summary.files.push(hyp_path);
    summary.verdicts = verdicts;

    let fig_dir = out.join("figures");
    md.push_str("## Figures\n\n");
    match figures::font() {
        Some(p) => {
            let _ = writeln!(md, "Text font: `{}`.\n", p.display());
        }
        None => {
            let w = "no TrueType font found: figures are drawn without text (install fonts-dejavu-core or set \
                     CONSISTENCY_IL_FONT=/path/to/font.ttf)";
            summary.warnings.push(w.to_string());
            let _ = writeln!(md, "Warning: {w}.\n");
        }
    }
    if let Err(source) = fs::create_dir_all(&fig_dir) {
        return Err(RunnerError::Io {
            action: "creating",
            path: fig_dir,
            source,
        }
        .into());
    }
    for e in &exps {
        for f in experiment_figures(e) {
            match f.write(&fig_dir) {
                Ok(files) => {
                    for p in files {
                        let rel = p.strip_prefix(out).unwrap_or(&p).display().to_string();
                        if rel.ends_with(".png") {
                            let _ = writeln!(
                                md,
                                "![{}]({rel})\n\n[SVG]({})\n",
                                f.stem,
                                rel.replace(".png", ".svg")
                            );
                        }
                        summary.files.push(p);
                    }
                }
                Err(message) => summary
                    .warnings
                    .push(format!("figure {}: {message}", f.stem)),
            }
        }
    }
    if !summary.warnings.is_empty() {
        md.push_str("\n## Warnings\n\n");
        for w in &summary.warnings {
            let _ = writeln!(md, "- {w}");
        }
    }
    let md_path = out.join("report.md");
    write_atomic(&md_path, md.as_bytes())?;
    summary.files.push(md_path);
    Ok(summary)
}

/// The `*_sigma` (`sigma`) or `*_p` column of a noise process: a Gaussian process's σ or p; a
/// human-like model's command-line form (`lag:steps=3`) in the σ column and nothing in the p one.
fn noise_column(n: &crate::noise::Noise, sigma: bool) -> String {
    match (n.gaussian(), sigma) {
        (Some(s), true) => s.sigma.to_string(),
        (Some(s), false) => s.p.to_string(),
        // A human-like model's parameters are comma-separated (`slip:rate=0.07,steps=2`).
        (None, true) => tables::csv_field(&n.to_string()),
        (None, false) => String::new(),
    }
}
