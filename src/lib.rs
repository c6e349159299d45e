//! vkmarch sphere-traces signed distance fields in a Vulkan compute shader and
//! writes EXR and PNG files with per-pixel AOVs (step counts, depth, normals…).
//!
//! Data flows one way, and the modules follow it: a scene file ->
//! [`scene::Scene`] (parsed, validated, animated) -> [`sdf`] (the field as
//! an IR, then WGSL) -> [`assembly`] (the kernel's segments) -> [`shader`]
//! (naga: WGSL to validated SPIR-V) -> [`vk`] (the pipeline) ->
//! [`render::Renderer`] (tiles, dispatch, readback) -> [`film::Frame`] (and,
//! for a deep output, a [`march::MarchBand`] of every sample's march) ->
//! [`output`] encoders -> files. [`job`] runs one render from request to
//! files, [`sequence`] repeats it for the frames of an animation, [`shard`]
//! splits those frames between farm machines, and [`plan`] turns a render
//! job (`render`'s flags, a batch manifest's job) into the requests those
//! render, naming the field of any bad input. [`cpu`] is the reference
//! tracer the tests hold the GPU to, and [`compare`] measures how far two
//! renders' beauties are apart. [`vk`] is the only module with `unsafe`:
//! the lint below holds every other one to that, and another holds every
//! public item to a doc comment.
//!
//! # Layers
//!
//! The imports run one way too. The modules stand in layers, lowest first;
//! a module's code outside its tests imports only from layers below its
//! own, never from its own layer or above, so no two modules import each
//! other, however indirectly. `tests/layers.rs` reads every `crate::` and
//! `super::` path under `src/` and holds the build to this list; a new
//! module needs a place in it.
//!
//! 1. [`input`], [`interrupt`], [`progress`], [`hash`], [`suggest`],
//!    [`shard`]: import nothing of the crate
//! 2. [`shader`]: naga, and the kernel's interface reflected by build.rs
//! 3. [`vk`], [`sdf`], [`environment`], [`texture`], [`film`]: the device,
//!    the field (its table of shapes, its tree of nodes and their
//!    compiler), the environment image, the material maps, the frame and
//!    its AOVs
//! 4. [`march`], [`cryptomatte`], [`diagnostics`], [`devices`]: what a
//!    frame carries and what it says about the march; what a device offers
//!    a compute kernel, named (the vk layer queries it)
//! 5. [`output`], [`stats`]: files from frames (with their own settings,
//!    tone mapping among them), and what a render reports
//! 6. [`scene`], [`compare`]: the document (which embeds the field's tree
//!    and the output settings and compiles to the program the renderer
//!    runs); two renders' distance
//! 7. [`assembly`], [`job_field`]: a scene's kernel; the fields of a
//!    render job and the error that names one
//! 8. [`render`]: the renderer
//! 9. [`cpu`]: the reference tracer, which lays out the renderer's sample
//!    strata as the kernel does
//! 10. `error`: the crate's [`Error`], one variant per stage
//! 11. [`job`]: one request from scene to files
//! 12. [`sequence`]: a request repeated over an animation's frames
//! 13. [`plan`]: a render job turned into its requests
//!
//! A scene rendered in-process, its step counts read from the frame:
//!
//! ```
//! use vkmarch::film::{Aov, AovSet};
//! use vkmarch::job::Session;
//! use vkmarch::render::RenderOptions;
//! use vkmarch::scene::Scene;
//! use vkmarch::vk::{DeviceSelector, InstanceOptions};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let scene = Scene::parse(
//!     r#"
//!     version = 1
//!     [render]
//!     width = 32
//!     height = 24
//!     [object]
//!     type = "sphere"
//!     radius = 1.0
//!     "#,
//!     "inline.toml",
//! )?;
//! let session = Session::new(
//!     &InstanceOptions::default(),
//!     &DeviceSelector::Best,
//!     RenderOptions::default(),
//! );
//! # // Without Vulkan, as the test suite does: fail under CI=true, else skip.
//! # let session = match session {
//! #     Err(err) if std::env::var("CI").as_deref() != Ok("true") => {
//! #         eprintln!("SKIPPED: no Vulkan here: {err}");
//! #         return Ok(());
//! #     }
//! #     session => session,
//! # };
//! let mut session = session?;
//! let rendered = session
//!     .renderer
//!     .render(&scene, &AovSet::new([Aov::Beauty, Aov::Steps]))?;
//! let steps = rendered.frame.channel("steps.Y").expect("steps were asked for");
//! assert_eq!(steps.len(), 32 * 24);
//! // The sphere fills the middle of the image; rays there hit it.
//! assert!(rendered.summary.hit_fraction() > 0.0);
//! println!("mean steps {}", rendered.summary.mean_steps());
//! # Ok(())
//! # }
//! ```

#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod assembly;
pub mod compare;
pub mod cpu;
pub mod cryptomatte;
pub mod devices;
pub mod diagnostics;
pub mod environment;
mod error;
pub mod film;
pub mod hash;
pub mod input;
pub mod interrupt;
pub mod job;
pub mod job_field;
pub mod march;
pub mod output;
pub mod plan;
pub mod progress;
pub mod render;
pub mod scene;
pub mod sdf;
pub mod sequence;
pub mod shader;
pub mod shard;
pub mod stats;
pub mod suggest;
pub mod texture;
pub mod vk;

pub use error::Error;
