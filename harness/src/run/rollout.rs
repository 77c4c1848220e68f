//! Recorded episodes and the environment driver that records them: expert demonstrations and
//! robot-only rollouts (the ThriftyDAgger episode with switching is in [`super::switching`]).

use super::RunError;
use crate::env::{Env, Expert, Step};
use crate::models::EnsemblePolicy;
use crate::noise::{LabelInput, Noise, NoiseError, NoiseProcess, NoisyLabel};
use consistency_core::Episode;
use rand::rngs::StdRng;

/// One recorded episode: observations, executed actions (the label on expert steps), the clean
/// expert action beside every label, who was in control, rewards and the outcome.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Rollout {
    /// Full observations o_0..o_T (T + 1 rows).
    pub(crate) full_obs: Vec<Vec<f32>>,
    /// Policy observations, flat (T + 1) × S.
    pub(crate) pobs: Vec<f32>,
    /// Recorded actions, flat T × A: the label on expert steps (what reaches the buffers).
    pub(crate) actions: Vec<f32>,
    /// Executed actions, flat T × A: equal to `actions` except on expert steps under
    /// [`NoiseSemantics::Recorded`](super::NoiseSemantics::Recorded), where the clean action ran.
    pub(crate) executed: Vec<f32>,
    /// Clean expert actions, flat T × A (zeros on robot steps).
    pub(crate) clean: Vec<f32>,
    /// Whether the label at t was corrupted by noise.
    pub(crate) corrupted: Vec<bool>,
    /// Expert in control at t.
    pub(crate) expert: Vec<bool>,
    /// Rewards, T.
    pub(crate) rewards: Vec<f32>,
    /// Return.
    pub(crate) ret: f64,
    /// Episode-level success.
    pub(crate) success: bool,
    /// Ended by termination (not truncation).
    pub(crate) terminated: bool,
    /// ThriftyDAgger episodes: the policy's mean action at every step, flat T × A, as the
    /// switching rule computed it (empty for demos and robot-only rollouts).
    pub(crate) policy: Vec<f32>,
    /// ThriftyDAgger episodes: the ensemble's novelty at every step, T (empty otherwise).
    pub(crate) novelty: Vec<f32>,
}

impl Rollout {
    /// Steps T of the episode.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether the episode has no steps.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Whether the expert was in control at each step (length T).
    pub fn expert_flags(&self) -> &[bool] {
        &self.expert
    }

    /// Whether the label at each step was corrupted by noise (length T; false on robot steps).
    pub fn corrupted_flags(&self) -> &[bool] {
        &self.corrupted
    }

    /// Executed actions, flat T × A (the noisy label on expert steps).
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }

    /// Clean expert actions, flat T × A (zeros on robot steps).
    pub fn clean_actions(&self) -> &[f32] {
        &self.clean
    }

    /// Policy observations, flat (T + 1) × S.
    pub fn policy_obs(&self) -> &[f32] {
        &self.pobs
    }

    /// Undiscounted return.
    pub fn episode_return(&self) -> f64 {
        self.ret
    }

    /// Whether the episode counts as a success.
    pub fn success(&self) -> bool {
        self.success
    }

    /// Whether it ended by termination (not truncation).
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    pub(crate) fn start(&mut self, obs: Vec<f32>, s_dim: usize) -> Result<(), RunError> {
        if obs.len() < s_dim {
            return Err(RunError::Observation {
                expected: s_dim,
                got: obs.len(),
            });
        }
        self.pobs.extend_from_slice(&obs[..s_dim]);
        self.full_obs.push(obs);
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push(
        &mut self,
        action: &[f32],
        executed: &[f32],
        clean: &[f32],
        corrupted: bool,
        expert: bool,
        step: &Step,
        s_dim: usize,
    ) -> Result<(), RunError> {
        self.actions.extend_from_slice(action);
        self.executed.extend_from_slice(executed);
        self.clean.extend_from_slice(clean);
        self.corrupted.push(corrupted);
        self.expert.push(expert);
        self.rewards.push(step.reward);
        self.ret += step.reward as f64;
        self.start(step.obs.clone(), s_dim)
    }

    /// The whole episode as a core [`Episode`] (policy observations, executed actions, expert flags).
    pub(crate) fn episode(&self, id: u64, s_dim: usize, a_dim: usize) -> Result<Episode, RunError> {
        let t = self.len();
        Ok(Episode::new(
            id,
            self.pobs[..t * s_dim].to_vec(),
            s_dim,
            self.actions.clone(),
            a_dim,
            self.rewards.clone(),
            self.expert.clone(),
        )?)
    }
}

