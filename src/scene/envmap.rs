//! Equirectangular environment maps (.exr via `exr`, .hdr via `image`).
//!
//! Convention (the same as Mitsuba 3's `envmap` emitter with an identity
//! `to_world`): +Y is up; for a unit direction `d`
//!
//! ```text
//! u = atan2(d.x, -d.z) / (2 pi)   wrapped into [0, 1)
//! v = acos(d.y) / pi              in [0, 1]
//! ```
//!
//! so `-Z` is at the left edge (u = 0), `+X` at u = 0.25, `+Z` in the middle
//! (u = 0.5), `-X` at u = 0.75; the top row (v = 0) is `+Y`. Texel (i, j)
//! (column i, row j from the top) covers `u in [i/w, (i+1)/w]`,
//! `v in [j/h, (j+1)/h]` and its centre is `((i + 0.5)/w, (j + 0.5)/h)`.
//! Lookups are bilinear between texel centres, wrapping in u and clamping in v.

use std::f32::consts::PI;
use std::path::Path;

use glam::Vec3;

use super::error::SceneError;

/// An equirectangular HDR image, linear RGB.
#[derive(Clone, PartialEq)]
pub struct EnvMap {
    pub width: u32,
    pub height: u32,
    /// Row-major, row 0 at the top (+Y); negatives and non-finite values are 0.
    pub texels: Vec<Vec3>,
}

impl std::fmt::Debug for EnvMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EnvMap")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

fn sanitize(c: Vec3) -> Vec3 {
    let f = |x: f32| if x.is_finite() && x > 0.0 { x } else { 0.0 };
    Vec3::new(f(c.x), f(c.y), f(c.z))
}

impl EnvMap {
    /// A map of one colour (for tests).
    pub fn constant(width: u32, height: u32, value: Vec3) -> EnvMap {
        let width = width.max(1);
        let height = height.max(1);
        EnvMap {
            width,
            height,
            texels: vec![sanitize(value); width as usize * height as usize],
        }
    }

    /// Build a map from texels (row-major, row 0 at the top); values are sanitised.
    pub fn from_texels(width: u32, height: u32, texels: Vec<Vec3>) -> Option<EnvMap> {
        if width == 0 || height == 0 || texels.len() != width as usize * height as usize {
            return None;
        }
        Some(EnvMap {
            width,
            height,
            texels: texels.into_iter().map(sanitize).collect(),
        })
    }

    /// Load a `.exr` (first layer with R, G and B channels; alpha ignored) or
    /// a Radiance `.hdr` file. Errors name the file.
    pub fn load(path: &Path) -> Result<EnvMap, SceneError> {
        if !path.is_file() {
            return Err(SceneError::envmap(path, "file not found"));
        }
        let bytes = std::fs::read(path).map_err(|e| SceneError::io(path, &e))?;
        EnvMap::from_bytes(&bytes, path)
    }

