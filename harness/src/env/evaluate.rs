//! Running a policy for a number of episodes and summarising the outcome (the `env` command).

use std::time::Instant;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::{make_env, make_expert, Env, EnvError, EnvKind, Expert, Wind};

/// Something that maps observations to actions during an evaluation.
pub trait Policy {
    /// The action (length [`Env::act_dim`]) for the full observation `obs`.
    fn act(&mut self, obs: &[f32]) -> Vec<f32>;
}

/// A scripted expert used as a policy.
#[derive(Debug, Clone, Copy)]
pub struct ExpertPolicy<'a, E: Expert + ?Sized>(pub &'a E);

impl<E: Expert + ?Sized> Policy for ExpertPolicy<'_, E> {
    fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        self.0.act(obs)
    }
}

/// Uniformly random actions within the action bounds, from a seeded generator.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    rng: StdRng,
    low: Vec<f32>,
    high: Vec<f32>,
}

/// Mixed into the seed of the random policy so its stream differs from the environment's stream for
/// the same seed.
const RANDOM_POLICY_SEED_MIX: u64 = 0x9E37_79B9_7F4A_7C15;

impl RandomPolicy {
    /// A random policy for actions bounded by `low..=high` (per dimension). Non-finite or inverted
    /// bounds give that dimension the value `low`.
    ///
    /// The generator is `StdRng::seed_from_u64(seed ^ 0x9E37_79B9_7F4A_7C15)`.
    pub fn new(low: Vec<f32>, high: Vec<f32>, seed: u64) -> Self {
        RandomPolicy {
            rng: StdRng::seed_from_u64(seed ^ RANDOM_POLICY_SEED_MIX),
            low,
            high,
        }
    }

    /// A random policy over `env`'s action bounds.
    pub fn for_env(env: &dyn Env, seed: u64) -> Self {
        let (low, high) = env.action_bounds();
        Self::new(low, high, seed)
    }
}

impl Policy for RandomPolicy {
    fn act(&mut self, _obs: &[f32]) -> Vec<f32> {
        self.low
            .iter()
            .zip(&self.high)
            .map(|(&lo, &hi)| {
                if lo.is_finite() && hi.is_finite() && lo < hi {
                    self.rng.random_range(lo..=hi)
                } else {
                    lo
                }
            })
            .collect()
    }
}

crate::named_enum! {
    /// Which policy the `env` command runs.
    pub enum PolicyKind("policy") {
        /// The environment's scripted expert.
        Expert = "expert",
        /// Uniformly random actions (seeded).
        Random = "random",
    }
}

/// Summary of an evaluation: per-episode outcomes and the throughput of the loop.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvReport {
    /// Number of episodes run.
    pub episodes: usize,
    /// Seed of the first episode (episode `i` uses `seed + i`).
    pub seed: u64,
    /// Fraction of episodes that count as a success ([`Env::episode_success`]), in [0, 1].
    pub success_rate: f64,
    /// Mean episode return (sum of rewards).
    pub mean_return: f64,
    /// Median episode return (mean of the two middle values for an even count).
    pub median_return: f64,
    /// Standard deviation of the episode returns (population).
    pub std_return: f64,
    /// Mean episode length (steps).
    pub mean_length: f64,
    /// Total env steps taken.
    pub total_steps: u64,
    /// Wall-clock time of the whole loop (resets, policy and steps), in seconds.
    pub elapsed_seconds: f64,
    /// `total_steps / elapsed_seconds`: env steps per second with the policy in the loop, one thread.
    pub steps_per_second: f64,
    /// The return of each episode, in episode order.
    pub returns: Vec<f64>,
    /// The length (steps) of each episode, in episode order.
    pub lengths: Vec<usize>,
}

/// Why an evaluation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EvaluateError {
    /// Zero episodes were requested.
    #[error("at least one episode is needed")]
    NoEpisodes,
    /// More episodes than one evaluation records.
    #[error("{0} episodes requested; at most {max} per evaluation", max = MAX_EPISODES)]
    TooManyEpisodes(usize),
    /// The environment rejected an action of the policy.
    #[error("episode {episode} (seed {seed}), step {step}: {source}")]
    Env {
        /// Episode index.
        episode: usize,
        /// Seed of that episode.
        seed: u64,
        /// Step index within the episode.
        step: usize,
        /// The environment's error.
        source: EnvError,
    },
}

