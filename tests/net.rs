//! The network's building blocks: MC convolution gradients (f64, central
//! differences), empty neighbourhoods, density invariance, batch-norm
//! folding, and the full networks' forward passes for every effect/variant.

use candle_core::{DType, Device, Tensor, Var};
use deeplight::net::layers::Dense;
use deeplight::net::mcconv::McConv;
use deeplight::net::pairs::{normalised_density, PairList, Pairs};
use deeplight::net::{Effect, NetConfig, NetGeometry, Network, Params, Variant};
use deeplight::util::rng::Pcg32;
use glam::Vec3;

fn plane_points(n: usize, seed: u64, size: f32) -> Vec<Vec3> {
    let mut r = Pcg32::new(seed, 11);
    (0..n)
        .map(|_| Vec3::new(r.next_f32() * size, 0.0, r.next_f32() * size))
        .collect()
}

/// Points and outputs, `(count, seed)` each, on the plane square of side
/// `size`, and the pairs between them at radius `r` (kernel width r / 4).
fn plane_pairs(
    points: (usize, u64),
    outputs: (usize, u64),
    size: f32,
    r: f32,
    channels: usize,
    dt: DType,
) -> (Vec<Vec3>, Vec<Vec3>, Pairs) {
    let pts = plane_points(points.0, points.1, size);
    let outs = plane_points(outputs.0, outputs.1, size);
    let density = normalised_density(&pts, r, 0.25 * r);
    let list = PairList::build(&pts, &density, &outs, r);
    let pairs = Pairs::new(&list, channels, dt, &Device::Cpu).unwrap();
    (pts, outs, pairs)
}

fn random_tensor(rows: usize, cols: usize, seed: u64, dtype: DType) -> Tensor {
    let mut r = Pcg32::new(seed, 12);
    let v: Vec<f64> = (0..rows * cols).map(|_| r.next_f64() * 2.0 - 1.0).collect();
    Tensor::from_vec(v, (rows, cols), &Device::Cpu)
        .unwrap()
        .to_dtype(dtype)
        .unwrap()
}

/// The elements of `t`, flattened in row-major order.
fn values<T: candle_core::WithDType>(t: &Tensor) -> Vec<T> {
    t.flatten_all().unwrap().to_vec1().unwrap()
}

/// The largest |a - b| over all elements.
fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// `n` ground points (y = 0) drawn from `r`, uniform over the square of
/// side `side` centred on the origin.
fn ground_points(r: &mut Pcg32, n: usize, side: f32) -> Vec<Vec3> {
    (0..n)
        .map(|_| Vec3::new(r.next_f32() - 0.5, 0.0, r.next_f32() - 0.5) * side)
        .collect()
}

/// A random network of `effect` / `variant` (parameters seeded `seed`) run
/// forward (`train`: in training mode) on random point and query features:
/// the points `(positions, normals)` of `cloud` (ids 0..n) at radius `r0`,
/// queried at `(positions, normals)` of `queries`. The output has a row per
/// channel and query.
fn random_network_forward(
    effect: Effect,
    variant: Variant,
    seed: u64,
    (pos, nrm): (&[Vec3], &[Vec3]),
    (queries, qn): (&[Vec3], &[Vec3]),
    r0: f32,
    train: bool,
) -> Tensor {
    let ids: Vec<u32> = (0..pos.len() as u32).collect();
    let config = NetConfig::new(effect, variant);
    let mut p = Params::new(DType::F32, seed);
    let net = Network::new(config.clone(), &mut p).unwrap();
    let levels = NetGeometry::levels(&config, pos, &ids, r0);
    let g = NetGeometry::from_hierarchy(&config, &levels, pos, nrm, r0, queries, qn, DType::F32)
        .unwrap();
    let ch = effect.channels();
    let x0 = random_tensor(ch * g.level_sizes[0], effect.point_inputs(), 1, DType::F32);
    let q = random_tensor(ch * queries.len(), effect.query_inputs(), 2, DType::F32);
    net.forward(&x0, &q, &g, train).unwrap()
}

fn scalar(t: &Tensor) -> f64 {
    t.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap()
}

