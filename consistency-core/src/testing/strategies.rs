//! The cases the invariants are checked on: arbitrary ones of a [`Shape`], structured ones of
//! [`Scenes`].

use std::fmt;
use std::ops::RangeInclusive;

use proptest::prelude::*;

use crate::encoder::SegmentEncoder;
use crate::error::{Error, Result};
use crate::memory::{CosineMemory, SegmentMemory};
use crate::segment::{Origin, Segment};

/// A stored segment with its embedding.
pub type Entry = (Segment, Vec<f32>);

/// What a rule decides on: a memory's contents (inserted in order) and a candidate with its
/// embedding.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// The stored segments and their embeddings, in insertion order.
    pub entries: Vec<Entry>,
    /// The candidate segment.
    pub candidate: Segment,
    /// The candidate's embedding (the memory's dimension is its length).
    pub embedding: Vec<f32>,
}

impl Case {
    /// A [`CosineMemory`] of the embedding's dimension holding the entries in order.
    ///
    /// # Errors
    /// [`Error::ZeroDim`] for an empty embedding; an entry the memory refuses (another
    /// dimension, a zero or non-finite embedding).
    pub fn memory(&self) -> Result<CosineMemory> {
        memory_of(self.embedding.len(), self.entries.iter())
    }

    /// Whether two stored embeddings are exactly as similar to the candidate's. The memory ranks
    /// such ties by id, that is by insertion order, so [`check_insertion_order`] only applies to
    /// cases without them.
    ///
    /// [`check_insertion_order`]: super::check_insertion_order
    ///
    /// # Errors
    /// As [`Case::memory`], or a candidate embedding the memory refuses.
    pub fn has_similarity_ties(&self) -> Result<bool> {
        let memory = self.memory()?;
        let hits = memory.top_k(&self.embedding, memory.len())?;
        Ok(hits.windows(2).any(|w| w[0].1 == w[1].1))
    }
}

/// A memory of dimension `dim` holding `entries` in order.
pub(crate) fn memory_of<'a>(
    dim: usize,
    entries: impl Iterator<Item = &'a Entry>,
) -> Result<CosineMemory> {
    let mut memory = CosineMemory::new(dim)?;
    for (segment, embedding) in entries {
        memory.insert(segment.clone(), embedding)?;
    }
    Ok(memory)
}

/// A checked `lo..=hi` with `lo ≤ hi`, as a pair.
fn bounds(what: &'static str, range: &RangeInclusive<usize>, min: usize) -> Result<(usize, usize)> {
    let (lo, hi) = (*range.start(), *range.end());
    if lo < min || lo > hi {
        return Err(Error::config(
            what,
            format!("{lo}..={hi}"),
            format!("a range lo..=hi with {min} <= lo <= hi"),
        ));
    }
    Ok((lo, hi))
}

/// Dimensions and lengths of generated segments: states and actions of fixed dimensions, a step
/// count in a range. Values are drawn from [−1, 1].
///
/// ```
/// use consistency_core::testing::Shape;
/// let shape = Shape::new(3, 2, 1..=8)?;   // 3-D states, 2-D actions, 1 to 8 steps
/// assert_eq!((shape.state_dim(), shape.action_dim(), shape.steps()), (3, 2, 1..=8));
/// assert!(Shape::new(3, 0, 1..=8).is_err() && Shape::new(3, 2, 0..=8).is_err());
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Shape {
    state_dim: usize,
    action_dim: usize,
    min_steps: usize,
    max_steps: usize,
}

impl Shape {
    /// Segments of `state_dim`-D states, `action_dim`-D actions and a step count in `steps`.
    ///
    /// # Errors
    /// [`Error::ZeroDim`] for a zero dimension, [`Error::InvalidConfig`] for a step range that
    /// is empty or starts at 0.
    pub fn new(state_dim: usize, action_dim: usize, steps: RangeInclusive<usize>) -> Result<Self> {
        if state_dim == 0 {
            return Err(Error::ZeroDim { what: "state_dim" });
        }
        if action_dim == 0 {
            return Err(Error::ZeroDim { what: "action_dim" });
        }
        let (min_steps, max_steps) = bounds("steps", &steps, 1)?;
        Ok(Shape {
            state_dim,
            action_dim,
            min_steps,
            max_steps,
        })
    }

