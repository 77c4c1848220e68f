//! `evaluate` runs episode i with seed S+i and summarises returns, lengths and successes.

use harness::env::evaluate::{evaluate, EvaluateError, Policy, RandomPolicy};
use harness::env::{check_action, Env, EnvError, Step};

/// A toy environment: episode with seed s lasts s % 3 + 1 steps, each worth s as reward.
struct Countdown {
    seed: u64,
    left: u64,
}

impl Env for Countdown {
    fn obs_dim(&self) -> usize {
        1
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn max_episode_steps(&self) -> usize {
        3
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.seed = seed;
        self.left = seed % 3 + 1;
        vec![seed as f32]
    }
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        check_action(action, 1)?;
        if self.left == 0 {
            return Err(EnvError::EpisodeOver);
        }
        self.left -= 1;
        Ok(Step {
            obs: vec![self.seed as f32],
            reward: self.seed as f32,
            terminated: self.left == 0,
            truncated: false,
            success: self.seed.is_multiple_of(2),
        })
    }
}

struct Zero;
impl Policy for Zero {
    fn act(&mut self, _obs: &[f32]) -> Vec<f32> {
        vec![0.0]
    }
}

#[test]
fn statistics_match_the_episodes() {
    let mut env = Countdown { seed: 0, left: 0 };
    // Seeds 10..14: lengths 2, 3, 1, 2; returns 20, 33, 12, 26; successes at seeds 10 and 12.
    let r = evaluate(&mut env, &mut Zero, 4, 10).expect("runs");
    assert_eq!(r.lengths, vec![2, 3, 1, 2]);
    assert_eq!(r.returns, vec![20.0, 33.0, 12.0, 26.0]);
    assert_eq!(r.total_steps, 8);
    assert_eq!(r.mean_length, 2.0);
    assert_eq!(r.mean_return, 22.75);
    assert_eq!(r.median_return, 23.0);
    assert_eq!(r.success_rate, 0.5);
    assert!(r.steps_per_second > 0.0);
}

#[test]
fn zero_episodes_and_bad_policies_are_errors() {
    let mut env = Countdown { seed: 0, left: 0 };
    assert_eq!(
        evaluate(&mut env, &mut Zero, 0, 0).unwrap_err(),
        EvaluateError::NoEpisodes
    );
    struct Nan;
    impl Policy for Nan {
        fn act(&mut self, _obs: &[f32]) -> Vec<f32> {
            vec![f32::NAN]
        }
    }
    let err = evaluate(&mut env, &mut Nan, 2, 5).unwrap_err();
    assert!(
        matches!(
            err,
            EvaluateError::Env {
                episode: 0,
                seed: 5,
                step: 0,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn random_policy_is_seeded_and_in_bounds() {
    let mut a = RandomPolicy::new(vec![-1.0, 0.0], vec![1.0, 0.5], 3);
    let mut b = RandomPolicy::new(vec![-1.0, 0.0], vec![1.0, 0.5], 3);
    let mut c = RandomPolicy::new(vec![-1.0, 0.0], vec![1.0, 0.5], 4);
    let xs: Vec<Vec<f32>> = (0..100).map(|_| a.act(&[])).collect();
    let ys: Vec<Vec<f32>> = (0..100).map(|_| b.act(&[])).collect();
    let zs: Vec<Vec<f32>> = (0..100).map(|_| c.act(&[])).collect();
    assert_eq!(xs, ys);
    assert_ne!(xs, zs);
    for x in &xs {
        assert!(
            (-1.0..=1.0).contains(&x[0]) && (0.0..=0.5).contains(&x[1]),
            "{x:?}"
        );
    }
}
