//! `consistency-il play` (a supervisor in the loop from a browser) and `consistency-il replay`
//! (any rule on a recorded session's takeovers).

use anyhow::{Context, Result};
use clap::Args;
use harness::env::EnvKind;
use harness::noise::{Noise, NoiseSpec};
use harness::play::dataset::read_session;
use harness::play::replay::{replay as replay_session, ReplayReport};
use harness::run::{requery, Method, Profile, RuleFamily, RunConfig, SettingOverrides};
use std::path::PathBuf;

/// The learner's settings, shared by `play` and `bench play`.
#[derive(Debug, Args)]
pub struct LearnerArgs {
    /// Method: thrifty, similarity-only, no-requery or full.
    #[arg(long, default_value = "full")]
    method: Method,
    /// Rule family of the consistency methods: consensus or paper.
    #[arg(long, default_value = "consensus")]
    rule: RuleFamily,
    /// Requery resolution of `full`: proposal (substitute the consensus), expert (replay the
    /// block for the supervisor to relabel) or drop.
    #[arg(long, default_value = "proposal", value_parser = requery::parse)]
    requery: consistency_core::RequeryPolicy,
    /// Bootstrap demonstrations by the scripted expert.
    #[arg(long, default_value_t = 10)]
    demos: usize,
    /// Noise on the bootstrap demonstrations: none, low, medium, high or a sigma.
    #[arg(long, default_value = "none", allow_hyphen_values = true)]
    demo_noise: NoiseSpec,
    /// Budget profile: quick (short rounds, a quick bootstrap) or paper.
    #[arg(long, default_value = "quick")]
    profile: Profile,
    /// Seed of the learner, the episodes' layouts and the robot supervisor's noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override a setting, e.g. `--set steps_per_iteration=500` (as for `run`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

impl LearnerArgs {
    /// The learner's run config on `env`.
    pub fn config(&self, env: EnvKind) -> Result<RunConfig> {
        let mut c = RunConfig::new(env, self.method);
        c.rule = self.rule;
        c.requery = self.requery;
        c.demos = self.demos;
        c.demo_noise = self.demo_noise.into();
        c.profile = self.profile;
        c.seed = self.seed;
        c.settings = SettingOverrides::from_pairs(&self.set).context("--set")?;
        Ok(c)
    }
}

/// Arguments of `consistency-il play`.
#[derive(Debug, Args)]
pub struct PlayArgs {
    /// Environment: lander or panda.
    #[arg(long)]
    env: EnvKind,
    #[command(flatten)]
    learner: LearnerArgs,
    /// Port on 127.0.0.1 (0: any free port).
    #[arg(long, default_value_t = 8034)]
    port: u16,
    /// Let the scripted expert with this feedback noise supervise instead of a person: any
    /// `run --feedback-noise` (none, low, medium, high, a sigma, or a human-like error model such
    /// as slip or lag:steps=5), drawn as a run's feedback noise is: sigma times the run's
    /// noise_scale per dimension (Panda: 1/3 by default), one noise process per takeover, from
    /// the run's feedback-noise stream of --seed.
    #[arg(long, allow_hyphen_values = true, value_name = "NOISE")]
    robot_supervisor: Option<Noise>,
    /// The session file (default: `play-ENV-UNIXSECONDS.jsonl` in the current folder; never
    /// overwritten).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Stop after this many episodes (default: on Ctrl-C).
    #[arg(long)]
    episodes: Option<u64>,
    /// Wait for the learner after each episode (filtering, retraining) before the next starts:
    /// a reproducible session with a robot supervisor.
    #[arg(long)]
    synchronous: bool,
}

/// `consistency-il play`.
pub fn play(args: PlayArgs) -> Result<()> {
    let config = args.learner.config(args.env)?;
    let out = args.out.unwrap_or_else(|| {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        PathBuf::from(format!("play-{}-{secs}.jsonl", args.env))
    });
    anyhow::ensure!(
        !out.exists(),
        "{} exists: a session file is never overwritten",
        out.display()
    );
    eprintln!(
        "training the first policy ({} demos, profile {})...",
        config.demos, config.profile
    );
    let options = harness::play::server::ServerOptions {
        runner: harness::play::runner::RunnerConfig {
            config,
            robot: args.robot_supervisor,
            out,
            synchronous: args.synchronous,
        },
        port: args.port,
        stop_after: args.episodes,
        stop: Default::default(),
    };
    let totals = harness::play::server::serve(options, |addr, path| {
        println!("{}", harness::play::server::url(addr));
        eprintln!(
            "open {} in a browser (Ctrl-C stops); recording to {}",
            harness::play::server::url(addr),
            path.display()
        );
    })?;
    eprintln!(
        "stopped: {} episodes, {} filtered, {} labels offered, {} admitted, {} changed, {} dropped, {} rounds",
        totals.episodes,
        totals.filtered,
        totals.labels.offered,
        totals.labels.admitted,
        totals.labels.changed,
        totals.labels.dropped,
        totals.rounds
    );
    Ok(())
}

/// Arguments of `consistency-il replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The session file written by `play`.
    session: PathBuf,
    /// Method to replay (default: the recorded one).
    #[arg(long)]
    method: Option<Method>,
    /// Rule family (default: the recorded one).
    #[arg(long)]
    rule: Option<RuleFamily>,
    /// Requery resolution (default: the recorded one).
    #[arg(long, value_parser = requery::parse)]
    requery: Option<consistency_core::RequeryPolicy>,
    /// Override a setting on top of the recorded ones, e.g. `--set consensus.radius=0.5`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Print the report (with every episode's decisions) as JSON.
    #[arg(long)]
    json: bool,
}

