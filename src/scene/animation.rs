//! Keyframe sequences, normalisation, interpolation and vertex normals.

use std::path::{Path, PathBuf};

use glam::Vec3;
use rayon::prelude::*;

use super::error::SceneError;
use super::obj::{load_obj, ObjMesh};

/// Keyframes of one object with a shared triangle list (file units).
#[derive(Clone, Debug)]
pub struct Keyframes {
    pub frames: Vec<Vec<Vec3>>,
    pub indices: Vec<u32>,
}

/// The file name of keyframe `k` in an animation folder: `frame_000.obj`, ...
pub fn frame_file_name(k: usize) -> String {
    format!("frame_{k:03}.obj")
}

/// The keyframe files of an animation folder, in order: `frame_000.obj`,
/// `frame_001.obj`, ... numbered contiguously from 0. Files whose names do not
/// match `frame_<digits>.obj` are ignored.
pub fn keyframe_files(folder: &Path) -> Result<Vec<PathBuf>, SceneError> {
    let entries = std::fs::read_dir(folder).map_err(|e| SceneError::io(folder, &e))?;
    let mut found: Vec<(usize, String)> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| SceneError::io(folder, &e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(num) = name
            .strip_prefix("frame_")
            .and_then(|r| r.strip_suffix(".obj"))
        else {
            continue;
        };
        if num.is_empty() || !num.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Ok(k) = num.parse::<usize>() else {
            continue;
        };
        found.push((k, name.to_string()));
    }
    if found.is_empty() {
        return Err(SceneError::animation(
            folder,
            "no keyframes (expected frame_000.obj, frame_001.obj, ...)",
        ));
    }
    found.sort();
    for w in found.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(SceneError::animation(
                folder,
                format!(
                    "keyframe {} appears twice ({} and {})",
                    w[0].0, w[0].1, w[1].1
                ),
            ));
        }
    }
    for (expected, (k, _)) in found.iter().enumerate() {
        if *k != expected {
            let last = &found.last().map(|f| f.1.clone()).unwrap_or_default();
            return Err(SceneError::animation(
                folder,
                format!(
                    "missing keyframe {} (keyframes must be numbered contiguously from frame_000.obj; last found: {last})",
                    frame_file_name(expected)
                ),
            ));
        }
    }
    Ok(found
        .into_iter()
        .map(|(_, name)| folder.join(name))
        .collect())
}

/// Load every keyframe of an animation folder and check that they share one
/// topology: the same number of `v` lines and the same triangle list as frame 0.
pub fn load_keyframes(folder: &Path) -> Result<Keyframes, SceneError> {
    let files = keyframe_files(folder)?;
    let meshes: Vec<Result<ObjMesh, SceneError>> = files.par_iter().map(|f| load_obj(f)).collect();
    keyframes_from_meshes(&files, meshes)
}

/// The keyframe checks of [`load_keyframes`] on meshes already parsed (one
/// per file of `files`, in order; the first error wins): every frame needs
/// frame 0's vertex count and triangle list. Public for the fuzz targets.
pub fn keyframes_from_meshes(
    files: &[PathBuf],
    meshes: Vec<Result<ObjMesh, SceneError>>,
) -> Result<Keyframes, SceneError> {
    let mut meshes = meshes.into_iter();
    let Some(first) = meshes.next() else {
        return Err(SceneError::animation(
            files.first().map_or(Path::new(""), |p| p.as_path()),
            "no keyframes",
        ));
    };
    let mut frames = Vec::with_capacity(files.len());
    let ObjMesh {
        positions,
        indices,
        file_vertex_count,
    } = first?;
    frames.push(positions);
    for (file, mesh) in files[1..].iter().zip(meshes) {
        let mesh = mesh?;
        if mesh.file_vertex_count != file_vertex_count || mesh.positions.len() != frames[0].len() {
            return Err(SceneError::animation(
                file,
                format!(
                    "{} vertices, but frame_000.obj has {} (every keyframe needs the same vertices and faces)",
                    mesh.file_vertex_count, file_vertex_count
                ),
            ));
        }
        if mesh.indices != indices {
            let tri = mesh
                .indices
                .chunks(3)
                .zip(indices.chunks(3))
                .position(|(a, b)| a != b)
                .unwrap_or(mesh.indices.len().min(indices.len()) / 3);
            return Err(SceneError::animation(
                file,
                format!(
                    "faces differ from frame_000.obj ({} vs {} triangles, first difference at triangle {}; every keyframe needs the same faces)",
                    mesh.indices.len() / 3,
                    indices.len() / 3,
                    tri + 1
                ),
            ));
        }
        frames.push(mesh.positions);
    }
    Ok(Keyframes { frames, indices })
}

