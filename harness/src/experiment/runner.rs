//! The resumable, shardable, parallel runner.
//!
//! Every run has its own result file `<out>/<experiment>/<hash>.json`, `<hash>` being
//! [`config_hash`] of its [`RunConfig`]. A result is written to a hidden temporary file in the same
//! folder, flushed to disk and renamed into place, so the file either does not exist or holds a
//! complete result: a grid killed at any moment (even with `kill -9`) and restarted skips every
//! finished run and repeats none. Leftover `.*.tmp` files of killed runs are ignored (they are not
//! deleted, because another machine sharing the folder may still be writing its own).
//!
//! The runner knows nothing about learning: it is given a closure from [`RunConfig`] to
//! [`RunResult`].

use super::plan::PlanManifest;
use crate::run::{RunConfig, RunResult};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::fmt;
use std::fs;
use std::io::Write;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Errors of the runner itself (a failing run is not one: it is reported in [`GridSummary`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunnerError {
    /// A file-system operation failed.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was attempted.
        action: &'static str,
        /// The path involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// `jobs` was zero.
    #[error("the number of parallel jobs must be at least 1")]
    NoThreads,
    /// Serialising a result failed.
    #[error("serialising {path}: {message}")]
    Serialise {
        /// The path being written.
        path: PathBuf,
        /// The serde error.
        message: String,
    },
}

fn io_err<'a>(
    action: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> RunnerError + 'a {
    move |source| RunnerError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// The canonical JSON of a value: object keys sorted, no whitespace, numbers as serde_json prints
/// them (shortest round-trip form).
pub fn canonical_json(value: &Value) -> String {
    let mut s = String::new();
    write_canonical(value, &mut s);
    s
}

fn write_canonical(value: &Value, out: &mut String) {
    match value {
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::String(k.clone()).to_string());
                out.push(':');
                write_canonical(&map[k], out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, v) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(v, out);
            }
            out.push(']');
        }
        other => out.push_str(&other.to_string()),
    }
}

/// The identity of a run: the first 16 hex digits of the SHA-256 of the canonical JSON of its
/// configuration. Names the result file.
pub fn config_hash(config: &RunConfig) -> String {
    // Serialising a plain struct of enums, integers and finite floats cannot fail; a failure would
    // still give a stable (if useless) name rather than a panic.
    let value = serde_json::to_value(config).unwrap_or(Value::Null);
    let digest = Sha256::digest(canonical_json(&value).as_bytes());
    digest.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// A slice of a plan: every `count`-th run starting at `index` (0-based), as in `--shard I/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, `0 <= index < count`.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

impl Shard {
    /// The whole plan.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// A checked shard.
    pub fn new(index: usize, count: usize) -> Result<Self, ShardError> {
        if count == 0 {
            return Err(ShardError::ZeroCount);
        }
        if index >= count {
            return Err(ShardError::IndexOutOfRange { index, count });
        }
        Ok(Shard { index, count })
    }

    /// Whether the run at `position` in the plan belongs to this shard.
    pub fn contains(self, position: usize) -> bool {
        position % self.count == self.index
    }
}

impl Default for Shard {
    fn default() -> Self {
        Shard::ALL
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A malformed `--shard`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ShardError {
    /// Not of the form `I/N` with non-negative integers.
    #[error("invalid shard {0:?}: expected I/N, e.g. 0/4")]
    Syntax(String),
    /// `N` was zero.
    #[error("shard count must be at least 1")]
    ZeroCount,
    /// `I >= N`.
    #[error("shard index {index} out of range for {count} shards (0-based: 0..{count})")]
    IndexOutOfRange {
        /// The index.
        index: usize,
        /// The count.
        count: usize,
    },
}

impl FromStr for Shard {
    type Err = ShardError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| ShardError::Syntax(s.to_string()))?;
        let i = i
            .trim()
            .parse()
            .map_err(|_| ShardError::Syntax(s.to_string()))?;
        let n = n
            .trim()
            .parse()
            .map_err(|_| ShardError::Syntax(s.to_string()))?;
        Shard::new(i, n)
    }
}

/// One run to execute: its experiment group, configuration and result path.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// The experiment folder name (groups progress and the summary).
    pub group: String,
    /// The run's configuration.
    pub config: RunConfig,
    /// Where its result goes: `<out>/<group>/<config_hash>.json`.
    pub path: PathBuf,
}

impl Job {
    /// The job of `config` in experiment `group` under `out`.
    pub fn new(out: &Path, group: &str, config: RunConfig) -> Self {
        let path = out
            .join(group)
            .join(format!("{}.json", config_hash(&config)));
        Job {
            group: group.to_string(),
            config,
            path,
        }
    }
}

