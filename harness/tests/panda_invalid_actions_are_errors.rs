//! Bad actions and out-of-episode steps are structured errors, never panics.

use harness::env::panda::PandaPickAndPlace;
use harness::env::{Env, EnvError};

#[test]
fn step_before_reset_is_an_error() {
    let mut env = PandaPickAndPlace::new();
    assert_eq!(env.step(&[0.0; 4]), Err(EnvError::EpisodeOver));
}

#[test]
fn wrong_length_and_non_finite_actions_are_errors() {
    let mut env = PandaPickAndPlace::new();
    env.reset(0);
    assert_eq!(
        env.step(&[0.0; 3]),
        Err(EnvError::ActionDim {
            expected: 4,
            got: 3
        })
    );
    assert_eq!(
        env.step(&[0.0; 5]),
        Err(EnvError::ActionDim {
            expected: 4,
            got: 5
        })
    );
    assert_eq!(
        env.step(&[]),
        Err(EnvError::ActionDim {
            expected: 4,
            got: 0
        })
    );
    assert!(matches!(
        env.step(&[0.0, f32::NAN, 0.0, 0.0]),
        Err(EnvError::NonFiniteAction { index: 1, .. })
    ));
    assert!(matches!(
        env.step(&[0.0, 0.0, 0.0, f32::INFINITY]),
        Err(EnvError::NonFiniteAction { index: 3, .. })
    ));
    // A rejected action does not advance the episode.
    assert_eq!(env.episode_steps(), 0);
    assert!(env.step(&[0.0; 4]).is_ok());
}

#[test]
fn step_after_the_episode_ended_is_an_error() {
    let mut env = PandaPickAndPlace::new();
    env.reset_with_layout([0.1, 0.1], [-0.2, -0.2, 0.3]);
    let mut last = None;
    for _ in 0..50 {
        last = Some(env.step(&[0.0; 4]).expect("step"));
    }
    let last = last.expect("stepped");
    assert!(last.truncated && !last.terminated && last.reward == -1.0);
    assert_eq!(env.step(&[0.0; 4]), Err(EnvError::EpisodeOver));
    // Success terminates: a goal at the cube ends the first step.
    env.reset_with_layout([0.1, 0.1], [0.1, 0.1, 0.02]);
    let s = env.step(&[0.0; 4]).expect("step");
    assert!(s.terminated && s.success && s.reward == 0.0);
    assert_eq!(env.step(&[0.0; 4]), Err(EnvError::EpisodeOver));
    // A new reset starts over.
    env.reset(1);
    assert!(env.step(&[0.0; 4]).is_ok());
}
