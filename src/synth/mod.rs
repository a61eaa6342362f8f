//! Synthetic tabletop scenes for the fixtures (`xtiond gen-fixture`).
//!
//! A deterministic ray caster: a pinhole camera (VGA, fx = fy = 525) about 0.6 m above a table,
//! looking down at 50° (objects 0.7-0.95 m away), a table top with a wood-like texture ending
//! at its far edge, the floor beyond it, and a few objects standing apart on the table: boxes,
//! cylinders and a nut-like ring, each with its own colour. Depth is made Kinect-like:
//! - axial noise σ(z) = 1.2 mm + 1.9 mm·(z − 0.4 m)² (Nguyen et al. 2012), then disparity
//!   quantisation (1/8 pixel of a 7.5 cm baseline at f = 580 px: steps of z²/348 m) and
//!   rounding to millimetres;
//! - projector shadows: points the projector (7.5 cm to the camera's right) cannot see have
//!   no depth, which leaves the typical hole beside each object;
//! - holes at depth discontinuities (object edges, p = 0.4 per frame), at grazing incidence,
//!   beyond 3.5 m, random dropouts (0.3 %) and a few small dropout blobs per frame.
//!
//! Each frame has independent noise. Everything uses only `+ − × ÷ √` and a seeded
//! xoshiro256++ generator (Gaussian noise as a scaled sum of four uniforms), so a given seed
//! renders the same pixels on every IEEE-754 machine.
//!
//! The ground truth ([`Truth`], `table.truth.json`) gives every object's shape, size, colour,
//! centroid and bounding box in the camera frame (x right, y down, z forward, metres), its
//! visible pixel count and pixel box, and the table plane. A label sidecar (mOSD convention:
//! 0 = none, 1 = table, 20, 30, ... = objects) is written beside the recording.

use crate::formats::recording::{CreationInfo, RecordingError, RecordingHeader, RecordingWriter};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use xtiond_client::frame::{flags, Intrinsics};

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Import(#[from] crate::formats::import::ImportError),
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {source}")]
    Json {
        file: String,
        #[source]
        source: serde_json::Error,
    },
    #[error("bad scene parameter: {0}")]
    Param(String),
}

/// Object shapes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "shape")]
pub enum Shape {
    /// Length (local x), width (local y), height, metres.
    Box { size: [f64; 3] },
    /// Radius, height.
    Cylinder { radius: f64, height: f64 },
    /// A nut-like ring: outer and inner radius, height.
    Ring { outer: f64, inner: f64, height: f64 },
}

/// An object standing on the table (table coordinates: X right, Y away from the camera, Z up,
/// origin on the table top below the camera).
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub name: String,
    pub shape: Shape,
    /// Footprint centre on the table.
    pub at: [f64; 2],
    /// Yaw as a unit vector (cos, sin), so no trigonometry is needed.
    pub yaw: [f64; 2],
    pub color: [u8; 3],
    /// Height of the object's bottom above the table (0: standing on it; the height of the
    /// object below: stacked on it).
    pub base: f64,
    /// Lean as (cos, sin) of a rotation about the object's own x axis through its bottom
    /// centre ([1, 0]: upright); a leaning object rests on its neighbour.
    pub lean: [f64; 2],
}

impl Object {
    /// An upright object standing on the table.
    pub fn new(name: &str, shape: Shape, at: [f64; 2], yaw: [f64; 2], color: [u8; 3]) -> Self {
        Object {
            name: name.into(),
            shape,
            at,
            yaw,
            color,
            base: 0.0,
            lean: [1.0, 0.0],
        }
    }

    /// Table coordinates → the object's own frame (x, y across its footprint, z up from its
    /// bottom).
    fn to_local(&self, p: V3) -> V3 {
        let [c, s] = self.yaw;
        let (x, y, z) = (p[0] - self.at[0], p[1] - self.at[1], p[2] - self.base);
        let (x, y) = (c * x + s * y, -s * x + c * y);
        let [lc, ls] = self.lean;
        [x, lc * y + ls * z, -ls * y + lc * z]
    }

    /// A direction of the object's own frame → table coordinates.
    fn dir_to_table(&self, d: V3) -> V3 {
        let [lc, ls] = self.lean;
        let (x, y, z) = (d[0], lc * d[1] - ls * d[2], ls * d[1] + lc * d[2]);
        let [c, s] = self.yaw;
        [c * x - s * y, s * x + c * y, z]
    }

    /// A point of the object's own frame → table coordinates (the same arithmetic, in the
    /// same order, as before objects could lean, so upright scenes render bit for bit alike).
    fn point_to_table(&self, q: V3) -> V3 {
        let [lc, ls] = self.lean;
        let (x, y, z) = (q[0], lc * q[1] - ls * q[2], ls * q[1] + lc * q[2]);
        let [c, s] = self.yaw;
        [
            self.at[0] + c * x - s * y,
            self.at[1] + s * x + c * y,
            z + self.base,
        ]
    }

