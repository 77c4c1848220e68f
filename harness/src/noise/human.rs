//! Human-like feedback error models: the mistakes a person teleoperating the robot makes, as noise
//! processes beside the Gaussian [`NoiseSpec`](super::NoiseSpec) (docs/method.md, "Human-like
//! feedback errors").
//!
//! Each model turns the scripted expert's clean action at the visited state (the ground truth) into
//! the command the person gives. Some are stateful within a takeover (lag, drift, hesitation,
//! gripper timing, a slip in progress): a [`Takeover`] holds that state and is restarted at every
//! takeover (every bootstrap demonstration is one takeover). Every random draw comes from the
//! generator passed in, so a run seed fixes every label.
//!
//! | model | what the person does | parameters (default) |
//! |---|---|---|
//! | `slip` | at each step not already in a slip, with probability `rate` starts a slip of 1..=`steps` steps (uniform) during which the command is one point drawn uniformly in the action box | `rate` 0.07, `steps` 2 |
//! | `gripper-timing` | the gripper dimension switches `d` steps late (the clean gripper command of `d` steps earlier in the takeover) or early (the expert's gripper command at the state extrapolated `d` steps ahead, o + d·(o − o_prev)), `d` uniform in 1..=`shift` and early or late with probability ½, both drawn per takeover; the other dimensions are clean. Needs a gripper (Panda); refused on the lander | `shift` 2 |
//! | `lag` | the command is the clean command of `steps` steps earlier in the takeover (the first one until then) | `steps` 2 |
//! | `drift` | a bias b added to every dimension, an Ornstein–Uhlenbeck process with stationary standard deviation `sigma`·s_d on dimension d (s the run's `noise_scale`, as for Gaussian noise) and mean reversion `theta` per step: b = σ·s_d·u with u₀ ~ N(0, 1) at each takeover, u ← (1 − θ)·u + √(1 − (1 − θ)²)·z | `sigma` 0.3, `theta` 0.1 |
//! | `overshoot` | the correction is too strong: with r the robot's proposed action (zero on demos), the command is r + (1 + g)·(clean − r) | `gain` 1.5 |
//! | `hesitation` | the first `steps` commands of a takeover are `scale`·clean (near zero) | `steps` 2, `scale` 0.1 |
//! | `mix` | each takeover one of the models above with its defaults, uniformly (`gripper-timing` only where there is a gripper) | none |
//!
//! Every command is then clipped to the action bounds. A label is reported corrupted when it differs
//! from the clipped clean action.
//!
//! The run's per-dimension `noise_scale` ([`LabelInput::scale`]) multiplies every σ a model draws
//! with, as it does Gaussian noise's: only `drift` has one. The other models have no σ and ignore
//! it: `slip`'s command is a point of the action box (a gross error, not a deviation of some
//! size), `lag`, `gripper-timing` and `hesitation` give the expert's own commands at other steps
//! or shrunk, and `overshoot` scales the expert's own correction by 1 + g; their error sizes are
//! set by the expert's commands and the bounds, which the scale does not change.
//!
//! The defaults are "medium": each model's main parameter was set so that the RMS of the online
//! label error ‖label − clean‖ (what a learner trained by mean squared error sees of label noise)
//! is near that of Gaussian medium noise (σ 0.3 on every label) on calibration seeds
//! (`scripts/human-noise.py calibrate`; docs/notebook/2026-12-25-human-noise.md). Drift's σ is the
//! Gaussian's by construction; `mix` and gripper timing are not matched (gripper timing's error
//! lives on the few steps around a switch).
//! That match was measured with σ in panda-gym's action unit; at Panda's default `noise_scale`
//! 1/3 the Gaussian's and drift's RMS shrink by 3 and the models without a σ are 2.5–4.7× theirs
//! there (same notebook).

use super::{LabelInput, NoiseError, NoisyLabel};
use rand::Rng;
use serde::{Deserialize, Serialize};

