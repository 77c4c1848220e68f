//! `--rule auto` in the learning loop: every online episode's branch is recorded in the result
//! with the final statistics, clean feedback alters at most 1% of the labels, and recorded sparse
//! gross errors take the gross-error branch and leave the admitted labels cleaner; the
//! `probe_truth = "drop-corrupted"` probe admits no corrupted label.

mod support;

use harness::env::EnvKind;
use harness::noise::{Noise, NoiseSpec};
use harness::run::{execute, Method, NoiseSemantics, RuleFamily, RunConfig, SettingOverrides};

fn config(method: Method, feedback: impl Into<Noise>, extra: &[&str]) -> RunConfig {
    let mut config = RunConfig::new(EnvKind::Panda, method);
    config.seed = 1001;
    config.rule = RuleFamily::Auto;
    config.feedback_noise = feedback.into();
    config.noise_semantics = NoiseSemantics::Recorded;
    // Enough evidence for the table within a short run.
    let mut pairs = vec![
        "auto.min_supported=60".to_string(),
        "auto.min_references=60".to_string(),
    ];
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

fn lag(semantics: NoiseSemantics, extra: &[&str]) -> RunConfig {
    let mut c = config(Method::Full, "lag".parse::<Noise>().unwrap(), extra);
    c.noise_semantics = semantics;
    c
}

/// A recorded-lag run long enough for the dynamics models (the short run's 40 + 20 steps are
/// too few to fit them), with `extra` settings.
fn fitted_recorded_lag(extra: &[&str]) -> harness::run::RunResult {
    let mut pairs = vec!["bc_initial_steps=400", "bc_steps_per_iteration=200"];
    pairs.extend_from_slice(extra);
    execute(&lag(NoiseSemantics::Recorded, &pairs), &|_| {}).unwrap()
}

#[test]
fn labels_recorded_late_are_replaced_by_what_their_transitions_show() {
    // The check alone: the Huber loss changes the policy, hence which labels a short run collects
    // and when the check opens (with it, this run's admitted/raw is 1.03; at the paper budget
    // 0.45-0.70).
    let r = fitted_recorded_lag(&["auto.huber_delta=0"]);
    let auto = r.auto.as_ref().expect("auto records its choices");
    assert!(
        auto.transition_branches.iter().any(|b| b == "inconsistent"),
        "{:?} {:?}",
        auto.transition_branches,
        auto.transition_stats
    );
    let stats = auto.transition_stats.expect("transition statistics");
    assert!(stats.excess() > 0.04 && stats.worse_share > stats.better_share);
    // From the episode the check opens, the replaced labels are nearer the clean ones.
    assert!(r.labels.noisy_corrected > 0);
    let l = &r.labels.online;
    let ratio = l.online_error_admitted.unwrap() / l.online_error_raw.unwrap();
    assert!(ratio < 1.0, "admitted/raw {ratio}");
}

#[test]
fn labels_that_ran_pass_the_transition_check_and_stay_as_they_came() {
    // Under executed lag every label is what the robot did: the check stays consistent and the
    // run is bit for bit the run without it.
    let r = execute(&lag(NoiseSemantics::Executed, &[]), &|_| {}).unwrap();
    let auto = r.auto.as_ref().expect("auto records its choices");
    assert!(auto.transition_branches.iter().any(|b| b == "consistent"));
    assert!(
        !auto.transition_branches.iter().any(|b| b == "inconsistent"),
        "{:?} {:?}",
        auto.transition_branches,
        auto.transition_stats
    );
    let off = execute(
        &lag(NoiseSemantics::Executed, &["auto.transition_check=false"]),
        &|_| {},
    )
    .unwrap();
    assert!(off.auto.as_ref().unwrap().transition_branches.is_empty());
    assert_eq!(r.success_rate, off.success_rate);
    assert_eq!(r.labels, off.labels);
}

#[test]
fn labels_admitted_before_the_check_opens_are_judged_when_it_does() {
    // The same recorded-lag run with and without judging the buffer's earlier labels: the labels
    // admitted before the check opened are replaced too, so the buffer's online labels end nearer
    // the clean ones.
    let (on, off) = (
        fitted_recorded_lag(&["auto.transition_relabel_buffer=true"]),
        fitted_recorded_lag(&["auto.transition_relabel_buffer=false"]),
    );
    let branches = &off.auto.as_ref().unwrap().transition_branches;
    let first_open = branches.iter().position(|b| b == "inconsistent");
    assert!(first_open.is_some_and(|i| i > 0), "{branches:?}");
    let buffer_error =
        |r: &harness::run::RunResult| r.diagnostics.as_ref().unwrap().online_label_error_mean;
    assert!(
        buffer_error(&on) < buffer_error(&off),
        "{} vs {}",
        buffer_error(&on),
        buffer_error(&off)
    );
}

#[test]
fn a_margin_keeps_the_labels_no_farther_from_their_implied_action_than_the_models_err() {
    // Recorded lag opens the check; with a margin no label can pass, nothing is replaced and the
    // run is the run without the check, bit for bit, while the result says why.
    let (wide, off) = (
        fitted_recorded_lag(&["auto.transition_margin=1000000"]),
        fitted_recorded_lag(&["auto.transition_check=false"]),
    );
    let auto = wide.auto.as_ref().unwrap();
    assert!(auto.transition_branches.iter().any(|b| b == "inconsistent"));
    let rule = auto.transition_replace.expect("the replacement rule");
    assert!(rule.min_distance > 0.0 && rule.tau > 0.0, "{rule:?}");
    assert_eq!(wide.labels, off.labels);
    assert_eq!(wide.success_rate, off.success_rate);
}

#[test]
fn a_huber_delta_bounds_the_online_loss_after_the_filter() {
    let with = execute(
        &lag(NoiseSemantics::Executed, &["auto.huber_delta=0.3"]),
        &|_| {},
    )
    .unwrap();
    let w = with.diagnostics.as_ref().unwrap().update_weights;
    let w = w.expect("the Huber update records its gradient factors");
    assert!(w.online_labels > 0);
    // Labels far from the policy get a gradient factor below 1.
    assert!(w.weight_corrupted.unwrap() < 1.0, "{w:?}");
    let without = execute(
        &lag(NoiseSemantics::Executed, &["auto.huber_delta=0"]),
        &|_| {},
    )
    .unwrap();
    assert!(without
        .diagnostics
        .as_ref()
        .unwrap()
        .update_weights
        .is_none());
    let bad = lag(NoiseSemantics::Executed, &["auto.huber_delta=-1"]);
    assert!(execute(&bad, &|_| {}).is_err());
}
