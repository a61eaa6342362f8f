//! Raster primitives: an RGB image, pixels, blending, rectangles, the palette, PNG.

use super::DrawError;
use std::path::Path;
use xtiond_client::frame::{flags, RawFrame};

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
            let mut w = enc.write_header()?;
            w.write_image_data(&self.rgb)?;
            w.finish()?;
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
