//! The quantised index of [`CosineMemory`](super::CosineMemory): an 8-bit copy of every stored
//! embedding in the blocked layout of the pre-scan kernel (16 rows × groups of 4 dimensions), with
//! per-row scales and quantisation-error bounds, and the top-k scan that uses it: score every row
//! approximately, then re-score exactly every row the error bound cannot rule out. The results equal
//! the exact scan's.

use super::select;
use crate::kernel::{self, from_order_key, order_key};

/// The exact rows the index re-scores against: unit embeddings (slots × dim) and slot ids.
pub(crate) struct Rows<'a> {
    pub(crate) dim: usize,
    pub(crate) embeddings: &'a [f32],
    pub(crate) ids: &'a [u64],
}

/// 8-bit codes, scales and error bounds of the stored embeddings, slot by slot.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct QuantisedIndex {
    /// 8-bit codes of the embeddings in the blocked layout of the quantised pre-scan (slots rounded
    /// up to a whole block × padded dim).
    codes: Vec<u8>,
    /// Per-slot quantisation scale (slots rounded up to a whole block; padding is 0).
    scales: Vec<f32>,
    /// Per-slot bound on the quantisation error's L2 norm.
    errs: Vec<f32>,
    /// Maximum of `errs`.
    err_max: f32,
}

/// Per-thread scratch of the quantised scan (approximate scores, block maxima, candidates).
#[derive(Default)]
struct Scratch {
    approx: Vec<f32>,
    block_max: Vec<f32>,
    cands: Vec<usize>,
    kth: Vec<i32>,
}

