//! The network on the GPU (src/render/network/) against the CPU network
//! (src/net/, candle), on lavapipe with validation on: f3D + f2D for AO
//! with the shipped weights (ours, 2D-only, 3D-only) and GI / SSS with
//! randomly initialised networks, the L0 latent codes, extreme Poisson radii,
//! queries outside every receptive field, and zero inputs.
//!
//! Each case: a procedural shape on a ground patch, L0 and the hierarchy
//! built on the CPU exactly as `NetGeometry::levels` selects them, uploaded as
//! `PointLevels`; a 64x64 query image holding sample points that are not in
//! L0, points far from everything and id-0 texels; the GPU output image is
//! compared with `Network::forward` on the same inputs (query normals
//! rounded to f16, as the image stores them).

mod common;

use deeplight::util::f16_to_f32;

use ash::vk;
use candle_core::{DType, Device, Tensor};
use common::gpu::{cmd_copy_buffer, cmd_host_read_barrier, readback, storage_buffer};
use common::*;
use deeplight::core::{stat_query_ids, FarField};
use deeplight::gpu::{
    one_shot, transition, Buffer, Context, GpuTimer, Image, ImageDesc, Transition,
};
use deeplight::graph::FrameGraph;
use deeplight::net::features::{prepare, record_sample_area};
use deeplight::net::layers::{lrelu, Dense};
use deeplight::net::mcconv::McConv;
use deeplight::net::pairs::Pairs;
use deeplight::net::weights::{export, load, LoadedWeights};
use deeplight::net::{Effect, NetConfig, NetGeometry, Network, ObjectRecord, Params, Variant};
use deeplight::points::occlusion::OcclusionField;
use deeplight::points::{sample_surface, PointHierarchy};
use deeplight::render::network::{NetworkFrame, NetworkPass, QueryMedium, F2D, F3D};
use deeplight::render::point_layouts::{CloudPoint, PART_GROUND, PART_OBJECT};
use deeplight::render::point_levels::{grid_cell_sizes, PointLevels, POINT_SETS};
use deeplight::util::rng::Pcg32;
use glam::Vec3;
use gpu_allocator::MemoryLocation;
use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};

/// Parity bound: max |GPU - CPU| over every output, relative to the range
/// of the CPU outputs.
const TOLERANCE: f32 = 1e-4;

const MEDIUM: QueryMedium = QueryMedium {
    sigma_a: [0.3, 0.8, 2.0],
    sigma_s: [4.0, 2.5, 1.0],
    ior: 1.4,
};

// ---------------------------------------------------------------------------
// Inputs
// ---------------------------------------------------------------------------

/// Surface samples of a procedural shape (unit size, on y = 0) and of the
/// 2 x 2 ground patch under it.
struct Cloud {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    on_object: Vec<bool>,
}

fn cloud() -> &'static Cloud {
    static CLOUD: OnceLock<Cloud> = OnceLock::new();
    CLOUD.get_or_init(|| {
        let shape = deeplight::bake::procedural::generate(3, 7);
        let mut c = Cloud {
            positions: vec![],
            normals: vec![],
            on_object: vec![],
        };
        for s in sample_surface(&shape.mesh, 4000, 11) {
            let (p, n) = s.evaluate(&shape.mesh);
            c.positions.push(p);
            c.normals.push(n);
            c.on_object.push(true);
        }
        let mut r = Pcg32::new(5, 9);
        for _ in 0..2500 {
            c.positions.push(Vec3::new(
                r.next_f32() * 2.0 - 1.0,
                0.0,
                r.next_f32() * 2.0 - 1.0,
            ));
            c.normals.push(Vec3::Y);
            c.on_object.push(false);
        }
        c
    })
}

