//! The EXR header a request's outputs carry: the settings that decide what
//! they hold (what `--skip-existing` compares), and the device.

use std::path::Path;

use super::{kernel_name, RenderRequest, Session};
use crate::film::Aov;
use crate::output::{ExrMetadata, HeaderValue, NamedText};
use crate::scene::{Scene, Tracer};

/// The scene's file name, as the EXR header records it: the same on every
/// machine of a farm, wherever the file lies.
pub(super) fn scene_file_name(scene: &Scene) -> String {
    Path::new(&scene.source)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

pub(super) fn exr_metadata(request: &RenderRequest, session: &Session) -> ExrMetadata {
    let mut metadata = settings_metadata(request);
    metadata.attributes.push((
        "device".into(),
        session.renderer.device().info().name.as_str().into(),
    ));
    metadata
}

/// The EXR's metadata but for the device: everything that decides what
/// the outputs hold.
/// The `vkmarch/*` attribute that records a user kernel's content hash.
pub(super) const USER_KERNEL_HASH: &str = "userKernelHash";

pub(super) fn settings_metadata(request: &RenderRequest) -> ExrMetadata {
    let render = &request.scene.file.render;
    let camera = request.scene.camera_matrices();
    let scene_name = scene_file_name(&request.scene);
    let mut attributes: Vec<(String, HeaderValue)> = vec![
        ("scene".into(), scene_name.into()),
        (
            "sceneHash".into(),
            format!("murmur3:{}", request.scene.content_hash()).into(),
        ),
        ("lipschitz".into(), request.scene.lipschitz().into()),
        ("stepScale".into(), render.step_scale.into()),
        ("tracer".into(), render.tracer.name().into()),
        (
            "shading".into(),
            serde_json::to_string(&request.scene.file.shading.model)
                .expect("an enum serialises")
                .trim_matches('"')
                .into(),
        ),
        ("maxSteps".into(), render.max_steps.into()),
        ("hitEpsilon".into(), render.hit_epsilon.into()),
        ("maxDistance".into(), render.max_distance.into()),
        ("samplesPerPixel".into(), render.spp.into()),
        (
            "filter".into(),
            format!("{:?}", render.filter).to_lowercase().into(),
        ),
        ("time".into(), request.scene.time.into()),
        ("missDepth".into(), render.miss_depth.into()),
        (
            "kernel".into(),
            kernel_name(request.scene.specializes()).into(),
        ),
        (
            "background".into(),
            if render.background_is_transparent(&request.scene.file.shading) {
                "transparent"
            } else {
                "opaque"
            }
            .into(),
        ),
        // The PNGs' settings, which flags can change: the EXR vouches
        // for the PNGs written beside it (see `RenderRequest::up_to_date`).
        ("exposure".into(), request.scene.file.output.exposure.into()),
        (
            "toneMap".into(),
            serde_json::to_string(&request.scene.file.output.tone_map)
                .expect("an enum serialises")
                .trim_matches('"')
                .into(),
        ),
    ];
    // Only where views are drawn, so other files keep their bytes.
    if request.needs_whole_frame() {
        attributes.push((
            "heatmapRange".into(),
            request.heatmap_range.to_string().into(),
        ));
    }
    // Only where there are some, so other files keep their bytes.
    if !request.scene.overrides().is_empty() {
        let overrides = request.scene.overrides().join("; ");
        attributes.push(("overrides".into(), overrides.into()));
    }
    if let Some(hash) = &request.user_kernel_hash {
        attributes.push((USER_KERNEL_HASH.into(), hash.clone().into()));
    }
    if render.tracer == Tracer::Enhanced {
        attributes.push(("overRelaxation".into(), render.over_relaxation.into()));
        attributes.push(("pixelCone".into(), render.pixel_cone.into()));
    }
    ExrMetadata {
        attributes,
        world_to_camera: Some(camera.world_to_camera.to_cols_array()),
        world_to_ndc: Some(camera.world_to_ndc.to_cols_array()),
        screen_window_width: Some(camera.screen_window_width),
        pixel_aspect: Some(camera.pixel_aspect),
        frame: request.frame,
        named_text: if request.aovs.contains(Aov::Cryptomatte) {
            crate::cryptomatte::header(&request.scene.compiled.objects)
                .into_iter()
                .map(|attribute| NamedText {
                    name: attribute.name,
                    value: attribute.value,
                    channel_prefix: crate::cryptomatte::LAYER,
                })
                .collect()
        } else {
            Vec::new()
        },
    }
}
