//! GPU timestamps per named pass: each pass is bracketed by two timestamp
//! queries; results are read after the frame's fence has signalled.

use super::{Context, GpuResult, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct GpuTimer {
    ctx: Arc<Context>,
    pool: vk::QueryPool,
    capacity: u32,
    names: Vec<&'static str>,
    open: Option<u32>,
    enabled: bool,
}

/// Milliseconds spent in one named pass of a frame.
#[derive(Debug, Clone)]
pub struct PassTime {
    pub name: &'static str,
    pub ms: f64,
}

impl GpuTimer {
    pub fn new(ctx: &Arc<Context>, max_passes: u32) -> GpuResult<GpuTimer> {
        let capacity = max_passes * 2;
        let pool = unsafe {
            ctx.device.create_query_pool(
                &vk::QueryPoolCreateInfo::default()
                    .query_type(vk::QueryType::TIMESTAMP)
                    .query_count(capacity),
                None,
            )
        }
        .vk("vkCreateQueryPool")?;
        ctx.set_name(pool, "pass timestamps");
        Ok(GpuTimer {
            ctx: ctx.clone(),
            pool,
            capacity,
            names: Vec::new(),
            open: None,
            enabled: ctx.capabilities.timestamps,
        })
    }

    /// Starts a frame: resets the queries (recorded into `cmd`).
    pub fn begin_frame(&mut self, cmd: vk::CommandBuffer) {
        self.names.clear();
        self.open = None;
        if self.enabled {
            unsafe {
                self.ctx
                    .device
                    .cmd_reset_query_pool(cmd, self.pool, 0, self.capacity)
            };
        }
    }

    /// Opens the timing scope of pass `name` (closes the previous one).
    pub fn begin(&mut self, cmd: vk::CommandBuffer, name: &'static str) {
        self.end(cmd);
        let index = self.names.len() as u32;
        if !self.enabled || index * 2 + 1 >= self.capacity {
            return;
        }
        self.names.push(name);
        unsafe {
            self.ctx.device.cmd_write_timestamp2(
                cmd,
                vk::PipelineStageFlags2::TOP_OF_PIPE,
                self.pool,
                index * 2,
            )
        };
        self.open = Some(index);
    }

    pub fn end(&mut self, cmd: vk::CommandBuffer) {
        if let Some(index) = self.open.take() {
            unsafe {
                self.ctx.device.cmd_write_timestamp2(
                    cmd,
                    vk::PipelineStageFlags2::BOTTOM_OF_PIPE,
                    self.pool,
                    index * 2 + 1,
                )
            };
        }
    }

    /// Reads the frame's times; call after the frame's fence signalled.
    pub fn results(&self) -> Vec<PassTime> {
        if !self.enabled || self.names.is_empty() {
            return Vec::new();
        }
        let mut raw = vec![0u64; self.names.len() * 2];
        let ok = unsafe {
            self.ctx.device.get_query_pool_results(
                self.pool,
                0,
                &mut raw,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        };
        if ok.is_err() {
            return Vec::new();
        }
        let period = self.ctx.capabilities.timestamp_period_ns as f64;
        self.names
            .iter()
            .enumerate()
            .map(|(i, name)| PassTime {
                name,
                ms: raw[2 * i + 1].saturating_sub(raw[2 * i]) as f64 * period * 1e-6,
            })
            .collect()
    }
}

impl Drop for GpuTimer {
    fn drop(&mut self) {
        unsafe { self.ctx.device.destroy_query_pool(self.pool, None) };
    }
}
