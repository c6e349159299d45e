//! The GPU kernel against the CPU reference tracer and against analytic
//! answers: ray-sphere depth, sphere normals, row order, tiling, for the
//! exact and the enhanced tracer.

mod common;

use glam::{Vec2, Vec3};
use vkmarch::cpu;
use vkmarch::film::{Aov, AovSet, Termination};
use vkmarch::render::RenderOptions;
use vkmarch::scene::{Scene, Tracer};

// The tutorial's 32 steps, said since the default is 256: a ray grazing
// the sphere within hit_epsilon has the steps to hit it, where the
// analytic test below says it misses.
const SPHERE: &str = r#"
version = 1
[render]
width = 256
height = 160
max_steps = 32
[shading]
model = "normals"
[object]
type = "sphere"
center = [0.2, -0.1, 0.5]
radius = 1.2
"#;

fn all_channels() -> Vec<&'static str> {
    Aov::ALL
        .iter()
        .flat_map(|a| a.channels().iter().copied())
        .collect()
}

#[test]
fn gpu_matches_cpu_reference_on_every_aov() {
    let Some(mut session) = common::session() else {
        return;
    };
    for (name, text) in [
        ("sphere", SPHERE.to_owned()),
        (
            "displaced",
            std::fs::read_to_string(common::repo_path("examples/seed/displaced.toml")).unwrap(),
        ),
    ] {
        let scene = common::scene_from(&text);
        let gpu = session.renderer.render(&scene, &AovSet::all()).unwrap();
        let cpu = cpu::render(&scene, &AovSet::all(), 0).unwrap();
        let steps = common::agreement(&gpu.frame, &cpu, &["steps.Y", "termination.Y"], 0.0);
        let beauty = common::agreement(&gpu.frame, &cpu, &["R", "G", "B", "A"], 1e-3);
        let everything = common::agreement(&gpu.frame, &cpu, &all_channels(), 1e-3);
        eprintln!("{name}: steps {steps:.6}, beauty {beauty:.6}, all channels {everything:.6}");
        assert!(steps >= 0.999, "{name}: step counts agree on {steps}");
        assert!(beauty >= 0.999, "{name}: beauty agrees on {beauty}");
        assert!(everything >= 0.99, "{name}: all AOVs agree on {everything}");
        assert_eq!(
            gpu.summary,
            vkmarch::stats::TraceSummary::from_planes(
                gpu.frame.channel("steps.Y").unwrap(),
                gpu.frame.channel("termination.Y").unwrap()
            )
        );
    }
    common::assert_validation_clean(&session);
}

/// SPHERE marched by the tutorial's loop, whose hits are within
/// hit_epsilon of the surface.
fn exact_sphere() -> String {
    SPHERE.replace("[shading]", "tracer = \"exact\"\n[shading]")
}

