//! The LSTM segment encoder's supervised contrastive pre-training: the loss falls, same-phase
//! segments of Panda demos end up more similar than cross-phase ones, and weights round-trip through safetensors.

mod support;

use consistency_core::SegmentEncoder;
use harness::env::EnvKind;
use harness::models::{LstmEncoder, LstmEncoderConfig};
use rand::rngs::StdRng;
use rand::SeedableRng;

#[test]
fn contrastive_pretraining_separates_expert_phases() {
    let (mut env, expert) = support::env(EnvKind::Panda);
    let demos = support::expert_demos(env.as_mut(), expert.as_ref(), 10, 0);
    let (segs, labels) =
        support::phase_windows(&demos, expert.as_ref(), env.policy_obs_dim(), 8, 4);
    let classes: std::collections::BTreeSet<usize> = labels.iter().copied().collect();
    assert!(
        classes.len() >= 2,
        "the demos must cover at least two phases, got {classes:?}"
    );
    let mut rng = StdRng::seed_from_u64(5);
    let mut enc = LstmEncoder::new(
        segs[0].state_dim(),
        segs[0].action_dim(),
        LstmEncoderConfig::default(),
        &mut rng,
    )
    .unwrap();
    enc.fit_normalisation(&segs).unwrap();
    let (same0, cross0) = enc.similarity_by_label(&segs, &labels).unwrap();
    let losses = enc.pretrain(&segs, &labels, 150, &mut rng).unwrap();
    let head: f32 = losses[..10].iter().sum::<f32>() / 10.0;
    let tail: f32 = losses[losses.len() - 10..].iter().sum::<f32>() / 10.0;
    // With many positives per anchor the supervised contrastive loss is bounded below by about
    // log(positives per anchor) (≈ 3.0 for three balanced phases in a batch of 64), so the fall is
    // measured in absolute terms.
    assert!(
        tail < head - 0.25,
        "contrastive loss did not fall: {head} -> {tail}"
    );
    let (same, cross) = enc.similarity_by_label(&segs, &labels).unwrap();
    eprintln!("loss {head:.3} -> {tail:.3}; cosine same/cross before {same0:.3}/{cross0:.3}, after {same:.3}/{cross:.3}");
    assert!(
        same > cross + 0.2,
        "same-phase {same} vs cross-phase {cross}"
    );

    // Safetensors round trip: a fresh encoder with other weights reproduces the embeddings after load.
    let path =
        std::env::temp_dir().join(format!("lstm-encoder-{}.safetensors", std::process::id()));
    enc.save(&path).unwrap();
    let mut other = LstmEncoder::new(
        segs[0].state_dim(),
        segs[0].action_dim(),
        LstmEncoderConfig::default(),
        &mut StdRng::seed_from_u64(99),
    )
    .unwrap();
    assert_ne!(
        other.encode(&segs[0]).unwrap(),
        enc.encode(&segs[0]).unwrap()
    );
    other.load(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(
        other.encode_batch(&segs[..5]).unwrap(),
        enc.encode_batch(&segs[..5]).unwrap()
    );
    let z = enc.encode(&segs[0]).unwrap();
    assert_eq!(z.len(), enc.dim());
    assert!(
        (z.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-4,
        "embedding is not unit-norm"
    );
}
