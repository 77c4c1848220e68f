//! The invariants of an admission rule, as functions returning a structured violation.

use std::collections::HashMap;
use std::fmt;

use super::strategies::{Case, Noisy};
use crate::decision::{Decision, DecisionKind, Evidence};
use crate::error::Error;
use crate::memory::{CosineMemory, SegmentId, SegmentMemory};
use crate::requery::{resolve, NoOracle, Outcome, RequeryPolicy, Resolved};
use crate::rule::AdmissionRule;
use crate::segment::Segment;

/// Which invariant an [`InvariantViolation`] breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Invariant {
    /// The rule decides a well-formed case without an error (and the case is well formed).
    Decides,
    /// A clean candidate in a clean memory is kept unchanged; the clean steps of a corrupted
    /// one are not altered.
    CleanKept,
    /// The decision does not depend on the order the memory was filled.
    InsertionOrder,
    /// Nothing is decided below the rule's support; a decision that needs support carries it.
    Support,
    /// The evidence is consistent with the decision: shapes, indices, retrieved ids and
    /// similarities, and what applying the decision does.
    EvidenceConsistent,
    /// Every value of the decision and its evidence is finite.
    FiniteOutput,
}

impl Invariant {
    /// A short name: `decides`, `clean kept`, `insertion order`, `support`, `evidence
    /// consistent`, `finite output`.
    pub fn name(self) -> &'static str {
        match self {
            Invariant::Decides => "decides",
            Invariant::CleanKept => "clean kept",
            Invariant::InsertionOrder => "insertion order",
            Invariant::Support => "support",
            Invariant::EvidenceConsistent => "evidence consistent",
            Invariant::FiniteOutput => "finite output",
        }
    }
}

impl fmt::Display for Invariant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A broken invariant, with the evidence: which invariant, at which step, what was seen, and the
/// decision(s) that break it.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct InvariantViolation {
    /// The invariant broken.
    pub invariant: Invariant,
    /// The candidate's step it is broken at, when it is one step's.
    pub step: Option<usize>,
    /// What was seen: the field, and what was expected and found.
    pub detail: String,
    /// The decision that breaks it (for [`Invariant::InsertionOrder`], with the memory filled in
    /// the case's order).
    pub decision: Option<Box<Decision>>,
    /// [`Invariant::InsertionOrder`]: the decision with the memory filled in the shuffled order.
    pub other: Option<Box<Decision>>,
    /// [`Invariant::Decides`]: the error returned.
    pub error: Option<Box<Error>>,
}

impl InvariantViolation {
    fn new(invariant: Invariant, detail: impl Into<String>) -> Self {
        InvariantViolation {
            invariant,
            step: None,
            detail: detail.into(),
            decision: None,
            other: None,
            error: None,
        }
    }

    fn at(mut self, step: usize) -> Self {
        self.step = Some(step);
        self
    }

    fn of(mut self, decision: &Decision) -> Self {
        self.decision = Some(Box::new(decision.clone()));
        self
    }

    fn error(detail: impl Into<String>, error: Error) -> Self {
        InvariantViolation {
            error: Some(Box::new(error)),
            ..InvariantViolation::new(Invariant::Decides, detail)
        }
    }
}

impl fmt::Display for InvariantViolation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invariant `{}` violated", self.invariant)?;
        if let Some(t) = self.step {
            write!(f, " at step {t}")?;
        }
        write!(f, ": {}", self.detail)?;
        if let Some(e) = &self.error {
            write!(f, ": {e}")?;
        }
        if let Some(d) = &self.decision {
            write!(f, "; decision: {d:?}")?;
        }
        if let Some(d) = &self.other {
            write!(f, "; other decision: {d:?}")?;
        }
        Ok(())
    }
}

impl std::error::Error for InvariantViolation {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.error
            .as_ref()
            .map(|e| &**e as &(dyn std::error::Error + 'static))
    }
}

/// How a rule's decisions are supported, for [`check_support`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Support {
    /// The rule claims no support threshold: nothing is checked.
    None,
    /// Per-step support, reported in [`Evidence::step_support`] (as the consensus rule): a
    /// decision other than Keep reports the support of every step, every step it changes (a
    /// corrected step, a requery's outlier or a proposal that differs from the label) has at
    /// least `min_support`, and a Discard has at least one such step.
    Steps {
        /// Supporting memory steps a step needs to be judged (the consensus rule's
        /// `min_support`).
        min_support: u32,
    },
    /// Per-segment support by similarity (as the paper's rule): a decision other than Keep
    /// reports ŝ ([`Evidence::max_similarity`]) of at least `tau_sim`.
    Similarity {
        /// The similarity a neighbour needs to count (the rule's τ_sim).
        tau_sim: f32,
    },
}

