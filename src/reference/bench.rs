//! `deeplight bench trace`: incoherent ray throughput of the path tracer
//! (AO rays and full GI paths) on the shipped scene and on a procedural
//! ~100k-triangle scene, and the variance of the AO and GI estimators per
//! sample count for random vs Owen-scrambled Sobol sampling.

use std::fmt::Write as _;
use std::time::Instant;

use glam::{Vec2, Vec3};

use super::sampling::{item_seed, Rng};
use super::{
    ReferenceError, SamplerKind, SurfacePoint, TraceLight, TraceParams, TraceScene, TraceStats,
};
use crate::scene::{FrameGeometry, Ground, Material, Scene, TriMesh};
use crate::util::luminance;

/// What to measure.
#[derive(Clone, Copy, Debug)]
pub struct TraceBenchOptions {
    /// Query points per scene (object and ground near it).
    pub points: usize,
    /// AO rays per point.
    pub ao_spp: u32,
    /// GI paths per point.
    pub gi_spp: u32,
    /// Points and repetitions (seeds) of the variance table (0 points: skip it).
    pub variance_points: usize,
    pub variance_reps: u32,
    pub seed: u64,
}

impl Default for TraceBenchOptions {
    fn default() -> Self {
        TraceBenchOptions {
            points: 8192,
            ao_spp: 256,
            gi_spp: 64,
            variance_points: 32,
            variance_reps: 64,
            seed: 1,
        }
    }
}

/// The 20 faces of the icosahedron on the 12 vertices (+-1, +-t, 0),
/// (0, +-1, +-t), (+-t, 0, +-1) in that order, counter-clockwise outside.
pub const ICOSAHEDRON_FACES: [[u32; 3]; 20] = [
    [0, 11, 5],
    [0, 5, 1],
    [0, 1, 7],
    [0, 7, 10],
    [0, 10, 11],
    [1, 5, 9],
    [5, 11, 4],
    [11, 10, 2],
    [10, 7, 6],
    [7, 1, 8],
    [3, 9, 4],
    [3, 4, 2],
    [3, 2, 6],
    [3, 6, 8],
    [3, 8, 9],
    [4, 9, 5],
    [2, 4, 11],
    [6, 2, 10],
    [8, 6, 7],
    [9, 8, 1],
];

