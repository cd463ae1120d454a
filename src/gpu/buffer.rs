//! Storage buffers: device-local ones (filled and read through a staging copy)
//! and host-visible ones (mapped). Each holds the `Context` and frees itself in
//! `Drop`; each carries a debug name that shows up in validation messages.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};

use super::context::Context;
use super::error::{GpuError, GpuResult};

/// Where a buffer's memory lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MemoryKind {
    /// Device-local: fastest for shaders; host access goes through a staging copy.
    Device,
    /// Host-visible, written by the host (uploads, small parameter buffers).
    Upload,
    /// Host-visible, read by the host (readbacks).
    Readback,
}

impl MemoryKind {
    fn location(self) -> MemoryLocation {
        match self {
            MemoryKind::Device => MemoryLocation::GpuOnly,
            MemoryKind::Upload => MemoryLocation::CpuToGpu,
            MemoryKind::Readback => MemoryLocation::GpuToCpu,
        }
    }
}

pub struct Buffer {
    ctx: Arc<Context>,
    pub(crate) raw: vk::Buffer,
    allocation: Option<Allocation>,
    /// Size the caller asked for; the Vulkan buffer is at least 16 bytes, since
    /// a zero-sized buffer is invalid and empty inputs (no segments) are legal.
    len: u64,
    kind: MemoryKind,
    name: String,
}

