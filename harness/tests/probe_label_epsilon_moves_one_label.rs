//! `probe_label_epsilon` (the chaos-floor probe) moves exactly one online label of the training
//! buffer by ε and leaves the filter's label metrics alone; out-of-range values are errors.

mod support;

use harness::env::EnvKind;
use harness::noise::NoiseSpec;
use harness::run::{execute, Method, RunConfig, SettingOverrides};

fn config(env: EnvKind, epsilon: Option<&str>) -> RunConfig {
    let mut config = RunConfig::new(env, Method::Thrifty);
    config.seed = 2;
    config.feedback_noise = NoiseSpec::CLEAN.into();
    let mut settings = support::short_run_settings();
    if let Some(e) = epsilon {
        settings = settings
            .merged(&SettingOverrides::from_pairs(&[format!("probe_label_epsilon={e}")]).unwrap());
    }
    config.settings = settings;
    config
}

#[test]
fn epsilon_moves_one_training_label_and_no_label_metric() {
    for env in [EnvKind::Lander, EnvKind::Panda] {
        let plain = execute(&config(env, None), &|_| {}).unwrap();
        let probed = execute(&config(env, Some("0.001")), &|_| {}).unwrap();
        let (p, q) = (
            plain.diagnostics.as_ref().unwrap(),
            probed.diagnostics.as_ref().unwrap(),
        );
        // Clean feedback and no filter: every online label in the buffer is the clean action,
        // but for the one the probe moved by ε.
        assert_eq!(p.online_label_error_mean, 0.0, "{env}");
        assert!(p.online_labels > 0, "{env}: no online label to move");
        let moved = q.online_label_error_mean * q.online_labels as f64;
        assert!((moved - 0.001).abs() < 1e-6, "{env}: moved {moved}");
        // The label metrics describe what the filter admitted, which the probe does not touch.
        assert_eq!(
            probed.labels.online.online_error_admitted,
            Some(0.0),
            "{env}"
        );
        assert_eq!(
            probed.labels.online.clean_labels_altered,
            Some(0.0),
            "{env}"
        );
        assert_eq!(
            probed.settings.as_ref().unwrap().probe_label_epsilon,
            0.001,
            "{env}: the result records the probe"
        );
        assert_eq!(plain.settings.as_ref().unwrap().probe_label_epsilon, 0.0);
    }
}

#[test]
fn out_of_range_epsilons_are_errors_naming_the_setting() {
    for bad in ["0.5", "-0.2", "NaN"] {
        let err = config(EnvKind::Lander, Some(bad)).resolve();
        let msg = match err {
            Ok(_) => panic!("probe_label_epsilon={bad} was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(msg.contains("probe_label_epsilon"), "{bad}: {msg}");
    }
}
