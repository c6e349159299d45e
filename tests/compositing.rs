//! Files a compositor can trust: a right-handed world whose cameras agree
//! with `gluLookAt`, EXR camera matrices that rebuild a proper rotation,
//! UTF-8 text everywhere, Cryptomatte by name, premultiplied alpha, finite
//! depth on misses and OpenEXR's standard attributes.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use exr::prelude::*;
use glam::camera::rh::{proj::opengl, view::look_at_mat4};
use glam::{Mat3, Mat4, Vec3, Vec4};
use vkmarch::cryptomatte;
use vkmarch::film::{Aov, AovSet, Frame};
use vkmarch::job::RenderRequest;

/// Two balls on the world's x axis, +x first (object 0), seen by `camera`.
fn two_balls(camera: &str) -> String {
    format!(
        "version = 1\n[render]\nwidth = 64\nheight = 48\nmax_steps = 128\n[camera]\n{camera}\n\
         [shading]\nmodel = \"normals\"\n\
         [object]\ntype = \"union\"\nchildren = [\
         {{ type = \"sphere\", name = \"plus_x\", radius = 0.5, center = [1.5, 0.0, 0.0] }}, \
         {{ type = \"sphere\", name = \"minus_x\", radius = 0.5, center = [-1.5, 0.0, 0.0] }}]\n"
    )
}

/// The pixel a clip-space projection puts `p` on, in a `width x height`
/// image with row 0 at the top.
fn pixel_of(view_projection: Mat4, p: Vec3, width: u32, height: u32) -> (u32, u32) {
    let clip = view_projection * p.extend(1.0);
    let ndc = clip.truncate() / clip.w;
    let x = (ndc.x + 1.0) * 0.5 * width as f32;
    let y = (1.0 - ndc.y) * 0.5 * height as f32;
    (x as u32, y as u32)
}

fn object_at(frame: &Frame, (x, y): (u32, u32)) -> f32 {
    frame.channel("object.Y").unwrap()[(y * frame.width + x) as usize]
}

/// gluLookAt's matrix and OpenGL's projections, built by glam, put each
/// ball where the renderer's cameras trace it, on the GPU and the CPU.
#[test]
fn cameras_see_the_world_as_glu_look_at_does() {
    let Some(mut session) = common::session() else {
        return;
    };
    let (eye, target, up) = (Vec3::new(3.0, 2.5, -4.0), Vec3::ZERO, Vec3::Y);
    let view = look_at_mat4(eye, target, up);
    let aspect = 64.0 / 48.0;
    let cases = [
        (
            "type = \"look-at\"\nposition = [3.0, 2.5, -4.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 50.0",
            opengl::perspective(50f32.to_radians(), aspect, 0.1, 100.0) * view,
        ),
        (
            "type = \"orthographic\"\nposition = [3.0, 2.5, -4.0]\ntarget = [0.0, 0.0, 0.0]\nheight = 4.0",
            opengl::orthographic(-2.0 * aspect, 2.0 * aspect, -2.0, 2.0, 0.1, 100.0) * view,
        ),
    ];
    for (camera, view_projection) in cases {
        let scene = common::scene_from(&two_balls(camera));
        let (gpu, cpu) = common::render_both(&mut session, &scene);
        let plus = pixel_of(view_projection, Vec3::new(1.5, 0.0, 0.0), 64, 48);
        let minus = pixel_of(view_projection, Vec3::new(-1.5, 0.0, 0.0), 64, 48);
        // Looking towards +z with +y up, as gluLookAt has it, +x is on the left.
        assert!(plus.0 < 24 && minus.0 > 40, "{camera}: {plus:?} {minus:?}");
        for frame in [&gpu, &cpu] {
            assert_eq!(object_at(frame, plus), 0.0, "{camera}: +x ball at {plus:?}");
            assert_eq!(
                object_at(frame, minus),
                1.0,
                "{camera}: -x ball at {minus:?}"
            );
            // The mirror image of each ball's pixel is empty or the other ball.
            let mirrored = (63 - plus.0, plus.1);
            assert_ne!(object_at(frame, mirrored), 0.0, "{camera}: mirrored");
        }
    }
    common::assert_validation_clean(&session);
}

