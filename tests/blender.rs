//! Blender as a compositing client: Blender 3.4 (`blender -b`, no display,
//! no OpenGL) loads a render as a multilayer image, pulls one object's
//! matte by name with the compositor's Cryptomatte node, and writes its
//! Depth and N passes back out with a File Output node
//! (`tests/blender/read_exr.py`). The test checks the passes Blender lists,
//! that its ids and manifest look-ups are vkmarch's, that each matte is 1
//! exactly on its object's pixels and 0 elsewhere, and that Blender's Depth
//! is the file's `Z`, its N the file's `N`, and its Combined the file's
//! `R G B A`, pixel for pixel. `.ci/run` installs Debian's `blender`;
//! without it the test fails under `CI=true` and is skipped loudly
//! elsewhere.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use vkmarch::film::{Aov, AovSet};
use vkmarch::job::RenderRequest;

const WIDTH: u32 = 48;
const HEIGHT: u32 = 32;

/// A floor, a ball and a crate, in that (tree, object id) order, under an
/// empty sky: misses fill the top rows, so the image is not symmetric
/// upside down and a flipped row order cannot pass.
const SCENE: &str = "version = 1\n[render]\nwidth = 48\nheight = 32\nmax_steps = 128\n\
    [camera]\ntype = \"look-at\"\nposition = [2.0, 2.5, -5.0]\ntarget = [0.0, 0.5, 0.0]\nfov = 40.0\n\
    [shading]\nmodel = \"normals\"\n\
    [object]\ntype = \"union\"\nchildren = [\
    { type = \"plane\", name = \"floor\", normal = [0.0, 1.0, 0.0], offset = 0.0 }, \
    { type = \"sphere\", name = \"ball\", radius = 0.8, center = [-0.6, 0.8, 0.0] }, \
    { type = \"box\", name = \"crate\", size = [1.0, 1.0, 1.0], center = [0.9, 0.5, 0.3] }]\n";

/// The objects whose mattes Blender pulls, with their object ids.
const MATTES: [(&str, f32); 2] = [("ball", 1.0), ("crate", 2.0)];

/// Longer than a run ever takes (about 2 s here), short enough that a hung
/// Blender fails the test rather than the suite.
const BLENDER_TIMEOUT: Duration = Duration::from_secs(60);

fn blender_installed() -> bool {
    let found = Command::new("blender")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok();
    if !found {
        assert!(!common::in_ci(), "CI=true but blender is not installed");
        eprintln!("SKIPPED: blender is not installed");
    }
    found
}

