//! `report` turns a folder of results into Tables 2–5 (mean, 95% bootstrap CI, n), label-quality
//! tables, Figures 1–4 (SVG and PNG) and H1–H4 verdicts; missing runs show in the coverage.

use harness::env::EnvKind;
use harness::experiment::plan::PlanManifest;
use harness::experiment::report::write_report;
use harness::experiment::synthetic::synthetic_result;
use harness::experiment::{
    config_hash, plan_jobs, run_jobs, write_manifest, ExperimentKind, ExperimentPlan, Shard, Silent,
};
use harness::run::{Method, NoiseSemantics, Profile, RuleFamily, RunConfig, RunResult};
use std::fs;
use std::path::{Path, PathBuf};

fn grid(dir: &Path) {
    for kind in ExperimentKind::ALL {
        folder(dir, &ExperimentPlan::builtin(kind).unwrap());
    }
}

/// Synthetic results of `plan` under `dir/<name>`, with its manifest. Five seeds at the paper
/// profile: a report that gives verdicts and the paper column (a smoke run holds them back:
/// smoke_reports_hold_back_verdicts.rs).
fn folder(dir: &Path, plan: &ExperimentPlan) {
    let runs = plan.runs(Some(5), Profile::Paper);
    let manifest = PlanManifest {
        experiment: plan.kind(),
        name: plan.name().into(),
        seeds: 5,
        profile: Profile::Paper,
        runs: runs.iter().map(config_hash).collect(),
    };
    write_manifest(dir, &manifest).unwrap();
    let runner = |c: &RunConfig| -> Result<RunResult, String> {
        synthetic_result(c).map_err(|e| e.to_string())
    };
    let s = run_jobs(
        &plan_jobs(dir, plan.name(), &runs),
        2,
        Shard::ALL,
        &runner,
        &Silent,
    )
    .unwrap();
    assert_eq!(s.failures(), 0);
}

