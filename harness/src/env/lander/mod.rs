//! Gymnasium's `LunarLanderContinuous-v3`, rebuilt on Rapier (`rapier2d`), and its scripted expert.
//!
//! The task, observation, action semantics, terrain, reward shaping, fuel costs and termination rules
//! follow Gymnasium 1.4.0's `lunar_lander.py` (`gymnasium/envs/box2d/lunar_lander.py`). The
//! physics engine differs (Rapier instead of Box2D), so the trajectories are not bit-identical to
//! Gymnasium's; where the engines differ, this module defines the equivalent and documents it:
//!
//! * **At rest** (Box2D's "lander not awake", worth +100): Rapier's sleeping uses other thresholds and
//!   timings, so it is switched off and Box2D's own rule is applied instead: every body of the lander
//!   (hull and both legs) has a linear speed below [`REST_LINEAR_SPEED`] and an angular speed below
//!   [`REST_ANGULAR_SPEED`] for [`REST_STEPS`] consecutive steps (Box2D's `b2_linearSleepTolerance`,
//!   `b2_angularSleepTolerance` and `b2_timeToSleep` = 0.5 s at 50 Hz).
//! * **Contacts** (Box2D's begin/end-contact callbacks): a collider pair is *touching* when its
//!   narrow-phase contact manifolds hold a point at a signed distance of at most
//!   [`CONTACT_DISTANCE`]. Rapier, like Box2D, runs collision detection at the start of a step, so the
//!   contact flags of an observation describe the configuration at the start of the step that produced
//!   it, exactly as in Gymnasium. Rapier's contact recycling (which may leave distances stale) is
//!   disabled so the flags are exact.
//! * **Skins**: Box2D rounds polygons and edges with a 0.01 skin; Rapier's shapes here are sharp, so
//!   resting bodies sit 0.02 lower (0.6 pixels) than in Box2D.
//! * **Solver**: one env step is one Rapier step of 1/50 s with [`SOLVER_ITERATIONS`] substeps (Rapier's
//!   TGS-soft solver), in place of Box2D's 180 velocity and 60 position iterations.
//! * **Legs at reset**: Box2D creates each leg 18/30 above its joint-consistent place, at an angle that
//!   violates its joint limit, and its position solver snaps the leg onto the joint during the reset
//!   step without adding momentum. Rapier's soft joints would pull the legs over several steps, adding
//!   momentum, so the legs are created where Box2D's reset step leaves them: on their joint anchor, at
//!   their resting joint limit (±0.4 rad).
//! * **Leg motors**: Box2D holds each leg against its resting limit with a velocity motor (speed
//!   0.3 rad/s towards the limit, torque at most 40), solved together with the contacts, so a leg
//!   is rigid until its load exceeds 40 N·m and then folds. Rapier's solver (0.36) solves joints
//!   before contacts and lets the contacts win, so a torque-bounded motor on a leg that touches the
//!   ground gives no support at all (the legs fold flat under the hull). Each leg therefore has two
//!   regimes (`Sim::update_leg_regimes`, after every step):
//!   * **jointed** (in flight, at touchdown, and whenever the load exceeds 40 N·m): the leg is its own
//!     body on a Rapier revolute joint with Box2D's anchors and limits but no motor, and the motor is
//!     an explicit torque pair between hull and leg, applied every step:
//!     * a spring holding the leg at its limit: 40 · clamp(fold / [`LEG_SPRING_RAMP`], 0, 1), where
//!       `fold` is how far the leg is folded past its resting limit; the ramp keeps the torque from
//!       fighting the limit at rest. As in Box2D, a leg folds once the load exceeds 40 N·m (so hard
//!       landings fold the legs and a free fall crashes);
//!     * damping of the leg's rotation relative to the hull ([`LEG_DAMPING_AIR`],
//!       [`LEG_DAMPING_GROUND`]), which with the spring is clamped to ±40 N·m;
//!   * **welded** (Box2D's leg held by its motor): a jointed leg that touches the ground, is folded by
//!     less than [`LEG_SPRING_RAMP`] (spring torque under 40 N·m) and turns relative to the hull
//!     slower than [`LEG_WELD_ANGULAR_SPEED`] is welded where it is: its collider moves to the hull
//!     body at its current pose relative to the hull, its own body (and with it the joint) is
//!     disabled and its torques are off. The lander is then one rigid body on rigid contacts, as in
//!     Box2D. A welded leg is released (its body re-enabled at the collider's pose, moving with the
//!     hull's velocity there, the collider back on it) when it leaves the ground or when the ground's
//!     contact forces of the last step (normal and friction impulses over the step, at the solver
//!     contact points) exert more than 40 N·m about its joint anchor in the fold direction. While
//!     welded, a leg's speeds for the at-rest rule are the hull's velocity at the leg's centre (what
//!     Box2D measures for a held leg), and the hull's observed velocity is taken at the hull's own
//!     centre of mass. (The weld keeps the hull's velocity and drops the leg's own motion relative to
//!     it, under 2°/s; the leg is 1.5% of the lander's mass.)
//!
//!   Box2D's stiff motor also damps the lander's bouncing and rocking on its legs; the hull gets
//!   [`HULL_GROUND_DAMPING`] linear and angular damping while a leg touches the ground (none in
//!   flight). With jointed legs only, the landed hull bounced on the leg springs (3.6 Hz) and at
//!   executed noise σ 0.5 the expert came to rest in 1% of episodes against Gymnasium's 20%; with the
//!   two regimes 22.5% (σ 0 / 0.1 / 0.3: 99.5 / 99.5 / 99.0% against 99.5 / 99.5 / 98.5%) and the
//!   clean expert's episodes last 208 steps instead of 239 (Gymnasium 204); see
//!   `docs/environments.md`, "fourth pass".
//! * **Friction** combines by the geometric mean, as in Box2D (legs keep Box2D's default 0.2).
//! * **Angle**: the observed angle is unwrapped (continuous over full turns), like Box2D's body angle.
//!
//! * **Wind**: Gymnasium's wind and turbulence (`enable_wind`) are available as [`Wind`] (module
//!   [`wind`] says how they blow); [`LunarLander::new`] is the calm lander. On the windy lander the
//!   ground damping above acts on the hull's vertical and angular motion, and on its horizontal
//!   motion only while both legs are welded: a lander that the wind carries sideways touches down
//!   with a horizontal speed the calm lander hardly ever has, and Box2D lets it slide on the
//!   ground's friction (or tip over onto the hull) where a damped hull would stop within a few
//!   steps. `cargo run --release -p harness --example lander_wind_probe -- W T N` and its
//!   Gymnasium peer `scripts/lander_wind_probe.py` compare how the episodes end. The calm lander
//!   keeps the damping on every motion, so its episodes are unchanged bit for bit.
//!
//! Everything else (constants, the engines' impulses and dispersion, the order of random draws) is
//! Gymnasium's.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rapier2d::prelude::*;

