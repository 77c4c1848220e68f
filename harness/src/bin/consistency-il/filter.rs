//! `consistency-il filter`: the filter service's settings from a TOML file, `--set` pairs and a few
//! flags. Every setting has one name, the same in the file and in `--set` (see
//! [`harness::protocol::FilterSettings`]).

use anyhow::Result;

/// Arguments of `consistency-il filter`.
#[derive(Debug, clap::Args)]
pub struct FilterArgs {
    /// TOML settings file: `admission` (the rule), `encoder`, `capacity`, `requery`, `segment_len`, and the
    /// threshold tables `[rule]` (the paper rule: tau_sim, tau_a, tau_frac, k, rho, tau_r) and
    /// `[consensus]` (k_segments, tau_sim, k_steps, radius, min_support, min_agree, ridge,
    /// exempt_dims, a list of action dimensions; the noise-aware test, the default: noise_kappa > 0,
    /// noise_min_weight, noise_demo_var, noise_gate, tau_floor; with noise_kappa = 0 the fixed
    /// test, tau_a, chunk_frac, chunk_support, or without tau_a the noise-scaled test, z,
    /// tau_floor, chunk_frac, chunk_support); tables may be partial, and a key of a test that is
    /// not active is an error. `--set` and the flags override it.
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    /// Admission rule: consensus (the project's, default), paper (the paper's; `consistency`, its
    /// earlier name, also reads), similarity or admit-all.
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(["consensus", "paper", "consistency", "similarity", "admit-all"]))]
    rule: Option<String>,
    /// Built-in encoder for requests without an embedding: none (default), mean-pool or context.
    #[arg(long, value_parser = str::parse::<harness::protocol::EncoderKind>)]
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
    use harness::protocol::{FilterSettings, Overrides};
    // One overlay of everything on the defaults, so that the checks of which table and which test
    // a key belongs to see the rule the file, the pairs and the flags select together.
    let mut over = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let table: toml::Table =
                toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
            Overrides::from_toml(table).with_context(|| format!("in {}", path.display()))?
        }
        None => Overrides::default(),
    };
    over = over.merged(&Overrides::from_pairs(&a.set).context("--set")?);
    if let Some(rule) = a.rule {
        over.set("admission", serde_json::Value::String(rule))?;
    }
    let mut s = FilterSettings::default().overlaid(&over)?;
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
