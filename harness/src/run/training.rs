//! Training: the bootstrap BC of iteration 0 (with the novelty hold-out and the first switching
//! thresholds), the warm-started retraining after each round, and the risk critic.

use super::alternatives::{Update, UpdateWeights};
use super::buffers::HumanBuffer;
use super::seeds::{rng, stream};
use super::settings::Settings;
use super::switching::{quantile, Thresholds};
use super::RunError;
use crate::models::{EnsemblePolicy, QData, TwinCritic};
use rand::rngs::StdRng;

/// The first policy of a run and what its training set.
pub(crate) struct Bootstrap {
    pub(crate) policy: EnsemblePolicy,
    /// Mean per-member BC loss of every bootstrap gradient step.
    pub(crate) losses: Vec<f32>,
    /// The first switching thresholds (β_H = ∞, β_R = 0 for offline methods).
    pub(crate) thresholds: Thresholds,
}

/// Trains a fresh ensemble on the bootstrap demos in `human` for `bc_initial_steps`. Online methods
/// hold out `holdout_fraction` of the transitions from this first training and set β_H = (1 − α)
/// quantile of the novelty on them and β_R = mean ‖π̄(s) − a‖² over the training part.
pub(crate) fn bootstrap_policy(
    seed: u64,
    online: bool,
    settings: &Settings,
    human: &HumanBuffer,
    (low, high): (&[f32], &[f32]),
    (s_dim, a_dim): (usize, usize),
) -> Result<Bootstrap, RunError> {
    let mut train_rng = rng(seed, stream::POLICY_TRAIN, 0);
    let mut policy = EnsemblePolicy::new(
        s_dim,
        a_dim,
        low,
        high,
        settings.ensemble,
        &mut rng(seed, stream::POLICY_INIT, 0),
    )?;
    let n0 = human.len();
    let mut holdout: Vec<usize> = Vec::new();
    let mut train_idx: Vec<usize> = (0..n0).collect();
    if online {
        let k = (settings.holdout_fraction * n0 as f32).floor() as usize;
        if k >= 1 && k < n0 {
            let mut hrng = rng(seed, stream::HOLDOUT, 0);
            rand::seq::SliceRandom::shuffle(train_idx.as_mut_slice(), &mut hrng);
            holdout = train_idx.split_off(n0 - k);
            train_idx.sort_unstable();
            holdout.sort_unstable();
        }
    }
    let (tr_obs, tr_act) = human.gather(&train_idx, s_dim, a_dim);
    let losses = policy.train(&tr_obs, &tr_act, settings.bc_initial_steps, &mut train_rng)?;

    let mut thresholds = Thresholds {
        beta_h: f32::INFINITY,
        beta_r: 0.0,
        eps_h: settings.initial_eps_h,
        eps_r: settings.initial_eps_r,
    };
    if online {
        thresholds.beta_r = policy.mean_squared_error(&tr_obs, &tr_act)?;
        let novelty_obs = if holdout.is_empty() {
            tr_obs
        } else {
            human.gather(&holdout, s_dim, a_dim).0
        };
        let nov = policy.predict(&novelty_obs)?.novelty;
        thresholds.beta_h = quantile(&nov, 1.0 - settings.target_rate).unwrap_or(f32::INFINITY);
    }
    Ok(Bootstrap {
        policy,
        losses,
        thresholds,
    })
}

/// Warm-starts the policy on the whole human buffer after round `round` (fresh bootstrap
/// resamples from the round's own generator). With an alternative's `update`, on the rows and
/// with the per-row loss it plans under the current policy ([`Update::plan`]); returns what the
/// update did to the online labels.
pub(crate) fn retrain_policy(
    policy: &mut EnsemblePolicy,
    human: &HumanBuffer,
    update: Option<Update>,
    (steps, dims): (usize, (usize, usize)),
    seed: u64,
    round: usize,
) -> Result<Option<UpdateWeights>, RunError> {
    let mut train_rng = rng(seed, stream::POLICY_TRAIN, round as u64);
    let Some(update) = update else {
        policy.train(&human.obs, &human.labels, steps, &mut train_rng)?;
        return Ok(None);
    };
    let plan = update.plan(policy, human, dims)?;
    match &plan.rows {
        None => policy.train(&plan.obs, &plan.labels, steps, &mut train_rng)?,
        Some(rows) => policy.train_robust(&plan.obs, &plan.labels, rows, steps, &mut train_rng)?,
    };
    Ok(Some(plan.weights))
}

/// The risk critic with its own training generator.
pub(crate) struct Critic {
    pub(crate) net: TwinCritic,
    rng: StdRng,
}

impl Critic {
    /// A fresh critic of run `seed`.
    pub(crate) fn new(
        seed: u64,
        settings: &Settings,
        (s_dim, a_dim): (usize, usize),
    ) -> Result<Self, RunError> {
        Ok(Critic {
            net: TwinCritic::new(
                s_dim,
                a_dim,
                settings.critic,
                &mut rng(seed, stream::CRITIC_INIT, 0),
            )?,
            rng: rng(seed, stream::CRITIC_TRAIN, 0),
        })
    }

    /// `steps` gradient steps on `data` with the policy's actions for the targets.
    pub(crate) fn train(
        &mut self,
        data: &QData,
        policy: &EnsemblePolicy,
        steps: usize,
    ) -> Result<(), RunError> {
        self.net.train(data, policy, steps, &mut self.rng)?;
        Ok(())
    }
}
