//! Arbitrary (often invalid) inputs give structured errors, never panics.

mod common;

use consistency_core::*;
use proptest::prelude::*;

fn weird() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => -2.0f32..2.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(0.0f32),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn segment_construction_never_panics(
        states in prop::collection::vec(weird(), 0..20), s in 0usize..4,
        actions in prop::collection::vec(weird(), 0..20), a in 0usize..4,
        rewards in prop::collection::vec(weird(), 0..6),
    ) {
        let all_finite = states.iter().chain(&actions).chain(&rewards).all(|v| v.is_finite());
        let shape_ok = !rewards.is_empty() && s > 0 && a > 0 && states.len() == rewards.len() * s && actions.len() == rewards.len() * a;
        let r = Segment::new(states.clone(), s, actions.clone(), a, rewards.clone(), Origin::default());
        prop_assert_eq!(r.is_ok(), all_finite && shape_ok, "{:?}", r);
        let flags = vec![true; rewards.len()];
        let e = Episode::new(0, states, s, actions, a, rewards, flags);
        prop_assert_eq!(e.is_ok(), all_finite && shape_ok);
    }

    #[test]
    fn from_rows_rejects_ragged_rows(rows in prop::collection::vec(prop::collection::vec(-1.0f32..1.0, 0..4), 0..6)) {
        let n = rows.len();
        let r = Segment::from_rows(&rows, &vec![vec![0.0]; n], &vec![0.0; n], Origin::default());
        let ok = n > 0 && rows.iter().all(|x| x.len() == rows[0].len()) && !rows[0].is_empty();
        prop_assert_eq!(r.is_ok(), ok);
    }

    #[test]
    fn filter_never_panics_and_admits_only_expert_steps(
        flags in prop::collection::vec(any::<bool>(), 1..40), acts in prop::collection::vec(weird(), 40),
        l in 1usize..6, requery in prop_oneof![Just(RequeryPolicy::Substitute), Just(RequeryPolicy::AskExpert), Just(RequeryPolicy::Drop)],
    ) {
        let t = flags.len();
        let states: Vec<f32> = (0..t).flat_map(|i| [i as f32 / 10.0, 1.0]).collect();
        let actions: Vec<f32> = acts[..t].to_vec();
        let ep = Episode::new(1, states.clone(), 2, actions.clone(), 1, vec![0.0; t], flags.clone());
        if actions.iter().any(|v| !v.is_finite()) {
            prop_assert!(ep.is_err());
            return Ok(());
        }
        let ep = ep.unwrap();
        let rule = ConsistencyRule::new(ConsistencyConfig { tau_sim: 0.95, tau_a: 0.3, tau_frac: 0.5, k: 3, rho: 0.25, tau_r: None }).unwrap();
        let mut f = ConsistencyFilter::new(MeanPoolEncoder::new(2, 1), CosineMemory::new(3).unwrap(), rule, FilterConfig { segment_len: l, requery }).unwrap();
        let demo = Episode::demonstration(0, states, 2, vec![0.2; t], 1, vec![0.0; t]).unwrap();
        f.seed_demo(&demo).unwrap();
        let mut oracle = |seg: &Segment, _p: &[f32]| Some(vec![0.2; seg.len()]);
        let out = f.filter_episode(&ep, &mut oracle).unwrap();
        prop_assert!(out.admitted.iter().all(|s| flags[s.index]));
        // One report per candidate: every expert run cut into pieces of L..2L-1 steps.
        let blocks = ep.expert_segments(l);
        prop_assert!(blocks.iter().all(|&(_, n)| n < l || n < 2 * l));
        prop_assert_eq!(out.blocks.len(), blocks.len());
        let st = out.stats;
        prop_assert_eq!((st.kept + st.corrected + st.requeried + st.discarded + st.passed_through) as usize, blocks.len());
        prop_assert_eq!(st.steps_changed as usize, out.admitted.iter().filter(|s| s.changed).count());
        // Indices are strictly increasing and unique.
        prop_assert!(out.admitted.windows(2).all(|w| w[0].index < w[1].index));
    }
}