/// OpenEXR's `worldToCamera` is left-handed (+z along the view): inverted,
/// with z flipped, it is the camera-to-world rotation Nuke and Blender
/// rebuild, a proper rotation equal to gluLookAt's.
#[test]
fn exr_camera_matrices_rebuild_a_proper_rotation() {
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("compositing-matrices");
    let scene = common::scene_from(&two_balls(
        "type = \"look-at\"\nposition = [3.0, 2.5, -4.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 50.0",
    ));
    let request = RenderRequest::new(scene, AovSet::new([Aov::Beauty]), dir.join("m.exr"));
    session.render_to_files(&request).unwrap();
    let image = common::read_exr(&request.exr);
    let attributes = &image.layer_data[0].attributes;
    let world_to_camera = Mat4::from_cols_array(&attributes.world_to_camera.unwrap());
    assert!((Mat3::from_mat4(world_to_camera).determinant() + 1.0).abs() < 1e-5);
    let flip_z = Mat4::from_scale(Vec3::new(1.0, 1.0, -1.0));
    let camera_to_world = world_to_camera.inverse() * flip_z;
    let rotation = Mat3::from_mat4(camera_to_world);
    assert!((rotation.determinant() - 1.0).abs() < 1e-5);
    let expected = look_at_mat4(Vec3::new(3.0, 2.5, -4.0), Vec3::ZERO, Vec3::Y).inverse();
    for (got, want) in camera_to_world
        .to_cols_array()
        .iter()
        .zip(expected.to_cols_array())
    {
        assert!((got - want).abs() < 1e-5, "{camera_to_world} vs {expected}");
    }
    // worldToNDC puts the +x ball's centre on the left half, x right.
    let ndc = Mat4::from_cols_array(&attributes.world_to_normalized_device.unwrap())
        * Vec4::new(1.5, 0.0, 0.0, 1.0);
    assert!(ndc.x / ndc.w < 0.4, "{ndc}");
    common::assert_validation_clean(&session);
}

/// The `cryptomatte/<key>/manifest` of a file's first part, and its channels.
fn manifest_and_channels(path: &Path) -> (String, BTreeMap<String, Vec<f32>>) {
    let image = common::read_exr(path);
    let layer = &image.layer_data[0];
    (
        common::cryptomatte_attribute(layer, "manifest"),
        common::channels_by_name(layer),
    )
}