    fn height(&self) -> f64 {
        match self.shape {
            Shape::Box { size } => size[2],
            Shape::Cylinder { height, .. } | Shape::Ring { height, .. } => height,
        }
    }
    /// Size along (local x, local y, z).
    fn extents(&self) -> [f64; 3] {
        match self.shape {
            Shape::Box { size } => size,
            Shape::Cylinder { radius, height } => [2.0 * radius, 2.0 * radius, height],
            Shape::Ring { outer, height, .. } => [2.0 * outer, 2.0 * outer, height],
        }
    }
}

/// Scene and sensor parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    pub seed: u64,
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    pub fps: f32,
    /// Camera height above the table top, metres.
    pub camera_height: f64,
    /// Downward tilt as (cos, sin).
    pub tilt: [f64; 2],
    /// Table top: X range and Y range (table coordinates).
    pub table_x: [f64; 2],
    pub table_y: [f64; 2],
    /// Floor below the table top (negative Z).
    pub floor_z: f64,
    pub objects: Vec<Object>,
}

// cos/sin of the angles used, as literals (deterministic everywhere).
const COS50: f64 = 0.642_787_609_686_539_3;
const SIN50: f64 = 0.766_044_443_118_978;
const COS20: f64 = 0.939_692_620_785_908_4;
const SIN20: f64 = 0.342_020_143_325_668_7;
const COS35: f64 = 0.819_152_044_288_992;
const SIN35: f64 = 0.573_576_436_351_046;

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            seed: 20261214,
            frames: 5,
            width: 640,
            height: 480,
            intrinsics: Intrinsics::nominal(640, 480),
            fps: 30.0,
            camera_height: 0.6,
            tilt: [COS50, SIN50],
            table_x: [-0.6, 0.6],
            table_y: [0.1, 1.1],
            floor_z: -0.72,
            objects: vec![
                Object {
                    name: "red_box".into(),
                    shape: Shape::Box {
                        size: [0.10, 0.06, 0.12],
                    },
                    at: [-0.20, 0.48],
                    yaw: [COS20, SIN20],
                    color: [200, 40, 35],
                    base: 0.0,
                    lean: [1.0, 0.0],
                },
                Object {
                    name: "blue_can".into(),
                    shape: Shape::Cylinder {
                        radius: 0.035,
                        height: 0.11,
                    },
                    at: [0.02, 0.60],
                    yaw: [1.0, 0.0],
                    color: [40, 70, 190],
                    base: 0.0,
                    lean: [1.0, 0.0],
                },
                Object {
                    name: "green_box".into(),
                    shape: Shape::Box {
                        size: [0.14, 0.09, 0.05],
                    },
                    at: [0.22, 0.45],
                    yaw: [COS35, -SIN35],
                    color: [50, 160, 60],
                    base: 0.0,
                    lean: [1.0, 0.0],
                },
                Object {
                    name: "nut".into(),
                    shape: Shape::Ring {
                        outer: 0.03,
                        inner: 0.014,
                        height: 0.02,
                    },
                    at: [0.0, 0.36],
                    yaw: [1.0, 0.0],
                    color: [150, 150, 140],
                    base: 0.0,
                    lean: [1.0, 0.0],
                },
                Object {
                    name: "yellow_cup".into(),
                    shape: Shape::Cylinder {
                        radius: 0.04,
                        height: 0.09,
                    },
                    at: [0.20, 0.70],
                    yaw: [1.0, 0.0],
                    color: [220, 190, 40],
                    base: 0.0,
                    lean: [1.0, 0.0],
                },
            ],
        }
    }
}

/// Named scenes besides the default tabletop (`xtiond gen-fixture --scene NAME`): the cases
/// where objects touch, which Euclidean clustering merges and the organized segmentation must
/// keep apart.
pub const SCENES: [&str; 5] = ["table", "touching", "stacked", "book", "leaning"];

// cos/sin of more angles, as literals.
const COS15: f64 = 0.965_925_826_289_068_3;
const SIN15: f64 = 0.258_819_045_102_520_8;
const COS25: f64 = 0.906_307_787_036_649_9;
const SIN25: f64 = 0.422_618_261_740_699_4;

