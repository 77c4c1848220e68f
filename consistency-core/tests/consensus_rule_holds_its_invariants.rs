//! Property tests of the consensus rule: clean labels in a clean memory are left alone, a single
//! corrupted step in a well-supported context is exactly what gets corrected, nothing changes
//! below `min_support`, and the decision does not depend on the order memory was filled.

mod consensus_fixtures;

use consensus_fixtures::{case, clean, expert, memory_of, noisy, segment, track};
use consistency_core::testing::*;
use consistency_core::*;
use proptest::prelude::*;

fn config(k_steps: usize, min_support: usize, radius: f32) -> FlatConsensus {
    FlatConsensus {
        k_steps,
        min_support,
        radius,
        ..FlatConsensus::default()
    }
}

/// The consensus rule's support: every step it changes has `min_support` supporting steps.
fn support(rule: &ConsensusRule) -> Support {
    Support::Steps {
        min_support: rule.flat().min_support as u32,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Memory: `copies` clean copies of a track, plus clean segments elsewhere. A clean candidate
    /// on the track is kept unchanged.
    #[test]
    fn clean_candidate_in_clean_memory_is_kept(
        states in track(2..=8),
        copies in 8usize..12,
        others in prop::collection::vec(track(2..=8), 0..6),
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let mut segs: Vec<Segment> = (0..copies).map(|_| segment(&states, clean(&states), 0)).collect();
        segs.extend(others.iter().map(|o| segment(o, clean(o), 0)));
        let rule = ConsensusRule::from_flat(config(8, 5, 1.5)).unwrap();
        let c = case(&segs, segment(&states, clean(&states), 0), &enc);
        check_clean_kept(&rule, &c)?;
        check_decision(&rule, &c, support(&rule))?;
    }

    /// The same memory; one step of the candidate is moved by ≥ 0.5: exactly that step is
    /// corrected, to the clean action.
    #[test]
    fn one_corrupted_step_is_exactly_the_step_corrected(
        states in track(2..=8),
        copies in 8usize..12,
        step in any::<prop::sample::Index>(),
        push in (0.5f32..1.5, 0.0f32..std::f32::consts::TAU),
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let segs: Vec<Segment> = (0..copies).map(|_| segment(&states, clean(&states), 0)).collect();
        let rule = ConsensusRule::from_flat(config(8, 5, 1.5)).unwrap();
        let l = states.len() / 2;
        let t = step.index(l);
        let mut actions = clean(&states);
        actions[2 * t] += push.0 * push.1.cos();
        actions[2 * t + 1] += push.0 * push.1.sin();
        let n = noisy(&segs, segment(&states, actions, 0), segment(&states, clean(&states), 0), &[t], &enc);
        check_decision(&rule, &n.case, support(&rule))?;
        let d = check_clean_steps_kept(&rule, &n)?;
        match &d {
            Decision::Correct { steps, replacement, .. } => {
                prop_assert_eq!(steps, &vec![t]);
                let want = expert(&states[2 * t..2 * t + 2]);
                prop_assert!((replacement[0] - want[0]).abs() < 1e-6 && (replacement[1] - want[1]).abs() < 1e-6);
            }
            other => prop_assert!(false, "expected Correct, got {:?}", other),
        }
    }

    /// Fewer than `min_support` supporting steps (a tiny radius, too few copies, the rest of memory
    /// far away): whatever the candidate's actions, nothing changes.
    #[test]
    fn below_min_support_nothing_changes(
        states in track(2..=8),
        copies in 0usize..5,
        actions in prop::collection::vec(-1.0f32..1.0, 16),
        others in prop::collection::vec(track(2..=8), 1..6),
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let mut segs: Vec<Segment> = (0..copies).map(|_| segment(&states, clean(&states), 0)).collect();
        // Elsewhere: shifted far beyond the radius.
        segs.extend(others.iter().map(|o| {
            let far: Vec<f32> = o.iter().map(|v| v + 10.0).collect();
            segment(&far, clean(&far), 0)
        }));
        let rule = ConsensusRule::from_flat(config(8, 5, 0.01)).unwrap();
        let l = states.len() / 2;
        let c = case(&segs, segment(&states, actions[..2 * l].to_vec(), 0), &enc);
        check_unsupported_kept(&rule, &c)?;
        check_decision(&rule, &c, support(&rule))?;
    }

    /// The same stored segments inserted in two orders give the same decision (outcome, steps,
    /// actions, every field of the evidence); every decision holds the shared checks.
    #[test]
    fn decision_does_not_depend_on_insertion_order(
        entries in prop::collection::vec((track(2..=6), prop::collection::vec(-1.0f32..1.0, 12)), 1..40),
        cand_states in track(2..=6),
        cand_actions in prop::collection::vec(-1.0f32..1.0, 12),
        perm_seed in any::<u64>(),
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let segs: Vec<Segment> = entries
            .iter()
            .map(|(s, a)| segment(s, a[..s.len()].to_vec(), 0))
            .collect();
        let rule = ConsensusRule::from_flat(config(6, 3, 0.8)).unwrap();
        let cand = segment(&cand_states, cand_actions[..cand_states.len()].to_vec(), 0);
        let c = case(&segs, cand, &enc);
        prop_assume!(!c.has_similarity_ties()?);
        check_insertion_order(&rule, &c, perm_seed)?;
        check_decision(&rule, &c, support(&rule))?;
    }
}

/// Substituted chunks are never references: a memory holding only substituted copies gives no
/// support.
#[test]
fn substituted_chunks_are_not_references() {
    let states: Vec<f32> = (0..8).map(|i| i as f32 * 0.1).collect();
    let enc = ContextEncoder::new(2, 1.4).unwrap();
    let mut memory = CosineMemory::new(enc.dim()).unwrap();
    for _ in 0..10 {
        let s = segment(&states, clean(&states), 0).with_admission(Admission::Substituted);
        memory.insert(s.clone(), &enc.encode(&s).unwrap()).unwrap();
    }
    let rule = ConsensusRule::from_flat(FlatConsensus::default()).unwrap();
    let cand = segment(&states, vec![1.0; 8], 0);
    let d = rule
        .decide(&cand, &enc.encode(&cand).unwrap(), &memory)
        .unwrap();
    assert_eq!(
        d,
        Decision::Keep {
            reason: KeepReason::Unsupported,
            evidence: d.evidence().clone()
        }
    );
    assert!(d.evidence().neighbours.is_empty());
}

/// A label that `min_agree` supporting steps share is another mode of the expert: kept, where the
/// plain rule corrects it to the majority.
#[test]
fn a_label_shared_by_enough_neighbours_is_a_mode_not_noise() {
    let states: Vec<f32> = vec![0.0, 0.0, 0.02, 0.0, 0.04, 0.0, 0.06, 0.0];
    let enc = ContextEncoder::new(2, 1.4).unwrap();
    let majority = vec![1.0; 8];
    let mut minority = majority.clone();
    minority[4] = -1.0; // step 2 closes the gripper in three of eleven demos
    let mut segs: Vec<Segment> = (0..8)
        .map(|_| segment(&states, majority.clone(), 0))
        .collect();
    segs.extend((0..3).map(|_| segment(&states, minority.clone(), 0)));
    let memory = memory_of(&segs, &enc);
    let cand = segment(&states, minority.clone(), 0);
    let z = enc.encode(&cand).unwrap();
    let plain = ConsensusRule::from_flat(config(16, 5, 1.5)).unwrap();
    assert_eq!(
        plain.decide(&cand, &z, &memory).unwrap().kind(),
        DecisionKind::Correct
    );
    let modal = ConsensusRule::from_flat(FlatConsensus {
        min_agree: 3,
        ..config(16, 5, 1.5)
    })
    .unwrap();
    assert_eq!(
        modal.decide(&cand, &z, &memory).unwrap().kind(),
        DecisionKind::Keep
    );
    // A label no neighbour shares is still corrected.
    let mut noisy = majority.clone();
    noisy[4] = -0.3;
    let cand = segment(&states, noisy, 0);
    assert_eq!(
        modal.decide(&cand, &z, &memory).unwrap().kind(),
        DecisionKind::Correct
    );
}