/// Names beyond ASCII, in objects and in the scene's file name, go through
/// the binary, `inspect` and OpenEXR's own `exrheader` as UTF-8, and the
/// manifest's hashes are those of the pixels' ids.
#[test]
fn text_beyond_ascii_is_utf8_everywhere() {
    if !common::vulkan_available() {
        return;
    }
    let names = ["café", "ραβ", "名前"];
    let dir = common::scratch_dir("compositing-utf8");
    let scene = dir.join("scène.toml");
    std::fs::write(
        &scene,
        format!(
            "version = 1\n[render]\nwidth = 48\nheight = 24\nmax_steps = 96\n\
             [camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -6.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 40.0\n\
             [object]\ntype = \"union\"\nchildren = [\
             {{ type = \"sphere\", name = \"{}\", radius = 0.6, center = [1.5, 0.0, 0.0] }}, \
             {{ type = \"sphere\", name = \"{}\", radius = 0.6, center = [0.0, 0.0, 0.0] }}, \
             {{ type = \"sphere\", name = \"{}\", radius = 0.6, center = [-1.5, 0.0, 0.0] }}]\n",
            names[0], names[1], names[2]
        ),
    )
    .unwrap();
    let exr = dir.join("名前.exr");
    let binary = env!("CARGO_BIN_EXE_vkmarch");
    common::run_tool(
        Command::new(binary)
            .arg("--validate")
            .arg("render")
            .arg(&scene)
            .arg("-o")
            .arg(&exr)
            .args(["--aov", "beauty,object,cryptomatte"]),
    );
    let (manifest, channels) = manifest_and_channels(&exr);
    let manifest: BTreeMap<String, String> = serde_json::from_str(&manifest).unwrap();
    assert_eq!(manifest.len(), 3, "{manifest:?}");
    let object = &channels["object.Y"];
    for (index, name) in names.iter().enumerate() {
        // The hash of the name's UTF-8 bytes, as the pixels carry it.
        assert_eq!(
            manifest[*name],
            format!("{:08x}", cryptomatte::name_hash(name))
        );
        let id = cryptomatte::name_id(name);
        let covered = (0..object.len())
            .filter(|&i| channels["CryptoObject00.R"][i] == id)
            .inspect(|&i| assert_eq!(object[i], index as f32))
            .count();
        assert!(covered > 10, "{name}: {covered} pixels");
    }
    let image = common::read_exr(&exr);
    match image.layer_data[0]
        .attributes
        .other
        .get(&Text::from("vkmarch/scene"))
    {
        Some(AttributeValue::Text(text)) => assert_eq!(text.as_slice(), "scène.toml".as_bytes()),
        other => panic!("vkmarch/scene: {other:?}"),
    }
    let inspect = common::run_tool(Command::new(binary).arg("inspect").arg(&exr));
    assert!(inspect.contains("scene = scène.toml"), "{inspect}");
    if common::tool_installed("exrheader") {
        let header = common::run_tool(Command::new("exrheader").arg(&exr));
        assert!(header.contains("scène.toml"), "{header}");
        for name in names {
            assert!(header.contains(name), "{name} not in:\n{header}");
        }
    }
}

const TWINS: &str = "version = 1\n[render]\nwidth = 40\nheight = 30\nmax_steps = 128\nspp = 9\n\
    [camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -6.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 30.0\n\
    [shading]\nmodel = \"normals\"\n\
    [object]\ntype = \"union\"\nchildren = [\
    { type = \"sphere\", name = \"FIRST\", radius = 0.8, center = [-0.7, 0.0, 0.0] }, \
    { type = \"box\", name = \"SECOND\", size = [1.0, 1.0, 1.0], center = [0.5, 0.0, 0.3] }, \
    { type = \"sphere\", name = \"solo\", radius = 0.5, center = [0.0, 1.0, 0.5] }]\n";

/// Per pixel: id to coverage over the three Cryptomatte layers.
fn ranks(frame: &Frame, pixel: usize) -> Vec<(f32, f32)> {
    let layer = frame.layer(Aov::Cryptomatte).unwrap();
    (0..layer.channels.len() / 2)
        .map(|r| {
            (
                layer.channels[2 * r][pixel],
                layer.channels[2 * r + 1][pixel],
            )
        })
        .collect()
}

