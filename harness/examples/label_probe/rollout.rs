//! One expert-driven episode with feedback noise, recorded for the probe.

use harness::env::{Env, Expert};
use harness::noise::NoiseSpec;
use rand::rngs::StdRng;

pub(crate) struct Recorded {
    pub(crate) contexts: Vec<f32>,
    /// Context of the observation after the last step.
    pub(crate) final_context: Vec<f32>,
    pub(crate) states: Vec<f32>,
    pub(crate) raw: Vec<f32>,
    pub(crate) clean: Vec<f32>,
}

pub(crate) fn rollout(
    env: &mut dyn Env,
    expert: &dyn Expert,
    seed: u64,
    noise: &NoiseSpec,
    recorded: bool,
    rng: &mut StdRng,
) -> anyhow::Result<Recorded> {
    let (low, high) = env.action_bounds();
    let s_dim = env.policy_obs_dim();
    let mut obs = env.reset(seed);
    let mut r = Recorded {
        contexts: Vec::new(),
        final_context: Vec::new(),
        states: Vec::new(),
        raw: Vec::new(),
        clean: Vec::new(),
    };
    for _ in 0..env.max_episode_steps() {
        let clean = expert.act(&obs);
        let label = noise.corrupt(&clean, &low, &high, rng)?;
        r.contexts.extend(env.context(&obs));
        r.states.extend_from_slice(&obs[..s_dim]);
        r.raw.extend_from_slice(&label.action);
        r.clean.extend_from_slice(&clean);
        let step = env.step(if recorded { &clean } else { &label.action })?;
        obs = step.obs.clone();
        if step.terminated || step.truncated {
            break;
        }
    }
    r.final_context = env.context(&obs);
    Ok(r)
}
