//! Benchmarks that print tables: `consistency-il bench core`.
//!
//! Timings use `std::time::Instant` around many repetitions on one thread; each row reports the
//! median and the 99th percentile of per-call latency. Run in release mode on an idle machine.

use consistency_core::{
    AdmissionRule, ConsensusConfig, ConsensusRule, ConsistencyConfig, ConsistencyRule,
    CosineMemory, Origin, Segment, SegmentMemory, Source,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// One row of the core benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CoreRow {
    /// The rule timed: `paper` ([`ConsistencyRule`]) or `consensus` ([`ConsensusRule`]).
    pub rule: &'static str,
    /// Segments in memory.
    pub memory_size: usize,
    /// Embedding dimension.
    pub dim: usize,
    /// Neighbours retrieved.
    pub k: usize,
    /// Decisions timed.
    pub decisions: usize,
    /// Median decision latency, microseconds.
    pub median_us: f64,
    /// 99th-percentile decision latency, microseconds.
    pub p99_us: f64,
    /// Insert throughput into a memory growing to `memory_size`, inserts per second.
    pub inserts_per_second: f64,
}

fn random_unit(rng: &mut StdRng, dim: usize) -> Vec<f32> {
    let v: Vec<f32> = (0..dim).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-6);
    v.into_iter().map(|x| x / n).collect()
}

fn random_segment(rng: &mut StdRng, len: usize, s: usize, a: usize, episode: u64) -> Segment {
    let states = (0..len * s)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let actions = (0..len * a)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let rewards = (0..len).map(|_| rng.random_range(-1.0f32..0.0)).collect();
    let contexts = (0..len * CONTEXT_DIM)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    Segment::new(
        states,
        s,
        actions,
        a,
        rewards,
        Origin {
            episode,
            start: 0,
            source: Source::Bootstrap,
        },
    )
    .and_then(|seg| seg.with_contexts(contexts, CONTEXT_DIM))
    .expect("generated segments are valid")
}

/// Context features per step in the benchmark (the Panda context's size).
const CONTEXT_DIM: usize = 9;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

/// Decision latency of the paper's [`ConsistencyRule`] (k neighbours) and of the [`ConsensusRule`]
/// (its defaults, with a radius that makes every pool step a supporter: the rule's most expensive
/// path) against a [`CosineMemory`] of each size (segments of 8 steps, 22-D states, 9-D contexts,
/// 4-D actions: the Panda shape), and insert throughput.
pub fn bench_core(sizes: &[usize], dim: usize, k: usize, seed: u64) -> Vec<CoreRow> {
    let paper = ConsistencyRule::new(ConsistencyConfig {
        tau_sim: 0.2,
        tau_a: 0.3,
        tau_frac: 0.5,
        k,
        rho: 0.25,
        tau_r: None,
    })
    .expect("valid config");
    let consensus = ConsensusRule::new(ConsensusConfig {
        radius: 100.0,
        ..ConsensusConfig::default()
    })
    .expect("valid config");
    let mut rows = Vec::new();
    let k_consensus = consensus.config().k_segments;
    for (name, rule, k) in [
        ("paper", &paper as &dyn AdmissionRule, k),
        ("consensus", &consensus, k_consensus),
    ] {
        rows.extend(bench_rule(name, rule, sizes, dim, k, seed));
    }
    rows
}

fn bench_rule(
    name: &'static str,
    rule: &dyn AdmissionRule,
    sizes: &[usize],
    dim: usize,
    k: usize,
    seed: u64,
) -> Vec<CoreRow> {
    let mut rows = Vec::new();
    for &n in sizes {
        let mut rng = StdRng::seed_from_u64(seed ^ n as u64);
        // A small pool of segments reused across entries keeps set-up memory modest.
        let pool: Vec<Segment> = (0..256)
            .map(|i| random_segment(&mut rng, 8, 22, 4, i))
            .collect();
        let embeddings: Vec<Vec<f32>> = (0..n).map(|_| random_unit(&mut rng, dim)).collect();
        let mut memory = CosineMemory::new(dim).expect("dim > 0");
        let t0 = Instant::now();
        for (i, z) in embeddings.iter().enumerate() {
            memory
                .insert(pool[i % pool.len()].clone(), z)
                .expect("valid embedding");
        }
        let inserts_per_second = n as f64 / t0.elapsed().as_secs_f64();
        let decisions = (2_000_000 / n).clamp(200, 20_000);
        let queries: Vec<Vec<f32>> = (0..decisions).map(|_| random_unit(&mut rng, dim)).collect();
        let cand = random_segment(&mut rng, 8, 22, 4, u64::MAX);
        // Warm-up.
        for q in queries.iter().take(10) {
            std::hint::black_box(rule.decide(&cand, q, &memory).expect("valid query"));
        }
        let mut lat: Vec<f64> = queries
            .iter()
            .map(|q| {
                let t = Instant::now();
                std::hint::black_box(rule.decide(&cand, q, &memory).expect("valid query"));
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        lat.sort_by(f64::total_cmp);
        rows.push(CoreRow {
            rule: name,
            memory_size: n,
            dim,
            k,
            decisions,
            median_us: percentile(&lat, 0.5),
            p99_us: percentile(&lat, 0.99),
            inserts_per_second,
        });
        debug_assert_eq!(memory.len(), n);
    }
    rows
}

/// Formats core benchmark rows as a markdown table.
pub fn core_table(rows: &[CoreRow]) -> String {
    let mut s = String::from(
        "| rule | memory size | dim | k | decisions timed | median µs | p99 µs | inserts/s |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.0} |\n",
            r.rule,
            r.memory_size,
            r.dim,
            r.k,
            r.decisions,
            r.median_us,
            r.p99_us,
            r.inserts_per_second
        ));
    }
    s
}
