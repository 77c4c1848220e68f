//! The consensus rule: each step of a candidate is compared with a robust consensus of the memory
//! steps nearest to it in context, never with one neighbour.

use crate::decision::{Decision, DiscardReason, Evidence, KeepReason, Neighbour};
use crate::error::{Error, Result};
use crate::kernel::{self, from_order_key, order_key, sq_dists};
use crate::memory::SegmentMemory;
use crate::rule::{check_tau_sim, l2, retrieve, AdmissionRule};
use crate::segment::{mean_rows_into, Segment};

/// Thresholds of [`ConsensusRule`]. Distances are in the units of the segments' contexts
/// (standardised features: see [`Standardizer`](crate::Standardizer)); action thresholds are L2
/// distances in action units.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct ConsensusConfig {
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
    /// bias (conservative: fewer alterations). [`estimate_label_noise`] estimates it from the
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
    /// have is an error of [`decide`](AdmissionRule::decide).
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "ActionDims::is_empty")
    )]
    pub exempt_dims: ActionDims,
}

/// A set of action dimensions, indices `0..ActionDims::CAPACITY` (see
/// [`ConsensusConfig::exempt_dims`]). With the `serde` feature it reads and writes as a list of
/// indices, e.g. `[3]`.
///
/// ```
/// use consistency_core::ActionDims;
/// let dims = ActionDims::from_indices([3, 1])?;
/// assert!(dims.contains(3) && !dims.contains(0));
/// assert_eq!(dims.iter().collect::<Vec<_>>(), vec![1, 3]);
/// assert!(ActionDims::from_indices([64]).is_err());
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ActionDims(u64);

impl ActionDims {
    /// The largest dimension count a set can index.
    pub const CAPACITY: usize = 64;

    /// The empty set.
    pub const fn none() -> Self {
        ActionDims(0)
    }

    /// The set of `indices` (duplicates allowed).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for an index ≥ [`ActionDims::CAPACITY`].
    pub fn from_indices(indices: impl IntoIterator<Item = usize>) -> Result<Self> {
        let mut bits = 0u64;
        for d in indices {
            if d >= Self::CAPACITY {
                return Err(Error::config(
                    "exempt_dims",
                    d,
                    "action dimension indices below 64",
                ));
            }
            bits |= 1 << d;
        }
        Ok(ActionDims(bits))
    }

    /// Whether dimension `d` is in the set.
    pub fn contains(self, d: usize) -> bool {
        d < Self::CAPACITY && self.0 & (1 << d) != 0
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }

    /// How many dimensions the set holds.
    pub fn len(&self) -> usize {
        self.0.count_ones() as usize
    }

    /// The indices, in increasing order (one step per index in the set, none for the empty set).
    pub fn iter(self) -> impl Iterator<Item = usize> {
        let mut bits = self.0;
        std::iter::from_fn(move || {
            (bits != 0).then(|| {
                let d = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                d
            })
        })
    }

    /// Dimensions of an `a_dim`-dimensional action outside the set.
    pub(crate) fn tested(self, a_dim: usize) -> usize {
        let below = if a_dim >= Self::CAPACITY {
            self.0
        } else {
            self.0 & ((1u64 << a_dim) - 1)
        };
        a_dim - below.count_ones() as usize
    }

    /// An error when the set names a dimension an `a_dim`-dimensional action does not have.
    pub(crate) fn check(self, a_dim: usize) -> Result<()> {
        match self.iter().find(|&d| d >= a_dim) {
            Some(d) => Err(Error::config(
                "exempt_dims",
                d,
                "dimensions the candidate's actions have",
            )),
            None => Ok(()),
        }
    }

    /// L2 distance of `a` and `b` over the dimensions outside the set (the whole distance when
    /// the set is empty, bit for bit).
    pub(crate) fn l2(self, a: &[f32], b: &[f32]) -> f32 {
        if self.is_empty() {
            return l2(a, b);
        }
        a.iter()
            .zip(b)
            .enumerate()
            .filter(|(d, _)| !self.contains(*d))
            .map(|(_, (&x, &y))| (f64::from(x) - f64::from(y)).powi(2))
            .sum::<f64>()
            .sqrt() as f32
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for ActionDims {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for ActionDims {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let v = <Vec<usize>>::deserialize(d)?;
        ActionDims::from_indices(v).map_err(serde::de::Error::custom)
    }
}

impl Default for ConsensusConfig {
    /// k_segments 32, τ_sim −1 (every retrieved segment), k_steps 16, radius 1.5, min_support 5,
    /// z 3.0, τ_floor 0.05, no fixed τ_a, chunk_frac 0.5, chunk_support 8, min_agree 0, no ridge,
    /// noise-aware mode off (κ 0; min weight 0.5, demo variance 0 when it is switched on), no
    /// exempt dimensions.
    fn default() -> Self {
        ConsensusConfig {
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

impl ConsensusConfig {
    /// Checks every field's range.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        if self.k_segments == 0 {
            return Err(Error::config(
                "k_segments",
                self.k_segments,
                "k_segments >= 1",
            ));
        }
        check_tau_sim(self.tau_sim)?;
        if self.k_steps == 0 {
            return Err(Error::config("k_steps", self.k_steps, "k_steps >= 1"));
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
}

/// Residuals of the noise-aware consensus rule accumulated over decisions (e.g. over the episodes
/// of one run): Σ_t ‖a_t − c_t‖² against Σ_t V_t over every supported step seen. A ratio near
/// what clean feedback gives means the residuals are explained by the context bias; a larger one
/// that the feedback is noisier than that. Feed it every decision with [`observe`](Self::observe)
/// and set [`ConsensusConfig::noise_gate`] from [`ratio`](Self::ratio) between episodes
/// ([`ConsistencyFilter::rule_mut`](crate::ConsistencyFilter::rule_mut) and
/// [`ConsensusRule::set_config`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResidualTally {
    /// Σ ‖a_t − c_t‖² over the supported steps observed.
    pub residual2: f64,
    /// Σ V_t over the same steps.
    pub expected: f64,
    /// Steps observed (supported steps of noise-aware decisions).
    pub steps: usize,
}

impl ResidualTally {
    /// Adds the supported steps of a decision's evidence (nothing for a decision without
    /// `step_expected`, i.e. not made in the noise-aware mode).
    pub fn observe(&mut self, evidence: &Evidence) {
        // An unsupported step has gap 0 and V 0: it adds nothing and is not counted.
        for (t, &v) in evidence.step_expected.iter().enumerate() {
            let g = f64::from(evidence.step_gaps.get(t).copied().unwrap_or(0.0));
            if g > 0.0 || v > 0.0 {
                self.residual2 += g * g;
                self.expected += f64::from(v);
                self.steps += 1;
            }
        }
    }

    /// Σ residual² / Σ V (`None` before any step with V > 0).
    pub fn ratio(&self) -> Option<f64> {
        (self.expected > 0.0).then(|| self.residual2 / self.expected)
    }
}

/// Label noise estimated from pairs of stored steps: see [`estimate_label_noise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelNoise {
    /// Per-dimension label variance σ² = mean over the pairs of ‖y_j − y_k‖² / (2A).
    pub var: f32,
    /// Pairs it was estimated from.
    pub pairs: usize,
}

/// Estimates the per-dimension label noise σ² of stored segments (for
/// [`ConsensusConfig::noise_demo_var`]) from every pair of steps of *different* episodes
/// ([`Origin::episode`](crate::Origin)) whose contexts lie within `radius` of each other: at
/// nearly the same context the expert's clean action is nearly the same, so
/// E‖y_j − y_k‖² ≈ 2A σ² (any context bias left inflates the estimate, so keep `radius` small).
/// `None` when no pair is that close. Cost: quadratic in the number of steps.
///
/// # Errors
/// [`Error::InvalidConfig`] for a `radius` that is not finite and > 0;
/// [`Error::IncompatibleSegment`] when the segments' action or context dimensions differ.
pub fn estimate_label_noise<'a>(
    segments: impl IntoIterator<Item = &'a Segment>,
    radius: f32,
) -> Result<Option<LabelNoise>> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Error::config("radius", radius, "a finite value > 0"));
    }
    let segs: Vec<&Segment> = segments.into_iter().collect();
    let Some(first) = segs.first() else {
        return Ok(None);
    };
    let (a_dim, c_dim) = (first.action_dim(), first.context_dim());
    for s in &segs {
        if s.action_dim() != a_dim {
            return Err(Error::IncompatibleSegment {
                what: "action",
                expected: a_dim,
                got: s.action_dim(),
            });
        }
        if s.context_dim() != c_dim {
            return Err(Error::IncompatibleSegment {
                what: "context",
                expected: c_dim,
                got: s.context_dim(),
            });
        }
    }
    let steps: Vec<(u64, &[f32], &[f32])> = segs
        .iter()
        .flat_map(|s| (0..s.len()).map(move |t| (s.origin().episode, s.context(t), s.action(t))))
        .collect();
    let r2 = f64::from(radius).powi(2);
    let sq = |x: &[f32], y: &[f32]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (f64::from(*p) - f64::from(*q)).powi(2))
            .sum::<f64>()
    };
    let (mut sum, mut pairs) = (0f64, 0usize);
    for (i, &(ei, xi, yi)) in steps.iter().enumerate() {
        for &(ej, xj, yj) in &steps[i + 1..] {
            if ei != ej && sq(xi, xj) <= r2 {
                sum += sq(yi, yj);
                pairs += 1;
            }
        }
    }
    Ok((pairs > 0).then(|| LabelNoise {
        var: (sum / (2.0 * a_dim as f64 * pairs as f64)) as f32,
        pairs,
    }))
}

