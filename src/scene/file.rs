//! The scene file (TOML): deserialisation, validation and error positions.
//!
//! See `docs/scene-format.md` for the format. Every table rejects unknown
//! keys; every number is checked (finite, in range). Errors carry the file
//! and, where the TOML parser or a value span gives one, `line:column`.

use std::ops::Range;
use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Deserialize;
use toml::Spanned;

use super::error::{one_line, SceneError};
use super::{Camera, Ground, Material, Medium};

/// Default `ao_radius` (world units).
pub const DEFAULT_AO_RADIUS: f32 = 0.1;
/// Default keyframes per second.
pub const DEFAULT_FPS: f32 = 24.0;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    ao_radius: Option<Spanned<f32>>,
    object: Spanned<ObjectFile>,
    ground: Spanned<GroundFile>,
    light: Spanned<LightFile>,
    camera: Spanned<CameraFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    mesh: Option<Spanned<String>>,
    animation: Option<Spanned<String>>,
    fps: Option<Spanned<f32>>,
    albedo: Spanned<[f32; 3]>,
    medium: Option<Spanned<MediumFile>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MediumFile {
    sigma_a: Spanned<[f32; 3]>,
    sigma_s: Spanned<[f32; 3]>,
    ior: Spanned<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GroundFile {
    size: Spanned<f32>,
    albedo: Spanned<[f32; 3]>,
}

// Internally tagged: spans of the fields are not available (serde buffers the
// table), so light errors point at the [light] table.
#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum LightFile {
    Point {
        position: [f32; 3],
        intensity: [f32; 3],
    },
    Envmap {
        path: String,
        scale: Option<f32>,
        rotation_deg: Option<f32>,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    position: Spanned<[f32; 3]>,
    target: Spanned<[f32; 3]>,
    fov_y_deg: Spanned<f32>,
}

/// Where the object's geometry comes from (paths resolved against the scene folder).
#[derive(Clone, Debug, PartialEq)]
pub enum ObjectSource {
    /// `object.mesh`: one OBJ file.
    Mesh(PathBuf),
    /// `object.animation`: a folder of `frame_NNN.obj` keyframes.
    Animation(PathBuf),
}

/// The light as written in the file (env map not yet loaded).
#[derive(Clone, Debug, PartialEq)]
pub enum LightDesc {
    Point {
        position: Vec3,
        intensity: Vec3,
    },
    EnvMap {
        path: PathBuf,
        scale: f32,
        rotation_deg: f32,
    },
}

/// A validated scene file, before any referenced file is read.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneDesc {
    pub ao_radius: f32,
    pub object: ObjectSource,
    pub fps: f32,
    pub material: Material,
    pub ground: Ground,
    pub light: LightDesc,
    pub camera: Camera,
}

/// 1-based (line, column in characters) of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let col = text[line_start..offset].chars().count() + 1;
    (line, col)
}

