//! The interactive viewer: a winit window presenting the renderer's output,
//! with an egui panel (orbit camera, animation playback, view mode,
//! exposure, per-pass GPU times). `--exit-after-frames N --screenshot F`
//! renders N frames, saves the last one (egui panel included) and exits.

pub mod error_map;
pub mod live_reference;
pub mod shader_warmup;

use self::error_map::ErrorMapJob;
use self::live_reference::{LiveReference, ReferenceView};
use self::shader_warmup::ShaderWarmup;
use crate::gpu::swapchain::{color_range, Swapchain};
use crate::gpu::{transition, Buffer, Context, GpuResult, PassTime, Transition, VkContext};
use crate::headless::{copy_to_buffer, write_rgb_exr, write_rgba8_png};
use crate::render::compare::{is_compare_pass, CompareMethod};
use crate::render::{RenderSettings, Renderer, ViewMode};
use crate::scene::{Camera, Scene};
use anyhow::Context as _;
use ash::vk;
use glam::Vec3;
use gpu_allocator::MemoryLocation;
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

/// The stress mode's settings for frame `i`: a different effect, method or
/// r0 every frame (SSS included, which a scene without a medium refuses:
/// the viewer shows the error and falls back to no effect).
fn stress_settings(settings: &mut RenderSettings, options: &ViewerOptions, i: u64) {
    use crate::net::{Effect, Variant};
    use crate::render::learned::LearnedSettings;
    use crate::render::screen_space::SsQuality;
    let samples = options
        .settings
        .learned
        .map_or(6000, |l| l.samples.min(6000));
    let r0 = 0.01 + 0.01 * (i % 5) as f32;
    let l = |effect, variant| {
        Some(LearnedSettings {
            effect,
            variant,
            r0,
            samples,
        })
    };
    let (learned, ss) = match i % 8 {
        0 | 1 => (l(Effect::Ao, Variant::Ours), None),
        2 => (l(Effect::Gi, Variant::TwoDOnly), None),
        3 => (l(Effect::Ao, Variant::ThreeDOnly), None),
        4 => (None, Some((Effect::Ao, SsQuality::Fast))),
        5 => (None, Some((Effect::Gi, SsQuality::Fast))),
        6 => (None, None),
        _ => (l(Effect::Sss, Variant::Ours), None),
    };
    settings.learned = learned;
    settings.screen_space = ss;
}

