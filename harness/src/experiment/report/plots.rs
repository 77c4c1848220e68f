//! The report's figures (Figures 1–4 and the label-quality figure) from the loaded runs.

use super::arms::{distinct, env_label, Arm, NoiseKey};
use super::figures::{Cats, Figure, Heat, Panel, Series, Style};
use super::load::LoadedExperiment;
use super::paper;
use super::stats;
use super::tables::{self};
use crate::env::EnvKind;
use crate::experiment::plan::ExperimentKind;
use crate::run::{Method, RunResult};
fn envs_panda_first(runs: &[RunResult]) -> Vec<EnvKind> {
    let mut e = distinct(runs, |r| r.config.env);
    e.sort_by_key(|e| *e != EnvKind::Panda);
    e
}

/// The runs of online methods (ThriftyDAgger and the rest; not BC).
fn online_runs(runs: &[RunResult]) -> Vec<RunResult> {
    runs.iter()
        .filter(|r| r.config.method.is_online())
        .cloned()
        .collect()
}

fn success_summary(
    runs: &[RunResult],
    keep: impl Fn(&RunResult) -> bool,
) -> Option<stats::Summary> {
    tables::cell(runs, keep, tables::success)
}

/// A categorical panel of success for `env`: one series per arm (coloured by `color`), one
/// category per distinct `x` (sorted), the paper's values from `paper`.
fn success_panel<K: Ord + Copy>(
    runs: &[RunResult],
    env: EnvKind,
    (title, x_desc, style): (String, &str, Style),
    x: impl Fn(&RunResult) -> K,
    x_name: impl Fn(K) -> String,
    paper: impl Fn(Arm, K) -> Option<f64>,
    color: impl Fn(Arm) -> usize,
) -> Panel {
    let sub: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.env == env)
        .cloned()
        .collect();
    let cats = distinct(&sub, &x);
    let series = tables::arms(&sub)
        .into_iter()
        .map(|a| Series {
            name: a.label(),
            color: color(a),
            values: cats
                .iter()
                .map(|&k| success_summary(&sub, |r| a.matches(r) && x(r) == k))
                .collect(),
            paper: cats.iter().map(|&k| paper(a, k)).collect(),
        })
        .collect();
    Panel::Cats(Cats {
        title,
        x_desc: x_desc.into(),
        y_desc: "Success (%)".into(),
        percent: true,
        x_names: cats.into_iter().map(x_name).collect(),
        series,
        style,
    })
}

/// Short method names for a categorical axis.
fn method_axis_name(m: Method) -> &'static str {
    match m {
        Method::Bc => "BC",
        Method::Thrifty => "ThriftyDAgger",
        Method::Oracle => "Oracle",
        Method::SimilarityOnly => "CIL sim. only",
        Method::NoRequery => "CIL no requery",
        Method::Full => "CIL full",
        Method::Huber => "Huber",
        Method::SmallLoss => "Small-loss",
        Method::EnsembleWeight => "Ens. weight",
        Method::IdmRelabel => "IDM relabel",
    }
}

