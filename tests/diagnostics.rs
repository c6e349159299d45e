//! The diagnostics AOVs (`grad`, `overshoot`, `eps`, `cost`) against what
//! they must be on a true distance and on the tutorial's displaced field,
//! which is not one; and the summary that reads them.

mod common;

use vkmarch::diagnostics::Diagnostics;
use vkmarch::film::Frame;

fn channel<'a>(frame: &'a Frame, name: &str) -> &'a [f32] {
    frame.channel(name).unwrap()
}

#[test]
fn a_true_distance_has_unit_gradient_and_no_overshoot() {
    let Some(mut session) = common::session() else {
        return;
    };
    for normals in ["tetrahedron", "central"] {
        let scene = common::scene_from(&format!(
            "version = 1\n[render]\nwidth = 48\nheight = 48\nmax_steps = 400\n\
             [camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 35.0\n\
             [shading]\nnormals = \"{normals}\"\n[object]\ntype = \"sphere\"\nradius = 1.0\n"
        ));
        let (gpu, cpu) = common::render_both(&mut session, &scene);
        let normal_cost = if normals == "central" { 6.0 } else { 4.0 };
        for frame in [&gpu, &cpu] {
            let (grad, steps) = (channel(frame, "grad.Y"), channel(frame, "steps.Y"));
            let (alpha, cost) = (channel(frame, "A"), channel(frame, "cost.Y"));
            let mut hits = 0;
            for i in 0..frame.pixel_count() {
                // The default tracer's threshold: the pixel's cone at the last t.
                let t = channel(frame, "t.Y")[i];
                assert_eq!(
                    channel(frame, "eps.Y")[i],
                    0.001f32.max(scene.hit_cone() * t)
                );
                assert_eq!(channel(frame, "overshoot.Y")[i], 0.0);
                if alpha[i] == 1.0 {
                    hits += 1;
                    assert!((grad[i] - 1.0).abs() < 2e-3, "{normals}: {}", grad[i]);
                    assert_eq!(cost[i], steps[i] + normal_cost);
                } else {
                    assert_eq!((grad[i], cost[i]), (0.0, steps[i]));
                }
            }
            assert!(hits > 300, "{hits}");
            let summary = Diagnostics::of(frame, &scene);
            assert!(summary.advice.is_empty(), "{:?}", summary.advice);
            assert!(summary.worst_gradient.unwrap() < 1.002);
        }
    }
    common::assert_validation_clean(&session);
}

#[test]
fn the_displaced_stage_overstates_and_overshoots() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::load_scene("examples/seed/displaced.toml")
        .with_values(&[("render.width", 160.into()), ("render.height", 160.into())])
        .unwrap();
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    assert!(common::agreement(&gpu, &cpu, &["overshoot.Y", "cost.Y"], 0.0) >= 0.995);
    assert!(common::agreement(&gpu, &cpu, &["grad.Y"], 1e-3) >= 0.995);
    let summary = Diagnostics::of(&gpu, &scene);
    // sin(5x) sin(5y) sin(5z) / 4 adds up to 5 sqrt(3) / 4 to the gradient.
    let worst = summary.worst_gradient.unwrap();
    assert!(worst > 1.5 && worst < 1.0 + 1.25 * 3f32.sqrt(), "{worst}");
    assert!(summary.overstated_fraction.unwrap() > 0.5);
    assert!(summary.overshoots.unwrap() > 0);
    let advice = summary.advice.join("\n");
    assert!(advice.contains("set render.lipschitz = "), "{advice}");
    assert!(advice.contains("went through a surface"), "{advice}");
    // Every overshoot ends the march inside the surface: a hit below zero.
    let (overshoot, residual) = (channel(&gpu, "overshoot.Y"), channel(&gpu, "residual.Y"));
    for i in 0..gpu.pixel_count() {
        if overshoot[i] > 0.0 {
            assert!(residual[i] < 0.0);
        }
    }
    common::assert_validation_clean(&session);
}

