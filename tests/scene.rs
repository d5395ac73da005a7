//! Integration tests of the scene module: shipped assets, normalisation,
//! animation, normals, camera, env maps, bad input and OBJ export.

mod common;

use std::path::{Path, PathBuf};

use deeplight::scene::{
    animation, obj, write_obj, Camera, EnvMap, FrameGeometry, Light, Scene, SceneError, TriMesh,
};
use glam::{Vec3, Vec4Swizzles};

#[path = "scene/helpers.rs"]
mod helpers;
use helpers::*;

// ---------------------------------------------------------------- shipped assets

#[test]
fn shipped_scenes_load() {
    let d = shipped("default.toml");
    assert_eq!(d.object_name, "horse-gallop");
    assert_eq!(d.frame_count(), 14);
    assert_eq!(d.fps, 24.0);
    assert!((d.duration() - 14.0 / 24.0).abs() < 1e-6);
    assert_eq!(d.ao_radius, 0.1);
    assert!(matches!(d.light, Light::Point { .. }));
    assert!(d.material.medium.is_none());

    let sss = shipped("sss.toml");
    assert_eq!(sss.object_name, "horse-gallop");
    assert!(matches!(sss.light, Light::Point { .. }));
    assert_eq!(sss.material.medium.map(|m| m.ior), Some(1.3));

    let s = shipped("static.toml");
    assert_eq!(s.frame_count(), 1);
    assert_eq!(s.object_name, "trex");
    assert!(s.indices.len() / 3 > 500);

    let e = shipped("envmap.toml");
    assert_eq!(e.object_name, "fox-walk");
    assert_eq!(e.frame_count(), 25);
    assert!(e.material.medium.is_some());
    match &e.light {
        Light::EnvMap {
            map, path, scale, ..
        } => {
            assert_eq!((map.width, map.height), (1024, 512));
            assert!(path.ends_with("studio.exr"));
            assert_eq!(*scale, 1.0);
        }
        other => panic!("expected an env map light, got {other:?}"),
    }
    for s in [&d, &s, &e] {
        assert_eq!(s.ao_radius, 0.1);
        assert!(s.keyframes.iter().all(|k| k.len() == s.keyframes[0].len()));
        assert!(s
            .indices
            .iter()
            .all(|&i| (i as usize) < s.keyframes[0].len()));
    }
}

#[test]
fn default_path_points_at_the_shipped_default_scene() {
    let p = Scene::default_path();
    assert!(p.ends_with("scenes/default.toml"), "{}", p.display());
    if std::env::var_os("DEEPLIGHT_ASSETS").is_none() {
        assert_eq!(p, assets().join("scenes").join("default.toml"));
        Scene::load(&p).unwrap();
    }
}

/// The point light of the default scene casts the horse's shadow onto the
/// ground inside the camera's view, not hidden behind the horse.
#[test]
fn default_scene_shadow_is_in_view() {
    let s = shipped("default.toml");
    let Light::Point {
        position: light, ..
    } = s.light
    else {
        panic!("default scene needs a point light")
    };
    let (w, h) = (640u32, 480u32);
    let vp = s.camera.proj(w as f32 / h as f32, 0.01, 100.0) * s.camera.view();
    let to_px = |p: Vec3| {
        let c = vp * p.extend(1.0);
        let n = c.xyz() / c.w;
        (
            (n.x + 1.0) * 0.5 * w as f32,
            (n.y + 1.0) * 0.5 * h as f32,
            c.w,
        )
    };
    let geo = s.geometry_at(0.0);
    let mut in_view = 0;
    let mut object_px = (f32::MAX, f32::MIN); // object's column range
    for p in &geo.object.positions {
        let (x, _, _) = to_px(*p);
        object_px = (object_px.0.min(x), object_px.1.max(x));
    }
    let mut shadow_rows = (f32::MAX, f32::MIN);
    for p in &geo.object.positions {
        assert!(light.y > p.y);
        // where the ray from the light through p meets y = 0
        let t = light.y / (light.y - p.y);
        let g = light + (*p - light) * t;
        assert!(
            g.x.abs() < 2.0 && g.z.abs() < 2.0,
            "shadow leaves the ground: {g}"
        );
        let (x, y, wc) = to_px(g);
        if wc > 0.0 && (0.0..w as f32).contains(&x) && (0.0..h as f32).contains(&y) {
            in_view += 1;
            shadow_rows = (shadow_rows.0.min(y), shadow_rows.1.max(y));
        }
    }
    let n = geo.object.positions.len();
    assert!(
        in_view * 10 >= n * 9,
        "only {in_view} of {n} shadow points in view"
    );
    // The object itself is in view too.
    assert!(object_px.0 > 0.0 && object_px.1 < w as f32, "{object_px:?}");
    // And the shadow spans a visible band of the image.
    assert!(shadow_rows.1 - shadow_rows.0 > 20.0, "{shadow_rows:?}");
}

