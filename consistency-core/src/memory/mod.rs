//! Segment memories: stored segments with their embeddings, retrieved by cosine similarity.

use crate::error::{check_finite, Error, Result};
use crate::kernel;

mod quantised;
mod snapshot;
use quantised::QuantisedIndex;
#[cfg(test)]
use snapshot::Fnv1a64;
pub use snapshot::{MemorySnapshot, SnapshotEntry, SnapshotSettings};

use crate::segment::{Admission, Segment, Source};

/// Handle of a stored segment, handed out by [`SegmentMemory::insert`]. Ids increase by one per
/// insertion and are never reused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(transparent))]
pub struct SegmentId(pub u64);

/// A store of accepted segments that answers top-k cosine-similarity queries.
///
/// Retrieval order is part of the contract: highest similarity first, ties broken by lower id.
pub trait SegmentMemory {
    /// Embedding dimension D.
    fn dim(&self) -> usize;

    /// Number of stored segments.
    fn len(&self) -> usize;

    /// Whether the memory holds no segment.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Stores `segment` with its `embedding` and returns its id.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for an embedding of another dimension, [`Error::ZeroNorm`] for a
    /// zero embedding, [`Error::NonFinite`] for NaN or ±∞.
    fn insert(&mut self, segment: Segment, embedding: &[f32]) -> Result<SegmentId>;

    /// The `min(k, len)` stored segments most similar to `query`, as `(id, cosine similarity)`,
    /// highest similarity first, ties broken by lower id.
    ///
    /// # Errors
    /// As [`insert`](SegmentMemory::insert), for the query.
    fn top_k(&self, query: &[f32], k: usize) -> Result<Vec<(SegmentId, f32)>>;

    /// The stored segment with this id, if it is still stored.
    fn get(&self, id: SegmentId) -> Option<&Segment>;
}

impl<T: SegmentMemory + ?Sized> SegmentMemory for Box<T> {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn len(&self) -> usize {
        (**self).len()
    }
    fn insert(&mut self, segment: Segment, embedding: &[f32]) -> Result<SegmentId> {
        (**self).insert(segment, embedding)
    }
    fn top_k(&self, query: &[f32], k: usize) -> Result<Vec<(SegmentId, f32)>> {
        (**self).top_k(query, k)
    }
    fn get(&self, id: SegmentId) -> Option<&Segment> {
        (**self).get(id)
    }
}

/// Checks dimension and finiteness of `v` and returns it scaled to unit L2 norm.
pub(crate) fn normalised(what: &'static str, v: &[f32], dim: usize) -> Result<Vec<f32>> {
    if v.len() != dim {
        return Err(Error::DimensionMismatch {
            what,
            expected: dim,
            got: v.len(),
        });
    }
    check_finite(what, v)?;
    let norm = v
        .iter()
        .map(|&x| f64::from(x) * f64::from(x))
        .sum::<f64>()
        .sqrt();
    if norm.is_nan() || norm <= 0.0 || !norm.is_finite() {
        return Err(Error::ZeroNorm);
    }
    let out: Vec<f32> = v.iter().map(|&x| (f64::from(x) / norm) as f32).collect();
    if out.iter().all(|&x| x == 0.0) {
        return Err(Error::ZeroNorm);
    }
    Ok(out)
}

/// Is `a` (similarity, id) ranked before `b`? Higher similarity first, then lower id.
#[inline]
pub(crate) fn ranks_before(a: (f32, u64), b: (f32, u64)) -> bool {
    a.0 > b.0 || (a.0 == b.0 && a.1 < b.1)
}

/// [`ranks_before`] as an ordering (`Less`: `a` is retrieved first).
fn retrieval_order(a: &(f32, u64), b: &(f32, u64)) -> std::cmp::Ordering {
    if ranks_before(*a, *b) {
        std::cmp::Ordering::Less
    } else if ranks_before(*b, *a) {
        std::cmp::Ordering::Greater
    } else {
        std::cmp::Ordering::Equal
    }
}