crate::named_enum! {
    /// The names of the human-like error models (configs, `--feedback-noise`, `--demo-noise`).
    pub enum HumanModel("noise model") {
        /// Occasional large wrong command for 1–2 steps.
        Slip = "slip",
        /// The gripper switches a few steps early or late.
        GripperTiming = "gripper-timing",
        /// The command lags the state by a few steps.
        Lag = "lag",
        /// A slowly drifting bias.
        Drift = "drift",
        /// Corrections that are too strong.
        Overshoot = "overshoot",
        /// Near-zero commands at the start of a takeover.
        Hesitation = "hesitation",
        /// One of the others per takeover.
        Mix = "mix",
    }
}

/// Longest slip, lag, shift or hesitation accepted (steps), far beyond any episode of the harness.
pub const MAX_STEPS: usize = 1000;

/// `slip`: see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Slip {
    /// Probability, at each step not already in a slip, that a slip starts, in [0, 1].
    pub rate: f32,
    /// Longest slip (steps, ≥ 1); each slip lasts 1..=`steps` steps, uniformly.
    pub steps: usize,
}

impl Default for Slip {
    fn default() -> Self {
        Slip {
            rate: 0.07,
            steps: 2,
        }
    }
}

/// `gripper-timing`: see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperTiming {
    /// Largest shift of the gripper switch (steps, ≥ 1).
    pub shift: usize,
}

impl Default for GripperTiming {
    fn default() -> Self {
        GripperTiming { shift: 2 }
    }
}

/// `lag`: see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lag {
    /// Reaction delay k (steps, ≥ 1).
    pub steps: usize,
}

impl Default for Lag {
    fn default() -> Self {
        Lag { steps: 2 }
    }
}

/// `drift`: see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Drift {
    /// Stationary standard deviation of the bias on each dimension (≥ 0, action units).
    pub sigma: f32,
    /// Mean reversion per step, in (0, 1]: the bias's lag-1 autocorrelation is 1 − θ.
    pub theta: f32,
}

impl Default for Drift {
    fn default() -> Self {
        Drift {
            sigma: 0.3,
            theta: 0.1,
        }
    }
}

/// `overshoot`: see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Overshoot {
    /// Excess gain g of the correction, in [−1, 10] (negative: undershoot).
    pub gain: f32,
}

impl Default for Overshoot {
    fn default() -> Self {
        Overshoot { gain: 1.5 }
    }
}

/// `hesitation`: see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Hesitation {
    /// Hesitant steps at the start of each takeover (≥ 1).
    pub steps: usize,
    /// Share of the clean command given while hesitating, in [0, 1].
    pub scale: f32,
}

impl Default for Hesitation {
    fn default() -> Self {
        Hesitation {
            steps: 2,
            scale: 0.1,
        }
    }
}

/// A human-like error model with its parameters. Serialised as a table tagged by `model`, e.g.
/// `{ model = "lag", steps = 3 }` (omitted parameters take their defaults; unknown ones are an
/// error).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case")]
#[non_exhaustive]
pub enum HumanNoise {
    /// [`Slip`].
    Slip(Slip),
    /// [`GripperTiming`].
    GripperTiming(GripperTiming),
    /// [`Lag`].
    Lag(Lag),
    /// [`Drift`].
    Drift(Drift),
    /// [`Overshoot`].
    Overshoot(Overshoot),
    /// [`Hesitation`].
    Hesitation(Hesitation),
    /// One of the others (defaults) per takeover.
    Mix,
}

/// The models `mix` draws from, in this order (gripper timing last, dropped without a gripper).
const MIX: [HumanModel; 6] = [
    HumanModel::Slip,
    HumanModel::Lag,
    HumanModel::Drift,
    HumanModel::Overshoot,
    HumanModel::Hesitation,
    HumanModel::GripperTiming,
];

impl HumanNoise {
    /// The model with its default parameters.
    pub fn default_of(model: HumanModel) -> Self {
        match model {
            HumanModel::Slip => HumanNoise::Slip(Slip::default()),
            HumanModel::GripperTiming => HumanNoise::GripperTiming(GripperTiming::default()),
            HumanModel::Lag => HumanNoise::Lag(Lag::default()),
            HumanModel::Drift => HumanNoise::Drift(Drift::default()),
            HumanModel::Overshoot => HumanNoise::Overshoot(Overshoot::default()),
            HumanModel::Hesitation => HumanNoise::Hesitation(Hesitation::default()),
            HumanModel::Mix => HumanNoise::Mix,
        }
    }

