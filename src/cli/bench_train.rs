//! `deeplight bench train`: the throughput of training steps on a baked
//! dataset — objects/s and queries/s, and where a step's time goes
//! (geometry, forward, backward, update). Same options as `train`, so
//! two binaries can be compared side by side on the same data. And
//! `deeplight bench bn-r0`: a checkpoint's batch norm against r0.

use super::train::ModelDataArgs;
use crate::bake::dataset::{load_split, read_manifest_of};
use crate::net::weights::load_checkpoint;
use crate::net::{NetConfig, StepTimes, TrainOptions, Trainer};
use anyhow::{bail, Context as _};
use candle_core::DType;
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct BenchTrainArgs {
    #[command(flatten)]
    pub model: ModelDataArgs,
    /// Training objects measured (cycled through the training split).
    #[arg(long, default_value_t = 16)]
    pub steps: usize,
    /// Steps run first and not measured.
    #[arg(long, default_value_t = 2)]
    pub warmup: usize,
    #[arg(long, default_value_t = 0.02)]
    pub r0_min: f32,
    #[arg(long, default_value_t = 0.04)]
    pub r0_max: f32,
    #[arg(long, default_value_t = 2000)]
    pub max_queries: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// As `train --geometry-reuse`: measured over that many epochs of the
    /// `--steps` objects.
    #[arg(long, default_value_t = 1)]
    pub geometry_reuse: usize,
}