impl Buffer {
    /// A storage buffer of `len` bytes (usable as transfer source and destination
    /// too), plus `extra_usage` (e.g. acceleration-structure build input).
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        len: u64,
        kind: MemoryKind,
        extra_usage: vk::BufferUsageFlags,
    ) -> GpuResult<Buffer> {
        let max = ctx.info().max_storage_buffer_range as u64;
        if len > max {
            return Err(GpuError::Limit(format!(
                "buffer '{name}' needs {len} bytes, more than the device's {max}-byte storage buffer limit"
            )));
        }
        let mut usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::TRANSFER_DST
            | extra_usage;
        if ctx.info().buffer_device_address {
            usage |= vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        }
        let info =
            vk::BufferCreateInfo::default().size(len.max(16)).usage(usage).sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: a valid create info on a live device.
        let raw = unsafe { ctx.device.create_buffer(&info, None) }
            .map_err(GpuError::vk(format!("vkCreateBuffer '{name}'")))?;
        ctx.set_name(raw, name);
        // SAFETY: `raw` is a live buffer of this device.
        let requirements = unsafe { ctx.device.get_buffer_memory_requirements(raw) };
        let allocation =
            ctx.allocator.lock().map_err(|_| GpuError::Internal("allocator lock poisoned".into()))?.allocate(
                &AllocationCreateDesc {
                    name,
                    requirements,
                    location: kind.location(),
                    linear: true,
                    allocation_scheme: AllocationScheme::GpuAllocatorManaged,
                },
            );
        let allocation = match allocation {
            Ok(a) => a,
            Err(source) => {
                // SAFETY: the buffer is unused and unbound.
                unsafe { ctx.device.destroy_buffer(raw, None) };
                return Err(GpuError::Alloc { what: format!("buffer '{name}' ({len} bytes)"), source });
            }
        };
        // SAFETY: the allocation fits the buffer's requirements and is bound once.
        let bound = unsafe { ctx.device.bind_buffer_memory(raw, allocation.memory(), allocation.offset()) };
        let buffer = Buffer { ctx: ctx.clone(), raw, allocation: Some(allocation), len, kind, name: name.to_owned() };
        bound.map_err(GpuError::vk(format!("vkBindBufferMemory '{name}'")))?;
        Ok(buffer)
    }

    /// A buffer holding `data`, in the given memory.
    pub fn from_slice<T: bytemuck::Pod>(
        ctx: &Arc<Context>,
        name: &str,
        data: &[T],
        kind: MemoryKind,
        extra_usage: vk::BufferUsageFlags,
    ) -> GpuResult<Buffer> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let mut b = Buffer::new(ctx, name, bytes.len() as u64, kind, extra_usage)?;
        b.write(bytes)?;
        Ok(b)
    }

    pub fn len(&self) -> u64 {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn kind(&self) -> MemoryKind {
        self.kind
    }
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The buffer's GPU address (for acceleration-structure builds).
    pub fn device_address(&self) -> GpuResult<vk::DeviceAddress> {
        if !self.ctx.info().buffer_device_address {
            return Err(GpuError::Internal("buffer device address is not supported".into()));
        }
        let info = vk::BufferDeviceAddressInfo::default().buffer(self.raw);
        // SAFETY: the buffer was created with SHADER_DEVICE_ADDRESS usage.
        Ok(unsafe { self.ctx.device.get_buffer_device_address(&info) })
    }

    /// The device address as shaders hold it (`uvec2`: low, high word), for
    /// arrays read through buffer references.
    pub fn shader_address(&self) -> GpuResult<[u32; 2]> {
        let a = self.device_address()?;
        Ok([a as u32, (a >> 32) as u32])
    }

    /// Overwrites the start of the buffer with `data`: a memcpy for host-visible
    /// memory, a staging copy for device memory.
    pub fn write(&mut self, data: &[u8]) -> GpuResult<()> {
        if data.len() as u64 > self.len {
            return Err(GpuError::Internal(format!(
                "{} bytes written into buffer '{}' of {}",
                data.len(),
                self.name,
                self.len
            )));
        }
        if data.is_empty() {
            return Ok(());
        }
        if let Some(mapped) = self.allocation.as_mut().and_then(|a| a.mapped_slice_mut()) {
            mapped[..data.len()].copy_from_slice(data);
            return Ok(());
        }
        let mut staging = Buffer::new(
            &self.ctx,
            &format!("{}.upload", self.name),
            data.len() as u64,
            MemoryKind::Upload,
            vk::BufferUsageFlags::empty(),
        )?;
        staging.write(data)?;
        let ctx = self.ctx.clone();
        ctx.submit(&format!("upload '{}'", self.name), |rec| {
            rec.copy_buffer(&staging, self, data.len() as u64);
            Ok(())
        })?;
        Ok(())
    }

    /// Reads the whole buffer back to the host.
    pub fn read(&self) -> GpuResult<Vec<u8>> {
        if self.len == 0 {
            return Ok(Vec::new());
        }
        if let Some(mapped) = self.allocation.as_ref().and_then(|a| a.mapped_slice()) {
            return Ok(mapped[..self.len as usize].to_vec());
        }
        let staging = Buffer::new(
            &self.ctx,
            &format!("{}.readback", self.name),
            self.len,
            MemoryKind::Readback,
            vk::BufferUsageFlags::empty(),
        )?;
        self.ctx.submit(&format!("read back '{}'", self.name), |rec| {
            rec.copy_buffer(self, &staging, self.len);
            Ok(())
        })?;
        staging.read()
    }

    /// Reads the buffer back as a vector of `T` (the length must divide evenly).
    pub fn read_as<T: bytemuck::Pod>(&self) -> GpuResult<Vec<T>> {
        let bytes = self.read()?;
        if bytes.len() % std::mem::size_of::<T>() != 0 {
            return Err(GpuError::Internal(format!("buffer '{}' is not a whole number of elements", self.name)));
        }
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        if self.ctx.lost.load(std::sync::atomic::Ordering::SeqCst) {
            return;
        }
        // SAFETY: submissions are synchronous, so the GPU no longer uses the buffer.
        unsafe { self.ctx.device.destroy_buffer(self.raw, None) };
        if let Some(a) = self.allocation.take()
            && let Ok(mut alloc) = self.ctx.allocator.lock()
        {
            let _ = alloc.free(a);
        }
    }
}
