//! The transition-aware context (`transition_context_gain`): under recorded feedback noise the
//! state change tells what was executed, so the consensus of the steps nearest in context and
//! change is close to the clean action and the filter admits much cleaner labels than it receives,
//! where the plain context leaves them as they are. The gain is recorded with the settings, and a
//! negative or non-finite gain is an error. The `probe_clean_labels` probe admits the clean action
//! exactly on the steps it names (supported or unsupported by the consensus). The
//! `changed_labels = "drop"` ablation leaves out of the human buffer exactly the labels the filter
//! would have changed; `changed_labels = "ask"` replaces exactly those by fresh expert labels.
//! With a fixed outlier threshold the same consensus catches sparse gross errors; under executed
//! noise, leaving the gripper command to the label (`consensus.exempt_dims`) sharpens that test.

mod support;

use harness::env::EnvKind;
use harness::labels::LabelRecord;
use harness::noise::NoiseSpec;
use harness::run::{
    execute, execute_recording_labels, Method, NoiseSemantics, RunConfig, RunResult,
    SettingOverrides,
};

fn config(transition: bool, extra: &[&str]) -> RunConfig {
    let mut config = RunConfig::new(EnvKind::Panda, Method::Full);
    config.seed = 1003;
    config.feedback_noise = NoiseSpec { sigma: 0.3, p: 1.0 }.into();
    config.noise_semantics = NoiseSemantics::Recorded;
    // The noise-aware block gate, unless the run switches that test off (the gate would then be
    // an ignored setting, which the settings refuse).
    // The noise at panda-gym's action unit (scale 1, reproduction v3.2's regime), where these
    // mechanisms were measured (docs/consensus.md); Panda's default scale is 1/3.
    let mut pairs = vec!["noise_scale=[1, 1, 1, 1]".to_string()];
    if !extra.contains(&"consensus.noise_kappa=0") {
        pairs.push("consensus.noise_gate=12".to_string());
    }
    if transition {
        pairs.extend([
            "transition_context_gain=2".into(),
            "consensus.radius=4".into(),
        ]);
    }
    pairs.extend(extra.iter().map(|p| p.to_string()));
    config.settings =
        support::short_run_settings().merged(&SettingOverrides::from_pairs(&pairs).unwrap());
    config
}

fn run(transition: bool) -> RunResult {
    execute(&config(transition, &[]), &|_| {}).unwrap()
}

fn ratio(r: &RunResult) -> f64 {
    let l = &r.labels.online;
    l.online_error_admitted.unwrap() / l.online_error_raw.unwrap()
}

#[test]
fn under_recorded_noise_the_change_over_the_step_makes_the_consensus_a_cleaner_reference() {
    let plain = run(false);
    let transition = run(true);
    let (p, t) = (ratio(&plain), ratio(&transition));
    eprintln!("admitted/raw: plain context {p:.3}, transition-aware {t:.3}");
    assert!(transition.labels.online.online_labels_seen > 50);
    assert!(t < 0.85, "transition-aware context: admitted/raw {t}");
    assert!(t < p - 0.1, "transition {t} vs plain {p}");
    // What it flags is mostly corrupted.
    assert!(transition
        .labels
        .online
        .detection_precision
        .is_some_and(|x| x >= 0.8));
    assert_eq!(
        transition
            .settings
            .as_ref()
            .unwrap()
            .transition_context_gain,
        2.0
    );
    assert_eq!(
        plain.settings.as_ref().unwrap().transition_context_gain,
        0.0
    );
}