/// The reference [`SegmentMemory`]: brute-force cosine similarity over embeddings stored
/// contiguously and pre-normalised, with optional capacity and oldest-first eviction.
///
/// ```
/// use consistency_core::{CosineMemory, Origin, Segment, SegmentId, SegmentMemory};
/// let seg = Segment::from_rows(&[vec![0.0]], &[vec![1.0]], &[0.0], Origin::default())?;
/// let mut memory = CosineMemory::with_capacity(2, 2)?;
/// let a = memory.insert(seg.clone(), &[1.0, 0.0])?;
/// let b = memory.insert(seg.clone(), &[0.0, 3.0])?;
/// let hits = memory.top_k(&[1.0, 1.0], 5)?;
/// assert_eq!(hits.iter().map(|h| h.0).collect::<Vec<_>>(), vec![a, b]); // equal similarity: lower id first
/// memory.insert(seg, &[1.0, 1.0])?;                                   // evicts the oldest (a)
/// assert!(memory.get(a).is_none() && memory.len() == 2);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(try_from = "MemorySnapshot", into = "MemorySnapshot")
)]
pub struct CosineMemory {
    dim: usize,
    capacity: Option<usize>,
    next_id: u64,
    /// Slot-major unit-norm embeddings (slots × dim).
    embeddings: Vec<f32>,
    /// Segment of each slot.
    segments: Vec<Segment>,
    /// Id of each slot.
    ids: Vec<u64>,
    /// How `top_k` scans.
    scan: ScanStrategy,
    /// The 8-bit index of the quantised pre-scan.
    index: QuantisedIndex,
}

/// How [`CosineMemory::top_k`](SegmentMemory::top_k) scans the stored embeddings. Every strategy
/// returns exactly the same results; they differ only in speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum ScanStrategy {
    /// Exact f32 dot products against every stored embedding.
    Exact,
    /// A pre-scan over 8-bit codes of the embeddings (a quarter of the memory traffic) with a
    /// rigorous bound on the quantisation error, then exact f32 re-scoring of every segment that the
    /// bound cannot rule out. Exact results.
    Quantised,
    /// `Exact` below 256 stored segments, `Quantised` from there on.
    #[default]
    Auto,
}

/// Below this many segments `Auto` scans exactly.
const AUTO_QUANTISED_MIN: usize = 256;

impl CosineMemory {
    /// An unbounded memory for embeddings of dimension `dim`.
    ///
    /// # Errors
    /// [`Error::ZeroDim`] when `dim` is 0.
    pub fn new(dim: usize) -> Result<Self> {
        if dim == 0 {
            return Err(Error::ZeroDim {
                what: "embedding dim",
            });
        }
        Ok(CosineMemory {
            dim,
            capacity: None,
            next_id: 0,
            embeddings: Vec::new(),
            segments: Vec::new(),
            ids: Vec::new(),
            scan: ScanStrategy::Auto,
            index: QuantisedIndex::default(),
        })
    }

    /// The largest `capacity` a memory accepts ([`with_capacity`](CosineMemory::with_capacity) and
    /// snapshots): 10,000,000 segments. A capacity is only an upper bound (storage grows with the
    /// segments actually stored), but no real use comes near it: at dimension 16 the embeddings of
    /// a full memory alone take 640 MB. Checked before anything is allocated.
    pub const MAX_CAPACITY: usize = 10_000_000;

    /// A memory holding at most `capacity` segments; inserting into a full memory evicts the oldest.
    ///
    /// # Errors
    /// [`Error::ZeroDim`] when `dim` or `capacity` is 0, [`Error::InvalidConfig`] when `capacity`
    /// exceeds [`MAX_CAPACITY`](CosineMemory::MAX_CAPACITY).
    pub fn with_capacity(dim: usize, capacity: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(Error::ZeroDim { what: "capacity" });
        }
        if capacity > Self::MAX_CAPACITY {
            return Err(Error::config(
                "capacity",
                capacity,
                "capacity <= 10000000 (CosineMemory::MAX_CAPACITY)",
            ));
        }
        let mut m = CosineMemory::new(dim)?;
        m.capacity = Some(capacity);
        // At most 4 MB up front, whatever `capacity` and `dim` say; the rest grows as needed.
        m.embeddings
            .reserve(capacity.saturating_mul(dim).min(1 << 20));
        Ok(m)
    }

    /// The capacity, if bounded.
    pub fn capacity(&self) -> Option<usize> {
        self.capacity
    }

    /// The stored unit-norm embedding of `id`, if still stored.
    pub fn embedding(&self, id: SegmentId) -> Option<&[f32]> {
        self.slot(id)
            .map(|s| &self.embeddings[s * self.dim..(s + 1) * self.dim])
    }

    /// Ids of the stored segments, oldest first.
    pub fn ids(&self) -> Vec<SegmentId> {
        let first = self.next_id - self.ids.len() as u64;
        (first..self.next_id).map(SegmentId).collect()
    }

    fn slot(&self, id: SegmentId) -> Option<usize> {
        let first = self.next_id - self.ids.len() as u64;
        if id.0 < first || id.0 >= self.next_id {
            return None;
        }
        let slot = match self.capacity {
            Some(c) => (id.0 % c as u64) as usize,
            None => id.0 as usize,
        };
        debug_assert_eq!(self.ids.get(slot), Some(&id.0));
        Some(slot)
    }

    fn insert_normalised(&mut self, segment: Segment, unit: &[f32]) -> SegmentId {
        let id = self.next_id;
        self.next_id += 1;
        let slot = match self.capacity {
            Some(c) if self.ids.len() == c => {
                let slot = (id % c as u64) as usize;
                self.embeddings[slot * self.dim..(slot + 1) * self.dim].copy_from_slice(unit);
                self.segments[slot] = segment;
                self.ids[slot] = id;
                slot
            }
            _ => {
                self.embeddings.extend_from_slice(unit);
                self.segments.push(segment);
                self.ids.push(id);
                self.ids.len() - 1
            }
        };
        self.index.set(slot, unit, self.dim);
        SegmentId(id)
    }

    /// Sets how [`top_k`](SegmentMemory::top_k) scans (results are identical; only speed differs).
    pub fn with_scan(mut self, scan: ScanStrategy) -> Self {
        self.scan = scan;
        self
    }

    /// The scan strategy.
    pub fn scan(&self) -> ScanStrategy {
        self.scan
    }

    /// Exact top-k of the unit query `q`, in retrieval order.
    fn top_k_exact(&self, q: &[f32], k: usize) -> Vec<(f32, u64)> {
        let mut scores = vec![0f32; self.ids.len()];
        kernel::scores_f32(q, &self.embeddings, self.dim, &mut scores);
        select(
            scores
                .iter()
                .enumerate()
                .map(|(slot, &s)| (s, self.ids[slot])),
            k,
        )
    }
}

