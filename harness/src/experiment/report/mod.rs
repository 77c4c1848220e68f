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

pub mod figures;
pub mod hypotheses;
pub mod paper;
pub mod stats;
pub mod tables;

use super::plan::{ExperimentKind, PlanManifest};
use super::runner::{config_hash, write_atomic, RunnerError};
use crate::env::EnvKind;
use crate::run::{Method, RunResult};
use figures::{Cats, Figure, Heat, Panel, Series, Style};
use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use tables::{distinct, env_label, Arm, NoiseKey, Table};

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

/// How complete an experiment folder is.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Coverage {
    /// Runs in the manifest (`None` without `plan.json`).
    pub planned: Option<usize>,
    /// Distinct results found.
    pub found: usize,
    /// Result files whose config is not in the plan (`report` refuses them unless
    /// `--allow-unplanned`).
    pub unplanned_files: Vec<PathBuf>,
    /// Result files of another profile than the plan's (refused likewise).
    pub foreign_profile: Vec<PathBuf>,
    /// Planned runs without a result.
    pub missing: usize,
    /// Results not in the manifest (e.g. from a run with other `--seeds`); they are included.
    pub unplanned: usize,
    /// Files holding a config already seen in another file (left out).
    pub duplicates: usize,
    /// Files whose name is not the hash of the config they hold (included).
    pub misnamed: usize,
    /// `.json` files that do not parse as a result.
    pub unreadable: Vec<PathBuf>,
    /// Results marked `synthetic` in their provenance (the test fixture: their numbers mean
    /// nothing). Included; `report` refuses them unless `--allow-synthetic`.
    pub synthetic_files: Vec<PathBuf>,
    /// Results whose content does not match the digest they record (edited or corrupted after
    /// their run, [`super::runner::digest_mismatch`]). Included; `report` refuses them.
    pub edited_files: Vec<PathBuf>,
    /// Results per code version that made them ([`code_version`]), over the distinct results.
    pub code_versions: BTreeMap<String, usize>,
}

/// The code version a result records: its git commit, `(dirty)` for a dirty tree, `unknown`
/// without a commit or provenance.
pub fn code_version(result: &RunResult) -> String {
    let Some(p) = &result.provenance else {
        return "unknown (no provenance)".into();
    };
    let commit = p.git_commit.as_deref().unwrap_or("unknown");
    if p.git_dirty == Some(true) {
        format!("{commit} (dirty)")
    } else {
        commit.to_string()
    }
}

impl Coverage {
    /// Every planned run is present exactly once and nothing is unreadable, duplicated or misnamed.
    pub fn is_complete(&self) -> bool {
        self.planned.is_some()
            && self.missing == 0
            && self.duplicates == 0
            && self.misnamed == 0
            && self.unreadable.is_empty()
    }
}

/// The results of one experiment folder.
#[derive(Debug, Clone)]
pub struct LoadedExperiment {
    /// Folder name.
    pub name: String,
    /// Layout.
    pub kind: ExperimentKind,
    /// The distinct results, sorted by config hash.
    pub runs: Vec<RunResult>,
    /// Completeness.
    pub coverage: Coverage,
}

