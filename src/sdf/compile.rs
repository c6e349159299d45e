//! The scene compiler: an object tree becomes WGSL and a parameter block.
//!
//! Lowering walks the tree once, assigning each node a slot in a block of
//! `vec4<f32>` parameters and writing the values there; the generated WGSL
//! only refers to slots. So the source, and with it the pipeline, depends on
//! the tree's structure alone: changing a radius or a transform rewrites the
//! parameter block and needs no recompilation. The CPU reference (`eval`)
//! walks the same lowered tree and reads the same block, so both evaluate
//! bit-identical parameters.

use std::fmt::Write as _;

use glam::{Mat3, Vec2, Vec3};

use crate::scene::node::{DisplacePattern, Node, Profile, ScaleFactor};
use crate::sdf::scene_ops::*;
use crate::sdf::shapes::{self, Frame, Param, ProfileSpec, ShapeSpec};
use crate::shader::kernel::{camera_header, light_header, material_header, shading_header};
use crate::shader::Segment;

/// Parameter slots (vec4s) a scene may use: the 64 KiB every Vulkan device
/// allows a uniform buffer.
pub const MAX_PARAM_SLOTS: usize = 4096;

/// Gradient bound of `noise_gradient`, used for fBm's Lipschitz factor.
pub(crate) const NOISE_GRADIENT_BOUND: f32 = 3.0;

/// A primitive's shape; its parameters sit in the slots given with it, as
/// its row of the table of shapes lays them out.
#[derive(Clone)]
pub(crate) enum Shape {
    /// A catalogue primitive.
    Catalogue(&'static ShapeSpec),
    /// A profile revolved around y: the centre and offset in the first slot,
    /// the profile's slots after it.
    Revolve(&'static ProfileSpec),
    /// A profile extruded along z: the centre and half depth in the first
    /// slot, the profile's slots after it.
    Extrude(&'static ProfileSpec),
    /// The user's WGSL function of this name.
    User(String),
}

impl Shape {
    fn name(&self) -> (&'static str, &str) {
        match self {
            Shape::Catalogue(spec) => ("", spec.kind),
            Shape::Revolve(profile) => ("revolve ", profile.kind),
            Shape::Extrude(profile) => ("extrude ", profile.kind),
            Shape::User(function) => ("wgsl ", function),
        }
    }
}

impl PartialEq for Shape {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl std::fmt::Debug for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (prefix, name) = self.name();
        write!(f, "{prefix}{name}")
    }
}

/// Operations that fold two children's distances into one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Combine {
    Union,
    Intersection,
    Subtraction,
    Xor,
    SmoothUnion,
    SmoothIntersection,
    SmoothSubtraction,
    ChamferUnion,
    ChamferIntersection,
    ChamferSubtraction,
}

impl Combine {
    /// Every combinator, for the test that holds each to its WGSL twin.
    #[cfg(test)]
    pub const ALL: [Combine; 10] = [
        Combine::Union,
        Combine::Intersection,
        Combine::Subtraction,
        Combine::Xor,
        Combine::SmoothUnion,
        Combine::SmoothIntersection,
        Combine::SmoothSubtraction,
        Combine::ChamferUnion,
        Combine::ChamferIntersection,
        Combine::ChamferSubtraction,
    ];

    /// The `scene_ops.wgsl` function that folds two children, and its Rust
    /// twin of `scene_ops.rs`.
    pub fn function(self) -> &'static str {
        match self {
            Combine::Union => "vkm_union",
            Combine::Intersection => "vkm_intersection",
            Combine::Subtraction => "vkm_subtraction",
            Combine::Xor => "vkm_xor",
            Combine::SmoothUnion => "vkm_smooth_union",
            Combine::SmoothIntersection => "vkm_smooth_intersection",
            Combine::SmoothSubtraction => "vkm_smooth_subtraction",
            Combine::ChamferUnion => "vkm_chamfer_union",
            Combine::ChamferIntersection => "vkm_chamfer_intersection",
            Combine::ChamferSubtraction => "vkm_chamfer_subtraction",
        }
    }

    /// Whether the function takes the node's blend radius (slot .x).
    pub fn blends(self) -> bool {
        !matches!(
            self,
            Combine::Union | Combine::Intersection | Combine::Subtraction | Combine::Xor
        )
    }

    /// The Rust twin of [`Combine::function`]; `k` is ignored unless it blends.
    pub fn apply(self, a: Vec2, b: Vec2, k: f32) -> Vec2 {
        match self {
            Combine::Union => vkm_union(a, b),
            Combine::Intersection => vkm_intersection(a, b),
            Combine::Subtraction => vkm_subtraction(a, b),
            Combine::Xor => vkm_xor(a, b),
            Combine::SmoothUnion => vkm_smooth_union(a, b, k),
            Combine::SmoothIntersection => vkm_smooth_intersection(a, b, k),
            Combine::SmoothSubtraction => vkm_smooth_subtraction(a, b, k),
            Combine::ChamferUnion => vkm_chamfer_union(a, b, k),
            Combine::ChamferIntersection => vkm_chamfer_intersection(a, b, k),
            Combine::ChamferSubtraction => vkm_chamfer_subtraction(a, b, k),
        }
    }

