//! The point sets of one frame's hierarchy on the GPU — set 0 the surface
//! samples, sets 1..=4 the levels L0..L3 — each with its point buffer, its
//! sample ids and a hash grid, plus the per-set counts (written on the GPU)
//! and their indirect dispatch sizes. The hierarchy pass fills these
//! buffers every frame; the network passes read them. [`GridLayout`] is the
//! grid's layout built on the CPU, the same bytes the GPU builds (tests
//! compare the two, and the network parity tests upload CPU-built levels).
//!
//! Every set is sized for the sample count (a level is a subset of the
//! samples): memory scales with the points, never with the scene's volume.

use super::point_layouts::CloudPoint;
use crate::core::NetConfig;
use crate::gpu::{Buffer, Context, GpuResult};
use crate::graph::{Access, PassIo};
use ash::vk;
use bytemuck::{Pod, Zeroable};
use glam::{IVec3, Vec3};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Point sets: the samples and L0..L3.
pub const POINT_SETS: usize = 5;
/// Workgroup size of every one-thread-per-point pass.
pub const POINT_GROUP: u32 = 64;

/// Mirrors `SetCounts` in shaders-glsl/common/points.glsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, PartialEq, Default)]
pub struct SetCounts {
    /// count[s / 4][s % 4]: points in set s.
    pub count: [[u32; 4]; 2],
    /// Per set: (ceil(count / POINT_GROUP), 1, 1, 0).
    pub dispatch: [[u32; 4]; 5],
    /// x: Poisson levels left unfinished after the round limit.
    pub status: [u32; 4],
}

impl SetCounts {
    pub fn set(&self, s: usize) -> u32 {
        self.count[s / 4][s % 4]
    }

    /// Counts with matching dispatch sizes (for CPU-built levels).
    pub fn from_counts(counts: [u32; POINT_SETS]) -> SetCounts {
        let mut c = SetCounts::default();
        for (s, &n) in counts.iter().enumerate() {
            c.count[s / 4][s % 4] = n;
            c.dispatch[s] = [n.div_ceil(POINT_GROUP), 1, 1, 0];
        }
        c
    }
}

/// Mirrors `GridParams` in shaders-glsl/common/points.glsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, PartialEq, Default)]
pub struct GridParams {
    pub cell_size: f32,
    /// 1 / cell_size (cells are floor(p * inv_cell), on both sides).
    pub inv_cell: f32,
    pub bucket_mask: u32,
    pub capacity: u32,
}

impl GridParams {
    pub fn new(cell_size: f32, capacity: u32) -> GridParams {
        GridParams {
            cell_size,
            inv_cell: 1.0 / cell_size,
            bucket_mask: bucket_count(capacity) - 1,
            capacity,
        }
    }
}

/// Buckets of a grid over at most `capacity` points: a power of two, at
/// least twice the capacity (few collisions), at least 64.
pub fn bucket_count(capacity: u32) -> u32 {
    (capacity.max(32) * 2).next_power_of_two()
}

pub fn grid_cell(p: Vec3, inv_cell: f32) -> IVec3 {
    (p * inv_cell).floor().as_ivec3()
}

/// The hash of hash_grid.glsl.
pub fn grid_bucket(c: IVec3, mask: u32) -> u32 {
    let (x, y, z) = (c.x as u32, c.y as u32, c.z as u32);
    (x.wrapping_mul(73856093) ^ y.wrapping_mul(19349663) ^ z.wrapping_mul(83492791)) & mask
}

/// Cell sizes of the grids over the five sets for Poisson radius `r0`:
/// each set's grid serves the searches that run over it (set 0: L0's
/// Poisson disk at r0 and the occlusion input; L0: L1's Poisson disk and the gather; L1..L3: their
/// convolutions and the next level's Poisson disk).
pub fn grid_cell_sizes(r0: f32, config: &NetConfig) -> [f32; POINT_SETS] {
    [
        // The occlusion input's per-sample sum searches set 0 within its
        // radius: cells of at least half of it keep that search to 5³
        // cells (fewer after culling) at any r0 (measured against a third
        // and the whole radius: docs/training.md).
        config.occlusion_radius.map_or(r0, |r| r0.max(r / 2.0)),
        config.gather_radius.max(config.level_radii[0]),
        config.conv_radii[1],
        config.conv_radii[3],
        config.level_radii[2],
    ]
}

