//! A stateless scripted expert for [`PandaPickAndPlace`](super::PandaPickAndPlace).

use super::obs_index as ix;
use super::{ACT_DIM, POLICY_OBS_DIM};
use crate::env::Expert;

/// The expert's phases, in the order of [`PandaExpert::phase_names`](Expert::phase_names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PandaPhase {
    /// Move above the cube with the gripper open.
    Approach = 0,
    /// Lower the open gripper around the cube.
    Descend = 1,
    /// Close the gripper on the cube.
    Grasp = 2,
    /// Carry the held cube to the goal.
    Carry = 3,
}

const PHASE_NAMES: [&str; 4] = ["approach", "descend", "grasp", "carry"];

/// A pure function of the observation and goal (the first 22 values suffice), after the expert
/// measured in panda-gym (99% success there):
/// 1. holding (grasp target within `hold_distance` of the cube, width in `hold_width`): carry,
///    `gain * (goal - cube)`, gripper closed;
/// 2. not over the cube (xy distance above `xy_tolerance`): go to `hover_height` above it,
///    gripper open;
/// 3. above the cube (higher than `z_tolerance`): descend towards its centre, gripper open (if the
///    gripper is not yet open, open it first);
/// 4. otherwise: hold the height, track the cube in xy, close the gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PandaExpert {
    /// Proportional gain from position error (m) to action.
    pub gain: f32,
    /// Distance grasp-target to cube (m) under which the cube may be held.
    pub hold_distance: f32,
    /// Finger widths (m) that count as holding the 4 cm cube.
    pub hold_width: (f32, f32),
    /// Horizontal distance (m) that counts as over the cube.
    pub xy_tolerance: f32,
    /// Height above the cube centre (m) to approach at.
    pub hover_height: f32,
    /// Height above the cube centre (m) at which the descent stops.
    pub z_tolerance: f32,
    /// Width (m) above which the gripper counts as open.
    pub open_width: f32,
}

impl Default for PandaExpert {
    fn default() -> Self {
        PandaExpert {
            gain: 10.0,
            hold_distance: 0.02,
            hold_width: (0.03, 0.05),
            xy_tolerance: 0.01,
            hover_height: 0.05,
            z_tolerance: 0.01,
            open_width: 0.05,
        }
    }
}

impl PandaExpert {
    /// The action and phase at `obs`, or `None` if `obs` is shorter than 22 values or not finite.
    pub fn decide(&self, obs: &[f32]) -> Option<([f32; ACT_DIM], PandaPhase)> {
        if obs.len() < POLICY_OBS_DIM || obs[..POLICY_OBS_DIM].iter().any(|v| !v.is_finite()) {
            return None;
        }
        let ee = [obs[ix::EE_POS], obs[ix::EE_POS + 1], obs[ix::EE_POS + 2]];
        let width = obs[ix::WIDTH];
        let obj = [obs[ix::OBJ_POS], obs[ix::OBJ_POS + 1], obs[ix::OBJ_POS + 2]];
        let goal = [obs[ix::GOAL], obs[ix::GOAL + 1], obs[ix::GOAL + 2]];
        let k = self.gain;
        let dist = |a: [f32; 3], b: [f32; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        let xy = ((ee[0] - obj[0]).powi(2) + (ee[1] - obj[1]).powi(2)).sqrt();
        let above = ee[2] - obj[2];
        let holding = dist(ee, obj) < self.hold_distance
            && width > self.hold_width.0
            && width < self.hold_width.1;
        let (mut a, phase) = if holding {
            (
                [
                    k * (goal[0] - obj[0]),
                    k * (goal[1] - obj[1]),
                    k * (goal[2] - obj[2]),
                    -1.0,
                ],
                PandaPhase::Carry,
            )
        } else if xy > self.xy_tolerance {
            let target = [obj[0], obj[1], obj[2] + self.hover_height];
            (
                [
                    k * (target[0] - ee[0]),
                    k * (target[1] - ee[1]),
                    k * (target[2] - ee[2]),
                    1.0,
                ],
                PandaPhase::Approach,
            )
        } else if above > self.z_tolerance {
            if width > self.open_width {
                (
                    [
                        k * (obj[0] - ee[0]),
                        k * (obj[1] - ee[1]),
                        k * (obj[2] - ee[2]),
                        1.0,
                    ],
                    PandaPhase::Descend,
                )
            } else {
                // Over the cube with a closed gripper: open before going down.
                (
                    [k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), 0.0, 1.0],
                    PandaPhase::Descend,
                )
            }
        } else {
            (
                [k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), 0.0, -1.0],
                PandaPhase::Grasp,
            )
        };
        for v in a.iter_mut() {
            *v = v.clamp(-1.0, 1.0);
        }
        Some((a, phase))
    }
}

impl Expert for PandaExpert {
    /// The expert action; a zero action for an observation it cannot read.
    fn act(&self, obs: &[f32]) -> Vec<f32> {
        self.decide(obs)
            .map_or_else(|| vec![0.0; ACT_DIM], |(a, _)| a.to_vec())
    }

    fn phase(&self, obs: &[f32]) -> usize {
        self.decide(obs).map_or(0, |(_, p)| p as usize)
    }

    fn phase_names(&self) -> &'static [&'static str] {
        &PHASE_NAMES
    }
}
