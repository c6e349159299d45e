//! vkmarch sphere-traces signed distance fields in a Vulkan compute shader and
//! writes EXR and PNG files with per-pixel AOVs (step counts, depth, normals…).
//!
//! Data flows one way: scene file -> [`scene::Scene`] -> push constants ->
//! [`render::Renderer`] (tiles, dispatch, readback) -> [`film::Frame`] ->
//! [`output`] encoders -> files; [`sequence`] repeats that for the frames of
//! an animation, and [`shard`] splits those frames between farm machines.
//! [`cpu`] is the reference tracer the tests hold the GPU to, and
//! [`compare`] measures how far two renders' beauties are apart; [`vk`] is
//! the only module with `unsafe`, and the lint below holds every other one
//! to that.

#![deny(unsafe_code)]

pub mod assembly;
pub mod bench;
pub mod compare;
pub mod cpu;
pub mod cryptomatte;
pub mod diagnostics;
mod error;
pub mod film;
#[doc(hidden)]
pub mod fuzz_entry;
pub mod input;
pub mod interrupt;
pub mod job;
pub mod output;
pub mod progress;
pub mod render;
pub mod scene;
pub mod sdf;
pub mod sequence;
pub mod shader;
pub mod shard;
pub mod stats;
pub mod vk;

pub use error::Error;
