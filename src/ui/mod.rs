//! The operator page, served by the daemon itself (`ui.listen`, or `xtiond run --ui ADDR`;
//! off by default, loopback unless configured otherwise). No web server, no build step: the
//! page is one HTML file compiled into the binary.
//!
//! | endpoint | what |
//! |---|---|
//! | `GET /` | the page: live annotated image, detections table, status, parameter sliders |
//! | `GET /api/frame.png` | the next frame drawn as `xtiond snapshot` draws it (waits ≤ 1 s for it) |
//! | `GET /api/detections` | the latest detections, the JSON `xtiond watch --json` prints |
//! | `GET /api/objects` | the objects of the last picture served: as detections, with each one's drawn `pixel_box` and `label_box` and its `top_classes` |
//! | `GET /api/status` | the latest status, as `xtiond status --json` |
//! | `GET /api/config` | the whole configuration in force, as JSON |
//! | `POST /api/set` | `key=value` lines (or a JSON object), as `xtiond set`: all or nothing |
//!
//! Detections, status and parameters go through the daemon's own iceoryx2 services (one
//! client thread, as any controller would). Only the picture needs what the services do not
//! carry (each object's pixels): the pipeline thread hands it over through the [`Tap`], and
//! only when a page is waiting for a picture.
//!
//! A slow, vanished or greedy browser never slows the pipeline: each connection has its own
//! thread, below the pipeline's priority (nice +10), with 5 s idle timeouts and a 5 s deadline
//! for the whole request (408 after); at most [`MAX_CONNECTIONS`] at once and
//! [`MAX_PER_CLIENT`] from one address (more get 503 at once). Drawing and encoding happen once
//! per picture whatever the number of clients ([`png`]: one shared PNG per frame, at most 10 a
//! second), on a thread far below the pipeline's priority (nice +15), and the pipeline never waits for the
//! tap (see [`tap`]).
//!
//! Every request must name the page's own host in its `Host` header: an IP address or
//! `localhost` (with the page's port), or one of the names in `ui.hosts`; else 421. A web page
//! on a name the attacker controls that resolves to this machine (DNS rebinding) sends its own
//! name, and so can neither read the configuration nor set parameters.
//!
//! `POST /api/set` changes what a robot does: it is refused (403) unless it carries the
//! header `X-Xtiond: 1`, which a page of another origin cannot send without the browser's
//! permission (CORS preflight, never granted here), and when an `Origin` header names another
//! site than the one served.

pub mod http;
pub mod png;
pub mod tap;

pub use tap::Tap;

