//! Buffers, the storage image and sampled images, each with its own
//! dedicated allocation: the renderer holds a handful of long-lived
//! resources, so a general-purpose allocator would add nothing but code.

use std::ptr::NonNull;
use std::sync::Arc;

use ash::vk;

use super::context::SHARED_MEMORY;
use super::host_memory::HostAllocation;
use super::{Call, Device, VkError, VkResult};

/// Where a buffer's memory lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MemoryLocation {
    /// Device-local, for the GPU alone.
    Device,
    /// Host-visible and coherent (cached where possible), mapped for reading.
    Readback,
    /// Host-visible and coherent (device-local where possible), mapped for writing.
    Upload,
    /// Device-local, host-visible, coherent and cached at once, mapped: the
    /// GPU writes and the host reads the same memory, with no copy between.
    /// Host memory the crate maps itself where the device imports it
    /// (VK_EXT_external_memory_host: faulted in, on huge pages), else such a
    /// memory type. Only devices for which [`Device::shares_memory`] holds
    /// have it; elsewhere the allocation fails with [`VkError::NoMemoryType`].
    Shared,
}

/// Allocates memory for one resource and counts it against the device's
/// limit; `release` gives the bytes back when the memory is freed.
fn allocate(
    device: &Device,
    requirements: vk::MemoryRequirements,
    location: MemoryLocation,
) -> VkResult<vk::DeviceMemory> {
    let (required, preferred, wanted) = match location {
        MemoryLocation::Device => (
            vk::MemoryPropertyFlags::DEVICE_LOCAL,
            vk::MemoryPropertyFlags::DEVICE_LOCAL,
            "device-local",
        ),
        MemoryLocation::Readback => (
            vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT,
            vk::MemoryPropertyFlags::HOST_CACHED,
            "host-visible and coherent",
        ),
        MemoryLocation::Upload => (
            vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT,
            vk::MemoryPropertyFlags::DEVICE_LOCAL,
            "host-visible and coherent",
        ),
        MemoryLocation::Shared => (
            SHARED_MEMORY,
            SHARED_MEMORY,
            "device-local, host-visible, coherent and cached",
        ),
    };
    let type_index = device
        .memory_type(requirements.memory_type_bits, required, preferred)
        .or_else(|| {
            // Some devices expose no device-local type for a resource; any type works.
            (location == MemoryLocation::Device)
                .then(|| {
                    device.memory_type(
                        requirements.memory_type_bits,
                        vk::MemoryPropertyFlags::empty(),
                        preferred,
                    )
                })
                .flatten()
        })
        .ok_or(VkError::NoMemoryType { wanted })?;
    let info = vk::MemoryAllocateInfo::default()
        .allocation_size(requirements.size)
        .memory_type_index(type_index);
    allocate_counted(device, &info)
}

/// `vkAllocateMemory` of `info`, its bytes counted against the device's limit.
fn allocate_counted(
    device: &Device,
    info: &vk::MemoryAllocateInfo<'_>,
) -> VkResult<vk::DeviceMemory> {
    let bytes = info.allocation_size;
    let out_of_memory = |result| VkError::OutOfMemory {
        bytes,
        in_use: device.memory_in_use(),
        limit: device.memory_limit(),
        result,
    };
    if !device.reserve_memory(bytes) {
        return Err(out_of_memory(vk::Result::ERROR_OUT_OF_DEVICE_MEMORY));
    }
    // SAFETY: the device is alive, and `info` names one of its memory types
    // and any import the caller keeps alive beyond the memory.
    unsafe { device.raw.allocate_memory(info, None) }.map_err(|result| {
        device.release_memory(bytes);
        match result {
            vk::Result::ERROR_OUT_OF_DEVICE_MEMORY | vk::Result::ERROR_OUT_OF_HOST_MEMORY => {
                out_of_memory(result)
            }
            result => VkError::Call {
                call: "vkAllocateMemory",
                result,
            },
        }
    })
}

