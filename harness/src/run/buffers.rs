//! The two buffers of a run: the human buffer (policy observations and admitted labels, with the
//! clean expert action beside every label, for the label-quality metrics) and the critic's
//! transitions.

use super::rollout::Rollout;
use crate::models::QData;

/// The human buffer: policy observations and admitted labels, with the clean expert action beside
/// every label.
#[derive(Debug, Default, Clone)]
pub(crate) struct HumanBuffer {
    pub(crate) obs: Vec<f32>,
    pub(crate) labels: Vec<f32>,
    pub(crate) clean: Vec<f32>,
    pub(crate) online: Vec<bool>,
}

impl HumanBuffer {
    pub(crate) fn push(&mut self, obs: &[f32], label: &[f32], clean: &[f32], online: bool) {
        self.obs.extend_from_slice(obs);
        self.labels.extend_from_slice(label);
        self.clean.extend_from_slice(clean);
        self.online.push(online);
    }

    /// Every step of a demonstration, as labelled.
    pub(crate) fn push_demo(&mut self, d: &Rollout, s_dim: usize, a_dim: usize) {
        for t in 0..d.len() {
            self.push(
                &d.pobs[t * s_dim..(t + 1) * s_dim],
                &d.actions[t * a_dim..(t + 1) * a_dim],
                &d.clean[t * a_dim..(t + 1) * a_dim],
                false,
            );
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.online.len()
    }

    /// Rows `idx` of the observations and of the labels.
    pub(crate) fn gather(&self, idx: &[usize], s_dim: usize, a_dim: usize) -> (Vec<f32>, Vec<f32>) {
        (
            gather(idx, &self.obs, s_dim),
            gather(idx, &self.labels, a_dim),
        )
    }

    /// (mean error over all labels, mean error over online labels, online count).
    pub(crate) fn errors(&self, a_dim: usize) -> (f64, f64, u64) {
        let (mut all, mut online, mut n_online) = (0.0, 0.0, 0u64);
        for i in 0..self.len() {
            let e = l2(
                &self.labels[i * a_dim..(i + 1) * a_dim],
                &self.clean[i * a_dim..(i + 1) * a_dim],
            );
            all += e;
            if self.online[i] {
                online += e;
                n_online += 1;
            }
        }
        let n = self.len().max(1) as f64;
        (
            all / n,
            if n_online > 0 {
                online / n_online as f64
            } else {
                0.0
            },
            n_online,
        )
    }
}

/// Rows `idx` (each `w` wide) of the flat matrix `data`.
pub(crate) fn gather(idx: &[usize], data: &[f32], w: usize) -> Vec<f32> {
    idx.iter()
        .flat_map(|&i| data[i * w..(i + 1) * w].iter().copied())
        .collect()
}

/// Appends a rollout's transitions to the critic's data with the reference's success backup:
/// reward 1 and done on the last transition of a successful episode, done without reward on other
/// terminations.
pub(crate) fn push_transitions(q: &mut QData, r: &Rollout, s_dim: usize, a_dim: usize) {
    let t_len = r.len();
    for t in 0..t_len {
        let last = t + 1 == t_len;
        let reward = if last && r.success { 1.0 } else { 0.0 };
        let done = last && (r.success || r.terminated);
        q.push(
            &r.pobs[t * s_dim..(t + 1) * s_dim],
            &r.executed[t * a_dim..(t + 1) * a_dim],
            reward,
            &r.pobs[(t + 1) * s_dim..(t + 2) * s_dim],
            done,
        );
    }
}

/// ‖a − b‖₂ in f64.
pub(crate) fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}
