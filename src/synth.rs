//! Synthetic tabletop scenes: a seeded ray-cast renderer of a table with a few objects, seen by
//! a VGA depth camera, with Kinect-like depth noise (σ growing with z², quantised to mm), holes
//! (random dropouts and missing depth at object edges, like a real structured-light sensor's
//! shadows) and shaded colour. It makes `fixtures/table.xrec` and its ground truth
//! (`xtiond gen-fixture`), so the demo and the tests run on machines without `../shared`.

use crate::frame::{flags, Intrinsics};
use crate::recording::{CreationInfo, RecordingError, RecordingHeader, RecordingWriter};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;
use std::path::Path;

/// An object standing on the table (world frame: table plane z = 0, z up, metres).
#[derive(Debug, Clone, Serialize)]
pub struct SceneObject {
    pub name: String,
    /// "box" or "cylinder".
    pub shape: String,
    /// Centre of the footprint on the table (x, y).
    pub at: [f32; 2],
    /// Box: length, width, height; cylinder: diameter, diameter, height.
    pub size: [f32; 3],
    /// Rotation about the vertical axis, radians (boxes).
    pub yaw: f32,
    pub color: [u8; 3],
}

/// A scene: camera pose, table, objects.
#[derive(Debug, Clone, Serialize)]
pub struct Scene {
    /// Camera height above the table, m.
    pub camera_height: f32,
    /// Downward pitch of the optical axis below horizontal, radians.
    pub camera_pitch: f32,
    /// Table half-extent in x, and its y range (world), m.
    pub table_half_width: f32,
    pub table_y: [f32; 2],
    pub table_color: [u8; 3],
    pub objects: Vec<SceneObject>,
}

impl Scene {
    /// The bundled fixture: four objects standing apart on a table, seen from 0.6 m above.
    pub fn table() -> Scene {
        let o =
            |name: &str, shape: &str, at: [f32; 2], size: [f32; 3], yaw: f32, color: [u8; 3]| {
                SceneObject {
                    name: name.into(),
                    shape: shape.into(),
                    at,
                    size,
                    yaw,
                    color,
                }
            };
        Scene {
            camera_height: 0.6,
            camera_pitch: 50f32.to_radians(),
            table_half_width: 0.6,
            table_y: [0.05, 1.4],
            table_color: [150, 130, 110],
            objects: vec![
                o(
                    "red_box",
                    "box",
                    [-0.16, 0.50],
                    [0.08, 0.06, 0.10],
                    0.3,
                    [200, 40, 35],
                ),
                o(
                    "blue_cylinder",
                    "cylinder",
                    [0.0, 0.58],
                    [0.07, 0.07, 0.12],
                    0.0,
                    [40, 70, 200],
                ),
                o(
                    "green_profile",
                    "box",
                    [0.16, 0.48],
                    [0.16, 0.04, 0.04],
                    -0.5,
                    [40, 160, 60],
                ),
                o(
                    "yellow_cylinder",
                    "cylinder",
                    [0.02, 0.40],
                    [0.05, 0.05, 0.08],
                    0.0,
                    [220, 200, 40],
                ),
            ],
        }
    }
}

