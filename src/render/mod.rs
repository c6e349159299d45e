//! The GPU renderer: compiles a scene's kernel (pipelines cached by the
//! scene's structure, so new parameter values need no recompilation), splits
//! the image into tiles, traces each with one dispatch (one invocation per
//! pixel) while the tile before is read back, and hands out each finished
//! row of tiles as a band (or assembles them into one `Frame`), so an image
//! of any size passes through bounded memory. It never writes files.

mod kernel;
mod params;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ash::vk::{self, BufferUsageFlags, DescriptorType};

use crate::environment::Environment;
use crate::film::{Aov, AovSet, Frame, PlaneSlot, Termination, AOVS};
use crate::march::{Evaluation, MarchBand, SampleMarch};
use crate::scene::{Scene, Specialize};
use crate::sdf::cull::DATA_WIDTH;
use crate::sdf::heightfield;
use crate::shader::{kernel as shaders, Compiled, ShaderError};
use crate::stats::TraceSummary;
use crate::texture::{self, Texture};
use crate::vk::{
    AddressMode, Binding, Buffer, Commands, ComputePipeline, DescriptorSet, Device, DeviceKind,
    GpuCommand, ImageLevel, LayoutBinding, MemoryLocation, MipChain, PipelineLayout, SampledImage,
    Sampler, StorageImage, VkError,
};

/// The kernel's binding of the material-map array (src/texture.rs).
const MATERIAL_MAPS_BINDING: usize = 7;

/// The material-map array as uploaded, and the maps it was made from.
type HeldMaps = (Vec<Arc<SampledImage>>, Vec<Arc<Texture>>);

/// Why a render failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A Vulkan call failed: out of device memory, a lost device, a tile
    /// past `RenderOptions::timeout`, or a limit the device cannot meet.
    #[error(transparent)]
    Vulkan(#[from] VkError),
    /// The scene's kernel did not compile. For user WGSL this is the user's
    /// error, located in their file; for generated code it is a bug.
    #[error("the scene's shader does not compile: {0}")]
    Shader(ShaderError),
    /// The driver would cut the scene's rays short (see `LAVAPIPE_LOOP_LIMIT`).
    #[error(
        "this scene's rays may run up to {bound} loop iterations in one shader invocation \
         ((1 + spp) x (max_steps + lights x (1 + shadow max_steps) + AO taps)), but {device} \
         ends every invocation's loops after {LAVAPIPE_LOOP_LIMIT} in all and would report \
         the cut rays as misses: lower render.max_steps, render.spp or \
         shading.shadows.max_steps, or render on a GPU"
    )]
    LoopLimit {
        /// The most loop iterations one invocation of the scene may run
        /// ([`loop_iterations_bound`]).
        bound: u64,
        /// The device's name, as the driver reports it.
        device: String,
    },
    /// A user's kernel (`RenderOptions::kernel`) declares another interface
    /// than the renderer binds; the sentence names its file and the first
    /// difference.
    #[error("{0}")]
    Interface(String),
    /// A deep output's march log does not fit the device even in the
    /// smallest tile.
    #[error("{0}")]
    MarchLog(#[from] MarchLogTooLarge),
    /// A stop was requested (SIGINT or SIGTERM) before the tile `done + 1`.
    #[error("interrupted after {done} of {total} tiles")]
    Interrupted {
        /// Tiles finished before the stop.
        done: usize,
        /// Tiles of the whole render.
        total: usize,
    },
}

pub use kernel::{check_interface, written_aovs, UserKernel};
pub(crate) use params::strata_columns;
use params::PushConstants;
pub use params::{Tile, TileSize};

/// One vec4 plane of the kernel's AOV output: the group bit that asks for
/// it (0 for the plane always written) and what each float holds, as (AOV,
/// channel index), `None` for padding; laid out from the AOV table's
/// `plane` slots, which must match the layout comment in trace.wgsl. The
/// beauty lives in the image.
#[derive(Clone, Copy)]
struct AovPlane {
    group: u32,
    floats: [Option<(Aov, usize)>; 4],
}

const PLANE_COUNT: usize = shaders::TRACE_AOV_PLANES as usize;

/// Every plane in the kernel's order; a dispatch writes the first and those
/// of its requested groups, packed in this order.
const AOV_PLANES: [AovPlane; PLANE_COUNT] = aov_planes();

/// Lays each AOV's channels out from its slot, four floats to a plane;
/// fails the build where two channels share a float or a plane mixes groups.
const fn aov_planes() -> [AovPlane; PLANE_COUNT] {
    const UNSET: u32 = u32::MAX;
    let mut planes = [AovPlane {
        group: UNSET,
        floats: [None; 4],
    }; PLANE_COUNT];
    let mut row = 0;
    while row < AOVS.len() {
        let spec = AOVS[row];
        if let Some(slot) = spec.plane {
            let mut channel = 0;
            while channel < spec.channels.len() {
                let float = slot.float + channel;
                let plane = &mut planes[slot.plane + float / 4];
                assert!(plane.floats[float % 4].is_none(), "two AOVs share a float");
                assert!(
                    plane.group == UNSET || plane.group == spec.group,
                    "a plane mixes AOV groups"
                );
                plane.group = spec.group;
                plane.floats[float % 4] = Some((spec.aov, channel));
                channel += 1;
            }
        }
        row += 1;
    }
    let mut plane = 0;
    while plane < PLANE_COUNT {
        assert!(planes[plane].group != UNSET, "a plane holds no AOV");
        plane += 1;
    }
    planes
}

