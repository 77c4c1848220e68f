//! Fused CPU kernels for the hot elementwise steps of training, each bit-identical to the Candle
//! op chain it replaces (same per-element arithmetic, same summation order; tested below against
//! that chain). They read and write Candle's CPU storage directly instead of running one Candle op
//! (one allocation, one pass) per step: on these small matrices the passes, not the arithmetic,
//! were a third of the training time.

use candle_core::{CpuStorage, InplaceOp1, Layout, Storage, Tensor};
use std::cell::RefCell;

fn not_cpu(what: &str) -> candle_core::Error {
    candle_core::Error::Msg(format!(
        "{what}: expected a contiguous f32 tensor on the CPU"
    ))
}

/// Runs `f` on the contiguous `f32` data of `t` (made contiguous first if it is not).
fn with_f32<R>(t: &Tensor, what: &str, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    let (Storage::Cpu(CpuStorage::F32(data)), Some((a, b))) =
        (&*storage, layout.contiguous_offsets())
    else {
        return Err(not_cpu(what));
    };
    Ok(f(&data[a..b]))
}

/// The contiguous `f32` slice of a CPU storage under `layout`.
fn storage_f32_mut<'a>(
    s: &'a mut CpuStorage,
    l: &Layout,
    what: &str,
) -> candle_core::Result<&'a mut [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(data), Some((a, b))) => Ok(&mut data[a..b]),
        _ => Err(not_cpu(what)),
    }
}

/// `relu(x + b)` for `x: [M, B, H]`, `b: [M, 1, H]`: Candle's `x.broadcast_add(b)?.relu()?` in one
/// pass (`(x + b).max(0)` per element).
pub(crate) fn bias_relu(x: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    let (m, n, h) = x.dims3()?;
    if b.dims3()? != (m, 1, h) {
        return Err(candle_core::Error::Msg(format!(
            "bias_relu: bias {:?} does not fit {:?}",
            b.dims(),
            x.dims()
        )));
    }
    let mut out = Vec::with_capacity(m * n * h);
    with_f32(x, "bias_relu input", |xs| {
        with_f32(b, "bias_relu bias", |bs| {
            with_fma(|| {
                for (k, block) in xs.chunks_exact(n * h).enumerate() {
                    let bias = &bs[k * h..(k + 1) * h];
                    for row in block.chunks_exact(h) {
                        out.extend(row.iter().zip(bias).map(|(&v, &c)| (v + c).max(0f32)));
                    }
                }
            })
        })
    })??;
    Tensor::from_vec(out, (m, n, h), x.device())
}

/// The backward of a ReLU layer: `dz = g · 1[h > 0]` and the bias gradient `Σ_b dz` (keepdim) for
/// `g`, `h: [M, B, H]`. Candle's `g.mul(&h.gt(0)?.to_dtype(f32)?)?` and `dz.sum_keepdim(1)?`, with
/// the sum in Candle's order (from zero, rows in order).
pub(crate) fn relu_backward(g: &Tensor, h: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
    let (m, n, hd) = g.dims3()?;
    if h.dims3()? != (m, n, hd) {
        return Err(candle_core::Error::Msg(format!(
            "relu_backward: activations {:?} do not fit gradient {:?}",
            h.dims(),
            g.dims()
        )));
    }
    let mut dz = vec![0f32; m * n * hd];
    let mut db = vec![0f32; m * hd];
    with_f32(g, "relu_backward gradient", |gs| {
        with_f32(h, "relu_backward activations", |hs| {
            with_fma(|| {
                for (k, acc) in db.chunks_exact_mut(hd).enumerate() {
                    let block = k * n * hd..(k + 1) * n * hd;
                    for ((d, gr), hr) in dz[block.clone()]
                        .chunks_exact_mut(hd)
                        .zip(gs[block.clone()].chunks_exact(hd))
                        .zip(hs[block].chunks_exact(hd))
                    {
                        for (((d, &gv), &hv), a) in d.iter_mut().zip(gr).zip(hr).zip(acc.iter_mut())
                        {
                            let v = gv * if hv > 0f32 { 1f32 } else { 0f32 };
                            *d = v;
                            *a += v;
                        }
                    }
                }
            })
        })
    })??;
    Ok((
        Tensor::from_vec(dz, (m, n, hd), g.device())?,
        Tensor::from_vec(db, (m, 1, hd), g.device())?,
    ))
}

