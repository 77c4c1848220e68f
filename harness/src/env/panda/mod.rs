//! panda-gym's `PandaPickAndPlace-v3`, rebuilt on Rapier.
//!
//! A Franka Panda arm (7 revolute joints from the Franka modified-DH table, joint limits, torque
//! limited motors) with a parallel gripper (two prismatic fingers, force-limited motors, friction
//! 1.0) must pick up a 4 cm, 1 kg cube from a table and bring it to a goal on or above the table.
//! The arm is one reduced-coordinate Rapier multibody with a fixed root; its links do not collide
//! with each other. The cube is an ordinary dynamic body: it is held by contact friction only.
//!
//! ## Control (as panda-gym)
//! An action `a` is 4 values in `[-1, 1]` (clipped). The grasp target moves to
//! `ee + 0.05 * a[0..3]` (target `z >= 0`), reached by damped-least-squares inverse kinematics
//! that keeps the gripper pointing down; the IK joint targets drive the joint motors. The finger
//! width target is `width + 0.2 * a[3]` (each finger gets half): `+1` opens, `-1` closes.
//! One step lasts 0.04 s (see [`PandaConfig`] for the physics sub-stepping).
//!
//! ## Observation (25 values, `f32`)
//! | index | content |
//! |---|---|
//! | 0..3 | grasp-target position (m) |
//! | 3..6 | grasp-target linear velocity (m/s) |
//! | 6 | finger width (m, 0 to 0.08) |
//! | 7..10 | cube position (m) |
//! | 10..13 | cube orientation (roll, pitch, yaw; rad) |
//! | 13..16 | cube linear velocity (m/s) |
//! | 16..19 | cube angular velocity (rad/s) |
//! | 19..22 | desired goal (m) |
//! | 22..25 | achieved goal = cube position (m) |
//!
//! Policies take the first 22 values ([`Env::policy_obs_dim`]). The reward is sparse: 0 when the
//! cube is within 0.05 m of the goal, else -1. The episode terminates on success and is truncated
//! after 50 steps.
//!
//! ```
//! use harness::env::panda::{PandaExpert, PandaPickAndPlace};
//! use harness::env::{Env, Expert};
//!
//! let mut env = PandaPickAndPlace::new();
//! let expert = PandaExpert::default();
//! let mut obs = env.reset(0);
//! assert_eq!(obs.len(), 25);
//! let mut steps = 0;
//! loop {
//!     let step = env.step(&expert.act(&obs))?;
//!     steps += 1;
//!     obs = step.obs;
//!     if step.terminated || step.truncated {
//!         assert!(step.success, "the expert solves seed 0");
//!         break;
//!     }
//! }
//! assert!(steps < 50);
//! # Ok::<(), harness::env::EnvError>(())
//! ```

mod expert;
pub mod kinematics;
mod scene;

pub use expert::{Funnel, PandaApproach, PandaExpert, PandaPhase};
pub use kinematics::{IkParams, PandaKinematics};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rapier3d::prelude::*;

use super::{check_action, Env, EnvError, Step};
use kinematics::{ARM_DOF, Q_NEUTRAL};
use scene::Scene;

/// Length of the full observation (19 + desired goal 3 + achieved goal 3).
pub const OBS_DIM: usize = 25;
/// Length of the policy input (19 + desired goal 3).
pub const POLICY_OBS_DIM: usize = 22;
/// Length of the action.
pub const ACT_DIM: usize = 4;
/// Steps after which an episode is truncated.
pub const MAX_EPISODE_STEPS: usize = 50;
/// Distance (m) under which the cube counts as at the goal.
pub const SUCCESS_DISTANCE: f32 = 0.05;
/// Seconds of simulated time per environment step.
pub const STEP_SECONDS: f32 = 0.04;
/// End-effector displacement per unit action (m).
pub const EE_ACTION_SCALE: f64 = 0.05;
/// Finger-width change per unit action (m).
pub const FINGER_ACTION_SCALE: f32 = 0.2;
/// Half-range of the cube's spawn and of the goal's x and y offsets (m).
pub const SPAWN_RANGE: f32 = 0.15;
/// Maximum height of the goal's z offset (m).
pub const GOAL_MAX_HEIGHT: f32 = 0.2;
/// Probability that a goal lies on the table.
pub const GOAL_ON_TABLE_PROB: f32 = 0.3;

