//! `reproduce` and `report`: command-line glue over [`harness::experiment`].

use anyhow::{bail, Context, Result};
use harness::experiment::plan::{PlanManifest, QUICK_SEEDS};
use harness::experiment::report::write_report;
use harness::experiment::synthetic::SyntheticLearner;
use harness::experiment::{
    config_hash, plan_jobs, run_jobs, write_manifest, ExperimentKind, ExperimentPlan, GridObserver,
    Job, JobOutcome, Learner, Shard,
};
use harness::run::{Profile, ProgressEvent, RunConfig, RunResult};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Arguments of `reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// ablation, noise-grid, frequency, demo-count or all (omit when --config is given).
    experiment: Option<String>,
    /// Run an experiment config file instead of an embedded one (repeatable).
    #[arg(long = "config", value_name = "FILE")]
    configs: Vec<PathBuf>,
    /// Seeds per cell (default: the config's; 10 for the embedded ones, of which the quick profile
    /// keeps 2).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    seeds: Option<u64>,
    /// Parallel runs (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    jobs: Option<u64>,
    /// Output folder.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Run only every N-th run starting at I (0-based), e.g. 0/4 ... 3/4.
    #[arg(long, default_value = "0/1")]
    shard: Shard,
    /// Budget profile: quick (smoke runs) or paper.
    #[arg(long, default_value = "paper", value_parser = str::parse::<Profile>)]
    profile: Profile,
    /// Print the plan (runs of this shard and their hashes) and exit.
    #[arg(long)]
    dry_run: bool,
    /// The learner: real (the learning loop) or synthetic (a deterministic test fixture whose
    /// numbers mean nothing, see docs/cluster.md).
    #[arg(long, default_value = "real")]
    learner: LearnerName,
    /// Synthetic learner only: milliseconds each run pretends to take.
    #[arg(long, default_value_t = 20)]
    synthetic_sleep_ms: u64,
    /// Synthetic learner only: append `start <hash>` / `end <hash>` lines to this file.
    #[arg(long)]
    synthetic_log: Option<PathBuf>,
    /// Reuse existing results even when they were made by different code, settings or learner
    /// (by default `reproduce` refuses and names them).
    #[arg(long)]
    reuse_stale: bool,
}

harness::named_enum! {
    /// `--learner`.
    pub enum LearnerName("learner") {
        /// The learning loop.
        Real = "real",
        /// The synthetic fixture.
        Synthetic = "synthetic",
    }
}

impl ReproduceArgs {
    fn learner(&self) -> Learner {
        match self.learner {
            LearnerName::Synthetic => Learner::Synthetic(SyntheticLearner {
                sleep: std::time::Duration::from_millis(self.synthetic_sleep_ms),
                log: self.synthetic_log.clone(),
            }),
            LearnerName::Real => Learner::Real,
        }
    }
}

/// Arguments of `report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Results folder (as given to `reproduce --out`).
    dir: PathBuf,
    /// Output folder (default DIR/report).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Exit with an error unless every planned run has exactly one readable result.
    #[arg(long)]
    require_complete: bool,
    /// Use results that are not in the folder's plan, of another profile, or in a folder without
    /// a plan.json (by default `report` refuses them, naming the files, before writing anything);
    /// the report then says so.
    #[arg(long)]
    allow_unplanned: bool,
    /// Use results marked synthetic (the test fixture; refused by default); the report then says
    /// so.
    #[arg(long)]
    allow_synthetic: bool,
    /// Use results made by more than one code version (git commit and dirty flag; refused by
    /// default); the report then lists the versions with their counts.
    #[arg(long)]
    allow_mixed_commits: bool,
}

/// The real learner: one run of the learning loop ([`harness::run::execute`]), its stages shown on
/// the experiment's progress bar.
fn real_run(config: &RunConfig, progress: &Progress) -> Result<RunResult, String> {
    harness::run::execute(config, &|event| progress.stage(config, &event))
        .map_err(|e| e.to_string())
}