/// Central finite differences of loss = sum(conv(f) * R) against backprop,
/// for every parameter tensor (a few elements each) and the input features.
fn gradient_check(full: bool, channels: usize) {
    let dt = DType::F64;
    let (pts, outs, pairs) = plane_pairs((120, 1), (30, 2), 0.2, 0.06, channels, dt);
    let mut p = Params::new(dt, 3);
    let (c_in, c_out) = (3, 4);
    let conv = if full {
        McConv::full(&mut p, "c", c_in, c_out, 4).unwrap()
    } else {
        McConv::depthwise(&mut p, "c", c_in, 4).unwrap()
    };
    let c_out = if full { c_out } else { c_in };
    // Non-zero biases everywhere: with the zero initial biases a dead block
    // sits exactly on a ReLU kink, where finite differences are one-sided.
    for (i, (_, var)) in p.named().enumerate() {
        let shape = var.as_tensor().shape().clone();
        let (rows, cols) = (shape.elem_count(), 1);
        let t = random_tensor(rows, cols, 100 + i as u64, dt)
            .reshape(shape)
            .unwrap();
        var.set(&(t * 0.7).unwrap()).unwrap();
    }
    let features = Var::from_tensor(&random_tensor(channels * pts.len(), c_in, 4, dt)).unwrap();
    let weights = random_tensor(channels * outs.len(), c_out, 5, dt);
    let loss_of = |f: &Tensor| {
        (conv.forward(f, &pairs).unwrap() * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
    };
    let loss = loss_of(features.as_tensor());
    let grads = loss.backward().unwrap();
    let eps = 1e-6;
    let mut checked = 0;
    let mut vars: Vec<(String, Var)> = p.named().map(|(n, v)| (n.to_string(), v.clone())).collect();
    vars.push(("features".into(), features.clone()));
    for (name, var) in &vars {
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("no gradient for {name}"));
        let g: Vec<f64> = values(g);
        let base: Vec<f64> = values(var.as_tensor());
        let shape = var.as_tensor().shape().clone();
        for k in (0..base.len()).step_by((base.len() / 5).max(1)) {
            let mut plus = base.clone();
            plus[k] += eps;
            var.set(&Tensor::from_vec(plus, shape.clone(), &Device::Cpu).unwrap())
                .unwrap();
            let lp = scalar(&loss_of(features.as_tensor()));
            let mut minus = base.clone();
            minus[k] -= eps;
            var.set(&Tensor::from_vec(minus, shape.clone(), &Device::Cpu).unwrap())
                .unwrap();
            let lm = scalar(&loss_of(features.as_tensor()));
            var.set(&Tensor::from_vec(base.clone(), shape.clone(), &Device::Cpu).unwrap())
                .unwrap();
            let numeric = (lp - lm) / (2.0 * eps);
            let tol = 1e-5 * (1.0 + numeric.abs().max(g[k].abs()));
            assert!(
                (numeric - g[k]).abs() <= tol,
                "{name}[{k}]: backprop {} vs finite difference {numeric}",
                g[k]
            );
            checked += 1;
        }
    }
    assert!(checked > 30, "only {checked} gradient entries checked");
}

#[test]
fn mcconv_gradients_depthwise() {
    gradient_check(false, 1);
}

#[test]
fn mcconv_gradients_full() {
    gradient_check(true, 1);
}

#[test]
fn mcconv_gradients_three_channels_share_the_kernel() {
    gradient_check(false, 3);
}

#[test]
fn empty_neighbourhood_is_exactly_zero() {
    let pts = plane_points(50, 1, 0.1);
    let far = vec![Vec3::splat(10.0), Vec3::splat(-10.0)];
    let density = normalised_density(&pts, 0.05, 0.25 * 0.05);
    let list = PairList::build(&pts, &density, &far, 0.05);
    assert!(list.is_empty());
    let pairs = Pairs::new(&list, 1, DType::F32, &Device::Cpu).unwrap();
    let mut p = Params::new(DType::F32, 1);
    let conv = McConv::full(&mut p, "c", 3, 8, 8).unwrap();
    let out = conv
        .forward(&random_tensor(50, 3, 1, DType::F32), &pairs)
        .unwrap();
    let v: Vec<f32> = values(&out);
    assert_eq!(v, vec![0.0; 16]);
}

