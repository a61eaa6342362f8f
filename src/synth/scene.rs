//! What a synthetic scene holds: objects ([`Shape`], [`Object`]) on a table seen by a camera
//! ([`SynthConfig`]), and the named scenes.

use super::v3::V3;
use super::SynthError;
use serde::{Deserialize, Serialize};
use xtiond_client::frame::Intrinsics;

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
    /// An open cup (a mug, a jar without its lid, a deep bowl): outer and inner radius,
    /// height; its floor is as thick as its wall.
    Cup { outer: f64, inner: f64, height: f64 },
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
    /// A part of another object (its index in [`SynthConfig::objects`], which must come
    /// first): a jar's lid, a mug's handle, the second colour of a two-tone box. A part is
    /// drawn with that object's label and has no truth entry of its own.
    pub part_of: Option<usize>,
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
            part_of: None,
        }
    }

    /// This object as a part of object `whole` (an index into the scene's objects).
    pub fn part_of(self, whole: usize) -> Self {
        Object {
            part_of: Some(whole),
            ..self
        }
    }

    /// This object standing on `below` (its bottom at the top of `below`).
    pub fn on(self, below: &Object) -> Self {
        Object {
            base: below.base + below.height(),
            ..self
        }
    }

    /// This object leaning by `lean` (cos, sin) about its own x axis, raised so that the edge
    /// of its bottom it tips over stays on the table.
    pub fn leaning(self, lean: [f64; 2]) -> Self {
        Object {
            base: self.base + self.extents()[1] / 2.0 * lean[1],
            lean,
            ..self
        }
    }

    /// Table coordinates → the object's own frame (x, y across its footprint, z up from its
    /// bottom).
    pub(super) fn to_local(&self, p: V3) -> V3 {
        let [c, s] = self.yaw;
        let (x, y, z) = (p[0] - self.at[0], p[1] - self.at[1], p[2] - self.base);
        let (x, y) = (c * x + s * y, -s * x + c * y);
        let [lc, ls] = self.lean;
        [x, lc * y + ls * z, -ls * y + lc * z]
    }

    /// A direction of the object's own frame → table coordinates.
    pub(super) fn dir_to_table(&self, d: V3) -> V3 {
        let [lc, ls] = self.lean;
        let (x, y, z) = (d[0], lc * d[1] - ls * d[2], ls * d[1] + lc * d[2]);
        let [c, s] = self.yaw;
        [c * x - s * y, s * x + c * y, z]
    }

    /// A point of the object's own frame → table coordinates (the same arithmetic, in the
    /// same order, as before objects could lean, so upright scenes render bit for bit alike).
    pub(super) fn point_to_table(&self, q: V3) -> V3 {
        let [lc, ls] = self.lean;
        let (x, y, z) = (q[0], lc * q[1] - ls * q[2], ls * q[1] + lc * q[2]);
        let [c, s] = self.yaw;
        [
            self.at[0] + c * x - s * y,
            self.at[1] + s * x + c * y,
            z + self.base,
        ]
    }

    pub(super) fn height(&self) -> f64 {
        match self.shape {
            Shape::Box { size } => size[2],
            Shape::Cylinder { height, .. }
            | Shape::Ring { height, .. }
            | Shape::Cup { height, .. } => height,
        }
    }
    /// Size along (local x, local y, z).
    pub(super) fn extents(&self) -> [f64; 3] {
        match self.shape {
            Shape::Box { size } => size,
            Shape::Cylinder { radius, height } => [2.0 * radius, 2.0 * radius, height],
            Shape::Ring { outer, height, .. } | Shape::Cup { outer, height, .. } => {
                [2.0 * outer, 2.0 * outer, height]
            }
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

// The paints of the objects (RGB), shared by the scenes.
const RED: [u8; 3] = [200, 40, 35];
const BLUE: [u8; 3] = [40, 70, 190];
const GREEN: [u8; 3] = [50, 160, 60];
const YELLOW: [u8; 3] = [220, 190, 40];
const STEEL: [u8; 3] = [150, 150, 140];
const WHITE: [u8; 3] = [225, 225, 220];

// cos/sin of the angles the default tabletop and the named scenes use, as literals
// (deterministic everywhere).
const COS10: f64 = 0.984_807_753_012_208;
const SIN10: f64 = 0.173_648_177_666_930_3;
const COS15: f64 = 0.965_925_826_289_068_3;
const SIN15: f64 = 0.258_819_045_102_520_8;
const COS20: f64 = 0.939_692_620_785_908_4;
const SIN20: f64 = 0.342_020_143_325_668_7;
const COS25: f64 = 0.906_307_787_036_649_9;
const SIN25: f64 = 0.422_618_261_740_699_4;
const COS35: f64 = 0.819_152_044_288_992;
const SIN35: f64 = 0.573_576_436_351_046;
const COS50: f64 = 0.642_787_609_686_539_3;
const SIN50: f64 = 0.766_044_443_118_978;
// cos 40° = sin 50° and sin 40° = cos 50° (the two add up to a right angle).
const COS40: f64 = SIN50;
const SIN40: f64 = COS50;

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
                Object::new(
                    "red_box",
                    Shape::Box {
                        size: [0.10, 0.06, 0.12],
                    },
                    [-0.20, 0.48],
                    [COS20, SIN20],
                    RED,
                ),
                Object::new(
                    "blue_can",
                    Shape::Cylinder {
                        radius: 0.035,
                        height: 0.11,
                    },
                    [0.02, 0.60],
                    [1.0, 0.0],
                    BLUE,
                ),
                Object::new(
                    "green_box",
                    Shape::Box {
                        size: [0.14, 0.09, 0.05],
                    },
                    [0.22, 0.45],
                    [COS35, -SIN35],
                    GREEN,
                ),
                Object::new(
                    "nut",
                    Shape::Ring {
                        outer: 0.03,
                        inner: 0.014,
                        height: 0.02,
                    },
                    [0.0, 0.36],
                    [1.0, 0.0],
                    STEEL,
                ),
                Object::new(
                    "yellow_cup",
                    Shape::Cylinder {
                        radius: 0.04,
                        height: 0.09,
                    },
                    [0.20, 0.70],
                    [1.0, 0.0],
                    YELLOW,
                ),
            ],
        }
    }
}

