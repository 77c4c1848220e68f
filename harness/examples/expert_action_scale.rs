//! Per-dimension scale of the scripted expert's clean actions: the mean, standard deviation and
//! mean absolute value of each action dimension over clean expert episodes, and the share of
//! saturated values (|a| ≥ 0.99). Used to choose a per-dimension noise scale (issue 29, item 3:
//! the paper's σ is "on the normalised action").
//!
//! ```sh
//! cargo run --release -p harness --example expert_action_scale -- panda 100
//! ```

use harness::env::{make_env, make_expert, EnvKind};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind: EnvKind = args
        .get(1)
        .map_or("panda", String::as_str)
        .parse()
        .expect("env");
    let episodes: u64 = args
        .get(2)
        .map_or(Ok(100), |s| s.parse())
        .expect("episodes");
    let (mut env, expert) = (
        make_env(kind).expect("env"),
        make_expert(kind).expect("expert"),
    );
    let dim = env.act_dim();
    let (mut n, mut sum, mut sq, mut abs, mut sat) = (
        0f64,
        vec![0f64; dim],
        vec![0f64; dim],
        vec![0f64; dim],
        vec![0f64; dim],
    );
    for seed in 0..episodes {
        let mut obs = env.reset(1000 + seed);
        loop {
            let a = expert.act(&obs);
            n += 1.0;
            for d in 0..dim {
                let v = f64::from(a[d]);
                sum[d] += v;
                sq[d] += v * v;
                abs[d] += v.abs();
                sat[d] += f64::from(u8::from(v.abs() >= 0.99));
            }
            let s = env.step(&a).expect("expert actions are valid");
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    println!("{kind}: {episodes} clean expert episodes (seeds 1000..), {n} steps");
    println!("dim\tmean\tstd\tmean|a|\tsaturated");
    for d in 0..dim {
        let mean = sum[d] / n;
        let std = (sq[d] / n - mean * mean).max(0.0).sqrt();
        println!(
            "{d}\t{mean:+.3}\t{std:.3}\t{:.3}\t{:.1}%",
            abs[d] / n,
            100.0 * sat[d] / n
        );
    }
}
