//! A filter's snapshot records its rule, encoder and segment length; loading it into a filter with
//! other settings is an error naming the setting and both values, a memory-only (v2) snapshot
//! still loads, and the settings are covered by the checksum.

use consistency_core::consensus::{ConsensusConfig, Preset};
use consistency_core::*;

type Filter = ConsistencyFilter<ContextEncoder, CosineMemory, AnyRule>;

fn filter(rule: RuleConfig, length_scale: f32, segment_len: usize) -> Filter {
    let encoder = ContextEncoder::new(1, length_scale).unwrap();
    let memory = CosineMemory::new(2).unwrap();
    let config = FilterConfig {
        segment_len,
        requery: RequeryPolicy::Substitute,
    };
    ConsistencyFilter::new(encoder, memory, rule.build().unwrap(), config).unwrap()
}

fn seeded() -> Filter {
    let mut f = filter(RuleConfig::default(), 1.0, 4);
    let states: Vec<f32> = (0..16).map(|t| t as f32 / 16.0).collect();
    f.seed_demo(&Episode::demonstration(0, states, 1, vec![0.5; 16], 1, vec![0.0; 16]).unwrap())
        .unwrap();
    f
}

#[test]
fn a_snapshot_loads_into_a_filter_with_the_same_settings() {
    let f = seeded();
    let snap = f.snapshot();
    let settings = snap.settings.clone().unwrap();
    assert_eq!(settings.segment_len, 4);
    assert_eq!(
        settings.encoder.as_deref(),
        Some("context context_dim=1 length_scale=1")
    );
    assert!(settings
        .rule
        .as_deref()
        .unwrap()
        .starts_with("consensus mode=noise-aware"));
    let mut g = filter(RuleConfig::default(), 1.0, 4);
    g.load_snapshot(snap).unwrap();
    assert_eq!(g.memory(), f.memory());
}

#[test]
fn other_settings_are_refused_naming_both() {
    let snap = seeded().snapshot();
    let cases = [
        (
            filter(RuleConfig::default(), 1.0, 8),
            "segment length",
            "4",
            "8",
        ),
        (
            filter(RuleConfig::default(), 2.0, 4),
            "encoder",
            "length_scale=1",
            "length_scale=2",
        ),
        (
            filter(
                RuleConfig::Consensus(ConsensusConfig::preset(Preset::GrossErrorsRecorded)),
                1.0,
                4,
            ),
            "rule",
            "mode=noise-aware",
            "mode=fixed",
        ),
        (
            filter(RuleConfig::AdmitAll, 1.0, 4),
            "rule",
            "consensus",
            "admit-all",
        ),
    ];
    for (mut f, what, saved, now) in cases {
        let before = f.memory().clone();
        let err = f.load_snapshot(snap.clone()).unwrap_err();
        match &err {
            Error::SnapshotMismatch {
                what: w,
                snapshot,
                current,
            } => {
                assert_eq!(*w, what);
                assert!(snapshot.contains(saved) && current.contains(now), "{err}");
            }
            other => panic!("{what}: {other:?}"),
        }
        assert!(err
            .to_string()
            .starts_with(&format!("snapshot {what} mismatch")));
        assert_eq!(f.memory(), &before); // unchanged
    }
}

#[test]
fn a_memory_only_snapshot_still_loads_unchecked() {
    let f = seeded();
    let memory_only = MemorySnapshot::from(f.memory());
    assert!(memory_only.settings.is_none());
    assert_eq!(memory_only.version, 2);
    let mut g = filter(RuleConfig::AdmitAll, 1.0, 8);
    g.load_snapshot(memory_only).unwrap();
    assert_eq!(g.memory(), f.memory());
}

#[test]
fn the_settings_are_covered_by_the_checksum() {
    let snap = seeded().snapshot();
    assert_ne!(
        snap.checksum,
        MemorySnapshot::from(seeded().memory()).checksum
    );
    let mut edited = snap.clone();
    edited.settings.as_mut().unwrap().segment_len = 8;
    let mut g = filter(RuleConfig::default(), 1.0, 8);
    let err = g.load_snapshot(edited).unwrap_err();
    assert!(
        matches!(err, Error::InvalidSnapshot(ref m) if m.contains("checksum mismatch")),
        "{err}"
    );
}

#[cfg(feature = "serde")]
#[test]
fn settings_round_trip_through_json_and_old_json_reads() {
    let snap = seeded().snapshot();
    let json = serde_json::to_string(&snap).unwrap();
    assert!(json.contains("\"settings\""));
    assert_eq!(serde_json::from_str::<MemorySnapshot>(&json).unwrap(), snap);
    // A v2 snapshot written before the field existed has no "settings" key.
    let old = serde_json::to_string(&MemorySnapshot::from(seeded().memory())).unwrap();
    assert!(!old.contains("settings"));
    let back: MemorySnapshot = serde_json::from_str(&old).unwrap();
    assert!(back.settings.is_none() && CosineMemory::try_from(back).is_ok());
}