/// Number of context features ([`Env::context`]).
pub const CONTEXT_DIM: usize = 9;

/// Observation offsets, for readers of the observation vector.
pub mod obs_index {
    /// Grasp-target position (3).
    pub const EE_POS: usize = 0;
    /// Grasp-target linear velocity (3).
    pub const EE_VEL: usize = 3;
    /// Finger width (1).
    pub const WIDTH: usize = 6;
    /// Cube position (3).
    pub const OBJ_POS: usize = 7;
    /// Cube orientation as roll, pitch, yaw (3).
    pub const OBJ_ROT: usize = 10;
    /// Cube linear velocity (3).
    pub const OBJ_VEL: usize = 13;
    /// Cube angular velocity (3).
    pub const OBJ_ANGVEL: usize = 16;
    /// Desired goal (3).
    pub const GOAL: usize = 19;
    /// Achieved goal (3).
    pub const ACHIEVED: usize = 22;
}

/// Physics and controller settings. The defaults are the tuned values every documented number
/// was measured with.
///
/// panda-gym runs PyBullet at 1/500 s with 20 steps per environment step. The default here is three
/// Rapier steps of 1/75 s, each solved with 2 TGS substeps of 4 projected Gauss–Seidel sweeps (6
/// solver substeps of 6.7 ms per environment step, collision detection every 13.3 ms; the extra
/// sweeps keep a finger that the gravity-loaded arm presses onto the table within 2 mm of its
/// stop). It tracks
/// actions like 20 Rapier steps of 1/500 s (`SUB=20 IT=1 cargo run --release -p harness
/// --example panda_probe` prints the comparison) at a fraction of the cost. Collision detection
/// every 20 ms (two steps of 0.02 s) was too coarse for the closing fingers: a pad moving up to
/// 1.8 cm per step while the hand jitters sideways entered the cube before its contact existed,
/// and the deep penetration squirted the cube out of the gripper.
///
/// The arm links feel gravity ([`PandaConfig::arm_gravity_scale`] 1): panda-gym's
/// position-controlled arm is not gravity compensated, and its torque-limited motors carry the
/// arm's weight. Under jittery commands that makes downward moves faster than upward ones, so the
/// gripper hangs lower (about 1 cm at noise 0.3) — which is what lets panda-gym's noisy expert
/// grasp far more often than a compensated arm does (`docs/environments.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PandaConfig {
    /// Physics timestep (s). `dt * substeps` must equal [`STEP_SECONDS`].
    pub dt: f32,
    /// Physics steps per environment step.
    pub substeps: usize,
    /// Rapier solver iterations (internal TGS substeps) per physics step.
    pub solver_iterations: usize,
    /// Projected Gauss–Seidel sweeps per TGS substep (Rapier's `num_internal_pgs_iterations`).
    /// Two sweeps let the motor chain hold a 1 kg load without creeping.
    pub pgs_iterations: usize,
    /// Arm joint motor stiffness (acceleration-based, 1/s^2). With a damping this large the
    /// motor is a near-rigid first-order servo, like PyBullet's position control: the joint
    /// velocity is driven to about `stiffness / damping` (1/s) times the position error,
    /// within the torque limits.
    pub arm_stiffness: f32,
    /// Arm joint motor damping (acceleration-based, 1/s).
    pub arm_damping: f32,
    /// Reflected rotor inertia added to each arm joint (kg m^2).
    pub arm_armature: f32,
    /// Viscous damping of each arm joint (N m s / rad).
    pub arm_joint_damping: f32,
    /// Finger motor stiffness (force-based, N/m).
    pub finger_stiffness: f32,
    /// Finger motor damping (force-based, N s/m).
    pub finger_damping: f32,
    /// Mass of one finger (kg).
    pub finger_mass: f32,
    /// Reflected inertia added to each finger joint (kg).
    pub finger_armature: f32,
    /// Force limit of each finger motor (N); panda-gym's is 170.
    pub finger_max_force: f32,
    /// Friction coefficient of the finger pads (multiplied by the cube's 0.5); panda-gym's
    /// finger lateral friction is 1.0.
    pub finger_friction: f32,
    /// Whether each finger's position target is clamped to its travel (0 to 0.04 m). panda-gym
    /// sends `(width + 0.2 a[3]) / 2` unclamped, so a closing finger is driven at its force limit
    /// at every opening.
    pub clamp_finger_target: bool,
    /// Natural frequency of Rapier's soft contacts between moving bodies (Hz).
    pub contact_frequency: f32,
    /// Damping ratio of Rapier's soft contacts between moving bodies.
    pub contact_damping_ratio: f32,
    /// Gravity scale of the arm links and fingers: 1 feels gravity (as in panda-gym, whose
    /// position-controlled arm is not gravity compensated), 0 is perfectly compensated.
    pub arm_gravity_scale: f32,
    /// Inverse-kinematics settings.
    pub ik: IkParams,
}

