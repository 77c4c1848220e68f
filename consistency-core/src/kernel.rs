//! The similarity scans: dot products of one query against many contiguous rows.
//!
//! The 8-bit pre-scan ([`approx_scores`]) has an AVX-512 VNNI kernel, an AVX2 kernel and a portable
//! loop, picked at run time; its integer sums are exact, so all three give the same scores. (Without
//! the AVX2 kernel, a CPU lacking VNNI ran the portable loop, about 9× slower at 10k segments.)
//!
//! Each portable body is written so the compiler vectorises it; on x86-64 the same body is compiled
//! a second time with AVX2 enabled and picked at run time. Both versions perform the same operations
//! in the same order (no fused multiply-add; integer sums are exact), so the scores are bit-identical
//! whichever runs.

/// Dot product with 8 interleaved accumulators, reduced in a fixed order.
#[inline(always)]
fn dot_body(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut tail = 0f32;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

#[inline(always)]
fn scores_f32_body(query: &[f32], data: &[f32], dim: usize, out: &mut [f32]) {
    for (o, row) in out.iter_mut().zip(data.chunks_exact(dim)) {
        *o = dot_body(query, row);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scores_f32_avx2(query: &[f32], data: &[f32], dim: usize, out: &mut [f32]) {
    scores_f32_body(query, data, dim, out)
}

#[cfg(target_arch = "x86_64")]
fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// `out[r] = query · data[r]` for every row `r` of `data` (rows of `dim ≥ 1` values).
pub(crate) fn scores_f32(query: &[f32], data: &[f32], dim: usize, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above); there is no other precondition.
            unsafe { scores_f32_avx2(query, data, dim, out) };
            return;
        }
    }
    scores_f32_body(query, data, dim, out)
}

/// Dot product of two equal-length vectors (the same arithmetic as [`scores_f32`]).
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    dot_body(a, b)
}

/// Points per block of [`sq_dists_body`]: their sums stay in registers across the dimensions.
const DIST_BLOCK: usize = 16;

#[inline(always)]
fn sq_dists_body(x: &[f32], columns: &[f32], out: &mut [f64]) {
    let n = out.len();
    let full = n / DIST_BLOCK * DIST_BLOCK;
    // Blocks of points: each sum starts at 0 and adds the dimensions in order, as below.
    for j0 in (0..full).step_by(DIST_BLOCK) {
        let mut acc = [0f64; DIST_BLOCK];
        for (&x, col) in x.iter().zip(columns.chunks_exact(n)) {
            let x = f64::from(x);
            let col = &col[j0..j0 + DIST_BLOCK];
            for (acc, &y) in acc.iter_mut().zip(col) {
                let diff = x - f64::from(y);
                *acc += diff * diff;
            }
        }
        out[j0..j0 + DIST_BLOCK].copy_from_slice(&acc);
    }
    let tail = &mut out[full..];
    tail.fill(0.0);
    for (&x, col) in x.iter().zip(columns.chunks_exact(n.max(1))) {
        let x = f64::from(x);
        for (acc, &y) in tail.iter_mut().zip(&col[full..]) {
            let diff = x - f64::from(y);
            *acc += diff * diff;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sq_dists_avx2(x: &[f32], columns: &[f32], out: &mut [f64]) {
    sq_dists_body(x, columns, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn sq_dists_avx512(x: &[f32], columns: &[f32], out: &mut [f64]) {
    sq_dists_body(x, columns, out)
}

/// Squared Euclidean distances of the point `x` (d values) to `out.len()` points stored
/// dimension-major in `columns` (d × `out.len()`): `out[j] = Σ_i (x_i − columns[i][j])²`, each value
/// widened to f64 and summed in dimension order, exactly as one point at a time would be (no fused
/// multiply-add). AVX-512, AVX2 or portable, the same operations on each point.
pub(crate) fn sq_dists(x: &[f32], columns: &[f32], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above); no other precondition.
            unsafe { sq_dists_avx512(x, columns, out) };
            return;
        }
        if has_avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above); there is no other precondition.
            unsafe { sq_dists_avx2(x, columns, out) };
            return;
        }
    }
    sq_dists_body(x, columns, out)
}

/// Rows sorted by [`sort_rows`] (the consensus rule's supporting labels: at most 16).
pub(crate) const SORT_ROWS: usize = 16;

