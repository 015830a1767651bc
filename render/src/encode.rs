//! Writers: animated GIF (the `gif` crate, one global 255-colour palette
//! learnt by NeuQuant from the first frame plus the overlay's colours, each
//! later frame stored as the rectangle that changed with unchanged pixels
//! transparent), MP4 (piped to `ffmpeg` when it is on the `PATH`), and the
//! filmstrip (frames in a row, PNG). [`decode_gif`] reads a GIF back into
//! full frames (the tests use it).

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;
use std::process::{Command, Stdio};

use crate::error::{RenderError, Result};
use crate::font;
use crate::image::RgbImage;

/// Colours every palette holds exactly (the overlay's text, panel and gauge).
pub const FIXED_COLORS: [[u8; 3]; 8] = [
    [245, 245, 245],
    [20, 24, 30],
    [0, 0, 0],
    [255, 255, 255],
    [60, 200, 90],
    [240, 140, 40],
    [230, 60, 60],
    [120, 120, 120],
];

/// Index of the transparent colour in every GIF this crate writes.
const TRANSPARENT: u8 = 255;

/// A 255-colour palette and a 6-bit-per-channel lookup table into it.
#[derive(Clone, Debug)]
pub struct Palette {
    colors: Vec<[u8; 3]>,
    lut: Vec<u8>,
}

impl Palette {
    /// Learns a palette from `images` (NeuQuant, 247 colours) plus
    /// [`FIXED_COLORS`].
    pub fn from_images(images: &[&RgbImage]) -> Self {
        let mut rgba = Vec::new();
        for img in images {
            for p in img.data.chunks_exact(3) {
                rgba.extend_from_slice(&[p[0], p[1], p[2], 255]);
            }
        }
        if rgba.is_empty() {
            rgba.extend_from_slice(&[0, 0, 0, 255]);
        }
        let learnt = 255 - FIXED_COLORS.len();
        let nq = color_quant::NeuQuant::new(10, learnt, &rgba);
        let mut colors: Vec<[u8; 3]> = nq
            .color_map_rgb()
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        colors.extend_from_slice(&FIXED_COLORS);
        let mut lut = vec![0u8; 1 << 18];
        for (i, slot) in lut.iter_mut().enumerate() {
            let q = [(i >> 12) & 63, (i >> 6) & 63, i & 63].map(|v| (v as i32) * 4 + 2);
            let mut best = (i32::MAX, 0usize);
            for (k, c) in colors.iter().enumerate() {
                let d: i32 = (0..3)
                    .map(|j| {
                        let e = q[j] - c[j] as i32;
                        e * e
                    })
                    .sum();
                if d < best.0 {
                    best = (d, k);
                }
            }
            *slot = best.1 as u8;
        }
        Self { colors, lut }
    }

    /// The palette index of a colour. The [`FIXED_COLORS`] map to themselves.
    pub fn index(&self, p: [u8; 3]) -> u8 {
        if let Some(k) = FIXED_COLORS.iter().position(|c| *c == p) {
            return (self.colors.len() - FIXED_COLORS.len() + k) as u8;
        }
        let i = ((p[0] as usize >> 2) << 12) | ((p[1] as usize >> 2) << 6) | (p[2] as usize >> 2);
        self.lut[i]
    }

    /// The colour of index `i`.
    pub fn color(&self, i: u8) -> [u8; 3] {
        self.colors.get(i as usize).copied().unwrap_or([0, 0, 0])
    }

    /// `img` with each pixel replaced by its palette colour (what a GIF of it shows).
    pub fn apply(&self, img: &RgbImage) -> RgbImage {
        let data = img
            .data
            .chunks_exact(3)
            .flat_map(|p| self.color(self.index([p[0], p[1], p[2]])))
            .collect();
        RgbImage {
            width: img.width,
            height: img.height,
            data,
        }
    }

    fn gif_palette(&self) -> Vec<u8> {
        let mut out: Vec<u8> = self.colors.iter().flatten().copied().collect();
        out.resize(256 * 3, 0);
        out
    }
}

