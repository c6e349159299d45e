//! The GPU renderer: compiles a scene's kernel (pipelines cached by the
//! scene's structure, so new parameter values need no recompilation), splits
//! the image into tiles, traces each with one dispatch (one invocation per
//! pixel), reads the tile back and assembles a `Frame`. It never writes files.

mod params;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ash::vk::{BufferUsageFlags, DescriptorType};

use crate::film::{Aov, AovSet, Frame};
use crate::scene::Scene;
use crate::shader::{kernel as shaders, ShaderError};
use crate::stats::TraceSummary;
use crate::vk::{
    Binding, Buffer, Commands, ComputePipeline, DescriptorSet, Device, GpuCommand, MemoryLocation,
    PipelineLayout, StorageImage, VkError,
};

/// Why a render failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Vulkan(#[from] VkError),
    /// The scene's kernel did not compile. For user WGSL this is the user's
    /// error, located in their file; for generated code it is a bug.
    #[error("the scene's shader does not compile: {0}")]
    Shader(ShaderError),
    /// A stop was requested (SIGINT or SIGTERM) before the tile `done + 1`.
    #[error("interrupted after {done} of {total} tiles")]
    Interrupted { done: usize, total: usize },
}

use params::PushConstants;
pub use params::{strata_columns, Tile, TileSize};

/// What each float of a pixel's AOV record holds, as (AOV, channel index),
/// `None` for padding; must match the layout comment in trace.wgsl. Beauty
/// lives in the image.
const AOV_RECORD: [Option<(Aov, usize)>; 36] = [
    Some((Aov::Steps, 0)),
    Some((Aov::Termination, 0)),
    Some((Aov::T, 0)),
    Some((Aov::Residual, 0)),
    Some((Aov::Normal, 0)),
    Some((Aov::Normal, 1)),
    Some((Aov::Normal, 2)),
    Some((Aov::Depth, 0)),
    Some((Aov::Position, 0)),
    Some((Aov::Position, 1)),
    Some((Aov::Position, 2)),
    Some((Aov::Object, 0)),
    Some((Aov::Shadow, 0)),
    Some((Aov::Ao, 0)),
    Some((Aov::ShadowSteps, 0)),
    None,
    Some((Aov::StepsMean, 0)),
    Some((Aov::StepsMax, 0)),
    None,
    None,
    Some((Aov::Grad, 0)),
    Some((Aov::Overshoot, 0)),
    Some((Aov::Eps, 0)),
    Some((Aov::Cost, 0)),
    Some((Aov::Cryptomatte, 0)),
    Some((Aov::Cryptomatte, 1)),
    Some((Aov::Cryptomatte, 2)),
    Some((Aov::Cryptomatte, 3)),
    Some((Aov::Cryptomatte, 4)),
    Some((Aov::Cryptomatte, 5)),
    Some((Aov::Cryptomatte, 6)),
    Some((Aov::Cryptomatte, 7)),
    Some((Aov::Cryptomatte, 8)),
    Some((Aov::Cryptomatte, 9)),
    Some((Aov::Cryptomatte, 10)),
    Some((Aov::Cryptomatte, 11)),
];
const AOV_RECORD_BYTES: u64 = AOV_RECORD.len() as u64 * 4;
const _: () = assert!(AOV_RECORD.len() == 4 * shaders::TRACE_AOV_VEC4S as usize);
const STEPS_FLOAT: usize = 0;
const TERMINATION_FLOAT: usize = 1;

/// The kernel's `aov_groups` bits (AOV_GROUP_* in trace.wgsl) for a request.
fn aov_groups(aovs: &AovSet) -> u32 {
    let mut groups = 0;
    if aovs.contains(Aov::Normal) || aovs.contains(Aov::Depth) {
        groups |= shaders::TRACE_AOV_GROUP_SURFACE;
    }
    if aovs.contains(Aov::Position) || aovs.contains(Aov::Object) {
        groups |= shaders::TRACE_AOV_GROUP_POSITION;
    }
    if aovs.contains(Aov::Beauty) {
        groups |= shaders::TRACE_AOV_GROUP_BEAUTY;
    }
    if aovs.contains(Aov::Shadow) || aovs.contains(Aov::Ao) || aovs.contains(Aov::ShadowSteps) {
        groups |= shaders::TRACE_AOV_GROUP_LIGHTING;
    }
    if aovs.contains(Aov::StepsMean) || aovs.contains(Aov::StepsMax) {
        groups |= shaders::TRACE_AOV_GROUP_SAMPLES;
    }
    if [Aov::Grad, Aov::Overshoot, Aov::Eps, Aov::Cost]
        .iter()
        .any(|aov| aovs.contains(*aov))
    {
        groups |= shaders::TRACE_AOV_GROUP_DIAGNOSTICS;
    }
    if aovs.contains(Aov::Cryptomatte) {
        groups |= shaders::TRACE_AOV_GROUP_CRYPTOMATTE;
    }
    groups
}