#[test]
fn depth_and_normals_match_the_analytic_sphere() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::scene_from(&exact_sphere());
    let frame = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    let (w, h) = (scene.width(), scene.height());
    let centre = Vec3::new(0.2, -0.1, 0.5);
    let radius = 1.2f32;
    let ro = Vec3::new(0.0, 0.0, -5.0);
    let (mut checked, mut hits_expected) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let uv: Vec2 = cpu::pixel_uv(x, y, w, h);
            let rd = uv.extend(1.0);
            // |ro + t rd - c|^2 = r^2, nearest root.
            let oc = ro - centre;
            let (a, b, c) = (rd.dot(rd), 2.0 * oc.dot(rd), oc.dot(oc) - radius * radius);
            let disc = b * b - 4.0 * a * c;
            let termination = Termination::from_code(frame.channel("termination.Y").unwrap()[i]);
            if disc < 0.0 {
                assert_ne!(
                    termination,
                    Some(Termination::Hit),
                    "pixel {x},{y} hit nothing"
                );
                continue;
            }
            let t = (-b - disc.sqrt()) / (2.0 * a);
            // Away from the silhouette, where sphere tracing converges quickly.
            let hit = ro + t * rd;
            let cos = (hit - centre).normalize().dot(-rd.normalize());
            if cos < 0.3 {
                continue;
            }
            hits_expected += 1;
            assert_eq!(termination, Some(Termination::Hit), "pixel {x},{y}");
            let depth = frame.channel("Z").unwrap()[i];
            // The march stops within epsilon / cos of the surface, along the ray.
            // With the tutorial's unnormalized rd every step moves |rd| * d in the
            // world, so it may also overshoot, by at most t (|rd| - 1) |rd|.
            let overshoot = t * (rd.length() - 1.0) * rd.length();
            let tolerance = (0.001 / cos + overshoot) * rd.z / rd.length() + 1e-4;
            assert!(
                (depth - t * rd.z).abs() <= tolerance,
                "pixel {x},{y}: depth {depth} vs {}, residual {}, t {}",
                t * rd.z,
                frame.channel("residual.Y").unwrap()[i],
                frame.channel("t.Y").unwrap()[i]
            );
            let position = Vec3::new(
                frame.channel("P.X").unwrap()[i],
                frame.channel("P.Y").unwrap()[i],
                frame.channel("P.Z").unwrap()[i],
            );
            let off_surface = (position - centre).length() - radius;
            assert!(
                (-overshoot - 1e-5..0.001 + 1e-5).contains(&off_surface),
                "pixel {x},{y}: {off_surface} off the surface"
            );
            let normal = Vec3::new(
                frame.channel("N.X").unwrap()[i],
                frame.channel("N.Y").unwrap()[i],
                frame.channel("N.Z").unwrap()[i],
            );
            // The sphere's normal at the point where the march stopped.
            let expected = (position - centre).normalize();
            assert!(
                (normal - expected).length() < 1e-3,
                "pixel {x},{y}: {normal} vs {expected}"
            );
            assert_eq!(frame.channel("object.Y").unwrap()[i], 0.0);
            checked += 1;
        }
    }
    assert!(
        checked > 1000 && checked == hits_expected,
        "{checked} pixels checked"
    );
    common::assert_validation_clean(&session);
}

#[test]
fn enhanced_gpu_matches_cpu_reference() {
    let Some(mut session) = common::session() else {
        return;
    };
    let displaced = common::load_scene("examples/seed/displaced.toml")
        .with_values(&[("render.tracer", "enhanced".into())])
        .unwrap();
    for (name, scene) in [
        (
            "fifty-blend",
            common::load_scene("examples/fifty-blend.toml"),
        ),
        (
            "twisted-column",
            common::load_scene("examples/twisted-column.toml"),
        ),
        ("displaced, enhanced", displaced),
    ] {
        let scene = scene
            .with_values(&[("render.width", 160.into()), ("render.height", 120.into())])
            .unwrap();
        assert_eq!(scene.file().render.tracer, Tracer::Enhanced, "{name}");
        let (gpu, cpu) = common::render_both(&mut session, &scene);
        let steps = common::agreement(&gpu, &cpu, &["steps.Y", "termination.Y"], 0.0);
        let depth = common::agreement(&gpu, &cpu, &["Z"], 1e-3);
        let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B", "A"], 1e-3);
        // A miss ends past t = 1000, where the two fields' last bits have
        // added up to more than 1e-3 in t and the residual (for the exact
        // loop too): those two are left out.
        let channels: Vec<&str> = all_channels()
            .into_iter()
            .filter(|c| !["t.Y", "residual.Y"].contains(c))
            .collect();
        let everything = common::agreement(&gpu, &cpu, &channels, 1e-3);
        eprintln!("{name}: steps {steps:.6}, depth {depth:.6}, beauty {beauty:.6}, other channels {everything:.6}");
        assert!(steps >= 0.999, "{name}: step counts agree on {steps}");
        assert!(depth >= 0.999, "{name}: depths agree on {depth}");
        assert!(beauty >= 0.999, "{name}: beauty agrees on {beauty}");
        assert!(everything >= 0.99, "{name}: all AOVs agree on {everything}");
    }
    common::assert_validation_clean(&session);
}

