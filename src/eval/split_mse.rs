//! The 3D MSE of a weights file on a dataset split (CPU network): the
//! `infer` command and the evaluation's per-point table.

use crate::bake::baker::Manifest;
use crate::bake::dataset::{effect_of, read_object};
use crate::net::features::prepare;
use crate::net::train::mse;
use crate::net::weights::load;
use crate::net::{Effect, Variant};
use anyhow::bail;
use candle_core::DType;
use std::path::Path;

/// The 3D MSE of one weights file on a split of a baked dataset, in label
/// units: the mean over objects and each object's value (file name, MSE).
pub struct SplitMse {
    pub variant: Variant,
    pub mean: f32,
    pub objects: Vec<(String, f32)>,
}

/// Runs the network of `weights` on every object of `split` of the dataset
/// `data` at Poisson radius `r0` (the CPU oracle, `deeplight infer`).
pub fn split_mse(weights: &Path, data: &Path, split: &str, r0: f32) -> anyhow::Result<SplitMse> {
    let m = Manifest::read(data)?;
    let effect = effect_of(&m, data)?;
    let files = m.files(data, split);
    if files.is_empty() {
        bail!("{}: split '{split}' has no objects", data.display());
    }
    let loaded = load(weights, None)?;
    if loaded.net.config.effect != effect {
        bail!(
            "{}: {} weights, but {} is a {} dataset",
            weights.display(),
            loaded.net.config.effect.name(),
            data.display(),
            m.effect
        );
    }
    let mut objects = Vec::new();
    for f in &files {
        let rec = read_object(data, f)?;
        let p = prepare(&loaded.net.config, &rec, r0, usize::MAX, 0.0, DType::F32)?;
        let pred = loaded.net.forward(&p.x0, &p.q, &p.geometry, false)?;
        // Back to label units.
        let e = mse(&pred, &p.target, &p.weight)?.to_scalar::<f32>()? * p.scale * p.scale;
        objects.push((
            f.file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned(),
            e,
        ));
    }
    let mean = objects.iter().map(|x| x.1).sum::<f32>() / objects.len() as f32;
    Ok(SplitMse {
        variant: loaded.net.config.variant,
        mean,
        objects,
    })
}

/// The effect a baked dataset holds (from its manifest).
pub fn dataset_effect(data: &Path) -> anyhow::Result<Effect> {
    effect_of(&Manifest::read(data)?, data)
}