use super::{check_action, Env, EnvError, Step};

mod expert;
mod sim;
pub mod wind;
pub use expert::{LanderExpert, LANDER_PHASES};
use sim::{GroundDamping, Sim};
use wind::Gusts;
pub use wind::{Wind, MAX_WIND_POWER};

/// Env steps per second of simulated time (one Rapier step per env step).
pub const FPS: f32 = 50.0;
/// Pixels per world unit.
pub const SCALE: f32 = 30.0;
/// Impulse scale of the main engine.
pub const MAIN_ENGINE_POWER: f32 = 13.0;
/// Impulse scale of the side engines.
pub const SIDE_ENGINE_POWER: f32 = 0.6;
/// Bound of each component of the random force applied at reset (N, uniform in ±).
pub const INITIAL_RANDOM: f32 = 1000.0;
/// World width (viewport 600 px).
pub const W: f32 = 600.0 / SCALE;
/// World height (viewport 400 px).
pub const H: f32 = 400.0 / SCALE;
/// Height of the helipad (world units).
pub const HELIPAD_Y: f32 = H / 4.0;
/// Left end of the helipad (world units).
pub const HELIPAD_X1: f32 = W / 10.0 * 4.0;
/// Right end of the helipad (world units).
pub const HELIPAD_X2: f32 = W / 10.0 * 6.0;
/// Gravity (world units / s², downwards).
pub const GRAVITY: f32 = -10.0;
/// Steps after which an episode is truncated.
pub const MAX_EPISODE_STEPS: usize = 1000;
/// Episode return at which the task counts as solved (Gymnasium's `reward_threshold`).
pub const SUCCESS_RETURN: f64 = 200.0;

