//! Training end to end on a synthetic object: the loss of a single object
//! falls to near zero (the network can fit), for every effect.

use candle_core::DType;
use deeplight::net::features::Prepared;
use deeplight::net::{Effect, NetConfig, Network, ObjectRecord, TrainOptions, Trainer, Variant};
use deeplight::util::rng::Pcg32;
use glam::Vec3;
use std::collections::BTreeMap;

/// A sphere resting on a ground patch, with a smooth synthetic label that
/// depends on the normal and on the distance to the contact point.
pub fn synthetic_object(effect: Effect, n: usize, seed: u64) -> ObjectRecord {
    let mut r = Pcg32::new(seed, 1);
    let mut rec = ObjectRecord {
        effect,
        positions: vec![],
        normals: vec![],
        albedo: vec![],
        direct: vec![],
        medium: vec![],
        on_object: vec![],
        label: vec![],
        exposed: vec![],
        // The ground patch's side, as the baker records it (the occlusion
        // input's sample area).
        metadata: BTreeMap::from([("ground_size".to_string(), "1.2".to_string())]),
    };
    for i in 0..n {
        let (p, nrm, obj) = if i % 3 != 0 {
            let d = loop {
                let d = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 2.0 - 1.0;
                if d.length_squared() <= 1.0 && d.length_squared() > 1e-4 {
                    break d.normalize();
                }
            };
            (d * 0.3 + Vec3::Y * 0.3, d, 1.0)
        } else {
            (
                Vec3::new(r.next_f32() - 0.5, 0.0, r.next_f32() - 0.5) * 1.2,
                Vec3::Y,
                0.0,
            )
        };
        let contact = (-(p.x * p.x + p.z * p.z) / 0.05).exp() * (1.0 - obj);
        let ao = (0.55 + 0.4 * nrm.y - 0.4 * contact).clamp(0.0, 1.0);
        let direct = Vec3::splat(2.0 * nrm.y.max(0.0) + 0.1);
        rec.positions.push(p);
        rec.normals.push(nrm);
        rec.albedo.push(Vec3::new(0.8, 0.5, 0.2));
        rec.direct.push(direct);
        rec.medium.push([0.1, 0.2, 0.3, 1.0, 1.0, 1.0, 1.3]);
        rec.on_object.push(obj);
        rec.exposed.push(1.0);
        rec.label.push(match effect {
            Effect::Ao => [ao, 0.0, 0.0],
            _ => [ao * 0.8, ao * 0.5, ao * 0.2],
        });
    }
    rec
}

#[test]
fn a_single_object_is_fitted() {
    for (effect, variant) in [
        (Effect::Ao, Variant::Ours),
        (Effect::Gi, Variant::Ours),
        (Effect::Ao, Variant::TwoDOnly),
        (Effect::Ao, Variant::ThreeDOnly),
    ] {
        let rec = synthetic_object(effect, 1500, 1);
        let options = TrainOptions {
            r0_range: (0.04, 0.04),
            max_queries: 400,
            lr: 0.005,
            ..Default::default()
        };
        let mut t = Trainer::new(NetConfig::new(effect, variant), options, DType::F32).unwrap();
        let first = t.evaluate(std::slice::from_ref(&rec), 0.04).unwrap();
        let mut losses = Vec::new();
        for _ in 0..100 {
            losses.push(t.step(&rec).unwrap());
        }
        let last = t.evaluate(std::slice::from_ref(&rec), 0.04).unwrap();
        let tail: f32 = losses[80..].iter().sum::<f32>() / 20.0;
        eprintln!(
            "{effect:?} {variant:?}: train {} -> {tail}, eval {first} -> {last}",
            losses[0]
        );
        assert!(
            losses.iter().all(|l| l.is_finite()),
            "{effect:?} {variant:?}: non-finite loss"
        );
        assert!(
            tail < 0.1 * losses[0] && last < 0.2 * first,
            "{effect:?} {variant:?}: training loss {} -> {tail}, eval {first} -> {last}",
            losses[0]
        );
    }
}

