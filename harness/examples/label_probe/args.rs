//! The probe's command line; its consensus thresholds go through the project's one override
//! engine ([`consistency_service::Overrides`], re-exported as `harness::protocol`).

use clap::Parser;
use consistency_core::consensus::FlatConsensus;
use harness::env::EnvKind;
use harness::protocol::Overrides;

#[derive(Parser, Debug)]
pub(crate) struct Args {
    #[arg(long, default_value = "lander")]
    pub(crate) env: EnvKind,
    /// First seed (calibrate on ≥ 1000).
    #[arg(long, default_value_t = 1000)]
    pub(crate) seed: u64,
    #[arg(long, default_value_t = 3)]
    pub(crate) seeds: u64,
    #[arg(long, default_value_t = 10)]
    pub(crate) demos: usize,
    #[arg(long, default_value_t = 0.3, allow_negative_numbers = true)]
    pub(crate) demo_sigma: f32,
    #[arg(long, default_value_t = 0.3)]
    pub(crate) fb_sigma: f32,
    #[arg(long, default_value_t = 1.0)]
    pub(crate) fb_p: f32,
    /// Online (expert-driven) episodes per seed.
    #[arg(long, default_value_t = 10)]
    pub(crate) episodes: usize,
    /// Segment length L (default: the environment's).
    #[arg(long)]
    pub(crate) segment_len: Option<usize>,
    /// Drop requeried blocks instead of substituting the consensus chunk.
    #[arg(long)]
    pub(crate) drop_requery: bool,
    #[arg(long)]
    pub(crate) k_segments: Option<usize>,
    #[arg(long)]
    pub(crate) k_steps: Option<usize>,
    #[arg(long)]
    pub(crate) radius: Option<f32>,
    #[arg(long)]
    pub(crate) min_support: Option<usize>,
    #[arg(long)]
    pub(crate) z: Option<f32>,
    #[arg(long)]
    pub(crate) tau_floor: Option<f32>,
    #[arg(long)]
    pub(crate) tau_a: Option<f32>,
    #[arg(long)]
    pub(crate) chunk_frac: Option<f32>,
    #[arg(long)]
    pub(crate) chunk_support: Option<usize>,
    #[arg(long)]
    pub(crate) min_agree: Option<usize>,
    /// Local-linear consensus with this slope penalty (per supporting step).
    #[arg(long)]
    pub(crate) ridge: Option<f32>,
    /// Noise-aware mode: κ (0 = off).
    #[arg(long)]
    pub(crate) noise_kappa: Option<f32>,
    /// Noise-aware mode: smallest shrinkage weight that alters a step.
    #[arg(long)]
    pub(crate) noise_min_weight: Option<f32>,
    /// Noise-aware mode: per-dimension demo label variance.
    #[arg(long)]
    pub(crate) noise_demo_var: Option<f32>,
    /// Noise-aware mode: block gate (Σ residual² > gate · Σ expected).
    #[arg(long)]
    pub(crate) noise_gate: Option<f32>,
    /// Action dimensions (comma-separated) the rule leaves to the label (`exempt_dims`).
    #[arg(long, value_delimiter = ',')]
    pub(crate) exempt_dims: Vec<usize>,
    /// Noise-aware mode, across episodes: from the second episode of a seed on, the block gate is
    /// open (`--open-gate`) when Σ residual² / Σ expected over the seed's earlier episodes exceeds
    /// this, and closed otherwise; the first episode uses `--noise-gate`.
    #[arg(long)]
    pub(crate) cumulative_gate: Option<f32>,
    /// The block gate while the cumulative gate is open.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) open_gate: f32,
    /// Noise-aware mode: estimate the demo label variance from the seeded memory (pairs of steps of
    /// different demos within this context radius) instead of `--noise-demo-var`.
    #[arg(long)]
    pub(crate) estimate_demo_var: Option<f32>,
    /// Print how smooth the clean expert actions are in time (and exit).
    #[arg(long)]
    pub(crate) smoothness: bool,
    /// Length scale of the context encoder's lift (default √C).
    #[arg(long)]
    pub(crate) length_scale: Option<f32>,
    /// Also print the detection ceiling of the rule's consensus: the best any threshold on the
    /// residual ‖a_t − c_t‖ could do (chosen with the truth), against the same statistics for a
    /// consensus free of context bias (the median of `k_steps` labels of the clean action, each
    /// with the demo noise).
    #[arg(long)]
    pub(crate) ceiling: bool,
    /// With `--ceiling`: action dimensions (comma-separated) the consensus leaves alone, as a
    /// per-dimension rule would: the label's own value stands in for the consensus there.
    #[arg(long, value_delimiter = ',')]
    pub(crate) ceiling_keep_dims: Vec<usize>,
    /// Context metric learned from the demos (a probe of the reference, not a harness option):
    /// `weights` scales each standardised context dimension by the norm of its coefficients in a
    /// ridge regression of the demo labels on the contexts (RMS weight 1); `append` adds the
    /// regression's predicted action times `--metric-gain` to the context.
    #[arg(long)]
    pub(crate) metric: Option<String>,
    #[arg(long, default_value_t = 1.0)]
    pub(crate) metric_gain: f32,
    /// With `--ceiling`: also the ceiling of a temporal reference, the per-dimension median of the
    /// candidate's own labels at t ± 1..W (leave-one-out, no memory at all).
    #[arg(long)]
    pub(crate) ceiling_temporal: Option<usize>,
    /// Feedback noise is recorded, not executed: the clean action runs and only the label is
    /// noisy (demos keep executed noise, as in the harness).
    #[arg(long)]
    pub(crate) recorded: bool,
    /// Transition-aware context: append the change of the context over the step,
    /// context(o_{t+1}) − context(o_t), standardised and multiplied by this gain (0 = off).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) transition_gain: f32,
    /// Any consensus threshold by its flat name, as `consistency-il run --set consensus.NAME=V`
    /// and `filter --set` take it (`--set noise_gate=30`, `consensus.` optional). The threshold
    /// flags above are shorthands for the same pairs; a key of a test that is not active is an
    /// error naming it.
    #[arg(long = "set", value_name = "NAME=VALUE", allow_hyphen_values = true)]
    pub(crate) set: Vec<String>,
}

