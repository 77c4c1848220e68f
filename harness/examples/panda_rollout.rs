//! Rolls out the scripted expert (or uniform random actions) in the Panda pick-and-place
//! environment and prints success rate, mean return, mean episode length, env steps/s and the
//! fraction of episodes already solved at reset.
//!
//! `cargo run --release -p harness --example panda_rollout -- [expert|random] [episodes] [seed] [random_prefix] [verbose]`
//!
//! `random_prefix` (default 0): the expert only takes over after this many random steps (a
//! measure of how well it recovers from states it would not visit itself). Physics settings can
//! be overridden for experiments with the environment variables `SUB` (physics steps per env
//! step), `IT` (solver iterations), `PGS` (PGS sweeps), `AK`/`AD` (arm motor stiffness and
//! damping), `FK`/`FD`/`FM` (finger motor stiffness, damping, finger mass), `CF`/`CZ` (contact
//! frequency and damping ratio).

use std::time::Instant;

use harness::env::panda::{PandaConfig, PandaExpert, PandaPickAndPlace, SUCCESS_DISTANCE};
use harness::env::{Env, Expert};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn config_from_env() -> PandaConfig {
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
    let u = |name: &str| {
        std::env::var(name)
            .ok()
            .and_then(|s| s.parse::<usize>().ok())
    };
    if let Some(n) = u("SUB") {
        cfg.substeps = n;
        cfg.dt = 0.04 / n as f32;
    }
    if let Some(n) = u("IT") {
        cfg.solver_iterations = n;
    }
    if let Some(n) = u("PGS") {
        cfg.pgs_iterations = n;
    }
    cfg
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let policy = args.get(1).map_or("expert", String::as_str).to_string();
    let episodes: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let prefix: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(0);
    let verbose = args.get(5).is_some();
    let mut env = PandaPickAndPlace::with_config(config_from_env()).expect("valid config");
    let expert = PandaExpert::default();
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
    let (mut successes, mut total_steps, mut total_return) = (0u64, 0u64, 0.0f64);
    let mut solved_at_reset = 0u64;
    let start = Instant::now();
    for ep in 0..episodes {
        let mut obs = env.reset(seed + ep);
        let d: f32 = (0..3)
            .map(|k| (obs[7 + k] - obs[19 + k]).powi(2))
            .sum::<f32>()
            .sqrt();
        solved_at_reset += u64::from(d < SUCCESS_DISTANCE);
        let mut ret = 0.0f64;
        loop {
            let action = if policy == "random" || env.episode_steps() < prefix {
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
                successes += u64::from(step.success);
                break;
            }
        }
        total_return += ret;
    }
    let secs = start.elapsed().as_secs_f64();
    let n = episodes.max(1) as f64;
    println!(
        "policy {policy} random_prefix {prefix} episodes {episodes} success {:.3} mean_return {:.2} \
         mean_len {:.2} steps/s {:.0} solved_at_reset {:.3}",
        successes as f64 / n,
        total_return / n,
        total_steps as f64 / n,
        total_steps as f64 / secs,
        solved_at_reset as f64 / n,
    );
}
