//! `consistency-il filter`: the filter service's settings from a TOML file and flags.

use anyhow::Result;

/// Arguments of `consistency-il filter`.
#[derive(Debug, clap::Args)]
pub struct FilterArgs {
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

/// The service settings: the `--config` file (or the defaults), then the flags.
pub fn settings(a: FilterArgs) -> Result<harness::protocol::FilterSettings> {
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
