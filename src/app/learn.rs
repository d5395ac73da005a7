//! The learning pipeline's commands: `bake`, `dataset stats`, `train`,
//! `infer`. main.rs parses; these run.

use crate::bake::baker::{bake, BakeOptions, Manifest};
use crate::net::features::prepare;
use crate::net::train::mse;
use crate::net::weights::{export, load, load_checkpoint, save_checkpoint};
use crate::net::{Effect, NetConfig, ObjectRecord, TrainOptions, Trainer, Variant};
use crate::util::plot::{write_line_plot, Plot, Series, PALETTE};
use crate::util::rng::Pcg32;
use anyhow::{bail, Context as _};
use candle_core::DType;
use clap::Args;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

fn parse_split(s: &str) -> Result<[f32; 3], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .map_err(|_| format!("'{s}': expected three numbers, e.g. 0.8,0.1,0.1"))
        })
        .collect::<Result<_, _>>()?;
    v.try_into()
        .map_err(|_| format!("'{s}': expected three numbers, e.g. 0.8,0.1,0.1"))
}

#[derive(Args, Debug)]
pub struct BakeArgs {
    #[arg(long, value_enum)]
    pub effect: Effect,
    /// Folders of .obj meshes (repeatable).
    #[arg(long = "meshes")]
    pub meshes: Vec<PathBuf>,
    /// Number of procedural shapes to add.
    #[arg(long, default_value_t = 0)]
    pub procedural: usize,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 20_000)]
    pub points: usize,
    /// Samples per point (AO rays; GI/SSS paths and light samples).
    #[arg(long, default_value_t = 128)]
    pub spp: u32,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value = "0.8,0.1,0.1", value_parser = parse_split)]
    pub split: [f32; 3],
    /// Environment maps for GI/SSS lights (.exr/.hdr, repeatable); default: the shipped studio map.
    #[arg(long = "envmap")]
    pub envmaps: Vec<PathBuf>,
    /// Probability of a point light instead of an environment map.
    #[arg(long, default_value_t = 0.5)]
    pub point_light_probability: f32,
    /// Use at most this many meshes of the pool (0: all).
    #[arg(long, default_value_t = 0)]
    pub max_meshes: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Side of the ground square: MIN,MAX drawn log-uniformly per object,
    /// or one value for all.
    #[arg(long, default_value = "1,8", value_parser = parse_range)]
    pub ground_size: [f32; 2],
    /// Side of the ground square around the object that gets points.
    #[arg(long, default_value_t = crate::points::GROUND_PATCH)]
    pub ground_patch: f32,
}

fn parse_range(s: &str) -> Result<[f32; 2], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{s}': expected MIN,MAX or one number, e.g. 1,8"))?;
    match v[..] {
        [x] => Ok([x, x]),
        [a, b] => Ok([a, b]),
        _ => Err(format!("'{s}': expected MIN,MAX or one number, e.g. 1,8")),
    }
}

/// Ctrl-C sets the flag; long jobs poll it and stop cleanly.
pub fn cancel_flag() -> &'static AtomicBool {
    static CANCEL: AtomicBool = AtomicBool::new(false);
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        let _ = ctrlc::set_handler(|| CANCEL.store(true, Ordering::SeqCst));
    });
    &CANCEL
}

fn with_jobs<T>(jobs: Option<usize>, f: impl FnOnce() -> T + Send) -> anyhow::Result<T>
where
    T: Send,
{
    match jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()?
            .install(f)),
        None => Ok(f()),
    }
}

