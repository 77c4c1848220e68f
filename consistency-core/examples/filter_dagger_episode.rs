//! Filter DAgger-style episodes labelled by a scripted, noisy expert.
//!
//! The task is one-dimensional: the state is the distance `e` to a goal, an action `a ∈ [-1, 1]`
//! moves the agent (`e ← e − 0.1·a`), and the clean expert acts `a* = clamp(2e, -1, 1)`. A sluggish
//! fixed learner drives for a few steps, then the expert takes over for a block of steps (the
//! takeover that a ThriftyDAgger-style gate would trigger), then the learner drives again.
//!
//! The online expert is noisy: in some takeovers it pushes the wrong way for the whole block, and
//! otherwise each label is occasionally replaced by a random action. Its labels are executed as
//! given. The same episodes are run twice: once with [`AdmitAll`] (ThriftyDAgger: every label is
//! kept) and once with the paper's [`ConsistencyRule`], requerying the (still noisy) expert when the
//! rule asks. The summary compares the admitted labels with the clean expert's action at each state.
//!
//! The learner is fixed here to keep the example short; a real system retrains on the admitted
//! labels between episodes.
//!
//! Run with `cargo run -p consistency-core --example filter_dagger_episode`.

use consistency_core::*;
use std::fmt;

/// Steps per segment (and per takeover).
pub const SEGMENT_LEN: usize = 6;
/// Steps per episode.
const EPISODE_LEN: usize = 16;
/// The learner drives steps `0..TAKEOVER_AT`, the expert `TAKEOVER_AT..TAKEOVER_AT + SEGMENT_LEN`.
const TAKEOVER_AT: usize = 3;

/// A small deterministic random number generator (SplitMix64), so a seed fixes a run.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32)
    }

    fn bernoulli(&mut self, p: f32) -> bool {
        self.uniform(0.0, 1.0) < p
    }
}

/// The clean expert's action at distance `e`.
pub fn clean_expert(e: f32) -> f32 {
    (2.0 * e).clamp(-1.0, 1.0)
}

/// The learner: too sluggish to reach the goal on its own.
fn learner(e: f32) -> f32 {
    (0.3 * e).clamp(-1.0, 1.0)
}

/// The online expert's noise.
#[derive(Debug, Clone, Copy)]
pub struct Noise {
    /// Probability that a whole takeover pushes the wrong way (`-a*`).
    pub wrong_way: f32,
    /// Probability that any other label is replaced by a uniform random action.
    pub random_label: f32,
}

/// A label from the noisy expert at distance `e`; `wrong_way` is drawn once per takeover.
fn noisy_label(e: f32, wrong_way: bool, noise: Noise, rng: &mut Rng) -> f32 {
    if wrong_way {
        -clean_expert(e)
    } else if rng.bernoulli(noise.random_label) {
        rng.uniform(-1.0, 1.0)
    } else {
        clean_expert(e)
    }
}

/// A clean bootstrap demonstration from distance `e0`.
fn demonstration(id: u64, e0: f32) -> Result<Episode> {
    let (mut states, mut actions) = (Vec::new(), Vec::new());
    let mut e = e0;
    for _ in 0..3 * SEGMENT_LEN {
        let a = clean_expert(e);
        states.push(e);
        actions.push(a);
        e -= 0.1 * a;
    }
    let n = states.len();
    Episode::demonstration(id, states, 1, actions, 1, vec![0.0; n])
}

/// One online episode from distance `e0`: learner, then a noisy takeover, then learner.
fn rollout(id: u64, e0: f32, noise: Noise, rng: &mut Rng) -> Result<Episode> {
    let wrong_way = rng.bernoulli(noise.wrong_way);
    let (mut states, mut actions, mut expert) = (Vec::new(), Vec::new(), Vec::new());
    let mut e = e0;
    for t in 0..EPISODE_LEN {
        let in_control = (TAKEOVER_AT..TAKEOVER_AT + SEGMENT_LEN).contains(&t);
        let a = if in_control {
            noisy_label(e, wrong_way, noise, rng)
        } else {
            learner(e)
        };
        states.push(e);
        actions.push(a);
        expert.push(in_control);
        e -= 0.1 * a;
    }
    Episode::new(id, states, 1, actions, 1, vec![0.0; EPISODE_LEN], expert)
}