    /// How much folding two children may raise the larger of their
    /// Lipschitz bounds: a 45-degree chamfer's gradient reaches sqrt(2)
    /// where the operands' gradients are not perpendicular.
    pub fn lipschitz_factor(self) -> f32 {
        match self {
            Combine::ChamferUnion | Combine::ChamferIntersection | Combine::ChamferSubtraction => {
                std::f32::consts::SQRT_2
            }
            _ => 1.0,
        }
    }
}

/// Operations on the point a child is evaluated at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Warp {
    Translate,
    Rotate,
    ScaleUniform,
    ScaleAxes,
    Repeat,
    RepeatLimited,
    Mirror,
    Polar,
    Twist,
    Bend,
    Elongate,
}

/// Operations on a child's distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Shell {
    Round,
    Onion,
    Sines,
    Fbm,
}

/// The lowered tree: structure, and where each node's parameters are.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Ir {
    Primitive {
        shape: Shape,
        slot: usize,
        object: u32,
    },
    Combine {
        op: Combine,
        slot: usize,
        children: Vec<Ir>,
    },
    Warp {
        op: Warp,
        slot: usize,
        child: Box<Ir>,
    },
    Shell {
        op: Shell,
        slot: usize,
        child: Box<Ir>,
    },
}

/// A user WGSL file a scene refers to, already read.
#[derive(Debug, Clone, PartialEq)]
pub struct UserSource {
    /// As written in messages: the path the scene names, resolved.
    pub name: String,
    /// The file's WGSL.
    pub text: String,
}

/// What shading needs from the scene, packed after the tree's parameters:
/// the headers of shaders/interface.wgsl.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct ShadingInputs {
    /// The camera's header (see `Camera::slots`).
    pub camera: [[f32; 4]; camera_header::SLOTS],
    /// Background, ambient, fog, shadow and AO settings (see `Shading::slots`).
    pub settings: Vec<[f32; 4]>,
    /// The material header of primitives that name no material.
    pub default_material: [[f32; 4]; material_header::SLOTS],
    pub materials: Vec<(String, [[f32; 4]; material_header::SLOTS])>,
    /// A header per light (see `Light::slots`).
    pub lights: Vec<[[f32; 4]; light_header::SLOTS]>,
}

/// A compiled scene: what the kernel needs beside its fixed sources.
#[derive(Debug, Clone, PartialEq)]
pub struct CompiledScene {
    pub(crate) ir: Ir,
    /// The parameter block: every node's values and the shading headers,
    /// one `vec4<f32>` per slot, as the kernel's `scene_params` reads them.
    pub params: Vec<[f32; 4]>,
    /// Object names by id (primitives in tree order; unnamed ones get
    /// `<type><index>`).
    pub objects: Vec<String>,
    /// First slot of the camera's header in `params`.
    pub camera_slot: usize,
    /// First slot of the shading header.
    pub shading_slot: usize,
    /// First slot of the lights' headers, one after another.
    pub lights_slot: usize,
    /// First slot of the materials' headers, one per object id.
    pub materials_slot: usize,
    /// The field's Lipschitz bound as the compiler derived it.
    pub lipschitz: f32,
    /// The generated WGSL: the parameter block and `scene_map`.
    pub wgsl: String,
    /// The user WGSL files the scene refers to, compiled ahead of `wgsl`.
    pub user_sources: Vec<UserSource>,
}

impl CompiledScene {
    /// The shader segments of this scene: user files first, then the
    /// generated code that calls them.
    pub fn segments(&self) -> Vec<Segment> {
        let mut segments: Vec<Segment> = self
            .user_sources
            .iter()
            .map(|u| Segment {
                name: u.name.clone(),
                text: u.text.clone(),
            })
            .collect();
        segments.push(Segment {
            name: "<generated scene code>".into(),
            text: self.wgsl.clone(),
        });
        segments
    }

    /// The same segments with every parameter slot that `varying` does not
    /// mark a WGSL constant instead of a buffer read: the code of a
    /// specialised kernel, which bakes a frame's values in as the GL peer
    /// writes its constants, while the slots an animation changes are still
    /// read from the block (a slot past `varying`'s end is baked). `None` if
    /// the block cannot be baked (`bakes`).
    pub fn specialized_segments(&self, varying: &[bool]) -> Option<Vec<Segment>> {
        if !self.bakes(varying) {
            return None;
        }
        let mut segments = self.segments();
        let generated = segments.last_mut().expect("the generated code is last");
        generated.text = generate(
            &self.ir,
            self.params.len(),
            self.layout(),
            Some(Baked {
                values: &self.params,
                varying,
            }),
        );
        Some(segments)
    }

    fn layout(&self) -> SceneLayout {
        SceneLayout {
            camera: self.camera_slot,
            shading: self.shading_slot,
            lights: self.lights_slot,
            light_count: (self.materials_slot - self.lights_slot) / light_header::SLOTS,
            materials: self.materials_slot,
        }
    }

