//! The alternatives to the filter (docs/method.md, "The alternatives") do what their definitions
//! say: small-loss drops exactly the stated fraction of the highest-loss labels, ensemble-weight
//! weights a label by the members that agree with it, the Huber loss pulls less towards an
//! outlier than the squared loss, an inverse-dynamics model recovers the actions of a deterministic
//! system better than noisy labels, and idm-relabel replaces only labels farther than τ from it.

use harness::env::EnvKind;
use harness::models::{EnsembleConfig, EnsemblePolicy, RowLoss};
use harness::noise::NoiseSpec;
use harness::run::alternatives::{small_loss_keep, vote_weights, InverseDynamics};
use harness::run::{execute, Method, NoiseSemantics, Profile, RunConfig, RunResult};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

#[test]
fn small_loss_drops_exactly_the_stated_fraction_of_the_highest_loss_labels() {
    let mut rng = StdRng::seed_from_u64(1);
    for n in [0usize, 1, 7, 100, 333] {
        // Losses with ties: drawn from a few values.
        let losses: Vec<f32> = (0..n)
            .map(|_| rng.random_range(0..6) as f32 * 0.5)
            .collect();
        for q in [0.0f32, 0.1, 0.25, 0.5, 0.99, 1.0] {
            let keep = small_loss_keep(&losses, q);
            let dropped: Vec<usize> = (0..n).filter(|&i| !keep[i]).collect();
            assert_eq!(
                dropped.len(),
                (f64::from(q) * n as f64).floor() as usize,
                "n {n}, q {q}"
            );
            let max_kept = (0..n)
                .filter(|&i| keep[i])
                .map(|i| losses[i])
                .fold(f32::NEG_INFINITY, f32::max);
            for &i in &dropped {
                assert!(
                    losses[i] >= max_kept,
                    "n {n} q {q}: dropped {i} below a kept label"
                );
            }
        }
    }
    // Ties go to the later label; a NaN loss counts as the highest.
    assert_eq!(
        small_loss_keep(&[1.0, 2.0, 2.0, 0.0], 0.25),
        [true, true, false, true]
    );
    assert_eq!(
        small_loss_keep(&[f32::NAN, 5.0, 1.0], 0.34),
        [false, true, true]
    );
}

#[test]
fn ensemble_weight_is_the_share_of_members_near_the_label() {
    // Three members, two labels of two dimensions; member-major actions.
    let members = [
        0.0, 0.0, /* m0 l1 */ 1.0, 1.0, //
        0.1, 0.0, /* m1 l1 */ 0.0, 0.0, //
        0.9, 0.0, /* m2 l1 */ 1.0, 0.9,
    ];
    let labels = [0.0, 0.0, 1.0, 1.0];
    let w = vote_weights(&members, &labels, 3, 2, 0.2);
    assert_eq!(w, vec![2.0 / 3.0, 2.0 / 3.0]);
    assert_eq!(vote_weights(&members, &labels, 3, 2, 10.0), vec![1.0, 1.0]);
    assert_eq!(
        vote_weights(&members, &labels, 3, 2, 0.0),
        vec![1.0 / 3.0, 1.0 / 3.0]
    );
}

/// An ensemble trained on 90 labels 0 and 10 labels 0.9 at one observation, with `rows`.
fn fit_outliers(rows: Option<RowLoss>) -> f32 {
    let config = EnsembleConfig {
        members: 2,
        hidden: 16,
        lr: 1e-2,
        batch: 50,
    };
    let mut policy =
        EnsemblePolicy::new(1, 1, &[-1.0], &[1.0], config, &mut StdRng::seed_from_u64(3)).unwrap();
    let obs = vec![0.5f32; 100];
    let labels: Vec<f32> = (0..100).map(|i| if i < 10 { 0.9 } else { 0.0 }).collect();
    let mut rng = StdRng::seed_from_u64(4);
    match rows {
        None => policy.train(&obs, &labels, 400, &mut rng).unwrap(),
        Some(r) => policy
            .train_robust(&obs, &labels, &r, 400, &mut rng)
            .unwrap(),
    };
    policy.act(&[0.5]).unwrap().0[0]
}