/// The cloud as a dataset record for `effect`: smooth albedo and direct
/// light per point, the SSS medium on the object (zeros on the ground, as
/// the baker writes it). `zero`: albedo and direct light 0.
fn record(effect: Effect, cloud: &Cloud, zero: bool) -> ObjectRecord {
    let n = cloud.positions.len();
    let mut rec = ObjectRecord {
        effect,
        positions: cloud.positions.clone(),
        normals: cloud.normals.clone(),
        albedo: Vec::with_capacity(n),
        direct: Vec::with_capacity(n),
        medium: Vec::with_capacity(n),
        on_object: cloud.on_object.iter().map(|&o| o as u8 as f32).collect(),
        label: vec![[0.0; 3]; n],
        exposed: vec![1.0; n],
        // The 2 x 2 ground patch (the occlusion input's sample area).
        metadata: BTreeMap::from([("ground_size".to_string(), "2".to_string())]),
    };
    let light = Vec3::new(0.5, 0.8, -0.3).normalize();
    for i in 0..n {
        let p = cloud.positions[i];
        let albedo = Vec3::new(
            0.5 + 0.4 * (7.0 * p.x).sin(),
            0.5 + 0.4 * (5.0 * p.z).cos(),
            0.3 + 0.2 * p.y,
        );
        let direct = Vec3::new(9.0, 8.0, 6.5)
            * cloud.normals[i].dot(light).max(0.0)
            * (1.0 + 0.5 * (3.0 * p.x + 2.0 * p.z).sin());
        rec.albedo.push(if zero { Vec3::ZERO } else { albedo });
        rec.direct.push(if zero { Vec3::ZERO } else { direct });
        rec.medium
            .push(if cloud.on_object[i] && effect == Effect::Sss {
                [
                    MEDIUM.sigma_a[0],
                    MEDIUM.sigma_a[1],
                    MEDIUM.sigma_a[2],
                    MEDIUM.sigma_s[0],
                    MEDIUM.sigma_s[1],
                    MEDIUM.sigma_s[2],
                    MEDIUM.ior,
                ]
            } else {
                [0.0; 7]
            });
    }
    rec
}

/// Which texels of the query image hold what.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Queries {
    /// Mostly non-L0 samples, every 11th texel far from everything, some id 0.
    Mixed,
    /// Every query outside any receptive field (some id 0).
    AllFar,
    /// Every texel a non-L0 sample (timings: a fully covered image).
    Surface,
}

const QUERY_SIZE: u32 = 64;

/// One texel: position, normal, id (0 nothing, 1 object, 2 ground).
#[derive(Clone, Copy)]
struct Texel {
    position: Vec3,
    normal: Vec3,
    id: u32,
}

fn query_texels(cloud: &Cloud, l0: &[u32], kind: Queries, size: u32) -> Vec<Texel> {
    let mut in_l0 = vec![false; cloud.positions.len()];
    for &i in l0 {
        in_l0[i as usize] = true;
    }
    let rest: Vec<usize> = (0..cloud.positions.len()).filter(|&i| !in_l0[i]).collect();
    let far = Vec3::new(40.0, 3.0, -25.0);
    let mut texels = Vec::new();
    let mut r = Pcg32::new(17, 3);
    for t in 0..size * size {
        let (x, y) = (t % size, t / size);
        if kind != Queries::Surface && (y == 0 || (x + 3 * y) % 13 == 0) {
            texels.push(Texel {
                position: Vec3::ZERO,
                normal: Vec3::Y,
                id: 0,
            });
            continue;
        }
        // Samples not in L0 (all samples if every one is in L0).
        let i = if rest.is_empty() {
            r.next_u32() as usize % cloud.positions.len()
        } else {
            rest[r.next_u32() as usize % rest.len()]
        };
        let id = if cloud.on_object[i] { 1 } else { 2 };
        let far_texel = kind == Queries::AllFar || (kind == Queries::Mixed && t % 11 == 0);
        let position = if far_texel {
            cloud.positions[i] + far
        } else {
            cloud.positions[i]
        };
        texels.push(Texel {
            position,
            normal: cloud.normals[i],
            id,
        });
    }
    texels
}

