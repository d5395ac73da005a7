//! Shader warm-up off the frame loop. With an empty driver cache the first
//! learned frame costs its pipeline compiles (tens of seconds on lavapipe);
//! the viewer would freeze. Instead a worker thread builds the same passes
//! on a second, tiny Vulkan device: a first walk with compiling off counts
//! the pipelines (n), a second one compiles them (k of n), which fills the
//! driver's shader cache and our pipeline cache file. The viewer draws the
//! scene meanwhile and switches the effect on when the worker is done; its
//! own pipeline creation then hits the caches.

use crate::gpu::Context;
use crate::headless::{render_with, HeadlessOptions};
use crate::render::compare::CompareMethod;
use crate::render::{RenderSettings, Renderer};
use crate::scene::Scene;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

#[derive(Default)]
struct Progress {
    /// Pipelines the passes make (known after the counting walk).
    total: AtomicU32,
    /// The worker's context while it compiles (its counter is k).
    compiling: Mutex<Option<Arc<Context>>>,
    /// All pipelines made; the first frame's dispatches (the JIT) run.
    dispatching: AtomicBool,
    done: AtomicBool,
}

/// A warm-up in progress.
pub struct ShaderWarmup {
    progress: Arc<Progress>,
    thread: Option<JoinHandle<anyhow::Result<()>>>,
    started: Instant,
    /// What the viewer turns on when the warm-up is done.
    pub settings: RenderSettings,
    pub compare: Option<CompareMethod>,
}

impl ShaderWarmup {
    /// Starts compiling the pipelines of `settings` (and `compare`) on a
    /// worker thread.
    pub fn start(
        scene: &Scene,
        settings: RenderSettings,
        compare: Option<CompareMethod>,
        weights: Option<PathBuf>,
    ) -> ShaderWarmup {
        let progress = Arc::new(Progress::default());
        let worker = progress.clone();
        let scene = scene.clone();
        let thread = std::thread::Builder::new()
            .name("shader warm-up".into())
            .spawn(move || {
                let result = warm(&worker, &scene, settings, compare, weights.as_deref());
                worker.done.store(true, Ordering::SeqCst);
                result
            })
            .expect("spawning the shader warm-up thread");
        ShaderWarmup {
            progress,
            thread: Some(thread),
            started: Instant::now(),
            settings,
            compare,
        }
    }

    /// (k, n) pipelines compiled; n is 0 until the count is known.
    pub fn progress(&self) -> (u32, u32) {
        let total = self.progress.total.load(Ordering::SeqCst);
        if self.is_done() {
            return (total, total);
        }
        let done = self
            .progress
            .compiling
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .map_or(0, |c| c.pipelines_created());
        (done.min(total), total)
    }

    /// The pipelines exist and their first dispatch (where a driver may
    /// compile) is under way.
    pub fn is_dispatching(&self) -> bool {
        self.progress.dispatching.load(Ordering::SeqCst)
    }

    pub fn is_done(&self) -> bool {
        self.progress.done.load(Ordering::SeqCst)
    }

    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }

    /// Waits for the worker (at once when [`ShaderWarmup::is_done`]); its
    /// error, if the passes could not be built.
    pub fn finish(mut self) -> anyhow::Result<()> {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(anyhow::anyhow!("the shader warm-up thread panicked")),
            None => Ok(()),
        }
    }
}

/// Builds the passes twice on a device of its own: counting, then compiling.
fn warm(
    progress: &Progress,
    scene: &Scene,
    settings: RenderSettings,
    compare: Option<CompareMethod>,
    weights: Option<&Path>,
) -> anyhow::Result<()> {
    let ctx = Arc::new(Context::headless()?);
    // `render`: also draw one frame. Drivers may compile a pipeline only at
    // its first dispatch (lavapipe's LLVM JIT does): the frame is what
    // fills their shader cache.
    let build = |ctx: &Arc<Context>, render: bool| -> anyhow::Result<()> {
        let mut base = settings;
        let learned = base.learned.take();
        let screen_space = base.screen_space.take();
        let mut renderer = Renderer::new(ctx, scene, 16, 16, base)?;
        renderer.set_learned(scene, learned, weights)?;
        renderer.set_screen_space(scene, screen_space)?;
        renderer.set_compare(scene, compare, None)?;
        if render {
            progress.dispatching.store(true, Ordering::SeqCst);
            let options = HeadlessOptions {
                width: 16,
                height: 16,
                time: 0.0,
                settings,
                camera: None,
                weights: weights.map(Path::to_path_buf),
            };
            render_with(ctx, &mut renderer, scene, &options)?;
        }
        Ok(())
    };
    ctx.set_skip_compile(true);
    let before = ctx.pipelines_created();
    build(&ctx, false)?;
    let total = ctx.pipelines_created() - before;
    ctx.set_skip_compile(false);
    // The compiling walk: a fresh context, so its counter is k.
    drop(ctx);
    let ctx = Arc::new(Context::headless()?);
    progress.total.store(total, Ordering::SeqCst);
    *progress.compiling.lock().unwrap_or_else(|e| e.into_inner()) = Some(ctx.clone());
    build(&ctx, true)?;
    // Saved for the next start; a failure only costs that start its compiles.
    if let Err(e) = ctx.save_pipeline_cache() {
        eprintln!("warning: pipeline cache not saved: {e:#}");
    }
    *progress.compiling.lock().unwrap_or_else(|e| e.into_inner()) = None;
    // Dropping the device finishes the driver's cache writes.
    drop(ctx);
    Ok(())
}