/// Camera pose: position and axes (x right, y down, z forward) in world coordinates.
struct Camera {
    c: [f32; 3],
    r: [f32; 3],
    d: [f32; 3],
    f: [f32; 3],
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Camera {
    fn new(s: &Scene) -> Camera {
        let (sp, cp) = s.camera_pitch.sin_cos();
        Camera {
            c: [0.0, 0.0, s.camera_height],
            r: [1.0, 0.0, 0.0],
            d: [0.0, -sp, -cp],
            f: [0.0, cp, -sp],
        }
    }
    fn to_cam(&self, p: [f32; 3]) -> [f32; 3] {
        let v = [p[0] - self.c[0], p[1] - self.c[1], p[2] - self.c[2]];
        [dot(v, self.r), dot(v, self.d), dot(v, self.f)]
    }
}

/// One ray hit: distance along the (unnormalised, z_cam = 1) ray, object index (None = table),
/// world normal.
struct Hit {
    t: f32,
    obj: Option<usize>,
    n: [f32; 3],
}

fn hit_object(o: &SceneObject, origin: [f32; 3], dir: [f32; 3]) -> Option<(f32, [f32; 3])> {
    match o.shape.as_str() {
        "box" => {
            // Into the box frame (yaw about z, centred on the footprint).
            let (s, c) = o.yaw.sin_cos();
            let to_local = |v: [f32; 3]| [c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]];
            let lo = to_local([origin[0] - o.at[0], origin[1] - o.at[1], origin[2]]);
            let ld = to_local(dir);
            let half = [o.size[0] / 2.0, o.size[1] / 2.0];
            let (bmin, bmax) = ([-half[0], -half[1], 0.0], [half[0], half[1], o.size[2]]);
            let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
            let mut axis = 0;
            for i in 0..3 {
                if ld[i].abs() < 1e-9 {
                    if lo[i] < bmin[i] || lo[i] > bmax[i] {
                        return None;
                    }
                    continue;
                }
                let (mut a, mut b) = ((bmin[i] - lo[i]) / ld[i], (bmax[i] - lo[i]) / ld[i]);
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                }
                if a > t0 {
                    t0 = a;
                    axis = i;
                }
                t1 = t1.min(b);
                if t0 > t1 {
                    return None;
                }
            }
            let mut ln = [0.0; 3];
            ln[axis] = -ld[axis].signum();
            // Back to world.
            let n = [c * ln[0] - s * ln[1], s * ln[0] + c * ln[1], ln[2]];
            Some((t0, n))
        }
        _ => {
            let r = o.size[0] / 2.0;
            let (ox, oy) = (origin[0] - o.at[0], origin[1] - o.at[1]);
            let mut best: Option<(f32, [f32; 3])> = None;
            // Side.
            let a = dir[0] * dir[0] + dir[1] * dir[1];
            let b = 2.0 * (ox * dir[0] + oy * dir[1]);
            let cc = ox * ox + oy * oy - r * r;
            let disc = b * b - 4.0 * a * cc;
            if a > 1e-12 && disc >= 0.0 {
                let t = (-b - disc.sqrt()) / (2.0 * a);
                let z = origin[2] + t * dir[2];
                if t > 0.0 && (0.0..=o.size[2]).contains(&z) {
                    let (px, py) = (ox + t * dir[0], oy + t * dir[1]);
                    best = Some((t, [px / r, py / r, 0.0]));
                }
            }
            // Top cap.
            if dir[2].abs() > 1e-9 {
                let t = (o.size[2] - origin[2]) / dir[2];
                let (px, py) = (ox + t * dir[0], oy + t * dir[1]);
                if t > 0.0 && px * px + py * py <= r * r && best.is_none_or(|(bt, _)| t < bt) {
                    best = Some((t, [0.0, 0.0, 1.0]));
                }
            }
            best
        }
    }
}

fn cast(s: &Scene, cam: &Camera, dir: [f32; 3]) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    if dir[2] < -1e-6 {
        let t = -cam.c[2] / dir[2];
        let (x, y) = (cam.c[0] + t * dir[0], cam.c[1] + t * dir[1]);
        if x.abs() <= s.table_half_width && y >= s.table_y[0] && y <= s.table_y[1] {
            best = Some(Hit {
                t,
                obj: None,
                n: [0.0, 0.0, 1.0],
            });
        }
    }
    for (i, o) in s.objects.iter().enumerate() {
        if let Some((t, n)) = hit_object(o, cam.c, dir) {
            if best.as_ref().is_none_or(|b| t < b.t) {
                best = Some(Hit { t, obj: Some(i), n });
            }
        }
    }
    best
}

/// One rendered frame: depth (mm), colour (RGB888) and per-pixel object id (0 = table or
/// nothing, i+1 = object i) before noise and holes.
pub struct Rendered {
    pub depth: Vec<u16>,
    pub color: Vec<u8>,
    pub object_id: Vec<u8>,
}

/// Nominal VGA intrinsics of the synthetic camera.
pub fn intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
    }
}

