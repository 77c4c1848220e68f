//! Crashing and leaving the screen end the episode with a reward of −100.

use harness::env::lander::LanderOutcome;
use harness::env::{Env, LunarLander};

/// Runs `policy` until the episode ends; returns the last step's observation and reward.
fn run(
    env: &mut LunarLander,
    seed: u64,
    policy: impl Fn(&[f32]) -> [f32; 2],
) -> (Vec<f32>, f32, bool) {
    let mut obs = env.reset(seed);
    loop {
        let step = env.step(&policy(&obs)).expect("valid action");
        if step.terminated || step.truncated {
            return (step.obs, step.reward, step.terminated);
        }
        obs = step.obs;
    }
}

#[test]
fn free_fall_crashes_with_minus_100() {
    let mut env = LunarLander::new();
    for seed in 0..10 {
        let (obs, reward, terminated) = run(&mut env, seed, |_| [0.0, 0.0]);
        assert!(terminated, "seed {seed}: a free fall must terminate");
        assert_eq!(env.outcome(), Some(LanderOutcome::Crashed), "seed {seed}");
        assert_eq!(reward, -100.0, "seed {seed}");
        assert!(obs[0].abs() < 1.0, "seed {seed}: crashed on screen");
    }
}

#[test]
fn drifting_off_screen_ends_with_minus_100() {
    // Hold the hull tilted by +0.4 rad and hover high: the main engine pushes the lander to -x.
    let drift = |s: &[f32]| {
        let angle_todo = 0.5 * (0.4 - s[4]) - s[5];
        let hover_todo = 0.5 * (0.6 - s[1]) - 0.5 * s[3];
        [
            (20.0 * hover_todo - 1.0).clamp(-1.0, 1.0),
            (-20.0 * angle_todo).clamp(-1.0, 1.0),
        ]
    };
    let mut env = LunarLander::new();
    for seed in 0..5 {
        let (obs, reward, terminated) = run(&mut env, seed, drift);
        assert!(terminated, "seed {seed}");
        assert_eq!(
            env.outcome(),
            Some(LanderOutcome::OutOfBounds),
            "seed {seed}: obs {obs:?}"
        );
        assert!(
            obs[0] <= -1.0,
            "seed {seed}: left the screen on the left, x_obs = {}",
            obs[0]
        );
        assert_eq!(reward, -100.0, "seed {seed}");
    }
}