/// The `k`-th best (largest) of the approximate scores of `cands` (`1 ≤ k ≤ cands.len()`, else the
/// lowest score, or −∞ for no candidate), using `scratch`.
fn kth_best(approx: &[f32], cands: &[usize], k: usize, scratch: &mut Vec<i32>) -> f32 {
    scratch.clear();
    scratch.extend(cands.iter().map(|&slot| order_key(approx[slot])));
    if scratch.is_empty() {
        return f32::NEG_INFINITY;
    }
    let i = k.clamp(1, scratch.len()) - 1;
    from_order_key(*scratch.select_nth_unstable_by(i, |a, b| b.cmp(a)).1)
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

impl QuantisedIndex {
    /// Stores the code of the unit embedding `unit` (length `dim`) at `slot`: the next slot (append)
    /// or an occupied one (replace, after an eviction).
    pub(crate) fn set(&mut self, slot: usize, unit: &[f32], dim: usize) {
        let mut code = Vec::with_capacity(dim);
        let (scale, err) = kernel::quantise(unit, &mut code);
        let dim4 = kernel::padded(dim);
        if slot < self.errs.len() {
            let evicted_err = self.errs[slot];
            self.errs[slot] = err;
            if evicted_err >= self.err_max {
                self.err_max = self.errs.iter().fold(0f32, |m, &e| m.max(e));
            }
        } else {
            if slot.is_multiple_of(kernel::BLOCK) {
                self.codes
                    .resize(self.codes.len() + kernel::BLOCK * dim4, 128);
                self.scales.resize(self.scales.len() + kernel::BLOCK, 0.0);
            }
            self.errs.push(err);
        }
        kernel::write_code(&mut self.codes, dim4, slot, &code);
        self.scales[slot] = scale;
        self.err_max = self.err_max.max(err);
    }

    /// Top-k of the unit query `q` by an 8-bit pre-scan and exact re-scoring of the candidates.
    pub(crate) fn top_k(&self, q: &[f32], k: usize, memory: &Rows<'_>) -> Vec<(f32, u64)> {
        let (n, dim) = (memory.ids.len(), memory.dim);
        let dim4 = kernel::padded(dim);
        let mut qcode = Vec::with_capacity(dim4);
        let (q_scale, q_err) = kernel::quantise(q, &mut qcode);
        qcode.resize(dim4, 0);
        // |cos − approx| ≤ ‖x̃‖‖e_q‖ + ‖e_x‖‖q̃‖ + ‖e_x‖‖e_q‖ with ‖x̃‖ ≤ 1 + ‖e_x‖, plus slack for
        // floating-point rounding in both the approximate and the exact scores.
        let (ex, eq) = (f64::from(self.err_max), f64::from(q_err));
        let eps = (1.0 + ex) * eq + ex * (1.0 + eq) + ex * eq + 1e-5;
        // The pre-scan works in units of approx / q_scale. If the k-th best approximate score is A,
        // the k-th best exact score is at least A − ε, so any member of the exact top-k has an
        // approximate score of at least A − 2ε: `band` is 2ε in pre-scan units.
        let band = (2.0 * eps / f64::from(q_scale)) as f32;
        SCRATCH.with(|cell| {
            let mut guard = cell.borrow_mut();
            let Scratch {
                approx,
                block_max,
                cands,
                kth,
            } = &mut *guard;
            let rows = self.scales.len();
            approx.clear();
            approx.resize(rows, 0.0);
            block_max.clear();
            block_max.resize(rows / kernel::BLOCK, 0.0);
            kernel::approx_scores(&qcode, &self.codes, dim4, &self.scales, approx, block_max);
            cands.clear();
            // Candidates: every slot whose approximate score reaches `floor`, a lower bound of the
            // final floor (the k-th best approximate score − band). The bound is raised, and the
            // candidates below it dropped, whenever the list reaches `cap`: the k-th best of a subset
            // is at most the k-th best of all, so nothing that can pass the final floor is dropped.
            // A first bound from the blocks: k full blocks each hold a row scoring its maximum, so
            // the k-th best approximate score is at least the k-th largest maximum of any set of
            // full blocks (the last block's maximum may come from padding rows and is left out).
            // The first 16·k blocks give a close bound at a cost that does not grow with n.
            let full = (n / kernel::BLOCK).min(16 * k.max(4));
            let mut floor = if full >= k {
                kth.clear();
                kth.extend(block_max[..full].iter().map(|&m| order_key(m)));
                from_order_key(*kth.select_nth_unstable_by(k - 1, |a, b| b.cmp(a)).1) - band
            } else {
                f32::NEG_INFINITY
            };
            let mut cap = (4 * k).max(64);
            // Rows prefetched during the scan, at most 2·k (about as many as are scored exactly
            // when the first floor is close; a loose one would otherwise prefetch many in vain).
            let mut early = 2 * k;
            for (b, &m) in block_max.iter().enumerate() {
                if m < floor {
                    continue;
                }
                let end = ((b + 1) * kernel::BLOCK).min(n);
                let start = b * kernel::BLOCK;
                for (slot, &a) in approx[start..end]
                    .iter()
                    .enumerate()
                    .map(|(i, a)| (start + i, a))
                {
                    if a >= floor {
                        cands.push(slot);
                        // A candidate at or above the current estimate of the k-th best
                        // approximate score is likely to be scored exactly: start loading its row
                        // while the scan goes on (a hint only).
                        if a >= floor + band && early > 0 {
                            kernel::prefetch(&memory.embeddings[slot * dim..(slot + 1) * dim]);
                            early -= 1;
                        }
                    }
                }
                if cands.len() >= cap {
                    floor = kth_best(approx, cands, k, kth) - band;
                    cands.retain(|&slot| approx[slot] >= floor);
                    // Many near-ties: grow the list instead of pruning it at every block.
                    cap = cap.max(2 * cands.len());
                }
            }
            // The final floor: the k-th best approximate score over all slots (every slot at or
            // above it is a candidate) minus the band.
            let floor = kth_best(approx, cands, k, kth) - band;
            cands.retain(|&slot| approx[slot] >= floor);
            // The survivors' embeddings (and ids) lie anywhere in the memory: start loading all of
            // them before the first exact score waits for one (a hint only).
            for &slot in cands.iter() {
                kernel::prefetch(&memory.embeddings[slot * dim..(slot + 1) * dim]);
                kernel::prefetch(&memory.ids[slot..slot + 1]);
            }
            select(
                cands.iter().map(|&slot| {
                    (
                        kernel::dot(q, &memory.embeddings[slot * dim..(slot + 1) * dim]),
                        memory.ids[slot],
                    )
                }),
                k,
            )
        })
    }
}
