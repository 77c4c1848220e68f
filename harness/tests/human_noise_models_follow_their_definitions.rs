//! The human-like feedback error models (docs/method.md, "Human-like feedback errors") do what
//! their definitions say, draw reproducibly, round-trip through their names and tables, and refuse
//! bad parameters with structured errors.

use harness::env::EnvKind;
use harness::noise::human::{Drift, Hesitation, Lag, Overshoot, Slip};
use harness::noise::{
    HumanModel, HumanNoise, LabelInput, Noise, NoiseError, NoiseProcess, NoiseSpec,
};
use harness::run::{Method, NoiseSemantics, RunConfig, RunError};
use rand::rngs::StdRng;
use rand::SeedableRng;

const LO: [f32; 4] = [-1.0; 4];
const HI: [f32; 4] = [1.0; 4];

/// A smooth clean command sequence inside the bounds, 4 dimensions, the last a ±1 gripper that
/// closes at step 20.
fn clean(t: usize) -> Vec<f32> {
    let x = t as f32 * 0.1;
    vec![
        0.5 * x.sin(),
        0.4 * x.cos(),
        0.3 * (0.5 * x).sin(),
        if t < 20 { 1.0 } else { -1.0 },
    ]
}

/// The labels of one takeover of `steps` steps of `noise` (robot action zero, no look-ahead).
fn takeover(noise: &Noise, steps: usize, rng: &mut StdRng) -> Vec<Vec<f32>> {
    let mut p = noise.start(Some(3), rng).unwrap();
    (0..steps)
        .map(|t| label(&mut p, &clean(t), None, None, rng))
        .collect()
}

fn label(
    p: &mut NoiseProcess,
    clean: &[f32],
    robot: Option<&[f32]>,
    ahead: Option<&[f32]>,
    rng: &mut StdRng,
) -> Vec<f32> {
    let input = LabelInput {
        clean,
        robot,
        ahead,
        scale: &[],
    };
    p.label(&input, &LO, &HI, rng).unwrap().action
}

fn model(m: HumanModel) -> Noise {
    HumanNoise::default_of(m).into()
}

#[test]
fn lag_gives_the_clean_command_k_steps_earlier() {
    for k in [1usize, 3, 7] {
        let noise: Noise = HumanNoise::Lag(Lag { steps: k }).into();
        let labels = takeover(&noise, 40, &mut StdRng::seed_from_u64(1));
        for (t, l) in labels.iter().enumerate() {
            assert_eq!(*l, clean(t.saturating_sub(k)), "k {k}, step {t}");
        }
    }
}

#[test]
fn hesitation_starts_near_zero_then_follows_the_expert() {
    let h = Hesitation {
        steps: 4,
        scale: 0.1,
    };
    let labels = takeover(
        &HumanNoise::Hesitation(h).into(),
        12,
        &mut StdRng::seed_from_u64(2),
    );
    for (t, l) in labels.iter().enumerate() {
        if t < 4 {
            assert!(l.iter().all(|v| v.abs() <= 0.1 + 1e-6), "step {t}: {l:?}");
            let want: Vec<f32> = clean(t).iter().map(|c| 0.1 * c).collect();
            assert_eq!(*l, want);
        } else {
            assert_eq!(*l, clean(t));
        }
    }
}

#[test]
fn drift_is_a_slow_bias_with_its_stationary_spread() {
    let d = Drift {
        sigma: 0.2,
        theta: 0.05,
    };
    let noise: Noise = HumanNoise::Drift(d).into();
    let mut rng = StdRng::seed_from_u64(3);
    // Zero clean commands, wide bounds: the label is the bias itself.
    let (lo, hi) = ([-10.0f32; 2], [10.0f32; 2]);
    let (mut cross, mut energy, mut sq, mut n) = (0f64, 0f64, 0f64, 0f64);
    for _ in 0..200 {
        let mut p = noise.start(None, &mut rng).unwrap();
        let mut prev: Option<Vec<f32>> = None;
        for _ in 0..50 {
            let input = LabelInput {
                clean: &[0.0, 0.0],
                robot: None,
                ahead: None,
                scale: &[],
            };
            let b = p.label(&input, &lo, &hi, &mut rng).unwrap().action;
            sq += b.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>();
            n += 2.0;
            if let Some(q) = &prev {
                for (x, y) in q.iter().zip(&b) {
                    cross += f64::from(*x) * f64::from(*y);
                    energy += 0.5 * (f64::from(*x).powi(2) + f64::from(*y).powi(2));
                }
            }
            prev = Some(b);
        }
    }
    let rho = cross / energy;
    let sd = (sq / n).sqrt();
    assert!(rho > 0.9, "lag-1 autocorrelation {rho}");
    assert!(
        (rho - 0.95).abs() < 0.03,
        "autocorrelation {rho} vs 1 - theta"
    );
    assert!((sd - 0.2).abs() < 0.02, "stationary sd {sd}");
}