/// Runs the script under `blender -b` with `args`, its output in
/// `dir/blender.log`, killing it past the timeout.
fn run_blender(dir: &Path, args: &[String]) {
    let log_path = dir.join("blender.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let mut child = Command::new("blender")
        .args(["-b", "--factory-startup", "--python-exit-code", "1"])
        .arg("--python")
        .arg(common::repo_path("tests/blender/read_exr.py"))
        .arg("--")
        .args(args)
        .stdin(Stdio::null())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > BLENDER_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "blender ran past {BLENDER_TIMEOUT:?}:\n{}",
                std::fs::read_to_string(&log_path).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    eprintln!("blender ran for {:.2?}", started.elapsed());
    assert!(
        status.success(),
        "blender failed ({status}):\n{}",
        std::fs::read_to_string(&log_path).unwrap_or_default()
    );
}

/// The first part's channels by name, and its data window's size.
fn channels(path: &Path) -> (BTreeMap<String, Vec<f32>>, (usize, usize)) {
    let image = common::read_exr(path);
    let layer = &image.layer_data[0];
    (
        common::channels_by_name(layer),
        (layer.size.width(), layer.size.height()),
    )
}

/// The manifest of the file's CryptoObject layer: object name to hex id.
fn manifest(path: &Path) -> BTreeMap<String, String> {
    let image = common::read_exr(path);
    serde_json::from_str(&common::cryptomatte_attribute(
        &image.layer_data[0],
        "manifest",
    ))
    .unwrap()
}

fn id_of_hex(hex: &str) -> f32 {
    f32::from_bits(u32::from_str_radix(hex, 16).unwrap())
}

/// Where `a` and `b` differ (NaN differs from everything, +inf equals
/// +inf), as pixel indices, the first few.
fn differences(a: &[f32], b: &[f32]) -> Vec<(usize, f32, f32)> {
    assert_eq!(a.len(), b.len());
    (0..a.len())
        .filter(|&i| a[i] != b[i])
        .map(|i| (i, a[i], b[i]))
        .take(5)
        .collect()
}

/// What one run of the script saw: the file's channels and manifest, and
/// Blender's report and output channels.
struct Run {
    file: BTreeMap<String, Vec<f32>>,
    manifest: BTreeMap<String, String>,
    report: serde_json::Value,
    blender: BTreeMap<String, Vec<f32>>,
}

/// Renders `scene` (one sample per pixel) with beauty, depth, normals,
/// object ids and Cryptomatte, and has Blender pull the mattes of `names`
/// and pick every id of the manifest, and `12345678`, which is none.
fn render_through_blender(name: &str, scene: &str, names: &[&str]) -> Option<Run> {
    if !blender_installed() {
        return None;
    }
    let mut session = common::session()?;
    let dir = common::scratch_dir(name);
    let scene = common::scene_from(scene)
        .with_values(&[("render.spp", 1.into())])
        .unwrap();
    let request = RenderRequest::new(
        scene,
        AovSet::new([
            Aov::Beauty,
            Aov::Depth,
            Aov::Normal,
            Aov::Object,
            Aov::Cryptomatte,
        ]),
        dir.join("render.exr"),
    );
    session.render_to_files(&request).unwrap();
    common::assert_validation_clean(&session);
    let (file, size) = channels(&request.exr);
    assert_eq!(size, (WIDTH as usize, HEIGHT as usize));
    let manifest = manifest(&request.exr);

    let mut args = vec![
        request.exr.display().to_string(),
        dir.display().to_string(),
        WIDTH.to_string(),
        HEIGHT.to_string(),
    ];
    args.extend(names.iter().map(|name| name.to_string()));
    args.push("--pick".into());
    args.extend(manifest.values().cloned());
    args.push("12345678".into());
    run_blender(&dir, &args);

    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("passes.json")).unwrap()).unwrap();
    eprintln!("blender {}", report["blender"]);
    let (blender, size) = channels(&dir.join("result0001.exr"));
    assert_eq!(size, (WIDTH as usize, HEIGHT as usize));
    Some(Run {
        file,
        manifest,
        report,
        blender,
    })
}

/// Blender's id for each name it was given, as typed: it hashes the name
/// itself, so the id must be the manifest's.
fn assert_ids_are_the_manifests(run: &Run, names: &[&str]) {
    for (index, name) in names.iter().enumerate() {
        let entries = run.report["mattes"][index]["entries"].as_array().unwrap();
        assert_eq!(entries.len(), 1, "{name}: {entries:?}");
        assert_eq!(entries[0]["name"], *name);
        let id = entries[0]["id"].as_f64().unwrap() as f32;
        assert_eq!(
            id.to_bits(),
            id_of_hex(&run.manifest[*name]).to_bits(),
            "{name}: Blender's id {id:e} is not the manifest's {}",
            run.manifest[*name]
        );
    }
}

