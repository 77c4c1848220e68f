//! Calibration of the consensus rule on the caller's own task: inject a known noise into trusted
//! labels, sweep a small grid of the rule's thresholds, measure what each setting does to the
//! labels, and pick one.
//!
//! Thresholds measured on one task do not carry over to another (the consensus rule's `radius` is
//! in the units of the task's contexts, its action thresholds in those of its actions, and where
//! the expert switches between controllers a consensus can be wrong). [`calibrate`] measures them
//! where they will be used. It needs episodes whose labels are right: from a scripted or
//! known-good expert ([`TrustedSource::Labels`]), or, failing that, the bootstrap demos
//! themselves ([`TrustedSource::Demos`]; their own noise then counts as "clean", so the numbers
//! say how the filter treats noise *added* to them).
//!
//! **What it does**, deterministically for a given input and [`CalibrationConfig::seed`]:
//! 1. every action is scaled to [−1, 1] by the [`ActionBounds`] (`2 (a − low) / (high − low) − 1`
//!    per dimension). **Every action unit of the calibration is this scaled unit**: the injected
//!    σ, the label errors of the report, and the returned config's `tau_a`, `tau_floor` and
//!    `demo_var`. Filter with the returned config on actions scaled the same way
//!    ([`ActionBounds::scale`], and [`ActionBounds::unscale`] for the admitted labels).
//! 2. the first [`memory_share`](CalibrationConfig::memory_share) of the episodes (in the order
//!    given; at least one, and at least one left) seed the memory with their clean labels (or,
//!    with [`noisy_memory`](CalibrationConfig::noisy_memory), noisy ones, as demos of a noisy
//!    expert), as bootstrap demos ([`ConsistencyFilter::seed_demo`]); the others are *filtered*.
//! 3. the noise ([`InjectedNoise`]) is drawn on every expert-flagged step of the filtered
//!    episodes (steps not flagged are the learner's: no label, no noise) and the noisy label is
//!    clipped to [−1, 1], as an actuator's command is.
//! 4. for each setting of the grid ([`CalibrationGrid::configs`]) a fresh filter (the caller's
//!    encoder, a copy of the seeded memory, requery by substitution) filters the noisy episodes
//!    in order, each admitted into memory before the next, as in a learning loop.
//! 5. every label is scored as the harness scores it: *corrupted* when the noise moved it by more
//!    than δ = 0.1·√A (L2, scaled units; [`label_noise`]), *altered* when the filter changed or
//!    dropped it.
//!    Precision = corrupted share of the altered labels; recall = altered share of the corrupted
//!    ones; clean altered = altered share of the uncorrupted ones; label error = mean
//!    ‖label − clean‖₂ (raw: over every label; admitted: over the admitted ones).
//! 6. the choice ([`Calibration::chosen`]): among the settings whose clean-altered share is at most
//!    [`max_clean_altered`](CalibrationConfig::max_clean_altered) (a setting without uncorrupted
//!    labels to alter counts as within), the one with the lowest admitted label error, ties to the
//!    earlier row; the grid's first row is the base config (the measured-safe default), so a tie
//!    keeps it. When no setting is within the limit, the one that alters the fewest clean labels.
//!
//! The *label ceiling* ([`Calibration::ceiling`]) is the error left by the best possible
//! admission of this kind: every corrupted label restored to its clean value, every other one
//! kept as it came (Σ over uncorrupted labels of ‖raw − clean‖, over all labels).
//!
//! ```
//! use consistency_core::calibrate::{calibrate, ActionBounds, CalibrationConfig, InjectedNoise};
//! use consistency_core::{ContextEncoder, Episode};
//!
//! // A scripted expert on a 1-D task: state x in [-1, 1], action clip(-2x, -1, 1).
//! let episodes: Vec<Episode> = (0..12)
//!     .map(|e| {
//!         let states: Vec<f32> = (0..40).map(|t| ((t * 7 + e * 13) % 40) as f32 / 20.0 - 1.0).collect();
//!         let actions = states.iter().map(|x| (-2.0 * x).clamp(-1.0, 1.0)).collect();
//!         Episode::demonstration(e as u64, states, 1, actions, 1, vec![0.0; 40])
//!     })
//!     .collect::<Result<_, _>>()?;
//! let config = CalibrationConfig {
//!     noise: InjectedNoise::Gross { sigma: 1.0, fraction: 0.2 },
//!     segment_len: 5,
//!     ..CalibrationConfig::default()
//! };
//! let report = calibrate(&episodes, &ActionBounds::new(vec![-1.0], vec![1.0])?, &ContextEncoder::new(1, 1.0)?, &config)?;
//! let best = report.chosen_row();
//! assert!(best.clean_altered.unwrap_or(0.0) <= 0.01);
//! assert!(best.admitted_error.unwrap() <= report.raw_error);
//! let rule = consistency_core::ConsensusRule::new(report.config())?; // filter with this
//! # let _ = rule;
//! # Ok::<(), consistency_core::Error>(())
//! ```
//!
//! [`ConsistencyFilter::seed_demo`]: crate::ConsistencyFilter::seed_demo