/// How the simulated expert labels a step: its clean action through a takeover's noise process
/// ([`Noise::start`]), every σ multiplied per dimension by the run's noise scale, clipped to the
/// action bounds. The one code path of a run's demos, its feedback and its requeries, and of
/// `play`'s robot supervisor ([`crate::play::RobotSupervisor`]).
pub(crate) struct ExpertLabels<'a> {
    /// The scripted expert.
    pub(crate) expert: &'a dyn Expert,
    /// Per-dimension multipliers of every σ ([`super::Settings::noise_scale`]; empty: 1).
    pub(crate) scale: &'a [f32],
    /// Lower action bounds.
    pub(crate) low: &'a [f32],
    /// Upper action bounds.
    pub(crate) high: &'a [f32],
}

impl ExpertLabels<'_> {
    /// The label at full observation `obs` from the takeover's `noise` process: `prev` is the
    /// observation before `obs` in the episode (for a process that extrapolates the state,
    /// [`NoiseProcess::lookahead`]), `robot` the robot's proposed action. Returns the clean action
    /// and the label.
    pub(crate) fn label(
        &self,
        obs: &[f32],
        prev: Option<&[f32]>,
        robot: Option<&[f32]>,
        noise: &mut NoiseProcess,
        rng: &mut StdRng,
    ) -> Result<(Vec<f32>, NoisyLabel), NoiseError> {
        let clean = self.expert.act(obs);
        let ahead = match (noise.lookahead(), prev) {
            (Some(d), Some(prev)) if prev.len() == obs.len() => {
                let d = d as f32;
                let future: Vec<f32> = obs.iter().zip(prev).map(|(o, p)| o + d * (o - p)).collect();
                Some(self.expert.act(&future))
            }
            _ => None,
        };
        let input = LabelInput {
            clean: &clean,
            robot,
            ahead: ahead.as_deref(),
            scale: self.scale,
        };
        let label = noise.label(&input, self.low, self.high, rng)?;
        Ok((clean, label))
    }
}

/// An environment with its expert, their dimensions and action bounds: records episodes.
pub(crate) struct EnvDriver<'a> {
    pub(crate) env: &'a mut dyn Env,
    pub(crate) expert: &'a dyn Expert,
    pub(crate) s_dim: usize,
    pub(crate) a_dim: usize,
    pub(crate) low: Vec<f32>,
    pub(crate) high: Vec<f32>,
    pub(crate) max_steps: usize,
    /// Per-dimension multipliers of every noise process's σ ([`super::Settings::noise_scale`];
    /// empty: 1 on every dimension).
    pub(crate) noise_scale: Vec<f32>,
    /// The gripper's action dimension for the noise processes ([`crate::noise::gripper_dim`];
    /// `None`: no gripper).
    pub(crate) gripper: Option<usize>,
}

impl<'a> EnvDriver<'a> {
    pub(crate) fn new(env: &'a mut dyn Env, expert: &'a dyn Expert) -> Self {
        let (low, high) = env.action_bounds();
        EnvDriver {
            s_dim: env.policy_obs_dim(),
            a_dim: env.act_dim(),
            max_steps: env.max_episode_steps().max(1),
            low,
            high,
            env,
            expert,
            noise_scale: Vec::new(),
            gripper: None,
        }
    }

    pub(crate) fn reset(&mut self, seed: u64) -> Result<Rollout, RunError> {
        let mut r = Rollout::default();
        let obs = self.env.reset(seed);
        r.start(obs, self.s_dim)?;
        Ok(r)
    }

