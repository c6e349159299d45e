//! Signed distance functions: the catalogue of primitives and operators that
//! the WGSL library `shaders/lib/sdf.wgsl` provides, mirrored in Rust.

//!
//! Public: the catalogue and the combinators (the Rust twins of the WGSL
//! library), the object tree a scene file writes (`node`, checked against
//! the table of shapes) and the compiled scene. The scene module holds the
//! document around the tree and depends on this one, never the reverse.
//! The table of shapes, the rules a value must meet (`check`), the bounds
//! and the evaluator are the crate's own.

pub(crate) mod bounds;
pub mod catalogue;
pub(crate) mod check;
pub mod compile;
pub mod cull;
pub(crate) mod eval;
pub(crate) mod generate;
pub mod heightfield;
pub(crate) mod keys;
pub(crate) mod lower;
pub mod node;
pub mod scene_ops;
pub(crate) mod shapes;
pub(crate) mod value;