/// Writes `frames` as a looping animated GIF, each shown `delay_cs`
/// hundredths of a second. All frames must have the first one's size.
pub fn write_gif(frames: &[RgbImage], delay_cs: u16, path: &Path) -> Result<()> {
    let first = frames
        .first()
        .ok_or_else(|| RenderError::invalid("frames", 0, "a video needs at least one frame"))?;
    let (w, h) = (first.width, first.height);
    if w > u16::MAX as u32 || h > u16::MAX as u32 {
        return Err(RenderError::invalid(
            "frame size",
            format!("{w}x{h}"),
            "too large for a GIF",
        ));
    }
    if let Some(bad) = frames.iter().find(|f| (f.width, f.height) != (w, h)) {
        return Err(RenderError::invalid(
            "frame size",
            format!("{}x{}", bad.width, bad.height),
            format!("every frame must be {w}x{h} like the first"),
        ));
    }
    let palette = Palette::from_images(&[first]);
    let io = |e: std::io::Error| RenderError::io(path, e);
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io)?;
    }
    let file = robocraft_fsutil::open_for_writing(path, false)?;
    let enc_err = |e: gif::EncodingError| RenderError::Encode {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let mut encoder = gif::Encoder::new(
        BufWriter::new(file),
        w as u16,
        h as u16,
        &palette.gif_palette(),
    )
    .map_err(enc_err)?;
    encoder.set_repeat(gif::Repeat::Infinite).map_err(enc_err)?;
    let mut previous: Option<Vec<u8>> = None;
    for frame in frames {
        let indices: Vec<u8> = frame
            .data
            .chunks_exact(3)
            .map(|p| palette.index([p[0], p[1], p[2]]))
            .collect();
        let mut out = gif::Frame {
            delay: delay_cs,
            dispose: gif::DisposalMethod::Keep,
            ..gif::Frame::default()
        };
        match &previous {
            None => {
                out.width = w as u16;
                out.height = h as u16;
                out.buffer = std::borrow::Cow::Borrowed(&indices);
                encoder.write_frame(&out).map_err(enc_err)?;
            }
            Some(prev) => {
                // The rectangle that changed; inside it, unchanged pixels are transparent.
                let changed = |x: u32, y: u32| {
                    let i = (y * w + x) as usize;
                    indices[i] != prev[i]
                };
                let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
                for y in 0..h {
                    for x in 0..w {
                        if changed(x, y) {
                            x0 = x0.min(x);
                            y0 = y0.min(y);
                            x1 = x1.max(x);
                            y1 = y1.max(y);
                        }
                    }
                }
                if x0 > x1 {
                    // Nothing changed: one transparent pixel keeps the timing.
                    (x0, y0, x1, y1) = (0, 0, 0, 0);
                }
                let (rw, rh) = (x1 - x0 + 1, y1 - y0 + 1);
                let mut buf = Vec::with_capacity((rw * rh) as usize);
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let i = (y * w + x) as usize;
                        buf.push(if indices[i] == prev[i] {
                            TRANSPARENT
                        } else {
                            indices[i]
                        });
                    }
                }
                out.left = x0 as u16;
                out.top = y0 as u16;
                out.width = rw as u16;
                out.height = rh as u16;
                out.transparent = Some(TRANSPARENT);
                out.buffer = std::borrow::Cow::Owned(buf);
                encoder.write_frame(&out).map_err(enc_err)?;
            }
        }
        previous = Some(indices);
    }
    let mut inner = encoder.into_inner().map_err(enc_err)?;
    inner.flush().map_err(io)?;
    Ok(())
}

/// A decoded GIF: its full frames (transparency composed over the previous
/// frame) and each frame's delay in hundredths of a second.
#[derive(Clone, Debug)]
pub struct DecodedGif {
    /// The frames, full size.
    pub frames: Vec<RgbImage>,
    /// Each frame's delay (1/100 s).
    pub delays: Vec<u16>,
}

/// Reads a GIF written by [`write_gif`] (or any GIF whose frames keep the
/// previous one) back into full RGB frames.
pub fn decode_gif(path: &Path) -> Result<DecodedGif> {
    let file = File::open(path).map_err(|e| RenderError::io(path, e))?;
    let dec_err = |e: gif::DecodingError| RenderError::Decode {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let mut decoder = options.read_info(BufReader::new(file)).map_err(dec_err)?;
    let (w, h) = (decoder.width() as u32, decoder.height() as u32);
    let global = decoder
        .global_palette()
        .map(<[u8]>::to_vec)
        .unwrap_or_default();
    let mut canvas = RgbImage::filled(w, h, [0, 0, 0]);
    let mut out = DecodedGif {
        frames: Vec::new(),
        delays: Vec::new(),
    };
    while let Some(frame) = decoder.read_next_frame().map_err(dec_err)? {
        let palette = frame.palette.clone().unwrap_or_else(|| global.clone());
        for fy in 0..frame.height as u32 {
            for fx in 0..frame.width as u32 {
                let idx = frame.buffer[(fy * frame.width as u32 + fx) as usize];
                if Some(idx) == frame.transparent {
                    continue;
                }
                let o = idx as usize * 3;
                let c = [0, 1, 2].map(|k| palette.get(o + k).copied().unwrap_or(0));
                canvas.put(
                    (frame.left as u32 + fx) as i64,
                    (frame.top as u32 + fy) as i64,
                    c,
                );
            }
        }
        out.frames.push(canvas.clone());
        out.delays.push(frame.delay);
    }
    Ok(out)
}

/// Whether `ffmpeg` runs on this machine.
pub fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// Writes `frames` as an H.264 MP4 at `fps` by piping them to `ffmpeg`
/// (an error says to install it, or to write a `.gif`, when it is missing).
pub fn write_mp4(frames: &[RgbImage], fps: f64, path: &Path) -> Result<()> {
    let first = frames
        .first()
        .ok_or_else(|| RenderError::invalid("frames", 0, "a video needs at least one frame"))?;
    if !ffmpeg_available() {
        return Err(RenderError::invalid(
            "--out",
            path.display(),
            "an MP4 is encoded by ffmpeg, which is not on this machine: install it (`apt-get \
             install ffmpeg`) or write a .gif",
        ));
    }
    // x264 with yuv420p needs even sizes: pad by one row/column when odd.
    let (w, h) = (
        first.width + first.width % 2,
        first.height + first.height % 2,
    );
    let mut child = Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
        ])
        .args([
            "-s",
            &format!("{w}x{h}"),
            "-r",
            &format!("{fps}"),
            "-i",
            "-",
        ])
        .args([
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
        ])
        .arg(path)
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| RenderError::io(path, e))?;
    {
        let stdin = child.stdin.as_mut().expect("piped above");
        for f in frames {
            let padded;
            let img = if (f.width, f.height) == (w, h) {
                f
            } else {
                let mut p = RgbImage::filled(w, h, [0, 0, 0]);
                p.paste(f, 0, 0);
                padded = p;
                &padded
            };
            if let Err(e) = stdin.write_all(&img.data) {
                let _ = child.kill();
                return Err(RenderError::Encode {
                    path: path.to_owned(),
                    message: format!("ffmpeg stopped reading frames: {e}"),
                });
            }
        }
    }
    let output = child
        .wait_with_output()
        .map_err(|e| RenderError::io(path, e))?;
    if !output.status.success() {
        return Err(RenderError::Encode {
            path: path.to_owned(),
            message: format!(
                "ffmpeg failed: {}",
                String::from_utf8_lossy(&output.stderr).trim()
            ),
        });
    }
    Ok(())
}

