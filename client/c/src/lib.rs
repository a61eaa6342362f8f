//! `libxtiond_client.so`: the C ABI over `xtiond_client::Client`, declared in
//! `include/xtiond_client.h` (which documents every function; keep the two in step:
//! tests/e2e/c_client.rs compares the header's prototypes with the ones here).
//!
//! Every function returns a result code (`error.rs`) and sets the calling thread's last error
//! message; none lets a panic cross into C; every pointer is checked for NULL and every string
//! for UTF-8; a client handle is a token looked up before use (`handles.rs`: a closed or
//! made-up one is `XTIOND_ERR_HANDLE`). A client is used on the thread that opened it
//! (iceoryx2's ports belong to their thread): calls from another thread fail with
//! `XTIOND_ERR_WRONG_THREAD`.

mod error;
mod handles;

use client::client::{Client, ControlError, DaemonState, Event, GoneReason};
use client::transport::control::TEXT_LEN;
use client::transport::detections::Detections;
use client::transport::status::Status;
use client::IpcConfig;
use error::*;
use handles::{Handle, Open};
use std::ffi::{c_char, c_int, CStr};
use std::time::Duration;

const XTIOND_DAEMON_UP: c_int = 0;
const XTIOND_DAEMON_SILENT: c_int = 1;
const XTIOND_DAEMON_DIED: c_int = 2;
const XTIOND_DAEMON_STOPPED: c_int = 3;

fn ms(v: u32) -> Duration {
    Duration::from_millis(u64::from(v))
}

/// An optional C string argument (NULL = None).
///
/// # Safety
/// `p` is NULL or a NUL-terminated string valid for the call.
unsafe fn opt_str<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>, Failure> {
    if p.is_null() {
        return Ok(None);
    }
    // SAFETY: the caller's contract.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map(Some)
        .map_err(|e| Failure::new(XTIOND_ERR_UTF8, format!("{what} is not UTF-8: {e}")))
}

/// A required C string argument.
///
/// # Safety
/// As [`opt_str`].
unsafe fn req_str<'a>(p: *const c_char, what: &str) -> Result<&'a str, Failure> {
    // SAFETY: the caller's contract.
    unsafe { opt_str(p, what) }?
        .ok_or_else(|| Failure::new(XTIOND_ERR_NULL, format!("{what} is NULL")))
}

fn non_null<T>(p: *mut T, what: &str) -> Result<*mut T, Failure> {
    if p.is_null() {
        Err(Failure::new(XTIOND_ERR_NULL, format!("{what} is NULL")))
    } else {
        Ok(p)
    }
}

/// The client behind a handle: one this library handed out, not closed, used on its own
/// thread (`handles`).
fn client<'a>(h: *mut Handle, what: &str) -> Result<&'a Client, Failure> {
    handles::get(h, what).map(|o| &o.client)
}

/// Copy `text` into `buf` (`len` bytes, NUL-terminated). Too small: as much as fits, and an
/// error naming the size needed.
///
/// # Safety
/// `buf` is NULL or writable for `len` bytes.
unsafe fn put(text: &str, buf: *mut c_char, len: usize, what: &str) -> Result<(), Failure> {
    let buf = non_null(buf, what)?;
    if len == 0 {
        return Err(Failure::new(
            XTIOND_ERR_BUFFER_TOO_SMALL,
            format!("{what}: a buffer of 0 bytes; {} needed", text.len() + 1),
        ));
    }
    let mut n = text.len().min(len - 1);
    while !text.is_char_boundary(n) {
        n -= 1;
    }
    // SAFETY: `buf` holds `len` > n bytes (the caller's contract).
    unsafe {
        std::ptr::copy_nonoverlapping(text.as_ptr(), buf as *mut u8, n);
        *buf.add(n) = 0;
    }
    if n < text.len() {
        return Err(Failure::new(
            XTIOND_ERR_BUFFER_TOO_SMALL,
            format!(
                "{what}: {} bytes needed, the buffer has {len} (truncated)",
                text.len() + 1
            ),
        ));
    }
    Ok(())
}

