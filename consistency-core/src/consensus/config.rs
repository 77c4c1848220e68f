//! The consensus rule's configuration as a small tree: retrieval, the consensus estimator and the
//! outlier test, each variant carrying only the thresholds it uses, so that a threshold of a mode
//! that is off cannot be set (in Rust it does not exist; with the `serde` feature it is an
//! unknown field, named in the error).

use super::dims::ActionDims;
use super::flat::FlatConsensus;
use crate::error::{Error, Result};

/// The largest `k_segments` and `k_steps` a config may ask for (65,536). Both size buffers that
/// are allocated before the memory is read, so they are bounded here, not by the memory.
pub const MAX_NEIGHBOURS: usize = 1 << 16;

/// Thresholds of [`ConsensusRule`](super::ConsensusRule): which stored steps support a candidate
/// step ([`Retrieval`]), how their labels are pooled into a consensus ([`Estimator`]) and when a
/// label counts as an outlier ([`Test`]).
///
/// Units: distances are in the units of the segments' contexts (standardised features: see
/// [`Standardizer`](crate::Standardizer)); action thresholds are L2 distances in the units of the
/// actions (the harness scales every action dimension to [−1, 1], so 0.75 is three eighths of a
/// dimension's range).
///
/// The default is the measured-safe noise-aware mode (κ 2, block gate 120, no demo variance);
/// [`ConsensusConfig::preset`] names the configurations the project measured.
///
/// ```
/// use consistency_core::consensus::{ConsensusConfig, Test, FixedTest};
/// let mut cfg = ConsensusConfig::default();
/// cfg.retrieval.radius = 4.0;
/// cfg.test = Test::Fixed(FixedTest { tau_a: 0.75, ..FixedTest::default() });
/// cfg.validate()?;
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct ConsensusConfig {
    /// Which stored steps support a candidate step.
    pub retrieval: Retrieval,
    /// How the supporting labels are pooled into the consensus.
    pub estimator: Estimator,
    /// When a label is an outlier, and what is done about it.
    pub test: Test,
    /// Action dimensions the rule leaves to the label (none by default): neither tested nor
    /// corrected, their consensus is the label's own value. For a command that switches between
    /// modes at a step that varies from demo to demo (a gripper that closes one step earlier in
    /// some demos). A dimension the candidate does not have is an error of `decide`.
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "ActionDims::is_empty")
    )]
    pub exempt_dims: ActionDims,
}

/// Retrieval of the reference pool and of each step's supporting steps.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct Retrieval {
    /// Segments retrieved by embedding similarity, whose steps form the reference pool
    /// (1 ≤ k ≤ [`MAX_NEIGHBOURS`]).
    pub k_segments: usize,
    /// Minimum cosine similarity of a retrieved segment to enter the pool, in [−1, 1].
    pub tau_sim: f32,
    /// Nearest pool steps (by context distance) that form a step's consensus
    /// (1 ≤ k ≤ [`MAX_NEIGHBOURS`]).
    pub k_steps: usize,
    /// Maximum context distance of a supporting pool step (> 0), in context units.
    pub radius: f32,
    /// Supporting steps a step needs to be judged at all (1 ≤ `min_support` ≤ `k_steps`); a
    /// step with fewer is kept unchanged.
    pub min_support: usize,
}

impl Default for Retrieval {
    /// k_segments 32, τ_sim −1 (every retrieved segment), k_steps 16, radius 1.5, min_support 5.
    fn default() -> Self {
        Retrieval {
            k_segments: 32,
            tau_sim: -1.0,
            k_steps: 16,
            radius: 1.5,
            min_support: 5,
        }
    }
}

/// The consensus c_t of a step's supporting labels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)
)]
#[non_exhaustive]
pub enum Estimator {
    /// The per-dimension median; the spread σ̂_t is 1.4826 · MAD.
    #[default]
    Median,
    /// The intercept at x_t of a ridge-regularised linear fit of the supporting labels on their
    /// context offsets x_j − x_t (`ridge` = λ ≥ 0 penalises the slope only), which removes the
    /// first-order bias of a neighbourhood in which the expert's action varies with the context.
    LocalLinear {
        /// λ (≥ 0).
        ridge: f32,
    },
}

