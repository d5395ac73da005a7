//! `deeplight eval`: every method (screen space, 2d-only, 3d-only, ours)
//! against the path-traced ground truth on the same scenes and frames —
//! accuracy (3D MSE on a baked test split, 2D MSE, DSSIM, FLIP), GPU time
//! and memory, points and network time per r0, the speed/accuracy curve,
//! temporal stability — written as a report (src/eval/report.rs).
//! References are cached on disk, keyed by everything they depend on.

use super::split_mse::{dataset_effect, split_mse};
use crate::eval::grid::Tile;
use crate::eval::report::{
    AccuracyRow, CurvePoint, FloorRow, LevelRow, Report, ReportMeta, TemporalRow, TimingRow,
};
use crate::eval::tonemap::ToneMap;
use crate::eval::{dssim, flip, mse, mse_tonemapped, temporal_metrics, ImageRgb, Mask};
use crate::gpu::{live_gpu_bytes, Context, PassTime};
use crate::headless::{new_renderer, render_with, HeadlessFrame, HeadlessOptions};
use crate::net::{Effect, Variant};
use crate::reference::{self, SamplerKind, TraceScene};
use crate::render::learned::{weights_path, LearnedSettings};
use crate::render::screen_space::{ScreenSpacePass, SsQuality};
use crate::render::RenderSettings;
use crate::scene::Scene;
use crate::util::cancel::cancel_flag;
use anyhow::{bail, ensure, Context as _, Result};
use clap::{Args, ValueEnum};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Passes that compute direct light only: the paper leaves direct
/// illumination out of every method's time ("independent of our approach").
const DIRECT_LIGHT_PASSES: [&str; 1] = [crate::render::point_light::PointLightPass::NAME];

/// Bump when the reference images change meaning (cache invalidation).
const REFERENCE_CACHE_VERSION: u32 = 1;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum EvalEffect {
    Ao,
    Gi,
    Sss,
}

impl EvalEffect {
    fn net(self) -> Effect {
        match self {
            EvalEffect::Ao => Effect::Ao,
            EvalEffect::Gi => Effect::Gi,
            EvalEffect::Sss => Effect::Sss,
        }
    }

    fn reference(self) -> reference::Effect {
        match self {
            EvalEffect::Ao => reference::Effect::Ao,
            EvalEffect::Gi => reference::Effect::Gi,
            EvalEffect::Sss => reference::Effect::Sss,
        }
    }

    /// The shipped test scenes of the effect (none of their animals was in
    /// the training data, see docs/results.md).
    fn default_scenes(self) -> Vec<PathBuf> {
        let dir = Scene::default_path()
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let names: &[&str] = match self {
            EvalEffect::Ao | EvalEffect::Gi => &["default.toml", "deer.toml", "static.toml"],
            EvalEffect::Sss => &["sss.toml", "deer-sss.toml", "envmap.toml"],
        };
        names.iter().map(|n| dir.join(n)).collect()
    }
}

/// A shading method of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum EvalMethod {
    /// The screen-space baseline (SSAO, SSGI, SSSS) at the paper's settings.
    Ss,
    #[value(name = "2d-only")]
    TwoDOnly,
    #[value(name = "3d-only")]
    ThreeDOnly,
    Ours,
}

impl EvalMethod {
    fn name(self) -> &'static str {
        match self {
            EvalMethod::Ss => "ss",
            EvalMethod::TwoDOnly => "2d-only",
            EvalMethod::ThreeDOnly => "3d-only",
            EvalMethod::Ours => "ours",
        }
    }

    fn variant(self) -> Option<Variant> {
        match self {
            EvalMethod::Ss => None,
            EvalMethod::TwoDOnly => Some(Variant::TwoDOnly),
            EvalMethod::ThreeDOnly => Some(Variant::ThreeDOnly),
            EvalMethod::Ours => Some(Variant::Ours),
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// Effects to evaluate (comma-separated: ao,gi,sss).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        required_unless_present = "replot"
    )]
    pub effect: Vec<EvalEffect>,
    /// Evaluate nothing: redraw --out's report (report.md, the plots, and
    /// --markdown) from its results.json, e.g. after a change of the plots.
    #[arg(long)]
    pub replot: bool,
    /// With --replot: take the temporal table (and its note) from the
    /// report in this folder (a `--temporal-only` run), writing the merged
    /// results.json.
    #[arg(long, requires = "replot", value_name = "REPORT_DIR")]
    pub temporal_from: Option<PathBuf>,
    /// Scene files (default: the shipped test scenes of each effect; a
    /// scene without a medium is skipped for SSS).
    #[arg(long, num_args = 1..)]
    pub scenes: Vec<PathBuf>,
    /// Baked dataset folders for the 3D MSE on their test split (one per
    /// effect; the effect is read from the manifest). Without one, the 3D
    /// MSE column stays empty for that effect.
    #[arg(long)]
    pub data: Vec<PathBuf>,
    /// Split of the datasets for the 3D MSE.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Methods to compare (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [EvalMethod::Ss, EvalMethod::TwoDOnly, EvalMethod::ThreeDOnly, EvalMethod::Ours])]
    pub methods: Vec<EvalMethod>,
    /// Evaluation resolution (images, timings, memory).
    #[arg(long, default_value = "512x512", value_parser = crate::util::parse_size)]
    pub size: (u32, u32),
    /// Keyframe of the image comparison.
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Consecutive keyframes of the temporal clip (from --frame; 0 or 1: no
    /// temporal measurement).
    #[arg(long, default_value_t = 8)]
    pub frames: usize,
    /// Resolution of the temporal clip (default: half of --size).
    #[arg(long, value_parser = crate::util::parse_size)]
    pub temporal_size: Option<(u32, u32)>,
    /// Only the temporal table (every animated scene, the reference's own
    /// floor, the eps-flicker): no still images, timings or sweeps.
    #[arg(long)]
    pub temporal_only: bool,
    /// Reference samples per pixel.
    #[arg(long, default_value_t = 512)]
    pub spp: u32,
    /// Poisson radius of the learned methods (images, Table 1, 3D MSE).
    #[arg(long, default_value_t = LearnedSettings::DEFAULT_R0)]
    pub r0: f32,
    /// r0 values of Table 2 and the speed/accuracy curve (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [0.01f32, 0.015, 0.02, 0.03, 0.04, 0.05])]
    pub r0_sweep: Vec<f32>,
    /// Frames timed per method (after the warm-up; median, min, max).
    #[arg(long, default_value_t = 10)]
    pub timing_frames: usize,
    /// Frames rendered before timing.
    #[arg(long, default_value_t = 2)]
    pub warmup: usize,
    /// Reference image cache (default: $XDG_CACHE_HOME/deeplight/reference
    /// or ~/.cache/deeplight/reference).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Report folder: report.md, results.json, curve.csv/png, grids.
    #[arg(long)]
    pub out: PathBuf,
    /// Largest tile side of the image grids: bigger images are shown
    /// box-filtered by an integer factor (metrics always use full size).
    #[arg(long, default_value_t = 256)]
    pub grid_max: u32,
    /// Also write the report's markdown here, its links pointing into --out
    /// (e.g. docs/results.md next to --out docs/results).
    #[arg(long)]
    pub markdown: Option<PathBuf>,
}

