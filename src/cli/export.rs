//! `deeplight export`: a training checkpoint's weights file (batch norms
//! folded, or kept for instance norm), without the dataset `train` needs.

use crate::core::weights_file::{config_from_metadata, config_metadata};
use crate::net::params::Params;
use crate::net::weights::{export, load_checkpoint};
use crate::net::Network;
use crate::util::tensorfile::read_tensors;
use anyhow::{bail, Context as _};
use candle_core::DType;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// A training checkpoint (`train`'s `<out>.ckpt` or `<out>.best.ckpt`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Output weights (.safetensors).
    #[arg(long)]
    pub out: PathBuf,
    /// With instance norm: each frame's object normalised by its own
    /// statistics at inference (as `train --instance-norm`).
    #[arg(long)]
    pub instance_norm: bool,
    /// With --instance-norm: the side of the ground patch the renderer
    /// samples for this network, as measured (docs/training.md: GI ships
    /// with 2). Without it AO samples its footprint patch, GI and SSS the
    /// trained patch.
    #[arg(long, value_name = "SIDE")]
    pub render_patch: Option<f32>,
}

pub fn run_export(a: ExportArgs) -> anyhow::Result<()> {
    let p = a.checkpoint.display().to_string();
    let (_, meta) = read_tensors(&a.checkpoint).with_context(|| format!("--checkpoint {p}"))?;
    if meta.get("format").map(String::as_str) != Some("deeplight-checkpoint") {
        bail!("--checkpoint {p}: not a deeplight training checkpoint (train writes <out>.ckpt)");
    }
    if a.out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        bail!(
            "--out {}: a weights file ends in .safetensors",
            a.out.display()
        );
    }
    let mut config = config_from_metadata(&p, &meta, None)?;
    config.instance_norm = a.instance_norm;
    if let Some(side) = a.render_patch {
        if !a.instance_norm {
            bail!("--render-patch {side}: only an --instance-norm network samples a patch other than its trained one; add --instance-norm or drop --render-patch");
        }
        let (lo, hi) = config.patch_range();
        if !(side.is_finite() && side >= lo && side <= hi) {
            bail!("--render-patch {side}: outside the ground patches training drew ({lo} to {hi}); pick a side in that range");
        }
    }
    config.render_patch = a.render_patch;
    let mut params = Params::new(DType::F32, 0);
    let net = Network::new(config, &mut params)?;
    load_checkpoint(&net, &params, &a.checkpoint).with_context(|| format!("--checkpoint {p}"))?;
    // The checkpoint's provenance (data, options, curve), without its own
    // format and configuration, which the export writes anew.
    let own = config_metadata(&net.config);
    let mut extra: std::collections::BTreeMap<String, String> = meta
        .into_iter()
        .filter(|(k, _)| !own.contains_key(k) && k != "progress")
        .collect();
    extra.insert("exported_from".into(), p.clone());
    extra.insert(
        "export_command".into(),
        std::env::args().collect::<Vec<_>>().join(" "),
    );
    // Checkpoints from before they kept the training command say so.
    extra.entry("training_command".into()).or_insert_with(|| {
        format!("not recorded in {p} (written before checkpoints kept it; docs/training.md has the runs)")
    });
    export(&net, &params, &a.out, &extra)?;
    println!(
        "wrote {} ({} {}, {} statistics{}) from {p}",
        a.out.display(),
        net.config.effect.name(),
        net.config.variant.name(),
        if a.instance_norm {
            "instance"
        } else {
            "running"
        },
        a.render_patch
            .map(|s| format!(", {s}x{s} ground patch"))
            .unwrap_or_default()
    );
    Ok(())
}