    /// The slot a constant index of the kernel's (`SCENE_CAMERA + 1u`)
    /// names, for the tracer's reads of the camera and shading settings.
    pub fn header_slot(&self, index: &str) -> Option<usize> {
        let (name, offset) = match index.split_once('+') {
            Some((name, offset)) => (name.trim(), offset.trim().strip_suffix('u')?.parse().ok()?),
            None => (index.trim(), 0),
        };
        let first = match name {
            "SCENE_CAMERA" => self.camera_slot,
            "SCENE_SHADING" => self.shading_slot,
            "SCENE_LIGHTS" => self.lights_slot,
            "SCENE_MATERIALS" => self.materials_slot,
            _ => return None,
        };
        Some(first + offset)
    }

    /// The camera's header in the block.
    pub fn camera_header(&self) -> &[[f32; 4]] {
        &self.params[self.camera_slot..][..camera_header::SLOTS]
    }

    /// The shading header in the block.
    pub fn shading_header(&self) -> &[[f32; 4]] {
        &self.params[self.shading_slot..][..shading_header::SLOTS]
    }

    /// Light `index`'s header in the block.
    pub fn light_header(&self, index: usize) -> &[[f32; 4]] {
        &self.params[self.lights_slot + light_header::SLOTS * index..][..light_header::SLOTS]
    }

    /// The material header of object `object`.
    pub fn material_header(&self, object: usize) -> &[[f32; 4]] {
        &self.params[self.materials_slot + material_header::SLOTS * object..]
            [..material_header::SLOTS]
    }

    /// What pipelines are cached by: every source that depends on the scene.
    pub fn structure_key(&self) -> String {
        crate::shader::segments_key(&self.segments())
    }
}

/// Why a tree cannot be compiled (its values were validated already).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum CompileError {
    #[error(
        "the scene needs {needed} parameter slots; at most {MAX_PARAM_SLOTS} fit the parameter buffer (64 KiB): use fewer nodes"
    )]
    TooManyParameters { needed: usize },
    #[error("the user function {function:?} is not defined by any WGSL file of the scene")]
    MissingUserFunction { function: String },
}

struct Lowering<'a> {
    params: Vec<[f32; 4]>,
    objects: Vec<String>,
    object_materials: Vec<Option<String>>,
    user_functions: &'a [String],
}

