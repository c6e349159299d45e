//! The documentation's commands run: every `vkmarch` command in a fenced
//! shell block of README.md, RELIABILITY.md and docs/ is run (at a small
//! size, a few frames) in a scratch folder beside the repository's examples,
//! and must succeed; every other command there is of a kind this test names
//! as not run here, with the reason, so a new command cannot slip past
//! unclassified. The README's synopsis lists every subcommand and flag the
//! binary has, and the fuzzing instructions are the same in both places.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

const DOCS: [&str; 3] = ["README.md", "RELIABILITY.md", "docs/scene-format.md"];

/// Commands the docs show that this test does not run, by how they start.
const NOT_RUN: [(&str, &str); 11] = [
    ("apt-get ", "installs packages (.ci/run does)"),
    ("pip install ", "installs a Python package (.ci/run does)"),
    ("cargo test", "the test suite itself"),
    ("cargo install ", "installs a tool"),
    ("cargo build ", "builds what the test already runs"),
    (
        "cargo run --release --example soak",
        "a 1000-render soak (RELIABILITY.md)",
    ),
    (
        "cargo run --release --example ",
        "a release build of an example (tests/examples.rs runs each)",
    ),
    ("cd fuzz && ", "minutes of fuzzing"),
    (
        "oiiotool ",
        "joins the parts of a sharded render with another tool",
    ),
    ("sbatch ", "needs a Slurm cluster (tests/slurm.rs runs one)"),
    (
        "vkmarch watch ",
        "runs until stopped (tests/watch.rs starts it, edits files and stops it)",
    ),
];

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// The bodies of `doc`'s fenced blocks whose info string is a shell's, with
/// the line each starts on; indented fences (in lists) count too.
fn shell_blocks(doc: &str) -> Vec<(usize, Vec<String>)> {
    let text = std::fs::read_to_string(repo(doc)).unwrap();
    let mut blocks = Vec::new();
    let mut open: Option<(usize, bool, Vec<String>)> = None;
    for (number, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if let Some(info) = trimmed.strip_prefix("```") {
            match open.take() {
                Some((start, true, body)) => blocks.push((start, body)),
                Some(_) => {}
                None => {
                    let shell = matches!(info.trim(), "sh" | "bash" | "shell" | "console");
                    open = Some((number + 1, shell, Vec::new()));
                }
            }
        } else if let Some((_, _, body)) = open.as_mut() {
            body.push(trimmed.to_owned());
        }
    }
    blocks
}

/// A block's commands: comments and blank lines dropped, `\` continuations
/// joined, a `for ... done` loop kept whole.
fn commands(block: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut current = String::new();
    let mut in_loop = false;
    for line in block {
        let line = line.trim();
        if current.is_empty() && (line.is_empty() || line.starts_with('#')) {
            continue;
        }
        if let Some(start) = line.strip_suffix('\\') {
            current.push_str(start);
            current.push(' ');
            continue;
        }
        current.push_str(line);
        if current.starts_with("for ") || current.starts_with("while ") {
            in_loop = true;
        }
        if in_loop && line != "done" && !line.ends_with("; done") {
            current.push('\n');
            continue;
        }
        in_loop = false;
        out.push(std::mem::take(&mut current));
    }
    out
}

/// A `vkmarch` on PATH that runs the suite's binary with the documented
/// sizes made small: --width/--height become 48x32 (and are added to a
/// `render` that has none), --frames keeps at most three frames.
fn shim(dir: &Path) -> PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let script = r#"#!/usr/bin/env bash
set -euo pipefail
shrink() {
    if [[ $1 =~ ^([0-9]+)\.\.(=?)([0-9]+)$ ]]; then
        local a=${BASH_REMATCH[1]} b=${BASH_REMATCH[3]}
        [[ -n ${BASH_REMATCH[2]} ]] && b=$((b + 1))
        echo "$a..$(( b < a + 3 ? b : a + 3 ))"
    else
        echo "$1"
    fi
}
args=("$@"); out=(); sized=0
for ((k = 0; k < ${#args[@]}; k++)); do
    a=${args[$k]}
    case $a in
        --width) out+=(--width 48); k=$((k + 1)); sized=1 ;;
        --height) out+=(--height 32); k=$((k + 1)); sized=1 ;;
        --width=*) out+=(--width=48); sized=1 ;;
        --height=*) out+=(--height=32); sized=1 ;;
        --frames) out+=(--frames "$(shrink "${args[$((k + 1))]}")"); k=$((k + 1)) ;;
        *) out+=("$a") ;;
    esac
done
if [[ ${args[0]:-} == render && $sized == 0 ]]; then out+=(--width 48 --height 32); fi
exec "$VKMARCH_REAL" "${out[@]}"
"#;
    let path = bin.join("vkmarch");
    std::fs::write(&path, script).unwrap();
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    bin
}

