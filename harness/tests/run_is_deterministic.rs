//! Same config and seed → the same JSON result apart from `wall_seconds`; another seed → another one.

use harness::env::EnvKind;
use harness::noise::NoiseSpec;
mod support;

use harness::run::{execute, Method, RunConfig, RunResult};

fn short_run(method: Method, seed: u64) -> RunResult {
    let mut config = RunConfig::new(EnvKind::Lander, method);
    config.seed = seed;
    config.feedback_noise = NoiseSpec { sigma: 0.3, p: 0.5 }.into();
    config.settings = support::short_run_settings();
    execute(&config, &|_| {}).unwrap()
}

fn json_without_wall_clock(r: &RunResult) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap();
    v.as_object_mut().unwrap().remove("wall_seconds");
    v
}

#[test]
fn a_short_run_reproduces_bit_for_bit() {
    for method in [Method::Thrifty, Method::Full] {
        let a = short_run(method, 3);
        let b = short_run(method, 3);
        assert!(
            a.expert_steps > 0,
            "{method}: the short run collected no expert labels"
        );
        assert_eq!(
            json_without_wall_clock(&a),
            json_without_wall_clock(&b),
            "{method} is not deterministic"
        );
        let c = short_run(method, 4);
        assert_ne!(
            json_without_wall_clock(&a),
            json_without_wall_clock(&c),
            "{method}: the seed changes nothing"
        );
    }
}