/// How often a paused (minimised) viewer looks whether it is back.
const PAUSED_POLL: std::time::Duration = std::time::Duration::from_millis(100);
/// How long the stress mode keeps its window minimised.
const STRESS_MINIMISED: std::time::Duration = std::time::Duration::from_millis(400);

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
        let cmd = unsafe {
            d.allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(ctx.command_pool)
                    .level(vk::CommandBufferLevel::PRIMARY)
                    .command_buffer_count(1),
            )
        }
        .vk("vkAllocateCommandBuffers")?[0];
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

    /// Renders and presents one frame; false when nothing was drawn
    /// (minimised window, swapchain being recreated).
    fn draw(&mut self, options: &ViewerOptions, frame_index: u64) -> anyhow::Result<bool> {
        self.paused = false;
        // Minimised (a window manager's iconify; X11 keeps the window's size,
        // so the swapchain would not notice): draw nothing, burn no CPU.
        if self.window.is_minimized() == Some(true) {
            let since = *self.minimised_since.get_or_insert_with(|| {
                println!("window minimised: drawing paused");
                Instant::now()
            });
            if options.stress && since.elapsed() >= STRESS_MINIMISED {
                self.window.set_minimized(false);
            }
            self.paused = true;
            return Ok(false);
        }
        if let Some(since) = self.minimised_since.take() {
            println!(
                "window restored after {:.1} s: drawing resumed",
                since.elapsed().as_secs_f32()
            );
            self.needs_resize = true;
        }
        let now = Instant::now();
        let dt = (now - self.last_frame).as_secs_f32();
        self.last_frame = now;
        self.frame_ms = self.frame_ms * 0.9 + dt * 1000.0 * 0.1;
        let scene = &options.scene;
        if self.playback.playing {
            self.playback.time =
                (self.playback.time + dt * self.playback.speed) % scene.duration().max(1e-6);
        }
        // Headless-style runs (tests) advance by whole keyframes so the result
        // does not depend on wall-clock speed.
        if options.exit_after_frames.is_some() && options.paused_at.is_none() {
            self.playback.time = scene.time_of_frame(frame_index as usize);
        }

        let d = self.ctx.device.clone();
        unsafe { d.wait_for_fences(&[self.sync.fence], true, u64::MAX) }.vk("vkWaitForFences")?;
        // The previous frame has retired: its timings are readable and its
        // egui textures may be freed.
        self.pass_times = self.renderer.pass_times();
        // DEEPLIGHT_CHECK_FINITE=1: stop at the first frame with NaN/Inf.
        self.renderer
            .check_finite()
            .context("checking the frame for NaN/Inf")?;
        self.level_counts = self.renderer.learned().map(|l| l.level_counts());
        if frame_index > 0 {
            let gpu: f64 = self.pass_times.iter().map(|p| p.ms).sum();
            self.history.push_back((dt * 1000.0, gpu as f32));
            while self.history.len() > GRAPH_FRAMES {
                self.history.pop_front();
            }
            if options.capture.is_some() {
                let extent = self.renderer.extent();
                self.records
                    .push(crate::headless::timings::FrameRecord::new(
                        frame_index - 1,
                        frame_index - 1 < CAPTURE_WARMUP,
                        &self.ctx.device_name,
                        (extent.width, extent.height),
                        &self.last_settings,
                        self.level_counts.map(|c| c.0),
                        dt as f64 * 1000.0,
                        &self.pass_times,
                    ));
            }
        }
        for id in std::mem::take(&mut self.pending_free) {
            self.egui_renderer
                .free_texture(id)
                .map_err(|e| anyhow::anyhow!("egui: {e}"))?;
        }

        if options.stress {
            self.stress_step += 1;
            match self.stress_step % 8 {
                // Alternate sizes; the Resized event recreates the swapchain.
                3 => {
                    let small = (self.stress_step / 8) % 2 == 0;
                    let (w, h) = if small {
                        (200, 150)
                    } else {
                        (options.width, options.height)
                    };
                    let _ = self
                        .window
                        .request_inner_size(winit::dpi::PhysicalSize::new(w, h));
                    self.needs_resize = true;
                }
                // A zero-area window (how Windows and Wayland minimise; X11
                // never reports one): no images, nothing drawn this call.
                6 => {
                    self.swapchain.release_images();
                    self.paused = true;
                    return Ok(false);
                }
                // A real minimise: takes effect where a window manager
                // runs; the check above then pauses until it is restored.
                7 if self.stress_step % 16 == 7 => self.window.set_minimized(true),
                _ => {}
            }
        }
        if self.needs_resize || !self.swapchain.is_usable() {
            let size = self.window.inner_size();
            if !self.swapchain.recreate(size.width, size.height)? {
                self.paused = true;
                return Ok(false);
            }
            self.viewport =
                scene_viewport(self.swapchain.extent, self.window.scale_factor() as f32);
            let e = self.viewport.1;
            // Over the GPU memory budget: keep the last size that fitted,
            // scaled to the window by the blit, and say so in the panel.
            self.size_error = self
                .renderer
                .resize_or_keep(e.width, e.height)
                .context("resizing the renderer")?
                .map(|err| {
                    let kept = self.renderer.extent();
                    let text = format!(
                        "{}x{}: {err}; rendering at {}x{}, scaled",
                        e.width, e.height, kept.width, kept.height
                    );
                    eprintln!("warning: {text}");
                    text
                });
            self.needs_resize = false;
        }

        let (image_index, _suboptimal) = match unsafe {
            self.swapchain.loader.acquire_next_image(
                self.swapchain.swapchain,
                u64::MAX,
                self.sync.image_available,
                vk::Fence::null(),
            )
        } {
            Ok(r) => r,
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                self.needs_resize = true;
                return Ok(false);
            }
            Err(e) => return Err(e).vk("vkAcquireNextImageKHR").map_err(Into::into),
        };
        unsafe { d.reset_fences(&[self.sync.fence]) }.vk("vkResetFences")?;

        // egui
        let raw_input = self.egui_winit.take_egui_input(&self.window);
        let mut settings = self.renderer.settings;
        let ui_state = PanelState {
            frame_ms: self.frame_ms,
            pass_times: &self.pass_times,
            duration: scene.duration(),
            frame_count: scene.frame_count(),
            device: &self.ctx.device_name,
            extent: self.swapchain.extent,
            triangles: self.renderer.triangle_count(),
            history: &self.history,
            level_counts: self.level_counts,
            learned_error: self.learned_error.as_deref(),
            size_error: self.size_error.as_deref(),
            error_map: (self.renderer.settings.view_mode == ViewMode::Error).then(|| {
                match (self.error_mean, self.live.as_ref().and_then(|l| l.spp())) {
                    (Some((mean, spp)), _) => {
                        format!("mean FLIP {mean:.3} against the reference at {spp} spp")
                    }
                    (None, Some(spp)) => format!("computing the FLIP map ({spp} spp)..."),
                    (None, None) => "tracing the reference...".into(),
                }
            }),
            compiling: self.warmup.as_ref().map(|w| {
                let (k, n) = w.progress();
                let what = w.settings.learned.map_or("ss", |l| l.variant.name());
                let effect = w
                    .settings
                    .learned
                    .map(|l| l.effect)
                    .or(w.settings.screen_space.map(|s| s.0))
                    .map_or("", |e| e.name());
                if n == 0 {
                    format!("compiling shaders for {effect} {what}: counting...")
                } else if w.is_dispatching() {
                    format!("compiling shaders {n}/{n} for {effect} {what}: first dispatch (driver JIT)")
                } else {
                    format!("compiling shaders {k}/{n} for {effect} {what}")
                }
            }),
        };
        let mut orbit = self.orbit;
        let home = Orbit::from_camera(&scene.camera);
        let docked = self.viewport.0 > 0;
        let mut compare = self.compare;
        let mut split = self.split;
        let full_reference = self.full_reference;
        let reference_spp = self.live.as_ref().and_then(|l| l.spp());
        let ppp = self.window.scale_factor() as f32;
        let scene_rect = egui::Rect::from_min_size(
            egui::pos2(self.viewport.0 as f32 / ppp, 0.0),
            egui::vec2(
                self.viewport.1.width as f32 / ppp,
                self.viewport.1.height as f32 / ppp,
            ),
        );
        let playback = &mut self.playback;
        let mut output = self.egui_ctx.run_ui(raw_input, |ui| {
            panel(
                ui,
                &ui_state,
                &mut settings,
                &mut compare,
                playback,
                &mut orbit,
                home,
                docked,
            );
            if let Some(method) = compare {
                let error_map = settings.view_mode == ViewMode::Error;
                let second = match (method, reference_spp) {
                    (CompareMethod::Reference, Some(spp)) if error_map => {
                        format!("FLIP error vs reference  {spp} spp")
                    }
                    (CompareMethod::Reference, Some(spp)) => format!("reference  {spp} spp"),
                    (CompareMethod::Reference, None) => "reference  tracing...".into(),
                    (m, _) => m.label().to_string(),
                };
                divider(
                    ui,
                    &ui_state,
                    scene_rect,
                    &mut split,
                    &settings,
                    &second,
                    !full_reference,
                );
            }
        });
        self.split = split;
        self.orbit = orbit;
        if settings.view_mode == ViewMode::Error
            && self.renderer.settings.view_mode != ViewMode::Error
        {
            // The error map is against the live reference, over the whole view.
            compare = Some(CompareMethod::Reference);
            self.full_reference = true;
            self.split = 0.0;
        }
        if options.stress {
            stress_settings(&mut settings, options, frame_index);
        }
        let user_changed = settings.learned != self.renderer.settings.learned
            || settings.screen_space != self.renderer.settings.screen_space
            || compare != self.compare;
        if user_changed {
            // The user's choice wins over the start's effect still warming.
            self.abandoned.extend(self.warmup.take());
        } else if let Some(w) = self.warmup.take_if(|w| w.is_done()) {
            let (wanted, wanted_compare, seconds) = (w.settings, w.compare, w.elapsed());
            match w.finish() {
                Ok(()) => {
                    println!(
                        "shaders compiled off the frame loop in {:.1} s",
                        seconds.as_secs_f32()
                    );
                    settings.learned = wanted.learned;
                    settings.screen_space = wanted.screen_space;
                    compare = wanted_compare;
                }
                Err(e) => self.learned_error = Some(format!("{e:#}")),
            }
        }
        let compare_changed = compare != self.compare;
        if settings.learned != self.renderer.settings.learned
            || settings.screen_space != self.renderer.settings.screen_space
            || compare_changed
        {
            // The previous frame has retired (its fence was waited above), so
            // the passes may be rebuilt. A --weights file serves the effect
            // and method it was given for.
            let initial = options.settings.learned.map(|l| (l.effect, l.variant));
            let weights = options
                .weights
                .as_deref()
                .filter(|_| settings.learned.map(|l| (l.effect, l.variant)) == initial);
            let switched = (|| {
                self.renderer.set_screen_space(scene, None)?;
                self.renderer
                    .set_learned(scene, settings.learned, weights)?;
                self.renderer
                    .set_screen_space(scene, settings.screen_space)?;
                // Follows the effect; a comparison with the method shown, or
                // with no effect on, ends it.
                let shown = settings.learned.is_some() || settings.screen_space.is_some();
                if compare.is_some() && !shown {
                    compare = None;
                }
                match self.renderer.set_compare(scene, compare, None) {
                    Err(e) if compare_changed => Err(e),
                    Err(_) => {
                        compare = None;
                        self.renderer.set_compare(scene, None, None)
                    }
                    ok => ok,
                }
            })();
            match switched {
                Ok(()) => self.learned_error = None,
                Err(e) if compare_changed && compare.is_some() => {
                    // Only the comparison failed: keep the first method.
                    self.learned_error = Some(e.to_string());
                    compare = None;
                    self.renderer.set_compare(scene, None, None)?;
                }
                Err(e) => {
                    self.learned_error = Some(e.to_string());
                    settings.learned = None;
                    settings.screen_space = None;
                    compare = None;
                    self.renderer.set_compare(scene, None, None)?;
                    self.renderer.set_learned(scene, None, None)?;
                    self.renderer.set_screen_space(scene, None)?;
                }
            }
        }
        if self.full_reference && compare != Some(CompareMethod::Reference) {
            // Another comparison picked: back to a split at the middle.
            self.full_reference = false;
            self.split = 0.5;
        }
        self.compare = compare;
        if settings.view_mode == ViewMode::Error && compare != Some(CompareMethod::Reference) {
            // Another comparison picked, or the effect switched off.
            settings.view_mode = ViewMode::Lit;
        }
        let width = self.renderer.extent().width;
        self.renderer
            .set_split((self.split * width as f32).round() as u32);
        self.renderer.settings = settings;
        self.last_settings = settings;
        self.egui_winit
            .handle_platform_output(&self.window, output.platform_output);
        let primitives = self
            .egui_ctx
            .tessellate(output.shapes, output.pixels_per_point);
        let mut textures = std::mem::take(&mut output.textures_delta);
        let uploaded = (|| {
            for (id, deltas) in textures.set.drain() {
                for delta in &deltas {
                    self.egui_renderer
                        .set_texture(self.ctx.queue, self.ctx.command_pool, id, delta)
                        .map_err(|e| anyhow::anyhow!("egui texture upload: {e}"))?;
                }
            }
            anyhow::Ok(())
        })();
        self.pending_free.extend(textures.free.drain());
        textures.clear();
        uploaded?;

        self.update_live_reference(&self.orbit.camera(), options)?;
        self.finished = options
            .exit_at_spp
            .is_some_and(|n| self.shown_spp.is_some_and(|spp| spp >= n));
        let take_screenshot = options.screenshot.is_some()
            && (self.finished
                || options
                    .exit_after_frames
                    .is_some_and(|n| frame_index + 1 == n));
        let extent = self.swapchain.extent;
        if take_screenshot {
            if !self.swapchain.supports_transfer_src {
                anyhow::bail!("this window surface cannot be read back (no TRANSFER_SRC usage): no screenshot possible");
            }
            self.screenshot_buffer = Some(Buffer::new(
                &self.ctx,
                "screenshot readback",
                extent.width as u64 * extent.height as u64 * 4,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?);
        }

        let cmd = self.sync.cmd;
        let swap_image = self.swapchain.images[image_index as usize];
        let swap_view = self.swapchain.views[image_index as usize];
        unsafe {
            d.reset_command_buffer(cmd, vk::CommandBufferResetFlags::empty())
                .vk("vkResetCommandBuffer")?;
            d.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
                .vk("vkBeginCommandBuffer")?;
        }
        let camera = self.orbit.camera();
        self.renderer
            .record(cmd, scene, self.playback.time, &camera)?;
        if let Some(r) = self.error_readback.as_mut().filter(|r| !r.recorded) {
            copy_to_buffer(&self.ctx, cmd, self.renderer.effect(), &r.effect);
            copy_to_buffer(
                &self.ctx,
                cmd,
                self.renderer.gbuffer_position(),
                &r.position_id,
            );
            r.recorded = true;
        }

        // Blit the display image into the swapchain image, then draw egui on top.
        transition(
            &d,
            cmd,
            &[Transition {
                image: swap_image,
                range: color_range(),
                old: vk::ImageLayout::UNDEFINED,
                new: vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                src_stage: vk::PipelineStageFlags2::TRANSFER,
                src_access: vk::AccessFlags2::NONE,
                dst_stage: vk::PipelineStageFlags2::TRANSFER,
                dst_access: vk::AccessFlags2::TRANSFER_WRITE,
            }],
        );
        let src = self.renderer.ldr();
        let (x0, view) = self.viewport;
        let region = vk::ImageBlit {
            src_subresource: layers(),
            src_offsets: [vk::Offset3D::default(), corner(src.extent)],
            dst_subresource: layers(),
            dst_offsets: [
                vk::Offset3D {
                    x: x0 as i32,
                    y: 0,
                    z: 0,
                },
                vk::Offset3D {
                    x: (x0 + view.width) as i32,
                    y: view.height as i32,
                    z: 1,
                },
            ],
        };
        unsafe {
            // The docked panel's strip: egui paints it, but nothing may show
            // an undefined image where it is not opaque.
            d.cmd_clear_color_image(
                cmd,
                swap_image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &vk::ClearColorValue {
                    float32: [0.1, 0.1, 0.1, 1.0],
                },
                &[color_range()],
            );
            crate::gpu::memory_barrier(
                &d,
                cmd,
                vk::PipelineStageFlags2::CLEAR,
                vk::AccessFlags2::TRANSFER_WRITE,
                vk::PipelineStageFlags2::BLIT,
                vk::AccessFlags2::TRANSFER_WRITE,
            );
            d.cmd_blit_image(
                cmd,
                src.image,
                vk::ImageLayout::GENERAL,
                swap_image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
                vk::Filter::NEAREST,
            );
        }
        transition(
            &d,
            cmd,
            &[Transition {
                image: swap_image,
                range: color_range(),
                old: vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                new: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                src_stage: vk::PipelineStageFlags2::TRANSFER,
                src_access: vk::AccessFlags2::TRANSFER_WRITE,
                dst_stage: vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
                dst_access: vk::AccessFlags2::COLOR_ATTACHMENT_WRITE
                    | vk::AccessFlags2::COLOR_ATTACHMENT_READ,
            }],
        );
        let attachment = [vk::RenderingAttachmentInfo::default()
            .image_view(swap_view)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::LOAD)
            .store_op(vk::AttachmentStoreOp::STORE)];
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent,
            })
            .layer_count(1)
            .color_attachments(&attachment);
        unsafe { d.cmd_begin_rendering(cmd, &info) };
        self.egui_renderer
            .cmd_draw(cmd, extent, output.pixels_per_point, &primitives)
            .map_err(|e| anyhow::anyhow!("egui draw: {e}"))?;
        unsafe { d.cmd_end_rendering(cmd) };

        let mut last_layout = vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL;
        let mut last_stage = vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT;
        let mut last_access = vk::AccessFlags2::COLOR_ATTACHMENT_WRITE;
        if let (true, Some(buffer)) = (take_screenshot, &self.screenshot_buffer) {
            transition(
                &d,
                cmd,
                &[Transition {
                    image: swap_image,
                    range: color_range(),
                    old: last_layout,
                    new: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    src_stage: last_stage,
                    src_access: last_access,
                    dst_stage: vk::PipelineStageFlags2::TRANSFER,
                    dst_access: vk::AccessFlags2::TRANSFER_READ,
                }],
            );
            let copy = vk::BufferImageCopy {
                image_subresource: layers(),
                image_extent: vk::Extent3D {
                    width: extent.width,
                    height: extent.height,
                    depth: 1,
                },
                ..Default::default()
            };
            unsafe {
                d.cmd_copy_image_to_buffer(
                    cmd,
                    swap_image,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    buffer.buffer,
                    &[copy],
                )
            };
            crate::gpu::memory_barrier(
                &d,
                cmd,
                vk::PipelineStageFlags2::TRANSFER,
                vk::AccessFlags2::TRANSFER_WRITE,
                vk::PipelineStageFlags2::HOST,
                vk::AccessFlags2::HOST_READ,
            );
            last_layout = vk::ImageLayout::TRANSFER_SRC_OPTIMAL;
            last_stage = vk::PipelineStageFlags2::TRANSFER;
            last_access = vk::AccessFlags2::TRANSFER_READ;
        }
        transition(
            &d,
            cmd,
            &[Transition {
                image: swap_image,
                range: color_range(),
                old: last_layout,
                new: vk::ImageLayout::PRESENT_SRC_KHR,
                src_stage: last_stage,
                src_access: last_access,
                dst_stage: vk::PipelineStageFlags2::BOTTOM_OF_PIPE,
                dst_access: vk::AccessFlags2::NONE,
            }],
        );
        unsafe { d.end_command_buffer(cmd) }.vk("vkEndCommandBuffer")?;

        let wait = [self.sync.image_available];
        let wait_stages =
            [vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT];
        let signal = [self.swapchain.render_finished[image_index as usize]];
        let cmds = [cmd];
        let submit = vk::SubmitInfo::default()
            .wait_semaphores(&wait)
            .wait_dst_stage_mask(&wait_stages)
            .command_buffers(&cmds)
            .signal_semaphores(&signal);
        unsafe { d.queue_submit(self.ctx.queue, &[submit], self.sync.fence) }
            .vk("vkQueueSubmit")?;
        let swapchains = [self.swapchain.swapchain];
        let indices = [image_index];
        let present = vk::PresentInfoKHR::default()
            .wait_semaphores(&signal)
            .swapchains(&swapchains)
            .image_indices(&indices);
        match unsafe {
            self.swapchain
                .loader
                .queue_present(self.ctx.queue, &present)
        } {
            Ok(false) => {}
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => self.needs_resize = true,
            Err(e) => return Err(e).vk("vkQueuePresentKHR").map_err(Into::into),
        }

        if !self.first_learned_seen
            && (self.renderer.settings.learned.is_some()
                || self.renderer.settings.screen_space.is_some())
        {
            self.first_learned_seen = true;
            println!(
                "first frame with the effect after {:.1} s",
                self.opened.elapsed().as_secs_f32()
            );
        }
        if take_screenshot {
            unsafe { d.wait_for_fences(&[self.sync.fence], true, u64::MAX) }
                .vk("vkWaitForFences")?;
            let path = options.screenshot.as_ref().unwrap();
            let buffer = self.screenshot_buffer.take().unwrap();
            let mut rgba = buffer.read_bytes()?.to_vec();
            if matches!(
                self.swapchain.format,
                vk::Format::B8G8R8A8_UNORM | vk::Format::B8G8R8A8_SRGB
            ) {
                for p in rgba.chunks_exact_mut(4) {
                    p.swap(0, 2);
                }
            }
            write_rgba8_png(path, extent.width, extent.height, &rgba)
                .with_context(|| format!("saving the screenshot {}", path.display()))?;
        }
        Ok(true)
    }
}

