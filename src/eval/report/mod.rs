//! The evaluation report: `results.json` (the [`Report`], serde), a
//! markdown rendering `report.md`, the speed/accuracy curve as `curve.csv`
//! and one `curve-<effect>.png` per effect, and comparison grids (PNG)
//! linked from the markdown.
//! Every file is written atomically.

// io.rs names `super::FLIP_DEFAULT_PPD` as it did before the split.
use super::FLIP_DEFAULT_PPD;
use anyhow::{bail, ensure, Result};
use serde::{Deserialize, Serialize};

mod compare;
mod curve;
mod io;
mod markdown;
#[cfg(test)]
mod tests;

pub use compare::{Comparison, OURS};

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
    /// Per-scene rows: the method's mean luminance over the mask relative
    /// to the reference's, minus 1 (`metrics::relative_bias`); `None` on
    /// the means and in reports written before it was measured.
    #[serde(default)]
    pub bias: Option<f64>,
    /// The same over the object's pixels alone and the ground's
    /// (`metrics::part_bias`); `None` on the means, for a part not in view
    /// and in reports written before it was measured.
    #[serde(default)]
    pub bias_object: Option<f64>,
    #[serde(default)]
    pub bias_ground: Option<f64>,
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
    /// Samples per pixel of each of the two references (None in reports
    /// written before it was recorded).
    #[serde(default)]
    pub spp: Option<u32>,
}

/// How far below ours' error the reference's own floor must be (the
/// issue: at most a third).
pub const FLOOR_FACTOR: f64 = 3.0;

impl FloorRow {
    /// The samples per pixel for which the floor would be at most
    /// 1/[`FLOOR_FACTOR`] of `ours` (2D MSE, DSSIM), if this reference has
    /// fewer: both metrics fall about as 1/spp for small noise (the 2D MSE
    /// exactly, in expectation), rounded up to a power of two.
    pub fn spp_needed(&self, ours_mse_2d: f64, ours_dssim: f64) -> Option<u32> {
        let spp = self.spp? as f64;
        let worst = [(self.mse_2d, ours_mse_2d), (self.dssim, ours_dssim)]
            .iter()
            .filter(|(_, ours)| *ours > 0.0)
            .map(|(floor, ours)| FLOOR_FACTOR * floor / ours)
            .fold(0.0f64, f64::max);
        // Exactly a third is enough (up to rounding).
        (worst > 1.0 + 1e-9).then(|| ((spp * worst).ceil() as u32).next_power_of_two())
    }
}
