//! `--shard I/N` splits a plan into disjoint slices whose union is the plan, whatever N; shards
//! sharing one folder produce every result exactly once.

mod support;

use harness::experiment::synthetic::synthetic_result;
use harness::experiment::{
    config_hash, plan_jobs, run_jobs, ExperimentKind, ExperimentPlan, Shard, ShardError, Silent,
};
use harness::run::{Profile, RunConfig, RunResult};
use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn files(dir: &Path) -> BTreeSet<String> {
    fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".json") && !n.starts_with('.') && n != "plan.json")
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn shards_are_disjoint_and_cover_the_plan() {
    let plan = ExperimentPlan::builtin(ExperimentKind::Ablation).unwrap();
    let runs = plan.runs(Some(2), Profile::Quick);
    assert_eq!(runs.len(), 68);
    let all: BTreeSet<String> = runs.iter().map(config_hash).collect();
    for n in [1usize, 2, 3, 7, 25] {
        let dir = scratch(&format!("shards{n}"));
        let jobs = plan_jobs(&dir, "ablation", &runs);
        let mut seen: Vec<BTreeSet<String>> = Vec::new();
        for i in 0..n {
            let executed = Mutex::new(Vec::new());
            let runner = |c: &RunConfig| -> Result<RunResult, String> {
                executed.lock().unwrap().push(config_hash(c));
                synthetic_result(c).map_err(|e| e.to_string())
            };
            let summary = run_jobs(&jobs, 3, Shard::new(i, n).unwrap(), &runner, &Silent).unwrap();
            let executed = executed.into_inner().unwrap();
            let set: BTreeSet<String> = executed.iter().cloned().collect();
            assert_eq!(
                set.len(),
                executed.len(),
                "a run executed twice in one shard"
            );
            let expected = (0..runs.len()).filter(|p| p % n == i).count();
            assert_eq!(set.len(), expected);
            assert_eq!(summary.failures(), 0);
            for other in &seen {
                assert!(other.is_disjoint(&set), "shards {n}: overlap");
            }
            seen.push(set);
        }
        let union: BTreeSet<String> = seen.into_iter().flatten().collect();
        assert_eq!(union, all);
        let on_disk: BTreeSet<String> = files(&dir.join("ablation"))
            .into_iter()
            .map(|f| f.replace(".json", ""))
            .collect();
        assert_eq!(on_disk, all);
        // Rerunning any shard finds everything done.
        let runner = |_: &RunConfig| -> Result<RunResult, String> { Err("must not run".into()) };
        let again = run_jobs(&jobs, 2, Shard::new(0, n).unwrap(), &runner, &Silent).unwrap();
        assert_eq!(again.failures(), 0);
        assert_eq!(again.groups[0].finished, 0);
        let _ = fs::remove_dir_all(&dir);
    }
}

#[test]
fn shard_syntax_is_checked() {
    assert_eq!("2/5".parse::<Shard>(), Ok(Shard { index: 2, count: 5 }));
    assert_eq!(
        "5/5".parse::<Shard>(),
        Err(ShardError::IndexOutOfRange { index: 5, count: 5 })
    );
    assert_eq!("0/0".parse::<Shard>(), Err(ShardError::ZeroCount));
    assert!(matches!("3".parse::<Shard>(), Err(ShardError::Syntax(_))));
    assert!(matches!("a/2".parse::<Shard>(), Err(ShardError::Syntax(_))));
    assert!(matches!(
        "-1/2".parse::<Shard>(),
        Err(ShardError::Syntax(_))
    ));
}

#[test]
fn binary_shards_into_one_folder_give_a_complete_report() {
    let dir = scratch("binshards");
    let bin = env!("CARGO_BIN_EXE_consistency-il");
    for shard in ["0/3", "1/3", "2/3"] {
        let st = Command::new(bin)
            .args([
                "reproduce",
                "frequency",
                "--seeds",
                "2",
                "--profile",
                "quick",
                "--jobs",
                "2",
                "--shard",
                shard,
                "--out",
            ])
            .arg(dir.join("out"))
            .args(["--learner", "synthetic", "--synthetic-sleep-ms", "0"])
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let text = String::from_utf8_lossy(&st.stdout);
        assert!(
            text.contains("0 already done (skipped)"),
            "shard {shard} repeated or skipped work: {text}"
        );
    }
    let text = support::report_complete(&dir.join("out"));
    assert!(
        text.contains("planned 64, found 64, missing 0, unplanned 0, duplicates 0"),
        "{text}"
    );
    let _ = fs::remove_dir_all(&dir);
}
