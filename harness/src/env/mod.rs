//! Environments with Gymnasium's semantics, and the scripted experts that stand in for humans.
//!
//! Every environment implements [`Env`]; every expert implements [`Expert`]. Both are object-safe so
//! the learning loop can hold a `Box<dyn Env>` chosen at run time by [`EnvKind`]: build them with
//! [`make_env`] and [`make_expert`], and run a policy for a number of episodes with [`evaluate()`].
//!
//! ```
//! use harness::env::evaluate::{evaluate, ExpertPolicy};
//! use harness::env::{make_env, make_expert, EnvKind};
//!
//! let mut env = make_env(EnvKind::Lander)?;
//! let expert = make_expert(EnvKind::Lander)?;
//! // Episodes use seeds 0, 1 and 2.
//! let report = evaluate(env.as_mut(), &mut ExpertPolicy(expert.as_ref()), 3, 0)?;
//! assert_eq!(report.episodes, 3);
//! assert!(report.mean_return > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Environments: [`lander`] (Gymnasium's continuous lunar lander on Rapier) and [`panda`]
//! (panda-gym's Panda pick-and-place on Rapier).

pub mod evaluate;
pub mod lander;
pub mod panda;
pub mod parity;

pub use evaluate::{evaluate, EnvReport, EvaluateError, Policy, PolicyKind};
pub use lander::{LanderExpert, LunarLander, Wind};
pub use panda::{PandaExpert, PandaPickAndPlace};

/// One environment transition, as returned by [`Env::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step (length [`Env::obs_dim`]).
    pub obs: Vec<f32>,
    /// The reward for this step.
    pub reward: f32,
    /// The episode ended by the task's own rules (crash, landing, success...).
    pub terminated: bool,
    /// The episode ended by the time limit.
    pub truncated: bool,
    /// Whether the task counts as solved at this step (for episode-level success, see each env).
    pub success: bool,
}

/// Errors an environment returns for bad input. Never a panic.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// The action has the wrong number of values.
    #[error("action has {got} values, expected {expected}")]
    ActionDim {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The action contains NaN or an infinity.
    #[error("action value {index} is not finite ({value})")]
    NonFiniteAction {
        /// Index of the offending value.
        index: usize,
        /// The value.
        value: f32,
    },
    /// `step` was called after the episode terminated or was truncated, or before `reset`.
    #[error("the episode has ended (or was never started): call reset first")]
    EpisodeOver,
    /// A parameter of the environment is outside its range (e.g. the lander's `wind_power`).
    #[error("{name} = {value}: must be {expected}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f32,
        /// What the value must be.
        expected: &'static str,
    },
    /// The environment is not built into this version of the harness.
    #[error("environment {kind} is not available in this build")]
    Unavailable {
        /// The requested environment.
        kind: EnvKind,
    },
}

/// Validates an action's length and finiteness; shared by every environment.
pub fn check_action(action: &[f32], expected: usize) -> Result<(), EnvError> {
    if action.len() != expected {
        return Err(EnvError::ActionDim {
            expected,
            got: action.len(),
        });
    }
    if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::NonFiniteAction { index, value });
    }
    Ok(())
}

