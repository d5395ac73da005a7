//! Property checks on arbitrary bytes for the parsers of untrusted files:
//! the bodies of the cargo-fuzz targets (fuzz/) and of the regression test
//! that replays their findings (tests/fuzz_regressions.rs), so that CI runs
//! the same checks without cargo fuzz.
//!
//! Each check feeds the input to the real parser and panics when a property
//! of the program is broken (that panic is the fuzzer's signal): an error
//! must be one line that names the file; a success must hold only finite,
//! in-range values, and what the program derives from it next (normalised
//! keyframes, normals, env-map lookups) must be finite too.

use crate::scene::animation::{
    frame_file_name, interpolate, keyframes_from_meshes, normalise_keyframes, vertex_normals,
};
use crate::scene::file::parse_scene;
use crate::scene::obj::parse_obj;
use crate::scene::{EnvMap, LightDesc, SceneError};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// The file name errors are checked to start with.
const DIR: &str = "fuzz-input";

fn check_error(e: &SceneError) {
    let s = e.to_string();
    assert!(!s.contains('\n'), "multi-line error: {s:?}");
    assert!(s.starts_with(DIR), "error does not name the file: {s:?}");
}

/// The scene TOML parser and validation ([`parse_scene`]).
pub fn scene_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        // Scene::load reports non-UTF-8 before parsing.
        return;
    };
    match parse_scene(text, &Path::new(DIR).join("scene.toml")) {
        Err(e) => check_error(&e),
        Ok(d) => {
            assert!(d.ao_radius.is_finite() && d.ao_radius > 0.0);
            assert!(d.fps.is_finite() && d.fps > 0.0);
            assert!(d.ground.size.is_finite() && d.ground.size > 0.0);
            let c = &d.camera;
            assert!(c.fov_y_deg > 0.0 && c.fov_y_deg < 180.0);
            assert!(c.position.is_finite() && c.target.is_finite());
            assert!((c.target - c.position).length() > 0.0);
            for v in [d.material.albedo, d.ground.albedo] {
                assert!(v.is_finite() && v.min_element() >= 0.0 && v.max_element() <= 1.0);
            }
            if let Some(m) = &d.material.medium {
                assert!(m.sigma_a.is_finite() && m.sigma_s.is_finite());
                assert!((1.0..=3.0).contains(&m.ior));
            }
            match d.light {
                LightDesc::Point {
                    position,
                    intensity,
                } => assert!(position.is_finite() && intensity.is_finite()),
                LightDesc::EnvMap {
                    scale,
                    rotation_deg,
                    ..
                } => assert!(scale.is_finite() && rotation_deg.is_finite()),
            }
        }
    }
}

/// The OBJ parser and the keyframe checks: the input is up to four OBJ
/// files separated by NUL bytes (a NUL cannot occur in a valid OBJ), read as
/// the keyframes frame_000.obj, frame_001.obj, ... of one folder.
pub fn obj_keyframes(data: &[u8]) {
    let pieces: Vec<&[u8]> = data.splitn(4, |&b| b == 0).collect();
    let files: Vec<PathBuf> = (0..pieces.len())
        .map(|k| Path::new(DIR).join(frame_file_name(k)))
        .collect();
    let meshes: Vec<_> = pieces
        .iter()
        .zip(&files)
        .map(|(bytes, file)| parse_obj(bytes, file))
        .collect();
    let k = match keyframes_from_meshes(&files, meshes) {
        Err(e) => return check_error(&e),
        Ok(k) => k,
    };
    let n = k.frames[0].len();
    assert!(!k.indices.is_empty() && k.indices.len() % 3 == 0);
    assert!(k.indices.iter().all(|&i| (i as usize) < n));
    assert!(k.frames.iter().all(|f| f.len() == n));
    assert!(k.frames.iter().flatten().all(|p| p.is_finite()));
    let Ok((scale, translation, frames)) = normalise_keyframes(k.frames) else {
        return;
    };
    assert!(scale.is_finite() && scale > 0.0 && translation.is_finite());
    let (lo, hi) = crate::scene::animation::aabb(&frames[0]).expect("frame 0 has vertices");
    // Largest side 1, on the ground (up to rounding).
    assert!(((hi - lo).max_element() - 1.0).abs() < 1e-3, "{lo} {hi}");
    for t in [0.0, 0.37, 1.0e6] {
        let p = interpolate(&frames, 24.0, t);
        assert!(p.iter().all(|p| p.is_finite()), "t = {t}");
        for nrm in vertex_normals(&p, &k.indices) {
            assert!(
                nrm.is_finite() && (nrm.length() - 1.0).abs() < 1e-3,
                "{nrm}"
            );
        }
    }
}

/// The env-map decoders: the first byte picks the format (even: .exr, odd:
/// .hdr), the rest is the file.
pub fn envmap(data: &[u8]) {
    let Some((&kind, bytes)) = data.split_first() else {
        return;
    };
    let name = if kind % 2 == 0 { "map.exr" } else { "map.hdr" };
    match EnvMap::from_bytes(bytes, &Path::new(DIR).join(name)) {
        Err(e) => check_error(&e),
        Ok(m) => {
            assert!(m.width >= 2 && m.height >= 1);
            assert_eq!(m.texels.len(), m.width as usize * m.height as usize);
            assert!(m
                .texels
                .iter()
                .all(|t| t.is_finite() && t.min_element() >= 0.0));
            for d in [Vec3::X, Vec3::Y, Vec3::NEG_Y, Vec3::new(0.3, -0.2, 0.9)] {
                assert!(m.radiance(d).is_finite());
            }
            // Finite texels can still sum to infinity (values near f32::MAX).
            let _ = m.mean_radiance();
        }
    }
}