#[test]
fn hidden_points_are_queries_but_not_targets() {
    // Points hidden inside the geometry keep their place in the cloud and
    // among the queries (the batch statistics see them, as the renderer's
    // do), but their labels do not count: scrambling them changes neither
    // the loss nor the first step's update.
    let rec = synthetic_object(Effect::Ao, 1500, 3);
    let mut hidden = rec.clone();
    for i in (0..hidden.len()).step_by(3) {
        hidden.exposed[i] = 0.0;
    }
    let mut scrambled = hidden.clone();
    for i in (0..scrambled.len()).step_by(3) {
        scrambled.label[i][0] = 1.0 - scrambled.label[i][0];
    }
    let options = TrainOptions {
        r0_range: (0.04, 0.04),
        max_queries: 400,
        ..Default::default()
    };
    let trainer = || {
        Trainer::new(
            NetConfig::new(Effect::Ao, Variant::Ours),
            options.clone(),
            DType::F32,
        )
        .unwrap()
    };
    let loss = |r: &ObjectRecord| trainer().evaluate(std::slice::from_ref(r), 0.04).unwrap();
    // Equal up to the order of the parallel sums (threads shared with
    // other tests); a counted scramble moves the loss by far more.
    let close = |a: f32, b: f32| (a - b).abs() <= 1e-4 * a.abs().max(b.abs());
    let (l_hidden, l_scrambled) = (loss(&hidden), loss(&scrambled));
    assert!(close(l_hidden, l_scrambled), "{l_hidden} vs {l_scrambled}");
    // The same scramble on exposed points does count.
    let mut scrambled_exposed = scrambled.clone();
    scrambled_exposed.exposed = rec.exposed.clone();
    assert!(loss(&scrambled_exposed) > loss(&rec));
    let (mut a, mut b) = (trainer(), trainer());
    a.step(&hidden).unwrap();
    b.step(&scrambled).unwrap();
    let (after_a, after_b) = (a.step(&hidden).unwrap(), b.step(&hidden).unwrap());
    assert!(close(after_a, after_b), "{after_a} vs {after_b}");
    // Every point hidden: nothing to fit, a zero loss (not NaN).
    let mut none = rec.clone();
    none.exposed.iter_mut().for_each(|e| *e = 0.0);
    assert_eq!(loss(&none), 0.0);
}

