//! Drawing one processed frame: each object's pixels tinted, its box and its label.

use super::image::{palette, Image, Rect, Rgb};
use super::text::GLYPH_ADVANCE;
use crate::geometry::pose::Pose;
use crate::pipeline::{Cluster, FrameView};
use xtiond_client::frame::Intrinsics;
use xtiond_client::transport::detections::{
    frame_name, Detections, Object, LABEL_UNCLASSIFIED, LABEL_UNKNOWN,
};

const UNCLASSIFIED: Rgb = [215, 215, 215];
const UNKNOWN: Rgb = [150, 225, 235];
const BLACK: Rgb = [0, 0, 0];
pub(super) const WHITE: Rgb = [255, 255, 255];

/// One cluster's pixels and box, as far as drawing needs it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClusterMask {
    /// Pixel indices (v × depth width + u), as [`Cluster::indices`].
    pub indices: Vec<u32>,
    /// Its box in the detections' frame (as the daemon computes the objects' boxes).
    pub min: [f32; 3],
    pub max: [f32; 3],
    pub centroid: [f32; 3],
}

impl From<&Cluster> for ClusterMask {
    fn from(c: &Cluster) -> Self {
        ClusterMask {
            indices: c.indices.clone(),
            min: c.min,
            max: c.max,
            centroid: c.centroid,
        }
    }
}

/// Everything needed to draw one processed frame.
#[derive(Debug, Clone)]
pub struct Scene {
    pub image: Image,
    /// Size of the depth image the cluster indices refer to.
    pub depth_width: u32,
    pub depth_height: u32,
    pub intrinsics: Intrinsics,
    pub frame_index: u64,
    pub sequence: u64,
    pub clusters: Vec<ClusterMask>,
    pub detections: Box<Detections>,
    /// The label table the detections' ids refer to.
    pub labels: Vec<String>,
    /// Per object (detections order): this frame's classifier probabilities of its top
    /// classes, best first (empty when not known, e.g. no model).
    pub top_classes: Vec<Vec<(String, f32)>>,
}

/// A drawn scene and where its objects and their labels went.
#[derive(Debug, Clone)]
pub struct Drawn {
    pub image: Image,
    /// Per object (detections order): its label's box (None: not drawn).
    pub label_boxes: Vec<Option<Rect>>,
    /// Per object: the box drawn around it (None: not found in the image).
    pub object_boxes: Vec<Option<Rect>>,
}

impl Scene {
    /// A scene of a frame (its checked view), its clusters and the detections made from them.
    pub fn new(
        view: &FrameView<'_>,
        clusters: &[Cluster],
        detections: &Detections,
        labels: &[String],
    ) -> Scene {
        let h = &view.frame().header;
        Scene {
            image: Image::from_frame(view.frame()),
            depth_width: view.width(),
            depth_height: view.height(),
            intrinsics: view.intrinsics(),
            frame_index: h.index,
            sequence: h.sequence,
            clusters: {
                let pose = Pose::from_rows(&detections.output_from_camera);
                clusters
                    .iter()
                    .map(|c| {
                        let (min, max) = pose.cluster_bounds(&c.points, (c.min, c.max));
                        ClusterMask {
                            min,
                            max,
                            centroid: pose.apply(c.centroid),
                            ..ClusterMask::from(c)
                        }
                    })
                    .collect()
            },
            detections: Box::new(*detections),
            labels: labels.to_vec(),
            top_classes: Vec::new(),
        }
    }

    /// The name shown for a label id.
    pub fn label_name(&self, id: i32) -> String {
        xtiond_client::client::label_name_in(&self.labels, id)
    }