/// Figure 1 for one environment: methods on the x axis, one bar per rule family and noise
/// semantics (methods without a rule in the consensus slot), the paper's values as hollow markers
/// (on the paper-rule bars of the Consistency-IL variants).
fn ablation_panel(runs: &[RunResult], env: EnvKind) -> Panel {
    use crate::run::{NoiseSemantics, RuleFamily};
    let sub: Vec<RunResult> = runs
        .iter()
        .filter(|r| r.config.env == env)
        .cloned()
        .collect();
    let methods = distinct(&sub, |r| r.config.method);
    let sems = distinct(&sub, |r| Arm::of(r).semantics);
    let rules = distinct(&sub, |r| r.config.method.filter().map(|_| r.config.rule));
    let has_paper_rule = rules.contains(&Some(RuleFamily::Paper));
    let has_auto_rule = rules.contains(&Some(RuleFamily::Auto));
    let mut series = Vec::new();
    for &sem in &sems {
        for rule in [RuleFamily::Consensus, RuleFamily::Paper, RuleFamily::Auto] {
            if (rule == RuleFamily::Paper && !has_paper_rule)
                || (rule == RuleFamily::Auto && !has_auto_rule)
            {
                continue;
            }
            let arm_of = |m: Method| -> Option<Arm> {
                let a = Arm {
                    method: m,
                    rule: m.filter().map(|_| rule),
                    semantics: if m.is_online() {
                        sem
                    } else {
                        NoiseSemantics::default()
                    },
                };
                // Methods without a rule (and BC, without semantics) appear once.
                let once = (m.filter().is_some() || rule == RuleFamily::Consensus)
                    && (m.is_online() || sem == NoiseSemantics::default());
                once.then_some(a)
            };
            let sem_name = match sem {
                NoiseSemantics::Executed => "executed noise",
                NoiseSemantics::Recorded => "recorded noise",
            };
            let rule_name = match rule {
                RuleFamily::Consensus => "consensus rule (CIL)",
                RuleFamily::Paper => "paper rule (CIL)",
                RuleFamily::Auto => "auto rule (CIL)",
            };
            let paper_slot = if has_paper_rule {
                |m: Method, r: RuleFamily| {
                    (m.filter().is_some() && r == RuleFamily::Paper)
                        || (m.filter().is_none() && r == RuleFamily::Consensus)
                }
            } else {
                |_: Method, _: RuleFamily| true
            };
            series.push(Series {
                name: format!("{sem_name}, {rule_name}"),
                color: match (sem, rule) {
                    (NoiseSemantics::Executed, RuleFamily::Consensus) => 4,
                    (NoiseSemantics::Executed, RuleFamily::Paper) => 1,
                    (NoiseSemantics::Recorded, RuleFamily::Consensus) => 16,
                    (NoiseSemantics::Recorded, RuleFamily::Paper) => 13,
                    (NoiseSemantics::Executed, RuleFamily::Auto) => 2,
                    (NoiseSemantics::Recorded, RuleFamily::Auto) => 18,
                },
                values: methods
                    .iter()
                    .map(|&m| arm_of(m).and_then(|a| success_summary(&sub, |r| a.matches(r))))
                    .collect(),
                paper: methods
                    .iter()
                    .map(|&m| {
                        let a = arm_of(m)?;
                        if paper_slot(m, rule) {
                            paper::ablation(env, a)
                        } else {
                            None
                        }
                    })
                    .collect(),
            });
        }
    }
    Panel::Cats(Cats {
        title: format!("Figure 1: ablation, {}", env_label(env)),
        x_desc: "Method".into(),
        y_desc: "Success (%)".into(),
        percent: true,
        x_names: methods
            .iter()
            .map(|&m| method_axis_name(m).to_string())
            .collect(),
        series,
        style: Style::Bars,
    })
}