/// Bytes of one pixel in one plane.
const PLANE_TEXEL_BYTES: u64 = 16;
/// Where the step count and termination code sit in the first plane, the
/// one every dispatch writes (the trace summary reads them).
const STEPS_FLOAT: usize = first_plane_float(Aov::Steps);
const TERMINATION_FLOAT: usize = first_plane_float(Aov::Termination);

const fn first_plane_float(aov: Aov) -> usize {
    match AOVS[aov as usize].plane {
        Some(PlaneSlot { plane: 0, float }) => float,
        _ => panic!("the trace summary reads an AOV of the first plane"),
    }
}

/// The planes a dispatch with `groups` writes, in buffer order.
fn planes_written(groups: u32) -> Vec<&'static AovPlane> {
    AOV_PLANES
        .iter()
        .filter(|plane| plane.group == 0 || groups & plane.group != 0)
        .collect()
}

/// The kernel's `aov_groups` bits (AOV_GROUP_* in trace.wgsl) for a request.
fn aov_groups(aovs: &AovSet) -> u32 {
    aovs.iter().fold(0, |groups, aov| groups | aov.spec().group)
}

/// The default tile's pixels on a CPU driver: the seed presets' costliest,
/// 50 smooth-blended primitives, trace at 0.4 Mpix/s on two cores with
/// lavapipe, so a 65,536-pixel dispatch takes about 0.16 s.
pub(crate) const CPU_TILE_PIXELS: u32 = 256 * 256;
/// The widest default tile on a CPU driver: a row of an image up to this
/// wide is one tile.
pub(crate) const CPU_TILE_WIDTH: u32 = 8192;
/// The default tile on a GPU: big enough to fill one.
pub(crate) const GPU_TILE: TileSize = TileSize::square(512);

/// Mesa's llvmpipe (lavapipe) ends the loops of one shader invocation after
/// this many iterations in all (`LP_MAX_TGSI_LOOP_ITERATIONS`), silently.
pub(crate) const LAVAPIPE_LOOP_LIMIT: u64 = 65535;

/// The most loop iterations one invocation of `scene`'s kernel can run,
/// user WGSL loops aside: per sample, the march, the shading's light loop
/// with a shadow march per light, and the AO taps, with a margin for the
/// cryptomatte bookkeeping.
pub fn loop_iterations_bound(scene: &Scene) -> u64 {
    let render = &scene.file.render;
    let shading = &scene.file.shading;
    let lights = scene.file.lights_in_use().len() as u64;
    let shadow_steps = shading
        .shadows
        .as_ref()
        .map_or(0, |s| u64::from(s.max_steps));
    let ao_taps = shading.ao.as_ref().map_or(0, |ao| u64::from(ao.taps));
    let samples = 1 + if render.spp > 1 {
        u64::from(render.spp)
    } else {
        0
    };
    let per_sample = u64::from(render.max_steps) + lights * (1 + shadow_steps) + ao_taps + 8;
    samples * per_sample + 64
}

/// The least a kernel's first dispatch (one workgroup) may take: where the
/// driver compiles the kernel (lavapipe's JIT took up to 3 s here), which
/// `RenderOptions::timeout`, a bound on tracing a tile, is not about.
pub const FIRST_DISPATCH_TIMEOUT: Duration = Duration::from_secs(60);

/// How long an image's upload (scene data, height images, the environment)
/// may take, whatever `--timeout` says of a tile.
const UPLOAD_TIMEOUT: Duration = Duration::from_secs(60);

/// The width and height of an image holding `count` texels in rows of at
/// most `row`.
fn rows_of(count: usize, row: usize) -> (usize, usize) {
    (count.min(row), count.div_ceil(row))
}

/// The most bytes of AOVs one row of tiles (one band) may hold.
pub const BAND_BYTES: u64 = 96 * 1024 * 1024;

/// Uploads a material map as `R16G16B16A16_SFLOAT` with its full mip
/// chain, made as `chain` says (by the host, or blitted on the device from
/// level 0 alone), waited for up to `timeout`: what a renderer does with
/// each map a scene names.
pub fn upload_texture(
    device: &Arc<Device>,
    texture: &Texture,
    chain: MipChain,
    timeout: Duration,
) -> Result<Arc<SampledImage>, VkError> {
    let given = match chain {
        MipChain::Uploaded => texture.level_count(),
        MipChain::Blitted => 1,
    };
    let bytes: Vec<Vec<u8>> = (0..given).map(|i| texture.level(i).half_bytes()).collect();
    let levels: Vec<ImageLevel<'_>> = bytes
        .iter()
        .enumerate()
        .map(|(i, texels)| ImageLevel {
            width: texture.level(i).width,
            height: texture.level(i).height,
            texels,
        })
        .collect();
    let format = vk::Format::R16G16B16A16_SFLOAT;
    SampledImage::upload(device, format, 8, &levels, chain, timeout)
}

/// An upload's error, an unsupported image's beginning with `what` it was
/// for.
fn with_purpose(err: VkError, what: &str) -> VkError {
    match err {
        VkError::Unsupported(why) => VkError::Unsupported(format!("{what}: {why}")),
        other => other,
    }
}

