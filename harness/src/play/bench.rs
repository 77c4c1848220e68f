//! `consistency-il bench play`: key-to-step latency on the loopback, and frames delivered to
//! concurrent viewers, against a real `play` server.
//!
//! A controlling client takes over and changes its input every 37 ms (a period that does not lock
//! onto the clock's), each change with a new `seq`; its latency is the time from sending the
//! change to receiving the first frame whose `ack` shows that a step used it. Meanwhile `viewers`
//! read-only clients count the frames they receive.

use super::runner::RunnerConfig;
use super::server::{serve, ServerOptions};
use super::PlayError;
use crate::env::EnvKind;
use crate::run::RunConfig;
use futures_util::{SinkExt, StreamExt};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// What the bench measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlayBench {
    /// Environment.
    pub env: EnvKind,
    /// The session's control rate.
    pub step_hz: f64,
    /// Seconds measured.
    pub seconds: f64,
    /// Input changes sent (and answered).
    pub inputs: usize,
    /// Key-to-step latency, ms: median.
    pub latency_p50_ms: f64,
    /// 95th percentile.
    pub latency_p95_ms: f64,
    /// Maximum.
    pub latency_max_ms: f64,
    /// Read-only viewers.
    pub viewers: usize,
    /// The fewest frames per second any viewer received.
    pub viewer_fps_min: f64,
    /// The most.
    pub viewer_fps_max: f64,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Runs a `play` server for `config` (a person supervisor: the bench's client) on a free port
/// and measures `seconds` of input changes with `viewers` viewers. The session file goes to the
/// temporary folder and is removed.
pub fn bench_play(config: RunConfig, seconds: f64, viewers: usize) -> Result<PlayBench, PlayError> {
    let env = config.env;
    let out = std::env::temp_dir().join(format!(
        "consistency-il-bench-play-{}-{}.jsonl",
        std::process::id(),
        env
    ));
    let _ = std::fs::remove_file(&out);
    let stop = Arc::new(AtomicBool::new(false));
    let options = ServerOptions {
        runner: RunnerConfig {
            config,
            robot: None,
            out: out.clone(),
            synchronous: false,
        },
        port: 0,
        stop_after: None,
        stop: stop.clone(),
    };
    let (addr_tx, addr_rx) = std::sync::mpsc::channel();
    let server = std::thread::spawn(move || {
        serve(options, |addr, _| {
            let _ = addr_tx.send(addr);
        })
    });
    let Ok(addr) = addr_rx.recv() else {
        let e = server
            .join()
            .map_err(|_| PlayError::Learner("the server panicked".into()))?;
        return Err(e
            .err()
            .unwrap_or_else(|| PlayError::Config("the server did not start".into())));
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| PlayError::Config(format!("cannot start the async runtime: {e}")))?;
    let measured = runtime.block_on(measure(addr, env, seconds, viewers));
    stop.store(true, Ordering::Relaxed);
    let served = server
        .join()
        .map_err(|_| PlayError::Learner("the server panicked".into()))?;
    let _ = std::fs::remove_file(&out);
    served?;
    measured
}

async fn measure(
    addr: std::net::SocketAddr,
    env: EnvKind,
    seconds: f64,
    viewers: usize,
) -> Result<PlayBench, PlayError> {
    let fail =
        |e: tokio_tungstenite::tungstenite::Error| PlayError::Config(format!("bench client: {e}"));
    let ws_url = format!("ws://{addr}/ws");
    let step_hz = super::step_hz(env);
    let warmup = Duration::from_secs(1);
    let window = Duration::from_secs_f64(seconds.max(1.0));
    let mut counters = Vec::new();
    for _ in 0..viewers {
        let (mut socket, _) =
            tokio_tungstenite::connect_async_with_config(format!("{ws_url}?view"), None, true)
                .await
                .map_err(fail)?;
        counters.push(tokio::spawn(async move {
            let start = Instant::now();
            let mut frames = 0u64;
            while let Ok(Some(Ok(msg))) =
                tokio::time::timeout(Duration::from_secs(2), socket.next()).await
            {
                let t = start.elapsed();
                if t > warmup + window {
                    break;
                }
                if let Message::Text(text) = msg {
                    if t > warmup && text.as_str().starts_with("{\"type\":\"frame\"") {
                        frames += 1;
                    }
                }
            }
            frames
        }));
    }
    let (socket, _) = tokio_tungstenite::connect_async_with_config(&ws_url, None, true)
        .await
        .map_err(fail)?;
    let (mut tx, mut rx) = socket.split();
    let keys = match env {
        EnvKind::Lander => ["ArrowUp", "ArrowLeft"],
        EnvKind::Panda => ["ArrowUp", "w"],
    };
    let start = Instant::now();
    let mut sent: Vec<(u64, Instant)> = Vec::new();
    let mut latencies = Vec::new();
    let mut seq = 1u64;
    tx.send(Message::Text(r#"{"op":"take","seq":1}"#.into()))
        .await
        .map_err(fail)?;
    let mut next_send = Instant::now() + Duration::from_millis(37);
    while start.elapsed() < warmup + window {
        tokio::select! {
            msg = rx.next() => {
                let Some(Ok(Message::Text(text))) = msg else { continue };
                let Ok(v) = serde_json::from_str::<serde_json::Value>(text.as_str()) else { continue };
                if v["type"] != "frame" { continue }
                let ack = v["ack"].as_u64().unwrap_or(0);
                let now = Instant::now();
                sent.retain(|&(s, t0)| {
                    if s <= ack {
                        if t0 - start > warmup { latencies.push((now - t0).as_secs_f64() * 1e3); }
                        false
                    } else { true }
                });
            }
            _ = tokio::time::sleep_until(next_send.into()) => {
                seq += 1;
                let held = if seq.is_multiple_of(2) { format!("[\"{}\"]", keys[(seq / 2 % 2) as usize]) } else { "[]".into() };
                let text = format!(r#"{{"op":"input","seq":{seq},"keys":{held}}}"#);
                tx.send(Message::Text(text.into())).await.map_err(fail)?;
                sent.push((seq, Instant::now()));
                next_send += Duration::from_millis(37);
            }
        }
    }
    let _ = tx.close().await;
    let mut fps = Vec::new();
    for c in counters {
        let frames = c
            .await
            .map_err(|e| PlayError::Config(format!("a viewer failed: {e}")))?;
        fps.push(frames as f64 / window.as_secs_f64());
    }
    latencies.sort_by(f64::total_cmp);
    Ok(PlayBench {
        env,
        step_hz,
        seconds: window.as_secs_f64(),
        inputs: latencies.len(),
        latency_p50_ms: percentile(&latencies, 0.5),
        latency_p95_ms: percentile(&latencies, 0.95),
        latency_max_ms: latencies.last().copied().unwrap_or(f64::NAN),
        viewers,
        viewer_fps_min: fps.iter().copied().fold(f64::INFINITY, f64::min),
        viewer_fps_max: fps.iter().copied().fold(0.0, f64::max),
    })
}
