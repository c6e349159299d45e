//! Files on disk: the EXR read back through the `exr` crate channel by channel,
//! the PNGs decoded, the stats JSON parsed.

mod common;

use exr::prelude::*;
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::RenderRequest;
use vkmarch::output::{colormap, HeatmapRange};

#[test]
fn exr_holds_every_aov_exactly() {
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("exr");
    let scene = common::load_scene("examples/seed/displaced.toml")
        .with_values(&[("render.width", 320.into()), ("render.height", 200.into())])
        .unwrap();
    let expected = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    let request = RenderRequest {
        png: Some(dir.join("out.png")),
        png_views: vec![Aov::Steps],
        heatmap_range: HeatmapRange::Fixed(0.0, 32.0),
        stats: Some(dir.join("stats.json")),
        ..RenderRequest::new(scene, AovSet::all(), dir.join("out.exr"))
    };
    let stats = session.render_to_files(&request).unwrap();
    common::assert_validation_clean(&session);

    let image = common::read_exr(&request.exr);
    assert_eq!(image.layer_data.len(), 1, "single part");
    let layer = &image.layer_data[0];
    assert_eq!(layer.size, Vec2(320, 200));
    assert_eq!(layer.encoding.compression, Compression::ZIP1);
    assert_eq!(layer.encoding.blocks, Blocks::ScanLines);
    assert_eq!(layer.encoding.line_order, LineOrder::Increasing);
    let mut names: Vec<String> = layer
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    names.sort();
    let mut expected_names: Vec<String> = Aov::ALL
        .iter()
        .flat_map(|a| a.channels().iter().map(|c| c.to_string()))
        .collect();
    expected_names.sort();
    assert_eq!(names, expected_names);
    for channel in &layer.channel_data.list {
        let FlatSamples::F32(samples) = &channel.sample_data else {
            panic!("{} is not float32", channel.name);
        };
        let name = channel.name.to_string();
        let want = expected.channel(&name).unwrap();
        assert!(
            samples
                .iter()
                .zip(want)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "channel {name} differs from the rendered frame"
        );
    }
    let attributes = &layer.attributes;
    assert!(attributes
        .software_name
        .as_ref()
        .unwrap()
        .to_string()
        .starts_with("vkmarch "));
    // No wall time in the file: the same render makes the same bytes.
    assert_eq!(attributes.other.get(&Text::from("renderTimeSeconds")), None);
    assert_eq!(
        attributes.other.get(&Text::from("vkmarch/maxSteps")),
        Some(&AttributeValue::I32(32))
    );

    let beauty = image::open(request.png.as_ref().unwrap())
        .unwrap()
        .to_rgb8();
    assert_eq!(beauty.dimensions(), (320, 200));
    // Linear PNG: 8-bit red is the EXR's red, rounded.
    let red = expected.channel("R").unwrap();
    for (i, pixel) in beauty.pixels().enumerate() {
        assert_eq!(pixel.0[0], (red[i].clamp(0.0, 1.0) * 255.0).round() as u8);
    }
    let heatmap = image::open(request.view_path(Aov::Steps))
        .unwrap()
        .to_rgb8();
    let steps = expected.channel("steps.Y").unwrap();
    // The render's size: the legend is a file of its own (--png-legend).
    assert_eq!(heatmap.dimensions(), (320, 200));
    // Rays out of steps in the key's colour, every other on the Turbo bar.
    let termination = expected.channel("termination.Y").unwrap();
    assert!(
        termination.contains(&2.0),
        "the stage has rays out of steps"
    );
    for (i, pixel) in heatmap.pixels().enumerate() {
        if termination[i] == 2.0 {
            assert_eq!(pixel.0, vkmarch::output::views::OUT_OF_STEPS);
        } else {
            assert_eq!(pixel.0, colormap::turbo_rgb8(steps[i] / 32.0));
        }
    }

    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(request.stats.as_ref().unwrap()).unwrap()).unwrap();
    for key in [
        "width",
        "height",
        "device",
        "gpu_ms",
        "readback_ms",
        "encode_ms",
        "total_ms",
        "mean_steps",
        "max_steps_used",
        "hit_fraction",
    ] {
        assert!(json.get(key).is_some(), "stats lack {key}");
    }
    assert_eq!(json["width"], 320);
    let mean = steps.iter().map(|s| f64::from(*s)).sum::<f64>() / steps.len() as f64;
    assert!((json["mean_steps"].as_f64().unwrap() - mean).abs() < 1e-9);
    assert!((stats.mean_steps - mean).abs() < 1e-9);
    assert_eq!(json["max_steps_used"], 32);

    let mut left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(
        left,
        ["out.exr", "out.png", "out.steps.png", "stats.json"],
        "no temporaries left"
    );
}

