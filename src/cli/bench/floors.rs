//! The floors the bench measures vkmarch against: the simplest compute
//! kernels that do part or all of a case's work, run through the crate's own
//! Vulkan layer on the same device, so a ratio to them says how far the
//! kernel is from what the driver can do. They double as the smallest
//! complete compute programs the layer allows: compile WGSL with naga, make
//! a pipeline, bind resources, dispatch, time with timestamps, read back.

use std::sync::Arc;
use std::time::Duration;

use ash::vk::{BufferUsageFlags, DescriptorType};

use vkmarch::shader::{self, Segment};
use vkmarch::vk::{
    Binding, Buffer, Commands, ComputePipeline, DescriptorSet, Device, GpuCommand, MemoryLocation,
    PipelineLayout, StorageImage,
};
use vkmarch::Error;

/// One floor kernel (`shaders/floors/*.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloorKernel {
    /// Does nothing: the cost of a dispatch of one invocation per pixel.
    Noop,
    /// One colour per pixel into the rgba32f storage image.
    Store,
    /// Four vec4 planes per pixel into storage buffers, as the AOVs are.
    Planes,
    /// The tutorial's displaced stage, every constant a literal.
    TutorialLiteral,
    /// The same with its constants in a uniform buffer.
    TutorialUniform,
}

impl FloorKernel {
    pub const ALL: [FloorKernel; 5] = [
        FloorKernel::Noop,
        FloorKernel::Store,
        FloorKernel::Planes,
        FloorKernel::TutorialLiteral,
        FloorKernel::TutorialUniform,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FloorKernel::Noop => "no-op",
            FloorKernel::Store => "one image store",
            FloorKernel::Planes => "4 buffer planes",
            FloorKernel::TutorialLiteral => "tutorial, literal constants",
            FloorKernel::TutorialUniform => "tutorial, uniform constants",
        }
    }

    fn source(self) -> (&'static str, &'static str) {
        match self {
            FloorKernel::Noop => (
                "shaders/floors/noop.wgsl",
                include_str!("../../../shaders/floors/noop.wgsl"),
            ),
            FloorKernel::Store => (
                "shaders/floors/store.wgsl",
                include_str!("../../../shaders/floors/store.wgsl"),
            ),
            FloorKernel::Planes => (
                "shaders/floors/planes.wgsl",
                include_str!("../../../shaders/floors/planes.wgsl"),
            ),
            FloorKernel::TutorialLiteral => (
                "shaders/floors/tutorial_literal.wgsl",
                include_str!("../../../shaders/floors/tutorial_literal.wgsl"),
            ),
            FloorKernel::TutorialUniform => (
                "shaders/floors/tutorial_uniform.wgsl",
                include_str!("../../../shaders/floors/tutorial_uniform.wgsl"),
            ),
        }
    }
}

/// The tutorial's constants as tutorial_uniform.wgsl's `Constants`.
const TUTORIAL_CONSTANTS: [[f32; 4]; 5] = [
    [0.0, 0.0, -5.0, 1.0],
    [2.0, -5.0, 3.0, 0.0],
    [1.0, 0.0, 0.0, 0.0],
    [1.0, 5.0, 0.25, 0.001],
    [32.0, 0.001, 1000.0, 0.0],
];

/// A GPU run of a floor kernel this long fails rather than hangs.
const TIMEOUT: Duration = Duration::from_secs(60);

/// The floor kernels compiled for one image size, with their resources.
pub struct Floors {
    // Field order is drop order: the commands wait for the GPU first.
    commands: Commands,
    pipelines: Vec<(FloorKernel, Arc<ComputePipeline>)>,
    descriptors: Arc<DescriptorSet>,
    image: Arc<StorageImage>,
    readback: Arc<Buffer>,
    width: u32,
    height: u32,
}

impl Floors {
    pub fn new(device: &Arc<Device>, width: u32, height: u32) -> Result<Self, Error> {
        let layout = Arc::new(PipelineLayout::new(
            device,
            &[
                DescriptorType::STORAGE_IMAGE,
                DescriptorType::STORAGE_BUFFER,
                DescriptorType::STORAGE_BUFFER,
                DescriptorType::STORAGE_BUFFER,
                DescriptorType::STORAGE_BUFFER,
                DescriptorType::UNIFORM_BUFFER,
            ],
            8,
        )?);
        let pixels = u64::from(width) * u64::from(height);
        let image = Arc::new(StorageImage::new(device, width, height)?);
        // One buffer a plane: four planes of a 1080p frame pass the 128 MiB
        // a storage binding may span on lavapipe. They live where the
        // renderer's planes do, so floor and case pay the same for memory.
        let planes_location = if device.shares_memory() {
            MemoryLocation::Shared
        } else {
            MemoryLocation::Device
        };
        let plane = || {
            Buffer::new(
                device,
                pixels * 16,
                BufferUsageFlags::STORAGE_BUFFER,
                planes_location,
            )
            .map(|b| Binding::StorageBuffer(Arc::new(b)))
        };
        let mut constants = Buffer::new(
            device,
            std::mem::size_of_val(&TUTORIAL_CONSTANTS) as u64,
            BufferUsageFlags::UNIFORM_BUFFER,
            MemoryLocation::Upload,
        )?;
        let bytes: Vec<u8> = TUTORIAL_CONSTANTS
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        constants.write(&bytes);
        let descriptors = Arc::new(DescriptorSet::new(
            &layout,
            vec![
                Binding::StorageImage(Arc::clone(&image)),
                plane()?,
                plane()?,
                plane()?,
                plane()?,
                Binding::UniformBuffer(Arc::new(constants)),
            ],
        )?);
        let mut pipelines = Vec::new();
        for kernel in FloorKernel::ALL {
            let (name, text) = kernel.source();
            let compiled = shader::compile(&[Segment {
                name: name.to_owned(),
                text: text.to_owned(),
            }])
            .map_err(vkmarch::render::RenderError::Shader)?;
            let pipeline = ComputePipeline::new(&layout, &compiled)?;
            pipelines.push((kernel, Arc::new(pipeline)));
        }
        let readback = Arc::new(Buffer::new(
            device,
            pixels * StorageImage::BYTES_PER_PIXEL,
            BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::Readback,
        )?);
        Ok(Self {
            commands: Commands::new(device)?,
            pipelines,
            descriptors,
            image,
            readback,
            width,
            height,
        })
    }

