//! `render --movie`: a sequence's beauty PNGs become an MP4 or a GIF through
//! Debian's ffmpeg, at the sequence's rate over its frame step; without
//! ffmpeg the render fails before any frame, naming the package.

mod common;

use std::process::Command;

/// Whether ffmpeg and ffprobe run here; under `CI=true` they must.
fn ffmpeg_available() -> bool {
    let runs = |tool: &str| {
        Command::new(tool)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    match (runs("ffmpeg"), runs("ffprobe")) {
        (true, true) => true,
        _ if common::in_ci() => panic!("CI=true but ffmpeg cannot run (apt-get install ffmpeg)"),
        _ => {
            eprintln!("SKIPPED: ffmpeg (Debian's package ffmpeg) is not installed");
            false
        }
    }
}

/// (codec, width, height, frames, rate) of the first video stream.
fn probe(path: &std::path::Path) -> (String, u32, u32, u32, String) {
    let output = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args([
            "-show_entries",
            "stream=codec_name,width,height,nb_read_frames,r_frame_rate",
            "-of",
            "default=noprint_wrappers=1",
        ])
        .arg(path)
        .output()
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    let text = String::from_utf8(output.stdout).unwrap();
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("{name}=")))
            .unwrap_or_else(|| panic!("no {name} in {text}"))
            .to_owned()
    };
    (
        field("codec_name"),
        field("width").parse().unwrap(),
        field("height").parse().unwrap(),
        field("nb_read_frames").parse().unwrap(),
        field("r_frame_rate"),
    )
}

#[test]
fn a_sequence_becomes_an_mp4_and_a_gif() {
    if !common::vulkan_available() || !ffmpeg_available() {
        return;
    }
    let dir = common::scratch_dir("movie");
    let path = |name: &str| dir.join(name).display().to_string();
    for (movie, codec) in [("orbit.mp4", "h264"), ("orbit.gif", "gif")] {
        let output = common::vkmarch(&[
            "render",
            "examples/orbit.toml",
            "--frames",
            "0..=8:2",
            "--width",
            "33",
            "--height",
            "24",
            "-o",
            &path("o_#.exr"),
            "--png",
            &path("o_#.png"),
            "--movie",
            &path(movie),
            "--skip-existing",
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(output.status.success(), "{stderr}");
        assert!(
            stderr.contains(&format!("movie {}: 5 frames at 12 fps", path(movie))),
            "{stderr}"
        );
        let (found, width, height, frames, rate) = probe(&dir.join(movie));
        assert_eq!(found, codec);
        // H.264 in 4:2:0 pads an odd width by a pixel.
        let padded = if codec == "h264" { 34 } else { 33 };
        assert_eq!((width, height, frames), (padded, 24, 5), "{movie}");
        if codec == "h264" {
            assert_eq!(rate, "12/1");
        }
    }
    let names = common::files_in(&dir);
    assert!(
        names.iter().all(|n| !n.ends_with(".tmp")),
        "a temporary was left: {names:?}"
    );
}

#[test]
fn without_ffmpeg_the_render_fails_first_naming_the_package() {
    let dir = common::scratch_dir("movie-missing");
    let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["render", "examples/orbit.toml", "--frames", "0..2"])
        .arg("-o")
        .arg(dir.join("o_#.exr"))
        .arg("--png")
        .arg(dir.join("o_#.png"))
        .arg("--movie")
        .arg(dir.join("o.mp4"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("VKMARCH_FFMPEG", dir.join("no-ffmpeg-here"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("vkmarch: error: --movie: the movie is made by ffmpeg")
            && stderr.contains("install Debian's package `ffmpeg` (apt-get install ffmpeg)"),
        "{stderr}"
    );
    assert_eq!(
        common::files_in(&dir),
        Vec::<String>::new(),
        "no frame rendered"
    );
}

#[test]
fn a_batch_sweep_makes_a_movie_per_value() {
    if !common::vulkan_available() || !ffmpeg_available() {
        return;
    }
    let dir = common::scratch_dir("movie-batch");
    let scene = common::repo_path("examples/orbit.toml");
    std::fs::write(
        dir.join("jobs.toml"),
        format!(
            "[[job]]\nname = \"orbit\"\nscene = {:?}\nframes = \"0..3\"\nwidth = 32\nheight = 24\n\
             output = \"o{{index}}_#.exr\"\npng = \"o{{index}}_#.png\"\nmovie = \"o{{index}}.gif\"\n\
             sweep = {{ \"camera.fov\" = [30.0, 50.0] }}\n",
            scene.display().to_string()
        ),
    )
    .unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["batch", "jobs.toml", "--report", "report.json"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    for (index, job) in report["jobs"].as_array().unwrap().iter().enumerate() {
        let outputs: Vec<&str> = job["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| o.as_str().unwrap())
            .collect();
        assert!(outputs.contains(&format!("o{index}.gif").as_str()), "{job}");
        let (codec, width, height, frames, _) = probe(&dir.join(format!("o{index}.gif")));
        assert_eq!((codec.as_str(), width, height, frames), ("gif", 32, 24, 3));
    }
    assert_eq!(report["jobs"].as_array().unwrap().len(), 2);
}
