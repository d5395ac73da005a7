//! Builds the frame's point hierarchy on the GPU: set 0 = the surface
//! samples, sets 1..=4 = the Poisson-disk levels L0..L3, each with its hash
//! grid, into a [`PointLevels`] — bit-identical to the CPU reference
//! (`PointHierarchy::build` and `GridLayout::build`). Counts exist only on
//! the GPU: per-point work is dispatched indirectly from `SetCounts`, and the
//! Poisson rounds from an argument array that a round arms for the next one
//! only while some point is undecided. docs/gpu-hierarchy.md describes the
//! stages, buffers and dispatches.

use super::point_layouts::CloudPoint;
use super::point_levels::{
    bucket_count, grid_cell_sizes, GridParams, PointLevels, SetCounts, POINT_GROUP, POINT_SETS,
};
use crate::core::NetConfig;
use crate::gpu::{
    memory_barrier, Buffer, ComputePipeline, Context, DescriptorSets, DescriptorWriter, GpuError,
    GpuResult,
};
use crate::graph::{Access, Items, Pass, PassIo, Scopes};
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Rounds of each level's Poisson disk recorded per frame. A level still
/// undecided after them keeps only the points accepted so far and counts in
/// `SetCounts::status[0]` (mirrors hierarchy_pass.glsl).
pub const MAX_POISSON_ROUNDS: u32 = 32;
/// Elements per thread and per workgroup of the scans.
pub const SCAN_ITEMS: u32 = 16;
pub const SCAN_BLOCK: u32 = POINT_GROUP * SCAN_ITEMS;
/// First round slot in the args buffer (after one scan dispatch per set).
pub const ROUND_ARGS_BASE: u32 = POINT_SETS as u32;
/// Poisson levels (L0..L3), each built from the set before it.
pub const POISSON_LEVELS: usize = POINT_SETS - 1;

const SCAN_GRID: u32 = 0;
const SCAN_COMPACT: u32 = 1;
const BINDINGS: u32 = 18;

/// Index (uvec4 units) in the args buffer of the dispatch arguments of
/// round `round` (1..MAX_POISSON_ROUNDS) of Poisson level `level` (round 0
/// dispatches from `SetCounts`; slot MAX_POISSON_ROUNDS is armed by the last
/// round like any other, and never dispatched).
pub fn round_slot(level: usize, round: u32) -> usize {
    ROUND_ARGS_BASE as usize + level * (MAX_POISSON_ROUNDS as usize + 1) + round as usize
}

/// Index of level `level`'s statistics of round `round`: x = the points
/// accepted in that round; x of round MAX_POISSON_ROUNDS = 1 when the level
/// was left unfinished.
pub fn stat_slot(level: usize, round: u32) -> usize {
    round_slot(POISSON_LEVELS + level, round)
}

fn args_len() -> usize {
    stat_slot(POISSON_LEVELS, 0)
}

/// Rounds each Poisson level took (those that accepted a point: exactly the
/// rounds of `poisson_disk_rounds`), read from a copy of
/// [`PointHierarchyPass::args`] after a build; `None` when the level was
/// still undecided after [`MAX_POISSON_ROUNDS`].
pub fn poisson_rounds(args: &[u8]) -> [Option<u32>; POISSON_LEVELS] {
    let args: &[[u32; 4]] = bytemuck::cast_slice(&args[..args_len() * 16]);
    std::array::from_fn(|l| {
        if args[stat_slot(l, MAX_POISSON_ROUNDS)][0] != 0 {
            return None;
        }
        Some(
            (0..MAX_POISSON_ROUNDS)
                .filter(|&r| args[stat_slot(l, r)][0] != 0)
                .count() as u32,
        )
    })
}

crate::gpu_struct! {
    /// Push constants of every shader of the pass (hierarchy_pass.glsl).
    #[derive(Default)]
    struct Constants {
        grid: GridParams,
        radius: f32,
        set_index: u32,
        round_index: u32,
        scan_n: u32,
        scan_mode: u32,
        pad: [u32; 3],
    }
}

struct Pipelines {
    ids: ComputePipeline,
    grid_count: ComputePipeline,
    grid_scatter: ComputePipeline,
    grid_sort: ComputePipeline,
    scan_reduce: ComputePipeline,
    scan_top: ComputePipeline,
    scan_apply: ComputePipeline,
    poisson_init: ComputePipeline,
    poisson_accept: ComputePipeline,
    poisson_reject: ComputePipeline,
    poisson_finish: ComputePipeline,
    compact_scatter: ComputePipeline,
    refresh: ComputePipeline,
}

