//! Reading a baked dataset back: its effect and the objects of a split.

use super::baker::Manifest;
use crate::core::Effect;
use crate::net::ObjectRecord;
use anyhow::bail;
use std::path::Path;

pub fn load_split(data: &Path, m: &Manifest, split: &str) -> anyhow::Result<Vec<ObjectRecord>> {
    m.files(data, split)
        .iter()
        .map(|f| read_object(data, f))
        .collect()
}

/// Reads one object file of a dataset; a file the manifest lists but that is
/// not there gets its own message (an interrupted copy, a hand-edited manifest).
pub fn read_object(data: &Path, file: &Path) -> anyhow::Result<ObjectRecord> {
    if !file.is_file() {
        bail!(
            "{}: listed in the manifest of {} but missing: re-bake the dataset (or copy it again)",
            file.display(),
            data.display()
        );
    }
    ObjectRecord::read(file)
}

pub fn effect_of(m: &Manifest, data: &Path) -> anyhow::Result<Effect> {
    Ok(match m.effect.as_str() {
        "ao" => Effect::Ao,
        "gi" => Effect::Gi,
        "sss" => Effect::Sss,
        other => bail!(
            "{}: unknown effect {other:?} in the manifest",
            data.display()
        ),
    })
}

/// The manifest of the dataset at `data`, which must be of `effect` (the
/// training commands' `--data` and `--effect`).
pub fn read_manifest_of(data: &Path, effect: Effect) -> anyhow::Result<Manifest> {
    let m = Manifest::read(data)?;
    if effect_of(&m, data)? != effect {
        bail!(
            "{}: a {} dataset, but --effect {} was given",
            data.display(),
            m.effect,
            effect.name()
        );
    }
    Ok(m)
}
