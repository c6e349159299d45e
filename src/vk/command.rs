//! One-shot submissions: record a short list of commands, submit, and later
//! wait on a fence with a timeout. Each command says how it uses its
//! resources, and the barriers between commands follow from those uses
//! (`sync`), not from the order the list happens to have. A submission holds a reference to every
//! resource it names until its wait (or the drop of its `Commands`) has seen
//! the GPU finish, so no resource can be freed, or mapped memory read, while
//! still in use; meanwhile the host is free to work on something else.

use std::sync::Arc;
use std::time::Duration;

use ash::vk;

use super::sync::{CommandBarriers, Hazards, Resource, Use};
use super::{
    Binding, Buffer, Call, ComputePipeline, DescriptorSet, Device, SampledImage, StorageImage,
    UploadRegion, VkError, VkResult,
};

/// A command of a submission. The barriers before it come from the last use
/// of each resource it names; a storage image's contents start undefined in
/// each submission.
pub enum GpuCommand {
    /// Binds, pushes constants and dispatches, between two timestamps.
    Dispatch {
        /// The pipeline to bind.
        pipeline: Arc<ComputePipeline>,
        /// Its descriptor set, bound at set 0.
        descriptors: Arc<DescriptorSet>,
        /// Bytes for the pipeline's push-constant range, from offset 0.
        push_constants: Vec<u8>,
        /// Workgroups to dispatch along x, y and z.
        workgroups: [u32; 3],
    },
    /// Copies the top-left `width x height` texels.
    CopyImageToBuffer {
        /// The image read, as an earlier command of the submission wrote it.
        image: Arc<StorageImage>,
        /// The destination, packed rows of [`StorageImage::BYTES_PER_PIXEL`] texels, top row first.
        buffer: Arc<Buffer>,
        /// Texels per row to copy.
        width: u32,
        /// Rows to copy.
        height: u32,
    },
    /// Copies a staging buffer into the levels of a sampled image, blits
    /// the rest where asked, and leaves it ready for compute reads (see
    /// [`SampledImage`]).
    UploadImage {
        /// The texels, each level at its region's offset.
        staging: Arc<Buffer>,
        /// The image written, fresh.
        image: Arc<SampledImage>,
        /// One region per level given.
        regions: Vec<UploadRegion>,
        /// Every level after the given ones is blitted, linearly, from the
        /// one above it (`MipChain::Blitted`).
        blit_below: bool,
    },
    /// Copies the first `size` bytes.
    CopyBuffer {
        /// The buffer read.
        src: Arc<Buffer>,
        /// The buffer written.
        dst: Arc<Buffer>,
        /// Bytes to copy, from offset 0 of both.
        size: u64,
    },
}

/// A submission the GPU may still be working on.
struct Pending {
    /// Keeps every resource the commands name alive until the fence signals.
    commands: Vec<GpuCommand>,
    what: String,
    timed: bool,
    counted: bool,
}

/// What the GPU measured of a finished submission, where the device can.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Finished {
    /// Timestamps around the first dispatch.
    pub gpu: Option<Duration>,
    /// Compute shader invocations of all its dispatches (a pipeline
    /// statistics query).
    pub invocations: Option<u64>,
}

