//! The scene compiler: an object tree becomes WGSL and a parameter block.
//!
//! Lowering walks the tree once, assigning each node a slot in a block of
//! `vec4<f32>` parameters and writing the values there; the generated WGSL
//! only refers to slots. So the source, and with it the pipeline, depends on
//! the tree's structure alone: changing a radius or a transform rewrites the
//! parameter block and needs no recompilation. The CPU reference (`eval`)
//! walks the same lowered tree and reads the same block, so both evaluate
//! bit-identical parameters. The lowering is `lower.rs`, the WGSL writer
//! `generate.rs`; this module holds the IR, the compiled scene and the pass
//! that joins them.

use glam::{Vec2, Vec3};

use crate::sdf::bounds::{self, Params};
use crate::sdf::cull::{self, CullPlan};
use crate::sdf::eval::{self, Field};
use crate::sdf::generate::{generate, Baked, SceneLayout};
use crate::sdf::heightfield::{HeightMap, HeightfieldRef};
use crate::sdf::lower::{place_data, Lowering};
use crate::sdf::node::Node;
use crate::sdf::scene_ops::*;
use crate::sdf::shapes::{ProfileSpec, ShapeSpec};
use crate::shader::kernel::{camera_header, light_header, material_header, shading_header};
use crate::shader::Segment;

/// Parameter slots (vec4s) the straight code of a scene's field may read:
/// past the 64 KiB every Vulkan device allows a uniform buffer the kernel
/// itself grows past what a driver compiles in reasonable time. Children
/// of a culled union are data, read from the scene-data image, and do not
/// count.
pub const MAX_PARAM_SLOTS: usize = 4096;

/// The slots every Vulkan device lets a uniform buffer hold; a larger block
/// is read through the storage binding alone.
pub const MAX_UNIFORM_SLOTS: usize = 4096;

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
    /// A heightfield: its base's centre in the first slot, its size in the
    /// second, its values where the reference says.
    Heightfield(HeightfieldRef),
}

impl Shape {
    fn name(&self) -> (&'static str, &str) {
        match self {
            Shape::Catalogue(spec) => ("", spec.kind),
            Shape::Revolve(profile) => ("revolve ", profile.kind),
            Shape::Extrude(profile) => ("extrude ", profile.kind),
            Shape::User(function) => ("wgsl ", function),
            Shape::Heightfield(_) => ("", "heightfield"),
        }
    }
}

impl PartialEq for Shape {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Shape::Heightfield(a), Shape::Heightfield(b)) => a == b,
            _ => self.name() == other.name(),
        }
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
        /// How a culled union reaches its children (see `cull.rs`); `None`
        /// for straight code folding every child.
        cull: Option<Box<CullPlan>>,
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

/// A height image a scene refers to, already decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightImage {
    /// As the scene's `image` key writes it.
    pub key: String,
    /// As written in messages: the path resolved.
    pub name: String,
    /// Its values.
    pub map: std::sync::Arc<HeightMap>,
}

/// A heightfield of the compiled tree, as `check` reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightfieldSummary {
    /// The image's path, resolved.
    pub image: String,
    /// The image's width in texels.
    pub width: u32,
    /// The image's height in texels.
    pub height: u32,
    /// The Lipschitz factor its largest slope gives its field.
    pub lipschitz: f32,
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
    /// The scene-data image's texels, [`cull::DATA_WIDTH`] to a row: the
    /// records, grids and walks of the culled unions. Empty without one.
    pub data: Vec<[f32; 4]>,
    /// The heightfield-data image's values, [`heightfield::DATA_WIDTH`] to a
    /// row: every height image of the scene, once each. Empty without one.
    pub heights: std::sync::Arc<[f32]>,
    /// Each heightfield, in tree order.
    pub heightfields: Vec<HeightfieldSummary>,
    /// The slots the field's straight code and the shading headers use;
    /// past them the block holds the data children's parameters, which
    /// only the host and the CPU reference read.
    pub(crate) code_slots: usize,
    /// Each culled union, in tree order (inner ones first): how the field
    /// reaches its children.
    pub culled: Vec<cull::Summary>,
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
            self.code_slots,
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

    /// The slots of the tree's straight code: the part of the block the
    /// field's code reads, which [`MAX_PARAM_SLOTS`] bounds.
    pub fn field_code_slots(&self) -> usize {
        self.camera_slot
    }

    /// What its field reads: the block and the scene data.
    pub(crate) fn field(&self) -> Field<'_> {
        Field {
            params: &self.params,
            data: &self.data,
            heights: &self.heights,
        }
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
        "the scene needs {needed} parameter slots of straight code; at most {MAX_PARAM_SLOTS} fit: use fewer nodes, or put repeated objects in one union, whose children become data when {} or more share a few structures",
        cull::MIN_DATA_CHILDREN
    )]
    TooManyParameters { needed: usize },
    #[error("the user function {function:?} is not defined by any WGSL file of the scene")]
    MissingUserFunction { function: String },
    #[error("the height image {image:?} was not loaded")]
    MissingHeightImage { image: String },
}

