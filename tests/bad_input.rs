//! Bad input through the built binary (issue 8): every case fails with one
//! `error: ...` line that names the file (or flag) and the problem, a
//! non-zero exit, no panic, and nothing written. docs/robustness.md lists
//! the cases with their messages.

mod common;

use common::cli::*;
use common::TempDir;
use deeplight::util::tensorfile::{read_tensors, write_tensors};
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

#[path = "bad_input/helpers.rs"]
mod helpers;
use helpers::*;

#[test]
fn scene_files() {
    let dir = TempDir::new("bad-scene");
    let d = &dir.0;
    write(d, "tri.obj", TRIANGLE);
    let good = scene_text("mesh = \"tri.obj\"", POINT_LIGHT);
    let s = write(d, "good.toml", &good);
    let (o, out) = export(d, &s);
    assert_ok(&o);
    assert!(out.exists());
    std::fs::remove_file(&out).unwrap();

    // (the file, what of the good scene it replaces, by what, the error)
    for (name, from, to, needle) in [
        // Syntax errors carry line:column.
        (
            "syntax.toml",
            "mesh = \"tri.obj\"",
            "mesh = \"tri.obj",
            "syntax.toml:3:",
        ),
        (
            "header.toml",
            "[ground]",
            "[ground",
            "header.toml:5:8: invalid table header; expected `.`, `]`",
        ),
        (
            "equals.toml",
            "size = 4.0",
            "size = = 4.0",
            "equals.toml:6:8:",
        ),
        // Negative and zero sizes.
        (
            "negative.toml",
            "size = 4.0",
            "size = -4.0",
            "negative.toml:6:8: ground.size must be a finite number > 0 (got -4)",
        ),
        (
            "radius.toml",
            "ao_radius = 0.1",
            "ao_radius = -0.1",
            "radius.toml:1:13: ao_radius must be a finite number > 0",
        ),
    ] {
        let s = write(d, name, good.replace(from, to));
        export_fails(d, &s, &[needle]);
    }
    // Field of view out of range.
    for (name, fov) in [
        ("fov0", "0.0"),
        ("fov180", "180"),
        ("fovneg", "-5"),
        ("fovnan", "nan"),
    ] {
        let s = write(
            d,
            &format!("{name}.toml"),
            good.replace("fov_y_deg = 40.0", &format!("fov_y_deg = {fov}")),
        );
        export_fails(
            d,
            &s,
            &[
                &format!("{name}.toml:"),
                "camera.fov_y_deg must be in (0, 180)",
            ],
        );
    }
    // Missing referenced files: mesh, keyframe folder, env map.
    let s = write(
        d,
        "nomesh.toml",
        scene_text("mesh = \"absent.obj\"", POINT_LIGHT),
    );
    export_fails(
        d,
        &s,
        &["nomesh.toml: object.mesh: file not found:", "absent.obj"],
    );
    let s = write(
        d,
        "noanim.toml",
        scene_text("animation = \"no-frames-here\"", POINT_LIGHT),
    );
    export_fails(
        d,
        &s,
        &["object.animation: file not found:", "no-frames-here"],
    );
    let s = write(
        d,
        "nosky.toml",
        scene_text(
            "mesh = \"tri.obj\"",
            "[light]\nkind = \"envmap\"\npath = \"sky.exr\"\n",
        ),
    );
    export_fails(
        d,
        &s,
        &["nosky.toml: light.path: file not found:", "sky.exr"],
    );
    // Missing scene file; a scene file that is binary.
    export_fails(
        d,
        d.join("nope.toml").to_str().unwrap(),
        &["nope.toml: file not found"],
    );
    let s = write(d, "binary.toml", [0u8, 0xff, 0xfe, 0x13]);
    export_fails(d, &s, &["binary.toml:1:1: not a UTF-8"]);
}

fn mesh_scene(dir: &Path, name: &str, obj: &[u8]) -> String {
    write(dir, &format!("{name}.obj"), obj);
    write(
        dir,
        &format!("{name}.toml"),
        scene_text(&format!("mesh = \"{name}.obj\""), POINT_LIGHT),
    )
}

