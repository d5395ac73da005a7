//! Frame-timing capture: one record per frame — every pass's GPU time by
//! name, the CPU frame time, the point counts per level, resolution, r0,
//! effect, method and device — written as CSV (`view --capture`) or JSON
//! (`render --timings`, `bench frame --timings`). Warm-up frames are marked.

use crate::gpu::PassTime;
use crate::render::point_cloud::PointCloudPass;
use crate::render::RenderSettings;
use serde::Serialize;
use std::path::Path;

#[derive(Debug, Clone, Serialize)]
pub struct FrameRecord {
    pub frame: u64,
    pub warmup: bool,
    pub device: String,
    pub width: u32,
    pub height: u32,
    /// "off", "ao", "gi" or "sss".
    pub effect: String,
    /// "ours", "2d-only", "3d-only", "ss" ("-" when no effect is on).
    pub method: String,
    pub r0: Option<f32>,
    /// Points in the samples, L0, L1, L2, L3 (learned effects only).
    pub points: Option<[u32; 5]>,
    /// Wall-clock time of the frame on the CPU (record, submit, wait), ms.
    pub cpu_ms: f64,
    /// The learned passes re-used the last frame's latent codes: the point
    /// cloud, hierarchy, light at points and f3D did not run (they are
    /// absent from `passes`), only f2D.
    pub latents_reused: bool,
    /// GPU time of each pass, ms, in the order they ran.
    pub passes: Vec<(String, f64)>,
    pub gpu_total_ms: f64,
}

impl FrameRecord {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        frame: u64,
        warmup: bool,
        device: &str,
        (width, height): (u32, u32),
        settings: &RenderSettings,
        points: Option<[u32; 5]>,
        cpu_ms: f64,
        passes: &[PassTime],
    ) -> FrameRecord {
        let learned = settings.learned;
        FrameRecord {
            frame,
            warmup,
            device: device.to_string(),
            width,
            height,
            effect: learned
                .map(|l| l.effect)
                .or(settings.screen_space.map(|s| s.0))
                .map_or("off", |e| e.name())
                .to_string(),
            method: match (learned, settings.screen_space) {
                (Some(l), _) => l.variant.name(),
                (None, Some(_)) => "ss",
                (None, None) => "-",
            }
            .to_string(),
            r0: learned.map(|l| l.r0),
            points,
            cpu_ms,
            // A timed learned frame always opens the point-cloud scope
            // unless it re-used the latents (no timestamps: unknown, false).
            latents_reused: learned.is_some()
                && !passes.is_empty()
                && !passes.iter().any(|p| p.name == PointCloudPass::NAME),
            passes: passes.iter().map(|p| (p.name.to_string(), p.ms)).collect(),
            gpu_total_ms: passes.iter().map(|p| p.ms).sum(),
        }
    }
}

/// The records as JSON (an array of objects; passes as a name -> ms map).
pub fn to_json(records: &[FrameRecord]) -> String {
    let values: Vec<serde_json::Value> = records
        .iter()
        .map(|r| {
            let mut v = serde_json::to_value(r).unwrap_or_default();
            let passes: serde_json::Map<String, serde_json::Value> = r
                .passes
                .iter()
                .map(|(n, ms)| (n.clone(), serde_json::json!(ms)))
                .collect();
            v["passes"] = serde_json::Value::Object(passes);
            v
        })
        .collect();
    serde_json::to_string_pretty(&values).unwrap_or_default()
}

/// The records as CSV: one column per pass name (the union over frames, in
/// first-seen order; empty where a pass did not run).
pub fn to_csv(records: &[FrameRecord]) -> String {
    let mut names: Vec<String> = Vec::new();
    for r in records {
        for (n, _) in &r.passes {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
    }
    let mut out = String::from(
        "frame,warmup,device,width,height,effect,method,r0,samples,l0,l1,l2,l3,cpu_ms,latents_reused,gpu_total_ms",
    );
    for n in &names {
        out.push_str(&format!(",gpu_ms:{n}"));
    }
    out.push('\n');
    for r in records {
        let pts = r.points.map_or(",,,,".to_string(), |p| {
            p.iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(",")
        });
        out.push_str(&format!(
            "{},{},\"{}\",{},{},{},{},{},{},{:.4},{},{:.4}",
            r.frame,
            r.warmup,
            r.device.replace('"', "'"),
            r.width,
            r.height,
            r.effect,
            r.method,
            r.r0.map_or(String::new(), |v| v.to_string()),
            pts,
            r.cpu_ms,
            r.latents_reused,
            r.gpu_total_ms
        ));
        for n in &names {
            match r.passes.iter().find(|(p, _)| p == n) {
                Some((_, ms)) => out.push_str(&format!(",{ms:.4}")),
                None => out.push(','),
            }
        }
        out.push('\n');
    }
    out
}

/// Writes the records atomically, as CSV or JSON by the file's extension.
pub fn write(path: &Path, records: &[FrameRecord]) -> anyhow::Result<()> {
    let text = match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => to_csv(records),
        Some("json") => to_json(records),
        _ => anyhow::bail!("{}: timing files end in .csv or .json", path.display()),
    };
    crate::util::atomic_write(path, |tmp| {
        std::fs::write(tmp, text.as_bytes()).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::learned::LearnedSettings;

    fn record(warmup: bool, passes: &[(&'static str, f64)]) -> FrameRecord {
        let settings = RenderSettings {
            learned: Some(LearnedSettings {
                effect: crate::core::Effect::Gi,
                variant: crate::core::Variant::Ours,
                r0: 0.02,
                samples: 100,
                sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
                sample_sets: LearnedSettings::DEFAULT_SAMPLE_SETS,
            }),
            ..Default::default()
        };
        let passes: Vec<PassTime> = passes
            .iter()
            .map(|&(name, ms)| PassTime { name, ms })
            .collect();
        FrameRecord::new(
            3,
            warmup,
            "dev",
            (64, 32),
            &settings,
            Some([100, 50, 10, 3, 1]),
            12.5,
            &passes,
        )
    }

    #[test]
    fn csv_has_a_column_per_pass_and_marks_warmup() {
        let csv = to_csv(&[
            record(true, &[("f3D", 1.0)]),
            record(false, &[("f3D", 2.0), ("f2D", 0.5)]),
        ]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].ends_with("gpu_ms:f3D,gpu_ms:f2D"), "{}", lines[0]);
        assert!(lines[1].starts_with("3,true,\"dev\",64,32,gi,ours,0.02,100,50,10,3,1,"));
        assert!(lines[1].ends_with(",1.0000,"), "{}", lines[1]);
        assert!(lines[2].ends_with(",2.5000,2.0000,0.5000"), "{}", lines[2]);
    }

    #[test]
    fn a_learned_frame_without_its_point_passes_re_used_the_latents() {
        let full = record(false, &[("point cloud", 0.1), ("f3D", 2.0), ("f2D", 0.5)]);
        let reused = record(false, &[("f2D", 0.5)]);
        assert!(!full.latents_reused);
        assert!(reused.latents_reused);
        assert!(!record(false, &[]).latents_reused);
        let csv = to_csv(&[full, reused]);
        assert!(csv
            .lines()
            .nth(2)
            .unwrap()
            .contains(",12.5000,true,0.5000,"));
    }

    #[test]
    fn json_maps_pass_names_to_ms() {
        let json = to_json(&[record(false, &[("f3D", 2.0)])]);
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(v[0]["passes"]["f3D"], 2.0);
        assert_eq!(v[0]["effect"], "gi");
        assert_eq!(v[0]["points"][1], 50);
        assert_eq!(v[0]["warmup"], false);
    }
}
