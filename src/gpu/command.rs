//! One-shot command submission and the small safe recording API the passes use
//! (bind, push, dispatch, copy, time), so `render/` needs no `unsafe`.
//!
//! Each `Context::submit` records one command buffer, submits it with a fence,
//! and waits at most the context's submit timeout: the host never waits forever.
//! Descriptor sets are built by value per dispatch from pools that live for
//! one submission (as kajiya does), so no descriptor state outlives a batch.
//! Every command after the first is preceded by a full memory barrier: passes
//! are a handful of large dispatches, where the barrier costs nothing, and it
//! keeps read-after-write order without per-resource tracking.

use std::time::Instant;

use ash::vk;

use super::buffer::Buffer;
use super::context::Context;
use super::error::{GpuError, GpuResult};
use super::pipeline::{BindingKind, ComputePipeline};

/// Descriptor sets per pool; a new pool is made when one runs out.
const SETS_PER_POOL: u32 = 64;
/// Timestamp queries per submission (two per timer).
const MAX_QUERIES: u32 = 128;

/// What one binding slot is given.
#[derive(Clone, Copy)]
pub enum Bind<'a> {
    Buffer(&'a Buffer),
    /// A top-level acceleration structure (the rq backend).
    Accel(vk::AccelerationStructureKHR),
}

/// GPU time of one named span, from timestamp queries.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Timing {
    pub label: String,
    pub gpu_ms: f64,
}

/// What a submission reports after it finished.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SubmitReport {
    /// GPU timings of the spans recorded with `Recorder::time`; empty where the
    /// queue has no timestamps.
    pub timings: Vec<Timing>,
    pub wall_ms: f64,
}

pub struct Recorder<'c> {
    pub(crate) ctx: &'c Context,
    pub(crate) cmd: vk::CommandBuffer,
    pools: Vec<vk::DescriptorPool>,
    sets_left: u32,
    queries: Option<vk::QueryPool>,
    spans: Vec<(String, u32)>,
    commands: u32,
}

