//! From an object's points to network inputs: the L0 / query split, the
//! per-channel attribute rows and the normalisation.
//!
//! Light transport is linear in the light, so GI and SSS inputs and labels
//! are divided by one per-object scale — the mean direct irradiance
//! (luminance) over the object's points — and predictions are multiplied
//! back. The network then sees light levels of order 1 whatever the
//! light's intensity. Medium coefficients enter as ln(1 + sigma) and ior - 1.

use super::dataset::ObjectRecord;
use super::model::{Effect, NetConfig, NetGeometry};
use super::pairs::Pairs;
use crate::points::occlusion::{sample_area, OcclusionField};
use crate::points::poisson_disk;
use crate::util::luminance;
use candle_core::{DType, Device, Result, Tensor};
use glam::{Quat, Vec3};

/// The light scale predictions are multiplied by: the mean direct luminance
/// over the points, or 0 when no light reaches them (as `point_scale.comp`):
/// no direct light means no GI / SSS, whatever the network's response to
/// all-zero light inputs (its biases).
pub fn light_scale(direct: &[Vec3]) -> f32 {
    let mean = direct.iter().map(|v| luminance(*v)).sum::<f32>() / direct.len().max(1) as f32;
    if mean.is_finite() && mean > 1e-12 {
        mean
    } else {
        0.0
    }
}

/// What light inputs and labels are divided by: the light scale, or 1 when
/// it is 0 (the inputs are then all zero and stay finite).
pub fn light_divisor(scale: f32) -> f32 {
    if scale > 0.0 {
        scale
    } else {
        1.0
    }
}

/// Attribute rows for point `i`, channel `c` (see the module docs).
fn point_row(
    rec: &ObjectRecord,
    i: usize,
    c: usize,
    normal: Vec3,
    divisor: f32,
    out: &mut Vec<f32>,
) {
    out.extend_from_slice(&normal.to_array());
    if rec.effect != Effect::Ao {
        out.push(rec.direct[i][c] / divisor);
        out.push(rec.albedo[i][c]);
    }
    if rec.effect == Effect::Sss {
        medium_row(rec, i, c, out);
    }
}

fn medium_row(rec: &ObjectRecord, i: usize, c: usize, out: &mut Vec<f32>) {
    let m = rec.medium[i];
    out.push((1.0 + m[c].max(0.0)).ln());
    out.push((1.0 + m[3 + c].max(0.0)).ln());
    out.push(m[6] - 1.0);
}

fn query_row(
    rec: &ObjectRecord,
    i: usize,
    c: usize,
    normal: Vec3,
    occlusion: &[f32],
    out: &mut Vec<f32>,
) {
    out.extend_from_slice(&normal.to_array());
    if rec.effect == Effect::Sss {
        medium_row(rec, i, c, out);
    }
    out.extend_from_slice(occlusion);
}

/// The area each of `rec`'s samples stands for (the bake's samples are
/// area-uniform over the object and the ground patch): the patch's area,
/// side min(ground size, `ground_patch`), over the ground samples.
pub fn record_sample_area(rec: &ObjectRecord, ground_patch: f32) -> Result<f32> {
    let ground = rec.on_object.iter().filter(|&&o| o < 0.5).count();
    let size = rec
        .metadata
        .get("ground_size")
        .and_then(|v| v.parse::<f32>().ok())
        .filter(|v| v.is_finite() && *v > 0.0);
    let Some(size) = size else {
        candle_core::bail!(
            "object {:?}: no ground_size in its metadata, so no sample area for the occlusion input: re-bake the dataset",
            rec.metadata.get("name").map_or("?", String::as_str)
        );
    };
    let side = size.min(ground_patch) as f64;
    match sample_area(side * side, ground) {
        Some(a) => Ok(a),
        None => candle_core::bail!(
            "object {:?}: no ground samples, so no sample area for the occlusion input",
            rec.metadata.get("name").map_or("?", String::as_str)
        ),
    }
}

