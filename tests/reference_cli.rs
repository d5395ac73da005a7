//! `deeplight reference` and `deeplight bench trace` end to end: outputs,
//! bad input (one-line errors, non-zero exit, nothing written) and Ctrl-C
//! (exit 130, no output file). No GPU is needed.

mod common;

// Without the validation layers, as these tests have always run.
use common::cli::{
    argv, assert_clean_failure, assert_ok, deeplight_unvalidated as deeplight, interrupt, stderr,
};
use common::{assets, scene_file, TempDir, EFFECT_SCENES};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

/// A scene file in `dir` with the shipped T-rex and the given `[light]` body.
fn write_scene(dir: &TempDir, name: &str, light: &str) -> String {
    let mesh = assets().join("meshes").join("trex.obj");
    let text = format!(
        "[object]\nmesh = {mesh:?}\nalbedo = [0.5, 0.5, 0.5]\n\n[ground]\nsize = 4.0\nalbedo = [0.5, 0.5, 0.5]\n\n\
         [light]\n{light}\n\n[camera]\nposition = [1.8, 0.9, 1.6]\ntarget = [0.0, 0.35, 0.0]\nfov_y_deg = 40.0\n"
    );
    let p = dir.path(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

fn read_exr(path: &Path) -> (usize, usize, Vec<[f32; 3]>) {
    use exr::prelude::*;
    let img = read_first_rgba_layer_from_file(
        path,
        |res, _| (res.width(), vec![[0.0f32; 3]; res.width() * res.height()]),
        |(w, px): &mut (usize, Vec<[f32; 3]>),
         pos: Vec2<usize>,
         (r, g, b, _a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = [r, g, b];
        },
    )
    .unwrap();
    let size = img.layer_data.size;
    (
        size.width(),
        size.height(),
        img.layer_data.channel_data.pixels.1,
    )
}

#[test]
fn reference_writes_exr_and_png_for_every_effect() {
    let dir = TempDir::new("ok");
    for (scene, effect) in [
        ("default.toml", "ao"),
        ("default.toml", "gi"),
        ("default.toml", "radiance"),
        ("envmap.toml", "sss"),
    ] {
        let exr = dir.path(&format!("{effect}.exr"));
        let png = dir.path(&format!("{effect}.png"));
        let o = deeplight(&argv(
            "reference --scene {} --frame 2 --effect {} --spp 2 --size 24x16 --out {} --png {}",
            &[&scene_file(scene), &effect, &exr, &png],
        ));
        assert!(o.status.success(), "{effect}: {}", stderr(&o));
        assert!(png.is_file());
        let (w, h, px) = read_exr(&exr);
        assert_eq!((w, h), (24, 16));
        assert!(px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
        assert!(px.iter().any(|p| p[0] > 0.0), "{effect}: all black");
        // Some pixels see nothing (the sky) and are exactly 0.
        assert!(px.contains(&[0.0; 3]), "{effect}: no empty pixel");
        if effect == "ao" {
            assert!(px
                .iter()
                .all(|p| p[0] == p[1] && p[1] == p[2] && p[0] <= 1.0));
        }
    }
    assert!(std::fs::read_dir(&dir.0).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .contains(".tmp-")));
}

#[test]
fn reference_bad_input_is_a_one_line_error() {
    let dir = TempDir::new("bad");
    let out = dir.path("o.exr");
    let o = out.to_str().unwrap();
    // `deeplight reference --out OUT --size 8x8 EXTRA`.
    let run = |extra: &[&str]| {
        let fixed = ["reference", "--out", o, "--size", "8x8"];
        deeplight(&[&fixed[..], extra].concat())
    };
    // clap errors are several lines (usage); check the essentials.
    let e = run(&["--effect", "foo", "--spp", "4"]);
    assert!(
        !e.status.success() && stderr(&e).contains("invalid value 'foo'"),
        "{}",
        stderr(&e)
    );
    assert!(!stderr(&e).contains("panicked"));
    let e = deeplight(&argv(
        "reference --effect ao --spp 4 --size 0x0 --out {}",
        &[&o],
    ));
    assert!(
        !e.status.success() && stderr(&e).contains("at least 1"),
        "{}",
        stderr(&e)
    );
    assert_clean_failure(&run(&["--effect", "ao", "--spp", "0"]), "--spp 0");
    let e = deeplight(&argv("reference --effect ao --spp 4 --out x.png", &[]));
    assert_clean_failure(&e, "expected a .exr file");
    assert_clean_failure(
        &run(&["--effect", "ao", "--spp", "4", "--png", "x.jpg"]),
        "expected a .png file",
    );
    // sss on a scene without a medium.
    assert_clean_failure(
        &run(&["--effect", "sss", "--spp", "4"]),
        "needs an object with a medium",
    );
    // gi / sss / radiance without light.
    let dark = write_scene(
        &dir,
        "dark.toml",
        "kind = \"point\"\nposition = [1.0, 2.0, 1.0]\nintensity = [0.0, 0.0, 0.0]",
    );
    for effect in ["gi", "radiance"] {
        assert_clean_failure(
            &run(&["--scene", &dark, "--effect", effect, "--spp", "4"]),
            "gives none",
        );
    }
    let envmap = assets().join("envmaps").join("studio.exr");
    let black = write_scene(
        &dir,
        "black.toml",
        &format!(
            "kind = \"envmap\"\npath = {:?}\nscale = 0.0",
            envmap.to_string_lossy()
        ),
    );
    assert_clean_failure(
        &run(&["--scene", &black, "--effect", "gi", "--spp", "4"]),
        "gives none",
    );
    // AO needs no light.
    let ok = run(&["--scene", &dark, "--effect", "ao", "--spp", "1"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    std::fs::remove_file(&out).unwrap();
    // A missing scene names the file.
    assert_clean_failure(
        &run(&["--scene", "/no/such.toml", "--effect", "ao", "--spp", "1"]),
        "/no/such.toml",
    );
    assert!(!out.exists(), "nothing may be written on error");
    // bench trace rejects zero samples.
    assert_clean_failure(
        &deeplight(&["bench", "trace", "--ao-spp", "0"]),
        "at least 1",
    );
}

#[test]
fn ctrl_c_stops_cleanly_without_writing() {
    let dir = TempDir::new("sigint");
    let out = dir.path("long.exr");
    // An old output must survive the interrupted run.
    std::fs::write(&out, b"old").unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_deeplight"))
        .args([
            "reference",
            "--effect",
            "radiance",
            "--spp",
            "256",
            "--size",
            "1024x1024",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // The first stderr line is printed once the handler is installed.
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    assert!(line.starts_with("deeplight reference:"), "{line}");
    interrupt(child.id());
    let status = child.wait().unwrap();
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    assert_eq!(status.code(), Some(130), "{rest}");
    assert!(rest.contains("error: interrupted"), "{rest}");
    assert_eq!(std::fs::read(&out).unwrap(), b"old");
    let leftovers: Vec<_> = std::fs::read_dir(&dir.0)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
}

/// `render --method ss --exr` writes the screen-space baseline's effect
/// buffer in the reference's units (not the shaded image): over the pixels
/// the reference sees, its mean is within a factor 2.5 of the reference's
/// (screen space misses what is off screen, so not equal), and clearly
/// closer to it than the radiance image's.
#[test]
fn screen_space_exr_is_the_effect_in_reference_units() {
    let dir = TempDir::new("ref-ss-units");
    for (scene, effect) in EFFECT_SCENES {
        let (scene, effect) = (scene_file(scene), effect.name());
        let ss = dir.path(&format!("ss-{effect}.exr"));
        let radiance = dir.path(&format!("radiance-{effect}.exr"));
        let reference = dir.path(&format!("ref-{effect}.exr"));
        let png = dir.path("x.png");
        let o = deeplight(&argv(
            "render --scene {} --effect {} --method ss --size 64x64 --out {} --exr {} \
             --radiance-exr {}",
            &[&scene, &effect, &png, &ss, &radiance],
        ));
        assert!(o.status.success(), "{}", stderr(&o));
        let o = deeplight(&argv(
            "reference --scene {} --effect {} --spp 64 --size 64x64 --out {}",
            &[&scene, &effect, &reference],
        ));
        assert!(o.status.success(), "{}", stderr(&o));
        let (_, _, r) = read_exr(&reference);
        let (_, _, s) = read_exr(&ss);
        let (_, _, l) = read_exr(&radiance);
        let seen: Vec<usize> = (0..r.len())
            .filter(|&i| r[i].iter().any(|&v| v > 0.0))
            .collect();
        assert!(
            seen.len() > 200,
            "{effect}: the reference sees {} pixels",
            seen.len()
        );
        let mean = |px: &[[f32; 3]]| {
            seen.iter()
                .map(|&i| px[i].iter().sum::<f32>() as f64 / 3.0)
                .sum::<f64>()
                / seen.len() as f64
        };
        let (mr, ms, ml) = (mean(&r), mean(&s), mean(&l));
        eprintln!("{effect}: reference {mr:.4}, ss effect {ms:.4}, radiance {ml:.4}");
        // Within a factor 2.5 (SSGI sees only what is on screen: on this
        // scene it finds about half the indirect light).
        let off = (ms / mr).ln().abs();
        assert!(
            off < 2.5f64.ln(),
            "{effect}: ss effect mean {ms} vs reference {mr} (x{:.2})",
            ms / mr
        );
        if effect == "sss" {
            // SSS is radiance on the object, so there the two images agree
            // by definition; but the effect buffer holds nothing else (the
            // ground is 0, as in the reference) and the shaded image does.
            let unseen = |px: &[[f32; 3]]| {
                (0..r.len())
                    .filter(|&i| r[i] == [0.0; 3])
                    .map(|i| px[i].iter().sum::<f32>() as f64)
                    .sum::<f64>()
            };
            assert_eq!(
                unseen(&s),
                0.0,
                "sss: the effect buffer has light off the object"
            );
            assert!(unseen(&l) > 1.0, "sss: the radiance image has no ground");
        } else {
            // The radiance image is in other units: it must not pass for the effect.
            assert!(
                (ml / mr).ln().abs() > off + 0.3,
                "{effect}: the radiance ({ml}) is as close to the reference ({mr}) as the effect ({ms})"
            );
        }
    }
}

/// `bench ground-falloff`: one row per distance band (the last open-ended),
/// the share of the ground's GI beyond each band's end falling to 0; edges
/// that do not ascend and zero samples are clean errors.
#[test]
fn ground_falloff_prints_one_row_per_band_and_rejects_bad_edges() {
    let o = deeplight(&argv(
        "bench ground-falloff --points 300 --spp 16 --edges 0,0.5,1",
        &[],
    ));
    assert_ok(&o);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let rows: Vec<&str> = text.lines().filter(|l| l.contains('|')).skip(1).collect();
    assert_eq!(rows.len(), 3, "{text}");
    let shares: Vec<f64> = rows
        .iter()
        .map(|r| {
            let last = r.rsplit('|').next().unwrap().trim().trim_end_matches('%');
            last.parse().unwrap()
        })
        .collect();
    assert!(shares.windows(2).all(|w| w[0] >= w[1]), "{text}");
    assert!(shares[0] > 0.0 && shares[2].abs() < 1e-9, "{text}");
    for (args, needle) in [("--edges 1,0.5", "--edges"), ("--spp 0", "at least 1")] {
        let line = format!("bench ground-falloff {args}");
        assert_clean_failure(&deeplight(&argv(&line, &[])), needle);
    }
}

/// `bench env-lights`: one row per light count and the map's row; the
/// lights without occlusion carry the map's irradiance (texel-integrated
/// median cut); a scene lit by a point light and a count of 0 are clean
/// errors.
#[test]
fn env_lights_prints_one_row_per_count_and_rejects_a_point_light() {
    let envmap = scene_file("envmap.toml");
    let o = deeplight(&argv(
        "bench env-lights --scene {} --points 200 --spp 16 --counts 4,8",
        &[&envmap],
    ));
    assert_ok(&o);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let rows: Vec<Vec<String>> = text
        .lines()
        .filter(|l| l.contains('|'))
        .skip(1)
        .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
        .collect();
    assert_eq!(rows.len(), 3, "{text}");
    assert_eq!(
        (rows[0][0].as_str(), rows[2][0].as_str()),
        ("4", "map"),
        "{text}"
    );
    let vs_map: f64 = rows[1][2].trim_end_matches('%').parse().unwrap();
    assert!(
        vs_map.abs() < 10.0,
        "8 lights vs the map: {vs_map}%\n{text}"
    );
    for (args, needle) in [
        (String::new(), "not an environment map"),
        (
            format!("--scene {} --counts 0", envmap.display()),
            "at least 1",
        ),
    ] {
        let line = format!("bench env-lights {args}");
        assert_clean_failure(&deeplight(&argv(&line, &[])), needle);
    }
}
