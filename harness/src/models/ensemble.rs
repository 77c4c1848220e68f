//! The ThriftyDAgger policy: an ensemble of MLPs trained by behavioural cloning on bootstrap
//! resamples of the human buffer.

use super::adam::Adam;
use super::mlp::StackedMlp;
use super::{check_len, ModelError, Result};
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rand::rngs::StdRng;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Architecture and optimiser of the ensemble.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleConfig {
    /// Number of members (reference: 5).
    pub members: usize,
    /// Width of both hidden layers (reference: 256).
    pub hidden: usize,
    /// Adam learning rate (reference: 1e-3).
    pub lr: f64,
    /// Minibatch size per member (reference: 100).
    pub batch: usize,
}

impl Default for EnsembleConfig {
    fn default() -> Self {
        EnsembleConfig {
            members: 5,
            hidden: 256,
            lr: 1e-3,
            batch: 100,
        }
    }
}

/// The ensemble's answer for a batch of observations.
#[derive(Debug, Clone, PartialEq)]
pub struct EnsembleOutput {
    /// Mean action over members, flat `N × act_dim`.
    pub mean: Vec<f32>,
    /// Novelty per observation (`N`): variance across members, averaged over action dimensions.
    pub novelty: Vec<f32>,
}

/// Per-row loss of [`EnsemblePolicy::train_robust`]: one weight (≥ 0) and one Huber threshold
/// (> 0, action units; `f32::INFINITY` for squared error) per data row.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RowLoss {
    /// Loss weight of each row.
    pub weight: Vec<f32>,
    /// Huber threshold on the norm of each row's action error.
    pub delta: Vec<f32>,
}

/// An ensemble of `obs → H → H → act` MLPs (ReLU hidden, tanh output scaled to the action bounds).
/// The robot acts with the member mean; novelty is the across-member variance averaged over action
/// dimensions (the reference's definition).
pub struct EnsemblePolicy {
    config: EnsembleConfig,
    varmap: VarMap,
    net: StackedMlp,
    obs_dim: usize,
    act_dim: usize,
    scale: Tensor,
    offset: Tensor,
}

