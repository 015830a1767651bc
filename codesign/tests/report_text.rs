//! The reports' plot text: every glyph the labels use renders whole in the
//! font the plots draw with (plotters' `ttf` backend clips glyphs that reach
//! left of the pen, which took the stem of DejaVu Sans' `J` at label sizes),
//! and the tick labels are whole iterations and never `-0.0`.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use robocraft_codesign::report::{
    CAPTION_SIZE, DESC_SIZE, LABEL_SIZE, font, integer_tick, iteration_ticks, value_tick,
};

/// `text` drawn in the plots' font at `size` pixels, black on white: the
/// image's width and its grey levels (0 black, 255 white), one per pixel.
fn render(text: &str, size: f64) -> (usize, Vec<u8>) {
    let side = (4.0 * size) as u32 + 10;
    let mut rgb = vec![255u8; (side * side * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (side, side)).into_drawing_area();
        let style = font(size)
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Top));
        root.draw_text(text, &style, (5, 5)).unwrap();
        root.present().unwrap();
    }
    (side as usize, rgb.iter().step_by(3).copied().collect())
}

/// The ink of `text` at `size`: the summed darkness of its pixels (a pixel
/// fully black counts 1).
fn ink(text: &str, size: f64) -> f64 {
    render(text, size)
        .1
        .iter()
        .map(|&g| f64::from(255 - g) / 255.0)
        .sum()
}

/// The characters of the plots' labels: captions, axis descriptions, robot,
/// searcher and parameter names, numbers.
fn label_chars() -> Vec<char> {
    ('!'..='~').chain("Δπψ".chars()).collect()
}

fn sizes() -> Vec<f64> {
    let mut s: Vec<f64> = (12..=26).map(f64::from).collect();
    s.extend([LABEL_SIZE, DESC_SIZE, CAPTION_SIZE]);
    s
}

#[test]
fn every_label_glyph_renders_whole() {
    let missing = |c: char, size| render(&c.to_string(), size) == render("\u{FFFD}", size);
    let mut clipped = Vec::new();
    for size in sizes() {
        for c in label_chars() {
            let t = c.to_string();
            let small = ink(&t, size);
            assert!(small > 0.0, "{c:?} at {size} px draws nothing");
            assert!(!missing(c, size), "{c:?} is missing from the plots' font");
            // Ink grows with the square of the size. A glyph clipped on its
            // canvas loses a pixel column or more at label sizes, a far
            // smaller share at four times the size.
            let ratio = small * 16.0 / ink(&t, 4.0 * size);
            if ratio < 0.85 {
                clipped.push(format!("{c:?} at {size} px keeps {ratio:.2} of its ink"));
            }
        }
    }
    assert!(clipped.is_empty(), "clipped glyphs: {clipped:?}");
}

#[test]
fn the_j_of_an_axis_label_has_its_stem() {
    // "best J in the buffer", "contribution to ΔJ": the J's stem runs over
    // most of the cap height. Unhinted, it may straddle two pixel columns:
    // the darkest pair of neighbouring columns holds it. (DejaVu Sans' J,
    // clipped, keeps 0.14 × its size at 12 px; DejaVu Sans Mono's holds
    // 0.59 × or more.)
    for size in sizes() {
        let (w, grey) = render("J", size);
        let dark = |x: usize, y: usize| f64::from(255 - grey[y * w + x]) / 255.0;
        let stem = (0..w - 1)
            .map(|x| (0..w).map(|y| dark(x, y) + dark(x + 1, y)).sum::<f64>())
            .fold(0.0, f64::max);
        assert!(
            stem >= 0.4 * size,
            "J at {size} px: its darkest two columns hold {stem:.1} px of ink"
        );
    }
}

#[test]
fn iteration_ticks_are_whole_and_few() {
    for last in 0..2000 {
        let ticks = iteration_ticks(last);
        assert_eq!(ticks[0], 0.0);
        assert!(ticks.len() <= 11, "{last}: {} ticks", ticks.len());
        assert!(ticks.len() >= 2 || last == 0, "{last}: {ticks:?}");
        assert!(ticks.windows(2).all(|w| w[0] < w[1]));
        for t in &ticks {
            assert_eq!(t.fract(), 0.0, "{last}: {t}");
            assert!(*t <= last as f64);
            assert_eq!(integer_tick(t), format!("{}", *t as usize));
        }
    }
    assert_eq!(iteration_ticks(2), [0.0, 1.0, 2.0]);
    assert_eq!(
        iteration_ticks(30),
        [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
    );
    assert_eq!(integer_tick(&-0.0), "0");
    assert_eq!(integer_tick(&-0.3), "0");
    assert_eq!(integer_tick(&2.9999999), "3");
}

#[test]
fn value_ticks_never_read_minus_zero() {
    for v in [-0.0, -1e-17, -4e-6, 1e-17, 0.0] {
        assert_eq!(value_tick(&v), "0.0", "{v:e}");
    }
    assert_eq!(value_tick(&55.2), "55.2");
    assert_eq!(value_tick(&-5.0), "-5.0");
    assert_eq!(value_tick(&0.25), "0.25");
    assert_eq!(value_tick(&40.0), "40.0");
    // A key point plotters computes on an axis from -0.11 to 0.73, which
    // its own formatter prints as "-0.0".
    assert_eq!(value_tick(&-1.3877787807814457e-17), "0.0");
    // A key point computed across zero: 0.3 − 3 × 0.1 = −5.6e-17.
    assert_eq!(value_tick(&(0.3 - 0.1 * 3.0)), "0.0");
}
