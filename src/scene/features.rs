//! The kernel's feature constants: which tracer, shading model, normal
//! estimate and optional passes (shadows, occlusion, fog, supersampling) a
//! scene uses,
//! written as WGSL constants so the driver's compiler drops the code of every
//! feature the scene leaves off. On lavapipe a kernel carrying all of it
//! unused ran the tutorial's stage at a third of the speed.

use std::fmt::Write as _;

use super::{NormalMethod, Scene, ShadingModel, Tracer};
use crate::shader::{kernel, Segment};

impl Scene {
    /// The segment declaring the `FEATURE_*` constants trace.wgsl reads.
    pub fn kernel_features(&self) -> Segment {
        let shading = &self.file.shading;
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
        let tracer = match self.file.render.tracer {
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
            ("SUPERSAMPLING", self.file.render.spp > 1),
        ] {
            writeln!(text, "const FEATURE_{name}: bool = {on};").unwrap();
        }
        Segment {
            name: "<kernel features>".into(),
            text,
        }
    }

    /// What compiled kernels are cached by: every source that depends on
    /// the scene, so scenes differing only in numbers share one.
    pub fn structure_key(&self) -> String {
        let features = self.kernel_features();
        format!(
            "// {}\n{}{}",
            features.name,
            features.text,
            self.compiled.structure_key()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_follow_the_scene_and_key_the_cache() {
        let text = "version = 1\n[shading]\nmodel = \"lit\"\nao = { taps = 3 }\n[object]\ntype = \"sphere\"\nradius = 1.0\n";
        let scene = Scene::parse(text, "t.toml").unwrap();
        let features = scene.kernel_features().text;
        assert!(features.contains(&format!(
            "FEATURE_SHADING: u32 = {}u",
            kernel::TRACE_SHADING_LIT
        )));
        assert!(features.contains("FEATURE_AO: bool = true;"));
        assert!(features.contains("FEATURE_SHADOWS: bool = false;"));
        assert!(features.contains("FEATURE_SUPERSAMPLING: bool = false;"));
        let sampled = scene.clone().with_sampling(Some(4), None).unwrap();
        assert_ne!(scene.structure_key(), sampled.structure_key());
        assert!(sampled
            .kernel_features()
            .text
            .contains("FEATURE_SUPERSAMPLING: bool = true;"));
        let more = sampled.clone().with_sampling(Some(9), None).unwrap();
        assert_eq!(more.structure_key(), sampled.structure_key());

        assert!(features.contains(&format!(
            "FEATURE_TRACER: u32 = {}u",
            kernel::TRACE_TRACER_ENHANCED
        )));
        let exact = scene
            .clone()
            .with_tracer(Some(Tracer::Exact), None, None)
            .unwrap();
        assert!(exact.kernel_features().text.contains(&format!(
            "FEATURE_TRACER: u32 = {}u",
            kernel::TRACE_TRACER_EXACT
        )));
        assert_ne!(exact.structure_key(), scene.structure_key());
        // The tracer's numbers are push constants: no new kernel.
        let relaxed = scene
            .clone()
            .with_tracer(None, Some(1.2), Some(0.0))
            .unwrap();
        assert_eq!(relaxed.structure_key(), scene.structure_key());
    }
}