/// Lanes (action dimensions) sorted together by [`sort_rows`].
pub(crate) const SORT_LANES: usize = 4;

/// Applies the comparators `(i, j)` to `$rows` in order, written out so that every row index is
/// a constant and the rows can stay in registers.
macro_rules! compare_exchange {
    ($rows:ident; $(($i:literal, $j:literal)),* $(,)?) => {{
        $(
            let (a, b) = ($rows[$i], $rows[$j]);
            let (mut lo, mut hi) = ([0i32; SORT_LANES], [0i32; SORT_LANES]);
            for l in 0..SORT_LANES {
                lo[l] = a[l].min(b[l]);
                hi[l] = a[l].max(b[l]);
            }
            $rows[$i] = lo;
            $rows[$j] = hi;
        )*
        [$(($i, $j)),*]
    }};
}

/// Sorts the lanes of `rows` with Batcher's odd–even merge sort of [`SORT_ROWS`] rows (the 63
/// comparators the consensus rule's `sorting_network(16)` lists, in its order; a test checks
/// them) and returns the comparators.
#[inline(always)]
fn sort_rows_body(rows: &mut [[i32; SORT_LANES]; SORT_ROWS]) -> [(usize, usize); 63] {
    compare_exchange!(rows;
        (0, 1), (2, 3), (4, 5), (6, 7), (8, 9), (10, 11), (12, 13), (14, 15), (0, 2), (1, 3),
        (4, 6), (5, 7), (8, 10), (9, 11), (12, 14), (13, 15), (1, 2), (5, 6), (9, 10), (13, 14),
        (0, 4), (1, 5), (2, 6), (3, 7), (8, 12), (9, 13), (10, 14), (11, 15), (2, 4), (3, 5),
        (10, 12), (11, 13), (1, 2), (3, 4), (5, 6), (9, 10), (11, 12), (13, 14), (0, 8), (1, 9),
        (2, 10), (3, 11), (4, 12), (5, 13), (6, 14), (7, 15), (4, 8), (5, 9), (6, 10), (7, 11),
        (2, 4), (3, 5), (6, 8), (7, 9), (10, 12), (11, 13), (1, 2), (3, 4), (5, 6), (7, 8), (9,
        10), (11, 12), (13, 14)
    )
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.1")]
fn sort_rows_sse41(rows: &mut [[i32; SORT_LANES]; SORT_ROWS]) {
    sort_rows_body(rows);
}

/// Sorts every lane (column) of `rows` ascending: [`sort_lanes`] with the network fixed at
/// compile time, so the same minima and maxima.
pub(crate) fn sort_rows(rows: &mut [[i32; SORT_LANES]; SORT_ROWS]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("sse4.1") {
            // SAFETY: the CPU supports SSE4.1 (checked just above); there is no other precondition.
            unsafe { sort_rows_sse41(rows) };
            return;
        }
    }
    sort_rows_body(rows);
}

/// The comparators of [`sort_rows`], in order.
#[cfg(test)]
pub(crate) fn sort_rows_network() -> Vec<(usize, usize)> {
    sort_rows_body(&mut [[0; SORT_LANES]; SORT_ROWS]).to_vec()
}