impl Recorder<'_> {
    /// A full memory barrier before every command but the first.
    pub(crate) fn barrier(&mut self) {
        if self.commands > 0 {
            let barrier = [vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::MEMORY_WRITE)
                .dst_access_mask(vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE)];
            // SAFETY: recording into a command buffer in the recording state.
            unsafe {
                self.ctx.device.cmd_pipeline_barrier(
                    self.cmd,
                    vk::PipelineStageFlags::ALL_COMMANDS,
                    vk::PipelineStageFlags::ALL_COMMANDS,
                    vk::DependencyFlags::empty(),
                    &barrier,
                    &[],
                    &[],
                )
            };
        }
        self.commands += 1;
    }

    fn descriptor_set(&mut self, pipeline: &ComputePipeline) -> GpuResult<vk::DescriptorSet> {
        if self.sets_left == 0 {
            let sizes = [
                vk::DescriptorPoolSize::default()
                    .ty(vk::DescriptorType::STORAGE_BUFFER)
                    .descriptor_count(SETS_PER_POOL * 16),
                vk::DescriptorPoolSize::default()
                    .ty(vk::DescriptorType::ACCELERATION_STRUCTURE_KHR)
                    .descriptor_count(SETS_PER_POOL * 2),
            ];
            let n = if self.ctx.accel.is_some() { 2 } else { 1 };
            let info = vk::DescriptorPoolCreateInfo::default().max_sets(SETS_PER_POOL).pool_sizes(&sizes[..n]);
            // SAFETY: valid create info on a live device.
            let pool = unsafe { self.ctx.device.create_descriptor_pool(&info, None) }
                .map_err(GpuError::vk("vkCreateDescriptorPool"))?;
            self.pools.push(pool);
            self.sets_left = SETS_PER_POOL;
        }
        let layouts = [pipeline.set_layout];
        let pool = *self.pools.last().expect("a pool was just made");
        let info = vk::DescriptorSetAllocateInfo::default().descriptor_pool(pool).set_layouts(&layouts);
        // SAFETY: the pool has room (counted by `sets_left`).
        let set = unsafe { self.ctx.device.allocate_descriptor_sets(&info) }
            .map_err(GpuError::vk(format!("vkAllocateDescriptorSets '{}'", pipeline.name())))?[0];
        self.sets_left -= 1;
        Ok(set)
    }

    /// Binds `binds` to slots 0.. of `pipeline`, pushes `push`, and dispatches
    /// `groups` workgroups.
    pub fn dispatch(
        &mut self,
        pipeline: &ComputePipeline,
        binds: &[Bind<'_>],
        push: &[u8],
        groups: [u32; 3],
    ) -> GpuResult<()> {
        let name = pipeline.name();
        if binds.len() != pipeline.bindings.len() {
            return Err(GpuError::Internal(format!(
                "'{name}' takes {} bindings, got {}",
                pipeline.bindings.len(),
                binds.len()
            )));
        }
        if push.len() as u32 != pipeline.push_size {
            return Err(GpuError::Internal(format!(
                "'{name}' takes {} bytes of push constants, got {}",
                pipeline.push_size,
                push.len()
            )));
        }
        let max = self.ctx.info().max_compute_workgroup_count;
        if (0..3).any(|i| groups[i] > max[i]) {
            return Err(GpuError::Limit(format!("'{name}': {groups:?} workgroups exceed the device's {max:?}")));
        }
        if groups.contains(&0) {
            return Ok(());
        }
        if binds.is_empty() {
            self.barrier();
            // SAFETY: the pipeline's layout has no set; the push constants
            // match its range (checked above).
            unsafe {
                self.ctx.device.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::COMPUTE, pipeline.raw);
                if !push.is_empty() {
                    self.ctx.device.cmd_push_constants(
                        self.cmd,
                        pipeline.layout,
                        vk::ShaderStageFlags::COMPUTE,
                        0,
                        push,
                    );
                }
                self.ctx.device.cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]);
            }
            return Ok(());
        }
        let set = self.descriptor_set(pipeline)?;
        let buffer_infos: Vec<[vk::DescriptorBufferInfo; 1]> = binds
            .iter()
            .map(|b| match b {
                Bind::Buffer(buf) => {
                    [vk::DescriptorBufferInfo::default().buffer(buf.raw).offset(0).range(vk::WHOLE_SIZE)]
                }
                Bind::Accel(_) => [vk::DescriptorBufferInfo::default()],
            })
            .collect();
        let accels: Vec<[vk::AccelerationStructureKHR; 1]> = binds
            .iter()
            .map(|b| match b {
                Bind::Accel(a) => [*a],
                Bind::Buffer(_) => [vk::AccelerationStructureKHR::null()],
            })
            .collect();
        let mut accel_writes: Vec<vk::WriteDescriptorSetAccelerationStructureKHR> = accels
            .iter()
            .map(|a| vk::WriteDescriptorSetAccelerationStructureKHR::default().acceleration_structures(a))
            .collect();
        let mut writes = Vec::with_capacity(binds.len());
        for (i, (b, accel_write)) in binds.iter().zip(accel_writes.iter_mut()).enumerate() {
            let expected = pipeline.bindings[i];
            let w = vk::WriteDescriptorSet::default()
                .dst_set(set)
                .dst_binding(i as u32)
                .descriptor_type(expected.descriptor_type());
            let w = match (b, expected) {
                (Bind::Buffer(_), BindingKind::StorageBuffer) => w.buffer_info(&buffer_infos[i]),
                // ash leaves descriptor_count at 0 with push_next (docs/architecture.md "Lavapipe and shaderc").
                (Bind::Accel(_), BindingKind::AccelerationStructure) => w.push_next(accel_write).descriptor_count(1),
                _ => return Err(GpuError::Internal(format!("'{name}': binding {i} expects {expected:?}"))),
            };
            writes.push(w);
        }
        self.barrier();
        // SAFETY: the set matches the pipeline's layout; the bound objects
        // outlive the submission (it completes before `submit` returns).
        unsafe {
            self.ctx.device.update_descriptor_sets(&writes, &[]);
            self.ctx.device.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::COMPUTE, pipeline.raw);
            self.ctx.device.cmd_bind_descriptor_sets(
                self.cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipeline.layout,
                0,
                &[set],
                &[],
            );
            if !push.is_empty() {
                self.ctx.device.cmd_push_constants(self.cmd, pipeline.layout, vk::ShaderStageFlags::COMPUTE, 0, push);
            }
            self.ctx.device.cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]);
        }
        Ok(())
    }

    /// Copies the first `len` bytes of `src` to `dst`.
    pub fn copy_buffer(&mut self, src: &Buffer, dst: &Buffer, len: u64) {
        if len == 0 {
            return;
        }
        self.barrier();
        let region = [vk::BufferCopy::default().size(len)];
        // SAFETY: both buffers are live with TRANSFER usage; `len` fits both
        // (callers pass at most the smaller length).
        unsafe { self.ctx.device.cmd_copy_buffer(self.cmd, src.raw, dst.raw, &region) };
    }

    /// Fills `dst` with zeros.
    pub fn zero_buffer(&mut self, dst: &Buffer) {
        self.barrier();
        // SAFETY: live buffer with TRANSFER_DST usage.
        unsafe { self.ctx.device.cmd_fill_buffer(self.cmd, dst.raw, 0, vk::WHOLE_SIZE, 0) };
    }

    /// Records `f` between two timestamps, reported as `label` in the
    /// [`SubmitReport`] (untimed where the queue has no timestamps).
    pub fn time<T>(&mut self, label: &str, f: impl FnOnce(&mut Self) -> GpuResult<T>) -> GpuResult<T> {
        let start = self.timestamp(label)?;
        let out = f(self)?;
        if let Some(q) = start {
            self.write_timestamp(q + 1);
        }
        Ok(out)
    }

    fn timestamp(&mut self, label: &str) -> GpuResult<Option<u32>> {
        if self.ctx.info().timestamp_period_ns.is_none() {
            return Ok(None);
        }
        let q = self.spans.len() as u32 * 2;
        if q + 2 > MAX_QUERIES {
            return Err(GpuError::Internal(format!("more than {} timers in one submission", MAX_QUERIES / 2)));
        }
        if self.queries.is_none() {
            let info = vk::QueryPoolCreateInfo::default().query_type(vk::QueryType::TIMESTAMP).query_count(MAX_QUERIES);
            // SAFETY: valid create info; the pool is reset on the host before use
            // (hostQueryReset, Vulkan 1.2 core, enabled at device creation).
            unsafe {
                let pool = self.ctx.device.create_query_pool(&info, None).map_err(GpuError::vk("vkCreateQueryPool"))?;
                self.ctx.device.reset_query_pool(pool, 0, MAX_QUERIES);
                self.queries = Some(pool);
            }
        }
        self.spans.push((label.to_owned(), q));
        self.write_timestamp(q);
        Ok(Some(q))
    }

    fn write_timestamp(&mut self, q: u32) {
        if let Some(pool) = self.queries {
            // SAFETY: `q` is within the pool and written once per submission.
            unsafe { self.ctx.device.cmd_write_timestamp(self.cmd, vk::PipelineStageFlags::BOTTOM_OF_PIPE, pool, q) };
        }
    }
}