mod weights_file {
    use super::{outputs, synthetic_object};
    use candle_core::DType;
    use deeplight::net::features::prepare;
    use deeplight::net::weights::{export, load};
    use deeplight::net::{Effect, NetConfig, TrainOptions, Trainer, Variant};
    use deeplight::util::tensorfile::{read_tensors, write_tensors};
    use std::collections::BTreeMap;

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    #[test]
    fn export_load_round_trip_and_bad_files() {
        let dir = std::env::temp_dir().join(format!("deeplight-weights-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rec = synthetic_object(Effect::Gi, 1200, 2);
        let options = TrainOptions {
            r0_range: (0.05, 0.05),
            max_queries: 300,
            ..Default::default()
        };
        let mut t = Trainer::new(
            NetConfig::new(Effect::Gi, Variant::Ours),
            options,
            DType::F32,
        )
        .unwrap();
        for _ in 0..20 {
            t.step(&rec).unwrap();
        }
        let cfg = t.net.config.clone();
        let p = prepare(&cfg, &rec, 0.05, 300, 0.0, DType::F32).unwrap();
        let before: Vec<f32> = outputs(&t.net, &p);
        let path = dir.join("gi.safetensors");
        let mut extra = BTreeMap::new();
        extra.insert("training_command".to_string(), "test".to_string());
        export(&t.net, &t.params, &path, &extra).unwrap();
        // Folding preserves the outputs.
        let folded: Vec<f32> = outputs(&t.net, &p);
        assert!(
            max_diff(&before, &folded) < 1e-4,
            "fold changed outputs by {}",
            max_diff(&before, &folded)
        );
        // The loaded network computes the same, and re-exports bit-identically.
        let loaded = load(&path, Some((Effect::Gi, Variant::Ours))).unwrap();
        assert_eq!(loaded.metadata["training_command"], "test");
        let after: Vec<f32> = outputs(&loaded.net, &p);
        assert_eq!(before.len(), after.len());
        assert!(
            max_diff(&folded, &after) == 0.0,
            "loaded differs by {}",
            max_diff(&folded, &after)
        );
        let again = dir.join("again.safetensors");
        export(&loaded.net, &loaded.params, &again, &extra).unwrap();
        let (a, _) = read_tensors(&path).unwrap();
        let (b, _) = read_tensors(&again).unwrap();
        assert_eq!(a.len(), b.len());
        for (k, v) in &a {
            assert!(
                v.data
                    .iter()
                    .zip(&b[k].data)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{k} differs"
            );
        }

        // Bad files: wrong effect asked, truncated, wrong shape, NaN, missing tensor, wrong version.
        let err = |p: &std::path::Path, e: Option<(Effect, Variant)>| {
            load(p, e).err().map(|e| e.to_string()).unwrap_or_default()
        };
        assert!(err(&path, Some((Effect::Ao, Variant::Ours))).contains("ao"));
        let bytes = std::fs::read(&path).unwrap();
        let trunc = dir.join("trunc.safetensors");
        std::fs::write(&trunc, &bytes[..bytes.len() / 2]).unwrap();
        assert!(err(&trunc, None).contains("trunc.safetensors"));
        let (tensors, meta) = read_tensors(&path).unwrap();
        let variant = |edit: &dyn Fn(
            &mut deeplight::util::tensorfile::TensorMap,
            &mut BTreeMap<String, String>,
        ),
                       name: &str| {
            let (mut t2, mut m2) = (tensors.clone(), meta.clone());
            edit(&mut t2, &mut m2);
            let f = dir.join(name);
            write_tensors(&f, &t2, &m2).unwrap();
            err(&f, None)
        };
        let e = variant(
            &|t, _| {
                let x = t.get_mut("f2d.out.w").unwrap();
                x.shape = vec![4, 2];
            },
            "shape.safetensors",
        );
        assert!(e.contains("shape") && e.contains("f2d.out.w"), "{e}");
        let e = variant(
            &|t, _| {
                t.get_mut("f2d.out.b").unwrap().data[0] = f32::NAN;
            },
            "nan.safetensors",
        );
        assert!(e.contains("non-finite"), "{e}");
        let e = variant(
            &|t, _| {
                t.remove("f3d.conv0.bias");
            },
            "missing.safetensors",
        );
        assert!(e.contains("missing"), "{e}");
        let e = variant(
            &|_, m| {
                m.insert("architecture_version".into(), "0".into());
            },
            "version.safetensors",
        );
        assert!(e.contains("architecture version"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// The shipped weights load, validate and run (finite outputs).
#[test]
fn shipped_weights_load_and_run() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/weights");
    let variants = [
        ("", Variant::Ours),
        ("-2d-only", Variant::TwoDOnly),
        ("-3d-only", Variant::ThreeDOnly),
    ];
    for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
        for (suffix, variant) in variants {
            let file = format!("{}{suffix}.safetensors", effect.name());
            check_shipped(&dir.join(&file), &file, effect, variant);
        }
    }
}

/// The network's outputs on `p` (inference), flattened.
fn outputs(net: &Network, p: &Prepared) -> Vec<f32> {
    net.forward(&p.x0, &p.q, &p.geometry, false)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

fn check_shipped(path: &std::path::Path, file: &str, effect: Effect, variant: Variant) {
    use deeplight::net::features::prepare;
    use deeplight::net::weights::load;
    {
        let w = load(path, Some((effect, variant))).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            w.metadata.contains_key("training_command"),
            "{file}: no provenance"
        );
        let rec = synthetic_object(effect, 1500, 3);
        let p = prepare(&w.net.config, &rec, 0.04, 500, 0.0, DType::F32).unwrap();
        let out: Vec<f32> = outputs(&w.net, &p);
        assert!(
            out.iter().all(|v| v.is_finite()),
            "{file}: non-finite output"
        );
    }
}

/// No light at the points: the light scale is 0 (as the GPU's
/// `point_scale.comp`, so predictions times it are 0), while the light
/// inputs and labels are divided by 1 and stay finite.
#[test]
fn unlit_objects_have_zero_light_scale_and_finite_inputs() {
    use deeplight::net::features::{light_divisor, light_scale, prepare};
    assert_eq!(light_scale(&[]), 0.0);
    assert_eq!(light_scale(&[Vec3::ZERO; 4]), 0.0);
    assert_eq!(light_scale(&[Vec3::splat(f32::NAN)]), 0.0);
    assert_eq!(light_scale(&[Vec3::splat(f32::INFINITY)]), 0.0);
    assert_eq!(light_scale(&[Vec3::splat(2.0)]), 2.0);
    assert_eq!(light_divisor(0.0), 1.0);
    assert_eq!(light_divisor(0.5), 0.5);
    for effect in [Effect::Gi, Effect::Sss] {
        let mut rec = synthetic_object(effect, 600, 9);
        rec.direct.iter_mut().for_each(|d| *d = Vec3::ZERO);
        rec.label.iter_mut().for_each(|l| *l = [0.0; 3]);
        let config = NetConfig::new(effect, Variant::Ours);
        let p = prepare(&config, &rec, 0.05, 200, 0.0, DType::F32).unwrap();
        assert_eq!(p.scale, 0.0, "{effect:?}");
        let x0: Vec<f32> = p.x0.flatten_all().unwrap().to_vec1().unwrap();
        let fin = effect.point_inputs();
        // The light column (after the normal) is 0 for every point row.
        assert!(x0.chunks(fin).all(|row| row[3] == 0.0), "{effect:?}");
        assert!(x0.iter().all(|v| v.is_finite()), "{effect:?}");
        let target: Vec<f32> = p.target.flatten_all().unwrap().to_vec1().unwrap();
        assert!(target.iter().all(|&v| v == 0.0), "{effect:?}");
    }
}
