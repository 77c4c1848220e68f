//! The `filter` service's `load` refuses a snapshot whose payload changed after it was written (a
//! label 0.5 → 1.5), an absurd capacity, unnormalised embeddings and a version-1 snapshot, each
//! with its reason, and every refused load leaves the memory as it was: saving it again gives the
//! same bytes (issue 32, defect 4).

use consistency_core::MemorySnapshot;
use serde_json::{json, Value};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

/// Runs one `filter` service on `requests` and returns its responses.
fn serve(requests: &[Value]) -> Vec<Value> {
    let mut child = Command::new(BIN)
        .args(["filter", "--rule", "consensus", "--encoder", "context"])
        .args(["--set", "segment_len=4"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    for r in requests {
        writeln!(stdin, "{r}").unwrap();
    }
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn write(path: &Path, v: &Value) {
    std::fs::write(path, v.to_string()).unwrap();
}

/// `v` with a checksum that matches its (changed) payload.
fn sealed(v: &Value) -> Value {
    let s: MemorySnapshot = serde_json::from_value(v.clone()).unwrap();
    serde_json::to_value(s.with_checksum()).unwrap()
}

#[test]
fn a_refused_load_names_its_reason_and_leaves_the_memory_intact() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("snap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let states: Vec<Vec<f32>> = (0..24).map(|t| vec![t as f32 * 0.1, 1.0]).collect();
    let actions = vec![vec![0.5f32]; 24];
    let saved = dir.join("saved.json");
    let r = serve(&[
        json!({"op": "seed_demo", "states": states, "actions": actions}),
        json!({"op": "save", "path": saved}),
    ]);
    assert_eq!(r[1]["memory_size"], 6, "{r:?}");
    let original: Value = serde_json::from_slice(&std::fs::read(&saved).unwrap()).unwrap();
    assert_eq!(original["version"], 2);

    let mut label = original.clone();
    label["entries"][2]["segment"]["actions"][1] = json!(1.5);
    let mut capacity = original.clone();
    capacity["capacity"] = json!(u64::MAX);
    let mut norm = original.clone();
    for x in norm["entries"][0]["embedding"].as_array_mut().unwrap() {
        *x = json!(x.as_f64().unwrap() * 2.0);
    }
    let mut v1 = original.clone();
    v1["version"] = json!(1);
    v1.as_object_mut().unwrap().remove("checksum");
    let cases = [
        ("label.json", label, "checksum mismatch"),
        ("capacity.json", sealed(&capacity), "above the limit"),
        ("norm.json", sealed(&norm), "embedding norm"),
        ("v1.json", v1, "unsupported snapshot version 1"),
    ];
    let mut requests = vec![json!({"op": "load", "path": saved})];
    for (name, v, _) in &cases {
        write(&dir.join(name), v);
        requests.push(json!({"op": "load", "path": dir.join(name)}));
    }
    let again = dir.join("again.json");
    requests.push(json!({"op": "stats"}));
    requests.push(json!({"op": "save", "path": again}));
    let r = serve(&requests);
    assert_eq!(r[0]["memory_size"], 6, "{:?}", r[0]);
    for (i, (name, _, reason)) in cases.iter().enumerate() {
        let e = r[i + 1]["error"].as_str().unwrap_or_default();
        assert!(e.contains(reason), "{name}: {:?}", r[i + 1]);
    }
    assert_eq!(r[cases.len() + 1]["memory_size"], 6);
    assert_eq!(
        std::fs::read(&again).unwrap(),
        std::fs::read(&saved).unwrap(),
        "the memory after the refused loads is the one loaded first"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
