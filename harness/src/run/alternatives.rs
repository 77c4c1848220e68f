//! The alternatives to the filter that a user with noisy labels would try first (docs/method.md,
//! "The alternatives"). Each is ThriftyDAgger with one change to what the learner does with the
//! online human labels, and each has one threshold (a [`Settings`](super::Settings) field):
//!
//! | method | what changes | threshold |
//! |---|---|---|
//! | `huber` | the online labels' BC loss is the Huber function of the action error's norm | `huber_delta` δ |
//! | `small-loss` | at each update the fraction q of online labels with the highest loss under the current policy is left out of that update | `small_loss_fraction` q |
//! | `ensemble-weight` | at each update each online label is weighted by the share of ensemble members within r of it | `ensemble_weight_radius` r |
//! | `idm-relabel` | each online label is replaced by an inverse-dynamics model's action for the observed transition when they differ by more than τ | `idm_relabel_tau` τ |
//!
//! Demonstrations are trained on as by ThriftyDAgger in every method: like the filter and the
//! oracle, the alternatives act on the online labels only.

use super::buffers::HumanBuffer;
use super::rollout::Rollout;
use crate::models::{EnsembleConfig, EnsemblePolicy, ModelError, RowLoss};
use rand::rngs::StdRng;

/// The keep mask of small-loss selection: of `losses` (one per label), exactly
/// ⌊`fraction` · n⌋ labels with the highest loss are dropped (`false`), ties broken towards the
/// later label; the rest are kept. `fraction` is clamped to [0, 1]; a NaN loss counts as the
/// highest.
pub fn small_loss_keep(losses: &[f32], fraction: f32) -> Vec<bool> {
    let n = losses.len();
    let k = ((fraction.clamp(0.0, 1.0) as f64) * n as f64).floor() as usize;
    let mut order: Vec<usize> = (0..n).collect();
    // Highest loss first; among equal losses the later label first.
    order.sort_by(|&i, &j| {
        let (a, b) = (losses[i], losses[j]);
        let key = |v: f32| if v.is_nan() { f32::INFINITY } else { v };
        key(b).total_cmp(&key(a)).then(j.cmp(&i))
    });
    let mut keep = vec![true; n];
    for &i in order.iter().take(k) {
        keep[i] = false;
    }
    keep
}

/// The ensemble-weight weights: for label i (`labels`, flat `N × a_dim`), the share of the `m`
/// members (`members`, flat `M × N × a_dim`, member-major as
/// [`EnsemblePolicy::member_actions`]) whose action is within Euclidean distance `radius` of it.
pub fn vote_weights(
    members: &[f32],
    labels: &[f32],
    m: usize,
    a_dim: usize,
    radius: f32,
) -> Vec<f32> {
    let n = labels.len().checked_div(a_dim).unwrap_or(0);
    (0..n)
        .map(|i| {
            let label = &labels[i * a_dim..(i + 1) * a_dim];
            let agree = (0..m)
                .filter(|&k| {
                    let row = (k * n + i) * a_dim;
                    let d2: f32 = members[row..row + a_dim]
                        .iter()
                        .zip(label)
                        .map(|(p, l)| (p - l) * (p - l))
                        .sum();
                    d2.sqrt() <= radius
                })
                .count();
            agree as f32 / m.max(1) as f32
        })
        .collect()
}

/// Squared distance of each label to the policy's mean action: the small-loss criterion.
pub(crate) fn policy_losses(
    policy: &EnsemblePolicy,
    obs: &[f32],
    labels: &[f32],
    a_dim: usize,
) -> Result<Vec<f32>, ModelError> {
    if obs.is_empty() {
        return Ok(Vec::new());
    }
    let mean = policy.predict(obs)?.mean;
    Ok(mean
        .chunks(a_dim)
        .zip(labels.chunks(a_dim))
        .map(|(p, l)| p.iter().zip(l).map(|(p, l)| (p - l) * (p - l)).sum())
        .collect())
}