use crate::config::IpcConfig;
use http::{respond, respond_json, Request};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::sync::{Condvar, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use xtiond_client::client::{detections_json, label_name_in};
use xtiond_client::transport::control::{ControlClient, OP_GET, OP_SET};
use xtiond_client::transport::detections::DetectionsSubscriber;
use xtiond_client::transport::labels::LabelsSubscriber;
use xtiond_client::transport::status::StatusSubscriber;

/// Connections served at once; more are answered 503 at once.
pub const MAX_CONNECTIONS: usize = 32;
/// Connections served at once from one client address (a browser opens up to 6).
pub const MAX_PER_CLIENT: usize = 8;
/// The connection threads' nice value: below the pipeline, which runs at the process's.
pub const CONNECTION_NICE: libc::c_int = 10;
/// The picture encoder's nice value.
pub const ENCODER_NICE: libc::c_int = 15;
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
    #[error("operator page: cannot read the listening socket's address: {0}")]
    ListenerAddress(std::io::Error),
    /// The page's IPC thread could not open the daemon's services.
    #[error("operator page: {0}")]
    Ipc(#[source] xtiond_client::transport::IpcError),
    #[error("operator page: its IPC thread ended before it was ready")]
    IpcThreadEnded,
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

/// What the IPC thread last read, for the connection threads; and the shared picture.
struct Bridge {
    detections: Mutex<Option<serde_json::Value>>,
    /// The objects of the last picture served (`/api/objects`: where each was drawn).
    objects: Mutex<Option<serde_json::Value>>,
    status: Mutex<Option<serde_json::Value>>,
    calls: Mutex<mpsc::Sender<Call>>,
    pictures: png::Pictures,
    /// The page's port and the host names it answers to besides IP addresses and localhost.
    port: u16,
    names: Vec<String>,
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
    bridge: Arc<Bridge>,
}

impl Server {
    /// Serve the page on `listener` until `host` says stop; detections, status and
    /// parameters come from the services at `ipc`. `names`: the host names (`ui.hosts`) the
    /// page answers to besides IP addresses and `localhost`.
    pub fn start(
        listener: TcpListener,
        ipc: IpcConfig,
        host: Arc<dyn Host>,
        names: Vec<String>,
    ) -> Result<Server, UiError> {
        let addr = listener.local_addr().map_err(UiError::ListenerAddress)?;
        listener
            .set_nonblocking(true)
            .map_err(|source| UiError::Bind { addr, source })?;
        let (calls_tx, calls_rx) = mpsc::channel();
        let bridge = Arc::new(Bridge {
            detections: Mutex::new(None),
            objects: Mutex::new(None),
            status: Mutex::new(None),
            calls: Mutex::new(calls_tx),
            pictures: png::Pictures::default(),
            port: addr.port(),
            names: names.into_iter().map(|n| n.to_ascii_lowercase()).collect(),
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
                return Err(UiError::IpcThreadEnded);
            }
        }
        let accept = {
            let bridge = bridge.clone();
            std::thread::Builder::new()
                .name("xtiond-ui".into())
                .spawn(move || {
                    run_below_pipeline(CONNECTION_NICE);
                    accept_loop(listener, &host, &bridge)
                })
                .map_err(|e| UiError::Spawn("accept", e))?
        };
        tracing::info!("operator page on http://{addr}/");
        Ok(Server {
            addr,
            threads: vec![ipc, accept],
            bridge,
        })
    }

    /// The address it listens on (the real port when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// PNG pictures encoded so far (at most one per frame, whatever the number of clients).
    pub fn pictures_encoded(&self) -> u64 {
        self.bridge.pictures.encoded()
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
    ready: mpsc::Sender<Result<(), xtiond_client::transport::IpcError>>,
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
            let _ = ready.send(Err(e));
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

/// Connections open now from each client address.
type PerClient = Arc<Mutex<std::collections::HashMap<std::net::IpAddr, usize>>>;

fn accept_loop(listener: TcpListener, host: &Arc<dyn Host>, bridge: &Arc<Bridge>) {
    let active = Arc::new(AtomicUsize::new(0));
    let per_client: PerClient = Default::default();
    while !host.stopping() {
        match listener.accept() {
            Ok((stream, peer)) => {
                let _ = stream.set_nonblocking(false);
                let ip = client_of(peer.ip());
                let from_it = lock(&per_client).get(&ip).copied().unwrap_or(0);
                if active.load(Ordering::SeqCst) >= MAX_CONNECTIONS || from_it >= MAX_PER_CLIENT {
                    let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
                    let why = if from_it >= MAX_PER_CLIENT {
                        let who = if ip.is_loopback() {
                            "this machine (every loopback address counts as one)".to_string()
                        } else {
                            ip.to_string()
                        };
                        format!("too many connections from {who} (at most {MAX_PER_CLIENT})")
                    } else {
                        format!("too many connections (at most {MAX_CONNECTIONS})")
                    };
                    respond_json(&stream, 503, &serde_json::json!({ "error": why }));
                    continue;
                }
                active.fetch_add(1, Ordering::SeqCst);
                *lock(&per_client).entry(ip).or_insert(0) += 1;
                let release = {
                    let (active, per_client) = (active.clone(), per_client.clone());
                    move || {
                        active.fetch_sub(1, Ordering::SeqCst);
                        let mut m = lock(&per_client);
                        if let Some(n) = m.get_mut(&ip) {
                            *n -= 1;
                            if *n == 0 {
                                m.remove(&ip);
                            }
                        }
                    }
                };
                let (host, bridge) = (host.clone(), bridge.clone());
                let release2 = release.clone();
                let spawned = std::thread::Builder::new()
                    .name("xtiond-ui-conn".into())
                    .spawn(move || {
                        run_below_pipeline(CONNECTION_NICE);
                        serve(&stream, host.tap(), &bridge);
                        release2();
                    });
                if spawned.is_err() {
                    release();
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

/// Whom an address counts as for [`MAX_PER_CLIENT`]: every loopback address (127.0.0.0/8,
/// `::1`) is this machine, an IPv4 address mapped into IPv6 its IPv4 address, and an IPv6
/// address its /64 (one host picks any address of its network at will).
fn client_of(ip: std::net::IpAddr) -> std::net::IpAddr {
    use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};
    let ip = match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    };
    match ip {
        _ if ip.is_loopback() => IpAddr::V4(Ipv4Addr::LOCALHOST),
        IpAddr::V4(_) => ip,
        IpAddr::V6(v6) => {
            let s = v6.segments();
            IpAddr::V6(Ipv6Addr::new(s[0], s[1], s[2], s[3], 0, 0, 0, 0))
        }
    }
}

/// Run the calling thread at `nice` (Linux: per-thread nice values), below the pipeline,
/// which runs at the process's own: at +10, when both want the CPU, the scheduler gives the
/// pipeline about nine tenths of it; at +15 about 97 %. The page's connections run at
/// [`CONNECTION_NICE`], its picture encoder (its one heavy piece of work) at [`ENCODER_NICE`]
/// (`SCHED_IDLE`, or +19, starved the picture on a busy machine).
pub fn run_below_pipeline(nice: libc::c_int) {
    // SAFETY: setpriority on the calling thread's own id.
    unsafe {
        let tid = libc::gettid();
        libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, nice);
    }
}

/// Wait on `cv` for a notification, at most until `deadline`: `Ok` with the guard after a
/// wait, `Err` with it untouched when the deadline has already passed.
fn wait_until<'a, T>(
    cv: &Condvar,
    guard: MutexGuard<'a, T>,
    deadline: Instant,
) -> Result<MutexGuard<'a, T>, MutexGuard<'a, T>> {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        return Err(guard);
    }
    Ok(cv
        .wait_timeout(guard, left)
        .unwrap_or_else(|p| p.into_inner())
        .0)
}

/// Whether a `Host` header names this page: an IP address or `localhost`, or one of the
/// configured `names`, with the page's port (or none, for port 80).
fn host_allowed(host: &str, port: u16, names: &[String]) -> bool {
    let host = host.trim().to_ascii_lowercase();
    let (name, p) = if let Some(rest) = host.strip_prefix('[') {
        let Some((ip, after)) = rest.split_once(']') else {
            return false;
        };
        if ip.parse::<std::net::Ipv6Addr>().is_err() {
            return false;
        }
        (ip.to_string(), after.strip_prefix(':'))
    } else {
        match host.rsplit_once(':') {
            Some((n, p)) => (n.to_string(), Some(p)),
            None => (host.clone(), None),
        }
    };
    let port_ok = match p {
        Some(p) => p.parse::<u16>() == Ok(port),
        None => port == 80,
    };
    let name_ok =
        name.parse::<std::net::IpAddr>().is_ok() || name == "localhost" || names.contains(&name);
    port_ok && name_ok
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
    match req.header("host") {
        Some(h) if host_allowed(h, bridge.port, &bridge.names) => {}
        Some(h) => {
            return error_json(
                stream,
                421,
                &format!(
                    "this page does not answer to the host `{h}` (an IP address, localhost, or a \
                     name in ui.hosts)"
                ),
            )
        }
        None => return error_json(stream, 400, "no Host header"),
    }
    let get = req.method == "GET";
    match (req.path.as_str(), get, req.method == "POST") {
        ("/" | "/index.html", true, _) => respond(
            stream,
            200,
            "text/html; charset=utf-8",
            &[],
            PAGE.as_bytes(),
        ),
        ("/api/frame.png", true, _) => frame_png(stream, tap, bridge),
        ("/api/objects", true, _) => match lock(&bridge.objects).clone() {
            Some(v) => respond_json(stream, 200, &v),
            None => error_json(stream, 503, "no picture served yet"),
        },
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
            | "/api/config" | "/api/objects",
            _,
            _,
        )
        | ("/api/set", _, _) => {
            error_json(stream, 405, &format!("{} not allowed here", req.method))
        }
        _ => error_json(stream, 404, &format!("no such page: {}", req.path)),
    }
}

fn frame_png(stream: &TcpStream, tap: &Tap, bridge: &Bridge) {
    let pictures = &bridge.pictures;
    match pictures.next(tap) {
        Ok(p) => {
            *lock(&bridge.objects) = Some(p.objects_json.clone());
            respond(
                stream,
                200,
                "image/png",
                &[
                    ("X-Frame-Index", p.frame_index.to_string()),
                    ("X-Scene", p.scene.to_string()),
                    ("X-Objects", p.objects.to_string()),
                    ("X-Encoded", pictures.encoded().to_string()),
                ],
                &p.png,
            )
        }
        Err(e) => error_json(stream, 503, &e),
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
    // One control request carries the change: a longer one could never be sent.
    let max = xtiond_client::transport::control::TEXT_LEN - 1;
    if text.len() > max {
        return error_json(
            stream,
            413,
            &format!(
                "{} bytes of key=value lines, over the {max} one change may have",
                text.len()
            ),
        );
    }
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
    fn only_the_pages_own_hosts_are_answered() {
        let names = vec!["robot-3.local".to_string()];
        for ok in [
            "127.0.0.1:8080",
            "localhost:8080",
            "LOCALHOST:8080",
            "[::1]:8080",
            "192.168.1.20:8080",
            "robot-3.local:8080",
        ] {
            assert!(host_allowed(ok, 8080, &names), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "evil.example",
            "127.0.0.1:9090",
            "127.0.0.1",
            "localhost.evil.example:8080",
            "[::1",
            "[evil]:8080",
            "",
        ] {
            assert!(!host_allowed(bad, 8080, &names), "{bad}");
        }
        assert!(host_allowed("localhost", 80, &[]));
    }

    #[test]
    fn every_loopback_address_is_one_client() {
        let one = |a: &str| client_of(a.parse().unwrap());
        for a in [
            "127.0.0.1",
            "127.0.0.2",
            "127.1.2.3",
            "::1",
            "::ffff:127.0.0.5",
        ] {
            assert_eq!(one(a), one("127.0.0.1"), "{a}");
        }
        assert_eq!(one("::ffff:192.168.1.20"), one("192.168.1.20"));
        assert_ne!(one("192.168.1.20"), one("192.168.1.21"));
        assert_eq!(one("2001:db8:1:2::1"), one("2001:db8:1:2:ffff::9"));
        assert_ne!(one("2001:db8:1:2::1"), one("2001:db8:1:3::1"));
    }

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
