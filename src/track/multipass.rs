//! TODO(track): multi-pass evaluation (next commit).