// ---------------------------------------------------------------------------
// Half floats (the query normal image is rgba16f)
// ---------------------------------------------------------------------------

/// f32 -> f16 bits, round to nearest even.
fn f16_bits(x: f32) -> u16 {
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32;
    let man = b & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if man != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        let m = man | 0x80_0000;
        let shift = (14 - e) as u32;
        let half = 1u32 << (shift - 1);
        let mut r = m >> shift;
        let rem = m & ((1 << shift) - 1);
        if rem > half || (rem == half && r & 1 == 1) {
            r += 1;
        }
        return sign | r as u16;
    }
    let mut r = ((e as u32) << 10) | (man >> 13);
    let rem = man & 0x1fff;
    if rem > 0x1000 || (rem == 0x1000 && r & 1 == 1) {
        r += 1;
    }
    sign | r as u16
}

fn round_f16(v: Vec3) -> Vec3 {
    Vec3::new(
        f16_to_f32(f16_bits(v.x)),
        f16_to_f32(f16_bits(v.y)),
        f16_to_f32(f16_bits(v.z)),
    )
}

#[test]
fn half_float_rounding_matches_candle() {
    let mut r = Pcg32::new(1, 2);
    let v: Vec<f32> = (0..5000)
        .map(|i| match i % 4 {
            0 => r.next_f32() * 2.0 - 1.0,
            1 => (r.next_f32() - 0.5) * 1e-4,
            2 => (r.next_f32() - 0.5) * 1e5,
            _ => (r.next_f32() - 0.5) * 1e-7,
        })
        .collect();
    let candle: Vec<f32> = Tensor::from_vec(v.clone(), v.len(), &Device::Cpu)
        .unwrap()
        .to_dtype(DType::F16)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap()
        .to_vec1()
        .unwrap();
    for (x, c) in v.iter().zip(&candle) {
        assert_eq!(f16_to_f32(f16_bits(*x)), *c, "{x}");
    }
}

// ---------------------------------------------------------------------------
// Networks
// ---------------------------------------------------------------------------

fn shipped(name: &str, variant: Variant) -> LoadedWeights {
    load(
        &assets().join("weights").join(name),
        Some((Effect::Ao, variant)),
    )
    .unwrap()
}

/// A randomly initialised network with random biases and batch-norm
/// parameters, batch-norm statistics from one training-mode forward on
/// `rec`, exported and loaded back (the path the shipped weights take);
/// `instance`: with instance norm (NetConfig::instance_norm).
fn random_network(
    effect: Effect,
    (variant, instance): (Variant, bool),
    seed: u64,
    rec: &ObjectRecord,
) -> LoadedWeights {
    let mut config = NetConfig::new(effect, variant);
    config.instance_norm = instance;
    random_network_of(config, seed, rec)
}

/// [`random_network`] of any configuration.
fn random_network_of(config: NetConfig, seed: u64, rec: &ObjectRecord) -> LoadedWeights {
    let (effect, variant) = (config.effect, config.variant);
    let mut params = Params::new(DType::F32, seed);
    let net = Network::new(config.clone(), &mut params).unwrap();
    let mut r = Pcg32::new(seed, 77);
    for (name, var) in params.named() {
        let dims = var.as_tensor().dims().to_vec();
        let n: usize = dims.iter().product();
        let is_bias = name.ends_with(".b")
            || name.ends_with(".bias")
            || name.ends_with(".b1")
            || name.ends_with(".b2")
            || name.ends_with(".b3")
            || name.ends_with(".beta");
        if is_bias || name.ends_with(".gamma") {
            let centre = if name.ends_with(".gamma") { 1.0 } else { 0.0 };
            let v: Vec<f32> = (0..n)
                .map(|_| centre + (r.next_f32() - 0.5) * 0.6)
                .collect();
            var.set(&Tensor::from_vec(v, dims, &Device::Cpu).unwrap())
                .unwrap();
        }
    }
    let p = prepare(&config, rec, 0.03, 500, 0.0, DType::F32).unwrap();
    net.forward(&p.x0, &p.q, &p.geometry, true).unwrap();
    let dir = TempDir::new(&format!("net-{}-{}-{seed}", effect.name(), variant.name()));
    let path = dir.path("w.safetensors");
    export(&net, &params, &path, &BTreeMap::new()).unwrap();
    load(&path, Some((effect, variant))).unwrap()
}

