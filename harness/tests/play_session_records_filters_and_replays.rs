//! The play session model without a browser: a robot supervisor's takeovers are filtered, the
//! session file round-trips, and a replay with the recorded rule reproduces the recorded
//! decisions exactly; a person's commands (take over, input, hand back, reset) and the learner's
//! request for help behave as documented.

use consistency_core::RequeryPolicy;
use harness::env::EnvKind;
use harness::models::{CriticConfig, EnsembleConfig, EnsemblePolicy, TwinCritic};
use harness::noise::{gripper_dim, LabelInput, Noise, NoiseSpec};
use harness::play::dataset::{read_session, Ended, Record, SwitchKind};
use harness::play::input::{Command, Input, Supervisor};
use harness::play::replay::replay;
use harness::play::runner::{Runner, RunnerConfig};
use harness::play::session::{Control, Session, Snapshot};
use harness::run::{
    derive_seed, Method, Profile, RunConfig, SettingOverrides, Thresholds, PANDA_NOISE_SCALE,
};
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::path::{Path, PathBuf};

fn temp_file(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("cil-play-test-{}-{name}.jsonl", std::process::id()));
    let _ = std::fs::remove_file(&p);
    p
}

/// A small, fast learner: the quick profile with small networks and short rounds.
fn small_config(env: EnvKind, method: Method, seed: u64) -> RunConfig {
    let mut c = RunConfig::new(env, method);
    c.profile = Profile::Quick;
    c.demos = 4;
    c.seed = seed;
    c.settings = SettingOverrides::from_pairs(&[
        "ensemble.hidden=32",
        "critic.hidden=32",
        "eval_episodes=1",
        "steps_per_iteration=200",
        "bc_initial_steps=60",
        "bc_steps_per_iteration=30",
        "critic_initial_steps=20",
        "critic_steps_per_iteration=10",
        "encoder_steps=10",
    ])
    .unwrap();
    c
}

fn robot_session(env: EnvKind, episodes: u64, out: &Path) -> harness::play::runner::Totals {
    let mut runner = Runner::start(RunnerConfig {
        config: small_config(env, Method::Full, 1000),
        robot: Some(NoiseSpec { sigma: 0.3, p: 1.0 }.into()),
        out: out.to_path_buf(),
        synchronous: true,
    })
    .unwrap();
    let mut ticks = 0;
    while runner.totals().episodes < episodes {
        runner.tick().unwrap();
        ticks += 1;
        assert!(ticks < 20_000, "the episodes never ended");
    }
    // Part of the next episode runs, then the session stops: it is kept as partial.
    for _ in 0..10 {
        runner.tick().unwrap();
    }
    runner.stop().unwrap()
}

