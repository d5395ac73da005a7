//! The network's weights on the GPU: every tensor of a loaded weights file
//! (`net::weights::load`, batch norm already folded) in one storage buffer
//! of f32, with a table of the offset and shape of every tensor by name.
//! Layers find their tensors through [`GpuWeights::tensor`], which checks the
//! shape the pass expects, so an architecture mismatch is an error at
//! creation, never a wrong read on the GPU.
//!
//! Every tensor starts at a multiple of [`TENSOR_ALIGN`] floats (256 bytes,
//! the largest storage-buffer offset alignment Vulkan allows), so a layer
//! binds the buffer at its first tensor and addresses its tensors relative
//! to that: layers of the same shape then have the same specialisation
//! constants in every network (GI and SSS share their compiled encoder).

use crate::core::weights_file::WeightsFile;
use crate::gpu::{one_shot, Buffer, Context, GpuError, GpuResult};
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

/// Where one tensor lies in the weights buffer (row-major, f32).
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSlot {
    /// Offset in floats.
    pub offset: u32,
    pub shape: Vec<usize>,
}

impl TensorSlot {
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

pub struct GpuWeights {
    /// float[floats], device local.
    pub buffer: Buffer,
    pub table: BTreeMap<String, TensorSlot>,
    pub floats: usize,
    /// The weights file, for messages.
    source: String,
    /// The tensors the passes asked for: the rest is an architecture
    /// mismatch ([`GpuWeights::check_all_requested`]).
    requested: RefCell<BTreeSet<String>>,
}

/// Alignment of every tensor, in floats.
pub const TENSOR_ALIGN: usize = 64;

impl GpuWeights {
    /// Uploads every tensor of `weights` (batch norms already folded into
    /// the 1x1 layers by the exporter), in the file's (sorted) order.
    pub fn upload(ctx: &Arc<Context>, weights: &WeightsFile) -> GpuResult<GpuWeights> {
        let mut data: Vec<f32> = Vec::new();
        let mut table = BTreeMap::new();
        for (name, t) in &weights.tensors {
            data.resize(data.len().next_multiple_of(TENSOR_ALIGN), 0.0);
            table.insert(
                name.to_string(),
                TensorSlot {
                    offset: data.len() as u32,
                    shape: t.shape.clone(),
                },
            );
            data.extend_from_slice(&t.data);
        }
        let config = &weights.config;
        let name = format!(
            "network weights {} {}",
            config.effect.name(),
            config.variant.name()
        );
        let bytes = (data.len().max(1) * 4) as u64;
        let staging = Buffer::with_data(
            ctx,
            &format!("{name} (staging)"),
            vk::BufferUsageFlags::TRANSFER_SRC,
            &data,
        )?;
        let buffer = Buffer::new(
            ctx,
            &name,
            bytes,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        if !data.is_empty() {
            one_shot(ctx, |cmd| {
                unsafe {
                    ctx.device.cmd_copy_buffer(
                        cmd,
                        staging.buffer,
                        buffer.buffer,
                        &[vk::BufferCopy {
                            src_offset: 0,
                            dst_offset: 0,
                            size: (data.len() * 4) as u64,
                        }],
                    )
                };
                Ok(())
            })?;
        }
        Ok(GpuWeights {
            buffer,
            table,
            floats: data.len(),
            source: weights.source.clone(),
            requested: RefCell::new(BTreeSet::new()),
        })
    }

    /// The slot of tensor `name`, which must have shape `shape`.
    pub fn tensor(&self, name: &str, shape: &[usize]) -> GpuResult<u32> {
        let slot = self
            .table
            .get(name)
            .ok_or_else(|| GpuError::Other(format!("network weights: tensor '{name}' missing")))?;
        self.requested.borrow_mut().insert(name.to_string());
        if slot.shape != shape {
            return Err(GpuError::Other(format!(
                "network weights: tensor '{name}' has shape {:?}, the GPU network expects {shape:?}",
                slot.shape
            )));
        }
        Ok(slot.offset)
    }

    /// Descriptor info of the buffer from float `offset` (a tensor's offset,
    /// so aligned) to its end.
    pub fn range_from(&self, offset: u32) -> vk::DescriptorBufferInfo {
        vk::DescriptorBufferInfo {
            buffer: self.buffer.buffer,
            offset: offset as u64 * 4,
            range: vk::WHOLE_SIZE,
        }
    }

    /// Fails on the first tensor of the file that no pass asked for.
    pub fn check_all_requested(&self) -> GpuResult<()> {
        let requested = self.requested.borrow();
        match self.table.keys().find(|k| !requested.contains(*k)) {
            Some(extra) => Err(GpuError::Other(format!(
                "{}: unexpected tensor '{extra}' (architecture mismatch?)",
                self.source
            ))),
            None => Ok(()),
        }
    }

    /// The shape of tensor `name`, if present.
    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.table.get(name).map(|s| s.shape.as_slice())
    }
}
