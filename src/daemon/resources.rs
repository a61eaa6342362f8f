//! What the daemon needs of the machine, checked at start before any shared memory is made.
//!
//! - **/dev/shm** must hold every segment the daemon creates. A tmpfs hands out its pages
//!   only when they are first written, so a segment larger than the space left is created
//!   without error and the process dies of SIGBUS later, when a frame lands past the end
//!   (Docker gives containers 64 MB by default; the frames service alone is 224 MB with the
//!   defaults). The daemon refuses to start instead, with the sizes and the keys that
//!   shrink them.
//! - **Address space** (`ulimit -v`, `LimitAS=`): each segment is mapped by the publisher and
//!   again by the pipeline's subscriber in the same process; too little, and iceoryx2 fails
//!   to map it (or to connect the pipeline to the frames, which then processes nothing).
//! - **File descriptors** (`ulimit -n`, `LimitNOFILE=`): iceoryx2 takes some for each
//!   service, port and connection. A limit below what the configured number of clients
//!   needs is said at start (a warning: fewer clients may connect); running out is said as
//!   "too many open files (limit N)", once.

use super::DaemonError;
use crate::config::Config;
use xtiond_client::frame::RawFrame;
use xtiond_client::transport::detections::Detections;

/// Where POSIX shared memory lives (glibc's `shm_open`).
pub const SHM_DIR: &str = "/dev/shm";

/// What the daemon's shared memory takes, from its configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SharedMemoryNeeds {
    /// Frame samples of the frames service's segment.
    pub frames: u64,
    /// Bytes of the frames service's segment.
    pub frames_bytes: u64,
    /// Bytes of every other segment (detections, labels, status, control, events),
    /// approximately (from above).
    pub other_bytes: u64,
}

impl SharedMemoryNeeds {
    pub fn of(cfg: &Config) -> SharedMemoryNeeds {
        let ipc = &cfg.ipc;
        let per_subscriber = 2 * ipc.frame_buffer.max(1) as u64 + 1;
        let frames = ipc.max_subscribers.max(1) as u64 * per_subscriber
            + super::grab::frame_loans(&cfg.camera) as u64;
        // Detections: per subscriber its buffer (64), 2 borrowed, the history.
        let detections = ipc.max_subscribers.max(1) as u64 * 67 * size_of::<Detections>() as u64;
        // Control: about 200 kB per client slot (12.7 MB measured for 64); labels, status
        // and the event services: under 4 MB together.
        let control = ipc.max_control_clients as u64 * 200 * 1024;
        SharedMemoryNeeds {
            frames,
            frames_bytes: frames * size_of::<RawFrame>() as u64,
            other_bytes: detections + control + (4 << 20),
        }
    }

    pub fn total(&self) -> u64 {
        self.frames_bytes + self.other_bytes
    }
}

fn mb(b: u64) -> String {
    format!("{:.0} MiB", b as f64 / (1 << 20) as f64)
}

/// The frames segment's size in words, with the keys that set it.
fn frames_breakdown(cfg: &Config, n: &SharedMemoryNeeds) -> String {
    let ipc = &cfg.ipc;
    let loans = super::grab::frame_loans(&cfg.camera);
    format!(
        "{} for the frames service ({} frames of {:.1} MiB: ipc.max_subscribers = {} × (2 × \
         ipc.frame_buffer + 1 = {}), and {} the camera fills{})",
        mb(n.frames_bytes),
        n.frames,
        size_of::<RawFrame>() as f64 / (1 << 20) as f64,
        ipc.max_subscribers,
        2 * ipc.frame_buffer.max(1) + 1,
        loans,
        if super::grab::uses_pool(&cfg.camera) {
            ": camera.zero_copy = true"
        } else {
            ""
        }
    )
}

/// What would shrink the frames segment.
fn shrink_keys(cfg: &Config) -> String {
    let per = (2 * cfg.ipc.frame_buffer.max(1) + 1) as u64 * size_of::<RawFrame>() as u64;
    let mut s = format!(
        "lower ipc.max_subscribers (each subscriber slot costs {}) or ipc.frame_buffer",
        mb(per)
    );
    if super::grab::uses_pool(&cfg.camera) {
        s.push_str(", or set camera.zero_copy = false (24 frames fewer)");
    }
    s
}

