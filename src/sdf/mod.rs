//! Signed distance functions: the catalogue of primitives and operators that
//! the WGSL library `shaders/lib/sdf.wgsl` provides, mirrored in Rust.

pub mod bounds;
pub mod catalogue;
pub mod compile;
pub mod eval;
pub mod scene_ops;
pub mod shapes;