#[test]
fn huber_and_weights_reduce_the_pull_of_outlying_labels() {
    let squared = fit_outliers(None);
    // Weights 1 and thresholds ∞ are the squared loss, bit for bit.
    let same = fit_outliers(Some(RowLoss {
        weight: vec![1.0; 100],
        delta: vec![f32::INFINITY; 100],
    }));
    assert_eq!(same.to_bits(), squared.to_bits());
    let huber = fit_outliers(Some(RowLoss {
        weight: vec![1.0; 100],
        delta: vec![0.05; 100],
    }));
    let weighted = fit_outliers(Some(RowLoss {
        weight: (0..100).map(|i| if i < 10 { 0.0 } else { 1.0 }).collect(),
        delta: vec![f32::INFINITY; 100],
    }));
    // The squared loss fits the bootstrap resamples' mean (about 0.09); the Huber loss lies nearer
    // the majority's 0, and zero weight on the outliers ignores them.
    assert!(squared > 0.04, "squared {squared}");
    assert!(
        huber.abs() < 0.5 * squared,
        "huber {huber} vs squared {squared}"
    );
    assert!(weighted.abs() < 0.02, "weighted {weighted}");
    // Bad rows are errors, not panics.
    let mut p = EnsemblePolicy::new(
        1,
        1,
        &[-1.0],
        &[1.0],
        EnsembleConfig::default(),
        &mut StdRng::seed_from_u64(0),
    )
    .unwrap();
    let bad = RowLoss {
        weight: vec![1.0; 3],
        delta: vec![0.0; 3],
    };
    let mut rng = StdRng::seed_from_u64(0);
    assert!(p
        .train_robust(&[0.0; 3], &[0.0; 3], &bad, 1, &mut rng)
        .is_err());
    let short = RowLoss {
        weight: vec![1.0; 2],
        delta: vec![1.0; 3],
    };
    assert!(p
        .train_robust(&[0.0; 3], &[0.0; 3], &short, 1, &mut rng)
        .is_err());
}

#[test]
fn an_inverse_dynamics_model_recovers_the_action_of_a_deterministic_system() {
    // o' = o + 0.1·a (two dimensions) with a in [-1, 1]².
    let mut rng = StdRng::seed_from_u64(5);
    let mut idm = InverseDynamics::new(
        2,
        2,
        (&[-1.0, -1.0], &[1.0, 1.0]),
        EnsembleConfig::default(),
        &mut StdRng::seed_from_u64(6),
    )
    .unwrap();
    assert!(idm.predict(&[0.0, 0.0], &[0.0, 0.0]).unwrap().is_none());
    let step =
        |o: &[f32], a: &[f32]| -> Vec<f32> { o.iter().zip(a).map(|(o, a)| o + 0.1 * a).collect() };
    for _ in 0..2000 {
        let o: Vec<f32> = (0..2).map(|_| rng.random_range(-2.0..2.0)).collect();
        let a: Vec<f32> = (0..2).map(|_| rng.random_range(-0.9..0.9)).collect();
        idm.push(&o, &step(&o, &a), &a);
    }
    idm.train(1500, &mut StdRng::seed_from_u64(7)).unwrap();
    let (mut err_idm, mut err_noisy) = (0f32, 0f32);
    for _ in 0..200 {
        let o: Vec<f32> = (0..2).map(|_| rng.random_range(-2.0..2.0)).collect();
        let a: Vec<f32> = (0..2).map(|_| rng.random_range(-0.9..0.9)).collect();
        let noisy: Vec<f32> = a
            .iter()
            .map(|v| (v + rng.random_range(-0.5..0.5f32)).clamp(-1.0, 1.0))
            .collect();
        let guess = idm.predict(&o, &step(&o, &a)).unwrap().unwrap();
        err_idm += guess
            .iter()
            .zip(&a)
            .map(|(g, a)| (g - a).powi(2))
            .sum::<f32>()
            .sqrt();
        err_noisy += noisy
            .iter()
            .zip(&a)
            .map(|(g, a)| (g - a).powi(2))
            .sum::<f32>()
            .sqrt();
    }
    assert!(
        err_idm < 0.3 * err_noisy,
        "idm {err_idm} vs noisy {err_noisy}"
    );
}

fn run(method: Method, noise: NoiseSpec, semantics: NoiseSemantics) -> RunResult {
    let mut c = RunConfig::new(EnvKind::Lander, method);
    c.profile = Profile::Quick;
    c.seed = 1000;
    c.feedback_noise = noise.into();
    c.noise_semantics = semantics;
    execute(&c, &|_| {}).unwrap()
}