fn csv(path: PathBuf) -> Vec<Vec<String>> {
    fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn column(rows: &[Vec<String>], name: &str) -> usize {
    rows[0]
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {:?}", rows[0]))
}

#[test]
fn report_writes_tables_figures_and_verdicts() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("report-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    grid(&dir);
    let out = dir.join("report");
    let summary = write_report(&dir, &out).unwrap();
    assert_eq!(summary.experiments.len(), 4);
    for (name, _, c) in &summary.experiments {
        assert!(c.is_complete(), "{name}: {c:?}");
    }

    // Table 2 (Panda): one row per arm (BC once; ThriftyDAgger, the oracle and 3 variants x 2 rules
    // under 2 semantics); the BC cell equals the mean of its three runs.
    let t2 = csv(out.join("tables/table2_ablation_panda.csv"));
    assert_eq!(t2.len(), 1 + 17);
    let (m, lo, hi, n) = (
        column(&t2, "success_pct_mean"),
        column(&t2, "success_pct_lo"),
        column(&t2, "success_pct_hi"),
        column(&t2, "success_pct_n"),
    );
    let bc = t2.iter().find(|r| r[0] == "BC").unwrap();
    let plan = ExperimentPlan::builtin(ExperimentKind::Ablation)
        .unwrap()
        .runs(Some(5), Profile::Paper);
    let result_of = |method: Method, rule: RuleFamily| -> Vec<RunResult> {
        plan.iter()
            .filter(|c| {
                c.method == method
                    && c.env == EnvKind::Panda
                    && c.rule == rule
                    && c.noise_semantics == NoiseSemantics::Executed
            })
            .map(|c| synthetic_result(c).unwrap())
            .collect()
    };
    let vals: Vec<f64> = result_of(Method::Bc, RuleFamily::Consensus)
        .iter()
        .map(|r| 100.0 * r.success_rate)
        .collect();
    let expected = vals.iter().sum::<f64>() / vals.len() as f64;
    let got: f64 = bc[m].parse().unwrap();
    assert!((got - expected).abs() < 1e-9, "{got} vs {expected}");
    assert_eq!(bc[n], "5");
    for row in &t2[1..] {
        let (m, lo, hi): (f64, f64, f64) = (
            row[m].parse().unwrap(),
            row[lo].parse().unwrap(),
            row[hi].parse().unwrap(),
        );
        assert!(lo <= m && m <= hi, "{row:?}");
    }
    // The paired difference: mean over seeds of (full − ThriftyDAgger) of the same seed.
    let full = result_of(Method::Full, RuleFamily::Consensus);
    let thrifty = result_of(Method::Thrifty, RuleFamily::Consensus);
    let mut diffs = Vec::new();
    for f in &full {
        let t = thrifty
            .iter()
            .find(|t| t.config.seed == f.config.seed)
            .unwrap();
        diffs.push(100.0 * (f.success_rate - t.success_rate));
    }
    let row = t2
        .iter()
        .find(|r| r[0] == "Consistency-IL full (consensus)")
        .unwrap();
    let delta: f64 = row[column(&t2, "delta_vs_thrifty_pts_mean")]
        .parse()
        .unwrap();
    assert!((delta - diffs.iter().sum::<f64>() / 5.0).abs() < 1e-9);
    assert_eq!(row[column(&t2, "delta_vs_thrifty_pts_n")], "5");
    let paper: f64 = row[column(&t2, "paper_success_pct_mean")].parse().unwrap();
    assert!((paper - 28.3).abs() < 1e-9, "the paper's Table 2: {paper}");
    assert_eq!(row[column(&t2, "paper_success_pct_n")], "0");

    // Table 3 (Panda): feedback levels as rows, each online cell pools 4 demo levels x 5 seeds.
    let t3 = csv(out.join("tables/table3_noise_grid_panda.csv"));
    assert_eq!(t3.len(), 1 + 4);
    for row in &t3[1..] {
        assert_eq!(row[column(&t3, "thrifty_success_pct_n")], "20");
        assert_eq!(row[column(&t3, "full_consensus_return_n")], "20");
        assert_eq!(row[column(&t3, "full_consensus_delta_pts_n")], "20");
    }
    // Table 4: the four probabilities, per semantics; Table 5: three methods, the paper's three
    // rows and the paired difference of full, by four demo counts.
    for sem in ["executed", "recorded"] {
        let t4 = csv(out.join(format!("tables/table4_frequency_panda_{sem}.csv")));
        assert_eq!(t4.len(), 1 + 4, "{sem}");
    }
    let t5 = csv(out.join("tables/table5_demo_count_panda_success.csv"));
    assert_eq!(t5.len(), 1 + 3 + 3 + 1);
    assert_eq!(t5[0].len(), 1 + 4 * 4);
    // Label quality: one row per env x online arm x feedback level.
    assert_eq!(
        csv(out.join("tables/label_quality_ablation.csv")).len(),
        1 + 2 * 16
    );
    // Headroom (the ablation has ThriftyDAgger and the oracle): one row (its one cell) per
    // environment and semantics; the headroom is the mean paired oracle − ThriftyDAgger success,
    // and a shown share is the method's mean paired difference over it.
    let runs_csv = csv(out.join("runs.csv"));
    let field = |name: &str| column(&runs_csv, name);
    let (ex, en, me, ru, se, sd, su) = (
        field("experiment"),
        field("env"),
        field("method"),
        field("rule"),
        field("noise_semantics"),
        field("seed"),
        field("success_rate"),
    );
    for sem in ["executed", "recorded"] {
        let h = csv(out.join(format!("tables/headroom_ablation_panda_{sem}.csv")));
        assert_eq!(h.len(), 1 + 1, "{sem}");
        let success_of = |method: &str, rule: &str| -> Vec<(String, f64)> {
            let mut v: Vec<(String, f64)> = runs_csv[1..]
                .iter()
                .filter(|r| {
                    r[ex] == "ablation"
                        && r[en] == "panda"
                        && r[me] == method
                        && r[se] == sem
                        && (rule.is_empty() || r[ru] == rule)
                })
                .map(|r| (r[sd].clone(), r[su].parse::<f64>().unwrap()))
                .collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        };
        let paired_mean = |a: &[(String, f64)], b: &[(String, f64)]| -> f64 {
            assert_eq!(a.len(), 5, "{sem}: one run per seed");
            let d: Vec<f64> = a
                .iter()
                .zip(b)
                .map(|(x, y)| {
                    assert_eq!(x.0, y.0);
                    100.0 * (x.1 - y.1)
                })
                .collect();
            d.iter().sum::<f64>() / d.len() as f64
        };
        let thrifty = success_of("thrifty", "");
        let head = paired_mean(&success_of("oracle", ""), &thrifty);
        let got: f64 = h[1][column(&h, "headroom_pts_mean")].parse().unwrap();
        assert!((got - head).abs() < 1e-9, "{sem}: headroom {got} vs {head}");
        let full = paired_mean(&success_of("full", "consensus"), &thrifty);
        let key = if sem == "recorded" {
            "full_consensus_recorded"
        } else {
            "full_consensus"
        };
        let d: f64 = h[1][column(&h, &format!("{key}_delta_pts_mean"))]
            .parse()
            .unwrap();
        assert!((d - full).abs() < 1e-9, "{sem}: Δ {d} vs {full}");
        let share = &h[1][column(&h, &format!("{key}_share_of_headroom_pct_mean"))];
        let lo: f64 = h[1][column(&h, "headroom_pts_lo")].parse().unwrap();
        if lo > 0.0 {
            let share: f64 = share.parse().unwrap();
            assert!(
                (share - 100.0 * full / head).abs() < 1e-6,
                "{sem}: share {share}"
            );
        } else {
            assert!(share.is_empty(), "{sem}: a share without headroom: {share}");
        }
    }

    // Long format: one line per non-empty cell.
    let long = csv(out.join("tables/long/table2_ablation_panda.csv"));
    assert_eq!(long[0], ["table", "row", "column", "mean", "lo", "hi", "n"]);
    assert!(long.len() > 17 * 5);
    // runs.csv: one row per run of every experiment.
    let runs = csv(out.join("runs.csv"));
    assert_eq!(runs[0], harness::experiment::report::RUNS_CSV_COLUMNS);
    let total: usize = summary.experiments.iter().map(|(_, _, c)| c.found).sum();
    assert_eq!(runs.len(), 1 + total);
    assert!(runs[1..].iter().all(|r| r.len() == runs[0].len()));

    for stem in [
        "figure1_ablation",
        "figure2_noise_grid_panda_full_consensus",
        "figure2_noise_grid_panda_thrifty",
        "figure3_frequency",
        "figure4_demo_count",
        "figure2_noise_grid_lander_full_consensus",
        "label_quality_ablation",
        "label_quality_frequency",
        "headroom_ablation_executed",
        "headroom_ablation_recorded",
    ] {
        for ext in ["svg", "png"] {
            let p = out.join(format!("figures/{stem}.{ext}"));
            assert!(
                fs::metadata(&p).map(|m| m.len() > 1000).unwrap_or(false),
                "{}",
                p.display()
            );
        }
    }
    let png = fs::read(out.join("figures/figure1_ablation.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    let md = fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "Table 2",
        "Table 3 (Panda)",
        "Table 4 (Panda, executed noise)",
        "Table 5 (Panda)",
        "Label quality",
        "### H1",
        "### H2",
        "### H3",
        "### H4",
        "(n=5)",
        "![figure1_ablation](figures/figure1_ablation.png)",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle}");
    }
    let verdicts: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("hypotheses.json")).unwrap()).unwrap();
    let verdicts = verdicts.as_array().unwrap();
    assert_eq!(verdicts.len(), 4);
    for v in verdicts {
        assert_eq!(v["env"], "panda");
        assert!(!v["comparisons"].as_array().unwrap().is_empty(), "{v}");
    }

    // Same results, same report.
    let again = dir.join("report2");
    write_report(&dir, &again).unwrap();
    assert_eq!(
        md.replace("report/", ""),
        fs::read_to_string(again.join("report.md"))
            .unwrap()
            .replace("report2/", "")
    );

    // A missing run shows in the coverage.
    let victim = fs::read_dir(dir.join("frequency"))
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| e.file_name() != "plan.json")
        .unwrap();
    fs::remove_file(victim.path()).unwrap();
    let s = write_report(&dir, &dir.join("report3")).unwrap();
    let (_, _, c) = s
        .experiments
        .iter()
        .find(|(n, _, _)| n == "frequency")
        .unwrap();
    assert_eq!((c.planned, c.found, c.missing), (Some(160), 159, 1));
    assert!(!c.is_complete());
    let _ = fs::remove_dir_all(&dir);
}

