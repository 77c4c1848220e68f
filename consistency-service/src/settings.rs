//! Settings of the filter service: one name per setting, the same in a TOML file and in
//! `--set NAME=VALUE` ([`crate::Overrides`]).

use crate::overrides::Overrides;
use consistency_core::consensus::FlatConsensus;
use consistency_core::{
    ConsensusConfig, ConsistencyConfig, FilterConfig, RequeryPolicy, RuleConfig,
};
use serde::{Deserialize, Serialize};

/// Which embedding the service uses when a request has none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum EncoderKind {
    /// Requests must carry an `embedding`.
    #[default]
    None,
    /// [`MeanPoolEncoder`](consistency_core::MeanPoolEncoder) over states only (the action weight
    /// is 0): the context, not the labels.
    MeanPool,
    /// [`ContextEncoder`](consistency_core::ContextEncoder) over the states (length scale √S):
    /// the consensus rule's encoder.
    Context,
}

impl EncoderKind {
    /// The names `--encoder` accepts.
    pub const NAMES: [&'static str; 3] = ["none", "mean-pool", "context"];
}

impl std::str::FromStr for EncoderKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(EncoderKind::None),
            "mean-pool" => Ok(EncoderKind::MeanPool),
            "context" => Ok(EncoderKind::Context),
            other => Err(format!(
                "unknown encoder {other:?} (expected one of {})",
                EncoderKind::NAMES.join(", ")
            )),
        }
    }
}

/// Settings of the filter service. Every setting has one name, the same in a TOML file and in
/// `--set NAME=VALUE` (dotted for tables), and the threshold tables are named as in a run's
/// `settings`: `rule.tau_sim` is the paper rule's τ_sim in `consistency-il run --set` and in
/// `consistency-il filter --set` alike. Tables may be partial: unnamed keys keep their defaults.
/// The consensus table uses the flat key names ([`FlatConsensus`]); a key of a test that is not
/// active (e.g. `consensus.tau_a` while `noise_kappa` > 0) is an error naming it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSettings {
    /// Which admission rule (`--rule`): `consensus` (the default), `paper` (`consistency` is its
    /// v0.1 name), `similarity` or `admit-all` ([`RuleConfig::NAMES`]).
    pub admission: String,
    /// The paper rule's thresholds (τ_sim is also the similarity gate's threshold).
    pub rule: ConsistencyConfig,
    /// The consensus rule's thresholds, in the flat layout (default: the measured-safe
    /// noise-aware mode of [`ConsensusConfig::default`]).
    pub consensus: FlatConsensus,
    /// Built-in encoder for requests without an embedding.
    pub encoder: EncoderKind,
    /// Memory capacity (oldest-first eviction); none = unbounded.
    pub capacity: Option<usize>,
    /// Requery resolution: `proposal` (substitute the rule's proposal) or `drop`. (Asking an
    /// expert again is the caller's business: `expert` drops too, as with an oracle that declines;
    /// re-label the `requery_dropped` blocks on your side.)
    #[serde(with = "requery_name")]
    pub requery: RequeryPolicy,
    /// Segment length L of `filter_episode` (takeovers are cut into candidates of L..2L-1 steps;
    /// shorter blocks pass through unfiltered, and the response says how many) and `seed_demo`
    /// (windows of L steps).
    pub segment_len: usize,
}

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            admission: "consensus".into(),
            rule: ConsistencyConfig::default(),
            consensus: FlatConsensus::from(&ConsensusConfig::default()),
            encoder: EncoderKind::None,
            capacity: None,
            requery: RequeryPolicy::Substitute,
            segment_len: FilterConfig::default().segment_len,
        }
    }
}

