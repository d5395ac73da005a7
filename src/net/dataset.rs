//! One baked object: points with their attributes and labels, as written by
//! the dataset baker and read by training and CPU inference. One safetensors
//! file per object (float32 tensors, string metadata); docs/training.md.

use super::model::Effect;
use crate::util::tensorfile::{read_tensors, write_tensors, NamedTensor, TensorMap};
use anyhow::{bail, Context as _};
use glam::Vec3;
use std::collections::BTreeMap;
use std::path::Path;

pub const DATASET_VERSION: &str = "1";

#[derive(Debug, Clone, PartialEq)]
pub struct ObjectRecord {
    pub effect: Effect,
    pub positions: Vec<Vec3>,
    /// Unit, outward.
    pub normals: Vec<Vec3>,
    /// Linear diffuse albedo.
    pub albedo: Vec<Vec3>,
    /// E_direct (W/m²) per point (zero for AO datasets).
    pub direct: Vec<Vec3>,
    /// sigma_a (rgb), sigma_s (rgb), ior per point (zero for AO/GI).
    pub medium: Vec<[f32; 7]>,
    /// 1 for object points, 0 for ground points.
    pub on_object: Vec<f32>,
    /// AO: [N][1]; GI: E_indirect [N][3]; SSS: SSS radiance [N][3].
    pub label: Vec<[f32; 3]>,
    /// 1 where a ray from the point escapes the scene, 0 where the point is
    /// hidden inside the geometry (interpenetrating parts, faces on the
    /// ground): no camera sees those, so training and the 3D MSE leave their
    /// labels out. A dataset without the tensor counts every point exposed.
    pub exposed: Vec<f32>,
    pub metadata: BTreeMap<String, String>,
}

fn vec3s(t: &NamedTensor) -> Vec<Vec3> {
    t.data.chunks_exact(3).map(Vec3::from_slice).collect()
}

impl ObjectRecord {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let n = self.len();
        let flat3 = |v: &[Vec3]| v.iter().flat_map(|p| p.to_array()).collect::<Vec<f32>>();
        let ch = self.effect.channels();
        let mut t = TensorMap::new();
        for (name, v) in [
            ("position", &self.positions),
            ("normal", &self.normals),
            ("albedo", &self.albedo),
            ("direct", &self.direct),
        ] {
            t.insert(name.into(), NamedTensor::new(vec![n, 3], flat3(v)));
        }
        t.insert(
            "medium".into(),
            NamedTensor::new(vec![n, 7], self.medium.iter().flatten().copied().collect()),
        );
        t.insert(
            "on_object".into(),
            NamedTensor::new(vec![n], self.on_object.clone()),
        );
        t.insert(
            "exposed".into(),
            NamedTensor::new(vec![n], self.exposed.clone()),
        );
        t.insert(
            "label".into(),
            NamedTensor::new(
                vec![n, ch],
                self.label.iter().flat_map(|l| l[..ch].to_vec()).collect(),
            ),
        );
        let mut meta = self.metadata.clone();
        meta.insert("effect".into(), self.effect.name().into());
        meta.insert("dataset_version".into(), DATASET_VERSION.into());
        write_tensors(path, &t, &meta)
    }

    /// Reads and validates: shapes, finite values, unit normals, AO in [0,1],
    /// non-negative GI/SSS labels.
    pub fn read(path: &Path) -> anyhow::Result<ObjectRecord> {
        let (t, metadata) = read_tensors(path)?;
        let p = path.display();
        let effect = match metadata.get("effect").map(String::as_str) {
            Some("ao") => Effect::Ao,
            Some("gi") => Effect::Gi,
            Some("sss") => Effect::Sss,
            other => bail!("{p}: metadata 'effect' is {other:?}, expected ao, gi or sss"),
        };
        if metadata.get("dataset_version").map(String::as_str) != Some(DATASET_VERSION) {
            bail!(
                "{p}: dataset version {:?}, this build reads {DATASET_VERSION}: re-bake",
                metadata.get("dataset_version")
            );
        }
        let get = |name: &str, cols: usize| -> anyhow::Result<&NamedTensor> {
            let x = t
                .get(name)
                .with_context(|| format!("{p}: tensor '{name}' missing"))?;
            let ok = if cols == 0 {
                x.shape.len() == 1
            } else {
                x.shape.len() == 2 && x.shape[1] == cols
            };
            if !ok {
                bail!(
                    "{p}: tensor '{name}' has shape {:?}, expected [N{}]",
                    x.shape,
                    if cols == 0 {
                        String::new()
                    } else {
                        format!(", {cols}")
                    }
                );
            }
            if let Some(bad) = x.data.iter().position(|v| !v.is_finite()) {
                bail!("{p}: tensor '{name}' has a non-finite value at element {bad}");
            }
            Ok(x)
        };
        let ch = effect.channels();
        let positions = vec3s(get("position", 3)?);
        let n = positions.len();
        let record = ObjectRecord {
            effect,
            normals: vec3s(get("normal", 3)?),
            albedo: vec3s(get("albedo", 3)?),
            direct: vec3s(get("direct", 3)?),
            medium: get("medium", 7)?
                .data
                .chunks_exact(7)
                .map(|c| c.try_into().unwrap())
                .collect(),
            on_object: get("on_object", 0)?.data.clone(),
            label: get("label", ch)?
                .data
                .chunks_exact(ch)
                .map(|c| {
                    let mut l = [0.0; 3];
                    l[..ch].copy_from_slice(c);
                    l
                })
                .collect(),
            exposed: match t.get("exposed") {
                Some(_) => get("exposed", 0)?.data.clone(),
                None => vec![1.0; n],
            },
            positions,
            metadata,
        };
        let lens = [
            record.normals.len(),
            record.albedo.len(),
            record.direct.len(),
            record.medium.len(),
            record.on_object.len(),
            record.label.len(),
            record.exposed.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            bail!("{p}: tensors disagree on the point count ({n} positions, others {lens:?})");
        }
        if n == 0 {
            bail!("{p}: no points");
        }
        if let Some(i) = record
            .normals
            .iter()
            .position(|v| (v.length() - 1.0).abs() > 1e-3)
        {
            bail!(
                "{p}: normal {i} has length {} (expected unit)",
                record.normals[i].length()
            );
        }
        if let Some(i) = record.exposed.iter().position(|&e| e != 0.0 && e != 1.0) {
            bail!("{p}: exposed {i} = {} (expected 0 or 1)", record.exposed[i]);
        }
        let bad_label = match effect {
            Effect::Ao => record
                .label
                .iter()
                .position(|l| !(0.0..=1.0).contains(&l[0])),
            _ => record.label.iter().position(|l| l.iter().any(|v| *v < 0.0)),
        };
        if let Some(i) = bad_label {
            bail!(
                "{p}: label {i} = {:?} is out of range for {}",
                record.label[i],
                effect.name()
            );
        }
        Ok(record)
    }
}