/// The model sweep's x-axis names are its models by name; the two lag models, which would read
/// the same, in full.
fn assert_model_names(svg: &str, what: &str) {
    for name in [
        "slip",
        "gripper-timing",
        "lag:steps=2",
        "lag:steps=5",
        "mix",
    ] {
        let text = format!("\n{name}\n</text>");
        assert!(svg.contains(&text), "{what}: no axis name {name}");
    }
}

/// The fill colours of an SVG's rectangles (bars and legend boxes) but the white background.
fn bar_fills(svg: &str) -> std::collections::BTreeSet<&str> {
    svg.split("<rect")
        .skip(1)
        .filter_map(|r| r.split("fill=\"").nth(1)?.split('"').next())
        .filter(|c| !c.eq_ignore_ascii_case("#FFFFFF"))
        .collect()
}

#[test]
fn a_sweep_over_error_models_is_drawn_as_bars_per_semantics() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("models-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let plan = ExperimentPlan::from_toml(
        r#"
experiment = "frequency"
name = "models"

[[grid]]
envs = ["panda"]
methods = ["thrifty", "full", "oracle"]
demos = [10]
demo_noise = ["medium"]
feedback_noise = ["slip", "gripper-timing", "lag", { model = "lag", steps = 5 }, "mix"]
noise_semantics = ["executed", "recorded"]

# The lander has no gripper.
[[grid]]
envs = ["lander"]
methods = ["thrifty", "full", "oracle"]
demos = [10]
demo_noise = ["medium"]
feedback_noise = ["slip", "lag", "mix"]
noise_semantics = ["executed", "recorded"]
"#,
    )
    .unwrap();
    folder(&dir, &plan);
    let out = dir.join("report");
    write_report(&dir, &out).unwrap();

    // runs.csv stays rectangular: a model's comma-separated parameters are quoted.
    let csv = fs::read_to_string(out.join("runs.csv")).unwrap();
    let widths: Vec<usize> = csv.lines().map(csv_width).collect();
    assert!(widths.iter().all(|&w| w == widths[0]), "{widths:?}");
    assert!(csv.contains("\"slip:rate="), "the slip model quoted");

    // One bar figure per semantics instead of the probability sweep's line figure.
    let figures = out.join("figures");
    assert!(!figures.join("models_figure3_frequency.svg").exists());
    assert!(!figures.join("models_figure3_frequency.png").exists());
    for sem in ["executed", "recorded"] {
        for ext in ["svg", "png"] {
            let p = figures.join(format!("models_figure3_models_{sem}.{ext}"));
            assert!(
                fs::metadata(&p).map(|m| m.len() > 1000).unwrap_or(false),
                "{}",
                p.display()
            );
        }
        let svg =
            fs::read_to_string(figures.join(format!("models_figure3_models_{sem}.svg"))).unwrap();
        if harness::experiment::report::figures::font().is_some() {
            assert!(svg.contains("Feedback error model"), "{sem}: the x label");
            assert!(svg.contains(&format!(
                "Figure 3: success by feedback error model (Panda, {sem} noise)"
            )));
            assert_model_names(&svg, sem);
            assert!(!svg.contains("probability"), "{sem}");
        }
        // Bars, one colour per arm (3 arms; white is the background): no two arms share one.
        let fills = bar_fills(&svg);
        assert_eq!(fills.len(), 3, "{sem}: {fills:?}");
    }
    // The label-quality figure (both semantics in one panel per environment): the models by the
    // same names, and six arms in six colours (the recorded ones lighter, none shared).
    let svg = fs::read_to_string(figures.join("models_label_quality.svg")).unwrap();
    if harness::experiment::report::figures::font().is_some() {
        assert!(
            svg.contains("Feedback error model"),
            "label quality: the x label"
        );
        assert!(
            !svg.contains("Feedback noise"),
            "label quality: the x label"
        );
        assert_model_names(&svg, "label quality");
        // No full parameter lists on the axis (only the lag models, which need them).
        assert!(!svg.contains("slip:"), "label quality: slip in full");
    }
    let fills = bar_fills(&svg);
    assert_eq!(fills.len(), 6, "label quality: {fills:?}");
    let md = fs::read_to_string(out.join("report.md")).unwrap();
    // Table 4's rows are headed by error model, not by noise level.
    let headers: Vec<&str> = md
        .lines()
        .filter(|l| l.contains("| ThriftyDAgger"))
        .collect();
    assert_eq!(
        headers.len(),
        4,
        "one Table 4 per environment and semantics"
    );
    for line in headers {
        assert!(line.starts_with("| Feedback error model |"), "{line}");
    }
    let csv =
        fs::read_to_string(out.join("tables/models_table4_frequency_panda_executed.csv")).unwrap();
    assert!(csv.starts_with("Feedback error model,"), "{}", &csv[..60]);
    for sem in ["executed", "recorded"] {
        for env in ["Panda", "Lunar"] {
            let title =
                format!("[models] Table 4 ({env}, {sem} noise): success by feedback error model");
            assert!(md.contains(&title), "report.md lacks {title}");
        }
    }
    assert!(!md.contains("probability sweep"));
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn without_a_font_figures_are_still_written_and_the_report_says_so() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("nofont-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let bin = env!("CARGO_BIN_EXE_consistency-il");
    let run = std::process::Command::new(bin)
        .args([
            "reproduce",
            "demo-count",
            "--seeds",
            "1",
            "--profile",
            "quick",
            "--out",
        ])
        .arg(&dir)
        .args(["--learner", "synthetic", "--synthetic-sleep-ms", "0"])
        .output()
        .unwrap();
    assert!(run.status.success());
    let rep = std::process::Command::new(bin)
        .arg("report")
        .arg(&dir)
        .arg("--allow-synthetic")
        .env("CONSISTENCY_IL_FONT", "none")
        .output()
        .unwrap();
    assert!(
        rep.status.success(),
        "{}",
        String::from_utf8_lossy(&rep.stderr)
    );
    assert!(String::from_utf8_lossy(&rep.stderr).contains("no TrueType font found"));
    for ext in ["svg", "png"] {
        let p = dir.join(format!("report/figures/figure4_demo_count.{ext}"));
        assert!(
            fs::metadata(&p).map(|m| m.len() > 500).unwrap_or(false),
            "{}",
            p.display()
        );
    }
    let svg = fs::read_to_string(dir.join("report/figures/figure4_demo_count.svg")).unwrap();
    assert!(!svg.contains("<text"), "no text without a font");
    assert!(
        svg.contains("<polyline") || svg.contains("<path") || svg.contains("<line"),
        "the data is drawn"
    );
    assert!(fs::read_to_string(dir.join("report/report.md"))
        .unwrap()
        .contains("no TrueType font found"));
    let _ = fs::remove_dir_all(&dir);
}

/// The number of fields of a CSV line, quotes respected.
fn csv_width(line: &str) -> usize {
    let (mut fields, mut quoted) = (1, false);
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => fields += 1,
            _ => {}
        }
    }
    fields
}