/// A sphere of frequency-`n` geodesic triangles (20 n^2 triangles),
/// radially displaced by a sum of sines (bumps that occlude each other),
/// resting on y = 0, about 1 unit across.
pub fn displaced_sphere(n: u32) -> TriMesh {
    const T: f32 = 1.618_034;
    let v = [
        Vec3::new(-1.0, T, 0.0),
        Vec3::new(1.0, T, 0.0),
        Vec3::new(-1.0, -T, 0.0),
        Vec3::new(1.0, -T, 0.0),
        Vec3::new(0.0, -1.0, T),
        Vec3::new(0.0, 1.0, T),
        Vec3::new(0.0, -1.0, -T),
        Vec3::new(0.0, 1.0, -T),
        Vec3::new(T, 0.0, -1.0),
        Vec3::new(T, 0.0, 1.0),
        Vec3::new(-T, 0.0, -1.0),
        Vec3::new(-T, 0.0, 1.0),
    ];
    let faces = ICOSAHEDRON_FACES;
    let displace = |d: Vec3| {
        let d = d.normalize();
        let r = 1.0
            + 0.12 * (9.0 * d.x).sin() * (7.0 * d.y).sin() * (8.0 * d.z).sin()
            + 0.05 * (23.0 * d.y + 3.0 * d.x).sin();
        d * (0.5 * r)
    };
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for f in faces {
        let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
        let base = positions.len() as u32;
        // Rows i = 0..=n, row i has n - i + 1 vertices.
        for i in 0..=n {
            for j in 0..=(n - i) {
                let p = a + (b - a) * (i as f32 / n as f32) + (c - a) * (j as f32 / n as f32);
                positions.push(displace(p));
            }
        }
        let at = |i: u32, j: u32| {
            // Start of row i: sum_{k<i} (n - k + 1).
            let start: u32 = (0..i).map(|k| n - k + 1).sum();
            base + start + j
        };
        for i in 0..n {
            for j in 0..(n - i) {
                indices.extend([at(i, j), at(i + 1, j), at(i, j + 1)]);
                if j + 1 < n - i {
                    indices.extend([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
                }
            }
        }
    }
    let min_y = positions.iter().fold(f32::INFINITY, |m, p| m.min(p.y));
    for p in &mut positions {
        p.y -= min_y;
    }
    let normals = crate::scene::animation::vertex_normals(&positions, &indices);
    TriMesh {
        positions,
        normals,
        indices,
    }
}

/// `n` query points: three quarters area-uniform on the object (with its
/// interpolated normals), one quarter uniform on the ground within 0.8 of the
/// object's centre (normal +Y).
pub fn sample_points(object: &TriMesh, n: usize, seed: u64) -> Vec<SurfacePoint> {
    let tris: Vec<[Vec3; 3]> = object
        .indices
        .chunks_exact(3)
        .map(|t| [0, 1, 2].map(|k| object.positions[t[k] as usize]))
        .collect();
    let mut cdf = Vec::with_capacity(tris.len());
    let mut acc = 0.0f64;
    for t in &tris {
        acc += 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length() as f64;
        cdf.push(acc);
    }
    let (lo, hi) = object
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), p| {
            (a.min(*p), b.max(*p))
        });
    let centre = (lo + hi) * 0.5;
    let mut rng = Rng::from_seed(item_seed(seed, 0, 77));
    (0..n)
        .map(|i| {
            if i % 4 == 3 || tris.is_empty() || acc <= 0.0 {
                let r = 0.8 * rng.next_f32().sqrt();
                let phi = std::f32::consts::TAU * rng.next_f32();
                SurfacePoint {
                    position: Vec3::new(centre.x + r * phi.cos(), 0.0, centre.z + r * phi.sin()),
                    normal: Vec3::Y,
                    on_object: false,
                }
            } else {
                let x = rng.next_f32() as f64 * acc;
                let k = cdf.partition_point(|&c| c < x).min(tris.len() - 1);
                let t = object.indices[3 * k..3 * k + 3].iter().map(|&v| v as usize);
                let t: Vec<usize> = t.collect();
                let Vec2 { x: mut u, y: mut v } = rng.next_2d();
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                let w = 1.0 - u - v;
                let p = object.positions[t[0]] * w
                    + object.positions[t[1]] * u
                    + object.positions[t[2]] * v;
                let nrm = (object.normals[t[0]] * w
                    + object.normals[t[1]] * u
                    + object.normals[t[2]] * v)
                    .normalize_or(Vec3::Y);
                SurfacePoint {
                    position: p,
                    normal: nrm,
                    on_object: true,
                }
            }
        })
        .collect()
}

/// Throughput on one scene.
#[derive(Clone, Debug)]
pub struct SceneThroughput {
    pub name: String,
    pub triangles: usize,
    pub build_ms: f64,
    pub ao_rays: u64,
    pub ao_seconds: f64,
    pub gi_paths: u64,
    pub gi_rays: u64,
    pub gi_seconds: f64,
}

/// Mean per-point variance of an estimator at one sample count.
#[derive(Clone, Debug)]
pub struct VarianceRow {
    pub effect: &'static str,
    pub spp: u32,
    pub random: f64,
    pub sobol: f64,
    /// Mean value over the points (for scale).
    pub mean: f64,
}

#[derive(Clone, Debug)]
pub struct TraceBench {
    pub threads: usize,
    pub cores: usize,
    pub scenes: Vec<SceneThroughput>,
    pub variance: Vec<VarianceRow>,
    pub variance_points: usize,
    pub variance_reps: u32,
}

const REPEATS: usize = 3;