#[test]
fn obj_files() {
    let dir = TempDir::new("bad-obj");
    let d = &dir.0;
    let cases: &[(&str, &[u8], &str)] = &[
        // Truncated in the middle of a vertex and of a face.
        (
            "cut_vertex",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 1 1",
            "cut_vertex.obj:5: vertex needs 3 coordinates, found 2",
        ),
        (
            "cut_face",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2",
            "cut_face.obj:4: face needs at least 3 vertices, found 2",
        ),
        // Binary garbage (an ELF header) and non-UTF-8 text.
        (
            "elf",
            b"\x7fELF\x02\x01\x01\x00\x00\x00\x00\x00",
            "elf.obj:1: not a text OBJ file (binary data: NUL byte)",
        ),
        (
            "latin1",
            b"v 0 0 0\n# caf\xe9\n",
            "latin1.obj:2: not a text OBJ file (invalid UTF-8)",
        ),
        // Indices out of range: past the end, 0, negative past the start.
        (
            "past_end",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
            "past_end.obj:4: face vertex index 9 out of range",
        ),
        (
            "zero_index",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
            "zero_index.obj:4: face vertex index 0 out of range",
        ),
        (
            "negative_index",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n",
            "negative_index.obj:4: face vertex index -4 out of range",
        ),
        (
            "huge_index",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n",
            "huge_index.obj:4: malformed face vertex",
        ),
        // Non-finite coordinates.
        (
            "nan",
            b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n",
            "nan.obj:2: non-finite vertex coordinate 'nan'",
        ),
        (
            "inf",
            b"v 0 0 0\nv 1 0 0\nv 0 1 -inf\nf 1 2 3\n",
            "inf.obj:3: non-finite vertex coordinate '-inf'",
        ),
        (
            "overflow",
            b"v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n",
            "overflow.obj:2: non-finite vertex coordinate '1e39'",
        ),
        // No faces; an empty file.
        (
            "no_faces",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\n",
            "no_faces.obj: empty mesh: no faces (3 vertices, 0 'f' lines)",
        ),
        ("empty", b"", "empty.obj: empty mesh: no faces"),
        // No usable size: a point, a subnormal extent (1/extent overflows),
        // an extent beyond f32 (max - min overflows).
        (
            "point",
            b"v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n",
            "the mesh has no usable size",
        ),
        (
            "tiny",
            b"v 0 0 0\nv 1e-40 0 0\nv 0 1e-40 0\nf 1 2 3\n",
            "the mesh has no usable size",
        ),
        (
            "vast",
            b"v -3e38 0 0\nv 3e38 0 0\nv 0 1 0\nf 1 2 3\n",
            "the mesh has no usable size",
        ),
    ];
    for (name, obj, needle) in cases {
        let s = mesh_scene(d, name, obj);
        export_fails(d, &s, &[&format!("{name}.toml: object.mesh: "), needle]);
    }
}

