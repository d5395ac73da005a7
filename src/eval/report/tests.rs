//! Unit tests of the report: JSON round trip, markdown tables, summary, CSV.

use super::curve::csv_field;
use super::markdown::md;
use super::*;
use crate::eval::grid::Tile;
use crate::eval::test_util::textured;
use crate::eval::ImageRgb;
use crate::eval::Mask;

fn sample() -> Report {
    let mut r = Report {
        meta: ReportMeta {
            title: "Test report".into(),
            scene: "assets/scenes/bunny.toml".into(),
            device: "CPU test".into(),
            width: 16,
            height: 12,
            flip_ppd: crate::eval::FLIP_DEFAULT_PPD,
            curve_metric: "2D MSE".into(),
            notes: vec!["a note".into()],
        },
        ..Default::default()
    };
    r.timings
        .push(TimingRow::from_samples("ao", "ours", &[2.0, 1.0, 4.0, 3.0], Some(120.5)).unwrap());
    r.timings
        .push(TimingRow::from_samples("ao", "ss", &[0.5], None).unwrap());
    r.levels.push(LevelRow {
        effect: "ao".into(),
        r0: 0.05,
        l0_points: 12345,
        f3d_ms: 1.25,
        f2d_ms: 0.5,
    });
    for (method, m3, m2, d, f) in [
        ("ss", None, 0.02, 0.1, 0.3),
        ("ours", Some(0.001), 0.005, 0.05, 0.125),
        ("3d-only", Some(0.0015), 0.0075, 0.04, 0.25),
    ] {
        r.accuracy.push(AccuracyRow {
            effect: "ao".into(),
            method: method.into(),
            scene: None,
            mse_3d: m3,
            mse_2d: m2,
            mse_2d_tonemapped: Some(m2 * 2.0),
            dssim: d,
            flip: f,
            bias: None,
            bias_object: None,
            bias_ground: None,
        });
    }
    r.accuracy.push(AccuracyRow {
        effect: "gi".into(),
        method: "ours".into(),
        scene: None,
        mse_3d: None,
        mse_2d: 0.5,
        mse_2d_tonemapped: None,
        dssim: 0.5,
        flip: 0.5,
        bias: None,
        bias_object: None,
        bias_ground: None,
    });
    r.temporal.push(TemporalRow {
        effect: "ao".into(),
        method: "ours".into(),
        temporal_error: 0.0025,
        flicker: 0.01,
        reference_flicker: Some(0.0125),
        static_flicker: Some(0.0),
        scene: None,
        reference_floor: None,
        eps_flicker: Vec::new(),
    });
    for (r0, ms, e) in [(0.1, 1.0, 0.01), (0.05, 2.0, 0.004), (0.025, 4.0, 0.001)] {
        r.curve.push(CurvePoint {
            effect: "ao".into(),
            method: "ours".into(),
            r0: Some(r0),
            gpu_ms: ms,
            error: e,
        });
    }
    r
}

#[test]
fn timing_rows_summarise_samples() {
    let t = TimingRow::from_samples("ao", "ours", &[2.0, 1.0, 4.0, 3.0], None).unwrap();
    assert_eq!(
        (t.gpu_ms_median, t.gpu_ms_min, t.gpu_ms_max, t.frames),
        (2.5, 1.0, 4.0, 4)
    );
    let t = TimingRow::from_samples("ao", "ours", &[5.0, 1.0, 3.0], None).unwrap();
    assert_eq!(t.gpu_ms_median, 3.0);
    assert!(TimingRow::from_samples("ao", "ours", &[], None).is_err());
    assert!(TimingRow::from_samples("ao", "ours", &[f64::NAN], None).is_err());
}