fn read_dir_sorted(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let rd = fs::read_dir(dir).map_err(|source| ReportError::Read {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

/// Loads one experiment folder (`None` if its layout cannot be told).
pub fn load_experiment(dir: &Path) -> Result<Option<LoadedExperiment>, ReportError> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let plan_path = dir.join("plan.json");
    let manifest: Option<PlanManifest> = match fs::read(&plan_path) {
        Ok(b) => Some(
            serde_json::from_slice(&b).map_err(|e| ReportError::BadPlan {
                path: plan_path.clone(),
                message: e.to_string(),
            })?,
        ),
        Err(_) => None,
    };
    let Some(kind) = manifest
        .as_ref()
        .map(|m| m.experiment)
        .or_else(|| name.parse().ok())
    else {
        return Ok(None);
    };
    let mut coverage = Coverage {
        planned: manifest.as_ref().map(|m| m.runs.len()),
        ..Default::default()
    };
    let mut seen = HashSet::new();
    let mut runs = Vec::new();
    for path in read_dir_sorted(dir)? {
        let file = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !file.ends_with(".json")
            || file.starts_with('.')
            || file == "plan.json"
            || !path.is_file()
        {
            continue;
        }
        let parsed = fs::read(&path)
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| Some((serde_json::from_value::<RunResult>(v.clone()).ok()?, v)));
        let Some((result, value)) = parsed else {
            coverage.unreadable.push(path);
            continue;
        };
        let hash = config_hash(&result.config);
        if !seen.insert(hash.clone()) {
            coverage.duplicates += 1;
            continue;
        }
        if super::runner::digest_mismatch(&value).is_some() {
            coverage.edited_files.push(path.clone());
        }
        if result.provenance.as_ref().map(|p| p.learner.as_str()) == Some("synthetic") {
            coverage.synthetic_files.push(path.clone());
        }
        *coverage
            .code_versions
            .entry(code_version(&result))
            .or_default() += 1;
        if let Some(m) = &manifest {
            if !m.runs.contains(&hash) {
                coverage.unplanned_files.push(path.clone());
            } else if result.config.profile != m.profile {
                coverage.foreign_profile.push(path.clone());
            }
        }
        if file != format!("{hash}.json") {
            coverage.misnamed += 1;
        }
        runs.push((hash, result));
    }
    runs.sort_by(|a, b| a.0.cmp(&b.0));
    coverage.found = runs.len();
    if let Some(m) = &manifest {
        let planned: HashSet<&String> = m.runs.iter().collect();
        coverage.missing = planned
            .iter()
            .filter(|h| !seen.contains(h.as_str()))
            .count();
        coverage.unplanned = coverage.unplanned_files.len();
    }
    Ok(Some(LoadedExperiment {
        name,
        kind,
        runs: runs.into_iter().map(|(_, r)| r).collect(),
        coverage,
    }))
}

/// Loads every experiment folder under `dir`, in paper order (then by name). If `dir` itself is an experiment
/// folder (it holds a `plan.json`), only that one.
pub fn load(dir: &Path) -> Result<Vec<LoadedExperiment>, ReportError> {
    if dir.join("plan.json").is_file() {
        return Ok(load_experiment(dir)?.into_iter().collect());
    }
    let mut out = Vec::new();
    for path in read_dir_sorted(dir)? {
        if path.is_dir() {
            if let Some(e) = load_experiment(&path)? {
                out.push(e);
            }
        }
    }
    out.sort_by(|a, b| (a.kind, &a.name).cmp(&(b.kind, &b.name)));
    Ok(out)
}

/// Tables of one experiment, in paper order, label-quality table last.
pub fn experiment_tables(e: &LoadedExperiment) -> Vec<Table> {
    let mut t = match e.kind {
        ExperimentKind::Ablation => tables::ablation(&e.runs),
        ExperimentKind::NoiseGrid => tables::noise_grid(&e.runs),
        ExperimentKind::Frequency => tables::frequency(&e.runs),
        ExperimentKind::DemoCount => tables::demo_count(&e.runs),
    };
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

/// Colour index of an arm: its method's, shifted for the paper rule and for recorded noise.
fn arm_color(a: Arm) -> usize {
    let m = Method::ALL.iter().position(|x| *x == a.method).unwrap_or(0);
    let paper = usize::from(a.rule == Some(crate::run::RuleFamily::Paper));
    let recorded = usize::from(a.semantics == crate::run::NoiseSemantics::Recorded);
    m + Method::ALL.len() * paper + 2 * Method::ALL.len() * recorded
}

fn envs_panda_first(runs: &[RunResult]) -> Vec<EnvKind> {
    let mut e = distinct(runs, |r| r.config.env);
    e.sort_by_key(|e| *e != EnvKind::Panda);
    e
}

fn success_summary(
    runs: &[RunResult],
    keep: impl Fn(&RunResult) -> bool,
) -> Option<stats::Summary> {
    tables::cell(runs, keep, tables::success)
}

/// A categorical line panel of success for `env`: one series per arm, one category per distinct
/// `x` (sorted), the paper's values from `paper`.
fn success_lines<K: Ord + Copy>(
    runs: &[RunResult],
    env: EnvKind,
    (title, x_desc): (String, &str),
    x: impl Fn(&RunResult) -> K,
    x_name: impl Fn(K) -> String,
    paper: impl Fn(Arm, K) -> Option<f64>,
) -> Panel {
    let sub: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.env == env)
        .cloned()
        .collect();
    let cats = distinct(&sub, &x);
    let series = tables::arms(&sub)
        .into_iter()
        .map(|a| Series {
            name: a.label(),
            color: arm_color(a),
            values: cats
                .iter()
                .map(|&k| success_summary(&sub, |r| a.matches(r) && x(r) == k))
                .collect(),
            paper: cats.iter().map(|&k| paper(a, k)).collect(),
        })
        .collect();
    Panel::Cats(Cats {
        title,
        x_desc: x_desc.into(),
        y_desc: "Success (%)".into(),
        percent: true,
        x_names: cats.into_iter().map(x_name).collect(),
        series,
        style: Style::Lines,
    })
}

/// Short method names for a categorical axis.
fn method_axis_name(m: Method) -> &'static str {
    match m {
        Method::Bc => "BC",
        Method::Thrifty => "ThriftyDAgger",
        Method::Oracle => "Oracle",
        Method::SimilarityOnly => "CIL sim. only",
        Method::NoRequery => "CIL no requery",
        Method::Full => "CIL full",
    }
}