#[test]
fn keyframe_folders() {
    let dir = TempDir::new("bad-keyframes");
    let d = &dir.0;
    let anim = |name: &str, frames: &[(&str, &str)]| {
        for (file, text) in frames {
            write(d, &format!("{name}/{file}"), text);
        }
        write(
            d,
            &format!("{name}.toml"),
            scene_text(&format!("animation = \"{name}\""), POINT_LIGHT),
        )
    };
    let quad = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n";
    let s = anim(
        "gap",
        &[("frame_000.obj", TRIANGLE), ("frame_002.obj", TRIANGLE)],
    );
    export_fails(d, &s, &["gap: missing keyframe frame_001.obj"]);
    let s = anim("late", &[("frame_001.obj", TRIANGLE)]);
    export_fails(d, &s, &["late: missing keyframe frame_000.obj"]);
    let s = anim("none", &[("readme.txt", "no frames")]);
    export_fails(d, &s, &["none: no keyframes"]);
    let s = anim(
        "twice",
        &[("frame_000.obj", TRIANGLE), ("frame_0.obj", TRIANGLE)],
    );
    export_fails(d, &s, &["twice: keyframe 0 appears twice"]);
    let s = anim(
        "vertices",
        &[("frame_000.obj", TRIANGLE), ("frame_001.obj", quad)],
    );
    export_fails(
        d,
        &s,
        &["vertices/frame_001.obj: 4 vertices, but frame_000.obj has 3"],
    );
    let s = anim(
        "faces",
        &[
            ("frame_000.obj", quad),
            ("frame_001.obj", &quad.replace("f 2 4 3", "f 3 4 2")),
        ],
    );
    export_fails(
        d,
        &s,
        &["faces/frame_001.obj: faces differ from frame_000.obj"],
    );
    let s = anim(
        "corrupt",
        &[
            ("frame_000.obj", TRIANGLE),
            ("frame_001.obj", TRIANGLE),
            ("frame_002.obj", "v 0 0 0\nv 1 0 0\nv 0 1"),
        ],
    );
    export_fails(
        d,
        &s,
        &["corrupt/frame_002.obj:3: vertex needs 3 coordinates"],
    );
    // Frame 0 is tiny, frame 1 is not: scaled like frame 0 it leaves f32.
    let s = anim(
        "scale",
        &[
            (
                "frame_000.obj",
                "v 0 0 0\nv 1e-30 0 0\nv 0 1e-30 0\nf 1 2 3\n",
            ),
            ("frame_001.obj", "v 0 0 0\nv 1e10 0 0\nv 0 1 0\nf 1 2 3\n"),
        ],
    );
    export_fails(
        d,
        &s,
        &["scale.toml: object.animation: frame_001.obj: vertex 2 is out of range once scaled like frame_000.obj"],
    );
}

#[test]
fn env_maps() {
    let dir = TempDir::new("bad-envmap");
    let d = &dir.0;
    let studio = std::fs::read(asset("envmaps/studio.exr")).unwrap();
    let hdr = hdr_bytes(d);
    // The good HDR loads (the cases below are not failing for another reason).
    let s = envmap_scene(d, "good.hdr", &hdr);
    let (o, out) = export(d, &s);
    assert_ok(&o);
    std::fs::remove_file(out).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "truncated.exr",
            studio[..studio.len() / 3].to_vec(),
            "truncated.exr: corrupt or truncated EXR",
        ),
        (
            "header_only.exr",
            studio[..200].to_vec(),
            "header_only.exr: ",
        ),
        (
            "garbage.exr",
            b"this is not an exr file at all".to_vec(),
            "garbage.exr: ",
        ),
        (
            "luminance.exr",
            exr_bytes(d, &["Y"]),
            "luminance.exr: EXR has no layer with R, G and B channels",
        ),
        (
            "two_channels.exr",
            exr_bytes(d, &["R", "G"]),
            "two_channels.exr: EXR has no layer with R, G and B channels",
        ),
        (
            "huge.exr",
            exr_with_window(exr_bytes(d, &["R", "G"]), 200_000, 100_000),
            "huge.exr: EXR is too large (200000x100000; an env map may have at most 16384x8192 texels)",
        ),
        (
            "truncated.hdr",
            hdr[..hdr.len() / 2].to_vec(),
            "truncated.hdr: corrupt or truncated Radiance HDR",
        ),
        (
            "garbage.hdr",
            b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 5 +X 5\n\x01\x02".to_vec(),
            "garbage.hdr: corrupt or truncated Radiance HDR",
        ),
        (
            "huge.hdr",
            b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 100000 +X 200000\n".to_vec(),
            "huge.hdr: corrupt or truncated Radiance HDR: Memory limit exceeded",
        ),
        ("empty.hdr", Vec::new(), "empty.hdr: "),
        (
            "picture.png",
            b"\x89PNG\r\n".to_vec(),
            "picture.png: unsupported env map format",
        ),
    ];
    for (file, bytes, needle) in &cases {
        eprintln!("case {file}");
        let s = envmap_scene(d, file, bytes);
        export_fails(d, &s, &[&format!("{file}.toml: light.path: "), needle]);
    }
}

