use consistency_core::*;

fn main() -> Result<()> {
    // Embed the context (states) only; actions are compared within similar contexts.
    let enc = MeanPoolEncoder::new(1, 1).with_action_weight(0.0)?;
    let mut memory = CosineMemory::new(enc.dim())?;
    // The consensus rule at its measured-safe default (noise-aware shrinkage).
    let rule = ConsensusRule::default();

    // Two trusted bootstrap demonstrations: in this context the expert pushes +1.
    for id in 0..2 {
        let demo = Episode::demonstration(id, vec![0.5; 4], 1, vec![1.0; 4], 1, vec![0.0; 4])?;
        let demo = demo.segment(0, 4, Source::Bootstrap)?;
        memory.insert(demo.clone(), &enc.encode(&demo)?)?;
    }

    // The learner drives 2 steps, then the expert takes over for 4 and hesitates once (0.0).
    let expert = vec![false, false, true, true, true, true];
    let actions = vec![0.2, 0.2, 1.0, 0.0, 1.0, 1.0];
    let episode = Episode::new(2, vec![0.5; 6], 1, actions, 1, vec![0.0; 6], expert)?;
    let (start, len) = episode.expert_blocks()[0];
    let takeover = episode.segment(start, len, Source::Online)?;

    // Decide, resolve, and store what is admitted.
    let decision = rule.decide(&takeover, &enc.encode(&takeover)?, &memory)?;
    let policy = RequeryPolicy::Substitute; // a requery would take the rule's proposal
    let resolved = resolve(&decision, &takeover, policy, &mut NoOracle)?;
    assert_eq!(decision.kind(), DecisionKind::Correct);
    assert_eq!(resolved.changed, [false, true, false, false]);
    if let Some(admitted) = resolved.segment {
        memory.insert(admitted.clone(), &enc.encode(&admitted)?)?;
    }
    let gaps = &decision.evidence().step_gaps; // the evidence says why
    println!("{:?}, step gaps {gaps:?}", resolved.outcome);
    Ok(())
}