/// The same smooth signal on the same surface, sampled uniformly and with a
/// 4:1 step in sampling density across the receptive fields: dividing by the
/// density makes both estimate the same integral (checked against a dense
/// uniform reference). Without the density weights the step biases the
/// non-uniform result towards its dense side.
#[test]
fn mcconv_is_density_invariant() {
    let r = 0.1;
    let centres: Vec<Vec3> = (0..25)
        .map(|i| Vec3::new(0.3 + (i % 5) as f32 * 0.1, 0.0, 0.3 + (i / 5) as f32 * 0.1))
        .collect();
    let mut p = Params::new(DType::F32, 7);
    let conv = McConv::depthwise(&mut p, "c", 2, 8).unwrap();
    let run_with = |pts: &[Vec3], weighted: bool| -> Vec<f32> {
        let n = pts.len();
        let f: Vec<f32> = pts
            .iter()
            .flat_map(|q| [(q.x * 3.0).sin() + 1.5, q.x + q.z * q.z])
            .collect();
        // Unweighted: every neighbour counts 1 / (its centre's mean count).
        let density = if weighted {
            normalised_density(pts, r, 0.25 * r)
        } else {
            vec![(n as f32 / 1.44) * std::f32::consts::PI * r * r; n]
        };
        let list = PairList::build(pts, &density, &centres, r);
        let pairs = Pairs::new(&list, 1, DType::F32, &Device::Cpu).unwrap();
        let f = Tensor::from_vec(f, (n, 2), &Device::Cpu).unwrap();
        values(&conv.forward(&f, &pairs).unwrap())
    };
    let run = |pts: &[Vec3]| run_with(pts, true);
    let stepped = |n: usize, seed: u64| -> Vec<Vec3> {
        let mut rng = Pcg32::new(seed, 13);
        (0..n)
            .map(|_| {
                // 80% of the points left of x = 0.6, 20% right of it.
                let x = if rng.next_f32() < 0.8 {
                    rng.next_f32() * 0.6
                } else {
                    0.6 + rng.next_f32() * 0.6
                };
                Vec3::new(x, 0.0, rng.next_f32() * 1.2)
            })
            .collect()
    };
    let reference = run(&plane_points(60_000, 9, 1.2));
    let uniform = run(&plane_points(20_000, 1, 1.2));
    let non_uniform = run(&stepped(20_000, 2));
    let scale = reference.iter().map(|x| x.abs()).fold(0.0f32, f32::max);
    let err = |x: &[f32]| {
        let mean = x.iter().zip(&reference).map(|(a, b)| a - b).sum::<f32>() / x.len() as f32;
        let rms = (x
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f32>()
            / x.len() as f32)
            .sqrt();
        (mean.abs() / scale, rms / scale)
    };
    let (bias_u, rms_u) = err(&uniform);
    let (bias_n, rms_n) = err(&non_uniform);
    // The same stepped cloud without dividing by the density.
    let (bias_raw, _) = err(&run_with(&stepped(20_000, 2), false));
    assert!(
        bias_raw > 3.0 * bias_n,
        "the density weights do not matter? {bias_raw} vs {bias_n}"
    );
    eprintln!("bias: uniform {bias_u:.4}, stepped {bias_n:.4}, stepped unweighted {bias_raw:.4}; rms {rms_u:.4} {rms_n:.4}");
    assert!(scale > 1e-2, "the signal vanished");
    assert!(
        bias_u < 0.03 && bias_n < 0.03,
        "bias: uniform {bias_u}, stepped {bias_n}"
    );
    assert!(
        rms_u < 0.08 && rms_n < 0.08,
        "rms: uniform {rms_u}, stepped {rms_n}"
    );
}

#[test]
fn batch_norm_folding_preserves_outputs() {
    let mut p = Params::new(DType::F32, 2);
    let dense = Dense::new(&mut p, "d", 5, 7).unwrap();
    let x = random_tensor(300, 5, 9, DType::F32);
    // Accumulate running statistics, then compare inference with the fold.
    for _ in 0..50 {
        dense.forward(&x, true).unwrap();
    }
    let inference = dense.forward(&x, false).unwrap();
    let (w, b) = dense.folded().unwrap();
    let folded =
        deeplight::net::layers::lrelu(&x.matmul(&w).unwrap().broadcast_add(&b).unwrap()).unwrap();
    let diff = max_abs_diff(&inference, &folded);
    assert!(diff < 1e-5, "{diff}");
}

