//! Geometry shared by every stage: point clouds ([`pointcloud`]), the pinhole camera's
//! back-projection and projection ([`rays`]), and small vector math on `[f32; 3]` ([`vec3`]).

pub mod pointcloud;
pub mod rays;
pub mod vec3;

pub use pointcloud::PointCloud;
pub use rays::{BadIntrinsics, Rays};
