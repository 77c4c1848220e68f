//! Parity probes: how the environments respond to noisy control, measured the same way as on the
//! original simulators (panda-gym on PyBullet, Gymnasium on Box2D; `scripts/parity.sh` runs both
//! sides).
//!
//! Each probe runs a scripted controller for a number of episodes and adds **executed** noise:
//! every action the controller outputs gets independent Gaussian noise `N(0, sigma)` per value
//! and is clipped to `[-1, 1]` before the environment steps it. Episode `i` uses environment seed
//! `seed + i` and its own noise stream, so the episodes do not depend on each other or on the
//! order the noise levels are run in.
//!
//! * [`panda_noisy_expert`]: the plain proportional expert of panda-gym's reference notes
//!   ([`plain_panda_expert`]), with the failure modes of every unsuccessful episode
//!   ([`PandaCurvePoint`]).
//! * [`lander_noisy_expert`]: Gymnasium's `heuristic` ([`LanderExpert`]).
//!
//! ```
//! use harness::env::panda::PandaPickAndPlace;
//! use harness::env::parity::panda_noisy_expert;
//!
//! let mut env = PandaPickAndPlace::new();
//! let p = panda_noisy_expert(&mut env, 0.1, 2, 0)?;
//! assert_eq!(p.episodes, 2);
//! assert_eq!(p.successes + p.never_lifted + p.dropped + p.carried_not_placed, 2);
//! # Ok::<(), harness::env::parity::ParityError>(())
//! ```

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::lander::{LanderExpert, LunarLander};
use super::panda::{obs_index as ix, PandaExpert, PandaPickAndPlace, ACT_DIM, POLICY_OBS_DIM};
use super::{Env, EnvError, Expert};

/// Gain of the plain proportional expert (action per metre of position error).
pub const PLAIN_GAIN: f32 = 10.0;
/// Height of the cube centre above its resting height (m) from which the cube counts as lifted.
pub const LIFT_HEIGHT: f32 = 0.01;
/// Grasp-target to cube distance (m) under which a lifted cube counts as still in the gripper.
pub const HELD_DISTANCE: f32 = 0.03;
/// Resting height of the cube centre (m).
const CUBE_REST_Z: f32 = 0.02;
/// Mixed into the episode seed for the noise stream (so noise and environment draws differ).
const NOISE_SEED_MIX: u64 = 0x6A09_E667_F3BC_C909;

/// Bad input to a probe. Never a panic.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParityError {
    /// The noise level is negative or not finite.
    #[error("noise sigma must be finite and non-negative, got {0}")]
    BadSigma(f32),
    /// The environment refused a step (never expected with clipped finite actions).
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// The plain proportional expert of panda-gym's reference notes (gain [`PLAIN_GAIN`]), a pure
/// function of the first 22 observation values:
/// 1. holding (grasp target within 2 cm of the cube, width in (0.03, 0.05)): `gain * (goal −
///    cube)`, gripper closing;
/// 2. not over the cube (xy distance > 1 cm): go to 5 cm above the cube, gripper opening;
/// 3. above the cube (more than 1 cm) with the gripper open (width > 0.05): go to the cube
///    centre, gripper opening;
/// 4. otherwise: hold the height, track the cube in xy, close the gripper.
///
/// Unlike [`super::panda::PandaExpert`] it does not reopen a closed gripper over the
/// cube (rule 4 applies). `None` for an observation shorter than 22 values or not finite.
pub fn plain_panda_expert(obs: &[f32]) -> Option<[f32; ACT_DIM]> {
    if obs.len() < POLICY_OBS_DIM || obs[..POLICY_OBS_DIM].iter().any(|v| !v.is_finite()) {
        return None;
    }
    let v3 = |i: usize| [obs[i], obs[i + 1], obs[i + 2]];
    let (ee, obj, goal) = (v3(ix::EE_POS), v3(ix::OBJ_POS), v3(ix::GOAL));
    let width = obs[ix::WIDTH];
    let k = PLAIN_GAIN;
    let d = |a: [f32; 3], b: [f32; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f32>().sqrt();
    let xy = ((ee[0] - obj[0]).powi(2) + (ee[1] - obj[1]).powi(2)).sqrt();
    let mut a = if d(ee, obj) < 0.02 && width > 0.03 && width < 0.05 {
        [
            k * (goal[0] - obj[0]),
            k * (goal[1] - obj[1]),
            k * (goal[2] - obj[2]),
            -1.0,
        ]
    } else if xy > 0.01 {
        [
            k * (obj[0] - ee[0]),
            k * (obj[1] - ee[1]),
            k * (obj[2] + 0.05 - ee[2]),
            1.0,
        ]
    } else if ee[2] - obj[2] > 0.01 && width > 0.05 {
        [
            k * (obj[0] - ee[0]),
            k * (obj[1] - ee[1]),
            k * (obj[2] - ee[2]),
            1.0,
        ]
    } else {
        [k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), 0.0, -1.0]
    };
    for x in a.iter_mut() {
        *x = x.clamp(-1.0, 1.0);
    }
    Some(a)
}