/// The label-quality figure of an experiment: per environment, the admitted online label error
/// of every online arm by feedback noise (ThriftyDAgger admits the raw labels; the oracle admits
/// clean ones). For a frequency experiment over the error models ([`tables::model_sweep`]) the
/// axis names the models as Figure 3 does ([`model_axis_names`]). Each arm keeps its colour of
/// the report's other figures ([`arm_colors`]).
fn label_quality_figure(e: &LoadedExperiment, prefix: &str) -> Option<Figure> {
    let online = online_runs(&e.runs);
    if online.is_empty() {
        return None;
    }
    // The experiment's own factor on the x axis: demo counts for the demo-count sweep (at one
    // feedback level), feedback noise (or error model) otherwise.
    let by_demos = e.kind == ExperimentKind::DemoCount;
    let by_model = e.kind == ExperimentKind::Frequency && tables::model_sweep(&e.runs);
    let color = arm_colors(&e.runs);
    let panels = envs_panda_first(&online)
        .into_iter()
        .map(|env| {
            let sub: Vec<RunResult> = online
                .iter()
                .filter(|r| r.config.env == env)
                .cloned()
                .collect();
            let key = |r: &RunResult| {
                if by_demos {
                    (r.config.demos, None)
                } else {
                    (0, Some(NoiseKey(r.config.feedback_noise)))
                }
            };
            let levels = distinct(&sub, key);
            let series = tables::arms(&sub)
                .into_iter()
                .map(|a| Series {
                    name: a.label(),
                    color: color(a),
                    values: levels
                        .iter()
                        .map(|&l| {
                            let v: Vec<f64> = sub
                                .iter()
                                .filter(|r| a.matches(r) && key(r) == l)
                                .filter_map(|r| r.labels.online.online_error_admitted)
                                .collect();
                            stats::summarize(&v)
                        })
                        .collect(),
                    paper: vec![],
                })
                .collect();
            let x_names = if by_model {
                let models: Vec<NoiseKey> = levels.iter().filter_map(|l| l.1).collect();
                model_axis_names(&models)
            } else {
                levels
                    .iter()
                    .map(|(demos, fb)| match fb {
                        Some(l) => l.short(),
                        None => demos.to_string(),
                    })
                    .collect()
            };
            Panel::Cats(Cats {
                title: format!(
                    "Admitted online label error, {} ({})",
                    env_label(env),
                    e.name
                ),
                x_desc: if by_demos {
                    "Bootstrap demos".into()
                } else if by_model {
                    "Feedback error model".into()
                } else {
                    "Feedback noise".into()
                },
                y_desc: "Mean ‖label − clean action‖ (admitted)".into(),
                percent: false,
                x_names,
                series,
                style: Style::Bars,
            })
        })
        .collect();
    Some(Figure {
        // `label_quality_ablation`, or `<folder>_label_quality` for a folder of another name.
        stem: if prefix.is_empty() {
            format!("label_quality_{}", e.name.replace('-', "_"))
        } else {
            format!("{prefix}label_quality")
        },
        panels,
    })
}

/// The headroom figures of an experiment with ThriftyDAgger and the oracle, one per noise
/// semantics (a panel per environment, Panda first): per cell of the headroom table, the oracle's
/// paired gain over ThriftyDAgger (the headroom) beside every other online method's, in points
/// with 95% intervals — how much of the headroom each method captures.
fn headroom_figures(e: &LoadedExperiment, prefix: &str) -> Vec<Figure> {
    let panels = tables::headroom_panels(&e.runs);
    let online = online_runs(&e.runs);
    let sems = distinct(&online, |r| Arm::of(r).semantics);
    let color = arm_colors(&e.runs);
    let x_desc = if tables::model_sweep(&e.runs) {
        "Feedback error model"
    } else {
        "Feedback noise"
    };
    let mut by_sem: Vec<(String, Vec<Panel>)> = Vec::new();
    for p in panels {
        // As the tables name them: the semantics only where it is not the one default.
        let sem = if sems.len() > 1 || p.semantics != crate::run::NoiseSemantics::default() {
            p.semantics.name().to_string()
        } else {
            String::new()
        };
        let oracle = Arm {
            method: Method::Oracle,
            rule: None,
            semantics: p.semantics,
        };
        let mut series = vec![Series {
            name: "Oracle: the headroom".into(),
            color: color(oracle),
            values: p.headroom.iter().map(|&h| points(h)).collect(),
            paper: vec![],
        }];
        for (arm, deltas) in &p.arms {
            series.push(Series {
                name: arm.label(),
                color: color(*arm),
                values: deltas.iter().map(|&d| points(d)).collect(),
                paper: vec![],
            });
        }
        let panel = Panel::Cats(Cats {
            title: if sem.is_empty() {
                format!("Headroom captured ({})", env_label(p.env))
            } else {
                format!("Headroom captured ({}, {sem} noise)", env_label(p.env))
            },
            x_desc: x_desc.into(),
            y_desc: "Δ success vs ThriftyDAgger (points)".into(),
            percent: false,
            x_names: p.rows.iter().map(|r| short_noise(r)).collect(),
            series,
            style: Style::Bars,
        });
        match by_sem.iter_mut().find(|(s, _)| *s == sem) {
            Some((_, panels)) => panels.push(panel),
            None => by_sem.push((sem, vec![panel])),
        }
    }
    by_sem
        .into_iter()
        .map(|(sem, panels)| Figure {
            // `headroom_ablation_recorded`, or `<folder>_headroom_recorded` for another name.
            stem: match (prefix.is_empty(), sem.is_empty()) {
                (true, true) => format!("headroom_{}", e.name.replace('-', "_")),
                (true, false) => format!("headroom_{}_{sem}", e.name.replace('-', "_")),
                (false, true) => format!("{prefix}headroom"),
                (false, false) => format!("{prefix}headroom_{sem}"),
            },
            panels,
        })
        .collect()
}

