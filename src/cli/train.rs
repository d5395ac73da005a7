//! `deeplight train`: a network on a baked dataset, with checkpoints,
//! resume, the plateau stop and the loss curve.

use crate::bake::dataset::{load_split, read_manifest_of};
use crate::core::is_valid_r0;
use crate::net::weights::{export, init_from_checkpoint, load_checkpoint, save_checkpoint};
use crate::net::{Effect, NetConfig, ObjectRecord, TrainOptions, Trainer, Variant};
use crate::util::cancel::cancel_flag;
use crate::util::plot::{write_line_plot, Plot, Series, PALETTE};
use crate::util::rng::Pcg32;
use anyhow::{bail, Context as _};
use candle_core::DType;
use clap::Args;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

/// The model and the dataset of the training commands (`train`, `bench
/// train`).
#[derive(Args, Debug)]
pub struct ModelDataArgs {
    #[arg(long, value_enum)]
    pub effect: Effect,
    #[arg(long, value_enum, default_value_t = Variant::Ours)]
    pub variant: Variant,
    #[arg(long)]
    pub data: PathBuf,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    pub model: ModelDataArgs,
    /// Output weights (.safetensors); the loss curve goes next to it (.csv, .png).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 20)]
    pub epochs: usize,
    #[arg(long, default_value_t = 0.005)]
    pub lr: f64,
    #[arg(long, default_value_t = 0.7)]
    pub lr_decay: f64,
    #[arg(long, default_value_t = 10)]
    pub decay_every: usize,
    /// Range of the Poisson radius r0 drawn at every step.
    #[arg(long, default_value_t = 0.01)]
    pub r0_min: f32,
    #[arg(long, default_value_t = 0.02)]
    pub r0_max: f32,
    #[arg(long, default_value_t = 4000)]
    pub max_queries: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Continue from a checkpoint written by an earlier run (`<out>.ckpt`).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Start from this checkpoint's weights instead of random ones (a new
    /// run: epoch 0, fresh curve). Tensors must match, except input rows a
    /// new attribute adds (they start at 0), e.g. an AO checkpoint without
    /// `--occlusion-input` for a run with it.
    #[arg(long, conflicts_with = "resume")]
    pub init_from: Option<PathBuf>,
    /// AO: f2D also takes the point-based occlusion of the raw samples
    /// within the dataset's AO radius (docs/training.md).
    #[arg(long)]
    pub occlusion_input: bool,
    /// With --occlusion-input: one more attribute, the horizon of the same
    /// samples in 8 azimuth bins (docs/training.md, "AO's horizon input").
    #[arg(long, requires = "occlusion_input")]
    pub occlusion_horizon: bool,
    /// Latent channels of the network (the capacity knob; f2D's cost grows with it).
    #[arg(long, default_value_t = 8)]
    pub latent: usize,
    /// Export (and validate) with instance norm: the batch norms of f3D and
    /// f2D normalise each frame's object by its own statistics at inference,
    /// as a training step does (docs/training.md). Training is unchanged, so
    /// a checkpoint serves either way.
    #[arg(long)]
    pub instance_norm: bool,
    /// Save `<out>.ckpt` at least this often within an epoch (minutes).
    #[arg(long, default_value_t = 10.0)]
    pub checkpoint_minutes: f64,
    /// Stop once the validation loss improved by less than this fraction
    /// over the last quarter of the epochs (--epochs is then the most).
    #[arg(long)]
    pub plateau: Option<f32>,
    /// Epochs run before the plateau rule may stop training.
    #[arg(long, default_value_t = 12)]
    pub min_epochs: usize,
    /// Each object's geometry (its r0 draw, hierarchy and pair lists)
    /// serves this many consecutive epochs, at a new rotation each time.
    #[arg(long, default_value_t = 2)]
    pub geometry_reuse: usize,
    /// Memory the cached geometries may hold (GiB); objects past it are
    /// rebuilt at every visit.
    #[arg(long, default_value_t = 6.0)]
    pub geometry_cache_gib: f64,
}

/// The smallest r0 the dataset's sampling supports (as `min_r0` for the
/// renderer's samples), estimated on up to 8 objects: the surface area from
/// a saturated Poisson set at a coarse radius, then 0.45 area / points.
fn dataset_min_r0(records: &[ObjectRecord]) -> f32 {
    use crate::points::poisson_disk;
    const COARSE: f32 = 0.05;
    records
        .iter()
        .take(8)
        .map(|r| {
            let ids: Vec<u32> = (0..r.len() as u32).collect();
            let coarse = poisson_disk(&r.positions, &ids, COARSE).len() as f32;
            let area = coarse * COARSE * COARSE / 0.45;
            (0.45 * area / r.len().max(1) as f32).sqrt()
        })
        .fold(0.0, f32::max)
}

