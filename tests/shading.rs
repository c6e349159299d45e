//! The lit model, shadows, ambient occlusion and supersampling, checked
//! against closed-form values on simple scenes, and the GPU against the CPU
//! reference on a scene that uses every feature at once.

mod common;

use vkmarch::film::{AovSet, Frame};
use vkmarch::job::Session;
use vkmarch::render::RenderOptions;
use vkmarch::scene::Scene;

fn pixel(frame: &Frame, channel: &str, x: u32, y: u32) -> f32 {
    frame.channel(channel).unwrap()[(y * frame.width + x) as usize]
}

fn rgb(frame: &Frame, x: u32, y: u32) -> [f32; 3] {
    ["R", "G", "B"].map(|c| pixel(frame, c, x, y))
}

fn assert_close(actual: [f32; 3], expected: [f32; 3], tolerance: f32, what: &str) {
    for (a, e) in actual.iter().zip(expected) {
        assert!(
            (a - e).abs() <= tolerance,
            "{what}: {actual:?} vs {expected:?}"
        );
    }
}

/// A unit sphere of albedo (0.8, 0.5, 0.25) seen head-on from z = -5 under
/// `lights`; the centre pixel of the 33x33 image hits (0, 0, -1).
fn lit_sphere(material: &str, lights: &str) -> Scene {
    common::scene_from(&format!(
        "version = 1\n[render]\nwidth = 33\nheight = 33\nmax_steps = 128\n\
         [camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 30.0\n\
         [shading]\nmodel = \"lit\"\n[materials.m]\ncolor = [0.8, 0.5, 0.25]\n{material}\n{lights}\n\
         [object]\ntype = \"sphere\"\nradius = 1.0\nmaterial = \"m\"\n"
    ))
}

const ALBEDO: [f32; 3] = [0.8, 0.5, 0.25];

#[test]
fn diffuse_follows_lambert_and_the_inverse_square_law() {
    let Some(mut session) = common::session() else {
        return;
    };
    // A point light 2 units in front of the sub-light point: I / d^2 = 1.
    let point = lit_sphere(
        "",
        "[[lights]]\nposition = [0.0, 0.0, -3.0]\nintensity = 4.0",
    );
    // A directional light along +z, the view direction, coloured.
    let directional = lit_sphere(
        "",
        "[[lights]]\ntype = \"directional\"\ndirection = [0.0, 0.0, 2.0]\ncolor = [1.0, 0.5, 1.0]\nintensity = 0.5",
    );
    for (scene, scale) in [(&point, [1.0, 1.0, 1.0]), (&directional, [0.5, 0.25, 0.5])] {
        let (gpu, cpu) = common::render_both(&mut session, scene);
        let expected = [0, 1, 2].map(|i| ALBEDO[i] * scale[i]);
        assert_close(
            rgb(&gpu, 16, 16),
            expected,
            2e-3,
            "GPU at the sub-light point",
        );
        assert_close(
            rgb(&cpu, 16, 16),
            expected,
            2e-3,
            "CPU at the sub-light point",
        );
        assert!(common::agreement(&gpu, &cpu, &["R", "G", "B", "A", "steps.Y"], 1e-3) >= 0.995);
    }
    // Everywhere on the sphere, the directional light gives albedo * I * n.l.
    let frame = session
        .renderer
        .render(&directional, &AovSet::all())
        .unwrap()
        .frame;
    let mut hits = 0;
    for y in 0..33 {
        for x in 0..33 {
            if pixel(&frame, "A", x, y) == 1.0 {
                hits += 1;
                let n_dot_l = -pixel(&frame, "N.Z", x, y);
                let expected = [0.4 * n_dot_l, 0.125 * n_dot_l, 0.125 * n_dot_l];
                assert_close(rgb(&frame, x, y), expected, 1e-3, "Lambert");
            }
        }
    }
    assert!(hits > 100, "{hits} hits");
    common::assert_validation_clean(&session);
}