impl Args {
    /// The consensus thresholds: the v0.1 flat defaults (the noise-scaled test; the probe's
    /// scripts select the noise-aware test with `--noise-kappa`) with the threshold flags and
    /// `--set` pairs applied through the project's one override engine, keys checked against the
    /// test they select.
    pub(crate) fn consensus(&self) -> anyhow::Result<FlatConsensus> {
        let mut pairs: Vec<String> = Vec::new();
        macro_rules! flag {
            ($($f:ident),*) => {
                $(if let Some(v) = self.$f {
                    pairs.push(format!("{}={}", stringify!($f), serde_json::json!(v)));
                })*
            };
        }
        flag!(
            k_segments,
            k_steps,
            radius,
            min_support,
            z,
            tau_floor,
            tau_a,
            chunk_frac,
            chunk_support,
            min_agree,
            ridge,
            noise_kappa,
            noise_min_weight,
            noise_demo_var,
            noise_gate
        );
        if !self.exempt_dims.is_empty() {
            pairs.push(format!(
                "exempt_dims={}",
                serde_json::json!(self.exempt_dims)
            ));
        }
        pairs.extend(
            self.set
                .iter()
                .map(|p| p.strip_prefix("consensus.").unwrap_or(p).to_string()),
        );
        let over = Overrides::from_pairs(&pairs)?;
        let cfg: FlatConsensus = over.apply_with(
            FlatConsensus::default(),
            &[("exempt_dims", serde_json::Value::Array(vec![]))],
        )?;
        let keys = over.leaf_keys();
        cfg.check_keys(keys.iter().map(String::as_str))?;
        Ok(cfg)
    }
}
