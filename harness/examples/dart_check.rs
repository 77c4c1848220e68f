//! A DART check (Laskey et al., 2017; issue 29, item 1): behaviour cloning on expert demonstrations
//! whose *executed* actions carry the harness's Gaussian noise while the *stored label* is the clean
//! expert action at the visited state, evaluated without noise.
//!
//! ```sh
//! CARGO_TARGET_DIR=/work/target-dart cargo run --release -p harness --example dart_check -- \
//!     --env panda --demos 10,30,100 --sigmas 0,0.1,0.3,0.5 --seeds 1000,1001,1002
//! ```
//!
//! Everything but the label is the harness's own `bc` run at the default (paper) settings: the
//! demos come from the run's `DEMO_ENV` layouts with the `DEMO_NOISE` generator and
//! [`NoiseSpec::corrupt`] (σ on every action dimension, the Panda gripper included, p = 1, then
//! clipped to [-1, 1]); the ensemble is `EnsemblePolicy` with `Settings::defaults(env, paper)`
//! (`ensemble`, `bc_initial_steps`) from the `POLICY_INIT`/`POLICY_TRAIN` generators; the
//! evaluation is the run's final evaluation (`final_eval_episodes` layouts of `FINAL_EVAL_ENV`,
//! skipping layouts solved at reset, ensemble mean, no noise). The stream numbers are those of
//! `harness/src/run/seeds.rs`, so the `noisy` label column reproduces
//! `consistency-il run --method bc --demo-noise σ --demos N --seed S` (checked with `--verify`).
//!
//! Columns per (env, N, σ): success of the learner with clean labels (`clean`, DART) and with the
//! executed noisy labels (`noisy`, the harness's demo-noise semantics), mean over seeds; and, with
//! `--phases` (Panda), where the learner's evaluation episodes fail and what the demos contain.
//!
//! `--check-alignment`: drives the harness's own ThriftyDAgger/oracle loop (`Trainer`) at executed
//! feedback noise and checks that the clean label stored for step t is the expert's action at the
//! policy observation of step t (the Panda expert reads only those 22 values).

use harness::env::panda::{obs_index as ix, PandaExpert, PandaPhase, SUCCESS_DISTANCE};
use harness::env::{make_env, make_expert, Env, EnvKind, Expert};
use harness::models::EnsemblePolicy;
use harness::noise::NoiseSpec;
use harness::run::{derive_seed, Method, NoiseSemantics, Profile, RunConfig, Settings, Trainer};
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::collections::BTreeMap;

// harness/src/run/seeds.rs, `stream`.
const DEMO_ENV: u64 = 1;
const DEMO_NOISE: u64 = 2;
const POLICY_INIT: u64 = 6;
const POLICY_TRAIN: u64 = 7;
const FINAL_EVAL_ENV: u64 = 12;

/// Input ablation (`DART_MASK=3-6,13-19`, half-open ranges of policy-observation indices): the
/// masked inputs are set to 0 in training and evaluation alike. Unset: the harness's inputs.
fn masked(obs: &[f32]) -> Vec<f32> {
    let mut o = obs.to_vec();
    if let Ok(spec) = std::env::var("DART_MASK") {
        for r in spec.split(',').filter(|r| !r.is_empty()) {
            let (a, b) = r.split_once('-').expect("range a-b");
            let (a, b): (usize, usize) = (a.parse().unwrap(), b.parse().unwrap());
            for v in &mut o[a.min(obs.len())..b.min(obs.len())] {
                *v = 0.0;
            }
        }
    }
    o
}

fn rng(seed: u64, stream: u64, index: u64) -> StdRng {
    StdRng::seed_from_u64(derive_seed(seed, stream, index))
}

/// One recorded episode: full observations o_0..o_T, clean and executed actions, success.
struct Episode {
    obs: Vec<Vec<f32>>,
    clean: Vec<Vec<f32>>,
    executed: Vec<Vec<f32>>,
    success: bool,
}

/// What an episode's actor returns at an observation: the executed action and, for demos, the clean
/// expert action.
type Act<'a> = dyn FnMut(&[f32]) -> (Vec<f32>, Option<Vec<f32>>) + 'a;