impl SynthConfig {
    /// The scene called `name` (one of [`SCENES`]), with the default camera and noise.
    pub fn scene(name: &str) -> Result<SynthConfig, SynthError> {
        let mut cfg = SynthConfig::default();
        let b = |size: [f64; 3]| Shape::Box { size };
        let upright = [1.0, 0.0];
        cfg.objects = match name {
            "table" => return Ok(cfg),
            // two boxes side by side, faces touching at x = 0
            "touching" => vec![
                Object::new(
                    "left_box",
                    b([0.12, 0.08, 0.10]),
                    [-0.06, 0.55],
                    upright,
                    [200, 40, 35],
                ),
                Object::new(
                    "right_box",
                    b([0.10, 0.10, 0.14]),
                    [0.05, 0.55],
                    upright,
                    [40, 70, 190],
                ),
            ],
            // a box lying on a larger box
            "stacked" => vec![
                Object::new(
                    "bottom_box",
                    b([0.16, 0.12, 0.06]),
                    [0.0, 0.55],
                    upright,
                    [50, 160, 60],
                ),
                Object {
                    base: 0.06,
                    ..Object::new(
                        "top_box",
                        b([0.10, 0.08, 0.07]),
                        [0.01, 0.55],
                        [COS15, SIN15],
                        [220, 190, 40],
                    )
                },
            ],
            // a flat book (a large plane facing the camera, not a table) and a can beside it
            "book" => vec![
                Object::new(
                    "book",
                    b([0.20, 0.14, 0.025]),
                    [-0.04, 0.52],
                    [COS15, -SIN15],
                    [40, 70, 190],
                ),
                Object::new(
                    "can",
                    Shape::Cylinder {
                        radius: 0.033,
                        height: 0.12,
                    },
                    [0.17, 0.62],
                    upright,
                    [200, 40, 35],
                ),
            ],
            // a can leaning 25 degrees on the side of a box (yaw 90 degrees: it leans towards +x)
            "leaning" => vec![
                Object::new(
                    "box",
                    b([0.08, 0.12, 0.15]),
                    [0.05, 0.6],
                    upright,
                    [50, 160, 60],
                ),
                Object {
                    base: 0.033 * SIN25,
                    lean: [COS25, SIN25],
                    ..Object::new(
                        "can",
                        Shape::Cylinder {
                            radius: 0.033,
                            height: 0.12,
                        },
                        [-0.07, 0.6],
                        [0.0, 1.0],
                        [220, 190, 40],
                    )
                },
            ],
            other => {
                return Err(SynthError::Param(format!(
                    "unknown scene `{other}` (scenes: {})",
                    SCENES.join(", ")
                )))
            }
        };
        Ok(cfg)
    }
}

type V3 = [f64; 3];
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn mul(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: V3) -> V3 {
    mul(a, 1.0 / dot(a, a).sqrt())
}

/// The camera pose: origin and axes (x right, y down, z forward) in table coordinates.
#[derive(Debug, Clone, Copy)]
struct Pose {
    origin: V3,
    x: V3,
    y: V3,
    z: V3,
}

impl Pose {
    fn new(cfg: &SynthConfig) -> Pose {
        let [c, s] = cfg.tilt;
        Pose {
            origin: [0.0, 0.0, cfg.camera_height],
            x: [1.0, 0.0, 0.0],
            y: [0.0, -s, -c],
            z: [0.0, c, -s],
        }
    }
    /// Table coordinates → camera frame.
    fn to_cam(self, p: V3) -> V3 {
        let d = sub(p, self.origin);
        [dot(self.x, d), dot(self.y, d), dot(self.z, d)]
    }
    /// A camera-frame direction → table coordinates.
    fn dir_to_world(&self, d: V3) -> V3 {
        add(add(mul(self.x, d[0]), mul(self.y, d[1])), mul(self.z, d[2]))
    }
}

/// Surface ids: 0 floor, 1 table, 2 + i object i.
#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    surface: usize,
    normal: V3,
}

const EPS: f64 = 1e-9;

fn nearer(best: &mut Option<Hit>, h: Hit) {
    if h.t > EPS && best.is_none_or(|b| h.t < b.t) {
        *best = Some(h);
    }
}

/// Ray `o + t d` against object `obj` (surface id `id`).
fn hit_object(obj: &Object, id: usize, o: V3, d: V3) -> Option<Hit> {
    // To the object's own frame (translation, rotation by -yaw about Z, by -lean about x).
    let lo = obj.to_local(o);
    let ld = {
        let q = obj.to_local(add(o, d));
        sub(q, lo)
    };
    let to_world = |n: V3| obj.dir_to_table(n);
    let h = obj.height();
    let mut best: Option<Hit> = None;
    match obj.shape {
        Shape::Box { size } => {
            let lo_b = [-size[0] / 2.0, -size[1] / 2.0, 0.0];
            let hi_b = [size[0] / 2.0, size[1] / 2.0, size[2]];
            let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
            let mut n0 = [0.0; 3];
            for k in 0..3 {
                if ld[k].abs() < 1e-15 {
                    if lo[k] < lo_b[k] || lo[k] > hi_b[k] {
                        return None;
                    }
                    continue;
                }
                let ta = (lo_b[k] - lo[k]) / ld[k];
                let tb = (hi_b[k] - lo[k]) / ld[k];
                let (tn, tf, sign) = if ta < tb {
                    (ta, tb, -1.0)
                } else {
                    (tb, ta, 1.0)
                };
                if tn > t0 {
                    t0 = tn;
                    n0 = [0.0; 3];
                    n0[k] = sign;
                }
                t1 = t1.min(tf);
            }
            if t0 <= t1 && t0 > EPS {
                nearer(
                    &mut best,
                    Hit {
                        t: t0,
                        surface: id,
                        normal: to_world(n0),
                    },
                );
            }
        }
        Shape::Cylinder { radius, .. } | Shape::Ring { outer: radius, .. } => {
            let inner = match obj.shape {
                Shape::Ring { inner, .. } => inner,
                _ => 0.0,
            };
            let a = ld[0] * ld[0] + ld[1] * ld[1];
            let b = 2.0 * (lo[0] * ld[0] + lo[1] * ld[1]);
            let cc = lo[0] * lo[0] + lo[1] * lo[1];
            let side = |r: f64, enter: bool| -> Option<(f64, V3)> {
                if a < 1e-15 {
                    return None;
                }
                let disc = b * b - 4.0 * a * (cc - r * r);
                if disc < 0.0 {
                    return None;
                }
                let q = disc.sqrt();
                let t = if enter {
                    (-b - q) / (2.0 * a)
                } else {
                    (-b + q) / (2.0 * a)
                };
                let p = add(lo, mul(ld, t));
                if t > EPS && p[2] >= 0.0 && p[2] <= h {
                    let n = if enter {
                        [p[0] / r, p[1] / r, 0.0]
                    } else {
                        [-p[0] / r, -p[1] / r, 0.0]
                    };
                    Some((t, n))
                } else {
                    None
                }
            };
            if let Some((t, n)) = side(radius, true) {
                nearer(
                    &mut best,
                    Hit {
                        t,
                        surface: id,
                        normal: to_world(n),
                    },
                );
            }
            if inner > 0.0 {
                if let Some((t, n)) = side(inner, false) {
                    nearer(
                        &mut best,
                        Hit {
                            t,
                            surface: id,
                            normal: to_world(n),
                        },
                    );
                }
            }
            if ld[2].abs() > 1e-15 {
                let t = (h - lo[2]) / ld[2];
                let p = add(lo, mul(ld, t));
                let r2 = p[0] * p[0] + p[1] * p[1];
                if r2 <= radius * radius && r2 >= inner * inner {
                    nearer(
                        &mut best,
                        Hit {
                            t,
                            surface: id,
                            normal: [0.0, 0.0, 1.0],
                        },
                    );
                }
            }
        }
    }
    best
}

