//! `deeplight train` as a long run is used: interrupted (Ctrl-C) mid-run and
//! resumed at the step it stopped at, stopped by the plateau rule, and
//! refusing options and checkpoints that do not fit.

mod common;

use common::cli::{argv, assert_clean_failure, assert_ok, deeplight, interrupt, stderr};
use common::TempDir;
use deeplight::cli::train::reached_plateau;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Four small procedural objects on a 2x2 ground (valid, not accurate).
fn bake(dir: &Path) -> String {
    let data = dir.join("data");
    assert_ok(&deeplight(&argv(
        "bake --effect ao --procedural 4 --points 2500 --spp 4 --ground-size 2 --ground-patch 2 \
         --split 0.5,0.25,0.25 --out {}",
        &[&data],
    )));
    data.to_str().unwrap().to_string()
}

fn train_args<'a>(data: &'a str, out: &'a str, epochs: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--effect",
        "ao",
        "--data",
        data,
        "--out",
        out,
        "--epochs",
        epochs,
        "--r0-min",
        "0.06",
        "--r0-max",
        "0.08",
        "--max-queries",
        "200",
    ]
}

fn csv_rows(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count() - 1
}

#[test]
fn an_interrupted_run_resumes_where_it_stopped() {
    let dir = TempDir::new("train-resume");
    let data = bake(&dir.0);
    let out = dir.path("ao.safetensors");
    let ckpt = dir.path("ao.ckpt");
    let out_s = out.to_str().unwrap();
    // A long run, interrupted once its first checkpoint is on disk.
    let child = Command::new(env!("CARGO_BIN_EXE_deeplight"))
        .args(train_args(&data, out_s, "500"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !ckpt.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "no checkpoint appeared"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    interrupt(child.id());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("interrupted: saved"))
        .unwrap_or_else(|| panic!("no interruption line:\n{err}"));
    // "... at epoch E step S; resume with --resume ..."
    let words: Vec<&str> = line.split_whitespace().collect();
    let at = words.iter().position(|w| *w == "epoch").unwrap();
    let epoch: usize = words[at + 1].parse().unwrap();
    let step: usize = words[at + 3].trim_end_matches(';').parse().unwrap();
    assert!(!out.exists(), "an interrupted run exported weights");

    // Resume to one epoch past the interrupted one.
    let epochs = (epoch + 1).to_string();
    let mut args = train_args(&data, out_s, &epochs);
    args.extend(["--resume", ckpt.to_str().unwrap()]);
    let o = deeplight(&args);
    assert_ok(&o);
    assert!(
        stderr(&o).contains(&format!("at epoch {epoch} step {step}")),
        "{}",
        stderr(&o)
    );
    assert!(out.exists());
    assert_eq!(csv_rows(&out.with_extension("csv")), epoch + 1);

    // A checkpoint of another configuration is refused, nothing written.
    let other = dir.path("other.safetensors");
    let mut args = train_args(&data, other.to_str().unwrap(), "2");
    args.extend(["--latent", "16", "--resume", ckpt.to_str().unwrap()]);
    assert_clean_failure(
        &deeplight(&args),
        "checkpoint latent is 8, this run needs 16",
    );
    assert!(!other.exists());
}

#[test]
fn the_plateau_rule_stops_a_run() {
    // Flat over its last quarter: stop. Still falling 5% per epoch: go on.
    let flat = [1.0, 0.6, 0.5, 0.45, 0.44, 0.445, 0.443, 0.442];
    assert!(reached_plateau(&flat, 0.02, 4));
    let falling: Vec<f32> = (0..8).map(|i| 0.95f32.powi(i)).collect();
    assert!(!reached_plateau(&falling, 0.02, 4));
    // Never before the minimum number of epochs.
    assert!(!reached_plateau(&flat, 0.02, 12));

    let dir = TempDir::new("train-plateau");
    let data = bake(&dir.0);
    let out = dir.path("ao.safetensors");
    // A 1e-9 learning rate cannot improve anything: the rule stops the run
    // at its minimum of 4 epochs instead of the 50 asked for.
    let mut args = train_args(&data, out.to_str().unwrap(), "50");
    args.extend(["--lr", "1e-9", "--plateau", "0.02", "--min-epochs", "4"]);
    let o = deeplight(&args);
    assert_ok(&o);
    assert!(stderr(&o).contains("stopping"), "{}", stderr(&o));
    assert_eq!(csv_rows(&out.with_extension("csv")), 4);
}

#[test]
fn bad_training_options_are_refused() {
    let dir = TempDir::new("train-bad");
    let data = bake(&dir.0);
    let out = dir.path("ao.safetensors");
    let out_s = out.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = train_args(&data, out_s, "1");
        args.extend_from_slice(extra);
        deeplight(&args)
    };
    assert_clean_failure(&run(&["--latent", "0"]), "--latent 0: between 1 and 64");
    assert_clean_failure(&run(&["--lr=-1"]), "need lr > 0");
    assert_clean_failure(&run(&["--checkpoint-minutes", "0"]), "must be positive");
    assert_clean_failure(&run(&["--geometry-reuse", "0"]), "need reuse >= 1");
    // An r0 range the dataset's sampling cannot support (2,500 points).
    let mut sparse = train_args(&data, out_s, "1");
    let at = sparse.iter().position(|a| *a == "--r0-min").unwrap();
    sparse[at + 1] = "0.005";
    sparse[at + 3] = "0.01";
    assert_clean_failure(&deeplight(&sparse), "sampled too sparsely");
    let bin = dir.path("weights.bin");
    let args = train_args(&data, bin.to_str().unwrap(), "1");
    assert_clean_failure(&deeplight(&args), "must end in .safetensors");
    assert!(!out.exists());
    // Bake options out of range.
    let bad_bake = |extra: &[&str]| {
        let mut args = vec![
            "bake",
            "--effect",
            "ao",
            "--procedural",
            "1",
            "--out",
            out_s,
        ];
        args.extend_from_slice(extra);
        deeplight(&args)
    };
    assert_clean_failure(&bad_bake(&["--ground-size", "0,8"]), "--ground-size 0,8");
    assert_clean_failure(&bad_bake(&["--ground-size", "8,1"]), "need 0 < min <= max");
    assert_clean_failure(&bad_bake(&["--ground-patch=-1"]), "--ground-patch -1");
}

