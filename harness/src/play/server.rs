//! The `play` web server: the session's clock, HTTP for the page and one WebSocket per viewer
//! (axum on tokio, loopback only).
//!
//! A clock thread owns the [`Runner`] and ticks it at the environment's rate against absolute
//! deadlines (50 Hz lander, 25 Hz Panda; a late tick is not made up by a burst). Every message is
//! serialised once and broadcast to every viewer; a viewer that falls behind skips frames, never
//! the session. Commands from the page reach the clock through a channel and take effect at the
//! next tick. `GET /` is the page, `GET /ws` the controlling socket (`/ws?view` a read-only one),
//! `GET /status` the totals as JSON. The session stops on Ctrl-C (SIGINT or SIGTERM) or after
//! `stop_after` episodes; then the running episode is written as partial and the learner filters
//! what it has.

use super::input::Command;
use super::runner::{Message, Runner, RunnerConfig, Totals};
use super::PlayError;
use axum::extract::ws::{Message as WsMessage, WebSocket, WebSocketUpgrade};
use axum::extract::{RawQuery, State};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

const INDEX_HTML: &str = include_str!("assets/index.html");
const PLAY_JS: &str = include_str!("assets/play.js");
/// three.js (npm `three`, MIT), bundled by `scripts/bundle-three.sh`: the Panda's 3-D view.
const THREE_JS: &str = include_str!("assets/three.min.js");

/// How to serve a session.
#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// The session.
    pub runner: RunnerConfig,
    /// Port on 127.0.0.1 (0: any free port).
    pub port: u16,
    /// Stop after this many finished episodes (`None`: until Ctrl-C).
    pub stop_after: Option<u64>,
    /// Set to stop the server from another thread (it is also set when the server stops).
    pub stop: Arc<AtomicBool>,
}

/// What the page needs besides the stream: kept for viewers who connect later.
#[derive(Debug, Default)]
struct History {
    hello: String,
    status: Option<Arc<str>>,
    /// The latest frame.
    frame: Option<Arc<str>>,
    /// The latest episode's decisions (the page shows the last episode's only).
    decisions: Option<Arc<str>>,
    rounds: Vec<Arc<str>>,
}

impl History {
    /// What a viewer receives on connecting, before the stream: hello, the learner's status and
    /// the latest frame first (the scene at once, however long the session has run), then the
    /// rounds and the latest episode's decisions. A decisions message of a long takeover is
    /// hundreds of kilobytes; the backlog once held the last 20 of them before any frame, and a
    /// page looked at in its first seconds (a one-shot headless screenshot) showed no scene.
    fn backlog(&self) -> Vec<Arc<str>> {
        std::iter::once(Arc::from(self.hello.as_str()))
            .chain(self.status.iter().cloned())
            .chain(self.frame.iter().cloned())
            .chain(self.rounds.iter().cloned())
            .chain(self.decisions.iter().cloned())
            .collect()
    }
}

#[derive(Clone)]
struct Shared {
    commands: mpsc::Sender<Command>,
    stream: broadcast::Sender<Arc<str>>,
    history: Arc<Mutex<History>>,
    totals: Arc<Mutex<Totals>>,
    /// Set when the session stops: every viewer's socket is closed then, so that a peer that
    /// never closes its end (a browser's network process outliving a killed browser) cannot keep
    /// the graceful shutdown waiting.
    stop: Arc<AtomicBool>,
}

/// The URL of a server on `addr`.
pub fn url(addr: SocketAddr) -> String {
    format!("http://{addr}/")
}

