//! Prints one lander episode under the expert, step by step (debugging aid).
use harness::env::{Env, Expert, LanderExpert, LunarLander};

fn main() {
    let seed: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut env = LunarLander::new();
    let expert = LanderExpert;
    let mut obs = env.reset(seed);
    println!("masses {:?}", env.debug_masses());
    let mut ret = 0.0f64;
    for t in 0..1000 {
        let a = expert.act(&obs);
        let s = env.step(&a).expect("valid action");
        ret += f64::from(s.reward);
        println!(
            "{t:4} sp={:.3?} legs={:.3?} a=[{:5.2} {:5.2}] obs=[{}] r={:8.3} ret={:8.2}",
            env.debug_speeds(),
            env.debug_leg_angles(),
            a[0],
            a[1],
            s.obs.iter().map(|v| format!("{v:7.3}")).collect::<Vec<_>>().join(" "),
            s.reward,
            ret
        );
        if s.terminated || s.truncated {
            println!("outcome {:?}", env.outcome());
            break;
        }
        obs = s.obs;
    }
}
