//! The consensus rule: each step of a candidate is compared with a robust consensus of the memory
//! steps nearest to it in context, never with one neighbour.

mod block;
mod config;
mod dims;
mod flat;
mod noise;
mod ridge;
mod stats;

pub use config::*;
pub use dims::ActionDims;
pub use flat::FlatConsensus;
pub use noise::{estimate_label_noise, LabelNoise, ResidualTally};

use crate::decision::{Decision, Neighbour};
use crate::error::{Error, Result};
use crate::kernel::{self, from_order_key, order_key, sq_dists};
use crate::memory::SegmentMemory;
use crate::rule::{retrieve, AdmissionRule};
use crate::segment::{mean_rows_into, Segment};
use kernel::sort_rows;
use ridge::Fit;
#[cfg(test)]
use stats::sorting_network;
use stats::{median_of_keys, nearest_candidates, LANES, NETWORK_ROWS};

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
/// 3. no supported step → **Keep** ([`KeepReason::Unsupported`](crate::KeepReason::Unsupported)); no outlier → **Keep**
///    (consistent).
/// 4. outliers > `chunk_frac` · L and mean support ≥ `chunk_support` (a well-supported block that
///    mostly disagrees): if the mean residual ‖mean_t (a_t − c_t)‖₂ over the supported steps exceeds
///    the median τ_a,t, the disagreement is systematic → **Discard**
///    ([`DiscardReason::Disagrees`](crate::DiscardReason::Disagrees)); otherwise it is jitter → **Requery** with the consensus chunk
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
#[cfg_attr(
    feature = "serde",
    serde(try_from = "ConsensusConfig", into = "ConsensusConfig")
)]
pub struct ConsensusRule {
    config: ConsensusConfig,
    /// The same thresholds in the flat layout `decide` reads.
    flat: FlatConsensus,
}

impl TryFrom<ConsensusConfig> for ConsensusRule {
    type Error = Error;
    fn try_from(config: ConsensusConfig) -> Result<Self> {
        ConsensusRule::new(config)
    }
}

impl From<ConsensusRule> for ConsensusConfig {
    fn from(rule: ConsensusRule) -> Self {
        rule.config
    }
}

impl Default for ConsensusRule {
    /// The rule with [`ConsensusConfig::default`], the measured-safe noise-aware mode.
    fn default() -> Self {
        let config = ConsensusConfig::default();
        ConsensusRule {
            config,
            flat: FlatConsensus::from(&config),
        }
    }
}

impl ConsensusRule {
    /// A rule with a validated config.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`ConsensusConfig::validate`].
    pub fn new(config: ConsensusConfig) -> Result<Self> {
        let flat = FlatConsensus::from(&config);
        flat.validate()?;
        Ok(ConsensusRule { config, flat })
    }

    /// A rule from the flat layout (v0.1 field names), validated.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] as [`FlatConsensus::validate`].
    pub fn from_flat(flat: FlatConsensus) -> Result<Self> {
        flat.validate()?;
        Ok(ConsensusRule {
            config: ConsensusConfig::from(&flat),
            flat: FlatConsensus::from(&ConsensusConfig::from(&flat)),
        })
    }

    /// The rule's thresholds in the flat layout.
    pub fn flat(&self) -> &FlatConsensus {
        &self.flat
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
        *self = ConsensusRule::new(config)?;
        Ok(())
    }
}

impl AdmissionRule for ConsensusRule {
    fn describe(&self) -> Option<String> {
        Some(crate::RuleConfig::Consensus(self.config).describe())
    }

    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        // The thread's scratch buffers, or fresh ones if they are in use or already gone.
        SCRATCH
            .try_with(|cell| match cell.try_borrow_mut() {
                Ok(mut scratch) => self.decide_in(candidate, embedding, memory, &mut scratch),
                Err(_) => self.decide_in(candidate, embedding, memory, &mut Scratch::default()),
            })
            .unwrap_or_else(|_| {
                self.decide_in(candidate, embedding, memory, &mut Scratch::default())
            })
    }
}