#[test]
fn idm_relabel_replaces_only_labels_farther_than_tau_from_the_model() {
    // The in-run gain is not pinned: measured on seed 1000 (quick, recorded σ 0.3) the relabelled
    // labels were barely better on the lander (0.331 against 0.343; its engines have dead zones)
    // and worse on Panda (1.19 against 0.48; docs/notebook/2026-12-25-human-noise.md). What is
    // pinned is the rule: with τ beyond any distance no label changes, with τ 0.2 some do.
    let noise = NoiseSpec { sigma: 0.3, p: 1.0 };
    let mut c = RunConfig::new(EnvKind::Lander, Method::IdmRelabel);
    c.profile = Profile::Quick;
    c.seed = 1000;
    c.feedback_noise = noise.into();
    c.noise_semantics = NoiseSemantics::Recorded;
    let relabelled = execute(&c, &|_| {}).unwrap();
    c.settings = harness::run::SettingOverrides::from_pairs(&["idm_relabel_tau=100"]).unwrap();
    let kept = execute(&c, &|_| {}).unwrap();
    let o = kept.labels.online;
    assert!(o.online_labels_seen > 0);
    assert_eq!(o.online_error_admitted, o.online_error_raw);
    assert_eq!(kept.labels.noisy_corrected, 0);
    let r = relabelled.labels;
    assert!(r.noisy_corrected > 0, "{r:?}");
    assert_ne!(r.online.online_error_admitted, r.online.online_error_raw);
    // The model learns from the bootstrap demos too (their executed actions are known): trained
    // on the robot's own steps alone it relabelled Panda's labels 5x worse than the noise (0.84
    // against 0.16 mean error, seed 1000, quick, recorded medium; notebook 2026-12-25), with the
    // demos 1.9x (0.32 against 0.165: the gripper command is not visible in a transition). The
    // bound sits between the two.
    let mut p = RunConfig::new(EnvKind::Panda, Method::IdmRelabel);
    p.profile = Profile::Quick;
    p.seed = 1000;
    p.noise_semantics = NoiseSemantics::Recorded;
    p.settings = harness::run::SettingOverrides::from_pairs(&["idm_relabel_tau=0"]).unwrap();
    let d = execute(&p, &|_| {}).unwrap().diagnostics.unwrap();
    assert!(
        d.online_label_error_mean < 3.0 * d.raw_online_label_error_mean,
        "relabelled {} vs raw {}",
        d.online_label_error_mean,
        d.raw_online_label_error_mean
    );
    // A threshold of another method is refused.
    let mut t = RunConfig::new(EnvKind::Lander, Method::Thrifty);
    t.settings = harness::run::SettingOverrides::from_pairs(&["idm_relabel_tau=1"]).unwrap();
    assert!(execute(&t, &|_| {}).is_err());
}

#[test]
fn small_loss_and_ensemble_weight_report_what_they_did_in_a_run() {
    let noise = NoiseSpec {
        sigma: 1.0,
        p: 0.25,
    };
    let r = run(Method::SmallLoss, noise, NoiseSemantics::Recorded);
    let w = r
        .diagnostics
        .as_ref()
        .and_then(|d| d.update_weights)
        .expect("small-loss records its last update");
    let q = r.settings.as_ref().unwrap().small_loss_fraction;
    let (clean, bad) = (w.online_labels - w.corrupted, w.corrupted);
    let kept = w.weight_clean.unwrap_or(0.0) * clean as f64
        + w.weight_corrupted.unwrap_or(0.0) * bad as f64;
    let dropped = w.online_labels as f64 - kept;
    let want = (f64::from(q) * w.online_labels as f64).floor();
    assert!(
        (dropped - want).abs() < 1e-6,
        "dropped {dropped}, want {want}"
    );
    // Gross errors have the highest losses: they are dropped far more often than clean labels.
    assert!(
        w.weight_corrupted.unwrap() < w.weight_clean.unwrap(),
        "{w:?}"
    );
    let e = run(Method::EnsembleWeight, noise, NoiseSemantics::Recorded);
    let w = e
        .diagnostics
        .as_ref()
        .and_then(|d| d.update_weights)
        .unwrap();
    assert!(
        w.weight_corrupted.unwrap() < w.weight_clean.unwrap(),
        "{w:?}"
    );
    // ThriftyDAgger records no update weights, and each method is reproducible.
    let t = run(Method::Thrifty, noise, NoiseSemantics::Recorded);
    assert!(t.diagnostics.as_ref().unwrap().update_weights.is_none());
    let again = run(Method::EnsembleWeight, noise, NoiseSemantics::Recorded);
    assert_eq!(again.labels, e.labels);
    assert_eq!(again.success_rate, e.success_rate);
    assert_eq!(again.iterations, e.iterations);
}

#[test]
fn at_thresholds_that_change_nothing_each_alternative_is_thriftydagger() {
    // Radius, δ and τ beyond any action distance: every weight 1, every Huber factor 1, no
    // relabel. The runs are then ThriftyDAgger's bit for bit (labels, every iteration, the final
    // evaluation): what the alternatives add is only their one change to the update.
    let mut c = RunConfig::new(EnvKind::Lander, Method::Thrifty);
    c.profile = Profile::Quick;
    c.seed = 1001;
    c.noise_semantics = NoiseSemantics::Recorded;
    let thrifty = execute(&c, &|_| {}).unwrap();
    for (method, setting) in [
        (Method::Huber, "huber_delta=100"),
        (Method::EnsembleWeight, "ensemble_weight_radius=100"),
        (Method::IdmRelabel, "idm_relabel_tau=100"),
        (Method::SmallLoss, "small_loss_fraction=0"),
    ] {
        let mut a = c.clone();
        a.method = method;
        a.settings = harness::run::SettingOverrides::from_pairs(&[setting]).unwrap();
        let r = execute(&a, &|_| {}).unwrap();
        assert_eq!(r.labels, thrifty.labels, "{method}");
        assert_eq!(r.iterations, thrifty.iterations, "{method}");
        assert_eq!(r.final_eval, thrifty.final_eval, "{method}");
    }
}