/// Serves a session until it stops; `on_ready` receives the bound address once the learner's
/// bootstrap is done and the page can connect. Returns the session's totals.
pub fn serve(
    options: ServerOptions,
    on_ready: impl FnOnce(SocketAddr, &std::path::Path),
) -> Result<Totals, PlayError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| PlayError::Config(format!("cannot start the async runtime: {e}")))?;
    let runner = Runner::start(options.runner.clone())?;
    let path = runner.path().to_path_buf();
    let (cmd_tx, cmd_rx) = mpsc::channel();
    let (stream, _) = broadcast::channel(1024);
    let header = runner.header().clone();
    let hello = serde_json::json!({
        "type": "hello",
        "env": header.env,
        "method": header.config.method,
        "rule": header.config.rule,
        "supervisor": header.supervisor,
        "step_hz": header.step_hz,
        "session": path.display().to_string(),
    })
    .to_string();
    let shared = Shared {
        commands: cmd_tx,
        stream: stream.clone(),
        history: Arc::new(Mutex::new(History {
            hello,
            ..History::default()
        })),
        totals: Arc::new(Mutex::new(Totals::default())),
        stop: options.stop.clone(),
    };
    let stop = options.stop.clone();
    let clock = {
        let (shared, stop) = (shared.clone(), stop.clone());
        let stop_after = options.stop_after;
        std::thread::Builder::new()
            .name("play-clock".into())
            .spawn(move || run_clock(runner, &cmd_rx, &shared, &stop, stop_after))
            .map_err(|e| PlayError::Config(format!("cannot start the clock thread: {e}")))?
    };
    let app = Router::new()
        .route("/", get(|| async { Html(INDEX_HTML) }))
        .route("/play.js", get(|| async { javascript(PLAY_JS) }))
        .route("/three.js", get(|| async { javascript(THREE_JS) }))
        .route("/ws", get(ws_handler))
        .route("/status", get(status))
        .with_state(shared);
    let result = runtime.block_on(async {
        let listener =
            tokio::net::TcpListener::bind(SocketAddr::from(([127, 0, 0, 1], options.port)))
                .await
                .map_err(|e| PlayError::Config(format!("cannot listen on port {}: {e}", options.port)))?;
        let addr = listener
            .local_addr()
            .map_err(|e| PlayError::Config(format!("no local address: {e}")))?;
        on_ready(addr, &path);
        let stopping = stop.clone();
        let shutdown = async move {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
            let mut tick = tokio::time::interval(Duration::from_millis(50));
            loop {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => break,
                    _ = async { match term.as_mut() { Some(t) => { t.recv().await; } None => std::future::pending::<()>().await } } => break,
                    _ = tick.tick() => if stopping.load(Ordering::Relaxed) { break },
                }
            }
            stopping.store(true, Ordering::Relaxed);
        };
        // Frames and commands are small messages: without TCP_NODELAY, Nagle's algorithm and
        // delayed acknowledgements hold them back by tens of milliseconds.
        let listener = axum::serve::ListenerExt::tap_io(listener, |tcp: &mut tokio::net::TcpStream| {
            let _ = tcp.set_nodelay(true);
        });
        axum::serve(listener, app)
            .with_graceful_shutdown(shutdown)
            .await
            .map_err(|e| PlayError::Config(format!("the server failed: {e}")))
    });
    stop.store(true, Ordering::Relaxed);
    let totals = clock
        .join()
        .map_err(|_| PlayError::Learner("the clock thread panicked".into()))?;
    runtime.shutdown_timeout(Duration::from_millis(200));
    result?;
    totals
}

fn run_clock(
    mut runner: Runner,
    commands: &mpsc::Receiver<Command>,
    shared: &Shared,
    stop: &AtomicBool,
    stop_after: Option<u64>,
) -> Result<Totals, PlayError> {
    let period = Duration::from_secs_f64(1.0 / runner.header().step_hz);
    let mut deadline = Instant::now();
    let publish = |m: &Message| -> Option<Arc<str>> {
        let text: Arc<str> = serde_json::to_string(m).ok()?.into();
        let _ = shared.stream.send(text.clone());
        Some(text)
    };
    let outcome = loop {
        if stop.load(Ordering::Relaxed) {
            break Ok(());
        }
        while let Ok(c) = commands.try_recv() {
            runner.command(c);
        }
        let messages = match runner.tick() {
            Ok(m) => m,
            Err(e) => break Err(e),
        };
        for m in &messages {
            let Some(text) = publish(m) else { continue };
            if let Ok(mut h) = shared.history.lock() {
                match m {
                    Message::Frame(_) => h.frame = Some(text),
                    Message::Decisions(_) => h.decisions = Some(text),
                    Message::Round(_) => h.rounds.push(text),
                    Message::Status { .. } => h.status = Some(text),
                    _ => {}
                }
            }
        }
        if let Ok(mut t) = shared.totals.lock() {
            *t = runner.totals();
        }
        if stop_after.is_some_and(|n| runner.totals().episodes >= n) {
            break Ok(());
        }
        deadline += period;
        let now = Instant::now();
        match deadline.checked_duration_since(now) {
            Some(wait) => std::thread::sleep(wait),
            None => deadline = now,
        }
    };
    stop.store(true, Ordering::Relaxed);
    let totals = runner.stop();
    outcome?;
    let totals = totals?;
    if let Ok(mut t) = shared.totals.lock() {
        *t = totals;
    }
    Ok(totals)
}

