//! The bodies of the fuzz targets in fuzz_targets/, in a file of their own
//! that each target and tests/fuzz_quick.rs include (`#[path]`), so that the
//! test suite runs the same code over the stored corpus and a few seconds of
//! mutations while cargo-fuzz runs it for hours, and the library carries no
//! fuzzing code. Each takes any bytes and panics only where vkmarch has a
//! bug; every error is fine. They use the crate's public API only.

use std::path::Path;

use vkmarch::scene::{Format, Scene};

/// Any bytes, read as a TOML and as a JSON scene, must give a scene or an
/// error, and any scene that loads must compile to a kernel naga accepts
/// (an error there is a compiler bug).
pub fn scene(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for format in [Format::Toml, Format::Json] {
        // User WGSL files resolve against a folder that does not exist.
        if let Ok(scene) = Scene::parse_in(text, "fuzz", format, Path::new("/nonexistent")) {
            if let Err(err) = vkmarch::assembly::compile(&scene) {
                panic!(
                    "a scene that loads must compile: {err}\n{}",
                    scene.compiled().wgsl
                );
            }
        }
    }
}

/// Any bytes given to `vkmarch inspect` as an EXR file must give a report or
/// an error; a report names the file and every part it found.
pub fn exr_inspect(data: &[u8]) {
    if let Ok(inspection) = vkmarch::output::inspect_bytes(data, "fuzz.exr") {
        assert!(
            inspection.report.starts_with("fuzz.exr: "),
            "{}",
            inspection.report
        );
    }
}