impl Default for PandaConfig {
    fn default() -> Self {
        PandaConfig {
            dt: STEP_SECONDS / 3.0,
            substeps: 3,
            solver_iterations: 2,
            pgs_iterations: 4,
            arm_stiffness: 300_000.0,
            arm_damping: 10_000.0,
            arm_armature: 0.1,
            arm_joint_damping: 0.5,
            finger_stiffness: 30_000.0,
            finger_damping: 200.0,
            finger_mass: 0.05,
            finger_armature: 0.2,
            finger_max_force: 80.0,
            finger_friction: 1.0,
            clamp_finger_target: true,
            contact_frequency: 300.0,
            contact_damping_ratio: 1.0,
            arm_gravity_scale: 1.0,
            ik: IkParams::default(),
        }
    }
}

/// A configuration the environment cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PandaConfigError {
    /// A field is out of range.
    #[error("invalid panda config: {field} {reason}")]
    Invalid {
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl PandaConfig {
    /// Checks ranges and that `dt * substeps` is one environment step (0.04 s).
    pub fn validate(&self) -> Result<(), PandaConfigError> {
        let bad = |field, reason| Err(PandaConfigError::Invalid { field, reason });
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad("dt", "must be positive and finite");
        }
        if self.substeps == 0 {
            return bad("substeps", "must be at least 1");
        }
        if ((self.dt * self.substeps as f32) - STEP_SECONDS).abs() > 1e-5 {
            return bad("dt", "times substeps must equal 0.04 s");
        }
        if self.solver_iterations == 0 {
            return bad("solver_iterations", "must be at least 1");
        }
        if self.pgs_iterations == 0 {
            return bad("pgs_iterations", "must be at least 1");
        }
        let gains = [
            ("arm_stiffness", self.arm_stiffness),
            ("arm_damping", self.arm_damping),
            ("arm_armature", self.arm_armature),
            ("arm_joint_damping", self.arm_joint_damping),
            ("finger_stiffness", self.finger_stiffness),
            ("finger_damping", self.finger_damping),
            ("finger_armature", self.finger_armature),
            ("finger_max_force", self.finger_max_force),
            ("finger_friction", self.finger_friction),
            ("contact_damping_ratio", self.contact_damping_ratio),
            ("arm_gravity_scale", self.arm_gravity_scale),
        ];
        for (field, v) in gains {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, "must be finite and non-negative");
            }
        }
        if !(self.finger_mass.is_finite() && self.finger_mass > 0.0) {
            return bad("finger_mass", "must be positive and finite");
        }
        if !(self.contact_frequency.is_finite() && self.contact_frequency > 0.0) {
            return bad("contact_frequency", "must be positive and finite");
        }
        let ik = &self.ik;
        if ik.max_iters == 0 || !(ik.damping.is_finite() && ik.damping > 0.0) {
            return bad("ik", "needs max_iters >= 1 and a positive damping");
        }
        if !(ik.tolerance_sq.is_finite()
            && ik.rotation_weight.is_finite()
            && ik.null_gain.is_finite())
        {
            return bad(
                "ik",
                "tolerance, rotation weight and null gain must be finite",
            );
        }
        Ok(())
    }
}

