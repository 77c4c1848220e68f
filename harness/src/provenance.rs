//! Which code and settings made a result: the crate version, the git commit the binary was built
//! from (and whether its tree was dirty), a hash of the resolved settings and the learner. Every
//! run result carries one; `reproduce` refuses to reuse results whose provenance differs from the
//! running binary's unless told `--reuse-stale`.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The provenance of one result.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// `harness` crate version.
    pub crate_version: String,
    /// Git commit the binary was built from (`None` outside a git checkout).
    pub git_commit: Option<String>,
    /// Whether the checkout had uncommitted changes to tracked files at build time (`None` without
    /// git). Two different dirty builds of one commit cannot be told apart.
    pub git_dirty: Option<bool>,
    /// First 16 hex digits of SHA-256 of the resolved settings' JSON.
    pub settings_hash: String,
    /// `real` (the learning loop) or `synthetic` (the test fixture).
    pub learner: String,
    /// Matrix-product kernels other than the default ones: `avx512` for a build with the
    /// `avx512` feature running on a CPU that has AVX-512. Absent (and not written) otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernels: Option<String>,
    /// Digest of the result's content, written by the grid runner with the result
    /// ([`crate::experiment::runner::result_digest`]: everything but `wall_seconds` and
    /// `provenance`), so that a result edited after its run is detected on reuse and by `report`.
    /// Absent in results written before it existed (and by `run --out`); not part of
    /// [`differs`](Provenance::differs), which compares code and settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result_digest: Option<String>,
}

/// Whether Candle's matrix products run gemm's AVX-512 kernels in this process.
pub fn avx512_kernels() -> bool {
    #[cfg(all(feature = "avx512", target_arch = "x86_64"))]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(all(feature = "avx512", target_arch = "x86_64")))]
    {
        false
    }
}

impl Provenance {
    /// The provenance of a result made now by this binary with `settings` and `learner`.
    pub fn current(settings: &impl Serialize, learner: &str) -> Provenance {
        let json = serde_json::to_string(settings).unwrap_or_default();
        let digest = Sha256::digest(json.as_bytes());
        let commit = env!("CONSISTENCY_IL_GIT_COMMIT");
        let dirty = env!("CONSISTENCY_IL_GIT_DIRTY");
        Provenance {
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: (!commit.is_empty()).then(|| commit.to_string()),
            git_dirty: match dirty {
                "true" => Some(true),
                "false" => Some(false),
                _ => None,
            },
            settings_hash: digest.iter().take(8).map(|b| format!("{b:02x}")).collect(),
            learner: learner.to_string(),
            kernels: avx512_kernels().then(|| "avx512".to_string()),
            result_digest: None,
        }
    }

    /// Why a result with provenance `other` was not made by the same code and settings as `self`
    /// (`None` when it was).
    pub fn differs(&self, other: Option<&Provenance>) -> Option<String> {
        let Some(o) = other else {
            return Some("it records no provenance (made before provenance was recorded)".into());
        };
        if o.crate_version != self.crate_version {
            return Some(format!(
                "crate version {} ≠ {}",
                o.crate_version, self.crate_version
            ));
        }
        if o.git_commit != self.git_commit || o.git_dirty != self.git_dirty {
            return Some(format!(
                "code {}{} ≠ {}{}",
                o.git_commit.as_deref().unwrap_or("unknown"),
                if o.git_dirty == Some(true) {
                    " (dirty)"
                } else {
                    ""
                },
                self.git_commit.as_deref().unwrap_or("unknown"),
                if self.git_dirty == Some(true) {
                    " (dirty)"
                } else {
                    ""
                },
            ));
        }
        if o.settings_hash != self.settings_hash {
            return Some(format!(
                "settings {} ≠ {}",
                o.settings_hash, self.settings_hash
            ));
        }
        if o.learner != self.learner {
            return Some(format!("learner {} ≠ {}", o.learner, self.learner));
        }
        if o.kernels != self.kernels {
            let name = |k: &Option<String>| k.clone().unwrap_or_else(|| "default".into());
            return Some(format!(
                "matrix kernels {} ≠ {}",
                name(&o.kernels),
                name(&self.kernels)
            ));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::Provenance;

    #[test]
    fn same_settings_same_provenance_and_changes_are_named() {
        let a = Provenance::current(&serde_json::json!({"k": 1}), "real");
        assert_eq!(a.differs(Some(&a.clone())), None);
        let b = Provenance::current(&serde_json::json!({"k": 2}), "real");
        assert!(a.differs(Some(&b)).unwrap().starts_with("settings"));
        let c = Provenance::current(&serde_json::json!({"k": 1}), "synthetic");
        assert!(a.differs(Some(&c)).unwrap().starts_with("learner"));
        assert!(a.differs(None).unwrap().contains("no provenance"));
        let d = Provenance {
            kernels: Some("avx512".into()),
            ..a.clone()
        };
        if a.kernels.is_none() {
            assert!(a.differs(Some(&d)).unwrap().starts_with("matrix kernels"));
            // The default build writes no `kernels` key, so earlier results read the same.
            assert!(!serde_json::to_string(&a).unwrap().contains("kernels"));
        }
        assert_eq!(a.crate_version, env!("CARGO_PKG_VERSION"));
    }
}
