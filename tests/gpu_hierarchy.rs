//! The GPU point hierarchy (PointHierarchyPass) against the CPU reference:
//! every set's points, ids and counts equal PointHierarchy::build, every
//! grid equals GridLayout::build, the Poisson rounds equal
//! poisson_disk_rounds', and builds are deterministic (lavapipe, validation on).

mod common;

use common::gpu::{cmd_copy_buffer, cmd_host_read_barrier, readback, storage_buffer};
use common::*;
use deeplight::gpu::{one_shot, Buffer, GpuTimer};
use deeplight::graph::FrameGraph;
use deeplight::net::{Effect, NetConfig, Variant};
use deeplight::points::{poisson_disk_rounds, rank, PointHierarchy};
use deeplight::render::point_cloud::scene_samples;
use deeplight::render::point_hierarchy::{
    poisson_rounds, PointHierarchyPass, Select, MAX_POISSON_ROUNDS, POISSON_LEVELS,
    ROUND_ARGS_BASE, SCAN_BLOCK, SCAN_ITEMS,
};
use deeplight::render::point_layouts::{CloudPoint, PART_GROUND, PART_OBJECT};
use deeplight::render::point_levels::{
    grid_cell_sizes, GridLayout, GridParams, SetCounts, POINT_GROUP, POINT_SETS,
};
use deeplight::scene::Scene;
use glam::Vec3;

/// One set read back: the valid prefix of each buffer.
#[derive(Debug, Clone, PartialEq)]
struct SetData {
    points: Vec<CloudPoint>,
    ids: Vec<u32>,
    starts: Vec<u32>,
    entries: Vec<u32>,
    grid: GridParams,
}

#[derive(Debug, Clone, PartialEq)]
struct Built {
    counts: SetCounts,
    sets: Vec<SetData>,
    rounds: [Option<u32>; POISSON_LEVELS],
}

/// Builds the hierarchy of `samples` at `r0` and reads every buffer back.
fn build(pass: &mut PointHierarchyPass, samples: &[CloudPoint], r0: f32) -> Built {
    let ctx = pass.levels().context().clone();
    let input = storage_buffer(&ctx, "test samples", samples);
    let levels = pass.levels();
    let counts_rb = readback(&ctx, "test readback", levels.counts.size);
    let args_rb = readback(&ctx, "test readback", pass.args().size);
    let set_rb: Vec<[Buffer; 4]> = levels
        .sets
        .iter()
        .map(|s| {
            [&s.points, &s.ids, &s.grid_starts, &s.grid_entries]
                .map(|b| readback(&ctx, "test readback", b.size))
        })
        .collect();
    let config = config();
    one_shot(&ctx, |cmd| {
        let mut graph = FrameGraph::begin(&ctx, cmd, None);
        let select = Select {
            samples: &input,
            count: samples.len() as u32,
            r0,
            config: &config,
        };
        graph.run(cmd, pass, &select);
        graph.finish(cmd);
        let levels = pass.levels();
        cmd_copy_buffer(&ctx, cmd, &levels.counts, &counts_rb);
        cmd_copy_buffer(&ctx, cmd, pass.args(), &args_rb);
        for (s, rb) in levels.sets.iter().zip(&set_rb) {
            for (src, dst) in [&s.points, &s.ids, &s.grid_starts, &s.grid_entries]
                .into_iter()
                .zip(rb)
            {
                cmd_copy_buffer(&ctx, cmd, src, dst);
            }
        }
        cmd_host_read_barrier(&ctx, cmd);
        Ok(())
    })
    .unwrap();
    let counts: SetCounts = bytemuck::pod_read_unaligned(&counts_rb.read_bytes().unwrap()[..128]);
    let u32s = |b: &Buffer, n: usize| -> Vec<u32> {
        bytemuck::cast_slice(&b.read_bytes().unwrap()[..n * 4]).to_vec()
    };
    let sets = set_rb
        .iter()
        .enumerate()
        .map(|(s, [points, ids, starts, entries])| {
            let n = counts.set(s) as usize;
            let grid = pass.levels().sets[s].grid;
            SetData {
                points: bytemuck::cast_slice(&points.read_bytes().unwrap()[..n * 32]).to_vec(),
                ids: u32s(ids, n),
                starts: u32s(starts, grid.bucket_mask as usize + 2),
                entries: u32s(entries, n),
                grid,
            }
        })
        .collect();
    let rounds = poisson_rounds(args_rb.read_bytes().unwrap());
    Built {
        counts,
        sets,
        rounds,
    }
}

