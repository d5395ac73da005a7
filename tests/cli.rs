//! The `deeplight` binary end to end: headless render, scene export, the
//! window path under Xvfb, and bad input (clear one-line errors naming the
//! file, non-zero exit, never a panic).

mod common;

use common::cli::*;
use common::*;
use std::ffi::OsString;
use std::path::Path;
use std::process::Command;

#[test]
fn render_writes_png_and_exr() {
    let dir = TempDir::new("cli-render");
    let png = dir.path("a.png");
    let exr = dir.path("a.exr");
    let timings = dir.path("t.json");
    let o = deeplight(&argv(
        "render --size 64x48 --frame 2 --out {} --exr {} --timings {}",
        &[&png, &exr, &timings],
    ));
    assert_ok(&o);
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (64, 48));
    let hdr = exr::prelude::read_first_rgba_layer_from_file(
        &exr,
        |res, _| (res.width(), vec![0f32; res.width() * res.height() * 3]),
        |(w, px), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let i = (pos.y() * *w + pos.x()) * 3;
            px[i..i + 3].copy_from_slice(&[r, g, b]);
        },
    )
    .unwrap();
    let size = hdr.layer_data.size;
    assert_eq!((size.width(), size.height()), (64, 48));
    let px = &hdr.layer_data.channel_data.pixels.1;
    assert!(px.iter().all(|c| c.is_finite() && *c >= 0.0));
    assert!(px.iter().any(|c| *c > 0.0), "EXR is all black");
    let out = String::from_utf8_lossy(&o.stdout);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&timings).unwrap()).unwrap();
    assert_eq!(json.as_array().map(|a| a.len()), Some(1), "{json}");
    assert_eq!(json[0]["effect"], "off");
    assert_eq!(json[0]["warmup"], false);
    // With no effect on, the learned passes do not run (and take no time).
    let raster_passes = ["shadow maps", "g-buffer", "composite"];
    let method_passes = deeplight::render::learned::LearnedShading::PASSES
        .into_iter()
        .chain(deeplight::render::screen_space::ScreenSpacePass::PASSES);
    for pass in raster_passes.into_iter().chain(method_passes) {
        let raster = raster_passes.contains(&pass);
        assert_eq!(out.contains(pass), raster, "pass {pass} in:\n{out}");
        assert_eq!(json[0]["passes"].get(pass).is_some(), raster, "{json}");
    }
    // No temporary files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir.0)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn scene_export_writes_object_and_ground() {
    let dir = TempDir::new("cli-export");
    let obj = dir.path("scene.obj");
    assert_ok(&deeplight(&argv(
        "scene export --frame 1 --out {}",
        &[&obj],
    )));
    let text = std::fs::read_to_string(&obj).unwrap();
    assert!(text.contains("o object") && text.contains("o ground"));
    assert!(text.lines().any(|l| l.starts_with("vn ")));
}

/// The viewer as a new user starts it: `deeplight` with no subcommand and
/// no --effect opens on learned GI (ours) — under Xvfb, with the
/// frame-timing capture (every learned pass by name, warm-up marked, points
/// and r0).
#[test]
fn viewer_opens_on_learned_gi_and_captures_timings() {
    let dir = TempDir::new("cli-view-gi");
    let shot = dir.path("s.png");
    let capture = dir.path("t.csv");
    let o = deeplight_under_xvfb(
        "640x480x24",
        &argv(
            "--size 320x240 --samples 6000 --exit-after-frames 8 --screenshot {} --capture {}",
            &[&shot, &capture],
        ),
    );
    assert_ok(&o);
    let csv = std::fs::read_to_string(&capture).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    // A record per retired frame, the first ones marked as warm-up.
    assert!(lines.len() >= 7, "{csv}");
    for pass in ["point hierarchy", "light at points", "f3D", "f2D"] {
        assert!(lines[0].contains(&format!("gpu_ms:{pass}")), "{}", lines[0]);
    }
    assert!(lines[1].contains(",true,"), "{}", lines[1]);
    assert!(lines.last().unwrap().contains(",false,"), "{csv}");
    // The levels keep their points while the horse gallops (one keyframe
    // per frame): L0..L3 counts are the same on every frame.
    // (The device column may hold commas: read after the method: r0, then
    // the sample and L0..L3 counts.)
    let counts: Vec<Vec<&str>> = lines[1..]
        .iter()
        .map(|l| {
            let from = l.find(",gi,ours,").expect("a gi ours record") + ",gi,ours,".len();
            l[from..].split(',').take(6).collect()
        })
        .collect();
    assert!(counts.iter().all(|c| c == &counts[0]), "{csv}");
    assert!(
        lines.last().unwrap().contains(",gi,ours,0.03,6000,"),
        "{csv}"
    );
    assert_eq!(
        image::open(&shot).unwrap().to_rgb8().dimensions(),
        (320, 240)
    );
}

