//! iceoryx2 transport: the services the daemon offers and the nodes that talk over them.
//!
//! Every service name starts with the configured prefix (`ipc.prefix`, default `xtiond`):
//!
//! | service                 | pattern            | payload                          |
//! |-------------------------|--------------------|----------------------------------|
//! | `<p>/frames`            | publish-subscribe  | [`crate::frame::RawFrame`]       |
//! | `<p>/frames`            | event              | "a frame was published"          |
//! | `<p>/detections`        | publish-subscribe  | [`detections::Detections`]       |
//! | `<p>/detections`        | event              | "detections were published"      |
//! | `<p>/labels`            | publish-subscribe  | [`labels::LabelTable`] (history 1) |
//! | `<p>/status`            | publish-subscribe  | [`status::Status`] (history 1)   |
//! | `<p>/control`           | request-response   | [`control::Request`] → [`control::Response`] |
//!
//! Layouts are documented field by field in `docs/ipc.md`.
//!
//! iceoryx2 ports are not `Send`: every thread creates its own [`Node`] (see [`node`]).
//! Shared memory is owner-only: clients must run as the daemon's user (see README).

pub mod channel;
pub mod control;
pub mod detections;
pub mod frames;
pub mod labels;
pub mod state;
pub mod status;

pub use state::cleanup_dead_nodes;

use crate::IpcConfig;
use iceoryx2::prelude::*;

/// Transport errors, with the service they concern.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// Something this process needs from iceoryx2 could not be set up: `what` says which
    /// (the root directory, a name, the node), `message` how.
    #[error("iceoryx2 setup: {what}: {message}")]
    Setup { what: SetupItem, message: String },
    #[error("service `{service}`: {message}")]
    Service { service: String, message: String },
    #[error(
        "service `{service}`: no daemon is publishing it (is `xtiond run` up, with the same \
         ipc.prefix / ipc.root?)"
    )]
    NotRunning { service: String },
    #[error(
        "service `{service}` exists but cannot be opened: {message}. iceoryx2's shared memory is \
         owner-only: run this client as the daemon's user ({owner}), see README \"Users and permissions\""
    )]
    Permission {
        service: String,
        message: String,
        owner: String,
    },
    #[error(
        "service `{service}` carries another message layout than this client reads \
         (the client's is `{expected}`; iceoryx2: {message}): the daemon and this client come \
         from different xtiond releases; build the client against the daemon's xtiond-client \
         or xtiond_ipc.h (docs/ipc.md, \"Layout versions\")"
    )]
    Incompatible {
        service: String,
        expected: String,
        message: String,
    },
    #[error("port on `{service}`: {message}")]
    Port { service: String, message: String },
    #[error(
        "service `{service}` already has its daemon: another xtiond is running with ipc.prefix \
         `{prefix}` (stop it, or give this one another ipc.prefix or ipc.root)"
    )]
    AlreadyRunning { service: String, prefix: String },
    #[error("timed out after {0:?} waiting for the daemon")]
    Timeout(std::time::Duration),
    /// The process has (nearly) all the file descriptors its limit allows: iceoryx2 needs
    /// some for every service, port and connection.
    #[error(
        "{what}: too many open files (limit {limit}): raise the limit (`ulimit -n`, \
         `LimitNOFILE=` in the systemd unit) or connect fewer clients"
    )]
    TooManyOpenFiles { what: String, limit: u64 },
    /// A service's stored state cannot be read (a crashed process left it so), and living
    /// processes still use it.
    #[error(
        "service `{service}`: its stored state is unreadable (iceoryx2: {message}), left by a \
         crashed process{}. Stop {}, then start the daemon again (it removes the state \
         itself), or remove {} by hand; or remove the whole iceoryx2 root {} and its \
         /dev/shm/iox2_* segments while nothing of xtiond runs",
        if pids.is_empty() { String::new() } else { format!(", and processes {pids:?} still use it") },
        if pids.is_empty() { "every xtiond client".to_string() } else { format!("processes {pids:?}") },
        if files.is_empty() { "its files".to_string() } else {
            files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
        },
        root.display()
    )]
    CorruptState {
        service: String,
        message: String,
        pids: Vec<u32>,
        files: Vec<std::path::PathBuf>,
        root: std::path::PathBuf,
    },
    /// Every subscriber slot of a service is taken.
    #[error(
        "service `{service}`: all {slots} subscriber slots are taken ({clients} clients \
         connected, as the daemon's `ipc.max_subscribers` = {clients} allows; raise it and \
         restart the daemon, or close a client)"
    )]
    SubscribersFull {
        service: String,
        slots: usize,
        clients: usize,
    },
}

