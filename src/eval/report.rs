//! The evaluation report: `results.json` (the [`Report`], serde), a
//! markdown rendering `report.md`, the speed/accuracy curve as `curve.csv`
//! and one `curve-<effect>.png` per effect, and comparison grids (PNG)
//! linked from the markdown.
//! Every file is written atomically.

use super::grid::{write_comparison_grid, Tile};
use super::Mask;
use crate::util::plot::{write_line_plot, Plot, Series, PALETTE};
use anyhow::{bail, ensure, Context as _, Result};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

pub const RESULTS_JSON: &str = "results.json";
pub const REPORT_MD: &str = "report.md";
pub const CURVE_CSV: &str = "curve.csv";
/// The speed/accuracy plot of one effect.
pub fn curve_png(effect: &str) -> String {
    format!("curve-{effect}.png")
}

/// What was evaluated, and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ReportMeta {
    pub title: String,
    pub scene: String,
    pub device: String,
    pub width: u32,
    pub height: u32,
    /// Pixels per degree used for FLIP.
    pub flip_ppd: f64,
    /// The error on the y axis of the speed/accuracy curve, e.g. "2D MSE".
    pub curve_metric: String,
    /// Free-form lines, rendered as a list.
    pub notes: Vec<String>,
}

/// Table 1: GPU time per frame and GPU memory, per effect and method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingRow {
    pub effect: String,
    pub method: String,
    /// Frames measured (warm-up excluded).
    pub frames: u32,
    pub gpu_ms_median: f64,
    pub gpu_ms_min: f64,
    pub gpu_ms_max: f64,
    /// GPU memory of the method's resources, MB (10^6 bytes).
    pub gpu_memory_mb: Option<f64>,
    /// Median GPU time of the whole frame (raster passes included), ms.
    #[serde(default)]
    pub frame_ms_median: Option<f64>,
}

impl TimingRow {
    /// Median (mean of the two middle values for an even count), min and
    /// max of per-frame GPU times in ms.
    pub fn from_samples(
        effect: &str,
        method: &str,
        gpu_ms: &[f64],
        gpu_memory_mb: Option<f64>,
    ) -> Result<TimingRow> {
        ensure!(!gpu_ms.is_empty(), "{effect}/{method}: no frame times");
        if let Some(v) = gpu_ms.iter().find(|v| !v.is_finite()) {
            bail!("{effect}/{method}: frame time {v} is not finite");
        }
        let mut s = gpu_ms.to_vec();
        s.sort_by(|a, b| a.total_cmp(b));
        let n = s.len();
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            (s[n / 2 - 1] + s[n / 2]) / 2.0
        };
        Ok(TimingRow {
            effect: effect.into(),
            method: method.into(),
            frames: n as u32,
            gpu_ms_median: median,
            gpu_ms_min: s[0],
            gpu_ms_max: s[n - 1],
            gpu_memory_mb,
            frame_ms_median: None,
        })
    }
}

/// Table 2: the point hierarchy per r0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelRow {
    pub effect: String,
    pub r0: f64,
    /// Points in level L0.
    pub l0_points: u64,
    /// GPU time of the 3D network pass (f3D), ms.
    pub f3d_ms: f64,
    /// GPU time of the 2D network pass (f2D), ms.
    pub f2d_ms: f64,
}

/// Table 3: accuracy per effect and method (lower is better everywhere).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccuracyRow {
    pub effect: String,
    pub method: String,
    /// The scene of a per-scene row; `None` for the mean over all scenes
    /// of the effect (Table 3).
    #[serde(default)]
    pub scene: Option<String>,
    /// MSE at the points (methods with a 3D stage only).
    pub mse_3d: Option<f64>,
    /// MSE of the linear images over the mask.
    pub mse_2d: f64,
    /// MSE of the tone-mapped images over the mask.
    pub mse_2d_tonemapped: Option<f64>,
    pub dssim: f64,
    pub flip: f64,
}

/// Temporal stability per effect and method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemporalRow {
    pub effect: String,
    pub method: String,
    /// The clip (None in reports written before every clip was measured).
    #[serde(default)]
    pub scene: Option<String>,
    pub temporal_error: f64,
    pub flicker: f64,
    /// Flicker of the reference sequence (what the method should match).
    pub reference_flicker: Option<f64>,
    /// Flicker between two renders of the same frame (static camera, scene
    /// and light), where the reference has none.
    #[serde(default)]
    pub static_flicker: Option<f64>,
    /// Temporal error of a second reference (another seed) against the
    /// first: the part of every method's temporal error that is the
    /// reference's own noise.
    #[serde(default)]
    pub reference_floor: Option<f64>,
    /// (eps in keyframes, mean |change|) with only the animation time
    /// advanced by eps (static camera and light).
    #[serde(default)]
    pub eps_flicker: Vec<[f64; 2]>,
}

/// One point of the speed/accuracy curve (one series per effect and
/// method, usually one point per r0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub effect: String,
    pub method: String,
    pub r0: Option<f64>,
    pub gpu_ms: f64,
    /// The error named by `ReportMeta::curve_metric`.
    pub error: f64,
}