/// `consistency-il replay`.
pub fn replay(args: ReplayArgs) -> Result<()> {
    let data = read_session(&args.session)?;
    let mut config = data.header.config.clone();
    if let Some(m) = args.method {
        config.method = m;
    }
    if let Some(r) = args.rule {
        config.rule = r;
    }
    if let Some(r) = args.requery {
        config.requery = r;
    }
    if !args.set.is_empty() {
        let extra = SettingOverrides::from_pairs(&args.set).context("--set")?;
        config.settings = config.settings.merged(&extra);
    }
    let report = replay_session(&data, &config)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&args.session, &data.partial.len(), &report);
    }
    if let Some(c) = &report.recorded {
        anyhow::ensure!(
            c.identical == c.compared,
            "the replay differs from the recorded decisions (first at episode {:?})",
            c.first_difference
        );
    }
    Ok(())
}

fn print_report(path: &std::path::Path, partial: &usize, r: &ReplayReport) {
    let f = &r.filter;
    let l = &r.labels;
    println!(
        "session {} / {} {} ({} rule) / {} episodes ({} with takeovers; {} partial skipped)",
        path.display(),
        r.config.env,
        r.config.method,
        r.config.rule,
        r.episodes,
        r.with_takeovers,
        partial
    );
    println!(
        "labels   offered {}, admitted {}, changed {}, dropped {}",
        l.offered, l.admitted, l.changed, l.dropped
    );
    println!(
        "blocks   kept {}, corrected {}, requeried {}, discarded {}, passed through {}; steps changed {}, requeries dropped {}",
        f.kept, f.corrected, f.requeried, f.discarded, f.passed_through, f.steps_changed, f.requery_dropped
    );
    let q = &r.relabels;
    if q.asked > 0 {
        println!(
            "requeries asked {}: relabelled from the session {}, declined {}, not relabelled in the session {} (dropped)",
            q.asked, q.answered, q.declined, q.unrecorded
        );
    }
    match &r.recorded {
        Some(c) => println!(
            "recorded decisions: {} of {} episodes identical{}",
            c.identical,
            c.compared,
            c.first_difference
                .map(|i| format!(" (first difference: episode {i})"))
                .unwrap_or_default()
        ),
        None => println!("recorded decisions: not compared (another rule than the session's)"),
    }
}
