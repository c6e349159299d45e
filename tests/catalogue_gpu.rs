//! The catalogue's WGSL and Rust twins compared on the GPU: every function of
//! `shaders/lib/sdf.wgsl` and `shaders/lib/scene_ops.wgsl` runs on sampled
//! arguments in one small compute kernel, through the crate's own Vulkan
//! layer, and must agree with its twin in `src/sdf/catalogue.rs` or
//! `src/sdf/scene_ops.rs`, as fidget tests its interpreter against its JIT.
//! The kernel is generated from the library's own signatures, so a function
//! added to the WGSL without a case here fails the test.

mod common;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;

use ash::vk::{BufferUsageFlags, DescriptorType};
use glam::{Mat3, UVec3, Vec2, Vec3, Vec4};
use vkmarch::sdf::catalogue::*;
use vkmarch::sdf::scene_ops::*;
use vkmarch::shader::{self, Segment};
use vkmarch::vk::{
    Binding, Buffer, Commands, ComputePipeline, DescriptorSet, GpuCommand, MemoryLocation,
    PipelineLayout,
};

/// Argument sets per function.
const SAMPLES: usize = 256;

/// Each lane's allowed difference: relative to the larger of 1 and the
/// Rust value's magnitude. The twins perform the same f32 operations; the
/// device's builtins (sqrt, sin, atan2, fused multiplies) round differently.
const TOLERANCE: f32 = 2e-4;

/// A function argument, read from the input words in the order the
/// arguments appear.
struct Reader<'a> {
    words: &'a [u32],
    next: usize,
}

trait Input {
    fn read(r: &mut Reader) -> Self;
}

impl Reader<'_> {
    fn word(&mut self) -> u32 {
        self.next += 1;
        self.words[self.next - 1]
    }

    fn float(&mut self) -> f32 {
        f32::from_bits(self.word())
    }

    fn arg<T: Input>(&mut self) -> T {
        T::read(self)
    }
}

impl Input for f32 {
    fn read(r: &mut Reader) -> Self {
        r.float()
    }
}
impl Input for u32 {
    fn read(r: &mut Reader) -> Self {
        r.word()
    }
}
impl Input for Vec2 {
    fn read(r: &mut Reader) -> Self {
        Vec2::new(r.float(), r.float())
    }
}
impl Input for Vec3 {
    fn read(r: &mut Reader) -> Self {
        Vec3::new(r.float(), r.float(), r.float())
    }
}
impl Input for UVec3 {
    fn read(r: &mut Reader) -> Self {
        UVec3::new(r.word(), r.word(), r.word())
    }
}
impl Input for Mat3 {
    fn read(r: &mut Reader) -> Self {
        Mat3::from_cols_array(&std::array::from_fn(|_| r.float()))
    }
}

/// A result as the kernel stores it: each lane's bits.
trait Bits {
    fn bits(self) -> Vec<u32>;
}

impl Bits for f32 {
    fn bits(self) -> Vec<u32> {
        vec![self.to_bits()]
    }
}
impl Bits for u32 {
    fn bits(self) -> Vec<u32> {
        vec![self]
    }
}
impl Bits for Vec2 {
    fn bits(self) -> Vec<u32> {
        self.to_array().map(f32::to_bits).to_vec()
    }
}
impl Bits for Vec3 {
    fn bits(self) -> Vec<u32> {
        self.to_array().map(f32::to_bits).to_vec()
    }
}
impl Bits for Vec4 {
    fn bits(self) -> Vec<u32> {
        self.to_array().map(f32::to_bits).to_vec()
    }
}
impl Bits for UVec3 {
    fn bits(self) -> Vec<u32> {
        self.to_array().to_vec()
    }
}

type Twin = fn(&mut Reader) -> Vec<u32>;