/// The CPU encoder's output (the L0 latent codes, [colours * N0, nc]),
/// layer by layer as `Encoder::forward`, with the loaded weights.
fn cpu_latent(w: &LoadedWeights, x0: &Tensor, g: &NetGeometry) -> Tensor {
    let c = &w.net.config;
    let fin = c.effect.point_inputs();
    let b = c.block;
    let mut p = Params::new(DType::F32, 0);
    let p = &mut p;
    if c.variant == Variant::TwoDOnly {
        let lift = Dense::new(p, "lift", fin, c.latent).unwrap();
        copy_params(p, w);
        lift.folded.set(true);
        return lift.forward(x0, false).unwrap();
    }
    let conv0 = McConv::full(p, "f3d.conv0", fin, 8, b).unwrap();
    let d0 = Dense::new(p, "f3d.d0", 8, 16).unwrap();
    let level1 = DownLevel::new(p, 1, 16, b);
    let level2 = DownLevel::new(p, 2, 32, b);
    let level3 = DownLevel::new(p, 3, 64, b);
    let up32 = McConv::depthwise(p, "f3d.up32", 64, b).unwrap();
    let m2 = Dense::new(p, "f3d.m2", 128, 32).unwrap();
    let up21 = McConv::depthwise(p, "f3d.up21", 32, b).unwrap();
    let m1 = Dense::new(p, "f3d.m1", 64, 16).unwrap();
    let up10 = McConv::depthwise(p, "f3d.up10", 16, b).unwrap();
    let m0 = Dense::new(p, "f3d.m0", 32, c.latent).unwrap();
    copy_params(p, w);
    for d in [
        &d0,
        &level1.dense,
        &level2.dense,
        &level3.dense,
        &m2,
        &m1,
        &m0,
    ] {
        // Instance norm keeps the batch norms, normalised by own statistics.
        if c.instance_norm {
            d.bn.own_stats.set(true);
        } else {
            d.folded.set(true);
        }
    }
    let cv = &g.convs;
    let cat = |a: &Tensor, b: &Tensor| Tensor::cat(&[a, b], 1).unwrap();
    let l = |t: Tensor| lrelu(&t).unwrap();
    let dn = |d: &Dense, t: &Tensor| d.forward(t, false).unwrap();
    let c0 = l(conv0.forward(x0, &cv[0]).unwrap());
    let e0 = dn(&d0, &c0);
    let (p1, c1) = level1.forward(&e0, &cv[1], &cv[2]);
    let e1 = cat(&p1, &c1);
    let (p2, c2) = level2.forward(&e1, &cv[3], &cv[4]);
    let e2 = cat(&p2, &c2);
    let (_, e3) = level3.forward(&e2, &cv[5], &cv[6]);
    let u2 = l(up32.forward(&e3, &cv[7]).unwrap());
    let mm2 = dn(&m2, &cat(&u2, &e2));
    let u1 = l(up21.forward(&mm2, &cv[8]).unwrap());
    let mm1 = dn(&m1, &cat(&u1, &e1));
    let u0 = l(up10.forward(&mm1, &cv[9]).unwrap());
    dn(&m0, &cat(&u0, &e0))
}

/// Encoder level `k` of f3D as `Encoder::new` builds it: a pool from level
/// k - 1, then a dense and a depthwise convolution, all of `ch` channels.
struct DownLevel {
    pool: McConv,
    dense: Dense,
    conv: McConv,
}