/// Mid-epoch position of a run, kept in its checkpoint.
#[derive(serde::Serialize, serde::Deserialize, Default)]
struct Progress {
    epoch: usize,
    /// Steps of `epoch` already taken.
    step: usize,
    loss_sum: f32,
    /// (epoch, mean validation loss) of the best epoch so far.
    best: Option<(usize, f32)>,
}

/// The plateau rule: over the last quarter of the epochs (at least
/// `min_epochs` run) the best validation score improved by less than
/// `threshold` (relative) on the best before it.
pub fn reached_plateau(scores: &[f32], threshold: f32, min_epochs: usize) -> bool {
    let n = scores.len();
    if n < min_epochs.max(4) {
        return false;
    }
    let split = n - n / 4;
    let best = |v: &[f32]| {
        v.iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(f32::INFINITY, f32::min)
    };
    let (before, all) = (best(&scores[..split]), best(scores));
    before.is_finite() && (before - all) < threshold * before
}

pub fn run_train(a: TrainArgs) -> anyhow::Result<()> {
    let m = read_manifest_of(&a.model.data, a.model.effect)?;
    if !(is_valid_r0(a.r0_min) && is_valid_r0(a.r0_max) && a.r0_min <= a.r0_max) {
        bail!(
            "--r0-min {} / --r0-max {}: need 0 < min <= max <= 1",
            a.r0_min,
            a.r0_max
        );
    }
    if !(1..=64).contains(&a.latent) {
        bail!("--latent {}: between 1 and 64 channels", a.latent);
    }
    if !(a.lr.is_finite() && a.lr > 0.0 && a.lr_decay > 0.0 && a.lr_decay <= 1.0) {
        bail!(
            "--lr {} / --lr-decay {}: need lr > 0 and 0 < decay <= 1",
            a.lr,
            a.lr_decay
        );
    }
    if a.geometry_reuse == 0 || !(a.geometry_cache_gib.is_finite() && a.geometry_cache_gib >= 0.0) {
        bail!(
            "--geometry-reuse {} / --geometry-cache-gib {}: need reuse >= 1 and a cache >= 0",
            a.geometry_reuse,
            a.geometry_cache_gib
        );
    }
    if !(a.checkpoint_minutes.is_finite() && a.checkpoint_minutes > 0.0) {
        bail!(
            "--checkpoint-minutes {}: must be positive",
            a.checkpoint_minutes
        );
    }
    if a.out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        bail!(
            "--out {}: the weights file must end in .safetensors",
            a.out.display()
        );
    }
    let train = load_split(&a.model.data, &m, "train")?;
    let val = load_split(&a.model.data, &m, "val")?;
    if train.is_empty() {
        bail!(
            "{}: the dataset has no training objects",
            a.model.data.display()
        );
    }
    let supported = dataset_min_r0(&train);
    if a.r0_min < supported {
        bail!(
            "--r0-min {}: the objects of {} are sampled too sparsely for it (they support r0 >= {supported:.4}); raise --r0-min or bake with more --points",
            a.r0_min,
            a.model.data.display()
        );
    }
    let options = TrainOptions {
        epochs: a.epochs,
        lr: a.lr,
        lr_decay: a.lr_decay,
        decay_every: a.decay_every,
        r0_range: (a.r0_min, a.r0_max),
        max_queries: a.max_queries,
        seed: a.seed,
        geometry_reuse: a.geometry_reuse,
        geometry_cache_bytes: (a.geometry_cache_gib * (1u64 << 30) as f64) as usize,
    };
    let mut config = NetConfig::new(a.model.effect, a.model.variant);
    config.latent = a.latent;
    config.instance_norm = a.instance_norm;
    config.ground_patch = m.ground_patch.unwrap_or(crate::points::LEGACY_GROUND_PATCH);
    if a.occlusion_input {
        if a.model.effect != Effect::Ao {
            bail!(
                "--occlusion-input: an AO input; {} networks have none",
                a.model.effect.name()
            );
        }
        if a.model.variant == Variant::ThreeDOnly {
            bail!("--occlusion-input: an f2D query attribute, and the 3D-only variant has no f2D; drop the flag or train ours / 2d-only");
        }
        if !(m.ao_radius.is_finite() && m.ao_radius > 0.0) {
            bail!(
                "{}: the manifest's ao_radius {} is not positive",
                a.model.data.display(),
                m.ao_radius
            );
        }
        config.occlusion_radius = Some(m.ao_radius);
        config.occlusion_horizon = a.occlusion_horizon;
    }
    let mut t = Trainer::new(config, options, DType::F32)?;
    if let Some(init) = &a.init_from {
        let widened = init_from_checkpoint(&t.net, &t.params, init)?;
        eprintln!(
            "starting from {}{}",
            init.display(),
            if widened.is_empty() {
                String::new()
            } else {
                format!(" (new input rows at 0 in {})", widened.join(", "))
            }
        );
    }
    let ckpt = a.out.with_extension("ckpt");
    let mut progress = Progress::default();
    let mut curve: Vec<(usize, f32, f32, f32, f32, f64)> = Vec::new();
    if let Some(resume) = &a.resume {
        let meta = load_checkpoint(&t.net, &t.params, resume)?;
        progress = match meta.get("progress") {
            Some(p) => serde_json::from_str(p)
                .with_context(|| format!("{}: unreadable progress", resume.display()))?,
            // Checkpoints of the per-epoch format: the epoch after theirs.
            None => Progress {
                epoch: meta
                    .get("epoch")
                    .and_then(|e| e.parse::<usize>().ok())
                    .map_or(0, |e| e + 1),
                ..Progress::default()
            },
        };
        if let Some(c) = meta.get("curve") {
            curve = serde_json::from_str(c).unwrap_or_default();
        }
        eprintln!(
            "resuming {} at epoch {} step {}",
            resume.display(),
            progress.epoch,
            progress.step
        );
    }
    let cancel = cancel_flag();
    let r0_eval = 0.5 * (a.r0_min + a.r0_max);
    let best_ckpt = a.out.with_extension("best.ckpt");
    // Seconds of earlier runs (the curve's clock goes on across resumes).
    let earlier = curve.last().map_or(0.0, |c| c.5);
    let start = Instant::now();
    let mut last_save = Instant::now();
    let every = std::time::Duration::from_secs_f64(a.checkpoint_minutes * 60.0);
    let steps = (a.epochs.saturating_sub(progress.epoch) * train.len()) as u64;
    let bar = indicatif::ProgressBar::new(steps).with_style(
        indicatif::ProgressStyle::with_template(
            "train {bar:40} {pos}/{len} steps, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.inc(progress.step as u64);
    let save = |t: &Trainer,
                path: &Path,
                progress: &Progress,
                curve: &[(usize, f32, f32, f32, f32, f64)]|
     -> anyhow::Result<()> {
        let mut meta = BTreeMap::new();
        meta.insert("epoch".to_string(), progress.epoch.to_string());
        meta.insert("progress".to_string(), serde_json::to_string(progress)?);
        meta.insert("curve".to_string(), serde_json::to_string(curve)?);
        // Provenance for `export` (the weights file records the same).
        meta.insert("training_data".into(), a.model.data.display().to_string());
        meta.insert(
            "training_command".into(),
            std::env::args().collect::<Vec<_>>().join(" "),
        );
        save_checkpoint(&t.net, &t.params, path, &meta)
    };
    while progress.epoch < a.epochs {
        let epoch = progress.epoch;
        t.set_epoch(epoch);
        // The order of an epoch depends on the seed and the epoch alone, so
        // a resumed run takes the same steps as one never stopped.
        let mut order: Vec<usize> = (0..train.len()).collect();
        let mut rng = Pcg32::new(a.seed, 5 + epoch as u64);
        for i in (1..order.len()).rev() {
            order.swap(i, rng.next_u32() as usize % (i + 1));
        }
        while progress.step < order.len() {
            if cancel.load(Ordering::Relaxed) {
                save(&t, &ckpt, &progress, &curve)?;
                bail!(
                    "interrupted: saved {} at epoch {epoch} step {}; resume with --resume {}",
                    ckpt.display(),
                    progress.step,
                    ckpt.display()
                );
            }
            let k = order[progress.step];
            let loss = t.step_timed(k, &train[k])?.loss;
            if !loss.is_finite() {
                bail!("training diverged (loss {loss}) at epoch {epoch}: lower --lr");
            }
            progress.loss_sum += loss;
            progress.step += 1;
            bar.inc(1);
            bar.set_message(format!("epoch {epoch} loss {loss:.5}"));
            if last_save.elapsed() >= every && progress.step < order.len() {
                save(&t, &ckpt, &progress, &curve)?;
                last_save = Instant::now();
            }
        }
        let train_loss = progress.loss_sum / train.len() as f32;
        // Validation at the middle and at both ends of the r0 range: one
        // model serves the whole slider, so it must hold at the ends too.
        let eval = |r0: f32| -> anyhow::Result<f32> {
            Ok(if val.is_empty() {
                f32::NAN
            } else {
                t.evaluate(&val, r0)?
            })
        };
        let val_loss = eval(r0_eval)?;
        let (val_lo, val_hi) = (eval(a.r0_min)?, eval(a.r0_max)?);
        let seconds = earlier + start.elapsed().as_secs_f64();
        curve.push((epoch, train_loss, val_loss, val_lo, val_hi, seconds));
        // The exported model is the epoch with the lowest validation loss
        // averaged over the r0 range (small validation sets are noisy from
        // epoch to epoch); its checkpoint is kept next to the last one.
        let score = (val_loss + val_lo + val_hi) / 3.0;
        let improved = score.is_finite() && progress.best.is_none_or(|(_, b)| score < b);
        if improved {
            progress.best = Some((epoch, score));
        }
        progress = Progress {
            epoch: epoch + 1,
            step: 0,
            loss_sum: 0.0,
            best: progress.best,
        };
        save(&t, &ckpt, &progress, &curve)?;
        last_save = Instant::now();
        if improved {
            std::fs::copy(&ckpt, &best_ckpt).with_context(|| {
                format!("copying the best checkpoint to {}", best_ckpt.display())
            })?;
        }
        let line = format!(
            "epoch {epoch:>3}: train {train_loss:.5}  val {val_loss:.5} (r0 {}: {val_lo:.5}, r0 {}: {val_hi:.5})  ({seconds:.0} s)",
            a.r0_min,
            a.r0_max,
        );
        // Without a terminal (logs, CI) the bar draws nothing: print plainly.
        if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
            bar.println(line);
        } else {
            eprintln!("{line}");
        }
        if let Some(threshold) = a.plateau {
            let scores: Vec<f32> = curve.iter().map(|c| (c.2 + c.3 + c.4) / 3.0).collect();
            if reached_plateau(&scores, threshold, a.min_epochs) {
                eprintln!(
                    "validation improved by less than {:.1}% over the last quarter of {} epochs: stopping",
                    100.0 * threshold,
                    scores.len()
                );
                break;
            }
        }
    }
    let best = progress.best;
    bar.finish_and_clear();
    // Loss curve: CSV and plot next to the weights.
    let mut csv =
        String::from("epoch,train_loss,val_loss,val_loss_r0_min,val_loss_r0_max,seconds\n");
    for (e, tr, va, lo, hi, s) in &curve {
        csv.push_str(&format!("{e},{tr},{va},{lo},{hi},{s:.1}\n"));
    }
    let csv_path = a.out.with_extension("csv");
    crate::util::atomic_write(&csv_path, |tmp| Ok(std::fs::write(tmp, &csv)?))?;
    type Row = (usize, f32, f32, f32, f32, f64);
    let epochs = |k: fn(&Row) -> f32| -> Vec<(f64, f64)> {
        curve.iter().map(|c| (c.0 as f64, k(c) as f64)).collect()
    };
    let title = format!(
        "training loss: {} {}",
        a.model.effect.name(),
        a.model.variant.name()
    );
    write_line_plot(
        &a.out.with_extension("png"),
        &Plot {
            title: &title,
            x_label: "epoch",
            y_label: "loss (MSE of the point labels)",
            series: &[
                Series::new("train", PALETTE[0], epochs(|c| c.1)),
                Series::new("validation", PALETTE[1], epochs(|c| c.2)),
                Series::new("validation at r0 min", PALETTE[2], epochs(|c| c.3)),
                Series::new("validation at r0 max", PALETTE[3], epochs(|c| c.4)),
            ],
            log_x: Some(false),
            log_y: Some(true),
        },
    )?;
    let mut meta = BTreeMap::new();
    if let Some((epoch, score)) = best {
        if curve.last().is_some_and(|c| c.0 != epoch) {
            load_checkpoint(&t.net, &t.params, &best_ckpt)?;
        }
        meta.insert("epochs_run".into(), curve.len().to_string());
        meta.insert("selected_epoch".into(), epoch.to_string());
        meta.insert("selected_val_loss_mean".into(), score.to_string());
        eprintln!("exporting epoch {epoch} (lowest mean validation loss {score:.5})");
    }
    meta.insert("training_data".into(), a.model.data.display().to_string());
    meta.insert(
        "training_command".into(),
        std::env::args().collect::<Vec<_>>().join(" "),
    );
    meta.insert("epochs".into(), a.epochs.to_string());
    meta.insert("r0_range".into(), format!("{},{}", a.r0_min, a.r0_max));
    let selected = best.and_then(|(e, _)| curve.iter().find(|c| c.0 == e));
    if let Some(last) = selected.or(curve.last()) {
        meta.insert("train_loss".into(), last.1.to_string());
        meta.insert("val_loss".into(), last.2.to_string());
        meta.insert("val_loss_r0_min".into(), last.3.to_string());
        meta.insert("val_loss_r0_max".into(), last.4.to_string());
    }
    meta.insert(
        "training_seconds".into(),
        format!("{:.0}", curve.last().map_or(0.0, |c| c.5)),
    );
    export(&t.net, &t.params, &a.out, &meta)?;
    println!(
        "wrote {} (loss curve: {}, {})",
        a.out.display(),
        csv_path.display(),
        a.out.with_extension("png").display()
    );
    Ok(())
}
