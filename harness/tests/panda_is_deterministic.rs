//! Same seed and same actions give bit-identical observations; different seeds differ.

use harness::env::panda::PandaPickAndPlace;
use harness::env::Env;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn rollout(
    env: &mut PandaPickAndPlace,
    seed: u64,
    action_seed: u64,
    steps: usize,
) -> Vec<Vec<u32>> {
    let mut rng = StdRng::seed_from_u64(action_seed);
    let mut out = vec![env
        .reset(seed)
        .iter()
        .map(|v| v.to_bits())
        .collect::<Vec<_>>()];
    for _ in 0..steps {
        let a: Vec<f32> = (0..4).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let s = env.step(&a).expect("valid action");
        out.push(
            s.obs
                .iter()
                .map(|v| v.to_bits())
                .chain([s.reward.to_bits()])
                .collect(),
        );
        if s.terminated || s.truncated {
            break;
        }
    }
    out
}

#[test]
fn same_seed_same_bits_across_instances_and_after_other_episodes() {
    let mut a = PandaPickAndPlace::new();
    let mut b = PandaPickAndPlace::new();
    let first = rollout(&mut a, 7, 99, 50);
    // Run other episodes in between: nothing may leak from one episode into the next.
    rollout(&mut b, 3, 5, 50);
    rollout(&mut b, 11, 6, 20);
    let second = rollout(&mut b, 7, 99, 50);
    assert!(first.len() > 10);
    assert_eq!(first, second);
    let again = rollout(&mut a, 7, 99, 50);
    assert_eq!(first, again);
}

#[test]
fn different_seeds_give_different_layouts() {
    let mut env = PandaPickAndPlace::new();
    let o1 = env.reset(1);
    let o2 = env.reset(2);
    // Cube position (7..10) and goal (19..22) are sampled from the seed.
    assert_ne!(&o1[7..10], &o2[7..10]);
    assert_ne!(&o1[19..22], &o2[19..22]);
}

#[test]
fn sampling_matches_the_reference_ranges() {
    let mut env = PandaPickAndPlace::new();
    let mut on_table = 0;
    let n = 400;
    for seed in 0..n {
        let o = env.reset(seed);
        let (cube, goal) = (&o[7..10], &o[19..22]);
        assert!(cube[0].abs() <= 0.15 && cube[1].abs() <= 0.15, "{cube:?}");
        assert!((cube[2] - 0.02).abs() < 1e-3, "{cube:?}");
        assert!(goal[0].abs() <= 0.15 && goal[1].abs() <= 0.15, "{goal:?}");
        assert!(goal[2] >= 0.02 - 1e-6 && goal[2] <= 0.22 + 1e-6, "{goal:?}");
        if goal[2] == 0.02 {
            on_table += 1;
        }
        assert_eq!(&o[22..25], cube, "achieved goal is the cube position");
    }
    let frac = on_table as f64 / n as f64;
    assert!((0.22..0.38).contains(&frac), "{frac} of goals on the table");
}
