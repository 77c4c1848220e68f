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
}
