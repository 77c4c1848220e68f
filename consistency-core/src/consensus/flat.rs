//! The flat key layout of the consensus rule's thresholds ([`FlatConsensus`]): one field per
//! threshold of every mode, as in v0.1 of the crate, in the harness's result files and in the
//! service's and the Python binding's keyword arguments.

use super::config::MAX_NEIGHBOURS;
use super::dims::ActionDims;
use crate::error::{Error, Result};
use crate::rule::check_tau_sim;

/// The consensus rule's thresholds in the flat layout of v0.1: one field per threshold of every
/// mode. It is what the harness writes into its result files and what the service's `consensus`
/// table and the Python binding's keywords name; [`ConsensusConfig`](super::ConsensusConfig) is
/// the typed tree it maps to (`From` both ways). The mode follows from the fields: `noise_kappa`
/// \> 0 is the noise-aware test, else a `tau_a` the fixed test, else the noise-scaled test.
/// A field the mode does not read is listed by [`FlatConsensus::unused`];
/// [`FlatConsensus::check_keys`] turns setting one of them into an error.
/// Distances are in the units of the segments' contexts; action thresholds are L2 distances in
/// action units.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct FlatConsensus {
    /// Segments retrieved by embedding similarity, whose steps form the reference pool (≥ 1).
    pub k_segments: usize,
    /// Minimum cosine similarity of a retrieved segment to enter the pool, in [−1, 1].
    pub tau_sim: f32,
    /// Nearest pool steps (by context distance) that form a step's consensus (≥ 1).
    pub k_steps: usize,
    /// Maximum context distance of a supporting pool step (> 0).
    pub radius: f32,
    /// Supporting steps a step needs to be judged at all (1 ≤ `min_support` ≤ `k_steps`); a step
    /// with fewer is kept unchanged.
    pub min_support: usize,
    /// Noise-scaled threshold: τ_a,t = max(`tau_floor`, z · ‖σ̂_t‖ · 1.2533 / √n_t), where σ̂_t is the
    /// per-dimension robust spread (1.4826 · MAD) of the n_t supporting labels — the expected size
    /// of the consensus error, so a clean label rarely exceeds it (z > 0).
    pub z: f32,
    /// Lower bound of the noise-scaled threshold (≥ 0).
    pub tau_floor: f32,
    /// A fixed τ_a instead of the noise-scaled one (calibration alternative). `None` by default.
    pub tau_a: Option<f32>,
    /// Outlier share of the block's steps above which the block is judged as a whole (Requery or
    /// Discard) instead of corrected step by step, in (0, 1].
    pub chunk_frac: f32,
    /// Mean support over the judged steps that a whole-block decision needs (≥ 1); below it the
    /// outliers are only corrected.
    pub chunk_support: usize,
    /// Supporting labels within τ_a,t of the candidate's label that make it plausible however far
    /// it is from the consensus (0 = off). The expert may act differently in nearly the same
    /// context (a gripper closes at one step of an approach); a label that `min_agree` supporting
    /// labels share is another mode of the expert, not noise.
    #[cfg_attr(feature = "serde", serde(default))]
    pub min_agree: usize,
    /// Local-linear consensus: with `Some(λ)` (λ ≥ 0), the consensus is the intercept at x_t of a
    /// ridge-regularised linear fit of the supporting labels on their context offsets x_j − x_t
    /// (λ penalises the slope only), which removes the first-order bias of a neighbourhood in
    /// which the expert's action varies with the context; σ̂_t is then the robust spread of the
    /// fit's residuals and the standard error uses the fit's leverage at x_t. `None`: the
    /// per-dimension median.
    pub ridge: Option<f32>,
    /// Noise-aware mode (0 = off, the core's default; the project's harness runs κ 2). With
    /// κ > 0 a supported step is judged against the squared residual a *clean* label is
    /// expected to have at its context,
    /// V_t = (s_t² − A · `noise_demo_var`)₊ + se_t², where s_t² is the mean squared distance of
    /// the supporting labels to the consensus c_t (the neighbours' spread not explained by
    /// the memory's own label noise, i.e. the context bias, plus the consensus's squared standard
    /// error se_t). Its label is shrunk towards the consensus, a_t ← a_t + w_t (c_t − a_t), with
    /// the positive-part weight w_t = (1 − κ · V_t / ‖a_t − c_t‖²)₊, when w_t ≥ `noise_min_weight`
    /// and ‖a_t − c_t‖ > `tau_floor`; otherwise it is left alone. A label no further from the
    /// consensus than the bias explains is never touched, and in a split context (neighbours
    /// disagree) w_t ≈ 0. No whole-block Requery or Discard in this mode: the outcome
    /// is Keep or Correct. `z` and `tau_a` are not used.
    pub noise_kappa: f32,
    /// Noise-aware mode: the smallest shrinkage weight that alters a step, in [0, 1).
    pub noise_min_weight: f32,
    /// Noise-aware mode: per-dimension variance σ_d² of the memory's labels (≥ 0), subtracted from
    /// the neighbours' spread to leave the context bias. 0 attributes the whole spread to the
    /// bias (conservative: fewer alterations). [`estimate_label_noise`](super::estimate_label_noise) estimates it from the
    /// memory.
    pub noise_demo_var: f32,
    /// Noise-aware mode: block gate (≥ 0; 0 = off). A block is altered at all only when its
    /// supported steps' residuals exceed what the bias explains by this factor,
    /// Σ_t ‖a_t − c_t‖² > `noise_gate` · Σ_t V_t; otherwise it is kept (clean feedback leaves
    /// memory's bias alone). The ratio is recoverable from the evidence (`step_gaps`,
    /// `step_expected`).
    pub noise_gate: f32,
    /// Action dimensions the rule leaves to the label (none by default): they are neither tested
    /// nor corrected, and their consensus is the label's own value. For a command that switches
    /// between modes at a step that varies from demo to demo (a gripper that closes one step
    /// earlier in some demos), the nearest steps disagree there by the whole range, and that
    /// disagreement would otherwise decide every test of the step (docs/consensus.md, "Leaving the
    /// gripper to the label"). Every step's residual, spread, expected residual, agreement count
    /// and the neighbours' action gaps are then taken over the other dimensions only; with the
    /// noise-aware mode, `noise_demo_var` counts only those. A dimension the candidate does not
    /// have is an error of [`decide`](crate::AdmissionRule::decide).
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "ActionDims::is_empty")
    )]
    pub exempt_dims: ActionDims,
}

