//! What a supervisor sends, and how it becomes an action: a person's raw input (held keys, a
//! gamepad's axes) mapped per environment, or the robot supervisor's noisy expert action.

use crate::env::{EnvKind, Expert};
use crate::noise::{Noise, NoiseProcess};
use crate::run::{ExpertLabels, ResolvedRun};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

/// A person's raw input at one moment: the keys held down (`KeyboardEvent.key` names, e.g.
/// `ArrowUp`, `w`) and, when a gamepad is connected, its axes (`Gamepad.axes`, each in [−1, 1]).
/// Recorded as is beside every supervised step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Input {
    /// Keys held down, lower-cased single letters or `KeyboardEvent.key` names.
    #[serde(default)]
    pub keys: Vec<String>,
    /// Gamepad axes (left stick x, y, right stick x, y, ...), empty without a gamepad.
    #[serde(default)]
    pub axes: Vec<f32>,
}

/// One message from a supervisor's page.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Command {
    /// The input changed. `seq` is echoed in frames as `ack` once a step has used it.
    Input {
        /// The sender's sequence number.
        #[serde(default)]
        seq: u64,
        /// The input now.
        #[serde(flatten)]
        input: Input,
    },
    /// Take control from the learner (also answers its request for help).
    Take {
        /// The sender's sequence number.
        #[serde(default)]
        seq: u64,
    },
    /// Give control back to the learner.
    HandBack {
        /// The sender's sequence number.
        #[serde(default)]
        seq: u64,
    },
    /// End the episode now (recorded as ended by `reset`) and start the next one.
    Reset {
        /// The sender's sequence number.
        #[serde(default)]
        seq: u64,
    },
}

impl Command {
    /// The sender's sequence number.
    pub fn seq(&self) -> u64 {
        match self {
            Command::Input { seq, .. }
            | Command::Take { seq }
            | Command::HandBack { seq }
            | Command::Reset { seq } => *seq,
        }
    }
}

fn held(input: &Input, names: &[&str]) -> bool {
    input
        .keys
        .iter()
        .any(|k| names.iter().any(|n| k.eq_ignore_ascii_case(n)))
}

fn axis(input: &Input, i: usize) -> f32 {
    input
        .axes
        .get(i)
        .copied()
        .filter(|v| v.is_finite() && v.abs() > 0.15)
        .unwrap_or(0.0)
        .clamp(-1.0, 1.0)
}

/// `+1` when a key of `plus` is held, `−1` for `minus`, else the gamepad axis `pad` (0 when
/// both or neither key is held and the stick rests).
fn signed(input: &Input, plus: &[&str], minus: &[&str], pad: f32) -> f32 {
    match (held(input, plus), held(input, minus)) {
        (true, false) => 1.0,
        (false, true) => -1.0,
        _ => pad,
    }
}

/// The action a person's `input` commands in environment `kind`:
///
/// - lander `[main, lateral]`: `ArrowUp`/`w` or the left stick pushed up fire the main engine (full
///   power; the stick's push sets the throttle, off below 0), `ArrowLeft`/`a` and
///   `ArrowRight`/`d` or the stick's x fire the side engines that push the lander left and right.
/// - Panda `[dx, dy, dz, fingers]`: `ArrowUp`/`ArrowDown` move the gripper away from and towards
///   the robot (+x/−x), `ArrowLeft`/`ArrowRight` to the left and right as seen from the robot
///   (+y/−y), `w`/`s` up and down, `e` opens and `q` closes the fingers; the left stick moves in
///   x and y, the right stick's y in z.
pub fn action_of(kind: EnvKind, input: &Input) -> Vec<f32> {
    match kind {
        EnvKind::Lander => {
            let up = signed(input, &["ArrowUp", "w"], &[], -axis(input, 1));
            let main = if up > 0.0 { up } else { -1.0 };
            // lateral > 0.5 pushes the hull right, < −0.5 left (pinned by a test on the env).
            let lateral = signed(
                input,
                &["ArrowRight", "d"],
                &["ArrowLeft", "a"],
                axis(input, 0),
            );
            vec![main, lateral]
        }
        EnvKind::Panda => vec![
            signed(input, &["ArrowUp"], &["ArrowDown"], -axis(input, 1)),
            signed(input, &["ArrowLeft"], &["ArrowRight"], -axis(input, 0)),
            signed(input, &["w"], &["s"], -axis(input, 3)),
            signed(input, &["e"], &["q"], 0.0),
        ],
    }
}

/// The scripted expert with a noise model, standing in for a person: it answers every request
/// for help at once, labels with the (noisy) expert action and hands back by ThriftyDAgger's
/// switch-back test, as the simulated expert of `consistency-il run` does.
///
/// Its labels are drawn exactly as a run's feedback labels are: any feedback noise a run takes (a
/// Gaussian level or σ, or a human-like model of [`crate::noise::human`]), one noise process per
/// takeover ([`Noise::start`], with the environment's gripper), every σ multiplied by the run's
/// per-dimension `noise_scale` (Panda's default 1/3), the model's references (the learner's
/// proposed action, the previous observation) as in a run, and the draws from the run's
/// feedback-noise stream of its seed. A relabelled requery is a fresh one-step takeover, as a
/// run's requery is.
pub struct RobotSupervisor {
    expert: Box<dyn Expert>,
    noise: Noise,
    /// The run's `noise_scale` (empty: 1 on every dimension).
    scale: Vec<f32>,
    gripper: Option<usize>,
    /// The takeover's noise process (`None`: the next label starts a takeover).
    process: Option<NoiseProcess>,
    rng: StdRng,
}