/// Errors setting up the service.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// The settings could not be parsed or applied.
    #[error("invalid filter settings: {0}")]
    Settings(String),
    /// A threshold is out of range.
    #[error(transparent)]
    Core(#[from] consistency_core::Error),
    /// Reading or writing the stream failed.
    #[error("i/o error: {0}")]
    Io(#[from] std::io::Error),
}

impl From<crate::OverrideError> for ServiceError {
    fn from(e: crate::OverrideError) -> Self {
        ServiceError::Settings(e.to_string())
    }
}

impl FilterSettings {
    /// Parses TOML settings on top of the defaults (unknown keys are errors; tables may be
    /// partial).
    ///
    /// # Errors
    /// [`ServiceError::Settings`] for malformed TOML, unknown keys, values of the wrong type or a
    /// consensus key of an inactive test.
    pub fn from_toml(text: &str) -> Result<Self, ServiceError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| ServiceError::Settings(e.to_string()))?;
        FilterSettings::default().overlaid(&Overrides::from_toml(table)?)
    }

    /// These settings with `NAME=VALUE` pairs applied (`--set rule.tau_sim=0.95`; the value is
    /// read as JSON, else taken as a string).
    ///
    /// # Errors
    /// [`ServiceError::Settings`] for a pair without `=`, an unknown name, a mistyped value or a
    /// consensus key of an inactive test.
    pub fn with_pairs<S: AsRef<str>>(self, pairs: &[S]) -> Result<Self, ServiceError> {
        self.overlaid(&Overrides::from_pairs(pairs)?)
    }

    /// `over` applied on top of `self`, through the one override engine; then the consensus keys
    /// set are checked against the test they select.
    ///
    /// # Errors
    /// As [`FilterSettings::with_pairs`].
    pub fn overlaid(&self, over: &Overrides) -> Result<Self, ServiceError> {
        let out: FilterSettings = over.apply_with(
            self.clone(),
            &[("consensus.exempt_dims", serde_json::Value::Array(vec![]))],
        )?;
        let keys = changed_keys(over, "consensus", &self.consensus, &out.consensus);
        out.consensus
            .check_keys(keys.iter().map(String::as_str))
            .map_err(|e| match e {
                consistency_core::Error::InvalidConfig {
                    field, expected, ..
                } => ServiceError::Settings(format!("consensus.{field}: {expected}")),
                other => ServiceError::Core(other),
            })?;
        // The threshold table of a rule that is not in use would be ignored: refuse a change to
        // it (the similarity gate reads `rule.tau_sim` only).
        let rule_keys = changed_keys(over, "rule", &self.rule, &out.rule);
        let admission = out.admission.as_str();
        // The rule the name selects, by the core's own names (an unknown name reads no table; it
        // is refused when the rule is built).
        let selected = out.rule_config().ok();
        let reads_rule = |k: &str| match selected {
            Some(RuleConfig::Paper(_)) => true,
            Some(RuleConfig::Similarity { .. }) => k == "tau_sim",
            _ => false,
        };
        if let Some(k) = rule_keys.iter().find(|k| !reads_rule(k)) {
            return Err(ServiceError::Settings(format!(
                "rule.{k}: a threshold of the paper rule (tau_sim also of the similarity gate); \
                 the active rule is {admission} and would ignore it"
            )));
        }
        if !matches!(selected, Some(RuleConfig::Consensus(_))) && !keys.is_empty() {
            return Err(ServiceError::Settings(format!(
                "consensus.{}: a threshold of the consensus rule; the active rule is {admission} \
                 and would ignore it",
                keys[0]
            )));
        }
        Ok(out)
    }

    /// The rule these settings name, with its thresholds.
    ///
    /// # Errors
    /// [`ServiceError::Core`] for an unknown rule name.
    pub fn rule_config(&self) -> Result<RuleConfig, ServiceError> {
        Ok(RuleConfig::from_name(
            &self.admission,
            self.rule,
            ConsensusConfig::from(&self.consensus),
        )?)
    }
}

/// The names set in table `table` of `over` whose value differs between `before` and `after`: a
/// key set to the value it already had changes nothing either way (a settings file written by
/// `toml::to_string` of loaded settings names every key), so only changes count.
fn changed_keys<T: Serialize>(over: &Overrides, table: &str, before: &T, after: &T) -> Vec<String> {
    let (before, after) = (
        serde_json::to_value(before).unwrap_or_default(),
        serde_json::to_value(after).unwrap_or_default(),
    );
    over.keys_in(table)
        .into_iter()
        .filter(|k| before.get(k) != after.get(k))
        .collect()
}

