//! How the heuristic ends its windy lander episodes: success rate, how the episodes ended
//! (crashed, out of bounds, at rest, time limit) and whether a leg had touched the ground before,
//! the first touchdown's |x| and |vx| (observation units) and how often the legs' contact toggled.
//! Seeds 0..N-1, no action noise. `python scripts/lander_wind_probe.py W T N` prints the same for
//! Gymnasium (in the parity venv of `scripts/parity.sh`).
//!
//! `cargo run --release -p harness --example lander_wind_probe -- W T N`

use std::collections::BTreeMap;

use harness::env::lander::LanderOutcome;
use harness::env::{Env, Expert, LanderExpert, LunarLander, Wind};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("usage: lander_wind_probe W T N"))
        .collect();
    let [w, t, n] = args[..] else {
        panic!("usage: lander_wind_probe W T N");
    };
    let wind = Wind::new(w as f32, t as f32).expect("a valid wind");
    let mut env = LunarLander::with_wind(wind).expect("a valid wind");
    let n = n as u64;
    let (mut ends, mut successes, mut toggles) = (BTreeMap::new(), 0, 0);
    let mut touchdowns: Vec<(f32, f32)> = Vec::new();
    for seed in 0..n {
        let mut obs = env.reset(seed);
        let (mut ret, mut first, mut prev) = (0.0f64, None, false);
        loop {
            let step = env.step(&LanderExpert.act(&obs)).expect("a valid action");
            ret += f64::from(step.reward);
            let contact = step.obs[6] > 0.5 || step.obs[7] > 0.5;
            if contact && first.is_none() {
                first = Some((step.obs[0].abs(), step.obs[2].abs()));
            }
            toggles += usize::from(contact != prev);
            prev = contact;
            if step.terminated || step.truncated {
                break;
            }
            obs = step.obs;
        }
        let end = match env.outcome() {
            Some(LanderOutcome::Crashed) => "crash",
            Some(LanderOutcome::OutOfBounds) => "oob",
            Some(LanderOutcome::Landed) => "rest",
            _ => "time",
        };
        let key = format!("{end}+{}", if first.is_some() { "touched" } else { "air" });
        *ends.entry(key).or_insert(0) += 1;
        successes += usize::from(ret >= 200.0);
        touchdowns.extend(first);
    }
    let k = touchdowns.len().max(1) as f32;
    let mean = |f: fn(&(f32, f32)) -> f32| touchdowns.iter().map(f).sum::<f32>() / k;
    let ends: Vec<String> = ends.iter().map(|(e, c)| format!("{e} {c}")).collect();
    println!(
        "success {:.2}; ends {}",
        successes as f64 / n as f64,
        ends.join(" ")
    );
    println!(
        "first touchdown: |x| mean {:.3}, |vx| mean {:.3}; contact toggles per episode {:.1}",
        mean(|p| p.0),
        mean(|p| p.1),
        toggles as f64 / n as f64
    );
}