#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// The largest tile; each tile is one dispatch.
    pub tile: TileSize,
    /// How long one tile may take on the GPU before the render fails.
    pub timeout: Duration,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            tile: TileSize::square(512),
            timeout: Duration::from_secs(60),
        }
    }
}

/// Time spent, summed over tiles.
#[derive(Debug, Clone, Default)]
pub struct RenderTimings {
    /// From GPU timestamps around the dispatches; `None` without timestamp support.
    pub gpu: Option<Duration>,
    /// Host time copying tiles out of mapped memory into the frame.
    pub readback: Duration,
    /// Wall time of the whole render call.
    pub total: Duration,
    pub tiles: usize,
}

#[derive(Debug)]
pub struct Rendered {
    pub frame: Frame,
    pub timings: RenderTimings,
    /// Over every primary ray, whichever AOVs were requested.
    pub summary: TraceSummary,
}

/// The resources of one tile, sized for the largest tile and reused.
struct TileResources {
    width: u32,
    height: u32,
    image: Arc<StorageImage>,
    aov_records: Arc<Buffer>,
    beauty_readback: Buffer,
    aov_readback: Buffer,
}

impl TileResources {
    fn new(device: &Arc<Device>, width: u32, height: u32) -> Result<Self, VkError> {
        let pixels = u64::from(width) * u64::from(height);
        let record_bytes = pixels * AOV_RECORD_BYTES;
        let limit = u64::from(device.info().max_storage_buffer_range);
        if record_bytes > limit {
            return Err(VkError::Unsupported(format!(
                "a {width}x{height} tile needs {record_bytes} bytes of AOV storage; the device allows {limit}: use a smaller --tile"
            )));
        }
        let image = Arc::new(StorageImage::new(device, width, height)?);
        let aov_records = Arc::new(Buffer::new(
            device,
            record_bytes,
            BufferUsageFlags::STORAGE_BUFFER | BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::Device,
        )?);
        let beauty_readback = Buffer::new(
            device,
            pixels * StorageImage::BYTES_PER_PIXEL,
            BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::Readback,
        )?;
        let aov_readback = Buffer::new(
            device,
            record_bytes,
            BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::Readback,
        )?;
        Ok(Self {
            width,
            height,
            image,
            aov_records,
            beauty_readback,
            aov_readback,
        })
    }
}

pub struct Renderer {
    // Field order is drop order: everything made from the device goes first.
    tiles: Option<TileResources>,
    commands: Commands,
    /// Compiled kernels by the scene structure they trace.
    pipelines: HashMap<String, ComputePipeline>,
    layout: Arc<PipelineLayout>,
    device: Arc<Device>,
    options: RenderOptions,
}

impl Renderer {
    pub fn new(device: Arc<Device>, options: RenderOptions) -> Result<Self, VkError> {
        if options.tile.width == 0 || options.tile.height == 0 {
            return Err(VkError::Unsupported("tile size must be at least 1".into()));
        }
        let layout = Arc::new(PipelineLayout::new(
            &device,
            &[
                DescriptorType::STORAGE_IMAGE,
                DescriptorType::STORAGE_BUFFER,
                DescriptorType::UNIFORM_BUFFER,
            ],
            shaders::TRACE_IMMEDIATE_SIZE,
        )?);
        let commands = Commands::new(&device)?;
        Ok(Self {
            tiles: None,
            commands,
            pipelines: HashMap::new(),
            layout,
            device,
            options,
        })
    }

    /// Kernels compiled so far (one per distinct scene structure).
    pub fn cached_pipelines(&self) -> usize {
        self.pipelines.len()
    }