/// The nearest root t of |ro + t rd - centre| = radius, if the ray meets
/// the sphere, else the ray's closest approach to the surface (world units)
/// and the t it happens at.
fn ray_sphere(ro: Vec3, rd: Vec3, centre: Vec3, radius: f32) -> Result<f32, (f32, f32)> {
    let oc = ro - centre;
    let (a, b, c) = (rd.dot(rd), 2.0 * oc.dot(rd), oc.dot(oc) - radius * radius);
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        let t = -oc.dot(rd) / a;
        return Err(((oc + t * rd).length() - radius, t));
    }
    Ok((-b - disc.sqrt()) / (2.0 * a))
}

#[test]
fn enhanced_hits_the_analytic_sphere_within_its_threshold() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::scene_from(SPHERE)
        .with_values(&[("render.pixel_cone", 1.0.into())])
        .unwrap();
    assert_eq!(scene.file().render.tracer, Tracer::Enhanced);
    // 256x160 tutorial camera: half a pixel is 1 / 256 at t = 1.
    assert_eq!(scene.hit_cone(), 1.0 / 256.0);
    let frame = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    let channel = |name: &str, i: usize| frame.channel(name).unwrap()[i];
    let (w, h) = (scene.width(), scene.height());
    let centre = Vec3::new(0.2, -0.1, 0.5);
    let radius = 1.2f32;
    let ro = Vec3::new(0.0, 0.0, -5.0);
    let (mut checked, mut widened) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let rd = cpu::pixel_uv(x, y, w, h).extend(1.0);
            let termination = Termination::from_code(channel("termination.Y", i));
            let t = match ray_sphere(ro, rd, centre, radius) {
                Ok(t) => t,
                Err((gap, at)) => {
                    // A miss may hit within the pixel's cone, never further.
                    if termination == Some(Termination::Hit) {
                        assert!(
                            gap < 0.001f32.max(scene.hit_cone() * 1.5 * at),
                            "pixel {x},{y}: {gap} off"
                        );
                        widened += 1;
                    }
                    continue;
                }
            };
            let hit = ro + t * rd;
            let cos = (hit - centre).normalize().dot(-rd.normalize());
            if cos < 0.3 {
                continue;
            }
            assert_eq!(termination, Some(Termination::Hit), "pixel {x},{y}");
            // The threshold the march stopped under, and the same tolerance
            // as the exact loop's with it in place of hit_epsilon.
            let threshold = channel("eps.Y", i);
            assert_eq!(
                threshold,
                0.001f32.max(scene.hit_cone() * channel("t.Y", i))
            );
            let overshoot = t * (rd.length() - 1.0) * rd.length();
            let tolerance = (threshold / cos + overshoot) * rd.z / rd.length() + 1e-4;
            let depth = channel("Z", i);
            assert!(
                (depth - t * rd.z).abs() <= tolerance,
                "pixel {x},{y}: depth {depth} vs {}",
                t * rd.z
            );
            let position = Vec3::new(channel("P.X", i), channel("P.Y", i), channel("P.Z", i));
            let off_surface = (position - centre).length() - radius;
            assert!(
                (-overshoot - 1e-5..threshold + 1e-5).contains(&off_surface),
                "pixel {x},{y}: {off_surface} off the surface"
            );
            let normal = Vec3::new(channel("N.X", i), channel("N.Y", i), channel("N.Z", i));
            let expected = (position - centre).normalize();
            assert!((normal - expected).length() < 1e-3, "pixel {x},{y}");
            checked += 1;
        }
    }
    eprintln!("{checked} hits checked, {widened} misses hit within the cone");
    assert!(checked > 1000, "{checked} pixels checked");
    assert!(widened > 0);
    common::assert_validation_clean(&session);
}