impl GpuCommand {
    /// The command-buffer region's label.
    fn label(&self) -> &'static str {
        match self {
            GpuCommand::Dispatch { .. } => "dispatch",
            GpuCommand::CopyImageToBuffer { .. } => "copy image to buffer",
            GpuCommand::UploadImage { .. } => "upload image",
            GpuCommand::CopyBuffer { .. } => "copy buffer",
        }
    }

    /// How the command uses each resource it names.
    fn uses(&self) -> Vec<(Resource, Use)> {
        type Stage = vk::PipelineStageFlags;
        type Access = vk::AccessFlags;
        match self {
            GpuCommand::Dispatch { descriptors, .. } => descriptors
                .bindings
                .iter()
                .filter_map(|binding| match binding {
                    Binding::StorageImage(image) => Some((
                        Resource::Image(image.raw, 1),
                        Use::image(
                            Stage::COMPUTE_SHADER,
                            Access::SHADER_WRITE,
                            vk::ImageLayout::GENERAL,
                        ),
                    )),
                    // A storage buffer may be written: nothing says which a kernel does.
                    Binding::StorageBuffer(buffer) => Some((
                        Resource::Buffer(buffer.raw),
                        Use::buffer(
                            Stage::COMPUTE_SHADER,
                            Access::SHADER_READ | Access::SHADER_WRITE,
                        ),
                    )),
                    Binding::UniformBuffer(buffer) => Some((
                        Resource::Buffer(buffer.raw),
                        Use::buffer(Stage::COMPUTE_SHADER, Access::UNIFORM_READ),
                    )),
                    // Written once, by its upload, which ends with the
                    // barrier every later read needs.
                    Binding::SampledImage(_) | Binding::SampledImages(_) | Binding::Sampler(_) => {
                        None
                    }
                })
                .collect(),
            GpuCommand::CopyImageToBuffer { image, buffer, .. } => vec![
                (
                    Resource::Image(image.raw, 1),
                    Use::image(
                        Stage::TRANSFER,
                        Access::TRANSFER_READ,
                        vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    ),
                ),
                (
                    Resource::Buffer(buffer.raw),
                    Use::buffer(Stage::TRANSFER, Access::TRANSFER_WRITE),
                ),
            ],
            GpuCommand::UploadImage { staging, image, .. } => vec![
                (
                    Resource::Buffer(staging.raw),
                    Use::buffer(Stage::TRANSFER, Access::TRANSFER_READ),
                ),
                (
                    Resource::Image(image.raw, image.levels()),
                    Use::image(
                        Stage::TRANSFER,
                        Access::TRANSFER_WRITE,
                        vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    ),
                ),
            ],
            GpuCommand::CopyBuffer { src, dst, .. } => vec![
                (
                    Resource::Buffer(src.raw),
                    Use::buffer(Stage::TRANSFER, Access::TRANSFER_READ),
                ),
                (
                    Resource::Buffer(dst.raw),
                    Use::buffer(Stage::TRANSFER, Access::TRANSFER_WRITE),
                ),
            ],
        }
    }
}

/// How long a submission past its timeout may go on before it is abandoned.
fn abandon_after(timeout: Duration) -> Duration {
    timeout.clamp(Duration::from_secs(1), Duration::from_secs(30))
}

/// A submission left pending by an error is waited for this long on drop.
const DROP_TIMEOUT: Duration = Duration::from_secs(60);

fn nanos(duration: Duration) -> u64 {
    u64::try_from(duration.as_nanos()).unwrap_or(u64::MAX)
}

/// A command pool with one reusable command buffer, its fence, a
/// two-entry timestamp query pool and a pipeline statistics query.
pub struct Commands {
    device: Arc<Device>,
    pool: vk::CommandPool,
    buffer: vk::CommandBuffer,
    fence: vk::Fence,
    timestamps: vk::QueryPool,
    statistics: vk::QueryPool,
    pending: Option<Pending>,
    /// The fence may still be signalled: its reset after a wait failed, so
    /// the next submission resets it first.
    fence_signalled: bool,
    /// A submission never finished, so its handles may still be in use and
    /// are leaked rather than destroyed.
    abandoned: bool,
}