impl ViewerState {
    /// While the reference is compared: traces this frame's view in the
    /// background and uploads its newest refinement (GI and SSS scaled by
    /// the light control: both are linear in the light) or, in the error
    /// map view, the FLIP map of the method against it. The previous frame
    /// has retired, so the upload buffer and any readback are free.
    fn update_live_reference(
        &mut self,
        camera: &Camera,
        options: &ViewerOptions,
    ) -> anyhow::Result<()> {
        use crate::net::Effect;
        let effect = self.renderer.settings.learned.map(|l| l.effect).or(self
            .renderer
            .settings
            .screen_space
            .map(|s| s.0));
        let (Some(CompareMethod::Reference), Some(effect)) = (self.compare, effect) else {
            if let Some(live) = self.live.take() {
                println!("reference: {} restarts", live.restarts());
            }
            self.uploaded = None;
            self.shown_spp = None;
            self.error_readback = None;
            self.error_job = None;
            self.error_mean = None;
            return Ok(());
        };
        let live = self.live.get_or_insert_with(|| {
            LiveReference::with_output(options.scene.clone(), options.reference_out.clone())
        });
        if let Some(err) = live.error() {
            if options.reference_out.is_some() {
                // A test asked for the files: a failure must not pass silently.
                anyhow::bail!("{err} (--reference-out)");
            }
            self.learned_error = Some(err);
        }
        let extent = self.renderer.extent();
        live.set_view(ReferenceView {
            effect: match effect {
                Effect::Ao => crate::reference::Effect::Ao,
                Effect::Gi => crate::reference::Effect::Gi,
                Effect::Sss => crate::reference::Effect::Sss,
            },
            // A static object holds still while the clock runs.
            time: if options.scene.is_animated() {
                self.playback.time
            } else {
                0.0
            },
            camera: camera.clone(),
            width: extent.width,
            height: extent.height,
        });
        let restarts = live.restarts();
        let gain = self.renderer.settings.light_gain;
        let error_mode = self.renderer.settings.view_mode == ViewMode::Error;
        let busy = self.error_readback.is_some() || self.error_job.is_some();
        let fresh = live
            .status()
            .map(|(pass, _)| (restarts, pass, gain.to_bits(), error_mode))
            .filter(|key| self.uploaded != Some(*key) && !(error_mode && busy));
        // Only a new refinement (or light gain) copies the pixels.
        if let Some(frame) = fresh.and_then(|_| live.latest()) {
            let key = (restarts, frame.pass, gain.to_bits(), error_mode);
            let mut rgba = frame.rgba;
            if effect != Effect::Ao && gain != 1.0 {
                for (i, v) in rgba.iter_mut().enumerate() {
                    if i % 4 != 3 {
                        *v *= gain;
                    }
                }
            }
            if error_mode {
                // The method's side of this very view is copied out in this
                // frame; the map follows on a worker thread.
                let bytes = extent.width as u64 * extent.height as u64 * 16;
                let readback = |name| {
                    Buffer::new(
                        &self.ctx,
                        name,
                        bytes,
                        vk::BufferUsageFlags::TRANSFER_DST,
                        MemoryLocation::GpuToCpu,
                    )
                };
                self.error_readback = Some(ErrorReadback {
                    key,
                    spp: frame.spp,
                    reference: rgba,
                    effect: readback("error map: effect readback")?,
                    position_id: readback("error map: position/id readback")?,
                    recorded: false,
                });
            } else {
                self.renderer
                    .set_compare_effect(&rgba)
                    .context("showing the live reference")?;
                self.uploaded = Some(key);
                self.shown_spp = Some(frame.spp);
            }
        }
        if !error_mode {
            self.error_readback = None;
            self.error_job = None;
            self.error_mean = None;
            return Ok(());
        }
        if let Some(r) = self.error_readback.take_if(|r| r.recorded) {
            if let Some(dir) = &options.reference_out {
                // The exact reference of the map (for tests and bug reports).
                let path = dir.join("error-map-reference.exr");
                write_rgb_exr(&path, extent.width, extent.height, &r.reference)
                    .with_context(|| format!("--reference-out: writing {}", path.display()))?;
            }
            let floats = |b: &Buffer| -> GpuResult<Vec<f32>> {
                Ok(bytemuck::cast_slice(b.read_bytes()?).to_vec())
            };
            self.error_job = Some(ErrorMapJob::spawn(
                r.key,
                r.spp,
                (extent.width, extent.height),
                floats(&r.effect)?,
                r.reference,
                floats(&r.position_id)?,
            )?);
        }
        if let Some(job) = self.error_job.take_if(|j| j.is_finished()) {
            let (key, spp, map) = job.join();
            // A map of an older view or size is dropped (the next follows).
            let current = key.0 == restarts && key.2 == gain.to_bits();
            match map {
                Ok(map)
                    if current && map.rgba.len() == (extent.width * extent.height * 4) as usize =>
                {
                    self.renderer
                        .set_compare_effect(&map.rgba)
                        .context("showing the error map")?;
                    self.uploaded = Some(key);
                    self.shown_spp = Some(spp);
                    self.error_mean = Some((map.mean_flip, spp));
                }
                Ok(_) => {}
                Err(e) => {
                    // Shown in the panel; not retried for this refinement.
                    self.learned_error = Some(format!("error map: {e:#}"));
                    self.uploaded = Some(key);
                }
            }
        }
        Ok(())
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

/// Logical width of the panel when it is docked at the window's left.
const PANEL_WIDTH: f32 = 300.0;

/// Where the scene goes in a window of `window` pixels at `scale` pixels
/// per point: the x offset and the extent. Windows at least twice the
/// panel's width dock it at the left and frame the scene in the rest;
/// narrower ones float the panel over a full-window scene.
pub fn scene_viewport(window: vk::Extent2D, scale: f32) -> (u32, vk::Extent2D) {
    let panel = (PANEL_WIDTH * scale).ceil() as u32;
    if window.width < 2 * panel {
        return (0, window);
    }
    (
        panel,
        vk::Extent2D {
            width: window.width - panel,
            height: window.height,
        },
    )
}

fn layers() -> vk::ImageSubresourceLayers {
    vk::ImageSubresourceLayers {
        aspect_mask: vk::ImageAspectFlags::COLOR,
        mip_level: 0,
        base_array_layer: 0,
        layer_count: 1,
    }
}

fn corner(e: vk::Extent2D) -> vk::Offset3D {
    vk::Offset3D {
        x: e.width as i32,
        y: e.height as i32,
        z: 1,
    }
}

struct PanelState<'a> {
    frame_ms: f32,
    pass_times: &'a [PassTime],
    duration: f32,
    frame_count: usize,
    device: &'a str,
    extent: vk::Extent2D,
    triangles: u32,
    history: &'a std::collections::VecDeque<(f32, f32)>,
    level_counts: Option<([u32; 5], bool)>,
    learned_error: Option<&'a str>,
    size_error: Option<&'a str>,
    /// The error map view's status (mean FLIP and spp, or what it waits for).
    error_map: Option<String>,
    /// "compiling shaders k/n" while the start's effect warms up.
    compiling: Option<String>,
}

#[allow(clippy::too_many_arguments)]
fn panel(
    ui: &mut egui::Ui,
    s: &PanelState<'_>,
    settings: &mut RenderSettings,
    compare: &mut Option<CompareMethod>,
    playback: &mut Playback,
    orbit: &mut Orbit,
    home: Orbit,
    docked: bool,
) {
    let contents = |ui: &mut egui::Ui| {
        ui.heading("deeplight");
        ui.label("learned light transport on point clouds");
        ui.separator();
        if let Some(text) = &s.compiling {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.colored_label(egui::Color32::LIGHT_BLUE, text);
            });
            ui.label("(the scene is drawn meanwhile; the effect appears when ready)");
        }
        // What the program is for comes first: effect, method, r0.
        learned_controls(ui, s, settings);
        compare_control(ui, settings, compare);
        ui.separator();
        ui.label(format!(
            "{} - {}x{}",
            s.device, s.extent.width, s.extent.height
        ));
        if let Some(err) = s.size_error {
            ui.colored_label(egui::Color32::YELLOW, err);
        }
        ui.label(format!(
            "frame {:.1} ms ({:.0} fps), {} triangles",
            s.frame_ms,
            1000.0 / s.frame_ms.max(1e-3),
            s.triangles
        ));
        frame_graph(ui, s.history);
        ui.separator();
        ui.label("GPU time per pass");
        let total: f64 = s.pass_times.iter().map(|p| p.ms).sum();
        egui::Grid::new("pass times").num_columns(2).show(ui, |ui| {
            for p in s.pass_times {
                ui.label(p.name);
                ui.monospace(format!("{:7.2} ms", p.ms));
                ui.end_row();
            }
            ui.label("total");
            ui.monospace(format!("{total:7.2} ms"));
            ui.end_row();
        });
        ui.separator();
        ui.label(format!("Animation ({} keyframes)", s.frame_count));
        ui.horizontal(|ui| {
            if ui
                .button(if playback.playing { "pause" } else { "play" })
                .clicked()
            {
                playback.playing = !playback.playing;
            }
            ui.add(egui::Slider::new(&mut playback.speed, 0.0..=2.0).text("speed"));
        });
        let duration = s.duration.max(1e-3);
        ui.add(
            egui::Slider::new(&mut playback.time, 0.0..=duration)
                // Test runs step whole keyframes past the end (the clip
                // loops); the slider must not move them back.
                .clamping(egui::SliderClamping::Never)
                .text("time (s)"),
        );
        ui.separator();
        egui::ComboBox::from_label("view")
            .selected_text(settings.view_mode.label())
            .show_ui(ui, |ui| {
                for m in ViewMode::ALL {
                    ui.selectable_value(&mut settings.view_mode, m, m.label());
                }
            });
        if let Some(text) = &s.error_map {
            ui.label(text);
        }
        ui.add(
            egui::Slider::new(&mut settings.exposure, 0.05..=16.0)
                .logarithmic(true)
                .text("exposure"),
        );
        ui.label("Light");
        ui.add(egui::Slider::new(&mut settings.light_gain, 0.0..=10.0).text("intensity x"));
        ui.add(egui::Slider::new(&mut settings.ambient, 0.0..=5.0).text("ambient (AO) W/m²"));
        ui.separator();
        ui.label("Camera: drag to orbit, wheel to zoom");
        if ui.button("reset camera").clicked() {
            *orbit = home;
        }
    };
    if docked {
        // Docked at the left; the scene is framed in the rest of the window.
        egui::Panel::left("deeplight panel")
            .exact_size(PANEL_WIDTH)
            .resizable(false)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, contents);
            });
    } else {
        // A small window: a floating, collapsible panel over the scene.
        egui::Window::new("deeplight")
            .default_pos([8.0, 8.0])
            .default_width(250.0)
            .frame(egui::Frame::window(&ui.ctx().global_style()).multiply_with_opacity(0.85))
            .show(ui.ctx(), contents);
    }
}