/// One method's render of one frame, on the host.
struct MethodFrame {
    effect: ImageRgb,
    mask: Mask,
    /// GPU ms of the method's own passes (direct light excluded).
    method_ms: f64,
    frame_ms: f64,
    level_counts: Option<[u32; 5]>,
    /// The Poisson radius the learned passes used (the requested one,
    /// raised to what the fixed samples support).
    effective_r0: Option<f32>,
    pass_times: Vec<PassTime>,
}

/// Renders one frame with `r` and takes it to the host.
fn render_method(
    ctx: &Arc<Context>,
    r: &mut crate::render::Renderer,
    scene: &Scene,
    o: &HeadlessOptions,
    method: EvalMethod,
) -> Result<MethodFrame> {
    let mut f = MethodFrame::new(render_with(ctx, r, scene, o)?, method)?;
    f.effective_r0 = r.learned().map(|l| l.effective_r0());
    Ok(f)
}

impl MethodFrame {
    fn new(f: HeadlessFrame, method: EvalMethod) -> Result<MethodFrame> {
        let effect = ImageRgb::from_rgba(f.width, f.height, &f.effect)?;
        let mask = Mask::from_position_id(f.width, f.height, &f.position_id)?;
        Ok(MethodFrame {
            effect,
            mask,
            method_ms: method_gpu_ms(&f.pass_times, method),
            frame_ms: f.pass_times.iter().map(|p| p.ms).sum(),
            level_counts: f.level_counts,
            effective_r0: None,
            pass_times: f.pass_times,
        })
    }

    fn pass_ms(&self, name: &str) -> f64 {
        self.pass_times
            .iter()
            .filter(|p| p.name == name)
            .map(|p| p.ms)
            .sum()
    }
}

/// GPU time of the passes that belong to `method`: the learned passes
/// (point cloud, hierarchy, f3D, f2D) or the screen-space pass; direct
/// light is left out as in the paper.
fn method_gpu_ms(passes: &[PassTime], method: EvalMethod) -> f64 {
    let own: &[&str] = match method {
        EvalMethod::Ss => &ScreenSpacePass::PASSES,
        _ => &crate::render::learned::LearnedShading::PASSES,
    };
    passes
        .iter()
        .filter(|p| own.contains(&p.name) && !DIRECT_LIGHT_PASSES.contains(&p.name))
        .map(|p| p.ms)
        .sum()
}

fn settings_for(effect: EvalEffect, method: EvalMethod, r0: f32) -> RenderSettings {
    let e = effect.net();
    RenderSettings {
        learned: method.variant().map(|variant| LearnedSettings {
            effect: e,
            variant,
            r0,
            samples: LearnedSettings::DEFAULT_SAMPLES,
        }),
        screen_space: (method == EvalMethod::Ss).then_some((e, SsQuality::Paper)),
        ..RenderSettings::default()
    }
}

/// What the whole run does, for the progress bar.
struct Progress {
    multi: MultiProgress,
    main: ProgressBar,
}

