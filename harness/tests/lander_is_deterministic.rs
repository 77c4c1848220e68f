//! Same seed and same actions give bit-identical observations; different seeds differ.

use harness::env::evaluate::{Policy, RandomPolicy};
use harness::env::{Env, LunarLander};

/// Observations (as bits) and rewards of one episode of seeded random actions.
fn rollout(seed: u64, policy_seed: u64) -> Vec<(Vec<u32>, u32)> {
    let mut env = LunarLander::new();
    let mut policy = RandomPolicy::for_env(&env, policy_seed);
    let mut obs = env.reset(seed);
    let mut out = vec![(obs.iter().map(|v| v.to_bits()).collect(), 0)];
    loop {
        let step = env.step(&policy.act(&obs)).expect("valid action");
        out.push((
            step.obs.iter().map(|v| v.to_bits()).collect(),
            step.reward.to_bits(),
        ));
        if step.terminated || step.truncated {
            return out;
        }
        obs = step.obs;
    }
}

#[test]
fn same_seed_same_actions_give_identical_observations() {
    for seed in [0u64, 7, 123_456] {
        let a = rollout(seed, 1);
        let b = rollout(seed, 1);
        assert!(a.len() > 1);
        assert_eq!(a, b, "seed {seed}");
    }
}

#[test]
fn reusing_an_env_does_not_leak_state_between_episodes() {
    let mut env = LunarLander::new();
    let first = env.reset(5);
    for _ in 0..50 {
        if env.step(&[1.0, -1.0]).expect("valid").terminated {
            break;
        }
    }
    let again = env.reset(5);
    let fresh = LunarLander::new().reset(5);
    assert_eq!(first, again);
    assert_eq!(first, fresh);
}

#[test]
fn different_seeds_give_different_episodes() {
    let mut env = LunarLander::new();
    let a = env.reset(1);
    let terrain_a = env.terrain();
    let b = env.reset(2);
    let terrain_b = env.terrain();
    assert_ne!(a, b);
    assert_ne!(terrain_a, terrain_b);
}
