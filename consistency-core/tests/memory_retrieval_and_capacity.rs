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
        m.insert(seg.clone(), &[1e-45, 0.0, 0.0]).is_ok(),
        "subnormal but non-zero is fine"
    );
    assert!(m.top_k(&[f32::INFINITY, 0.0, 0.0], 1).is_err());
    assert!(CosineMemory::new(0).is_err() && CosineMemory::with_capacity(3, 0).is_err());
    assert_eq!(m.len(), 1);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn quantised_scan_returns_exactly_the_exact_results(
        dim in 1usize..70, n in 0usize..700, cap in prop::option::of(50usize..400), seed in any::<u64>(), k in 1usize..12,
        dup_every in 2usize..50,
    ) {
        let mut x = seed | 1;
        let mut rnd = move || { x ^= x << 13; x ^= x >> 7; x ^= x << 17; (x >> 40) as f32 / (1u64 << 24) as f32 - 0.5 };
        let seg = Segment::new(vec![0.0], 1, vec![0.0], 1, vec![0.0], Origin::default()).unwrap();
        let mk = |scan| match cap { Some(c) => CosineMemory::with_capacity(dim, c).unwrap().with_scan(scan), None => CosineMemory::new(dim).unwrap().with_scan(scan) };
        let (mut exact, mut quant) = (mk(ScanStrategy::Exact), mk(ScanStrategy::Quantised));
        let mut last: Vec<f32> = vec![1.0; dim];
        for i in 0..n {
            // Some exact duplicates (ties) and some near-duplicates.
            let e: Vec<f32> = if i % dup_every == 0 { last.clone() } else { (0..dim).map(|_| rnd()).collect() };
            if e.iter().all(|&v| v == 0.0) { continue; }
            last = e.clone();
            exact.insert(seg.clone(), &e).unwrap();
            quant.insert(seg.clone(), &e).unwrap();
        }
        for _ in 0..8 {
            let q: Vec<f32> = if rnd() > 0.3 { (0..dim).map(|_| rnd()).collect() } else { last.iter().map(|v| v + rnd() * 1e-3).collect() };
            if q.iter().all(|&v| v == 0.0) { continue; }
            prop_assert_eq!(exact.top_k(&q, k).unwrap(), quant.top_k(&q, k).unwrap());
        }
    }
}