pub struct PointHierarchyPass {
    levels: PointLevels,
    pipelines: Pipelines,
    _sets: DescriptorSets,
    /// Per set s: scans run over set s's grid starts.
    grid_sets: Vec<vk::DescriptorSet>,
    /// Per level l (input set l, output set l + 1): scans run over `accepted`.
    poisson_sets: Vec<vk::DescriptorSet>,
    /// Per level l (input set 0, output set l + 1): the refresh by ids.
    refresh_sets: Vec<vk::DescriptorSet>,
    /// uvec4[args_len()]: scan dispatch per set, the round slots, the stat slots.
    args: Buffer,
    _accepted: Buffer,
    _poisson_state: [Buffer; 3],
    _sorted: [Buffer; 2],
    _grid_slots: Buffer,
    _grid_temp: Buffer,
    _block_sums: Buffer,
    ctx: Arc<Context>,
}

fn supports_subgroup_ops(ctx: &Context) -> bool {
    let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
    let mut props = vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup);
    unsafe {
        ctx.instance
            .get_physical_device_properties2(ctx.physical_device, &mut props)
    };
    subgroup.supported_operations.contains(
        vk::SubgroupFeatureFlags::BASIC
            | vk::SubgroupFeatureFlags::VOTE
            | vk::SubgroupFeatureFlags::BALLOT,
    ) && subgroup
        .supported_stages
        .contains(vk::ShaderStageFlags::COMPUTE)
}

impl PointHierarchyPass {
    pub const NAME: &'static str = "point hierarchy";
    /// The selection of L0..L3 on the rest pose (frames where r0 changed).
    pub const SELECT_NAME: &'static str = "point selection";