impl Progress {
    fn new(steps: u64) -> Progress {
        let multi = MultiProgress::new();
        let main = multi.add(ProgressBar::new(steps));
        main.set_style(
            ProgressStyle::with_template(
                "eval [{bar:30}] {pos}/{len} steps, {elapsed_precise} elapsed, ETA {eta}: {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        Progress { multi, main }
    }

    fn step(&self, msg: String) {
        // Without a terminal the bar is hidden: log the steps as lines.
        if self.main.is_hidden() {
            eprintln!(
                "eval [{}/{}] {msg}",
                self.main.position() + 1,
                self.main.length().unwrap_or(0)
            );
        }
        self.main.set_message(msg);
    }

    fn done(&self) {
        self.main.inc(1);
    }

    fn println(&self, line: String) {
        let _ = self.multi.println(line);
    }
}

/// Path-traced references, cached as EXR files named by a hash of the
/// scene (file, geometry at the time, light, camera), effect, time, size,
/// samples and seed.
/// Samples per pixel and seed of one reference (seed 0: the reference; 1:
/// the second one that measures its noise floor).
#[derive(Clone, Copy)]
struct RefSamples {
    spp: u32,
    seed: u64,
}

struct ReferenceCache {
    dir: PathBuf,
    rendered: u32,
    reused: u32,
}

impl ReferenceCache {
    /// The reference (seed 0) and the second one that measures its noise
    /// floor (seed 1) of one frame.
    fn get_pair(
        &mut self,
        scene: &Scene,
        effect: EvalEffect,
        frame: usize,
        size: (u32, u32),
        spp: u32,
        progress: &Progress,
    ) -> Result<(ImageRgb, ImageRgb)> {
        let mut get = |seed| {
            self.get(
                scene,
                effect,
                frame,
                size,
                RefSamples { spp, seed },
                progress,
            )
        };
        Ok((get(0)?, get(1)?))
    }

    fn new(dir: Option<PathBuf>) -> Result<ReferenceCache> {
        let dir = match dir {
            Some(d) => d,
            None => {
                let base = std::env::var_os("XDG_CACHE_HOME")
                    .filter(|v| !v.is_empty())
                    .map(PathBuf::from)
                    .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
                    .context(
                        "no cache folder: set --cache DIR (neither XDG_CACHE_HOME nor HOME is set)",
                    )?;
                base.join("deeplight").join("reference")
            }
        };
        std::fs::create_dir_all(&dir).with_context(|| {
            format!(
                "{}: cannot create the reference cache folder (choose another with --cache)",
                dir.display()
            )
        })?;
        Ok(ReferenceCache {
            dir,
            rendered: 0,
            reused: 0,
        })
    }

    fn key(
        scene: &Scene,
        effect: EvalEffect,
        t: f32,
        size: (u32, u32),
        spp: u32,
        seed: u64,
    ) -> String {
        let mut h = Fnv64::new();
        h.write(&REFERENCE_CACHE_VERSION.to_le_bytes());
        if let Some(src) = &scene.source {
            h.write(&std::fs::read(src).unwrap_or_default());
        }
        for k in &scene.keyframes {
            h.write(bytemuck::cast_slice(k));
        }
        h.write(bytemuck::cast_slice(&scene.indices));
        h.write(&scene.fps.to_le_bytes());
        h.write(format!("{:?}", scene.light).as_bytes());
        h.write(format!("{:?}", scene.camera).as_bytes());
        h.write(format!("{:?}", scene.material).as_bytes());
        h.write(format!("{:?} {}", scene.ground, scene.ao_radius).as_bytes());
        h.write(effect.reference().name().as_bytes());
        h.write(&t.to_bits().to_le_bytes());
        h.write(&size.0.to_le_bytes());
        h.write(&size.1.to_le_bytes());
        h.write(&spp.to_le_bytes());
        // Seed 0 keeps the names of caches written before seeds existed.
        let seed_tag = if seed == 0 {
            String::new()
        } else {
            h.write(&seed.to_le_bytes());
            format!("-seed{seed}")
        };
        format!(
            "{}-{}-{}x{}-{}spp{seed_tag}-{:016x}.exr",
            scene.object_name,
            effect.reference().name(),
            size.0,
            size.1,
            spp,
            h.0
        )
    }

    fn get(
        &mut self,
        scene: &Scene,
        effect: EvalEffect,
        frame: usize,
        size: (u32, u32),
        RefSamples { spp, seed }: RefSamples,
        progress: &Progress,
    ) -> Result<ImageRgb> {
        let t = scene.time_of_frame(frame);
        let path = self.dir.join(Self::key(scene, effect, t, size, spp, seed));
        if path.is_file() {
            match read_rgb_exr(&path) {
                Ok(img) if (img.width, img.height) == size => {
                    self.reused += 1;
                    return Ok(img);
                }
                // A damaged cache entry is re-rendered, not fatal.
                _ => progress.println(format!(
                    "warning: {}: unreadable cache entry, rendering it again",
                    path.display()
                )),
            }
        }
        let trace = TraceScene::from_scene(scene, t).context("building the trace scene")?;
        let settings = reference::RenderSettings {
            effect: effect.reference(),
            spp,
            width: size.0,
            height: size.1,
            seed,
            sampler: SamplerKind::Sobol,
            ao_radius: scene.ao_radius,
        };
        let bar = progress
            .multi
            .add(ProgressBar::new(size.0 as u64 * size.1 as u64));
        bar.set_style(
            ProgressStyle::with_template("  reference [{bar:30}] {pos}/{len} px, ETA {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        let image = reference::render_image(
            &trace,
            &scene.camera,
            &settings,
            Some(cancel_flag()),
            Some(&bar),
        );
        bar.finish_and_clear();
        progress.multi.remove(&bar);
        let image = image?;
        image.write_exr(&path)?;
        self.rendered += 1;
        let data = image.pixels.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        ImageRgb::new(size.0, size.1, data)
    }
}

/// FNV-1a, 64 bit: a stable hash for cache keys.
struct Fnv64(u64);

impl Fnv64 {
    fn new() -> Fnv64 {
        Fnv64(0xcbf2_9ce4_8422_2325)
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// An RGB(A) float EXR as an image.
pub fn read_rgb_exr(path: &Path) -> Result<ImageRgb> {
    use exr::prelude::*;
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| {
            (
                resolution.width(),
                vec![0f32; resolution.width() * resolution.height() * 3],
            )
        },
        |(width, px): &mut (usize, Vec<f32>),
         pos: Vec2<usize>,
         (r, g, b, _a): (f32, f32, f32, f32)| {
            let i = (pos.y() * *width + pos.x()) * 3;
            px[i..i + 3].copy_from_slice(&[r, g, b]);
        },
    )
    .with_context(|| format!("{}: cannot read the EXR", path.display()))?;
    let size = image.layer_data.size;
    let (_, data) = image.layer_data.channel_data.pixels;
    ImageRgb::new(size.width() as u32, size.height() as u32, data)
}

/// One scene of an effect.
struct EvalScene {
    name: String,
    scene: Scene,
}

fn load_scenes(effect: EvalEffect, explicit: &[PathBuf]) -> Result<Vec<EvalScene>> {
    let (paths, skip_unsupported) = if explicit.is_empty() {
        (effect.default_scenes(), false)
    } else {
        (explicit.to_vec(), true)
    };
    let mut out = Vec::new();
    for p in &paths {
        let scene = Scene::load(p).with_context(|| format!("loading scene {}", p.display()))?;
        if effect == EvalEffect::Sss && scene.material.medium.is_none() {
            if skip_unsupported {
                continue;
            }
            bail!(
                "{}: the SSS evaluation needs an object with a medium ([object.medium])",
                p.display()
            );
        }
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| scene.object_name.clone());
        out.push(EvalScene { name, scene });
    }
    ensure!(
        !out.is_empty(),
        "--scenes: none of the scenes has an object with a medium, so none can show SSS"
    );
    Ok(out)
}

fn check_args(a: &EvalArgs) -> Result<()> {
    ensure!(!a.methods.is_empty(), "--methods: give at least one method");
    ensure!(
        a.spp > 0,
        "--spp 0: the reference needs at least 1 sample per pixel"
    );
    ensure!(
        a.timing_frames > 0,
        "--timing-frames 0: time at least one frame"
    );
    for &r0 in a.r0_sweep.iter().chain([&a.r0]) {
        ensure!(
            r0.is_finite() && r0 > 0.0 && r0 <= 1.0,
            "r0 {r0}: must be in (0, 1] (the viewer's range is 0.005-0.05)"
        );
    }
    let (w, h) = a.size;
    ensure!(
        w >= 8 && h >= 8,
        "--size {w}x{h}: at least 8x8 (SSIM's window is 11 px)"
    );
    if let Some((tw, th)) = a.temporal_size {
        ensure!(
            tw >= 8 && th >= 8,
            "--temporal-size {tw}x{th}: at least 8x8"
        );
    }
    if let Some(md) = &a.markdown {
        ensure!(
            md.extension().is_some_and(|e| e == "md"),
            "--markdown {}: expected a .md file",
            md.display()
        );
    }
    for d in &a.data {
        ensure!(
            d.is_dir(),
            "--data {}: no such dataset folder (bake one with `deeplight bake`)",
            d.display()
        );
    }
    Ok(())
}

pub fn run_eval(a: EvalArgs) -> Result<()> {
    if a.replot {
        return replot(&a);
    }
    check_args(&a)?;
    let mut effects = a.effect.clone();
    effects.dedup();
    // Datasets by effect (validated before any long work starts).
    let mut datasets: Vec<(Effect, PathBuf)> = Vec::new();
    for d in &a.data {
        let e = dataset_effect(d)?;
        ensure!(
            !datasets.iter().any(|(x, _)| *x == e),
            "--data: two datasets for {}",
            e.name()
        );
        datasets.push((e, d.clone()));
    }
    let mut scenes = Vec::new();
    for &e in &effects {
        scenes.push(load_scenes(e, &a.scenes)?);
    }
    if a.temporal_only {
        ensure!(
            a.frames >= 2,
            "--temporal-only with --frames {}: a clip needs at least 2 keyframes",
            a.frames
        );
        for (e, sc) in effects.iter().zip(&scenes) {
            ensure!(
                sc.iter().any(|s| s.scene.is_animated()),
                "--temporal-only: none of the {} scenes is animated (give --scenes with an animation)",
                e.net().name()
            );
        }
    }
    let ctx = Arc::new(Context::headless().context("initialising Vulkan")?);
    let load_at_start = load_average();
    let mut cache = ReferenceCache::new(a.cache.clone())?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create the report folder", a.out.display()))?;

    let temporal = a.frames >= 2;
    let steps: u64 = effects
        .iter()
        .zip(&scenes)
        .map(|(_, sc)| {
            let learned = a.methods.iter().filter(|m| m.variant().is_some()).count() as u64;
            let animated = sc.iter().filter(|s| s.scene.is_animated()).count() as u64;
            let clips = if temporal {
                animated * (a.methods.len() as u64 + 1)
            } else {
                0
            };
            if a.temporal_only {
                return clips;
            }
            sc.len() as u64 * (1 + a.methods.len() as u64) // references + method renders
                + a.methods.len() as u64 // timings
                + a.r0_sweep.len() as u64 * learned.max(1) + 2 // sweep + size sweep
                + clips
                + learned // 3D MSE
        })
        .sum();
    let progress = Progress::new(steps);
    let mut report = Report {
        meta: ReportMeta {
            title: "deeplight evaluation".into(),
            scene: scenes
                .iter()
                .flatten()
                .map(|s| s.name.clone())
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect::<Vec<_>>()
                .join(", "),
            device: ctx.device_name.clone(),
            width: a.size.0,
            height: a.size.1,
            flip_ppd: crate::eval::FLIP_DEFAULT_PPD,
            curve_metric: "2D MSE (linear, scene 1 of the effect)".into(),
            notes: Vec::new(),
        },
        ..Default::default()
    };
    for (&effect, scenes) in effects.iter().zip(&scenes) {
        eval_effect(
            &a,
            &ctx,
            effect,
            scenes,
            datasets
                .iter()
                .find(|(e, _)| *e == effect.net())
                .map(|(_, d)| d.as_path()),
            &mut cache,
            &progress,
            &mut report,
        )?;
    }
    progress.main.finish_and_clear();
    let temporal_size = a.temporal_size.unwrap_or((a.size.0 / 2, a.size.1 / 2));
    let temporal_note = if temporal {
        format!(
            "Temporal stability: keyframes {}..{} of every animated scene at {}x{}, references at {} spp. Reference floor: the temporal error of a second reference of the same frames (another seed) against the first — the reference's own noise, which adds to every method's temporal error alike. Eps-flicker: mean |change| of the method's output when only the animation time advances by {:?} keyframes (static camera and light; no reference needed).",
            a.frame,
            a.frame + a.frames - 1,
            temporal_size.0,
            temporal_size.1,
            a.spp,
            EPS_KEYFRAMES
        )
    } else {
        "Temporal stability: not measured (--frames < 2).".to_string()
    };
    if a.temporal_only {
        report.meta.title = "deeplight evaluation: temporal stability".into();
        (report.meta.width, report.meta.height) = (temporal_size.0.max(8), temporal_size.1.max(8));
        report.meta.notes.push(temporal_note);
        report.meta.notes.push(format!(
            "Learned methods at r0 {} with {} surface samples; screen space at the paper's settings.",
            a.r0,
            LearnedSettings::DEFAULT_SAMPLES
        ));
    } else {
        report.meta.notes.extend([
            format!(
            "Reference: the CPU path tracer (`deeplight reference`), {} spp per pixel, one ray \
             through each pixel centre; {} rendered this run, {} from the cache {}.",
            a.spp,
            cache.rendered,
            cache.reused,
            cache.dir.display()
        ),
            format!(
            "Images of keyframe {} at {}x{}; learned methods at r0 {} with {} surface samples; \
             screen space at the paper's settings (SSAO 16 directions x 32 steps, SSGI/SSSS \
             54 x 54 px).",
            a.frame,
            a.size.0,
            a.size.1,
            a.r0,
            LearnedSettings::DEFAULT_SAMPLES
        ),
            format!(
            "Table 1: GPU ms of each method's own passes (point cloud, hierarchy, f3D, f2D; or \
             the screen-space pass), median of {} frames of the animation after {} warm-up \
             frames; direct light (shadow maps, G-buffer, light at the points, composite) is \
             left out as in the paper, the frame median includes it. Memory: GPU bytes the \
             method adds to the renderer with the effect off.",
            a.timing_frames, a.warmup
        ),
            format!(
                "Image grids: tiles box-filtered to at most {} px a side (the metrics use the \
             full images); the error row is FLIP on the shown tiles.",
                a.grid_max
            ),
            format!(
                "Table 2 and the curve list the Poisson radius the passes used: a requested r0 \
             below what the {} fixed surface samples support is raised to it \
             (docs/learned-shading.md, min_r0).",
                LearnedSettings::DEFAULT_SAMPLES
            ),
            "Table 2 and the curve: scene 1 of each effect.".to_string(),
            temporal_note,
        ]);
    }
    if let (Some(start), Some(end)) = (load_at_start, load_average()) {
        report.meta.notes.push(format!(
            "Machine load (1-minute load average) at the start and end of the run: \
             {start:.1} and {end:.1} on {} cores; GPU times on a CPU driver such as \
             lavapipe grow with it.",
            std::thread::available_parallelism().map_or(0, |n| n.get())
        ));
    }
    report.write(&a.out)?;
    if let Some(md) = &a.markdown {
        let prefix = link_prefix(md, &a.out);
        let text = report.to_markdown_linked(&prefix);
        crate::util::atomic_write(md, |tmp| Ok(std::fs::write(tmp, &text)?))?;
    }
    let wins = report.comparisons();
    println!(
        "wrote {} (ours better in {} of {} comparisons; references: {} rendered, {} cached)",
        a.out.join(crate::eval::report::REPORT_MD).display(),
        wins.iter().filter(|c| c.ours_wins).count(),
        wins.len(),
        cache.rendered,
        cache.reused
    );
    Ok(())
}

/// `--replot`: the report of --out rewritten from its results.json.
fn replot(a: &EvalArgs) -> Result<()> {
    if let Some(md) = &a.markdown {
        ensure!(
            md.extension().is_some_and(|e| e == "md"),
            "--markdown {}: expected a .md file",
            md.display()
        );
    }
    let json = a.out.join(crate::eval::report::RESULTS_JSON);
    ensure!(
        json.is_file(),
        "--replot: {} does not exist (run `deeplight eval ... --out {}` first)",
        json.display(),
        a.out.display()
    );
    let mut report = Report::read_json(&json)?;
    if let Some(dir) = &a.temporal_from {
        let from = dir.join(crate::eval::report::RESULTS_JSON);
        let other = Report::read_json(&from)
            .with_context(|| format!("--temporal-from {}", dir.display()))?;
        ensure!(
            !other.temporal.is_empty(),
            "--temporal-from {}: its report has no temporal table",
            dir.display()
        );
        let is_temporal = |n: &String| n.starts_with("Temporal stability");
        report.meta.notes.retain(|n| !is_temporal(n));
        report.temporal = other.temporal;
        for n in other.meta.notes.iter().filter(|n| is_temporal(n)) {
            report.meta.notes.push(format!(
                "{n} Measured in a separate run (`eval --temporal-only --out {}`) on {}.",
                dir.display(),
                other.meta.device
            ));
        }
    }
    report.write(&a.out)?;
    if let Some(md) = &a.markdown {
        let prefix = link_prefix(md, &a.out);
        let text = report.to_markdown_linked(&prefix);
        crate::util::atomic_write(md, |tmp| Ok(std::fs::write(tmp, &text)?))?;
    }
    println!(
        "redrew {} from {}",
        a.out.join(crate::eval::report::REPORT_MD).display(),
        json.display()
    );
    Ok(())
}

/// The 1-minute load average (Linux), to qualify the timings.
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// The folder of `out` as seen from the folder of `markdown` ("" when the
/// same), with a trailing slash.
fn link_prefix(markdown: &Path, out: &Path) -> String {
    let md_dir = markdown.parent().unwrap_or(Path::new(""));
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let (md_dir, out) = (abs(md_dir), abs(out));
    let rel = out
        .strip_prefix(&md_dir)
        .map(Path::to_path_buf)
        .unwrap_or(out);
    let s = rel.to_string_lossy().replace('\\', "/");
    if s.is_empty() {
        s
    } else {
        format!("{s}/")
    }
}

#[allow(clippy::too_many_arguments)]
fn eval_effect(
    a: &EvalArgs,
    ctx: &Arc<Context>,
    effect: EvalEffect,
    scenes: &[EvalScene],
    data: Option<&Path>,
    cache: &mut ReferenceCache,
    progress: &Progress,
    report: &mut Report,
) -> Result<()> {
    let ename = effect.net().name();
    // Accuracy sums over scenes: (2D MSE, tone-mapped, DSSIM, FLIP).
    let mut sums: Vec<[f64; 4]> = vec![[0.0; 4]; a.methods.len()];
    for (si, sc) in scenes.iter().enumerate() {
        if a.temporal_only {
            if a.frames >= 2 && sc.scene.is_animated() {
                temporal_rows(a, ctx, effect, sc, cache, progress, report)?;
            }
            continue;
        }
        progress.step(format!("{ename} {}: reference", sc.name));
        let (reference, second) =
            cache.get_pair(&sc.scene, effect, a.frame, a.size, a.spp, progress)?;
        progress.done();
        let mut tiles = Vec::new();
        let mut mask0: Option<Mask> = None;
        let mut renders = Vec::new();
        for &m in &a.methods {
            progress.step(format!("{ename} {}: {}", sc.name, m.name()));
            let f = render_once(ctx, &sc.scene, effect, m, a.r0, a.size, a.frame)?;
            progress.done();
            renders.push((m, f));
        }
        for (mi, (m, f)) in renders.iter().enumerate() {
            let mask = mask0.get_or_insert_with(|| f.mask.clone()).clone();
            let what = format!("{ename} {} {}", sc.name, m.name());
            f.effect.check_finite(&what)?;
            let row = [
                mse(&reference, &f.effect, &mask)?,
                mse_tonemapped(&reference, &f.effect, &mask)?,
                dssim(&reference, &f.effect, &mask)?,
                flip(
                    &tone(&reference, &reference, &mask)?,
                    &tone(&reference, &f.effect, &mask)?,
                    &mask,
                    crate::eval::FLIP_DEFAULT_PPD,
                )?,
            ];
            for k in 0..4 {
                sums[mi][k] += row[k];
            }
            report.accuracy.push(AccuracyRow {
                effect: ename.into(),
                method: m.name().into(),
                scene: Some(sc.name.clone()),
                mse_3d: None,
                mse_2d: row[0],
                mse_2d_tonemapped: Some(row[1]),
                dssim: row[2],
                flip: row[3],
            });
            tiles.push(Tile {
                label: m.name().into(),
                image: tone(&reference, &f.effect, &mask)?,
            });
        }
        let mask = mask0.context("no method rendered")?;
        report.reference_floor.push(FloorRow {
            effect: ename.into(),
            scene: sc.name.clone(),
            mse_2d: mse(&reference, &second, &mask)?,
            dssim: dssim(&reference, &second, &mask)?,
            flip: flip(
                &tone(&reference, &reference, &mask)?,
                &tone(&reference, &second, &mask)?,
                &mask,
                crate::eval::FLIP_DEFAULT_PPD,
            )?,
        });
        tiles.push(Tile {
            label: format!("reference ({} spp)", a.spp),
            image: tone(&reference, &reference, &mask)?,
        });
        let k = a.size.0.max(a.size.1).div_ceil(a.grid_max.max(8));
        let tiles: Vec<Tile> = tiles
            .into_iter()
            .map(|t| Tile {
                label: t.label,
                image: shrink(&t.image, k),
            })
            .collect();
        let grid_mask = shrink_mask(&mask, k)?;
        report.add_comparison_grid(
            &a.out,
            &format!("grid-{ename}-{}.png", sc.name),
            &format!(
                "{} on {} (keyframe {}, {}x{}), tone-mapped by the reference",
                ename.to_uppercase(),
                sc.name,
                a.frame,
                a.size.0,
                a.size.1
            ),
            &tiles,
            &grid_mask,
        )?;
        if si == 0 {
            timings_and_sweeps(
                a, ctx, effect, sc, &reference, &mask, cache, progress, report,
            )?;
        }
        // Every animated clip (on a still one every method scores 0).
        if a.frames >= 2 && sc.scene.is_animated() {
            temporal_rows(a, ctx, effect, sc, cache, progress, report)?;
        }
    }
    if a.temporal_only {
        return Ok(());
    }
    // Scene means, with the 3D MSE of the learned variants.
    let n = scenes.len() as f64;
    for (mi, &m) in a.methods.iter().enumerate() {
        let mse_3d = match (m.variant(), data) {
            (Some(v), Some(d)) => {
                progress.step(format!("{ename} {}: 3D MSE on {}", m.name(), d.display()));
                let w = weights_path(effect.net(), v);
                let r = split_mse(&w, d, &a.split, a.r0)
                    .with_context(|| format!("3D MSE of {}", w.display()))?;
                progress.done();
                Some(r.mean as f64)
            }
            _ => None,
        };
        report.accuracy.push(AccuracyRow {
            effect: ename.into(),
            method: m.name().into(),
            scene: None,
            mse_3d,
            mse_2d: sums[mi][0] / n,
            mse_2d_tonemapped: Some(sums[mi][1] / n),
            dssim: sums[mi][2] / n,
            flip: sums[mi][3] / n,
        });
    }
    Ok(())
}

/// Box filter by `k` x `k` pixel blocks (partial blocks at the right and
/// bottom edges are dropped); `k <= 1` returns the image.
fn shrink(img: &ImageRgb, k: u32) -> ImageRgb {
    if k <= 1 {
        return img.clone();
    }
    let (w, h) = (img.width / k, img.height / k);
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0.0f32; 3];
            for dy in 0..k {
                for dx in 0..k {
                    let p = img.pixel(x * k + dx, y * k + dy);
                    for c in 0..3 {
                        sum[c] += p[c];
                    }
                }
            }
            data.extend(sum.map(|v| v / (k * k) as f32));
        }
    }
    ImageRgb {
        width: w,
        height: h,
        data,
    }
}

