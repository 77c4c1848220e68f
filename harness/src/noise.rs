//! Label noise injected into expert actions. Two families behind one type, [`Noise`]:
//!
//! - Gaussian ([`NoiseSpec`]): with probability `p` each label gets N(0, σ²) added to every action
//!   dimension, then is clipped to the action bounds.
//! - Human-like error models ([`HumanNoise`], module [`human`]): slips, gripper mistiming, reaction
//!   lag, a drifting bias, overshoot, hesitation and their mixture.
//!
//! A run draws every label through one [`NoiseProcess`], started afresh at every takeover
//! ([`Noise::start`]); the Gaussian process is stateless and draws exactly what
//! [`NoiseSpec::corrupt`] draws.

pub mod human;

pub use human::{HumanModel, HumanNoise, Takeover};

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

crate::named_enum! {
    /// The paper's named noise levels (magnitude σ with p = 1; `none` is no noise at all).
    pub enum NoiseLevel("noise level") {
        /// No noise (σ = 0, p = 0).
        None = "none",
        /// σ = 0.1.
        Low = "low",
        /// σ = 0.3.
        Medium = "medium",
        /// σ = 0.5.
        High = "high",
    }
}

impl NoiseLevel {
    /// The level's magnitude σ.
    pub fn sigma(self) -> f32 {
        match self {
            NoiseLevel::None => 0.0,
            NoiseLevel::Low => 0.1,
            NoiseLevel::Medium => 0.3,
            NoiseLevel::High => 0.5,
        }
    }

    /// The level's noise process: σ of the level with p = 1, and [`NoiseSpec::CLEAN`] (σ = 0,
    /// p = 0) for `none`, on the command line and in configs alike.
    pub fn spec(self) -> NoiseSpec {
        match self {
            NoiseLevel::None => NoiseSpec::CLEAN,
            level => NoiseSpec {
                sigma: level.sigma(),
                p: 1.0,
            },
        }
    }
}

/// A noise process: probability `p` of corrupting a label, magnitude `sigma`.
///
/// Written as a level name (`none`, `low`, `medium`, `high`, see [`NoiseLevel::spec`]), a magnitude
/// σ (p = 1) or, in configs, a table `{ sigma = 0.3, p = 0.25 }`: [`FromStr`] parses the first two
/// (the command line), serde all three (configs). Serialised as `{ sigma, p }`. Parsing does not
/// check ranges; [`NoiseSpec::validate`] does, once, when a run is resolved or a plan is checked.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoiseSpec {
    /// Standard deviation of the Gaussian added to each action dimension (≥ 0).
    pub sigma: f32,
    /// Probability that a given label is corrupted, in [0, 1].
    pub p: f32,
}

impl NoiseSpec {
    /// No noise.
    pub const CLEAN: NoiseSpec = NoiseSpec { sigma: 0.0, p: 0.0 };

    /// The named level (see [`NoiseLevel::spec`]).
    pub fn level(level: NoiseLevel) -> Self {
        level.spec()
    }
}

impl FromStr for NoiseSpec {
    type Err = NoiseError;
    /// A level name (`none|low|medium|high`) or a magnitude σ given directly (p = 1); the result is
    /// validated.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let spec = match s.parse::<NoiseLevel>() {
            Ok(level) => level.spec(),
            Err(_) => {
                let sigma: f32 = s
                    .trim()
                    .parse()
                    .map_err(|_| NoiseError::Parse(s.to_string()))?;
                NoiseSpec { sigma, p: 1.0 }
            }
        };
        spec.validate()?;
        Ok(spec)
    }
}

impl<'de> Deserialize<'de> for NoiseSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Table {
            sigma: f32,
            p: f32,
        }
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Repr {
            Name(String),
            Sigma(f32),
            Table(Table),
        }
        match Repr::deserialize(d).map_err(|_| {
            serde::de::Error::custom(
                "noise must be a level (none, low, medium, high), a magnitude sigma or { sigma, p }",
            )
        })? {
            Repr::Name(name) => name
                .parse::<NoiseLevel>()
                .map(NoiseLevel::spec)
                .map_err(serde::de::Error::custom),
            Repr::Sigma(sigma) => Ok(NoiseSpec { sigma, p: 1.0 }),
            Repr::Table(Table { sigma, p }) => Ok(NoiseSpec { sigma, p }),
        }
    }
}