/// The outlier test of a supported step.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(tag = "mode", rename_all = "kebab-case"))]
#[non_exhaustive]
pub enum Test {
    /// A fixed threshold τ_a: a label further than τ_a from the consensus is an outlier; the
    /// block is corrected step by step, or judged as a whole (Requery/Discard).
    Fixed(FixedTest),
    /// The noise-scaled threshold τ_a,t = max(τ_floor, z · ‖σ̂_t‖ · 1.2533 / √n_t): the expected
    /// size of the consensus error; otherwise as [`Test::Fixed`].
    NoiseScaled(NoiseScaledTest),
    /// Noise-aware shrinkage (the default): a label is shrunk towards the consensus by how far it
    /// is beyond what a clean label's residual is expected to be; the outcome is Keep or Correct.
    NoiseAware(NoiseAwareTest),
}

impl Default for Test {
    fn default() -> Self {
        Test::NoiseAware(NoiseAwareTest::default())
    }
}

/// [`Test::Fixed`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct FixedTest {
    /// τ_a (> 0), in action units.
    pub tau_a: f32,
    /// Outlier share of the block's steps above which the block is judged as a whole (Requery or
    /// Discard) instead of corrected step by step, in (0, 1].
    pub chunk_frac: f32,
    /// Mean support over the judged steps that a whole-block decision needs (≥ 1); below it the
    /// outliers are only corrected.
    pub chunk_support: usize,
    /// Supporting labels within τ_a of the candidate's label that make it plausible however far
    /// it is from the consensus (0 = off): another mode of the expert, not noise.
    pub min_agree: usize,
}

impl Default for FixedTest {
    /// τ_a 0.75, chunk_frac 0.5, chunk_support 8, min_agree 0.
    fn default() -> Self {
        FixedTest {
            tau_a: 0.75,
            chunk_frac: 0.5,
            chunk_support: 8,
            min_agree: 0,
        }
    }
}

/// [`Test::NoiseScaled`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct NoiseScaledTest {
    /// z (> 0): multiples of the consensus's standard error.
    pub z: f32,
    /// Lower bound of the threshold (≥ 0), in action units.
    pub tau_floor: f32,
    /// Outlier share of the block's steps above which the block is judged as a whole (Requery or
    /// Discard) instead of corrected step by step, in (0, 1].
    pub chunk_frac: f32,
    /// Mean support over the judged steps that a whole-block decision needs (≥ 1); below it the
    /// outliers are only corrected.
    pub chunk_support: usize,
    /// As [`FixedTest::min_agree`], within the step's threshold.
    pub min_agree: usize,
}

impl Default for NoiseScaledTest {
    /// z 3, τ_floor 0.05, chunk_frac 0.5, chunk_support 8, min_agree 0 (the v0.1 default).
    fn default() -> Self {
        NoiseScaledTest {
            z: 3.0,
            tau_floor: 0.05,
            chunk_frac: 0.5,
            chunk_support: 8,
            min_agree: 0,
        }
    }
}

/// [`Test::NoiseAware`]. A supported step is judged against the squared residual a *clean* label
/// is expected to have at its context, V_t = (s_t² − A · `demo_var`)₊ + se_t², where s_t² is the
/// mean squared distance of the supporting labels to the consensus c_t and se_t the consensus's
/// standard error. Its label is shrunk towards the consensus, a_t ← a_t + w_t (c_t − a_t), with
/// w_t = (1 − κ · V_t / ‖a_t − c_t‖²)₊, when w_t ≥ `min_weight` and ‖a_t − c_t‖ > `tau_floor`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct NoiseAwareTest {
    /// κ (> 0).
    pub kappa: f32,
    /// The smallest shrinkage weight that alters a step, in [0, 1).
    pub min_weight: f32,
    /// Per-dimension variance σ_d² of the memory's labels (≥ 0, in squared action units),
    /// subtracted from the neighbours' spread to leave the context bias. 0 attributes the whole
    /// spread to the bias (conservative: fewer alterations);
    /// [`estimate_label_noise`](super::estimate_label_noise) estimates it from the memory.
    pub demo_var: f32,
    /// Block gate (≥ 0; 0 = off): a block is altered at all only when Σ_t ‖a_t − c_t‖² >
    /// `gate` · Σ_t V_t over its supported steps.
    pub gate: f32,
    /// Residuals at or below this are never altered (≥ 0), in action units.
    pub tau_floor: f32,
    /// As [`FixedTest::min_agree`], within the step's threshold.
    pub min_agree: usize,
}

