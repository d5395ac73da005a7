//! Issue 5: the per-point density (one KDE per point and level, what the
//! network uses) against the original per-(centre, neighbour) estimate, on
//! real objects of the mesh pool, surface-sampled like the bake: the ratio
//! of the two estimates over every pair of every convolution of the network
//! (f3D at r0 and the f2D gather), the effect on the outputs of a fixed
//! random-weight MC-conv layer, and the time of both estimators. Prints a
//! table (docs/training.md, "Per-point vs per-pair density"):
//!
//!   cargo test --test density_real -- --ignored --nocapture
//!
//! Ignored by default: a measurement, not a check (its asserts only guard
//! against non-finite values and empty runs).

use candle_core::{DType, Device, Tensor};
use deeplight::net::mcconv::McConv;
use deeplight::net::pairs::{kernel_width, normalised_density, PairList, Pairs};
use deeplight::net::{NetConfig, Params};
use deeplight::points::{sample_surface, PointHierarchy};
use deeplight::render::learned::LearnedSettings;
use deeplight::scene::animation::{normalise_keyframes, vertex_normals};
use deeplight::scene::obj::load_obj;
use deeplight::scene::TriMesh;
use glam::Vec3;
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

const MESHES: &[&str] = &[
    "real_time_strategy_pack__Barrel.obj",
    "modular_dungeon_1__Statue_Horse.obj",
    "nature_pack__BirchTree_2.obj",
    "house_interior_pack__Chair_3.obj",
    "modular_medieval_buildings_pack__Watchtower.obj",
];
/// Surface samples per object: the bake's default (--points).
const SAMPLES: usize = 20_000;

fn gaussian(d2: f32, sigma: f32) -> f32 {
    let norm = 1.0 / ((2.0 * std::f32::consts::PI).powf(1.5) * sigma * sigma * sigma);
    norm * (-d2 / (2.0 * sigma * sigma)).exp()
}

/// The original estimate for every pair of `list`, in the units of
/// [`normalised_density`] (expected neighbours within r): the KDE of y_j
/// over the centre's receptive field N(x) only, self term included, times
/// the plane factor sqrt(2 pi) sigma and the disc area pi r².
fn per_pair(inputs: &[Vec3], list: &PairList, r: f32, sigma: f32) -> Vec<f32> {
    let scale = (2.0 * std::f32::consts::PI).sqrt() * sigma * std::f32::consts::PI * r * r;
    // Pairs are grouped by centre: the receptive field of each is a run.
    let mut runs = Vec::new();
    let mut start = 0;
    for i in 1..=list.len() {
        if i == list.len() || list.centre[i] != list.centre[start] {
            runs.push(start..i);
            start = i;
        }
    }
    runs.par_iter()
        .flat_map_iter(|run| {
            let field: Vec<Vec3> = list.neighbour[run.clone()]
                .iter()
                .map(|&k| inputs[k as usize])
                .collect();
            field
                .iter()
                .map(|y| {
                    scale
                        * field
                            .iter()
                            .map(|yk| gaussian(yk.distance_squared(*y), sigma))
                            .sum::<f32>()
                })
                .collect::<Vec<f32>>()
        })
        .collect()
}

fn load(name: &str) -> Option<TriMesh> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/meshes/pool")
        .join(name);
    let m = load_obj(&path).ok()?;
    let (_, _, frames) = normalise_keyframes(vec![m.positions]).ok()?;
    let positions = frames.into_iter().next()?;
    Some(TriMesh {
        normals: vertex_normals(&positions, &m.indices),
        positions,
        indices: m.indices,
    })
}

fn quantile(sorted: &[f32], q: f32) -> f32 {
    sorted[((sorted.len() - 1) as f32 * q).round() as usize]
}

struct Row {
    conv: String,
    pairs: usize,
    ratio_mean: f32,
    err_median: f32,
    err_p90: f32,
    err_p99: f32,
    inner_median: f32,
    out_rel: f32,
    out_rel_scaled: f32,
    ms_point: f64,
    ms_pair: f64,
}

