//! The interactive viewer: a winit window presenting the renderer's output,
//! with an egui panel (orbit camera, animation playback, view mode,
//! exposure, per-pass GPU times). `--exit-after-frames N --screenshot F`
//! renders N frames, saves the last one (egui panel included) and exits.

pub mod error_map;
mod frame_loop;
pub mod live_reference;
mod panel;
mod present;
mod reference_view;
pub mod shader_warmup;
mod stress;

pub use self::panel::scene_viewport;

use self::error_map::ErrorMapJob;
use self::live_reference::LiveReference;
use self::shader_warmup::ShaderWarmup;
use crate::gpu::swapchain::Swapchain;
use crate::gpu::{Buffer, Context, GpuResult, PassTime, VkContext};
use crate::render::compare::CompareMethod;
use crate::render::{RenderSettings, Renderer};
use crate::scene::{Camera, Scene};
use anyhow::Context as _;
use ash::vk;
use glam::Vec3;
use raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, StartCause, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

#[derive(Debug, Clone)]
pub struct ViewerOptions {
    pub scene: Scene,
    pub width: u32,
    pub height: u32,
    pub exit_after_frames: Option<u64>,
    pub screenshot: Option<PathBuf>,
    pub settings: RenderSettings,
    /// Weights file replacing the shipped one of the learned effect.
    pub weights: Option<PathBuf>,
    /// Frame-timing capture written on exit (CSV or JSON).
    pub capture: Option<PathBuf>,
    /// Robustness test mode: every frame switches effect / method / r0,
    /// and every few frames the window is resized or minimised.
    pub stress: bool,
    /// A second method right of a draggable divider (split comparison).
    pub compare: Option<CompareMethod>,
    /// `--view-mode reference`: the live path-traced reference over the
    /// whole scene (a comparison with the divider at the left edge).
    pub full_reference: bool,
    /// Start paused at this animation time (seconds).
    pub paused_at: Option<f32>,
    /// Exit at the first frame showing the live reference (or the error
    /// map) at this many samples per pixel or more.
    pub exit_at_spp: Option<u32>,
    /// Every refinement of the live reference written here as EXR.
    pub reference_out: Option<PathBuf>,
}

/// How often a paused (minimised) viewer looks whether it is back.
const PAUSED_POLL: std::time::Duration = std::time::Duration::from_millis(100);

/// Frames at the start of a capture that are marked as warm-up.
const CAPTURE_WARMUP: u64 = 5;
/// Frame times kept for the panel's graph.
const GRAPH_FRAMES: usize = 180;

