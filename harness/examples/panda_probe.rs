//! Prints the control-tracking figures of the Panda environment for one physics setting
//! (used to compare sub-stepping choices): end-effector travel per step for unit actions,
//! gripper widths, resting-cube drift, and whether a lifted cube stays in the gripper.
//!
//! `SUB=<physics steps per env step> IT=<solver iterations> cargo run --release -p harness --example panda_probe`

use harness::env::panda::{PandaConfig, PandaExpert, PandaPhase, PandaPickAndPlace};
use harness::env::Env;

fn cfg() -> PandaConfig {
    let mut cfg = PandaConfig::default();
    if let Some(n) = std::env::var("SUB")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        cfg.substeps = n;
        cfg.dt = 0.04 / n as f32;
    }
    if let Some(n) = std::env::var("IT")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        cfg.solver_iterations = n;
    }
    if let Some(n) = std::env::var("PGS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        cfg.pgs_iterations = n;
    }
    let f = |name: &str, v: &mut f32| {
        if let Some(x) = std::env::var(name).ok().and_then(|s| s.parse().ok()) {
            *v = x;
        }
    };
    f("AK", &mut cfg.arm_stiffness);
    f("AD", &mut cfg.arm_damping);
    f("AA", &mut cfg.arm_armature);
    cfg
}

fn main() {
    let mut env = PandaPickAndPlace::with_config(cfg()).expect("valid config");
    let obs = env.reset_with_layout([0.1, 0.12], [-0.2, -0.2, 0.3]);
    println!("neutral ee {:.4?}", &obs[0..3]);
    for (name, a) in [
        ("+x", [1.0, 0.0, 0.0, 0.0]),
        ("+z", [0.0, 0.0, 1.0, 0.0]),
        ("-y", [0.0, -1.0, 0.0, 0.0]),
    ] {
        let mut obs = env.reset_with_layout([0.1, 0.12], [-0.2, -0.2, 0.3]);
        let mut d = Vec::new();
        for _ in 0..5 {
            let s = env.step(&a).expect("step");
            d.push([s.obs[0] - obs[0], s.obs[1] - obs[1], s.obs[2] - obs[2]]);
            obs = s.obs;
        }
        println!("{name}: per-step displacement {:.4?}", d);
    }
    env.reset_with_layout([0.1, 0.12], [-0.2, -0.2, 0.3]);
    let mut widths = Vec::new();
    for a3 in [1.0, 1.0, 1.0, -1.0, -1.0, -1.0] {
        widths.push(env.step(&[0.0, 0.0, 0.0, a3]).expect("step").obs[6]);
    }
    println!("gripper widths (open x3, close x3) {:.4?}", widths);
    let obs0 = env.reset_with_layout([0.1, 0.12], [-0.2, -0.2, 0.3]);
    let mut obs = obs0.clone();
    for _ in 0..50 {
        obs = env.step(&[0.0; 4]).expect("step").obs;
    }
    let drift =
        ((obs[7] - obs0[7]).powi(2) + (obs[8] - obs0[8]).powi(2) + (obs[9] - obs0[9]).powi(2))
            .sqrt();
    println!("resting cube drift over 50 steps {:.6} m", drift);

    // Grasp with the expert, lift 0.1 m, hold 30 steps.
    let expert = PandaExpert::default();
    let mut obs = env.reset_with_layout([0.05, -0.05], [0.2, 0.2, 0.3]);
    let mut t = 0;
    while expert.decide(&obs).map(|(_, p)| p) != Some(PandaPhase::Carry) && t < 40 {
        let (a, _) = expert.decide(&obs).expect("obs");
        obs = env.step(&a).expect("step").obs;
        t += 1;
    }
    println!(
        "grasped after {t} steps, width {:.4}, ee {:.3?} cube {:.3?}",
        obs[6],
        &obs[0..3],
        &obs[7..10]
    );
    let z0 = obs[2];
    while obs[2] < z0 + 0.1 && t < 45 {
        obs = env.step(&[0.0, 0.0, 1.0, -1.0]).expect("step").obs;
        t += 1;
    }
    let mut max_sep = 0.0f32;
    for _ in 0..30 {
        obs = env.step(&[0.0, 0.0, 0.0, -1.0]).expect("step").obs;
        let sep =
            ((obs[0] - obs[7]).powi(2) + (obs[1] - obs[8]).powi(2) + (obs[2] - obs[9]).powi(2))
                .sqrt();
        max_sep = max_sep.max(sep);
        if std::env::var("VERBOSE").is_ok() {
            println!(
                "  hold ee z {:.4} cube z {:.4} width {:.4}",
                obs[2], obs[9], obs[6]
            );
        }
    }
    println!(
        "lifted to ee z {:.3}, cube z {:.3}; max ee-cube distance over 30 held steps {:.4}",
        obs[2], obs[9], max_sep
    );
}
