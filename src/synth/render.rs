//! Rendering a scene: Kinect-like depth and colour per frame, the label image and the ground
//! truth.

use super::raycast::{cast, Pose};
use super::scene::{Shape, SynthConfig};
use super::v3::{add, dot, mul, norm, sub};
use super::SynthError;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use xtiond_client::frame::Intrinsics;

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

/// Label of surface `s` (mOSD convention): 0 floor, 1 table, 20, 30, ... the objects, a
/// part taking its object's label.
fn label_of(cfg: &SynthConfig, s: usize) -> u16 {
    match s {
        0 => 0,
        1 => 1,
        k => match cfg.objects.get(k - 2).and_then(|o| o.part_of) {
            Some(whole) => ((whole + 2) * 10) as u16,
            None => (k * 10) as u16,
        },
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
    for (i, o) in cfg.objects.iter().enumerate() {
        if let Some(w) = o.part_of {
            if w >= i || cfg.objects[w].part_of.is_some() {
                return Err(SynthError::Param(format!(
                    "object `{}` is a part of object {w}, which must be an earlier whole object",
                    o.name
                )));
            }
        }
    }
    if cfg.objects.len() > 6000 {
        return bad("at most 6000 objects (labels are 16-bit)");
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
                label_of(cfg, surf[i])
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
        if obj.part_of.is_some() {
            continue; // drawn with its object's label
        }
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
        let lab = label_of(cfg, 2 + oi);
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