// ---------------------------------------------------------------- normalisation

#[test]
fn shipped_animal_is_normalised_by_its_first_keyframe() {
    let s = shipped("default.toml");
    assert_normalised(&s.keyframes[0], "horse frame 0");
    let (scale, t) = s.normalisation;
    let folder = assets().join("animals/horse-gallop");
    for k in [0usize, 5, 7, 13] {
        let raw = obj::load_obj(&folder.join(format!("frame_{k:03}.obj"))).unwrap();
        assert_eq!(raw.positions.len(), s.keyframes[k].len());
        for (a, b) in raw.positions.iter().zip(&s.keyframes[k]) {
            assert!((*a * scale + t - *b).length() < 1e-6);
        }
    }
    // Frame 7 rises higher than frame 0: it is not re-normalised.
    let (lo7, hi7) = bbox(&s.keyframes[7]);
    let (_, hi0) = bbox(&s.keyframes[0]);
    assert!(hi7.y > hi0.y + 0.01 && lo7.y < 0.0, "{lo7} {hi7} vs {hi0}");
}

#[test]
fn fixture_mesh_with_known_extents() {
    // box corners (1,2,3)..(3,6,4): largest side 4 (y)
    let s = mesh_scene(
        "m.obj",
        "v 1 2 3\nv 3 2 3\nv 3 6 3\nv 1 6 4\nv 2 4 3.5\nf 1 2 3\nf 1 3 4\nf 2 5 4\n",
    );
    let (scale, t) = s.normalisation;
    assert_eq!(scale, 0.25);
    assert_eq!(t, Vec3::new(-0.5, -0.5, -0.875));
    assert_normalised(&s.keyframes[0], "fixture");
    let (lo, hi) = bbox(&s.keyframes[0]);
    assert!((lo - Vec3::new(-0.25, 0.0, -0.125)).length() < 1e-6, "{lo}");
    assert!((hi - Vec3::new(0.25, 1.0, 0.125)).length() < 1e-6, "{hi}");
    assert_eq!(s.object_name, "m");
    // bounds cover the ground square and the object
    let (blo, bhi) = s.bounds_at(0.0);
    assert_eq!(blo, Vec3::new(-2.0, 0.0, -2.0));
    assert_eq!(bhi, Vec3::new(2.0, 1.0, 2.0));
}

// ---------------------------------------------------------------- animation

#[test]
fn keyframe_interpolation_exact_midpoint_and_loop() {
    let dir = TempDir::new("interp");
    let s = three_frame_animation(&dir);
    assert_eq!(s.frame_count(), 3);
    assert_eq!(s.object_name, "anim");
    assert!((s.duration() - 0.3).abs() < 1e-6);
    for k in 0..9 {
        let t = s.time_of_frame(k);
        assert_eq!(
            s.geometry_at(t).object.positions,
            s.keyframes[k % 3],
            "frame {k}"
        );
    }
    let mid = |a: &[Vec3], b: &[Vec3]| -> Vec<Vec3> {
        a.iter().zip(b).map(|(x, y)| (*x + *y) * 0.5).collect()
    };
    let close = |a: &[Vec3], b: &[Vec3]| a.iter().zip(b).all(|(x, y)| (*x - *y).length() < 1e-5);
    let k = &s.keyframes;
    assert!(close(
        &s.geometry_at(0.05).object.positions,
        &mid(&k[0], &k[1])
    ));
    assert!(close(
        &s.geometry_at(0.15).object.positions,
        &mid(&k[1], &k[2])
    ));
    // looping: between the last keyframe and the first
    assert!(close(
        &s.geometry_at(0.25).object.positions,
        &mid(&k[2], &k[0])
    ));
    assert!(close(
        &s.geometry_at(0.25 + 3.0 * 0.3).object.positions,
        &mid(&k[2], &k[0])
    ));
    assert_eq!(s.geometry_at(0.3).object.positions, k[0]);
    // normals are recomputed from the interpolated positions: still unit
    let g = s.geometry_at(0.123);
    assert!(g
        .object
        .normals
        .iter()
        .all(|n| (n.length() - 1.0).abs() < 1e-5));
    // the same normalisation for every frame: frame 2 is shifted by 2 * 0.5 * scale in x
    let (scale, _) = s.normalisation;
    assert!(((k[2][0].x - k[0][0].x) - 1.0 * scale).abs() < 1e-6);
}