/// Solver substeps per env step (Rapier's `num_solver_iterations`).
pub const SOLVER_ITERATIONS: usize = 2;
/// Contact distance (world units) at or below which two colliders count as touching.
pub const CONTACT_DISTANCE: f32 = 0.005;
/// Linear speed (world units / s) below which a body may come to rest (Box2D's sleep tolerance).
pub const REST_LINEAR_SPEED: f32 = 0.01;
/// Angular speed (rad / s) below which a body may come to rest (Box2D's 2 degrees / s).
pub const REST_ANGULAR_SPEED: f32 = 2.0 * std::f32::consts::PI / 180.0;
/// Consecutive steps below both speeds after which the lander is at rest (0.5 s).
pub const REST_STEPS: u32 = 25;
/// Fold angle (rad) over which the leg spring torque ramps from 0 (at the resting limit) to 40;
/// also the largest fold at which a leg on the ground is welded to the hull (spring under 40 N·m).
pub const LEG_SPRING_RAMP: f32 = 0.05;
/// Damping gain (N·m·s/rad) of a leg's relative rotation while it touches the ground.
pub const LEG_DAMPING_GROUND: f32 = 5.0;
/// Damping gain (N·m·s/rad) of a leg's relative rotation in the air.
pub const LEG_DAMPING_AIR: f32 = 2.0;
/// Linear and angular damping (1/s) of the hull while a leg touches the ground.
pub const HULL_GROUND_DAMPING: f32 = 10.0;
/// Relative angular speed (rad / s) of a leg about the hull below which a jointed leg on the ground
/// (folded by less than [`LEG_SPRING_RAMP`]) is welded to the hull: Box2D's 2°/s rest tolerance, so
/// a leg that still swings on its spring stays jointed. With the welds, the expert at executed noise
/// σ 0.5 comes to rest in 22.5% of 200 episodes (1% with jointed legs only, Gymnasium 20%).
pub const LEG_WELD_ANGULAR_SPEED: f32 = REST_ANGULAR_SPEED;

const LANDER_POLY: [(f32, f32); 6] = [
    (-14.0, 17.0),
    (-17.0, 0.0),
    (-17.0, -10.0),
    (17.0, -10.0),
    (17.0, 0.0),
    (14.0, 17.0),
];
const LEG_AWAY: f32 = 20.0;
const LEG_DOWN: f32 = 18.0;
const LEG_W: f32 = 2.0;
const LEG_H: f32 = 8.0;
const LEG_SPRING_TORQUE: f32 = 40.0;
/// Joint side of `legs[0]` and `legs[1]` (the leg on side −1 sits at `+x`).
const LEG_SIDES: [f32; 2] = [-1.0, 1.0];
const LEG_REST_ANGLE: f32 = 0.4;
const LEG_MAX_ANGLE: f32 = 0.9;
const SIDE_ENGINE_HEIGHT: f32 = 14.0;
const SIDE_ENGINE_AWAY: f32 = 12.0;
const MAIN_ENGINE_Y_LOCATION: f32 = 4.0;
const CHUNKS: usize = 11;

/// Length of the observation.
pub const OBS_DIM: usize = 8;
/// Length of the action.
pub const ACT_DIM: usize = 2;

/// How a lander episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum LanderOutcome {
    /// The hull touched the ground (reward −100).
    Crashed,
    /// The lander left the screen sideways, `|x_obs| ≥ 1` (reward −100).
    OutOfBounds,
    /// The lander came to rest (reward +100).
    Landed,
    /// The episode reached [`MAX_EPISODE_STEPS`] without terminating.
    TimeLimit,
}