#[test]
fn cost_counts_shadow_and_occlusion_evaluations() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 48.into()), ("render.height", 27.into())])
        .unwrap()
        .with_values(&[("render.spp", 1.into())])
        .unwrap();
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    for frame in [&gpu, &cpu] {
        let (termination, steps, cost) = (
            channel(frame, "termination.Y"),
            channel(frame, "steps.Y"),
            channel(frame, "cost.Y"),
        );
        let shadow_steps = channel(frame, "shadow_steps.Y");
        for i in 0..frame.pixel_count() {
            // Tetrahedron normals and 5 AO taps on every hit.
            let expected = if termination[i] == 1.0 {
                steps[i] + 4.0 + 5.0 + shadow_steps[i]
            } else {
                steps[i]
            };
            assert_eq!(cost[i], expected);
        }
    }
    // With four more samples a pixel costs its centre ray plus theirs.
    let sampled = scene
        .clone()
        .with_values(&[("render.spp", 4.into())])
        .unwrap();
    let frame = session
        .renderer
        .render(&sampled, &vkmarch::film::AovSet::all())
        .unwrap()
        .frame;
    let single = channel(&gpu, "cost.Y");
    let four = channel(&frame, "cost.Y");
    assert!(single.iter().zip(four).all(|(a, b)| b >= &(a + 4.0)));
    common::assert_validation_clean(&session);
}

/// A floor seen by a look-at camera: the rays that graze it toward the
/// horizon run out of steps far from any surface, and the advice names
/// render.max_distance and the farthest hit, where raising max_steps was
/// once all it said; taking the advice leaves no ray out of steps worth
/// a line. The step view's automatic range comes from the rays that hit
/// or missed, and the rays out of steps are drawn in one colour of their
/// own, which the legend names.
#[test]
fn rays_grazing_a_floor_get_advice_that_names_max_distance() {
    let Some(mut session) = common::session() else {
        return;
    };
    let floor = |max_distance: f32| {
        common::scene_from(&format!(
            "version = 1\n[render]\nwidth = 160\nheight = 90\nmax_distance = {max_distance}\n\
             [camera]\ntype = \"look-at\"\nposition = [0.0, 1.0, -5.0]\ntarget = [0.0, 0.5, 0.0]\n\
             [shading]\nmodel = \"normals\"\n[object]\ntype = \"union\"\nchildren = [\n\
             {{ type = \"plane\", normal = [0.0, 1.0, 0.0], offset = 0.0 }},\n\
             {{ type = \"sphere\", radius = 1.0, center = [0.0, 1.0, 0.0] }},\n]\n"
        ))
    };
    let aovs = vkmarch::film::AovSet::new(vkmarch::diagnostics::LINT_AOVS);
    let far = session
        .renderer
        .render(&floor(1000.0), &aovs)
        .unwrap()
        .frame;
    let summary = Diagnostics::of(&far, &floor(1000.0));
    let grazing = summary.far_out_of_steps_fraction.unwrap();
    assert!(grazing > 0.01, "{summary:?}");
    let farthest = summary.farthest_hit_t.unwrap();
    let advice = summary
        .advice
        .iter()
        .find(|a| a.contains("far from any surface"))
        .unwrap_or_else(|| panic!("{:?}", summary.advice));
    assert!(
        advice.contains("lower render.max_distance (now 1000) toward the farthest hit, t = "),
        "{advice}"
    );
    let near = floor(farthest.ceil());
    let frame = session.renderer.render(&near, &aovs).unwrap().frame;
    let taken = Diagnostics::of(&frame, &near);
    assert!(
        taken.out_of_steps_fraction < vkmarch::diagnostics::NOTICEABLE,
        "{taken:?}"
    );
    assert!(taken.advice.is_empty(), "{:?}", taken.advice);

    // The step view over the frame with rays out of steps.
    let picture =
        vkmarch::output::views::picture(&far, vkmarch::film::Aov::Steps, &Default::default())
            .unwrap();
    let codes = channel(&far, "termination.Y");
    let steps = channel(&far, "steps.Y");
    for (i, code) in codes.iter().enumerate() {
        let magenta = picture.pixels[i] == vkmarch::output::views::OUT_OF_STEPS;
        assert_eq!(magenta, *code == 2.0, "pixel {i}");
    }
    let ended: Vec<f32> = steps
        .iter()
        .zip(codes)
        .filter(|(_, c)| **c != 2.0)
        .map(|(s, _)| *s)
        .collect();
    let (lo, hi) = vkmarch::output::views::step_limits(
        steps,
        Some(codes),
        vkmarch::output::HeatmapRange::Auto,
    );
    assert!(
        hi < 256.0 && hi <= ended.iter().copied().fold(0.0, f32::max),
        "{lo}..{hi}"
    );
    assert!(
        picture
            .legend
            .contains("1st-99th pct of rays that hit or missed")
            && picture.legend.contains("out of steps"),
        "{}",
        picture.legend
    );
    common::assert_validation_clean(&session);
}