impl Lowering<'_> {
    fn slots(&mut self, values: &[[f32; 4]]) -> usize {
        let slot = self.params.len();
        self.params.extend_from_slice(values);
        slot
    }

    fn object(&mut self, node: &Node) -> u32 {
        let id = self.objects.len() as u32;
        let name = node
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("{}{id}", node.kind()));
        self.objects.push(name);
        self.object_materials
            .push(node.material().map(str::to_owned));
        id
    }

    fn primitive(&mut self, node: &Node, shape: Shape, values: &[[f32; 4]]) -> (Ir, f32) {
        let object = self.object(node);
        let slot = self.slots(values);
        (
            Ir::Primitive {
                shape,
                slot,
                object,
            },
            1.0,
        )
    }

    /// A primitive of the table of shapes: its row packs its scene values.
    fn shape(&mut self, node: &Node) -> (Ir, f32) {
        let (spec, values) = node
            .shape()
            .expect("every primitive lower does not match has a row");
        let (ir, _) = self.primitive(node, Shape::Catalogue(spec), &spec.pack(&values));
        (ir, spec.lipschitz)
    }

    fn lower(&mut self, node: &Node) -> Result<(Ir, f32), CompileError> {
        let c = |center: &[f32; 3], w: f32| [center[0], center[1], center[2], w];
        let v3 = |v: &[f32; 3], w: f32| [v[0], v[1], v[2], w];
        Ok(match node {
            Node::Revolve {
                center,
                offset,
                profile,
                ..
            } => {
                let (spec, [a, b]) = lower_profile(profile);
                self.primitive(node, Shape::Revolve(spec), &[c(center, *offset), a, b])
            }
            Node::Extrude {
                center,
                depth,
                profile,
                ..
            } => {
                let (spec, [a, b]) = lower_profile(profile);
                let first = c(center, 0.5 * depth);
                self.primitive(node, Shape::Extrude(spec), &[first, a, b])
            }
            Node::Wgsl {
                function,
                lipschitz,
                ..
            } => {
                if !self.user_functions.contains(function) {
                    return Err(CompileError::MissingUserFunction {
                        function: function.clone(),
                    });
                }
                let (ir, _) = self.primitive(node, Shape::User(function.clone()), &[]);
                (ir, *lipschitz)
            }
            Node::Union { children } => self.combine(Combine::Union, 0.0, children)?,
            Node::Intersection { children } => {
                self.combine(Combine::Intersection, 0.0, children)?
            }
            Node::Subtraction { children } => self.combine(Combine::Subtraction, 0.0, children)?,
            Node::Xor { children } => self.combine(Combine::Xor, 0.0, children)?,
            Node::SmoothUnion { radius, children } => {
                self.combine(Combine::SmoothUnion, *radius, children)?
            }
            Node::SmoothIntersection { radius, children } => {
                self.combine(Combine::SmoothIntersection, *radius, children)?
            }
            Node::SmoothSubtraction { radius, children } => {
                self.combine(Combine::SmoothSubtraction, *radius, children)?
            }
            Node::ChamferUnion { radius, children } => {
                self.combine(Combine::ChamferUnion, *radius, children)?
            }
            Node::ChamferIntersection { radius, children } => {
                self.combine(Combine::ChamferIntersection, *radius, children)?
            }
            Node::ChamferSubtraction { radius, children } => {
                self.combine(Combine::ChamferSubtraction, *radius, children)?
            }
            Node::Round { radius, child } => {
                self.shell(Shell::Round, [*radius, 0.0, 0.0, 0.0], child, 0.0)?
            }
            Node::Onion { thickness, child } => {
                self.shell(Shell::Onion, [*thickness, 0.0, 0.0, 0.0], child, 0.0)?
            }
            Node::Displace {
                pattern,
                frequency,
                amplitude,
                octaves,
                child,
            } => match pattern {
                DisplacePattern::Sines => self.shell(
                    Shell::Sines,
                    [*frequency, *amplitude, 0.0, 0.0],
                    child,
                    amplitude.abs() * frequency.abs() * 3f32.sqrt(),
                )?,
                DisplacePattern::Fbm => {
                    let octaves = octaves.unwrap_or(4);
                    // Octave i has amplitude 0.5^i and frequency 2^i; the sum is
                    // normalised by the amplitudes' total.
                    let total: f32 = (0..octaves).map(|i| 0.5f32.powi(i as i32)).sum();
                    let gradient =
                        amplitude.abs() * frequency.abs() * NOISE_GRADIENT_BOUND * octaves as f32
                            / total;
                    self.shell(
                        Shell::Fbm,
                        [*frequency, *amplitude, octaves as f32, 0.0],
                        child,
                        gradient,
                    )?
                }
            },
            Node::Elongate { length, child } => self.warp(
                Warp::Elongate,
                &[v3(&length.map(|x| 0.5 * x), 0.0)],
                child,
                1.0,
            )?,
            Node::Translate { offset, child } => {
                self.warp(Warp::Translate, &[v3(offset, 0.0)], child, 1.0)?
            }
            Node::Rotate {
                euler,
                axis,
                angle,
                child,
            } => {
                let rotation = match (euler, axis, angle) {
                    (Some(e), _, _) => Mat3::from_euler(
                        glam::EulerRot::ZYX,
                        e[2].to_radians(),
                        e[1].to_radians(),
                        e[0].to_radians(),
                    ),
                    (None, Some(axis), Some(angle)) => Mat3::from_axis_angle(
                        Vec3::from_array(*axis).normalize(),
                        angle.to_radians(),
                    ),
                    _ => Mat3::IDENTITY,
                };
                // The child is evaluated in its own frame: the inverse rotation.
                let to_local = rotation.transpose();
                let columns = [to_local.x_axis, to_local.y_axis, to_local.z_axis]
                    .map(|col| [col.x, col.y, col.z, 0.0]);
                self.warp(Warp::Rotate, &columns, child, 1.0)?
            }
            Node::Scale { factor, child } => match factor {
                ScaleFactor::Uniform(s) => {
                    self.warp(Warp::ScaleUniform, &[[*s, 0.0, 0.0, 0.0]], child, 1.0)?
                }
                ScaleFactor::PerAxis(f) => {
                    let smallest = f[0].min(f[1]).min(f[2]);
                    self.warp(Warp::ScaleAxes, &[v3(f, smallest)], child, 1.0)?
                }
            },
            Node::Repeat {
                period,
                count,
                child,
            } => match count {
                None => self.warp(Warp::Repeat, &[v3(period, 0.0)], child, 1.0)?,
                Some(n) => self.warp(
                    Warp::RepeatLimited,
                    &[
                        v3(period, 0.0),
                        [n[0] as f32, n[1] as f32, n[2] as f32, 0.0],
                    ],
                    child,
                    1.0,
                )?,
            },
            Node::Mirror { axes, child } => {
                let on = |axis: char| if axes.contains(axis) { 1.0 } else { 0.0 };
                self.warp(
                    Warp::Mirror,
                    &[[on('x'), on('y'), on('z'), 0.0]],
                    child,
                    1.0,
                )?
            }
            Node::PolarRepeat { count, child } => {
                self.warp(Warp::Polar, &[[*count as f32, 0.0, 0.0, 0.0]], child, 1.0)?
            }
            Node::Twist {
                rate,
                extent,
                child,
            } => {
                let rate = rate.to_radians();
                let factor = (1.0 + (rate * extent).powi(2)).sqrt();
                self.warp(Warp::Twist, &[[rate, 0.0, 0.0, 0.0]], child, factor)?
            }
            Node::Bend {
                rate,
                extent,
                child,
            } => {
                let rate = rate.to_radians();
                let factor = (1.0 + (rate * extent).powi(2)).sqrt();
                self.warp(Warp::Bend, &[[rate, 0.0, 0.0, 0.0]], child, factor)?
            }
            primitive => self.shape(primitive),
        })
    }

    fn combine(
        &mut self,
        op: Combine,
        radius: f32,
        children: &[Node],
    ) -> Result<(Ir, f32), CompileError> {
        let slot = self.slots(&[[radius, 0.0, 0.0, 0.0]]);
        let mut lowered = Vec::with_capacity(children.len());
        let mut lipschitz = 1.0f32;
        for child in children {
            let (ir, l) = self.lower(child)?;
            lipschitz = lipschitz.max(l);
            lowered.push(ir);
        }
        if children.len() > 1 {
            lipschitz *= op.lipschitz_factor();
        }
        Ok((
            Ir::Combine {
                op,
                slot,
                children: lowered,
            },
            lipschitz,
        ))
    }

    fn warp(
        &mut self,
        op: Warp,
        values: &[[f32; 4]],
        child: &Node,
        factor: f32,
    ) -> Result<(Ir, f32), CompileError> {
        let slot = self.slots(values);
        let (child, l) = self.lower(child)?;
        Ok((
            Ir::Warp {
                op,
                slot,
                child: Box::new(child),
            },
            l * factor,
        ))
    }

    fn shell(
        &mut self,
        op: Shell,
        values: [f32; 4],
        child: &Node,
        added: f32,
    ) -> Result<(Ir, f32), CompileError> {
        let slot = self.slots(&[values]);
        let (child, l) = self.lower(child)?;
        Ok((
            Ir::Shell {
                op,
                slot,
                child: Box::new(child),
            },
            l + added,
        ))
    }
}

