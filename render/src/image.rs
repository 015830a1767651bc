//! A plain 8-bit RGB picture (row-major, top row first) and the few
//! operations the stills, videos and filmstrips need: crop, scale down,
//! paste, side-by-side, and PNG in and out (through the `png` crate that
//! mujoco-rs re-exports).

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use mujoco_rs::renderer::png;

use crate::error::{RenderError, Result};

/// An 8-bit RGB image, `width × height`, rows top to bottom, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// An image filled with one colour.
    pub fn filled(width: u32, height: u32, color: [u8; 3]) -> Self {
        let n = width as usize * height as usize;
        let mut data = Vec::with_capacity(n * 3);
        for _ in 0..n {
            data.extend_from_slice(&color);
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Wraps raw RGB bytes; `None` when their length is not `width * height * 3`.
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Option<Self> {
        (data.len() == width as usize * height as usize * 3).then_some(Self {
            width,
            height,
            data,
        })
    }

    fn offset(&self, x: u32, y: u32) -> usize {
        (y as usize * self.width as usize + x as usize) * 3
    }

    /// The pixel at (`x`, `y`).
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let o = self.offset(x, y);
        [self.data[o], self.data[o + 1], self.data[o + 2]]
    }

    /// Sets the pixel at (`x`, `y`); outside the image it does nothing.
    pub fn put(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let o = self.offset(x as u32, y as u32);
        self.data[o..o + 3].copy_from_slice(&color);
    }

    /// Blends `color` over the pixel at (`x`, `y`) with opacity `alpha` in [0, 1].
    pub fn blend(&mut self, x: i64, y: i64, color: [u8; 3], alpha: f32) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let o = self.offset(x as u32, y as u32);
        for (d, c) in self.data[o..o + 3].iter_mut().zip(color) {
            let v = *d as f32 * (1.0 - alpha) + c as f32 * alpha;
            *d = v.round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Fills the rectangle at (`x`, `y`) of `w × h` (clipped to the image),
    /// blending with opacity `alpha`.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, color: [u8; 3], alpha: f32) {
        for yy in y.max(0)..(y + h).min(self.height as i64) {
            for xx in x.max(0)..(x + w).min(self.width as i64) {
                if alpha >= 1.0 {
                    self.put(xx, yy, color);
                } else {
                    self.blend(xx, yy, color, alpha);
                }
            }
        }
    }

    /// Copies `other` into this image with its top-left corner at (`x`, `y`), clipped.
    pub fn paste(&mut self, other: &RgbImage, x: i64, y: i64) {
        for oy in 0..other.height {
            let ty = y + oy as i64;
            if ty < 0 || ty >= self.height as i64 {
                continue;
            }
            for ox in 0..other.width {
                self.put(x + ox as i64, ty, other.get(ox, oy));
            }
        }
    }

    /// The images side by side, left to right, on `background`, tops aligned,
    /// with `gap` pixels between them.
    pub fn hstack(images: &[RgbImage], gap: u32, background: [u8; 3]) -> RgbImage {
        let width = images.iter().map(|i| i.width).sum::<u32>()
            + gap * images.len().saturating_sub(1) as u32;
        let height = images.iter().map(|i| i.height).max().unwrap_or(0);
        let mut out = RgbImage::filled(width.max(1), height.max(1), background);
        let mut x = 0i64;
        for img in images {
            out.paste(img, x, 0);
            x += (img.width + gap) as i64;
        }
        out
    }

    /// This image scaled down by an integer `factor` (each output pixel the
    /// mean of a `factor × factor` block); `factor` 0 or 1 gives a copy.
    pub fn downscale(&self, factor: u32) -> RgbImage {
        if factor <= 1 {
            return self.clone();
        }
        let (w, h) = ((self.width / factor).max(1), (self.height / factor).max(1));
        let mut out = RgbImage::filled(w, h, [0, 0, 0]);
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                let mut n = 0u32;
                for dy in 0..factor {
                    for dx in 0..factor {
                        let (sx, sy) = (x * factor + dx, y * factor + dy);
                        if sx < self.width && sy < self.height {
                            let p = self.get(sx, sy);
                            for c in 0..3 {
                                sum[c] += p[c] as u32;
                            }
                            n += 1;
                        }
                    }
                }
                let px = [0, 1, 2].map(|c| ((sum[c] + n / 2) / n.max(1)) as u8);
                out.put(x as i64, y as i64, px);
            }
        }
        out
    }

    /// Writes the image as a PNG file (an error names the file).
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let io = |e: std::io::Error| RenderError::io(path, e);
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let file = robocraft_fsutil::open_for_writing(path, false)?;
        let mut encoder = png::Encoder::new(BufWriter::new(file), self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        let encode = |e: png::EncodingError| RenderError::Encode {
            path: path.to_owned(),
            message: e.to_string(),
        };
        let mut writer = encoder.write_header().map_err(encode)?;
        writer.write_image_data(&self.data).map_err(encode)?;
        writer.finish().map_err(encode)?;
        Ok(())
    }

    /// Reads an 8-bit RGB or RGBA PNG file (alpha dropped).
    pub fn load_png(path: &Path) -> Result<RgbImage> {
        let file = File::open(path).map_err(|e| RenderError::io(path, e))?;
        let decode = |message: String| RenderError::Decode {
            path: path.to_owned(),
            message,
        };
        let decoder = png::Decoder::new(BufReader::new(file));
        let mut reader = decoder.read_info().map_err(|e| decode(e.to_string()))?;
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| decode("the image is too large".into()))?;
        let mut buf = vec![0u8; size];
        let info = reader
            .next_frame(&mut buf)
            .map_err(|e| decode(e.to_string()))?;
        if info.bit_depth != png::BitDepth::Eight {
            return Err(decode(format!(
                "bit depth {:?}: only 8-bit images are read",
                info.bit_depth
            )));
        }
        let (w, h) = (info.width, info.height);
        let data: Vec<u8> = match info.color_type {
            png::ColorType::Rgb => buf[..w as usize * h as usize * 3].to_vec(),
            png::ColorType::Rgba => buf[..w as usize * h as usize * 4]
                .chunks_exact(4)
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect(),
            other => {
                return Err(decode(format!(
                    "colour type {other:?}: only RGB and RGBA images are read"
                )));
            }
        };
        Ok(RgbImage {
            width: w,
            height: h,
            data,
        })
    }

    /// The bounding box `(x0, y0, x1, y1)` (inclusive) of the pixels for
    /// which `keep` holds, or `None` when there are none.
    pub fn bounding_box(&self, keep: impl Fn([u8; 3]) -> bool) -> Option<(u32, u32, u32, u32)> {
        let mut bb: Option<(u32, u32, u32, u32)> = None;
        for y in 0..self.height {
            for x in 0..self.width {
                if keep(self.get(x, y)) {
                    bb = Some(match bb {
                        None => (x, y, x, y),
                        Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
                    });
                }
            }
        }
        bb
    }

    /// Number of pixels for which `keep` holds.
    pub fn count(&self, keep: impl Fn([u8; 3]) -> bool) -> usize {
        self.data
            .chunks_exact(3)
            .filter(|p| keep([p[0], p[1], p[2]]))
            .count()
    }
}