#[test]
fn robot_supervised_takeovers_are_filtered_recorded_and_replayed_exactly() {
    let out = temp_file("lander-robot");
    let totals = robot_session(EnvKind::Lander, 4, &out);
    assert_eq!(totals.episodes, 4);
    assert_eq!(totals.filtered, 4, "every finished episode is filtered");
    assert!(totals.labels.offered > 0, "the learner asked for help");

    let data = read_session(&out).unwrap();
    assert_eq!(data.episodes.len(), 4);
    assert_eq!(
        data.partial.len(),
        1,
        "the running episode is kept as partial"
    );
    assert_eq!(data.partial[0].ended, Ended::Stopped);
    assert_eq!(data.decisions.len(), 4);
    let takeovers: usize = data.episodes.iter().map(|e| e.supervised_steps()).sum();
    assert_eq!(takeovers as u64, totals.labels.offered);
    // The learner asked for help (novelty or risk), and the robot handed back by the test.
    let switches: Vec<SwitchKind> = data
        .episodes
        .iter()
        .flat_map(|e| e.switches.iter().map(|s| s.kind))
        .collect();
    assert!(switches
        .iter()
        .any(|k| matches!(k, SwitchKind::Novelty | SwitchKind::Risk)));
    // Some takeover was long enough to be decided by the rule (not passed through).
    let decided = data
        .decisions
        .iter()
        .flat_map(|d| &d.blocks)
        .filter(|b| !b["decision"].is_null())
        .count();
    assert!(decided > 0, "no takeover reached the rule");
    for (e, d) in data.episodes.iter().zip(&data.decisions) {
        assert_eq!((e.index, e.episode_id), (d.index, d.episode_id));
        assert_eq!(e.episode_id, 4 + e.index, "core ids follow the demos");
        let truth = e
            .truth
            .as_ref()
            .expect("a robot supervisor records its clean actions");
        assert_eq!(truth.clean.len(), e.len());
        assert!(
            e.inputs.iter().all(Option::is_none),
            "a robot sends no raw input"
        );
        assert_eq!(
            d.labels.offered,
            d.labels.admitted + d.labels.dropped,
            "episode {}",
            e.index
        );
        assert!(d.admitted.iter().all(|l| e.supervised[l.step]));
        assert!(e.time_ms.windows(2).all(|w| w[0] <= w[1]));
    }

    // Every record reads back, and what it writes reads back the same.
    let text = std::fs::read_to_string(&out).unwrap();
    for line in text.lines() {
        let record: Record = serde_json::from_str(line).unwrap();
        let again: Record = serde_json::from_str(&serde_json::to_string(&record).unwrap()).unwrap();
        assert_eq!(again, record);
    }

    // The recorded rule reproduces every decision; another rule is not compared.
    let same = replay(&data, &data.header.config).unwrap();
    let c = same.recorded.clone().unwrap();
    assert_eq!((c.compared, c.identical, c.first_difference), (4, 4, None));
    assert_eq!(same.labels, totals.labels);
    assert_eq!(same.filter, totals.filter);
    let mut thrifty = data.header.config.clone();
    thrifty.method = Method::Thrifty;
    let all = replay(&data, &thrifty).unwrap();
    assert!(all.recorded.is_none());
    assert_eq!(
        all.labels.admitted, all.labels.offered,
        "ThriftyDAgger admits every label"
    );
    assert_eq!(all.labels.changed, 0);

    // The same robot-supervised session again: the same file, but for the timestamps.
    let again = temp_file("lander-robot-again");
    robot_session(EnvKind::Lander, 4, &again);
    let second = read_session(&again).unwrap();
    let strip = |mut e: harness::play::dataset::EpisodeRecord| {
        e.time_ms.clear();
        e
    };
    assert_eq!(
        data.episodes.into_iter().map(strip).collect::<Vec<_>>(),
        second.episodes.into_iter().map(strip).collect::<Vec<_>>()
    );
    assert_eq!(data.decisions, second.decisions);
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&again);
}

#[test]
fn a_panda_session_streams_the_arm_and_records_its_episodes() {
    let out = temp_file("panda-robot");
    let totals = robot_session(EnvKind::Panda, 2, &out);
    assert_eq!(totals.filtered, 2);
    let data = read_session(&out).unwrap();
    assert_eq!(data.episodes.len(), 2);
    assert!(data
        .episodes
        .iter()
        .all(|e| e.len() <= 50 && e.obs[0].len() == 25));
    let c = replay(&data, &data.header.config)
        .unwrap()
        .recorded
        .unwrap();
    assert_eq!(c.identical, c.compared);
    let _ = std::fs::remove_file(&out);
}