    /// Levels and scratch for up to `capacity` samples.
    pub fn create(ctx: &Arc<Context>, capacity: u32) -> GpuResult<PointHierarchyPass> {
        let capacity = capacity.max(1);
        let point_bytes = capacity as u64 * std::mem::size_of::<CloudPoint>() as u64;
        if capacity.div_ceil(POINT_GROUP) > 65535
            || point_bytes > ctx.capabilities.max_storage_buffer_range as u64
        {
            return Err(GpuError::Other(format!(
                "{}: {capacity} points exceed one dispatch (65535 groups of {POINT_GROUP}) or one \
                 storage buffer ({} bytes)",
                Self::NAME,
                ctx.capabilities.max_storage_buffer_range
            )));
        }
        if !supports_subgroup_ops(ctx) {
            return Err(GpuError::NoDevice(format!(
                "{} needs subgroup vote and ballot operations in compute shaders",
                Self::NAME
            )));
        }
        let levels = PointLevels::new(ctx, capacity, MemoryLocation::GpuOnly)?;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let scratch = |name: &str, bytes: u64, usage: vk::BufferUsageFlags| {
            Buffer::new(
                ctx,
                &format!("{} {name}", Self::NAME),
                bytes,
                usage,
                MemoryLocation::GpuOnly,
            )
        };
        let args = scratch(
            "args",
            args_len() as u64 * 16,
            storage
                | vk::BufferUsageFlags::INDIRECT_BUFFER
                | vk::BufferUsageFlags::TRANSFER_DST
                | vk::BufferUsageFlags::TRANSFER_SRC,
        )?;
        let accepted = scratch("accepted", (capacity as u64 + 1) * 4, storage)?;
        let rejected_e = scratch("rejected by entry", capacity as u64 * 4, storage)?;
        let accepted_e = scratch("accepted by entry", capacity as u64 * 4, storage)?;
        let sorted_pos = scratch("positions by entry", capacity as u64 * 16, storage)?;
        let sorted_rank = scratch("ranks by entry", capacity as u64 * 4, storage)?;
        let blocker_e = scratch("blockers by entry", capacity as u64 * 4, storage)?;
        let grid_slots = scratch("grid slots", capacity as u64 * 8, storage)?;
        let grid_temp = scratch("grid temp", capacity as u64 * 4, storage)?;
        let max_scan = bucket_count(capacity).max(capacity);
        let block_sums = scratch(
            "block sums",
            max_scan.div_ceil(SCAN_BLOCK) as u64 * 4,
            storage,
        )?;

        let s = vk::DescriptorType::STORAGE_BUFFER;
        let c = vk::ShaderStageFlags::COMPUTE;
        let bindings: Vec<_> = (0..BINDINGS).map(|b| (b, s, c)).collect();
        let sets = DescriptorSets::new(
            ctx,
            Self::NAME,
            &bindings,
            (POINT_SETS + 2 * POISSON_LEVELS) as u32,
        )?;
        let write_io =
            |set: usize, out_set: usize, scan_data: &Buffer| -> GpuResult<vk::DescriptorSet> {
                let d = sets.allocate()?;
                let input = &levels.sets[set];
                let output = &levels.sets[out_set];
                DescriptorWriter::default()
                    .buffer(0, s, &levels.counts)
                    .buffer(1, s, &args)
                    .buffer(2, s, &input.points)
                    .buffer(3, s, &input.ids)
                    .buffer(4, s, &input.grid_starts)
                    .buffer(5, s, &input.grid_entries)
                    .buffer(6, s, &output.points)
                    .buffer(7, s, &output.ids)
                    .buffer(8, s, &accepted)
                    .buffer(9, s, &rejected_e)
                    .buffer(10, s, &grid_slots)
                    .buffer(11, s, &grid_temp)
                    .buffer(12, s, &block_sums)
                    .buffer(13, s, scan_data)
                    .buffer(14, s, &accepted_e)
                    .buffer(15, s, &sorted_pos)
                    .buffer(16, s, &sorted_rank)
                    .buffer(17, s, &blocker_e)
                    .write(ctx, d);
                Ok(d)
            };
        // The last set has no output: bind set 0's (never accessed).
        let write =
            |set: usize, scan_data: &Buffer| write_io(set, (set + 1) % POINT_SETS, scan_data);
        let grid_sets = (0..POINT_SETS)
            .map(|set| write(set, &levels.sets[set].grid_starts))
            .collect::<GpuResult<Vec<_>>>()?;
        let poisson_sets = (0..POISSON_LEVELS)
            .map(|set| write(set, &accepted))
            .collect::<GpuResult<Vec<_>>>()?;
        let refresh_sets = (0..POISSON_LEVELS)
            .map(|l| write_io(0, l + 1, &accepted))
            .collect::<GpuResult<Vec<_>>>()?;

        let push = std::mem::size_of::<Constants>() as u32;
        let pipeline = |name: &str, spirv: &[u8]| {
            ComputePipeline::new(
                ctx,
                &format!("{} {name}", Self::NAME),
                spirv,
                &[sets.layout],
                push,
            )
        };
        let pipelines = Pipelines {
            ids: pipeline("ids", shaders::HIERARCHY_IDS_COMP)?,
            grid_count: pipeline("grid count", shaders::GRID_COUNT_COMP)?,
            grid_scatter: pipeline("grid scatter", shaders::GRID_SCATTER_COMP)?,
            grid_sort: pipeline("grid sort", shaders::GRID_SORT_COMP)?,
            scan_reduce: pipeline("scan reduce", shaders::HIERARCHY_SCAN_REDUCE_COMP)?,
            scan_top: pipeline("scan top", shaders::HIERARCHY_SCAN_TOP_COMP)?,
            scan_apply: pipeline("scan apply", shaders::HIERARCHY_SCAN_APPLY_COMP)?,
            poisson_init: pipeline("poisson init", shaders::POISSON_INIT_COMP)?,
            poisson_accept: pipeline("poisson accept", shaders::POISSON_ACCEPT_COMP)?,
            poisson_reject: pipeline("poisson reject", shaders::POISSON_REJECT_COMP)?,
            poisson_finish: pipeline("poisson finish", shaders::POISSON_FINISH_COMP)?,
            compact_scatter: pipeline("compact scatter", shaders::COMPACT_SCATTER_COMP)?,
            refresh: pipeline("refresh", shaders::LEVEL_REFRESH_COMP)?,
        };
        Ok(PointHierarchyPass {
            levels,
            pipelines,
            _sets: sets,
            grid_sets,
            poisson_sets,
            refresh_sets,
            args,
            _accepted: accepted,
            _poisson_state: [rejected_e, accepted_e, blocker_e],
            _sorted: [sorted_pos, sorted_rank],
            _grid_slots: grid_slots,
            _grid_temp: grid_temp,
            _block_sums: block_sums,
            ctx: ctx.clone(),
        })
    }