/// What one update of an alternative did to the online labels, split by whether the raw label
/// was corrupted: the mean effective weight (1 kept / 0 dropped for `small-loss`; the vote share
/// for `ensemble-weight`; `huber`'s gradient factor min(1, δ/‖π̄(s) − a‖) under the policy before
/// the update).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct UpdateWeights {
    /// Online labels in the update.
    pub online_labels: u64,
    /// Of those, labels whose raw action differed from the clean one.
    pub corrupted: u64,
    /// Mean weight of the clean labels (`None`: there were none).
    pub weight_clean: Option<f64>,
    /// Mean weight of the corrupted labels (`None`: there were none).
    pub weight_corrupted: Option<f64>,
}

impl UpdateWeights {
    pub(crate) fn new(weights: &[f32], corrupted: &[bool]) -> Self {
        let (mut sc, mut nc, mut sn, mut nn) = (0f64, 0u64, 0f64, 0u64);
        for (&w, &bad) in weights.iter().zip(corrupted) {
            if bad {
                sn += f64::from(w);
                nn += 1;
            } else {
                sc += f64::from(w);
                nc += 1;
            }
        }
        let mean = |s: f64, n: u64| (n > 0).then(|| s / n as f64);
        UpdateWeights {
            online_labels: nc + nn,
            corrupted: nn,
            weight_clean: mean(sc, nc),
            weight_corrupted: mean(sn, nn),
        }
    }
}

/// The training set of one retraining of an alternative: the rows of the human buffer to train
/// on and their per-row loss (`None`: ThriftyDAgger's plain loss on every row), with what the
/// update did to the online labels.
pub(crate) struct UpdatePlan {
    pub(crate) obs: Vec<f32>,
    pub(crate) labels: Vec<f32>,
    pub(crate) rows: Option<RowLoss>,
    pub(crate) weights: UpdateWeights,
}

/// Which alternative, with its threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Update {
    Huber(f32),
    SmallLoss(f32),
    EnsembleWeight(f32),
}

impl Update {
    /// The training set of the next retraining under the current `policy`.
    pub(crate) fn plan(
        self,
        policy: &EnsemblePolicy,
        human: &HumanBuffer,
        (s_dim, a_dim): (usize, usize),
    ) -> Result<UpdatePlan, ModelError> {
        let n = human.len();
        let online: Vec<usize> = (0..n).filter(|&i| human.online[i]).collect();
        let (o_obs, o_labels) = human.gather(&online, s_dim, a_dim);
        let corrupted: Vec<bool> = online
            .iter()
            .map(|&i| {
                human.labels[i * a_dim..(i + 1) * a_dim] != human.clean[i * a_dim..(i + 1) * a_dim]
            })
            .collect();
        let per_row = |online_value: &[f32], rest: f32| -> Vec<f32> {
            let mut v = vec![rest; n];
            for (&i, &w) in online.iter().zip(online_value) {
                v[i] = w;
            }
            v
        };
        Ok(match self {
            Update::Huber(delta) => {
                let losses = policy_losses(policy, &o_obs, &o_labels, a_dim)?;
                let factor: Vec<f32> = losses.iter().map(|l| (delta / l.sqrt()).min(1.0)).collect();
                let d = per_row(&vec![delta; online.len()], f32::INFINITY);
                UpdatePlan {
                    obs: human.obs.clone(),
                    labels: human.labels.clone(),
                    rows: Some(RowLoss {
                        weight: vec![1.0; n],
                        delta: d,
                    }),
                    weights: UpdateWeights::new(&factor, &corrupted),
                }
            }
            Update::SmallLoss(q) => {
                let losses = policy_losses(policy, &o_obs, &o_labels, a_dim)?;
                let keep_online = small_loss_keep(&losses, q);
                let mut keep = vec![true; n];
                for (&i, &k) in online.iter().zip(&keep_online) {
                    keep[i] = k;
                }
                let idx: Vec<usize> = (0..n).filter(|&i| keep[i]).collect();
                let (obs, labels) = human.gather(&idx, s_dim, a_dim);
                let w: Vec<f32> = keep_online
                    .iter()
                    .map(|&k| f32::from(u8::from(k)))
                    .collect();
                UpdatePlan {
                    obs,
                    labels,
                    rows: None,
                    weights: UpdateWeights::new(&w, &corrupted),
                }
            }
            Update::EnsembleWeight(radius) => {
                let w = if online.is_empty() {
                    Vec::new()
                } else {
                    let members = policy.member_actions(&o_obs)?;
                    vote_weights(&members, &o_labels, policy.config().members, a_dim, radius)
                };
                UpdatePlan {
                    obs: human.obs.clone(),
                    labels: human.labels.clone(),
                    rows: Some(RowLoss {
                        weight: per_row(&w, 1.0),
                        delta: vec![f32::INFINITY; n],
                    }),
                    weights: UpdateWeights::new(&w, &corrupted),
                }
            }
        })
    }
}