/// How a [`Renderer`] tiles, bounds and compiles its renders; the
/// defaults suit both lavapipe and a GPU.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// The largest tile; each tile is one dispatch. `None` picks one by
    /// the device: on a CPU driver such as lavapipe, where one invocation
    /// is far slower, a band as wide as the image (up to `CPU_TILE_WIDTH`)
    /// of about `CPU_TILE_PIXELS`; `GPU_TILE` on a GPU.
    pub tile: Option<TileSize>,
    /// How long one tile may take on the GPU before the render fails (a
    /// kernel's first dispatch, one workgroup where the driver may compile
    /// it, waits at least `FIRST_DISPATCH_TIMEOUT`).
    pub timeout: Duration,
    /// The most device memory the session may allocate, in bytes; `None`
    /// leaves it to the driver.
    pub device_memory_limit: Option<u64>,
    /// The most compiled kernels kept; the least recently used goes first.
    pub pipeline_cache: usize,
    /// Compile kernels with SPIR-V debug info (names and WGSL lines), for
    /// capture tools and validation messages.
    pub debug_info: bool,
    /// Ask the driver to keep each kernel's statistics and internal
    /// representations, for [`Renderer::executables`].
    pub capture_executables: bool,
    /// The user's kernel to trace with in place of shaders/trace.wgsl
    /// (never specialised); it must match the renderer's interface
    /// ([`check_interface`]), and a render should ask only for the AOVs it
    /// writes ([`written_aovs`]).
    pub kernel: Option<UserKernel>,
    /// Where material maps' mip levels are made: by blits on the device
    /// from level 0 alone (the default: 0.45-0.76x the time on lavapipe,
    /// BENCHMARKS.md "Mip chains", and less to upload on any device) or on
    /// the host (the CPU reference's own chain, uploaded with level 0).
    /// Both compute the same levels, to half-float rounding.
    pub mip_chain: MipChain,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            tile: None,
            timeout: Duration::from_secs(60),
            device_memory_limit: None,
            pipeline_cache: 32,
            debug_info: false,
            capture_executables: false,
            kernel: None,
            mip_chain: MipChain::Blitted,
        }
    }
}

/// Which kernel traced a render, and what compiling it took.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelReport {
    /// The scene's values baked in (`render.specialize`), or read from buffers.
    pub specialized: bool,
    /// naga's WGSL-to-SPIR-V time and the driver's pipeline creation, or
    /// `None` when the kernel came from the cache.
    pub compile: Option<(Duration, Duration)>,
    /// The wall time of a one-workgroup dispatch made before a kernel's
    /// first tile, or `None` when the kernel had been dispatched before:
    /// drivers that compile at the first dispatch (lavapipe JITs there, up
    /// to hundreds of milliseconds) pay it here, so the tiles' GPU time is
    /// the trace's.
    pub first_dispatch: Option<Duration>,
}

/// Time spent, summed over tiles.
#[derive(Debug, Clone, Default)]
pub struct RenderTimings {
    /// From GPU timestamps around the dispatches; `None` without timestamp support.
    pub gpu: Option<Duration>,
    /// Each tile's dispatch, from the same timestamps, in tile order.
    pub tile_gpu: Vec<Duration>,
    /// Compute shader invocations of every dispatch, from a pipeline
    /// statistics query; `None` where the device has none.
    pub invocations: Option<u64>,
    /// Host time copying tiles out of mapped memory into the frame.
    pub readback: Duration,
    /// Wall time of the whole render call.
    pub total: Duration,
    /// Tiles dispatched (one dispatch each).
    pub tiles: usize,
}

/// A finished render: its pixels and what making them took.
#[derive(Debug)]
pub struct Rendered {
    /// The requested AOVs of every pixel traced.
    pub frame: Frame,
    /// GPU, readback and wall time, summed over the tiles.
    pub timings: RenderTimings,
    /// Which kernel traced it, and its compile time if it was compiled now.
    pub kernel: KernelReport,
    /// Over every primary ray, whichever AOVs were requested.
    pub summary: TraceSummary,
}

/// What one tile in flight needs: its command buffer, the image and planes
/// the kernel writes, and host-visible copies to read back. Two slots let the
/// GPU trace one tile while the host copies out the one before.
struct TileSlot {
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
    fn new(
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
    fn aov_output(&mut self) -> &mut Arc<Buffer> {
        self.aov_readback.as_mut().unwrap_or(&mut self.aov_planes)
    }
}

/// The two tile slots, sized for the largest tile (and its march log) and
/// reused.
struct TileResources {
    width: u32,
    height: u32,
    log_bytes: u64,
    /// Device memory the slots took, for a budget to count as free again
    /// when they are replaced.
    memory: u64,
    slots: [TileSlot; 2],
}

impl TileResources {
    fn new(device: &Arc<Device>, width: u32, height: u32, log_bytes: u64) -> Result<Self, VkError> {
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

    fn holds(&self, width: u32, height: u32, log_bytes: u64) -> bool {
        self.width >= width && self.height >= height && self.log_bytes >= log_bytes
    }
}

/// The most bytes one tile's march log may take, in each of its device and
/// readback buffers (a deep output's log grows with steps and samples).
pub const MARCH_LOG_TILE_BYTES: u64 = 64 * 1024 * 1024;

/// The largest storage buffer every Vulkan device binds
/// (`maxStorageBufferRange` is at least 2^27 bytes).
pub const MIN_STORAGE_BUFFER_RANGE: u64 = 1 << 27;

/// Bytes of one pixel's march log in a tile's buffer: for each beauty
/// sample, its header and room for `max_steps` evaluations, two to a vec4
/// (trace.wgsl's `march_log_record`).
pub fn march_log_pixel_bytes(scene: &Scene) -> u64 {
    let render = &scene.file.render;
    let samples = if render.spp > 1 { render.spp } else { 1 };
    let record =
        u64::from(shaders::TRACE_MARCH_LOG_HEADER) + u64::from(render.max_steps).div_ceil(2);
    u64::from(samples) * record * PLANE_TEXEL_BYTES
}

/// Device memory the two tile slots take per pixel of a tile with `log`
/// bytes of march log per pixel: each slot's beauty image and readback,
/// and its planes buffer and readback.
fn slots_pixel_bytes(log: u64) -> u64 {
    let planes = PLANE_TEXEL_BYTES * PLANE_COUNT as u64 + log;
    2 * (2 * StorageImage::BYTES_PER_PIXEL + 2 * planes)
}

/// Device memory kept free of a deep output's tiles for what else a render
/// allocates and for the driver's rounding of each allocation.
const MARCH_LOG_MARGIN: u64 = 1024 * 1024;

/// The side of the smallest tile: one workgroup.
const SMALLEST_TILE: u32 = shaders::TRACE_WORKGROUP_SIZE[0];

/// Why a deep output's march log cannot be traced: even the smallest tile
/// (one 8x8 workgroup, two in flight) needs more than there is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MarchLogTooLarge {
    /// One pixel's march (every sample's `max_steps` evaluations) is too
    /// large for a tile's buffer.
    #[error(
        "--deep: a pixel's march log takes {pixel_bytes} bytes ({samples} sample(s) of up to {max_steps} steps), so the smallest tile ({SMALLEST_TILE}x{SMALLEST_TILE} pixels) needs {tile_bytes} bytes in one buffer, more than the {limit} a tile's march log may take: lower render.max_steps or render.spp"
    )]
    Tile {
        /// Log bytes per pixel.
        pixel_bytes: u64,
        /// Beauty samples per pixel.
        samples: u32,
        /// The step budget.
        max_steps: u32,
        /// What the smallest tile's buffer needs.
        tile_bytes: u64,
        /// What one buffer may hold.
        limit: u64,
    },
    /// The device memory budget cannot hold a band of the smallest tiles.
    #[error(
        "--max-device-memory: {available_mib:.1} MiB cannot hold a band of the deep output's march log: its smallest tiles ({SMALLEST_TILE}x{SMALLEST_TILE} pixels, two in flight) need {needed_mib:.1} MiB; raise --max-device-memory or lower render.max_steps or render.spp"
    )]
    Budget {
        /// What the two smallest tile slots need, in MiB.
        needed_mib: f64,
        /// What the budget leaves for them, in MiB.
        available_mib: f64,
    },
}