/// Free bytes of the file system at `dir` (for an unprivileged process).
pub fn free_bytes(dir: &str) -> Option<u64> {
    let c = std::ffi::CString::new(dir).ok()?;
    // SAFETY: statvfs writes into the struct we own; `c` is a valid C string.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return None;
    }
    Some(st.f_bavail as u64 * st.f_frsize as u64)
}

/// The address-space limit (`RLIMIT_AS`, soft), if there is one.
fn address_space_limit() -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the rlimit we own.
    if unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) } != 0 || r.rlim_cur == libc::RLIM_INFINITY
    {
        return None;
    }
    Some(r.rlim_cur)
}

/// This process's mapped address space now (`VmSize`), bytes.
fn address_space_used() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmSize:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// What the machine lacks for the daemon's configuration: which resource, how much there is
/// and how much is needed (bytes), with the breakdown and the keys that shrink the need.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Shortage {
    /// `dir` (/dev/shm) has `free` bytes; the segments need `needed`.
    SharedMemory {
        dir: &'static str,
        free: u64,
        needed: u64,
        detail: String,
        shrink: String,
    },
    /// The address-space limit is `limit`, `used` of it in use; the daemon needs `needed` more
    /// (its segments mapped twice, and its headroom).
    AddressSpace {
        limit: u64,
        used: u64,
        needed: u64,
        detail: String,
        shrink: String,
    },
}

impl std::fmt::Display for Shortage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Shortage::SharedMemory {
                dir,
                free,
                needed,
                detail,
                shrink,
            } => write!(
                f,
                "{dir} has {} free, the daemon's shared memory needs {}: {detail}. Give {dir} \
                 more room (docker run --shm-size=512m; a tmpfs mount's size=), or {shrink}",
                mb(*free),
                mb(*needed)
            ),
            Shortage::AddressSpace {
                limit,
                used,
                needed,
                detail,
                shrink,
            } => write!(
                f,
                "the address-space limit (ulimit -v, LimitAS=) is {}, {} of it in use; the \
                 daemon needs {} more: its shared memory mapped twice ({detail}) and {} \
                 besides. Raise the limit, or {shrink}",
                mb(*limit),
                mb(*used),
                mb(*needed),
                mb(ADDRESS_SPACE_HEADROOM)
            ),
        }
    }
}

/// Room the daemon keeps in its address space besides the segments (a model file loading,
/// the pipeline's buffers, the threads' stacks).
const ADDRESS_SPACE_HEADROOM: u64 = 128 << 20;

/// Refuse to start when /dev/shm cannot hold the daemon's segments or the address space
/// cannot map them (the error gives the sizes and the keys that shrink them); warn when the
/// file descriptor limit is below what the configured clients need.
pub fn check(cfg: &Config) -> Result<(), DaemonError> {
    let n = SharedMemoryNeeds::of(cfg);
    if let Some(free) = free_bytes(SHM_DIR) {
        if free < n.total() {
            return Err(DaemonError::Resources(Shortage::SharedMemory {
                dir: SHM_DIR,
                free,
                needed: n.total(),
                detail: format!(
                    "{}, {} for the other services",
                    frames_breakdown(cfg, &n),
                    mb(n.other_bytes)
                ),
                shrink: shrink_keys(cfg),
            }));
        }
    }
    if let Some(limit) = address_space_limit() {
        let used = address_space_used();
        // Every segment is mapped twice in this process: by its publisher and by the
        // pipeline's (or supervisor's) own port.
        let needed = 2 * n.total() + ADDRESS_SPACE_HEADROOM;
        if used + needed > limit {
            return Err(DaemonError::Resources(Shortage::AddressSpace {
                limit,
                used,
                needed,
                detail: format!("{} × 2: {}", mb(n.total()), frames_breakdown(cfg, &n)),
                shrink: shrink_keys(cfg),
            }));
        }
    }
    let (open, limit) = xtiond_client::transport::open_files();
    let needed = open + fds_needed(cfg);
    if limit < needed {
        tracing::warn!(
            "the file descriptor limit (ulimit -n, LimitNOFILE=) is {limit}; with \
             ipc.max_subscribers = {} clients and ipc.max_control_clients = {} connected the \
             daemon may need {needed}: fewer clients will connect",
            cfg.ipc.max_subscribers,
            cfg.ipc.max_control_clients
        );
    }
    Ok(())
}