    /// For each detected object, the index of its cluster: the one with the same box (the
    /// daemon copies it from the cluster), else the nearest centroid within 3 cm, else none.
    pub fn match_clusters(&self) -> Vec<Option<usize>> {
        let objects = self.detections.objects();
        let mut taken = vec![false; self.clusters.len()];
        let mut out = vec![None; objects.len()];
        for (k, o) in objects.iter().enumerate() {
            if let Some(j) = (0..self.clusters.len()).find(|&j| {
                !taken[j] && self.clusters[j].min == o.box_min && self.clusters[j].max == o.box_max
            }) {
                taken[j] = true;
                out[k] = Some(j);
            }
        }
        for (k, o) in objects.iter().enumerate() {
            if out[k].is_some() {
                continue;
            }
            let centre = [
                (o.box_min[0] + o.box_max[0]) / 2.0,
                (o.box_min[1] + o.box_max[1]) / 2.0,
                (o.box_min[2] + o.box_max[2]) / 2.0,
            ];
            let best = (0..self.clusters.len())
                .filter(|&j| !taken[j])
                .map(|j| {
                    let c = &self.clusters[j];
                    let cc = [
                        (c.min[0] + c.max[0]) / 2.0,
                        (c.min[1] + c.max[1]) / 2.0,
                        (c.min[2] + c.max[2]) / 2.0,
                    ];
                    let d2: f32 = (0..3).map(|a| (cc[a] - centre[a]).powi(2)).sum();
                    (j, d2)
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((j, d2)) = best {
                if d2 < 0.03 * 0.03 {
                    taken[j] = true;
                    out[k] = Some(j);
                }
            }
        }
        out
    }

    /// The image pixel (in `self.image`) of depth pixel index `i`.
    fn image_xy(&self, i: u32) -> (i32, i32) {
        let dw = self.depth_width.max(1);
        let (u, v) = (i % dw, i / dw);
        if self.image.width == dw && self.image.height == self.depth_height {
            (u as i32, v as i32)
        } else {
            (
                (u as u64 * self.image.width as u64 / dw as u64) as i32,
                (v as u64 * self.image.height as u64 / self.depth_height.max(1) as u64) as i32,
            )
        }
    }

    /// The image rectangle of a box in the detections' frame (its corners moved back to the
    /// camera and projected), if in front.
    fn project_box(&self, min: [f32; 3], max: [f32; 3]) -> Option<Rect> {
        let to_camera = Pose::from_rows(&self.detections.output_from_camera).inverse();
        let k = &self.intrinsics;
        let (sx, sy) = (
            self.image.width as f32 / self.depth_width.max(1) as f32,
            self.image.height as f32 / self.depth_height.max(1) as f32,
        );
        let mut r: Option<Rect> = None;
        for c in 0..8 {
            let p = to_camera.apply([
                if c & 1 == 0 { min[0] } else { max[0] },
                if c & 2 == 0 { min[1] } else { max[1] },
                if c & 4 == 0 { min[2] } else { max[2] },
            ]);
            if !p.iter().all(|v| v.is_finite()) || p[2] <= 0.01 {
                return None;
            }
            let u = ((k.fx * p[0] / p[2] + k.cx) * sx) as i32;
            let v = ((k.fy * p[1] / p[2] + k.cy) * sy) as i32;
            r = Some(match r {
                None => Rect {
                    x0: u,
                    y0: v,
                    x1: u,
                    y1: v,
                },
                Some(r) => Rect {
                    x0: r.x0.min(u),
                    y0: r.y0.min(v),
                    x1: r.x1.max(u),
                    y1: r.y1.max(v),
                },
            });
        }
        r
    }

    /// The annotated image.
    pub fn render(&self) -> Image {
        self.draw().image
    }

    /// The objects as the page shows them when one is clicked: the detections' JSON (as
    /// `watch --json`) with each object's drawn `pixel_box` and `label_box` in pixels
    /// ([x0, y0, x1, y1]) and its `top_classes`.
    pub fn objects_json(&self, drawn: &Drawn) -> serde_json::Value {
        let mut j =
            xtiond_client::client::detections_json(&self.detections, |id| self.label_name(id));
        let px = |r: &Option<Rect>| match r {
            Some(r) => serde_json::json!([r.x0, r.y0, r.x1, r.y1]),
            None => serde_json::Value::Null,
        };
        if let Some(objs) = j.get_mut("objects").and_then(|o| o.as_array_mut()) {
            for (k, o) in objs.iter_mut().enumerate() {
                o["label_box"] = px(drawn.label_boxes.get(k).unwrap_or(&None));
                o["pixel_box"] = px(drawn.object_boxes.get(k).unwrap_or(&None));
                o["top_classes"] = self
                    .top_classes
                    .get(k)
                    .map(|t| {
                        t.iter()
                            .map(|(n, p)| serde_json::json!({"label": n, "probability": p}))
                            .collect::<Vec<_>>()
                    })
                    .unwrap_or_default()
                    .into();
            }
        }
        j
    }

    /// The annotated image and, per detected object (in the detections' order), the label
    /// box drawn for it (None: not drawn, its object could not be found in the image or no
    /// room was left). Labels never overlap each other nor the header, and stay inside the
    /// image ([`super::labels`]).
    pub fn draw(&self) -> Drawn {
        let mut img = self.image.clone();
        let matched = self.match_clusters();
        let objects = self.detections.objects();
        let mut anchors: Vec<(usize, Rect, Style)> = Vec::new();
        for (k, (o, m)) in objects.iter().zip(&matched).enumerate() {
            let style = Style::of(o);
            let mut bbox: Option<Rect> = None;
            if let Some(j) = m {
                for &i in &self.clusters[*j].indices {
                    let (x, y) = self.image_xy(i);
                    match style {
                        Style::Class(c) => img.blend(x, y, c, 0.5),
                        // Hatched: every other diagonal band.
                        Style::Doubt(c) => {
                            if (x + y).rem_euclid(6) < 3 {
                                img.blend(x, y, c, 0.6)
                            }
                        }
                        // Dotted: one pixel in four, brighter.
                        Style::Unknown(c) => {
                            if x.rem_euclid(2) == 0 && y.rem_euclid(2) == 0 {
                                img.blend(x, y, c, 0.8)
                            }
                        }
                    }
                    bbox = Some(match bbox {
                        None => Rect {
                            x0: x,
                            y0: y,
                            x1: x,
                            y1: y,
                        },
                        Some(r) => Rect {
                            x0: r.x0.min(x),
                            y0: r.y0.min(y),
                            x1: r.x1.max(x),
                            y1: r.y1.max(y),
                        },
                    });
                }
            }
            let Some(r) = bbox.or_else(|| self.project_box(o.box_min, o.box_max)) else {
                continue;
            };
            let r = Rect {
                x0: r.x0 - 2,
                y0: r.y0 - 2,
                x1: r.x1 + 2,
                y1: r.y1 + 2,
            };
            match style {
                Style::Class(c) => img.rect(r, c, 2, 0),
                Style::Doubt(c) => img.rect(r, c, 2, 6),
                Style::Unknown(c) => img.rect(r, c, 1, 2),
            }
            anchors.push((k, r, style));
        }
        let no_plane = self.detections.no_plane != 0;
        let header = format!(
            "frame {}  seq {}  {} object{}{}  {} frame{}",
            self.frame_index,
            self.sequence,
            objects.len(),
            if objects.len() == 1 { "" } else { "s" },
            if self.detections.truncated > 0 {
                format!(" (+{} not carried)", self.detections.truncated)
            } else {
                String::new()
            },
            frame_name(self.detections.frame),
            if no_plane {
                "  NO PLANE: table frame unavailable"
            } else {
                ""
            }
        );
        let hw = (header.chars().count() as i32) * GLYPH_ADVANCE + 4;
        let header_box = Rect {
            x0: 0,
            y0: 0,
            x1: hw - 1,
            y1: 10,
        };
        // Full labels (name at twice the size) if they all find room, else compact ones.
        let (iw, ih) = (img.width as i32, img.height as i32);
        let boxes: Vec<Rect> = anchors.iter().map(|a| a.1).collect();
        let mut placed = Vec::new();
        let mut texts = Vec::new();
        for compact in [false, true] {
            texts = anchors
                .iter()
                .map(|(k, _, _)| {
                    let top = self.top_classes.get(*k).map_or(&[][..], |t| &t[..]);
                    LabelText::of(self, &objects[*k], top, compact)
                })
                .collect::<Vec<_>>();
            let sizes: Vec<(i32, i32)> = texts.iter().map(LabelText::size).collect();
            placed = super::labels::place(&boxes, &sizes, iw, ih, &[header_box]);
            if placed.iter().all(|p| p.rect.is_some()) {
                break;
            }
        }
        let mut out = vec![None; objects.len()];
        let mut object_boxes = vec![None; objects.len()];
        for (k, r, _) in &anchors {
            object_boxes[*k] = Some(*r);
        }
        // Leader lines first, so no line crosses a label.
        for ((_, r, style), p) in anchors.iter().zip(&placed) {
            if let (Some(l), true) = (p.rect, p.moved) {
                super::labels::leader(&mut img, &l, r, style.colour());
            }
        }
        for (((k, _, style), p), t) in anchors.iter().zip(&placed).zip(&texts) {
            if let Some(l) = p.rect {
                t.draw(&mut img, l, *style);
                out[*k] = Some(l);
            }
        }
        img.fill_rect(0, 0, hw, 10, BLACK);
        img.text(
            2,
            2,
            &header,
            if no_plane { [255, 90, 90] } else { WHITE },
            1,
        );
        Drawn {
            image: img,
            label_boxes: out,
            object_boxes,
        }
    }
}

/// One label's two lines and their text sizes.
struct LabelText {
    line1: String,
    line2: String,
    s1: i32,
    s2: i32,
}

impl LabelText {
    /// `top`: this frame's most probable classes of the object, best first (an unclassified
    /// one's label names the two it was torn between).
    fn of(scene: &Scene, o: &Object, top: &[(String, f32)], compact: bool) -> LabelText {
        let name = scene.label_name(o.label_id);
        let line1 = match (o.label_id, top) {
            (LABEL_UNKNOWN, _) => format!("#{} ? unknown", o.track_id),
            (LABEL_UNCLASSIFIED, [a, b, ..]) => format!(
                "#{} unclassified: {} {:.2} / {} {:.2}",
                o.track_id, a.0, a.1, b.0, b.1
            ),
            (LABEL_UNCLASSIFIED, _) => {
                format!("#{} unclassified {:.2}", o.track_id, o.probability)
            }
            _ => format!("#{} {} {:.2}", o.track_id, name, o.probability),
        };
        let line2 = if compact {
            format!(
                "{:+.2} {:+.2} {:.2}",
                o.position[0], o.position[1], o.position[2]
            )
        } else {
            format!(
                "{:+.3} {:+.3} {:.3} m  yaw {:+.0}°",
                o.position[0],
                o.position[1],
                o.position[2],
                o.yaw.to_degrees()
            )
        };
        LabelText {
            line1,
            line2,
            s1: if compact { 1 } else { 2 },
            s2: 1,
        }
    }

    fn size(&self) -> (i32, i32) {
        let w = (self.line1.chars().count() as i32 * GLYPH_ADVANCE * self.s1)
            .max(self.line2.chars().count() as i32 * GLYPH_ADVANCE * self.s2)
            + 6;
        (w, 7 * self.s1 + 7 * self.s2 + 9)
    }

    fn draw(&self, img: &mut Image, r: Rect, style: Style) {
        let (x, y) = (r.x0, r.y0);
        let (s1, s2) = (self.s1, self.s2);
        match style {
            Style::Class(c) => {
                img.fill_rect(r.x0, r.y0, r.x1, r.y1, c);
                img.text(x + 3, y + 3, &self.line1, BLACK, s1);
                img.text(x + 3, y + 6 + 7 * s1, &self.line2, BLACK, s2);
            }
            Style::Doubt(c) | Style::Unknown(c) => {
                img.fill_rect(r.x0, r.y0, r.x1, r.y1, BLACK);
                let dash = if matches!(style, Style::Unknown(_)) {
                    2
                } else {
                    0
                };
                img.rect(r, c, 1, dash);
                img.text(x + 3, y + 3, &self.line1, c, s1);
                img.text(x + 3, y + 6 + 7 * s1, &self.line2, c, s2);
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Style {
    /// A decision: the class's colour.
    Class(Rgb),
    /// No decision (below the threshold, "unclassified"): grey, hatched, dashed box.
    Doubt(Rgb),
    /// None of the known classes / no model ("unknown"): cyan, dotted, dotted box, "?".
    Unknown(Rgb),
}

impl Style {
    fn of(o: &Object) -> Style {
        match o.label_id {
            LABEL_UNKNOWN => Style::Unknown(UNKNOWN),
            l if l < 0 => Style::Doubt(UNCLASSIFIED),
            l => Style::Class(palette(l as u32)),
        }
    }

    fn colour(&self) -> Rgb {
        match *self {
            Style::Class(c) | Style::Doubt(c) | Style::Unknown(c) => c,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use xtiond_client::frame::{flags, RawFrame};

    /// A 320×120 grey frame with two 10×10 objects: one classified (label 1), one not.
    const W: u32 = 320;
    const H: u32 = 120;

    fn two_object_scene(second_label: i32) -> Scene {
        let mut f = RawFrame::boxed_zeroed();
        let h = &mut f.header;
        (h.depth_width, h.depth_height, h.color_width, h.color_height) = (W, H, W, H);
        h.flags = flags::HAS_COLOR | flags::REGISTERED;
        f.color_mut().fill(100);
        let block = |u0: u32, v0: u32| -> Vec<u32> {
            (v0..v0 + 10)
                .flat_map(|v| (u0..u0 + 10).map(move |u| v * W + u))
                .collect()
        };
        let clusters = vec![
            ClusterMask {
                indices: block(10, 80),
                min: [0.0, 0.0, 1.0],
                max: [0.1, 0.1, 1.1],
                centroid: [0.05, 0.05, 1.05],
            },
            ClusterMask {
                indices: block(200, 80),
                min: [0.3, 0.0, 1.0],
                max: [0.4, 0.1, 1.1],
                centroid: [0.35, 0.05, 1.05],
            },
        ];
        let mut d = Detections {
            num_objects: 2,
            ..Default::default()
        };
        // Objects in the other order than the clusters: pairing is by box.
        for (o, (c, l)) in d
            .objects
            .iter_mut()
            .zip([(&clusters[1], second_label), (&clusters[0], 1)])
        {
            o.label_id = l;
            o.probability = 0.9;
            o.box_min = c.min;
            o.box_max = c.max;
            o.position = c.centroid;
        }
        let mut tables = crate::pipeline::ViewTables::default();
        let view = tables.view(&f).unwrap();
        let mut s = Scene::new(&view, &[], &d, &["a".into(), "b".into()]);
        s.clusters = clusters;
        s
    }

    fn changed(a: &Image, b: &Image, idx: &[u32]) -> usize {
        idx.iter()
            .filter(|&&i| {
                a.rgb[i as usize * 3..i as usize * 3 + 3]
                    != b.rgb[i as usize * 3..i as usize * 3 + 3]
            })
            .count()
    }

    #[test]
    fn an_unclassified_objects_label_names_the_two_classes_it_was_torn_between() {
        let mut s = two_object_scene(LABEL_UNCLASSIFIED);
        let objects = s.detections.objects().to_vec();
        let top = [
            ("Bearing".to_string(), 0.62f32),
            ("Distance_Tube".into(), 0.31),
        ];
        let t = LabelText::of(&s, &objects[0], &top, false);
        assert!(
            t.line1
                .contains("unclassified: Bearing 0.62 / Distance_Tube 0.31"),
            "{}",
            t.line1
        );
        // Without this frame's classes the label is as it was; a classified object keeps its
        // own name whatever the classes.
        assert!(LabelText::of(&s, &objects[0], &[], false)
            .line1
            .ends_with("unclassified 0.90"));
        assert!(LabelText::of(&s, &objects[1], &top, false)
            .line1
            .ends_with("b 0.90"));
        // Drawn: the unclassified object's label box grows to hold the two names.
        let before = s.draw().label_boxes[0].unwrap();
        s.top_classes = vec![top.to_vec(), Vec::new()];
        let after = s.draw().label_boxes[0].unwrap();
        assert!(after.x1 - after.x0 > before.x1 - before.x0);
    }

    #[test]
    fn classified_pixels_are_tinted_unclassified_ones_hatched() {
        let s = two_object_scene(LABEL_UNCLASSIFIED);
        assert_eq!(s.match_clusters(), vec![Some(1), Some(0)]);
        let img = s.render();
        let (classified, doubtful) = (&s.clusters[0].indices, &s.clusters[1].indices);
        // Every pixel of the classified object carries its class colour at half weight.
        assert_eq!(changed(&s.image, &img, classified), 100);
        let c = palette(1);
        let i = classified[55] as usize * 3;
        for (got, &ck) in img.rgb[i..i + 3].iter().zip(&c) {
            assert_eq!(*got, ((100.0 + ck as f32) / 2.0).round() as u8);
        }
        // The unclassified one: only the hatch bands (half of the pixels), in grey.
        let n = changed(&s.image, &img, doubtful);
        assert!((40..=60).contains(&n), "{n} of 100 hatched");
        let grey = doubtful
            .iter()
            .map(|&i| &img.rgb[i as usize * 3..i as usize * 3 + 3])
            .filter(|p| p != &[100, 100, 100])
            .all(|p| p[0] == p[1] && p[1] == p[2]);
        assert!(grey, "unclassified tint is grey");
        // Boxes 2 px outside the pixels: solid for the decision, dashed for the doubt.
        let on_line = |x0: i32, x1: i32, y: i32| {
            (x0..=x1)
                .filter(|&x| img.rgb[((y * W as i32 + x) * 3) as usize..][..3] != [100, 100, 100])
                .count()
        };
        assert_eq!(on_line(8, 21, 91), 14, "solid bottom edge");
        let dashed = on_line(198, 211, 91);
        assert!(
            (5..=9).contains(&dashed),
            "dashed bottom edge: {dashed} of 14"
        );
        // Far from both: untouched.
        assert_eq!(
            &img.rgb[((H - 1) * W + W - 1) as usize * 3..][..3],
            &[100, 100, 100]
        );
    }

    #[test]
    fn unknown_and_unclassified_objects_look_different() {
        let tint = |label: i32| {
            let s = two_object_scene(label);
            let img = s.render();
            let px: Vec<[u8; 3]> = s.clusters[1]
                .indices
                .iter()
                .map(|&i| {
                    let i = i as usize * 3;
                    [img.rgb[i], img.rgb[i + 1], img.rgb[i + 2]]
                })
                .filter(|p| p != &[100, 100, 100])
                .collect();
            px
        };
        let (unknown, unclassified) = (tint(LABEL_UNKNOWN), tint(LABEL_UNCLASSIFIED));
        // Dotted (a quarter of the pixels) against hatched (half of them) ...
        assert_eq!(unknown.len(), 25, "unknown: {} tinted", unknown.len());
        assert!(
            (40..=60).contains(&unclassified.len()),
            "{}",
            unclassified.len()
        );
        // ... in another colour: cyan against grey.
        assert!(unknown.iter().all(|p| p[2] > p[0]), "{:?}", unknown[0]);
        assert!(unclassified.iter().all(|p| p[0] == p[1] && p[1] == p[2]));
    }

    #[test]
    fn an_object_without_its_cluster_gets_its_projected_box() {
        let mut s = two_object_scene(0);
        s.clusters.clear();
        assert_eq!(s.match_clusters(), vec![None, None]);
        let img = s.render();
        // Nothing tinted, but each object's box, projected with the intrinsics, is drawn.
        let k = s.intrinsics;
        let u = (k.fx * 0.3 / 1.1 + k.cx) as i32 - 2;
        let v = (k.fy * 0.1 / 1.0 + k.cy) as i32 + 2;
        assert!(
            (v - 3..=v + 3).any(|y| (0..H as i32).contains(&y)
                && img.rgb[((y * W as i32 + u.clamp(0, W as i32 - 1)) * 3) as usize..][..3]
                    != [100, 100, 100]),
            "box edge near ({u}, {v})"
        );
    }
}
