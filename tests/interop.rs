//! The files as other tools see them: OpenEXR's `exrinfo --strict` accepts
//! them, OpenImageIO's `oiiotool` decodes every channel, and an integer AOV
//! read back through OpenImageIO keeps its integer values. `.ci/run`
//! installs both tools (Debian `openexr`, `openimageio-tools`); without them
//! the test fails under `CI=true` and is skipped loudly elsewhere.

mod common;

use std::process::Command;

use vkmarch::film::AovSet;
use vkmarch::job::RenderRequest;

fn tool(name: &str) -> bool {
    let found = Command::new(name).arg("--help").output().is_ok();
    if !found {
        assert!(!common::in_ci(), "CI=true but {name} is not installed");
        eprintln!("SKIPPED: {name} is not installed");
    }
    found
}

fn run(command: &mut Command) -> String {
    let output = command.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "{command:?} failed:\n{text}");
    text
}

#[test]
fn exrinfo_and_oiiotool_read_every_channel() {
    if !(tool("exrinfo") && tool("oiiotool")) {
        return;
    }
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("interop");
    let scene = common::load_scene("examples/lit.toml")
        .with_resolution(Some(24), Some(14))
        .unwrap();
    let request = RenderRequest::new(scene, AovSet::all(), dir.join("all.exr"));
    session.render_to_files(&request).unwrap();
    let frame = session
        .renderer
        .render(&request.scene, &AovSet::all())
        .unwrap()
        .frame;
    common::assert_validation_clean(&session);

    run(Command::new("exrinfo").arg("--strict").arg(&request.exr));
    let stats = run(Command::new("oiiotool").arg("--stats").arg(&request.exr));
    let channels = frame.named_channels().count();
    assert!(stats.contains(&format!("{channels} channel")), "{stats}");
    assert!(!stats.to_lowercase().contains("error"), "{stats}");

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
    run(Command::new("oiiotool")
        .args(&parts)
        .args(["--add", "-o"])
        .arg(&assembled));
    let diff = run(Command::new("oiiotool")
        .arg(&assembled)
        .arg(&request.exr)
        .args(["--fail", "0", "--diff"]));
    assert!(diff.contains("PASS"), "{diff}");

    let steps_file = dir.join("steps.exr");
    run(Command::new("oiiotool")
        .arg(&request.exr)
        .args(["--ch", "steps.Y", "-o"])
        .arg(&steps_file));
    let dump = run(Command::new("oiiotool").arg("--dumpdata").arg(&steps_file));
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
