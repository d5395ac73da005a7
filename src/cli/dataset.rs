//! `deeplight dataset stats|compare`: what a baked dataset holds, and its label noise.

use crate::bake::baker::Manifest;
use crate::bake::dataset::read_object;
use crate::net::ObjectRecord;
use anyhow::bail;
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct DatasetCompareArgs {
    /// The dataset under test (e.g. the shipped bake).
    pub data: PathBuf,
    /// The same objects and points baked with more samples (same seed).
    pub reference: PathBuf,
}

/// Label noise: the RMS difference of the labels of the objects the two
/// datasets share (same name, same points), per object and overall.
pub fn run_dataset_compare(a: DatasetCompareArgs) -> anyhow::Result<()> {
    let m = Manifest::read(&a.data)?;
    let r = Manifest::read(&a.reference)?;
    let mut total = 0.0f64;
    let mut count = 0usize;
    for obj in &r.objects {
        let Some(mine) = m.objects.iter().find(|o| o.name == obj.name) else {
            continue;
        };
        let x = ObjectRecord::read(&a.data.join(&mine.file))?;
        let y = ObjectRecord::read(&a.reference.join(&obj.file))?;
        if x.positions != y.positions {
            bail!(
                "{}: the points differ between {} and {} (bake both with the same seed and --points)",
                obj.name,
                a.data.display(),
                a.reference.display()
            );
        }
        let channels = x.effect.channels();
        let mut sum = 0.0f64;
        for (p, q) in x.label.iter().zip(&y.label) {
            for c in 0..channels {
                sum += ((p[c] - q[c]) as f64).powi(2);
            }
        }
        let n = x.label.len() * channels;
        let mean_ref =
            y.label.iter().map(|l| l[0] as f64).sum::<f64>() / y.label.len().max(1) as f64;
        println!(
            "{:<40} RMS {:.5} (label mean {:.4})",
            obj.name,
            (sum / n.max(1) as f64).sqrt(),
            mean_ref
        );
        total += sum;
        count += n;
    }
    if count == 0 {
        bail!(
            "{} and {} share no objects",
            a.data.display(),
            a.reference.display()
        );
    }
    let mse = total / count as f64;
    println!(
        "overall: RMS {:.5}, MSE {:.3e} over {count} labels",
        mse.sqrt(),
        mse
    );
    Ok(())
}

#[derive(Args, Debug)]
pub struct DatasetStatsArgs {
    pub data: PathBuf,
}

/// Counts, label histogram, NaN/Inf and normal checks; an error on any corrupt file.
pub fn run_dataset_stats(a: DatasetStatsArgs) -> anyhow::Result<()> {
    let m = Manifest::read(&a.data)?;
    let mut hist = [0usize; 10];
    let mut counts: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut max_label = 0.0f32;
    let mut labels = Vec::new();
    // Per-object draws (absent in bakes before they were recorded).
    let mut draws: BTreeMap<&str, Vec<f32>> = BTreeMap::new();
    let mut sources: BTreeMap<&str, usize> = BTreeMap::new();
    // Hidden points (`ObjectRecord::exposed` 0) on the object and the ground.
    let mut hidden = [[0usize; 2]; 2];
    for o in &m.objects {
        let r = read_object(&a.data, &a.data.join(&o.file))?;
        for key in ["ground_size", "light_irradiance", "envmap_scale"] {
            if let Some(v) = r.metadata.get(key).and_then(|v| v.parse::<f32>().ok()) {
                draws.entry(key).or_default().push(v);
            }
        }
        let kind = match &o.source {
            crate::bake::baker::Source::Procedural(_) => "procedural",
            crate::bake::baker::Source::Mesh(p) if p.to_string_lossy().contains("animals") => {
                "animal pose"
            }
            crate::bake::baker::Source::Mesh(_) => "mesh",
        };
        *sources.entry(kind).or_default() += 1;
        for (&on, &e) in r.on_object.iter().zip(&r.exposed) {
            let part = &mut hidden[usize::from(on > 0.5)];
            part[0] += 1;
            part[1] += usize::from(e == 0.0);
        }
        let e = counts.entry(o.split.clone()).or_default();
        e.0 += 1;
        e.1 += r.len();
        for l in &r.label {
            let v = l.iter().copied().fold(0.0, f32::max);
            labels.push(v);
            max_label = max_label.max(v);
        }
    }
    for v in &labels {
        let b = ((v / max_label.max(1e-12)) * 10.0).floor().clamp(0.0, 9.0) as usize;
        hist[b] += 1;
    }
    println!(
        "{}: {} dataset, {} objects, spp {}, {} skipped at bake time",
        a.data.display(),
        m.effect,
        m.objects.len(),
        m.spp,
        m.skipped.len()
    );
    for (split, (objects, points)) in &counts {
        println!("  {split:<5} {objects:>5} objects {points:>9} points");
    }
    println!("  label max {max_label:.4}; histogram (10 bins of max/10): {hist:?}");
    let share = |[all, h]: [usize; 2]| 100.0 * h as f64 / all.max(1) as f64;
    println!(
        "  hidden inside the geometry (not targets): {:.1}% of the object's points, {:.1}% of the ground's",
        share(hidden[1]),
        share(hidden[0])
    );
    println!(
        "  sources: {}",
        sources
            .iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for (key, what) in [
        ("ground_size", "ground side (units)"),
        ("light_irradiance", "point light at the object (W/m^2)"),
        ("envmap_scale", "environment map scale"),
    ] {
        // AO ignores the light its bake drew.
        if m.effect == "ao" && key != "ground_size" {
            continue;
        }
        if let Some(v) = draws.get_mut(key) {
            v.sort_by(f32::total_cmp);
            let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
            println!(
                "  {what:<34} {:>4} objects: min {:.3}, 10% {:.3}, median {:.3}, 90% {:.3}, max {:.3}",
                v.len(),
                q(0.0),
                q(0.1),
                q(0.5),
                q(0.9),
                q(1.0)
            );
        }
    }
    println!("  all files valid: finite values, unit normals, labels in range");
    Ok(())
}
