//! `diagnostic_msgs/msg/DiagnosticArray`, once a second: two entries, the daemon (its
//! status: device state, rates, frame accounting, last error) and the bridge (whether the
//! daemon is there, what it published).

use crate::msgs::builtin_interfaces::Time;
use crate::msgs::diagnostic_msgs::{
    DiagnosticArray, DiagnosticStatus, KeyValue, ERROR, OK, STALE, WARN,
};
use crate::msgs::std_msgs::Header;
use std::time::Duration;
use xtiond_client::client::{DaemonState, GoneReason};
use xtiond_client::transport::status::{DeviceState, Status};

/// What the bridge knows when it reports.
#[derive(Debug, Clone)]
pub struct View<'a> {
    /// `ipc.prefix`: names the entries (`PREFIX: daemon`, `PREFIX: ros2 bridge`).
    pub prefix: &'a str,
    /// None: never connected to a daemon.
    pub daemon: Option<DaemonState>,
    /// The last status received and its age.
    pub status: Option<(Status, Duration)>,
    /// Since the daemon's last message, when it is gone.
    pub silent_for: Option<Duration>,
    pub counts: Counts,
    /// The bridge's own latency over the last second, daemon publish → DDS write done: p50
    /// and p99, µs (None: no message).
    pub latency_us: Option<(u64, u64)>,
    /// DDS domain and the topics, for the bridge's entry.
    pub domain: u16,
    pub detections_topic: &'a str,
}

/// What the bridge has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Detections messages received from the daemon.
    pub received: u64,
    /// Detection3DArray messages published.
    pub published: u64,
    /// Publications DDS refused (each is in the log).
    pub publish_errors: u64,
    /// Times the daemon went away, and came back as another process.
    pub gone: u64,
    pub restarts: u64,
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.to_string(),
    }
}

fn reason(r: GoneReason) -> &'static str {
    match r {
        GoneReason::Silent => "silent",
        GoneReason::Died => "died",
        GoneReason::Stopped => "stopped",
    }
}

/// The daemon's entry: its status' fields as values (names as in `xtiond status --json`);
/// level from the device state, STALE when the daemon is gone (the values are its last).
pub fn daemon_entry(v: &View) -> DiagnosticStatus {
    let name = format!("{}: daemon", v.prefix);
    let Some((s, age)) = &v.status else {
        return DiagnosticStatus {
            level: if v.daemon.is_some() { WARN } else { ERROR },
            name,
            message: match v.daemon {
                None => format!("no daemon with ipc.prefix `{}` (not started?)", v.prefix),
                Some(_) => "no status from the daemon yet".into(),
            },
            ..Default::default()
        };
    };
    let mut values = Vec::new();
    if let Some(o) = s.to_json().as_object() {
        for (k, val) in o {
            let text = match val {
                serde_json::Value::String(t) => t.clone(),
                other => other.to_string(),
            };
            values.push(kv(k, text));
        }
    }
    values.push(kv("status_age_ms", age.as_millis()));
    let (level, message) = match (v.daemon, s.state()) {
        (Some(DaemonState::Gone(r)), _) => (
            STALE,
            format!("daemon gone ({}): these are its last values", reason(r)),
        ),
        (_, DeviceState::Streaming) => (
            OK,
            format!(
                "streaming, {:.1} fps in, {:.1} fps out",
                s.fps_in, s.fps_out
            ),
        ),
        (_, DeviceState::Starting) => (WARN, "camera starting".into()),
        (_, DeviceState::Stalled) => (WARN, "camera stalled (no frames; retrying)".into()),
        (_, DeviceState::Disconnected) => (
            ERROR,
            format!(
                "camera disconnected (next attempt in {} ms)",
                s.reconnect_delay_ms
            ),
        ),
        (_, DeviceState::Ended) => (WARN, "the recording ended".into()),
    };
    DiagnosticStatus {
        level,
        name,
        message,
        hardware_id: s.device_name(),
        values,
    }
}

