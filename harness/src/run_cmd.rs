//! CLI glue of `consistency-il run` and `consistency-il calibrate`.

use anyhow::{bail, Context, Result};
use clap::Args;
use harness::env::EnvKind;
use harness::noise::NoiseSpec;
use harness::run::{
    execute_with_overrides, Method, NoiseSemantics, Overrides, Profile, ProgressEvent, RequeryMode,
    RuleFamily, RunConfig,
    Stage,
};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `consistency-il run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Environment: lander or panda.
    #[arg(long)]
    env: EnvKind,
    /// Method: bc, thrifty, similarity-only, no-requery, full or oracle (clean labels: the ceiling).
    #[arg(long)]
    method: Method,
    /// Bootstrap demonstrations.
    #[arg(long, default_value_t = 10)]
    demos: usize,
    /// Bootstrap-demo noise: none, low, medium, high, or a magnitude sigma (p = 1 unless --demo-p).
    #[arg(long, default_value = "medium", value_parser = parse_noise, allow_hyphen_values = true)]
    demo_noise: NoiseSpec,
    /// Probability that a demo label is corrupted (overrides the level's p = 1).
    #[arg(long, allow_hyphen_values = true)]
    demo_p: Option<f32>,
    /// Online-feedback noise: none, low, medium, high, or a magnitude sigma (p = 1 unless --feedback-p).
    #[arg(long, default_value = "medium", value_parser = parse_noise, allow_hyphen_values = true)]
    feedback_noise: NoiseSpec,
    /// Probability that a feedback label is corrupted (overrides the level's p = 1).
    #[arg(long, allow_hyphen_values = true)]
    feedback_p: Option<f32>,
    /// Requery resolution of the full method: proposal (substitute memory chunk) or expert.
    #[arg(long, default_value = "proposal", value_parser = parse_requery)]
    requery: RequeryMode,
    /// Rule family of the consistency methods: consensus (the project's) or paper (literal).
    #[arg(long, default_value = "consensus", value_parser = str::parse::<RuleFamily>)]
    rule: RuleFamily,
    /// Feedback noise semantics: executed (the noisy label is what the robot does) or recorded
    /// (the clean action is executed, only the label is noisy).
    #[arg(long, default_value = "executed", value_parser = str::parse::<NoiseSemantics>)]
    noise_semantics: NoiseSemantics,
    /// Budget profile: paper (default budget) or quick (smoke runs).
    #[arg(long, default_value = "paper", value_parser = str::parse::<Profile>)]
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
        other => Err(format!(
            "unknown requery mode {other:?} (expected proposal or expert)"
        )),
    }
}

/// Parses `KEY=VALUE` pairs into [`Overrides`] (unknown keys and bad values are errors).
pub fn parse_overrides(pairs: &[String]) -> Result<Overrides> {
    let mut map = serde_json::Map::new();
    for pair in pairs {
        let Some((k, v)) = pair.split_once('=') else {
            bail!("--set expects KEY=VALUE, got {pair:?}")
        };
        let value: serde_json::Value = serde_json::from_str(v.trim())
            .with_context(|| format!("--set {k}: {v:?} is not a number"))?;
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
    config.rule = args.rule;
    config.noise_semantics = args.noise_semantics;
    config.profile = args.profile;
    config.seed = args.seed;
    let overrides = parse_overrides(&args.set)?;
    config.validate()?;
    let (bar, report) = progress_bar(format!(
        "{} {} seed {}",
        config.env, config.method, config.seed
    ));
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
        Some(path) => std::fs::write(&path, json + "\n")
            .with_context(|| format!("writing {}", path.display()))?,
        None => println!("{json}"),
    }
    Ok(())
}

/// Arguments of `consistency-il calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Environment: lander or panda.
    #[arg(long)]
    env: EnvKind,
    /// Calibration seeds start here (must be >= 1000: evaluation uses seeds 0, 1, 2, ...).
    #[arg(long, default_value_t = 1000)]
    first_seed: u64,
    /// Number of calibration seeds.
    #[arg(long, default_value_t = 2)]
    seeds: u64,
    /// Budget profile of the calibration runs.
    #[arg(long, default_value = "paper", value_parser = str::parse::<Profile>)]
    profile: Profile,
    /// Bootstrap-demo noise of the calibration runs.
    #[arg(long, default_value = "medium", value_parser = parse_noise)]
    demo_noise: NoiseSpec,
    /// Online-feedback noise of the calibration runs.
    #[arg(long, default_value = "medium", value_parser = parse_noise)]
    feedback_noise: NoiseSpec,
    /// Candidate target intervention rates α (stage 1).
    #[arg(long, value_delimiter = ',', default_value = "0.02,0.05,0.1")]
    rates: Vec<f32>,
    /// Candidate segment lengths L (stage 1).
    #[arg(long, value_delimiter = ',', default_value = "5,8")]
    lens: Vec<usize>,
    /// Candidate similarity thresholds τ_sim (stage 2).
    #[arg(long, value_delimiter = ',', default_value = "0.9,0.97,0.99")]
    tau_sims: Vec<f32>,
    /// Candidate action thresholds τ_a (stage 2).
    #[arg(long, value_delimiter = ',', default_value = "0.3,0.5")]
    tau_as: Vec<f32>,
}

