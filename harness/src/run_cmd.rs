//! CLI glue of `consistency-il run` and `consistency-il calibrate`.

use anyhow::{bail, Context, Result};
use clap::Args;
use harness::env::EnvKind;
use harness::noise::NoiseSpec;
use harness::run::{execute_with_overrides, Method, Overrides, Profile, ProgressEvent, RequeryMode, RunConfig, Stage};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `consistency-il run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Environment: lander or panda.
    #[arg(long)]
    env: EnvKind,
    /// Method: bc, thrifty, similarity-only, no-requery or full.
    #[arg(long)]
    method: Method,
    /// Bootstrap demonstrations.
    #[arg(long, default_value_t = 10)]
    demos: usize,
    /// Bootstrap-demo noise: none, low, medium, high, or a magnitude sigma (p = 1 unless --demo-p).
    #[arg(long, default_value = "medium", value_parser = parse_noise)]
    demo_noise: NoiseSpec,
    /// Probability that a demo label is corrupted (overrides the level's p = 1).
    #[arg(long)]
    demo_p: Option<f32>,
    /// Online-feedback noise: none, low, medium, high, or a magnitude sigma (p = 1 unless --feedback-p).
    #[arg(long, default_value = "medium", value_parser = parse_noise)]
    feedback_noise: NoiseSpec,
    /// Probability that a feedback label is corrupted (overrides the level's p = 1).
    #[arg(long)]
    feedback_p: Option<f32>,
    /// Requery resolution of the full method: proposal (substitute memory chunk) or expert.
    #[arg(long, default_value = "proposal", value_parser = parse_requery)]
    requery: RequeryMode,
    /// Budget profile: paper (default budget) or quick (smoke runs).
    #[arg(long, default_value = "paper", value_parser = parse_profile)]
    profile: Profile,
    /// Run seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override a setting, e.g. `--set iterations=2 --set tau_a=0.4` (names as in the JSON `settings`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write the JSON result here (default: stdout).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn parse_noise(s: &str) -> Result<NoiseSpec, String> {
    NoiseSpec::parse(s).map_err(|e| e.to_string())
}

fn parse_requery(s: &str) -> Result<RequeryMode, String> {
    match s {
        "proposal" => Ok(RequeryMode::Proposal),
        "expert" => Ok(RequeryMode::Expert),
        other => Err(format!("unknown requery mode {other:?} (expected proposal or expert)")),
    }
}

fn parse_profile(s: &str) -> Result<Profile, String> {
    match s {
        "quick" => Ok(Profile::Quick),
        "paper" => Ok(Profile::Paper),
        other => Err(format!("unknown profile {other:?} (expected quick or paper)")),
    }
}

/// Parses `KEY=VALUE` pairs into [`Overrides`] (unknown keys and bad values are errors).
pub fn parse_overrides(pairs: &[String]) -> Result<Overrides> {
    let mut map = serde_json::Map::new();
    for pair in pairs {
        let Some((k, v)) = pair.split_once('=') else { bail!("--set expects KEY=VALUE, got {pair:?}") };
        let value: serde_json::Value =
            serde_json::from_str(v.trim()).with_context(|| format!("--set {k}: {v:?} is not a number"))?;
        map.insert(k.trim().to_string(), value);
    }
    serde_json::from_value(serde_json::Value::Object(map)).context("--set")
}

fn progress_bar(label: String) -> (ProgressBar, impl Fn(ProgressEvent)) {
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
        let sr = e.success_rate.map(|s| format!(" success {:.0}%", s * 100.0)).unwrap_or_default();
        b.set_message(format!("iteration {}/{} {stage}{sr}", e.iteration, e.iterations));
    };
    (bar, report)
}

/// `consistency-il run`.
pub fn run(args: RunArgs) -> Result<()> {
    let mut config = RunConfig::new(args.env, args.method);
    config.demos = args.demos;
    config.demo_noise = args.demo_noise;
    if let Some(p) = args.demo_p {
        config.demo_noise.p = p;
    }
    config.feedback_noise = args.feedback_noise;
    if let Some(p) = args.feedback_p {
        config.feedback_noise.p = p;
    }
    config.requery = args.requery;
    config.profile = args.profile;
    config.seed = args.seed;
    let overrides = parse_overrides(&args.set)?;
    config.validate()?;
    let (bar, report) = progress_bar(format!("{} {} seed {}", config.env, config.method, config.seed));
    let result = execute_with_overrides(&config, &overrides, &report)?;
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
        Some(path) => std::fs::write(&path, json + "\n").with_context(|| format!("writing {}", path.display()))?,
        None => println!("{json}"),
    }
    Ok(())
}