/// A profile's row and its slots.
fn lower_profile(profile: &Profile) -> (&'static ProfileSpec, [[f32; 4]; shapes::PROFILE_SLOTS]) {
    let (spec, values) = profile.shape();
    (spec, spec.pack(&values))
}

/// Lowers and generates code for `root`. `user_functions` are the functions
/// the scene's WGSL files define.
pub(crate) fn compile(
    root: &Node,
    user_sources: Vec<UserSource>,
    user_functions: &[String],
    shading: &ShadingInputs,
) -> Result<CompiledScene, CompileError> {
    let mut lowering = Lowering {
        params: Vec::new(),
        objects: Vec::new(),
        object_materials: Vec::new(),
        user_functions,
    };
    let (ir, lipschitz) = lowering.lower(root)?;
    let camera_slot = lowering.slots(&shading.camera);
    let shading_slot = lowering.slots(&shading.settings);
    let lights: Vec<[f32; 4]> = shading.lights.iter().flatten().copied().collect();
    let lights_slot = lowering.slots(&lights);
    let materials: Vec<[f32; 4]> = lowering
        .object_materials
        .iter()
        .flat_map(|material| {
            material
                .as_ref()
                .and_then(|m| shading.materials.iter().find(|(name, _)| name == m))
                .map_or(shading.default_material, |(_, slots)| *slots)
        })
        .collect();
    let materials_slot = lowering.slots(&materials);
    if lowering.params.len() > MAX_PARAM_SLOTS {
        return Err(CompileError::TooManyParameters {
            needed: lowering.params.len(),
        });
    }
    let wgsl = generate(
        &ir,
        lowering.params.len(),
        SceneLayout {
            camera: camera_slot,
            shading: shading_slot,
            lights: lights_slot,
            light_count: shading.lights.len(),
            materials: materials_slot,
        },
        None,
    );
    Ok(CompiledScene {
        ir,
        params: lowering.params,
        objects: lowering.objects,
        camera_slot,
        shading_slot,
        lights_slot,
        materials_slot,
        lipschitz,
        wgsl,
        user_sources,
    })
}

/// First slots of the shading data in the parameter block.
struct SceneLayout {
    camera: usize,
    shading: usize,
    lights: usize,
    light_count: usize,
    materials: usize,
}

struct Generator {
    body: String,
    next: usize,
}

impl Generator {
    fn fresh(&mut self, prefix: &str) -> String {
        self.next += 1;
        format!("{prefix}{}", self.next)
    }

    fn line(&mut self, line: &str) {
        self.body.push_str("    ");
        self.body.push_str(line);
        self.body.push('\n');
    }

