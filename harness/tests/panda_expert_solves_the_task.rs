//! The stateless expert picks and places the cube, labelling its phases.

use std::collections::BTreeSet;

use harness::env::panda::{PandaExpert, PandaPickAndPlace};
use harness::env::{Env, Expert};

#[test]
fn the_expert_succeeds_on_most_seeds_and_visits_every_phase() {
    let mut env = PandaPickAndPlace::new();
    let expert = PandaExpert::default();
    let mut successes = 0;
    let mut phases = BTreeSet::new();
    let n = 30;
    for seed in 0..n {
        let mut obs = env.reset(seed);
        loop {
            phases.insert(expert.phase(&obs));
            let s = env
                .step(&expert.act(&obs))
                .expect("the expert's actions are valid");
            obs = s.obs;
            if s.terminated || s.truncated {
                successes += usize::from(s.success);
                break;
            }
        }
    }
    assert!(successes >= n as usize - 1, "{successes}/{n} successes");
    assert_eq!(
        expert.phase_names(),
        &["approach", "descend", "grasp", "carry"]
    );
    assert_eq!(phases.into_iter().collect::<Vec<_>>(), vec![0, 1, 2, 3]);
}

#[test]
fn the_expert_is_a_pure_function_of_the_observation() {
    let mut env = PandaPickAndPlace::new();
    let expert = PandaExpert::default();
    let obs = env.reset(5);
    assert_eq!(expert.act(&obs), expert.act(&obs));
    // Only the policy part (observation + desired goal) matters.
    let mut altered = obs.clone();
    altered[22..25].copy_from_slice(&[9.0, 9.0, 9.0]);
    assert_eq!(expert.act(&obs), expert.act(&altered));
    assert_eq!(expert.act(&obs[..22]), expert.act(&obs));
    let a = expert.act(&obs);
    assert_eq!(a.len(), 4);
    assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)));
}

#[test]
fn unreadable_observations_give_a_zero_action() {
    let expert = PandaExpert::default();
    assert_eq!(expert.act(&[0.0; 5]), vec![0.0; 4]);
    let mut obs = vec![0.1; 22];
    obs[3] = f32::NAN;
    assert_eq!(expert.act(&obs), vec![0.0; 4]);
    assert!(expert.decide(&obs).is_none());
}