/// `x.sum_keepdim(1)` for `x: [M, B, H]`, summed in Candle's order (from zero, rows in order).
pub(crate) fn sum_rows(x: &Tensor) -> candle_core::Result<Tensor> {
    let (m, n, h) = x.dims3()?;
    let mut out = vec![0f32; m * h];
    with_f32(x, "sum_rows input", |xs| {
        for (acc, block) in out.chunks_exact_mut(h).zip(xs.chunks_exact(n * h)) {
            for row in block.chunks_exact(h) {
                for (a, &v) in acc.iter_mut().zip(row) {
                    *a += v;
                }
            }
        }
    })?;
    Tensor::from_vec(out, (m, 1, h), x.device())
}

/// One Adam update of a parameter tensor in place (see [`adam_update`]).
struct AdamKernel<'a> {
    grad: &'a [f32],
    m: RefCell<&'a mut [f32]>,
    v: RefCell<&'a mut [f32]>,
    hyper: AdamHyper,
}

/// Adam's constants for one step: learning rate, β₁, β₂, ε and the bias corrections 1/(1 − βᵗ).
#[derive(Debug, Clone, Copy)]
pub(crate) struct AdamHyper {
    pub(crate) lr: f32,
    pub(crate) beta1: f32,
    pub(crate) beta2: f32,
    pub(crate) eps: f32,
    pub(crate) c1: f32,
    pub(crate) c2: f32,
}

impl AdamHyper {
    /// The update of one parameter slice; the arithmetic of the original per-index loop.
    #[inline(always)]
    fn apply(&self, theta: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32]) {
        let AdamHyper {
            lr,
            beta1,
            beta2,
            eps,
            c1,
            c2,
        } = *self;
        for (((t, &g), m), v) in theta.iter_mut().zip(grad).zip(m).zip(v) {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *t -= lr * (*m * c1) / ((*v * c2).sqrt() + eps);
        }
    }
}

impl InplaceOp1 for AdamKernel<'_> {
    fn name(&self) -> &'static str {
        "adam"
    }

    fn cpu_fwd(&self, s: &mut CpuStorage, l: &Layout) -> candle_core::Result<()> {
        let theta = storage_f32_mut(s, l, "adam parameter")?;
        let mut m = self
            .m
            .try_borrow_mut()
            .map_err(|_| candle_core::Error::Msg("adam: first moment in use".into()))?;
        let mut v = self
            .v
            .try_borrow_mut()
            .map_err(|_| candle_core::Error::Msg("adam: second moment in use".into()))?;
        let n = theta.len();
        if self.grad.len() != n || m.len() != n || v.len() != n {
            return Err(candle_core::Error::Msg(format!(
                "adam: parameter has {n} values, gradient {}, moments {} and {}",
                self.grad.len(),
                m.len(),
                v.len()
            )));
        }
        // Compiled for AVX2 when the CPU has it: the same operations (Rust never fuses a product
        // and a sum, and vector square roots and quotients round as scalar ones do), 8 lanes.
        with_fma(|| self.hyper.apply(theta, self.grad, &mut m, &mut v));
        Ok(())
    }
}

/// Adam on `param` in place with gradient `grad` and moments `m`, `v` (all of one length):
/// `m ← β₁m + (1 − β₁)g`, `v ← β₂v + (1 − β₂)g²`, `θ ← θ − lr·(m·c₁)/(√(v·c₂) + ε)`.
pub(crate) fn adam_update(
    param: &Tensor,
    grad: &Tensor,
    m: &mut [f32],
    v: &mut [f32],
    hyper: AdamHyper,
) -> candle_core::Result<()> {
    with_f32(grad, "adam gradient", |g| {
        param.inplace_op1(&AdamKernel {
            grad: g,
            m: RefCell::new(m),
            v: RefCell::new(v),
            hyper,
        })
    })?
}

/// Lanes of the dot products in [`matmul_to_scalar`]: those of gemm's 256-bit (AVX2) kernels.
const DOT_LANES: usize = 8;
/// Depth of one block of gemm's horizontal kernels.
const DOT_BLOCK: usize = 1024;