fn throughput(
    name: &str,
    geometry: &FrameGeometry,
    material: &Material,
    ground: &Ground,
    light: TraceLight,
    ao_radius: f32,
    opts: &TraceBenchOptions,
) -> Result<(SceneThroughput, TraceScene, Vec<SurfacePoint>), ReferenceError> {
    let t0 = Instant::now();
    let trace = TraceScene::new(geometry, material, ground, light)?;
    let build_ms = t0.elapsed().as_secs_f64() * 1e3;
    let points = sample_points(&geometry.object, opts.points, opts.seed);
    let params = TraceParams::new(opts.ao_spp, opts.seed);
    let (ao_seconds, ao) = timed(&trace, || trace.ao(&points, ao_radius, &params).map(drop))?;
    let params = TraceParams::new(opts.gi_spp, opts.seed);
    let (gi_seconds, gi) = timed(&trace, || trace.indirect(&points, &params).map(drop))?;
    Ok((
        SceneThroughput {
            name: name.to_string(),
            triangles: trace.triangle_count(),
            build_ms,
            ao_rays: ao.shadow_rays,
            ao_seconds,
            gi_paths: points.len() as u64 * opts.gi_spp as u64,
            gi_rays: gi.rays + gi.shadow_rays,
            gi_seconds,
        },
        trace,
        points,
    ))
}

/// Runs `work` REPEATS times (the same work each time): the median time in
/// seconds and the tracer's counters of one run.
fn timed(
    trace: &TraceScene,
    mut work: impl FnMut() -> Result<(), ReferenceError>,
) -> Result<(f64, TraceStats), ReferenceError> {
    let mut times = Vec::new();
    let mut stats = TraceStats::default();
    for _ in 0..REPEATS {
        trace.reset_stats();
        let t0 = Instant::now();
        work()?;
        times.push(t0.elapsed().as_secs_f64());
        stats = trace.stats();
    }
    times.sort_by(f64::total_cmp);
    Ok((times[times.len() / 2], stats))
}

/// Mean over points of the variance over `reps` seeds, for one estimator.
fn variance_of(
    reps: u32,
    mut run: impl FnMut(u64) -> Result<Vec<f64>, ReferenceError>,
) -> Result<(f64, f64), ReferenceError> {
    let runs: Vec<Vec<f64>> = (0..reps as u64)
        .map(|r| run(1000 + r))
        .collect::<Result<_, _>>()?;
    let p = runs[0].len();
    let (mut var, mut mean) = (0.0, 0.0);
    for i in 0..p {
        let m = runs.iter().map(|r| r[i]).sum::<f64>() / reps as f64;
        let v = runs.iter().map(|r| (r[i] - m).powi(2)).sum::<f64>() / (reps as f64 - 1.0);
        var += v;
        mean += m;
    }
    Ok((var / p as f64, mean / p as f64))
}

/// Runs the whole benchmark: throughput on `scene` at time `t` and on the
/// procedural scene, then the variance table on `scene`'s points.
pub fn bench_trace(
    scene: &Scene,
    t: f32,
    opts: &TraceBenchOptions,
) -> Result<TraceBench, ReferenceError> {
    let mut scenes = Vec::new();
    let geometry = scene.geometry_at(t);
    let light = TraceLight::from_light(&scene.light);
    let (s, trace, points) = throughput(
        &format!(
            "{} ({})",
            scene.object_name,
            scene
                .source
                .as_ref()
                .and_then(|p| p.file_name())
                .map_or("?".into(), |p| p.to_string_lossy().into_owned())
        ),
        &geometry,
        &scene.material,
        &scene.ground,
        light.clone(),
        scene.ao_radius,
        opts,
    )?;
    scenes.push(s);
    let proc_geometry = FrameGeometry {
        object: displaced_sphere(71),
        ground: scene.ground.mesh(),
    };
    let opaque = Material {
        albedo: scene.material.albedo,
        medium: None,
    };
    let (s, _, _) = throughput(
        "displaced geodesic sphere (procedural)",
        &proc_geometry,
        &opaque,
        &scene.ground,
        light,
        scene.ao_radius,
        opts,
    )?;
    scenes.push(s);

    let mut variance = Vec::new();
    let vp: Vec<SurfacePoint> = points.iter().copied().take(opts.variance_points).collect();
    if !vp.is_empty() && opts.variance_reps >= 2 {
        for spp in [1u32, 4, 16, 64, 256] {
            let row = |effect: &'static str| -> Result<VarianceRow, ReferenceError> {
                let mut vals = [0.0f64; 2];
                let mut mean = 0.0;
                for (k, sampler) in [SamplerKind::Random, SamplerKind::Sobol]
                    .into_iter()
                    .enumerate()
                {
                    let (v, m) = variance_of(opts.variance_reps, |seed| {
                        let params = TraceParams::new(spp, seed).with_sampler(sampler);
                        Ok(if effect == "ao" {
                            trace
                                .ao(&vp, scene.ao_radius, &params)?
                                .into_iter()
                                .map(f64::from)
                                .collect()
                        } else {
                            trace
                                .indirect(&vp, &params)?
                                .into_iter()
                                .map(|e| luminance(e) as f64)
                                .collect()
                        })
                    })?;
                    vals[k] = v;
                    mean = m;
                }
                Ok(VarianceRow {
                    effect,
                    spp,
                    random: vals[0],
                    sobol: vals[1],
                    mean,
                })
            };
            variance.push(row("ao")?);
            if trace.light().gives_light() {
                variance.push(row("gi")?);
            }
        }
    }
    Ok(TraceBench {
        threads: rayon::current_num_threads(),
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        scenes,
        variance,
        variance_points: vp.len(),
        variance_reps: opts.variance_reps,
    })
}