/// The mask shrunk as [`shrink`]: a block counts when most of it does.
fn shrink_mask(mask: &Mask, k: u32) -> Result<Mask> {
    if k <= 1 {
        return Ok(mask.clone());
    }
    let (w, h) = (mask.width / k, mask.height / k);
    let mut bits = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let n = (0..k * k)
                .filter(|i| mask.get(x * k + i % k, y * k + i / k))
                .count() as u32;
            bits.push(2 * n > k * k);
        }
    }
    Mask::new(w, h, bits)
}

/// The reference's tone map applied to `img`.
fn tone(reference: &ImageRgb, img: &ImageRgb, mask: &Mask) -> Result<ImageRgb> {
    Ok(ToneMap::from_reference(reference, mask)?.apply(img))
}

fn options(
    scene: &Scene,
    effect: EvalEffect,
    method: EvalMethod,
    r0: f32,
    size: (u32, u32),
    frame: usize,
) -> HeadlessOptions {
    HeadlessOptions {
        width: size.0,
        height: size.1,
        time: scene.time_of_frame(frame),
        settings: settings_for(effect, method, r0),
        camera: None,
        weights: None,
    }
}

fn render_once(
    ctx: &Arc<Context>,
    scene: &Scene,
    effect: EvalEffect,
    method: EvalMethod,
    r0: f32,
    size: (u32, u32),
    frame: usize,
) -> Result<MethodFrame> {
    let o = options(scene, effect, method, r0, size, frame);
    let mut r = new_renderer(ctx, scene, &o)?;
    render_method(ctx, &mut r, scene, &o, method)
}

