//! A render's strips: the tiles of a band traced one dispatch each into
//! pooled slots while the one before is read back, and the copies from a
//! slot's planes into the band's frame.

use super::*;

/// What one tile in flight needs: its command buffer, the image and planes
/// the kernel writes, and host-visible copies to read back. Two slots let the
/// GPU trace one tile while the host copies out the one before.
pub(super) struct TileSlot {
    // Field order is drop order: the commands wait for the GPU first.
    commands: Commands,
    image: Arc<StorageImage>,
    aov_planes: Arc<Buffer>,
    beauty_readback: Arc<Buffer>,
    /// The planes' host copy, on a device whose memory the host cannot
    /// read in place (`None`: the host reads `aov_planes` itself).
    aov_readback: Option<Arc<Buffer>>,
}

impl TileSlot {
    /// A slot for tiles up to `width` x `height`, with `log_bytes` of march
    /// log per pixel after the AOV planes (0 without a deep output).
    pub(super) fn new(
        device: &Arc<Device>,
        slot: usize,
        (width, height): (u32, u32),
        log_bytes: u64,
    ) -> Result<Self, VkError> {
        let pixels = u64::from(width) * u64::from(height);
        let plane_bytes = pixels * (PLANE_TEXEL_BYTES * AOV_PLANES.len() as u64 + log_bytes);
        let limit = u64::from(device.info().max_storage_buffer_range);
        if plane_bytes > limit {
            return Err(VkError::Unsupported(format!(
                "a {width}x{height} tile needs {plane_bytes} bytes of AOV storage; the device allows {limit}: use smaller tiles"
            )));
        }
        let name = |what: &str| format!("tile slot {slot} {what} ({width}x{height})");
        let commands = Commands::new(device)?.named(&name("submissions"));
        let image = Arc::new(StorageImage::new(device, width, height)?.named(&name("beauty")));
        // Where the host reads device memory in place, it reads the planes
        // the kernel wrote: a copy of them would cost as much as the stores.
        let shared = device.shares_memory();
        let (planes_location, readback_location) = if shared {
            (MemoryLocation::Shared, MemoryLocation::Shared)
        } else {
            (MemoryLocation::Device, MemoryLocation::Readback)
        };
        let aov_planes = Arc::new(
            Buffer::new(
                device,
                plane_bytes,
                BufferUsageFlags::STORAGE_BUFFER | BufferUsageFlags::TRANSFER_SRC,
                planes_location,
            )?
            .named(&name("AOV planes")),
        );
        let beauty_readback = Arc::new(
            Buffer::new(
                device,
                pixels * StorageImage::BYTES_PER_PIXEL,
                BufferUsageFlags::TRANSFER_DST,
                readback_location,
            )?
            .named(&name("beauty readback")),
        );
        let aov_readback = if shared {
            None
        } else {
            Some(Arc::new(
                Buffer::new(
                    device,
                    plane_bytes,
                    BufferUsageFlags::TRANSFER_DST,
                    MemoryLocation::Readback,
                )?
                .named(&name("AOV readback")),
            ))
        };
        Ok(Self {
            commands,
            image,
            aov_planes,
            beauty_readback,
            aov_readback,
        })
    }

    /// The buffer the host reads the planes from once the tile is done.
    pub(super) fn aov_output(&mut self) -> &mut Arc<Buffer> {
        self.aov_readback.as_mut().unwrap_or(&mut self.aov_planes)
    }
}

/// The two tile slots, sized for the largest tile (and its march log) and
/// reused.
pub(super) struct TileResources {
    width: u32,
    height: u32,
    log_bytes: u64,
    /// Device memory the slots took, for a budget to count as free again
    /// when they are replaced.
    memory: u64,
    slots: [TileSlot; 2],
}

impl TileResources {
    pub(super) fn new(
        device: &Arc<Device>,
        width: u32,
        height: u32,
        log_bytes: u64,
    ) -> Result<Self, VkError> {
        let before = device.memory_in_use();
        let size = (width, height);
        let slots = [
            TileSlot::new(device, 0, size, log_bytes)?,
            TileSlot::new(device, 1, size, log_bytes)?,
        ];
        Ok(Self {
            width,
            height,
            log_bytes,
            memory: device.memory_in_use().saturating_sub(before),
            slots,
        })
    }

