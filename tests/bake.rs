//! The dataset baker: a tiny bake is valid, reproducible byte for byte,
//! seed-dependent and resumable; bad input fails cleanly.

use deeplight::bake::baker::{bake, BakeOptions, Manifest};
use deeplight::net::{Effect, ObjectRecord};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

fn tmp(tag: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("deeplight-bake-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn options(effect: Effect, out: &Path, seed: u64) -> BakeOptions {
    BakeOptions {
        effect,
        mesh_dirs: vec![],
        procedural: 2,
        out: out.to_path_buf(),
        points: 300,
        spp: 4,
        seed,
        split: [0.5, 0.5, 0.0],
        envmaps: vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/envmaps/studio.exr")],
        point_light_probability: 0.5,
        ground_sizes: [2.0, 2.0],
        ground_patch: 2.0,
        ao_radius: 0.1,
        max_meshes: 0,
    }
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.join("objects"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn tiny_bakes_are_valid_reproducible_and_resumable() {
    let cancel = AtomicBool::new(false);
    for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
        let a = tmp(&format!("a-{}", effect.name()));
        let s = bake(&options(effect, &a, 1), &cancel).unwrap();
        assert_eq!(s.baked, 2, "{:?}", s.skipped);
        let m = Manifest::read(&a).unwrap();
        let mut hidden = 0;
        assert_eq!(m.objects.len(), 2);
        assert_eq!(m.files(&a, "train").len() + m.files(&a, "val").len(), 2);
        for o in &m.objects {
            let r = ObjectRecord::read(&a.join(&o.file)).unwrap();
            assert_eq!(r.len(), 300);
            assert_eq!(r.effect, effect);
            // Points lie on the object or the ground.
            assert!(r
                .positions
                .iter()
                .zip(&r.on_object)
                .all(|(p, &obj)| obj == 1.0 || p.y.abs() < 1e-6));
            assert!(r
                .positions
                .iter()
                .all(|p| p.y >= -1e-4 && p.y <= 1.0 + 1e-4));
            assert!(r.on_object.contains(&1.0) && r.on_object.contains(&0.0));
            // The exposure flag of every point; an object standing on open
            // ground is mostly seen.
            assert_eq!(r.exposed.len(), r.len());
            assert!(r.exposed.iter().all(|&e| e == 0.0 || e == 1.0));
            let seen = r.exposed.iter().filter(|&&e| e == 1.0).count();
            assert!(seen > r.len() * 3 / 4, "{seen} of {} exposed", r.len());
            hidden += r.len() - seen;
            assert_eq!(r.metadata["exposure_rays"], "64");
            if effect != Effect::Ao {
                assert!(r.direct.iter().any(|d| d.x > 0.0), "no direct light at all");
            }
            if effect == Effect::Sss {
                assert!(r
                    .label
                    .iter()
                    .zip(&r.on_object)
                    .any(|(l, &o)| o == 1.0 && l[0] > 0.0));
            }
        }
        assert_eq!(s.hidden_points, hidden);
        // Same seed: byte-identical; other seed: different.
        let b = tmp(&format!("b-{}", effect.name()));
        bake(&options(effect, &b, 1), &cancel).unwrap();
        assert!(files(&a) == files(&b), "same seed, different bytes");
        let c = tmp(&format!("c-{}", effect.name()));
        bake(&options(effect, &c, 2), &cancel).unwrap();
        assert!(files(&a) != files(&c), "another seed, same bytes");
        // Resume: delete one object, rerun: it is re-baked, the other reused,
        // and the result equals the uninterrupted bake.
        std::fs::remove_file(b.join("objects/000001.safetensors")).unwrap();
        let s = bake(&options(effect, &b, 1), &cancel).unwrap();
        assert_eq!((s.baked, s.reused), (1, 1));
        assert!(files(&a) == files(&b), "resumed bake differs");
        for d in [a, b, c] {
            std::fs::remove_dir_all(d).unwrap();
        }
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let cancel = AtomicBool::new(false);
    let out = tmp("bad");
    let mut o = options(Effect::Ao, &out, 1);
    o.mesh_dirs = vec![out.join("no-such-folder")];
    let e = bake(&o, &cancel).unwrap_err().to_string();
    assert!(e.contains("no-such-folder"), "{e}");
    let empty = tmp("empty");
    std::fs::create_dir_all(&empty).unwrap();
    o.mesh_dirs = vec![empty.clone()];
    let e = bake(&o, &cancel).unwrap_err().to_string();
    assert!(e.contains("no .obj"), "{e}");
    // A corrupt mesh in the pool is skipped with a reason, not a crash.
    std::fs::write(empty.join("bad.obj"), b"\xff\xfe garbage").unwrap();
    let s = bake(&o, &cancel).unwrap();
    assert_eq!(s.skipped.len(), 1);
    assert!(s.skipped[0].1.contains("bad.obj"), "{:?}", s.skipped);
    // A corrupt dataset file is an error naming it.
    let f = out.join("objects/000000.safetensors");
    std::fs::write(&f, b"junk").unwrap();
    assert!(ObjectRecord::read(&f)
        .unwrap_err()
        .to_string()
        .contains("000000.safetensors"));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&empty);
}
