//! The shared fixture of the Python binding: `python/tests/fixtures/decisions.json` holds inputs
//! (demos, episodes, single candidates against explicit memories, rule and filter settings) and
//! the core's outputs on them. This test recomputes every output with the Rust API from the
//! fixture's inputs and requires the stored ones; `python/tests/test_fixture.py` requires the same
//! outputs through `consistency_il`. So the Python decisions equal the Rust decisions on the same
//! inputs, and neither side's expectations are written by hand.
//!
//! Regenerate (after a deliberate change of the rules' behaviour) with
//! `CIL_WRITE_FIXTURE=1 cargo test --release -p integration-tests --test python_binding_decisions_match_core`.

use consistency_core::consensus::FlatConsensus;
use consistency_core::{
    AdmissionRule, AdmitAll, ConsensusRule, ConsistencyConfig, ConsistencyFilter, ConsistencyRule,
    ContextEncoder, CosineMemory, Decision, Episode, FilterConfig, MeanPoolEncoder, MemorySnapshot,
    NoOracle, Origin, RequeryOracle, RequeryPolicy, Segment, SegmentEncoder, SegmentMemory,
    SimilarityGate, Source,
};
use serde_json::{json, Value};
use std::path::PathBuf;

fn fixture_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../python/tests/fixtures/decisions.json")
}

// ---------- inputs (only used to write the fixture) ----------

/// A small deterministic generator (xorshift), values rounded to 3 decimals so that the JSON is
/// exact in both languages.
struct Gen(u64);

impl Gen {
    fn unit(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f32 / (1u64 << 53) as f32
    }
    fn sym(&mut self, scale: f32) -> f32 {
        (2.0 * self.unit() - 1.0) * scale
    }
}

fn r3(x: f32) -> f32 {
    (x * 1000.0).round() / 1000.0
}

/// A toy 2-D trajectory (position, velocity) under the scripted expert a = -x - 0.5 v (1-D), with
/// label noise `noise` and, on the steps in `spikes`, a label flipped in sign and doubled.
fn trajectory(
    g: &mut Gen,
    steps: usize,
    noise: f32,
    spikes: &[usize],
    offset: f32,
) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let (mut x, mut v) = (g.sym(1.0), g.sym(0.5));
    let (mut states, mut actions) = (Vec::new(), Vec::new());
    for t in 0..steps {
        let clean = -x - 0.5 * v;
        let mut a = clean + g.sym(noise) + offset;
        if spikes.contains(&t) {
            a = -2.0 * clean;
        }
        states.push(vec![r3(x), r3(v)]);
        actions.push(vec![r3(a)]);
        v += 0.1 * clean;
        x += 0.1 * v;
    }
    (states, actions)
}

fn demo(g: &mut Gen, steps: usize) -> Value {
    let (states, actions) = trajectory(g, steps, 0.02, &[], 0.0);
    json!({"states": states, "actions": actions})
}

/// An episode: robot for the first 4 steps, then the expert (noisy, with spikes, perhaps offset).
fn online(g: &mut Gen, steps: usize, spikes: &[usize], offset: f32, jitter: f32) -> Value {
    let (states, mut actions) = trajectory(g, steps, 0.02, spikes, offset);
    for (t, a) in actions.iter_mut().enumerate() {
        if t >= 4 && jitter > 0.0 {
            a[0] = r3(a[0] + if t % 2 == 0 { jitter } else { -jitter });
        }
    }
    let expert: Vec<bool> = (0..steps).map(|t| t >= 4).collect();
    let rewards: Vec<f32> = (0..steps).map(|t| r3(0.01 * t as f32)).collect();
    json!({"states": states, "actions": actions, "expert": expert, "rewards": rewards})
}