/// One dot product in the order of gemm 0.19's AVX2 horizontal f32 kernel: eight partial sums
/// `acc[l] = fma(a[i], b[i], acc[l])` over `i ≡ l (mod 8)` in blocks of 1,024, the last partial
/// chunk padded with zeros, then reduced as `((acc0 + acc4) + (acc2 + acc6)) + ((acc1 + acc5) +
/// (acc3 + acc7))`; a later block is added to the earlier ones' result.
#[inline(always)]
fn dot_avx2_order(a: &[f32], b: &[f32]) -> f32 {
    let mut total = 0f32;
    for (block, (a, b)) in a.chunks(DOT_BLOCK).zip(b.chunks(DOT_BLOCK)).enumerate() {
        let mut acc = [0f32; DOT_LANES];
        for (ca, cb) in a.chunks(DOT_LANES).zip(b.chunks(DOT_LANES)) {
            for (l, acc) in acc.iter_mut().enumerate() {
                let (x, y) = (
                    ca.get(l).copied().unwrap_or(0.0),
                    cb.get(l).copied().unwrap_or(0.0),
                );
                *acc = x.mul_add(y, *acc);
            }
        }
        let q = [
            acc[0] + acc[4],
            acc[1] + acc[5],
            acc[2] + acc[6],
            acc[3] + acc[7],
        ];
        let r = (q[0] + q[2]) + (q[1] + q[3]);
        total = if block == 0 { r } else { r + total };
    }
    total
}

/// `x.matmul(w)` for `x: [M, B, K]` and a one-column `w: [M, K, 1]` (a critic's output layer),
/// with every dot product in the order of gemm 0.19's AVX2 kernel ([`dot_avx2_order`]).
///
/// Candle sends such products to gemm's horizontal kernels, whose reduction order depends on the
/// vector width the CPU offers (8 lanes with AVX2, 16 with AVX-512). Computing them here keeps
/// every result the same bits on both, so that the AVX-512 kernels can serve the other products,
/// which reduce in the same order at either width (each output is one chain of FMAs along `K`).
pub(crate) fn matmul_to_scalar(x: &Tensor, w: &Tensor) -> candle_core::Result<Tensor> {
    let (m, n, k) = x.dims3()?;
    if w.dims3()? != (m, k, 1) {
        return Err(candle_core::Error::Msg(format!(
            "matmul_to_scalar: weights {:?} do not fit input {:?}",
            w.dims(),
            x.dims()
        )));
    }
    let mut out = vec![0f32; m * n];
    with_f32(x, "matmul_to_scalar input", |xs| {
        with_f32(w, "matmul_to_scalar weights", |ws| {
            with_fma(|| {
                for (mm, out) in out.chunks_exact_mut(n).enumerate() {
                    let col = &ws[mm * k..(mm + 1) * k];
                    let rows = &xs[mm * n * k..(mm + 1) * n * k];
                    for (o, row) in out.iter_mut().zip(rows.chunks_exact(k)) {
                        *o = dot_avx2_order(row, col);
                    }
                }
            })
        })
    })??;
    Tensor::from_vec(out, (m, n, 1), x.device())
}

/// The largest `B·N` for which gemm 0.19 sends a product `[B, K] · [K, N]` with unit-stride rows
/// on the left and unit-stride columns on the right to its horizontal kernels (`m·n ≤ 16·16`).
const HORIZONTAL_MAX: usize = 16 * 16;

