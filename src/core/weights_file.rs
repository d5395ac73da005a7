//! The weights file (safetensors): every parameter of one network, batch
//! norm folded into the 1x1 layers (and into a per-channel affine after the
//! gather), plus metadata (format, architecture version, effect, variant,
//! block size, radii, normalisation, training provenance). This module reads
//! and checks it as plain data — the renderer uploads it to the GPU from
//! here, the trainer (`net::weights`) builds its candle network from it.

use super::effect::{Effect, Variant};
use super::net_config::{NetConfig, HORIZON_BINS};
use crate::util::tensorfile::{read_tensors, TensorMap};
use anyhow::{anyhow, bail};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

pub const FORMAT: &str = "deeplight-weights";
/// Bump whenever the architecture or the input normalisation changes.
pub const ARCHITECTURE_VERSION: &str = "2";

/// The metadata that records `c` in a weights file or checkpoint.
pub fn config_metadata(c: &NetConfig) -> BTreeMap<String, String> {
    let list = |v: &[f32]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut m = BTreeMap::new();
    m.insert("format".into(), FORMAT.into());
    m.insert("architecture_version".into(), ARCHITECTURE_VERSION.into());
    m.insert("effect".into(), c.effect.name().into());
    m.insert("variant".into(), c.variant.name().into());
    m.insert("block".into(), c.block.to_string());
    m.insert("latent".into(), c.latent.to_string());
    m.insert("h3d".into(), c.h3d.to_string());
    m.insert("h2d".into(), c.h2d.to_string());
    m.insert("level_radii".into(), list(&c.level_radii));
    m.insert("conv0_factor".into(), c.conv0_factor.to_string());
    m.insert("conv_radii".into(), list(&c.conv_radii));
    m.insert("gather_radius".into(), c.gather_radius.to_string());
    m.insert("ground_patch".into(), c.ground_patch.to_string());
    m.insert("output".into(), c.output_activation().name().into());
    m.insert(
        "gather_window".into(),
        if c.gather_window { "quartic" } else { "none" }.into(),
    );
    m.insert(
        "encoder_norm".into(),
        if c.instance_norm {
            "instance"
        } else {
            "running"
        }
        .into(),
    );
    if let Some(patch) = c.render_patch {
        m.insert("render_patch".into(), patch.to_string());
    }
    if let Some(r) = c.occlusion_radius {
        m.insert("occlusion_radius".into(), r.to_string());
        if c.occlusion_horizon {
            m.insert("occlusion_horizon_bins".into(), HORIZON_BINS.to_string());
        }
    }
    m.insert(
        "input_normalisation".into(),
        "GI/SSS: direct irradiance and labels divided by the object's mean direct luminance; medium: ln(1+sigma_a), ln(1+sigma_s), ior-1".into(),
    );
    m
}

fn parse_effect(s: &str) -> Option<Effect> {
    [Effect::Ao, Effect::Gi, Effect::Sss]
        .into_iter()
        .find(|e| e.name() == s)
}

fn parse_variant(s: &str) -> Option<Variant> {
    [Variant::Ours, Variant::TwoDOnly, Variant::ThreeDOnly]
        .into_iter()
        .find(|v| v.name() == s)
}

/// A weights file as read and checked: its configuration, metadata and
/// tensors (by name, sorted). Tensor names and shapes are checked against
/// the architecture by whoever builds the network from it.
#[derive(Debug, Clone)]
pub struct WeightsFile {
    /// The file, for messages.
    pub source: String,
    pub config: NetConfig,
    pub metadata: BTreeMap<String, String>,
    pub tensors: TensorMap,
}

/// Anything the GPU network can be built from: a weights file, or (in the
/// trainer and its parity tests) a network held in memory.
pub trait WeightsSource {
    fn weights_file(&self) -> Cow<'_, WeightsFile>;
}

impl WeightsSource for WeightsFile {
    fn weights_file(&self) -> Cow<'_, WeightsFile> {
        Cow::Borrowed(self)
    }
}

/// Reads a weights file and checks its metadata and values; `expect`
/// checks effect and variant.
pub fn load(path: &Path, expect: Option<(Effect, Variant)>) -> anyhow::Result<WeightsFile> {
    let p = path.display();
    let (tensors, metadata) = read_tensors(path)?;
    let p = p.to_string();
    let field = |k: &str| metadata_field(&p, &metadata, k);
    if field("format")? != FORMAT {
        bail!("{p}: format {:?}, expected {FORMAT}", field("format")?);
    }
    let version = field("architecture_version")?;
    if version != ARCHITECTURE_VERSION {
        bail!("{p}: architecture version {version}, this build needs {ARCHITECTURE_VERSION}: retrain or use matching weights");
    }
    let config = config_from_metadata(&p, &metadata, expect)?;
    for (name, t) in &tensors {
        if let Some(i) = t.data.iter().position(|x| !x.is_finite()) {
            bail!("{p}: tensor '{name}' has a non-finite value at element {i}");
        }
    }
    Ok(WeightsFile {
        source: p.to_string(),
        config,
        metadata,
        tensors,
    })
}

/// Metadata entry `k` of `source`, or the error that it is not ours.
fn metadata_field<'m>(
    source: &str,
    metadata: &'m BTreeMap<String, String>,
    k: &str,
) -> anyhow::Result<&'m String> {
    metadata
        .get(k)
        .ok_or_else(|| anyhow!("{source}: metadata '{k}' missing: not a deeplight weights file?"))
}