/// Broken weights files, each given to `deeplight infer` (CPU); the
/// renderer reads the same metadata and values through the candle-free
/// `core::weights_file` and checks the tensors against its passes (see
/// `weights_through_render`).
#[test]
fn weights_files() {
    let dir = TempDir::new("bad-weights");
    let d = &dir.0;
    let data = dataset().to_str().unwrap().to_string();
    let infer = |w: &str| {
        let json = d.join("infer.json");
        let o = deeplight(&argv(
            "infer --weights {} --data {} --split test --json {}",
            &[&w, &data, &json],
        ));
        (o, json)
    };
    let (o, json) = infer(&asset("weights/ao.safetensors"));
    assert_ok(&o);
    assert!(json.exists());
    std::fs::remove_file(&json).unwrap();

    let shipped = std::fs::read(asset("weights/ao.safetensors")).unwrap();
    let truncated = write(d, "truncated.safetensors", &shipped[..shipped.len() / 2]);
    let header_cut = write(d, "header_cut.safetensors", &shipped[..40]);
    let empty = write(d, "empty.safetensors", b"");
    let version = edited_weights(d, "version.safetensors", |_, m| {
        m.insert("architecture_version".into(), "1".into());
    });
    let format = edited_weights(d, "format.safetensors", |_, m| {
        m.remove("format");
    });
    let shape = edited_weights(d, "shape.safetensors", |t, _| {
        let x = t.get_mut("f2d.out.w").unwrap();
        x.shape = vec![x.data.len()];
    });
    let nan = edited_weights(d, "nan.safetensors", |t, _| {
        t.get_mut("f2d.out.b").unwrap().data[0] = f32::NAN;
    });
    let inf = edited_weights(d, "inf.safetensors", |t, _| {
        t.get_mut("f3d.conv0.bias").unwrap().data[1] = f32::INFINITY;
    });
    let missing = edited_weights(d, "missing.safetensors", |t, _| {
        t.remove("f3d.conv0.bias");
    });
    let extra = edited_weights(d, "extra.safetensors", |t, _| {
        let x = t["f2d.out.b"].clone();
        t.insert("f9d.bonus".into(), x);
    });
    let block = edited_weights(d, "block.safetensors", |_, m| {
        m.insert("block".into(), "lots".into());
    });
    let patch_nan = edited_weights(d, "patch_nan.safetensors", |_, m| {
        m.insert("render_patch".into(), "NaN".into());
    });
    let patch_big = edited_weights(d, "patch_big.safetensors", |_, m| {
        m.insert("render_patch".into(), "9".into());
    });
    let patch_small = edited_weights(d, "patch_small.safetensors", |_, m| {
        m.insert("render_patch".into(), "0.5".into());
    });
    let patch_running = edited_weights(d, "patch_running.safetensors", |_, m| {
        m.insert("render_patch".into(), "2".into());
        m.insert("encoder_norm".into(), "running".into());
    });
    let occlusion_nan = edited_weights(d, "occlusion_nan.safetensors", |_, m| {
        m.insert("occlusion_radius".into(), "NaN".into());
    });
    // The head's occlusion rows without the occlusion input (the shipped
    // AO ours takes the sum and the horizon).
    let occlusion_rows = edited_weights(d, "occlusion_rows.safetensors", |_, m| {
        assert!(m.remove("occlusion_radius").is_some());
        assert!(m.remove("occlusion_horizon_bins").is_some());
    });
    // A horizon in another bin count; a horizon without the sum.
    let horizon_bins = edited_weights(d, "horizon_bins.safetensors", |_, m| {
        m.insert("occlusion_horizon_bins".into(), "6".into());
    });
    let horizon_alone = edited_weights(d, "horizon_alone.safetensors", |_, m| {
        assert!(m.remove("occlusion_radius").is_some());
    });
    let gi = asset("weights/gi.safetensors");
    let dataset_file = object_files(Path::new(&data))[0]
        .to_str()
        .unwrap()
        .to_string();
    let cases: Vec<(&str, Vec<&str>)> = vec![
        (
            &truncated,
            vec![
                "truncated.safetensors: not a valid safetensors file",
                "truncated or corrupt",
            ],
        ),
        (
            &header_cut,
            vec!["header_cut.safetensors: not a valid safetensors file"],
        ),
        (
            &empty,
            vec!["empty.safetensors: not a valid safetensors file"],
        ),
        (
            &version,
            vec!["version.safetensors: architecture version 1, this build needs"],
        ),
        (
            &format,
            vec!["format.safetensors: metadata 'format' missing"],
        ),
        (
            &shape,
            vec!["shape.safetensors: tensor 'f2d.out.w' has shape"],
        ),
        (
            &nan,
            vec!["nan.safetensors: tensor 'f2d.out.b' has a non-finite value at element 0"],
        ),
        (
            &inf,
            vec!["inf.safetensors: tensor 'f3d.conv0.bias' has a non-finite value at element 1"],
        ),
        (
            &missing,
            vec!["missing.safetensors: tensor 'f3d.conv0.bias' missing"],
        ),
        (
            &extra,
            vec!["extra.safetensors: unexpected tensor 'f9d.bonus'"],
        ),
        (
            &block,
            vec!["block.safetensors: metadata 'block' is not a number"],
        ),
        (
            &patch_nan,
            vec!["patch_nan.safetensors: metadata 'render_patch' is not a positive number"],
        ),
        (
            &patch_big,
            vec!["patch_big.safetensors: metadata 'render_patch' 9 is outside the ground patches training drew (1 to 4)"],
        ),
        (
            &patch_small,
            vec!["patch_small.safetensors: metadata 'render_patch' 0.5 is outside the ground patches training drew (1 to 4)"],
        ),
        (
            &patch_running,
            vec!["patch_running.safetensors: metadata 'render_patch' needs encoder_norm \"instance\""],
        ),
        (
            &occlusion_nan,
            vec!["occlusion_nan.safetensors: metadata 'occlusion_radius' is not a positive number"],
        ),
        (
            &occlusion_rows,
            vec!["occlusion_rows.safetensors: tensor 'f2d.d.w' has shape [13, 8], expected [11, 8]"],
        ),
        (
            &horizon_bins,
            vec!["horizon_bins.safetensors: metadata 'occlusion_horizon_bins' is \"6\"; this build computes the horizon in 8 bins"],
        ),
        (
            &horizon_alone,
            vec!["horizon_alone.safetensors: metadata 'occlusion_horizon_bins' (8) needs 'occlusion_radius'"],
        ),
        (
            &dataset_file,
            vec!["metadata 'format' missing: not a deeplight weights file?"],
        ),
        (
            &gi,
            vec!["gi.safetensors: gi weights, but", "is a ao dataset"],
        ),
    ];
    for (w, needles) in &cases {
        eprintln!("case {w}");
        let (o, json) = infer(w);
        for n in needles {
            assert_clean_failure(&o, n);
        }
        assert!(!json.exists(), "{w}: wrote {}", json.display());
    }
    let none = d.join("none.safetensors");
    assert_clean_failure(&infer(none.to_str().unwrap()).0, "none.safetensors");
}

