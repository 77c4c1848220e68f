//! Replays the checked-in fuzz corpus (and a deterministic sweep of mutated inputs) through the fuzz
//! target bodies on stable Rust, so CI catches a panic that cargo-fuzz (nightly) would find.

#[path = "../../fuzz/src/targets.rs"]
#[allow(dead_code)]
mod targets;

use std::path::PathBuf;

fn corpus(name: &str) -> Vec<Vec<u8>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(name);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("corpus {} missing: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "corpus {name} is empty");
    files
        .iter()
        .map(|f| std::fs::read(f).expect("readable corpus file"))
        .collect()
}

/// Deterministic byte-level mutations of each seed (flips, truncations, splices).
fn mutations(seeds: &[Vec<u8>], per_seed: usize) -> Vec<Vec<u8>> {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut out = Vec::new();
    for seed in seeds {
        for _ in 0..per_seed {
            let mut m = seed.clone();
            match next() % 3 {
                0 if !m.is_empty() => {
                    let i = (next() as usize) % m.len();
                    m[i] ^= 1 << (next() % 8);
                }
                1 => m.truncate((next() as usize) % (m.len() + 1)),
                _ => {
                    let other = &seeds[(next() as usize) % seeds.len()];
                    let cut = (next() as usize) % (other.len() + 1);
                    m.extend_from_slice(&other[cut..]);
                }
            }
            out.push(m);
        }
    }
    out
}

#[test]
fn decide_corpus_replays_without_panics() {
    let seeds = corpus("decide");
    for input in seeds.iter().chain(&mutations(&seeds, 200)) {
        targets::decide_from_bytes(input);
    }
}

#[test]
fn snapshot_corpus_replays_without_panics() {
    let seeds = corpus("snapshot");
    let loaded = seeds
        .iter()
        .filter(|s| serde_json::from_slice::<consistency_core::CosineMemory>(s).is_ok())
        .count();
    assert!(
        loaded >= 3,
        "the corpus should hold valid snapshots too ({loaded} load)"
    );
    for input in seeds.iter().chain(&mutations(&seeds, 300)) {
        targets::snapshot_from_bytes(input);
    }
}