/// The most pixels a tile may have with `log` bytes of march log per pixel:
/// its buffers within `MARCH_LOG_TILE_BYTES` and the device's
/// `storage_range`, and the two slots within `available` device memory
/// (`None`: no budget). At least the smallest tile, or an error.
pub fn march_tile_area(
    scene: &Scene,
    storage_range: u64,
    available: Option<u64>,
) -> Result<u64, MarchLogTooLarge> {
    let log = march_log_pixel_bytes(scene);
    let planes = PLANE_TEXEL_BYTES * PLANE_COUNT as u64 + log;
    let buffer = MARCH_LOG_TILE_BYTES.min(storage_range);
    let mut area = (buffer / log.max(1)).min(storage_range / planes);
    let smallest = u64::from(SMALLEST_TILE * SMALLEST_TILE);
    if area < smallest {
        let render = &scene.file.render;
        return Err(MarchLogTooLarge::Tile {
            pixel_bytes: log,
            samples: render.spp,
            max_steps: render.max_steps,
            tile_bytes: smallest * log,
            limit: buffer,
        });
    }
    if let Some(available) = available {
        area = area.min(available / slots_pixel_bytes(log));
        if area < smallest {
            let mib = |bytes: u64| bytes as f64 / (1024.0 * 1024.0);
            return Err(MarchLogTooLarge::Budget {
                needed_mib: mib(smallest * slots_pixel_bytes(log)),
                available_mib: mib(available),
            });
        }
    }
    Ok(area)
}

/// Worst-case host bytes of one pixel's march in a band: every sample out
/// of steps.
fn march_band_pixel_bytes(scene: &Scene) -> u64 {
    let render = &scene.file.render;
    let samples = u64::from(render.spp.max(1));
    let sample = std::mem::size_of::<SampleMarch>() as u64;
    let evaluation = std::mem::size_of::<Evaluation>() as u64;
    samples * (sample + u64::from(render.max_steps) * evaluation)
}

/// What tracing a region returns besides its pixels.
#[derive(Debug, Clone, Default)]
pub(crate) struct Traced {
    pub(crate) timings: RenderTimings,
    pub(crate) kernel: KernelReport,
    /// Over every primary ray, whichever AOVs were requested.
    pub(crate) summary: TraceSummary,
    /// Bytes of the largest tile's march log (0 without one).
    pub(crate) march_log_tile_bytes: u64,
}

/// Traces scenes on one Vulkan device. It keeps what renders share: the
/// compiled kernels (by scene structure, so new values of the same scene
/// reuse one) and the tile buffers, which grow to the largest tile seen.
pub struct Renderer {
    // Field order is drop order: everything made from the device goes first.
    tiles: Option<TileResources>,
    /// Compiled kernels by the scene structure they trace, with when each
    /// was last used (in `prepare` calls), for evicting the oldest.
    pipelines: HashMap<String, (Arc<ComputePipeline>, u64)>,
    /// Kernels compiled but never dispatched: their first render makes a
    /// warm-up dispatch first (see `KernelReport::first_dispatch`).
    undispatched: std::collections::HashSet<String>,
    /// `prepare` calls so far, and kernels compiled so far.
    prepared: u64,
    compiled: usize,
    /// The scene-data image of the last render's scene, and the texels it
    /// was made from, so frames with the same data upload nothing.
    scene_data: Option<(Arc<SampledImage>, Vec<[f32; 4]>)>,
    /// The heightfield-data image of the last render's scene, and the
    /// values it was made from, so frames and jobs with the same height
    /// images upload nothing.
    heights: Option<(Arc<SampledImage>, Arc<[f32]>)>,
    /// The environment image of the last render's scene (a black texel
    /// for none), and the environment it was made from.
    environment: Option<(Arc<SampledImage>, Option<Arc<Environment>>)>,
    /// The material-map images of the last render's scene, the array's
    /// unused elements one white texel, and the maps they were made from,
    /// so frames and jobs with the same maps upload nothing.
    material_maps: Option<HeldMaps>,
    material_sampler: Arc<Sampler>,
    layout: Arc<PipelineLayout>,
    device: Arc<Device>,
    options: RenderOptions,
}