/// A lit scene that names no light gets a sun and a sky: the centre of a
/// sphere seen head-on is Lambert's term of the sun plus the sky's ambient,
/// GPU and CPU alike, where it once was lit by the tutorial's light below
/// and nearly black; a scene with lights of its own keeps them.
#[test]
fn a_lit_scene_without_lights_gets_a_sun_and_a_sky() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = lit_sphere("", "");
    let file = scene.file();
    assert!(file.lights.is_empty());
    let sun = file.lights_in_use()[0].clone();
    assert_eq!(sun.kind, vkmarch::scene::LightKind::Directional);
    assert_eq!(file.ambient_in_use(), vkmarch::scene::DEFAULT_SKY);
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    // The normal at the centre is (0, 0, -1); the sun's rays travel along
    // its direction, so it lights the surface by -n . d.
    let direction = glam::Vec3::from(sun.direction.unwrap()).normalize();
    let lambert = glam::Vec3::new(0.0, 0.0, -1.0).dot(-direction).max(0.0);
    let expected = [0, 1, 2].map(|i| {
        ALBEDO[i] * (sun.color[i] * sun.intensity * lambert + vkmarch::scene::DEFAULT_SKY[i])
    });
    for frame in [&gpu, &cpu] {
        assert_close(rgb(frame, 16, 16), expected, 2e-3, "the sphere's centre");
        // Lit from above: its top brighter than its bottom, which the sky lights.
        let (top, bottom) = (rgb(frame, 16, 7)[0], rgb(frame, 16, 25)[0]);
        assert!(top > bottom + 0.1, "top {top}, bottom {bottom}");
        assert!(bottom > 0.05, "the sky lights the bottom: {bottom}");
    }
    let own = lit_sphere(
        "",
        "[[lights]]\nposition = [0.0, 0.0, -3.0]\nintensity = 4.0",
    );
    assert_eq!(own.file().lights_in_use().len(), 1);
    assert_eq!(own.file().ambient_in_use(), [0.0; 3]);
    common::assert_validation_clean(&session);
}

#[test]
fn specular_peaks_where_the_half_vector_is_the_normal() {
    let Some(mut session) = common::session() else {
        return;
    };
    // Light along the view: at the centre h = n, so the lobe is `specular`.
    let scene = lit_sphere(
        "specular = 0.5\nexponent = 20.0",
        "[[lights]]\ntype = \"directional\"\ndirection = [0.0, 0.0, 1.0]",
    );
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let expected = ALBEDO.map(|a| a + 0.5);
    assert_close(rgb(&gpu, 16, 16), expected, 2e-3, "GPU highlight");
    assert_close(rgb(&cpu, 16, 16), expected, 2e-3, "CPU highlight");
    // Off the peak the lobe falls: a pixel halfway out is below the diffuse
    // term plus half the lobe.
    assert!(rgb(&gpu, 24, 16)[0] < 0.8 + 0.25);
    assert!(common::agreement(&gpu, &cpu, &["R", "G", "B"], 1e-3) >= 0.995);
    common::assert_validation_clean(&session);
}

/// A floor (object 0) with a sphere of radius 0.5 floating at height 1.5
/// above the origin (object 1), lit straight from above.
fn floating_sphere(shadows: &str) -> Scene {
    common::scene_from(&format!(
        "version = 1\n[render]\nwidth = 64\nheight = 48\nmax_steps = 200\nmax_distance = 50.0\n\
         [camera]\ntype = \"look-at\"\nposition = [2.5, 4.0, -4.0]\ntarget = [0.0, 0.3, 0.0]\nfov = 50.0\n\
         [shading]\nmodel = \"lit\"\nambient = [0.1, 0.1, 0.1]\nshadows = {shadows}\n\
         [[lights]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\n\
         [object]\ntype = \"union\"\nchildren = [\
         {{ type = \"plane\", normal = [0.0, 1.0, 0.0], offset = 0.0 }}, \
         {{ type = \"sphere\", radius = 0.5, center = [0.0, 1.5, 0.0] }}]\n"
    ))
}

