//! The risk critic: twin Q networks with sigmoid outputs trained with the reference's success backup.

use super::adam::Adam;
use super::ensemble::EnsemblePolicy;
use super::kernels;
use super::mlp::StackedMlp;
use super::{check_len, ModelError, Result};
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rand::rngs::StdRng;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Transitions drawn ahead of the critic's steps (see [`TwinCritic::train`]).
const PICKS_AHEAD: usize = 1 << 20;

/// Architecture and optimiser of the critic.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriticConfig {
    /// Width of both hidden layers (reference: 256).
    pub hidden: usize,
    /// Adam learning rate (reference: 1e-3).
    pub lr: f64,
    /// Minibatch size (reference: 50).
    pub batch: usize,
    /// Minimum fraction of each batch drawn from success transitions (reference: 0.1).
    pub success_fraction: f32,
    /// Discount γ (reference: 0.9999).
    pub gamma: f32,
    /// Polyak factor of the target networks (reference: 0.995).
    pub polyak: f32,
}

impl Default for CriticConfig {
    fn default() -> Self {
        CriticConfig {
            hidden: 256,
            lr: 1e-3,
            batch: 50,
            success_fraction: 0.1,
            gamma: 0.9999,
            polyak: 0.995,
        }
    }
}

/// Transitions for the critic, all flat row-major: `obs`/`next_obs` are `N × obs_dim`, `actions`
/// `N × act_dim`; `rewards` (1 on the transition that reaches success, else 0) and `done` (0/1) are `N`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct QData {
    /// Observations s.
    pub obs: Vec<f32>,
    /// Executed actions a.
    pub actions: Vec<f32>,
    /// Rewards r ∈ {0, 1}.
    pub rewards: Vec<f32>,
    /// Next observations s'.
    pub next_obs: Vec<f32>,
    /// Terminal flags d ∈ {0, 1}.
    pub done: Vec<f32>,
}

impl QData {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether there are no transitions.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Appends one transition.
    pub fn push(&mut self, obs: &[f32], action: &[f32], reward: f32, next_obs: &[f32], done: bool) {
        self.obs.extend_from_slice(obs);
        self.actions.extend_from_slice(action);
        self.rewards.push(reward);
        self.next_obs.extend_from_slice(next_obs);
        self.done.push(if done { 1.0 } else { 0.0 });
    }
}

/// Twin Q networks `obs ⊕ act → H → H → 1` (ReLU, sigmoid output); `Q(s, a) = min(q1, q2)`: the
/// discounted probability of reaching success from (s, a) under the robot policy.
pub struct TwinCritic {
    config: CriticConfig,
    varmap: VarMap,
    net: StackedMlp,
    target: Vec<Tensor>,
    opt: Adam,
    obs_dim: usize,
    act_dim: usize,
}

