//! The render-farm half of the command line, through the binary: shards
//! that together equal one run, `--shard auto` from Slurm's and Kubernetes'
//! variables, `--skip-existing` reruns, `--quiet`, SIGTERM part way through
//! a sequence, the `batch` manifest, and the deploy files against `--help`.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

/// The scheduler variables `--shard auto` reads, removed from every child
/// so that a test run inside a real Slurm or Kubernetes job is unaffected.
const SCHEDULER_VARIABLES: [&str; 5] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_STEP",
    "JOB_COMPLETION_INDEX",
];

fn command(args: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_vkmarch"));
    command
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("VKMARCH_VALIDATE");
    for name in SCHEDULER_VARIABLES {
        command.env_remove(name);
    }
    command
}

fn vkmarch(args: &[&str]) -> Output {
    let output = command(args).output().expect("the binary runs");
    common::assert_no_validation_messages(args, &output);
    output
}

/// A small sequence of the orbit example into `dir`, plus `extra` flags.
fn orbit(dir: &Path, frames: &str, extra: &[&str]) -> Output {
    let exr = dir.join("orbit_####.exr");
    let png = dir.join("orbit_####.png");
    let mut args = vec![
        "--validate",
        "render",
        "examples/orbit.toml",
        "--frames",
        frames,
        "--width",
        "32",
        "--height",
        "24",
        "-o",
        exr.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    vkmarch(&args)
}

fn assert_ok(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

fn frame_names(frames: impl IntoIterator<Item = u32>) -> Vec<String> {
    let mut names: Vec<String> = frames
        .into_iter()
        .flat_map(|f| [format!("orbit_{f:04}.exr"), format!("orbit_{f:04}.png")])
        .collect();
    names.sort();
    names
}

/// Every channel's samples (as bits) and every header attribute.
fn exr_content(path: &Path) -> (Vec<(String, Vec<u32>)>, String) {
    let image = common::read_exr(path);
    let layer = &image.layer_data[0];
    let channels = common::exr_channel_bits(&image);
    let mut attributes = layer.attributes.clone();
    // `other` is a hash map: sorted, so that equal headers print equal.
    let other: BTreeMap<String, String> = std::mem::take(&mut attributes.other)
        .into_iter()
        .map(|(name, value)| (name.to_string(), format!("{value:?}")))
        .collect();
    assert!(image.attributes.other.is_empty());
    let header = format!("{:?} {attributes:?} {other:?}", image.attributes);
    (channels, header)
}

/// Fails naming the first channel (or the header) that differs.
fn assert_same_exr(a: &Path, b: &Path) {
    let ((channels_a, header_a), (channels_b, header_b)) = (exr_content(a), exr_content(b));
    let names = |c: &[(String, Vec<u32>)]| c.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&channels_a), names(&channels_b), "{}", a.display());
    for ((name, x), (_, y)) in channels_a.iter().zip(&channels_b) {
        let differing = x.iter().zip(y).filter(|(p, q)| p != q).count();
        assert_eq!(
            differing,
            0,
            "{}: {differing} pixel(s) of {name} differ",
            a.display()
        );
    }
    assert_eq!(header_a, header_b, "{}", a.display());
}

fn modified(path: &Path) -> SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

#[test]
fn three_shards_render_every_frame_once_and_match_one_run() {
    if !common::vulkan_available() {
        return;
    }
    let whole = common::scratch_dir("farm-whole");
    assert_ok(&orbit(&whole, "0..8", &[]));
    assert_eq!(common::files_in(&whole), frame_names(0..8));

    let sharded = common::scratch_dir("farm-sharded");
    let mut seen = Vec::new();
    for index in 0..3 {
        let part = common::scratch_dir(&format!("farm-shard-{index}"));
        let shard = format!("{index}/3");
        let stderr = assert_ok(&orbit(&part, "0..8", &["--shard", &shard]));
        assert!(stderr.contains(&format!("shard {index}/3")), "{stderr}");
        // Interleaved: position k of the range goes to shard k mod 3.
        let expected: Vec<u32> = (0..8).filter(|k| k % 3 == index).collect();
        assert_eq!(
            common::files_in(&part),
            frame_names(expected.iter().copied())
        );
        for name in common::files_in(&part) {
            assert!(!sharded.join(&name).exists(), "{name} rendered twice");
            std::fs::rename(part.join(&name), sharded.join(&name)).unwrap();
        }
        seen.extend(expected);
    }
    seen.sort();
    assert_eq!(seen, (0..8).collect::<Vec<_>>());
    assert_eq!(common::files_in(&sharded), common::files_in(&whole));
    for name in common::files_in(&whole) {
        let (a, b) = (whole.join(&name), sharded.join(&name));
        if name.ends_with(".png") {
            assert_eq!(
                std::fs::read(&a).unwrap(),
                std::fs::read(&b).unwrap(),
                "{name}"
            );
        } else {
            assert_same_exr(&a, &b);
        }
    }
}

