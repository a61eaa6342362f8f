//! Daemon configuration: TOML, `serde`, unknown keys rejected, every value validated on load
//! and on every run-time change (`Config::set`).
//!
//! The defaults are the papers' parameters (the glovebox paper's Table II for segmentation);
//! `config/xtiond.toml` spells every one of them out.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use xtiond_client::IpcConfig;

/// Configuration errors; each names the key and the problem.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("invalid value for `{key}`: {reason}")]
    Invalid { key: String, reason: String },
    #[error("unknown config key `{0}`")]
    UnknownKey(String),
}

/// A TOML error on one line: where, then what (toml's own text spans several lines with a
/// drawing of the offending line).
fn one_line(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim().replace('\n', "; ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    }
}

fn invalid(key: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub camera: CameraConfig,
    pub segment: SegmentConfig,
    pub classify: ClassifyConfig,
    pub track: TrackConfig,
    pub ipc: IpcConfig,
    pub ui: UiConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Device URI: "" = first device, "Dummy", a USB URI, an `.oni` path, or an `.xrec` path
    /// (fake device; faults can be injected: `REC.xrec?disconnect_every=N&...`, see
    /// `camera::fake`).
    pub uri: String,
    /// The camera's serial number: when set, the OpenNI2 device with this serial is opened
    /// (found again by it after an unplug, whatever its new USB URI), and `uri` is ignored.
    pub serial: String,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    /// Register depth to colour where the device supports it.
    pub registration: bool,
    /// Hardware depth/colour frame sync where the device supports it.
    pub sync: bool,
    /// A grab that takes longer than this counts as a stall.
    pub grab_timeout_ms: u64,
    /// After a disconnect, the first retry to open the device comes after this long; each
    /// failed retry doubles the wait, up to `reconnect_max_ms`.
    pub reconnect_interval_ms: u64,
    /// The longest wait between two retries to open a vanished device.
    pub reconnect_max_ms: u64,
    /// Recordings: play at the recorded rate (true) or as fast as the consumer takes frames.
    pub realtime: bool,
    /// Recordings: start again at the end.
    pub looping: bool,
    /// OpenNI2 devices: let the driver write frames straight into shared memory (OpenNI2
    /// takes its frame buffers from loaned iceoryx2 samples); false copies each frame once.
    /// Read when the camera is opened.
    pub zero_copy: bool,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            uri: String::new(),
            serial: String::new(),
            width: 640,
            height: 480,
            fps: 30,
            registration: true,
            sync: true,
            grab_timeout_ms: 2000,
            reconnect_interval_ms: 100,
            reconnect_max_ms: 5000,
            realtime: true,
            looping: true,
            zero_copy: true,
        }
    }
}

/// How planes are removed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlaneMode {
    /// The paper's rule: remove planes until fewer than `remaining_fraction` of the points remain.
    Multi,
    /// Remove only the dominant support plane.
    Single,
}

/// How Euclidean clusters are computed (both give the same clusters).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClusterMethod {
    /// Breadth-first search with radius queries on a kiddo k-d tree (the reference).
    KdTree,
    /// Union-find over a grid of tolerance/sqrt(3) cells (exact, faster).
    Grid,
}

/// Which segmentation method runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentMethod {
    /// Edge-aware connected components on the organized image above the support plane only
    /// (separates touching and stacked objects). Unorganized clouds fall back to `Euclidean`.
    Organized,
    /// The glovebox paper's pipeline: voxel grid, crop, RANSAC plane removal, Euclidean
    /// clusters (the faithful baseline, same clusters as PCL).
    Euclidean,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// `organized` (default) or `euclidean` (the paper's pipeline).
    pub method: SegmentMethod,
    /// Voxel-grid leaf size, metres.
    pub voxel_leaf: f32,
    /// Crop box minimum corner (x, y, z) in the camera frame, metres.
    pub crop_min: [f32; 3],
    /// Crop box maximum corner, metres.
    pub crop_max: [f32; 3],
    pub plane_mode: PlaneMode,
    /// RANSAC iterations per plane.
    pub plane_iterations: u32,
    /// RANSAC inlier distance, metres.
    pub plane_distance: f32,
    /// Multi mode: stop removing planes once fewer than this fraction of the cropped points remain.
    pub plane_remaining_fraction: f32,
    /// Euclidean clustering tolerance, metres.
    pub cluster_tolerance: f32,
    /// Smallest cluster kept, in voxel-grid points. Default 50: the paper's 300 counted raw
    /// points, and object clusters on the shared mOSD frames average 6.6 pixels per 5 mm voxel
    /// (300 / 6.6 ≈ 45); see docs/segmentation.md.
    pub cluster_min_points: u32,
    /// Largest cluster kept, in voxel-grid points.
    pub cluster_max_points: u32,
    /// Algorithm for the Euclidean clusters.
    pub cluster_method: ClusterMethod,
    /// Parameters of the organized method (crop box, `plane_distance` and `plane_iterations`
    /// above are shared with it).
    pub organized: OrganizedConfig,
}

