//! `filter_episode` returns diagnostics for calls that are legal but probably not meant: an empty
//! memory, an oracle the policy never calls, no oracle under AskExpert, takeovers shorter than the
//! segment length. A normal call has none.

use consistency_core::*;

fn filter(
    requery: RequeryPolicy,
) -> ConsistencyFilter<ContextEncoder, CosineMemory, ConsensusRule> {
    let encoder = ContextEncoder::new(1, 1.0).unwrap();
    let memory = CosineMemory::new(encoder.dim()).unwrap();
    let config = FilterConfig {
        segment_len: 4,
        requery,
    };
    ConsistencyFilter::new(encoder, memory, ConsensusRule::default(), config).unwrap()
}

/// 12 steps; expert in control for `expert` (start, len) runs.
fn episode(expert: &[(usize, usize)]) -> Episode {
    let flags = (0..12)
        .map(|t| expert.iter().any(|&(s, l)| (s..s + l).contains(&t)))
        .collect();
    let states: Vec<f32> = (0..12).map(|t| t as f32 / 12.0).collect();
    Episode::new(1, states, 1, vec![0.5; 12], 1, vec![0.0; 12], flags).unwrap()
}

fn seed(f: &mut ConsistencyFilter<ContextEncoder, CosineMemory, ConsensusRule>) {
    let states: Vec<f32> = (0..12).map(|t| t as f32 / 12.0).collect();
    f.seed_demo(&Episode::demonstration(0, states, 1, vec![0.5; 12], 1, vec![0.0; 12]).unwrap())
        .unwrap();
}

#[test]
fn a_normal_call_has_no_diagnostics() {
    let mut f = filter(RequeryPolicy::Substitute);
    seed(&mut f);
    let out = f
        .filter_episode(&episode(&[(4, 8)]), &mut NoOracle)
        .unwrap();
    assert_eq!(out.diagnostics, vec![]);
}

#[test]
fn an_empty_memory_is_reported_only_when_something_is_judged() {
    let mut f = filter(RequeryPolicy::Substitute);
    let out = f
        .filter_episode(&episode(&[(0, 2)]), &mut NoOracle)
        .unwrap();
    assert!(!out.diagnostics.contains(&Diagnostic::EmptyMemory));
    let out = f
        .filter_episode(&episode(&[(4, 8)]), &mut NoOracle)
        .unwrap();
    assert_eq!(out.diagnostics, vec![Diagnostic::EmptyMemory]);
    assert!(out.diagnostics[0].to_string().contains("memory is empty"));
}

#[test]
fn unused_and_missing_oracles_are_reported() {
    let mut answer = |s: &Segment, _: &[f32]| Some(vec![0.5; s.len()]);
    let mut f = filter(RequeryPolicy::Drop);
    seed(&mut f);
    let out = f.filter_episode(&episode(&[(4, 8)]), &mut answer).unwrap();
    assert_eq!(
        out.diagnostics,
        vec![Diagnostic::UnusedOracle {
            policy: RequeryPolicy::Drop
        }]
    );
    let mut f = filter(RequeryPolicy::AskExpert);
    seed(&mut f);
    let out = f
        .filter_episode(&episode(&[(4, 8)]), &mut NoOracle)
        .unwrap();
    assert_eq!(out.diagnostics, vec![Diagnostic::NoOracle]);
    let out = f.filter_episode(&episode(&[(4, 8)]), &mut answer).unwrap();
    assert_eq!(out.diagnostics, vec![]);
}

#[test]
fn takeovers_shorter_than_the_segment_length_are_reported() {
    let mut f = filter(RequeryPolicy::Substitute);
    seed(&mut f);
    let out = f
        .filter_episode(&episode(&[(0, 3), (5, 4), (10, 1)]), &mut NoOracle)
        .unwrap();
    assert_eq!(
        out.diagnostics,
        vec![
            Diagnostic::ShortTakeover {
                start: 0,
                len: 3,
                segment_len: 4
            },
            Diagnostic::ShortTakeover {
                start: 10,
                len: 1,
                segment_len: 4
            },
        ]
    );
    assert_eq!(out.stats.passed_through, 2);
    assert!(out.diagnostics[1]
        .to_string()
        .contains("step 10 has 1 steps, fewer than segment_len 4"));
}