/// The labels of one takeover of `noise` on zero clean commands (3 dimensions, wide bounds) with
/// per-dimension σ multipliers `scale`, from seed 9.
fn scaled_takeover(noise: &Noise, scale: &[f32]) -> Vec<Vec<f32>> {
    let (lo, hi) = ([-10.0f32; 3], [10.0f32; 3]);
    let mut rng = StdRng::seed_from_u64(9);
    let mut p = noise.start(None, &mut rng).unwrap();
    (0..30)
        .map(|_| {
            let input = LabelInput {
                clean: &[0.0; 3],
                robot: None,
                ahead: None,
                scale,
            };
            p.label(&input, &lo, &hi, &mut rng).unwrap().action
        })
        .collect()
}

#[test]
fn noise_scale_multiplies_every_sigma_per_dimension() {
    // Drift's σ and Gaussian's σ are both "on the normalised action": a dimension's scale
    // multiplies its deviation, with the same draws (scale 0 leaves it clean).
    let drift: Noise = HumanNoise::Drift(Drift {
        sigma: 0.3,
        theta: 0.1,
    })
    .into();
    let gaussian: Noise = NoiseSpec { sigma: 0.3, p: 1.0 }.into();
    for noise in [drift, gaussian] {
        let plain = scaled_takeover(&noise, &[]);
        assert_eq!(scaled_takeover(&noise, &[1.0, 1.0, 1.0]), plain);
        let scaled = scaled_takeover(&noise, &[0.0, 1.0 / 3.0]);
        assert!(
            plain.iter().any(|l| l[0] != 0.0),
            "{noise}: no deviation at all"
        );
        for (s, p) in scaled.iter().zip(&plain) {
            assert_eq!(s[0], 0.0, "{noise}");
            assert!(
                (s[1] - p[1] / 3.0).abs() < 1e-5,
                "{noise}: {} vs {}",
                s[1],
                p[1]
            );
            assert_eq!(
                s[2], p[2],
                "{noise}: a dimension past the scale has scale 1"
            );
        }
    }
}

#[test]
fn slips_are_sparse_short_and_large() {
    let s = Slip {
        rate: 0.05,
        steps: 2,
    };
    let noise: Noise = HumanNoise::Slip(s).into();
    let mut rng = StdRng::seed_from_u64(4);
    let (mut slipped, mut total, mut longest, mut run) = (0usize, 0usize, 0usize, 0usize);
    let mut gross = 0usize;
    for _ in 0..100 {
        for (t, l) in takeover(&noise, 100, &mut rng).iter().enumerate() {
            total += 1;
            if *l != clean(t) {
                slipped += 1;
                run += 1;
                longest = longest.max(run);
                let e: f32 = l.iter().zip(clean(t)).map(|(a, c)| (a - c).powi(2)).sum();
                gross += usize::from(e.sqrt() > 0.5);
            } else {
                run = 0;
            }
        }
    }
    let share = slipped as f64 / total as f64;
    // Expected share: rate · E[len] / (1 + rate · E[len]) with E[len] = 1.5, about 0.07.
    assert!((0.05..0.09).contains(&share), "slipped share {share}");
    // A slip lasts at most `steps` steps (two slips can abut, so allow up to 2 · steps).
    assert!(longest <= 4, "longest run of slipped labels {longest}");
    assert!(
        gross as f64 > 0.8 * slipped as f64,
        "{gross} of {slipped} slips are large"
    );
}

#[test]
fn overshoot_scales_the_correction_from_the_robot_action() {
    let noise: Noise = HumanNoise::Overshoot(Overshoot { gain: 0.5 }).into();
    let mut rng = StdRng::seed_from_u64(5);
    let mut p = noise.start(None, &mut rng).unwrap();
    let (c, r) = ([0.2f32, -0.1, 0.4, 0.0], [0.0f32, 0.1, 0.2, 0.0]);
    let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    let l = label(&mut p, &c, Some(&r), None, &mut rng);
    let want: Vec<f32> = c.iter().zip(&r).map(|(c, r)| r + 1.5 * (c - r)).collect();
    assert!(close(&l, &want), "{l:?} vs {want:?}");
    // Without a robot action (demos) the reference is zero; the result is clipped.
    let l = label(&mut p, &[0.8, -0.8, 0.1, 0.0], None, None, &mut rng);
    assert!(close(&l, &[1.0, -1.0, 0.15, 0.0]), "{l:?}");
}

