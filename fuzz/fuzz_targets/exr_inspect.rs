//! Fuzzes `vkmarch inspect`: any bytes read as an EXR file must give a
//! report or an error — never a panic, an abort on a huge allocation or a
//! hang. The body is `vkmarch::fuzz_entry::exr_inspect`, which
//! tests/fuzz_quick.rs also runs.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| vkmarch::fuzz_entry::exr_inspect(data));