/// One episode from `seed`: `act(obs)` gives (executed action, clean action or none).
fn episode(env: &mut dyn Env, seed: u64, act: &mut Act<'_>) -> Episode {
    let mut obs = env.reset(seed);
    let mut ep = Episode {
        obs: vec![obs.clone()],
        clean: vec![],
        executed: vec![],
        success: false,
    };
    let mut ret = 0.0f64;
    for _ in 0..env.max_episode_steps().max(1) {
        let (executed, clean) = act(&obs);
        let step = env.step(&executed).expect("step");
        ep.clean.extend(clean);
        ep.executed.push(executed);
        ret += step.reward as f64;
        obs = step.obs.clone();
        ep.obs.push(step.obs.clone());
        if step.terminated || step.truncated {
            ep.success = env.episode_success(ret, &step);
            break;
        }
    }
    ep
}

/// An expert demo: the clean action corrupted by `noise` is executed, both are recorded.
fn demo(
    env: &mut dyn Env,
    expert: &dyn Expert,
    seed: u64,
    noise: &NoiseSpec,
    noise_rng: &mut StdRng,
) -> Episode {
    let (low, high) = env.action_bounds();
    episode(env, seed, &mut |obs| {
        let clean = expert.act(obs);
        let label = noise
            .corrupt(&clean, &low, &high, noise_rng)
            .expect("noise");
        (label.action, Some(clean))
    })
}

/// Final-evaluation layouts of run `seed` (as `final_evaluation`: skip layouts solved at reset).
fn eval_layouts(env: &mut dyn Env, seed: u64, episodes: usize) -> Vec<u64> {
    let mut out = Vec::new();
    let mut j = 0u64;
    while out.len() < episodes && j < 100_000 {
        let s = derive_seed(seed, FINAL_EVAL_ENV, j);
        j += 1;
        let obs = env.reset(s);
        if !env.solved_at_reset(&obs) {
            out.push(s);
        }
    }
    out
}

/// A robot-only episode with the ensemble mean (one row at a time; the harness batches the rows,
/// bit-identical by its own test).
fn robot(env: &mut dyn Env, policy: &EnsemblePolicy, seed: u64) -> Episode {
    let s_dim = env.policy_obs_dim();
    episode(env, seed, &mut |obs| {
        let out = policy.predict(&masked(&obs[..s_dim])).expect("predict");
        (out.mean, None)
    })
}

fn train(
    env: &dyn Env,
    settings: &Settings,
    seed: u64,
    demos: &[Episode],
    clean_labels: bool,
) -> EnsemblePolicy {
    let (s_dim, a_dim) = (env.policy_obs_dim(), env.act_dim());
    let (low, high) = env.action_bounds();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for d in demos {
        for t in 0..d.executed.len() {
            x.extend_from_slice(&masked(&d.obs[t][..s_dim]));
            y.extend_from_slice(if clean_labels {
                &d.clean[t]
            } else {
                &d.executed[t]
            });
        }
    }
    fit(settings, seed, (s_dim, a_dim), (&low, &high), &x, &y)
}

/// The harness's BC at `settings` on (x, y), from the generators of run `seed`.
fn fit(
    settings: &Settings,
    seed: u64,
    (s_dim, a_dim): (usize, usize),
    (low, high): (&[f32], &[f32]),
    x: &[f32],
    y: &[f32],
) -> EnsemblePolicy {
    let mut policy = EnsemblePolicy::new(
        s_dim,
        a_dim,
        low,
        high,
        settings.ensemble,
        &mut rng(seed, POLICY_INIT, 0),
    )
    .expect("ensemble");
    policy
        .train(
            x,
            y,
            settings.bc_initial_steps,
            &mut rng(seed, POLICY_TRAIN, 0),
        )
        .expect("train");
    policy
}

// ---------------------------------------------------------------------------------------------
// Panda phases, from the state.