/// Nearest hit of the ray `o + t d` (t > 0) with the scene; `with_floor` includes the floor.
fn cast(cfg: &SynthConfig, o: V3, d: V3, with_floor: bool) -> Option<Hit> {
    let mut best = None;
    if d[2].abs() > 1e-15 {
        let t = -o[2] / d[2];
        let p = add(o, mul(d, t));
        if p[0] >= cfg.table_x[0]
            && p[0] <= cfg.table_x[1]
            && p[1] >= cfg.table_y[0]
            && p[1] <= cfg.table_y[1]
        {
            nearer(
                &mut best,
                Hit {
                    t,
                    surface: 1,
                    normal: [0.0, 0.0, 1.0],
                },
            );
        }
        if with_floor {
            let t = (cfg.floor_z - o[2]) / d[2];
            nearer(
                &mut best,
                Hit {
                    t,
                    surface: 0,
                    normal: [0.0, 0.0, 1.0],
                },
            );
        }
    }
    for (i, obj) in cfg.objects.iter().enumerate() {
        if let Some(h) = hit_object(obj, 2 + i, o, d) {
            nearer(&mut best, h);
        }
    }
    best
}

/// Ground truth of one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectTruth {
    pub name: String,
    #[serde(flatten)]
    pub shape: Shape,
    /// Label in the sidecar label file.
    pub label: u16,
    /// Centre of the object's volume, camera frame, metres.
    pub centroid: [f64; 3],
    /// Mean of the object's visible surface points (noise-free, pixels with depth): what a
    /// cluster of its measured points should have as centroid.
    pub visible_centroid: [f64; 3],
    /// Size (length, width, height), metres.
    pub extents: [f64; 3],
    /// Camera-frame axis-aligned bounding box.
    pub bbox_min: [f64; 3],
    pub bbox_max: [f64; 3],
    pub color: [u8; 3],
    /// Pixels where the object is seen with depth (before per-frame dropouts).
    pub pixels: usize,
    /// Pixel box of the object's pixels: u_min, v_min, u_max, v_max.
    pub pixel_bbox: [u32; 4],
}

/// Ground truth of a synthetic recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub seed: u64,
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    /// Table plane in the camera frame: `normal · p + d = 0`, normal towards the camera.
    pub table_normal: [f64; 3],
    pub table_d: f64,
    /// The same plane as `[nx, ny, nz, d]`.
    pub table_plane: [f64; 4],
    pub camera_height: f64,
    pub objects: Vec<ObjectTruth>,
}

/// A rendered scene: per frame depth (mm) and colour (RGB888), one label image and the truth.
#[derive(Debug, Clone)]
pub struct Rendered {
    pub depth: Vec<Vec<u16>>,
    pub color: Vec<Vec<u8>>,
    pub labels: Vec<u16>,
    pub truth: Truth,
}

/// Label of surface `s` (mOSD convention).
fn label_of(s: usize) -> u16 {
    match s {
        0 => 0,
        1 => 1,
        k => (k * 10) as u16,
    }
}

/// An approximately normal deviate: the sum of four uniforms, scaled to unit variance.
fn gauss(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let s: f64 = (0..4).map(|_| rng.gen::<f64>()).sum::<f64>() - 2.0;
    s * 1.732_050_807_568_877_2 // sqrt(12 / 4)
}