/// A single (non-vectorised) environment with Gymnasium's reset/step semantics.
///
/// Same seed and same action sequence give bit-identical observations, whatever episodes ran
/// before on the same instance (an episode depends only on its seed and its actions).
pub trait Env: Send {
    /// Length of the observation vector returned by `reset` and `step`.
    fn obs_dim(&self) -> usize;
    /// Length of the prefix of the observation that policies take as input. Defaults to
    /// `obs_dim()`. (Panda: observation + desired goal, without the achieved goal.)
    fn policy_obs_dim(&self) -> usize {
        self.obs_dim()
    }
    /// Length of the action vector.
    fn act_dim(&self) -> usize;
    /// Lower and upper bounds of each action value (actions are clipped to these).
    fn action_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        (vec![-1.0; self.act_dim()], vec![1.0; self.act_dim()])
    }
    /// Steps after which an episode is truncated.
    fn max_episode_steps(&self) -> usize;
    /// Starts a new episode from `seed` and returns the first observation.
    fn reset(&mut self, seed: u64) -> Vec<f32>;
    /// Applies `action` for one step.
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError>;
    /// Whether an episode that starts with observation `obs` is already solved (such layouts say
    /// nothing about a policy and are skipped by the final evaluation). Default: never.
    fn solved_at_reset(&self, obs: &[f32]) -> bool {
        let _ = obs;
        false
    }
    /// Number of task-relative context features ([`Env::context`]).
    fn context_dim(&self) -> usize {
        self.policy_obs_dim()
    }
    /// Task-relative context features of a full observation: what the consensus filter compares
    /// when it asks "was the expert in the same situation?" (Euclidean distance after
    /// standardisation). Default, the generic fallback: the policy observation. Environments
    /// override it with features the expert's action depends on (Panda: cube − gripper,
    /// goal − cube, finger width, heights). An observation of the wrong length gives an empty vector.
    fn context(&self, obs: &[f32]) -> Vec<f32> {
        obs.get(..self.policy_obs_dim()).unwrap_or(&[]).to_vec()
    }
    /// Whether a finished episode with this return and final step counts as a success.
    /// Default: the last step's `success` flag.
    fn episode_success(&self, episode_return: f64, last: &Step) -> bool {
        let _ = episode_return;
        last.success
    }
    /// A new instance with the same configuration, or `None` when the environment cannot make
    /// one (the default). The harness runs evaluation episodes side by side on such instances,
    /// so that one batched forward pass of the policy serves every running episode; since an
    /// episode depends only on its seed and its actions, the episodes are the same as when run
    /// one after another.
    fn spawn(&self) -> Option<Box<dyn Env>> {
        None
    }
    /// Sets the wind of the episodes that start from the next [`Env::reset`] (the run's
    /// `lander.*` settings, whose lander default is [`crate::run::LANDER_WIND`]; a newly built
    /// environment is calm, [`Wind::CALM`]). The lander blows
    /// Gymnasium's wind ([`lander::Wind`]); the default, for environments without wind, accepts
    /// only the calm and refuses any other wind with [`EnvError::InvalidParameter`].
    fn set_wind(&mut self, wind: Wind) -> Result<(), EnvError> {
        for (name, value) in [
            ("wind_power", wind.wind_power),
            ("turbulence_power", wind.turbulence_power),
        ] {
            if value != 0.0 {
                return Err(EnvError::InvalidParameter {
                    name,
                    value,
                    expected: "0 (this environment has no wind)",
                });
            }
        }
        Ok(())
    }
}

/// A scripted expert: a stateless, pure function of the observation.
pub trait Expert: Send + Sync {
    /// The expert's action for the full observation `obs` (length [`Env::obs_dim`]).
    fn act(&self, obs: &[f32]) -> Vec<f32>;
    /// The phase of the task the expert is in at `obs`, an index into [`Expert::phase_names`].
    /// Used as the label for supervised contrastive pre-training of the segment encoder.
    fn phase(&self, obs: &[f32]) -> usize {
        let _ = obs;
        0
    }
    /// Names of the phases, indexed by [`Expert::phase`].
    fn phase_names(&self) -> &'static [&'static str] {
        &["all"]
    }
}

crate::named_enum! {
    /// The environments the harness ships.
    pub enum EnvKind("environment") {
        /// Gymnasium's LunarLanderContinuous-v3, rebuilt on Rapier.
        Lander = "lander",
        /// panda-gym's PandaPickAndPlace-v3, rebuilt on Rapier.
        Panda = "panda",
    }
}

/// A fresh environment of `kind` (call [`Env::reset`] before stepping).
///
/// Errors with [`EnvError::Unavailable`] for an environment not built into this harness.
pub fn make_env(kind: EnvKind) -> Result<Box<dyn Env>, EnvError> {
    match kind {
        EnvKind::Lander => Ok(Box::new(LunarLander::new())),
        EnvKind::Panda => Ok(Box::new(PandaPickAndPlace::new())),
    }
}

/// The scripted expert of environment `kind`.
///
/// Errors with [`EnvError::Unavailable`] for an environment not built into this harness.
pub fn make_expert(kind: EnvKind) -> Result<Box<dyn Expert>, EnvError> {
    match kind {
        EnvKind::Lander => Ok(Box::new(LanderExpert)),
        EnvKind::Panda => Ok(Box::new(PandaExpert::default())),
    }
}
