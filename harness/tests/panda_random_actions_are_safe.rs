//! 10,000 random-action steps: finite observations, joints within their limits.

use harness::env::panda::kinematics::{Q_MAX, Q_MIN};
use harness::env::panda::PandaPickAndPlace;
use harness::env::Env;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

#[test]
fn ten_thousand_random_steps_stay_finite_and_within_joint_limits() {
    let mut env = PandaPickAndPlace::new();
    let mut rng = StdRng::seed_from_u64(2024);
    let mut seed = 0;
    env.reset(seed);
    let (mut lo_margin, mut hi_margin) = (f64::MAX, f64::MAX);
    let mut finger_excursions = 0;
    for i in 0..10_000 {
        // Mostly saturated actions: the hardest case for the solver and the limits.
        let a: Vec<f32> = (0..4)
            .map(|_| {
                if rng.random::<f32>() < 0.5 {
                    rng.random_range(-1.0f32..1.0)
                } else {
                    rng.random_range(-1.5f32..1.5)
                }
            })
            .collect();
        let s = env.step(&a).expect("valid action");
        assert!(
            s.obs.iter().all(|v| v.is_finite()),
            "non-finite observation at step {i}: {:?}",
            s.obs
        );
        let q = env.joint_positions().expect("reset was called");
        for k in 0..7 {
            lo_margin = lo_margin.min(q[k] - Q_MIN[k]);
            hi_margin = hi_margin.min(Q_MAX[k] - q[k]);
        }
        for &f in &q[7..9] {
            // Rapier enforces limits with constraints: a finger pressed against the table by
            // the arm can transiently sink a few millimetres past its stop. Bound both.
            assert!((-0.005..=0.045).contains(&f), "finger at {f}");
            if !(-1e-3..=0.041).contains(&f) {
                finger_excursions += 1;
            }
        }
        if s.terminated || s.truncated {
            seed += 1;
            env.reset(seed);
        }
    }
    // The IK keeps its targets 0.02 rad inside the limits; allow a hair of solver error.
    assert!(
        lo_margin > -0.005 && hi_margin > -0.005,
        "joint limit violated: {lo_margin} {hi_margin}"
    );
    assert!(
        finger_excursions <= 20,
        "{finger_excursions} of 20000 finger samples beyond 1 mm of a stop"
    );
    assert!(
        seed >= 150,
        "episodes should end by success or after 50 steps ({seed} ended)"
    );
}
