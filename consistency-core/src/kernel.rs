//! The similarity scan: dot products of one query against many contiguous rows.
//!
//! The portable body is written with eight independent accumulators so the compiler vectorises it;
//! on x86-64 the same body is compiled a second time with AVX2 enabled and picked at run time. Both
//! versions perform the same operations in the same order (no fused multiply-add), so the scores are
//! bit-identical whichever runs.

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

/// Calls `visit(row, score)` for every row of `data` (rows of `dim` values) in order.
#[inline(always)]
fn scan_body(query: &[f32], data: &[f32], dim: usize, visit: &mut dyn FnMut(usize, f32)) {
    for (row, v) in data.chunks_exact(dim).enumerate() {
        visit(row, dot_body(query, v));
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn scan_avx2(query: &[f32], data: &[f32], dim: usize, visit: &mut dyn FnMut(usize, f32)) {
    scan_body(query, data, dim, visit)
}

/// Scores every row of `data` against `query` (both of dimension `dim`, `dim ≥ 1`).
pub(crate) fn scan(query: &[f32], data: &[f32], dim: usize, visit: &mut dyn FnMut(usize, f32)) {
    if dim == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above); the function has no other
            // precondition.
            unsafe { scan_avx2(query, data, dim, visit) };
            return;
        }
    }
    scan_body(query, data, dim, visit)
}

/// Dot product of two equal-length vectors (same arithmetic as [`scan`]).
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    dot_body(a, b)
}