impl Renderer {
    /// A renderer on `device`; compiles nothing yet. Fails with
    /// [`VkError::Unsupported`] for a tile of zero width or height, or with
    /// the driver's error if the pipeline layout cannot be made.
    pub fn new(device: Arc<Device>, options: RenderOptions) -> Result<Self, VkError> {
        if options.tile.is_some_and(|t| t.width == 0 || t.height == 0) {
            return Err(VkError::Unsupported("tile size must be at least 1".into()));
        }
        let types = [
            DescriptorType::STORAGE_IMAGE,
            DescriptorType::STORAGE_BUFFER,
            DescriptorType::UNIFORM_BUFFER,
            // The same parameters, read as storage (see scene_fields in
            // src/sdf/compile.rs).
            DescriptorType::STORAGE_BUFFER,
            // The culled unions' children (src/sdf/cull.rs).
            DescriptorType::SAMPLED_IMAGE,
            // The heightfields' values (src/sdf/heightfield.rs).
            DescriptorType::SAMPLED_IMAGE,
            // The environment (src/environment.rs).
            DescriptorType::SAMPLED_IMAGE,
            // The material maps, an array (src/texture.rs), and their sampler.
            DescriptorType::SAMPLED_IMAGE,
            DescriptorType::SAMPLER,
        ];
        let bindings: Vec<LayoutBinding> = types
            .iter()
            .enumerate()
            .map(|(binding, ty)| LayoutBinding {
                binding: binding as u32,
                ty: *ty,
                count: if binding == MATERIAL_MAPS_BINDING {
                    texture::MAX_MAPS as u32
                } else {
                    1
                },
            })
            .collect();
        let layout = Arc::new(
            PipelineLayout::with_bindings(&device, &bindings, shaders::TRACE_IMMEDIATE_SIZE)?
                .named("trace kernel layout"),
        );
        let material_sampler = Arc::new(
            Sampler::linear(&device, AddressMode::Repeat, AddressMode::Repeat)?
                .named("material map sampler"),
        );
        Ok(Self {
            tiles: None,
            scene_data: None,
            heights: None,
            environment: None,
            material_maps: None,
            material_sampler,
            pipelines: HashMap::new(),
            undispatched: std::collections::HashSet::new(),
            prepared: 0,
            compiled: 0,
            layout,
            device,
            options,
        })
    }

    /// Kernels held now (one per distinct scene structure, up to the option's
    /// `pipeline_cache`).
    pub fn cached_pipelines(&self) -> usize {
        self.pipelines.len()
    }

    /// Kernels compiled over the renderer's life, evicted ones included.
    pub fn compiled_pipelines(&self) -> usize {
        self.compiled
    }

    /// Compiles (or finds) the kernel a render of `aovs` of `scene` uses,
    /// so that a later render's timings leave the compile out.
    pub fn prepare_render(
        &mut self,
        scene: &Scene,
        aovs: &AovSet,
    ) -> Result<KernelReport, RenderError> {
        let frame = PushConstants::for_frame(scene, aov_groups(aovs));
        self.prepare_frame(scene, &frame).map(|(_, report)| report)
    }

    /// What the driver made of the kernel a render of `aovs` of `scene`
    /// uses; the renderer must have been made with
    /// `RenderOptions::capture_executables`.
    pub fn executables(
        &mut self,
        scene: &Scene,
        aovs: &AovSet,
    ) -> Result<Vec<crate::vk::Executable>, RenderError> {
        let frame = PushConstants::for_frame(scene, aov_groups(aovs));
        let (key, _) = self.prepare_frame(scene, &frame)?;
        Ok(self.pipelines[&key].0.executables()?)
    }

    /// The kernel for a frame of `scene` with `frame`'s push constants:
    /// specialised or generic as the scene says; returns its cache key.
    fn prepare_frame(
        &mut self,
        scene: &Scene,
        frame: &PushConstants,
    ) -> Result<(String, KernelReport), RenderError> {
        if let Some(kernel) = self.options.kernel.clone() {
            let (key, compile) =
                self.prepare_kernel(kernel.cache_key(scene), scene, |options| {
                    let compiled = kernel
                        .compile(scene, options)
                        .map_err(RenderError::Shader)?;
                    check_interface(&compiled, &kernel.path)
                        .and_then(|()| kernel.check_record(scene))
                        .map_err(RenderError::Interface)?;
                    Ok(compiled)
                })?;
            return Ok((
                key,
                KernelReport {
                    specialized: false,
                    compile,
                    first_dispatch: None,
                },
            ));
        }
        let varying = scene.varying_slots();
        let specialized = scene
            .specializes()
            .then(|| crate::assembly::specialized_scene_segments(scene, &varying))
            .flatten();
        let report_specialized = specialized.is_some();
        let (key, compile) = match specialized {
            Some(segments) => {
                // The scene's code and the baked frame values key it; the
                // tracer's text follows from them.
                let varying_members = match scene.file.render.specialize {
                    Specialize::Auto => {
                        let samples: Vec<PushConstants> = scene
                            .animation_samples()
                            .iter()
                            .map(|sample| PushConstants::for_frame(sample, 0))
                            .collect();
                        PushConstants::varying_members(&samples)
                    }
                    _ => Vec::new(),
                };
                let (constructor, members) = frame.baked(&varying_members);
                let mut key = crate::shader::segments_key(&segments);
                key.push_str(&constructor);
                key.push_str(&members.join(","));
                self.prepare_kernel(key, scene, |options| {
                    let segments = crate::assembly::specialized(
                        scene,
                        segments,
                        &varying,
                        &constructor,
                        &members,
                    );
                    crate::shader::compile_with(&segments, options).map_err(RenderError::Shader)
                })?
            }
            None => {
                let key = crate::assembly::structure_key(scene);
                self.prepare_kernel(key, scene, |options| {
                    crate::shader::compile_with(&crate::assembly::segments(scene), options)
                        .map_err(RenderError::Shader)
                })?
            }
        };
        Ok((
            key,
            KernelReport {
                specialized: report_specialized,
                compile,
                first_dispatch: None,
            },
        ))
    }

