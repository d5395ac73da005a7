//! `deeplight bake`: turns a pool of meshes and procedural shapes into
//! per-point training data (one safetensors file per object plus a JSON
//! manifest), labelled by the path tracer. Deterministic from the seed,
//! resumable, parallel over objects. docs/training.md describes the format
//! and the distributions.

use super::procedural;
use crate::net::dataset::ObjectRecord;
use crate::net::Effect;
use crate::points::sample_surface;
use crate::reference::light::TraceLight;
use crate::reference::{SurfacePoint, TraceParams, TraceScene};
use crate::scene::animation::{normalisation, vertex_normals};
use crate::scene::{EnvMap, FrameGeometry, Ground, Light, Material, Medium, TriMesh};
use crate::util::rng::Pcg32;
use anyhow::{bail, Context as _};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

pub const MANIFEST: &str = "manifest.json";
pub const MAX_TRIANGLES: usize = 200_000;

#[derive(Debug, Clone)]
pub struct BakeOptions {
    pub effect: Effect,
    pub mesh_dirs: Vec<PathBuf>,
    pub procedural: usize,
    pub out: PathBuf,
    pub points: usize,
    pub spp: u32,
    pub seed: u64,
    /// train, val, test fractions.
    pub split: [f32; 3],
    /// Environment maps to draw lights from (.exr / .hdr).
    pub envmaps: Vec<PathBuf>,
    /// Probability of a point light instead of an environment map (GI, SSS).
    pub point_light_probability: f32,
    /// Range of the side of the square ground under each object (world
    /// units), drawn log-uniformly per object; the points cover at most the
    /// `ground_patch` around the object, as in the renderer.
    pub ground_sizes: [f32; 2],
    /// Side of the ground square that gets points (at most the ground).
    pub ground_patch: f32,
    pub ao_radius: f32,
    /// Take at most this many meshes from the pool (sorted by path), 0 = all.
    pub max_meshes: usize,
}

/// Where an object comes from.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub enum Source {
    Mesh(PathBuf),
    Procedural(u64),
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ManifestObject {
    pub file: String,
    pub name: String,
    pub source: Source,
    pub split: String,
    pub points: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub format: String,
    pub tool_version: String,
    pub effect: String,
    pub points: usize,
    pub spp: u32,
    pub seed: u64,
    pub split: [f32; 3],
    /// The largest ground side of the bake (kept for older readers).
    pub ground_size: f32,
    /// The range ground sides were drawn from (absent in bakes before it:
    /// then every ground was `ground_size`).
    #[serde(default)]
    pub ground_sizes: Option<[f32; 2]>,
    /// The side of the sampled ground square (absent in bakes before it:
    /// `LEGACY_GROUND_PATCH`).
    #[serde(default)]
    pub ground_patch: Option<f32>,
    pub ao_radius: f32,
    pub objects: Vec<ManifestObject>,
    pub skipped: Vec<(String, String)>,
}

impl Manifest {
    pub fn read(dir: &Path) -> anyhow::Result<Manifest> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{}: cannot read the dataset manifest", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a valid manifest", path.display()))
    }

    pub fn files(&self, dir: &Path, split: &str) -> Vec<PathBuf> {
        self.objects
            .iter()
            .filter(|o| o.split == split)
            .map(|o| dir.join(&o.file))
            .collect()
    }
}

#[derive(Debug, Default)]
pub struct BakeSummary {
    pub baked: usize,
    pub reused: usize,
    pub skipped: Vec<(String, String)>,
    pub points: usize,
    pub seconds: f64,
    pub rays: u64,
    pub label_mean: f32,
    pub label_max: f32,
    /// Points hidden inside the geometry (`ObjectRecord::exposed` 0).
    pub hidden_points: usize,
}

fn list_meshes(dirs: &[PathBuf], max: usize) -> anyhow::Result<Vec<PathBuf>> {
    let mut all = Vec::new();
    for d in dirs {
        let entries = std::fs::read_dir(d)
            .with_context(|| format!("{}: cannot read the mesh folder", d.display()))?;
        let mut found: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")))
            .collect();
        if found.is_empty() {
            bail!("{}: no .obj meshes in this folder", d.display());
        }
        found.sort();
        all.extend(found);
    }
    if max > 0 {
        all.truncate(max);
    }
    Ok(all)
}