/// `idm-relabel`'s inverse-dynamics model: an MLP from (o, o′ − o), both standardised by the
/// statistics of its first training set, to the action that took o to o′, trained by BC on the
/// steps whose executed actions are known exactly: the bootstrap demonstrations' and the robot's
/// own autonomous steps (robot-mode steps of online episodes and the robot-only evaluation
/// rollouts).
pub struct InverseDynamics {
    net: EnsemblePolicy,
    s_dim: usize,
    a_dim: usize,
    inputs: Vec<f32>,
    actions: Vec<f32>,
    /// Per-feature (mean, 1/sd) of the inputs, fixed at the first training.
    norm: Option<(Vec<f32>, Vec<f32>)>,
    /// `auto`'s transition check: a forward model (o, a) → o′ − o on the same transitions, both
    /// observation parts standardised as the inputs, with its training generator.
    forward: Option<(EnsemblePolicy, StdRng)>,
}

/// The forward model's standardised output bound (its tanh's scale).
const FORWARD_BOUND: f32 = 8.0;

impl std::fmt::Debug for InverseDynamics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InverseDynamics")
            .field("transitions", &self.len())
            .finish_non_exhaustive()
    }
}

impl InverseDynamics {
    /// An untrained model for observations of `s_dim` and actions of `a_dim` within
    /// `[low, high]`: one MLP of the ensemble's width and optimiser.
    pub fn new(
        s_dim: usize,
        a_dim: usize,
        (low, high): (&[f32], &[f32]),
        ensemble: EnsembleConfig,
        rng: &mut StdRng,
    ) -> Result<Self, ModelError> {
        let config = EnsembleConfig {
            members: 1,
            ..ensemble
        };
        Ok(InverseDynamics {
            net: EnsemblePolicy::new(2 * s_dim, a_dim, low, high, config, rng)?,
            s_dim,
            a_dim,
            inputs: Vec::new(),
            actions: Vec::new(),
            norm: None,
            forward: None,
        })
    }

    /// Also fits a forward model (o, a) → o′ − o on the same transitions (initialised from
    /// `init`, trained with `train`'s draws), for [`InverseDynamics::forward_errors`].
    pub fn with_forward(
        mut self,
        ensemble: EnsembleConfig,
        init: &mut StdRng,
        train: StdRng,
    ) -> Result<Self, ModelError> {
        let config = EnsembleConfig {
            members: 1,
            ..ensemble
        };
        let bound = vec![FORWARD_BOUND; self.s_dim];
        let low: Vec<f32> = bound.iter().map(|b| -b).collect();
        self.forward = Some((
            EnsemblePolicy::new(
                self.s_dim + self.a_dim,
                self.s_dim,
                &low,
                &bound,
                config,
                init,
            )?,
            train,
        ));
        Ok(self)
    }

    /// Transitions collected.
    pub fn len(&self) -> usize {
        self.actions.len() / self.a_dim.max(1)
    }

