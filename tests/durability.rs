//! Nothing lost, and the same bytes every time, through the binary: renders
//! killed with SIGKILL at points spread over startup, tracing and writing
//! leave only whole files (and their hidden temporaries, which the next run
//! removes); a full disk fails naming the file and leaves nothing; a
//! sequence killed part way and resumed with `--skip-existing` ends as one
//! uninterrupted run, byte for byte; and a render's files do not depend on
//! the run or the tile size.

mod common;

use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

/// Above Linux's largest possible process id (`PID_MAX_LIMIT`, 2^22).
const DEAD_PID: u32 = (1 << 22) + 1;

/// The binary with the validation layer on, run from the repository root.
fn vkmarch<S: AsRef<OsStr>>(args: &[S]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_vkmarch"));
    command
        .arg("--validate")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("VKMARCH_VALIDATE");
    command
}

fn run<S: AsRef<OsStr>>(args: &[S]) -> Output {
    vkmarch(args).output().expect("the binary runs")
}

fn assert_ok(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

fn path_arg(dir: &Path, name: &str) -> String {
    dir.join(name).to_str().expect("a UTF-8 path").to_owned()
}

/// The destination and writer of a hidden temporary, `.NAME.vkmarch-PID.tmp`.
/// `render` with `flags`, then each output flag with its file in `dir`.
fn render_args(flags: &[&str], dir: &Path, outputs: &[(&str, &str)]) -> Vec<String> {
    let mut args: Vec<String> = std::iter::once("render")
        .chain(flags.iter().copied())
        .map(String::from)
        .collect();
    for (flag, name) in outputs {
        args.extend([(*flag).to_owned(), path_arg(dir, name)]);
    }
    args
}

fn temporary_of(entry: &str) -> Option<(String, u32)> {
    let rest = entry.strip_prefix('.')?.strip_suffix(".tmp")?;
    let (name, pid) = rest.rsplit_once(".vkmarch-")?;
    Some((name.to_owned(), pid.parse().ok()?))
}

/// A stats file without what differs from run to run (timings, memory)
/// and with its outputs named by file name, so that runs into different
/// folders compare.
fn stats_content(bytes: &[u8], what: &str) -> serde_json::Value {
    let mut stats: serde_json::Value = serde_json::from_slice(bytes)
        .unwrap_or_else(|err| panic!("{what} is not whole JSON: {err}"));
    let object = stats.as_object_mut().expect("stats are an object");
    for timing in [
        "startup_ms",
        "naga_ms",
        "pipeline_ms",
        "jit_ms",
        "gpu_ms",
        "tile_gpu_ms",
        "readback_ms",
        "encode_ms",
        "total_ms",
        "peak_resident_mb",
    ] {
        assert!(object.remove(timing).is_some(), "{what} has no {timing}");
    }
    let outputs = object["outputs"].as_array_mut().expect("a list of outputs");
    for output in outputs {
        let name = Path::new(output.as_str().unwrap()).file_name().unwrap();
        *output = name.to_string_lossy().into_owned().into();
    }
    stats
}

/// Every file of a finished run, by name.
struct Reference {
    files: BTreeMap<String, Vec<u8>>,
}

impl Reference {
    /// Reads `dir` after a run that succeeded, decoding every file once.
    fn of(dir: &Path) -> Self {
        let mut files = BTreeMap::new();
        for name in common::files_in(dir) {
            assert!(temporary_of(&name).is_none(), "{name} after a finished run");
            let bytes = std::fs::read(dir.join(&name)).unwrap();
            decode(&dir.join(&name), &bytes);
            files.insert(name, bytes);
        }
        assert!(!files.is_empty(), "the reference run wrote nothing");
        Self { files }
    }

    /// Fails unless the file `name` in `dir` is whole and is the
    /// reference's: decoded through its format's reader, and its bytes
    /// (for stats, its content less timings) equal.
    fn assert_whole(&self, dir: &Path, name: &str) {
        let path = dir.join(name);
        let bytes = std::fs::read(&path).unwrap();
        let want = &self.files[name];
        decode(&path, &bytes);
        if name.ends_with(".json") {
            assert_eq!(
                stats_content(&bytes, name),
                stats_content(want, name),
                "{name}"
            );
        } else {
            assert!(
                bytes == *want,
                "{name}: {} bytes, not the reference's {}",
                bytes.len(),
                want.len()
            );
        }
    }
}

/// Reads a file back whole through the reader of its format.
fn decode(path: &Path, bytes: &[u8]) {
    let name = path.display();
    match path.extension().and_then(|e| e.to_str()) {
        Some("exr") => {
            let image = common::read_exr(path);
            let layer = &image.layer_data[0];
            let pixels = layer.size.area();
            for channel in &layer.channel_data.list {
                assert_eq!(channel.sample_data.len(), pixels, "{name}");
            }
        }
        Some("png") => {
            image::load_from_memory(bytes)
                .unwrap_or_else(|err| panic!("{name} does not decode: {err}"));
        }
        Some("json") => {
            serde_json::from_slice::<serde_json::Value>(bytes)
                .unwrap_or_else(|err| panic!("{name} is not whole JSON: {err}"));
        }
        _ => panic!("{name}: not an output vkmarch writes"),
    }
}

/// What the folders held after the kills.
#[derive(Default)]
struct KillTally {
    kills: usize,
    finished_first: usize,
    files_checked: usize,
    temporaries: usize,
    /// Kills after which the killed run's own temporaries were there.
    kills_mid_write: usize,
}

/// Checks `dir` after a kill: every final file whole and the reference's,
/// every other file a hidden temporary of an output written by one of
/// `writers`; and once the last of them, started at `spawned`, has written
/// anything, none but its own (it removes the others before it writes).
fn check_after_kill(
    dir: &Path,
    reference: &Reference,
    writers: &[u32],
    spawned: SystemTime,
    tally: &mut KillTally,
) {
    let latest = *writers.last().unwrap();
    let (mut temporaries, mut wrote) = (Vec::new(), false);
    for name in common::files_in(dir) {
        let path = dir.join(&name);
        if reference.files.contains_key(&name) {
            reference.assert_whole(dir, &name);
            tally.files_checked += 1;
            wrote |= std::fs::metadata(&path).unwrap().modified().unwrap() >= spawned;
            continue;
        }
        let (dest, pid) =
            temporary_of(&name).unwrap_or_else(|| panic!("{name}: neither output nor temporary"));
        assert!(
            reference.files.contains_key(&dest),
            "{name}: a temporary of no output"
        );
        assert!(writers.contains(&pid), "{name}: not of a killed run");
        wrote |= pid == latest && std::fs::metadata(&path).unwrap().len() > 0;
        temporaries.push((name, pid));
    }
    if wrote {
        let older: Vec<_> = temporaries
            .iter()
            .filter(|(_, pid)| *pid != latest)
            .collect();
        assert!(older.is_empty(), "left by earlier runs: {older:?}");
    }
    tally.temporaries += temporaries.len();
    tally.kills_mid_write += usize::from(temporaries.iter().any(|(_, pid)| *pid == latest));
}

/// One way to run the binary, with every kind of output.
struct Case {
    name: &'static str,
    args: Vec<String>,
    dir: PathBuf,
    reference: Reference,
    /// Wall time of the uninterrupted run.
    wall: Duration,
}

impl Case {
    /// Runs `args(dir)` once uninterrupted into a folder of its own for the
    /// reference, and prepares `dir` for the kills.
    fn new(name: &'static str, args: impl Fn(&Path) -> Vec<String>) -> Self {
        let reference_dir = common::scratch_dir(&format!("durability-{name}-reference"));
        let reference_args = args(&reference_dir);
        let started = Instant::now();
        let output = run(&reference_args);
        let wall = started.elapsed();
        assert_ok(&output);
        let reference = Reference::of(&reference_dir);
        let _ = std::fs::remove_dir_all(&reference_dir);
        let dir = common::scratch_dir(&format!("durability-{name}-killed"));
        Self {
            name,
            args: args(&dir),
            dir,
            reference,
            wall,
        }
    }

    fn command(&self) -> Command {
        vkmarch(&self.args)
    }
}

#[test]
fn sigkill_at_any_point_leaves_only_whole_files() {
    if !common::vulkan_available() {
        return;
    }
    let started = Instant::now();
    // A sequence with every AOV, the PNG views and stats; and a still split
    // into one EXR per AOV with a contact sheet. Encoding and writing are
    // most of either run, so most kills land while files are being written.
    let sequence = Case::new("sequence", |dir| {
        render_args(
            &[
                "examples/orbit.toml",
                "--frames",
                "0..3",
                "--width",
                "160",
                "--height",
                "120",
                "--aov",
                "all",
                "--png-aov",
                "steps,normal",
            ],
            dir,
            &[
                ("-o", "f_####.exr"),
                ("--png", "f_####.png"),
                ("--stats", "f_####.json"),
            ],
        )
    });
    let still = Case::new("still", |dir| {
        render_args(
            &[
                "examples/lit.toml",
                "--width",
                "192",
                "--height",
                "108",
                "--aov",
                "all",
                "--split-aovs",
            ],
            dir,
            &[
                ("-o", "still.exr"),
                ("--png", "still.png"),
                ("--contact-sheet", "sheet.png"),
                ("--stats", "still.json"),
            ],
        )
    });
    assert!(sequence.reference.files.len() >= 15);
    assert!(still.reference.files.len() >= 20);

    // Each kill comes a fraction of a run's length after the start: the
    // fractions i * 0.618... mod 1 (the golden ratio's), spread evenly over
    // startup, tracing and writing however many there are. A run that ends
    // before its kill (the machine got faster than the reference run) is
    // checked all the same, shortens the length used, and does not count.
    const KILLS_PER_CASE: usize = 16;
    const GOLDEN: f64 = 0.618_033_988_749_895;
    let mut tally = KillTally::default();
    for case in [&sequence, &still] {
        let mut writers = Vec::new();
        let (mut length, mut kills) = (case.wall, 0);
        for i in 0.. {
            if kills == KILLS_PER_CASE {
                break;
            }
            assert!(
                i < 3 * KILLS_PER_CASE,
                "{}: runs end before their kill",
                case.name
            );
            let delay = length.mul_f64((i as f64 * GOLDEN).fract());
            let mut child = case
                .command()
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            let spawned = SystemTime::now();
            writers.push(child.id());
            std::thread::sleep(delay);
            if let Some(status) = child.try_wait().unwrap() {
                assert!(status.success(), "{}: {status}", case.name);
                tally.finished_first += 1;
                length = delay;
            } else {
                child.kill().unwrap();
                child.wait().unwrap();
                kills += 1;
            }
            check_after_kill(&case.dir, &case.reference, &writers, spawned, &mut tally);
        }
        tally.kills += kills;
        // A rerun finishes every file and removes what the killed runs left;
        // one with --skip-existing then renders nothing, and still removes
        // a temporary that a dead process left of a whole file.
        let clean = |what: &str| {
            assert_eq!(
                common::files_in(&case.dir),
                case.reference.files.keys().cloned().collect::<Vec<_>>(),
                "{}: {what} leaves exactly the outputs",
                case.name
            );
        };
        assert_ok(&case.command().output().unwrap());
        clean("a rerun");
        let whole = case.reference.files.keys().next().unwrap();
        let planted = format!(".{whole}.vkmarch-{DEAD_PID}.tmp");
        std::fs::write(case.dir.join(planted), b"partial").unwrap();
        let mut skipping = case.args.clone();
        skipping.push("--skip-existing".into());
        let stderr = assert_ok(&run(&skipping));
        assert!(stderr.contains("nothing to render"), "{stderr}");
        clean("a rerun skipping every file");
        for name in case.reference.files.keys() {
            case.reference.assert_whole(&case.dir, name);
            tally.files_checked += 1;
        }
        let _ = std::fs::remove_dir_all(&case.dir);
    }
    eprintln!(
        "sigkill: {} kills ({} runs finished first), {} files checked whole, {} temporaries seen, {} kills while the run had files open; runs of {:.2} s and {:.2} s; {:.1} s in all",
        tally.kills,
        tally.finished_first,
        tally.files_checked,
        tally.temporaries,
        tally.kills_mid_write,
        sequence.wall.as_secs_f64(),
        still.wall.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    assert!(
        tally.kills_mid_write >= tally.kills / 4,
        "only {} of {} kills landed while the run had files open",
        tally.kills_mid_write,
        tally.kills
    );
}

/// A small tmpfs mounted over a folder, unmounted on drop (a failing test
/// included), or, where this process may not mount, a plan to mount it in
/// a user and mount namespace of `unshare` around each command.
struct SmallDisk {
    dir: PathBuf,
    size: u64,
    /// Mounted here; otherwise every command goes through `unshare`.
    mounted: bool,
}

impl SmallDisk {
    /// Mounts `size` bytes (rounded up to pages) over a fresh folder;
    /// `None` (failing under CI) when neither mounting nor `unshare` works.
    fn new(name: &str, size: u64) -> Option<Self> {
        let dir = common::scratch_dir(name);
        let size_option = format!("size={size}");
        let mounted = std::env::var_os("VKMARCH_TEST_UNSHARE").is_none()
            && Command::new("mount")
                .args(["-t", "tmpfs", "-o", &size_option, "tmpfs"])
                .arg(&dir)
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
        let disk = Self { dir, size, mounted };
        if mounted || disk.shell("true").status.success() {
            return Some(disk);
        }
        let why =
            "cannot mount a tmpfs: not root, and `unshare --user --map-root-user --mount` fails";
        assert!(!common::in_ci(), "CI=true but {why}");
        eprintln!("SKIPPED: {why}");
        None
    }

    /// Runs `script` in sh where the small disk is mounted at `$DISK`.
    fn shell(&self, script: &str) -> Output {
        let mount = format!(
            "mount -t tmpfs -o size={} tmpfs \"$DISK\" || exit 125; ",
            self.size
        );
        let mut command = if self.mounted {
            Command::new("sh")
        } else {
            let mut unshare = Command::new("unshare");
            unshare.args(["--user", "--map-root-user", "--mount", "sh"]);
            unshare
        };
        command
            .arg("-c")
            .arg(if self.mounted {
                script.to_owned()
            } else {
                mount + script
            })
            .env("DISK", &self.dir)
            .env("VKMARCH", env!("CARGO_BIN_EXE_vkmarch"))
            .env_remove("VKMARCH_VALIDATE")
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        command.output().expect("sh runs")
    }

    /// Renders with `args` (`out/NAME` naming a file on the disk) and lists
    /// the disk afterwards: the run's output and the names of the files left.
    fn render(&self, args: &[&str]) -> (Output, Vec<String>) {
        let quoted: Vec<String> = args
            .iter()
            .map(|a| match a.strip_prefix("out/") {
                Some(file) => format!("\"$DISK/{file}\""),
                None => format!("'{a}'"),
            })
            .collect();
        // The listing goes to stdout after a line of its own, since with
        // `unshare` the mount is gone once the shell exits.
        let script = format!(
            "\"$VKMARCH\" --validate --quiet {} >/dev/null; rc=$?; echo '--- listing'; ls -A \"$DISK\"; exit $rc",
            quoted.join(" ")
        );
        let output = self.shell(&script);
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        let (_, listing) = stdout
            .split_once("--- listing\n")
            .unwrap_or_else(|| panic!("no listing: {stdout}"));
        let mut names: Vec<String> = listing.lines().map(str::to_owned).collect();
        names.sort();
        (output, names)
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        if self.mounted {
            let _ = Command::new("umount").arg(&self.dir).status();
        }
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// The sizes of the files `args` writes into a fresh folder, by name.
fn output_sizes(name: &str, args: &[&str]) -> BTreeMap<String, u64> {
    let dir = common::scratch_dir(name);
    let args: Vec<String> = args
        .iter()
        .map(|a| match a.strip_prefix("out/") {
            Some(file) => path_arg(&dir, file),
            None => (*a).to_owned(),
        })
        .collect();
    assert_ok(&run(&args));
    let sizes = common::files_in(&dir)
        .into_iter()
        .map(|n| {
            let size = std::fs::metadata(dir.join(&n)).unwrap().len();
            (n, size)
        })
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    sizes
}

/// Whole pages, as tmpfs counts them.
fn pages(bytes: u64) -> u64 {
    bytes.div_ceil(4096) * 4096
}

/// Fails unless `output` is a clean failure for lack of space naming one
/// of `files` on `disk` (which one may be a race between writer threads).
fn assert_no_space(output: &Output, disk: &SmallDisk, files: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_ne!(output.status.code(), Some(125), "mounting failed: {stderr}");
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let named = files.iter().any(|file| {
        stderr.contains(&format!(
            "cannot write {}: no space left on the device; free some space there, or write the outputs to another disk",
            disk.dir.join(file).display()
        ))
    });
    assert!(named, "not about {files:?}: {stderr}");
    assert_eq!(stderr.matches("os error").count(), 0, "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    stderr
}

#[test]
fn a_full_disk_fails_naming_the_file_and_leaves_nothing() {
    if !common::vulkan_available() {
        return;
    }
    // 1. Nothing fits: the EXR (every AOV, about 450 kB) runs out of
    // space while it streams.
    let Some(disk) = SmallDisk::new("durability-full", 256 * 1024) else {
        return;
    };
    let args = [
        "render",
        "examples/orbit.toml",
        "--width",
        "160",
        "--height",
        "120",
        "--aov",
        "all",
        "-o",
        "out/a.exr",
        "--png",
        "out/a.png",
        "--stats",
        "out/a.json",
    ];
    let (output, left) = disk.render(&args);
    assert_no_space(&output, &disk, &["a.exr", "a.png"]);
    assert_eq!(left, Vec::<String>::new(), "no output and no temporary");
    drop(disk);

    // 2. The streamed EXR and PNG fit, the contact sheet written after them
    // does not: still no file at all.
    let still = [
        "render",
        "examples/orbit.toml",
        "--width",
        "160",
        "--height",
        "120",
        "--aov",
        "beauty,steps",
        "-o",
        "out/b.exr",
        "--png",
        "out/b.png",
        "--contact-sheet",
        "out/sheet.png",
    ];
    let sizes = output_sizes("durability-full-sizes", &still);
    assert!(sizes["sheet.png"] > 2 * 4096, "{sizes:?}");
    let room = pages(sizes["b.exr"]) + pages(sizes["b.png"]) + 4096;
    let Some(disk) = SmallDisk::new("durability-full", room) else {
        return;
    };
    let (output, left) = disk.render(&still);
    assert_no_space(&output, &disk, &["sheet.png"]);
    assert_eq!(left, Vec::<String>::new(), "no output and no temporary");
    drop(disk);

    // 3. A sequence whose first frame fits and second does not: the first
    // stays whole, the second leaves nothing.
    let sequence = [
        "render",
        "examples/orbit.toml",
        "--frames",
        "0..2",
        "--width",
        "160",
        "--height",
        "120",
        "--aov",
        "beauty,steps,depth",
        "-o",
        "out/f_#.exr",
        "--png",
        "out/f_#.png",
    ];
    let sizes = output_sizes("durability-full-sizes", &sequence);
    let room = pages(sizes["f_0.exr"]) + pages(sizes["f_0.png"]) + 4096;
    assert!(pages(sizes["f_1.exr"]) > 4096, "{sizes:?}");
    let Some(disk) = SmallDisk::new("durability-full", room) else {
        return;
    };
    let (output, left) = disk.render(&sequence);
    let stderr = assert_no_space(&output, &disk, &["f_1.exr", "f_1.png"]);
    assert!(stderr.contains("frame 1 (t = "), "{stderr}");
    assert_eq!(
        left,
        ["f_0.exr", "f_0.png"],
        "frame 0 whole, frame 1 absent"
    );
    drop(disk);

    // 4. Only the beauty PNG is on the small disk, the EXR beside it has
    // room: the PNG's writer fails first, and the EXR's, whose bands then
    // stop coming, is not the one to report.
    let Some(disk) = SmallDisk::new("durability-full", 8 * 1024) else {
        return;
    };
    let roomy = common::scratch_dir("durability-full-roomy");
    let exr = path_arg(&roomy, "c.exr");
    let args = [
        "render",
        "examples/repetition.toml",
        "--width",
        "640",
        "--height",
        "360",
        "-o",
        &exr,
        "--png",
        "out/c.png",
    ];
    let (output, left) = disk.render(&args);
    assert_no_space(&output, &disk, &["c.png"]);
    assert_eq!(left, Vec::<String>::new());
    assert_eq!(common::files_in(&roomy), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&roomy);
}

/// The orbit example's frames 0..8, small, into `dir`.
fn orbit_frames(dir: &Path, extra: &[&str]) -> Command {
    let (exr, png) = (path_arg(dir, "f_####.exr"), path_arg(dir, "f_####.png"));
    let mut args = vec![
        "render",
        "examples/orbit.toml",
        "--frames",
        "0..8",
        "--width",
        "128",
        "--height",
        "96",
        "--png-aov",
        "steps",
        "-o",
        &exr,
        "--png",
        &png,
    ];
    args.extend_from_slice(extra);
    vkmarch(&args)
}

/// Waits (polling every millisecond) until `ready` says so, or the child ends.
fn wait_until(child: &mut std::process::Child, ready: impl Fn() -> bool) -> bool {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if ready() {
            return true;
        }
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        assert!(Instant::now() < deadline, "nothing happened for 60 s");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn a_killed_sequence_resumed_with_skip_existing_ends_as_one_run() {
    if !common::vulkan_available() {
        return;
    }
    let whole = common::scratch_dir("durability-resume-whole");
    assert_ok(&orbit_frames(&whole, &[]).output().unwrap());
    let reference = Reference::of(&whole);
    assert_eq!(reference.files.len(), 24);

    // Where each run is killed: just after frame 0's EXR appears (its PNGs
    // may still be temporaries), while frame 3's files are temporaries
    // (mid-write), and once frame 5 is whole. Each kill is followed by a
    // resume that is itself killed at the next point; the last runs through.
    let dir = common::scratch_dir("durability-resume");
    let exists = |name: &str| dir.join(name).exists();
    let temporary = |name: &str| {
        common::files_in(&dir)
            .iter()
            .any(|n| temporary_of(n).is_some_and(|(dest, _)| dest == name))
    };
    let points: [(&str, &dyn Fn() -> bool); 3] = [
        ("frame 0's EXR appeared", &|| exists("f_0000.exr")),
        ("frame 3 being written", &|| temporary("f_0003.exr")),
        ("frame 5 whole", &|| {
            exists("f_0005.exr") && exists("f_0005.png") && exists("f_0005.steps.png")
        }),
    ];
    let mut killed_at = Vec::new();
    for (what, ready) in points {
        let mut child = orbit_frames(&dir, &["--skip-existing"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        assert!(wait_until(&mut child, ready), "the run ended before {what}");
        child.kill().unwrap();
        child.wait().unwrap();
        let names = common::files_in(&dir);
        for name in &names {
            if temporary_of(name).is_none() {
                reference.assert_whole(&dir, name);
            }
        }
        let whole_frames = (0..8)
            .filter(|f| {
                ["exr", "png", "steps.png"]
                    .iter()
                    .all(|ext| exists(&format!("f_{f:04}.{ext}")))
            })
            .count();
        killed_at.push(format!(
            "{what}: {} files, {whole_frames} whole frames",
            names.len()
        ));
    }
    let resumed = orbit_frames(&dir, &["--skip-existing"]).output().unwrap();
    let stderr = assert_ok(&resumed);
    assert!(stderr.contains("existing"), "{stderr}");
    assert_eq!(common::files_in(&dir), common::files_in(&whole));
    for name in common::files_in(&whole) {
        assert!(
            std::fs::read(dir.join(&name)).unwrap() == reference.files[&name],
            "{name} differs from the uninterrupted run's"
        );
    }
    eprintln!("resume: killed at {}", killed_at.join("; "));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&whole);
}

/// One render's EXR and PNGs, by name.
fn render_files(dir: &Path, scene: &str, extra: &[&str]) -> BTreeMap<String, Vec<u8>> {
    for name in common::files_in(dir) {
        std::fs::remove_file(dir.join(name)).unwrap();
    }
    let (exr, png) = (path_arg(dir, "d.exr"), path_arg(dir, "d.png"));
    let mut args = vec![
        "render",
        scene,
        "--width",
        "100",
        "--height",
        "60",
        "--aov",
        "all",
        "--png-aov",
        "steps,normal",
        "-o",
        &exr,
        "--png",
        &png,
    ];
    args.extend_from_slice(extra);
    assert_ok(&run(&args));
    common::files_in(dir)
        .into_iter()
        .map(|name| {
            let bytes = std::fs::read(dir.join(&name)).unwrap();
            (name, bytes)
        })
        .collect()
}

#[test]
fn the_same_render_makes_the_same_bytes_at_any_tile_size() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("durability-determinism");
    // The tutorial's exact march; shadows, occlusion and 4 samples with a
    // Gaussian filter; an animated frame; and 3 box-filtered samples.
    let scenes: [(&str, &[&str]); 4] = [
        ("examples/seed/displaced.toml", &[]),
        ("examples/lit.toml", &[]),
        ("examples/orbit.toml", &["--time", "1.3"]),
        (
            "examples/smooth-blob.toml",
            &["--spp", "3", "--filter", "box"],
        ),
    ];
    // 100x60 in tiles of 16 (a ragged last row and column), again, 64x32,
    // one tile for the whole image, and 23x17, which divides neither side.
    let tiles = ["16", "16", "64x32", "100x60", "23x17"];
    let mut compared = 0;
    for (scene, extra) in scenes {
        let runs: Vec<_> = tiles
            .iter()
            .map(|tile| {
                let mut args = extra.to_vec();
                args.extend(["--tile", tile]);
                render_files(&dir, scene, &args)
            })
            .collect();
        let first = &runs[0];
        assert_eq!(first.len(), 4, "{scene}: {:?}", first.keys());
        for (tile, run) in tiles.iter().zip(&runs).skip(1) {
            assert_eq!(
                run.keys().collect::<Vec<_>>(),
                first.keys().collect::<Vec<_>>()
            );
            for (name, bytes) in run {
                if *bytes == first[name] {
                    compared += 1;
                    continue;
                }
                // Say which channel differs, and where, before failing.
                let what = if name.ends_with(".exr") {
                    let image = |bytes: &[u8]| {
                        let path = dir.join(format!("compare-{name}"));
                        std::fs::write(&path, bytes).unwrap();
                        common::exr_channel_bits(&common::read_exr(&path))
                    };
                    let (a, b) = (image(&first[name]), image(bytes));
                    let differing: Vec<String> = a
                        .iter()
                        .zip(&b)
                        .filter_map(|((channel, x), (_, y))| {
                            let n = x.iter().zip(y).filter(|(p, q)| p != q).count();
                            (n > 0).then(|| format!("{channel}: {n} pixels"))
                        })
                        .collect();
                    format!("channels differ: {differing:?} (none: the header)")
                } else {
                    "the bytes differ".to_owned()
                };
                panic!("{scene}: {name} with --tile {tile} against --tile 16: {what}");
            }
        }
    }
    assert_eq!(compared, 4 * 4 * 4);
    let _ = std::fs::remove_dir_all(&dir);
}