/// The viewer survives switching effect / method / r0 every frame (SSS on
/// a scene without a medium included: an error in the panel, no exit),
/// window resizes, a zero-area swapchain (no images) and a real minimise:
/// openbox runs as the window manager, the viewer iconifies its window,
/// pauses while it is minimised, restores it and draws on — with
/// validation and the NaN/Inf check on.
#[test]
fn viewer_survives_stress_switching_resizes_and_minimise() {
    // xvfb_run checks for xvfb-run, before openbox and xprop.
    let mut xvfb = xvfb_run("640x480x24");
    assert!(
        which("openbox") && which("xprop"),
        "openbox / xprop not found: install openbox and x11-utils (see README)"
    );
    let dir = TempDir::new("cli-view-stress");
    let capture = dir.path("t.csv");
    // The window manager first; xprop waits until it has announced itself.
    let with_wm = "openbox --sm-disable >/dev/null 2>&1 & wm=$!; \
        for i in $(seq 100); do \
          xprop -root _NET_SUPPORTING_WM_CHECK 2>/dev/null | grep -q 'window id' && break; \
          sleep 0.1; \
        done; \
        \"$0\" \"$@\"; rc=$?; kill $wm; exit $rc";
    let o = xvfb
        .args(["sh", "-c", with_wm])
        .arg(env!("CARGO_BIN_EXE_deeplight"))
        .args(argv(
            "view --size 160x120 --exit-after-frames 24 --stress --capture {}",
            &[&capture],
        ))
        .env("DEEPLIGHT_CHECK_FINITE", "1")
        .output()
        .unwrap();
    assert_ok(&o);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("window minimised: drawing paused"), "{out}");
    assert!(out.contains("drawing resumed"), "{out}");
    let csv = std::fs::read_to_string(&capture).unwrap();
    // Every effect and method was on at some frame.
    for (effect, method) in [
        ("ao", "ours"),
        ("gi", "2d-only"),
        ("ao", "3d-only"),
        ("ao", "ss"),
        ("gi", "ss"),
        ("off", "-"),
    ] {
        assert!(
            csv.lines()
                .any(|l| l.contains(&format!(",{effect},{method},"))),
            "{effect} {method} never ran:\n{csv}"
        );
    }
    // At least two window sizes were rendered.
    let sizes: std::collections::BTreeSet<String> = csv
        .lines()
        .skip(1)
        // After the quoted device name (which may hold commas).
        .map(|l| {
            let rest = &l[l.rfind('"').unwrap() + 2..];
            rest.split(',').take(2).collect::<Vec<_>>().join("x")
        })
        .collect();
    assert!(sizes.len() >= 2, "sizes {sizes:?}");
}

/// The window path: 30 frames under Xvfb, a screenshot that shows the scene
/// (it matches the headless render away from the panel) and the egui panel
/// (top left differs from the headless render).
#[test]
fn viewer_under_xvfb_renders_scene_and_panel() {
    let dir = TempDir::new("cli-view");
    let shot = dir.path("s.png");
    let headless = dir.path("h.png");
    let o = deeplight_under_xvfb(
        "1024x768x24",
        &argv(
            "view --effect off --size 800x600 --exit-after-frames 30 --screenshot {}",
            &[&shot],
        ),
    );
    assert_ok(&o);
    // The viewer's 30th frame shows keyframe 29; the panel is docked at the
    // left (300 px at Xvfb's scale 1) and the scene framed in the other 500.
    assert_ok(&deeplight(&argv(
        "render --size 500x600 --frame 29 --out {}",
        &[&headless],
    )));
    let s = image::open(&shot).unwrap().to_rgb8();
    let h = image::open(&headless).unwrap().to_rgb8();
    assert_eq!(s.dimensions(), (800, 600));
    const PANEL: u32 = 300;
    let region_diff = |x0: u32, y0: u32, x1: u32, y1: u32| {
        let mut n = 0;
        for y in y0..y1 {
            for x in x0..x1 {
                let b = if x >= PANEL {
                    h.get_pixel(x - PANEL, y).0
                } else {
                    // The panel's strip: no scene under it.
                    [0, 0, 0]
                };
                let a = s.get_pixel(x, y).0;
                if a.iter().zip(b.iter()).any(|(p, q)| p.abs_diff(*q) > 8) {
                    n += 1;
                }
            }
        }
        n as f64 / ((x1 - x0) * (y1 - y0)) as f64
    };
    let panel = region_diff(0, 0, 100, 60);
    // The whole scene region is scene only.
    let scene_area = region_diff(PANEL, 0, 800, 600);
    assert!(
        panel > 0.5,
        "the egui panel is missing ({:.0}% of its area differs)",
        panel * 100.0
    );
    assert!(
        scene_area < 0.02,
        "the scene differs from the headless render ({:.1}%)",
        scene_area * 100.0
    );
    let distinct: std::collections::HashSet<[u8; 3]> = s.pixels().map(|p| p.0).collect();
    assert!(
        distinct.len() > 50,
        "screenshot looks blank ({} colours)",
        distinct.len()
    );
}

