//! Replays the checked-in corpus of the harness fuzz targets (the JSON Lines protocol and the two
//! TOML loaders), and a deterministic sweep of mutations of it, through the fuzz target bodies on
//! stable Rust, so `cargo test` catches a panic that cargo-fuzz (nightly) would find.
//!
//! The bodies live in the fuzz crate (`fuzz/src/harness_targets.rs`) and are included here with
//! `#[path]`, so the harness needs no dependency on the fuzz crate.

#[path = "../../fuzz/src/harness_targets.rs"]
mod harness_targets;

use harness::experiment::ExperimentPlan;
use harness::protocol::FilterSettings;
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

/// A small deterministic generator (xorshift64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Deterministic mutations of each seed: byte flips, truncations, splices with another seed's tail,
/// and line-level edits (a line of another seed inserted, a line dropped or repeated), which keep
/// most of a text input well-formed and so reach deeper than byte noise.
fn mutations(seeds: &[Vec<u8>], per_seed: usize) -> Vec<Vec<u8>> {
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let mut out = Vec::new();
    for seed in seeds {
        for _ in 0..per_seed {
            let mut m = seed.clone();
            match rng.next() % 5 {
                0 if !m.is_empty() => {
                    let i = rng.below(m.len());
                    m[i] ^= 1 << (rng.next() % 8);
                }
                1 => m.truncate(rng.below(m.len() + 1)),
                2 => {
                    let other = &seeds[rng.below(seeds.len())];
                    let cut = rng.below(other.len() + 1);
                    m.extend_from_slice(&other[cut..]);
                }
                _ => {
                    let mut lines: Vec<&[u8]> = m.split(|&b| b == b'\n').collect();
                    let other = &seeds[rng.below(seeds.len())];
                    let theirs: Vec<&[u8]> = other.split(|&b| b == b'\n').collect();
                    let at = rng.below(lines.len() + 1);
                    match rng.next() % 3 {
                        0 => lines.insert(at, theirs[rng.below(theirs.len())]),
                        1 if at < lines.len() => {
                            lines.remove(at);
                        }
                        _ if at < lines.len() => lines.insert(at, lines[at]),
                        _ => {}
                    }
                    m = lines.join(&b'\n');
                }
            }
            out.push(m);
        }
    }
    out
}

/// How many seeds the loader accepts (a corpus of only errors would never reach the round trip).
fn loading(seeds: &[Vec<u8>], loads: impl Fn(&str) -> bool) -> usize {
    seeds
        .iter()
        .filter(|s| std::str::from_utf8(s).is_ok_and(&loads))
        .count()
}

#[test]
fn protocol_corpus_replays_without_panics() {
    let seeds = corpus("protocol");
    for input in seeds.iter().chain(&mutations(&seeds, 150)) {
        harness_targets::protocol_stream(input);
    }
}

#[test]
fn experiment_config_corpus_replays_without_panics() {
    let seeds = corpus("experiment");
    let loaded = loading(&seeds, |t| ExperimentPlan::from_toml(t).is_ok());
    assert!(
        loaded >= 5,
        "the corpus should hold valid configs too ({loaded} load)"
    );
    for input in seeds.iter().chain(&mutations(&seeds, 150)) {
        harness_targets::experiment_config_from_toml(input);
    }
}

#[test]
fn filter_config_corpus_replays_without_panics() {
    let seeds = corpus("filter");
    let loaded = loading(&seeds, |t| FilterSettings::from_toml(t).is_ok());
    assert!(
        loaded >= 5,
        "the corpus should hold valid settings too ({loaded} load)"
    );
    for input in seeds.iter().chain(&mutations(&seeds, 300)) {
        harness_targets::filter_config_from_toml(input);
    }
}

/// Found by the experiment-config target: overrides are held as JSON values, so `nan`/`inf` became
/// null and `rule.tau_r = nan` silently meant "no reward exemption" (and the config no longer
/// serialised). They are errors now.
#[test]
fn non_finite_setting_overrides_are_errors() {
    for (file, key) in [
        ("seed-10-settings-nan", "settings.rule.tau_r"),
        ("seed-22-settings-inf", "grid[0].settings.rule.tau_r"),
    ] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../fuzz/corpus/experiment")
            .join(file);
        let text = std::fs::read_to_string(path).expect("corpus file");
        assert_eq!(
            ExperimentPlan::from_toml(&text),
            Err(harness::experiment::PlanError::NonFiniteSetting(key.into())),
            "{file}"
        );
    }
}
