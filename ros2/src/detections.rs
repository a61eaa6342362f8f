//! One detections message of the daemon as `vision_msgs/msg/Detection3DArray` (the mapping,
//! field by field, is in `docs/ipc.md`, "ROS 2").

use crate::msgs::builtin_interfaces::Time;
use crate::msgs::geometry_msgs::{Point, Pose, PoseWithCovariance, Quaternion, Vector3};
use crate::msgs::std_msgs::Header;
use crate::msgs::vision_msgs::{
    BoundingBox3D, Detection3D, Detection3DArray, ObjectHypothesis, ObjectHypothesisWithPose,
};
use xtiond::config::FrameIds;
use xtiond::features::cph::fallback_up;
use xtiond::geometry::pose::{horizontal_basis, table_from_camera, Pose as Rigid};
use xtiond_client::transport::detections::{
    Detections, Object, FRAME_BASE, FRAME_CAMERA, FRAME_TABLE, LABEL_UNKNOWN,
};

/// `class_id` of the second hypothesis a named object carries: the fused probability that it
/// is none of the objects the model knows (`p_unknown`).
pub const UNKNOWN_CLASS: &str = "unknown";

/// The header of a message about this frame: its capture time (the grab's wall clock) and
/// the configured name of its output frame.
pub fn header(d: &Detections, frames: &FrameIds) -> Header {
    Header {
        stamp: Time::from_ns(d.grab_time_ns),
        frame_id: frame_id(d.frame, frames),
    }
}

/// The ROS 2 name of an output frame (`ros2.frame_id.*`); a frame this bridge does not know
/// (from a newer daemon) gets `xtiond_frame_N`.
pub fn frame_id(frame: u32, frames: &FrameIds) -> String {
    match frame {
        FRAME_CAMERA => frames.camera.clone(),
        FRAME_TABLE => frames.table.clone(),
        FRAME_BASE => frames.base.clone(),
        n => format!("xtiond_frame_{n}"),
    }
}

/// The direction away from the table in the message's frame: z in the table and base
/// frames; in the camera frame the support plane's normal on the camera's side, or without a
/// plane the daemon's own fallback for the object (towards the camera when it is more than
/// 0.4 m away, else +z).
pub fn up(d: &Detections, o: &Object) -> [f32; 3] {
    match d.frame {
        FRAME_CAMERA => table_from_camera(d.plane)
            .map(|t| t.r[2])
            .unwrap_or_else(|| fallback_up(&[o.position])),
        _ => [0.0, 0.0, 1.0],
    }
}

/// The object's orientation: its z axis away from the table, its x axis at `yaw` about it
/// (from the frame's x axis, as the daemon measures yaw; `up`). In the table and base frames that
/// is the rotation by `yaw` about z; in the camera frame the table frame's axes
/// ([`horizontal_basis`] of the plane's normal) turned by `yaw`.
pub fn orientation(d: &Detections, o: &Object) -> Quaternion {
    let (s, c) = o.yaw.sin_cos();
    let turn = Rigid {
        r: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };
    let q = match d.frame {
        FRAME_CAMERA => {
            let n = up(d, o);
            let (e1, e2) = horizontal_basis(n);
            // camera←level: its columns are e1, e2, n.
            let level = Rigid {
                r: [
                    [e1[0], e2[0], n[0]],
                    [e1[1], e2[1], n[1]],
                    [e1[2], e2[2], n[2]],
                ],
                t: [0.0; 3],
            };
            level.then_from(&turn).quaternion()
        }
        _ => turn.quaternion(),
    };
    Quaternion::from_xyzw(q)
}

fn point(p: [f32; 3]) -> Point {
    Point {
        x: p[0] as f64,
        y: p[1] as f64,
        z: p[2] as f64,
    }
}

/// The axis-aligned box of the message's frame (`box_min`, `box_max`): centre and size.
pub fn bbox(o: &Object) -> BoundingBox3D {
    let mid = |k: usize| (o.box_min[k] as f64 + o.box_max[k] as f64) / 2.0;
    let len = |k: usize| o.box_max[k] as f64 - o.box_min[k] as f64;
    BoundingBox3D {
        center: Pose {
            position: Point {
                x: mid(0),
                y: mid(1),
                z: mid(2),
            },
            orientation: Quaternion::IDENTITY,
        },
        size: Vector3 {
            x: len(0),
            y: len(1),
            z: len(2),
        },
    }
}

/// One object: `id` its track id; its label and fused probability as the first hypothesis
/// (also for `unknown` and `unclassified`); a named object whose model estimates
/// `p_unknown` also carries the hypothesis `unknown` with it. Both with the object's pose.
pub fn detection(
    d: &Detections,
    o: &Object,
    header: &Header,
    label_name: &dyn Fn(i32) -> String,
) -> Detection3D {
    let pose = PoseWithCovariance {
        pose: Pose {
            position: point(o.position),
            orientation: orientation(d, o),
        },
        covariance: [0.0; 36],
    };
    let mut results = vec![ObjectHypothesisWithPose {
        hypothesis: ObjectHypothesis {
            class_id: label_name(o.label_id),
            score: o.probability as f64,
        },
        pose,
    }];
    if o.label_id >= 0 && o.p_unknown > 0.0 {
        results.push(ObjectHypothesisWithPose {
            hypothesis: ObjectHypothesis {
                class_id: UNKNOWN_CLASS.into(),
                score: o.p_unknown as f64,
            },
            pose,
        });
    }
    debug_assert!(o.label_id != LABEL_UNKNOWN || results.len() == 1);
    Detection3D {
        header: header.clone(),
        results,
        bbox: bbox(o),
        id: o.track_id.to_string(),
    }
}