/// Render `scene` with noise and holes drawn from `rng`.
pub fn render(scene: &Scene, rng: &mut impl Rng) -> Rendered {
    let (w, h) = (640usize, 480usize);
    let k = intrinsics();
    let cam = Camera::new(scene);
    let light = {
        let l = [0.3f32, -0.4, 0.87];
        let n = dot(l, l).sqrt();
        [l[0] / n, l[1] / n, l[2] / n]
    };
    let mut z = vec![0f32; w * h];
    let mut out = Rendered {
        depth: vec![0; w * h],
        color: vec![0; w * h * 3],
        object_id: vec![0; w * h],
    };
    for v in 0..h {
        for u in 0..w {
            let (a, b) = ((u as f32 - k.cx) / k.fx, (v as f32 - k.cy) / k.fy);
            let dir = [
                cam.f[0] + a * cam.r[0] + b * cam.d[0],
                cam.f[1] + a * cam.r[1] + b * cam.d[1],
                cam.f[2] + a * cam.r[2] + b * cam.d[2],
            ];
            let i = v * w + u;
            let Some(hit) = cast(scene, &cam, dir) else {
                continue;
            };
            // The ray has z_cam = 1 per unit t, so t is the depth.
            z[i] = hit.t;
            let base = match hit.obj {
                Some(o) => scene.objects[o].color,
                None => scene.table_color,
            };
            out.object_id[i] = hit.obj.map_or(0, |o| o as u8 + 1);
            let shade = 0.45 + 0.55 * dot(hit.n, light).abs();
            for c in 0..3 {
                let noise: f32 = rng.gen_range(-1.5..1.5);
                out.color[i * 3 + c] = (base[c] as f32 * shade + noise).clamp(0.0, 255.0) as u8;
            }
        }
    }
    for i in 0..w * h {
        let zi = z[i];
        if zi <= 0.0 {
            continue;
        }
        // Holes: random dropouts, and missing depth at depth discontinuities (edge shadows).
        let (u, v) = (i % w, i / w);
        let edge = [(1isize, 0isize), (-1, 0), (0, 1), (0, -1)]
            .iter()
            .any(|&(du, dv)| {
                let (nu, nv) = (u as isize + du, v as isize + dv);
                if nu < 0 || nv < 0 || nu >= w as isize || nv >= h as isize {
                    return false;
                }
                let zn = z[nv as usize * w + nu as usize];
                zn > 0.0 && (zn - zi).abs() > 0.03
            });
        if rng.gen_bool(0.015) || (edge && rng.gen_bool(0.5)) {
            continue;
        }
        // Kinect-like axial noise.
        let sigma = 0.0012 + 0.0019 * (zi - 0.4) * (zi - 0.4);
        let g: f32 = {
            let (u1, u2): (f32, f32) = (rng.gen_range(1e-7..1.0), rng.gen_range(0.0..1.0));
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f32::consts::PI * u2).cos()
        };
        let mm = ((zi + sigma * g) * 1000.0).round();
        if (1.0..65535.0).contains(&mm) {
            out.depth[i] = mm as u16;
        }
    }
    out
}

/// Ground truth for one object, in the camera frame.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectTruth {
    pub name: String,
    pub shape: String,
    /// Mean of the object's visible points (noise-free), m, camera frame.
    pub visible_centroid: [f32; 3],
    /// Geometric centre, m, camera frame.
    pub center: [f32; 3],
    pub size: [f32; 3],
    pub yaw: f32,
    pub color: [u8; 3],
    /// Pixels showing the object in frame 0 (before holes).
    pub pixels: u32,
}

/// What `gen-fixture` writes beside the recording.
#[derive(Debug, Clone, Serialize)]
pub struct Truth {
    pub seed: u64,
    pub frames: u32,
    pub intrinsics: Intrinsics,
    /// Table plane in the camera frame, a·x + b·y + c·z + d = 0, normal towards the camera.
    pub table_plane: [f32; 4],
    pub objects: Vec<ObjectTruth>,
    pub scene: Scene,
}