#[test]
fn requested_aovs_only_reach_the_file() {
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("aov-subset");
    let request = RenderRequest::new(
        common::load_scene("examples/seed/flat.toml")
            .with_values(&[("render.width", 64.into()), ("render.height", 64.into())])
            .unwrap(),
        AovSet::parse_list("steps,termination", &AovSet::all()).unwrap(),
        dir.join("subset.exr"),
    );
    session.render_to_files(&request).unwrap();
    let image = common::read_exr(&request.exr);
    let names: Vec<String> = image.layer_data[0]
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    assert_eq!(names, ["steps.Y", "termination.Y"]);
}

/// A compositor rebuilding the camera from the header's `worldToNDC` (an
/// OpenEXR row-vector matrix) puts every hit's world position `P` back on
/// its pixel's centre.
#[test]
fn camera_matrices_in_the_header_reproject_positions_onto_their_pixels() {
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("exr-camera");
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 48.into()), ("render.height", 27.into())])
        .unwrap()
        .with_values(&[("render.spp", 1.into())])
        .unwrap();
    let request = RenderRequest::new(
        scene,
        AovSet::new([Aov::Position, Aov::Depth]),
        dir.join("camera.exr"),
    );
    session.render_to_files(&request).unwrap();
    let image = common::read_exr(&request.exr);
    let layer = &image.layer_data[0];
    let to_ndc = layer
        .attributes
        .world_to_normalized_device
        .expect("worldToNDC");
    let to_camera = layer.attributes.world_to_camera.expect("worldToCamera");
    let channel = |name: &str| -> Vec<f32> {
        let c = layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap();
        c.sample_data.values_as_f32().collect()
    };
    let (px, py, pz, depth) = (channel("P.X"), channel("P.Y"), channel("P.Z"), channel("Z"));
    // Row vector times row-major matrix, as Imath does.
    let times = |m: &[f32; 16], p: [f32; 3]| -> [f32; 4] {
        std::array::from_fn(|c| p[0] * m[c] + p[1] * m[4 + c] + p[2] * m[8 + c] + m[12 + c])
    };
    let mut hits = 0;
    for y in 0..27usize {
        for x in 0..48usize {
            let i = y * 48 + x;
            if depth[i] == vkmarch::scene::DEFAULT_MISS_DEPTH {
                continue;
            }
            hits += 1;
            let p = [px[i], py[i], pz[i]];
            let ndc = times(&to_ndc, p);
            let (u, v) = (ndc[0] / ndc[3], ndc[1] / ndc[3]);
            assert!((u * 48.0 - (x as f32 + 0.5)).abs() < 0.01, "{x},{y}: u {u}");
            assert!((v * 27.0 - (y as f32 + 0.5)).abs() < 0.01, "{x},{y}: v {v}");
            // Camera-space z is the depth AOV.
            let camera = times(&to_camera, p);
            assert!((camera[2] - depth[i]).abs() < 1e-3 * depth[i].max(1.0));
        }
    }
    assert!(hits > 1000, "{hits}");
    common::assert_validation_clean(&session);
}