/// The project's admission rule (the default in the harness): a per-step, context-aligned robust
/// consensus with explicit support, instead of the paper's single time-aligned reference.
///
/// For a candidate of L steps with actions a_t and contexts x_t ([`Segment::context`]):
///
/// 1. retrieve the `k_segments` most similar stored segments (similarity ≥ `tau_sim`) and pool
///    the steps of those that may serve as references ([`Admission::is_reference`]: never a
///    requery-substituted chunk, whose labels came from memory itself). Empty memory → **Keep**.
/// 2. for each step t: the supporting steps are the `k_steps` pool steps nearest to x_t with
///    ‖x_j − x_t‖₂ ≤ `radius` (ties by lower segment id, then step). With n_t < `min_support`
///    the step is *unsupported* and left alone. Otherwise the consensus c_t is the per-dimension
///    median of their labels, σ̂_t the per-dimension 1.4826 · MAD, and the threshold
///    τ_a,t = max(`tau_floor`, z · ‖σ̂_t‖₂ · 1.2533 / √n_t) (or the fixed `tau_a`): the median's
///    standard error, so the threshold grows with the noise of the labels in memory. Step t is an
///    *outlier* when ‖a_t − c_t‖₂ > τ_a,t, unless `min_agree` > 0 supporting labels lie within
///    τ_a,t of a_t (another mode of the expert, not noise).
/// 3. no supported step → **Keep** ([`KeepReason::Unsupported`]); no outlier → **Keep**
///    (consistent).
/// 4. outliers > `chunk_frac` · L and mean support ≥ `chunk_support` (a well-supported block that
///    mostly disagrees): if the mean residual ‖mean_t (a_t − c_t)‖₂ over the supported steps exceeds
///    the median τ_a,t, the disagreement is systematic → **Discard**
///    ([`DiscardReason::Disagrees`]); otherwise it is jitter → **Requery** with the consensus chunk
///    as the proposal (unsupported steps keep their own action).
/// 5. otherwise → **Correct**: exactly the outlier steps take their consensus action.
///
/// **Noise-aware mode** (`noise_kappa` > 0, opt-in): steps 2–5 change. A supported step is
/// compared with V_t, the squared residual a clean label is expected to have at its context
/// (the supporting labels' mean squared distance to c_t beyond A · `noise_demo_var`, plus the
/// consensus's squared standard error), and shrunk by w_t = (1 − κ · V_t / ‖a_t − c_t‖²)₊ when
/// w_t ≥ `noise_min_weight`; with `noise_gate` > 0 the block is altered only when
/// Σ_t ‖a_t − c_t‖² > `noise_gate` · Σ_t V_t. The outcome is **Keep** or **Correct** (the
/// corrected steps take a_t + w_t (c_t − a_t)); the evidence adds `step_expected` (V_t) and
/// `step_weights` (w_t). [`estimate_label_noise`] estimates `noise_demo_var` from memory;
/// [`ResidualTally`] accumulates the residuals against V_t across episodes, to open or close the
/// gate for a whole run.
///
/// Why it differs from the paper's rule: a single neighbour's labels carry the same noise as the
/// candidate, and a per-step test of two independent noisy labels is decided by the noise; the
/// median of many supporting labels is not (docs/method.md has the measurements).
///
/// ```
/// use consistency_core::*;
/// // Memory: 8 clean segments in the same context (state 0), action 0.5.
/// let seg = |a: &[f32]| Segment::from_rows(&vec![vec![0.0]; a.len()], &a.iter().map(|&x| vec![x]).collect::<Vec<_>>(), &vec![0.0; a.len()], Origin::default());
/// let mut memory = CosineMemory::new(2)?;
/// for _ in 0..8 { memory.insert(seg(&[0.5; 4])?, &[1.0, 0.0])?; }
/// let rule = ConsensusRule::new(ConsensusConfig::default())?;
/// // One noisy step: exactly that step is corrected to the consensus.
/// let d = rule.decide(&seg(&[0.5, 0.5, -0.4, 0.5])?, &[1.0, 0.0], &memory)?;
/// assert_eq!(d, Decision::Correct { evidence: d.evidence().clone(), steps: vec![2], replacement: vec![0.5] });
/// // A clean candidate is kept.
/// assert_eq!(rule.decide(&seg(&[0.5; 4])?, &[1.0, 0.0], &memory)?.kind(), DecisionKind::Keep);
/// # Ok::<(), consistency_core::Error>(())
/// ```
///
/// [`Admission::is_reference`]: crate::Admission::is_reference
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ConsensusRule {
    config: ConsensusConfig,
}

impl ConsensusRule {
    /// A rule with a validated config.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`ConsensusConfig::validate`].
    pub fn new(config: ConsensusConfig) -> Result<Self> {
        config.validate()?;
        Ok(ConsensusRule { config })
    }

    /// The rule's thresholds.
    pub fn config(&self) -> &ConsensusConfig {
        &self.config
    }

    /// Replaces the thresholds (e.g. the noise gate between episodes).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`ConsensusConfig::validate`]; the rule is then unchanged.
    pub fn set_config(&mut self, config: ConsensusConfig) -> Result<()> {
        config.validate()?;
        self.config = config;
        Ok(())
    }
}