impl Default for NoiseAwareTest {
    /// κ 2, min_weight 0.5, demo_var 0, gate 120, τ_floor 0.05, min_agree 0: the harness's
    /// measured-safe values (docs/notebook/decisions.md), with the task-specific demo variance
    /// left at its conservative 0.
    fn default() -> Self {
        NoiseAwareTest {
            kappa: 2.0,
            min_weight: 0.5,
            demo_var: 0.0,
            gate: 120.0,
            tau_floor: 0.05,
            min_agree: 0,
        }
    }
}

/// The configurations the project measured, for [`ConsensusConfig::preset`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Preset {
    /// The default: noise-aware shrinkage, κ 2, gate 120, no demo variance. Measured in the
    /// harness's learning loop (both environments, seeds 1000-1004 to choose, 0-9 to evaluate):
    /// under clean feedback it alters about 0.5% of labels; under Gaussian feedback noise on every
    /// label it leaves labels about as noisy as they came (admitted/raw ≈ 1.00) and does no harm.
    Safe,
    /// The harness's Panda default: [`Preset::Safe`] with the demo variance the pair estimate
    /// gives on Panda's noisy demos (0.09).
    Panda,
    /// The harness's lander default: [`Preset::Safe`] with demo variance 0.06.
    Lander,
    /// Recorded labels with occasional gross errors (the clean action ran, a few labels are far
    /// off): a fixed τ_a of 0.75 and radius 4, meant for transition-aware contexts (the state and
    /// its change). On Panda (σ 1.0 on 25% of the labels, seeds 0-9) it made labels much cleaner
    /// (admitted/raw 0.41) but its success gain did not hold on a second seed block (+5.6 points,
    /// interval [−2.2, +13.6]); calibrate it on your task ([`ConsensusConfig::validate`] checks
    /// only ranges).
    GrossErrorsRecorded,
    /// The noise-scaled test of v0.1 (z 3): kept for comparison; measured to make labels worse
    /// under dense Gaussian noise.
    NoiseScaled,
}

impl ConsensusConfig {
    /// A measured configuration (see [`Preset`]).
    pub fn preset(preset: Preset) -> Self {
        let safe = ConsensusConfig::default();
        let aware = |demo_var| ConsensusConfig {
            test: Test::NoiseAware(NoiseAwareTest {
                demo_var,
                ..NoiseAwareTest::default()
            }),
            ..safe
        };
        match preset {
            Preset::Safe => safe,
            Preset::Panda => aware(0.09),
            Preset::Lander => aware(0.06),
            Preset::GrossErrorsRecorded => ConsensusConfig {
                retrieval: Retrieval {
                    radius: 4.0,
                    ..Retrieval::default()
                },
                test: Test::Fixed(FixedTest {
                    tau_a: 0.75,
                    ..FixedTest::default()
                }),
                ..safe
            },
            Preset::NoiseScaled => ConsensusConfig {
                test: Test::NoiseScaled(NoiseScaledTest::default()),
                ..safe
            },
        }
    }

    /// The name of the active test (`fixed`, `noise-scaled`, `noise-aware`).
    pub fn mode(&self) -> &'static str {
        self.test.name()
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range (by its flat key name).
    pub fn validate(&self) -> Result<()> {
        FlatConsensus::from(self).validate()
    }

    /// The noise-aware block gate, when that test is active.
    pub fn noise_gate(&self) -> Option<f32> {
        match self.test {
            Test::NoiseAware(t) => Some(t.gate),
            _ => None,
        }
    }

    /// Sets the noise-aware block gate (between episodes, e.g. from a
    /// [`ResidualTally`](super::ResidualTally)).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming `noise_gate` when another test is active.
    pub fn set_noise_gate(&mut self, gate: f32) -> Result<()> {
        match &mut self.test {
            Test::NoiseAware(t) => {
                t.gate = gate;
                Ok(())
            }
            other => Err(Error::config(
                "noise_gate",
                gate,
                format!(
                    "the noise-aware test (the active test is {}: noise_gate has no effect there)",
                    other.name()
                ),
            )),
        }
    }
}

