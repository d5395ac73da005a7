//! GI's far field: the object's light bounced onto the ground, on a grid
//! over the ground square that f2D reads beyond the object's reach
//! (`far_field_bounce.comp`; the CPU oracle is
//! [`BounceGrid`](crate::core::far_field::BounceGrid)). It runs after the
//! light at points, from the L0 points and their direct light: the L0
//! counts per part, the object's emitters, then the grid.

use super::point_levels::PointLevels;
use crate::core::far_field::BounceGrid;
use crate::gpu::{compute_barrier, Bind, Buffer, ComputeKernel, Context, GpuResult};
use crate::graph::{Access, Items, Pass, PassIo, Scopes};
use crate::shaders;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

crate::gpu_struct! {
    struct BounceConstants {
        half_size: f32,
        texels: u32,
        object_area: f32,
        patch_area: f32,
    }
}

crate::gpu_struct! {
    struct BounceSpecConstants {
        /// 0 count, 1 emitters, 2 grid (far_field_bounce.comp).
        stage: u32,
    }
}

pub struct BounceFarFieldPass {
    count_kernel: ComputeKernel,
    emit_kernel: ComputeKernel,
    grid_kernel: ComputeKernel,
    /// vec4[1 + capacity]: the parts' L0 counts, then each L0 point's power.
    emitters: Buffer,
    pub grid: BounceGrid,
    ctx: Arc<Context>,
}

impl BounceFarFieldPass {
    pub const NAME: &'static str = "GI far field";

    /// `uniforms`: the frame's (albedos); `direct`: E_direct per L0 point
    /// (the light at points); `far_grid`: the network's grid buffer, at
    /// least `1 + texels²` vec4.
    pub fn create(
        ctx: &Arc<Context>,
        uniforms: &Buffer,
        levels: &PointLevels,
        direct: &Buffer,
        far_grid: &Buffer,
        grid: BounceGrid,
    ) -> GpuResult<BounceFarFieldPass> {
        let needed = (1 + grid.texels as u64 * grid.texels as u64) * 16;
        if far_grid.size < needed {
            return Err(crate::gpu::GpuError::Other(format!(
                "GI far field: grid buffer '{}' holds {} bytes, {needed} needed for {} texels a side",
                far_grid.name, far_grid.size, grid.texels
            )));
        }
        let emitters = Buffer::new(
            ctx,
            "GI far field: emitters",
            (1 + levels.capacity as u64) * 16,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::GpuOnly,
        )?;
        use Bind::{Storage, Uniform};
        let l0 = &levels.sets[1].points;
        let binds = [
            Uniform(uniforms),
            Storage(&levels.counts),
            Storage(l0),
            Storage(direct),
            Storage(&emitters),
            Storage(far_grid),
        ];
        let push = std::mem::size_of::<BounceConstants>() as u32;
        let kernel = |name: &str, stage: u32| {
            ComputeKernel::new(
                ctx,
                name,
                shaders::FAR_FIELD_BOUNCE_COMP,
                push,
                crate::gpu::spec_words(&BounceSpecConstants { stage }),
                &binds,
            )
        };
        Ok(BounceFarFieldPass {
            count_kernel: kernel("GI far field: count", 0)?,
            emit_kernel: kernel("GI far field: emitters", 1)?,
            grid_kernel: kernel("GI far field: grid", 2)?,
            emitters,
            grid,
            ctx: ctx.clone(),
        })
    }

    fn constants(&self) -> BounceConstants {
        BounceConstants {
            half_size: self.grid.half,
            texels: self.grid.texels,
            object_area: self.grid.object_area,
            patch_area: self.grid.patch_area,
        }
    }
}

/// What the far field reads this frame.
pub struct BounceArgs<'a> {
    pub levels: &'a PointLevels,
    /// The light at points' E_direct (written before).
    pub direct: &'a Buffer,
    /// The network's grid buffer (the one the pass was created with).
    pub far_grid: &'a Buffer,
}

impl Pass<BounceArgs<'_>> for BounceFarFieldPass {
    fn name(&self, _: &BounceArgs<'_>) -> &'static str {
        Self::NAME
    }

    fn io(&self, args: &BounceArgs<'_>, io: &mut PassIo) {
        args.levels.declare_read(io);
        io.buffer(args.direct, Access::ComputeRead)
            .buffer(&self.emitters, Access::ComputeWrite)
            .buffer(args.far_grid, Access::ComputeWrite);
        let texels = 1 + self.grid.texels * self.grid.texels;
        io.check_buffer(&args.far_grid.name, args.far_grid, 4, Items::Fixed(texels));
    }

    fn record(&mut self, cmd: vk::CommandBuffer, args: &BounceArgs<'_>, _: &mut Scopes<'_>) {
        let c = self.constants();
        let device = &self.ctx.device;
        self.count_kernel.dispatch(cmd, &c, [1, 1, 1]);
        compute_barrier(device, cmd);
        self.emit_kernel.dispatch_indirect(
            cmd,
            &c,
            &args.levels.counts,
            PointLevels::dispatch_offset(1),
        );
        compute_barrier(device, cmd);
        let texels = self.grid.texels * self.grid.texels;
        self.grid_kernel
            .dispatch(cmd, &c, [texels.div_ceil(64), 1, 1]);
    }
}

/// The push-constant blocks of this file's shaders (tests/gpu_layouts.rs).
pub(crate) fn push_constant_blocks() -> Vec<crate::gpu::PushConstantBlock> {
    vec![crate::gpu::PushConstantBlock::of::<BounceConstants>(&[
        "far_field_bounce.comp",
    ])]
}

/// The specialisation constants of this file's shader (tests/gpu_layouts.rs).
pub(crate) fn spec_constant_blocks() -> Vec<crate::gpu::SpecConstantBlock> {
    vec![crate::gpu::SpecConstantBlock::of::<BounceSpecConstants>(
        "far_field_bounce.comp",
    )]
}
