//! Scenes: the scene file (TOML), OBJ loading, normalisation, the ground
//! plane, keyframe animation, materials, lights, env maps and the camera.
//!
//! The file format and every convention used here (normalisation, keyframe
//! interpolation, normals, env-map lookup, camera rays, errors, export) are
//! specified in `docs/scene-format.md`.

pub mod animation;
pub mod camera;
pub mod envmap;
pub mod error;
pub mod export;
pub mod file;
pub mod obj;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;

pub use camera::Camera;
pub use envmap::{env_lookup_direction, EnvMap};
pub use error::SceneError;
pub use export::write_obj;
pub use file::{LightDesc, ObjectSource, SceneDesc, DEFAULT_AO_RADIUS, DEFAULT_FPS};

/// An indexed triangle mesh in world space (counter-clockwise front faces).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub positions: Vec<Vec3>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<Vec3>,
    /// Three indices per triangle.
    pub indices: Vec<u32>,
}

impl TriMesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// The world-space geometry of one instant.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameGeometry {
    pub object: TriMesh,
    pub ground: TriMesh,
}

/// A homogeneous scattering medium inside the object (per world unit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Medium {
    pub sigma_a: Vec3,
    pub sigma_s: Vec3,
    pub ior: f32,
}

/// The object's material: diffuse albedo and an optional medium (SSS).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub albedo: Vec3,
    pub medium: Option<Medium>,
}

/// The ground: a square of side `size` at y = 0, centred at x = z = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ground {
    pub size: f32,
    pub albedo: Vec3,
}

impl Ground {
    /// Two counter-clockwise (seen from +Y) triangles with normals +Y:
    /// vertices (-h,0,-h), (-h,0,h), (h,0,h), (h,0,-h) with h = size/2,
    /// indices [0,1,2, 0,2,3].
    pub fn mesh(&self) -> TriMesh {
        let h = self.size * 0.5;
        TriMesh {
            positions: vec![
                Vec3::new(-h, 0.0, -h),
                Vec3::new(-h, 0.0, h),
                Vec3::new(h, 0.0, h),
                Vec3::new(h, 0.0, -h),
            ],
            normals: vec![Vec3::Y; 4],
            indices: vec![0, 1, 2, 0, 2, 3],
        }
    }
}

/// The scene's light.
#[derive(Clone, Debug)]
pub enum Light {
    /// An isotropic point light; `intensity` is radiant intensity (W/sr), linear RGB.
    Point { position: Vec3, intensity: Vec3 },
    /// An environment map: radiance from direction d is
    /// `scale * map.radiance(R_y(-rotation_deg) * d)`.
    EnvMap {
        map: Arc<EnvMap>,
        path: PathBuf,
        scale: f32,
        rotation_deg: f32,
    },
}

impl Light {
    /// Radiance arriving from direction `dir` (world, pointing away from the
    /// scene) from the environment; zero for a point light.
    pub fn environment_radiance(&self, dir: Vec3) -> Vec3 {
        match self {
            Light::Point { .. } => Vec3::ZERO,
            Light::EnvMap {
                map,
                scale,
                rotation_deg,
                ..
            } => *scale * map.radiance_rotated(dir, *rotation_deg),
        }
    }
}

/// A loaded, validated, normalised scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file, if loaded from one.
    pub source: Option<PathBuf>,
    /// The animation folder name or the mesh file stem.
    pub object_name: String,
    /// Normalised world-space positions per keyframe (one for a static mesh).
    pub keyframes: Vec<Vec<Vec3>>,
    /// Triangle list shared by all keyframes.
    pub indices: Vec<u32>,
    /// Keyframes per second (the animation loops).
    pub fps: f32,
    pub material: Material,
    pub ground: Ground,
    pub light: Light,
    pub camera: Camera,
    /// Ambient-occlusion radius (world units).
    pub ao_radius: f32,
    /// `(scale, translation)`: world = file * scale + translation, the same
    /// for every keyframe (computed from the first).
    pub normalisation: (f32, Vec3),
}