    /// The state dimension S.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// The action dimension A.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The range of step counts.
    pub fn steps(&self) -> RangeInclusive<usize> {
        self.min_steps..=self.max_steps
    }

    /// Segments of this shape with states, actions and rewards in [−1, 1], episode 0.
    pub fn segment(&self) -> BoxedStrategy<Segment> {
        let (s, a) = (self.state_dim, self.action_dim);
        self.steps()
            .prop_flat_map(move |len| {
                (
                    prop::collection::vec(-1.0f32..=1.0, len * s),
                    prop::collection::vec(-1.0f32..=1.0, len * a),
                    prop::collection::vec(-1.0f32..=1.0, len),
                )
            })
            .prop_filter_map("a valid segment", move |(states, actions, rewards)| {
                Segment::new(states, s, actions, a, rewards, Origin::default()).ok()
            })
            .boxed()
    }

    /// Memories: `segments` (a count range) segments of this shape, each with an embedding of
    /// dimension `embedding_dim` with values in [−1, 1] (never zero).
    ///
    /// # Errors
    /// [`Error::ZeroDim`] for `embedding_dim` 0, [`Error::InvalidConfig`] for an empty range.
    pub fn entries(
        &self,
        segments: RangeInclusive<usize>,
        embedding_dim: usize,
    ) -> Result<BoxedStrategy<Vec<Entry>>> {
        let (lo, hi) = bounds("segments", &segments, 0)?;
        let entry = (self.segment(), embedding(embedding_dim)?);
        Ok(prop::collection::vec(entry, lo..=hi).boxed())
    }

    /// Arbitrary cases: a memory as [`entries`](Shape::entries) and a candidate of this shape
    /// with an embedding of the same dimension. Labels are unrelated to contexts: the cases for
    /// the checks every rule must pass ([`check_decision`](super::check_decision),
    /// [`check_insertion_order`](super::check_insertion_order)).
    ///
    /// # Errors
    /// As [`entries`](Shape::entries).
    pub fn case(
        &self,
        segments: RangeInclusive<usize>,
        embedding_dim: usize,
    ) -> Result<BoxedStrategy<Case>> {
        Ok((
            self.entries(segments, embedding_dim)?,
            self.segment(),
            embedding(embedding_dim)?,
        )
            .prop_map(|(entries, candidate, embedding)| Case {
                entries,
                candidate,
                embedding,
            })
            .boxed())
    }
}

/// Non-zero embeddings of dimension `dim`, values in [−1, 1].
fn embedding(dim: usize) -> Result<BoxedStrategy<Vec<f32>>> {
    if dim == 0 {
        return Err(Error::ZeroDim {
            what: "embedding_dim",
        });
    }
    Ok(prop::collection::vec(-1.0f32..=1.0, dim)
        .prop_filter("a non-zero embedding", |v| {
            v.iter().map(|x| x * x).sum::<f32>() > 1e-3
        })
        .boxed())
}

/// A clean expert: writes the action for `state` into `action` (A values, zeroed beforehand).
/// A non-finite action makes the generated case invalid (it is rejected, and proptest reports
/// too many rejections).
pub type Expert = fn(state: &[f32], action: &mut [f32]);

/// A smooth expert of any dimensions: action j is 0.8 · sin(1.3 · s_(j mod S) + 0.7 · j) −
/// 0.2 · s_((j+1) mod S). Nearby states get nearby actions, so a clean memory is consistent.
pub fn smooth_expert(state: &[f32], action: &mut [f32]) {
    let s = state.len().max(1);
    for (j, a) in action.iter_mut().enumerate() {
        let x = state.get(j % s).copied().unwrap_or(0.0);
        let y = state.get((j + 1) % s).copied().unwrap_or(0.0);
        *a = 0.8 * (1.3 * x + 0.7 * j as f32).sin() - 0.2 * y;
    }
}