/// Lowers and generates code for `root`. `user_functions` are the functions
/// the scene's WGSL files define; unions of `min_data_children` or more
/// children of shared structures compile to data.
pub(crate) fn compile(
    root: &Node,
    user_sources: Vec<UserSource>,
    user_functions: &[String],
    height_images: &[HeightImage],
    shading: &ShadingInputs,
    min_data_children: Option<usize>,
) -> Result<CompiledScene, CompileError> {
    let mut heights = Vec::new();
    let mut placed = Vec::new();
    for image in height_images {
        placed.push((image.clone(), heights.len() as u32));
        heights.extend_from_slice(&image.map.values);
    }
    let mut lowering = Lowering {
        height_images: &placed,
        heightfields: Vec::new(),
        min_data_children,
        params: Vec::new(),
        data_params: Vec::new(),
        objects: Vec::new(),
        object_materials: Vec::new(),
        user_functions,
    };
    let (mut ir, lipschitz) = lowering.lower(root)?;
    let camera_slot = lowering.slots(&shading.camera);
    let shading_slot = lowering.slots(&shading.settings);
    // The tracer reads the camera and shading headers from the uniform
    // buffer at constant indices.
    if lowering.params.len() > MAX_PARAM_SLOTS {
        return Err(CompileError::TooManyParameters {
            needed: lowering.params.len(),
        });
    }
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
    let code_slots = lowering.params.len();
    let mut params = lowering.params;
    place_data(&mut ir, code_slots);
    params.extend_from_slice(&lowering.data_params);
    let mut data = Vec::new();
    let mut culled = Vec::new();
    build_culls(&ir, &mut params, &mut data, &heights, &mut culled);
    let wgsl = generate(
        &ir,
        code_slots,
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
        params,
        objects: lowering.objects,
        camera_slot,
        shading_slot,
        lights_slot,
        materials_slot,
        lipschitz,
        wgsl,
        user_sources,
        data,
        heights: heights.into(),
        heightfields: lowering.heightfields,
        code_slots,
        culled,
    })
}

/// Builds the scene-data texels of every culled union of `ir`, inner ones
/// first (an outer union's estimate evaluates them), and writes their
/// headers into the block.
fn build_culls(
    ir: &Ir,
    params: &mut [[f32; 4]],
    data: &mut Vec<[f32; 4]>,
    heights: &[f32],
    summaries: &mut Vec<cull::Summary>,
) {
    match ir {
        Ir::Primitive { .. } => {}
        Ir::Warp { child, .. } | Ir::Shell { child, .. } => {
            build_culls(child, params, data, heights, summaries)
        }
        Ir::Combine { children, cull, .. } => {
            for child in children {
                build_culls(child, params, data, heights, summaries);
            }
            let Some(plan) = cull else {
                return;
            };
            let bounds: Vec<cull::ChildBound> = plan
                .data
                .iter()
                .map(|d| {
                    let child = &children[d.child];
                    let bound = bounds::bound(child, &Params::new(params));
                    let field = Field {
                        params,
                        data,
                        heights,
                    };
                    cull::ChildBound {
                        value_at_centre: bound.map_or(f32::INFINITY, |b| {
                            eval::eval(child, field, b.centre().as_vec3()).x
                        }),
                        bound,
                    }
                })
                .collect();
            let built = {
                let field = Field {
                    params,
                    data,
                    heights,
                };
                let always = |p: Vec3| {
                    plan.always
                        .iter()
                        .map(|&i| eval::eval(&children[i], field, p).x)
                        .fold(f32::INFINITY, f32::min)
                };
                cull::build(plan, params, &bounds, &always, data.len())
            };
            params[plan.header..plan.header + cull::HEADER_SLOTS].copy_from_slice(&built.header);
            data.extend(built.texels);
            summaries.push(built.summary);
        }
    }
}