/// The renderer rejects weights of another effect or variant and broken
/// weights at load, naming the file (and the tensor), before any frame.
#[test]
fn weights_through_render() {
    let dir = TempDir::new("bad-weights-render");
    let d = &dir.0;
    let out = d.join("out.png");
    let render = |args: &[&str]| {
        let mut a = vec!["render", "--size", "32x32", "--out", out.to_str().unwrap()];
        a.extend_from_slice(args);
        deeplight(&a)
    };
    let ao = asset("weights/ao.safetensors");
    assert_clean_failure(
        &render(&["--effect", "gi", "--weights", &ao]),
        "ao.safetensors: holds ao ours weights, but gi ours were asked for",
    );
    assert_clean_failure(
        &render(&["--effect", "ao", "--method", "2d-only", "--weights", &ao]),
        "ao.safetensors: holds ao ours weights, but ao 2d-only were asked for",
    );
    let nan = edited_weights(d, "nan.safetensors", |t, _| {
        t.get_mut("f3d.conv0.bias").unwrap().data[2] = f32::NAN;
    });
    assert_clean_failure(
        &render(&["--effect", "ao", "--weights", &nan]),
        "nan.safetensors: tensor 'f3d.conv0.bias' has a non-finite value at element 2",
    );
    // The tensors against the GPU network's layers, before any frame.
    let missing = edited_weights(d, "missing.safetensors", |t, _| {
        t.remove("f3d.conv0.bias");
    });
    assert_clean_failure(
        &render(&["--effect", "ao", "--weights", &missing]),
        "tensor 'f3d.conv0.bias' missing",
    );
    let shape = edited_weights(d, "shape.safetensors", |t, _| {
        let w = t.get_mut("f2d.out.w").unwrap();
        w.shape = vec![w.data.len(), 1, 1];
    });
    assert_clean_failure(
        &render(&["--effect", "ao", "--weights", &shape]),
        "tensor 'f2d.out.w' has shape",
    );
    let extra = edited_weights(d, "extra.safetensors", |t, _| {
        let x = t["f2d.out.b"].clone();
        t.insert("f9d.bonus".into(), x);
    });
    assert_clean_failure(
        &render(&["--effect", "ao", "--weights", &extra]),
        "extra.safetensors: unexpected tensor 'f9d.bonus' (architecture mismatch?)",
    );
    let shipped = std::fs::read(&ao).unwrap();
    let cut = write(d, "cut.safetensors", &shipped[..shipped.len() - 100]);
    assert_clean_failure(
        &render(&["--effect", "ao", "--weights", &cut]),
        "cut.safetensors: not a valid safetensors file",
    );
    assert!(!out.exists());
}