/// Runs the viewer until the window closes (or the frame budget is spent).
pub fn run(options: ViewerOptions) -> anyhow::Result<()> {
    let event_loop = EventLoop::new().context(
        "cannot connect to a window system (no DISPLAY / WAYLAND_DISPLAY?). \
         Use `deeplight render` for headless images, or run under `xvfb-run -a`",
    )?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = ViewerApp {
        options,
        state: None,
        error: None,
        frames: 0,
    };
    event_loop.run_app(&mut app).context("window event loop")?;
    // Tear the GPU state down (in order) before reporting.
    let records = app
        .state
        .as_mut()
        .map(|s| std::mem::take(&mut s.records))
        .unwrap_or_default();
    if let Some(live) = app.state.as_ref().and_then(|s| s.live.as_ref()) {
        println!(
            "reference: {} restarts, {} spp at exit",
            live.restarts(),
            live.spp().unwrap_or(0)
        );
    }
    if let Some((mean, spp)) = app.state.as_ref().and_then(|s| s.error_mean) {
        println!("error map: mean FLIP {mean:.4} against the reference at {spp} spp");
    }
    drop(app.state.take());
    if let Some(path) = &app.options.capture {
        crate::headless::timings::write(path, &records)
            .with_context(|| format!("writing the capture {}", path.display()))?;
        eprintln!("captured {} frames to {}", records.len(), path.display());
    }
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

struct ViewerApp {
    options: ViewerOptions,
    state: Option<ViewerState>,
    error: Option<anyhow::Error>,
    frames: u64,
}

/// Orbit camera around the scene camera's target.
#[derive(Debug, Clone, Copy)]
struct Orbit {
    target: Vec3,
    distance: f32,
    yaw: f32,
    pitch: f32,
    fov_y_deg: f32,
}

impl Orbit {
    fn from_camera(c: &Camera) -> Orbit {
        let d = c.position - c.target;
        let distance = d.length().max(1e-3);
        Orbit {
            target: c.target,
            distance,
            yaw: d.x.atan2(d.z),
            pitch: (d.y / distance).clamp(-1.0, 1.0).asin(),
            fov_y_deg: c.fov_y_deg,
        }
    }

    fn camera(&self) -> Camera {
        let dir = Vec3::new(
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.cos(),
        );
        Camera {
            position: self.target + dir * self.distance,
            target: self.target,
            fov_y_deg: self.fov_y_deg,
        }
    }
}

/// Animation playback state.
struct Playback {
    playing: bool,
    speed: f32,
    time: f32,
}

struct ViewerState {
    // Field order is drop order: everything that uses the device before it.
    egui_renderer: egui_ash_renderer::Renderer<egui_ash_renderer::allocator::GpuAllocator>,
    renderer: Renderer,
    swapchain: Swapchain,
    sync: FrameSync,
    screenshot_buffer: Option<Buffer>,
    egui_ctx: egui::Context,
    egui_winit: egui_winit::State,
    pending_free: Vec<egui::TextureId>,
    orbit: Orbit,
    playback: Playback,
    dragging: bool,
    last_cursor: Option<(f64, f64)>,
    last_frame: Instant,
    frame_ms: f32,
    pass_times: Vec<PassTime>,
    /// Recent CPU frame times and GPU totals (ms) for the graph.
    history: std::collections::VecDeque<(f32, f32)>,
    /// Points per set of the last retired frame, and a Poisson round-limit hit.
    level_counts: Option<([u32; 5], bool)>,
    /// The settings the last rendered frame used (for its timing record).
    last_settings: RenderSettings,
    /// Why the last switch of the learned effect failed (shown in the panel).
    learned_error: Option<String>,
    /// Why the renderer stayed smaller than the window (memory budget).
    size_error: Option<String>,
    records: Vec<crate::headless::timings::FrameRecord>,
    /// Where the scene is drawn in the window: x offset and extent (right
    /// of the docked panel, or the whole window under a floating one).
    viewport: (u32, vk::Extent2D),
    /// The split comparison's second method, and the divider's position as
    /// a fraction of the scene's width.
    compare: Option<CompareMethod>,
    split: f32,
    /// The CPU path tracer behind the "reference" method, and the
    /// (restart, pass, light gain, error map?) of the refinement last
    /// uploaded, and its samples per pixel.
    live: Option<LiveReference>,
    uploaded: Option<UploadKey>,
    shown_spp: Option<u32>,
    /// The error map view: the method's effect and G-buffer copied out
    /// this frame, then the map computed on a worker thread; the mean FLIP
    /// and the spp of the map shown.
    error_readback: Option<ErrorReadback>,
    error_job: Option<ErrorMapJob<UploadKey>>,
    error_mean: Option<(f64, u32)>,
    /// --exit-at-spp reached: this frame is the last.
    finished: bool,
    /// The reference over the whole scene (until another comparison is picked).
    full_reference: bool,
    /// The start's effect while its shaders compile on a worker thread.
    warmup: Option<ShaderWarmup>,
    /// Warm-ups the user overrode; they run to their end and are joined at
    /// exit (a thread inside the driver must end before the driver does).
    abandoned: Vec<ShaderWarmup>,
    /// When the window opened, and whether the first learned frame was
    /// reported (start to first learned frame).
    opened: Instant,
    first_learned_seen: bool,
    needs_resize: bool,
    /// Draw calls so far (drawn or not), for the stress mode.
    stress_step: u64,
    /// Minimised or zero-area: nothing is drawn, and the event loop sleeps
    /// [`PAUSED_POLL`] between looks instead of spinning.
    paused: bool,
    /// When the window was seen minimised (its "paused" and "resumed"
    /// lines; the stress mode restores it after [`STRESS_MINIMISED`]).
    minimised_since: Option<Instant>,
    ctx: Arc<Context>,
    window: Arc<Window>,
}

/// What the compare buffer holds: (restart, pass, light gain bits, error map?).
type UploadKey = (u64, u32, u32, bool);

/// The method's effect buffer and the G-buffer's position/id of one frame,
/// copied for the error map against the reference refinement `reference`.
struct ErrorReadback {
    key: UploadKey,
    spp: u32,
    reference: Vec<f32>,
    effect: Buffer,
    position_id: Buffer,
    /// The copies are in a submitted frame (readable once it retires).
    recorded: bool,
}

struct FrameSync {
    ctx: Arc<Context>,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    image_available: vk::Semaphore,
}

impl FrameSync {
    fn new(ctx: &Arc<Context>) -> GpuResult<FrameSync> {
        let d = &ctx.device;
        let cmd = crate::gpu::allocate_command_buffer(ctx)?;
        let fence = unsafe {
            d.create_fence(
                &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                None,
            )
        }
        .vk("vkCreateFence")?;
        let image_available =
            unsafe { d.create_semaphore(&vk::SemaphoreCreateInfo::default(), None) }
                .vk("vkCreateSemaphore")?;
        ctx.set_name(cmd, "frame commands");
        ctx.set_name(fence, "frame fence");
        ctx.set_name(image_available, "image available");
        Ok(FrameSync {
            ctx: ctx.clone(),
            cmd,
            fence,
            image_available,
        })
    }
}

impl Drop for FrameSync {
    fn drop(&mut self) {
        let d = &self.ctx.device;
        unsafe {
            let _ = d.device_wait_idle();
            d.destroy_semaphore(self.image_available, None);
            d.destroy_fence(self.fence, None);
            d.free_command_buffers(self.ctx.command_pool, &[self.cmd]);
        }
    }
}

impl ApplicationHandler for ViewerApp {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.state.is_some() {
            return;
        }
        match ViewerState::new(event_loop, &self.options) {
            Ok(s) => self.state = Some(s),
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(state) = self.state.as_mut() else {
            return;
        };
        let response = state.egui_winit.on_window_event(&state.window, &event);
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(_) => state.needs_resize = true,
            WindowEvent::RedrawRequested => {
                match state.draw(&self.options, self.frames) {
                    Ok(drawn) => {
                        if drawn {
                            self.frames += 1;
                        }
                    }
                    Err(e) => {
                        self.error = Some(e);
                        event_loop.exit();
                        return;
                    }
                }
                if let Some(limit) = self.options.exit_after_frames {
                    if self.frames >= limit {
                        event_loop.exit();
                    }
                }
                if state.finished {
                    event_loop.exit();
                }
            }
            WindowEvent::MouseInput {
                state: s,
                button: MouseButton::Left,
                ..
            } => {
                state.dragging = s == ElementState::Pressed && !response.consumed;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some((x, y))) = (state.dragging, state.last_cursor) {
                    state.orbit.yaw -= (position.x - x) as f32 * 0.008;
                    state.orbit.pitch =
                        (state.orbit.pitch + (position.y - y) as f32 * 0.008).clamp(-1.4, 1.4);
                }
                state.last_cursor = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. } if !response.consumed => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                state.orbit.distance =
                    (state.orbit.distance * 0.9f32.powf(steps)).clamp(0.05, 50.0);
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(state) = &self.state {
            if state.paused {
                // Sleep; `new_events` asks for the next look when it is due.
                event_loop.set_control_flow(ControlFlow::WaitUntil(Instant::now() + PAUSED_POLL));
            } else {
                event_loop.set_control_flow(ControlFlow::Poll);
                state.window.request_redraw();
            }
        }
    }

    fn new_events(&mut self, _event_loop: &ActiveEventLoop, cause: StartCause) {
        if let (StartCause::ResumeTimeReached { .. }, Some(state)) = (cause, &self.state) {
            state.window.request_redraw();
        }
    }
}