fn v3(o: &[f32], i: usize) -> [f32; 3] {
    [o[i], o[i + 1], o[i + 2]]
}
fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}
const CUBE_HALF: f32 = 0.02;
/// Reached: grasp target within the expert's hold distance (2 cm) of the cube centre.
fn reached(o: &[f32]) -> bool {
    dist(v3(o, ix::EE_POS), v3(o, ix::OBJ_POS)) < 0.02
}
/// Grasped: reached and the finger width in the expert's holding band (3-5 cm, the 4 cm cube
/// between the fingers).
fn grasped(o: &[f32]) -> bool {
    reached(o) && o[ix::WIDTH] > 0.03 && o[ix::WIDTH] < 0.05
}
/// Lifted: grasped with the cube's centre 1 cm or more above its resting height.
fn lifted(o: &[f32]) -> bool {
    grasped(o) && o[ix::OBJ_POS + 2] > CUBE_HALF + 0.01
}
fn at_goal(o: &[f32]) -> bool {
    dist(v3(o, ix::OBJ_POS), v3(o, ix::GOAL)) < SUCCESS_DISTANCE
}
fn tip(o: &[f32]) -> f32 {
    o[ix::OBJ_ROT].abs().max(o[ix::OBJ_ROT + 1].abs())
}

/// The furthest milestone of an episode: 0 none, 1 reached, 2 grasped, 3 lifted, 4 success.
fn furthest(ep: &Episode) -> usize {
    if ep.success {
        return 4;
    }
    let mut m = 0;
    for o in &ep.obs {
        m = m.max(if lifted(o) {
            3
        } else if grasped(o) {
            2
        } else if reached(o) {
            1
        } else {
            0
        });
    }
    m
}

#[derive(Default, Clone)]
struct DemoStats {
    episodes: usize,
    steps: usize,
    success: usize,
    truncated: usize,
    /// Episodes in which a held cube was lost away from the goal (grasped at t-1, not at t, cube
    /// not at the goal), and such events.
    drop_episodes: usize,
    drops: usize,
    /// Episodes in which the cube moved ≥ 2 cm in xy before it was first grasped.
    pushed: usize,
    /// Episodes in which the cube tilted by more than 0.2 rad (roll or pitch).
    tipped: usize,
    /// Episodes in which the cube left the workspace the goal and spawn share (|x|,|y| > 0.25 m).
    out_of_reach: usize,
    /// Steps by expert phase (approach, descend, grasp, carry).
    phase_steps: [usize; 4],
    /// Steps grasped.
    grasped_steps: usize,
    /// Steps with the fingers closed below 3 cm near the cube (a missed or lost grasp).
    closed_near_cube: usize,
    /// Finger widths of all steps (for quantiles).
    widths: Vec<f32>,
    /// Finger widths of the grasp phase (expert's phase 2).
    grasp_widths: Vec<f32>,
    /// Steps over the cube's neighbourhood (xy < 2 cm, 1.5-6 cm above its centre): count, labelled
    /// descend (expert phase 1), Σ clean a_z; and the same within xy < 1 cm.
    near: [(usize, usize, f64); 2],
    /// |executed - clean| of the gripper dimension, summed.
    gripper_dev: f64,
    /// Steps at which the executed gripper action has the opposite sign of the clean one.
    gripper_flips: usize,
}

