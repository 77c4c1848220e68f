//! Segment memories: stored segments with their embeddings, retrieved by cosine similarity.

use crate::error::{check_finite, Error, Result};
use crate::kernel;

mod quantised;
use quantised::QuantisedIndex;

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

/// Serialisable snapshot of a [`CosineMemory`]: its configuration and entries, oldest first, and
/// a checksum of all of it.
///
/// Loading ([`CosineMemory::try_from`]) checks, in this order and before building anything: the
/// format [`version`](MemorySnapshot::version) ([`MemorySnapshot::VERSION`]; version-1 snapshots,
/// which had no checksum, are refused with an error naming the version), the capacity
/// (at most [`CosineMemory::MAX_CAPACITY`]), the [`checksum`](MemorySnapshot::checksum) over the
/// payload, then every field: dimensions, finiteness, unit norms (within
/// [`MemorySnapshot::NORM_TOLERANCE`]; an unnormalised embedding is an error, never silently
/// renormalised), ids and the capacity's eviction layout. Any error leaves nothing built: a
/// caller that replaces its memory only with a loaded one keeps the old memory intact.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct MemorySnapshot {
    /// Format version ([`MemorySnapshot::VERSION`], currently 2).
    pub version: u32,
    /// Embedding dimension.
    pub dim: usize,
    /// Capacity, if bounded.
    pub capacity: Option<usize>,
    /// The id the next insertion gets.
    pub next_id: u64,
    /// Entries, oldest first (ids `next_id - len .. next_id`).
    pub entries: Vec<SnapshotEntry>,
    /// [`MemorySnapshot::payload_checksum`] of the other fields, as 16 lowercase hex digits
    /// (absent in version 1; a snapshot without it reads as `""` and is refused).
    #[cfg_attr(feature = "serde", serde(default))]
    pub checksum: String,
}

/// One stored segment in a [`MemorySnapshot`].
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct SnapshotEntry {
    /// The segment's id.
    pub id: SegmentId,
    /// Its unit-norm embedding.
    pub embedding: Vec<f32>,
    /// The segment.
    pub segment: Segment,
}

/// FNV-1a, 64 bits (offset basis 0xcbf29ce484222325, prime 0x100000001b3), fed the payload's
/// canonical bytes.
///
/// Why this checksum: the core depends on nothing but `thiserror` (and `serde`), so it cannot use
/// a CRC or hash crate, and the check guards against corruption and careless edits, not against
/// an adversary (anyone can recompute it). FNV-1a is a few lines, fast, and has the property that
/// matters here: each step `h ↦ (h ⊕ byte)·prime mod 2⁶⁴` is a bijection of the state for a given
/// byte (the prime is odd) and injective in the byte for a given state, so inputs of equal length
/// that differ in exactly one byte (every single flipped bit, e.g. a label 0.5 → 1.5) always get
/// different checksums; other changes collide with probability about 2⁻⁶⁴. Test vectors from the
/// FNV reference are in this module's tests.
#[derive(Debug, Clone, Copy)]
struct Fnv1a64(u64);

impl Fnv1a64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    fn new() -> Self {
        Fnv1a64(Self::OFFSET)
    }

    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(Self::PRIME);
        }
    }

    /// An unsigned integer as 8 little-endian bytes (`usize` widened, so 32- and 64-bit targets
    /// agree).
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    /// A length-prefixed run of f32 bit patterns (little-endian): `-0.0` and `0.0` differ.
    fn f32s(&mut self, values: &[f32]) {
        self.u64(values.len() as u64);
        for v in values {
            self.bytes(&v.to_bits().to_le_bytes());
        }
    }
}

impl MemorySnapshot {
    /// The snapshot format version this build writes and reads.
    pub const VERSION: u32 = 2;