/// Working buffers of [`ConsensusRule::decide`], kept per thread so that a decision does not
/// allocate them again. Only their capacity carries over: every buffer is cleared, or every entry
/// that is read overwritten, before a decision uses it.
#[derive(Default)]
struct Scratch {
    ctx: Vec<f32>,
    acts: Vec<f32>,
    owner: Vec<(usize, usize)>,
    first: Vec<usize>,
    acc: Vec<f64>,
    mean: Vec<f32>,
    by_id: Vec<usize>,
    rank: Vec<usize>,
    dist: Vec<f64>,
    bits: Vec<u64>,
    ties: Vec<(usize, usize)>,
    cands: Vec<usize>,
    near: Vec<(f64, u64, usize, usize)>,
    sel: Vec<usize>,
    column: Vec<i32>,
    dev: Vec<i32>,
    xs: Vec<f64>,
    ys: Vec<f64>,
    supported: Vec<usize>,
    shrunk: Vec<f32>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// The pool's actions (rows of the action dimension), segment by segment, into the empty `acts`;
/// nothing if they are there already.
fn gather_actions(acts: &mut Vec<f32>, pool: &[(u64, &Segment)]) {
    if acts.is_empty() {
        for &(_, seg) in pool {
            acts.extend_from_slice(seg.actions());
        }
    }
}

/// Sets `v`'s length to `len` without clearing it: for a buffer whose every entry is written
/// before it is read.
fn set_len<T: Copy + Default>(v: &mut Vec<T>, len: usize) {
    v.truncate(len);
    v.resize(len, T::default());
}

impl ConsensusRule {
    /// [`AdmissionRule::decide`] with working buffers `s`.
    fn decide_in(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
        s: &mut Scratch,
    ) -> Result<Decision> {
        let Scratch {
            ctx,
            acts,
            owner,
            first,
            acc,
            mean,
            by_id,
            rank,
            dist,
            bits,
            ties,
            cands,
            near,
            sel,
            column,
            dev,
            xs,
            ys,
            supported,
            shrunk,
        } = s;
        let c = &self.flat;
        // Every constructor (and deserialisation, through `new`) validated `flat`.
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
        // loading their contexts for all of them before reading any (a hint only). Headers first
        // (finding a header reads nothing of it), so that they arrive together, while the
        // candidate's own means are computed.
        for &(id, _) in retrieved.iter().take_while(|(_, s)| *s >= c.tau_sim) {
            if let Some(seg) = memory.get(id) {
                kernel::prefetch(std::slice::from_ref(seg));
            }
        }
        let cand_mean_a = candidate.mean_action();
        let cand_mean_r = candidate.mean_reward();
        for &(id, _) in retrieved.iter().take_while(|(_, s)| *s >= c.tau_sim) {
            if let Some(seg) = memory.get(id) {
                kernel::prefetch(seg.contexts());
            }
        }
        let mut pool: Vec<(u64, &Segment)> = Vec::with_capacity(retrieved.len());
        evidence.neighbours.reserve(retrieved.len());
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
        // What the headers alone give first, while the steps' data are still arriving: each
        // segment's first step, each step's owner, and each step's rank in (segment id, step)
        // order, the tie-break of equal distances.
        first.clear();
        owner.clear();
        for (p, &(_, seg)) in pool.iter().enumerate() {
            first.push(owner.len());
            owner.extend((0..seg.len()).map(|j| (p, j)));
        }
        by_id.clear();
        by_id.extend(0..pool.len());
        // The same order as a stable sort by id.
        by_id.sort_unstable_by_key(|&p| (pool[p].0, p));
        // Every entry is written.
        set_len(rank, total);
        for (r, g) in by_id
            .iter()
            .flat_map(|&p| first[p]..first[p] + pool[p].1.len())
            .enumerate()
        {
            rank[g] = r;
        }
        // Every entry is written below.
        set_len(ctx, total * c_dim);
        acts.clear();
        for (&g0, &(_, seg)) in first.iter().zip(pool.iter()) {
            // Segment by segment: its contexts (rows of `c_dim`) transposed into the columns.
            let (contexts, len) = (seg.contexts(), seg.len());
            for d in 0..c_dim {
                let column = &mut ctx[d * total + g0..d * total + g0 + len];
                for (v, row) in column.iter_mut().zip(contexts.chunks_exact(c_dim)) {
                    *v = row[d];
                }
            }
        }
        // The actions are first read once the first step's nearest steps are chosen, the rewards
        // after the per-step consensus: their misses overlap the arithmetic before.
        for &(_, seg) in &pool {
            kernel::prefetch(seg.actions());
            kernel::prefetch(seg.rewards());
        }
        let r2 = f64::from(c.radius).powi(2);
        // Squared distances of one candidate step to every pool step (`sq_dists` overwrites it).
        // Every entry is written by `sq_dists`.
        set_len(dist, total);
        // Bit patterns of the candidate steps' distances (`nearest_candidates`): distances are
        // ≥ +0, so their bit patterns order like their values.
        let mut fit = Fit::default();
        let mut consensus = Vec::with_capacity(l * a_dim);
        let mut outliers = Vec::new();
        supported.clear();
        let noise_aware = c.noise_kappa > 0.0;
        // Noise-aware mode: the candidate's actions with the altered steps shrunk.
        shrunk.clear();
        if noise_aware {
            shrunk.extend_from_slice(candidate.actions());
        }
        evidence.step_support.reserve(l);
        evidence.step_gaps.reserve(l);
        evidence.step_thresholds.reserve(l);
        if noise_aware {
            evidence.step_expected.reserve(l);
            evidence.step_weights.reserve(l);
        }
        for t in 0..l {
            let x_t = candidate.context(t);
            // Squared distances summed in f64 dimension by dimension, as one step at a time would.
            sq_dists(x_t, ctx, dist);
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
                nearest_candidates(dist, r2, n, cands);
                bits.clear();
                bits.extend(cands.iter().map(|&g| dist[g].to_bits()));
                let nth = *bits.select_nth_unstable(n - 1).1;
                // Branch-free: every candidate is written to both lists, and kept by the count.
                set_len(sel, cands.len());
                set_len(ties, cands.len());
                let (mut below, mut at) = (0, 0);
                for &g in cands.iter() {
                    let b = dist[g].to_bits();
                    sel[below] = g;
                    ties[at] = (rank[g], g);
                    below += usize::from(b < nth);
                    at += usize::from(b == nth);
                }
                sel.truncate(below);
                ties.truncate(at);
                let need = n - sel.len();
                if ties.len() > need {
                    ties.select_nth_unstable(need.max(1) - 1);
                }
                sel.extend(ties.iter().take(need).map(|&(_, g)| g));
            }
            gather_actions(acts, &pool);
            let start = consensus.len();
            let mut fitted = None;
            if let Some(lambda) = c.ridge {
                xs.clear();
                ys.clear();
                for &g in sel.iter() {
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
                fitted = fit.solve(xs, ys, n, c_dim, a_dim, f64::from(lambda) * n as f64);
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
                        for (row, &g) in rows.iter_mut().zip(sel.iter()) {
                            for (key, &v) in row
                                .iter_mut()
                                .zip(&acts[g * a_dim + d0..g * a_dim + d0 + lanes])
                            {
                                *key = order_key(v);
                            }
                        }
                        sort_rows(&mut rows);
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
                        sort_rows(&mut devs);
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
                        let med = median_of_keys(column);
                        dev.clear();
                        dev.extend(
                            column
                                .iter()
                                .map(|&k| order_key((from_order_key(k) - med).abs())),
                        );
                        let sigma = 1.4826 * f64::from(median_of_keys(dev));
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
        gather_actions(acts, &pool);
        for (p, (nb, &(_, seg))) in evidence.neighbours.iter_mut().zip(&pool).enumerate() {
            let rows = &acts[first[p] * a_dim..(first[p] + seg.len()) * a_dim];
            mean_rows_into(rows, a_dim, acc, mean);
            nb.action_gap = exempt.l2(&cand_mean_a, mean);
            nb.reward_gap = (cand_mean_r - seg.mean_reward()).abs();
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
        // (3)-(5): the block's decision.
        let shrunk = noise_aware.then_some(shrunk.as_slice());
        Ok(block::judge(
            candidate, evidence, consensus, supported, outliers, shrunk, c,
        ))
    }
}

#[cfg(test)]
mod reference;

#[cfg(test)]
#[path = "tests.rs"]
mod tests;