/// The object's mesh, normalised (largest side 1, on the ground), with normals.
fn load_source(source: &Source, seed: u64) -> Result<(String, TriMesh), String> {
    match source {
        Source::Procedural(i) => {
            let s = procedural::generate(*i, seed);
            Ok((s.name, s.mesh))
        }
        Source::Mesh(path) => {
            let m = crate::scene::obj::load_obj(path).map_err(|e| e.to_string())?;
            if m.indices.len() / 3 > MAX_TRIANGLES {
                return Err(format!(
                    "{} triangles (more than {MAX_TRIANGLES})",
                    m.indices.len() / 3
                ));
            }
            let (scale, t) = normalisation(&m.positions).ok_or("degenerate: no extent")?;
            let positions: Vec<Vec3> = m.positions.iter().map(|p| *p * scale + t).collect();
            let normals = vertex_normals(&positions, &m.indices);
            let name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok((
                name,
                TriMesh {
                    positions,
                    normals,
                    indices: m.indices,
                },
            ))
        }
    }
}

pub(crate) fn area(mesh: &TriMesh) -> f64 {
    mesh.indices
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .filter(|a| a.is_finite())
        .sum()
}

/// Log-uniform in [lo, hi] (lo = hi: that value).
fn log_uniform(r: &mut Pcg32, lo: f32, hi: f32) -> f32 {
    (lo.ln() + (hi.ln() - lo.ln()) * r.next_f32()).exp()
}

/// Point lights' irradiance at the object's centre (W/m²), drawn
/// log-uniformly: the shipped scenes give 1.8-2.4, typical ones up to 30.
pub const POINT_IRRADIANCE: [f32; 2] = [0.3, 30.0];
/// Environment maps' scale, drawn log-uniformly.
pub const ENVMAP_SCALE: [f32; 2] = [0.3, 3.0];

fn uniform3(r: &mut Pcg32, lo: f32, hi: f32) -> Vec3 {
    Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * (hi - lo) + Vec3::splat(lo)
}

/// The random material, ground and light of object `index` (docs/training.md).
fn draw_setup(
    opts: &BakeOptions,
    index: u64,
    envmaps: &[Arc<EnvMap>],
) -> (Material, Ground, Light, BTreeMap<String, String>) {
    let mut r = Pcg32::new(opts.seed ^ 0xba4e, index);
    let mut meta = BTreeMap::new();
    let albedo = match opts.effect {
        Effect::Ao => Vec3::splat(0.8),
        _ => uniform3(&mut r, 0.0, 1.0),
    };
    let medium = (opts.effect == Effect::Sss).then(|| {
        // Reduced scattering 5-50 per unit (mean free paths of 2-20% of the
        // object), absorption exponential with mean 1 per unit, ior U[1, 1.5].
        let sigma_s = uniform3(&mut r, 5.0, 50.0);
        let exp = |r: &mut Pcg32| -(1.0 - r.next_f32()).max(1e-7).ln();
        let sigma_a = Vec3::new(exp(&mut r), exp(&mut r), exp(&mut r));
        Medium {
            sigma_a,
            sigma_s,
            ior: 1.0 + 0.5 * r.next_f32(),
        }
    });
    let ground = Ground {
        size: log_uniform(&mut r, opts.ground_sizes[0], opts.ground_sizes[1]),
        albedo: Vec3::splat(0.2 + 0.6 * r.next_f32()),
    };
    meta.insert("ground_size".into(), ground.size.to_string());
    let use_point = opts.effect == Effect::Ao
        || envmaps.is_empty()
        || r.next_f32() < opts.point_light_probability;
    let light = if use_point {
        let elevation = (10.0 + 75.0 * r.next_f32()).to_radians();
        let azimuth = r.next_f32() * std::f32::consts::TAU;
        let distance = 1.2 + 3.8 * r.next_f32();
        let dir = Vec3::new(
            elevation.cos() * azimuth.cos(),
            elevation.sin(),
            elevation.cos() * azimuth.sin(),
        );
        let irradiance = log_uniform(&mut r, POINT_IRRADIANCE[0], POINT_IRRADIANCE[1]);
        let intensity = Vec3::splat(irradiance * distance * distance);
        meta.insert("light_irradiance".into(), irradiance.to_string());
        meta.insert(
            "light".into(),
            format!(
                "point position {:?} intensity {:?}",
                (dir * distance + Vec3::Y * 0.5).to_array(),
                intensity.to_array()
            ),
        );
        Light::Point {
            position: dir * distance + Vec3::Y * 0.5,
            intensity,
        }
    } else {
        let k = (r.next_u32() as usize) % envmaps.len();
        let rotation_deg = 360.0 * r.next_f32();
        let scale = log_uniform(&mut r, ENVMAP_SCALE[0], ENVMAP_SCALE[1]);
        meta.insert("envmap_scale".into(), scale.to_string());
        let path = opts.envmaps[k].clone();
        meta.insert(
            "light".into(),
            format!(
                "envmap {} rotation {rotation_deg:.1} scale {scale:.3}",
                path.display()
            ),
        );
        Light::EnvMap {
            map: envmaps[k].clone(),
            path,
            scale,
            rotation_deg,
        }
    };
    meta.insert("albedo".into(), format!("{:?}", albedo.to_array()));
    meta.insert(
        "ground_albedo".into(),
        format!("{:?}", ground.albedo.to_array()),
    );
    if let Some(m) = medium {
        meta.insert(
            "medium".into(),
            format!(
                "sigma_a {:?} sigma_s {:?} ior {}",
                m.sigma_a.to_array(),
                m.sigma_s.to_array(),
                m.ior
            ),
        );
    }
    (Material { albedo, medium }, ground, light, meta)
}