impl std::fmt::Debug for EnsemblePolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EnsemblePolicy")
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.act_dim)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl EnsemblePolicy {
    /// A fresh ensemble with weights drawn from `rng`. `low`/`high` are the action bounds.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        low: &[f32],
        high: &[f32],
        config: EnsembleConfig,
        rng: &mut StdRng,
    ) -> Result<Self> {
        if config.members == 0
            || config.hidden == 0
            || config.batch == 0
            || obs_dim == 0
            || act_dim == 0
        {
            return Err(ModelError::Config(format!(
                "ensemble needs non-zero sizes, got {config:?}"
            )));
        }
        check_len("action lower bounds", low, act_dim)?;
        check_len("action upper bounds", high, act_dim)?;
        let varmap = VarMap::new();
        let net = StackedMlp::new(
            &varmap,
            "policy",
            config.members,
            [obs_dim, config.hidden, config.hidden, act_dim],
            rng,
        )?;
        let scale: Vec<f32> = low.iter().zip(high).map(|(l, h)| (h - l) / 2.0).collect();
        let offset: Vec<f32> = low.iter().zip(high).map(|(l, h)| (h + l) / 2.0).collect();
        Ok(EnsemblePolicy {
            config,
            varmap,
            net,
            obs_dim,
            act_dim,
            scale: Tensor::from_vec(scale, (1, 1, act_dim), &Device::Cpu)?,
            offset: Tensor::from_vec(offset, (1, 1, act_dim), &Device::Cpu)?,
        })
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// The configuration.
    pub fn config(&self) -> &EnsembleConfig {
        &self.config
    }

    /// Member outputs for `x: [M, B, obs]` → `[M, B, act]` in action units.
    fn members_forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.net
            .forward(x)?
            .tanh()?
            .broadcast_mul(&self.scale)?
            .broadcast_add(&self.offset)
    }

    /// Every member's output `[M, N, act]` (action units) on a batch of observations (flat
    /// `N × obs_dim`, N ≥ 1, finite), the batch broadcast to every member.
    fn members_on_batch(&self, obs: &[f32]) -> Result<Tensor> {
        if !obs.len().is_multiple_of(self.obs_dim) || obs.is_empty() {
            return Err(ModelError::Dim {
                what: "observation batch",
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        check_len("observation batch", obs, obs.len())?;
        let n = obs.len() / self.obs_dim;
        let m = self.config.members;
        let x = Tensor::from_slice(obs, (1, n, self.obs_dim), &Device::Cpu)?.broadcast_as((
            m,
            n,
            self.obs_dim,
        ))?;
        Ok(self.members_forward(&x)?)
    }

    /// Evaluates every member on a batch of observations (flat `N × obs_dim`).
    pub fn predict(&self, obs: &[f32]) -> Result<EnsembleOutput> {
        let out = self.members_on_batch(obs)?; // [M, N, A]
        let mean = out.mean(0)?; // [N, A]
        let var = out.broadcast_sub(&mean.unsqueeze(0)?)?.sqr()?.mean(0)?; // [N, A]
        let novelty = var.mean(1)?;
        Ok(EnsembleOutput {
            mean: mean.flatten_all()?.to_vec1()?,
            novelty: novelty.to_vec1()?,
        })
    }

    /// The robot's action (member mean) and the novelty at one observation.
    pub fn act(&self, obs: &[f32]) -> Result<(Vec<f32>, f32)> {
        check_len("observation", obs, self.obs_dim)?;
        let out = self.predict(obs)?;
        Ok((out.mean, out.novelty[0]))
    }

    /// Trains every member by BC for `steps` gradient steps: each member draws its own bootstrap
    /// resample (with replacement, size N) of the data, then minibatches uniformly from it. Loss per
    /// member: batch mean of the summed squared action error; Adam (no weight decay).
    /// Returns the mean per-member loss of every step.
    pub fn train(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Vec<f32>> {
        self.train_inner(obs, actions, None, steps, rng)
    }

    /// [`EnsemblePolicy::train`] with a weight and a Huber threshold per data row
    /// ([`RowLoss`]): the same resamples and minibatches (the same draws from `rng`), each row's
    /// loss w·h(‖e‖) with h the Huber function of threshold δ on the norm of the action error
    /// (squared error up to δ, linear beyond). Weights 1 and thresholds ∞ give `train`'s
    /// gradients.
    pub fn train_robust(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        rows: &RowLoss,
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Vec<f32>> {
        self.train_inner(obs, actions, Some(rows), steps, rng)
    }

    fn train_inner(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        rows: Option<&RowLoss>,
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Vec<f32>> {
        let n = obs.len() / self.obs_dim;
        if n == 0 {
            return Err(ModelError::Empty("behavioural cloning"));
        }
        check_len("training observations", obs, n * self.obs_dim)?;
        check_len("training actions", actions, n * self.act_dim)?;
        if let Some(r) = rows {
            check_len("row weights", &r.weight, n)?;
            if r.delta.len() != n {
                return Err(ModelError::Dim {
                    what: "row Huber thresholds",
                    expected: n,
                    got: r.delta.len(),
                });
            }
            if r.weight.iter().any(|w| *w < 0.0) || r.delta.iter().any(|d| d.is_nan() || *d <= 0.0)
            {
                return Err(ModelError::Config(
                    "row weights must be >= 0 and Huber thresholds > 0".into(),
                ));
            }
        }
        let m = self.config.members;
        let b = self.config.batch;
        let resamples: Vec<Vec<usize>> = (0..m)
            .map(|_| (0..n).map(|_| rng.random_range(0..n)).collect())
            .collect();
        let mut opt = Adam::new(self.net.vars(), self.config.lr);
        let mut losses = Vec::with_capacity(steps);
        let mut xb = vec![0f32; m * b * self.obs_dim];
        let mut yb = vec![0f32; m * b * self.act_dim];
        let (mut wb, mut db) = (vec![1f32; m * b], vec![f32::INFINITY; m * b]);
        for _ in 0..steps {
            for (k, res) in resamples.iter().enumerate() {
                for j in 0..b {
                    let i = res[rng.random_range(0..n)];
                    let row = k * b + j;
                    xb[row * self.obs_dim..(row + 1) * self.obs_dim]
                        .copy_from_slice(&obs[i * self.obs_dim..(i + 1) * self.obs_dim]);
                    yb[row * self.act_dim..(row + 1) * self.act_dim]
                        .copy_from_slice(&actions[i * self.act_dim..(i + 1) * self.act_dim]);
                    if let Some(r) = rows {
                        wb[row] = r.weight[i];
                        db[row] = r.delta[i];
                    }
                }
            }
            let x = Tensor::from_slice(&xb, (m, b, self.obs_dim), &Device::Cpu)?;
            let y = Tensor::from_slice(&yb, (m, b, self.act_dim), &Device::Cpu)?;
            // Sum over members of (batch mean of summed squared error); hand-written backward.
            let (loss, grads) = match rows {
                None => {
                    let (loss, grads) =
                        self.net.tanh_mse_grads(&x, &y, &self.scale, &self.offset)?;
                    (loss.to_scalar::<f32>()?, grads)
                }
                Some(_) => {
                    self.net
                        .tanh_robust_grads(&x, &y, &self.scale, &self.offset, (&wb, &db))?
                }
            };
            let grads: Vec<Option<Tensor>> = grads.into_iter().map(Some).collect();
            opt.step_with(&grads)?;
            losses.push(loss / m as f32);
        }
        Ok(losses)
    }

    /// Every member's action at every observation (flat `N × obs_dim`): flat `M × N × act_dim`,
    /// member-major.
    pub fn member_actions(&self, obs: &[f32]) -> Result<Vec<f32>> {
        Ok(self.members_on_batch(obs)?.flatten_all()?.to_vec1()?)
    }

    /// Mean over the data of ‖π̄(s) − a‖² (the reference's initial switch-back threshold β_R).
    pub fn mean_squared_error(&self, obs: &[f32], actions: &[f32]) -> Result<f32> {
        let n = obs.len() / self.obs_dim;
        if n == 0 {
            return Err(ModelError::Empty("mean squared error"));
        }
        check_len("actions", actions, n * self.act_dim)?;
        let mut total = 0.0f64;
        for chunk in (0..n).collect::<Vec<_>>().chunks(4096) {
            let (s, e) = (chunk[0], chunk[chunk.len() - 1] + 1);
            let out = self.predict(&obs[s * self.obs_dim..e * self.obs_dim])?;
            for (p, a) in out
                .mean
                .iter()
                .zip(&actions[s * self.act_dim..e * self.act_dim])
            {
                total += ((p - a) as f64).powi(2);
            }
        }
        Ok((total / n as f64) as f32)
    }

    /// An independent copy with the current weights (training either leaves the other as it
    /// is): for acting on one thread while another trains.
    pub fn snapshot(&self) -> Result<Self> {
        let varmap = VarMap::new();
        let net = self.net.copy_into(&varmap, "policy")?;
        Ok(EnsemblePolicy {
            config: self.config,
            varmap,
            net,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            scale: self.scale.copy()?,
            offset: self.offset.copy()?,
        })
    }

    /// Saves the weights as safetensors.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        self.varmap.save(path)?;
        Ok(())
    }

    /// Loads weights saved by [`EnsemblePolicy::save`] into this (same-shaped) ensemble.
    pub fn load(&mut self, path: impl AsRef<Path>) -> Result<()> {
        self.varmap.load(path)?;
        self.net = StackedMlp::from_varmap(&self.varmap, "policy")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_snapshot_acts_like_the_original_and_stays_put_while_the_original_trains() {
        let mut rng = StdRng::seed_from_u64(3);
        let config = EnsembleConfig {
            hidden: 16,
            ..EnsembleConfig::default()
        };
        let mut policy =
            EnsemblePolicy::new(3, 2, &[-1.0; 2], &[1.0; 2], config, &mut rng).unwrap();
        let obs = [0.3, -0.2, 0.9];
        let before = policy.act(&obs).unwrap();
        let copy = policy.snapshot().unwrap();
        assert_eq!(copy.act(&obs).unwrap(), before);
        let data: Vec<f32> = (0..30).map(|i| (i as f32 * 0.37).sin()).collect();
        policy.train(&data, &[0.5; 20], 20, &mut rng).unwrap();
        assert_ne!(
            policy.act(&obs).unwrap(),
            before,
            "training moved the original"
        );
        assert_eq!(
            copy.act(&obs).unwrap(),
            before,
            "the snapshot kept its weights"
        );
    }

    #[test]
    fn batched_prediction_equals_row_by_row_prediction_bit_for_bit() {
        for (obs_dim, act_dim) in [(22usize, 4usize), (8, 2)] {
            let mut rng = StdRng::seed_from_u64(obs_dim as u64);
            let low = vec![-1.0; act_dim];
            let high = vec![1.0; act_dim];
            let policy = EnsemblePolicy::new(
                obs_dim,
                act_dim,
                &low,
                &high,
                EnsembleConfig::default(),
                &mut rng,
            )
            .unwrap();
            for n in [1usize, 2, 3, 7, 16, 17, 50, 64, 65, 100, 1000, 4096] {
                let obs: Vec<f32> = (0..n * obs_dim)
                    .map(|_| rng.random_range(-2.0..2.0))
                    .collect();
                let batch = policy.predict(&obs).unwrap();
                for i in 0..n {
                    let one = policy
                        .predict(&obs[i * obs_dim..(i + 1) * obs_dim])
                        .unwrap();
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        bits(&one.mean),
                        bits(&batch.mean[i * act_dim..(i + 1) * act_dim]),
                        "mean n {n} row {i} obs {obs_dim}"
                    );
                    assert_eq!(
                        one.novelty[0].to_bits(),
                        batch.novelty[i].to_bits(),
                        "novelty n {n} row {i}"
                    );
                }
            }
        }
    }
}