impl Context {
    /// Records a command buffer with `record`, submits it and waits (bounded by
    /// the submit timeout) for it to finish.
    pub fn submit(
        &self,
        label: &str,
        record: impl FnOnce(&mut Recorder<'_>) -> GpuResult<()>,
    ) -> GpuResult<SubmitReport> {
        if injected_device_loss(label) {
            return Err(GpuError::Vk {
                what: format!("vkQueueSubmit for {label}"),
                result: vk::Result::ERROR_DEVICE_LOST,
            });
        }
        let start = Instant::now();
        let d = &self.device;
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(self.queue_family)
            .flags(vk::CommandPoolCreateFlags::TRANSIENT);
        // SAFETY: valid create info on a live device.
        let cmd_pool = unsafe { d.create_command_pool(&pool_info, None) }
            .map_err(GpuError::vk(format!("vkCreateCommandPool for {label}")))?;
        let mut rec = Recorder {
            ctx: self,
            cmd: vk::CommandBuffer::null(),
            pools: Vec::new(),
            sets_left: 0,
            queries: None,
            spans: Vec::new(),
            commands: 0,
        };
        let mut fence = vk::Fence::null();
        let result = (|| -> GpuResult<SubmitReport> {
            let alloc = vk::CommandBufferAllocateInfo::default()
                .command_pool(cmd_pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(1);
            // SAFETY: the pool is live; the buffer is recorded once and submitted once.
            unsafe {
                rec.cmd = d
                    .allocate_command_buffers(&alloc)
                    .map_err(GpuError::vk(format!("vkAllocateCommandBuffers for {label}")))?[0];
                self.set_name(rec.cmd, label);
                d.begin_command_buffer(
                    rec.cmd,
                    &vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .map_err(GpuError::vk(format!("vkBeginCommandBuffer for {label}")))?;
            }
            record(&mut rec)?;
            // SAFETY: the command buffer is in the recording state.
            unsafe {
                // Host reads of readback buffers need the writes made visible.
                let barrier = [vk::MemoryBarrier::default()
                    .src_access_mask(vk::AccessFlags::MEMORY_WRITE)
                    .dst_access_mask(vk::AccessFlags::HOST_READ)];
                d.cmd_pipeline_barrier(
                    rec.cmd,
                    vk::PipelineStageFlags::ALL_COMMANDS,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &barrier,
                    &[],
                    &[],
                );
                d.end_command_buffer(rec.cmd).map_err(GpuError::vk(format!("vkEndCommandBuffer for {label}")))?;
                fence = d.create_fence(&vk::FenceCreateInfo::default(), None).map_err(GpuError::vk("vkCreateFence"))?;
                let cmds = [rec.cmd];
                let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
                let queue = self.queue.lock().map_err(|_| GpuError::Internal("queue lock poisoned".into()))?;
                d.queue_submit(*queue, &submit, fence).map_err(GpuError::vk(format!("vkQueueSubmit for {label}")))?;
            }
            let timeout = self.submit_timeout;
            // SAFETY: the fence was submitted above.
            match unsafe { d.wait_for_fences(&[fence], true, timeout.as_nanos().min(u64::MAX as u128) as u64) } {
                Ok(()) => {}
                Err(vk::Result::TIMEOUT) => {
                    self.lost.store(true, std::sync::atomic::Ordering::SeqCst);
                    return Err(GpuError::Timeout { what: label.to_owned(), seconds: timeout.as_secs_f64() });
                }
                Err(result) => return Err(GpuError::Vk { what: format!("vkWaitForFences for {label}"), result }),
            }
            let mut report = SubmitReport { timings: Vec::new(), wall_ms: 0.0 };
            if let (Some(pool), Some(period)) = (rec.queries, self.info().timestamp_period_ns) {
                let mut ticks = vec![0u64; rec.spans.len() * 2];
                if !ticks.is_empty() {
                    // SAFETY: all queries in range were written by the finished submission.
                    unsafe { d.get_query_pool_results(pool, 0, &mut ticks, vk::QueryResultFlags::TYPE_64) }
                        .map_err(GpuError::vk("vkGetQueryPoolResults"))?;
                }
                for (label, q) in &rec.spans {
                    let (a, b) = (ticks[*q as usize], ticks[*q as usize + 1]);
                    report
                        .timings
                        .push(Timing { label: label.clone(), gpu_ms: b.wrapping_sub(a) as f64 * period as f64 * 1e-6 });
                }
            }
            report.wall_ms = start.elapsed().as_secs_f64() * 1e3;
            Ok(report)
        })();
        if self.lost.load(std::sync::atomic::Ordering::SeqCst) {
            // The GPU may still be using them: leak rather than free.
            return result;
        }
        // SAFETY: the submission finished (or never started); nothing uses these now.
        unsafe {
            if fence != vk::Fence::null() {
                d.destroy_fence(fence, None);
            }
            if let Some(q) = rec.queries {
                d.destroy_query_pool(q, None);
            }
            for p in &rec.pools {
                d.destroy_descriptor_pool(*p, None);
            }
            d.destroy_command_pool(cmd_pool, None);
        }
        result
    }
}

/// Workgroup counts covering `n` invocations of a 1D shader with `local` lanes,
/// folded into y when x would pass 65535 (the Vulkan minimum limit). Shaders
/// index with `gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * local`.
pub fn groups_1d(n: u64, local: u32) -> [u32; 3] {
    let groups = n.div_ceil(local as u64);
    if groups <= 65535 {
        [groups as u32, 1, 1]
    } else {
        let y = groups.div_ceil(65535);
        [groups.div_ceil(y) as u32, y as u32, 1]
    }
}

/// Without the `test-hooks` feature (the shipped binary) nothing is injected.
#[cfg(not(feature = "test-hooks"))]
fn injected_device_loss(_label: &str) -> bool {
    false
}

/// Fault injection for the tests of device loss (tests/it/batch.rs), with the
/// `test-hooks` feature only: `FLOWMC_FAULT=device_lost:LABEL:N` makes the
/// N-th submission labelled LABEL in this process fail as if the device
/// were lost. Nothing else reads the variable; unset, this costs one cached
/// lookup.
#[cfg(feature = "test-hooks")]
fn injected_device_loss(label: &str) -> bool {
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicU64, Ordering};
    static FAULT: OnceLock<Option<(String, u64)>> = OnceLock::new();
    static SEEN: AtomicU64 = AtomicU64::new(0);
    let fault = FAULT.get_or_init(|| {
        let v = std::env::var("FLOWMC_FAULT").ok()?;
        let mut parts = v.splitn(3, ':');
        (parts.next()? == "device_lost").then_some(())?;
        let label = parts.next()?.to_owned();
        let n = parts.next()?.parse().ok()?;
        Some((label, n))
    });
    match fault {
        Some((l, n)) if l == label => SEEN.fetch_add(1, Ordering::SeqCst) + 1 == *n,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::groups_1d;

    #[test]
    fn groups_cover_every_invocation_within_limits() {
        for n in [0u64, 1, 63, 64, 65, 65535 * 64, 65535 * 64 + 1, 4096 * 4096, 16384 * 16384] {
            let g = groups_1d(n, 64);
            assert!(g[0] <= 65535 && g[1] <= 65535, "{n}: {g:?}");
            let covered = g[0] as u64 * g[1] as u64 * 64;
            assert!(covered >= n && covered < n + (g[0] as u64) * 64 + 64, "{n}: {g:?}");
        }
    }
}
