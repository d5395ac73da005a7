//! The viewer's live ground truth: the CPU path tracer renders the effect
//! buffer of the current frame (AO, GI or SSS, in the units the learned
//! passes write) progressively on a background thread. A coarse image comes
//! first (a quarter of the resolution, one sample per pixel), then full
//! resolution passes whose running mean refines while the camera and the
//! animation hold still; a new view cancels the pass under way and starts
//! again. The frame loop never waits for it.

use crate::reference::{render_image, Effect, RenderSettings, SamplerKind, TraceScene};
use crate::scene::{Camera, Scene};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

/// What to trace: the frame as the window shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceView {
    pub effect: Effect,
    pub time: f32,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
}

/// The latest refinement of the current view.
#[derive(Debug, Clone)]
pub struct ReferenceFrame {
    /// The view it shows (a frame of an older view is never published).
    pub view: ReferenceView,
    /// Samples per pixel so far (the coarse image counts as 0).
    pub spp: u32,
    /// Refinements published for this view (1: the coarse image).
    pub pass: u32,
    /// RGBA32F, row 0 at the top, a = 1 (the effect buffer's layout).
    pub rgba: Vec<f32>,
}

#[derive(Default)]
struct Shared {
    /// The view to trace (None: idle) and its generation.
    job: Mutex<(Option<ReferenceView>, u64)>,
    wake: Condvar,
    latest: Mutex<Option<ReferenceFrame>>,
    /// Incremented on every new view; a pass of an older one is dropped.
    generation: AtomicU64,
    /// Cancels the pass under way (a new view, or shutting down).
    cancel: AtomicBool,
    quit: AtomicBool,
    error: Mutex<Option<String>>,
}

/// The background path tracer. Dropping it stops the thread.
pub struct LiveReference {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    restarts: u64,
}

/// Samples per pixel of each full-resolution pass after the coarse image.
const PASS_SPP: u32 = 4;
/// Where refinement stops (the eval references use 512-1024).
pub const MAX_SPP: u32 = 1024;

impl LiveReference {
    pub fn new(scene: Scene) -> LiveReference {
        LiveReference::with_output(scene, None)
    }

    /// As [`LiveReference::new`], also writing the coarse image and every
    /// refinement at a power-of-two spp as `output/reference-NNNNspp.exr`
    /// (the current view's; a restart writes them again).
    pub fn with_output(scene: Scene, output: Option<PathBuf>) -> LiveReference {
        let shared = Arc::new(Shared::default());
        let worker = shared.clone();
        let thread = std::thread::Builder::new()
            .name("live reference".into())
            .spawn(move || run(&worker, &scene, output.as_deref()))
            .expect("spawning the live reference thread");
        LiveReference {
            shared,
            thread: Some(thread),
            restarts: 0,
        }
    }

    /// Traces `view` from now on; the same view as before keeps refining.
    pub fn set_view(&mut self, view: ReferenceView) {
        let mut job = self.shared.job.lock().unwrap_or_else(|e| e.into_inner());
        if job.0.as_ref() == Some(&view) {
            return;
        }
        let generation = self.shared.generation.fetch_add(1, Ordering::SeqCst) + 1;
        self.shared.cancel.store(true, Ordering::SeqCst);
        *job = (Some(view), generation);
        self.restarts += 1;
        self.shared.wake.notify_all();
    }

    /// The newest refinement of the current view (None until its coarse
    /// image is ready).
    pub fn latest(&self) -> Option<ReferenceFrame> {
        let job = self.shared.job.lock().unwrap_or_else(|e| e.into_inner());
        let latest = self.shared.latest.lock().unwrap_or_else(|e| e.into_inner());
        latest
            .as_ref()
            .filter(|f| job.0.as_ref() == Some(&f.view))
            .cloned()
    }

    /// (pass, spp) of the newest refinement of the current view, without
    /// copying its pixels (the viewer asks every frame).
    pub fn status(&self) -> Option<(u32, u32)> {
        let job = self.shared.job.lock().unwrap_or_else(|e| e.into_inner());
        let latest = self.shared.latest.lock().unwrap_or_else(|e| e.into_inner());
        latest
            .as_ref()
            .filter(|f| job.0.as_ref() == Some(&f.view))
            .map(|f| (f.pass, f.spp))
    }

    /// Samples per pixel of the newest refinement of the current view.
    pub fn spp(&self) -> Option<u32> {
        self.status().map(|(_, spp)| spp)
    }

