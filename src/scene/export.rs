//! Export of one frame's world-space geometry as an OBJ file.
//!
//! Format: a comment line, then `o object` with its `v` and `vn` lines and
//! `f a//a b//b c//c` faces, then `o ground` likewise. Indices are 1-based and
//! global (the ground's faces index after the object's vertices). Numbers are
//! written with 6 decimals (`{:.6}`). The file is written to a temporary file
//! in the same folder and renamed over the target, so readers never see a
//! partial file.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use super::error::SceneError;
use super::{FrameGeometry, TriMesh};

fn write_part(out: &mut String, name: &str, mesh: &TriMesh, base: usize) {
    let _ = writeln!(out, "o {name}");
    for p in &mesh.positions {
        let _ = writeln!(out, "v {:.6} {:.6} {:.6}", p.x, p.y, p.z);
    }
    for n in &mesh.normals {
        let _ = writeln!(out, "vn {:.6} {:.6} {:.6}", n.x, n.y, n.z);
    }
    for t in mesh.indices.chunks_exact(3) {
        let [a, b, c] = [
            t[0] as usize + base + 1,
            t[1] as usize + base + 1,
            t[2] as usize + base + 1,
        ];
        let _ = writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}");
    }
}

fn check(mesh: &TriMesh, name: &str, path: &Path) -> Result<(), SceneError> {
    let io = |m: String| SceneError::Io {
        path: path.to_path_buf(),
        message: m,
    };
    if mesh.normals.len() != mesh.positions.len() {
        return Err(io(format!(
            "cannot export: {name} has {} positions but {} normals",
            mesh.positions.len(),
            mesh.normals.len()
        )));
    }
    if let Some(&i) = mesh
        .indices
        .iter()
        .find(|&&i| i as usize >= mesh.positions.len())
    {
        return Err(io(format!("cannot export: {name} index {i} out of range")));
    }
    Ok(())
}

/// Write `geometry` as an OBJ with parts `object` and `ground` (atomically).
pub fn write_obj(geometry: &FrameGeometry, path: &Path) -> Result<(), SceneError> {
    check(&geometry.object, "object", path)?;
    check(&geometry.ground, "ground", path)?;
    let mut out = String::new();
    out.push_str("# deeplight scene export: world space, +Y up, 1-based global indices\n");
    write_part(&mut out, "object", &geometry.object, 0);
    write_part(
        &mut out,
        "ground",
        &geometry.ground,
        geometry.object.positions.len(),
    );

    let file_name = path
        .file_name()
        .and_then(|f| f.to_str())
        .ok_or_else(|| SceneError::Io {
            path: path.to_path_buf(),
            message: "export path has no file name".into(),
        })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let tmp = dir.join(format!(".{file_name}.{}.tmp", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(out.as_bytes())?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        let message = match e.kind() {
            std::io::ErrorKind::NotFound => {
                format!("cannot write: folder {} does not exist", dir.display())
            }
            _ => format!("cannot write: {}", super::error::one_line(e.to_string())),
        };
        return Err(SceneError::Io {
            path: path.to_path_buf(),
            message,
        });
    }
    Ok(())
}