    /// Emits `ir` evaluated at the point `p`; returns the vec2 (distance, id).
    fn emit(&mut self, ir: &Ir, p: &str) -> String {
        let s = |slot: usize, k: usize| format!("scene_params[{}]", slot + k);
        match ir {
            Ir::Primitive {
                shape,
                slot,
                object,
            } => {
                let slot = *slot;
                let d = self.fresh("d");
                let local = |this: &mut Self| {
                    let q = this.fresh("q");
                    this.line(&format!("let {q} = {p} - {}.xyz;", s(slot, 0)));
                    q
                };
                let expr = match shape {
                    Shape::Catalogue(spec) => {
                        let point = match spec.frame {
                            Frame::Local => local(self),
                            Frame::World => p.to_owned(),
                        };
                        call(spec.function, &point, spec.params, slot)
                    }
                    Shape::Revolve(profile) => {
                        let q = local(self);
                        let r = self.fresh("r");
                        self.line(&format!(
                            "let {r} = dom_revolve({q}, {}.w) - {}.xy;",
                            s(slot, 0),
                            s(slot, 1)
                        ));
                        call(profile.function, &r, profile.params, slot + 1)
                    }
                    Shape::Extrude(profile) => {
                        let q = local(self);
                        let e = self.fresh("e");
                        let profile_point = format!("({q}.xy - {}.xy)", s(slot, 1));
                        let distance =
                            call(profile.function, &profile_point, profile.params, slot + 1);
                        self.line(&format!("let {e} = {distance};"));
                        format!("op_extrude({q}, {e}, {}.w)", s(slot, 0))
                    }
                    Shape::User(function) => format!("{function}({p})"),
                };
                self.line(&format!("let {d} = vec2<f32>({expr}, {object}.0);"));
                d
            }
            Ir::Combine { op, slot, children } => {
                let results: Vec<String> = children.iter().map(|c| self.emit(c, p)).collect();
                let k = format!("{}.x", s(*slot, 0));
                let mut acc = results[0].clone();
                for next in &results[1..] {
                    let combined = self.fresh("d");
                    let function = op.function();
                    let call = if op.blends() {
                        format!("{function}({acc}, {next}, {k})")
                    } else {
                        format!("{function}({acc}, {next})")
                    };
                    self.line(&format!("let {combined} = {call};"));
                    acc = combined;
                }
                acc
            }
            Ir::Warp { op, slot, child } => {
                let q = self.fresh("p");
                let a = s(*slot, 0);
                let point = match op {
                    Warp::Translate => format!("{p} - {a}.xyz"),
                    Warp::Rotate => format!(
                        "dom_rotate({p}, mat3x3<f32>({a}.xyz, {}.xyz, {}.xyz))",
                        s(*slot, 1),
                        s(*slot, 2)
                    ),
                    Warp::ScaleUniform => format!("dom_scale({p}, {a}.x)"),
                    Warp::ScaleAxes => format!("{p} / {a}.xyz"),
                    Warp::Repeat => format!("dom_repeat({p}, {a}.xyz)"),
                    Warp::RepeatLimited => {
                        format!("dom_repeat_limited({p}, {a}.xyz, {}.xyz)", s(*slot, 1))
                    }
                    Warp::Mirror => format!("dom_mirror({p}, {a}.xyz)"),
                    Warp::Polar => format!("dom_polar_repeat({p}, {a}.x)"),
                    Warp::Twist => format!("dom_twist({p}, {a}.x)"),
                    Warp::Bend => format!("dom_bend({p}, {a}.x)"),
                    Warp::Elongate => {
                        let e = self.fresh("e");
                        self.line(&format!("let {e} = dom_elongate({p}, {a}.xyz);"));
                        let inner = self.emit(child, &format!("{e}.xyz"));
                        let d = self.fresh("d");
                        self.line(&format!(
                            "let {d} = vec2<f32>({inner}.x + {e}.w, {inner}.y);"
                        ));
                        return d;
                    }
                };
                self.line(&format!("let {q} = {point};"));
                let inner = self.emit(child, &q);
                match op {
                    Warp::ScaleUniform => {
                        let d = self.fresh("d");
                        self.line(&format!(
                            "let {d} = vec2<f32>({inner}.x * {a}.x, {inner}.y);"
                        ));
                        d
                    }
                    Warp::ScaleAxes => {
                        let d = self.fresh("d");
                        self.line(&format!(
                            "let {d} = vec2<f32>({inner}.x * {a}.w, {inner}.y);"
                        ));
                        d
                    }
                    _ => inner,
                }
            }
            Ir::Shell { op, slot, child } => {
                let inner = self.emit(child, p);
                let a = s(*slot, 0);
                let d = self.fresh("d");
                let distance = match op {
                    Shell::Round => format!("op_round({inner}.x, {a}.x)"),
                    Shell::Onion => format!("op_onion({inner}.x, {a}.x)"),
                    Shell::Sines => format!("{inner}.x + noise_sines({p}, {a}.x) * {a}.y"),
                    Shell::Fbm => {
                        format!("{inner}.x + noise_fbm({p}, u32({a}.z), {a}.x) * {a}.y")
                    }
                };
                self.line(&format!("let {d} = vec2<f32>({distance}, {inner}.y);"));
                d
            }
        }
    }
}

/// The call of a catalogue `function` at `point`, its `params` read from
/// the block at `slot`.
fn call(function: &str, point: &str, params: &[Param], slot: usize) -> String {
    let mut call = format!("{function}({point}");
    for param in params {
        let swizzle = param.lanes.swizzle();
        write!(call, ", scene_params[{}].{swizzle}", slot + param.slot).unwrap();
    }
    call.push(')');
    call
}

/// The most slots a WGSL array constructor may hold (naga's limit), and so
/// the largest parameter block a specialised kernel can bake in.
pub const MAX_BAKED_SLOTS: usize = 2047;

impl CompiledScene {
    /// Whether the parameter block can be baked in: small enough for one
    /// array constructor, and every value of the slots
    /// whose values are baked (those `varying` does not mark) a WGSL literal.
    pub fn bakes(&self, varying: &[bool]) -> bool {
        self.params.len() <= MAX_BAKED_SLOTS
            && self.params.iter().enumerate().all(|(slot, values)| {
                varies(varying, slot) || values.iter().all(|v| wgsl_f32(*v).is_some())
            })
    }
}

