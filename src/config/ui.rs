//! `[ui]`: the operator page.

use super::{invalid, ConfigError, Section};
use serde::{Deserialize, Serialize};

/// The operator page (`ui` module): off unless `listen` is set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct UiConfig {
    /// Serve the operator page on this address: `HOST:PORT`, or a bare `PORT` for loopback
    /// (127.0.0.1). None = no page. Read at start (not changeable at run time).
    pub listen: Option<String>,
    /// Host names the page answers to besides IP addresses and `localhost` (e.g. the
    /// machine's name, `robot-3.local`). A request naming any other host in its `Host` header
    /// is refused (421): a web page on a name that merely resolves to this machine (DNS
    /// rebinding) cannot use the page.
    pub hosts: Vec<String>,
}

impl UiConfig {
    /// The socket address to listen on, if the page is on.
    pub fn address(&self) -> Result<Option<std::net::SocketAddr>, ConfigError> {
        let Some(l) = &self.listen else {
            return Ok(None);
        };
        let l = l.trim();
        if let Ok(port) = l.parse::<u16>() {
            return Ok(Some(std::net::SocketAddr::from(([127, 0, 0, 1], port))));
        }
        use std::net::ToSocketAddrs;
        let mut addrs = l.to_socket_addrs().map_err(|e| {
            invalid(
                "ui.listen",
                format!("`{l}` is not HOST:PORT or PORT (e.g. 127.0.0.1:8080): {e}"),
            )
        })?;
        // Loopback first when a name resolves to several addresses (localhost).
        let all: Vec<_> = addrs.by_ref().collect();
        all.iter()
            .find(|a| a.ip().is_loopback())
            .or(all.first())
            .copied()
            .map(Some)
            .ok_or_else(|| invalid("ui.listen", format!("`{l}` resolves to no address")))
    }
}

impl Section for UiConfig {
    const NAME: &'static str = "ui";

    /// The address must parse (or resolve); host names are names, without a port.
    fn validate(&self) -> Result<(), ConfigError> {
        self.address()?;
        for h in &self.hosts {
            let ok = !h.is_empty()
                && h.len() <= 253
                && h.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'.');
            if !ok {
                return Err(invalid(
                    "ui.hosts",
                    format!(
                        "`{}` is not a host name (letters, digits, '-', '.'; no port)",
                        h.escape_debug()
                    ),
                ));
            }
        }
        Ok(())
    }
}