/// Gymnasium's `LunarLanderContinuous-v3` on Rapier.
///
/// Observation (8 values): `(x − 10)/10`, `(y − (H/4 + 18/30))/(H/2)`, `vx·(W/2)/50`,
/// `vy·(H/2)/50`, angle (rad, unwrapped), `20·ω/50`, leg contact of the leg on joint side −1
/// (placed at `+x`, Gymnasium's `legs[0]`), leg contact of the leg on joint side +1 (0 or 1).
/// Action (2 values, clipped to [−1, 1]): main engine fires with throttle `(a0 + 1)/2` when
/// `a0 > 0`; the side engine on the `sign(a1)` side fires with throttle `|a1|` when `|a1| > 0.5`,
/// exactly as in Gymnasium.
///
/// Reward: shaping difference minus fuel (0.3 per main-engine throttle unit, 0.03 per side-engine
/// unit); −100 on crash or leaving the screen, +100 on coming to rest. Episodes are truncated at
/// [`MAX_EPISODE_STEPS`] steps. An episode is a success when its return is at least
/// [`SUCCESS_RETURN`] (200); [`Step::success`] is set on the step at which the lander comes to rest.
///
/// ```
/// use harness::env::{Env, Expert, LanderExpert, LunarLander};
///
/// let mut env = LunarLander::new();
/// let mut obs = env.reset(42);
/// let mut episode_return = 0.0;
/// loop {
///     let step = env.step(&LanderExpert.act(&obs)).unwrap();
///     episode_return += f64::from(step.reward);
///     if step.terminated || step.truncated {
///         break;
///     }
///     obs = step.obs;
/// }
/// println!("return {episode_return:.1}, outcome {:?}", env.outcome());
/// ```
///
/// With [`LunarLander::with_wind`] (or [`Env::set_wind`]) it blows Gymnasium's wind and
/// turbulence ([`Wind`]); [`LunarLander::new`] is the calm lander.
///
/// See the [module docs](self) for how the Box2D behaviour is reproduced on Rapier.
pub struct LunarLander {
    sim: Option<Sim>,
    wind: Wind,
    /// The current episode's wind phases; `None` when calm.
    gusts: Option<Gusts>,
    /// Wind force (N, horizontal) and turbulence torque (N·m) applied to the hull in the last step.
    last_gust: (f32, f32),
    rng: StdRng,
    smooth_y: [f32; CHUNKS],
    steps: usize,
    done: bool,
    outcome: Option<LanderOutcome>,
    prev_shaping: Option<f32>,
    rest_steps: u32,
    leg_contact: [bool; 2],
    raw_angle: f32,
    turns: f32,
}

impl Default for LunarLander {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for LunarLander {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LunarLander")
            .field("steps", &self.steps)
            .field("done", &self.done)
            .field("outcome", &self.outcome)
            .field("wind", &self.wind)
            .finish_non_exhaustive()
    }
}

impl LunarLander {
    /// The calm lander environment; call [`Env::reset`] before stepping.
    pub fn new() -> Self {
        LunarLander {
            sim: None,
            wind: Wind::CALM,
            gusts: None,
            last_gust: (0.0, 0.0),
            rng: StdRng::seed_from_u64(0),
            smooth_y: [0.0; CHUNKS],
            steps: 0,
            done: true,
            outcome: None,
            prev_shaping: None,
            rest_steps: 0,
            leg_contact: [false; 2],
            raw_angle: 0.0,
            turns: 0.0,
        }
    }

    /// A lander that blows `wind` (checked by [`Wind::validate`]); [`Wind::CALM`] gives the
    /// same episodes as [`LunarLander::new`].
    pub fn with_wind(wind: Wind) -> Result<Self, EnvError> {
        let mut env = LunarLander::new();
        env.set_wind(wind)?;
        Ok(env)
    }

    /// The wind of the episodes this environment runs.
    pub fn wind(&self) -> Wind {
        self.wind
    }

