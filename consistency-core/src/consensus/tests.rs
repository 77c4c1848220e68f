use super::stats::median;
use super::*;
use crate::decision::DecisionKind;
use crate::memory::CosineMemory;
use crate::segment::{Admission, Origin};
use proptest::prelude::*;

/// Values on a coarse grid (many exact ties in distances, labels and medians) or continuous.
fn value(coarse: bool) -> BoxedStrategy<f32> {
    if coarse {
        (-3i32..=3).prop_map(|v| v as f32 * 0.5).boxed()
    } else {
        (-2.0f32..2.0).boxed()
    }
}

/// A segment of `len` steps with 2-D states, `a`-D actions and `c`-D contexts.
fn segment(len: usize, a: usize, c: usize, coarse: bool) -> BoxedStrategy<Segment> {
    (
        prop::collection::vec(value(coarse), len * a),
        prop::collection::vec(value(coarse), len * c),
        prop::collection::vec(-1.0f32..0.0, len),
        0usize..6,
    )
        .prop_map(move |(actions, contexts, rewards, adm)| {
            let admission = [
                Admission::Unfiltered,
                Admission::Kept,
                Admission::Corrected,
                Admission::Substituted,
                Admission::Relabelled,
                Admission::Kept,
            ][adm];
            Segment::new(
                vec![0.25; len * 2],
                2,
                actions,
                a,
                rewards,
                Origin::default(),
            )
            .and_then(|s| s.with_contexts(contexts, c))
            .expect("valid by construction")
            .with_admission(admission)
        })
        .boxed()
}

/// An embedding of dimension 3, from a few directions (similarity ties) or continuous.
fn embedding(coarse: bool) -> BoxedStrategy<Vec<f32>> {
    if coarse {
        prop::sample::select(vec![
            vec![1.0, 0.0, 0.0],
            vec![1.0, 1.0, 0.0],
            vec![0.0, 1.0, 1.0],
            vec![2.0, 0.0, 0.0],
        ])
        .boxed()
    } else {
        prop::collection::vec(0.1f32..1.0, 3).boxed()
    }
}

fn config() -> impl Strategy<Value = FlatConsensus> {
    (
        (1usize..12, prop::sample::select(vec![-1.0f32, 0.0, 0.5])),
        (
            1usize..24,
            0usize..24,
            prop::sample::select(vec![0.3f32, 0.75, 1.5, 100.0]),
        ),
        (0.5f32..4.0, prop::sample::select(vec![0.0f32, 0.05, 0.3])),
        prop::option::of(0.05f32..1.0),
        (0.1f32..=1.0, 1usize..6, 0usize..4),
        prop::option::of(prop::sample::select(vec![0.0f32, 0.01, 0.5])),
        // Dimension 0 exists in every generated case (1-6 action dimensions).
        prop::sample::select(vec![false, false, false, true]),
    )
        .prop_map(
            |(
                (k_segments, tau_sim),
                (k_steps, ms, radius),
                (z, tau_floor),
                tau_a,
                (chunk_frac, chunk_support, min_agree),
                ridge,
                exempt,
            )| {
                FlatConsensus {
                    k_segments,
                    tau_sim,
                    k_steps,
                    radius,
                    min_support: 1 + ms % k_steps,
                    z,
                    tau_floor,
                    tau_a,
                    chunk_frac,
                    chunk_support,
                    min_agree,
                    ridge,
                    exempt_dims: if exempt {
                        ActionDims(1)
                    } else {
                        ActionDims::none()
                    },
                    ..FlatConsensus::default()
                }
            },
        )
}

/// `seg` with only the action dimensions outside `exempt`.
fn projected(seg: &Segment, exempt: ActionDims) -> Segment {
    let a = seg.action_dim();
    let actions = seg
        .actions()
        .chunks_exact(a)
        .flat_map(|row| {
            row.iter()
                .enumerate()
                .filter(|&(d, _)| !exempt.contains(d))
                .map(|(_, &v)| v)
        })
        .collect();
    Segment::new(
        seg.states().to_vec(),
        seg.state_dim(),
        actions,
        exempt.tested(a),
        seg.rewards().to_vec(),
        seg.origin(),
    )
    .and_then(|s| s.with_contexts(seg.contexts().to_vec(), seg.context_dim()))
    .expect("a projection of a valid segment")
    .with_admission(seg.admission())
}

/// Rows of `full` (rows of `a` values) outside `exempt`, and whether its exempt values equal
/// those of `label` (rows of the candidate's actions, one per row of `full`).
fn split_rows(full: &[f32], a: usize, exempt: ActionDims, label: &[f32]) -> (Vec<f32>, bool) {
    let mut tested = Vec::new();
    let mut kept = true;
    for (row, lab) in full.chunks_exact(a).zip(label.chunks_exact(a)) {
        for d in 0..a {
            if exempt.contains(d) {
                kept &= row[d].to_bits() == lab[d].to_bits();
            } else {
                tested.push(row[d]);
            }
        }
    }
    (tested, kept)
}

