//! The files as other tools see them: OpenEXR's `exrheader` reads the
//! header, OpenImageIO's `oiiotool` decodes every channel and filters depth
//! without a NaN, and an integer AOV read back through OpenImageIO keeps
//! its integer values. `.ci/run` installs both tools (Debian `openexr`,
//! `openimageio-tools`); without them the test fails under `CI=true` and is
//! skipped loudly elsewhere. Debian 12's `exrinfo` (OpenEXR 3.1.5) is not
//! used: it exits non-zero at random, about one run in four, on any file.

mod common;

use std::process::Command;

use vkmarch::film::AovSet;
use vkmarch::job::RenderRequest;

#[test]
fn exrheader_and_oiiotool_read_every_channel() {
    if !(common::tool_installed("exrheader") && common::tool_installed("oiiotool")) {
        return;
    }
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("interop");
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 24.into()), ("render.height", 14.into())])
        .unwrap();
    let request = RenderRequest::new(scene, AovSet::all(), dir.join("all.exr"));
    session.render_to_files(&request).unwrap();
    let frame = session
        .renderer
        .render(&request.scene, &AovSet::all())
        .unwrap()
        .frame;
    common::assert_validation_clean(&session);

    let header = common::run_tool(Command::new("exrheader").arg(&request.exr));
    for (name, _) in frame.named_channels() {
        assert!(
            header.contains(&format!("{name}, 32-bit floating-point")),
            "{name}:\n{header}"
        );
    }
    for attribute in [
        "worldToCamera",
        "worldToNDC",
        "chromaticities",
        "screenWindowWidth",
    ] {
        assert!(header.contains(attribute), "{attribute}:\n{header}");
    }
    let stats = common::run_tool(Command::new("oiiotool").arg("--stats").arg(&request.exr));
    let channels = frame.named_channels().count();
    assert!(stats.contains(&format!("{channels} channel")), "{stats}");
    assert!(!stats.to_lowercase().contains("error"), "{stats}");

    // A compositor's filter keeps the misses' depth a number: resized,
    // `Z` has no NaN (with +inf on misses, most pixels became NaN).
    let resized = dir.join("resized.exr");
    common::run_tool(
        Command::new("oiiotool")
            .arg(&request.exr)
            .args(["--ch", "Z", "--resize", "50%", "-o"])
            .arg(&resized),
    );
    let image = common::read_exr(&resized);
    let depth: Vec<f32> = image.layer_data[0].channel_data.list[0]
        .sample_data
        .values_as_f32()
        .collect();
    assert_eq!(depth.len(), 12 * 7);
    assert!(depth.iter().all(|z| z.is_finite()), "{depth:?}");

    // The README's assembly of region renders: `--add` of parts whose data
    // windows tile the image is the whole image.
    let mut parts = Vec::new();
    for (i, (x, width)) in [(0u32, 10u32), (10, 14)].into_iter().enumerate() {
        let request = RenderRequest {
            region: Some(vkmarch::render::Tile {
                x,
                y: 0,
                width,
                height: 14,
            }),
            ..RenderRequest::new(
                request.scene.clone(),
                AovSet::all(),
                dir.join(format!("part{i}.exr")),
            )
        };
        session.render_to_files(&request).unwrap();
        parts.push(request.exr);
    }
    let assembled = dir.join("assembled.exr");
    common::run_tool(
        Command::new("oiiotool")
            .args(&parts)
            .args(["--add", "-o"])
            .arg(&assembled),
    );
    let diff = common::run_tool(
        Command::new("oiiotool")
            .arg(&assembled)
            .arg(&request.exr)
            .args(["--fail", "0", "--diff"]),
    );
    assert!(diff.contains("PASS"), "{diff}");

    let steps_file = dir.join("steps.exr");
    common::run_tool(
        Command::new("oiiotool")
            .arg(&request.exr)
            .args(["--ch", "steps.Y", "-o"])
            .arg(&steps_file),
    );
    let dump = common::run_tool(Command::new("oiiotool").arg("--dumpdata").arg(&steps_file));
    let values: Vec<f64> = dump
        .lines()
        .filter_map(|line| line.trim().strip_prefix("Pixel ("))
        .map(|rest| rest.rsplit(": ").next().unwrap().trim().parse().unwrap())
        .collect();
    let steps = frame.channel("steps.Y").unwrap();
    assert_eq!(values.len(), steps.len());
    for (read, written) in values.iter().zip(steps) {
        assert_eq!(read.fract(), 0.0);
        assert_eq!(*read, f64::from(*written));
    }
}