    /// The wind force (N, along +x) and turbulence torque (N·m, counter-clockwise) applied to the
    /// hull during the last step: both 0 on the calm lander and on every step that started with a
    /// leg on the ground. For diagnostics and tests.
    pub fn last_gust(&self) -> (f32, f32) {
        self.last_gust
    }

    /// Terrain heights at `x = W/10 · i`, `i = 0..11` (world units); the helipad spans
    /// [`HELIPAD_X1`]..[`HELIPAD_X2`].
    pub fn terrain(&self) -> [f32; CHUNKS] {
        self.smooth_y
    }

    /// How the current episode ended, or `None` while it runs (or before the first reset).
    pub fn outcome(&self) -> Option<LanderOutcome> {
        self.outcome
    }

    /// Steps taken in the current episode (the internal no-op step of `reset` not counted).
    pub fn elapsed_steps(&self) -> usize {
        self.steps
    }

    /// Lander hull position (body origin, world units), or `None` before the first reset.
    pub fn hull_position(&self) -> Option<(f32, f32)> {
        self.sim.as_ref().map(|s| {
            let t = s.world.bodies[s.lander].translation();
            (t.x, t.y)
        })
    }

    /// End-of-step linear speed (world units / s) and absolute angular speed (rad / s) of the hull,
    /// `legs[0]` and `legs[1]`: the quantities the at-rest rule compares with [`REST_LINEAR_SPEED`]
    /// and [`REST_ANGULAR_SPEED`] (the hull's at its own centre of mass; a leg welded to the hull
    /// moves with the hull's velocity at the leg's centre, see the module docs). `None` before the
    /// first reset. For diagnostics (`examples/lander_rest_probe.rs`).
    pub fn body_speeds(&self) -> Option<[(f32, f32); 3]> {
        self.sim.as_ref().map(Sim::speeds)
    }

    /// Masses of the hull and of the two legs, and the hull's angular inertia about its centre of
    /// mass (from their colliders, so the same whether the legs are welded to the hull or not);
    /// `None` before the first reset. For diagnostics.
    pub fn body_masses(&self) -> Option<(f32, f32, f32, f32)> {
        self.sim.as_ref().map(|s| {
            let c = &s.world.colliders;
            let hull = c[s.hull].mass_properties();
            (
                hull.mass(),
                c[s.leg_colliders[0]].mass(),
                c[s.leg_colliders[1]].mass(),
                hull.principal_inertia(),
            )
        })
    }