fn demo_stats(demos: &[Episode], expert: &PandaExpert) -> DemoStats {
    let mut s = DemoStats::default();
    for d in demos {
        s.episodes += 1;
        s.steps += d.executed.len();
        s.success += d.success as usize;
        s.truncated += (!d.success) as usize;
        let start = v3(&d.obs[0], ix::OBJ_POS);
        let (mut ever_grasped, mut pushed, mut tipped, mut out, mut drops) =
            (false, false, false, false, 0);
        for (t, o) in d.obs.iter().enumerate() {
            let g = grasped(o);
            if t > 0 && grasped(&d.obs[t - 1]) && !g && !at_goal(o) {
                drops += 1;
            }
            ever_grasped |= g;
            let c = v3(o, ix::OBJ_POS);
            if !ever_grasped
                && ((c[0] - start[0]).powi(2) + (c[1] - start[1]).powi(2)).sqrt() > 0.02
            {
                pushed = true;
            }
            tipped |= tip(o) > 0.2;
            out |= c[0].abs() > 0.25 || c[1].abs() > 0.25;
            if t < d.executed.len() {
                let phase = expert.decide(o).map_or(0, |(_, p)| p as usize);
                s.phase_steps[phase] += 1;
                s.grasped_steps += g as usize;
                let w = o[ix::WIDTH];
                s.widths.push(w);
                if phase == PandaPhase::Grasp as usize {
                    s.grasp_widths.push(w);
                }
                if w < 0.03 && dist(v3(o, ix::EE_POS), c) < 0.03 {
                    s.closed_near_cube += 1;
                }
                let ee = v3(o, ix::EE_POS);
                let xy = ((ee[0] - c[0]).powi(2) + (ee[1] - c[1]).powi(2)).sqrt();
                let above = ee[2] - c[2];
                if (0.015..0.06).contains(&above) {
                    for (k, lim) in [0.02f32, 0.01].into_iter().enumerate() {
                        if xy < lim {
                            s.near[k].0 += 1;
                            s.near[k].1 += (phase == PandaPhase::Descend as usize) as usize;
                            s.near[k].2 += d.clean[t][2] as f64;
                        }
                    }
                }
                let (e, cl) = (d.executed[t][3], d.clean[t][3]);
                s.gripper_dev += (e - cl).abs() as f64;
                s.gripper_flips += (e * cl < 0.0) as usize;
            }
        }
        s.drops += drops;
        s.drop_episodes += (drops > 0) as usize;
        s.pushed += pushed as usize;
        s.tipped += tipped as usize;
        s.out_of_reach += out as usize;
    }
    s
}

fn merge(a: &mut DemoStats, b: DemoStats) {
    a.episodes += b.episodes;
    a.steps += b.steps;
    a.success += b.success;
    a.truncated += b.truncated;
    a.drop_episodes += b.drop_episodes;
    a.drops += b.drops;
    a.pushed += b.pushed;
    a.tipped += b.tipped;
    a.out_of_reach += b.out_of_reach;
    for i in 0..4 {
        a.phase_steps[i] += b.phase_steps[i];
    }
    a.grasped_steps += b.grasped_steps;
    a.closed_near_cube += b.closed_near_cube;
    a.widths.extend(b.widths);
    a.grasp_widths.extend(b.grasp_widths);
    a.gripper_dev += b.gripper_dev;
    for k in 0..2 {
        a.near[k].0 += b.near[k].0;
        a.near[k].1 += b.near[k].1;
        a.near[k].2 += b.near[k].2;
    }
    a.gripper_flips += b.gripper_flips;
}

fn quantiles(v: &mut [f32]) -> String {
    if v.is_empty() {
        return "-".into();
    }
    v.sort_by(f32::total_cmp);
    let q = |p: f32| v[((v.len() - 1) as f32 * p).round() as usize] * 100.0;
    format!("{:.1}/{:.1}/{:.1}", q(0.1), q(0.5), q(0.9))
}

/// Learner evaluation: failures by furthest milestone and the on-policy label error by expert phase.
#[derive(Default, Clone)]
struct EvalStats {
    episodes: usize,
    furthest: [usize; 5],
    /// Per expert phase at the learner's states: (steps, Σ‖π − a*‖² over xyz, Σ (π₃ − a*₃)²).
    phase_err: [(usize, f64, f64); 4],
    /// Learner steps at which the gripper action has the opposite sign of the expert's.
    gripper_flips: usize,
    steps: usize,
    /// Mean learner gripper action in the expert's grasp and carry phases (sums).
    grip_sum: [f64; 4],
    /// Σ learner z action and Σ expert z action by expert phase.
    z_sum: [(f64, f64); 4],
    /// Σ over episodes of the final grasp-target height above the cube centre and xy distance (m).
    end_height: f64,
    end_xy: f64,
}

fn eval_stats(eps: &[Episode], expert: &PandaExpert) -> EvalStats {
    let mut s = EvalStats::default();
    for ep in eps {
        s.episodes += 1;
        s.furthest[furthest(ep)] += 1;
        let last = ep.obs.last().expect("obs");
        let (ee, c) = (v3(last, ix::EE_POS), v3(last, ix::OBJ_POS));
        s.end_height += (ee[2] - c[2]) as f64;
        s.end_xy += ((ee[0] - c[0]).powi(2) + (ee[1] - c[1]).powi(2)).sqrt() as f64;
        for (t, a) in ep.executed.iter().enumerate() {
            let Some((star, phase)) = expert.decide(&ep.obs[t]) else {
                continue;
            };
            let p = phase as usize;
            let xyz: f64 = (0..3).map(|k| ((a[k] - star[k]) as f64).powi(2)).sum();
            s.phase_err[p].0 += 1;
            s.phase_err[p].1 += xyz;
            s.phase_err[p].2 += ((a[3] - star[3]) as f64).powi(2);
            s.grip_sum[p] += a[3] as f64;
            s.z_sum[p].0 += a[2] as f64;
            s.z_sum[p].1 += star[2] as f64;
            s.gripper_flips += (a[3] * star[3] < 0.0) as usize;
            s.steps += 1;
        }
    }
    s
}

