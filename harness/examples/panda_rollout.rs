//! Rolls out the scripted expert (or uniform random actions) in the Panda pick-and-place
//! environment and prints success rate, mean return, mean episode length and env steps/s.
//!
//! `cargo run --release -p harness --example panda_rollout -- [expert|random] [episodes] [seed] [verbose]`

use std::time::Instant;

use harness::env::panda::{PandaConfig, PandaExpert, PandaPickAndPlace};
use harness::env::{Env, Expert};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let policy = args.get(1).map_or("expert", String::as_str).to_string();
    let episodes: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let verbose = args.get(4).is_some();
    let mut cfg = PandaConfig::default();
    let f = |name: &str, v: &mut f32| {
        if let Some(x) = std::env::var(name).ok().and_then(|s| s.parse().ok()) {
            *v = x;
        }
    };
    f("CF", &mut cfg.contact_frequency);
    f("CZ", &mut cfg.contact_damping_ratio);
    f("AK", &mut cfg.arm_stiffness);
    f("AD", &mut cfg.arm_damping);
    f("FK", &mut cfg.finger_stiffness);
    f("FD", &mut cfg.finger_damping);
    f("FM", &mut cfg.finger_mass);
    f("FA", &mut cfg.finger_armature);
    f("AA", &mut cfg.arm_armature);
    if let Some(n) = std::env::var("SUB")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        cfg.substeps = n;
        cfg.dt = 0.04 / n as f32;
    }
    if let Some(n) = std::env::var("IT")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        cfg.solver_iterations = n;
    }
    if let Some(n) = std::env::var("PGS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        cfg.pgs_iterations = n;
    }
    let mut env = PandaPickAndPlace::with_config(cfg).expect("valid config");
    let expert = PandaExpert::default();
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut successes, mut total_steps, mut total_return) = (0u64, 0u64, 0.0f64);
    let start = Instant::now();
    for ep in 0..episodes {
        let mut obs = env.reset(seed + ep);
        let mut ret = 0.0f64;
        loop {
            let action = if policy == "random" {
                (0..4).map(|_| rng.random_range(-1.0f32..1.0)).collect()
            } else {
                expert.act(&obs)
            };
            if verbose {
                println!(
                    "ep {ep} t {} phase {} ee {:.3?} w {:.4} obj {:.3?} goal {:.3?} a {:.2?}",
                    env.episode_steps(),
                    expert.phase_names()[expert.phase(&obs)],
                    &obs[0..3],
                    obs[6],
                    &obs[7..10],
                    &obs[19..22],
                    action
                );
            }
            let step = env.step(&action).expect("valid action");
            total_steps += 1;
            ret += f64::from(step.reward);
            obs = step.obs;
            if step.terminated || step.truncated {
                if step.success {
                    successes += 1;
                }
                if verbose {
                    println!(
                        "ep {ep} end success {} steps {}",
                        step.success,
                        env.episode_steps()
                    );
                }
                break;
            }
        }
        total_return += ret;
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "policy {policy} episodes {episodes} success {:.3} mean_return {:.2} mean_len {:.2} steps/s {:.0}",
        successes as f64 / episodes as f64,
        total_return / episodes as f64,
        total_steps as f64 / episodes as f64,
        total_steps as f64 / secs
    );
}