/// Device memory made from `host`, for a resource with `requirements`; the
/// caller keeps `host` alive until the memory is freed.
fn import_host_memory(
    device: &Device,
    host: &HostAllocation,
    requirements: vk::MemoryRequirements,
) -> VkResult<vk::DeviceMemory> {
    let import = device
        .host_import
        .as_ref()
        .expect("only devices with the extension import host memory");
    if !(host.pointer() as u64).is_multiple_of(import.alignment)
        || !host.bytes().is_multiple_of(import.alignment)
    {
        return Err(VkError::Unsupported(format!(
            "host memory at {:p} ({} bytes) is not aligned to the {} bytes the device imports at",
            host.pointer(),
            host.bytes(),
            import.alignment
        )));
    }
    let handle_type = vk::ExternalMemoryHandleTypeFlags::HOST_ALLOCATION_EXT;
    let mut properties = vk::MemoryHostPointerPropertiesEXT::default();
    // SAFETY: the extension is enabled on this device, the pointer is a
    // live host allocation aligned as the device asks, and `properties` is
    // a valid output structure.
    unsafe {
        (import.loader.fp().get_memory_host_pointer_properties_ext)(
            device.raw.handle(),
            handle_type,
            host.pointer().cast_const().cast(),
            &mut properties,
        )
    }
    .result()
    .call("vkGetMemoryHostPointerPropertiesEXT")?;
    let type_index = device
        .memory_type(
            requirements.memory_type_bits & properties.memory_type_bits,
            SHARED_MEMORY,
            SHARED_MEMORY,
        )
        .ok_or(VkError::NoMemoryType {
            wanted: "device-local, host-visible, coherent and cached, importable from host memory",
        })?;
    let mut imported = vk::ImportMemoryHostPointerInfoEXT::default()
        .handle_type(handle_type)
        .host_pointer(host.pointer().cast());
    let info = vk::MemoryAllocateInfo::default()
        .allocation_size(host.bytes())
        .memory_type_index(type_index)
        .push_next(&mut imported);
    allocate_counted(device, &info)
}

/// A buffer and the memory bound to it, mapped for its lifetime unless it
/// lives in [`MemoryLocation::Device`]. `Drop` unmaps, destroys the buffer and
/// frees the memory, and gives the bytes back to the device's count.
pub struct Buffer {
    device: Arc<Device>,
    pub(super) raw: vk::Buffer,
    memory: vk::DeviceMemory,
    memory_bytes: u64,
    size: u64,
    mapped: Option<NonNull<u8>>,
    /// The host memory `memory` was imported from: a field drops after
    /// `Drop::drop` has freed the device memory, as the import requires.
    host: Option<HostAllocation>,
}

// SAFETY: the mapped pointer is only dereferenced through `&mut self`, and
// Vulkan buffer and memory handles may be used from any thread.
unsafe impl Send for Buffer {}
// SAFETY: as above; `&self` methods never touch the mapping.
unsafe impl Sync for Buffer {}