#[cfg(test)]
#[inline(always)]
fn sort_lanes_body<const R: usize>(rows: &mut [[i32; 4]; R], network: &[(usize, usize)]) {
    for &(i, j) in network {
        let (a, b) = (rows[i], rows[j]);
        let (mut lo, mut hi) = ([0i32; 4], [0i32; 4]);
        for l in 0..4 {
            lo[l] = a[l].min(b[l]);
            hi[l] = a[l].max(b[l]);
        }
        rows[i] = lo;
        rows[j] = hi;
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
#[target_feature(enable = "sse4.1")]
fn sort_lanes_sse41<const R: usize>(rows: &mut [[i32; 4]; R], network: &[(usize, usize)]) {
    sort_lanes_body(rows, network)
}

/// Applies the compare-exchange `network` (pairs `i < j` of row indices below `R`) to every one of
/// the four lanes (columns) of `rows`: row `i` gets the lane-wise minimum, row `j` the maximum.
/// With SSE4.1 each compare-exchange is one `pminsd` and one `pmaxsd`; integer minima and maxima
/// are the same whichever instructions compute them.
#[cfg(test)]
pub(crate) fn sort_lanes<const R: usize>(rows: &mut [[i32; 4]; R], network: &[(usize, usize)]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("sse4.1") {
            // SAFETY: the CPU supports SSE4.1 (checked just above); there is no other precondition.
            unsafe { sort_lanes_sse41(rows, network) };
            return;
        }
    }
    sort_lanes_body(rows, network)
}

/// Asks the CPU to start loading every cache line of `data` (x86-64: `prefetcht0`; elsewhere
/// nothing). A hint only: no effect on any value.
#[inline]
pub(crate) fn prefetch<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let bytes = std::mem::size_of_val(data);
        let base = data.as_ptr() as *const i8;
        // From the start of the first cache line: data that does not start on a line boundary
        // reaches into one more line than its size in lines.
        let skew = base as usize % 64;
        let first = base.wrapping_sub(skew);
        for offset in (0..bytes + skew).step_by(64) {
            // SAFETY: a prefetch never faults and reads nothing into the program; the address is
            // in a cache line that holds a byte of `data`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(first.wrapping_add(offset)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}

/// The key of `x` in the total order of [`f32::total_cmp`] (the same transformation): keys compare
/// as integers exactly as the floats compare with `total_cmp`, and equal keys are equal floats.
#[inline]
pub(crate) fn order_key(x: f32) -> i32 {
    let bits = x.to_bits() as i32;
    bits ^ (((bits >> 31) as u32) >> 1) as i32
}

/// The float of an [`order_key`] (the transformation is its own inverse).
#[inline]
pub(crate) fn from_order_key(key: i32) -> f32 {
    f32::from_bits((key ^ (((key >> 31) as u32) >> 1) as i32) as u32)
}

/// Symmetric 8-bit quantisation of a unit vector: `x ≈ scale · code`. Returns the scale and an upper
/// bound on the L2 norm of the quantisation error `‖x − scale · code‖₂`.
pub(crate) fn quantise(x: &[f32], codes: &mut Vec<i8>) -> (f32, f32) {
    let max = x.iter().fold(0f32, |m, v| m.max(v.abs()));
    let scale = if max > 0.0 { max / 127.0 } else { 1.0 };
    let mut err = 0f64;
    for &v in x {
        let c = (v / scale).round().clamp(-127.0, 127.0);
        codes.push(c as i8);
        err += (f64::from(v) - f64::from(scale) * f64::from(c)).powi(2);
    }
    // Round the bound up a little so it stays an upper bound after conversion to f32.
    (scale, (err.sqrt() * (1.0 + 1e-6) + 1e-12) as f32)
}

/// Rows per block of the quantised layout.
pub(crate) const BLOCK: usize = 16;

/// The code dimension: `dim` rounded up to a multiple of 4 (padding codes are 0).
pub(crate) fn padded(dim: usize) -> usize {
    dim.div_ceil(4) * 4
}

/// Writes the 8-bit `code` (length ≤ `dim4`) of `slot` into the blocked layout.
///
/// Layout: blocks of [`BLOCK`] rows; inside a block, groups of 4 dimensions; inside a group, the
/// 4 bytes of each of the 16 rows. Bytes hold `code + 128` (unsigned), so one AVX-512 VNNI
/// instruction multiplies a group of 16 rows by 4 query values.
pub(crate) fn write_code(blocks: &mut [u8], dim4: usize, slot: usize, code: &[i8]) {
    let base = (slot / BLOCK) * BLOCK * dim4;
    let r = slot % BLOCK;
    for d in 0..dim4 {
        let c = code.get(d).copied().unwrap_or(0);
        blocks[base + (d / 4) * 4 * BLOCK + r * 4 + d % 4] = (i16::from(c) + 128) as u8;
    }
}

/// For every row of the blocked layout (`blocks.len() / dim4` rows, a multiple of [`BLOCK`]):
/// `out[row] = scales[row] · Σ_d code[row][d] · query[d]` (the integer sum is exact), and
/// `block_max[b]` = the largest `out` of block `b`.
pub(crate) fn approx_scores(
    query: &[i8],
    blocks: &[u8],
    dim4: usize,
    scales: &[f32],
    out: &mut [f32],
    block_max: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        // The lengths the SIMD kernels' unchecked loads and stores rely on.
        let fits = query.len() == dim4
            && blocks.len() == out.len() * dim4
            && scales.len() == out.len()
            && block_max.len() * BLOCK == out.len();
        if fits
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vnni")
        {
            // SAFETY: the CPU supports AVX-512F and VNNI, and every buffer has the length the
            // kernel relies on (both checked just above).
            unsafe { approx_scores_vnni(query, blocks, dim4, scales, out, block_max) };
            return;
        }
        if fits && has_avx2() {
            // SAFETY: the CPU supports AVX2, and every buffer has the length the kernel relies on
            // (both checked just above).
            unsafe { approx_scores_avx2(query, blocks, dim4, scales, out, block_max) };
            return;
        }
    }
    approx_scores_portable(query, blocks, dim4, scales, out, block_max)
}

/// The AVX2 scan (CPUs without AVX-512 VNNI): per group of 4 dimensions, the stored bytes
/// `code + 128` become the signed codes again (`xor 0x80`), `_mm256_sign_epi8` moves the query's
/// signs onto them and `_mm256_maddubs_epi16` multiplies by `|query|`. Each product is at most
/// 127 · 127 in magnitude, so the pair sums (≤ 32,258) never saturate 16 bits, and
/// `_mm256_madd_epi16` adds the two pairs of a row into 32 bits: the same exact integer dot product
/// as the other scans, hence the same scores.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn approx_scores_avx2(
    query: &[i8],
    blocks: &[u8],
    dim4: usize,
    scales: &[f32],
    out: &mut [f32],
    block_max: &mut [f32],
) {
    use std::arch::x86_64::*;
    let groups = dim4 / 4;
    let flip = _mm256_set1_epi8(-128);
    let ones = _mm256_set1_epi16(1);
    let qb: Vec<(__m256i, __m256i)> = query
        .chunks_exact(4)
        .map(|q| {
            let v = _mm256_set1_epi32(group_word(q));
            (v, _mm256_abs_epi8(v))
        })
        .collect();
    for (b, bmax) in block_max.iter_mut().enumerate() {
        // SAFETY: the caller guarantees blocks.len() == block_max.len() · BLOCK · dim4 and
        // scales.len() == out.len() == block_max.len() · BLOCK, so every load and store below reads or
        // writes inside its buffer (64 bytes = one group of 16 rows; 16 floats = one block).
        unsafe {
            let base = blocks.as_ptr().add(b * BLOCK * dim4);
            let (mut lo, mut hi) = (_mm256_setzero_si256(), _mm256_setzero_si256());
            for (g, &(q, q_abs)) in qb.iter().enumerate().take(groups) {
                let ptr = base.add(g * 4 * BLOCK);
                let c0 = _mm256_xor_si256(_mm256_loadu_si256(ptr as *const __m256i), flip);
                let c1 = _mm256_xor_si256(_mm256_loadu_si256(ptr.add(32) as *const __m256i), flip);
                let p0 = _mm256_maddubs_epi16(q_abs, _mm256_sign_epi8(c0, q));
                let p1 = _mm256_maddubs_epi16(q_abs, _mm256_sign_epi8(c1, q));
                lo = _mm256_add_epi32(lo, _mm256_madd_epi16(p0, ones));
                hi = _mm256_add_epi32(hi, _mm256_madd_epi16(p1, ones));
            }
            let s = scales.as_ptr().add(b * BLOCK);
            let f0 = _mm256_mul_ps(_mm256_cvtepi32_ps(lo), _mm256_loadu_ps(s));
            let f1 = _mm256_mul_ps(_mm256_cvtepi32_ps(hi), _mm256_loadu_ps(s.add(8)));
            _mm256_storeu_ps(out.as_mut_ptr().add(b * BLOCK), f0);
            _mm256_storeu_ps(out.as_mut_ptr().add(b * BLOCK + 8), f1);
            let mut m = [0f32; 8];
            _mm256_storeu_ps(m.as_mut_ptr(), _mm256_max_ps(f0, f1));
            *bmax = m.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
        }
    }
}