fn validate(cfg: &SynthConfig) -> Result<(), SynthError> {
    let bad = |m: &str| Err(SynthError::Param(m.into()));
    if cfg.width == 0
        || cfg.height == 0
        || cfg.width as usize > xtiond_client::frame::MAX_WIDTH
        || cfg.height as usize > xtiond_client::frame::MAX_HEIGHT
    {
        return bad("image size must be within 1..=640 x 1..=480");
    }
    if cfg.frames == 0 || cfg.frames > 1000 {
        return bad("frames must be in 1..=1000");
    }
    if !(cfg.camera_height > 0.05 && cfg.camera_height < 5.0) {
        return bad("camera_height must be in (0.05, 5) m");
    }
    let t = cfg.tilt[0] * cfg.tilt[0] + cfg.tilt[1] * cfg.tilt[1];
    if (t - 1.0).abs() > 1e-6 || cfg.tilt[1] <= 0.0 {
        return bad("tilt must be a unit (cos, sin) pointing down");
    }
    Ok(())
}

/// Render `cfg` (deterministic for a given config).
pub fn render(cfg: &SynthConfig) -> Result<Rendered, SynthError> {
    validate(cfg)?;
    let _span = tracing::info_span!("synth_render", seed = cfg.seed).entered();
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let n = w * h;
    let k = cfg.intrinsics;
    let pose = Pose::new(cfg);
    // Projector 7.5 cm to the camera's right.
    let projector = add(pose.origin, mul(pose.x, 0.075));
    let light = norm([0.3, -0.5, 1.0]);

    // Geometry pass: per pixel the camera-frame z of the hit (0 = none), its surface and its
    // shaded colour.
    let mut z = vec![0f64; n];
    let mut surf = vec![usize::MAX; n];
    let mut shade = vec![[0f64; 3]; n];
    let mut drop_geom = vec![false; n];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let dc = [
                (u as f64 - k.cx as f64) / k.fx as f64,
                (v as f64 - k.cy as f64) / k.fy as f64,
                1.0,
            ];
            let d = pose.dir_to_world(dc);
            let Some(hit) = cast(cfg, pose.origin, d, true) else {
                continue;
            };
            let p = add(pose.origin, mul(d, hit.t));
            z[i] = hit.t; // camera-frame z, since dc has z = 1
            surf[i] = hit.surface;
            let base = match hit.surface {
                0 => [95.0, 92.0, 88.0],
                1 => {
                    // Wood-like stripes along X.
                    let g = (p[0] * 23.0 + p[1] * 3.0).fract().abs();
                    let g = if g > 0.5 { 1.0 - g } else { g };
                    [170.0 + 30.0 * g, 135.0 + 24.0 * g, 95.0 + 16.0 * g]
                }
                s => {
                    let c = cfg.objects[s - 2].color;
                    [c[0] as f64, c[1] as f64, c[2] as f64]
                }
            };
            let lambert = dot(hit.normal, light).max(0.0);
            shade[i] = mul(base, 0.45 + 0.55 * lambert);
            // Grazing incidence: the projected pattern is lost.
            let view = norm(d);
            if (-dot(view, hit.normal)) < 0.12 {
                drop_geom[i] = true;
            }
            // Projector shadow: is p visible from the projector?
            let to_p = sub(p, projector);
            if let Some(occ) = cast(cfg, projector, to_p, false) {
                if occ.t < 1.0 - 1e-6 {
                    drop_geom[i] = true;
                }
            }
            if hit.t > 3.5 {
                drop_geom[i] = true;
            }
        }
    }
    // Depth discontinuities: both sides of a jump > 2.5 cm are edge pixels.
    let mut edge = vec![false; n];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let mut e = false;
            if u + 1 < w && (z[i] - z[i + 1]).abs() > 0.025 {
                e = true;
                edge[i + 1] = true;
            }
            if v + 1 < h && (z[i] - z[i + w]).abs() > 0.025 {
                e = true;
                edge[i + w] = true;
            }
            if e {
                edge[i] = true;
            }
        }
    }
    let labels: Vec<u16> = (0..n)
        .map(|i| {
            if surf[i] == usize::MAX || drop_geom[i] {
                0
            } else {
                label_of(surf[i])
            }
        })
        .collect();

    // Per-frame noise.
    let mut depth_frames = Vec::with_capacity(cfg.frames);
    let mut color_frames = Vec::with_capacity(cfg.frames);
    for f in 0..cfg.frames {
        let mut rng =
            Xoshiro256PlusPlus::seed_from_u64(cfg.seed.wrapping_mul(1000).wrapping_add(f as u64));
        let mut depth = vec![0u16; n];
        let mut blob = vec![false; n];
        for _ in 0..12 {
            let (bu, bv) = (rng.gen_range(0..w) as i64, rng.gen_range(0..h) as i64);
            let r = rng.gen_range(1..4i64);
            for dv in -r..=r {
                for du in -r..=r {
                    let (uu, vv) = (bu + du, bv + dv);
                    if du * du + dv * dv <= r * r
                        && uu >= 0
                        && vv >= 0
                        && (uu as usize) < w
                        && (vv as usize) < h
                    {
                        blob[vv as usize * w + uu as usize] = true;
                    }
                }
            }
        }
        let mut color = vec![0u8; 3 * n];
        for i in 0..n {
            // Draw the same number of random values for every pixel, so one pixel's fate does
            // not shift the others' noise.
            let g = gauss(&mut rng);
            let r_drop = rng.gen::<f64>();
            let r_edge = rng.gen::<f64>();
            let g_col = gauss(&mut rng);
            let s = shade[i];
            for c in 0..3 {
                color[3 * i + c] = (s[c] + 1.5 * g_col).round().clamp(0.0, 255.0) as u8;
            }
            if surf[i] == usize::MAX || drop_geom[i] || blob[i] || r_drop < 0.003 {
                continue;
            }
            if edge[i] && r_edge < 0.4 {
                continue;
            }
            let zt = z[i];
            let sigma = 0.0012 + 0.0019 * (zt - 0.4) * (zt - 0.4);
            let zn = zt + sigma * g;
            if zn <= 0.0 {
                continue;
            }
            // Disparity quantisation: 1/8 px of b·f = 0.075 m · 580 px.
            let bf8 = 8.0 * 0.075 * 580.0;
            let disp = (bf8 / zn).round();
            if disp < 1.0 {
                continue;
            }
            let zq = bf8 / disp;
            let mm = (zq * 1000.0).round();
            if (1.0..=65535.0).contains(&mm) {
                depth[i] = mm as u16;
            }
        }
        depth_frames.push(depth);
        color_frames.push(color);
    }

    // Truth.
    let mut objects = Vec::new();
    for (oi, obj) in cfg.objects.iter().enumerate() {
        let e = obj.extents();
        let hgt = obj.height();
        let centroid = pose.to_cam(obj.point_to_table([0.0, 0.0, hgt / 2.0]));
        // Bounding box from the corners of the local box (cylinders: their square prism,
        // which bounds them; fine for a box test).
        let mut bmin = [f64::INFINITY; 3];
        let mut bmax = [f64::NEG_INFINITY; 3];
        for &sx in &[-0.5, 0.5] {
            for &sy in &[-0.5, 0.5] {
                for &sz in &[0.0, 1.0] {
                    let wp = obj.point_to_table([sx * e[0], sy * e[1], sz * hgt]);
                    let cp = pose.to_cam(wp);
                    for a in 0..3 {
                        bmin[a] = bmin[a].min(cp[a]);
                        bmax[a] = bmax[a].max(cp[a]);
                    }
                }
            }
        }
        let lab = label_of(2 + oi);
        let mut px = 0usize;
        let mut pb = [u32::MAX, u32::MAX, 0, 0];
        let mut vsum = [0f64; 3];
        for (i, &l) in labels.iter().enumerate() {
            if l == lab {
                px += 1;
                let (uf, vf) = ((i % w) as f64, (i / w) as f64);
                vsum[0] += (uf - k.cx as f64) / k.fx as f64 * z[i];
                vsum[1] += (vf - k.cy as f64) / k.fy as f64 * z[i];
                vsum[2] += z[i];
                let (u, v) = ((i % w) as u32, (i / w) as u32);
                pb[0] = pb[0].min(u);
                pb[1] = pb[1].min(v);
                pb[2] = pb[2].max(u);
                pb[3] = pb[3].max(v);
            }
        }
        objects.push(ObjectTruth {
            name: obj.name.clone(),
            shape: obj.shape,
            label: lab,
            centroid,
            visible_centroid: if px == 0 {
                centroid
            } else {
                mul(vsum, 1.0 / px as f64)
            },
            extents: e,
            bbox_min: bmin,
            bbox_max: bmax,
            color: obj.color,
            pixels: px,
            pixel_bbox: if px == 0 { [0; 4] } else { pb },
        });
    }
    let up = [0.0, 0.0, 1.0];
    let table_normal = [dot(pose.x, up), dot(pose.y, up), dot(pose.z, up)];
    let truth = Truth {
        seed: cfg.seed,
        frames: cfg.frames,
        width: cfg.width,
        height: cfg.height,
        intrinsics: cfg.intrinsics,
        table_normal,
        table_d: cfg.camera_height,
        table_plane: [
            table_normal[0],
            table_normal[1],
            table_normal[2],
            cfg.camera_height,
        ],
        camera_height: cfg.camera_height,
        objects,
    };
    Ok(Rendered {
        depth: depth_frames,
        color: color_frames,
        labels,
        truth,
    })
}

