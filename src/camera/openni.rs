//! Safe layer over `openni2-sys`.

#[derive(Debug, thiserror::Error)]
#[error("{call} failed: status {status}: {message}")]
pub struct OniError {
    pub call: &'static str,
    pub status: i32,
    pub message: String,
}
