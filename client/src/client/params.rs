//! The daemon's parameters, read and changed over its control service: [`Client::get`],
//! [`Client::set`], and the same without a client ([`get_parameter`], [`set_parameters`]) for
//! tools that take no subscriber slot. A refusal is an answer, typed apart from a failure to
//! ask: [`ControlError::Refused`] means the daemon decided (nothing changed), any other error
//! means it may never have heard the request.

use super::Client;
use crate::transport::control::{ControlClient, OP_GET, OP_SET};
use crate::transport::{client_node, IpcError};
use crate::IpcConfig;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// The daemon answered and did not do what was asked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// Its reason, in its words: the key and the limit, or why a change was not applied
    /// ("not applied: it could not be decided within 10 s", "unknown key `segment.x`").
    pub reason: String,
    /// The configuration version in force when it answered (a refused SET leaves it as it
    /// was).
    pub config_version: u64,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

/// A SET the daemon applied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Applied {
    /// The configuration version the change made.
    pub config_version: u64,
    /// The daemon's answer: each key as it took it, full name and value.
    pub reply: String,
}

/// Why a GET or SET gave no value or was not applied.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The daemon refused: an unknown key, a value out of its range, a model file that does
    /// not load, a change it could not decide in time. A refused SET changed nothing (a SET
    /// is all-or-nothing).
    #[error("refused by the daemon: {0}")]
    Refused(Refusal),
    /// The request did not get an answer: no daemon, a full service, a timeout. After a
    /// timeout a SET's outcome is not known: read the values back.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl ControlError {
    /// The refusal, if the daemon refused.
    pub fn refusal(&self) -> Option<&Refusal> {
        match self {
            ControlError::Refused(r) => Some(r),
            ControlError::Ipc(_) => None,
        }
    }
}

impl Client {
    /// Read a parameter (or all of them, as TOML), waiting up to `timeout` for the answer
    /// (and for the control service of a daemon that is still starting). A zero `timeout`
    /// waits for nothing, and as no answer is there before it is asked for, it is
    /// `IpcError::Timeout` at once, nothing sent (as for [`Client::set`]); [`Client::status`]
    /// and [`Client::next`] with zero return what has already arrived.
    pub fn get(&self, key: Option<&str>, timeout: Duration) -> Result<String, ControlError> {
        let (_, text) = control_call(
            &self.node,
            &self.cfg,
            OP_GET,
            key.unwrap_or(""),
            timeout,
            true,
        )?;
        Ok(text)
    }

    /// Set parameters (`key=value` each); all-or-nothing. Allow a SET 15 s: the daemon
    /// answers once the change is checked (its model files loaded, a frame tried). A zero
    /// `timeout` sends nothing (`IpcError::Timeout` at once). After a timeout the outcome is
    /// not known: read the values back with [`Client::get`].
    pub fn set(&self, assignments: &[String], timeout: Duration) -> Result<Applied, ControlError> {
        let text = assignments.join("\n");
        let (config_version, reply) =
            control_call(&self.node, &self.cfg, OP_SET, &text, timeout, true)?;
        Ok(Applied {
            config_version,
            reply,
        })
    }
}

/// Read a parameter (or all of them, as TOML) over the daemon's control service alone, as
/// [`Client::get`] does, without subscribing to anything: what a tool that only reads or
/// changes parameters needs (`xtiond get`), so it takes no subscriber slot of any service.
/// No daemon: [`IpcError::NotRunning`] at once.
pub fn get_parameter(
    cfg: &IpcConfig,
    key: Option<&str>,
    timeout: Duration,
) -> Result<String, ControlError> {
    let node = control_node(cfg)?;
    let (_, text) = control_call(&node, cfg, OP_GET, key.unwrap_or(""), timeout, false)?;
    Ok(text)
}

/// Set parameters over the control service alone, as [`Client::set`] does (see
/// [`get_parameter`]).
pub fn set_parameters(
    cfg: &IpcConfig,
    assignments: &[String],
    timeout: Duration,
) -> Result<Applied, ControlError> {
    let node = control_node(cfg)?;
    let (config_version, reply) =
        control_call(&node, cfg, OP_SET, &assignments.join("\n"), timeout, false)?;
    Ok(Applied {
        config_version,
        reply,
    })
}

fn control_node(cfg: &IpcConfig) -> Result<Node<ipc::Service>, IpcError> {
    client_node(
        cfg,
        &format!("xtiond-control-{}", std::process::id()),
        "control",
    )
}

/// One request and its answer: the configuration version and the text when the daemon did
/// it, [`ControlError::Refused`] when it did not.
fn control_call(
    node: &Node<ipc::Service>,
    cfg: &IpcConfig,
    op: u32,
    text: &str,
    timeout: Duration,
    wait_for_daemon: bool,
) -> Result<(u64, String), ControlError> {
    // No answer is ever there already: a zero timeout sends nothing (a SET sent and given
    // up on at once could still be applied after the caller was told it timed out).
    if timeout.is_zero() {
        return Err(IpcError::Timeout(timeout).into());
    }
    let deadline = Instant::now() + timeout;
    let c = loop {
        match ControlClient::open(node, cfg) {
            Err(IpcError::NotRunning { .. }) if wait_for_daemon && Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(20))
            }
            r => break r?,
        }
    };
    let left = deadline.saturating_duration_since(Instant::now());
    let (ok, version, text) = c.call(op, text, left)?;
    if ok {
        Ok((version, text))
    } else {
        Err(ControlError::Refused(Refusal {
            reason: text,
            config_version: version,
        }))
    }
}
