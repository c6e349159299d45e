//! Kernel assembly: a scene's WGSL — its feature constants, its user files
//! and the code sdf/compile.rs generates for its field — put together with
//! the kernel's fixed sources (shader/) into the one module naga compiles,
//! generic or specialised with a frame's values baked in. The scene
//! describes; this is where the kernel is built from that description, so
//! scene/ knows nothing of the kernel's segments and shader/ nothing of
//! scenes (build.rs shares shader/'s naga code, which must not depend on them).

use std::fmt::Write as _;

use crate::scene::{NormalMethod, Scene, ShadingModel, Tracer};
use crate::shader::{self, kernel, Compiled, Segment, ShaderError};

/// The segment declaring the `FEATURE_*` constants trace.wgsl reads: which
/// tracer, shading model, normal estimate and optional passes (shadows,
/// occlusion, fog, supersampling, the march log of a deep output) the scene
/// uses, as WGSL constants so the driver's compiler drops the code of every
/// feature the scene leaves off.
/// On lavapipe a kernel carrying all of it unused ran the tutorial's stage
/// at a third of the speed.
fn features(scene: &Scene) -> Segment {
    let shading = &scene.file.shading;
    let model = match shading.model {
        ShadingModel::Flat => kernel::TRACE_SHADING_FLAT,
        ShadingModel::Normals => kernel::TRACE_SHADING_NORMALS,
        ShadingModel::TutorialDiffuse => kernel::TRACE_SHADING_TUTORIAL_DIFFUSE,
        ShadingModel::Lit => kernel::TRACE_SHADING_LIT,
    };
    let normals = match shading.normals {
        NormalMethod::Tetrahedron => kernel::TRACE_NORMALS_TETRAHEDRON,
        NormalMethod::Central => kernel::TRACE_NORMALS_CENTRAL,
    };
    let tracer = match scene.file.render.tracer {
        Tracer::Exact => kernel::TRACE_TRACER_EXACT,
        Tracer::Enhanced => kernel::TRACE_TRACER_ENHANCED,
    };
    let mut text = String::new();
    writeln!(text, "const FEATURE_TRACER: u32 = {tracer}u;").unwrap();
    writeln!(text, "const FEATURE_SHADING: u32 = {model}u;").unwrap();
    writeln!(text, "const FEATURE_NORMALS: u32 = {normals}u;").unwrap();
    for (name, on) in [
        ("SHADOWS", shading.shadows.is_some()),
        ("AO", shading.ao.is_some()),
        ("FOG", shading.fog.is_some()),
        ("SUPERSAMPLING", scene.file.render.spp > 1),
        ("MARCH_LOG", scene.logs_march()),
    ] {
        writeln!(text, "const FEATURE_{name}: bool = {on};").unwrap();
    }
    Segment {
        name: "<kernel features>".into(),
        text,
    }
}

/// The segment defining `scene_albedo` and `scene_specular`, which
/// trace.wgsl's shading calls: the material's colour and specular weight,
/// or with material maps their lookups.
fn material_maps(scene: &Scene) -> Segment {
    Segment {
        name: "<material maps>".into(),
        text: crate::texture::wgsl(scene.material_maps().count()),
    }
}

/// What compiled kernels are cached by: every source that depends on the
/// scene, so scenes differing only in numbers share one.
pub(crate) fn structure_key(scene: &Scene) -> String {
    let features = features(scene);
    format!(
        "// {}\n{}// material maps: {}\n{}",
        features.name,
        features.text,
        scene.material_maps().count(),
        scene.compiled.structure_key()
    )
}

/// What an emitted kernel (`check --emit-wgsl`, `--emit-spirv`) was
/// emitted for: the scene's structure (a hash of every source its kernel
/// is built from, values aside) and the layout of its parameter block.
/// A kernel reads the block at the offsets it was compiled with, so the
/// same kernel over another scene's block renders that scene wrong (black,
/// for another scene's field) and says nothing; the record lets the render
/// refuse it, naming both.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KernelRecord {
    /// The scene's file name, as the EXR header gives it.
    pub scene: String,
    /// `murmur3:` and the hash of the scene's kernel structure.
    pub structure: String,
    /// Slots of the parameter block and where its headers start.
    pub layout: String,
}

