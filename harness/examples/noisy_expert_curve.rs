//! The noisy-control curve: success of the plain P-controller expert (Panda) and of Gymnasium's
//! heuristic (lander) with executed, clipped Gaussian action noise, per noise level, with the
//! Panda's failure modes. `scripts/parity.sh` prints it next to panda-gym's and Gymnasium's.
//!
//! `cargo run --release -p harness --example noisy_expert_curve -- [--env panda|lander|both]
//! [--episodes N] [--seed S] [--sigmas 0,0.1,0.3,0.5] [--expert plain|project] [--wind W]
//! [--turbulence T] [--json]`
//!
//! Defaults: both environments, 200 episodes from seed 0, sigmas 0, 0.1, 0.3, 0.5, the plain
//! expert (`project`: the project's `PandaExpert`, which reopens a closed gripper over the cube), the
//! calm lander (`--wind`/`--turbulence`: Gymnasium's `wind_power`/`turbulence_power`, lander only). `--json`
//! prints one JSON object instead of the table. Panda physics settings can be overridden for
//! experiments with the environment variables `SUB` (physics steps per env step), `IT` (solver
//! iterations), `PGS` (PGS sweeps), `AK`/`AD`/`AA` (arm motor stiffness, damping, armature), `AG`
//! (arm gravity scale), `FK`/`FD`/`FM` (finger motor stiffness, damping, finger mass), `FA`/`FF`/`PF`
//! (finger armature, force limit, pad friction), `FC=0` (unclamped finger targets), `AJ` (arm
//! joint damping), `CF`/`CZ` (contact frequency and damping ratio).

use std::process::ExitCode;
use std::time::Instant;

use harness::env::panda::{PandaConfig, PandaPickAndPlace};
use harness::env::parity::{
    lander_noisy_expert, panda_noisy_curve_point, LanderCurvePoint, PandaCurvePoint,
    PandaProbeExpert,
};
use harness::env::{LunarLander, Wind};

fn config_from_env() -> PandaConfig {
    let mut cfg = PandaConfig::default();
    let f = |name: &str, v: &mut f32| {
        if let Some(x) = std::env::var(name).ok().and_then(|s| s.parse().ok()) {
            *v = x;
        }
    };
    f("CF", &mut cfg.contact_frequency);
    f("CZ", &mut cfg.contact_damping_ratio);
    f("AK", &mut cfg.arm_stiffness);
    f("AG", &mut cfg.arm_gravity_scale);
    f("AA", &mut cfg.arm_armature);
    f("AD", &mut cfg.arm_damping);
    f("FK", &mut cfg.finger_stiffness);
    f("FD", &mut cfg.finger_damping);
    f("FM", &mut cfg.finger_mass);
    f("FA", &mut cfg.finger_armature);
    f("FF", &mut cfg.finger_max_force);
    f("PF", &mut cfg.finger_friction);
    f("AJ", &mut cfg.arm_joint_damping);
    if let Ok(s) = std::env::var("FC") {
        cfg.clamp_finger_target = s != "0";
    }
    let u = |name: &str| {
        std::env::var(name)
            .ok()
            .and_then(|s| s.parse::<usize>().ok())
    };
    if let Some(n) = u("SUB") {
        cfg.substeps = n;
        cfg.dt = 0.04 / n.max(1) as f32;
    }
    if let Some(n) = u("IT") {
        cfg.solver_iterations = n;
    }
    if let Some(n) = u("PGS") {
        cfg.pgs_iterations = n;
    }
    cfg
}