impl std::fmt::Debug for RobotSupervisor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotSupervisor")
            .field("noise", &self.noise)
            .field("scale", &self.scale)
            .finish_non_exhaustive()
    }
}

/// One label of the robot supervisor: the executed (noisy) action, the clean expert action and
/// whether the noise corrupted it.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLabel {
    /// The label (executed).
    pub action: Vec<f32>,
    /// The expert's clean action.
    pub clean: Vec<f32>,
    /// Whether the noise changed it.
    pub corrupted: bool,
}

fn noise_error(e: crate::noise::NoiseError) -> super::PlayError {
    super::PlayError::Config(format!("robot supervisor noise: {e}"))
}

impl RobotSupervisor {
    /// The scripted expert of `run`'s environment with feedback `noise` (checked against the
    /// environment: `gripper-timing` needs a gripper), its σ scaled by `run`'s `noise_scale`, its
    /// draws from `run`'s feedback-noise stream (the generator a run of the same seed labels its
    /// feedback with).
    pub fn new(run: &ResolvedRun, noise: Noise) -> Result<Self, super::PlayError> {
        let kind = run.config().env;
        noise.validate_for(kind).map_err(noise_error)?;
        Ok(RobotSupervisor {
            expert: crate::env::make_expert(kind)?,
            noise,
            scale: run.settings().noise_scale.clone(),
            gripper: crate::noise::gripper_dim(kind),
            process: None,
            rng: crate::run::rng(run.config().seed, crate::run::stream::FEEDBACK_NOISE, 0),
        })
    }

    /// The noise model.
    pub fn noise(&self) -> Noise {
        self.noise
    }

    /// The per-dimension multipliers of its σ (the run's `noise_scale`; empty: 1).
    pub fn scale(&self) -> &[f32] {
        &self.scale
    }

    /// Starts a takeover: the next label is the first of a fresh noise process.
    pub fn start_takeover(&mut self) {
        self.process = None;
    }

    /// The label at full observation `obs` within the action bounds `(low, high)`, the next
    /// step of the takeover: `prev` is the observation before `obs` in the episode, `robot` the
    /// learner's proposed action at `obs` (the references a noise model may read).
    pub fn label(
        &mut self,
        obs: &[f32],
        prev: Option<&[f32]>,
        robot: Option<&[f32]>,
        (low, high): (&[f32], &[f32]),
    ) -> Result<RobotLabel, super::PlayError> {
        let process = match self.process.as_mut() {
            Some(p) => p,
            None => self.process.insert(
                self.noise
                    .start(self.gripper, &mut self.rng)
                    .map_err(noise_error)?,
            ),
        };
        let labels = ExpertLabels {
            expert: self.expert.as_ref(),
            scale: &self.scale,
            low,
            high,
        };
        let (clean, noisy) = labels
            .label(obs, prev, robot, process, &mut self.rng)
            .map_err(noise_error)?;
        Ok(RobotLabel {
            action: noisy.action,
            clean,
            corrupted: noisy.corrupted,
        })
    }
}

/// Who supervises the learner.
#[derive(Debug)]
#[non_exhaustive]
pub enum Supervisor {
    /// A person, through [`Command`]s.
    Person,
    /// The scripted expert with a noise model.
    Robot(Box<RobotSupervisor>),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(k: &[&str]) -> Input {
        Input {
            keys: k.iter().map(|s| s.to_string()).collect(),
            axes: Vec::new(),
        }
    }

    #[test]
    fn keys_map_to_actions_and_a_command_round_trips_through_json() {
        assert_eq!(action_of(EnvKind::Lander, &keys(&[])), vec![-1.0, 0.0]);
        assert_eq!(
            action_of(EnvKind::Lander, &keys(&["ArrowUp", "ArrowLeft"])),
            vec![1.0, -1.0]
        );
        assert_eq!(
            action_of(EnvKind::Panda, &keys(&["ArrowUp", "W", "q"])),
            vec![1.0, 0.0, 1.0, -1.0]
        );
        let pad = Input {
            keys: Vec::new(),
            axes: vec![0.05, -0.5, 0.0, 0.0],
        };
        assert_eq!(action_of(EnvKind::Lander, &pad), vec![0.5, 0.0]);
        let json = r#"{"op":"input","seq":7,"keys":["ArrowUp"]}"#;
        let c: Command = serde_json::from_str(json).unwrap();
        assert_eq!(c.seq(), 7);
        assert_eq!(
            c,
            Command::Input {
                seq: 7,
                input: keys(&["ArrowUp"])
            }
        );
        let back: Command = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
        assert!(serde_json::from_str::<Command>(r#"{"op":"fly"}"#).is_err());
    }
}
