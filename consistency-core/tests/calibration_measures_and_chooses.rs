//! `calibrate` on a toy task with a scripted expert: the report's numbers follow from the noise
//! it injected, the choice obeys its rule, the same seed gives the same report, and bad input is
//! a structured error.

use consistency_core::calibrate::{
    calibrate, ActionBounds, Calibration, CalibrationConfig, CalibrationGrid, InjectedNoise,
};
use consistency_core::{ContextEncoder, Episode, Error};

/// A point mass on a line driven to 0 by a saturating controller; actions in [-2, 2] (so the
/// scaling to [-1, 1] matters). State (x, v), context the state.
fn episodes(n: usize) -> Vec<Episode> {
    (0..n)
        .map(|e| {
            let mut x = -1.5 + 3.0 * ((e * 37 % n) as f32 + 0.5) / n as f32;
            let mut v = 0.0f32;
            let (mut states, mut actions) = (Vec::new(), Vec::new());
            for _ in 0..40 {
                let a = (-3.0 * x - 2.0 * v).clamp(-2.0, 2.0);
                states.extend([x, v]);
                actions.push(a);
                v += 0.1 * a;
                x += 0.1 * v;
            }
            Episode::demonstration(e as u64, states, 2, actions, 1, vec![0.0; 40]).unwrap()
        })
        .collect()
}

fn bounds() -> ActionBounds {
    ActionBounds::new(vec![-2.0], vec![2.0]).unwrap()
}

fn run(noise: InjectedNoise, seed: u64) -> Calibration {
    let config = CalibrationConfig {
        noise,
        seed,
        segment_len: 5,
        ..CalibrationConfig::default()
    };
    calibrate(
        &episodes(24),
        &bounds(),
        &ContextEncoder::new(2, 1.4).unwrap(),
        &config,
    )
    .unwrap()
}

#[test]
fn gross_errors_are_found_and_the_choice_follows_its_rule() {
    let report = run(
        InjectedNoise::Gross {
            sigma: 1.0,
            fraction: 0.2,
        },
        1000,
    );
    assert_eq!((report.memory_episodes, report.filtered_episodes), (12, 12));
    assert_eq!(report.labels, 12 * 40);
    // About a fifth of the labels are hit, most of them by more than δ.
    let corrupted = report.corrupted as f64 / report.labels as f64;
    assert!((0.1..0.3).contains(&corrupted), "{corrupted}");
    assert!(report.ceiling < 0.2 * report.raw_error, "{report:?}");
    // The base config is row 0; every row's config is a distinct setting.
    assert_eq!(report.rows[0].config, CalibrationConfig::default().base);
    for (i, r) in report.rows.iter().enumerate() {
        assert!(report.rows[..i].iter().all(|q| q.config != r.config));
        assert!(r.altered_corrupted <= r.altered);
    }
    // The choice: within the limit, and no row within it has a lower admitted error.
    let best = report.chosen_row();
    assert!(report.within_limit && best.within(0.01));
    let e = best.admitted_error.unwrap();
    assert!(report
        .rows
        .iter()
        .filter(|r| r.within(0.01))
        .all(|r| r.admitted_error.is_none_or(|x| x >= e)));
    // And it helps here: the corrupted labels are the ones altered.
    println!(
        "chosen {:?}: precision {:?} recall {:?} admitted/raw {:?} clean altered {:?}",
        best.config, best.precision, best.recall, best.admitted_over_raw, best.clean_altered
    );
    assert!(best.precision.unwrap() >= 0.8, "{best:?}");
    assert!(best.admitted_over_raw.unwrap() <= 0.7, "{best:?}");
}

#[test]
fn same_seed_same_report_other_seed_other_noise() {
    let noise = InjectedNoise::Gaussian { sigma: 0.2 };
    let grid = |r: Calibration| (r.raw_error, r.rows, r.chosen);
    assert_eq!(grid(run(noise, 7)), grid(run(noise, 7)));
    assert_ne!(run(noise, 7).raw_error, run(noise, 8).raw_error);
}

#[test]
fn gaussian_noise_on_every_label_keeps_clean_labels() {
    let report = run(InjectedNoise::Gaussian { sigma: 0.2 }, 1001);
    // σ 0.2 per label: mean |N(0, 0.2)| = 0.16 (clipping lowers it a little).
    assert!(
        (0.12..0.18).contains(&report.raw_error),
        "{}",
        report.raw_error
    );
    let best = report.chosen_row();
    assert!(best.within(0.01), "{best:?}");
    assert!(best.admitted_error.unwrap() <= report.raw_error * 1.02);
}