type Checked<T> = std::result::Result<T, InvariantViolation>;

fn memory_of(case: &Case) -> Checked<CosineMemory> {
    case.memory()
        .map_err(|e| InvariantViolation::error("the case's memory cannot be built", e))
}

fn decide<R: AdmissionRule + ?Sized>(
    rule: &R,
    candidate: &Segment,
    embedding: &[f32],
    memory: &dyn SegmentMemory,
) -> Checked<Decision> {
    rule.decide(candidate, embedding, memory)
        .map_err(|e| InvariantViolation::error("the rule refused a well-formed case", e))
}

/// `decision` applied to `candidate` with the proposal substituted for a requery.
fn apply(decision: &Decision, candidate: &Segment) -> Checked<Resolved> {
    resolve(
        decision,
        candidate,
        RequeryPolicy::Substitute,
        &mut NoOracle,
    )
    .map_err(|e| InvariantViolation {
        error: Some(Box::new(e)),
        ..InvariantViolation::new(
            Invariant::EvidenceConsistent,
            "the decision cannot be applied to its candidate",
        )
        .of(decision)
    })
}

/// Decides `case` with `rule` and checks everything a decision must satisfy whatever the case:
/// [`check_finite`], [`check_evidence`] and [`check_support`]. Returns the decision, for
/// checks of one's own.
///
/// # Errors
/// The first violation: [`Invariant::Decides`] when the memory cannot be built or the rule
/// returns an error, then [`Invariant::FiniteOutput`], [`Invariant::EvidenceConsistent`],
/// [`Invariant::Support`].
pub fn check_decision<R: AdmissionRule + ?Sized>(
    rule: &R,
    case: &Case,
    support: Support,
) -> Checked<Decision> {
    let memory = memory_of(case)?;
    let decision = decide(rule, &case.candidate, &case.embedding, &memory)?;
    check_finite(&decision)?;
    check_evidence(&decision, &case.candidate, &case.embedding, &memory)?;
    check_support(&decision, &case.candidate, support)?;
    Ok(decision)
}

/// Every value of `decision` is finite: ŝ, the neighbours' similarities and gaps, the conflict
/// fraction, every per-step value of the evidence, the corrections and the proposal.
///
/// # Errors
/// [`Invariant::FiniteOutput`] naming the first non-finite value's field and index.
pub fn check_finite(decision: &Decision) -> Checked<()> {
    let e = decision.evidence();
    let mut fields: Vec<(&'static str, Vec<f32>)> = vec![
        ("max_similarity", e.max_similarity.into_iter().collect()),
        ("conflict_fraction", vec![e.conflict_fraction]),
        (
            "neighbours[].similarity",
            e.neighbours.iter().map(|n| n.similarity).collect(),
        ),
        (
            "neighbours[].action_gap",
            e.neighbours.iter().map(|n| n.action_gap).collect(),
        ),
        (
            "neighbours[].reward_gap",
            e.neighbours.iter().map(|n| n.reward_gap).collect(),
        ),
        ("step_gaps", e.step_gaps.clone()),
        ("step_thresholds", e.step_thresholds.clone()),
        ("consensus", e.consensus.clone()),
        ("step_expected", e.step_expected.clone()),
        ("step_weights", e.step_weights.clone()),
    ];
    match decision {
        Decision::Correct { replacement, .. } => fields.push(("replacement", replacement.clone())),
        Decision::Requery { proposal, .. } => fields.push(("proposal", proposal.clone())),
        Decision::Keep { .. } | Decision::Discard { .. } => {}
    }
    for (field, values) in &fields {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(InvariantViolation::new(
                Invariant::FiniteOutput,
                format!("{field}[{i}] is {}", values[i]),
            )
            .of(decision));
        }
    }
    Ok(())
}