/// Descriptors kept free for what iceoryx2 opens at once (a port: its segment, its
/// connections, a lock): fewer than this left and a failure is reported as the limit's.
const FD_HEADROOM: u64 = 16;

/// The process's open file descriptors and its limit (`RLIMIT_NOFILE`, soft).
pub fn open_files() -> (u64, u64) {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the rlimit we own.
    let limit = if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) } == 0 {
        r.rlim_cur
    } else {
        u64::MAX
    };
    let open = std::fs::read_dir("/proc/self/fd")
        .map(|d| d.count() as u64)
        // Out of descriptors, the directory itself cannot be opened.
        .unwrap_or(limit);
    (open, limit)
}

/// The file descriptor limit, if this process has (nearly) reached it: what an iceoryx2
/// failure then really means.
pub fn fd_limit_reached() -> Option<u64> {
    let (open, limit) = open_files();
    (limit != u64::MAX && open + FD_HEADROOM >= limit).then_some(limit)
}

/// `e` about `what`, or [`IpcError::TooManyOpenFiles`] when the process is out of file
/// descriptors (iceoryx2's own errors do not say so).
pub(crate) fn or_fd_limit(what: &str, e: IpcError) -> IpcError {
    match fd_limit_reached() {
        Some(limit) => IpcError::TooManyOpenFiles {
            what: what.to_string(),
            limit,
        },
        None => e,
    }
}

/// What [`IpcError::Setup`] could not set up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SetupItem {
    /// `ipc.root`: empty, not a path iceoryx2 takes, or a directory that cannot be created.
    Root(std::path::PathBuf),
    /// A node name (made of the tool's name and the process id) that iceoryx2 refuses.
    NodeName(String),
    /// This process's iceoryx2 node, by name.
    Node(String),
    /// A service name (`ipc.prefix`/service) that iceoryx2 refuses: change `ipc.prefix`.
    ServiceName(String),
    /// A frame segment's payload alignment, in bytes (not a power of 2).
    Alignment(usize),
}

impl std::fmt::Display for SetupItem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SetupItem::Root(p) => write!(f, "ipc.root {}", p.display()),
            SetupItem::NodeName(n) => write!(f, "node name {n}"),
            SetupItem::Node(n) => write!(f, "node {n}"),
            SetupItem::ServiceName(n) => write!(f, "service name {n}"),
            SetupItem::Alignment(a) => write!(f, "payload alignment {a}"),
        }
    }
}

/// The iceoryx2 configuration for an [`IpcConfig`]: its root path, if set (an empty one is
/// refused: iceoryx2 would take it for `/`). Creates nothing.
pub fn iox_config(cfg: &IpcConfig) -> Result<Config, IpcError> {
    let mut c = Config::default();
    if let Some(root) = &cfg.root {
        let s = root.to_string_lossy();
        if s.trim().is_empty() {
            return Err(IpcError::Setup {
                what: SetupItem::Root(root.clone()),
                message: "empty (leave it out for iceoryx2's default, /tmp/iceoryx2)".into(),
            });
        }
        let s = if s.ends_with('/') {
            s.to_string()
        } else {
            format!("{s}/")
        };
        let p = Path::new(s.as_bytes()).map_err(|e| IpcError::Setup {
            what: SetupItem::Root(root.clone()),
            message: format!("not a path iceoryx2 takes: {e:?}"),
        })?;
        c.global.set_root_path(&p);
    }
    Ok(c)
}