/// One group of 4 query codes as the 32-bit word the SIMD scans broadcast (little-endian bytes,
/// as the stored codes are laid out).
#[cfg(target_arch = "x86_64")]
fn group_word(q: &[i8]) -> i32 {
    i32::from_le_bytes([q[0] as u8, q[1] as u8, q[2] as u8, q[3] as u8])
}

fn correction(query: &[i8]) -> i32 {
    128 * query.iter().map(|&q| i32::from(q)).sum::<i32>()
}

fn approx_scores_portable(
    query: &[i8],
    blocks: &[u8],
    dim4: usize,
    scales: &[f32],
    out: &mut [f32],
    block_max: &mut [f32],
) {
    let corr = correction(query);
    let groups = dim4 / 4;
    for (b, (block, (outs, bmax))) in blocks
        .chunks_exact(BLOCK * dim4)
        .zip(out.chunks_exact_mut(BLOCK).zip(block_max.iter_mut()))
        .enumerate()
    {
        let mut acc = [0i32; BLOCK];
        for g in 0..groups {
            let bytes = &block[g * 4 * BLOCK..(g + 1) * 4 * BLOCK];
            let qg = &query[g * 4..g * 4 + 4];
            for (r, a) in acc.iter_mut().enumerate() {
                for j in 0..4 {
                    *a += i32::from(bytes[r * 4 + j]) * i32::from(qg[j]);
                }
            }
        }
        let mut m = f32::NEG_INFINITY;
        for (r, o) in outs.iter_mut().enumerate() {
            *o = (acc[r] - corr) as f32 * scales[b * BLOCK + r];
            m = m.max(*o);
        }
        *bmax = m;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vnni")]
unsafe fn approx_scores_vnni(
    query: &[i8],
    blocks: &[u8],
    dim4: usize,
    scales: &[f32],
    out: &mut [f32],
    block_max: &mut [f32],
) {
    use std::arch::x86_64::*;
    let corr = _mm512_set1_epi32(correction(query));
    let groups = dim4 / 4;
    let qb: Vec<__m512i> = query
        .chunks_exact(4)
        .map(|q| _mm512_set1_epi32(group_word(q)))
        .collect();
    for (b, bmax) in block_max.iter_mut().enumerate() {
        // SAFETY: the caller guarantees blocks.len() == block_max.len() · BLOCK · dim4 and
        // scales.len() == out.len() == block_max.len() · BLOCK, so every load and store below reads or
        // writes inside its buffer (64 bytes = one group of 16 rows; 16 floats = one block).
        unsafe {
            let base = blocks.as_ptr().add(b * BLOCK * dim4);
            // Two independent accumulators halve the dependency chain (integer sums are exact, so
            // the split does not change the result).
            let (mut acc0, mut acc1) = (_mm512_setzero_si512(), _mm512_setzero_si512());
            let mut g = 0;
            while g + 1 < groups {
                let a0 = _mm512_loadu_si512(base.add(g * 4 * BLOCK) as *const __m512i);
                let a1 = _mm512_loadu_si512(base.add((g + 1) * 4 * BLOCK) as *const __m512i);
                acc0 = _mm512_dpbusd_epi32(acc0, a0, qb[g]);
                acc1 = _mm512_dpbusd_epi32(acc1, a1, qb[g + 1]);
                g += 2;
            }
            if g < groups {
                let a0 = _mm512_loadu_si512(base.add(g * 4 * BLOCK) as *const __m512i);
                acc0 = _mm512_dpbusd_epi32(acc0, a0, qb[g]);
            }
            let acc = _mm512_add_epi32(acc0, acc1);
            let dots = _mm512_cvtepi32_ps(_mm512_sub_epi32(acc, corr));
            let f = _mm512_mul_ps(dots, _mm512_loadu_ps(scales.as_ptr().add(b * BLOCK)));
            _mm512_storeu_ps(out.as_mut_ptr().add(b * BLOCK), f);
            *bmax = _mm512_reduce_max_ps(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocked distance loop (blocks of 16 points, then a tail) against one point at a time,
    /// for every point count around the block size and every dispatched kernel.
    #[test]
    fn blocked_distances_equal_one_point_at_a_time() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 40) as f32 / (1u64 << 20) as f32 - 8.0
        };
        for dim in [1usize, 4, 9] {
            for n in [0usize, 1, 15, 16, 17, 31, 32, 33, 256, 257] {
                let u: Vec<f32> = (0..dim).map(|_| rnd()).collect();
                let pts: Vec<f32> = (0..dim * n).map(|_| rnd()).collect();
                let want: Vec<u64> = (0..n)
                    .map(|j| {
                        let mut acc = 0f64;
                        for (i, &x) in u.iter().enumerate() {
                            acc += (f64::from(x) - f64::from(pts[i * n + j])).powi(2);
                        }
                        acc.to_bits()
                    })
                    .collect();
                let (mut d1, mut d2) = (vec![f64::NAN; n], vec![f64::NAN; n]);
                sq_dists(&u, &pts, &mut d1);
                sq_dists_body(&u, &pts, &mut d2);
                assert_eq!(d1.iter().map(|d| d.to_bits()).collect::<Vec<_>>(), want);
                assert_eq!(d2.iter().map(|d| d.to_bits()).collect::<Vec<_>>(), want);
                #[cfg(target_arch = "x86_64")]
                if has_avx2() {
                    let mut d3 = vec![f64::NAN; n];
                    // SAFETY: AVX2 is present.
                    unsafe { sq_dists_avx2(&u, &pts, &mut d3) };
                    assert_eq!(d3.iter().map(|d| d.to_bits()).collect::<Vec<_>>(), want);
                }
            }
        }
    }

    #[test]
    fn dispatched_and_portable_scans_agree_bit_for_bit() {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        for dim in [1usize, 3, 4, 7, 64, 65] {
            let dim4 = padded(dim);
            let rows = 3 * BLOCK;
            let mut blocks = vec![128u8; rows * dim4];
            let mut scales = vec![0f32; rows];
            for (slot, scale) in scales.iter_mut().enumerate() {
                // Every fifth row is all ±1: codes of ±127 throughout, the largest products.
                let v: Vec<f32> = if slot % 5 == 0 {
                    (0..dim)
                        .map(|d| if (d + slot) % 3 == 0 { -1.0 } else { 1.0 })
                        .collect()
                } else {
                    (0..dim).map(|_| rnd()).collect()
                };
                let mut code = Vec::new();
                *scale = quantise(&v, &mut code).0;
                write_code(&mut blocks, dim4, slot, &code);
            }
            // A random query, and one of ±127 codes against the ±127 rows.
            for extreme in [false, true] {
                let qv: Vec<f32> = if extreme {
                    (0..dim)
                        .map(|d| if d % 2 == 0 { -1.0 } else { 1.0 })
                        .collect()
                } else {
                    (0..dim).map(|_| rnd()).collect()
                };
                let mut q = Vec::new();
                quantise(&qv, &mut q);
                q.resize(dim4, 0);
                let (mut a, mut am) = (vec![0f32; rows], vec![0f32; rows / BLOCK]);
                let (mut b, mut bm) = (vec![0f32; rows], vec![0f32; rows / BLOCK]);
                approx_scores(&q, &blocks, dim4, &scales, &mut a, &mut am);
                approx_scores_portable(&q, &blocks, dim4, &scales, &mut b, &mut bm);
                assert_eq!(
                    a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                );
                assert_eq!(am, bm);
                #[cfg(target_arch = "x86_64")]
                if has_avx2() {
                    let (mut c, mut cm) = (vec![0f32; rows], vec![0f32; rows / BLOCK]);
                    // SAFETY: AVX2 is present and the buffers have the lengths the scan needs.
                    unsafe { approx_scores_avx2(&q, &blocks, dim4, &scales, &mut c, &mut cm) };
                    assert_eq!(
                        c.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                    );
                    assert_eq!(cm, bm);
                }
            }
            let (u, w): (Vec<f32>, Vec<f32>) = (
                (0..dim).map(|_| rnd()).collect(),
                (0..dim * 5).map(|_| rnd()).collect(),
            );
            let pts: Vec<f32> = (0..dim * 7).map(|_| rnd()).collect();
            let mut d1 = vec![0f64; 7];
            sq_dists(&u, &pts, &mut d1);
            let mut d2 = vec![0f64; 7];
            sq_dists_body(&u, &pts, &mut d2);
            for (j, &d) in d1.iter().enumerate() {
                let mut acc = 0f64;
                for (i, &x) in u.iter().enumerate() {
                    acc += (f64::from(x) - f64::from(pts[i * 7 + j])).powi(2);
                }
                assert_eq!(d.to_bits(), acc.to_bits());
                assert_eq!(d.to_bits(), d2[j].to_bits());
            }
            let mut s1 = vec![0f32; 5];
            scores_f32(&u, &w, dim, &mut s1);
            let s2: Vec<f32> = w.chunks_exact(dim).map(|r| dot(&u, r)).collect();
            assert_eq!(s1, s2);
        }
    }
}
