//! The ray caster: the camera pose and each ray's nearest hit with the table, the floor and
//! the objects.

use super::scene::{Object, Shape, SynthConfig};
use super::v3::{add, dot, mul, sub, V3};

/// The camera pose: origin and axes (x right, y down, z forward) in table coordinates.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pose {
    pub(super) origin: V3,
    pub(super) x: V3,
    pub(super) y: V3,
    pub(super) z: V3,
}

impl Pose {
    pub(super) fn new(cfg: &SynthConfig) -> Pose {
        let [c, s] = cfg.tilt;
        Pose {
            origin: [0.0, 0.0, cfg.camera_height],
            x: [1.0, 0.0, 0.0],
            y: [0.0, -s, -c],
            z: [0.0, c, -s],
        }
    }
    /// Table coordinates → camera frame.
    pub(super) fn to_cam(self, p: V3) -> V3 {
        let d = sub(p, self.origin);
        [dot(self.x, d), dot(self.y, d), dot(self.z, d)]
    }
    /// A camera-frame direction → table coordinates.
    pub(super) fn dir_to_world(&self, d: V3) -> V3 {
        add(add(mul(self.x, d[0]), mul(self.y, d[1])), mul(self.z, d[2]))
    }
}

/// Surface ids: 0 floor, 1 table, 2 + i object i.
#[derive(Debug, Clone, Copy)]
pub(super) struct Hit {
    pub(super) t: f64,
    pub(super) surface: usize,
    pub(super) normal: V3,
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
        Shape::Cylinder { radius, .. }
        | Shape::Ring { outer: radius, .. }
        | Shape::Cup { outer: radius, .. } => {
            let inner = match obj.shape {
                Shape::Ring { inner, .. } | Shape::Cup { inner, .. } => inner,
                _ => 0.0,
            };
            // a cup's inside ends at its floor, one wall thickness above its bottom
            let floor = match obj.shape {
                Shape::Cup { outer, inner, .. } => outer - inner,
                _ => 0.0,
            };
            let a = ld[0] * ld[0] + ld[1] * ld[1];
            let b = 2.0 * (lo[0] * ld[0] + lo[1] * ld[1]);
            let cc = lo[0] * lo[0] + lo[1] * lo[1];
            let side = |r: f64, enter: bool, z0: f64| -> Option<(f64, V3)> {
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
                if t > EPS && p[2] >= z0 && p[2] <= h {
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
            if let Some((t, n)) = side(radius, true, 0.0) {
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
                if let Some((t, n)) = side(inner, false, floor) {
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
            // a cup's floor, seen through its opening
            if floor > 0.0 && ld[2].abs() > 1e-15 {
                let t = (floor - lo[2]) / ld[2];
                let p = add(lo, mul(ld, t));
                if p[0] * p[0] + p[1] * p[1] <= inner * inner {
                    nearer(
                        &mut best,
                        Hit {
                            t,
                            surface: id,
                            normal: to_world([0.0, 0.0, 1.0]),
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
                            // the top's normal turns with a leaning object (exactly +Z
                            // for an upright one)
                            normal: to_world([0.0, 0.0, 1.0]),
                        },
                    );
                }
            }
        }
    }
    best
}

/// Nearest hit of the ray `o + t d` (t > 0) with the scene; `with_floor` includes the floor.
pub(super) fn cast(cfg: &SynthConfig, o: V3, d: V3, with_floor: bool) -> Option<Hit> {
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