/// `x.matmul(&w.t()?)` for `x: [B, K]` and `w: [N, K]` (a linear layer's weights), with the same
/// bits on every CPU.
///
/// When `B·N ≤ 256` Candle's gemm computes this product with its horizontal kernels, whose
/// reduction order depends on the vector width (as for [`matmul_to_scalar`]): then every dot
/// product runs here, in the order of gemm's AVX2 kernel ([`dot_avx2_order`]). Larger products go
/// to Candle (the other kernels reduce each output in one chain of FMAs along `K`, the same at
/// either width), so gradients flow through them as before; the small ones carry none (they serve
/// inference, e.g. the paper's LSTM encoder embedding one segment).
pub(crate) fn matmul_by_transposed(x: &Tensor, w: &Tensor) -> candle_core::Result<Tensor> {
    let (b, k) = x.dims2()?;
    let (n, kw) = w.dims2()?;
    if kw != k {
        return Err(candle_core::Error::Msg(format!(
            "matmul_by_transposed: weights {:?} do not fit input {:?}",
            w.dims(),
            x.dims()
        )));
    }
    if b * n > HORIZONTAL_MAX {
        return x.matmul(&w.t()?);
    }
    let mut out = vec![0f32; b * n];
    with_f32(x, "matmul_by_transposed input", |xs| {
        with_f32(w, "matmul_by_transposed weights", |ws| {
            with_fma(|| {
                for (out, row) in out.chunks_exact_mut(n).zip(xs.chunks_exact(k)) {
                    for (o, col) in out.iter_mut().zip(ws.chunks_exact(k)) {
                        *o = dot_avx2_order(row, col);
                    }
                }
            })
        })
    })??;
    Tensor::from_vec(out, (b, n), x.device())
}

/// Runs `f` compiled with AVX2 and FMA instructions when the CPU has them; `f32::mul_add` is the
/// same correctly rounded operation either way, only faster with them, and plain arithmetic keeps
/// its bits too (Rust never contracts a product and a sum into an FMA, and wider vectors of
/// additions, products, quotients, square roots and maxima round each lane as the scalar
/// operation does): `f` only runs on 8 lanes instead of 4.
#[inline(always)]
fn with_fma<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,fma")]
        fn fast<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has AVX2 and FMA, checked just above.
            return unsafe { fast(f) };
        }
    }
    f()
}

/// `target ← target·p + live·(1 − p)` in place, with Candle's `affine` rounding of each product
/// (`(t·p + 0) + (l·q + 0)`, `q = (1 − p)` in `f64` rounded to `f32`).
struct PolyakKernel<'a> {
    live: &'a [f32],
    keep: f32,
    mix: f32,
}

impl InplaceOp1 for PolyakKernel<'_> {
    fn name(&self) -> &'static str {
        "polyak"
    }

    fn cpu_fwd(&self, s: &mut CpuStorage, l: &Layout) -> candle_core::Result<()> {
        let target = storage_f32_mut(s, l, "polyak target")?;
        if target.len() != self.live.len() {
            return Err(candle_core::Error::Msg(format!(
                "polyak: target has {} values, live {}",
                target.len(),
                self.live.len()
            )));
        }
        let (keep, mix) = (self.keep, self.mix);
        for (t, &l) in target.iter_mut().zip(self.live) {
            *t = (*t * keep + 0f32) + (l * mix + 0f32);
        }
        Ok(())
    }
}

