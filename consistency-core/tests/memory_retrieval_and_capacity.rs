//! Property tests of `CosineMemory`: retrieval order, capacity, snapshots.

mod common;

use common::*;
use consistency_core::*;
use proptest::prelude::*;

const D: usize = 5;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn top_k_returns_min_k_n_in_documented_order(es in entries(0..40, D), q in embedding(D), k in 0usize..12) {
        let m = memory_of(D, &es);
        let hits = m.top_k(&q, k).unwrap();
        prop_assert_eq!(hits.len(), k.min(es.len()));
        for w in hits.windows(2) {
            prop_assert!(w[0].1 > w[1].1 || (w[0].1 == w[1].1 && w[0].0 < w[1].0), "{:?} before {:?}", w[0], w[1]);
        }
        // Nothing left out scores higher than the last hit.
        if let Some(&(_, last)) = hits.last() {
            let mut all: Vec<f64> = es.iter().map(|(_, e)| cos64(&q, e)).collect();
            all.sort_by(|a, b| b.partial_cmp(a).unwrap());
            prop_assert!((f64::from(last) - all[hits.len() - 1]).abs() < 1e-5);
            for (i, &(_, s)) in hits.iter().enumerate() {
                prop_assert!((f64::from(s) - all[i]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn ties_break_by_lower_id(n in 1usize..20, q in embedding(D), k in 1usize..25) {
        let seg = Segment::new(vec![0.0], 1, vec![0.0], 1, vec![0.0], Origin::default()).unwrap();
        let mut m = CosineMemory::new(D).unwrap();
        for i in 0..n {
            // The same direction at different scales: identical similarity.
            let e: Vec<f32> = q.iter().map(|v| v * 2f32.powi(i as i32 % 5)).collect();
            m.insert(seg.clone(), &e).unwrap();
        }
        let ids: Vec<u64> = m.top_k(&q, k).unwrap().iter().map(|h| h.0 .0).collect();
        prop_assert_eq!(ids, (0..k.min(n) as u64).collect::<Vec<_>>());
    }

    #[test]
    fn capacity_is_never_exceeded_and_evicts_oldest(es in entries(1..40, D), cap in 1usize..10) {
        let mut m = CosineMemory::with_capacity(D, cap).unwrap();
        for (i, (s, z)) in es.iter().enumerate() {
            let id = m.insert(s.clone(), z).unwrap();
            prop_assert_eq!(id, SegmentId(i as u64));
            prop_assert!(m.len() <= cap);
            prop_assert_eq!(m.len(), (i + 1).min(cap));
            let oldest = (i + 1).saturating_sub(cap) as u64;
            prop_assert!(oldest == 0 || m.get(SegmentId(oldest - 1)).is_none());
            prop_assert_eq!(m.get(SegmentId(oldest)), Some(&es[oldest as usize].0));
            prop_assert_eq!(m.get(id), Some(s));
        }
        prop_assert!(m.top_k(&es[0].1, 100).unwrap().len() <= cap);
    }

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
        serde_json::json!({"version": 1, "dim": dim, "capacity": cap, "next_id": next, "entries": entries}).to_string()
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
        r#"{"version": 2, "dim": 2, "capacity": null, "next_id": 0, "entries": []}"#.to_string(),
        r#"{"version": 1, "dim": 2, "capacity": null, "next_id": 0, "entries": [], "extra": 1}"#
            .to_string(),
        r#"{"version": 1, "dim": 2"#.to_string(),
    ] {
        assert!(
            serde_json::from_str::<CosineMemory>(&bad).is_err(),
            "accepted {bad}"
        );
    }
}

#[test]
fn bad_embeddings_are_errors() {
    let seg = Segment::new(vec![0.0], 1, vec![0.0], 1, vec![0.0], Origin::default()).unwrap();
    let mut m = CosineMemory::new(3).unwrap();
    assert!(matches!(
        m.insert(seg.clone(), &[1.0, 0.0]),
        Err(Error::DimensionMismatch {
            expected: 3,
            got: 2,
            ..
        })
    ));
    assert!(matches!(
        m.insert(seg.clone(), &[0.0; 3]),
        Err(Error::ZeroNorm)
    ));
    assert!(matches!(
        m.insert(seg.clone(), &[f32::NAN, 1.0, 0.0]),
        Err(Error::NonFinite { .. })
    ));
    assert!(
        matches!(m.insert(seg.clone(), &[1e-45, 0.0, 0.0]), Ok(_)),
        "subnormal but non-zero is fine"
    );
    assert!(m.top_k(&[f32::INFINITY, 0.0, 0.0], 1).is_err());
    assert!(CosineMemory::new(0).is_err() && CosineMemory::with_capacity(3, 0).is_err());
    assert_eq!(m.len(), 1);
}
