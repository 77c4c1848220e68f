//! The crate's examples run under `cargo test`, and what they print is what they claim. The
//! README's example is the file `examples/quickstart.rs`, verbatim.

#[allow(dead_code)]
#[path = "../examples/filter_dagger_episode.rs"]
mod filter_dagger_episode;

#[allow(dead_code)]
#[path = "../examples/inspect_evidence.rs"]
mod inspect_evidence;

mod quickstart {
    include!("../examples/quickstart.rs");

    #[test]
    fn quickstart_corrects_the_hesitant_label_and_stores_the_segment() {
        // The example asserts its own outcome (one corrected step, two stored segments).
        main().expect("the quickstart runs");
    }
}

use consistency_core::*;

#[test]
fn readme_example_is_the_quickstart_example_verbatim() {
    let readme = include_str!("../README.md");
    let example = include_str!("../examples/quickstart.rs");
    let block = format!("```rust\n{example}```\n");
    assert!(
        readme.contains(&block),
        "consistency-core/README.md must contain examples/quickstart.rs verbatim in a ```rust block"
    );
}

mod dagger {
    use super::filter_dagger_episode::*;

    #[test]
    fn consistency_rule_admits_far_cleaner_labels_than_admit_all() {
        let s = run(7, 60, NOISE).unwrap();
        let (all, cons) = (s.admit_all, s.consistency);
        assert_eq!(all.admitted, s.raw_labels, "AdmitAll keeps every label");
        assert_eq!(all.stats.kept, 60);
        assert!(
            cons.label_error < 0.5 * all.label_error,
            "filtered label error {} vs unfiltered {}",
            cons.label_error,
            all.label_error
        );
        assert!(cons.bad_labels * 3 < all.bad_labels, "{cons:?} vs {all:?}");
        // Each episode has one takeover of exactly one segment: every block is decided.
        let st = cons.stats;
        assert_eq!(st.passed_through, 0);
        assert_eq!(st.kept + st.corrected + st.requeried + st.discarded, 60);
        assert!(st.kept > 0 && st.corrected > 0 && st.requeried > 0 && st.discarded > 0);
        // The oracle always answers: requeried blocks are admitted, discarded ones are not.
        assert_eq!(st.requery_dropped, 0);
        assert_eq!(st.requery_expert_steps, st.requeried * SEGMENT_LEN as u64);
        assert_eq!(
            cons.admitted as u64,
            (60 - st.discarded) * SEGMENT_LEN as u64
        );
    }

    #[test]
    fn filtering_helps_for_every_seed() {
        for seed in 0..6 {
            let s = run(seed, 40, NOISE).unwrap();
            assert!(
                s.consistency.label_error < s.admit_all.label_error,
                "seed {seed}: {:?}",
                s
            );
        }
    }

    #[test]
    fn clean_expert_labels_pass_untouched() {
        let clean = Noise {
            wrong_way: 0.0,
            random_label: 0.0,
        };
        let s = run(3, 40, clean).unwrap();
        assert_eq!(s.admit_all.label_error, 0.0);
        // Every clean takeover is consistent with the demonstrations: the rule keeps all of them.
        assert_eq!(s.consistency.stats.kept, 40, "{:?}", s.consistency);
        assert_eq!(s.consistency, s.admit_all);
    }

    #[test]
    fn a_seed_fixes_the_run_and_the_summary_prints_both_rules() {
        let a = run(11, 30, NOISE).unwrap();
        assert_eq!(a, run(11, 30, NOISE).unwrap());
        let text = a.to_string();
        assert!(text.starts_with("30 episodes, 180 expert labels collected per rule\n"));
        for (name, arm) in [
            ("AdmitAll", a.admit_all),
            ("ConsistencyRule", a.consistency),
        ] {
            let line = text
                .lines()
                .find(|l| l.starts_with(name))
                .unwrap_or_else(|| panic!("no line for {name} in\n{text}"));
            let cols: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(cols[1], arm.stats.kept.to_string());
            assert_eq!(cols[4], arm.stats.discarded.to_string());
            assert_eq!(cols[5], arm.admitted.to_string());
            assert_eq!(cols[6], format!("{:.3}", arm.label_error));
        }
    }
}

mod evidence {
    use super::inspect_evidence::*;
    use super::*;