struct Progress {
    multi: MultiProgress,
    bars: Mutex<HashMap<String, ProgressBar>>,
    /// Config hash → experiment (group) name, for stage messages.
    groups: HashMap<String, String>,
    failed: Mutex<HashMap<String, usize>>,
    plain: bool,
}

impl Progress {
    fn new(jobs: &[Job]) -> Self {
        let plain = !std::io::stderr().is_terminal();
        let multi = if plain {
            MultiProgress::with_draw_target(ProgressDrawTarget::hidden())
        } else {
            MultiProgress::new()
        };
        Progress {
            multi,
            bars: Mutex::new(HashMap::new()),
            groups: jobs
                .iter()
                .map(|j| (config_hash(&j.config), j.group.clone()))
                .collect(),
            failed: Mutex::new(HashMap::new()),
            plain,
        }
    }
}

impl Progress {
    /// Shows the stage of an in-flight run as the message of its experiment's bar (terminal only).
    fn stage(&self, config: &RunConfig, event: &ProgressEvent) {
        if self.plain {
            return;
        }
        let Some(group) = self.groups.get(&config_hash(config)) else {
            return;
        };
        let bars = self.bars.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(bar) = bars.get(group) {
            bar.set_message(format!(
                "{} {} seed {}: {:?}, iteration {}/{}",
                config.env,
                config.method,
                config.seed,
                event.stage,
                event.iteration,
                event.iterations
            ));
        }
    }
}

