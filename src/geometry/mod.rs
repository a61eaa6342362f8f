//! Geometry shared by every stage: point clouds ([`pointcloud`]), the pinhole camera's
//! back-projection and projection ([`rays`]), small vector math on `[f32; 3]` ([`vec3`]), and the
//! rigid transforms into the output frames ([`pose`]).

pub mod pointcloud;
pub mod pose;
pub mod rays;
pub mod vec3;

pub use pointcloud::PointCloud;
pub use pose::Pose;
pub use rays::{BadIntrinsics, Rays};