/// A noise specification that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NoiseError {
    /// σ is negative or not finite.
    #[error("noise magnitude sigma must be finite and >= 0, got {0}")]
    Sigma(f32),
    /// p is outside [0, 1] or not finite.
    #[error("noise probability p must be in [0, 1], got {0}")]
    Probability(f32),
    /// A noise argument is neither a level name nor a number.
    #[error("noise {0:?} is neither a level (none, low, medium, high) nor a magnitude sigma")]
    Parse(String),
    /// The action and the bounds have different lengths.
    #[error("action has {action} values but the bounds have {bounds}")]
    Bounds {
        /// Action length.
        action: usize,
        /// Bounds length.
        bounds: usize,
    },
    /// A human-like model's parameter is out of range.
    #[error("noise model {model}: {name} = {value} is not {expected}")]
    Parameter {
        /// The model's name.
        model: &'static str,
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// A human-like model was given a parameter it does not have.
    #[error("noise model {model} has no parameter {key:?}")]
    UnknownParameter {
        /// The model's name.
        model: &'static str,
        /// The key given.
        key: String,
    },
    /// `gripper-timing` on an environment without a gripper (the lander).
    #[error("noise model gripper-timing needs a gripper; this environment's actions have none (use it on panda)")]
    NoGripper,
    /// A probability override (`--feedback-p`, `--demo-p`) on a human-like model, which has no `p`.
    #[error("noise model {0} has no probability p (p overrides apply to Gaussian noise only)")]
    NotGaussian(&'static str),
}

/// One expert label after noise: the (possibly corrupted) action and whether noise was applied.
#[derive(Debug, Clone, PartialEq)]
pub struct NoisyLabel {
    /// The label as given (clipped to the bounds), length = action dimension.
    pub action: Vec<f32>,
    /// Whether this label was drawn as corrupted (p-coin came up and σ > 0).
    pub corrupted: bool,
}

impl NoiseSpec {
    /// Checks σ ≥ 0 and p ∈ [0, 1], both finite.
    pub fn validate(&self) -> Result<(), NoiseError> {
        if !self.sigma.is_finite() || self.sigma < 0.0 {
            return Err(NoiseError::Sigma(self.sigma));
        }
        if !self.p.is_finite() || !(0.0..=1.0).contains(&self.p) {
            return Err(NoiseError::Probability(self.p));
        }
        Ok(())
    }

    /// Whether this process never changes a label.
    pub fn is_clean(&self) -> bool {
        self.sigma == 0.0 || self.p == 0.0
    }

    /// Corrupts one clean expert action: with probability `p`, adds N(0, σ²) to every dimension;
    /// then clips to `[low, high]`. The random draws depend only on `rng`, so a seeded generator
    /// gives a reproducible sequence. When the process is clean no random number is consumed. The
    /// spec is not re-checked here (runs validate it once, see [`NoiseSpec::validate`]).
    pub fn corrupt<R: rand::Rng + ?Sized>(
        &self,
        clean: &[f32],
        low: &[f32],
        high: &[f32],
        rng: &mut R,
    ) -> Result<NoisyLabel, NoiseError> {
        self.corrupt_scaled(clean, &[], low, high, rng)
    }

    /// [`NoiseSpec::corrupt`] with σ multiplied by `scale[d]` on dimension `d` (a dimension past
    /// the end of `scale` has scale 1, so an empty `scale` is [`NoiseSpec::corrupt`] bit for bit).
    /// The same random numbers are drawn whatever the scale.
    pub fn corrupt_scaled<R: rand::Rng + ?Sized>(
        &self,
        clean: &[f32],
        scale: &[f32],
        low: &[f32],
        high: &[f32],
        rng: &mut R,
    ) -> Result<NoisyLabel, NoiseError> {
        if low.len() != clean.len() || high.len() != clean.len() {
            return Err(NoiseError::Bounds {
                action: clean.len(),
                bounds: low.len().min(high.len()),
            });
        }
        let mut action = clean.to_vec();
        let mut corrupted = false;
        if !self.is_clean() && rng.random::<f32>() < self.p {
            corrupted = true;
            for (d, a) in action.iter_mut().enumerate() {
                let z: f32 = rng.sample(rand_distr::StandardNormal);
                *a += self.sigma * scale.get(d).copied().unwrap_or(1.0) * z;
            }
        }
        for ((a, &lo), &hi) in action.iter_mut().zip(low).zip(high) {
            *a = a.clamp(lo, hi);
        }
        Ok(NoisyLabel { action, corrupted })
    }
}

/// A noise process on expert labels: Gaussian or a human-like error model.
///
/// Written as a Gaussian level (`none`, `low`, `medium`, `high`), a magnitude σ, a model name
/// (`slip`, `gripper-timing`, `lag`, `drift`, `overshoot`, `hesitation`, `mix`) optionally with
/// parameters (`lag:steps=5`, `slip:rate=0.2,steps=1`), and in configs also as the tables
/// `{ sigma = 0.3, p = 0.25 }` and `{ model = "lag", steps = 5 }`. A Gaussian process is
/// serialised exactly as its [`NoiseSpec`] (`{ sigma, p }`), a human-like one as its tagged table
/// with every parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Noise {
    /// N(0, σ²) on every dimension with probability p.
    Gaussian(NoiseSpec),
    /// A human-like error model.
    Human(HumanNoise),
}