/// Rays per point of the exposure test (`TraceScene::exposure`). A visible
/// point usually escapes on its first rays; a hidden one takes them all.
pub const EXPOSURE_RAYS: u32 = 64;

fn bake_one(
    opts: &BakeOptions,
    index: u64,
    source: &Source,
    envmaps: &[Arc<EnvMap>],
    cancel: &AtomicBool,
    rays: &AtomicU64,
) -> Result<(String, ObjectRecord), String> {
    let (name, object) = load_source(source, opts.seed)?;
    let (material, ground, light, mut meta) = draw_setup(opts, index, envmaps);
    let ground_mesh = ground.mesh();
    // Points on the patch around the object that the renderer samples;
    // the path tracer sees the whole ground.
    let patch_mesh = Ground {
        size: ground.size.min(opts.ground_patch),
        albedo: ground.albedo,
    }
    .mesh();
    let (a_obj, a_gnd) = (area(&object), area(&patch_mesh));
    if a_obj <= 0.0 {
        return Err("no surface area".into());
    }
    let n_obj = ((opts.points as f64) * a_obj / (a_obj + a_gnd)).round() as usize;
    let n_gnd = opts.points.saturating_sub(n_obj);
    let mut r = Pcg32::new(opts.seed ^ 0x9015, index);
    let mut points = Vec::with_capacity(opts.points);
    for (mesh, count, on_object) in [(&object, n_obj, true), (&patch_mesh, n_gnd, false)] {
        for s in sample_surface(mesh, count, r.next_u32() as u64) {
            let (position, normal) = s.evaluate(mesh);
            points.push(SurfacePoint {
                position,
                normal,
                on_object,
            });
        }
    }
    let geometry = FrameGeometry {
        object,
        ground: ground_mesh,
    };
    let trace_light = if opts.effect == Effect::Ao {
        TraceLight::None
    } else {
        TraceLight::from_light(&light)
    };
    let scene =
        TraceScene::new(&geometry, &material, &ground, trace_light).map_err(|e| e.to_string())?;
    let params = TraceParams {
        cancel: Some(cancel),
        ..TraceParams::new(opts.spp, opts.seed.wrapping_add(index * 0x1000_0001))
    };
    let n = points.len();
    let (direct, label): (Vec<Vec3>, Vec<[f32; 3]>) = match opts.effect {
        Effect::Ao => {
            let ao = scene
                .ao(&points, opts.ao_radius, &params)
                .map_err(|e| e.to_string())?;
            (
                vec![Vec3::ZERO; n],
                ao.into_iter()
                    .map(|a| [a.clamp(0.0, 1.0), 0.0, 0.0])
                    .collect(),
            )
        }
        Effect::Gi => {
            let d = scene.direct(&points, &params).map_err(|e| e.to_string())?;
            let l = scene
                .indirect(&points, &params)
                .map_err(|e| e.to_string())?;
            (
                d,
                l.into_iter()
                    .map(|v| v.max(Vec3::ZERO).to_array())
                    .collect(),
            )
        }
        Effect::Sss => {
            let d = scene.direct(&points, &params).map_err(|e| e.to_string())?;
            let l = scene.sss(&points, &params).map_err(|e| e.to_string())?;
            (
                d,
                l.into_iter()
                    .map(|v| v.max(Vec3::ZERO).to_array())
                    .collect(),
            )
        }
    };
    let exposed = scene
        .exposure(&points, EXPOSURE_RAYS, &params)
        .map_err(|e| e.to_string())?;
    let stats = scene.stats();
    rays.fetch_add(stats.rays + stats.shadow_rays, Ordering::Relaxed);
    meta.insert("name".into(), name.clone());
    let medium_row = |on: bool| match (on, material.medium) {
        (true, Some(m)) => [
            m.sigma_a.x,
            m.sigma_a.y,
            m.sigma_a.z,
            m.sigma_s.x,
            m.sigma_s.y,
            m.sigma_s.z,
            m.ior,
        ],
        _ => [0.0; 7],
    };
    meta.insert(
        "source".into(),
        match source {
            Source::Mesh(p) => p.display().to_string(),
            Source::Procedural(i) => format!("procedural {i}"),
        },
    );
    meta.insert("spp".into(), opts.spp.to_string());
    meta.insert("exposure_rays".into(), EXPOSURE_RAYS.to_string());
    meta.insert("seed".into(), opts.seed.to_string());
    meta.insert("tool_version".into(), env!("CARGO_PKG_VERSION").into());
    let record = ObjectRecord {
        effect: opts.effect,
        positions: points.iter().map(|p| p.position).collect(),
        normals: points.iter().map(|p| p.normal).collect(),
        albedo: points
            .iter()
            .map(|p| {
                if p.on_object {
                    material.albedo
                } else {
                    ground.albedo
                }
            })
            .collect(),
        direct,
        medium: points.iter().map(|p| medium_row(p.on_object)).collect(),
        on_object: points
            .iter()
            .map(|p| if p.on_object { 1.0 } else { 0.0 })
            .collect(),
        label,
        exposed,
        metadata: meta,
    };
    Ok((name, record))
}

