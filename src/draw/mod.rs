//! Annotated images: a frame's colour image with each detected object's pixels tinted, its
//! box, and a label (class, probability, position, yaw). One drawing for everything that shows
//! a person what the daemon sees: `xtiond snapshot`, the operator page (`ui`), and the
//! cluster view of `xtiond segment --render`.
//!
//! Classified objects: their class's colour, a solid box, a filled label. Unclassified (below
//! `classify.threshold`) objects: a hatched grey tint, a dashed box and an outlined label;
//! unknown objects (none of the known classes, or no model): a dotted cyan tint, a dotted box
//! and an outlined "?" label; so neither is mistaken for a decision, nor for each other.
//! Labels are placed so that none covers another ([`labels`]).
//!
//! A [`Scene`] is what is needed to draw one frame (the colour image, the clusters' pixels and
//! boxes, the detections and label names); it is cheap to build from the pipeline's output
//! and is drawn with [`Scene::render`].

mod image;
pub mod labels;
mod scene;
mod text;

pub use image::{palette, side_by_side, Image, Rect, Rgb};
pub use scene::{ClusterMask, Drawn, Scene};
pub use text::GLYPH_ADVANCE;

/// Drawing errors.
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    #[error("writing PNG {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("encoding PNG: {0}")]
    Png(#[from] png::EncodingError),
}
