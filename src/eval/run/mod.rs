//! `deeplight eval`: every method (screen space, 2d-only, 3d-only, ours)
//! against the path-traced ground truth on the same scenes and frames —
//! accuracy (3D MSE on a baked test split, 2D MSE, DSSIM, FLIP), GPU time
//! and memory, points and network time per r0, the speed/accuracy curve,
//! temporal stability — written as a report (src/eval/report/).
//! References are cached on disk, keyed by everything they depend on.

mod cache;
mod effect;
mod temporal;
mod timing;

pub use self::cache::read_rgb_exr;
use self::cache::{RefSamples, ReferenceCache};
use self::effect::eval_effect;
use self::temporal::temporal_rows;
pub use self::temporal::EPS_KEYFRAMES;
use self::timing::timings_and_sweeps;
use crate::core::{Effect, Method};
use crate::eval::grid::Tile;
use crate::eval::report::{
    AccuracyRow, CurvePoint, FloorRow, LevelRow, Report, ReportMeta, TemporalRow, TimingRow,
};
use crate::eval::split_mse::{dataset_effect, split_mse};
use crate::eval::tonemap::ToneMap;
use crate::eval::{
    dssim, flip, mse, mse_tonemapped, part_bias, relative_bias, temporal_metrics, ImageRgb, Mask,
};
use crate::gpu::{live_gpu_bytes, Context, PassTime};
use crate::headless::{new_renderer, render_with, HeadlessFrame, HeadlessOptions};
use crate::reference::{self, SamplerKind, TraceScene};
use crate::render::learned::{weights_path, LearnedSettings};
use crate::render::screen_space::{ScreenSpacePass, SsQuality};
use crate::render::RenderSettings;
use crate::scene::Scene;
use crate::util::cancel::cancel_flag;
use anyhow::{bail, ensure, Context as _, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Passes that compute direct light only: the paper leaves direct
/// illumination out of every method's time ("independent of our approach").
const DIRECT_LIGHT_PASSES: [&str; 1] = [crate::render::point_light::PointLightPass::NAME];

/// The shipped test scenes of `effect` (none of their animals was in the
/// training data, and the T-rex is in the datasets' held-out test split;
/// see docs/results.md).
fn default_scenes(effect: Effect) -> Vec<PathBuf> {
    let dir = Scene::default_path()
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let names: &[&str] = match effect {
        Effect::Ao | Effect::Gi => &["default.toml", "deer.toml", "static.toml", "fox.toml"],
        Effect::Sss => &["sss.toml", "deer-sss.toml", "envmap.toml", "trex-sss.toml"],
    };
    names.iter().map(|n| dir.join(n)).collect()
}

/// What `deeplight eval` measures and where it writes (the command line's
/// `cli::eval::EvalOptions`, as plain data).
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Effects to evaluate (comma-separated: ao,gi,sss).
    pub effect: Vec<Effect>,
    /// Evaluate nothing: redraw --out's report (report.md, the plots, and
    /// --markdown) from its results.json, e.g. after a change of the plots.
    pub replot: bool,
    /// With --replot: take the temporal table (and its note) from the
    /// report in this folder (a `--temporal-only` run), writing the merged
    /// results.json.
    pub temporal_from: Option<PathBuf>,
    /// With --replot: the effects this report lacks taken from the report in
    /// this folder (rows, grids, curve), e.g. after evaluating one effect again.
    pub effects_from: Option<PathBuf>,
    /// Scene files (default: the shipped test scenes of each effect; a
    /// scene without a medium is skipped for SSS).
    pub scenes: Vec<PathBuf>,
    /// Baked dataset folders for the 3D MSE on their test split (one per
    /// effect; the effect is read from the manifest). Without one, the 3D
    /// MSE column stays empty for that effect.
    pub data: Vec<PathBuf>,
    /// Split of the datasets for the 3D MSE.
    pub split: String,
    /// Methods to compare (comma-separated).
    pub methods: Vec<Method>,
    /// Evaluation resolution (images, timings, memory).
    pub size: (u32, u32),
    /// Keyframe of the image comparison.
    pub frame: usize,
    /// Consecutive keyframes of the temporal clip (from --frame; 0 or 1: no
    /// temporal measurement).
    pub frames: usize,
    /// Resolution of the temporal clip (default: half of --size).
    pub temporal_size: Option<(u32, u32)>,
    /// Only the temporal table (every animated scene, the reference's own
    /// floor, the eps-flicker): no still images, timings or sweeps.
    pub temporal_only: bool,
    /// Reference samples per pixel.
    pub spp: u32,
    /// Per-scene overrides of `spp` (`--scene-spp NAME=SPP`).
    pub scene_spp: Vec<(String, u32)>,
    /// Poisson radius of the learned methods (images, Table 1, 3D MSE).
    pub r0: f32,
    /// Sample sets per frame of the learned methods (`--sample-sets`).
    pub sample_sets: u32,
    /// r0 values of Table 2 and the speed/accuracy curve (comma-separated).
    pub r0_sweep: Vec<f32>,
    /// Frames timed per method (after the warm-up; median, min, max).
    pub timing_frames: usize,
    /// Frames rendered before timing.
    pub warmup: usize,
    /// Reference image cache (default: $XDG_CACHE_HOME/deeplight/reference
    /// or ~/.cache/deeplight/reference).
    pub cache: Option<PathBuf>,
    /// Report folder: report.md, results.json, curve.csv/png, grids.
    pub out: PathBuf,
    /// Largest tile side of the image grids: bigger images are shown
    /// box-filtered by an integer factor (metrics always use full size).
    pub grid_max: u32,
    /// Also write the report's markdown here, its links pointing into --out
    /// (e.g. docs/results.md next to --out docs/results).
    pub markdown: Option<PathBuf>,
}

