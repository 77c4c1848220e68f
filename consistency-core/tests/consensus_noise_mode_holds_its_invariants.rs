//! Property tests of the consensus rule's noise-aware mode (`noise_kappa` > 0): clean labels in a
//! clean memory are left alone, a grossly corrupted step in a well-supported context is corrected
//! (to the clean action when memory is clean), nothing changes below `min_support`, the decision
//! does not depend on the order memory was filled, and the new settings are validated.

mod consensus_fixtures;

use consensus_fixtures::{case, clean, expert, memory_of, noisy, segment, track};
use consistency_core::testing::*;
use consistency_core::*;
use proptest::prelude::*;

fn config(k_steps: usize, min_support: usize, radius: f32, kappa: f32) -> FlatConsensus {
    FlatConsensus {
        k_steps,
        min_support,
        radius,
        noise_kappa: kappa,
        ..FlatConsensus::default()
    }
}

/// The consensus rule's support: every step it changes has `min_support` supporting steps.
fn support(rule: &ConsensusRule) -> Support {
    Support::Steps {
        min_support: rule.flat().min_support as u32,
    }
}

/// A deterministic pseudo-random value in [−1, 1) from a counter.
fn jitter(i: u64) -> f32 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Memory: clean copies of a track, plus clean segments elsewhere. A clean candidate on the
    /// track is kept unchanged, whatever κ and the assumed demo variance.
    #[test]
    fn clean_candidate_in_clean_memory_is_kept(
        states in track(2..=8),
        copies in 8usize..12,
        others in prop::collection::vec(track(2..=8), 0..6),
        kappa in 0.5f32..8.0,
        demo_var in prop::sample::select(vec![0.0f32, 0.01, 0.09]),
        min_weight in 0.0f32..0.9,
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let mut segs: Vec<Segment> = (0..copies).map(|i| segment(&states, clean(&states), i as u64)).collect();
        segs.extend(others.iter().enumerate().map(|(i, o)| segment(o, clean(o), 100 + i as u64)));
        let rule = ConsensusRule::from_flat(FlatConsensus {
            noise_demo_var: demo_var,
            noise_min_weight: min_weight,
            ..config(8, 5, 1.5, kappa)
        })
        .unwrap();
        let c = case(&segs, segment(&states, clean(&states), 999), &enc);
        let d = check_clean_kept(&rule, &c)?;
        prop_assert!(d.evidence().step_weights.iter().all(|&w| w == 0.0));
        check_decision(&rule, &c, support(&rule))?;
    }

    /// The same clean memory; one step of the candidate is moved by ≥ 0.5: exactly that step is
    /// corrected, to the clean action (a clean memory explains no residual, so w = 1).
    #[test]
    fn one_corrupted_step_is_exactly_the_step_corrected(
        states in track(2..=8),
        copies in 8usize..12,
        step in any::<prop::sample::Index>(),
        push in (0.5f32..1.5, 0.0f32..std::f32::consts::TAU),
        kappa in 0.5f32..8.0,
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let segs: Vec<Segment> = (0..copies).map(|i| segment(&states, clean(&states), i as u64)).collect();
        let rule = ConsensusRule::from_flat(config(8, 5, 1.5, kappa)).unwrap();
        let l = states.len() / 2;
        let t = step.index(l);
        let mut actions = clean(&states);
        actions[2 * t] += push.0 * push.1.cos();
        actions[2 * t + 1] += push.0 * push.1.sin();
        let n = noisy(&segs, segment(&states, actions, 999), segment(&states, clean(&states), 999), &[t], &enc);
        check_decision(&rule, &n.case, support(&rule))?;
        let d = check_clean_steps_kept(&rule, &n)?;
        match &d {
            Decision::Correct { steps, replacement, evidence } => {
                prop_assert_eq!(steps, &vec![t]);
                let want = expert(&states[2 * t..2 * t + 2]);
                prop_assert!((replacement[0] - want[0]).abs() < 1e-5 && (replacement[1] - want[1]).abs() < 1e-5,
                    "{:?} vs {:?}", replacement, want);
                prop_assert_eq!(evidence.step_weights.len(), l);
                prop_assert_eq!(evidence.step_expected.len(), l);
            }
            other => prop_assert!(false, "expected Correct, got {:?}", other),
        }
    }

    /// A noisy memory (labels jittered by up to ±`amp`): a step pushed far beyond the jitter is
    /// corrected, shrunk part of the way or all the way to its consensus (w in [min weight, 1]);
    /// no other step moves further than the jitter explains.
    #[test]
    fn a_gross_error_in_a_noisy_memory_is_shrunk_towards_the_consensus(
        states in track(2..=8),
        copies in 12usize..16,
        step in any::<prop::sample::Index>(),
        amp in 0.01f32..0.1,
        seed in any::<u32>(),
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let segs: Vec<Segment> = (0..copies)
            .map(|i| {
                let a: Vec<f32> = clean(&states)
                    .iter()
                    .enumerate()
                    .map(|(j, v)| v + amp * jitter(u64::from(seed) * 4096 + (i * 64 + j) as u64))
                    .collect();
                segment(&states, a, i as u64)
            })
            .collect();
        let rule = ConsensusRule::from_flat(config(16, 5, 1.5, 2.0)).unwrap();
        let l = states.len() / 2;
        let t = step.index(l);
        let mut actions = clean(&states);
        actions[2 * t] += 2.0;
        let d = check_decision(&rule, &case(&segs, segment(&states, actions.clone(), 999), &enc), support(&rule))?;
        let Decision::Correct { steps, replacement, evidence } = &d else {
            return Err(TestCaseError::fail(format!("expected Correct, got {d:?}")));
        };
        prop_assert!(steps.contains(&t), "{:?}", d);
        let k = steps.iter().position(|&s| s == t).unwrap();
        let w = evidence.step_weights[t];
        prop_assert!((0.5..=1.0).contains(&w), "{}", w);
        let c = &evidence.consensus[2 * t..2 * t + 2];
        for dim in 0..2 {
            let want = actions[2 * t + dim] + w * (c[dim] - actions[2 * t + dim]);
            prop_assert!((replacement[2 * k + dim] - want).abs() < 1e-5);
        }
        // The corrected label is far closer to the clean action than the corrupted one.
        let clean_t = expert(&states[2 * t..2 * t + 2]);
        let err = (replacement[2 * k] - clean_t[0]).hypot(replacement[2 * k + 1] - clean_t[1]);
        prop_assert!(err < 1.0, "{}", err);
    }

    /// Fewer than `min_support` supporting steps: whatever the candidate's actions, nothing changes.
    #[test]
    fn below_min_support_nothing_changes(
        states in track(2..=8),
        copies in 0usize..5,
        actions in prop::collection::vec(-1.0f32..1.0, 16),
        others in prop::collection::vec(track(2..=8), 1..6),
        kappa in 0.5f32..8.0,
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let mut segs: Vec<Segment> = (0..copies).map(|i| segment(&states, clean(&states), i as u64)).collect();
        segs.extend(others.iter().enumerate().map(|(i, o)| {
            let far: Vec<f32> = o.iter().map(|v| v + 10.0).collect();
            segment(&far, clean(&far), 100 + i as u64)
        }));
        let rule = ConsensusRule::from_flat(config(8, 5, 0.01, kappa)).unwrap();
        let l = states.len() / 2;
        let c = case(&segs, segment(&states, actions[..2 * l].to_vec(), 999), &enc);
        check_unsupported_kept(&rule, &c)?;
        check_decision(&rule, &c, support(&rule))?;
    }

    /// The same stored segments inserted in two orders give the same decision (outcome, steps,
    /// actions, every field of the evidence).
    #[test]
    fn decision_does_not_depend_on_insertion_order(
        entries in prop::collection::vec((track(2..=6), prop::collection::vec(-1.0f32..1.0, 12)), 1..40),
        cand_states in track(2..=6),
        cand_actions in prop::collection::vec(-1.0f32..1.0, 12),
        perm_seed in any::<u64>(),
        kappa in 0.5f32..8.0,
        demo_var in prop::sample::select(vec![0.0f32, 0.05]),
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let segs: Vec<Segment> = entries
            .iter()
            .enumerate()
            .map(|(i, (s, a))| segment(s, a[..s.len()].to_vec(), i as u64))
            .collect();
        let rule = ConsensusRule::from_flat(FlatConsensus {
            noise_demo_var: demo_var,
            ..config(6, 3, 0.8, kappa)
        })
        .unwrap();
        let c = case(&segs, segment(&cand_states, cand_actions[..cand_states.len()].to_vec(), 999), &enc);
        prop_assume!(!c.has_similarity_ties()?);
        check_insertion_order(&rule, &c, perm_seed)?;
        check_decision(&rule, &c, support(&rule))?;
    }

    /// The noise-aware mode never substitutes or discards a block, and never moves a label past
    /// its consensus.
    #[test]
    fn outcomes_are_keep_or_a_shrinkage(
        entries in prop::collection::vec((track(2..=6), prop::collection::vec(-1.0f32..1.0, 12)), 1..40),
        cand_states in track(2..=6),
        cand_actions in prop::collection::vec(-1.0f32..1.0, 12),
        kappa in 0.5f32..8.0,
    ) {
        let enc = ContextEncoder::new(2, 1.4).unwrap();
        let segs: Vec<Segment> = entries
            .iter()
            .enumerate()
            .map(|(i, (s, a))| segment(s, a[..s.len()].to_vec(), i as u64))
            .collect();
        let rule = ConsensusRule::from_flat(config(8, 3, 1.0, kappa)).unwrap();
        let cand = segment(&cand_states, cand_actions[..cand_states.len()].to_vec(), 999);
        let d = check_decision(&rule, &case(&segs, cand.clone(), &enc), support(&rule))?;
        match &d {
            Decision::Keep { .. } => {}
            Decision::Correct { steps, replacement, evidence } => {
                for (k, &t) in steps.iter().enumerate() {
                    let w = evidence.step_weights[t];
                    prop_assert!(w >= rule.flat().noise_min_weight && w <= 1.0);
                    for dim in 0..2 {
                        let (a, c) = (cand.action(t)[dim], evidence.consensus[2 * t + dim]);
                        let r = replacement[2 * k + dim];
                        prop_assert!(r >= a.min(c) - 1e-6 && r <= a.max(c) + 1e-6);
                    }
                }
            }
            other => prop_assert!(false, "unexpected {:?}", other),
        }
    }
}

