//! Order statistics of the per-step consensus: medians, the sorting network and the candidate
//! pre-selection of the nearest steps.

use crate::kernel::from_order_key;

/// Median of `v` (sorted in place; mean of the two middle values for an even count).
pub(super) fn median(v: &mut [f32]) -> f32 {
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
pub(super) fn median_of_keys(keys: &mut [i32]) -> f32 {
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
pub(super) fn nearest_candidates(dist: &[f64], r2: f64, n: usize, out: &mut Vec<usize>) {
    let size = dist.len() / n.max(1);
    let bound = if size >= 2 {
        // Distances are never NaN (sums of squares of finite values), so a minimum or maximum
        // is the same value whatever the order of the comparisons: each chunk's in-radius
        // minimum is taken over four interleaved lanes, which vectorises.
        let mut bound = 0f64;
        for ch in dist.chunks(size) {
            let mut m = [f64::INFINITY; 4];
            let quads = ch.chunks_exact(4);
            for (i, &d) in quads.remainder().iter().enumerate() {
                m[i] = if d <= r2 && d < m[i] { d } else { m[i] };
            }
            for q in quads {
                for l in 0..4 {
                    m[l] = if q[l] <= r2 && q[l] < m[l] {
                        q[l]
                    } else {
                        m[l]
                    };
                }
            }
            let m = m
                .iter()
                .fold(f64::INFINITY, |a, &b| if b < a { b } else { a });
            bound = if m > bound { m } else { bound };
        }
        if r2 < bound {
            r2
        } else {
            bound
        }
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
pub(super) const NETWORK_ROWS: usize = crate::kernel::SORT_ROWS;

/// Action dimensions sorted together by one pass of the network.
pub(super) const LANES: usize = crate::kernel::SORT_LANES;

/// Comparators (i < j) of Batcher's odd–even merge sort of `n` rows (a power of two): the
/// construction of [`kernel::NETWORK`](crate::kernel::NETWORK), checked against it.
#[cfg(test)]
pub(super) fn sorting_network(n: usize) -> Vec<(usize, usize)> {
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
