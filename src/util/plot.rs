//! Line plots as PNG (training curves, speed/accuracy curves), drawn with
//! plotters: a title, titled axes with units, a legend naming each series,
//! round ticks, log axes where a range spans decades, and optional labels
//! at the points (e.g. each r0). The font is embedded (egui's Ubuntu
//! Light), so no system fonts are needed.

use anyhow::{anyhow, Context as _};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

pub struct Series {
    pub name: String,
    pub color: [u8; 3],
    pub points: Vec<(f64, f64)>,
    /// A label per point (drawn next to it), or empty for none.
    pub labels: Vec<String>,
}

impl Series {
    pub fn new(name: impl Into<String>, color: [u8; 3], points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            color,
            points,
            labels: Vec::new(),
        }
    }
}

pub const PALETTE: [[u8; 3]; 6] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
];

/// What to draw: the series and the words around them.
pub struct Plot<'a> {
    pub title: &'a str,
    /// Axis titles, with units.
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: &'a [Series],
    /// Log axes: None picks log where the positive data spans >= 10x.
    pub log_x: Option<bool>,
    pub log_y: Option<bool>,
}

const SIZE: (u32, u32) = (1000, 560);
const LEGEND_WIDTH: u32 = 220;
const FONT: &str = "sans-serif";

fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded plot font does not load"))
    }
}

/// A round, short tick label: 0.5, 20, 1500, 2e-4.
pub fn tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.1e}");
        return s.replace(".0e", "e");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// Finite points (and positive ones on a log axis).
fn usable(p: &(f64, f64), log_x: bool, log_y: bool) -> bool {
    p.0.is_finite() && p.1.is_finite() && (!log_x || p.0 > 0.0) && (!log_y || p.1 > 0.0)
}

/// The data range of one coordinate, padded (multiplicatively on a log axis).
fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (0.1, 1.0) } else { (0.0, 1.0) };
    }
    if log {
        let (lo, hi) = if hi / lo < 1.01 {
            (lo / 2.0, hi * 2.0)
        } else {
            (lo, hi)
        };
        (lo / 1.25, hi * 1.25)
    } else {
        let pad = if hi > lo {
            (hi - lo) * 0.06
        } else {
            lo.abs().max(1.0) * 0.5
        };
        (lo - pad, hi + pad)
    }
}

fn spans_decades(values: impl Iterator<Item = f64>) -> bool {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in values.filter(|v| v.is_finite() && *v > 0.0) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    lo.is_finite() && hi / lo >= 10.0
}

/// Writes the plot (atomically). Non-finite points, and points <= 0 on a
/// log axis, are left out.
pub fn write_line_plot(path: &Path, plot: &Plot<'_>) -> anyhow::Result<()> {
    register_font()?;
    let all = || plot.series.iter().flat_map(|s| s.points.iter().copied());
    let log_x = plot
        .log_x
        .unwrap_or_else(|| spans_decades(all().map(|p| p.0)));
    let log_y = plot
        .log_y
        .unwrap_or_else(|| spans_decades(all().map(|p| p.1)));
    let kept = || all().filter(|p| usable(p, log_x, log_y));
    let (x0, x1) = range(kept().map(|p| p.0), log_x);
    let (y0, y1) = range(kept().map(|p| p.1), log_y);
    let (w, h) = SIZE;
    let mut pixels = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        // The legend gets a column of its own: it never hides a point.
        let (chart_area, legend_area) = root.split_horizontally(w - LEGEND_WIDTH);
        let logs = (log_x, log_y);
        // Log axes tick at 1, 2, 5 x 10^k (plotters' own: powers of 10 only).
        let lx = || (x0..x1).log_scale().with_key_points(ticks_125(x0, x1));
        let ly = || (y0..y1).log_scale().with_key_points(ticks_125(y0, y1));
        let drawn = match logs {
            (false, false) => draw(&chart_area, plot, x0..x1, y0..y1, logs),
            (true, false) => draw(&chart_area, plot, lx(), y0..y1, logs),
            (false, true) => draw(&chart_area, plot, x0..x1, ly(), logs),
            (true, true) => draw(&chart_area, plot, lx(), ly(), logs),
        }
        .and_then(|()| legend(&legend_area, plot.series));
        drawn.map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        root.present()
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    }
    let img = image::RgbImage::from_raw(w, h, pixels).context("plot buffer size")?;
    crate::util::atomic_write(path, |tmp| {
        Ok(img.save_with_format(tmp, image::ImageFormat::Png)?)
    })
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// 1, 2, 5 x 10^k within [lo, hi] (both > 0).
fn ticks_125(lo: f64, hi: f64) -> Vec<f64> {
    let mut ticks = Vec::new();
    let mut decade = 10f64.powf(lo.log10().floor());
    while decade <= hi {
        for m in [1.0, 2.0, 5.0] {
            let t = decade * m;
            if (lo..=hi).contains(&t) {
                ticks.push(t);
            }
        }
        decade *= 10.0;
    }
    ticks
}

