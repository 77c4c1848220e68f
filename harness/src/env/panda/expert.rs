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

crate::named_enum! {
    /// How the Panda expert approaches the cube (the setting `panda_approach`).
    #[derive(Default)]
    pub enum PandaApproach("Panda approach") {
        /// The switching rules of [`PandaExpert`] (1 cm over the cube, then descend): the default,
        /// every result before the funnel was measured with it.
        #[default]
        Switch = "switch",
        /// The continuous rules of [`Funnel`] (at its defaults).
        Funnel = "funnel",
    }
}

impl PandaApproach {
    /// Whether this is the default, [`PandaApproach::Switch`].
    pub fn is_switch(&self) -> bool {
        *self == PandaApproach::Switch
    }
}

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
    /// `None` (the default): the switching rules above. `Some`: the continuous rules of
    /// [`Funnel`] replace rules 2–4, so that the clean label is a continuous function of the
    /// state wherever the cube is not held.
    pub funnel: Option<Funnel>,
}

/// A continuous approach for [`PandaExpert`]: the grasp target is steered to a height above the cube
/// that shrinks with the horizontal distance, and the gripper command blends from open to closed
/// with the distance to the grasp pose, instead of switching at 1 cm.
///
/// The switching expert's clean labels over the cube become a mixture of "descend" and "hover"
/// when executed noise moves the hand by more than its 1 cm tolerance per step (σ 0.3 moves it by
/// 1.5 cm), and a learner fits the mixture's mean and hovers (docs/notebook/2026-12-24-dart-check.md).
/// Here, when not holding the cube:
/// - height target above the cube centre `h = clamp(slope · (xy − xy_free), 0, hover_height)`,
///   xyz action `gain · (cube + (0, 0, h) − grasp target)`;
/// - the gripper `clamp((m − close_at) / close_band, −1, 1)` with `m = max(xy, above − z_tolerance)`
///   the distance to the grasp pose: open far from it, closed at it, linear in between;
/// - with the gripper not yet open (width ≤ `open_width`) and the cube not within the close band,
///   the z action is not allowed below 0, so a closed gripper does not push down onto the cube.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Funnel {
    /// Height gained per metre of horizontal distance (dimensionless).
    pub slope: f32,
    /// Horizontal distance (m) under which the target is the cube centre.
    pub xy_free: f32,
    /// Distance to the grasp pose (m) at which the gripper command is 0.
    pub close_at: f32,
    /// Half-width (m) of the gripper's blend from open to closed.
    pub close_band: f32,
}

impl Default for Funnel {
    fn default() -> Self {
        Funnel {
            slope: 2.0,
            xy_free: 0.005,
            close_at: 0.012,
            close_band: 0.005,
        }
    }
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
            funnel: None,
        }
    }
}

impl PandaExpert {
    /// The default expert with the given approach.
    pub fn with_approach(approach: PandaApproach) -> Self {
        PandaExpert {
            funnel: match approach {
                PandaApproach::Switch => None,
                PandaApproach::Funnel => Some(Funnel::default()),
            },
            ..PandaExpert::default()
        }
    }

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
        } else if let Some(f) = self.funnel {
            let h = (f.slope * (xy - f.xy_free)).clamp(0.0, self.hover_height);
            let m = xy.max(above - self.z_tolerance);
            let grip = ((m - f.close_at) / f.close_band).clamp(-1.0, 1.0);
            let mut az = k * (obj[2] + h - ee[2]);
            if width <= self.open_width && m > f.close_at + f.close_band {
                az = az.max(0.0);
            }
            let phase = if m <= f.close_at {
                PandaPhase::Grasp
            } else if h < self.hover_height {
                PandaPhase::Descend
            } else {
                PandaPhase::Approach
            };
            (
                [k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), az, grip],
                phase,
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
