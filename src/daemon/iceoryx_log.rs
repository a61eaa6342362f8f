//! iceoryx2's own log messages, routed into this process's `tracing` log.
//!
//! iceoryx2 prints its warnings to stderr with the whole state of the port concerned, tens of
//! kilobytes a line (a failed connection once per update). The daemon says what went wrong in
//! its own words (the service, the key, "too many open files (limit N)"), so iceoryx2's
//! messages go to the log at debug level (fatal ones at error), without that state beyond a
//! few hundred characters: `--log iceoryx2=debug` shows them.

use iceoryx2_log::{Log, LogLevel};

/// The longest part of iceoryx2's "origin" (the state it dumps) kept in a log line.
const ORIGIN_MAX: usize = 240;

struct ToTracing;

impl Log for ToTracing {
    fn log(&self, level: LogLevel, origin: core::fmt::Arguments, message: core::fmt::Arguments) {
        let mut origin = origin.to_string();
        if origin.len() > ORIGIN_MAX {
            let mut n = ORIGIN_MAX;
            while !origin.is_char_boundary(n) {
                n -= 1;
            }
            origin.truncate(n);
            origin.push('…');
        }
        match level {
            LogLevel::Fatal => tracing::error!(target: "iceoryx2", "{message} [{origin}]"),
            LogLevel::Error | LogLevel::Warn => {
                tracing::debug!(target: "iceoryx2", "{message} [{origin}]")
            }
            _ => tracing::trace!(target: "iceoryx2", "{message} [{origin}]"),
        }
    }
}

static LOGGER: ToTracing = ToTracing;

/// Route iceoryx2's messages into `tracing` (once per process; later calls, or a logger set
/// before, change nothing). Below warnings they are not even formatted, unless
/// `IOX2_LOG_LEVEL` asks for them.
pub fn install() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        iceoryx2_log::set_logger(&LOGGER);
        iceoryx2_log::set_log_level_from_env_or(LogLevel::Warn);
    });
}
