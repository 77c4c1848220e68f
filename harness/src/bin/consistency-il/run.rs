//! `consistency-il run`: one learning run from command-line arguments.

use anyhow::{Context, Result};
use clap::Args;
use harness::env::EnvKind;
use harness::labels::LabelRecord;
use harness::noise::Noise;
use harness::run::{
    execute, execute_recording_labels, requery, Method, NoiseSemantics, Profile, ProgressEvent,
    RuleFamily, RunConfig, SettingOverrides, Stage,
};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `consistency-il run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Environment: lander or panda.
    #[arg(long)]
    env: EnvKind,
    /// Method: bc, thrifty, similarity-only, no-requery, full, oracle (clean labels: the ceiling),
    /// or an alternative to the filter: huber, small-loss, ensemble-weight, idm-relabel
    /// (docs/method.md; thresholds by --set, e.g. huber_delta=0.3).
    #[arg(long)]
    method: Method,
    /// Bootstrap demonstrations.
    #[arg(long, default_value_t = 10)]
    demos: usize,
    /// Bootstrap-demo noise: none, low, medium, high, or a magnitude sigma (p = 1 unless --demo-p;
    /// none is sigma 0, p 0), or a human-like error model (slip, gripper-timing, lag, drift,
    /// overshoot, hesitation, mix; parameters as lag:steps=5; docs/method.md).
    #[arg(long, default_value = "medium", allow_hyphen_values = true)]
    demo_noise: Noise,
    /// Probability that a Gaussian demo label is corrupted (overrides the level's p; an error with
    /// a human-like model).
    #[arg(long, allow_hyphen_values = true)]
    demo_p: Option<f32>,
    /// Online-feedback noise: none, low, medium, high, or a magnitude sigma (p = 1 unless
    /// --feedback-p; none is sigma 0, p 0), or a human-like error model (slip, gripper-timing,
    /// lag, drift, overshoot, hesitation, mix; parameters as slip:rate=0.2,steps=1;
    /// docs/method.md).
    #[arg(long, default_value = "medium", allow_hyphen_values = true)]
    feedback_noise: Noise,
    /// Probability that a Gaussian feedback label is corrupted (overrides the level's p; an error
    /// with a human-like model).
    #[arg(long, allow_hyphen_values = true)]
    feedback_p: Option<f32>,
    /// Requery resolution of the full method: proposal (substitute the memory chunk), expert (ask
    /// again) or drop.
    #[arg(long, default_value = "proposal", value_parser = requery::parse)]
    requery: consistency_core::RequeryPolicy,
    /// Rule family of the consistency methods: consensus (the project's), paper (literal) or auto
    /// (the consensus rule configured per run from the data, docs/consensus.md).
    #[arg(long, default_value = "consensus")]
    rule: RuleFamily,
    /// Feedback noise semantics: executed (the noisy label is what the robot does) or recorded
    /// (the clean action is executed, only the label is noisy).
    #[arg(long, default_value = "executed")]
    noise_semantics: NoiseSemantics,
    /// Budget profile: paper (default budget) or quick (smoke runs).
    #[arg(long, default_value = "paper")]
    profile: Profile,
    /// Run seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override a setting by its name in the JSON `settings`, e.g. `--set iterations=2 --set
    /// rule.tau_a=0.4` (as under `[settings]` in an experiment config).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write the JSON result here (default: stdout).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also write every online label as one JSON line here: raw, clean, admitted, the consensus
    /// rule's consensus, the learner's prediction and novelty (`harness::labels::LabelRecord`;
    /// for analysis such as scripts/reference-agreement.py). The result is the same with or
    /// without it.
    #[arg(long)]
    dump_labels: Option<PathBuf>,
}

impl RunArgs {
    /// The run's config (not yet resolved).
    fn config(&self) -> Result<RunConfig> {
        let mut config = RunConfig::new(self.env, self.method);
        config.demos = self.demos;
        config.demo_noise = self.demo_noise;
        if let Some(p) = self.demo_p {
            config.demo_noise = config.demo_noise.with_p(p).context("--demo-p")?;
        }
        config.feedback_noise = self.feedback_noise;
        if let Some(p) = self.feedback_p {
            config.feedback_noise = config.feedback_noise.with_p(p).context("--feedback-p")?;
        }
        config.requery = self.requery;
        config.rule = self.rule;
        config.noise_semantics = self.noise_semantics;
        config.profile = self.profile;
        config.seed = self.seed;
        config.settings = SettingOverrides::from_pairs(&self.set).context("--set")?;
        Ok(config)
    }
}

/// A progress bar on stderr for one run, and the callback that moves it.
pub fn progress_bar(label: String) -> (ProgressBar, impl Fn(ProgressEvent)) {
    let bar = ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{elapsed_precise}] {bar:30} {percent:>3}% {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(label);
    let b = bar.clone();
    let report = move |e: ProgressEvent| {
        b.set_position((e.fraction() * 1000.0) as u64);
        let stage = match e.stage {
            Stage::Demos => "demos",
            Stage::Encoder => "encoder",
            Stage::Collect => "collect",
            Stage::Train => "train",
            Stage::Evaluate => "evaluate",
            _ => "done",
        };
        let sr = e
            .success_rate
            .map(|s| format!(" success {:.0}%", s * 100.0))
            .unwrap_or_default();
        b.set_message(format!(
            "iteration {}/{} {stage}{sr}",
            e.iteration, e.iterations
        ));
    };
    (bar, report)
}

/// Fails now, not after the run, when `path` cannot be written: its folder must exist and accept
/// a new file.
fn check_writable(path: &std::path::Path) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    anyhow::ensure!(
        dir.is_dir(),
        "--out {}: folder {} does not exist",
        path.display(),
        dir.display()
    );
    let probe = dir.join(format!(
        ".consistency-il-write-check-{}",
        std::process::id()
    ));
    std::fs::write(&probe, b"").with_context(|| {
        format!(
            "--out {}: folder {} is not writable",
            path.display(),
            dir.display()
        )
    })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes `records` to `path` as JSON Lines.
fn write_label_records(path: &std::path::Path, records: &[LabelRecord]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    for record in records {
        serde_json::to_writer(&mut w, record)?;
        w.write_all(b"\n")?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// `consistency-il run`.
pub fn run(args: RunArgs) -> Result<()> {
    let config = args.config()?;
    for path in args.out.iter().chain(&args.dump_labels) {
        check_writable(path)?;
    }
    let (bar, report) = progress_bar(format!(
        "{} {} seed {}",
        config.env, config.method, config.seed
    ));
    let result = match &args.dump_labels {
        None => execute(&config, &report)?,
        Some(path) => {
            let (result, records) = execute_recording_labels(&config, &report)?;
            write_label_records(path, &records)?;
            result
        }
    };
    bar.finish_and_clear();
    eprintln!(
        "{} {} seed {}: success {:.1}%, return {:.1}, expert steps {}, {:.1} s",
        config.env,
        config.method,
        config.seed,
        result.success_rate * 100.0,
        result.mean_return,
        result.expert_steps,
        result.wall_seconds
    );
    let json = serde_json::to_string_pretty(&result)?;
    match args.out {
        Some(path) => std::fs::write(&path, json + "\n")
            .with_context(|| format!("writing {}", path.display()))?,
        None => println!("{json}"),
    }
    Ok(())
}