/// How a record line starts, in a WGSL comment and in SPIR-V's
/// `OpSourceExtension`.
pub const KERNEL_RECORD_PREFIX: &str = "vkmarch kernel record: ";

impl KernelRecord {
    /// The record of `scene`'s generic kernel.
    pub fn of(scene: &Scene) -> Self {
        let compiled = &scene.compiled;
        let lights = (compiled.materials_slot - compiled.lights_slot)
            / crate::shader::kernel::light_header::SLOTS;
        Self {
            scene: std::path::Path::new(&scene.source).file_name().map_or_else(
                || scene.source.clone(),
                |n| n.to_string_lossy().into_owned(),
            ),
            structure: format!(
                "murmur3:{:08x}",
                crate::hash::murmur3_32(structure_key(scene).as_bytes(), 0)
            ),
            layout: format!(
                "{} slots, camera {}, shading {}, {lights} light(s) at {}, materials {}",
                compiled.params.len(),
                compiled.camera_slot,
                compiled.shading_slot,
                compiled.lights_slot,
                compiled.materials_slot
            ),
        }
    }

    /// The record as one line, `KERNEL_RECORD_PREFIX` first.
    pub fn line(&self) -> String {
        format!(
            "{KERNEL_RECORD_PREFIX}scene {}; structure {}; layout {}",
            self.scene, self.structure, self.layout
        )
    }

    /// The record a line written by [`KernelRecord::line`] holds (any text
    /// before the prefix, such as `// `, is skipped).
    pub fn parse(line: &str) -> Option<Self> {
        let (_, rest) = line.split_once(KERNEL_RECORD_PREFIX)?;
        let mut fields = rest.trim_end().split("; ");
        let mut field = |name: &str| {
            fields
                .next()
                .and_then(|f| f.strip_prefix(name))
                .map(str::to_owned)
        };
        Some(Self {
            scene: field("scene ")?,
            structure: field("structure ")?,
            layout: field("layout ")?,
        })
    }

    /// Whether a kernel with this record renders a scene with `other`.
    pub fn matches(&self, other: &Self) -> bool {
        self.structure == other.structure && self.layout == other.layout
    }
}

/// The segments `check` emits for `scene`: the kernel's, after a comment
/// holding its [`KernelRecord`], so that the file a user saves (and the
/// SPIR-V's debug lines into it) carries what it was emitted for.
pub fn emitted_segments(scene: &Scene) -> Vec<Segment> {
    let mut segments = vec![Segment {
        name: "<kernel record>".into(),
        text: format!(
            "// {}\n// A render of another scene structure or parameter layout refuses this kernel.\n",
            KernelRecord::of(scene).line()
        ),
    }];
    segments.extend(self::segments(scene));
    segments
}

/// Every shader segment of `scene`'s kernel, ready for naga: library,
/// features, user files and generated code, headers, tracer.
pub fn segments(scene: &Scene) -> Vec<Segment> {
    let mut segments = vec![features(scene)];
    segments.extend(scene.compiled.segments());
    segments.push(material_maps(scene));
    shader::kernel_segments(segments)
}

/// Compiles the whole kernel for `scene`, as `vkmarch check` does.
pub fn compile(scene: &Scene) -> Result<Compiled, ShaderError> {
    shader::compile(&segments(scene))
}

/// The scene's segments (features, user files, generated code) with its
/// parameters baked in but for the `varying` slots; `None` if the block
/// cannot be baked. With the frame's push constants they key a
/// specialised kernel, which `specialized` builds.
pub(crate) fn specialized_scene_segments(scene: &Scene, varying: &[bool]) -> Option<Vec<Segment>> {
    let mut segments = vec![features(scene)];
    segments.extend(scene.compiled.specialized_segments(varying)?);
    segments.push(material_maps(scene));
    Some(segments)
}

