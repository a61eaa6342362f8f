//! Annotated images: a frame's colour image with each detected object's pixels tinted, its
//! box, and a label (class, probability, position, yaw). One drawing for everything that shows
//! a person what the daemon sees: `xtiond snapshot`, the operator page (`ui`), and the
//! cluster view of `xtiond segment --render`.
//!
//! Classified objects: their class's colour, a solid box, a filled label. Unclassified (below
//! `classify.threshold`) and unknown (no model) objects: a hatched grey tint, a dashed box and
//! an outlined label, so they are not mistaken for a decision.
//!
//! A [`Scene`] is what is needed to draw one frame (the colour image, the clusters' pixels and
//! boxes, the detections and label names); it is cheap to build from the pipeline's output
//! and is drawn with [`Scene::render`].

use crate::pipeline::Cluster;
use std::path::Path;
use xtiond_client::frame::{flags, Intrinsics, RawFrame};
use xtiond_client::transport::detections::{Detections, Object, LABEL_UNCLASSIFIED, LABEL_UNKNOWN};

/// Drawing errors.
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    #[error("writing PNG {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("encoding PNG: {0}")]
    Png(String),
}

/// An RGB888 image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

pub type Rgb = [u8; 3];

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            rgb: vec![0; width as usize * height as usize * 3],
        }
    }

    /// The frame's colour image; a frame without colour gives its depth as grey (near =
    /// bright, no measurement = black).
    pub fn from_frame(f: &RawFrame) -> Image {
        let h = &f.header;
        if h.flags & flags::HAS_COLOR != 0 && h.color_width > 0 && h.color_height > 0 {
            return Image {
                width: h.color_width,
                height: h.color_height,
                rgb: f.color().to_vec(),
            };
        }
        let mut img = Image::new(h.depth_width, h.depth_height);
        for (px, &d) in img.rgb.chunks_exact_mut(3).zip(f.depth()) {
            // 0.3 m -> 255, 3 m -> 30.
            let g = if d == 0 {
                0
            } else {
                (255.0 - (d.clamp(300, 3000) - 300) as f32 * (225.0 / 2700.0)) as u8
            };
            px.copy_from_slice(&[g, g, g]);
        }
        img
    }

    fn idx(&self, x: i32, y: i32) -> Option<usize> {
        (x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height)
            .then(|| (y as usize * self.width as usize + x as usize) * 3)
    }

    /// Set one pixel (outside: nothing).
    pub fn put(&mut self, x: i32, y: i32, c: Rgb) {
        if let Some(i) = self.idx(x, y) {
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Mix `c` into one pixel with weight `alpha` (0..=1).
    pub fn blend(&mut self, x: i32, y: i32, c: Rgb, alpha: f32) {
        if let Some(i) = self.idx(x, y) {
            for (dst, &src) in self.rgb[i..i + 3].iter_mut().zip(&c) {
                let v = *dst as f32 * (1.0 - alpha) + src as f32 * alpha;
                *dst = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Fill a rectangle (corners inclusive).
    pub fn fill_rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        for y in y0.max(0)..=y1.min(self.height as i32 - 1) {
            for x in x0.max(0)..=x1.min(self.width as i32 - 1) {
                self.put(x, y, c);
            }
        }
    }

    /// A rectangle outline `thickness` pixels wide inside the corners; `dash` > 0 draws it
    /// dashed (on `dash` pixels, off `dash` pixels).
    pub fn rect(&mut self, r: Rect, c: Rgb, thickness: i32, dash: i32) {
        let on = |k: i32| dash <= 0 || (k / dash) % 2 == 0;
        for t in 0..thickness {
            for x in r.x0..=r.x1 {
                if on(x - r.x0) {
                    self.put(x, r.y0 + t, c);
                    self.put(x, r.y1 - t, c);
                }
            }
            for y in r.y0..=r.y1 {
                if on(y - r.y0) {
                    self.put(r.x0 + t, y, c);
                    self.put(r.x1 - t, y, c);
                }
            }
        }
    }

    /// Draw `text` with its top-left corner at (x, y), each font pixel `scale` pixels wide.
    /// Returns the width drawn.
    pub fn text(&mut self, x: i32, y: i32, text: &str, c: Rgb, scale: i32) -> i32 {
        let mut cx = x;
        for ch in text.chars() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.put(cx + col * scale + dx, y + row as i32 * scale + dy, c);
                            }
                        }
                    }
                }
            }
            cx += GLYPH_ADVANCE * scale;
        }
        cx - x
    }

    /// PNG bytes. `fast` trades size for speed (the operator page encodes every frame it shows).
    pub fn to_png(&self, fast: bool) -> Result<Vec<u8>, DrawError> {
        let mut out = Vec::with_capacity(self.rgb.len() / 2);
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            if fast {
                enc.set_compression(png::Compression::Fast);
                enc.set_filter(png::FilterType::Sub);
            }
            let mut w = enc
                .write_header()
                .map_err(|e| DrawError::Png(e.to_string()))?;
            w.write_image_data(&self.rgb)
                .map_err(|e| DrawError::Png(e.to_string()))?;
            w.finish().map_err(|e| DrawError::Png(e.to_string()))?;
        }
        Ok(out)
    }

    /// Write as a PNG file.
    pub fn write_png(&self, path: &Path) -> Result<(), DrawError> {
        let bytes = self.to_png(false)?;
        std::fs::write(path, bytes).map_err(|source| DrawError::Io {
            path: path.display().to_string(),
            source,
        })
    }
}

