//! `deeplight infer`: trained networks on a dataset split, their 3D MSE.

use crate::eval::split_mse::{dataset_effect, split_mse};
use anyhow::Context as _;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct InferArgs {
    /// Weights files (any effects/variants matching the dataset's effect).
    #[arg(long = "weights", required = true)]
    pub weights: Vec<PathBuf>,
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Poisson radius of L0.
    #[arg(long, default_value_t = 0.015)]
    pub r0: f32,
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// 3D MSE per object and overall, in label units, for each weights file.
pub fn run_infer(a: InferArgs) -> anyhow::Result<()> {
    let effect = dataset_effect(&a.data)?;
    let mut report = serde_json::Map::new();
    for w in &a.weights {
        let r = split_mse(w, &a.data, &a.split, a.r0)?;
        println!(
            "{} ({} {}): 3D MSE {:.6} over {} objects at r0 {}",
            w.display(),
            effect.name(),
            r.variant.name(),
            r.mean,
            r.objects.len(),
            a.r0
        );
        report.insert(
            w.display().to_string(),
            serde_json::json!({ "variant": r.variant.name(), "mse": r.mean, "objects": r.objects }),
        );
    }
    if let Some(j) = &a.json {
        let text = serde_json::to_string_pretty(&report)?;
        crate::util::atomic_write(j, |tmp| Ok(std::fs::write(tmp, &text)?))
            .with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(())
}