/// The jobs of a whole plan, in plan order.
pub fn plan_jobs(out: &Path, group: &str, configs: &[RunConfig]) -> Vec<Job> {
    configs
        .iter()
        .map(|c| Job::new(out, group, c.clone()))
        .collect()
}

/// Writes `<out>/<name>/plan.json` (atomically).
pub fn write_manifest(out: &Path, manifest: &PlanManifest) -> Result<(), RunnerError> {
    let path = out.join(&manifest.name).join("plan.json");
    let text = serde_json::to_string_pretty(manifest).map_err(|e| RunnerError::Serialise {
        path: path.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&path, text.as_bytes())
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically: a hidden temporary file in the same folder, flushed to disk,
/// then renamed over `path`. Creates missing parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunnerError> {
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    fs::create_dir_all(dir).map_err(io_err("creating", dir))?;
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Process id, a per-process counter and the clock: unique even across machines sharing the
    // folder (the name only has to avoid collisions; it never affects results).
    let unique = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let tmp = dir.join(format!(
        ".{file_name}.{}-{unique}-{nanos}.tmp",
        std::process::id()
    ));
    let result = (|| {
        let mut f = fs::File::create(&tmp).map_err(io_err("creating", &tmp))?;
        f.write_all(bytes).map_err(io_err("writing", &tmp))?;
        f.sync_all().map_err(io_err("syncing", &tmp))?;
        drop(f);
        fs::rename(&tmp, path).map_err(io_err("renaming into", path))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Whether `job` already has a complete result (the file parses and holds the job's config).
pub fn is_done(job: &Job) -> bool {
    match fs::read(&job.path) {
        Ok(bytes) => serde_json::from_slice::<RunResult>(&bytes)
            .map(|r| r.config == job.config)
            .unwrap_or(false),
        Err(_) => false,
    }
}

/// The first 16 hex digits of the SHA-256 of the canonical JSON of `value`.
fn short_hash(value: &Value) -> String {
    let digest = Sha256::digest(canonical_json(value).as_bytes());
    digest.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// The content digest of a result (as JSON): the first 16 hex digits of the SHA-256 of its
/// [`canonical_json`] without `wall_seconds` and `provenance` (which holds the digest).
/// Everything a report reads (config, metrics, label quality, iterations, settings) is covered;
/// the key order and spacing of the file are not.
pub fn result_digest(result: &Value) -> String {
    let mut v = result.clone();
    if let Some(obj) = v.as_object_mut() {
        obj.remove("wall_seconds");
        obj.remove("provenance");
    }
    short_hash(&v)
}

/// The JSON text of `result` as the runner writes it, with its
/// [`result_digest`](crate::provenance::Provenance::result_digest) recorded in its provenance
/// (a result without provenance is written as it is). The digest is computed over the text as
/// written and read back, so that reading the file gives exactly the same digest: numbers are
/// compared as the JSON parser reads them, on both sides.
pub fn sealed_json(result: &mut RunResult) -> Result<String, serde_json::Error> {
    let Some(p) = result.provenance.as_mut() else {
        return serde_json::to_string_pretty(result);
    };
    p.result_digest = None;
    let unsealed: Value = serde_json::from_str(&serde_json::to_string_pretty(result)?)?;
    let digest = result_digest(&unsealed);
    if let Some(p) = result.provenance.as_mut() {
        p.result_digest = Some(digest);
    }
    serde_json::to_string_pretty(result)
}

/// Why the result `value` does not match the content digest it records (`None` when it matches
/// or records none, as results written before digests existed).
pub fn digest_mismatch(value: &Value) -> Option<String> {
    let recorded = value.get("provenance")?.get("result_digest")?;
    let now = result_digest(value);
    match recorded.as_str() {
        Some(r) if r == now => None,
        Some(r) => Some(format!(
            "its content does not match the digest it records ({r} ≠ {now}): edited or corrupted after its run"
        )),
        None => Some(format!("its result_digest {recorded} is not a string")),
    }
}

/// Existing results of `jobs` (config-matching, so they would be skipped) whose content does not
/// match the digest they record ([`digest_mismatch`]), with the reason. `reproduce` refuses them
/// whatever `--reuse-stale` says: they were not made by any run.
pub fn edited_results(jobs: &[Job]) -> Vec<(PathBuf, String)> {
    jobs.iter()
        .filter_map(|job| {
            let (value, _) = existing_result(job)?;
            digest_mismatch(&value).map(|why| (job.path.clone(), why))
        })
        .collect()
}

/// The existing result of `job` (as JSON and parsed) when its file parses and holds the job's
/// config, i.e. when [`run_jobs`] would skip the job.
fn existing_result(job: &Job) -> Option<(Value, RunResult)> {
    let bytes = fs::read(&job.path).ok()?;
    let value: Value = serde_json::from_slice(&bytes).ok()?;
    let r = serde_json::from_value::<RunResult>(value.clone()).ok()?;
    (r.config == job.config).then_some((value, r))
}

/// What a run of a config would record now ([`stale_results`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Expected {
    /// Its provenance.
    pub provenance: crate::provenance::Provenance,
    /// The JSON of the settings it would record (`serde_json::to_string` of them, as the result
    /// writes them), or `None` when results do not record settings (the synthetic learner, whose
    /// only settings are the config's overrides, compared with the config itself).
    pub settings_json: Option<String>,
}

/// The first key path at which `a` and `b` differ (`None` when equal).
fn first_difference(a: &Value, b: &Value, path: &str) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => first_difference(u, v, &p),
                    _ => Some(p),
                }
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (u, v))| first_difference(u, v, &format!("{path}[{i}]"))),
        _ if a == b => None,
        _ => Some(if path.is_empty() {
            "(the whole value)".into()
        } else {
            path.to_string()
        }),
    }
}

