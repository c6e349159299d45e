//! `--confine` (and a manifest's `confine = true`) through the binary: a
//! scene may then read only files that resolve, after symbolic links,
//! inside its own folder, and every way out (an absolute path, a `..`
//! escape, a symbolic link) is a clear error at the key, with no output;
//! files inside, through `..` that stays inside or a link that does, are
//! read. Without it, an error about a file that is not WGSL quotes none of
//! the file's text.

mod common;

use std::path::{Path, PathBuf};

/// What the files outside the scene's folder hold: it must never show.
const SECRET: &str = "sekrit-passphrase:x:0:0";

/// A one-texel grey height image, 16-bit.
fn write_height_png(path: &Path) {
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(2, 2, vec![30000; 4])
        .unwrap()
        .save(path)
        .unwrap();
}

/// A folder `dir/farm` holding a scene's files, with files of the same
/// kinds beside it (`dir/outside.*`) that a confined scene must not read,
/// and links from inside to both.
fn folders(name: &str) -> (PathBuf, PathBuf) {
    let dir = common::scratch_dir(name);
    let farm = dir.join("farm");
    std::fs::create_dir_all(farm.join("sub")).unwrap();
    std::fs::write(
        farm.join("ball.wgsl"),
        "fn ball(p: vec3<f32>) -> f32 { return length(p) - 1.0; }\n",
    )
    .unwrap();
    write_height_png(&farm.join("h.png"));
    std::fs::write(
        dir.join("outside.wgsl"),
        "fn ball(p: vec3<f32>) -> f32 { return length(p) - 1.0; }\n",
    )
    .unwrap();
    write_height_png(&dir.join("outside.png"));
    std::fs::write(dir.join("secret.txt"), format!("{SECRET}\n")).unwrap();
    std::os::unix::fs::symlink(dir.join("outside.wgsl"), farm.join("link-out.wgsl")).unwrap();
    std::os::unix::fs::symlink(dir.join("outside.png"), farm.join("link-out.png")).unwrap();
    std::os::unix::fs::symlink(farm.join("ball.wgsl"), farm.join("sub/link-in.wgsl")).unwrap();
    (dir, farm)
}

const HEADER: &str = "version = 1\n[render]\nwidth = 16\nheight = 12\n[camera]\ntype = \"look-at\"\nposition = [0.0, 0.5, 4.0]\ntarget = [0.0, 0.0, 0.0]\n[shading]\nmodel = \"flat\"\n";

/// A scene whose one file, named at line 12 or 13, is `file` for a `key` of
/// `wgsl` (a WGSL node's file), `image` (a heightfield) or `environment`.
fn scene_text(key: &str, file: &str) -> String {
    match key {
        "wgsl" => {
            format!("{HEADER}[object]\ntype = \"wgsl\"\nfile = {file:?}\nfunction = \"ball\"\n")
        }
        "image" => format!(
            "{HEADER}[object]\ntype = \"heightfield\"\nimage = {file:?}\nsize = [2.0, 1.0, 2.0]\n"
        ),
        _ => format!(
            "{}environment = {file:?}\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
            HEADER.replace("[shading]\n", "[shading]\nbackground = [0.0, 0.0, 0.0]\n")
        ),
    }
}

/// The line and dotted key that `scene_text(key, ..)` names its file at.
fn position(key: &str) -> (usize, &'static str) {
    match key {
        "wgsl" => (13, "object.file"),
        "image" => (13, "object.image"),
        _ => (12, "shading.environment"),
    }
}

fn render(scene: &Path, out: &Path, confine: bool) -> std::process::Output {
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    if confine {
        args.push("--confine");
    }
    common::vkmarch(&args)
}