impl From<NoiseSpec> for Noise {
    fn from(spec: NoiseSpec) -> Self {
        Noise::Gaussian(spec)
    }
}

impl From<HumanNoise> for Noise {
    fn from(model: HumanNoise) -> Self {
        Noise::Human(model)
    }
}

impl PartialEq<NoiseSpec> for Noise {
    fn eq(&self, other: &NoiseSpec) -> bool {
        matches!(self, Noise::Gaussian(s) if s == other)
    }
}

impl Default for Noise {
    /// No noise.
    fn default() -> Self {
        Noise::Gaussian(NoiseSpec::CLEAN)
    }
}

/// The gripper's action dimension of an environment's actions (`None`: no gripper). Panda's
/// action is (dx, dy, dz, gripper).
pub fn gripper_dim(env: crate::env::EnvKind) -> Option<usize> {
    match env {
        crate::env::EnvKind::Panda => Some(crate::env::panda::ACT_DIM - 1),
        crate::env::EnvKind::Lander => None,
    }
}

impl Noise {
    /// The Gaussian spec, `None` for a human-like model.
    pub fn gaussian(&self) -> Option<NoiseSpec> {
        match self {
            Noise::Gaussian(s) => Some(*s),
            Noise::Human(_) => None,
        }
    }

    /// The human-like model, `None` for Gaussian noise.
    pub fn human(&self) -> Option<HumanNoise> {
        match self {
            Noise::Gaussian(_) => None,
            Noise::Human(h) => Some(*h),
        }
    }

    /// Checks the parameters' ranges ([`NoiseSpec::validate`], [`HumanNoise::validate`]).
    pub fn validate(&self) -> Result<(), NoiseError> {
        match self {
            Noise::Gaussian(s) => s.validate(),
            Noise::Human(h) => h.validate(),
        }
    }

    /// [`Noise::validate`], and that the model can run with the environment's actions (gripper
    /// timing needs a gripper, see [`gripper_dim`]).
    pub fn validate_for(&self, env: crate::env::EnvKind) -> Result<(), NoiseError> {
        self.validate()?;
        match self {
            Noise::Gaussian(_) => Ok(()),
            Noise::Human(h) => h.check_gripper(gripper_dim(env)),
        }
    }

    /// Whether this process never changes a label (only a Gaussian process can be clean).
    pub fn is_clean(&self) -> bool {
        self.gaussian().is_some_and(|s| s.is_clean())
    }

    /// The same process with Gaussian probability `p` (the `--feedback-p` override); an error for
    /// a human-like model.
    pub fn with_p(self, p: f32) -> Result<Self, NoiseError> {
        match self {
            Noise::Gaussian(s) => Ok(Noise::Gaussian(NoiseSpec { p, ..s })),
            Noise::Human(h) => Err(NoiseError::NotGaussian(h.model().name())),
        }
    }

    /// The process of a fresh takeover (every bootstrap demonstration is one). `gripper`: see
    /// [`gripper_dim`]. The Gaussian process consumes no random number here.
    pub fn start<R: rand::Rng + ?Sized>(
        &self,
        gripper: Option<usize>,
        rng: &mut R,
    ) -> Result<NoiseProcess, NoiseError> {
        Ok(NoiseProcess(match self {
            Noise::Gaussian(s) => Process::Gaussian(*s),
            Noise::Human(h) => Process::Human(h.start(gripper, rng)?),
        }))
    }
}

/// What a noise process sees at one step besides the generator: the clean expert action and the
/// references some models need.
#[derive(Debug, Clone, Copy)]
pub struct LabelInput<'a> {
    /// The scripted expert's clean action at the visited state (the ground truth).
    pub clean: &'a [f32],
    /// The robot's proposed action at this step (`overshoot`'s reference; `None`: zero).
    pub robot: Option<&'a [f32]>,
    /// The expert's action at the state extrapolated [`NoiseProcess::lookahead`] steps ahead
    /// (early gripper timing; `None`: not available, e.g. at an episode's first step).
    pub ahead: Option<&'a [f32]>,
    /// Per-dimension multipliers of every σ the process draws with (the run's `noise_scale`;
    /// a dimension past the end has scale 1, so empty is 1 everywhere): Gaussian noise as
    /// [`NoiseSpec::corrupt_scaled`], `drift`'s bias likewise.
    pub scale: &'a [f32],
}

