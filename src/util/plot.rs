//! Minimal line plots as PNG (training curves, speed/accuracy curves): axes,
//! a light grid, one polyline per series, numeric tick labels in a tiny
//! built-in 3x5 font, optional log-scale y. No system fonts needed.

use image::{Rgb, RgbImage};
use std::path::Path;

pub struct Series {
    pub name: String,
    pub color: [u8; 3],
    pub points: Vec<(f64, f64)>,
}

pub const PALETTE: [[u8; 3]; 6] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
];

/// 3x5 glyphs for `0-9 . - e`, rows top to bottom, 3 bits each.
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        'e' => [0, 7, 7, 4, 7],
        _ => return None,
    })
}

fn text(img: &mut RgbImage, x: i32, y: i32, s: &str, scale: i32) {
    let mut cx = x;
    for c in s.chars() {
        if let Some(g) = glyph(c) {
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                put(
                                    img,
                                    cx + col * scale + dx,
                                    y + row as i32 * scale + dy,
                                    [40, 40, 40],
                                );
                            }
                        }
                    }
                }
            }
        }
        cx += 4 * scale;
    }
}

fn put(img: &mut RgbImage, x: i32, y: i32, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

fn line(img: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3]) {
    let steps = ((x1 - x0).abs().max((y1 - y0).abs()) * 2.0).ceil().max(1.0) as i32;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
            put(img, x as i32 + dx, y as i32 + dy, c);
        }
    }
}

fn label(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e4) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Writes the plot (atomically). Non-finite points (and y <= 0 on a log
/// axis) are skipped.
pub fn write_line_plot(path: &Path, series: &[Series], log_y: bool) -> anyhow::Result<()> {
    let (w, h) = (720u32, 440u32);
    let (left, right, top, bottom) = (70.0, 20.0, 20.0, 40.0);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let ty = |y: f64| if log_y { y.log10() } else { y };
    let valid = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0);
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(valid)
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in &pts {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(ty(*y));
        y1 = y1.max(ty(*y));
    }
    if pts.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let pw = w as f64 - left - right;
    let ph = h as f64 - top - bottom;
    let sx = |x: f64| left + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| top + (1.0 - (ty(y) - y0) / (y1 - y0)) * ph;
    for i in 0..=5 {
        let f = i as f64 / 5.0;
        let gx = left + f * pw;
        let gy = top + f * ph;
        line(&mut img, (gx, top), (gx, top + ph), [230, 230, 230]);
        line(&mut img, (left, gy), (left + pw, gy), [230, 230, 230]);
        text(
            &mut img,
            gx as i32 - 10,
            (top + ph) as i32 + 8,
            &label(x0 + f * (x1 - x0)),
            2,
        );
        let yv = y1 - f * (y1 - y0);
        let yv = if log_y { 10f64.powf(yv) } else { yv };
        text(&mut img, 4, gy as i32 - 5, &label(yv), 2);
    }
    line(&mut img, (left, top), (left, top + ph), [0, 0, 0]);
    line(&mut img, (left, top + ph), (left + pw, top + ph), [0, 0, 0]);
    for s in series {
        let p: Vec<(f64, f64)> = s.points.iter().copied().filter(valid).collect();
        for pair in p.windows(2) {
            line(
                &mut img,
                (sx(pair[0].0), sy(pair[0].1)),
                (sx(pair[1].0), sy(pair[1].1)),
                s.color,
            );
        }
        for q in &p {
            for dy in -2..=2 {
                for dx in -2..=2 {
                    put(&mut img, sx(q.0) as i32 + dx, sy(q.1) as i32 + dy, s.color);
                }
            }
        }
    }
    crate::util::atomic_write(path, |tmp| {
        Ok(img.save_with_format(tmp, image::ImageFormat::Png)?)
    })
}