/// Steps of an outcome: strictly ascending, each below `len`.
fn check_steps(what: &str, steps: &[usize], len: usize) -> std::result::Result<(), String> {
    if let Some(&t) = steps.iter().find(|&&t| t >= len) {
        return Err(format!("{what} holds step {t} of a {len}-step candidate"));
    }
    if steps.windows(2).any(|w| w[0] >= w[1]) {
        return Err(format!("{what} {steps:?} are not strictly ascending"));
    }
    Ok(())
}

/// The evidence's shapes and retrieval facts against `candidate`, `embedding` and `memory`.
fn check_evidence_fields(
    e: &Evidence,
    candidate: &Segment,
    embedding: &[f32],
    memory: &dyn SegmentMemory,
) -> std::result::Result<(), String> {
    let (l, a) = (candidate.len(), candidate.action_dim());
    let per_step = [
        ("step_gaps", e.step_gaps.len()),
        ("step_support", e.step_support.len()),
        ("step_thresholds", e.step_thresholds.len()),
        ("step_expected", e.step_expected.len()),
        ("step_weights", e.step_weights.len()),
    ];
    for (field, n) in per_step {
        if n != 0 && n != l {
            return Err(format!("{field} has {n} values for {l} steps"));
        }
    }
    if !e.consensus.is_empty() && e.consensus.len() != l * a {
        return Err(format!(
            "consensus has {} values, expected {l} × {a}",
            e.consensus.len()
        ));
    }
    if !(0.0..=1.0).contains(&e.conflict_fraction) {
        return Err(format!(
            "conflict_fraction {} is outside [0, 1]",
            e.conflict_fraction
        ));
    }
    if let Some(s) = e.max_similarity {
        let top = memory
            .top_k(embedding, 1)
            .map_err(|err| format!("the memory refuses the embedding: {err}"))?;
        let Some(&(_, best)) = top.first() else {
            return Err(format!("max_similarity is {s} but the memory is empty"));
        };
        if (s - best).abs() > 1e-5 {
            return Err(format!(
                "max_similarity is {s}; the memory's highest similarity is {best}"
            ));
        }
    }
    for (i, n) in e.neighbours.iter().enumerate() {
        if memory.get(n.id).is_none() {
            return Err(format!("neighbours[{i}] is {:?}, not in memory", n.id));
        }
        let top = e.max_similarity.unwrap_or(f32::NAN);
        if !(n.similarity >= -1.0 - 1e-5 && n.similarity <= top + 1e-5) {
            return Err(format!(
                "neighbours[{i}].similarity {} is outside [-1, max_similarity {top}]",
                n.similarity
            ));
        }
        if n.action_gap < 0.0 || n.reward_gap < 0.0 {
            return Err(format!("neighbours[{i}] has a negative gap"));
        }
    }
    if let Some(id) = e.reference {
        if memory.get(id).is_none() {
            return Err(format!("reference {id:?} is not in memory"));
        }
    }
    Ok(())
}