impl Commands {
    /// A command pool and buffer for `device`'s compute queue, with their fence
    /// and query pools. Fails only as the Vulkan calls do.
    pub fn new(device: &Arc<Device>) -> VkResult<Self> {
        // The pool holds this one buffer, so it is reset as a whole.
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(device.queue_family)
            .flags(vk::CommandPoolCreateFlags::TRANSIENT);
        // SAFETY: the device is alive; the queue family exists.
        let pool = unsafe { device.raw.create_command_pool(&pool_info, None) }
            .call("vkCreateCommandPool")?;
        let mut commands = Self {
            device: Arc::clone(device),
            pool,
            buffer: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            timestamps: vk::QueryPool::null(),
            statistics: vk::QueryPool::null(),
            pending: None,
            fence_signalled: false,
            abandoned: false,
        };
        let alloc_info = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool is live.
        commands.buffer = unsafe { device.raw.allocate_command_buffers(&alloc_info) }
            .call("vkAllocateCommandBuffers")?[0];
        // SAFETY: the device is alive.
        commands.fence = unsafe {
            device
                .raw
                .create_fence(&vk::FenceCreateInfo::default(), None)
        }
        .call("vkCreateFence")?;
        if device.info().timestamp_valid_bits > 0 {
            let query_info = vk::QueryPoolCreateInfo::default()
                .query_type(vk::QueryType::TIMESTAMP)
                .query_count(2);
            // SAFETY: the device is alive and its compute queue supports timestamps.
            commands.timestamps = unsafe { device.raw.create_query_pool(&query_info, None) }
                .call("vkCreateQueryPool")?;
        }
        if device.pipeline_statistics {
            let query_info = vk::QueryPoolCreateInfo::default()
                .query_type(vk::QueryType::PIPELINE_STATISTICS)
                .pipeline_statistics(vk::QueryPipelineStatisticFlags::COMPUTE_SHADER_INVOCATIONS)
                .query_count(1);
            // SAFETY: the device is alive with pipelineStatisticsQuery enabled.
            commands.statistics = unsafe { device.raw.create_query_pool(&query_info, None) }
                .call("vkCreateQueryPool")?;
        }
        Ok(commands)
    }

    /// Names the pool, buffer, fence and query pool for validation messages
    /// and capture tools.
    pub fn named(self, name: &str) -> Self {
        let device = &self.device;
        device.set_name(self.pool, &format!("{name} (command pool)"));
        device.set_name(self.buffer, &format!("{name} (command buffer)"));
        device.set_name(self.fence, &format!("{name} (fence)"));
        if self.timestamps != vk::QueryPool::null() {
            device.set_name(self.timestamps, &format!("{name} (timestamps)"));
        }
        if self.statistics != vk::QueryPool::null() {
            device.set_name(self.statistics, &format!("{name} (pipeline statistics)"));
        }
        self
    }

    /// Records `commands` and submits them without waiting; `wait` ends the
    /// submission. Fails if the previous one was not waited for.
    pub fn submit(&mut self, commands: Vec<GpuCommand>, what: &str) -> VkResult<()> {
        if self.abandoned {
            return Err(VkError::Abandoned);
        }
        if self.pending.is_some() {
            return Err(VkError::Unsupported(format!(
                "{what}: submitted while the previous submission is still pending"
            )));
        }
        let mut hazards = Hazards::default();
        let barriers = commands
            .iter()
            .map(|command| hazards.before(&command.uses()))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| {
                VkError::Unsupported(format!(
                    "{what}: a command reads a storage image that no earlier command of the submission wrote"
                ))
            })?;
        let device = &self.device.raw;
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        // SAFETY: the pool's only buffer is not pending (every earlier
        // submission was waited for).
        unsafe {
            device
                .reset_command_pool(self.pool, vk::CommandPoolResetFlags::empty())
                .call("vkResetCommandPool")?;
            device
                .begin_command_buffer(self.buffer, &begin)
                .call("vkBeginCommandBuffer")?;
        }
        let timed = self.timestamps != vk::QueryPool::null();
        if timed {
            // SAFETY: recording; the query pool is live and has two queries.
            unsafe { device.cmd_reset_query_pool(self.buffer, self.timestamps, 0, 2) };
        }
        let mut wrote_timestamps = false;
        let dispatches = commands
            .iter()
            .filter(|c| matches!(c, GpuCommand::Dispatch { .. }))
            .count();
        let counted = self.statistics != vk::QueryPool::null() && dispatches > 0;
        // SAFETY (labels and query): recording; each region and the query
        // are closed below.
        unsafe {
            self.device.begin_label(self.buffer, what);
            if counted {
                device.cmd_reset_query_pool(self.buffer, self.statistics, 0, 1);
            }
        }
        let mut dispatched = 0;
        for (command, barriers) in commands.iter().zip(&barriers) {
            let dispatch = matches!(command, GpuCommand::Dispatch { .. });
            // SAFETY: recording; every handle is live, held by `commands`;
            // the query spans the first dispatch to the last.
            unsafe {
                self.device.begin_label(self.buffer, command.label());
                self.record_barriers(barriers);
                if counted && dispatch && dispatched == 0 {
                    device.cmd_begin_query(
                        self.buffer,
                        self.statistics,
                        0,
                        vk::QueryControlFlags::empty(),
                    );
                }
                self.record(command, &mut wrote_timestamps);
                if dispatch {
                    dispatched += 1;
                    if counted && dispatched == dispatches {
                        device.cmd_end_query(self.buffer, self.statistics, 0);
                    }
                }
                self.device.end_label(self.buffer);
            }
        }
        // SAFETY: the region opened above.
        unsafe { self.device.end_label(self.buffer) };
        if let Some((stages, writes)) = hazards.host_reads_after() {
            let host_barrier = vk::MemoryBarrier::default()
                .src_access_mask(writes)
                .dst_access_mask(vk::AccessFlags::HOST_READ);
            // SAFETY: recording; makes the buffer writes visible to host reads after the fence.
            unsafe {
                device.cmd_pipeline_barrier(
                    self.buffer,
                    stages,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &[host_barrier],
                    &[],
                    &[],
                )
            };
        }
        // SAFETY: recording.
        unsafe {
            device
                .end_command_buffer(self.buffer)
                .call("vkEndCommandBuffer")?;
        }