    pub(super) fn holds(&self, width: u32, height: u32, log_bytes: u64) -> bool {
        self.width >= width && self.height >= height && self.log_bytes >= log_bytes
    }
}

impl Renderer {
    /// Traces `region` a row of tiles at a time, handing each finished row
    /// to `on_strip` as a frame as wide as the region and as tall as a tile,
    /// top first; only two tiles and the strips `on_strip` still holds are
    /// held at once. While the host copies one tile out (and `on_strip` runs),
    /// the GPU traces the next. A strip whose every holder has let go is
    /// filled again for a later row, so its memory is touched once per
    /// render, not once per row.
    pub(crate) fn render_strips<E: From<RenderError>>(
        &mut self,
        scene: &Scene,
        aovs: &AovSet,
        region: Tile,
        on_tile: &mut dyn FnMut(usize, usize),
        mut on_strip: impl FnMut(Arc<Frame>, Option<MarchBand>) -> Result<(), E>,
    ) -> Result<Traced, E> {
        let started = Instant::now();
        let info = self.device.info();
        if info.kind == DeviceKind::Cpu && info.name.contains("llvmpipe") {
            let bound = loop_iterations_bound(scene);
            if bound > LAVAPIPE_LOOP_LIMIT {
                return Err(RenderError::LoopLimit {
                    bound,
                    device: info.name.clone(),
                }
                .into());
            }
        }
        let groups = aov_groups(aovs);
        let frame_constants = PushConstants::for_frame(scene, groups);
        let (key, kernel) = self.prepare_frame(scene, &frame_constants)?;
        let log_bytes = if scene.logs_march() {
            march_log_pixel_bytes(scene)
        } else {
            0
        };
        let tiles = if scene.logs_march() {
            // What the budget leaves once these slots replace the ones held.
            let held = self.tiles.as_ref().map_or(0, |t| t.memory);
            let in_use = self.device.memory_in_use().saturating_sub(held);
            let parameters = (scene.compiled.params.len() as u64 * 16).max(16);
            let available = self
                .device
                .memory_limit()
                .map(|limit| limit.saturating_sub(in_use + parameters + MARCH_LOG_MARGIN));
            let storage_range = u64::from(self.device.info().max_storage_buffer_range);
            let area =
                march_tile_area(scene, storage_range, available).map_err(RenderError::from)?;
            self.tiles_sized(region, aovs, march_band_pixel_bytes(scene), Some(area))
        } else {
            self.tiles_for(region, aovs)
        };
        let tile_w = tiles.iter().map(|t| t.width).max().unwrap_or(1);
        let tile_h = tiles.iter().map(|t| t.height).max().unwrap_or(1);
        let reuse = self
            .tiles
            .as_ref()
            .is_some_and(|t| t.holds(tile_w, tile_h, log_bytes));
        if !reuse {
            self.tiles = None;
            self.tiles = Some(
                TileResources::new(&self.device, tile_w, tile_h, log_bytes)
                    .map_err(RenderError::from)?,
            );
        }
        let scene_data = self.scene_data(scene)?;
        let heights = self.heights(scene)?;
        let environment = self.environment(scene)?;
        let material_maps = self.material_maps(scene)?;
        let resources = self.tiles.as_mut().expect("tile resources were just made");
        let timeout = self.options.timeout;
        for slot in &mut resources.slots {
            slot.commands.wait(timeout).map_err(RenderError::from)?;
        }
        let pipeline = &self.pipelines[&key].0;
        let parameters =
            Arc::new(scene_parameters(&self.device, scene).map_err(RenderError::from)?);
        // A set per submission, dropped with it: once a tile is waited for,
        // the slot alone holds its planes, and the host may read them.
        let layout = &self.layout;
        let descriptors_for = |slot: &TileSlot, tile: &str| {
            DescriptorSet::new(
                layout,
                vec![
                    Binding::StorageImage(Arc::clone(&slot.image)),
                    Binding::StorageBuffer(Arc::clone(&slot.aov_planes)),
                    Binding::UniformBuffer(Arc::clone(&parameters)),
                    Binding::StorageBuffer(Arc::clone(&parameters)),
                    Binding::SampledImage(Arc::clone(&scene_data)),
                    Binding::SampledImage(Arc::clone(&heights)),
                    Binding::SampledImage(Arc::clone(&environment)),
                    Binding::SampledImages(material_maps.clone()),
                    Binding::Sampler(Arc::clone(&self.material_sampler)),
                ],
            )
            .map(|set| Arc::new(set.named(&format!("{} descriptors, {tile}", scene.source))))
        };

        let planes = planes_written(groups);
        // With a march log, every plane is copied: the log follows them all.
        let copied_pixel_bytes = if scene.logs_march() {
            PLANE_TEXEL_BYTES * PLANE_COUNT as u64 + log_bytes
        } else {
            PLANE_TEXEL_BYTES * planes.len() as u64
        };
        let submit = |slot: &mut TileSlot, tile: Tile, what: &str| {
            let pixels = u64::from(tile.width) * u64::from(tile.height);
            let mut commands = vec![GpuCommand::Dispatch {
                pipeline: Arc::clone(pipeline),
                descriptors: descriptors_for(slot, what)?,
                push_constants: frame_constants.for_tile(tile).bytes().to_vec(),
                workgroups: [
                    tile.width.div_ceil(shaders::TRACE_WORKGROUP_SIZE[0]),
                    tile.height.div_ceil(shaders::TRACE_WORKGROUP_SIZE[1]),
                    1,
                ],
            }];
            if let Some(readback) = &slot.aov_readback {
                commands.push(GpuCommand::CopyBuffer {
                    src: Arc::clone(&slot.aov_planes),
                    dst: Arc::clone(readback),
                    size: pixels * copied_pixel_bytes,
                });
            }
            if aovs.contains(Aov::Beauty) {
                commands.push(GpuCommand::CopyImageToBuffer {
                    image: Arc::clone(&slot.image),
                    buffer: Arc::clone(&slot.beauty_readback),
                    width: tile.width,
                    height: tile.height,
                });
            }
            slot.commands.submit(commands, what)
        };
        let name = |tile: &Tile| {
            format!(
                "tile {}x{}+{}+{} of {}x{}",
                tile.width, tile.height, tile.x, tile.y, region.width, region.height
            )
        };

        let mut traced = Traced {
            kernel,
            march_log_tile_bytes: u64::from(tile_w) * u64::from(tile_h) * log_bytes,
            ..Traced::default()
        };
        traced.timings.tiles = tiles.len();
        let mut gpu_total = Some(Duration::ZERO);
        let mut invocations = self.device.counts_invocations().then_some(0u64);
        // Strips handed out; one nothing else holds is reused for a row as
        // tall. Each copy_tile overwrites a row's every traced channel, and
        // channels no plane writes stay zero in every strip alike.
        let mut strips: Vec<Arc<Frame>> = Vec::new();
        let new_strip = |strips: &mut Vec<Arc<Frame>>, y: u32, height: u32| {
            let free = strips
                .iter()
                .position(|strip| strip.height == height && Arc::strong_count(strip) == 1);
            let mut strip = free
                .and_then(|index| Arc::try_unwrap(strips.swap_remove(index)).ok())
                .unwrap_or_else(|| Frame::zeroed(region.width, height, aovs));
            strip.origin = (region.x, y);
            strip.display = (scene.width(), scene.height());
            strip
        };
        let logged_samples = if scene.file.render.spp > 1 {
            scene.file.render.spp
        } else {
            1
        };
        let new_march = |y: u32, height: u32| {
            scene
                .logs_march()
                .then(|| MarchBand::new(region.width, height, (region.x, y), logged_samples))
        };
        let Some(first) = tiles.first() else {
            return Ok(traced);
        };
        if crate::interrupt::requested() {
            return Err(RenderError::Interrupted {
                done: 0,
                total: tiles.len(),
            }
            .into());
        }
        if self.undispatched.remove(&key) {
            let started = Instant::now();
            let probe = Tile {
                width: 1,
                height: 1,
                ..*first
            };
            let what = format!(
                "the kernel's first dispatch (one workgroup, before {})",
                name(first)
            );
            submit(&mut resources.slots[0], probe, &what).map_err(RenderError::from)?;
            resources.slots[0]
                .commands
                .wait(timeout.max(FIRST_DISPATCH_TIMEOUT))
                .map_err(RenderError::from)?;
            traced.kernel.first_dispatch = Some(started.elapsed());
        }
        // (0, tiles): the tiles begin now, the kernel ready, so a progress
        // estimate can time them apart from its compilation.
        on_tile(0, tiles.len());
        submit(&mut resources.slots[0], *first, &name(first)).map_err(RenderError::from)?;
        let mut strip = new_strip(&mut strips, first.y, first.height);
        let mut march = new_march(first.y, first.height);
        for (index, tile) in tiles.iter().enumerate() {
            if let Some(next) = tiles.get(index + 1) {
                if crate::interrupt::requested() {
                    resources.slots[index % 2]
                        .commands
                        .wait(timeout)
                        .map_err(RenderError::from)?;
                    return Err(RenderError::Interrupted {
                        done: index,
                        total: tiles.len(),
                    }
                    .into());
                }
                let slot = (index + 1) % 2;
                submit(&mut resources.slots[slot], *next, &name(next))
                    .map_err(RenderError::from)?;
            }
            let slot = &mut resources.slots[index % 2];
            let finished = slot.commands.wait(timeout).map_err(RenderError::from)?;
            gpu_total = gpu_total.zip(finished.gpu).map(|(sum, t)| sum + t);
            invocations = invocations
                .zip(finished.invocations)
                .map(|(sum, n)| sum + n);
            traced.timings.tile_gpu.extend(finished.gpu);

            let copy_started = Instant::now();
            traced
                .summary
                .merge(&copy_tile(&mut strip, slot, &planes, *tile));
            if let Some(band) = &mut march {
                copy_march(band, slot, *tile, scene.file.render.max_steps);
            }
            traced.timings.readback += copy_started.elapsed();
            on_tile(index + 1, tiles.len());
            let row_ends = tiles.get(index + 1).is_none_or(|next| next.y != tile.y);
            if row_ends {
                crate::cryptomatte::index_to_ids(&mut strip, &scene.compiled.objects);
                let (next_y, next_height) = tiles
                    .get(index + 1)
                    .map_or((region.y + region.height, 0), |next| (next.y, next.height));
                let band = std::mem::replace(&mut march, new_march(next_y, next_height));
                let next_strip = new_strip(&mut strips, next_y, next_height);
                let done = Arc::new(std::mem::replace(&mut strip, next_strip));
                strips.push(Arc::clone(&done));
                on_strip(done, band)?;
            }
        }
        traced.timings.gpu = gpu_total;
        traced.timings.invocations = invocations;
        traced.timings.total = started.elapsed();
        Ok(traced)
    }
}