/// `--compare ss`: the second method right of the divider, the first one
/// left of it (the same pixels as each method alone), each side's passes
/// timed under its own names.
#[test]
fn viewer_compare_shows_the_second_method_right_of_the_divider() {
    let dir = TempDir::new("cli-view-compare");
    let run = |shot: &Path, extra: Vec<OsString>| {
        let mut args = argv(
            "--effect ao --view-mode effect --size 700x300 --samples 6000 --exit-after-frames 3 \
             --screenshot {}",
            &[&shot],
        );
        args.extend(extra);
        let o = deeplight_under_xvfb("800x400x24", &args);
        assert_ok(&o);
        image::open(shot).unwrap().to_rgb8()
    };
    let capture = dir.path("c.csv");
    let alone = run(&dir.path("a.png"), Vec::new());
    let ss_alone = run(
        &dir.path("s.png"),
        argv("--method ss --ss-quality fast", &[]),
    );
    let split = run(
        &dir.path("b.png"),
        argv("--compare ss --ss-quality fast --capture {}", &[&capture]),
    );
    // Scene region x 300..700 (docked panel), divider at 500; the labels
    // sit in the top rows.
    let differing = |other: &image::RgbImage, x0: u32, x1: u32| {
        let mut n = 0;
        for y in 60..300 {
            for x in x0..x1 {
                let (a, b) = (other.get_pixel(x, y).0, split.get_pixel(x, y).0);
                if a.iter().zip(b.iter()).any(|(p, q)| p.abs_diff(*q) > 8) {
                    n += 1;
                }
            }
        }
        n as f64 / ((x1 - x0) * 240) as f64
    };
    let left = differing(&alone, 300, 490);
    assert!(
        left < 0.01,
        "left of the divider differs from ours alone: {left}"
    );
    let (right_ss, right_ours) = (differing(&ss_alone, 510, 700), differing(&alone, 510, 700));
    assert!(
        right_ss < 0.01,
        "right of the divider differs from SSAO alone: {right_ss}"
    );
    assert!(
        right_ours > 2.0 * right_ss + 0.005,
        "right of the divider looks like ours (differs from ours by {right_ours}, from SSAO by {right_ss})"
    );
    let csv = std::fs::read_to_string(&capture).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.contains("gpu_ms:f2D"), "{header}");
    assert!(header.contains("gpu_ms:compare: SSAO"), "{header}");
}

/// `--view-mode reference`: the live path tracer over the whole scene. On
/// the galloping horse (one keyframe per frame) every frame is a new view
/// and restarts it; on the static scene the view holds still and it keeps
/// refining (one start).
#[test]
fn viewer_reference_view_restarts_when_the_scene_moves() {
    let dir = TempDir::new("cli-view-reference");
    let run = |scene: &str| {
        let shot = dir.path(&format!("{scene}.png"));
        let o = deeplight_under_xvfb(
            "640x480x24",
            &argv(
                "--scene {} --effect ao --view-mode reference --size 200x150 --samples 6000 \
                 --exit-after-frames 5 --screenshot {}",
                &[&scene_file(scene), &shot],
            ),
        );
        assert_ok(&o);
        stdout_line(&o, "reference: ")
            .split_whitespace()
            .nth(1)
            .unwrap()
            .parse::<u64>()
            .unwrap()
    };
    assert!(
        run("default.toml") >= 4,
        "the galloping horse did not restart the reference"
    );
    assert_eq!(
        run("static.toml"),
        1,
        "a still view restarted the reference"
    );
}