impl DownLevel {
    fn new(p: &mut Params, k: usize, ch: usize, block: usize) -> DownLevel {
        DownLevel {
            pool: McConv::depthwise(p, &format!("f3d.pool{}{k}", k - 1), ch, block).unwrap(),
            dense: Dense::new(p, &format!("f3d.d{k}"), ch, ch).unwrap(),
            conv: McConv::depthwise(p, &format!("f3d.conv{k}"), ch, block).unwrap(),
        }
    }

    /// The pooled features of `prev` and the level's convolution of them.
    fn forward(&self, prev: &Tensor, pool: &Pairs, conv: &Pairs) -> (Tensor, Tensor) {
        let pooled = lrelu(&self.pool.forward(prev, pool).unwrap()).unwrap();
        let dense = self.dense.forward(&pooled, false).unwrap();
        let out = lrelu(&self.conv.forward(&dense, conv).unwrap()).unwrap();
        (pooled, out)
    }
}

fn copy_params(p: &Params, w: &LoadedWeights) {
    for (name, var) in p.named() {
        if let Some(src) = w.params.get(name) {
            var.set(src.as_tensor()).unwrap();
        }
    }
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1().unwrap()
}

#[path = "gpu_network/harness.rs"]
mod harness;
use harness::*;

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

/// AO with the shipped weights, every variant; the latent codes for ours.
#[test]
fn ao_shipped_weights_match_the_cpu_network() {
    with_context(|ctx| {
        let c = cloud();
        let rec = record(Effect::Ao, c, false);
        for (file, variant) in [
            ("ao.safetensors", Variant::Ours),
            ("ao-2d-only.safetensors", Variant::TwoDOnly),
            ("ao-3d-only.safetensors", Variant::ThreeDOnly),
            // The capacity candidate: 16 latent channels, two kernel blocks.
            ("runs/ao-ours-latent16.safetensors", Variant::Ours),
            // The fast one: AO ours without the occlusion input.
            ("runs/ao-ours-no-occlusion.safetensors", Variant::Ours),
        ] {
            let w = shipped(file, variant);
            if file.contains("latent16") {
                assert_eq!(w.net.config.latent, 16, "{file}");
            }
            let occlusion = file == "ao.safetensors";
            assert_eq!(w.net.config.occlusion_radius.is_some(), occlusion, "{file}");
            assert_eq!(w.net.config.occlusion_horizon, occlusion, "{file}");
            let check_latent = variant != Variant::ThreeDOnly;
            let o = compare(ctx, &w, c, &rec, 0.03, Queries::Mixed, false, check_latent);
            assert!(o.n0 > 1000, "{} L0 points", o.n0);
            assert!(o.empty_queries > 100, "far queries: {}", o.empty_queries);
        }
    });
}

/// GI and SSS (three colour channels, medium attributes) with random
/// networks of every variant, with running statistics and instance norm.
#[test]
fn gi_and_sss_random_networks_match_the_cpu_network() {
    with_context(|ctx| {
        let c = cloud();
        for effect in [Effect::Gi, Effect::Sss] {
            let rec = record(effect, c, false);
            for (seed, variant, instance) in [
                (1, Variant::Ours, false),
                (2, Variant::TwoDOnly, false),
                (3, Variant::ThreeDOnly, false),
                (4, Variant::Ours, true),
                (5, Variant::TwoDOnly, true),
                (6, Variant::ThreeDOnly, true),
            ] {
                let w = random_network(effect, (variant, instance), seed, &rec);
                let check_latent = variant == Variant::Ours;
                compare(ctx, &w, c, &rec, 0.03, Queries::Mixed, false, check_latent);
            }
        }
    });
}

