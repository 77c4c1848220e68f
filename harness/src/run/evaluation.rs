//! Robot-only evaluation on fixed episode seeds (the same seeds after every iteration, and for every
//! method of one run seed).

use super::alternatives::InverseDynamics;
use super::buffers::push_transitions;
use super::result::FinalEvaluation;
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
    /// return). With `critic_data`, the rollouts join the critic's transitions; with `idm`, the
    /// inverse-dynamics model's (`idm-relabel`).
    pub(crate) fn run(
        &self,
        driver: &mut EnvDriver<'_>,
        policy: &EnsemblePolicy,
        mut critic_data: Option<&mut QData>,
        mut idm: Option<&mut InverseDynamics>,
    ) -> Result<(f64, f64), RunError> {
        let (mut succ, mut ret) = (0usize, 0.0f64);
        for r in driver.robot_episodes(&self.seeds, policy)? {
            succ += r.success as usize;
            ret += r.ret;
            if let Some(q) = critic_data.as_deref_mut() {
                push_transitions(q, &r, driver.s_dim, driver.a_dim);
            }
            if let Some(m) = idm.as_deref_mut() {
                m.push_robot_steps(&r);
            }
        }
        let n = self.seeds.len() as f64;
        Ok((succ as f64 / n, ret / n))
    }
}

/// Layout seeds of the final evaluation drawn per run seed, at most, while looking for layouts that
/// are not solved at reset.
const FINAL_DRAW_LIMIT: u64 = 100_000;

/// The final evaluation of run `seed`: `episodes` robot-only episodes with the ensemble mean on
/// layouts drawn from their own stream, skipping layouts already solved at reset (the same layouts
/// for every method of one run seed). Success with its Wilson 95% interval.
pub(crate) fn final_evaluation(
    driver: &mut EnvDriver<'_>,
    policy: &EnsemblePolicy,
    seed: u64,
    episodes: usize,
) -> Result<FinalEvaluation, RunError> {
    let (mut skipped, mut layouts) = (0u64, Vec::with_capacity(episodes));
    let mut j = 0u64;
    while layouts.len() < episodes && j < FINAL_DRAW_LIMIT {
        let s = derive_seed(seed, stream::FINAL_EVAL_ENV, j);
        j += 1;
        let obs = driver.env.reset(s);
        if driver.env.solved_at_reset(&obs) {
            skipped += 1;
        } else {
            layouts.push(s);
        }
    }
    let (mut successes, mut ret) = (0u64, 0.0f64);
    for r in driver.robot_episodes(&layouts, policy)? {
        successes += u64::from(r.success);
        ret += r.ret;
    }
    let run = layouts.len() as u64;
    let n = run.max(1) as f64;
    Ok(FinalEvaluation {
        episodes: run,
        skipped_solved_at_reset: skipped,
        successes,
        success_rate: successes as f64 / n,
        success_ci: wilson(successes, run),
        mean_return: ret / n,
    })
}

/// Wilson score 95% interval of `k` successes in `n` trials (`[0, 1]` for n = 0).
pub(crate) fn wilson(k: u64, n: u64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (n, p, z) = (n as f64, k as f64 / n as f64, 1.959_963_984_540_054_f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    let lo = if k == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if k as f64 == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    [lo, hi]
}

#[cfg(test)]
mod tests {
    use super::wilson;

    #[test]
    fn wilson_interval_matches_known_values() {
        // 5 of 10: [0.2366, 0.7634]; 0 of 50: [0, 0.0713]; 50 of 50: [0.9287, 1].
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4;
        assert!(
            close(wilson(5, 10), [0.2366, 0.7634]),
            "{:?}",
            wilson(5, 10)
        );
        assert!(close(wilson(0, 50), [0.0, 0.0713]), "{:?}", wilson(0, 50));
        assert!(close(wilson(50, 50), [0.9287, 1.0]), "{:?}", wilson(50, 50));
        assert_eq!(wilson(0, 0), [0.0, 1.0]);
    }
}