#[test]
fn shipped_animation_hits_keyframes_exactly() {
    let s = shipped("default.toml");
    let n = s.frame_count();
    for k in 0..2 * n + 1 {
        let g = s.geometry_at(s.time_of_frame(k));
        assert_eq!(g.object.positions, s.keyframes[k % n], "frame {k}");
    }
}

// ---------------------------------------------------------------- normals

#[test]
fn normals_are_unit_and_finite() {
    let s = shipped("default.toml");
    for t in [0.0, 0.1, 0.37] {
        let g = s.geometry_at(t);
        assert_unit_normals(&g.object, "horse");
        assert_unit_normals(&g.ground, "ground");
        assert!(g.ground.normals.iter().all(|n| *n == Vec3::Y));
    }
    // outward normals of a closed mesh: the apex of the tetrahedron points away from its centre
    let t = mesh_scene("t.obj", TETRA);
    let g = t.geometry_at(0.0);
    let c: Vec3 =
        g.object.positions.iter().copied().sum::<Vec3>() / g.object.positions.len() as f32;
    for (p, n) in g.object.positions.iter().zip(&g.object.normals) {
        assert!((*p - c).dot(*n) > 0.0, "inward normal at {p}");
    }
}

#[test]
fn degenerate_triangles_give_no_nan() {
    // a zero-area triangle (collinear), one with a repeated vertex, and a
    // vertex used only by degenerate triangles
    let s = mesh_scene(
        "d.obj",
        "v 0 0 0\nv 1 0 0\nv 0 0 -1\nv 2 0 0\nv 0.5 1 0\nf 1 2 3\nf 1 2 4\nf 1 1 5\nf 4 4 4\n",
    );
    let g = s.geometry_at(0.0);
    assert_unit_normals(&g.object, "degenerate");
    let normals = animation::vertex_normals(&[Vec3::ZERO; 3], &[0, 1, 2]);
    assert_eq!(normals, vec![Vec3::Y; 3]);
}

// ---------------------------------------------------------------- camera

#[test]
fn primary_ray_agrees_with_view_proj() {
    let cams = [
        Camera {
            position: Vec3::new(0.0, 0.6, 2.2),
            target: Vec3::new(0.0, 0.4, 0.0),
            fov_y_deg: 40.0,
        },
        Camera {
            position: Vec3::new(2.0, 0.8, -1.3),
            target: Vec3::new(0.1, 0.3, 0.2),
            fov_y_deg: 75.0,
        },
        Camera {
            position: Vec3::new(-0.3, 3.0, 0.2),
            target: Vec3::new(0.0, 0.0, 0.0),
            fov_y_deg: 10.0,
        },
    ];
    for cam in cams {
        for (w, h) in [(64u32, 48u32), (33, 97), (1, 1)] {
            let vp = cam.proj(w as f32 / h as f32, 0.05, 50.0) * cam.view();
            for (px, py) in [
                (0, 0),
                (w - 1, 0),
                (0, h - 1),
                (w - 1, h - 1),
                (w / 2, h / 3),
            ] {
                let (o, d) = cam.primary_ray(px, py, w, h);
                assert_eq!(o, cam.position);
                assert!((d.length() - 1.0).abs() < 1e-5);
                let c = vp * (o + d).extend(1.0);
                let ndc = c.xyz() / c.w;
                let x = (ndc.x + 1.0) * 0.5 * w as f32;
                let y = (ndc.y + 1.0) * 0.5 * h as f32;
                assert!(
                    (x - (px as f32 + 0.5)).abs() < 2e-3 && (y - (py as f32 + 0.5)).abs() < 2e-3,
                    "{cam:?} {w}x{h} pixel ({px},{py}) -> ({x},{y})"
                );
                assert!((0.0..=1.0).contains(&ndc.z), "depth {}", ndc.z);
            }
        }
        // world +Y is up in the image: a point above the target lands on an earlier row
        let vp = cam.proj(1.0, 0.05, 50.0) * cam.view();
        let row = |p: Vec3| {
            let c = vp * p.extend(1.0);
            c.y / c.w
        };
        let (_, right, up) = cam.basis();
        assert!(row(cam.target + up * 0.01) < row(cam.target));
        let col = |p: Vec3| {
            let c = vp * p.extend(1.0);
            c.x / c.w
        };
        assert!(col(cam.target + right * 0.01) > col(cam.target));
    }
}