/// (horizontal distance from the sphere's axis, pixel index) of every floor hit.
fn floor_pixels(frame: &Frame) -> Vec<(f32, usize)> {
    let object = frame.channel("object.Y").unwrap();
    let (px, pz) = (frame.channel("P.X").unwrap(), frame.channel("P.Z").unwrap());
    (0..frame.pixel_count())
        .filter(|&i| object[i] == 0.0)
        .map(|i| ((px[i] * px[i] + pz[i] * pz[i]).sqrt(), i))
        .collect()
}

#[test]
fn hard_shadows_fall_exactly_under_the_occluder() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = floating_sphere("{ mode = \"hard\" }");
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    for frame in [&gpu, &cpu] {
        let shadow = frame.channel("shadow.Y").unwrap();
        let red = frame.channel("R").unwrap();
        let (mut umbra, mut lit) = (0, 0);
        for (r, i) in floor_pixels(frame) {
            if r < 0.45 {
                umbra += 1;
                assert_eq!(shadow[i], 0.0, "under the sphere at r = {r}");
                // Only the ambient light reaches it: 0.1 * albedo 1.
                assert!((red[i] - 0.1).abs() < 1e-4, "{}", red[i]);
            } else if r > 0.55 {
                lit += 1;
                assert_eq!(shadow[i], 1.0, "in the open at r = {r}");
                assert!((red[i] - 1.1).abs() < 2e-3, "{}", red[i]);
            }
        }
        assert!(umbra >= 20 && lit >= 500, "{umbra} shadowed, {lit} lit");
    }
    assert!(common::agreement(&gpu, &cpu, &["shadow.Y", "shadow_steps.Y", "R"], 1e-3) >= 0.995);
    common::assert_validation_clean(&session);
}

#[test]
fn soft_shadows_have_a_penumbra_and_count_their_steps() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = floating_sphere("{ mode = \"soft\", sharpness = 4.0 }");
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let shadow = gpu.channel("shadow.Y").unwrap();
    let steps = gpu.channel("shadow_steps.Y").unwrap();
    let mut penumbra = 0;
    for (r, i) in floor_pixels(&gpu) {
        if r < 0.45 {
            assert_eq!(shadow[i], 0.0, "umbra at r = {r}");
        } else if r > 3.0 {
            assert_eq!(shadow[i], 1.0, "open floor at r = {r}");
        } else if r > 0.6 && r < 1.2 && shadow[i] > 0.05 && shadow[i] < 0.95 {
            penumbra += 1;
        }
        assert!(steps[i] >= 1.0 && steps[i] <= 64.0 && steps[i].fract() == 0.0);
    }
    assert!(penumbra >= 20, "{penumbra} penumbra pixels");
    assert!(
        common::agreement(
            &gpu,
            &cpu,
            &["shadow.Y", "shadow_steps.Y", "R", "G", "B"],
            1e-3
        ) >= 0.995
    );
    common::assert_validation_clean(&session);
}

