//! Shared helpers of the GPU integration tests: a validated Vulkan context
//! on the machine's device (lavapipe in CI), shipped scenes, image diffs.
#![allow(dead_code)]

pub mod cli;
pub mod gpu;

use deeplight::gpu::{validation_error_count, validation_messages, Context};
use deeplight::net::Effect;
use deeplight::render::point_layouts::SurfaceSample;
use deeplight::scene::{Light, Scene, TriMesh};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Each effect with the shipped scene the tests show it on (SSS needs the
/// medium of sss.toml).
pub const EFFECT_SCENES: [(&str, Effect); 3] = [
    ("default.toml", Effect::Ao),
    ("default.toml", Effect::Gi),
    ("sss.toml", Effect::Sss),
];

pub fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

/// The path of the shipped scene file `name`.
pub fn scene_file(name: &str) -> PathBuf {
    assets().join("scenes").join(name)
}

pub fn scene(name: &str) -> Scene {
    Scene::load(&scene_file(name)).unwrap_or_else(|e| panic!("loading {name}: {e}"))
}

/// The shipped scene `name` and the position and intensity of its point
/// light.
pub fn scene_with_point_light(name: &str) -> (Scene, Vec3, Vec3) {
    let scene = scene(name);
    let Light::Point {
        position,
        intensity,
    } = scene.light.clone()
    else {
        panic!("{name} has a point light")
    };
    (scene, position, intensity)
}

/// A Vulkan context with the validation layers on (a validation error fails
/// the test through [`assert_no_validation_errors`]).
pub fn context() -> Arc<Context> {
    // Validation is part of every GPU test.
    std::env::set_var("DEEPLIGHT_VALIDATION", "1");
    Arc::new(Context::headless().expect("a Vulkan 1.3 device (lavapipe) with validation layers"))
}

pub fn assert_no_validation_errors() {
    assert_eq!(
        validation_error_count(),
        0,
        "Vulkan validation errors:\n{}",
        validation_messages().join("\n")
    );
}

/// Position and normal of the object sample `s` (a GPU sample record),
/// evaluated on `object` on the CPU.
pub fn evaluate_on_object(s: &SurfaceSample, object: &TriMesh) -> (Vec3, Vec3) {
    deeplight::points::SurfaceSample {
        triangle: s.triangle,
        u: s.u,
        v: s.v,
    }
    .evaluate(object)
}

/// The models of the OBJ file at `path`, triangulated with one index per
/// vertex (as the scene export writes them).
pub fn load_obj(path: &Path) -> Vec<tobj::Model> {
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ..Default::default()
    };
    tobj::load_obj(path, &options).unwrap().0
}

/// Runs `test` with a validated context, then checks (once the context is
/// gone) that the validation layers reported nothing.
pub fn with_context(test: impl FnOnce(&Arc<Context>)) {
    let ctx = context();
    test(&ctx);
    drop(ctx);
    assert_no_validation_errors();
}

/// A scratch folder removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        let p = std::env::temp_dir().join(format!(
            "deeplight-test-{tag}-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }

    pub fn path(&self, rel: &str) -> PathBuf {
        self.0.join(rel)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Golden-image comparison: a pixel differs when any channel differs by more
/// than `GOLDEN_CHANNEL_TOLERANCE` (of 255); the images match when at most
/// `GOLDEN_MAX_DIFFERING` of the pixels differ. Rasterisation on lavapipe is
/// deterministic; the tolerance absorbs LLVM/Mesa version changes in
/// rounding and edge coverage, not changes in what is drawn.
pub const GOLDEN_CHANNEL_TOLERANCE: u8 = 6;
pub const GOLDEN_MAX_DIFFERING: f64 = 0.005;

/// Fraction of pixels of two RGB8 images that differ beyond the tolerance.
pub fn differing_fraction(a: &[u8], b: &[u8], tolerance: u8) -> f64 {
    assert_eq!(a.len(), b.len(), "image sizes differ");
    let px = a.len() / 3;
    let differing = a
        .chunks_exact(3)
        .zip(b.chunks_exact(3))
        .filter(|(p, q)| {
            p.iter()
                .zip(q.iter())
                .any(|(x, y)| x.abs_diff(*y) > tolerance)
        })
        .count();
    differing as f64 / px as f64
}

pub fn rgba_to_rgb(rgba: &[u8]) -> Vec<u8> {
    rgba.chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}

/// Compares `rgba` with tests/golden/`name`; `DEEPLIGHT_UPDATE_GOLDEN=1`
/// rewrites the golden instead. A failing comparison writes the actual
/// image next to the golden as `name.actual.png` for inspection.
pub fn check_golden(name: &str, width: u32, height: u32, rgba: &[u8]) {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name);
    let rgb = rgba_to_rgb(rgba);
    if std::env::var("DEEPLIGHT_UPDATE_GOLDEN").is_ok_and(|v| v == "1") {
        image::RgbImage::from_raw(width, height, rgb)
            .unwrap()
            .save(&golden)
            .unwrap();
        return;
    }
    let expected = image::open(&golden)
        .unwrap_or_else(|e| {
            panic!(
                "golden {} missing or unreadable ({e}); create it with DEEPLIGHT_UPDATE_GOLDEN=1 cargo test",
                golden.display()
            )
        })
        .to_rgb8();
    assert_eq!(
        (expected.width(), expected.height()),
        (width, height),
        "golden {name} has another size"
    );
    let fraction = differing_fraction(expected.as_raw(), &rgb, GOLDEN_CHANNEL_TOLERANCE);
    if fraction > GOLDEN_MAX_DIFFERING {
        let actual = golden.with_extension("actual.png");
        image::RgbImage::from_raw(width, height, rgb)
            .unwrap()
            .save(&actual)
            .unwrap();
        panic!(
            "{name}: {:.2}% of pixels differ from the golden (allowed {:.2}%); actual image written to {}",
            fraction * 100.0,
            GOLDEN_MAX_DIFFERING * 100.0,
            actual.display()
        );
    }
}