use crate::consensus::{
    estimate_label_noise, ConsensusConfig, ConsensusRule, FixedTest, NoiseAwareTest,
    NoiseScaledTest, Test,
};
use crate::encoder::SegmentEncoder;
use crate::error::{Error, Result};
use crate::filter::{ConsistencyFilter, FilterConfig};
use crate::memory::{CosineMemory, SegmentMemory};
use crate::requery::{NoOracle, RequeryPolicy};
use crate::rule::AdmitAll;
use crate::segment::Episode;

/// Per-dimension bounds of the action space (`low < high`, finite), which scale actions to
/// [−1, 1]: the unit of every action threshold of the consensus rule.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "RawBounds", into = "RawBounds"))]
pub struct ActionBounds {
    low: Vec<f32>,
    high: Vec<f32>,
}

/// The unchecked wire form of [`ActionBounds`].
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBounds {
    low: Vec<f32>,
    high: Vec<f32>,
}

#[cfg(feature = "serde")]
impl TryFrom<RawBounds> for ActionBounds {
    type Error = Error;
    fn try_from(r: RawBounds) -> Result<Self> {
        ActionBounds::new(r.low, r.high)
    }
}

#[cfg(feature = "serde")]
impl From<ActionBounds> for RawBounds {
    fn from(b: ActionBounds) -> Self {
        RawBounds {
            low: b.low,
            high: b.high,
        }
    }
}

impl ActionBounds {
    /// Bounds from per-dimension `low` and `high`.
    ///
    /// # Errors
    /// [`Error::ZeroDim`] for no dimension, [`Error::DimensionMismatch`] for `high` of another
    /// length, [`Error::NonFinite`] for NaN or ±∞, [`Error::InvalidConfig`] naming
    /// `action_bounds` for a dimension with `low >= high`.
    pub fn new(low: Vec<f32>, high: Vec<f32>) -> Result<Self> {
        if low.is_empty() {
            return Err(Error::ZeroDim {
                what: "action bounds",
            });
        }
        if high.len() != low.len() {
            return Err(Error::DimensionMismatch {
                what: "action bounds high",
                expected: low.len(),
                got: high.len(),
            });
        }
        crate::error::check_finite("action bounds low", &low)?;
        crate::error::check_finite("action bounds high", &high)?;
        if let Some(d) = (0..low.len()).find(|&d| low[d] >= high[d]) {
            return Err(Error::config(
                "action_bounds",
                format!("dimension {d}: low {} high {}", low[d], high[d]),
                "low < high in every dimension",
            ));
        }
        Ok(ActionBounds { low, high })
    }

    /// [−1, 1] in each of `dim` dimensions (actions already scaled).
    ///
    /// # Errors
    /// [`Error::ZeroDim`] for `dim` 0.
    pub fn unit(dim: usize) -> Result<Self> {
        ActionBounds::new(vec![-1.0; dim], vec![1.0; dim])
    }