/// One takeover's noise process (made by [`Noise::start`]): the one code path every label of a
/// run is drawn through.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseProcess(Process);

#[derive(Debug, Clone, PartialEq)]
enum Process {
    Gaussian(NoiseSpec),
    Human(Takeover),
}

impl NoiseProcess {
    /// How many steps ahead to extrapolate the state for [`LabelInput::ahead`] (`None`: the
    /// process does not read it).
    pub fn lookahead(&self) -> Option<usize> {
        match &self.0 {
            Process::Gaussian(_) => None,
            Process::Human(t) => t.lookahead(),
        }
    }

    /// The label of the takeover's next step, clipped to `[low, high]`. Gaussian: exactly
    /// [`NoiseSpec::corrupt_scaled`] with [`LabelInput::scale`] (same draws, same label). Errors when the bounds or references do
    /// not match the action's length.
    pub fn label<R: rand::Rng + ?Sized>(
        &mut self,
        input: &LabelInput<'_>,
        low: &[f32],
        high: &[f32],
        rng: &mut R,
    ) -> Result<NoisyLabel, NoiseError> {
        let n = input.clean.len();
        if low.len() != n || high.len() != n {
            return Err(NoiseError::Bounds {
                action: n,
                bounds: low.len().min(high.len()),
            });
        }
        for r in [input.robot, input.ahead].into_iter().flatten() {
            if r.len() != n {
                return Err(NoiseError::Bounds {
                    action: n,
                    bounds: r.len(),
                });
            }
        }
        match &mut self.0 {
            Process::Gaussian(s) => s.corrupt_scaled(input.clean, input.scale, low, high, rng),
            Process::Human(t) => human::label(t, input, low, high, rng),
        }
    }
}

impl FromStr for Noise {
    type Err = NoiseError;
    /// A Gaussian level or magnitude ([`NoiseSpec`]'s forms), or a model name with optional
    /// `:key=value,key=value` parameters; the result is validated.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (name, params) = match s.split_once(':') {
            Some((n, p)) => (n.trim(), Some(p)),
            None => (s.trim(), None),
        };
        let Ok(model) = name.parse::<HumanModel>() else {
            return s.parse::<NoiseSpec>().map(Noise::Gaussian);
        };
        let mut h = HumanNoise::default_of(model);
        for pair in params.into_iter().flat_map(|p| p.split(',')) {
            let pair = pair.trim();
            if pair.is_empty() {
                continue;
            }
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| NoiseError::Parse(s.to_string()))?;
            let value: f64 = value
                .trim()
                .parse()
                .map_err(|_| NoiseError::Parse(s.to_string()))?;
            h.set(key.trim(), value)?;
        }
        h.validate()?;
        Ok(Noise::Human(h))
    }
}

impl Serialize for Noise {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Noise::Gaussian(spec) => spec.serialize(s),
            Noise::Human(h) => h.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for Noise {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Repr {
            Name(String),
            Human(HumanNoise),
            Gaussian(NoiseSpec),
        }
        match Repr::deserialize(d).map_err(|_| {
            serde::de::Error::custom(
                "noise must be a level (none, low, medium, high), a magnitude sigma, { sigma, p }, \
                 a model (slip, gripper-timing, lag, drift, overshoot, hesitation, mix) or \
                 { model = \"...\", <its parameters> }",
            )
        })? {
            Repr::Name(name) => name.parse::<Noise>().map_err(serde::de::Error::custom),
            Repr::Human(h) => Ok(Noise::Human(h)),
            Repr::Gaussian(spec) => Ok(Noise::Gaussian(spec)),
        }
    }
}

impl fmt::Display for Noise {
    /// A Gaussian process as [`NoiseSpec`]'s `sigma=… p=…`; a model as its command-line form,
    /// `lag:steps=3` (`mix` alone).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Noise::Gaussian(s) => s.fmt(f),
            Noise::Human(h) => {
                f.write_str(h.model().name())?;
                for (i, (k, v)) in h.params().into_iter().enumerate() {
                    write!(f, "{}{k}={v}", if i == 0 { ':' } else { ',' })?;
                }
                Ok(())
            }
        }
    }
}

