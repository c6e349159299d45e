//! Enhanced sphere tracing against the exact loop, on the CPU reference:
//! fewer steps for the same picture. No GPU needed (the kernel is held to
//! the CPU in gpu_reference.rs).

mod common;

use vkmarch::compare::beauty_psnr;
use vkmarch::cpu;
use vkmarch::film::{AovSet, Frame};
use vkmarch::scene::{Scene, Tracer};
use vkmarch::stats::TraceSummary;

fn traced(scene: &Scene) -> (Frame, TraceSummary) {
    let frame = cpu::render(scene, &AovSet::all(), 0).unwrap();
    let summary = TraceSummary::from_planes(
        frame.channel("steps.Y").unwrap(),
        frame.channel("termination.Y").unwrap(),
    );
    (frame, summary)
}

fn with(scene: &Scene, tracer: Tracer, omega: f32, cone: f32) -> Scene {
    scene
        .clone()
        .with_values(&[
            ("render.tracer", tracer.name().into()),
            ("render.over_relaxation", omega.into()),
            ("render.pixel_cone", cone.into()),
        ])
        .unwrap()
}

#[test]
fn over_relaxation_saves_steps_on_fifty_blend() {
    let scene = common::load_scene("examples/fifty-blend.toml")
        .with_values(&[("render.width", 192.into()), ("render.height", 108.into())])
        .unwrap();
    let (exact_frame, exact) = traced(&with(&scene, Tracer::Exact, 1.6, 1.0));
    let (relaxed_frame, relaxed) = traced(&with(&scene, Tracer::Enhanced, 1.6, 0.0));
    let (default_frame, defaults) = traced(&with(&scene, Tracer::Enhanced, 1.6, 1.0));
    let psnr = |frame: &Frame| beauty_psnr(&exact_frame, frame).unwrap();
    eprintln!(
        "fifty-blend 192x108 mean steps: exact {:.3}, omega 1.6 {:.3} ({:.1} dB), and the pixel cone {:.3} ({:.1} dB)",
        exact.mean_steps(),
        relaxed.mean_steps(),
        psnr(&relaxed_frame),
        defaults.mean_steps(),
        psnr(&default_frame),
    );
    // Misses gain most; a hit's first relaxed step from the camera lands
    // inside the blob and falls back, one evaluation more than the exact
    // loop, whose path it then follows.
    assert!(
        relaxed.mean_steps() < 0.95 * exact.mean_steps(),
        "{} against {}",
        relaxed.mean_steps(),
        exact.mean_steps()
    );
    assert!(defaults.mean_steps() < 0.9 * exact.mean_steps());
    assert_eq!(relaxed.hits, exact.hits);
    assert!(psnr(&relaxed_frame) >= 50.0);
    // The cone moves silhouettes by up to half a pixel.
    assert!(defaults.hits > exact.hits);
}

/// The tutorial's displaced stage (lipschitz = 1, as in the file) at
/// `size`: PSNR against the exact loop with 10 times the steps, and the
/// mean steps, of the exact loop and of the enhanced tracer's defaults.
fn displaced_stage(size: u32) -> [(f64, f64); 2] {
    let scene = common::load_scene("examples/seed/displaced.toml")
        .with_values(&[
            ("render.width", size.into()),
            ("render.height", size.into()),
        ])
        .unwrap();
    let reference = scene
        .clone()
        .with_values(&[(
            "render.max_steps",
            (scene.file().render.max_steps * 10).into(),
        )])
        .unwrap();
    let (reference_frame, _) = traced(&reference);
    let enhanced = scene
        .clone()
        .with_values(&[("render.tracer", "enhanced".into())])
        .unwrap();
    [scene, enhanced].map(|scene| {
        let (frame, summary) = traced(&scene);
        (
            beauty_psnr(&reference_frame, &frame).unwrap(),
            summary.mean_steps(),
        )
    })
}

#[test]
fn enhanced_displaced_stage_matches_ten_times_the_exact_steps() {
    for size in [160, 720] {
        let [(exact_psnr, exact_steps), (psnr, steps)] = displaced_stage(size);
        eprintln!(
            "displaced {size}x{size} against exact with 320 steps: enhanced {psnr:.2} dB, {steps:.3} mean steps; exact {exact_psnr:.2} dB, {exact_steps:.3}"
        );
        assert!(steps < 0.85 * exact_steps, "{steps} against {exact_steps}");
        // A cone of half a pixel dilates silhouettes by up to half a pixel
        // and stops rays that far off the surface: small images, whose
        // pixels are large, pay most.
        let floor = if size == 160 { 33.0 } else { 40.0 };
        assert!(psnr >= floor, "{size}: {psnr} dB");
    }
}
