//! The end-effector and gripper follow panda-gym's action semantics.

use harness::env::panda::{PandaPickAndPlace, OBS_DIM, POLICY_OBS_DIM};
use harness::env::Env;

/// Cube away from the gripper's path, goal far away so the episode does not end.
fn fresh() -> (PandaPickAndPlace, Vec<f32>) {
    let mut env = PandaPickAndPlace::new();
    let obs = env.reset_with_layout([0.1, 0.12], [-0.2, -0.2, 0.3]);
    (env, obs)
}

#[test]
fn dimensions_follow_panda_gym() {
    let (env, obs) = fresh();
    assert_eq!(env.obs_dim(), OBS_DIM);
    assert_eq!(obs.len(), 25);
    assert_eq!(env.policy_obs_dim(), POLICY_OBS_DIM);
    assert_eq!(env.policy_obs_dim(), 22);
    assert_eq!(env.act_dim(), 4);
    assert_eq!(env.max_episode_steps(), 50);
}

#[test]
fn neutral_pose_puts_the_end_effector_near_the_reference() {
    let (_, obs) = fresh();
    let ee = &obs[0..3];
    let reference = [0.038, 0.0, 0.197];
    let err: f32 = ee
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f32>()
        .sqrt();
    assert!(err < 0.005, "neutral end effector at {ee:?}");
    assert_eq!(obs[6], 0.0, "the gripper starts closed");
}

#[test]
fn unit_x_action_moves_the_end_effector_forward() {
    let (mut env, mut obs) = fresh();
    for _ in 0..5 {
        let s = env.step(&[1.0, 0.0, 0.0, 0.0]).expect("step");
        let dx = s.obs[0] - obs[0];
        assert!((0.02..=0.05).contains(&dx), "dx = {dx}");
        assert!((s.obs[1] - obs[1]).abs() < 0.005, "y drifted");
        obs = s.obs;
    }
}

#[test]
fn unit_z_action_moves_the_end_effector_up() {
    let (mut env, mut obs) = fresh();
    let z0 = obs[2];
    for _ in 0..5 {
        let s = env.step(&[0.0, 0.0, 1.0, 0.0]).expect("step");
        assert!(s.obs[2] - obs[2] > 0.01, "dz = {}", s.obs[2] - obs[2]);
        assert!((s.obs[2] - obs[2]) <= 0.05);
        obs = s.obs;
    }
    assert!(obs[2] - z0 > 0.1);
}

#[test]
fn a_negative_z_action_cannot_push_the_target_below_the_table() {
    let (mut env, mut obs) = fresh();
    for _ in 0..20 {
        obs = env.step(&[0.0, 0.0, -1.0, 0.0]).expect("step").obs;
    }
    // The target is clipped at z = 0; the closed fingertips reach 1 cm below it and hit the table.
    assert!(obs[2] > -0.015 && obs[2] < 0.02, "ee z = {}", obs[2]);
}

#[test]
fn gripper_opens_to_eight_centimetres_and_closes_to_zero() {
    let (mut env, _) = fresh();
    let w1 = env.step(&[0.0, 0.0, 0.0, 1.0]).expect("step").obs[6];
    assert!(w1 > 0.07, "one opening step reaches {w1}");
    let mut w = w1;
    for _ in 0..2 {
        w = env.step(&[0.0, 0.0, 0.0, 1.0]).expect("step").obs[6];
    }
    assert!((w - 0.08).abs() < 0.002, "open width {w}");
    for _ in 0..3 {
        w = env.step(&[0.0, 0.0, 0.0, -1.0]).expect("step").obs[6];
    }
    assert!(w.abs() < 0.002, "closed width {w}");
}

#[test]
fn actions_are_clipped_to_the_unit_box() {
    let (mut a, _) = fresh();
    let (mut b, _) = fresh();
    let big = a.step(&[5.0, -3.0, 2.0, 9.0]).expect("step").obs;
    let unit = b.step(&[1.0, -1.0, 1.0, 1.0]).expect("step").obs;
    assert_eq!(big, unit);
}
