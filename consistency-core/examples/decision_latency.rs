//! Decision latency of the paper rule and the consensus rule on `consistency-il bench core`'s
//! set-up at one memory size, without building the harness: for profiling the core's decisions
//! (`perf record`, `valgrind --tool=callgrind`) in a build of seconds. `bench core` stays the
//! benchmark of record (docs/performance.md); this example draws its own random data, so its
//! latencies are comparable to the benchmark's, not equal.
//!
//! The memory holds `SIZE` segments (256 distinct ones, reused) of 8 steps with 22-D states, 9-D
//! contexts and 4-D actions under random 64-D embeddings. The rules are the benchmark's: the paper
//! rule with k = 5, the consensus rule with radius 100 (every pool step a supporter: its most
//! expensive path) and `auto`'s fixed test (the same with τ_a 0.75).
//!
//! ```sh
//! cargo run --release -p consistency-core --example decision_latency -- 10000 3000        # all three, taking turns
//! cargo run --release -p consistency-core --example decision_latency -- 10000 30000 consensus  # one rule, to profile
//! cargo run --release -p consistency-core --example decision_latency -- 10000 3000 topk   # top-5 against top-32 retrieval
//! cargo run --release -p consistency-core --example decision_latency -- 10000 3000 digest # a digest of every decision
//! ```
//!
//! Arguments: memory size (default 10000), decisions per rule (default 3000), mode: `all`
//! (default; the rules take turns, each on a different query at a turn, and the medians and their
//! ratios are printed), `paper` or `consensus` (one rule), `topk` (retrieval alone) or `digest`
//! (an FNV-1a digest of the `Debug` form of every decision of the consensus rules, including a
//! noise-aware one: equal digests from two builds mean equal decisions, evidence bit for bit).

use consistency_core::consensus::FlatConsensus;
use consistency_core::*;
use std::time::Instant;

/// A xorshift generator (the example has no dependencies).
struct Xorshift(u64);

impl Xorshift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((self.next() >> 40) as f32 / (1u64 << 24) as f32)
    }
}

fn random_unit(rng: &mut Xorshift, dim: usize) -> Vec<f32> {
    let v: Vec<f32> = (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-6);
    v.into_iter().map(|x| x / n).collect()
}

fn random_segment(rng: &mut Xorshift, episode: u64) -> Result<Segment> {
    let (len, s, a, c) = (8, 22, 4, 9);
    let states = (0..len * s).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let actions = (0..len * a).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let rewards = (0..len).map(|_| rng.uniform(-1.0, 0.0)).collect();
    let contexts = (0..len * c).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let origin = Origin {
        episode,
        start: 0,
        source: Source::Bootstrap,
    };
    Segment::new(states, s, actions, a, rewards, origin)?.with_contexts(contexts, c)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let arg =
        |i: usize, default: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(default);
    let (size, count) = (arg(1, 10_000), arg(2, 3000).max(1));
    let mode = args.get(3).map_or("all", String::as_str);
    let dim = 64;
    let mut rng = Xorshift(0x9E37_79B9_7F4A_7C15 ^ size as u64);
    let pool = (0..256)
        .map(|i| random_segment(&mut rng, i))
        .collect::<Result<Vec<_>>>()?;
    let mut memory = CosineMemory::new(dim)?;
    for i in 0..size {
        memory.insert(pool[i % pool.len()].clone(), &random_unit(&mut rng, dim))?;
    }
    let queries: Vec<Vec<f32>> = (0..count).map(|_| random_unit(&mut rng, dim)).collect();
    let candidate = random_segment(&mut rng, u64::MAX)?;
    let paper = ConsistencyRule::new(ConsistencyConfig {
        tau_sim: 0.2,
        tau_a: 0.3,
        tau_frac: 0.5,
        k: 5,
        rho: 0.25,
        tau_r: None,
    })?;
    let consensus = ConsensusRule::from_flat(FlatConsensus {
        radius: 100.0,
        ..FlatConsensus::default()
    })?;
    let auto = ConsensusRule::from_flat(FlatConsensus {
        radius: 100.0,
        tau_a: Some(0.75),
        ..FlatConsensus::default()
    })?;
    match mode {
        "topk" => {
            let mut lat = [Vec::new(), Vec::new()];
            for i in 0..count {
                for (r, k) in [5usize, 32].into_iter().enumerate() {
                    let q = &queries[(i + r * count / 2) % count];
                    let t = Instant::now();
                    std::hint::black_box(memory.top_k(q, k)?);
                    lat[r].push(t.elapsed().as_secs_f64() * 1e6);
                }
            }
            let [five, thirty_two] = lat;
            println!(
                "top-5 {:.2} µs, top-32 {:.2} µs (medians)",
                median(five),
                median(thirty_two)
            );
        }
        "digest" => {
            // A noise-aware rule too (radius 1.2 leaves some steps unsupported).
            let noise_aware = ConsensusRule::from_flat(FlatConsensus {
                radius: 1.2,
                noise_kappa: 2.0,
                noise_demo_var: 0.01,
                ..FlatConsensus::default()
            })?;
            let rules = [
                ("consensus", &consensus),
                ("auto", &auto),
                ("noise-aware", &noise_aware),
            ];
            for (name, rule) in rules {
                let mut h: u64 = 0xcbf2_9ce4_8422_2325;
                for q in &queries {
                    let d = rule.decide(&candidate, q, &memory)?;
                    for b in format!("{d:?}").bytes() {
                        h ^= u64::from(b);
                        h = h.wrapping_mul(0x0100_0000_01b3);
                    }
                }
                println!("{name}: {h:016x}");
            }
        }
        _ => {
            let rules: Vec<(&str, &dyn AdmissionRule)> = match mode {
                "paper" => vec![("paper", &paper)],
                "consensus" => vec![("consensus", &consensus)],
                _ => vec![
                    ("paper", &paper),
                    ("consensus", &consensus),
                    ("auto", &auto),
                ],
            };
            for q in queries.iter().take(10) {
                for (_, rule) in &rules {
                    std::hint::black_box(rule.decide(&candidate, q, &memory)?);
                }
            }
            let mut lat = vec![Vec::with_capacity(count); rules.len()];
            for i in 0..count {
                for (r, (_, rule)) in rules.iter().enumerate() {
                    let q = &queries[(i + r * count / rules.len()) % count];
                    let t = Instant::now();
                    std::hint::black_box(rule.decide(&candidate, q, &memory)?);
                    lat[r].push(t.elapsed().as_secs_f64() * 1e6);
                }
            }
            let medians: Vec<f64> = lat.into_iter().map(median).collect();
            for ((name, _), m) in rules.iter().zip(&medians) {
                print!("{name} {m:.1} µs  ");
            }
            if let [p, c, a] = medians[..] {
                print!("consensus/paper {:.2}  auto/paper {:.2}", c / p, a / p);
            }
            println!();
        }
    }
    Ok(())
}
