//! Gymnasium's wind on the lander (`harness::env::lander::Wind`): off, it is the calm lander bit
//! for bit; on, it changes episodes deterministically per seed; it never blows while a leg
//! touches the ground; bad powers are refused with structured errors.

use harness::env::evaluate::{Policy, RandomPolicy};
use harness::env::{make_env, Env, EnvError, EnvKind, Expert, LanderExpert, LunarLander, Wind};
use harness::run::{Method, RunConfig, RunError, SettingOverrides};

/// Observation and reward bits of one episode of `policy` on `env` from `seed`.
fn rollout(env: &mut dyn Env, seed: u64, policy: &mut dyn FnMut(&[f32]) -> Vec<f32>) -> Vec<u32> {
    let mut obs = env.reset(seed);
    let mut bits: Vec<u32> = obs.iter().map(|v| v.to_bits()).collect();
    loop {
        let step = env.step(&policy(&obs)).expect("valid action");
        bits.extend(step.obs.iter().map(|v| v.to_bits()));
        bits.push(step.reward.to_bits());
        if step.terminated || step.truncated {
            return bits;
        }
        obs = step.obs;
    }
}

fn expert_rollout(env: &mut dyn Env, seed: u64) -> Vec<u32> {
    rollout(env, seed, &mut |obs| LanderExpert.act(obs))
}

fn random_rollout(env: &mut dyn Env, seed: u64) -> Vec<u32> {
    let mut policy = RandomPolicy::for_env(env, seed);
    rollout(env, seed, &mut |obs| policy.act(obs))
}

fn gymnasium_default() -> Wind {
    Wind::new(15.0, 1.5).expect("valid wind")
}

#[test]
fn wind_off_is_the_calm_lander_bit_for_bit() {
    for seed in [0u64, 7, 1000] {
        let calm = expert_rollout(&mut LunarLander::new(), seed);
        let explicit = expert_rollout(&mut LunarLander::with_wind(Wind::CALM).expect("calm"), seed);
        assert_eq!(calm, explicit, "seed {seed}");
        // A lander that blew before and is set calm again runs the calm episodes.
        let mut env = LunarLander::with_wind(gymnasium_default()).expect("wind");
        let _ = expert_rollout(&mut env, seed);
        env.set_wind(Wind::CALM).expect("calm");
        assert_eq!(calm, expert_rollout(&mut env, seed), "seed {seed}");
        assert_eq!(
            random_rollout(&mut LunarLander::new(), seed),
            random_rollout(&mut env, seed)
        );
    }
}

#[test]
fn wind_changes_episodes_deterministically_per_seed() {
    let windy =
        |wind: Wind, seed| expert_rollout(&mut LunarLander::with_wind(wind).expect("wind"), seed);
    let strong = Wind::new(20.0, 2.0).expect("valid wind");
    for seed in [0u64, 3, 1001] {
        let a = windy(gymnasium_default(), seed);
        assert_eq!(a, windy(gymnasium_default(), seed), "seed {seed}");
        assert_ne!(
            a,
            expert_rollout(&mut LunarLander::new(), seed),
            "seed {seed}"
        );
        assert_ne!(a, windy(strong, seed), "seed {seed}");
        assert_ne!(a, windy(gymnasium_default(), seed + 1), "seed {seed}");
    }
    // Evaluation runs episodes on spawned copies: they blow the same wind.
    let env = LunarLander::with_wind(gymnasium_default()).expect("wind");
    let mut copy = env.spawn().expect("the lander spawns");
    assert_eq!(
        expert_rollout(copy.as_mut(), 5),
        windy(gymnasium_default(), 5)
    );
    // Turbulence alone turns the wind on as well.
    let turbulent = Wind::new(0.0, 1.5).expect("valid wind");
    assert_ne!(
        windy(turbulent, 0),
        expert_rollout(&mut LunarLander::new(), 0)
    );
}

#[test]
fn the_wind_never_blows_while_a_leg_touches_the_ground() {
    let mut env = LunarLander::with_wind(Wind::new(20.0, 2.0).expect("valid wind")).expect("wind");
    let (mut blown, mut sheltered, mut still) = (0, 0, 0);
    for seed in 0..20u64 {
        let mut obs = env.reset(seed);
        loop {
            let touching = obs[6] > 0.5 || obs[7] > 0.5;
            let step = env.step(&LanderExpert.act(&obs)).expect("valid action");
            let (force, torque) = env.last_gust();
            assert!(force.abs() <= 20.0 && torque.abs() <= 2.0);
            if touching {
                assert_eq!(
                    (force, torque),
                    (0.0, 0.0),
                    "seed {seed}: gust on the ground"
                );
                sheltered += 1;
            } else {
                // In the air it blows on every step (a gust is exactly 0 only at phase 0).
                blown += 1;
                still += usize::from(force == 0.0 && torque == 0.0);
            }
            if step.terminated || step.truncated {
                break;
            }
            obs = step.obs;
        }
    }
    // Both cases were exercised: most episodes land and stand on the ground for a while.
    assert!(
        blown > 1000 && sheltered > 500,
        "{blown} blown, {sheltered} sheltered"
    );
    assert!(still <= 1, "{still} steps in the air without a gust");
    let mut calm = LunarLander::new();
    calm.reset(0);
    calm.step(&[0.0, 0.0]).expect("valid action");
    assert_eq!(calm.last_gust(), (0.0, 0.0));
}

#[test]
fn bad_winds_are_refused_with_structured_errors() {
    for (wind, turbulence, name) in [
        (-1.0, 0.0, "wind_power"),
        (f32::NAN, 0.0, "wind_power"),
        (f32::INFINITY, 1.5, "wind_power"),
        (15.0, -0.1, "turbulence_power"),
        (15.0, f32::NEG_INFINITY, "turbulence_power"),
    ] {
        match Wind::new(wind, turbulence) {
            Err(EnvError::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
            other => panic!("{wind} / {turbulence}: {other:?}"),
        }
    }
    // Panda has no wind: only the calm is accepted.
    let mut panda = make_env(EnvKind::Panda).expect("panda is built in");
    assert!(panda.set_wind(Wind::CALM).is_ok());
    assert!(matches!(
        panda.set_wind(gymnasium_default()),
        Err(EnvError::InvalidParameter {
            name: "wind_power",
            ..
        })
    ));
    // A run's settings are checked before anything runs, naming the setting.
    for (pairs, env, key) in [
        (
            &["lander.wind_power=-1"][..],
            EnvKind::Lander,
            "lander.wind_power",
        ),
        (
            &["lander.turbulence_power=-2"][..],
            EnvKind::Lander,
            "lander.turbulence_power",
        ),
        (&["lander.wind_power=15"][..], EnvKind::Panda, "lander"),
    ] {
        let mut config = RunConfig::new(env, Method::Thrifty);
        config.settings = SettingOverrides::from_pairs(pairs).expect("pairs parse");
        match config.resolve() {
            Err(RunError::Setting { key: got, .. }) => assert_eq!(got, key, "{pairs:?}"),
            other => panic!("{pairs:?}: {other:?}"),
        }
    }
}