/// The most slots a WGSL array constructor may hold (naga's limit), and so
/// the largest parameter block a specialised kernel can bake in.
pub const MAX_BAKED_SLOTS: usize = 2047;

impl CompiledScene {
    /// Whether the parameter block can be baked in: the slots before the
    /// lights few enough for one array constructor, and every value of those
    /// whose values are baked (those `varying` does not mark) a WGSL literal.
    pub fn bakes(&self, varying: &[bool]) -> bool {
        // The constant ends before the lights: lights and materials are read
        // at a run-time index, from the buffer (see `generate`).
        self.lights_slot <= MAX_BAKED_SLOTS
            && self.params[..self.lights_slot]
                .iter()
                .enumerate()
                .all(|(slot, values)| {
                    varies(varying, slot) || values.iter().all(|v| wgsl_f32(*v).is_some())
                })
    }
}

pub(super) fn varies(varying: &[bool], slot: usize) -> bool {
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

    /// `root` compiled with no user files or heightfields, default shading
    /// and `render.cull = "auto"`.
    fn compiled(root: &Node) -> Result<CompiledScene, CompileError> {
        compile(
            root,
            vec![],
            &[],
            &[],
            &ShadingInputs::default(),
            Some(cull::MIN_DATA_CHILDREN),
        )
    }

    #[test]
    fn values_live_in_the_parameter_block_not_the_source() {
        let a = compiled(&tree("object = { type = \"sphere\", radius = 1.0 }")).unwrap();
        let b = compiled(&tree(
            "object = { type = \"sphere\", radius = 2.0, center = [1.0, 0.0, 0.0] }",
        ))
        .unwrap();
        assert_eq!(a.wgsl, b.wgsl);
        assert_ne!(a.params, b.params);
        // the sphere's slot, the camera's four, then its three material
        // slots (no shading settings or lights here)
        assert_eq!(b.params.len(), 8);
        assert_eq!(b.params[0], [1.0, 0.0, 0.0, 2.0]);
    }

    #[test]
    fn lipschitz_factors_compose() {
        let twist = compiled(&tree("object = { type = \"twist\", rate = 57.29578, extent = 2.0, child = { type = \"box\", size = [1.0, 1.0, 1.0] } }"))
        .unwrap();
        // rate is 1 radian per unit: sqrt(1 + (1 * 2)^2)
        assert!(
            (twist.lipschitz - 5f32.sqrt()).abs() < 1e-4,
            "{}",
            twist.lipschitz
        );
        let union = compiled(&tree("object = { type = \"union\", children = [{ type = \"sphere\", radius = 1.0 }, { type = \"displace\", pattern = \"sines\", frequency = 2.0, amplitude = 0.5, child = { type = \"sphere\", radius = 1.0 } }] }"))
        .unwrap();
        assert!((union.lipschitz - (1.0 + 3f32.sqrt())).abs() < 1e-5);
    }

    #[test]
    fn object_ids_follow_tree_order_and_names() {
        let scene = compiled(&tree("object = { type = \"union\", children = [{ type = \"sphere\", radius = 1.0, name = \"ball\" }, { type = \"box\", size = [1.0, 1.0, 1.0] }] }"))
        .unwrap();
        assert_eq!(scene.objects, ["ball", "box1"]);
    }

    #[test]
    fn too_much_straight_code_is_an_error_and_a_union_of_it_is_data() {
        let children: Vec<String> = (0..MAX_PARAM_SLOTS)
            .map(|_| "{ type = \"sphere\", radius = 1.0 }".to_owned())
            .collect();
        let tree_of = |keys: &str| {
            tree(&format!(
                "object = {{ {keys}, children = [{}] }}",
                children.join(", ")
            ))
        };
        let smooth = tree_of("type = \"smooth-union\", radius = 0.1");
        let err = compiled(&smooth).unwrap_err();
        // one slot per sphere, the union's, then the camera's four
        assert!(
            matches!(err, CompileError::TooManyParameters { needed } if needed == MAX_PARAM_SLOTS + 5),
            "{err:?}"
        );
        let union = tree_of("type = \"union\"");
        let union = compiled(&union).unwrap();
        assert_eq!(union.culled.len(), 1);
        assert_eq!(union.culled[0].children, MAX_PARAM_SLOTS);
        // the union's slot and header, then the camera's
        assert_eq!(union.field_code_slots(), 1 + cull::HEADER_SLOTS);
    }
}