fn config() -> NetConfig {
    NetConfig::new(Effect::Ao, Variant::Ours)
}

fn bytes(points: &[CloudPoint]) -> &[u8] {
    bytemuck::cast_slice(points)
}

/// Equal bytes in every read-back buffer range.
fn same_bits(a: &Built, b: &Built) -> bool {
    a == b
        && a.sets
            .iter()
            .zip(&b.sets)
            .all(|(x, y)| bytes(&x.points) == bytes(&y.points))
}

fn positions(points: &[CloudPoint]) -> Vec<Vec3> {
    points
        .iter()
        .map(|p| Vec3::from_slice(&p.position[..3]))
        .collect()
}

fn radii(r0: f32, config: &NetConfig) -> [f32; 4] {
    [
        r0,
        config.level_radii[0],
        config.level_radii[1],
        config.level_radii[2],
    ]
}

/// The five sets of the CPU reference: (points, sample ids).
fn cpu_sets(samples: &[CloudPoint], r0: f32) -> Vec<(Vec<CloudPoint>, Vec<u32>)> {
    let pos = positions(samples);
    let ids: Vec<u32> = (0..samples.len() as u32).collect();
    let h = PointHierarchy::build(&pos, &ids, &radii(r0, &config()), 0);
    let mut sets = vec![(samples.to_vec(), ids)];
    for l in 0..POISSON_LEVELS {
        let indices = h
            .levels
            .get(l)
            .map(|l| l.indices.clone())
            .unwrap_or_default();
        sets.push((
            indices.iter().map(|&i| samples[i as usize]).collect(),
            indices,
        ));
    }
    sets
}

/// The GPU build equals the CPU reference: sets (ids, points, order, counts),
/// dispatch sizes, status, grids (GridLayout::build of the read-back set),
/// and the rounds of each level (poisson_disk_rounds).
fn assert_matches_cpu(label: &str, gpu: &Built, samples: &[CloudPoint], r0: f32, capacity: u32) {
    let config = config();
    let want = cpu_sets(samples, r0);
    let cells = grid_cell_sizes(r0, &config);
    for (s, (points, ids)) in want.iter().enumerate() {
        let got = &gpu.sets[s];
        assert_eq!(
            gpu.counts.set(s) as usize,
            ids.len(),
            "{label}: count of set {s}"
        );
        assert_eq!(
            gpu.counts.dispatch[s],
            [(ids.len() as u32).div_ceil(POINT_GROUP), 1, 1, 0],
            "{label}: dispatch of set {s}"
        );
        assert!(got.ids == *ids, "{label}: ids of set {s} differ");
        assert!(
            bytes(&got.points) == bytes(points),
            "{label}: points of set {s} differ"
        );
        let layout = GridLayout::build(&positions(&got.points), cells[s], capacity);
        assert_eq!(got.grid, layout.params, "{label}: grid params of set {s}");
        assert!(
            got.starts == layout.starts,
            "{label}: grid starts of set {s} differ"
        );
        assert!(
            got.entries == layout.entries,
            "{label}: grid entries of set {s} differ"
        );
    }
    assert_eq!(gpu.counts.status, [0; 4], "{label}: status");
    let radii = radii(r0, &config);
    for l in 0..POISSON_LEVELS {
        let (points, ids) = &want[l];
        let (_, cpu_rounds) = poisson_disk_rounds(&positions(points), ids, radii[l]);
        assert_eq!(
            gpu.rounds[l],
            Some(cpu_rounds as u32),
            "{label}: rounds of level {l}"
        );
    }
}