/// A pixel rectangle, corners inclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x0: i32,
    pub y0: i32,
    pub x1: i32,
    pub y1: i32,
}

/// A well-separated colour for cluster or class `k` (golden-ratio hues, bright).
pub fn palette(k: u32) -> Rgb {
    let h = (k as f32 * 0.618_034 + 0.1).fract() * 6.0;
    let (s, v) = (0.7f32, 1.0f32);
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [
        ((r + m) * 255.0) as u8,
        ((g + m) * 255.0) as u8,
        ((b + m) * 255.0) as u8,
    ]
}

const UNCLASSIFIED: Rgb = [215, 215, 215];
const UNKNOWN: Rgb = [150, 225, 235];
const BLACK: Rgb = [0, 0, 0];
const WHITE: Rgb = [255, 255, 255];

/// One cluster's pixels and box, as far as drawing needs it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClusterMask {
    /// Pixel indices (v × depth width + u), as [`Cluster::indices`].
    pub indices: Vec<u32>,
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
}

impl Scene {
    /// A scene of `frame`, its clusters and the detections made from them.
    pub fn new(
        frame: &RawFrame,
        clusters: &[Cluster],
        detections: &Detections,
        labels: &[String],
    ) -> Scene {
        let h = &frame.header;
        Scene {
            image: Image::from_frame(frame),
            depth_width: h.depth_width,
            depth_height: h.depth_height,
            intrinsics: if h.intrinsics == Intrinsics::default() {
                Intrinsics::nominal(h.depth_width, h.depth_height)
            } else {
                h.intrinsics
            },
            frame_index: h.index,
            sequence: h.sequence,
            clusters: clusters.iter().map(ClusterMask::from).collect(),
            detections: Box::new(*detections),
            labels: labels.to_vec(),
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

    /// The image rectangle of a camera-frame box (its projected corners), if in front.
    fn project_box(&self, min: [f32; 3], max: [f32; 3]) -> Option<Rect> {
        let k = &self.intrinsics;
        let (sx, sy) = (
            self.image.width as f32 / self.depth_width.max(1) as f32,
            self.image.height as f32 / self.depth_height.max(1) as f32,
        );
        let mut r: Option<Rect> = None;
        for c in 0..8 {
            let p = [
                if c & 1 == 0 { min[0] } else { max[0] },
                if c & 2 == 0 { min[1] } else { max[1] },
                if c & 4 == 0 { min[2] } else { max[2] },
            ];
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
        let mut img = self.image.clone();
        let matched = self.match_clusters();
        let objects = self.detections.objects();
        let mut labels = Vec::new();
        for (o, m) in objects.iter().zip(&matched) {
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
            }
            labels.push((r, o, style));
        }
        // Labels after all tints and boxes, so no tint covers a label.
        for (r, o, style) in labels {
            self.draw_label(&mut img, r, o, style);
        }
        let header = format!(
            "frame {}  seq {}  {} object{}{}",
            self.frame_index,
            self.sequence,
            objects.len(),
            if objects.len() == 1 { "" } else { "s" },
            if self.detections.truncated > 0 {
                format!(" (+{} not carried)", self.detections.truncated)
            } else {
                String::new()
            }
        );
        let w = (header.chars().count() as i32) * GLYPH_ADVANCE + 4;
        img.fill_rect(0, 0, w, 10, BLACK);
        img.text(2, 2, &header, WHITE, 1);
        img
    }

    fn draw_label(&self, img: &mut Image, r: Rect, o: &Object, style: Style) {
        let name = self.label_name(o.label_id);
        let line1 = match o.label_id {
            LABEL_UNKNOWN => format!("#{} unknown", o.track_id),
            LABEL_UNCLASSIFIED => format!("#{} unclassified {:.2}", o.track_id, o.probability),
            _ => format!("#{} {} {:.2}", o.track_id, name, o.probability),
        };
        let line2 = format!(
            "{:+.3} {:+.3} {:.3} m  yaw {:+.0}°",
            o.position[0],
            o.position[1],
            o.position[2],
            o.yaw.to_degrees()
        );
        let (s1, s2) = (2, 1);
        let w = (line1.chars().count() as i32 * GLYPH_ADVANCE * s1)
            .max(line2.chars().count() as i32 * GLYPH_ADVANCE * s2)
            + 6;
        let h = 7 * s1 + 7 * s2 + 9;
        // Above the box if there is room, else inside its top edge; within the image.
        let mut y = r.y0 - h;
        if y < 12 {
            y = (r.y0 + 3).max(12);
        }
        let x = r.x0.clamp(0, (img.width as i32 - w).max(0));
        let y = y.min(img.height as i32 - h).max(0);
        match style {
            Style::Class(c) => {
                img.fill_rect(x, y, x + w - 1, y + h - 1, c);
                img.text(x + 3, y + 3, &line1, BLACK, s1);
                img.text(x + 3, y + 6 + 7 * s1, &line2, BLACK, s2);
            }
            Style::Doubt(c) => {
                img.fill_rect(x, y, x + w - 1, y + h - 1, BLACK);
                img.rect(
                    Rect {
                        x0: x,
                        y0: y,
                        x1: x + w - 1,
                        y1: y + h - 1,
                    },
                    c,
                    1,
                    0,
                );
                img.text(x + 3, y + 3, &line1, c, s1);
                img.text(x + 3, y + 6 + 7 * s1, &line2, c, s2);
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Style {
    /// A decision: the class's colour.
    Class(Rgb),
    /// No decision (unclassified or no model): hatched, dashed.
    Doubt(Rgb),
}

impl Style {
    fn of(o: &Object) -> Style {
        match o.label_id {
            LABEL_UNKNOWN => Style::Doubt(UNKNOWN),
            l if l < 0 => Style::Doubt(UNCLASSIFIED),
            l => Style::Class(palette(l as u32)),
        }
    }
}

/// Width of one character cell of the built-in font, font pixels.
pub const GLYPH_ADVANCE: i32 = 6;

/// The 5×7 glyph of `c` (rows top to bottom, bit 4 = leftmost column); unknown characters are
/// drawn as `?`.
fn glyph(c: char) -> [u8; 7] {
    match c {
        ' '..='~' => FONT[c as usize - 32],
        '°' => [0x0C, 0x12, 0x12, 0x0C, 0x00, 0x00, 0x00],
        _ => FONT['?' as usize - 32],
    }
}

/// Printable ASCII (32..=126), 5×7 pixels each.
#[rustfmt::skip]
const FONT: [[u8; 7]; 95] = [
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00], // ' '
    [0x04, 0x04, 0x04, 0x04, 0x04, 0x00, 0x04], // !
    [0x0A, 0x0A, 0x0A, 0x00, 0x00, 0x00, 0x00], // "
    [0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A], // #
    [0x04, 0x0F, 0x14, 0x0E, 0x05, 0x1E, 0x04], // $
    [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03], // %
    [0x0C, 0x12, 0x14, 0x08, 0x15, 0x12, 0x0D], // &
    [0x0C, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00], // '
    [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02], // (
    [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08], // )
    [0x00, 0x04, 0x15, 0x0E, 0x15, 0x04, 0x00], // *
    [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00], // +
    [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08], // ,
    [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00], // -
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C], // .
    [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00], // /
    [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E], // 0
    [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E], // 1
    [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F], // 2
    [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E], // 3
    [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02], // 4
    [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E], // 5
    [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E], // 6
    [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08], // 7
    [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E], // 8
    [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C], // 9
    [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00], // :
    [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x04, 0x08], // ;
    [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02], // <
    [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00], // =
    [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08], // >
    [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04], // ?
    [0x0E, 0x11, 0x01, 0x0D, 0x15, 0x15, 0x0E], // @
    [0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11], // A
    [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E], // B
    [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E], // C
    [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C], // D
    [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F], // E
    [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10], // F
    [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F], // G
    [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11], // H
    [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E], // I
    [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C], // J
    [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11], // K
    [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F], // L
    [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11], // M
    [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11], // N
    [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E], // O
    [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10], // P
    [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D], // Q
    [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11], // R
    [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E], // S
    [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04], // T
    [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E], // U
    [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04], // V
    [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A], // W
    [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11], // X
    [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04], // Y
    [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F], // Z
    [0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E], // [
    [0x00, 0x10, 0x08, 0x04, 0x02, 0x01, 0x00], // backslash
    [0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E], // ]
    [0x04, 0x0A, 0x11, 0x00, 0x00, 0x00, 0x00], // ^
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F], // _
    [0x08, 0x04, 0x02, 0x00, 0x00, 0x00, 0x00], // `
    [0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F], // a
    [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E], // b
    [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E], // c
    [0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F], // d
    [0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E], // e
    [0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08], // f
    [0x00, 0x0F, 0x11, 0x11, 0x0F, 0x01, 0x0E], // g
    [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11], // h
    [0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E], // i
    [0x02, 0x00, 0x06, 0x02, 0x02, 0x12, 0x0C], // j
    [0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12], // k
    [0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E], // l
    [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11], // m
    [0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11], // n
    [0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E], // o
    [0x00, 0x00, 0x1E, 0x11, 0x1E, 0x10, 0x10], // p
    [0x00, 0x00, 0x0D, 0x13, 0x0F, 0x01, 0x01], // q
    [0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10], // r
    [0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E], // s
    [0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06], // t
    [0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D], // u
    [0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04], // v
    [0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A], // w
    [0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11], // x
    [0x00, 0x00, 0x11, 0x11, 0x0F, 0x01, 0x0E], // y
    [0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F], // z
    [0x02, 0x04, 0x04, 0x08, 0x04, 0x04, 0x02], // {
    [0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04], // |
    [0x08, 0x04, 0x04, 0x02, 0x04, 0x04, 0x08], // }
    [0x00, 0x00, 0x08, 0x15, 0x02, 0x00, 0x00], // ~
];

/// `segment --render`'s view: the input colours on the left, each cluster (its own colour)
/// over the dimmed input on the right. `colors` and `valid` per pixel, `ids` the cluster id
/// per pixel (0 = none).
pub fn side_by_side(width: u32, height: u32, colors: &[Rgb], valid: &[bool], ids: &[u16]) -> Image {
    let (w, h) = (width as usize, height as usize);
    let mut img = Image::new(2 * width, height);
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let c = colors.get(i).copied().unwrap_or([0, 0, 0]);
            let o = (v * 2 * w + u) * 3;
            img.rgb[o..o + 3].copy_from_slice(&c);
            let g = if valid.get(i).copied().unwrap_or(false) {
                ((c[0] as u32 + c[1] as u32 + c[2] as u32) / 9) as u8
            } else {
                0
            };
            let id = ids.get(i).copied().unwrap_or(0);
            let r = if id > 0 {
                palette(id as u32)
            } else {
                [g, g, g]
            };
            let o = (v * 2 * w + w + u) * 3;
            img.rgb[o..o + 3].copy_from_slice(&r);
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palette_colours_differ_for_neighbouring_ids() {
        for k in 0..16 {
            let (a, b) = (palette(k), palette(k + 1));
            let d: i32 = (0..3).map(|i| (a[i] as i32 - b[i] as i32).abs()).sum();
            assert!(d > 60, "{k}: {a:?} vs {b:?}");
        }
    }

    #[test]
    fn text_draws_inside_its_cells() {
        let mut img = Image::new(40, 10);
        let w = img.text(1, 1, "M2", WHITE, 1);
        assert_eq!(w, 12);
        let lit: Vec<(u32, u32)> = (0..10)
            .flat_map(|y| (0..40).map(move |x| (x, y)))
            .filter(|&(x, y)| img.rgb[((y * 40 + x) * 3) as usize] == 255)
            .collect();
        assert!(!lit.is_empty());
        assert!(lit
            .iter()
            .all(|&(x, y)| (1..13).contains(&x) && (1..8).contains(&y)));
        // 'M' has its two full-height legs.
        assert!((1..8).all(|y| img.rgb[((y * 40 + 1) * 3) as usize] == 255));
        assert!((1..8).all(|y| img.rgb[((y * 40 + 5) * 3) as usize] == 255));
    }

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
        let mut s = Scene::new(&f, &[], &d, &["a".into(), "b".into()]);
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

    #[test]
    fn png_round_trips() {
        let mut img = Image::new(7, 5);
        img.put(3, 2, [1, 2, 3]);
        for fast in [false, true] {
            let bytes = img.to_png(fast).unwrap();
            let dec = png::Decoder::new(std::io::Cursor::new(bytes));
            let mut r = dec.read_info().unwrap();
            let mut buf = vec![0; r.output_buffer_size()];
            let info = r.next_frame(&mut buf).unwrap();
            assert_eq!((info.width, info.height), (7, 5));
            assert_eq!(&buf[..info.buffer_size()], &img.rgb[..]);
        }
    }
}