#[test]
fn a_robot_supervisor_on_panda_labels_with_the_runs_feedback_noise_and_its_noise_scale() {
    let out = temp_file("panda-robot-noise");
    let config = small_config(EnvKind::Panda, Method::Thrifty, 1002);
    let spec = NoiseSpec { sigma: 0.3, p: 1.0 };
    let mut runner = Runner::start(RunnerConfig {
        config: config.clone(),
        robot: Some(spec.into()),
        out: out.clone(),
        synchronous: true,
    })
    .unwrap();
    let mut ticks = 0;
    while runner.totals().episodes < 3 {
        runner.tick().unwrap();
        ticks += 1;
        assert!(ticks < 20_000, "the episodes never ended");
    }
    runner.stop().unwrap();
    let data = read_session(&out).unwrap();

    // Panda's default noise scale (1/3 on every dimension), as a run of this config has it.
    let run = config.resolve().unwrap();
    let scale = run.settings().noise_scale.clone();
    assert_eq!(scale, vec![PANDA_NOISE_SCALE; 4]);
    // A run's feedback noise: one process per takeover from the run's feedback-noise stream
    // (3) of the seed, the run's scale, the learner's action as the robot's reference. `plain` is
    // the same process without the scale, drawing the same numbers.
    let (low, high) = harness::env::make_env(EnvKind::Panda)
        .unwrap()
        .action_bounds();
    let noise: Noise = spec.into();
    let feedback_rng = || StdRng::seed_from_u64(derive_seed(config.seed, 3, 0));
    let (mut rng, mut plain_rng) = (feedback_rng(), feedback_rng());
    let gripper = gripper_dim(EnvKind::Panda);
    let (mut labels, mut compared_dims) = (0, 0);
    for e in &data.episodes {
        let truth = e.truth.as_ref().unwrap();
        let mut process = None;
        let mut plain_process = None;
        for t in 0..e.len() {
            let starts = e.switches.iter().any(|s| {
                s.step == t
                    && matches!(
                        s.kind,
                        SwitchKind::Novelty | SwitchKind::Risk | SwitchKind::Take
                    )
            });
            if starts {
                process = Some(noise.start(gripper, &mut rng).unwrap());
                plain_process = Some(noise.start(gripper, &mut plain_rng).unwrap());
            }
            if !e.supervised[t] {
                continue;
            }
            let clean = &truth.clean[t];
            let input = LabelInput {
                clean,
                robot: Some(&e.learner.action[t]),
                ahead: None,
                scale: &scale,
            };
            let expected = process
                .as_mut()
                .unwrap()
                .label(&input, &low, &high, &mut rng)
                .unwrap();
            assert_eq!(
                e.actions[t], expected.action,
                "episode {} step {t}",
                e.index
            );
            assert_eq!(truth.corrupted[t], expected.corrupted);
            let unscaled = plain_process
                .as_mut()
                .unwrap()
                .label(
                    &LabelInput {
                        scale: &[],
                        ..input
                    },
                    &low,
                    &high,
                    &mut plain_rng,
                )
                .unwrap();
            // Where neither label was clipped, the robot's error is a third of the unscaled one.
            for d in 0..4 {
                let (a, u) = (e.actions[t][d], unscaled.action[d]);
                if a > low[d] && a < high[d] && u > low[d] && u < high[d] {
                    let (err, plain_err) = (a - clean[d], u - clean[d]);
                    assert!(
                        (3.0 * err - plain_err).abs() < 1e-5,
                        "dimension {d}: error {err}, unscaled {plain_err}"
                    );
                    compared_dims += usize::from(plain_err.abs() > 1e-3);
                }
            }
            labels += 1;
        }
    }
    assert!(labels > 0, "the learner never asked for help");
    assert!(compared_dims > 0, "every label was clipped");
    let _ = std::fs::remove_file(&out);
}

#[test]
fn a_robot_supervisor_takes_a_runs_noise_models_and_refuses_one_the_env_cannot_run() {
    // Gripper timing needs a gripper: refused on the lander, before any bootstrap.
    let out = temp_file("lander-gripper-timing");
    let refused = Runner::start(RunnerConfig {
        config: small_config(EnvKind::Lander, Method::Full, 1003),
        robot: Some("gripper-timing".parse().unwrap()),
        out: out.clone(),
        synchronous: true,
    });
    let err = refused.unwrap_err().to_string();
    assert!(err.contains("gripper-timing needs a gripper"), "{err}");
    assert!(!out.exists(), "no session file for a refused session");
    // A human-like model supervises, and the header records it as a run's feedback noise.
    let noise: Noise = "lag:steps=3".parse().unwrap();
    let mut runner = Runner::start(RunnerConfig {
        config: small_config(EnvKind::Lander, Method::Thrifty, 1003),
        robot: Some(noise),
        out: out.clone(),
        synchronous: true,
    })
    .unwrap();
    for _ in 0..20_000 {
        if runner.totals().episodes >= 1 {
            break;
        }
        runner.tick().unwrap();
    }
    assert_eq!(runner.totals().episodes, 1, "the episode never ended");
    runner.stop().unwrap();
    let data = read_session(&out).unwrap();
    assert_eq!(
        data.header.supervisor,
        harness::play::dataset::SupervisorRecord::Robot { noise }
    );
    let _ = std::fs::remove_file(&out);
}

fn snapshot(env: EnvKind, thresholds: Thresholds) -> Snapshot {
    let e = harness::env::make_env(env).unwrap();
    let (s, a) = (e.policy_obs_dim(), e.act_dim());
    let (low, high) = e.action_bounds();
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let small = EnsembleConfig {
        hidden: 16,
        ..EnsembleConfig::default()
    };
    let critic = CriticConfig {
        hidden: 16,
        ..CriticConfig::default()
    };
    Snapshot {
        policy: EnsemblePolicy::new(s, a, &low, &high, small, &mut rng).unwrap(),
        critic: TwinCritic::new(s, a, critic, &mut rng).unwrap(),
        thresholds,
    }
}

