//! End to end: `consistency-il play` on 127.0.0.1 with an ephemeral port, driven by a real headless
//! Chromium over the DevTools protocol with a scripted supervisor that presses keys. Checks that
//! the page renders (a screenshot, not blank), that takeovers happen and are filtered, that the
//! session file is written and `replay` reproduces its decisions exactly, and that closing the tab
//! and dropping the browser's connection lose no finished episode.
//!
//! Needs Debian's `chromium` (`apt-get install chromium`; `.ci/run` installs it). Without it the
//! test prints SKIPPED and returns, except under CI (`CI` set), where it fails.

use futures_util::{SinkExt, StreamExt};
use harness::play::dataset::read_session;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

const CHROMIUM: &str = "/usr/bin/chromium";
const BIN: &str = env!("CARGO_BIN_EXE_consistency-il");

/// Kills a child process when dropped (a failed assertion leaves no server or browser behind).
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

struct Cdp {
    ws: tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
    id: u64,
}

impl Cdp {
    async fn call(&mut self, method: &str, params: Value) -> Value {
        self.id += 1;
        let id = self.id;
        let text = json!({"id": id, "method": method, "params": params}).to_string();
        self.ws.send(Message::Text(text.into())).await.unwrap();
        loop {
            let msg = tokio::time::timeout(Duration::from_secs(30), self.ws.next())
                .await
                .unwrap_or_else(|_| panic!("no answer to {method}"))
                .expect("the DevTools socket closed")
                .unwrap();
            if let Message::Text(t) = msg {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["id"] == id {
                    assert!(v.get("error").is_none(), "{method}: {v}");
                    return v["result"].clone();
                }
            }
        }
    }