    /// Number of action dimensions A.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Per-dimension lower bounds.
    pub fn low(&self) -> &[f32] {
        &self.low
    }

    /// Per-dimension upper bounds.
    pub fn high(&self) -> &[f32] {
        &self.high
    }

    /// Flat rows of actions (T × A) scaled to [−1, 1]: `2 (a − low) / (high − low) − 1`.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] when the length is not a multiple of A.
    pub fn scale(&self, actions: &[f32]) -> Result<Vec<f32>> {
        self.map(actions, |a, lo, hi| 2.0 * (a - lo) / (hi - lo) - 1.0)
    }

    /// The inverse of [`scale`](Self::scale): `low + (u + 1) (high − low) / 2`.
    ///
    /// # Errors
    /// As [`scale`](Self::scale).
    pub fn unscale(&self, scaled: &[f32]) -> Result<Vec<f32>> {
        self.map(scaled, |u, lo, hi| lo + (u + 1.0) * (hi - lo) / 2.0)
    }

    fn map(&self, values: &[f32], f: impl Fn(f64, f64, f64) -> f64) -> Result<Vec<f32>> {
        let a = self.dim();
        if !values.len().is_multiple_of(a) {
            return Err(Error::LengthMismatch {
                what: "actions (a multiple of the bounds' dimension)",
                expected: values.len().div_ceil(a) * a,
                got: values.len(),
            });
        }
        Ok(values
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let d = i % a;
                f(
                    f64::from(v),
                    f64::from(self.low[d]),
                    f64::from(self.high[d]),
                ) as f32
            })
            .collect())
    }
}

/// The noise injected into the filtered episodes' labels, in scaled action units (see the
/// [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)
)]
#[non_exhaustive]
pub enum InjectedNoise {
    /// Gaussian noise of standard deviation `sigma` on every dimension of every label (jitter).
    Gaussian {
        /// σ (> 0).
        sigma: f32,
    },
    /// Gross errors: Gaussian noise of a large `sigma` on a `fraction` of the labels (each label
    /// independently), the others clean (slips, mislabelled steps).
    Gross {
        /// σ (> 0).
        sigma: f32,
        /// Share of the labels hit, in (0, 1].
        fraction: f32,
    },
}

impl InjectedNoise {
    fn validate(&self) -> Result<()> {
        let (sigma, fraction) = match *self {
            InjectedNoise::Gaussian { sigma } => (sigma, 1.0),
            InjectedNoise::Gross { sigma, fraction } => (sigma, fraction),
        };
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(Error::config("noise.sigma", sigma, "a finite value > 0"));
        }
        if !(fraction > 0.0 && fraction <= 1.0) {
            return Err(Error::config(
                "noise.fraction",
                fraction,
                "a value in (0, 1]",
            ));
        }
        Ok(())
    }
}

/// Where the calibration's "clean" labels come from (recorded in the report; the computation is
/// the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
#[non_exhaustive]
pub enum TrustedSource {
    /// Labels of a scripted or known-good expert: the report's errors are true label errors.
    #[default]
    Labels,
    /// The bootstrap demos, with whatever noise they carry: the report's errors are relative to
    /// the demos' own labels. The grid then also tries the noise-aware test with the demo variance
    /// [`estimate_label_noise`] gives on the memory part ([`Calibration::demo_var`]).
    Demos,
}

/// The thresholds [`calibrate`] sweeps, each list crossed with `radii` (context units). Every
/// other field keeps the base config's value.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct CalibrationGrid {
    /// Retrieval radii (context units).
    pub radii: Vec<f32>,
    /// κ of the noise-aware test, crossed with `gates`.
    pub kappas: Vec<f32>,
    /// Block gates of the noise-aware test (0 = off).
    pub gates: Vec<f32>,
    /// τ_a of the fixed test (scaled action units).
    pub tau_as: Vec<f32>,
    /// z of the noise-scaled test.
    pub zs: Vec<f32>,
}

