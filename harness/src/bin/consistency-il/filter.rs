//! `consistency-il filter`: the filter service's settings from a TOML file, `--set` pairs and a few
//! flags. Every setting has one name, the same in the file and in `--set` (see
//! [`harness::protocol::FilterSettings`]).

use anyhow::Result;

/// Arguments of `consistency-il filter`.
#[derive(Debug, clap::Args)]
pub struct FilterArgs {
    /// TOML settings file: `admission` (the rule), `encoder`, `capacity`, `requery`, and the
    /// threshold tables `[rule]` (the paper rule: tau_sim, tau_a, tau_frac, k, rho, tau_r) and
    /// `[consensus]` (k_segments, tau_sim, k_steps, radius, min_support, z, tau_floor, tau_a,
    /// chunk_frac, chunk_support, ridge); tables may be partial. `--set` and the flags override it.
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    /// Admission rule: consistency (the paper's, default), consensus, similarity or admit-all.
    #[arg(long, value_enum)]
    rule: Option<harness::protocol::RuleKind>,
    /// Built-in encoder for requests without an embedding: none (default), mean-pool or context.
    #[arg(long, value_enum)]
    encoder: Option<harness::protocol::EncoderKind>,
    /// Override a setting by name, e.g. `--set rule.tau_sim=0.95 --set consensus.radius=1.0
    /// --set requery=drop` (the names of the TOML file; the thresholds named as in a run's
    /// `settings`).
    #[arg(long = "set", value_name = "NAME=VALUE", allow_hyphen_values = true)]
    set: Vec<String>,
}

/// The service settings: the defaults, the `--config` file, the `--set` pairs, then the flags.
pub fn settings(a: FilterArgs) -> Result<harness::protocol::FilterSettings> {
    use anyhow::Context;
    let mut s = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            harness::protocol::FilterSettings::from_toml(&text)?
        }
        None => harness::protocol::FilterSettings::default(),
    }
    .with_pairs(&a.set)
    .context("--set")?;
    s.admission = a.rule.unwrap_or(s.admission);
    s.encoder = a.encoder.unwrap_or(s.encoder);
    Ok(s)
}