/// The default scene's samples evaluated on the CPU at rest.
fn default_scene_points(scene: &Scene, n: usize, seed: u64) -> Vec<CloudPoint> {
    let g = scene.geometry_at(0.0);
    scene_samples(scene, n, seed, deeplight::points::LEGACY_GROUND_PATCH)
        .iter()
        .map(|s| {
            let (p, normal) = if s.part == PART_OBJECT {
                evaluate_on_object(s, &g.object)
            } else {
                assert_eq!(s.part, PART_GROUND);
                (Vec3::new(s.u, 0.0, s.v), Vec3::Y)
            };
            point(p, normal, s.part)
        })
        .collect()
}

fn point(p: Vec3, n: Vec3, part: u32) -> CloudPoint {
    CloudPoint {
        position: [p.x, p.y, p.z, part as f32],
        normal: [n.x, n.y, n.z, 0.0],
    }
}

fn cloud(positions: impl IntoIterator<Item = Vec3>) -> Vec<CloudPoint> {
    positions
        .into_iter()
        .enumerate()
        .map(|(i, p)| point(p, Vec3::new(0.0, 1.0, i as f32 * 1e-3), PART_GROUND))
        .collect()
}

fn random_unit(n: usize, seed: u64) -> Vec<Vec3> {
    let mut r = deeplight::util::rng::Pcg32::new(seed, 11);
    (0..n)
        .map(|_| Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()))
        .collect()
}

/// Runs `test` on a hierarchy pass for `capacity` samples; the validation
/// check follows once the pass and its context are gone.
fn with_pass(capacity: u32, test: impl FnOnce(&mut PointHierarchyPass)) {
    with_context(|ctx| test(&mut PointHierarchyPass::create(ctx, capacity).unwrap()));
}

#[test]
fn levels_match_cpu_on_the_default_scene() {
    let scene = scene("default.toml");
    let n = 20_000;
    let samples = default_scene_points(&scene, n, 7);
    with_pass(n as u32, |pass| {
        for r0 in [0.01, 0.02, 0.04, 0.002, 0.2] {
            let gpu = build(pass, &samples, r0);
            let label = format!("default scene, r0 = {r0}");
            assert_matches_cpu(&label, &gpu, &samples, r0, n as u32);
            // Not a degenerate comparison: the levels coarsen.
            let c: Vec<u32> = (0..POINT_SETS).map(|s| gpu.counts.set(s)).collect();
            assert!(
                c[1] > 0 && c.windows(2).all(|w| w[1] <= w[0]),
                "{label}: {c:?}"
            );
        }
    });
}

#[test]
fn adversarial_inputs_match_cpu() {
    let capacity = 4000;
    let r0 = 0.01;
    let dup = random_unit(400, 2);
    let cases: Vec<(&str, Vec<CloudPoint>)> = vec![
        // Every point in one cell of every grid (one bucket holds all).
        (
            "one cell",
            cloud(random_unit(3000, 1).into_iter().map(|p| p * 0.009 + 0.0005)),
        ),
        // 8 copies of each of 400 positions, interleaved (different ids).
        ("duplicates", cloud((0..3200).map(|i| dup[i % 400] * 0.5))),
        // Spacing r0 / 4 along x, and exactly r0 along a diagonal (distances
        // at the boundary), through negative cells.
        (
            "line",
            cloud((0..2000).map(|i| Vec3::new(i as f32 * 0.0025 - 2.0, 0.0, 0.0))),
        ),
        (
            "diagonal at r0 spacing",
            cloud((0..1500).map(|i| Vec3::new(1.0, 1.0, 0.0).normalize() * (i as f32 * r0))),
        ),
        // A far-away cluster (large cell coordinates) beside a near one.
        (
            "far clusters",
            cloud(random_unit(2000, 3).into_iter().enumerate().map(|(i, p)| {
                if i % 2 == 0 {
                    p * 0.3 + Vec3::new(1000.0, -500.0, 20.0)
                } else {
                    p * 0.3
                }
            })),
        ),
        ("single point", cloud([Vec3::new(0.3, 0.1, -0.2)])),
        ("two close points", cloud([Vec3::ZERO, Vec3::splat(0.001)])),
        ("no points", Vec::new()),
    ];
    with_pass(capacity, |pass| {
        for (label, samples) in &cases {
            for r0 in [r0, 0.05] {
                let gpu = build(pass, samples, r0);
                assert_matches_cpu(&format!("{label}, r0 = {r0}"), &gpu, samples, r0, capacity);
            }
        }
    });
}

