//! Acceleration structures for the `rq` backend: one bottom-level structure
//! (AABBs for segment capsules, or triangles) under a top-level structure
//! with one identity instance, both built on the device (lavapipe has no
//! host builds, docs/architecture.md "Lavapipe and shaderc"). Primitive indices in the shaders follow
//! the input order; callers put primitives in Morton order first (lavapipe's
//! builder does not sort).
//!
//! An empty input gets one *inactive* primitive (an AABB or triangle with a
//! NaN coordinate, which the spec says never intersects), so every scene has
//! valid structures and queries simply find nothing.

use std::sync::Arc;

use ash::vk;

use super::buffer::{Buffer, MemoryKind};
use super::context::Context;
use super::error::{GpuError, GpuResult};

/// What the bottom level holds.
pub enum Geometry<'a> {
    /// `VkAabbPositionsKHR` records: min xyz, max xyz (24 bytes each).
    Aabbs(&'a [[f32; 6]]),
    /// Vertices as vec4 (w ignored), 3 per triangle, non-indexed.
    Triangles(&'a [[f32; 4]]),
}

/// A TLAS over one BLAS, with the buffers they live in.
pub struct Accel {
    ctx: Arc<Context>,
    blas: vk::AccelerationStructureKHR,
    tlas: vk::AccelerationStructureKHR,
    _buffers: Vec<Buffer>,
    /// GPU time of the two builds, in ms (if timestamps exist).
    pub build_ms: Option<f64>,
}

const AS_INPUT: vk::BufferUsageFlags = vk::BufferUsageFlags::ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_KHR;
const AS_STORAGE: vk::BufferUsageFlags = vk::BufferUsageFlags::ACCELERATION_STRUCTURE_STORAGE_KHR;

fn align_up(x: u64, a: u64) -> u64 {
    x.div_ceil(a) * a
}

impl Accel {
    pub fn build(ctx: &Arc<Context>, name: &str, geometry: Geometry<'_>) -> GpuResult<Accel> {
        let loader = ctx
            .accel
            .as_ref()
            .ok_or_else(|| GpuError::Internal("acceleration structures need the rq backend".into()))?;
        let mut buffers = Vec::new();
        // The input buffer, with one inactive primitive for empty input.
        let (input, count, geom) = match geometry {
            Geometry::Aabbs(boxes) => {
                let data: Vec<[f32; 6]> =
                    if boxes.is_empty() { vec![[f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]] } else { boxes.to_vec() };
                let b = Buffer::from_slice(ctx, &format!("{name}.aabbs"), &data, MemoryKind::Device, AS_INPUT)?;
                let aabbs = vk::AccelerationStructureGeometryAabbsDataKHR::default()
                    .data(vk::DeviceOrHostAddressConstKHR { device_address: b.device_address()? })
                    .stride(24);
                let g = vk::AccelerationStructureGeometryKHR::default()
                    .geometry_type(vk::GeometryTypeKHR::AABBS)
                    .geometry(vk::AccelerationStructureGeometryDataKHR { aabbs })
                    .flags(vk::GeometryFlagsKHR::OPAQUE);
                (b, data.len() as u32, g)
            }
            Geometry::Triangles(verts) => {
                if verts.len() % 3 != 0 {
                    return Err(GpuError::Internal(format!("{name}: {} vertices is not whole triangles", verts.len())));
                }
                let data: Vec<[f32; 4]> =
                    if verts.is_empty() { vec![[f32::NAN, 0.0, 0.0, 1.0]; 3] } else { verts.to_vec() };
                let b = Buffer::from_slice(ctx, &format!("{name}.vertices"), &data, MemoryKind::Device, AS_INPUT)?;
                let tris = vk::AccelerationStructureGeometryTrianglesDataKHR::default()
                    .vertex_format(vk::Format::R32G32B32_SFLOAT)
                    .vertex_data(vk::DeviceOrHostAddressConstKHR { device_address: b.device_address()? })
                    .vertex_stride(16)
                    .max_vertex(data.len() as u32 - 1)
                    .index_type(vk::IndexType::NONE_KHR);
                let g = vk::AccelerationStructureGeometryKHR::default()
                    .geometry_type(vk::GeometryTypeKHR::TRIANGLES)
                    .geometry(vk::AccelerationStructureGeometryDataKHR { triangles: tris })
                    .flags(vk::GeometryFlagsKHR::OPAQUE);
                (b, data.len() as u32 / 3, g)
            }
        };
        buffers.push(input);

        let geoms = [geom];
        let level = vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL;
        let mut accel = Accel {
            ctx: ctx.clone(),
            blas: vk::AccelerationStructureKHR::null(),
            tlas: vk::AccelerationStructureKHR::null(),
            _buffers: Vec::new(),
            build_ms: None,
        };
        let (blas, blas_info, blas_bufs) = prepare(ctx, loader, &format!("{name}.blas"), level, &geoms, count)?;
        accel.blas = blas;
        // SAFETY: a plain query of a live structure.
        let blas_address = unsafe {
            loader.get_acceleration_structure_device_address(
                &vk::AccelerationStructureDeviceAddressInfoKHR::default().acceleration_structure(accel.blas),
            )
        };

        let instance = vk::AccelerationStructureInstanceKHR {
            transform: vk::TransformMatrixKHR { matrix: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0] },
            instance_custom_index_and_mask: vk::Packed24_8::new(0, 0xff),
            instance_shader_binding_table_record_offset_and_flags: vk::Packed24_8::new(
                0,
                vk::GeometryInstanceFlagsKHR::TRIANGLE_FACING_CULL_DISABLE.as_raw() as u8,
            ),
            acceleration_structure_reference: vk::AccelerationStructureReferenceKHR { device_handle: blas_address },
        };
        // SAFETY: AccelerationStructureInstanceKHR is a plain 64-byte repr(C) record.
        let instance_bytes: &[u8] = unsafe {
            std::slice::from_raw_parts(
                (&instance as *const vk::AccelerationStructureInstanceKHR).cast::<u8>(),
                std::mem::size_of_val(&instance),
            )
        };
        let mut inst_buf =
            Buffer::new(ctx, &format!("{name}.instances"), instance_bytes.len() as u64, MemoryKind::Device, AS_INPUT)?;
        inst_buf.write(instance_bytes)?;
        let inst_data = vk::AccelerationStructureGeometryInstancesDataKHR::default()
            .array_of_pointers(false)
            .data(vk::DeviceOrHostAddressConstKHR { device_address: inst_buf.device_address()? });
        let tgeoms = [vk::AccelerationStructureGeometryKHR::default()
            .geometry_type(vk::GeometryTypeKHR::INSTANCES)
            .geometry(vk::AccelerationStructureGeometryDataKHR { instances: inst_data })];
        let top = vk::AccelerationStructureTypeKHR::TOP_LEVEL;
        let (tlas, tlas_info, tlas_bufs) = prepare(ctx, loader, &format!("{name}.tlas"), top, &tgeoms, 1)?;
        accel.tlas = tlas;

        let report = ctx.submit(&format!("build '{name}'"), |rec| {
            rec.time("accel build", |rec| {
                let blas_range = [vk::AccelerationStructureBuildRangeInfoKHR::default().primitive_count(count)];
                let tlas_range = [vk::AccelerationStructureBuildRangeInfoKHR::default().primitive_count(1)];
                rec.barrier();
                // SAFETY: every buffer and structure named in the infos is live
                // until the submission finished; the barrier orders TLAS after BLAS.
                unsafe {
                    loader.cmd_build_acceleration_structures(rec.cmd, std::slice::from_ref(&blas_info), &[&blas_range])
                };
                rec.barrier();
                // SAFETY: as above.
                unsafe {
                    loader.cmd_build_acceleration_structures(rec.cmd, std::slice::from_ref(&tlas_info), &[&tlas_range])
                };
                Ok(())
            })
        })?;
        accel.build_ms = report.timings.first().map(|t| t.gpu_ms);
        buffers.extend(blas_bufs);
        buffers.push(inst_buf);
        buffers.extend(tlas_bufs);
        accel._buffers = buffers;
        Ok(accel)
    }

    /// The top-level structure, for a `Bind::Accel`.
    pub fn tlas(&self) -> vk::AccelerationStructureKHR {
        self.tlas
    }
}