/// File descriptors the daemon may need beyond those open before it starts: about 64 for its
/// own services and ports, 6 for each client connected to them and 2 for each control client
/// (measured: 61 at start, 5 more per `xtiond watch`).
pub fn fds_needed(cfg: &Config) -> u64 {
    64 + 6 * cfg.ipc.max_subscribers as u64 + 2 * cfg.ipc.max_control_clients as u64
}

/// Names of the iceoryx2 data segments in [`SHM_DIR`] that are being made: iceoryx2 creates
/// each write-only (mode 0200) and opens it up once it is complete. Only this user's.
pub fn segments_in_creation() -> std::collections::HashSet<String> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return Default::default();
    };
    dir.filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let m = e.metadata().ok()?;
            (name.starts_with("iox2_")
                && name.ends_with(".data")
                && m.uid() == me
                && m.mode() & 0o777 == 0o200)
                .then_some(name)
        })
        .collect()
}

/// After a publisher could not be made: remove the segments in creation that were not there
/// before (`before`, from [`segments_in_creation`]). iceoryx2 leaves a segment it created but
/// could not map (the address space is full) in /dev/shm, half made, with its full size.
pub fn remove_new_segments_in_creation(before: &std::collections::HashSet<String>) {
    for name in segments_in_creation().difference(before) {
        let path = std::path::Path::new(SHM_DIR).join(name);
        match std::fs::remove_file(&path) {
            Ok(()) => tracing::warn!(
                "removed {}: a shared-memory segment left half made by the failed start",
                path.display()
            ),
            Err(e) => tracing::warn!("cannot remove {} (left half made): {e}", path.display()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;
    use std::path::Path;

    #[test]
    fn a_segment_left_half_made_is_found_and_removed_and_no_other() {
        let name = format!("iox2_xtiond_unit_{}_half.data", std::process::id());
        let done = format!("iox2_xtiond_unit_{}_done.data", std::process::id());
        let path = Path::new(SHM_DIR).join(&name);
        let before = segments_in_creation();
        std::fs::write(&path, b"x").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o200)).unwrap();
        let complete = Path::new(SHM_DIR).join(&done);
        std::fs::write(&complete, b"x").unwrap();
        std::fs::set_permissions(&complete, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert!(segments_in_creation().contains(&name));
        assert!(!segments_in_creation().contains(&done));
        remove_new_segments_in_creation(&before);
        assert!(!path.exists(), "the half-made segment is still there");
        assert!(complete.exists(), "a complete segment was removed");
        std::fs::remove_file(complete).unwrap();
    }

    #[test]
    fn a_shared_memory_shortage_says_how_much_is_free_and_needed_and_what_shrinks_it() {
        // More subscribers than any /dev/shm holds (the config's own range check is not
        // what is tested here).
        let mut cfg = Config::default();
        cfg.camera.uri = "fixtures/table.xrec".into();
        cfg.ipc.max_subscribers = 1_000_000;
        let Some(free) = free_bytes(SHM_DIR) else {
            eprintln!("skipped: no {SHM_DIR} to measure");
            return;
        };
        match check(&cfg) {
            Err(DaemonError::Resources(Shortage::SharedMemory {
                dir,
                free: f,
                needed,
                ref shrink,
                ..
            })) => {
                assert_eq!(dir, SHM_DIR);
                assert!(needed > f, "needed {needed}, free {f}");
                assert!(
                    f.abs_diff(free) < 1 << 30,
                    "free {f} against {free} measured"
                );
                assert!(shrink.contains("ipc.max_subscribers"), "{shrink}");
            }
            other => panic!("expected a shared-memory shortage, got {other:?}"),
        }
    }

    #[test]
    fn the_frames_segment_is_sized_as_iceoryx2_makes_it() {
        // 224 284 822 bytes measured in /dev/shm for the defaults and the fake camera.
        let mut cfg = Config::default();
        cfg.camera.uri = "fixtures/table.xrec".into();
        let n = SharedMemoryNeeds::of(&cfg);
        assert_eq!(n.frames, 146);
        assert!(n.frames_bytes <= 224_284_822 && 224_284_822 - n.frames_bytes < 64 << 10);
    }
}