/// Points spread far apart (one per cell) hash into 2048 buckets: many
/// buckets hold several cells (collisions), and the grids still equal the
/// layout; the levels, a copy of the samples at every radius, too.
#[test]
fn grids_equal_the_cpu_layout_under_collisions() {
    let capacity = 1000;
    with_pass(capacity, |pass| {
        let samples = cloud(random_unit(1000, 4).into_iter().map(|p| p * 40.0 - 20.0));
        let gpu = build(pass, &samples, 0.01);
        assert_matches_cpu("sparse cloud", &gpu, &samples, 0.01, capacity);
        // Collisions really happen: buckets holding points of different cells.
        let set0 = &gpu.sets[0];
        let pos = positions(&set0.points);
        let buckets = set0.grid.bucket_mask as usize + 1;
        let colliding = (0..buckets)
            .filter(|&b| {
                let cells: std::collections::HashSet<glam::IVec3> = set0.entries
                    [set0.starts[b] as usize..set0.starts[b + 1] as usize]
                    .iter()
                    .map(|&j| (pos[j as usize] * set0.grid.inv_cell).floor().as_ivec3())
                    .collect();
                cells.len() > 1
            })
            .count();
        assert!(colliding > 50, "only {colliding} buckets with collisions");
    });
}

#[test]
fn building_twice_gives_identical_bytes() {
    let scene = scene("default.toml");
    let a = default_scene_points(&scene, 8000, 1);
    let b = default_scene_points(&scene, 3000, 2);
    with_pass(8000, |pass| {
        let first = build(pass, &a, 0.015);
        let again = build(pass, &a, 0.015);
        assert!(
            same_bits(&first, &again),
            "two builds of the same samples differ"
        );
        // Nothing carries over from a different build in between.
        let other = build(pass, &b, 0.03);
        assert!(other != first);
        let after = build(pass, &a, 0.015);
        assert!(
            same_bits(&first, &after),
            "a build depends on the build before it"
        );
    });
}

/// A line whose ranks increase along it needs one round per two points:
/// after MAX_POISSON_ROUNDS the level is unfinished, the status says so, and
/// what was accepted is still a subset of the CPU's choice.
#[test]
fn round_limit_sets_the_status_flag() {
    let n = 400u32;
    let r0 = 0.01;
    let mut by_rank: Vec<u32> = (0..n).collect();
    by_rank.sort_by_key(|&id| rank(id));
    let mut pos = vec![Vec3::ZERO; n as usize];
    for (t, &id) in by_rank.iter().enumerate() {
        pos[id as usize] = Vec3::new(t as f32 * 0.75 * r0, 0.0, 0.0);
    }
    let samples = cloud(pos.iter().copied());
    let ids: Vec<u32> = (0..n).collect();
    let (cpu_l0, cpu_rounds) = poisson_disk_rounds(&pos, &ids, r0);
    assert!(
        cpu_rounds > MAX_POISSON_ROUNDS as usize,
        "{cpu_rounds} rounds"
    );
    with_pass(n, |pass| {
        let gpu = build(pass, &samples, r0);
        assert_eq!(gpu.counts.status[0], 1, "status {:?}", gpu.counts.status);
        assert_eq!(gpu.rounds[0], None);
        let l0 = &gpu.sets[1].ids;
        assert_eq!(l0.len(), MAX_POISSON_ROUNDS as usize, "one point per round");
        assert!(l0.windows(2).all(|w| w[0] < w[1]));
        assert!(l0.iter().all(|i| cpu_l0.contains(i)));
        // The next build of an ordinary cloud clears the flag.
        let fine = cloud(random_unit(300, 5));
        let gpu = build(pass, &fine, 0.05);
        assert_matches_cpu("after the limit", &gpu, &fine, 0.05, n);
    });
}