/// The whole message.
pub fn detection_array(
    d: &Detections,
    frames: &FrameIds,
    label_name: &dyn Fn(i32) -> String,
) -> Detection3DArray {
    let header = header(d, frames);
    Detection3DArray {
        detections: d
            .objects()
            .iter()
            .map(|o| detection(d, o, &header, label_name))
            .collect(),
        header,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotate(q: &Quaternion, v: [f64; 3]) -> [f64; 3] {
        let r = Rigid::from_quaternion([0.0; 3], [q.x, q.y, q.z, q.w]).unwrap();
        r.rotate(v.map(|x| x as f32)).map(|x| x as f64)
    }

    fn close(a: [f64; 3], b: [f32; 3]) -> bool {
        (0..3).all(|k| (a[k] - b[k] as f64).abs() < 1e-5)
    }

    #[test]
    fn the_object_z_axis_is_the_table_normal_and_its_x_axis_turns_with_yaw() {
        // A camera looking down at a table tilted towards it, 0.8 m away.
        let n = xtiond::geometry::vec3::normalize([0.0, -0.6, -0.8]).unwrap();
        let mut d = Detections {
            plane: [n[0], n[1], n[2], 0.8],
            ..Default::default()
        };
        let (e1, e2) = horizontal_basis(n);
        for yaw in [0.0f32, 0.5, -2.0, 3.0] {
            let o = Object {
                yaw,
                ..Default::default()
            };
            let q = orientation(&d, &o);
            assert!(close(rotate(&q, [0.0, 0.0, 1.0]), n), "{yaw}: z");
            let x: [f32; 3] = std::array::from_fn(|k| yaw.cos() * e1[k] + yaw.sin() * e2[k]);
            assert!(close(rotate(&q, [1.0, 0.0, 0.0]), x), "{yaw}: x");
        }
        // Table and base frames: about z.
        d.frame = FRAME_TABLE;
        let o = Object {
            yaw: std::f32::consts::FRAC_PI_2,
            ..Default::default()
        };
        let q = orientation(&d, &o);
        assert!(close(rotate(&q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]));
        assert!(
            (q.w - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-6,
            "{q:?}"
        );
    }

    #[test]
    fn objects_map_field_by_field() {
        let mut d = Detections {
            grab_time_ns: 1_766_300_000_123_456_789,
            frame: FRAME_BASE,
            num_objects: 2,
            ..Default::default()
        };
        d.objects[0] = Object {
            track_id: 41,
            label_id: 1,
            probability: 0.75,
            p_unknown: 0.125,
            position: [0.5, -0.25, 0.125],
            box_min: [0.4, -0.3, 0.0],
            box_max: [0.6, -0.2, 0.25],
            ..Default::default()
        };
        d.objects[1] = Object {
            track_id: 42,
            label_id: -2,
            probability: 0.9,
            p_unknown: 0.9,
            ..Default::default()
        };
        let names = |id: i32| match id {
            1 => "M20".to_string(),
            -2 => "unknown".into(),
            _ => "?".into(),
        };
        let a = detection_array(&d, &FrameIds::default(), &names);
        assert_eq!(a.header.frame_id, "base_link");
        assert_eq!(
            a.header.stamp,
            Time {
                sec: 1_766_300_000,
                nanosec: 123_456_789
            }
        );
        assert_eq!(a.detections.len(), 2);
        let m = &a.detections[0];
        assert_eq!((m.id.as_str(), m.header.clone()), ("41", a.header.clone()));
        assert_eq!(m.results.len(), 2);
        assert_eq!(m.results[0].hypothesis.class_id, "M20");
        assert_eq!(m.results[0].hypothesis.score, 0.75);
        assert_eq!(m.results[1].hypothesis.class_id, "unknown");
        assert_eq!(m.results[1].hypothesis.score, 0.125);
        assert_eq!(m.results[0].pose.pose.position.x, 0.5);
        let b = &m.bbox;
        assert!((b.center.position.x - 0.5).abs() < 1e-7 && (b.size.z - 0.25).abs() < 1e-7);
        assert_eq!(b.center.orientation, Quaternion::IDENTITY);
        // An unknown object has one hypothesis, unknown, with its probability.
        let u = &a.detections[1];
        assert_eq!(u.results.len(), 1);
        assert_eq!(u.results[0].hypothesis.class_id, "unknown");
        assert!((u.results[0].hypothesis.score - 0.9).abs() < 1e-7);
    }
}