/// Check an `out` argument and clear it, so that it is NULL on every failure.
///
/// # Safety
/// `out` NULL or writable.
unsafe fn cleared(out: *mut *mut Handle) -> Result<*mut *mut Handle, Failure> {
    let out = non_null(out, "out")?;
    // SAFETY: writable (the caller's contract).
    unsafe { *out = std::ptr::null_mut() };
    Ok(out)
}

/// `out` from [`cleared`].
fn open_with(cfg: IpcConfig, timeout_ms: u32, out: *mut *mut Handle) -> Result<c_int, Failure> {
    let client = Client::builder(&cfg)
        .wait_for_daemon(ms(timeout_ms))
        .connect()?;
    let h = handles::insert(Open {
        client,
        thread: std::thread::current().id(),
    });
    // SAFETY: as above.
    unsafe { *out = h };
    Ok(XTIOND_OK)
}

/// The library's version, e.g. "0.1.0" (static).
#[no_mangle]
pub extern "C" fn xtiond_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

/// The calling thread's last error message ("" after a call that succeeded); valid until the
/// thread's next call into the library.
#[no_mangle]
pub extern "C" fn xtiond_last_error() -> *const c_char {
    last_error()
}

/// The name of a result code ("XTIOND_ERR_TIMEOUT"; "XTIOND_UNKNOWN" for others; static).
#[no_mangle]
pub extern "C" fn xtiond_result_name(code: c_int) -> *const c_char {
    NAMES
        .iter()
        .find(|(c, _)| *c == code)
        .map_or("XTIOND_UNKNOWN\0", |(_, n)| n)
        .as_ptr() as *const c_char
}

/// Open a client of the daemon with `prefix` (NULL: "xtiond") whose iceoryx2 root is
/// `ipc_root` (NULL: iceoryx2's default), retrying up to `timeout_ms` while no daemon runs.
///
/// # Safety
/// Strings NULL or NUL-terminated; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn xtiond_open(
    prefix: *const c_char,
    ipc_root: *const c_char,
    timeout_ms: u32,
    out: *mut *mut Handle,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's contract.
        let out = unsafe { cleared(out) }?;
        let mut cfg = IpcConfig::default();
        // SAFETY: the caller's contract.
        if let Some(p) = unsafe { opt_str(prefix, "prefix") }? {
            if p.is_empty() {
                return Err(Failure::new(XTIOND_ERR_ARGUMENT, "prefix is empty"));
            }
            cfg.prefix = p.to_string();
        }
        // SAFETY: the caller's contract.
        if let Some(r) = unsafe { opt_str(ipc_root, "ipc_root") }? {
            if r.trim().is_empty() {
                return Err(Failure::new(
                    XTIOND_ERR_ARGUMENT,
                    "ipc_root is empty (NULL: iceoryx2's default, /tmp/iceoryx2)",
                ));
            }
            cfg.root = Some(r.into());
        }
        open_with(cfg, timeout_ms, out)
    })
}

/// The `[ipc]` section of a daemon configuration file (defaults where absent).
fn ipc_section(path: &str) -> Result<IpcConfig, Failure> {
    let bad = |m: String| {
        let m = m.trim_end();
        Failure::new(XTIOND_ERR_CONFIG, format!("config file {path}: {m}"))
    };
    // The daemon's own rules: a regular file of at most 1 MB, opened without waiting (a FIFO
    // or /dev/zero is refused at once).
    let text =
        client::file::read_regular_text(std::path::Path::new(path), client::file::MAX_CONFIG_BYTES)
            .map_err(|e| bad(e.to_string()))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    match table.get("ipc") {
        None => Ok(IpcConfig::default()),
        Some(v) => v
            .clone()
            .try_into::<IpcConfig>()
            .map_err(|e| bad(format!("[ipc]: {e}"))),
    }
}

/// Open a client of the daemon configured by `config_file` (its `[ipc]` prefix and root).
///
/// # Safety
/// As [`xtiond_open`].
#[no_mangle]
pub unsafe extern "C" fn xtiond_open_config(
    config_file: *const c_char,
    timeout_ms: u32,
    out: *mut *mut Handle,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's contract.
        let out = unsafe { cleared(out) }?;
        // SAFETY: the caller's contract.
        let path = unsafe { req_str(config_file, "config_file") }?;
        open_with(ipc_section(path)?, timeout_ms, out)
    })
}