struct Score {
    success: f64,
    label_error: f64,
    expert_steps: f64,
}

fn score(config: &RunConfig, overrides: &Overrides, first: u64, n: u64) -> Result<Score> {
    let (mut success, mut label_error, mut expert_steps) = (0.0, 0.0, 0.0);
    for seed in first..first + n {
        let mut c = config.clone();
        c.seed = seed;
        let r = execute_with_overrides(&c, overrides, &|_| {})?;
        success += r.success_rate;
        label_error += r.labels.label_error_mean;
        expert_steps += r.expert_steps as f64;
    }
    let n = n as f64;
    Ok(Score {
        success: success / n,
        label_error: label_error / n,
        expert_steps: expert_steps / n,
    })
}

/// `consistency-il calibrate`: the documented two-stage calibration on seeds >= 1000.
///
/// Stage 1 (α, L): ThriftyDAgger under the given noise (default medium demo and feedback noise); pick the pair with the highest
/// mean success (ties: fewer expert steps). Stage 2 (τ_sim, τ_a with τ_frac, k, ρ at their defaults):
/// the `full` method under the same noise with stage 1's α and L; pick the highest mean success
/// (ties: lower label error). Prints one line per candidate and the chosen values.
pub fn calibrate(args: CalibrateArgs) -> Result<()> {
    if args.first_seed < 1000 {
        bail!(
            "calibration seeds must be >= 1000 (evaluation uses 0, 1, 2, ...), got {}",
            args.first_seed
        );
    }
    let (first, n) = (args.first_seed, args.seeds.max(1));
    let mut base = RunConfig::new(args.env, Method::Thrifty);
    base.profile = args.profile;
    base.demo_noise = args.demo_noise;
    base.feedback_noise = args.feedback_noise;
    println!(
        "stage 1: thrifty, demo noise {}, feedback noise {}, seeds {first}..{}",
        base.demo_noise,
        base.feedback_noise,
        first + n - 1
    );
    println!(
        "{:>8} {:>4} {:>9} {:>12} {:>12}",
        "alpha", "L", "success", "label_error", "expert_steps"
    );
    let mut best: Option<(f32, usize, Score)> = None;
    for &rate in &args.rates {
        for &len in &args.lens {
            let o = Overrides {
                target_rate: Some(rate),
                segment_len: Some(len),
                ..Default::default()
            };
            let s = score(&base, &o, first, n)?;
            println!(
                "{rate:>8} {len:>4} {:>9.3} {:>12.4} {:>12.1}",
                s.success, s.label_error, s.expert_steps
            );
            let better = best.as_ref().is_none_or(|(_, _, b)| {
                s.success > b.success || (s.success == b.success && s.expert_steps < b.expert_steps)
            });
            if better {
                best = Some((rate, len, s));
            }
        }
    }
    let Some((rate, len, _)) = best else {
        bail!("no stage-1 candidates")
    };
    println!("chosen: target_rate = {rate}, segment_len = {len}");
    let mut full = base.clone();
    full.method = Method::Full;
    println!("stage 2: full, same noise, target_rate {rate}, segment_len {len}");
    println!(
        "{:>8} {:>6} {:>9} {:>12} {:>12}",
        "tau_sim", "tau_a", "success", "label_error", "expert_steps"
    );
    let mut best2: Option<(f32, f32, Score)> = None;
    for &tau_sim in &args.tau_sims {
        for &tau_a in &args.tau_as {
            let o = Overrides {
                target_rate: Some(rate),
                segment_len: Some(len),
                tau_sim: Some(tau_sim),
                tau_a: Some(tau_a),
                ..Default::default()
            };
            let s = score(&full, &o, first, n)?;
            println!(
                "{tau_sim:>8} {tau_a:>6} {:>9.3} {:>12.4} {:>12.1}",
                s.success, s.label_error, s.expert_steps
            );
            let better = best2.as_ref().is_none_or(|(_, _, b)| {
                s.success > b.success || (s.success == b.success && s.label_error < b.label_error)
            });
            if better {
                best2 = Some((tau_sim, tau_a, s));
            }
        }
    }
    let Some((tau_sim, tau_a, _)) = best2 else {
        bail!("no stage-2 candidates")
    };
    println!("chosen: tau_sim = {tau_sim}, tau_a = {tau_a}");
    Ok(())
}