/// One line and name per series, top to bottom.
fn legend(area: &DrawingArea<BitMapBackend<'_>, Shift>, series: &[Series]) -> DrawResult {
    for (i, s) in series.iter().enumerate() {
        let color = RGBColor(s.color[0], s.color[1], s.color[2]);
        let y = 60 + 24 * i as i32;
        area.draw(&PathElement::new(
            vec![(4, y), (30, y)],
            color.stroke_width(3),
        ))?;
        area.draw(&Circle::new((17, y), 4, color.filled()))?;
        area.draw(&Text::new(s.name.clone(), (38, y - 8), (FONT, 15)))?;
    }
    Ok(())
}

fn draw<X, Y>(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    plot: &Plot<'_>,
    x: X,
    y: Y,
    (log_x, log_y): (bool, bool),
) -> DrawResult
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(root)
        .caption(plot.title, (FONT, 24))
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(84)
        .build_cartesian_2d(x, y)?;
    let with_scale = |label: &str, log: bool| {
        if log {
            format!("{label} (log scale)")
        } else {
            label.to_string()
        }
    };
    chart
        .configure_mesh()
        .x_desc(with_scale(plot.x_label, log_x))
        .y_desc(with_scale(plot.y_label, log_y))
        .axis_desc_style((FONT, 17))
        .label_style((FONT, 14))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .x_labels(8)
        .y_labels(8)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    for s in plot.series {
        let color = RGBColor(s.color[0], s.color[1], s.color[2]);
        let points: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| usable(p, log_x, log_y))
            .collect();
        chart.draw_series(LineSeries::new(
            points.iter().copied(),
            color.stroke_width(2),
        ))?;
        chart.draw_series(points.iter().map(|p| Circle::new(*p, 4, color.filled())))?;
        let labelled = s
            .points
            .iter()
            .zip(&s.labels)
            .filter(|(p, _)| usable(p, log_x, log_y));
        chart.draw_series(labelled.map(|(p, text)| {
            EmptyElement::at(*p)
                + Text::new(text.clone(), (6, -16), (FONT, 13).into_font().color(&color))
        }))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short_and_round() {
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(20.0), "20");
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(tick(1500.0), "1500");
        assert_eq!(tick(0.0005), "5e-4");
        assert_eq!(tick(2.0e6), "2e6");
    }

    #[test]
    fn log_ticks_are_1_2_5() {
        assert_eq!(ticks_125(40.0, 900.0), vec![50.0, 100.0, 200.0, 500.0]);
        assert_eq!(ticks_125(0.004, 0.012), vec![0.005, 0.01]);
    }

    #[test]
    fn decades_pick_a_log_axis() {
        assert!(spans_decades([1.0, 57.0, 386.0].into_iter()));
        assert!(!spans_decades([2.0, 9.0].into_iter()));
        // Non-positive values never make an axis logarithmic.
        assert!(!spans_decades([0.0, -5.0, 3.0].into_iter()));
    }

    #[test]
    fn a_plot_has_text_lines_and_a_legend() {
        let dir = std::env::temp_dir().join(format!("deeplight-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.png");
        let mut s = Series::new(
            "ao ours",
            PALETTE[0],
            vec![(2.0, 0.1), (20.0, 0.05), (400.0, 0.01)],
        );
        s.labels = vec!["r0 0.05".into(), "r0 0.03".into(), "r0 0.01".into()];
        let t = Series::new("ao ss", PALETTE[1], vec![(5.0, f64::NAN), (8.0, 0.02)]);
        write_line_plot(
            &path,
            &Plot {
                title: "speed / accuracy: ao",
                x_label: "GPU time per frame (ms)",
                y_label: "2D MSE",
                series: &[s, t],
                log_x: None,
                log_y: None,
            },
        )
        .unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        let coloured = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        // Both series are drawn (the NaN point left out), and dark text
        // (title, ticks, axis titles) is there.
        assert!(coloured(PALETTE[0]) > 200, "{}", coloured(PALETTE[0]));
        assert!(coloured(PALETTE[1]) > 20, "{}", coloured(PALETTE[1]));
        let dark = img.pixels().filter(|p| p.0.iter().all(|&v| v < 80)).count();
        assert!(dark > 2000, "{dark} dark pixels");
        // The legend column (right of the chart) names the series.
        let legend_ink = (SIZE.0 - LEGEND_WIDTH..SIZE.0)
            .flat_map(|x| (0..SIZE.1).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0 == PALETTE[1])
            .count();
        assert!(legend_ink > 30, "{legend_ink}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