struct Ctx<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, span: Option<Range<usize>>, message: impl AsRef<str>) -> SceneError {
        SceneError::Scene {
            path: self.path.to_path_buf(),
            pos: span.map(|s| line_col(self.text, s.start)),
            message: one_line(message),
        }
    }

    fn line_of(&self, offset: usize) -> &str {
        let offset = offset.min(self.text.len());
        let start = self.text[..offset].rfind('\n').map_or(0, |i| i + 1);
        let end = self.text[offset..]
            .find('\n')
            .map_or(self.text.len(), |i| offset + i);
        &self.text[start..end]
    }

    /// The table whose contents contain `offset`: the last `[header]` at or
    /// before its line ("" for the top level).
    fn table_at(&self, offset: usize) -> String {
        let offset = offset.min(self.text.len());
        let line_end = self.text[offset..]
            .find('\n')
            .map_or(self.text.len(), |i| offset + i);
        let mut table = String::new();
        for line in self.text[..line_end].lines() {
            if let Some(name) = header_name(line) {
                table = name;
            }
        }
        table
    }

    /// Turn a TOML/serde error into one line with the table and key named.
    fn toml_error(&self, e: &toml::de::Error) -> SceneError {
        let msg = one_line(e.message());
        let span = e.span();
        let Some(span) = span else {
            return self.err(None, msg);
        };
        let spanned = self.text.get(span.clone()).unwrap_or("");
        let line = self.line_of(span.start);
        // A broken header (`[ground`) is a header line too: the table before
        // it is not what the error is about.
        let on_header = header_name(line).is_some() || line.trim_start().starts_with('[');
        // The table the error is about.
        let mut table = self.table_at(span.start);
        if on_header && !spanned.trim_start().starts_with('[') {
            // The span is a key inside a header, e.g. `extra` in `[extra]`:
            // the key belongs to the parent table.
            table = match table.rfind('.') {
                Some(i) => table[..i].to_string(),
                None => String::new(),
            };
        }
        let where_ = |t: &str| {
            if t.is_empty() {
                "at the top level".to_string()
            } else {
                format!("in [{t}]")
            }
        };
        let ticks = backticked(&msg);
        let message = if let Some(rest) = msg.strip_prefix("unknown field `") {
            let name = rest.split('`').next().unwrap_or("");
            let expected: Vec<&str> = ticks.iter().skip(1).map(String::as_str).collect();
            if expected.is_empty() {
                format!("unknown key '{name}' {} (it takes no keys)", where_(&table))
            } else {
                format!(
                    "unknown key '{name}' {} (expected one of: {})",
                    where_(&table),
                    expected.join(", ")
                )
            }
        } else if let Some(rest) = msg.strip_prefix("missing field `") {
            let name = rest.split('`').next().unwrap_or("");
            if table.is_empty() && ["object", "ground", "light", "camera"].contains(&name) {
                format!("missing table [{name}]")
            } else {
                format!("missing key '{name}' {}", where_(&table))
            }
        } else if msg.starts_with("unknown variant `") {
            let name = ticks.first().map(String::as_str).unwrap_or("");
            let expected: Vec<&str> = ticks.iter().skip(1).map(String::as_str).collect();
            let key = key_on_line(line, span.start - line_start(self.text, span.start));
            let full = join_key(&table, key.unwrap_or("kind"));
            format!(
                "unknown value '{name}' for {full} (expected one of: {})",
                expected.join(", ")
            )
        } else {
            match key_on_line(line, span.start - line_start(self.text, span.start)) {
                Some(key) if !on_header => format!("{}: {msg}", join_key(&table, key)),
                _ if !table.is_empty() => format!("[{table}]: {msg}"),
                _ => msg,
            }
        };
        self.err(Some(span), message)
    }
}

fn line_start(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .rfind('\n')
        .map_or(0, |i| i + 1)
}

fn join_key(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

/// `name` of a `[name]` or `[[name]]` header line.
fn header_name(line: &str) -> Option<String> {
    let l = line.trim();
    let l = l.split('#').next().unwrap_or("").trim();
    if !l.starts_with('[') || !l.ends_with(']') {
        return None;
    }
    let inner = l.trim_start_matches('[').trim_end_matches(']').trim();
    let parts: Vec<String> = inner
        .split('.')
        .map(|p| p.trim().trim_matches('"').trim_matches('\'').to_string())
        .collect();
    Some(parts.join("."))
}

/// The key of a `key = value` line when `col` (byte offset in the line) is
/// at or after the `=`.
fn key_on_line(line: &str, col: usize) -> Option<&str> {
    let eq = line.find('=')?;
    if col < eq {
        return None;
    }
    let key = line[..eq].trim().trim_matches('"').trim_matches('\'');
    (!key.is_empty()).then_some(key)
}

fn backticked(msg: &str) -> Vec<String> {
    msg.split('`')
        .enumerate()
        .filter(|(i, _)| i % 2 == 1)
        .map(|(_, s)| s.to_string())
        .collect()
}

fn fmt3(v: [f32; 3]) -> String {
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}

/// Resolve a path from the file against the scene file's folder.
pub fn resolve(scene_path: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        return p.to_path_buf();
    }
    match scene_path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(p),
        _ => p.to_path_buf(),
    }
}