    /// Compiles (or finds) the kernel for `scene`; returns its cache key.
    pub fn prepare(&mut self, scene: &Scene) -> Result<String, RenderError> {
        let key = scene.structure_key();
        if !self.pipelines.contains_key(&key) {
            let compiled = scene.compile_kernel().map_err(RenderError::Shader)?;
            if compiled.immediate_members.len() != shaders::TRACE_IMMEDIATE_MEMBERS.len()
                || compiled.immediate_size != shaders::TRACE_IMMEDIATE_SIZE
            {
                return Err(RenderError::Shader(ShaderError {
                    file: "shaders/trace.wgsl".into(),
                    line: 0,
                    column: 0,
                    message: "the kernel's push constants differ from the build's reflection"
                        .into(),
                    source_line: String::new(),
                }));
            }
            let pipeline =
                ComputePipeline::new(&self.layout, &compiled.words, &compiled.entry_point)?;
            self.pipelines.insert(key.clone(), pipeline);
        }
        Ok(key)
    }

    pub fn device(&self) -> &Arc<Device> {
        &self.device
    }

    /// The tiles covering a `width x height` image, row by row from the top.
    pub fn tiles_for(&self, region: Tile) -> Vec<Tile> {
        let size = self.tile_size();
        let (right, bottom) = (region.x + region.width, region.y + region.height);
        let mut tiles = Vec::new();
        for y in (region.y..bottom).step_by(size.height as usize) {
            for x in (region.x..right).step_by(size.width as usize) {
                tiles.push(Tile {
                    x,
                    y,
                    width: size.width.min(right - x),
                    height: size.height.min(bottom - y),
                });
            }
        }
        tiles
    }

    /// The tile size, within the device's image limit.
    fn tile_size(&self) -> TileSize {
        let limit = self.device.info().max_image_dimension_2d;
        TileSize {
            width: self.options.tile.width.min(limit),
            height: self.options.tile.height.min(limit),
        }
    }

    /// Traces `scene` and returns the requested AOVs.
    pub fn render(&mut self, scene: &Scene, aovs: &AovSet) -> Result<Rendered, RenderError> {
        let whole = Tile {
            x: 0,
            y: 0,
            width: scene.width(),
            height: scene.height(),
        };
        self.render_region(scene, aovs, whole, &mut |_, _| {})
    }

    /// Traces the pixels of `region` (inside the scene's image) only; the
    /// frame records where they sit in the whole image. `on_tile` hears of
    /// each finished tile as (tiles done, tiles in all).
    pub fn render_region(
        &mut self,
        scene: &Scene,
        aovs: &AovSet,
        region: Tile,
        on_tile: &mut dyn FnMut(usize, usize),
    ) -> Result<Rendered, RenderError> {
        let started = Instant::now();
        let key = self.prepare(scene)?;
        let (width, height) = (region.width, region.height);
        let tiles = self.tiles_for(region);
        let size = self.tile_size();
        let (tile_w, tile_h) = (size.width.min(width), size.height.min(height));
        let reuse = self
            .tiles
            .as_ref()
            .is_some_and(|t| t.width >= tile_w && t.height >= tile_h);
        if !reuse {
            self.tiles = None;
            self.tiles = Some(TileResources::new(&self.device, tile_w, tile_h)?);
        }
        let resources = self.tiles.as_mut().expect("tile resources were just made");
        let pipeline = &self.pipelines[&key];
        let descriptors = DescriptorSet::new(
            &self.layout,
            vec![
                Binding::StorageImage(Arc::clone(&resources.image)),
                Binding::StorageBuffer(Arc::clone(&resources.aov_records)),
                Binding::UniformBuffer(Arc::new(scene_parameters(&self.device, scene)?)),
            ],
        )?;

        let mut frame = Frame::zeroed(width, height, aovs);
        frame.origin = (region.x, region.y);
        frame.display = (scene.width(), scene.height());
        let mut timings = RenderTimings {
            tiles: tiles.len(),
            ..RenderTimings::default()
        };
        let mut gpu_total = Some(Duration::ZERO);
        let mut summary = TraceSummary::default();
        let groups = aov_groups(aovs);
        for (index, tile) in tiles.iter().enumerate() {
            if crate::interrupt::requested() {
                return Err(RenderError::Interrupted {
                    done: index,
                    total: tiles.len(),
                });
            }
            let push = PushConstants::for_tile(scene, *tile, groups);
            let pixels = u64::from(tile.width) * u64::from(tile.height);
            let mut commands = vec![
                GpuCommand::PrepareStorageImage(&resources.image),
                GpuCommand::Dispatch {
                    pipeline,
                    descriptors: &descriptors,
                    push_constants: push.bytes(),
                    workgroups: [
                        tile.width.div_ceil(shaders::TRACE_WORKGROUP_SIZE[0]),
                        tile.height.div_ceil(shaders::TRACE_WORKGROUP_SIZE[1]),
                        1,
                    ],
                },
                GpuCommand::CopyBuffer {
                    src: &resources.aov_records,
                    dst: &resources.aov_readback,
                    size: pixels * AOV_RECORD_BYTES,
                },
            ];
            if aovs.contains(Aov::Beauty) {
                commands.push(GpuCommand::CopyImageToBuffer {
                    image: &resources.image,
                    buffer: &resources.beauty_readback,
                    width: tile.width,
                    height: tile.height,
                });
            }
            let what = format!(
                "tile {}x{}+{}+{} of {width}x{height}",
                tile.width, tile.height, tile.x, tile.y
            );
            let gpu = self.commands.run(&commands, self.options.timeout, &what)?;
            gpu_total = gpu_total.zip(gpu).map(|(sum, t)| sum + t);

            let copy_started = Instant::now();
            summary.merge(&copy_tile(&mut frame, resources, *tile));
            timings.readback += copy_started.elapsed();
            on_tile(index + 1, tiles.len());
        }
        crate::cryptomatte::index_to_ids(&mut frame, &scene.compiled.objects);
        timings.gpu = gpu_total;
        timings.total = started.elapsed();
        Ok(Rendered {
            frame,
            timings,
            summary,
        })
    }
}