fn keys(k: &[&str], seq: u64) -> Command {
    Command::Input {
        seq,
        input: Input {
            keys: k.iter().map(|s| s.to_string()).collect(),
            axes: Vec::new(),
        },
    }
}

#[test]
fn a_person_takes_over_steers_hands_back_and_resets() {
    let never = Thresholds {
        beta_h: f32::INFINITY,
        beta_r: 0.0,
        eps_h: f32::NEG_INFINITY,
        eps_r: 0.5,
    };
    let config = RunConfig::new(EnvKind::Lander, Method::Full);
    let mut s = Session::new(
        config,
        snapshot(EnvKind::Lander, never),
        Supervisor::Person,
        8,
    )
    .unwrap();
    for _ in 0..3 {
        assert!(s.tick().unwrap().stepped);
    }
    assert_eq!(s.control(), Control::Learner);
    s.command(Command::Take { seq: 1 });
    s.command(keys(&["ArrowUp", "ArrowRight"], 2));
    for _ in 0..5 {
        assert!(s.tick().unwrap().stepped);
        assert_eq!(s.control(), Control::Supervisor);
    }
    assert_eq!(s.frame().ack, 2);
    assert_eq!(s.frame().action, vec![1.0, 1.0]);
    s.command(Command::HandBack { seq: 3 });
    s.tick().unwrap();
    assert_eq!(s.control(), Control::Learner);
    s.tick().unwrap();
    s.command(Command::Reset { seq: 4 });
    let finished = s
        .tick()
        .unwrap()
        .finished
        .expect("a reset ends the episode");
    let r = finished.record;
    assert_eq!(r.ended, Ended::Reset);
    assert_eq!(r.len(), 10);
    assert_eq!(
        r.supervised,
        [false, false, false, true, true, true, true, true, true, false]
    );
    assert_eq!(
        r.inputs[3].as_ref().unwrap().keys,
        ["ArrowUp", "ArrowRight"]
    );
    assert!(r.inputs[2].is_none());
    let kinds: Vec<(usize, SwitchKind)> = r.switches.iter().map(|e| (e.step, e.kind)).collect();
    assert_eq!(kinds, [(3, SwitchKind::Take), (8, SwitchKind::HandBack)]);
    assert_eq!(finished.rollout.len(), 10);
    assert_eq!(finished.rollout.expert_flags(), &r.supervised[..]);
    assert_eq!(s.episode_index(), 1, "the next episode started");
}

#[test]
fn the_learner_waits_for_the_person_when_it_asks_for_help() {
    let always = Thresholds {
        beta_h: -1.0,
        beta_r: 0.0,
        eps_h: f32::NEG_INFINITY,
        eps_r: 0.5,
    };
    let config = RunConfig::new(EnvKind::Panda, Method::Full);
    let mut s = Session::new(
        config,
        snapshot(EnvKind::Panda, always),
        Supervisor::Person,
        5,
    )
    .unwrap();
    for _ in 0..5 {
        assert!(
            !s.tick().unwrap().stepped,
            "the scene holds still until the person answers"
        );
        assert_eq!(s.control(), Control::Asking);
        assert_eq!(s.frame().asking, Some(SwitchKind::Novelty));
    }
    s.command(keys(&["w"], 1));
    assert!(s.tick().unwrap().stepped);
    assert_eq!(s.control(), Control::Supervisor);
    assert_eq!(s.frame().action, vec![0.0, 0.0, 1.0, 0.0]);
    match s.frame().scene {
        harness::play::scene::Scene::Panda { arm, .. } => assert_eq!(arm.len(), 9),
        other => panic!("not a Panda scene: {other:?}"),
    }
}

#[test]
fn the_right_arrow_pushes_the_lander_right() {
    let vx_after = |k: &str| {
        let mut env = harness::env::make_env(EnvKind::Lander).unwrap();
        env.reset(3);
        let input = Input {
            keys: vec![k.to_string()],
            axes: Vec::new(),
        };
        let action = harness::play::input::action_of(EnvKind::Lander, &input);
        let mut obs = Vec::new();
        for _ in 0..15 {
            obs = env.step(&action).unwrap().obs;
        }
        obs[2]
    };
    assert!(vx_after("ArrowRight") > vx_after("ArrowLeft") + 0.05);
}