fn javascript(body: &'static str) -> Response {
    (
        [(
            axum::http::header::CONTENT_TYPE,
            "text/javascript; charset=utf-8",
        )],
        body,
    )
        .into_response()
}

async fn status(State(shared): State<Shared>) -> Response {
    let totals = shared.totals.lock().map(|t| *t).unwrap_or_default();
    (
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        serde_json::to_string(&totals).unwrap_or_default(),
    )
        .into_response()
}

async fn ws_handler(
    ws: WebSocketUpgrade,
    RawQuery(query): RawQuery,
    State(shared): State<Shared>,
) -> Response {
    let view_only =
        query.is_some_and(|q| q.split('&').any(|p| p == "view" || p.starts_with("view=")));
    ws.on_upgrade(move |socket| viewer(socket, shared, view_only))
}

async fn viewer(socket: WebSocket, shared: Shared, view_only: bool) {
    let (mut tx, mut rx) = socket.split();
    let mut stream = shared.stream.subscribe();
    let backlog = match shared.history.lock() {
        Ok(h) => h.backlog(),
        Err(_) => Vec::new(),
    };
    let send = async move {
        for text in backlog {
            if tx
                .send(WsMessage::Text(text.as_ref().into()))
                .await
                .is_err()
            {
                return;
            }
        }
        loop {
            match stream.recv().await {
                Ok(text) => {
                    if tx
                        .send(WsMessage::Text(text.as_ref().into()))
                        .await
                        .is_err()
                    {
                        return;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(_)) => continue,
                Err(broadcast::error::RecvError::Closed) => {
                    let _ = tx.close().await;
                    return;
                }
            }
        }
    };
    let commands = shared.commands.clone();
    let receive = async move {
        while let Some(Ok(msg)) = rx.next().await {
            let WsMessage::Text(text) = msg else {
                if matches!(msg, WsMessage::Close(_)) {
                    return;
                }
                continue;
            };
            if view_only {
                continue;
            }
            if let Ok(c) = serde_json::from_str::<Command>(text.as_str()) {
                if commands.send(c).is_err() {
                    return;
                }
            }
        }
    };
    let stopping = async {
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        while !shared.stop.load(Ordering::Relaxed) {
            tick.tick().await;
        }
    };
    tokio::select! {
        _ = send => {},
        _ = receive => {},
        _ = stopping => {},
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_viewer_gets_the_scene_before_a_large_backlog() {
        // A long session: many rounds, many large decisions, a frame after each.
        let big = format!(
            r#"{{"type":"decisions","blocks":"{}"}}"#,
            "x".repeat(400_000)
        );
        let mut h = History {
            hello: r#"{"type":"hello"}"#.into(),
            ..History::default()
        };
        for i in 0..120 {
            h.status = Some(Arc::from(r#"{"type":"status"}"#));
            if i % 6 == 0 {
                h.rounds
                    .push(Arc::from(format!(r#"{{"type":"round","i":{i}}}"#)));
            }
            h.decisions = Some(Arc::from(big.as_str()));
            h.frame = Some(Arc::from(format!(r#"{{"type":"frame","episode":{i}}}"#)));
        }
        let backlog = h.backlog();
        let kind = |m: &str| {
            serde_json::from_str::<serde_json::Value>(m).unwrap()["type"]
                .as_str()
                .unwrap()
                .to_string()
        };
        let kinds: Vec<String> = backlog.iter().map(|m| kind(m)).collect();
        assert_eq!(kinds[..3], ["hello", "status", "frame"]);
        assert!(backlog[2].contains(r#""episode":119"#), "the latest frame");
        let before_frame: usize = backlog[..2].iter().map(|m| m.len()).sum();
        assert!(
            before_frame < 1_000,
            "{before_frame} bytes before the scene"
        );
        assert_eq!(
            kinds.iter().filter(|k| *k == "decisions").count(),
            1,
            "only the latest decisions: the page shows the last episode"
        );
        assert_eq!(kinds.iter().filter(|k| *k == "round").count(), 20);
    }
}
