//! A request that stores nothing (a read-only `decide`, a rejected request) fixes no dimension:
//! with a built-in encoder, a later `seed_demo` of another shape still creates the memory
//! (issue 32, defect 8).

use std::io::Write;
use std::process::{Command, Stdio};

fn serve(encoder: &str, lines: &[&str]) -> Vec<serde_json::Value> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_consistency-il"))
        .args(["filter", "--encoder", encoder, "--set", "segment_len=1"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    for l in lines {
        writeln!(stdin, "{l}").unwrap();
    }
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn a_read_only_decide_on_an_empty_memory_fixes_no_dimension() {
    for encoder in ["mean-pool", "context"] {
        let r = serve(
            encoder,
            &[
                r#"{"op":"decide","states":[[0.1,0.2]],"actions":[[1.0]]}"#,
                // Rejected (ragged actions) after the encoder could be built: fixes nothing either.
                r#"{"op":"filter_episode","states":[[0.1,0.2,0.3,0.4]],"actions":[[1.0,2.0]],"expert":[true,true]}"#,
                r#"{"op":"stats"}"#,
                r#"{"op":"seed_demo","states":[[0.1,0.2,0.3],[0.3,0.2,0.1]],"actions":[[1.0],[1.0]]}"#,
                r#"{"op":"decide","states":[[0.1,0.2,0.3]],"actions":[[1.0]]}"#,
            ],
        );
        assert_eq!(r[0]["reason"], "empty_memory", "{encoder}: {}", r[0]);
        assert!(r[1].get("error").is_some(), "{encoder}: {}", r[1]);
        assert_eq!(r[2]["memory_size"], 0, "{encoder}");
        assert_eq!(r[3]["memory_size"], 2, "{encoder}: {}", r[3]);
        assert!(r[4].get("error").is_none(), "{encoder}: {}", r[4]);
        // Once the memory exists, its shape holds.
        let r = serve(
            encoder,
            &[
                r#"{"op":"seed_demo","states":[[0.1,0.2,0.3],[0.3,0.2,0.1]],"actions":[[1.0],[1.0]]}"#,
                r#"{"op":"decide","states":[[0.1,0.2]],"actions":[[1.0]]}"#,
            ],
        );
        assert!(r[1].get("error").is_some(), "{encoder}: {}", r[1]);
    }
}