/// Stored (segment, embedding) entries, a candidate and its embedding.
type Case = (Vec<(Segment, Vec<f32>)>, Segment, Vec<f32>);

/// A memory of 0–40 segments (1–6 steps, `a`-D actions, `c`-D contexts) and a candidate.
fn case() -> impl Strategy<Value = Case> {
    (1usize..7, 1usize..4, any::<bool>()).prop_flat_map(|(a, c, coarse)| {
        (
            prop::collection::vec(
                (1usize..7)
                    .prop_flat_map(move |len| (segment(len, a, c, coarse), embedding(coarse))),
                0..40,
            ),
            (1usize..9).prop_flat_map(move |len| segment(len, a, c, coarse)),
            embedding(coarse),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    /// The optimised rule decides exactly as the straightforward one: same outcome, evidence and
    /// corrected actions, bit for bit.
    #[test]
    fn decisions_equal_the_reference_implementation(
        (entries, cand, z) in case(),
        cfg in config(),
    ) {
        let mut memory = CosineMemory::new(3).unwrap();
        for (s, e) in &entries {
            memory.insert(s.clone(), e).unwrap();
        }
        let rule = ConsensusRule::from_flat(cfg).unwrap();
        let got = rule.decide(&cand, &z, &memory);
        let want = reference::decide(&rule, &cand, &z, &memory);
        prop_assert_eq!(format!("{got:?}"), format!("{want:?}"));
        prop_assert_eq!(got, want);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1500))]

    /// Exempting action dimensions decides exactly as the same rule on actions without those
    /// dimensions, bit for bit (outcome, steps, support, gaps, thresholds, expected residuals,
    /// weights, neighbours' gaps), and every exempt value of the consensus, the corrections
    /// and the proposal is the candidate's own: in both modes, with either consensus kind.
    #[test]
    fn exempt_dimensions_decide_as_if_the_actions_lacked_them(
        ((entries, cand, z), mask) in (2usize..7, 1usize..4, any::<bool>())
            .prop_flat_map(|(a, c, coarse)| {
                (
                    (
                        prop::collection::vec(
                            (1usize..7).prop_flat_map(move |len| {
                                (segment(len, a, c, coarse), embedding(coarse))
                            }),
                            0..40,
                        ),
                        (1usize..9).prop_flat_map(move |len| segment(len, a, c, coarse)),
                        embedding(coarse),
                    ),
                    // A proper, non-empty subset of the a dimensions.
                    1u64..(1 << a) - 1,
                )
            }),
        cfg in config(),
        noise in prop::option::of((0.5f32..3.0, 0.0f32..0.2, prop::sample::select(vec![0.0f32, 2.0]))),
    ) {
        let exempt = ActionDims(mask);
        let mut cfg = FlatConsensus { exempt_dims: ActionDims::none(), ..cfg };
        if let Some((kappa, demo_var, gate)) = noise {
            cfg.noise_kappa = kappa;
            cfg.noise_demo_var = demo_var;
            cfg.noise_gate = gate;
        }
        let (mut full, mut proj) = (CosineMemory::new(3).unwrap(), CosineMemory::new(3).unwrap());
        for (s, e) in &entries {
            full.insert(s.clone(), e).unwrap();
            proj.insert(projected(s, exempt), e).unwrap();
        }
        let a = cand.action_dim();
        let with = ConsensusRule::from_flat(FlatConsensus { exempt_dims: exempt, ..cfg })
            .unwrap()
            .decide(&cand, &z, &full)
            .unwrap();
        let without = ConsensusRule::from_flat(cfg)
            .unwrap()
            .decide(&projected(&cand, exempt), &z, &proj)
            .unwrap();
        prop_assert_eq!(with.kind(), without.kind());
        let (ew, eo) = (with.evidence(), without.evidence());
        prop_assert_eq!(&ew.step_support, &eo.step_support);
        prop_assert_eq!(&ew.step_gaps, &eo.step_gaps);
        prop_assert_eq!(&ew.step_thresholds, &eo.step_thresholds);
        prop_assert_eq!(&ew.step_expected, &eo.step_expected);
        prop_assert_eq!(&ew.step_weights, &eo.step_weights);
        prop_assert_eq!(&ew.neighbours, &eo.neighbours);
        prop_assert_eq!(ew.conflict_fraction.to_bits(), eo.conflict_fraction.to_bits());
        let (cons, kept) = split_rows(&ew.consensus, a, exempt, cand.actions());
        prop_assert!(kept, "an exempt dimension's consensus is the label");
        prop_assert_eq!(&cons, &eo.consensus);
        match (&with, &without) {
            (
                Decision::Correct { steps, replacement, .. },
                Decision::Correct { steps: s2, replacement: r2, .. },
            ) => {
                prop_assert_eq!(steps, s2);
                let label: Vec<f32> =
                    steps.iter().flat_map(|&t| cand.action(t).iter().copied()).collect();
                let (rep, kept) = split_rows(replacement, a, exempt, &label);
                prop_assert!(kept, "a correction keeps the exempt values");
                prop_assert_eq!(&rep, r2);
            }
            (
                Decision::Requery { outliers, proposal, .. },
                Decision::Requery { outliers: o2, proposal: p2, .. },
            ) => {
                prop_assert_eq!(outliers, o2);
                let (prop_rows, kept) = split_rows(proposal, a, exempt, cand.actions());
                prop_assert!(kept, "a proposal keeps the exempt values");
                prop_assert_eq!(&prop_rows, p2);
            }
            _ => {}
        }
    }
}

/// An exempt dimension the candidate lacks is an error, not a panic.
#[test]
fn an_exempt_dimension_beyond_the_action_is_an_error() {
    let seg = |a: usize| {
        Segment::new(
            vec![0.0; 4],
            2,
            vec![0.5; 2 * a],
            a,
            vec![0.0; 2],
            Origin::default(),
        )
        .and_then(|s| s.with_contexts(vec![0.0; 2], 1))
        .unwrap()
    };
    let rule = ConsensusRule::from_flat(FlatConsensus {
        exempt_dims: ActionDims::from_indices([2]).unwrap(),
        ..FlatConsensus::default()
    })
    .unwrap();
    // Against an empty memory too: the set is checked before anything is retrieved.
    let empty = CosineMemory::new(3).unwrap();
    let mut memory = CosineMemory::new(3).unwrap();
    for _ in 0..6 {
        memory.insert(seg(2), &[1.0, 0.0, 0.0]).unwrap();
    }
    for m in [&empty, &memory] {
        let err = rule.decide(&seg(2), &[1.0, 0.0, 0.0], m).unwrap_err();
        assert!(
            matches!(
                err,
                Error::InvalidConfig {
                    field: "exempt_dims",
                    ..
                }
            ),
            "{err:?}"
        );
    }
    let ok = ConsensusRule::from_flat(FlatConsensus {
        exempt_dims: ActionDims::from_indices([1]).unwrap(),
        ..FlatConsensus::default()
    })
    .unwrap();
    assert!(ok.decide(&seg(2), &[1.0, 0.0, 0.0], &memory).is_ok());
}

/// The generated cases reach every outcome, both consensus kinds and fits that fail, so the
/// comparison above covers every path.
#[test]
fn the_generated_cases_reach_every_path() {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let mut kinds = std::collections::BTreeMap::new();
    let mut paths = std::collections::BTreeMap::new();
    for _ in 0..3000 {
        let ((entries, cand, z), cfg) = (case(), config()).new_tree(&mut runner).unwrap().current();
        let mut memory = CosineMemory::new(3).unwrap();
        for (s, e) in &entries {
            memory.insert(s.clone(), e).unwrap();
        }
        let d = ConsensusRule::from_flat(cfg)
            .unwrap()
            .decide(&cand, &z, &memory)
            .unwrap();
        let support = d.evidence().step_support.iter().copied().max().unwrap_or(0);
        *kinds
            .entry((d.kind(), cfg.ridge.is_some(), support >= 4))
            .or_insert(0) += 1;
        // Median paths: the network (≤ 16 labels, one or two passes of 4 dimensions) and the
        // sort beyond.
        let wide = cand.action_dim() > LANES;
        *paths.entry((support > 16, wide)).or_insert(0) += usize::from(cfg.ridge.is_none());
    }
    for kind in [
        DecisionKind::Keep,
        DecisionKind::Correct,
        DecisionKind::Requery,
        DecisionKind::Discard,
    ] {
        for ridge in [false, true] {
            assert!(
                kinds.get(&(kind, ridge, true)).copied().unwrap_or(0) > 5,
                "{kinds:?}"
            );
        }
    }
    for path in [(false, false), (false, true), (true, false), (true, true)] {
        assert!(paths.get(&path).copied().unwrap_or(0) > 10, "{paths:?}");
    }
}

/// Even support counts and exact ties at the selection boundary, deterministically.
#[test]
fn ties_and_even_counts_equal_the_reference_implementation() {
    let seg = |acts: &[f32], ctx: &[f32]| {
        Segment::new(
            vec![0.0; acts.len()],
            1,
            acts.to_vec(),
            1,
            vec![0.0; acts.len()],
            Origin::default(),
        )
        .and_then(|s| s.with_contexts(ctx.to_vec(), 1))
        .unwrap()
    };
    let mut memory = CosineMemory::new(2).unwrap();
    for i in 0..12 {
        let a = [0.1 * (i % 4) as f32, 0.5, -0.5, 0.25];
        let x = [0.0, 1.0, -1.0, 1.0];
        memory.insert(seg(&a, &x), &[1.0, (i % 3) as f32]).unwrap();
    }
    let cand = seg(&[0.9, 0.5, 0.0, -0.7], &[0.0, 1.0, -1.0, 0.5]);
    for k_steps in 1..=14 {
        for min_support in 1..=k_steps {
            for ridge in [None, Some(0.0), Some(0.1)] {
                let cfg = FlatConsensus {
                    k_steps,
                    min_support,
                    ridge,
                    chunk_support: 1,
                    ..FlatConsensus::default()
                };
                let rule = ConsensusRule::from_flat(cfg).unwrap();
                let got = rule.decide(&cand, &[1.0, 0.5], &memory).unwrap();
                let want = reference::decide(&rule, &cand, &[1.0, 0.5], &memory).unwrap();
                assert_eq!(format!("{got:?}"), format!("{want:?}"), "{cfg:?}");
            }
        }
    }
}

#[test]
fn nearest_candidates_hold_the_n_nearest_in_radius_steps() {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut out = Vec::new();
    for len in [2usize, 15, 16, 17, 31, 32, 33, 100, 256, 257, 1000] {
        for n in [1usize, 2, 3, 8, 16, 17, 32] {
            for (spread, r2) in [(4u64, 2.0), (1 << 20, 1e5), (1 << 20, f64::INFINITY)] {
                let dist: Vec<f64> = (0..len)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        (x % spread) as f64
                    })
                    .collect();
                let inside: Vec<usize> = (0..len).filter(|&g| dist[g] <= r2).collect();
                if n >= inside.len() {
                    continue;
                }
                let mut sorted: Vec<f64> = inside.iter().map(|&g| dist[g]).collect();
                sorted.sort_by(f64::total_cmp);
                nearest_candidates(&dist, r2, n, &mut out);
                assert!(out.windows(2).all(|w| w[0] < w[1]), "ascending");
                assert!(out.iter().all(|&g| dist[g] <= r2), "in radius");
                // Every step at or below the n-th smallest in-radius distance is a candidate.
                for &g in &inside {
                    if dist[g] <= sorted[n - 1] {
                        assert!(out.contains(&g), "len {len} n {n}: step {g} missing");
                    }
                }
            }
        }
    }
}

