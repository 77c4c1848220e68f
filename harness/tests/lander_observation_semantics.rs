//! The observation means what Gymnasium's means: position relative to the pad, leg contacts.

use harness::env::lander::{HELIPAD_X1, HELIPAD_X2, HELIPAD_Y, OBS_DIM};
use harness::env::{Env, Expert, LanderExpert, LunarLander};

#[test]
fn reset_starts_centred_high_above_the_pad_with_legs_in_the_air() {
    let mut env = LunarLander::new();
    for seed in 0..20 {
        let obs = env.reset(seed);
        assert_eq!(obs.len(), OBS_DIM);
        assert!(obs[0].abs() < 0.05, "seed {seed}: x_obs {}", obs[0]);
        assert!(
            obs[1] > 1.2,
            "seed {seed}: lander starts high above the pad, y_obs {}",
            obs[1]
        );
        assert_eq!((obs[6], obs[7]), (0.0, 0.0), "seed {seed}");
        let (x, y) = env.hull_position().expect("reset");
        assert!(
            (x - 10.0).abs() < 0.5 && y > 13.0,
            "seed {seed}: ({x}, {y})"
        );
    }
}

#[test]
fn helipad_is_flat_between_its_flags() {
    let mut env = LunarLander::new();
    for seed in 0..10 {
        env.reset(seed);
        let terrain = env.terrain();
        // Chunks 4, 5 and 6 (x = 8, 10, 12) are the pad: Gymnasium's smoothing leaves 0.99 * H/4.
        for (i, &h) in terrain.iter().enumerate().skip(4).take(3) {
            let x = 2.0 * i as f32;
            assert!((HELIPAD_X1..=HELIPAD_X2).contains(&x));
            assert!(
                (h - 0.99 * HELIPAD_Y).abs() < 1e-5,
                "seed {seed}: chunk {i} at {h}"
            );
        }
    }
}

#[test]
fn leg_contacts_become_one_on_touchdown() {
    let mut env = LunarLander::new();
    let expert = LanderExpert;
    for seed in 0..10 {
        let mut obs = env.reset(seed);
        let mut touched = None;
        for t in 0..1000 {
            let step = env.step(&expert.act(&obs)).expect("valid action");
            for &c in &step.obs[6..8] {
                assert!(c == 0.0 || c == 1.0, "contacts are 0 or 1");
            }
            if touched.is_none() && (step.obs[6] == 1.0 || step.obs[7] == 1.0) {
                touched = Some((t, step.obs.clone()));
            }
            if step.terminated || step.truncated {
                break;
            }
            obs = step.obs;
        }
        let (t, at) =
            touched.unwrap_or_else(|| panic!("seed {seed}: the expert never touched down"));
        // At touchdown the lander is about one leg length above the pad: y_obs near 0.
        assert!(t > 20, "seed {seed}: touchdown at step {t}");
        assert!(
            at[1].abs() < 0.1,
            "seed {seed}: y_obs {} at touchdown",
            at[1]
        );
        assert_eq!(expert.phase_names()[expert.phase(&at)], "touched-down");
    }
}
