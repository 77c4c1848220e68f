//! Bad run configurations are clear errors, not panics or silent defaults.

use harness::env::EnvKind;
use harness::noise::{NoiseError, NoiseSpec};
use harness::run::{Method, RunConfig, RunError, SettingOverrides, PANDA_NOISE_SCALE};

#[test]
fn unknown_method_is_rejected_by_name_and_by_json() {
    let err = "dagger".parse::<Method>().unwrap_err();
    assert!(
        err.to_string().contains("unknown method \"dagger\""),
        "{err}"
    );
    let mut json = serde_json::to_value(RunConfig::new(EnvKind::Lander, Method::Full)).unwrap();
    json["method"] = serde_json::Value::String("dagger".into());
    let err = serde_json::from_value::<RunConfig>(json).unwrap_err();
    assert!(err.to_string().contains("dagger"), "{err}");
}

#[test]
fn negative_sigma_is_rejected() {
    assert!(matches!(
        "-0.5".parse::<NoiseSpec>(),
        Err(NoiseError::Sigma(_))
    ));
    let mut c = RunConfig::new(EnvKind::Lander, Method::Thrifty);
    c.feedback_noise = NoiseSpec {
        sigma: -0.5,
        p: 1.0,
    }
    .into();
    let err = c.resolve().unwrap_err();
    assert!(
        matches!(
            err,
            RunError::Noise {
                which: "feedback",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("sigma"), "{err}");
    c.feedback_noise = NoiseSpec::CLEAN.into();
    c.demo_noise = NoiseSpec { sigma: 0.1, p: 2.0 }.into();
    assert!(matches!(
        c.resolve(),
        Err(RunError::Noise { which: "demo", .. })
    ));
}

#[test]
fn zero_demos_for_an_online_method_is_rejected() {
    for method in [
        Method::Thrifty,
        Method::SimilarityOnly,
        Method::NoRequery,
        Method::Full,
    ] {
        let mut c = RunConfig::new(EnvKind::Panda, method);
        c.demos = 0;
        let err = c.resolve().unwrap_err();
        assert!(matches!(err, RunError::Config(_)), "{err}");
        assert!(
            err.to_string().contains("at least one bootstrap demo"),
            "{err}"
        );
    }
}

#[test]
fn out_of_range_overrides_are_rejected() {
    let mut c = RunConfig::new(EnvKind::Lander, Method::Full);
    for o in [
        "segment_len=0",
        "target_rate=1.5",
        "rule.tau_sim=2.0",
        "rule.k=0",
    ] {
        c.settings = SettingOverrides::from_pairs(&[o]).unwrap();
        assert!(
            matches!(c.resolve(), Err(RunError::Config(_))),
            "{o:?} accepted"
        );
    }
    c.settings = SettingOverrides::from_pairs(&["iteratons=3"]).unwrap();
    let unknown = c.resolve().unwrap_err();
    assert!(unknown.to_string().contains("iteratons"), "{unknown}");
    let unknown = serde_json::from_str::<RunConfig>(
        r#"{"env":"lander","method":"full","demos":1,"demo_noise":"none","feedback_noise":"none","requery":"proposal","profile":"quick","seed":0,"setings":{}}"#,
    )
    .unwrap_err();
    assert!(unknown.to_string().contains("setings"), "{unknown}");
}

#[test]
fn noise_scales_and_the_panda_approach_are_checked_against_the_environment() {
    let resolve = |env, pairs: &[&str]| {
        let mut c = RunConfig::new(env, Method::Thrifty);
        c.settings = SettingOverrides::from_pairs(pairs).unwrap();
        c.resolve().map(|r| r.settings().clone())
    };
    // One scale per action dimension, finite and >= 0.
    let ok = resolve(EnvKind::Panda, &["noise_scale=[0.4, 0.4, 0.5, 1.0]"]).unwrap();
    assert_eq!(ok.noise_scale, vec![0.4, 0.4, 0.5, 1.0]);
    for (env, bad, says) in [
        (
            EnvKind::Panda,
            "noise_scale=[0.4, 0.4]",
            "4 action dimensions",
        ),
        (
            EnvKind::Lander,
            "noise_scale=[1, 1, 1, 1]",
            "2 action dimensions",
        ),
        (EnvKind::Lander, "noise_scale=[1, -1]", "finite and >= 0"),
        (
            EnvKind::Lander,
            "panda_approach=\"funnel\"",
            "no Panda expert",
        ),
    ] {
        let err = resolve(env, &[bad]).unwrap_err().to_string();
        assert!(err.contains(says), "{bad}: {err}");
    }
    assert!(resolve(EnvKind::Panda, &["panda_approach=\"fennel\""]).is_err());
    let funnel = resolve(EnvKind::Panda, &["panda_approach=\"funnel\""]).unwrap();
    assert_eq!(funnel.panda_approach.name(), "funnel");
    // Panda's default scale is 1/3 on every dimension, and a result says so; the lander's is 1
    // (empty), which a result leaves out, as it leaves out the default approach (lander results
    // made before the setting keep their bytes).
    let panda = resolve(EnvKind::Panda, &[]).unwrap();
    assert_eq!(panda.noise_scale, vec![PANDA_NOISE_SCALE; 4]);
    let json = serde_json::to_string(&panda).unwrap();
    assert!(
        json.contains("\"noise_scale\"") && !json.contains("panda_approach"),
        "{json}"
    );
    let lander = resolve(EnvKind::Lander, &[]).unwrap();
    assert!(lander.noise_scale.is_empty());
    let json = serde_json::to_string(&lander).unwrap();
    assert!(
        !json.contains("noise_scale") && !json.contains("panda_approach"),
        "{json}"
    );
    // The v3.2 regime is one setting away.
    let v32 = resolve(EnvKind::Panda, &["noise_scale=[1, 1, 1, 1]"]).unwrap();
    assert_eq!(v32.noise_scale, vec![1.0; 4]);
}

#[test]
fn the_run_command_reports_bad_arguments_clearly() {
    let bin = env!("CARGO_BIN_EXE_consistency-il");
    for (args, expected) in [
        (&["--method", "dagger"][..], "unknown method \"dagger\""),
        (
            &["--method", "thrifty", "--feedback-noise", "-0.5"][..],
            "sigma must be finite and >= 0",
        ),
        (
            &["--method", "full", "--demos", "0"][..],
            "at least one bootstrap demo",
        ),
        (
            &["--method", "full", "--set", "iteratons=2"][..],
            "iteratons",
        ),
    ] {
        let out = std::process::Command::new(bin)
            .args(["run", "--env", "lander"])
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
}