/// How a clean candidate's labels are corrupted ([`Scenes::noisy`]).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Corruption {
    /// Up to `steps` steps (at most L, at least one), each moved by an offset of L2 norm in
    /// `magnitude` in a random direction.
    Sparse {
        /// How many steps are corrupted (capped at the candidate's length).
        steps: usize,
        /// Norm of each offset, in action units (finite, 0 ≤ lo ≤ hi).
        magnitude: RangeInclusive<f32>,
    },
    /// Each step with probability `rate` replaced by a label drawn uniformly from
    /// [−`bound`, `bound`]^A (a random label, as a wrong key press).
    Gross {
        /// Probability ∈ [0, 1] that a step is replaced.
        rate: f64,
        /// Half-width of the box the random labels come from (finite, > 0).
        bound: f32,
    },
    /// Gaussian noise of standard deviation `sigma` added to every value of every step.
    Gaussian {
        /// Standard deviation (finite, ≥ 0), in action units.
        sigma: f32,
    },
}

impl Corruption {
    /// Checks the parameters' ranges.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the parameter out of range.
    pub fn validate(&self) -> Result<()> {
        match self {
            Corruption::Sparse { steps, magnitude } => {
                let (lo, hi) = (*magnitude.start(), *magnitude.end());
                if *steps == 0 {
                    return Err(Error::config("steps", steps, "at least 1"));
                }
                if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                    return Err(Error::config(
                        "magnitude",
                        format!("{lo}..={hi}"),
                        "finite, 0 <= lo <= hi",
                    ));
                }
            }
            Corruption::Gross { rate, bound } => {
                if !(0.0..=1.0).contains(rate) {
                    return Err(Error::config("rate", rate, "a value in [0, 1]"));
                }
                if !(bound.is_finite() && *bound > 0.0) {
                    return Err(Error::config("bound", bound, "a finite value > 0"));
                }
            }
            Corruption::Gaussian { sigma } => {
                if !(sigma.is_finite() && *sigma >= 0.0) {
                    return Err(Error::config("sigma", sigma, "a finite value >= 0"));
                }
            }
        }
        Ok(())
    }

    /// Corrupted copies of `clean`, each with per-step flags (L) of the steps the corruption
    /// changed: noisy candidates for a memory of one's own (with an expert and an encoder,
    /// [`Scenes::noisy`] builds the whole case).
    ///
    /// ```
    /// use consistency_core::testing::Corruption;
    /// use consistency_core::{Origin, Segment};
    /// use proptest::strategy::{Strategy, ValueTree};
    /// let clean = Segment::new(vec![0.0; 4], 1, vec![0.5; 4], 1, vec![0.0; 4], Origin::default())?;
    /// let noisy = Corruption::Sparse { steps: 1, magnitude: 2.0..=2.0 }.corrupt(&clean)?;
    /// let mut runner = proptest::test_runner::TestRunner::deterministic();
    /// let (segment, corrupted) = noisy.new_tree(&mut runner).unwrap().current();
    /// let t = corrupted.iter().position(|&c| c).unwrap();          // the one corrupted step
    /// assert_eq!((segment.action(t)[0] - 0.5).abs(), 2.0);
    /// # Ok::<(), consistency_core::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a corruption out of range ([`Corruption::validate`]).
    pub fn corrupt(&self, clean: &Segment) -> Result<BoxedStrategy<(Segment, Vec<bool>)>> {
        self.validate()?;
        Ok(self.corrupted(clean.clone()))
    }

    /// [`corrupt`](Corruption::corrupt) without the check of the parameters.
    fn corrupted(&self, clean: Segment) -> BoxedStrategy<(Segment, Vec<bool>)> {
        self.apply(clean.actions().to_vec(), clean.action_dim())
            .prop_filter_map("finite corrupted labels", move |(labels, corrupted)| {
                Some((clean.with_actions(labels).ok()?, corrupted))
            })
            .boxed()
    }

    /// The corrupted labels of `clean` (L × `action_dim`) and which steps changed, drawn by
    /// proptest.
    fn apply(&self, clean: Vec<f32>, action_dim: usize) -> BoxedStrategy<(Vec<f32>, Vec<bool>)> {
        let len = clean.len() / action_dim.max(1);
        match self.clone() {
            Corruption::Sparse { steps, magnitude } => (
                prop::sample::subsequence((0..len).collect::<Vec<_>>(), steps.min(len)),
                prop::collection::vec((magnitude, gaussians(action_dim)), steps.min(len)),
            )
                .prop_map(move |(picked, offsets)| {
                    let mut labels = clean.clone();
                    let mut corrupted = vec![false; len];
                    for (&t, (norm, dir)) in picked.iter().zip(&offsets) {
                        let n = dir.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
                        let row = &mut labels[t * action_dim..(t + 1) * action_dim];
                        row.iter_mut()
                            .zip(dir)
                            .for_each(|(a, d)| *a += norm * d / n);
                        corrupted[t] = *norm > 0.0;
                    }
                    (labels, corrupted)
                })
                .boxed(),
            Corruption::Gross { rate, bound } => prop::collection::vec(
                (
                    0.0f64..1.0,
                    prop::collection::vec(-bound..=bound, action_dim),
                ),
                len,
            )
            .prop_map(move |draws| {
                let mut labels = clean.clone();
                let mut corrupted = vec![false; len];
                for (t, (u, label)) in draws.into_iter().enumerate() {
                    if u < rate {
                        let row = &mut labels[t * action_dim..(t + 1) * action_dim];
                        corrupted[t] = row != label.as_slice();
                        row.copy_from_slice(&label);
                    }
                }
                (labels, corrupted)
            })
            .boxed(),
            Corruption::Gaussian { sigma } => gaussians(clean.len())
                .prop_map(move |noise| {
                    let labels: Vec<f32> = clean
                        .iter()
                        .zip(&noise)
                        .map(|(a, z)| a + sigma * z)
                        .collect();
                    let corrupted = labels
                        .chunks(action_dim.max(1))
                        .zip(clean.chunks(action_dim.max(1)))
                        .map(|(n, c)| n != c)
                        .collect();
                    (labels, corrupted)
                })
                .boxed(),
        }
    }
}

