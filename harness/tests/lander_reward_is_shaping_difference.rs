//! Each non-terminal reward is the shaping difference minus the fuel cost (Gymnasium's formula).

use harness::env::evaluate::{Policy, RandomPolicy};
use harness::env::lander::{fuel_cost, shaping};
use harness::env::{Env, Expert, LanderExpert, LunarLander};

fn check_episode(
    env: &mut LunarLander,
    seed: u64,
    mut act: impl FnMut(&[f32]) -> Vec<f32>,
) -> usize {
    let mut obs = env.reset(seed);
    let mut checked = 0;
    loop {
        let action = act(&obs);
        let step = env.step(&action).expect("valid action");
        if step.terminated {
            assert!(
                step.reward == -100.0 || step.reward == 100.0,
                "terminal reward {}",
                step.reward
            );
            return checked;
        }
        let expected = shaping(&step.obs) - shaping(&obs) - fuel_cost(&action);
        assert!(
            (step.reward - expected).abs() < 1e-3,
            "seed {seed}: reward {} != shaping difference - fuel {expected}",
            step.reward
        );
        checked += 1;
        if step.truncated {
            return checked;
        }
        obs = step.obs;
    }
}

#[test]
fn reward_is_shaping_difference_minus_fuel_for_random_and_expert_actions() {
    let mut env = LunarLander::new();
    let mut checked = 0;
    for seed in 0..5 {
        let mut random = RandomPolicy::for_env(&env, seed);
        checked += check_episode(&mut env, seed, |obs| random.act(obs));
        checked += check_episode(&mut env, seed, |obs| LanderExpert.act(obs));
    }
    assert!(checked > 500, "checked {checked} steps");
}

#[test]
fn fuel_cost_follows_the_throttle_rules() {
    assert_eq!(fuel_cost(&[0.0, 0.0]), 0.0);
    assert_eq!(
        fuel_cost(&[-1.0, 0.5]),
        0.0,
        "main needs a0 > 0, side needs |a1| > 0.5"
    );
    assert!((fuel_cost(&[1.0, 0.0]) - 0.3).abs() < 1e-6);
    assert!(
        (fuel_cost(&[0.0001, 0.0]) - 0.15).abs() < 1e-4,
        "main throttle starts at 50%"
    );
    assert!((fuel_cost(&[0.0, -0.6]) - 0.018).abs() < 1e-6);
    assert!(
        (fuel_cost(&[2.0, -3.0]) - 0.33).abs() < 1e-6,
        "actions are clipped first"
    );
}