#[test]
fn dataset_files() {
    let dir = TempDir::new("bad-dataset");
    let d = &dir.0;
    let weights = d.join("w.safetensors");
    let train = |data: &Path| {
        deeplight(&argv(
            "train --effect ao --data {} --out {} --epochs 1",
            &[&data, &weights],
        ))
    };
    let infer = |data: &Path| {
        deeplight(&argv(
            "infer --weights {} --data {} --split test",
            &[&asset("weights/ao.safetensors"), &data],
        ))
    };
    let stats = |data: &Path| deeplight(&["dataset", "stats", data.to_str().unwrap()]);
    assert_ok(&stats(dataset()));

    // A corrupt object file: every command names it.
    let corrupt = dataset_copy(&d.join("corrupt"));
    for f in object_files(&corrupt) {
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    }
    let name = object_files(&corrupt)[0]
        .file_name()
        .unwrap()
        .to_str()
        .unwrap()
        .to_string();
    assert_clean_failure(&stats(&corrupt), &name);
    assert_clean_failure(&train(&corrupt), "not a valid safetensors file");
    assert_clean_failure(&infer(&corrupt), "not a valid safetensors file");

    // An object file with a NaN label and one with a wrong tensor shape.
    let nan = dataset_copy(&d.join("nan"));
    let f = &object_files(&nan)[0];
    let (mut t, m) = read_tensors(f).unwrap();
    t.get_mut("label").unwrap().data[3] = f32::NAN;
    write_tensors(f, &t, &m).unwrap();
    assert_clean_failure(
        &stats(&nan),
        "tensor 'label' has a non-finite value at element 3",
    );
    // An exposure flag that is neither 0 nor 1.
    let exposed = dataset_copy(&d.join("exposed"));
    let f = &object_files(&exposed)[0];
    let (mut t, m) = read_tensors(f).unwrap();
    t.get_mut("exposed").unwrap().data[5] = 0.5;
    write_tensors(f, &t, &m).unwrap();
    assert_clean_failure(&stats(&exposed), "exposed 5 = 0.5 (expected 0 or 1)");
    assert_clean_failure(&train(&exposed), "exposed 5 = 0.5 (expected 0 or 1)");
    let shape = dataset_copy(&d.join("shape"));
    let f = &object_files(&shape)[0];
    let (mut t, m) = read_tensors(f).unwrap();
    let x = t.get_mut("normal").unwrap();
    x.shape = vec![x.data.len()];
    write_tensors(f, &t, &m).unwrap();
    assert_clean_failure(&stats(&shape), "tensor 'normal' has shape");

    // The manifest lists files that are not there.
    let missing = dataset_copy(&d.join("missing"));
    for f in object_files(&missing) {
        std::fs::remove_file(f).unwrap();
    }
    for o in [stats(&missing), train(&missing), infer(&missing)] {
        assert_clean_failure(&o, "objects/");
        assert_clean_failure(&o, "listed in the manifest");
    }

    // No manifest; a corrupt manifest.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    for o in [stats(&empty), train(&empty), infer(&empty)] {
        assert_clean_failure(&o, "manifest.json: cannot read the dataset manifest");
    }
    let garbage = dataset_copy(&d.join("garbage"));
    std::fs::write(garbage.join("manifest.json"), b"{\"effect\": ").unwrap();
    assert_clean_failure(&stats(&garbage), "manifest.json: not a valid manifest");

    // The wrong effect for the dataset.
    let o = deeplight(&argv(
        "train --effect gi --data {} --out {}",
        &[&dataset(), &weights],
    ));
    assert_clean_failure(&o, "a ao dataset, but --effect gi was given");
    assert!(!weights.exists());
}

