//! Reading the results of a report: experiment folders, their plans and coverage.

use super::ReportError;
use crate::experiment::plan::{ExperimentKind, PlanManifest};
use crate::experiment::runner::config_hash;
use crate::run::RunResult;
use std::collections::{BTreeMap, HashSet};
use std::fs;
use std::path::{Path, PathBuf};
/// How complete an experiment folder is.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Coverage {
    /// Runs in the manifest (`None` without `plan.json`).
    pub planned: Option<usize>,
    /// Distinct results found.
    pub found: usize,
    /// Result files whose config is not in the plan (`report` refuses them unless
    /// `--allow-unplanned`).
    pub unplanned_files: Vec<PathBuf>,
    /// Result files of another profile than the plan's (refused likewise).
    pub foreign_profile: Vec<PathBuf>,
    /// Planned runs without a result.
    pub missing: usize,
    /// Results not in the manifest (e.g. from a run with other `--seeds`); they are included.
    pub unplanned: usize,
    /// Files holding a config already seen in another file (left out).
    pub duplicates: usize,
    /// Files whose name is not the hash of the config they hold (included).
    pub misnamed: usize,
    /// `.json` files that do not parse as a result.
    pub unreadable: Vec<PathBuf>,
    /// Results marked `synthetic` in their provenance (the test fixture: their numbers mean
    /// nothing). Included; `report` refuses them unless `--allow-synthetic`.
    pub synthetic_files: Vec<PathBuf>,
    /// Results whose content does not match the digest they record (edited or corrupted after
    /// their run, [`crate::experiment::runner::digest_mismatch`]). Included; `report` refuses them.
    pub edited_files: Vec<PathBuf>,
    /// Results per code version that made them ([`code_version`]), over the distinct results.
    pub code_versions: BTreeMap<String, usize>,
}

/// The code version a result records: its git commit, `(dirty)` for a dirty tree, `unknown`
/// without a commit or provenance.
pub fn code_version(result: &RunResult) -> String {
    let Some(p) = &result.provenance else {
        return "unknown (no provenance)".into();
    };
    let commit = p.git_commit.as_deref().unwrap_or("unknown");
    if p.git_dirty == Some(true) {
        format!("{commit} (dirty)")
    } else {
        commit.to_string()
    }
}

impl Coverage {
    /// Every planned run is present exactly once and nothing is unreadable, duplicated or misnamed.
    pub fn is_complete(&self) -> bool {
        self.planned.is_some()
            && self.missing == 0
            && self.duplicates == 0
            && self.misnamed == 0
            && self.unreadable.is_empty()
    }
}

/// The results of one experiment folder.
#[derive(Debug, Clone)]
pub struct LoadedExperiment {
    /// Folder name.
    pub name: String,
    /// Layout.
    pub kind: ExperimentKind,
    /// The distinct results, sorted by config hash.
    pub runs: Vec<RunResult>,
    /// Completeness.
    pub coverage: Coverage,
}

fn read_dir_sorted(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let rd = fs::read_dir(dir).map_err(|source| ReportError::Read {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

/// Loads one experiment folder (`None` if its layout cannot be told).
pub fn load_experiment(dir: &Path) -> Result<Option<LoadedExperiment>, ReportError> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let plan_path = dir.join("plan.json");
    let manifest: Option<PlanManifest> = match fs::read(&plan_path) {
        Ok(b) => Some(
            serde_json::from_slice(&b).map_err(|e| ReportError::BadPlan {
                path: plan_path.clone(),
                message: e.to_string(),
            })?,
        ),
        Err(_) => None,
    };
    let Some(kind) = manifest
        .as_ref()
        .map(|m| m.experiment)
        .or_else(|| name.parse().ok())
    else {
        return Ok(None);
    };
    let mut coverage = Coverage {
        planned: manifest.as_ref().map(|m| m.runs.len()),
        ..Default::default()
    };
    let mut seen = HashSet::new();
    let mut runs = Vec::new();
    for path in read_dir_sorted(dir)? {
        let file = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !file.ends_with(".json")
            || file.starts_with('.')
            || file == "plan.json"
            || !path.is_file()
        {
            continue;
        }
        let parsed = fs::read(&path)
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| Some((serde_json::from_value::<RunResult>(v.clone()).ok()?, v)));
        let Some((result, value)) = parsed else {
            coverage.unreadable.push(path);
            continue;
        };
        let hash = config_hash(&result.config);
        if !seen.insert(hash.clone()) {
            coverage.duplicates += 1;
            continue;
        }
        if crate::experiment::runner::digest_mismatch(&value).is_some() {
            coverage.edited_files.push(path.clone());
        }
        if result.provenance.as_ref().map(|p| p.learner.as_str()) == Some("synthetic") {
            coverage.synthetic_files.push(path.clone());
        }
        *coverage
            .code_versions
            .entry(code_version(&result))
            .or_default() += 1;
        if let Some(m) = &manifest {
            if !m.runs.contains(&hash) {
                coverage.unplanned_files.push(path.clone());
            } else if result.config.profile != m.profile {
                coverage.foreign_profile.push(path.clone());
            }
        }
        if file != format!("{hash}.json") {
            coverage.misnamed += 1;
        }
        runs.push((hash, result));
    }
    runs.sort_by(|a, b| a.0.cmp(&b.0));
    coverage.found = runs.len();
    if let Some(m) = &manifest {
        let planned: HashSet<&String> = m.runs.iter().collect();
        coverage.missing = planned
            .iter()
            .filter(|h| !seen.contains(h.as_str()))
            .count();
        coverage.unplanned = coverage.unplanned_files.len();
    }
    Ok(Some(LoadedExperiment {
        name,
        kind,
        runs: runs.into_iter().map(|(_, r)| r).collect(),
        coverage,
    }))
}

/// Loads every experiment folder under `dir`, in paper order (then by name). If `dir` itself is an experiment
/// folder (it holds a `plan.json`), only that one.
pub fn load(dir: &Path) -> Result<Vec<LoadedExperiment>, ReportError> {
    if dir.join("plan.json").is_file() {
        return Ok(load_experiment(dir)?.into_iter().collect());
    }
    let mut out = Vec::new();
    for path in read_dir_sorted(dir)? {
        if path.is_dir() {
            if let Some(e) = load_experiment(&path)? {
                out.push(e);
            }
        }
    }
    out.sort_by(|a, b| (a.kind, &a.name).cmp(&(b.kind, &b.name)));
    Ok(out)
}