/// Neighbours split between two actions (a decisive step some demos take one step earlier): the
/// spread is large, so a label at either mode is left alone.
#[test]
fn a_split_context_is_left_alone() {
    let states: Vec<f32> = vec![0.0, 0.0, 0.02, 0.0, 0.04, 0.0, 0.06, 0.0];
    let enc = ContextEncoder::new(2, 1.4).unwrap();
    let open = vec![1.0; 8];
    let mut closed = open.clone();
    closed[4] = -1.0;
    closed[5] = -1.0;
    let mut segs: Vec<Segment> = (0..7).map(|i| segment(&states, open.clone(), i)).collect();
    segs.extend((0..5).map(|i| segment(&states, closed.clone(), 10 + i)));
    let memory = memory_of(&segs, &enc);
    let cand = segment(&states, closed.clone(), 999);
    let z = enc.encode(&cand).unwrap();
    let rule = ConsensusRule::from_flat(config(16, 5, 1.5, 2.0)).unwrap();
    let d = rule.decide(&cand, &z, &memory).unwrap();
    assert_eq!(d.kind(), DecisionKind::Keep, "{d:?}");
    // The default rule corrects the minority's label to the majority's.
    let plain = ConsensusRule::from_flat(config(16, 5, 1.5, 0.0)).unwrap();
    assert_eq!(
        plain.decide(&cand, &z, &memory).unwrap().kind(),
        DecisionKind::Correct
    );
}