fn merge_eval(a: &mut EvalStats, b: EvalStats) {
    a.episodes += b.episodes;
    for i in 0..5 {
        a.furthest[i] += b.furthest[i];
    }
    for i in 0..4 {
        a.phase_err[i].0 += b.phase_err[i].0;
        a.phase_err[i].1 += b.phase_err[i].1;
        a.phase_err[i].2 += b.phase_err[i].2;
        a.grip_sum[i] += b.grip_sum[i];
        a.z_sum[i].0 += b.z_sum[i].0;
        a.z_sum[i].1 += b.z_sum[i].1;
    }
    a.gripper_flips += b.gripper_flips;
    a.steps += b.steps;
    a.end_height += b.end_height;
    a.end_xy += b.end_xy;
}

// ---------------------------------------------------------------------------------------------

fn list<T: std::str::FromStr>(s: &str) -> Vec<T> {
    s.split(',')
        .map(|x| x.trim().parse().ok().expect("list value"))
        .collect()
}

/// `--check-alignment`: the harness's oracle loop at executed feedback noise σ; for every expert
/// step of the collected episodes, the stored clean label must equal the expert's action at the
/// stored policy observation of the same step (and differ from the action at t+1 in general).
fn check_alignment(seed: u64, sigma: f32) {
    let kind = EnvKind::Panda;
    let mut config = RunConfig::new(kind, Method::Oracle);
    config.seed = seed;
    config.feedback_noise = NoiseSpec { sigma, p: 1.0 }.into();
    config.noise_semantics = NoiseSemantics::Executed;
    let run = config.resolve().expect("config");
    let (mut env, expert) = (make_env(kind).unwrap(), make_expert(kind).unwrap());
    let mut trainer = Trainer::bootstrap(run, env.as_mut(), expert.as_ref(), &|_| {}).unwrap();
    let (s_dim, a_dim) = (22, 4);
    let (mut same, mut shifted, mut steps, mut labels_equal_executed) = (0, 0, 0, 0);
    for _ in 0..8 {
        let r = trainer.collect_episode().unwrap();
        let (pobs, clean, acts, flags) = (
            r.policy_obs(),
            r.clean_actions(),
            r.actions(),
            r.expert_flags(),
        );
        for t in 0..r.len() {
            if !flags[t] {
                continue;
            }
            steps += 1;
            let at_t = expert.act(&pobs[t * s_dim..(t + 1) * s_dim]);
            let at_next = expert.act(&pobs[(t + 1) * s_dim..(t + 2) * s_dim]);
            let stored = &clean[t * a_dim..(t + 1) * a_dim];
            same += (stored == &at_t[..]) as usize;
            shifted += (stored == &at_next[..]) as usize;
            labels_equal_executed += (stored == &acts[t * a_dim..(t + 1) * a_dim]) as usize;
        }
        trainer.admit_episode(&r).unwrap();
    }
    println!(
        "alignment (seed {seed}, executed sigma {sigma}): {steps} expert steps; stored clean label == expert(pobs[t]) at {same}, == expert(pobs[t+1]) at {shifted}, == the executed label at {labels_equal_executed}"
    );
}

