//! Memory snapshots (format version 2) carry a checksum over their payload; loading refuses a
//! changed payload, an absurd capacity, unnormalised embeddings and version-1 snapshots, each with
//! an error that says which (issue 32, defect 4).
#![cfg(feature = "serde")]

use consistency_core::*;
use serde_json::Value;

/// A bounded memory that has evicted, with contexts, several origins and admissions.
fn memory() -> CosineMemory {
    let mut m = CosineMemory::with_capacity(3, 3).unwrap();
    for i in 0..5u64 {
        let origin = Origin {
            episode: 10 + i,
            start: i as usize,
            source: if i % 2 == 0 {
                Source::Bootstrap
            } else {
                Source::Online
            },
        };
        let f = i as f32;
        let seg = Segment::from_rows(
            &[vec![f, 0.25], vec![f + 1.0, -0.5]],
            &[vec![0.5], vec![0.5 + f]],
            &[0.0, 1.0],
            origin,
        )
        .unwrap()
        .with_contexts(vec![f, 2.0, 3.0, f], 2)
        .unwrap()
        .with_admission(if i == 3 {
            Admission::Corrected
        } else {
            Admission::Kept
        });
        m.insert(seg, &[1.0 + f, 2.0, -0.5]).unwrap();
    }
    m
}

fn json(m: &CosineMemory) -> Value {
    serde_json::to_value(m).unwrap()
}

fn load(v: &Value) -> std::result::Result<CosineMemory, String> {
    serde_json::from_value::<CosineMemory>(v.clone()).map_err(|e| e.to_string())
}

/// The error of loading `v`, which must fail.
fn refused(v: &Value) -> String {
    match load(v) {
        Ok(_) => panic!("accepted {v}"),
        Err(e) => e,
    }
}

/// `v` with its checksum recomputed, as a writer that means the change would produce.
fn sealed(v: &Value) -> Value {
    let mut s: MemorySnapshot = serde_json::from_value(v.clone()).unwrap();
    s.checksum = s.payload_checksum();
    serde_json::to_value(s).unwrap()
}

#[test]
fn a_snapshot_records_version_2_and_a_checksum_and_round_trips() {
    let m = memory();
    let v = json(&m);
    assert_eq!(v["version"], 2);
    let checksum = v["checksum"].as_str().unwrap();
    assert_eq!(checksum.len(), 16);
    assert!(checksum.chars().all(|c| c.is_ascii_hexdigit()));
    assert_eq!(load(&v).unwrap(), m);
    // The checksum is over the content, not the text: pretty-printing changes nothing.
    let pretty = serde_json::to_string_pretty(&m).unwrap();
    assert_eq!(serde_json::from_str::<CosineMemory>(&pretty).unwrap(), m);
}

#[test]
fn a_changed_label_is_refused_by_the_checksum() {
    let mut v = json(&memory());
    // 0.5 -> 1.5: one flipped exponent bit of the f32 (0x3f000000 -> 0x3fc00000).
    let label = &mut v["entries"][0]["segment"]["actions"][0];
    assert_eq!(label.as_f64(), Some(0.5));
    *label = serde_json::json!(1.5);
    let e = refused(&v);
    assert!(e.contains("checksum mismatch"), "{e}");
}

/// A change to a snapshot's JSON.
type Edit = Box<dyn Fn(&mut Value)>;

#[test]
fn every_payload_field_is_covered_by_the_checksum() {
    let v = json(&memory());
    let edits: Vec<(&str, Edit)> = vec![
        ("version", Box::new(|v| v["version"] = 2.into())),
        ("dim", Box::new(|v| v["dim"] = 4.into())),
        ("capacity", Box::new(|v| v["capacity"] = 4.into())),
        ("capacity null", Box::new(|v| v["capacity"] = Value::Null)),
        ("next_id", Box::new(|v| v["next_id"] = 6.into())),
        ("id", Box::new(|v| v["entries"][1]["id"] = 7.into())),
        (
            "embedding",
            Box::new(|v| {
                let x = v["entries"][2]["embedding"][1].as_f64().unwrap();
                v["entries"][2]["embedding"][1] = (-x).into();
            }),
        ),
        (
            "state",
            Box::new(|v| v["entries"][0]["segment"]["states"][3] = 0.75.into()),
        ),
        (
            "reward",
            Box::new(|v| v["entries"][0]["segment"]["rewards"][1] = 2.0.into()),
        ),
        (
            "context",
            Box::new(|v| v["entries"][1]["segment"]["contexts"][2] = 3.5.into()),
        ),
        (
            "origin",
            Box::new(|v| v["entries"][1]["segment"]["origin"]["episode"] = 99.into()),
        ),
        (
            "source",
            Box::new(|v| v["entries"][1]["segment"]["origin"]["source"] = "bootstrap".into()),
        ),
        (
            "admission",
            Box::new(|v| v["entries"][1]["segment"]["admission"] = "relabelled".into()),
        ),
        (
            "entry dropped",
            Box::new(|v| {
                v["entries"].as_array_mut().unwrap().pop();
            }),
        ),
        (
            "checksum",
            Box::new(|v| v["checksum"] = "0123456789abcdef".into()),
        ),
    ];
    // "version" sets the value it already has: the control, which loads.
    for (name, edit) in &edits {
        let mut changed = v.clone();
        edit(&mut changed);
        if *name == "version" {
            assert!(load(&changed).is_ok());
            continue;
        }
        let e = refused(&changed);
        assert!(e.contains("checksum"), "{name}: {e}");
    }
}