/// The evidence is consistent with the decision and with the case it was made on (lifted from
/// the crate's property tests of the paper and consensus rules):
///
/// - per-step evidence has one value per step (or none), the consensus L × A values (or none),
///   the conflict fraction is in [0, 1]; ŝ, when reported, is the memory's highest similarity
///   to `embedding`; every neighbour and the reference are stored segments, with similarities
///   at most ŝ and non-negative gaps;
/// - **Keep**: applying it changes nothing;
/// - **Correct**: the steps are ascending, in range and not empty, the replacement has
///   |steps| × A values, and applying it changes exactly those steps, to the replacement;
/// - **Requery**: the outliers are ascending, in range and not empty, the proposal has L × A
///   values and substituting it gives the proposal;
/// - **Discard**: applying it admits nothing.
///
/// # Errors
/// [`Invariant::EvidenceConsistent`] with the first inconsistency (and its step, when it is
/// one step's).
pub fn check_evidence(
    decision: &Decision,
    candidate: &Segment,
    embedding: &[f32],
    memory: &dyn SegmentMemory,
) -> Checked<()> {
    let fail = |detail: String| InvariantViolation::new(Invariant::EvidenceConsistent, detail);
    check_evidence_fields(decision.evidence(), candidate, embedding, memory)
        .map_err(|d| fail(d).of(decision))?;
    let (l, a) = (candidate.len(), candidate.action_dim());
    let shape = match decision {
        Decision::Correct {
            steps, replacement, ..
        } if steps.is_empty() => Err("a Correct with no step".to_string()),
        Decision::Correct {
            steps, replacement, ..
        } => check_steps("steps", steps, l).and_then(|()| {
            if replacement.len() == steps.len() * a {
                Ok(())
            } else {
                Err(format!(
                    "replacement has {} values for {} steps × {a}",
                    replacement.len(),
                    steps.len()
                ))
            }
        }),
        Decision::Requery { outliers, .. } if outliers.is_empty() => {
            Err("a Requery with no outlier".to_string())
        }
        Decision::Requery {
            outliers, proposal, ..
        } => check_steps("outliers", outliers, l).and_then(|()| {
            if proposal.len() == l * a {
                Ok(())
            } else {
                Err(format!(
                    "proposal has {} values, expected {l} × {a}",
                    proposal.len()
                ))
            }
        }),
        Decision::Keep { .. } | Decision::Discard { .. } => Ok(()),
    };
    shape.map_err(|d| fail(d).of(decision))?;
    let r = apply(decision, candidate)?;
    let admitted = r.segment.as_ref();
    match decision {
        Decision::Keep { .. } => {
            if r.outcome != Outcome::Kept || admitted != Some(candidate) {
                return Err(fail(format!("a Keep admits {admitted:?}")).of(decision));
            }
        }
        Decision::Discard { .. } => {
            if admitted.is_some() {
                return Err(fail("a Discard admits a segment".into()).of(decision));
            }
        }
        Decision::Correct {
            steps, replacement, ..
        } => {
            let Some(fixed) = admitted else {
                return Err(fail("a Correct admits nothing".into()).of(decision));
            };
            for t in 0..l {
                let flagged = steps.iter().position(|&s| s == t);
                match flagged {
                    None if r.changed[t] => {
                        return Err(fail("changed but not among the steps".into())
                            .at(t)
                            .of(decision))
                    }
                    Some(_) if !r.changed[t] => {
                        return Err(fail("among the corrected steps but unchanged".into())
                            .at(t)
                            .of(decision))
                    }
                    Some(k) if fixed.action(t) != &replacement[k * a..(k + 1) * a] => {
                        return Err(fail(format!(
                            "admitted {:?}, the replacement is {:?}",
                            fixed.action(t),
                            &replacement[k * a..(k + 1) * a]
                        ))
                        .at(t)
                        .of(decision))
                    }
                    _ => {}
                }
            }
        }
        Decision::Requery { proposal, .. } => {
            if admitted.map(Segment::actions) != Some(proposal.as_slice()) {
                return Err(
                    fail("substituting the proposal admits other actions".into()).of(decision),
                );
            }
        }
    }
    Ok(())
}

/// A decision that needs support carries it ([`Support`]); a Keep needs none.
///
/// # Errors
/// [`Invariant::Support`] with the first step (or the decision) short of support.
pub fn check_support(decision: &Decision, candidate: &Segment, support: Support) -> Checked<()> {
    let fail = |detail: String| InvariantViolation::new(Invariant::Support, detail).of(decision);
    if decision.kind() == DecisionKind::Keep {
        return Ok(());
    }
    let e = decision.evidence();
    match support {
        Support::None => Ok(()),
        Support::Similarity { tau_sim } => match e.max_similarity {
            Some(s) if s >= tau_sim => Ok(()),
            s => Err(fail(format!(
                "a {} with max_similarity {s:?}, below tau_sim {tau_sim}",
                decision.kind().name()
            ))),
        },
        Support::Steps { min_support } => {
            let l = candidate.len();
            if e.step_support.len() != l {
                return Err(fail(format!(
                    "a {} reports step_support for {} of {l} steps",
                    decision.kind().name(),
                    e.step_support.len()
                )));
            }
            let a = candidate.action_dim();
            let changed: Vec<usize> = match decision {
                Decision::Correct { steps, .. } => steps.clone(),
                Decision::Requery {
                    outliers, proposal, ..
                } => {
                    let differs = (0..l)
                        .filter(|&t| proposal.get(t * a..(t + 1) * a) != Some(candidate.action(t)));
                    let mut all: Vec<usize> = outliers.iter().copied().chain(differs).collect();
                    all.sort_unstable();
                    all.dedup();
                    all
                }
                Decision::Discard { .. } => {
                    return if e.step_support.iter().any(|&n| n >= min_support) {
                        Ok(())
                    } else {
                        Err(fail(format!(
                            "a discard with no step supported by {min_support}: {:?}",
                            e.step_support
                        )))
                    };
                }
                Decision::Keep { .. } => Vec::new(),
            };
            for t in changed {
                let n = e.step_support.get(t).copied().unwrap_or(0);
                if n < min_support {
                    return Err(fail(format!(
                        "changed with support {n}, below min_support {min_support}"
                    ))
                    .at(t));
                }
            }
            Ok(())
        }
    }
}