/// The organized, edge-aware method (`segment.method = "organized"`). Values come from the
/// sensor's physics, not from fitting frames: see docs/segmentation.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrganizedConfig {
    /// Work on every `stride`-th pixel of every `stride`-th row (1 = full resolution); the
    /// objects' pixels are then assigned at full resolution. 1..=4.
    pub stride: u32,
    /// Two neighbouring pixels are on one surface only if their depths differ by less than
    /// `depth_jump_base + depth_jump_quad * z^2` (metres; the Kinect-class depth noise and
    /// quantisation grow with z^2).
    pub depth_jump_base: f32,
    /// See `depth_jump_base` (1/m).
    pub depth_jump_quad: f32,
    /// Surface normals average the tangents over a (2r+1)^2 window of working pixels.
    pub normal_radius: u32,
    /// A pixel lies on a concave crease when the normals on its two sides (each from a window
    /// that does not reach it) bend towards each other by more than this angle, degrees.
    pub crease_angle_deg: f32,
    /// Two regions that meet (depth-continuously) merge unless at least this fraction of
    /// their boundary lies on crease pixels: pieces of one surface that unknown normals cut
    /// apart merge, surfaces that a crease divides stay apart. In [0, 1].
    pub crease_boundary_fraction: f32,
    /// Neighbours whose colours differ by more than this (Euclidean RGB distance, 0..=442) are
    /// not joined; 0 = colour is not used (colour edges help on some scenes and hurt on others).
    pub colour_edge: f32,
    /// Objects smaller than this (full-resolution pixels) are attached to the neighbour they
    /// touch most, or dropped.
    pub min_pixels: u32,
    /// Objects larger than this (full-resolution pixels) are dropped.
    pub max_pixels: u32,
    /// The support plane must face the camera: the angle between its normal and the view ray
    /// to its points is at most this, degrees.
    pub support_max_tilt_deg: f32,
}

impl Default for OrganizedConfig {
    fn default() -> Self {
        OrganizedConfig {
            stride: 2,
            depth_jump_base: 0.003,
            depth_jump_quad: 0.01,
            normal_radius: 2,
            crease_angle_deg: 25.0,
            crease_boundary_fraction: 0.5,
            colour_edge: 0.0,
            min_pixels: 150,
            max_pixels: 200_000,
            support_max_tilt_deg: 85.0,
        }
    }
}

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            method: SegmentMethod::Organized,
            voxel_leaf: 0.005,
            crop_min: [-0.4, -0.6, 0.2],
            crop_max: [0.4, 0.35, 1.4],
            plane_mode: PlaneMode::Multi,
            plane_iterations: 50,
            plane_distance: 0.01,
            plane_remaining_fraction: 0.3,
            cluster_tolerance: 0.02,
            cluster_min_points: 50,
            cluster_max_points: 25000,
            cluster_method: ClusterMethod::Grid,
            organized: OrganizedConfig::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClassifyConfig {
    /// Model file; none = every object is "unknown".
    pub model: Option<PathBuf>,
    /// Below this probability the decision is "unclassified" (raised to the model's calibrated
    /// threshold when that is higher).
    pub threshold: f32,
    /// A CPH k-NN model run beside `model` only for the object's yaw (the best-matching
    /// training view's angle), when `model` gives none (an SVM). None = yaw only from a CPH
    /// `model`, else 0.
    pub pose_model: Option<PathBuf>,
}

