//! `--rule auto` in the learning loop: every online episode's branch is recorded in the result
//! with the final statistics, clean feedback alters at most 1% of the labels, and recorded sparse
//! gross errors take the gross-error branch and leave the admitted labels cleaner; the
//! `probe_truth = "drop-corrupted"` probe admits no corrupted label.

mod support;

use harness::env::EnvKind;
use harness::noise::NoiseSpec;
use harness::run::{execute, Method, NoiseSemantics, RuleFamily, RunConfig, SettingOverrides};

fn config(method: Method, feedback: NoiseSpec, extra: &[&str]) -> RunConfig {
    let mut config = RunConfig::new(EnvKind::Panda, method);
    config.seed = 1001;
    config.rule = RuleFamily::Auto;
    config.feedback_noise = feedback.into();
    config.noise_semantics = NoiseSemantics::Recorded;
    // Enough evidence for the table within a short run.
    let mut pairs = vec!["auto.min_supported=60".to_string()];
    pairs.extend(extra.iter().map(|p| p.to_string()));
    config.settings =
        support::short_run_settings().merged(&SettingOverrides::from_pairs(&pairs).unwrap());
    config
}

#[test]
fn clean_feedback_is_left_alone_and_every_choice_is_recorded() {
    let r = execute(
        &config(Method::Full, NoiseSpec { sigma: 0.0, p: 0.0 }, &[]),
        &|_| {},
    )
    .unwrap();
    let auto = r.auto.as_ref().expect("auto records its choices");
    assert!(!auto.branches.is_empty());
    assert_eq!(auto.branches[0], "gathering");
    let stats = auto.stats.expect("statistics after the first episode");
    assert!(stats.supported > 0 && stats.supported <= stats.steps);
    let altered = r
        .labels
        .online
        .clean_labels_altered
        .expect("clean labels seen");
    assert!(altered <= 0.01, "clean labels altered {altered}");
}

#[test]
fn sparse_gross_errors_take_the_gross_error_branch() {
    let r = execute(
        &config(
            Method::Full,
            NoiseSpec {
                sigma: 1.0,
                p: 0.25,
            },
            &[],
        ),
        &|_| {},
    )
    .unwrap();
    let auto = r.auto.as_ref().expect("auto records its choices");
    assert!(
        auto.branches.iter().any(|b| b == "gross-errors"),
        "{:?} {:?}",
        auto.branches,
        auto.stats
    );
    let l = &r.labels.online;
    let ratio = l.online_error_admitted.unwrap() / l.online_error_raw.unwrap();
    assert!(ratio < 0.9, "admitted/raw {ratio}");
}

#[test]
fn the_drop_corrupted_probe_admits_no_corrupted_label() {
    let mut c = config(
        Method::Thrifty,
        NoiseSpec {
            sigma: 1.0,
            p: 0.25,
        },
        &["probe_truth=drop-corrupted"],
    );
    c.rule = RuleFamily::Consensus;
    let r = execute(&c, &|_| {}).unwrap();
    assert!(r.labels.noisy_labels > 0);
    assert_eq!(r.labels.noisy_admitted + r.labels.noisy_corrected, 0);
    assert!(r.auto.is_none());
}