/// Effect, method, the Poisson radius r0 (log slider) and the point counts
/// it gives per level.
fn learned_controls(ui: &mut egui::Ui, s: &PanelState<'_>, settings: &mut RenderSettings) {
    use crate::net::{Effect, Variant};
    use crate::render::learned::LearnedSettings;
    let previous = settings.learned;
    let mut effect = previous
        .map(|l| l.effect)
        .or(settings.screen_space.map(|s| s.0));
    let label = |e: Option<Effect>| e.map_or("off", |e| e.name());
    egui::ComboBox::from_label("effect")
        .selected_text(label(effect))
        .show_ui(ui, |ui| {
            for e in [None, Some(Effect::Ao), Some(Effect::Gi), Some(Effect::Sss)] {
                ui.selectable_value(&mut effect, e, label(e));
            }
        });
    let mut l = previous.unwrap_or(LearnedSettings {
        effect: Effect::Ao,
        variant: Variant::Ours,
        r0: LearnedSettings::DEFAULT_R0,
        samples: LearnedSettings::DEFAULT_SAMPLES,
    });
    let Some(e) = effect else {
        settings.learned = None;
        settings.screen_space = None;
        if let Some(err) = s.learned_error {
            ui.colored_label(egui::Color32::LIGHT_RED, err);
        }
        return;
    };
    l.effect = e;
    use crate::render::screen_space::SsQuality;
    // None: the screen-space baseline.
    let mut method = if settings.screen_space.is_some() {
        None
    } else {
        Some(l.variant)
    };
    let method_label = |m: Option<Variant>| m.map_or("screen space", |v| v.name());
    egui::ComboBox::from_label("method")
        .selected_text(method_label(method))
        .show_ui(ui, |ui| {
            for m in [
                Some(Variant::Ours),
                Some(Variant::TwoDOnly),
                Some(Variant::ThreeDOnly),
                None,
            ] {
                ui.selectable_value(&mut method, m, method_label(m));
            }
        });
    let Some(variant) = method else {
        let mut quality = settings.screen_space.map_or(SsQuality::Paper, |s| s.1);
        egui::ComboBox::from_label("quality")
            .selected_text(quality.name())
            .show_ui(ui, |ui| {
                for q in [SsQuality::Paper, SsQuality::Fast] {
                    ui.selectable_value(&mut quality, q, q.name());
                }
            });
        settings.learned = None;
        settings.screen_space = Some((e, quality));
        if let Some(err) = s.learned_error {
            ui.colored_label(egui::Color32::LIGHT_RED, err);
        }
        return;
    };
    l.variant = variant;
    settings.screen_space = None;
    let (lo, hi) = LearnedSettings::R0_RANGE;
    ui.add(
        egui::Slider::new(&mut l.r0, lo..=hi)
            .logarithmic(true)
            .fixed_decimals(4)
            .text("Poisson radius r0"),
    );
    if let Some((c, unfinished)) = s.level_counts {
        ui.label(format!(
            "points: {} samples -> L0 {} / L1 {} / L2 {} / L3 {}",
            c[0], c[1], c[2], c[3], c[4]
        ));
        if unfinished {
            ui.colored_label(egui::Color32::YELLOW, "a Poisson level hit the round limit");
        }
    }
    if let Some(err) = s.learned_error {
        ui.colored_label(egui::Color32::LIGHT_RED, err);
    }
    settings.learned = Some(l);
}