/// The iceoryx2 root directory of an [`IpcConfig`]: `ipc.root`, or iceoryx2's default.
pub fn root_dir(cfg: &IpcConfig) -> Result<std::path::PathBuf, IpcError> {
    let c = iox_config(cfg)?;
    Ok(std::path::PathBuf::from(c.global.root_path().to_string()))
}

/// Create a node for this thread of the daemon (or of a tool beside it), creating the
/// iceoryx2 root directory if need be.
pub fn node(cfg: &IpcConfig, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let config = iox_config(cfg)?;
    if let Some(root) = &cfg.root {
        std::fs::create_dir_all(root).map_err(|e| IpcError::Setup {
            what: SetupItem::Root(root.clone()),
            message: format!("cannot create it: {e}"),
        })?;
    }
    build_node(&config, name)
}

/// Create a node for a client of the daemon's `service` (`detections`, `status`, ...): the
/// iceoryx2 root must exist (a daemon makes it). A client creates no directory: where there
/// is none, no daemon runs, and that is [`IpcError::NotRunning`].
pub fn client_node(
    cfg: &IpcConfig,
    name: &str,
    service: &str,
) -> Result<Node<ipc::Service>, IpcError> {
    let config = iox_config(cfg)?;
    let root = root_dir(cfg)?;
    if !root.is_dir() {
        tracing::debug!(root = %root.display(), "no iceoryx2 root directory: no daemon");
        return Err(IpcError::NotRunning {
            service: format!("{}/{service}", cfg.prefix),
        });
    }
    build_node(&config, name)
}

fn build_node(config: &Config, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let node_name = NodeName::new(name).map_err(|e| IpcError::Setup {
        what: SetupItem::NodeName(name.into()),
        message: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        // The daemon installs its own SIGINT/SIGTERM handling.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| {
            or_fd_limit(
                &format!("creating iceoryx2 node {name}"),
                IpcError::Setup {
                    what: SetupItem::Node(name.into()),
                    message: format!("cannot create it: {e:?}"),
                },
            )
        })
}

/// `<prefix>/<what>` as an iceoryx2 service name.
pub fn service_name(cfg: &IpcConfig, what: &str) -> Result<ServiceName, IpcError> {
    let s = format!("{}/{}", cfg.prefix, what);
    ServiceName::new(&s).map_err(|e| IpcError::Setup {
        what: SetupItem::ServiceName(s.clone()),
        message: format!("{e:?}"),
    })
}

/// Map an open failure to the clearest error: absent service, permission problem, or other.
pub(crate) fn open_error(cfg: &IpcConfig, service: &str, e: impl std::fmt::Debug) -> IpcError {
    let message = format!("{e:?}");
    let service = format!("{}/{}", cfg.prefix, service);
    if message.contains("DoesNotExist") {
        return IpcError::NotRunning { service };
    }
    if let Some(limit) = fd_limit_reached() {
        return IpcError::TooManyOpenFiles {
            what: format!("service `{service}`"),
            limit,
        };
    }
    if message.contains("InsufficientPermissions")
        || message.contains("Permission")
        || message.contains("InternalFailure")
        || message.contains("InternalError")
    {
        if let Some(owner) = foreign_owner(cfg) {
            return IpcError::Permission {
                service,
                message,
                owner,
            };
        }
    }
    IpcError::Service { service, message }
}

/// If the iceoryx2 root directory belongs to another user, that user's name (or uid).
pub fn foreign_owner(cfg: &IpcConfig) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    let root = cfg
        .root
        .clone()
        .unwrap_or_else(|| std::path::PathBuf::from("/tmp/iceoryx2"));
    let meta = std::fs::metadata(&root).ok()?;
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    (meta.uid() != me).then(|| format!("uid {}", meta.uid()))
}