/// The colour of every arm of `runs` (the same in each figure of a report): a hue per method and
/// rule (consensus and auto of one method apart), by position among the arms that ran, and that
/// hue lighter for each further noise semantics the method and rule ran in.
fn arm_colors(runs: &[RunResult]) -> impl Fn(Arm) -> usize {
    const ORDER: [usize; 12] = [1, 5, 4, 3, 0, 2, 6, 9, 10, 7, 8, 11];
    let keys = distinct(runs, |r| {
        let b = Arm::of(r);
        (b.method, b.rule)
    });
    let sems = distinct(runs, |r| {
        let b = Arm::of(r);
        ((b.method, b.rule), b.semantics)
    });
    move |a: Arm| {
        let i = keys
            .iter()
            .position(|&k| k == (a.method, a.rule))
            .unwrap_or(0);
        let shift = sems
            .iter()
            .filter(|(k, _)| *k == (a.method, a.rule))
            .position(|&(_, s)| s == a.semantics)
            .unwrap_or(0);
        ORDER[i % ORDER.len()] + ORDER.len() * shift
    }
}

/// Axis names of error models (distinct keys, in order): each model's name without its parameters
/// (`slip`), in full only where two would read the same (`lag:steps=2`, `lag:steps=5`).
fn model_axis_names(models: &[NoiseKey]) -> Vec<String> {
    let short: Vec<String> = models.iter().map(|k| short_noise(&k.label())).collect();
    models
        .iter()
        .zip(&short)
        .map(|(k, s)| {
            if short.iter().filter(|t| *t == s).count() == 1 {
                s.clone()
            } else {
                k.short()
            }
        })
        .collect()
}

/// Figure 3 of a sweep over the human-like error models ([`tables::model_sweep`]), one figure per
/// noise semantics of the online arms (`<prefix>figure3_models_<semantics>`), a panel per
/// environment (Panda first): success by error model as bars with 95% intervals, one series per
/// arm of that semantics. The models have no order, so no line joins them; the axis names them
/// as [`model_axis_names`] does, the arms are coloured as [`arm_colors`] does.
fn model_figures(e: &LoadedExperiment, prefix: &str) -> Vec<Figure> {
    let online = online_runs(&e.runs);
    let color = arm_colors(&e.runs);
    let mut figures = Vec::new();
    for sem in distinct(&online, |r| Arm::of(r).semantics) {
        let panels = envs_panda_first(&online)
            .into_iter()
            .filter_map(|env| {
                let sub: Vec<RunResult> = online
                    .iter()
                    .filter(|r| r.config.env == env && Arm::of(r).semantics == sem)
                    .cloned()
                    .collect();
                if sub.is_empty() {
                    return None;
                }
                let models = distinct(&sub, |r| NoiseKey(r.config.feedback_noise));
                let names = model_axis_names(&models);
                let name = |k: NoiseKey| match models.iter().position(|&m| m == k) {
                    Some(i) => names[i].clone(),
                    None => k.short(),
                };
                Some(success_panel(
                    &sub,
                    env,
                    (
                        format!(
                            "Figure 3: success by feedback error model ({}, {} noise)",
                            env_label(env),
                            sem.name()
                        ),
                        "Feedback error model",
                        Style::Bars,
                    ),
                    |r| NoiseKey(r.config.feedback_noise),
                    name,
                    |a, k| paper::frequency(env, a, k),
                    &color,
                ))
            })
            .collect();
        figures.push(Figure {
            stem: format!("{prefix}figure3_models_{}", sem.name()),
            panels,
        });
    }
    figures
}

