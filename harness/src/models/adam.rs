//! A fused Adam optimiser: Candle's `AdamW` runs a dozen tensor ops per variable per step, which
//! dominates the step time of these small networks on one CPU core; this one updates every
//! parameter in a single pass over plain slices. Same algorithm (Kingma & Ba), no weight decay.

use super::kernels::{self, AdamHyper};
use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

/// Adam state for a fixed list of variables.
pub(crate) struct Adam {
    vars: Vec<Var>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    t: i32,
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
}

impl Adam {
    /// Adam with β = (0.9, 0.999), ε = 1e-8.
    pub(crate) fn new(vars: Vec<Var>, lr: f64) -> Self {
        let m = vars.iter().map(|v| vec![0.0; v.elem_count()]).collect();
        let v = vars.iter().map(|v| vec![0.0; v.elem_count()]).collect();
        Adam {
            vars,
            m,
            v,
            t: 0,
            lr: lr as f32,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// One step from the gradients of `loss`.
    pub(crate) fn backward_step(&mut self, loss: &Tensor) -> candle_core::Result<()> {
        let grads = loss.backward()?;
        self.step(&grads)
    }

    /// One step from an autograd gradient store.
    pub(crate) fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
        let g: Vec<Option<Tensor>> = self.vars.iter().map(|v| grads.get(v).cloned()).collect();
        self.step_with(&g)
    }

    /// One step from gradients given in the order of the variables (`None` = no gradient). Each
    /// parameter is updated in place in the variable's storage ([`kernels::adam_update`]).
    pub(crate) fn step_with(&mut self, grads: &[Option<Tensor>]) -> candle_core::Result<()> {
        self.t += 1;
        let hyper = AdamHyper {
            lr: self.lr,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            c1: 1.0 / (1.0 - self.beta1.powi(self.t)),
            c2: 1.0 / (1.0 - self.beta2.powi(self.t)),
        };
        for (k, var) in self.vars.iter().enumerate() {
            let Some(Some(g)) = grads.get(k) else {
                continue;
            };
            kernels::adam_update(var.as_tensor(), g, &mut self.m[k], &mut self.v[k], hyper)?;
        }
        Ok(())
    }
}
