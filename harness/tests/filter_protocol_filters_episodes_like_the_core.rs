//! Protocol version 2: `filter_episode` and `seed_demo` answer exactly what the core's
//! `ConsistencyFilter` does on the same episode, every action buffer is nested in rows, `save` and
//! `load` round-trip the memory, and a request for another protocol version is refused.

use consistency_core::{
    ConsensusConfig, ConsensusRule, ConsistencyFilter, ContextEncoder, CosineMemory, Episode,
    FilterConfig, NoOracle, RequeryPolicy, SegmentMemory,
};
use harness::protocol::{FilterService, FilterSettings, PROTOCOL_VERSION};
use serde_json::{json, Value};

fn ask(service: &mut FilterService, request: Value) -> Value {
    serde_json::from_str(&service.handle_line(&request.to_string())).expect("a JSON response")
}

/// A 2-D state grid with a clean action 0.5 (the demo), and an episode whose takeover jitters.
fn demo_rows(steps: usize) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let states = (0..steps).map(|t| vec![t as f32 * 0.1, 1.0]).collect();
    (states, vec![vec![0.5]; steps])
}

fn episode_rows() -> (Vec<Vec<f32>>, Vec<Vec<f32>>, Vec<bool>) {
    let (states, mut actions) = demo_rows(14);
    for (t, a) in actions.iter_mut().enumerate().skip(4).take(8) {
        a[0] = (t % 2) as f32; // 0, 1, 0, 1 ...: a requery
    }
    actions[13][0] = -3.0; // a 1-step block that passes through
    let expert = (0..14).map(|t| (4..12).contains(&t) || t == 13).collect();
    (states, actions, expert)
}

fn settings() -> FilterSettings {
    FilterSettings::default()
        .with_pairs(&[
            "admission=consensus",
            "encoder=context",
            "segment_len=4",
            "consensus.noise_kappa=0",
        ])
        .unwrap()
}

#[test]
fn filter_episode_answers_the_cores_output() {
    let mut service = FilterService::new(settings()).unwrap();
    let (ds, da) = demo_rows(24);
    let seeded = ask(
        &mut service,
        json!({"op": "seed_demo", "states": ds, "actions": da}),
    );
    assert_eq!(
        (seeded["stored"].as_u64(), seeded["memory_size"].as_u64()),
        (Some(6), Some(6))
    );
    let (states, actions, expert) = episode_rows();
    let r = ask(
        &mut service,
        json!({"op": "filter_episode", "states": states, "actions": actions, "expert": expert, "version": PROTOCOL_VERSION, "id": "e1"}),
    );
    assert_eq!(r["id"], "e1");
    assert!(r.get("error").is_none(), "{r}");

    // The core on the same inputs, with the service's built-in context encoder (length scale √C).
    let encoder = ContextEncoder::new(2, 2f32.sqrt()).unwrap();
    let rule = ConsensusRule::new(ConsensusConfig::preset(
        consistency_core::consensus::Preset::NoiseScaled,
    ))
    .unwrap();
    let config = FilterConfig {
        segment_len: 4,
        requery: RequeryPolicy::Substitute,
    };
    let mut core =
        ConsistencyFilter::new(encoder, CosineMemory::new(3).unwrap(), rule, config).unwrap();
    let flat = |rows: &[Vec<f32>]| rows.concat();
    core.seed_demo(&Episode::demonstration(0, flat(&ds), 2, flat(&da), 1, vec![0.0; 24]).unwrap())
        .unwrap();
    let ep = Episode::new(
        1,
        flat(&states),
        2,
        flat(&actions),
        1,
        vec![0.0; 14],
        expert,
    )
    .unwrap();
    let out = core.filter_episode(&ep, &mut NoOracle).unwrap();

    let indices: Vec<usize> = out.admitted.iter().map(|s| s.index).collect();
    let labels: Vec<Vec<f32>> = out.admitted.iter().map(|s| s.action.clone()).collect();
    assert_eq!(r["indices"], json!(indices));
    assert_eq!(r["actions"], json!(labels));
    assert_eq!(r["stats"], serde_json::to_value(out.stats).unwrap());
    assert_eq!(r["memory_size"], json!(core.memory().len()));
    let blocks = r["blocks"].as_array().unwrap();
    assert_eq!(blocks.len(), out.blocks.len());
    for (b, core_b) in blocks.iter().zip(&out.blocks) {
        assert_eq!(b["outcome"], serde_json::to_value(core_b.outcome).unwrap());
        assert_eq!(b["stored_as"], json!(core_b.stored_as.map(|s| s.0)));
        match &core_b.decision {
            None => assert!(b["decision"].is_null()),
            Some(d) => assert_eq!(b["decision"]["decision"], d.kind().name()),
        }
    }
    // The jittery block was requeried: its proposal is nested rows of one action value each.
    let requery = &blocks[0]["decision"];
    assert_eq!(requery["decision"], "requery", "{requery}");
    let proposal = requery["proposal"].as_array().unwrap();
    assert_eq!(proposal.len(), 4);
    assert!(proposal
        .iter()
        .all(|row| row.as_array().is_some_and(|r| r.len() == 1)));
    let consensus = requery["evidence"]["consensus"].as_array().unwrap();
    assert!(consensus.iter().all(|row| row.is_array()));
    assert_eq!(blocks.last().unwrap()["outcome"], "passed_through");

    let stats = ask(&mut service, json!({"op": "stats"}));
    assert_eq!(stats["version"], PROTOCOL_VERSION);
    assert_eq!(stats["filter"], serde_json::to_value(core.stats()).unwrap());
    assert_eq!(stats["settings"]["segment_len"], 4);
}

