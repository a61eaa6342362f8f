//! The frames' transforms for tf2: `/tf_static` base → camera (`output.base_from_camera`),
//! and, for messages in the table frame, `/tf` camera → table (the frame's support plane,
//! which moves when the camera or the table does).

use crate::msgs::builtin_interfaces::Time;
use crate::msgs::geometry_msgs::{Quaternion, Transform, TransformStamped, Vector3};
use crate::msgs::std_msgs::Header;
use crate::msgs::tf2_msgs::TFMessage;
use xtiond::config::FrameIds;
use xtiond::geometry::pose::Pose;
use xtiond_client::transport::detections::{Detections, FRAME_TABLE};

/// `output.base_from_camera`, `[tx, ty, tz, qx, qy, qz, qw]`, as the tf2 transform that
/// places the camera (child) in the base frame (parent). None for the identity, the value
/// of a daemon whose camera pose was never set (unless the output is the base frame itself,
/// when the identity is what the user asked for).
pub fn base_camera(base_from_camera: &[f64; 7], output_is_base: bool) -> Option<Transform> {
    let b = base_from_camera;
    let identity = b[..3].iter().all(|v| *v == 0.0) && b[3..6].iter().all(|v| *v == 0.0);
    if identity && !output_is_base {
        return None;
    }
    Some(Transform {
        translation: Vector3 {
            x: b[0],
            y: b[1],
            z: b[2],
        },
        rotation: Quaternion::from_xyzw([b[3], b[4], b[5], b[6]]),
    })
}

/// `/tf_static`: the base → camera transform, stamped `stamp`.
pub fn tf_static(t: Transform, frames: &FrameIds, stamp: Time) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp,
                frame_id: frames.base.clone(),
            },
            child_frame_id: frames.camera.clone(),
            transform: t,
        }],
    }
}

/// `/tf` for a table-frame message: the table's pose in the camera frame (camera←table, the
/// inverse of the message's `output_from_camera`), stamped with the frame's capture time.
/// None for messages in another frame.
pub fn camera_table(d: &Detections, frames: &FrameIds) -> Option<TFMessage> {
    if d.frame != FRAME_TABLE {
        return None;
    }
    let camera_from_table = Pose::from_rows(&d.output_from_camera).inverse();
    let t = camera_from_table.t;
    Some(TFMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: Time::from_ns(d.grab_time_ns),
                frame_id: frames.camera.clone(),
            },
            child_frame_id: frames.table.clone(),
            transform: Transform {
                translation: Vector3 {
                    x: t[0] as f64,
                    y: t[1] as f64,
                    z: t[2] as f64,
                },
                rotation: Quaternion::from_xyzw(camera_from_table.quaternion()),
            },
        }],
    })
}

/// `output.base_from_camera` as the daemon reports it (`xtiond get output.base_from_camera`:
/// a TOML array of seven numbers).
pub fn parse_base_from_camera(text: &str) -> Option<[f64; 7]> {
    let v: toml::Table = toml::from_str(&format!("v = {}", text.trim())).ok()?;
    let a = v.get("v")?.as_array()?;
    let nums: Vec<f64> = a
        .iter()
        .map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
        .collect::<Option<_>>()?;
    nums.try_into().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use xtiond::geometry::pose::table_from_camera;

    #[test]
    fn the_identity_is_no_calibration_unless_the_output_is_the_base_frame() {
        let id = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert!(base_camera(&id, false).is_none());
        assert!(base_camera(&id, true).is_some());
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let b = [0.1, 0.2, 0.9, 0.0, 0.0, h, h];
        let t = base_camera(&b, false).unwrap();
        let m = tf_static(t, &FrameIds::default(), Time::from_ns(5));
        let ts = &m.transforms[0];
        assert_eq!(
            (ts.header.frame_id.as_str(), ts.child_frame_id.as_str()),
            ("base_link", "camera_depth_optical_frame")
        );
        assert_eq!(ts.transform.translation.z, 0.9);
        assert_eq!(ts.transform.rotation.w, h);
    }

    #[test]
    fn the_table_is_placed_in_the_camera_frame() {
        let plane = [0.0, -0.6, -0.8, 0.75];
        let table = table_from_camera(plane).unwrap();
        let d = Detections {
            frame: FRAME_TABLE,
            output_from_camera: table.to_rows(),
            ..Default::default()
        };
        let m = camera_table(&d, &FrameIds::default()).unwrap();
        let tr = &m.transforms[0].transform.translation;
        // The table frame's origin is the camera centre projected onto the plane: 0.75 m
        // along the plane's normal away from the camera.
        let o = [tr.x, tr.y, tr.z];
        let want = [0.0, 0.6 * 0.75, 0.8 * 0.75];
        assert!((0..3).all(|k| (o[k] - want[k]).abs() < 1e-5), "{o:?}");
        assert!(camera_table(&Detections::default(), &FrameIds::default()).is_none());
    }

    #[test]
    fn the_daemons_answer_parses() {
        assert_eq!(
            parse_base_from_camera("[0.5, 0, -1.25, 0.0, 0.0, 0.0, 1.0]\n"),
            Some([0.5, 0.0, -1.25, 0.0, 0.0, 0.0, 1.0])
        );
        assert_eq!(parse_base_from_camera("[1, 2]"), None);
        assert_eq!(parse_base_from_camera("nonsense"), None);
    }
}
