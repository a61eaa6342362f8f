//! The ROS 2 messages the bridge publishes, written from their `.msg` definitions
//! (common_interfaces 4.x–5.x: Humble, Jazzy and Rolling have the same fields; vision_msgs
//! 4.x). Serialised by serde into CDR (XCDR1) by RustDDS, field by field in the order
//! declared here, which must be the `.msg` order: DDS matches a topic's type by name only, so
//! a field out of place would be read as another field without any error
//! (`tests/e2e/ros2_bridge.rs` reads every field back with Cyclone DDS).
//!
//! One module per ROS 2 package: [`builtin_interfaces`], [`std_msgs`], [`geometry_msgs`]
//! here; [`vision_msgs`], [`visualization_msgs`], [`tf2_msgs`], [`diagnostic_msgs`] beside.

pub mod diagnostic_msgs;
pub mod tf2_msgs;
pub mod vision_msgs;
pub mod visualization_msgs;

use serde::Serialize;

/// A type's ROS 2 name, `package/msg/Type` (DDS: `package::msg::dds_::Type_`).
pub trait RosType {
    const PACKAGE: &'static str;
    const NAME: &'static str;
}

macro_rules! ros_type {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl $crate::msgs::RosType for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
}
pub(crate) use ros_type;

pub mod builtin_interfaces {
    use super::Serialize;

    /// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the Unix epoch.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }

    impl Time {
        /// From nanoseconds since the epoch (wall clock).
        pub fn from_ns(ns: u64) -> Time {
            Time {
                sec: (ns / 1_000_000_000) as i32,
                nanosec: (ns % 1_000_000_000) as u32,
            }
        }

        /// The wall clock now.
        pub fn now() -> Time {
            Time::from_ns(xtiond_client::frame::wall_now_ns())
        }

        pub fn as_ns(&self) -> u64 {
            self.sec as u64 * 1_000_000_000 + self.nanosec as u64
        }
    }

    /// `builtin_interfaces/msg/Duration`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
    pub struct Duration {
        pub sec: i32,
        pub nanosec: u32,
    }

    impl From<std::time::Duration> for Duration {
        fn from(d: std::time::Duration) -> Duration {
            Duration {
                sec: d.as_secs() as i32,
                nanosec: d.subsec_nanos(),
            }
        }
    }
}

pub mod std_msgs {
    use super::builtin_interfaces::Time;
    use super::Serialize;

    /// `std_msgs/msg/Header`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize)]
    pub struct Header {
        pub stamp: Time,
        pub frame_id: String,
    }

    /// `std_msgs/msg/ColorRGBA`, each in [0, 1].
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
    pub struct ColorRGBA {
        pub r: f32,
        pub g: f32,
        pub b: f32,
        pub a: f32,
    }
}

pub mod geometry_msgs {
    use super::std_msgs::Header;
    use super::Serialize;

    /// `geometry_msgs/msg/Point`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
    pub struct Point {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    /// `geometry_msgs/msg/Vector3`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
    pub struct Vector3 {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    /// `geometry_msgs/msg/Quaternion`.
    #[derive(Debug, Clone, Copy, PartialEq, Serialize)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }

    impl Default for Quaternion {
        fn default() -> Self {
            Quaternion::IDENTITY
        }
    }

    impl Quaternion {
        pub const IDENTITY: Quaternion = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        };

        /// From `[qx, qy, qz, qw]`.
        pub fn from_xyzw(q: [f64; 4]) -> Quaternion {
            Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            }
        }
    }

    /// `geometry_msgs/msg/Pose`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
    pub struct Pose {
        pub position: Point,
        pub orientation: Quaternion,
    }

    /// `geometry_msgs/msg/PoseWithCovariance`: the covariance, row-major 6×6 over (x, y, z,
    /// rotation about x, y, z), is `float64[36]`, a fixed array (no length on the wire).
    #[derive(Debug, Clone, Copy, PartialEq, Serialize)]
    pub struct PoseWithCovariance {
        pub pose: Pose,
        #[serde(serialize_with = "fixed_array")]
        pub covariance: [f64; 36],
    }

    /// A fixed-size array as CDR writes `T[N]`: the elements, no length (serde's own arrays
    /// stop at 32 elements).
    fn fixed_array<S: serde::Serializer, const N: usize>(
        a: &[f64; N],
        s: S,
    ) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(N)?;
        for v in a {
            t.serialize_element(v)?;
        }
        t.end()
    }

    /// `geometry_msgs/msg/Transform`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
    pub struct Transform {
        pub translation: Vector3,
        pub rotation: Quaternion,
    }

    /// `geometry_msgs/msg/TransformStamped`: `child_frame_id`'s pose in `header.frame_id`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize)]
    pub struct TransformStamped {
        pub header: Header,
        pub child_frame_id: String,
        pub transform: Transform,
    }
}