impl ViewerState {
    fn new(event_loop: &ActiveEventLoop, options: &ViewerOptions) -> anyhow::Result<ViewerState> {
        let opened = Instant::now();
        let attributes = Window::default_attributes()
            .with_title(format!("deeplight - {}", options.scene.object_name))
            .with_inner_size(winit::dpi::PhysicalSize::new(options.width, options.height));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .context("creating the window")?,
        );
        let display = window.display_handle().context("display handle")?.as_raw();
        let handle = window.window_handle().context("window handle")?.as_raw();
        let ctx = Arc::new(Context::new(Some((display, handle))).context("initialising Vulkan")?);
        let size = window.inner_size();
        let swapchain = Swapchain::new(&ctx, size.width.max(1), size.height.max(1))
            .context("creating the swapchain")?;
        let extent = if swapchain.is_usable() {
            swapchain.extent
        } else {
            vk::Extent2D {
                width: options.width,
                height: options.height,
            }
        };
        let viewport = scene_viewport(extent, window.scale_factor() as f32);
        let mut base = options.settings;
        let learned = base.learned.take();
        let screen_space = base.screen_space.take();
        let (width, height) = (viewport.1.width, viewport.1.height);
        let mut renderer = Renderer::new(&ctx, &options.scene, width, height, base)
            .context("creating the renderer")?;
        // Interactive starts compile the effect's shaders off the frame loop
        // (tests that count frames wait for them, as before).
        let asynchronous = options.exit_after_frames.is_none()
            || std::env::var("DEEPLIGHT_WARMUP").is_ok_and(|v| v == "async");
        let warmup = if asynchronous && (learned.is_some() || screen_space.is_some()) {
            Some(ShaderWarmup::start(
                &options.scene,
                options.settings,
                options.compare,
                options.weights.clone(),
            ))
        } else {
            renderer
                .set_learned(&options.scene, learned, options.weights.as_deref())
                .context("creating the learned passes")?;
            renderer
                .set_screen_space(&options.scene, screen_space)
                .context("creating the screen-space pass")?;
            renderer
                .set_compare(&options.scene, options.compare, None)
                .context("--compare")?;
            None
        };
        let egui_renderer = egui_ash_renderer::Renderer::with_gpu_allocator(
            (*ctx.allocator).clone(),
            ctx.device.clone(),
            egui_ash_renderer::RenderMode::DynamicRendering(egui_ash_renderer::DynamicRendering {
                color_attachment_format: swapchain.format,
                depth_attachment_format: None,
                stencil_attachment_format: None,
            }),
            egui_ash_renderer::Options {
                in_flight_frames: 1,
                srgb_framebuffer: false,
                ..Default::default()
            },
        )
        .map_err(|e| anyhow::anyhow!("creating the egui renderer: {e}"))?;
        let egui_ctx = egui::Context::default();
        let egui_winit = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            None,
        );
        let sync = FrameSync::new(&ctx)?;
        Ok(ViewerState {
            egui_renderer,
            renderer,
            swapchain,
            sync,
            screenshot_buffer: None,
            egui_ctx,
            egui_winit,
            pending_free: Vec::new(),
            orbit: Orbit::from_camera(&options.scene.camera),
            playback: Playback {
                playing: options.paused_at.is_none(),
                speed: 1.0,
                time: options.paused_at.unwrap_or(0.0),
            },
            dragging: false,
            last_cursor: None,
            last_frame: Instant::now(),
            frame_ms: 0.0,
            pass_times: Vec::new(),
            history: std::collections::VecDeque::new(),
            level_counts: None,
            last_settings: options.settings,
            learned_error: None,
            size_error: None,
            records: Vec::new(),
            viewport,
            compare: options.compare,
            split: if options.full_reference { 0.0 } else { 0.5 },
            live: None,
            uploaded: None,
            shown_spp: None,
            error_readback: None,
            error_job: None,
            error_mean: None,
            finished: false,
            full_reference: options.full_reference,
            warmup,
            abandoned: Vec::new(),
            opened,
            first_learned_seen: false,
            needs_resize: false,
            stress_step: 0,
            paused: false,
            minimised_since: None,
            ctx,
            window,
        })
    }
}

impl Drop for ViewerState {
    fn drop(&mut self) {
        // Nothing may be destroyed while the last frame is still executing.
        self.ctx.wait_idle();
        // A warm-up thread inside the driver must end before the process
        // tears the driver down.
        let warmups: Vec<ShaderWarmup> = self
            .warmup
            .take()
            .into_iter()
            .chain(self.abandoned.drain(..))
            .collect();
        if warmups.iter().any(|w| !w.is_done()) {
            println!("waiting for the shader warm-up to finish before exiting");
        }
        for w in warmups {
            if let Err(e) = w.finish() {
                eprintln!("warning: shader warm-up: {e:#}");
            }
        }
    }
}
