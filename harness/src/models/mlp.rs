//! A stack of independent two-hidden-layer MLPs evaluated with batched matrix products.

use super::init;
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
            vars.push(init::uniform(varmap, &format!("{prefix}.{name}"), &shape, init::linear_bound(fan_in), rng)?);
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

    /// The trainable variables.
    pub(crate) fn vars(&self) -> Vec<Var> {
        self.vars.clone()
    }

    /// Detached copies of the current weights (for Polyak-averaged targets).
    pub(crate) fn snapshot(&self) -> candle_core::Result<Vec<Tensor>> {
        self.vars.iter().map(|v| v.as_tensor().detach().copy()).collect()
    }

    /// Forward pass with the given weights: `x: [M, B, in]` → pre-activation output `[M, B, out]`.
    pub(crate) fn forward_with(weights: &[Tensor], x: &Tensor) -> candle_core::Result<Tensor> {
        let h = x.matmul(&weights[0])?.broadcast_add(&weights[1])?.relu()?;
        let h = h.matmul(&weights[2])?.broadcast_add(&weights[3])?.relu()?;
        h.matmul(&weights[4])?.broadcast_add(&weights[5])
    }

    /// Forward pass with the live weights.
    pub(crate) fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let w: Vec<Tensor> = self.vars.iter().map(|v| v.as_tensor().clone()).collect();
        Self::forward_with(&w, x)
    }

    /// Forward and hand-written backward pass for a tanh output head scaled by `scale`, offset by
    /// `offset` (both `[1, 1, out]`) and the loss Σ (y − target)² / `batch`, where `x: [M, B, in]`,
    /// `target: [M, B, out]`. Returns the loss and the gradients of the six weights (in variable
    /// order). Equivalent to autograd on the same graph (tested) but skips the input gradient and the
    /// graph bookkeeping, which halves the step time on one core.
    pub(crate) fn tanh_mse_grads(
        &self,
        x: &Tensor,
        target: &Tensor,
        scale: &Tensor,
        offset: &Tensor,
    ) -> candle_core::Result<(Tensor, Vec<Tensor>)> {
        let w: Vec<Tensor> = self.vars.iter().map(|v| v.as_tensor().detach()).collect();
        let b = x.dim(1)? as f64;
        let h1 = x.matmul(&w[0])?.broadcast_add(&w[1])?.relu()?;
        let h2 = h1.matmul(&w[2])?.broadcast_add(&w[3])?.relu()?;
        let th = h2.matmul(&w[4])?.broadcast_add(&w[5])?.tanh()?;
        let y = th.broadcast_mul(scale)?.broadcast_add(offset)?;
        let err = (y - target)?;
        let loss = err.sqr()?.sum_all()?.affine(1.0 / b, 0.0)?;
        let dy = err.affine(2.0 / b, 0.0)?;
        let dz3 = dy.broadcast_mul(scale)?.mul(&th.sqr()?.affine(-1.0, 1.0)?)?;
        let dw3 = h2.t()?.matmul(&dz3)?;
        let db3 = dz3.sum_keepdim(1)?;
        let dh2 = dz3.matmul(&w[4].t()?)?;
        let dz2 = dh2.mul(&h2.gt(0f32)?.to_dtype(candle_core::DType::F32)?)?;
        let dw2 = h1.t()?.matmul(&dz2)?;
        let db2 = dz2.sum_keepdim(1)?;
        let dh1 = dz2.matmul(&w[2].t()?)?;
        let dz1 = dh1.mul(&h1.gt(0f32)?.to_dtype(candle_core::DType::F32)?)?;
        let dw1 = x.t()?.matmul(&dz1)?;
        let db1 = dz1.sum_keepdim(1)?;
        Ok((loss, vec![dw1, db1, dw2, db2, dw3, db3]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use rand::SeedableRng;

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
        let y = net.forward(&x).unwrap().tanh().unwrap().broadcast_mul(&scale).unwrap().broadcast_add(&offset).unwrap();
        let auto_loss = (y - &t).unwrap().sqr().unwrap().sum_all().unwrap().affine(1.0 / 7.0, 0.0).unwrap();
        let store = auto_loss.backward().unwrap();
        let (a, b) = (loss.to_scalar::<f32>().unwrap(), auto_loss.to_scalar::<f32>().unwrap());
        assert!((a - b).abs() < 1e-5, "loss {a} vs {b}");
        for (g, v) in grads.iter().zip(net.vars()) {
            let auto = store.get(&v).unwrap();
            let diff = (g - auto).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(diff < 1e-5, "gradient differs by {diff}");
        }
    }
}
