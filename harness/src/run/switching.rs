//! ThriftyDAgger's switching: the thresholds and their refits (the defaults of the ThriftyDAgger
//! reference implementation, Hoque et al. 2021) and the online episode that hands control between the robot
//! and the (noisy) expert.

use super::rollout::{EnvDriver, Rollout};
use super::{RunError, Switches};
use crate::models::{EnsemblePolicy, TwinCritic};
use crate::noise::{Noise, NoiseProcess};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

/// Switching thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Novelty threshold β_H: switch to the expert when novelty > β_H.
    pub beta_h: f32,
    /// Agreement threshold β_R: switch back needs ‖π̄(s) − a_expert‖² < β_R.
    pub beta_r: f32,
    /// Risk threshold ε_H: switch to the expert when Q(s, π̄(s)) < ε_H.
    pub eps_h: f32,
    /// Safety threshold ε_R: switch back needs Q(s, π̄(s)) > ε_R.
    pub eps_r: f32,
}

impl Thresholds {
    /// Refits from robot-mode statistics of the current iteration (reference rule): β_H = (1 − α)
    /// quantile of novelty, ε_H = α quantile of Q, ε_R = median of Q; β_R is kept.
    pub fn refit(&mut self, novelty: &[f32], q: &[f32], alpha: f32) {
        if let Some(b) = quantile(novelty, 1.0 - alpha) {
            self.beta_h = b;
        }
        if let Some(e) = quantile(q, alpha) {
            self.eps_h = e;
        }
        if let Some(m) = quantile(q, 0.5) {
            self.eps_r = m;
        }
    }
}

/// The `level` quantile of `values` with linear interpolation (NumPy's default); `None` when empty.
pub fn quantile(values: &[f32], level: f32) -> Option<f32> {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    let pos = level.clamp(0.0, 1.0) as f64 * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let frac = (pos - lo as f64) as f32;
    Some(v[lo] + (v[hi] - v[lo]) * frac)
}

/// Switching statistics of one round (iteration): switches, robot-mode novelty and Q (for the
/// threshold refits), steps by who was in control.
#[derive(Debug, Default, Clone)]
pub(crate) struct SwitchLog {
    pub(crate) switches: Switches,
    pub(crate) robot_novelty: Vec<f32>,
    pub(crate) robot_q: Vec<f32>,
    pub(crate) expert_steps: u64,
    pub(crate) robot_steps: u64,
}

impl SwitchLog {
    /// Appends `other` (a later episode's statistics) to this log.
    pub(crate) fn merge(&mut self, other: SwitchLog) {
        self.switches.add(&other.switches);
        self.robot_novelty.extend(other.robot_novelty);
        self.robot_q.extend(other.robot_q);
        self.expert_steps += other.expert_steps;
        self.robot_steps += other.robot_steps;
    }
}

/// What the switching episode needs besides the environment.
pub(crate) struct Switching<'a> {
    pub(crate) policy: &'a EnsemblePolicy,
    pub(crate) critic: &'a TwinCritic,
    pub(crate) thresholds: &'a Thresholds,
    /// Minimum takeover length before the switch-back test (= L).
    pub(crate) min_takeover: usize,
    /// The feedback noise; its process restarts at every takeover.
    pub(crate) noise: &'a Noise,
    /// Feedback noise only recorded (the clean action is executed).
    pub(crate) recorded: bool,
}

impl EnvDriver<'_> {
    /// One online episode with ThriftyDAgger switching. In robot mode, switch to the expert when
    /// novelty > β_H (novelty switch) or else Q < ε_H (risk switch), which starts a fresh process of
    /// the feedback noise (a takeover); in expert mode the noisy label is executed, and after at least `min_takeover` steps control returns when ‖π̄(s) − label‖² < β_R
    /// and Q > ε_R.
    pub(crate) fn switching_episode(
        &mut self,
        seed: u64,
        sw: &Switching<'_>,
        rng: &mut StdRng,
        log: &mut SwitchLog,
    ) -> Result<Rollout, RunError> {
        let th = sw.thresholds;
        let mut r = self.reset(seed)?;
        let mut expert_mode = false;
        let mut takeover = 0usize;
        let mut process: Option<NoiseProcess> = None;
        let zeros = vec![0.0; self.a_dim];
        for t in 0..self.max_steps {
            let s = r.pobs[t * self.s_dim..(t + 1) * self.s_dim].to_vec();
            let (robot_action, novelty) = sw.policy.act(&s)?;
            r.policy.extend_from_slice(&robot_action);
            r.novelty.push(novelty);
            let q = sw.critic.q(&s, &robot_action)?;
            if !expert_mode {
                log.robot_novelty.push(novelty);
                log.robot_q.push(q);
                if novelty > th.beta_h {
                    log.switches.novelty += 1;
                    expert_mode = true;
                } else if q < th.eps_h {
                    log.switches.risk += 1;
                    expert_mode = true;
                }
                if expert_mode {
                    takeover = 0;
                    process = None;
                }
            }
            let step = if expert_mode {
                let noise = match process.as_mut() {
                    Some(p) => p,
                    None => {
                        process.insert(sw.noise.start(self.gripper, rng).map_err(|source| {
                            RunError::Noise {
                                which: "feedback",
                                source,
                            }
                        })?)
                    }
                };
                let (label, step) = self.expert_step(
                    &mut r,
                    Some(&robot_action),
                    noise,
                    "feedback",
                    rng,
                    sw.recorded,
                )?;
                log.expert_steps += 1;
                takeover += 1;
                let gap: f32 = robot_action
                    .iter()
                    .zip(&label)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum();
                if takeover >= sw.min_takeover && gap < th.beta_r && q > th.eps_r {
                    log.switches.back += 1;
                    expert_mode = false;
                }
                step
            } else {
                let step = self.env.step(&robot_action)?;
                r.push(
                    &robot_action,
                    &robot_action,
                    &zeros,
                    false,
                    false,
                    &step,
                    self.s_dim,
                )?;
                log.robot_steps += 1;
                step
            };
            if step.terminated || step.truncated {
                self.finish(&mut r, &step);
                break;
            }
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_interpolates_like_numpy() {
        let v = [3.0, 1.0, 2.0, 4.0];
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(4.0));
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert!((quantile(&v, 0.9).unwrap() - 3.7).abs() < 1e-6);
        assert_eq!(quantile(&[], 0.5), None);
    }

    #[test]
    fn refit_sets_quantiles_and_keeps_beta_r() {
        let mut t = Thresholds {
            beta_h: 0.0,
            beta_r: 0.7,
            eps_h: 0.0,
            eps_r: 0.0,
        };
        let novelty: Vec<f32> = (0..101).map(|i| i as f32).collect();
        let q: Vec<f32> = (0..101).map(|i| i as f32 / 100.0).collect();
        t.refit(&novelty, &q, 0.1);
        assert!((t.beta_h - 90.0).abs() < 1e-4);
        assert!((t.eps_h - 0.1).abs() < 1e-6);
        assert!((t.eps_r - 0.5).abs() < 1e-6);
        assert_eq!(t.beta_r, 0.7);
    }
}
