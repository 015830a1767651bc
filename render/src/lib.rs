//! # robocraft-render
//!
//! Pictures of RoboCraft's robots with MuJoCo's own renderer
//! (`mujoco_rs::renderer::MjRenderer`: an offscreen EGL pbuffer; with
//! Mesa's llvmpipe it needs no GPU and no display):
//!
//! - `scene.rs`: a robot's *render twin* — its MJCF compiled again with a
//!   grid floor, a sky and lighting — that draws any state of the robot;
//!   the renderer opens lazily, so nothing here costs the simulation
//!   anything until a picture is asked for;
//! - `camera.rs`: the fixed, documented cameras (side and three-quarter,
//!   orthographic, one scale per robot whatever the morphology);
//! - [`video`]: get-up episodes recorded from the fall-recovery env and drawn
//!   frame by frame with an overlay (time, head height against the success
//!   line, return so far);
//! - [`encode`]: GIF (the `gif` crate), MP4 (through `ffmpeg` when present)
//!   and filmstrips; `image.rs`: the RGB picture type and PNG in and out;
//!   `font.rs`: a 5 × 7 bitmap font for overlays and captions;
//! - [`stills`] and [`compare`] below: the pictures of `robocraft render`
//!   (a comparison can overlay the initial design's outline on the optimised one).
//!
//! Without EGL (no `libEGL.so.1`, no vendor library, no device) the first
//! picture fails with [`RenderError::NoEgl`], which names the packages to
//! install ([`EGL_PACKAGES`]); `scripts/setup-render.sh` installs them.

mod camera;
pub mod encode;
mod error;
mod font;
mod image;
mod scene;
pub mod video;

pub use camera::{Camera, View};
pub use error::{EGL_PACKAGES, RenderError, Result};
pub use image::RgbImage;
pub use scene::{Quality, Scene, SceneOptions, Style};

/// Background of composed pictures (between tiles, under captions).
pub const PAPER: [u8; 3] = [255, 255, 255];
/// Colour of captions.
pub const INK: [u8; 3] = [30, 30, 30];

/// The current state of `scene` from each of `views`, side by side, each
/// with its view's name and a 0.1 m scale bar.
pub fn stills(scene: &mut Scene, views: &[View]) -> Result<RgbImage> {
    let mut tiles = Vec::with_capacity(views.len());
    for &view in views {
        let camera = scene.camera(view);
        let mut img = scene.render(&camera)?;
        label_tile(&mut img, view.name(), &camera);
        tiles.push(img);
    }
    Ok(RgbImage::hstack(&tiles, 4, PAPER))
}

/// Writes a view's name (top left) and a 0.1 m scale bar (bottom left) on a picture.
pub fn label_tile(img: &mut RgbImage, name: &str, camera: &Camera) {
    let scale = if img.height >= 400 { 2 } else { 1 };
    font::draw_panel(img, 6, 6, &[name.to_uppercase()], scale);
    scale_bar(img, camera);
}

/// Draws a 0.1 m scale bar at the bottom left of a picture taken by `camera`.
pub fn scale_bar(img: &mut RgbImage, camera: &Camera) {
    let scale = if img.height >= 400 { 2 } else { 1 };
    let px = (0.1 * camera.pixels_per_metre(img.height)).round() as i64;
    let y = img.height as i64 - 14 * scale as i64;
    img.fill_rect(10, y, px, 3 * scale as i64, INK, 1.0);
    font::draw_text(img, 14 + px, y - 2 * scale as i64, "0.1 M", scale, INK);
}

/// Colour of the initial design's outline drawn over the optimised one.
pub const OUTLINE_INK: [u8; 3] = [200, 20, 120];

