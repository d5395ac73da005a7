//! The markdown rendering `report.md`: every table, the summary and the paper's numbers.

use super::compare::{Comparison, OURS};
use super::{curve_png, AccuracyRow, Report, CURVE_CSV};
use std::fmt::Write as _;

impl Report {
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
        if section(
            &mut s,
            "## Table 1: GPU time and memory",
            !self.timings.is_empty(),
        ) {
            s.push_str(
                "| Effect | Method | Frames | GPU median (ms) | GPU min (ms) | GPU max (ms) | GPU memory (MB) | Frame median (ms) |\n\
                 |---|---|--:|--:|--:|--:|--:|--:|\n",
            );
            for r in &self.timings {
                table_row(
                    &mut s,
                    &[
                        md(&r.effect),
                        md(&r.method),
                        r.frames.to_string(),
                        ms(r.gpu_ms_median),
                        ms(r.gpu_ms_min),
                        ms(r.gpu_ms_max),
                        r.gpu_memory_mb.map_or("–".into(), |v| format!("{v:.1}")),
                        r.frame_ms_median.map_or("–".into(), ms),
                    ],
                );
            }
            s.push('\n');
        }

        // Table 2.
        if section(
            &mut s,
            "## Table 2: Point hierarchy and network passes per r0",
            !self.levels.is_empty(),
        ) {
            s.push_str(
                "| Effect | r0 (world units) | L0 points | f3D (ms) | f2D (ms) |\n|---|--:|--:|--:|--:|\n",
            );
            for r in &self.levels {
                table_row(
                    &mut s,
                    &[
                        md(&r.effect),
                        r.r0.to_string(),
                        r.l0_points.to_string(),
                        ms(r.f3d_ms),
                        ms(r.f2d_ms),
                    ],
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
            s.push_str(
                "### Per scene\n\n\
                 Bias: the method's mean luminance over the mask against the reference's \
                 (+10% = 10% too bright); bold within ±5%.\n\n",
            );
            accuracy_table(&mut s, &per_scene, true);
        }
        if !self.reference_floor.is_empty() {
            s.push_str(
                "### Reference noise floor\n\n\
                 A second reference of each scene (another seed) scored against the first: the \
                 part of every method's error that is the reference's own noise. Where ours' \
                 value is not well above it (ours / floor), the reference needs more samples: \
                 the last column says whether the floor is at most a third of ours' 2D MSE and \
                 DSSIM, or else about how many samples per pixel would make it so.\n\n\
                 | Effect | Scene | 2D MSE | DSSIM | FLIP | ours / floor (2D MSE) | ours / floor (DSSIM) | samples enough? |\n\
                 |---|---|--:|--:|--:|--:|--:|---|\n",
            );
            for f in &self.reference_floor {
                let ours = per_scene.iter().find(|r| {
                    r.effect == f.effect && r.method == OURS && r.scene.as_deref() == Some(&f.scene)
                });
                let ratio = |a: Option<f64>, b: f64| match a {
                    Some(a) if b > 0.0 => format!("{:.1}", a / b),
                    _ => "–".into(),
                };
                let enough = match (ours, f.spp) {
                    (Some(o), Some(spp)) => match f.spp_needed(o.mse_2d, o.dssim) {
                        None => format!("yes ({spp} spp)"),
                        Some(n) => format!("**no** ({spp} spp; about {n} needed)"),
                    },
                    _ => "–".into(),
                };
                table_row(
                    &mut s,
                    &[
                        md(&f.effect),
                        md(&f.scene),
                        sci(f.mse_2d),
                        sci(f.dssim),
                        sci(f.flip),
                        ratio(ours.map(|r| r.mse_2d), f.mse_2d),
                        ratio(ours.map(|r| r.dssim), f.dssim),
                        enough,
                    ],
                );
            }
            s.push('\n');
        }

        // Temporal.
        if section(&mut s, "## Temporal stability", !self.temporal.is_empty()) {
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
                table_row(
                    &mut s,
                    &[
                        md(&r.effect),
                        md(r.scene.as_deref().unwrap_or("–")),
                        md(&r.method),
                        cell(Some(r.temporal_error), best, sci),
                        r.reference_floor.map_or("–".into(), sci),
                        sci(r.flicker),
                        r.reference_flicker.map_or("–".into(), sci),
                        eps,
                        r.static_flicker.map_or("–".into(), sci),
                    ],
                );
            }
            s.push('\n');
        }

        // Curve.
        if section(&mut s, "## Speed/accuracy curve", !self.curve.is_empty()) {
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
        section(&mut s, "## Images", !self.grids.is_empty());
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
        let ours_bias: Vec<f64> = self
            .accuracy
            .iter()
            .filter(|r| r.method == OURS && r.scene.is_some())
            .filter_map(|r| r.bias)
            .collect();
        if !ours_bias.is_empty() {
            let within = ours_bias.iter().filter(|b| b.abs() <= BIAS_TARGET).count();
            let worst =
                ours_bias.iter().copied().fold(
                    0.0f64,
                    |w, b| {
                        if b.abs() > w.abs() {
                            b
                        } else {
                            w
                        }
                    },
                );
            let _ = writeln!(
                s,
                "Ours' mean is within 5% of the reference's on **{within} of {}** scenes \
                 (largest bias {:+.1}%).\n",
                ours_bias.len(),
                worst * 100.0
            );
        }
        let ours_scenes = || {
            self.accuracy
                .iter()
                .filter(|r| r.method == OURS && r.scene.is_some())
        };
        let parts: Vec<String> = [
            (
                "object",
                ours_scenes()
                    .filter_map(|r| r.bias_object)
                    .collect::<Vec<f64>>(),
            ),
            (
                "ground",
                ours_scenes().filter_map(|r| r.bias_ground).collect(),
            ),
        ]
        .into_iter()
        .filter(|(_, b)| !b.is_empty())
        .map(|(part, b)| {
            let within = b.iter().filter(|x| x.abs() <= BIAS_TARGET).count();
            format!("the {part}'s on {within} of {}", b.len())
        })
        .collect();
        if !parts.is_empty() {
            let _ = writeln!(
                s,
                "By part (the object's pixels alone, the ground's alone, on the scenes whose rows \
                 have them): within 5% {}.\n",
                parts.join(", ")
            );
        }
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
            "| Effect | Scene | Method | 3D MSE | 2D MSE | 2D MSE (tone-mapped) | DSSIM | FLIP | Bias | Bias: object | Bias: ground |\n\
             |---|---|---|--:|--:|--:|--:|--:|--:|--:|--:|\n",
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
        let mut cells = vec![md(&r.effect)];
        if with_scene {
            cells.push(md(r.scene.as_deref().unwrap_or("")));
        }
        cells.push(md(&r.method));
        for (col, fmt) in cols.iter().zip(fmts) {
            let best = best_in_group(
                rows,
                |x| x.effect == r.effect && x.scene == r.scene,
                |x| col(x),
            );
            cells.push(cell(col(r), best, fmt));
        }
        if with_scene {
            cells.extend([r.bias, r.bias_object, r.bias_ground].map(bias_cell));
        }
        table_row(s, &cells);
    }
    s.push('\n');
}

/// Writes one table row: `| a | b | ... |` and a newline.
fn table_row(s: &mut String, cells: &[String]) {
    s.push('|');
    for c in cells {
        let _ = write!(s, " {c} |");
    }
    s.push('\n');
}

/// Writes the heading `title`, and "(no data)" under it unless `has_data`;
/// returns `has_data` (whether the section's body follows).
fn section(s: &mut String, title: &str, has_data: bool) -> bool {
    s.push_str(title);
    s.push_str("\n\n");
    if !has_data {
        s.push_str("(no data)\n\n");
    }
    has_data
}

/// A relative bias as a signed percentage, bold within the 5% target.
fn bias_cell(bias: Option<f64>) -> String {
    match bias {
        Some(b) if b.abs() <= BIAS_TARGET => format!("**{:+.1}%**", b * 100.0),
        Some(b) => format!("{:+.1}%", b * 100.0),
        None => "–".into(),
    }
}

/// The bias the issue allows: the mean within 5% of the reference's.
const BIAS_TARGET: f64 = 0.05;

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

/// Milliseconds in the timing tables.
fn ms(v: f64) -> String {
    format!("{v:.3}")
}

fn fixed4(v: f64) -> String {
    format!("{v:.4}")
}

/// Escapes characters that would break a table cell or start markup.
pub(super) fn md(s: &str) -> String {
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