/// "compare with": a second method right of a draggable divider.
fn compare_control(
    ui: &mut egui::Ui,
    settings: &RenderSettings,
    compare: &mut Option<CompareMethod>,
) {
    use crate::net::Variant;
    use crate::render::screen_space::SsQuality;
    if settings.learned.is_none() && settings.screen_space.is_none() {
        return;
    }
    let quality = settings.screen_space.map_or(SsQuality::Paper, |s| s.1);
    let label = |m: Option<CompareMethod>| m.map_or("none", |m| m.label());
    egui::ComboBox::from_label("compare with")
        .selected_text(label(*compare))
        .show_ui(ui, |ui| {
            for m in [
                None,
                Some(CompareMethod::Learned(Variant::Ours)),
                Some(CompareMethod::Learned(Variant::TwoDOnly)),
                Some(CompareMethod::Learned(Variant::ThreeDOnly)),
                Some(CompareMethod::ScreenSpace(quality)),
                Some(CompareMethod::Off),
                Some(CompareMethod::Reference),
            ] {
                ui.selectable_value(compare, m, label(m));
            }
        });
}

/// The label of the first method of a comparison.
fn first_label(settings: &RenderSettings) -> &'static str {
    match (settings.learned, settings.screen_space) {
        (Some(l), _) => l.variant.name(),
        (None, Some(_)) => "ss",
        (None, None) => "effect off",
    }
}