impl Default for CalibrationGrid {
    /// Radii 0.75, 1.5, 3; noise-aware κ 1, 2, 4 × gate 0, 120; fixed τ_a 0.25, 0.5, 0.75, 1,
    /// 1.25; noise-scaled z 3: 3 × (6 + 5 + 1) = 36 settings, plus the base config.
    fn default() -> Self {
        CalibrationGrid {
            radii: vec![0.75, 1.5, 3.0],
            kappas: vec![1.0, 2.0, 4.0],
            gates: vec![0.0, 120.0],
            tau_as: vec![0.25, 0.5, 0.75, 1.0, 1.25],
            zs: vec![3.0],
        }
    }
}

impl CalibrationGrid {
    /// The settings swept, in report order: `base` first, then per radius the noise-aware
    /// settings (κ-major, with `base`'s noise-aware fields, or their defaults, for the rest and
    /// `demo_var` 0, then each of `demo_vars`), the fixed ones, the noise-scaled ones. A setting
    /// equal to an earlier one is left out.
    pub fn configs(&self, base: &ConsensusConfig, demo_vars: &[f32]) -> Vec<ConsensusConfig> {
        let aware = match base.test {
            Test::NoiseAware(t) => t,
            _ => NoiseAwareTest::default(),
        };
        let fixed = match base.test {
            Test::Fixed(t) => t,
            _ => FixedTest::default(),
        };
        let scaled = match base.test {
            Test::NoiseScaled(t) => t,
            _ => NoiseScaledTest::default(),
        };
        let mut out = vec![*base];
        let mut push = |c: ConsensusConfig| {
            if !out.contains(&c) {
                out.push(c);
            }
        };
        for &radius in &self.radii {
            let mut cfg = *base;
            cfg.retrieval.radius = radius;
            for &kappa in &self.kappas {
                for &gate in &self.gates {
                    for demo_var in std::iter::once(0.0).chain(demo_vars.iter().copied()) {
                        push(ConsensusConfig {
                            test: Test::NoiseAware(NoiseAwareTest {
                                kappa,
                                gate,
                                demo_var,
                                ..aware
                            }),
                            ..cfg
                        });
                    }
                }
            }
            for &tau_a in &self.tau_as {
                push(ConsensusConfig {
                    test: Test::Fixed(FixedTest { tau_a, ..fixed }),
                    ..cfg
                });
            }
            for &z in &self.zs {
                push(ConsensusConfig {
                    test: Test::NoiseScaled(NoiseScaledTest { z, ..scaled }),
                    ..cfg
                });
            }
        }
        out
    }
}

/// Settings of [`calibrate`].
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct CalibrationConfig {
    /// The noise injected into the filtered episodes' labels.
    pub noise: InjectedNoise,
    /// Seed of the noise (same seed and input → same report).
    pub seed: u64,
    /// Segment length L of the filter (≥ 1).
    pub segment_len: usize,
    /// Share of the episodes (the first ones) that seed the memory, in (0, 1).
    pub memory_share: f32,
    /// The most clean labels a chosen setting may alter, as a share in [0, 1] (0.01).
    pub max_clean_altered: f64,
    /// The config the grid varies (the measured-safe default), and the grid's first row.
    pub base: ConsensusConfig,
    /// The thresholds swept.
    pub grid: CalibrationGrid,
    /// Where the clean labels come from.
    pub source: TrustedSource,
    /// Whether the memory part's labels get the same noise (drawn after the filtered
    /// episodes'): for demos recorded by the same noisy expert as the feedback. Off by default
    /// (the memory holds the clean labels).
    pub noisy_memory: bool,
}