#[test]
fn shard_auto_reads_slurm_and_kubernetes_variables() {
    if !common::vulkan_available() {
        return;
    }
    let render = |dir: &Path, vars: &[(&str, &str)], extra: &[&str]| {
        let exr = dir.join("orbit_####.exr");
        let mut args = vec![
            "render",
            "examples/orbit.toml",
            "--frames",
            "10..16",
            "--width",
            "32",
            "--height",
            "24",
            "-o",
            exr.to_str().unwrap(),
            "--shard",
            "auto",
        ];
        args.extend_from_slice(extra);
        command(&args).envs(vars.iter().copied()).output().unwrap()
    };
    let exrs = |frames: &[u32]| -> Vec<String> {
        frames.iter().map(|f| format!("orbit_{f:04}.exr")).collect()
    };

    // `--array=1-5:2`: tasks 1, 3, 5; task 3 is index 1 of 3.
    let slurm = common::scratch_dir("farm-slurm");
    let vars = [
        ("SLURM_ARRAY_TASK_ID", "3"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
        ("SLURM_ARRAY_TASK_STEP", "2"),
    ];
    assert_ok(&render(&slurm, &vars, &[]));
    assert_eq!(common::files_in(&slurm), exrs(&[11, 14]));

    let k8s = common::scratch_dir("farm-k8s");
    let vars = [("JOB_COMPLETION_INDEX", "2")];
    assert_ok(&render(&k8s, &vars, &["--shard-count", "4"]));
    assert_eq!(common::files_in(&k8s), exrs(&[12]));

    // An index past the count: an error naming the variable, no files.
    let bad = common::scratch_dir("farm-k8s-bad");
    let output = render(
        &bad,
        &[("JOB_COMPLETION_INDEX", "4")],
        &["--shard-count", "4"],
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--shard: JOB_COMPLETION_INDEX=4 is not below the shard count 4"),
        "{stderr}"
    );
    assert_eq!(common::files_in(&bad), Vec::<String>::new());
}

/// Environment variables for a child process.
type Vars<'a> = &'a [(&'a str, &'a str)];

#[test]
fn shard_errors_name_the_flag_or_variable() {
    let dir = common::scratch_dir("farm-shard-errors");
    let out = dir.join("o_####.exr");
    let out = out.to_str().unwrap();
    let cases: &[(&[&str], Vars, &str)] = &[
        (
            &["--shard", "3/3"],
            &[],
            "--shard: index 3 is not below the shard count 3",
        ),
        (&["--shard", "1-3"], &[], "--shard: expected I/N"),
        (
            &["--shard", "0/0"],
            &[],
            "--shard: the shard count must be at least 1",
        ),
        (
            &["--shard", "auto"],
            &[],
            "--shard: found neither SLURM_ARRAY_TASK_ID",
        ),
        (
            &["--shard", "auto"],
            &[("JOB_COMPLETION_INDEX", "0")],
            "add --shard-count",
        ),
        (
            &["--shard", "auto"],
            &[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_MIN", "0")],
            "SLURM_ARRAY_TASK_COUNT",
        ),
        (
            &["--shard", "auto"],
            &[("JOB_COMPLETION_INDEX", "one")],
            "JOB_COMPLETION_INDEX=\"one\" is not a whole number",
        ),
        (
            &["--shard", "0/2", "--shard-count", "2"],
            &[],
            "--shard-count: only applies to --shard auto",
        ),
    ];
    for (flags, vars, expected) in cases {
        let mut args = vec![
            "render",
            "examples/orbit.toml",
            "--frames",
            "0..4",
            "-o",
            out,
        ];
        args.extend_from_slice(flags);
        let output = command(&args).envs(vars.iter().copied()).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{flags:?}: {stderr}");
        assert!(
            stderr.starts_with("vkmarch: error: "),
            "{flags:?}: {stderr}"
        );
        assert_eq!(stderr.lines().count(), 1, "{flags:?}: {stderr}");
        assert!(stderr.contains(expected), "{flags:?} {vars:?}: {stderr}");
        assert_eq!(common::files_in(&dir), Vec::<String>::new());
    }
}

#[test]
fn skip_existing_reruns_render_only_what_is_missing() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("farm-skip");
    assert_ok(&orbit(&dir, "0..4", &["--skip-existing"]));
    assert_eq!(common::files_in(&dir), frame_names(0..4));
    let times: BTreeMap<String, SystemTime> = common::files_in(&dir)
        .into_iter()
        .map(|name| (name.clone(), modified(&dir.join(name))))
        .collect();

    let stderr = assert_ok(&orbit(&dir, "0..4", &["--skip-existing"]));
    assert!(
        stderr.contains("nothing to render") && stderr.contains("skipped 4"),
        "{stderr}"
    );
    for (name, time) in &times {
        assert_eq!(modified(&dir.join(name)), *time, "{name} was rewritten");
    }

    // A frame with one output missing is rendered again, whole.
    std::fs::remove_file(dir.join("orbit_0002.png")).unwrap();
    let stderr = assert_ok(&orbit(&dir, "0..4", &["--skip-existing"]));
    assert!(
        stderr.contains("rendered 1 frame (2..=2 at 24 fps, skipped 3 existing)"),
        "{stderr}"
    );
    assert_eq!(common::files_in(&dir), frame_names(0..4));
    for (name, time) in &times {
        if !name.starts_with("orbit_0002.") {
            assert_eq!(modified(&dir.join(name)), *time, "{name} was rewritten");
        }
    }
    assert_ne!(
        modified(&dir.join("orbit_0002.exr")),
        times["orbit_0002.exr"]
    );

    // With a shard, only that shard's missing frames.
    std::fs::remove_file(dir.join("orbit_0000.exr")).unwrap();
    std::fs::remove_file(dir.join("orbit_0001.exr")).unwrap();
    let stderr = assert_ok(&orbit(&dir, "0..4", &["--skip-existing", "--shard", "1/2"]));
    assert!(stderr.contains("rendered 1 frame (1..=1"), "{stderr}");
    assert!(!dir.join("orbit_0000.exr").exists());
}

/// `render` of `scene` (a still) into `dir/x.exr` and `x.png` with
/// `--skip-existing` and `extra`; its stderr.
fn skipping_still(dir: &Path, scene: &Path, extra: &[&str]) -> String {
    let (exr, png) = (dir.join("x.exr"), dir.join("x.png"));
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "-o",
        exr.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
        "--skip-existing",
    ];
    args.extend_from_slice(extra);
    assert_ok(&vkmarch(&args))
}