struct Args {
    panda: bool,
    lander: bool,
    episodes: usize,
    seed: u64,
    sigmas: Vec<f32>,
    json: bool,
    expert: PandaProbeExpert,
    wind: f32,
    turbulence: f32,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        panda: true,
        lander: true,
        episodes: 200,
        seed: 0,
        sigmas: vec![0.0, 0.1, 0.3, 0.5],
        json: false,
        expert: PandaProbeExpert::Plain,
        wind: 0.0,
        turbulence: 0.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--env" => match value()?.as_str() {
                "panda" => (a.panda, a.lander) = (true, false),
                "lander" => (a.panda, a.lander) = (false, true),
                "both" => (a.panda, a.lander) = (true, true),
                other => return Err(format!("unknown env {other:?}")),
            },
            "--episodes" => a.episodes = value()?.parse().map_err(|e| format!("{e}"))?,
            "--seed" => a.seed = value()?.parse().map_err(|e| format!("{e}"))?,
            "--sigmas" => {
                a.sigmas = value()?
                    .split(',')
                    .map(|s| s.trim().parse::<f32>().map_err(|e| format!("{s}: {e}")))
                    .collect::<Result<_, _>>()?
            }
            "--json" => a.json = true,
            "--wind" => a.wind = value()?.parse().map_err(|e| format!("{e}"))?,
            "--turbulence" => a.turbulence = value()?.parse().map_err(|e| format!("{e}"))?,
            "--expert" => match value()?.as_str() {
                "plain" => a.expert = PandaProbeExpert::Plain,
                "project" => a.expert = PandaProbeExpert::Project,
                other => return Err(format!("unknown expert {other:?}")),
            },
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(a)
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("noisy_expert_curve: {e}");
            return ExitCode::from(2);
        }
    };
    let mut panda: Vec<PandaCurvePoint> = Vec::new();
    let mut lander: Vec<LanderCurvePoint> = Vec::new();
    let start = Instant::now();
    if args.panda {
        let mut env = match PandaPickAndPlace::with_config(config_from_env()) {
            Ok(e) => e,
            Err(e) => {
                eprintln!("noisy_expert_curve: {e}");
                return ExitCode::from(2);
            }
        };
        for &s in &args.sigmas {
            match panda_noisy_curve_point(&mut env, args.expert, s, args.episodes, args.seed) {
                Ok(p) => panda.push(p),
                Err(e) => {
                    eprintln!("noisy_expert_curve: {e}");
                    return ExitCode::from(2);
                }
            }
        }
    }
    if args.lander {
        let wind = Wind::new(args.wind, args.turbulence);
        let mut env = match wind.and_then(LunarLander::with_wind) {
            Ok(e) => e,
            Err(e) => {
                eprintln!("noisy_expert_curve: {e}");
                return ExitCode::from(2);
            }
        };
        for &s in &args.sigmas {
            match lander_noisy_expert(&mut env, s, args.episodes, args.seed) {
                Ok(p) => lander.push(p),
                Err(e) => {
                    eprintln!("noisy_expert_curve: {e}");
                    return ExitCode::from(2);
                }
            }
        }
    }
    let secs = start.elapsed().as_secs_f64();
    if args.json {
        let out = serde_json::json!({
            "episodes": args.episodes,
            "seed": args.seed,
            "expert": args.expert,
            "wind": args.wind,
            "turbulence": args.turbulence,
            "panda": panda,
            "lander": lander,
            "seconds": secs,
        });
        println!("{out}");
        return ExitCode::SUCCESS;
    }
    if !panda.is_empty() {
        println!(
            "Panda, {:?} P-controller expert, executed noise, {} episodes from seed {}",
            args.expert, args.episodes, args.seed
        );
        println!("sigma  success  never_lifted  dropped  carried_not_placed  mean_len");
        for p in &panda {
            let n = p.episodes.max(1) as f64;
            println!(
                "{:>5.2}  {:>6.1}%  {:>11.1}%  {:>6.1}%  {:>17.1}%  {:>8.1}",
                p.sigma,
                100.0 * p.success_rate(),
                100.0 * p.never_lifted as f64 / n,
                100.0 * p.dropped as f64 / n,
                100.0 * p.carried_not_placed as f64 / n,
                p.mean_length
            );
        }
    }
    if !lander.is_empty() {
        println!(
            "Lander, Gymnasium heuristic, executed noise, {} episodes from seed {}, wind {} / turbulence {}",
            args.episodes, args.seed, args.wind, args.turbulence
        );
        println!("sigma  success  mean_return  mean_len");
        for p in &lander {
            println!(
                "{:>5.2}  {:>6.1}%  {:>11.2}  {:>8.1}",
                p.sigma,
                100.0 * p.success_rate(),
                p.mean_return,
                p.mean_length
            );
        }
    }
    println!("({secs:.1} s)");
    ExitCode::SUCCESS
}