    /// Applies the (finite, clipped) action (and, on the reset step, the initial force), advances
    /// the world one step and returns the resulting step (truncation is left to the caller).
    fn physics_step(&mut self, a0: f32, a1: f32, initial_force: Option<Vector>) -> Step {
        // Dispersion is drawn every step, before the engines (Gymnasium's order).
        let d0 = self.rng.random_range(-1.0f32..1.0) / SCALE;
        let d1 = self.rng.random_range(-1.0f32..1.0) / SCALE;
        let Some(sim) = self.sim.as_mut() else {
            // Unreachable through the public API (reset builds the world first).
            return Step {
                obs: vec![0.0; OBS_DIM],
                reward: 0.0,
                terminated: true,
                truncated: false,
                success: false,
            };
        };
        let body = &mut sim.world.bodies[sim.lander];
        let pos = body.translation();
        let (sin, cos) = body.rotation().angle().sin_cos();
        let tip = Vector::new(sin, cos);
        let side = Vector::new(-tip.y, tip.x);

        let mut m_power = 0.0;
        if a0 > 0.0 {
            m_power = (a0.clamp(0.0, 1.0) + 1.0) * 0.5;
            let off = MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * d0;
            let ox = tip.x * off + side.x * d1;
            let oy = -tip.y * off - side.y * d1;
            let impulse = Vector::new(-ox, -oy) * (MAIN_ENGINE_POWER * m_power);
            body.apply_impulse_at_point(impulse, pos + Vector::new(ox, oy), true);
        }
        let mut s_power = 0.0;
        if a1.abs() > 0.5 {
            let direction = a1.signum();
            s_power = a1.abs().clamp(0.5, 1.0);
            let off = 3.0 * d1 + direction * SIDE_ENGINE_AWAY / SCALE;
            let ox = tip.x * d0 + side.x * off;
            let oy = -tip.y * d0 - side.y * off;
            let point = Vector::new(
                pos.x + ox - tip.x * 17.0 / SCALE,
                pos.y + oy + tip.y * SIDE_ENGINE_HEIGHT / SCALE,
            );
            let impulse = Vector::new(-ox, -oy) * (SIDE_ENGINE_POWER * s_power);
            body.apply_impulse_at_point(impulse, point, true);
        }
        // User forces persist in Rapier (Box2D clears them after every step): set them afresh.
        body.reset_forces(false);
        body.reset_torques(false);
        if let Some(force) = initial_force {
            body.add_force(force, true);
        }
        // Gymnasium's wind: only while neither leg touched the ground after the previous step.
        self.last_gust = (0.0, 0.0);
        if let Some(gusts) = self.gusts.as_mut() {
            if !(self.leg_contact[0] || self.leg_contact[1]) {
                let (force, torque) = gusts.blow();
                body.add_force(Vector::new(force, 0.0), true);
                body.add_torque(torque, true);
                self.last_gust = (force, torque);
            }
        }
        sim.apply_leg_springs(self.leg_contact);
        sim.world.step();

        let hull_contact = sim.touches_ground(sim.hull);
        let leg_contact = [
            sim.touches_ground(sim.leg_colliders[0]),
            sim.touches_ground(sim.leg_colliders[1]),
        ];
        self.leg_contact = leg_contact;
        let at_rest_now = sim.below_rest_speeds();

        let body = &sim.world.bodies[sim.lander];
        let pos = body.translation();
        let raw = body.rotation().angle();
        let (vel, omega) = sim.hull_velocity();
        // After the step's contacts and speeds are read: weld or release the legs for the next step.
        sim.update_leg_regimes(leg_contact);

        // Unwrap the angle across ±π, like Box2D's cumulative body angle.
        let delta = raw - self.raw_angle;
        if delta > std::f32::consts::PI {
            self.turns -= 1.0;
        } else if delta < -std::f32::consts::PI {
            self.turns += 1.0;
        }
        self.raw_angle = raw;
        let angle = raw + self.turns * std::f32::consts::TAU;

        let obs = vec![
            (pos.x - W / 2.0) / (W / 2.0),
            (pos.y - (HELIPAD_Y + LEG_DOWN / SCALE)) / (H / 2.0),
            vel.x * (W / 2.0) / FPS,
            vel.y * (H / 2.0) / FPS,
            angle,
            20.0 * omega / FPS,
            if leg_contact[0] { 1.0 } else { 0.0 },
            if leg_contact[1] { 1.0 } else { 0.0 },
        ];

        let shaping = shaping(&obs);
        let mut reward = match self.prev_shaping {
            Some(prev) => shaping - prev,
            None => 0.0,
        };
        self.prev_shaping = Some(shaping);
        reward -= m_power * 0.30;
        reward -= s_power * 0.03;

        self.rest_steps = if at_rest_now { self.rest_steps + 1 } else { 0 };

        let mut terminated = false;
        let mut success = false;
        if hull_contact || obs[0].abs() >= 1.0 {
            terminated = true;
            reward = -100.0;
            self.outcome = Some(if hull_contact {
                LanderOutcome::Crashed
            } else {
                LanderOutcome::OutOfBounds
            });
        }
        if self.rest_steps >= REST_STEPS {
            terminated = true;
            reward = 100.0;
            success = true;
            self.outcome = Some(LanderOutcome::Landed);
        }
        Step {
            obs,
            reward,
            terminated,
            truncated: false,
            success,
        }
    }
}

/// `a` wrapped to [−π, π].
fn wrap_angle(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    a - t * (a / t).round()
}