/// A paired difference in points (the headroom figure's unit).
fn points(s: Option<stats::Summary>) -> Option<stats::Summary> {
    s.map(|s| stats::Summary {
        mean: 100.0 * s.mean,
        lo: 100.0 * s.lo,
        hi: 100.0 * s.hi,
        ..s
    })
}

/// A row label of the headroom table cut for an axis: a human-like model's name without its
/// parameters (`slip:rate=0.07,steps=2` → `slip`), a level without its σ.
fn short_noise(label: &str) -> String {
    let head = label.split(';').next().unwrap_or(label);
    let head = head.split(':').next().unwrap_or(head);
    head.split(" (σ").next().unwrap_or(head).to_string()
}

fn trim_float(v: f32) -> String {
    let s = format!("{v}");
    s.strip_suffix(".0").map(str::to_string).unwrap_or(s)
}

/// Figures of one experiment, then its label-quality figure.
pub fn experiment_figures(e: &LoadedExperiment) -> Vec<Figure> {
    let runs = &e.runs;
    if runs.is_empty() {
        return vec![];
    }
    let arm_color = arm_colors(runs);
    let prefix = if e.name != e.kind.name() {
        format!("{}_", e.name)
    } else {
        String::new()
    };
    let envs = envs_panda_first(runs);
    let mut figures = match e.kind {
        ExperimentKind::Ablation => vec![Figure {
            stem: format!("{prefix}figure1_ablation"),
            panels: envs.iter().map(|&env| ablation_panel(runs, env)).collect(),
        }],
        ExperimentKind::NoiseGrid => {
            let mut out = Vec::new();
            for &env in &envs {
                let sub: Vec<RunResult> = runs
                    .iter()
                    .filter(|r| r.config.env == env)
                    .cloned()
                    .collect();
                let fb_all = distinct(&sub, |r| NoiseKey(r.config.feedback_noise));
                let dm = distinct(&sub, |r| NoiseKey(r.config.demo_noise));
                for a in tables::arms(&sub) {
                    // An offline arm (BC) runs at one feedback level only: draw just that column.
                    let fb = if a.method.is_online() {
                        fb_all.clone()
                    } else {
                        let mine: Vec<RunResult> =
                            sub.iter().filter(|r| a.matches(r)).cloned().collect();
                        distinct(&mine, |r| NoiseKey(r.config.feedback_noise))
                    };
                    let cells = dm
                        .iter()
                        .map(|&d| {
                            fb.iter()
                                .map(|&f| {
                                    success_summary(&sub, |r| {
                                        a.matches(r)
                                            && NoiseKey(r.config.demo_noise) == d
                                            && NoiseKey(r.config.feedback_noise) == f
                                    })
                                })
                                .collect()
                        })
                        .collect();
                    let paper = dm
                        .iter()
                        .map(|&d| {
                            fb.iter()
                                .map(|&f| paper::noise_grid_cell(env, a, d, f))
                                .collect()
                        })
                        .collect();
                    out.push(Figure {
                        stem: format!("{prefix}figure2_noise_grid_{}_{}", env.name(), a.key()),
                        panels: vec![Panel::Heat(Heat {
                            title: format!("Figure 2: {} success, {}", env_label(env), a.label()),
                            x_desc: if a.method.is_online() {
                                "Feedback noise".into()
                            } else {
                                "Feedback noise (BC takes no feedback)".into()
                            },
                            y_desc: "Demo noise".into(),
                            x_names: fb.iter().map(|k| k.short()).collect(),
                            y_names: dm.iter().map(|k| k.short()).collect(),
                            cells,
                            paper,
                        })],
                    });
                }
            }
            out
        }
        // A sweep over the human-like error models is categorical: bars, one figure per semantics.
        ExperimentKind::Frequency if tables::model_sweep(runs) => model_figures(e, &prefix),
        ExperimentKind::Frequency => vec![Figure {
            stem: format!("{prefix}figure3_frequency"),
            panels: envs
                .iter()
                .map(|&env| {
                    success_panel(
                        runs,
                        env,
                        (
                            format!("Figure 3: {}", env_label(env)),
                            "Feedback noise probability p (σ = 0.3)",
                            Style::Lines,
                        ),
                        |r| NoiseKey(r.config.feedback_noise),
                        // A clean level (σ or p = 0) is "none", not its nominal p.
                        |k| match k.0.gaussian() {
                            Some(s) if s.sigma != 0.0 && s.p != 0.0 => trim_float(s.p),
                            _ => k.short(),
                        },
                        |a, k| paper::frequency(env, a, k),
                        &arm_color,
                    )
                })
                .collect(),
        }],
        ExperimentKind::DemoCount => vec![Figure {
            stem: format!("{prefix}figure4_demo_count"),
            panels: envs
                .iter()
                .map(|&env| {
                    success_panel(
                        runs,
                        env,
                        (
                            format!("Figure 4: {}", env_label(env)),
                            "Bootstrap demonstrations",
                            Style::Lines,
                        ),
                        |r| r.config.demos,
                        |d| d.to_string(),
                        |a, d| paper::demo_count(env, a, d),
                        &arm_color,
                    )
                })
                .collect(),
        }],
    };
    figures.extend(headroom_figures(e, &prefix));
    figures.extend(label_quality_figure(e, &prefix));
    figures
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::synthetic::synthetic_result;
    use crate::run::{NoiseSemantics, RuleFamily, RunConfig};

    /// Every arm of a report gets its own colour: the consensus and auto rules of one method, and
    /// ThriftyDAgger and the oracle under recorded noise, collided in the palette this replaced.
    #[test]
    fn arms_never_share_a_colour() {
        let mut runs = Vec::new();
        for sem in [NoiseSemantics::Executed, NoiseSemantics::Recorded] {
            for (method, rule) in [
                (Method::Thrifty, RuleFamily::Consensus),
                (Method::Oracle, RuleFamily::Consensus),
                (Method::Full, RuleFamily::Consensus),
                (Method::Full, RuleFamily::Auto),
                (Method::Full, RuleFamily::Paper),
                (Method::Huber, RuleFamily::Consensus),
                (Method::SmallLoss, RuleFamily::Consensus),
                (Method::EnsembleWeight, RuleFamily::Consensus),
                (Method::IdmRelabel, RuleFamily::Consensus),
                (Method::NoRequery, RuleFamily::Paper),
                (Method::SimilarityOnly, RuleFamily::Consensus),
            ] {
                let mut c = RunConfig::new(EnvKind::Panda, method);
                c.rule = rule;
                c.noise_semantics = sem;
                runs.push(synthetic_result(&c).unwrap());
            }
        }
        runs.push(synthetic_result(&RunConfig::new(EnvKind::Panda, Method::Bc)).unwrap());
        let color = arm_colors(&runs);
        let arms: Vec<Arm> = distinct(&runs, |r| {
            let a = Arm::of(r);
            (a.method, a.rule, a.semantics)
        })
        .into_iter()
        .map(|(method, rule, semantics)| Arm {
            method,
            rule,
            semantics,
        })
        .collect();
        assert_eq!(arms.len(), 23);
        let rgb: Vec<_> = arms
            .iter()
            .map(|&a| {
                let c = super::super::figures::color(color(a));
                (c.0, c.1, c.2)
            })
            .collect();
        for i in 0..rgb.len() {
            for j in i + 1..rgb.len() {
                assert_ne!(rgb[i], rgb[j], "{:?} and {:?}", arms[i], arms[j]);
            }
        }
    }
}
