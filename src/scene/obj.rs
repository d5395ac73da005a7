//! OBJ loading: a validating pre-pass over the text, then `tobj`.
//!
//! The pre-pass checks every `v` and `f` line (line numbers in errors):
//! the file must be UTF-8 text without NUL bytes, every vertex needs three
//! finite numbers, every face at least three vertex references that resolve
//! (1-based or negative/relative) to a vertex defined so far. It then hands
//! `tobj` a clean text that holds only `v x y z` and `f a b c ...` lines
//! (position indices only: texture and normal references, groups, objects and
//! materials are dropped), so that
//!
//! * `tobj` never sees an index it could mis-handle (its texcoord/normal
//!   bounds checks can overflow in debug builds on an index of 0),
//! * all groups/objects of the file share vertices and are merged into one
//!   mesh, and vertex normals are smooth across group and UV seams.
//!
//! As a last resort the `tobj` call runs under `catch_unwind`, so a panic in
//! the parser becomes an error naming the file rather than a crash.

use std::io::Cursor;
use std::path::Path;

use glam::Vec3;

use super::error::SceneError;

/// A triangle mesh as read from one OBJ file (file units, not normalised).
#[derive(Clone, Debug, PartialEq)]
pub struct ObjMesh {
    /// Vertex positions, in order of first use by a face (unused vertices dropped).
    pub positions: Vec<Vec3>,
    /// Triangle list (three indices per triangle) into `positions`.
    pub indices: Vec<u32>,
    /// The number of `v` lines in the file (used to compare keyframes).
    pub file_vertex_count: usize,
}

/// Read and validate an OBJ file. Errors name the file and, where possible, the line.
pub fn load_obj(path: &Path) -> Result<ObjMesh, SceneError> {
    let bytes = std::fs::read(path).map_err(|e| SceneError::io(path, &e))?;
    parse_obj(&bytes, path)
}

/// Parse OBJ data held in memory; `path` is used in error messages only.
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<ObjMesh, SceneError> {
    let clean = prepass(bytes, path)?;
    let opts = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let result = std::panic::catch_unwind(|| {
        let mut reader = Cursor::new(clean.text.as_bytes());
        tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
    });
    let models = match result {
        Ok(Ok((models, _materials))) => models,
        Ok(Err(e)) => return Err(SceneError::obj(path, None, format!("malformed OBJ: {e}"))),
        Err(_) => {
            return Err(SceneError::obj(
                path,
                None,
                "malformed OBJ: the OBJ parser panicked on this file",
            ))
        }
    };

    let mut positions: Vec<Vec3> = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    for model in &models {
        let mesh = &model.mesh;
        let base = positions.len();
        if mesh.positions.len() % 3 != 0 || mesh.indices.len() % 3 != 0 {
            return Err(SceneError::obj(
                path,
                None,
                "malformed OBJ: incomplete vertex or triangle",
            ));
        }
        positions.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        let count = mesh.positions.len() / 3;
        for &i in &mesh.indices {
            if i as usize >= count {
                return Err(SceneError::obj(
                    path,
                    None,
                    "face vertex index out of range",
                ));
            }
            let global = base + i as usize;
            let global = u32::try_from(global)
                .map_err(|_| SceneError::obj(path, None, "too many vertices (more than 2^32)"))?;
            indices.push(global);
        }
    }
    if indices.is_empty() {
        return Err(SceneError::obj(
            path,
            None,
            "empty mesh: no triangles (the file needs 'f' lines with at least 3 vertices)",
        ));
    }
    if let Some(p) = positions.iter().find(|p| !p.is_finite()) {
        return Err(SceneError::obj(
            path,
            None,
            format!("non-finite vertex position {p}"),
        ));
    }
    Ok(ObjMesh {
        positions,
        indices,
        file_vertex_count: clean.vertex_count,
    })
}

struct Clean {
    text: String,
    vertex_count: usize,
}

/// The remaining `words` of `line` when there are at least 3 (a vertex's
/// coordinates, a face's vertices); else the message "{needs}, found N: 'line'".
fn three_or_more<'a>(
    words: std::str::SplitWhitespace<'a>,
    needs: &str,
    line: &str,
) -> Result<Vec<&'a str>, String> {
    let words: Vec<&str> = words.collect();
    if words.len() < 3 {
        return Err(format!("{needs}, found {}: '{}'", words.len(), line.trim()));
    }
    Ok(words)
}