/// The grasp target's orientation: pointing down (180 degrees about x).
const DOWN: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];

/// panda-gym's `PandaPickAndPlace-v3` on Rapier. See the [module docs](self).
pub struct PandaPickAndPlace {
    cfg: PandaConfig,
    kin: PandaKinematics,
    scene: Option<Scene>,
    goal: [f32; 3],
    steps: usize,
    done: bool,
}

impl std::fmt::Debug for PandaPickAndPlace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PandaPickAndPlace")
            .field("cfg", &self.cfg)
            .field("goal", &self.goal)
            .field("steps", &self.steps)
            .field("done", &self.done)
            .finish_non_exhaustive()
    }
}

impl Default for PandaPickAndPlace {
    fn default() -> Self {
        Self::new()
    }
}

/// Joint state read from the multibody: 7 arm angles then 2 finger openings, and their rates.
#[derive(Debug, Clone, Copy)]
struct JointState {
    q: [f64; 9],
    qd: [f64; 9],
}

impl PandaPickAndPlace {
    /// The environment with the default [`PandaConfig`]. Call [`Env::reset`] before stepping.
    pub fn new() -> Self {
        Self::with_config(PandaConfig::default()).expect("the default config is valid")
    }

    /// The environment with custom physics/controller settings.
    pub fn with_config(cfg: PandaConfig) -> Result<Self, PandaConfigError> {
        cfg.validate()?;
        let b = scene::BASE_POSITION;
        Ok(PandaPickAndPlace {
            cfg,
            kin: PandaKinematics::at(b),
            scene: None,
            goal: [0.0; 3],
            steps: 0,
            done: true,
        })
    }

    /// The settings in use.
    pub fn config(&self) -> &PandaConfig {
        &self.cfg
    }

    /// Starts an episode with the cube centre at `(cube_xy, 0.02)` and the given goal, instead of
    /// sampling them (for tests and demonstrations). Returns the first observation.
    ///
    /// `cube_xy` is clamped onto the table (x in [-0.8, 0.2], y in [-0.3, 0.3]); non-finite
    /// coordinates of either argument are replaced by 0.
    pub fn reset_with_layout(&mut self, cube_xy: [f32; 2], goal: [f32; 3]) -> Vec<f32> {
        let sane = |v: f32| if v.is_finite() { v } else { 0.0 };
        let cube_xy = [
            sane(cube_xy[0]).clamp(-0.8, 0.2),
            sane(cube_xy[1]).clamp(-0.3, 0.3),
        ];
        self.goal = goal.map(sane);
        self.scene = Some(scene::build(&self.cfg, &Q_NEUTRAL, cube_xy));
        self.steps = 0;
        self.done = false;
        self.observation()
    }

    /// The current goal (m).
    pub fn goal(&self) -> [f32; 3] {
        self.goal
    }

    /// The 7 arm joint angles (rad) then the two finger openings (m), or `None` before `reset`.
    pub fn joint_positions(&self) -> Option<[f64; 9]> {
        self.scene.as_ref().map(|s| read_joints(s).q)
    }

    /// Steps taken in the current episode.
    pub fn episode_steps(&self) -> usize {
        self.steps
    }