impl Buffer {
    /// A buffer of `size` bytes (above 0) for `usage`, its memory allocated from
    /// `location` and counted against the device's memory limit. Fails with
    /// [`VkError::Unsupported`] for 0 bytes, [`VkError::NoMemoryType`] when no
    /// memory type suits, [`VkError::OutOfMemory`] when the driver or the limit
    /// refuses.
    pub fn new(
        device: &Arc<Device>,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> VkResult<Self> {
        if size == 0 {
            // vkCreateBuffer's size must be above 0.
            return Err(VkError::Unsupported(
                "a buffer of 0 bytes cannot be created".into(),
            ));
        }
        let import = location == MemoryLocation::Shared && device.host_import.is_some();
        let mut external = vk::ExternalMemoryBufferCreateInfo::default()
            .handle_types(vk::ExternalMemoryHandleTypeFlags::HOST_ALLOCATION_EXT);
        let mut info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        if import {
            info = info.push_next(&mut external);
        }
        // SAFETY: the device is alive and `info` is fully initialised.
        let raw = unsafe { device.raw.create_buffer(&info, None) }.call("vkCreateBuffer")?;
        // From here on `Drop` frees whatever has been created.
        let mut buffer = Self {
            device: Arc::clone(device),
            raw,
            memory: vk::DeviceMemory::null(),
            memory_bytes: 0,
            size,
            mapped: None,
            host: None,
        };
        // SAFETY: raw is a live buffer of this device.
        let requirements = unsafe { device.raw.get_buffer_memory_requirements(raw) };
        if import {
            let alignment = device.host_import.as_ref().map_or(1, |i| i.alignment);
            let host = HostAllocation::new(requirements.size.max(size), alignment)?;
            buffer.memory = import_host_memory(device, &host, requirements)?;
            buffer.memory_bytes = host.bytes();
            buffer.host = Some(host);
        } else {
            buffer.memory = allocate(device, requirements, location)?;
            buffer.memory_bytes = requirements.size;
        }
        // SAFETY: the memory was allocated for this buffer's requirements and is unbound.
        unsafe { device.raw.bind_buffer_memory(raw, buffer.memory, 0) }
            .call("vkBindBufferMemory")?;
        if location != MemoryLocation::Device {
            // SAFETY: the memory is host-visible and not mapped yet.
            let pointer = unsafe {
                device.raw.map_memory(
                    buffer.memory,
                    0,
                    vk::WHOLE_SIZE,
                    vk::MemoryMapFlags::empty(),
                )
            }
            .call("vkMapMemory")?;
            buffer.mapped = NonNull::new(pointer.cast::<u8>());
        }
        Ok(buffer)
    }

    /// Names the buffer and its memory for validation messages and capture tools.
    pub fn named(self, name: &str) -> Self {
        self.device.set_name(self.raw, name);
        self.device
            .set_name(self.memory, &format!("{name} (memory)"));
        self
    }

    /// The size asked for, in bytes (the allocation may be larger).
    pub fn size(&self) -> u64 {
        self.size
    }

    /// Copies `bytes` to the start of an `Upload` buffer; false if the buffer
    /// is not mapped or too small. `&mut self` rules out concurrent GPU use,
    /// as for [`Buffer::contents`].
    pub fn write(&mut self, bytes: &[u8]) -> bool {
        let Some(pointer) = self.mapped else {
            return false;
        };
        if bytes.len() as u64 > self.size {
            return false;
        }
        // SAFETY: the mapping covers `size` >= bytes.len() bytes of host-coherent
        // memory, and no GPU work touches it while `self` is borrowed mutably.
        unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), pointer.as_ptr(), bytes.len()) };
        true
    }

    /// The buffer's contents, for a mapped buffer. Taking `&mut self` means
    /// no GPU command can be using the buffer while the slice lives, and
    /// `Commands::run` returns only once the GPU has finished.
    pub fn contents(&mut self) -> Option<&[u8]> {
        let pointer = self.mapped?;
        // SAFETY: the mapping covers `size` bytes of host-coherent memory, and no
        // GPU work touches it while `self` is borrowed mutably (see above).
        Some(unsafe { std::slice::from_raw_parts(pointer.as_ptr(), self.size as usize) })
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: the handles belong to this device; GPU work using them has finished
        // (submissions wait for their fence); null handles are ignored by Vulkan.
        unsafe {
            if self.mapped.is_some() {
                self.device.raw.unmap_memory(self.memory);
            }
            self.device.raw.destroy_buffer(self.raw, None);
            self.device.raw.free_memory(self.memory, None);
        }
        self.device.release_memory(self.memory_bytes);
    }
}

/// A 2D `rgba32f` image written by a compute shader and copied out.
pub struct StorageImage {
    device: Arc<Device>,
    pub(super) raw: vk::Image,
    memory: vk::DeviceMemory,
    memory_bytes: u64,
    pub(super) view: vk::ImageView,
    width: u32,
    height: u32,
}

impl StorageImage {
    /// Each texel is four `f32`s: WGSL's `texture_storage_2d<rgba32float, write>`.
    pub const FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;
    /// Bytes per texel of [`Self::FORMAT`].
    pub const BYTES_PER_PIXEL: u64 = 16;

