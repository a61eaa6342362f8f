//! `visualization_msgs`: what rviz2 draws. `Marker` has the same fields from Humble on (Jazzy
//! added only the constant `ARROW_STRIP`).

use super::builtin_interfaces::Duration;
use super::geometry_msgs::{Point, Pose, Vector3};
use super::std_msgs::{ColorRGBA, Header};
use super::{ros_type, Serialize};

/// `Marker.type` values used here.
pub const CUBE: i32 = 1;
pub const TEXT_VIEW_FACING: i32 = 9;
/// `Marker.action` values.
pub const ADD: i32 = 0;
pub const DELETE: i32 = 2;
pub const DELETEALL: i32 = 3;

/// `sensor_msgs/msg/CompressedImage` (a field of `Marker`, unused: empty).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub type_: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

ros_type!(MarkerArray, "visualization_msgs", "MarkerArray");
