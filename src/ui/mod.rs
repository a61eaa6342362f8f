//! The operator page, served by the daemon itself (`ui.listen`, or `xtiond run --ui ADDR`;
//! off by default, loopback unless configured otherwise). No web server, no build step: the
//! page is one HTML file compiled into the binary.
//!
//! | endpoint | what |
//! |---|---|
//! | `GET /` | the page: live annotated image, detections table, status, parameter sliders |
//! | `GET /api/frame.png` | the next frame drawn as `xtiond snapshot` draws it (waits ≤ 1 s for it) |
//! | `GET /api/detections` | the latest detections, the JSON `xtiond watch --json` prints |
//! | `GET /api/status` | the latest status, as `xtiond status --json` |
//! | `GET /api/config` | the whole configuration in force, as JSON |
//! | `POST /api/set` | `key=value` lines (or a JSON object), as `xtiond set`: all or nothing |
//!
//! Detections, status and parameters go through the daemon's own iceoryx2 services (one
//! client thread, as any controller would). Only the picture needs what the services do not
//! carry (each object's pixels): the pipeline thread hands it over through the [`Tap`], and
//! only when a page is waiting for a picture.
//!
//! A slow or vanished browser never slows the pipeline: each connection has its own thread
//! with 5 s timeouts (at most [`MAX_CONNECTIONS`] at once; more get 503), drawing and encoding
//! happen there, and the pipeline never waits for the tap (see [`tap`]).
//!
//! `POST /api/set` changes what a robot does: it is refused (403) unless it carries the
//! header `X-Xtiond: 1`, which a page of another origin cannot send without the browser's
//! permission (CORS preflight, never granted here), and when an `Origin` header names another
//! site than the one served.

pub mod http;
pub mod tap;

pub use tap::Tap;

use crate::config::IpcConfig;
use http::{respond, respond_json, Request};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use xtiond_client::client::{detections_json, label_name_in};
use xtiond_client::transport::control::{ControlClient, OP_GET, OP_SET};
use xtiond_client::transport::detections::DetectionsSubscriber;
use xtiond_client::transport::labels::LabelsSubscriber;
use xtiond_client::transport::status::StatusSubscriber;

/// Connections served at once; more are answered 503 at once.
pub const MAX_CONNECTIONS: usize = 16;
/// How long `/api/frame.png` waits for the next frame before it serves the last one.
const FRAME_WAIT: Duration = Duration::from_secs(1);
const PAGE: &str = include_str!("page.html");
/// How long a control request may take: a change is checked (model files loaded within
/// their deadline, a frame tried) before the daemon answers.
const CALL_TIMEOUT: Duration = Duration::from_secs(12);

/// Errors starting the page.
#[derive(Debug, thiserror::Error)]
pub enum UiError {
    #[error("operator page: cannot listen on {addr} (ui.listen): {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("operator page: {0}")]
    Ipc(String),
    #[error("cannot start the operator page's {0} thread: {1}")]
    Spawn(&'static str, std::io::Error),
}

/// Bind the page's address (done first when the daemon starts, so a taken port fails the
/// start before any thread runs).
pub fn bind(addr: SocketAddr) -> Result<TcpListener, UiError> {
    TcpListener::bind(addr).map_err(|source| UiError::Bind { addr, source })
}

/// What the page needs from the process serving it: when to stop, and the tap the pipeline
/// hands pictures through. The daemon implements it; the page knows nothing else of it.
pub trait Host: Send + Sync + 'static {
    /// True once the page should stop serving (the daemon is stopping).
    fn stopping(&self) -> bool;
    /// The mailbox the pipeline thread fills with pictures.
    fn tap(&self) -> &Tap;
}

/// A control request from a connection thread to the IPC thread.
struct Call {
    op: u32,
    text: String,
    reply: mpsc::Sender<Result<(bool, u64, String), String>>,
}