/// Which scripted controller [`panda_noisy_expert`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PandaProbeExpert {
    /// [`plain_panda_expert`], the reference notes' four rules.
    #[default]
    Plain,
    /// The project's [`PandaExpert`] (the same rules, but a closed gripper over the cube opens
    /// before descending).
    Project,
}

impl PandaProbeExpert {
    /// The controller's action at `obs`, `None` for an observation it cannot read.
    pub fn act(self, obs: &[f32]) -> Option<[f32; ACT_DIM]> {
        match self {
            PandaProbeExpert::Plain => plain_panda_expert(obs),
            PandaProbeExpert::Project => PandaExpert::default().decide(obs).map(|(a, _)| a),
        }
    }
}

/// Outcome of [`panda_noisy_expert`] at one noise level. Every episode is counted exactly once:
/// `successes + never_lifted + dropped + carried_not_placed == episodes`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PandaCurvePoint {
    /// Noise standard deviation.
    pub sigma: f32,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes that reached the goal.
    pub successes: usize,
    /// Failed episodes in which the cube was never lifted [`LIFT_HEIGHT`] above the table.
    pub never_lifted: usize,
    /// Failed episodes in which the cube was lifted but is not lifted and in the gripper at the
    /// end.
    pub dropped: usize,
    /// Failed episodes that end with the cube lifted and in the gripper (carried, not placed).
    pub carried_not_placed: usize,
    /// Mean episode length (steps).
    pub mean_length: f64,
}

impl PandaCurvePoint {
    /// Fraction of successful episodes (0 for no episodes).
    pub fn success_rate(&self) -> f64 {
        frac(self.successes, self.episodes)
    }
}

fn frac(k: usize, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        k as f64 / n as f64
    }
}

fn noise(sigma: f32) -> Result<Normal<f32>, ParityError> {
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(ParityError::BadSigma(sigma));
    }
    Normal::new(0.0, sigma).map_err(|_| ParityError::BadSigma(sigma))
}

/// Adds `N(0, sigma)` to each value (when `sigma > 0`) and clips to `[-1, 1]`.
fn perturb(a: &mut [f32], dist: &Normal<f32>, sigma: f32, rng: &mut StdRng) {
    for x in a.iter_mut() {
        if sigma > 0.0 {
            *x += dist.sample(rng);
        }
        *x = x.clamp(-1.0, 1.0);
    }
}

/// Runs [`plain_panda_expert`] with executed noise `sigma` for `episodes` episodes (seeds `seed`,
/// `seed + 1`, ...) and classifies every episode.
pub fn panda_noisy_expert(
    env: &mut PandaPickAndPlace,
    sigma: f32,
    episodes: usize,
    seed: u64,
) -> Result<PandaCurvePoint, ParityError> {
    panda_noisy_curve_point(env, PandaProbeExpert::Plain, sigma, episodes, seed)
}

