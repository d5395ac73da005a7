//! The weights file: safetensors with every parameter of one network, batch
//! norm folded into the 1x1 layers (and into a per-channel affine after the
//! gather), plus metadata (format, architecture version, effect, variant,
//! block size, radii, normalisation, training provenance). The GPU side
//! reads the same file.

use super::model::{Effect, NetConfig, Network, Variant};
use super::params::Params;
use crate::util::tensorfile::{read_tensors, write_tensors, NamedTensor, TensorMap};
use anyhow::{anyhow, bail, Context as _};
use candle_core::{DType, Device, Tensor};
use std::collections::{BTreeMap, HashSet};
use std::path::Path;

pub const FORMAT: &str = "deeplight-weights";
/// Bump whenever the architecture or the input normalisation changes.
pub const ARCHITECTURE_VERSION: &str = "2";

fn tensor_data(t: &Tensor) -> anyhow::Result<NamedTensor> {
    Ok(NamedTensor::new(
        t.dims().to_vec(),
        t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?,
    ))
}

/// Names of parameters that do not go into the file (the folded batch norms).
fn folded_away(net: &Network) -> HashSet<String> {
    net.denses()
        .iter()
        .flat_map(|d| {
            [
                format!("{}.gamma", d.bn.name),
                format!("{}.beta", d.bn.name),
            ]
        })
        .collect()
}

/// Folds the batch norms into the weights in place (the network is then in
/// inference form).
pub fn fold(net: &Network, params: &Params) -> anyhow::Result<()> {
    for d in net.denses() {
        if d.folded.get() {
            continue;
        }
        let (w, b) = d.folded()?;
        params
            .get(&format!("{}.w", d.name))
            .context("dense weight")?
            .set(&w)?;
        params
            .get(&format!("{}.b", d.name))
            .context("dense bias")?
            .set(&b)?;
        d.folded.set(true);
    }
    for bn in net.standalone_batch_norms() {
        if bn.folded.get() {
            continue;
        }
        let (scale, shift) = bn.inference_affine()?;
        params
            .get(&format!("{}.gamma", bn.name))
            .context("bn gamma")?
            .set(&scale)?;
        params
            .get(&format!("{}.beta", bn.name))
            .context("bn beta")?
            .set(&shift)?;
        bn.folded.set(true);
    }
    Ok(())
}

fn config_metadata(c: &NetConfig) -> BTreeMap<String, String> {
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
        "input_normalisation".into(),
        "GI/SSS: direct irradiance and labels divided by the object's mean direct luminance; medium: ln(1+sigma_a), ln(1+sigma_s), ior-1".into(),
    );
    m
}

