//! Reading and writing named f32 tensors with string metadata as
//! safetensors files (datasets, checkpoints, weights). Writes are atomic;
//! reads validate everything and name the file in every error.

use anyhow::{anyhow, bail, Context as _};
use safetensors::tensor::{Dtype, SafeTensors};
use std::collections::BTreeMap;
use std::path::Path;

/// A named f32 tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl NamedTensor {
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> NamedTensor {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        NamedTensor { shape, data }
    }
}

pub type TensorMap = BTreeMap<String, NamedTensor>;

/// Serialises in the safetensors layout (8-byte little-endian header size,
/// JSON header, raw little-endian data) with the header written by hand so
/// that it is byte-for-byte deterministic: tensors and metadata in sorted
/// order (the safetensors crate writes its metadata from a HashMap).
pub fn to_bytes(tensors: &TensorMap, metadata: &BTreeMap<String, String>) -> Vec<u8> {
    let mut header = serde_json::Map::new();
    let meta: serde_json::Map<String, serde_json::Value> = metadata
        .iter()
        .map(|(k, v)| (k.clone(), serde_json::Value::String(v.clone())))
        .collect();
    header.insert("__metadata__".into(), serde_json::Value::Object(meta));
    let mut offset = 0usize;
    for (name, t) in tensors {
        let end = offset + t.data.len() * 4;
        header.insert(
            name.clone(),
            serde_json::json!({ "dtype": "F32", "shape": t.shape, "data_offsets": [offset, end] }),
        );
        offset = end;
    }
    // serde_json's Map is ordered (BTreeMap) without the preserve_order feature.
    let mut json = serde_json::to_vec(&serde_json::Value::Object(header)).expect("header");
    while json.len() % 8 != 0 {
        json.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + json.len() + offset);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    for t in tensors.values() {
        for v in &t.data {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

pub fn write_tensors(
    path: &Path,
    tensors: &TensorMap,
    metadata: &BTreeMap<String, String>,
) -> anyhow::Result<()> {
    let buffer = to_bytes(tensors, metadata);
    // Validate with the reference parser before anything reaches the disk.
    SafeTensors::deserialize(&buffer)
        .map_err(|e| anyhow!("{}: serialising: {e}", path.display()))?;
    crate::util::atomic_write(path, |tmp| {
        std::fs::write(tmp, &buffer).with_context(|| format!("{}: writing", path.display()))
    })
}

/// Reads every tensor (all must be f32) and the metadata.
pub fn read_tensors(path: &Path) -> anyhow::Result<(TensorMap, BTreeMap<String, String>)> {
    let bytes = std::fs::read(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| {
        anyhow!(
            "{}: not a valid safetensors file ({e}); truncated or corrupt?",
            path.display()
        )
    })?;
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| anyhow!("{}: unreadable header ({e})", path.display()))?;
    let metadata: BTreeMap<String, String> = header
        .metadata()
        .clone()
        .unwrap_or_default()
        .into_iter()
        .collect();
    let mut tensors = TensorMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            bail!(
                "{}: tensor '{name}' is {:?}, expected F32",
                path.display(),
                view.dtype()
            );
        }
        let data: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        tensors.insert(name, NamedTensor::new(view.shape().to_vec(), data));
    }
    Ok((tensors, metadata))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_bit_exact_and_truncation_is_an_error() {
        let dir = std::env::temp_dir().join(format!("deeplight-tf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.safetensors");
        let mut t = TensorMap::new();
        t.insert(
            "a".into(),
            NamedTensor::new(
                vec![2, 3],
                vec![1.0, -0.0, f32::MIN_POSITIVE, 3.5, 1e30, -7.25],
            ),
        );
        t.insert("b".into(), NamedTensor::new(vec![1], vec![0.1]));
        let mut m = BTreeMap::new();
        m.insert("effect".to_string(), "ao".to_string());
        write_tensors(&path, &t, &m).unwrap();
        let (t2, m2) = read_tensors(&path).unwrap();
        // Deterministic bytes.
        assert_eq!(std::fs::read(&path).unwrap(), to_bytes(&t, &m));
        assert_eq!(m2, m);
        for (k, v) in &t {
            let w = &t2[k];
            assert_eq!(v.shape, w.shape);
            assert!(v
                .data
                .iter()
                .zip(&w.data)
                .all(|(a, b)| a.to_bits() == b.to_bits()));
        }
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let err = read_tensors(&path).unwrap_err().to_string();
        assert!(err.contains("t.safetensors"), "{err}");
        std::fs::write(&path, b"garbage").unwrap();
        assert!(read_tensors(&path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