/// The fixed normalisation of a set of positions: `(scale, translation)` such
/// that `p * scale + translation` has its largest bounding-box side 1, its
/// bounding-box centre at x = z = 0 and its minimum y at 0. `None` if the
/// positions are empty, non-finite or all coincide, or if the extent is not
/// representable (beyond f32 range, or so small that 1/extent overflows).
pub fn normalisation(positions: &[Vec3]) -> Option<(f32, Vec3)> {
    let (lo, hi) = aabb(positions)?;
    let extent = (hi - lo).max_element();
    if !(extent.is_finite() && extent > 0.0) {
        return None;
    }
    let scale = 1.0 / extent;
    // Halving before adding: lo + hi overflows for coordinates near f32::MAX.
    let centre = lo * 0.5 + hi * 0.5;
    let translation = Vec3::new(-centre.x * scale, -lo.y * scale, -centre.z * scale);
    // A subnormal extent makes the scale infinite.
    (scale.is_finite() && translation.is_finite()).then_some((scale, translation))
}

/// Normalises every keyframe by frame 0's [`normalisation`] (the object keeps
/// its motion). Errors (a message without the file) when frame 0 has no
/// usable size or a later frame leaves the f32 range once scaled.
pub fn normalise_keyframes(frames: Vec<Vec<Vec3>>) -> Result<(f32, Vec3, Vec<Vec<Vec3>>), String> {
    let first = frames.first().map_or(&[][..], |f| f.as_slice());
    let (scale, translation) = normalisation(first).ok_or_else(|| {
        format!(
            "the mesh has no usable size (all vertices coincide, or its bounding box is too large or too small for f32: largest side {})",
            aabb(first).map_or(0.0, |(lo, hi)| (hi - lo).max_element())
        )
    })?;
    let mut out = Vec::with_capacity(frames.len());
    for (k, f) in frames.into_iter().enumerate() {
        let f: Vec<Vec3> = f.into_iter().map(|p| p * scale + translation).collect();
        if let Some(v) = f.iter().position(|p| !p.is_finite()) {
            return Err(format!(
                "{}: vertex {} is out of range once scaled like frame_000.obj (by {scale}): the keyframes differ too much in size",
                frame_file_name(k),
                v + 1
            ));
        }
        out.push(f);
    }
    Ok((scale, translation, out))
}

/// Axis-aligned bounding box `(min, max)`; `None` for no points.
pub fn aabb(positions: &[Vec3]) -> Option<(Vec3, Vec3)> {
    let first = *positions.first()?;
    Some(
        positions
            .iter()
            .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
    )
}

/// Area-weighted vertex normals: each vertex gets the normalised sum of the
/// (unnormalised, counter-clockwise) cross products of its triangles, i.e.
/// the face normals weighted by twice the face area. Degenerate triangles add
/// nothing; a vertex whose sum is zero or non-finite gets +Y. Never NaN.
pub fn vertex_normals(positions: &[Vec3], indices: &[u32]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for tri in indices.chunks_exact(3) {
        let [a, b, c] = [tri[0] as usize, tri[1] as usize, tri[2] as usize];
        if a >= positions.len() || b >= positions.len() || c >= positions.len() {
            continue;
        }
        let n = (positions[b] - positions[a]).cross(positions[c] - positions[a]);
        if !n.is_finite() || n == Vec3::ZERO {
            continue;
        }
        acc[a] += n;
        acc[b] += n;
        acc[c] += n;
    }
    acc.into_iter()
        .map(|n| {
            // Scale to the largest component first: for tiny (or huge) sums
            // the squares in `length` go subnormal (or overflow), and the
            // normal came out 0.1% off unit length (found by fuzzing).
            let m = n.abs().max_element();
            if m.is_finite() && m > 0.0 {
                let v = n / m;
                let u = v / v.length();
                if u.is_finite() {
                    return u;
                }
            }
            Vec3::Y
        })
        .collect()
}