/// Median of `v` (sorted in place; mean of the two middle values for an even count).
fn median(v: &mut [f32]) -> f32 {
    v.sort_unstable_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        ((f64::from(v[n / 2 - 1]) + f64::from(v[n / 2])) / 2.0) as f32
    }
}

/// [`median`] of the floats whose [`order_key`]s are `keys` (reordered): the same value, since
/// integer order on the keys is `total_cmp` order on the floats and equal keys are equal floats.
/// Up to 32 keys, the two middle order statistics are found by counting instead of sorting
/// (branch-free and vectorised over a fixed-size padded copy): the key at sorted position p is one
/// with at most p keys below it and more than p at or below it.
fn median_of_keys(keys: &mut [i32]) -> f32 {
    let n = keys.len();
    let (lo, hi) = match n {
        0..=16 => middle_keys::<16>(keys),
        17..=32 => middle_keys::<32>(keys),
        _ => {
            keys.sort_unstable();
            (keys[(n - 1) / 2], keys[n / 2])
        }
    };
    if n % 2 == 1 {
        from_order_key(hi)
    } else {
        ((f64::from(from_order_key(lo)) + f64::from(from_order_key(hi))) / 2.0) as f32
    }
}

/// The keys at sorted positions ⌊(n−1)/2⌋ and ⌊n/2⌋ of `keys` (n ≤ N; (0, 0) when empty).
fn middle_keys<const N: usize>(keys: &[i32]) -> (i32, i32) {
    let n = keys.len().min(N);
    // Padding above every key of a finite float (i32::MAX is the key of a NaN) and never counted:
    // counts run over the real keys' positions only through the mask.
    let mut padded = [i32::MAX; N];
    let mut real = [0u32; N];
    padded[..n].copy_from_slice(&keys[..n]);
    real[..n].fill(1);
    let (mid_lo, mid_hi) = ((n.max(1) - 1) as u32 / 2, n as u32 / 2);
    let (mut lo, mut hi) = (0i32, 0i32);
    for &k in &keys[..n] {
        let (mut below, mut at_or_below) = (0u32, 0u32);
        for (&o, &r) in padded.iter().zip(&real) {
            below += u32::from(o < k) & r;
            at_or_below += u32::from(o <= k) & r;
        }
        if below <= mid_lo && mid_lo < at_or_below {
            lo = k;
        }
        if below <= mid_hi && mid_hi < at_or_below {
            hi = k;
        }
    }
    (lo, hi)
}

/// The indices, ascending, of the in-radius distances (`d ≤ r2`) at or below a bound that is at
/// least the `n`-th smallest of them (1 ≤ n < their count): a superset of the `n` nearest steps,
/// usually a small one (16 of 256 steps: a few dozen). The bound: split the distances into at least
/// `n` chunks; each chunk's smallest in-radius distance is at most the largest of those minima, so
/// at least `n` in-radius distances lie at or below it (a chunk without any makes the bound `r2`).
fn nearest_candidates(dist: &[f64], r2: f64, n: usize, out: &mut Vec<usize>) {
    let size = dist.len() / n.max(1);
    let bound = if size >= 2 {
        dist.chunks(size)
            .map(|ch| {
                ch.iter()
                    .fold(f64::INFINITY, |m, &d| if d <= r2 { m.min(d) } else { m })
            })
            .fold(0f64, f64::max)
            .min(r2)
    } else {
        r2
    };
    // Branch-free compaction (k ≤ g throughout).
    out.clear();
    out.resize(dist.len(), 0);
    let mut k = 0;
    for (g, &d) in dist.iter().enumerate() {
        out[k] = g;
        k += usize::from(d <= bound);
    }
    out.truncate(k);
}

/// Rows of the sorting network of the per-step medians (at most this many supporting labels).
const NETWORK_ROWS: usize = 16;

/// Action dimensions sorted together by one pass of the network.
const LANES: usize = 4;

/// Comparators (i < j) of Batcher's odd–even merge sort of `n` rows (a power of two).
fn sorting_network(n: usize) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    let mut p = 1;
    while p < n {
        let mut k = p;
        while k >= 1 {
            let mut j = k % p;
            while j + k < n {
                for i in 0..k.min(n - j - k) {
                    if (i + j) / (2 * p) == (i + j + k) / (2 * p) {
                        pairs.push((i + j, i + j + k));
                    }
                }
                j += 2 * k;
            }
            k /= 2;
        }
        p *= 2;
    }
    pairs
}

/// Solves the symmetric positive-definite system `m · x = b` (m is p × p, row-major; b is p × q)
/// in place by Cholesky factorisation; `None` when m is not positive definite.
fn cholesky_solve(m: &mut [f64], p: usize, b: &mut [f64], q: usize) -> Option<()> {
    for j in 0..p {
        let mut d = m[j * p + j];
        for k in 0..j {
            d -= m[j * p + k] * m[j * p + k];
        }
        if d <= 1e-12 {
            return None;
        }
        let d = d.sqrt();
        m[j * p + j] = d;
        for i in j + 1..p {
            let mut v = m[i * p + j];
            for k in 0..j {
                v -= m[i * p + k] * m[j * p + k];
            }
            m[i * p + j] = v / d;
        }
    }
    for c in 0..q {
        for i in 0..p {
            let mut v = b[i * q + c];
            for k in 0..i {
                v -= m[i * p + k] * b[k * q + c];
            }
            b[i * q + c] = v / m[i * p + i];
        }
        for i in (0..p).rev() {
            let mut v = b[i * q + c];
            for k in i + 1..p {
                v -= m[k * p + i] * b[k * q + c];
            }
            b[i * q + c] = v / m[i * p + i];
        }
    }
    Some(())
}

/// Scratch buffers of one local-linear fit.
#[derive(Default)]
struct Fit {
    m: Vec<f64>,
    b: Vec<f64>,
}

impl Fit {
    /// Ridge fit of `y` (n × q) on `[1, x]` (x: n × c offsets), slope penalised by `lambda`.
    /// Returns (intercept (q), leverage of the origin, per-dimension residual scale) or `None`.
    fn solve(
        &mut self,
        x: &[f64],
        y: &[f64],
        n: usize,
        c: usize,
        q: usize,
        lambda: f64,
    ) -> Option<(Vec<f64>, f64, Vec<f64>)> {
        let p = c + 1;
        self.m.clear();
        self.m.resize(p * p, 0.0);
        self.b.clear();
        self.b.resize(p * (q + 1), 0.0);
        let w = q + 1;
        for j in 0..n {
            let row = |i: usize| if i == 0 { 1.0 } else { x[j * c + i - 1] };
            for a in 0..p {
                let ra = row(a);
                for bcol in 0..=a {
                    self.m[a * p + bcol] += ra * row(bcol);
                }
                for d in 0..q {
                    self.b[a * w + d] += ra * y[j * q + d];
                }
            }
        }
        for a in 0..p {
            for bcol in 0..a {
                self.m[bcol * p + a] = self.m[a * p + bcol];
            }
            if a > 0 {
                self.m[a * p + a] += lambda;
            }
        }
        // The last column solves for e0: its first entry is the leverage of the origin.
        self.b[q] = 1.0;
        cholesky_solve(&mut self.m, p, &mut self.b, w)?;
        let intercept: Vec<f64> = (0..q).map(|d| self.b[d]).collect();
        let leverage = self.b[q];
        let mut scale = Vec::with_capacity(q);
        let mut res: Vec<f32> = Vec::with_capacity(n);
        for d in 0..q {
            res.clear();
            for j in 0..n {
                let mut pred = self.b[d];
                for i in 0..c {
                    pred += self.b[(i + 1) * w + d] * x[j * c + i];
                }
                res.push((y[j * q + d] - pred).abs() as f32);
            }
            scale.push(1.4826 * f64::from(median(&mut res)));
        }
        Some((intercept, leverage, scale))
    }
}

