//! The `consistency-il` command-line program.

mod run_cmd;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// Consistency-IL: a consistency-aware filter for interactive imitation learning.
#[derive(Debug, Parser)]
#[command(name = "consistency-il", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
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

fn main() -> Result<()> {
    // One thread: faster than two for these small networks, and lets two runs share the machine.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let cli = Cli::parse();
    match cli.command {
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