/// Close a client (NULL: nothing). A handle that is not a live client of this library (closed
/// already, made up) is left alone, and said so in the last error; on another thread than
/// the one that opened it the client is left open (its ports cannot be released there).
///
/// # Safety
/// None needed: `client` is looked up, never dereferenced.
#[no_mangle]
pub unsafe extern "C" fn xtiond_close(client: *mut Handle) {
    let _ = guard(|| {
        if client.is_null() {
            return Ok(XTIOND_OK);
        }
        match handles::remove(client) {
            Ok(open) => {
                drop(open);
                Ok(XTIOND_OK)
            }
            Err(f) if f.code == XTIOND_ERR_WRONG_THREAD => Err(Failure::new(
                XTIOND_ERR_WRONG_THREAD,
                "xtiond_close on another thread than the client's: left open",
            )),
            Err(f) => Err(f),
        }
    });
}

/// Set the silence after which the daemon is reported gone (default 1000 ms).
///
/// # Safety
/// `client` NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn xtiond_set_silence(client: *mut Handle, silence_ms: u32) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_set_silence")?;
        if silence_ms == 0 {
            return Err(Failure::new(XTIOND_ERR_ARGUMENT, "silence_ms is 0"));
        }
        c.set_silence(ms(silence_ms));
        Ok(XTIOND_OK)
    })
}

/// Wait up to `timeout_ms` for the next detections (copied into `out`: XTIOND_OK) or change
/// of the daemon's state (XTIOND_GONE, XTIOND_BACK, XTIOND_RESTARTED; `out` untouched);
/// XTIOND_TIMEOUT when neither came.
///
/// # Safety
/// `client` NULL or a live handle; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn xtiond_wait(
    client: *mut Handle,
    timeout_ms: u32,
    out: *mut Detections,
) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_wait")?;
        let out = non_null(out, "out")?;
        Ok(match c.next(ms(timeout_ms))? {
            Some(Event::Detections(d)) => {
                // SAFETY: `out` is writable (the caller's contract); Detections is plain data.
                unsafe { out.write(d) };
                XTIOND_OK
            }
            Some(Event::Gone { .. }) => XTIOND_GONE,
            Some(Event::Back) => XTIOND_BACK,
            Some(Event::Restarted { .. }) => XTIOND_RESTARTED,
            None => XTIOND_TIMEOUT,
        })
    })
}

/// The daemon as the client last saw it: XTIOND_DAEMON_UP, or gone for a reason.
///
/// # Safety
/// `client` NULL or a live handle; `state` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn xtiond_daemon_state(client: *mut Handle, state: *mut c_int) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_daemon_state")?;
        let state = non_null(state, "state")?;
        let v = match c.daemon_state() {
            DaemonState::Up => XTIOND_DAEMON_UP,
            DaemonState::Gone(GoneReason::Silent) => XTIOND_DAEMON_SILENT,
            DaemonState::Gone(GoneReason::Died) => XTIOND_DAEMON_DIED,
            DaemonState::Gone(GoneReason::Stopped) => XTIOND_DAEMON_STOPPED,
        };
        // SAFETY: writable (the caller's contract).
        unsafe { state.write(v) };
        Ok(XTIOND_OK)
    })
}

/// The daemon's pid from its last status (0 before the first).
///
/// # Safety
/// `client` NULL or a live handle; `pid` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn xtiond_daemon_pid(client: *mut Handle, pid: *mut u32) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_daemon_pid")?;
        let pid = non_null(pid, "pid")?;
        // SAFETY: writable (the caller's contract).
        unsafe { pid.write(c.daemon_pid().unwrap_or(0)) };
        Ok(XTIOND_OK)
    })
}