/// AO with the occlusion input (NetConfig::occlusion_radius): the GPU's sum
/// over set 0 through its grid (cells at the radius) against
/// `points::occlusion` at every query, in ours and 2D-only, with running
/// statistics and instance norm (whose statistics queries take it too), at
/// a small, the default and a large r0; with and without the horizon.
#[test]
fn ao_occlusion_input_matches_the_cpu_network() {
    with_context(|ctx| {
        let c = cloud();
        let rec = record(Effect::Ao, c, false);
        for (seed, variant, instance, r0, horizon) in [
            (21, Variant::Ours, false, 0.03, false),
            (22, Variant::Ours, true, 0.03, false),
            (23, Variant::TwoDOnly, true, 0.03, false),
            (24, Variant::Ours, true, 0.01, false),
            (25, Variant::Ours, true, 0.5, false),
            // With the horizon attribute after the sum.
            (26, Variant::Ours, false, 0.03, true),
            (27, Variant::Ours, true, 0.03, true),
            (28, Variant::TwoDOnly, true, 0.01, true),
        ] {
            let mut config = NetConfig::new(Effect::Ao, variant);
            config.instance_norm = instance;
            config.occlusion_radius = Some(0.1);
            config.occlusion_horizon = horizon;
            let w = random_network_of(config, seed, &rec);
            assert_eq!(w.net.config.occlusion_radius, Some(0.1));
            let o = compare(ctx, &w, c, &rec, r0, Queries::Mixed, false, false);
            assert!(
                o.occluded_queries > 50,
                "{} occluded queries",
                o.occluded_queries
            );
        }
    });
}

/// Very small r0 (L0 = nearly every sample), very large r0 (a handful of
/// L0 points, most pixels without any), and every query outside every
/// receptive field: finite outputs, parity holds.
#[test]
fn extreme_radii_and_empty_receptive_fields() {
    with_context(|ctx| {
        let c = cloud();
        let ao = record(Effect::Ao, c, false);
        let ours = shipped("ao.safetensors", Variant::Ours);
        let small = compare(ctx, &ours, c, &ao, 0.01, Queries::Mixed, false, true);
        assert!(small.n0 > 4000, "{} L0 points at r0 = 0.01", small.n0);
        let large = compare(ctx, &ours, c, &ao, 0.5, Queries::Mixed, false, true);
        assert!(large.n0 < 40, "{} L0 points at r0 = 0.5", large.n0);
        compare(ctx, &ours, c, &ao, 0.03, Queries::AllFar, false, false);
        let three = shipped("ao-3d-only.safetensors", Variant::ThreeDOnly);
        let far = compare(ctx, &three, c, &ao, 0.03, Queries::AllFar, false, false);
        assert_eq!(
            far.output_error, 0.0,
            "3D-only without neighbours is exactly the empty value (AO: 1)"
        );
        let sss = record(Effect::Sss, c, false);
        let w = random_network(Effect::Sss, (Variant::Ours, false), 4, &sss);
        compare(ctx, &w, c, &sss, 0.5, Queries::AllFar, false, true);
    });
}

/// The ground's far field (src/core/far_field.rs) around the shape's box:
/// ground texels within the reach keep the network's value, those in the
/// band blend, those beyond are the ground-alone value; each regime holds
/// texels, and the GPU matches `FarField::apply` on the CPU network.
#[test]
fn the_far_field_matches_the_cpu_oracle() {
    with_context(|ctx| {
        let c = cloud();
        let object: Vec<Vec3> = (0..c.positions.len())
            .filter(|&i| c.on_object[i])
            .map(|i| c.positions[i])
            .collect();
        let bounds = deeplight::scene::animation::aabb(&object);
        let ao = record(Effect::Ao, c, false);
        let gi = record(Effect::Gi, c, false);
        for (effect, rec, w) in [
            (Effect::Ao, &ao, shipped("ao.safetensors", Variant::Ours)),
            (
                Effect::Ao,
                &ao,
                shipped("ao-3d-only.safetensors", Variant::ThreeDOnly),
            ),
            (
                Effect::Gi,
                &gi,
                random_network(Effect::Gi, (Variant::Ours, false), 7, &gi),
            ),
            (
                Effect::Gi,
                &gi,
                random_network(Effect::Gi, (Variant::ThreeDOnly, false), 8, &gi),
            ),
        ] {
            // A reach and band short enough that the 2 x 2 patch has ground
            // in all three regimes; GI (which ships without a far field)
            // checks the three-channel path with its ground-alone value 0.
            let (lo, hi) = bounds.unwrap();
            let far = FarField {
                lo,
                hi,
                reach: 0.1,
                band: 0.15,
                value: effect.empty_splat_value(),
                bounce: None,
            };
            let mut regimes = [0usize; 3];
            for (p, &on_object) in c.positions.iter().zip(&c.on_object) {
                if !on_object {
                    let wgt = far.network_weight(*p);
                    regimes[if wgt == 1.0 {
                        0
                    } else if wgt > 0.0 {
                        1
                    } else {
                        2
                    }] += 1;
                }
            }
            assert!(
                regimes.iter().all(|&n| n > 100),
                "ground samples per regime: {regimes:?}"
            );
            compare_far(
                ctx,
                &w,
                c,
                rec,
                0.03,
                (Queries::Mixed, Some(far)),
                false,
                false,
            );
        }
    });
}

