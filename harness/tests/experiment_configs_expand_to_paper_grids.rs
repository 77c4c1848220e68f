//! The embedded experiment configs expand to the paper's grids, `--seeds` scales them, and bad
//! configs (unknown keys, bad noise, empty lists) are structured errors.

use harness::env::EnvKind;
use harness::experiment::runner::canonical_json;
use harness::experiment::{config_hash, ExperimentKind, ExperimentPlan, PlanError};
use harness::noise::NoiseSpec;
use harness::run::{Method, Profile};
use std::collections::HashSet;

fn count(kind: ExperimentKind, seeds: Option<u64>) -> usize {
    ExperimentPlan::builtin(kind)
        .unwrap()
        .runs(seeds, Profile::Paper)
        .len()
}

#[test]
fn builtin_grids_have_the_issue_sizes() {
    // ablation: (BC + 2 semantics x (ThriftyDAgger + oracle + 3 variants x 2 rules)) x 2 envs;
    // noise grid: (2 methods x 16 + BC x 4) x 2 envs; frequency: 4 p x 2 methods x 2 semantics
    // x 2 envs; demo count: 4 counts x 3 methods x 2 envs.
    let cells = [
        (ExperimentKind::Ablation, 34),
        (ExperimentKind::NoiseGrid, 72),
        (ExperimentKind::Frequency, 32),
        (ExperimentKind::DemoCount, 24),
    ];
    for (kind, n) in cells {
        assert_eq!(count(kind, None), 10 * n, "{kind}: 10 seeds by default");
        assert_eq!(count(kind, Some(1)), n, "{kind}");
        assert_eq!(count(kind, Some(5)), 5 * n, "{kind}");
    }
    assert_eq!(count(ExperimentKind::Ablation, None), 340);
    assert_eq!(count(ExperimentKind::NoiseGrid, None), 720);
}

#[test]
fn offline_methods_run_once_whatever_the_rules_and_semantics() {
    use harness::run::{NoiseSemantics, RuleFamily};
    let runs = ExperimentPlan::builtin(ExperimentKind::Ablation)
        .unwrap()
        .runs(Some(1), Profile::Paper);
    let per = |m: Method| runs.iter().filter(|r| r.method == m).count();
    assert_eq!(per(Method::Bc), 2, "BC: once per env");
    assert_eq!(
        per(Method::Thrifty),
        4,
        "ThriftyDAgger: 2 semantics x 2 envs"
    );
    assert_eq!(per(Method::Oracle), 4);
    assert_eq!(per(Method::Full), 8, "full: 2 rules x 2 semantics x 2 envs");
    let bc = runs.iter().find(|r| r.method == Method::Bc).unwrap();
    assert_eq!(bc.noise_semantics, NoiseSemantics::default());
    assert!(runs
        .iter()
        .any(|r| r.method == Method::Full && r.rule == RuleFamily::Paper));
    assert!(runs
        .iter()
        .any(|r| r.method == Method::Thrifty && r.noise_semantics == NoiseSemantics::Recorded));
}

#[test]
fn runs_are_distinct_and_carry_the_profile() {
    for kind in ExperimentKind::ALL {
        let runs = ExperimentPlan::builtin(kind)
            .unwrap()
            .runs(None, Profile::Quick);
        let hashes: HashSet<String> = runs.iter().map(config_hash).collect();
        assert_eq!(hashes.len(), runs.len(), "{kind}: duplicate runs");
        assert!(runs.iter().all(|r| r.profile == Profile::Quick));
        assert!(hashes
            .iter()
            .all(|h| h.len() == 16 && h.chars().all(|c| c.is_ascii_hexdigit())));
    }
    let paper: HashSet<String> = ExperimentPlan::builtin(ExperimentKind::Ablation)
        .unwrap()
        .runs(None, Profile::Paper)
        .iter()
        .map(config_hash)
        .collect();
    let quick: HashSet<String> = ExperimentPlan::builtin(ExperimentKind::Ablation)
        .unwrap()
        .runs(None, Profile::Quick)
        .iter()
        .map(config_hash)
        .collect();
    assert!(
        paper.is_disjoint(&quick),
        "profiles must not share result files"
    );
}

#[test]
fn grids_hold_the_paper_settings() {
    let grid = ExperimentPlan::builtin(ExperimentKind::NoiseGrid)
        .unwrap()
        .runs(Some(1), Profile::Paper);
    let bc: Vec<_> = grid.iter().filter(|r| r.method == Method::Bc).collect();
    assert_eq!(bc.len(), 8);
    assert!(bc.iter().all(|r| r.feedback_noise == NoiseSpec::CLEAN));
    let sigmas: HashSet<u32> = grid
        .iter()
        .map(|r| r.feedback_noise.gaussian().unwrap().sigma.to_bits())
        .collect();
    assert_eq!(sigmas.len(), 4);
    let freq = ExperimentPlan::builtin(ExperimentKind::Frequency)
        .unwrap()
        .runs(Some(1), Profile::Paper);
    assert!(freq
        .iter()
        .all(|r| r.feedback_noise.gaussian().unwrap().sigma == 0.3
            && r.demo_noise == NoiseSpec { sigma: 0.3, p: 1.0 }));
    let ps: HashSet<u32> = freq
        .iter()
        .map(|r| r.feedback_noise.gaussian().unwrap().p.to_bits())
        .collect();
    assert_eq!(
        ps,
        [0.25f32, 0.5, 0.75, 1.0]
            .iter()
            .map(|p| p.to_bits())
            .collect()
    );
    let dc = ExperimentPlan::builtin(ExperimentKind::DemoCount)
        .unwrap()
        .runs(Some(1), Profile::Paper);
    let demos: HashSet<usize> = dc.iter().map(|r| r.demos).collect();
    assert_eq!(demos, [1, 3, 5, 10].into_iter().collect());
    assert!(
        dc.iter().any(|r| r.env == EnvKind::Panda) && dc.iter().any(|r| r.env == EnvKind::Lander)
    );
}

