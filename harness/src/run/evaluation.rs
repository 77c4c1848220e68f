//! Robot-only evaluation on fixed episode seeds (the same seeds after every iteration, and for every
//! method of one run seed).

use super::buffers::push_transitions;
use super::rollout::EnvDriver;
use super::seeds::{derive_seed, stream};
use super::RunError;
use crate::models::{EnsemblePolicy, QData};

/// The evaluation episodes of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Evaluation {
    seeds: Vec<u64>,
}

impl Evaluation {
    /// `episodes` evaluation episodes of run `seed`.
    pub(crate) fn new(seed: u64, episodes: usize) -> Self {
        Evaluation {
            seeds: (0..episodes as u64)
                .map(|j| derive_seed(seed, stream::EVAL_ENV, j))
                .collect(),
        }
    }

    /// Runs every evaluation episode with the ensemble mean and returns (success rate, mean
    /// return). With `critic_data`, the rollouts join the critic's transitions.
    pub(crate) fn run(
        &self,
        driver: &mut EnvDriver<'_>,
        policy: &EnsemblePolicy,
        mut critic_data: Option<&mut QData>,
    ) -> Result<(f64, f64), RunError> {
        let (mut succ, mut ret) = (0usize, 0.0f64);
        for &s in &self.seeds {
            let r = driver.robot_episode(s, policy)?;
            succ += r.success as usize;
            ret += r.ret;
            if let Some(q) = critic_data.as_deref_mut() {
                push_transitions(q, &r, driver.s_dim, driver.a_dim);
            }
        }
        let n = self.seeds.len() as f64;
        Ok((succ as f64 / n, ret / n))
    }
}