/// Every effect and variant runs forward on a small object, finite, with
/// the right output shape, including at a tiny and a huge r0.
#[test]
fn networks_run_for_every_effect_and_variant() {
    let mut r = Pcg32::new(3, 3);
    // A unit sphere cap on a patch of ground.
    let mut pos = Vec::new();
    let mut nrm = Vec::new();
    for _ in 0..1500 {
        let d = Vec3::new(r.next_f32() - 0.5, r.next_f32() - 0.5, r.next_f32() - 0.5)
            .normalize_or(Vec3::Y);
        pos.push(d * 0.4 + Vec3::Y * 0.4);
        nrm.push(d);
    }
    pos.extend(ground_points(&mut r, 500, 1.5));
    nrm.resize(pos.len(), Vec3::Y);
    let queries = (&pos[..300], &nrm[..300]);
    for effect in [Effect::Ao, Effect::Gi, Effect::Sss] {
        for variant in [Variant::Ours, Variant::TwoDOnly, Variant::ThreeDOnly] {
            for r0 in [0.002, 0.03, 0.6] {
                let out =
                    random_network_forward(effect, variant, 1, (&pos, &nrm), queries, r0, true);
                assert_eq!(
                    out.dims(),
                    &[effect.channels() * queries.0.len(), 1],
                    "{effect:?} {variant:?}"
                );
                let v: Vec<f32> = values(&out);
                assert!(
                    v.iter().all(|x| x.is_finite()),
                    "{effect:?} {variant:?} r0 {r0}: non-finite output"
                );
            }
        }
    }
}

/// 3D-only queries with no L0 point in reach get the effect's value with no
/// geometry nearby (AO 1, GI and SSS 0), while queries next to the points
/// get the splat.
#[test]
fn three_d_only_queries_out_of_reach_get_the_empty_value() {
    let pos = ground_points(&mut Pcg32::new(11, 0), 800, 1.0);
    let nrm = vec![Vec3::Y; pos.len()];
    // Two queries on the patch, two 10 units away.
    let queries = [
        Vec3::ZERO,
        Vec3::new(0.1, 0.0, 0.1),
        Vec3::X * 10.0,
        Vec3::Z * 10.0,
    ];
    let qn = [Vec3::Y; 4];
    for (effect, empty) in [(Effect::Ao, 1.0f32), (Effect::Gi, 0.0), (Effect::Sss, 0.0)] {
        assert_eq!(effect.empty_splat_value(), empty);
        let out = random_network_forward(
            effect,
            Variant::ThreeDOnly,
            3,
            (&pos, &nrm),
            (&queries, &qn),
            0.03,
            false,
        );
        let ch = effect.channels();
        let v: Vec<f32> = values(&out);
        // Rows are channel-major: row c * 4 + query.
        for c in 0..ch {
            assert_eq!(v[c * 4 + 2], empty, "{effect:?} channel {c}");
            assert_eq!(v[c * 4 + 3], empty, "{effect:?} channel {c}");
            assert!(v[c * 4].is_finite() && v[c * 4 + 1].is_finite());
        }
        // A random network's splat is not the empty value by accident.
        assert!(
            (0..ch).any(|c| v[c * 4] != empty),
            "{effect:?}: near queries look empty: {v:?}"
        );
    }
}