/// `n` standard normal values (Box–Muller from proptest's uniform draws).
fn gaussians(n: usize) -> BoxedStrategy<Vec<f32>> {
    prop::collection::vec((f64::EPSILON..1.0, 0.0f64..1.0), n)
        .prop_map(|pairs| {
            pairs
                .into_iter()
                .map(|(u1, u2)| {
                    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
                })
                .collect()
        })
        .boxed()
}

/// A corrupted candidate with its clean original ([`Scenes::noisy`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Noisy {
    /// The clean memory and the corrupted candidate (embedded after the corruption).
    pub case: Case,
    /// The candidate before the corruption.
    pub clean: Segment,
    /// Per step (L): whether the corruption changed its label.
    pub corrupted: Vec<bool>,
}

/// Structured cases from an [`Expert`] and an encoder: a *track* is a candidate's states (a
/// straight run of distinct states, steps 0.05–0.3 apart, from a start in [−1, 1]^S), and the
/// memory holds segments labelled by the expert, each from its own episode, embedded by the
/// encoder. The candidate comes from yet another episode.
///
/// ```
/// use consistency_core::testing::{smooth_expert, Scenes, Shape};
/// use consistency_core::ContextEncoder;
/// let scenes = Scenes::new(Shape::new(2, 2, 2..=8)?, smooth_expert, ContextEncoder::new(2, 1.4)?);
/// let clean = scenes.clean(8..=12, 0..=5)?;        // 8-12 clean copies of the track, 0-5 elsewhere
/// let lonely = scenes.unsupported(0..=0, 1..=5, 10.0)?; // no copy, the rest 10 away
/// # let _ = (clean, lonely);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Clone)]
pub struct Scenes<E> {
    shape: Shape,
    expert: Expert,
    encoder: E,
}