/// Label quality of one filtering run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    /// The counts of the filter over every episode.
    pub stats: FilterStats,
    /// Expert labels that reached the human buffer.
    pub admitted: usize,
    /// Mean |admitted label − clean expert action| over the admitted labels.
    pub label_error: f32,
    /// Admitted labels more than 0.5 from the clean expert's action.
    pub bad_labels: usize,
}

/// The two arms of the comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Online episodes per arm.
    pub episodes: usize,
    /// Expert labels collected per arm (before filtering).
    pub raw_labels: usize,
    /// ThriftyDAgger: every label admitted.
    pub admit_all: Arm,
    /// The paper's consistency rule with requery by the noisy expert.
    pub consistency: Arm,
}

/// Runs `episodes` online episodes with each rule from the same seed.
///
/// # Errors
/// Only on invalid inputs, which this example does not build.
pub fn run(seed: u64, episodes: usize, noise: Noise) -> Result<Summary> {
    let admit_all = run_arm(AdmitAll, seed, episodes, noise)?;
    let rule = ConsistencyRule::new(ConsistencyConfig {
        tau_sim: 0.995,
        ..ConsistencyConfig::default()
    })?;
    let consistency = run_arm(rule, seed, episodes, noise)?;
    Ok(Summary {
        episodes,
        raw_labels: episodes * SEGMENT_LEN,
        admit_all,
        consistency,
    })
}

fn run_arm<R: AdmissionRule>(rule: R, seed: u64, episodes: usize, noise: Noise) -> Result<Arm> {
    // The state is one number; a constant bias component makes cosine similarity tell distances apart.
    let encoder = MeanPoolEncoder::new(1, 1)
        .with_action_weight(0.0)?
        .with_bias(0.5)?;
    let memory = CosineMemory::with_capacity(encoder.dim(), 1_000)?;
    let config = FilterConfig {
        segment_len: SEGMENT_LEN,
        requery: RequeryPolicy::AskExpert,
    };
    let mut filter = ConsistencyFilter::new(encoder, memory, rule, config)?;

    let mut rng = Rng(seed);
    for id in 0..12 {
        filter.seed_demo(&demonstration(id, rng.uniform(0.3, 1.2))?)?;
    }

    let (mut admitted, mut error_sum, mut bad) = (0, 0.0f64, 0);
    for id in 100..100 + episodes as u64 {
        let episode = rollout(id, rng.uniform(0.5, 1.2), noise, &mut rng)?;
        // A requeried block is labelled again by the same noisy expert (a fresh draw, not wrong-way).
        let mut oracle_rng = Rng(seed ^ id);
        let mut ask_expert = |seg: &Segment, _proposal: &[f32]| {
            Some(
                (0..seg.len())
                    .map(|t| noisy_label(seg.state(t)[0], false, noise, &mut oracle_rng))
                    .collect::<Vec<f32>>(),
            )
        };
        let out = filter.filter_episode(&episode, &mut ask_expert)?;
        for step in &out.admitted {
            let gap = (step.action[0] - clean_expert(episode.state(step.index)[0])).abs();
            admitted += 1;
            error_sum += f64::from(gap);
            bad += usize::from(gap > 0.5);
        }
    }
    Ok(Arm {
        stats: filter.stats(),
        admitted,
        label_error: (error_sum / admitted.max(1) as f64) as f32,
        bad_labels: bad,
    })
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} episodes, {} expert labels collected per rule",
            self.episodes, self.raw_labels
        )?;
        writeln!(
            f,
            "{:<16} {:>5} {:>9} {:>7} {:>9} {:>8} {:>11} {:>10}",
            "rule",
            "kept",
            "corrected",
            "requery",
            "discarded",
            "admitted",
            "label error",
            "bad labels"
        )?;
        for (name, arm) in [
            ("AdmitAll", &self.admit_all),
            ("ConsistencyRule", &self.consistency),
        ] {
            writeln!(
                f,
                "{:<16} {:>5} {:>9} {:>7} {:>9} {:>8} {:>11.3} {:>10}",
                name,
                arm.stats.kept,
                arm.stats.corrected,
                arm.stats.requeried,
                arm.stats.discarded,
                arm.admitted,
                arm.label_error,
                arm.bad_labels
            )?;
        }
        Ok(())
    }
}

/// The noise level the example runs at.
pub const NOISE: Noise = Noise {
    wrong_way: 0.2,
    random_label: 0.15,
};

fn main() -> Result<()> {
    print!("{}", run(7, 60, NOISE)?);
    Ok(())
}
