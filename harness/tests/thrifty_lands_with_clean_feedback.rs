//! ThriftyDAgger on the lunar lander with clean demos and clean feedback reaches at least 50% success
//! after a short budget, and its bookkeeping adds up.

use harness::env::EnvKind;
use harness::noise::NoiseSpec;
use harness::run::{execute, Method, RunConfig, SettingOverrides};

#[test]
fn thrifty_lands_the_lander_with_clean_feedback() {
    let mut config = RunConfig::new(EnvKind::Lander, Method::Thrifty);
    config.demo_noise = NoiseSpec::CLEAN.into();
    config.feedback_noise = NoiseSpec::CLEAN.into();
    config.settings =
        SettingOverrides::from_pairs(&["iterations=1", "steps_per_iteration=600"]).unwrap();
    let r = execute(&config, &|_| {}).unwrap();
    eprintln!(
        "success {} return {:.1} expert {} robot {}",
        r.success_rate, r.mean_return, r.expert_steps, r.robot_steps
    );
    assert!(r.success_rate >= 0.5, "success rate {}", r.success_rate);
    assert_eq!(r.iterations.len(), 2);
    let online = &r.iterations[1];
    assert_eq!(r.expert_steps, online.expert_steps);
    assert_eq!(r.robot_steps, online.robot_steps);
    assert!(
        online.expert_steps + online.robot_steps >= 600,
        "iteration collected too few steps"
    );
    // Every switch to the expert is by novelty or risk; switches back never exceed switches to.
    assert!(r.switches.back <= r.switches.novelty + r.switches.risk);
    // Clean feedback: no corrupted labels, and every online expert label is in the buffer.
    assert_eq!(r.labels.noisy_labels, 0);
    assert_eq!(r.labels.label_error_mean, 0.0);
    let demo_steps = r.labels.buffer_size - r.expert_steps;
    assert!(demo_steps > 0);
}