/// The network configuration a weights file or checkpoint records in its
/// metadata (`source` names it in messages); `expect` checks effect and
/// variant.
pub fn config_from_metadata(
    source: &str,
    metadata: &BTreeMap<String, String>,
    expect: Option<(Effect, Variant)>,
) -> anyhow::Result<NetConfig> {
    let p = source;
    let field = |k: &str| metadata_field(p, metadata, k);
    let effect = parse_effect(field("effect")?)
        .ok_or_else(|| anyhow!("{p}: unknown effect {:?}", metadata["effect"]))?;
    let variant = parse_variant(field("variant")?)
        .ok_or_else(|| anyhow!("{p}: unknown variant {:?}", metadata["variant"]))?;
    if let Some((e, v)) = expect {
        if (e, v) != (effect, variant) {
            bail!(
                "{p}: holds {} {} weights, but {} {} were asked for",
                effect.name(),
                variant.name(),
                e.name(),
                v.name()
            );
        }
    }
    let mut config = NetConfig::new(effect, variant);
    let num = |k: &str| -> anyhow::Result<f32> {
        field(k)?
            .parse()
            .map_err(|_| anyhow!("{p}: metadata '{k}' is not a number"))
    };
    let nums = |k: &str| -> anyhow::Result<Vec<f32>> {
        field(k)?
            .split(',')
            .map(|x| {
                x.parse()
                    .map_err(|_| anyhow!("{p}: metadata '{k}' is not a list of numbers"))
            })
            .collect()
    };
    config.block = num("block")? as usize;
    config.latent = num("latent")? as usize;
    config.h3d = num("h3d")?;
    config.h2d = num("h2d")?;
    config.conv0_factor = num("conv0_factor")?;
    config.gather_radius = num("gather_radius")?;
    config.level_radii = nums("level_radii")?
        .try_into()
        .map_err(|_| anyhow!("{p}: level_radii needs 3 values"))?;
    config.conv_radii = nums("conv_radii")?
        .try_into()
        .map_err(|_| anyhow!("{p}: conv_radii needs 9 values"))?;
    // An optional metadata number that must be finite and positive.
    let positive = |key: &str| -> anyhow::Result<Option<f32>> {
        metadata
            .get(key)
            .map(|v| {
                v.parse::<f32>()
                    .ok()
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or_else(|| anyhow!("{p}: metadata '{key}' is not a positive number"))
            })
            .transpose()
    };
    config.ground_patch =
        positive("ground_patch")?.unwrap_or(super::net_config::LEGACY_GROUND_PATCH);
    // Files from before the bounded output have no such key: linear.
    config.bounded_output = match metadata.get("output").map(String::as_str) {
        None | Some("linear") => false,
        Some(o) if o == config.output_activation_when_bounded().name() => true,
        Some(other) => bail!(
            "{p}: output {other:?} does not fit a {} network (linear or {})",
            effect.name(),
            config.output_activation_when_bounded().name()
        ),
    };
    // Files from before the window have no such key: no window.
    config.gather_window = match metadata.get("gather_window").map(String::as_str) {
        None | Some("none") => false,
        Some("quartic") => true,
        Some(other) => bail!("{p}: unknown gather_window {other:?} (quartic or none)"),
    };
    // Files from before instance norm have no such key: running statistics.
    config.instance_norm = match metadata.get("encoder_norm").map(String::as_str) {
        None | Some("running") => false,
        Some("instance") => true,
        Some(other) => bail!("{p}: unknown encoder_norm {other:?} (instance or running)"),
    };
    // Only an instance-norm network samples a patch other than its trained one.
    config.render_patch = match positive("render_patch")? {
        None => None,
        Some(patch) => {
            if !config.instance_norm {
                bail!("{p}: metadata 'render_patch' needs encoder_norm \"instance\" (a running-statistics network samples its trained patch)");
            }
            let (lo, hi) = config.patch_range();
            if patch < lo || patch > hi {
                bail!("{p}: metadata 'render_patch' {patch} is outside the ground patches training drew ({lo} to {hi})");
            }
            Some(patch)
        }
    };
    config.occlusion_radius = match positive("occlusion_radius")? {
        None => None,
        Some(r) => {
            if effect != Effect::Ao {
                bail!(
                    "{p}: metadata 'occlusion_radius' is an AO input; a {} network has none",
                    effect.name()
                );
            }
            Some(r)
        }
    };
    config.occlusion_horizon = match metadata.get("occlusion_horizon_bins").map(String::as_str) {
        None => false,
        Some(bins) if bins == HORIZON_BINS.to_string() && config.occlusion_radius.is_some() => true,
        Some(bins) if config.occlusion_radius.is_none() => bail!(
            "{p}: metadata 'occlusion_horizon_bins' ({bins}) needs 'occlusion_radius': the horizon is part of the occlusion input"
        ),
        Some(bins) => bail!(
            "{p}: metadata 'occlusion_horizon_bins' is {bins:?}; this build computes the horizon in {HORIZON_BINS} bins"
        ),
    };
    if config.block == 0 || config.latent == 0 {
        bail!("{p}: block and latent must be positive");
    }
    Ok(config)
}
