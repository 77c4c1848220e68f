//! A tiny test-only environment: a point in the plane that must reach a goal, with a proportional
//! expert and two phases ("far", "near").
#![allow(dead_code)]

use harness::env::{check_action, Env, EnvError, Expert, Step};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// State (x, y, gx, gy); action (dx, dy) in [-1, 1]², x += 0.1·a; success within 0.05 of the goal.
#[derive(Debug, Default)]
pub struct PointEnv {
    state: [f32; 4],
    t: usize,
    done: bool,
}

impl Env for PointEnv {
    fn obs_dim(&self) -> usize {
        4
    }
    fn act_dim(&self) -> usize {
        2
    }
    fn max_episode_steps(&self) -> usize {
        40
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = StdRng::seed_from_u64(seed);
        self.state = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        self.t = 0;
        self.done = false;
        self.state.to_vec()
    }
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        check_action(action, 2)?;
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        self.state[0] += 0.1 * action[0].clamp(-1.0, 1.0);
        self.state[1] += 0.1 * action[1].clamp(-1.0, 1.0);
        self.t += 1;
        let d = dist(&self.state);
        let success = d < 0.05;
        let truncated = self.t >= 40 && !success;
        self.done = success || truncated;
        Ok(Step { obs: self.state.to_vec(), reward: -d, terminated: success, truncated, success })
    }
}

fn dist(s: &[f32]) -> f32 {
    ((s[2] - s[0]).powi(2) + (s[3] - s[1]).powi(2)).sqrt()
}

/// Proportional expert.
#[derive(Debug, Default)]
pub struct PointExpert;

impl Expert for PointExpert {
    fn act(&self, obs: &[f32]) -> Vec<f32> {
        vec![(5.0 * (obs[2] - obs[0])).clamp(-1.0, 1.0), (5.0 * (obs[3] - obs[1])).clamp(-1.0, 1.0)]
    }
    fn phase(&self, obs: &[f32]) -> usize {
        usize::from(dist(obs) < 0.6)
    }
    fn phase_names(&self) -> &'static [&'static str] {
        &["far", "near"]
    }
}

/// Expert demonstrations: per episode the full observations (T + 1 rows) and clean actions (T rows).
pub fn expert_demos(env: &mut dyn Env, expert: &dyn Expert, episodes: u64, first_seed: u64) -> Vec<(Vec<Vec<f32>>, Vec<Vec<f32>>)> {
    (0..episodes)
        .map(|e| {
            let mut obs = vec![env.reset(first_seed + e)];
            let mut acts = Vec::new();
            for _ in 0..env.max_episode_steps() {
                let a = expert.act(obs.last().unwrap());
                let step = env.step(&a).unwrap();
                acts.push(a);
                obs.push(step.obs);
                if step.terminated || step.truncated {
                    break;
                }
            }
            (obs, acts)
        })
        .collect()
}

/// Windows of `len` steps with stride `stride` from demos, as segments over the policy observation,
/// labelled with the majority expert phase.
pub fn phase_windows(
    demos: &[(Vec<Vec<f32>>, Vec<Vec<f32>>)],
    expert: &dyn Expert,
    policy_dim: usize,
    len: usize,
    stride: usize,
) -> (Vec<consistency_core::Segment>, Vec<usize>) {
    let (mut segs, mut labels) = (Vec::new(), Vec::new());
    for (e, (obs, acts)) in demos.iter().enumerate() {
        let mut start = 0;
        while start + len <= acts.len() {
            let states: Vec<Vec<f32>> = (start..start + len).map(|t| obs[t][..policy_dim].to_vec()).collect();
            let mut votes = vec![0usize; 16];
            for t in start..start + len {
                votes[expert.phase(&obs[t]).min(15)] += 1;
            }
            let label = (0..16).max_by(|&a, &b| votes[a].cmp(&votes[b]).then(b.cmp(&a))).unwrap();
            let origin = consistency_core::Origin { episode: e as u64, start, source: consistency_core::Source::Bootstrap };
            segs.push(consistency_core::Segment::from_rows(&states, &acts[start..start + len], &vec![0.0; len], origin).unwrap());
            labels.push(label);
            start += stride;
        }
    }
    (segs, labels)
}

/// The environment the model tests use.
pub fn test_env() -> (Box<dyn Env>, Box<dyn Expert>) {
    (Box::new(PointEnv::default()), Box::new(PointExpert))
}

/// The environment kind recorded in configs of tests that use [`test_env`].
pub fn test_env_kind() -> harness::env::EnvKind {
    harness::env::EnvKind::Lander
}
