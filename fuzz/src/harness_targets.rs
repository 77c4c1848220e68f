//! Bodies of the fuzz targets for the harness's text interfaces: the `filter` JSON Lines protocol
//! (a whole byte stream) and the two TOML loaders (experiment configs, filter settings). Each takes
//! arbitrary bytes and must never panic: bad input is an error line or an `Err`.
//!
//! Shared by the cargo-fuzz binaries and by the stable replay test
//! `harness/tests/harness_fuzz_corpus_replays_cleanly.rs`, which includes this file with `#[path]`.

use consistency_core::RequeryPolicy;
use harness::experiment::{config_hash, ExperimentPlan};
use harness::protocol::{EncoderKind, FilterService, FilterSettings};
use harness::run::{Profile, RunConfig};
use serde_json::Value;

/// Plans that expand to more runs than this are not expanded by the target (expansion is linear in
/// the run count, and a config may ask for 10^18 seeds).
const MAX_EXPANDED_RUNS: u64 = 4096;

/// The two service configurations every stream is served by: the defaults, and a bounded memory
/// with the built-in encoder, the similarity gate and dropped requeries.
fn stream_settings() -> [FilterSettings; 2] {
    [
        FilterSettings::default(),
        FilterSettings {
            admission: "similarity".into(),
            encoder: EncoderKind::MeanPool,
            capacity: Some(2),
            requery: RequeryPolicy::Drop,
            ..FilterSettings::default()
        },
    ]
}

/// The non-blank lines of a stream as `serve` must see them: split on `\n`, a trailing `\r`
/// stripped, blank meaning only ASCII whitespace. Each comes with its 1-based line number.
fn request_lines(data: &[u8]) -> Vec<(u64, &[u8])> {
    data.split(|&b| b == b'\n')
        .enumerate()
        .map(|(i, line)| (i as u64 + 1, line.strip_suffix(b"\r").unwrap_or(line)))
        .filter(|(_, line)| !line.iter().all(u8::is_ascii_whitespace))
        .collect()
}

/// Whether a JSON value holds a non-integer number (those need not survive a parse/print cycle
/// bit for bit, so the id echo is only compared exactly without them).
fn has_float(v: &Value) -> bool {
    match v {
        Value::Number(n) => n.is_f64(),
        Value::Array(a) => a.iter().any(has_float),
        Value::Object(o) => o.values().any(has_float),
        _ => false,
    }
}

/// A whole byte stream through `FilterService::serve`: it returns `Ok`, answers every non-blank
/// line with exactly one JSON object line, in order; error lines carry their input line number;
/// a request's `id` is echoed; and `stats` agrees with the successful inserts and decisions before
/// it (a rejected line changes nothing).
pub fn protocol_stream(data: &[u8]) {
    let requests = request_lines(data);
    for settings in stream_settings() {
        let capacity = settings.capacity.map_or(u64::MAX, |c| c as u64);
        // Fuzzed paths are never written or read: `save` and `load` answer errors here.
        let mut service = FilterService::new(settings)
            .expect("the stream settings are valid")
            .with_file_ops(false);
        let mut out = Vec::new();
        service
            .serve(data, &mut out)
            .expect("serving from memory into memory cannot fail");
        let out = String::from_utf8(out).expect("responses are UTF-8");
        let responses: Vec<&str> = match out.strip_suffix('\n') {
            Some(body) => body.split('\n').collect(),
            None => {
                assert!(
                    out.is_empty(),
                    "output does not end with a newline: {out:?}"
                );
                Vec::new()
            }
        };
        assert_eq!(
            responses.len(),
            requests.len(),
            "one response per non-blank line\ninput: {:?}\noutput: {out}",
            String::from_utf8_lossy(data)
        );
        let (mut stored, mut decided) = (0u64, 0u64);
        for (&(number, line), response) in requests.iter().zip(&responses) {
            let response: Value = serde_json::from_str(response)
                .unwrap_or_else(|e| panic!("response is not JSON ({e}): {response}"));
            let obj = response.as_object().expect("every response is an object");
            let request = std::str::from_utf8(line)
                .ok()
                .and_then(|text| serde_json::from_str::<Value>(text).ok());
            // The id is echoed exactly when the line is a JSON object with one.
            let id = request.as_ref().and_then(|r| r.get("id"));
            match id {
                Some(id) => {
                    let echoed = obj.get("id").expect("a request's id is echoed");
                    if !has_float(id) {
                        assert_eq!(echoed, id, "id echo of line {number}");
                    }
                }
                None => assert!(
                    !obj.contains_key("id"),
                    "an id appeared from nowhere on line {number}: {response}"
                ),
            }
            if let Some(error) = obj.get("error") {
                assert!(error.is_string(), "error is a message: {response}");
                assert_eq!(obj.get("line"), Some(&Value::from(number)), "{response}");
                continue;
            }
            let op = request
                .as_ref()
                .and_then(|r| r.get("op"))
                .and_then(Value::as_str)
                .expect("only a JSON request with an op succeeds");
            match op {
                "insert" => {
                    assert_eq!(obj.get("ok"), Some(&Value::Bool(true)), "{response}");
                    assert!(obj["stored_as"].is_u64(), "{response}");
                    stored += 1;
                    let size = obj.get("memory_size").and_then(Value::as_u64);
                    assert_eq!(size, Some(stored.min(capacity)), "{response}");
                }
                "decide" => {
                    assert!(obj.contains_key("decision"), "{response}");
                    decided += 1;
                    if !obj.get("stored_as").is_some_and(Value::is_null) {
                        assert!(obj["stored_as"].is_u64(), "{response}");
                        stored += 1;
                    }
                }
                "seed_demo" => {
                    stored += obj["stored"].as_u64().expect("a count of windows");
                    let size = obj.get("memory_size").and_then(Value::as_u64);
                    assert_eq!(size, Some(stored.min(capacity)), "{response}");
                }
                "filter_episode" => {
                    for block in obj["blocks"].as_array().expect("blocks") {
                        decided += u64::from(!block["decision"].is_null());
                        stored += u64::from(!block["stored_as"].is_null());
                    }
                    let size = obj.get("memory_size").and_then(Value::as_u64);
                    assert_eq!(size, Some(stored.min(capacity)), "{response}");
                }
                "stats" => {
                    let size = obj.get("memory_size").and_then(Value::as_u64);
                    assert_eq!(size, Some(stored.min(capacity)), "{response}");
                    let counts: u64 = obj
                        .get("decisions")
                        .and_then(Value::as_object)
                        .expect("stats counts decisions")
                        .values()
                        .map(|c| c.as_u64().expect("a count"))
                        .sum();
                    assert_eq!(counts, decided, "{response}");
                }
                other => panic!("op {other:?} succeeded: {response}"),
            }
        }
    }
}