/// Files written by [`write_fixture`].
#[derive(Debug, Clone)]
pub struct FixtureFiles {
    pub recording: PathBuf,
    pub truth: PathBuf,
    pub labels: PathBuf,
}

/// The recording header for a synthetic scene (creation time 0: reproducible).
pub fn header(cfg: &SynthConfig) -> RecordingHeader {
    RecordingHeader {
        device: "synthetic tabletop (xtiond synth)".into(),
        depth_width: cfg.width,
        depth_height: cfg.height,
        color_width: cfg.width,
        color_height: cfg.height,
        intrinsics: cfg.intrinsics,
        fps: cfg.fps,
        flags: flags::REGISTERED | flags::HAS_COLOR,
        created: CreationInfo {
            by: "xtiond gen-fixture".into(),
            unix_time_s: 0,
            source: format!("synth seed {}", cfg.seed),
        },
    }
}

/// Render `cfg` and write `<dir>/<stem>.xrec`, `<stem>.truth.json` and `<stem>.labels`.
pub fn write_fixture(
    dir: &Path,
    stem: &str,
    cfg: &SynthConfig,
) -> Result<FixtureFiles, SynthError> {
    let r = render(cfg)?;
    std::fs::create_dir_all(dir).map_err(|source| SynthError::Io {
        file: dir.display().to_string(),
        source,
    })?;
    let files = FixtureFiles {
        recording: dir.join(format!("{stem}.xrec")),
        truth: dir.join(format!("{stem}.truth.json")),
        labels: dir.join(format!("{stem}.labels")),
    };
    let hd = header(cfg);
    let mut wr = RecordingWriter::create(&files.recording, &hd)?;
    wr.set_compression_level(9);
    let period = 1e6 / cfg.fps as f64;
    for f in 0..cfg.frames {
        wr.write_parts(
            f as u64,
            (f as f64 * period).round() as u64,
            hd.flags,
            &r.depth[f],
            Some(&r.color[f]),
        )?;
    }
    wr.finish()?;
    let mut lw = crate::formats::import::LabelWriter::create(&files.labels, cfg.width, cfg.height)?;
    let l32: Vec<u32> = r.labels.iter().map(|&l| l as u32).collect();
    for f in 0..cfg.frames {
        lw.write(f as u64, &l32)?;
    }
    lw.finish()?;
    let json = serde_json::to_string_pretty(&r.truth).map_err(|source| SynthError::Json {
        file: files.truth.display().to_string(),
        source,
    })?;
    std::fs::write(&files.truth, json + "\n").map_err(|source| SynthError::Io {
        file: files.truth.display().to_string(),
        source,
    })?;
    Ok(files)
}