#[test]
fn occlusion_darkens_the_corner_by_the_analytic_amount() {
    let Some(mut session) = common::session() else {
        return;
    };
    // A floor meeting a wall at x = 1; AO with 5 taps up to 0.5. The
    // analytic values hold for hits on the floor, within hit_epsilon: no
    // pixel cone, which would stop rays up to half a pixel (here ~0.05) off.
    let scene = common::scene_from(
        "version = 1\n[render]\nwidth = 64\nheight = 48\nmax_steps = 200\nmax_distance = 50.0\npixel_cone = 0.0\n\
         [camera]\ntype = \"look-at\"\nposition = [-3.0, 3.0, -4.0]\ntarget = [0.5, 0.0, 0.0]\nfov = 50.0\n\
         [shading]\nmodel = \"lit\"\nambient = [1.0, 1.0, 1.0]\nao = { taps = 5, radius = 0.5, strength = 1.0 }\n\
         [[lights]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nintensity = 0.0\n\
         [object]\ntype = \"union\"\nchildren = [\
         { type = \"plane\", normal = [0.0, 1.0, 0.0], offset = 0.0 }, \
         { type = \"box\", size = [2.0, 4.0, 20.0], center = [2.0, 0.0, 0.0] }]\n",
    );
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    // Tap i at height h_i = 0.1 (i + 1) sees min(h_i, gap) to the nearest surface.
    let expected = |gap: f32| {
        let occlusion: f32 = (1..=5)
            .map(|i| {
                let h = 0.1 * i as f32;
                ((h - gap.min(h)) / h).clamp(0.0, 1.0)
            })
            .sum();
        1.0 - occlusion / 5.0
    };
    for frame in [&gpu, &cpu] {
        let ao = frame.channel("ao.Y").unwrap();
        let object = frame.channel("object.Y").unwrap();
        let (px, pz) = (frame.channel("P.X").unwrap(), frame.channel("P.Z").unwrap());
        let (mut corner, mut open) = (0, 0);
        for i in 0..frame.pixel_count() {
            if object[i] != 0.0 || pz[i].abs() > 5.0 {
                continue;
            }
            let gap = 1.0 - px[i];
            if gap > 0.02 && gap < 0.45 {
                corner += 1;
                assert!(ao[i] < 0.99, "gap {gap}: {}", ao[i]);
            }
            if gap > 0.02 {
                assert!(
                    (ao[i] - expected(gap)).abs() < 0.02,
                    "gap {gap}: {} vs {}",
                    ao[i],
                    expected(gap)
                );
            }
            if gap > 0.6 {
                open += 1;
                assert!(ao[i] > 0.999, "open floor: {}", ao[i]);
            }
        }
        assert!(corner >= 20 && open >= 200, "{corner} corner, {open} open");
    }
    assert!(common::agreement(&gpu, &cpu, &["ao.Y", "R"], 1e-3) >= 0.995);
    common::assert_validation_clean(&session);
}

/// An orthographic view of a box whose face at x = -0.0625 passes through
/// the centres of pixel column 8 of a 16x16 image, covering the columns to
/// its right (looking down +z, world -x is on the image's right).
fn half_covered(sampling: &str) -> Scene {
    common::scene_from(&format!(
        "version = 1\n[render]\nwidth = 16\nheight = 16\nmax_steps = 64\n{sampling}\n\
         [camera]\ntype = \"orthographic\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nheight = 2.0\n\
         [shading]\nmodel = \"flat\"\n\
         [object]\ntype = \"box\"\nsize = [4.0, 4.0, 1.0]\ncenter = [-2.0625, 0.0, 0.0]\n"
    ))
}

#[test]
fn supersampling_filters_coverage_and_keeps_the_primary_steps() {
    let Some(mut session) = common::session() else {
        return;
    };
    let single = session
        .renderer
        .render(&half_covered(""), &AovSet::all())
        .unwrap()
        .frame;
    let boxed = half_covered("spp = 16");
    let (gpu, cpu) = common::render_both(&mut session, &boxed);
    let gaussian = session
        .renderer
        .render(
            &half_covered("spp = 16\nfilter = \"gaussian\""),
            &AovSet::all(),
        )
        .unwrap()
        .frame;
    for y in 0..16 {
        // 4x4 strata: two columns of samples either side of the edge.
        for frame in [&gpu, &cpu] {
            assert!((pixel(frame, "A", 8, y) - 0.5).abs() <= 1.0 / 16.0);
            assert_eq!(pixel(frame, "A", 6, y), 0.0);
            assert_eq!(pixel(frame, "A", 10, y), 1.0);
        }
        // Gaussian weights at jittered positions are noisier than counts.
        let a = pixel(&gaussian, "A", 8, y);
        assert!((a - 0.5).abs() < 0.2, "gaussian {a}");
        let left = pixel(&gaussian, "A", 7, y);
        assert!(left < 0.5, "{left}");
        assert_eq!(pixel(&gaussian, "A", 5, y), 0.0);
    }
    let column_mean = |x| (0..16).map(|y| pixel(&gaussian, "A", x, y)).sum::<f32>() / 16.0;
    assert!((column_mean(8) - 0.5).abs() < 0.06, "{}", column_mean(8));
    // The 3-pixel Gaussian reaches one pixel further either way.
    assert!(column_mean(7) > 0.0 && column_mean(9) < 1.0);
    // Every AOV but the beauty is the centre ray's, as without supersampling.
    for channel in ["steps.Y", "Z", "N.X", "P.X", "object.Y", "termination.Y"] {
        assert_eq!(gpu.channel(channel), single.channel(channel), "{channel}");
    }
    let mean = gpu.channel("steps_mean.Y").unwrap();
    let max = gpu.channel("steps_max.Y").unwrap();
    assert!(mean
        .iter()
        .zip(max)
        .all(|(m, x)| m <= x && x.fract() == 0.0));
    assert!(mean.iter().any(|m| m.fract() != 0.0), "a mean of counts");
    assert!(
        common::agreement(&gpu, &cpu, &["R", "A", "steps_mean.Y", "steps_max.Y"], 1e-3) >= 0.995
    );
    common::assert_validation_clean(&session);
}