#[test]
fn gripper_timing_moves_only_the_gripper_switch() {
    let noise = model(HumanModel::GripperTiming);
    let mut rng = StdRng::seed_from_u64(6);
    let (mut late, mut early) = (0, 0);
    for _ in 0..40 {
        let mut p = noise.start(Some(3), &mut rng).unwrap();
        let ahead = p.lookahead();
        for t in 0..40 {
            // The look-ahead answer: the clean command `d` steps later.
            let future = ahead.map(|d| clean(t + d));
            let l = label(&mut p, &clean(t), None, future.as_deref(), &mut rng);
            assert_eq!(l[..3], clean(t)[..3], "only the gripper moves");
            match ahead {
                Some(d) => {
                    assert_eq!(l[3], clean(t + d)[3]);
                    early += usize::from(t + d >= 20 && t < 20);
                }
                None => late += usize::from(l[3] != clean(t)[3]),
            }
        }
    }
    assert!(late > 0 && early > 0, "late {late}, early {early}");
    // Without a gripper the model is refused, at start and when a run is resolved.
    assert_eq!(
        noise.start(None, &mut rng).unwrap_err(),
        NoiseError::NoGripper
    );
    let mut c = RunConfig::new(EnvKind::Lander, Method::Thrifty);
    c.feedback_noise = noise;
    assert!(matches!(
        c.resolve(),
        Err(RunError::Noise {
            which: "feedback",
            source: NoiseError::NoGripper
        })
    ));
    c.env = EnvKind::Panda;
    assert!(c.resolve().is_ok());
}

#[test]
fn mix_draws_one_model_per_takeover_and_skips_the_gripper_without_one() {
    let noise = model(HumanModel::Mix);
    let mut rng = StdRng::seed_from_u64(7);
    let reference: Vec<Vec<Vec<f32>>> = [
        HumanModel::Slip,
        HumanModel::Lag,
        HumanModel::Drift,
        HumanModel::Overshoot,
        HumanModel::Hesitation,
    ]
    .iter()
    .map(|&m| takeover(&model(m), 10, &mut StdRng::seed_from_u64(0)))
    .collect();
    let mut seen_lag = 0;
    for _ in 0..60 {
        let mut p = noise.start(None, &mut rng).unwrap();
        assert_eq!(p.lookahead(), None, "no gripper timing without a gripper");
        let labels: Vec<Vec<f32>> = (0..10)
            .map(|t| label(&mut p, &clean(t), None, None, &mut rng))
            .collect();
        seen_lag += usize::from(labels == reference[1]);
    }
    // Lag is deterministic, so its takeovers are recognisable: about 1 in 5.
    assert!((4..=24).contains(&seen_lag), "lag takeovers {seen_lag}");
}

#[test]
fn every_model_draws_the_same_labels_from_the_same_seed() {
    for m in HumanModel::ALL {
        let noise = model(m);
        let a = takeover(&noise, 60, &mut StdRng::seed_from_u64(11));
        let b = takeover(&noise, 60, &mut StdRng::seed_from_u64(11));
        assert_eq!(a, b, "{m}");
    }
}

#[test]
fn the_gaussian_process_is_corrupt_draw_for_draw() {
    let spec = NoiseSpec { sigma: 0.3, p: 0.5 };
    let noise: Noise = spec.into();
    let (mut r1, mut r2) = (StdRng::seed_from_u64(9), StdRng::seed_from_u64(9));
    let mut p = noise.start(Some(3), &mut r1).unwrap();
    for t in 0..100 {
        let via_process = label(&mut p, &clean(t), Some(&[0.0; 4]), None, &mut r1);
        let direct = spec.corrupt(&clean(t), &LO, &HI, &mut r2).unwrap().action;
        assert_eq!(via_process, direct);
    }
}

