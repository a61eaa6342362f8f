//! `[output]`: the frame detections are published in, and the robot's base pose.

use super::{ConfigError, Keys, Section};
use crate::geometry::pose::{normalize_quaternion, Pose, QuaternionError};
use serde::{Deserialize, Serialize};

/// The frame of the published positions, boxes and yaws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OutputFrame {
    /// The camera's optical frame: x right, y down, z forward.
    #[default]
    Camera,
    /// The support plane's frame: z up from the table, origin below the camera, x along the
    /// camera's x (see `geometry::pose::table_from_camera`). Needs a plane in each frame.
    Table,
    /// The robot's base frame: `p_base = R·p_camera + t` from `base_from_camera`.
    Base,
}

impl OutputFrame {
    /// The frame id carried in the detections message (`FRAME_CAMERA`, ...).
    pub fn id(self) -> u32 {
        use xtiond_client::transport::detections as d;
        match self {
            OutputFrame::Camera => d::FRAME_CAMERA,
            OutputFrame::Table => d::FRAME_TABLE,
            OutputFrame::Base => d::FRAME_BASE,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// `camera`, `table` or `base`. Changeable at run time: tracks carry on.
    pub frame: OutputFrame,
    /// The camera's pose in the robot's base frame, `[tx, ty, tz, qx, qy, qz, qw]` (metres, a
    /// quaternion; normalised when loaded or set), so that `p_base = R·p_camera + t`. A
    /// hand-eye calibration gives it (see README).
    pub base_from_camera: [f64; 7],
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            frame: OutputFrame::Camera,
            base_from_camera: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl OutputConfig {
    /// base←camera as a pose (the quaternion normalised).
    pub fn base_pose(&self) -> Result<Pose, ConfigError> {
        let b = &self.base_from_camera;
        Pose::from_quaternion([b[0], b[1], b[2]], [b[3], b[4], b[5], b[6]])
            .map_err(|e| Keys::of(self).invalid("base_from_camera", why(e)))
    }

    /// The same configuration with the quaternion scaled to unit length (unchanged when it
    /// cannot be: [`Section::validate`] refuses it).
    pub fn normalized(mut self) -> OutputConfig {
        let b = &mut self.base_from_camera;
        if let Ok(q) = normalize_quaternion([b[3], b[4], b[5], b[6]]) {
            b[3..].copy_from_slice(&q);
        }
        self
    }
}

fn why(e: QuaternionError) -> String {
    match e {
        QuaternionError::NotFinite(q) => {
            format!("the quaternion [qx, qy, qz, qw] must be finite, got {q:?}")
        }
        QuaternionError::ZeroLength(q) => format!(
            "the quaternion [qx, qy, qz, qw] has zero length ({q:?}); the identity is [0, 0, 0, 1]"
        ),
    }
}

impl Section for OutputConfig {
    const NAME: &'static str = "output";

    /// A finite translation (within 100 m) and a quaternion that normalises.
    fn validate(&self) -> Result<(), ConfigError> {
        let k = Keys::of(self);
        let t = &self.base_from_camera[..3];
        k.ensure(
            t.iter().all(|v| v.is_finite() && v.abs() <= 100.0),
            "base_from_camera",
            || format!("the translation [tx, ty, tz] must be finite metres within ±100, got {t:?}"),
        )?;
        self.base_pose().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Config, OutputFrame};

    #[test]
    fn the_frame_and_the_base_pose_are_set_at_run_time_normalised_or_refused_by_name() {
        let c = Config::default();
        assert_eq!(c.output.frame, OutputFrame::Camera);
        let t = c.with_set("output.frame", "table").unwrap();
        assert_eq!(t.output.frame, OutputFrame::Table);
        let e = c.with_set("output.frame", "tabel").unwrap_err().to_string();
        assert!(e.contains("output.frame") && e.contains("tabel"), "{e}");
        // A quaternion of length 2 is scaled to unit length; `get` shows the unit one.
        let b = c
            .with_set("output.base_from_camera", "[0.5, 0, 1, 0, 0, 2, 0]")
            .unwrap();
        assert_eq!(
            b.output.base_from_camera,
            [0.5, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]
        );
        assert_eq!(
            b.get(Some("output.base_from_camera")).unwrap(),
            "[0.5, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]"
        );
        for bad in [
            "[0, 0, 0, 0, 0, 0, 0]",
            "[0, 0, 0, nan, 0, 0, 1]",
            "[0, 0, 0, 0, inf, 0, 1]",
            "[nan, 0, 0, 0, 0, 0, 1]",
            "[0, 0, 0, 0, 0, 1]",
        ] {
            let e = c
                .with_set("output.base_from_camera", bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("output.base_from_camera"), "{bad}: {e}");
        }
        // The file says the same.
        let e = Config::from_toml_str("[output]\nframe = \"robot\"\n").unwrap_err();
        assert!(e.to_string().contains("robot"), "{e}");
        let f =
            Config::from_toml_str("[output]\nbase_from_camera = [0, 0, 0, 0, 0, 0, 3]\n").unwrap();
        assert_eq!(f.output.base_from_camera[6], 1.0);
    }
}
