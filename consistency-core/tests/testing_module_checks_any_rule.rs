//! The `testing` feature's checks on the crate's own rules (every rule at its default, on the
//! shared strategies) and on deliberately broken rules, each of which one check must catch with
//! the right invariant.

use consistency_core::testing::*;
use consistency_core::*;
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::TestRunner;

fn shape() -> Shape {
    Shape::new(2, 2, 1..=6).unwrap()
}

fn scenes() -> Scenes<ContextEncoder> {
    Scenes::new(shape(), smooth_expert, ContextEncoder::new(2, 1.4).unwrap())
}

/// Every rule the crate names, at its default thresholds, and the consensus rule's plain mode
/// (`FlatConsensus::default()`, which corrects, requeries and discards where the noise-aware
/// default keeps these cases), with the support each claims.
fn rules() -> Vec<(AnyRule, Support)> {
    let paper = ConsistencyConfig::default();
    let plain = AnyRule::Consensus(ConsensusRule::from_flat(FlatConsensus::default()).unwrap());
    RuleConfig::NAMES
        .iter()
        .map(|name| {
            RuleConfig::from_name(name, paper, ConsensusConfig::default())
                .unwrap()
                .build()
                .unwrap()
        })
        .chain([plain])
        .map(|rule| {
            let support = match rule {
                AnyRule::Paper(_) => Support::Similarity {
                    tau_sim: paper.tau_sim,
                },
                AnyRule::Consensus(r) => Support::Steps {
                    min_support: r.flat().min_support as u32,
                },
                _ => Support::None,
            };
            (rule, support)
        })
        .collect()
}