/// Offsets (table X, Y; metres) of the placements [`write_single_object`] cycles through.
pub const SINGLE_PLACEMENTS: [[f64; 2]; 3] = [[0.0, 0.0], [0.07, 0.03], [-0.06, 0.06]];

/// A recording of one object of `cfg` alone on the table, `poses` frames: frame i shows it
/// turned by i·360°/poses about the table normal (a turntable), at its place in `cfg` moved by
/// [`SINGLE_PLACEMENTS`]`[i % 3]` (so a training set made from it has several placements).
/// Written as `<dir>/<name>.xrec`; each frame has its own sensor noise.
pub fn write_single_object(
    cfg: &SynthConfig,
    name: &str,
    poses: u32,
    dir: &Path,
) -> Result<PathBuf, SynthError> {
    let Some(base) = cfg.objects.iter().find(|o| o.name == name) else {
        return Err(SynthError::Param(format!(
            "no object `{name}` in the scene (it has: {})",
            cfg.objects
                .iter()
                .map(|o| o.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    if poses == 0 || poses > 1000 {
        return Err(SynthError::Param(format!(
            "poses must be in 1..=1000, got {poses}"
        )));
    }
    std::fs::create_dir_all(dir).map_err(|source| SynthError::Io {
        file: dir.display().to_string(),
        source,
    })?;
    let path = dir.join(format!("{name}.xrec"));
    let hd = header(cfg);
    let mut wr = RecordingWriter::create(&path, &hd)?;
    let period = 1e6 / cfg.fps as f64;
    let (c0, s0) = (base.yaw[0], base.yaw[1]);
    for i in 0..poses {
        let mut sc = cfg.clone();
        sc.frames = 1;
        sc.seed = cfg.seed.wrapping_add(0x51_0000 + i as u64);
        let a = std::f64::consts::TAU * i as f64 / poses as f64;
        let (c, s) = (a.cos(), a.sin());
        let d = SINGLE_PLACEMENTS[i as usize % SINGLE_PLACEMENTS.len()];
        let mut o = base.clone();
        o.yaw = [c0 * c - s0 * s, s0 * c + c0 * s];
        o.at = [base.at[0] + d[0], base.at[1] + d[1]];
        sc.objects = vec![o];
        let r = render(&sc)?;
        wr.write_parts(
            i as u64,
            (i as f64 * period).round() as u64,
            hd.flags,
            &r.depth[0],
            Some(&r.color[0]),
        )?;
    }
    wr.finish()?;
    Ok(path)
}

/// Read a `*.truth.json` file.
pub fn read_truth(path: &Path) -> Result<Truth, SynthError> {
    let text = std::fs::read_to_string(path).map_err(|source| SynthError::Io {
        file: path.display().to_string(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| SynthError::Json {
        file: path.display().to_string(),
        source,
    })
}

/// Voxel leaf (m) of the clouds [`write_training_set`] writes: the atwork training clouds' leaf.
pub const TRAINING_LEAF: f32 = 0.0025;

/// Render `scenes` variants of `cfg` with the objects moved and turned at random (kept apart
/// from each other on the visible table), segment each frame with the default pipeline and
/// write every cluster that is at least 90 % one object as `dir/<object name>/<n>.pcd` (its
/// classification cloud, `classify::cloud::from_frame` at [`TRAINING_LEAF`]): a
/// labelled training set in the layout `xtiond train` reads (the demo model is trained on it).
/// Returns the number of clouds written per object.
pub fn write_training_set(
    cfg: &SynthConfig,
    scenes: u32,
    dir: &Path,
) -> Result<Vec<(String, u32)>, SynthError> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x07EA_15E7);
    let mut seg = crate::pipeline::Segmenter::new(&crate::config::SegmentConfig::default())
        .map_err(|e| SynthError::Param(format!("segmenter: {e}")))?;
    seg.set_label_image(true);
    let mut frame = xtiond_client::frame::RawFrame::boxed_zeroed();
    let mut counts: Vec<(String, u32)> = cfg.objects.iter().map(|o| (o.name.clone(), 0)).collect();
    for o in &cfg.objects {
        let d = dir.join(&o.name);
        std::fs::create_dir_all(&d).map_err(|source| SynthError::Io {
            file: d.display().to_string(),
            source,
        })?;
    }
    for k in 0..scenes {
        let mut sc = cfg.clone();
        sc.seed = cfg.seed.wrapping_add(1 + k as u64);
        sc.frames = 1;
        let mut placed: Vec<([f64; 2], f64)> = Vec::new();
        for o in &mut sc.objects {
            let e = o.extents();
            let r = 0.5 * (e[0] * e[0] + e[1] * e[1]).sqrt();
            for _ in 0..500 {
                let at = [rng.gen_range(-0.25..0.25), rng.gen_range(0.3..0.65)];
                if placed.iter().all(|(p, pr)| {
                    ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2)).sqrt() > r + pr + 0.05
                }) {
                    o.at = at;
                    break;
                }
            }
            let a: f64 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            o.yaw = [a.cos(), a.sin()];
            placed.push((o.at, r));
        }
        let r = render(&sc)?;
        let h = &mut frame.header;
        (h.depth_width, h.depth_height, h.color_width, h.color_height) =
            (sc.width, sc.height, sc.width, sc.height);
        h.intrinsics = sc.intrinsics;
        h.flags = xtiond_client::frame::flags::REGISTERED | xtiond_client::frame::flags::HAS_COLOR;
        frame.depth_mut().copy_from_slice(&r.depth[0]);
        frame.color_mut().copy_from_slice(&r.color[0]);
        let Ok(out) = seg.segment_frame(&frame) else {
            continue;
        };
        let Some((_, _, ids)) = &out.label_image else {
            continue;
        };
        for c in &out.clusters {
            let mut votes = std::collections::HashMap::<u16, u32>::new();
            let mut total = 0u32;
            for (px, id) in ids.iter().enumerate() {
                if *id as u32 == c.id {
                    *votes.entry(r.labels[px]).or_default() += 1;
                    total += 1;
                }
            }
            let Some((&label, &n)) = votes
                .iter()
                .filter(|(l, _)| **l != 0)
                .max_by_key(|(_, n)| **n)
            else {
                continue;
            };
            if (n as f64) < 0.9 * total as f64 {
                continue;
            }
            let Some(oi) = r.truth.objects.iter().position(|o| o.label == label) else {
                continue;
            };
            // Exactly the cloud the daemon classifies (its classification cloud at the
            // atwork training clouds' 2.5 mm leaf, lattice aligned with the table).
            let up = out.plane.map(|p| [p[0], p[1], p[2]]);
            let Ok(cloud) =
                crate::classify::cloud::from_frame(&frame, &c.indices, TRAINING_LEAF, up)
            else {
                continue;
            };
            let entry = &mut counts[oi];
            let path = dir.join(&entry.0).join(format!("{}.pcd", entry.1));
            std::fs::write(
                &path,
                crate::formats::pcd::to_bytes(&cloud, crate::formats::pcd::DataKind::Binary),
            )
            .map_err(|source| SynthError::Io {
                file: path.display().to_string(),
                source,
            })?;
            entry.1 += 1;
        }
    }
    Ok(counts)
}

#[cfg(test)]
mod training_set_tests {
    use super::*;

    #[test]
    fn training_set_has_clouds_of_every_object() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = SynthConfig::default();
        let counts = write_training_set(&cfg, 3, dir.path()).unwrap();
        assert_eq!(counts.len(), cfg.objects.len());
        for (name, n) in &counts {
            assert!(*n >= 2, "{name}: {n} clouds from 3 scenes");
            let first = crate::formats::pcd::read(dir.path().join(name).join("0.pcd")).unwrap();
            assert!(first.len() > 30, "{name}: {} points", first.len());
        }
    }
}
