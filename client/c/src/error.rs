//! Result codes, the thread's last error message, and the guard every exported function runs
//! its body in: no panic crosses into C (it becomes `XTIOND_ERR_PANIC` with a message).

use client::IpcError;
use std::cell::RefCell;
use std::ffi::{c_char, c_int, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

// Keep in step with `include/xtiond_client.h` (tests/e2e/c_client.rs compares them).
pub const XTIOND_OK: c_int = 0;
pub const XTIOND_TIMEOUT: c_int = 1;
pub const XTIOND_GONE: c_int = 2;
pub const XTIOND_BACK: c_int = 3;
pub const XTIOND_RESTARTED: c_int = 4;
pub const XTIOND_ERR_NULL: c_int = -1;
pub const XTIOND_ERR_UTF8: c_int = -2;
pub const XTIOND_ERR_ARGUMENT: c_int = -3;
pub const XTIOND_ERR_BUFFER_TOO_SMALL: c_int = -4;
pub const XTIOND_ERR_NOT_RUNNING: c_int = -5;
pub const XTIOND_ERR_PERMISSION: c_int = -6;
pub const XTIOND_ERR_TIMEOUT: c_int = -7;
pub const XTIOND_ERR_REFUSED: c_int = -8;
pub const XTIOND_ERR_CONFIG: c_int = -9;
pub const XTIOND_ERR_IPC: c_int = -10;
pub const XTIOND_ERR_WRONG_THREAD: c_int = -11;
pub const XTIOND_ERR_PANIC: c_int = -12;
pub const XTIOND_ERR_HANDLE: c_int = -13;

/// Every code with its name, for `xtiond_result_name`.
pub const NAMES: &[(c_int, &str)] = &[
    (XTIOND_OK, "XTIOND_OK\0"),
    (XTIOND_TIMEOUT, "XTIOND_TIMEOUT\0"),
    (XTIOND_GONE, "XTIOND_GONE\0"),
    (XTIOND_BACK, "XTIOND_BACK\0"),
    (XTIOND_RESTARTED, "XTIOND_RESTARTED\0"),
    (XTIOND_ERR_NULL, "XTIOND_ERR_NULL\0"),
    (XTIOND_ERR_UTF8, "XTIOND_ERR_UTF8\0"),
    (XTIOND_ERR_ARGUMENT, "XTIOND_ERR_ARGUMENT\0"),
    (XTIOND_ERR_BUFFER_TOO_SMALL, "XTIOND_ERR_BUFFER_TOO_SMALL\0"),
    (XTIOND_ERR_NOT_RUNNING, "XTIOND_ERR_NOT_RUNNING\0"),
    (XTIOND_ERR_PERMISSION, "XTIOND_ERR_PERMISSION\0"),
    (XTIOND_ERR_TIMEOUT, "XTIOND_ERR_TIMEOUT\0"),
    (XTIOND_ERR_REFUSED, "XTIOND_ERR_REFUSED\0"),
    (XTIOND_ERR_CONFIG, "XTIOND_ERR_CONFIG\0"),
    (XTIOND_ERR_IPC, "XTIOND_ERR_IPC\0"),
    (XTIOND_ERR_WRONG_THREAD, "XTIOND_ERR_WRONG_THREAD\0"),
    (XTIOND_ERR_PANIC, "XTIOND_ERR_PANIC\0"),
    (XTIOND_ERR_HANDLE, "XTIOND_ERR_HANDLE\0"),
];

/// A failed call: its code and what to tell the caller.
#[derive(Debug)]
pub struct Failure {
    pub code: c_int,
    pub message: String,
}

impl Failure {
    pub fn new(code: c_int, message: impl Into<String>) -> Self {
        Failure {
            code,
            message: message.into(),
        }
    }
}

impl From<IpcError> for Failure {
    fn from(e: IpcError) -> Self {
        let code = match &e {
            IpcError::NotRunning { .. } => XTIOND_ERR_NOT_RUNNING,
            IpcError::Permission { .. } => XTIOND_ERR_PERMISSION,
            IpcError::Timeout(_) => XTIOND_ERR_TIMEOUT,
            _ => XTIOND_ERR_IPC,
        };
        Failure::new(code, e.to_string())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
    /// What a call that succeeded still has to say (a reply cut to fit), for its last error.
    static NOTE: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Have the current call, if it succeeds, leave `message` as the thread's last error (an
/// outcome with a caveat: `xtiond_set` applied, its reply cut to fit the buffer).
pub fn note(message: String) {
    let _ = NOTE.try_with(|n| *n.borrow_mut() = Some(message));
}

fn take_note() -> Option<String> {
    NOTE.try_with(|n| n.borrow_mut().take()).ok().flatten()
}

fn set_last_error(message: &str) {
    let c = CString::new(message.replace('\0', " ")).unwrap_or_default();
    // `try_with`: during thread teardown the slot may be gone; then there is nothing to keep.
    let _ = LAST_ERROR.try_with(|e| *e.borrow_mut() = c);
}

/// The calling thread's last error message ("" after a call that succeeded).
pub fn last_error() -> *const c_char {
    LAST_ERROR
        .try_with(|e| e.borrow().as_ptr())
        .unwrap_or(c"".as_ptr())
}

/// Run an exported function's body: its result becomes the code returned to C and the
/// thread's last error; a panic becomes `XTIOND_ERR_PANIC`.
pub fn guard(body: impl FnOnce() -> Result<c_int, Failure>) -> c_int {
    let _ = take_note();
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(code)) => {
            set_last_error(&take_note().unwrap_or_default());
            code
        }
        Ok(Err(f)) => {
            set_last_error(&f.message);
            f.code
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            set_last_error(&format!(
                "internal error in libxtiond_client (a bug, please report it): {what}"
            ));
            XTIOND_ERR_PANIC
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last() -> String {
        // SAFETY: last_error returns a valid NUL-terminated string of this thread.
        unsafe { CStr::from_ptr(last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn a_panic_becomes_a_code_and_a_message() {
        let code = guard(|| panic!("index out of range in the test"));
        assert_eq!(code, XTIOND_ERR_PANIC);
        assert!(
            last().contains("index out of range in the test"),
            "{}",
            last()
        );
        let code = guard(|| std::panic::panic_any(format!("owned {}", 42)));
        assert_eq!(code, XTIOND_ERR_PANIC);
        assert!(last().contains("owned 42"), "{}", last());
    }

    #[test]
    fn failures_set_the_message_and_success_clears_it() {
        let code = guard(|| Err(Failure::new(XTIOND_ERR_ARGUMENT, "bad key\0with a NUL")));
        assert_eq!(code, XTIOND_ERR_ARGUMENT);
        assert_eq!(last(), "bad key with a NUL");
        assert_eq!(guard(|| Ok(XTIOND_TIMEOUT)), XTIOND_TIMEOUT);
        assert_eq!(last(), "");
        // A success with a caveat leaves it; the next call does not inherit it.
        let code = guard(|| {
            note("reply cut".into());
            Ok(XTIOND_OK)
        });
        assert_eq!((code, last().as_str()), (XTIOND_OK, "reply cut"));
        let code = guard(|| {
            note("lost".into());
            Err(Failure::new(XTIOND_ERR_ARGUMENT, "the error"))
        });
        assert_eq!((code, last().as_str()), (XTIOND_ERR_ARGUMENT, "the error"));
        assert_eq!(guard(|| Ok(XTIOND_OK)), XTIOND_OK);
        assert_eq!(last(), "");
    }

    #[test]
    fn ipc_errors_map_to_their_codes() {
        let f: Failure = IpcError::NotRunning {
            service: "x/detections".into(),
        }
        .into();
        assert_eq!(f.code, XTIOND_ERR_NOT_RUNNING);
        assert!(f.message.contains("x/detections"));
        let f: Failure = IpcError::Timeout(std::time::Duration::from_millis(5)).into();
        assert_eq!(f.code, XTIOND_ERR_TIMEOUT);
    }

    #[test]
    fn every_name_is_nul_terminated_and_unique() {
        let mut codes: Vec<c_int> = NAMES.iter().map(|(c, _)| *c).collect();
        codes.sort();
        codes.dedup();
        assert_eq!(codes.len(), NAMES.len());
        for (_, n) in NAMES {
            assert!(n.ends_with('\0') && n.starts_with("XTIOND_"));
            assert_eq!(n.matches('\0').count(), 1);
        }
    }
}