/// `--exr-compression piz --half beauty,normal --split-aovs`: one file per
/// AOV, each in PIZ, half floats only where asked, data still float32.
#[test]
fn compression_half_floats_and_one_file_per_aov() {
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("exr-split");
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 32.into()), ("render.height", 18.into())])
        .unwrap();
    let aovs = AovSet::new([Aov::Beauty, Aov::Normal, Aov::Steps, Aov::Position]);
    let frame = session.renderer.render(&scene, &aovs).unwrap().frame;
    let request = RenderRequest {
        exr_format: vkmarch::output::ExrFormat {
            compression: vkmarch::output::ExrCompression::Piz,
            half: vec![Aov::Beauty, Aov::Normal],
        },
        split_aovs: true,
        ..RenderRequest::new(scene, aovs, dir.join("split.exr"))
    };
    session.render_to_files(&request).unwrap();
    common::assert_validation_clean(&session);
    assert!(!request.exr.exists(), "no combined file");
    for aov in [Aov::Beauty, Aov::Normal, Aov::Steps, Aov::Position] {
        let image = common::read_exr(&dir.join(format!("split.{}.exr", aov.name())));
        let layer = &image.layer_data[0];
        assert_eq!(layer.encoding.compression, Compression::PIZ);
        assert_eq!(layer.channel_data.list.len(), aov.channels().len());
        let hash = layer.attributes.other.get(&Text::from("vkmarch/sceneHash"));
        assert!(
            matches!(hash, Some(AttributeValue::Text(t)) if t.to_string().starts_with("murmur3:"))
        );
        for channel in &layer.channel_data.list {
            let name = channel.name.to_string();
            let want = frame.channel(&name).unwrap();
            match &channel.sample_data {
                FlatSamples::F16(samples) => {
                    assert!(matches!(aov, Aov::Beauty | Aov::Normal), "{name} is half");
                    for (a, b) in samples.iter().zip(want) {
                        assert_eq!(a.to_bits(), exr::prelude::f16::from_f32(*b).to_bits());
                    }
                }
                FlatSamples::F32(samples) => {
                    assert!(
                        matches!(aov, Aov::Steps | Aov::Position),
                        "{name} is float32"
                    );
                    assert!(samples
                        .iter()
                        .zip(want)
                        .all(|(a, b)| a.to_bits() == b.to_bits()));
                }
                FlatSamples::U32(_) => panic!("{name} is u32"),
            }
        }
    }
}

/// `--region`: the pixels of a part of the image, bit for bit those of the
/// whole render, in an EXR whose data window is the part inside the whole
/// image's display window; parts side by side make the whole.
#[test]
fn region_renders_are_crops_with_their_data_window() {
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("exr-region");
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 40.into()), ("render.height", 24.into())])
        .unwrap()
        .with_values(&[("render.spp", 4.into())])
        .unwrap();
    let aovs = AovSet::defaults();
    let whole = session.renderer.render(&scene, &aovs).unwrap().frame;
    let parts = [(0, 0, 17, 24), (17, 0, 40, 10), (17, 10, 40, 24)];
    let mut assembled = vkmarch::film::Frame::zeroed(40, 24, &aovs);
    for (i, (x0, y0, x1, y1)) in parts.into_iter().enumerate() {
        let region = vkmarch::render::Tile {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        };
        let request = RenderRequest {
            region: Some(region),
            ..RenderRequest::new(
                scene.clone(),
                aovs.clone(),
                dir.join(format!("part{i}.exr")),
            )
        };
        session.render_to_files(&request).unwrap();
        let image = common::read_exr(&request.exr);
        let display = image.attributes.display_window;
        assert_eq!((display.position, display.size), (Vec2(0, 0), Vec2(40, 24)));
        let layer = &image.layer_data[0];
        assert_eq!(layer.attributes.layer_position, Vec2(x0 as i32, y0 as i32));
        assert_eq!(layer.size, Vec2((x1 - x0) as usize, (y1 - y0) as usize));
        for channel in &layer.channel_data.list {
            let name = channel.name.to_string();
            let target = assembled
                .layers
                .iter_mut()
                .find_map(|l| {
                    let index = l.aov.channels().iter().position(|c| *c == name)?;
                    Some(&mut l.channels[index])
                })
                .unwrap();
            for (k, v) in channel.sample_data.values_as_f32().enumerate() {
                let (x, y) = (
                    x0 as usize + k % layer.size.0,
                    y0 as usize + k / layer.size.0,
                );
                target[y * 40 + x] = v;
            }
        }
    }
    for layer in &whole.layers {
        for (name, channel) in layer.aov.channels().iter().zip(&layer.channels) {
            let mine = assembled.channel(name).unwrap();
            assert!(
                channel
                    .iter()
                    .zip(mine)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{name} differs once assembled"
            );
        }
    }
    common::assert_validation_clean(&session);
}
