//! Bodies of the fuzz targets. Each takes arbitrary bytes and must never panic: every failure of the
//! library on such input has to be a structured `Err`.

use consistency_core::{
    resolve, AdmissionRule, ConsistencyConfig, ConsistencyRule, CosineMemory, NoOracle, Origin,
    RequeryPolicy, ScanStrategy, Segment, SegmentMemory, SimilarityGate,
};

/// Reads bytes as a stream of small integers and raw `f32`s (which may be NaN, ±∞ or subnormal).
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn byte(&mut self) -> u8 {
        match self.0.split_first() {
            Some((&b, rest)) => {
                self.0 = rest;
                b
            }
            None => 0,
        }
    }
    fn small(&mut self, max: u8) -> usize {
        usize::from(self.byte() % (max + 1))
    }
    fn f32(&mut self) -> f32 {
        let b = [self.byte(), self.byte(), self.byte(), self.byte()];
        f32::from_le_bytes(b)
    }
    fn floats(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.f32()).collect()
    }
}

/// Segment construction + a decision (both rules), resolution under every policy, and retrieval,
/// all from arbitrary bytes.
pub fn decide_from_bytes(data: &[u8]) {
    let mut b = Bytes(data);
    let (s, a, l, n, d) = (b.small(4), b.small(3), b.small(8), b.small(8), b.small(6));
    let cfg = ConsistencyConfig {
        tau_sim: b.f32(),
        tau_a: b.f32(),
        tau_frac: b.f32(),
        k: b.small(8),
        rho: b.f32(),
        tau_r: if b.byte() % 2 == 0 {
            None
        } else {
            Some(b.f32())
        },
    };
    let scan = [
        ScanStrategy::Exact,
        ScanStrategy::Quantised,
        ScanStrategy::Auto,
    ][b.small(2)];
    let memory = match b.small(3) {
        0 => CosineMemory::new(d),
        c => CosineMemory::with_capacity(d, c),
    };
    let Ok(memory) = memory else { return };
    let mut memory = memory.with_scan(scan);
    for i in 0..n {
        let len = b.small(8);
        let seg = Segment::new(
            b.floats(len * s),
            s,
            b.floats(len * a),
            a,
            b.floats(len),
            Origin {
                episode: i as u64,
                ..Origin::default()
            },
        );
        let z = b.floats(d);
        if let Ok(seg) = seg {
            let _ = memory.insert(seg, &z);
        }
    }
    let cand = Segment::new(
        b.floats(l * s),
        s,
        b.floats(l * a),
        a,
        b.floats(l),
        Origin::default(),
    );
    let z = b.floats(d);
    let _ = memory.top_k(&z, cfg.k);
    let Ok(cand) = cand else { return };
    let rules: Vec<Box<dyn AdmissionRule>> = [
        ConsistencyRule::new(cfg)
            .ok()
            .map(|r| Box::new(r) as Box<dyn AdmissionRule>),
        SimilarityGate::new(cfg.tau_sim)
            .ok()
            .map(|r| Box::new(r) as Box<dyn AdmissionRule>),
    ]
    .into_iter()
    .flatten()
    .collect();
    for rule in rules {
        if let Ok(decision) = rule.decide(&cand, &z, &memory) {
            for policy in [
                RequeryPolicy::Substitute,
                RequeryPolicy::AskExpert,
                RequeryPolicy::Drop,
            ] {
                let r = resolve(&decision, &cand, policy, &mut NoOracle)
                    .expect("a rule's own decision always fits its candidate");
                assert_eq!(r.changed.len(), cand.len());
            }
        }
    }
}

/// Snapshot deserialisation from arbitrary bytes; a snapshot that loads must answer queries and
/// serialise back to an equal memory.
pub fn snapshot_from_bytes(data: &[u8]) {
    let Ok(memory) = serde_json::from_slice::<CosineMemory>(data) else {
        return;
    };
    let q: Vec<f32> = (0..memory.dim())
        .map(|i| if i == 0 { 1.0 } else { 0.5 })
        .collect();
    let hits = memory
        .top_k(&q, 3)
        .expect("a loaded memory answers a valid query");
    assert!(hits.len() <= memory.len().min(3));
    let json = serde_json::to_string(&memory).expect("a loaded memory serialises");
    let back: CosineMemory = serde_json::from_str(&json).expect("its own snapshot loads");
    assert_eq!(back, memory);
}
