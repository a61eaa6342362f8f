//! Reading a file that a user or a configuration names: only a regular file, only up to a size
//! limit, and never blocking on open. The daemon reads its configuration, models and data
//! this way, and a client the daemon's configuration file (`xtiond_open_config` in C).
//!
//! A path can name anything: `/dev/zero` (endless bytes), a FIFO (an `open` that waits for a
//! writer forever), a directory, a terminal. [`read_regular`] opens without waiting
//! (`O_NONBLOCK`, ignored by regular files), checks what the open file is (`fstat` on the open
//! descriptor, so the file cannot be swapped between the check and the read), refuses anything
//! but a regular file of at most `max` bytes, and reads at most `max` bytes even if the file
//! grows meanwhile. Its errors are `io::Error`s whose text says what the path is instead.

use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// The largest configuration file read (the daemon's, and `[ipc]` sections read by clients).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

fn refuse(what: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, what)
}

/// What a non-regular file is, in words.
fn kind(ft: std::fs::FileType) -> &'static str {
    if ft.is_dir() {
        "a directory"
    } else if ft.is_fifo() {
        "a FIFO (named pipe)"
    } else if ft.is_char_device() {
        "a character device"
    } else if ft.is_block_device() {
        "a block device"
    } else if ft.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// Open `path` for reading and check that it is a regular file of at most `max` bytes.
pub fn open_regular(path: &Path, max: u64) -> std::io::Result<(std::fs::File, u64)> {
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    let meta = f.metadata()?;
    let ft = meta.file_type();
    if !ft.is_file() {
        return Err(refuse(format!("{}, not a regular file", kind(ft))));
    }
    if meta.len() > max {
        return Err(refuse(format!(
            "{} bytes, over the limit of {} bytes",
            meta.len(),
            max
        )));
    }
    Ok((f, meta.len()))
}

/// The bytes of the regular file `path`, at most `max` of them (see the module).
pub fn read_regular(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let (f, len) = open_regular(path, max)?;
    let mut out = Vec::with_capacity(len as usize);
    f.take(max + 1).read_to_end(&mut out)?;
    if out.len() as u64 > max {
        return Err(refuse(format!(
            "grew over the limit of {max} bytes while being read"
        )));
    }
    Ok(out)
}

/// As [`read_regular`], as UTF-8 text.
pub fn read_regular_text(path: &Path, max: u64) -> std::io::Result<String> {
    String::from_utf8(read_regular(path, max)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_directories_fifos_and_big_files_are_refused_without_blocking() {
        let e = read_regular(Path::new("/dev/zero"), 1024).unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
        let e = read_regular(Path::new("/tmp"), 1024).unwrap_err();
        assert!(e.to_string().contains("directory"), "{e}");
        let dir = std::env::temp_dir().join(format!("xtiond-client-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo on a path we own.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read_regular(&fifo, 1024).unwrap_err();
        assert!(e.to_string().contains("FIFO"), "{e}");
        let big = dir.join("big");
        std::fs::write(&big, vec![b'x'; 2048]).unwrap();
        let e = read_regular(&big, 1024).unwrap_err();
        assert!(e.to_string().contains("over the limit"), "{e}");
        assert_eq!(read_regular(&big, 4096).unwrap().len(), 2048);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
