//! The kernel's WGSL sources, embedded, their reflection (build.rs's), the
//! typed fields of the scene headers they declare, and their assembly with
//! a scene's segments into one module for naga. build.rs validates the same
//! sources with a stand-in scene, so a kernel that does not compile never
//! ships.

mod naga_compile;
mod spirv;

pub use naga_compile::{
    compile, compile_with, error_at, global_names, parses, source, validate, CompileOptions,
    Compiled, ResourceBinding, ResourceKind, Segment, ShaderError,
};
pub use spirv::{
    load as load_spirv, source_extensions, with_source_extension, words as spirv_words,
};

/// Reflection of the kernel written by build.rs: entry point, workgroup size,
/// push-constant layout, the WGSL's named `u32` constants, the header
/// loaders and one module per header of shaders/interface.wgsl
/// (`camera_header`, `shading_header`, `light_header`, `material_header`)
/// with a typed field per member and the header's size in slots.
pub mod kernel {
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}

/// An `f32` member of a scene header: its vec4 slot in the header and its
/// component there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScalarField {
    /// The vec4 slot, counted from the header's first.
    pub slot: usize,
    /// The component within the slot, 0..4.
    pub component: usize,
}

impl ScalarField {
    /// The member's value in `header`, the header's slots.
    pub fn get(self, header: &[[f32; 4]]) -> f32 {
        header[self.slot][self.component]
    }

    /// Writes the member's value into `header`.
    pub fn set(self, header: &mut [[f32; 4]], value: f32) {
        header[self.slot][self.component] = value;
    }
}

/// A `vec3<f32>` member of a scene header: its slot and first component.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Vec3Field {
    /// The vec4 slot, counted from the header's first.
    pub slot: usize,
    /// The first component within the slot, 0..4.
    pub component: usize,
}

impl Vec3Field {
    /// The member's value in `header`, the header's slots.
    pub fn get(self, header: &[[f32; 4]]) -> glam::Vec3 {
        glam::Vec3::from_slice(&header[self.slot][self.component..self.component + 3])
    }

    /// Writes the member's value into `header`.
    pub fn set(self, header: &mut [[f32; 4]], value: impl Into<[f32; 3]>) {
        header[self.slot][self.component..self.component + 3].copy_from_slice(&value.into());
    }
}

/// The SDF catalogue and combinators, ahead of the scene's code.
const LIBRARY: [(&str, &str); 2] = [
    (
        "shaders/lib/sdf.wgsl",
        include_str!("../../shaders/lib/sdf.wgsl"),
    ),
    (
        "shaders/lib/scene_ops.wgsl",
        include_str!("../../shaders/lib/scene_ops.wgsl"),
    ),
];

const INTERFACE: (&str, &str) = (
    "shaders/interface.wgsl",
    include_str!("../../shaders/interface.wgsl"),
);

/// The module's directives, which must precede every declaration: naga's
/// WGSL front end takes the material maps' `binding_array` (src/texture.rs)
/// only with this extension enabled.
const DIRECTIVES: (&str, &str) = ("<directives>", "enable wgpu_binding_array;\n");

const LOADERS: (&str, &str) = ("<header loaders>", kernel::TRACE_HEADER_LOADERS);

const TRACE: (&str, &str) = (
    "shaders/trace.wgsl",
    include_str!("../../shaders/trace.wgsl"),
);

fn segment((name, text): (&str, &str)) -> Segment {
    Segment {
        name: name.to_owned(),
        text: text.to_owned(),
    }
}

/// The file name SPIR-V debug info gives the kernel of the scene read from
/// `scene_source`: the name to save `check --emit-wgsl`'s output under, so
/// that the lines `spirv-dis` shows are that file's.
pub fn debug_file_name(scene_source: &str) -> String {
    let stem = std::path::Path::new(scene_source)
        .file_stem()
        .map_or_else(|| "scene".into(), |s| s.to_string_lossy());
    format!("{stem}.kernel.wgsl")
}

/// The library segments, for validating scene code on its own.
pub fn library() -> Vec<Segment> {
    LIBRARY.into_iter().map(segment).collect()
}

/// The whole kernel: directives, library, then `scene` (the compiler's output and any user
/// files), then the headers, their loaders and the tracer.
pub(crate) fn kernel_segments(scene: Vec<Segment>) -> Vec<Segment> {
    let mut segments = vec![segment(DIRECTIVES)];
    segments.extend(library());
    segments.extend(scene);
    segments.extend([INTERFACE, LOADERS, TRACE].map(segment));
    segments
}