/// `--train-file demos.json --save policy.safetensors [--labels clean|executed] [--seeds S]`: the
/// same BC (Panda defaults, generators of run seed S) on demos collected elsewhere
/// (scripts/dart_check_peer.py: `pobs` flat × 22, `clean` and `executed` flat × 4).
fn train_file(path: &str, save: &str, seed: u64, clean_labels: bool) {
    let text = std::fs::read_to_string(path).expect("read demos");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let floats = |k: &str| -> Vec<f32> {
        v[k].as_array()
            .expect(k)
            .iter()
            .map(|x| x.as_f64().expect("number") as f32)
            .collect()
    };
    let x = floats("pobs");
    let y = floats(if clean_labels { "clean" } else { "executed" });
    let settings = Settings::defaults(EnvKind::Panda, Profile::Paper);
    let (s_dim, a_dim) = (22, 4);
    assert_eq!(x.len() / s_dim, y.len() / a_dim);
    let policy = fit(
        &settings,
        seed,
        (s_dim, a_dim),
        (&[-1.0; 4], &[1.0; 4]),
        &x,
        &y,
    );
    policy.save(save).expect("save");
    eprintln!(
        "trained on {} steps ({} labels), saved {save}",
        x.len() / s_dim,
        if clean_labels { "clean" } else { "executed" }
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |name: &str, default: &str| -> String {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
            .unwrap_or_else(|| default.to_string())
    };
    let has = |name: &str| args.iter().any(|a| a == name);
    if let Some(path) = args
        .iter()
        .position(|a| a == "--train-file")
        .and_then(|i| args.get(i + 1))
    {
        train_file(
            path,
            &get("--save", "policy.safetensors"),
            get("--seeds", "1000").parse().expect("one seed"),
            get("--labels", "clean") == "clean",
        );
        return;
    }
    if has("--check-alignment") {
        for seed in list::<u64>(&get("--seeds", "1000")) {
            check_alignment(seed, get("--sigma", "0.3").parse().unwrap());
        }
        return;
    }
    let kind: EnvKind = get("--env", "panda").parse().expect("env");
    let ns: Vec<usize> = list(&get("--demos", "10,30,100"));
    let sigmas: Vec<f32> = list(&get("--sigmas", "0,0.1,0.3,0.5"));
    let seeds: Vec<u64> = list(&get("--seeds", "1000,1001,1002"));
    let phases = has("--phases") && kind == EnvKind::Panda;
    let mut settings = Settings::defaults(kind, Profile::Paper);
    // Budget ablation (`DART_STEPS=5000`): more BC gradient steps than the harness's default.
    if let Some(steps) = std::env::var("DART_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        settings.bc_initial_steps = steps;
    }
    let mut env = make_env(kind).expect("env");
    // Expert ablation (`DART_XY_TOL=0.03`, Panda): the scripted expert's xy tolerance for "over the
    // cube" (default 1 cm) for the demos, their labels and the phase statistics.
    let mut panda_expert = PandaExpert::default();
    if let Some(tol) = std::env::var("DART_XY_TOL")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        panda_expert.xy_tolerance = tol;
    }
    // Expert ablation (`DART_FUNNEL=1`, Panda): the continuous approach of `Funnel`.
    if std::env::var("DART_FUNNEL").is_ok_and(|v| v == "1") {
        panda_expert.funnel = Some(harness::env::panda::Funnel::default());
    }
    let expert: Box<dyn Expert> = if kind == EnvKind::Panda {
        Box::new(panda_expert)
    } else {
        make_expert(kind).expect("expert")
    };
    println!(
        "# DART check: env {kind}, BC at the paper defaults (bc_initial_steps {}, ensemble {:?}), final evaluation {} episodes, seeds {seeds:?}, masked inputs {:?}, Panda xy tolerance {:?}",
        settings.bc_initial_steps,
        settings.ensemble,
        settings.final_eval_episodes,
        std::env::var("DART_MASK").unwrap_or_default(),
        std::env::var("DART_XY_TOL").unwrap_or_default()
    );
    println!("N\tsigma\tseed\texpert_success\tclean_label\tnoisy_label");
    // (N, σ) -> (clean successes, noisy successes, episodes, expert successes, demos)
    let mut table: BTreeMap<(usize, u32), [f64; 5]> = BTreeMap::new();
    let mut dstats: BTreeMap<(usize, u32), DemoStats> = BTreeMap::new();
    let mut estats: BTreeMap<(usize, u32, bool), EvalStats> = BTreeMap::new();
    for &seed in &seeds {
        let layouts = eval_layouts(env.as_mut(), seed, settings.final_eval_episodes);
        let n_max = *ns.iter().max().unwrap();
        for &sigma in &sigmas {
            let noise = if sigma == 0.0 {
                NoiseSpec::CLEAN
            } else {
                NoiseSpec { sigma, p: 1.0 }
            };
            // The harness draws demo i from DEMO_ENV index i and one noise generator for all demos
            // in order, so the first N of N_max demos are the N-demo run's demos.
            let mut noise_rng = rng(seed, DEMO_NOISE, 0);
            let demos: Vec<Episode> = (0..n_max)
                .map(|i| {
                    demo(
                        env.as_mut(),
                        expert.as_ref(),
                        derive_seed(seed, DEMO_ENV, i as u64),
                        &noise,
                        &mut noise_rng,
                    )
                })
                .collect();
            for &n in &ns {
                let key = (n, (sigma * 1000.0).round() as u32);
                let mut row = [0.0; 5];
                for (c, clean_labels) in [(0usize, true), (1, false)] {
                    if has("--data-only") {
                        continue;
                    }
                    if sigma == 0.0 && !clean_labels {
                        row[1] = row[0];
                        continue;
                    }
                    let policy = train(&*env, &settings, seed, &demos[..n], clean_labels);
                    let eps: Vec<Episode> = layouts
                        .iter()
                        .map(|&s| robot(env.as_mut(), &policy, s))
                        .collect();
                    row[c] = eps.iter().filter(|e| e.success).count() as f64;
                    if phases {
                        let st = eval_stats(&eps, &panda_expert);
                        merge_eval(estats.entry((key.0, key.1, clean_labels)).or_default(), st);
                        if sigma == 0.0 {
                            let st = eval_stats(&eps, &panda_expert);
                            merge_eval(estats.entry((key.0, key.1, false)).or_default(), st);
                        }
                    }
                }
                row[2] = layouts.len() as f64;
                row[3] = demos[..n].iter().filter(|d| d.success).count() as f64;
                row[4] = n as f64;
                println!(
                    "{n}\t{sigma}\t{seed}\t{:.3}\t{:.3}\t{:.3}",
                    row[3] / row[4],
                    row[0] / row[2],
                    row[1] / row[2]
                );
                let e = table.entry(key).or_insert([0.0; 5]);
                for i in 0..5 {
                    e[i] += row[i];
                }
                if phases {
                    merge(
                        dstats.entry(key).or_default(),
                        demo_stats(&demos[..n], &panda_expert),
                    );
                }
            }
        }
    }
    println!(
        "\n## Mean over {} seed(s): learner success (no noise at evaluation)",
        seeds.len()
    );
    println!("| N | σ | noisy expert success (demos) | BC, clean labels (DART) | BC, executed labels (harness bc) |");
    println!("|---|---|---|---|---|");
    for (&(n, s), r) in &table {
        println!(
            "| {n} | {} | {:.1}% | {:.1}% | {:.1}% |",
            s as f32 / 1000.0,
            100.0 * r[3] / r[4],
            100.0 * r[0] / r[2],
            100.0 * r[1] / r[2]
        );
    }
    if !phases {
        return;
    }
    println!(
        "\n## Learner evaluation episodes by furthest milestone (failures end at the next one)"
    );
    println!("| N | σ | labels | episodes | never reached | reached, no grasp | grasped, no lift | lifted, not placed | success | on-policy ‖π−a*‖² xyz by phase app/desc/grasp/carry | (π₃−a*₃)² by phase | mean π₃ grasp/carry | gripper sign flips |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (&(n, s, clean), st) in &estats {
        let pct = |k: usize| 100.0 * st.furthest[k] as f64 / st.episodes.max(1) as f64;
        let pe = |i: usize, j: usize| {
            let (c, a, b) = st.phase_err[i];
            if c == 0 {
                "-".to_string()
            } else {
                format!("{:.2}", if j == 0 { a } else { b } / c as f64)
            }
        };
        let mg = |i: usize| {
            let c = st.phase_err[i].0;
            if c == 0 {
                "-".to_string()
            } else {
                format!("{:+.2}", st.grip_sum[i] / c as f64)
            }
        };
        println!(
            "| {n} | {} | {} | {} | {:.0}% | {:.0}% | {:.0}% | {:.0}% | {:.0}% | {}/{}/{}/{} | {}/{}/{}/{} | {}/{} | {:.1}% |",
            s as f32 / 1000.0,
            if clean { "clean" } else { "executed" },
            st.episodes,
            pct(0),
            pct(1),
            pct(2),
            pct(3),
            pct(4),
            pe(0, 0),
            pe(1, 0),
            pe(2, 0),
            pe(3, 0),
            pe(0, 1),
            pe(1, 1),
            pe(2, 1),
            pe(3, 1),
            mg(2),
            mg(3),
            100.0 * st.gripper_flips as f64 / st.steps.max(1) as f64
        );
    }
    println!("\n## Learner evaluation episodes: descent (z action of learner / expert at the learner's states, by expert phase) and where episodes end");
    println!("| N | σ | labels | share of steps approach/descend | mean a_z approach (learner / expert) | mean a_z descend (learner / expert) | end: height above cube centre (cm) | end: xy distance (cm) |");
    println!("|---|---|---|---|---|---|---|---|");
    for (&(n, s, clean), st) in &estats {
        let steps = st.steps.max(1) as f64;
        let z = |i: usize| {
            let c = st.phase_err[i].0.max(1) as f64;
            format!("{:+.2} / {:+.2}", st.z_sum[i].0 / c, st.z_sum[i].1 / c)
        };
        let e = st.episodes.max(1) as f64;
        println!(
            "| {n} | {} | {} | {:.0}% / {:.0}% | {} | {} | {:.1} | {:.1} |",
            s as f32 / 1000.0,
            if clean { "clean" } else { "executed" },
            100.0 * st.phase_err[0].0 as f64 / steps,
            100.0 * st.phase_err[1].0 as f64 / steps,
            z(0),
            z(1),
            100.0 * st.end_height / e,
            100.0 * st.end_xy / e
        );
    }
    println!("\n## What the demos contain (all seeds pooled)");
    println!("| N | σ | demos | steps | success | drop episodes (drops) | pushed before grasp | tipped > 0.2 rad | cube out of reach | phase steps app/desc/grasp/carry | grasped steps | closed < 3 cm near cube | width p10/p50/p90 (cm) | width in grasp phase p10/p50/p90 | executed gripper sign ≠ clean |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (&(n, s), st) in dstats.iter_mut() {
        let e = st.episodes.max(1) as f64;
        let stp = st.steps.max(1) as f64;
        let ph: Vec<String> = st
            .phase_steps
            .iter()
            .map(|&c| format!("{:.0}", 100.0 * c as f64 / stp))
            .collect();
        println!(
            "| {n} | {} | {} | {} | {:.0}% | {:.0}% ({}) | {:.0}% | {:.0}% | {:.0}% | {}% | {:.0}% | {:.1}% | {} | {} | {:.1}% |",
            s as f32 / 1000.0,
            st.episodes,
            st.steps,
            100.0 * st.success as f64 / e,
            100.0 * st.drop_episodes as f64 / e,
            st.drops,
            100.0 * st.pushed as f64 / e,
            100.0 * st.tipped as f64 / e,
            100.0 * st.out_of_reach as f64 / e,
            ph.join("/"),
            100.0 * st.grasped_steps as f64 / stp,
            100.0 * st.closed_near_cube as f64 / stp,
            quantiles(&mut st.widths),
            quantiles(&mut st.grasp_widths),
            100.0 * st.gripper_flips as f64 / stp,
        );
    }
    println!(
        "\n## Labels over the cube in the demos (grasp target 1.5-6 cm above the cube centre)"
    );
    println!("| N | σ | steps xy < 2 cm | of them labelled descend | mean clean a_z | steps xy < 1 cm | labelled descend | mean clean a_z |");
    println!("|---|---|---|---|---|---|---|---|");
    for (&(n, s), st) in &dstats {
        let f = |k: usize| {
            let (c, d, z) = st.near[k];
            format!(
                "{c} | {:.0}% | {:+.2}",
                100.0 * d as f64 / c.max(1) as f64,
                z / c.max(1) as f64
            )
        };
        println!("| {n} | {} | {} | {} |", s as f32 / 1000.0, f(0), f(1));
    }
}