impl AdmissionRule for ConsensusRule {
    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        let c = &self.config;
        // A rule deserialised with the `serde` feature did not pass through `new`: check here, so
        // a bad config is an error, never a panic (a few comparisons per decision).
        c.validate()?;
        // Before retrieval, so that a bad set is an error even against an empty memory.
        c.exempt_dims.check(candidate.action_dim())?;
        let (retrieved, mut evidence) = match retrieve(memory, embedding, c.k_segments)? {
            Ok(hits) => hits,
            Err(keep) => return Ok(keep),
        };
        let (l, a_dim, c_dim) = (
            candidate.len(),
            candidate.action_dim(),
            candidate.context_dim(),
        );
        let exempt = c.exempt_dims;
        // (1) the reference pool. The retrieved segments lie anywhere in a large memory: start
        // loading their contexts and actions for all of them before reading any (a hint only).
        for &(id, _) in retrieved.iter().take_while(|(_, s)| *s >= c.tau_sim) {
            if let Some(seg) = memory.get(id) {
                kernel::prefetch(seg.contexts());
                kernel::prefetch(seg.actions());
            }
        }
        let mut pool: Vec<(u64, &Segment)> = Vec::with_capacity(retrieved.len());
        let cand_mean_a = candidate.mean_action();
        let cand_mean_r = candidate.mean_reward();
        for &(id, similarity) in retrieved.iter().take_while(|(_, s)| *s >= c.tau_sim) {
            let Some(seg) = memory.get(id) else { continue };
            if seg.action_dim() != a_dim {
                return Err(Error::IncompatibleSegment {
                    what: "action",
                    expected: seg.action_dim(),
                    got: a_dim,
                });
            }
            if seg.context_dim() != c_dim {
                return Err(Error::IncompatibleSegment {
                    what: "context",
                    expected: seg.context_dim(),
                    got: c_dim,
                });
            }
            if !seg.admission().is_reference() {
                continue;
            }
            // The gaps are filled in below, from the flattened pool.
            evidence.neighbours.push(Neighbour {
                id,
                similarity,
                action_gap: 0.0,
                reward_gap: 0.0,
                conflicting: false,
            });
            pool.push((id.0, seg));
        }
        // (2) per-step consensus. The pool's steps are flattened once, in pool order (segment by
        // segment, step by step; `g` below): contexts dimension-major in f64, so the distance loop
        // runs over steps and vectorises; actions row-major; and each step's rank in (segment id,
        // step) order, the tie-break between equal distances.
        let total: usize = pool.iter().map(|(_, seg)| seg.len()).sum();
        let mut ctx = vec![0f32; total * c_dim];
        let mut acts: Vec<f32> = Vec::with_capacity(total * a_dim);
        let mut owner: Vec<(usize, usize)> = Vec::with_capacity(total);
        let mut first = Vec::with_capacity(pool.len());
        for (p, &(_, seg)) in pool.iter().enumerate() {
            first.push(owner.len());
            for j in 0..seg.len() {
                let g = owner.len();
                for (d, &v) in seg.context(j).iter().enumerate() {
                    ctx[d * total + g] = v;
                }
                acts.extend_from_slice(seg.action(j));
                owner.push((p, j));
            }
        }
        let (mut acc, mut mean) = (Vec::with_capacity(a_dim), Vec::with_capacity(a_dim));
        for (p, (nb, &(_, seg))) in evidence.neighbours.iter_mut().zip(&pool).enumerate() {
            let rows = &acts[first[p] * a_dim..(first[p] + seg.len()) * a_dim];
            mean_rows_into(rows, a_dim, &mut acc, &mut mean);
            nb.action_gap = exempt.l2(&cand_mean_a, &mean);
            nb.reward_gap = (cand_mean_r - seg.mean_reward()).abs();
        }
        let mut by_id: Vec<usize> = (0..pool.len()).collect();
        by_id.sort_by_key(|&p| pool[p].0);
        // rank[g]: the step's position in (segment id, step) order, the tie-break of equal
        // distances.
        let mut rank = vec![0usize; total];
        for (r, g) in by_id
            .iter()
            .flat_map(|&p| first[p]..first[p] + pool[p].1.len())
            .enumerate()
        {
            rank[g] = r;
        }
        let r2 = f64::from(c.radius).powi(2);
        // Squared distances of one candidate step to every pool step (`sq_dists` overwrites it).
        let mut dist: Vec<f64> = vec![0.0; total];
        // Bit patterns of the candidate steps' distances (`nearest_candidates`): distances are
        // ≥ +0, so their bit patterns order like their values.
        let mut bits: Vec<u64> = Vec::with_capacity(total);
        let mut ties: Vec<(usize, usize)> = Vec::new();
        let mut cands: Vec<usize> = Vec::with_capacity(total);
        let mut near: Vec<(f64, u64, usize, usize)> = Vec::new();
        let mut sel: Vec<usize> = Vec::with_capacity(c.k_steps);
        let network = sorting_network(NETWORK_ROWS);
        let mut column: Vec<i32> = Vec::with_capacity(c.k_steps);
        let mut dev: Vec<i32> = Vec::with_capacity(c.k_steps);
        let (mut xs, mut ys, mut fit) = (Vec::new(), Vec::new(), Fit::default());
        let mut consensus = Vec::with_capacity(l * a_dim);
        let mut outliers = Vec::new();
        let mut supported = Vec::new();
        let noise_aware = c.noise_kappa > 0.0;
        // Noise-aware mode: the candidate's actions with the altered steps shrunk.
        let mut shrunk = if noise_aware {
            candidate.actions().to_vec()
        } else {
            Vec::new()
        };
        for t in 0..l {
            let x_t = candidate.context(t);
            // Squared distances summed in f64 dimension by dimension, as one step at a time would.
            sq_dists(x_t, &ctx, &mut dist);
            let in_radius = dist.iter().filter(|&&d| d <= r2).count();
            let n = in_radius.min(c.k_steps);
            let a_t = candidate.action(t);
            if n < c.min_support {
                evidence.step_support.push(n as u32);
                evidence.step_gaps.push(0.0);
                evidence.step_thresholds.push(0.0);
                if noise_aware {
                    evidence.step_expected.push(0.0);
                    evidence.step_weights.push(0.0);
                }
                consensus.extend_from_slice(a_t);
                continue;
            }
            // The n nearest. The local-linear fit sums over them in order, so it gets them in the
            // order the straightforward scan-and-select produces; the medians do not depend on it.
            sel.clear();
            if c.ridge.is_some() {
                near.clear();
                for (g, &(p, j)) in owner.iter().enumerate() {
                    if dist[g] <= r2 {
                        near.push((dist[g], pool[p].0, p, j));
                    }
                }
                if near.len() > n {
                    near.select_nth_unstable_by(n - 1, |a, b| {
                        a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.3.cmp(&b.3))
                    });
                    near.truncate(n);
                }
                sel.extend(near.iter().map(|&(_, _, p, j)| first[p] + j));
            } else if in_radius == n {
                sel.extend((0..total).filter(|&g| dist[g] <= r2));
            } else {
                // Every step nearer than the n-th smallest distance, then the steps at exactly that
                // distance by rank.
                nearest_candidates(&dist, r2, n, &mut cands);
                bits.clear();
                bits.extend(cands.iter().map(|&g| dist[g].to_bits()));
                let nth = *bits.select_nth_unstable(n - 1).1;
                ties.clear();
                for &g in &cands {
                    let b = dist[g].to_bits();
                    if b < nth {
                        sel.push(g);
                    } else if b == nth {
                        ties.push((rank[g], g));
                    }
                }
                let need = n - sel.len();
                if ties.len() > need {
                    ties.select_nth_unstable(need.max(1) - 1);
                }
                sel.extend(ties.iter().take(need).map(|&(_, g)| g));
            }
            let start = consensus.len();
            let mut fitted = None;
            if let Some(lambda) = c.ridge {
                xs.clear();
                ys.clear();
                for &g in &sel {
                    xs.extend(
                        x_t.iter()
                            .enumerate()
                            .map(|(d, &o)| f64::from(ctx[d * total + g]) - f64::from(o)),
                    );
                    ys.extend(
                        acts[g * a_dim..(g + 1) * a_dim]
                            .iter()
                            .map(|&v| f64::from(v)),
                    );
                }
                fitted = fit.solve(&xs, &ys, n, c_dim, a_dim, f64::from(lambda) * n as f64);
            }
            let se = match fitted {
                Some((intercept, leverage, scale)) => {
                    consensus.extend(intercept.iter().map(|&v| v as f32));
                    let spread2: f64 = scale
                        .iter()
                        .enumerate()
                        .filter(|&(d, _)| !exempt.contains(d))
                        .map(|(_, s)| s * s)
                        .sum();
                    spread2.sqrt() * leverage.max(0.0).sqrt()
                }
                None if (1..=NETWORK_ROWS).contains(&n) => {
                    // Up to 16 labels: four action dimensions at a time, sorted together by a
                    // sorting network (lanes = dimensions; padding rows sort last).
                    let mut spread2 = 0f64;
                    let (lo, hi) = ((n - 1) / 2, n / 2);
                    let middle = |rows: &[[i32; LANES]; NETWORK_ROWS], l: usize| {
                        let (a, b) = (from_order_key(rows[lo][l]), from_order_key(rows[hi][l]));
                        if n % 2 == 1 {
                            b
                        } else {
                            ((f64::from(a) + f64::from(b)) / 2.0) as f32
                        }
                    };
                    for d0 in (0..a_dim).step_by(LANES) {
                        let lanes = (a_dim - d0).min(LANES);
                        let mut rows = [[i32::MAX; LANES]; NETWORK_ROWS];
                        for (row, &g) in rows.iter_mut().zip(&sel) {
                            for (key, &v) in row
                                .iter_mut()
                                .zip(&acts[g * a_dim + d0..g * a_dim + d0 + lanes])
                            {
                                *key = order_key(v);
                            }
                        }
                        kernel::sort_lanes(&mut rows, &network);
                        let mut devs = [[i32::MAX; LANES]; NETWORK_ROWS];
                        let mut meds = [0f32; LANES];
                        for (l, m) in meds.iter_mut().enumerate().take(lanes) {
                            *m = middle(&rows, l);
                        }
                        for (dev_row, row) in devs.iter_mut().zip(&rows).take(n) {
                            for l in 0..lanes {
                                dev_row[l] = order_key((from_order_key(row[l]) - meds[l]).abs());
                            }
                        }
                        kernel::sort_lanes(&mut devs, &network);
                        for (l, &med) in meds.iter().enumerate().take(lanes) {
                            let sigma = 1.4826 * f64::from(middle(&devs, l));
                            if !exempt.contains(d0 + l) {
                                spread2 += sigma * sigma;
                            }
                            consensus.push(med);
                        }
                    }
                    spread2.sqrt() * 1.2533 / (n as f64).sqrt()
                }
                None => {
                    let mut spread2 = 0f64;
                    for d in 0..a_dim {
                        column.clear();
                        column.extend(sel.iter().map(|&g| order_key(acts[g * a_dim + d])));
                        let med = median_of_keys(&mut column);
                        dev.clear();
                        dev.extend(
                            column
                                .iter()
                                .map(|&k| order_key((from_order_key(k) - med).abs())),
                        );
                        let sigma = 1.4826 * f64::from(median_of_keys(&mut dev));
                        if !exempt.contains(d) {
                            spread2 += sigma * sigma;
                        }
                        consensus.push(med);
                    }
                    spread2.sqrt() * 1.2533 / (n as f64).sqrt()
                }
            };
            // An exempt dimension's consensus is the label's own value: no residual, no correction.
            for d in exempt.iter() {
                consensus[start + d] = a_t[d];
            }
            let gap = exempt.l2(a_t, &consensus[start..start + a_dim]);
            if noise_aware {
                // Expected squared residual of a clean label: the spread the memory's own label
                // noise does not explain (context bias) plus the consensus's squared error.
                // The spread is the mean squared distance of the supporting labels to the
                // consensus (not the MAD: a minority mode of the expert must count).
                let cons_t = &consensus[start..start + a_dim];
                let ms2 = sel
                    .iter()
                    .map(|&g| {
                        acts[g * a_dim..(g + 1) * a_dim]
                            .iter()
                            .zip(cons_t)
                            .enumerate()
                            .filter(|&(d, _)| !exempt.contains(d))
                            .map(|(_, (&y, &m))| (f64::from(y) - f64::from(m)).powi(2))
                            .sum::<f64>()
                    })
                    .sum::<f64>()
                    / n as f64;
                let v = (ms2 - exempt.tested(a_dim) as f64 * f64::from(c.noise_demo_var)).max(0.0)
                    + se * se;
                let kv = f64::from(c.noise_kappa) * v;
                let g2 = f64::from(gap) * f64::from(gap);
                let w = if g2 > 0.0 {
                    (1.0 - kv / g2).max(0.0)
                } else {
                    0.0
                };
                // The gap at which w reaches the minimum weight: the step's threshold.
                let tau =
                    ((kv / (1.0 - f64::from(c.noise_min_weight))).sqrt() as f32).max(c.tau_floor);
                evidence.step_support.push(n as u32);
                evidence.step_gaps.push(gap);
                evidence.step_thresholds.push(tau);
                evidence.step_expected.push(v as f32);
                supported.push(t);
                let altered = gap > c.tau_floor
                    && w > 0.0
                    && w >= f64::from(c.noise_min_weight)
                    && (c.min_agree == 0
                        || sel
                            .iter()
                            .filter(|&&g| exempt.l2(a_t, &acts[g * a_dim..(g + 1) * a_dim]) <= tau)
                            .count()
                            < c.min_agree);
                evidence
                    .step_weights
                    .push(if altered { w as f32 } else { 0.0 });
                if altered {
                    outliers.push(t);
                    for (d, &a) in a_t.iter().enumerate() {
                        let cd = f64::from(consensus[start + d]);
                        shrunk[t * a_dim + d] = (f64::from(a) + w * (cd - f64::from(a))) as f32;
                    }
                }
                continue;
            }
            let tau = match c.tau_a {
                Some(tau) => tau,
                None => ((f64::from(c.z) * se) as f32).max(c.tau_floor),
            };
            evidence.step_support.push(n as u32);
            evidence.step_gaps.push(gap);
            evidence.step_thresholds.push(tau);
            supported.push(t);
            let agreeing = || {
                sel.iter()
                    .filter(|&&g| exempt.l2(a_t, &acts[g * a_dim..(g + 1) * a_dim]) <= tau)
                    .count()
            };
            if gap > tau && (c.min_agree == 0 || agreeing() < c.min_agree) {
                outliers.push(t);
            }
        }
        if noise_aware && c.noise_gate > 0.0 && !outliers.is_empty() {
            let (g2, v): (f64, f64) = supported.iter().fold((0.0, 0.0), |(g2, v), &t| {
                (
                    g2 + f64::from(evidence.step_gaps[t]).powi(2),
                    v + f64::from(evidence.step_expected[t]),
                )
            });
            if g2 <= f64::from(c.noise_gate) * v {
                evidence.step_weights.iter_mut().for_each(|w| *w = 0.0);
                outliers.clear();
            }
        }
        // (3) nothing to judge, or nothing wrong.
        if supported.is_empty() {
            evidence.consensus = consensus;
            return Ok(Decision::Keep {
                reason: KeepReason::Unsupported,
                evidence,
            });
        }
        let mut taus: Vec<f32> = supported
            .iter()
            .map(|&t| evidence.step_thresholds[t])
            .collect();
        let tau_med = median(&mut taus);
        for nb in &mut evidence.neighbours {
            nb.conflicting = nb.action_gap > tau_med;
        }
        evidence.conflict_fraction = outliers.len() as f32 / l as f32;
        if outliers.is_empty() {
            evidence.consensus = consensus;
            return Ok(Decision::Keep {
                reason: KeepReason::Consistent,
                evidence,
            });
        }
        if noise_aware {
            let replacement = outliers
                .iter()
                .flat_map(|&t| shrunk[t * a_dim..(t + 1) * a_dim].iter().copied())
                .collect();
            evidence.consensus = consensus;
            return Ok(Decision::Correct {
                evidence,
                steps: outliers,
                replacement,
            });
        }
        // (4) a well-supported block that mostly disagrees.
        let mean_support = supported
            .iter()
            .map(|&t| f64::from(evidence.step_support[t]))
            .sum::<f64>()
            / supported.len() as f64;
        if outliers.len() as f64 > f64::from(c.chunk_frac) * l as f64
            && mean_support >= c.chunk_support as f64
        {
            let mut mean_res = vec![0f64; a_dim];
            for &t in &supported {
                for (d, m) in mean_res.iter_mut().enumerate() {
                    *m += f64::from(candidate.action(t)[d]) - f64::from(consensus[t * a_dim + d]);
                }
            }
            let norm = mean_res
                .iter()
                .map(|m| (m / supported.len() as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            evidence.consensus = consensus;
            if norm > f64::from(tau_med) {
                return Ok(Decision::Discard {
                    reason: DiscardReason::Disagrees,
                    evidence,
                });
            }
            let proposal = evidence.consensus.clone();
            return Ok(Decision::Requery {
                evidence,
                outliers,
                proposal,
            });
        }
        // (5) correct exactly the outliers.
        let replacement = outliers
            .iter()
            .flat_map(|&t| consensus[t * a_dim..(t + 1) * a_dim].iter().copied())
            .collect();
        evidence.consensus = consensus;
        Ok(Decision::Correct {
            evidence,
            steps: outliers,
            replacement,
        })
    }
}

