//! `deeplight eval` end to end on a miniature problem: a tiny baked dataset
//! (3D MSE), one small scene, few samples, two frames — the report must be
//! complete (every table, the curve, the grid), consistent with its
//! inputs, and a rerun must take every reference from the cache.

mod common;

use common::cli::{argv, assert_clean_failure, assert_ok, deeplight};
use common::{assets, TempDir};
use deeplight::eval::Report;
use std::process::Output;

/// Succeeds without validation errors; returns stdout.
fn ok_stdout(o: &Output) -> String {
    assert_ok(o);
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn cache_files(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn miniature_eval_writes_a_complete_report() {
    let tmp = TempDir::new("eval");
    let data = tmp.path("data");
    let cache = tmp.path("cache");
    let out = tmp.path("report");
    let md = tmp.path("results.md");
    ok_stdout(&deeplight(&argv(
        "bake --effect ao --procedural 3 --points 600 --spp 4 --split 0.34,0.33,0.33 --out {}",
        &[&data],
    )));
    let scene = assets().join("scenes/default.toml");
    // --grid-max 16: grids at half size; the metrics must still use the
    // full images. --scene-spp: this scene's references take 6 spp, not 4.
    let args = argv(
        "eval --effect ao --scenes {} --data {} --size 32x32 --spp 4 --scene-spp default=6 --frames 2 \
         --temporal-size 16x16 --timing-frames 2 --warmup 0 --r0-sweep 0.03,0.05 \
         --cache {} --out {} --markdown {} --grid-max 16",
        &[&scene, &data, &cache, &out, &md],
    );
    let stdout = ok_stdout(&deeplight(&args));
    assert!(stdout.contains("references: "), "{stdout}");
    let report = Report::read_json(&out.join("results.json")).unwrap();
    let methods = ["ss", "2d-only", "3d-only", "ours"];

    // Table 1: every method, positive times; the learned methods allocate
    // GPU memory for their points and network.
    assert_eq!(report.timings.len(), 4);
    for (row, m) in report.timings.iter().zip(methods) {
        assert_eq!((row.effect.as_str(), row.method.as_str()), ("ao", m));
        assert_eq!(row.frames, 2);
        assert!(row.gpu_ms_median > 0.0, "{row:?}");
        assert!(row.frame_ms_median.unwrap() >= row.gpu_ms_median, "{row:?}");
        if m != "ss" {
            assert!(row.gpu_memory_mb.unwrap() > 0.1, "{row:?}");
        }
    }
    // Table 2: one row per r0, fewer points at the larger radius.
    assert_eq!(report.levels.len(), 2);
    assert_eq!(report.levels[0].r0, 0.03);
    assert!(report.levels[0].l0_points > report.levels[1].l0_points);
    assert!(report.levels.iter().all(|l| l.f3d_ms > 0.0));
    // Table 3: a per-scene row and a mean row per method; the 3D MSE for
    // the learned methods only.
    let means: Vec<_> = report
        .accuracy
        .iter()
        .filter(|r| r.scene.is_none())
        .collect();
    let per_scene: Vec<_> = report
        .accuracy
        .iter()
        .filter(|r| r.scene.is_some())
        .collect();
    assert_eq!((means.len(), per_scene.len()), (4, 4));
    for r in &means {
        assert_eq!(r.mse_3d.is_some(), r.method != "ss", "{r:?}");
        assert!(r.mse_2d > 0.0 && r.dssim > 0.0 && r.flip > 0.0, "{r:?}");
        let s = per_scene.iter().find(|s| s.method == r.method).unwrap();
        assert_eq!(s.mse_2d, r.mse_2d, "one scene: the mean is the scene");
    }
    // The reference's own noise floor of the scene (4 spp: clearly > 0).
    assert_eq!(report.reference_floor.len(), 1);
    let floor = &report.reference_floor[0];
    assert_eq!(
        (floor.effect.as_str(), floor.scene.as_str()),
        ("ao", "default")
    );
    assert!(
        floor.mse_2d > 0.0 && floor.dssim > 0.0 && floor.flip > 0.0,
        "{floor:?}"
    );
    assert_eq!(floor.spp, Some(6), "--scene-spp default=6");
    // Temporal: every method on the clip, deterministic renders (static
    // flicker 0), the reference's own floor (4 spp: noisy), the eps-flicker.
    assert_eq!(report.temporal.len(), 4);
    for t in &report.temporal {
        assert_eq!(t.scene.as_deref(), Some("default"), "{t:?}");
        assert!(t.temporal_error.is_finite() && t.reference_flicker.unwrap() > 0.0);
        assert_eq!(t.static_flicker, Some(0.0), "{t:?}");
        assert!(t.reference_floor.unwrap() > 0.0, "{t:?}");
        let eps: Vec<f64> = t.eps_flicker.iter().map(|e| e[0]).collect();
        assert_eq!(eps, [0.5, 0.05, 0.005], "{t:?}");
        assert!(t
            .eps_flicker
            .iter()
            .all(|e| e[1].is_finite() && e[1] >= 0.0));
    }
    // Both seeds' references are cached, all of them (still and clip) at
    // the scene's 6 spp.
    assert!(
        cache_files(&cache).iter().any(|f| f.contains("-seed1-")),
        "{:?}",
        cache_files(&cache)
    );
    assert!(
        cache_files(&cache).iter().all(|f| f.contains("-6spp")),
        "{:?}",
        cache_files(&cache)
    );
    assert!(
        report
            .meta
            .notes
            .iter()
            .any(|n| n.contains("4 spp (default: 6)")),
        "{:?}",
        report.meta.notes
    );
    // The curve: 3 learned methods x 2 r0, 2 screen-space presets, up to
    // 3 sizes of ours (32/4 = 8 is the smallest allowed).
    assert_eq!(report.curve.len(), 3 * 2 + 2 + 3, "{:?}", report.curve);
    assert!(report.curve.iter().all(|p| p.gpu_ms > 0.0 && p.error > 0.0));
    // Files: report, JSON, curve, grid; the markdown copy links into the folder.
    for f in [
        "report.md",
        "results.json",
        "curve.csv",
        "curve-ao.png",
        "grid-ao-default.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert_eq!(report.grids.len(), 1);
    let grid = image::open(out.join("grid-ao-default.png")).unwrap();
    // 5 tiles of 16 px with 4 px gaps, two rows.
    assert_eq!((grid.width(), grid.height()), (4 + 5 * 20, 4 + 2 * 20));
    let text = std::fs::read_to_string(out.join("report.md")).unwrap();
    for h in [
        "## Summary: ours against each other method",
        "## Table 1",
        "## Table 2",
        "## Table 3",
        "### Per scene",
        "### Reference noise floor",
        "## Temporal stability",
        "## Speed/accuracy curve",
        "![AO on default",
        "the paper's numbers",
    ] {
        assert!(text.contains(h), "report.md lacks {h}");
    }
    let copy = std::fs::read_to_string(&md).unwrap();
    assert!(copy.contains("](report/grid-ao-default.png)"), "{copy}");

    // Rerun: the references come from the cache (none rendered), the
    // image metrics are identical.
    let before = cache_files(&cache);
    assert!(!before.is_empty());
    let stdout = ok_stdout(&deeplight(&args));
    assert!(stdout.contains("references: 0 rendered"), "{stdout}");
    assert_eq!(cache_files(&cache), before);
    let again = Report::read_json(&out.join("results.json")).unwrap();
    assert_eq!(again.accuracy, report.accuracy);

    // --replot redraws the report and its plots from results.json alone.
    let text = std::fs::read_to_string(out.join("report.md")).unwrap();
    let copy = std::fs::read_to_string(&md).unwrap();
    std::fs::remove_file(out.join("report.md")).unwrap();
    std::fs::remove_file(out.join("curve-ao.png")).unwrap();
    std::fs::remove_file(&md).unwrap();
    let o = ok_stdout(&deeplight(&argv(
        "eval --replot --out {} --markdown {}",
        &[&out, &md],
    )));
    assert!(o.contains("redrew"), "{o}");
    assert_eq!(
        std::fs::read_to_string(out.join("report.md")).unwrap(),
        text
    );
    assert!(out.join("curve-ao.png").is_file());
    assert_eq!(std::fs::read_to_string(&md).unwrap(), copy);

    // --temporal-only: the same temporal rows from the cached references,
    // nothing else.
    let only = tmp.path("temporal");
    let mut args_only = args.clone();
    let at = args_only.iter().position(|a| *a == out).unwrap();
    args_only[at] = only.clone().into();
    args_only.retain(|a| *a != "--markdown" && *a != md);
    args_only.push("--temporal-only".into());
    let stdout = ok_stdout(&deeplight(&args_only));
    assert!(stdout.contains("references: 0 rendered"), "{stdout}");
    let t = Report::read_json(&only.join("results.json")).unwrap();
    assert!(t.accuracy.is_empty() && t.timings.is_empty() && t.curve.is_empty());
    assert_eq!((t.meta.width, t.meta.height), (16, 16), "the clips' size");
    assert_eq!(t.temporal, again.temporal);

    // --replot --temporal-from: the full report takes that run's temporal
    // table (here edited, to see it move) and keeps everything else.
    let mut edited = t.clone();
    edited.temporal[0].temporal_error = 0.123;
    edited.write(&only).unwrap();
    ok_stdout(&deeplight(&argv(
        "eval --replot --out {} --temporal-from {}",
        &[&out, &only],
    )));
    let merged = Report::read_json(&out.join("results.json")).unwrap();
    assert_eq!(merged.temporal, edited.temporal);
    assert_eq!(merged.accuracy, again.accuracy);
    let text = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(text.contains("Measured in a separate run"), "{text}");
    assert!(text.contains("1.230e-1"), "{text}");

    // --replot --effects-from: the effects an earlier report has and this
    // one lacks come over with their grid images (here the AO rows
    // relabelled GI); AO stays this run's.
    let earlier = tmp.path("earlier");
    let mut gi = merged.clone();
    let relabel = |e: &mut String| *e = "gi".into();
    gi.accuracy.iter_mut().for_each(|r| relabel(&mut r.effect));
    gi.timings.iter_mut().for_each(|r| relabel(&mut r.effect));
    gi.levels.iter_mut().for_each(|r| relabel(&mut r.effect));
    gi.reference_floor
        .iter_mut()
        .for_each(|r| relabel(&mut r.effect));
    gi.temporal.iter_mut().for_each(|r| relabel(&mut r.effect));
    gi.curve.iter_mut().for_each(|r| relabel(&mut r.effect));
    for g in &mut gi.grids {
        g.file = g.file.replace("grid-ao-", "grid-gi-");
    }
    let gi_grids = gi.grids.clone();
    // The earlier report also has (stale) AO grids under the same names as
    // this run's: they must not come over.
    gi.grids.extend(merged.grids.iter().cloned());
    gi.write(&earlier).unwrap();
    for g in &gi_grids {
        let ao_file = g.file.replace("grid-gi-", "grid-ao-");
        std::fs::copy(out.join(ao_file), earlier.join(&g.file)).unwrap();
    }
    let ao_grid_bytes: Vec<Vec<u8>> = merged
        .grids
        .iter()
        .map(|g| {
            std::fs::write(earlier.join(&g.file), b"stale").unwrap();
            std::fs::read(out.join(&g.file)).unwrap()
        })
        .collect();
    let o = ok_stdout(&deeplight(&argv(
        "eval --replot --out {} --effects-from {}",
        &[&out, &earlier],
    )));
    assert!(o.contains("took gi"), "{o}");
    let both = Report::read_json(&out.join("results.json")).unwrap();
    let of = |r: &Report, e: &str| -> Vec<_> {
        r.accuracy
            .iter()
            .filter(|a| a.effect == e)
            .cloned()
            .collect()
    };
    assert_eq!(of(&both, "ao"), merged.accuracy);
    assert_eq!(of(&both, "gi"), gi.accuracy);
    assert!(!gi_grids.is_empty());
    for g in &gi_grids {
        assert!(out.join(&g.file).is_file(), "{} not copied", g.file);
    }
    for (g, bytes) in merged.grids.iter().zip(&ao_grid_bytes) {
        assert_eq!(
            &std::fs::read(out.join(&g.file)).unwrap(),
            bytes,
            "{} overwritten",
            g.file
        );
    }
    assert_eq!(both.grids.len(), merged.grids.len() + gi_grids.len());
    let text = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        text.contains("gi: rows, grids and curve from an earlier run"),
        "{text}"
    );
    // Nothing left to take: a clean error, the report unchanged.
    assert_clean_failure(
        &deeplight(&argv(
            "eval --replot --out {} --effects-from {}",
            &[&out, &earlier],
        )),
        "no effect that this one lacks",
    );
    assert_eq!(Report::read_json(&out.join("results.json")).unwrap(), both);
}

#[test]
fn eval_rejects_bad_input_before_any_work() {
    let tmp = TempDir::new("eval-bad");
    let out = tmp.path("r");
    let o = out.to_str().unwrap();
    let plain = assets().join("scenes/default.toml");
    let still = assets().join("scenes/static.toml");
    for (args, needle) in [
        (
            vec!["eval", "--effect", "ao", "--spp", "0", "--out", o],
            "--spp 0",
        ),
        (
            vec![
                "eval",
                "--effect",
                "ao",
                "--temporal-only",
                "--scenes",
                still.to_str().unwrap(),
                "--out",
                o,
            ],
            "none of the ao scenes is animated",
        ),
        (
            vec![
                "eval",
                "--effect",
                "ao",
                "--temporal-only",
                "--frames",
                "1",
                "--out",
                o,
            ],
            "--temporal-only with --frames 1",
        ),
        // --replot needs a report to redraw.
        (vec!["eval", "--replot", "--out", o], "results.json"),
        (
            vec![
                "eval",
                "--effect",
                "ao",
                "--r0-sweep",
                "0.03,-1",
                "--out",
                o,
            ],
            "r0 -1",
        ),
        (
            vec!["eval", "--effect", "ao", "--size", "4x4", "--out", o],
            "--size 4x4",
        ),
        (
            vec![
                "eval",
                "--effect",
                "ao",
                "--data",
                "/no/such/dataset",
                "--out",
                o,
            ],
            "/no/such/dataset",
        ),
        (
            vec![
                "eval",
                "--effect",
                "sss",
                "--scenes",
                plain.to_str().unwrap(),
                "--out",
                o,
            ],
            "medium",
        ),
        (
            vec!["eval", "--effect", "ao", "--markdown", "x.txt", "--out", o],
            "x.txt",
        ),
        (
            vec![
                "eval",
                "--effect",
                "ao",
                "--scene-spp",
                "nosuch=64",
                "--out",
                o,
            ],
            "no scene of this run is called nosuch (these are: deer, default, fox, static)",
        ),
        (
            vec!["eval", "--effect", "ao", "--scene-spp", "fox", "--out", o],
            "expected NAME=SPP",
        ),
        (
            vec!["eval", "--effect", "ao", "--scene-spp", "fox=0", "--out", o],
            "positive whole number",
        ),
    ] {
        // One `error:` line naming the problem, no panic, nothing created.
        assert_clean_failure(&deeplight(&args), needle);
        assert!(!out.exists(), "{args:?} created the report folder");
    }
}