/// The `k` best `(similarity, id)` pairs in retrieval order (the order of [`ranks_before`], a total
/// order for finite scores and distinct ids).
pub(crate) fn select(items: impl Iterator<Item = (f32, u64)>, k: usize) -> Vec<(f32, u64)> {
    if k == 0 {
        return Vec::new();
    }
    let order = retrieval_order;
    let mut best: Vec<(f32, u64)> = items.collect();
    if best.len() > k {
        best.select_nth_unstable_by(k - 1, order);
        best.truncate(k);
    }
    best.sort_unstable_by(order);
    best
}

impl SegmentMemory for CosineMemory {
    fn dim(&self) -> usize {
        self.dim
    }

    fn len(&self) -> usize {
        self.ids.len()
    }

    fn insert(&mut self, segment: Segment, embedding: &[f32]) -> Result<SegmentId> {
        let unit = normalised("embedding", embedding, self.dim)?;
        Ok(self.insert_normalised(segment, &unit))
    }

    fn top_k(&self, query: &[f32], k: usize) -> Result<Vec<(SegmentId, f32)>> {
        let q = normalised("query embedding", query, self.dim)?;
        let k = k.min(self.ids.len());
        if k == 0 {
            return Ok(Vec::new());
        }
        let quantised = match self.scan {
            ScanStrategy::Exact => false,
            ScanStrategy::Quantised => true,
            ScanStrategy::Auto => self.ids.len() >= AUTO_QUANTISED_MIN,
        };
        let best = if quantised {
            let rows = quantised::Rows {
                dim: self.dim,
                embeddings: &self.embeddings,
                ids: &self.ids,
            };
            self.index.top_k(&q, k, &rows)
        } else {
            self.top_k_exact(&q, k)
        };
        Ok(best
            .into_iter()
            .map(|(s, id)| (SegmentId(id), s.clamp(-1.0, 1.0)))
            .collect())
    }

    fn get(&self, id: SegmentId) -> Option<&Segment> {
        self.slot(id).map(|s| &self.segments[s])
    }
}

