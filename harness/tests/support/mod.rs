//! Helpers shared by the learning tests.
#![allow(dead_code)]

use harness::env::{Env, EnvKind, Expert};

/// One demo: full observations (T + 1 rows) and clean expert actions (T rows).
pub type Demo = (Vec<Vec<f32>>, Vec<Vec<f32>>);

/// The real environment of `kind` and its expert.
pub fn env(kind: EnvKind) -> (Box<dyn Env>, Box<dyn Expert>) {
    harness::run::environment(kind).expect("environment available")
}

/// Expert demonstrations: per episode the full observations (T + 1 rows) and clean actions (T rows).
pub fn expert_demos(
    env: &mut dyn Env,
    expert: &dyn Expert,
    episodes: u64,
    first_seed: u64,
) -> Vec<Demo> {
    (0..episodes)
        .map(|e| {
            let mut obs = vec![env.reset(first_seed + e)];
            let mut acts = Vec::new();
            for _ in 0..env.max_episode_steps() {
                let a = expert.act(obs.last().unwrap());
                let step = env.step(&a).unwrap();
                acts.push(a);
                obs.push(step.obs);
                if step.terminated || step.truncated {
                    break;
                }
            }
            (obs, acts)
        })
        .collect()
}

/// Windows of `len` steps with stride `stride` from demos, as segments over the policy observation,
/// labelled with the majority expert phase.
pub fn phase_windows(
    demos: &[Demo],
    expert: &dyn Expert,
    policy_dim: usize,
    len: usize,
    stride: usize,
) -> (Vec<consistency_core::Segment>, Vec<usize>) {
    let (mut segs, mut labels) = (Vec::new(), Vec::new());
    for (e, (obs, acts)) in demos.iter().enumerate() {
        let mut start = 0;
        while start + len <= acts.len() {
            let states: Vec<Vec<f32>> = (start..start + len)
                .map(|t| obs[t][..policy_dim].to_vec())
                .collect();
            let mut votes = [0usize; 16];
            for t in start..start + len {
                votes[expert.phase(&obs[t]).min(15)] += 1;
            }
            let label = (0..16)
                .max_by(|&a, &b| votes[a].cmp(&votes[b]).then(b.cmp(&a)))
                .unwrap();
            let origin = consistency_core::Origin {
                episode: e as u64,
                start,
                source: consistency_core::Source::Bootstrap,
            };
            segs.push(
                consistency_core::Segment::from_rows(
                    &states,
                    &acts[start..start + len],
                    &vec![0.0; len],
                    origin,
                )
                .unwrap(),
            );
            labels.push(label);
            start += stride;
        }
    }
    (segs, labels)
}

/// Runs `consistency-il report DIR --require-complete --allow-synthetic` (the grid tests run the
/// synthetic learner), asserts that it succeeds and returns its standard output (the coverage
/// lines the grid tests check).
pub fn report_complete(dir: &std::path::Path) -> String {
    let rep = std::process::Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .arg("report")
        .arg(dir)
        .args(["--require-complete", "--allow-synthetic"])
        .output()
        .expect("report runs");
    let text = String::from_utf8_lossy(&rep.stdout).into_owned();
    assert!(
        rep.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&rep.stderr)
    );
    text
}

/// The result files of one experiment folder (`*.json` except `plan.json`), sorted.
pub fn result_files(folder: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<std::path::PathBuf> = std::fs::read_dir(folder)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json") && !p.ends_with("plan.json"))
        .collect();
    v.sort();
    v
}

/// Setting overrides for a short run (2 iterations of 300 steps, few gradient steps): seconds per
/// lander run, for tests of a run's bookkeeping rather than of its learning.
pub fn short_run_settings() -> harness::run::SettingOverrides {
    harness::run::SettingOverrides::from_pairs(&[
        "iterations=2",
        "steps_per_iteration=300",
        "eval_episodes=2",
        "bc_initial_steps=40",
        "bc_steps_per_iteration=20",
        "critic_initial_steps=20",
        "critic_steps_per_iteration=10",
        "encoder_steps=10",
    ])
    .expect("valid overrides")
}