/// Errors writing a fixture.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("writing {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// Render `frames` frames of `scene` with `seed` into `rec` (an .xrec) and return the truth.
pub fn write_fixture(
    scene: &Scene,
    seed: u64,
    frames: u32,
    rec: &Path,
) -> Result<Truth, SynthError> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut header = RecordingHeader::vga("synthetic table (xtiond gen-fixture)", intrinsics());
    header.flags = flags::REGISTERED | flags::HAS_COLOR;
    header.created = CreationInfo {
        by: format!("xtiond {} gen-fixture", env!("CARGO_PKG_VERSION")),
        unix_time_s: 0,
        source: format!("synth::Scene::table seed {seed}"),
    };
    let mut w = RecordingWriter::create(rec, &header)?;
    let mut first: Option<Rendered> = None;
    for i in 0..frames {
        let r = render(scene, &mut rng);
        w.write_parts(
            i as u64,
            i as u64 * 33_333,
            header.flags,
            &r.depth,
            Some(&r.color),
        )?;
        if first.is_none() {
            first = Some(r);
        }
    }
    w.finish()?;
    let cam = Camera::new(scene);
    let k = intrinsics();
    let first = first.unwrap_or(Rendered {
        depth: vec![],
        color: vec![],
        object_id: vec![],
    });
    let mut objects = Vec::new();
    for (oi, o) in scene.objects.iter().enumerate() {
        // Visible centroid from a noise-free re-cast of the object's pixels.
        let (mut sum, mut n) = ([0f64; 3], 0u32);
        for (i, id) in first.object_id.iter().enumerate() {
            if *id as usize != oi + 1 {
                continue;
            }
            let (u, v) = ((i % 640) as f32, (i / 640) as f32);
            let (a, b) = ((u - k.cx) / k.fx, (v - k.cy) / k.fy);
            let dir = [
                cam.f[0] + a * cam.r[0] + b * cam.d[0],
                cam.f[1] + a * cam.r[1] + b * cam.d[1],
                cam.f[2] + a * cam.r[2] + b * cam.d[2],
            ];
            if let Some(hit) = cast(scene, &cam, dir) {
                let p = [a * hit.t, b * hit.t, hit.t];
                for c in 0..3 {
                    sum[c] += p[c] as f64;
                }
                n += 1;
            }
        }
        let vc = if n > 0 {
            [
                (sum[0] / n as f64) as f32,
                (sum[1] / n as f64) as f32,
                (sum[2] / n as f64) as f32,
            ]
        } else {
            [f32::NAN; 3]
        };
        objects.push(ObjectTruth {
            name: o.name.clone(),
            shape: o.shape.clone(),
            visible_centroid: vc,
            center: cam.to_cam([o.at[0], o.at[1], o.size[2] / 2.0]),
            size: o.size,
            yaw: o.yaw,
            color: o.color,
            pixels: n,
        });
    }
    // Table plane: world z = 0 → camera frame. Normal (0,0,1) in camera coordinates.
    let nc = [
        dot([0.0, 0.0, 1.0], cam.r),
        dot([0.0, 0.0, 1.0], cam.d),
        dot([0.0, 0.0, 1.0], cam.f),
    ];
    let p0 = cam.to_cam([0.0, 0.5, 0.0]);
    let d = -dot(nc, p0);
    Ok(Truth {
        seed,
        frames,
        intrinsics: k,
        table_plane: [nc[0], nc[1], nc[2], d],
        objects,
        scene: scene.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_object_is_visible_and_inside_the_default_crop_box() {
        let dir = tempfile::tempdir().unwrap();
        let t = write_fixture(&Scene::table(), 7, 1, &dir.path().join("t.xrec")).unwrap();
        let cfg = crate::config::SegmentConfig::default();
        assert_eq!(t.objects.len(), 4);
        for o in &t.objects {
            assert!(o.pixels > 500, "{} shows only {} pixels", o.name, o.pixels);
            for i in 0..3 {
                assert!(
                    o.visible_centroid[i] > cfg.crop_min[i]
                        && o.visible_centroid[i] < cfg.crop_max[i],
                    "{} outside the crop box: {:?}",
                    o.name,
                    o.visible_centroid
                );
            }
        }
        // The table normal points towards the camera (negative z component in the camera frame
        // means it faces the camera when the camera looks down at it).
        assert!(
            t.table_plane[2] < 0.0 && t.table_plane[3] > 0.0,
            "{:?}",
            t.table_plane
        );
    }

    #[test]
    fn committed_fixture_regenerates_bit_identically() {
        let dir = tempfile::tempdir().unwrap();
        let fresh = dir.path().join("table.xrec");
        let truth = write_fixture(&Scene::table(), 20261213, 6, &fresh).unwrap();
        let committed = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/table.xrec");
        assert!(
            std::fs::read(committed).unwrap() == std::fs::read(&fresh).unwrap(),
            "fixtures/table.xrec is stale: run `xtiond gen-fixture`"
        );
        let committed_truth = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/fixtures/table.truth.json"
        ))
        .unwrap();
        assert_eq!(
            committed_truth,
            serde_json::to_string_pretty(&truth).unwrap() + "\n"
        );
    }

    #[test]
    fn noise_and_holes_are_realistic() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let r = render(&Scene::table(), &mut rng);
        let valid = r.depth.iter().filter(|&&d| d > 0).count();
        let frac = valid as f64 / r.depth.len() as f64;
        assert!(frac > 0.5 && frac < 0.99, "valid fraction {frac}");
        // Two renders differ (independent noise) but only by millimetres.
        let r2 = render(&Scene::table(), &mut rng);
        let mut diffs = Vec::new();
        for (a, b) in r.depth.iter().zip(&r2.depth) {
            if *a > 0 && *b > 0 {
                diffs.push((*a as i32 - *b as i32).abs());
            }
        }
        let changed = diffs.iter().filter(|&&d| d > 0).count() as f64 / diffs.len() as f64;
        let big = diffs.iter().filter(|&&d| d > 30).count() as f64 / diffs.len() as f64;
        assert!(changed > 0.3, "noise too small: {changed}");
        assert!(big < 0.01, "noise too large: {big}");
    }
}