impl Default for ClassifyConfig {
    fn default() -> Self {
        ClassifyConfig {
            model: None,
            threshold: 0.5,
            pose_model: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// A cluster joins a track whose predicted centroid is within this distance, metres.
    pub gate: f32,
    /// A track unseen for this many frames is dropped.
    pub expire_frames: u32,
    /// Kalman process noise (position, m² per frame).
    pub process_noise_pos: f32,
    /// Kalman measurement noise (position, m²).
    pub measurement_noise_pos: f32,
    /// Kalman process noise (yaw, rad² per frame).
    pub process_noise_yaw: f32,
    /// Kalman measurement noise (yaw, rad²).
    pub measurement_noise_yaw: f32,
    /// Naive Bayes filter: each pass's class probabilities are raised to at least this before
    /// they multiply the posterior, so one bad pass cannot zero a class (bounds one pass's
    /// likelihood ratio to 1/floor). In (0, 0.5].
    pub likelihood_floor: f32,
    /// Naive Bayes filter: no class's posterior drops below this, so a long-lived track can
    /// still change its mind within a few passes. In (0, 0.01].
    pub posterior_floor: f32,
}

impl Default for TrackConfig {
    fn default() -> Self {
        TrackConfig {
            gate: 0.05,
            expire_frames: 15,
            process_noise_pos: 1e-6,
            measurement_noise_pos: 1e-4,
            process_noise_yaw: 1e-3,
            measurement_noise_yaw: 0.05,
            likelihood_floor: 0.01,
            posterior_floor: 1e-4,
        }
    }
}

/// The operator page (`ui` module): off unless `listen` is set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct UiConfig {
    /// Serve the operator page on this address: `HOST:PORT`, or a bare `PORT` for loopback
    /// (127.0.0.1). None = no page. Read at start (not changeable at run time).
    pub listen: Option<String>,
}

impl UiConfig {
    /// The socket address to listen on, if the page is on.
    pub fn address(&self) -> Result<Option<std::net::SocketAddr>, ConfigError> {
        let Some(l) = &self.listen else {
            return Ok(None);
        };
        let l = l.trim();
        if let Ok(port) = l.parse::<u16>() {
            return Ok(Some(std::net::SocketAddr::from(([127, 0, 0, 1], port))));
        }
        use std::net::ToSocketAddrs;
        let mut addrs = l.to_socket_addrs().map_err(|e| {
            invalid(
                "ui.listen",
                format!("`{l}` is not HOST:PORT or PORT (e.g. 127.0.0.1:8080): {e}"),
            )
        })?;
        // Loopback first when a name resolves to several addresses (localhost).
        let all: Vec<_> = addrs.by_ref().collect();
        all.iter()
            .find(|a| a.ip().is_loopback())
            .or(all.first())
            .copied()
            .map(Some)
            .ok_or_else(|| invalid("ui.listen", format!("`{l}` resolves to no address")))
    }
}

impl Config {
    /// Load a TOML file; unknown keys and invalid values are errors that name the key.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            ConfigError::Parse { message, .. } => ConfigError::Parse {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })
    }