    /// The (noisy) expert label at `obs`: the clean action through the takeover's `noise`
    /// process (`which` names the noise in errors), as [`ExpertLabels::label`] draws it with this
    /// driver's expert, noise scale and bounds. `prev` is the observation before `obs` in the
    /// episode (for a process that extrapolates the state), `robot` the robot's proposed action.
    /// Returns (clean, label, corrupted).
    pub(crate) fn label(
        &self,
        obs: &[f32],
        prev: Option<&[f32]>,
        robot: Option<&[f32]>,
        noise: &mut NoiseProcess,
        which: &'static str,
        rng: &mut StdRng,
    ) -> Result<(Vec<f32>, Vec<f32>, bool), RunError> {
        let labels = ExpertLabels {
            expert: self.expert,
            scale: &self.noise_scale,
            low: &self.low,
            high: &self.high,
        };
        let (clean, label) = labels
            .label(obs, prev, robot, noise, rng)
            .map_err(|source| RunError::Noise { which, source })?;
        Ok((clean, label.action, label.corrupted))
    }

    /// One expert-controlled step at the last observation of `r`: the (noisy) label from the
    /// takeover's `noise` process, executed, and recorded in `r` with the clean action beside it.
    /// `robot` is the robot's proposed action at the step. Returns the executed label and the
    /// step. With `recorded`, the clean action is executed and only the recorded label is noisy.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn expert_step(
        &mut self,
        r: &mut Rollout,
        robot: Option<&[f32]>,
        noise: &mut NoiseProcess,
        which: &'static str,
        rng: &mut StdRng,
        recorded: bool,
    ) -> Result<(Vec<f32>, Step), RunError> {
        let n = r.full_obs.len();
        let obs = r.full_obs.last().cloned().unwrap_or_default();
        let prev = n.checked_sub(2).map(|i| r.full_obs[i].as_slice());
        let (clean, label, corrupted) = self.label(&obs, prev, robot, noise, which, rng)?;
        let executed = if recorded { &clean } else { &label };
        let step = self.env.step(executed)?;
        r.push(&label, executed, &clean, corrupted, true, &step, self.s_dim)?;
        Ok((label, step))
    }

    pub(crate) fn finish(&self, r: &mut Rollout, last: &Step) {
        finish_on(&*self.env, r, last);
    }

    /// An expert demonstration, one takeover of `noise`; the executed action is the (noisy)
    /// label.
    pub(crate) fn demo(
        &mut self,
        seed: u64,
        noise: &Noise,
        rng: &mut StdRng,
    ) -> Result<Rollout, RunError> {
        let mut r = self.reset(seed)?;
        let mut process = noise
            .start(self.gripper, rng)
            .map_err(|source| RunError::Noise {
                which: "demo",
                source,
            })?;
        for _ in 0..self.max_steps {
            let (_, step) = self.expert_step(&mut r, None, &mut process, "demo", rng, false)?;
            if step.terminated || step.truncated {
                self.finish(&mut r, &step);
                break;
            }
        }
        Ok(r)
    }

    /// A robot-only episode with the ensemble mean.
    pub(crate) fn robot_episode(
        &mut self,
        seed: u64,
        policy: &EnsemblePolicy,
    ) -> Result<Rollout, RunError> {
        let shape = (self.s_dim, self.a_dim, self.max_steps);
        let mut out = [Rollout::default()];
        side_by_side(&mut [&mut *self.env], &[seed], policy, shape, &mut out)?;
        let [r] = out;
        Ok(r)
    }

    /// Robot-only episodes with the ensemble mean, one per seed, in seed order: the same rollouts
    /// as [`EnvDriver::robot_episode`] on each seed. When the environment can
    /// [spawn](Env::spawn) instances, the episodes run side by side and each step makes one
    /// batched forward pass over the running ones (a batched prediction equals the row-by-row
    /// one bit for bit, tested in `models::ensemble`), which reads the ensemble's weights once per
    /// step instead of once per episode and step.
    pub(crate) fn robot_episodes(
        &mut self,
        seeds: &[u64],
        policy: &EnsemblePolicy,
    ) -> Result<Vec<Rollout>, RunError> {
        let spawned: Option<Vec<Box<dyn Env>>> = seeds.iter().map(|_| self.env.spawn()).collect();
        let Some(mut envs) = spawned.filter(|e| e.len() > 1) else {
            return seeds
                .iter()
                .map(|&s| self.robot_episode(s, policy))
                .collect();
        };
        let mut envs: Vec<&mut dyn Env> = envs.iter_mut().map(|e| &mut **e as _).collect();
        let mut out = vec![Rollout::default(); seeds.len()];
        let shape = (self.s_dim, self.a_dim, self.max_steps);
        side_by_side(&mut envs, seeds, policy, shape, &mut out)?;
        Ok(out)
    }
}