/// The number of names in the label table held.
///
/// # Safety
/// `client` NULL or a live handle; `count` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn xtiond_label_count(client: *mut Handle, count: *mut u32) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_label_count")?;
        let count = non_null(count, "count")?;
        // SAFETY: writable (the caller's contract).
        unsafe { count.write(c.labels().len() as u32) };
        Ok(XTIOND_OK)
    })
}

/// The name of `label_id` ("unclassified" for -1, "unknown" for -2), NUL-terminated into
/// `buf` (XTIOND_LABEL_NAME_MAX bytes always suffice).
///
/// # Safety
/// `client` NULL or a live handle; `buf` NULL or writable for `buf_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn xtiond_label_name(
    client: *mut Handle,
    label_id: i32,
    buf: *mut c_char,
    buf_len: usize,
) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_label_name")?;
        // SAFETY: the caller's contract.
        unsafe { put(&c.label_name(label_id), buf, buf_len, "buf") }?;
        Ok(XTIOND_OK)
    })
}

/// The daemon's current status (the last one if recent, else the next, waiting up to
/// `timeout_ms`: XTIOND_ERR_TIMEOUT when none comes).
///
/// # Safety
/// `client` NULL or a live handle; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn xtiond_status(
    client: *mut Handle,
    timeout_ms: u32,
    out: *mut Status,
) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_status")?;
        let out = non_null(out, "out")?;
        let s = c.status(ms(timeout_ms))?;
        // SAFETY: writable (the caller's contract); Status is plain data.
        unsafe { out.write(s) };
        Ok(XTIOND_OK)
    })
}

/// A text for the control service, checked for length.
fn request_text<'a>(s: &'a str, what: &str) -> Result<&'a str, Failure> {
    if s.len() >= TEXT_LEN {
        return Err(Failure::new(
            XTIOND_ERR_ARGUMENT,
            format!("{what}: {} bytes, at most {} fit", s.len(), TEXT_LEN - 1),
        ));
    }
    Ok(s)
}

/// A timeout for a call that needs the daemon's answer: 0 cannot be met (the answer takes a
/// round trip), and a SET sent and then given up on at once could still be applied.
fn answer_timeout(timeout_ms: u32, what: &str) -> Result<Duration, Failure> {
    if timeout_ms == 0 {
        return Err(Failure::new(
            XTIOND_ERR_ARGUMENT,
            format!(
                "{what}: timeout_ms is 0, and the daemon's answer takes a round trip: nothing \
                 sent (a GET is answered at once, allow a SET 15000 ms)"
            ),
        ));
    }
    Ok(ms(timeout_ms))
}

/// The daemon's answer as (done, its text); an error when it gave none.
fn answered(r: Result<String, ControlError>) -> Result<(bool, String), Failure> {
    match r {
        Ok(text) => Ok((true, text)),
        Err(ControlError::Refused(r)) => Ok((false, r.reason)),
        Err(ControlError::Ipc(e)) => Err(e.into()),
    }
}

/// A GET's answer: the text into `buf`. Refused: XTIOND_ERR_REFUSED whatever the buffer (the
/// whole reason in the last error); a value cut to fit is not the value:
/// XTIOND_ERR_BUFFER_TOO_SMALL.
///
/// # Safety
/// As [`put`].
unsafe fn got((ok, text): (bool, String), buf: *mut c_char, len: usize) -> Result<c_int, Failure> {
    // SAFETY: the caller's contract.
    let fitted = unsafe { put(&text, buf, len, "buf") };
    match (ok, fitted) {
        (false, _) => Err(Failure::new(XTIOND_ERR_REFUSED, text)),
        (true, Err(f)) => Err(f),
        (true, Ok(())) => Ok(XTIOND_OK),
    }
}

/// A SET's outcome, whatever the buffer: XTIOND_OK applied, XTIOND_ERR_REFUSED refused (the
/// whole reason in the last error). The reply is cut to fit `buf` if need be; then the last
/// error says so, also after XTIOND_OK.
///
/// # Safety
/// As [`put`].
unsafe fn outcome(
    (ok, text): (bool, String),
    buf: *mut c_char,
    len: usize,
) -> Result<c_int, Failure> {
    // SAFETY: the caller's contract.
    let fitted = unsafe { put(&text, buf, len, "reply") };
    if !ok {
        return Err(Failure::new(XTIOND_ERR_REFUSED, text));
    }
    if let Err(f) = fitted {
        note(format!("applied; {}", f.message));
    }
    Ok(XTIOND_OK)
}

