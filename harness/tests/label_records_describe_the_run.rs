//! `Trainer::record_labels` (behind `consistency-il run --dump-labels`) records every online label
//! without changing the run, and its records add up to the run's own label metrics.

mod support;

use harness::env::EnvKind;
use harness::noise::NoiseSpec;
use harness::run::{execute, Method, RunConfig, RunResult, Trainer};

fn config(method: Method) -> RunConfig {
    let mut config = RunConfig::new(EnvKind::Lander, method);
    config.seed = 4;
    config.feedback_noise = NoiseSpec { sigma: 0.3, p: 0.5 }.into();
    config.settings = support::short_run_settings();
    config
}

fn without_wall_clock(r: &RunResult) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap();
    v.as_object_mut().unwrap().remove("wall_seconds");
    v
}

#[test]
fn recorded_labels_match_the_run_and_leave_it_unchanged() {
    for method in [Method::Thrifty, Method::Full] {
        let config = config(method);
        let plain = execute(&config, &|_| {}).unwrap();
        let (mut env, expert) = support::env(config.env);
        let mut trainer = Trainer::bootstrap(
            config.resolve().unwrap(),
            env.as_mut(),
            expert.as_ref(),
            &|_| {},
        )
        .unwrap();
        assert!(trainer.take_label_records().is_empty());
        trainer.record_labels();
        while trainer.rounds_left() > 0 {
            trainer.round().unwrap();
        }
        let records = trainer.take_label_records();
        let recorded = trainer.finish().unwrap();
        assert_eq!(
            without_wall_clock(&plain),
            without_wall_clock(&recorded),
            "{method}: recording labels changed the run"
        );
        let l = &recorded.labels.online;
        assert!(!records.is_empty(), "{method}: no online label recorded");
        assert_eq!(records.len() as u64, l.online_labels_seen, "{method}");
        assert_eq!(
            records.iter().filter(|r| r.corrupted).count() as u64,
            l.corrupted,
            "{method}"
        );
        let admitted = records.iter().filter(|r| r.admitted.is_some()).count();
        let share = admitted as f64 / records.len() as f64;
        assert!(
            (share - l.admitted_share.unwrap()).abs() < 1e-12,
            "{method}"
        );
        for r in &records {
            assert_eq!(r.raw.len(), 2, "{method}: lander actions have 2 dimensions");
            assert_eq!(r.policy.len(), 2);
            assert!(r.novelty.is_finite() && r.novelty >= 0.0);
            let noise = r
                .raw
                .iter()
                .zip(&r.clean)
                .map(|(a, b)| f64::from(a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!((noise - r.noise).abs() < 1e-6);
        }
        // Only the consensus rule has a consensus; ThriftyDAgger admits every label unchanged.
        match method {
            Method::Thrifty => {
                assert!(records.iter().all(|r| r.consensus.is_none()));
                assert!(records.iter().all(|r| r.admitted.as_ref() == Some(&r.raw)));
            }
            _ => assert!(records.iter().any(|r| r.consensus.is_some())),
        }
    }
}