impl Test {
    /// The test's name (`fixed`, `noise-scaled`, `noise-aware`).
    pub fn name(&self) -> &'static str {
        match self {
            Test::Fixed(_) => "fixed",
            Test::NoiseScaled(_) => "noise-scaled",
            Test::NoiseAware(_) => "noise-aware",
        }
    }
}

impl From<&ConsensusConfig> for FlatConsensus {
    /// The flat layout: the active mode's fields, every other field at [`FlatConsensus`]'s
    /// default (which no active mode reads).
    fn from(c: &ConsensusConfig) -> Self {
        let base = FlatConsensus::default();
        let r = c.retrieval;
        let mut f = FlatConsensus {
            k_segments: r.k_segments,
            tau_sim: r.tau_sim,
            k_steps: r.k_steps,
            radius: r.radius,
            min_support: r.min_support,
            ridge: match c.estimator {
                Estimator::Median => None,
                Estimator::LocalLinear { ridge } => Some(ridge),
            },
            exempt_dims: c.exempt_dims,
            ..base
        };
        match c.test {
            Test::Fixed(t) => {
                f.tau_a = Some(t.tau_a);
                f.chunk_frac = t.chunk_frac;
                f.chunk_support = t.chunk_support;
                f.min_agree = t.min_agree;
            }
            Test::NoiseScaled(t) => {
                f.z = t.z;
                f.tau_floor = t.tau_floor;
                f.chunk_frac = t.chunk_frac;
                f.chunk_support = t.chunk_support;
                f.min_agree = t.min_agree;
            }
            Test::NoiseAware(t) => {
                f.noise_kappa = t.kappa;
                f.noise_min_weight = t.min_weight;
                f.noise_demo_var = t.demo_var;
                f.noise_gate = t.gate;
                f.tau_floor = t.tau_floor;
                f.min_agree = t.min_agree;
            }
        }
        f
    }
}

impl From<ConsensusConfig> for FlatConsensus {
    fn from(c: ConsensusConfig) -> Self {
        FlatConsensus::from(&c)
    }
}

impl From<&FlatConsensus> for ConsensusConfig {
    /// The tree of a flat layout: `noise_kappa` > 0 selects the noise-aware test, else a `tau_a`
    /// the fixed test, else the noise-scaled test; `ridge` selects the local-linear estimator.
    /// Fields the selected mode does not read are dropped ([`FlatConsensus::unused`] names them).
    fn from(f: &FlatConsensus) -> Self {
        let test = if f.noise_kappa > 0.0 {
            Test::NoiseAware(NoiseAwareTest {
                kappa: f.noise_kappa,
                min_weight: f.noise_min_weight,
                demo_var: f.noise_demo_var,
                gate: f.noise_gate,
                tau_floor: f.tau_floor,
                min_agree: f.min_agree,
            })
        } else if let Some(tau_a) = f.tau_a {
            Test::Fixed(FixedTest {
                tau_a,
                chunk_frac: f.chunk_frac,
                chunk_support: f.chunk_support,
                min_agree: f.min_agree,
            })
        } else {
            Test::NoiseScaled(NoiseScaledTest {
                z: f.z,
                tau_floor: f.tau_floor,
                chunk_frac: f.chunk_frac,
                chunk_support: f.chunk_support,
                min_agree: f.min_agree,
            })
        };
        ConsensusConfig {
            retrieval: Retrieval {
                k_segments: f.k_segments,
                tau_sim: f.tau_sim,
                k_steps: f.k_steps,
                radius: f.radius,
                min_support: f.min_support,
            },
            estimator: match f.ridge {
                None => Estimator::Median,
                Some(ridge) => Estimator::LocalLinear { ridge },
            },
            test,
            exempt_dims: f.exempt_dims,
        }
    }
}

impl From<FlatConsensus> for ConsensusConfig {
    fn from(f: FlatConsensus) -> Self {
        ConsensusConfig::from(&f)
    }
}
