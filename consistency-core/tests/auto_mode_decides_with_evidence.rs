//! Property tests of `auto` (`consistency_core::auto`): run in a learning-loop order (choose,
//! filter an episode, observe), on a smooth task whose clean expert is known,
//! - clean feedback alters at most 1% of the labels;
//! - every choice carries the evidence it was made from, and the evidence is consistent with the
//!   branch (the comparison it names holds for the statistics it carries);
//! - sparse gross errors are recognised (the gross-error branch) and leave the labels cleaner.

use consistency_core::auto::{AutoBranch, AutoChoice, AutoPolicy, AutoTally, TransitionBranch};
use consistency_core::*;
use proptest::prelude::*;

const LEN: usize = 40;

/// A deterministic pseudo-random value in [−1, 1) from a counter.
fn jitter(i: u64) -> f32 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

/// The clean expert of the task: a = (−x₁, 0.5 x₀) on states in [−1, 1]² (smooth, so a
/// neighbourhood's labels agree up to the context bias).
fn expert(s: &[f32]) -> [f32; 2] {
    [-s[1], 0.5 * s[0]]
}

/// Episode `id`'s states: a circle of radius 0.8, its phase and radius jittered by `id`.
fn states(id: u64) -> Vec<f32> {
    let (phase, r) = (jitter(id) * 3.0, 0.8 + 0.05 * jitter(id + 1000));
    (0..LEN)
        .flat_map(|t| {
            let a = phase + t as f32 * std::f32::consts::TAU / LEN as f32;
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

/// Episode `id` with clean labels, plus on a `gross` share of its steps an error of size 1 in
/// a pseudo-random direction; returns the episode, its clean labels and its labels.
fn episode(id: u64, gross: f32, demo: bool) -> (Episode, Vec<f32>, Vec<f32>) {
    let s = states(id);
    let clean: Vec<f32> = s.chunks(2).flat_map(expert).collect();
    let mut noisy = clean.clone();
    for t in 0..LEN {
        let k = id * 1000 + t as u64;
        if (jitter(k + 7) + 1.0) / 2.0 < gross {
            let a = jitter(k + 11) * std::f32::consts::PI;
            noisy[2 * t] += a.cos();
            noisy[2 * t + 1] += a.sin();
        }
    }
    let ep = if demo {
        Episode::demonstration(id, s.clone(), 2, noisy.clone(), 2, vec![0.0; LEN])
    } else {
        Episode::new(
            id,
            s.clone(),
            2,
            noisy.clone(),
            2,
            vec![0.0; LEN],
            vec![true; LEN],
        )
    }
    .and_then(|e| e.with_contexts(s, 2))
    .expect("valid episode");
    (ep, clean, noisy)
}

/// A run of `episodes` online episodes with `gross` errors after `demos` clean demos, in the
/// order a learning loop uses `auto`: choose, filter, observe. Returns every choice, the labels'
/// raw and admitted errors (Σ ‖label − clean‖ over admitted steps), the labels altered and
/// the labels seen.
fn run(
    demos: u64,
    episodes: u64,
    gross: f32,
    policy: AutoPolicy,
) -> (Vec<AutoChoice>, f64, f64, usize, usize) {
    let rule = ConsensusRule::new(policy.base).expect("valid base");
    let mut f = ConsistencyFilter::new(
        ContextEncoder::new(2, 1.4).expect("valid"),
        CosineMemory::new(3).expect("valid"),
        rule,
        FilterConfig {
            segment_len: 5,
            requery: RequeryPolicy::Substitute,
        },
    )
    .expect("valid filter");
    for d in 0..demos {
        f.seed_demo(&episode(d, 0.0, true).0).expect("seeded");
    }
    let mut tally = AutoTally::default();
    let (mut choices, mut raw, mut admitted, mut altered, mut seen) =
        (Vec::new(), 0f64, 0f64, 0usize, 0usize);
    for e in 0..episodes {
        let choice = policy.choose(&tally);
        f.rule_mut()
            .set_config(choice.config)
            .expect("valid choice");
        choices.push(choice);
        let (ep, clean, labels) = episode(10_000 + e, gross, false);
        let out = f.filter_episode(&ep, &mut NoOracle).expect("filtered");
        for b in &out.blocks {
            if let Some(d) = &b.decision {
                tally
                    .observe(&labels[b.start * 2..(b.start + b.len) * 2], d.evidence())
                    .expect("consistent evidence");
            }
        }
        seen += LEN;
        for t in 0..LEN {
            raw += l2(&labels[2 * t..2 * t + 2], &clean[2 * t..2 * t + 2]);
        }
        let kept: Vec<&AdmittedStep> = out.admitted.iter().collect();
        altered += LEN - kept.len() + kept.iter().filter(|s| s.changed).count();
        for s in kept {
            admitted += l2(&s.action, &clean[2 * s.index..2 * s.index + 2]);
        }
    }
    (choices, raw, admitted, altered, seen)
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The evidence a choice carries is consistent with its branch.
fn check_evidence(c: &AutoChoice, p: &AutoPolicy) {
    let s = c.stats;
    assert!(s.supported <= s.steps);
    assert!((0.0..=1.0).contains(&s.tail_share));
    assert!((s.tail_cut - p.tail_factor * s.median_residual).abs() <= 1e-6 * s.tail_cut.max(1.0));
    match c.branch {
        AutoBranch::Gathering { supported, needed } => {
            assert_eq!((supported, needed), (s.supported, p.min_supported));
            assert!(supported < needed);
            assert_eq!(c.config, p.base);
        }
        AutoBranch::NoTail {
            tail_share,
            threshold,
        } => {
            assert!(s.supported >= p.min_supported);
            assert_eq!((tail_share, threshold), (s.tail_share, p.tail_share));
            assert!(tail_share <= threshold);
            assert_eq!(c.config, p.base);
        }
        AutoBranch::BiasedReference { lag1, threshold } => {
            assert!(s.tail_share > p.tail_share);
            assert_eq!(Some(lag1), s.lag1);
            assert!(lag1 > threshold);
            assert_eq!(c.config, p.base);
        }
        AutoBranch::GrossErrors { tail_share, tau_a } => {
            assert!(s.supported >= p.min_supported);
            assert_eq!(tail_share, s.tail_share);
            assert!(tail_share > p.tail_share);
            assert!(s.lag1.is_none_or(|l| l <= p.max_lag1));
            assert_eq!(tau_a, s.tail_cut.max(p.min_tau_a));
            match c.config.test {
                consensus::Test::Fixed(t) => assert_eq!(t.tau_a, tau_a),
                other => panic!("gross-error branch with test {other:?}"),
            }
        }
        other => panic!("unknown branch {other:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// Clean feedback: at most 1% of the labels altered, whatever the thresholds of the table.
    #[test]
    fn clean_feedback_alters_at_most_one_percent(
        demos in 8u64..14,
        tail_share in 0.05f32..0.3,
        tail_factor in 2.0f32..5.0,
    ) {
        let p = AutoPolicy { tail_share, tail_factor, min_supported: 100, ..AutoPolicy::default() };
        let (choices, _, _, altered, seen) = run(demos, 12, 0.0, p);
        for c in &choices {
            check_evidence(c, &p);
        }
        prop_assert!(altered as f64 <= 0.01 * seen as f64, "altered {altered} of {seen}");
    }

    /// Sparse gross errors: the table takes the gross-error branch once it has the evidence, and
    /// the admitted labels are cleaner than the raw ones; every choice's evidence holds.
    #[test]
    fn sparse_gross_errors_are_recognised_and_cleaned(
        demos in 8u64..14,
        gross in 0.25f32..0.4,
    ) {
        let p = AutoPolicy { min_supported: 100, ..AutoPolicy::default() };
        let (choices, raw, admitted, _, _) = run(demos, 12, gross, p);
        for c in &choices {
            check_evidence(c, &p);
        }
        let first_gathers = matches!(choices[0].branch, AutoBranch::Gathering { .. });
        prop_assert!(first_gathers);
        let last = choices.last().map(|c| c.branch);
        let gross_last = matches!(last, Some(AutoBranch::GrossErrors { .. }));
        prop_assert!(gross_last, "last branch {:?}", last);
        prop_assert!(admitted < 0.7 * raw, "admitted {admitted} raw {raw}");
    }
}

#[test]
fn observe_refuses_actions_that_do_not_match_the_evidence() {
    let (ep, _, _) = episode(1, 0.0, false);
    let rule = ConsensusRule::new(consensus::ConsensusConfig::default()).expect("valid");
    let mut memory = CosineMemory::new(3).expect("valid");
    let enc = ContextEncoder::new(2, 1.4).expect("valid");
    for d in 0..10 {
        let demo = episode(d, 0.0, true).0;
        for w in 0..LEN / 5 {
            let seg = demo.segment(w * 5, 5, Source::Bootstrap).expect("valid");
            memory
                .insert(seg.clone(), &enc.encode(&seg).expect("encoded"))
                .expect("stored");
        }
    }
    let cand = ep.segment(0, 5, Source::Online).expect("valid");
    let d = rule
        .decide(&cand, &enc.encode(&cand).expect("encoded"), &memory)
        .expect("decided");
    let mut tally = AutoTally::default();
    assert!(tally.observe(&cand.actions()[..4], d.evidence()).is_err());
    tally
        .observe(cand.actions(), d.evidence())
        .expect("consistent");
    assert_eq!(tally.stats(3.0).steps, 5);
}

/// The transition check on residuals drawn like the harness's: the models' errors e_t (robot
/// steps) and the labels' residuals come from one distribution, symmetric about 0 (jitter ×
/// `scale`; the labels' `spread` times wider, as where a person takes over); a `share` of the
/// labels are recorded wrong and explain their transitions worse by `gap`.
fn transition_tally(
    n: usize,
    scale: f32,
    spread: f32,
    share: f32,
    gap: f32,
    salt: u64,
) -> AutoTally {
    let mut tally = AutoTally::default();
    let errors: Vec<f32> = (0..n).map(|i| jitter(salt + i as u64) * scale).collect();
    let residuals: Vec<f32> = (0..n)
        .map(|i| {
            let k = salt + 10_000 + i as u64;
            let base = jitter(k) * scale * spread;
            if (jitter(k + 7) + 1.0) / 2.0 < share {
                base + gap
            } else {
                base
            }
        })
        .collect();
    tally.observe_reference_errors(&errors);
    tally.observe_transitions(&residuals);
    tally
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Labels that explain their transitions as well as the executed actions do are never
    /// replaced; a share of wrongly recorded labels well above the excess threshold is recognised,
    /// and τ_h separates them (it lies between the clean residuals and the wrong ones); every
    /// branch carries the comparison that decided it.
    #[test]
    fn the_transition_check_tells_recorded_errors_from_the_models_error(
        scale in 0.01f32..1.0,
        spread in 1.0f32..8.0,
        share in 0.2f32..0.6,
        salt in 0u64..1_000_000,
    ) {
        let policy = AutoPolicy::default();
        let n = 2_000;
        // Labels explain their transitions as the executed actions do, even when the models'
        // errors there are `spread` times wider (the excess is symmetric about 0).
        let consistent = transition_tally(n, scale, spread, 0.0, 0.0, salt);
        let c = policy.choose(&consistent);
        prop_assert_eq!(c.transition_tau(), None);
        match c.transition {
            TransitionBranch::Consistent { excess, threshold } => {
                prop_assert!(excess <= threshold);
                let s = c.transition_stats.expect("stats");
                prop_assert!((s.excess() - excess).abs() < 1e-6);
            }
            other => prop_assert!(false, "expected consistent, got {:?}", other),
        }
        // Wrong records explain their transitions worse by 10x τ_h.
        let gap = 10.0 * scale * policy.transition_factor;
        let recorded = transition_tally(n, scale, 1.0, share, gap, salt);
        let c = policy.choose(&recorded);
        let tau = c.transition_tau().expect("inconsistent");
        prop_assert!(tau >= scale * 0.9 && tau < gap, "tau {} scale {} gap {}", tau, scale, gap);
        let s = c.transition_stats.expect("stats");
        prop_assert!(s.worse_share >= s.better_share);
        match c.transition {
            TransitionBranch::Inconsistent { excess, .. } => {
                prop_assert!(excess > policy.transition_excess);
                prop_assert!(excess > share - 0.1);
            }
            other => prop_assert!(false, "expected inconsistent, got {:?}", other),
        }
    }
}

/// Before `min_references` of each kind, the check waits; it ignores non-finite residuals; its
/// thresholds are validated.
#[test]
fn the_transition_check_waits_for_evidence_and_checks_its_thresholds() {
    let policy = AutoPolicy::default();
    let mut tally = AutoTally::default();
    assert!(matches!(
        policy.choose(&tally).transition,
        TransitionBranch::Unchecked {
            labels: 0,
            references: 0,
            ..
        }
    ));
    tally.observe_reference_errors(&vec![0.1; policy.min_references]);
    tally.observe_transitions(&[f32::NAN, f32::INFINITY]);
    tally.observe_transitions(&vec![5.0; policy.min_references - 1]);
    match policy.choose(&tally).transition {
        TransitionBranch::Unchecked {
            labels,
            references,
            needed,
        } => {
            assert_eq!(
                (labels, references, needed),
                (
                    policy.min_references - 1,
                    policy.min_references,
                    policy.min_references
                )
            );
        }
        other => panic!("expected unchecked, got {other:?}"),
    }
    tally.observe_transitions(&[5.0]);
    let c = policy.choose(&tally);
    // Replaced above the replace factor × the quantile of the models' errors (all 0.1 here).
    assert_eq!(
        c.transition_tau(),
        Some(policy.transition_replace_factor * 0.1)
    );
    let stats = c.transition_stats.expect("stats");
    assert_eq!(stats.tau, policy.transition_factor * 0.1);
    for bad in [
        AutoPolicy {
            min_references: 0,
            ..policy
        },
        AutoPolicy {
            transition_quantile: 1.0,
            ..policy
        },
        AutoPolicy {
            transition_factor: 0.5,
            ..policy
        },
        AutoPolicy {
            transition_excess: 1.0,
            ..policy
        },
        AutoPolicy {
            transition_replace_factor: policy.transition_factor * 2.0,
            ..policy
        },
    ] {
        assert!(bad.validate().is_err());
    }
}