/// A PNG grid linked from report.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridEntry {
    /// Path relative to the report folder.
    pub file: String,
    pub caption: String,
    /// Tile labels, row by row, left to right.
    pub rows: Vec<Vec<String>>,
}

/// Everything `deeplight eval` reports; serialised as results.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Report {
    pub meta: ReportMeta,
    pub timings: Vec<TimingRow>,
    pub levels: Vec<LevelRow>,
    pub accuracy: Vec<AccuracyRow>,
    /// The reference's own noise per scene: a second reference (another
    /// seed) scored against the first, as a method would be.
    #[serde(default)]
    pub reference_floor: Vec<FloorRow>,
    pub temporal: Vec<TemporalRow>,
    pub curve: Vec<CurvePoint>,
    pub grids: Vec<GridEntry>,
}

/// The metrics of Table 3 for a second reference against the first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloorRow {
    pub effect: String,
    pub scene: String,
    pub mse_2d: f64,
    pub dssim: f64,
    pub flip: f64,
}

impl Report {
    /// Errors on the first non-finite number (JSON cannot hold NaN/inf).
    pub fn validate(&self) -> Result<()> {
        let mut bad: Vec<String> = Vec::new();
        let mut chk = |what: String, v: f64| {
            if !v.is_finite() {
                bad.push(format!("{what} = {v}"));
            }
        };
        chk("meta.flip_ppd".into(), self.meta.flip_ppd);
        for r in &self.timings {
            let k = format!("Table 1 {}/{}", r.effect, r.method);
            chk(format!("{k} median"), r.gpu_ms_median);
            chk(format!("{k} min"), r.gpu_ms_min);
            chk(format!("{k} max"), r.gpu_ms_max);
            if let Some(m) = r.gpu_memory_mb {
                chk(format!("{k} memory"), m);
            }
            if let Some(m) = r.frame_ms_median {
                chk(format!("{k} frame"), m);
            }
        }
        for r in &self.levels {
            let k = format!("Table 2 {} r0 {}", r.effect, r.r0);
            chk(format!("{k} r0"), r.r0);
            chk(format!("{k} f3D"), r.f3d_ms);
            chk(format!("{k} f2D"), r.f2d_ms);
        }
        for r in &self.accuracy {
            let k = match &r.scene {
                Some(sc) => format!("Table 3 {}/{} ({sc})", r.effect, r.method),
                None => format!("Table 3 {}/{}", r.effect, r.method),
            };
            if let Some(v) = r.mse_3d {
                chk(format!("{k} 3D MSE"), v);
            }
            chk(format!("{k} 2D MSE"), r.mse_2d);
            if let Some(v) = r.mse_2d_tonemapped {
                chk(format!("{k} tone-mapped 2D MSE"), v);
            }
            chk(format!("{k} DSSIM"), r.dssim);
            chk(format!("{k} FLIP"), r.flip);
        }
        for f in &self.reference_floor {
            let k = format!("reference floor {}/{}", f.effect, f.scene);
            chk(format!("{k} 2D MSE"), f.mse_2d);
            chk(format!("{k} DSSIM"), f.dssim);
            chk(format!("{k} FLIP"), f.flip);
        }
        for r in &self.temporal {
            let k = match &r.scene {
                Some(sc) => format!("temporal {}/{} ({sc})", r.effect, r.method),
                None => format!("temporal {}/{}", r.effect, r.method),
            };
            chk(format!("{k} error"), r.temporal_error);
            chk(format!("{k} flicker"), r.flicker);
            if let Some(v) = r.reference_flicker {
                chk(format!("{k} reference flicker"), v);
            }
            if let Some(v) = r.static_flicker {
                chk(format!("{k} static flicker"), v);
            }
            if let Some(v) = r.reference_floor {
                chk(format!("{k} reference floor"), v);
            }
            for [eps, v] in &r.eps_flicker {
                chk(format!("{k} eps-flicker at {eps}"), *v);
            }
        }
        for p in &self.curve {
            let k = format!("curve {}/{}", p.effect, p.method);
            if let Some(r0) = p.r0 {
                chk(format!("{k} r0"), r0);
            }
            chk(format!("{k} ms"), p.gpu_ms);
            chk(format!("{k} error"), p.error);
        }
        if let Some(first) = bad.first() {
            bail!(
                "report: {first} is not a finite number ({} such values)",
                bad.len()
            );
        }
        Ok(())
    }

    pub fn to_json(&self) -> Result<String> {
        self.validate()?;
        Ok(serde_json::to_string_pretty(self)?)
    }

    pub fn from_json(s: &str) -> Result<Report> {
        Ok(serde_json::from_str(s)?)
    }

    pub fn read_json(path: &Path) -> Result<Report> {
        let s = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        Report::from_json(&s).with_context(|| format!("{}: not a deeplight report", path.display()))
    }