    /// How far the L2 norm of a snapshot embedding (computed in f64) may be from 1: 1e-6. The
    /// memory stores each embedding as its f64 unit vector rounded to f32, whose norm is within
    /// about 6e-8 of 1 (half an f32 ulp per component), so every embedding a memory wrote passes
    /// with a 16× margin, and anything that was not normalised fails.
    pub const NORM_TOLERANCE: f64 = 1e-6;

    /// The checksum of the payload (every field but `checksum`) as 16 lowercase hex digits:
    /// FNV-1a 64 over a canonical byte encoding of the content, not over any text form, so it is
    /// the same however the snapshot is serialised (JSON spacing, key order, number spelling).
    ///
    /// The encoding, all integers as u64 little-endian and floats as their f32 bit patterns
    /// (little-endian), every list prefixed by its length: `version`, `dim`, `capacity` (0 for
    /// unbounded, else 1 then the capacity), `next_id`, the number of entries, then per entry: `id`,
    /// `embedding`, and the segment's `state_dim`, `action_dim`, `states`, `actions`, `rewards`,
    /// `context_dim` and `contexts` (0 and empty without attached context features, as in the
    /// JSON), origin `episode`, `start`, `source` (0 bootstrap, 1 online) and
    /// `admission` (0 unfiltered, 1 kept, 2 corrected, 3 substituted, 4 relabelled).
    pub fn payload_checksum(&self) -> String {
        let mut h = Fnv1a64::new();
        h.u64(u64::from(self.version));
        h.u64(self.dim as u64);
        match self.capacity {
            None => h.u64(0),
            Some(c) => {
                h.u64(1);
                h.u64(c as u64);
            }
        }
        h.u64(self.next_id);
        h.u64(self.entries.len() as u64);
        for e in &self.entries {
            h.u64(e.id.0);
            h.f32s(&e.embedding);
            let s = &e.segment;
            h.u64(s.state_dim() as u64);
            h.u64(s.action_dim() as u64);
            h.f32s(s.states());
            h.f32s(s.actions());
            h.f32s(s.rewards());
            // The attached context features as stored (0 and none when the states are the
            // context), not `Segment::contexts`, which falls back to the states.
            if s.has_contexts() {
                h.u64(s.context_dim() as u64);
                h.f32s(s.contexts());
            } else {
                h.u64(0);
                h.f32s(&[]);
            }
            let origin = s.origin();
            h.u64(origin.episode);
            h.u64(origin.start as u64);
            h.u64(match origin.source {
                Source::Bootstrap => 0,
                Source::Online => 1,
            });
            h.u64(match s.admission() {
                Admission::Unfiltered => 0,
                Admission::Kept => 1,
                Admission::Corrected => 2,
                Admission::Substituted => 3,
                Admission::Relabelled => 4,
            });
        }
        format!("{:016x}", h.0)
    }

    /// Sets [`checksum`](MemorySnapshot::checksum) to the payload's (for a snapshot built or
    /// edited by hand).
    pub fn with_checksum(mut self) -> Self {
        self.checksum = self.payload_checksum();
        self
    }
}

impl From<CosineMemory> for MemorySnapshot {
    fn from(m: CosineMemory) -> Self {
        MemorySnapshot::from(&m)
    }
}

impl From<&CosineMemory> for MemorySnapshot {
    fn from(m: &CosineMemory) -> Self {
        let entries = m
            .ids()
            .into_iter()
            .filter_map(|id| {
                let slot = m.slot(id)?;
                Some(SnapshotEntry {
                    id,
                    embedding: m.embeddings[slot * m.dim..(slot + 1) * m.dim].to_vec(),
                    segment: m.segments[slot].clone(),
                })
            })
            .collect();
        MemorySnapshot {
            version: MemorySnapshot::VERSION,
            dim: m.dim,
            capacity: m.capacity,
            next_id: m.next_id,
            entries,
            checksum: String::new(),
        }
        .with_checksum()
    }
}