pub fn run_bench_train(a: BenchTrainArgs) -> anyhow::Result<()> {
    if a.steps == 0 {
        bail!("--steps must be at least 1");
    }
    if !(a.r0_min > 0.0 && a.r0_max >= a.r0_min) {
        bail!("--r0-min/--r0-max: need 0 < min <= max");
    }
    let m = read_manifest_of(&a.model.data, a.model.effect)?;
    let train = load_split(&a.model.data, &m, "train")?;
    if train.is_empty() {
        bail!(
            "{}: the dataset has no training objects",
            a.model.data.display()
        );
    }
    let options = TrainOptions {
        r0_range: (a.r0_min, a.r0_max),
        max_queries: a.max_queries,
        seed: a.seed,
        geometry_reuse: a.geometry_reuse,
        geometry_cache_bytes: 8 << 30,
        ..TrainOptions::default()
    };
    let mut t = Trainer::new(
        NetConfig::new(a.model.effect, a.model.variant),
        options,
        DType::F32,
    )?;
    if a.geometry_reuse == 0 {
        bail!("--geometry-reuse must be at least 1");
    }
    let epochs = a.geometry_reuse;
    let bar = indicatif::ProgressBar::new((a.warmup + a.steps * epochs) as u64);
    for k in 0..a.warmup {
        t.step_timed(usize::MAX, &train[k % train.len()])?;
        bar.inc(1);
    }
    let mut total = StepTimes::default();
    let start = Instant::now();
    // `epochs` passes over the same objects: with geometry reuse, the
    // first builds each geometry and the others reuse it.
    let steps: Vec<usize> = (0..epochs)
        .flat_map(|_| (0..a.steps).map(|k| (a.warmup + k) % train.len()))
        .collect();
    let per_epoch = a.steps;
    for (k, &obj) in steps.iter().enumerate() {
        t.set_epoch(k / per_epoch);
        let s = t.step_timed(obj, &train[obj])?;
        if !s.loss.is_finite() {
            bail!("the loss is {} at step {k}", s.loss);
        }
        total.add(&s);
        bar.inc(1);
    }
    let wall = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let n = steps.len() as f64;
    println!(
        "bench train: {} {} on {} ({} steps after {} warm-up, geometry reuse {}, r0 {}..{}, {} threads)",
        a.model.effect.name(),
        a.model.variant.name(),
        a.model.data.display(),
        steps.len(),
        a.warmup,
        a.geometry_reuse,
        a.r0_min,
        a.r0_max,
        rayon::current_num_threads()
    );
    println!(
        "  {:.3} objects/s, {:.0} queries/s, {:.0} pairs per step",
        n / wall,
        total.queries as f64 / wall,
        total.pairs as f64 / n
    );
    for (name, s) in [
        ("geometry", total.prepare),
        ("forward", total.forward),
        ("backward", total.backward),
        ("update", total.update),
    ] {
        println!(
            "  {name:<9} {:8.1} ms/step ({:4.1}%)",
            1e3 * s / n,
            100.0 * s / wall
        );
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct BenchBnArgs {
    #[command(flatten)]
    pub model: ModelDataArgs,
    /// A training checkpoint (`train`'s `<out>.ckpt` or `.best.ckpt`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Poisson radii compared (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [0.0225f32, 0.03375, 0.045])]
    pub r0: Vec<f32>,
    /// Training objects the statistics are re-estimated on, per r0.
    #[arg(long, default_value_t = 48)]
    pub objects: usize,
    /// Validation objects scored (the first N of the split; 0: all).
    #[arg(long, default_value_t = 0)]
    pub val_objects: usize,
    #[arg(long, default_value_t = 2000)]
    pub max_queries: usize,
}

/// `deeplight bench bn-r0`: the validation loss of a checkpoint per r0 with
/// its running batch-norm statistics, with statistics re-estimated at that
/// r0 on training objects, and with each object's own batch statistics —
/// whether a model's error at the ends of the r0 range is its statistics'
/// (docs/training.md).
pub fn run_bench_bn(a: BenchBnArgs) -> anyhow::Result<()> {
    if a.objects == 0 {
        bail!("--objects must be at least 1");
    }
    if let Some(r) = a.r0.iter().find(|r| !crate::core::is_valid_r0(**r)) {
        bail!("--r0 {r}: must be a positive, finite radius");
    }
    let m = read_manifest_of(&a.model.data, a.model.effect)?;
    let train = load_split(&a.model.data, &m, "train")?;
    let mut val = load_split(&a.model.data, &m, "val")?;
    if train.is_empty() || val.is_empty() {
        bail!(
            "{}: the dataset needs training and validation objects",
            a.model.data.display()
        );
    }
    if a.val_objects > 0 {
        val.truncate(a.val_objects);
    }
    let options = TrainOptions {
        max_queries: a.max_queries,
        ..TrainOptions::default()
    };
    let mut config = NetConfig::new(a.model.effect, a.model.variant);
    config.ground_patch = m.ground_patch.unwrap_or(crate::points::LEGACY_GROUND_PATCH);
    // The columns choose the statistics; the first is the running ones.
    config.instance_norm = false;
    let t = Trainer::new(config, options, DType::F32)?;
    let load = || {
        load_checkpoint(&t.net, &t.params, &a.checkpoint)
            .with_context(|| format!("--checkpoint {}", a.checkpoint.display()))
    };
    let objects = &train[..a.objects.min(train.len())];
    println!(
        "bench bn-r0: {} {} from {}, {} validation objects, statistics re-estimated on {} training objects",
        a.model.effect.name(),
        a.model.variant.name(),
        a.checkpoint.display(),
        val.len(),
        objects.len()
    );
    println!("r0 | running statistics | re-estimated at this r0 | each object's own | own in f3D, running in f2D | running in f3D, own in f2D");
    let bar = indicatif::ProgressBar::new(5 * a.r0.len() as u64);
    let mut rows = Vec::new();
    for &r0 in &a.r0 {
        load()?;
        let running = t.evaluate(&val, r0)?;
        bar.inc(1);
        t.estimate_bn_at(objects, r0)?;
        let at_r0 = t.evaluate(&val, r0)?;
        bar.inc(1);
        load()?;
        let own = t.evaluate_with(&val, r0, true)?;
        bar.inc(1);
        t.net.set_encoder_own_stats(true);
        let own_points = t.evaluate(&val, r0)?;
        t.net.set_encoder_own_stats(false);
        bar.inc(1);
        t.net.set_f2d_own_stats(true);
        let own_queries = t.evaluate(&val, r0)?;
        t.net.set_f2d_own_stats(false);
        bar.inc(1);
        rows.push((r0, [running, at_r0, own, own_points, own_queries]));
    }
    bar.finish_and_clear();
    for (r0, v) in rows {
        println!(
            "{r0} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5}",
            v[0], v[1], v[2], v[3], v[4]
        );
    }
    Ok(())
}