#[test]
fn every_documented_command_runs() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("docs-commands");
    for linked in ["examples", "deploy", "benches"] {
        std::os::unix::fs::symlink(repo(linked), dir.join(linked)).unwrap();
    }
    let bin = shim(&dir);
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut ran = 0;
    let mut failures = Vec::new();
    let mut unclassified = Vec::new();
    for doc in DOCS {
        for (line, block) in shell_blocks(doc) {
            for command in commands(&block) {
                let command = command.replace("cargo run --release -- ", "vkmarch ");
                // First: `vkmarch watch` is a vkmarch command that never exits.
                if NOT_RUN.iter().any(|(start, _)| command.starts_with(start)) {
                    continue;
                }
                let runs = command.starts_with("vkmarch ")
                    || ((command.starts_with("for ") || command.starts_with("while "))
                        && command.contains("vkmarch "));
                if !runs {
                    unclassified.push(format!("{doc}:{line}: {command}"));
                    continue;
                }
                let output = Command::new("bash")
                    .args(["-euo", "pipefail", "-c", &command])
                    .current_dir(&dir)
                    .env("PATH", &path)
                    .env("VKMARCH_REAL", env!("CARGO_BIN_EXE_vkmarch"))
                    .env("VKMARCH_VALIDATE", "true")
                    .output()
                    .unwrap();
                ran += 1;
                if !output.status.success() {
                    failures.push(format!(
                        "{doc}:{line}: {command}\n{}",
                        String::from_utf8_lossy(&output.stderr)
                    ));
                }
            }
        }
    }
    assert!(
        unclassified.is_empty(),
        "commands neither run nor named in NOT_RUN: {unclassified:#?}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(ran >= 15, "only {ran} commands ran");
}

/// The synopsis under "## Command line" names every subcommand of
/// `vkmarch --help` and every long flag of each one's `--help`.
#[test]
fn the_synopsis_lists_every_subcommand_and_flag() {
    let readme = std::fs::read_to_string(repo("README.md")).unwrap();
    let section = readme.split("## Command line").nth(1).unwrap();
    let synopsis = section.split("```").nth(1).unwrap();
    let help = |args: &[&str]| {
        let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
            .args(args)
            .output()
            .unwrap();
        String::from_utf8(output.stdout).unwrap()
    };
    let top = help(&["--help"]);
    let subcommands: Vec<&str> = top
        .split("Commands:")
        .nth(1)
        .unwrap()
        .split("Options:")
        .next()
        .unwrap()
        .lines()
        .filter_map(|line| line.split_whitespace().next())
        .filter(|name| *name != "help")
        .collect();
    assert!(subcommands.len() >= 7, "{subcommands:?}");
    let mut missing = Vec::new();
    for sub in subcommands {
        let lines: String = synopsis
            .split("\nvkmarch ")
            .filter(|entry| entry.starts_with(&format!("{sub} ")) || entry.trim() == sub)
            .collect();
        if lines.is_empty() {
            missing.push(format!("vkmarch {sub}"));
            continue;
        }
        let sub_help = help(&[sub, "--help"]);
        // An option's line starts with its flags: `-o, --output <OUT.exr>`.
        let flags = sub_help
            .lines()
            .map(str::trim_start)
            .filter(|line| line.starts_with('-'))
            .filter_map(|line| line.split_whitespace().find(|w| w.starts_with("--")))
            .map(|word| word.trim_end_matches(','));
        for flag in flags {
            let global = ["--help", "--validate", "--device", "--quiet", "--output"];
            if !global.contains(&flag)
                && !lines.contains(&format!("{flag} "))
                && !lines.contains(&format!("{flag}]"))
            {
                missing.push(format!("vkmarch {sub} {flag}"));
            }
        }
    }
    missing.sort();
    missing.dedup();
    assert!(
        missing.is_empty(),
        "the README's synopsis lacks {missing:?}"
    );
}

/// README.md and RELIABILITY.md give the same fuzzing commands.
#[test]
fn the_fuzz_commands_agree() {
    let fuzz_commands = |doc: &str| {
        let mut found: Vec<String> = shell_blocks(doc)
            .iter()
            .flat_map(|(_, block)| commands(block))
            .filter(|command| command.contains("cargo fuzz run"))
            .collect();
        found.sort();
        found
    };
    let readme = fuzz_commands("README.md");
    assert!(readme.len() >= 2, "{readme:?}");
    assert_eq!(readme, fuzz_commands("RELIABILITY.md"));
}

/// `inspect` and `--stats` name the scene alike: by its file name, as the
/// EXR header records it; the stats add the path as given.
#[test]
fn inspect_and_stats_name_the_scene_alike() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("docs-scene-name");
    let binary = env!("CARGO_BIN_EXE_vkmarch");
    let exr = dir.join("flat.exr");
    let stats = dir.join("flat.json");
    let output = Command::new(binary)
        .args([
            "render",
            "examples/seed/flat.toml",
            "--width",
            "16",
            "--height",
            "16",
            "-o",
        ])
        .arg(&exr)
        .arg("--stats")
        .arg(&stats)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(json["scene"], "flat.toml");
    assert_eq!(json["scene_path"], "examples/seed/flat.toml");
    let inspect = Command::new(binary)
        .arg("inspect")
        .arg(&exr)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&inspect.stdout);
    assert!(report.contains("scene = flat.toml"), "{report}");
}