#[test]
fn shader_constants_agree() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/shaders-glsl/common/hierarchy_pass.glsl"
    );
    let src = std::fs::read_to_string(path).unwrap();
    let get = |name: &str| -> u32 {
        src.lines()
            .find_map(|l| l.trim().strip_prefix(&format!("#define {name} ")))
            .unwrap_or_else(|| panic!("{name} not defined"))
            .trim()
            .trim_end_matches('u')
            .parse()
            .unwrap()
    };
    assert_eq!(get("MAX_POISSON_ROUNDS"), MAX_POISSON_ROUNDS);
    assert_eq!(get("SCAN_ITEMS"), SCAN_ITEMS);
    assert_eq!(get("SCAN_BLOCK"), SCAN_BLOCK);
    assert_eq!(get("ROUND_ARGS_BASE"), ROUND_ARGS_BASE);
}

/// GPU time of the pass (timestamps, median and min of 5 builds) and the
/// rounds per level on the default scene (docs/gpu-hierarchy.md). Run:
/// `cargo test --test gpu_hierarchy -- --ignored --nocapture hierarchy_timings`
/// (shaders run in the driver: the Rust profile does not matter).
#[test]
#[ignore]
fn hierarchy_timings() {
    let scene = scene("default.toml");
    let ctx = context();
    let config = config();
    println!("device: {}", ctx.device_name);
    println!("samples  r0    counts (samples, L0..L3)         rounds (L0..L3)  GPU ms (median, min of 5)");
    for n in [20_000usize, 65_536, 200_000] {
        let samples = default_scene_points(&scene, n, 7);
        let mut pass = PointHierarchyPass::create(&ctx, n as u32).unwrap();
        let input = storage_buffer(&ctx, "timing samples", &samples);
        let mut timer = GpuTimer::new(&ctx, 2).unwrap();
        for r0 in [0.01f32, 0.02, 0.03] {
            let mut times = Vec::new();
            for _ in 0..5 {
                one_shot(&ctx, |cmd| {
                    let mut graph = FrameGraph::begin(&ctx, cmd, Some(&mut timer));
                    let select = Select {
                        samples: &input,
                        count: n as u32,
                        r0,
                        config: &config,
                    };
                    graph.run(cmd, &mut pass, &select);
                    graph.finish(cmd);
                    Ok(())
                })
                .unwrap();
                times.push(timer.results()[0].ms);
            }
            times.sort_by(f64::total_cmp);
            let gpu = build(&mut pass, &samples, r0);
            let counts: Vec<u32> = (0..POINT_SETS).map(|s| gpu.counts.set(s)).collect();
            let rounds = gpu.rounds.map(|r| r.map_or("-".into(), |r| r.to_string()));
            println!(
                "{n:>7}  {r0:<4}  {:<31}  {:<15}  {:.1}, {:.1}",
                format!("{counts:?}"),
                rounds.join(" "),
                times[2],
                times[0]
            );
        }
    }
    drop(ctx);
    assert_no_validation_errors();
}