/// Two objects with one name are one matte: their coverage is summed
/// before ranking and the manifest names them once.
#[test]
fn cryptomatte_ranks_names_not_objects() {
    let Some(mut session) = common::session() else {
        return;
    };
    let aovs = AovSet::new([Aov::Beauty, Aov::Cryptomatte]);
    let apart = common::scene_from(&TWINS.replace("FIRST", "left").replace("SECOND", "right"));
    let twins = common::scene_from(&TWINS.replace("FIRST", "twin").replace("SECOND", "twin"));
    let apart_frame = session.renderer.render(&apart, &aovs).unwrap().frame;
    let twins_frame = session.renderer.render(&twins, &aovs).unwrap().frame;
    let cpu_frame = vkmarch::cpu::render(&twins, &aovs, 0).unwrap();
    let (left, right, twin) = (
        cryptomatte::name_id("left"),
        cryptomatte::name_id("right"),
        cryptomatte::name_id("twin"),
    );
    let mut shared = 0;
    for pixel in 0..apart_frame.pixel_count() {
        let apart_ranks = ranks(&apart_frame, pixel);
        let coverage = |ranks: &[(f32, f32)], id: f32| -> f32 {
            ranks.iter().filter(|r| r.0 == id).map(|r| r.1).sum()
        };
        let expected = coverage(&apart_ranks, left) + coverage(&apart_ranks, right);
        for frame in [&twins_frame, &cpu_frame] {
            let twin_ranks = ranks(frame, pixel);
            let ids: Vec<f32> = twin_ranks
                .iter()
                .map(|r| r.0)
                .filter(|id| *id != 0.0)
                .collect();
            let mut unique = ids.clone();
            unique.dedup();
            assert_eq!(ids.len(), unique.len(), "pixel {pixel}: {twin_ranks:?}");
            assert!((coverage(&twin_ranks, twin) - expected).abs() < 1e-5);
            assert!(
                twin_ranks.windows(2).all(|w| w[0].1 >= w[1].1),
                "pixel {pixel}: {twin_ranks:?}"
            );
        }
        if coverage(&apart_ranks, left) > 0.0 && coverage(&apart_ranks, right) > 0.0 {
            shared += 1;
        }
    }
    assert!(shared >= 3, "{shared} pixels see both twins");
    // The manifest: each name once.
    let dir = common::scratch_dir("compositing-twins");
    let request = RenderRequest::new(twins, aovs, dir.join("twins.exr"));
    session.render_to_files(&request).unwrap();
    let (manifest, _) = manifest_and_channels(&request.exr);
    assert_eq!(manifest.matches("\"twin\"").count(), 1, "{manifest}");
    let parsed: BTreeMap<String, String> = serde_json::from_str(&manifest).unwrap();
    assert_eq!(parsed.keys().collect::<Vec<_>>(), ["solo", "twin"]);
    common::assert_validation_clean(&session);
}

const FLAT_SKY: &str = "version = 1\n[render]\nwidth = 40\nheight = 30\nmax_steps = 128\nspp = 9\n\
    [camera]\ntype = \"look-at\"\nposition = [0.0, 1.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 40.0\n\
    [shading]\nmodel = \"normals\"\nbackground = [0.25, 0.5, 0.75]\n\
    [object]\ntype = \"sphere\"\nradius = 1.0\n";

/// A drawn background is opaque; a transparent one leaves misses at RGB 0,
/// A 0, and edges premultiplied: the opaque render is the transparent one
/// over the background.
#[test]
fn beauty_is_premultiplied_over_a_drawn_or_transparent_background() {
    let Some(mut session) = common::session() else {
        return;
    };
    let aovs = AovSet::new([Aov::Beauty, Aov::Termination]);
    let opaque = common::scene_from(FLAT_SKY);
    let transparent = common::scene_from(
        &FLAT_SKY.replace("spp = 9\n", "spp = 9\ntransparent_background = true\n"),
    );
    let background = [0.25f32, 0.5, 0.75];
    for (gpu, label) in [(true, "gpu"), (false, "cpu")] {
        let mut render = |scene| {
            if gpu {
                session.renderer.render(scene, &aovs).unwrap().frame
            } else {
                vkmarch::cpu::render(scene, &aovs, 0).unwrap()
            }
        };
        let (over, under) = (render(&opaque), render(&transparent));
        let alpha = under.channel("A").unwrap();
        assert!(over.channel("A").unwrap().iter().all(|a| *a == 1.0));
        let (mut empty, mut edges) = (0, 0);
        for (c, name) in ["R", "G", "B"].iter().enumerate() {
            let (o, u) = (over.channel(name).unwrap(), under.channel(name).unwrap());
            for i in 0..alpha.len() {
                let composite = u[i] + (1.0 - alpha[i]) * background[c];
                assert!((o[i] - composite).abs() < 1e-5, "{label} {name} {i}");
                if alpha[i] == 0.0 {
                    assert_eq!(u[i], 0.0, "{label} {name} {i}");
                    empty += 1;
                } else if alpha[i] < 1.0 {
                    edges += 1;
                }
            }
        }
        assert!(
            empty > 300 && edges > 30,
            "{label}: {empty} empty, {edges} edge"
        );
    }
    common::assert_validation_clean(&session);
}

