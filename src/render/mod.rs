//! The GPU renderer: compiles a scene's kernel (pipelines cached by the
//! scene's structure, so new parameter values need no recompilation), splits
//! the image into tiles, traces each with one dispatch (one invocation per
//! pixel) while the tile before is read back, and hands out each finished
//! row of tiles as a band (or assembles them into one `Frame`), so an image
//! of any size passes through bounded memory. It never writes files.

mod kernel;
mod params;
mod strips;
mod uploads;

use strips::*;
pub use uploads::upload_texture;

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

/// The most bytes of AOVs one row of tiles (one band) may hold.
pub const BAND_BYTES: u64 = 96 * 1024 * 1024;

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
