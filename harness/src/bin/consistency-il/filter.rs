//! `consistency-il filter`: the filter service's settings from a TOML file, `--set` pairs and a few
//! flags. Every setting has one name, the same in the file and in `--set` (see
//! [`harness::protocol::FilterSettings`]).

use anyhow::Result;

/// Arguments of `consistency-il filter`.
#[derive(Debug, clap::Args)]
pub struct FilterArgs {
    /// TOML settings file: `admission` (the rule), `encoder`, `capacity`, `requery`, `segment_len`, and the
    /// threshold tables `[rule]` (the paper rule: tau_sim, tau_a, tau_frac, k, rho, tau_r) and
    /// `[consensus]` (k_segments, tau_sim, k_steps, radius, min_support, z, tau_floor, tau_a,
    /// chunk_frac, chunk_support, min_agree, ridge, noise_kappa, noise_min_weight, noise_demo_var,
    /// noise_gate, exempt_dims, a list of action dimensions); tables may be partial. `--set` and the flags override it.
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

/// The defaults, shown by `consistency-il filter --help`: every setting as it would be written in
/// a `--config` file.
pub fn defaults_help() -> String {
    let defaults = harness::protocol::FilterSettings::default();
    let toml = toml::to_string(&defaults).unwrap_or_else(|e| format!("(unavailable: {e})\n"));
    format!(
        "Defaults (as a --config file; unset optional thresholds such as rule.tau_r, consensus.tau_a and \
         consensus.ridge are off; consensus.exempt_dims is empty):\n\n{toml}"
    )
}