const GOOD: &str = r#"
experiment = "frequency"
name = "mine"
seeds = 2
[[grid]]
envs = ["panda"]
methods = ["full"]
demos = [1]
demo_noise = ["low"]
feedback_noise = [{ sigma = 0.2, p = 0.5 }]
"#;

#[test]
fn custom_configs_parse_and_bad_ones_are_errors() {
    let plan = ExperimentPlan::from_toml(GOOD).unwrap();
    assert_eq!(plan.name(), "mine");
    assert_eq!(plan.kind(), ExperimentKind::Frequency);
    let runs = plan.runs(None, Profile::Paper);
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[1].seed, 1);
    assert_eq!(runs[0].feedback_noise, NoiseSpec { sigma: 0.2, p: 0.5 });

    let unknown_top = GOOD.replace("seeds = 2", "seeds = 2\nseed = 4");
    assert!(
        matches!(ExperimentPlan::from_toml(&unknown_top), Err(PlanError::Toml(m)) if m.contains("seed"))
    );
    let unknown_grid = GOOD.replace("demos = [1]", "demos = [1]\ndemo = [2]");
    assert!(
        matches!(ExperimentPlan::from_toml(&unknown_grid), Err(PlanError::Toml(m)) if m.contains("demo"))
    );
    let bad_method = GOOD.replace("\"full\"", "\"fulll\"");
    assert!(matches!(
        ExperimentPlan::from_toml(&bad_method),
        Err(PlanError::Toml(_))
    ));
    let bad_p = GOOD.replace("p = 0.5", "p = 1.5");
    assert!(matches!(
        ExperimentPlan::from_toml(&bad_p),
        Err(PlanError::BadNoise { block: 0, .. })
    ));
    let zero = GOOD.replace("demos = [1]", "demos = [0]");
    assert_eq!(
        ExperimentPlan::from_toml(&zero),
        Err(PlanError::ZeroDemos { block: 0 })
    );
    let empty = GOOD.replace("methods = [\"full\"]", "methods = []");
    assert_eq!(
        ExperimentPlan::from_toml(&empty),
        Err(PlanError::EmptyList {
            block: 0,
            field: "methods"
        })
    );
    let no_seeds = GOOD.replace("seeds = 2", "seeds = 0");
    assert_eq!(
        ExperimentPlan::from_toml(&no_seeds),
        Err(PlanError::NoSeeds)
    );
    let bad_name = GOOD.replace("\"mine\"", "\"../x\"");
    assert!(matches!(
        ExperimentPlan::from_toml(&bad_name),
        Err(PlanError::BadName(_))
    ));
    assert!(matches!(
        "tables".parse::<ExperimentKind>(),
        Err(PlanError::UnknownExperiment(_))
    ));
}

#[test]
fn config_hash_ignores_key_order_and_sees_every_field() {
    let a: serde_json::Value = serde_json::from_str(r#"{"b":1,"a":{"y":[1,2],"x":0.3}}"#).unwrap();
    let b: serde_json::Value = serde_json::from_str(r#"{"a":{"x":0.3,"y":[1,2]},"b":1}"#).unwrap();
    assert_eq!(canonical_json(&a), canonical_json(&b));
    assert_eq!(canonical_json(&a), r#"{"a":{"x":0.3,"y":[1,2]},"b":1}"#);
    let runs = ExperimentPlan::from_toml(GOOD)
        .unwrap()
        .runs(Some(1), Profile::Paper);
    let base = runs[0].clone();
    let mut variants = vec![base.clone()];
    let mut v = base.clone();
    v.seed = 9;
    variants.push(v);
    let mut v = base.clone();
    v.demos = 2;
    variants.push(v);
    let mut v = base.clone();
    v.feedback_noise = v.feedback_noise.with_p(0.25).unwrap();
    variants.push(v);
    let mut v = base.clone();
    v.profile = Profile::Quick;
    variants.push(v);
    let hashes: HashSet<String> = variants.iter().map(config_hash).collect();
    assert_eq!(hashes.len(), variants.len());
    assert_eq!(config_hash(&base), config_hash(&base.clone()));
}

/// Every `.toml` under `dir`, recursively, sorted.
fn toml_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            toml_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "toml") {
            out.push(p);
        }
    }
}

#[test]
fn every_checked_in_config_parses_and_every_run_resolves() {
    // The configs the docs tell users to run (label quality, the chaos floor, every calibration
    // sweep) must stay valid when settings are renamed or ranges tightened: a stale key is a
    // structured error only when someone runs it, so check them all here.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut files = Vec::new();
    toml_files(&dir, &mut files);
    assert!(files.len() >= 20, "found only {} configs", files.len());
    let mut runs = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let plan =
            ExperimentPlan::from_toml(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let planned = plan.runs(None, Profile::Paper);
        assert!(!planned.is_empty(), "{}: plans no run", f.display());
        for run in &planned {
            run.resolve()
                .unwrap_or_else(|e| panic!("{}: seed {}: {e}", f.display(), run.seed));
        }
        runs += planned.len();
    }
    assert!(
        runs > 1_000,
        "{runs} runs planned over {} configs",
        files.len()
    );
}