#[test]
fn a_robot_relabels_requeried_blocks_on_a_replay_and_replay_reproduces_them() {
    let out = temp_file("lander-relabel");
    let mut config = small_config(EnvKind::Lander, Method::Full, 1001);
    config.requery = RequeryPolicy::AskExpert;
    // A fixed step threshold below the noise, and a requery from the first outlier on: most
    // supported blocks of zero-mean noisy labels are requeried.
    config.settings = config.settings.merged(
        &SettingOverrides::from_pairs(&[
            "consensus.noise_kappa=0",
            "consensus.tau_a=0.3",
            "consensus.chunk_frac=0.01",
            "consensus.chunk_support=1",
        ])
        .unwrap(),
    );
    let mut runner = Runner::start(RunnerConfig {
        config,
        robot: Some(NoiseSpec { sigma: 0.3, p: 1.0 }.into()),
        out: out.clone(),
        synchronous: true,
    })
    .unwrap();
    let (mut ticks, mut replay_frames) = (0, 0);
    let mut shown = Vec::new();
    while runner.totals().episodes < 4 || !runner.settled() {
        let messages = runner.tick().unwrap();
        if runner.relabelling() {
            replay_frames += 1;
        }
        for m in messages {
            if let harness::play::runner::Message::Frame(f) = m {
                if let Some(r) = f.relabel {
                    assert_eq!(f.control, Control::Relabel);
                    assert!(!r.waiting, "a robot starts the replay at once");
                    shown.push((r.episode, f.step));
                }
            }
        }
        ticks += 1;
        assert!(ticks < 40_000, "the episodes never ended");
    }
    let totals = runner.stop().unwrap();
    let data = read_session(&out).unwrap();
    assert_eq!(data.header.format, harness::play::FORMAT);
    assert!(!data.relabels.is_empty(), "no block was requeried");
    assert!(replay_frames > 0);
    // Every relabelled block was replayed on the page step by step, at one step per tick.
    let mut expected = Vec::new();
    for r in &data.relabels {
        let labels = r.actions.as_ref().expect("a robot never declines");
        assert_eq!(labels.len(), r.len);
        assert_eq!(r.time_ms.len(), r.len);
        assert_eq!(r.truth.as_ref().unwrap().clean.len(), r.len);
        expected.extend((r.start..r.start + r.len).map(|t| (r.index, t)));
        // The filter admitted the new labels for the block, not the originals.
        let d = data.decisions.iter().find(|d| d.index == r.index).unwrap();
        let block = d
            .blocks
            .iter()
            .find(|b| b["start"] == r.start && b["len"] == r.len)
            .unwrap();
        assert_eq!(block["outcome"], "requery_answered", "{block}");
        for (i, label) in labels.iter().enumerate() {
            let admitted = d.admitted.iter().find(|l| l.step == r.start + i).unwrap();
            assert_eq!(&admitted.action, label);
        }
        let ep = data.episodes.iter().find(|e| e.index == r.index).unwrap();
        assert_ne!(
            &ep.actions[r.start..r.start + r.len],
            &labels[..],
            "the episode keeps its original labels"
        );
    }
    // Each replayed state is shown once before it is labelled, and once more after the last.
    shown.dedup();
    assert_eq!(shown, expected);
    let relabelled: usize = data.relabels.iter().map(|r| r.len).sum();
    assert_eq!(totals.filter.requery_expert_steps, relabelled as u64);

    // The recorded rule, with the recorded relabels, reproduces every decision.
    let same = replay(&data, &data.header.config).unwrap();
    let c = same.recorded.clone().unwrap();
    assert_eq!((c.identical, c.first_difference), (c.compared, None));
    assert_eq!(same.relabels.answered, data.relabels.len() as u64);
    assert_eq!(same.relabels.unrecorded, 0);
    // Without them the requeried blocks are dropped: the decisions differ.
    let mut stripped = data.clone();
    stripped.relabels.clear();
    let dropped = replay(&stripped, &data.header.config).unwrap();
    assert!(dropped.relabels.unrecorded > 0);
    let c = dropped.recorded.unwrap();
    assert!(c.identical < c.compared);
    let _ = std::fs::remove_file(&out);
}