#[test]
fn misses_hold_the_documented_fill_values() {
    let Some(mut session) = common::session() else {
        return;
    };
    let enhanced = common::scene_from(SPHERE);
    let exact = enhanced
        .clone()
        .with_values(&[("render.tracer", "exact".into())])
        .unwrap();
    for scene in [&exact, &enhanced] {
        let frame = session
            .renderer
            .render(scene, &AovSet::all())
            .unwrap()
            .frame;
        assert_eq!(frame.channel("termination.Y").unwrap()[0], 0.0);
        assert_eq!(
            frame.channel("Z").unwrap()[0],
            vkmarch::scene::DEFAULT_MISS_DEPTH
        );
        assert_eq!(frame.channel("object.Y").unwrap()[0], -1.0);
        assert_eq!(frame.channel("A").unwrap()[0], 0.0);
        for name in ["N.X", "N.Y", "N.Z", "P.X", "P.Y", "P.Z", "R", "G", "B"] {
            assert_eq!(frame.channel(name).unwrap()[0], 0.0, "{name}");
        }
        assert!(frame.channel("residual.Y").unwrap()[0] > 0.0);
    }
    // The top-left corner ray misses: with the exact loop t passes
    // max_distance; the enhanced tracer's ray misses the sphere's bound and
    // evaluates nothing, its residual the gap between ray and bound.
    let mut corner = |scene: &Scene, name: &str| {
        let frame = session
            .renderer
            .render(scene, &AovSet::all())
            .unwrap()
            .frame;
        frame.channel(name).unwrap()[0]
    };
    assert!(corner(&exact, "t.Y") > 1000.0);
    assert_eq!(corner(&enhanced, "t.Y"), 0.0);
    assert_eq!(corner(&enhanced, "steps.Y"), 0.0);
    let (ro, rd) = vkmarch::cpu::primary_ray(&enhanced, 0, 0);
    let (centre, radius) = enhanced.march_bound().unwrap();
    let oc = ro - centre;
    let gap = (oc - rd * oc.dot(rd) / rd.dot(rd)).length() - radius;
    assert!((corner(&enhanced, "residual.Y") - gap).abs() < 1e-4);
    common::assert_validation_clean(&session);
}

#[test]
fn row_zero_is_the_top_of_the_image() {
    let Some(mut session) = common::session() else {
        return;
    };
    // Shift the sphere up, to a centre at uv.y = 3 / 10: only upper rows see it.
    let scene = common::scene_from(
        &SPHERE.replace("center = [0.2, -0.1, 0.5]", "center = [0.0, 3.0, 5.0]"),
    );
    let frame = session
        .renderer
        .render(&scene, &AovSet::new([Aov::Beauty]))
        .unwrap()
        .frame;
    let alpha = frame.channel("A").unwrap();
    let w = frame.width as usize;
    let rows_hit: Vec<usize> = (0..frame.height as usize)
        .filter(|y| alpha[y * w..(y + 1) * w].contains(&1.0))
        .collect();
    assert!(!rows_hit.is_empty());
    assert!(
        rows_hit.iter().all(|&y| y < frame.height as usize / 2),
        "{rows_hit:?}"
    );
    let mean_row = rows_hit.iter().sum::<usize>() as f64 / rows_hit.len() as f64;
    let expected_row = (1.0 - 0.3) / 2.0 * f64::from(frame.height);
    assert!(
        (mean_row - expected_row).abs() < 3.0,
        "rows centred on {mean_row}, expected {expected_row}"
    );
}

#[test]
fn tile_size_does_not_change_a_single_bit() {
    let Some(mut whole) = common::session() else {
        return;
    };
    let Some(mut tiled) = common::session_with(RenderOptions {
        tile: Some(vkmarch::render::TileSize::square(24)),
        ..RenderOptions::default()
    }) else {
        return;
    };
    let scene = common::load_scene("examples/seed/displaced.toml")
        .with_values(&[("render.width", 203.into()), ("render.height", 117.into())])
        .unwrap();
    let a = whole.renderer.render(&scene, &AovSet::all()).unwrap();
    let b = tiled.renderer.render(&scene, &AovSet::all()).unwrap();
    assert_eq!(a.timings.tiles, 1);
    assert_eq!(b.timings.tiles, 9 * 5);
    assert!(a.frame == b.frame, "tiled and untiled frames differ");
    common::assert_validation_clean(&whole);
    common::assert_validation_clean(&tiled);
}