    fn observation(&self) -> Vec<f32> {
        let Some(scene) = self.scene.as_ref() else {
            return vec![0.0; OBS_DIM];
        };
        let js = read_joints(scene);
        let mut q = [0.0; ARM_DOF];
        q.copy_from_slice(&js.q[..ARM_DOF]);
        let fk = self.kin.forward(&q);
        let jac = PandaKinematics::jacobian(&fk);
        let mut ee_vel = [0.0f64; 3];
        for (k, v) in ee_vel.iter_mut().enumerate() {
            *v = (0..ARM_DOF).map(|i| jac[k][i] * js.qd[i]).sum();
        }
        let cube = &scene.world.bodies[scene.cube];
        let p = cube.translation();
        let rot = cube.rotation();
        let lv = cube.linvel();
        let av = cube.angvel();
        let euler = quat_to_euler(rot.x, rot.y, rot.z, rot.w);
        let mut obs = Vec::with_capacity(OBS_DIM);
        obs.extend(fk.tcp.p.iter().map(|&v| v as f32));
        obs.extend(ee_vel.iter().map(|&v| v as f32));
        obs.push((js.q[7] + js.q[8]) as f32);
        obs.extend([p.x, p.y, p.z]);
        obs.extend(euler);
        obs.extend([lv.x, lv.y, lv.z]);
        obs.extend([av.x, av.y, av.z]);
        obs.extend(self.goal);
        obs.extend([p.x, p.y, p.z]);
        obs
    }
}

fn read_joints(scene: &Scene) -> JointState {
    let mut js = JointState {
        q: [0.0; 9],
        qd: [0.0; 9],
    };
    if let Some(mb) = scene.world.multibody_joints.get_multibody(scene.arm) {
        let vel = mb.generalized_velocity();
        for (k, &id) in scene.link_ids.iter().enumerate() {
            if let Some(link) = mb.link(id) {
                let c = link.joint().coords();
                js.q[k] = f64::from(if k < ARM_DOF { c[3] } else { c[0] });
                js.qd[k] = vel.get(link.assembly_id()).copied().map_or(0.0, f64::from);
            }
        }
    }
    js
}

/// Velocities below this (m/s or rad/s) are set to zero before each physics step.
const TINY_VELOCITY: f32 = 1e-9;

/// Zeroes vanishing joint and cube velocities. A resting arm's velocities otherwise decay into
/// subnormal floats, which make Rapier's multibody mass-matrix update several times slower.
fn flush_tiny_velocities(scene: &mut Scene) {
    if let Some(mb) = scene.world.multibody_joints.get_multibody_mut(scene.arm) {
        let mut vel = mb.generalized_velocity_mut();
        for v in vel.iter_mut() {
            if v.abs() < TINY_VELOCITY {
                *v = 0.0;
            }
        }
    }
    if let Some(cube) = scene.world.bodies.get_mut(scene.cube) {
        let flush = |v: Vector| {
            Vector::new(
                if v.x.abs() < TINY_VELOCITY { 0.0 } else { v.x },
                if v.y.abs() < TINY_VELOCITY { 0.0 } else { v.y },
                if v.z.abs() < TINY_VELOCITY { 0.0 } else { v.z },
            )
        };
        let (lv, av) = (cube.linvel(), cube.angvel());
        let (flv, fav) = (flush(lv), flush(av));
        if flv != lv {
            cube.set_linvel(flv, false);
        }
        if fav != av {
            cube.set_angvel(fav, false);
        }
    }
}