/// Assigns each object index to a split (a seeded shuffle, then the fractions).
fn splits(count: usize, fractions: [f32; 3], seed: u64) -> Vec<&'static str> {
    let mut order: Vec<usize> = (0..count).collect();
    let mut r = Pcg32::new(seed, 0x5917);
    for i in (1..count).rev() {
        let j = (r.next_u32() as usize) % (i + 1);
        order.swap(i, j);
    }
    let total: f32 = fractions.iter().sum();
    let n_train = ((fractions[0] / total) * count as f32).round() as usize;
    let n_val = ((fractions[1] / total) * count as f32).round() as usize;
    let mut out = vec!["test"; count];
    for (rank, &i) in order.iter().enumerate() {
        out[i] = if rank < n_train {
            "train"
        } else if rank < n_train + n_val {
            "val"
        } else {
            "test"
        };
    }
    out
}

/// An object's manifest entry, whether it was reused, its label mean and
/// max, and its hidden points.
type Baked = (ManifestObject, bool, f32, f32, usize);

pub fn bake(opts: &BakeOptions, cancel: &AtomicBool) -> anyhow::Result<BakeSummary> {
    if opts.points == 0 || opts.spp == 0 {
        bail!("--points and --spp must be at least 1");
    }
    let [g_lo, g_hi] = opts.ground_sizes;
    if !(g_lo.is_finite() && g_hi.is_finite() && g_lo > 0.0 && g_hi >= g_lo && g_hi <= 1000.0) {
        bail!("--ground-size {g_lo},{g_hi}: need 0 < min <= max <= 1000 (world units; e.g. 1,8)");
    }
    if !(opts.ground_patch.is_finite() && opts.ground_patch > 0.0) {
        bail!(
            "--ground-patch {}: must be a positive side length",
            opts.ground_patch
        );
    }
    if opts.split.iter().any(|f| !f.is_finite() || *f < 0.0)
        || opts.split.iter().sum::<f32>() <= 0.0
    {
        bail!(
            "--split {:?}: three non-negative fractions, e.g. 0.8,0.1,0.1",
            opts.split
        );
    }
    let mut sources: Vec<Source> = list_meshes(&opts.mesh_dirs, opts.max_meshes)?
        .into_iter()
        .map(Source::Mesh)
        .collect();
    sources.extend((0..opts.procedural as u64).map(Source::Procedural));
    if sources.is_empty() {
        bail!("nothing to bake: give --meshes DIR and/or --procedural N");
    }
    let envmaps: Vec<Arc<EnvMap>> = opts
        .envmaps
        .iter()
        .map(|p| EnvMap::load(p).map(Arc::new).map_err(anyhow::Error::from))
        .collect::<anyhow::Result<_>>()?;
    let objects_dir = opts.out.join("objects");
    std::fs::create_dir_all(&objects_dir)
        .with_context(|| format!("{}: cannot create the output folder", objects_dir.display()))?;
    let split_of = splits(sources.len(), opts.split, opts.seed);
    let start = Instant::now();
    let rays = AtomicU64::new(0);
    let progress = indicatif::ProgressBar::new(sources.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "bake {bar:40} {pos}/{len} objects, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let results: Mutex<Vec<(usize, Result<Baked, String>)>> = Mutex::new(Vec::new());
    sources.par_iter().enumerate().for_each(|(i, source)| {
        if cancel.load(Ordering::Relaxed) {
            return;
        }
        let file = format!("objects/{i:06}.safetensors");
        let path = opts.out.join(&file);
        // Resume: a finished file of this bake (same effect, spp, seed) is kept.
        let reused = ObjectRecord::read(&path).ok().filter(|r| {
            r.effect == opts.effect
                && r.metadata.get("spp") == Some(&opts.spp.to_string())
                && r.metadata.get("seed") == Some(&opts.seed.to_string())
                && r.metadata.get("exposure_rays") == Some(&EXPOSURE_RAYS.to_string())
        });
        let outcome = match reused {
            Some(r) => Ok((r, true, String::new())),
            None => {
                bake_one(opts, i as u64, source, &envmaps, cancel, &rays).and_then(|(name, r)| {
                    r.write(&path).map_err(|e| e.to_string())?;
                    Ok((r, false, name))
                })
            }
        };
        let entry = outcome.map(|(r, was_reused, name)| {
            let name = if name.is_empty() {
                r.metadata.get("name").cloned().unwrap_or_default()
            } else {
                name
            };
            let labels: Vec<f32> = r
                .label
                .iter()
                .map(|l| l.iter().copied().fold(0.0, f32::max))
                .collect();
            let mean = labels.iter().sum::<f32>() / labels.len().max(1) as f32;
            let max = labels.iter().copied().fold(0.0, f32::max);
            let hidden = r.exposed.iter().filter(|&&e| e == 0.0).count();
            (
                ManifestObject {
                    file: file.clone(),
                    name,
                    source: source.clone(),
                    split: split_of[i].to_string(),
                    points: r.len(),
                },
                was_reused,
                mean,
                max,
                hidden,
            )
        });
        progress.inc(1);
        // Without a terminal (logs, CI) the bar draws nothing: report every 10%.
        let done = progress.position();
        let step = (sources.len() as u64 / 10).max(1);
        if !std::io::IsTerminal::is_terminal(&std::io::stderr()) && done % step == 0 {
            eprintln!(
                "bake: {done}/{} objects, {:.0} s",
                sources.len(),
                start.elapsed().as_secs_f64()
            );
        }
        results.lock().unwrap().push((i, entry));
    });
    progress.finish_and_clear();
    if cancel.load(Ordering::Relaxed) {
        bail!("interrupted: finished objects are kept; rerun the same command to resume");
    }
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|r| r.0);
    let mut summary = BakeSummary::default();
    let mut objects = Vec::new();
    let mut label_sum = 0.0;
    for (i, r) in results {
        match r {
            Ok((o, reused, mean, max, hidden)) => {
                summary.hidden_points += hidden;
                if reused {
                    summary.reused += 1
                } else {
                    summary.baked += 1
                }
                summary.points += o.points;
                label_sum += mean;
                summary.label_max = summary.label_max.max(max);
                objects.push(o);
            }
            Err(reason) => summary.skipped.push((format!("{:?}", sources[i]), reason)),
        }
    }
    summary.label_mean = label_sum / objects.len().max(1) as f32;
    summary.seconds = start.elapsed().as_secs_f64();
    summary.rays = rays.load(Ordering::Relaxed);
    let manifest = Manifest {
        format: "deeplight-dataset".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        effect: opts.effect.name().into(),
        points: opts.points,
        spp: opts.spp,
        seed: opts.seed,
        split: opts.split,
        ground_size: opts.ground_sizes[1],
        ground_sizes: Some(opts.ground_sizes),
        ground_patch: Some(opts.ground_patch),
        ao_radius: opts.ao_radius,
        objects,
        skipped: summary.skipped.clone(),
    };
    let manifest_path = opts.out.join(MANIFEST);
    let text = serde_json::to_string_pretty(&manifest)?;
    crate::util::atomic_write(&manifest_path, |tmp| Ok(std::fs::write(tmp, &text)?))?;
    Ok(summary)
}
