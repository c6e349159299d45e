//! Renders that stream: tiles of odd sizes, bands written while the next is
//! traced, and memory that does not grow with the image. The files must
//! hold exactly what the in-memory frame holds.

mod common;

use std::process::Command;

use exr::prelude::*;
use vkmarch::film::AovSet;
use vkmarch::job::RenderRequest;
use vkmarch::render::{RenderOptions, TileSize, BAND_BYTES};

#[test]
fn streamed_files_hold_the_frame_exactly_with_odd_tiles() {
    let Some(mut session) = common::session_with(RenderOptions {
        tile: Some(TileSize {
            width: 37,
            height: 13,
        }),
        ..RenderOptions::default()
    }) else {
        return;
    };
    let dir = common::scratch_dir("streaming");
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 150.into()), ("render.height", 97.into())])
        .unwrap();
    let aovs = AovSet::defaults();
    let frame = session.renderer.render(&scene, &aovs).unwrap().frame;
    let mut request = RenderRequest::new(scene.clone(), aovs, dir.join("out.exr"));
    request.png = Some(dir.join("out.png"));
    let mut heard = Vec::new();
    let stats = session
        .render_to_files_with(&request, &mut |done, total| heard.push((done, total)))
        .unwrap();
    assert_eq!(stats.tiles, 5 * 8, "150/37 -> 5 columns, 97/13 -> 8 rows");
    // The tiles' beginning (0 done, after the kernel is ready: what the
    // progress estimate times them from), then every tile in order.
    let expected: Vec<_> = (0..=40).map(|done| (done, 40)).collect();
    assert_eq!(heard, expected);

    let image = common::read_exr(&dir.join("out.exr"));
    let channels = &image.layer_data[0].channel_data.list;
    let expected: Vec<_> = frame.named_channels().collect();
    assert_eq!(channels.len(), expected.len());
    for (name, samples) in expected {
        let channel = channels
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap_or_else(|| panic!("no {name} in the file"));
        let values: Vec<f32> = channel.sample_data.values_as_f32().collect();
        let same = values
            .iter()
            .zip(samples)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{name} differs from the in-memory frame");
    }
    let png = std::fs::read(dir.join("out.png")).unwrap();
    let expected_png = vkmarch::output::encode_beauty_png(&frame, &scene.file().output).unwrap();
    assert_eq!(png, expected_png, "the streamed PNG is the whole-frame PNG");
    common::assert_validation_clean(&session);
}

#[test]
fn wide_images_get_bands_that_fit_the_budget() {
    let Some(session) = common::session() else {
        return;
    };
    let aovs = AovSet::all();
    let channels: u64 = aovs.iter().map(|a| a.channels().len() as u64).sum();
    for width in [640u32, 16384, 65536] {
        let region = vkmarch::render::Tile {
            x: 0,
            y: 0,
            width,
            height: 4096,
        };
        let tiles = session.renderer.tiles_for(region, &aovs);
        let tallest = tiles.iter().map(|t| t.height).max().unwrap();
        let band = u64::from(width) * u64::from(tallest) * channels * 4;
        assert!(
            band <= BAND_BYTES || tallest == 8,
            "{width} wide: bands of {tallest} rows hold {band} bytes"
        );
        let rows: u32 = tiles.iter().filter(|t| t.x == 0).map(|t| t.height).sum();
        assert_eq!(rows, 4096, "the bands cover every row once");
        let pixels: u64 = tiles.iter().map(|t| u64::from(t.width * t.height)).sum();
        assert_eq!(
            pixels,
            u64::from(width) * 4096,
            "the tiles cover every pixel once"
        );
        let widest = tiles.iter().map(|t| t.width).max().unwrap();
        let area = u64::from(widest) * u64::from(tallest);
        assert!(
            area >= 256 * 256 * 9 / 10,
            "{width} wide: {widest}x{tallest} tiles keep a dispatch's size"
        );
    }
}

/// A render whose whole frame would take 600 MB (the default AOVs' 23
/// channels) stays far below that: only a few bands of 32 rows are held at
/// once.
#[test]
fn a_large_render_streams_in_bounded_memory() {
    if common::session().is_none() {
        return;
    }
    let dir = common::scratch_dir("streaming-large");
    let (side, channels) = (2560u64, 23u64);
    let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["render", "examples/seed/diffuse.toml", "--width", "2560"])
        .args(["--height", "2560", "--tile", "512x32", "--stats"])
        .arg(dir.join("stats.json"))
        .arg("-o")
        .arg(dir.join("large.exr"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("stats.json")).unwrap()).unwrap();
    let peak_mb = stats["peak_resident_mb"]
        .as_f64()
        .expect("Linux reports VmHWM");
    let whole_mb = (side * side * channels * 4) as f64 / (1024.0 * 1024.0);
    assert!(
        peak_mb < 0.5 * whole_mb,
        "peak {peak_mb:.0} MB for a frame of {whole_mb:.0} MB"
    );
    let header = exr::meta::MetaData::read_from_file(dir.join("large.exr"), false).unwrap();
    let header = &header.headers[0];
    assert_eq!(header.layer_size, Vec2(2560, 2560));
    assert_eq!(header.channels.list.len(), channels as usize);
    assert_eq!(
        header
            .own_attributes
            .other
            .get(&Text::from("renderTimeSeconds")),
        None
    );
    let _ = std::fs::remove_dir_all(&dir);
}