fn varies(varying: &[bool], slot: usize) -> bool {
    varying.get(slot).copied().unwrap_or(false)
}

/// A WGSL literal of exactly `value`'s bits; `None` for an infinity, a NaN
/// or a subnormal, which WGSL's constant expressions cannot write (naga
/// evaluates no `bitcast` in them).
pub(crate) fn wgsl_f32(value: f32) -> Option<String> {
    let decimal = format!("{value:?}");
    ((value == 0.0 || value.is_normal()) && decimal.parse::<f32>() == Ok(value))
        .then(|| format!("{decimal}f"))
}

fn wgsl_vec4(values: &[f32; 4]) -> String {
    let [x, y, z, w] = values.map(|v| wgsl_f32(v).expect("checked by the caller"));
    format!("vec4<f32>({x}, {y}, {z}, {w})")
}

/// A frame's parameter values for a specialised kernel, and the slots among
/// them that it still reads from the block.
#[derive(Clone, Copy)]
struct Baked<'a> {
    values: &'a [[f32; 4]],
    varying: &'a [bool],
}

/// The parameter block's declaration, the shading layout's constants and
/// `scene_map`. With `baked` values the block is a WGSL constant and the
/// field reads them as literals, but for the varying slots.
fn generate(ir: &Ir, slots: usize, layout: SceneLayout, baked: Option<Baked<'_>>) -> String {
    let mut generator = Generator {
        body: String::new(),
        next: 0,
    };
    let result = generator.emit(ir, "p");
    let mut out = String::new();
    let slots = slots.max(1);
    // Baked, `scene_params` is a constant and the block's buffer is read
    // only at a run-time index (a light, a material) or for a varying slot:
    // a constant array read at a run-time index becomes a copy of the whole
    // array in every invocation's scratch memory.
    let buffer = match baked {
        Some(Baked { values, varying }) => {
            writeln!(out, "const scene_params = array<vec4<f32>, {slots}>(").unwrap();
            for (slot, value) in values.iter().enumerate() {
                if varies(varying, slot) {
                    // Read from the buffer (see bake_header_reads).
                    writeln!(out, "    vec4<f32>(),").unwrap();
                } else {
                    writeln!(out, "    {},", wgsl_vec4(value)).unwrap();
                }
            }
            if values.is_empty() {
                writeln!(out, "    vec4<f32>(),").unwrap();
            }
            out.push_str(");\n\n");
            "scene_params_buffer"
        }
        None => "scene_params",
    };
    writeln!(
        out,
        "@group(0) @binding(2) var<uniform> {buffer}: array<vec4<f32>, {slots}>;\n\n\
         fn scene_param_at(slot: u32) -> vec4<f32> {{\n    return {buffer}[slot];\n}}\n"
    )
    .unwrap();
    // Where the kernel finds the camera, the shading settings, the lights
    // and each object's material in the block.
    let SceneLayout {
        camera,
        shading,
        lights,
        light_count,
        materials,
    } = layout;
    writeln!(out, "const SCENE_CAMERA: u32 = {camera}u;").unwrap();
    writeln!(out, "const SCENE_SHADING: u32 = {shading}u;").unwrap();
    writeln!(out, "const SCENE_LIGHTS: u32 = {lights}u;").unwrap();
    writeln!(out, "const SCENE_LIGHT_COUNT: u32 = {light_count}u;").unwrap();
    writeln!(out, "const SCENE_MATERIALS: u32 = {materials}u;\n").unwrap();
    let (body, fields) = localise_fields(&generator.body);
    let (constant, loaded): (Vec<usize>, Vec<usize>) = fields
        .iter()
        .partition(|slot| baked.is_some_and(|baked| !varies(baked.varying, **slot)));
    if let Some(Baked { values, .. }) = baked {
        for slot in &constant {
            writeln!(
                out,
                "const scene_field_{slot} = {};",
                wgsl_vec4(&values[*slot])
            )
            .unwrap();
        }
    }
    // lavapipe (Mesa 22) loads a uniform lane by lane, bounds-checked, at
    // every use: inside the march loop that cost more than the field itself.
    // The kernel copies the slots the field reads into private variables
    // once per invocation, from the same buffer bound as storage: a variable
    // stored from uniform loads makes lavapipe recompile at every dispatch.
    if !loaded.is_empty() || baked.is_none() {
        out.push_str(
            "@group(0) @binding(3) var<storage, read> scene_fields: array<vec4<f32>>;\n\n",
        );
    }
    for slot in &loaded {
        writeln!(out, "var<private> scene_field_{slot}: vec4<f32>;").unwrap();
    }
    out.push_str("\nfn scene_load_fields() {\n");
    for slot in &loaded {
        writeln!(out, "    scene_field_{slot} = scene_fields[{slot}];").unwrap();
    }
    out.push_str("}\n");
    out.push_str("\nfn scene_map(p: vec3<f32>) -> vec2<f32> {\n");
    out.push_str(&body);
    writeln!(out, "    return {result};").unwrap();
    out.push_str("}\n");
    out
}