/// The grid's buffers as bytes of u32: `starts` has buckets + 1 entries,
/// `entries` the point indices sorted by (bucket, index).
#[derive(Debug, Clone, PartialEq)]
pub struct GridLayout {
    pub params: GridParams,
    pub starts: Vec<u32>,
    pub entries: Vec<u32>,
}

impl GridLayout {
    pub fn build(positions: &[Vec3], cell_size: f32, capacity: u32) -> GridLayout {
        assert!(positions.len() <= capacity as usize);
        let params = GridParams::new(cell_size, capacity);
        let buckets = params.bucket_mask as usize + 1;
        let bucket_of: Vec<u32> = positions
            .iter()
            .map(|&p| grid_bucket(grid_cell(p, params.inv_cell), params.bucket_mask))
            .collect();
        let mut starts = vec![0u32; buckets + 1];
        for &b in &bucket_of {
            starts[b as usize + 1] += 1;
        }
        for b in 0..buckets {
            starts[b + 1] += starts[b];
        }
        let mut entries: Vec<u32> = (0..positions.len() as u32).collect();
        entries.sort_by_key(|&i| (bucket_of[i as usize], i));
        GridLayout {
            params,
            starts,
            entries,
        }
    }

    /// Indices of the points within `radius` of `q`, visited as the GLSL
    /// macro visits them (for tests of the layout itself).
    pub fn within(&self, positions: &[Vec3], q: Vec3, radius: f32) -> Vec<u32> {
        let inv = self.params.inv_cell;
        let lo = grid_cell(q - Vec3::splat(radius), inv);
        let hi = grid_cell(q + Vec3::splat(radius), inv);
        let mut out = Vec::new();
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let c = IVec3::new(x, y, z);
                    let b = grid_bucket(c, self.params.bucket_mask) as usize;
                    for &j in &self.entries[self.starts[b] as usize..self.starts[b + 1] as usize] {
                        let p = positions[j as usize];
                        if grid_cell(p, inv) == c && p.distance_squared(q) < radius * radius {
                            out.push(j);
                        }
                    }
                }
            }
        }
        out
    }
}

/// One point set on the GPU.
pub struct PointSetBuffers {
    /// CloudPoint[capacity].
    pub points: Buffer,
    /// uint[capacity]: the sample id (index into set 0) of every point.
    pub ids: Buffer,
    /// uint[buckets + 1].
    pub grid_starts: Buffer,
    /// uint[capacity].
    pub grid_entries: Buffer,
    /// Cell size of this frame's grid (set with the grid).
    pub grid: GridParams,
}

/// The five point sets and their counts.
pub struct PointLevels {
    pub sets: Vec<PointSetBuffers>,
    /// SetCounts; also an indirect-dispatch buffer (offset of set s:
    /// [`PointLevels::dispatch_offset`]).
    pub counts: Buffer,
    pub capacity: u32,
    ctx: Arc<Context>,
}

const STORAGE: vk::BufferUsageFlags = vk::BufferUsageFlags::STORAGE_BUFFER;

fn usage() -> vk::BufferUsageFlags {
    STORAGE | vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST
}

impl PointLevels {
    /// Device-local sets for `capacity` samples. `location`: GpuOnly for
    /// rendering, CpuToGpu when a test uploads CPU-built levels.
    pub fn new(
        ctx: &Arc<Context>,
        capacity: u32,
        location: MemoryLocation,
    ) -> GpuResult<PointLevels> {
        let capacity = capacity.max(1);
        let names = ["samples", "L0", "L1", "L2", "L3"];
        let mut sets = Vec::new();
        for name in names {
            let buf = |what: &str, bytes: u64| {
                Buffer::new(
                    ctx,
                    &format!("point set {name} {what}"),
                    bytes,
                    usage(),
                    location,
                )
            };
            sets.push(PointSetBuffers {
                points: buf(
                    "points",
                    capacity as u64 * std::mem::size_of::<CloudPoint>() as u64,
                )?,
                ids: buf("ids", capacity as u64 * 4)?,
                grid_starts: buf("grid starts", (bucket_count(capacity) as u64 + 1) * 4)?,
                grid_entries: buf("grid entries", capacity as u64 * 4)?,
                grid: GridParams::new(1.0, capacity),
            });
        }
        let counts = Buffer::new(
            ctx,
            "point set counts",
            std::mem::size_of::<SetCounts>() as u64,
            usage() | vk::BufferUsageFlags::INDIRECT_BUFFER,
            location,
        )?;
        Ok(PointLevels {
            sets,
            counts,
            capacity,
            ctx: ctx.clone(),
        })
    }