/// Gymnasium's potential: `−100·|pos| − 100·|vel| − 100·|angle| + 10·(leg contacts)`, on the
/// observation. Values past the 8th are ignored; missing values count as 0.
pub fn shaping(obs: &[f32]) -> f32 {
    let s = |i: usize| obs.get(i).copied().unwrap_or(0.0);
    -100.0 * (s(0) * s(0) + s(1) * s(1)).sqrt()
        - 100.0 * (s(2) * s(2) + s(3) * s(3)).sqrt()
        - 100.0 * s(4).abs()
        + 10.0 * s(6)
        + 10.0 * s(7)
}

/// The fuel cost of an action (clipped to [−1, 1] first): `0.3·m_power + 0.03·s_power`, where
/// `m_power = (a0 + 1)/2` if `a0 > 0` and `s_power = max(|a1|, 0.5)` if `|a1| > 0.5`.
pub fn fuel_cost(action: &[f32]) -> f32 {
    let a0 = action.first().copied().unwrap_or(0.0).clamp(-1.0, 1.0);
    let a1 = action.get(1).copied().unwrap_or(0.0).clamp(-1.0, 1.0);
    let m = if a0 > 0.0 { (a0 + 1.0) * 0.5 } else { 0.0 };
    let s = if a1.abs() > 0.5 {
        a1.abs().clamp(0.5, 1.0)
    } else {
        0.0
    };
    0.3 * m + 0.03 * s
}

impl Env for LunarLander {
    fn spawn(&self) -> Option<Box<dyn Env>> {
        let mut env = LunarLander::new();
        env.wind = self.wind;
        Some(Box::new(env))
    }

    /// Sets the wind of the next episodes (checked by [`Wind::validate`]; the current episode keeps
    /// its own until the next [`Env::reset`]).
    fn set_wind(&mut self, wind: Wind) -> Result<(), EnvError> {
        wind.validate()?;
        self.wind = wind;
        Ok(())
    }

    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn max_episode_steps(&self) -> usize {
        MAX_EPISODE_STEPS
    }

    /// Draws the terrain (12 heights), the initial force (2 values), when the wind is on its two
    /// phases, and then, every step, the engine dispersion (2 values) from
    /// `StdRng::seed_from_u64(seed)`; returns the observation after one no-op step, as Gymnasium
    /// does.
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.rng = StdRng::seed_from_u64(seed);
        let mut height = [0.0f32; CHUNKS + 1];
        for h in height.iter_mut() {
            *h = self.rng.random_range(0.0..H / 2.0);
        }
        for h in &mut height[CHUNKS / 2 - 2..=CHUNKS / 2 + 2] {
            *h = HELIPAD_Y;
        }
        for i in 0..CHUNKS {
            let prev = if i == 0 {
                height[CHUNKS]
            } else {
                height[i - 1]
            };
            self.smooth_y[i] = 0.33 * (prev + height[i] + height[i + 1]);
        }
        let fx = self.rng.random_range(-INITIAL_RANDOM..INITIAL_RANDOM);
        let fy = self.rng.random_range(-INITIAL_RANDOM..INITIAL_RANDOM);
        self.gusts = (!self.wind.is_calm()).then(|| Gusts::draw(self.wind, &mut self.rng));

