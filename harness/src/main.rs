//! The `consistency-il` command-line program.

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
enum Command {}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {}
}