    /// Byte offset of set `s`'s indirect dispatch arguments in `counts`.
    pub fn dispatch_offset(s: usize) -> u64 {
        (std::mem::offset_of!(SetCounts, dispatch) + 16 * s) as u64
    }

    /// Uploads CPU-built sets (host-visible levels only): `sets[s]` are the
    /// points of set s and their sample ids; grids at `cell_sizes`.
    pub fn upload(
        &mut self,
        sets: &[(Vec<CloudPoint>, Vec<u32>)],
        cell_sizes: [f32; POINT_SETS],
    ) -> GpuResult<()> {
        assert_eq!(sets.len(), POINT_SETS);
        let mut counts = [0u32; POINT_SETS];
        for (s, (points, ids)) in sets.iter().enumerate() {
            assert_eq!(points.len(), ids.len());
            assert!(points.len() <= self.capacity as usize);
            let positions: Vec<Vec3> = points
                .iter()
                .map(|p| Vec3::from_slice(&p.position[..3]))
                .collect();
            let grid = GridLayout::build(&positions, cell_sizes[s], self.capacity);
            let set = &mut self.sets[s];
            set.points.write(0, points)?;
            set.ids.write(0, ids)?;
            set.grid_starts.write(0, &grid.starts)?;
            set.grid_entries.write(0, &grid.entries)?;
            set.grid = grid.params;
            counts[s] = points.len() as u32;
        }
        self.counts.write(0, &[SetCounts::from_counts(counts)])?;
        Ok(())
    }

    /// Declares every buffer of the sets and the counts with `access`.
    pub fn declare(&self, io: &mut PassIo, access: Access) {
        for set in &self.sets {
            for b in [&set.points, &set.ids, &set.grid_starts, &set.grid_entries] {
                io.buffer(b, access);
            }
        }
        io.buffer(&self.counts, access);
    }

    /// Declares a read of the levels by a compute pass dispatched from
    /// their counts.
    pub fn declare_read(&self, io: &mut PassIo) {
        self.declare(io, Access::ComputeRead);
        io.buffer(&self.counts, Access::Indirect);
    }

    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }
}

/// The first `count` u32 sample ids of a read-back `ids` buffer.
pub fn ids_of(bytes: &[u8], count: usize) -> Vec<u32> {
    bytes
        .chunks_exact(4)
        .take(count)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// The layouts mirrored in points.glsl (for tests/gpu_layouts.rs).
pub fn level_layouts() -> Vec<(&'static str, super::point_layouts::Layout)> {
    vec![
        (
            "SetCounts",
            crate::gpu_layout!(SetCounts {
                count: [[u32; 4]; 2],
                dispatch: [[u32; 4]; 5],
                status: [u32; 4]
            }),
        ),
        (
            "GridParams",
            crate::gpu_layout!(GridParams {
                cell_size: f32,
                inv_cell: f32,
                bucket_mask: u32,
                capacity: u32
            }),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Pcg32;

    #[test]
    fn grid_layout_finds_exactly_the_brute_force_neighbours() {
        let mut r = Pcg32::new(5, 5);
        let pts: Vec<Vec3> = (0..3000)
            .map(|_| Vec3::new(r.next_f32() - 0.5, r.next_f32() * 0.2, r.next_f32() - 0.5))
            .collect();
        // A tiny capacity forces collisions: the cell check must still hold.
        for (cell, radius) in [(0.05, 0.05), (0.05, 0.12), (0.2, 0.03)] {
            let grid = GridLayout::build(&pts, cell, 3000);
            assert_eq!(grid.starts.last().copied(), Some(3000));
            for q in pts.iter().step_by(97) {
                let mut got = grid.within(&pts, *q, radius);
                got.sort_unstable();
                let want: Vec<u32> = (0..pts.len() as u32)
                    .filter(|&j| pts[j as usize].distance_squared(*q) < radius * radius)
                    .collect();
                assert_eq!(got, want);
            }
        }
    }

    #[test]
    fn buckets_scale_with_capacity() {
        assert_eq!(bucket_count(1), 64);
        assert_eq!(bucket_count(1000), 2048);
        assert!(bucket_count(100_000) < 300_000);
    }
}