    /// Whether no transition was collected.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn features(&self, o: &[f32], next: &[f32]) -> Vec<f32> {
        o.iter()
            .copied()
            .chain(next.iter().zip(o).map(|(n, o)| n - o))
            .collect()
    }

    /// Adds one transition o → o′ under the exactly known `action`.
    pub fn push(&mut self, o: &[f32], next: &[f32], action: &[f32]) {
        let f = self.features(o, next);
        self.inputs.extend(f);
        self.actions.extend_from_slice(action);
    }

    /// Adds the robot-controlled steps of a rollout (every step of a robot-only one).
    pub fn push_robot_steps(&mut self, r: &Rollout) {
        self.push_steps(r, false);
    }

    /// Adds every step of a bootstrap demonstration: its executed action is the label that ran
    /// (demos execute their labels under either semantics), so it too is known exactly. These are
    /// the only transitions of expert-like actions in expert-visited states the model sees;
    /// trained on robot steps alone it relabelled Panda's online labels 5× worse than the noise
    /// (docs/notebook/2026-12-25-human-noise.md).
    pub fn push_demo(&mut self, r: &Rollout) {
        self.push_steps(r, true);
    }

    fn push_steps(&mut self, r: &Rollout, expert_too: bool) {
        let (s, a) = (self.s_dim, self.a_dim);
        for t in 0..r.len() {
            if !expert_too && r.expert.get(t).copied().unwrap_or(false) {
                continue;
            }
            let (o, next) = (
                &r.pobs[t * s..(t + 1) * s],
                &r.pobs[(t + 1) * s..(t + 2) * s],
            );
            let f = self.features(o, next);
            self.inputs.extend(f);
            self.actions
                .extend_from_slice(&r.executed[t * a..(t + 1) * a]);
        }
    }

    /// `steps` BC steps on every transition collected so far (warm start).
    pub fn train(&mut self, steps: usize, rng: &mut StdRng) -> Result<(), ModelError> {
        if self.is_empty() || steps == 0 {
            return Ok(());
        }
        let w = 2 * self.s_dim;
        let norm = self.norm.get_or_insert_with(|| {
            let n = (self.inputs.len() / w) as f64;
            let mut mean = vec![0f64; w];
            let mut sq = vec![0f64; w];
            for row in self.inputs.chunks(w) {
                for (j, v) in row.iter().enumerate() {
                    mean[j] += f64::from(*v);
                    sq[j] += f64::from(*v).powi(2);
                }
            }
            let mu: Vec<f32> = mean.iter().map(|m| (m / n) as f32).collect();
            let inv: Vec<f32> = mean
                .iter()
                .zip(&sq)
                .map(|(m, s)| {
                    let var = (s / n - (m / n).powi(2)).max(0.0);
                    if var > 1e-12 {
                        (1.0 / var.sqrt()) as f32
                    } else {
                        1.0
                    }
                })
                .collect();
            (mu, inv)
        });
        let x: Vec<f32> = standardise(&self.inputs, norm);
        self.net.train(&x, &self.actions, steps, rng)?;
        if let Some((net, r)) = self.forward.as_mut() {
            let (fx, fy) = forward_rows(&x, &self.actions, (self.s_dim, self.a_dim));
            net.train(&fx, &fy, steps, r)?;
        }
        Ok(())
    }

    /// The forward model's error for each transition `(o[i], next[i])` (flat `N × s_dim` each)
    /// under each of `actions` (every set flat `N × a_dim`): the Euclidean norm of the
    /// standardised observed o′ − o minus the model's prediction from (o, a), divided by √s_dim;
    /// one vector per action set. `None` without a forward model or before the first training.
    pub fn forward_errors(
        &self,
        o: &[f32],
        next: &[f32],
        actions: &[&[f32]],
    ) -> Result<Option<Vec<Vec<f32>>>, ModelError> {
        let (Some(norm), Some((net, _))) = (&self.norm, &self.forward) else {
            return Ok(None);
        };
        let s = self.s_dim;
        let f: Vec<f32> = o
            .chunks(s)
            .zip(next.chunks(s))
            .flat_map(|(o, n)| self.features(o, n))
            .collect();
        let z = standardise(&f, norm);
        let scale = (s as f32).sqrt();
        let mut out = Vec::with_capacity(actions.len());
        for set in actions {
            if o.is_empty() {
                out.push(Vec::new());
                continue;
            }
            let (x, observed) = forward_rows(&z, set, (s, self.a_dim));
            let guess = net.predict(&x)?.mean;
            out.push(
                observed
                    .chunks(s)
                    .zip(guess.chunks(s))
                    .map(|(v, g)| {
                        v.iter()
                            .zip(g)
                            .map(|(v, p)| (v - p) * (v - p))
                            .sum::<f32>()
                            .sqrt()
                            / scale
                    })
                    .collect(),
            );
        }
        Ok(Some(out))
    }

    /// The model's action for each transition `(o[i], next[i])` (flat `N × s_dim` each); `None`
    /// before the first training.
    pub fn predict(&self, o: &[f32], next: &[f32]) -> Result<Option<Vec<f32>>, ModelError> {
        let Some(norm) = &self.norm else {
            return Ok(None);
        };
        if o.is_empty() {
            return Ok(Some(Vec::new()));
        }
        let s = self.s_dim;
        let f: Vec<f32> = o
            .chunks(s)
            .zip(next.chunks(s))
            .flat_map(|(o, n)| self.features(o, n))
            .collect();
        Ok(Some(self.net.predict(&standardise(&f, norm))?.mean))
    }
}