    /// Parse TOML text (see [`Config::load`]).
    pub fn from_toml_str(text: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: PathBuf::from("<string>"),
            message: one_line(text, &e),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every value's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = &self.segment;
        let pos = |key: &str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    key,
                    format!("must be a positive finite number, got {v}"),
                ))
            }
        };
        pos("segment.voxel_leaf", s.voxel_leaf)?;
        if s.voxel_leaf > 0.5 {
            return Err(invalid(
                "segment.voxel_leaf",
                format!("{} m is absurdly large (max 0.5)", s.voxel_leaf),
            ));
        }
        for i in 0..3 {
            if !(s.crop_min[i].is_finite() && s.crop_max[i].is_finite())
                || s.crop_min[i] >= s.crop_max[i]
            {
                return Err(invalid(
                    "segment.crop_min",
                    format!(
                        "crop_min[{i}] = {} must be finite and below crop_max[{i}] = {}",
                        s.crop_min[i], s.crop_max[i]
                    ),
                ));
            }
        }
        if s.plane_iterations == 0 || s.plane_iterations > 100_000 {
            return Err(invalid(
                "segment.plane_iterations",
                format!("must be in 1..=100000, got {}", s.plane_iterations),
            ));
        }
        pos("segment.plane_distance", s.plane_distance)?;
        if !(s.plane_remaining_fraction > 0.0 && s.plane_remaining_fraction <= 1.0) {
            return Err(invalid(
                "segment.plane_remaining_fraction",
                format!("must be in (0, 1], got {}", s.plane_remaining_fraction),
            ));
        }
        pos("segment.cluster_tolerance", s.cluster_tolerance)?;
        if s.cluster_min_points == 0 {
            return Err(invalid("segment.cluster_min_points", "must be at least 1"));
        }
        if s.cluster_min_points > s.cluster_max_points {
            return Err(invalid(
                "segment.cluster_min_points",
                format!(
                    "min {} is above cluster_max_points {}",
                    s.cluster_min_points, s.cluster_max_points
                ),
            ));
        }
        let o = &s.organized;
        if !(1..=4).contains(&o.stride) {
            return Err(invalid(
                "segment.organized.stride",
                format!("must be in 1..=4, got {}", o.stride),
            ));
        }
        let nonneg = |key: &str, v: f32, max: f32| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(invalid(key, format!("must be in [0, {max}], got {v}")))
            }
        };
        nonneg("segment.organized.depth_jump_base", o.depth_jump_base, 1.0)?;
        nonneg("segment.organized.depth_jump_quad", o.depth_jump_quad, 1.0)?;
        if o.depth_jump_base + o.depth_jump_quad <= 0.0 {
            return Err(invalid(
                "segment.organized.depth_jump_base",
                "depth_jump_base and depth_jump_quad cannot both be 0 (no pixel would join)",
            ));
        }
        if !(1..=8).contains(&o.normal_radius) {
            return Err(invalid(
                "segment.organized.normal_radius",
                format!("must be in 1..=8, got {}", o.normal_radius),
            ));
        }
        if !(o.crease_angle_deg.is_finite()
            && o.crease_angle_deg > 0.0
            && o.crease_angle_deg < 180.0)
        {
            return Err(invalid(
                "segment.organized.crease_angle_deg",
                format!("must be in (0, 180) degrees, got {}", o.crease_angle_deg),
            ));
        }
        nonneg("segment.organized.colour_edge", o.colour_edge, 442.0)?;
        nonneg(
            "segment.organized.crease_boundary_fraction",
            o.crease_boundary_fraction,
            1.0,
        )?;
        if o.min_pixels == 0 || o.min_pixels > o.max_pixels {
            return Err(invalid(
                "segment.organized.min_pixels",
                format!(
                    "must be in 1..=max_pixels ({}), got {}",
                    o.max_pixels, o.min_pixels
                ),
            ));
        }
        if !(o.support_max_tilt_deg.is_finite()
            && o.support_max_tilt_deg > 0.0
            && o.support_max_tilt_deg <= 90.0)
        {
            return Err(invalid(
                "segment.organized.support_max_tilt_deg",
                format!("must be in (0, 90] degrees, got {}", o.support_max_tilt_deg),
            ));
        }
        let c = &self.classify;
        if !(c.threshold >= 0.0 && c.threshold <= 1.0) {
            return Err(invalid(
                "classify.threshold",
                format!("must be in [0, 1], got {}", c.threshold),
            ));
        }
        let t = &self.track;
        pos("track.gate", t.gate)?;
        if t.expire_frames == 0 {
            return Err(invalid("track.expire_frames", "must be at least 1"));
        }
        pos("track.process_noise_pos", t.process_noise_pos)?;
        pos("track.measurement_noise_pos", t.measurement_noise_pos)?;
        pos("track.process_noise_yaw", t.process_noise_yaw)?;
        pos("track.measurement_noise_yaw", t.measurement_noise_yaw)?;
        if t.gate > 10.0 {
            return Err(invalid(
                "track.gate",
                format!("{} m is absurdly large (max 10)", t.gate),
            ));
        }
        if !(t.likelihood_floor > 0.0 && t.likelihood_floor <= 0.5) {
            return Err(invalid(
                "track.likelihood_floor",
                format!("must be in (0, 0.5], got {}", t.likelihood_floor),
            ));
        }
        if !(t.posterior_floor > 0.0 && t.posterior_floor <= 0.01) {
            return Err(invalid(
                "track.posterior_floor",
                format!("must be in (0, 0.01], got {}", t.posterior_floor),
            ));
        }
        let cam = &self.camera;
        if cam.width == 0
            || cam.height == 0
            || cam.width as usize > xtiond_client::frame::MAX_WIDTH
            || cam.height as usize > xtiond_client::frame::MAX_HEIGHT
        {
            return Err(invalid(
                "camera.width",
                format!("{}x{} outside 1x1..=640x480", cam.width, cam.height),
            ));
        }
        if cam.fps == 0 || cam.fps > 120 {
            return Err(invalid(
                "camera.fps",
                format!("must be in 1..=120, got {}", cam.fps),
            ));
        }
        if cam.grab_timeout_ms == 0 {
            return Err(invalid("camera.grab_timeout_ms", "must be at least 1"));
        }
        if cam.reconnect_interval_ms == 0 || cam.reconnect_interval_ms > 600_000 {
            return Err(invalid(
                "camera.reconnect_interval_ms",
                format!("must be in 1..=600000, got {}", cam.reconnect_interval_ms),
            ));
        }
        if cam.reconnect_max_ms < cam.reconnect_interval_ms || cam.reconnect_max_ms > 600_000 {
            return Err(invalid(
                "camera.reconnect_max_ms",
                format!(
                    "must be in reconnect_interval_ms ({})..=600000, got {}",
                    cam.reconnect_interval_ms, cam.reconnect_max_ms
                ),
            ));
        }
        if !cam.serial.is_empty() && crate::camera::is_file_uri(&cam.uri) {
            return Err(invalid(
                "camera.serial",
                format!(
                    "selects an OpenNI2 device, but camera.uri is the file '{}' (set one of them)",
                    cam.uri
                ),
            ));
        }
        let ipc = &self.ipc;
        if ipc.prefix.is_empty() || ipc.prefix.len() > 64 {
            return Err(invalid("ipc.prefix", "must be 1..=64 characters"));
        }
        if ipc.frame_buffer == 0 || ipc.frame_buffer > 16 {
            return Err(invalid(
                "ipc.frame_buffer",
                format!("must be in 1..=16, got {}", ipc.frame_buffer),
            ));
        }
        if ipc.max_subscribers == 0 || ipc.max_subscribers > 256 {
            return Err(invalid(
                "ipc.max_subscribers",
                format!("must be in 1..=256, got {}", ipc.max_subscribers),
            ));
        }
        self.ui.address()?;
        Ok(())
    }

    /// The value at a dotted key (`segment.voxel_leaf`) as TOML text, or the whole config.
    pub fn get(&self, key: Option<&str>) -> Result<String, ConfigError> {
        let mut root =
            toml::Value::try_from(self).map_err(|e| invalid("<config>", e.to_string()))?;
        tidy_floats(&mut root);
        match key {
            None => Ok(toml::to_string(&root).unwrap_or_default()),
            Some(k) => {
                let mut v = &root;
                for part in k.split('.') {
                    v = v
                        .get(part)
                        .ok_or_else(|| ConfigError::UnknownKey(k.to_string()))?;
                }
                Ok(v.to_string())
            }
        }
    }

    /// A copy with `key` set to `value` (TOML syntax; a bare word is taken as a string), validated.
    /// `self` is untouched on error.
    pub fn with_set(&self, key: &str, value: &str) -> Result<Config, ConfigError> {
        let mut root =
            toml::Value::try_from(self).map_err(|e| invalid("<config>", e.to_string()))?;
        let parts: Vec<&str> = key.split('.').collect();
        let mut slot = &mut root;
        for part in &parts {
            slot = slot
                .as_table_mut()
                .and_then(|t| t.get_mut(*part))
                .ok_or_else(|| ConfigError::UnknownKey(key.to_string()))?;
        }
        let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(mut t) => t
                .remove("v")
                .unwrap_or(toml::Value::String(value.to_string())),
            Err(_) => toml::Value::String(value.to_string()),
        };
        // Integers are accepted where floats are expected.
        let parsed = match (&*slot, parsed) {
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (_, p) => p,
        };
        if std::mem::discriminant(&*slot) != std::mem::discriminant(&parsed) {
            return Err(invalid(
                key,
                format!("expected a {}, got `{value}`", slot.type_str()),
            ));
        }
        *slot = parsed;
        let cfg: Config = root
            .try_into()
            .map_err(|e: toml::de::Error| invalid(key, e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Our floats are f32: print them as the shortest f32 text (0.005, not 0.004999999888241291).
fn tidy_floats(v: &mut toml::Value) {
    match v {
        toml::Value::Float(f) => {
            if let Ok(g) = (*f as f32).to_string().parse::<f64>() {
                *f = g;
            }
        }
        toml::Value::Array(a) => a.iter_mut().for_each(tidy_floats),
        toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| tidy_floats(v)),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_bundled_file() {
        Config::default().validate().unwrap();
        let text = include_str!("../../config/xtiond.toml");
        assert_eq!(Config::from_toml_str(text).unwrap(), Config::default());
    }

    #[test]
    fn unknown_keys_are_rejected_by_name() {
        let e = Config::from_toml_str("[segment]\nvoxel_leef = 0.01\n").unwrap_err();
        assert!(e.to_string().contains("voxel_leef"), "{e}");
        // One line that says where.
        assert!(e.to_string().contains("line 2, column 1"), "{e}");
        assert!(!e.to_string().contains('\n'), "{e}");
        let e = Config::from_toml_str(
            "[camera]
fps = [
",
        )
        .unwrap_err();
        assert!(!e.to_string().contains('\n'), "{e}");
    }

    #[test]
    fn out_of_range_values_are_rejected_by_name() {
        let e = Config::from_toml_str("[segment]\nvoxel_leaf = -0.01\n").unwrap_err();
        assert!(e.to_string().contains("segment.voxel_leaf"), "{e}");
        let e =
            Config::from_toml_str("[segment]\ncluster_min_points = 10\ncluster_max_points = 5\n")
                .unwrap_err();
        assert!(e.to_string().contains("cluster_min_points"), "{e}");
    }

    #[test]
    fn ui_listen_is_off_by_default_and_a_bare_port_is_loopback() {
        assert_eq!(Config::default().ui.address().unwrap(), None);
        let c = Config::from_toml_str("[ui]\nlisten = \"8080\"\n").unwrap();
        assert_eq!(
            c.ui.address().unwrap(),
            Some("127.0.0.1:8080".parse().unwrap())
        );
        let c = Config::from_toml_str("[ui]\nlisten = \"0.0.0.0:9000\"\n").unwrap();
        assert_eq!(
            c.ui.address().unwrap(),
            Some("0.0.0.0:9000".parse().unwrap())
        );
        let e = Config::from_toml_str("[ui]\nlisten = \"nowhere\"\n").unwrap_err();
        assert!(e.to_string().contains("ui.listen"), "{e}");
        let e = Config::from_toml_str("[ui]\nlisten = \"127.0.0.1:99999\"\n").unwrap_err();
        assert!(e.to_string().contains("ui.listen"), "{e}");
    }

    #[test]
    fn set_changes_one_value_and_validates() {
        let c = Config::default();
        let d = c.with_set("segment.voxel_leaf", "0.004").unwrap();
        assert_eq!(d.segment.voxel_leaf, 0.004);
        assert!(c.with_set("segment.voxel_leaf", "-1").is_err());
        assert!(c.with_set("segment.nope", "1").is_err());
        assert!(c.with_set("classify.threshold", "high").is_err());
        let d = c.with_set("segment.plane_mode", "single").unwrap();
        assert_eq!(d.segment.plane_mode, PlaneMode::Single);
        assert_eq!(c.get(Some("segment.plane_iterations")).unwrap(), "50");
        assert_eq!(c.get(Some("segment.voxel_leaf")).unwrap(), "0.005");
    }
}
