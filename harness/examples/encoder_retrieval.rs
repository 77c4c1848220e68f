//! How well the segment encoder retrieves a useful reference: for noisy and clean candidate segments
//! of unseen episodes, the error of the most similar memory segment's actions against the candidate's
//! clean expert actions (the quality of a requery proposal), for several pre-training temperatures.
//!
//! `cargo run --release -p harness --example encoder_retrieval -- lander 8`

use consistency_core::{Origin, Segment, SegmentEncoder, Source};
use harness::env::EnvKind;
use harness::models::{LstmEncoder, LstmEncoderConfig};
use harness::noise::{NoiseLevel, NoiseSpec};
use rand::rngs::StdRng;
use rand::SeedableRng;

struct Windows {
    segments: Vec<Segment>,
    clean: Vec<Vec<f32>>,
    phases: Vec<usize>,
}

fn windows(
    kind: EnvKind,
    seeds: std::ops::Range<u64>,
    len: usize,
    stride: usize,
    noise: NoiseSpec,
    rng: &mut StdRng,
) -> Windows {
    let (mut env, expert) = harness::run::environment(kind).expect("environment");
    let pd = env.policy_obs_dim();
    let (lo, hi) = env.action_bounds();
    let mut w = Windows {
        segments: vec![],
        clean: vec![],
        phases: vec![],
    };
    for seed in seeds {
        let mut o = env.reset(seed);
        let (mut obs, mut acts, mut clean, mut phase) = (vec![], vec![], vec![], vec![]);
        for _ in 0..env.max_episode_steps() {
            let a = expert.act(&o);
            let label = noise.corrupt(&a, &lo, &hi, rng).expect("valid noise");
            obs.push(o[..pd].to_vec());
            phase.push(expert.phase(&o));
            clean.push(a);
            let step = env.step(&label.action).expect("valid action");
            acts.push(label.action);
            o = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
        let mut t = 0;
        while t + len <= acts.len() {
            let origin = Origin {
                episode: seed,
                start: t,
                source: Source::Bootstrap,
            };
            let rewards = vec![0.0; len];
            w.segments.push(
                Segment::from_rows(&obs[t..t + len], &acts[t..t + len], &rewards, origin)
                    .expect("segment"),
            );
            w.clean.push(clean[t..t + len].concat());
            let mut votes = [0usize; 16];
            phase[t..t + len]
                .iter()
                .for_each(|&p| votes[p.min(15)] += 1);
            w.phases.push(
                (0..16)
                    .max_by(|&a, &b| votes[a].cmp(&votes[b]).then(b.cmp(&a)))
                    .unwrap_or(0),
            );
            t += stride;
        }
    }
    w
}

fn mean_step_error(actions: &[f32], clean: &[f32], len: usize) -> f32 {
    let d = actions.len() / len;
    let step = |t: usize| -> f32 {
        let (a, c) = (&actions[t * d..(t + 1) * d], &clean[t * d..(t + 1) * d]);
        a.iter()
            .zip(c)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f32>()
            .sqrt()
    };
    (0..len).map(step).sum::<f32>() / len as f32
}

fn main() {
    let mut args = std::env::args().skip(1);
    let kind: EnvKind = args
        .next()
        .unwrap_or_else(|| "lander".into())
        .parse()
        .expect("env");
    let len: usize = args.next().map(|s| s.parse().expect("L")).unwrap_or(8);
    let mut rng = StdRng::seed_from_u64(0);
    let memory = windows(kind, 0..10, len, len, NoiseSpec::CLEAN, &mut rng);
    let pre = windows(
        kind,
        0..10,
        len,
        len.div_ceil(2),
        NoiseSpec::CLEAN,
        &mut rng,
    );
    let noisy = windows(
        kind,
        100..130,
        len,
        len,
        NoiseSpec::level(NoiseLevel::Medium),
        &mut rng,
    );
    let clean = windows(kind, 100..130, len, len, NoiseSpec::CLEAN, &mut rng);
    let n = noisy.segments.len() as f32;
    let label_error = noisy
        .segments
        .iter()
        .zip(&noisy.clean)
        .map(|(s, c)| mean_step_error(s.actions(), c, len))
        .sum::<f32>()
        / n;
    println!(
        "{kind}, L = {len}: {} memory windows, {} candidates; medium-noise label error {label_error:.3}",
        memory.segments.len(),
        noisy.segments.len()
    );
    println!(
        "{:>11} {:>6} {:>10} {:>15} {:>15}",
        "temperature", "steps", "candidates", "proposal_error", "top1_sim_median"
    );
    for (temperature, steps) in [(0.1f32, 0usize), (0.1, 150), (0.5, 150), (1.0, 150)] {
        let config = LstmEncoderConfig {
            temperature,
            ..LstmEncoderConfig::default()
        };
        let s0 = &memory.segments[0];
        let mut enc = LstmEncoder::new(
            s0.state_dim(),
            s0.action_dim(),
            config,
            &mut StdRng::seed_from_u64(1),
        )
        .expect("encoder");
        if steps > 0 {
            enc.pretrain(
                &pre.segments,
                &pre.phases,
                steps,
                &mut StdRng::seed_from_u64(2),
            )
            .expect("pretrain");
        } else {
            enc.fit_normalisation(&pre.segments).expect("normalisation");
        }
        let zm = enc.encode_batch(&memory.segments).expect("encode");
        for (name, cands) in [("noisy", &noisy), ("clean", &clean)] {
            let zc = enc.encode_batch(&cands.segments).expect("encode");
            let (mut err, mut sims) = (0.0, vec![]);
            for (i, z) in zc.iter().enumerate() {
                let best = zm
                    .iter()
                    .enumerate()
                    .map(|(j, m)| (j, z.iter().zip(m).map(|(a, b)| a * b).sum::<f32>()))
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                let Some((j, s)) = best else { continue };
                err += mean_step_error(memory.segments[j].actions(), &cands.clean[i], len);
                sims.push(s);
            }
            sims.sort_by(f32::total_cmp);
            let median = sims.get(sims.len() / 2).copied().unwrap_or(f32::NAN);
            println!(
                "{temperature:>11} {steps:>6} {name:>10} {:>15.3} {median:>15.3}",
                err / zc.len() as f32
            );
        }
    }
}