/// Copy a string into a fixed NUL-padded byte array (truncating at a char boundary).
pub fn put_str<const N: usize>(dst: &mut [u8; N], s: &str) {
    dst.fill(0);
    let mut n = s.len().min(N - 1);
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    dst[..n].copy_from_slice(&s.as_bytes()[..n]);
}

/// Read a NUL-padded byte array as a string (lossy).
pub fn get_str(src: &[u8]) -> String {
    let n = src.iter().position(|&b| b == 0).unwrap_or(src.len());
    String::from_utf8_lossy(&src[..n]).into_owned()
}

/// Settings of one publish-subscribe service (the daemon creates it, clients open it with the
/// same settings).
pub struct PubSubSpec {
    pub what: &'static str,
    pub buffer: usize,
    pub history: usize,
    pub borrowed: Option<usize>,
    /// Samples the publisher may hold loaned at once (iceoryx2's default when `None`).
    pub loaned: Option<usize>,
    /// The subscriber port's own buffer (iceoryx2's default, the service's, when `None`).
    pub receive_buffer: Option<usize>,
    /// Subscriber slots per client: 2 for the services a client may hold two subscribers of
    /// (the label table across a restart: a new subscriber while the old one is still open),
    /// or that tools open beside the clients (`xtiond status`).
    pub per_client: usize,
}

/// Subscribers of a service: `per_client` for each of the `ipc.max_subscribers` clients, and
/// as many again of tools for the services tools read (status, labels) — see [`PubSubSpec`].
pub fn subscriber_slots(cfg: &IpcConfig, per_client: usize) -> usize {
    cfg.max_subscribers.max(1) * per_client.max(1) + if per_client > 1 { 8 } else { 0 }
}

/// Processes (iceoryx2 nodes) a service admits: one per subscriber slot, the daemon's own
/// threads and the operator page.
pub fn node_slots(subscribers: usize) -> usize {
    subscribers + DAEMON_NODES
}

/// Nodes of the daemon that may use one service: its grab, pipeline and supervisor threads,
/// the operator page, and one to spare.
const DAEMON_NODES: usize = 5;

/// Open (or, for the daemon, create) the publish-subscribe service `<prefix>/<what>`.
pub(crate) fn pubsub<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    cfg: &IpcConfig,
    spec: &PubSubSpec,
    create: bool,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    IpcError,
> {
    let subscribers = subscriber_slots(cfg, spec.per_client);
    let mut b = node
        .service_builder(&service_name(cfg, spec.what)?)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(spec.buffer)
        .history_size(spec.history)
        .max_subscribers(subscribers)
        .max_nodes(node_slots(subscribers))
        .max_publishers(1);
    if let Some(n) = spec.borrowed {
        b = b.subscriber_max_borrowed_samples(n);
    }
    if create {
        b.open_or_create()
            .map_err(|e| layout_error::<T>(open_error(cfg, spec.what, e)))
    } else {
        b.open()
            .map_err(|e| layout_error::<T>(open_error(cfg, spec.what, e)))
    }
}

/// An open refused because the service's payload type is another one than `T` (another
/// layout version): [`IpcError::Incompatible`], naming the layout this side expects.
fn layout_error<T: ZeroCopySend>(e: IpcError) -> IpcError {
    match e {
        IpcError::Service { service, message }
            if message.contains("IncompatibleTypes") || message.contains("IncompatibleType") =>
        {
            IpcError::Incompatible {
                service,
                // SAFETY: type_name only reads the name the derive gave the type.
                expected: unsafe { <T as ZeroCopySend>::type_name() }.to_string(),
                message,
            }
        }
        e => e,
    }
}

/// Open (or create) the event service `<prefix>/<what>` that announces new samples.
pub(crate) fn event(
    node: &Node<ipc::Service>,
    cfg: &IpcConfig,
    what: &'static str,
    create: bool,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
    let b = node
        .service_builder(&service_name(cfg, what)?)
        .event()
        .max_listeners(cfg.max_subscribers + 4)
        .max_nodes(node_slots(cfg.max_subscribers + 4));
    if create {
        b.open_or_create().map_err(|e| open_error(cfg, what, e))
    } else {
        b.open().map_err(|e| open_error(cfg, what, e))
    }
}