/// An experiment config from arbitrary bytes: `ExperimentPlan::from_toml` returns `Ok` or `Err`;
/// a plan that loads serialises back to TOML that loads as an equal plan, and (when small enough)
/// expands into runs that all resolve.
pub fn experiment_config_from_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(plan) = ExperimentPlan::from_toml(text) else {
        return;
    };
    let config = plan.config();
    let again = toml::to_string(config).expect("a loaded config serialises to TOML");
    let back = ExperimentPlan::from_toml(&again)
        .unwrap_or_else(|e| panic!("its own TOML does not load ({e}):\n{again}"));
    assert_eq!(back, plan, "round trip through\n{again}");

    let per_seed = config.grid.iter().fold(0u64, |total, g| {
        let lens = [
            g.envs.len(),
            g.methods.len(),
            g.demos.len(),
            g.demo_noise.len(),
            g.feedback_noise.len(),
            g.rules.len(),
            g.noise_semantics.len(),
        ];
        total.saturating_add(lens.iter().fold(1u64, |n, &l| n.saturating_mul(l as u64)))
    });
    if per_seed.saturating_mul(config.seeds) > MAX_EXPANDED_RUNS {
        return;
    }
    for profile in Profile::ALL {
        let runs = plan.runs(None, profile);
        assert!(!runs.is_empty(), "a valid plan has runs");
        assert!(runs.len() as u64 <= per_seed * config.seeds);
        for run in &runs {
            run.resolve()
                .unwrap_or_else(|e| panic!("a run of a valid plan does not resolve: {e}"));
            // Results store their config as JSON and are found again by its hash (resume, report).
            let json = serde_json::to_string(run).expect("a run config serialises");
            let read: RunConfig = serde_json::from_str(&json)
                .unwrap_or_else(|e| panic!("a run config does not read back ({e}): {json}"));
            assert_eq!(&read, run);
            assert_eq!(config_hash(&read), config_hash(run));
        }
    }
}

/// Requests sent to a service built from fuzzed settings (with and without embeddings, two
/// dimensions, admitting decisions) so that settings that load are also exercised.
const PROBES: [&str; 10] = [
    r#"{"op":"insert","states":[[0,1]],"actions":[[1]],"embedding":[1,0]}"#,
    r#"{"op":"insert","states":[[0,1],[1,1]],"actions":[[1],[2]],"embedding":[0.9,0.1]}"#,
    r#"{"op":"decide","states":[[0,1]],"actions":[[5]],"embedding":[1,0],"admit":true}"#,
    r#"{"op":"decide","states":[[0,1],[1,1]],"actions":[[1],[9]],"admit":true}"#,
    r#"{"op":"insert","states":[[0,1]],"actions":[[1]]}"#,
    r#"{"op":"decide","states":[[0,1]],"actions":[[1]],"embedding":[1,0,0]}"#,
    r#"{"op":"seed_demo","states":[[0,1],[1,1],[2,1],[3,1]],"actions":[[1],[1],[1],[1]]}"#,
    r#"{"op":"filter_episode","states":[[0,1],[1,1],[2,1]],"actions":[[1],[5],[1]],"expert":[false,true,true]}"#,
    r#"{"op":"save","path":"/nonexistent/never-written.json"}"#,
    r#"{"op":"stats"}"#,
];

/// Filter settings from arbitrary bytes: `FilterSettings::from_toml` returns `Ok` or `Err`; settings
/// that load serialise back to TOML that loads as the same settings; a service built from them
/// (`Ok` or `Err`) answers requests with JSON objects.
pub fn filter_config_from_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(settings) = FilterSettings::from_toml(text) else {
        return;
    };
    let again = toml::to_string(&settings).expect("loaded settings serialise to TOML");
    // A value that overflowed to ±inf (or NaN) in f32 is written as such, and a settings file
    // with a non-finite number is refused by name: the round trip holds for finite settings.
    if again.contains("inf") || again.contains("nan") {
        return;
    }
    let back = FilterSettings::from_toml(&again)
        .unwrap_or_else(|e| panic!("their own TOML does not load ({e}):\n{again}"));
    // Thresholds may be NaN, so compare the re-serialised text; values when they are comparable.
    assert_eq!(toml::to_string(&back).expect("serialises"), again);
    #[allow(clippy::eq_op)]
    if settings == settings {
        assert_eq!(back, settings);
    }
    let Ok(service) = FilterService::new(settings) else {
        return;
    };
    let mut service = service.with_file_ops(false);
    for probe in PROBES {
        let response: Value =
            serde_json::from_str(&service.handle_line(probe)).expect("a response is JSON");
        assert!(response.is_object(), "{response}");
    }
}