/// Copies one tile's readback buffers into its place in `strip` and
/// summarises its step counts.
pub(super) fn copy_tile(
    strip: &mut Frame,
    slot: &mut TileSlot,
    planes: &[&AovPlane],
    tile: Tile,
) -> TraceSummary {
    let strip_width = strip.width as usize;
    let tile_width = tile.width as usize;
    let tile_pixels = tile_width * tile.height as usize;
    let left = (tile.x - strip.origin.0) as usize;
    let top = (tile.y - strip.origin.1) as usize;
    let rows = |tile_row: usize| {
        let start = (top + tile_row) * strip_width + left;
        start..start + tile_width
    };
    if let Some(beauty) = strip.layer_mut(Aov::Beauty) {
        let bytes = readback_contents(&mut slot.beauty_readback);
        for tile_row in 0..tile.height as usize {
            let texels = &bytes[tile_row * tile_width * 16..(tile_row + 1) * tile_width * 16];
            let range = rows(tile_row);
            for (channel_index, channel) in beauty.channels.iter_mut().enumerate() {
                copy_component(&mut channel[range.clone()], texels, channel_index);
            }
        }
    }
    let bytes = readback_contents(slot.aov_output());
    let plane_bytes = tile_pixels * PLANE_TEXEL_BYTES as usize;
    let first_plane = &bytes[..plane_bytes];
    let float_at = |pixel: usize, index: usize| {
        let at = pixel * 16 + index * 4;
        f32::from_le_bytes(first_plane[at..at + 4].try_into().expect("4 bytes"))
    };
    let mut summary = TraceSummary::default();
    for pixel in 0..tile_pixels {
        summary.add(
            float_at(pixel, STEPS_FLOAT),
            float_at(pixel, TERMINATION_FLOAT),
        );
    }
    for (plane_index, plane) in planes.iter().enumerate() {
        let texels = &bytes[plane_index * plane_bytes..(plane_index + 1) * plane_bytes];
        for (component, entry) in plane.floats.iter().enumerate() {
            let Some((aov, channel_index)) = entry else {
                continue;
            };
            let Some(layer) = strip.layer_mut(*aov) else {
                continue;
            };
            let channel = &mut layer.channels[*channel_index];
            for tile_row in 0..tile.height as usize {
                let row_texels =
                    &texels[tile_row * tile_width * 16..(tile_row + 1) * tile_width * 16];
                copy_component(&mut channel[rows(tile_row)], row_texels, component);
            }
        }
    }
    summary
}