impl Default for CalibrationConfig {
    /// Gaussian σ 0.3, seed 1000, L 8, memory share 0.5, clean altered ≤ 1%, the default base
    /// and grid, trusted labels, a clean memory.
    fn default() -> Self {
        CalibrationConfig {
            noise: InjectedNoise::Gaussian { sigma: 0.3 },
            seed: 1000,
            segment_len: 8,
            memory_share: 0.5,
            max_clean_altered: 0.01,
            base: ConsensusConfig::default(),
            grid: CalibrationGrid::default(),
            source: TrustedSource::Labels,
            noisy_memory: false,
        }
    }
}

/// What one setting did to the filtered episodes' labels (see the [module docs](self) for the
/// definitions; errors in scaled action units).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub struct CalibrationRow {
    /// The setting.
    pub config: ConsensusConfig,
    /// Labels the filter changed or dropped.
    pub altered: u64,
    /// Altered labels that were corrupted.
    pub altered_corrupted: u64,
    /// Labels admitted (not dropped).
    pub admitted: u64,
    /// Corrupted share of the altered labels (`None`: nothing altered).
    pub precision: Option<f64>,
    /// Altered share of the corrupted labels (`None`: nothing corrupted).
    pub recall: Option<f64>,
    /// Altered share of the uncorrupted labels (`None`: every label corrupted).
    pub clean_altered: Option<f64>,
    /// Mean ‖admitted − clean‖₂ over the admitted labels (`None`: nothing admitted).
    pub admitted_error: Option<f64>,
    /// `admitted_error` / the raw error (`None` when either is missing or the raw error is 0).
    pub admitted_over_raw: Option<f64>,
}

impl CalibrationRow {
    /// Whether the setting alters at most `limit` of the clean labels (true without clean
    /// labels to alter).
    pub fn within(&self, limit: f64) -> bool {
        self.clean_altered.is_none_or(|c| c <= limit)
    }
}

/// The report of [`calibrate`]: one row per setting, the choice, and what the noise did.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub struct Calibration {
    /// Where the clean labels came from.
    pub source: TrustedSource,
    /// The noise injected.
    pub noise: InjectedNoise,
    /// Its seed.
    pub seed: u64,
    /// Segment length L.
    pub segment_len: usize,
    /// Episodes that seeded the memory.
    pub memory_episodes: usize,
    /// Episodes filtered.
    pub filtered_episodes: usize,
    /// Labels (expert-flagged steps) of the filtered episodes.
    pub labels: u64,
    /// Labels the noise moved by more than δ = 0.1·√A.
    pub corrupted: u64,
    /// Mean ‖raw − clean‖₂ over every label.
    pub raw_error: f64,
    /// The label ceiling: the error left when exactly the corrupted labels are restored.
    pub ceiling: f64,
    /// The per-dimension label variance [`estimate_label_noise`] gives on the memory part
    /// (radius: the smallest grid radius), in squared scaled action units (`None`: no close pair).
    pub demo_var: Option<f32>,
    /// The clean-altered limit the choice used.
    pub max_clean_altered: f64,
    /// One row per setting, in [`CalibrationGrid::configs`] order.
    pub rows: Vec<CalibrationRow>,
    /// Index of the chosen row.
    pub chosen: usize,
    /// Whether the chosen row is within the clean-altered limit (false: none was, and the row
    /// altering the fewest clean labels was taken).
    pub within_limit: bool,
}

impl Calibration {
    /// The chosen row.
    pub fn chosen_row(&self) -> &CalibrationRow {
        &self.rows[self.chosen]
    }

    /// The chosen config (for actions scaled by the calibration's [`ActionBounds`]).
    pub fn config(&self) -> ConsensusConfig {
        self.chosen_row().config
    }

    /// The label ceiling over the raw error (`None` for a raw error of 0).
    pub fn ceiling_over_raw(&self) -> Option<f64> {
        (self.raw_error > 0.0).then(|| self.ceiling / self.raw_error)
    }
}