/// The split comparison's divider over the scene: drag it; each side is
/// labelled with its method and the GPU time of its own passes.
fn divider(
    ui: &mut egui::Ui,
    s: &PanelState<'_>,
    scene: egui::Rect,
    split: &mut f32,
    settings: &RenderSettings,
    second_label: &str,
    draggable: bool,
) {
    let x = scene.left() + scene.width() * *split;
    if draggable {
        let handle = egui::Rect::from_center_size(
            egui::pos2(x, scene.center().y),
            egui::vec2(14.0, scene.height()),
        );
        let response = ui
            .interact(
                handle,
                egui::Id::new("compare divider"),
                egui::Sense::drag(),
            )
            .on_hover_cursor(egui::CursorIcon::ResizeHorizontal);
        if response.dragged() {
            *split = ((x + response.drag_delta().x - scene.left()) / scene.width().max(1.0))
                .clamp(0.02, 0.98);
        }
    }
    let x = scene.left() + scene.width() * *split;
    let painter = ui.painter_at(scene);
    if draggable {
        painter.line_segment(
            [egui::pos2(x, scene.top()), egui::pos2(x, scene.bottom())],
            egui::Stroke::new(2.0, egui::Color32::WHITE),
        );
    }
    // Shared passes (shadow maps, g-buffer, composite) are in neither sum.
    let shared = ["shadow maps", "g-buffer", "composite"];
    let first: f64 = s
        .pass_times
        .iter()
        .filter(|p| !is_compare_pass(p) && !shared.contains(&p.name))
        .map(|p| p.ms)
        .sum();
    let second: f64 = s
        .pass_times
        .iter()
        .filter(|p| is_compare_pass(p))
        .map(|p| p.ms)
        .sum();
    let font = egui::FontId::proportional(15.0);
    let tag = |pos: egui::Pos2, align: egui::Align2, text: String| {
        let galley = painter.layout_no_wrap(text, font.clone(), egui::Color32::WHITE);
        let rect = align.anchor_size(pos, galley.size()).expand(4.0);
        painter.rect_filled(rect, 3.0, egui::Color32::from_black_alpha(160));
        painter.galley(
            rect.min + egui::vec2(4.0, 4.0),
            galley,
            egui::Color32::WHITE,
        );
    };
    if draggable {
        tag(
            egui::pos2(x - 8.0, scene.top() + 8.0),
            egui::Align2::RIGHT_TOP,
            format!("{}  {first:.1} ms", first_label(settings)),
        );
    }
    // The reference's time is the CPU's (not a GPU pass): its spp instead.
    let second = if second_label.contains("reference") {
        second_label.to_string()
    } else {
        format!("{second_label}  {second:.1} ms")
    };
    tag(
        egui::pos2(x + 8.0, scene.top() + 8.0),
        egui::Align2::LEFT_TOP,
        second,
    );
}