/// A small dataset in `dir` and a 2-epoch AO run on it: (data, weights).
fn trained(dir: &TempDir) -> (String, std::path::PathBuf) {
    let data = bake(&dir.0);
    let out = dir.path("ao.safetensors");
    assert_ok(&deeplight(&train_args(&data, out.to_str().unwrap(), "2")));
    (data, out)
}

/// `bench bn-r0` on a trained checkpoint: one row per r0 with five finite
/// validation losses (running statistics, re-estimated at that r0, each
/// object's own, its own in f3D only, its own in f2D only); a checkpoint of
/// another variant and zero objects are clean errors.
#[test]
fn bench_bn_r0_scores_a_checkpoint_per_r0() {
    let dir = TempDir::new("bench-bn");
    let (data, out) = trained(&dir);
    let ckpt = out.with_extension("best.ckpt");
    assert!(ckpt.is_file());
    let bench = |variant: &str, objects: &str| {
        deeplight(&argv(
            &format!(
                "bench bn-r0 --effect ao --variant {variant} --data {{}} --checkpoint {{}} \
                 --r0 0.06,0.08 --objects {objects} --max-queries 200"
            ),
            &[&data, &ckpt],
        ))
    };
    let o = bench("ours", "2");
    assert_ok(&o);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| l.starts_with("0.0"))
        .map(|l| l.split('|').map(|c| c.trim().parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    for r in &rows {
        assert_eq!(r.len(), 6, "{text}");
        assert!(r[1..].iter().all(|v| v.is_finite() && *v > 0.0), "{text}");
    }
    assert_clean_failure(&bench("2d-only", "2"), "variant");
    assert_clean_failure(&bench("ours", "0"), "--objects");
}

/// `export` writes a checkpoint's weights without the dataset: with running
/// statistics (f3D's batch norms folded away) and with instance norm (gamma
/// and beta kept, `encoder_norm = instance`); both run in `infer`. A weights
/// file given as the checkpoint and an --out that is no .safetensors are
/// clean errors that write nothing.
#[test]
fn export_writes_a_checkpoint_with_either_normalisation() {
    let dir = TempDir::new("export");
    let (data, out) = trained(&dir);
    let ckpt = out.with_extension("ckpt");
    for (flag, norm, patch) in [
        ("", "running", None),
        (" --instance-norm", "instance", None),
        (" --instance-norm --render-patch 2", "instance", Some(2.0)),
    ] {
        let w = dir.path(&format!("{norm}-{patch:?}.safetensors"));
        assert_ok(&deeplight(&argv(
            &format!("export --checkpoint {{}} --out {{}}{flag}"),
            &[&ckpt, &w],
        )));
        let file = deeplight::core::weights_file::load(&w, None).unwrap();
        assert_eq!(file.metadata["encoder_norm"], norm);
        // Provenance: the training run's command and data, via the checkpoint.
        assert!(file.metadata["training_command"].contains("train --effect ao"));
        assert_eq!(file.metadata["training_data"], data);
        assert!(file.metadata["exported_from"].ends_with("ao.ckpt"));
        assert_eq!(file.config.instance_norm, norm == "instance");
        assert_eq!(file.config.render_patch, patch);
        assert_eq!(file.metadata.contains_key("render_patch"), patch.is_some());
        assert_eq!(
            file.tensors.contains_key("f3d.d0.bn.gamma"),
            norm == "instance"
        );
        assert_ok(&deeplight(&argv(
            "infer --weights {} --data {}",
            &[&w, &data],
        )));
    }
    let bad = dir.path("bad.safetensors");
    assert_clean_failure(
        &deeplight(&argv("export --checkpoint {} --out {}", &[&out, &bad])),
        "checkpoint",
    );
    assert!(!bad.exists());
    // A measured patch only for instance norm, and only within what training drew.
    for (flags, says) in [
        (" --render-patch 2", "--instance-norm"),
        (" --instance-norm --render-patch 9", "outside"),
        (" --instance-norm --render-patch 0.5", "outside"),
    ] {
        assert_clean_failure(
            &deeplight(&argv(
                &format!("export --checkpoint {{}} --out {{}}{flags}"),
                &[&ckpt, &bad],
            )),
            says,
        );
        assert!(!bad.exists());
    }
    let not_weights = dir.path("w.bin");
    assert_clean_failure(
        &deeplight(&argv(
            "export --checkpoint {} --out {}",
            &[&ckpt, &not_weights],
        )),
        "safetensors",
    );
    assert!(!not_weights.exists());
}

/// `--occlusion-input --init-from`: an AO run that adds the occlusion
/// attribute starts from a checkpoint without it (the head's new input row
/// at 0), exports with `occlusion_radius` (the dataset's AO radius) and
/// runs in `infer`; resuming it without the flag, starting from a
/// checkpoint of another variant and the input on 3D-only are clean
/// errors. The same for the horizon attribute after it.
#[test]
fn the_occlusion_input_starts_from_a_checkpoint_without_it() {
    let dir = TempDir::new("train-occlusion");
    let (data, out) = trained(&dir);
    let ckpt = out.with_extension("ckpt");
    let occ = dir.path("ao-occ.safetensors");
    let occ_s = occ.to_str().unwrap();
    let mut args = train_args(&data, occ_s, "1");
    let ckpt_s = ckpt.to_str().unwrap();
    args.extend_from_slice(&["--occlusion-input", "--init-from", ckpt_s]);
    let o = deeplight(&args);
    assert_ok(&o);
    assert!(
        stderr(&o).contains("new input rows at 0 in f2d.d.w"),
        "{}",
        stderr(&o)
    );
    let file = deeplight::core::weights_file::load(&occ, None).unwrap();
    assert_eq!(file.config.occlusion_radius, Some(0.1));
    assert_eq!(file.metadata["occlusion_radius"], "0.1");
    assert_eq!(file.tensors["f2d.d.w"].shape, vec![12, 8]);
    assert_ok(&deeplight(&argv(
        "infer --weights {} --data {}",
        &[&occ, &data],
    )));
    // Resuming the occlusion run without the flag.
    let occ_ckpt = occ.with_extension("ckpt");
    let mut resume = train_args(&data, occ_s, "2");
    resume.extend_from_slice(&["--resume", occ_ckpt.to_str().unwrap()]);
    assert_clean_failure(
        &deeplight(&resume),
        "checkpoint occlusion_radius is 0.1, this run needs none",
    );
    // A checkpoint of another variant.
    let mut other = train_args(&data, occ_s, "1");
    other.extend_from_slice(&["--variant", "3d-only", "--init-from", ckpt_s]);
    assert_clean_failure(
        &deeplight(&other),
        "checkpoint variant is ours, this run needs 3d-only",
    );
    // The input on a variant without f2D.
    let mut three = train_args(&data, occ_s, "1");
    three.extend_from_slice(&["--variant", "3d-only", "--occlusion-input"]);
    assert_clean_failure(&deeplight(&three), "the 3D-only variant has no f2D");

    // The horizon after the sum: from the occlusion run's checkpoint, one
    // more input row at 0; its resume check; the flag alone is refused.
    let hor = dir.path("ao-horizon.safetensors");
    let hor_s = hor.to_str().unwrap();
    let mut args = train_args(&data, hor_s, "1");
    let occ_ckpt_s = occ_ckpt.to_str().unwrap();
    args.extend_from_slice(&[
        "--occlusion-input",
        "--occlusion-horizon",
        "--init-from",
        occ_ckpt_s,
    ]);
    let o = deeplight(&args);
    assert_ok(&o);
    let file = deeplight::core::weights_file::load(&hor, None).unwrap();
    assert!(file.config.occlusion_horizon);
    assert_eq!(file.metadata["occlusion_horizon_bins"], "8");
    assert_eq!(file.tensors["f2d.d.w"].shape, vec![13, 8]);
    assert_ok(&deeplight(&argv(
        "infer --weights {} --data {}",
        &[&hor, &data],
    )));
    let hor_ckpt = hor.with_extension("ckpt");
    let mut resume = train_args(&data, hor_s, "2");
    resume.extend_from_slice(&["--occlusion-input", "--resume", hor_ckpt.to_str().unwrap()]);
    assert_clean_failure(
        &deeplight(&resume),
        "checkpoint occlusion_horizon_bins is 8, this run needs none",
    );
    let mut alone = train_args(&data, hor_s, "1");
    alone.push("--occlusion-horizon");
    assert_clean_failure(&deeplight(&alone), "--occlusion-input");
}