    /// Decode an env map held in memory; `path` gives the format (its
    /// extension) and names the file in errors. [`EnvMap::load`] without the
    /// file system (also the entry point of the fuzz target).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<EnvMap, SceneError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        let map = match ext.as_str() {
            "exr" => load_exr(bytes, path)?,
            "hdr" => load_hdr(bytes, path)?,
            _ => {
                return Err(SceneError::envmap(
                    path,
                    "unsupported env map format (expected a .exr or .hdr file)",
                ))
            }
        };
        if map.width < 2 || map.height < 1 {
            return Err(SceneError::envmap(
                path,
                format!("env map is too small ({}x{})", map.width, map.height),
            ));
        }
        Ok(map)
    }

    /// The texel at column `i`, row `j` (row 0 at the top).
    pub fn texel(&self, i: u32, j: u32) -> Vec3 {
        self.texels[(j.min(self.height - 1) * self.width + i.min(self.width - 1)) as usize]
    }

    /// Equirectangular coordinates `(u, v)` in `[0,1)x[0,1]` of a direction
    /// (need not be unit length; zero or non-finite gives (0.5, 0.5)).
    pub fn uv_of_direction(dir: Vec3) -> (f32, f32) {
        let d = dir.normalize_or_zero();
        if d == Vec3::ZERO {
            return (0.5, 0.5);
        }
        let mut u = d.x.atan2(-d.z) / (2.0 * PI);
        if u < 0.0 {
            u += 1.0;
        }
        if u >= 1.0 {
            u -= 1.0;
        }
        let v = d.y.clamp(-1.0, 1.0).acos() / PI;
        (u, v)
    }

    /// The unit direction at equirectangular coordinates `(u, v)` (inverse of
    /// [`EnvMap::uv_of_direction`]).
    pub fn direction_of_uv(u: f32, v: f32) -> Vec3 {
        let phi = u * 2.0 * PI;
        let theta = v * PI;
        let s = theta.sin();
        Vec3::new(s * phi.sin(), theta.cos(), -s * phi.cos())
    }

    /// Radiance arriving from direction `dir_world` (pointing away from the
    /// scene towards the environment), bilinearly filtered.
    pub fn radiance(&self, dir_world: Vec3) -> Vec3 {
        let (u, v) = Self::uv_of_direction(dir_world);
        let (w, h) = (self.width as i64, self.height as i64);
        let x = u * w as f32 - 0.5;
        let y = v * h as f32 - 0.5;
        let x0 = x.floor();
        let y0 = y.floor();
        let fx = x - x0;
        let fy = y - y0;
        let (x0, y0) = (x0 as i64, y0 as i64);
        let at = |i: i64, j: i64| {
            let i = i.rem_euclid(w);
            let j = j.clamp(0, h - 1);
            self.texels[(j * w + i) as usize]
        };
        let top = at(x0, y0).lerp(at(x0 + 1, y0), fx);
        let bottom = at(x0, y0 + 1).lerp(at(x0 + 1, y0 + 1), fx);
        top.lerp(bottom, fy)
    }

    /// Radiance of the map rotated by `rotation_deg` about +Y (counter-clockwise
    /// seen from above, right-handed): `radiance(R_y(-rotation) * dir)`.
    pub fn radiance_rotated(&self, dir_world: Vec3, rotation_deg: f32) -> Vec3 {
        self.radiance(env_lookup_direction(dir_world, rotation_deg))
    }

    /// Mean radiance over the sphere (solid-angle weighted).
    pub fn mean_radiance(&self) -> Vec3 {
        let mut sum = Vec3::ZERO;
        let mut wsum = 0.0f32;
        for j in 0..self.height {
            let theta = (j as f32 + 0.5) / self.height as f32 * PI;
            let w = theta.sin();
            let row = &self.texels[(j * self.width) as usize..((j + 1) * self.width) as usize];
            let rs: Vec3 = row.iter().copied().sum();
            sum += rs * w;
            wsum += w * self.width as f32;
        }
        if wsum > 0.0 {
            sum / wsum
        } else {
            Vec3::ZERO
        }
    }
}

/// The map-space direction looked up for world direction `dir` when the map is
/// rotated by `rotation_deg` about +Y: `R_y(-rotation_deg) * dir`.
pub fn env_lookup_direction(dir: Vec3, rotation_deg: f32) -> Vec3 {
    glam::Quat::from_rotation_y(-rotation_deg.to_radians()) * dir
}

/// The largest env map accepted (texels): 16k x 8k, 1.5 GiB as f32 RGB. A
/// header claiming more is rejected before the decoder allocates for it.
pub const MAX_ENVMAP_TEXELS: usize = 16384 * 8192;

