//! The lander's scripted expert: Gymnasium's `heuristic` controller.

use crate::env::Expert;

/// Gymnasium's scripted `heuristic` controller for the continuous lander.
///
/// ```text
/// angle_targ = clip(0.5·s0 + 1.0·s2, −0.4, 0.4)
/// hover_targ = 0.55·|s0|
/// angle_todo = 0.5·(angle_targ − s4) − 1.0·s5
/// hover_todo = 0.5·(hover_targ − s1) − 0.5·s3
/// if s6 or s7: angle_todo = 0; hover_todo = −0.5·s3
/// action = clip([20·hover_todo − 1, −20·angle_todo], −1, 1)
/// ```
///
/// Phases (for contrastive pre-training), in [`LANDER_PHASES`] order:
/// 0 `descending` (no leg touches and the side engines are idle), 1 `correcting-angle` (no leg touches
/// and the expert fires a side engine, `|a1| > 0.5`), 2 `touched-down` (a leg touches the ground).
///
/// An observation shorter than 8 values is read as zero-padded; extra values are ignored.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LanderExpert;

/// Names of the [`LanderExpert`] phases.
pub const LANDER_PHASES: [&str; 3] = ["descending", "correcting-angle", "touched-down"];

impl LanderExpert {
    fn action(obs: &[f32]) -> [f32; 2] {
        let s = |i: usize| obs.get(i).copied().unwrap_or(0.0);
        let angle_targ = (0.5 * s(0) + 1.0 * s(2)).clamp(-0.4, 0.4);
        let hover_targ = 0.55 * s(0).abs();
        let mut angle_todo = 0.5 * (angle_targ - s(4)) - 1.0 * s(5);
        let mut hover_todo = 0.5 * (hover_targ - s(1)) - 0.5 * s(3);
        if s(6) != 0.0 || s(7) != 0.0 {
            angle_todo = 0.0;
            hover_todo = -0.5 * s(3);
        }
        [
            (20.0 * hover_todo - 1.0).clamp(-1.0, 1.0),
            (-20.0 * angle_todo).clamp(-1.0, 1.0),
        ]
    }
}

impl Expert for LanderExpert {
    fn act(&self, obs: &[f32]) -> Vec<f32> {
        Self::action(obs).to_vec()
    }

    fn phase(&self, obs: &[f32]) -> usize {
        let s = |i: usize| obs.get(i).copied().unwrap_or(0.0);
        if s(6) != 0.0 || s(7) != 0.0 {
            2
        } else if Self::action(obs)[1].abs() > 0.5 {
            1
        } else {
            0
        }
    }

    fn phase_names(&self) -> &'static [&'static str] {
        &LANDER_PHASES
    }
}