#[test]
fn the_network_sorts_every_lane() {
    let network = sorting_network(NETWORK_ROWS);
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    for _ in 0..2000 {
        let mut rows = [[0i32; LANES]; NETWORK_ROWS];
        for row in rows.iter_mut() {
            for v in row.iter_mut() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *v = (x % 7) as i32 - 3
                    + if x.is_multiple_of(97) {
                        i32::MAX - 3
                    } else {
                        0
                    };
            }
        }
        let mut want = rows;
        kernel::sort_lanes(&mut rows, &network);
        for l in 0..LANES {
            let mut col: Vec<i32> = want.iter().map(|r| r[l]).collect();
            col.sort_unstable();
            for (r, &v) in col.iter().enumerate() {
                want[r][l] = v;
            }
        }
        assert_eq!(rows, want);
    }
}

#[test]
fn median_of_keys_equals_the_sorting_median() {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    for n in 1..80usize {
        for coarse in [true, false] {
            let v: Vec<f32> = (0..n)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    if coarse {
                        (x % 5) as f32 - 2.0
                    } else {
                        (x >> 40) as f32 / 1e6 - 8.0
                    }
                })
                .chain([-0.0f32, 0.0].into_iter().take(n % 3))
                .collect();
            let mut keys: Vec<i32> = v.iter().map(|&f| order_key(f)).collect();
            let mut sorted = v.clone();
            assert_eq!(
                median_of_keys(&mut keys).to_bits(),
                median(&mut sorted).to_bits(),
                "{v:?}"
            );
        }
    }
}

#[test]
fn the_fixed_network_is_the_constructed_one_and_sorts_alike() {
    let network = sorting_network(NETWORK_ROWS);
    assert_eq!(kernel::sort_rows_network(), network);
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    for _ in 0..2000 {
        let mut rows = [[0i32; LANES]; NETWORK_ROWS];
        for v in rows.iter_mut().flatten() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *v = match x % 4 {
                0 => i32::MAX,
                1 => (x >> 32) as i32,
                _ => (x % 5) as i32 - 2,
            };
        }
        let mut want = rows;
        kernel::sort_lanes(&mut want, &network);
        kernel::sort_rows(&mut rows);
        assert_eq!(rows, want);
    }
}
