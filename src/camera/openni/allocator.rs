//! Frame buffers from the caller: [`FrameAllocator`] and the cookies OpenNI2 calls it through.

use std::ffi::{c_int, c_void};
use std::sync::{Arc, Mutex};

/// A frame-buffer allocator for [`Stream::set_frame_buffers_allocator`](super::stream::Stream::set_frame_buffers_allocator): OpenNI2 asks it for
/// the buffer of each new frame and gives the buffer back when the frame is released.
///
/// Both methods run on OpenNI2/driver threads.
pub trait FrameAllocator: Send + Sync + 'static {
    /// A buffer of at least `size` bytes, 16-byte aligned, or null if none is available (the
    /// driver then drops that frame).
    fn allocate(&self, size: usize) -> *mut u8;
    /// OpenNI2 no longer uses `ptr`, a pointer this allocator returned.
    fn free(&self, ptr: *mut u8);
}

pub(super) type AllocCookie = Arc<dyn FrameAllocator>;

pub(super) unsafe extern "C" fn alloc_trampoline(size: c_int, cookie: *mut c_void) -> *mut c_void {
    if cookie.is_null() || size < 0 {
        return std::ptr::null_mut();
    }
    // SAFETY: `cookie` is a Box<AllocCookie> kept alive (ALLOC_COOKIES) for the process's lifetime.
    let a = unsafe { &*(cookie as *const AllocCookie) };
    // A panic must not unwind into C.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| a.allocate(size as usize)))
        .unwrap_or(std::ptr::null_mut())
        .cast()
}

pub(super) unsafe extern "C" fn free_trampoline(data: *mut c_void, cookie: *mut c_void) {
    if cookie.is_null() || data.is_null() {
        return;
    }
    // SAFETY: as in alloc_trampoline.
    let a = unsafe { &*(cookie as *const AllocCookie) };
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| a.free(data.cast())));
}

/// Allocator cookies handed to OpenNI2. OpenNI2 may free frame buffers after the stream is
/// destroyed (frames still referenced, frame pools), and it is never shut down (see
/// [`super::Context`]), so cookies live as long as the process: one small box per allocator
/// installed (per stream opened with custom buffers).
pub(super) static ALLOC_COOKIES: Mutex<Vec<usize>> = Mutex::new(Vec::new());
