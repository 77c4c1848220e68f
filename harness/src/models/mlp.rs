//! A stack of independent two-hidden-layer MLPs evaluated with batched matrix products.

use super::{init, kernels};
use candle_core::{Tensor, Var};
use candle_nn::VarMap;
use rand::rngs::StdRng;

/// `members` independent MLPs `in → hidden → hidden → out` with ReLU hidden layers, stored as
/// stacked weights `w1: [M, in, H]`, `b1: [M, 1, H]`, `w2: [M, H, H]`, `b2`, `w3: [M, H, out]`, `b3`.
#[derive(Debug, Clone)]
pub(crate) struct StackedMlp {
    vars: Vec<Var>,
}

const NAMES: [&str; 6] = ["w1", "b1", "w2", "b2", "w3", "b3"];

impl StackedMlp {
    /// Fresh weights, PyTorch-style U(±1/√fan_in) for weights and biases, drawn from `rng`.
    pub(crate) fn new(
        varmap: &VarMap,
        prefix: &str,
        members: usize,
        dims: [usize; 4],
        rng: &mut StdRng,
    ) -> candle_core::Result<Self> {
        let [i, h1, h2, o] = dims;
        let shapes: [(Vec<usize>, usize); 6] = [
            (vec![members, i, h1], i),
            (vec![members, 1, h1], i),
            (vec![members, h1, h2], h1),
            (vec![members, 1, h2], h1),
            (vec![members, h2, o], h2),
            (vec![members, 1, o], h2),
        ];
        let mut vars = Vec::with_capacity(6);
        for (name, (shape, fan_in)) in NAMES.iter().zip(shapes) {
            vars.push(init::uniform(
                varmap,
                &format!("{prefix}.{name}"),
                &shape,
                init::linear_bound(fan_in),
                rng,
            )?);
        }
        Ok(StackedMlp { vars })
    }

    /// Re-reads the variables from `varmap` (after a load).
    pub(crate) fn from_varmap(varmap: &VarMap, prefix: &str) -> candle_core::Result<Self> {
        let vars = NAMES
            .iter()
            .map(|n| init::get(varmap, &format!("{prefix}.{n}")))
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(StackedMlp { vars })
    }

    /// An independent copy of the current weights, registered in `varmap` under `prefix`.
    pub(crate) fn copy_into(&self, varmap: &VarMap, prefix: &str) -> candle_core::Result<Self> {
        let vars = NAMES
            .iter()
            .zip(&self.vars)
            .map(|(n, v)| init::insert(varmap, &format!("{prefix}.{n}"), v.as_tensor().copy()?))
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(StackedMlp { vars })
    }

    /// The trainable variables.
    pub(crate) fn vars(&self) -> Vec<Var> {
        self.vars.clone()
    }

    /// Detached copies of the current weights (for Polyak-averaged targets).
    pub(crate) fn snapshot(&self) -> candle_core::Result<Vec<Tensor>> {
        self.vars
            .iter()
            .map(|v| v.as_tensor().detach().copy())
            .collect()
    }

    /// Forward pass with the given weights: `x: [M, B, in]` → pre-activation output `[M, B, out]`
    /// (no gradient graph).
    pub(crate) fn forward_with(weights: &[Tensor], x: &Tensor) -> candle_core::Result<Tensor> {
        let h = kernels::bias_relu(&x.matmul(&weights[0])?, &weights[1])?;
        let h = kernels::bias_relu(&h.matmul(&weights[2])?, &weights[3])?;
        output_layer(&h, &weights[4])?.broadcast_add(&weights[5])
    }

