//! Bad actions and out-of-episode steps are errors, never panics.

use harness::env::{make_env, make_expert, Env, EnvError, EnvKind, LunarLander};

#[test]
fn wrong_length_actions_are_errors() {
    let mut env = LunarLander::new();
    env.reset(0);
    assert_eq!(
        env.step(&[0.0]),
        Err(EnvError::ActionDim {
            expected: 2,
            got: 1
        })
    );
    assert_eq!(
        env.step(&[0.0, 0.0, 0.0]),
        Err(EnvError::ActionDim {
            expected: 2,
            got: 3
        })
    );
    assert_eq!(
        env.step(&[]),
        Err(EnvError::ActionDim {
            expected: 2,
            got: 0
        })
    );
    // The episode goes on after a rejected action.
    assert!(env.step(&[0.0, 0.0]).is_ok());
}

#[test]
fn non_finite_actions_are_errors() {
    let mut env = LunarLander::new();
    env.reset(0);
    assert!(matches!(
        env.step(&[f32::NAN, 0.0]),
        Err(EnvError::NonFiniteAction { index: 0, .. })
    ));
    assert!(matches!(
        env.step(&[0.0, f32::INFINITY]),
        Err(EnvError::NonFiniteAction { index: 1, .. })
    ));
    assert!(matches!(
        env.step(&[f32::NEG_INFINITY, 0.0]),
        Err(EnvError::NonFiniteAction { .. })
    ));
    assert!(env.step(&[0.0, 0.0]).is_ok());
}

#[test]
fn stepping_before_reset_or_after_the_end_is_an_error() {
    let mut env = LunarLander::new();
    assert_eq!(env.step(&[0.0, 0.0]), Err(EnvError::EpisodeOver));
    env.reset(3);
    loop {
        let step = env.step(&[0.0, 0.0]).expect("valid");
        if step.terminated || step.truncated {
            break;
        }
    }
    assert_eq!(env.step(&[0.0, 0.0]), Err(EnvError::EpisodeOver));
    // Reset starts a new episode.
    env.reset(4);
    assert!(env.step(&[0.0, 0.0]).is_ok());
}

#[test]
fn out_of_range_actions_are_clipped_not_rejected() {
    let mut a = LunarLander::new();
    let mut b = LunarLander::new();
    a.reset(9);
    b.reset(9);
    assert_eq!(
        a.step(&[5.0, -7.0]).expect("valid").obs,
        b.step(&[1.0, -1.0]).expect("valid").obs
    );
}

#[test]
fn factories_build_the_lander_and_report_missing_envs() {
    let mut env = make_env(EnvKind::Lander).expect("lander is built in");
    assert_eq!(
        (env.obs_dim(), env.act_dim(), env.max_episode_steps()),
        (8, 2, 1000)
    );
    let obs = env.reset(0);
    let expert = make_expert(EnvKind::Lander).expect("lander expert");
    assert_eq!(expert.act(&obs).len(), 2);
    assert_eq!(
        expert.act(&[]).len(),
        2,
        "a short observation is not a panic"
    );
    if let Err(e) = make_env(EnvKind::Panda) {
        assert_eq!(
            e,
            EnvError::Unavailable {
                kind: EnvKind::Panda
            }
        );
    }
}