/// CPU frame time and GPU total of the recent frames, as two lines.
fn frame_graph(ui: &mut egui::Ui, history: &std::collections::VecDeque<(f32, f32)>) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(240.0, 48.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_black_alpha(90));
    let max = history.iter().map(|h| h.0.max(h.1)).fold(1.0f32, f32::max);
    let n = GRAPH_FRAMES.max(2) as f32 - 1.0;
    for (k, colour) in [
        (0usize, egui::Color32::LIGHT_GRAY),
        (1, egui::Color32::LIGHT_GREEN),
    ] {
        let points: Vec<egui::Pos2> = history
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let v = if k == 0 { h.0 } else { h.1 };
                egui::pos2(
                    rect.left() + rect.width() * i as f32 / n,
                    rect.bottom() - rect.height() * (v / max).clamp(0.0, 1.0),
                )
            })
            .collect();
        if points.len() > 1 {
            painter.add(egui::Shape::line(points, egui::Stroke::new(1.0, colour)));
        }
    }
    painter.text(
        rect.left_top() + egui::vec2(4.0, 2.0),
        egui::Align2::LEFT_TOP,
        format!("frame (grey) / GPU (green), max {max:.1} ms"),
        egui::FontId::monospace(9.0),
        egui::Color32::WHITE,
    );
}