        let buffers = [self.buffer];
        let submit = vk::SubmitInfo::default().command_buffers(&buffers);
        self.reset_signalled_fence()?;
        // SAFETY: the buffer is fully recorded and the fence unsignalled
        // (reset after each wait, or just above).
        unsafe { self.device.submit(&[submit], self.fence) }?;
        self.pending = Some(Pending {
            commands,
            what: what.to_owned(),
            timed: timed && wrote_timestamps,
            counted,
        });
        Ok(())
    }

    /// Resets the fence where a reset failed after the last wait: it must
    /// not go to a new submission signalled.
    fn reset_signalled_fence(&mut self) -> VkResult<()> {
        if self.fence_signalled {
            // SAFETY: nothing is pending on the fence.
            unsafe { self.device.raw.reset_fences(&[self.fence]) }.call("vkResetFences")?;
            self.fence_signalled = false;
        }
        Ok(())
    }

    /// Waits up to `timeout` for the pending submission and releases its
    /// resources; returns what the GPU measured of it. With nothing
    /// pending, returns at once.
    pub fn wait(&mut self, timeout: Duration) -> VkResult<Finished> {
        let Some(pending) = self.pending.take() else {
            return Ok(Finished::default());
        };
        let device = &self.device.raw;
        // SAFETY: the fence is live and was just submitted.
        let waited = unsafe { device.wait_for_fences(&[self.fence], true, nanos(timeout)) };
        if let Err(result) = waited {
            // The borrowed resources must outlive the GPU's use of them, so even
            // after a timeout give the GPU time to finish (a driver watchdog ends
            // a hung dispatch with VK_ERROR_DEVICE_LOST).
            let still_running = result == vk::Result::TIMEOUT
                // SAFETY: as above.
                && unsafe {
                    device.wait_for_fences(&[self.fence], true, nanos(abandon_after(timeout)))
                } == Err(vk::Result::TIMEOUT);
            if still_running {
                // Freeing what the GPU may still write would be undefined: leak
                // the submission's resources, and through them the device and
                // instance, and refuse further work.
                self.abandoned = true;
                std::mem::forget(pending.commands);
                std::mem::forget(Arc::clone(&self.device));
                return Err(VkError::Timeout {
                    what: pending.what,
                    timeout,
                    abandoned: Some(abandon_after(timeout)),
                });
            }
            let _ = self.device.wait_queue_idle();
            // SAFETY: nothing is pending on the fence any more.
            self.fence_signalled = unsafe { device.reset_fences(&[self.fence]) }.is_err();
            return Err(match result {
                vk::Result::TIMEOUT => VkError::Timeout {
                    what: pending.what,
                    timeout,
                    abandoned: None,
                },
                other => VkError::Call {
                    call: "vkWaitForFences",
                    result: other,
                },
            });
        }
        // SAFETY: the fence is signalled and no longer in use.
        self.fence_signalled = true;
        unsafe { device.reset_fences(&[self.fence]) }.call("vkResetFences")?;
        self.fence_signalled = false;

        drop(pending.commands);
        let invocations = if pending.counted {
            let mut counts = [0u64; 1];
            // SAFETY: the query was written by the finished submission.
            unsafe {
                device.get_query_pool_results(
                    self.statistics,
                    0,
                    &mut counts,
                    vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                )
            }
            .call("vkGetQueryPoolResults")?;
            Some(counts[0])
        } else {
            None
        };
        if !pending.timed {
            return Ok(Finished {
                gpu: None,
                invocations,
            });
        }
        let mut ticks = [0u64; 2];
        // SAFETY: both queries were written by the finished submission.
        unsafe {
            device.get_query_pool_results(
                self.timestamps,
                0,
                &mut ticks,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .call("vkGetQueryPoolResults")?;
        let info = self.device.info();
        let mask = if info.timestamp_valid_bits >= 64 {
            u64::MAX
        } else {
            (1u64 << info.timestamp_valid_bits) - 1
        };
        let elapsed_ticks = (ticks[1] & mask).wrapping_sub(ticks[0] & mask) & mask;
        let nanos = elapsed_ticks as f64 * info.timestamp_period_ns;
        Ok(Finished {
            gpu: Some(Duration::from_nanos(nanos as u64)),
            invocations,
        })
    }

    /// # Safety
    /// `self.buffer` must be recording and every resource in `barriers` live.
    unsafe fn record_barriers(&self, barriers: &CommandBarriers) {
        if barriers.barriers.is_empty() {
            return;
        }
        let mut buffer_barriers = Vec::new();
        let mut image_barriers = Vec::new();
        for barrier in &barriers.barriers {
            match barrier.resource {
                Resource::Buffer(buffer) => buffer_barriers.push(
                    vk::BufferMemoryBarrier::default()
                        .src_access_mask(barrier.src_access)
                        .dst_access_mask(barrier.dst_access)
                        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                        .buffer(buffer)
                        .offset(0)
                        .size(vk::WHOLE_SIZE),
                ),
                Resource::Image(image, levels) => image_barriers.push(
                    vk::ImageMemoryBarrier::default()
                        .src_access_mask(barrier.src_access)
                        .dst_access_mask(barrier.dst_access)
                        .old_layout(barrier.old_layout)
                        .new_layout(barrier.new_layout)
                        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                        .image(image)
                        .subresource_range(vk::ImageSubresourceRange {
                            level_count: levels,
                            ..StorageImage::subresource_range()
                        }),
                ),
            }
        }
        // SAFETY: guaranteed by this function's contract.
        unsafe {
            self.device.raw.cmd_pipeline_barrier(
                self.buffer,
                barriers.src_stages,
                barriers.dst_stages,
                vk::DependencyFlags::empty(),
                &[],
                &buffer_barriers,
                &image_barriers,
            )
        };
    }

    /// # Safety
    /// `self.buffer` must be recording and every handle in `command` live.
    unsafe fn record(&self, command: &GpuCommand, wrote_timestamps: &mut bool) {
        let device = &self.device.raw;
        let cmd = self.buffer;
        let timed = self.timestamps != vk::QueryPool::null() && !*wrote_timestamps;
        // SAFETY (all blocks below): guaranteed by this function's contract.
        match command {
            GpuCommand::Dispatch {
                pipeline,
                descriptors,
                push_constants,
                workgroups,
            } => unsafe {
                if timed {
                    device.cmd_write_timestamp(
                        cmd,
                        vk::PipelineStageFlags::TOP_OF_PIPE,
                        self.timestamps,
                        0,
                    );
                }
                device.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipeline.raw);
                device.cmd_bind_descriptor_sets(
                    cmd,
                    vk::PipelineBindPoint::COMPUTE,
                    pipeline.layout.raw,
                    0,
                    &[descriptors.raw],
                    &[],
                );
                if !push_constants.is_empty() {
                    device.cmd_push_constants(
                        cmd,
                        pipeline.layout.raw,
                        vk::ShaderStageFlags::COMPUTE,
                        0,
                        push_constants,
                    );
                }
                device.cmd_dispatch(cmd, workgroups[0], workgroups[1], workgroups[2]);
                if timed {
                    device.cmd_write_timestamp(
                        cmd,
                        vk::PipelineStageFlags::COMPUTE_SHADER,
                        self.timestamps,
                        1,
                    );
                    *wrote_timestamps = true;
                }
            },
            GpuCommand::CopyImageToBuffer {
                image,
                buffer,
                width,
                height,
            } => unsafe {
                let region = vk::BufferImageCopy::default()
                    .buffer_offset(0)
                    .buffer_row_length(0)
                    .buffer_image_height(0)
                    .image_subresource(vk::ImageSubresourceLayers {
                        aspect_mask: vk::ImageAspectFlags::COLOR,
                        mip_level: 0,
                        base_array_layer: 0,
                        layer_count: 1,
                    })
                    .image_extent(vk::Extent3D {
                        width: *width,
                        height: *height,
                        depth: 1,
                    });
                device.cmd_copy_image_to_buffer(
                    cmd,
                    image.raw,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    buffer.raw,
                    &[region],
                );
            },
            GpuCommand::UploadImage {
                staging,
                image,
                regions,
                blit_below,
            } => unsafe { record_upload(device, cmd, staging, image, regions, *blit_below) },
            GpuCommand::CopyBuffer { src, dst, size } => unsafe {
                let region = vk::BufferCopy {
                    src_offset: 0,
                    dst_offset: 0,
                    size: *size,
                };
                device.cmd_copy_buffer(cmd, src.raw, dst.raw, &[region]);
            },
        }
    }
}