    /// The model's name.
    pub fn model(&self) -> HumanModel {
        match self {
            HumanNoise::Slip(_) => HumanModel::Slip,
            HumanNoise::GripperTiming(_) => HumanModel::GripperTiming,
            HumanNoise::Lag(_) => HumanModel::Lag,
            HumanNoise::Drift(_) => HumanModel::Drift,
            HumanNoise::Overshoot(_) => HumanModel::Overshoot,
            HumanNoise::Hesitation(_) => HumanModel::Hesitation,
            HumanNoise::Mix => HumanModel::Mix,
        }
    }

    /// The parameters as (name, value) pairs, in declaration order, each value written as the
    /// shortest text that parses back to it.
    pub fn params(&self) -> Vec<(&'static str, String)> {
        let s = |v: &dyn ToString| v.to_string();
        match *self {
            HumanNoise::Slip(p) => vec![("rate", s(&p.rate)), ("steps", s(&p.steps))],
            HumanNoise::GripperTiming(p) => vec![("shift", s(&p.shift))],
            HumanNoise::Lag(p) => vec![("steps", s(&p.steps))],
            HumanNoise::Drift(p) => vec![("sigma", s(&p.sigma)), ("theta", s(&p.theta))],
            HumanNoise::Overshoot(p) => vec![("gain", s(&p.gain))],
            HumanNoise::Hesitation(p) => vec![("steps", s(&p.steps)), ("scale", s(&p.scale))],
            HumanNoise::Mix => Vec::new(),
        }
    }