/// Mixed into the seed for the memory part's noise ([`CalibrationConfig::noisy_memory`]), so that
/// it is drawn from another stream than the filtered episodes'.
const MEMORY_STREAM: u64 = 0x6d65_6d6f_7279_0001;

/// SplitMix64: the calibration's noise source (the core has no RNG dependency). Same seed, same
/// sequence on every platform.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller, the cosine branch; two uniforms per draw).
    fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// How far noise moved a label from its clean value, ‖label − clean‖₂ (in f64), and whether that
/// makes the label *corrupted*: moved by more than δ = 0.1·√A, A the label's length (its action
/// dimensions). The one definition of a corrupted label: [`calibrate`] scores with it (in scaled
/// action units), and so does the `harness` crate's label tally (in the environment's units).
///
/// ```
/// use consistency_core::calibrate::label_noise;
/// // A 4-dimensional label: δ = 0.2.
/// assert!(!label_noise(&[0.1, 0.0, 0.0, 0.0], &[0.0; 4]).1);
/// let (moved, corrupted) = label_noise(&[0.3, 0.0, 0.0, 0.0], &[0.0; 4]);
/// assert!(corrupted && (moved - 0.3).abs() < 1e-6);
/// ```
pub fn label_noise(label: &[f32], clean: &[f32]) -> (f64, bool) {
    let noise = l2(label, clean);
    (noise, noise > 0.1 * (label.len() as f64).sqrt())
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn share(num: u64, den: u64) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

/// An episode with other actions (same states, rewards, flags, contexts).
fn with_actions(ep: &Episode, actions: Vec<f32>) -> Result<Episode> {
    let out = Episode::new(
        ep.id(),
        ep.states.clone(),
        ep.state_dim(),
        actions,
        ep.action_dim(),
        ep.rewards().to_vec(),
        ep.expert_flags().to_vec(),
    )?;
    if ep.context_dim == 0 {
        return Ok(out);
    }
    out.with_contexts(ep.contexts.clone(), ep.context_dim)
}

/// Checks the episodes agree on their dimensions and the bounds, and that every action lies within
/// the bounds; returns them with their actions scaled.
fn scaled_episodes(episodes: &[Episode], bounds: &ActionBounds) -> Result<Vec<Episode>> {
    let Some(first) = episodes.first() else {
        return Err(Error::Empty {
            what: "calibration episodes",
        });
    };
    if first.action_dim() != bounds.dim() {
        return Err(Error::DimensionMismatch {
            what: "action bounds",
            expected: first.action_dim(),
            got: bounds.dim(),
        });
    }
    let mut out = Vec::with_capacity(episodes.len());
    for (e, ep) in episodes.iter().enumerate() {
        for (what, expected, got) in [
            ("state", first.state_dim(), ep.state_dim()),
            ("action", first.action_dim(), ep.action_dim()),
            ("context", first.context_dim, ep.context_dim),
        ] {
            if got != expected {
                return Err(Error::IncompatibleSegment {
                    what,
                    expected,
                    got,
                });
            }
        }
        let a = ep.action_dim();
        if let Some(i) = (0..ep.actions.len())
            .find(|&i| !(bounds.low[i % a]..=bounds.high[i % a]).contains(&ep.actions[i]))
        {
            return Err(Error::ActionOutOfBounds {
                episode: e,
                step: i / a,
                dim: i % a,
                value: ep.actions[i],
                low: bounds.low[i % a],
                high: bounds.high[i % a],
            });
        }
        out.push(with_actions(ep, bounds.scale(&ep.actions)?)?);
    }
    Ok(out)
}

/// The noisy copy of each filtered episode: noise on its expert-flagged steps, clipped to [−1, 1].
fn noisy_episodes(clean: &[Episode], noise: InjectedNoise, seed: u64) -> Result<Vec<Episode>> {
    let mut rng = SplitMix64(seed);
    clean
        .iter()
        .map(|ep| {
            let a = ep.action_dim();
            let mut actions = ep.actions.clone();
            for (t, &expert) in ep.expert_flags().iter().enumerate() {
                if !expert {
                    continue;
                }
                let sigma = match noise {
                    InjectedNoise::Gaussian { sigma } => sigma,
                    InjectedNoise::Gross { sigma, fraction } => {
                        if rng.uniform() >= f64::from(fraction) {
                            continue;
                        }
                        sigma
                    }
                };
                for v in &mut actions[t * a..(t + 1) * a] {
                    let noisy = f64::from(*v) + f64::from(sigma) * rng.normal();
                    *v = noisy.clamp(-1.0, 1.0) as f32;
                }
            }
            with_actions(ep, actions)
        })
        .collect()
}

/// Calibrates the consensus rule on trusted episodes (see the [module docs](self) for what it
/// does, the units and the choice). `episodes` hold clean labels within `bounds` (states,
/// actions, expert flags, and contexts when the filter will see contexts); `encoder` is the one
/// the filter will use.
///
/// # Errors
/// [`Error::Empty`] for no episode; [`Error::InvalidConfig`] naming `episodes` for fewer than 2,
/// or the first setting out of range (`noise.sigma`, `noise.fraction`, `segment_len`,
/// `memory_share`, `max_clean_altered`, a grid value by its consensus key);
/// [`Error::DimensionMismatch`] for bounds of another action dimension;
/// [`Error::IncompatibleSegment`] for episodes of different dimensions;
/// [`Error::ActionOutOfBounds`] naming the first action outside the bounds; encoder errors.
pub fn calibrate<E: SegmentEncoder>(
    episodes: &[Episode],
    bounds: &ActionBounds,
    encoder: &E,
    config: &CalibrationConfig,
) -> Result<Calibration> {
    config.noise.validate()?;
    if config.segment_len == 0 {
        return Err(Error::config("segment_len", 0, "segment_len >= 1"));
    }
    if !(config.memory_share > 0.0 && config.memory_share < 1.0) {
        return Err(Error::config(
            "memory_share",
            config.memory_share,
            "a share in (0, 1)",
        ));
    }
    if !(0.0..=1.0).contains(&config.max_clean_altered) {
        return Err(Error::config(
            "max_clean_altered",
            config.max_clean_altered,
            "a share in [0, 1]",
        ));
    }
    let clean = scaled_episodes(episodes, bounds)?;
    if clean.len() < 2 {
        return Err(Error::config(
            "episodes",
            clean.len(),
            "at least 2 (some seed the memory, the others are filtered)",
        ));
    }
    let n_memory = ((clean.len() as f64 * f64::from(config.memory_share)).round() as usize)
        .clamp(1, clean.len() - 1);
    let (memory_part, filtered) = clean.split_at(n_memory);

    // The memory every setting starts from: the memory part's clean labels, as demos.
    let filter_config = FilterConfig {
        segment_len: config.segment_len,
        requery: RequeryPolicy::Substitute,
    };
    let noisy = noisy_episodes(filtered, config.noise, config.seed)?;
    let memory_labels = if config.noisy_memory {
        noisy_episodes(memory_part, config.noise, config.seed ^ MEMORY_STREAM)?
    } else {
        memory_part.to_vec()
    };
    let mut seeder = ConsistencyFilter::new(
        encoder,
        CosineMemory::new(encoder.dim())?,
        AdmitAll,
        filter_config,
    )?;
    for ep in &memory_labels {
        seeder.seed_demo(ep)?;
    }
    let memory = seeder.memory().clone();

    let min_radius = config
        .grid
        .radii
        .iter()
        .copied()
        .fold(config.base.retrieval.radius, f32::min);
    let demo_var = if min_radius.is_finite() && min_radius > 0.0 {
        let segments: Vec<_> = memory
            .ids()
            .into_iter()
            .filter_map(|id| memory.get(id))
            .collect();
        estimate_label_noise(segments, min_radius)?.map(|n| n.var)
    } else {
        None
    };
    let demo_vars: Vec<f32> = match (config.source, demo_var) {
        (TrustedSource::Demos, Some(v)) if v > 0.0 => vec![v],
        _ => Vec::new(),
    };
    let configs = config.grid.configs(&config.base, &demo_vars);
    let rules = configs
        .iter()
        .map(|c| ConsensusRule::new(*c))
        .collect::<Result<Vec<_>>>()?;

    // What the noise did, the same for every setting.
    let (mut labels, mut corrupted, mut raw_sum, mut ceiling_sum) = (0u64, 0u64, 0f64, 0f64);
    for (c, n) in filtered.iter().zip(&noisy) {
        for t in (0..c.len()).filter(|&t| c.expert_flags()[t]) {
            let (e, is_corrupted) = label_noise(n.action(t), c.action(t));
            labels += 1;
            raw_sum += e;
            if is_corrupted {
                corrupted += 1;
            } else {
                ceiling_sum += e;
            }
        }
    }
    let raw_error = if labels > 0 {
        raw_sum / labels as f64
    } else {
        0.0
    };

    let mut rows = Vec::with_capacity(rules.len());
    for rule in rules {
        let mut filter = ConsistencyFilter::new(encoder, memory.clone(), rule, filter_config)?;
        let (mut altered, mut altered_corrupted, mut admitted, mut admitted_sum) =
            (0u64, 0u64, 0u64, 0f64);
        for (c, n) in filtered.iter().zip(&noisy) {
            let out = filter.filter_episode(n, &mut NoOracle)?;
            let mut admitted_at: Vec<Option<&[f32]>> = vec![None; n.len()];
            for step in &out.admitted {
                admitted_at[step.index] = Some(&step.action);
            }
            for t in (0..c.len()).filter(|&t| c.expert_flags()[t]) {
                let is_corrupted = label_noise(n.action(t), c.action(t)).1;
                if admitted_at[t] != Some(n.action(t)) {
                    altered += 1;
                    altered_corrupted += u64::from(is_corrupted);
                }
                if let Some(a) = admitted_at[t] {
                    admitted += 1;
                    admitted_sum += l2(a, c.action(t));
                }
            }
        }
        let admitted_error = (admitted > 0).then(|| admitted_sum / admitted as f64);
        rows.push(CalibrationRow {
            config: *filter.rule().config(),
            altered,
            altered_corrupted,
            admitted,
            precision: share(altered_corrupted, altered),
            recall: share(altered_corrupted, corrupted),
            clean_altered: share(altered - altered_corrupted, labels - corrupted),
            admitted_error,
            admitted_over_raw: admitted_error
                .filter(|_| raw_error > 0.0)
                .map(|e| e / raw_error),
        });
    }

    let limit = config.max_clean_altered;
    let best_within = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.within(limit))
        .filter_map(|(i, r)| r.admitted_error.map(|e| (i, e)))
        .fold(None::<(usize, f64)>, |best, (i, e)| match best {
            Some((_, b)) if b <= e => best,
            _ => Some((i, e)),
        });
    let (chosen, within_limit) = match best_within {
        Some((i, _)) => (i, true),
        None => {
            let fewest = rows
                .iter()
                .enumerate()
                .fold(None::<(usize, f64)>, |best, (i, r)| {
                    let c = r.clean_altered.unwrap_or(0.0);
                    match best {
                        Some((_, b)) if b <= c => best,
                        _ => Some((i, c)),
                    }
                });
            (fewest.map_or(0, |(i, _)| i), false)
        }
    };

    Ok(Calibration {
        source: config.source,
        noise: config.noise,
        seed: config.seed,
        segment_len: config.segment_len,
        memory_episodes: memory_part.len(),
        filtered_episodes: filtered.len(),
        labels,
        corrupted,
        raw_error,
        ceiling: if labels > 0 {
            ceiling_sum / labels as f64
        } else {
            0.0
        },
        demo_var,
        max_clean_altered: limit,
        rows,
        chosen,
        within_limit,
    })
}