impl Default for FlatConsensus {
    /// k_segments 32, τ_sim −1 (every retrieved segment), k_steps 16, radius 1.5, min_support 5,
    /// z 3.0, τ_floor 0.05, no fixed τ_a, chunk_frac 0.5, chunk_support 8, min_agree 0, no ridge,
    /// noise-aware mode off (κ 0; min weight 0.5, demo variance 0 when it is switched on), no
    /// exempt dimensions.
    fn default() -> Self {
        FlatConsensus {
            k_segments: 32,
            tau_sim: -1.0,
            k_steps: 16,
            radius: 1.5,
            min_support: 5,
            z: 3.0,
            tau_floor: 0.05,
            tau_a: None,
            chunk_frac: 0.5,
            chunk_support: 8,
            min_agree: 0,
            ridge: None,
            noise_kappa: 0.0,
            noise_min_weight: 0.5,
            noise_demo_var: 0.0,
            noise_gate: 0.0,
            exempt_dims: ActionDims::none(),
        }
    }
}

impl FlatConsensus {
    /// Checks every field's range.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        if self.k_segments == 0 || self.k_segments > MAX_NEIGHBOURS {
            return Err(Error::config(
                "k_segments",
                self.k_segments,
                format!("1 <= k_segments <= {MAX_NEIGHBOURS}"),
            ));
        }
        check_tau_sim(self.tau_sim)?;
        if self.k_steps == 0 || self.k_steps > MAX_NEIGHBOURS {
            return Err(Error::config(
                "k_steps",
                self.k_steps,
                format!("1 <= k_steps <= {MAX_NEIGHBOURS}"),
            ));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(Error::config("radius", self.radius, "a finite value > 0"));
        }
        if self.min_support == 0 || self.min_support > self.k_steps {
            return Err(Error::config(
                "min_support",
                self.min_support,
                "1 <= min_support <= k_steps",
            ));
        }
        if !(self.z.is_finite() && self.z > 0.0) {
            return Err(Error::config("z", self.z, "a finite value > 0"));
        }
        if !(self.tau_floor.is_finite() && self.tau_floor >= 0.0) {
            return Err(Error::config(
                "tau_floor",
                self.tau_floor,
                "a finite value >= 0",
            ));
        }
        if let Some(t) = self.tau_a {
            if !(t.is_finite() && t > 0.0) {
                return Err(Error::config("tau_a", t, "a finite value > 0"));
            }
        }
        if !(self.chunk_frac > 0.0 && self.chunk_frac <= 1.0) {
            return Err(Error::config(
                "chunk_frac",
                self.chunk_frac,
                "a value in (0, 1]",
            ));
        }
        if let Some(r) = self.ridge {
            if !(r.is_finite() && r >= 0.0) {
                return Err(Error::config("ridge", r, "a finite value >= 0"));
            }
        }
        if !(self.noise_kappa.is_finite() && self.noise_kappa >= 0.0) {
            return Err(Error::config(
                "noise_kappa",
                self.noise_kappa,
                "a finite value >= 0 (0 = off)",
            ));
        }
        if !(self.noise_min_weight >= 0.0 && self.noise_min_weight < 1.0) {
            return Err(Error::config(
                "noise_min_weight",
                self.noise_min_weight,
                "a value in [0, 1)",
            ));
        }
        if !(self.noise_demo_var.is_finite() && self.noise_demo_var >= 0.0) {
            return Err(Error::config(
                "noise_demo_var",
                self.noise_demo_var,
                "a finite value >= 0",
            ));
        }
        if !(self.noise_gate.is_finite() && self.noise_gate >= 0.0) {
            return Err(Error::config(
                "noise_gate",
                self.noise_gate,
                "a finite value >= 0 (0 = off)",
            ));
        }
        if self.chunk_support == 0 {
            return Err(Error::config(
                "chunk_support",
                self.chunk_support,
                "chunk_support >= 1",
            ));
        }
        Ok(())
    }

    /// The name of the mode the fields select (`fixed`, `noise-scaled`, `noise-aware`).
    pub fn mode(&self) -> &'static str {
        if self.noise_kappa > 0.0 {
            "noise-aware"
        } else if self.tau_a.is_some() {
            "fixed"
        } else {
            "noise-scaled"
        }
    }

    /// The fields the selected mode does not read (their values change nothing).
    pub fn unused(&self) -> &'static [&'static str] {
        match self.mode() {
            "noise-aware" => &["z", "tau_a", "chunk_frac", "chunk_support"],
            "fixed" => &[
                "z",
                "tau_floor",
                "noise_min_weight",
                "noise_demo_var",
                "noise_gate",
            ],
            _ => &["tau_a", "noise_min_weight", "noise_demo_var", "noise_gate"],
        }
    }

    /// Refuses `keys` (flat field names, as a caller set them explicitly) that the selected mode
    /// does not read, so that no setting is accepted and ignored. Unknown names are left to the
    /// caller's parser.
    ///
    /// ```
    /// use consistency_core::consensus::FlatConsensus;
    /// let aware = FlatConsensus { noise_kappa: 2.0, ..FlatConsensus::default() };
    /// assert!(aware.check_keys(["noise_gate", "radius"]).is_ok());
    /// let e = aware.check_keys(["tau_a"]).unwrap_err();
    /// assert!(e.to_string().contains("tau_a"));
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first such key and the active mode.
    pub fn check_keys<'a>(&self, keys: impl IntoIterator<Item = &'a str>) -> Result<()> {
        for key in keys {
            if let Some(&field) = self.unused().iter().find(|&&k| k == key) {
                let hint = match field {
                    "tau_a" => "the fixed test (tau_a with noise_kappa = 0)",
                    "z" => "the noise-scaled test (noise_kappa = 0, no tau_a)",
                    "chunk_frac" | "chunk_support" => {
                        "the fixed and noise-scaled tests (noise_kappa = 0)"
                    }
                    "tau_floor" => "the noise-scaled and noise-aware tests",
                    _ => "the noise-aware test (noise_kappa > 0)",
                };
                return Err(Error::config(
                    field,
                    "set",
                    format!(
                        "a setting of {hint}; the active test is {} and would ignore it",
                        self.mode()
                    ),
                ));
            }
        }
        Ok(())
    }
}