    fn submit(&mut self, kernel: FloorKernel, read_back: bool) -> Result<Option<Duration>, Error> {
        let pipeline = self
            .pipelines
            .iter()
            .find(|(k, _)| *k == kernel)
            .map(|(_, p)| Arc::clone(p))
            .expect("every floor kernel is compiled");
        let size: Vec<u8> = [self.width, self.height]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let mut commands = vec![GpuCommand::Dispatch {
            pipeline,
            descriptors: Arc::clone(&self.descriptors),
            push_constants: size,
            workgroups: [self.width.div_ceil(8), self.height.div_ceil(8), 1],
        }];
        if read_back {
            commands.push(GpuCommand::CopyImageToBuffer {
                image: Arc::clone(&self.image),
                buffer: Arc::clone(&self.readback),
                width: self.width,
                height: self.height,
            });
        }
        self.commands.submit(commands, kernel.name())?;
        Ok(self.commands.wait(TIMEOUT)?.gpu)
    }

    /// One dispatch of `kernel` over the whole image: its GPU time from
    /// timestamps, `None` where the queue has none.
    pub fn time(&mut self, kernel: FloorKernel) -> Result<Option<Duration>, Error> {
        self.submit(kernel, false)
    }

    /// The image `kernel` stores, row 0 first, as RGBA.
    #[cfg(test)]
    pub fn image(&mut self, kernel: FloorKernel) -> Result<Vec<[f32; 4]>, Error> {
        self.submit(kernel, true)?;
        let readback =
            Arc::get_mut(&mut self.readback).expect("the submission released the readback");
        let bytes = readback.contents().expect("a readback buffer is mapped");
        Ok(bytes
            .chunks_exact(16)
            .map(|texel| {
                std::array::from_fn(|i| {
                    f32::from_le_bytes(texel[4 * i..4 * i + 4].try_into().expect("4 bytes"))
                })
            })
            .collect())
    }
}

/// The floor kernels do the work they stand for: the tutorial floors render
/// the displaced preset's pixels, with literal and with uniform constants
/// alike, and every floor runs and is timed under the validation layer.
#[cfg(test)]
mod tests {
    use super::*;
    use vkmarch::film::{Aov, AovSet};
    use vkmarch::scene::Scene;

    #[test]
    fn tutorial_floors_render_the_displaced_preset() {
        let Some(mut session) = super::super::validating_session() else {
            return;
        };
        let (width, height) = (72, 64);
        let scene = Scene::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/seed/displaced.toml"),
        )
        .unwrap()
        .with_values(&[
            ("render.width", width.into()),
            ("render.height", height.into()),
        ])
        .unwrap();
        let frame = session
            .renderer
            .render(&scene, &AovSet::new([Aov::Beauty]))
            .unwrap()
            .frame;
        let mut floors = Floors::new(session.renderer.device(), width, height).unwrap();
        for kernel in [FloorKernel::TutorialLiteral, FloorKernel::TutorialUniform] {
            let image = floors.image(kernel).unwrap();
            assert_eq!(image.len(), frame.pixel_count());
            let mut lit = 0;
            let agreeing = (0..image.len())
                .filter(|&i| {
                    lit += usize::from(image[i][0] > 0.0);
                    ["R", "G", "B"].iter().enumerate().all(|(c, name)| {
                        (image[i][c] - frame.channel(name).unwrap()[i]).abs() < 1e-3
                    })
                })
                .count();
            assert!(lit > 100, "{kernel:?}: {lit} lit pixels");
            assert!(
                agreeing as f64 >= 0.999 * image.len() as f64,
                "{kernel:?}: {agreeing} of {} pixels agree",
                image.len()
            );
        }
        // The store floor writes each pixel's own coordinates: row 0 first.
        let stored = floors.image(FloorKernel::Store).unwrap();
        assert_eq!(
            stored[width as usize * 3 + 5],
            [5.0 / 72.0, 3.0 / 64.0, 0.0, 1.0]
        );
        for kernel in FloorKernel::ALL {
            let time = floors.time(kernel).unwrap();
            assert!(
                time.is_some_and(|t| t.as_nanos() > 0),
                "{kernel:?}: {time:?}"
            );
        }
        drop(floors);
        super::super::assert_validation_clean(&session);
    }
}
