//! Shared generators for the property tests (included with `mod common;`).
#![allow(dead_code)]

use consistency_core::*;
use proptest::prelude::*;

/// A segment of `len` steps with the given dimensions, values in [-1, 1].
pub fn segment(len: usize, s: usize, a: usize) -> impl Strategy<Value = Segment> {
    (
        prop::collection::vec(-1.0f32..1.0, len * s),
        prop::collection::vec(-1.0f32..1.0, len * a),
        prop::collection::vec(-1.0f32..1.0, len),
    )
        .prop_map(move |(st, ac, r)| {
            Segment::new(st, s, ac, a, r, Origin::default()).expect("valid by construction")
        })
}

/// A non-zero embedding of dimension `d`.
pub fn embedding(d: usize) -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(-1.0f32..1.0, d)
        .prop_filter("non-zero", |v| v.iter().map(|x| x * x).sum::<f32>() > 1e-3)
}

/// `n` (segment, embedding) pairs with segments of 1..=6 steps, 2-D states, 2-D actions.
pub fn entries(
    n: std::ops::Range<usize>,
    d: usize,
) -> impl Strategy<Value = Vec<(Segment, Vec<f32>)>> {
    prop::collection::vec(
        (1usize..=6).prop_flat_map(move |l| (segment(l, 2, 2), embedding(d))),
        n,
    )
}

/// A valid rule configuration.
pub fn config() -> impl Strategy<Value = ConsistencyConfig> {
    (
        -0.5f32..0.99,
        0.05f32..1.5,
        0.1f32..=1.0,
        1usize..8,
        0.0f32..=1.0,
    )
        .prop_map(|(tau_sim, tau_a, tau_frac, k, rho)| ConsistencyConfig {
            tau_sim,
            tau_a,
            tau_frac,
            k,
            rho,
            tau_r: None,
        })
}

/// A memory holding `entries`, inserted in order.
pub fn memory_of(d: usize, entries: &[(Segment, Vec<f32>)]) -> CosineMemory {
    let mut m = CosineMemory::new(d).expect("d > 0");
    for (s, z) in entries {
        m.insert(s.clone(), z).expect("valid entry");
    }
    m
}

/// Cosine similarity computed independently of the crate, in f64.
pub fn cos64(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| f64::from(x) * f64::from(y))
        .sum();
    let na: f64 = a.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>().sqrt();
    dot / (na * nb)
}
