//! How long a run is expected to take, so that [`run_jobs`](super::run_jobs) can start the
//! longest runs first.
//!
//! A grid on `J` workers ends when its last run ends. Started in plan order, the last runs of a
//! plan (the Panda cells of most configs) can begin when every other worker is nearly done, and the
//! grid's last minutes are one long run on one core. Started longest first, the short runs fill the
//! gaps at the end (the longest-processing-time rule). The estimate only orders runs: it never
//! changes which runs a shard holds or what a run computes.

use crate::env::EnvKind;
use crate::run::{Method, RuleFamily, RunConfig, Settings};

/// Seconds of one run at the `paper` budget without setting overrides, by environment, method and
/// rule family: the mean `wall_seconds` of the checked-in results under `docs/reproduction/runs`
/// (v3 grid, 2 jobs on 2 cores, AMD EPYC, 2026-12-21), rounded to 0.1 s. Only their ratios matter.
fn paper_seconds(env: EnvKind, method: Method, rule: RuleFamily) -> f64 {
    let paper_rule = rule == RuleFamily::Paper && method.filter().is_some();
    match (env, method, paper_rule) {
        (EnvKind::Lander, Method::Bc, _) => 3.3,
        // The alternatives are ThriftyDAgger with one change to the update (not measured yet).
        (
            EnvKind::Lander,
            Method::Thrifty
            | Method::Huber
            | Method::SmallLoss
            | Method::EnsembleWeight
            | Method::IdmRelabel,
            _,
        ) => 7.5,
        (EnvKind::Lander, Method::Oracle, _) => 6.5,
        (EnvKind::Lander, Method::SimilarityOnly, false) => 6.2,
        (EnvKind::Lander, Method::SimilarityOnly, true) => 6.6,
        (EnvKind::Lander, Method::NoRequery, false) => 6.2,
        (EnvKind::Lander, Method::NoRequery, true) => 11.4,
        (EnvKind::Lander, Method::Full, false) => 5.9,
        (EnvKind::Lander, Method::Full, true) => 9.3,
        (EnvKind::Panda, Method::Bc, _) => 4.4,
        (
            EnvKind::Panda,
            Method::Thrifty
            | Method::Huber
            | Method::SmallLoss
            | Method::EnsembleWeight
            | Method::IdmRelabel,
            _,
        ) => 18.5,
        (EnvKind::Panda, Method::Oracle, _) => 10.9,
        (EnvKind::Panda, Method::SimilarityOnly, false) => 20.2,
        (EnvKind::Panda, Method::SimilarityOnly, true) => 25.2,
        (EnvKind::Panda, Method::NoRequery, false) => 9.9,
        (EnvKind::Panda, Method::NoRequery, true) => 15.6,
        (EnvKind::Panda, Method::Full, false) => 10.7,
        (EnvKind::Panda, Method::Full, true) => 11.4,
    }
}

/// The online budget of a run's settings: environment steps collected over all iterations plus
/// the gradient steps of the policy and critic (the work that scales with the budget).
fn budget(s: &Settings) -> f64 {
    let iterations = s.iterations as f64;
    let collected = iterations * s.steps_per_iteration as f64;
    let gradient = s.bc_initial_steps as f64
        + iterations * s.bc_steps_per_iteration as f64
        + s.critic_initial_steps as f64
        + iterations * s.critic_steps_per_iteration as f64;
    let evaluated = (iterations + 1.0) * s.eval_episodes as f64 + s.final_eval_episodes as f64;
    // Weights: one collected step, one gradient step and one evaluation episode cost roughly
    // 1, 10 and 100 policy forward passes; only the ratio between two settings is used.
    collected + 10.0 * gradient + 100.0 * evaluated
}

/// The expected seconds of `config`, in the units of the checked-in results: the
/// environment/method/rule table scaled by the run's budget over the `paper` defaults (so the
/// `quick` profile and budget overrides count). A config that does not resolve gets the table
/// value (it fails at once anyway).
pub fn estimated_seconds(config: &RunConfig) -> f64 {
    let base = paper_seconds(config.env, config.method, config.rule);
    let Ok(run) = config.resolve() else {
        return base;
    };
    let paper = Settings::defaults(config.env, crate::run::Profile::Paper);
    let scale = budget(run.settings()) / budget(&paper);
    if scale.is_finite() && scale > 0.0 {
        base * scale
    } else {
        base
    }
}

/// Indices `0..costs.len()` ordered by decreasing cost; equal costs keep their order.
pub fn longest_first(costs: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&a, &b| costs[b].total_cmp(&costs[a]));
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::Profile;

    #[test]
    fn panda_thrifty_outranks_lander_bc_and_quick_costs_less_than_paper() {
        let long = RunConfig::new(EnvKind::Panda, Method::Thrifty);
        let short = RunConfig::new(EnvKind::Lander, Method::Bc);
        assert!(estimated_seconds(&long) > estimated_seconds(&short));
        let quick = RunConfig {
            profile: Profile::Quick,
            ..long.clone()
        };
        assert!(estimated_seconds(&quick) < estimated_seconds(&long));
        assert_eq!(estimated_seconds(&long), 18.5);
    }

    #[test]
    fn longest_first_is_a_stable_descending_order() {
        assert_eq!(longest_first(&[1.0, 3.0, 2.0, 3.0]), vec![1, 3, 2, 0]);
        assert!(longest_first(&[]).is_empty());
    }
}
