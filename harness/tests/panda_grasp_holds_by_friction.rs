//! The cube rests still, and a grasped cube is held by finger friction alone: it stays in the
//! gripper while lifted and held, and falls when the gripper opens.

use harness::env::panda::{PandaExpert, PandaPhase, PandaPickAndPlace};
use harness::env::Env;

fn dist(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

#[test]
fn a_resting_cube_drifts_less_than_a_millimetre() {
    let mut env = PandaPickAndPlace::new();
    let obs0 = env.reset_with_layout([0.1, 0.12], [-0.2, -0.2, 0.3]);
    let mut obs = obs0.clone();
    for _ in 0..50 {
        let s = env.step(&[0.0; 4]).expect("step");
        obs = s.obs;
        if s.truncated {
            break;
        }
    }
    let drift = dist(&obs[7..10], &obs0[7..10]);
    assert!(drift < 1e-3, "cube drifted {drift} m");
    assert!(
        obs[13..19].iter().all(|v| v.abs() < 0.01),
        "cube still moving: {:?}",
        &obs[13..19]
    );
}

#[test]
fn a_grasped_cube_stays_in_the_gripper_when_lifted_and_drops_when_released() {
    let mut env = PandaPickAndPlace::new();
    let expert = PandaExpert::default();
    // Goal far out of reach so the episode cannot end early.
    let mut obs = env.reset_with_layout([0.05, -0.05], [-0.5, 0.3, 0.5]);
    let mut t = 0;
    while expert.decide(&obs).map(|(_, p)| p) != Some(PandaPhase::Carry) {
        let (a, _) = expert.decide(&obs).expect("valid observation");
        obs = env.step(&a).expect("step").obs;
        t += 1;
        assert!(t < 30, "the expert did not grasp within 30 steps");
    }
    let width = obs[6];
    assert!((0.03..0.05).contains(&width), "grasp width {width}");
    let z0 = obs[9];
    // Lift by 0.1 m.
    while obs[9] < z0 + 0.1 {
        obs = env.step(&[0.0, 0.0, 1.0, -1.0]).expect("step").obs;
        t += 1;
        assert!(t < 40, "lift took too long: cube z {}", obs[9]);
    }
    let lifted_at = t;
    assert!(lifted_at + 30 < 50, "grasp and lift took {lifted_at} steps");
    for _ in 0..30 {
        obs = env.step(&[0.0, 0.0, 0.0, -1.0]).expect("step").obs;
        t += 1;
        assert!(
            dist(&obs[0..3], &obs[7..10]) < 0.02,
            "cube left the gripper at step {t}"
        );
        assert!(obs[9] > z0 + 0.09, "cube sank to {}", obs[9]);
    }
    // Restart with the same layout, grasp and lift again, then open: the cube falls.
    let mut obs = env.reset_with_layout([0.05, -0.05], [-0.5, 0.3, 0.5]);
    while expert.decide(&obs).map(|(_, p)| p) != Some(PandaPhase::Carry) {
        let (a, _) = expert.decide(&obs).expect("valid observation");
        obs = env.step(&a).expect("step").obs;
    }
    for _ in 0..4 {
        obs = env.step(&[0.0, 0.0, 1.0, -1.0]).expect("step").obs;
    }
    let lifted = obs[9];
    assert!(lifted > z0 + 0.06, "lifted to {lifted}");
    for _ in 0..6 {
        obs = env.step(&[0.0, 0.0, 0.0, 1.0]).expect("step").obs;
    }
    assert!(
        obs[9] < z0 + 0.01,
        "released cube still at {} (attached?)",
        obs[9]
    );
}