    /// Forward pass with the live weights (no gradient graph: the fused kernels are opaque to
    /// autograd; training uses [`StackedMlp::backward`]).
    pub(crate) fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let w: Vec<Tensor> = self.vars.iter().map(|v| v.as_tensor().detach()).collect();
        Self::forward_with(&w, x)
    }

    /// Forward pass keeping the activations for [`StackedMlp::backward`]: returns `(h1, h2, z3)`.
    pub(crate) fn forward_cached(
        &self,
        x: &Tensor,
    ) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let w: Vec<Tensor> = self.vars.iter().map(|v| v.as_tensor().detach()).collect();
        let h1 = kernels::bias_relu(&x.matmul(&w[0])?, &w[1])?;
        let h2 = kernels::bias_relu(&h1.matmul(&w[2])?, &w[3])?;
        let z3 = output_layer(&h2, &w[4])?.broadcast_add(&w[5])?;
        Ok((h1, h2, z3))
    }

    /// Hand-written backward pass from the gradient `dz3` of the loss with respect to the
    /// pre-activation output: the gradients of the six weights, in variable order. Equivalent to
    /// autograd on the same graph (tested) but skips the input gradient and the graph bookkeeping,
    /// which halves the step time on one core.
    pub(crate) fn backward(
        &self,
        x: &Tensor,
        h1: &Tensor,
        h2: &Tensor,
        dz3: &Tensor,
    ) -> candle_core::Result<Vec<Tensor>> {
        let w2 = self.vars[2].as_tensor().detach();
        let w3 = self.vars[4].as_tensor().detach();
        let dw3 = h2.t()?.matmul(dz3)?;
        let db3 = kernels::sum_rows(dz3)?;
        let (dz2, db2) = kernels::relu_backward(&dz3.matmul(&w3.t()?)?, h2)?;
        let dw2 = h1.t()?.matmul(&dz2)?;
        let (dz1, db1) = kernels::relu_backward(&dz2.matmul(&w2.t()?)?, h1)?;
        let dw1 = x.t()?.matmul(&dz1)?;
        Ok(vec![dw1, db1, dw2, db2, dw3, db3])
    }

    /// Loss Σ (tanh(z3)·scale + offset − target)² / B and its weight gradients, for `x: [M, B, in]`,
    /// `target: [M, B, out]`, `scale`/`offset: [1, 1, out]`.
    pub(crate) fn tanh_mse_grads(
        &self,
        x: &Tensor,
        target: &Tensor,
        scale: &Tensor,
        offset: &Tensor,
    ) -> candle_core::Result<(Tensor, Vec<Tensor>)> {
        let b = x.dim(1)? as f64;
        let (h1, h2, z3) = self.forward_cached(x)?;
        let th = z3.tanh()?;
        let err = (th.broadcast_mul(scale)?.broadcast_add(offset)? - target)?;
        let loss = err.sqr()?.sum_all()?.affine(1.0 / b, 0.0)?;
        let dz3 = err
            .affine(2.0 / b, 0.0)?
            .broadcast_mul(scale)?
            .mul(&th.sqr()?.affine(-1.0, 1.0)?)?;
        Ok((loss, self.backward(x, &h1, &h2, &dz3)?))
    }

    /// The robust, weighted form of [`StackedMlp::tanh_mse_grads`]: row `r` of the flat `M × B`
    /// batch has weight `weight[r]` and Huber threshold `delta[r]` on the norm of its action error
    /// e (`f32::INFINITY`: squared error). Loss Σ_r w_r·h_r(‖e_r‖) / B with h(u) = u² for
    /// u ≤ δ and 2δu − δ² beyond, whose gradient is the squared error's scaled by
    /// w·min(1, δ/‖e‖).
    pub(crate) fn tanh_robust_grads(
        &self,
        x: &Tensor,
        target: &Tensor,
        scale: &Tensor,
        offset: &Tensor,
        (weight, delta): (&[f32], &[f32]),
    ) -> candle_core::Result<(f32, Vec<Tensor>)> {
        let (m, b, a) = target.dims3()?;
        let (h1, h2, z3) = self.forward_cached(x)?;
        let th = z3.tanh()?;
        let err = (th.broadcast_mul(scale)?.broadcast_add(offset)? - target)?;
        let e: Vec<f32> = err.flatten_all()?.to_vec1()?;
        let rows = m * b;
        if weight.len() != rows || delta.len() != rows {
            return Err(candle_core::Error::Msg(format!(
                "robust loss: {rows} rows, {} weights, {} thresholds",
                weight.len(),
                delta.len()
            )));
        }
        let (mut loss, mut factor) = (0f64, Vec::with_capacity(rows));
        for r in 0..rows {
            let u = e[r * a..(r + 1) * a]
                .iter()
                .map(|v| f64::from(*v).powi(2))
                .sum::<f64>()
                .sqrt();
            let (w, d) = (f64::from(weight[r]), f64::from(delta[r]));
            let (h, c) = if u <= d {
                (u * u, 1.0)
            } else {
                (2.0 * d * u - d * d, d / u)
            };
            loss += w * h;
            factor.push((w * c) as f32);
        }
        let factor = Tensor::from_vec(factor, (m, b, 1), x.device())?;
        let dz3 = err
            .broadcast_mul(&factor)?
            .affine(2.0 / b as f64, 0.0)?
            .broadcast_mul(scale)?
            .mul(&th.sqr()?.affine(-1.0, 1.0)?)?;
        Ok(((loss / b as f64) as f32, self.backward(x, &h1, &h2, &dz3)?))
    }

    /// Loss Σ (sigmoid(z3) − target)² / B and its weight gradients (`target` broadcast to `[M, B, 1]`).
    pub(crate) fn sigmoid_mse_grads(
        &self,
        x: &Tensor,
        target: &Tensor,
    ) -> candle_core::Result<(Tensor, Vec<Tensor>)> {
        let b = x.dim(1)? as f64;
        let (h1, h2, z3) = self.forward_cached(x)?;
        let q = candle_nn::ops::sigmoid(&z3)?;
        let err = q.broadcast_sub(target)?;
        let loss = err.sqr()?.sum_all()?.affine(1.0 / b, 0.0)?;
        let dz3 = err
            .affine(2.0 / b, 0.0)?
            .mul(&q.mul(&q.affine(-1.0, 1.0)?)?)?;
        Ok((loss, self.backward(x, &h1, &h2, &dz3)?))
    }
}