/// One convolution: estimates, the MC-conv outputs under both, timings.
fn measure(
    conv: String,
    inputs: &[Vec3],
    outputs: &[Vec3],
    r: f32,
    sigma: f32,
    layer: &McConv,
) -> Row {
    // Time: the density pass only (the neighbour search serves both).
    // Best of 5: the machine is shared.
    let best = |f: &mut dyn FnMut()| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .fold(f64::INFINITY, f64::min)
    };
    let point = normalised_density(inputs, r, sigma);
    let ms_point = best(&mut || {
        std::hint::black_box(normalised_density(inputs, r, sigma));
    });
    let list = PairList::build(inputs, &point, outputs, r);
    let pair = per_pair(inputs, &list, r, sigma);
    let ms_pair = best(&mut || {
        std::hint::black_box(per_pair(inputs, &list, r, sigma));
    });

    let mut err: Vec<f32> = list
        .neighbour
        .iter()
        .zip(&pair)
        .map(|(&j, &p)| (point[j as usize] / p - 1.0).abs())
        .collect();
    let ratio_mean = list
        .neighbour
        .iter()
        .zip(&pair)
        .map(|(&j, &p)| point[j as usize] / p)
        .sum::<f32>()
        / pair.len() as f32;
    err.sort_by(f32::total_cmp);
    // The same away from the rim of the receptive ball, where the per-pair
    // sum (restricted to N(x)) misses part of its kernel.
    let mut inner: Vec<f32> = list
        .neighbour
        .iter()
        .zip(&pair)
        .zip(&list.offset)
        .filter(|(_, o)| Vec3::from_array(**o).length() < 0.5)
        .map(|((&j, &p), _)| (point[j as usize] / p - 1.0).abs())
        .collect();
    inner.sort_by(f32::total_cmp);

    // The same layer and features under both weights 1/n.
    let channels = 8;
    let features: Vec<f32> = inputs
        .iter()
        .flat_map(|y| {
            (0..channels)
                .map(move |c| (y.dot(Vec3::new(3.0, 5.0, 7.0)) * (1.0 + c as f32) + c as f32).sin())
        })
        .collect();
    let f = Tensor::from_vec(features, (inputs.len(), channels), &Device::Cpu).unwrap();
    let run = |list: &PairList| -> Vec<f32> {
        let p = Pairs::new(list, 1, DType::F32, &Device::Cpu).unwrap();
        layer
            .forward(&f, &p)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap()
    };
    let a = run(&list);
    let mut pair_list = list.clone();
    pair_list.weight = pair.iter().map(|p| 1.0 / p.max(1e-12)).collect();
    let b = run(&pair_list);
    let diff: f32 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt();
    let norm: f32 = b.iter().map(|y| y * y).sum::<f32>().sqrt();
    // What is left after the best global scale (a trained network absorbs one).
    let s = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f32>() / (norm * norm).max(1e-30);
    let scaled: f32 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - s * y) * (x - s * y))
        .sum::<f32>()
        .sqrt();
    let a_norm: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!(
        a.iter().chain(&b).all(|x| x.is_finite()),
        "{conv}: non-finite output"
    );
    Row {
        conv,
        pairs: pair.len(),
        ratio_mean,
        err_median: quantile(&err, 0.5),
        err_p90: quantile(&err, 0.9),
        err_p99: quantile(&err, 0.99),
        inner_median: if inner.is_empty() {
            f32::NAN
        } else {
            quantile(&inner, 0.5)
        },
        out_rel: diff / norm.max(1e-30),
        out_rel_scaled: scaled / a_norm.max(1e-30),
        ms_point,
        ms_pair,
    }
}

