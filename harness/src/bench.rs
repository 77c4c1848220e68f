//! Benchmarks that print tables: `consistency-il bench core` (the core's decision latency) and
//! `consistency-il bench learn` (one learning run per environment and method family, by stage).
//!
//! Timings use `std::time::Instant` around many repetitions on one thread; each row reports the
//! median and the 99th percentile of per-call latency. Run in release mode on an idle machine.

use consistency_core::consensus::FlatConsensus;
use consistency_core::{
    auto::AutoTally, AdmissionRule, ConsensusRule, ConsistencyConfig, ConsistencyRule,
    CosineMemory, Origin, Segment, SegmentMemory, Source,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

/// One row of the core benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CoreRow {
    /// The rule timed: `paper` ([`ConsistencyRule`]), `consensus` ([`ConsensusRule`]) or `auto`
    /// (the consensus rule in `auto`'s gross-error branch, each decision observed by an
    /// [`AutoTally`]).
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

/// Decision latency of the paper's [`ConsistencyRule`] (k neighbours), of the [`ConsensusRule`]
/// (its defaults, with a radius that makes every pool step a supporter: the rule's most expensive
/// path) and of `auto` (the same with the fixed test of its gross-error branch, each decision also
/// observed by an [`AutoTally`]; its per-episode choice is not timed) against a [`CosineMemory`] of each size (segments of 8 steps, 22-D states, 9-D contexts,
/// 4-D actions: the Panda shape), and insert throughput.
///
/// The rules decide on the same memory and the same queries, taking turns (paper, consensus, auto,
/// paper, …), so a change in the machine's speed during the run affects them alike and their
/// ratios (issue 10's and issue 30's latency targets) stay comparable. `decisions` overrides the number of decisions
/// timed per rule and size (default: 2,000,000 / size, clamped to 200..=20,000).
pub fn bench_core(
    sizes: &[usize],
    dim: usize,
    k: usize,
    seed: u64,
    decisions: Option<usize>,
) -> Vec<CoreRow> {
    let paper = ConsistencyRule::new(ConsistencyConfig {
        tau_sim: 0.2,
        tau_a: 0.3,
        tau_frac: 0.5,
        k,
        rho: 0.25,
        tau_r: None,
    })
    .expect("valid config");
    let consensus = ConsensusRule::from_flat(FlatConsensus {
        radius: 100.0,
        ..FlatConsensus::default()
    })
    .expect("valid config");
    let k_consensus = consensus.config().retrieval.k_segments;
    // `auto` (`--rule auto`) in its costlier branch: the fixed test its gross-error branch
    // chooses, plus the tally's observation of every decision.
    let auto = ConsensusRule::from_flat(FlatConsensus {
        radius: 100.0,
        tau_a: Some(0.75),
        ..FlatConsensus::default()
    })
    .expect("valid config");
    let rules: [(&'static str, &dyn AdmissionRule, usize); 3] = [
        ("paper", &paper, k),
        ("consensus", &consensus, k_consensus),
        ("auto", &auto, k_consensus),
    ];
    let mut tally = AutoTally::default();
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
        let count = decisions.unwrap_or((2_000_000 / n.max(1)).clamp(200, 20_000));
        let queries: Vec<Vec<f32>> = (0..count).map(|_| random_unit(&mut rng, dim)).collect();
        let cand = random_segment(&mut rng, 8, 22, 4, u64::MAX);
        // Warm-up.
        for q in queries.iter().take(10) {
            for (_, rule, _) in &rules {
                std::hint::black_box(rule.decide(&cand, q, &memory).expect("valid query"));
            }
        }
        // The rules take turns; at each turn they decide different queries (half the sequence
        // apart), so neither finds the segments of its query already in cache from the other's
        // decision on the same query.
        let mut lat = [
            Vec::with_capacity(count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
        ];
        for i in 0..count {
            for (r, ((name, rule, _), lat)) in rules.iter().zip(&mut lat).enumerate() {
                let q = &queries[(i + r * count / rules.len()) % count];
                let t = Instant::now();
                let d = rule.decide(&cand, q, &memory).expect("valid query");
                if *name == "auto" {
                    tally
                        .observe(cand.actions(), d.evidence())
                        .expect("the candidate's own actions");
                }
                std::hint::black_box(d);
                lat.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        for ((name, _, k), mut lat) in rules.iter().zip(lat) {
            lat.sort_by(f64::total_cmp);
            rows.push(CoreRow {
                rule: name,
                memory_size: n,
                dim,
                k: *k,
                decisions: count,
                median_us: percentile(&lat, 0.5),
                p99_us: percentile(&lat, 0.99),
                inserts_per_second,
            });
        }
        debug_assert_eq!(memory.len(), n);
    }
    rows
}

/// The consensus rule's median latency over the paper rule's, per memory size, from
/// [`bench_core`]'s rows (issue 10's target: at most 2 at 10k segments).
pub fn latency_ratios(rows: &[CoreRow]) -> Vec<(usize, f64)> {
    ratios_of(rows, "consensus")
}

/// `rule`'s median latency over the paper rule's, per memory size (issue 30's target for
/// `auto`: at most 2 at 10k segments).
pub fn ratios_of(rows: &[CoreRow], rule: &str) -> Vec<(usize, f64)> {
    rows.iter()
        .filter(|r| r.rule == rule)
        .filter_map(|c| {
            rows.iter()
                .find(|p| p.rule == "paper" && p.memory_size == c.memory_size)
                .map(|p| (c.memory_size, c.median_us / p.median_us))
        })
        .collect()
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
    let ratios = latency_ratios(rows);
    for (size, ratio) in &ratios {
        s.push_str(&format!(
            "\nconsensus / paper median at {size} segments: {ratio:.2}×"
        ));
    }
    for (size, ratio) in ratios_of(rows, "auto") {
        s.push_str(&format!(
            "\nauto / paper median at {size} segments: {ratio:.2}×"
        ));
    }
    if !ratios.is_empty() {
        s.push('\n');
    }
    s
}

/// One row of the learning benchmark: one default run and where its time went.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LearnRow {
    /// Environment.
    pub env: crate::env::EnvKind,
    /// Method, with the rule family for the filtering methods (`full (consensus)`).
    pub method: String,
    /// Wall seconds of the whole run.
    pub total_s: f64,
    /// Seconds per stage, in the order the stages first appear: the time from a stage's progress
    /// report to the next report (demos, encoder, collect = episodes and filter, train = policy and
    /// critic, evaluate = per-iteration and final evaluations).
    pub stages: Vec<(String, f64)>,
}

/// Times one run per environment and method family (BC, ThriftyDAgger, Consistency-IL `full` with
/// each rule family) at `profile`, seed 0, on the calling thread, and splits each run's time by
/// stage.
///
/// # Errors
/// The first failing run.
pub fn bench_learn(profile: crate::run::Profile) -> Result<Vec<LearnRow>, crate::run::RunError> {
    use crate::env::EnvKind;
    use crate::run::{execute, Method, RuleFamily, RunConfig, Stage};
    use std::cell::RefCell;
    let mut rows = Vec::new();
    for env in [EnvKind::Lander, EnvKind::Panda] {
        for (method, rule) in [
            (Method::Bc, RuleFamily::Consensus),
            (Method::Thrifty, RuleFamily::Consensus),
            (Method::Full, RuleFamily::Consensus),
            (Method::Full, RuleFamily::Paper),
        ] {
            let mut c = RunConfig::new(env, method);
            c.profile = profile;
            c.rule = rule;
            let marks: RefCell<Vec<(Stage, Instant)>> = RefCell::new(Vec::new());
            let t0 = Instant::now();
            execute(&c, &|e| marks.borrow_mut().push((e.stage, Instant::now())))?;
            let total = t0.elapsed().as_secs_f64();
            let marks = marks.into_inner();
            let mut stages: Vec<(String, f64)> = Vec::new();
            for (i, (stage, at)) in marks.iter().enumerate() {
                let end = marks
                    .get(i + 1)
                    .map_or(t0 + Duration::from_secs_f64(total), |m| m.1);
                let name = format!("{stage:?}").to_lowercase();
                let secs = end.saturating_duration_since(*at).as_secs_f64();
                match stages.iter_mut().find(|(n, _)| *n == name) {
                    Some(slot) => slot.1 += secs,
                    None => stages.push((name, secs)),
                }
            }
            stages.retain(|(n, _)| n != "done");
            let method = if method.filter().is_some() {
                format!("{method} ({})", rule.name())
            } else {
                method.to_string()
            };
            rows.push(LearnRow {
                env,
                method,
                total_s: total,
                stages,
            });
        }
    }
    Ok(rows)
}

/// Formats learning benchmark rows as a markdown table (seconds per stage).
pub fn learn_table(rows: &[LearnRow]) -> String {
    const STAGES: [&str; 5] = ["demos", "encoder", "collect", "train", "evaluate"];
    let mut s = String::from("| env | method | total s |");
    for st in STAGES {
        s.push_str(&format!(" {st} s |"));
    }
    s.push_str("\n|---|---|---:|");
    s.push_str(&"---:|".repeat(STAGES.len()));
    s.push('\n');
    for r in rows {
        s.push_str(&format!("| {} | {} | {:.1} |", r.env, r.method, r.total_s));
        for st in STAGES {
            let v = r.stages.iter().find(|(n, _)| n == st).map(|(_, v)| *v);
            s.push_str(&match v {
                Some(v) => format!(" {v:.1} |"),
                None => " – |".to_string(),
            });
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::{bench_core, core_table, latency_ratios, learn_table, ratios_of, LearnRow};
    use crate::env::EnvKind;

    #[test]
    fn both_rules_are_timed_on_each_memory_and_their_ratio_is_printed() {
        let rows = bench_core(&[40, 300], 8, 3, 7, Some(4));
        let names: Vec<(&str, usize, usize)> =
            rows.iter().map(|r| (r.rule, r.memory_size, r.k)).collect();
        assert_eq!(
            names,
            [
                ("paper", 40, 3),
                ("consensus", 40, 32),
                ("auto", 40, 32),
                ("paper", 300, 3),
                ("consensus", 300, 32),
                ("auto", 300, 32)
            ]
        );
        assert!(rows.iter().all(|r| r.decisions == 4 && r.median_us > 0.0));
        // One memory per size, shared by every rule: the same insert throughput.
        assert_eq!(rows[0].inserts_per_second, rows[2].inserts_per_second);
        let ratios = latency_ratios(&rows);
        assert_eq!(ratios.len(), 2);
        assert_eq!(ratios[1].1, rows[4].median_us / rows[3].median_us);
        let auto = ratios_of(&rows, "auto");
        assert_eq!(auto[1].1, rows[5].median_us / rows[3].median_us);
        let table = core_table(&rows);
        assert!(
            table.contains("consensus / paper median at 300 segments: "),
            "{table}"
        );
        assert!(
            table.contains("auto / paper median at 300 segments: "),
            "{table}"
        );
    }

    #[test]
    fn learn_table_lists_every_stage_and_marks_missing_ones() {
        let rows = [LearnRow {
            env: EnvKind::Panda,
            method: "bc".into(),
            total_s: 3.4,
            stages: vec![
                ("demos".into(), 0.1),
                ("train".into(), 2.8),
                ("evaluate".into(), 0.5),
            ],
        }];
        let t = learn_table(&rows);
        assert!(t.starts_with(
            "| env | method | total s | demos s | encoder s | collect s | train s | evaluate s |"
        ));
        assert!(
            t.contains("| panda | bc | 3.4 | 0.1 | – | – | 2.8 | 0.5 |"),
            "{t}"
        );
    }
}