    pub fn levels(&self) -> &PointLevels {
        &self.levels
    }

    /// The pass's dispatch arguments (layout: [`round_slot`]); after a build,
    /// a copy of it gives the rounds each level took ([`poisson_rounds`]).
    pub fn args(&self) -> &Buffer {
        &self.args
    }

    /// Records the build of all five sets from `samples` (CloudPoint[sample_count],
    /// storage buffer with TRANSFER_SRC usage) at L0 radius `r0`.
    fn cmd_build(
        &mut self,
        cmd: vk::CommandBuffer,
        samples: &Buffer,
        sample_count: u32,
        r0: f32,
        config: &NetConfig,
    ) {
        let capacity = self.levels.capacity;
        assert!(
            sample_count <= capacity,
            "{sample_count} samples exceed the capacity {capacity}"
        );
        assert!(samples.size >= sample_count as u64 * std::mem::size_of::<CloudPoint>() as u64);
        assert!(r0 > 0.0 && r0.is_finite(), "r0 = {r0}");
        let cells = grid_cell_sizes(r0, config);
        let radii = [
            r0,
            config.level_radii[0],
            config.level_radii[1],
            config.level_radii[2],
        ];
        for (set, &cell) in self.levels.sets.iter_mut().zip(&cells) {
            set.grid = GridParams::new(cell, capacity);
        }
        let d = &self.ctx.device;
        let counts = SetCounts::from_counts([sample_count, 0, 0, 0, 0]);
        let mut args = vec![[0u32, 1, 1, 0]; args_len()];
        args[0] = [sample_count.div_ceil(SCAN_BLOCK), 1, 1, 0];
        unsafe {
            d.cmd_update_buffer(
                cmd,
                self.levels.counts.buffer,
                0,
                bytemuck::bytes_of(&counts),
            );
            d.cmd_update_buffer(cmd, self.args.buffer, 0, bytemuck::cast_slice(&args));
        }
        self.cmd_load_samples(cmd, samples, sample_count);

        self.pipelines.ids.dispatch(
            cmd,
            self.grid_sets[0],
            &Constants::default(),
            [sample_count.div_ceil(POINT_GROUP), 1, 1],
        );
        for s in 0..POINT_SETS {
            self.cmd_grid(cmd, s);
            if let Some(&radius) = radii.get(s) {
                self.cmd_poisson(cmd, s, radius);
            }
        }
    }

    /// Records this frame's hierarchy for the selection of the last
    /// [`Self::cmd_build`]: set 0 = this frame's `samples` (the same sample
    /// set the selection ran on, moved), each level keeps its sample ids and
    /// takes their positions and normals from set 0, and every set's hash
    /// grid is rebuilt from the moved points. No Poisson rounds: the levels'
    /// membership and counts stay fixed while the object deforms.
    fn cmd_refresh(&mut self, cmd: vk::CommandBuffer, samples: &Buffer, sample_count: u32) {
        assert!(sample_count <= self.levels.capacity);
        assert!(samples.size >= sample_count as u64 * std::mem::size_of::<CloudPoint>() as u64);
        self.cmd_load_samples(cmd, samples, sample_count);
        for l in 0..POISSON_LEVELS {
            let c = Constants {
                set_index: l as u32,
                ..Default::default()
            };
            self.pipelines.refresh.dispatch_indirect(
                cmd,
                self.refresh_sets[l],
                &c,
                &self.levels.counts,
                PointLevels::dispatch_offset(l + 1),
            );
        }
        self.barrier(cmd);
        for s in 0..POINT_SETS {
            self.cmd_grid(cmd, s);
        }
    }