#[test]
#[ignore = "a measurement (tens of seconds in debug): run with --ignored --nocapture"]
fn per_point_vs_per_pair_on_real_objects() {
    let config = NetConfig::new(deeplight::net::Effect::Ao, deeplight::net::Variant::Ours);
    let r0 = LearnedSettings::DEFAULT_R0;
    let radii = [
        r0,
        config.level_radii[0],
        config.level_radii[1],
        config.level_radii[2],
    ];
    let mut params = Params::new(DType::F32, 7);
    let layer = McConv::depthwise(&mut params, "probe", 8, config.block).unwrap();
    println!(
        "r0 {r0}, {SAMPLES} surface samples per object, sigma = max(h r, level radius), h3d {} h2d {}",
        config.h3d, config.h2d
    );
    println!(
        "{:<44} {:<16} {:>8} {:>7} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>9} {:>9}",
        "object",
        "conv",
        "pairs",
        "ratio",
        "|e| p50",
        "|e| p90",
        "|e| p99",
        "inner p50",
        "out rel",
        "scaled",
        "ms point",
        "ms pair"
    );
    let mut all = Vec::new();
    for name in MESHES {
        let Some(mesh) = load(name) else {
            println!("{name}: skipped (does not load)");
            continue;
        };
        let samples = sample_surface(&mesh, SAMPLES, 1);
        let positions: Vec<Vec3> = samples.iter().map(|s| s.evaluate(&mesh).0).collect();
        let ids: Vec<u32> = (0..positions.len() as u32).collect();
        let h = PointHierarchy::build(&positions, &ids, &radii, 0);
        let levels: Vec<Vec<Vec3>> = h
            .levels
            .iter()
            .map(|l| l.indices.iter().map(|&i| positions[i as usize]).collect())
            .collect();
        let in_l0: std::collections::HashSet<u32> = h.levels[0].indices.iter().copied().collect();
        let queries: Vec<Vec3> = (0..positions.len() as u32)
            .filter(|i| !in_l0.contains(i))
            .map(|i| positions[i as usize])
            .collect();
        let c = &config.conv_radii;
        let convs = [
            ("L0->L0 r=2.5r0", 0, 0, config.conv0_factor * r0),
            ("L0->L1 r=0.05", 0, 1, c[0]),
            ("L1->L1 r=0.1", 1, 1, c[1]),
            ("L2->L2 r=0.2", 2, 2, c[3]),
        ];
        for (label, i, o, r) in convs {
            if levels.len() <= i.max(o) {
                continue;
            }
            let sigma = kernel_width(r, config.h3d, radii[i]);
            let row = measure(label.into(), &levels[i], &levels[o], r, sigma, &layer);
            all.push((name.to_string(), row));
        }
        let sigma = kernel_width(config.gather_radius, config.h2d, r0);
        let row = measure(
            "gather r=0.05".into(),
            &levels[0],
            &queries,
            config.gather_radius,
            sigma,
            &layer,
        );
        all.push((name.to_string(), row));
    }
    for (name, r) in &all {
        println!(
            "{:<44} {:<16} {:>8} {:>7.3} {:>8.3} {:>8.3} {:>8.3} {:>9.3} {:>8.3} {:>8.3} {:>9.2} {:>9.2}",
            name.trim_end_matches(".obj"),
            r.conv,
            r.pairs,
            r.ratio_mean,
            r.err_median,
            r.err_p90,
            r.err_p99,
            r.inner_median,
            r.out_rel,
            r.out_rel_scaled,
            r.ms_point,
            r.ms_pair
        );
    }
    // Mean over the objects, per convolution.
    println!("mean over objects:");
    let mut labels: Vec<&str> = all.iter().map(|(_, r)| r.conv.as_str()).collect();
    labels.dedup();
    labels.sort();
    labels.dedup();
    for label in labels {
        let rows: Vec<&Row> = all
            .iter()
            .map(|(_, r)| r)
            .filter(|r| r.conv == label)
            .collect();
        let mean =
            |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / rows.len() as f64;
        println!(
            "{:<44} {:<16} {:>8.0} {:>7.3} {:>8.3} {:>8.3} {:>8.3} {:>9.3} {:>8.3} {:>8.3} {:>9.2} {:>9.2}",
            "",
            label,
            mean(&|r| r.pairs as f64),
            mean(&|r| r.ratio_mean as f64),
            mean(&|r| r.err_median as f64),
            mean(&|r| r.err_p90 as f64),
            mean(&|r| r.err_p99 as f64),
            mean(&|r| r.inner_median as f64),
            mean(&|r| r.out_rel as f64),
            mean(&|r| r.out_rel_scaled as f64),
            mean(&|r| r.ms_point),
            mean(&|r| r.ms_pair)
        );
    }
    assert!(all.len() >= 3 * 4, "too few objects measured");
    for (name, r) in &all {
        assert!(r.pairs > 0 && r.ratio_mean.is_finite(), "{name} {}", r.conv);
    }
}
