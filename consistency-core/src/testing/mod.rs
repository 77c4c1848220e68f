//! Property-test an [`AdmissionRule`](crate::AdmissionRule) of your own (feature `testing`).
//!
//! The invariants the crate checks on its own rules, as plain functions you call on yours, and
//! the [proptest](https://docs.rs/proptest) strategies that build the cases they are checked on.
//! Every check returns `Err(`[`InvariantViolation`]`)` (which invariant, the step and field, the
//! decision) rather than panicking; in a `proptest!` body `?` turns it into a failing case.
//!
//! | check | invariant | for |
//! |---|---|---|
//! | [`check_decision`] | the evidence is consistent with the decision ([`Invariant::EvidenceConsistent`]), every value is finite ([`Invariant::FiniteOutput`]) and a decision that needs support carries it ([`Invariant::Support`]) | every rule, any case |
//! | [`check_insertion_order`] | the decision does not depend on the order the memory was filled ([`Invariant::InsertionOrder`]) | every rule, a case without similarity ties |
//! | [`check_clean_kept`] | a clean candidate in a clean memory is kept unchanged ([`Invariant::CleanKept`]) | rules that claim it ([`Scenes::clean`]) |
//! | [`check_clean_steps_kept`] | the clean steps of a corrupted candidate are kept ([`Invariant::CleanKept`]) | rules that claim it ([`Scenes::noisy`]) |
//! | [`check_unsupported_kept`] | nothing is decided below the rule's support ([`Invariant::Support`]) | rules with a support threshold ([`Scenes::unsupported`]) |
//!
//! The cases: [`Shape`] makes arbitrary segments, memories ([`Entry`] lists) and [`Case`]s of
//! chosen dimensions and sizes; [`Scenes`] makes structured ones from an [`Expert`] and an
//! encoder: clean demonstrations with a clean candidate, unsupported candidates, and candidates
//! with [`Corruption`] (sparse, gross or Gaussian; [`Corruption::corrupt`] corrupts any segment).
//!
//! ```
//! use consistency_core::testing::*;
//! use consistency_core::*;
//! use proptest::prelude::*;
//! use proptest::test_runner::{Config, TestRunner};
//!
//! // A rule of one's own: keep every label within 0.5 of the origin, clamp the others.
//! struct Clamp;
//! impl AdmissionRule for Clamp {
//!     fn decide(&self, c: &Segment, _: &[f32], _: &dyn SegmentMemory) -> Result<Decision> {
//!         let outside = |t: &usize| c.action(*t).iter().any(|a| a.abs() > 0.5);
//!         let steps: Vec<usize> = (0..c.len()).filter(outside).collect();
//!         let replacement = steps.iter().flat_map(|&t| c.action(t)).map(|a| a.clamp(-0.5, 0.5));
//!         let replacement: Vec<f32> = replacement.collect();
//!         let evidence = Evidence::default();
//!         Ok(match steps.is_empty() {
//!             true => Decision::Keep { reason: KeepReason::Consistent, evidence },
//!             false => Decision::Correct { evidence, steps, replacement },
//!         })
//!     }
//! }
//!
//! let shape = Shape::new(2, 2, 1..=6)?;   // 2-D states and actions, 1 to 6 steps
//! let cases = shape.case(0..=8, 3)?;      // 0 to 8 stored segments, 3-D embeddings
//! let mut runner = TestRunner::new(Config { cases: 64, ..Config::default() });
//! runner
//!     .run(&(cases, any::<u64>()), |(case, seed)| {
//!         check_decision(&Clamp, &case, Support::None)?;
//!         check_insertion_order(&Clamp, &case, seed)?;
//!         Ok(())
//!     })
//!     .expect("the clamp rule holds the invariants");
//! # Ok::<(), consistency_core::Error>(())
//! ```
//!
//! `consistency-core/examples/custom_rule_properties.rs` property-tests a rule that uses the
//! memory, with every check and every kind of case.

mod invariants;
mod strategies;

pub use invariants::{
    check_clean_kept, check_clean_steps_kept, check_decision, check_evidence, check_finite,
    check_insertion_order, check_support, check_unsupported_kept, Invariant, InvariantViolation,
    Support,
};
pub use strategies::{smooth_expert, Case, Corruption, Entry, Expert, Noisy, Scenes, Shape};