/// One text of `segments`, names and all: what pipelines are cached by.
pub(crate) fn segments_key(segments: &[Segment]) -> String {
    segments
        .iter()
        .map(|s| format!("// {}\n{}", s.name, s.text))
        .collect()
}

/// The whole kernel with a frame's push-constant values baked in: every
/// read of `params.M` for M in `members` reads the constant `baked_params`,
/// `constructor` (a `Params(...)` expression), so the driver sees literals
/// and folds what depends on them. The tracer's calls of the single
/// headers' loaders (`scene_camera()`) become the constructors they return,
/// reading the scene's constant block in place, and its reads at an index
/// for which `varies` holds (`SCENE_CAMERA + 1u`, a slot an animation
/// changes) read the buffer instead.
pub(crate) fn specialized_kernel_segments(
    scene: Vec<Segment>,
    constructor: &str,
    members: &[&str],
    varies: impl FnMut(&str) -> bool,
) -> Vec<Segment> {
    let mut segments = vec![segment(DIRECTIVES)];
    segments.extend(library());
    segments.extend(scene);
    segments.push(Segment {
        name: "<baked frame constants>".into(),
        text: format!("const baked_params = {constructor};\n"),
    });
    segments.extend([INTERFACE, LOADERS].map(segment));
    segments.push(Segment {
        name: TRACE.0.to_owned(),
        text: bake_header_reads(&inline_loaders(&bake_params(TRACE.1, members)), varies),
    });
    segments
}

/// `trace` with each call of a single header's loader replaced by the
/// constructor it returns.
fn inline_loaders(trace: &str) -> String {
    kernel::TRACE_INLINE_LOADERS
        .iter()
        .fold(trace.to_owned(), |text, (call, read)| {
            text.replace(call, read)
        })
}

/// `trace` with each `scene_params[INDEX]` for which `varies(INDEX)` holds
/// read through `scene_param_at`, from the block's buffer.
fn bake_header_reads(trace: &str, mut varies: impl FnMut(&str) -> bool) -> String {
    const READ: &str = "scene_params[";
    let mut out = String::with_capacity(trace.len());
    let mut rest = trace;
    while let Some(at) = rest.find(READ) {
        out.push_str(&rest[..at]);
        let after = &rest[at + READ.len()..];
        let end = after.find(']').unwrap_or(after.len());
        let index = &after[..end];
        if varies(index) {
            out.push_str(&format!("scene_param_at({index})"));
            rest = &after[(end + 1).min(after.len())..];
        } else {
            out.push_str(READ);
            rest = after;
        }
    }
    out.push_str(rest);
    out
}

/// `trace` with `params.M` read from `baked_params` for M in `members`.
fn bake_params(trace: &str, members: &[&str]) -> String {
    const READ: &str = "params.";
    let mut out = String::with_capacity(trace.len());
    let mut rest = trace;
    while let Some(at) = rest.find(READ) {
        let before = rest[..at].chars().next_back();
        let identifier = before.is_some_and(|c| c.is_alphanumeric() || c == '_');
        let after = &rest[at + READ.len()..];
        let member: String = after
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        out.push_str(&rest[..at]);
        if !identifier && members.contains(&member.as_str()) {
            out.push_str("baked_params.");
        } else {
            out.push_str(READ);
        }
        rest = after;
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A specialised kernel of an animated scene reads the varying camera
    /// and shading slots from the buffer only if every constant-block read
    /// of the tracer (its header loaders inlined) names its slot in a way
    /// `header_slot` resolves, and the tracer reads the block through the
    /// loaders alone.
    #[test]
    fn every_header_read_of_the_tracer_resolves_to_a_slot() {
        assert!(!TRACE.1.contains("scene_params"));
        let trace = inline_loaders(TRACE.1);
        let scene = crate::scene::Scene::parse(
            "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
            "t.toml",
        )
        .unwrap();
        let mut indices = Vec::new();
        bake_header_reads(&trace, |index| {
            indices.push(index.to_owned());
            false
        });
        assert!(indices.len() >= 10, "{indices:?}");
        for index in &indices {
            assert!(
                scene.compiled.header_slot(index).is_some(),
                "trace.wgsl reads scene_params[{index}]"
            );
        }
        let all = bake_header_reads(&trace, |_| true);
        assert!(!all.contains("scene_params["));
        assert!(all.contains("scene_param_at(SCENE_CAMERA + 1u)"));
    }
}