#[test]
fn corrections_are_nested_and_episodes_need_an_encoder() {
    let mut service = FilterService::new(settings()).unwrap();
    let (ds, da) = demo_rows(24);
    ask(
        &mut service,
        json!({"op": "seed_demo", "states": ds, "actions": da}),
    );
    let mut actions = da[..4].to_vec();
    actions[2] = vec![-1.0];
    let r = ask(
        &mut service,
        json!({"op": "decide", "states": ds[..4], "actions": actions}),
    );
    assert_eq!(r["decision"], "correct", "{r}");
    assert_eq!(r["replacement"], json!([[0.5]]));
    assert_eq!(r["actions"], json!([[0.5], [0.5], [0.5], [0.5]]));
    assert!(r["stored_as"].is_null());

    let mut plain = FilterService::new(FilterSettings::default()).unwrap();
    let r = ask(
        &mut plain,
        json!({"op": "seed_demo", "states": ds, "actions": da}),
    );
    assert!(
        r["error"].as_str().unwrap().contains("built-in encoder"),
        "{r}"
    );
    let r = ask(&mut plain, json!({"op": "stats", "version": 1}));
    assert!(
        r["error"]
            .as_str()
            .unwrap()
            .contains("protocol version 1 is not supported"),
        "{r}"
    );
}

#[test]
fn save_and_load_round_trip_the_memory() {
    let dir = std::env::temp_dir().join(format!("cil-protocol-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("memory.json");
    let mut a = FilterService::new(settings()).unwrap();
    let r = ask(&mut a, json!({"op": "save", "path": path}));
    assert!(
        r["error"].as_str().unwrap().contains("nothing to save"),
        "{r}"
    );
    let (ds, da) = demo_rows(24);
    ask(
        &mut a,
        json!({"op": "seed_demo", "states": ds, "actions": da}),
    );
    let saved = ask(&mut a, json!({"op": "save", "path": path}));
    assert_eq!(saved["memory_size"], 6, "{saved}");

    let mut b = FilterService::new(settings()).unwrap();
    let loaded = ask(&mut b, json!({"op": "load", "path": path}));
    assert_eq!(loaded["memory_size"], 6, "{loaded}");
    assert_eq!(a.memory(), b.memory());
    let (states, actions, expert) = episode_rows();
    let episode =
        json!({"op": "filter_episode", "states": states, "actions": actions, "expert": expert});
    assert_eq!(ask(&mut a, episode.clone()), ask(&mut b, episode));

    // A snapshot of another dimension is refused, and the memory stays as it was.
    let other = dir.join("other.json");
    let snapshot = consistency_core::MemorySnapshot::from(&CosineMemory::new(7).unwrap());
    std::fs::write(&other, serde_json::to_string(&snapshot).unwrap()).unwrap();
    let r = ask(&mut b, json!({"op": "load", "path": other}));
    assert!(r["error"].as_str().unwrap().contains("dimension 7"), "{r}");
    assert_eq!(b.memory().unwrap().len(), a.memory().unwrap().len());
    let r = ask(
        &mut b,
        json!({"op": "load", "path": dir.join("missing.json")}),
    );
    assert!(r["error"].as_str().unwrap().starts_with("reading"), "{r}");
    let mut off = FilterService::new(settings()).unwrap().with_file_ops(false);
    assert!(ask(&mut off, json!({"op": "load", "path": path}))["error"]
        .as_str()
        .unwrap()
        .contains("disabled"));
    let _ = std::fs::remove_dir_all(&dir);
}
