//! The iceoryx2 state a daemon's services leave on disk (service files under the root,
//! shared-memory segments in /dev/shm), and what a daemon does with it before it starts:
//!
//! - the resources of dead nodes (a daemon or client killed with SIGKILL) are removed
//!   ([`cleanup_dead_nodes`]);
//! - a service whose state cannot be read any more (a crash in the middle of writing it,
//!   garbage in a segment: iceoryx2 reports `VersionMismatch` or an inconsistent state) would
//!   make every start fail. If no living process uses it, it is removed and made anew
//!   ([`repair_services`], with a warning naming it); if one does, the start fails naming the
//!   processes and the files to remove once they have stopped.

use super::{iox_config, node, service_name, IpcError};
use crate::IpcConfig;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::ServiceDetailsError;

/// The daemon's services: `(what, pattern)`.
pub const SERVICES: [(&str, MessagingPattern); 7] = [
    (super::frames::SERVICE, MessagingPattern::PublishSubscribe),
    (super::frames::SERVICE, MessagingPattern::Event),
    (
        super::detections::SERVICE,
        MessagingPattern::PublishSubscribe,
    ),
    (super::detections::SERVICE, MessagingPattern::Event),
    (super::labels::SERVICE, MessagingPattern::PublishSubscribe),
    (super::status::SERVICE, MessagingPattern::PublishSubscribe),
    (super::control::SERVICE, MessagingPattern::RequestResponse),
];

/// Remove what crashed processes left behind (dead nodes' ports and files).
pub fn cleanup_dead_nodes(cfg: &IpcConfig) {
    if let Ok(config) = iox_config(cfg) {
        let _ = Node::<ipc::Service>::list(&config, |state| {
            if let NodeState::Dead(view) = state {
                let _ = view.try_remove_stale_resources();
            }
            CallbackProgression::Continue
        });
    }
}

/// Whether iceoryx2's answer for a service means its stored state is unreadable.
fn is_corrupt(e: &ServiceDetailsError) -> bool {
    matches!(
        e,
        ServiceDetailsError::VersionMismatch
            | ServiceDetailsError::ServiceInInconsistentState
            | ServiceDetailsError::FailedToReadStaticServiceInfo
            | ServiceDetailsError::FailedToDeserializeStaticServiceInfo
    )
}

/// The root directory of `cfg`'s iceoryx2 state.
fn root(cfg: &IpcConfig) -> std::path::PathBuf {
    cfg.root
        .clone()
        .unwrap_or_else(|| std::path::PathBuf::from("/tmp/iceoryx2"))
}

/// The files under the root of the service named `full` (`<prefix>/<what>`): its static
/// configuration (`services/iox2_<hash>.service`, which holds its name) and the tags of the
/// nodes using it (`nodes/<node>/iox2_<hash>.service_tag`). Read from iceoryx2's own files,
/// since the service's shared state cannot be.
fn service_files(cfg: &IpcConfig, full: &str) -> (Option<String>, Vec<std::path::PathBuf>) {
    let root = root(cfg);
    let mut files = Vec::new();
    let mut hash = None;
    if let Ok(dir) = std::fs::read_dir(root.join("services")) {
        for e in dir.filter_map(|e| e.ok()) {
            let Ok(text) = std::fs::read_to_string(e.path()) else {
                continue;
            };
            let field = |k: &str| {
                text.lines()
                    .find_map(|l| l.strip_prefix(k))
                    .map(|v| v.trim().trim_start_matches('=').trim().trim_matches('"'))
                    .map(str::to_string)
            };
            if field("service_name").as_deref() == Some(full) {
                hash = field("service_hash");
                files.push(e.path());
            }
        }
    }
    if let Some(h) = &hash {
        if let Ok(nodes) = std::fs::read_dir(root.join("nodes")) {
            for n in nodes.filter_map(|e| e.ok()) {
                let tag = n.path().join(format!("iox2_{h}.service_tag"));
                if tag.exists() {
                    files.push(tag);
                }
            }
        }
    }
    (hash, files)
}

/// Living processes other than this one with a node that uses the service of `hash` (its tag
/// in the node's directory); with no hash known, every living process with a node.
fn living_users(cfg: &IpcConfig, config: &Config, hash: Option<&str>) -> Vec<u32> {
    let me = std::process::id();
    let root = root(cfg);
    let mut pids = Vec::new();
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(view) = state {
            let pid = view
                .details()
                .as_ref()
                .map(|d| d.process_id().value() as u32);
            let uses = hash.is_none_or(|h| {
                root.join("nodes")
                    .join(view.id().value().to_string())
                    .join(format!("iox2_{h}.service_tag"))
                    .exists()
            });
            if let Some(pid) = pid.filter(|&p| p != me && uses) {
                if !pids.contains(&pid) {
                    pids.push(pid);
                }
            }
        }
        CallbackProgression::Continue
    });
    pids
}

/// Find the daemon's services whose stored state is unreadable; remove those no living
/// process uses (the daemon then makes them anew), and return their names. A corrupt service
/// that a living process still uses: [`IpcError::CorruptState`], naming the processes and
/// the files.
pub fn repair_services(cfg: &IpcConfig) -> Result<Vec<String>, IpcError> {
    let config = iox_config(cfg)?;
    let mut repaired = Vec::new();
    for (what, pattern) in SERVICES {
        let name = service_name(cfg, what)?;
        let Err(e) = ipc::Service::details(&name, &config, pattern) else {
            continue;
        };
        if !is_corrupt(&e) {
            continue;
        }
        let full = format!("{}/{what}", cfg.prefix);
        let (hash, files) = service_files(cfg, &full);
        let users = living_users(cfg, &config, hash.as_deref());
        if !users.is_empty() {
            return Err(IpcError::CorruptState {
                service: full,
                message: format!("{e:?}"),
                pids: users,
                files,
                root: root(cfg),
            });
        }
        let n = node(cfg, &format!("xtiond-repair-{}", std::process::id()))?;
        // SAFETY: no living process other than this one uses the service (checked above from
        // the nodes' service tags), and this process has no port on it yet.
        let removed = unsafe { n.force_remove_service(&name, pattern) };
        match removed {
            Ok(_) => {
                tracing::warn!(
                    "service `{full}` ({pattern:?}): its stored state was unreadable (iceoryx2: \
                     {e:?}), left by a crashed process, and no living process used it: removed, \
                     to be made anew"
                );
                repaired.push(full);
            }
            Err(r) => {
                return Err(IpcError::CorruptState {
                    service: full,
                    message: format!("{e:?}; removing it failed: {r:?}"),
                    pids: Vec::new(),
                    files,
                    root: root(cfg),
                })
            }
        }
    }
    if !repaired.is_empty() {
        // Dead nodes whose cleanup the corrupt state had stopped.
        cleanup_dead_nodes(cfg);
    }
    Ok(repaired)
}