    /// Writes results.json, report.md and (when the curve has points)
    /// curve.csv and one curve-<effect>.png per effect into `dir` (created
    /// if missing).
    pub fn write(&self, dir: &Path) -> Result<()> {
        let json = self.to_json()?;
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create the report folder", dir.display()))?;
        if !self.curve.is_empty() {
            let csv = self.curve_csv();
            crate::util::atomic_write(&dir.join(CURVE_CSV), |tmp| Ok(std::fs::write(tmp, csv)?))?;
            for effect in self.curve_effects() {
                let series = self.curve_series(&effect);
                let metric = if self.meta.curve_metric.is_empty() {
                    "error"
                } else {
                    &self.meta.curve_metric
                };
                let title = format!("speed / accuracy: {effect} (lower left is better)");
                let y_label = format!("{metric} against the reference");
                write_line_plot(
                    &dir.join(curve_png(&effect)),
                    &Plot {
                        title: &title,
                        x_label: "GPU time per frame (ms)",
                        y_label: &y_label,
                        series: &series,
                        log_x: None,
                        log_y: None,
                    },
                )?;
            }
        }
        let md = self.to_markdown();
        crate::util::atomic_write(&dir.join(REPORT_MD), |tmp| Ok(std::fs::write(tmp, md)?))?;
        crate::util::atomic_write(&dir.join(RESULTS_JSON), |tmp| {
            Ok(std::fs::write(tmp, json)?)
        })
    }

    /// Writes the comparison grid of `tiles` (tone-mapped; the last one is
    /// the reference, see `grid::comparison_rows`) as `dir/file` and links
    /// it from the report.
    pub fn add_comparison_grid(
        &mut self,
        dir: &Path,
        file: &str,
        caption: &str,
        tiles: &[Tile],
        mask: &Mask,
    ) -> Result<()> {
        ensure!(
            !file.is_empty() && !file.contains(['/', '\\']) && file.ends_with(".png"),
            "grid file name '{file}': use a plain name ending in .png"
        );
        let ppd = if self.meta.flip_ppd > 0.0 {
            self.meta.flip_ppd
        } else {
            super::FLIP_DEFAULT_PPD
        };
        let rows = write_comparison_grid(&dir.join(file), tiles, mask, ppd)?;
        self.grids.retain(|g| g.file != file);
        self.grids.push(GridEntry {
            file: file.into(),
            caption: caption.into(),
            rows,
        });
        Ok(())
    }

    /// `effect,method,r0,gpu_ms,error`, one line per curve point.
    pub fn curve_csv(&self) -> String {
        let mut s = String::from("effect,method,r0,gpu_ms,error\n");
        for p in &self.curve {
            let _ = writeln!(
                s,
                "{},{},{},{},{}",
                csv_field(&p.effect),
                csv_field(&p.method),
                p.r0.map_or(String::new(), |r| r.to_string()),
                p.gpu_ms,
                p.error
            );
        }
        s
    }

    /// The effects of the curve, in order of first appearance.
    fn curve_effects(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for p in &self.curve {
            if !v.contains(&p.effect) {
                v.push(p.effect.clone());
            }
        }
        v
    }

    /// One series per method of `effect` in order of first appearance, its
    /// points (labelled with their r0) sorted by GPU time. The plot picks
    /// log axes where the data spans a factor 10.
    fn curve_series(&self, effect: &str) -> Vec<Series> {
        let mut series: Vec<Series> = Vec::new();
        let points: Vec<&CurvePoint> = self.curve.iter().filter(|p| p.effect == effect).collect();
        for p in &points {
            let name = series_name(&p.effect, &p.method);
            let i = match series.iter().position(|s| s.name == name) {
                Some(i) => i,
                None => {
                    series.push(Series::new(
                        name,
                        PALETTE[series.len() % PALETTE.len()],
                        Vec::new(),
                    ));
                    series.len() - 1
                }
            };
            series[i].points.push((p.gpu_ms, p.error));
            series[i]
                .labels
                .push(p.r0.map_or(String::new(), |r| format!("r0 {r:.3}")));
        }
        for s in &mut series {
            let mut pairs: Vec<((f64, f64), String)> =
                s.points.drain(..).zip(s.labels.drain(..)).collect();
            pairs.sort_by(|a, b| a.0 .0.total_cmp(&b.0 .0));
            (s.points, s.labels) = pairs.into_iter().unzip();
        }
        series
    }

    /// All tables as markdown, with units; the best value per effect is in
    /// bold in Table 3 and the temporal table (lower is better). Links are
    /// relative to the report folder.
    pub fn to_markdown(&self) -> String {
        self.to_markdown_linked("")
    }