/// What the IPC thread last read, for the connection threads.
struct Bridge {
    detections: Mutex<Option<serde_json::Value>>,
    status: Mutex<Option<serde_json::Value>>,
    calls: Mutex<mpsc::Sender<Call>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Bridge {
    /// Send a control request through the IPC thread and wait for its answer.
    fn call(&self, op: u32, text: &str) -> Result<(bool, u64, String), String> {
        let (tx, rx) = mpsc::channel();
        lock(&self.calls)
            .send(Call {
                op,
                text: text.to_string(),
                reply: tx,
            })
            .map_err(|_| "the page's IPC thread has stopped".to_string())?;
        rx.recv_timeout(CALL_TIMEOUT + Duration::from_secs(1))
            .map_err(|_| {
                format!(
                    "no answer from the control service within {} s",
                    CALL_TIMEOUT.as_secs() + 1
                )
            })?
    }
}

/// The running page: its address and threads.
pub struct Server {
    addr: SocketAddr,
    threads: Vec<JoinHandle<()>>,
}

impl Server {
    /// Serve the page on `listener` until `host` says stop; detections, status and
    /// parameters come from the services at `ipc`.
    pub fn start(
        listener: TcpListener,
        ipc: IpcConfig,
        host: Arc<dyn Host>,
    ) -> Result<Server, UiError> {
        let addr = listener
            .local_addr()
            .map_err(|e| UiError::Ipc(format!("listener address: {e}")))?;
        listener
            .set_nonblocking(true)
            .map_err(|source| UiError::Bind { addr, source })?;
        let (calls_tx, calls_rx) = mpsc::channel();
        let bridge = Arc::new(Bridge {
            detections: Mutex::new(None),
            status: Mutex::new(None),
            calls: Mutex::new(calls_tx),
        });
        let (ready_tx, ready_rx) = mpsc::channel();
        let ipc = {
            let (host, bridge) = (host.clone(), bridge.clone());
            std::thread::Builder::new()
                .name("xtiond-ui-ipc".into())
                .spawn(move || ipc_thread(&ipc, &*host, &bridge, calls_rx, ready_tx))
                .map_err(|e| UiError::Spawn("IPC", e))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = ipc.join();
                return Err(UiError::Ipc(e));
            }
            Err(_) => {
                let _ = ipc.join();
                return Err(UiError::Ipc("the IPC thread ended at start".into()));
            }
        }
        let accept = {
            std::thread::Builder::new()
                .name("xtiond-ui".into())
                .spawn(move || accept_loop(listener, &host, &bridge))
                .map_err(|e| UiError::Spawn("accept", e))?
        };
        tracing::info!("operator page on http://{addr}/");
        Ok(Server {
            addr,
            threads: vec![ipc, accept],
        })
    }

    /// The address it listens on (the real port when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Wait for its threads (they end once the daemon is stopping).
    pub fn join(self) {
        for t in self.threads {
            let _ = t.join();
        }
    }
}

fn ipc_thread(
    ipc: &IpcConfig,
    host: &dyn Host,
    bridge: &Bridge,
    calls: mpsc::Receiver<Call>,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let setup = (|| {
        let node =
            xtiond_client::transport::node(ipc, &format!("xtiond-ui-{}", std::process::id()))?;
        let det = DetectionsSubscriber::open(&node, ipc)?;
        let labels = LabelsSubscriber::open(&node, ipc)?;
        let status = StatusSubscriber::open(&node, ipc)?;
        let control = ControlClient::open(&node, ipc)?;
        Ok::<_, xtiond_client::transport::IpcError>((node, det, labels, status, control))
    })();
    let (_node, det, labels, status, control) = match setup {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            s
        }
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return;
        }
    };
    let mut names: Vec<String> = Vec::new();
    while !host.stopping() {
        let result = (|| {
            let mut last = det
                .receive_timeout(Duration::from_millis(50))?
                .map(|s| *s.payload());
            while let Some(s) = det.try_receive()? {
                last = Some(*s.payload());
            }
            if let Some(t) = labels.latest()? {
                names = t.names();
            }
            if let Some(d) = last {
                *lock(&bridge.detections) =
                    Some(detections_json(&d, |id| label_name_in(&names, id)));
            }
            if let Some(s) = status.latest()? {
                *lock(&bridge.status) = Some(s.to_json());
            }
            Ok::<_, xtiond_client::transport::IpcError>(())
        })();
        if let Err(e) = result {
            tracing::warn!("operator page: {e}");
            std::thread::sleep(Duration::from_millis(200));
        }
        while let Ok(call) = calls.try_recv() {
            let r = control
                .call(call.op, &call.text, CALL_TIMEOUT)
                .map_err(|e| e.to_string());
            let _ = call.reply.send(r);
        }
    }
}