/// Misses get a finite depth by default (Blender's 1e10), +inf on request,
/// and position and normal at the origin; `termination.Y` masks them all.
#[test]
fn misses_have_a_finite_depth_and_a_mask() {
    let Some(mut session) = common::session() else {
        return;
    };
    let base = two_balls(
        "type = \"look-at\"\nposition = [0.0, 0.0, -6.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 40.0",
    );
    for (scene, miss) in [
        (base.clone(), 1e10),
        (
            base.replace("max_steps = 128\n", "max_steps = 128\nmiss_depth = inf\n"),
            f32::INFINITY,
        ),
    ] {
        let scene = common::scene_from(&scene);
        let (gpu, cpu) = common::render_both(&mut session, &scene);
        for frame in [gpu, cpu] {
            let termination = frame.channel("termination.Y").unwrap();
            let depth = frame.channel("Z").unwrap();
            let (mut hits, mut misses) = (0, 0);
            for i in 0..depth.len() {
                if termination[i] == 1.0 {
                    hits += 1;
                    assert!(depth[i].is_finite() && depth[i] > 4.0 && depth[i] < 6.5);
                } else {
                    misses += 1;
                    assert_eq!(depth[i], miss, "pixel {i}");
                    for name in ["N.X", "N.Y", "N.Z", "P.X", "P.Y", "P.Z"] {
                        assert_eq!(frame.channel(name).unwrap()[i], 0.0, "{name} {i}");
                    }
                }
            }
            assert!(hits > 50 && misses > 500, "{hits} hits, {misses} misses");
        }
    }
    common::assert_validation_clean(&session);
}