#[test]
fn command_line_values() {
    let dir = TempDir::new("bad-cli");
    let d = &dir.0;
    let png_path = d.join("x.png");
    let png = png_path.to_str().unwrap();
    let exr_path = d.join("x.exr");
    let exr = exr_path.to_str().unwrap();
    let ao = asset("weights/ao.safetensors");
    let live = d.join("live");
    // (the arguments, what the one-line error names)
    let cases: Vec<(Vec<&str>, &str)> = vec![
        // Sizes: zero, huge (the limit is named), malformed.
        (
            render_args(png, &["--size", "0x0"]),
            "'0x0': width and height must be at least 1",
        ),
        (
            render_args(png, &["--size", "16x0"]),
            "width and height must be at least 1",
        ),
        (
            render_args(png, &["--size", "100000x100000"]),
            "'100000x100000': at most 8192x8192",
        ),
        (
            render_args(png, &["--size", "99999999999x2"]),
            "is not a whole number",
        ),
        (render_args(png, &["--size", "big"]), "use WIDTHxHEIGHT"),
        (vec!["view", "--size", "100000x100000"], "at most 8192x8192"),
        (
            vec![
                "reference",
                "--effect",
                "ao",
                "--spp",
                "1",
                "--size",
                "100000x100000",
                "--out",
                exr,
            ],
            "at most 8192x8192",
        ),
        // Unknown effect and method.
        (
            render_args(png, &["--effect", "caustics"]),
            "invalid value 'caustics' for '--effect",
        ),
        (
            render_args(png, &["--effect", "ao", "--method", "4d"]),
            "invalid value '4d' for '--method",
        ),
        (
            vec!["reference", "--effect", "glow", "--spp", "1", "--out", exr],
            "invalid value 'glow'",
        ),
        (
            vec!["rendr", "--out", png],
            "unrecognized subcommand 'rendr'",
        ),
        (
            render_args(png, &["--no-such-flag"]),
            "unexpected argument '--no-such-flag'",
        ),
        // Conflicting or incomplete flags.
        (
            render_args(png, &["--frame", "2", "--time", "0.5"]),
            "'--frame <FRAME>' cannot be used with '--time <TIME>'",
        ),
        (
            render_args(png, &["--weights", &ao]),
            "--weights needs --effect ao|gi|sss",
        ),
        (
            render_args(png, &["--effect", "ao", "--method", "ss", "--weights", &ao]),
            "--weights is for the learned methods, not --method ss",
        ),
        (
            render_args(png, &["--method", "ss"]),
            "--method ss needs --effect ao|gi|sss",
        ),
        (
            render_args(png, &["--radiance-exr", exr]),
            "--radiance-exr needs --effect",
        ),
        (
            vec!["view", "--screenshot", png],
            "--screenshot: needs --exit-after-frames or --exit-at-spp",
        ),
        // Out-of-range numbers.
        (
            render_args(png, &["--effect", "ao", "--samples", "0"]),
            "--samples 0: must be in 1..=4000000",
        ),
        (
            render_args(png, &["--effect", "ao", "--samples", "4000001"]),
            "--samples 4000001: must be in 1..=4000000",
        ),
        (
            render_args(png, &["--effect", "ao", "--samples", "99999999999"]),
            "--samples",
        ),
        (
            render_args(png, &["--effect", "ao", "--r0", "0"]),
            "--r0 0: must be in (0, 1]",
        ),
        (
            render_args(png, &["--effect", "ao", "--r0", "NaN"]),
            "--r0 NaN",
        ),
        (
            render_args(png, &["--exposure=-1"]),
            "--exposure -1: must be a positive number",
        ),
        (
            render_args(png, &["--shadow-map-size", "100000"]),
            "--shadow-map-size 100000",
        ),
        (render_args(png, &["--time=-1"]), "--time -1"),
        (render_args(png, &["--repeat", "0"]), "--repeat 0"),
        // The viewer's live-reference options, refused before a window opens.
        (
            render_args(png, &["--effect", "ao", "--view-mode", "error"]),
            "--view-mode error is the viewer's error map",
        ),
        (
            vec!["view", "--effect", "off", "--view-mode", "error"],
            "--view-mode error: needs an effect on",
        ),
        (
            vec!["view", "--exit-at-spp", "4"],
            "--exit-at-spp: needs the live reference",
        ),
        (
            vec!["view", "--reference-out", live.to_str().unwrap()],
            "--reference-out: needs the live reference",
        ),
        (
            vec!["reference", "--effect", "ao", "--spp", "0", "--out", exr],
            "--spp 0: must be at least 1",
        ),
        // Within the command line's limits but beyond the device's (lavapipe:
        // 128 MiB per storage-buffer binding): a message naming the buffer, the
        // bytes and the limit, before any frame is submitted — not a device loss.
        (
            render_args(
                png,
                &["--effect", "ao", "--samples", "4000000", "--size", "16x16"],
            ),
            "over the device's storage-buffer range",
        ),
        (
            render_args(
                png,
                &["--effect", "gi", "--samples", "200000", "--size", "16x16"],
            ),
            "use fewer samples",
        ),
    ];
    for (args, needle) in &cases {
        eprintln!("case {args:?}");
        assert_clean_failure(&deeplight(args), needle);
    }
    // Nothing was written.
    let left: Vec<_> = std::fs::read_dir(d).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
}

