//! Serde round trips of memory snapshots, segments and decisions (feature `serde`).
#![cfg(feature = "serde")]

mod common;

use common::*;
use consistency_core::*;
use proptest::prelude::*;

const D: usize = 5;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn snapshot_round_trips(es in entries(0..30, D), cap in prop::option::of(1usize..12), q in embedding(D)) {
        let mut m = match cap { Some(c) => CosineMemory::with_capacity(D, c).unwrap(), None => CosineMemory::new(D).unwrap() };
        for (s, z) in &es {
            m.insert(s.clone(), z).unwrap();
        }
        let json = serde_json::to_string(&m).unwrap();
        let back: CosineMemory = serde_json::from_str(&json).unwrap();
        prop_assert_eq!(&back, &m);
        prop_assert_eq!(back.top_k(&q, 7).unwrap(), m.top_k(&q, 7).unwrap());
        // And it keeps working identically after more insertions.
        let (mut a, mut b) = (m, back);
        for (s, z) in es.iter().take(3) {
            prop_assert_eq!(a.insert(s.clone(), z).unwrap(), b.insert(s.clone(), z).unwrap());
        }
        prop_assert_eq!(a, b);
    }

    #[test]
    fn decisions_round_trip(es in entries(1..10, D), cand in segment(4, 2, 2), z in embedding(D), cfg in config()) {
        let d = ConsistencyRule::new(cfg).unwrap().decide(&cand, &z, &memory_of(D, &es)).unwrap();
        let back: Decision = serde_json::from_str(&serde_json::to_string(&d).unwrap()).unwrap();
        prop_assert_eq!(back, d);
        let back: Segment = serde_json::from_str(&serde_json::to_string(&cand).unwrap()).unwrap();
        prop_assert_eq!(back, cand);
    }
}

#[test]
fn malformed_snapshots_are_errors() {
    let seg = serde_json::json!({"state_dim": 1, "action_dim": 1, "states": [0.0], "actions": [0.0], "rewards": [0.0]});
    let snap = |dim: usize, cap: Option<usize>, next: u64, ids: &[u64], emb: serde_json::Value| {
        let entries: Vec<_> = ids.iter().map(|&id| serde_json::json!({"id": id, "embedding": emb.clone(), "segment": seg.clone()})).collect();
        // A well-formed version-2 snapshot with a valid checksum, so that the structural checks
        // behind the checksum are the ones exercised.
        let raw = serde_json::json!({"version": 2, "dim": dim, "capacity": cap, "next_id": next, "entries": entries, "checksum": ""});
        let sealed = serde_json::from_value::<MemorySnapshot>(raw)
            .unwrap()
            .with_checksum();
        serde_json::to_string(&sealed).unwrap()
    };
    let ok = snap(2, Some(2), 5, &[3, 4], serde_json::json!([1.0, 0.0]));
    assert!(serde_json::from_str::<CosineMemory>(&ok).is_ok());
    for bad in [
        snap(2, Some(2), 5, &[2, 4], serde_json::json!([1.0, 0.0])), // non-consecutive ids
        snap(2, Some(1), 5, &[3, 4], serde_json::json!([1.0, 0.0])), // over capacity
        snap(2, Some(3), 5, &[3, 4], serde_json::json!([1.0, 0.0])), // evicted but not full
        snap(2, None, 5, &[3, 4], serde_json::json!([1.0, 0.0])),    // unbounded with a gap
        snap(2, None, 1, &[3, 4], serde_json::json!([1.0, 0.0])),    // next_id below count
        snap(2, None, 2, &[0, 1], serde_json::json!([0.0, 0.0])),    // zero norm
        snap(2, None, 2, &[0, 1], serde_json::json!([1.0])),         // wrong dimension
        snap(0, None, 0, &[], serde_json::json!([])),                // zero dimension
        snap(2, Some(0), 0, &[], serde_json::json!([])),             // zero capacity
        r#"{"version": 3, "dim": 2, "capacity": null, "next_id": 0, "entries": []}"#.to_string(),
        r#"{"version": 2, "dim": 2, "capacity": null, "next_id": 0, "entries": [], "extra": 1}"#
            .to_string(),
        r#"{"version": 2, "dim": 2"#.to_string(),
    ] {
        assert!(
            serde_json::from_str::<CosineMemory>(&bad).is_err(),
            "accepted {bad}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// A consensus rule read from JSON passes through `ConsensusRule::new`: a bad config in it is
    /// refused when it is read, naming the field, and a good one decides as the rule it came from.
    #[test]
    fn deserialised_bad_consensus_configs_are_errors(es in entries(1..10, D), cand in segment(4, 2, 2), z in embedding(D)) {
        let good = ConsensusRule::default();
        let json = serde_json::to_value(good).unwrap();
        let back: ConsensusRule = serde_json::from_value(json.clone()).unwrap();
        let memory = memory_of(D, &es);
        prop_assert_eq!(back.decide(&cand, &z, &memory).unwrap(), good.decide(&cand, &z, &memory).unwrap());
        let mut bad = json;
        bad["retrieval"]["k_steps"] = serde_json::json!(0);
        let err = serde_json::from_value::<ConsensusRule>(bad).unwrap_err().to_string();
        prop_assert!(err.contains("k_steps"), "{}", err);
    }
}