/// A port error on `what` (or the file descriptor limit, when that is what it is).
pub(crate) fn port_error(what: &'static str) -> impl Fn(&dyn std::fmt::Debug) -> IpcError {
    move |e| {
        or_fd_limit(
            &format!("port on `{what}`"),
            IpcError::Port {
                service: what.into(),
                message: format!("{e:?}"),
            },
        )
    }
}

/// The degradation handler of this process's ports on `what`: iceoryx2 could not connect
/// one of them to another process's (a new subscriber, a publisher: the segment cannot be
/// opened or mapped). iceoryx2 itself would print the port's whole state, tens of kilobytes,
/// at every attempt; this says it once a minute at most, as "too many open files (limit N)"
/// when that is the cause, and keeps the port running for the connections that work.
pub(crate) fn on_degradation(
    what: &'static str,
) -> impl Fn(
    iceoryx2::port::DegradationCause,
    &iceoryx2::port::DegradationInfo,
) -> iceoryx2::port::DegradationAction
       + Send
       + 'static {
    move |cause, _info| {
        let cause = match cause {
            iceoryx2::port::DegradationCause::FailedToEstablishConnection => "failed to connect",
            iceoryx2::port::DegradationCause::ConnectionCorrupted => "connection corrupted",
        };
        report_connection_failure(what, cause);
        iceoryx2::port::DegradationAction::Ignore
    }
}

/// Connections iceoryx2 could not make so far in this process (`on_degradation`).
pub fn connection_failures() -> u64 {
    CONNECTION_FAILURES.load(std::sync::atomic::Ordering::Relaxed)
}

static CONNECTION_FAILURES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
/// Monotonic seconds (+1) of the last connection failure reported in the log (0: none yet).
static LAST_REPORTED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn report_connection_failure(what: &str, cause: &str) {
    use std::sync::atomic::Ordering;
    let n = CONNECTION_FAILURES.fetch_add(1, Ordering::Relaxed) + 1;
    let now = crate::frame::mono_now_ns() / 1_000_000_000 + 1;
    let last = LAST_REPORTED.load(Ordering::Relaxed);
    if last != 0 && now < last + 60 {
        return;
    }
    if LAST_REPORTED
        .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
        .is_err()
    {
        return;
    }
    match fd_limit_reached() {
        Some(limit) => tracing::error!(
            "service `{what}`: a connection to another process's port could not be made: too \
             many open files (limit {limit}); raise the limit (`ulimit -n`, `LimitNOFILE=` in \
             the systemd unit) or connect fewer clients ({n} so far; said again in a minute \
             at most)"
        ),
        None => tracing::warn!(
            "service `{what}`: a connection to another process's port could not be made \
             ({cause}: its shared memory cannot be opened or mapped; {n} so far; said again in \
             a minute at most)"
        ),
    }
}

/// Creating a subscriber of `what`: all slots taken is said with the key that sets them.
pub(crate) fn subscriber_error<'a>(
    cfg: &'a IpcConfig,
    what: &'static str,
    slots: usize,
) -> impl Fn(iceoryx2::port::subscriber::SubscriberCreateError) -> IpcError + 'a {
    use iceoryx2::port::subscriber::SubscriberCreateError as E;
    move |e| match e {
        E::ExceedsMaxSupportedSubscribers => IpcError::SubscribersFull {
            service: format!("{}/{}", cfg.prefix, what),
            slots,
            clients: cfg.max_subscribers,
        },
        e => port_error(what)(&e),
    }
}