/// A markdown table's column: its header and how it shows a row.
type Column<T> = (&'static str, fn(&T) -> String);

impl SceneThroughput {
    const COLUMNS: [Column<Self>; 6] = [
        ("scene", |t| t.name.clone()),
        ("triangles", |t| t.triangles.to_string()),
        ("BVH build", |t| format!("{:.0} ms", t.build_ms)),
        ("AO rays/s", |t| ray_rate(t.ao_rays, t.ao_seconds)),
        ("GI paths/s", |t| {
            format!("{:.3} M", t.gi_paths as f64 / t.gi_seconds / 1e6)
        }),
        ("GI rays/s", |t| ray_rate(t.gi_rays, t.gi_seconds)),
    ];
}

impl VarianceRow {
    const COLUMNS: [Column<Self>; 8] = [
        ("effect", |r| r.effect.to_string()),
        ("spp", |r| r.spp.to_string()),
        ("mean", |r| format!("{:.4}", r.mean)),
        ("var random", |r| format!("{:.3e}", r.random)),
        ("var sobol", |r| format!("{:.3e}", r.sobol)),
        ("random/sobol", |r| {
            format!("{:.2}", r.random / r.sobol.max(1e-30))
        }),
        ("spp*var random", |r| {
            format!("{:.3e}", r.random * r.spp as f64)
        }),
        ("spp*var sobol", |r| {
            format!("{:.3e}", r.sobol * r.spp as f64)
        }),
    ];
}

/// Appends a markdown table: the header, its rule and a row per item; each
/// column is its header and how it shows an item.
fn markdown_table<T>(s: &mut String, columns: &[Column<T>], items: &[T]) {
    let line = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    s.push_str(&line(columns.iter().map(|(h, _)| h.to_string()).collect()));
    s.push_str(&format!("|{}\n", "---|".repeat(columns.len())));
    for item in items {
        s.push_str(&line(columns.iter().map(|(_, cell)| cell(item)).collect()));
    }
}

/// Millions of rays per second, with the count and the time behind it.
fn ray_rate(rays: u64, seconds: f64) -> String {
    format!(
        "{:.2} M ({} rays, {:.2} s)",
        rays as f64 / seconds / 1e6,
        rays,
        seconds
    )
}

impl std::fmt::Display for TraceBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "CPU path tracer: {} cores available, {} rayon threads",
            self.cores, self.threads
        );
        markdown_table(&mut s, &SceneThroughput::COLUMNS, &self.scenes);
        if !self.variance.is_empty() {
            let _ = writeln!(
                s,
                "\nVariance of the estimate per point (mean over {} points, {} seeds each; GI: luminance of E_indirect):",
                self.variance_points, self.variance_reps
            );
            markdown_table(&mut s, &VarianceRow::COLUMNS, &self.variance);
        }
        f.write_str(&s)
    }
}