    /// [`Report::to_markdown`] with `prefix` before every link (for a copy
    /// of the markdown outside the report folder, e.g. `results/`).
    pub fn to_markdown_linked(&self, prefix: &str) -> String {
        let m = &self.meta;
        let mut s = String::new();
        let title = if m.title.is_empty() {
            "deeplight evaluation"
        } else {
            &m.title
        };
        let _ = writeln!(s, "# {}\n", md(title));
        let _ = writeln!(
            s,
            "Scene: {} · device: {} · resolution: {}x{} px · FLIP at {:.2} pixels per degree.\n",
            md_or_dash(&m.scene),
            md_or_dash(&m.device),
            m.width,
            m.height,
            m.flip_ppd
        );
        let _ = writeln!(
            s,
            "Images are compared over the pixels that see the object or the ground. \
             Tone mapping (DSSIM, FLIP, tone-mapped MSE, grids): linear scale taking the \
             reference's 0.9 luminance percentile to 1.0, then gamma 1.6, clamped to [0, 1]. \
             Definitions: docs/evaluation.md.\n"
        );
        for n in &m.notes {
            let _ = writeln!(s, "* {}", md(n));
        }
        if !m.notes.is_empty() {
            s.push('\n');
        }

        s.push_str(&self.summary_markdown());

        // Table 1.
        s.push_str("## Table 1: GPU time and memory\n\n");
        if self.timings.is_empty() {
            s.push_str("(no data)\n\n");
        } else {
            s.push_str(
                "| Effect | Method | Frames | GPU median (ms) | GPU min (ms) | GPU max (ms) | GPU memory (MB) | Frame median (ms) |\n\
                 |---|---|--:|--:|--:|--:|--:|--:|\n",
            );
            for r in &self.timings {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {} | {} |",
                    md(&r.effect),
                    md(&r.method),
                    r.frames,
                    r.gpu_ms_median,
                    r.gpu_ms_min,
                    r.gpu_ms_max,
                    r.gpu_memory_mb.map_or("–".into(), |v| format!("{v:.1}")),
                    r.frame_ms_median.map_or("–".into(), |v| format!("{v:.3}"))
                );
            }
            s.push('\n');
        }

