//! The evaluation's reference cache: path-traced references stored as EXR
//! under a hash of everything they depend on, rendered once and reused.

use super::*;
use crate::scene::Light;

/// Bump when the reference images change meaning (cache invalidation).
pub(super) const REFERENCE_CACHE_VERSION: u32 = 1;

/// Samples per pixel and seed of one reference (seed 0: the reference; 1:
/// the second one that measures its noise floor).
#[derive(Clone, Copy)]
pub(super) struct RefSamples {
    pub(super) spp: u32,
    pub(super) seed: u64,
}

/// Path-traced references, cached as EXR files named by a hash of the
/// scene (file, geometry at the time, light, camera), effect, time, size,
/// samples and seed.
pub(super) struct ReferenceCache {
    pub(super) dir: PathBuf,
    pub(super) rendered: u32,
    pub(super) reused: u32,
}

impl ReferenceCache {
    /// The reference (seed 0) and the second one that measures its noise
    /// floor (seed 1) of one frame.
    pub(super) fn get_pair(
        &mut self,
        scene: &Scene,
        effect: Effect,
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

    pub(super) fn new(dir: Option<PathBuf>) -> Result<ReferenceCache> {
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

    pub(super) fn key(
        scene: &Scene,
        effect: Effect,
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
        write_light(&mut h, &scene.light);
        h.write(format!("{:?}", scene.camera).as_bytes());
        h.write(format!("{:?}", scene.material).as_bytes());
        h.write(format!("{:?} {}", scene.ground, scene.ao_radius).as_bytes());
        h.write(reference::Effect::from(effect).name().as_bytes());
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
            reference::Effect::from(effect).name(),
            size.0,
            size.1,
            spp,
            h.0
        )
    }

    pub(super) fn get(
        &mut self,
        scene: &Scene,
        effect: Effect,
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
            effect: reference::Effect::from(effect),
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
pub(super) struct Fnv64(u64);

impl Fnv64 {
    pub(super) fn new() -> Fnv64 {
        Fnv64(0xcbf2_9ce4_8422_2325)
    }

    pub(super) fn write(&mut self, bytes: &[u8]) {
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

/// The light as the path tracer sees it: a point light by its fields, an
/// environment map by its texels, scale and rotation — not by the path it
/// was read from, so one scene reached through a relative path, an
/// absolute one or `DEEPLIGHT_ASSETS` shares its references.
fn write_light(h: &mut Fnv64, light: &Light) {
    match light {
        Light::Point { .. } => h.write(format!("{light:?}").as_bytes()),
        Light::EnvMap {
            map,
            scale,
            rotation_deg,
            ..
        } => {
            h.write(b"envmap");
            h.write(&map.width.to_le_bytes());
            h.write(&map.height.to_le_bytes());
            h.write(bytemuck::cast_slice(&map.texels));
            h.write(&scale.to_le_bytes());
            h.write(&rotation_deg.to_le_bytes());
        }
    }
}
