//! Property-test an admission rule of one's own with `consistency_core::testing`.
//!
//! The rule: a per-dimension clamp. Each action dimension of the candidate is kept inside the
//! range that the similar stored segments' labels span (widened by a margin); a step outside it
//! is clamped into it (a Correct), and with fewer than `min_neighbours` similar segments the
//! candidate is left alone (a Keep). The crate's strategies build the cases and its invariants
//! check the rule on each: every decision's evidence, finiteness and support on arbitrary
//! memories; insertion-order invariance; clean candidates kept; unsupported candidates kept; the
//! clean steps of corrupted candidates kept (sparse, gross and Gaussian corruption). One property
//! of the rule's own is checked on top, and a deliberately broken variant shows what a
//! violation reports.
//!
//! Run with `cargo run --release -p consistency-core --features testing --example
//! custom_rule_properties`.

use consistency_core::testing::{
    check_clean_kept, check_clean_steps_kept, check_decision, check_insertion_order, check_support,
    check_unsupported_kept, smooth_expert, Case, Corruption, Invariant, Scenes, Shape, Support,
};
use consistency_core::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRng, TestRunner};

/// Clamps each action dimension into the range of the similar stored segments' labels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClampRule {
    /// Similarity a stored segment needs to count.
    pub tau_sim: f32,
    /// Stored segments retrieved.
    pub k: usize,
    /// Similar segments needed before anything is clamped.
    pub min_neighbours: u32,
    /// How far outside the neighbours' range a label may lie, in action units.
    pub margin: f32,
}

impl ClampRule {
    /// The support the rule claims: every step it changes has `min_neighbours` similar segments.
    pub fn support(&self) -> Support {
        Support::Steps {
            min_support: self.min_neighbours,
        }
    }
}

fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

impl AdmissionRule for ClampRule {
    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        let hits = memory.top_k(embedding, self.k)?;
        let a = candidate.action_dim();
        let (mut lo, mut hi) = (vec![f32::INFINITY; a], vec![f32::NEG_INFINITY; a]);
        let mut neighbours = Vec::new();
        for &(id, similarity) in hits.iter().filter(|h| h.1 >= self.tau_sim) {
            let Some(stored) = memory.get(id) else {
                continue;
            };
            if stored.action_dim() != a {
                return Err(Error::IncompatibleSegment {
                    what: "action",
                    expected: stored.action_dim(),
                    got: a,
                });
            }
            for row in stored.actions().chunks_exact(a) {
                for d in 0..a {
                    lo[d] = lo[d].min(row[d]);
                    hi[d] = hi[d].max(row[d]);
                }
            }
            neighbours.push(Neighbour {
                id,
                similarity,
                action_gap: l2(&candidate.mean_action(), &stored.mean_action()),
                reward_gap: (candidate.mean_reward() - stored.mean_reward()).abs(),
                conflicting: false,
            });
        }
        let support = neighbours.len() as u32;
        let mut evidence = Evidence {
            max_similarity: hits.first().map(|h| h.1),
            neighbours,
            step_support: vec![support; candidate.len()],
            ..Evidence::default()
        };
        if hits.is_empty() || support < self.min_neighbours {
            let reason = if hits.is_empty() {
                KeepReason::EmptyMemory
            } else {
                KeepReason::Unsupported
            };
            return Ok(Decision::Keep { reason, evidence });
        }
        let (mut steps, mut replacement) = (Vec::new(), Vec::new());
        for t in 0..candidate.len() {
            let label = candidate.action(t);
            let clamped: Vec<f32> = (0..a)
                .map(|d| label[d].clamp(lo[d] - self.margin, hi[d] + self.margin))
                .collect();
            evidence.step_gaps.push(l2(label, &clamped));
            if clamped != label {
                steps.push(t);
                replacement.extend(clamped);
            }
        }
        evidence.conflict_fraction = steps.len() as f32 / candidate.len() as f32;
        Ok(if steps.is_empty() {
            Decision::Keep {
                reason: KeepReason::Consistent,
                evidence,
            }
        } else {
            Decision::Correct {
                evidence,
                steps,
                replacement,
            }
        })
    }
}

/// The clamp rule, forgetting to report its support: the variant the checks must catch.
#[derive(Debug, Clone, Copy)]
pub struct Forgetful(pub ClampRule);

impl AdmissionRule for Forgetful {
    fn decide(
        &self,
        candidate: &Segment,
        embedding: &[f32],
        memory: &dyn SegmentMemory,
    ) -> Result<Decision> {
        let mut decision = self.0.decide(candidate, embedding, memory)?;
        if let Decision::Correct { evidence, .. } = &mut decision {
            evidence.step_support.clear();
        }
        Ok(decision)
    }
}

/// The rule as the example tests it.
pub const RULE: ClampRule = ClampRule {
    tau_sim: 0.95,
    k: 8,
    min_neighbours: 3,
    margin: 0.05,
};