fn inputs() -> Value {
    let mut g = Gen(0x9E37_79B9_7F4A_7C15);
    let demos: Vec<Value> = (0..6).map(|_| demo(&mut g, 24)).collect();
    let episodes = vec![
        online(&mut g, 20, &[9], 0.0, 0.0),
        online(&mut g, 20, &[], 0.0, 0.4),
        online(&mut g, 20, &[], 0.8, 0.0),
        online(&mut g, 22, &[6, 13], 0.0, 0.0),
        online(&mut g, 14, &[], 0.0, 0.0),
    ];
    let consensus = serde_json::to_value(FlatConsensus {
        k_segments: 8,
        k_steps: 8,
        min_support: 3,
        chunk_support: 4,
        radius: 0.6,
        ..FlatConsensus::default()
    })
    .unwrap();
    // The noise-aware mode: shrinkage towards the consensus beyond the context bias, no block gate.
    let noise_aware = serde_json::to_value(FlatConsensus {
        k_segments: 8,
        k_steps: 8,
        min_support: 3,
        chunk_support: 4,
        radius: 0.6,
        noise_kappa: 2.0,
        noise_demo_var: 0.0004,
        ..FlatConsensus::default()
    })
    .unwrap();
    let paper = serde_json::to_value(ConsistencyConfig {
        tau_sim: 0.95,
        tau_a: 0.15,
        ..ConsistencyConfig::default()
    })
    .unwrap();
    let context = json!({"kind": "context", "context_dim": 2, "length_scale": 1.0});
    let mean_pool = json!({"kind": "mean_pool", "state_dim": 2, "action_dim": 1, "action_weight": 0.0, "bias": 1.0});
    let filters = vec![
        json!({"name": "consensus, context encoder, requery by proposal", "rule": {"family": "consensus", "config": consensus},
               "encoder": context, "segment_len": 4, "requery": "proposal"}),
        json!({"name": "consensus, requery by the expert (oracle: the proposal reversed in time)", "rule": {"family": "consensus", "config": consensus},
               "encoder": context, "segment_len": 4, "requery": "expert"}),
        json!({"name": "consensus, noise-aware mode", "rule": {"family": "consensus", "config": noise_aware},
               "encoder": context, "segment_len": 4, "requery": "proposal"}),
        json!({"name": "paper rule, mean-pool encoder, requery dropped", "rule": {"family": "consistency", "config": paper},
               "encoder": mean_pool, "segment_len": 4, "requery": "drop"}),
        json!({"name": "paper rule, requery by proposal, bounded memory", "rule": {"family": "consistency", "config": paper},
               "encoder": mean_pool, "segment_len": 5, "requery": "proposal", "capacity": 20}),
        json!({"name": "similarity gate", "rule": {"family": "similarity", "config": {"tau_sim": 0.99}},
               "encoder": mean_pool, "segment_len": 4, "requery": "proposal"}),
        json!({"name": "admit all", "rule": {"family": "admit_all", "config": {}},
               "encoder": context, "segment_len": 4, "requery": "proposal"}),
    ];
    // Single decisions against an explicit memory with given embeddings.
    let seg = |g: &mut Gen, a: f32, jitter: f32| -> Value {
        let states: Vec<Vec<f32>> = (0..4).map(|_| vec![r3(0.5 + g.sym(0.05)), 1.0]).collect();
        let actions: Vec<Vec<f32>> = (0..4)
            .map(|t| vec![r3(a + if t == 2 { jitter } else { 0.0 } + g.sym(0.02))])
            .collect();
        json!({"states": states, "actions": actions, "rewards": [0.0, 0.0, 0.0, 0.0]})
    };
    let mut memory = Vec::new();
    for i in 0..8 {
        let mut s = seg(&mut g, 0.5, 0.0);
        s["embedding"] = json!([1.0, r3(0.01 * i as f32), 0.0]);
        memory.push(s);
    }
    let mut candidates = Vec::new();
    for (a, jitter, z) in [
        (0.5, 0.0, [1.0, 0.0, 0.0]),
        (0.5, -0.9, [1.0, 0.02, 0.0]),
        (-0.5, 0.0, [1.0, 0.01, 0.0]),
        (0.5, 0.0, [0.0, 0.0, 1.0]),
    ] {
        let mut c = seg(&mut g, a, jitter);
        c["embedding"] = json!(z);
        candidates.push(c);
    }
    let single_consensus = serde_json::to_value(FlatConsensus {
        min_support: 3,
        chunk_support: 3,
        ..FlatConsensus::default()
    })
    .unwrap();
    let single_noise_aware = serde_json::to_value(FlatConsensus {
        min_support: 3,
        chunk_support: 3,
        noise_kappa: 2.0,
        ..FlatConsensus::default()
    })
    .unwrap();
    let decisions = json!({
        "memory": {"dim": 3, "entries": memory},
        "candidates": candidates,
        "rules": [
            {"family": "consistency", "config": paper},
            {"family": "consensus", "config": single_consensus},
            {"family": "consensus", "config": single_noise_aware},
            {"family": "similarity", "config": {"tau_sim": 0.9}},
            {"family": "admit_all", "config": {}},
        ],
    });
    json!({"demos": demos, "episodes": episodes, "filters": filters, "decisions": decisions})
}

