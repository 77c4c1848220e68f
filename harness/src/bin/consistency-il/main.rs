//! The `consistency-il` command-line program: argument parsing and printing over the `harness`
//! library (one module per command family).

mod allocator;
mod calibrate;
mod filter;
#[cfg(feature = "play")]
mod play;
mod reproduce;
mod run;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use harness::env::{evaluate::evaluate_kind, EnvKind, EnvReport, PolicyKind, Wind};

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
    /// `--learner synthetic` replaces the learner by the deterministic synthetic fixture (a test
    /// aid, see docs/cluster.md).
    Reproduce(reproduce::ReproduceArgs),
    /// Tables, figures and hypothesis verdicts from the results under DIR.
    Report(reproduce::ReportArgs),
    /// Run a policy in an environment and print success rate, returns and steps per second.
    Env(EnvArgs),
    /// Serve the consistency filter over JSON Lines on stdin/stdout (protocol version 2).
    ///
    /// One request per line, one response per line, in order. Ops: `insert` (store a trusted
    /// segment: states, actions, optional rewards, contexts and embedding), `decide` (decide a
    /// segment against the memory; `"admit":true` also resolves and stores it), `seed_demo` (store a
    /// bootstrap demo in windows of `segment_len` steps), `filter_episode` (states, actions and
    /// per-step `expert` flags: every takeover cut into candidates, decided, resolved and stored;
    /// answers the admitted labels), `save` / `load` (the memory as a snapshot file at `path`) and
    /// `stats` (memory size, decision and filter counts, settings, protocol version). Actions are
    /// rows (`[[..],[..]]`) everywhere. Every request may carry an `id`, echoed in its response. A
    /// bad line (not UTF-8, not JSON, not a valid request) gets `{"error":..,"line":N}` and changes
    /// nothing; only end of input ends the service. `seed_demo` and `filter_episode` need a built-in
    /// encoder (`--encoder context` or `mean-pool`). Reference and JSON Schemas: docs/protocol.md.
    #[command(after_long_help = filter::defaults_help())]
    Filter(filter::FilterArgs),
    /// Print benchmark tables (run with --release on an idle machine).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// One learning run (BC, ThriftyDAgger or a Consistency-IL variant); prints or writes its JSON result.
    Run(run::RunArgs),
    /// Calibrate α, L, τ_sim and τ_a on seeds >= 1000 (the procedure of docs/method.md).
    Calibrate(calibrate::CalibrateArgs),
    /// Supervise a learner from a browser: a local web server shows the scene live, the learner's
    /// novelty and risk, and the filter's decisions on your takeovers; the session is saved as a
    /// dataset (docs/play.md). Prints the page's URL.
    #[cfg(feature = "play")]
    Play(play::PlayArgs),
    /// Rerun any rule on the takeovers of a session recorded by `play`; prints the label
    /// statistics (what is knowable without ground truth) and whether the recorded rule's
    /// decisions are reproduced. Exits non-zero when they are not.
    #[cfg(feature = "play")]
    Replay(play::ReplayArgs),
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
        /// Decisions timed per rule and size (default: 2,000,000 / size, within 200..=20,000).
        #[arg(long)]
        decisions: Option<usize>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Key-to-step latency of `play` on the loopback, and frames per second delivered to
    /// concurrent viewers (a real server; the bench's client takes over).
    #[cfg(feature = "play")]
    Play {
        /// Environment: lander or panda.
        #[arg(long, default_value = "lander")]
        env: EnvKind,
        /// Seconds measured (after one second of warm-up).
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Read-only viewers.
        #[arg(long, default_value_t = 8)]
        viewers: usize,
        #[command(flatten)]
        learner: play::LearnerArgs,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// One default learning run per environment and method family, seed 0, on one thread, with
    /// the seconds spent in each stage.
    Learn {
        /// Budget profile: paper (default budget) or quick.
        #[arg(long, default_value = "paper")]
        profile: harness::run::Profile,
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
    /// Lander only: Gymnasium's wind_power (N; 0, the default here, is calm; Gymnasium's windy
    /// default 15, which `run` and `reproduce` use on the lander unless lander.wind_power is set).
    #[arg(long, default_value_t = 0.0)]
    wind: f32,
    /// Lander only: Gymnasium's turbulence_power (N·m; default 0; Gymnasium's windy default 1.5).
    #[arg(long, default_value_t = 0.0)]
    turbulence: f32,
}

fn main() -> Result<()> {
    allocator::keep_freed_memory();
    // One thread: faster than two for these small networks, and lets two runs share the machine.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let cli = Cli::parse();
    match cli.command {
        Command::Reproduce(args) => reproduce::reproduce(args)?,
        Command::Report(args) => reproduce::report(args)?,
        Command::Env(args) => run_env(&args)?,
        Command::Filter(args) => {
            let mut service = harness::protocol::FilterService::new(filter::settings(args)?)?;
            service.serve(std::io::stdin().lock(), std::io::stdout().lock())?;
        }
        Command::Bench {
            what:
                BenchWhat::Core {
                    sizes,
                    dim,
                    k,
                    decisions,
                    json,
                },
        } => {
            anyhow::ensure!(dim > 0 && k > 0, "--dim and --k must be at least 1");
            anyhow::ensure!(decisions != Some(0), "--decisions must be at least 1");
            let rows = harness::bench::bench_core(&sizes, dim, k, 0, decisions);
            if json {
                println!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                print!("{}", harness::bench::core_table(&rows));
            }
        }
        Command::Bench {
            what: BenchWhat::Learn { profile, json },
        } => {
            let rows = harness::bench::bench_learn(profile)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rows)?);
            } else {
                print!("{}", harness::bench::learn_table(&rows));
            }
        }
        #[cfg(feature = "play")]
        Command::Bench {
            what:
                BenchWhat::Play {
                    env,
                    seconds,
                    viewers,
                    learner,
                    json,
                },
        } => {
            let r = harness::play::bench::bench_play(learner.config(env)?, seconds, viewers)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "play {} at {} Hz, {:.0} s: {} input changes, key-to-step latency p50 {:.1} ms, p95 {:.1} ms, max {:.1} ms",
                    r.env, r.step_hz, r.seconds, r.inputs, r.latency_p50_ms, r.latency_p95_ms, r.latency_max_ms
                );
                println!(
                    "{} viewers: {:.1} to {:.1} frames per second (the session steps at {} Hz)",
                    r.viewers, r.viewer_fps_min, r.viewer_fps_max, r.step_hz
                );
            }
        }
        Command::Run(args) => run::run(args)?,
        #[cfg(feature = "play")]
        Command::Play(args) => play::play(args)?,
        #[cfg(feature = "play")]
        Command::Replay(args) => play::replay(args)?,
        Command::Calibrate(args) => calibrate::calibrate(args)?,
    }
    Ok(())
}

fn run_env(args: &EnvArgs) -> Result<()> {
    let wind = Wind::new(args.wind, args.turbulence)?;
    let report = evaluate_kind(args.env, wind, args.policy, args.episodes, args.seed)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&EnvJson {
                env: args.env,
                wind,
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
    /// Left out when calm, as before the wind existed.
    #[serde(skip_serializing_if = "Wind::is_calm")]
    wind: Wind,
    policy: PolicyKind,
    #[serde(flatten)]
    report: &'a EnvReport,
}

fn print_report(args: &EnvArgs, r: &EnvReport) {
    println!(
        "env {} / policy {} / {} episodes from seed {}",
        args.env, args.policy, r.episodes, r.seed
    );
    if args.wind != 0.0 || args.turbulence != 0.0 {
        println!(
            "wind             {} (turbulence {})",
            args.wind, args.turbulence
        );
    }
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