/// Parse and validate scene text. `path` is the scene file (for messages and
/// to resolve relative paths); nothing is read from disk.
pub fn parse_scene(text: &str, path: &Path) -> Result<SceneDesc, SceneError> {
    let cx = Ctx { text, path };
    let file: SceneFile = toml::from_str(text).map_err(|e| cx.toml_error(&e))?;

    let positive = |v: &Spanned<f32>, key: &str| -> Result<f32, SceneError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(cx.err(
                Some(v.span()),
                format!("{key} must be a finite number > 0 (got {x})"),
            ))
        }
    };
    let unit_rgb = |v: &Spanned<[f32; 3]>, key: &str| -> Result<Vec3, SceneError> {
        let a = *v.get_ref();
        if a.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
            Ok(Vec3::from_array(a))
        } else {
            Err(cx.err(
                Some(v.span()),
                format!(
                    "{key} must be 3 numbers in [0, 1] (linear RGB; got {})",
                    fmt3(a)
                ),
            ))
        }
    };
    let nonneg_rgb = |a: [f32; 3], span: Range<usize>, key: &str| -> Result<Vec3, SceneError> {
        if a.iter().all(|x| x.is_finite() && *x >= 0.0) {
            Ok(Vec3::from_array(a))
        } else {
            Err(cx.err(
                Some(span),
                format!("{key} must be 3 finite numbers >= 0 (got {})", fmt3(a)),
            ))
        }
    };
    let finite3 = |a: [f32; 3], span: Range<usize>, key: &str| -> Result<Vec3, SceneError> {
        if a.iter().all(|x| x.is_finite()) {
            Ok(Vec3::from_array(a))
        } else {
            Err(cx.err(
                Some(span),
                format!("{key} must be 3 finite numbers (got {})", fmt3(a)),
            ))
        }
    };

    let ao_radius = match &file.ao_radius {
        Some(v) => positive(v, "ao_radius")?,
        None => DEFAULT_AO_RADIUS,
    };

    // [object]
    let obj_span = file.object.span();
    let obj = file.object.into_inner();
    let source = match (&obj.mesh, &obj.animation) {
        (Some(_), Some(a)) => {
            return Err(cx.err(
                Some(a.span()),
                "[object] has both 'mesh' and 'animation': keep exactly one",
            ))
        }
        (None, None) => {
            return Err(cx.err(
                Some(obj_span),
                "[object] needs exactly one of 'mesh' (an OBJ file) or 'animation' (a folder of frame_NNN.obj keyframes)",
            ))
        }
        (Some(m), None) => {
            if m.get_ref().trim().is_empty() {
                return Err(cx.err(Some(m.span()), "object.mesh is empty: give the path of an OBJ file"));
            }
            ObjectSource::Mesh(resolve(path, m.get_ref()))
        }
        (None, Some(a)) => {
            if a.get_ref().trim().is_empty() {
                return Err(cx.err(
                    Some(a.span()),
                    "object.animation is empty: give the path of a folder of frame_NNN.obj files",
                ));
            }
            ObjectSource::Animation(resolve(path, a.get_ref()))
        }
    };
    let fps = match &obj.fps {
        Some(v) => positive(v, "object.fps")?,
        None => DEFAULT_FPS,
    };
    let albedo = unit_rgb(&obj.albedo, "object.albedo")?;
    let medium = match &obj.medium {
        None => None,
        Some(m) => {
            let m = m.get_ref();
            let sigma_a = nonneg_rgb(
                *m.sigma_a.get_ref(),
                m.sigma_a.span(),
                "object.medium.sigma_a",
            )?;
            let sigma_s = nonneg_rgb(
                *m.sigma_s.get_ref(),
                m.sigma_s.span(),
                "object.medium.sigma_s",
            )?;
            let ior = *m.ior.get_ref();
            if !(ior.is_finite() && (1.0..=3.0).contains(&ior)) {
                return Err(cx.err(
                    Some(m.ior.span()),
                    format!("object.medium.ior must be in [1, 3] (got {ior})"),
                ));
            }
            Some(Medium {
                sigma_a,
                sigma_s,
                ior,
            })
        }
    };

    // [ground]
    let ground = file.ground.get_ref();
    let ground = Ground {
        size: positive(&ground.size, "ground.size")?,
        albedo: unit_rgb(&ground.albedo, "ground.albedo")?,
    };

    // [light]
    let light_span = file.light.span();
    let light = match file.light.into_inner() {
        LightFile::Point {
            position,
            intensity,
        } => LightDesc::Point {
            position: finite3(position, light_span.clone(), "light.position")?,
            intensity: nonneg_rgb(
                intensity,
                light_span.clone(),
                "light.intensity (radiant intensity, W/sr)",
            )?,
        },
        LightFile::Envmap {
            path: p,
            scale,
            rotation_deg,
        } => {
            if p.trim().is_empty() {
                return Err(cx.err(
                    Some(light_span),
                    "light.path is empty: give a .exr or .hdr file",
                ));
            }
            let scale = scale.unwrap_or(1.0);
            if !(scale.is_finite() && scale >= 0.0) {
                return Err(cx.err(
                    Some(light_span),
                    format!("light.scale must be a finite number >= 0 (got {scale})"),
                ));
            }
            let rotation_deg = rotation_deg.unwrap_or(0.0);
            if !rotation_deg.is_finite() {
                return Err(cx.err(
                    Some(light_span),
                    format!("light.rotation_deg must be a finite number (got {rotation_deg})"),
                ));
            }
            LightDesc::EnvMap {
                path: resolve(path, &p),
                scale,
                rotation_deg,
            }
        }
    };

    // [camera]
    let cam = file.camera.get_ref();
    let position = finite3(
        *cam.position.get_ref(),
        cam.position.span(),
        "camera.position",
    )?;
    let target = finite3(*cam.target.get_ref(), cam.target.span(), "camera.target")?;
    let fov = *cam.fov_y_deg.get_ref();
    if !(fov.is_finite() && fov > 0.0 && fov < 180.0) {
        return Err(cx.err(
            Some(cam.fov_y_deg.span()),
            format!(
                "camera.fov_y_deg must be in (0, 180) degrees (vertical field of view; got {fov})"
            ),
        ));
    }
    let to_target = target - position;
    if to_target.length() <= 1e-6 * position.length().max(1.0) {
        return Err(cx.err(
            Some(cam.target.span()),
            "camera.target equals camera.position: the camera needs a direction to look in",
        ));
    }
    let dir = to_target.normalize();
    if dir.cross(Vec3::Y).length() < 1e-4 {
        return Err(cx.err(
            Some(cam.target.span()),
            "camera looks straight up or down (+Y is the up vector): move camera.target sideways a little",
        ));
    }

    Ok(SceneDesc {
        ao_radius,
        object: source,
        fps,
        material: Material { albedo, medium },
        ground,
        light,
        camera: Camera {
            position,
            target,
            fov_y_deg: fov,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"ao_radius = 0.1
[object]
mesh = "m.obj"
albedo = [0.8, 0.7, 0.6]
[object.medium]
sigma_a = [0.01, 0.02, 0.05]
sigma_s = [1, 1, 1]
ior = 1.3
[ground]
size = 4.0
albedo = [0.5, 0.5, 0.5]
[light]
kind = "point"
position = [1.0, 2.0, 1.0]
intensity = [10.0, 10.0, 10.0]
[camera]
position = [0.0, 0.6, 2.2]
target = [0.0, 0.4, 0.0]
fov_y_deg = 40.0
"#;

    fn err(text: &str) -> String {
        parse_scene(text, Path::new("s/x.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn good_file_parses_and_resolves_paths() {
        let d = parse_scene(GOOD, Path::new("s/x.toml")).unwrap();
        assert_eq!(d.object, ObjectSource::Mesh(PathBuf::from("s/m.obj")));
        assert_eq!(d.fps, DEFAULT_FPS);
        assert_eq!(d.material.medium.as_ref().unwrap().ior, 1.3);
    }

    #[test]
    fn messages_name_table_and_position() {
        let e = err(&GOOD.replace("albedo = [0.8", "albdo = [0.8"));
        assert_eq!(
            e,
            "s/x.toml:4:1: unknown key 'albdo' in [object] (expected one of: mesh, animation, fps, albedo, medium)"
        );
        let e = err(&GOOD.replace("ao_radius", "ao_radiu"));
        assert!(
            e.starts_with("s/x.toml:1:1: unknown key 'ao_radiu' at the top level"),
            "{e}"
        );
        let e = err(&GOOD.replace("[ground]", "[grund]"));
        assert!(
            e.starts_with("s/x.toml:9:2: unknown key 'grund' at the top level"),
            "{e}"
        );
        let e = err(&GOOD.replace("kind = \"point\"", "kind = \"point\"\npath = \"a.exr\""));
        assert!(
            e.contains("unknown key 'path' in [light] (expected one of: position, intensity)"),
            "{e}"
        );
        let e = err(&GOOD.replace("kind = \"point\"", "kind = \"spot\""));
        assert!(
            e.contains("unknown value 'spot' for light.kind (expected one of: point, envmap)"),
            "{e}"
        );
        let e = err(&GOOD.replace("size = 4.0", "size = \"big\""));
        assert!(
            e.starts_with("s/x.toml:10:8: ground.size: invalid type"),
            "{e}"
        );
        let e = err(&GOOD.replace("size = 4.0\n", ""));
        assert!(e.contains("missing key 'size' in [ground]"), "{e}");
        let e = err(&GOOD.replace("fov_y_deg = 40.0", "fov_y_deg = 180"));
        assert!(
            e.starts_with("s/x.toml:19:13: camera.fov_y_deg must be in (0, 180)"),
            "{e}"
        );
        let e = err(&GOOD.replace("ior = 1.3", "ior = nan"));
        assert!(e.contains("object.medium.ior must be in [1, 3]"), "{e}");
        let e = err(&GOOD.replace("target = [0.0, 0.4, 0.0]", "target = [0.0, 3.0, 2.2]"));
        assert!(e.contains("straight up or down"), "{e}");
        let e = err(&GOOD.replace("intensity = [10.0", "intensity = [-1.0"));
        assert!(e.starts_with("s/x.toml:12:1: light.intensity"), "{e}");
    }

    #[test]
    fn line_col_counts_characters() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("é\nx", 3), (2, 1));
    }
}
