//! One effect over its scenes: the references, every method's frame, the
//! metrics, the image grids and the per-point table.

use super::*;

pub(super) fn eval_effect(
    run: &mut EffectRun<'_>,
    scenes: &[EvalScene],
    data: Option<&Path>,
) -> Result<()> {
    let (a, ctx, effect, progress) = (run.a, run.ctx, run.effect, run.progress);
    let ename = effect.name();
    // Accuracy sums over scenes: (2D MSE, tone-mapped, DSSIM, FLIP).
    let mut sums: Vec<[f64; 4]> = vec![[0.0; 4]; a.methods.len()];
    for (si, sc) in scenes.iter().enumerate() {
        if a.temporal_only {
            if a.frames >= 2 && sc.scene.is_animated() {
                temporal_rows(run, sc)?;
            }
            continue;
        }
        progress.step(format!("{ename} {}: reference", sc.name));
        let spp = a.spp_for(&sc.name);
        let (reference, second) = run
            .cache
            .get_pair(&sc.scene, effect, a.frame, a.size, spp, progress)?;
        progress.done();
        let mut tiles = Vec::new();
        let mut mask0: Option<Mask> = None;
        let mut renders = Vec::new();
        for &m in &a.methods {
            progress.step(format!("{ename} {}: {}", sc.name, m.name()));
            let job = Job::new(a, &sc.scene, effect, m);
            let f = job.render_once(ctx, a.frame)?;
            progress.done();
            renders.push((m, f));
        }
        for (mi, (m, f)) in renders.iter().enumerate() {
            let mask = mask0.get_or_insert_with(|| f.mask.clone()).clone();
            let what = format!("{ename} {} {}", sc.name, m.name());
            f.effect.check_finite(&what)?;
            let row = [
                mse(&reference, &f.effect, &mask)?,
                mse_tonemapped(&reference, &f.effect, &mask)?,
                dssim(&reference, &f.effect, &mask)?,
                flip(
                    &tone(&reference, &reference, &mask)?,
                    &tone(&reference, &f.effect, &mask)?,
                    &mask,
                    crate::eval::FLIP_DEFAULT_PPD,
                )?,
            ];
            for k in 0..4 {
                sums[mi][k] += row[k];
            }
            let [bias_object, bias_ground] = part_bias(&reference, &f.effect, &f.parts)?;
            run.report.accuracy.push(AccuracyRow {
                effect: ename.into(),
                method: m.name().into(),
                scene: Some(sc.name.clone()),
                mse_3d: None,
                mse_2d: row[0],
                mse_2d_tonemapped: Some(row[1]),
                dssim: row[2],
                flip: row[3],
                bias: relative_bias(&reference, &f.effect, &mask)?,
                bias_object,
                bias_ground,
            });
            tiles.push(Tile {
                label: m.name().into(),
                image: tone(&reference, &f.effect, &mask)?,
            });
        }
        let mask = mask0.context("no method rendered")?;
        run.report.reference_floor.push(FloorRow {
            effect: ename.into(),
            scene: sc.name.clone(),
            mse_2d: mse(&reference, &second, &mask)?,
            dssim: dssim(&reference, &second, &mask)?,
            flip: flip(
                &tone(&reference, &reference, &mask)?,
                &tone(&reference, &second, &mask)?,
                &mask,
                crate::eval::FLIP_DEFAULT_PPD,
            )?,
            spp: Some(spp),
        });
        tiles.push(Tile {
            label: format!("reference ({spp} spp)"),
            image: tone(&reference, &reference, &mask)?,
        });
        let k = a.size.0.max(a.size.1).div_ceil(a.grid_max.max(8));
        let tiles: Vec<Tile> = tiles
            .into_iter()
            .map(|t| Tile {
                label: t.label,
                image: shrink(&t.image, k),
            })
            .collect();
        let grid_mask = shrink_mask(&mask, k)?;
        run.report.add_comparison_grid(
            &a.out,
            &format!("grid-{ename}-{}.png", sc.name),
            &format!(
                "{} on {} (keyframe {}, {}x{}), tone-mapped by the reference",
                ename.to_uppercase(),
                sc.name,
                a.frame,
                a.size.0,
                a.size.1
            ),
            &tiles,
            &grid_mask,
        )?;
        if si == 0 {
            timings_and_sweeps(run, sc, &reference, &mask)?;
        }
        // Every animated clip (on a still one every method scores 0).
        if a.frames >= 2 && sc.scene.is_animated() {
            temporal_rows(run, sc)?;
        }
    }
    if a.temporal_only {
        return Ok(());
    }
    // Scene means, with the 3D MSE of the learned variants.
    let n = scenes.len() as f64;
    for (mi, &m) in a.methods.iter().enumerate() {
        let mse_3d = match (m.variant(), data) {
            (Some(v), Some(d)) => {
                progress.step(format!("{ename} {}: 3D MSE on {}", m.name(), d.display()));
                let w = weights_path(effect, v);
                let r = split_mse(&w, d, &a.split, a.r0)
                    .with_context(|| format!("3D MSE of {}", w.display()))?;
                progress.done();
                Some(r.mean as f64)
            }
            _ => None,
        };
        run.report.accuracy.push(AccuracyRow {
            effect: ename.into(),
            method: m.name().into(),
            scene: None,
            mse_3d,
            mse_2d: sums[mi][0] / n,
            mse_2d_tonemapped: Some(sums[mi][1] / n),
            dssim: sums[mi][2] / n,
            flip: sums[mi][3] / n,
            bias: None,
            bias_object: None,
            bias_ground: None,
        });
    }
    Ok(())
}