/// The occlusion attributes (`points::occlusion`: the sum, then with
/// `occlusion_horizon` the horizon) at each of `queries`, query-major.
fn query_occlusion(
    config: &NetConfig,
    rec: &ObjectRecord,
    queries: &[u32],
    radius: f32,
) -> Result<Vec<f32>> {
    let area = record_sample_area(rec, config.ground_patch)?;
    let ground: Vec<bool> = rec.on_object.iter().map(|&o| o < 0.5).collect();
    let field = OcclusionField::new(&rec.positions, &rec.normals, ground.clone(), radius, area);
    let m = config.occlusion_inputs();
    let mut out = Vec::with_capacity(queries.len() * m);
    for &i in queries {
        let i = i as usize;
        out.extend_from_slice(
            &field.attributes(
                rec.positions[i],
                rec.normals[i],
                ground[i],
                config.occlusion_horizon,
            )[..m],
        );
    }
    Ok(out)
}

/// The rotation-independent part of a prepared forward pass: the L0 /
/// query split, the hierarchy and every pair list of one (object, r0).
/// Distances, the Poisson-disk choice and the densities do not change
/// under a rotation about +Y, so one geometry serves every rotation of the
/// training augmentation ([`PreparedGeometry::rotated`]).
pub struct PreparedGeometry {
    pub geometry: NetGeometry,
    /// Normalised labels [channels * Nq, 1] (channel-major).
    pub target: Tensor,
    /// Per target row 1 (an exposed point) or 0 (hidden inside the
    /// geometry: a query, so batch statistics see it as the renderer's do,
    /// but not a target); the loss is the weighted mean.
    pub weight: Tensor,
    pub l0: Vec<u32>,
    pub queries: Vec<u32>,
    /// The occlusion attributes per query (`NetConfig::occlusion_inputs`
    /// of them, query-major; empty without): rotation-invariant, so
    /// computed once.
    pub occlusion: Vec<f32>,
    pub occlusion_inputs: usize,
    /// The light scale (1 for AO); outputs times it are in the label's units.
    pub scale: f32,
    pub r0: f32,
}

/// One prepared forward pass over an object.
pub struct Prepared {
    pub geometry: NetGeometry,
    pub x0: Tensor,
    pub q: Tensor,
    /// Normalised labels [channels * Nq, 1] (channel-major).
    pub target: Tensor,
    /// As [`PreparedGeometry::weight`].
    pub weight: Tensor,
    pub l0: Vec<u32>,
    pub queries: Vec<u32>,
    /// The light scale (1 for AO); outputs times it are in the label's units.
    pub scale: f32,
}

/// Splits `rec` into L0 (Poisson disk at r0 over all points) and queries
/// (the others, at most `max_queries`, every k-th), rotated by `rotation`
/// (radians about +Y, positions and normals together).
pub fn prepare(
    config: &NetConfig,
    rec: &ObjectRecord,
    r0: f32,
    max_queries: usize,
    rotation: f32,
    dtype: DType,
) -> Result<Prepared> {
    prepare_geometry(config, rec, r0, max_queries, dtype)?.rotated(rec, rotation, dtype)
}