/// The gather's Monte Carlo weights sum to ~1 per query (it averages over its
/// disc) at both ends of the r0 range. With a kernel narrower than the L0
/// spacing (the first version: 0.2 x 0.05 = 0.01 < r0) the density fell to
/// its floor and the sums drifted with r0.
#[test]
fn gather_weights_are_independent_of_r0() {
    use deeplight::net::pairs::kernel_width;
    use deeplight::points::poisson_disk;
    let pts = plane_points(40_000, 21, 1.0);
    let ids: Vec<u32> = (0..pts.len() as u32).collect();
    let queries: Vec<Vec3> = plane_points(400, 22, 0.6)
        .into_iter()
        .map(|q| q + Vec3::new(0.2, 0.0, 0.2))
        .collect();
    let r = 0.05;
    let mut sums = Vec::new();
    for r0 in [0.02f32, 0.04] {
        let l0: Vec<Vec3> = poisson_disk(&pts, &ids, r0)
            .into_iter()
            .map(|i| pts[i as usize])
            .collect();
        let density = normalised_density(&l0, r, kernel_width(r, 0.2, r0));
        let list = PairList::build(&l0, &density, &queries, r);
        let mut per_query = vec![0.0f32; queries.len()];
        for (c, w) in list.centre.iter().zip(&list.weight) {
            per_query[*c as usize] += w;
        }
        let mean = per_query.iter().sum::<f32>() / per_query.len() as f32;
        sums.push(mean);
    }
    // A Poisson-disk set has an empty disc of radius r0 around each point,
    // which the kernel sum misses: rho is ~25% low, the same at every r0.
    assert!(
        sums.iter().all(|s| *s > 0.8 && *s < 1.5),
        "weight sums per query at r0 0.02 / 0.04: {sums:?}"
    );
    assert!(
        (sums[0] / sums[1] - 1.0).abs() < 0.15,
        "sums drift with r0: {sums:?}"
    );
}

/// The fused convolution (forward and every gradient) equals candle's
/// composed ops, for depthwise and full kernels, shared colour channels and
/// a rotated pair list.
#[test]
fn fused_conv_sum_matches_the_composed_ops() {
    for (full, channels) in [(false, 1), (true, 1), (false, 3), (true, 3)] {
        let dt = DType::F64;
        let (pts, outs, mut pairs) = plane_pairs((300, 7), (90, 8), 0.3, 0.05, channels, dt);
        if channels == 3 {
            // The training augmentation's rotation about +Y (cos, sin).
            pairs.rotation = [0.6, 0.8];
        }
        let mut p = Params::new(dt, 9);
        let conv = if full {
            McConv::full(&mut p, "c", 3, 5, 4).unwrap()
        } else {
            McConv::depthwise(&mut p, "c", 6, 4).unwrap()
        };
        let features =
            Var::from_tensor(&random_tensor(channels * pts.len(), conv.c_in, 4, dt)).unwrap();
        let weights = random_tensor(channels * outs.len(), conv.c_out, 5, dt);
        let run = |composed: bool| {
            let out = if composed {
                conv.forward_composed(features.as_tensor(), &pairs)
            } else {
                conv.forward(features.as_tensor(), &pairs)
            }
            .unwrap();
            let grads = (&out * &weights)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let mut all: Vec<Vec<f64>> = vec![values(&out)];
            for (_, v) in p.named() {
                all.push(values(grads.get(v.as_tensor()).unwrap()));
            }
            all.push(values(grads.get(features.as_tensor()).unwrap()));
            all
        };
        let (fused, composed) = (run(false), run(true));
        for (k, (a, b)) in fused.iter().zip(&composed).enumerate() {
            assert_eq!(a.len(), b.len());
            let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-9);
            let worst = a
                .iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(
                worst <= 1e-12 * scale.max(1.0),
                "full {full} channels {channels}: tensor {k} differs by {worst} (scale {scale})"
            );
        }
    }
}

/// A flat 0.6 x 0.6 patch of 6000 points (normals up) and queries along a
/// line from inside it to beyond its edge (x = 0.3 + the radius), `step`
/// apart: every L0 point near the line enters or leaves the gather radius
/// on the way.
#[allow(clippy::type_complexity)]
fn patch_and_line(step: f32) -> (Vec<Vec3>, Vec<Vec3>, Vec<u32>, Vec<Vec3>, Vec<Vec3>) {
    let pos = ground_points(&mut Pcg32::new(5, 5), 6000, 0.6);
    let nrm = vec![Vec3::Y; pos.len()];
    let ids: Vec<u32> = (0..pos.len() as u32).collect();
    let n = (0.3 / step) as usize;
    let queries: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(0.1 + step * i as f32, 0.0, 0.013))
        .collect();
    let qn = vec![Vec3::Y; n];
    (pos, nrm, ids, queries, qn)
}