    /// A `width` x `height` image in device-local memory, with a view, for
    /// storage writes and copies out. Errors as for [`Buffer::new`].
    pub fn new(device: &Arc<Device>, width: u32, height: u32) -> VkResult<Self> {
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(Self::FORMAT)
            .extent(vk::Extent3D {
                width,
                height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: the device is alive and `info` is fully initialised.
        let raw = unsafe { device.raw.create_image(&info, None) }.call("vkCreateImage")?;
        let mut image = Self {
            device: Arc::clone(device),
            raw,
            memory: vk::DeviceMemory::null(),
            memory_bytes: 0,
            view: vk::ImageView::null(),
            width,
            height,
        };
        // SAFETY: raw is a live image of this device.
        let requirements = unsafe { device.raw.get_image_memory_requirements(raw) };
        image.memory = allocate(device, requirements, MemoryLocation::Device)?;
        image.memory_bytes = requirements.size;
        // SAFETY: the memory was allocated for this image's requirements and is unbound.
        unsafe { device.raw.bind_image_memory(raw, image.memory, 0) }.call("vkBindImageMemory")?;
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(vk::ImageViewType::TYPE_2D)
            .format(Self::FORMAT)
            .subresource_range(Self::subresource_range());
        // SAFETY: the image is live and bound to memory.
        image.view =
            unsafe { device.raw.create_image_view(&view_info, None) }.call("vkCreateImageView")?;
        Ok(image)
    }

    /// Names the image, its view and its memory for validation messages
    /// and capture tools.
    pub fn named(self, name: &str) -> Self {
        self.device.set_name(self.raw, name);
        self.device.set_name(self.view, &format!("{name} (view)"));
        self.device
            .set_name(self.memory, &format!("{name} (memory)"));
        self
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    pub(super) fn subresource_range() -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            base_mip_level: 0,
            level_count: 1,
            base_array_layer: 0,
            layer_count: 1,
        }
    }
}

impl Drop for StorageImage {
    fn drop(&mut self) {
        // SAFETY: as for Buffer: owned handles, idle, null ones ignored.
        unsafe {
            self.device.raw.destroy_image_view(self.view, None);
            self.device.raw.destroy_image(self.raw, None);
            self.device.raw.free_memory(self.memory, None);
        }
        self.device.release_memory(self.memory_bytes);
    }
}

/// An image the kernel only reads (`texture_2d<f32>` through `textureLoad`
/// or a sampler), uploaded once through a staging buffer and then left in
/// `SHADER_READ_ONLY_OPTIMAL` for every later submission: its upload ends
/// with the barrier that makes the copy visible to compute reads, so the
/// submissions that read it need none.
pub struct SampledImage {
    device: Arc<Device>,
    pub(super) raw: vk::Image,
    memory: vk::DeviceMemory,
    memory_bytes: u64,
    pub(super) view: vk::ImageView,
    width: u32,
    height: u32,
    levels: u32,
}

/// Where a [`SampledImage`]'s levels below level 0 come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MipChain {
    /// The upload gives every level.
    Uploaded,
    /// The upload gives level 0 and the device makes the full chain below
    /// it, down to 1x1, each level blitted from the one above with a linear
    /// filter (half the size: the mean of 2x2 texels for an even side).
    Blitted,
}

/// One mip level of a [`SampledImage`]'s upload: its texels, rows top first.
pub struct ImageLevel<'a> {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `width * height` texels of the image's format, packed.
    pub texels: &'a [u8],
}