    fn row<'a>(rows: &'a [Row], candidate: &str, rule: &str) -> &'a Row {
        rows.iter()
            .find(|r| r.candidate == candidate && r.rule == rule)
            .unwrap_or_else(|| panic!("no row {candidate}/{rule}"))
    }

    #[test]
    fn each_rule_family_decides_as_specified() {
        let rows = run().unwrap();
        assert_eq!(rows.len(), 15);
        use DecisionKind::*;
        let expected = [
            ("novel (west)", [Keep, Discard, Keep]),
            ("consistent", [Keep, Keep, Keep]),
            ("one hesitation", [Keep, Keep, Correct]),
            ("jittery", [Keep, Keep, Requery]),
            ("wrong way", [Keep, Keep, Discard]),
        ];
        for (candidate, kinds) in expected {
            for (rule, kind) in ["AdmitAll", "SimilarityGate", "ConsistencyRule"]
                .into_iter()
                .zip(kinds)
            {
                assert_eq!(
                    row(&rows, candidate, rule).decision.kind(),
                    kind,
                    "{candidate} / {rule}"
                );
            }
        }
    }

    #[test]
    fn explanations_come_from_the_evidence() {
        let rows = run().unwrap();
        let r = row(&rows, "novel (west)", "ConsistencyRule");
        assert!(matches!(
            r.decision,
            Decision::Keep {
                reason: KeepReason::NovelContext,
                ..
            }
        ));
        assert!(
            r.why
                .starts_with("novel context: max similarity 0.000 < tau_sim 0.9"),
            "{}",
            r.why
        );

        let r = row(&rows, "one hesitation", "ConsistencyRule");
        let Decision::Correct {
            steps,
            replacement,
            evidence,
        } = &r.decision
        else {
            panic!("{:?}", r.decision)
        };
        assert_eq!(
            (steps.as_slice(), replacement.as_slice()),
            (&[2][..], &[1.0][..])
        );
        assert_eq!(evidence.reference, Some(SegmentId(0)));
        assert_eq!(
            r.why,
            "correct: step(s) [2] are more than tau_a 0.3 from reference #0 \
             (step gaps [0.00, 0.00, 1.00, 0.00, 0.00, 0.00]); replaced by [1.0]"
        );

        let r = row(&rows, "wrong way", "ConsistencyRule");
        let e = r.decision.evidence();
        assert_eq!(
            e.neighbours.len(),
            3,
            "the north context is not a neighbour"
        );
        assert!(e.neighbours.iter().all(|n| n.conflicting));
        assert_eq!(e.conflict_fraction, 1.0);
        assert!(
            r.why.starts_with("conflict: 3 of 3 similar neighbours"),
            "{}",
            r.why
        );

        let r = row(&rows, "jittery", "ConsistencyRule");
        assert!(
            r.why.starts_with("requery: 4 outlier steps [1, 2, 3, 4]"),
            "{}",
            r.why
        );
        let r = row(&rows, "novel (west)", "SimilarityGate");
        assert!(
            r.why.starts_with("unsupported: max similarity 0.000"),
            "{}",
            r.why
        );
    }

    #[test]
    fn resolving_the_decisions_admits_what_the_explanations_say() {
        let rows = run().unwrap();
        let actions = |r: &Row| r.resolved.segment.as_ref().map(|s| s.actions().to_vec());
        for r in rows.iter().filter(|r| r.rule == "AdmitAll") {
            assert_eq!(r.resolved.outcome, Outcome::Kept);
            assert!(r.resolved.changed.iter().all(|&c| !c));
        }
        let cons = |c| row(&rows, c, "ConsistencyRule");
        // The hesitant label is replaced by the reference's action, nothing else changes.
        let r = cons("one hesitation");
        assert_eq!(r.resolved.outcome, Outcome::Corrected);
        assert_eq!(actions(r), Some(vec![1.0; L]));
        assert_eq!(
            r.resolved.changed,
            [false, false, true, false, false, false]
        );
        // The jittery block is replaced by the reference's chunk.
        let r = cons("jittery");
        assert_eq!(r.resolved.outcome, Outcome::RequerySubstituted);
        assert_eq!(actions(r), Some(vec![1.0; L]));
        // The wrong-way block never reaches the buffer.
        let r = cons("wrong way");
        assert_eq!(r.resolved.outcome, Outcome::Discarded);
        assert!(!r.resolved.outcome.admitted() && r.resolved.segment.is_none());
        assert_eq!(cons("consistent").resolved.outcome, Outcome::Kept);
    }
}

#[cfg(feature = "testing")]
#[allow(dead_code)]
#[path = "../examples/custom_rule_properties.rs"]
mod custom_rule_properties;

#[cfg(feature = "testing")]
mod custom_rule {
    use super::custom_rule_properties::*;
    use consistency_core::testing::Invariant;

    #[test]
    fn the_clamp_rule_holds_every_invariant_and_its_own_property() {
        let passed = check_rule(RULE, 64).expect("the clamp rule holds its properties");
        assert_eq!(passed.len(), 6, "{passed:?}");
        assert!(passed.iter().all(|&(_, n, _)| n == 64), "{passed:?}");
        // Clean and unsupported candidates are never corrected (the invariants); arbitrary and
        // corrupted ones often are, so those properties see the rule at work.
        let corrected: Vec<u32> = passed.iter().map(|p| p.2).collect();
        assert_eq!(corrected[1..3], [0, 0], "{passed:?}");
        assert!(corrected[0] >= 5, "{passed:?}");
        assert!(corrected[3..].iter().all(|&n| n >= 16), "{passed:?}");
    }

    #[test]
    fn a_rule_that_hides_its_support_is_caught() {
        let (invariant, message) = catch_forgetful(RULE).expect("the violation is found");
        assert_eq!(invariant, Invariant::Support);
        assert!(message.contains("step_support"), "{message}");
    }
}