/// Named scenes besides the default tabletop (`xtiond gen-fixture --scene NAME`): the cases
/// where objects touch, which Euclidean clustering merges and the organized segmentation must
/// keep apart.
pub const SCENES: [&str; 14] = [
    "table",
    "touching",
    "stacked",
    "book",
    "leaning",
    "clutter",
    "big_boxes",
    "jars",
    "mugs",
    "side_by_side",
    "two_tone",
    "occluded",
    "foot",
    "behind",
];

/// The can of the `book` and `leaning` scenes.
const CAN: Shape = Shape::Cylinder {
    radius: 0.033,
    height: 0.12,
};

impl SynthConfig {
    /// The scene called `name` (one of [`SCENES`]), with the default camera and noise.
    pub fn scene(name: &str) -> Result<SynthConfig, SynthError> {
        let mut cfg = SynthConfig::default();
        let b = |size: [f64; 3]| Shape::Box { size };
        let upright = [1.0, 0.0];
        // A box on the table, not turned (yaw `upright`): most of the scenes' objects.
        let upright_box = |name: &str, size: [f64; 3], at: [f64; 2], color: [u8; 3]| {
            Object::new(name, b(size), at, upright, color)
        };
        cfg.objects = match name {
            "table" => return Ok(cfg),
            // two boxes side by side, faces touching at x = 0
            "touching" => vec![
                upright_box("left_box", [0.12, 0.08, 0.10], [-0.06, 0.55], RED),
                upright_box("right_box", [0.10, 0.10, 0.14], [0.05, 0.55], BLUE),
            ],
            // a box lying on a larger box
            "stacked" => {
                let bottom = upright_box("bottom_box", [0.16, 0.12, 0.06], [0.0, 0.55], GREEN);
                let top = Object::new(
                    "top_box",
                    b([0.10, 0.08, 0.07]),
                    [0.01, 0.55],
                    [COS15, SIN15],
                    YELLOW,
                )
                .on(&bottom);
                vec![bottom, top]
            }
            // a flat book (a large plane facing the camera, not a table) and a can beside it
            "book" => vec![
                Object::new(
                    "book",
                    b([0.20, 0.14, 0.025]),
                    [-0.04, 0.52],
                    [COS15, -SIN15],
                    BLUE,
                ),
                Object::new("can", CAN, [0.17, 0.62], upright, RED),
            ],
            // a can leaning 25 degrees on the side of a box (yaw 90 degrees: it leans towards +x)
            "leaning" => vec![
                upright_box("box", [0.08, 0.12, 0.15], [0.05, 0.6], GREEN),
                Object::new("can", CAN, [-0.07, 0.6], [0.0, 1.0], YELLOW).leaning([COS25, SIN25]),
            ],
            // three large boxes close to the camera (their near top corners about 0.5 m
            // away), turned by 10, 25 and 40 degrees: each shows two side faces and its top,
            // faces that meet at convex creases, one of them seen at a grazing angle
            "big_boxes" => {
                cfg.camera_height = 0.5;
                let turns = [(COS10, SIN10), (COS25, SIN25), (COS40, SIN40)];
                let paints = [RED, BLUE, GREEN];
                (0..3)
                    .map(|k| {
                        let (c, s) = turns[k];
                        Object::new(
                            &format!("box{k}"),
                            b([0.12, 0.10, 0.14]),
                            [-0.17 + 0.17 * k as f64, 0.36],
                            [c, s],
                            paints[k],
                        )
                    })
                    .collect()
            }
            // two jars, each with a lid of another colour: one a little wider than its jar,
            // one as wide
            "jars" => {
                let jar = Object::new("jar", CAN, [-0.08, 0.55], upright, GREEN);
                let lid = Object::new(
                    "jar_lid",
                    Shape::Cylinder {
                        radius: 0.036,
                        height: 0.018,
                    },
                    [-0.08, 0.55],
                    upright,
                    RED,
                )
                .on(&jar)
                .part_of(0);
                let pot = Object::new(
                    "pot",
                    Shape::Cylinder {
                        radius: 0.042,
                        height: 0.09,
                    },
                    [0.09, 0.58],
                    upright,
                    YELLOW,
                );
                let cap = Object::new(
                    "pot_lid",
                    Shape::Cylinder {
                        radius: 0.042,
                        height: 0.025,
                    },
                    [0.09, 0.58],
                    upright,
                    STEEL,
                )
                .on(&pot)
                .part_of(2);
                vec![jar, lid, pot, cap]
            }
            // two open mugs, each with a square handle (two arms from its wall and a grip
            // between them, 1 cm thick) to the left or to the right: a thin loop that meets
            // its mug at two places, the background seen through it
            "mugs" => {
                let mut v = Vec::new();
                for (k, (at, side, color)) in [([-0.1, 0.56], -1.0, BLUE), ([0.1, 0.6], 1.0, RED)]
                    .into_iter()
                    .enumerate()
                {
                    let whole = v.len();
                    let mug = Object::new(
                        &format!("mug{k}"),
                        Shape::Cup {
                            outer: 0.04,
                            inner: 0.036,
                            height: 0.095,
                        },
                        at,
                        upright,
                        color,
                    );
                    // a white piece of the handle, `reach` from the mug's axis, `base` above
                    // the table
                    let piece = |part: &str, size: [f64; 3], reach: f64, base: f64| Object {
                        base,
                        ..upright_box(
                            &format!("mug{k}_{part}"),
                            size,
                            [at[0] + side * reach, at[1]],
                            WHITE,
                        )
                    };
                    v.push(mug);
                    // the arms from 2 mm inside the wall out to 6.8 cm from the axis, the grip
                    // between their ends
                    let arm = |base: f64| piece("arm", [0.03, 0.01, 0.01], 0.053, base);
                    let grip = piece("grip", [0.01, 0.01, 0.07], 0.063, 0.02);
                    for part in [arm(0.02), arm(0.08), grip] {
                        v.push(part.part_of(whole));
                    }
                }
                v
            }
            // two boxes of different colours side by side, touching, their fronts in one
            // plane: no depth step between them, only the colour changes
            "side_by_side" => vec![
                upright_box("tall_box", [0.10, 0.08, 0.12], [-0.05, 0.55], RED),
                upright_box("low_box", [0.09, 0.08, 0.08], [0.045, 0.55], BLUE),
            ],
            // one box painted in two colours (a lower and an upper half) beside a plain one:
            // a colour edge inside one object
            "two_tone" => {
                let lower = upright_box("two_tone", [0.12, 0.08, 0.06], [-0.06, 0.55], BLUE);
                let upper = upright_box("two_tone_top", [0.12, 0.08, 0.06], [-0.06, 0.55], YELLOW)
                    .on(&lower)
                    .part_of(0);
                vec![
                    lower,
                    upper,
                    Object::new("plain", CAN, [0.12, 0.6], upright, GREEN),
                ]
            }
            // a book lying flat with a box standing across it (1.5 cm over its front and back
            // edges): the book is seen in two pieces, left and right of the box
            "occluded" => {
                let book = upright_box("book", [0.24, 0.16, 0.03], [0.0, 0.55], BLUE);
                let stand = upright_box("box", [0.06, 0.19, 0.14], [0.01, 0.55], RED).on(&book);
                vec![book, stand]
            }
            // a tall box standing at the far edge of a flat box lying on the table, touching
            // it, and a carton in front of both that hides most of the flat box: the depth
            // steps at the carton's outline put the concave corner between the two boxes
            // within the normal windows near it
            "foot" => vec![
                upright_box("flat_box", [0.18, 0.12, 0.03], [0.0, 0.50], YELLOW),
                upright_box("tall_box", [0.12, 0.06, 0.20], [0.0, 0.59], RED),
                upright_box("carton", [0.07, 0.07, 0.16], [0.02, 0.42], GREEN),
            ],
            // a flat box lying on the table, seen at its front face and its top, and a carton
            // standing just in front of it that hides its middle: two pieces, each of two
            // faces, that share no boundary
            "behind" => vec![
                upright_box("flat_box", [0.24, 0.14, 0.07], [0.0, 0.60], YELLOW),
                upright_box("carton", [0.06, 0.05, 0.20], [0.01, 0.49], GREEN),
            ],
            // seventeen small objects in rows, 3-4 cm apart: a busy frame for the view's labels
            "clutter" => (0..17)
                .map(|k| {
                    let (col, row) = ((k % 6) as f64, (k / 6) as f64);
                    let at = [-0.2 + col * 0.08 + row * 0.02, 0.46 + row * 0.1];
                    let shade = (40 + 11 * k) as u8;
                    let shape = match k % 3 {
                        0 => b([0.045, 0.035, 0.04 + 0.005 * row]),
                        1 => Shape::Cylinder {
                            radius: 0.02,
                            height: 0.05,
                        },
                        _ => b([0.05, 0.03, 0.03]),
                    };
                    let yaw = if k % 2 == 0 { upright } else { [COS15, SIN15] };
                    Object::new(
                        &format!("part{k:02}"),
                        shape,
                        at,
                        yaw,
                        [shade, 255 - shade, (90 + 7 * k) as u8],
                    )
                })
                .collect(),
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