#[test]
fn a_negative_or_non_finite_gain_is_an_error() {
    for bad in ["-1", "NaN", "inf"] {
        let mut config = RunConfig::new(EnvKind::Panda, Method::Full);
        config.settings =
            SettingOverrides::from_pairs(&[format!("transition_context_gain={bad}")]).unwrap();
        let msg = match execute(&config, &|_| {}) {
            Ok(_) => panic!("transition_context_gain={bad} was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(msg.contains("transition_context_gain"), "{bad}: {msg}");
    }
}

#[test]
fn the_clean_label_probe_replaces_exactly_the_labels_it_names() {
    for (probe, supported) in [("supported", true), ("unsupported", false)] {
        let pair = format!("probe_clean_labels={probe}");
        let (result, records) = execute_recording_labels(&config(true, &[&pair]), &|_| {}).unwrap();
        let (mut named, mut others_changed) = (0, 0);
        for r in &records {
            let Some(admitted) = &r.admitted else {
                continue;
            };
            if r.consensus.is_some() == supported {
                assert_eq!(
                    admitted, &r.clean,
                    "{probe}: step {} of {}",
                    r.step, r.episode
                );
                named += 1;
            } else {
                others_changed += usize::from(admitted != &r.raw && admitted != &r.clean);
            }
        }
        assert!(named > 10, "{probe}: {named} labels named");
        // The other labels are the filter's: with supported steps left to it, it corrects some.
        if !supported {
            assert!(
                others_changed > 0,
                "the filter corrected no supported label"
            );
        }
        assert_eq!(
            format!("{:?}", result.settings.as_ref().unwrap().probe_clean_labels).to_lowercase(),
            probe
        );
    }
    // Only a consensus filter has supported steps to name.
    let mut thrifty = config(false, &["probe_clean_labels=supported"]);
    thrifty.method = Method::Thrifty;
    assert!(execute(&thrifty, &|_| {}).is_err());
}

#[test]
fn dropped_or_asked_again_are_exactly_the_labels_the_filter_changed() {
    let (admit, admit_records) = execute_recording_labels(&config(true, &[]), &|_| {}).unwrap();
    let (drop, drop_records) =
        execute_recording_labels(&config(true, &["changed_labels=drop"]), &|_| {}).unwrap();
    let (ask, ask_records) =
        execute_recording_labels(&config(true, &["changed_labels=ask"]), &|_| {}).unwrap();
    // Dropped: every label that reaches the buffer is the raw label, and some do not reach it.
    let mut dropped = 0;
    for r in &drop_records {
        match &r.admitted {
            Some(a) => assert_eq!(a, &r.raw, "step {} of {}", r.step, r.episode),
            None => dropped += 1,
        }
    }
    assert!(dropped > 10, "{dropped} labels dropped");
    // The first online episode is the same in the three runs (same policy, same filter state), so
    // its dropped (asked) labels are exactly the ones the method changed.
    let first = admit_records[0].episode;
    let in_first = |records: &[LabelRecord]| -> Vec<LabelRecord> {
        records
            .iter()
            .filter(|r| r.episode == first)
            .cloned()
            .collect()
    };
    let (a, d, q) = (
        in_first(&admit_records),
        in_first(&drop_records),
        in_first(&ask_records),
    );
    assert_eq!((a.len(), a.len()), (d.len(), q.len()));
    let mut changed_in_first = 0;
    for ((a, d), q) in a.iter().zip(&d).zip(&q) {
        assert_eq!((a.step, &a.raw), (d.step, &d.raw));
        assert_eq!((a.step, &a.raw), (q.step, &q.raw));
        let kept_as_is = a.admitted.as_ref() == Some(&a.raw);
        changed_in_first += usize::from(!kept_as_is);
        assert_eq!(d.admitted.is_some(), kept_as_is, "step {}", a.step);
        // Asked again: a fresh noisy label (every label is noisy here, p 1), neither the raw
        // label nor the filter's correction; the labels the filter left alone stay raw.
        let asked = q.admitted.as_ref().expect("ask drops no label");
        if kept_as_is {
            assert_eq!(asked, &a.raw, "step {}", a.step);
        } else {
            assert_ne!(asked, &a.raw, "step {}", a.step);
            assert_ne!(Some(asked), a.admitted.as_ref(), "step {}", a.step);
        }
    }
    assert!(
        changed_in_first > 0,
        "the first episode has no changed label"
    );
    // The dropped labels were the noisier ones: what is admitted is cleaner than what came in.
    let l = &drop.labels.online;
    assert!(l.online_error_admitted.unwrap() < l.online_error_raw.unwrap());
    // The fresh labels are expert steps: the asking run spends more of them per labelled step.
    let share = |r: &RunResult| {
        let expert: u64 = r.iterations.iter().map(|i| i.expert_steps).sum();
        expert as f64 / r.labels.online.online_labels_seen as f64
    };
    assert!((share(&admit) - 1.0).abs() < 1e-9, "{}", share(&admit));
    assert!(share(&ask) > 1.05, "{}", share(&ask));
    let recorded = |r: &RunResult| format!("{:?}", r.settings.as_ref().unwrap().changed_labels);
    assert_eq!(
        (recorded(&admit), recorded(&drop), recorded(&ask)),
        ("Admit".into(), "Drop".into(), "Ask".into())
    );
    // Only a filter that changes labels has any to drop.
    let mut thrifty = config(false, &["changed_labels=drop"]);
    thrifty.method = Method::Thrifty;
    assert!(execute(&thrifty, &|_| {}).is_err());
}

#[test]
fn a_fixed_threshold_catches_sparse_gross_errors_and_leaves_the_rest_alone() {
    // Sparse gross errors (sigma 1.0 on a quarter of the labels), recorded: the transition-aware
    // consensus with a fixed outlier threshold replaces mostly corrupted labels and brings the
    // admitted error far below the raw one (docs/consensus.md, "Sparse gross errors").
    let mut c = config(true, &["consensus.noise_kappa=0", "consensus.tau_a=0.75"]);
    c.feedback_noise = NoiseSpec {
        sigma: 1.0,
        p: 0.25,
    }
    .into();
    let r = execute(&c, &|_| {}).unwrap();
    let l = &r.labels.online;
    let (precision, ratio_) = (l.detection_precision.unwrap(), ratio(&r));
    eprintln!(
        "precision {precision:.3}, recall {:?}, admitted/raw {ratio_:.3}, clean altered {:?}",
        l.detection_recall, l.clean_labels_altered
    );
    assert!(l.corrupted > 10, "{} corrupted labels", l.corrupted);
    assert!(precision >= 0.8, "precision {precision}");
    assert!(ratio_ < 0.7, "admitted/raw {ratio_}");
    assert!(l.clean_labels_altered.unwrap() < 0.05);
    // The noise-aware mode is off, the threshold is the one given.
    let s = r.settings.as_ref().unwrap();
    assert_eq!(
        (s.consensus.noise_kappa, s.consensus.tau_a),
        (0.0, Some(0.75))
    );
}

#[test]
fn an_exempt_gripper_is_left_to_the_label_and_sharpens_the_test_under_executed_noise() {
    // Sparse gross errors, executed, plain context (the transition cannot help there): with the
    // gripper command (dimension 3) exempt, no admitted gripper value differs from the raw label,
    // and the fixed threshold flags fewer uncorrupted labels than the same rule testing all four
    // dimensions, whose tail is the gripper's switching step (docs/consensus.md, "Leaving the
    // gripper to the label").
    let gross = |extra: &[&str]| {
        let mut pairs = vec!["consensus.noise_kappa=0", "consensus.tau_a=1.0"];
        pairs.extend(extra);
        let mut c = config(false, &pairs);
        c.noise_semantics = NoiseSemantics::Executed;
        c.feedback_noise = NoiseSpec {
            sigma: 1.0,
            p: 0.25,
        }
        .into();
        execute_recording_labels(&c, &|_| {}).unwrap()
    };
    let (exempt, records) = gross(&["consensus.exempt_dims=[3]"]);
    let (all_dims, _) = gross(&[]);
    let mut altered = 0;
    for r in &records {
        let a = r
            .admitted
            .as_ref()
            .expect("a correcting filter drops nothing here");
        assert_eq!(
            a[3].to_bits(),
            r.raw[3].to_bits(),
            "step {} of {}",
            r.step,
            r.episode
        );
        altered += usize::from(a != &r.raw);
    }
    assert!(altered > 5, "{altered} labels altered");
    let (e, f) = (&exempt.labels.online, &all_dims.labels.online);
    eprintln!(
        "exempt: precision {:?} recall {:?} clean altered {:?}; all dimensions: {:?} {:?} {:?}",
        e.detection_precision,
        e.detection_recall,
        e.clean_labels_altered,
        f.detection_precision,
        f.detection_recall,
        f.clean_labels_altered
    );
    assert!(e.detection_precision.unwrap() > f.detection_precision.unwrap());
    assert!(e.clean_labels_altered.unwrap() < f.clean_labels_altered.unwrap());
    let s = exempt.settings.as_ref().unwrap();
    assert_eq!(s.consensus.exempt_dims.iter().collect::<Vec<_>>(), vec![3]);
}
