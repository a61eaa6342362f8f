//! Geometry shared by every stage: point clouds ([`pointcloud`]).

pub mod pointcloud;

pub use pointcloud::PointCloud;