#[test]
fn only_requested_aovs_are_returned() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::scene_from(SPHERE);
    let aovs = AovSet::parse_list("steps,depth", &AovSet::all()).unwrap();
    let rendered = session.renderer.render(&scene, &aovs).unwrap();
    let names: Vec<_> = rendered.frame.named_channels().map(|(n, _)| n).collect();
    assert_eq!(names, ["steps.Y", "Z"]);
    assert!(rendered.summary.hits > 0);
}

#[test]
fn gpu_timestamps_are_reported() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::scene_from(SPHERE);
    let rendered = session.renderer.render(&scene, &AovSet::all()).unwrap();
    if session.renderer.device().info().timestamp_valid_bits > 0 {
        let gpu = rendered.timings.gpu.expect("timestamps supported");
        assert!(gpu > std::time::Duration::ZERO && gpu <= rendered.timings.total);
    }
}

/// The cross-device tolerance `vkmarch compare` checks (RELIABILITY.md)
/// holds between the GPU and the CPU reference, the most different
/// "device" there is, on scenes of every kind of shading.
#[test]
fn gpu_and_cpu_reference_agree_within_the_cross_device_tolerance() {
    let Some(mut session) = common::session() else {
        return;
    };
    let tolerance = vkmarch::compare::Tolerance::default();
    for example in [
        "examples/seed/displaced.toml",
        "examples/lit.toml",
        "examples/smooth-blob.toml",
        "examples/csg-classic.toml",
        "examples/twisted-column.toml",
    ] {
        let scene = common::load_scene(example)
            .with_values(&[("render.width", 96.into()), ("render.height", 64.into())])
            .unwrap();
        let gpu = session.renderer.render(&scene, &AovSet::all()).unwrap();
        let cpu = cpu::render(&scene, &AovSet::all(), 0).unwrap();
        let agreement = vkmarch::compare::frame_agreement(&gpu.frame, &cpu, &tolerance).unwrap();
        eprintln!("{example}: {agreement:?}");
        assert!(agreement.within(&tolerance), "{example}: {agreement:?}");
    }
    common::assert_validation_clean(&session);
}

/// The frame's step summary (mean and most steps, hits, rays out of steps)
/// equals the CPU reference's, counted from its planes, whatever AOVs are
/// asked for: with only the beauty requested and with every AOV, on tiles
/// that the workgroups do not divide evenly.
#[test]
fn the_step_summary_is_the_cpu_references_with_or_without_aovs() {
    let Some(mut session) = common::session_with(RenderOptions {
        tile: Some(vkmarch::render::TileSize {
            width: 20,
            height: 13,
        }),
        ..RenderOptions::default()
    }) else {
        return;
    };
    for path in ["examples/lit.toml", "examples/seed/displaced.toml"] {
        // Few steps, so that some rays run out of them.
        let scene = common::load_scene(path)
            .with_values(&[("render.width", 45.into()), ("render.height", 31.into())])
            .unwrap()
            .with_overrides(&["render.max_steps=24".parse().unwrap()])
            .unwrap();
        let cpu = cpu::render(&scene, &AovSet::all(), 0).unwrap();
        let expected = vkmarch::stats::TraceSummary::from_planes(
            cpu.channel("steps.Y").unwrap(),
            cpu.channel("termination.Y").unwrap(),
        );
        assert!(
            expected.out_of_steps > 0 && expected.hits > 0,
            "{path}: {expected:?}"
        );
        for aovs in [AovSet::new([Aov::Beauty]), AovSet::all()] {
            let gpu = session.renderer.render(&scene, &aovs).unwrap();
            assert_eq!(gpu.summary, expected, "{path} with {aovs:?}");
        }
    }
    common::assert_validation_clean(&session);
}