#[test]
fn the_new_settings_are_validated() {
    for bad in [
        FlatConsensus {
            noise_kappa: -1.0,
            ..FlatConsensus::default()
        },
        FlatConsensus {
            noise_kappa: f32::NAN,
            ..FlatConsensus::default()
        },
        FlatConsensus {
            noise_kappa: f32::INFINITY,
            ..FlatConsensus::default()
        },
        FlatConsensus {
            noise_min_weight: 1.0,
            ..FlatConsensus::default()
        },
        FlatConsensus {
            noise_min_weight: -0.1,
            ..FlatConsensus::default()
        },
        FlatConsensus {
            noise_min_weight: f32::NAN,
            ..FlatConsensus::default()
        },
        FlatConsensus {
            noise_demo_var: -0.01,
            ..FlatConsensus::default()
        },
        FlatConsensus {
            noise_demo_var: f32::NAN,
            ..FlatConsensus::default()
        },
    ] {
        assert!(
            matches!(
                ConsensusRule::from_flat(bad),
                Err(Error::InvalidConfig { .. })
            ),
            "{bad:?}"
        );
    }
    assert!(ConsensusRule::from_flat(config(16, 5, 1.5, 3.0)).is_ok());
}

/// The estimate of the memory's label noise from cross-episode pairs at nearly the same context.
#[test]
fn label_noise_is_estimated_from_close_pairs_of_different_episodes() {
    let states: Vec<f32> = (0..16).map(|i| (i as f32 * 0.37).sin()).collect();
    let sigma = 0.2f32;
    // Uniform jitter of amplitude a has variance a²/3.
    let amp = sigma * 3f32.sqrt();
    let segs: Vec<Segment> = (0..40u64)
        .map(|e| {
            let a: Vec<f32> = clean(&states)
                .iter()
                .enumerate()
                .map(|(j, v)| v + amp * jitter(e * 1000 + j as u64))
                .collect();
            segment(&states, a, e)
        })
        .collect();
    let est = estimate_label_noise(&segs, 0.01).unwrap().unwrap();
    assert!(
        (est.var - sigma * sigma).abs() < 0.2 * sigma * sigma,
        "{est:?}"
    );
    assert_eq!(est.pairs, 40 * 39 / 2 * 8);
    // One episode only: no pair.
    assert_eq!(estimate_label_noise(&segs[..1], 0.01).unwrap(), None);
    assert_eq!(
        estimate_label_noise(std::iter::empty::<&Segment>(), 0.01).unwrap(),
        None
    );
    assert!(matches!(
        estimate_label_noise(&segs, 0.0),
        Err(Error::InvalidConfig { .. })
    ));
}