/// The geometry of [`prepare`], unrotated.
pub fn prepare_geometry(
    config: &NetConfig,
    rec: &ObjectRecord,
    r0: f32,
    max_queries: usize,
    dtype: DType,
) -> Result<PreparedGeometry> {
    let positions = &rec.positions;
    let normals = &rec.normals;
    let ids: Vec<u32> = (0..rec.len() as u32).collect();
    let l0 = poisson_disk(positions, &ids, r0);
    let mut in_l0 = vec![false; rec.len()];
    for &i in &l0 {
        in_l0[i as usize] = true;
    }
    let rest: Vec<u32> = (0..rec.len() as u32)
        .filter(|&i| !in_l0[i as usize])
        .collect();
    let stride = rest.len().div_ceil(max_queries.max(1)).max(1);
    let queries: Vec<u32> = rest.into_iter().step_by(stride).collect();
    let scale = if rec.effect == Effect::Ao {
        1.0
    } else {
        light_scale(&rec.direct)
    };
    let divisor = light_divisor(scale);

    let sub = |idx: &[u32], v: &[Vec3]| idx.iter().map(|&i| v[i as usize]).collect::<Vec<Vec3>>();
    let l0_pos = sub(&l0, positions);
    let l0_nrm = sub(&l0, normals);
    let q_pos = sub(&queries, positions);
    let q_nrm = sub(&queries, normals);
    // The hierarchy's L0 is the whole prepared L0 (Poisson at r0 of a
    // Poisson set at r0 is itself), in the same order.
    let levels = NetGeometry::levels_on_l0(config, &l0_pos, &l0, r0);
    let geometry =
        NetGeometry::from_hierarchy(config, &levels, &l0_pos, &l0_nrm, r0, &q_pos, &q_nrm, dtype)?;
    let occlusion = match config.occlusion_radius {
        Some(radius) => query_occlusion(config, rec, &queries, radius)?,
        None => Vec::new(),
    };
    let channels = rec.effect.channels();
    let mut target = Vec::with_capacity(channels * queries.len());
    let mut weight = Vec::with_capacity(channels * queries.len());
    for c in 0..channels {
        for &i in &queries {
            target.push(rec.label[i as usize][c] / divisor);
            weight.push(rec.exposed[i as usize]);
        }
    }
    let rows = (channels * queries.len(), 1);
    Ok(PreparedGeometry {
        target: Tensor::from_vec(target, rows, &Device::Cpu)?.to_dtype(dtype)?,
        weight: Tensor::from_vec(weight, rows, &Device::Cpu)?.to_dtype(dtype)?,
        geometry,
        l0,
        queries,
        occlusion,
        occlusion_inputs: config.occlusion_inputs(),
        scale,
        r0,
    })
}

impl PreparedGeometry {
    /// The forward pass's inputs with the object rotated by `rotation`
    /// (radians about +Y): the normals in the attribute rows and, through
    /// the pairs, the offsets the kernels see.
    pub fn rotated(&self, rec: &ObjectRecord, rotation: f32, dtype: DType) -> Result<Prepared> {
        let q_rot = Quat::from_rotation_y(rotation);
        let (s, c) = rotation.sin_cos();
        let turn = |p: &Pairs| {
            let mut p = p.clone();
            p.rotation = [c, s];
            p
        };
        let mut geometry = self.geometry.clone_shallow();
        geometry.convs = geometry.convs.iter().map(turn).collect();
        geometry.gather = turn(&geometry.gather);
        let divisor = light_divisor(self.scale);
        let channels = rec.effect.channels();
        let mut x0 = Vec::new();
        let mut q = Vec::new();
        for ch in 0..channels {
            for &i in &self.l0 {
                let n = q_rot * rec.normals[i as usize];
                point_row(rec, i as usize, ch, n, divisor, &mut x0);
            }
            for (k, &i) in self.queries.iter().enumerate() {
                let n = q_rot * rec.normals[i as usize];
                let m = self.occlusion_inputs;
                query_row(
                    rec,
                    i as usize,
                    ch,
                    n,
                    &self.occlusion[k * m..(k + 1) * m],
                    &mut q,
                );
            }
        }
        let dev = Device::Cpu;
        let fin = rec.effect.point_inputs();
        let fq = rec.effect.query_inputs() + self.occlusion_inputs;
        Ok(Prepared {
            x0: Tensor::from_vec(x0, (channels * self.l0.len(), fin), &dev)?.to_dtype(dtype)?,
            q: Tensor::from_vec(q, (channels * self.queries.len(), fq), &dev)?.to_dtype(dtype)?,
            target: self.target.clone(),
            weight: self.weight.clone(),
            geometry,
            l0: self.l0.clone(),
            queries: self.queries.clone(),
            scale: self.scale,
        })
    }

    /// Bytes the geometry holds (the trainer's cache budget counts them).
    pub fn bytes(&self) -> usize {
        self.geometry.bytes()
            + 4 * (self.l0.len()
                + self.queries.len()
                + self.occlusion.len()
                + 2 * self.target.elem_count())
    }
}