/// Why the `settings` recorded in the result `value` are not `expected` (the JSON the run would
/// record now), recomputing the settings hash from the file's own settings body rather than
/// trusting the hash the file records.
fn settings_mismatch(value: &Value, expected: &str) -> Option<String> {
    // Parsed by the same parser as the file, so equal settings compare equal number by number.
    let now: Value = serde_json::from_str(expected).ok()?;
    let Some(recorded) = value.get("settings") else {
        return Some("it records no settings".into());
    };
    let path = first_difference(recorded, &now, "")?;
    let shown = |v: &Value| {
        path.split('.')
            .try_fold(v, |v, k| v.get(k))
            .map_or_else(|| "absent".to_string(), Value::to_string)
    };
    let values = if path.contains('[') {
        String::new()
    } else {
        format!(" = {} in the file, {} now", shown(recorded), shown(&now))
    };
    Some(format!(
        "settings {} ≠ {} (recomputed from the file's settings; first difference: {path}{values})",
        short_hash(recorded),
        short_hash(&now),
    ))
}

/// Existing results of `jobs` (config-matching, so they would be skipped) that were not made by the
/// same code, settings and learner as `current` says a run would be now (see
/// [`crate::provenance`]), with the reason. `current` maps a job's config to what a run of it
/// would record now ([`Expected`]). The settings are compared by recomputing their hash from the
/// result's own `settings` body, so a result whose settings were edited is stale even when its
/// recorded `settings_hash` was left as it was.
pub fn stale_results(
    jobs: &[Job],
    current: &dyn Fn(&RunConfig) -> Option<Expected>,
) -> Vec<(PathBuf, String)> {
    jobs.iter()
        .filter_map(|job| {
            let (value, r) = existing_result(job)?;
            let now = current(&job.config)?;
            now.provenance
                .differs(r.provenance.as_ref())
                .or_else(|| {
                    now.settings_json
                        .as_deref()
                        .and_then(|s| settings_mismatch(&value, s))
                })
                .map(|why| (job.path.clone(), why))
        })
        .collect()
}

/// How one job ended.
#[derive(Debug, Clone, PartialEq)]
pub enum JobOutcome {
    /// A result existed already; the run was not repeated.
    Skipped,
    /// The run executed and its result was written.
    Finished {
        /// Seconds the run took here.
        seconds: f64,
    },
    /// The run (or writing its result) failed; nothing was written.
    Failed {
        /// Why.
        message: String,
    },
}

/// Receives progress events from [`run_jobs`]. Called from worker threads.
pub trait GridObserver: Sync {
    /// Before any run starts: for each group, its jobs in this shard and how many are already done.
    fn planned(&self, group: &str, total: usize, done: usize) {
        let _ = (group, total, done);
    }
    /// A job is about to run.
    fn started(&self, job: &Job) {
        let _ = job;
    }
    /// A job ended (skipped jobs are reported once, before any run starts).
    fn finished(&self, job: &Job, outcome: &JobOutcome) {
        let _ = (job, outcome);
    }
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl GridObserver for Silent {}

/// Per-group counts of a [`run_jobs`] call.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroupSummary {
    /// The group (experiment folder) name.
    pub group: String,
    /// Jobs of the group in this shard.
    pub in_shard: usize,
    /// Of those, already done before this call.
    pub skipped: usize,
    /// Executed and written by this call.
    pub finished: usize,
    /// Failed in this call: (config hash, message).
    pub failed: Vec<(String, String)>,
}

