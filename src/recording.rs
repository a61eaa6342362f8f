//! This project's recording format (see docs/recording-format.md).

#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
}