#[test]
fn names_tables_and_json_round_trip() {
    for m in HumanModel::ALL {
        let noise = model(m);
        let text = noise.to_string();
        assert_eq!(text.parse::<Noise>().unwrap(), noise, "{text}");
        assert_eq!(m.name().parse::<Noise>().unwrap(), noise);
        let json = serde_json::to_string(&noise).unwrap();
        assert!(json.starts_with(&format!("{{\"model\":\"{m}\"")), "{json}");
        assert_eq!(serde_json::from_str::<Noise>(&json).unwrap(), noise);
    }
    let lag: Noise = "lag:steps=5".parse().unwrap();
    assert_eq!(lag, Noise::Human(HumanNoise::Lag(Lag { steps: 5 })));
    // Gaussian noise is written as before: a `{ sigma, p }` table.
    let g: Noise = NoiseSpec { sigma: 0.3, p: 1.0 }.into();
    assert_eq!(
        serde_json::to_string(&g).unwrap(),
        r#"{"sigma":0.3,"p":1.0}"#
    );
    assert_eq!("medium".parse::<Noise>().unwrap(), g);
    #[derive(serde::Deserialize)]
    struct C {
        n: Vec<Noise>,
    }
    let c: C = toml::from_str(
        r#"n = ["medium", 0.2, { sigma = 0.3, p = 0.5 }, "drift", { model = "slip", rate = 0.2 }, "lag:steps=2"]"#,
    )
    .unwrap();
    assert_eq!(c.n[0], g);
    assert_eq!(c.n[1], NoiseSpec { sigma: 0.2, p: 1.0 });
    assert_eq!(c.n[2], NoiseSpec { sigma: 0.3, p: 0.5 });
    assert_eq!(c.n[3], model(HumanModel::Drift));
    assert_eq!(
        c.n[4],
        Noise::Human(HumanNoise::Slip(Slip {
            rate: 0.2,
            ..Slip::default()
        }))
    );
    assert_eq!(c.n[5], Noise::Human(HumanNoise::Lag(Lag { steps: 2 })));
    assert!(toml::from_str::<C>(r#"n = [{ model = "lag", step = 2 }]"#).is_err());
    assert!(toml::from_str::<C>(r#"n = [{ model = "sneeze" }]"#).is_err());
}

#[test]
fn bad_parameters_are_structured_errors() {
    let parameter = |s: &str| match s.parse::<Noise>() {
        Err(NoiseError::Parameter { model, name, .. }) => (model, name),
        other => panic!("{s}: {other:?}"),
    };
    assert_eq!(parameter("slip:rate=1.5"), ("slip", "rate"));
    assert_eq!(parameter("slip:steps=0"), ("slip", "steps"));
    assert_eq!(parameter("lag:steps=2.5"), ("lag", "steps"));
    assert_eq!(parameter("drift:theta=0"), ("drift", "theta"));
    assert_eq!(parameter("drift:sigma=-1"), ("drift", "sigma"));
    assert_eq!(parameter("overshoot:gain=20"), ("overshoot", "gain"));
    assert_eq!(parameter("hesitation:scale=2"), ("hesitation", "scale"));
    assert_eq!(
        parameter("gripper-timing:shift=0"),
        ("gripper-timing", "shift")
    );
    assert!(matches!(
        "lag:delay=2".parse::<Noise>(),
        Err(NoiseError::UnknownParameter { model: "lag", .. })
    ));
    assert!(matches!(
        "lag:steps".parse::<Noise>(),
        Err(NoiseError::Parse(_))
    ));
    assert!(matches!(
        "sneeze".parse::<Noise>(),
        Err(NoiseError::Parse(_))
    ));
    assert_eq!(
        model(HumanModel::Lag).with_p(0.5),
        Err(NoiseError::NotGaussian("lag"))
    );
    // A config built in code is checked when the run is resolved.
    let mut c = RunConfig::new(EnvKind::Panda, Method::Thrifty);
    c.demo_noise = HumanNoise::Drift(Drift {
        sigma: f32::NAN,
        theta: 0.1,
    })
    .into();
    assert!(matches!(
        c.resolve(),
        Err(RunError::Noise {
            which: "demo",
            source: NoiseError::Parameter { name: "sigma", .. }
        })
    ));
}

#[test]
fn a_run_under_lag_records_correlated_label_errors() {
    let mut c = RunConfig::new(EnvKind::Lander, Method::Thrifty);
    c.profile = harness::run::Profile::Quick;
    c.seed = 1000;
    c.noise_semantics = NoiseSemantics::Recorded;
    c.feedback_noise = NoiseSpec { sigma: 0.3, p: 1.0 }.into();
    let gaussian = harness::run::execute(&c, &|_| {}).unwrap();
    c.feedback_noise = model(HumanModel::Lag);
    let a = harness::run::execute(&c, &|_| {}).unwrap();
    let online = a.labels.online;
    assert!(online.online_labels_seen > 0);
    // Independent Gaussian errors are uncorrelated from step to step; lag's, the expert's own
    // change over the lag, persist.
    let rho = online.error_correlation_raw.expect("label errors");
    let rho_gaussian = gaussian.labels.online.error_correlation_raw.unwrap();
    assert!(rho_gaussian.abs() < 0.1, "Gaussian: {rho_gaussian}");
    assert!(
        rho > rho_gaussian + 0.2,
        "lag {rho} vs Gaussian {rho_gaussian}"
    );
    assert!(online.corrupted > 0);
    let b = harness::run::execute(&c, &|_| {}).unwrap();
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.success_rate, b.success_rate);
}