/// Figure 1 for one environment: methods on the x axis, one bar per rule family and noise
/// semantics (methods without a rule in the consensus slot), the paper's values as hollow markers
/// (on the paper-rule bars of the Consistency-IL variants).
fn ablation_panel(runs: &[RunResult], env: EnvKind) -> Panel {
    use crate::run::{NoiseSemantics, RuleFamily};
    let sub: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.env == env)
        .cloned()
        .collect();
    let methods = distinct(&sub, |r| r.config.method);
    let sems = distinct(&sub, |r| Arm::of(r).semantics);
    let rules = distinct(&sub, |r| r.config.method.filter().map(|_| r.config.rule));
    let has_paper_rule = rules.contains(&Some(RuleFamily::Paper));
    let mut series = Vec::new();
    for &sem in &sems {
        for rule in [RuleFamily::Consensus, RuleFamily::Paper] {
            if rule == RuleFamily::Paper && !has_paper_rule {
                continue;
            }
            let arm_of = |m: Method| -> Option<Arm> {
                let a = Arm {
                    method: m,
                    rule: m.filter().map(|_| rule),
                    semantics: if m.is_online() {
                        sem
                    } else {
                        NoiseSemantics::default()
                    },
                };
                // Methods without a rule (and BC, without semantics) appear once.
                let once = (m.filter().is_some() || rule == RuleFamily::Consensus)
                    && (m.is_online() || sem == NoiseSemantics::default());
                once.then_some(a)
            };
            let sem_name = match sem {
                NoiseSemantics::Executed => "executed noise",
                NoiseSemantics::Recorded => "recorded noise",
            };
            let rule_name = match rule {
                RuleFamily::Consensus => "consensus rule (CIL)",
                RuleFamily::Paper => "paper rule (CIL)",
            };
            let paper_slot = if has_paper_rule {
                |m: Method, r: RuleFamily| {
                    (m.filter().is_some() && r == RuleFamily::Paper)
                        || (m.filter().is_none() && r == RuleFamily::Consensus)
                }
            } else {
                |_: Method, _: RuleFamily| true
            };
            series.push(Series {
                name: format!("{sem_name}, {rule_name}"),
                color: match (sem, rule) {
                    (NoiseSemantics::Executed, RuleFamily::Consensus) => 4,
                    (NoiseSemantics::Executed, RuleFamily::Paper) => 1,
                    (NoiseSemantics::Recorded, RuleFamily::Consensus) => 16,
                    (NoiseSemantics::Recorded, RuleFamily::Paper) => 13,
                },
                values: methods
                    .iter()
                    .map(|&m| arm_of(m).and_then(|a| success_summary(&sub, |r| a.matches(r))))
                    .collect(),
                paper: methods
                    .iter()
                    .map(|&m| {
                        let a = arm_of(m)?;
                        if paper_slot(m, rule) {
                            paper::ablation(env, a)
                        } else {
                            None
                        }
                    })
                    .collect(),
            });
        }
    }
    Panel::Cats(Cats {
        title: format!("Figure 1: ablation, {}", env_label(env)),
        x_desc: "Method".into(),
        y_desc: "Success (%)".into(),
        percent: true,
        x_names: methods
            .iter()
            .map(|&m| method_axis_name(m).to_string())
            .collect(),
        series,
        style: Style::Bars,
    })
}