    /// Finds the kernel cached under `key` or builds it for `scene` with
    /// `compile`; returns the key and, if it compiled, naga's and the
    /// driver's times.
    fn prepare_kernel(
        &mut self,
        key: String,
        scene: &Scene,
        compile: impl FnOnce(&crate::shader::CompileOptions) -> Result<Compiled, RenderError>,
    ) -> Result<(String, Option<(Duration, Duration)>), RenderError> {
        self.prepared += 1;
        if let Some((_, last_used)) = self.pipelines.get_mut(&key) {
            *last_used = self.prepared;
            return Ok((key, None));
        }
        let started = Instant::now();
        let options = crate::shader::CompileOptions {
            debug_info: self
                .options
                .debug_info
                .then(|| crate::shader::debug_file_name(&scene.source)),
        };
        let compiled = compile(&options)?;
        let naga = started.elapsed();
        if compiled.immediate_members.len() != shaders::TRACE_IMMEDIATE_MEMBERS.len()
            || compiled.immediate_size != shaders::TRACE_IMMEDIATE_SIZE
        {
            return Err(RenderError::Shader(ShaderError {
                file: "shaders/trace.wgsl".into(),
                line: 0,
                column: 0,
                message: "the kernel's push constants differ from the build's reflection".into(),
                source_line: String::new(),
            }));
        }
        let started = Instant::now();
        let pipeline = if self.options.capture_executables {
            ComputePipeline::capturing_executables(&self.layout, &compiled)?
        } else {
            ComputePipeline::new(&self.layout, &compiled)?
        }
        .named(&format!("{} kernel {}", scene.source, self.compiled + 1));
        let creation = started.elapsed();
        // A long batch of distinct scenes must not hold every kernel it
        // ever compiled: JIT drivers keep megabytes of code per pipeline.
        if self.pipelines.len() >= self.options.pipeline_cache.max(1) {
            let oldest = self
                .pipelines
                .iter()
                .min_by_key(|(_, (_, last_used))| *last_used)
                .map(|(key, _)| key.clone());
            if let Some(oldest) = oldest {
                self.pipelines.remove(&oldest);
                self.undispatched.remove(&oldest);
            }
        }
        self.pipelines
            .insert(key.clone(), (Arc::new(pipeline), self.prepared));
        self.undispatched.insert(key.clone());
        self.compiled += 1;
        Ok((key, Some((naga, creation))))
    }

    /// Whether it traces with a user's kernel (`RenderOptions::kernel`).
    pub fn has_user_kernel(&self) -> bool {
        self.options.kernel.is_some()
    }

    /// Uploads one level of `width` x `height` texels of `format`
    /// (`texel_bytes` each, rows padded with zeros to whole rows), named
    /// `name`; an image the device cannot hold is an error that begins with
    /// what it was for.
    fn upload_image(
        &self,
        format: vk::Format,
        texel_bytes: u64,
        (width, height): (usize, usize),
        mut bytes: Vec<u8>,
        what: &str,
        name: &str,
    ) -> Result<Arc<SampledImage>, RenderError> {
        bytes.resize(width * height * texel_bytes as usize, 0);
        let level = ImageLevel {
            width: width as u32,
            height: height as u32,
            texels: &bytes,
        };
        self.upload_levels(
            format,
            texel_bytes,
            &[level],
            MipChain::Uploaded,
            what,
            name,
        )
    }

    /// A material map and its mip chain, as [`Self::upload_image`] names
    /// and fails.
    fn upload_texture(
        &self,
        texture: &Texture,
        what: &str,
        name: &str,
    ) -> Result<Arc<SampledImage>, RenderError> {
        let image = upload_texture(
            &self.device,
            texture,
            self.options.mip_chain,
            self.upload_timeout(),
        )
        .map_err(|err| with_purpose(err, what))?;
        Ok(image.named(name))
    }