/// Keyframe index `i` and fraction `frac` for time `t` (seconds) at `fps`
/// keyframes per second, looping over `n` keyframes: `i = floor(t * fps) mod n`.
/// Times within a relative 1e-6 of a keyframe snap onto it (frac = 0), so
/// `t = k / fps` gives keyframe k exactly despite rounding.
pub fn keyframe_at(t: f32, fps: f32, n: usize) -> (usize, usize, f32) {
    if n <= 1 || !t.is_finite() || !fps.is_finite() || fps <= 0.0 {
        return (0, 0, 0.0);
    }
    let s = f64::from(t) * f64::from(fps);
    let r = s.round();
    let (base, frac) = if (s - r).abs() <= 1e-6 * r.abs().max(1.0) {
        (r, 0.0)
    } else {
        (s.floor(), s - s.floor())
    };
    let i = base.rem_euclid(n as f64) as usize % n;
    (i, (i + 1) % n, frac as f32)
}

/// Positions at time `t`: `lerp(K[i], K[(i + 1) % n], frac)` (see [`keyframe_at`]).
pub fn interpolate(frames: &[Vec<Vec3>], fps: f32, t: f32) -> Vec<Vec3> {
    if frames.is_empty() {
        return Vec::new();
    }
    let (i, j, frac) = keyframe_at(t, fps, frames.len());
    if frac == 0.0 {
        return frames[i].clone();
    }
    frames[i]
        .iter()
        .zip(&frames[j])
        .map(|(a, b)| a.lerp(*b, frac))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_of_degenerate_and_isolated_vertices() {
        let p = vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::Z * -1.0,
            Vec3::new(2.0, 0.0, 0.0), // collinear with 0 and 1: degenerate
            Vec3::new(5.0, 5.0, 5.0), // unused
        ];
        let n = vertex_normals(&p, &[0, 1, 2, 0, 1, 3]);
        assert!((n[0] - Vec3::Y).length() < 1e-6, "{:?}", n[0]);
        assert_eq!(n[3], Vec3::Y); // only a degenerate triangle: fallback
        assert_eq!(n[4], Vec3::Y);
        assert!(n
            .iter()
            .all(|v| v.is_finite() && (v.length() - 1.0).abs() < 1e-6));
    }

    #[test]
    fn keyframe_index_loops_and_snaps() {
        assert_eq!(keyframe_at(0.0, 24.0, 10), (0, 1, 0.0));
        for k in 0..50 {
            let (i, _, f) = keyframe_at(k as f32 / 24.0, 24.0, 10);
            assert_eq!((i, f), (k % 10, 0.0));
        }
        let (i, j, f) = keyframe_at(9.5 / 24.0, 24.0, 10);
        assert_eq!((i, j), (9, 0));
        assert!((f - 0.5).abs() < 1e-4);
        let (i, j, _) = keyframe_at(-0.25 / 24.0, 24.0, 10);
        assert_eq!((i, j), (9, 0));
    }

    #[test]
    fn normalisation_of_known_box() {
        let p = [Vec3::new(1.0, 2.0, 3.0), Vec3::new(3.0, 6.0, 4.0)];
        let (s, t) = normalisation(&p).unwrap();
        assert_eq!(s, 0.25);
        assert_eq!(t, Vec3::new(-0.5, -0.5, -0.875));
        assert!(normalisation(&[Vec3::ONE, Vec3::ONE]).is_none());
    }
}
