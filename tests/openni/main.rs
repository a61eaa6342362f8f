//! OpenNI2 in this process: its Dummy device through our bindings, the zero-copy allocator, the recorder, and the daemon on Dummy. One test binary of their own: OpenNI2 is one session per process, and its re-initialisation after a shutdown touches threads of the previous session, which other tests' thread churn can unmap.

#[path = "../common/mod.rs"]
mod common;

mod daemon_dummy;
mod daemon_zero_copy;
mod openni_dummy;
mod openni_record;
mod openni_zero_copy;