    /// Sets parameter `key` to `value` (the command line's `model:key=value`). Ranges are checked
    /// by [`HumanNoise::validate`]; an integer parameter must be given a whole number.
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), NoiseError> {
        let model = self.model().name();
        let whole = |name: &'static str| -> Result<usize, NoiseError> {
            if value.fract() == 0.0 && (0.0..=MAX_STEPS as f64).contains(&value) {
                Ok(value as usize)
            } else {
                Err(NoiseError::Parameter {
                    model,
                    name,
                    value,
                    expected: "a whole number of steps in 1..=1000",
                })
            }
        };
        match (self, key) {
            (HumanNoise::Slip(p), "rate") => p.rate = value as f32,
            (HumanNoise::Slip(p), "steps") => p.steps = whole("steps")?,
            (HumanNoise::GripperTiming(p), "shift") => p.shift = whole("shift")?,
            (HumanNoise::Lag(p), "steps") => p.steps = whole("steps")?,
            (HumanNoise::Drift(p), "sigma") => p.sigma = value as f32,
            (HumanNoise::Drift(p), "theta") => p.theta = value as f32,
            (HumanNoise::Overshoot(p), "gain") => p.gain = value as f32,
            (HumanNoise::Hesitation(p), "steps") => p.steps = whole("steps")?,
            (HumanNoise::Hesitation(p), "scale") => p.scale = value as f32,
            _ => {
                return Err(NoiseError::UnknownParameter {
                    model,
                    key: key.to_string(),
                })
            }
        }
        Ok(())
    }

    /// Checks every parameter's range (see each parameter's docs).
    pub fn validate(&self) -> Result<(), NoiseError> {
        let model = self.model().name();
        let check = |name: &'static str, value: f64, ok: bool, expected: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(NoiseError::Parameter {
                    model,
                    name,
                    value,
                    expected,
                })
            }
        };
        let steps = |name, n: usize| {
            check(
                name,
                n as f64,
                (1..=MAX_STEPS).contains(&n),
                "a whole number of steps in 1..=1000",
            )
        };
        match *self {
            HumanNoise::Slip(p) => {
                check(
                    "rate",
                    p.rate.into(),
                    (0.0..=1.0).contains(&p.rate),
                    "a probability in [0, 1]",
                )?;
                steps("steps", p.steps)
            }
            HumanNoise::GripperTiming(p) => steps("shift", p.shift),
            HumanNoise::Lag(p) => steps("steps", p.steps),
            HumanNoise::Drift(p) => {
                check("sigma", p.sigma.into(), p.sigma >= 0.0, "finite and >= 0")?;
                check(
                    "theta",
                    p.theta.into(),
                    p.theta > 0.0 && p.theta <= 1.0,
                    "in (0, 1]",
                )
            }
            HumanNoise::Overshoot(p) => check(
                "gain",
                p.gain.into(),
                (-1.0..=10.0).contains(&p.gain),
                "in [-1, 10]",
            ),
            HumanNoise::Hesitation(p) => {
                steps("steps", p.steps)?;
                check(
                    "scale",
                    p.scale.into(),
                    (0.0..=1.0).contains(&p.scale),
                    "in [0, 1]",
                )
            }
            HumanNoise::Mix => Ok(()),
        }
    }

    /// Checks that the model can run with this action layout: `gripper-timing` needs a gripper
    /// dimension (`gripper`, an index below the action length once known).
    pub fn check_gripper(&self, gripper: Option<usize>) -> Result<(), NoiseError> {
        match (self, gripper) {
            (HumanNoise::GripperTiming(_), None) => Err(NoiseError::NoGripper),
            _ => Ok(()),
        }
    }

    /// A fresh takeover of this model. `gripper` is the gripper's action dimension (`None`: the
    /// environment has none; `mix` then never picks gripper timing). Draws from `rng` the
    /// per-takeover choices (gripper timing's shift, `mix`'s model).
    pub fn start<R: Rng + ?Sized>(
        &self,
        gripper: Option<usize>,
        rng: &mut R,
    ) -> Result<Takeover, NoiseError> {
        let state = match *self {
            HumanNoise::Slip(p) => State::Slip {
                p,
                left: 0,
                command: Vec::new(),
            },
            HumanNoise::GripperTiming(p) => {
                let dim = gripper.ok_or(NoiseError::NoGripper)?;
                let shift = rng.random_range(1..=p.shift.max(1));
                let early = rng.random::<bool>();
                State::Gripper {
                    dim,
                    shift,
                    early,
                    history: Vec::new(),
                }
            }
            HumanNoise::Lag(p) => State::Lag {
                steps: p.steps,
                history: std::collections::VecDeque::new(),
            },
            HumanNoise::Drift(p) => State::Drift {
                p,
                bias: Vec::new(),
            },
            HumanNoise::Overshoot(p) => State::Overshoot(p),
            HumanNoise::Hesitation(p) => State::Hesitation { p, step: 0 },
            HumanNoise::Mix => {
                let n = if gripper.is_some() {
                    MIX.len()
                } else {
                    MIX.len() - 1
                };
                let model = MIX[rng.random_range(0..n)];
                return HumanNoise::default_of(model).start(gripper, rng);
            }
        };
        Ok(Takeover { state })
    }
}

/// The state of one takeover of a [`HumanNoise`] model (made by [`HumanNoise::start`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Takeover {
    state: State,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Slip {
        p: Slip,
        /// Steps of the current slip still to come.
        left: usize,
        command: Vec<f32>,
    },
    Gripper {
        dim: usize,
        shift: usize,
        early: bool,
        /// Clean gripper commands of the takeover so far.
        history: Vec<f32>,
    },
    Lag {
        steps: usize,
        /// The last `steps + 1` clean commands, oldest first.
        history: std::collections::VecDeque<Vec<f32>>,
    },
    Drift {
        p: Drift,
        /// Empty before the first step.
        bias: Vec<f32>,
    },
    Overshoot(Overshoot),
    Hesitation {
        p: Hesitation,
        step: usize,
    },
}

impl Takeover {
    /// How many steps ahead the caller should extrapolate the state for
    /// [`LabelInput::ahead`] (gripper timing, early), `None` when the model does not need it.
    pub fn lookahead(&self) -> Option<usize> {
        match self.state {
            State::Gripper {
                shift, early: true, ..
            } => Some(shift),
            _ => None,
        }
    }