/// Read a parameter (`key`, e.g. "classify.threshold"; NULL: the whole configuration), as
/// TOML text into `buf`; XTIOND_ERR_REFUSED for an unknown key (the reason in `buf` too).
///
/// # Safety
/// `client` NULL or a live handle; `key` NULL or NUL-terminated; `buf` NULL or writable for
/// `buf_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn xtiond_get(
    client: *mut Handle,
    key: *const c_char,
    timeout_ms: u32,
    buf: *mut c_char,
    buf_len: usize,
) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_get")?;
        // SAFETY: the caller's contract.
        let key = unsafe { opt_str(key, "key") }?
            .map(|k| request_text(k, "key"))
            .transpose()?;
        non_null(buf, "buf")?;
        let reply = answered(c.get(key, answer_timeout(timeout_ms, "xtiond_get")?))?;
        // SAFETY: the caller's contract.
        unsafe { got(reply, buf, buf_len) }
    })
}

/// Set parameters: `assignments` is one `key=value` per line, applied together from the next
/// frame or not at all (XTIOND_ERR_REFUSED, the reason in `reply`); `reply` gets the values
/// now in force.
///
/// # Safety
/// `client` NULL or a live handle; `assignments` NUL-terminated; `reply` NULL or writable for
/// `reply_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn xtiond_set(
    client: *mut Handle,
    assignments: *const c_char,
    timeout_ms: u32,
    reply: *mut c_char,
    reply_len: usize,
) -> c_int {
    guard(|| {
        let c = self::client(client, "xtiond_set")?;
        // SAFETY: the caller's contract.
        let text = request_text(
            unsafe { req_str(assignments, "assignments") }?,
            "assignments",
        )?;
        if text.trim().is_empty() {
            return Err(Failure::new(XTIOND_ERR_ARGUMENT, "assignments is empty"));
        }
        non_null(reply, "reply")?;
        if reply_len == 0 {
            return Err(Failure::new(
                XTIOND_ERR_BUFFER_TOO_SMALL,
                "reply: a buffer of 0 bytes (not even the NUL fits): nothing sent",
            ));
        }
        let timeout = answer_timeout(timeout_ms, "xtiond_set")?;
        let lines: Vec<String> = text.lines().map(str::to_string).collect();
        let r = answered(c.set(&lines, timeout).map(|a| a.reply))?;
        // SAFETY: the caller's contract.
        unsafe { outcome(r, reply, reply_len) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CString;

    extern "C" {
        #[link_name = "mkfifo"]
        fn libc_mkfifo(path: *const c_char, mode: u32) -> c_int;
    }

    fn last() -> String {
        // SAFETY: a valid string of this thread.
        unsafe { CStr::from_ptr(xtiond_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn null_pointers_are_errors_not_crashes() {
        let mut h: *mut Handle = std::ptr::null_mut();
        let mut d = Detections::default();
        let mut s = Status::default();
        let mut n = 0u32;
        let mut buf = [0 as c_char; 64];
        let null: *mut Handle = std::ptr::null_mut();
        // SAFETY: the functions under test must accept NULL everywhere.
        unsafe {
            assert_eq!(
                xtiond_open(std::ptr::null(), std::ptr::null(), 0, std::ptr::null_mut()),
                XTIOND_ERR_NULL
            );
            assert!(last().contains("out"), "{}", last());
            assert_eq!(
                xtiond_open_config(std::ptr::null(), 0, &mut h),
                XTIOND_ERR_NULL
            );
            assert!(h.is_null());
            assert_eq!(xtiond_wait(null, 0, &mut d), XTIOND_ERR_NULL);
            assert!(last().contains("client"), "{}", last());
            assert_eq!(xtiond_status(null, 0, &mut s), XTIOND_ERR_NULL);
            assert_eq!(xtiond_label_count(null, &mut n), XTIOND_ERR_NULL);
            assert_eq!(
                xtiond_label_name(null, 0, buf.as_mut_ptr(), 64),
                XTIOND_ERR_NULL
            );
            assert_eq!(
                xtiond_get(null, std::ptr::null(), 0, buf.as_mut_ptr(), 64),
                XTIOND_ERR_NULL
            );
            assert_eq!(
                xtiond_set(null, c"a=1".as_ptr(), 0, buf.as_mut_ptr(), 64),
                XTIOND_ERR_NULL
            );
            assert_eq!(xtiond_set_silence(null, 100), XTIOND_ERR_NULL);
            let mut st = 0;
            assert_eq!(xtiond_daemon_state(null, &mut st), XTIOND_ERR_NULL);
            assert_eq!(xtiond_daemon_pid(null, &mut n), XTIOND_ERR_NULL);
            xtiond_close(null);
            assert_eq!(last(), "");
        }
    }

    #[test]
    fn handles_the_library_did_not_hand_out_are_errors_not_crashes() {
        let mut d = Detections::default();
        let mut buf = [0 as c_char; 64];
        let mut local = 0u64;
        for h in [
            0x10usize as *mut Handle,
            &mut local as *mut u64 as *mut Handle,
            usize::MAX as *mut Handle,
        ] {
            // SAFETY: the functions under test must not dereference a handle.
            unsafe {
                assert_eq!(xtiond_wait(h, 0, &mut d), XTIOND_ERR_HANDLE);
                assert!(
                    last().contains("not a client of this library"),
                    "{}",
                    last()
                );
                assert_eq!(
                    xtiond_get(h, std::ptr::null(), 100, buf.as_mut_ptr(), 64),
                    XTIOND_ERR_HANDLE
                );
                assert_eq!(xtiond_set_silence(h, 100), XTIOND_ERR_HANDLE);
                xtiond_close(h);
                assert!(last().contains("xtiond_close"), "{}", last());
            }
        }
        assert_eq!(local, 0);
    }

    #[test]
    fn bad_utf8_and_bad_arguments_are_errors() {
        // Not NULL before: every failure leaves it NULL.
        let mut h: *mut Handle = std::ptr::NonNull::dangling().as_ptr();
        let bad = CString::new(vec![b'x', 0xff, b'y']).unwrap();
        // SAFETY: valid (if not UTF-8) C strings and a writable out pointer.
        unsafe {
            assert_eq!(
                xtiond_open(bad.as_ptr(), std::ptr::null(), 0, &mut h),
                XTIOND_ERR_UTF8
            );
            assert!(last().contains("prefix is not UTF-8"), "{}", last());
            assert_eq!(
                xtiond_open(std::ptr::null(), bad.as_ptr(), 0, &mut h),
                XTIOND_ERR_UTF8
            );
            assert_eq!(
                xtiond_open(c"".as_ptr(), std::ptr::null(), 0, &mut h),
                XTIOND_ERR_ARGUMENT
            );
            assert_eq!(xtiond_open_config(bad.as_ptr(), 0, &mut h), XTIOND_ERR_UTF8);
            assert!(h.is_null());
        }
    }

    #[test]
    fn config_files_give_the_ipc_section_or_say_what_is_wrong() {
        let dir = std::env::temp_dir().join(format!("xtiond-capi-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good.toml");
        std::fs::write(
            &good,
            "[camera]\nuri = \"x\"\n[ipc]\nprefix = \"cell2\"\nroot = \"/run/x\"\n",
        )
        .unwrap();
        let cfg = ipc_section(good.to_str().unwrap()).unwrap();
        assert_eq!(
            (cfg.prefix.as_str(), cfg.root),
            ("cell2", Some("/run/x".into()))
        );
        let none = dir.join("none.toml");
        std::fs::write(&none, "[camera]\nuri = \"x\"\n").unwrap();
        assert_eq!(
            ipc_section(none.to_str().unwrap()).unwrap(),
            IpcConfig::default()
        );
        let typo = dir.join("typo.toml");
        std::fs::write(&typo, "[ipc]\nprefx = \"cell2\"\n").unwrap();
        let e = ipc_section(typo.to_str().unwrap()).unwrap_err();
        assert_eq!(e.code, XTIOND_ERR_CONFIG);
        assert!(
            e.message.contains("prefx") && e.message.contains("typo.toml"),
            "{}",
            e.message
        );
        let e = ipc_section(dir.join("absent.toml").to_str().unwrap()).unwrap_err();
        assert_eq!(e.code, XTIOND_ERR_CONFIG);
        // The daemon's file rules: endless devices and FIFOs are refused at once.
        let fifo = dir.join("cfg.fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo in our own directory.
        assert_eq!(unsafe { libc_mkfifo(c.as_ptr(), 0o600) }, 0);
        let t = std::time::Instant::now();
        for (path, says) in [
            ("/dev/zero", "character device"),
            (fifo.to_str().unwrap(), "FIFO"),
        ] {
            let e = ipc_section(path).unwrap_err();
            assert_eq!(e.code, XTIOND_ERR_CONFIG);
            assert!(e.message.contains(says), "{}", e.message);
        }
        assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
        let big = dir.join("big.toml");
        std::fs::write(&big, vec![b'#'; 2 << 20]).unwrap();
        let e = ipc_section(big.to_str().unwrap()).unwrap_err();
        assert!(e.message.contains("over the limit"), "{}", e.message);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_small_buffer_gets_what_fits_and_an_error() {
        let mut buf = [1 as c_char; 6];
        // SAFETY: a writable buffer of the given length.
        unsafe {
            assert!(put("blue_can", buf.as_mut_ptr(), 6, "buf").is_err());
            assert_eq!(CStr::from_ptr(buf.as_ptr()).to_str().unwrap(), "blue_");
            // Not cut inside a UTF-8 character.
            assert!(put("ab\u{e9}", buf.as_mut_ptr(), 3, "buf").is_err());
            assert_eq!(CStr::from_ptr(buf.as_ptr()).to_str().unwrap(), "ab");
            put("nut", buf.as_mut_ptr(), 6, "buf").unwrap();
            assert_eq!(CStr::from_ptr(buf.as_ptr()).to_str().unwrap(), "nut");
            let e = put("nut", buf.as_mut_ptr(), 0, "buf").unwrap_err();
            assert_eq!(e.code, XTIOND_ERR_BUFFER_TOO_SMALL);
        }
    }

    #[test]
    fn no_daemon_is_not_running_and_names_are_static() {
        let root = std::env::temp_dir().join(format!("xtiond-capi-root-{}", std::process::id()));
        let root_c = CString::new(root.to_str().unwrap()).unwrap();
        let mut h: *mut Handle = std::ptr::null_mut();
        // SAFETY: valid strings, a writable out pointer.
        let code = unsafe { xtiond_open(c"nobody-here".as_ptr(), root_c.as_ptr(), 0, &mut h) };
        assert_eq!(code, XTIOND_ERR_NOT_RUNNING, "{}", last());
        assert!(h.is_null());
        assert!(last().contains("nobody-here/"), "{}", last());
        // A client creates nothing: no root where there was none.
        assert!(!root.exists(), "{} was created", root.display());
        // SAFETY: valid strings, a writable out pointer.
        let code = unsafe { xtiond_open(std::ptr::null(), c" ".as_ptr(), 0, &mut h) };
        assert_eq!(code, XTIOND_ERR_ARGUMENT, "{}", last());
        assert!(last().contains("ipc_root is empty"), "{}", last());
        // SAFETY: static strings.
        let name = |c| {
            unsafe { CStr::from_ptr(xtiond_result_name(c)) }
                .to_str()
                .unwrap()
        };
        assert_eq!(name(XTIOND_ERR_NOT_RUNNING), "XTIOND_ERR_NOT_RUNNING");
        assert_eq!(name(12345), "XTIOND_UNKNOWN");
        // SAFETY: static string.
        let v = unsafe { CStr::from_ptr(xtiond_version()) }
            .to_str()
            .unwrap();
        assert_eq!(v, env!("CARGO_PKG_VERSION"));
    }
}