impl std::fmt::Debug for TwinCritic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TwinCritic")
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.act_dim)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl TwinCritic {
    /// Fresh critic with weights drawn from `rng`; targets start equal to the online networks.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        config: CriticConfig,
        rng: &mut StdRng,
    ) -> Result<Self> {
        if config.hidden == 0 || config.batch == 0 || obs_dim == 0 || act_dim == 0 {
            return Err(ModelError::Config(format!(
                "critic needs non-zero sizes, got {config:?}"
            )));
        }
        let varmap = VarMap::new();
        let net = StackedMlp::new(
            &varmap,
            "critic",
            2,
            [obs_dim + act_dim, config.hidden, config.hidden, 1],
            rng,
        )?;
        let target = net.snapshot()?;
        let opt = Adam::new(net.vars(), config.lr);
        Ok(TwinCritic {
            config,
            varmap,
            net,
            target,
            opt,
            obs_dim,
            act_dim,
        })
    }

    fn input(&self, obs: &[f32], actions: &[f32], n: usize) -> candle_core::Result<Tensor> {
        let s = Tensor::from_slice(obs, (n, self.obs_dim), &Device::Cpu)?;
        let a = Tensor::from_slice(actions, (n, self.act_dim), &Device::Cpu)?;
        Tensor::cat(&[s, a], 1)?
            .unsqueeze(0)?
            .broadcast_as((2, n, self.obs_dim + self.act_dim))
    }

    /// `min(q1, q2)` for a batch (flat `N × obs_dim`, `N × act_dim`).
    pub fn q_batch(&self, obs: &[f32], actions: &[f32]) -> Result<Vec<f32>> {
        let n = obs.len() / self.obs_dim;
        check_len("critic observations", obs, n * self.obs_dim)?;
        check_len("critic actions", actions, n * self.act_dim)?;
        if n == 0 {
            return Ok(Vec::new());
        }
        let x = self.input(obs, actions, n)?;
        let q = candle_nn::ops::sigmoid(&self.net.forward(&x)?)?.min(0)?; // [N, 1]
        Ok(q.flatten_all()?.to_vec1()?)
    }

    /// `min(q1, q2)` at one state-action pair.
    pub fn q(&self, obs: &[f32], action: &[f32]) -> Result<f32> {
        check_len("critic observation", obs, self.obs_dim)?;
        check_len("critic action", action, self.act_dim)?;
        Ok(self.q_batch(obs, action)?[0])
    }

    /// `steps` gradient steps on `data` with target `y = r + γ(1 − d)·min(q1ᵗ, q2ᵗ)(s', π̄(s'))`
    /// (MSE on both critics), batches with at least `success_fraction` success transitions when any
    /// exist, Polyak-averaged targets. π̄(s') is evaluated once for all of `data` with `policy`.
    /// Returns the loss of every step.
    pub fn train(
        &mut self,
        data: &QData,
        policy: &EnsemblePolicy,
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Vec<f32>> {
        let n = data.len();
        if n == 0 {
            return Err(ModelError::Empty("critic"));
        }
        check_len("critic data observations", &data.obs, n * self.obs_dim)?;
        check_len(
            "critic data next observations",
            &data.next_obs,
            n * self.obs_dim,
        )?;
        check_len("critic data actions", &data.actions, n * self.act_dim)?;
        check_len("critic data done flags", &data.done, n)?;
        let success: Vec<usize> = (0..n).filter(|&i| data.rewards[i] > 0.5).collect();
        let b = self.config.batch;
        let n_succ = if success.is_empty() {
            0
        } else {
            ((b as f32 * self.config.success_fraction).ceil() as usize).min(b)
        };
        // The batches' transitions are drawn a block of steps ahead, in the order the steps use
        // them (the generator serves nothing else here), so that π̄(s') is computed only for the
        // transitions some batch uses, each once: a batched prediction equals the row-by-row one
        // bit for bit, so the targets are those of predicting every s' of `data`. The block
        // bounds the memory of the draws (about 2^20 of them) whatever `steps` and the batch are.
        let block = (PICKS_AHEAD / b).max(1);
        let mut next_act = vec![0f32; n * self.act_dim];
        let mut predicted = vec![false; n];
        let mut picks = Vec::with_capacity(block.min(steps) * b);
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut s = vec![0f32; b * od];
        let mut a = vec![0f32; b * ad];
        let mut s2 = vec![0f32; b * od];
        let mut a2 = vec![0f32; b * ad];
        let mut r = vec![0f32; b];
        let mut d = vec![0f32; b];
        let mut losses = Vec::with_capacity(steps);
        let gamma = self.config.gamma as f64;
        let polyak = self.config.polyak as f64;
        for step in 0..steps {
            if step % block == 0 {
                picks.clear();
                for slot in 0..block.min(steps - step) * b {
                    picks.push(if slot % b < n_succ {
                        success[rng.random_range(0..success.len())]
                    } else {
                        rng.random_range(0..n)
                    });
                }
                self.predict_next(data, policy, &picks, &mut predicted, &mut next_act)?;
            }
            let batch = &picks[(step % block) * b..(step % block + 1) * b];
            for (j, &i) in batch.iter().enumerate() {
                s[j * od..(j + 1) * od].copy_from_slice(&data.obs[i * od..(i + 1) * od]);
                s2[j * od..(j + 1) * od].copy_from_slice(&data.next_obs[i * od..(i + 1) * od]);
                a[j * ad..(j + 1) * ad].copy_from_slice(&data.actions[i * ad..(i + 1) * ad]);
                a2[j * ad..(j + 1) * ad].copy_from_slice(&next_act[i * ad..(i + 1) * ad]);
                r[j] = data.rewards[i];
                d[j] = data.done[i];
            }
            let x2 = self.input(&s2, &a2, b)?;
            let q_next =
                candle_nn::ops::sigmoid(&StackedMlp::forward_with(&self.target, &x2)?)?.min(0)?; // [B,1]
            let r_t = Tensor::from_slice(&r, (b, 1), &Device::Cpu)?;
            let not_done = Tensor::from_slice(&d, (b, 1), &Device::Cpu)?.affine(-1.0, 1.0)?;
            let y = (r_t + (not_done * q_next)?.affine(gamma, 0.0)?)?.detach();
            let x = self.input(&s, &a, b)?;
            // Σ over both critics of the batch-mean squared error; hand-written backward.
            let (loss, grads) = self.net.sigmoid_mse_grads(&x, &y)?;
            let grads: Vec<Option<Tensor>> = grads.into_iter().map(Some).collect();
            self.opt.step_with(&grads)?;
            losses.push(loss.to_scalar::<f32>()?);
            for (t, l) in self.target.iter().zip(self.net.vars()) {
                kernels::polyak_update(t, l.as_tensor(), polyak)?;
            }
        }
        Ok(losses)
    }

    /// Fills `next_act` (flat `N × act_dim`, in the rows of `data`) with π̄(s') for the
    /// transitions of `picks` not yet `predicted`, in chunks of at most 4,096 rows.
    fn predict_next(
        &self,
        data: &QData,
        policy: &EnsemblePolicy,
        picks: &[usize],
        predicted: &mut [bool],
        next_act: &mut [f32],
    ) -> Result<()> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut rows = Vec::new();
        for &i in picks {
            if !predicted[i] {
                predicted[i] = true;
                rows.push(i);
            }
        }
        rows.sort_unstable();
        let mut obs = Vec::with_capacity(rows.len().min(4096) * od);
        for chunk in rows.chunks(4096) {
            obs.clear();
            for &i in chunk {
                obs.extend_from_slice(&data.next_obs[i * od..(i + 1) * od]);
            }
            let mean = policy.predict(&obs)?.mean;
            for (k, &i) in chunk.iter().enumerate() {
                next_act[i * ad..(i + 1) * ad].copy_from_slice(&mean[k * ad..(k + 1) * ad]);
            }
        }
        Ok(())
    }

    /// An independent copy with the current online and target weights and a fresh optimiser (the
    /// same [`TwinCritic::q`] answers; training either leaves the other as it is): for acting on
    /// one thread while another trains.
    pub fn snapshot(&self) -> Result<Self> {
        let varmap = VarMap::new();
        let net = self.net.copy_into(&varmap, "critic")?;
        let target = self
            .target
            .iter()
            .map(Tensor::copy)
            .collect::<candle_core::Result<Vec<_>>>()?;
        let opt = Adam::new(net.vars(), self.config.lr);
        Ok(TwinCritic {
            config: self.config,
            varmap,
            net,
            target,
            opt,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
        })
    }

    /// Saves the online weights as safetensors.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        self.varmap.save(path)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::EnsembleConfig;
    use rand::SeedableRng;

    #[test]
    fn targets_of_the_picked_transitions_equal_those_of_predicting_every_transition() {
        // `train` predicts π̄(s') only for the transitions its batches use; the old code
        // predicted all of them in chunks of 4,096 rows. Over more than one chunk, the picked
        // rows must get the same bits.
        let (od, ad, n) = (22usize, 4usize, 5000usize);
        let mut rng = StdRng::seed_from_u64(21);
        let config = EnsembleConfig {
            hidden: 32,
            ..EnsembleConfig::default()
        };
        let policy = EnsemblePolicy::new(od, ad, &[-1.0; 4], &[1.0; 4], config, &mut rng).unwrap();
        let critic = TwinCritic::new(od, ad, CriticConfig::default(), &mut rng).unwrap();
        let mut data = QData::default();
        for i in 0..n {
            let s: Vec<f32> = (0..od).map(|_| rng.random_range(-2.0..2.0)).collect();
            let s2: Vec<f32> = (0..od).map(|_| rng.random_range(-2.0..2.0)).collect();
            data.push(&s, &[0.0; 4], (i % 97 == 0) as u8 as f32, &s2, i % 50 == 49);
        }
        let mut all = Vec::with_capacity(n * ad);
        for start in (0..n).step_by(4096) {
            let end = (start + 4096).min(n);
            all.extend(
                policy
                    .predict(&data.next_obs[start * od..end * od])
                    .unwrap()
                    .mean,
            );
        }
        let picks: Vec<usize> = (0..3000).map(|_| rng.random_range(0..n)).collect();
        let mut picked = vec![0f32; n * ad];
        let mut predicted = vec![false; n];
        // In two blocks, as `train` draws them: the second predicts only rows the first did not.
        for half in picks.chunks(1500) {
            critic
                .predict_next(&data, &policy, half, &mut predicted, &mut picked)
                .unwrap();
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for &i in &picks {
            assert_eq!(
                bits(&picked[i * ad..(i + 1) * ad]),
                bits(&all[i * ad..(i + 1) * ad]),
                "row {i}"
            );
        }
        assert!(
            picks.iter().any(|&i| i >= 4096),
            "the picks span both chunks"
        );
    }
}
