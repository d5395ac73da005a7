//! The fixtures of tests/scene.rs: a scratch folder, scene and mesh files, normalisation checks.

use super::*;

pub(super) fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

pub(super) fn shipped(name: &str) -> Scene {
    let p = assets().join("scenes").join(name);
    Scene::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// A scratch folder under the system temp dir, removed on drop.
pub(super) struct TempDir(pub(super) PathBuf);

impl TempDir {
    pub(super) fn new(name: &str) -> TempDir {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let p = std::env::temp_dir().join(format!(
            "deeplight-scene-test-{}-{}-{name}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
    pub(super) fn path(&self) -> &Path {
        &self.0
    }
    pub(super) fn write(&self, rel: &str, data: impl AsRef<[u8]>) -> PathBuf {
        let p = self.0.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, data).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub(super) const REST: &str = r#"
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

pub(super) fn scene_with_object(object: &str) -> String {
    format!("ao_radius = 0.1\n[object]\n{object}\nalbedo = [0.8, 0.7, 0.6]\n{REST}")
}

/// Parses the scene `dir`/x.toml would hold with the `[object]` lines
/// `object` (the file itself need not exist).
pub(super) fn load_with_object(dir: &TempDir, object: &str) -> Result<Scene, SceneError> {
    Scene::from_toml_str(&scene_with_object(object), &dir.path().join("x.toml"))
}

/// The scene of the mesh `file` with the text `obj` (in a scratch folder:
/// the scene holds all it loaded).
pub(super) fn mesh_scene(file: &str, obj: &str) -> Scene {
    let dir = TempDir::new(file);
    dir.write(file, obj);
    load_with_object(&dir, &format!("mesh = \"{file}\"")).unwrap()
}

pub(super) const TETRA: &str =
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

pub(super) fn bbox(p: &[Vec3]) -> (Vec3, Vec3) {
    animation::aabb(p).unwrap()
}

pub(super) fn assert_normalised(p: &[Vec3], what: &str) {
    let (lo, hi) = bbox(p);
    let ext = hi - lo;
    assert!(
        (ext.max_element() - 1.0).abs() < 1e-5,
        "{what}: largest side {ext}"
    );
    assert!(lo.y.abs() < 1e-6, "{what}: min y {}", lo.y);
    let c = (lo + hi) * 0.5;
    assert!(c.x.abs() < 1e-6 && c.z.abs() < 1e-6, "{what}: centre {c}");
}

pub(super) fn err_of(r: Result<Scene, SceneError>) -> String {
    let e = r.expect_err("expected an error").to_string();
    assert!(!e.contains('\n'), "error is not one line: {e:?}");
    e
}

pub(super) fn three_frame_animation(dir: &TempDir) -> Scene {
    for k in 0..3 {
        let dx = k as f32 * 0.5;
        let dy = if k == 1 { 0.25 } else { 0.0 };
        let text: String = TETRA
            .lines()
            .map(|l| {
                if let Some(r) = l.strip_prefix("v ") {
                    let c: Vec<f32> = r.split(' ').map(|x| x.parse().unwrap()).collect();
                    format!("v {} {} {}\n", c[0] + dx, c[1] + dy, c[2])
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
        dir.write(&format!("anim/frame_{k:03}.obj"), text);
    }
    load_with_object(dir, "animation = \"anim\"\nfps = 10").unwrap()
}

pub(super) fn assert_unit_normals(m: &TriMesh, what: &str) {
    assert_eq!(m.normals.len(), m.positions.len(), "{what}");
    for n in &m.normals {
        assert!(
            n.is_finite() && (n.length() - 1.0).abs() < 1e-5,
            "{what}: {n}"
        );
    }
}