/// Creating the daemon's one publisher of `what`: each service admits one, so "too many" means
/// a second daemon on the same prefix, and says so.
pub(crate) fn publisher_error<'a>(
    cfg: &'a IpcConfig,
    what: &'static str,
) -> impl Fn(iceoryx2::port::publisher::PublisherCreateError) -> IpcError + 'a {
    use iceoryx2::port::publisher::PublisherCreateError as E;
    move |e| match e {
        E::ExceedsMaxSupportedPublishers => already_running(cfg, what),
        e => port_error(what)(&e),
    }
}

/// As [`publisher_error`], for the daemon's one control server.
pub(crate) fn server_error<'a>(
    cfg: &'a IpcConfig,
    what: &'static str,
) -> impl Fn(iceoryx2::service::port_factory::server::ServerCreateError) -> IpcError + 'a {
    use iceoryx2::service::port_factory::server::ServerCreateError as E;
    move |e| match e {
        E::ExceedsMaxSupportedServers => already_running(cfg, what),
        e => port_error(what)(&e),
    }
}

fn already_running(cfg: &IpcConfig, what: &str) -> IpcError {
    IpcError::AlreadyRunning {
        service: format!("{}/{}", cfg.prefix, what),
        prefix: cfg.prefix.clone(),
    }
}

/// Receive with a timeout: try, then wait on the service's event listener and try again.
pub(crate) fn receive_timeout<T>(
    listener: &iceoryx2::port::listener::Listener<ipc::Service>,
    what: &'static str,
    timeout: std::time::Duration,
    mut try_receive: impl FnMut() -> Result<Option<T>, IpcError>,
) -> Result<Option<T>, IpcError> {
    if let Some(s) = try_receive()? {
        return Ok(Some(s));
    }
    let deadline = std::time::Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return Ok(None);
        }
        match listener.timed_wait(|_| {}, left.min(std::time::Duration::from_millis(200))) {
            Ok(_) => {}
            // A signal (Ctrl-C) ended the wait early: nothing yet, so the caller may look at
            // its stop flag.
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {
                return try_receive()
            }
            Err(e) => return Err(port_error(what)(&e)),
        }
        if let Some(s) = try_receive()? {
            return Ok(Some(s));
        }
    }
}

/// The newest sample a history-1 subscriber holds, if any.
pub(crate) fn latest<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    what: &'static str,
) -> Result<Option<T>, IpcError> {
    let mut last = None;
    while let Some(s) = sub.receive().map_err(|e| port_error(what)(&e))? {
        last = Some(*s.payload());
    }
    Ok(last)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Setup errors say what could not be set up, as a value a caller can match on.
    #[test]
    fn setup_errors_name_what_could_not_be_set_up() {
        let mut cfg = IpcConfig {
            root: Some("  ".into()),
            ..IpcConfig::default()
        };
        match iox_config(&cfg) {
            Err(IpcError::Setup {
                what: SetupItem::Root(p),
                message,
            }) => {
                assert_eq!(p, std::path::PathBuf::from("  "));
                assert!(message.contains("empty"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        cfg.root = None;
        cfg.prefix = "bad prefix with spaces and a very long tail ".repeat(40);
        match service_name(&cfg, "status") {
            Err(
                e @ IpcError::Setup {
                    what: SetupItem::ServiceName(_),
                    ..
                },
            ) => assert!(e.to_string().contains("service name"), "{e}"),
            other => panic!("{other:?}"),
        }
        let dir = std::env::temp_dir().join(format!("xtiond-setup-{}", std::process::id()));
        std::fs::write(&dir, b"a file, not a directory").unwrap();
        cfg.root = Some(dir.join("below"));
        cfg.prefix = "xtiond".into();
        let r = node(&cfg, "xtiond-test");
        let _ = std::fs::remove_file(&dir);
        match r {
            Err(IpcError::Setup {
                what: SetupItem::Root(p),
                message,
            }) => {
                assert_eq!(p, dir.join("below"));
                assert!(message.contains("cannot create"), "{message}");
            }
            Err(e) => panic!("{e:?}"),
            Ok(_) => panic!("a node under a file"),
        }
    }
}