/// The bridge's entry: OK while the daemon is there; ERROR, saying since when and why, when
/// it is gone or was never found.
pub fn bridge_entry(v: &View) -> DiagnosticStatus {
    let c = &v.counts;
    let (level, message, state) = match v.daemon {
        None => (
            ERROR,
            "waiting for the daemon: nothing to publish".to_string(),
            "absent".to_string(),
        ),
        Some(DaemonState::Up) => (
            OK,
            format!("publishing {}", v.detections_topic),
            "up".to_string(),
        ),
        Some(DaemonState::Gone(r)) => (
            ERROR,
            format!(
                "daemon gone ({}, {:.1} s ago): nothing published until it is back",
                reason(r),
                v.silent_for.unwrap_or_default().as_secs_f64()
            ),
            format!("gone ({})", reason(r)),
        ),
    };
    DiagnosticStatus {
        level,
        name: format!("{}: ros2 bridge", v.prefix),
        message,
        hardware_id: String::new(),
        values: vec![
            kv("daemon", state),
            kv("domain_id", v.domain),
            kv("received", c.received),
            kv("published", c.published),
            kv("publish_errors", c.publish_errors),
            kv("daemon_gone", c.gone),
            kv("daemon_restarts", c.restarts),
            kv("pid", std::process::id()),
            kv(
                "latency_p50_us",
                v.latency_us.map_or("-".into(), |l| l.0.to_string()),
            ),
            kv(
                "latency_p99_us",
                v.latency_us.map_or("-".into(), |l| l.1.to_string()),
            ),
        ],
    }
}

/// The whole array, stamped now.
pub fn array(v: &View) -> DiagnosticArray {
    DiagnosticArray {
        header: Header {
            stamp: Time::now(),
            frame_id: String::new(),
        },
        status: vec![daemon_entry(v), bridge_entry(v)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(state: DeviceState) -> Status {
        let mut s = Status {
            device_state: state as u32,
            fps_in: 30.0,
            fps_out: 29.5,
            pid: 4242,
            ..Default::default()
        };
        s.set_device_name("Dummy Device (Dummy)");
        s
    }

    fn view(daemon: Option<DaemonState>, s: Option<Status>) -> View<'static> {
        View {
            prefix: "xtiond",
            daemon,
            status: s.map(|s| (s, Duration::from_millis(120))),
            silent_for: Some(Duration::from_millis(1500)),
            counts: Counts::default(),
            latency_us: Some((180, 900)),
            domain: 0,
            detections_topic: "/xtiond/detections",
        }
    }

    #[test]
    fn levels_follow_the_device_and_the_daemon() {
        let a = array(&view(
            Some(DaemonState::Up),
            Some(status(DeviceState::Streaming)),
        ));
        assert_eq!(a.status[0].level, OK);
        assert_eq!(a.status[0].hardware_id, "Dummy Device (Dummy)");
        assert!(a.status[0]
            .values
            .iter()
            .any(|k| k.key == "pid" && k.value == "4242"));
        assert!(a.status[0]
            .values
            .iter()
            .any(|k| k.key == "device_state" && k.value == "streaming"));
        assert_eq!(a.status[1].level, OK);
        assert!(a.status[1]
            .values
            .iter()
            .any(|k| k.key == "latency_p99_us" && k.value == "900"));
        let a = array(&view(
            Some(DaemonState::Up),
            Some(status(DeviceState::Disconnected)),
        ));
        assert_eq!(a.status[0].level, ERROR);
        let gone = Some(DaemonState::Gone(GoneReason::Died));
        let a = array(&view(gone, Some(status(DeviceState::Streaming))));
        assert_eq!(a.status[0].level, STALE);
        assert_eq!(a.status[1].level, ERROR);
        assert!(
            a.status[1].message.contains("died, 1.5 s ago"),
            "{}",
            a.status[1].message
        );
        let a = array(&view(None, None));
        assert_eq!((a.status[0].level, a.status[1].level), (ERROR, ERROR));
    }
}