/// Opening on the learned effect does not freeze the window: its shaders
/// compile on a worker thread (a second device) while the frame loop draws
/// the scene — the first frames are presented with the effect still off —
/// and the pipeline cache is saved under the cache directory.
#[test]
fn viewer_draws_while_the_start_effect_compiles() {
    let dir = TempDir::new("cli-view-warmup");
    let capture = dir.path("c.csv");
    let cache = dir.path("cache");
    let o = xvfb_run("640x480x24")
        .arg(env!("CARGO_BIN_EXE_deeplight"))
        .args(argv(
            "--size 320x240 --samples 6000 --exit-after-frames 3 --capture {}",
            &[&capture],
        ))
        .env("DEEPLIGHT_WARMUP", "async")
        .env("DEEPLIGHT_CACHE_DIR", &cache)
        .output()
        .unwrap();
    assert_ok(&o);
    let csv = std::fs::read_to_string(&capture).unwrap();
    let first = csv.lines().nth(1).expect("a frame record");
    // Frame 0 was presented before the warm-up (two device creations and a
    // frame of every learned pass) could end: the effect was still off.
    assert!(first.contains(",off,-,"), "{csv}");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("shaders compiled off the frame loop")
            || out.contains("waiting for the shader warm-up"),
        "{out}"
    );
    let saved: Vec<_> = std::fs::read_dir(&cache).unwrap().collect();
    assert_eq!(saved.len(), 1, "pipeline cache files: {saved:?}");
}

/// No Vulkan driver: a clear error that says what to install.
#[test]
fn missing_vulkan_driver_is_a_clear_error() {
    let dir = TempDir::new("cli-nodriver");
    let out = dir.path("a.png");
    let o = Command::new(env!("CARGO_BIN_EXE_deeplight"))
        .args(["render", "--size", "16x16", "--out", out.to_str().unwrap()])
        .env("VK_DRIVER_FILES", dir.path("no-such-icd.json"))
        .env("VK_ICD_FILENAMES", dir.path("no-such-icd.json"))
        .output()
        .unwrap();
    assert_clean_failure(&o, "mesa-vulkan-drivers");
    assert!(!out.exists());
}

fn scene_toml(object: &str) -> String {
    format!(
        "{object}\nalbedo = [0.8, 0.8, 0.8]\n[ground]\nsize = 4.0\nalbedo = [0.5, 0.5, 0.5]\n\
         [light]\nkind = \"point\"\nposition = [1.0, 2.0, 1.0]\nintensity = [10.0, 10.0, 10.0]\n\
         [camera]\nposition = [0.0, 0.6, 2.2]\ntarget = [0.0, 0.4, 0.0]\nfov_y_deg = 40.0\n"
    )
}