pub fn run_bake(a: BakeArgs) -> anyhow::Result<()> {
    let envmaps = if a.envmaps.is_empty() {
        vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/envmaps/studio.exr")]
    } else {
        a.envmaps.clone()
    };
    let opts = BakeOptions {
        effect: a.effect,
        mesh_dirs: a.meshes,
        procedural: a.procedural,
        out: a.out,
        points: a.points,
        spp: a.spp,
        seed: a.seed,
        split: a.split,
        envmaps,
        point_light_probability: a.point_light_probability,
        ground_sizes: a.ground_size,
        ground_patch: a.ground_patch,
        ao_radius: 0.1,
        max_meshes: a.max_meshes,
    };
    let cancel = cancel_flag();
    let s = with_jobs(a.jobs, || bake(&opts, cancel))??;
    println!(
        "baked {} objects ({} reused, {} skipped), {} points in {:.1} s, {:.2} Mrays/s; label mean {:.4}, max {:.4}",
        s.baked,
        s.reused,
        s.skipped.len(),
        s.points,
        s.seconds,
        s.rays as f64 / s.seconds.max(1e-9) / 1e6,
        s.label_mean,
        s.label_max
    );
    for (what, why) in &s.skipped {
        println!("skipped {what}: {why}");
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct DatasetCompareArgs {
    /// The dataset under test (e.g. the shipped bake).
    pub data: PathBuf,
    /// The same objects and points baked with more samples (same seed).
    pub reference: PathBuf,
}

/// Label noise: the RMS difference of the labels of the objects the two
/// datasets share (same name, same points), per object and overall.
pub fn run_dataset_compare(a: DatasetCompareArgs) -> anyhow::Result<()> {
    let m = Manifest::read(&a.data)?;
    let r = Manifest::read(&a.reference)?;
    let mut total = 0.0f64;
    let mut count = 0usize;
    for obj in &r.objects {
        let Some(mine) = m.objects.iter().find(|o| o.name == obj.name) else {
            continue;
        };
        let x = ObjectRecord::read(&a.data.join(&mine.file))?;
        let y = ObjectRecord::read(&a.reference.join(&obj.file))?;
        if x.positions != y.positions {
            bail!(
                "{}: the points differ between {} and {} (bake both with the same seed and --points)",
                obj.name,
                a.data.display(),
                a.reference.display()
            );
        }
        let channels = x.effect.channels();
        let mut sum = 0.0f64;
        for (p, q) in x.label.iter().zip(&y.label) {
            for c in 0..channels {
                sum += ((p[c] - q[c]) as f64).powi(2);
            }
        }
        let n = x.label.len() * channels;
        let mean_ref =
            y.label.iter().map(|l| l[0] as f64).sum::<f64>() / y.label.len().max(1) as f64;
        println!(
            "{:<40} RMS {:.5} (label mean {:.4})",
            obj.name,
            (sum / n.max(1) as f64).sqrt(),
            mean_ref
        );
        total += sum;
        count += n;
    }
    if count == 0 {
        bail!(
            "{} and {} share no objects",
            a.data.display(),
            a.reference.display()
        );
    }
    let mse = total / count as f64;
    println!(
        "overall: RMS {:.5}, MSE {:.3e} over {count} labels",
        mse.sqrt(),
        mse
    );
    Ok(())
}

#[derive(Args, Debug)]
pub struct DatasetStatsArgs {
    pub data: PathBuf,
}

/// Counts, label histogram, NaN/Inf and normal checks; an error on any corrupt file.
pub fn run_dataset_stats(a: DatasetStatsArgs) -> anyhow::Result<()> {
    let m = Manifest::read(&a.data)?;
    let mut hist = [0usize; 10];
    let mut counts: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut max_label = 0.0f32;
    let mut labels = Vec::new();
    // Per-object draws (absent in bakes before they were recorded).
    let mut draws: BTreeMap<&str, Vec<f32>> = BTreeMap::new();
    let mut sources: BTreeMap<&str, usize> = BTreeMap::new();
    for o in &m.objects {
        let r = read_object(&a.data, &a.data.join(&o.file))?;
        for key in ["ground_size", "light_irradiance", "envmap_scale"] {
            if let Some(v) = r.metadata.get(key).and_then(|v| v.parse::<f32>().ok()) {
                draws.entry(key).or_default().push(v);
            }
        }
        let kind = match &o.source {
            crate::bake::baker::Source::Procedural(_) => "procedural",
            crate::bake::baker::Source::Mesh(p) if p.to_string_lossy().contains("animals") => {
                "animal pose"
            }
            crate::bake::baker::Source::Mesh(_) => "mesh",
        };
        *sources.entry(kind).or_default() += 1;
        let e = counts.entry(o.split.clone()).or_default();
        e.0 += 1;
        e.1 += r.len();
        for l in &r.label {
            let v = l.iter().copied().fold(0.0, f32::max);
            labels.push(v);
            max_label = max_label.max(v);
        }
    }
    for v in &labels {
        let b = ((v / max_label.max(1e-12)) * 10.0).floor().clamp(0.0, 9.0) as usize;
        hist[b] += 1;
    }
    println!(
        "{}: {} dataset, {} objects, spp {}, {} skipped at bake time",
        a.data.display(),
        m.effect,
        m.objects.len(),
        m.spp,
        m.skipped.len()
    );
    for (split, (objects, points)) in &counts {
        println!("  {split:<5} {objects:>5} objects {points:>9} points");
    }
    println!("  label max {max_label:.4}; histogram (10 bins of max/10): {hist:?}");
    println!(
        "  sources: {}",
        sources
            .iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for (key, what) in [
        ("ground_size", "ground side (units)"),
        ("light_irradiance", "point light at the object (W/m^2)"),
        ("envmap_scale", "environment map scale"),
    ] {
        // AO ignores the light its bake drew.
        if m.effect == "ao" && key != "ground_size" {
            continue;
        }
        if let Some(v) = draws.get_mut(key) {
            v.sort_by(f32::total_cmp);
            let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
            println!(
                "  {what:<34} {:>4} objects: min {:.3}, 10% {:.3}, median {:.3}, 90% {:.3}, max {:.3}",
                v.len(),
                q(0.0),
                q(0.1),
                q(0.5),
                q(0.9),
                q(1.0)
            );
        }
    }
    println!("  all files valid: finite values, unit normals, labels in range");
    Ok(())
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(long, value_enum)]
    pub effect: Effect,
    #[arg(long, value_enum, default_value_t = Variant::Ours)]
    pub variant: Variant,
    #[arg(long)]
    pub data: PathBuf,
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
    /// Latent channels of the network (the capacity knob; f2D's cost grows with it).
    #[arg(long, default_value_t = 8)]
    pub latent: usize,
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

pub(crate) fn load_split(
    data: &Path,
    m: &Manifest,
    split: &str,
) -> anyhow::Result<Vec<ObjectRecord>> {
    m.files(data, split)
        .iter()
        .map(|f| read_object(data, f))
        .collect()
}

/// Reads one object file of a dataset; a file the manifest lists but that is
/// not there gets its own message (an interrupted copy, a hand-edited manifest).
fn read_object(data: &Path, file: &Path) -> anyhow::Result<ObjectRecord> {
    if !file.is_file() {
        bail!(
            "{}: listed in the manifest of {} but missing: re-bake the dataset (or copy it again)",
            file.display(),
            data.display()
        );
    }
    ObjectRecord::read(file)
}

pub(crate) fn effect_of(m: &Manifest, data: &Path) -> anyhow::Result<Effect> {
    Ok(match m.effect.as_str() {
        "ao" => Effect::Ao,
        "gi" => Effect::Gi,
        "sss" => Effect::Sss,
        other => bail!(
            "{}: unknown effect {other:?} in the manifest",
            data.display()
        ),
    })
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
    let m = Manifest::read(&a.data)?;
    if effect_of(&m, &a.data)? != a.effect {
        bail!(
            "{}: a {} dataset, but --effect {} was given",
            a.data.display(),
            m.effect,
            a.effect.name()
        );
    }
    if !(a.r0_min > 0.0 && a.r0_max >= a.r0_min && a.r0_max <= 1.0) {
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
    let train = load_split(&a.data, &m, "train")?;
    let val = load_split(&a.data, &m, "val")?;
    if train.is_empty() {
        bail!("{}: the dataset has no training objects", a.data.display());
    }
    let supported = dataset_min_r0(&train);
    if a.r0_min < supported {
        bail!(
            "--r0-min {}: the objects of {} are sampled too sparsely for it (they support r0 >= {supported:.4}); raise --r0-min or bake with more --points",
            a.r0_min,
            a.data.display()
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
    let mut config = NetConfig::new(a.effect, a.variant);
    config.latent = a.latent;
    config.ground_patch = m.ground_patch.unwrap_or(crate::points::LEGACY_GROUND_PATCH);
    let mut t = Trainer::new(config, options, DType::F32)?;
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
    let title = format!("training loss: {} {}", a.effect.name(), a.variant.name());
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
    meta.insert("training_data".into(), a.data.display().to_string());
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
        let e = mse(&pred, &p.target)?.to_scalar::<f32>()? * p.scale * p.scale;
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