/// `h · w` for the output layer. A one-output layer (the critic's) goes through
/// [`kernels::matmul_to_scalar`], whose dot products reduce in the same order on every x86 CPU;
/// gemm's own kernel for that shape reduces in an order that depends on the vector width.
fn output_layer(h: &Tensor, w: &Tensor) -> candle_core::Result<Tensor> {
    if w.dim(2)? == 1 {
        kernels::matmul_to_scalar(h, w)
    } else {
        h.matmul(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use rand::SeedableRng;

    /// The forward pass as plain Candle ops, with the gradient graph.
    fn reference_forward(net: &StackedMlp, x: &Tensor) -> Tensor {
        let w: Vec<Tensor> = net.vars().iter().map(|v| v.as_tensor().clone()).collect();
        let layer = |h: &Tensor, i: usize| {
            h.matmul(&w[2 * i])
                .unwrap()
                .broadcast_add(&w[2 * i + 1])
                .unwrap()
        };
        let h = layer(x, 0).relu().unwrap();
        let h = layer(&h, 1).relu().unwrap();
        layer(&h, 2)
    }

    #[test]
    fn fused_forward_matches_candle_ops_bit_for_bit() {
        let mut rng = StdRng::seed_from_u64(5);
        let varmap = VarMap::new();
        let net = StackedMlp::new(&varmap, "f", 3, [5, 16, 16, 2], &mut rng).unwrap();
        let x = Tensor::randn(0f32, 1.0, (3, 7, 5), &Device::Cpu).unwrap();
        let bits = |t: Tensor| -> Vec<u32> {
            let v: Vec<f32> = t.flatten_all().unwrap().to_vec1().unwrap();
            v.into_iter().map(f32::to_bits).collect()
        };
        assert_eq!(
            bits(net.forward(&x).unwrap()),
            bits(reference_forward(&net, &x))
        );
        let (_, _, z3) = net.forward_cached(&x).unwrap();
        assert_eq!(bits(z3), bits(reference_forward(&net, &x)));
    }

    /// Member `k` of a stack as a stack of one.
    fn member(net: &StackedMlp, k: usize) -> StackedMlp {
        let vars = net
            .vars()
            .iter()
            .map(|v| Var::from_tensor(&v.as_tensor().narrow(0, k, 1).unwrap().copy().unwrap()))
            .collect::<candle_core::Result<Vec<_>>>()
            .unwrap();
        StackedMlp { vars }
    }

    #[test]
    fn each_member_of_the_stack_computes_what_it_computes_alone() {
        // The ensemble trains its members as one stack ([M, B, in] through [M, in, H] weights):
        // each member's outputs and gradients must be the bits it gets as a stack of one, for
        // both heads and for batch sizes on either side of gemm's 16-row microkernel.
        let dev = Device::Cpu;
        let bits = |t: &Tensor| -> Vec<u32> {
            let v: Vec<f32> = t.flatten_all().unwrap().to_vec1().unwrap();
            v.into_iter().map(f32::to_bits).collect()
        };
        let mut rng = StdRng::seed_from_u64(8);
        let varmap = VarMap::new();
        for (m, dims) in [(5usize, [22usize, 64, 64, 4]), (2, [26, 64, 64, 1])] {
            let net = StackedMlp::new(&varmap, &format!("s{m}"), m, dims, &mut rng).unwrap();
            for b in [1usize, 7, 16, 50, 100] {
                let x = Tensor::randn(0f32, 1.0, (m, b, dims[0]), &dev).unwrap();
                let out = net.forward(&x).unwrap();
                let (grads, per_member): (Vec<Tensor>, Vec<Vec<Tensor>>) = if dims[3] == 1 {
                    let y = Tensor::rand(0f32, 1.0, (b, 1), &dev).unwrap();
                    let grads = net.sigmoid_mse_grads(&x, &y).unwrap().1;
                    let alone = (0..m)
                        .map(|k| {
                            let xk = x.narrow(0, k, 1).unwrap();
                            member(&net, k).sigmoid_mse_grads(&xk, &y).unwrap().1
                        })
                        .collect();
                    (grads, alone)
                } else {
                    let t = Tensor::randn(0f32, 0.5, (m, b, dims[3]), &dev).unwrap();
                    let scale = Tensor::new(&[[[2.0f32, 0.5, 1.0, 1.5]]], &dev).unwrap();
                    let offset = Tensor::new(&[[[0.1f32, -0.2, 0.0, 0.3]]], &dev).unwrap();
                    let grads = net.tanh_mse_grads(&x, &t, &scale, &offset).unwrap().1;
                    let alone = (0..m)
                        .map(|k| {
                            let (xk, tk) = (x.narrow(0, k, 1).unwrap(), t.narrow(0, k, 1).unwrap());
                            member(&net, k)
                                .tanh_mse_grads(&xk, &tk, &scale, &offset)
                                .unwrap()
                                .1
                        })
                        .collect();
                    (grads, alone)
                };
                for (k, alone) in per_member.iter().enumerate() {
                    let xk = x.narrow(0, k, 1).unwrap();
                    assert_eq!(
                        bits(&out.narrow(0, k, 1).unwrap()),
                        bits(&member(&net, k).forward(&xk).unwrap()),
                        "forward, {m} members, batch {b}, member {k}"
                    );
                    for (i, (g, a)) in grads.iter().zip(alone).enumerate() {
                        assert_eq!(
                            bits(&g.narrow(0, k, 1).unwrap()),
                            bits(a),
                            "gradient {i}, {m} members, batch {b}, member {k}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn hand_written_gradients_match_autograd() {
        let mut rng = StdRng::seed_from_u64(3);
        let varmap = VarMap::new();
        let net = StackedMlp::new(&varmap, "t", 3, [5, 16, 16, 2], &mut rng).unwrap();
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1.0, (3, 7, 5), &dev).unwrap();
        let t = Tensor::randn(0f32, 0.5, (3, 7, 2), &dev).unwrap();
        let scale = Tensor::new(&[[[2.0f32, 0.5]]], &dev).unwrap();
        let offset = Tensor::new(&[[[0.1f32, -0.2]]], &dev).unwrap();
        let (loss, grads) = net.tanh_mse_grads(&x, &t, &scale, &offset).unwrap();
        let y = reference_forward(&net, &x)
            .tanh()
            .unwrap()
            .broadcast_mul(&scale)
            .unwrap()
            .broadcast_add(&offset)
            .unwrap();
        let auto_loss = (y - &t)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .affine(1.0 / 7.0, 0.0)
            .unwrap();
        let store = auto_loss.backward().unwrap();
        let (a, b) = (
            loss.to_scalar::<f32>().unwrap(),
            auto_loss.to_scalar::<f32>().unwrap(),
        );
        assert!((a - b).abs() < 1e-5, "loss {a} vs {b}");
        for (g, v) in grads.iter().zip(net.vars()) {
            let auto = store.get(&v).unwrap();
            let diff = (g - auto)
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(diff < 1e-5, "gradient differs by {diff}");
        }

        // Sigmoid head (the critic's).
        let net = StackedMlp::new(&varmap, "q", 2, [5, 16, 16, 1], &mut rng).unwrap();
        let x = Tensor::randn(0f32, 1.0, (2, 7, 5), &dev).unwrap();
        let y = Tensor::rand(0f32, 1.0, (7, 1), &dev).unwrap();
        let (loss, grads) = net.sigmoid_mse_grads(&x, &y).unwrap();
        let q = candle_nn::ops::sigmoid(&reference_forward(&net, &x)).unwrap();
        let auto_loss = q
            .broadcast_sub(&y)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .affine(1.0 / 7.0, 0.0)
            .unwrap();
        let store = auto_loss.backward().unwrap();
        assert!(
            (loss.to_scalar::<f32>().unwrap() - auto_loss.to_scalar::<f32>().unwrap()).abs() < 1e-5
        );
        for (g, v) in grads.iter().zip(net.vars()) {
            let diff = (g - store.get(&v).unwrap())
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(diff < 1e-5, "critic gradient differs by {diff}");
        }
    }
}
