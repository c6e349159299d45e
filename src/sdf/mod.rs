//! Signed distance functions: the catalogue of primitives and operators that
//! the WGSL library `shaders/lib/sdf.wgsl` provides, mirrored in Rust.

//!
//! Public: the catalogue and the combinators (the Rust twins of the WGSL
//! library) and the compiled scene. The compiler's tree, its table of
//! shapes, its bounds and its evaluator are the crate's own.

pub(crate) mod bounds;
pub mod catalogue;
pub mod compile;
pub mod cull;
pub(crate) mod eval;
pub mod heightfield;
pub mod scene_ops;
pub(crate) mod shapes;
