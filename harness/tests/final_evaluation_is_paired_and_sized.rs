//! The final evaluation runs `final_eval_episodes` layouts not solved at reset, the same layouts
//! for every method of one run seed, and reports its success with a Wilson interval.

use harness::env::EnvKind;
use harness::run::{execute, Method, Profile, RunConfig};

fn quick(env: EnvKind, method: Method, seed: u64) -> harness::run::RunResult {
    let mut c = RunConfig::new(env, method);
    c.profile = Profile::Quick;
    c.seed = seed;
    execute(&c, &|_| {}).expect("run succeeds")
}

#[test]
fn final_evaluation_is_sized_paired_and_carries_its_interval() {
    let bc = quick(EnvKind::Panda, Method::Bc, 3);
    let thrifty = quick(EnvKind::Panda, Method::Thrifty, 3);
    for r in [&bc, &thrifty] {
        let f = r.final_eval.expect("final evaluation recorded");
        assert_eq!(f.episodes, 10, "quick profile: 10 final episodes");
        assert_eq!(r.success_rate, f.success_rate);
        assert_eq!(f.success_rate, f.successes as f64 / f.episodes as f64);
        assert!(f.success_ci[0] <= f.success_rate && f.success_rate <= f.success_ci[1]);
        assert!(
            f.success_ci[1] - f.success_ci[0] > 0.1,
            "10 episodes cannot pin the rate"
        );
    }
    // Same layouts for both methods of the seed: the same layouts were skipped.
    assert_eq!(
        bc.final_eval.unwrap().skipped_solved_at_reset,
        thrifty.final_eval.unwrap().skipped_solved_at_reset
    );
    assert!(thrifty.expert_share > 0.0 && thrifty.expert_share < 1.0);
    assert_eq!(bc.expert_share, 0.0);
}