/// GPU times of `warmup + n` frames of the animation from `frame` with
/// one renderer, warm-up dropped.
#[allow(clippy::too_many_arguments)]
fn time_frames(
    ctx: &Arc<Context>,
    scene: &Scene,
    effect: EvalEffect,
    method: EvalMethod,
    r0: f32,
    size: (u32, u32),
    first: usize,
    warmup: usize,
    n: usize,
) -> Result<Vec<MethodFrame>> {
    let o = options(scene, effect, method, r0, size, first);
    let mut r = new_renderer(ctx, scene, &o)?;
    // Time every pass, also where a static scene would re-use its latents.
    r.set_latent_reuse(false);
    let mut out = Vec::new();
    for i in 0..warmup + n {
        let oi = HeadlessOptions {
            time: scene.time_of_frame(first + i),
            ..o.clone()
        };
        let f = render_method(ctx, &mut r, scene, &oi, method)?;
        if i >= warmup {
            out.push(f);
        }
    }
    Ok(out)
}

/// An f32 as the f64 of its shortest decimal form (0.03, not
/// 0.029999999329447746), for the report.
fn decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(v as f64)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

/// GPU bytes a renderer with `method` holds beyond one with the effect off.
fn method_memory(
    ctx: &Arc<Context>,
    scene: &Scene,
    effect: EvalEffect,
    method: EvalMethod,
    r0: f32,
    size: (u32, u32),
) -> Result<f64> {
    let before = live_gpu_bytes();
    let off = HeadlessOptions {
        settings: RenderSettings::default(),
        ..options(scene, effect, method, r0, size, 0)
    };
    let base = {
        let _r = new_renderer(ctx, scene, &off)?;
        live_gpu_bytes() - before
    };
    let with = {
        let _r = new_renderer(ctx, scene, &options(scene, effect, method, r0, size, 0))?;
        live_gpu_bytes() - before
    };
    Ok(with.saturating_sub(base) as f64 / 1e6)
}