#[test]
fn specific_segment_errors_are_structured() {
    let o = Origin::default();
    assert_eq!(
        Segment::new(vec![], 1, vec![], 1, vec![], o),
        Err(Error::Empty { what: "segment" })
    );
    assert_eq!(
        Segment::new(vec![0.0], 0, vec![0.0], 1, vec![0.0], o),
        Err(Error::ZeroDim { what: "state_dim" })
    );
    assert_eq!(
        Segment::new(vec![0.0; 3], 2, vec![0.0], 1, vec![0.0], o),
        Err(Error::LengthMismatch {
            what: "states",
            expected: 2,
            got: 3
        })
    );
    assert_eq!(
        Segment::new(vec![0.0], 1, vec![f32::NAN], 1, vec![0.0], o),
        Err(Error::NonFinite {
            what: "actions",
            index: 0
        })
    );
    assert!(matches!(
        Segment::from_rows(
            &[vec![0.0], vec![0.0, 1.0]],
            &[vec![0.0], vec![0.0]],
            &[0.0, 0.0],
            o
        ),
        Err(Error::RaggedRows { row: 1, .. })
    ));
    assert!(matches!(
        Episode::new(
            0,
            vec![0.0; 2],
            1,
            vec![0.0; 2],
            1,
            vec![0.0; 2],
            vec![true]
        ),
        Err(Error::LengthMismatch {
            what: "expert flags",
            ..
        })
    ));
    let ep = Episode::demonstration(0, vec![0.0; 3], 1, vec![0.0; 3], 1, vec![0.0; 3]).unwrap();
    assert!(ep.segment(2, 2, Source::Online).is_err() && ep.segment(0, 0, Source::Online).is_err());
    assert!(ep.segment(usize::MAX, 2, Source::Online).is_err());
}

#[test]
fn a_misbehaving_oracle_is_an_error() {
    let rule = ConsistencyRule::new(ConsistencyConfig {
        tau_sim: 0.5,
        tau_a: 0.1,
        tau_frac: 1.0,
        k: 1,
        rho: 0.0,
        tau_r: None,
    })
    .unwrap();
    let cfg = FilterConfig {
        segment_len: 4,
        requery: RequeryPolicy::AskExpert,
    };
    let mut f = ConsistencyFilter::new(
        MeanPoolEncoder::new(1, 1).with_bias(1.0).unwrap(),
        CosineMemory::new(3).unwrap(),
        rule,
        cfg,
    )
    .unwrap();
    f.seed_demo(
        &Episode::demonstration(
            0,
            vec![0.0; 4],
            1,
            vec![0.0, 0.5, 0.0, 0.5],
            1,
            vec![0.0; 4],
        )
        .unwrap(),
    )
    .unwrap();
    let ep = Episode::new(
        1,
        vec![0.0; 4],
        1,
        vec![0.5, 0.0, 0.5, 0.0],
        1,
        vec![0.0; 4],
        vec![true; 4],
    )
    .unwrap();
    let mut short = |_: &Segment, _: &[f32]| Some(vec![0.0; 3]);
    assert!(matches!(
        f.filter_episode(&ep, &mut short),
        Err(Error::BadRequery {
            expected: 4,
            got: 3
        })
    ));
    let mut nan = |_: &Segment, _: &[f32]| Some(vec![0.0, 0.0, f32::NAN, 0.0]);
    let err = f.filter_episode(&ep, &mut nan).unwrap_err();
    assert!(
        matches!(
            err,
            Error::NonFiniteRequery {
                step: 2,
                dim: 0,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("non-finite value (NaN)"), "{err}");
    let mut good = |_: &Segment, _: &[f32]| Some(vec![0.25; 4]);
    let out = f.filter_episode(&ep, &mut good).unwrap();
    assert_eq!(
        (out.stats.requeried, out.stats.requery_expert_steps),
        (1, 4)
    );
    assert!(out.admitted.iter().all(|s| s.action == [0.25]));
}

#[test]
fn a_rewards_length_mismatch_names_the_rewards() {
    let err = Segment::from_rows(
        &[vec![0.0], vec![0.0]],
        &[vec![1.0], vec![1.0]],
        &[0.0],
        Origin::default(),
    );
    assert_eq!(
        err,
        Err(Error::LengthMismatch {
            what: "rewards",
            expected: 2,
            got: 1
        })
    );
}

#[test]
fn the_correction_budget_reads_rho_as_a_decimal() {
    // ρ 0.7 at L 10 allows 7 corrected steps (not 6: 0.7 is 0.699999988 in f32).
    let seg = |acts: &[f32]| {
        Segment::from_rows(
            &vec![vec![0.0]; acts.len()],
            &acts.iter().map(|&a| vec![a]).collect::<Vec<_>>(),
            &vec![0.0; acts.len()],
            Origin::default(),
        )
        .unwrap()
    };
    let mut memory = CosineMemory::new(2).unwrap();
    memory.insert(seg(&[0.0; 10]), &[1.0, 0.0]).unwrap();
    let rule = ConsistencyRule::new(ConsistencyConfig {
        tau_sim: 0.9,
        tau_a: 0.3,
        tau_frac: 0.5,
        k: 5,
        rho: 0.7,
        tau_r: None,
    })
    .unwrap();
    // 7 outliers of 1.0 among 10 steps; the mean gap 0.7 conflicts, so use a mean-neutral pattern.
    let acts = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 0.5, 0.0, 0.0, 0.0];
    let d = rule.decide(&seg(&acts), &[1.0, 0.0], &memory).unwrap();
    assert_eq!(d.kind(), DecisionKind::Correct, "{d:?}");
    if let Decision::Correct { steps, .. } = d {
        assert_eq!(steps.len(), 7);
    }
}