/// The whole specialised kernel of `scene` from its `specialized_scene_segments`:
/// the push-constant `members` read from `constructor` (a `Params(...)`
/// expression), and the header slots that `varying` marks read from the
/// block's buffer.
pub(crate) fn specialized(
    scene: &Scene,
    scene_segments: Vec<Segment>,
    varying: &[bool],
    constructor: &str,
    members: &[&str],
) -> Vec<Segment> {
    let varies = |index: &str| {
        scene
            .compiled
            .header_slot(index)
            .is_some_and(|slot| varying.get(slot).copied().unwrap_or(false))
    };
    shader::specialized_kernel_segments(scene_segments, constructor, members, varies)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shader::kernel;

    #[test]
    fn features_follow_the_scene_and_key_the_cache() {
        let text = "version = 1\n[shading]\nmodel = \"lit\"\nao = { taps = 3 }\n[object]\ntype = \"sphere\"\nradius = 1.0\n";
        let scene = Scene::parse(text, "t.toml").unwrap();
        let text = features(&scene).text;
        assert!(text.contains(&format!(
            "FEATURE_SHADING: u32 = {}u",
            kernel::TRACE_SHADING_LIT
        )));
        assert!(text.contains("FEATURE_AO: bool = true;"));
        assert!(text.contains("FEATURE_SHADOWS: bool = false;"));
        assert!(text.contains("FEATURE_SUPERSAMPLING: bool = false;"));
        let sampled = scene
            .clone()
            .with_values(&[("render.spp", 4.into())])
            .unwrap();
        assert_ne!(structure_key(&scene), structure_key(&sampled));
        assert!(features(&sampled)
            .text
            .contains("FEATURE_SUPERSAMPLING: bool = true;"));
        let more = sampled
            .clone()
            .with_values(&[("render.spp", 9.into())])
            .unwrap();
        assert_eq!(structure_key(&more), structure_key(&sampled));

        assert!(text.contains(&format!(
            "FEATURE_TRACER: u32 = {}u",
            kernel::TRACE_TRACER_ENHANCED
        )));
        let exact = scene
            .clone()
            .with_values(&[("render.tracer", "exact".into())])
            .unwrap();
        assert!(features(&exact).text.contains(&format!(
            "FEATURE_TRACER: u32 = {}u",
            kernel::TRACE_TRACER_EXACT
        )));
        assert_ne!(structure_key(&exact), structure_key(&scene));
        // The tracer's numbers are push constants: no new kernel.
        let relaxed = scene
            .clone()
            .with_values(&[
                ("render.over_relaxation", 1.2.into()),
                ("render.pixel_cone", 0.0.into()),
            ])
            .unwrap();
        assert_eq!(structure_key(&relaxed), structure_key(&scene));
    }

    #[test]
    fn a_record_reads_back_and_tells_structures_and_layouts_apart() {
        let sphere = Scene::parse(
            "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
            "dir/s.toml",
        )
        .unwrap();
        let record = KernelRecord::of(&sphere);
        assert_eq!(record.scene, "s.toml");
        assert_eq!(
            KernelRecord::parse(&format!("// {}", record.line())),
            Some(record.clone())
        );
        // Values are not structure: a larger sphere takes the same kernel.
        let larger = Scene::parse(
            "version = 1\n[object]\ntype = \"sphere\"\nradius = 2.0\n",
            "t.toml",
        )
        .unwrap();
        assert!(record.matches(&KernelRecord::of(&larger)));
        // A box has the sphere's layout but another field.
        let cube = Scene::parse(
            "version = 1\n[object]\ntype = \"box\"\nsize = [1.0, 1.0, 1.0]\n",
            "t.toml",
        )
        .unwrap();
        let other = KernelRecord::of(&cube);
        assert_ne!(record.structure, other.structure);
        assert!(!record.matches(&other));
        let emitted = crate::shader::source(&emitted_segments(&sphere));
        assert!(emitted.starts_with("// ---- <kernel record> ----\n// vkmarch kernel record: "));
        assert_eq!(
            KernelRecord::parse(emitted.lines().nth(1).unwrap()),
            Some(record)
        );
    }
}