/// The label-quality figure of an experiment: per environment, the admitted online label error
/// of every online arm by feedback noise (ThriftyDAgger admits the raw labels; the oracle admits
/// clean ones).
fn label_quality_figure(e: &LoadedExperiment, prefix: &str) -> Option<Figure> {
    let online: Vec<RunResult> = e
        .runs
        .iter()
        .filter(|r| r.config.method.is_online())
        .cloned()
        .collect();
    if online.is_empty() {
        return None;
    }
    let panels = envs_panda_first(&online)
        .into_iter()
        .map(|env| {
            let sub: Vec<RunResult> = online
                .iter()
                .filter(|r| r.config.env == env)
                .cloned()
                .collect();
            // The experiment's own factor on the x axis: demo counts for the demo-count sweep
            // (at one feedback level), feedback noise otherwise.
            let by_demos = e.kind == ExperimentKind::DemoCount;
            let key = |r: &RunResult| {
                if by_demos {
                    (r.config.demos, None)
                } else {
                    (0, Some(NoiseKey(r.config.feedback_noise)))
                }
            };
            let levels = distinct(&sub, key);
            let series = tables::arms(&sub)
                .into_iter()
                .map(|a| Series {
                    name: a.label(),
                    color: arm_color(a),
                    values: levels
                        .iter()
                        .map(|&l| {
                            let v: Vec<f64> = sub
                                .iter()
                                .filter(|r| a.matches(r) && key(r) == l)
                                .filter_map(|r| r.labels.online.online_error_admitted)
                                .collect();
                            stats::summarize(&v)
                        })
                        .collect(),
                    paper: vec![],
                })
                .collect();
            Panel::Cats(Cats {
                title: format!(
                    "Admitted online label error, {} ({})",
                    env_label(env),
                    e.name
                ),
                x_desc: if by_demos {
                    "Bootstrap demos".into()
                } else {
                    "Feedback noise".into()
                },
                y_desc: "Mean ‖label − clean action‖ (admitted)".into(),
                percent: false,
                x_names: levels
                    .iter()
                    .map(|(demos, fb)| match fb {
                        Some(l) => l.short(),
                        None => demos.to_string(),
                    })
                    .collect(),
                series,
                style: Style::Bars,
            })
        })
        .collect();
    Some(Figure {
        // `label_quality_ablation`, or `<folder>_label_quality` for a folder of another name.
        stem: if prefix.is_empty() {
            format!("label_quality_{}", e.name.replace('-', "_"))
        } else {
            format!("{prefix}label_quality")
        },
        panels,
    })
}

fn trim_float(v: f32) -> String {
    let s = format!("{v}");
    s.strip_suffix(".0").map(str::to_string).unwrap_or(s)
}