/// A size or point count the device cannot hold (here a budget lowered with
/// DEEPLIGHT_GPU_MEMORY_LIMIT, as a smaller GPU would have it): a one-line
/// message naming the allocation and the budget, non-zero exit, nothing
/// written; what fits the same budget renders. A malformed limit is refused.
#[test]
fn device_memory_budget() {
    let dir = TempDir::new("bad-memory");
    let png_path = dir.0.join("x.png");
    let png = png_path.to_str().unwrap();
    let render = |limit: &str, args: &[&str]| {
        deeplight_command()
            .args(["render", "--out", png])
            .args(args)
            .env("DEEPLIGHT_GPU_MEMORY_LIMIT", limit)
            .output()
            .unwrap()
    };
    let o = render("64MiB", &["--size", "2048x2048"]);
    assert_clean_failure(&o, "not enough GPU memory for 'g-buffer");
    assert_clean_failure(
        &o,
        "the budget is 64.0 MiB (DEEPLIGHT_GPU_MEMORY_LIMIT=64MiB)",
    );
    let o = render(
        "40MiB",
        &["--size", "16x16", "--effect", "gi", "--samples", "1000000"],
    );
    assert_clean_failure(&o, "not enough GPU memory for 'point cloud");
    assert_clean_failure(&o, "fewer point samples");
    assert_clean_failure(
        &render("lots", &[]),
        "DEEPLIGHT_GPU_MEMORY_LIMIT='lots': expected a size such as 512MiB",
    );
    let left: Vec<_> = std::fs::read_dir(&dir.0).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
    // The same budget holds a smaller frame.
    assert_ok(&render(
        "64MiB",
        &["--size", "64x64", "--effect", "gi", "--samples", "6000"],
    ));
    assert!(png_path.exists());
}
