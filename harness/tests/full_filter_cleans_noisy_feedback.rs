//! Under feedback noise σ = 0.5, p = 0.5 the full Consistency-IL method admits cleaner labels than
//! ThriftyDAgger on the same seed, and the filter's counts are consistent.

use harness::env::EnvKind;
use harness::noise::NoiseSpec;
use harness::run::{execute, Method, RunConfig, RunResult, SettingOverrides};

fn run(method: Method) -> RunResult {
    let mut config = RunConfig::new(EnvKind::Lander, method);
    config.demo_noise = NoiseSpec::CLEAN.into();
    config.feedback_noise = NoiseSpec { sigma: 0.5, p: 0.5 }.into();
    config.seed = 1;
    config.settings = SettingOverrides::from_pairs(&[
        "iterations=2",
        "steps_per_iteration=800",
        "eval_episodes=2",
    ])
    .unwrap();
    execute(&config, &|_| {}).unwrap()
}

#[test]
fn full_method_has_lower_label_error_than_thrifty() {
    let thrifty = run(Method::Thrifty);
    let full = run(Method::Full);
    eprintln!(
        "label error: thrifty {:.4}, full {:.4}; filter {:?}",
        thrifty.labels.label_error_mean, full.labels.label_error_mean, full.filter
    );
    assert!(thrifty.labels.noisy_labels > 0 && full.labels.noisy_labels > 0);
    assert!(
        full.labels.label_error_mean < thrifty.labels.label_error_mean,
        "full {} vs thrifty {}",
        full.labels.label_error_mean,
        thrifty.labels.label_error_mean
    );
    // Both record the learner's policy as a reference for every online label; only the consensus
    // rule has a consensus ceiling.
    for r in [&thrifty, &full] {
        let p = r
            .labels
            .policy_ceiling
            .expect("online runs record the policy ceiling");
        assert_eq!(p.supported_share, 1.0);
        assert!(p.reference_error_q50 <= p.reference_error_q90);
        assert!(p.admitted_ratio_best.is_some_and(|x| x <= 1.0));
    }
    assert!(thrifty.labels.ceiling.is_none() && full.labels.ceiling.is_some());
    // ThriftyDAgger admits every noisy label; the filter accounts for every one of its noisy labels.
    assert_eq!(thrifty.labels.noisy_admitted, thrifty.labels.noisy_labels);
    let l = full.labels;
    assert_eq!(
        l.noisy_admitted + l.noisy_corrected + l.noisy_discarded,
        l.noisy_labels
    );
    let f = full.filter;
    assert!(
        f.kept + f.corrected + f.requeried + f.discarded > 0,
        "the filter decided nothing: {f:?}"
    );
    assert_eq!(
        f.kept + f.corrected + f.requeried + f.discarded + f.passed_through,
        full.iterations
            .iter()
            .map(|i| {
                let c = i.filter;
                c.kept + c.corrected + c.requeried + c.discarded + c.passed_through
            })
            .sum::<u64>()
    );
}
