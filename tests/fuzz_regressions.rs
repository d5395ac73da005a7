//! Replays the inputs the fuzz targets (fuzz/, docs/robustness.md) found or
//! were seeded with through the same checks (deeplight::fuzzing), so CI
//! catches a regression without cargo fuzz: tests/fuzz-regressions/<target>/
//! holds each crashing input (kept after the fix), fuzz/seeds/<target>/ the
//! valid seed files.

use std::path::{Path, PathBuf};

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    v
}

fn replay(target: &str, check: fn(&[u8])) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let regressions = files(&root.join("tests/fuzz-regressions").join(target));
    let seeds = files(&root.join("fuzz/seeds").join(target));
    assert!(
        !regressions.is_empty() && !seeds.is_empty(),
        "{target}: no inputs"
    );
    let mut failed = Vec::new();
    for f in regressions.iter().chain(&seeds) {
        let bytes = std::fs::read(f).unwrap();
        if std::panic::catch_unwind(|| check(&bytes)).is_err() {
            failed.push(f.display().to_string());
        }
    }
    assert!(
        failed.is_empty(),
        "{target}: the check fails on {failed:#?}"
    );
}

#[test]
fn scene_toml() {
    replay("scene_toml", deeplight::fuzzing::scene_toml);
}

#[test]
fn obj_keyframes() {
    replay("obj_keyframes", deeplight::fuzzing::obj_keyframes);
}

#[test]
fn envmap() {
    replay("envmap", deeplight::fuzzing::envmap);
}

/// The fixes behind some inputs, checked on their messages.
#[test]
fn fixed_cases_give_the_intended_errors() {
    use deeplight::scene::animation::normalise_keyframes;
    use deeplight::scene::obj::parse_obj;
    use deeplight::scene::EnvMap;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions");
    let bytes = std::fs::read(dir.join("envmap/huge-data-window.exr")).unwrap();
    let e = EnvMap::from_bytes(&bytes[1..], Path::new("huge.exr"))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("huge.exr: EXR is too large (200000x100000"),
        "{e}"
    );
    let frame = |name: &str| {
        let bytes = std::fs::read(dir.join("obj_keyframes").join(name)).unwrap();
        let frames: Vec<_> = bytes
            .split(|&b| b == 0)
            .map(|b| parse_obj(b, Path::new(name)).unwrap().positions)
            .collect();
        normalise_keyframes(frames)
    };
    let e = frame("subnormal-extent.obj").unwrap_err();
    assert!(e.contains("no usable size"), "{e}");
    let (_, _, f) = frame("centre-overflow.obj").unwrap();
    assert!(f[0].iter().all(|p| p.is_finite()));
    let e = frame("later-frame-overflow.obj").unwrap_err();
    assert!(
        e.starts_with("frame_001.obj: vertex 2 is out of range"),
        "{e}"
    );
    // Normals of tiny and huge triangles are unit (the squares of their
    // cross products underflow or overflow).
    for s in [1e-20f32, 1e-12, 1.0, 1e18] {
        let p = [glam::Vec3::ZERO, glam::Vec3::X * s, glam::Vec3::Z * s];
        for n in deeplight::scene::animation::vertex_normals(&p, &[0, 2, 1]) {
            assert!((n - glam::Vec3::Y).length() < 1e-6, "{s}: {n}");
        }
    }
}
