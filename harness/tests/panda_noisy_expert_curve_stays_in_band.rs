//! Issue 11: under executed action noise the plain P-controller expert must succeed about as often
//! as on panda-gym (45% of episodes at sigma 0.3). A gravity-compensated arm with coarse collision
//! detection gave 23% here, the 170 N finger force limit 66%; this guards against either.

use harness::env::panda::PandaPickAndPlace;
use harness::env::parity::panda_noisy_expert;

#[test]
fn the_noisy_expert_curve_at_sigma_0_3_stays_in_its_band() {
    let mut env = PandaPickAndPlace::new();
    let p = panda_noisy_expert(&mut env, 0.3, 100, 0).expect("valid sigma");
    assert_eq!(
        p.successes + p.never_lifted + p.dropped + p.carried_not_placed,
        100
    );
    let rate = p.success_rate();
    assert!(
        // panda-gym's 45% (the target is ±0.08 over 200 episodes), widened for the sampling
        // error of 100 episodes; 56% here on seeds 0..99.
        (0.35..=0.65).contains(&rate),
        "success at sigma 0.3: {rate} ({p:?})"
    );
    // Most failures are grasps that never happen, as on panda-gym (37% of episodes there).
    assert!(p.never_lifted <= 50, "{p:?}");
}

#[test]
fn the_clean_plain_expert_still_solves_the_task() {
    let mut env = PandaPickAndPlace::new();
    let p = panda_noisy_expert(&mut env, 0.0, 50, 0).expect("valid sigma");
    assert!(p.successes >= 48, "{p:?}");
}