/// Sizes, storage and scratch for one structure of `level` over `geoms`
/// (`count` primitives), and the structure itself: returns it with the build
/// info (destination and aligned scratch filled in) and the two buffers,
/// which must live until the build finished.
fn prepare<'g>(
    ctx: &Arc<Context>,
    loader: &ash::khr::acceleration_structure::Device,
    name: &str,
    level: vk::AccelerationStructureTypeKHR,
    geoms: &'g [vk::AccelerationStructureGeometryKHR<'g>],
    count: u32,
) -> GpuResult<(vk::AccelerationStructureKHR, vk::AccelerationStructureBuildGeometryInfoKHR<'g>, [Buffer; 2])> {
    let info = vk::AccelerationStructureBuildGeometryInfoKHR::default()
        .ty(level)
        .flags(vk::BuildAccelerationStructureFlagsKHR::PREFER_FAST_TRACE)
        .mode(vk::BuildAccelerationStructureModeKHR::BUILD)
        .geometries(geoms);
    let mut sizes = vk::AccelerationStructureBuildSizesInfoKHR::default();
    // SAFETY: valid build info; queries sizes only.
    unsafe {
        loader.get_acceleration_structure_build_sizes(
            vk::AccelerationStructureBuildTypeKHR::DEVICE,
            &info,
            &[count],
            &mut sizes,
        )
    };
    let storage = Buffer::new(ctx, name, sizes.acceleration_structure_size, MemoryKind::Device, AS_STORAGE)?;
    let align = ctx.scratch_alignment;
    let scratch = Buffer::new(
        ctx,
        &format!("{name}_scratch"),
        sizes.build_scratch_size + align,
        MemoryKind::Device,
        vk::BufferUsageFlags::empty(),
    )?;
    let scratch_address = align_up(scratch.device_address()?, align);
    let create = vk::AccelerationStructureCreateInfoKHR::default()
        .buffer(storage.raw)
        .size(sizes.acceleration_structure_size)
        .ty(level);
    // SAFETY: the buffer has AS storage usage and room for the structure;
    // nothing can fail between here and the caller taking ownership.
    let handle = unsafe { loader.create_acceleration_structure(&create, None) }
        .map_err(GpuError::vk(format!("vkCreateAccelerationStructureKHR '{name}'")))?;
    ctx.set_name(handle, name);
    let info = info
        .dst_acceleration_structure(handle)
        .scratch_data(vk::DeviceOrHostAddressKHR { device_address: scratch_address });
    Ok((handle, info, [storage, scratch]))
}

impl Drop for Accel {
    fn drop(&mut self) {
        if self.ctx.lost.load(std::sync::atomic::Ordering::SeqCst) {
            return;
        }
        if let Some(loader) = &self.ctx.accel {
            // SAFETY: submissions are synchronous; nothing uses the structures now.
            unsafe {
                loader.destroy_acceleration_structure(self.tlas, None);
                loader.destroy_acceleration_structure(self.blas, None);
            }
        }
    }
}