#[test]
fn skip_existing_renders_again_what_another_scene_or_other_settings_made() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("farm-skip-checked");
    let scene = dir.join("scene.toml");
    let wgsl = dir.join("shape.wgsl");
    std::fs::write(
        &scene,
        "version = 1\n[camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -4.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [object]\ntype = \"union\"\nchildren = [\n  { type = \"sphere\", radius = 0.5 },\n  \
         { type = \"wgsl\", file = \"shape.wgsl\", function = \"shape\" },\n]\n",
    )
    .unwrap();
    std::fs::write(
        &wgsl,
        "fn shape(p: vec3<f32>) -> f32 { return length(p - vec3(1.0, 0.0, 0.0)) - 0.5; }\n",
    )
    .unwrap();
    let out = dir.join("out");
    let size = ["--width", "24", "--height", "16"];
    let stderr = skipping_still(&out, &scene, &size);
    assert!(
        !stderr.contains("--skip-existing:"),
        "a new render is not a re-render: {stderr}"
    );
    let unchanged = |extra: &[&str]| {
        let times = [modified(&out.join("x.exr")), modified(&out.join("x.png"))];
        let stderr = skipping_still(&out, &scene, extra);
        assert!(
            stderr.contains("nothing to render") && stderr.contains("skipped 1"),
            "{extra:?}: {stderr}"
        );
        assert_eq!(
            [modified(&out.join("x.exr")), modified(&out.join("x.png"))],
            times
        );
    };
    unchanged(&size);
    // Each setting that changes the output, one after the other: the file
    // is rendered again, saying why, and then stands for that setting.
    let again = "--skip-existing: skipped 0 up to date, re-rendering 1: 1 rendered from another scene or with other settings (";
    let mut flags: Vec<&str> = size.to_vec();
    let x = out.join("x.exr").display().to_string();
    for (flag, value, why) in [
        ("--spp", "4", "samplesPerPixel 1, now 4"),
        ("--filter", "gaussian", "filter box, now gaussian"),
        ("--tracer", "exact", "tracer enhanced, now exact"),
        ("--time", "0.5", "time 0, now 0.5"),
        ("--exposure", "1.5", "exposure 0, now 1.5"),
        ("--tone-map", "aces", "toneMap none, now aces"),
        ("--miss-depth", "inf", "missDepth 10000000000, now inf"),
        ("--specialize", "never", "kernel specialized, now generic"),
        ("--exr-compression", "piz", "compression zips, now piz"),
        ("--aov", "beauty,steps", "channels A B CryptoObject00.A"),
        (
            "--half",
            "beauty",
            "channels A B G R steps.Y, now A (half) B (half)",
        ),
        (
            "--region",
            "0,0,12,16",
            "size 24x16, now 24x16 region 12x16 at 0,0",
        ),
    ] {
        flags.extend([flag, value]);
        let stderr = skipping_still(&out, &scene, &flags);
        assert!(
            stderr.contains(&format!("{again}{x}: {why}")),
            "{flag}: {stderr}"
        );
        unchanged(&flags);
    }
    // The scene as parsed is compared, not its text: a comment, another
    // layout and a default written out leave the file as it is ...
    let text = std::fs::read_to_string(&scene).unwrap();
    let same = format!(
        "# the same scene\n{}",
        text.replace("[object]", "[render]\nmax_steps = 256\n\n[object]")
            .replace("radius = 0.5 },", "radius = 0.50 }, # a sphere")
    );
    assert_ne!(same, text);
    std::fs::write(&scene, same).unwrap();
    unchanged(&flags);
    // ... and the scene file, a WGSL file it names, and the width do not.
    std::fs::write(&scene, text.replace("radius = 0.5", "radius = 0.6")).unwrap();
    let stderr = skipping_still(&out, &scene, &flags);
    assert!(
        stderr.contains(&format!(
            "{again}{x}: the scene changed: sceneHash murmur3:"
        )),
        "{stderr}"
    );
    unchanged(&flags);
    let code = std::fs::read_to_string(&wgsl).unwrap();
    std::fs::write(&wgsl, code.replace("- 0.5", "- 0.4")).unwrap();
    let stderr = skipping_still(&out, &scene, &flags);
    assert!(
        stderr.contains(&format!("{again}{x}: the scene changed")),
        "{stderr}"
    );
    unchanged(&flags);
    let wider: Vec<&str> = flags
        .iter()
        .map(|f| if *f == "24" { "30" } else { f })
        .collect();
    let stderr = skipping_still(&out, &scene, &wider);
    assert!(
        stderr.contains(&format!(
            "{again}{x}: size 24x16 region 12x16 at 0,0, now 30x16 region 12x16 at 0,0"
        )),
        "{stderr}"
    );
    // What it kept is what a fresh render makes, byte for byte.
    let fresh = dir.join("fresh");
    skipping_still(&fresh, &scene, &wider);
    for name in ["x.exr", "x.png"] {
        assert!(
            std::fs::read(out.join(name)).unwrap() == std::fs::read(fresh.join(name)).unwrap(),
            "{name} differs from a fresh render's"
        );
    }

    // Files that cannot be trusted are rendered again, never kept.
    let untrusted = "1 with an output that cannot be trusted (torn or foreign) (";
    let exr_bytes = std::fs::read(out.join("x.exr")).unwrap();
    let png_bytes = std::fs::read(out.join("x.png")).unwrap();
    let cases: [(&str, Vec<u8>, &str); 4] = [
        (
            "x.exr",
            exr_bytes[..exr_bytes.len() - 7].to_vec(),
            "x.exr is not whole (its last block ends at byte",
        ),
        (
            "x.exr",
            b"not an EXR at all".to_vec(),
            "x.exr not a readable EXR",
        ),
        (
            "x.png",
            png_bytes[..png_bytes.len() / 2].to_vec(),
            "x.png is not a whole PNG (cut short)",
        ),
        ("x.png", b"GIF89a".to_vec(), "x.png is not a PNG"),
    ];
    for (name, bytes, why) in cases {
        std::fs::write(out.join(name), bytes).unwrap();
        let stderr = skipping_still(&out, &scene, &wider);
        assert!(
            stderr.contains(&format!(
                "re-rendering 1: {untrusted}{}",
                out.join(why).display()
            )),
            "{why}: {stderr}"
        );
        assert!(std::fs::read(out.join(name)).unwrap() == std::fs::read(fresh.join(name)).unwrap());
    }
    // A foreign EXR, whole but with no vkmarch settings (oiiotool's, say).
    std::fs::copy(
        common::repo_path("fuzz/corpus/exr_inspect/flat-all-zips.exr"),
        out.join("x.exr"),
    )
    .unwrap();
    let stderr = skipping_still(&out, &scene, &wider);
    assert!(
        stderr.contains("re-rendering 1: 1 rendered from another scene or with other settings ("),
        "{stderr}"
    );

    // A sequence after an edit: every frame again, and the totals say so.
    let frames = dir.join("frames");
    let sequence = |extra: &[&str]| {
        let exr = frames.join("f_#.exr");
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "--frames",
            "0..3",
            "--width",
            "8",
            "--height",
            "8",
            "-o",
            exr.to_str().unwrap(),
            "--skip-existing",
        ];
        args.extend_from_slice(extra);
        assert_ok(&vkmarch(&args))
    };
    sequence(&[]);
    std::fs::write(&scene, text.replace("radius = 0.5", "radius = 0.7")).unwrap();
    let stderr = sequence(&[]);
    assert!(stderr.contains("--skip-existing: skipped 0 up to date, re-rendering 3: 3 rendered from another scene or with other settings (first frame 0: "), "{stderr}");
    assert!(
        stderr
            .contains("rendered 3 frames (0..=2 at 24 fps, skipped 0 existing, 3 rendered again)"),
        "{stderr}"
    );
    std::fs::remove_file(frames.join("f_1.exr")).unwrap();
    let stderr = sequence(&[]);
    assert!(
        stderr.contains("rendered 1 frame (1..=1 at 24 fps, skipped 2 existing)"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn quiet_prints_nothing_but_errors() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("farm-quiet");
    let output = orbit(&dir, "0..2", &["--quiet"]);
    assert_ok(&output);
    assert_eq!(String::from_utf8_lossy(&output.stderr), "");
    assert_eq!(common::files_in(&dir), frame_names(0..2));
    let output = vkmarch(&[
        "--quiet",
        "render",
        "examples/orbit.toml",
        "-o",
        "x.exr",
        "--width",
        "0",
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.starts_with("vkmarch: error: --width"), "{stderr}");
}

#[test]
fn sigterm_stops_a_sequence_keeping_only_whole_frames() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("farm-sigterm");
    let exr = dir.join("orbit_####.exr");
    // Many small tiles: each frame takes a while, and the stop request is
    // looked at before every tile.
    let mut child = command(&[
        "render",
        "examples/orbit.toml",
        "--frames",
        "0..20",
        "--width",
        "128",
        "--height",
        "96",
        "--tile",
        "16",
        "-o",
        exr.to_str().unwrap(),
    ])
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let first = dir.join("orbit_0000.exr");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !first.exists() {
        assert!(Instant::now() < deadline, "the first frame never appeared");
        assert!(
            child.try_wait().unwrap().is_none(),
            "exited before frame 0 was written"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(143), "{stderr}");
    assert!(stderr.contains("interrupted by SIGTERM: "), "{stderr}");
    let names = common::files_in(&dir);
    assert!(
        names
            .iter()
            .all(|n| !(n.starts_with('.') && n.ends_with(".tmp"))),
        "temporaries left behind: {names:?}"
    );
    assert!(!names.is_empty() && names.len() < 20, "{names:?}");
    assert!(
        stderr.contains(&format!("{} of 20 frame(s) finished", names.len())),
        "{names:?}: {stderr}"
    );
    for name in &names {
        let (channels, _) = exr_content(&dir.join(name));
        assert!(
            channels.iter().all(|(_, bits)| bits.len() == 128 * 96),
            "{name}"
        );
    }
}

fn write_manifest(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("jobs.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn batch_runs_every_job_in_one_session_and_reports_each() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("farm-batch");
    let out = common::scratch_dir("farm-batch-out");
    let o = |name: &str| out.join(name).display().to_string();
    let manifest = write_manifest(
        &dir,
        &format!(
            r#"[defaults]
width = 32
height = 24

[[job]]
name = "first"
scene = "examples/seed/flat.toml"
output = "{a}"

[[job]]
name = "broken"
scene = "examples/seed/flat.toml"
output = "{b}"
png_aov = "nonsense"

[[job]]
name = "same-kernel"
scene = "examples/seed/flat.toml"
output = "{c}"
height = 16

[[job]]
name = "sequence"
scene = "examples/orbit.toml"
output = "{d}"
frames = "0..2"
"#,
            a = o("a.exr"),
            b = o("b.exr"),
            c = o("c.exr"),
            d = o("d_#.exr"),
        ),
    );
    let report = dir.join("report.json");
    let output = vkmarch(&[
        "--validate",
        "batch",
        manifest.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "vkmarch: error: {}:14: job 2 (broken): --png-aov",
            manifest.display()
        )),
        "{stderr}"
    );
    assert!(stderr.contains("1 of 4 job(s) in"), "{stderr}");
    assert_eq!(
        common::files_in(&out),
        ["a.exr", "c.exr", "d_0.exr", "d_1.exr"]
    );

    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let jobs = report["jobs"].as_array().unwrap();
    let field = |i: usize, key: &str| jobs[i][key].clone();
    let names: Vec<&str> = jobs.iter().map(|j| j["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["first", "broken", "same-kernel", "sequence"]);
    let statuses: Vec<&str> = jobs.iter().map(|j| j["status"].as_str().unwrap()).collect();
    assert_eq!(statuses, ["ok", "failed", "ok", "ok"]);
    assert!(field(1, "error").as_str().unwrap().contains("--png-aov"));
    assert!(field(0, "error").is_null());
    assert_eq!(field(0, "outputs"), serde_json::json!([o("a.exr")]));
    assert_eq!(field(3, "frames_rendered"), 2);
    // The first job compiled the flat kernel; the third, another size of
    // the same scene, found it in the shared session's cache: both render
    // the generic kernel, as jobs sharing a scene do.
    assert_eq!(field(0, "pipelines_compiled"), 1);
    assert_eq!(field(2, "pipelines_compiled"), 0);
    assert_eq!(field(3, "pipelines_compiled"), 1);
    for i in [0, 2, 3] {
        assert!(field(i, "gpu_ms").as_f64().unwrap() > 0.0, "job {i}");
        assert!(field(i, "wall_s").as_f64().unwrap() > 0.0, "job {i}");
    }
    assert_eq!(
        (report["ok"].clone(), report["failed"].clone()),
        (3.into(), 1.into())
    );

    // Rerun with --skip-existing from the defaults and the report on stdout.
    let text = std::fs::read_to_string(&manifest).unwrap();
    let rerun = write_manifest(
        &dir,
        &text
            .replace("[defaults]\n", "[defaults]\nskip-existing = true\n")
            .replace("png_aov = \"nonsense\"\n", ""),
    );
    let output = vkmarch(&["batch", rerun.to_str().unwrap(), "--report", "-"]);
    assert_ok(&output);
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let statuses: Vec<&str> = report["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["status"].as_str().unwrap())
        .collect();
    assert_eq!(statuses, ["skipped", "ok", "skipped", "skipped"]);
    assert_eq!(report["jobs"][3]["frames_skipped"], 2);
}

/// A sweep of values compiles one kernel: jobs of one scene that differ
/// by `set` only, and the jobs a `sweep` expands into, render with the
/// generic kernel, which reads the values from the parameter block, so
/// every job after the first compiles nothing (the README says so).
#[test]
fn a_sweep_of_values_in_a_batch_compiles_nothing_after_its_first_job() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("farm-batch-sweep");
    let o = |name: &str| dir.join(name).display().to_string();
    let manifest = write_manifest(
        &dir,
        &format!(
            r#"[defaults]
width = 32
height = 24
scene = "examples/smooth-blob.toml"

[[job]]
name = "set-a"
output = "{a}"
set = ["object.children.0.radius=0.5"]

[[job]]
name = "set-b"
output = "{b}"
set = ["object.children.0.radius=0.9"]

[[job]]
name = "swept"
output = "{swept}"
png = "{swept_png}"
sweep = {{ "object.children.0.radius" = {{ from = 0.4, to = 0.8, count = 3 }} }}

[[job]]
name = "listed"
output = "{listed}"
sweep = {{ "object.children.1.center" = [[0.5, 0.5, 0.2], [0.75, 0.5, 0.2]] }}
"#,
            a = o("a.exr"),
            b = o("b.exr"),
            swept = o("swept_{index}.exr"),
            swept_png = o("swept_{value}.png"),
            listed = o("listed_{value}.exr"),
        ),
    );
    let output = vkmarch(&[
        "--validate",
        "batch",
        manifest.to_str().unwrap(),
        "--report",
        "-",
    ]);
    assert_ok(&output);
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let jobs = report["jobs"].as_array().unwrap();
    let names: Vec<&str> = jobs.iter().map(|j| j["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "set-a",
            "set-b",
            "swept [object.children.0.radius=0.4]",
            "swept [object.children.0.radius=0.6]",
            "swept [object.children.0.radius=0.8]",
            "listed [object.children.1.center=0.5_0.5_0.2]",
            "listed [object.children.1.center=0.75_0.5_0.2]",
        ]
    );
    let compiled: Vec<u64> = jobs
        .iter()
        .map(|j| j["pipelines_compiled"].as_u64().unwrap())
        .collect();
    assert_eq!(compiled, [1, 0, 0, 0, 0, 0, 0], "{report:#}");
    assert_eq!(
        common::files_in(&dir)
            .into_iter()
            .filter(|f| f != "jobs.toml")
            .collect::<Vec<_>>(),
        [
            "a.exr",
            "b.exr",
            "listed_0.5_0.5_0.2.exr",
            "listed_0.75_0.5_0.2.exr",
            "swept_0.4.png",
            "swept_0.6.png",
            "swept_0.8.png",
            "swept_0.exr",
            "swept_1.exr",
            "swept_2.exr",
        ]
    );
    // The values reach the field: the frames differ, as render's do.
    let beauty = |name: &str| common::exr_channel_bits(&common::read_exr(&dir.join(name)));
    assert_ne!(beauty("swept_0.exr"), beauty("swept_2.exr"));
    assert_ne!(beauty("a.exr"), beauty("b.exr"));
    assert_eq!(
        common::header_text(&dir.join("a.exr"), "vkmarch/kernel").as_deref(),
        Some("generic")
    );
}

#[test]
fn batch_manifest_errors_name_the_file_and_line() {
    let dir = common::scratch_dir("farm-batch-errors");
    let cases = [
        (
            "[[job]]\nscene = \"s.toml\"\n\n[[jbo]]\n",
            ":4: unknown field `jbo`",
        ),
        (
            "[[job]]\noutput = \"o.exr\"\n",
            ":1: job 1 (job 1) has no `scene`",
        ),
        (
            "[[job]]\nscene = \"s.toml\"\nframes = 2020-01-01\n",
            ":3: job 1 key `frames`",
        ),
        ("[[job]\n", ":1: "),
        (
            "[[job]]\nscene = \"s.toml\"\nout = \"o.exr\"\n",
            ":3: job 1 key `out`: unknown field `out`, expected one of `name`, `sweep`, `scene`, `output`,",
        ),
        (
            "[[job]]\nscene = \"s.toml\"\noutput = \"o.exr\"\nsweep = { \"object.radius\" = [1, 2] }\n",
            ":4: job 1 key `sweep`: 2 values of object.radius would all write o.exr: put {index} or {value} in its name",
        ),
        (
            "[[job]]\nscene = \"s.toml\"\noutput = \"o_{index}.exr\"\nsweep = { \"object.radius\" = { from = 1, to = 2, cuont = 3 } }\n",
            ":4: job 1 key `sweep`: unknown field `cuont` of a range, expected one of `from`, `to`, `count`; did you mean `count`?",
        ),
    ];
    for (text, expected) in cases {
        let manifest = write_manifest(&dir, text);
        let output = vkmarch(&["batch", manifest.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{text}: {stderr}");
        assert!(
            stderr.starts_with(&format!("vkmarch: error: {}{expected}", manifest.display())),
            "{text}: {stderr}"
        );
        if expected.contains("`out`") {
            assert!(
                stderr.trim_end().ends_with("; did you mean `output`?"),
                "{stderr}"
            );
        }
    }
    let output = vkmarch(&["batch", "does-not-exist.toml"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("cannot read the manifest does-not-exist.toml"),
        "{stderr}"
    );
}

/// The `--flags` a deploy file passes to vkmarch.
fn flags_in(text: &str) -> Vec<String> {
    let mut flags: Vec<String> = text
        .lines()
        .filter(|line| !line.trim_start().starts_with('#'))
        .flat_map(|line| {
            line.split(|c: char| c.is_whitespace() || c == '"' || c == '\'' || c == ',' || c == '=')
                .filter(|word| word.starts_with("--") && word.len() > 2)
                .map(str::to_owned)
                .collect::<Vec<_>>()
        })
        .collect();
    flags.sort();
    flags.dedup();
    flags
}

#[test]
fn deploy_files_use_only_flags_that_render_has() {
    let help = vkmarch(&["render", "--help"]);
    assert!(help.status.success());
    let help = String::from_utf8_lossy(&help.stdout);
    for file in [
        "deploy/slurm/render-array.sbatch",
        "deploy/k8s/render-job.yaml",
    ] {
        let text = std::fs::read_to_string(common::repo_path(file)).unwrap();
        let flags = flags_in(&text);
        for needed in ["--shard", "--skip-existing", "--frames"] {
            assert!(
                flags.iter().any(|f| f == needed),
                "{file} lacks {needed}: {flags:?}"
            );
        }
        for flag in &flags {
            assert!(
                help.contains(&format!("{flag} ")) || help.contains(&format!("{flag}\n")),
                "{file} uses {flag}, which `vkmarch render --help` does not list"
            );
        }
    }
    // The Indexed Job's shard count must be its completions.
    let job = std::fs::read_to_string(common::repo_path("deploy/k8s/render-job.yaml")).unwrap();
    let value = |key: &str| -> String {
        job.lines()
            .find_map(|l| {
                l.trim()
                    .strip_prefix(key)
                    .map(|v| v.trim().trim_matches('"').to_owned())
            })
            .unwrap_or_else(|| panic!("no {key} in the Job"))
    };
    assert_eq!(value("completions:"), value("- --shard-count="));
    let containerfile = std::fs::read_to_string(common::repo_path("deploy/Containerfile")).unwrap();
    assert!(
        containerfile.contains("ENTRYPOINT [\"vkmarch\"]"),
        "{containerfile}"
    );
}
