//! OpenNI2 in this process: its Dummy device through our bindings, the zero-copy allocator, the recorder, and the daemon on Dummy. One test binary of their own: OpenNI2 is one session per process (initialised once, never shut down), shared by these tests under `common::openni_lock()`.

#[path = "../common/mod.rs"]
mod common;

mod daemon_dummy;
mod daemon_zero_copy;
mod openni_dummy;
mod openni_record;
mod openni_zero_copy;