/// What a [`run_jobs`] call did, per group in first-appearance order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GridSummary {
    /// One entry per group.
    pub groups: Vec<GroupSummary>,
}

impl GridSummary {
    /// Total failed runs.
    pub fn failures(&self) -> usize {
        self.groups.iter().map(|g| g.failed.len()).sum()
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_string()
    }
}

fn execute_one<E: fmt::Display>(
    job: &Job,
    runner: &(dyn Fn(&RunConfig) -> Result<RunResult, E> + Sync),
) -> JobOutcome {
    let start = std::time::Instant::now();
    let result = match catch_unwind(AssertUnwindSafe(|| runner(&job.config))) {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => {
            return JobOutcome::Failed {
                message: e.to_string(),
            }
        }
        Err(payload) => {
            return JobOutcome::Failed {
                message: format!("panicked: {}", panic_message(&*payload)),
            }
        }
    };
    if result.config != job.config {
        return JobOutcome::Failed {
            message: "the result's config differs from the run's config".to_string(),
        };
    }
    let mut result = result;
    let text = match sealed_json(&mut result) {
        Ok(t) => t,
        Err(e) => {
            return JobOutcome::Failed {
                message: format!("serialising the result: {e}"),
            }
        }
    };
    match write_atomic(&job.path, text.as_bytes()) {
        Ok(()) => JobOutcome::Finished {
            seconds: start.elapsed().as_secs_f64(),
        },
        Err(e) => JobOutcome::Failed {
            message: e.to_string(),
        },
    }
}

/// Runs the jobs of `shard` on `threads` worker threads, skipping jobs whose result exists.
///
/// Jobs start longest first, by [`estimated_seconds`](super::cost::estimated_seconds) (equal
/// estimates in plan order), so that a grid does not end with one long run on one core; the order
/// changes neither which jobs a shard holds nor any result. A run that fails (returns `Err`,
/// panics, or returns a result for a different config) writes nothing and is listed in the
/// summary; the other runs go on. Results of finished runs are never rewritten. Positions for
/// sharding are indices into `jobs`, so every machine must pass the same plan.
pub fn run_jobs<E: fmt::Display>(
    jobs: &[Job],
    threads: usize,
    shard: Shard,
    runner: &(dyn Fn(&RunConfig) -> Result<RunResult, E> + Sync),
    observer: &dyn GridObserver,
) -> Result<GridSummary, RunnerError> {
    if threads == 0 {
        return Err(RunnerError::NoThreads);
    }
    let mine: Vec<&Job> = jobs
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.contains(*i))
        .map(|(_, j)| j)
        .collect();
    let mut groups: Vec<GroupSummary> = Vec::new();
    let mut todo: Vec<(&Job, usize)> = Vec::new();
    let mut done_flags = Vec::with_capacity(mine.len());
    for job in &mine {
        let gi = match groups.iter().position(|g| g.group == job.group) {
            Some(i) => i,
            None => {
                groups.push(GroupSummary {
                    group: job.group.clone(),
                    ..Default::default()
                });
                groups.len() - 1
            }
        };
        groups[gi].in_shard += 1;
        let done = is_done(job);
        done_flags.push(done);
        if done {
            groups[gi].skipped += 1;
        } else {
            todo.push((job, gi));
        }
    }
    for g in &groups {
        observer.planned(&g.group, g.in_shard, g.skipped);
    }
    for (job, done) in mine.iter().zip(&done_flags) {
        if *done {
            observer.finished(job, &JobOutcome::Skipped);
        }
    }
    let costs: Vec<f64> = todo
        .iter()
        .map(|(job, _)| super::cost::estimated_seconds(&job.config))
        .collect();
    let todo: Vec<(&Job, usize)> = super::cost::longest_first(&costs)
        .into_iter()
        .map(|i| todo[i])
        .collect();
    let groups = Mutex::new(groups);
    let next = AtomicUsize::new(0);
    let workers = threads.min(todo.len()).max(1);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(&(job, gi)) = todo.get(i) else { break };
                observer.started(job);
                let outcome = execute_one(job, runner);
                {
                    let mut g = groups.lock().unwrap_or_else(|p| p.into_inner());
                    match &outcome {
                        JobOutcome::Finished { .. } => g[gi].finished += 1,
                        JobOutcome::Failed { message } => g[gi]
                            .failed
                            .push((config_hash(&job.config), message.clone())),
                        JobOutcome::Skipped => {}
                    }
                }
                observer.finished(job, &outcome);
            });
        }
    });
    Ok(GridSummary {
        groups: groups.into_inner().unwrap_or_else(|p| p.into_inner()),
    })
}