/// Every library function's Rust twin, called with its arguments in order.
fn twins() -> Vec<(&'static str, Twin)> {
    vec![
        ("sd_sphere", |r| sd_sphere(r.arg(), r.arg()).bits()),
        ("sd_box", |r| sd_box(r.arg(), r.arg()).bits()),
        ("sd_round_box", |r| {
            sd_round_box(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_box_frame", |r| {
            sd_box_frame(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_torus", |r| sd_torus(r.arg(), r.arg(), r.arg()).bits()),
        ("sd_capped_torus", |r| {
            sd_capped_torus(r.arg(), r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_link", |r| {
            sd_link(r.arg(), r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_infinite_cylinder", |r| {
            sd_infinite_cylinder(r.arg(), r.arg()).bits()
        }),
        ("sd_capped_cylinder", |r| {
            sd_capped_cylinder(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_rounded_cylinder", |r| {
            sd_rounded_cylinder(r.arg(), r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_cone", |r| sd_cone(r.arg(), r.arg(), r.arg()).bits()),
        ("sd_capped_cone", |r| {
            sd_capped_cone(r.arg(), r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_capsule", |r| {
            sd_capsule(r.arg(), r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_plane", |r| sd_plane(r.arg(), r.arg(), r.arg()).bits()),
        ("sd_hex_prism", |r| {
            sd_hex_prism(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_tri_prism", |r| {
            sd_tri_prism(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd_octahedron", |r| sd_octahedron(r.arg(), r.arg()).bits()),
        ("sd_pyramid", |r| sd_pyramid(r.arg(), r.arg()).bits()),
        ("sd_ellipsoid", |r| sd_ellipsoid(r.arg(), r.arg()).bits()),
        ("sd2_circle", |r| sd2_circle(r.arg(), r.arg()).bits()),
        ("sd2_box", |r| sd2_box(r.arg(), r.arg()).bits()),
        ("sd2_rounded_box", |r| {
            sd2_rounded_box(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd2_segment", |r| {
            sd2_segment(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("sd2_hexagon", |r| sd2_hexagon(r.arg(), r.arg()).bits()),
        ("dom_revolve", |r| dom_revolve(r.arg(), r.arg()).bits()),
        ("op_extrude", |r| {
            op_extrude(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_union", |r| op_union(r.arg(), r.arg()).bits()),
        ("op_intersection", |r| {
            op_intersection(r.arg(), r.arg()).bits()
        }),
        ("op_subtraction", |r| {
            op_subtraction(r.arg(), r.arg()).bits()
        }),
        ("op_xor", |r| op_xor(r.arg(), r.arg()).bits()),
        ("op_smooth_union", |r| {
            op_smooth_union(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_smooth_intersection", |r| {
            op_smooth_intersection(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_smooth_subtraction", |r| {
            op_smooth_subtraction(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_smooth_mix", |r| {
            op_smooth_mix(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_chamfer_union", |r| {
            op_chamfer_union(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_chamfer_intersection", |r| {
            op_chamfer_intersection(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_chamfer_subtraction", |r| {
            op_chamfer_subtraction(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("op_round", |r| op_round(r.arg(), r.arg()).bits()),
        ("op_onion", |r| op_onion(r.arg(), r.arg()).bits()),
        ("dom_elongate", |r| dom_elongate(r.arg(), r.arg()).bits()),
        ("dom_repeat", |r| dom_repeat(r.arg(), r.arg()).bits()),
        ("dom_repeat_limited", |r| {
            dom_repeat_limited(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("dom_mirror", |r| dom_mirror(r.arg(), r.arg()).bits()),
        ("dom_polar_repeat", |r| {
            dom_polar_repeat(r.arg(), r.arg()).bits()
        }),
        ("dom_twist", |r| dom_twist(r.arg(), r.arg()).bits()),
        ("dom_bend", |r| dom_bend(r.arg(), r.arg()).bits()),
        ("dom_rotate", |r| dom_rotate(r.arg(), r.arg()).bits()),
        ("dom_scale", |r| dom_scale(r.arg(), r.arg()).bits()),
        ("noise_sines", |r| noise_sines(r.arg(), r.arg()).bits()),
        ("noise_pcg3d", |r| noise_pcg3d(r.arg()).bits()),
        ("noise_lattice_gradient", |r| {
            noise_lattice_gradient(r.arg(), r.arg()).bits()
        }),
        ("noise_gradient", |r| noise_gradient(r.arg()).bits()),
        ("noise_fbm", |r| noise_fbm(r.arg(), r.arg(), r.arg()).bits()),
        ("vkm_union", |r| vkm_union(r.arg(), r.arg()).bits()),
        ("vkm_union_by_id", |r| {
            vkm_union_by_id(r.arg(), r.arg()).bits()
        }),
        ("vkm_intersection", |r| {
            vkm_intersection(r.arg(), r.arg()).bits()
        }),
        ("vkm_subtraction", |r| {
            vkm_subtraction(r.arg(), r.arg()).bits()
        }),
        ("vkm_xor", |r| vkm_xor(r.arg(), r.arg()).bits()),
        ("vkm_nearer", |r| vkm_nearer(r.arg(), r.arg()).bits()),
        ("vkm_smooth_union", |r| {
            vkm_smooth_union(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("vkm_smooth_intersection", |r| {
            vkm_smooth_intersection(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("vkm_smooth_subtraction", |r| {
            vkm_smooth_subtraction(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("vkm_chamfer_union", |r| {
            vkm_chamfer_union(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("vkm_chamfer_intersection", |r| {
            vkm_chamfer_intersection(r.arg(), r.arg(), r.arg()).bits()
        }),
        ("vkm_chamfer_subtraction", |r| {
            vkm_chamfer_subtraction(r.arg(), r.arg(), r.arg()).bits()
        }),
    ]
}

/// A WGSL value's shape: its scalar (float or not) and lane count.
#[derive(Clone, Copy, Debug)]
struct Kind {
    float: bool,
    lanes: usize,
}

fn kind(module: &naga::Module, ty: naga::Handle<naga::Type>) -> Kind {
    let float = |scalar: naga::Scalar| scalar.kind == naga::ScalarKind::Float;
    match module.types[ty].inner {
        naga::TypeInner::Scalar(s) => Kind {
            float: float(s),
            lanes: 1,
        },
        naga::TypeInner::Vector { size, scalar } => Kind {
            float: float(scalar),
            lanes: size as usize,
        },
        naga::TypeInner::Matrix { columns, rows, .. } => Kind {
            float: true,
            lanes: columns as usize * rows as usize,
        },
        ref other => panic!("no case for argument type {other:?}"),
    }
}

fn wgsl_type(kind: Kind) -> String {
    let scalar = if kind.float { "f32" } else { "u32" };
    match kind.lanes {
        1 => scalar.to_owned(),
        9 => "mat3x3<f32>".to_owned(),
        n => format!("vec{n}<{scalar}>"),
    }
}

/// A deterministic stream of numbers in [0, 1).
struct Rng(u32);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (self.0 >> 8) as f32 / (1u32 << 24) as f32
    }

    fn range(&mut self, low: f32, high: f32) -> f32 {
        low + (high - low) * self.next()
    }
}

/// One argument's lanes, in the domain its name asks for: sizes and blend
/// radii above 0, unit vectors where the function expects them, small
/// integer counts, and points in [-2, 2].
fn sample(function: &str, name: &str, kind: Kind, rng: &mut Rng) -> Vec<u32> {
    if !kind.float {
        return (0..kind.lanes)
            .map(|_| match name {
                "octaves" => 1 + (rng.next() * 5.0) as u32,
                _ => (rng.next() * u32::MAX as f32) as u32,
            })
            .collect();
    }
    let lanes: Vec<f32> = match (function, name) {
        (_, "half_angle_sin_cos" | "angle_sin_cos") => {
            let angle = rng.range(0.1, 1.4);
            vec![angle.sin(), angle.cos()]
        }
        (_, "unit_normal") => {
            let v = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 1.0).normalize();
            v.to_array().to_vec()
        }
        ("dom_mirror", "axes") => (0..3).map(|_| (rng.next() * 2.0).floor()).collect(),
        ("dom_repeat_limited", "count") | ("dom_polar_repeat", "count") => (0..kind.lanes)
            .map(|_| 1.0 + (rng.next() * 4.0).floor())
            .collect(),
        (
            _,
            "radius" | "size" | "half_size" | "major" | "minor" | "thickness" | "half_length"
            | "half_height" | "height" | "rounding" | "radius_bottom" | "radius_top" | "radii"
            | "k" | "r" | "half_depth" | "frequency" | "period" | "s" | "h",
        ) => (0..kind.lanes).map(|_| rng.range(0.2, 1.5)).collect(),
        _ => (0..kind.lanes).map(|_| rng.range(-2.0, 2.0)).collect(),
    };
    lanes.into_iter().map(f32::to_bits).collect()
}

/// A function under test: where its inputs and outputs sit in the buffers.
struct Case {
    name: String,
    arguments: Vec<Kind>,
    result: Kind,
    inputs: usize,
    outputs: usize,
}

impl Case {
    fn input_width(&self) -> usize {
        self.arguments.iter().map(|k| k.lanes).sum()
    }
}

/// The kernel: invocation i evaluates every function at its i-th sample.
fn kernel(cases: &[Case]) -> String {
    let mut text = String::from(
        "@group(0) @binding(0) var<storage, read> inputs: array<u32>;\n\
         @group(0) @binding(1) var<storage, read_write> outputs: array<u32>;\n\n\
         @compute @workgroup_size(64, 1, 1)\n\
         fn main(@builtin(global_invocation_id) id: vec3<u32>) {\n",
    );
    text += &format!("    if (id.x >= {SAMPLES}u) {{\n        return;\n    }}\n");
    for case in cases {
        let mut lane = 0;
        let mut word = |float: bool| {
            let at = format!(
                "inputs[{}u + id.x * {}u + {}u]",
                case.inputs,
                case.input_width(),
                lane
            );
            lane += 1;
            if float {
                format!("bitcast<f32>({at})")
            } else {
                at
            }
        };
        let arguments: Vec<String> = case
            .arguments
            .iter()
            .map(|&kind| {
                let lanes: Vec<String> = (0..kind.lanes).map(|_| word(kind.float)).collect();
                format!("{}({})", wgsl_type(kind), lanes.join(", "))
            })
            .collect();
        text += &format!(
            "    {{\n        let r = {}({});\n",
            case.name,
            arguments.join(", ")
        );
        let swizzles = ["x", "y", "z", "w"];
        for (l, swizzle) in swizzles.iter().enumerate().take(case.result.lanes) {
            let value = if case.result.lanes == 1 {
                "r".to_owned()
            } else {
                format!("r.{swizzle}")
            };
            let bits = if case.result.float {
                format!("bitcast<u32>({value})")
            } else {
                value
            };
            text += &format!(
                "        outputs[{}u + id.x * {}u + {l}u] = {bits};\n",
                case.outputs, case.result.lanes
            );
        }
        text += "    }\n";
    }
    text + "}\n"
}

fn close(gpu: u32, cpu: u32, float: bool) -> bool {
    if !float {
        return gpu == cpu;
    }
    let (g, c) = (f32::from_bits(gpu), f32::from_bits(cpu));
    (g.is_nan() && c.is_nan()) || g == c || (g - c).abs() <= TOLERANCE * c.abs().max(1.0)
}

#[test]
fn every_library_function_agrees_with_its_rust_twin_on_the_gpu() {
    let Some(session) = common::session() else {
        return;
    };
    let library = shader::library();
    let (module, _) = shader::validate(&library).expect("the library validates");
    let twins: HashMap<&str, Twin> = twins().into_iter().collect();

    let mut rng = Rng(0x5eed);
    let mut inputs: Vec<u32> = Vec::new();
    let mut outputs = 0;
    let mut cases = Vec::new();
    for (_, function) in module.functions.iter() {
        let name = function.name.clone().expect("named functions");
        assert!(twins.contains_key(name.as_str()), "no case for WGSL {name}");
        let arguments: Vec<Kind> = function
            .arguments
            .iter()
            .map(|a| kind(&module, a.ty))
            .collect();
        let result = kind(&module, function.result.as_ref().expect("a result").ty);
        let case = Case {
            name: name.clone(),
            arguments,
            result,
            inputs: inputs.len(),
            outputs,
        };
        for _ in 0..SAMPLES {
            for (argument, &kind) in function.arguments.iter().zip(&case.arguments) {
                let argument = argument.name.as_deref().unwrap_or_default();
                inputs.extend(sample(&name, argument, kind, &mut rng));
            }
        }
        outputs += SAMPLES * result.lanes;
        cases.push(case);
    }
    assert_eq!(
        cases.len(),
        twins.len(),
        "a case for a function the library lacks"
    );

    let mut segments = library.clone();
    segments.push(Segment {
        name: "<twin test kernel>".into(),
        text: kernel(&cases),
    });
    let compiled = shader::compile(&segments).expect("the twin kernel compiles");

    let device = session.renderer.device();
    let layout = Arc::new(
        PipelineLayout::new(
            device,
            &[
                DescriptorType::STORAGE_BUFFER,
                DescriptorType::STORAGE_BUFFER,
            ],
            0,
        )
        .unwrap(),
    );
    let pipeline = Arc::new(ComputePipeline::new(&layout, &compiled).unwrap());
    let input_bytes: Vec<u8> = inputs.iter().flat_map(|w| w.to_le_bytes()).collect();
    let mut input_buffer = Buffer::new(
        device,
        input_bytes.len() as u64,
        BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::Upload,
    )
    .unwrap();
    assert!(input_buffer.write(&input_bytes));
    let output_size = 4 * outputs as u64;
    let output_buffer = Arc::new(
        Buffer::new(
            device,
            output_size,
            BufferUsageFlags::STORAGE_BUFFER | BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::Device,
        )
        .unwrap(),
    );
    let mut readback = Arc::new(
        Buffer::new(
            device,
            output_size,
            BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::Readback,
        )
        .unwrap(),
    );
    let descriptors = Arc::new(
        DescriptorSet::new(
            &layout,
            vec![
                Binding::StorageBuffer(Arc::new(input_buffer)),
                Binding::StorageBuffer(Arc::clone(&output_buffer)),
            ],
        )
        .unwrap(),
    );
    let mut commands = Commands::new(device).unwrap();
    commands
        .submit(
            vec![
                GpuCommand::Dispatch {
                    pipeline,
                    descriptors,
                    push_constants: Vec::new(),
                    workgroups: [(SAMPLES as u32).div_ceil(64), 1, 1],
                },
                GpuCommand::CopyBuffer {
                    src: output_buffer,
                    dst: Arc::clone(&readback),
                    size: output_size,
                },
            ],
            "twin test",
        )
        .unwrap();
    commands.wait(Duration::from_secs(60)).unwrap();
    let gpu: Vec<u32> = Arc::get_mut(&mut readback)
        .expect("the submission released the readback")
        .contents()
        .expect("a mapped readback")
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
        .collect();

    let mut failures = Vec::new();
    for case in &cases {
        let twin = twins[case.name.as_str()];
        let width = case.input_width();
        let mut worst = 0;
        for i in 0..SAMPLES {
            let words = &inputs[case.inputs + i * width..case.inputs + (i + 1) * width];
            let mut reader = Reader { words, next: 0 };
            let cpu = twin(&mut reader);
            assert_eq!(
                reader.next, width,
                "{}: the Rust twin reads every argument",
                case.name
            );
            assert_eq!(cpu.len(), case.result.lanes, "{}: result lanes", case.name);
            let at = case.outputs + i * case.result.lanes;
            let gpu = &gpu[at..at + case.result.lanes];
            if !gpu
                .iter()
                .zip(&cpu)
                .all(|(&g, &c)| close(g, c, case.result.float))
            {
                worst += 1;
                if worst == 1 {
                    failures.push(format!(
                        "{}({:?}): GPU {:?}, Rust {:?}",
                        case.name,
                        words.iter().map(|w| f32::from_bits(*w)).collect::<Vec<_>>(),
                        gpu.iter().map(|w| f32::from_bits(*w)).collect::<Vec<_>>(),
                        cpu.iter().map(|w| f32::from_bits(*w)).collect::<Vec<_>>(),
                    ));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "twins disagree:\n{}",
        failures.join("\n")
    );
    assert!(cases.len() >= 64, "only {} functions compared", cases.len());
    common::assert_validation_clean(&session);
}
