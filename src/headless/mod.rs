//! Headless rendering: one frame into offscreen images, read back to the
//! host, written as PNG (display) and EXR (linear radiance). No window
//! system is needed. Also the frame benchmark and the timing records that
//! the viewer's capture shares.

pub mod bench;
pub mod timings;

use crate::gpu::{one_shot, Buffer, Context, GpuResult, Image, PassTime};
use crate::graph::{Access, PassIo, UntimedPass};
use crate::render::{FrameImages, RenderSettings, Renderer};
use crate::scene::{Camera, Scene};
use anyhow::Context as _;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One rendered frame on the host.
pub struct HeadlessFrame {
    pub width: u32,
    pub height: u32,
    /// Display colour, RGBA8 (sRGB-encoded), row 0 at the top.
    pub ldr: Vec<u8>,
    /// Linear radiance, RGBA32F.
    pub hdr: Vec<f32>,
    /// World position (xyz) and object id (w: 0 none, 1 object, 2 ground).
    pub position_id: Vec<f32>,
    /// The learned effect buffer, RGBA32F (rgb in the effect's reference
    /// units, as `deeplight reference --effect`); zeros when no effect is on.
    pub effect: Vec<f32>,
    /// Points in the samples and L0..L3 (learned effects only).
    pub level_counts: Option<[u32; 5]>,
    pub pass_times: Vec<PassTime>,
    /// The learned passes re-used the last frame's latent codes (only f2D
    /// ran; see `Renderer::set_latent_reuse`).
    pub latents_reused: bool,
}

impl HeadlessFrame {
    pub fn id_at(&self, x: u32, y: u32) -> u32 {
        self.position_id[((y * self.width + x) * 4 + 3) as usize].round() as u32
    }

    pub fn write_png(&self, path: &Path) -> anyhow::Result<()> {
        write_rgba8_png(path, self.width, self.height, &self.ldr)
    }

    /// Linear radiance as an RGB float EXR.
    pub fn write_exr(&self, path: &Path) -> anyhow::Result<()> {
        write_rgb_exr(path, self.width, self.height, &self.hdr)
    }

    /// The effect buffer as an RGB float EXR (comparable pixel by pixel with
    /// `deeplight reference --effect ... --out`).
    pub fn write_effect_exr(&self, path: &Path) -> anyhow::Result<()> {
        write_rgb_exr(path, self.width, self.height, &self.effect)
    }
}

/// RGBA32F pixels (row 0 at the top) as an RGB float EXR, atomically.
pub fn write_rgb_exr(path: &Path, width: u32, height: u32, rgba: &[f32]) -> anyhow::Result<()> {
    let (w, h) = (width as usize, height as usize);
    let hdr = rgba;
    crate::util::atomic_write(path, |tmp| {
        exr::prelude::write_rgb_file(tmp, w, h, |x, y| {
            let i = (y * w + x) * 4;
            (hdr[i], hdr[i + 1], hdr[i + 2])
        })
        .with_context(|| format!("{}: writing EXR", path.display()))
    })
}

pub fn write_rgba8_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> anyhow::Result<()> {
    let rgb: Vec<u8> = rgba
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let img = image::RgbImage::from_raw(width, height, rgb)
        .context("image buffer does not match its size")?;
    crate::util::atomic_write(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png)
            .with_context(|| format!("{}: writing PNG", path.display()))
    })
}

/// What to render headless.
#[derive(Debug, Clone)]
pub struct HeadlessOptions {
    pub width: u32,
    pub height: u32,
    /// Animation time in seconds.
    pub time: f32,
    pub settings: RenderSettings,
    /// Overrides the scene's camera.
    pub camera: Option<Camera>,
    /// Weights file replacing the shipped one of the learned effect.
    pub weights: Option<PathBuf>,
}

/// Renders one frame of `scene`.
pub fn render_frame(
    ctx: &Arc<Context>,
    scene: &Scene,
    options: &HeadlessOptions,
) -> anyhow::Result<HeadlessFrame> {
    let mut renderer = new_renderer(ctx, scene, options)?;
    render_with(ctx, &mut renderer, scene, options)
}

/// A renderer for `options` (with its weights override, if any).
pub fn new_renderer(
    ctx: &Arc<Context>,
    scene: &Scene,
    options: &HeadlessOptions,
) -> anyhow::Result<Renderer> {
    let mut settings = options.settings;
    let learned = settings.learned.take();
    let mut renderer = Renderer::new(ctx, scene, options.width, options.height, settings)
        .context("creating the renderer")?;
    renderer
        .set_learned(scene, learned, options.weights.as_deref())
        .context("creating the learned passes")?;
    Ok(renderer)
}