#[test]
fn bounds_scale_and_unscale() {
    let b = ActionBounds::new(vec![-2.0, 0.0], vec![2.0, 10.0]).unwrap();
    assert_eq!(
        b.scale(&[-2.0, 0.0, 2.0, 10.0, 0.0, 5.0]).unwrap(),
        vec![-1.0, -1.0, 1.0, 1.0, 0.0, 0.0]
    );
    assert_eq!(b.unscale(&[0.5, 0.5]).unwrap(), vec![1.0, 7.5]);
    assert!(matches!(
        b.scale(&[0.0; 3]),
        Err(Error::LengthMismatch { got: 3, .. })
    ));
}

#[test]
fn bad_input_is_a_structured_error() {
    let enc = ContextEncoder::new(2, 1.4).unwrap();
    let cfg = CalibrationConfig::default();
    let eps = episodes(4);
    let err = |r: Result<Calibration, Error>| r.unwrap_err();
    assert!(matches!(
        ActionBounds::new(vec![1.0], vec![1.0]),
        Err(Error::InvalidConfig {
            field: "action_bounds",
            ..
        })
    ));
    assert!(matches!(
        ActionBounds::new(vec![0.0], vec![1.0, 2.0]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        err(calibrate(&[], &bounds(), &enc, &cfg)),
        Error::Empty { .. }
    ));
    assert!(matches!(
        err(calibrate(&eps[..1], &bounds(), &enc, &cfg)),
        Error::InvalidConfig {
            field: "episodes",
            ..
        }
    ));
    assert!(matches!(
        err(calibrate(&eps, &ActionBounds::unit(2).unwrap(), &enc, &cfg)),
        Error::DimensionMismatch {
            what: "action bounds",
            expected: 1,
            got: 2
        }
    ));
    // The controller saturates at ±2: [-1, 1] bounds leave the first such action out.
    let e = err(calibrate(&eps, &ActionBounds::unit(1).unwrap(), &enc, &cfg));
    assert!(
        matches!(e, Error::ActionOutOfBounds { dim: 0, .. }),
        "{e:?}"
    );
    assert!(e.to_string().contains("outside the bounds [-1, 1]"), "{e}");
    for (bad, field) in [
        (
            CalibrationConfig {
                noise: InjectedNoise::Gaussian { sigma: f32::NAN },
                ..cfg.clone()
            },
            "noise.sigma",
        ),
        (
            CalibrationConfig {
                noise: InjectedNoise::Gross {
                    sigma: 1.0,
                    fraction: 0.0,
                },
                ..cfg.clone()
            },
            "noise.fraction",
        ),
        (
            CalibrationConfig {
                memory_share: 1.0,
                ..cfg.clone()
            },
            "memory_share",
        ),
        (
            CalibrationConfig {
                segment_len: 0,
                ..cfg.clone()
            },
            "segment_len",
        ),
        (
            CalibrationConfig {
                grid: CalibrationGrid {
                    radii: vec![-1.0],
                    ..CalibrationGrid::default()
                },
                ..cfg.clone()
            },
            "radius",
        ),
    ] {
        let e = err(calibrate(&eps, &bounds(), &enc, &bad));
        assert!(
            matches!(e, Error::InvalidConfig { field: f, .. } if f == field),
            "{field}: {e:?}"
        );
    }
}

#[cfg(feature = "serde")]
#[test]
fn the_report_round_trips_through_json() {
    let report = run(InjectedNoise::Gaussian { sigma: 0.2 }, 3);
    let json = serde_json::to_string(&report).unwrap();
    let back: Calibration = serde_json::from_str(&json).unwrap();
    // Floats may differ in the last bit through JSON text (serde_json's default parser).
    let close = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => (a - b).abs() <= 1e-12 * a.abs().max(1.0),
        (a, b) => a == b,
    };
    assert!(close(Some(back.raw_error), Some(report.raw_error)));
    assert_eq!(
        (back.chosen, back.labels, back.noise),
        (report.chosen, report.labels, report.noise)
    );
    for (b, r) in back.rows.iter().zip(&report.rows) {
        assert_eq!(
            (b.config, b.altered, b.admitted),
            (r.config, r.altered, r.admitted)
        );
        assert!(close(b.admitted_error, r.admitted_error) && close(b.precision, r.precision));
    }
    assert_eq!(back.rows.len(), report.rows.len());
}