/// Copies one tile's march log, which follows every AOV plane in its
/// readback buffer, into its place in `band`: each sample's header and the
/// evaluations its march made (trace.wgsl's `march_log_record`).
pub(super) fn copy_march(band: &mut MarchBand, slot: &mut TileSlot, tile: Tile, max_steps: u32) {
    let bytes = readback_contents(slot.aov_output());
    let tile_pixels = tile.width as usize * tile.height as usize;
    let texel = PLANE_TEXEL_BYTES as usize;
    let log = &bytes[tile_pixels * texel * PLANE_COUNT..];
    let header = shaders::TRACE_MARCH_LOG_HEADER as usize;
    let record = (header + (max_steps as usize).div_ceil(2)) * texel;
    let float = |at: usize| f32::from_le_bytes(log[at..at + 4].try_into().expect("4 bytes"));
    let samples = band.samples_per_pixel as usize;
    for row in 0..tile.height {
        for column in 0..tile.width {
            let index = (row * tile.width + column) as usize;
            let (x, y) = (
                tile.x - band.origin.0 + column,
                tile.y - band.origin.1 + row,
            );
            for k in 0..samples {
                let at = (index * samples + k) * record;
                let [weight, steps, termination, object] =
                    [0, 1, 2, 3].map(|i| float(at + 16 + 4 * i));
                let sample = SampleMarch::new(
                    [0, 1, 2, 3].map(|i| float(at + 4 * i)),
                    weight,
                    Termination::from_code(termination).unwrap_or(Termination::Miss),
                    (object >= 0.0).then_some(object as u32),
                );
                let steps = (steps.max(0.0) as u32).min(max_steps) as usize;
                let first = at + header * texel;
                let evaluations = (0..steps).map(|i| Evaluation {
                    t: float(first + 8 * i),
                    field: float(first + 8 * i + 4),
                });
                band.record((x, y, k as u32), sample, evaluations);
            }
        }
    }
}

/// A readback buffer's bytes: only once its submission was waited for does
/// nothing else hold the buffer.
pub(super) fn readback_contents(buffer: &mut Arc<Buffer>) -> &[u8] {
    Arc::get_mut(buffer)
        .and_then(Buffer::contents)
        .expect("a waited-for readback buffer is mapped and no submission holds it")
}

/// Float `component` of each 16-byte texel into `dst`.
pub(super) fn copy_component(dst: &mut [f32], texels: &[u8], component: usize) {
    let at = component * 4;
    for (dst, texel) in dst.iter_mut().zip(texels.chunks_exact(16)) {
        *dst = f32::from_le_bytes(texel[at..at + 4].try_into().expect("4 bytes"));
    }
}
