//! The fixtures of tests/bad_input.rs: scene and mesh files, environment-map
//! bytes, a tiny dataset and edited weights files.

use super::*;

pub(super) fn asset(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(rel)
        .to_str()
        .unwrap()
        .to_string()
}

pub(super) const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
pub(super) const POINT_LIGHT: &str =
    "[light]\nkind = \"point\"\nposition = [1.0, 2.0, 1.0]\nintensity = [10.0, 10.0, 10.0]\n";

/// A valid scene file around `object` (the `[object]` keys) and `light`.
pub(super) fn scene_text(object: &str, light: &str) -> String {
    format!(
        "ao_radius = 0.1\n[object]\n{object}\nalbedo = [0.8, 0.8, 0.8]\n[ground]\nsize = 4.0\n\
         albedo = [0.5, 0.5, 0.5]\n{light}[camera]\nposition = [0.0, 0.6, 2.2]\n\
         target = [0.0, 0.4, 0.0]\nfov_y_deg = 40.0\n"
    )
}

/// `deeplight scene export` of `scene` (parses and loads everything, no GPU);
/// the output must not appear when the command fails.
pub(super) fn export(dir: &Path, scene: &str) -> (Output, PathBuf) {
    let out = dir.join("export.obj");
    let o = deeplight(&argv("scene export --scene {} --out {}", &[&scene, &out]));
    (o, out)
}

#[track_caller]
pub(super) fn export_fails(dir: &Path, scene: &str, needles: &[&str]) {
    let (o, out) = export(dir, scene);
    for n in needles {
        assert_clean_failure(&o, n);
    }
    assert!(!out.exists(), "{} was written", out.display());
}

pub(super) fn envmap_scene(dir: &Path, file: &str, bytes: &[u8]) -> String {
    write(dir, "tri.obj", TRIANGLE);
    write(dir, file, bytes);
    write(
        dir,
        &format!("{file}.toml"),
        scene_text(
            "mesh = \"tri.obj\"",
            &format!("[light]\nkind = \"envmap\"\npath = \"{file}\"\n"),
        ),
    )
}

pub(super) fn exr_bytes(dir: &Path, channels: &[&str]) -> Vec<u8> {
    use exr::prelude::*;
    let p = dir.join(format!("tmp-{}.exr", channels.join("")));
    match channels {
        ["Y"] => Image::from_channels(
            (8, 4),
            SpecificChannels::build()
                .with_channel("Y")
                .with_pixel_fn(|_| (0.5_f32,)),
        )
        .write()
        .to_file(&p)
        .unwrap(),
        ["R", "G"] => Image::from_channels(
            (8, 4),
            SpecificChannels::build()
                .with_channel("R")
                .with_channel("G")
                .with_pixel_fn(|_| (0.5_f32, 0.25_f32)),
        )
        .write()
        .to_file(&p)
        .unwrap(),
        _ => unreachable!(),
    }
    let b = std::fs::read(&p).unwrap();
    std::fs::remove_file(&p).unwrap();
    b
}

/// A small valid Radiance HDR file.
pub(super) fn hdr_bytes(dir: &Path) -> Vec<u8> {
    let p = dir.join("tmp.hdr");
    image::Rgb32FImage::from_pixel(16, 8, image::Rgb([1.0, 0.5, 0.25]))
        .save(&p)
        .unwrap();
    let b = std::fs::read(&p).unwrap();
    std::fs::remove_file(&p).unwrap();
    b
}

/// Replaces the data and display windows of an EXR header with `w` x `h`.
pub(super) fn exr_with_window(mut bytes: Vec<u8>, w: i32, h: i32) -> Vec<u8> {
    for attr in [&b"dataWindow\0box2i\0"[..], &b"displayWindow\0box2i\0"[..]] {
        let at = bytes
            .windows(attr.len())
            .position(|x| x == attr)
            .expect("window attribute")
            + attr.len()
            + 4;
        bytes[at + 8..at + 12].copy_from_slice(&(w - 1).to_le_bytes());
        bytes[at + 12..at + 16].copy_from_slice(&(h - 1).to_le_bytes());
    }
    bytes
}

/// A tiny AO dataset baked once per test run (procedural shapes, a few
/// samples: the labels need not be accurate, only valid).
pub(super) fn dataset() -> &'static Path {
    static DATA: OnceLock<PathBuf> = OnceLock::new();
    DATA.get_or_init(|| {
        let p =
            std::env::temp_dir().join(format!("deeplight-bad-input-data-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        assert_ok(&deeplight(&argv(
            "bake --effect ao --procedural 3 --points 1500 --spp 4 --split 0.34,0.33,0.33 --out {}",
            &[&p],
        )));
        p
    })
}

/// A copy of the dataset that a test may break.
pub(super) fn dataset_copy(dir: &Path) -> PathBuf {
    let src = dataset();
    let dst = dir.join("data");
    std::fs::create_dir_all(dst.join("objects")).unwrap();
    std::fs::copy(src.join("manifest.json"), dst.join("manifest.json")).unwrap();
    for e in std::fs::read_dir(src.join("objects")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dst.join("objects").join(e.file_name())).unwrap();
    }
    dst
}

pub(super) fn object_files(data: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(data.join("objects"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// A copy of the shipped AO weights with tensors or metadata edited.
pub(super) fn edited_weights(
    dir: &Path,
    name: &str,
    edit: impl FnOnce(
        &mut deeplight::util::tensorfile::TensorMap,
        &mut std::collections::BTreeMap<String, String>,
    ),
) -> String {
    let (mut t, mut m) = read_tensors(Path::new(&asset("weights/ao.safetensors"))).unwrap();
    edit(&mut t, &mut m);
    let p = dir.join(name);
    write_tensors(&p, &t, &m).unwrap();
    p.to_str().unwrap().to_string()
}

/// The arguments `render --out PNG ARGS`.
pub(super) fn render_args<'a>(png: &'a str, args: &[&'a str]) -> Vec<&'a str> {
    [&["render", "--out", png], args].concat()
}
