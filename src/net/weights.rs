//! The weights file: safetensors with every parameter of one network, batch
//! norm folded into the 1x1 layers (and into a per-channel affine after the
//! gather), plus metadata (format, architecture version, effect, variant,
//! block size, radii, normalisation, training provenance). The GPU side
//! reads the same file.

use super::model::{Effect, Network, Variant};
use super::params::Params;
use crate::core::weights_file::{self, config_metadata};
pub use crate::core::weights_file::{ARCHITECTURE_VERSION, FORMAT};
use crate::util::tensorfile::{read_tensors, write_tensors, NamedTensor, TensorMap};
use anyhow::{anyhow, bail, Context as _};
use candle_core::{DType, Device, Tensor};
use std::borrow::Cow;
use std::cell::Cell;
use std::collections::{BTreeMap, HashSet};
use std::path::Path;

fn tensor_data(t: &Tensor) -> anyhow::Result<NamedTensor> {
    Ok(NamedTensor::new(
        t.dims().to_vec(),
        t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?,
    ))
}

/// Every parameter but those named in `skip`, as the file stores them.
fn param_tensors(params: &Params, skip: &HashSet<String>) -> anyhow::Result<TensorMap> {
    params
        .named()
        .filter(|(name, _)| !skip.contains(*name))
        .map(|(name, var)| Ok((name.to_string(), tensor_data(var.as_tensor())?)))
        .collect()
}

/// Names of parameters that do not go into the file (the folded batch norms;
/// instance-normalised layers keep their gamma and beta).
fn folded_away(net: &Network) -> HashSet<String> {
    net.folding_denses()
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
    for d in net.folding_denses() {
        fold_layer(params, &d.folded, &d.name, ["w", "b"], || d.folded())?;
    }
    for bn in net.folding_batch_norms() {
        fold_layer(params, &bn.folded, &bn.name, ["gamma", "beta"], || {
            bn.inference_affine()
        })?;
    }
    Ok(())
}

/// Sets the parameters `{name}.{suffix}` of one layer to the pair `folded`
/// gives, unless the layer is folded already; marks it folded.
fn fold_layer(
    params: &Params,
    done: &Cell<bool>,
    name: &str,
    suffixes: [&str; 2],
    folded: impl FnOnce() -> candle_core::Result<(Tensor, Tensor)>,
) -> anyhow::Result<()> {
    if done.get() {
        return Ok(());
    }
    let (a, b) = folded()?;
    for (suffix, value) in suffixes.into_iter().zip([a, b]) {
        let name = format!("{name}.{suffix}");
        params
            .get(&name)
            .with_context(|| format!("no parameter {name} to fold into"))?
            .set(&value)?;
    }
    done.set(true);
    Ok(())
}

/// The file's tensor `name` as an f32 CPU tensor, checked to have `dims`.
fn stored_tensor(
    tensors: &TensorMap,
    path: &Path,
    name: &str,
    dims: &[usize],
) -> anyhow::Result<Tensor> {
    let p = path.display();
    let t = tensors
        .get(name)
        .ok_or_else(|| anyhow!("{p}: tensor '{name}' missing"))?;
    if t.shape != dims {
        bail!(
            "{p}: tensor '{name}' has shape {:?}, expected {dims:?}",
            t.shape
        );
    }
    Ok(Tensor::from_vec(t.data.clone(), dims, &Device::Cpu)?)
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
    let tensors = param_tensors(params, &folded_away(net))?;
    let mut meta = config_metadata(&net.config);
    meta.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
    write_tensors(path, &tensors, &meta)
}

/// A network loaded from a weights file, in inference form.
pub struct LoadedWeights {
    pub net: Network,
    pub params: Params,
    pub metadata: BTreeMap<String, String>,
}

impl weights_file::WeightsSource for LoadedWeights {
    /// The tensors as [`export`] would write them (batch norms folded away).
    fn weights_file(&self) -> Cow<'_, weights_file::WeightsFile> {
        let tensors = param_tensors(&self.params, &folded_away(&self.net))
            .expect("an f32 copy of a CPU tensor");
        Cow::Owned(weights_file::WeightsFile {
            source: format!(
                "{} {} network",
                self.net.config.effect.name(),
                self.net.config.variant.name()
            ),
            config: self.net.config.clone(),
            metadata: self.metadata.clone(),
            tensors,
        })
    }
}