// ---------- the core on the fixture's inputs ----------

fn rows(v: &Value) -> (Vec<f32>, usize, usize) {
    let rows = v.as_array().expect("rows");
    let dim = rows[0].as_array().expect("row").len();
    let flat = rows
        .iter()
        .flat_map(|r| {
            r.as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("number") as f32)
        })
        .collect();
    (flat, rows.len(), dim)
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number") as f32)
        .collect()
}

fn rewards(v: &Value, steps: usize) -> Vec<f32> {
    v.get("rewards").map_or(vec![0.0; steps], floats)
}

fn segment(v: &Value, origin: Origin) -> Segment {
    let (s, steps, sd) = rows(&v["states"]);
    let (a, _, ad) = rows(&v["actions"]);
    Segment::new(s, sd, a, ad, rewards(v, steps), origin).expect("valid segment")
}

fn episode(id: u64, v: &Value) -> Episode {
    let (s, steps, sd) = rows(&v["states"]);
    let (a, _, ad) = rows(&v["actions"]);
    let expert = match v.get("expert") {
        Some(e) => e
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b.as_bool().unwrap())
            .collect(),
        None => vec![true; steps],
    };
    Episode::new(id, s, sd, a, ad, rewards(v, steps), expert).expect("valid episode")
}

fn rule(spec: &Value) -> Box<dyn AdmissionRule> {
    let config = spec["config"].clone();
    match spec["family"].as_str().unwrap() {
        "consistency" => {
            Box::new(ConsistencyRule::new(serde_json::from_value(config).unwrap()).unwrap())
        }
        "consensus" => {
            Box::new(ConsensusRule::from_flat(serde_json::from_value(config).unwrap()).unwrap())
        }
        "similarity" => {
            Box::new(SimilarityGate::new(config["tau_sim"].as_f64().unwrap() as f32).unwrap())
        }
        "admit_all" => Box::new(AdmitAll),
        other => panic!("unknown rule family {other}"),
    }
}

fn encoder(spec: &Value) -> Box<dyn SegmentEncoder> {
    let n = |k: &str| spec[k].as_f64().unwrap();
    match spec["kind"].as_str().unwrap() {
        "context" => Box::new(
            ContextEncoder::new(n("context_dim") as usize, n("length_scale") as f32).unwrap(),
        ),
        "mean_pool" => Box::new(
            MeanPoolEncoder::new(n("state_dim") as usize, n("action_dim") as usize)
                .with_action_weight(n("action_weight") as f32)
                .and_then(|e| e.with_bias(n("bias") as f32))
                .unwrap(),
        ),
        other => panic!("unknown encoder {other}"),
    }
}

/// The fixture's oracle: the proposal reversed in time (exact in both languages).
struct Reversed;

impl RequeryOracle for Reversed {
    fn requery(&mut self, segment: &Segment, proposal: &[f32]) -> Option<Vec<f32>> {
        let a = segment.action_dim();
        Some(proposal.chunks_exact(a).rev().flatten().copied().collect())
    }
}

