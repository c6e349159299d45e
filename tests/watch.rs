//! `vkmarch watch` end to end: the test starts it on a scene in a scratch
//! folder, edits the scene (and a WGSL file it names) as an editor would,
//! and reads the outputs back. Each good render's output must equal what
//! `vkmarch render` writes for the same files; a broken file's error must
//! name its file:line:col while the last good output stays byte for byte;
//! fixing it must render again; SIGTERM must end it cleanly. Waits poll the
//! process's stderr with generous timeouts, never a fixed sleep.

mod common;

use std::io::{BufRead as _, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Long enough for a loaded 2-core machine with the validation layer on.
const TIMEOUT: Duration = Duration::from_secs(180);

/// A running `vkmarch watch` and the stderr lines it has printed so far.
struct Watch {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl Watch {
    fn start(dir: &Path, args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
            .arg("--validate")
            .arg("watch")
            .args(args)
            .current_dir(dir)
            .env_remove("VKMARCH_VALIDATE")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary runs");
        let stderr = child.stderr.take().unwrap();
        let lines = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&lines);
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                sink.lock().unwrap().push(line);
            }
        });
        Self { child, lines }
    }

    fn log(&self) -> String {
        self.lines.lock().unwrap().join("\n")
    }

    /// Waits until a line starts with `prefix` and contains `text`; returns it.
    fn wait_for(&mut self, prefix: &str, text: &str) -> String {
        let started = Instant::now();
        loop {
            if let Some(line) = self
                .lines
                .lock()
                .unwrap()
                .iter()
                .find(|l| l.starts_with(prefix) && l.contains(text))
            {
                return line.clone();
            }
            if let Some(status) = self.child.try_wait().unwrap() {
                panic!(
                    "watch exited ({status}) before printing {prefix:?}..{text:?}:\n{}",
                    self.log()
                );
            }
            assert!(
                started.elapsed() < TIMEOUT,
                "no line {prefix:?}..{text:?} within {TIMEOUT:?}:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Sends SIGTERM and checks that it exits 0 with a clean log.
    fn stop(mut self) -> String {
        let status = Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .status()
            .unwrap();
        assert!(status.success());
        let started = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            assert!(
                started.elapsed() < TIMEOUT,
                "watch did not stop on SIGTERM:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        };
        let log = self.log();
        assert!(status.success(), "watch exited with {status}:\n{log}");
        assert!(log.contains("stopped by SIGTERM"), "{log}");
        assert!(
            !log.contains("vulkan warning") && !log.contains("vulkan error"),
            "the validation layer spoke:\n{log}"
        );
        assert!(!log.contains("panicked"), "{log}");
        log
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        // A failed assertion must not leave the process behind.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Replaces `path` as editors do: a new file renamed over the old one.
fn save_by_rename(path: &Path, text: &str) {
    let temporary = path.with_extension("swp");
    std::fs::write(&temporary, text).unwrap();
    std::fs::rename(&temporary, path).unwrap();
}

/// `vkmarch render` of the scene as it is now, into `ref.exr` and
/// `ref.png` beside it; returns their paths.
fn reference(dir: &Path, scene: &str, extra: &[&str]) -> (PathBuf, PathBuf) {
    let (exr, png) = (dir.join("ref.exr"), dir.join("ref.png"));
    let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["render", scene, "-o", "ref.exr", "--png", "ref.png"])
        // What watch renders by default: the values read from the block.
        .args(["--specialize", "never"])
        .args(extra)
        .current_dir(dir)
        .env_remove("VKMARCH_VALIDATE")
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    (exr, png)
}

fn pixels(png: &Path) -> Vec<u8> {
    image::open(png)
        .unwrap_or_else(|err| panic!("{} does not decode: {err}", png.display()))
        .to_rgba8()
        .into_raw()
}

fn sphere(radius: &str) -> String {
    format!(
        "version = 1\n\n[render]\nwidth = 40\nheight = 30\n\n[shading]\nmodel = \"normals\"\n\n\
         [object]\ntype = \"sphere\"\nradius = {radius}\n"
    )
}

#[test]
fn watch_renders_a_png_again_on_each_save_and_keeps_the_last_good_one_on_an_error() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("watch-png");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, sphere("1.0")).unwrap();
    let mut watch = Watch::start(
        &dir,
        &[
            "scene.toml",
            "-o",
            "out.png",
            "--set",
            "render.max_steps=64",
        ],
    );
    let first = watch.wait_for("render 1: ", "out.png");
    assert!(first.contains("40x30"), "{first}");
    watch.wait_for("render 1: steps mean ", "max ");
    let out = dir.join("out.png");
    let big = pixels(&out);
    let (_, png) = reference(&dir, "scene.toml", &["--set", "render.max_steps=64"]);
    assert_eq!(big, pixels(&png), "watch's PNG differs from render's");

    assert!(first.contains("kernel compiled"), "{first}");
    // A smaller sphere, saved by rename: fewer pixels covered, and nothing
    // compiled, since only a value changed.
    save_by_rename(&scene, &sphere("0.5"));
    let second = watch.wait_for("render 2: ", "out.png");
    assert!(!second.contains("compiled"), "{second}");
    let small = pixels(&out);
    let (_, png) = reference(&dir, "scene.toml", &["--set", "render.max_steps=64"]);
    assert_eq!(small, pixels(&png), "watch's PNG differs from render's");
    let lit = |rgba: &[u8]| rgba.chunks(4).filter(|p| p[..3] != [0, 0, 0]).count();
    assert!(
        lit(&small) > 0 && lit(&small) < lit(&big),
        "radius 0.5 lit {} pixels, radius 1.0 {}",
        lit(&small),
        lit(&big)
    );

    // A broken scene, written in place: the error names the file, line and
    // column of the bad value, and out.png keeps its bytes.
    let kept = std::fs::read(&out).unwrap();
    std::fs::write(&scene, sphere("\"big\"")).unwrap();
    let error = watch.wait_for("render 3: error: ", "scene.toml:12:10: object.radius");
    assert!(error.contains("invalid type"), "{error}");
    watch.wait_for("render 3: ", "keeping out.png from render 2");
    assert_eq!(
        std::fs::read(&out).unwrap(),
        kept,
        "a failed render touched out.png"
    );

    // Fixed: rendered again.
    save_by_rename(&scene, &sphere("0.75"));
    watch.wait_for("render 4: ", "out.png");
    let (_, png) = reference(&dir, "scene.toml", &["--set", "render.max_steps=64"]);
    assert_eq!(pixels(&out), pixels(&png));
    let log = watch.stop();
    assert!(
        !log.contains("render 5:"),
        "rendered without a change:\n{log}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const FIELD_SCENE: &str = "version = 1\n\n[render]\nwidth = 32\nheight = 24\n\n[object]\n\
    type = \"wgsl\"\nfile = \"wgsl/field.wgsl\"\nfunction = \"field\"\n";

fn field(body: &str) -> String {
    format!("// the test's field\nfn field(p: vec3<f32>) -> f32 {{\n    {body}\n}}\n")
}

#[test]
fn watch_renders_an_exr_again_when_a_wgsl_file_changes_and_names_its_compile_error() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("watch-exr");
    std::fs::create_dir_all(dir.join("wgsl")).unwrap();
    let wgsl = dir.join("wgsl/field.wgsl");
    std::fs::write(dir.join("scene.toml"), FIELD_SCENE).unwrap();
    std::fs::write(&wgsl, field("return length(p) - 1.0;")).unwrap();
    let mut watch = Watch::start(
        &dir,
        &["scene.toml", "-o", "out.exr", "--aov", "beauty,steps"],
    );
    watch.wait_for("render 1: ", "out.exr");
    let out = dir.join("out.exr");
    let channels = |path: &Path| common::exr_channel_bits(&common::read_exr(path));
    let (exr, _) = reference(&dir, "scene.toml", &["--aov", "beauty,steps"]);
    let before = channels(&out);
    assert_eq!(before, channels(&exr), "watch's EXR differs from render's");

    // The WGSL file lies in another folder than the scene: watched too.
    save_by_rename(&wgsl, &field("return length(p) - 0.5;"));
    watch.wait_for("render 2: ", "out.exr");
    let after = channels(&out);
    let (exr, _) = reference(&dir, "scene.toml", &["--aov", "beauty,steps"]);
    assert_eq!(after, channels(&exr), "watch's EXR differs from render's");
    assert_ne!(before, after, "the smaller field rendered the same");

    // A WGSL syntax error: naga's position in the user's file.
    let kept = std::fs::read(&out).unwrap();
    std::fs::write(&wgsl, field("return length(p) - ;")).unwrap();
    let error = watch.wait_for("render 3: error: ", "field.wgsl:3:");
    assert!(
        error.contains(&format!("{}:3:", Path::new("wgsl/field.wgsl").display())),
        "{error}"
    );
    watch.wait_for("render 3: ", "keeping out.exr from render 2");
    assert_eq!(
        std::fs::read(&out).unwrap(),
        kept,
        "a failed render touched out.exr"
    );

    std::fs::write(&wgsl, field("return length(p) - 0.75;")).unwrap();
    watch.wait_for("render 4: ", "out.exr");
    let (exr, _) = reference(&dir, "scene.toml", &["--aov", "beauty,steps"]);
    assert_eq!(channels(&out), channels(&exr));
    watch.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn watch_renders_again_when_its_kernel_changes() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("watch-kernel");
    std::fs::write(dir.join("scene.toml"), sphere("1.0")).unwrap();
    let emitted = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["check", "scene.toml", "--emit-wgsl"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(emitted.status.success());
    let text = String::from_utf8(emitted.stdout).unwrap();
    let kernel = dir.join("kernel.wgsl");
    std::fs::write(&kernel, &text).unwrap();
    let args = ["--aov", "beauty,steps", "--kernel", "kernel.wgsl"];
    let mut watch_args = vec!["scene.toml", "-o", "out.exr"];
    watch_args.extend(args);
    let mut watch = Watch::start(&dir, &watch_args);
    watch.wait_for("render 1: ", "out.exr");
    let out = dir.join("out.exr");
    let channels = |path: &Path| common::exr_channel_bits(&common::read_exr(path));
    let (exr, _) = reference(&dir, "scene.toml", &args);
    let before = channels(&out);
    assert_eq!(before, channels(&exr), "watch's EXR differs from render's");

    // Misses draw blue: the kernel compiles anew and renders again.
    let blue = text.replace(
        "    return shading.background;\n",
        "    return vec3<f32>(0.0, 0.0, 1.0);\n",
    );
    assert_ne!(blue, text);
    save_by_rename(&kernel, &blue);
    watch.wait_for("render 2: ", "out.exr");
    let after = channels(&out);
    let (exr, _) = reference(&dir, "scene.toml", &args);
    assert_eq!(after, channels(&exr), "watch's EXR differs from render's");
    assert_ne!(before, after, "the edited kernel rendered the same");
    watch.stop();
    let _ = std::fs::remove_dir_all(&dir);
}