impl SampledImage {
    /// A `format` image of `levels` (level 0 first, each half the size of
    /// the one before, as Vulkan's mip chain), uploaded through a staging
    /// buffer in one submission that is waited for up to `timeout`; with
    /// [`MipChain::Blitted`] `levels` is level 0 alone and the device makes
    /// the rest. Fails with [`VkError::Unsupported`] for an empty chain, a
    /// level of the wrong size, an image past the device's dimension limit
    /// or a chain to blit in a format the device cannot blit linearly, and
    /// as [`Buffer::new`] and the submission do.
    pub fn upload(
        device: &Arc<Device>,
        format: vk::Format,
        bytes_per_texel: u64,
        levels: &[ImageLevel<'_>],
        chain: MipChain,
        timeout: std::time::Duration,
    ) -> VkResult<Arc<Self>> {
        let Some(first) = levels.first() else {
            return Err(VkError::Unsupported(
                "a sampled image needs at least one level".into(),
            ));
        };
        let (width, height) = (first.width, first.height);
        let limit = device.info().max_image_dimension_2d;
        if width == 0 || height == 0 || width > limit || height > limit {
            return Err(VkError::Unsupported(format!(
                "a {width}x{height} image does not fit this device, whose images are at most {limit}x{limit}"
            )));
        }
        let image_levels = match chain {
            MipChain::Uploaded => levels.len() as u32,
            MipChain::Blitted => {
                let blits = vk::FormatFeatureFlags::BLIT_SRC
                    | vk::FormatFeatureFlags::BLIT_DST
                    | vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR;
                if levels.len() != 1 || !device.optimal_features(format).contains(blits) {
                    return Err(VkError::Unsupported(format!(
                        "a {format:?} mip chain cannot be blitted from {} given levels on this device",
                        levels.len()
                    )));
                }
                width.max(height).ilog2() + 1
            }
        };
        let mut offsets = Vec::with_capacity(levels.len());
        let mut staged = 0u64;
        for (index, level) in levels.iter().enumerate() {
            let expected = ((width >> index).max(1), (height >> index).max(1));
            let bytes = u64::from(level.width) * u64::from(level.height) * bytes_per_texel;
            if (level.width, level.height) != expected || level.texels.len() as u64 != bytes {
                return Err(VkError::Unsupported(format!(
                    "mip level {index} is {}x{} with {} bytes; the chain needs {}x{} with {bytes}",
                    level.width,
                    level.height,
                    level.texels.len(),
                    expected.0,
                    expected.1,
                )));
            }
            offsets.push(staged);
            // Copies out of a buffer start at multiples of the texel size.
            staged += bytes.next_multiple_of(16);
        }
        let mut staging = Buffer::new(
            device,
            staged,
            vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::Upload,
        )?
        .named("sampled image upload");
        let mut bytes = vec![0u8; staged as usize];
        for (level, offset) in levels.iter().zip(&offsets) {
            bytes[*offset as usize..][..level.texels.len()].copy_from_slice(level.texels);
        }
        if !staging.write(&bytes) {
            return Err(VkError::Unsupported(
                "the staging buffer could not be written".into(),
            ));
        }
        let image = Arc::new(Self::new(device, format, width, height, image_levels)?);
        let regions = levels
            .iter()
            .zip(offsets)
            .enumerate()
            .map(|(index, (level, offset))| UploadRegion {
                offset,
                level: index as u32,
                width: level.width,
                height: level.height,
            })
            .collect();
        let mut commands = super::Commands::new(device)?.named("sampled image upload");
        commands.submit(
            vec![super::GpuCommand::UploadImage {
                staging: Arc::new(staging),
                image: Arc::clone(&image),
                regions,
                blit_below: chain == MipChain::Blitted,
            }],
            "upload a sampled image",
        )?;
        commands.wait(timeout)?;
        Ok(image)
    }

    fn new(
        device: &Arc<Device>,
        format: vk::Format,
        width: u32,
        height: u32,
        levels: u32,
    ) -> VkResult<Self> {
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(format)
            .extent(vk::Extent3D {
                width,
                height,
                depth: 1,
            })
            .mip_levels(levels)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(
                vk::ImageUsageFlags::SAMPLED
                    | vk::ImageUsageFlags::TRANSFER_DST
                    | vk::ImageUsageFlags::TRANSFER_SRC,
            )
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: the device is alive and `info` is fully initialised.
        let raw = unsafe { device.raw.create_image(&info, None) }.call("vkCreateImage")?;
        let mut image = Self {
            device: Arc::clone(device),
            raw,
            memory: vk::DeviceMemory::null(),
            memory_bytes: 0,
            view: vk::ImageView::null(),
            width,
            height,
            levels,
        };
        // SAFETY: raw is a live image of this device.
        let requirements = unsafe { device.raw.get_image_memory_requirements(raw) };
        image.memory = allocate(device, requirements, MemoryLocation::Device)?;
        image.memory_bytes = requirements.size;
        // SAFETY: the memory was allocated for this image's requirements and is unbound.
        unsafe { device.raw.bind_image_memory(raw, image.memory, 0) }.call("vkBindImageMemory")?;
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(vk::ImageViewType::TYPE_2D)
            .format(format)
            .subresource_range(image.subresource_range());
        // SAFETY: the image is live and bound to memory.
        image.view =
            unsafe { device.raw.create_image_view(&view_info, None) }.call("vkCreateImageView")?;
        Ok(image)
    }

    /// Names the image, its view and its memory for validation messages
    /// and capture tools.
    pub fn named(self: Arc<Self>, name: &str) -> Arc<Self> {
        self.device.set_name(self.raw, name);
        self.device.set_name(self.view, &format!("{name} (view)"));
        self.device
            .set_name(self.memory, &format!("{name} (memory)"));
        self
    }

    /// Width of level 0 in texels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height of level 0 in texels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Mip levels.
    pub fn levels(&self) -> u32 {
        self.levels
    }

    pub(super) fn subresource_range(&self) -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            base_mip_level: 0,
            level_count: self.levels,
            base_array_layer: 0,
            layer_count: 1,
        }
    }
}

/// Where one mip level of an upload lies in its staging buffer.
#[derive(Debug, Clone, Copy)]
pub struct UploadRegion {
    /// Byte offset in the staging buffer.
    pub offset: u64,
    /// The mip level written.
    pub level: u32,
    /// Its width in texels.
    pub width: u32,
    /// Its height in texels.
    pub height: u32,
}

impl Drop for SampledImage {
    fn drop(&mut self) {
        // SAFETY: as for Buffer: owned handles, idle, null ones ignored.
        unsafe {
            self.device.raw.destroy_image_view(self.view, None);
            self.device.raw.destroy_image(self.raw, None);
            self.device.raw.free_memory(self.memory, None);
        }
        self.device.release_memory(self.memory_bytes);
    }
}
