//! Compute pipelines built from the SPIR-V that build.rs compiled: a descriptor
//! set layout (one set, bindings 0..n in order), a push-constant range, and the
//! pipeline itself, all named and freed in `Drop`.

use std::sync::Arc;

use ash::vk;

use super::context::Context;
use super::device::Backend;
use super::error::{GpuError, GpuResult};
use super::shaders;

/// What a binding slot of a pipeline holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindingKind {
    StorageBuffer,
    AccelerationStructure,
}

impl BindingKind {
    pub(crate) fn descriptor_type(self) -> vk::DescriptorType {
        match self {
            BindingKind::StorageBuffer => vk::DescriptorType::STORAGE_BUFFER,
            BindingKind::AccelerationStructure => vk::DescriptorType::ACCELERATION_STRUCTURE_KHR,
        }
    }
}

pub struct ComputePipeline {
    ctx: Arc<Context>,
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) layout: vk::PipelineLayout,
    pub(crate) raw: vk::Pipeline,
    pub(crate) bindings: Vec<BindingKind>,
    pub(crate) push_size: u32,
    name: String,
}

impl ComputePipeline {
    /// The pipeline for entry point `glsl/<shader>.comp` in the context's backend variant.
    pub fn new(
        ctx: &Arc<Context>,
        shader: &str,
        bindings: &[BindingKind],
        push_size: u32,
    ) -> GpuResult<ComputePipeline> {
        Self::with_variant(ctx, shader, ctx.backend(), bindings, push_size)
    }

    /// The same, for an explicit variant (tests run both on one device).
    pub fn with_variant(
        ctx: &Arc<Context>,
        shader: &str,
        variant: Backend,
        bindings: &[BindingKind],
        push_size: u32,
    ) -> GpuResult<ComputePipeline> {
        let blob = shaders::find(shader, variant)
            .ok_or_else(|| GpuError::Internal(format!("no compiled shader '{shader}' ({variant})")))?;
        if variant == Backend::Rq
            && ctx.backend() != Backend::Rq
            && bindings.contains(&BindingKind::AccelerationStructure)
        {
            return Err(GpuError::Internal(format!(
                "shader '{shader}' needs ray queries, not enabled on this context"
            )));
        }
        if push_size > ctx.info().max_push_constants_size {
            return Err(GpuError::Internal(format!(
                "shader '{shader}': {push_size} bytes of push constants exceed the device limit"
            )));
        }
        let name = format!("{shader}.{variant}");
        let words = blob.words();
        let d = &ctx.device;
        let slots: Vec<_> = bindings
            .iter()
            .enumerate()
            .map(|(i, k)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(i as u32)
                    .descriptor_type(k.descriptor_type())
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let mut p = ComputePipeline {
            ctx: ctx.clone(),
            set_layout: vk::DescriptorSetLayout::null(),
            layout: vk::PipelineLayout::null(),
            raw: vk::Pipeline::null(),
            bindings: bindings.to_vec(),
            push_size,
            name: name.clone(),
        };
        // SAFETY: valid create infos on a live device; partially built objects
        // are freed by `Drop` (null handles are ignored by vkDestroy*).
        unsafe {
            p.set_layout = d
                .create_descriptor_set_layout(&vk::DescriptorSetLayoutCreateInfo::default().bindings(&slots), None)
                .map_err(GpuError::vk(format!("vkCreateDescriptorSetLayout '{name}'")))?;
            ctx.set_name(p.set_layout, &name);
            let ranges =
                [vk::PushConstantRange::default().stage_flags(vk::ShaderStageFlags::COMPUTE).offset(0).size(push_size)];
            // A pipeline without bindings (arrays through device addresses)
            // has no set: nothing to allocate or bind per dispatch.
            let set_layouts = [p.set_layout];
            let sets = if bindings.is_empty() { &set_layouts[..0] } else { &set_layouts[..] };
            let mut li = vk::PipelineLayoutCreateInfo::default().set_layouts(sets);
            if push_size > 0 {
                li = li.push_constant_ranges(&ranges);
            }
            p.layout = d
                .create_pipeline_layout(&li, None)
                .map_err(GpuError::vk(format!("vkCreatePipelineLayout '{name}'")))?;
            ctx.set_name(p.layout, &name);
            let module = d
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)
                .map_err(GpuError::vk(format!("vkCreateShaderModule '{name}'")))?;
            ctx.set_name(module, &name);
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(module)
                .name(c"main");
            let info = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(p.layout)];
            let made = d.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            d.destroy_shader_module(module, None);
            p.raw = made
                .map_err(|(_, r)| GpuError::Vk { what: format!("vkCreateComputePipelines '{name}'"), result: r })?[0];
            ctx.set_name(p.raw, &name);
        }
        Ok(p)
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        if self.ctx.lost.load(std::sync::atomic::Ordering::SeqCst) {
            return;
        }
        // SAFETY: submissions are synchronous, so no command buffer uses these.
        unsafe {
            self.ctx.device.destroy_pipeline(self.raw, None);
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
            self.ctx.device.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