/// OpenEXR's standard attributes say what the camera and the sequence are;
/// the settings are typed; Cryptomatte attributes go only with its channels.
#[test]
fn standard_attributes_describe_the_camera_and_the_sequence() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("compositing-attributes");
    let tutorial = dir.join("tutorial.toml");
    std::fs::write(
        &tutorial,
        "version = 1\n[render]\nwidth = 32\nheight = 16\n[camera]\ntype = \"tutorial\"\nimage_plane = 2.0\n\
         [object]\ntype = \"sphere\"\nradius = 1.0\n",
    )
    .unwrap();
    let binary = env!("CARGO_BIN_EXE_vkmarch");
    common::run_tool(
        Command::new(binary)
            .arg("render")
            .arg(&tutorial)
            .arg("-o")
            .arg(dir.join("f_###.exr"))
            .args([
                "--frames",
                "48..=49",
                "--fps",
                "24",
                "--aov",
                "beauty,steps",
            ])
            .args(["--width", "8", "--height", "4"]),
    );
    let image = common::read_exr(&dir.join("f_049.exr"));
    let shared = &image.attributes;
    let layer = &image.layer_data[0].attributes;
    assert_eq!(layer.frames_per_second, Some((24, 1)));
    let time_code = shared.time_code.expect("a time code");
    assert_eq!(
        (
            time_code.hours,
            time_code.minutes,
            time_code.seconds,
            time_code.frame
        ),
        (0, 0, 2, 1)
    );
    assert_eq!(shared.chromaticities, Some(vkmarch::output::REC709));
    // The tutorial camera: uv over image_plane spans 1 at z = 1, stretched.
    assert!((layer.screen_window_width - 1.0).abs() < 1e-6);
    assert!((shared.pixel_aspect - 0.5).abs() < 1e-6);
    let other = &layer.other;
    assert_eq!(
        other.get(&Text::from("vkmarch/maxSteps")),
        Some(&AttributeValue::I32(
            vkmarch::scene::DEFAULT_MAX_STEPS as i32
        ))
    );
    assert_eq!(
        other.get(&Text::from("vkmarch/time")),
        Some(&AttributeValue::F32(49.0 / 24.0))
    );
    assert!(matches!(
        other.get(&Text::from("vkmarch/tracer")),
        Some(AttributeValue::Text(_))
    ));

    // A still has neither rate nor time code; split files carry
    // Cryptomatte's attributes only beside its channels.
    common::run_tool(
        Command::new(binary)
            .arg("render")
            .arg(&tutorial)
            .arg("-o")
            .arg(dir.join("split.exr"))
            .args(["--aov", "beauty,object,cryptomatte", "--split-aovs"]),
    );
    for (aov, has_manifest) in [("beauty", false), ("object", false), ("cryptomatte", true)] {
        let image = common::read_exr(&dir.join(format!("split.{aov}.exr")));
        let layer = &image.layer_data[0].attributes;
        assert_eq!(layer.frames_per_second, None);
        assert_eq!(image.attributes.time_code, None);
        let cryptomatte_attributes = layer
            .other
            .keys()
            .filter(|key| key.as_slice().starts_with(b"cryptomatte/"))
            .count();
        assert_eq!(
            cryptomatte_attributes,
            if has_manifest { 4 } else { 0 },
            "{aov}"
        );
        assert_eq!(
            image.attributes.chromaticities.is_some(),
            aov == "beauty",
            "{aov}"
        );
    }
}

/// `--transparent-background` and `--miss-depth` override the scene, are
/// recorded in the header, and a bad depth names its flag.
#[test]
fn flags_set_what_misses_hold() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("compositing-flags");
    let scene = dir.join("sky.toml");
    std::fs::write(&scene, FLAT_SKY).unwrap();
    let exr = dir.join("plate.exr");
    let binary = env!("CARGO_BIN_EXE_vkmarch");
    common::run_tool(
        Command::new(binary)
            .arg("render")
            .arg(&scene)
            .arg("-o")
            .arg(&exr)
            .args(["--transparent-background", "--miss-depth", "inf"])
            .args(["--aov", "beauty,depth,termination"]),
    );
    let image = common::read_exr(&exr);
    let layer = &image.layer_data[0];
    let channels = common::channels_by_name(layer);
    let (alpha, red, depth, termination) = (
        &channels["A"],
        &channels["R"],
        &channels["Z"],
        &channels["termination.Y"],
    );
    let misses = (0..alpha.len()).filter(|&i| termination[i] == 0.0).count();
    assert!(misses > 300, "{misses}");
    for i in (0..alpha.len()).filter(|&i| termination[i] == 0.0) {
        assert_eq!(depth[i], f32::INFINITY);
        // With 9 samples an edge pixel's centre may miss while others hit.
        if alpha[i] == 0.0 {
            assert_eq!(red[i], 0.0);
        }
    }
    let other = &layer.attributes.other;
    assert_eq!(
        other.get(&Text::from("vkmarch/missDepth")),
        Some(&AttributeValue::F32(f32::INFINITY))
    );
    assert_eq!(
        other.get(&Text::from("vkmarch/background")),
        Some(&AttributeValue::Text(Text::from("transparent")))
    );
    let output = Command::new(binary)
        .arg("render")
        .arg(&scene)
        .arg("-o")
        .arg(dir.join("bad.exr"))
        .args(["--miss-depth", "-1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("--miss-depth: must be above 0"), "{stderr}");
    assert!(!dir.join("bad.exr").exists());
}