/// [`panda_noisy_expert`] with a choice of controller.
pub fn panda_noisy_curve_point(
    env: &mut PandaPickAndPlace,
    expert: PandaProbeExpert,
    sigma: f32,
    episodes: usize,
    seed: u64,
) -> Result<PandaCurvePoint, ParityError> {
    let dist = noise(sigma)?;
    let mut p = PandaCurvePoint {
        sigma,
        episodes,
        successes: 0,
        never_lifted: 0,
        dropped: 0,
        carried_not_placed: 0,
        mean_length: 0.0,
    };
    let mut total_len = 0usize;
    for i in 0..episodes as u64 {
        let s = seed.wrapping_add(i);
        let mut rng = StdRng::seed_from_u64(s ^ NOISE_SEED_MIX);
        let mut obs = env.reset(s);
        let mut lifted = false;
        let mut len = 0;
        let success = loop {
            let mut a = expert.act(&obs).unwrap_or([0.0; ACT_DIM]);
            perturb(&mut a, &dist, sigma, &mut rng);
            let step = env.step(&a)?;
            len += 1;
            obs = step.obs;
            lifted |= obs[ix::OBJ_POS + 2] > CUBE_REST_Z + LIFT_HEIGHT;
            if step.terminated || step.truncated {
                break step.success;
            }
        };
        total_len += len;
        if success {
            p.successes += 1;
        } else if !lifted {
            p.never_lifted += 1;
        } else {
            let d = (0..3)
                .map(|k| (obs[ix::EE_POS + k] - obs[ix::OBJ_POS + k]).powi(2))
                .sum::<f32>()
                .sqrt();
            let held = d < HELD_DISTANCE && obs[ix::OBJ_POS + 2] > CUBE_REST_Z + LIFT_HEIGHT;
            if held {
                p.carried_not_placed += 1;
            } else {
                p.dropped += 1;
            }
        }
    }
    p.mean_length = if episodes == 0 {
        0.0
    } else {
        total_len as f64 / episodes as f64
    };
    Ok(p)
}

/// Outcome of [`lander_noisy_expert`] at one noise level.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LanderCurvePoint {
    /// Noise standard deviation.
    pub sigma: f32,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes with return ≥ 200 (Gymnasium's `reward_threshold`).
    pub successes: usize,
    /// Mean episode return.
    pub mean_return: f64,
    /// Mean episode length (steps).
    pub mean_length: f64,
}

impl LanderCurvePoint {
    /// Fraction of successful episodes (0 for no episodes).
    pub fn success_rate(&self) -> f64 {
        frac(self.successes, self.episodes)
    }
}

/// Runs Gymnasium's `heuristic` ([`LanderExpert`]) with executed noise `sigma` for `episodes`
/// episodes (seeds `seed`, `seed + 1`, ...).
pub fn lander_noisy_expert(
    env: &mut LunarLander,
    sigma: f32,
    episodes: usize,
    seed: u64,
) -> Result<LanderCurvePoint, ParityError> {
    let dist = noise(sigma)?;
    let expert = LanderExpert;
    let (mut successes, mut ret_sum, mut len_sum) = (0usize, 0.0f64, 0usize);
    for i in 0..episodes as u64 {
        let s = seed.wrapping_add(i);
        let mut rng = StdRng::seed_from_u64(s ^ NOISE_SEED_MIX);
        let mut obs = env.reset(s);
        let mut ret = 0.0f64;
        loop {
            let mut a = expert.act(&obs);
            perturb(&mut a, &dist, sigma, &mut rng);
            let step = env.step(&a)?;
            ret += f64::from(step.reward);
            len_sum += 1;
            obs = step.obs.clone();
            if step.terminated || step.truncated {
                successes += usize::from(env.episode_success(ret, &step));
                break;
            }
        }
        ret_sum += ret;
    }
    let n = episodes.max(1) as f64;
    Ok(LanderCurvePoint {
        sigma,
        episodes,
        successes,
        mean_return: ret_sum / n,
        mean_length: len_sum as f64 / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_sigmas_are_errors() {
        let mut env = PandaPickAndPlace::new();
        for s in [-0.1, f32::NAN, f32::INFINITY] {
            assert!(matches!(
                panda_noisy_expert(&mut env, s, 1, 0),
                Err(ParityError::BadSigma(_))
            ));
        }
        let mut lander = LunarLander::new();
        assert!(lander_noisy_expert(&mut lander, -1.0, 1, 0).is_err());
    }

    #[test]
    fn the_plain_expert_rejects_short_or_non_finite_observations() {
        assert!(plain_panda_expert(&[0.0; 21]).is_none());
        let mut obs = [0.0; 22];
        obs[4] = f32::NAN;
        assert!(plain_panda_expert(&obs).is_none());
    }

    #[test]
    fn zero_episodes_give_an_empty_point() {
        let mut env = PandaPickAndPlace::new();
        let p = panda_noisy_expert(&mut env, 0.3, 0, 0).expect("probe");
        assert_eq!((p.episodes, p.successes, p.mean_length), (0, 0, 0.0));
        assert_eq!(p.success_rate(), 0.0);
    }
}
