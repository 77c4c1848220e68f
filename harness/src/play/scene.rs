//! What the page draws: the lander's terrain and hull, or the Panda's joints, gripper, cube and
//! goal, read from the simulator after each step (world units; the page only projects them).

use crate::env::lander::{self, LunarLander};
use crate::env::panda::kinematics::PandaKinematics;
use crate::env::panda::{obs_index, PandaPickAndPlace};
use crate::env::{Env, EnvKind};
use serde::Serialize;

/// The Panda's base position in the world (m), as the environment places it.
const PANDA_BASE: [f64; 3] = [-0.6, 0.0, 0.0];

/// One drawable state of the scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Scene {
    /// The lunar lander (world units: 20 × 13.3, y up).
    Lander {
        /// Terrain heights at x = W/10 · i, i = 0..11.
        terrain: Vec<f32>,
        /// Helipad x range and height.
        helipad: [f32; 3],
        /// Viewport width and height.
        size: [f32; 2],
        /// Hull position x, y and angle (rad).
        hull: [f32; 3],
        /// Leg ground contacts (left, right).
        legs: [bool; 2],
    },
    /// Panda pick-and-place (m, z up, the table top at z = 0).
    Panda {
        /// The base, joint frames 1 to 7 and the grasp target, in order along the arm.
        arm: Vec<[f32; 3]>,
        /// The opening between the fingers (m).
        width: f32,
        /// Cube centre.
        cube: [f32; 3],
        /// Cube orientation (the observation's Euler angles, rad).
        cube_rot: [f32; 3],
        /// The goal position.
        goal: [f32; 3],
    },
}

/// The environment a session steps, with what its scene needs beyond the observation.
pub enum PlayEnv {
    /// The lander.
    Lander(LunarLander),
    /// Panda pick-and-place.
    Panda(PandaPickAndPlace),
}

impl PlayEnv {
    /// A fresh environment of `kind`.
    pub fn new(kind: EnvKind) -> Self {
        match kind {
            EnvKind::Lander => PlayEnv::Lander(LunarLander::new()),
            EnvKind::Panda => PlayEnv::Panda(PandaPickAndPlace::new()),
        }
    }

    /// A fresh environment of `config.env` with the settings the learner's runs use (the
    /// lander's wind).
    pub fn for_config(config: &crate::run::RunConfig) -> Result<Self, super::PlayError> {
        let mut env = PlayEnv::new(config.env);
        let wind = config
            .resolve()
            .map_err(|e| super::PlayError::Config(e.to_string()))?
            .settings()
            .lander;
        env.env_mut()
            .set_wind(wind)
            .map_err(|e| super::PlayError::Config(e.to_string()))?;
        Ok(env)
    }

    /// The environment as the learning loop sees it.
    pub fn env_mut(&mut self) -> &mut dyn Env {
        match self {
            PlayEnv::Lander(e) => e,
            PlayEnv::Panda(e) => e,
        }
    }

    /// The environment, read-only.
    pub fn env(&self) -> &dyn Env {
        match self {
            PlayEnv::Lander(e) => e,
            PlayEnv::Panda(e) => e,
        }
    }

    /// The scene at full observation `obs` (the environment's current state).
    pub fn scene(&self, obs: &[f32]) -> Scene {
        let at = |i: usize| obs.get(i).copied().unwrap_or(0.0);
        let v3 = |i: usize| [at(i), at(i + 1), at(i + 2)];
        match self {
            PlayEnv::Lander(e) => {
                let (x, y) = e.hull_position().unwrap_or((lander::W / 2.0, lander::H));
                Scene::Lander {
                    terrain: e.terrain().to_vec(),
                    helipad: [lander::HELIPAD_X1, lander::HELIPAD_X2, lander::HELIPAD_Y],
                    size: [lander::W, lander::H],
                    hull: [x, y, at(4)],
                    legs: [at(6) > 0.5, at(7) > 0.5],
                }
            }
            PlayEnv::Panda(e) => {
                let kin = PandaKinematics::at(PANDA_BASE);
                let mut arm = vec![PANDA_BASE.map(|v| v as f32)];
                if let Some(q) = e.joint_positions() {
                    let mut arm_q = [0.0; 7];
                    arm_q.copy_from_slice(&q[..7]);
                    let fk = kin.forward(&arm_q);
                    arm.extend(fk.links.iter().map(|f| f.p.map(|v| v as f32)));
                    arm.push(fk.tcp.p.map(|v| v as f32));
                }
                Scene::Panda {
                    arm,
                    width: at(obs_index::WIDTH),
                    cube: v3(obs_index::OBJ_POS),
                    cube_rot: v3(obs_index::OBJ_ROT),
                    goal: v3(obs_index::GOAL),
                }
            }
        }
    }
}