/// Two designs in the same pose, views in rows and designs in columns
/// (`titles` over the columns), with `caption` lines (e.g. the changed link
/// groups) under the picture. Both scenes must have the same scale.
///
/// With `left_outline` (the left design's twin in [`Style::Plain`], in the
/// same pose) a third column overlays the two: the right design drawn as in
/// its column, and the left one's outline over it in [`OUTLINE_INK`], both
/// from the right design's camera, so that a change of a few pixels shows
/// as a gap between the outline and the body.
pub fn compare(
    left: &mut Scene,
    right: &mut Scene,
    mut left_outline: Option<&mut Scene>,
    titles: [&str; 2],
    views: &[View],
    caption: &[String],
) -> Result<RgbImage> {
    let (hl, hr) = (left.options().view_height(), right.options().view_height());
    let ho = left_outline
        .as_ref()
        .map_or(hl, |s| s.options().view_height());
    if (hl - hr).abs() > 1e-9 * hl.max(1.0) || (hl - ho).abs() > 1e-9 * hl.max(1.0) {
        return Err(RenderError::invalid(
            "view height",
            format!("{hl} and {hr}"),
            "a comparison draws both designs at one scale: give both scenes the same reference and view height",
        ));
    }
    if let Some(o) = left_outline.as_ref()
        && o.options().style != Style::Plain
    {
        return Err(RenderError::invalid(
            "outline scene style",
            format!("{:?}", o.options().style),
            "the outline is traced from a Plain picture (the robot alone on black)",
        ));
    }
    let mut rows = Vec::new();
    for &view in views {
        let mut pair = Vec::new();
        for (scene, title) in [(&mut *left, titles[0]), (&mut *right, titles[1])] {
            // One camera for both: over each robot, at the same scale.
            let camera = scene.camera(view);
            let mut img = scene.render(&camera)?;
            label_tile(&mut img, &format!("{title} - {}", view.name()), &camera);
            pair.push(img);
        }
        if let Some(outline_scene) = left_outline.as_deref_mut() {
            let camera = right.camera(view);
            let mut img = right.render(&camera)?;
            let mask = outline_scene.render(&camera)?;
            draw_outline(&mut img, &mask, OUTLINE_INK);
            label_tile(
                &mut img,
                &format!("{} over {} - {}", titles[0], titles[1], view.name()),
                &camera,
            );
            pair.push(img);
        }
        rows.push(RgbImage::hstack(&pair, 4, PAPER));
    }
    let width = rows.iter().map(|r| r.width).max().unwrap_or(1);
    let scale = 2;
    let line_h = font::text_height(scale) + 6;
    let wrapped: Vec<String> = caption
        .iter()
        .flat_map(|l| {
            wrap(
                l,
                (width as usize - 20) / ((font::GLYPH_WIDTH + 1) * scale) as usize,
            )
        })
        .collect();
    let body_h: u32 = rows.iter().map(|r| r.height + 4).sum();
    let height = body_h + 10 + wrapped.len() as u32 * line_h + 6;
    let mut out = RgbImage::filled(width, height, PAPER);
    let mut y = 0i64;
    for r in &rows {
        out.paste(r, 0, y);
        y += r.height as i64 + 4;
    }
    y += 6;
    for l in &wrapped {
        font::draw_text(&mut out, 10, y, l, scale, INK);
        y += line_h as i64;
    }
    Ok(out)
}

/// Whether a pixel of a [`Style::Plain`] picture is the robot (the rest is black).
fn is_robot(p: [u8; 3]) -> bool {
    p.iter().map(|&c| c as u32).sum::<u32>() > 24
}

/// Draws over `img` the outline of the robot in `mask` (a [`Style::Plain`]
/// picture of the same size and camera), two pixels wide, in `ink`.
pub fn draw_outline(img: &mut RgbImage, mask: &RgbImage, ink: [u8; 3]) {
    if (img.width, img.height) != (mask.width, mask.height) {
        return;
    }
    let (w, h) = (mask.width as i64, mask.height as i64);
    let inside = |x: i64, y: i64| {
        x >= 0 && y >= 0 && x < w && y < h && is_robot(mask.get(x as u32, y as u32))
    };
    for y in 0..h {
        for x in 0..w {
            // A robot pixel with a background pixel within two pixels: the rim.
            if inside(x, y)
                && [
                    (-2, 0),
                    (2, 0),
                    (0, -2),
                    (0, 2),
                    (-1, 0),
                    (1, 0),
                    (0, -1),
                    (0, 1),
                ]
                .iter()
                .any(|(dx, dy)| !inside(x + dx, y + dy))
            {
                img.put(x, y, ink);
            }
        }
    }
}

/// Splits `text` into lines of at most `max` characters at spaces.
fn wrap(text: &str, max: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        if !line.is_empty() && line.len() + 1 + word.len() > max.max(8) {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() || lines.is_empty() {
        lines.push(line);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outline_is_the_rim_of_the_mask_and_leaves_the_rest() {
        // A 6 x 6 robot square in a 20 x 20 plain picture.
        let mut mask = RgbImage::filled(20, 20, [0, 0, 0]);
        mask.fill_rect(7, 7, 6, 6, [120, 130, 150], 1.0);
        let mut img = RgbImage::filled(20, 20, [250, 250, 250]);
        draw_outline(&mut img, &mask, OUTLINE_INK);
        // The rim (two pixels wide) is inked, the core and the outside are not.
        assert_eq!(img.get(7, 7), OUTLINE_INK);
        assert_eq!(img.get(8, 10), OUTLINE_INK);
        assert_eq!(img.get(12, 12), OUTLINE_INK);
        assert_eq!(img.get(9, 9), [250, 250, 250]);
        assert_eq!(img.get(10, 10), [250, 250, 250]);
        assert_eq!(img.get(6, 10), [250, 250, 250]);
        assert_eq!(img.count(|p| p == OUTLINE_INK), 36 - 4);
    }
}