// ---------------------------------------------------------------- env maps

#[test]
fn studio_exr_loads() {
    let m = EnvMap::load(&assets().join("envmaps/studio.exr")).unwrap();
    assert_eq!((m.width, m.height), (1024, 512));
    assert_eq!(m.texels.len(), 1024 * 512);
    assert!(m
        .texels
        .iter()
        .all(|t| t.is_finite() && t.min_element() >= 0.0));
    let mean = m.mean_radiance();
    assert!(mean.min_element() > 0.0, "{mean}");
}

#[test]
fn shared_hdr_loads_if_present() {
    let p = Path::new("/work/shared/assets/envmaps/blouberg_sunrise_2_1k.hdr");
    if !p.is_file() {
        eprintln!("skipped: {} not present", p.display());
        return;
    }
    let m = EnvMap::load(p).unwrap();
    assert_eq!((m.width, m.height), (1024, 512));
    assert!(m
        .texels
        .iter()
        .all(|t| t.is_finite() && t.min_element() >= 0.0));
    assert!(m.mean_radiance().max_element() > 0.0);
}

#[test]
fn corrupt_env_maps_are_errors_naming_the_file() {
    let dir = TempDir::new("envmaps");
    let good = std::fs::read(assets().join("envmaps/studio.exr")).unwrap();
    let cases = [
        ("truncated.exr", good[..good.len() / 3].to_vec()),
        ("garbage.exr", b"this is not an exr file at all".to_vec()),
        (
            "garbage.hdr",
            b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 5 +X 5\n\x01\x02".to_vec(),
        ),
        ("empty.hdr", Vec::new()),
        ("picture.png", b"\x89PNG\r\n".to_vec()),
    ];
    for (name, bytes) in cases {
        let p = dir.write(name, bytes);
        let e = EnvMap::load(&p).expect_err(name).to_string();
        assert!(
            e.starts_with(&p.display().to_string()) && !e.contains('\n'),
            "{e}"
        );
    }
    let e = EnvMap::load(&dir.path().join("missing.exr"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.exr") && e.contains("not found"), "{e}");
}

#[test]
fn env_map_lookup_convention() {
    // 4 x 2 map with distinct texels: value = (column, row, 1)
    let texels = (0..2)
        .flat_map(|j| (0..4).map(move |i| Vec3::new(i as f32, j as f32, 1.0)))
        .collect();
    let m = EnvMap::from_texels(4, 2, texels).unwrap();
    // u = atan2(x, -z) / 2pi (wrapped), v = acos(y) / pi, row 0 at the top:
    // centre of column 1 is u = 0.375 (between +X and +Z), of row 0 v = 0.25.
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-4;
    assert!(close(
        m.radiance(Vec3::new(0.5, s, 0.5)),
        Vec3::new(1.0, 0.0, 1.0)
    ));
    assert!(close(
        m.radiance(Vec3::new(-0.5, -s, -0.5)),
        Vec3::new(3.0, 1.0, 1.0)
    ));
    assert!(close(
        m.radiance(Vec3::new(0.5, -s, -0.5)),
        Vec3::new(0.0, 1.0, 1.0)
    ));
    assert!(close(
        m.radiance(Vec3::new(-0.5, s, 0.5)),
        Vec3::new(2.0, 0.0, 1.0)
    ));
    // -Z is the left/right seam (u = 0): halfway between columns 3 and 0, rows 0 and 1
    assert!(close(m.radiance(Vec3::NEG_Z), Vec3::new(1.5, 0.5, 1.0)));
    // straight up: top row (clamped), averaged across the seam at -Z... any column: row 0
    assert!((m.radiance(Vec3::Y).y - 0.0).abs() < 1e-6);
    assert!((m.radiance(Vec3::NEG_Y).y - 1.0).abs() < 1e-6);
    // a direction need not be unit length
    assert!(close(
        m.radiance(Vec3::new(5.0, 5.0 * 2f32.sqrt(), 5.0)),
        Vec3::new(1.0, 0.0, 1.0)
    ));

    // rotation about +Y: rotating the map by +90 deg shows at R_y(90) d what was at d
    let light = Light::EnvMap {
        map: std::sync::Arc::new(m.clone()),
        path: PathBuf::from("synthetic"),
        scale: 2.0,
        rotation_deg: 90.0,
    };
    let q = glam::Quat::from_rotation_y(90f32.to_radians());
    for d in [Vec3::new(0.5, s, 0.5), Vec3::new(-0.5, -s, -0.5), Vec3::X] {
        assert!(
            close(light.environment_radiance(q * d), 2.0 * m.radiance(d)),
            "{d}"
        );
    }

    let c = EnvMap::constant(8, 4, Vec3::new(0.25, 0.5, -3.0));
    assert_eq!(
        c.radiance(Vec3::new(0.3, -0.2, 0.9)),
        Vec3::new(0.25, 0.5, 0.0)
    );
    let nan = EnvMap::from_texels(2, 1, vec![Vec3::NAN, Vec3::INFINITY]).unwrap();
    assert!(nan.texels.iter().all(|t| *t == Vec3::ZERO));
}

// ---------------------------------------------------------------- bad input

#[test]
fn missing_files() {
    let dir = TempDir::new("missing");
    let e = err_of(Scene::load(&dir.path().join("nope.toml")));
    assert!(e.contains("nope.toml: file not found"), "{e}");

    let scene = dir.path().join("x.toml");
    let e = err_of(load_with_object(&dir, "mesh = \"meshes/bunny.obj\""));
    let abs = std::path::absolute(dir.path().join("meshes/bunny.obj")).unwrap();
    assert_eq!(
        e,
        format!(
            "{}: object.mesh: file not found: {}",
            scene.display(),
            abs.display()
        )
    );
    let e = err_of(load_with_object(&dir, "animation = \"animals/none\""));
    assert!(
        e.contains("object.animation: file not found:") && e.contains("animals/none"),
        "{e}"
    );
    let text = scene_with_object("mesh = \"t.obj\"").replace(
        "kind = \"point\"\nposition = [1.0, 2.0, 1.0]\nintensity = [10.0, 10.0, 10.0]",
        "kind = \"envmap\"\npath = \"sky.exr\"",
    );
    dir.write("t.obj", TETRA);
    let e = err_of(Scene::from_toml_str(&text, &scene));
    assert!(
        e.contains("light.path: file not found:") && e.contains("sky.exr"),
        "{e}"
    );
}

fn obj_error(name: &str, content: &[u8]) -> String {
    let dir = TempDir::new(name);
    let p = dir.write(&format!("{name}.obj"), content);
    let scene = dir.path().join("x.toml");
    let e = err_of(load_with_object(&dir, &format!("mesh = \"{name}.obj\"")));
    assert!(
        e.starts_with(&format!(
            "{}: object.mesh: {}",
            scene.display(),
            p.display()
        )),
        "{e}"
    );
    e
}

/// Each `(name, content, needle)`: a scene with the mesh `name`.obj of
/// `content` fails with an error (see [`obj_error`]) containing `needle`.
fn assert_obj_errors(cases: &[(&str, &[u8], &str)]) {
    for (name, content, needle) in cases {
        let e = obj_error(name, content);
        assert!(e.contains(needle), "{e}");
    }
}

#[test]
fn malformed_objs() {
    assert_obj_errors(&[
        (
            "garbage",
            &[0x7f, b'E', b'L', b'F', 0, 0xff, 0xfe, 0x01, b'\n', 0x9c],
            "not a text OBJ file",
        ),
        (
            "latin1",
            b"v 0 0 0\n# caf\xe9\n",
            "latin1.obj:2: not a text OBJ file (invalid UTF-8)",
        ),
        (
            "truncated",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 1 1",
            "truncated.obj:5: vertex needs 3 coordinates",
        ),
        (
            "words",
            b"v 0 0 0\nv 1 0 0\nv zero 1 0\nf 1 2 3\n",
            "words.obj:3: vertex coordinate 'zero' is not a number",
        ),
        (
            "badface",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n",
            "badface.obj:4: malformed face vertex 'x'",
        ),
    ]);
}

#[test]
fn empty_mesh() {
    assert_obj_errors(&[
        (
            "empty",
            b"# only vertices\nv 0 0 0\nv 1 0 0\nv 0 1 0\n",
            "empty mesh",
        ),
        ("nothing", b"", "empty mesh"),
    ]);
}

#[test]
fn non_finite_coordinates() {
    assert_obj_errors(&[
        (
            "nan",
            b"v 0 0 0\nv 1 NaN 0\nv 0 1 0\nf 1 2 3\n",
            "nan.obj:2: non-finite vertex coordinate 'NaN'",
        ),
        (
            "inf",
            b"v 0 0 0\nv 1 0 0\nv 0 1 -inf\nf 1 2 3\n",
            "inf.obj:3: non-finite",
        ),
    ]);
}

#[test]
fn face_index_out_of_range() {
    assert_obj_errors(&[
        (
            "range",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n",
            "range.obj:5: face vertex index 4 out of range",
        ),
        (
            "zero",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
            "zero.obj:4: face vertex index 0 out of range",
        ),
        (
            "negative",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n",
            "negative.obj:4: face vertex index -4 out of range",
        ),
        // a face that refers to a vertex defined only later is out of range too
        (
            "forward",
            b"v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n",
            "forward.obj:3:",
        ),
        (
            "texcoord",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/0 2/1 3/1\n",
            "texcoord.obj:5: face texture coordinate index 0",
        ),
    ]);
}

#[test]
fn multiple_objects_are_merged() {
    let s = mesh_scene(
        "two.obj",
        "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\no b\nusemtl red\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 4 5 6\ng c\nf 1 2 4\n",
    );
    assert_eq!(s.indices.len(), 9);
    assert_eq!(s.keyframes[0].len(), 6);
}

#[test]
fn keyframe_sequence_errors() {
    let dir = TempDir::new("sequence");
    // The error of the animation `folder`, which must contain `needle`.
    let expect = |folder: &str, needle: &str| {
        let e = err_of(load_with_object(&dir, &format!("animation = \"{folder}\"")));
        assert!(e.contains(needle), "{e}");
    };

    // different vertex count in frame_001
    dir.write("mismatch/frame_000.obj", TETRA);
    dir.write("mismatch/frame_001.obj", format!("{TETRA}v 5 5 5\n"));
    dir.write("mismatch/frame_002.obj", TETRA);
    expect(
        "mismatch",
        "mismatch/frame_001.obj: 5 vertices, but frame_000.obj has 4",
    );

    // same vertices, different faces
    dir.write("faces/frame_000.obj", TETRA);
    dir.write("faces/frame_001.obj", TETRA.replace("f 2 3 4", "f 2 4 3"));
    expect("faces", "faces/frame_001.obj: faces differ");

    // a gap
    dir.write("gap/frame_000.obj", TETRA);
    dir.write("gap/frame_002.obj", TETRA);
    expect("gap", "gap: missing keyframe frame_001.obj");

    // no frame_000
    dir.write("late/frame_001.obj", TETRA);
    expect("late", "late: missing keyframe frame_000.obj");

    // no frames at all
    dir.write("none/readme.txt", "nothing here");
    expect("none", "none: no keyframes");

    // a bad frame names that frame
    dir.write("bad/frame_000.obj", TETRA);
    dir.write("bad/frame_001.obj", TETRA.replace("v 0 1 0", "v 0 nan 0"));
    expect("bad", "bad/frame_001.obj:3: non-finite");
}

fn toml_error(text: &str) -> String {
    let scene = Path::new("scenes/x.toml");
    let e = err_of(Scene::from_toml_str(text, scene));
    assert!(e.starts_with("scenes/x.toml:"), "{e}");
    e
}

#[test]
fn bad_scene_files() {
    let good = scene_with_object("mesh = \"m.obj\"");
    // sanity: only the file is missing
    assert!(
        err_of(Scene::from_toml_str(&good, Path::new("scenes/x.toml"))).contains("file not found")
    );

    let e = toml_error(&good.replace("albedo = [0.8", "albdo = [0.8"));
    assert_eq!(
        e,
        "scenes/x.toml:4:1: unknown key 'albdo' in [object] (expected one of: mesh, animation, fps, albedo, medium)"
    );
    let e = toml_error(&good.replace("albedo = [0.8, 0.7, 0.6]", "albedo = \"red\""));
    assert!(
        e.starts_with("scenes/x.toml:4:10: object.albedo: invalid type: string \"red\""),
        "{e}"
    );
    // syntax error: unterminated string on line 3
    let e = toml_error(&good.replace("mesh = \"m.obj\"", "mesh = \"m.obj"));
    assert!(e.starts_with("scenes/x.toml:3:"), "{e}");
    let e = toml_error("ao_radius = 0.1\n[object\n");
    assert!(e.starts_with("scenes/x.toml:2:8: "), "{e}");
    let e = toml_error("ao_radius = = 1\n");
    assert!(e.starts_with("scenes/x.toml:1:13: "), "{e}");
    // (what is replaced, by what, what the error says)
    let cases = [
        (
            "size = 4.0",
            "size = -4.0",
            ":7:8: ground.size must be a finite number > 0 (got -4)",
        ),
        (
            "fov_y_deg = 40.0",
            "fov_y_deg = 0.0",
            "camera.fov_y_deg must be in (0, 180)",
        ),
        (
            "fov_y_deg = 40.0",
            "fov_y_deg = 200",
            "camera.fov_y_deg must be in (0, 180)",
        ),
        (
            "mesh = \"m.obj\"",
            "mesh = \"m.obj\"\nanimation = \"a\"",
            ":4:13: [object] has both 'mesh' and 'animation'",
        ),
        ("mesh = \"m.obj\"", "", "needs exactly one of 'mesh'"),
        (
            "target = [0.0, 0.4, 0.0]",
            "target = [0.0, 0.6, 2.2]",
            "camera.target equals camera.position",
        ),
        (
            "ao_radius = 0.1",
            "ao_radius = 0",
            "scenes/x.toml:1:13: ao_radius must be a finite number > 0",
        ),
        (
            "albedo = [0.8, 0.7, 0.6]",
            "albedo = [0.8, 1.7, 0.6]",
            "object.albedo must be 3 numbers in [0, 1]",
        ),
        (
            "albedo = [0.8, 0.7, 0.6]",
            "albedo = [0.8, 0.7]",
            "object.albedo: invalid length 2",
        ),
        (
            "albedo = [0.8, 0.7, 0.6]",
            "albedo = [0.8, 0.7, 0.6]\nfps = -24",
            "object.fps must be a finite number > 0",
        ),
        (
            "albedo = [0.8, 0.7, 0.6]",
            "albedo = [0.8, 0.7, 0.6]\nfps = nan",
            "object.fps must be a finite number > 0",
        ),
        (
            "kind = \"point\"",
            "kind = \"point\"\nscale = 2.0",
            "unknown key 'scale' in [light] (expected one of: position, intensity)",
        ),
        (
            "kind = \"point\"",
            "kind = \"area\"",
            "unknown value 'area' for light.kind (expected one of: point, envmap)",
        ),
        ("intensity = [10.0", "intensity = [-10.0", "light.intensity"),
        (
            "[camera]",
            "[camera]\nup = [0, 1, 0]",
            "unknown key 'up' in [camera]",
        ),
        (
            "[camera]",
            "[camra]",
            "unknown key 'camra' at the top level",
        ),
        (
            "albedo = [0.8, 0.7, 0.6]\n",
            "albedo = [0.8, 0.7, 0.6]\n[object.medium]\n\
             sigma_a = [0, 0, 0]\nsigma_s = [1, 1, 1]\nior = 0.5\n",
            "object.medium.ior must be in [1, 3]",
        ),
        (
            "albedo = [0.8, 0.7, 0.6]\n",
            "albedo = [0.8, 0.7, 0.6]\n[object.medium]\n\
             sigma_a = [0, -1, 0]\nsigma_s = [1, 1, 1]\nior = 1.3\n",
            "object.medium.sigma_a must be 3 finite numbers >= 0",
        ),
        (
            "[ground]\nsize = 4.0\nalbedo = [0.5, 0.5, 0.5]\n",
            "",
            "missing table [ground]",
        ),
    ];
    for (from, to, expected) in cases {
        let e = toml_error(&good.replace(from, to));
        assert!(e.contains(expected), "{from:?} -> {to:?}: {e}");
    }
}

#[test]
fn binary_scene_file() {
    let dir = TempDir::new("binscene");
    let p = dir.write("x.toml", [b'a', b'=', 0xff, 0xfe]);
    let e = err_of(Scene::load(&p));
    assert!(
        e.starts_with(&format!("{}:1:1: not a UTF-8", p.display())),
        "{e}"
    );
}

// ---------------------------------------------------------------- export

#[test]
fn write_obj_round_trip() {
    let s = shipped("default.toml");
    let g: FrameGeometry = s.geometry_at(0.2);
    let dir = TempDir::new("export");
    let p = dir.path().join("scene.obj");
    write_obj(&g, &p).unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains("\no object\n") && text.contains("\no ground\n"));
    assert!(text
        .lines()
        .filter(|l| l.starts_with("f "))
        .all(|l| l.contains("//")));
    // no temp file left behind
    let entries: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(entries.len(), 1);

    let models = common::load_obj(&p);
    assert_eq!(models.len(), 2);
    for (model, (name, mesh)) in models
        .iter()
        .zip([("object", &g.object), ("ground", &g.ground)])
    {
        assert_eq!(model.name, name);
        let m = &model.mesh;
        assert_eq!(m.positions.len() / 3, mesh.positions.len(), "{name}");
        assert_eq!(m.indices.len(), mesh.indices.len(), "{name}");
        for (a, b) in m.indices.iter().zip(&mesh.indices) {
            let (a, b) = (*a as usize, *b as usize);
            let pa = Vec3::new(
                m.positions[3 * a],
                m.positions[3 * a + 1],
                m.positions[3 * a + 2],
            );
            let na = Vec3::new(m.normals[3 * a], m.normals[3 * a + 1], m.normals[3 * a + 2]);
            assert!(
                (pa - mesh.positions[b]).abs().max_element() <= 1e-6,
                "{name}: {pa} vs {}",
                mesh.positions[b]
            );
            assert!((na - mesh.normals[b]).abs().max_element() <= 1e-6);
        }
    }
    // positions in file order match the geometry (object then ground)
    let vs: Vec<Vec3> = text
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|r| {
            let c: Vec<f32> = r.split(' ').map(|x| x.parse().unwrap()).collect();
            Vec3::new(c[0], c[1], c[2])
        })
        .collect();
    let all: Vec<Vec3> = g
        .object
        .positions
        .iter()
        .chain(&g.ground.positions)
        .copied()
        .collect();
    assert_eq!(vs.len(), all.len());
    assert!(vs
        .iter()
        .zip(&all)
        .all(|(a, b)| (*a - *b).abs().max_element() <= 1e-6));

    // overwriting works; a missing folder is an error naming the file
    write_obj(&g, &p).unwrap();
    let bad = dir.path().join("no/such/dir/scene.obj");
    let e = write_obj(&g, &bad).unwrap_err().to_string();
    assert!(
        e.starts_with(&bad.display().to_string()) && !e.contains('\n'),
        "{e}"
    );
}
