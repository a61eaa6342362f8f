//! The output stage: which frame one message's numbers are in (`[output]`), and moving the
//! tracker's camera-frame results into it.
//!
//! The tracker always runs in the camera frame (its Kalman state, its association gate), so
//! changing `output.frame` at run time keeps every track; each message's positions, boxes and
//! yaws are the tracks' camera-frame state moved through that frame's camera→output pose, and
//! the message carries the pose (a client can always go back to camera coordinates).
//! With `frame = "table"` and no support plane in a frame, the message says so (`no_plane`)
//! and its numbers are in the camera frame: never an older frame's table.

use crate::config::{Config, ConfigError, OutputFrame};
use crate::geometry::pose::{table_from_camera, Pose};
use crate::geometry::vec3::V3;
use xtiond_client::transport::detections::{FRAME_CAMERA, FRAME_TABLE};

/// `[output]` as the pipeline thread applies it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputTransform {
    pub frame: OutputFrame,
    /// base←camera (`output.base_from_camera`, normalised).
    pub base: Pose,
    /// `segment.plane_distance`: the segmentation removed every point this close to the
    /// plane as the table's.
    pub plane_band: f32,
}

/// A table-frame box whose bottom is within this many `plane_band`s of the plane belongs to
/// an object resting on the table (its lowest points went with the table's inliers).
const RESTING: f32 = 1.5;

/// One frame's camera→output transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePose {
    /// The message's `frame` id.
    pub frame: u32,
    pub pose: Pose,
    /// The table frame was asked for, and this frame has no plane.
    pub no_plane: bool,
    /// The support plane's normal (camera frame, towards the camera), if any.
    pub up: Option<V3>,
    /// Table frame: box bottoms up to this height are put on the plane (z = 0).
    pub resting: Option<f32>,
}

impl OutputTransform {
    pub fn new(cfg: &Config) -> Result<OutputTransform, ConfigError> {
        Ok(OutputTransform {
            frame: cfg.output.frame,
            base: cfg.output.base_pose()?,
            plane_band: cfg.segment.plane_distance,
        })
    }

    /// The transform for a frame whose support plane is `plane`.
    pub fn resolve(&self, plane: Option<[f32; 4]>) -> FramePose {
        let up = plane.and_then(|p| crate::geometry::vec3::normalize([p[0], p[1], p[2]]));
        let camera = FramePose {
            frame: FRAME_CAMERA,
            pose: Pose::IDENTITY,
            no_plane: false,
            up,
            resting: None,
        };
        match self.frame {
            OutputFrame::Camera => camera,
            OutputFrame::Base => FramePose {
                frame: self.frame.id(),
                pose: self.base,
                ..camera
            },
            OutputFrame::Table => match plane.and_then(table_from_camera) {
                Some(pose) => FramePose {
                    frame: self.frame.id(),
                    pose,
                    resting: Some(RESTING * self.plane_band),
                    ..camera
                },
                None => FramePose {
                    no_plane: true,
                    ..camera
                },
            },
        }
    }
}

impl FramePose {
    /// A camera-frame position in the output frame.
    pub fn position(&self, p: V3) -> V3 {
        self.pose.apply(p)
    }

    /// A cluster's axis-aligned box in the output frame, from its camera-frame points (the
    /// camera-frame box itself when the output is the camera frame). In the table frame, an
    /// object resting on the table (its lowest point within the plane's inlier band, which
    /// the segmentation took as table) has its box bottom on the plane, z = 0.
    pub fn bounds(&self, points: &[V3], camera_box: (V3, V3)) -> (V3, V3) {
        let (mut lo, hi) = self.pose.cluster_bounds(points, camera_box);
        if let Some(r) = self.resting {
            if lo[2] <= r {
                lo[2] = lo[2].min(0.0);
            }
        }
        (lo, hi)
    }

    /// A yaw measured about the plane normal `up` (camera frame; without a plane, the
    /// cluster's fallback vertical `cluster_up`) about the output frame's z axis. The table
    /// frame's x and y are the yaw's own basis: unchanged there and in the camera frame.
    pub fn yaw(&self, yaw: f32, cluster_up: impl FnOnce() -> V3) -> f32 {
        if self.pose.is_identity() || self.frame == FRAME_TABLE {
            return yaw;
        }
        self.pose.yaw(yaw, self.up.unwrap_or_else(cluster_up))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_plane_in_the_table_frame_falls_back_to_the_camera_frame_and_says_so() {
        let mut cfg = Config::default();
        cfg.output.frame = OutputFrame::Table;
        let out = OutputTransform::new(&cfg).unwrap();
        let none = out.resolve(None);
        assert!(none.no_plane);
        assert_eq!(none.frame, FRAME_CAMERA);
        assert!(none.pose.is_identity());
        let some = out.resolve(Some([0.0, -1.0, 0.0, 0.5]));
        assert!(!some.no_plane);
        assert_eq!(some.frame, OutputFrame::Table.id());
        // A point on the plane (y = 0.5, below the camera in its y-down frame) is at z = 0.
        assert!(some.position([0.2, 0.5, 1.0])[2].abs() < 1e-6);
        // A box starting within the plane band (segment.plane_distance, 1 cm) rests on the
        // table: its bottom goes to z = 0. One starting higher keeps its bottom.
        let resting = [[0.0, 0.5 - 0.011, 1.0], [0.0, 0.5 - 0.05, 1.0]];
        let (lo, hi) = some.bounds(&resting, (resting[1], resting[0]));
        assert_eq!(lo[2], 0.0);
        assert!((hi[2] - 0.05).abs() < 1e-6);
        let lifted = [[0.0, 0.5 - 0.03, 1.0], [0.0, 0.5 - 0.05, 1.0]];
        let (lo, _) = some.bounds(&lifted, (lifted[1], lifted[0]));
        assert!((lo[2] - 0.03).abs() < 1e-6);
    }
}