    /// Set 0 := `samples`, every grid emptied; then the transfers visible
    /// to compute shaders and indirect reads.
    fn cmd_load_samples(&self, cmd: vk::CommandBuffer, samples: &Buffer, sample_count: u32) {
        let d = &self.ctx.device;
        unsafe {
            if sample_count > 0 {
                d.cmd_copy_buffer(
                    cmd,
                    samples.buffer,
                    self.levels.sets[0].points.buffer,
                    &[vk::BufferCopy {
                        src_offset: 0,
                        dst_offset: 0,
                        size: sample_count as u64 * std::mem::size_of::<CloudPoint>() as u64,
                    }],
                );
            }
            for set in &self.levels.sets {
                d.cmd_fill_buffer(cmd, set.grid_starts.buffer, 0, vk::WHOLE_SIZE, 0);
            }
        }
        memory_barrier(
            d,
            cmd,
            vk::PipelineStageFlags2::TRANSFER,
            vk::AccessFlags2::TRANSFER_WRITE,
            vk::PipelineStageFlags2::COMPUTE_SHADER | vk::PipelineStageFlags2::DRAW_INDIRECT,
            vk::AccessFlags2::SHADER_STORAGE_READ
                | vk::AccessFlags2::SHADER_STORAGE_WRITE
                | vk::AccessFlags2::INDIRECT_COMMAND_READ,
        );
    }

    /// Compute writes before the next dispatch's reads, writes and indirect
    /// arguments.
    fn barrier(&self, cmd: vk::CommandBuffer) {
        memory_barrier(
            &self.ctx.device,
            cmd,
            vk::PipelineStageFlags2::COMPUTE_SHADER,
            vk::AccessFlags2::SHADER_STORAGE_WRITE,
            vk::PipelineStageFlags2::COMPUTE_SHADER | vk::PipelineStageFlags2::DRAW_INDIRECT,
            vk::AccessFlags2::SHADER_STORAGE_READ
                | vk::AccessFlags2::SHADER_STORAGE_WRITE
                | vk::AccessFlags2::INDIRECT_COMMAND_READ,
        );
    }

    fn per_point(
        &self,
        cmd: vk::CommandBuffer,
        p: &ComputePipeline,
        ds: vk::DescriptorSet,
        c: &Constants,
    ) {
        p.dispatch_indirect(
            cmd,
            ds,
            c,
            &self.levels.counts,
            PointLevels::dispatch_offset(c.set_index as usize),
        );
    }

    /// Exclusive scan of the descriptor set's scan_data: over `c.scan_n`
    /// elements (SCAN_GRID, direct dispatch) or over the count of set
    /// `c.set_index` (SCAN_COMPACT, dispatched from the set's scan args).
    fn cmd_scan(&self, cmd: vk::CommandBuffer, ds: vk::DescriptorSet, c: &Constants) {
        let p = &self.pipelines;
        let groups = c.scan_n.div_ceil(SCAN_BLOCK);
        let args_offset = c.set_index as u64 * 16;
        for (pipeline, top) in [
            (&p.scan_reduce, false),
            (&p.scan_top, true),
            (&p.scan_apply, false),
        ] {
            if top {
                pipeline.dispatch(cmd, ds, c, [1, 1, 1]);
            } else if c.scan_mode == SCAN_GRID {
                pipeline.dispatch(cmd, ds, c, [groups, 1, 1]);
            } else {
                pipeline.dispatch_indirect(cmd, ds, c, &self.args, args_offset);
            }
            self.barrier(cmd);
        }
    }

    /// Hash grid of set `s`: counts per bucket, scan, scatter, sort by index.
    fn cmd_grid(&self, cmd: vk::CommandBuffer, s: usize) {
        let p = &self.pipelines;
        let ds = self.grid_sets[s];
        let grid = self.levels.sets[s].grid;
        let c = Constants {
            grid,
            set_index: s as u32,
            scan_n: grid.bucket_mask + 1,
            scan_mode: SCAN_GRID,
            ..Default::default()
        };
        self.per_point(cmd, &p.grid_count, ds, &c);
        self.barrier(cmd);
        self.cmd_scan(cmd, ds, &c);
        self.per_point(cmd, &p.grid_scatter, ds, &c);
        self.barrier(cmd);
        self.per_point(cmd, &p.grid_sort, ds, &c);
        self.barrier(cmd);
    }