#[test]
fn results_json_round_trips() {
    let dir = std::env::temp_dir().join(format!("deeplight-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut r = sample();
    let reference = textured(16, 12);
    let ours = ImageRgb::filled(16, 12, [0.5; 3]).unwrap();
    let mask = Mask::full(16, 12).unwrap();
    std::fs::create_dir_all(&dir).unwrap();
    r.add_comparison_grid(
        &dir,
        "grid-ao.png",
        "AO, frame 0",
        &[
            Tile {
                label: "ours".into(),
                image: ours,
            },
            Tile {
                label: "reference".into(),
                image: reference,
            },
        ],
        &mask,
    )
    .unwrap();
    r.write(&dir).unwrap();
    let back = Report::read_json(&dir.join(RESULTS_JSON)).unwrap();
    assert_eq!(back, r);
    for f in [REPORT_MD, CURVE_CSV, "curve-ao.png", "grid-ao.png"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(dir.join(CURVE_CSV)).unwrap();
    assert_eq!(csv.lines().count(), 4);
    assert_eq!(csv.lines().nth(1).unwrap(), "ao,ours,0.1,1,0.01");
    let md = std::fs::read_to_string(dir.join(REPORT_MD)).unwrap();
    assert!(md.contains("![AO, frame 0](grid-ao.png)"));
    assert!(md.contains("Row 2, left to right: FLIP error: ours | FLIP scale"));
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn markdown_has_every_table_and_bolds_the_best() {
    let md = sample().to_markdown();
    for h in [
        "## Table 1: GPU time and memory",
        "| Effect | Method | Frames | GPU median (ms) | GPU min (ms) | GPU max (ms) | GPU memory (MB) | Frame median (ms) |",
        "## Table 2: Point hierarchy and network passes per r0",
        "| Effect | r0 (world units) | L0 points | f3D (ms) | f2D (ms) |",
        "## Table 3: Accuracy",
        "| Effect | Method | 3D MSE | 2D MSE | 2D MSE (tone-mapped) | DSSIM | FLIP |",
        "## Temporal stability",
        "| Effect | Clip | Method | Temporal error | Reference floor | Flicker | Reference flicker | Eps-flicker | Static flicker |",
        "| ao | – | ours | **2.500e-3** | – | 1.000e-2 | 1.250e-2 | – | 0.000e0 |",
        "## Speed/accuracy curve",
        "![speed/accuracy curve, ao](curve-ao.png)",
        "## Images",
    ] {
        assert!(md.contains(h), "missing {h}\n{md}");
    }
    // AO group: ours best in 3D/2D MSE and FLIP, 3d-only best in DSSIM.
    assert!(
        md.contains(
            "| ao | ours | **1.000e-3** | **5.000e-3** | **1.000e-2** | 0.0500 | **0.1250** |"
        ),
        "{md}"
    );
    assert!(
        md.contains("| ao | 3d-only | 1.500e-3 | 7.500e-3 | 1.500e-2 | **0.0400** | 0.2500 |"),
        "{md}"
    );
    assert!(md.contains("| ao | ss | – | 2.000e-2 |"), "{md}");
    // GI group is its own group: its only row is best.
    assert!(
        md.contains("| gi | ours | – | **5.000e-1** | – | **0.5000** | **0.5000** |"),
        "{md}"
    );
    assert!(
        md.contains("| ao | ours | 4 | 2.500 | 1.000 | 4.000 | 120.5 | – |"),
        "{md}"
    );
    assert!(md.contains("### ao\n\n![speed/accuracy curve, ao]"), "{md}");
    let empty = Report::default().to_markdown();
    assert!(empty.contains("## Table 3: Accuracy\n\n(no data)"));
}

#[test]
fn summary_counts_wins_and_lists_losses() {
    let mut r = sample();
    // ao: ours vs ss on 2D MSE, DSSIM, FLIP (ss has no 3D MSE) and vs
    // 3d-only on all four; gi has only ours.
    let c = r.comparisons();
    assert_eq!(c.len(), 7, "{c:?}");
    let losses: Vec<_> = c.iter().filter(|c| !c.ours_wins).collect();
    assert_eq!(losses.len(), 1);
    assert_eq!(
        (losses[0].other_method.as_str(), losses[0].metric.as_str()),
        ("3d-only", "DSSIM")
    );
    let md = r.to_markdown();
    assert!(
        md.contains("Ours is lower (better) in **6 of 7** comparisons"),
        "{md}"
    );
    assert!(
        md.contains("* ao DSSIM: ours 5.000e-2 vs 3d-only 4.000e-2 (+25.0%)"),
        "{md}"
    );
    // A tie is not a win; per-scene rows do not count and get their own table.
    r.accuracy[1].dssim = 0.04;
    let mut scene_row = r.accuracy[1].clone();
    scene_row.scene = Some("horse".into());
    scene_row.mse_2d = 1.0;
    r.accuracy.push(scene_row);
    assert_eq!(r.comparisons().iter().filter(|c| !c.ours_wins).count(), 1);
    let md = r.to_markdown();
    assert!(md.contains("### Per scene"), "{md}");
    assert!(
        md.contains("| ao | horse | ours | **1.000e-3** | **1.000e0** |"),
        "{md}"
    );
    assert!(md.contains("the paper's numbers"));
    // Links can be prefixed for a copy outside the report folder.
    assert!(r
        .to_markdown_linked("results/")
        .contains("](results/curve-ao.png)"));
}

#[test]
fn per_scene_rows_show_the_bias_of_each_part() {
    let mut r = sample();
    let mut row = r.accuracy[1].clone();
    assert_eq!(row.method, "ours");
    row.scene = Some("horse".into());
    row.bias = Some(-0.01);
    row.bias_object = Some(-0.30);
    row.bias_ground = Some(0.04);
    r.accuracy.push(row.clone());
    let mut old = row;
    old.scene = Some("deer".into());
    old.bias_object = None;
    old.bias_ground = None;
    r.accuracy.push(old);
    let md = r.to_markdown();
    assert!(
        md.contains("| Bias | Bias: object | Bias: ground |"),
        "{md}"
    );
    assert!(md.contains("| **-1.0%** | -30.0% | **+4.0%** |"), "{md}");
    // A row from before the parts were measured shows dashes.
    assert!(md.contains("| **-1.0%** | – | – |"), "{md}");
    assert!(
        md.contains("within 5% the object's on 0 of 1, the ground's on 1 of 1."),
        "{md}"
    );
    // The parts survive results.json.
    let back: Report = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    assert_eq!(back.accuracy.last().unwrap().bias_object, None);
    assert_eq!(
        back.accuracy[back.accuracy.len() - 2].bias_object,
        Some(-0.30)
    );
}

#[test]
fn non_finite_values_are_rejected() {
    let mut r = sample();
    r.accuracy[1].flip = f64::NAN;
    let e = r.to_json().unwrap_err().to_string();
    assert!(e.contains("Table 3 ao/ours FLIP"), "{e}");
    let dir = std::env::temp_dir().join(format!("deeplight-report-bad-{}", std::process::id()));
    assert!(r.write(&dir).is_err());
    assert!(!dir.join(RESULTS_JSON).exists());
    assert!(Report::from_json("{ not json").is_err());
    let mut r = sample();
    assert!(r
        .add_comparison_grid(
            &std::env::temp_dir(),
            "../x.png",
            "c",
            &[],
            &Mask::full(1, 1).unwrap()
        )
        .is_err());
}

#[test]
fn markdown_escapes_cells_and_csv_quotes() {
    assert_eq!(md("a|b*c"), "a\\|b\\*c");
    assert_eq!(csv_field("a,b"), "\"a,b\"");
    assert_eq!(csv_field("plain"), "plain");
}

#[test]
fn floor_rows_say_how_many_samples_would_be_enough() {
    let f = FloorRow {
        effect: "gi".into(),
        scene: "fox".into(),
        mse_2d: 1e-4,
        dssim: 0.02,
        flip: 0.1,
        spp: Some(512),
    };
    // Both at most a third of ours: enough.
    assert_eq!(f.spp_needed(3e-4, 0.06), None);
    // DSSIM floor at half of ours: 512 * 3 / 2 = 768 -> 1024.
    assert_eq!(f.spp_needed(3e-4, 0.04), Some(1024));
    // The worse of the two decides: 2D MSE floor equal to ours -> 1536 -> 2048.
    assert_eq!(f.spp_needed(1e-4, 0.06), Some(2048));
    let unknown = FloorRow { spp: None, ..f };
    assert_eq!(unknown.spp_needed(1e-4, 0.04), None);
}

#[test]
fn effects_from_another_report_fill_in_what_this_one_lacks() {
    // This run: AO only; the earlier one: AO (stale) and GI with a grid.
    let mut fresh = sample();
    fresh.accuracy.retain(|r| r.effect == "ao");
    fresh.meta.scene = "default".into();
    let mut earlier = sample();
    for r in &mut earlier.accuracy {
        r.scene = Some(if r.effect == "gi" { "fox" } else { "static" }.into());
    }
    earlier
        .timings
        .push(TimingRow::from_samples("gi", "ours", &[7.0], None).unwrap());
    earlier.grids.push(GridEntry {
        file: "grid-gi-fox.png".into(),
        caption: "GI on fox".into(),
        rows: vec![],
    });
    earlier.grids.push(GridEntry {
        file: "grid-ao-static.png".into(),
        caption: "AO on static".into(),
        rows: vec![],
    });
    earlier.reference_floor.push(FloorRow {
        effect: "gi".into(),
        scene: "fox".into(),
        mse_2d: 1e-6,
        dssim: 1e-3,
        flip: 1e-2,
        spp: Some(512),
    });
    let ao_rows = fresh.accuracy.clone();
    let taken = fresh.merge_effects_from(&earlier, "old/").unwrap();
    assert_eq!(taken, ["gi"]);
    // AO stays this run's; GI's rows, timing and grid come over.
    let ao_now: Vec<_> = fresh
        .accuracy
        .iter()
        .filter(|r| r.effect == "ao")
        .cloned()
        .collect();
    assert_eq!(ao_now, ao_rows);
    assert_eq!(
        fresh.accuracy.iter().filter(|r| r.effect == "gi").count(),
        1
    );
    assert!(fresh.timings.iter().any(|t| t.effect == "gi"));
    assert_eq!(fresh.grids.len(), 1);
    assert_eq!(fresh.grids[0].file, "grid-gi-fox.png");
    assert_eq!(fresh.meta.scene, "default, fox");
    assert!(fresh
        .meta
        .notes
        .last()
        .unwrap()
        .starts_with("gi: rows, grids and curve from an earlier run (its report: old/"));
    // The merged effect's references say their own samples.
    assert!(fresh
        .meta
        .notes
        .last()
        .unwrap()
        .contains("; references at 512 spp); the rest from this run."));
    // Nothing left to take: an error, nothing changed.
    let before = fresh.clone();
    assert!(fresh.merge_effects_from(&earlier, "old/").is_err());
    assert_eq!(fresh, before);
}

/// A `--temporal-only` report has no still-image rows: the clips of the
/// effects taken from it are named in the merged header all the same.
#[test]
fn merged_temporal_clips_are_named_in_the_header() {
    let mut fresh = sample();
    fresh.accuracy.clear();
    fresh.timings.clear();
    fresh.meta.scene = "envmap, sss".into();
    for r in &mut fresh.temporal {
        r.effect = "sss".into();
        r.scene = Some("sss".into());
    }
    let mut earlier = sample();
    earlier.accuracy.clear();
    for r in &mut earlier.temporal {
        r.scene = Some("deer".into());
    }
    assert_eq!(fresh.merge_effects_from(&earlier, "old/").unwrap(), ["ao"]);
    assert_eq!(fresh.meta.scene, "deer, envmap, sss");
}