/// Roll, pitch, yaw (x-y-z extrinsic, PyBullet's `getEulerFromQuaternion`) of a unit quaternion.
fn quat_to_euler(x: f32, y: f32, z: f32, w: f32) -> [f32; 3] {
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

impl Env for PandaPickAndPlace {
    fn spawn(&self) -> Option<Box<dyn Env>> {
        // `self.cfg` passed validation when `self` was made.
        let env = PandaPickAndPlace::with_config(self.cfg).ok()?;
        Some(Box::new(env))
    }

    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    /// The cube starts within [`SUCCESS_DISTANCE`] of the goal.
    fn solved_at_reset(&self, obs: &[f32]) -> bool {
        let (Some(cube), Some(goal)) = (
            obs.get(obs_index::OBJ_POS..obs_index::OBJ_POS + 3),
            obs.get(obs_index::GOAL..obs_index::GOAL + 3),
        ) else {
            return false;
        };
        cube.iter()
            .zip(goal)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
            .sqrt()
            < SUCCESS_DISTANCE
    }

    fn context_dim(&self) -> usize {
        CONTEXT_DIM
    }

    /// cube − grasp target (3), goal − cube (3), finger width, grasp-target height, cube height.
    fn context(&self, obs: &[f32]) -> Vec<f32> {
        if obs.len() < obs_index::ACHIEVED {
            return Vec::new();
        }
        let (ee, cube, goal) = (
            &obs[obs_index::EE_POS..obs_index::EE_POS + 3],
            &obs[obs_index::OBJ_POS..obs_index::OBJ_POS + 3],
            &obs[obs_index::GOAL..obs_index::GOAL + 3],
        );
        let mut c = Vec::with_capacity(CONTEXT_DIM);
        c.extend((0..3).map(|i| cube[i] - ee[i]));
        c.extend((0..3).map(|i| goal[i] - cube[i]));
        c.extend([obs[obs_index::WIDTH], ee[2], cube[2]]);
        c
    }

    fn policy_obs_dim(&self) -> usize {
        POLICY_OBS_DIM
    }

    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn max_episode_steps(&self) -> usize {
        MAX_EPISODE_STEPS
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = StdRng::seed_from_u64(seed);
        // panda-gym samples the goal first, then the object.
        let mut goal = [
            rng.random_range(-SPAWN_RANGE..SPAWN_RANGE),
            rng.random_range(-SPAWN_RANGE..SPAWN_RANGE),
            rng.random_range(0.0..GOAL_MAX_HEIGHT),
        ];
        if rng.random::<f32>() < GOAL_ON_TABLE_PROB {
            goal[2] = 0.0;
        }
        goal[2] += scene::CUBE_HALF;
        let cube = [
            rng.random_range(-SPAWN_RANGE..SPAWN_RANGE),
            rng.random_range(-SPAWN_RANGE..SPAWN_RANGE),
        ];
        self.reset_with_layout(cube, goal)
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        check_action(action, ACT_DIM)?;
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let Some(scene) = self.scene.as_mut() else {
            return Err(EnvError::EpisodeOver);
        };
        let a: [f32; ACT_DIM] = std::array::from_fn(|i| action[i].clamp(-1.0, 1.0));

        let js = read_joints(scene);
        let mut q = [0.0; ARM_DOF];
        q.copy_from_slice(&js.q[..ARM_DOF]);
        let ee = self.kin.forward(&q).tcp.p;
        let mut target = [0.0; 3];
        for k in 0..3 {
            target[k] = ee[k] + EE_ACTION_SCALE * f64::from(a[k]);
        }
        target[2] = target[2].max(0.0);
        let q_target = self.kin.inverse(&q, target, &DOWN, &self.cfg.ik);
        let width = (js.q[7] + js.q[8]) as f32;
        let mut finger_target = (width + FINGER_ACTION_SCALE * a[3]) / 2.0;
        if self.cfg.clamp_finger_target {
            finger_target = finger_target.clamp(0.0, scene::FINGER_MAX);
        }

        if let Some(mb) = scene.world.multibody_joints.get_multibody_mut(scene.arm) {
            for (k, &id) in scene.link_ids.iter().enumerate() {
                if let Some(link) = mb.link_mut(id) {
                    if k < ARM_DOF {
                        link.joint.data.set_motor_position(
                            JointAxis::AngX,
                            q_target[k] as f32,
                            self.cfg.arm_stiffness,
                            self.cfg.arm_damping,
                        );
                    } else {
                        link.joint.data.set_motor_position(
                            JointAxis::LinX,
                            finger_target,
                            self.cfg.finger_stiffness,
                            self.cfg.finger_damping,
                        );
                    }
                }
            }
        }
        for _ in 0..self.cfg.substeps {
            flush_tiny_velocities(scene);
            scene.world.step();
        }

        let obs = self.observation();
        self.steps += 1;
        let achieved = &obs[obs_index::ACHIEVED..obs_index::ACHIEVED + 3];
        let d = achieved
            .iter()
            .zip(self.goal.iter())
            .map(|(a, g)| (a - g) * (a - g))
            .sum::<f32>()
            .sqrt();
        let success = d < SUCCESS_DISTANCE;
        let terminated = success;
        let truncated = self.steps >= MAX_EPISODE_STEPS;
        self.done = terminated || truncated;
        Ok(Step {
            obs,
            reward: if success { 0.0 } else { -1.0 },
            terminated,
            truncated,
            success,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Rapier multibody and the analytic DH model agree on where link 7 is, so the reported
    /// grasp target is where the simulated fingers are.
    #[test]
    fn multibody_matches_the_dh_model() {
        let mut env = PandaPickAndPlace::new();
        env.reset_with_layout([0.1, 0.1], [-0.3, 0.3, 0.3]);
        let actions = [
            [1.0, -0.5, 0.3, 1.0],
            [-0.4, 1.0, -1.0, 0.0],
            [0.2, 0.2, 1.0, -1.0],
        ];
        for a in actions.iter().cycle().take(12) {
            env.step(a).expect("step");
            let scene = env.scene.as_ref().expect("reset");
            let js = read_joints(scene);
            let q: [f64; ARM_DOF] = std::array::from_fn(|i| js.q[i]);
            let fk = env.kin.forward(&q);
            let link7 = scene
                .world
                .multibody_joints
                .get_multibody(scene.arm)
                .and_then(|mb| mb.link(scene.link_ids[6]));
            let body = &scene.world.bodies[link7.expect("link 7").rigid_body_handle()];
            let p = body.translation();
            let want = fk.links[6].p;
            let err = ((f64::from(p.x) - want[0]).powi(2)
                + (f64::from(p.y) - want[1]).powi(2)
                + (f64::from(p.z) - want[2]).powi(2))
            .sqrt();
            assert!(err < 1e-4, "link 7 at {p:?}, DH model says {want:?}");
            // The z axis of link 7 matches too.
            let z = body.rotation() * Vector::Z;
            let wz = fk.links[6].axis(2);
            let dot = f64::from(z.x) * wz[0] + f64::from(z.y) * wz[1] + f64::from(z.z) * wz[2];
            assert!(dot > 0.9999, "link 7 z axis {z:?} vs {wz:?}");
        }
    }

    #[test]
    fn euler_angles_follow_pybullet() {
        // 90 degrees about z: yaw = pi/2.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let e = quat_to_euler(0.0, 0.0, h, h);
        assert!(
            e[0].abs() < 1e-6
                && e[1].abs() < 1e-6
                && (e[2] - std::f32::consts::FRAC_PI_2).abs() < 1e-6
        );
        // 90 degrees about x: roll = pi/2.
        let e = quat_to_euler(h, 0.0, 0.0, h);
        assert!(
            (e[0] - std::f32::consts::FRAC_PI_2).abs() < 1e-6
                && e[1].abs() < 1e-6
                && e[2].abs() < 1e-6
        );
    }

    #[test]
    fn invalid_configs_are_rejected() {
        let bad_dt = PandaConfig {
            dt: 0.03,
            ..PandaConfig::default()
        };
        assert!(matches!(
            PandaPickAndPlace::with_config(bad_dt),
            Err(PandaConfigError::Invalid { field: "dt", .. })
        ));
        let nan = PandaConfig {
            arm_stiffness: f32::NAN,
            ..PandaConfig::default()
        };
        assert!(PandaPickAndPlace::with_config(nan).is_err());
        let zero = PandaConfig {
            solver_iterations: 0,
            ..PandaConfig::default()
        };
        assert!(PandaPickAndPlace::with_config(zero).is_err());
        assert!(PandaConfig::default().validate().is_ok());
    }
}
