//! A user's kernel in place of shaders/trace.wgsl (`render --kernel`), and
//! the check, by reflection of what it declares, that its interface is the
//! one the renderer binds: a kernel that reads a buffer the renderer does
//! not bind, or a push-constant block of another layout, would read garbage
//! or be refused by the driver, so it is refused here with the first
//! mismatch named.

use crate::film::AovSet;
use crate::scene::Scene;
use crate::shader::{
    kernel as shaders, CompileOptions, Compiled, ResourceKind, Segment, ShaderError,
};

/// The constant a kernel may declare to say which AOV groups it writes
/// (`AOV_GROUP_*` bits of trace.wgsl); absent, it writes every group.
const AOV_GROUPS_CONSTANT: &str = "KERNEL_AOV_GROUPS";

/// What the renderer binds, as (group, binding, kind, trace.wgsl's name).
const RENDERER_BINDINGS: [(u32, u32, ResourceKind, &str); 9] = [
    (0, 0, ResourceKind::StorageImage, "beauty"),
    (0, 1, ResourceKind::StorageBuffer, "aovs"),
    (0, 2, ResourceKind::UniformBuffer, "scene_params"),
    (0, 3, ResourceKind::StorageBuffer, "scene_fields"),
    (0, 4, ResourceKind::SampledImage, "scene_data"),
    (0, 5, ResourceKind::SampledImage, "heightfield_data"),
    (0, 6, ResourceKind::SampledImage, "environment"),
    (0, 7, ResourceKind::SampledImages, "material_maps"),
    (0, 8, ResourceKind::Sampler, "material_sampler"),
];

/// A kernel read from a user's file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UserKernel {
    /// The file it was read from, for messages.
    pub path: String,
    code: KernelCode,
}

/// What a user's kernel file holds.
#[derive(Debug, Clone, PartialEq, Eq)]
enum KernelCode {
    /// WGSL (`render --kernel`): a whole module or a tracer.
    Wgsl(String),
    /// A SPIR-V module's bytes (`render --spirv`), run as they are.
    Spirv(Vec<u8>),
}

impl UserKernel {
    /// Reads a WGSL kernel.
    pub fn read(path: &std::path::Path) -> std::io::Result<Self> {
        Ok(Self {
            path: path.display().to_string(),
            code: KernelCode::Wgsl(std::fs::read_to_string(path)?),
        })
    }

    /// Reads a SPIR-V kernel; [`UserKernel::compile`] checks that it is one.
    pub fn read_spirv(path: &std::path::Path) -> std::io::Result<Self> {
        Ok(Self {
            path: path.display().to_string(),
            code: KernelCode::Spirv(std::fs::read(path)?),
        })
    }

    /// Whether the file is a whole WGSL module as `check --emit-wgsl`
    /// prints it (it opens with a `// ---- NAME ----` segment line),
    /// compiled as it is; otherwise it is a tracer, compiled in place of
    /// shaders/trace.wgsl after the library, the scene's code, the headers
    /// and their loaders.
    pub(crate) fn is_whole_module(&self) -> bool {
        match &self.code {
            KernelCode::Wgsl(text) => text.starts_with("// ---- "),
            KernelCode::Spirv(_) => true,
        }
    }

    /// The segments naga compiles for a render of `scene` from the WGSL
    /// `text`: the text alone for a whole module, else the kernel's
    /// segments with `text` in place of the tracer.
    fn wgsl_segments(&self, text: &str, scene: &Scene) -> Vec<Segment> {
        let own = Segment {
            name: self.path.clone(),
            text: text.to_owned(),
        };
        if self.is_whole_module() {
            return vec![own];
        }
        let mut segments = crate::assembly::segments(scene);
        let trace = segments
            .last_mut()
            .expect("a kernel's segments end with the tracer");
        *trace = own;
        segments
    }

    /// The kernel for a render of `scene`: WGSL compiled with `options`
    /// (and the scene's code, for a tracer), or SPIR-V parsed, validated
    /// and kept word for word. Its interface is not checked here.
    pub fn compile(
        &self,
        scene: &Scene,
        options: &CompileOptions,
    ) -> Result<Compiled, ShaderError> {
        match &self.code {
            KernelCode::Wgsl(text) => {
                crate::shader::compile_with(&self.wgsl_segments(text, scene), options)
            }
            KernelCode::Spirv(bytes) => crate::shader::load_spirv(bytes, &self.path),
        }
    }

    /// What the file records it was emitted for (see
    /// [`KernelRecord`](crate::assembly::KernelRecord)): in a comment of
    /// WGSL, in an `OpSourceExtension` of SPIR-V; `None` for a hand-written
    /// kernel, which carries none.
    pub fn record(&self) -> Option<crate::assembly::KernelRecord> {
        use crate::assembly::{KernelRecord, KERNEL_RECORD_PREFIX};
        match &self.code {
            KernelCode::Wgsl(text) => text
                .lines()
                .take_while(|line| line.starts_with("//"))
                .find(|line| line.contains(KERNEL_RECORD_PREFIX))
                .and_then(KernelRecord::parse),
            KernelCode::Spirv(bytes) => {
                let words = crate::shader::spirv_words(bytes)?;
                crate::shader::source_extensions(&words)
                    .iter()
                    .find_map(|text| KernelRecord::parse(text))
            }
        }
    }