/// Zero albedo and zero light: the inputs x0 are all zero (the outputs are
/// compared before the light scale, which is 0 then): finite outputs that
/// match the CPU.
#[test]
fn zero_inputs_give_finite_outputs() {
    with_context(|ctx| {
        let c = cloud();
        for (effect, seed) in [(Effect::Gi, 5), (Effect::Sss, 6)] {
            let rec = record(effect, c, true);
            // Instance norm: zero inputs give constant columns (zero variance).
            for (variant, instance) in [
                (Variant::Ours, false),
                (Variant::ThreeDOnly, false),
                (Variant::Ours, true),
            ] {
                let w =
                    random_network(effect, (variant, instance), seed, &record(effect, c, false));
                let o = compare(ctx, &w, c, &rec, 0.03, Queries::Mixed, true, false);
                assert!(o.output_error.is_finite());
            }
        }
        let ao = shipped("ao.safetensors", Variant::Ours);
        let zero = record(Effect::Ao, c, true);
        compare(ctx, &ao, c, &zero, 0.03, Queries::Mixed, true, true);
    });
}

/// The default scene's g-buffer at t = 0 seen by its camera as query texels
/// (position and id from the raster pass; normal: the nearest sample's).
fn gbuffer_texels(
    ctx: &Arc<Context>,
    scene: &deeplight::scene::Scene,
    cloud: &Cloud,
    size: u32,
) -> Vec<Texel> {
    use deeplight::render::{RenderSettings, Renderer};
    let mut renderer = Renderer::new(ctx, scene, size, size, RenderSettings::default()).unwrap();
    let rb = readback(ctx, "test g-buffer readback", (size * size * 16) as u64);
    one_shot(ctx, |cmd| {
        renderer.record(cmd, scene, 0.0, &scene.camera)?;
        unsafe {
            ctx.device.cmd_copy_image_to_buffer(
                cmd,
                renderer.gbuffer_position().image,
                vk::ImageLayout::GENERAL,
                rb.buffer,
                &[copy_region(size)],
            )
        };
        cmd_host_read_barrier(ctx, cmd);
        Ok(())
    })
    .unwrap();
    let grid = deeplight::points::HashGrid::build(&cloud.positions, 0.05);
    let px: &[f32] = bytemuck::cast_slice(rb.read_bytes().unwrap());
    px.chunks_exact(4)
        .map(|p| {
            let position = Vec3::new(p[0], p[1], p[2]);
            let mut best = (f32::INFINITY, Vec3::Y);
            grid.for_each_within(&cloud.positions, position, 0.05, |j, d2| {
                if d2 < best.0 {
                    best = (d2, cloud.normals[j as usize]);
                }
            });
            Texel {
                position,
                normal: best.1,
                id: p[3].round() as u32,
            }
        })
        .collect()
}