/// The block gate keeps a block whose residuals the bias explains, and the tally adds up the
/// evidence of noise-aware decisions only.
#[test]
fn the_gate_keeps_explained_blocks_and_the_tally_adds_evidence() {
    let states: Vec<f32> = vec![0.0, 0.0, 0.02, 0.0, 0.04, 0.0, 0.06, 0.0];
    let enc = ContextEncoder::new(2, 1.4).unwrap();
    // Memory labels spread ±0.1 around the clean action.
    let segs: Vec<Segment> = (0..12u64)
        .map(|e| {
            let a: Vec<f32> = clean(&states)
                .iter()
                .enumerate()
                .map(|(j, v)| v + 0.1 * jitter(e * 100 + j as u64))
                .collect();
            segment(&states, a, e)
        })
        .collect();
    let memory = memory_of(&segs, &enc);
    let mut actions = clean(&states);
    actions[2] += 0.6; // one step well beyond the spread
    let cand = segment(&states, actions, 999);
    let z = enc.encode(&cand).unwrap();
    let open = ConsensusRule::from_flat(config(16, 5, 1.5, 2.0)).unwrap();
    let d = open.decide(&cand, &z, &memory).unwrap();
    assert_eq!(d.kind(), DecisionKind::Correct, "{d:?}");
    let e = d.evidence();
    let g2: f64 = e.step_gaps.iter().map(|&g| f64::from(g).powi(2)).sum();
    let v: f64 = e.step_expected.iter().map(|&v| f64::from(v)).sum();
    // A gate above the block's ratio keeps it; below, it is corrected as without a gate.
    let mut gated = open;
    gated
        .set_config(ConsensusConfig::from(FlatConsensus {
            noise_gate: (g2 / v * 1.01) as f32,
            ..*open.flat()
        }))
        .unwrap();
    let kept = gated.decide(&cand, &z, &memory).unwrap();
    assert_eq!(kept.kind(), DecisionKind::Keep, "{kept:?}");
    assert!(kept.evidence().step_weights.iter().all(|&w| w == 0.0));
    assert_eq!(kept.evidence().step_gaps, e.step_gaps);
    gated
        .set_config(ConsensusConfig::from(FlatConsensus {
            noise_gate: (g2 / v * 0.99) as f32,
            ..*open.flat()
        }))
        .unwrap();
    assert_eq!(gated.decide(&cand, &z, &memory).unwrap(), d);
    // A bad config is refused and the rule stays as it was.
    assert!(gated
        .set_config(ConsensusConfig::from(FlatConsensus {
            noise_gate: -1.0,
            ..*open.flat()
        }))
        .is_err());
    assert_eq!(gated.decide(&cand, &z, &memory).unwrap(), d);
    let mut tally = ResidualTally::default();
    assert_eq!(tally.ratio(), None);
    tally.observe(e);
    assert_eq!(tally.steps, 4);
    assert!((tally.ratio().unwrap() - g2 / v).abs() < 1e-9);
    // A default-mode decision carries no expected residuals: nothing is added.
    let plain = ConsensusRule::from_flat(config(16, 5, 1.5, 0.0)).unwrap();
    tally.observe(plain.decide(&cand, &z, &memory).unwrap().evidence());
    assert_eq!(tally.steps, 4);
}

/// Configs written before the noise-aware mode existed deserialise with it off.
#[cfg(feature = "serde")]
#[test]
fn old_configs_deserialise_with_the_mode_off() {
    let c: FlatConsensus = serde_json::from_str(r#"{"z": 5.0, "radius": 1.5}"#).unwrap();
    assert_eq!(c.noise_kappa, 0.0);
    assert_eq!(c.noise_gate, 0.0);
    assert_eq!(
        c,
        FlatConsensus {
            z: 5.0,
            ..FlatConsensus::default()
        }
    );
}