/// The largest |output change| / step over queries moving along a line in
/// steps of `step`, for a random network of `variant` (AO) with or without
/// the gather window.
fn max_slope(variant: Variant, window: bool, step: f32) -> f32 {
    let (pos, nrm, ids, queries, qn) = patch_and_line(step);
    let n = queries.len();
    let mut config = NetConfig::new(Effect::Ao, variant);
    config.gather_window = window;
    let mut p = Params::new(DType::F64, 4);
    let net = Network::new(config.clone(), &mut p).unwrap();
    // Positive biases everywhere: no block dead at init.
    for (i, (_, var)) in p.named().enumerate() {
        let shape = var.as_tensor().shape().clone();
        let t = random_tensor(shape.elem_count(), 1, 300 + i as u64, DType::F64)
            .reshape(shape)
            .unwrap();
        var.set(&t).unwrap();
    }
    let g = geometry_at_r0_003(&config, &pos, &nrm, &ids, &queries, &qn, DType::F64).unwrap();
    let x0 = random_tensor(g.level_sizes[0], 3, 1, DType::F64);
    let q = Tensor::from_vec(
        qn.iter()
            .flat_map(|v| [v.x as f64, v.y as f64, v.z as f64])
            .collect::<Vec<f64>>(),
        (n, 3),
        &Device::Cpu,
    )
    .unwrap();
    let v: Vec<f64> = values(&net.forward(&x0, &q, &g, false).unwrap());
    v.windows(2)
        .map(|w| ((w[1] - w[0]).abs() / step as f64) as f32)
        .fold(0.0, f32::max)
}

/// f2D with the window is a continuous function of the query's position:
/// the steepest slope along a line stays put when the step shrinks 10x (it
/// is a Lipschitz bound, not a jump over the step). Without the window a
/// point crossing the radius is a jump, so the slope grows with 1 / step;
/// the 3D-only splat (its fallback blended in) is continuous too.
#[test]
fn the_gather_is_continuous_in_the_query_position() {
    for variant in [Variant::Ours, Variant::TwoDOnly, Variant::ThreeDOnly] {
        let (coarse, fine) = (
            max_slope(variant, true, 1e-4),
            max_slope(variant, true, 1e-5),
        );
        assert!(
            fine < 1.5 * coarse && fine.is_finite(),
            "{variant:?} with the window: slope {coarse} at step 1e-4, {fine} at 1e-5"
        );
    }
    for variant in [Variant::Ours, Variant::TwoDOnly] {
        let (coarse, fine) = (
            max_slope(variant, false, 1e-4),
            max_slope(variant, false, 1e-5),
        );
        assert!(
            fine > 5.0 * coarse,
            "{variant:?} without the window should jump: slope {coarse} at 1e-4, {fine} at 1e-5"
        );
    }
}

/// The steepest |output change| / step of the shipped GI model (trained
/// with the gather window) along a line of queries across a patch edge:
/// flat ground, normals up, unit direct light, albedo 0.5.
fn shipped_gi_slope(step: f32) -> f32 {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/weights/gi.safetensors");
    let loaded = deeplight::net::weights::load(&path, Some((Effect::Gi, Variant::Ours))).unwrap();
    let config = loaded.net.config.clone();
    assert!(
        config.gather_window,
        "the shipped GI model runs with the window"
    );
    let (pos, nrm, ids, line, _) = patch_and_line(step);
    let n = line.len();
    // An instance-norm model takes f2D's statistics from fixed queries
    // spread over the object, as the renderer's statistics queries are;
    // the line's own queries, nearly one point, would give a degenerate
    // variance that changes as the line moves.
    assert!(
        config.instance_norm,
        "the shipped GI model uses instance norm"
    );
    let stats = ground_points(&mut Pcg32::new(9, 9), 500, 0.5);
    let queries: Vec<Vec3> = stats.iter().chain(line.iter()).copied().collect();
    let qn = vec![Vec3::Y; queries.len()];
    let mut g = geometry_at_r0_003(&config, &pos, &nrm, &ids, &queries, &qn, DType::F32).unwrap();
    g.stat_queries = stats.len();
    let channels = Effect::Gi.channels();
    let n0 = g.level_sizes[0];
    // Channel-major rows: normal, direct / light scale, albedo.
    let x0: Vec<f32> = (0..channels * n0)
        .flat_map(|_| [0.0, 1.0, 0.0, 1.0, 0.5])
        .collect();
    let x0 = Tensor::from_vec(x0, (channels * n0, 5), &Device::Cpu).unwrap();
    let nq = queries.len();
    let q: Vec<f32> = (0..channels * nq).flat_map(|_| [0.0, 1.0, 0.0]).collect();
    let q = Tensor::from_vec(q, (channels * nq, 3), &Device::Cpu).unwrap();
    // The forward drops the statistics queries' rows: n per channel remain.
    let v: Vec<f32> = values(&loaded.net.forward(&x0, &q, &g, false).unwrap());
    assert_eq!(v.len(), channels * n);
    // Neighbouring queries of the same channel.
    v.chunks(n)
        .flat_map(|c| c.windows(2).map(|w| (w[1] - w[0]).abs() / step))
        .fold(0.0, f32::max)
}

