//! Fuzzes the scene front end: any bytes, read as TOML and as JSON, must give
//! a scene or an error — never a panic — and any scene that loads must
//! compile to a kernel naga accepts. The body is `bodies::scene` (fuzz/bodies.rs),
//! which tests/fuzz_quick.rs also runs.
#![no_main]

use libfuzzer_sys::fuzz_target;

// Each target runs one of the bodies.
#[allow(dead_code)]
#[path = "../bodies.rs"]
mod bodies;

fuzz_target!(|data: &[u8]| bodies::scene(data));
