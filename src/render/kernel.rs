//! The persistent kernel both Monte Carlo passes are (glsl/wos.comp,
//! glsl/pt.comp): lanes take pixels of a batch from a counter, read their
//! scene through the two scene bindings, add to the accumulator's sums and
//! count their work in a small counters buffer. What is the same in both
//! lives here once: the pipeline's bindings, the counters, the size check,
//! the dispatch of [`persistent_groups`] and the counters' read-back.

use std::marker::PhantomData;
use std::sync::Arc;

use ash::vk;

use crate::gpu::queries::scene_binding_kinds;
use crate::gpu::{Bind, BindingKind, Buffer, ComputePipeline, Context, GpuError, GpuResult, MemoryKind, Recorder};
use crate::render::accumulate::Accumulator;
use crate::render::runner::{Batch, persistent_groups};

/// A persistent-lane compute kernel with push constants `P` and counters `C`.
pub struct PersistentKernel<P, C> {
    ctx: Arc<Context>,
    name: &'static str,
    pipeline: ComputePipeline,
    counters: Buffer,
    size: [u32; 2],
    _types: PhantomData<(P, C)>,
}

impl<P: bytemuck::Pod, C: bytemuck::Pod + Default> PersistentKernel<P, C> {
    /// The pipeline of `glsl/<name>.comp` for a `size` image: bindings 0–1
    /// the scene (the backend's kinds), 2–3 the accumulator's sums, 4 the
    /// counters.
    pub fn new(ctx: &Arc<Context>, name: &'static str, size: [u32; 2]) -> GpuResult<Self> {
        let k = scene_binding_kinds(ctx.backend());
        let pipeline = ComputePipeline::new(
            ctx,
            name,
            &[k[0], k[1], BindingKind::StorageBuffer, BindingKind::StorageBuffer, BindingKind::StorageBuffer],
            std::mem::size_of::<P>() as u32,
        )?;
        let counters = Buffer::new(
            ctx,
            &format!("{name}.counters"),
            std::mem::size_of::<C>() as u64,
            MemoryKind::Device,
            vk::BufferUsageFlags::empty(),
        )?;
        Ok(PersistentKernel { ctx: ctx.clone(), name, pipeline, counters, size, _types: PhantomData })
    }

    /// Records one batch: the counters zeroed, then the kernel over the
    /// batch's rows with `params` (the batch's row and sample range set by
    /// the caller), timed under the kernel's name.
    pub fn record(
        &self,
        rec: &mut Recorder<'_>,
        acc: &Accumulator,
        batch: Batch,
        scene: [Bind<'_>; 2],
        params: &P,
    ) -> GpuResult<()> {
        if [acc.width(), acc.height()] != self.size {
            return Err(GpuError::Internal(format!("{}: accumulator size differs from the pass's", self.name)));
        }
        let groups = persistent_groups(&self.ctx, self.size[0] as u64 * batch.rows as u64);
        rec.zero_buffer(&self.counters);
        rec.time(self.name, |rec| {
            rec.dispatch(
                &self.pipeline,
                &[scene[0], scene[1], Bind::Buffer(acc.sum()), Bind::Buffer(acc.sum2()), Bind::Buffer(&self.counters)],
                bytemuck::bytes_of(params),
                groups,
            )
        })
    }

    /// The counters of the last finished batch.
    pub fn counters(&self) -> GpuResult<C> {
        Ok(self.counters.read_as::<C>()?.first().copied().unwrap_or_default())
    }
}
