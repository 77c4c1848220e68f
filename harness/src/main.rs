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
    /// One learning run (BC, ThriftyDAgger or a Consistency-IL variant); prints or writes its JSON result.
    Run(run_cmd::RunArgs),
}

fn main() -> Result<()> {
    // One thread: faster than two for these small networks, and lets two runs share the machine.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => run_cmd::run(args),
    }
}