/// Table 1 (every method), Table 2 and the speed/accuracy curve (r0 sweep
/// of the learned methods, screen-space presets, a resolution sweep of
/// ours) on one scene.
#[allow(clippy::too_many_arguments)]
fn timings_and_sweeps(
    a: &EvalArgs,
    ctx: &Arc<Context>,
    effect: EvalEffect,
    sc: &EvalScene,
    reference: &ImageRgb,
    mask: &Mask,
    cache: &mut ReferenceCache,
    progress: &Progress,
    report: &mut Report,
) -> Result<()> {
    let ename = effect.net().name();
    for &m in &a.methods {
        progress.step(format!("{ename} {}: timing {}", sc.name, m.name()));
        let frames = time_frames(
            ctx,
            &sc.scene,
            effect,
            m,
            a.r0,
            a.size,
            a.frame,
            a.warmup,
            a.timing_frames,
        )?;
        let ms: Vec<f64> = frames.iter().map(|f| f.method_ms).collect();
        let frame_ms: Vec<f64> = frames.iter().map(|f| f.frame_ms).collect();
        let memory = method_memory(ctx, &sc.scene, effect, m, a.r0, a.size)?;
        let mut row = TimingRow::from_samples(ename, m.name(), &ms, Some(memory))?;
        row.frame_ms_median = Some(median(&frame_ms));
        report.timings.push(row);
        progress.done();
    }
    // r0 sweep: Table 2 (ours) and the curve (every learned method).
    let learned: Vec<EvalMethod> = a
        .methods
        .iter()
        .copied()
        .filter(|m| m.variant().is_some())
        .collect();
    for &m in &learned {
        for &r0 in &a.r0_sweep {
            progress.step(format!("{ename} {}: {} at r0 {r0}", sc.name, m.name()));
            let (f, timed) = sweep_point(a, ctx, &sc.scene, effect, m, r0, a.size)?;
            f.effect
                .check_finite(&format!("{ename} {} at r0 {r0}", m.name()))?;
            let error = mse(reference, &f.effect, mask)?;
            let ms = median(&timed.iter().map(|f| f.method_ms).collect::<Vec<_>>());
            let r0_used = f.effective_r0.unwrap_or(r0);
            report.curve.push(CurvePoint {
                effect: ename.into(),
                method: m.name().into(),
                r0: Some(decimal(r0_used)),
                gpu_ms: ms,
                error,
            });
            if m == EvalMethod::Ours {
                let l0 = f.level_counts.map_or(0, |c| c[1]) as u64;
                report.levels.push(LevelRow {
                    effect: ename.into(),
                    r0: decimal(r0_used),
                    l0_points: l0,
                    f3d_ms: median(&timed.iter().map(|f| f.pass_ms("f3D")).collect::<Vec<_>>()),
                    f2d_ms: median(&timed.iter().map(|f| f.pass_ms("f2D")).collect::<Vec<_>>()),
                });
            }
            progress.done();
        }
    }
    // Screen space: its presets as points.
    if a.methods.contains(&EvalMethod::Ss) {
        progress.step(format!("{ename} {}: screen-space presets", sc.name));
        for q in [SsQuality::Paper, SsQuality::Fast] {
            let mut o = options(&sc.scene, effect, EvalMethod::Ss, a.r0, a.size, a.frame);
            o.settings.screen_space = Some((effect.net(), q));
            let mut r = new_renderer(ctx, &sc.scene, &o)?;
            let mut ms = Vec::new();
            let mut last = None;
            for _ in 0..a.warmup.min(1) + a.timing_frames.min(3) {
                let f = render_method(ctx, &mut r, &sc.scene, &o, EvalMethod::Ss)?;
                ms.push(f.method_ms);
                last = Some(f);
            }
            let f = last.context("no frame")?;
            report.curve.push(CurvePoint {
                effect: ename.into(),
                method: format!("ss ({})", ss_quality_name(q)),
                r0: None,
                gpu_ms: median(&ms[a.warmup.min(1).min(ms.len() - 1)..]),
                error: mse(reference, &f.effect, mask)?,
            });
        }
    }
    progress.done();
    // Resolution sweep of ours at the evaluation r0 (references per size).
    if a.methods.contains(&EvalMethod::Ours) {
        progress.step(format!("{ename} {}: resolution sweep", sc.name));
        for div in [4u32, 2, 1] {
            let size = (a.size.0 / div, a.size.1 / div);
            if size.0 < 8 || size.1 < 8 {
                continue;
            }
            let reference = cache.get(
                &sc.scene,
                effect,
                a.frame,
                size,
                RefSamples {
                    spp: a.spp,
                    seed: 0,
                },
                progress,
            )?;
            let (f, timed) = sweep_point(a, ctx, &sc.scene, effect, EvalMethod::Ours, a.r0, size)?;
            report.curve.push(CurvePoint {
                effect: ename.into(),
                method: "ours (size sweep)".into(),
                r0: Some(decimal(a.r0)),
                gpu_ms: median(&timed.iter().map(|f| f.method_ms).collect::<Vec<_>>()),
                error: mse(&reference, &f.effect, &f.mask)?,
            });
        }
    }
    progress.done();
    Ok(())
}