/// Cosine similarity of two vectors of equal dimension.
///
/// # Errors
/// [`Error::DimensionMismatch`], [`Error::NonFinite`] or [`Error::ZeroNorm`].
pub fn cosine_similarity(a: &[f32], b: &[f32]) -> Result<f32> {
    let ua = normalised("a", a, a.len().max(1))?;
    let ub = normalised("b", b, ua.len())?;
    Ok(kernel::dot(&ua, &ub).clamp(-1.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::Origin;
    use proptest::prelude::*;

    /// Top-k by brute force: every stored row scored with the scan's arithmetic, fully sorted.
    fn reference_top_k(m: &CosineMemory, query: &[f32], k: usize) -> Vec<(SegmentId, f32)> {
        let q = normalised("query embedding", query, m.dim).unwrap();
        let mut all: Vec<(f32, u64)> = m
            .ids()
            .into_iter()
            .map(|id| (kernel::dot(&q, m.embedding(id).unwrap()), id.0))
            .collect();
        all.sort_by(retrieval_order);
        all.truncate(k);
        all.into_iter()
            .map(|(s, id)| (SegmentId(id), s.clamp(-1.0, 1.0)))
            .collect()
    }

    /// FNV-1a 64 test vectors from the FNV reference (Landon Curt Noll's `test_fnv.c`).
    #[test]
    fn fnv1a_64_matches_the_reference_vectors() {
        for (input, want) in [
            (&b""[..], 0xcbf2_9ce4_8422_2325u64),
            (b"a", 0xaf63_dc4c_8601_ec8c),
            (b"foobar", 0x8594_4171_f739_67e8),
        ] {
            let mut h = Fnv1a64::new();
            h.bytes(input);
            assert_eq!(h.0, want, "{input:?}");
        }
    }

    /// A snapshot's checksum changes with every single-bit flip of any f32 or integer it covers.
    #[test]
    fn every_single_bit_of_the_payload_changes_the_checksum() {
        let seg = Segment::new(
            vec![0.5, 1.0],
            1,
            vec![0.5, -2.0],
            1,
            vec![0.0, 1.0],
            Origin::default(),
        )
        .unwrap();
        let mut m = CosineMemory::new(2).unwrap();
        m.insert(seg, &[3.0, 4.0]).unwrap();
        let snap = MemorySnapshot::from(&m);
        let base = snap.payload_checksum();
        for bit in 0..32 {
            let mut s = snap.clone();
            s.entries[0].embedding[1] =
                f32::from_bits(s.entries[0].embedding[1].to_bits() ^ (1 << bit));
            assert_ne!(s.payload_checksum(), base, "embedding bit {bit}");
        }
        for bit in 0..64 {
            let mut s = snap.clone();
            s.next_id ^= 1 << bit;
            assert_ne!(s.payload_checksum(), base, "next_id bit {bit}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Every scan returns exactly the brute-force top-k (ids, order and similarities, bit for bit),
        /// with many similarity ties (few distinct directions) or none, evictions included.
        #[test]
        fn scans_equal_the_brute_force_top_k(
            n in 1usize..700,
            dim in 1usize..20,
            distinct in prop::sample::select(vec![3usize, 50, 100_000]),
            k in 1usize..80,
            cap in prop::option::of(1usize..400),
            seed in any::<u64>(),
        ) {
            let mut x = seed | 1;
            let mut rnd = move || {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x
            };
            let dirs: Vec<Vec<f32>> = (0..distinct.min(n + 1))
                .map(|_| (0..dim).map(|_| (rnd() >> 40) as f32 / (1u64 << 23) as f32 - 1.0 + 1e-3).collect())
                .collect();
            let seg = Segment::new(vec![0.0], 1, vec![0.0], 1, vec![0.0], Origin::default()).unwrap();
            let mut exact = match cap { Some(c) => CosineMemory::with_capacity(dim, c).unwrap(), None => CosineMemory::new(dim).unwrap() }
                .with_scan(ScanStrategy::Exact);
            let mut quant = exact.clone().with_scan(ScanStrategy::Quantised);
            let mut auto = exact.clone().with_scan(ScanStrategy::Auto);
            for _ in 0..n {
                let d = &dirs[(rnd() % dirs.len() as u64) as usize];
                let scale = 1.0 + (rnd() % 3) as f32;
                let e: Vec<f32> = d.iter().map(|v| v * scale).collect();
                exact.insert(seg.clone(), &e).unwrap();
                quant.insert(seg.clone(), &e).unwrap();
                auto.insert(seg.clone(), &e).unwrap();
            }
            for _ in 0..3 {
                let q: Vec<f32> = if rnd() % 2 == 0 {
                    dirs[(rnd() % dirs.len() as u64) as usize].clone()
                } else {
                    (0..dim).map(|_| (rnd() >> 40) as f32 / (1u64 << 23) as f32 - 1.0 + 1e-3).collect()
                };
                let want = reference_top_k(&exact, &q, k);
                for m in [&exact, &quant, &auto] {
                    let got = m.top_k(&q, k).unwrap();
                    prop_assert_eq!(
                        got.iter().map(|(id, s)| (id.0, s.to_bits())).collect::<Vec<_>>(),
                        want.iter().map(|(id, s)| (id.0, s.to_bits())).collect::<Vec<_>>()
                    );
                }
            }
        }
    }
}
