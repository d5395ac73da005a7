//! GPU timestamps per named pass: each pass is bracketed by two timestamp
//! queries; results are read after the frame's fence has signalled.
//!
//! On a CPU device (lavapipe) a timestamp takes its value when the driver
//! next flushes its deferred work, not where it was recorded, while compute
//! dispatches run at once: each scope then read the *next* pass's time
//! (the gather's landed in "f3D"). There, every timestamp is written after
//! a flush (`BOTTOM_OF_PIPE`) and followed by a throw-away one whose flush
//! fixes its value on the spot.

use super::{Context, GpuResult, VkContext};
use ash::vk;
use std::sync::Arc;

/// Query slots per pass: begin, end, and the throw-away queries after each.
const SLOTS: u32 = 4;

pub struct GpuTimer {
    ctx: Arc<Context>,
    pool: vk::QueryPool,
    capacity: u32,
    names: Vec<&'static str>,
    /// While set, `begin` records a pass under its alias (the second side
    /// of a split comparison runs the same passes under other names).
    aliases: Option<&'static [(&'static str, &'static str)]>,
    open: Option<u32>,
    enabled: bool,
    /// Flush-resolved timestamps (CPU devices, see the module doc).
    resolve_at_once: bool,
}

/// Milliseconds spent in one named pass of a frame.
#[derive(Debug, Clone)]
pub struct PassTime {
    pub name: &'static str,
    pub ms: f64,
}

impl GpuTimer {
    pub fn new(ctx: &Arc<Context>, max_passes: u32) -> GpuResult<GpuTimer> {
        // Per pass: begin, end and (CPU devices) their throw-away queries.
        let capacity = max_passes * SLOTS;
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
            aliases: None,
            open: None,
            enabled: ctx.capabilities.timestamps,
            resolve_at_once: ctx.is_cpu_device(),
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
        let name = self
            .aliases
            .and_then(|a| a.iter().find(|(from, _)| *from == name))
            .map_or(name, |(_, to)| *to);
        let index = self.names.len() as u32;
        if !self.enabled || (index + 1) * SLOTS > self.capacity {
            return;
        }
        self.names.push(name);
        let stage = if self.resolve_at_once {
            vk::PipelineStageFlags2::BOTTOM_OF_PIPE
        } else {
            vk::PipelineStageFlags2::TOP_OF_PIPE
        };
        self.write(cmd, stage, index * SLOTS);
        self.open = Some(index);
    }

    /// Records the following passes under their aliases (None: own names).
    pub fn set_aliases(&mut self, aliases: Option<&'static [(&'static str, &'static str)]>) {
        self.aliases = aliases;
    }

    pub fn end(&mut self, cmd: vk::CommandBuffer) {
        if let Some(index) = self.open.take() {
            self.write(
                cmd,
                vk::PipelineStageFlags2::BOTTOM_OF_PIPE,
                index * SLOTS + 1,
            );
        }
    }

    fn write(&self, cmd: vk::CommandBuffer, stage: vk::PipelineStageFlags2, query: u32) {
        unsafe {
            self.ctx
                .device
                .cmd_write_timestamp2(cmd, stage, self.pool, query);
            if self.resolve_at_once {
                // Its flush gives `query` its value now; its own value is
                // never read (its slot: two after `query`).
                self.ctx.device.cmd_write_timestamp2(
                    cmd,
                    vk::PipelineStageFlags2::BOTTOM_OF_PIPE,
                    self.pool,
                    query + 2,
                );
            }
        }
    }

    /// Reads the frame's times; call after the frame's fence signalled.
    pub fn results(&self) -> Vec<PassTime> {
        if !self.enabled || self.names.is_empty() {
            return Vec::new();
        }
        let period = self.ctx.capabilities.timestamp_period_ns as f64;
        let mut out = Vec::with_capacity(self.names.len());
        for (i, name) in self.names.iter().enumerate() {
            // Begin and end of pass i (the throw-away slots are not read).
            let mut pair = [0u64; 2];
            let ok = unsafe {
                self.ctx.device.get_query_pool_results(
                    self.pool,
                    i as u32 * SLOTS,
                    &mut pair,
                    vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                )
            };
            if ok.is_err() {
                return Vec::new();
            }
            out.push(PassTime {
                name,
                ms: pair[1].saturating_sub(pair[0]) as f64 * period * 1e-6,
            });
        }
        out
    }
}

impl Drop for GpuTimer {
    fn drop(&mut self) {
        unsafe { self.ctx.device.destroy_query_pool(self.pool, None) };
    }
}