    /// The person's command for the next step of the takeover (not yet clipped).
    pub(super) fn command<R: Rng + ?Sized>(
        &mut self,
        input: &LabelInput<'_>,
        low: &[f32],
        high: &[f32],
        rng: &mut R,
    ) -> Result<Vec<f32>, NoiseError> {
        let clean = input.clean;
        Ok(match &mut self.state {
            State::Slip { p, left, command } => {
                if *left == 0 && rng.random::<f32>() < p.rate {
                    *left = rng.random_range(1..=p.steps.max(1));
                    *command = low
                        .iter()
                        .zip(high)
                        .map(|(&lo, &hi)| lo + (hi - lo) * rng.random::<f32>())
                        .collect();
                }
                if *left > 0 {
                    *left -= 1;
                    command.clone()
                } else {
                    clean.to_vec()
                }
            }
            State::Gripper {
                dim,
                shift,
                early,
                history,
            } => {
                let g = *dim;
                let now = *clean.get(g).ok_or(NoiseError::NoGripper)?;
                history.push(now);
                let mut a = clean.to_vec();
                a[g] = if *early {
                    input
                        .ahead
                        .and_then(|ahead| ahead.get(g))
                        .copied()
                        .unwrap_or(now)
                } else {
                    history[history.len().saturating_sub(1 + *shift)]
                };
                a
            }
            State::Lag { steps, history } => {
                history.push_back(clean.to_vec());
                if history.len() > *steps + 1 {
                    history.pop_front();
                }
                history.front().cloned().unwrap_or_else(|| clean.to_vec())
            }
            State::Drift { p, bias } => {
                // The bias is kept in units of σ·scale[d] = 1, so a dimension's scale multiplies
                // its σ exactly as it does Gaussian noise's.
                if bias.is_empty() {
                    *bias = (0..clean.len())
                        .map(|_| rng.sample::<f32, _>(rand_distr::StandardNormal))
                        .collect();
                } else {
                    let keep = 1.0 - p.theta;
                    let innovation = (1.0 - keep * keep).max(0.0).sqrt();
                    for b in bias.iter_mut() {
                        let z: f32 = rng.sample(rand_distr::StandardNormal);
                        *b = keep * *b + innovation * z;
                    }
                }
                let scale = |d: usize| input.scale.get(d).copied().unwrap_or(1.0);
                clean
                    .iter()
                    .zip(bias.iter())
                    .enumerate()
                    .map(|(d, (c, b))| c + p.sigma * scale(d) * b)
                    .collect()
            }
            State::Overshoot(p) => {
                let robot = input.robot;
                clean
                    .iter()
                    .enumerate()
                    .map(|(j, &c)| {
                        let r = robot.and_then(|r| r.get(j)).copied().unwrap_or(0.0);
                        r + (1.0 + p.gain) * (c - r)
                    })
                    .collect()
            }
            State::Hesitation { p, step } => {
                let hesitant = *step < p.steps;
                *step += 1;
                if hesitant {
                    clean.iter().map(|c| p.scale * c).collect()
                } else {
                    clean.to_vec()
                }
            }
        })
    }
}

/// The label of one step of `takeover`: its command clipped to the bounds, corrupted when it
/// differs from the clipped clean action.
pub(super) fn label<R: Rng + ?Sized>(
    takeover: &mut Takeover,
    input: &LabelInput<'_>,
    low: &[f32],
    high: &[f32],
    rng: &mut R,
) -> Result<NoisyLabel, NoiseError> {
    let mut action = takeover.command(input, low, high, rng)?;
    let clip = |v: &mut [f32]| {
        for ((a, &lo), &hi) in v.iter_mut().zip(low).zip(high) {
            *a = a.clamp(lo, hi);
        }
    };
    clip(&mut action);
    let mut clean = input.clean.to_vec();
    clip(&mut clean);
    let corrupted = action != clean;
    Ok(NoisyLabel { action, corrupted })
}