        // Table 2.
        s.push_str("## Table 2: Point hierarchy and network passes per r0\n\n");
        if self.levels.is_empty() {
            s.push_str("(no data)\n\n");
        } else {
            s.push_str(
                "| Effect | r0 (world units) | L0 points | f3D (ms) | f2D (ms) |\n|---|--:|--:|--:|--:|\n",
            );
            for r in &self.levels {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {:.3} | {:.3} |",
                    md(&r.effect),
                    r.r0,
                    r.l0_points,
                    r.f3d_ms,
                    r.f2d_ms
                );
            }
            s.push('\n');
        }

        // Table 3.
        s.push_str("## Table 3: Accuracy\n\n");
        let means: Vec<&AccuracyRow> = self.accuracy.iter().filter(|r| r.scene.is_none()).collect();
        let per_scene: Vec<&AccuracyRow> =
            self.accuracy.iter().filter(|r| r.scene.is_some()).collect();
        if means.is_empty() {
            s.push_str("(no data)\n\n");
        } else {
            s.push_str(
                "Lower is better; the best value per effect is in bold. 3D MSE: at the points \
                 (methods with a 3D stage). 2D MSE: linear images. DSSIM = (1 - SSIM) / 2 and \
                 FLIP (LDR) on the tone-mapped images; all unitless. Image metrics are means \
                 over the scenes of the effect.\n\n",
            );
            accuracy_table(&mut s, &means, false);
        }
        if !per_scene.is_empty() {
            s.push_str("### Per scene\n\n");
            accuracy_table(&mut s, &per_scene, true);
        }
        if !self.reference_floor.is_empty() {
            s.push_str(
                "### Reference noise floor\n\n\
                 A second reference of each scene (another seed) scored against the first: the \
                 part of every method's error that is the reference's own noise. Where ours' \
                 value is not well above it (ours / floor), the reference needs more samples.\n\n\
                 | Effect | Scene | 2D MSE | DSSIM | FLIP | ours / floor (2D MSE) | ours / floor (DSSIM) |\n\
                 |---|---|--:|--:|--:|--:|--:|\n",
            );
            for f in &self.reference_floor {
                let ours = per_scene.iter().find(|r| {
                    r.effect == f.effect && r.method == OURS && r.scene.as_deref() == Some(&f.scene)
                });
                let ratio = |a: Option<f64>, b: f64| match a {
                    Some(a) if b > 0.0 => format!("{:.1}", a / b),
                    _ => "–".into(),
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    md(&f.effect),
                    md(&f.scene),
                    sci(f.mse_2d),
                    sci(f.dssim),
                    sci(f.flip),
                    ratio(ours.map(|r| r.mse_2d), f.mse_2d),
                    ratio(ours.map(|r| r.dssim), f.dssim)
                );
            }
            s.push('\n');
        }

        // Temporal.
        s.push_str("## Temporal stability\n\n");
        if self.temporal.is_empty() {
            s.push_str("(no data)\n\n");
        } else {
            s.push_str(
                "Mean over frames t >= 1, masked pixels and channels, on linear values: temporal \
                 error `|(I_t - I_{t-1}) - (R_t - R_{t-1})|` (lower is better, best per effect and \
                 clip in bold); reference floor: the same for a second reference (another seed), \
                 the reference's own share of every method's error; flicker `|I_t - I_{t-1}|` \
                 (compare with the reference's); eps-flicker: mean |change| when only the \
                 animation time advances by eps keyframes (it should shrink with eps); static \
                 flicker: two renders of one frame.\n\n\
                 | Effect | Clip | Method | Temporal error | Reference floor | Flicker | Reference flicker | Eps-flicker | Static flicker |\n\
                 |---|---|---|--:|--:|--:|--:|---|--:|\n",
            );
            let rows = &self.temporal;
            for r in rows {
                let best = best_in_group(
                    rows,
                    |x| x.effect == r.effect && x.scene == r.scene,
                    |x| Some(x.temporal_error),
                );
                let eps = if r.eps_flicker.is_empty() {
                    "–".to_string()
                } else {
                    r.eps_flicker
                        .iter()
                        .map(|[e, f]| format!("{e}: {}", sci(*f)))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    md(&r.effect),
                    md(r.scene.as_deref().unwrap_or("–")),
                    md(&r.method),
                    cell(Some(r.temporal_error), best, sci),
                    r.reference_floor.map_or("–".into(), sci),
                    sci(r.flicker),
                    r.reference_flicker.map_or("–".into(), sci),
                    eps,
                    r.static_flicker.map_or("–".into(), sci)
                );
            }
            s.push('\n');
        }

        // Curve.
        s.push_str("## Speed/accuracy curve\n\n");
        if self.curve.is_empty() {
            s.push_str("(no data)\n\n");
        } else {
            let metric = if m.curve_metric.is_empty() {
                "error"
            } else {
                &m.curve_metric
            };
            let _ = writeln!(
                s,
                "x: GPU time per frame (ms), y: {}; one plot per effect, each method a \
                 line through its r0 presets (labelled), log axes where the values span \
                 a factor 10. Data: [{CURVE_CSV}]({prefix}{CURVE_CSV}).\n",
                md(metric)
            );
            for effect in self.curve_effects() {
                let _ = writeln!(
                    s,
                    "### {}\n\n![speed/accuracy curve, {}]({prefix}{})\n",
                    md(&effect),
                    md(&effect),
                    curve_png(&effect)
                );
            }
        }

        // Grids.
        s.push_str("## Images\n\n");
        if self.grids.is_empty() {
            s.push_str("(no data)\n\n");
        }
        for g in &self.grids {
            let _ = writeln!(s, "### {}\n", md_or_dash(&g.caption));
            let _ = writeln!(s, "![{}]({prefix}{})\n", md(&g.caption), g.file);
            for (i, row) in g.rows.iter().enumerate() {
                let labels: Vec<String> = row.iter().map(|l| md(l)).collect();
                let _ = writeln!(s, "* Row {}, left to right: {}", i + 1, labels.join(" | "));
            }
            s.push('\n');
        }
        s.push_str(PAPER_TABLES);
        s
    }

    /// Wins and losses of `ours` against every other method: one
    /// comparison per effect, metric (3D MSE, 2D MSE, DSSIM, FLIP of the
    /// scene means, temporal error) and method where both have a value.
    /// Ties (equal values) count as losses.
    pub fn comparisons(&self) -> Vec<Comparison> {
        type Col = fn(&AccuracyRow) -> Option<f64>;
        let cols: [(&str, Col); 4] = [
            ("3D MSE", |r| r.mse_3d),
            ("2D MSE", |r| Some(r.mse_2d)),
            ("DSSIM", |r| Some(r.dssim)),
            ("FLIP", |r| Some(r.flip)),
        ];
        let mut out = Vec::new();
        let means: Vec<&AccuracyRow> = self.accuracy.iter().filter(|r| r.scene.is_none()).collect();
        for ours in means.iter().filter(|r| r.method == OURS) {
            for other in means
                .iter()
                .filter(|r| r.effect == ours.effect && r.method != OURS)
            {
                for (metric, col) in cols {
                    if let (Some(a), Some(b)) = (col(ours), col(other)) {
                        out.push(Comparison::new(&ours.effect, &other.method, metric, a, b));
                    }
                }
            }
        }
        for ours in self.temporal.iter().filter(|r| r.method == OURS) {
            for other in self
                .temporal
                .iter()
                .filter(|r| r.effect == ours.effect && r.scene == ours.scene && r.method != OURS)
            {
                let metric = match &ours.scene {
                    Some(clip) => format!("temporal error ({clip})"),
                    None => "temporal error".into(),
                };
                out.push(Comparison::new(
                    &ours.effect,
                    &other.method,
                    &metric,
                    ours.temporal_error,
                    other.temporal_error,
                ));
            }
        }
        out
    }

    fn summary_markdown(&self) -> String {
        let c = self.comparisons();
        if c.is_empty() {
            return String::new();
        }
        let mut s = String::from("## Summary: ours against each other method\n\n");
        let wins = c.iter().filter(|c| c.ours_wins).count();
        let _ = writeln!(
            s,
            "Ours is lower (better) in **{wins} of {}** comparisons (effect x metric x method; \
             the paper: 46 of 48).\n",
            c.len()
        );
        let losses: Vec<&Comparison> = c.iter().filter(|c| !c.ours_wins).collect();
        if losses.is_empty() {
            s.push_str("No losses.\n\n");
        } else {
            s.push_str("Where ours does not win:\n\n");
            for l in losses {
                let _ = writeln!(
                    s,
                    "* {} {}: ours {} vs {} {} ({:+.1}%)",
                    md(&l.effect),
                    l.metric,
                    sci(l.ours),
                    md(&l.other_method),
                    sci(l.other),
                    l.relative_difference() * 100.0
                );
            }
            s.push('\n');
        }
        s
    }
}

