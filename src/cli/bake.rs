//! `deeplight bake`: a training dataset, labels from the path tracer.

use crate::bake::baker::{bake, BakeOptions};
use crate::core::Effect;
use crate::util::cancel::cancel_flag;
use anyhow::bail;
use clap::Args;
use std::path::{Path, PathBuf};

fn parse_split(s: &str) -> Result<[f32; 3], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .map_err(|_| format!("'{s}': expected three numbers, e.g. 0.8,0.1,0.1"))
        })
        .collect::<Result<_, _>>()?;
    v.try_into()
        .map_err(|_| format!("'{s}': expected three numbers, e.g. 0.8,0.1,0.1"))
}

#[derive(Args, Debug)]
pub struct BakeArgs {
    #[arg(long, value_enum)]
    pub effect: Effect,
    /// Folders of .obj meshes (repeatable).
    #[arg(long = "meshes")]
    pub meshes: Vec<PathBuf>,
    /// Number of procedural shapes to add.
    #[arg(long, default_value_t = 0)]
    pub procedural: usize,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 20_000)]
    pub points: usize,
    /// Samples per point (AO rays; GI/SSS paths and light samples).
    #[arg(long, default_value_t = 128)]
    pub spp: u32,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value = "0.8,0.1,0.1", value_parser = parse_split)]
    pub split: [f32; 3],
    /// Environment maps for GI/SSS lights (.exr/.hdr, repeatable); default: the shipped studio map.
    #[arg(long = "envmap")]
    pub envmaps: Vec<PathBuf>,
    /// Probability of a point light instead of an environment map.
    #[arg(long, default_value_t = 0.5)]
    pub point_light_probability: f32,
    /// Use at most this many meshes of the pool (0: all).
    #[arg(long, default_value_t = 0)]
    pub max_meshes: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Side of the ground square: MIN,MAX drawn log-uniformly per object,
    /// or one value for all.
    #[arg(long, default_value = "1,8", value_parser = parse_range)]
    pub ground_size: [f32; 2],
    /// Side of the ground square around the object that gets points.
    #[arg(long, default_value_t = crate::points::GROUND_PATCH)]
    pub ground_patch: f32,
}

fn parse_range(s: &str) -> Result<[f32; 2], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{s}': expected MIN,MAX or one number, e.g. 1,8"))?;
    match v[..] {
        [x] => Ok([x, x]),
        [a, b] => Ok([a, b]),
        _ => Err(format!("'{s}': expected MIN,MAX or one number, e.g. 1,8")),
    }
}

fn with_jobs<T>(jobs: Option<usize>, f: impl FnOnce() -> T + Send) -> anyhow::Result<T>
where
    T: Send,
{
    match jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()?
            .install(f)),
        None => Ok(f()),
    }
}

pub fn run_bake(a: BakeArgs) -> anyhow::Result<()> {
    let envmaps = if a.envmaps.is_empty() {
        vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/envmaps/studio.exr")]
    } else {
        a.envmaps.clone()
    };
    let opts = BakeOptions {
        effect: a.effect,
        mesh_dirs: a.meshes,
        procedural: a.procedural,
        out: a.out,
        points: a.points,
        spp: a.spp,
        seed: a.seed,
        split: a.split,
        envmaps,
        point_light_probability: a.point_light_probability,
        ground_sizes: a.ground_size,
        ground_patch: a.ground_patch,
        ao_radius: 0.1,
        max_meshes: a.max_meshes,
    };
    let cancel = cancel_flag();
    let s = with_jobs(a.jobs, || bake(&opts, cancel))??;
    println!(
        "baked {} objects ({} reused, {} skipped), {} points ({:.1}% hidden inside the geometry: not targets) in {:.1} s, {:.2} Mrays/s; label mean {:.4}, max {:.4}",
        s.baked,
        s.reused,
        s.skipped.len(),
        s.points,
        100.0 * s.hidden_points as f64 / s.points.max(1) as f64,
        s.seconds,
        s.rays as f64 / s.seconds.max(1e-9) / 1e6,
        s.label_mean,
        s.label_max
    );
    for (what, why) in &s.skipped {
        println!("skipped {what}: {why}");
    }
    Ok(())
}