fn prepass(bytes: &[u8], path: &Path) -> Result<Clean, SceneError> {
    let line_of = |offset: usize| bytes[..offset].iter().filter(|&&b| b == b'\n').count() + 1;
    if let Some(nul) = bytes.iter().position(|&b| b == 0) {
        return Err(SceneError::obj(
            path,
            Some(line_of(nul)),
            "not a text OBJ file (binary data: NUL byte)",
        ));
    }
    let text = match std::str::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            return Err(SceneError::obj(
                path,
                Some(line_of(e.valid_up_to())),
                "not a text OBJ file (invalid UTF-8)",
            ))
        }
    };

    let mut out = String::with_capacity(text.len());
    let (mut nv, mut nvt, mut nvn, mut nf) = (0usize, 0usize, 0usize, 0usize);
    for (k, line) in text.lines().enumerate() {
        let lineno = k + 1;
        let err = |m: String| SceneError::obj(path, Some(lineno), m);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let coords =
                    three_or_more(words, "vertex needs 3 coordinates", line).map_err(err)?;
                for c in &coords[..3] {
                    match c.parse::<f32>() {
                        Ok(x) if x.is_finite() => {}
                        Ok(_) => {
                            return Err(err(format!(
                                "non-finite vertex coordinate '{c}' (NaN/Inf or beyond f32 range)"
                            )))
                        }
                        Err(_) => {
                            return Err(err(format!("vertex coordinate '{c}' is not a number")))
                        }
                    }
                }
                out.push_str("v ");
                out.push_str(&coords[..3].join(" "));
                out.push('\n');
                nv += 1;
            }
            Some("vt") => nvt += 1,
            Some("vn") => nvn += 1,
            Some("f") => {
                let refs =
                    three_or_more(words, "face needs at least 3 vertices", line).map_err(err)?;
                out.push('f');
                for r in &refs {
                    let parts: Vec<&str> = r.split('/').collect();
                    if parts.len() > 3 || parts[0].is_empty() {
                        return Err(err(format!("malformed face vertex '{r}'")));
                    }
                    let counts = [(nv, "vertex"), (nvt, "texture coordinate"), (nvn, "normal")];
                    for (slot, part) in parts.iter().enumerate() {
                        if part.is_empty() {
                            continue;
                        }
                        let (count, what) = counts[slot];
                        if slot > 0 && count == 0 {
                            // Like tobj: texture/normal references are ignored
                            // when the file defines none (we ignore them anyway).
                            continue;
                        }
                        let x: i64 = part
                            .parse()
                            .map_err(|_| err(format!("malformed face vertex '{r}'")))?;
                        let ok = if x > 0 {
                            (x as u64) <= count as u64
                        } else {
                            x < 0 && x.unsigned_abs() <= count as u64
                        };
                        if !ok {
                            return Err(err(format!(
                                "face {what} index {x} out of range ({count} defined before this line; OBJ indices start at 1)"
                            )));
                        }
                    }
                    out.push(' ');
                    out.push_str(parts[0]);
                }
                out.push('\n');
                nf += 1;
            }
            _ => {}
        }
    }
    if nf == 0 {
        return Err(SceneError::obj(
            path,
            None,
            format!("empty mesh: no faces ({nv} vertices, 0 'f' lines)"),
        ));
    }
    Ok(Clean {
        text: out,
        vertex_count: nv,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<ObjMesh, SceneError> {
        parse_obj(s.as_bytes(), Path::new("t.obj"))
    }

    #[test]
    fn quad_is_triangulated_and_groups_share_vertices() {
        let m = parse("o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\ng b\nvt 0 0\nvn 0 0 1\nf 1/1/1 3 -1 2//1\n")
            .unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.indices.len(), 12);
        assert_eq!(m.file_vertex_count, 4);
        // texture/normal references to nothing are ignored when the file has none
        assert!(parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/1 2/2/2 3/3/3\n").is_ok());
    }

    #[test]
    fn zero_and_negative_out_of_range_indices_are_errors() {
        for f in [
            "f 0 1 2",
            "f 1 2 4",
            "f -4 1 2",
            "f 1/0 2 3",
            "f 1//9 2 3",
            "f 1/2/3/4 2 3",
        ] {
            let text = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n{f}\n");
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.starts_with("t.obj:6: "), "{f}: {e}");
        }
    }

    #[test]
    fn texcoord_index_zero_does_not_panic() {
        // tobj itself would compute 0usize.wrapping_sub(1) * 2 here.
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/0 2/1 3/1\n").unwrap_err();
        assert!(e.to_string().contains("texture coordinate index 0"), "{e}");
    }

    #[test]
    fn non_finite_names_line() {
        for bad in ["nan", "inf", "-inf", "1e40"] {
            let text = format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nf 1 2 3\n");
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.starts_with("t.obj:2: non-finite"), "{e}");
        }
    }

    #[test]
    fn garbage_is_an_error() {
        let e = parse_obj(&[0xff, 0xfe, 0x00, 0x13, 0x37], Path::new("g.obj")).unwrap_err();
        assert!(
            e.to_string().starts_with("g.obj:1: not a text OBJ file"),
            "{e}"
        );
        let e = parse("v 1 2\n").unwrap_err();
        assert!(e.to_string().starts_with("t.obj:1: vertex needs 3"), "{e}");
        let e = parse("").unwrap_err();
        assert!(e.to_string().contains("empty mesh"), "{e}");
    }
}