/// `body` with each `scene_params[N]` read as the private `scene_field_N`,
/// and the slots it reads.
fn localise_fields(body: &str) -> (String, std::collections::BTreeSet<usize>) {
    const READ: &str = "scene_params[";
    let mut fields = std::collections::BTreeSet::new();
    let mut out = String::with_capacity(body.len());
    let mut rest = body;
    while let Some(at) = rest.find(READ) {
        out.push_str(&rest[..at]);
        let after = &rest[at + READ.len()..];
        let end = after.find(']').expect("the generator closes every index");
        let slot: usize = after[..end]
            .parse()
            .expect("the generator indexes by literal");
        fields.insert(slot);
        out.push_str(&format!("scene_field_{slot}"));
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    (out, fields)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::catalogue::noise_gradient;

    #[test]
    fn noise_gradient_bound_holds() {
        // Central differences over a deterministic scatter of points.
        let h = 1e-3;
        let mut worst = 0.0f32;
        let mut state = 12345u32;
        for _ in 0..20_000 {
            let mut next = || {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (state >> 8) as f32 / (1u32 << 24) as f32 * 16.0 - 8.0
            };
            let p = Vec3::new(next(), next(), next());
            let g = Vec3::new(
                noise_gradient(p + Vec3::X * h) - noise_gradient(p - Vec3::X * h),
                noise_gradient(p + Vec3::Y * h) - noise_gradient(p - Vec3::Y * h),
                noise_gradient(p + Vec3::Z * h) - noise_gradient(p - Vec3::Z * h),
            ) / (2.0 * h);
            worst = worst.max(g.length());
        }
        assert!(
            worst < NOISE_GRADIENT_BOUND,
            "noise gradient reaches {worst}"
        );
        assert!(
            worst > 0.5 * NOISE_GRADIENT_BOUND,
            "bound {NOISE_GRADIENT_BOUND} is loose: {worst}"
        );
    }

    fn tree(text: &str) -> Node {
        toml::from_str::<toml::Table>(text)
            .map(|t| t["object"].clone().try_into().unwrap())
            .unwrap()
    }

    #[test]
    fn values_live_in_the_parameter_block_not_the_source() {
        let a = compile(
            &tree("object = { type = \"sphere\", radius = 1.0 }"),
            vec![],
            &[],
            &ShadingInputs::default(),
        )
        .unwrap();
        let b = compile(
            &tree("object = { type = \"sphere\", radius = 2.0, center = [1.0, 0.0, 0.0] }"),
            vec![],
            &[],
            &ShadingInputs::default(),
        )
        .unwrap();
        assert_eq!(a.wgsl, b.wgsl);
        assert_ne!(a.params, b.params);
        // the sphere's slot, the camera's four, then its two material slots
        // (no shading settings or lights here)
        assert_eq!(b.params.len(), 7);
        assert_eq!(b.params[0], [1.0, 0.0, 0.0, 2.0]);
    }

    #[test]
    fn lipschitz_factors_compose() {
        let twist = compile(
            &tree("object = { type = \"twist\", rate = 57.29578, extent = 2.0, child = { type = \"box\", size = [1.0, 1.0, 1.0] } }"),
            vec![],
            &[],
            &ShadingInputs::default(),
        )
        .unwrap();
        // rate is 1 radian per unit: sqrt(1 + (1 * 2)^2)
        assert!(
            (twist.lipschitz - 5f32.sqrt()).abs() < 1e-4,
            "{}",
            twist.lipschitz
        );
        let union = compile(
            &tree("object = { type = \"union\", children = [{ type = \"sphere\", radius = 1.0 }, { type = \"displace\", pattern = \"sines\", frequency = 2.0, amplitude = 0.5, child = { type = \"sphere\", radius = 1.0 } }] }"),
            vec![],
            &[],
            &ShadingInputs::default(),
        )
        .unwrap();
        assert!((union.lipschitz - (1.0 + 3f32.sqrt())).abs() < 1e-5);
    }

    #[test]
    fn object_ids_follow_tree_order_and_names() {
        let scene = compile(
            &tree("object = { type = \"union\", children = [{ type = \"sphere\", radius = 1.0, name = \"ball\" }, { type = \"box\", size = [1.0, 1.0, 1.0] }] }"),
            vec![],
            &[],
            &ShadingInputs::default(),
        )
        .unwrap();
        assert_eq!(scene.objects, ["ball", "box1"]);
    }

    #[test]
    fn too_many_parameters_is_an_error() {
        let children: Vec<String> = (0..MAX_PARAM_SLOTS)
            .map(|_| "{ type = \"sphere\", radius = 1.0 }".to_owned())
            .collect();
        let text = format!(
            "object = {{ type = \"union\", children = [{}] }}",
            children.join(", ")
        );
        let err = compile(&tree(&text), vec![], &[], &ShadingInputs::default()).unwrap_err();
        assert!(
            // one slot per sphere, the union's, the camera's, two material slots per sphere
            matches!(err, CompileError::TooManyParameters { needed } if needed == 3 * MAX_PARAM_SLOTS + 5)
        );
    }
}
