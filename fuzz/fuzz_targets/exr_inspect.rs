//! Fuzzes `vkmarch inspect`: any bytes read as an EXR file must give a
//! report or an error — never a panic, an abort on a huge allocation or a
//! hang. The body is `bodies::exr_inspect` (fuzz/bodies.rs), which
//! tests/fuzz_quick.rs also runs.
#![no_main]

use libfuzzer_sys::fuzz_target;

// Each target runs one of the bodies.
#[allow(dead_code)]
#[path = "../bodies.rs"]
mod bodies;

fuzz_target!(|data: &[u8]| bodies::exr_inspect(data));