impl Scene {
    /// Load a scene file and everything it refers to.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = match std::fs::read(path) {
            Ok(bytes) => match String::from_utf8(bytes) {
                Ok(t) => t,
                Err(e) => {
                    let off = e.utf8_error().valid_up_to();
                    let bytes = e.into_bytes();
                    let line = bytes[..off].iter().filter(|&&b| b == b'\n').count() + 1;
                    return Err(SceneError::Scene {
                        path: path.to_path_buf(),
                        pos: Some((line, 1)),
                        message: "not a UTF-8 text file (a scene file is TOML)".into(),
                    });
                }
            },
            Err(e) => return Err(SceneError::io(path, &e)),
        };
        Scene::from_toml_str(&text, path)
    }

    /// Build a scene from scene-file text; `path` names the file in errors and
    /// relative paths resolve against its folder.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let desc = file::parse_scene(text, path)?;
        Scene::from_desc(desc, path)
    }

    /// Build a scene from a validated description (reads the referenced files).
    pub fn from_desc(desc: SceneDesc, path: &Path) -> Result<Scene, SceneError> {
        let not_found = |key: &str, p: &Path| SceneError::NotFound {
            scene: path.to_path_buf(),
            key: key.to_string(),
            missing: std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()),
        };
        let (key, object_name, frames, indices) = match &desc.object {
            ObjectSource::Mesh(p) => {
                if !p.is_file() {
                    return Err(not_found("object.mesh", p));
                }
                let m = obj::load_obj(p).map_err(|e| e.within(path, "object.mesh"))?;
                let name = p
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "object".into());
                ("object.mesh", name, vec![m.positions], m.indices)
            }
            ObjectSource::Animation(p) => {
                if !p.is_dir() {
                    return Err(not_found("object.animation", p));
                }
                let k =
                    animation::load_keyframes(p).map_err(|e| e.within(path, "object.animation"))?;
                let name = p
                    .file_name()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "animation".into());
                ("object.animation", name, k.frames, k.indices)
            }
        };
        let (scale, translation, keyframes) =
            animation::normalise_keyframes(frames).map_err(|message| SceneError::Scene {
                path: path.to_path_buf(),
                pos: None,
                message: format!("{key}: {message}"),
            })?;

        let light = match desc.light {
            LightDesc::Point {
                position,
                intensity,
            } => Light::Point {
                position,
                intensity,
            },
            LightDesc::EnvMap {
                path: p,
                scale,
                rotation_deg,
            } => {
                if !p.is_file() {
                    return Err(not_found("light.path", &p));
                }
                let map = EnvMap::load(&p).map_err(|e| e.within(path, "light.path"))?;
                Light::EnvMap {
                    map: Arc::new(map),
                    path: p,
                    scale,
                    rotation_deg,
                }
            }
        };

        Ok(Scene {
            source: Some(path.to_path_buf()),
            object_name,
            keyframes,
            indices,
            fps: desc.fps,
            material: desc.material,
            ground: desc.ground,
            light,
            camera: desc.camera,
            ao_radius: desc.ao_radius,
            normalisation: (scale, translation),
        })
    }

    /// `$DEEPLIGHT_ASSETS/scenes/default.toml` if that variable is set (and
    /// not empty), else the crate's `assets/scenes/default.toml`.
    pub fn default_path() -> PathBuf {
        match std::env::var_os("DEEPLIGHT_ASSETS") {
            Some(dir) if !dir.is_empty() => PathBuf::from(dir).join("scenes").join("default.toml"),
            _ => PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/assets/scenes/default.toml"
            )),
        }
    }

    /// Number of keyframes (1 for a static mesh).
    pub fn frame_count(&self) -> usize {
        self.keyframes.len()
    }

    /// Loop length in seconds: `frame_count / fps`.
    pub fn duration(&self) -> f32 {
        self.frame_count() as f32 / self.fps
    }

    /// Time of keyframe `frame` (seconds): `frame / fps`; frames past the
    /// count loop.
    pub fn time_of_frame(&self, frame: usize) -> f32 {
        frame as f32 / self.fps
    }

    /// Whether the object moves (more than one keyframe).
    pub fn is_animated(&self) -> bool {
        self.keyframes.len() > 1
    }

    /// Object positions at time `t` (seconds), linearly interpolated and looping.
    pub fn positions_at(&self, t: f32) -> Vec<Vec3> {
        animation::interpolate(&self.keyframes, self.fps, t)
    }

    /// The object at time `t` with vertex normals recomputed from the
    /// interpolated positions.
    pub fn object_at(&self, t: f32) -> TriMesh {
        let positions = self.positions_at(t);
        let normals = animation::vertex_normals(&positions, &self.indices);
        TriMesh {
            positions,
            normals,
            indices: self.indices.clone(),
        }
    }

    /// Object and ground at time `t`.
    pub fn geometry_at(&self, t: f32) -> FrameGeometry {
        FrameGeometry {
            object: self.object_at(t),
            ground: self.ground.mesh(),
        }
    }

    /// World-space AABB `(min, max)` of the object alone at `t` (None: no
    /// vertices).
    pub fn object_bounds_at(&self, t: f32) -> Option<(Vec3, Vec3)> {
        animation::aabb(&self.positions_at(t))
    }

    /// World-space AABB `(min, max)` of the object at `t` and the ground.
    pub fn bounds_at(&self, t: f32) -> (Vec3, Vec3) {
        self.bounds_around(self.object_bounds_at(t))
    }

    /// The AABB of the ground and an object box already known (e.g. from
    /// this frame's vertices: the animation is not evaluated again).
    pub fn bounds_around(&self, object: Option<(Vec3, Vec3)>) -> (Vec3, Vec3) {
        let h = self.ground.size * 0.5;
        let (mut lo, mut hi) = (Vec3::new(-h, 0.0, -h), Vec3::new(h, 0.0, h));
        if let Some((a, b)) = object {
            lo = lo.min(a);
            hi = hi.max(b);
        }
        (lo, hi)
    }
}