/// Every single-bit flip anywhere in the snapshot's JSON text either fails to load or loads the
/// very same memory (a flip in a key's spelling fails; a flip inside a number changes the
/// payload and fails the checksum).
#[test]
fn no_single_bit_flip_of_the_file_loads_a_different_memory() {
    let m = memory();
    let text = serde_json::to_vec(&m).unwrap();
    let mut loaded = 0;
    for i in 0..text.len() {
        for bit in 0..8 {
            let mut t = text.clone();
            t[i] ^= 1 << bit;
            if let Ok(back) = serde_json::from_slice::<CosineMemory>(&t) {
                assert_eq!(back, m, "byte {i} bit {bit}");
                loaded += 1;
            }
        }
    }
    // Flips that keep the meaning (e.g. in whitespace-free JSON there are few) are rare.
    assert!(loaded < text.len(), "{loaded}");
}

#[test]
fn an_absurd_capacity_is_refused_before_anything_is_allocated() {
    let mut v = json(&CosineMemory::new(2).unwrap());
    v["capacity"] = serde_json::json!(u64::MAX);
    let e = refused(&sealed(&v));
    assert!(e.contains("capacity") && e.contains("limit"), "{e}");
    // With a valid checksum and a huge dimension too: refused, not an allocation failure.
    v["dim"] = serde_json::json!(1u64 << 40);
    v["capacity"] = serde_json::json!(CosineMemory::MAX_CAPACITY + 1);
    assert!(refused(&sealed(&v)).contains("limit"));
    // The constructor has the same limit; at the limit an empty memory costs at most 4 MB.
    assert!(matches!(
        CosineMemory::with_capacity(2, CosineMemory::MAX_CAPACITY + 1),
        Err(Error::InvalidConfig {
            field: "capacity",
            ..
        })
    ));
    let big = CosineMemory::with_capacity(1 << 30, CosineMemory::MAX_CAPACITY).unwrap();
    assert_eq!(big.len(), 0);
    v["capacity"] = serde_json::json!(CosineMemory::MAX_CAPACITY);
    assert_eq!(
        load(&sealed(&v)).unwrap().capacity(),
        Some(CosineMemory::MAX_CAPACITY)
    );
}

#[test]
fn unnormalised_embeddings_are_refused_not_renormalised() {
    let v = json(&memory());
    for scale in [2.0, 1.0 + 1e-5, 0.999_99] {
        let mut changed = v.clone();
        for x in changed["entries"][1]["embedding"].as_array_mut().unwrap() {
            *x = (x.as_f64().unwrap() as f32 * scale as f32).into();
        }
        let e = refused(&sealed(&changed));
        assert!(e.contains("norm") && e.contains("entry 1"), "{scale}: {e}");
    }
    // Non-finite and wrong-length embeddings too.
    let mut changed = v.clone();
    changed["entries"][0]["embedding"] = serde_json::json!([1.0, 0.0]);
    assert!(refused(&sealed(&changed)).contains("dimension"));
    // The memory's own embeddings are within the tolerance at every dimension it is used at.
    for dim in [1usize, 2, 7, 64, 1000] {
        let mut m = CosineMemory::new(dim).unwrap();
        let seg =
            Segment::from_rows(&[vec![0.0]], &[vec![0.0]], &[0.0], Origin::default()).unwrap();
        for k in 0..20 {
            let z: Vec<f32> = (0..dim)
                .map(|i| ((i * 7 + k * 13) % 11) as f32 - 4.9)
                .collect();
            m.insert(seg.clone(), &z).unwrap();
        }
        assert_eq!(load(&json(&m)).unwrap(), m, "dim {dim}");
    }
}

#[test]
fn version_1_snapshots_are_refused_naming_the_version() {
    let mut v = json(&memory());
    v["version"] = 1.into();
    v.as_object_mut().unwrap().remove("checksum");
    let e = refused(&v);
    assert!(e.contains("unsupported snapshot version 1"), "{e}");
    let mut v = json(&memory());
    v["version"] = 3.into();
    assert!(refused(&sealed(&v)).contains("version 3"));
    // Version 2 without its checksum.
    let mut v = json(&memory());
    v.as_object_mut().unwrap().remove("checksum");
    assert!(refused(&v).contains("no checksum"));
}

#[test]
fn a_hand_built_snapshot_loads_once_sealed() {
    let seg = Segment::from_rows(&[vec![0.0]], &[vec![1.0]], &[0.0], Origin::default()).unwrap();
    let snap = MemorySnapshot {
        version: MemorySnapshot::VERSION,
        dim: 2,
        capacity: None,
        next_id: 1,
        entries: vec![SnapshotEntry {
            id: SegmentId(0),
            embedding: vec![0.6, 0.8],
            segment: seg,
        }],
        checksum: String::new(),
        settings: None,
    };
    assert!(CosineMemory::try_from(snap.clone()).is_err());
    let m = CosineMemory::try_from(snap.with_checksum()).unwrap();
    assert_eq!(m.len(), 1);
}