/// The method whose wins `Report::comparisons` counts.
pub const OURS: &str = "ours";

/// One metric of ours against one other method.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub effect: String,
    pub other_method: String,
    pub metric: String,
    pub ours: f64,
    pub other: f64,
    pub ours_wins: bool,
}

impl Comparison {
    fn new(effect: &str, other_method: &str, metric: &str, ours: f64, other: f64) -> Self {
        Comparison {
            effect: effect.into(),
            other_method: other_method.into(),
            metric: metric.into(),
            ours,
            other,
            ours_wins: ours < other,
        }
    }

    /// `(ours - other) / other` (0 when both are 0).
    pub fn relative_difference(&self) -> f64 {
        if self.other == 0.0 {
            if self.ours == 0.0 {
                0.0
            } else {
                f64::INFINITY
            }
        } else {
            (self.ours - self.other) / self.other
        }
    }
}

/// The paper's Table 1 and Table 3 (GTX 1080, 1024 x 1024), for context.
const PAPER_TABLES: &str = "## For context: the paper's numbers\n\n\
Hermosilla et al. 2019, on an NVIDIA GTX 1080 at 1024 x 1024, their own scenes and \
network; not comparable number for number with the tables above (other device, scenes, \
reference and tone mapping), shown for the relations between methods.\n\n\
Table 1 (time, memory):\n\n\
| Method | AO | GI | SSS |\n|---|--:|--:|--:|\n\
| SS | 1.8 ms, 3.14 MB | 65.0 ms, 9.34 MB | 31.0 ms, 10.4 MB |\n\
| 2D-only | 26.5 ms, 3.25 MB | 41.7 ms, 9.61 MB | 49.6 ms, 10.6 MB |\n\
| 3D-only | 71.8 ms, 3.25 MB | 121.9 ms, 9.61 MB | 104.0 ms, 10.6 MB |\n\
| Ours | 43.3 ms, 3.25 MB | 107.6 ms, 9.61 MB | 105.6 ms, 10.6 MB |\n\n\
Table 3 (3D MSE / 2D MSE / DSSIM; ours and 3D-only share the 3D MSE by construction):\n\n\
| Method | AO | GI | SSS |\n|---|--:|--:|--:|\n\
| SS | – / .24 / .013 | – / .11 / .041 | – / .49 / .034 |\n\
| 2D-only | .086 / .25 / .015 | .062 / .15 / .043 | .0215 / .43 / .018 |\n\
| 3D-only | .073 / .21 / .014 | .047 / .12 / .043 | .0164 / .29 / .013 |\n\
| Ours | .073 / .16 / .012 | .047 / .12 / .042 | .0164 / .19 / .017 |\n";

/// Table 3 rows (with a scene column for per-scene rows); bold marks the
/// best per effect (and scene).
fn accuracy_table(s: &mut String, rows: &[&AccuracyRow], with_scene: bool) {
    if with_scene {
        s.push_str(
            "| Effect | Scene | Method | 3D MSE | 2D MSE | 2D MSE (tone-mapped) | DSSIM | FLIP |\n\
             |---|---|---|--:|--:|--:|--:|--:|\n",
        );
    } else {
        s.push_str(
            "| Effect | Method | 3D MSE | 2D MSE | 2D MSE (tone-mapped) | DSSIM | FLIP |\n\
             |---|---|--:|--:|--:|--:|--:|\n",
        );
    }
    let cols: [fn(&AccuracyRow) -> Option<f64>; 5] = [
        |r| r.mse_3d,
        |r| Some(r.mse_2d),
        |r| r.mse_2d_tonemapped,
        |r| Some(r.dssim),
        |r| Some(r.flip),
    ];
    let fmts: [fn(f64) -> String; 5] = [sci, sci, sci, fixed4, fixed4];
    for r in rows {
        let _ = write!(s, "| {} |", md(&r.effect));
        if with_scene {
            let _ = write!(s, " {} |", md(r.scene.as_deref().unwrap_or("")));
        }
        let _ = write!(s, " {} |", md(&r.method));
        for (col, fmt) in cols.iter().zip(fmts) {
            let best = best_in_group(
                rows,
                |x| x.effect == r.effect && x.scene == r.scene,
                |x| col(x),
            );
            let _ = write!(s, " {} |", cell(col(r), best, fmt));
        }
        s.push('\n');
    }
    s.push('\n');
}

fn series_name(effect: &str, method: &str) -> String {
    format!("{effect} {method}")
}

/// The smallest finite value of `col` among the rows of a group.
fn best_in_group<R>(
    rows: &[R],
    in_group: impl Fn(&R) -> bool,
    col: impl Fn(&R) -> Option<f64>,
) -> Option<f64> {
    rows.iter()
        .filter(|r| in_group(r))
        .filter_map(col)
        .filter(|v| v.is_finite())
        .reduce(f64::min)
}

fn cell(v: Option<f64>, best: Option<f64>, fmt: fn(f64) -> String) -> String {
    match v {
        None => "–".into(),
        Some(v) if Some(v) == best => format!("**{}**", fmt(v)),
        Some(v) => fmt(v),
    }
}