#[cfg(test)]
#[path = "consensus_reference.rs"]
mod reference;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decision::DecisionKind;
    use crate::memory::CosineMemory;
    use crate::segment::{Admission, Origin};
    use proptest::prelude::*;

    /// Values on a coarse grid (many exact ties in distances, labels and medians) or continuous.
    fn value(coarse: bool) -> BoxedStrategy<f32> {
        if coarse {
            (-3i32..=3).prop_map(|v| v as f32 * 0.5).boxed()
        } else {
            (-2.0f32..2.0).boxed()
        }
    }

    /// A segment of `len` steps with 2-D states, `a`-D actions and `c`-D contexts.
    fn segment(len: usize, a: usize, c: usize, coarse: bool) -> BoxedStrategy<Segment> {
        (
            prop::collection::vec(value(coarse), len * a),
            prop::collection::vec(value(coarse), len * c),
            prop::collection::vec(-1.0f32..0.0, len),
            0usize..6,
        )
            .prop_map(move |(actions, contexts, rewards, adm)| {
                let admission = [
                    Admission::Unfiltered,
                    Admission::Kept,
                    Admission::Corrected,
                    Admission::Substituted,
                    Admission::Relabelled,
                    Admission::Kept,
                ][adm];
                Segment::new(
                    vec![0.25; len * 2],
                    2,
                    actions,
                    a,
                    rewards,
                    Origin::default(),
                )
                .and_then(|s| s.with_contexts(contexts, c))
                .expect("valid by construction")
                .with_admission(admission)
            })
            .boxed()
    }

    /// An embedding of dimension 3, from a few directions (similarity ties) or continuous.
    fn embedding(coarse: bool) -> BoxedStrategy<Vec<f32>> {
        if coarse {
            prop::sample::select(vec![
                vec![1.0, 0.0, 0.0],
                vec![1.0, 1.0, 0.0],
                vec![0.0, 1.0, 1.0],
                vec![2.0, 0.0, 0.0],
            ])
            .boxed()
        } else {
            prop::collection::vec(0.1f32..1.0, 3).boxed()
        }
    }

    fn config() -> impl Strategy<Value = ConsensusConfig> {
        (
            (1usize..12, prop::sample::select(vec![-1.0f32, 0.0, 0.5])),
            (
                1usize..24,
                0usize..24,
                prop::sample::select(vec![0.3f32, 0.75, 1.5, 100.0]),
            ),
            (0.5f32..4.0, prop::sample::select(vec![0.0f32, 0.05, 0.3])),
            prop::option::of(0.05f32..1.0),
            (0.1f32..=1.0, 1usize..6, 0usize..4),
            prop::option::of(prop::sample::select(vec![0.0f32, 0.01, 0.5])),
            // Dimension 0 exists in every generated case (1-6 action dimensions).
            prop::sample::select(vec![false, false, false, true]),
        )
            .prop_map(
                |(
                    (k_segments, tau_sim),
                    (k_steps, ms, radius),
                    (z, tau_floor),
                    tau_a,
                    (chunk_frac, chunk_support, min_agree),
                    ridge,
                    exempt,
                )| {
                    ConsensusConfig {
                        k_segments,
                        tau_sim,
                        k_steps,
                        radius,
                        min_support: 1 + ms % k_steps,
                        z,
                        tau_floor,
                        tau_a,
                        chunk_frac,
                        chunk_support,
                        min_agree,
                        ridge,
                        exempt_dims: if exempt {
                            ActionDims(1)
                        } else {
                            ActionDims::none()
                        },
                        ..ConsensusConfig::default()
                    }
                },
            )
    }

    /// `seg` with only the action dimensions outside `exempt`.
    fn projected(seg: &Segment, exempt: ActionDims) -> Segment {
        let a = seg.action_dim();
        let actions = seg
            .actions()
            .chunks_exact(a)
            .flat_map(|row| {
                row.iter()
                    .enumerate()
                    .filter(|&(d, _)| !exempt.contains(d))
                    .map(|(_, &v)| v)
            })
            .collect();
        Segment::new(
            seg.states().to_vec(),
            seg.state_dim(),
            actions,
            exempt.tested(a),
            seg.rewards().to_vec(),
            seg.origin(),
        )
        .and_then(|s| s.with_contexts(seg.contexts().to_vec(), seg.context_dim()))
        .expect("a projection of a valid segment")
        .with_admission(seg.admission())
    }

    /// Rows of `full` (rows of `a` values) outside `exempt`, and whether its exempt values equal
    /// those of `label` (rows of the candidate's actions, one per row of `full`).
    fn split_rows(full: &[f32], a: usize, exempt: ActionDims, label: &[f32]) -> (Vec<f32>, bool) {
        let mut tested = Vec::new();
        let mut kept = true;
        for (row, lab) in full.chunks_exact(a).zip(label.chunks_exact(a)) {
            for d in 0..a {
                if exempt.contains(d) {
                    kept &= row[d].to_bits() == lab[d].to_bits();
                } else {
                    tested.push(row[d]);
                }
            }
        }
        (tested, kept)
    }

    /// Stored (segment, embedding) entries, a candidate and its embedding.
    type Case = (Vec<(Segment, Vec<f32>)>, Segment, Vec<f32>);

    /// A memory of 0–40 segments (1–6 steps, `a`-D actions, `c`-D contexts) and a candidate.
    fn case() -> impl Strategy<Value = Case> {
        (1usize..7, 1usize..4, any::<bool>()).prop_flat_map(|(a, c, coarse)| {
            (
                prop::collection::vec(
                    (1usize..7)
                        .prop_flat_map(move |len| (segment(len, a, c, coarse), embedding(coarse))),
                    0..40,
                ),
                (1usize..9).prop_flat_map(move |len| segment(len, a, c, coarse)),
                embedding(coarse),
            )
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]

        /// The optimised rule decides exactly as the straightforward one: same outcome, evidence and
        /// corrected actions, bit for bit.
        #[test]
        fn decisions_equal_the_reference_implementation(
            (entries, cand, z) in case(),
            cfg in config(),
        ) {
            let mut memory = CosineMemory::new(3).unwrap();
            for (s, e) in &entries {
                memory.insert(s.clone(), e).unwrap();
            }
            let rule = ConsensusRule::new(cfg).unwrap();
            let got = rule.decide(&cand, &z, &memory);
            let want = reference::decide(&rule, &cand, &z, &memory);
            prop_assert_eq!(format!("{got:?}"), format!("{want:?}"));
            prop_assert_eq!(got, want);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1500))]

        /// Exempting action dimensions decides exactly as the same rule on actions without those
        /// dimensions, bit for bit (outcome, steps, support, gaps, thresholds, expected residuals,
        /// weights, neighbours' gaps), and every exempt value of the consensus, the corrections
        /// and the proposal is the candidate's own: in both modes, with either consensus kind.
        #[test]
        fn exempt_dimensions_decide_as_if_the_actions_lacked_them(
            ((entries, cand, z), mask) in (2usize..7, 1usize..4, any::<bool>())
                .prop_flat_map(|(a, c, coarse)| {
                    (
                        (
                            prop::collection::vec(
                                (1usize..7).prop_flat_map(move |len| {
                                    (segment(len, a, c, coarse), embedding(coarse))
                                }),
                                0..40,
                            ),
                            (1usize..9).prop_flat_map(move |len| segment(len, a, c, coarse)),
                            embedding(coarse),
                        ),
                        // A proper, non-empty subset of the a dimensions.
                        1u64..(1 << a) - 1,
                    )
                }),
            cfg in config(),
            noise in prop::option::of((0.5f32..3.0, 0.0f32..0.2, prop::sample::select(vec![0.0f32, 2.0]))),
        ) {
            let exempt = ActionDims(mask);
            let mut cfg = ConsensusConfig { exempt_dims: ActionDims::none(), ..cfg };
            if let Some((kappa, demo_var, gate)) = noise {
                cfg.noise_kappa = kappa;
                cfg.noise_demo_var = demo_var;
                cfg.noise_gate = gate;
            }
            let (mut full, mut proj) = (CosineMemory::new(3).unwrap(), CosineMemory::new(3).unwrap());
            for (s, e) in &entries {
                full.insert(s.clone(), e).unwrap();
                proj.insert(projected(s, exempt), e).unwrap();
            }
            let a = cand.action_dim();
            let with = ConsensusRule::new(ConsensusConfig { exempt_dims: exempt, ..cfg })
                .unwrap()
                .decide(&cand, &z, &full)
                .unwrap();
            let without = ConsensusRule::new(cfg)
                .unwrap()
                .decide(&projected(&cand, exempt), &z, &proj)
                .unwrap();
            prop_assert_eq!(with.kind(), without.kind());
            let (ew, eo) = (with.evidence(), without.evidence());
            prop_assert_eq!(&ew.step_support, &eo.step_support);
            prop_assert_eq!(&ew.step_gaps, &eo.step_gaps);
            prop_assert_eq!(&ew.step_thresholds, &eo.step_thresholds);
            prop_assert_eq!(&ew.step_expected, &eo.step_expected);
            prop_assert_eq!(&ew.step_weights, &eo.step_weights);
            prop_assert_eq!(&ew.neighbours, &eo.neighbours);
            prop_assert_eq!(ew.conflict_fraction.to_bits(), eo.conflict_fraction.to_bits());
            let (cons, kept) = split_rows(&ew.consensus, a, exempt, cand.actions());
            prop_assert!(kept, "an exempt dimension's consensus is the label");
            prop_assert_eq!(&cons, &eo.consensus);
            match (&with, &without) {
                (
                    Decision::Correct { steps, replacement, .. },
                    Decision::Correct { steps: s2, replacement: r2, .. },
                ) => {
                    prop_assert_eq!(steps, s2);
                    let label: Vec<f32> =
                        steps.iter().flat_map(|&t| cand.action(t).iter().copied()).collect();
                    let (rep, kept) = split_rows(replacement, a, exempt, &label);
                    prop_assert!(kept, "a correction keeps the exempt values");
                    prop_assert_eq!(&rep, r2);
                }
                (
                    Decision::Requery { outliers, proposal, .. },
                    Decision::Requery { outliers: o2, proposal: p2, .. },
                ) => {
                    prop_assert_eq!(outliers, o2);
                    let (prop_rows, kept) = split_rows(proposal, a, exempt, cand.actions());
                    prop_assert!(kept, "a proposal keeps the exempt values");
                    prop_assert_eq!(&prop_rows, p2);
                }
                _ => {}
            }
        }
    }

    /// An exempt dimension the candidate lacks is an error, not a panic.
    #[test]
    fn an_exempt_dimension_beyond_the_action_is_an_error() {
        let seg = |a: usize| {
            Segment::new(
                vec![0.0; 4],
                2,
                vec![0.5; 2 * a],
                a,
                vec![0.0; 2],
                Origin::default(),
            )
            .and_then(|s| s.with_contexts(vec![0.0; 2], 1))
            .unwrap()
        };
        let rule = ConsensusRule::new(ConsensusConfig {
            exempt_dims: ActionDims::from_indices([2]).unwrap(),
            ..ConsensusConfig::default()
        })
        .unwrap();
        // Against an empty memory too: the set is checked before anything is retrieved.
        let empty = CosineMemory::new(3).unwrap();
        let mut memory = CosineMemory::new(3).unwrap();
        for _ in 0..6 {
            memory.insert(seg(2), &[1.0, 0.0, 0.0]).unwrap();
        }
        for m in [&empty, &memory] {
            let err = rule.decide(&seg(2), &[1.0, 0.0, 0.0], m).unwrap_err();
            assert!(
                matches!(
                    err,
                    Error::InvalidConfig {
                        field: "exempt_dims",
                        ..
                    }
                ),
                "{err:?}"
            );
        }
        let ok = ConsensusRule::new(ConsensusConfig {
            exempt_dims: ActionDims::from_indices([1]).unwrap(),
            ..ConsensusConfig::default()
        })
        .unwrap();
        assert!(ok.decide(&seg(2), &[1.0, 0.0, 0.0], &memory).is_ok());
    }

    /// The generated cases reach every outcome, both consensus kinds and fits that fail, so the
    /// comparison above covers every path.
    #[test]
    fn the_generated_cases_reach_every_path() {
        use proptest::strategy::ValueTree;
        let mut runner = proptest::test_runner::TestRunner::deterministic();
        let mut kinds = std::collections::BTreeMap::new();
        let mut paths = std::collections::BTreeMap::new();
        for _ in 0..3000 {
            let ((entries, cand, z), cfg) =
                (case(), config()).new_tree(&mut runner).unwrap().current();
            let mut memory = CosineMemory::new(3).unwrap();
            for (s, e) in &entries {
                memory.insert(s.clone(), e).unwrap();
            }
            let d = ConsensusRule::new(cfg)
                .unwrap()
                .decide(&cand, &z, &memory)
                .unwrap();
            let support = d.evidence().step_support.iter().copied().max().unwrap_or(0);
            *kinds
                .entry((d.kind(), cfg.ridge.is_some(), support >= 4))
                .or_insert(0) += 1;
            // Median paths: the network (≤ 16 labels, one or two passes of 4 dimensions) and the
            // sort beyond.
            let wide = cand.action_dim() > LANES;
            *paths.entry((support > 16, wide)).or_insert(0) += usize::from(cfg.ridge.is_none());
        }
        for kind in [
            DecisionKind::Keep,
            DecisionKind::Correct,
            DecisionKind::Requery,
            DecisionKind::Discard,
        ] {
            for ridge in [false, true] {
                assert!(
                    kinds.get(&(kind, ridge, true)).copied().unwrap_or(0) > 5,
                    "{kinds:?}"
                );
            }
        }
        for path in [(false, false), (false, true), (true, false), (true, true)] {
            assert!(paths.get(&path).copied().unwrap_or(0) > 10, "{paths:?}");
        }
    }

    /// Even support counts and exact ties at the selection boundary, deterministically.
    #[test]
    fn ties_and_even_counts_equal_the_reference_implementation() {
        let seg = |acts: &[f32], ctx: &[f32]| {
            Segment::new(
                vec![0.0; acts.len()],
                1,
                acts.to_vec(),
                1,
                vec![0.0; acts.len()],
                Origin::default(),
            )
            .and_then(|s| s.with_contexts(ctx.to_vec(), 1))
            .unwrap()
        };
        let mut memory = CosineMemory::new(2).unwrap();
        for i in 0..12 {
            let a = [0.1 * (i % 4) as f32, 0.5, -0.5, 0.25];
            let x = [0.0, 1.0, -1.0, 1.0];
            memory.insert(seg(&a, &x), &[1.0, (i % 3) as f32]).unwrap();
        }
        let cand = seg(&[0.9, 0.5, 0.0, -0.7], &[0.0, 1.0, -1.0, 0.5]);
        for k_steps in 1..=14 {
            for min_support in 1..=k_steps {
                for ridge in [None, Some(0.0), Some(0.1)] {
                    let cfg = ConsensusConfig {
                        k_steps,
                        min_support,
                        ridge,
                        chunk_support: 1,
                        ..ConsensusConfig::default()
                    };
                    let rule = ConsensusRule::new(cfg).unwrap();
                    let got = rule.decide(&cand, &[1.0, 0.5], &memory).unwrap();
                    let want = reference::decide(&rule, &cand, &[1.0, 0.5], &memory).unwrap();
                    assert_eq!(format!("{got:?}"), format!("{want:?}"), "{cfg:?}");
                }
            }
        }
    }

    #[test]
    fn nearest_candidates_hold_the_n_nearest_in_radius_steps() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let mut out = Vec::new();
        for len in [2usize, 15, 16, 17, 31, 32, 33, 100, 256, 257, 1000] {
            for n in [1usize, 2, 3, 8, 16, 17, 32] {
                for (spread, r2) in [(4u64, 2.0), (1 << 20, 1e5), (1 << 20, f64::INFINITY)] {
                    let dist: Vec<f64> = (0..len)
                        .map(|_| {
                            x ^= x << 13;
                            x ^= x >> 7;
                            x ^= x << 17;
                            (x % spread) as f64
                        })
                        .collect();
                    let inside: Vec<usize> = (0..len).filter(|&g| dist[g] <= r2).collect();
                    if n >= inside.len() {
                        continue;
                    }
                    let mut sorted: Vec<f64> = inside.iter().map(|&g| dist[g]).collect();
                    sorted.sort_by(f64::total_cmp);
                    nearest_candidates(&dist, r2, n, &mut out);
                    assert!(out.windows(2).all(|w| w[0] < w[1]), "ascending");
                    assert!(out.iter().all(|&g| dist[g] <= r2), "in radius");
                    // Every step at or below the n-th smallest in-radius distance is a candidate.
                    for &g in &inside {
                        if dist[g] <= sorted[n - 1] {
                            assert!(out.contains(&g), "len {len} n {n}: step {g} missing");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_network_sorts_every_lane() {
        let network = sorting_network(NETWORK_ROWS);
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..2000 {
            let mut rows = [[0i32; LANES]; NETWORK_ROWS];
            for row in rows.iter_mut() {
                for v in row.iter_mut() {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    *v = (x % 7) as i32 - 3
                        + if x.is_multiple_of(97) {
                            i32::MAX - 3
                        } else {
                            0
                        };
                }
            }
            let mut want = rows;
            kernel::sort_lanes(&mut rows, &network);
            for l in 0..LANES {
                let mut col: Vec<i32> = want.iter().map(|r| r[l]).collect();
                col.sort_unstable();
                for (r, &v) in col.iter().enumerate() {
                    want[r][l] = v;
                }
            }
            assert_eq!(rows, want);
        }
    }

    #[test]
    fn median_of_keys_equals_the_sorting_median() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        for n in 1..80usize {
            for coarse in [true, false] {
                let v: Vec<f32> = (0..n)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        if coarse {
                            (x % 5) as f32 - 2.0
                        } else {
                            (x >> 40) as f32 / 1e6 - 8.0
                        }
                    })
                    .chain([-0.0f32, 0.0].into_iter().take(n % 3))
                    .collect();
                let mut keys: Vec<i32> = v.iter().map(|&f| order_key(f)).collect();
                let mut sorted = v.clone();
                assert_eq!(
                    median_of_keys(&mut keys).to_bits(),
                    median(&mut sorted).to_bits(),
                    "{v:?}"
                );
            }
        }
    }
}