/// Robot-only episodes with the ensemble mean into `rollouts` (fresh ones, one per seed): episode
/// `i` from `seeds[i]` on `envs[i]`, all advanced together, each step one batched prediction over
/// the episodes still running. `shape` is (policy observation length, action length, step limit).
fn side_by_side(
    envs: &mut [&mut dyn Env],
    seeds: &[u64],
    policy: &EnsemblePolicy,
    (s_dim, a_dim, max_steps): (usize, usize, usize),
    rollouts: &mut [Rollout],
) -> Result<(), RunError> {
    for ((env, &seed), r) in envs.iter_mut().zip(seeds).zip(rollouts.iter_mut()) {
        r.start(env.reset(seed), s_dim)?;
    }
    let zeros = vec![0.0; a_dim];
    let episodes = envs.len().min(seeds.len()).min(rollouts.len());
    let mut running: Vec<usize> = (0..episodes).collect();
    let mut obs = Vec::with_capacity(episodes * s_dim);
    for t in 0..max_steps {
        if running.is_empty() {
            break;
        }
        obs.clear();
        for &i in &running {
            obs.extend_from_slice(&rollouts[i].pobs[t * s_dim..(t + 1) * s_dim]);
        }
        let out = policy.predict(&obs)?;
        let mut still = Vec::with_capacity(running.len());
        for (row, &i) in running.iter().enumerate() {
            let action = &out.mean[row * a_dim..(row + 1) * a_dim];
            let step = envs[i].step(action)?;
            let r = &mut rollouts[i];
            r.push(action, action, &zeros, false, false, &step, s_dim)?;
            if step.terminated || step.truncated {
                finish_on(&*envs[i], r, &step);
            } else {
                still.push(i);
            }
        }
        running = still;
    }
    Ok(())
}

/// Records how an episode on `env` ended with step `last`.
fn finish_on(env: &dyn Env, r: &mut Rollout, last: &Step) {
    r.terminated = last.terminated;
    r.success = env.episode_success(r.ret, last);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{make_env, make_expert, EnvKind};
    use crate::models::EnsembleConfig;
    use rand::SeedableRng;

    #[test]
    fn side_by_side_robot_episodes_equal_one_after_another() {
        for kind in [EnvKind::Lander, EnvKind::Panda] {
            let mut env = make_env(kind).unwrap();
            let expert = make_expert(kind).unwrap();
            let mut driver = EnvDriver::new(env.as_mut(), expert.as_ref());
            let config = EnsembleConfig {
                hidden: 32,
                ..EnsembleConfig::default()
            };
            let mut rng = StdRng::seed_from_u64(11);
            let policy = EnsemblePolicy::new(
                driver.s_dim,
                driver.a_dim,
                &driver.low,
                &driver.high,
                config,
                &mut rng,
            )
            .unwrap();
            let seeds = [5u64, 17, 2, 40];
            let together = driver.robot_episodes(&seeds, &policy).unwrap();
            let apart: Vec<Rollout> = seeds
                .iter()
                .map(|&s| driver.robot_episode(s, &policy).unwrap())
                .collect();
            assert_eq!(together.len(), seeds.len());
            let lengths: Vec<usize> = together.iter().map(Rollout::len).collect();
            assert!(lengths.iter().all(|&t| t > 0), "{kind:?}: {lengths:?}");
            if kind == EnvKind::Lander {
                // Episodes that end at different steps leave the batch one by one.
                assert!(lengths.windows(2).any(|w| w[0] != w[1]), "{lengths:?}");
            }
            assert!(
                together == apart,
                "{kind:?}: side-by-side rollouts differ from sequential ones (lengths {lengths:?})"
            );
        }
    }
}
