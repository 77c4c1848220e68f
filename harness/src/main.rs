//! The `consistency-il` command-line program.

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use harness::env::{evaluate::evaluate_kind, EnvKind, EnvReport, PolicyKind};

/// Consistency-IL: a consistency-aware filter for interactive imitation learning.
#[derive(Debug, Parser)]
#[command(name = "consistency-il", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a policy in an environment and print success rate, returns and steps per second.
    Env(EnvArgs),
}

#[derive(Debug, Args)]
struct EnvArgs {
    /// Environment: lander or panda.
    env: EnvKind,
    /// Policy: expert (the scripted expert) or random (uniform actions, seeded from --seed).
    #[arg(long, default_value = "expert")]
    policy: PolicyKind,
    /// Number of episodes.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of the first episode; episode i uses seed + i.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Env(args) => run_env(&args),
    }
}

fn run_env(args: &EnvArgs) -> Result<()> {
    let report = evaluate_kind(args.env, args.policy, args.episodes, args.seed)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&EnvJson {
                env: args.env,
                policy: args.policy,
                report: &report
            })?
        );
    } else {
        print_report(args, &report);
    }
    Ok(())
}

/// The JSON form of the `env` command's output: the report plus what was run.
#[derive(serde::Serialize)]
struct EnvJson<'a> {
    env: EnvKind,
    policy: PolicyKind,
    #[serde(flatten)]
    report: &'a EnvReport,
}

fn print_report(args: &EnvArgs, r: &EnvReport) {
    println!(
        "env {} / policy {} / {} episodes from seed {}",
        args.env, args.policy, r.episodes, r.seed
    );
    println!("success rate     {:.1}%", 100.0 * r.success_rate);
    println!(
        "mean return      {:.2} (std {:.2})",
        r.mean_return, r.std_return
    );
    println!("median return    {:.2}", r.median_return);
    println!("mean length      {:.1} steps", r.mean_length);
    println!(
        "steps per second {:.0} ({} steps in {:.3} s)",
        r.steps_per_second, r.total_steps, r.elapsed_seconds
    );
}