/// Loads and validates a weights file; `expect` checks effect and variant.
pub fn load(path: &Path, expect: Option<(Effect, Variant)>) -> anyhow::Result<LoadedWeights> {
    let p = path.display();
    let file = weights_file::load(path, expect)?;
    let (config, metadata, tensors) = (file.config, file.metadata, file.tensors);
    let mut params = Params::new(DType::F32, 0);
    let net = Network::new(config, &mut params)?;
    for d in net.folding_denses() {
        d.folded.set(true);
    }
    for bn in net.folding_batch_norms() {
        bn.folded.set(true);
    }
    let skip = folded_away(&net);
    let mut used = HashSet::new();
    for (name, var) in params.named() {
        if skip.contains(name) {
            continue;
        }
        var.set(&stored_tensor(
            &tensors,
            path,
            name,
            var.as_tensor().dims(),
        )?)?;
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
    let mut tensors = param_tensors(params, &HashSet::new())?;
    for bn in net.batch_norms() {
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
    // Checkpoints from before the occlusion input (or its horizon) have no
    // such key: none.
    for (key, option) in [
        ("occlusion_radius", "--occlusion-input"),
        ("occlusion_horizon_bins", "--occlusion-horizon"),
    ] {
        let want = config_metadata(&net.config).get(key).cloned();
        let have = meta.get(key).cloned();
        if have != want {
            bail!(
                "{p}: checkpoint {key} is {}, this run needs {}: resume with the options it was trained with ({option}), or start anew (--init-from)",
                have.as_deref().unwrap_or("none"),
                want.as_deref().unwrap_or("none")
            );
        }
    }
    let set = |name: &str, dims: &[usize]| -> anyhow::Result<Tensor> {
        Ok(stored_tensor(&tensors, path, name, dims)?.to_dtype(params.dtype)?)
    };
    for (name, var) in params.named() {
        var.set(&set(name, var.as_tensor().dims())?)?;
    }
    for bn in net.batch_norms() {
        let dims = bn.running_mean.borrow().dims().to_vec();
        *bn.running_mean.borrow_mut() = set(&format!("{}.running_mean", bn.name), &dims)?;
        *bn.running_var.borrow_mut() = set(&format!("{}.running_var", bn.name), &dims)?;
    }
    Ok(meta)
}

/// Starts a network from another checkpoint's parameters and batch-norm
/// statistics (`train --init-from`): every tensor of the same name and
/// shape is copied; a weight matrix that gained input rows (a new query
/// attribute, e.g. the occlusion input) keeps the stored rows and gets
/// zeros in the new ones, so the network starts as the stored one and
/// learns to use the new input. Any other mismatch is an error. Returns
/// the names that were widened.
pub fn init_from_checkpoint(
    net: &Network,
    params: &Params,
    path: &Path,
) -> anyhow::Result<Vec<String>> {
    let p = path.display();
    let (tensors, meta) = read_tensors(path)?;
    if meta.get("format").map(String::as_str) != Some("deeplight-checkpoint") {
        bail!("{p}: not a deeplight checkpoint");
    }
    for key in ["effect", "variant", "latent"] {
        let want = config_metadata(&net.config)[key].clone();
        if meta.get(key) != Some(&want) {
            bail!(
                "{p}: checkpoint {key} is {}, this run needs {want}: --init-from takes a checkpoint of the same effect, variant and latent size",
                meta.get(key).map_or("missing", String::as_str)
            );
        }
    }
    let mut widened = Vec::new();
    let mut load = |name: &str, dims: &[usize]| -> anyhow::Result<Tensor> {
        let t = tensors
            .get(name)
            .ok_or_else(|| anyhow!("{p}: tensor '{name}' missing"))?;
        if t.shape == dims {
            return Ok(
                Tensor::from_vec(t.data.clone(), dims, &Device::Cpu)?.to_dtype(params.dtype)?
            );
        }
        let grows_rows =
            t.shape.len() == 2 && dims.len() == 2 && t.shape[1] == dims[1] && t.shape[0] < dims[0];
        if !grows_rows {
            bail!(
                "{p}: tensor '{name}' has shape {:?}, this network needs {dims:?} (only new input rows can be added)",
                t.shape
            );
        }
        let mut data = t.data.clone();
        data.resize(dims[0] * dims[1], 0.0);
        widened.push(name.to_string());
        Ok(Tensor::from_vec(data, dims, &Device::Cpu)?.to_dtype(params.dtype)?)
    };
    for (name, var) in params.named() {
        var.set(&load(name, var.as_tensor().dims())?)?;
    }
    for bn in net.batch_norms() {
        let dims = bn.running_mean.borrow().dims().to_vec();
        *bn.running_mean.borrow_mut() = load(&format!("{}.running_mean", bn.name), &dims)?;
        *bn.running_var.borrow_mut() = load(&format!("{}.running_var", bn.name), &dims)?;
    }
    Ok(widened)
}