fn accept_loop(listener: TcpListener, host: &Arc<dyn Host>, bridge: &Arc<Bridge>) {
    let active = Arc::new(AtomicUsize::new(0));
    while !host.stopping() {
        match listener.accept() {
            Ok((stream, _peer)) => {
                let _ = stream.set_nonblocking(false);
                if active.load(Ordering::SeqCst) >= MAX_CONNECTIONS {
                    let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
                    respond_json(
                        &stream,
                        503,
                        &serde_json::json!({"error": "too many connections"}),
                    );
                    continue;
                }
                active.fetch_add(1, Ordering::SeqCst);
                let (host, bridge, active2) = (host.clone(), bridge.clone(), active.clone());
                let spawned = std::thread::Builder::new()
                    .name("xtiond-ui-conn".into())
                    .spawn(move || {
                        serve(&stream, host.tap(), &bridge);
                        active2.fetch_sub(1, Ordering::SeqCst);
                    });
                if spawned.is_err() {
                    active.fetch_sub(1, Ordering::SeqCst);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => {
                tracing::warn!("operator page: accept: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

fn error_json(stream: &TcpStream, status: u16, msg: &str) {
    respond_json(
        stream,
        status,
        &serde_json::json!({"ok": false, "error": msg}),
    );
}

/// Answer one connection.
fn serve(stream: &TcpStream, tap: &Tap, bridge: &Bridge) {
    let req = match http::read_request(stream) {
        Ok(r) => r,
        Err(http::BadRequest(status, msg)) => return error_json(stream, status, &msg),
    };
    let get = req.method == "GET";
    match (req.path.as_str(), get, req.method == "POST") {
        ("/" | "/index.html", true, _) => respond(
            stream,
            200,
            "text/html; charset=utf-8",
            &[],
            PAGE.as_bytes(),
        ),
        ("/api/frame.png", true, _) => frame_png(stream, tap),
        ("/api/detections", true, _) => match lock(&bridge.detections).clone() {
            Some(v) => respond_json(stream, 200, &v),
            None => error_json(stream, 503, "no detections published yet"),
        },
        ("/api/status", true, _) => match lock(&bridge.status).clone() {
            Some(v) => respond_json(stream, 200, &v),
            None => error_json(stream, 503, "no status published yet"),
        },
        ("/api/config", true, _) => match bridge.call(OP_GET, "") {
            Ok((true, version, text)) => match toml::from_str::<toml::Table>(&text) {
                Ok(t) => respond_json(
                    stream,
                    200,
                    &serde_json::json!({"version": version, "config": t}),
                ),
                Err(e) => error_json(stream, 500, &format!("configuration is not TOML: {e}")),
            },
            Ok((false, _, text)) => error_json(stream, 409, &text),
            Err(e) => error_json(stream, 504, &e),
        },
        ("/api/set", _, true) => set(stream, &req, bridge),
        (
            "/" | "/index.html" | "/api/frame.png" | "/api/detections" | "/api/status"
            | "/api/config",
            _,
            _,
        )
        | ("/api/set", _, _) => {
            error_json(stream, 405, &format!("{} not allowed here", req.method))
        }
        _ => error_json(stream, 404, &format!("no such page: {}", req.path)),
    }
}

fn frame_png(stream: &TcpStream, tap: &Tap) {
    let Some((scene, n)) = tap.next_after(tap.count(), FRAME_WAIT) else {
        return error_json(stream, 503, "no frame processed yet");
    };
    match scene.render().to_png(true) {
        Ok(png) => respond(
            stream,
            200,
            "image/png",
            &[
                ("X-Frame-Index", scene.frame_index.to_string()),
                ("X-Scene", n.to_string()),
                ("X-Objects", scene.detections.num_objects.to_string()),
            ],
            &png,
        ),
        Err(e) => error_json(stream, 500, &e.to_string()),
    }
}

/// The body of `POST /api/set` as `key=value` lines: the text itself, or a JSON object.
fn assignments(body: &[u8]) -> Result<String, String> {
    let text = std::str::from_utf8(body).map_err(|_| "body is not UTF-8".to_string())?;
    if !text.trim_start().starts_with('{') {
        return Ok(text.to_string());
    }
    let v: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(text).map_err(|e| format!("body is not a JSON object: {e}"))?;
    Ok(v.iter()
        .map(|(k, v)| match v {
            serde_json::Value::String(s) => format!("{k}={s}"),
            other => format!("{k}={other}"),
        })
        .collect::<Vec<_>>()
        .join("\n"))
}

fn set(stream: &TcpStream, req: &Request, bridge: &Bridge) {
    if req.header("x-xtiond") != Some("1") {
        return error_json(
            stream,
            403,
            "POST /api/set needs the header `X-Xtiond: 1` (the page sends it)",
        );
    }
    if let (Some(origin), Some(host)) = (req.header("origin"), req.header("host")) {
        if origin != format!("http://{host}") {
            return error_json(
                stream,
                403,
                &format!("cross-origin request from {origin} refused"),
            );
        }
    }
    let text = match assignments(&req.body) {
        Ok(t) => t,
        Err(e) => return error_json(stream, 400, &e),
    };
    match bridge.call(OP_SET, &text) {
        Ok((true, version, applied)) => respond_json(
            stream,
            200,
            &serde_json::json!({"ok": true, "version": version, "applied": applied}),
        ),
        Ok((false, version, reason)) => respond_json(
            stream,
            409,
            &serde_json::json!({"ok": false, "version": version, "error": reason}),
        ),
        Err(e) => error_json(stream, 504, &e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_bodies_become_assignment_lines() {
        assert_eq!(
            assignments(b"segment.voxel_leaf=0.004\nclassify.threshold=0.6").unwrap(),
            "segment.voxel_leaf=0.004\nclassify.threshold=0.6"
        );
        let lines =
            assignments(br#"{"classify.threshold": 0.6, "segment.plane_mode": "single"}"#).unwrap();
        let mut l: Vec<&str> = lines.lines().collect();
        l.sort();
        assert_eq!(l, ["classify.threshold=0.6", "segment.plane_mode=single"]);
        assert!(assignments(b"{nope").is_err());
    }
}