impl TryFrom<MemorySnapshot> for CosineMemory {
    type Error = Error;
    fn try_from(s: MemorySnapshot) -> Result<Self> {
        let bad = |msg: String| Err(Error::InvalidSnapshot(msg));
        if s.version != MemorySnapshot::VERSION {
            return bad(format!(
                "unsupported snapshot version {} (this build reads version {} only{})",
                s.version,
                MemorySnapshot::VERSION,
                if s.version == 1 {
                    "; version 1 had no checksum: save the memory again with the build that wrote it, \
                     or rebuild it from its segments"
                } else {
                    ""
                }
            ));
        }
        if let Some(c) = s.capacity {
            if c > CosineMemory::MAX_CAPACITY {
                return bad(format!(
                    "capacity {c} is above the limit of {} segments",
                    CosineMemory::MAX_CAPACITY
                ));
            }
        }
        let computed = s.payload_checksum();
        if s.checksum != computed {
            return bad(if s.checksum.is_empty() {
                format!("no checksum (the payload's is {computed})")
            } else {
                format!(
                    "checksum mismatch: the snapshot says {:?}, its content gives {computed} \
                     (changed or corrupted after it was written)",
                    s.checksum
                )
            });
        }
        let n = s.entries.len();
        let Some(first) = s.next_id.checked_sub(n as u64) else {
            return bad(format!(
                "next_id {} is below the number of entries {n}",
                s.next_id
            ));
        };
        match s.capacity {
            Some(c) if n > c => return bad(format!("{n} entries exceed capacity {c}")),
            // Eviction only happens when full, and a full memory stays full.
            Some(c) if first > 0 && n != c => {
                return bad("a bounded memory that has evicted must be full".into())
            }
            None if first != 0 => return bad("an unbounded memory holds every id from 0".into()),
            _ => {}
        }
        for (i, e) in s.entries.iter().enumerate() {
            let id = first + i as u64;
            if e.id.0 != id {
                return bad(format!("entry {i} has id {}, expected {id}", e.id.0));
            }
            if e.embedding.len() != s.dim {
                return Err(Error::DimensionMismatch {
                    what: "snapshot embedding",
                    expected: s.dim,
                    got: e.embedding.len(),
                });
            }
            check_finite("snapshot embedding", &e.embedding)?;
            let norm = e
                .embedding
                .iter()
                .map(|&x| f64::from(x) * f64::from(x))
                .sum::<f64>()
                .sqrt();
            if (norm - 1.0).abs() > MemorySnapshot::NORM_TOLERANCE {
                return bad(format!(
                    "entry {i} (id {id}): embedding norm {norm} is not 1 (tolerance {:e}); \
                     snapshot embeddings are stored unit-norm",
                    MemorySnapshot::NORM_TOLERANCE
                ));
            }
        }
        let mut m = match s.capacity {
            Some(c) => CosineMemory::with_capacity(s.dim, c)?,
            None => CosineMemory::new(s.dim)?,
        };
        // Slot layout as built by insertion: slot = id (unbounded or not yet full) or id % capacity.
        let mut slots: Vec<Option<(Segment, Vec<f32>)>> = vec![None; n];
        for (i, e) in s.entries.into_iter().enumerate() {
            let id = first + i as u64;
            let slot = match s.capacity {
                Some(c) => (id % c as u64) as usize,
                None => id as usize,
            };
            slots[slot] = Some((e.segment, e.embedding));
        }
        for (slot, entry) in slots.into_iter().enumerate() {
            let Some((segment, unit)) = entry else {
                return bad(format!("slot {slot} is empty"));
            };
            m.insert_normalised(segment, &unit);
        }
        m.ids = (0..n)
            .map(|slot| match s.capacity {
                Some(c) if first > 0 => {
                    // The id in `slot` is the one in first..next_id congruent to slot modulo c.
                    let c = c as u64;
                    first + (slot as u64 + c - first % c) % c
                }
                _ => slot as u64,
            })
            .collect();
        m.next_id = s.next_id;
        Ok(m)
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