#[test]
fn a_confined_scene_reads_no_file_outside_its_folder() {
    let (dir, farm) = folders("confine-escapes");
    let absolute_wgsl = dir.join("outside.wgsl").display().to_string();
    let absolute_png = dir.join("outside.png").display().to_string();
    let cases = [
        ("wgsl", absolute_wgsl.as_str(), false),
        ("wgsl", "../outside.wgsl", false),
        ("wgsl", "sub/../../outside.wgsl", false),
        ("wgsl", "link-out.wgsl", true),
        ("image", absolute_png.as_str(), false),
        ("image", "../outside.png", false),
        ("image", "link-out.png", true),
        ("environment", absolute_png.as_str(), false),
        ("environment", "./../outside.png", false),
        ("environment", "link-out.png", true),
        ("wgsl", "/etc/passwd", false),
    ];
    for (index, (key, file, through_link)) in cases.into_iter().enumerate() {
        let scene = farm.join(format!("escape-{index}.toml"));
        std::fs::write(&scene, scene_text(key, file)).unwrap();
        let out = dir.join(format!("escape-{index}.exr"));
        let output = render(&scene, &out, true);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{file}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        let (line, dotted) = position(key);
        let canonical_farm = std::fs::canonicalize(&farm).unwrap();
        let expected = format!("{}:{line}:", scene.display());
        assert!(stderr.contains(&expected), "{file}: {stderr}");
        assert!(
            stderr.contains(&format!(": {dotted}: ")),
            "{file}: {stderr}"
        );
        assert!(
            stderr.contains(&format!(
                "--confine: it is outside the scene's folder {}",
                canonical_farm.display()
            )),
            "{file}: {stderr}"
        );
        assert_eq!(
            stderr.contains("(through a symbolic link)"),
            through_link,
            "{file}: {stderr}"
        );
        assert!(!out.exists(), "{file}: no output");
        // Unconfined, the same scene renders (but /etc/passwd, no WGSL).
        if file != "/etc/passwd" {
            let output = render(&scene, &out, false);
            assert!(
                output.status.success(),
                "{file}: {}",
                String::from_utf8_lossy(&output.stderr)
            );
            std::fs::remove_file(&out).unwrap();
        }
        // `check --confine` refuses it too.
        let output = common::vkmarch(&["check", scene.to_str().unwrap(), "--confine"]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{file}: {stderr}");
        assert!(stderr.contains("--confine: it is outside"), "{stderr}");
    }
}

#[test]
fn a_confined_scene_reads_its_own_files_however_it_names_them() {
    let (dir, farm) = folders("confine-inside");
    for (index, (key, file)) in [
        ("wgsl", "ball.wgsl"),
        ("wgsl", "sub/../ball.wgsl"),
        ("wgsl", "sub/link-in.wgsl"),
        ("image", "./h.png"),
        ("environment", "sub/../h.png"),
    ]
    .into_iter()
    .enumerate()
    {
        let scene = farm.join(format!("inside-{index}.toml"));
        std::fs::write(&scene, scene_text(key, file)).unwrap();
        let out = dir.join(format!("inside-{index}.exr"));
        let output = render(&scene, &out, true);
        assert!(
            output.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert!(out.exists());
    }
    // A scene named relative to the working directory, its folder too.
    let scene = farm.join("inside-0.toml");
    let relative = pathdiff(&scene);
    let out = dir.join("relative.exr");
    let output = common::vkmarch(&[
        "render",
        &relative,
        "-o",
        out.to_str().unwrap(),
        "--confine",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// `path` relative to the repository root (the binary's working directory).
fn pathdiff(path: &Path) -> String {
    let root = std::fs::canonicalize(env!("CARGO_MANIFEST_DIR")).unwrap();
    let path = std::fs::canonicalize(path).unwrap();
    let ups = root.components().count() - 1;
    let mut relative = PathBuf::new();
    for _ in 0..ups {
        relative.push("..");
    }
    relative.push(path.strip_prefix("/").unwrap());
    relative.display().to_string()
}

#[test]
fn a_manifest_confines_its_jobs() {
    let (dir, farm) = folders("confine-batch");
    let inside = farm.join("inside.toml");
    std::fs::write(&inside, scene_text("wgsl", "ball.wgsl")).unwrap();
    let escape = farm.join("escape.toml");
    std::fs::write(&escape, scene_text("image", "../outside.png")).unwrap();
    let manifest = dir.join("jobs.toml");
    std::fs::write(
        &manifest,
        format!(
            "[defaults]\nconfine = true\n\n[[job]]\nname = \"inside\"\nscene = {:?}\noutput = {:?}\n\n[[job]]\nname = \"escape\"\nscene = {:?}\noutput = {:?}\n\n[[job]]\nname = \"trusted\"\nconfine = false\nscene = {:?}\noutput = {:?}\n",
            inside.display().to_string(),
            dir.join("inside.exr").display().to_string(),
            escape.display().to_string(),
            dir.join("escape.exr").display().to_string(),
            escape.display().to_string(),
            dir.join("trusted.exr").display().to_string(),
        ),
    )
    .unwrap();
    let output = common::vkmarch(&["batch", manifest.to_str().unwrap(), "--report", "-"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("{}:13:", escape.display())),
        "{stderr}"
    );
    assert!(stderr.contains("--confine: it is outside"), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let statuses: Vec<&str> = report["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["status"].as_str().unwrap())
        .collect();
    assert_eq!(statuses, ["ok", "failed", "ok"]);
    assert!(dir.join("inside.exr").exists() && dir.join("trusted.exr").exists());
    assert!(!dir.join("escape.exr").exists());
}

#[test]
fn an_error_about_a_file_that_is_not_wgsl_quotes_none_of_it() {
    let (dir, farm) = folders("confine-quotes");
    let scene = farm.join("secret.toml");
    std::fs::write(&scene, scene_text("wgsl", "../secret.txt")).unwrap();
    let out = dir.join("secret.exr");
    for confine in [false, true] {
        let output = render(&scene, &out, confine);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{stderr}");
        assert!(!stderr.contains("sekrit"), "{stderr}");
        assert!(!stderr.contains("passphrase"), "{stderr}");
        assert!(!out.exists());
        if !confine {
            // It points at the file's line and column.
            assert!(
                stderr.contains(&format!(
                    "{}:1:1: ",
                    dir.join("farm/../secret.txt").display()
                )),
                "{stderr}"
            );
        }
    }
    // A WGSL file with a mistake is still pointed at, line and column.
    std::fs::write(
        farm.join("typo.wgsl"),
        "fn ball(p: vec3<f32>) -> f32 {\n    return length(p) - 1.0\n}\n",
    )
    .unwrap();
    let scene = farm.join("typo.toml");
    std::fs::write(&scene, scene_text("wgsl", "typo.wgsl")).unwrap();
    let output = render(&scene, &out, false);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("{}:3:1: ", farm.join("typo.wgsl").display())),
        "{stderr}"
    );
}
