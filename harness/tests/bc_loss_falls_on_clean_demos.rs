//! Behavioural cloning of the ensemble on clean Panda expert demonstrations: the loss falls, the policy
//! fits the labels, and seeded initialisation is reproducible.

mod support;

use harness::env::EnvKind;
use harness::models::{EnsembleConfig, EnsemblePolicy};
use rand::rngs::StdRng;
use rand::SeedableRng;

#[test]
fn bc_loss_falls_and_seeded_weights_reproduce() {
    let (mut env, expert) = support::env(EnvKind::Panda);
    let demos = support::expert_demos(env.as_mut(), expert.as_ref(), 10, 0);
    let s_dim = env.policy_obs_dim();
    let (mut obs, mut act) = (Vec::new(), Vec::new());
    for (o, a) in &demos {
        for t in 0..a.len() {
            obs.extend_from_slice(&o[t][..s_dim]);
            act.extend_from_slice(&a[t]);
        }
    }
    let (low, high) = env.action_bounds();
    let make = |seed| {
        EnsemblePolicy::new(
            s_dim,
            env.act_dim(),
            &low,
            &high,
            EnsembleConfig::default(),
            &mut StdRng::seed_from_u64(seed),
        )
        .unwrap()
    };
    let mut policy = make(1);
    let before = policy.mean_squared_error(&obs, &act).unwrap();
    let losses = policy
        .train(&obs, &act, 300, &mut StdRng::seed_from_u64(2))
        .unwrap();
    let after = policy.mean_squared_error(&obs, &act).unwrap();
    let head: f32 = losses[..20].iter().sum::<f32>() / 20.0;
    let tail: f32 = losses[losses.len() - 20..].iter().sum::<f32>() / 20.0;
    eprintln!("BC loss {head:.4} -> {tail:.4}; data MSE {before:.4} -> {after:.4}");
    assert!(tail < 0.3 * head, "BC loss did not fall: {head} -> {tail}");
    assert!(
        after < 0.3 * before,
        "policy does not fit the demos: {before} -> {after}"
    );

    // Same seed → same weights and predictions; another seed → different ones.
    let probe = &obs[..s_dim * 3];
    assert_eq!(
        make(1).predict(probe).unwrap(),
        make(1).predict(probe).unwrap()
    );
    assert_ne!(
        make(1).predict(probe).unwrap(),
        make(7).predict(probe).unwrap()
    );
    let mut again = make(1);
    again
        .train(&obs, &act, 300, &mut StdRng::seed_from_u64(2))
        .unwrap();
    assert_eq!(
        again.predict(probe).unwrap(),
        policy.predict(probe).unwrap(),
        "training is not reproducible"
    );
    // Novelty is non-negative and ensemble members disagree before training.
    assert!(make(3)
        .predict(probe)
        .unwrap()
        .novelty
        .iter()
        .all(|&n| n > 0.0));
}