/// Serde of a [`RequeryPolicy`] by its configuration name.
mod requery_name {
    use consistency_core::RequeryPolicy;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(crate) fn serialize<S: Serializer>(p: &RequeryPolicy, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(p.name())
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<RequeryPolicy, D::Error> {
        let s = String::deserialize(d)?;
        RequeryPolicy::from_name(&s).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown requery mode {s:?} (expected one of {})",
                RequeryPolicy::NAMES.join(", ")
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::FilterSettings;
    use consistency_core::consensus::{ConsensusConfig, Preset};
    use consistency_core::{RequeryPolicy, RuleConfig};

    #[test]
    fn one_name_per_setting_in_toml_and_set_pairs() {
        let from_toml = FilterSettings::from_toml(
            "admission = \"paper\"\nrequery = \"drop\"\n[rule]\ntau_sim = -0.5\n",
        )
        .unwrap();
        let from_pairs = FilterSettings::default()
            .with_pairs(&["admission=paper", "requery=drop", "rule.tau_sim=-0.5"])
            .unwrap();
        assert_eq!(from_toml, from_pairs);
        assert!(matches!(
            from_toml.rule_config().unwrap(),
            RuleConfig::Paper(_)
        ));
        assert_eq!(from_toml.requery, RequeryPolicy::Drop);
        assert_eq!(from_toml.rule.tau_sim, -0.5);
        // Partial tables keep the other defaults.
        assert_eq!(from_toml.rule.k, FilterSettings::default().rule.k);
        assert_eq!(
            from_toml.consensus.k_steps,
            FilterSettings::default().consensus.k_steps
        );
        // An optional setting can be set, and names are checked.
        let s = FilterSettings::default()
            .with_pairs(&["capacity=10"])
            .unwrap();
        assert_eq!(s.capacity, Some(10));
        for bad in ["rule.tau_simm=0.5", "nonsense=1", "rule.k=many", "rule"] {
            assert!(
                FilterSettings::default().with_pairs(&[bad]).is_err(),
                "{bad}"
            );
        }
        assert!(FilterSettings::from_toml("[rule]\ntau_simm = 0.5\n").is_err());
        assert!(FilterSettings::from_toml("[rule]\ntau_sim = nan\n").is_err());
        // A list: the action dimensions the consensus rule leaves to the label.
        let s = FilterSettings::default()
            .with_pairs(&["consensus.exempt_dims=[3, 1]"])
            .unwrap();
        assert_eq!(
            s.consensus.exempt_dims.iter().collect::<Vec<_>>(),
            vec![1, 3]
        );
        assert_eq!(
            s,
            FilterSettings::from_toml("[consensus]\nexempt_dims = [1, 3]\n").unwrap()
        );
        assert!(FilterSettings::default()
            .with_pairs(&["consensus.exempt_dims=[99]"])
            .is_err());
    }

    #[test]
    fn the_default_is_the_consensus_rule_in_its_noise_aware_mode() {
        let s = FilterSettings::default();
        match s.rule_config().unwrap() {
            // The core's default, which is its `safe` preset (issue 31, item 1).
            RuleConfig::Consensus(c) => {
                assert_eq!(c.mode(), "noise-aware");
                assert_eq!(c, ConsensusConfig::default());
                assert_eq!(c, ConsensusConfig::preset(Preset::Safe));
            }
            other => panic!("default rule {}", other.name()),
        }
        // The v0.1 name of the paper rule still reads.
        let old = FilterSettings::default()
            .with_pairs(&["admission=consistency"])
            .unwrap();
        assert_eq!(old.rule_config().unwrap().name(), "paper");
        // A threshold table of a rule that is not in use is refused, naming the key.
        let e = FilterSettings::default()
            .with_pairs(&["rule.tau_a=0.5"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("rule.tau_a"), "{e}");
        let e = FilterSettings::default()
            .with_pairs(&["admission=similarity", "consensus.radius=2"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("consensus.radius"), "{e}");
        assert!(FilterSettings::default()
            .with_pairs(&["admission=similarity", "rule.tau_sim=0.5"])
            .is_ok());
        assert!(FilterSettings::default()
            .with_pairs(&["admission=nonsense"])
            .unwrap()
            .rule_config()
            .is_err());
    }

    /// Every flat consensus key, set on its own on top of the default (noise-aware) mode and on
    /// top of each other mode: accepted exactly when the mode reads it, otherwise an error naming
    /// it.
    #[test]
    fn a_consensus_key_of_an_inactive_test_is_an_error_naming_it() {
        let every = [
            ("k_segments", "8"),
            ("tau_sim", "0.5"),
            ("k_steps", "8"),
            ("radius", "2.0"),
            ("min_support", "3"),
            ("z", "4.0"),
            ("tau_floor", "0.1"),
            ("tau_a", "0.5"),
            ("chunk_frac", "0.4"),
            ("chunk_support", "4"),
            ("min_agree", "2"),
            ("ridge", "0.1"),
            ("noise_kappa", "3.0"),
            ("noise_min_weight", "0.4"),
            ("noise_demo_var", "0.01"),
            ("noise_gate", "10"),
            ("exempt_dims", "[0]"),
        ];
        let modes: [(&str, &[&str]); 3] = [
            ("noise-aware", &[]),
            (
                "fixed",
                &["consensus.noise_kappa=0", "consensus.tau_a=0.75"],
            ),
            ("noise-scaled", &["consensus.noise_kappa=0"]),
        ];
        for (mode, select) in modes {
            let base = FilterSettings::default().with_pairs(select).unwrap();
            assert_eq!(base.consensus.mode(), mode);
            for (key, value) in every {
                let pair = format!("consensus.{key}={value}");
                let mut pairs: Vec<String> = select.iter().map(|s| s.to_string()).collect();
                pairs.push(pair.clone());
                let out = FilterSettings::default().with_pairs(&pairs);
                // The mode the keys select (setting κ > 0 or a τ_a moves it), unchecked.
                let unchecked: FilterSettings = crate::Overrides::from_pairs(&pairs)
                    .unwrap()
                    .apply_with(
                        FilterSettings::default(),
                        &[("consensus.exempt_dims", serde_json::Value::Array(vec![]))],
                    )
                    .unwrap();
                let unused = unchecked.consensus.unused();
                let ignored = pairs
                    .iter()
                    .filter_map(|p| p.split_once('=')?.0.strip_prefix("consensus."))
                    .find(|k| unused.contains(k));
                if let Some(ignored) = ignored {
                    let e = out.expect_err(&pair).to_string();
                    assert!(
                        e.contains(&format!("consensus.{ignored}")),
                        "{mode} {pair}: {e}"
                    );
                } else {
                    assert!(out.is_ok(), "{mode} {pair}: {:?}", out.err());
                }
            }
        }
    }
}