/// One point of a sweep with one renderer: the frame `--frame` (for the
/// error; it is also the warm-up) and up to 3 timed frames after it.
fn sweep_point(
    a: &EvalArgs,
    ctx: &Arc<Context>,
    scene: &Scene,
    effect: EvalEffect,
    method: EvalMethod,
    r0: f32,
    size: (u32, u32),
) -> Result<(MethodFrame, Vec<MethodFrame>)> {
    let mut frames = time_frames(
        ctx,
        scene,
        effect,
        method,
        r0,
        size,
        a.frame,
        0,
        1 + a.timing_frames.min(3),
    )?;
    let first = frames.remove(0);
    Ok((first, frames))
}

fn ss_quality_name(q: SsQuality) -> &'static str {
    match q {
        SsQuality::Paper => "paper",
        SsQuality::Fast => "fast",
    }
}

/// Animation steps of the reference-free flicker, in keyframes.
pub const EPS_KEYFRAMES: [f64; 3] = [0.5, 0.05, 0.005];

/// Temporal error and flicker over the clip, the reference's own floor (a
/// second reference of the same frames with another seed, scored as a
/// method), the eps-flicker and the static flicker.
fn temporal_rows(
    a: &EvalArgs,
    ctx: &Arc<Context>,
    effect: EvalEffect,
    sc: &EvalScene,
    cache: &mut ReferenceCache,
    progress: &Progress,
    report: &mut Report,
) -> Result<()> {
    let ename = effect.net().name();
    let size = a.temporal_size.unwrap_or((a.size.0 / 2, a.size.1 / 2));
    let size = (size.0.max(8), size.1.max(8));
    progress.step(format!(
        "{ename} {}: temporal references (2 seeds)",
        sc.name
    ));
    let mut refs = Vec::new();
    let mut refs_b = Vec::new();
    for k in 0..a.frames {
        let (r, r_b) = cache.get_pair(&sc.scene, effect, a.frame + k, size, a.spp, progress)?;
        refs.push(r);
        refs_b.push(r_b);
    }
    progress.done();
    let mut floor = None;
    for &m in &a.methods {
        progress.step(format!("{ename} {}: temporal clip, {}", sc.name, m.name()));
        let frames = time_frames(ctx, &sc.scene, effect, m, a.r0, size, a.frame, 0, a.frames)?;
        let images: Vec<ImageRgb> = frames.iter().map(|f| f.effect.clone()).collect();
        let masks: Vec<Mask> = frames.iter().map(|f| f.mask.clone()).collect();
        let t = temporal_metrics(&images, &refs, &masks)?;
        // The masks are the G-buffer's, the same for every method.
        let floor = *floor.get_or_insert(temporal_metrics(&refs_b, &refs, &masks)?.temporal_error);
        // Static camera and light: the animation advanced by eps keyframes.
        let o = options(&sc.scene, effect, m, a.r0, size, a.frame);
        let mut r = new_renderer(ctx, &sc.scene, &o)?;
        r.set_latent_reuse(false);
        let base = render_method(ctx, &mut r, &sc.scene, &o, m)?;
        let mut eps_flicker = Vec::new();
        for eps in EPS_KEYFRAMES {
            let oe = HeadlessOptions {
                time: o.time + (eps / sc.scene.fps as f64) as f32,
                ..o.clone()
            };
            let f = render_method(ctx, &mut r, &sc.scene, &oe, m)?;
            let fl = crate::eval::flicker(
                &[base.effect.clone(), f.effect],
                std::slice::from_ref(&base.mask),
            )?;
            eps_flicker.push([eps, fl]);
        }
        // Static: the same frame twice with one renderer.
        let again = render_method(ctx, &mut r, &sc.scene, &o, m)?;
        let static_flicker = crate::eval::flicker(
            &[base.effect.clone(), again.effect],
            std::slice::from_ref(&base.mask),
        )?;
        report.temporal.push(TemporalRow {
            effect: ename.into(),
            method: m.name().into(),
            scene: Some(sc.name.clone()),
            temporal_error: t.temporal_error,
            flicker: t.flicker,
            reference_flicker: Some(t.reference_flicker),
            static_flicker: Some(static_flicker),
            reference_floor: Some(floor),
            eps_flicker,
        });
        progress.done();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_time_leaves_out_direct_light_and_raster_passes() {
        let p = |name, ms| PassTime { name, ms };
        let passes = [
            p("shadow maps", 5.0),
            p("point hierarchy", 2.0),
            p(crate::render::point_light::PointLightPass::NAME, 1.0),
            p("f3D", 10.0),
            p("f2D", 3.0),
            p("SSAO", 7.0),
            p("composite", 4.0),
        ];
        assert_eq!(method_gpu_ms(&passes, EvalMethod::Ours), 15.0);
        assert_eq!(method_gpu_ms(&passes, EvalMethod::Ss), 7.0);
    }

    #[test]
    fn cache_keys_change_with_every_input() {
        let scene = Scene::load(&Scene::default_path()).unwrap();
        let k = |e, t, s, spp| ReferenceCache::key(&scene, e, t, s, spp, 0);
        let base = k(EvalEffect::Ao, 0.0, (32, 32), 16);
        assert_eq!(base, k(EvalEffect::Ao, 0.0, (32, 32), 16));
        for other in [
            k(EvalEffect::Gi, 0.0, (32, 32), 16),
            k(EvalEffect::Ao, 0.5, (32, 32), 16),
            k(EvalEffect::Ao, 0.0, (32, 16), 16),
            k(EvalEffect::Ao, 0.0, (32, 32), 17),
            ReferenceCache::key(&scene, EvalEffect::Ao, 0.0, (32, 32), 16, 1),
        ] {
            assert_ne!(base, other);
        }
        let mut moved = scene.clone();
        moved.camera.position.x += 0.01;
        assert_ne!(
            base,
            ReferenceCache::key(&moved, EvalEffect::Ao, 0.0, (32, 32), 16, 0)
        );
    }

    #[test]
    fn grids_shrink_by_box_filtering() {
        let img = ImageRgb::new(4, 2, (0..24).map(|v| v as f32).collect()).unwrap();
        let s = shrink(&img, 2);
        assert_eq!((s.width, s.height), (2, 1));
        // Block of pixels 0, 1, 4, 5 (channel 0: 0, 3, 12, 15).
        assert_eq!(s.pixel(0, 0)[0], 7.5);
        assert_eq!(shrink(&img, 1), img);
        let m = Mask::new(
            4,
            2,
            vec![true, true, false, false, true, false, false, false],
        )
        .unwrap();
        let sm = shrink_mask(&m, 2).unwrap();
        assert_eq!(sm.bits, vec![true, false]);
    }

    #[test]
    fn markdown_links_point_into_the_report_folder() {
        assert_eq!(
            link_prefix(Path::new("docs/results.md"), Path::new("docs/results")),
            "results/"
        );
        assert_eq!(link_prefix(Path::new("r/report2.md"), Path::new("r")), "");
    }
}
