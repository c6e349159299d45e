//! Fuzzes the scene front end: any bytes, read as TOML and as JSON, must give
//! a scene or an error — never a panic — and any scene that loads must
//! compile to a kernel naga accepts (an error there is a compiler bug).
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use vkmarch::scene::{Format, Scene};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for format in [Format::Toml, Format::Json] {
        // User WGSL files resolve against a folder that does not exist.
        if let Ok(scene) = Scene::parse_in(text, "fuzz", format, Path::new("/nonexistent")) {
            if let Err(err) = scene.compile_kernel() {
                panic!("a scene that loads must compile: {err}\n{}", scene.compiled.wgsl);
            }
        }
    }
});