/// Records an upload: the staging buffer's regions copied into their
/// levels, the levels below blitted where `blit_below` says, and the whole
/// image made ready for compute reads.
///
/// # Safety
///
/// `cmd` is recording, on `device`, with the image in TRANSFER_DST_OPTIMAL
/// and the staging buffer readable (the submission's barriers), and both
/// live until it completes.
unsafe fn record_upload(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    staging: &Buffer,
    image: &SampledImage,
    regions: &[UploadRegion],
    blit_below: bool,
) {
    // SAFETY (all calls below): guaranteed by this function's contract.
    unsafe {
        let copies: Vec<_> = regions
            .iter()
            .map(|region| {
                vk::BufferImageCopy::default()
                    .buffer_offset(region.offset)
                    .image_subresource(vk::ImageSubresourceLayers {
                        aspect_mask: vk::ImageAspectFlags::COLOR,
                        mip_level: region.level,
                        base_array_layer: 0,
                        layer_count: 1,
                    })
                    .image_extent(vk::Extent3D {
                        width: region.width,
                        height: region.height,
                        depth: 1,
                    })
            })
            .collect();
        device.cmd_copy_buffer_to_image(
            cmd,
            staging.raw,
            image.raw,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &copies,
        );
        let given = regions.len() as u32;
        let blitted = if blit_below {
            image.levels() - given
        } else {
            0
        };
        record_mip_blits(device, cmd, image, given, blitted);
        // The layout every later submission reads it in, with the
        // writes made visible to their compute shaders: the levels
        // blitted from are in TRANSFER_SRC_OPTIMAL, the last one
        // written in TRANSFER_DST_OPTIMAL.
        // A blit's source was made visible before it was read.
        let src = (
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            vk::AccessFlags::TRANSFER_READ,
        );
        let dst = (
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            vk::AccessFlags::TRANSFER_WRITE,
        );
        let read = (
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            vk::AccessFlags::SHADER_READ,
        );
        let levels = image.levels();
        let barriers = if blitted > 0 {
            vec![
                level_barrier(image, 0..levels - 1, src, read),
                level_barrier(image, levels - 1..levels, dst, read),
            ]
        } else {
            vec![level_barrier(image, 0..levels, dst, read)]
        };
        device.cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::TRANSFER,
            vk::PipelineStageFlags::COMPUTE_SHADER,
            vk::DependencyFlags::empty(),
            &[],
            &[],
            &barriers,
        );
    }
}