        let ground_damping = if self.wind.is_calm() {
            GroundDamping::All
        } else {
            GroundDamping::HorizontalWhenHeld
        };
        self.sim = Some(Sim::new(&self.smooth_y, ground_damping));
        self.steps = 0;
        self.done = false;
        self.outcome = None;
        self.prev_shaping = None;
        self.rest_steps = 0;
        self.leg_contact = [false; 2];
        self.raw_angle = 0.0;
        self.turns = 0.0;
        let step = self.physics_step(0.0, 0.0, Some(Vector::new(fx, fy)));
        step.obs
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        check_action(action, ACT_DIM)?;
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let a0 = action[0].clamp(-1.0, 1.0);
        let a1 = action[1].clamp(-1.0, 1.0);
        let mut step = self.physics_step(a0, a1, None);
        self.steps += 1;
        if self.steps >= MAX_EPISODE_STEPS {
            step.truncated = true;
            if self.outcome.is_none() {
                self.outcome = Some(LanderOutcome::TimeLimit);
            }
        }
        self.done = step.terminated || step.truncated;
        Ok(step)
    }

    /// Success means an episode return of at least [`SUCCESS_RETURN`] (Gymnasium's "solved").
    fn episode_success(&self, episode_return: f64, _last: &Step) -> bool {
        episode_return >= SUCCESS_RETURN
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Expert;

    /// Runs the clean expert on `seed`; calls `each` after every step.
    fn land(seed: u64, mut each: impl FnMut(&LunarLander, &Step)) -> LunarLander {
        let mut env = LunarLander::new();
        let mut obs = env.reset(seed);
        loop {
            let step = env.step(&LanderExpert.act(&obs)).expect("valid action");
            each(&env, &step);
            if step.terminated || step.truncated {
                return env;
            }
            obs = step.obs;
        }
    }

    /// The wind pushes the lander as the same force does in Box2D: engines off, the windy
    /// episode's horizontal speed leaves the calm one's (same seed, so same terrain and initial
    /// force) by the sum of the wind's impulses over the lander's mass (hull and legs).
    #[test]
    fn the_wind_accelerates_the_lander_by_its_force_over_the_mass() {
        let mut calm = LunarLander::new();
        let mut windy = LunarLander::with_wind(Wind::new(20.0, 0.0).unwrap()).unwrap();
        let (c0, w0) = (calm.reset(3), windy.reset(3));
        let (mh, m0, m1, _) = windy.body_masses().unwrap();
        let speed = |obs: &[f32]| obs[2] / ((W / 2.0) / FPS);
        let mut impulse = windy.last_gust().0 / FPS;
        assert!(impulse != 0.0);
        // The reset step already blew once.
        let first = speed(&w0) - speed(&c0);
        assert!(
            (first - impulse / (mh + m0 + m1)).abs() <= 1e-2 * first.abs().max(1e-2),
            "reset step: {first} vs {}",
            impulse / (mh + m0 + m1)
        );
        for k in 1..=20 {
            let c = calm.step(&[-1.0, 0.0]).unwrap().obs;
            let w = windy.step(&[-1.0, 0.0]).unwrap().obs;
            assert_eq!(w[6] + w[7], 0.0, "in the air");
            impulse += windy.last_gust().0 / FPS;
            let expected = impulse / (mh + m0 + m1);
            let got = speed(&w) - speed(&c);
            assert!(
                (got - expected).abs() <= 1e-2 * expected.abs().max(1e-2),
                "step {k}: speed difference {got}, expected {expected}"
            );
        }
    }

    #[test]
    fn a_landed_lander_stands_on_welded_legs_that_carry_its_weight() {
        let mut switches = 0;
        let mut last = [false; 2];
        let env = land(0, |env, _| {
            let welded = env.sim.as_ref().expect("reset").welded;
            switches += welded.iter().zip(last).filter(|(a, b)| **a != *b).count();
            last = welded;
        });
        assert_eq!(env.outcome(), Some(LanderOutcome::Landed));
        let sim = env.sim.as_ref().expect("reset");
        assert_eq!(sim.welded, [true, true]);
        // Disabling the welded legs' bodies disables their joints.
        assert!(sim
            .world
            .impulse_joints
            .iter()
            .all(|(_, j)| !j.data.is_enabled()));
        assert!(sim.legs.iter().all(|&h| !sim.world.bodies[h].is_enabled()));
        // Each leg carries part of the lander's weight: a fold torque of the same sign as the
        // spring's load at rest, and under the 40 N·m that would release it.
        for k in 0..2 {
            let torque = sim.ground_fold_torque(k);
            assert!(
                torque > 5.0 && torque < LEG_SPRING_TORQUE,
                "leg {k}: fold torque {torque}"
            );
        }
        // Welding and releasing must not chatter on a clean landing.
        assert!(switches <= 6, "{switches} regime switches");
    }
}
