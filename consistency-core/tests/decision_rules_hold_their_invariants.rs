//! Property tests of the admission rules' specified behaviour.

mod common;

use common::*;
use consistency_core::testing::*;
use consistency_core::*;
use proptest::prelude::*;

const D: usize = 6;

fn decide(cfg: ConsistencyConfig, cand: &Segment, z: &[f32], m: &CosineMemory) -> Decision {
    ConsistencyRule::new(cfg)
        .expect("valid config")
        .decide(cand, z, m)
        .expect("valid inputs")
}

fn paper(cfg: ConsistencyConfig) -> ConsistencyRule {
    ConsistencyRule::new(cfg).expect("valid config")
}

/// The paper rule's support: a decision other than Keep has a neighbour at or above τ_sim.
fn support(cfg: ConsistencyConfig) -> Support {
    Support::Similarity {
        tau_sim: cfg.tau_sim,
    }
}

fn case(entries: Vec<Entry>, candidate: Segment, embedding: Vec<f32>) -> Case {
    Case {
        entries,
        candidate,
        embedding,
    }
}

/// The decision with memory ids stripped (they depend on insertion order).
fn shape(d: &Decision) -> (DecisionKind, Option<f32>, f32, Vec<usize>, Vec<f32>) {
    let e = d.evidence();
    let (steps, values) = match d {
        Decision::Correct {
            steps, replacement, ..
        } => (steps.clone(), replacement.clone()),
        Decision::Requery {
            outliers, proposal, ..
        } => (outliers.clone(), proposal.clone()),
        _ => (vec![], vec![]),
    };
    (
        d.kind(),
        e.max_similarity,
        e.conflict_fraction,
        steps,
        values,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn empty_memory_keeps(cfg in config(), cand in (1usize..8).prop_flat_map(|l| segment(l, 2, 2)), z in embedding(D)) {
        let d = check_unsupported_kept(&paper(cfg), &case(vec![], cand, z))?;
        prop_assert!(matches!(d, Decision::Keep { reason: KeepReason::EmptyMemory, .. }), "{:?}", d);
    }

    #[test]
    fn novel_context_keeps(cfg in config(), es in entries(1..20, D), cand in segment(4, 2, 2), z in embedding(D)) {
        let s_hat = es.iter().map(|(_, e)| cos64(&z, e)).fold(f64::MIN, f64::max);
        prop_assume!(s_hat < 0.99 - 1e-4);
        let cfg = ConsistencyConfig { tau_sim: (s_hat + 1e-4) as f32, ..cfg };
        let c = case(es, cand, z);
        let d = check_unsupported_kept(&paper(cfg), &c)?;
        prop_assert!(matches!(d, Decision::Keep { reason: KeepReason::NovelContext, .. }), "{d:?}");
        // The evidence check compares ŝ with the memory's; here also with an independent f64 one.
        check_decision(&paper(cfg), &c, support(cfg))?;
        let reported = f64::from(d.evidence().max_similarity.unwrap());
        prop_assert!((reported - s_hat).abs() < 1e-5);
    }

    #[test]
    fn decision_is_invariant_to_insertion_order(
        cfg in config(), es in entries(1..16, D), cand in segment(5, 2, 2), z in embedding(D), seed in any::<u64>(),
    ) {
        let c = case(es, cand, z);
        prop_assume!(!c.has_similarity_ties()?);
        check_insertion_order(&paper(cfg), &c, seed)?;
    }

    #[test]
    fn decision_is_invariant_to_positive_scaling(
        cfg in config(), es in entries(1..16, D), cand in segment(5, 2, 2), z in embedding(D), scale in 1e-3f32..1e3, pow in -20i32..20,
    ) {
        let sims: Vec<f64> = es.iter().map(|(_, e)| cos64(&z, e)).collect();
        prop_assume!(sims.iter().all(|s| (s - f64::from(cfg.tau_sim)).abs() > 1e-4));
        let mut sorted = sims.clone();
        sorted.sort_by(|a, b| b.partial_cmp(a).unwrap());
        prop_assume!(sorted.windows(2).all(|w| w[0] - w[1] > 1e-4));
        let base = decide(cfg, &cand, &z, &memory_of(D, &es));
        // Power-of-two scaling is exact in floating point: the decision must be bit-identical.
        let p2 = 2f32.powi(pow);
        let scaled: Vec<_> = es.iter().map(|(s, e)| (s.clone(), e.iter().map(|v| v * p2).collect::<Vec<_>>())).collect();
        let zq: Vec<f32> = z.iter().map(|v| v * p2).collect();
        prop_assert_eq!(&base, &decide(cfg, &cand, &zq, &memory_of(D, &scaled)));
        // Any positive scaling (stored and query independently) gives the same decision and evidence
        // up to rounding.
        let scaled: Vec<_> = es.iter().map(|(s, e)| (s.clone(), e.iter().map(|v| v * scale).collect::<Vec<_>>())).collect();
        let other = decide(cfg, &cand, &z.iter().map(|v| v / scale).collect::<Vec<_>>(), &memory_of(D, &scaled));
        let (k1, s1, f1, st1, v1) = shape(&base);
        let (k2, s2, f2, st2, v2) = shape(&other);
        prop_assert_eq!((k1, f1, st1, v1), (k2, f2, st2, v2));
        prop_assert!((s1.unwrap() - s2.unwrap()).abs() < 1e-5);
    }

    #[test]
    fn identical_candidate_is_kept_unchanged(cfg in config(), es in entries(0..12, D), cand in (1usize..8).prop_flat_map(|l| segment(l, 2, 2)), z in embedding(D)) {
        // Threshold above every other entry's similarity, so the stored copy is the only neighbour.
        let others = es.iter().map(|(_, e)| cos64(&z, e)).fold(-1.0f64, f64::max);
        prop_assume!(others < 0.999);
        let cfg = ConsistencyConfig { tau_sim: ((others + 1e-4).max(-1.0) as f32).min(0.9999), ..cfg };
        let mut es = es;
        es.push((cand.clone(), z.clone()));
        let id = SegmentId(es.len() as u64 - 1);
        let d = check_clean_kept(&paper(cfg), &case(es, cand, z))?;
        prop_assert!(matches!(d, Decision::Keep { reason: KeepReason::Consistent, .. }), "{d:?}");
        prop_assert_eq!(d.evidence().reference, Some(id));
    }

    #[test]
    fn correct_changes_only_flagged_steps_and_lands_within_tau_a(
        cfg in config(), reference in (1usize..10).prop_flat_map(|l| segment(l, 2, 2)),
        cand in (1usize..10).prop_flat_map(|l| segment(l, 2, 2)), z in embedding(D),
    ) {
        // One stored segment, the same context: the reference is that segment.
        let cfg = ConsistencyConfig { tau_frac: 1.0, tau_sim: 0.5, ..cfg };
        // The shapes, the steps changed, finiteness and support: the shared checks.
        let d = check_decision(&paper(cfg), &case(vec![(reference.clone(), z.clone())], cand.clone(), z), support(cfg))?;
        let l = cand.len();
        let budget = ((cfg.rho * l as f32).floor() as usize).max(1);
        match &d {
            Decision::Correct { steps, .. } => {
                prop_assert!(steps.len() <= budget);
                let r = resolve(&d, &cand, RequeryPolicy::Substitute, &mut NoOracle).unwrap();
                let fixed = r.segment.unwrap();
                for t in 0..l {
                    let rt = if l == 1 { 0 } else { ((t * (reference.len() - 1)) as f64 / (l - 1) as f64 + 0.5).floor() as usize };
                    let gap: f32 = fixed.action(t).iter().zip(reference.action(rt)).map(|(a, b)| (a - b) * (a - b)).sum::<f32>().sqrt();
                    prop_assert!(gap <= cfg.tau_a + 1e-5, "step {t} is {gap} from the reference");
                }
            }
            Decision::Requery { outliers, .. } => prop_assert!(outliers.len() > budget),
            Decision::Keep { reason, evidence } => {
                prop_assert!(matches!(reason, KeepReason::Consistent));
                prop_assert!(evidence.step_gaps.iter().all(|&g| g <= cfg.tau_a));
            }
            Decision::Discard { evidence, .. } => prop_assert!(evidence.conflict_fraction >= cfg.tau_frac),
        }
    }

    #[test]
    fn conflict_fraction_at_threshold_discards(cfg in config(), es in entries(1..10, D), cand in segment(4, 2, 2), z in embedding(D)) {
        let d = check_decision(&paper(cfg), &case(es, cand, z), support(cfg))?;
        let e = d.evidence();
        if let Some(s) = e.max_similarity {
            if s >= cfg.tau_sim && !e.neighbours.is_empty() {
                prop_assert_eq!(d.kind() == DecisionKind::Discard, e.conflict_fraction >= cfg.tau_frac);
                prop_assert!(e.neighbours.iter().all(|n| n.similarity >= cfg.tau_sim));
                prop_assert!(e.neighbours.len() <= cfg.k);
            }
        }
    }

    #[test]
    fn similarity_gate_discards_exactly_the_unsupported(tau in -1.0f32..=1.0, es in entries(1..10, D), cand in segment(3, 2, 2), z in embedding(D)) {
        let d = check_decision(&SimilarityGate::new(tau).unwrap(), &case(es, cand, z), Support::None)?;
        let s = d.evidence().max_similarity.unwrap();
        prop_assert_eq!(d.kind() == DecisionKind::Discard, s < tau);
        prop_assert!(matches!(d.kind(), DecisionKind::Discard | DecisionKind::Keep));
    }

    #[test]
    fn admit_all_keeps_everything(es in entries(0..5, D), cand in segment(3, 2, 2), z in embedding(D)) {
        let c = case(es, cand, z);
        prop_assert_eq!(check_decision(&AdmitAll, &c, Support::None)?.kind(), DecisionKind::Keep);
        check_clean_kept(&AdmitAll, &c)?;
    }
}

#[test]
fn invalid_configs_are_rejected() {
    let ok = ConsistencyConfig::default();
    let bad = [
        ConsistencyConfig { tau_sim: 1.5, ..ok },
        ConsistencyConfig {
            tau_sim: f32::NAN,
            ..ok
        },
        ConsistencyConfig { tau_a: 0.0, ..ok },
        ConsistencyConfig {
            tau_a: f32::INFINITY,
            ..ok
        },
        ConsistencyConfig {
            tau_frac: 0.0,
            ..ok
        },
        ConsistencyConfig {
            tau_frac: 1.01,
            ..ok
        },
        ConsistencyConfig { k: 0, ..ok },
        ConsistencyConfig { rho: -0.1, ..ok },
        ConsistencyConfig {
            rho: f32::NAN,
            ..ok
        },
        ConsistencyConfig {
            tau_r: Some(f32::NAN),
            ..ok
        },
    ];
    for cfg in bad {
        assert!(
            matches!(ConsistencyRule::new(cfg), Err(Error::InvalidConfig { .. })),
            "{cfg:?} accepted"
        );
    }
    assert!(ConsistencyRule::new(ok).is_ok());
    assert!(SimilarityGate::new(-1.01).is_err() && SimilarityGate::new(f32::NAN).is_err());
}

#[test]
fn reward_exemption_keeps_a_better_rewarded_conflict() {
    let seg = |a: f32, r: f32| {
        Segment::new(
            vec![0.0; 4],
            1,
            vec![a; 4],
            1,
            vec![r; 4],
            Origin::default(),
        )
        .unwrap()
    };
    let mut m = CosineMemory::new(2).unwrap();
    m.insert(seg(0.0, 0.0), &[1.0, 0.0]).unwrap();
    let base = ConsistencyConfig {
        tau_sim: 0.9,
        tau_a: 0.3,
        tau_frac: 0.5,
        k: 3,
        rho: 0.25,
        tau_r: None,
    };
    let off = ConsistencyRule::new(base).unwrap();
    let on = ConsistencyRule::new(ConsistencyConfig {
        tau_r: Some(0.5),
        ..base
    })
    .unwrap();
    assert_eq!(
        off.decide(&seg(1.0, 1.0), &[1.0, 0.0], &m).unwrap().kind(),
        DecisionKind::Discard
    );
    let d = on.decide(&seg(1.0, 1.0), &[1.0, 0.0], &m).unwrap();
    assert!(matches!(
        d,
        Decision::Keep {
            reason: KeepReason::RewardJustified,
            ..
        }
    ));
    // Not better by more than τ_r: still a conflict.
    assert_eq!(
        on.decide(&seg(1.0, 0.4), &[1.0, 0.0], &m).unwrap().kind(),
        DecisionKind::Discard
    );
}

#[test]
fn mismatched_action_dimensions_are_an_error() {
    let mut m = CosineMemory::new(2).unwrap();
    m.insert(
        Segment::new(
            vec![0.0; 2],
            1,
            vec![0.0; 4],
            2,
            vec![0.0; 2],
            Origin::default(),
        )
        .unwrap(),
        &[1.0, 0.0],
    )
    .unwrap();
    let cand = Segment::new(
        vec![0.0; 2],
        1,
        vec![0.0; 2],
        1,
        vec![0.0; 2],
        Origin::default(),
    )
    .unwrap();
    let rule = ConsistencyRule::new(ConsistencyConfig::default()).unwrap();
    assert!(matches!(
        rule.decide(&cand, &[1.0, 0.0], &m),
        Err(Error::IncompatibleSegment { .. })
    ));
    assert!(matches!(
        rule.decide(&cand, &[1.0], &m),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        rule.decide(&cand, &[0.0, 0.0], &m),
        Err(Error::ZeroNorm)
    ));
}

#[test]
fn the_generators_reach_every_outcome() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    // The property tests above are only as good as the cases they see: check that the set-up of
    // `correct_changes_only_flagged_steps_and_lands_within_tau_a` produces all four outcomes.
    let mut runner = TestRunner::deterministic();
    let strategy = (
        config(),
        (1usize..10).prop_flat_map(|l| segment(l, 2, 2)),
        (1usize..10).prop_flat_map(|l| segment(l, 2, 2)),
        embedding(D),
    );
    let mut seen = std::collections::BTreeMap::new();
    for _ in 0..3000 {
        let (cfg, reference, cand, z) = strategy.new_tree(&mut runner).unwrap().current();
        let mut m = CosineMemory::new(D).unwrap();
        m.insert(reference, &z).unwrap();
        let cfg = ConsistencyConfig {
            tau_frac: 1.0,
            tau_sim: 0.5,
            ..cfg
        };
        *seen.entry(decide(cfg, &cand, &z, &m).kind()).or_insert(0) += 1;
    }
    assert_eq!(seen.len(), 4, "outcomes seen: {seen:?}");
    assert!(seen.values().all(|&n| n >= 30), "outcomes seen: {seen:?}");
}