/// `count` frames spread evenly from the first to the last (fewer when
/// there are fewer frames), scaled down by `downscale`, in a row with a
/// label under each (`labels[i]` for the i-th frame of `frames`).
pub fn filmstrip(frames: &[RgbImage], labels: &[String], count: usize, downscale: u32) -> RgbImage {
    let n = frames.len();
    let picks: Vec<usize> = match (n, count) {
        (0, _) | (_, 0) => Vec::new(),
        (_, 1) => vec![0],
        _ => {
            let k = count.min(n);
            (0..k)
                .map(|i| ((i as f64) * (n - 1) as f64 / (k - 1).max(1) as f64).round() as usize)
                .collect()
        }
    };
    let scale = 2u32;
    let label_h = font::text_height(scale) + 8;
    let tiles: Vec<RgbImage> = picks
        .iter()
        .map(|&i| {
            let small = frames[i].downscale(downscale);
            let mut tile = RgbImage::filled(small.width, small.height + label_h, [255, 255, 255]);
            tile.paste(&small, 0, 0);
            if let Some(label) = labels.get(i) {
                let tw = font::text_width(label, scale) as i64;
                let x = (small.width as i64 - tw) / 2;
                font::draw_text(
                    &mut tile,
                    x,
                    small.height as i64 + 4,
                    label,
                    scale,
                    [30, 30, 30],
                );
            }
            tile
        })
        .collect();
    RgbImage::hstack(&tiles, 4, [255, 255, 255])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palette_keeps_fixed_colors_exact() {
        let mut img = RgbImage::filled(8, 8, [10, 90, 200]);
        img.put(0, 0, [255, 0, 255]);
        let p = Palette::from_images(&[&img]);
        for c in FIXED_COLORS {
            assert_eq!(p.color(p.index(c)), c);
        }
        let q = p.color(p.index([10, 90, 200]));
        assert!(
            (0..3).all(|k| (q[k] as i32 - [10, 90, 200][k]).abs() <= 8),
            "{q:?}"
        );
    }

    #[test]
    fn gif_round_trip_keeps_frames_and_delays() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.gif");
        let a = RgbImage::filled(20, 10, [200, 200, 200]);
        let mut b = a.clone();
        b.fill_rect(3, 2, 4, 4, [20, 24, 30], 1.0);
        let c = b.clone();
        write_gif(&[a.clone(), b.clone(), c], 5, &path).unwrap();
        let d = decode_gif(&path).unwrap();
        assert_eq!(d.frames.len(), 3);
        assert_eq!(d.delays, vec![5, 5, 5]);
        let p = Palette::from_images(&[&a]);
        assert_eq!(d.frames[0], p.apply(&a));
        assert_eq!(d.frames[1], p.apply(&b));
        assert_eq!(d.frames[2], d.frames[1]);
    }

    #[test]
    fn filmstrip_picks_first_and_last() {
        let frames: Vec<RgbImage> = (0..20)
            .map(|i| RgbImage::filled(16, 8, [i * 10, 0, 0]))
            .collect();
        let strip = filmstrip(&frames, &[], 8, 2);
        assert_eq!(strip.width, 8 * 8 + 7 * 4);
        assert_eq!(strip.get(0, 0), [0, 0, 0]);
        assert_eq!(strip.get(strip.width - 1, 0), [190, 0, 0]);
    }
}
