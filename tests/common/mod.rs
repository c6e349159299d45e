//! Shared test helpers: a validated Vulkan session that fails loudly under
//! `CI=true` when Vulkan is missing, scene loading, and frame comparison.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use vkmarch::film::Frame;
use vkmarch::job::Session;
use vkmarch::render::RenderOptions;
use vkmarch::scene::Scene;
use vkmarch::vk::{DeviceSelector, InstanceOptions};

pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// Prints the validation layer's messages (the library's `log` records) on
/// the test's stderr, which the harness shows when the test fails.
struct TestLogger;

impl log::Log for TestLogger {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        metadata.target() == vkmarch::vk::LOG_TARGET
    }

    fn log(&self, record: &log::Record<'_>) {
        if self.enabled(record.metadata()) {
            eprintln!("vulkan {} {}", record.level(), record.args());
        }
    }

    fn flush(&self) {}
}

pub fn install_logger() {
    static LOGGER: TestLogger = TestLogger;
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
}

/// A session with the Khronos validation layer on. Without Vulkan the test
/// fails under `CI=true`, and elsewhere says loudly that it is skipped.
pub fn session_with(options: RenderOptions) -> Option<Session> {
    install_logger();
    match Session::new(
        &InstanceOptions { validate: true },
        &DeviceSelector::Best,
        options,
    ) {
        Ok(session) => Some(session),
        Err(err) if in_ci() => panic!("CI=true but Vulkan with validation is unavailable: {err}"),
        Err(err) => {
            eprintln!("SKIPPED: Vulkan with validation is unavailable here: {err}");
            None
        }
    }
}

pub fn session() -> Option<Session> {
    session_with(RenderOptions::default())
}

/// Fails the test if the validation layer (core, synchronization and
/// best-practices checks) reported any error, or any warning not on the
/// documented benign list.
pub fn assert_validation_clean(session: &Session) {
    assert!(session.instance.validating(), "validation layer not active");
    assert_eq!(
        (
            session.instance.validation_errors(),
            session.instance.validation_warnings()
        ),
        (0, 0),
        "the validation layer reported errors or warnings (see stderr)"
    );
}

/// Runs the binary from the repository's root, with validation as `args`
/// say (not as the environment does), and fails on any validation message.
pub fn vkmarch(args: &[&str]) -> std::process::Output {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("VKMARCH_VALIDATE")
        .output()
        .expect("the binary runs");
    assert_no_validation_messages(args, &output);
    output
}

/// Fails if the binary's stderr holds any validation message (the binary
/// fails on errors itself; warnings not on the benign list must fail too).
pub fn assert_no_validation_messages(args: &[&str], output: &std::process::Output) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !stderr.contains("vulkan warning") && !stderr.contains("vulkan error"),
        "{args:?}: the validation layer spoke:\n{stderr}"
    );
}

/// An EXR read back through the exr crate: every part, channel and attribute.
pub fn read_exr(path: &Path) -> exr::image::FlatImage {
    use exr::prelude::*;
    read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .unwrap_or_else(|err| panic!("{} does not read back: {err}", path.display()))
}

/// The first part's channels as (name, sample bits), float32 only, for
/// bit-exact comparisons of files.
pub fn exr_channel_bits(image: &exr::image::FlatImage) -> Vec<(String, Vec<u32>)> {
    image.layer_data[0]
        .channel_data
        .list
        .iter()
        .map(|c| {
            let bits = match &c.sample_data {
                exr::image::FlatSamples::F32(v) => v.iter().map(|x| x.to_bits()).collect(),
                other => panic!("{} is not float32: {other:?}", c.name),
            };
            (c.name.to_string(), bits)
        })
        .collect()
}

/// The names of the files in `dir`, sorted.
pub fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Whether Vulkan with validation is here (under `CI=true`, it must be).
pub fn vulkan_available() -> bool {
    session().is_some()
}

pub fn repo_path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

pub fn load_scene(relative: &str) -> Scene {
    Scene::load(&repo_path(relative)).expect("example scene loads")
}

pub fn scene_from(text: &str) -> Scene {
    Scene::parse(text, "test.toml").expect("test scene parses")
}

/// `scene` with every AOV, rendered on the GPU and by the CPU reference.
pub fn render_both(session: &mut Session, scene: &Scene) -> (Frame, Frame) {
    let gpu = session
        .renderer
        .render(scene, &vkmarch::film::AovSet::all())
        .unwrap()
        .frame;
    let cpu = vkmarch::cpu::render(scene, &vkmarch::film::AovSet::all(), 0).unwrap();
    (gpu, cpu)
}