    async fn eval(&mut self, expr: &str) -> Value {
        self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true}),
        )
        .await["result"]["value"]
            .clone()
    }

    async fn key(&mut self, kind: &str, key: &str, code: &str, vk: u32) {
        let mut p = json!({"type": kind, "key": key, "code": code, "windowsVirtualKeyCode": vk});
        if kind == "keyDown" && key.len() == 1 {
            p["text"] = json!(key);
        }
        self.call("Input.dispatchKeyEvent", p).await;
    }

    async fn press(&mut self, key: &str, code: &str, vk: u32) {
        self.key("keyDown", key, code, vk).await;
        self.key("keyUp", key, code, vk).await;
    }

    /// Waits until `expr` is truthy in the page.
    async fn wait_for(&mut self, expr: &str, what: &str, limit: Duration) {
        let start = Instant::now();
        loop {
            if self.eval(expr).await.as_bool() == Some(true) {
                return;
            }
            assert!(start.elapsed() < limit, "timed out waiting for {what}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

/// `GET path` from 127.0.0.1:`port` (the body; empty when the server does not answer in time).
/// Reads the headers, then exactly `Content-Length` bytes: Chromium's DevTools server keeps the
/// connection open after its answer, so reading to the end would wait forever.
fn http_get(port: u16, path: &str) -> String {
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return String::new();
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
    if write!(s, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n").is_err() {
        return String::new();
    }
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        let text = String::from_utf8_lossy(&buf);
        if let Some((head, body)) = text.split_once("\r\n\r\n") {
            let length = head
                .lines()
                .find_map(|l| {
                    let (k, v) = l.split_once(':')?;
                    k.eq_ignore_ascii_case("content-length")
                        .then(|| v.trim().parse::<usize>().ok())?
                })
                .unwrap_or(0);
            if body.len() >= length {
                return body[..length].to_string();
            }
        }
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => return String::new(),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    }
}

/// A screenshot's pixels: (width, height, RGBA).
fn decode_png(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let mut decoder = png::Decoder::new(bytes);
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let rgba: Vec<u8> = buf[..info.buffer_size()]
        .chunks(channels)
        .flat_map(|p| match channels {
            4 => [p[0], p[1], p[2], p[3]],
            3 => [p[0], p[1], p[2], 255],
            _ => [p[0], p[0], p[0], 255],
        })
        .collect();
    (info.width, info.height, rgba)
}

fn lines_until(reader: &mut impl BufRead, needle: &str, limit: Duration) -> String {
    let start = Instant::now();
    let mut line = String::new();
    loop {
        line.clear();
        let n = reader.read_line(&mut line).unwrap();
        assert!(n > 0, "the stream ended before {needle:?}");
        if line.contains(needle) {
            return line.trim().to_string();
        }
        assert!(start.elapsed() < limit, "timed out waiting for {needle:?}");
    }
}

#[test]
fn a_scripted_supervisor_in_headless_chromium_takes_over_and_loses_no_episode() {
    if !Path::new(CHROMIUM).exists() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install Debian's chromium (apt-get install chromium)"
        );
        eprintln!("SKIPPED: {CHROMIUM} not found; install Debian's chromium to run this test");
        return;
    }
    let dir = std::env::temp_dir().join(format!("cil-play-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let session = dir.join("session.jsonl");

    // The server: a person supervisor (the scripted one below), a small quick learner.
    let mut server = Guard(
        Command::new(BIN)
            .args(["play", "--env", "lander", "--port", "0", "--demos", "4"])
            .args(["--set", "ensemble.hidden=32", "--set", "critic.hidden=32"])
            .args([
                "--set",
                "eval_episodes=1",
                "--set",
                "steps_per_iteration=150",
            ])
            .args([
                "--set",
                "bc_initial_steps=60",
                "--set",
                "bc_steps_per_iteration=30",
            ])
            .args([
                "--set",
                "critic_initial_steps=20",
                "--set",
                "critic_steps_per_iteration=10",
            ])
            .args(["--set", "encoder_steps=10", "--set", "segment_len=8"])
            // Requeried blocks are replayed for relabelling; a fixed step threshold and a
            // requery from the first outlier on make one likely on the first takeovers.
            .args(["--requery", "expert", "--set", "consensus.noise_kappa=0"])
            .args([
                "--set",
                "consensus.tau_a=1.5",
                "--set",
                "consensus.chunk_frac=0.01",
            ])
            .args(["--set", "consensus.chunk_support=1"])
            .arg("--out")
            .arg(&session)
            .stdout(Stdio::piped())
            // The server's log stays beside the session when the test fails.
            .stderr(std::fs::File::create(dir.join("server.log")).unwrap())
            .spawn()
            .unwrap(),
    );
    let mut stdout = BufReader::new(server.0.stdout.take().unwrap());
    let url = lines_until(&mut stdout, "http://127.0.0.1:", Duration::from_secs(120));
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");

    let profile = dir.join("chromium-profile");
    let mut chromium = Guard(
        Command::new(CHROMIUM)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-port=0",
                "--window-size=1280,900",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg(&url)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut stderr = BufReader::new(chromium.0.stderr.take().unwrap());
    let devtools = lines_until(
        &mut stderr,
        "DevTools listening on ws://",
        Duration::from_secs(60),
    );
    // Keep draining Chromium's log so it never blocks on a full pipe.
    std::thread::spawn(move || for _ in stderr.lines() {});
    let port: u16 = devtools
        .split("127.0.0.1:")
        .nth(1)
        .and_then(|s| s.split('/').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no port in {devtools:?}"));
    let start = Instant::now();
    let page = loop {
        let body = http_get(port, "/json/list");
        let targets: Value = serde_json::from_str(&body).unwrap_or(Value::Null);
        let page = targets
            .as_array()
            .and_then(|t| t.iter().find(|t| t["type"] == "page").cloned());
        if let Some(page) = page {
            break page;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no page target: {body:?}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let page_ws = page["webSocketDebuggerUrl"].as_str().unwrap().to_string();

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let (screenshot, relabelled) = runtime.block_on(async {
        let (ws, _) = tokio_tungstenite::connect_async(&page_ws).await.unwrap();
        let mut cdp = Cdp { ws, id: 0 };
        cdp.wait_for(
            "typeof frame !== 'undefined' && frame !== null",
            "frames from the server",
            Duration::from_secs(60),
        )
        .await;
        // Three takeovers of about 20 steps, each ended by a reset: three finished episodes
        // (up to three more until the filter has requeried a block for relabelling).
        let mut relabelled = 0;
        for round in 0..6 {
            if round >= 3 && relabelled > 0 {
                break;
            }
            cdp.press("t", "KeyT", 84).await;
            cdp.wait_for(
                "frame.control === 'supervisor'",
                "the takeover",
                Duration::from_secs(30),
            )
            .await;
            let episode = cdp.eval("frame.episode").await.as_u64().unwrap();
            cdp.key("keyDown", "ArrowUp", "ArrowUp", 38).await;
            tokio::time::sleep(Duration::from_millis(250)).await;
            cdp.key("keyUp", "ArrowUp", "ArrowUp", 38).await;
            cdp.key("keyDown", "ArrowLeft", "ArrowLeft", 37).await;
            tokio::time::sleep(Duration::from_millis(200)).await;
            cdp.key("keyUp", "ArrowLeft", "ArrowLeft", 37).await;
            cdp.press("h", "KeyH", 72).await;
            tokio::time::sleep(Duration::from_millis(100)).await;
            cdp.press("r", "KeyR", 82).await;
            // Every finished episode (the takeover's may have ended before the reset, and the
            // reset then ended the next one) up to the one now running.
            tokio::time::sleep(Duration::from_millis(150)).await;
            let episode = cdp.eval("frame.episode").await.as_u64().unwrap().max(episode + 1) - 1;
            // The filter's decisions on the episode; first, the filter may ask to relabel a
            // requeried block: its replay waits, holding a control key starts it, and the
            // held key labels every replayed step.
            loop {
                cdp.wait_for(
                    &format!(
                        "(lastDecision !== null && lastDecision.index >= {episode}) || frame.control === 'relabel'"
                    ),
                    "the filter's decisions on the episode",
                    Duration::from_secs(60),
                )
                .await;
                if cdp.eval("frame.control === 'relabel'").await.as_bool() != Some(true) {
                    break;
                }
                cdp.wait_for(
                    "frame.relabel.waiting && document.getElementById('cue').textContent.includes('relabel steps')",
                    "the relabel cue",
                    Duration::from_secs(30),
                )
                .await;
                cdp.eval("window.replayed = frame.relabel.episode + ':' + frame.relabel.start")
                    .await;
                cdp.key("keyDown", "ArrowRight", "ArrowRight", 39).await;
                // The replay ends, or the next requeried block's replay starts waiting.
                cdp.wait_for(
                    "frame.control !== 'relabel' || frame.relabel.episode + ':' + frame.relabel.start !== window.replayed",
                    "the end of the replay",
                    Duration::from_secs(30),
                )
                .await;
                cdp.key("keyUp", "ArrowRight", "ArrowRight", 39).await;
                relabelled += 1;
            }
        }
        let shown = cdp
            .eval("document.getElementById('decinfo').textContent")
            .await;
        assert!(
            shown.as_str().unwrap().contains("labels offered"),
            "{shown}"
        );
        let rows = cdp
            .eval("document.querySelectorAll('#blocks tbody tr').length")
            .await;
        assert!(rows.as_u64().unwrap() >= 1, "{rows}");
        // A takeover then a screenshot of the page in that state.
        cdp.press("t", "KeyT", 84).await;
        cdp.key("keyDown", "ArrowUp", "ArrowUp", 38).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let shot = cdp
            .call("Page.captureScreenshot", json!({"format": "png"}))
            .await;
        cdp.key("keyUp", "ArrowUp", "ArrowUp", 38).await;
        use base64::Engine as _;
        let png = base64::engine::general_purpose::STANDARD
            .decode(shot["data"].as_str().unwrap())
            .unwrap();
        // Close the tab.
        let _ = cdp.call("Page.close", json!({})).await;
        (png, relabelled)
    });
    let shot_path: PathBuf = dir.join("screenshot.png");
    std::fs::write(&shot_path, &screenshot).unwrap();
    let (w, h, rgba) = decode_png(&screenshot);
    assert!(w >= 800 && h >= 600, "{w}x{h}");
    let colours: std::collections::HashSet<&[u8]> = rgba.chunks(4).collect();
    assert!(
        colours.len() > 200,
        "a blank page ({} colours)",
        colours.len()
    );
    // The scene canvas (the top left, below the header): terrain and lander, not background only.
    let scene_px = (60..420)
        .flat_map(|y| (20..640).map(move |x| (x, y)))
        .filter(|&(x, y)| {
            let i = ((y * w + x) * 4) as usize;
            let p = &rgba[i..i + 3];
            p.iter().map(|&v| u32::from(v)).sum::<u32>() > 300
        })
        .count();
    assert!(
        scene_px > 5_000,
        "the scene looks empty ({scene_px} bright pixels)"
    );

    // The tab is closed: every finished episode is on disk while the server still runs.
    std::thread::sleep(Duration::from_millis(500));
    let before = read_session(&session).unwrap();
    assert!(
        before.episodes.len() >= 3,
        "{} episodes",
        before.episodes.len()
    );
    let supervised: usize = before.episodes.iter().map(|e| e.supervised_steps()).sum();
    assert!(supervised >= 20, "{supervised} supervised steps");
    assert!(before
        .episodes
        .iter()
        .flat_map(|e| e.inputs.iter().flatten())
        .any(|i| i.keys.iter().any(|k| k == "ArrowUp")));
    // The browser goes away without closing its sockets, then the server stops (Ctrl-C).
    let _ = chromium.0.kill();
    let _ = chromium.0.wait();
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: signalling a child process this test started, by its id.
    unsafe {
        libc::kill(server.0.id() as i32, libc::SIGINT);
    }
    let start = Instant::now();
    while server.0.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the server did not stop"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let after = read_session(&session).unwrap();
    assert!(after.episodes.len() >= before.episodes.len());
    assert_eq!(
        &after.episodes[..before.episodes.len()],
        &before.episodes[..],
        "finished episodes are kept as written"
    );
    assert!(after.partial.len() <= 1);
    assert_eq!(
        after.decisions.len(),
        after.episodes.len(),
        "every finished episode was filtered"
    );
    let decided = after
        .decisions
        .iter()
        .filter(|d| d.labels.offered > 0)
        .count();
    assert!(
        decided >= 3,
        "{decided} episodes with takeovers were filtered"
    );

    // Every requeried block the page replayed was relabelled with the held key, recorded beside
    // the original labels, and admitted instead of them.
    // (A replay that waited while the script pressed H, handing back after a takeover the
    // episode's end had cut short, was declined: recorded without labels, its block dropped.)
    let (answered, declined): (Vec<_>, Vec<_>) =
        after.relabels.iter().partition(|r| r.actions.is_some());
    assert_eq!(answered.len(), relabelled, "one record per replay");
    assert!(relabelled >= 1, "no block was requeried for relabelling");
    for r in declined {
        assert!(r.inputs.is_empty(), "declined before it started");
        let d = after.decisions.iter().find(|d| d.index == r.index).unwrap();
        assert!(d
            .blocks
            .iter()
            .any(|b| b["start"] == r.start && b["outcome"] == "requery_dropped"));
    }
    for r in answered {
        let labels = r.actions.as_ref().unwrap();
        assert_eq!(labels.len(), r.len);
        assert!(labels.iter().all(|a| a == &[-1.0, 1.0]), "{labels:?}");
        assert!(r
            .inputs
            .iter()
            .all(|i| i.as_ref().is_some_and(|i| i.keys == ["ArrowRight"])));
        let d = after.decisions.iter().find(|d| d.index == r.index).unwrap();
        assert!(d
            .blocks
            .iter()
            .any(|b| b["start"] == r.start && b["outcome"] == "requery_answered"));
    }

    let replay = Command::new(BIN)
        .arg("replay")
        .arg(&session)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&replay.stdout);
    assert!(
        replay.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let n = after.decisions.len();
    assert!(
        text.contains(&format!(
            "recorded decisions: {n} of {n} episodes identical"
        )),
        "{text}"
    );
    if let Ok(keep) = std::env::var("CIL_PLAY_SCREENSHOT") {
        std::fs::copy(&shot_path, keep).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}