/// Decides `case` and requires a Keep that changes nothing, else a violation of `invariant`.
fn kept_unchanged<R: AdmissionRule + ?Sized>(
    rule: &R,
    case: &Case,
    invariant: Invariant,
    what: &str,
) -> Checked<Decision> {
    let memory = memory_of(case)?;
    let decision = decide(rule, &case.candidate, &case.embedding, &memory)?;
    if decision.kind() != DecisionKind::Keep {
        return Err(InvariantViolation::new(
            invariant,
            format!("{what} got a {}", decision.kind().name()),
        )
        .of(&decision));
    }
    let r = apply(&decision, &case.candidate)?;
    if let Some(t) = r.changed.iter().position(|&c| c) {
        return Err(
            InvariantViolation::new(invariant, format!("{what} was kept with a change"))
                .at(t)
                .of(&decision),
        );
    }
    Ok(decision)
}

/// A clean candidate in a clean memory ([`Scenes::clean`](super::Scenes::clean)) is kept
/// unchanged, for rules that claim it. Returns the decision.
///
/// # Errors
/// [`Invariant::CleanKept`] for any other outcome or a change; [`Invariant::Decides`] when the
/// rule errs.
pub fn check_clean_kept<R: AdmissionRule + ?Sized>(rule: &R, case: &Case) -> Checked<Decision> {
    kept_unchanged(rule, case, Invariant::CleanKept, "a clean candidate")
}

/// A candidate without support ([`Scenes::unsupported`](super::Scenes::unsupported), an empty
/// memory, or a memory of nothing similar enough) is kept unchanged: nothing is decided below
/// the rule's support. Returns the decision.
///
/// # Errors
/// [`Invariant::Support`] for any other outcome or a change; [`Invariant::Decides`] when the
/// rule errs.
pub fn check_unsupported_kept<R: AdmissionRule + ?Sized>(
    rule: &R,
    case: &Case,
) -> Checked<Decision> {
    kept_unchanged(rule, case, Invariant::Support, "an unsupported candidate")
}

/// The clean steps of a corrupted candidate ([`Scenes::noisy`](super::Scenes::noisy)) are
/// kept: the candidate is not discarded while a step is clean, and applying the decision (the
/// proposal substituted for a requery) leaves every clean step's label as it was. Returns the
/// decision, for checks of what happened to the corrupted steps.
///
/// # Errors
/// [`Invariant::CleanKept`] with the first clean step altered; [`Invariant::Decides`] when the
/// rule errs or `noisy.corrupted` does not have one flag per step.
pub fn check_clean_steps_kept<R: AdmissionRule + ?Sized>(
    rule: &R,
    noisy: &Noisy,
) -> Checked<Decision> {
    let case = &noisy.case;
    let l = case.candidate.len();
    if noisy.corrupted.len() != l {
        return Err(InvariantViolation::new(
            Invariant::Decides,
            format!(
                "corrupted has {} flags for {l} steps",
                noisy.corrupted.len()
            ),
        ));
    }
    let memory = memory_of(case)?;
    let decision = decide(rule, &case.candidate, &case.embedding, &memory)?;
    let clean = noisy.corrupted.iter().filter(|&&c| !c).count();
    if clean == 0 {
        return Ok(decision);
    }
    let r = apply(&decision, &case.candidate)?;
    if r.segment.is_none() {
        return Err(InvariantViolation::new(
            Invariant::CleanKept,
            format!("dropped a candidate with {clean} clean steps of {l}"),
        )
        .of(&decision));
    }
    let altered = (0..l).find(|&t| !noisy.corrupted[t] && r.changed[t]);
    if let Some(t) = altered {
        return Err(
            InvariantViolation::new(Invariant::CleanKept, "a clean step was altered")
                .at(t)
                .of(&decision),
        );
    }
    Ok(decision)
}