/// GPU times of f3D and f2D on the default scene (run with `--ignored
/// --nocapture`, in release): the query images are the scene's g-buffer.
#[test]
#[ignore]
fn network_timings() {
    use deeplight::render::point_cloud::scene_samples;
    let ctx = context();
    let scene = scene("default.toml");
    let samples: usize = std::env::var("DEEPLIGHT_BENCH_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(40_000);
    let g = scene.geometry_at(0.0);
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut on_object = Vec::new();
    for s in scene_samples(&scene, samples, 1, deeplight::points::LEGACY_GROUND_PATCH) {
        let (p, n) = if s.part == PART_OBJECT {
            deeplight::points::SurfaceSample {
                triangle: s.triangle,
                u: s.u,
                v: s.v,
            }
            .evaluate(&g.object)
        } else {
            (Vec3::new(s.u, 0.0, s.v), Vec3::Y)
        };
        positions.push(p);
        normals.push(n);
        on_object.push(s.part == PART_OBJECT);
    }
    let cloud = Cloud {
        positions,
        normals,
        on_object,
    };
    let ao = shipped("ao.safetensors", Variant::Ours);
    let gi_rec = record(Effect::Gi, &cloud, false);
    let gi = random_network(Effect::Gi, (Variant::Ours, false), 9, &gi_rec);
    let ao_rec = record(Effect::Ao, &cloud, false);
    for (w, rec) in [(&ao, &ao_rec), (&gi, &gi_rec)] {
        let config = &w.net.config;
        for r0 in [0.03f32, 0.02] {
            for size in [256u32, 512] {
                // DEEPLIGHT_BENCH_ONLY=ao:0.03:256 runs one configuration.
                if let Ok(only) = std::env::var("DEEPLIGHT_BENCH_ONLY") {
                    if only != format!("{}:{r0}:{size}", config.effect.name()) {
                        continue;
                    }
                }
                let texels = gbuffer_texels(&ctx, &scene, &cloud, size);
                let s = setup(
                    &ctx,
                    config,
                    &cloud,
                    rec,
                    r0,
                    Queries::Surface,
                    size,
                    false,
                    Some(texels),
                );
                let mut pass = create_pass(&ctx, w, &s);
                let layers = std::env::var("DEEPLIGHT_BENCH_LAYERS").is_ok();
                pass.set_layer_timing(layers);
                let mut f3d = Vec::new();
                let mut f2d = Vec::new();
                let reps: usize = std::env::var("DEEPLIGHT_BENCH_REPS")
                    .ok()
                    .and_then(|s| s.parse().ok())
                    .unwrap_or(6);
                for rep in 0..reps {
                    let run = run_gpu(&ctx, &mut pass, &s, r0, None);
                    if rep == 0 {
                        continue; // warm-up
                    }
                    if layers {
                        eprintln!("  {:?}", run.times);
                    }
                    let mut f3d_ms = 0.0;
                    for (name, ms) in run.times {
                        if name == F2D {
                            f2d.push(ms);
                        } else {
                            f3d_ms += ms; // "f3D", or its layers
                        }
                    }
                    f3d.push(f3d_ms);
                }
                // The machine may be busy: the minimum is the most stable figure.
                let stats = |mut v: Vec<f64>| {
                    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
                    let min = v.first().copied().unwrap_or(f64::NAN);
                    let median = v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
                    format!("{min:.2} ms (median {median:.2})")
                };
                let covered = s.texels.iter().filter(|t| t.id != 0).count();
                eprintln!(
                    "{} {}: {samples} samples, levels {:?}, r0 {r0}, {size}x{size} ({covered} query pixels): \
                     f3D {}, f2D {} ({})",
                    config.effect.name(),
                    config.variant.name(),
                    s.level_sizes,
                    stats(f3d),
                    stats(f2d),
                    ctx.device_name
                );
            }
        }
    }
    drop(ctx);
    assert_no_validation_errors();
}