/// Figures of one experiment, then its label-quality figure.
pub fn experiment_figures(e: &LoadedExperiment) -> Vec<Figure> {
    let runs = &e.runs;
    if runs.is_empty() {
        return vec![];
    }
    let prefix = if e.name != e.kind.name() {
        format!("{}_", e.name)
    } else {
        String::new()
    };
    let envs = envs_panda_first(runs);
    let mut figures = match e.kind {
        ExperimentKind::Ablation => vec![Figure {
            stem: format!("{prefix}figure1_ablation"),
            panels: envs.iter().map(|&env| ablation_panel(runs, env)).collect(),
        }],
        ExperimentKind::NoiseGrid => {
            let mut out = Vec::new();
            for &env in &envs {
                let sub: Vec<RunResult> = runs
                    .iter()
                    .filter(|r| r.config.env == env)
                    .cloned()
                    .collect();
                let fb_all = distinct(&sub, |r| NoiseKey(r.config.feedback_noise));
                let dm = distinct(&sub, |r| NoiseKey(r.config.demo_noise));
                for a in tables::arms(&sub) {
                    // An offline arm (BC) runs at one feedback level only: draw just that column.
                    let fb = if a.method.is_online() {
                        fb_all.clone()
                    } else {
                        let mine: Vec<RunResult> =
                            sub.iter().filter(|r| a.matches(r)).cloned().collect();
                        distinct(&mine, |r| NoiseKey(r.config.feedback_noise))
                    };
                    let cells = dm
                        .iter()
                        .map(|&d| {
                            fb.iter()
                                .map(|&f| {
                                    success_summary(&sub, |r| {
                                        a.matches(r)
                                            && NoiseKey(r.config.demo_noise) == d
                                            && NoiseKey(r.config.feedback_noise) == f
                                    })
                                })
                                .collect()
                        })
                        .collect();
                    let paper = dm
                        .iter()
                        .map(|&d| {
                            fb.iter()
                                .map(|&f| paper::noise_grid_cell(env, a, d, f))
                                .collect()
                        })
                        .collect();
                    out.push(Figure {
                        stem: format!("{prefix}figure2_noise_grid_{}_{}", env.name(), a.key()),
                        panels: vec![Panel::Heat(Heat {
                            title: format!("Figure 2: {} success, {}", env_label(env), a.label()),
                            x_desc: if a.method.is_online() {
                                "Feedback noise".into()
                            } else {
                                "Feedback noise (BC takes no feedback)".into()
                            },
                            y_desc: "Demo noise".into(),
                            x_names: fb.iter().map(|k| k.short()).collect(),
                            y_names: dm.iter().map(|k| k.short()).collect(),
                            cells,
                            paper,
                        })],
                    });
                }
            }
            out
        }
        ExperimentKind::Frequency => vec![Figure {
            stem: format!("{prefix}figure3_frequency"),
            panels: envs
                .iter()
                .map(|&env| {
                    success_lines(
                        runs,
                        env,
                        (
                            format!("Figure 3: {}", env_label(env)),
                            "Feedback noise probability p (σ = 0.3)",
                        ),
                        |r| NoiseKey(r.config.feedback_noise),
                        // A clean level (σ or p = 0) is "none", not its nominal p.
                        |k| {
                            if k.0.sigma == 0.0 || k.0.p == 0.0 {
                                k.short()
                            } else {
                                trim_float(k.0.p)
                            }
                        },
                        |a, k| paper::frequency(env, a, k),
                    )
                })
                .collect(),
        }],
        ExperimentKind::DemoCount => vec![Figure {
            stem: format!("{prefix}figure4_demo_count"),
            panels: envs
                .iter()
                .map(|&env| {
                    success_lines(
                        runs,
                        env,
                        (
                            format!("Figure 4: {}", env_label(env)),
                            "Bootstrap demonstrations",
                        ),
                        |r| r.config.demos,
                        |d| d.to_string(),
                        |a, d| paper::demo_count(env, a, d),
                    )
                })
                .collect(),
        }],
    };
    figures.extend(label_quality_figure(e, &prefix));
    figures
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
                c.demo_noise.sigma.to_string(),
                c.demo_noise.p.to_string(),
                c.feedback_noise.sigma.to_string(),
                c.feedback_noise.p.to_string(),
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

/// Writes the report for the results under `dir` into `out` (see the module docs).
pub fn write_report(dir: &Path, out: &Path) -> Result<ReportSummary, ReportError> {
    let exps = load(dir)?;
    if exps.is_empty() {
        return Err(ReportError::NoResults(dir.to_path_buf()));
    }
    let mut summary = ReportSummary::default();
    let mut md = format!(
        "# Consistency-IL reproduction report\n\nResults read from `{}`.\n\n",
        dir.display()
    );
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
        for t in experiment_tables(e) {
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
    let verdicts = hypotheses::all(&inputs);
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
