//! The paper's published success rates (Tables 2–5 of `consistency-il.md`, §6), as fractions, for
//! the tables' "Paper" columns and the figures' hollow markers.
//!
//! The paper does not say whether its feedback noise was executed; its values are shown against
//! the default (`executed`) arms only, and against both rule families of a Consistency-IL variant
//! (the paper ran its own rule). It reports Table 3 for Panda only (the lander grid is summarised as
//! "99.6% on average") and Tables 4 and 5 for Panda only.

use super::arms::{Arm, NoiseKey};
use crate::env::EnvKind;
use crate::noise::NoiseSpec;
use crate::run::{Method, NoiseSemantics};

fn shown(arm: Arm) -> bool {
    arm.semantics == NoiseSemantics::Executed
}

/// Table 2: ablation success per environment and method.
pub fn ablation(env: EnvKind, arm: Arm) -> Option<f64> {
    if !shown(arm) {
        return None;
    }
    let (lunar, panda) = match arm.method {
        Method::Bc => (6.7, 3.3),
        Method::Thrifty => (20.0, 16.7),
        Method::SimilarityOnly => (26.7, 6.7),
        Method::NoRequery => (100.0, 20.0),
        Method::Full => (100.0, 28.3),
        _ => return None,
    };
    Some(
        match env {
            EnvKind::Lander => lunar,
            EnvKind::Panda => panda,
        } / 100.0,
    )
}

fn is(level: NoiseKey, sigma: f32, p: f32) -> bool {
    level == NoiseKey(NoiseSpec { sigma, p }.into())
}

/// Table 3 (Panda): success by feedback level, averaged over the demo-noise levels.
pub fn noise_grid(env: EnvKind, arm: Arm, feedback: NoiseKey) -> Option<f64> {
    if env != EnvKind::Panda || !shown(arm) {
        return None;
    }
    let (thrifty, full) = if is(feedback, 0.3, 1.0) {
        (19.6, 29.6)
    } else if is(feedback, 0.5, 1.0) {
        (3.3, 13.8)
    } else {
        return None;
    };
    match arm.method {
        Method::Thrifty => Some(thrifty / 100.0),
        Method::Full => Some(full / 100.0),
        _ => None,
    }
}

/// The one noise-grid cell the paper states (§6.2): Panda under high demo and high feedback noise.
pub fn noise_grid_cell(env: EnvKind, arm: Arm, demo: NoiseKey, feedback: NoiseKey) -> Option<f64> {
    if env != EnvKind::Panda || !shown(arm) || !is(demo, 0.5, 1.0) || !is(feedback, 0.5, 1.0) {
        return None;
    }
    match arm.method {
        Method::Thrifty => Some(0.017),
        Method::Full => Some(0.05),
        _ => None,
    }
}

/// Table 4 (Panda): success by feedback-noise probability at σ = 0.3.
pub fn frequency(env: EnvKind, arm: Arm, feedback: NoiseKey) -> Option<f64> {
    if env != EnvKind::Panda || !shown(arm) {
        return None;
    }
    let rows = [
        (0.25, 63.3, 58.3),
        (0.5, 61.7, 51.7),
        (0.75, 36.7, 46.7),
        (1.0, 18.3, 21.7),
    ];
    let &(_, thrifty, full) = rows.iter().find(|(p, _, _)| is(feedback, 0.3, *p))?;
    match arm.method {
        Method::Thrifty => Some(thrifty / 100.0),
        Method::Full => Some(full / 100.0),
        _ => None,
    }
}

/// Table 5 (Panda): success by number of bootstrap demonstrations.
pub fn demo_count(env: EnvKind, arm: Arm, demos: usize) -> Option<f64> {
    if env != EnvKind::Panda || !shown(arm) {
        return None;
    }
    let col = [1, 3, 5, 10].iter().position(|&d| d == demos)?;
    let row: [f64; 4] = match arm.method {
        Method::Bc => [0.0, 12.5, 1.7, 0.0],
        Method::Thrifty => [11.7, 23.3, 30.0, 38.3],
        Method::Full => [31.7, 40.0, 36.7, 51.7],
        _ => return None,
    };
    Some(row[col] / 100.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_values_are_found_where_the_paper_has_them() {
        let close = |v: Option<f64>, want: f64| v.is_some_and(|v| (v - want).abs() < 1e-12);
        let full = Arm::default_of(Method::Full);
        assert!(close(ablation(EnvKind::Panda, full), 0.283));
        let medium = NoiseKey(NoiseSpec { sigma: 0.3, p: 1.0 }.into());
        assert!(close(noise_grid(EnvKind::Panda, full, medium), 0.296));
        assert!(close(frequency(EnvKind::Panda, full, medium), 0.217));
        assert!(close(demo_count(EnvKind::Panda, full, 1), 0.317));
        // Not published: the lander's sweeps, the oracle, recorded noise, other counts.
        assert_eq!(frequency(EnvKind::Lander, full, medium), None);
        assert_eq!(
            ablation(EnvKind::Panda, Arm::default_of(Method::Oracle)),
            None
        );
        let recorded = Arm {
            semantics: NoiseSemantics::Recorded,
            ..full
        };
        assert_eq!(ablation(EnvKind::Panda, recorded), None);
        assert_eq!(demo_count(EnvKind::Panda, full, 2), None);
    }
}