/// Polyak averaging of `target` towards `live` in place: Candle's
/// `((target * polyak)? + (live * (1.0 - polyak))?)?` without the two temporaries.
pub(crate) fn polyak_update(
    target: &Tensor,
    live: &Tensor,
    polyak: f64,
) -> candle_core::Result<()> {
    with_f32(live, "polyak live weights", |l| {
        target.inplace_op1(&PolyakKernel {
            live: l,
            keep: polyak as f32,
            mix: (1.0 - polyak) as f32,
        })
    })?
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    fn bits(t: &Tensor) -> Vec<u32> {
        t.flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
            .into_iter()
            .map(f32::to_bits)
            .collect()
    }

    fn sample(shape: (usize, usize, usize), seed: u64) -> Tensor {
        // A deterministic mix of signs, zeros and negative zeros.
        let n = shape.0 * shape.1 * shape.2;
        let data: Vec<f32> = (0..n as u64)
            .map(|i| {
                let x = (i.wrapping_mul(2_654_435_761).wrapping_add(seed * 97) % 1000) as f32;
                match i % 7 {
                    0 => 0.0,
                    1 => -0.0,
                    _ => (x - 500.0) / 137.0,
                }
            })
            .collect();
        Tensor::from_vec(data, shape, &Device::Cpu).unwrap()
    }

    #[test]
    fn fused_kernels_match_the_candle_ops_bit_for_bit() {
        let x = sample((3, 7, 5), 1);
        let b = sample((3, 1, 5), 2);
        let want = x.broadcast_add(&b).unwrap().relu().unwrap();
        assert_eq!(bits(&bias_relu(&x, &b).unwrap()), bits(&want));

        let g = sample((3, 7, 5), 3);
        let h = want;
        let mask = h.gt(0f32).unwrap().to_dtype(DType::F32).unwrap();
        let want_dz = g.mul(&mask).unwrap();
        let want_db = want_dz.sum_keepdim(1).unwrap();
        let (dz, db) = relu_backward(&g, &h).unwrap();
        assert_eq!(bits(&dz), bits(&want_dz));
        assert_eq!(bits(&db), bits(&want_db));
        assert_eq!(
            bits(&sum_rows(&g).unwrap()),
            bits(&g.sum_keepdim(1).unwrap())
        );

        // A transposed (non-contiguous) input is read in its logical order.
        let gt = sample((3, 5, 7), 4).transpose(1, 2).unwrap();
        assert_eq!(
            bits(&sum_rows(&gt).unwrap()),
            bits(&gt.sum_keepdim(1).unwrap())
        );

        let live = sample((3, 7, 5), 5);
        let target = sample((3, 7, 5), 6).copy().unwrap();
        let p = 0.995f32 as f64;
        let want = ((&target * p).unwrap() + (&live * (1.0 - p)).unwrap()).unwrap();
        polyak_update(&target, &live, p).unwrap();
        assert_eq!(bits(&target), bits(&want));
    }

    /// The dot products of `matmul_to_scalar` written out lane by lane, with plain loops.
    fn dot_reference(a: &[f32], b: &[f32]) -> f32 {
        let mut total = 0f32;
        let blocks = a.len().div_ceil(1024);
        for blk in 0..blocks {
            let (lo, hi) = (blk * 1024, ((blk + 1) * 1024).min(a.len()));
            let mut acc = [0f32; 8];
            let mut i = lo;
            while i < hi {
                for (l, acc) in acc.iter_mut().enumerate() {
                    let (x, y) = if i + l < hi {
                        (a[i + l], b[i + l])
                    } else {
                        (0.0, 0.0)
                    };
                    *acc = x.mul_add(y, *acc);
                }
                i += 8;
            }
            let lo4: Vec<f32> = (0..4).map(|l| acc[l] + acc[l + 4]).collect();
            let r = (lo4[0] + lo4[2]) + (lo4[1] + lo4[3]);
            total = if blk == 0 { r } else { r + total };
        }
        total
    }

    #[test]
    fn one_column_products_reduce_in_the_avx2_order_on_every_cpu() {
        for (m, n, k) in [
            (2, 50, 256),
            (2, 1, 256),
            (1, 3, 13),
            (2, 4, 7),
            (1, 2, 2100),
        ] {
            let x = sample((m, n, k), 9);
            let w = sample((m, k, 1), 10).affine(0.01, 0.0).unwrap();
            let got = matmul_to_scalar(&x, &w).unwrap();
            assert_eq!(got.dims(), &[m, n, 1]);
            let xs: Vec<f32> = x.flatten_all().unwrap().to_vec1().unwrap();
            let ws: Vec<f32> = w.flatten_all().unwrap().to_vec1().unwrap();
            let want: Vec<u32> = (0..m * n)
                .map(|r| {
                    let mm = r / n;
                    dot_reference(&xs[r * k..(r + 1) * k], &ws[mm * k..(mm + 1) * k]).to_bits()
                })
                .collect();
            assert_eq!(bits(&got), want, "({m}, {n}, {k})");
            // Candle gives the same numbers up to rounding, and the same bits where its gemm runs
            // the AVX2 kernels (a CPU without AVX-512).
            let candle = x.matmul(&w).unwrap();
            let diff: f32 = (&got - &candle)
                .unwrap()
                .abs()
                .unwrap()
                .flatten_all()
                .unwrap()
                .max(0)
                .unwrap()
                .to_scalar()
                .unwrap();
            assert!(diff < 1e-4, "({m}, {n}, {k}): {diff}");
            if !crate::provenance::avx512_kernels() {
                assert_eq!(bits(&got), bits(&candle), "({m}, {n}, {k})");
            }
        }
        // A weight matrix of the wrong shape is an error, not a panic.
        let x = sample((2, 3, 4), 11);
        assert!(matmul_to_scalar(&x, &sample((2, 4, 2), 12)).is_err());
    }

    #[test]
    fn small_products_by_transposed_weights_reduce_in_the_avx2_order_on_every_cpu() {
        // (B, N, K): one segment through the paper's LSTM (N = 4 × hidden 64, K = lander and
        // Panda inputs, and the hidden state), the bound itself, a long K over two blocks, and
        // products above the bound, which are Candle's.
        for (b, n, k) in [
            (1, 256, 10),
            (1, 256, 23),
            (1, 256, 64),
            (2, 128, 7),
            (16, 16, 9),
            (1, 3, 2100),
            (2, 256, 64),
            (64, 256, 10),
        ] {
            let x = sample((1, b, k), 13).squeeze(0).unwrap();
            let w = sample((1, n, k), 14)
                .squeeze(0)
                .unwrap()
                .affine(0.01, 0.0)
                .unwrap();
            let got = matmul_by_transposed(&x, &w).unwrap();
            assert_eq!(got.dims(), &[b, n]);
            let candle = x.matmul(&w.t().unwrap()).unwrap();
            if b * n > HORIZONTAL_MAX {
                assert_eq!(bits(&got), bits(&candle), "({b}, {n}, {k})");
                continue;
            }
            let xs: Vec<f32> = x.flatten_all().unwrap().to_vec1().unwrap();
            let ws: Vec<f32> = w.flatten_all().unwrap().to_vec1().unwrap();
            let want: Vec<u32> = (0..b * n)
                .map(|r| {
                    let (i, j) = (r / n, r % n);
                    dot_reference(&xs[i * k..(i + 1) * k], &ws[j * k..(j + 1) * k]).to_bits()
                })
                .collect();
            assert_eq!(bits(&got), want, "({b}, {n}, {k})");
            // Where Candle's gemm runs the AVX2 kernels, it gives the same bits.
            if !crate::provenance::avx512_kernels() {
                assert_eq!(bits(&got), bits(&candle), "({b}, {n}, {k})");
            }
        }
        let x = sample((1, 2, 4), 15).squeeze(0).unwrap();
        assert!(matmul_by_transposed(&x, &sample((1, 3, 5), 16).squeeze(0).unwrap()).is_err());
    }

    #[test]
    fn adam_kernel_matches_the_indexed_loop() {
        let hyper = AdamHyper {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            c1: 1.0 / (1.0 - 0.9f32.powi(3)),
            c2: 1.0 / (1.0 - 0.999f32.powi(3)),
        };
        let theta = sample((2, 3, 4), 7).copy().unwrap();
        let grad = sample((2, 3, 4), 8);
        let mut theta_ref: Vec<f32> = theta.flatten_all().unwrap().to_vec1().unwrap();
        let g: Vec<f32> = grad.flatten_all().unwrap().to_vec1().unwrap();
        let mut m: Vec<f32> = (0..24).map(|i| i as f32 * 0.01 - 0.1).collect();
        let mut v: Vec<f32> = (0..24).map(|i| i as f32 * 0.001).collect();
        let (mut m_ref, mut v_ref) = (m.clone(), v.clone());
        for i in 0..theta_ref.len() {
            m_ref[i] = hyper.beta1 * m_ref[i] + (1.0 - hyper.beta1) * g[i];
            v_ref[i] = hyper.beta2 * v_ref[i] + (1.0 - hyper.beta2) * g[i] * g[i];
            theta_ref[i] -=
                hyper.lr * (m_ref[i] * hyper.c1) / ((v_ref[i] * hyper.c2).sqrt() + hyper.eps);
        }
        adam_update(&theta, &grad, &mut m, &mut v, hyper).unwrap();
        let got: Vec<f32> = theta.flatten_all().unwrap().to_vec1().unwrap();
        let as_bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(as_bits(&got), as_bits(&theta_ref));
        assert_eq!(as_bits(&m), as_bits(&m_ref));
        assert_eq!(as_bits(&v), as_bits(&v_ref));
        // A mismatched gradient is an error, not a panic.
        let short = Tensor::zeros((2, 3), DType::F32, &Device::Cpu).unwrap();
        assert!(adam_update(&theta, &short, &mut m, &mut v, hyper).is_err());
    }
}
