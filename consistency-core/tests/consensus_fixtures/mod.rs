//! Fixtures shared by the consensus rule's property tests (included with `mod consensus_fixtures;`):
//! a smooth clean expert over a 2-D context, tracks of distinct states, and memories built with the
//! context encoder.
#![allow(dead_code)]

use consistency_core::*;
use proptest::prelude::*;

/// The clean expert: a smooth function of the 2-D context.
pub fn expert(x: &[f32]) -> Vec<f32> {
    vec![(1.3 * x[0]).sin() * 0.8, 0.5 * x[1] - 0.2 * x[0]]
}

/// A segment of 2-D states and 2-D actions, zero rewards, from episode `episode`.
pub fn segment(states: &[f32], actions: Vec<f32>, episode: u64) -> Segment {
    let l = states.len() / 2;
    Segment::new(
        states.to_vec(),
        2,
        actions,
        2,
        vec![0.0; l],
        Origin {
            episode,
            ..Origin::default()
        },
    )
    .expect("valid by construction")
}

/// The clean expert's actions along `states`.
pub fn clean(states: &[f32]) -> Vec<f32> {
    states.chunks(2).flat_map(expert).collect()
}

/// A track of `l` steps with 2-D states in [−1, 1]², steps at least 0.05 apart.
pub fn track(l: std::ops::RangeInclusive<usize>) -> impl Strategy<Value = Vec<f32>> {
    l.prop_flat_map(|l| prop::collection::vec(-1.0f32..1.0, 2 * l))
        .prop_filter("distinct steps", |s| {
            s.chunks(2).enumerate().all(|(i, a)| {
                s.chunks(2)
                    .skip(i + 1)
                    .all(|b| (a[0] - b[0]).hypot(a[1] - b[1]) > 0.05)
            })
        })
}

/// A memory holding `segments`, embedded by `enc`.
pub fn memory_of(segments: &[Segment], enc: &ContextEncoder) -> CosineMemory {
    let mut m = CosineMemory::new(enc.dim()).unwrap();
    for s in segments {
        m.insert(s.clone(), &enc.encode(s).unwrap()).unwrap();
    }
    m
}

/// The case of `candidate` against a memory of `segments`, all embedded by `enc`.
pub fn case(segments: &[Segment], candidate: Segment, enc: &ContextEncoder) -> testing::Case {
    testing::Case {
        entries: segments
            .iter()
            .map(|s| (s.clone(), enc.encode(s).unwrap()))
            .collect(),
        embedding: enc.encode(&candidate).unwrap(),
        candidate,
    }
}

/// `candidate` with the clean labels `clean` at every step but those in `corrupted`.
pub fn noisy(
    segments: &[Segment],
    candidate: Segment,
    clean: Segment,
    corrupted: &[usize],
    enc: &ContextEncoder,
) -> testing::Noisy {
    let l = candidate.len();
    testing::Noisy {
        case: case(segments, candidate, enc),
        clean,
        corrupted: (0..l).map(|t| corrupted.contains(&t)).collect(),
    }
}