const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
fn bad_input_fails_cleanly() {
    let dir = TempDir::new("cli-bad");
    let d = &dir.0;
    let render_scene = |scene: &str| {
        let out = d.join("out.png");
        deeplight(&argv(
            "render --size 16x16 --scene {} --out {}",
            &[&scene, &out],
        ))
    };
    // `name`.toml with the `[object]` lines `object`; returns its path.
    let with_object = |name: &str, object: &str| {
        write(
            d,
            &format!("{name}.toml"),
            scene_toml(&format!("[object]\n{object}")),
        )
    };
    let with_mesh = |name: &str, obj: &[u8]| {
        write(d, &format!("{name}.obj"), obj);
        with_object(name, &format!("mesh = \"{name}.obj\""))
    };

    // Missing scene file.
    let missing = d.join("nope.toml");
    assert_clean_failure(&render_scene(missing.to_str().unwrap()), "nope.toml");
    // Missing mesh.
    let s = with_object("nomesh", "mesh = \"absent.obj\"");
    assert_clean_failure(&render_scene(&s), "absent.obj");
    // Malformed OBJ (binary garbage).
    let s = with_mesh(
        "garbage",
        &[0xff, 0x00, 0x13, 0x37, 0xfe, b'\n', b'f', b' ', 0x80],
    );
    assert_clean_failure(&render_scene(&s), "garbage.obj");
    // Empty mesh.
    let s = with_mesh("empty", b"# nothing\n");
    assert_clean_failure(&render_scene(&s), "empty.obj");
    // NaN coordinates.
    let s = with_mesh("nan", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    assert_clean_failure(&render_scene(&s), "nan.obj");
    // Face index out of range.
    let s = with_mesh("range", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
    assert_clean_failure(&render_scene(&s), "range.obj");
    // Mismatched keyframes.
    write(d, "anim/frame_000.obj", TRIANGLE.as_bytes());
    write(
        d,
        "anim/frame_001.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n",
    );
    let s = with_object("anim", "animation = \"anim\"");
    assert_clean_failure(&render_scene(&s), "frame_001.obj");
    // Unknown TOML key.
    let s = with_object("key", "mesh = \"nan.obj\"\nalbdo = 1");
    assert_clean_failure(&render_scene(&s), "key.toml");
    // Wrong type.
    write(d, "tri.obj", TRIANGLE.as_bytes());
    let s = write(
        d,
        "type.toml",
        scene_toml("[object]\nmesh = \"tri.obj\"")
            .replace("size = 4.0", "size = \"big\"")
            .as_bytes(),
    );
    assert_clean_failure(&render_scene(&s), "type.toml");
    // CLI values.
    let out = d.join("x.png");
    let o = deeplight(&["render", "--size", "0x0", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && !stderr(&o).contains("panicked"));
    assert!(stderr(&o).contains("0x0"), "{}", stderr(&o));
    assert_clean_failure(
        &deeplight(&["render", "--out", d.join("x.jpg").to_str().unwrap()]),
        "x.jpg",
    );
    assert_clean_failure(
        &deeplight(&["render", "--out", d.join("nodir/x.png").to_str().unwrap()]),
        "nodir",
    );
    // --compare: unknown method, no effect, the method already shown, an
    // effect the scene cannot show (checked before any window opens).
    assert_clean_failure(&deeplight(&["--compare", "bogus"]), "bogus");
    assert_clean_failure(
        &deeplight(&["view", "--effect", "off", "--compare", "ss"]),
        "--compare ss",
    );
    assert_clean_failure(&deeplight(&["--compare", "ours"]), "--compare ours");
    assert_clean_failure(&deeplight(&["--effect", "sss", "--compare", "ss"]), "SSS");
    // The live reference is the viewer's; headless it points to `reference`.
    assert_clean_failure(
        &deeplight(&argv(
            "render --view-mode reference --out {}",
            &[&d.join("out.png")],
        )),
        "deeplight reference",
    );
    // Nothing was written by any failing command.
    assert!(!d.join("out.png").exists());
}

/// The live reference through the window converges to the CLI's ground
/// truth: the coarse image and the power-of-two refinements the tracer
/// wrote (--reference-out) of the still scene are compared with a dense
/// `deeplight reference` of the same frame; the error falls from the
/// coarse image to the first refinement to 32 spp.
#[test]
fn viewer_reference_converges_to_the_cli_reference() {
    let dir = TempDir::new("cli-view-converge");
    let live = dir.path("live");
    let scene = scene_file("static.toml");
    let o = deeplight_under_xvfb(
        "640x480x24",
        &argv(
            "--scene {} --effect ao --view-mode reference --size 96x72 --exit-at-spp 32 \
             --reference-out {}",
            &[&scene, &live],
        ),
    );
    assert_ok(&o);
    let dense = dir.path("dense.exr");
    assert_ok(&deeplight(&argv(
        "reference --scene {} --effect ao --size 96x72 --spp 512 --seed 7 --out {}",
        &[&scene, &dense],
    )));
    let truth = deeplight::eval::run::read_rgb_exr(&dense).unwrap();
    let rmse = |path: &Path| {
        let img = deeplight::eval::run::read_rgb_exr(path)
            .unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        assert_eq!((img.width, img.height), (96, 72));
        let sum: f64 = img
            .data
            .iter()
            .zip(&truth.data)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum();
        (sum / img.data.len() as f64).sqrt()
    };
    // The refinements the frame loop saw (a fast pass may be skipped).
    let mut written: Vec<(u32, f64)> = std::fs::read_dir(&live)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "exr"))
        .map(|p| {
            let name = p.file_name().unwrap().to_str().unwrap().to_string();
            let spp = name
                .strip_prefix("reference-")
                .and_then(|n| n.strip_suffix("spp.exr"))
                .unwrap_or_else(|| panic!("unexpected file {name}"))
                .parse()
                .unwrap();
            (spp, rmse(&p))
        })
        .collect();
    written.sort_by_key(|w| w.0);
    let report = format!("(spp, RMSE): {written:?}");
    assert_eq!(written[0].0, 0, "no coarse image: {report}");
    assert!(written.len() >= 3, "too few refinements: {report}");
    let (coarse, first, last) = (written[0], written[1], written[written.len() - 1]);
    assert!(last.0 >= 32, "{report}");
    assert!(
        coarse.1 > first.1,
        "the coarse image is not the worst: {report}"
    );
    // Monte Carlo: the error falls as 1/sqrt(spp) (with some slack).
    let expected = first.1 * (first.0 as f64 / last.0 as f64).sqrt();
    assert!(
        last.1 < 1.3 * expected && last.1 < first.1,
        "no convergence: {report}"
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("reference: 1 restarts"),
        "a still view restarted: {out}"
    );
}

/// `--view-mode error`: the scene shows the FLIP map of the learned AO
/// against the live reference in false colour. The printed mean is the
/// eval's FLIP of the same two images (the headless render's effect buffer
/// and the reference the viewer wrote), and the window's pixels are that
/// map's colours.
#[test]
fn viewer_error_map_is_the_flip_of_the_method_against_the_reference() {
    let dir = TempDir::new("cli-view-error");
    let live = dir.path("live");
    let shot = dir.path("shot.png");
    let scene = scene_file("static.toml");
    // 600 px wide: the panel docks (300 px) and the scene is the other 300.
    let o = deeplight_under_xvfb(
        "800x600x24",
        &argv(
            "--scene {} --effect ao --samples 6000 --view-mode error --size 600x160 \
             --exit-at-spp 16 --reference-out {} --screenshot {}",
            &[&scene, &live, &shot],
        ),
    );
    assert_ok(&o);
    let line = stdout_line(&o, "error map: mean FLIP ");
    let words: Vec<&str> = line.split_whitespace().collect();
    let mean: f64 = words[4].parse().unwrap();
    let spp: u32 = words[9].parse().unwrap();
    assert!(spp >= 16, "{line}");
    assert!(mean > 0.0 && mean < 0.5, "{line}");

    let effect = dir.path("effect.exr");
    assert_ok(&deeplight(&argv(
        "render --scene {} --effect ao --samples 6000 --size 300x160 --out {} --exr {}",
        &[&scene, &dir.path("render.png"), &effect],
    )));
    let rgba = |path: &Path| -> Vec<f32> {
        let img = deeplight::eval::run::read_rgb_exr(path).unwrap();
        assert_eq!((img.width, img.height), (300, 160), "{}", path.display());
        img.data
            .chunks_exact(3)
            .flat_map(|c| [c[0], c[1], c[2], 1.0])
            .collect()
    };
    let method = rgba(&effect);
    let reference = rgba(&live.join("error-map-reference.exr"));
    // Visible surface: where the reference sees any occlusion-free sky.
    let position_id: Vec<f32> = reference
        .chunks_exact(4)
        .flat_map(|p| [0.0, 0.0, 0.0, if p[0] > 0.0 { 1.0 } else { 0.0 }])
        .collect();
    let map = deeplight::viewer::error_map::error_map(300, 160, &method, &reference, &position_id)
        .unwrap();
    assert!(
        (map.mean_flip - mean).abs() < 0.1 * mean,
        "viewer mean FLIP {mean} vs {} recomputed",
        map.mean_flip
    );
    let s = image::open(&shot).unwrap().to_rgb8();
    assert_eq!(s.dimensions(), (600, 160));
    let (mut surface, mut close) = (0, 0);
    for y in 0..160 {
        for x in 0..300 {
            if position_id[(y * 300 + x) * 4 + 3] == 0.0 {
                continue;
            }
            surface += 1;
            let want = &map.rgba[(y * 300 + x) * 4..][..3];
            let got = s.get_pixel(300 + x as u32, y as u32).0;
            if got
                .iter()
                .zip(want)
                .all(|(g, w)| (*g as f32 - w * 255.0).abs() <= 12.0)
            {
                close += 1;
            }
        }
    }
    assert!(surface > 10_000, "{surface} surface pixels");
    assert!(
        close as f64 > 0.9 * surface as f64,
        "{close} of {surface} surface pixels show the recomputed map's colour"
    );
}