fn expected(inputs: &Value) -> Value {
    let mut filters = Vec::new();
    for spec in inputs["filters"].as_array().unwrap() {
        let enc = encoder(&spec["encoder"]);
        let memory = match spec.get("capacity").and_then(Value::as_u64) {
            Some(c) => CosineMemory::with_capacity(enc.dim(), c as usize),
            None => CosineMemory::new(enc.dim()),
        }
        .unwrap();
        let requery = match spec["requery"].as_str().unwrap() {
            "proposal" => RequeryPolicy::Substitute,
            "expert" => RequeryPolicy::AskExpert,
            _ => RequeryPolicy::Drop,
        };
        let config = FilterConfig {
            segment_len: spec["segment_len"].as_u64().unwrap() as usize,
            requery,
        };
        let mut filter = ConsistencyFilter::new(enc, memory, rule(&spec["rule"]), config).unwrap();
        let seeded: Vec<usize> = inputs["demos"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
            .map(|(i, d)| filter.seed_demo(&episode(i as u64, d)).unwrap())
            .collect();
        let outputs: Vec<Value> = inputs["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let ep = episode(100 + i as u64, e);
                let out = if requery == RequeryPolicy::AskExpert {
                    filter.filter_episode(&ep, &mut Reversed)
                } else {
                    filter.filter_episode(&ep, &mut NoOracle)
                };
                serde_json::to_value(out.unwrap()).unwrap()
            })
            .collect();
        filters.push(json!({
            "seeded": seeded,
            "outputs": outputs,
            "stats": serde_json::to_value(filter.stats()).unwrap(),
            "memory": serde_json::to_value(MemorySnapshot::from(filter.memory())).unwrap(),
        }));
    }
    let d = &inputs["decisions"];
    let mut memory = CosineMemory::new(d["memory"]["dim"].as_u64().unwrap() as usize).unwrap();
    for e in d["memory"]["entries"].as_array().unwrap() {
        let origin = Origin {
            source: Source::Bootstrap,
            ..Origin::default()
        };
        memory
            .insert(segment(e, origin), &floats(&e["embedding"]))
            .unwrap();
    }
    let decisions: Vec<Value> = d["rules"]
        .as_array()
        .unwrap()
        .iter()
        .map(|spec| {
            let r = rule(spec);
            let per: Vec<Value> = d["candidates"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| {
                    let decision: Decision = r
                        .decide(
                            &segment(c, Origin::default()),
                            &floats(&c["embedding"]),
                            &memory,
                        )
                        .unwrap();
                    serde_json::to_value(decision).unwrap()
                })
                .collect();
            Value::Array(per)
        })
        .collect();
    // Through text, as the fixture holds it (f32 values are written in their shortest f32 form).
    let out = json!({"filters": filters, "decisions": decisions});
    serde_json::from_str(&out.to_string()).expect("JSON reads back")
}

/// Every decision kind of a filter family appears somewhere, so the fixture exercises them.
fn kinds(expected: &Value) -> Vec<String> {
    let mut kinds = std::collections::BTreeSet::new();
    let mut visit = |d: &Value| {
        if let Some(k) = d.get("decision").and_then(Value::as_str) {
            kinds.insert(k.to_string());
        }
    };
    for f in expected["filters"].as_array().unwrap() {
        for o in f["outputs"].as_array().unwrap() {
            for b in o["blocks"].as_array().unwrap() {
                visit(&b["decision"]);
            }
        }
    }
    for per in expected["decisions"].as_array().unwrap() {
        per.as_array().unwrap().iter().for_each(&mut visit);
    }
    kinds.into_iter().collect()
}

/// The largest `step_weights` entry anywhere in `v` (0 when there is none).
fn max_step_weight(v: &Value) -> f64 {
    match v {
        Value::Object(m) => m
            .iter()
            .map(|(k, x)| match (k.as_str(), x) {
                ("step_weights", Value::Array(w)) => {
                    w.iter().filter_map(Value::as_f64).fold(0.0, f64::max)
                }
                _ => max_step_weight(x),
            })
            .fold(0.0, f64::max),
        Value::Array(a) => a.iter().map(max_step_weight).fold(0.0, f64::max),
        _ => 0.0,
    }
}

#[test]
fn the_fixture_holds_the_core_decisions_on_its_inputs() {
    let path = fixture_path();
    if std::env::var_os("CIL_WRITE_FIXTURE").is_some() {
        let inputs = inputs();
        let fixture = json!({
            "note": "Inputs and the core's outputs for the Python binding's parity test. Written by tests/tests/python_binding_decisions_match_core.rs (CIL_WRITE_FIXTURE=1); checked by it and by python/tests/test_fixture.py.",
            "inputs": inputs,
            "expected": expected(&inputs),
        });
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, serde_json::to_string(&fixture).unwrap() + "\n").unwrap();
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let fixture: Value = serde_json::from_str(&text).unwrap();
    let recomputed = expected(&fixture["inputs"]);
    assert!(
        recomputed == fixture["expected"],
        "the core's outputs differ from the fixture's"
    );
    assert_eq!(
        kinds(&recomputed),
        ["correct", "discard", "keep", "requery"]
    );
    // The noise-aware mode's evidence is exercised: some step got a positive shrinkage weight.
    assert!(
        max_step_weight(&recomputed) > 0.0,
        "no noise-aware shrinkage in the fixture"
    );
}