/// The barrier taking `levels` of `image` from a layout and the accesses
/// made in it to another layout and the accesses to come.
fn level_barrier(
    image: &SampledImage,
    levels: std::ops::Range<u32>,
    (old_layout, src_access): (vk::ImageLayout, vk::AccessFlags),
    (new_layout, dst_access): (vk::ImageLayout, vk::AccessFlags),
) -> vk::ImageMemoryBarrier<'static> {
    vk::ImageMemoryBarrier::default()
        .src_access_mask(src_access)
        .dst_access_mask(dst_access)
        .old_layout(old_layout)
        .new_layout(new_layout)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image.raw)
        .subresource_range(vk::ImageSubresourceRange {
            base_mip_level: levels.start,
            level_count: levels.len() as u32,
            ..image.subresource_range()
        })
}

/// Records blits making levels `given..given + blitted` of `image`, each
/// from the one above with a linear filter. Every level is in
/// TRANSFER_DST_OPTIMAL with its copy recorded before; each level blitted
/// from is left in TRANSFER_SRC_OPTIMAL.
///
/// # Safety
///
/// `cmd` is recording, on `device`, and `image` lives until it completes.
unsafe fn record_mip_blits(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    image: &SampledImage,
    given: u32,
    blitted: u32,
) {
    let extent = |level: u32| {
        let side = |n: u32| ((n >> level).max(1)) as i32;
        [
            vk::Offset3D::default(),
            vk::Offset3D {
                x: side(image.width()),
                y: side(image.height()),
                z: 1,
            },
        ]
    };
    let layers = |mip_level| vk::ImageSubresourceLayers {
        aspect_mask: vk::ImageAspectFlags::COLOR,
        mip_level,
        base_array_layer: 0,
        layer_count: 1,
    };
    for level in given..given + blitted {
        let source = level - 1;
        // The level above, written, becomes the blit's source.
        let readable = level_barrier(
            image,
            source..level,
            (
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                vk::AccessFlags::TRANSFER_WRITE,
            ),
            (
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                vk::AccessFlags::TRANSFER_READ,
            ),
        );
        let blit = vk::ImageBlit::default()
            .src_subresource(layers(source))
            .src_offsets(extent(source))
            .dst_subresource(layers(level))
            .dst_offsets(extent(level));
        // SAFETY: recording (the caller's promise); both levels exist and
        // are in the layouts named, the source's writes made visible above.
        unsafe {
            device.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::TRANSFER,
                vk::PipelineStageFlags::TRANSFER,
                vk::DependencyFlags::empty(),
                &[],
                &[],
                &[readable],
            );
            device.cmd_blit_image(
                cmd,
                image.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                image.raw,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[blit],
                vk::Filter::LINEAR,
            );
        }
    }
}

impl Drop for Commands {
    fn drop(&mut self) {
        if self.pending.is_some() {
            // A render that failed between submit and wait: the GPU must be done
            // with the buffer and the resources before they go.
            let _ = self.wait(DROP_TIMEOUT);
        }
        if self.abandoned {
            return;
        }
        // SAFETY: nothing is pending any more (waited above); null handles from
        // a failed construction are ignored.
        unsafe {
            let device = &self.device.raw;
            device.destroy_query_pool(self.statistics, None);
            device.destroy_query_pool(self.timestamps, None);
            device.destroy_fence(self.fence, None);
            device.free_command_buffers(self.pool, &[self.buffer]);
            device.destroy_command_pool(self.pool, None);
        }
    }
}