/// The most episodes one evaluation runs (its per-episode records must fit in memory).
pub const MAX_EPISODES: usize = 10_000_000;

/// Runs `episodes` episodes of `policy` in `env`; episode `i` is reset with seed `seed + i`
/// (wrapping). Each episode runs until it terminates or is truncated.
///
/// # Errors
/// [`EvaluateError::NoEpisodes`], [`EvaluateError::TooManyEpisodes`] above [`MAX_EPISODES`],
/// and environment errors.
pub fn evaluate(
    env: &mut dyn Env,
    policy: &mut dyn Policy,
    episodes: usize,
    seed: u64,
) -> Result<EnvReport, EvaluateError> {
    if episodes == 0 {
        return Err(EvaluateError::NoEpisodes);
    }
    if episodes > MAX_EPISODES {
        return Err(EvaluateError::TooManyEpisodes(episodes));
    }
    let mut returns = Vec::with_capacity(episodes);
    let mut lengths = Vec::with_capacity(episodes);
    let mut successes = 0usize;
    let mut total_steps = 0u64;
    let start = Instant::now();
    for episode in 0..episodes {
        let episode_seed = seed.wrapping_add(episode as u64);
        let mut obs = env.reset(episode_seed);
        let mut episode_return = 0.0f64;
        let mut length = 0usize;
        loop {
            let action = policy.act(&obs);
            let step = env.step(&action).map_err(|source| EvaluateError::Env {
                episode,
                seed: episode_seed,
                step: length,
                source,
            })?;
            length += 1;
            episode_return += f64::from(step.reward);
            if step.terminated || step.truncated {
                if env.episode_success(episode_return, &step) {
                    successes += 1;
                }
                break;
            }
            obs = step.obs;
        }
        total_steps += length as u64;
        returns.push(episode_return);
        lengths.push(length);
    }
    let elapsed_seconds = start.elapsed().as_secs_f64();

    let n = episodes as f64;
    let mean_return = returns.iter().sum::<f64>() / n;
    let std_return = (returns
        .iter()
        .map(|r| (r - mean_return).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    let mut sorted = returns.clone();
    sorted.sort_by(f64::total_cmp);
    let median_return = if episodes % 2 == 1 {
        sorted[episodes / 2]
    } else {
        0.5 * (sorted[episodes / 2 - 1] + sorted[episodes / 2])
    };
    Ok(EnvReport {
        episodes,
        seed,
        success_rate: successes as f64 / n,
        mean_return,
        median_return,
        std_return,
        mean_length: total_steps as f64 / n,
        total_steps,
        elapsed_seconds,
        steps_per_second: if elapsed_seconds > 0.0 {
            total_steps as f64 / elapsed_seconds
        } else {
            0.0
        },
        returns,
        lengths,
    })
}

/// Why the `env` command could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnvCommandError {
    /// The environment or its expert could not be built.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The evaluation failed.
    #[error(transparent)]
    Evaluate(#[from] EvaluateError),
}

/// Builds environment `kind` with `wind` ([`Wind::CALM`] for the default environment) and runs
/// `policy` on it (the `env` command's library side). The random policy is seeded from `seed`
/// (see [`RandomPolicy::new`]). A wind on an environment without wind is an [`EnvError`].
pub fn evaluate_kind(
    kind: EnvKind,
    wind: Wind,
    policy: PolicyKind,
    episodes: usize,
    seed: u64,
) -> Result<EnvReport, EnvCommandError> {
    let mut env = make_env(kind)?;
    env.set_wind(wind)?;
    let report = match policy {
        PolicyKind::Expert => {
            let expert = make_expert(kind)?;
            evaluate(
                env.as_mut(),
                &mut ExpertPolicy(expert.as_ref()),
                episodes,
                seed,
            )?
        }
        PolicyKind::Random => {
            let mut random = RandomPolicy::for_env(env.as_ref(), seed);
            evaluate(env.as_mut(), &mut random, episodes, seed)?
        }
    };
    Ok(report)
}