/// The trained GI model is Lipschitz in the query's position: its steepest
/// slope (normalised units of unit direct light per world unit) is the
/// same at two step sizes and below L = 50 (measured: 31 for the shipped
/// instance-norm export, 2.8 for the running-statistics export it
/// replaced; on a flat patch alone the statistics queries' features barely
/// vary, so normalising by them steepens every slope). A point crossing
/// the gather radius without the window would be a jump, whose slope grows
/// 10x with the 10x smaller step.
#[test]
fn the_shipped_gi_model_is_lipschitz_in_the_query_position() {
    let (coarse, fine) = (shipped_gi_slope(1e-4), shipped_gi_slope(1e-5));
    eprintln!("shipped GI: steepest slope {coarse} at step 1e-4, {fine} at 1e-5");
    assert!(
        fine.is_finite() && fine < 1.5 * coarse.max(1e-3),
        "slope {coarse} at 1e-4, {fine} at 1e-5"
    );
    assert!(fine < 50.0, "slope {fine} above L = 50");
}

/// The network geometry of the continuity tests: levels selected at r0 0.03.
fn geometry_at_r0_003(
    config: &NetConfig,
    pos: &[Vec3],
    nrm: &[Vec3],
    ids: &[u32],
    queries: &[Vec3],
    qn: &[Vec3],
    dtype: DType,
) -> candle_core::Result<NetGeometry> {
    let levels = NetGeometry::levels(config, pos, ids, 0.03);
    NetGeometry::from_hierarchy(config, &levels, pos, nrm, 0.03, queries, qn, dtype)
}

/// A random GI network (three colour channels: the statistics run over
/// every channel's rows) with instance norm on or off, its geometry over a
/// ground-and-bump cloud, and random point and query features; `stats`:
/// the geometry's leading statistics queries (their positions).
fn instance_case(
    instance: bool,
    variant: Variant,
    stats: &[Vec3],
) -> (Network, Tensor, Tensor, NetGeometry) {
    let effect = Effect::Gi;
    let mut r = Pcg32::new(41, 3);
    let pos = ground_points(&mut r, 1500, 1.0);
    let nrm = vec![Vec3::Y; pos.len()];
    let ids: Vec<u32> = (0..pos.len() as u32).collect();
    let queries: Vec<Vec3> = stats
        .iter()
        .copied()
        .chain(ground_points(&mut r, 300, 0.9))
        .collect();
    let qn = vec![Vec3::Y; queries.len()];
    let mut config = NetConfig::new(effect, variant);
    config.instance_norm = instance;
    let mut p = Params::new(DType::F32, 5);
    let net = Network::new(config.clone(), &mut p).unwrap();
    let levels = NetGeometry::levels(&config, &pos, &ids, 0.04);
    let mut g = NetGeometry::from_hierarchy(
        &config,
        &levels,
        &pos,
        &nrm,
        0.04,
        &queries,
        &qn,
        DType::F32,
    )
    .unwrap();
    g.stat_queries = stats.len();
    let ch = effect.channels();
    let x0 = random_tensor(ch * g.level_sizes[0], effect.point_inputs(), 1, DType::F32);
    let q = random_tensor(ch * queries.len(), effect.query_inputs(), 2, DType::F32);
    (net, x0, q, g)
}