fn load_exr(bytes: &[u8], path: &Path) -> Result<EnvMap, SceneError> {
    use exr::prelude::*;
    use std::io::Cursor;
    // A corrupt header reads as an error below, with the decoder's message.
    let header = std::panic::catch_unwind(|| {
        exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false)
    });
    if let Ok(Ok(meta)) = header {
        if let Some(h) = meta.headers.iter().find(|h| {
            h.layer_size.width().saturating_mul(h.layer_size.height()) > MAX_ENVMAP_TEXELS
        }) {
            return Err(SceneError::envmap(
                path,
                format!(
                    "EXR is too large ({}x{}; an env map may have at most 16384x8192 texels)",
                    h.layer_size.width(),
                    h.layer_size.height()
                ),
            ));
        }
    }
    let result = std::panic::catch_unwind(move || {
        read()
            .no_deep_data()
            .largest_resolution_level()
            .rgba_channels(
                |resolution, _channels: &RgbaChannels| {
                    (
                        resolution.width(),
                        vec![glam::Vec3::ZERO; resolution.width() * resolution.height()],
                    )
                },
                |(width, texels): &mut (usize, Vec<glam::Vec3>),
                 position: Vec2<usize>,
                 (r, g, b, _a): (f32, f32, f32, f32)| {
                    texels[position.y() * *width + position.x()] = glam::Vec3::new(r, g, b);
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
    });
    let image = match result {
        Ok(Ok(image)) => image,
        Ok(Err(e)) => {
            let msg = match e {
                exr::error::Error::NotSupported(m) => format!("unsupported EXR: {m}"),
                exr::error::Error::Invalid(m) if m.contains("no layer") => {
                    "EXR has no layer with R, G and B channels (an env map needs RGB)".to_string()
                }
                exr::error::Error::Invalid(m) => format!("corrupt or truncated EXR: {m}"),
                exr::error::Error::Io(io) => format!("cannot read EXR: {io}"),
                other => format!("cannot read EXR: {other}"),
            };
            return Err(SceneError::envmap(path, msg));
        }
        Err(_) => {
            return Err(SceneError::envmap(
                path,
                "cannot read EXR: the decoder panicked",
            ))
        }
    };
    let size = image.layer_data.size;
    let (_, texels) = image.layer_data.channel_data.pixels;
    let (w, h) = (size.width(), size.height());
    let (Ok(wu), Ok(hu)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(SceneError::envmap(path, "EXR is too large"));
    };
    EnvMap::from_texels(wu, hu, texels)
        .ok_or_else(|| SceneError::envmap(path, format!("EXR has an empty data window ({w}x{h})")))
}

fn load_hdr(bytes: &[u8], path: &Path) -> Result<EnvMap, SceneError> {
    // The reader's default limits (512 MiB) reject a header that claims a
    // huge image before anything is allocated for it.
    let reader =
        image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Hdr);
    let img = reader
        .decode()
        .map_err(|e| SceneError::envmap(path, format!("corrupt or truncated Radiance HDR: {e}")))?;
    let rgb = img.to_rgb32f();
    let (w, h) = rgb.dimensions();
    let texels = rgb
        .pixels()
        .map(|p| Vec3::new(p.0[0], p.0[1], p.0[2]))
        .collect();
    EnvMap::from_texels(w, h, texels)
        .ok_or_else(|| SceneError::envmap(path, format!("HDR image is empty ({w}x{h})")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uv_round_trip_and_axes() {
        let cases = [
            (Vec3::NEG_Z, 0.0, 0.5),
            (Vec3::X, 0.25, 0.5),
            (Vec3::Z, 0.5, 0.5),
            (Vec3::NEG_X, 0.75, 0.5),
        ];
        for (d, u, v) in cases {
            let (uu, vv) = EnvMap::uv_of_direction(d);
            assert!(
                (uu - u).abs() < 1e-6 && (vv - v).abs() < 1e-6,
                "{d}: {uu} {vv}"
            );
        }
        assert!(EnvMap::uv_of_direction(Vec3::Y).1.abs() < 1e-6);
        assert!((EnvMap::uv_of_direction(Vec3::NEG_Y).1 - 1.0).abs() < 1e-6);
        for (u, v) in [(0.1, 0.2), (0.6, 0.9), (0.33, 0.5)] {
            let (uu, vv) = EnvMap::uv_of_direction(EnvMap::direction_of_uv(u, v));
            assert!((uu - u).abs() < 1e-5 && (vv - v).abs() < 1e-5);
        }
    }

    #[test]
    fn exr_without_rgb_is_an_error() {
        use exr::prelude::*;
        let dir = std::env::temp_dir().join(format!("deeplight-envmap-y-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("luminance.exr");
        let pixels = SpecificChannels::build()
            .with_channel("Y")
            .with_pixel_fn(|_| (0.5_f32,));
        Image::from_channels((8, 4), pixels)
            .write()
            .to_file(&path)
            .unwrap();
        let e = EnvMap::load(&path).unwrap_err().to_string();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            e.ends_with(
                "luminance.exr: EXR has no layer with R, G and B channels (an env map needs RGB)"
            ),
            "{e}"
        );
    }

    #[test]
    fn rotation_is_counter_clockwise_about_y() {
        // Rotating the map by +90 degrees moves what was at -Z to -X
        // (counter-clockwise seen from above: -Z -> -X).
        let d = env_lookup_direction(Vec3::NEG_X, 90.0);
        assert!((d - Vec3::NEG_Z).length() < 1e-6, "{d}");
    }
}