/// The forward model's rows from standardised transition features `z` (rows (o, o′ − o)) and
/// `actions`: its inputs (o, a) and its targets o′ − o clamped to ±[`FORWARD_BOUND`].
fn forward_rows(z: &[f32], actions: &[f32], (s, a): (usize, usize)) -> (Vec<f32>, Vec<f32>) {
    let mut x = Vec::with_capacity(z.len() / 2 + actions.len());
    let mut y = Vec::with_capacity(z.len() / 2);
    for (row, act) in z.chunks(2 * s).zip(actions.chunks(a)) {
        x.extend_from_slice(&row[..s]);
        x.extend_from_slice(act);
        y.extend(
            row[s..]
                .iter()
                .map(|v| v.clamp(-FORWARD_BOUND, FORWARD_BOUND)),
        );
    }
    (x, y)
}

/// Clamps every row of `rows` (`low.len()` values each) to `[low, high]`.
pub(crate) fn clip_rows(rows: &mut [f32], (low, high): (&[f32], &[f32])) {
    for row in rows.chunks_mut(low.len().max(1)) {
        for (v, (lo, hi)) in row.iter_mut().zip(low.iter().zip(high)) {
            *v = v.clamp(*lo, *hi);
        }
    }
}

fn standardise(x: &[f32], (mean, inv): &(Vec<f32>, Vec<f32>)) -> Vec<f32> {
    let w = mean.len();
    x.chunks(w)
        .flat_map(|row| row.iter().zip(mean).zip(inv).map(|((v, m), i)| (v - m) * i))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_inverse_dynamics_model_learns_from_demos_and_the_robots_own_steps() {
        // A two-step episode, the first step the expert's: a demo adds both steps (its executed
        // actions are known), a switching episode only the robot's.
        let r = Rollout {
            pobs: vec![0.0, 1.0, 2.0],
            executed: vec![0.5, -0.5],
            expert: vec![true, false],
            rewards: vec![0.0; 2],
            ..Rollout::default()
        };
        let new = || {
            InverseDynamics::new(
                1,
                1,
                (&[-1.0], &[1.0]),
                EnsembleConfig::default(),
                &mut StdRng::seed_from_u64(0),
            )
            .unwrap()
        };
        let mut demo = new();
        demo.push_demo(&r);
        assert_eq!(demo.len(), 2);
        assert_eq!(demo.actions, [0.5, -0.5]);
        assert_eq!(demo.inputs, [0.0, 1.0, 1.0, 1.0]);
        let mut robot = new();
        robot.push_robot_steps(&r);
        assert_eq!(robot.actions, [-0.5]);
    }
}