fn sci(v: f64) -> String {
    format!("{v:.3e}")
}

fn fixed4(v: f64) -> String {
    format!("{v:.4}")
}

/// Escapes characters that would break a table cell or start markup.
fn md(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('|', "\\|")
        .replace('*', "\\*")
        .replace(['\n', '\r'], " ")
}

fn md_or_dash(s: &str) -> String {
    if s.is_empty() {
        "–".into()
    } else {
        md(s)
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::test_util::textured;
    use crate::eval::ImageRgb;

    fn sample() -> Report {
        let mut r = Report {
            meta: ReportMeta {
                title: "Test report".into(),
                scene: "assets/scenes/bunny.toml".into(),
                device: "CPU test".into(),
                width: 16,
                height: 12,
                flip_ppd: crate::eval::FLIP_DEFAULT_PPD,
                curve_metric: "2D MSE".into(),
                notes: vec!["a note".into()],
            },
            ..Default::default()
        };
        r.timings.push(
            TimingRow::from_samples("ao", "ours", &[2.0, 1.0, 4.0, 3.0], Some(120.5)).unwrap(),
        );
        r.timings
            .push(TimingRow::from_samples("ao", "ss", &[0.5], None).unwrap());
        r.levels.push(LevelRow {
            effect: "ao".into(),
            r0: 0.05,
            l0_points: 12345,
            f3d_ms: 1.25,
            f2d_ms: 0.5,
        });
        for (method, m3, m2, d, f) in [
            ("ss", None, 0.02, 0.1, 0.3),
            ("ours", Some(0.001), 0.005, 0.05, 0.125),
            ("3d-only", Some(0.0015), 0.0075, 0.04, 0.25),
        ] {
            r.accuracy.push(AccuracyRow {
                effect: "ao".into(),
                method: method.into(),
                scene: None,
                mse_3d: m3,
                mse_2d: m2,
                mse_2d_tonemapped: Some(m2 * 2.0),
                dssim: d,
                flip: f,
            });
        }
        r.accuracy.push(AccuracyRow {
            effect: "gi".into(),
            method: "ours".into(),
            scene: None,
            mse_3d: None,
            mse_2d: 0.5,
            mse_2d_tonemapped: None,
            dssim: 0.5,
            flip: 0.5,
        });
        r.temporal.push(TemporalRow {
            effect: "ao".into(),
            method: "ours".into(),
            temporal_error: 0.0025,
            flicker: 0.01,
            reference_flicker: Some(0.0125),
            static_flicker: Some(0.0),
            scene: None,
            reference_floor: None,
            eps_flicker: Vec::new(),
        });
        for (r0, ms, e) in [(0.1, 1.0, 0.01), (0.05, 2.0, 0.004), (0.025, 4.0, 0.001)] {
            r.curve.push(CurvePoint {
                effect: "ao".into(),
                method: "ours".into(),
                r0: Some(r0),
                gpu_ms: ms,
                error: e,
            });
        }
        r
    }

    #[test]
    fn timing_rows_summarise_samples() {
        let t = TimingRow::from_samples("ao", "ours", &[2.0, 1.0, 4.0, 3.0], None).unwrap();
        assert_eq!(
            (t.gpu_ms_median, t.gpu_ms_min, t.gpu_ms_max, t.frames),
            (2.5, 1.0, 4.0, 4)
        );
        let t = TimingRow::from_samples("ao", "ours", &[5.0, 1.0, 3.0], None).unwrap();
        assert_eq!(t.gpu_ms_median, 3.0);
        assert!(TimingRow::from_samples("ao", "ours", &[], None).is_err());
        assert!(TimingRow::from_samples("ao", "ours", &[f64::NAN], None).is_err());
    }

    #[test]
    fn results_json_round_trips() {
        let dir = std::env::temp_dir().join(format!("deeplight-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut r = sample();
        let reference = textured(16, 12);
        let ours = ImageRgb::filled(16, 12, [0.5; 3]).unwrap();
        let mask = Mask::full(16, 12).unwrap();
        std::fs::create_dir_all(&dir).unwrap();
        r.add_comparison_grid(
            &dir,
            "grid-ao.png",
            "AO, frame 0",
            &[
                Tile {
                    label: "ours".into(),
                    image: ours,
                },
                Tile {
                    label: "reference".into(),
                    image: reference,
                },
            ],
            &mask,
        )
        .unwrap();
        r.write(&dir).unwrap();
        let back = Report::read_json(&dir.join(RESULTS_JSON)).unwrap();
        assert_eq!(back, r);
        for f in [REPORT_MD, CURVE_CSV, "curve-ao.png", "grid-ao.png"] {
            assert!(dir.join(f).is_file(), "{f} missing");
        }
        let csv = std::fs::read_to_string(dir.join(CURVE_CSV)).unwrap();
        assert_eq!(csv.lines().count(), 4);
        assert_eq!(csv.lines().nth(1).unwrap(), "ao,ours,0.1,1,0.01");
        let md = std::fs::read_to_string(dir.join(REPORT_MD)).unwrap();
        assert!(md.contains("![AO, frame 0](grid-ao.png)"));
        assert!(md.contains("Row 2, left to right: FLIP error: ours | FLIP scale"));
        // No temporary files left behind.
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn markdown_has_every_table_and_bolds_the_best() {
        let md = sample().to_markdown();
        for h in [
            "## Table 1: GPU time and memory",
            "| Effect | Method | Frames | GPU median (ms) | GPU min (ms) | GPU max (ms) | GPU memory (MB) | Frame median (ms) |",
            "## Table 2: Point hierarchy and network passes per r0",
            "| Effect | r0 (world units) | L0 points | f3D (ms) | f2D (ms) |",
            "## Table 3: Accuracy",
            "| Effect | Method | 3D MSE | 2D MSE | 2D MSE (tone-mapped) | DSSIM | FLIP |",
            "## Temporal stability",
            "| Effect | Clip | Method | Temporal error | Reference floor | Flicker | Reference flicker | Eps-flicker | Static flicker |",
            "| ao | – | ours | **2.500e-3** | – | 1.000e-2 | 1.250e-2 | – | 0.000e0 |",
            "## Speed/accuracy curve",
            "![speed/accuracy curve, ao](curve-ao.png)",
            "## Images",
        ] {
            assert!(md.contains(h), "missing {h}\n{md}");
        }
        // AO group: ours best in 3D/2D MSE and FLIP, 3d-only best in DSSIM.
        assert!(
            md.contains(
                "| ao | ours | **1.000e-3** | **5.000e-3** | **1.000e-2** | 0.0500 | **0.1250** |"
            ),
            "{md}"
        );
        assert!(
            md.contains("| ao | 3d-only | 1.500e-3 | 7.500e-3 | 1.500e-2 | **0.0400** | 0.2500 |"),
            "{md}"
        );
        assert!(md.contains("| ao | ss | – | 2.000e-2 |"), "{md}");
        // GI group is its own group: its only row is best.
        assert!(
            md.contains("| gi | ours | – | **5.000e-1** | – | **0.5000** | **0.5000** |"),
            "{md}"
        );
        assert!(
            md.contains("| ao | ours | 4 | 2.500 | 1.000 | 4.000 | 120.5 | – |"),
            "{md}"
        );
        assert!(md.contains("### ao\n\n![speed/accuracy curve, ao]"), "{md}");
        let empty = Report::default().to_markdown();
        assert!(empty.contains("## Table 3: Accuracy\n\n(no data)"));
    }

    #[test]
    fn summary_counts_wins_and_lists_losses() {
        let mut r = sample();
        // ao: ours vs ss on 2D MSE, DSSIM, FLIP (ss has no 3D MSE) and vs
        // 3d-only on all four; gi has only ours.
        let c = r.comparisons();
        assert_eq!(c.len(), 7, "{c:?}");
        let losses: Vec<_> = c.iter().filter(|c| !c.ours_wins).collect();
        assert_eq!(losses.len(), 1);
        assert_eq!(
            (losses[0].other_method.as_str(), losses[0].metric.as_str()),
            ("3d-only", "DSSIM")
        );
        let md = r.to_markdown();
        assert!(
            md.contains("Ours is lower (better) in **6 of 7** comparisons"),
            "{md}"
        );
        assert!(
            md.contains("* ao DSSIM: ours 5.000e-2 vs 3d-only 4.000e-2 (+25.0%)"),
            "{md}"
        );
        // A tie is not a win; per-scene rows do not count and get their own table.
        r.accuracy[1].dssim = 0.04;
        let mut scene_row = r.accuracy[1].clone();
        scene_row.scene = Some("horse".into());
        scene_row.mse_2d = 1.0;
        r.accuracy.push(scene_row);
        assert_eq!(r.comparisons().iter().filter(|c| !c.ours_wins).count(), 1);
        let md = r.to_markdown();
        assert!(md.contains("### Per scene"), "{md}");
        assert!(
            md.contains("| ao | horse | ours | **1.000e-3** | **1.000e0** |"),
            "{md}"
        );
        assert!(md.contains("the paper's numbers"));
        // Links can be prefixed for a copy outside the report folder.
        assert!(r
            .to_markdown_linked("results/")
            .contains("](results/curve-ao.png)"));
    }

    #[test]
    fn non_finite_values_are_rejected() {
        let mut r = sample();
        r.accuracy[1].flip = f64::NAN;
        let e = r.to_json().unwrap_err().to_string();
        assert!(e.contains("Table 3 ao/ours FLIP"), "{e}");
        let dir = std::env::temp_dir().join(format!("deeplight-report-bad-{}", std::process::id()));
        assert!(r.write(&dir).is_err());
        assert!(!dir.join(RESULTS_JSON).exists());
        assert!(Report::from_json("{ not json").is_err());
        let mut r = sample();
        assert!(r
            .add_comparison_grid(
                &std::env::temp_dir(),
                "../x.png",
                "c",
                &[],
                &Mask::full(1, 1).unwrap()
            )
            .is_err());
    }

    #[test]
    fn markdown_escapes_cells_and_csv_quotes() {
        assert_eq!(md("a|b*c"), "a\\|b\\*c");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}