#[test]
fn the_arbitrary_cases_reach_every_outcome() {
    // The shared checks below are only as good as the decisions they see: across the rules,
    // 256 arbitrary cases give every outcome, each at least 20 times.
    let mut runner = TestRunner::deterministic();
    let cases = shape().case(0..=24, 2).unwrap();
    let mut seen = std::collections::BTreeMap::new();
    for _ in 0..256 {
        let case = cases.new_tree(&mut runner).unwrap().current();
        let memory = case.memory().unwrap();
        for (rule, _) in rules() {
            let d = rule
                .decide(&case.candidate, &case.embedding, &memory)
                .unwrap();
            *seen.entry(d.kind()).or_insert(0) += 1;
        }
    }
    assert_eq!(seen.len(), 4, "outcomes seen: {seen:?}");
    assert!(seen.values().all(|&n| n >= 20), "outcomes seen: {seen:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// Every rule: the shared checks on arbitrary memories (2-D embeddings, so that many stored
    /// segments are similar), and insertion-order invariance.
    #[test]
    fn every_rule_passes_the_shared_checks(case in shape().case(0..=24, 2).unwrap(), seed in any::<u64>()) {
        for (rule, support) in rules() {
            check_decision(&rule, &case, support)?;
            if !case.has_similarity_ties()? {
                check_insertion_order(&rule, &case, seed)?;
            }
        }
    }

    /// The consensus rule at its default keeps a clean candidate in a clean memory ...
    #[test]
    fn the_default_rule_keeps_clean_candidates(case in scenes().clean(16..=20, 0..=5).unwrap()) {
        let rule = ConsensusRule::default();
        check_clean_kept(&rule, &case)?;
    }

    /// ... changes nothing with no memory step within its radius (every step of a copy of the
    /// track would support every step of the candidate) ...
    #[test]
    fn the_default_rule_leaves_unsupported_candidates_alone(case in scenes().unsupported(0..=0, 0..=5, 20.0).unwrap()) {
        let rule = ConsensusRule::default();
        check_unsupported_kept(&rule, &case)?;
    }

    /// ... and leaves the clean steps of a candidate with one or two gross errors alone, shrinking
    /// the corrupted ones towards their clean labels.
    #[test]
    fn the_default_rule_keeps_clean_steps_of_corrupted_candidates(
        noisy in scenes().noisy(16..=20, 0..=5, Corruption::Sparse { steps: 2, magnitude: 1.0..=2.0 }).unwrap(),
    ) {
        let rule = ConsensusRule::default();
        let d = check_clean_steps_kept(&rule, &noisy)?;
        check_decision(&rule, &noisy.case, Support::Steps { min_support: 5 })?;
        let fixed = resolve(&d, &noisy.case.candidate, RequeryPolicy::Substitute, &mut NoOracle)?.segment.unwrap();
        let dist = |s: &Segment, t: usize| s.action(t).iter().zip(noisy.clean.action(t)).map(|(a, b)| (a - b).powi(2)).sum::<f32>();
        for t in (0..fixed.len()).filter(|&t| noisy.corrupted[t]) {
            prop_assert!(dist(&fixed, t) < dist(&noisy.case.candidate, t), "step {t} not moved towards its clean label: {d:?}");
        }
    }
}

/// The first violation `check` reports on 256 cases of `strategy`.
fn first_violation<S: Strategy>(
    strategy: S,
    check: impl Fn(&S::Value) -> std::result::Result<(), InvariantViolation>,
) -> Option<InvariantViolation> {
    let mut runner = TestRunner::deterministic();
    (0..256).find_map(|_| check(&strategy.new_tree(&mut runner).unwrap().current()).err())
}

/// A broken rule: `f` of the candidate and the memory.
struct Broken<F>(F);

impl<F: Fn(&Segment, &[f32], &dyn SegmentMemory) -> Decision> AdmissionRule for Broken<F> {
    fn decide(&self, c: &Segment, z: &[f32], m: &dyn SegmentMemory) -> Result<Decision> {
        Ok((self.0)(c, z, m))
    }
}

fn keep(evidence: Evidence) -> Decision {
    Decision::Keep {
        reason: KeepReason::Consistent,
        evidence,
    }
}

/// Step 0 set to the first action of the oldest stored segment (a rule that trusts ids).
fn oldest_first(c: &Segment, z: &[f32], m: &dyn SegmentMemory) -> Decision {
    let hits = m.top_k(z, m.len()).unwrap();
    let Some(oldest) = hits.iter().map(|h| h.0).min() else {
        return keep(Evidence::default());
    };
    let replacement = m.get(oldest).unwrap().action(0).to_vec();
    if replacement == c.action(0) {
        return keep(Evidence::default());
    }
    Decision::Correct {
        evidence: Evidence::default(),
        steps: vec![0],
        replacement,
    }
}

#[test]
fn an_order_dependent_rule_is_caught() {
    let v = first_violation((shape().case(2..=8, 3).unwrap(), any::<u64>()), |(c, s)| {
        check_insertion_order(&Broken(oldest_first), c, *s)
    })
    .expect("caught");
    assert_eq!(v.invariant, Invariant::InsertionOrder);
    assert!(
        v.detail.contains("replacement") || v.detail.contains("decision"),
        "{v}"
    );
    assert!(v.decision.is_some() && v.other.is_some());
}

#[test]
fn a_non_finite_value_is_caught() {
    let rule = Broken(|_: &Segment, _: &[f32], _: &dyn SegmentMemory| {
        keep(Evidence {
            step_gaps: vec![f32::NAN],
            ..Evidence::default()
        })
    });
    let v = first_violation(shape().case(0..=4, 3).unwrap(), |c| {
        check_decision(&rule, c, Support::None).map(drop)
    })
    .expect("caught");
    assert_eq!(v.invariant, Invariant::FiniteOutput);
    assert!(v.detail.contains("step_gaps[0]"), "{v}");
}

#[test]
fn evidence_inconsistent_with_the_decision_is_caught() {
    // A correction of step 0 with one value too many, then one that says it corrects step 0 but
    // leaves it as it was, then a similarity the memory did not give.
    let too_long = Broken(
        |c: &Segment, _: &[f32], _: &dyn SegmentMemory| Decision::Correct {
            evidence: Evidence::default(),
            steps: vec![0],
            replacement: vec![0.0; c.action_dim() + 1],
        },
    );
    let idle = Broken(
        |c: &Segment, _: &[f32], _: &dyn SegmentMemory| Decision::Correct {
            evidence: Evidence::default(),
            steps: vec![0],
            replacement: c.action(0).to_vec(),
        },
    );
    let made_up = Broken(|_: &Segment, _: &[f32], m: &dyn SegmentMemory| {
        keep(Evidence {
            max_similarity: (!m.is_empty()).then_some(-1.0),
            ..Evidence::default()
        })
    });
    let cases = shape().case(1..=4, 3).unwrap();
    for (rule, wording) in [
        (&too_long as &dyn AdmissionRule, "replacement has 3 values"),
        (&idle, "unchanged"),
        (&made_up, "max_similarity is -1"),
    ] {
        let v = first_violation(cases.clone(), |c| {
            check_decision(rule, c, Support::None).map(drop)
        })
        .expect("caught");
        assert_eq!(v.invariant, Invariant::EvidenceConsistent, "{v}");
        assert!(v.detail.contains(wording), "{v}");
    }
}

#[test]
fn changing_a_clean_step_is_caught() {
    let nudge = Broken(
        |c: &Segment, _: &[f32], _: &dyn SegmentMemory| Decision::Correct {
            evidence: Evidence::default(),
            steps: vec![0],
            replacement: c.action(0).iter().map(|a| a + 0.01).collect(),
        },
    );
    let v = first_violation(scenes().clean(4..=6, 0..=2).unwrap(), |c| {
        check_clean_kept(&nudge, c).map(drop)
    })
    .expect("caught");
    assert_eq!(
        (v.invariant, v.detail.contains("got a correct")),
        (Invariant::CleanKept, true),
        "{v}"
    );
    let sparse = Corruption::Sparse {
        steps: 1,
        magnitude: 1.0..=1.0,
    };
    let v = first_violation(scenes().noisy(4..=6, 0..=2, sparse).unwrap(), |n| {
        check_clean_steps_kept(&nudge, n).map(drop)
    })
    .expect("caught");
    assert_eq!(
        (v.invariant, v.step),
        (Invariant::CleanKept, Some(0)),
        "{v}"
    );
}

#[test]
fn deciding_without_support_is_caught() {
    // Discards everything, reporting no support.
    let discard = Broken(
        |c: &Segment, _: &[f32], _: &dyn SegmentMemory| Decision::Discard {
            reason: DiscardReason::Disagrees,
            evidence: Evidence {
                step_support: vec![0; c.len()],
                ..Evidence::default()
            },
        },
    );
    let v = first_violation(scenes().unsupported(0..=2, 0..=2, 20.0).unwrap(), |c| {
        check_unsupported_kept(&discard, c).map(drop)
    })
    .expect("caught");
    assert_eq!(v.invariant, Invariant::Support, "{v}");
    let v = first_violation(shape().case(0..=4, 3).unwrap(), |c| {
        check_decision(&discard, c, Support::Steps { min_support: 1 }).map(drop)
    })
    .expect("caught");
    assert_eq!(v.invariant, Invariant::Support, "{v}");
    let v = first_violation(shape().case(0..=4, 3).unwrap(), |c| {
        check_decision(&discard, c, Support::Similarity { tau_sim: 1.5 }).map(drop)
    })
    .expect("caught");
    assert!(v.detail.contains("below tau_sim 1.5"), "{v}");
}

#[test]
fn a_rule_error_is_reported_with_its_source() {
    struct Refuses;
    impl AdmissionRule for Refuses {
        fn decide(&self, _: &Segment, _: &[f32], _: &dyn SegmentMemory) -> Result<Decision> {
            Err(Error::encoder("no model loaded"))
        }
    }
    let v = first_violation(shape().case(0..=2, 3).unwrap(), |c| {
        check_decision(&Refuses, c, Support::None).map(drop)
    })
    .expect("caught");
    assert_eq!(v.invariant, Invariant::Decides);
    assert_eq!(v.error.as_deref(), Some(&Error::encoder("no model loaded")));
    assert!(std::error::Error::source(&v).is_some());
    assert!(v.to_string().contains("no model loaded"), "{v}");
}

#[test]
#[allow(clippy::reversed_empty_ranges)] // empty ranges are the point
fn bad_parameters_are_errors_not_panics() {
    assert!(Shape::new(0, 1, 1..=2).is_err());
    assert!(Shape::new(1, 1, 3..=2).is_err());
    assert!(shape().case(0..=4, 0).is_err());
    assert!(shape().entries(5..=2, 3).is_err());
    assert!(scenes().clean(3..=1, 0..=0).is_err());
    assert!(scenes().unsupported(0..=1, 0..=1, f32::NAN).is_err());
    for bad in [
        Corruption::Sparse {
            steps: 0,
            magnitude: 0.1..=1.0,
        },
        Corruption::Sparse {
            steps: 1,
            magnitude: 1.0..=0.1,
        },
        Corruption::Gross {
            rate: 1.5,
            bound: 1.0,
        },
        Corruption::Gross {
            rate: 0.5,
            bound: 0.0,
        },
        Corruption::Gaussian { sigma: f32::NAN },
    ] {
        assert!(
            matches!(bad.validate(), Err(Error::InvalidConfig { .. })),
            "{bad:?}"
        );
        let clean = Segment::new(
            vec![0.0; 2],
            1,
            vec![0.0; 4],
            2,
            vec![0.0; 2],
            Origin::default(),
        );
        assert!(bad.corrupt(&clean.unwrap()).is_err());
        assert!(scenes().noisy(1..=2, 0..=1, bad).is_err());
    }
}

#[test]
fn the_corruptions_corrupt_what_they_say() {
    let mut runner = TestRunner::deterministic();
    let gaussian = scenes()
        .noisy(2..=2, 0..=0, Corruption::Gaussian { sigma: 0.5 })
        .unwrap();
    let (mut sum2, mut n) = (0.0f64, 0usize);
    for _ in 0..200 {
        let x = gaussian.new_tree(&mut runner).unwrap().current();
        assert!(x.corrupted.iter().all(|&c| c));
        for (a, b) in x.case.candidate.actions().iter().zip(x.clean.actions()) {
            sum2 += f64::from(a - b).powi(2);
            n += 1;
        }
    }
    let sd = (sum2 / n as f64).sqrt();
    assert!((sd - 0.5).abs() < 0.05, "sample sd {sd} over {n} values");
    let sparse = scenes()
        .noisy(
            2..=2,
            0..=0,
            Corruption::Sparse {
                steps: 2,
                magnitude: 0.7..=0.7,
            },
        )
        .unwrap();
    for _ in 0..100 {
        let x = sparse.new_tree(&mut runner).unwrap().current();
        let l = x.clean.len();
        assert_eq!(x.corrupted.iter().filter(|&&c| c).count(), l.min(2));
        for t in 0..l {
            let d: f32 = (x.case.candidate.action(t).iter())
                .zip(x.clean.action(t))
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f32>()
                .sqrt();
            let want = if x.corrupted[t] { 0.7 } else { 0.0 };
            assert!((d - want).abs() < 1e-4, "step {t}: moved {d}");
        }
    }
    let gross = scenes()
        .noisy(
            2..=2,
            0..=0,
            Corruption::Gross {
                rate: 0.25,
                bound: 3.0,
            },
        )
        .unwrap();
    let (mut hit, mut steps) = (0usize, 0usize);
    for _ in 0..400 {
        let x = gross.new_tree(&mut runner).unwrap().current();
        hit += x.corrupted.iter().filter(|&&c| c).count();
        steps += x.corrupted.len();
        assert!(x.case.candidate.actions().iter().all(|a| a.abs() <= 3.0));
    }
    let rate = hit as f64 / steps as f64;
    assert!(
        (rate - 0.25).abs() < 0.05,
        "{hit} of {steps} steps corrupted"
    );
}