impl GridObserver for Progress {
    fn planned(&self, group: &str, total: usize, done: usize) {
        let style = ProgressStyle::with_template(
            "{prefix:>11} [{elapsed_precise}] {bar:30} {pos}/{len} ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar());
        let bar = self.multi.add(ProgressBar::new(total as u64));
        bar.set_style(style);
        bar.set_prefix(group.to_string());
        bar.set_position(done as u64);
        bar.reset_eta();
        if self.plain {
            eprintln!("{group}: {total} runs in this shard, {done} already done");
        }
        self.bars
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(group.to_string(), bar);
    }

    fn finished(&self, job: &Job, outcome: &JobOutcome) {
        if matches!(outcome, JobOutcome::Skipped) {
            return;
        }
        let bars = self.bars.lock().unwrap_or_else(|p| p.into_inner());
        let Some(bar) = bars.get(&job.group) else {
            return;
        };
        bar.inc(1);
        let hash = config_hash(&job.config);
        match outcome {
            JobOutcome::Failed { message } => {
                let mut f = self.failed.lock().unwrap_or_else(|p| p.into_inner());
                let n = f.entry(job.group.clone()).or_default();
                *n += 1;
                bar.set_message(format!("{n} failed"));
                let line = format!("{}: run {hash} failed: {message}", job.group);
                if self.plain {
                    eprintln!("{line}");
                } else {
                    bar.println(line);
                }
            }
            JobOutcome::Finished { seconds } if self.plain => {
                let (done, total) = (bar.position(), bar.length().unwrap_or(0));
                let eta = if done < total {
                    format!(", ETA {}", human_duration(bar.eta()))
                } else {
                    String::new()
                };
                eprintln!(
                    "{}: {done}/{total} done: {} ({seconds:.1} s, {hash}){eta}",
                    job.group,
                    run_label(&job.config),
                );
            }
            _ => {}
        }
        if bar.position() >= bar.length().unwrap_or(0) {
            bar.finish();
        }
    }
}

/// What a progress line names of a run: env, method (with the rule of a filtering method), noise,
/// semantics when not the default, demos and seed.
fn run_label(c: &RunConfig) -> String {
    let rule = if c.method.filter().is_some() {
        format!(" [{}]", c.rule)
    } else {
        String::new()
    };
    let semantics = if c.noise_semantics == harness::run::NoiseSemantics::default() {
        String::new()
    } else {
        format!(" ({} noise)", c.noise_semantics)
    };
    format!(
        "{} {}{rule}, {} demos, demo noise {}, feedback noise {}{semantics}, seed {}",
        c.env, c.method, c.demos, c.demo_noise, c.feedback_noise, c.seed
    )
}

/// `sigma,p` of a Gaussian process, a human-like model's command-line form (`lag:steps=3`).
fn noise_pair(n: &harness::noise::Noise) -> String {
    match n.gaussian() {
        Some(s) => format!("{},{}", s.sigma, s.p),
        None => n.to_string(),
    }
}

/// `1h02m`, `3m05s` or `12s`.
fn human_duration(d: std::time::Duration) -> String {
    let s = d.as_secs();
    match (s / 3600, (s % 3600) / 60, s % 60) {
        (0, 0, sec) => format!("{sec}s"),
        (0, m, sec) => format!("{m}m{sec:02}s"),
        (h, m, _) => format!("{h}h{m:02}m"),
    }
}

/// The plans to run, each with whether it is an embedded one (whose seeds the quick profile caps;
/// a config file's seeds are the user's).
fn load_plans(
    experiment: Option<&str>,
    configs: &[PathBuf],
) -> Result<Vec<(ExperimentPlan, bool)>> {
    let mut plans = Vec::new();
    match experiment {
        Some("all") => {
            for kind in ExperimentKind::ALL {
                plans.push((ExperimentPlan::builtin(kind)?, true));
            }
        }
        Some(name) => plans.push((
            ExperimentPlan::builtin(name.parse::<ExperimentKind>()?)?,
            true,
        )),
        None if configs.is_empty() => {
            bail!("name an experiment (ablation, noise-grid, frequency, demo-count, all) or pass --config FILE")
        }
        None => {}
    }
    for path in configs {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        plans.push((
            ExperimentPlan::from_toml(&text).with_context(|| format!("in {}", path.display()))?,
            false,
        ));
    }
    let mut names: Vec<&str> = plans.iter().map(|(p, _)| p.name()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        bail!(
            "two plans write to the same folder {:?}; set `name = \"...\"` in one config",
            w[0]
        );
    }
    Ok(plans)
}

/// The first ten `(file, reason)` pairs, one per line, and `...` when there are more.
fn file_list(files: &[(PathBuf, String)]) -> String {
    let mut lines: Vec<String> = files
        .iter()
        .take(10)
        .map(|(p, why)| format!("  {}: {why}", p.display()))
        .collect();
    if files.len() > 10 {
        lines.push("  ...".into());
    }
    lines.join("\n")
}

/// Runs `reproduce`.
pub fn reproduce(args: ReproduceArgs) -> Result<()> {
    let learner = args.learner();
    let ReproduceArgs {
        experiment,
        configs,
        seeds,
        jobs,
        out,
        shard,
        profile,
        dry_run,
        reuse_stale,
        ..
    } = args;
    let (experiment, configs, out) = (experiment.as_deref(), configs.as_slice(), out.as_path());
    let plans = load_plans(experiment, configs)?;
    let mut all_jobs = Vec::new();
    let mut manifests = Vec::new();
    for (plan, embedded) in &plans {
        let plan_seeds = match (seeds, profile) {
            (Some(s), _) => s,
            (None, Profile::Quick) if *embedded => {
                let s = plan.default_seeds().min(QUICK_SEEDS);
                eprintln!(
                    "{}: quick profile: {s} seed(s) per cell (the config has {}) and the quick \
                     budget (2 iterations of half the steps, half the gradient steps, 10 final evaluation \
                     episodes): a smoke run, not a reproduction",
                    plan.name(),
                    plan.default_seeds(),
                );
                s
            }
            (None, _) => plan.default_seeds(),
        };
        let runs = plan
            .checked_runs(Some(plan_seeds), profile)
            .with_context(|| format!("{} with {plan_seeds} seed(s) per cell", plan.name()))?;
        manifests.push(PlanManifest {
            experiment: plan.kind(),
            name: plan.name().to_string(),
            seeds: plan_seeds,
            profile,
            runs: runs.iter().map(config_hash).collect(),
        });
        all_jobs.extend(plan_jobs(out, plan.name(), &runs));
    }
    if dry_run {
        let mine: Vec<&Job> = all_jobs
            .iter()
            .enumerate()
            .filter(|(i, _)| shard.contains(*i))
            .map(|(_, j)| j)
            .collect();
        for m in &manifests {
            println!("{}: {} runs planned", m.name, m.runs.len());
        }
        println!("shard {shard}: {} runs", mine.len());
        let seconds: f64 = mine
            .iter()
            .map(|j| harness::experiment::cost::estimated_seconds(&j.config))
            .sum();
        println!(
            "estimate: {seconds:.0} s of runs at the speed of the checked-in v3 grid (2 jobs on 2 \
             cores, 2026-12-21): {:.0} min on 2 cores",
            seconds / 2.0 / 60.0
        );
        for j in mine {
            let c = &j.config;
            println!(
                "{} {} env={} method={} demos={} demo_noise=({}) feedback_noise=({}) seed={}",
                j.group,
                config_hash(c),
                c.env,
                c.method,
                c.demos,
                noise_pair(&c.demo_noise),
                noise_pair(&c.feedback_noise),
                c.seed
            );
        }
        return Ok(());
    }
    // A result whose content no longer matches its digest was edited after its run: never reused.
    let edited = harness::experiment::edited_results(&all_jobs);
    if !edited.is_empty() {
        anyhow::bail!(
            "{} existing result(s) were changed after their run; delete them to rerun those runs \
             (--reuse-stale does not cover them):\n{}",
            edited.len(),
            file_list(&edited)
        );
    }
    if !reuse_stale {
        let synthetic = matches!(learner, Learner::Synthetic(_));
        let current = |c: &RunConfig| {
            if synthetic {
                Some(harness::experiment::Expected {
                    provenance: harness::provenance::Provenance::current(&c.settings, "synthetic"),
                    settings_json: None,
                })
            } else {
                let run = c.resolve().ok()?;
                Some(harness::experiment::Expected {
                    provenance: harness::provenance::Provenance::current(run.settings(), "real"),
                    settings_json: serde_json::to_string(run.settings()).ok(),
                })
            }
        };
        let stale = harness::experiment::stale_results(&all_jobs, &current);
        if !stale.is_empty() {
            anyhow::bail!(
                "{} existing result(s) were made by different code, settings or learner; delete them, \
                 use another --out, or pass --reuse-stale to keep them:\n{}",
                stale.len(),
                file_list(&stale)
            );
        }
    }
    for m in &manifests {
        write_manifest(out, m)?;
    }
    let threads = match jobs {
        Some(j) => usize::try_from(j).unwrap_or(usize::MAX),
        None => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
    };
    let progress = Progress::new(&all_jobs);
    let real = |c: &RunConfig| real_run(c, &progress);
    let synthetic = |c: &RunConfig| match &learner {
        Learner::Synthetic(s) => s.run(c).map_err(|e| e.to_string()),
        _ => Err("not the synthetic learner".to_string()),
    };
    let runner: &(dyn Fn(&RunConfig) -> Result<RunResult, String> + Sync) = match learner {
        Learner::Synthetic(_) => {
            eprintln!("--learner synthetic: using the synthetic learner (test fixture; its numbers mean nothing)");
            &synthetic
        }
        _ => &real,
    };
    let summary = run_jobs(&all_jobs, threads, shard, runner, &progress)?;
    drop(progress);
    for g in &summary.groups {
        println!(
            "{}: {} runs in shard {shard}: {} already done (skipped), {} finished now, {} failed",
            g.group,
            g.in_shard,
            g.skipped,
            g.finished,
            g.failed.len()
        );
    }
    if summary.failures() > 0 {
        for g in &summary.groups {
            for (hash, msg) in g.failed.iter().take(5) {
                eprintln!("{}: {hash}: {msg}", g.group);
            }
        }
        bail!(
            "{} runs failed; rerun the same command to retry only those",
            summary.failures()
        );
    }
    Ok(())
}

/// Runs `report`.
pub fn report(args: ReportArgs) -> Result<()> {
    let ReportArgs {
        dir,
        out,
        require_complete,
        allow_unplanned,
        allow_synthetic,
        allow_mixed_commits,
    } = args;
    let (dir, out) = (dir.as_path(), out.as_deref());
    // Everything `report` refuses by default, each with the flag that allows it; refused before
    // anything is written.
    let loaded = harness::experiment::report::load(dir)?;
    let mut refused: Vec<String> = Vec::new();
    let mut allowed: Vec<&str> = Vec::new();
    let mut note = |allow: bool, what: &str, flag: &'static str, lines: Vec<String>| {
        if lines.is_empty() {
            return;
        }
        if allow {
            allowed.push(flag);
        } else {
            refused.push(format!("{what} (pass {flag} to use them):"));
            refused.extend(lines);
        }
    };
    let mut unplanned = Vec::new();
    let mut synthetic = Vec::new();
    let mut edited = Vec::new();
    for e in &loaded {
        let c = &e.coverage;
        if c.planned.is_none() && c.found > 0 {
            unplanned.push(format!(
                "  {}/: no plan.json ({} results that no plan lists)",
                e.name, c.found
            ));
        }
        for p in &c.unplanned_files {
            unplanned.push(format!("  {}: not in {}'s plan", p.display(), e.name));
        }
        for p in &c.foreign_profile {
            unplanned.push(format!(
                "  {}: another profile than {}'s plan",
                p.display(),
                e.name
            ));
        }
        if !c.synthetic_files.is_empty() {
            synthetic.push(format!(
                "  {}/: {} result(s) marked synthetic, e.g. {}",
                e.name,
                c.synthetic_files.len(),
                c.synthetic_files[0].display()
            ));
        }
        for p in &c.edited_files {
            edited.push(format!(
                "  {}: does not match the content digest it records (edited after its run)",
                p.display()
            ));
        }
    }
    let versions = harness::experiment::report::code_versions(&loaded);
    let mixed = if versions.len() > 1 {
        vec![format!(
            "  {} code versions: {}",
            versions.len(),
            versions
                .iter()
                .map(|(v, n)| format!("{v} ({n})"))
                .collect::<Vec<_>>()
                .join(", ")
        )]
    } else {
        Vec::new()
    };
    note(
        allow_unplanned,
        "not planned",
        "--allow-unplanned",
        unplanned,
    );
    note(allow_synthetic, "synthetic", "--allow-synthetic", synthetic);
    note(
        allow_mixed_commits,
        "made by more than one code version",
        "--allow-mixed-commits",
        mixed,
    );
    if !edited.is_empty() {
        refused.push("edited after their run (restore or delete them; no flag uses them):".into());
        refused.extend(edited);
    }
    if !refused.is_empty() {
        anyhow::bail!(
            "report refuses results under {}, before writing anything:\n{}",
            dir.display(),
            refused.join("\n")
        );
    }
    for flag in &allowed {
        eprintln!("warning: {flag}: results it allows are used; the report's \"Result provenance\" section and warnings say which");
    }
    let out = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dir.join("report"));
    let summary = write_report(dir, &out)?;
    let mut incomplete = Vec::new();
    for (name, kind, c) in &summary.experiments {
        let planned = c
            .planned
            .map(|p| p.to_string())
            .unwrap_or_else(|| "?".into());
        println!(
            "coverage {name} ({kind}): planned {planned}, found {}, missing {}, unplanned {}, duplicates {}, misnamed {}, unreadable {}",
            c.found,
            c.missing,
            c.unplanned,
            c.duplicates,
            c.misnamed,
            c.unreadable.len()
        );
        if !c.is_complete() {
            incomplete.push(name.clone());
        }
    }
    for v in &summary.verdicts {
        println!("{}: {}", v.id, v.verdict.label());
    }
    for w in &summary.warnings {
        eprintln!("warning: {w}");
    }
    println!(
        "wrote {} files under {}",
        summary.files.len(),
        out.display()
    );
    if summary.experiments.is_empty() {
        bail!("no experiment folders under {}", dir.display());
    }
    if require_complete && !incomplete.is_empty() {
        bail!("incomplete experiments: {}", incomplete.join(", "));
    }
    Ok(())
}
