//! The `consistency-il` command-line program.

mod reproduce_cmd;
mod run_cmd;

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
    /// Run the paper's experiments (resumable: finished runs are skipped).
    ///
    /// Results go to `OUT/<experiment>/<config hash>.json`, one file per run, written atomically.
    /// Set CONSISTENCY_IL_FAKE_RUNS=1 to replace the learner by the deterministic synthetic fixture
    /// (a test aid, see docs/cluster.md).
    Reproduce(reproduce_cmd::ReproduceArgs),
    /// Tables, figures and hypothesis verdicts from the results under DIR.
    Report(reproduce_cmd::ReportArgs),
    /// Run a policy in an environment and print success rate, returns and steps per second.
    Env(EnvArgs),
    /// Serve the consistency filter over JSON Lines on stdin/stdout (see `harness::protocol`).
    Filter(FilterArgs),
    /// Print benchmark tables (run with --release on an idle machine).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// One learning run (BC, ThriftyDAgger or a Consistency-IL variant); prints or writes its JSON result.
    Run(run_cmd::RunArgs),
    /// Calibrate α, L, τ_sim and τ_a on seeds >= 1000 (the procedure of docs/method.md).
    Calibrate(run_cmd::CalibrateArgs),
}

#[derive(Debug, clap::Args)]
struct FilterArgs {
    /// TOML settings file (keys: rule, encoder, capacity, requery, and under `[consistency]`: tau_sim, tau_a,
    /// tau_frac, k, rho, tau_r). Flags override it.
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    /// Admission rule.
    #[arg(long, value_enum)]
    rule: Option<harness::protocol::RuleKind>,
    /// Built-in encoder for requests without an embedding.
    #[arg(long, value_enum)]
    encoder: Option<harness::protocol::EncoderKind>,
    /// Requery resolution.
    #[arg(long, value_enum)]
    requery: Option<harness::protocol::ServiceRequery>,
    /// Memory capacity (oldest-first eviction).
    #[arg(long)]
    capacity: Option<usize>,
    /// Similarity threshold τ_sim.
    #[arg(long)]
    tau_sim: Option<f32>,
    /// Action threshold τ_a.
    #[arg(long)]
    tau_a: Option<f32>,
    /// Conflict fraction τ_frac.
    #[arg(long)]
    tau_frac: Option<f32>,
    /// Neighbours k.
    #[arg(long)]
    k: Option<usize>,
    /// Correctable fraction ρ.
    #[arg(long)]
    rho: Option<f32>,
    /// Reward exemption τ_r.
    #[arg(long)]
    tau_r: Option<f32>,
}

fn filter_settings(a: FilterArgs) -> Result<harness::protocol::FilterSettings> {
    use anyhow::Context;
    let mut s = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            harness::protocol::FilterSettings::from_toml(&text)?
        }
        None => harness::protocol::FilterSettings::default(),
    };
    s.rule = a.rule.unwrap_or(s.rule);
    s.encoder = a.encoder.unwrap_or(s.encoder);
    s.requery = a.requery.unwrap_or(s.requery);
    s.capacity = a.capacity.or(s.capacity);
    let c = &mut s.consistency;
    c.tau_sim = a.tau_sim.unwrap_or(c.tau_sim);
    c.tau_a = a.tau_a.unwrap_or(c.tau_a);
    c.tau_frac = a.tau_frac.unwrap_or(c.tau_frac);
    c.k = a.k.unwrap_or(c.k);
    c.rho = a.rho.unwrap_or(c.rho);
    c.tau_r = a.tau_r.or(c.tau_r);
    Ok(s)
}

#[derive(Debug, Subcommand)]
enum BenchWhat {
    /// Decision latency and insert throughput of consistency-core.
    Core {
        /// Memory sizes to time.
        #[arg(long, value_delimiter = ',', default_value = "1000,10000,100000")]
        sizes: Vec<usize>,
        /// Embedding dimension.
        #[arg(long, default_value_t = 64)]
        dim: usize,
        /// Neighbours retrieved.
        #[arg(long, default_value_t = 5)]
        k: usize,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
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
    // One thread: faster than two for these small networks, and lets two runs share the machine.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let cli = Cli::parse();
    match cli.command {
        Command::Reproduce(args) => reproduce_cmd::reproduce(args)?,
        Command::Report(args) => reproduce_cmd::report(args)?,
        Command::Env(args) => run_env(&args)?,
        Command::Filter(args) => {
            let mut service = harness::protocol::FilterService::new(filter_settings(args)?)?;
            service.serve(std::io::stdin().lock(), std::io::stdout().lock())?;
        }
        Command::Bench {
            what:
                BenchWhat::Core {
                    sizes,
                    dim,
                    k,
                    json,
                },
        } => {
            anyhow::ensure!(dim > 0 && k > 0, "--dim and --k must be at least 1");
            let rows = harness::bench::bench_core(&sizes, dim, k, 0);
            if json {
                println!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                print!("{}", harness::bench::core_table(&rows));
            }
        }
        Command::Run(args) => run_cmd::run(args)?,
        Command::Calibrate(args) => run_cmd::calibrate(args)?,
    }
    Ok(())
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