/// Instance norm: inference normalises by each object's own statistics,
/// which is what a training step (one object per batch) does, so the two
/// forwards agree; with running statistics (after one step's update) they
/// do not. (Ours: every batch norm is instance-normalised; the ablations'
/// per-point heads keep running statistics.)
#[test]
fn instance_norm_inference_is_the_training_forward() {
    let (net, x0, q, g) = instance_case(true, Variant::Ours, &[]);
    let train = net.forward(&x0, &q, &g, true).unwrap();
    let inference = net.forward(&x0, &q, &g, false).unwrap();
    let d = max_abs_diff(&train, &inference);
    assert!(
        d < 1e-4,
        "instance inference off the training forward by {d}"
    );
    let (net, x0, q, g) = instance_case(false, Variant::Ours, &[]);
    let train = net.forward(&x0, &q, &g, true).unwrap();
    let running = net.forward(&x0, &q, &g, false).unwrap();
    let d = max_abs_diff(&train, &running);
    assert!(d > 1e-2, "running statistics match the batch's ({d})");
}

/// The leading statistics queries give f2D's statistics and no output:
/// when they are a copy of the other queries the result equals the forward
/// without them; when they lie elsewhere the result changes.
#[test]
fn statistics_queries_give_the_f2d_statistics_and_no_output() {
    let (net, x0, q, g) = instance_case(true, Variant::Ours, &[]);
    let alone = net.forward(&x0, &q, &g, false).unwrap();
    let n = g.queries;
    let mut r = Pcg32::new(41, 3);
    // The same queries instance_case draws after the cloud.
    let _ = ground_points(&mut r, 1500, 1.0);
    let same = ground_points(&mut r, 300, 0.9);
    assert_eq!(same.len(), n);
    let (net2, x0b, _, g2) = instance_case(true, Variant::Ours, &same);
    // Query features: the copy's rows lead each channel block.
    let ch = Effect::Gi.channels();
    let fq = Effect::Gi.query_inputs();
    let rows: Vec<Tensor> = (0..ch)
        .flat_map(|k| {
            let block = q.narrow(0, k * n, n).unwrap();
            [block.clone(), block]
        })
        .collect();
    let q2 = Tensor::cat(&rows, 0).unwrap();
    assert_eq!(q2.dims(), &[2 * ch * n, fq]);
    let with_copy = net2.forward(&x0b, &q2, &g2, false).unwrap();
    assert_eq!(with_copy.dims(), alone.dims());
    let d = max_abs_diff(&alone, &with_copy);
    assert!(
        d < 1e-5,
        "statistics from a copy of the queries: off by {d}"
    );
    // Statistics from queries on a far corner of the ground.
    let elsewhere: Vec<Vec3> = same
        .iter()
        .map(|p| *p * 0.2 + Vec3::new(0.35, 0.0, 0.35))
        .collect();
    let (net3, x0c, _, g3) = instance_case(true, Variant::Ours, &elsewhere);
    let moved = net3.forward(&x0c, &q2, &g3, false).unwrap();
    let d = max_abs_diff(&alone, &moved);
    assert!(
        d > 1e-3,
        "statistics from other queries changed nothing ({d})"
    );
}

/// A constant column under instance norm gives exactly beta (its deviations
/// are summed from the first row, so they are exactly 0), not its rounding
/// noise scaled by 1 / sqrt(eps).
#[test]
fn instance_norm_of_a_constant_column_is_beta() {
    let mut p = Params::new(DType::F32, 3);
    let bn = deeplight::net::layers::BatchNorm::new(&mut p, "bn", 2).unwrap();
    bn.own_stats.set(true);
    p.get("bn.beta")
        .unwrap()
        .set(&Tensor::new(&[0.25f32, -0.5], &Device::Cpu).unwrap())
        .unwrap();
    let col: Vec<f32> = (0..999).flat_map(|i| [0.1f32, i as f32 * 0.01]).collect();
    let x = Tensor::from_vec(col, (999, 2), &Device::Cpu).unwrap();
    let y: Vec<f32> = values(&bn.forward(&x, false).unwrap());
    assert!(y.chunks(2).all(|r| r[0] == 0.25), "{:?}", &y[..6]);
    let second: Vec<f32> = y.chunks(2).map(|r| r[1]).collect();
    let mean = second.iter().sum::<f32>() / second.len() as f32;
    assert!((mean + 0.5).abs() < 1e-4, "mean {mean}");
}
