//! Reading a file that a user or a configuration names: only a regular file, only up to a size
//! limit, and never blocking on open (`/dev/zero`, a FIFO, a directory are refused at once).
//! The rules live in the client crate ([`xtiond_client::file`]), which reads the daemon's
//! configuration file the same way; the limits of the daemon's own files are here.

pub use xtiond_client::file::{open_regular, read_regular, read_regular_text, MAX_CONFIG_BYTES};

/// The largest model file read (the bundled ones are at most 1.5 MB).
pub const MAX_MODEL_BYTES: u64 = 64 << 20;
/// The largest data file (a PCD cloud) read: a 640x480 organized cloud with every field is
/// under 30 MB.
pub const MAX_DATA_BYTES: u64 = 512 << 20;