/// The scene's parameter block in a uniform buffer.
fn scene_parameters(device: &Arc<Device>, scene: &Scene) -> Result<Buffer, VkError> {
    let params = &scene.compiled.params;
    let bytes: Vec<u8> = params
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    // An empty block still needs one slot: the kernel declares at least one.
    let size = (bytes.len() as u64).max(16);
    let mut buffer = Buffer::new(
        device,
        size,
        BufferUsageFlags::UNIFORM_BUFFER,
        MemoryLocation::Upload,
    )?;
    if !buffer.write(&bytes) {
        return Err(VkError::Unsupported(
            "the scene's parameter buffer could not be written".into(),
        ));
    }
    Ok(buffer)
}

/// Copies one tile's readback buffers into the frame's planes and summarises
/// its step counts.
fn copy_tile(frame: &mut Frame, resources: &mut TileResources, tile: Tile) -> TraceSummary {
    let frame_width = frame.width as usize;
    let tile_width = tile.width as usize;
    let tile_pixels = tile_width * tile.height as usize;
    let (left, top) = (
        (tile.x - frame.origin.0) as usize,
        (tile.y - frame.origin.1) as usize,
    );
    let rows = |tile_row: usize| {
        let start = (top + tile_row) * frame_width + left;
        start..start + tile_width
    };
    if let Some(beauty) = frame.layer_mut(Aov::Beauty) {
        let bytes = resources
            .beauty_readback
            .contents()
            .expect("readback buffers are mapped");
        for tile_row in 0..tile.height as usize {
            let texels = &bytes[tile_row * tile_width * 16..(tile_row + 1) * tile_width * 16];
            let range = rows(tile_row);
            for (channel_index, channel) in beauty.channels.iter_mut().enumerate() {
                for (dst, texel) in channel[range.clone()]
                    .iter_mut()
                    .zip(texels.chunks_exact(16))
                {
                    let at = channel_index * 4;
                    *dst = f32::from_le_bytes(texel[at..at + 4].try_into().expect("4 bytes"));
                }
            }
        }
    }
    let bytes = resources
        .aov_readback
        .contents()
        .expect("readback buffers are mapped");
    let records = &bytes[..tile_pixels * AOV_RECORD_BYTES as usize];
    let float_at = |pixel: usize, index: usize| {
        let at = (pixel * AOV_RECORD.len() + index) * 4;
        f32::from_le_bytes(records[at..at + 4].try_into().expect("4 bytes"))
    };
    let mut summary = TraceSummary::default();
    for pixel in 0..tile_pixels {
        summary.add(
            float_at(pixel, STEPS_FLOAT),
            float_at(pixel, TERMINATION_FLOAT),
        );
    }
    for (index, entry) in AOV_RECORD.iter().enumerate() {
        let Some((aov, channel_index)) = entry else {
            continue;
        };
        let Some(layer) = frame.layer_mut(*aov) else {
            continue;
        };
        let channel = &mut layer.channels[*channel_index];
        for tile_row in 0..tile.height as usize {
            let first = tile_row * tile_width;
            for (offset, dst) in channel[rows(tile_row)].iter_mut().enumerate() {
                *dst = float_at(first + offset, index);
            }
        }
    }
    summary
}
