//! Warming the pipeline up before the camera's first frame counts.
//!
//! The first frame a fresh pipeline processes costs about half as much again as the next
//! ones (measured 27 ms of CPU against 18–19 ms on a 20-object mOSD frame, 2026-12-21): its
//! thread's allocator has to get its memory from the system, the model's and the stages' code
//! and data are first touched. A busy first frame then makes the next ones queue, and a
//! camera does not wait. So before the grab thread opens the camera, the pipeline thread runs
//! a synthetic cluttered tabletop (eighteen boxes, made once per process) through stages
//! built like its own, and drops them: their memory stays with the thread, and the camera's
//! first frame is processed as fast as the hundredth.

use super::models::Models;
use super::worker::Stages;
use crate::config::Config;
use std::sync::OnceLock;
use std::time::Instant;
use xtiond_client::frame::{flags, Intrinsics, RawFrame};

/// Objects on the synthetic table: as many as a cluttered work surface shows.
const OBJECTS: u32 = 18;

/// The synthetic frame: a table 0.8 m below the camera, seen straight down, with
/// [`OBJECTS`] boxes of several heights on it in a grid (filled in, not rendered: it costs
/// nothing at start).
fn frame() -> &'static RawFrame {
    static FRAME: OnceLock<Box<RawFrame>> = OnceLock::new();
    FRAME.get_or_init(|| {
        let (w, h) = (640u32, 480u32);
        let mut f = RawFrame::boxed_zeroed();
        f.header.depth_width = w;
        f.header.depth_height = h;
        f.header.color_width = w;
        f.header.color_height = h;
        f.header.intrinsics = Intrinsics::nominal(w, h);
        f.header.flags = flags::REGISTERED | flags::HAS_COLOR;
        let (cols, rows) = (6u32, OBJECTS.div_ceil(6));
        for v in 0..h {
            for u in 0..w {
                let i = (v * w + u) as usize;
                let (cu, cv) = (u * cols / w, v * rows / h);
                // Each cell's middle 40 % holds a box 20-70 mm tall.
                let (fu, fv) = ((u * cols) % w, (v * rows) % h);
                let inside =
                    fu > w * 3 / 10 && fu < w * 7 / 10 && fv > h * 3 / 10 && fv < h * 7 / 10;
                let k = cv * cols + cu;
                let z = if inside && k < OBJECTS {
                    800 - 20 - (k % 6) as u16 * 10
                } else {
                    800
                };
                f.depth[i] = z;
                let c = if inside {
                    60 + (k * 37 % 180) as u8
                } else {
                    150
                };
                f.color[i * 3..i * 3 + 3].copy_from_slice(&[c, 255 - c, 120]);
            }
        }
        f
    })
}

/// Run the synthetic frame through stages built from `cfg` and `models`, then drop them.
/// Returns how long it took and how many objects it found (None: the stages failed on it,
/// which the daemon's own stages would report on real frames).
pub fn warm_up(cfg: &Config, models: &Models) -> Option<(std::time::Duration, usize)> {
    let t0 = Instant::now();
    let frame = frame();
    let mut stages = Stages::with_models(cfg, models).ok()?;
    let (seg, _) = stages.process(frame).ok()?;
    Some((t0.elapsed(), seg.clusters.len()))
}
