//! The stateless expert picks and places the cube, labelling its phases.

use std::collections::BTreeSet;

use harness::env::panda::{obs_index as ix, PandaApproach, PandaExpert, PandaPickAndPlace};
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

/// The expert's label at `obs` with the grasp target moved to `ee` and the gripper open.
fn label_at(expert: &PandaExpert, obs: &[f32], ee: [f32; 3]) -> Vec<f32> {
    let mut o = obs.to_vec();
    o[ix::EE_POS..ix::EE_POS + 3].copy_from_slice(&ee);
    o[ix::WIDTH] = 0.08;
    expert.act(&o)
}

#[test]
fn the_funnel_expert_also_solves_the_task() {
    let mut env = PandaPickAndPlace::new();
    let expert = PandaExpert::with_approach(PandaApproach::Funnel);
    let n = 30;
    let mut successes = 0;
    for seed in 0..n {
        let mut obs = env.reset(seed);
        loop {
            let s = env.step(&expert.act(&obs)).expect("valid actions");
            obs = s.obs;
            if s.terminated || s.truncated {
                successes += usize::from(s.success);
                break;
            }
        }
    }
    assert!(
        successes >= n as usize * 8 / 10,
        "{successes}/{n} successes"
    );
}

#[test]
fn funnel_labels_are_continuous_where_the_switching_expert_jumps() {
    let mut env = PandaPickAndPlace::new();
    let obs = env.reset(3);
    let cube = [obs[ix::OBJ_POS], obs[ix::OBJ_POS + 1], obs[ix::OBJ_POS + 2]];
    let switch = PandaExpert::default();
    let funnel = PandaExpert::with_approach(PandaApproach::Funnel);
    // Walk the grasp target in 1 mm steps across the cube, 3 cm above it, from 3 cm to the side:
    // the switching expert crosses its 1 cm test (hover -> descend), the funnel does not jump.
    let step = 0.001;
    let (mut max_switch, mut max_funnel) = (0.0f32, 0.0f32);
    for i in 0..60 {
        let at = |i: i32| [cube[0] - 0.03 + step * i as f32, cube[1], cube[2] + 0.03];
        let jump = |e: &PandaExpert| {
            let (a, b) = (label_at(e, &obs, at(i)), label_at(e, &obs, at(i + 1)));
            a.iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max)
        };
        max_switch = max_switch.max(jump(&switch));
        max_funnel = max_funnel.max(jump(&funnel));
    }
    // gain 10 x (1 + slope 2) x 1 mm on z, 1 mm / close_band 5 mm on the gripper.
    assert!(max_funnel <= 0.2 + 1e-4, "funnel jumps by {max_funnel}");
    assert!(
        max_switch >= 0.5,
        "switching expert jumps by only {max_switch}"
    );
}