/// One property's result: its name, the number of cases it passed, and in how many of them the
/// rule corrected the candidate (a property that never sees a correction tests little).
pub type Passed = (&'static str, u32, u32);

/// Runs `test` on `cases` cases of `strategy`, the same cases every run (a deterministic runner,
/// no regression files).
fn property<S: Strategy>(
    name: &'static str,
    cases: u32,
    strategy: &S,
    test: impl Fn(S::Value) -> std::result::Result<Decision, TestCaseError>,
) -> std::result::Result<Passed, String> {
    let corrected = std::cell::Cell::new(0);
    let test = |value| {
        let decision = test(value)?;
        corrected.set(corrected.get() + u32::from(decision.kind() == DecisionKind::Correct));
        Ok(())
    };
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    let rng = TestRng::deterministic_rng(config.rng_algorithm);
    let mut runner = TestRunner::new_with_rng(config, rng);
    match runner.run(strategy, test) {
        Ok(()) => Ok((name, cases, corrected.get())),
        Err(e) => Err(format!("{name}: {e}")),
    }
}

/// Runs every property on `rule` with `cases` cases each, stopping at the first failure.
///
/// # Errors
/// The failing property's name and proptest's report (the minimal failing case and the
/// violation).
pub fn check_rule(rule: ClampRule, cases: u32) -> std::result::Result<Vec<Passed>, String> {
    let shape = Shape::new(2, 2, 1..=6).map_err(|e| e.to_string())?;
    let encoder = ContextEncoder::new(2, 1.4).map_err(|e| e.to_string())?;
    let scenes = Scenes::new(shape.clone(), smooth_expert, encoder);
    let arbitrary = shape.case(0..=24, 2).map_err(|e| e.to_string())?;
    let clean = scenes.clean(4..=10, 0..=5).map_err(|e| e.to_string())?;
    let unsupported = scenes.unsupported(0..=2, 0..=5, 20.0);
    let unsupported = unsupported.map_err(|e| e.to_string())?;
    let corruptions = [
        Corruption::Sparse {
            steps: 2,
            magnitude: 0.5..=3.0,
        },
        Corruption::Gross {
            rate: 0.3,
            bound: 2.0,
        },
        Corruption::Gaussian { sigma: 0.3 },
    ];
    let mut passed = vec![
        property(
            "every decision: evidence, finite, support; insertion order",
            cases,
            &(arbitrary, any::<u64>()),
            |(case, seed): (Case, u64)| {
                let decision = check_decision(&rule, &case, rule.support())?;
                if !case.has_similarity_ties()? {
                    check_insertion_order(&rule, &case, seed)?;
                }
                Ok(decision)
            },
        )?,
        property(
            "a clean candidate in a clean memory is kept",
            cases,
            &clean,
            |case| Ok(check_clean_kept(&rule, &case)?),
        )?,
        property(
            "nothing changes below min_neighbours",
            cases,
            &unsupported,
            |case| Ok(check_unsupported_kept(&rule, &case)?),
        )?,
    ];
    for (name, corruption) in [
        "sparse corruption: clean steps kept, labels no further from clean",
        "gross corruption: clean steps kept, labels no further from clean",
        "Gaussian corruption: clean steps kept, labels no further from clean",
    ]
    .into_iter()
    .zip(corruptions)
    {
        let noisy = scenes
            .noisy(4..=10, 0..=5, corruption)
            .map_err(|e| e.to_string())?;
        passed.push(property(name, cases, &noisy, |noisy| {
            check_decision(&rule, &noisy.case, rule.support())?;
            let decision = check_clean_steps_kept(&rule, &noisy)?;
            // The rule's own promise: clamping into a range that holds the clean label never
            // moves a label away from it.
            let cand = &noisy.case.candidate;
            let admitted = resolve(&decision, cand, RequeryPolicy::Substitute, &mut NoOracle)?;
            let admitted = admitted.segment.ok_or(TestCaseError::fail("dropped"))?;
            for t in 0..cand.len() {
                let before = l2(cand.action(t), noisy.clean.action(t));
                let after = l2(admitted.action(t), noisy.clean.action(t));
                prop_assert!(after <= before + 1e-6, "step {t}: {before} -> {after}");
            }
            Ok(decision)
        })?);
    }
    Ok(passed)
}

/// The broken variant on the sparse-noise cases: the invariant it breaks and the message.
pub fn catch_forgetful(rule: ClampRule) -> Option<(Invariant, String)> {
    let shape = Shape::new(2, 2, 1..=6).ok()?;
    let scenes = Scenes::new(shape, smooth_expert, ContextEncoder::new(2, 1.4).ok()?);
    let corruption = Corruption::Sparse {
        steps: 1,
        magnitude: 3.0..=4.0,
    };
    let noisy = scenes.noisy(4..=10, 0..=0, corruption).ok()?;
    let mut run = TestRunner::deterministic();
    for _ in 0..64 {
        let case = noisy.new_tree(&mut run).ok()?.current().case;
        let decision =
            Forgetful(rule).decide(&case.candidate, &case.embedding, &case.memory().ok()?);
        if let Err(v) = check_support(&decision.ok()?, &case.candidate, rule.support()) {
            return Some((v.invariant, v.to_string()));
        }
    }
    None
}

fn main() -> std::result::Result<(), String> {
    for (name, cases, corrected) in check_rule(RULE, 128)? {
        println!("passed ({cases} cases, {corrected} corrected): {name}");
    }
    let (invariant, message) =
        catch_forgetful(RULE).ok_or("the forgetful variant was not caught")?;
    println!("caught the forgetful variant ({invariant}): {message:.160}…");
    Ok(())
}