/// Folds and writes `net`; `extra` (training data, command, losses) is added
/// to the metadata.
pub fn export(
    net: &Network,
    params: &Params,
    path: &Path,
    extra: &BTreeMap<String, String>,
) -> anyhow::Result<()> {
    fold(net, params)?;
    let skip = folded_away(net);
    let mut tensors = TensorMap::new();
    for (name, var) in params.named() {
        if !skip.contains(name) {
            tensors.insert(name.to_string(), tensor_data(var.as_tensor())?);
        }
    }
    let mut meta = config_metadata(&net.config);
    meta.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
    write_tensors(path, &tensors, &meta)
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

/// A network loaded from a weights file, in inference form.
pub struct LoadedWeights {
    pub net: Network,
    pub params: Params,
    pub metadata: BTreeMap<String, String>,
}

/// Loads and validates a weights file; `expect` checks effect and variant.
pub fn load(path: &Path, expect: Option<(Effect, Variant)>) -> anyhow::Result<LoadedWeights> {
    let p = path.display();
    let (tensors, metadata) = read_tensors(path)?;
    let field = |k: &str| {
        metadata
            .get(k)
            .ok_or_else(|| anyhow!("{p}: metadata '{k}' missing: not a deeplight weights file?"))
    };
    if field("format")? != FORMAT {
        bail!("{p}: format {:?}, expected {FORMAT}", field("format")?);
    }
    let version = field("architecture_version")?;
    if version != ARCHITECTURE_VERSION {
        bail!("{p}: architecture version {version}, this build needs {ARCHITECTURE_VERSION}: retrain or use matching weights");
    }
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
    config.ground_patch = match metadata.get("ground_patch") {
        None => crate::points::LEGACY_GROUND_PATCH,
        Some(v) => v
            .parse::<f32>()
            .ok()
            .filter(|x| x.is_finite() && *x > 0.0)
            .ok_or_else(|| anyhow!("{p}: metadata 'ground_patch' is not a positive number"))?,
    };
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
    if config.block == 0 || config.latent == 0 {
        bail!("{p}: block and latent must be positive");
    }
    let mut params = Params::new(DType::F32, 0);
    let net = Network::new(config, &mut params)?;
    for d in net.denses() {
        d.folded.set(true);
    }
    for bn in net.standalone_batch_norms() {
        bn.folded.set(true);
    }
    let skip = folded_away(&net);
    let mut used = HashSet::new();
    for (name, var) in params.named() {
        if skip.contains(name) {
            continue;
        }
        let t = tensors
            .get(name)
            .ok_or_else(|| anyhow!("{p}: tensor '{name}' missing"))?;
        let want = var.as_tensor().dims().to_vec();
        if t.shape != want {
            bail!(
                "{p}: tensor '{name}' has shape {:?}, expected {want:?}",
                t.shape
            );
        }
        if let Some(i) = t.data.iter().position(|x| !x.is_finite()) {
            bail!("{p}: tensor '{name}' has a non-finite value at element {i}");
        }
        var.set(&Tensor::from_vec(t.data.clone(), want, &Device::Cpu)?)?;
        used.insert(name.to_string());
    }
    if let Some(extra) = tensors.keys().find(|k| !used.contains(*k)) {
        bail!("{p}: unexpected tensor '{extra}' (architecture mismatch?)");
    }
    Ok(LoadedWeights {
        net,
        params,
        metadata,
    })
}

/// A training checkpoint: every parameter unfolded, plus the batch-norm
/// running statistics, plus the metadata (epoch, options). Adam's moments
/// are not saved: a resumed run restarts them (a short warm-up).
pub fn save_checkpoint(
    net: &Network,
    params: &Params,
    path: &Path,
    extra: &BTreeMap<String, String>,
) -> anyhow::Result<()> {
    let mut tensors = TensorMap::new();
    for (name, var) in params.named() {
        tensors.insert(name.to_string(), tensor_data(var.as_tensor())?);
    }
    let bns = net
        .denses()
        .into_iter()
        .map(|d| &d.bn)
        .chain(net.standalone_batch_norms());
    for bn in bns {
        tensors.insert(
            format!("{}.running_mean", bn.name),
            tensor_data(&bn.running_mean.borrow())?,
        );
        tensors.insert(
            format!("{}.running_var", bn.name),
            tensor_data(&bn.running_var.borrow())?,
        );
    }
    let mut meta = config_metadata(&net.config);
    meta.insert("format".into(), "deeplight-checkpoint".into());
    meta.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
    write_tensors(path, &tensors, &meta)
}

/// Restores a checkpoint into a freshly built network of the same config;
/// returns its metadata.
pub fn load_checkpoint(
    net: &Network,
    params: &Params,
    path: &Path,
) -> anyhow::Result<BTreeMap<String, String>> {
    let p = path.display();
    let (tensors, meta) = read_tensors(path)?;
    if meta.get("format").map(String::as_str) != Some("deeplight-checkpoint") {
        bail!("{p}: not a deeplight checkpoint");
    }
    for key in [
        "architecture_version",
        "effect",
        "variant",
        "latent",
        "gather_window",
        "output",
    ] {
        let want = config_metadata(&net.config)[key].clone();
        // A checkpoint from before the window was recorded had none.
        let have = match (key, meta.get(key)) {
            ("gather_window", None) => Some("none".to_string()),
            ("output", None) => Some("linear".to_string()),
            (_, v) => v.cloned(),
        };
        if have.as_ref() != Some(&want) {
            bail!(
                "{p}: checkpoint {key} is {}, this run needs {want}: resume with the options it was trained with, or start anew",
                have.as_deref().unwrap_or("missing")
            );
        }
    }
    let set = |name: &str, dims: &[usize]| -> anyhow::Result<Tensor> {
        let t = tensors
            .get(name)
            .ok_or_else(|| anyhow!("{p}: tensor '{name}' missing"))?;
        if t.shape != dims {
            bail!(
                "{p}: tensor '{name}' has shape {:?}, expected {dims:?}",
                t.shape
            );
        }
        Ok(
            Tensor::from_vec(t.data.clone(), dims.to_vec(), &Device::Cpu)?
                .to_dtype(params.dtype)?,
        )
    };
    for (name, var) in params.named() {
        var.set(&set(name, var.as_tensor().dims())?)?;
    }
    let bns = net
        .denses()
        .into_iter()
        .map(|d| &d.bn)
        .chain(net.standalone_batch_norms());
    for bn in bns {
        let dims = bn.running_mean.borrow().dims().to_vec();
        *bn.running_mean.borrow_mut() = set(&format!("{}.running_mean", bn.name), &dims)?;
        *bn.running_var.borrow_mut() = set(&format!("{}.running_var", bn.name), &dims)?;
    }
    Ok(meta)
}
