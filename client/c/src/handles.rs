//! What an `xtiond_client_t *` is: a token the library hands out, not an address. A table
//! maps each live token to its client; every call looks the token up first, so a handle
//! closed already (closed twice, used after close), one never handed out (made up, another
//! library's, stack garbage) or one of another thread is an error with a message, never a
//! read of freed or foreign memory. Tokens are never reused within a process, and on 64-bit
//! systems they are non-canonical addresses (bits 48-63 not a sign extension), which no real
//! pointer can equal.

use crate::error::{Failure, XTIOND_ERR_HANDLE, XTIOND_ERR_NULL, XTIOND_ERR_WRONG_THREAD};
use client::client::Client;
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::thread::ThreadId;

/// `xtiond_client_t` in C: opaque, never dereferenced (see the module).
pub struct Handle {
    _opaque: [u8; 0],
}

/// An open client and the thread it belongs to (iceoryx2's ports are per thread).
pub struct Open {
    pub client: Client,
    pub thread: ThreadId,
}

#[cfg(target_pointer_width = "64")]
const BASE: usize = 0x7874_6e64_0000_0000; // "xtnd": non-canonical on x86-64 and AArch64
#[cfg(not(target_pointer_width = "64"))]
const BASE: usize = 0x7874_0000;
/// Tokens step by this (never odd, never within a page of each other).
const STEP: usize = 0x1000;

/// Live tokens → (their `Box<Open>` as an address, its thread).
struct Table {
    issued: usize,
    live: BTreeMap<usize, (usize, ThreadId)>,
}

static TABLE: Mutex<Table> = Mutex::new(Table {
    issued: 0,
    live: BTreeMap::new(),
});

fn table() -> std::sync::MutexGuard<'static, Table> {
    TABLE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Keep `open` and hand out its token.
pub fn insert(open: Open) -> *mut Handle {
    let thread = open.thread;
    let at = Box::into_raw(Box::new(open)) as usize;
    let mut t = table();
    t.issued += 1;
    let token = BASE.wrapping_add(t.issued.wrapping_mul(STEP));
    t.live.insert(token, (at, thread));
    token as *mut Handle
}

/// The entry of `h`, checked: not NULL, live, of the calling thread.
fn entry(t: &Table, h: *mut Handle, what: &str) -> Result<usize, Failure> {
    if h.is_null() {
        return Err(Failure::new(XTIOND_ERR_NULL, "client is NULL"));
    }
    let Some(&(at, thread)) = t.live.get(&(h as usize)) else {
        return Err(Failure::new(
            XTIOND_ERR_HANDLE,
            format!(
                "{what}: {h:p} is not a client of this library (never opened by xtiond_open, \
                 or closed already)"
            ),
        ));
    };
    if std::thread::current().id() != thread {
        return Err(Failure::new(
            XTIOND_ERR_WRONG_THREAD,
            "this client belongs to the thread that opened it (iceoryx2's ports are per \
             thread): open one client per thread",
        ));
    }
    Ok(at)
}

/// The client behind `h`. The reference is good until `h` is closed, which only its own
/// thread can do ([`remove`]), and that thread is in this call now.
pub fn get<'a>(h: *mut Handle, what: &str) -> Result<&'a Open, Failure> {
    let at = entry(&table(), h, what)?;
    // SAFETY: `at` is a live `Box<Open>` (in the table until `remove`, which runs on the
    // client's own thread only, and this is that thread, inside a call).
    Ok(unsafe { &*(at as *const Open) })
}

/// Take `h` out of the table: the client, to be dropped (on its own thread).
pub fn remove(h: *mut Handle) -> Result<Box<Open>, Failure> {
    let mut t = table();
    let at = entry(&t, h, "xtiond_close")?;
    t.live.remove(&(h as usize));
    // SAFETY: made by Box::into_raw in `insert`, and out of the table now: taken once.
    Ok(unsafe { Box::from_raw(at as *mut Open) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_not_addresses_and_unknown_ones_are_refused() {
        let mut t = Table {
            issued: 0,
            live: BTreeMap::new(),
        };
        for h in [0x10usize, BASE, BASE + 1, &t as *const Table as usize] {
            let e = entry(&t, h as *mut Handle, "xtiond_wait").unwrap_err();
            assert_eq!(e.code, XTIOND_ERR_HANDLE, "{}", e.message);
            assert!(e.message.contains("not a client of this library"));
        }
        let e = entry(&t, std::ptr::null_mut(), "x").unwrap_err();
        assert_eq!(e.code, XTIOND_ERR_NULL);
        // Another thread's entry.
        let other = std::thread::spawn(|| std::thread::current().id())
            .join()
            .unwrap();
        t.live.insert(BASE + STEP, (1, other));
        let e = entry(&t, (BASE + STEP) as *mut Handle, "x").unwrap_err();
        assert_eq!(e.code, XTIOND_ERR_WRONG_THREAD);
        // Non-canonical: bits 47-63 neither all 0 nor all 1.
        #[cfg(target_pointer_width = "64")]
        const _: () = assert!((BASE >> 47) != 0 && (BASE >> 47) != (1 << 17) - 1);
    }
}