impl fmt::Display for NoiseSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "sigma={} p={}", self.sigma, self.p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn levels_parse_and_numbers_parse() {
        assert_eq!(
            "medium".parse::<NoiseSpec>().unwrap(),
            NoiseSpec { sigma: 0.3, p: 1.0 }
        );
        assert_eq!("none".parse::<NoiseSpec>().unwrap(), NoiseSpec::CLEAN);
        assert_eq!(
            "0.25".parse::<NoiseSpec>().unwrap(),
            NoiseSpec {
                sigma: 0.25,
                p: 1.0
            }
        );
        assert!(matches!(
            "-0.1".parse::<NoiseSpec>(),
            Err(NoiseError::Sigma(_))
        ));
        assert!(matches!(
            "loud".parse::<NoiseSpec>(),
            Err(NoiseError::Parse(_))
        ));
        assert!(matches!(
            NoiseSpec { sigma: 0.1, p: 1.5 }.validate(),
            Err(NoiseError::Probability(_))
        ));
    }

    #[test]
    fn configs_give_names_numbers_or_tables() {
        #[derive(serde::Deserialize)]
        struct C {
            n: Vec<NoiseSpec>,
        }
        let c: C =
            toml::from_str("n = [\"none\", \"high\", 0.2, { sigma = 0.3, p = 0.5 }]").unwrap();
        assert_eq!(
            c.n,
            [
                NoiseSpec::CLEAN,
                NoiseSpec { sigma: 0.5, p: 1.0 },
                NoiseSpec { sigma: 0.2, p: 1.0 },
                NoiseSpec { sigma: 0.3, p: 0.5 }
            ]
        );
        assert!(toml::from_str::<C>("n = [\"loud\"]").is_err());
        assert!(toml::from_str::<C>("n = [{ sigma = 0.3, q = 1 }]").is_err());
    }

    #[test]
    fn corruption_rate_and_magnitude_follow_the_spec() {
        let spec = NoiseSpec { sigma: 0.3, p: 0.5 };
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (lo, hi) = (vec![-10.0; 2], vec![10.0; 2]);
        let n = 20_000;
        let mut hits = 0usize;
        let mut sq = 0.0f64;
        for _ in 0..n {
            let l = spec.corrupt(&[0.0, 0.0], &lo, &hi, &mut rng).unwrap();
            if l.corrupted {
                hits += 1;
                sq += l.action.iter().map(|&a| (a as f64).powi(2)).sum::<f64>();
            } else {
                assert_eq!(l.action, vec![0.0, 0.0]);
            }
        }
        let rate = hits as f64 / n as f64;
        assert!((rate - 0.5).abs() < 0.02, "rate {rate}");
        let var = sq / (2.0 * hits as f64);
        assert!((var - 0.09).abs() < 0.01, "variance {var}");
    }

    #[test]
    fn per_dimension_scales_multiply_sigma_and_draw_the_same_numbers() {
        let spec = NoiseSpec { sigma: 0.3, p: 1.0 };
        let (lo, hi) = (vec![-10.0; 3], vec![10.0; 3]);
        let clean = [0.1, -0.2, 0.3];
        let draw = |scale: &[f32]| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(3);
            (0..50)
                .map(|_| {
                    spec.corrupt_scaled(&clean, scale, &lo, &hi, &mut rng)
                        .unwrap()
                        .action
                })
                .collect::<Vec<_>>()
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let plain: Vec<_> = (0..50)
            .map(|_| spec.corrupt(&clean, &lo, &hi, &mut rng).unwrap().action)
            .collect();
        // No scale and unit scales are `corrupt` bit for bit.
        assert_eq!(draw(&[]), plain);
        assert_eq!(draw(&[1.0, 1.0, 1.0]), plain);
        // Scale 0 leaves a dimension clean; scale 2 doubles its deviation with the same draws.
        for (s, p) in draw(&[0.0, 2.0]).iter().zip(&plain) {
            assert_eq!(s[0], clean[0]);
            assert!(((s[1] - clean[1]) - 2.0 * (p[1] - clean[1])).abs() < 1e-5);
            assert_eq!(s[2], p[2]);
        }
    }

    #[test]
    fn corrupted_labels_are_clipped() {
        let spec = NoiseSpec { sigma: 5.0, p: 1.0 };
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..100 {
            let l = spec
                .corrupt(&[0.9, -0.9], &[-1.0, -1.0], &[1.0, 1.0], &mut rng)
                .unwrap();
            assert!(l.action.iter().all(|a| (-1.0..=1.0).contains(a)));
        }
    }
}