/// Renders one frame with an existing renderer (repeated frames re-use it).
pub fn render_with(
    ctx: &Arc<Context>,
    renderer: &mut Renderer,
    scene: &Scene,
    options: &HeadlessOptions,
) -> anyhow::Result<HeadlessFrame> {
    let camera = options
        .camera
        .clone()
        .unwrap_or_else(|| scene.camera.clone());
    let extent = renderer.extent();
    let pixels = (extent.width * extent.height) as u64;
    let ldr_buf = readback_buffer(ctx, "readback ldr", pixels * 4)?;
    let hdr_buf = readback_buffer(ctx, "readback hdr", pixels * 16)?;
    let pos_buf = readback_buffer(ctx, "readback position/id", pixels * 16)?;
    let effect_buf = readback_buffer(ctx, "readback effect", pixels * 16)?;
    one_shot(ctx, |cmd| {
        let mut readback = FrameReadback {
            device: &ctx.device,
            ldr: &ldr_buf,
            hdr: &hdr_buf,
            position: &pos_buf,
            effect: &effect_buf,
        };
        renderer.record_with(cmd, scene, options.time, &camera, &mut [&mut readback])
    })
    .context("rendering the frame")?;
    renderer
        .check_finite()
        .context("checking the frame for NaN/Inf")?;
    let floats = |b: &Buffer| -> GpuResult<Vec<f32>> {
        Ok(bytemuck::cast_slice::<u8, f32>(b.read_bytes()?).to_vec())
    };
    Ok(HeadlessFrame {
        width: extent.width,
        height: extent.height,
        ldr: ldr_buf.read_bytes()?.to_vec(),
        hdr: floats(&hdr_buf)?,
        position_id: floats(&pos_buf)?,
        effect: floats(&effect_buf)?,
        level_counts: renderer.learned().map(|l| l.level_counts().0),
        pass_times: renderer.pass_times(),
        latents_reused: renderer.latents_reused(),
    })
}

fn readback_buffer(ctx: &Arc<Context>, name: &str, size: u64) -> GpuResult<Buffer> {
    Buffer::new(
        ctx,
        name,
        size,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
    )
}

/// Copies the frame's images to host-visible buffers (the graph makes the
/// copies visible to the host at the frame's end).
pub struct FrameReadback<'a> {
    pub device: &'a ash::Device,
    pub ldr: &'a Buffer,
    pub hdr: &'a Buffer,
    pub position: &'a Buffer,
    pub effect: &'a Buffer,
}

impl FrameReadback<'_> {
    fn copies<'i>(&self, f: &FrameImages<'i>) -> [(&'i Image, &Buffer); 4] {
        [
            (f.ldr, self.ldr),
            (f.hdr, self.hdr),
            (f.position, self.position),
            (f.effect, self.effect),
        ]
    }
}

/// Not timed: the readback is not part of the frame's cost.
impl UntimedPass<FrameImages<'_>> for FrameReadback<'_> {
    const NAME: &'static str = "frame readback";

    fn io(&self, f: &FrameImages<'_>, io: &mut PassIo) {
        for (image, buffer) in self.copies(f) {
            io.image_read(image, Access::TransferRead, vk::ImageLayout::GENERAL)
                .buffer(buffer, Access::TransferWrite);
        }
    }

    fn record(&mut self, cmd: vk::CommandBuffer, f: &FrameImages<'_>) {
        for (image, buffer) in self.copies(f) {
            cmd_copy_image(self.device, cmd, image, buffer);
        }
    }
}

/// Copies a GENERAL-layout image into a buffer (tightly packed rows) and
/// makes the write visible to the host.
pub fn copy_to_buffer(ctx: &Context, cmd: vk::CommandBuffer, image: &Image, buffer: &Buffer) {
    cmd_copy_image(&ctx.device, cmd, image, buffer);
    crate::gpu::host_read_barrier(&ctx.device, cmd);
}

/// Records the copy of a GENERAL-layout image into a buffer (tightly packed
/// rows), no barrier.
pub fn cmd_copy_image(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    image: &Image,
    buffer: &Buffer,
) {
    crate::gpu::cmd_copy_image_to_buffer(
        device,
        cmd,
        (image.image, image.aspect(), vk::ImageLayout::GENERAL),
        image.extent,
        buffer.buffer,
    );
}