/// What every step of one effect's evaluation reads (the options, the
/// device, the effect) and adds to (the reference cache, the progress, the
/// report).
struct EffectRun<'a> {
    a: &'a EvalOptions,
    ctx: &'a Arc<Context>,
    effect: Effect,
    cache: &'a mut ReferenceCache,
    progress: &'a Progress,
    report: &'a mut Report,
}

/// One method's render of one frame, on the host.
struct MethodFrame {
    effect: ImageRgb,
    mask: Mask,
    /// `[object, ground]`: the mask's two parts.
    parts: [Mask; 2],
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
    method: Method,
) -> Result<MethodFrame> {
    let mut f = MethodFrame::new(render_with(ctx, r, scene, o)?, method)?;
    f.effective_r0 = r.learned().map(|l| l.effective_r0());
    Ok(f)
}

impl MethodFrame {
    fn new(f: HeadlessFrame, method: Method) -> Result<MethodFrame> {
        let effect = ImageRgb::from_rgba(f.width, f.height, &f.effect)?;
        let mask = Mask::from_position_id(f.width, f.height, &f.position_id)?;
        let parts = Mask::parts_from_position_id(f.width, f.height, &f.position_id)?;
        Ok(MethodFrame {
            effect,
            mask,
            parts,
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
fn method_gpu_ms(passes: &[PassTime], method: Method) -> f64 {
    let own: &[&str] = match method {
        Method::Ss => &ScreenSpacePass::PASSES,
        _ => &crate::render::learned::LearnedShading::PASSES,
    };
    passes
        .iter()
        .filter(|p| own.contains(&p.name) && !DIRECT_LIGHT_PASSES.contains(&p.name))
        .map(|p| p.ms)
        .sum()
}

/// How the notes name the sample sets (nothing for the default one).
fn sets_note(sets: u32) -> String {
    if sets > 1 {
        format!(", the mean over {sets} sample sets (`--sample-sets`)")
    } else {
        String::new()
    }
}

fn settings_for(effect: Effect, method: Method, r0: f32, sample_sets: u32) -> RenderSettings {
    let e = effect;
    RenderSettings {
        learned: method.variant().map(|variant| LearnedSettings {
            effect: e,
            variant,
            r0,
            samples: LearnedSettings::DEFAULT_SAMPLES,
            sample_seed: LearnedSettings::DEFAULT_SAMPLE_SEED,
            sample_sets,
        }),
        screen_space: (method == Method::Ss).then_some((e, SsQuality::Paper)),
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

/// One scene of an effect.
struct EvalScene {
    name: String,
    scene: Scene,
}

fn load_scenes(effect: Effect, explicit: &[PathBuf]) -> Result<Vec<EvalScene>> {
    let (paths, skip_unsupported) = if explicit.is_empty() {
        (default_scenes(effect), false)
    } else {
        (explicit.to_vec(), true)
    };
    let mut out = Vec::new();
    for p in &paths {
        let scene = Scene::load(p).with_context(|| format!("loading scene {}", p.display()))?;
        if effect == Effect::Sss && scene.material.medium.is_none() {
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

/// The run's scene names, each once, sorted, comma-separated.
fn scene_names(scenes: &[Vec<EvalScene>]) -> String {
    let names: std::collections::BTreeSet<&str> =
        scenes.iter().flatten().map(|s| s.name.as_str()).collect();
    names.into_iter().collect::<Vec<_>>().join(", ")
}

impl EvalOptions {
    /// Reference samples per pixel for the scene called `name`.
    pub fn spp_for(&self, name: &str) -> u32 {
        self.scene_spp
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map_or(self.spp, |&(_, spp)| spp)
    }

    /// "4096 spp" or "4096 spp (fox: 16384)" for the report's notes.
    fn spp_note(&self) -> String {
        let mut overrides: Vec<String> = Vec::new();
        for (name, _) in &self.scene_spp {
            let line = format!("{name}: {}", self.spp_for(name));
            if !overrides.contains(&line) {
                overrides.push(line);
            }
        }
        if overrides.is_empty() {
            format!("{} spp", self.spp)
        } else {
            format!("{} spp ({})", self.spp, overrides.join(", "))
        }
    }
}

fn check_args(a: &EvalOptions) -> Result<()> {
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
            crate::core::is_valid_r0(r0),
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

pub fn run_eval(a: EvalOptions) -> Result<()> {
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
    for (name, _) in &a.scene_spp {
        ensure!(
            scenes.iter().flatten().any(|s| &s.name == name),
            "--scene-spp {name}=...: no scene of this run is called {name} (these are: {})",
            scene_names(&scenes)
        );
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
                e.name()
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
            scene: scene_names(&scenes),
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
        let data = datasets
            .iter()
            .find(|(e, _)| *e == effect)
            .map(|(_, d)| d.as_path());
        let mut run = EffectRun {
            a: &a,
            ctx: &ctx,
            effect,
            cache: &mut cache,
            progress: &progress,
            report: &mut report,
        };
        eval_effect(&mut run, scenes, data)?;
    }
    progress.main.finish_and_clear();
    let temporal_size = a.temporal_size.unwrap_or((a.size.0 / 2, a.size.1 / 2));
    let temporal_note = if temporal {
        format!(
            "Temporal stability: keyframes {}..{} of every animated scene at {}x{}, references at {}. Reference floor: the temporal error of a second reference of the same frames (another seed) against the first — the reference's own noise, which adds to every method's temporal error alike. Eps-flicker: mean |change| of the method's output when only the animation time advances by {:?} keyframes (static camera and light; no reference needed).",
            a.frame,
            a.frame + a.frames - 1,
            temporal_size.0,
            temporal_size.1,
            a.spp_note(),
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
            "Learned methods at r0 {} with {} surface samples{}; screen space at the paper's settings.",
            a.r0,
            LearnedSettings::DEFAULT_SAMPLES,
            sets_note(a.sample_sets)
        ));
    } else {
        report.meta.notes.extend([
            format!(
                "Reference: the CPU path tracer (`deeplight reference`), {} per pixel, one ray \
             through each pixel centre; {} rendered this run, {} from the cache {}.",
                a.spp_note(),
                cache.rendered,
                cache.reused,
                cache.dir.display()
            ),
            format!(
            "Images of keyframe {} at {}x{}; learned methods at r0 {} with {} surface samples{}; \
             screen space at the paper's settings (SSAO 16 directions x 32 steps, SSGI/SSSS \
             54 x 54 px).",
            a.frame,
            a.size.0,
            a.size.1,
            a.r0,
            LearnedSettings::DEFAULT_SAMPLES,
            sets_note(a.sample_sets)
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
fn replot(a: &EvalOptions) -> Result<()> {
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
    // Before the temporal table: --temporal-from replaces all of it.
    if let Some(dir) = &a.effects_from {
        let from = dir.join(crate::eval::report::RESULTS_JSON);
        let other = Report::read_json(&from)
            .with_context(|| format!("--effects-from {}", dir.display()))?;
        let origin = dir.display().to_string();
        let taken = report.merge_effects_from(&other, &origin)?;
        // Only the taken effects' images: the others are this run's own.
        let taken_grids = other
            .grids
            .iter()
            .filter(|g| taken.iter().any(|e| g.is_of(e)));
        for g in taken_grids {
            let (src, dst) = (dir.join(&g.file), a.out.join(&g.file));
            if src != dst {
                crate::util::atomic_write(&dst, |tmp| {
                    std::fs::copy(&src, tmp)
                        .with_context(|| format!("--effects-from: copying {}", src.display()))?;
                    Ok(())
                })?;
            }
        }
        println!("took {} from {}", taken.join(", "), from.display());
    }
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

/// What one renderer of the evaluation draws: a method of an effect on a
/// scene at an r0 and a size (the frame varies per call).
#[derive(Clone, Copy)]
pub(super) struct Job<'a> {
    pub scene: &'a Scene,
    pub effect: Effect,
    pub method: Method,
    pub r0: f32,
    pub size: (u32, u32),
    pub sample_sets: u32,
}

impl<'a> Job<'a> {
    /// `method` of `effect` on `scene` at the options' r0 and size.
    fn new(a: &EvalOptions, scene: &'a Scene, effect: Effect, method: Method) -> Job<'a> {
        Job {
            scene,
            effect,
            method,
            r0: a.r0,
            size: a.size,
            sample_sets: a.sample_sets,
        }
    }

    fn options(&self, frame: usize) -> HeadlessOptions {
        HeadlessOptions {
            width: self.size.0,
            height: self.size.1,
            time: self.scene.time_of_frame(frame),
            settings: settings_for(self.effect, self.method, self.r0, self.sample_sets),
            camera: None,
            weights: None,
        }
    }

    fn render_once(&self, ctx: &Arc<Context>, frame: usize) -> Result<MethodFrame> {
        let o = self.options(frame);
        let mut r = new_renderer(ctx, self.scene, &o)?;
        render_method(ctx, &mut r, self.scene, &o, self.method)
    }
}

/// An f32 as the f64 of its shortest decimal form (0.03, not
/// 0.029999999329447746), for the report.
fn decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(v as f64)
}

fn ss_quality_name(q: SsQuality) -> &'static str {
    match q {
        SsQuality::Paper => "paper",
        SsQuality::Fast => "fast",
    }
}

#[cfg(test)]
mod tests;
