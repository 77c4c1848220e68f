//! Prints one lunar-lander episode under the scripted expert, step by step.
//!
//! `cargo run --release -p harness --example lander_trace -- [SEED]`

use harness::env::{Env, Expert, LanderExpert, LunarLander};

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut env = LunarLander::new();
    let expert = LanderExpert;
    let mut obs = env.reset(seed);
    let mut episode_return = 0.0f64;
    loop {
        let action = expert.act(&obs);
        let phase = expert.phase_names()[expert.phase(&obs)];
        let step = match env.step(&action) {
            Ok(step) => step,
            Err(e) => {
                eprintln!("step failed: {e}");
                return;
            }
        };
        episode_return += f64::from(step.reward);
        let values: Vec<String> = step.obs.iter().map(|v| format!("{v:7.3}")).collect();
        println!(
            "{:4} {phase:16} a=[{:5.2} {:5.2}] obs=[{}] r={:8.3} return={:8.2}",
            env.elapsed_steps(),
            action[0],
            action[1],
            values.join(" "),
            step.reward,
            episode_return
        );
        if step.terminated || step.truncated {
            println!("outcome {:?}, return {episode_return:.2}", env.outcome());
            break;
        }
        obs = step.obs;
    }
}