    /// Refuses a kernel emitted for another scene structure or parameter
    /// layout than `scene`'s, naming both; a kernel with no record passes.
    pub fn check_record(&self, scene: &Scene) -> Result<(), String> {
        let Some(record) = self.record() else {
            return Ok(());
        };
        let wanted = crate::assembly::KernelRecord::of(scene);
        if record.matches(&wanted) {
            return Ok(());
        }
        let flag = match self.code {
            KernelCode::Wgsl(_) => "--emit-wgsl > KERNEL.wgsl",
            KernelCode::Spirv(_) => "--emit-spirv KERNEL.spv",
        };
        let why = if record.layout == wanted.layout {
            "its field and shading are the other scene's"
        } else {
            "it would read the parameter block at the other scene's offsets"
        };
        Err(format!(
            "{}: emitted for another scene: it records scene {}, structure {}, layout {}; {} has structure {}, layout {}: {why}; emit the kernel from the scene you render (vkmarch check {} {flag})",
            self.path,
            record.scene,
            record.structure,
            record.layout,
            scene.source,
            wanted.structure,
            wanted.layout,
            scene.source,
        ))
    }

    /// MurmurHash3 of the file's bytes, as `murmur3:` and hex: what an EXR
    /// rendered with this kernel records, so that `--skip-existing` tells
    /// the frames of an edited kernel apart.
    pub fn content_hash(&self) -> String {
        let bytes = match &self.code {
            KernelCode::Wgsl(text) => text.as_bytes(),
            KernelCode::Spirv(bytes) => bytes,
        };
        format!("murmur3:{:08x}", crate::cryptomatte::murmur3_32(bytes, 0))
    }

    /// What keys this kernel's pipeline for `scene`: its code, so that an
    /// edited file compiles anew, and for WGSL the scene's structure, whose
    /// code a tracer is compiled with.
    pub(crate) fn cache_key(&self, scene: &Scene) -> String {
        match &self.code {
            KernelCode::Wgsl(text) => format!(
                "// user kernel {}\n{text}{}",
                self.path,
                crate::assembly::structure_key(scene)
            ),
            KernelCode::Spirv(bytes) => format!(
                "// user SPIR-V {} of {} bytes, {}",
                self.path,
                bytes.len(),
                self.content_hash()
            ),
        }
    }
}

/// The first way `compiled` (read from `file`) differs from the interface
/// the renderer binds and pushes, as a sentence naming `file`.
pub fn check_interface(compiled: &Compiled, file: &str) -> Result<(), String> {
    if compiled.entry_point != shaders::TRACE_ENTRY_POINT {
        return Err(format!(
            "{file}: the entry point is {:?}; the renderer dispatches {:?}",
            compiled.entry_point,
            shaders::TRACE_ENTRY_POINT
        ));
    }
    if compiled.workgroup_size != shaders::TRACE_WORKGROUP_SIZE {
        let [x, y, z] = compiled.workgroup_size;
        let [ex, ey, ez] = shaders::TRACE_WORKGROUP_SIZE;
        return Err(format!(
            "{file}: the workgroup size is ({x}, {y}, {z}); the renderer dispatches ({ex}, {ey}, {ez})"
        ));
    }
    // In binding order, so that the first mismatch does not depend on
    // where in the code a resource is first used.
    let mut bindings: Vec<_> = compiled.bindings.iter().collect();
    bindings.sort_by_key(|b| (b.group, b.binding));
    for binding in bindings {
        let expected = RENDERER_BINDINGS
            .iter()
            .find(|(group, index, _, _)| *group == binding.group && *index == binding.binding);
        let Some((_, _, kind, name)) = expected else {
            // SPIR-V without debug info names nothing.
            let named = match binding.name.as_str() {
                "" => String::new(),
                name => format!(" ({name})"),
            };
            return Err(format!(
                "{file}: binding {} of group {}{named} is not one the renderer binds",
                binding.binding, binding.group
            ));
        };
        if *kind != binding.kind {
            return Err(format!(
                "{file}: binding {} of group {} is {}; the renderer binds {kind} ({name})",
                binding.binding, binding.group, binding.kind
            ));
        }
    }
    if compiled.immediate_size != shaders::TRACE_IMMEDIATE_SIZE {
        return Err(format!(
            "{file}: the var<immediate> block is {} bytes; the renderer pushes {}",
            compiled.immediate_size,
            shaders::TRACE_IMMEDIATE_SIZE
        ));
    }
    let expected = shaders::TRACE_IMMEDIATE_MEMBERS;
    for (index, (name, offset)) in expected.iter().enumerate() {
        match compiled.immediate_members.get(index) {
            // SPIR-V without debug info names no member: offsets must do.
            Some((member, at)) if (member == name || member.is_empty()) && at == offset => {}
            Some((member, at)) => {
                return Err(format!(
                    "{file}: member {index} of the var<immediate> block is {member} at byte {at}; the renderer pushes {name} at byte {offset}"
                ))
            }
            None => {
                return Err(format!(
                    "{file}: the var<immediate> block ends before member {index}; the renderer pushes {name} at byte {offset}"
                ))
            }
        }
    }
    if compiled.immediate_members.len() != expected.len() {
        return Err(format!(
            "{file}: the var<immediate> block has {} members; the renderer pushes {}",
            compiled.immediate_members.len(),
            expected.len()
        ));
    }
    Ok(())
}