    fn upload_levels(
        &self,
        format: vk::Format,
        texel_bytes: u64,
        levels: &[ImageLevel<'_>],
        chain: MipChain,
        what: &str,
        name: &str,
    ) -> Result<Arc<SampledImage>, RenderError> {
        let image = SampledImage::upload(
            &self.device,
            format,
            texel_bytes,
            levels,
            chain,
            self.upload_timeout(),
        )
        .map_err(|err| with_purpose(err, what))?;
        Ok(image.named(name))
    }

    /// `--timeout` bounds a tile's trace; an upload is no tile.
    fn upload_timeout(&self) -> Duration {
        self.options.timeout.max(UPLOAD_TIMEOUT)
    }

    /// The scene-data image of `scene` (one texel for a scene without
    /// culled unions, which reads none), uploaded unless the last render's
    /// held the same texels.
    fn scene_data(&mut self, scene: &Scene) -> Result<Arc<SampledImage>, RenderError> {
        let texels: &[[f32; 4]] = match scene.compiled.data.as_slice() {
            [] => &[[0.0; 4]],
            data => data,
        };
        if let Some((image, held)) = &self.scene_data {
            if held.as_slice() == texels {
                return Ok(Arc::clone(image));
            }
        }
        self.scene_data = None;
        let (width, height) = rows_of(texels.len(), DATA_WIDTH);
        let bytes: Vec<u8> = texels
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let image = self.upload_image(
            vk::Format::R32G32B32A32_SFLOAT,
            16,
            (width, height),
            bytes,
            &format!(
                "the scene's culled unions need {} texels of scene data ({width}x{height})",
                texels.len()
            ),
            &format!("{} scene data", scene.source),
        )?;
        self.scene_data = Some((Arc::clone(&image), texels.to_vec()));
        Ok(image)
    }

    /// The heightfield-data image of `scene` (one texel for a scene without
    /// heightfields, which reads none), uploaded unless the last render's
    /// held the same values.
    fn heights(&mut self, scene: &Scene) -> Result<Arc<SampledImage>, RenderError> {
        let values: &[f32] = match &*scene.compiled.heights {
            [] => &[0.0],
            values => values,
        };
        if let Some((image, held)) = &self.heights {
            if **held == *values {
                return Ok(Arc::clone(image));
            }
        }
        self.heights = None;
        let (width, height) = rows_of(values.len(), heightfield::DATA_WIDTH);
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let image = self.upload_image(
            vk::Format::R32_SFLOAT,
            4,
            (width, height),
            bytes,
            &format!(
                "the scene's heightfields need {} values of height data ({width}x{height})",
                values.len()
            ),
            &format!("{} heightfield data", scene.source),
        )?;
        self.heights = Some((Arc::clone(&image), Arc::from(values)));
        Ok(image)
    }

    /// The environment image of `scene` (one black texel without one),
    /// uploaded unless the last render's was made from the same.
    fn environment(&mut self, scene: &Scene) -> Result<Arc<SampledImage>, RenderError> {
        let wanted = scene.environment().map(|(e, _)| Arc::clone(e));
        if let Some((image, held)) = &self.environment {
            let same = match (held, &wanted) {
                (None, None) => true,
                (Some(a), Some(b)) => Arc::ptr_eq(a, b) || a == b,
                _ => false,
            };
            if same {
                return Ok(Arc::clone(image));
            }
        }
        self.environment = None;
        let black = [[0.0f32; 4]];
        let (width, height, texels) = match &wanted {
            Some(e) => (e.width, e.height, e.texels.as_slice()),
            None => (1, 1, &black[..]),
        };
        let bytes: Vec<u8> = texels
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let image = self.upload_image(
            vk::Format::R32G32B32A32_SFLOAT,
            16,
            (width as usize, height as usize),
            bytes,
            &format!("the scene's {width}x{height} environment"),
            &format!("{} environment", scene.source),
        )?;
        self.environment = Some((Arc::clone(&image), wanted));
        Ok(image)
    }

    /// The material-map array of `scene` ([`texture::MAX_MAPS`] images, a
    /// white texel for each the scene leaves unused), uploaded unless the
    /// last render's was made from the same maps.
    fn material_maps(&mut self, scene: &Scene) -> Result<Vec<Arc<SampledImage>>, RenderError> {
        let wanted: Vec<Arc<Texture>> = scene
            .material_maps()
            .map(|map| Arc::clone(&map.texture))
            .collect();
        if let Some((images, held)) = &self.material_maps {
            let same = held.len() == wanted.len()
                && held
                    .iter()
                    .zip(&wanted)
                    .all(|(a, b)| Arc::ptr_eq(a, b) || a == b);
            if same {
                return Ok(images.clone());
            }
        }
        self.material_maps = None;
        let white = Texture::from_linear(1, 1, &[[1.0; 4]]).expect("white is a texel");
        let mut images = Vec::with_capacity(texture::MAX_MAPS);
        for (index, map) in scene.material_maps().enumerate() {
            let texture = &map.texture;
            images.push(self.upload_texture(
                texture,
                &format!(
                    "the material map {} ({}x{})",
                    map.name,
                    texture.width(),
                    texture.height()
                ),
                &format!("{} material map {index}", scene.source),
            )?);
        }
        if images.len() < texture::MAX_MAPS {
            let unused = self.upload_texture(
                &white,
                "an unused material map",
                &format!("{} unused material maps", scene.source),
            )?;
            images.resize(texture::MAX_MAPS, unused);
        }
        self.material_maps = Some((images.clone(), wanted));
        Ok(images)
    }

    /// Traces later renders with `kernel` (see `RenderOptions::kernel`).
    pub fn set_kernel(&mut self, kernel: Option<UserKernel>) {
        self.options.kernel = kernel;
    }

    /// The device it renders on.
    pub fn device(&self) -> &Arc<Device> {
        &self.device
    }

    /// The tiles covering `region`, row by row from the top. For an image so
    /// wide that a row of full-height tiles would pass `BAND_BYTES` of
    /// float32 AOVs, the tiles are made shorter (to a multiple of the
    /// workgroup's height), which bounds a streamed render's memory, and as
    /// much wider as the device allows, so a dispatch keeps its size.
    pub fn tiles_for(&self, region: Tile, aovs: &AovSet) -> Vec<Tile> {
        self.tiles_sized(region, aovs, 0, None)
    }

    /// As `tiles_for`, with `march_bytes` of march per pixel in a band
    /// counted against `BAND_BYTES` too, and the tile's area at most
    /// `max_area` pixels (the tile made shorter first, then narrower, in
    /// whole workgroups).
    fn tiles_sized(
        &self,
        region: Tile,
        aovs: &AovSet,
        march_bytes: u64,
        max_area: Option<u64>,
    ) -> Vec<Tile> {
        let mut size = self.tile_size(region.width);
        let channels: usize = aovs.iter().map(|aov| aov.channels().len()).sum();
        let row_bytes = u64::from(region.width) * (channels as u64 * 4 + march_bytes);
        let rows = BAND_BYTES / row_bytes.max(1);
        let [step_x, step_y] = [0, 1].map(|i| shaders::TRACE_WORKGROUP_SIZE[i]);
        let rows = u32::try_from(rows).unwrap_or(u32::MAX) / step_y * step_y;
        let rows = rows.max(step_y);
        if rows < size.height {
            let area = u64::from(size.width) * u64::from(size.height);
            let wider = u32::try_from(area / u64::from(rows)).unwrap_or(u32::MAX);
            let limit = self.device.info().max_image_dimension_2d;
            size.width = (wider.min(limit) / step_x * step_x).max(size.width);
            size.height = rows;
        }
        if let Some(area) = max_area {
            let area = u32::try_from(area).unwrap_or(u32::MAX);
            if u64::from(size.width) * u64::from(size.height) > u64::from(area) {
                let rows = (area / size.width.max(1)) / step_y * step_y;
                if rows >= step_y {
                    size.height = size.height.min(rows);
                } else {
                    size.height = step_y;
                    size.width = (area / step_y / step_x * step_x).max(step_x);
                }
            }
        }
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

    /// The tile size for a region `width` wide, within the device's image
    /// limit. A CPU device's default tile is a band across the region: the
    /// host then copies out and encodes strips a few rows tall, which it
    /// reuses down the image, where square tiles made every strip fresh
    /// memory (1080p, default AOVs, uncompressed: the copy-out 0.34x the
    /// trace in 256x256 tiles, 0.09x in 1920x32 bands; peak memory 278
    /// against 136 MB; BENCHMARKS.md "The frame as the user gets it").
    fn tile_size(&self, width: u32) -> TileSize {
        let info = self.device.info();
        let step_y = shaders::TRACE_WORKGROUP_SIZE[1];
        let tile = self.options.tile.unwrap_or(match info.kind {
            DeviceKind::Cpu => {
                let width = width.clamp(1, CPU_TILE_WIDTH);
                TileSize {
                    width,
                    height: (CPU_TILE_PIXELS / width / step_y * step_y).max(step_y),
                }
            }
            _ => GPU_TILE,
        });
        let limit = info.max_image_dimension_2d;
        TileSize {
            width: tile.width.min(limit),
            height: tile.height.min(limit),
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
    /// each finished tile as (tiles done, tiles in all), and first as
    /// (0, tiles in all) when the first tile is submitted.
    pub(crate) fn render_region(
        &mut self,
        scene: &Scene,
        aovs: &AovSet,
        region: Tile,
        on_tile: &mut dyn FnMut(usize, usize),
    ) -> Result<Rendered, RenderError> {
        let mut frame = Frame::zeroed(region.width, region.height, aovs);
        frame.origin = (region.x, region.y);
        frame.display = (scene.width(), scene.height());
        let traced = self.render_strips(scene, aovs, region, on_tile, |strip, _| {
            frame.paste_rows(&strip);
            Ok::<(), RenderError>(())
        })?;
        Ok(Rendered {
            frame,
            timings: traced.timings,
            kernel: traced.kernel,
            summary: traced.summary,
        })
    }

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

/// The scene's parameter block, bound as uniform and as storage buffer.
fn scene_parameters(device: &Arc<Device>, scene: &Scene) -> Result<Buffer, VkError> {
    let params = &scene.compiled.params;
    let bytes: Vec<u8> = params
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    // An empty block still needs one slot: the kernel declares at least one.
    let size = (bytes.len() as u64).max(16);
    let limit = u64::from(device.info().max_storage_buffer_range);
    if size > limit {
        return Err(VkError::Unsupported(format!(
            "the scene's parameter block is {size} bytes ({} slots), but {} reads at most {limit} bytes from a storage buffer: use fewer objects or another device",
            params.len(),
            device.info().name
        )));
    }
    let mut buffer = Buffer::new(
        device,
        size,
        BufferUsageFlags::UNIFORM_BUFFER | BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::Upload,
    )?
    .named(&format!("{} parameters", scene.source));
    if !buffer.write(&bytes) {
        return Err(VkError::Unsupported(
            "the scene's parameter buffer could not be written".into(),
        ));
    }
    Ok(buffer)
}

/// Copies one tile's readback buffers into its place in `strip` and
/// summarises its step counts.
fn copy_tile(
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
fn copy_march(band: &mut MarchBand, slot: &mut TileSlot, tile: Tile, max_steps: u32) {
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
fn readback_contents(buffer: &mut Arc<Buffer>) -> &[u8] {
    Arc::get_mut(buffer)
        .and_then(Buffer::contents)
        .expect("a waited-for readback buffer is mapped and no submission holds it")
}

/// Float `component` of each 16-byte texel into `dst`.
fn copy_component(dst: &mut [f32], texels: &[u8], component: usize) {
    let at = component * 4;
    for (dst, texel) in dst.iter_mut().zip(texels.chunks_exact(16)) {
        *dst = f32::from_le_bytes(texel[at..at + 4].try_into().expect("4 bytes"));
    }
}