/// Blender's picker names each id of the manifest with the manifest's name
/// for it; an id not there stays a number (`<5.69045661e-28>`).
fn assert_picks_find_the_manifests_names(run: &Run) {
    let picks: BTreeMap<&str, &str> = run.report["picks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["matte_id"].as_str().unwrap()))
        .collect();
    assert_eq!(picks.len(), run.manifest.len() + 1, "{picks:?}");
    for (name, hex) in &run.manifest {
        assert_eq!(picks[hex.as_str()], name, "Blender's name for {hex}");
    }
    assert!(picks["12345678"].starts_with('<'), "{picks:?}");
}

/// One sample per pixel: the object hit covers its pixel wholly, so each
/// matte is 1 exactly where `object.Y` is its object's id, and 0 elsewhere.
fn assert_mattes_are_the_objects(run: &Run, mattes: &[(&str, f32)]) {
    let object = &run.file["object.Y"];
    for (index, (name, id)) in mattes.iter().enumerate() {
        let matte = &run.blender[&format!("matte{index}.V")];
        let expected: Vec<f32> = object
            .iter()
            .map(|o| if o == id { 1.0 } else { 0.0 })
            .collect();
        let pixels = expected.iter().filter(|m| **m == 1.0).count();
        assert!(pixels > 30, "{name} covers {pixels} pixels");
        assert_eq!(
            differences(matte, &expected),
            [],
            "{name}: Blender's matte against object.Y == {id} (pixel, Blender, expected)"
        );
    }
}

#[test]
fn blender_reads_passes_and_pulls_mattes_by_name() {
    let names = MATTES.map(|(name, _)| name);
    let Some(run) = render_through_blender("blender", SCENE, &names) else {
        return;
    };
    assert_eq!(
        run.manifest.keys().collect::<Vec<_>>(),
        ["ball", "crate", "floor"]
    );
    assert_eq!(run.report["type"], "MULTILAYER", "{:#}", run.report);
    // Single-letter channels go to Combined (R G B A) and Depth (Z); every
    // `pass.X` channel is a pass of the unnamed layer, named as written.
    let outputs: Vec<(&str, &str)> = run.report["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| (o["name"].as_str().unwrap(), o["type"].as_str().unwrap()))
        .collect();
    assert_eq!(
        outputs,
        [
            ("Combined", "RGBA"),
            ("Alpha", "VALUE"),
            ("Depth", "VALUE"),
            ("N", "RGBA"),
            ("CryptoObject00", "RGBA"),
            ("CryptoObject01", "RGBA"),
            ("CryptoObject02", "RGBA"),
            ("object", "VALUE"),
        ]
    );
    assert_ids_are_the_manifests(&run, &names);
    assert_picks_find_the_manifests_names(&run);

    let object = &run.file["object.Y"];
    let flipped: Vec<f32> = object
        .chunks(WIDTH as usize)
        .rev()
        .flatten()
        .copied()
        .collect();
    assert_ne!(*object, flipped, "the scene must not be symmetric");
    assert!(object.iter().filter(|o| **o == -1.0).count() > 100);

    assert_mattes_are_the_objects(&run, &MATTES);

    for (theirs, ours) in [
        ("depth.V", "Z"),
        ("normal.R", "N.X"),
        ("normal.G", "N.Y"),
        ("normal.B", "N.Z"),
        ("combined.R", "R"),
        ("combined.G", "G"),
        ("combined.B", "B"),
        ("combined.A", "A"),
    ] {
        assert_eq!(
            differences(&run.blender[theirs], &run.file[ours]),
            [],
            "Blender's {theirs} against the file's {ours} (pixel, Blender, file)"
        );
    }
}

/// Object names are UTF-8, and so is a Cryptomatte manifest (JSON): a
/// compositor must find `Kugel-ü` under that name.
#[test]
fn blender_reads_utf8_object_names() {
    let scene = SCENE
        .replace("\"ball\"", "\"Kugel-ü\"")
        .replace("\"crate\"", "\"Kiste ∂\"");
    let mattes = [("Kugel-ü", 1.0), ("Kiste ∂", 2.0)];
    let names = mattes.map(|(name, _)| name);
    let Some(run) = render_through_blender("blender-utf8", &scene, &names) else {
        return;
    };
    assert_ids_are_the_manifests(&run, &names);
    assert_picks_find_the_manifests_names(&run);
    assert_mattes_are_the_objects(&run, &mattes);
}