/// `decision` with every memory id replaced by the index of its entry in the case.
fn with_entry_ids(decision: &Decision, entry_of: &HashMap<SegmentId, usize>) -> Decision {
    let key = |id: SegmentId| SegmentId(entry_of.get(&id).map_or(u64::MAX, |&i| i as u64));
    let mut d = decision.clone();
    let e = match &mut d {
        Decision::Keep { evidence, .. }
        | Decision::Discard { evidence, .. }
        | Decision::Correct { evidence, .. }
        | Decision::Requery { evidence, .. } => evidence,
    };
    e.neighbours.iter_mut().for_each(|n| n.id = key(n.id));
    e.reference = e.reference.map(key);
    d
}

/// The first field in which two decisions differ, with both values.
fn first_difference(a: &Decision, b: &Decision) -> Option<String> {
    macro_rules! differs {
        ($name:expr, $x:expr, $y:expr) => {
            if $x != $y {
                return Some(format!("{}: {:?} vs {:?}", $name, $x, $y));
            }
        };
    }
    differs!("outcome", a.kind(), b.kind());
    let (ea, eb) = (a.evidence(), b.evidence());
    differs!("max_similarity", ea.max_similarity, eb.max_similarity);
    differs!("neighbours", &ea.neighbours, &eb.neighbours);
    differs!(
        "conflict_fraction",
        ea.conflict_fraction,
        eb.conflict_fraction
    );
    differs!("reference", ea.reference, eb.reference);
    differs!("step_gaps", &ea.step_gaps, &eb.step_gaps);
    differs!("step_support", &ea.step_support, &eb.step_support);
    differs!("step_thresholds", &ea.step_thresholds, &eb.step_thresholds);
    differs!("consensus", &ea.consensus, &eb.consensus);
    differs!("step_expected", &ea.step_expected, &eb.step_expected);
    differs!("step_weights", &ea.step_weights, &eb.step_weights);
    differs!("decision", a, b);
    None
}

/// A memory holding `entries` in the order of `order`, and the entry index of each id.
fn memory_in_order(
    case: &Case,
    order: &[usize],
) -> Checked<(CosineMemory, HashMap<SegmentId, usize>)> {
    let mut memory = CosineMemory::new(case.embedding.len())
        .map_err(|e| InvariantViolation::error("the case's memory cannot be built", e))?;
    let mut entry_of = HashMap::with_capacity(order.len());
    for &i in order {
        let (segment, embedding) = &case.entries[i];
        let id = memory
            .insert(segment.clone(), embedding)
            .map_err(|e| InvariantViolation::error("the case's memory cannot be built", e))?;
        entry_of.insert(id, i);
    }
    Ok((memory, entry_of))
}

/// The decision does not depend on the order the memory was filled: `case` decided with its
/// entries inserted in order and in an order shuffled by `seed` gives the same outcome, the
/// same changes and the same evidence, bit for bit, once memory ids are mapped back to entries.
/// Applies to cases without similarity ties ([`Case::has_similarity_ties`]): the memory ranks
/// those by id, so a rule may legitimately see them in another order.
///
/// # Errors
/// [`Invariant::InsertionOrder`] naming the first field that differs, with both decisions;
/// [`Invariant::Decides`] when the rule errs.
pub fn check_insertion_order<R: AdmissionRule + ?Sized>(
    rule: &R,
    case: &Case,
    seed: u64,
) -> Checked<()> {
    let n = case.entries.len();
    let forward: Vec<usize> = (0..n).collect();
    let mut shuffled = forward.clone();
    // A seeded Fisher–Yates shuffle (splitmix64).
    let mut z = seed;
    for i in (1..n).rev() {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut x = z;
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        x ^= x >> 31;
        shuffled.swap(i, (x % (i as u64 + 1)) as usize);
    }
    let (ma, ids_a) = memory_in_order(case, &forward)?;
    let (mb, ids_b) = memory_in_order(case, &shuffled)?;
    let a = decide(rule, &case.candidate, &case.embedding, &ma)?;
    let b = decide(rule, &case.candidate, &case.embedding, &mb)?;
    let (na, nb) = (with_entry_ids(&a, &ids_a), with_entry_ids(&b, &ids_b));
    match first_difference(&na, &nb) {
        None => Ok(()),
        Some(detail) => Err(InvariantViolation {
            other: Some(Box::new(b)),
            ..InvariantViolation::new(
                Invariant::InsertionOrder,
                format!("shuffled by seed {seed}, {detail}"),
            )
            .of(&a)
        }),
    }
}