/// A fresh, empty folder for a test's files.
/// Folders of earlier runs, whose test process is gone, are removed, so
/// runs do not pile up in the temporary folder.
pub fn scratch_dir(name: &str) -> PathBuf {
    let prefix = format!("vkmarch-test-{name}-");
    if let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) {
        for entry in entries.flatten() {
            let file_name = entry.file_name();
            let pid = file_name
                .to_str()
                .and_then(|n| n.strip_prefix(&prefix))
                .and_then(|pid| pid.parse::<u32>().ok());
            if pid.is_some_and(|pid| !Path::new(&format!("/proc/{pid}")).exists()) {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
    }
    let dir = std::env::temp_dir().join(format!("{prefix}{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Share of pixels where `a` and `b` agree within `tolerance` on every
/// channel named (infinities must match exactly).
pub fn agreement(a: &Frame, b: &Frame, channels: &[&str], tolerance: f32) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let columns: Vec<(&[f32], &[f32])> = channels
        .iter()
        .map(|name| {
            (
                a.channel(name).unwrap_or_else(|| panic!("no {name} in a")),
                b.channel(name).unwrap_or_else(|| panic!("no {name} in b")),
            )
        })
        .collect();
    let pixels = a.pixel_count();
    let agreeing = (0..pixels)
        .filter(|&i| {
            columns.iter().all(|(x, y)| {
                let (x, y) = (x[i], y[i]);
                x == y || (x - y).abs() <= tolerance
            })
        })
        .count();
    agreeing as f64 / pixels as f64
}

/// Every channel of an EXR part, by name.
pub fn channels_by_name(
    layer: &exr::image::Layer<exr::image::AnyChannels<exr::image::FlatSamples>>,
) -> std::collections::BTreeMap<String, Vec<f32>> {
    layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect()
}

/// The `cryptomatte/<key>/<field>` text attribute of the CryptoObject
/// layer, which must be UTF-8 (as the Cryptomatte specification says).
pub fn cryptomatte_attribute(
    layer: &exr::image::Layer<exr::image::AnyChannels<exr::image::FlatSamples>>,
    field: &str,
) -> String {
    use exr::meta::attribute::{AttributeValue, Text};
    let key = &format!(
        "{:08x}",
        vkmarch::cryptomatte::murmur3_32(b"CryptoObject", 0)
    )[..7];
    let name = format!("cryptomatte/{key}/{field}");
    match layer.attributes.other.get(&Text::from(name.as_str())) {
        Some(AttributeValue::Text(text)) => String::from_utf8(text.as_slice().to_vec())
            .unwrap_or_else(|err| panic!("{name} is not UTF-8: {err}")),
        other => panic!("{name}: {other:?}"),
    }
}

/// Whether the command-line tool `name` is installed; under `CI=true` it
/// must be, elsewhere its test is skipped loudly.
pub fn tool_installed(name: &str) -> bool {
    let found = std::process::Command::new(name)
        .arg("--help")
        .output()
        .is_ok();
    if !found {
        assert!(!in_ci(), "CI=true but {name} is not installed");
        eprintln!("SKIPPED: {name} is not installed");
    }
    found
}

/// Runs `command`, which must succeed; its stdout and stderr together.
pub fn run_tool(command: &mut std::process::Command) -> String {
    let output = command
        .output()
        .unwrap_or_else(|err| panic!("{command:?}: {err}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "{command:?} failed:\n{text}");
    text
}

/// Whether `text` is a number with at most three significant digits that
/// has no more decimals than it needs ("1.85", "36.4", "850", "0.54").
pub fn readable_number(text: &str) -> bool {
    if text.is_empty() || !text.chars().all(|c| c.is_ascii_digit() || c == '.') {
        return false;
    }
    let digits: String = text.chars().filter(char::is_ascii_digit).collect();
    let significant = digits.trim_start_matches('0');
    let (_, decimals) = text.split_once('.').unwrap_or((text, ""));
    !(text.contains('.') && (significant.len() > 3 || decimals.ends_with('0')))
}

/// Whether `text` is a time as people write it: "850 ms", "36.4 s",
/// "1 min 12 s", "2 h 5 min".
pub fn readable_time(text: &str) -> bool {
    let words: Vec<&str> = text.split(' ').collect();
    match words.as_slice() {
        [n, "ms" | "s"] => readable_number(n),
        [m, "min"] | [m, "h"] => m.parse::<u64>().is_ok(),
        [m, "min", s, "s"] | [m, "h", s, "min"] => {
            m.parse::<u64>().is_ok() && s.parse::<u64>().is_ok_and(|s| s < 60)
        }
        _ => false,
    }
}

/// The text attribute `name` of the first part of the EXR at `path`, if set.
pub fn header_text(path: &Path, name: &str) -> Option<String> {
    use exr::meta::attribute::{AttributeValue, Text};
    match read_exr(path).layer_data[0]
        .attributes
        .other
        .get(&Text::from(name))
    {
        Some(AttributeValue::Text(text)) => Some(text.to_string()),
        _ => None,
    }
}