impl<E: fmt::Debug> fmt::Debug for Scenes<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Scenes")
            .field("shape", &self.shape)
            .field("encoder", &self.encoder)
            .finish_non_exhaustive()
    }
}

/// Episode ids: copies of the track from 0, segments elsewhere from this, the candidate this.
const OTHER_EPISODES: u64 = 1 << 20;
const CANDIDATE_EPISODE: u64 = 1 << 40;

impl<E: SegmentEncoder + Clone + fmt::Debug + 'static> Scenes<E> {
    /// Scenes of segments of `shape`, labelled by `expert`, embedded by `encoder`.
    pub fn new(shape: Shape, expert: Expert, encoder: E) -> Self {
        Scenes {
            shape,
            expert,
            encoder,
        }
    }

    /// A clean memory and a clean candidate: `copies` segments on the candidate's track and
    /// `others` on other tracks, all with the expert's labels; the candidate is the track with
    /// the expert's labels. The case of [`check_clean_kept`](super::check_clean_kept).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for an empty range.
    pub fn clean(
        &self,
        copies: RangeInclusive<usize>,
        others: RangeInclusive<usize>,
    ) -> Result<BoxedStrategy<Case>> {
        self.scene(copies, others, 0.0, false)
    }

    /// A candidate without support: `copies` clean segments on its track (choose fewer than the
    /// rule's support threshold; 0 for a rule that counts every nearby step, as the consensus
    /// rule does, whose L steps each support every step of the candidate within its radius) and
    /// `others` clean segments whose states are moved by `offset` in every dimension (beyond the
    /// rule's reach); the candidate's labels are arbitrary values in [−1, 1]. The case of
    /// [`check_unsupported_kept`](super::check_unsupported_kept).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for an empty range or a non-finite offset.
    pub fn unsupported(
        &self,
        copies: RangeInclusive<usize>,
        others: RangeInclusive<usize>,
        offset: f32,
    ) -> Result<BoxedStrategy<Case>> {
        if !offset.is_finite() {
            return Err(Error::config("offset", offset, "a finite value"));
        }
        self.scene(copies, others, offset, true)
    }

    /// A clean memory as [`clean`](Scenes::clean) and its clean candidate corrupted by
    /// `corruption` (then embedded). The case of
    /// [`check_clean_steps_kept`](super::check_clean_steps_kept).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for an empty range or a corruption out of range
    /// ([`Corruption::validate`]).
    pub fn noisy(
        &self,
        copies: RangeInclusive<usize>,
        others: RangeInclusive<usize>,
        corruption: Corruption,
    ) -> Result<BoxedStrategy<Noisy>> {
        corruption.validate()?;
        let encoder = self.encoder.clone();
        Ok(self
            .scene(copies, others, 0.0, false)?
            .prop_flat_map(move |case| {
                let noisy = corruption.corrupted(case.candidate.clone());
                (Just(case), noisy)
            })
            .prop_filter_map(
                "the encoder embeds the corrupted candidate",
                move |(case, (candidate, corrupted))| {
                    let clean = case.candidate.clone();
                    let embedding = encoder.encode(&candidate).ok()?;
                    Some(Noisy {
                        case: Case {
                            candidate,
                            embedding,
                            ..case
                        },
                        clean,
                        corrupted,
                    })
                },
            )
            .boxed())
    }

    /// The scenes' common builder; `arbitrary`: the candidate's labels are arbitrary.
    fn scene(
        &self,
        copies: RangeInclusive<usize>,
        others: RangeInclusive<usize>,
        offset: f32,
        arbitrary: bool,
    ) -> Result<BoxedStrategy<Case>> {
        let copies = bounds("copies", &copies, 0)?;
        let others = bounds("others", &others, 0)?;
        let this = self.clone();
        let track = track(self.shape.clone());
        let labels =
            prop::collection::vec(-1.0f32..=1.0, self.shape.max_steps * self.shape.action_dim);
        Ok((
            track.clone(),
            copies.0..=copies.1,
            prop::collection::vec(track, others.0..=others.1),
            labels,
        )
            .prop_filter_map(
                "the expert's labels are finite and the encoder embeds every segment",
                move |(states, copies, others, labels)| {
                    this.build(
                        &states,
                        copies,
                        &others,
                        offset,
                        arbitrary.then_some(labels),
                    )
                    .ok()
                },
            )
            .boxed())
    }

    /// The case of a track, its copies, the other tracks (moved by `offset`) and, when given,
    /// the candidate's labels (cut to its length).
    fn build(
        &self,
        states: &[f32],
        copies: usize,
        others: &[Vec<f32>],
        offset: f32,
        labels: Option<Vec<f32>>,
    ) -> Result<Case> {
        let mut entries = Vec::with_capacity(copies + others.len());
        for i in 0..copies {
            entries.push(self.embedded(self.labelled(states.to_vec(), i as u64)?)?);
        }
        for (i, other) in others.iter().enumerate() {
            let moved = other.iter().map(|v| v + offset).collect();
            entries.push(self.embedded(self.labelled(moved, OTHER_EPISODES + i as u64)?)?);
        }
        let mut candidate = self.labelled(states.to_vec(), CANDIDATE_EPISODE)?;
        if let Some(mut labels) = labels {
            labels.truncate(candidate.actions().len());
            candidate = candidate.with_actions(labels)?;
        }
        let (candidate, embedding) = self.embedded(candidate)?;
        Ok(Case {
            entries,
            candidate,
            embedding,
        })
    }

    /// A segment on `states` with the expert's labels and zero rewards, from `episode`.
    fn labelled(&self, states: Vec<f32>, episode: u64) -> Result<Segment> {
        let (s, a) = (self.shape.state_dim, self.shape.action_dim);
        let mut actions = vec![0.0; states.len() / s * a];
        for (x, y) in states.chunks_exact(s).zip(actions.chunks_exact_mut(a)) {
            (self.expert)(x, y);
        }
        let len = states.len() / s;
        let origin = Origin {
            episode,
            ..Origin::default()
        };
        Segment::new(states, s, actions, a, vec![0.0; len], origin)
    }

    fn embedded(&self, segment: Segment) -> Result<Entry> {
        let embedding = self.encoder.encode(&segment)?;
        Ok((segment, embedding))
    }
}

/// Tracks of `shape`: L states s_t = s_0 + t · gap · u, s_0 ∈ [−1, 1]^S, u a random unit
/// direction, gap ∈ [0.05, 0.3].
fn track(shape: Shape) -> BoxedStrategy<Vec<f32>> {
    let s = shape.state_dim;
    (
        shape.steps(),
        prop::collection::vec(-1.0f32..=1.0, s),
        gaussians(s),
        0.05f32..=0.3,
    )
        .prop_map(move |(len, start, dir, gap)| {
            let n = dir.iter().map(|v| v * v).sum::<f32>().sqrt();
            let unit: Vec<f32> = if n > 1e-6 {
                dir.iter().map(|v| v / n).collect()
            } else {
                (0..s).map(|j| if j == 0 { 1.0 } else { 0.0 }).collect()
            };
            (0..len)
                .flat_map(|t| {
                    let step = t as f32 * gap;
                    start
                        .iter()
                        .zip(&unit)
                        .map(move |(x, u)| x + step * u)
                        .collect::<Vec<_>>()
                })
                .collect()
        })
        .boxed()
}