#[test]
fn every_feature_together_matches_the_cpu_and_renders_the_same_bits() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 64.into()), ("render.height", 36.into())])
        .unwrap();
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B", "A"], 2e-3);
    let steps = common::agreement(&gpu, &cpu, &["steps.Y", "shadow_steps.Y"], 0.0);
    let lighting = common::agreement(&gpu, &cpu, &["shadow.Y", "ao.Y"], 1e-3);
    eprintln!("lit example: beauty {beauty:.4}, steps {steps:.4}, shadow/ao {lighting:.4}");
    assert!(beauty >= 0.99 && steps >= 0.99 && lighting >= 0.99);

    // Bit-identical again, and with tiles that cut the image differently:
    // the sample pattern depends on the pixel, not on the tile.
    let again = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    assert_eq!(gpu, again);
    let mut tiled = common::session_with(RenderOptions {
        tile: Some(vkmarch::render::TileSize::square(7)),
        ..RenderOptions::default()
    })
    .unwrap();
    let tiled_frame = tiled.renderer.render(&scene, &AovSet::all()).unwrap().frame;
    assert_eq!(gpu, tiled_frame);
    common::assert_validation_clean(&session);
    common::assert_validation_clean(&tiled);
    drop::<Session>(tiled);
}

#[test]
fn fog_and_the_background_gradient_have_their_closed_forms() {
    let Some(mut session) = common::session() else {
        return;
    };
    // Flat colour c, the centre ray hitting at distance 4; misses elsewhere.
    let scene = common::scene_from(
        "version = 1\n[render]\nwidth = 33\nheight = 21\nmax_steps = 64\n\
         [camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 20.0\n\
         [shading]\nmodel = \"flat\"\ncolor = [1.0, 0.5, 0.0]\nbackground = [0.0, 0.2, 0.4]\nbackground_top = [1.0, 0.6, 0.0]\n\
         fog = { color = [0.2, 0.4, 0.8], density = 0.25 }\n\
         [object]\ntype = \"sphere\"\nradius = 1.0\n",
    );
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let keep = (-0.25f32 * 4.0).exp();
    let fogged = [0, 1, 2].map(|i| [0.2, 0.4, 0.8][i] * (1.0 - keep) + [1.0, 0.5, 0.0][i] * keep);
    for frame in [&gpu, &cpu] {
        assert_close(rgb(frame, 16, 10), fogged, 1e-3, "fogged hit");
        // Misses: bottom colour at the bottom edge, top colour at the top,
        // linear in between (sampled at the row's centre).
        for y in [0, 10, 20] {
            let v = 1.0 - (y as f32 + 0.5) / 21.0;
            let expected =
                [0, 1, 2].map(|i| [0.0, 0.2, 0.4][i] * (1.0 - v) + [1.0, 0.6, 0.0][i] * v);
            assert_close(rgb(frame, 0, y), expected, 1e-5, "gradient");
            // A drawn background is opaque.
            assert_eq!(pixel(frame, "A", 0, y), 1.0);
        }
    }
    common::assert_validation_clean(&session);
}
