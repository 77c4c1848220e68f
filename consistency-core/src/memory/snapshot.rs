//! Snapshots of a [`CosineMemory`]: the serialisable form, its checksum and the checked load.

use super::*;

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
    /// The settings of the filter that wrote it ([`ConsistencyFilter::snapshot`]), checked by
    /// [`ConsistencyFilter::load_snapshot`]; `None` for a memory saved on its own (and for
    /// snapshots written before the field existed, which still load, unchecked).
    ///
    /// [`ConsistencyFilter::snapshot`]: crate::ConsistencyFilter::snapshot
    /// [`ConsistencyFilter::load_snapshot`]: crate::ConsistencyFilter::load_snapshot
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Option::is_none")
    )]
    pub settings: Option<SnapshotSettings>,
}

/// What a memory's contents depend on besides itself: the rule that admitted them, the encoder
/// that embedded them and the segment length they were cut to. A filter snapshot records them
/// and a filter refuses to load one made with other settings ([`SnapshotSettings::check`]).
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct SnapshotSettings {
    /// [`AdmissionRule::describe`](crate::AdmissionRule::describe) (`None`: not described).
    pub rule: Option<String>,
    /// [`SegmentEncoder::describe`](crate::SegmentEncoder::describe) (`None`: not described).
    pub encoder: Option<String>,
    /// The segment length L.
    pub segment_len: usize,
}

impl SnapshotSettings {
    /// Checks that a snapshot with these settings may load into a filter with `current`: the same
    /// segment length, and the same rule and encoder wherever both sides describe them.
    ///
    /// # Errors
    /// [`Error::SnapshotMismatch`] naming the first setting that differs and both values.
    pub fn check(&self, current: &SnapshotSettings) -> Result<()> {
        if self.segment_len != current.segment_len {
            return Err(Error::SnapshotMismatch {
                what: "segment length",
                snapshot: self.segment_len.to_string(),
                current: current.segment_len.to_string(),
            });
        }
        for (what, saved, now) in [
            ("rule", &self.rule, &current.rule),
            ("encoder", &self.encoder, &current.encoder),
        ] {
            if let (Some(saved), Some(now)) = (saved, now) {
                if saved != now {
                    return Err(Error::SnapshotMismatch {
                        what,
                        snapshot: saved.clone(),
                        current: now.clone(),
                    });
                }
            }
        }
        Ok(())
    }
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
pub(super) struct Fnv1a64(pub(super) u64);

impl Fnv1a64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    pub(super) fn new() -> Self {
        Fnv1a64(Self::OFFSET)
    }

    pub(super) fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(Self::PRIME);
        }
    }

    /// An unsigned integer as 8 little-endian bytes (`usize` widened, so 32- and 64-bit targets
    /// agree).
    pub(super) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    /// A length-prefixed run of f32 bit patterns (little-endian): `-0.0` and `0.0` differ.
    pub(super) fn f32s(&mut self, values: &[f32]) {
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
    /// `admission` (0 unfiltered, 1 kept, 2 corrected, 3 substituted, 4 relabelled); then, only
    /// when [`settings`](MemorySnapshot::settings) are present (so a snapshot without them has
    /// the checksum it had before the field existed): 1, `rule` and `encoder` (each 0 for none,
    /// else 1 and its UTF-8 bytes, length-prefixed) and `segment_len`.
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
        if let Some(st) = &self.settings {
            h.u64(1);
            for text in [&st.rule, &st.encoder] {
                match text {
                    None => h.u64(0),
                    Some(t) => {
                        h.u64(1);
                        h.u64(t.len() as u64);
                        h.bytes(t.as_bytes());
                    }
                }
            }
            h.u64(st.segment_len as u64);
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
            settings: None,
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
