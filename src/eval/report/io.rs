//! Report validation, JSON (de)serialisation and writing the report's files.

use super::{curve_png, GridEntry, Report, CURVE_CSV, REPORT_MD, RESULTS_JSON};
use crate::eval::grid::{write_comparison_grid, Tile};
use crate::eval::Mask;
use crate::util::plot::{write_line_plot, Plot};
use anyhow::{bail, ensure, Context as _, Result};
use std::path::Path;

impl GridEntry {
    /// Whether this grid shows `effect` (its file is `grid-<effect>-...`).
    pub fn is_of(&self, effect: &str) -> bool {
        self.file.starts_with(&format!("grid-{effect}-"))
    }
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

    /// The effects this report holds rows for, in order of appearance.
    pub fn effects(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        let all = self.accuracy.iter().map(|r| &r.effect);
        let all = all.chain(self.timings.iter().map(|r| &r.effect));
        for e in all.chain(self.temporal.iter().map(|r| &r.effect)) {
            if !out.contains(e) {
                out.push(e.clone());
            }
        }
        out
    }

    /// Takes every row of the effects `other` has and this report has not
    /// (tables, floor, temporal, curve, grids), so one effect can be
    /// evaluated again without re-running the others; returns those effects
    /// (none: an error, nothing to merge). A note names where they come from.
    /// The grid files are `other`'s: the caller copies them.
    pub fn merge_effects_from(&mut self, other: &Report, origin: &str) -> Result<Vec<String>> {
        let mine = self.effects();
        let taken: Vec<String> = other
            .effects()
            .into_iter()
            .filter(|e| !mine.contains(e))
            .collect();
        ensure!(
            !taken.is_empty(),
            "{origin}: its report has no effect that this one lacks (it has {:?}, this one {:?})",
            other.effects(),
            mine
        );
        let keep = |e: &String| taken.contains(e);
        self.timings
            .extend(other.timings.iter().filter(|r| keep(&r.effect)).cloned());
        self.levels
            .extend(other.levels.iter().filter(|r| keep(&r.effect)).cloned());
        self.accuracy
            .extend(other.accuracy.iter().filter(|r| keep(&r.effect)).cloned());
        self.reference_floor.extend(
            other
                .reference_floor
                .iter()
                .filter(|r| keep(&r.effect))
                .cloned(),
        );
        self.temporal
            .extend(other.temporal.iter().filter(|r| keep(&r.effect)).cloned());
        self.curve
            .extend(other.curve.iter().filter(|r| keep(&r.effect)).cloned());
        let grid_of = |g: &GridEntry| taken.iter().any(|e| g.is_of(e));
        self.grids
            .extend(other.grids.iter().filter(|g| grid_of(g)).cloned());
        let mut scenes: Vec<String> = self.meta.scene.split(", ").map(String::from).collect();
        // Scenes of the rows taken: still images and temporal clips (a
        // `--temporal-only` report has only the latter).
        let still = other.accuracy.iter().filter(|r| keep(&r.effect));
        let clips = other.temporal.iter().filter(|r| keep(&r.effect));
        let other_scenes = still
            .filter_map(|r| r.scene.clone())
            .chain(clips.filter_map(|r| r.scene.clone()));
        for s in other_scenes {
            if !scenes.contains(&s) {
                scenes.push(s);
            }
        }
        scenes.retain(|s| !s.is_empty());
        scenes.sort();
        self.meta.scene = scenes.join(", ");
        // This run's "Reference:" note gives this run's samples; the merged
        // effects' references may have had others (their floor rows say).
        let spps: std::collections::BTreeSet<u32> = other
            .reference_floor
            .iter()
            .filter(|r| keep(&r.effect))
            .filter_map(|r| r.spp)
            .collect();
        let references = if spps.is_empty() {
            String::new()
        } else {
            let list: Vec<String> = spps.iter().map(u32::to_string).collect();
            format!("; references at {} spp", list.join("/"))
        };
        self.meta.notes.push(format!(
            "{}: rows, grids and curve from an earlier run (its report: {origin}; device {}{references}); the rest from this run.",
            taken.join(", "),
            other.meta.device
        ));
        Ok(taken)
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
}
