//! A random policy almost never solves the lander; the scripted expert usually does.

use harness::env::evaluate::{evaluate, ExpertPolicy, RandomPolicy};
use harness::env::{LanderExpert, LunarLander};

#[test]
fn random_policy_succeeds_in_at_most_5_percent_of_100_seeds() {
    let mut env = LunarLander::new();
    let mut random = RandomPolicy::for_env(&env, 0);
    let report = evaluate(&mut env, &mut random, 100, 0).expect("evaluation runs");
    assert_eq!(report.episodes, 100);
    assert!(
        report.success_rate <= 0.05,
        "random success rate {}",
        report.success_rate
    );
    assert!(
        report.mean_return < 0.0,
        "random mean return {}",
        report.mean_return
    );
}

#[test]
fn expert_solves_most_of_20_seeds() {
    let mut env = LunarLander::new();
    let report = evaluate(&mut env, &mut ExpertPolicy(&LanderExpert), 20, 1000).expect("runs");
    assert!(
        report.success_rate >= 0.9,
        "expert success rate {}",
        report.success_rate
    );
    assert!(
        report.mean_return >= 200.0,
        "expert mean return {}",
        report.mean_return
    );
}