    /// How often the view changed (each change restarts the refinement).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Why the tracer stopped, if it failed (e.g. SSS without a medium).
    pub fn error(&self) -> Option<String> {
        self.shared
            .error
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

impl Drop for LiveReference {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        self.shared.cancel.store(true, Ordering::SeqCst);
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(shared: &Shared, scene: &Scene, output: Option<&Path>) {
    let mut traced: Option<(f32, TraceScene)> = None;
    let mut current: Option<(ReferenceView, u64)> = None;
    // Running sum of the full-resolution passes and their samples.
    let mut sum: Vec<Vec3> = Vec::new();
    let mut spp = 0u32;
    let mut pass = 0u32;
    loop {
        {
            let mut job = shared.job.lock().unwrap_or_else(|e| e.into_inner());
            loop {
                if shared.quit.load(Ordering::SeqCst) {
                    return;
                }
                let fresh = match (&job.0, &current) {
                    (Some(v), Some((c, g))) => *g != job.1 || v != c,
                    (Some(_), None) => true,
                    (None, _) => false,
                };
                if fresh {
                    current = job.0.clone().map(|v| (v, job.1));
                    shared.cancel.store(false, Ordering::SeqCst);
                    sum.clear();
                    spp = 0;
                    pass = 0;
                    break;
                }
                // Refine until MAX_SPP, then sleep until the view changes.
                if current.is_some() && spp < MAX_SPP {
                    break;
                }
                job = shared.wake.wait(job).unwrap_or_else(|e| e.into_inner());
            }
        }
        let Some((view, generation)) = current.clone() else {
            continue;
        };
        if traced.as_ref().is_none_or(|(t, _)| *t != view.time) {
            match TraceScene::from_scene(scene, view.time) {
                Ok(t) => traced = Some((view.time, t)),
                Err(e) => {
                    fail(shared, format!("live reference: {e}"));
                    return;
                }
            }
        }
        let trace = &traced.as_ref().expect("traced above").1;
        // The coarse image first (a quarter of the size), then full passes.
        let coarse = pass == 0;
        let (w, h) = if coarse {
            (
                view.width.div_ceil(4).max(1),
                view.height.div_ceil(4).max(1),
            )
        } else {
            (view.width, view.height)
        };
        let settings = RenderSettings {
            effect: view.effect,
            spp: if coarse { 1 } else { PASS_SPP },
            width: w,
            height: h,
            seed: 0x5eed_0000 + pass as u64,
            sampler: SamplerKind::Sobol,
            ao_radius: scene.ao_radius,
        };
        let image = match render_image(trace, &view.camera, &settings, Some(&shared.cancel), None) {
            Ok(image) => image,
            Err(crate::reference::ReferenceError::Cancelled) => continue,
            Err(e) => {
                fail(shared, format!("live reference: {e}"));
                return;
            }
        };
        if shared.generation.load(Ordering::SeqCst) != generation {
            continue;
        }
        let mean: Vec<Vec3> = if coarse {
            // Nearest upsampling to the view's size.
            (0..view.width as usize * view.height as usize)
                .map(|i| {
                    let (x, y) = (i as u32 % view.width, i as u32 / view.width);
                    image.at((x / 4).min(w - 1), (y / 4).min(h - 1))
                })
                .collect()
        } else {
            if sum.is_empty() {
                sum = vec![Vec3::ZERO; image.pixels.len()];
            }
            for (s, p) in sum.iter_mut().zip(&image.pixels) {
                *s += *p * PASS_SPP as f32;
            }
            spp += PASS_SPP;
            sum.iter().map(|s| *s / spp as f32).collect()
        };
        pass += 1;
        let rgba: Vec<f32> = mean.iter().flat_map(|p| [p.x, p.y, p.z, 1.0]).collect();
        if let Some(dir) = output.filter(|_| spp == 0 || spp.is_power_of_two()) {
            let path = dir.join(format!("reference-{spp:04}spp.exr"));
            if let Err(e) = crate::headless::write_rgb_exr(&path, view.width, view.height, &rgba) {
                fail(shared, format!("live reference: {e:#}"));
                return;
            }
        }
        *shared.latest.lock().unwrap_or_else(|e| e.into_inner()) = Some(ReferenceFrame {
            view,
            spp,
            pass,
            rgba,
        });
    }
}

fn fail(shared: &Shared, message: String) {
    *shared.error.lock().unwrap_or_else(|e| e.into_inner()) = Some(message);
}
