//! Rest probe for the lander (issue 11, σ 0.5): the Rapier counterpart of
//! `scripts/lander_rest_probe.py` (Gymnasium / Box2D), with the same output.
//!
//! `cargo run --release -p harness --example lander_rest_probe -- [--seed 0] [--after 15]
//! [--kick 0.75] [--kicks 1] [--steps-after 40] [--episodes 200] [--sigma 0.5] [--no-stats]`
//!
//! Part 1 (kick): the clean expert lands seed S; once both legs have touched for K steps, one
//! side-engine command `a1` is executed for `kicks` steps (main engine off), then the expert's own
//! action again; every step prints the end-of-step speeds of hull and legs as multiples of the rest
//! tolerances (0.01 units/s, 2°/s) and whether all six are below them.
//! Part 2 (statistics): at σ (same noise as `noisy_expert_curve`), over landed steps (both leg flags
//! set in the observation the action was chosen from), the fraction whose end-of-step speeds are all
//! below the tolerances, for steps with a side-engine fire (|a1| > 0.5) and without, and how often
//! each of the six speeds is over its tolerance. With `TRACE=1` set, episode 0's landed steps are
//! printed one per line.

use harness::env::lander::{REST_ANGULAR_SPEED, REST_LINEAR_SPEED};
use harness::env::{Env, Expert, LanderExpert, LunarLander};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// As in `harness::env::parity` (the noise stream of `noisy_expert_curve`).
const NOISE_SEED_MIX: u64 = 0x6A09_E667_F3BC_C909;

type Speeds = [(f32, f32); 3];

fn scaled(env: &LunarLander) -> Speeds {
    env.body_speeds()
        .expect("reset first")
        .map(|(l, a)| (l / REST_LINEAR_SPEED, a / REST_ANGULAR_SPEED))
}

fn quiet(sp: &Speeds) -> bool {
    sp.iter().all(|&(l, a)| l < 1.0 && a < 1.0)
}

fn fmt(sp: &Speeds) -> String {
    sp.iter()
        .map(|(l, a)| format!("{l:7.2} {a:6.2}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn kick(env: &mut LunarLander, seed: u64, after: usize, a1: f32, kicks: usize, steps_after: usize) {
    let mut obs = env.reset(seed);
    let (mut both, mut n) = (0, 0);
    while both < after {
        let step = env.step(&LanderExpert.act(&obs)).expect("step");
        obs = step.obs;
        n += 1;
        both = if obs[6] > 0.5 && obs[7] > 0.5 {
            both + 1
        } else {
            0
        };
        if step.terminated || step.truncated {
            println!("seed {seed}: episode ended before the kick (step {n})");
            return;
        }
    }
    let (mh, m0, m1, ih) = env.body_masses().expect("reset first");
    println!(
        "seed {seed}: kick at step {}; masses hull {mh:.4} legs {m0:.4} {m1:.4}; hull inertia {ih:.4}",
        n + 1
    );
    println!(" step  action        | hull |v|/tol |w|/tol | leg0 ...        | leg1 ...        | quiet rest_steps");
    let mut rest = 0;
    for k in 0..kicks + steps_after {
        let mut a = LanderExpert.act(&obs);
        if k < kicks {
            a = vec![-1.0, a1];
        }
        let step = env.step(&a).expect("step");
        obs = step.obs;
        n += 1;
        let sp = scaled(env);
        rest = if quiet(&sp) { rest + 1 } else { 0 };
        println!(
            "{n:5} [{:5.2} {:5.2}] | {} | {} {rest}",
            a[0],
            a[1],
            fmt(&sp),
            u8::from(quiet(&sp))
        );
        if step.terminated || step.truncated {
            println!("at rest: {}", step.success);
            break;
        }
    }
}

fn stats(env: &mut LunarLander, sigma: f32, episodes: u64, seed: u64) {
    // fired -> [landed steps, quiet steps], and per speed the count over tolerance
    let mut counts = [[0usize; 2]; 2];
    let mut over = [[0usize; 6]; 2];
    let normal = Normal::new(0.0f32, sigma.max(1e-12)).expect("sigma");
    for i in 0..episodes {
        let s = seed + i;
        let mut rng = StdRng::seed_from_u64(s ^ NOISE_SEED_MIX);
        let mut obs = env.reset(s);
        loop {
            let mut a = LanderExpert.act(&obs);
            if sigma > 0.0 {
                for v in a.iter_mut() {
                    *v = (*v + normal.sample(&mut rng)).clamp(-1.0, 1.0);
                }
            }
            let landed = obs[6] > 0.5 && obs[7] > 0.5;
            let step = env.step(&a).expect("step");
            if landed && !step.terminated {
                let f = usize::from(a[1].abs() > 0.5);
                let sp = scaled(env);
                if i == 0 && std::env::var("TRACE").is_ok() {
                    println!(
                        "trace a=[{:5.2} {:5.2}] obs vx {:8.4} vy {:8.4} w {:8.4} | {}",
                        a[0],
                        a[1],
                        step.obs[2],
                        step.obs[3],
                        step.obs[5],
                        fmt(&sp)
                    );
                }
                counts[f][0] += 1;
                counts[f][1] += usize::from(quiet(&sp));
                for (j, &(l, w)) in sp.iter().enumerate() {
                    over[f][2 * j] += usize::from(l >= 1.0);
                    over[f][2 * j + 1] += usize::from(w >= 1.0);
                }
            }
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    for f in [1, 0] {
        let tot = counts[f][0].max(1) as f64;
        let o: Vec<String> = over[f]
            .iter()
            .map(|&x| format!("{:.3}", x as f64 / tot))
            .collect();
        println!(
            "sigma {sigma} side engine {}: landed steps {}, quiet {:.3}; over tolerance (hull v w, leg0 v w, leg1 v w): {}",
            if f == 1 { "fired" } else { "idle " },
            counts[f][0],
            counts[f][1] as f64 / tot,
            o.join(" ")
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let num = |name: &str, d: f64| get(name).and_then(|s| s.parse().ok()).unwrap_or(d);
    let mut env = LunarLander::new();
    kick(
        &mut env,
        num("--seed", 0.0) as u64,
        num("--after", 15.0) as usize,
        num("--kick", 0.75) as f32,
        num("--kicks", 1.0) as usize,
        num("--steps-after", 40.0) as usize,
    );
    if !args.iter().any(|a| a == "--no-stats") {
        stats(
            &mut env,
            num("--sigma", 0.5) as f32,
            num("--episodes", 200.0) as u64,
            0,
        );
    }
}