    /// Poisson disk over set `s` at `radius` in rounds, then the accepted
    /// points compacted into set s + 1 (count and dispatch sizes included).
    fn cmd_poisson(&self, cmd: vk::CommandBuffer, s: usize, radius: f32) {
        let p = &self.pipelines;
        let ds = self.poisson_sets[s];
        let mut c = Constants {
            grid: self.levels.sets[s].grid,
            radius,
            set_index: s as u32,
            scan_mode: SCAN_COMPACT,
            ..Default::default()
        };
        self.per_point(cmd, &p.poisson_init, ds, &c);
        self.barrier(cmd);
        for round in 0..MAX_POISSON_ROUNDS {
            c.round_index = round;
            for pipeline in [&p.poisson_accept, &p.poisson_reject] {
                if round == 0 {
                    self.per_point(cmd, pipeline, ds, &c);
                } else {
                    let offset = round_slot(s, round) as u64 * 16;
                    pipeline.dispatch_indirect(cmd, ds, &c, &self.args, offset);
                }
                self.barrier(cmd);
            }
        }
        self.per_point(cmd, &p.poisson_finish, ds, &c);
        self.barrier(cmd);
        self.cmd_scan(cmd, ds, &c);
        self.per_point(cmd, &p.compact_scatter, ds, &c);
        self.barrier(cmd);
    }
}

/// The selection of L0..L3 (by sample id) at a new r0, on `samples`.
pub struct Select<'a> {
    /// CloudPoint[count] (the rest pose), TRANSFER_SRC usage.
    pub samples: &'a Buffer,
    pub count: u32,
    pub r0: f32,
    pub config: &'a NetConfig,
}

/// This frame's hierarchy for the last selection: `samples` (the same
/// sample set, moved) into set 0, the levels' points by id, every grid.
pub struct Refresh<'a> {
    pub samples: &'a Buffer,
    pub count: u32,
}

impl PointHierarchyPass {
    /// Everything the hierarchy writes: the sets, their counts and
    /// dispatch sizes, its arguments and scratch.
    fn declare_writes(&self, io: &mut PassIo) {
        self.levels.declare(io, Access::TransferWrite);
        self.levels.declare(io, Access::ComputeWrite);
        io.buffer(&self.args, Access::TransferWrite)
            .buffer(&self.args, Access::ComputeWrite)
            .buffer(&self.args, Access::Indirect);
        for b in self.scratch() {
            io.buffer(b, Access::ComputeWrite);
        }
    }

    fn scratch(&self) -> impl Iterator<Item = &Buffer> {
        [
            &self._accepted,
            &self._grid_slots,
            &self._grid_temp,
            &self._block_sums,
        ]
        .into_iter()
        .chain(&self._poisson_state)
        .chain(&self._sorted)
    }
}

impl Pass<Select<'_>> for PointHierarchyPass {
    fn name(&self, _: &Select<'_>) -> &'static str {
        Self::SELECT_NAME
    }

    fn io(&self, args: &Select<'_>, io: &mut PassIo) {
        io.buffer(args.samples, Access::TransferRead);
        self.declare_writes(io);
    }

    fn record(&mut self, cmd: vk::CommandBuffer, a: &Select<'_>, _: &mut Scopes<'_>) {
        self.cmd_build(cmd, a.samples, a.count, a.r0, a.config);
    }
}

impl Pass<Refresh<'_>> for PointHierarchyPass {
    fn name(&self, _: &Refresh<'_>) -> &'static str {
        Self::NAME
    }

    fn io(&self, args: &Refresh<'_>, io: &mut PassIo) {
        io.buffer(args.samples, Access::TransferRead);
        self.declare_writes(io);
        // The sets' points of this frame (the tail past each count is stale).
        let capacity = self.levels.capacity as u64;
        io.set_counts(&self.levels.counts);
        for (s, set) in self.levels.sets.iter().enumerate() {
            let words = (set.points.size / (4 * capacity)).max(1) as u32;
            io.check_buffer(&set.points.name, &set.points, words, Items::Set(s));
        }
    }

    fn record(&mut self, cmd: vk::CommandBuffer, a: &Refresh<'_>, _: &mut Scopes<'_>) {
        self.cmd_refresh(cmd, a.samples, a.count);
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<Constants>(&[
        "compact_scatter.comp",
        "grid_count.comp",
        "grid_scatter.comp",
        "grid_sort.comp",
        "hierarchy_ids.comp",
        "hierarchy_scan_apply.comp",
        "hierarchy_scan_reduce.comp",
        "hierarchy_scan_top.comp",
        "level_refresh.comp",
        "poisson_accept.comp",
        "poisson_finish.comp",
        "poisson_init.comp",
        "poisson_reject.comp",
    ])]
}