/// The AOV groups `compiled` writes: its `KERNEL_AOV_GROUPS`, or every
/// group; the beauty only if it stores into the `beauty` image.
fn written_groups(compiled: &Compiled) -> u32 {
    let declared = compiled
        .constants
        .iter()
        .find(|(name, _)| name == AOV_GROUPS_CONSTANT)
        .map_or(u32::MAX, |(_, bits)| *bits);
    let (group, binding, ..) = RENDERER_BINDINGS[0];
    let beauty = if compiled.stored_images.contains(&(group, binding)) {
        shaders::TRACE_AOV_GROUP_BEAUTY
    } else {
        0
    };
    (declared & !shaders::TRACE_AOV_GROUP_BEAUTY) | (declared & beauty)
}

/// Of `requested`, the AOVs `compiled` writes: those of the first plane
/// (steps, termination, t, residual), which every kernel must write, and
/// those of the groups it writes.
pub fn written_aovs(compiled: &Compiled, requested: &AovSet) -> AovSet {
    let groups = written_groups(compiled);
    AovSet::new(requested.iter().filter(|aov| {
        let group = super::aov_groups(&AovSet::new([*aov]));
        group & groups == group
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::Aov;

    const TRACE: &str = include_str!("../../shaders/trace.wgsl");

    fn kernel(source: &str) -> Compiled {
        let scene = Scene::parse(
            "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
            "t.toml",
        )
        .unwrap();
        let user = UserKernel {
            path: "KERNEL.wgsl".into(),
            code: KernelCode::Wgsl(source.into()),
        };
        assert!(!user.is_whole_module());
        user.compile(&scene, &CompileOptions::default()).unwrap()
    }

    #[test]
    fn the_shipped_tracer_matches_and_writes_everything() {
        let compiled = kernel(TRACE);
        check_interface(&compiled, "KERNEL.wgsl").unwrap();
        assert_eq!(written_aovs(&compiled, &AovSet::all()), AovSet::all());
    }

    #[test]
    fn the_first_mismatch_is_named() {
        let unknown = kernel(&TRACE.replace("@binding(1)", "@binding(9)"));
        assert_eq!(
            check_interface(&unknown, "KERNEL.wgsl").unwrap_err(),
            "KERNEL.wgsl: binding 9 of group 0 (aovs) is not one the renderer binds"
        );
        let swapped = kernel(
            &TRACE
                .replace("@binding(0)", "@binding(X)")
                .replace("@binding(1)", "@binding(0)")
                .replace("@binding(X)", "@binding(1)"),
        );
        assert_eq!(
            check_interface(&swapped, "KERNEL.wgsl").unwrap_err(),
            "KERNEL.wgsl: binding 0 of group 0 is a storage buffer; the renderer binds a storage image (beauty)"
        );
        let wide = kernel(&TRACE.replace("@workgroup_size(8, 8, 1)", "@workgroup_size(16, 8, 1)"));
        assert_eq!(
            check_interface(&wide, "KERNEL.wgsl").unwrap_err(),
            "KERNEL.wgsl: the workgroup size is (16, 8, 1); the renderer dispatches (8, 8, 1)"
        );
    }

    #[test]
    fn a_kernel_writes_the_groups_it_declares_and_the_beauty_it_stores() {
        let fewer = format!(
            "const KERNEL_AOV_GROUPS: u32 = AOV_GROUP_SURFACE | AOV_GROUP_BEAUTY;\n{}",
            TRACE.replace("textureStore(beauty, vec2<i32>(id), color);", "_ = color;")
        );
        let compiled = kernel(&fewer);
        assert!(compiled.stored_images.is_empty());
        let written = written_aovs(&compiled, &AovSet::all());
        assert!(written.contains(Aov::Normal) && written.contains(Aov::Steps));
        assert!(written.contains(Aov::Depth) && written.contains(Aov::Residual));
        assert!(!written.contains(Aov::Beauty) && !written.contains(Aov::Position));
        assert!(!written.contains(Aov::Cryptomatte));
        let beauty_only = kernel(&format!(
            "const KERNEL_AOV_GROUPS: u32 = AOV_GROUP_BEAUTY;\n{TRACE}"
        ));
        let written = written_aovs(&beauty_only, &AovSet::new([Aov::Beauty, Aov::Normal]));
        assert_eq!(written, AovSet::new([Aov::Beauty]));
    }
}
