//! Gymnasium's wind and turbulence for the lander (`enable_wind`, `wind_power`,
//! `turbulence_power` of `LunarLander-v3`).
//!
//! At reset, when the wind is on, two integer phases are drawn uniformly from −9999..=9998 (the
//! wind's, then the turbulence's), after the terrain and the initial force. On every step whose
//! previous step left neither leg touching the ground (the contact flags of the last observation),
//! the hull gets a horizontal force `tanh(sin(0.02·i) + sin(0.01·π·i)) · wind_power` at its centre
//! of mass and a torque `tanh(sin(0.02·j) + sin(0.01·π·j)) · turbulence_power`, and both phases
//! `i` and `j` advance by one; while a leg touches, neither is applied and the phases stand still.
//! Forces and torques are in Box2D's units, which the port keeps (the same world units, densities
//! and step, so a force here accelerates the hull as the same force does in Box2D), applied for
//! one step as Box2D's `ApplyForceToCenter` and `ApplyTorque` are.

use serde::{Deserialize, Serialize};

use crate::env::EnvError;

/// Largest accepted `wind_power` and `turbulence_power` (N and N·m): far past Gymnasium's
/// recommended 20 and 2 (it warns above them), the bound of the reset's random force.
pub const MAX_WIND_POWER: f32 = 1000.0;

/// Half-width of the range the wind and turbulence phases are drawn from at reset
/// (Gymnasium's `np_random.integers(-9999, 9999)`, i.e. −9999..=9998).
const PHASE_RANGE: i64 = 9999;

/// Gymnasium's wind (`wind_power`) and turbulence (`turbulence_power`) on the lander; both 0
/// (the default, [`Wind::CALM`]) is the calm lander, on which no phase is drawn and no force
/// applied, so calm episodes are bit-identical to those of a lander without wind.
///
/// Set in a run by the settings `lander.wind_power` and `lander.turbulence_power` (left out of a
/// result's `settings` while both are 0).
///
/// ```
/// use harness::env::lander::Wind;
///
/// let wind = Wind::new(15.0, 1.5)?; // Gymnasium's defaults with `enable_wind=True`
/// assert!(!wind.is_calm());
/// assert!(Wind::new(-1.0, 0.0).is_err());
/// # Ok::<(), harness::env::EnvError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct Wind {
    /// Largest horizontal wind force on the hull (N; Gymnasium's default 15, recommended 0..20).
    pub wind_power: f32,
    /// Largest turbulence torque on the hull (N·m; Gymnasium's default 1.5, recommended 0..2).
    pub turbulence_power: f32,
}

impl Wind {
    /// No wind and no turbulence.
    pub const CALM: Wind = Wind {
        wind_power: 0.0,
        turbulence_power: 0.0,
    };

    /// A checked wind: both values finite and in `0..=`[`MAX_WIND_POWER`].
    pub fn new(wind_power: f32, turbulence_power: f32) -> Result<Wind, EnvError> {
        let wind = Wind {
            wind_power,
            turbulence_power,
        };
        wind.validate()?;
        Ok(wind)
    }

    /// Whether both powers are 0 (no phase is drawn, no force applied).
    pub fn is_calm(&self) -> bool {
        self.wind_power == 0.0 && self.turbulence_power == 0.0
    }

    /// Checks that both values are finite and in `0..=`[`MAX_WIND_POWER`]; the error names the
    /// first value that is not.
    pub fn validate(&self) -> Result<(), EnvError> {
        for (name, value) in [
            ("wind_power", self.wind_power),
            ("turbulence_power", self.turbulence_power),
        ] {
            if !(value.is_finite() && (0.0..=MAX_WIND_POWER).contains(&value)) {
                return Err(EnvError::InvalidParameter {
                    name,
                    value,
                    expected: "finite and in 0..=1000",
                });
            }
        }
        Ok(())
    }
}

/// The wind of one episode: its two phases, advanced on every step it blows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Gusts {
    wind: Wind,
    wind_phase: i64,
    torque_phase: i64,
}

impl Gusts {
    /// Draws the wind's and the turbulence's phases from `rng` (in that order).
    pub(super) fn draw(wind: Wind, rng: &mut impl rand::Rng) -> Gusts {
        let wind_phase = rng.random_range(-PHASE_RANGE..PHASE_RANGE);
        let torque_phase = rng.random_range(-PHASE_RANGE..PHASE_RANGE);
        Gusts {
            wind,
            wind_phase,
            torque_phase,
        }
    }

    /// This step's horizontal force (N) and torque (N·m) on the hull; advances both phases.
    pub(super) fn blow(&mut self) -> (f32, f32) {
        let force = gust(self.wind_phase) * f64::from(self.wind.wind_power);
        let torque = gust(self.torque_phase) * f64::from(self.wind.turbulence_power);
        self.wind_phase += 1;
        self.torque_phase += 1;
        (force as f32, torque as f32)
    }
}

/// Gymnasium's gust profile at phase `i`, in [−1, 1]: `tanh(sin(0.02·i) + sin(0.01·π·i))`
/// (computed in f64, as Python does).
fn gust(i: i64) -> f64 {
    let x = i as f64;
    ((0.02 * x).sin() + (std::f64::consts::PI * 0.01 * x).sin()).tanh()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gusts_stay_within_the_powers_and_change_from_step_to_step() {
        let wind = Wind::new(15.0, 1.5).unwrap();
        let mut gusts = Gusts::draw(wind, &mut rand::rngs::StdRng::seed_from_u64(3));
        let blows: Vec<(f32, f32)> = (0..500).map(|_| gusts.blow()).collect();
        assert!(blows
            .iter()
            .all(|&(f, t)| f.abs() <= 15.0 && t.abs() <= 1.5));
        // Over 500 steps (10 s) the profile covers most of its range in both directions.
        let (lo, hi) = blows
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), &(f, _)| {
                (lo.min(f), hi.max(f))
            });
        assert!(lo < -5.0 && hi > 5.0, "force range {lo}..{hi}");
        assert!(blows.windows(2).all(|w| w[0] != w[1]));
    }

    #[test]
    fn the_profile_is_gymnasiums() {
        // tanh(sin(0) + sin(0)) = 0; at i = 50: tanh(sin(1) + sin(π/2)) = tanh(1.8415).
        assert_eq!(gust(0), 0.0);
        let expected = (1.0f64.sin() + 1.0).tanh();
        assert!((gust(50) - expected).abs() < 1e-12);
        assert!((gust(-50) + expected).abs() < 1e-12);
    }

    #[test]
    fn bad_powers_are_refused_naming_the_value() {
        for (w, t, name) in [
            (-1.0, 0.0, "wind_power"),
            (f32::NAN, 0.0, "wind_power"),
            (0.0, f32::INFINITY, "turbulence_power"),
            (0.0, -0.5, "turbulence_power"),
            (MAX_WIND_POWER * 2.0, 0.0, "wind_power"),
        ] {
            match Wind::new(w, t) {
                Err(EnvError::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
                other => panic!("{w}, {t}: {other:?}"),
            }
        }
        assert!(Wind::new(0.0, 0.0).unwrap().is_calm());
        assert_eq!(Wind::default(), Wind::CALM);
    }
}
