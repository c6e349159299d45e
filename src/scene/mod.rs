//! The scene file: a versioned TOML (or JSON) document — render settings,
//! camera, shading, output and an object tree — read into typed structs, then
//! validated and compiled into a `Scene` whose every number is known to be
//! usable. Errors carry the file, line, column and key, and suggest the
//! nearest valid name for a misspelt one, because scene files are written by
//! hand.

pub mod animate;
mod blame;
mod locate;
mod object_grid;
pub mod overrides;
pub use object_grid::object_grid;
mod projection;
mod tracer;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use crate::sdf::node::Node;
use crate::sdf::node::SerdeNode;
pub use animate::Animation;

use crate::diagnostics::MarchSettings;
use crate::environment::Environment;
use crate::input::Encoding;
use crate::output::OutputSection;
use crate::sdf::check::Check;
use crate::sdf::compile::{self, CompiledScene, HeightImage, UserSource};
use crate::sdf::heightfield::{self, HeightMap};
use crate::sdf::node;
use crate::shader::kernel::{self, camera_header, light_header, material_header, shading_header};
use crate::shader::{self, Segment};
use crate::suggest;
use crate::texture::{self, Texture};

/// The scene-format version this build reads and writes.
pub(crate) const FORMAT_VERSION: u32 = 1;
/// Largest width or height accepted; past the device's image limit
/// (16384 on lavapipe) the image renders through tiles.
pub(crate) const MAX_SIDE: u32 = 65536;
/// Largest pixel count accepted (2 Gpix): renders stream, so memory does
/// not grow with it, but the EXR does.
pub(crate) const MAX_PIXELS: u64 = 1 << 31;
/// Largest scene file read: far more than 4096 parameter slots of nodes
/// need, and a bound on the memory and time a runaway file can take.
pub const MAX_SCENE_BYTES: u64 = 16 << 20;
/// Largest user WGSL file read.
pub(crate) const MAX_WGSL_BYTES: u64 = 1 << 20;
/// Largest step budget accepted; bounds every ray's loop.
pub(crate) const MAX_STEPS_LIMIT: u32 = 100_000;

/// A scene file as written (docs/scene-format.md), before validation:
/// every section but `version` and `object` may be left out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// The format version the file is written in; this build reads 1.
    pub version: u32,
    /// `[render]`: resolution, the march's limits, sampling and the tracer.
    #[serde(default)]
    pub render: RenderSection,
    /// `[camera]`; absent, the tutorial's camera at (0, 0, -5).
    #[serde(default)]
    pub camera: Camera,
    /// `[shading]`: the shading model, colours, normals and optional passes.
    #[serde(default)]
    pub shading: Shading,
    /// `[output]`: how the beauty PNG encodes the linear values.
    #[serde(default)]
    pub output: OutputSection,
    /// Named materials that primitives refer to with `material = "NAME"`.
    #[serde(default)]
    pub materials: std::collections::BTreeMap<String, Material>,
    /// `[[lights]]`, at most 64; absent (empty), the shading model's own
    /// (see [`SceneFile::lights_in_use`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lights: Vec<Light>,
    /// `[object]`: the root of the object tree, whose distance field is
    /// the scene's.
    pub object: Node,
    /// Keyframed values; `Scene::at_time` evaluates them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub animate: Vec<Animation>,
}

/// `[materials.NAME]`: a surface that primitives name with `material = "NAME"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Linear albedo; with an `albedo_map`, the tint the map's colour is
    /// multiplied by (white when left out). Required without a map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color: Option<[f32; 3]>,
    /// Weight of the Blinn-Phong specular lobe (the `lit` model only).
    #[serde(default)]
    pub specular: f32,
    /// Blinn-Phong exponent: higher is a smaller, sharper highlight.
    #[serde(default = "default_exponent")]
    pub exponent: f32,
    /// An image whose linear colour is the albedo, relative to the scene
    /// file, looked up by `projection`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub albedo_map: Option<String>,
    /// An image whose values (8-bit ones over 255, with no colour
    /// decoding), by their luma, scale `specular`, placed as the albedo map
    /// is (by the same `projection`, `scale` and `sharpness`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub specular_map: Option<String>,
    /// How a point becomes the map's texture coordinates; triplanar by
    /// default. Only with a map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub projection: Option<Projection>,
    /// Repeats of the map per world unit; 1 by default. Only with a map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f32>,
    /// The triplanar blend's exponent: each axis weighs |n|^sharpness,
    /// normalised; 4 by default. Only with a triplanar map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sharpness: Option<f32>,
}

/// A material map's `projection`: which world axes are its texture
/// coordinates (u along the image's columns, v down its rows), times the
/// material's `scale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Projection {
    /// Each of the three planar projections, weighed by the normal.
    #[default]
    Triplanar,
    /// (x, y): along z.
    PlanarXy,
    /// (x, z): along y.
    PlanarXz,
    /// (y, z): along x.
    PlanarYz,
}

impl Projection {
    /// The kernel's `PROJECTION_*` constant.
    fn kernel_value(self) -> u32 {
        match self {
            Projection::Triplanar => kernel::TRACE_PROJECTION_TRIPLANAR,
            Projection::PlanarXy => kernel::TRACE_PROJECTION_PLANAR_XY,
            Projection::PlanarXz => kernel::TRACE_PROJECTION_PLANAR_XZ,
            Projection::PlanarYz => kernel::TRACE_PROJECTION_PLANAR_YZ,
        }
    }
}

/// A material's `scale` left out.
pub const DEFAULT_MAP_SCALE: f32 = 1.0;

/// A material's `sharpness` left out.
pub const DEFAULT_MAP_SHARPNESS: f32 = 4.0;

fn default_exponent() -> f32 {
    32.0
}

impl Material {
    /// The material's header (`MaterialHeader`); `maps` are the descriptor
    /// array indices of its albedo and specular maps.
    fn slots(&self, maps: [Option<usize>; 2]) -> [[f32; 4]; material_header::SLOTS] {
        let index = |map: Option<usize>| map.map_or(0.0, |i| i as f32 + 1.0);
        let mut header = [[0.0; 4]; material_header::SLOTS];
        let white = [1.0; 3];
        material_header::ALBEDO.set(&mut header, self.color.unwrap_or(white));
        material_header::SPECULAR.set(&mut header, self.specular);
        material_header::EXPONENT.set(&mut header, self.exponent);
        material_header::ALBEDO_MAP.set(&mut header, index(maps[0]));
        material_header::SPECULAR_MAP.set(&mut header, index(maps[1]));
        material_header::MAP_PROJECTION.set(
            &mut header,
            self.projection.unwrap_or_default().kernel_value() as f32,
        );
        material_header::MAP_SCALE.set(&mut header, self.scale.unwrap_or(DEFAULT_MAP_SCALE));
        material_header::MAP_SHARPNESS
            .set(&mut header, self.sharpness.unwrap_or(DEFAULT_MAP_SHARPNESS));
        header
    }
}

/// A light's `type`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LightKind {
    /// At `position`, falling off with the inverse square of the distance
    /// in the `lit` model.
    #[default]
    Point,
    /// From infinitely far away, its rays travelling along `direction`.
    Directional,
}

/// One `[[lights]]` entry: a point light needs a `position`, a
/// directional one a `direction`, and neither may have the other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Light {
    /// `type`: `"point"` (the default) or `"directional"`.
    #[serde(rename = "type", default)]
    pub kind: LightKind,
    /// Where a point light is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f32; 3]>,
    /// Which way a directional light's rays travel.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<[f32; 3]>,
    /// Linear colour, multiplied by `intensity`.
    #[serde(default = "white")]
    pub color: [f32; 3],
    /// Scale of `color`, at least 0 (1 by default); a point light's falls
    /// off with the inverse square of the distance in the `lit` model.
    #[serde(default = "one")]
    pub intensity: f32,
}

fn white() -> [f32; 3] {
    [1.0, 1.0, 1.0]
}

/// Most lights a scene may have.
pub(crate) const MAX_LIGHTS: usize = 64;

fn tutorial_lights() -> Vec<Light> {
    vec![Light {
        kind: LightKind::Point,
        position: Some([2.0, -5.0, 3.0]),
        direction: None,
        color: white(),
        intensity: 1.0,
    }]
}

/// The sun of a `lit` scene that names no light: warm, from above, a
/// little to the right and behind a camera looking down +z, so tops and
/// fronts are lit and the sides fall off.
fn default_sun() -> Light {
    Light {
        kind: LightKind::Directional,
        position: None,
        direction: Some([-0.5, -0.8, 0.6]),
        color: [1.0, 0.95, 0.85],
        intensity: 0.8,
    }
}

/// The sky of a `lit` scene that names no light and leaves
/// `shading.ambient` black: a cool ambient, so the faces the sun leaves
/// out still show their shape (and occlusion, where it is on).
pub const DEFAULT_SKY: [f32; 3] = [0.12, 0.14, 0.2];

impl SceneFile {
    /// The lights the scene is lit by: its own; where it names none, for
    /// the `lit` model a sun (`default_sun`) unless an environment lights
    /// it, for the others the tutorial's point light at (2, -5, 3).
    pub fn lights_in_use(&self) -> std::borrow::Cow<'_, [Light]> {
        match (self.lights.is_empty(), self.shading.model) {
            (false, _) => std::borrow::Cow::Borrowed(&self.lights),
            (true, ShadingModel::Lit) if self.shading.environment.is_some() => {
                std::borrow::Cow::Owned(Vec::new())
            }
            (true, ShadingModel::Lit) => std::borrow::Cow::Owned(vec![default_sun()]),
            (true, _) => std::borrow::Cow::Owned(tutorial_lights()),
        }
    }

    /// The ambient light: `shading.ambient`, or for a `lit` scene that
    /// names no light and leaves it black, [`DEFAULT_SKY`].
    pub fn ambient_in_use(&self) -> [f32; 3] {
        let unlit = self.lights.is_empty() && self.shading.model == ShadingModel::Lit;
        if unlit && self.shading.ambient == [0.0; 3] {
            DEFAULT_SKY
        } else {
            self.shading.ambient
        }
    }

    /// The file with the lights it is lit by written out (and the ambient
    /// in use with them) where one of `paths` edits `lights`: so that an
    /// animation or `--set` can reach the default light's values, as the
    /// docs promise, and the scene renders as before where none does.
    fn lights_written_out<'a>(&self, mut paths: impl Iterator<Item = &'a str>) -> SceneFile {
        let mut file = self.clone();
        if self.lights.is_empty() && paths.any(|path| path.split('.').next() == Some("lights")) {
            file.shading.ambient = self.ambient_in_use();
            file.lights = self.lights_in_use().into_owned();
        }
        file
    }
}

impl Light {
    /// The light's header (`LightHeader`).
    fn slots(&self) -> [[f32; 4]; light_header::SLOTS] {
        let (vector, kind) = match self.kind {
            LightKind::Point => (self.position.unwrap_or_default(), LIGHT_POINT),
            LightKind::Directional => (
                Vec3::from_array(self.direction.unwrap_or_default())
                    .normalize_or_zero()
                    .to_array(),
                LIGHT_DIRECTIONAL,
            ),
        };
        let mut header = [[0.0; 4]; light_header::SLOTS];
        light_header::POSITION_OR_DIRECTION.set(&mut header, vector);
        light_header::KIND.set(&mut header, kind);
        light_header::RADIANCE.set(&mut header, self.color.map(|c| c * self.intensity));
        light_header::INTENSITY.set(&mut header, self.intensity);
        header
    }
}

const LIGHT_POINT: f32 = kernel::TRACE_LIGHT_POINT as f32;
const LIGHT_DIRECTIONAL: f32 = kernel::TRACE_LIGHT_DIRECTIONAL as f32;

/// How pixel samples are weighted into the pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Filter {
    /// Samples spread over the pixel's square, weighted equally.
    #[default]
    Box,
    /// Samples spread over 3x3 pixels, weighted by a Gaussian of standard
    /// deviation 0.5 pixel.
    Gaussian,
}

/// Most samples per pixel accepted.
pub(crate) const MAX_SPP: u32 = 1024;

/// How the primary ray marches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case", try_from = "String")]
pub enum Tracer {
    /// The tutorial's loop: a hit once the field is below `hit_epsilon`,
    /// a miss past `max_distance`, else a step of the field's value.
    Exact,
    /// Keinert et al.'s enhanced sphere tracing: over-relaxed steps that
    /// fall back where the empty spheres stop overlapping, and a hit
    /// threshold that grows with the pixel's cone.
    #[default]
    Enhanced,
}

impl TryFrom<String> for Tracer {
    type Error = String;

    // By hand, so the message names the key (serde's names only the variants).
    fn try_from(name: String) -> Result<Self, Self::Error> {
        match name.as_str() {
            "exact" => Ok(Tracer::Exact),
            "enhanced" => Ok(Tracer::Enhanced),
            _ => Err(format!(
                "render.tracer: unknown variant `{name}`, expected `exact` or `enhanced`"
            )),
        }
    }
}

impl Tracer {
    /// The name scene files and flags use.
    pub fn name(self) -> &'static str {
        match self {
            Tracer::Exact => "exact",
            Tracer::Enhanced => "enhanced",
        }
    }
}

/// The over-relaxation factor must stay below this: at 2 a step straight at
/// a plane lands as far behind it as it started in front, and the march
/// never converges without falling back.
pub(crate) const MAX_OVER_RELAXATION: f32 = 2.0;

/// `[render]`: resolution, the march loop's limits, sampling and the tracer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSection {
    /// Image width in pixels, 1 to 65536 (720 by default).
    pub width: u32,
    /// Image height in pixels, 1 to 65536 (720 by default); at most 2^31
    /// pixels in all.
    pub height: u32,
    /// Iterations of the march loop, i.e. SDF evaluations per primary ray at most.
    pub max_steps: u32,
    /// A ray hits once the field is below this.
    pub hit_epsilon: f32,
    /// A ray misses once its parameter `t` exceeds this.
    pub max_distance: f32,
    /// Each step is the field's value times this, over the Lipschitz bound.
    pub step_scale: f32,
    /// The field's Lipschitz bound; absent, the compiler's own estimate. The
    /// tutorial presets say 1: they trust the field as the tutorial does.
    pub lipschitz: Option<f32>,
    /// Samples per pixel for the beauty; above 1 they lie on a jittered,
    /// stratified grid.
    pub spp: u32,
    /// How the samples are weighted.
    pub filter: Filter,
    /// How the primary ray marches; the tutorial presets say "exact".
    pub tracer: Tracer,
    /// The enhanced tracer's step factor, in [1, 2): each step is this times
    /// the plain one (`d * step_multiplier`) until a step's empty spheres
    /// stop overlapping; then 1 for the rest of the ray.
    pub over_relaxation: f32,
    /// The enhanced tracer's hit threshold is `max(hit_epsilon, pixel_cone *
    /// cone_slope * t)`: this many of the pixel's cone radii; 0 turns it off.
    pub pixel_cone: f32,
    /// Whether misses show the background (RGB, A = 1) or nothing (RGB 0,
    /// A 0). Absent: a background with a colour is drawn, a flat black one
    /// (the default) is not, so A is then the coverage.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transparent_background: Option<bool>,
    /// The depth AOV (`Z`) where a ray misses: finite by default, since a
    /// compositor's filter turns an infinity into NaN; `inf` in TOML for +inf.
    pub miss_depth: f32,
    /// Whether the kernel bakes the frame's values in as constants.
    pub specialize: Specialize,
    /// Whether a union of many children that share a few structures is
    /// compiled to data and culled (see `sdf::cull`).
    pub cull: Cull,
}

/// Whether a union's children are culled: evaluated as data, only those
/// that may decide the union at a point (`auto` for unions large enough
/// that this is faster, `always` for any union whose children share
/// structures), or every one at every evaluation in straight code
/// (`never`). Culling changes no value; `always` and `never` are for
/// measuring what it saves and for comparing against it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cull {
    /// Cull unions of at least `sdf::cull::MIN_DATA_CHILDREN` children of
    /// a few shared structures.
    #[default]
    Auto,
    /// Cull every union of at least two children that share structures.
    Always,
    /// Straight code for every union.
    Never,
}

impl Cull {
    /// The fewest data children a culled union has.
    pub(crate) fn min_data_children(self) -> Option<usize> {
        match self {
            Self::Auto => Some(crate::sdf::cull::MIN_DATA_CHILDREN),
            Self::Always => Some(2),
            Self::Never => None,
        }
    }
}

/// Whether a render's kernel has the scene's values baked in as WGSL
/// constants (a specialised kernel: no parameter reads, code the values
/// make dead compiled out, but a compile for every new set of values) or
/// reads them from buffers (the generic kernel: one compile for every set
/// of values of one structure, as a parameter sweep makes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Specialize {
    /// Bake in every value the scene's animation leaves alone (all of a
    /// still's); the values it changes are read from the block, so every
    /// frame of a sequence shares one kernel.
    #[default]
    Auto,
    /// Bake in every value of each frame, animated ones too: a compile per
    /// frame of a sequence, for frames that cost far more than that.
    Always,
    /// The generic kernel: nothing baked in.
    Never,
}

/// The most times an animated scene is evaluated at to find the values a
/// specialised kernel leaves unbaked (each is a compile of the scene on the
/// host, about a millisecond for the bench's scenes).
const MAX_ANIMATION_SAMPLES: usize = 64;

/// March iterations of a scene that does not say (`render.max_steps`):
/// enough that the examples, stripped of their own setting, render at
/// 160x120 with no ray out of steps (at 128, `lit`, `fifty-blend` and
/// `rock` still leave 0.005%, 0.005% and 0.14%; at the tutorial's 32, up to
/// 23%). A ray stops at its hit or miss, so the budget costs only the rays
/// that need it. The seed presets say 32, the tutorial's, explicitly.
pub const DEFAULT_MAX_STEPS: u32 = 256;

/// The vertical field of view, in degrees, of a `look-at` or `orbit`
/// camera that does not say: a normal lens (about 43 mm on 35 mm film),
/// as in the format's examples.
pub(crate) const DEFAULT_FOV: f32 = 45.0;

fn default_fov() -> f32 {
    DEFAULT_FOV
}

/// The default depth of a miss, as Blender writes for its background: far
/// beyond any scene yet finite, so filtered depth stays a number.
pub const DEFAULT_MISS_DEPTH: f32 = 1e10;

impl Default for RenderSection {
    fn default() -> Self {
        Self {
            width: 720,
            height: 720,
            max_steps: DEFAULT_MAX_STEPS,
            hit_epsilon: 0.001,
            max_distance: 1000.0,
            step_scale: 1.0,
            lipschitz: None,
            spp: 1,
            filter: Filter::Box,
            tracer: Tracer::Enhanced,
            over_relaxation: 1.4,
            pixel_cone: 0.0,
            transparent_background: None,
            miss_depth: DEFAULT_MISS_DEPTH,
            specialize: Specialize::Auto,
            cull: Cull::Auto,
        }
    }
}

impl RenderSection {
    /// Whether misses are transparent under `shading`'s background.
    pub(crate) fn background_is_transparent(&self, shading: &Shading) -> bool {
        self.transparent_background.unwrap_or_else(|| {
            shading.background == [0.0; 3]
                && shading.background_top.is_none()
                && shading.environment.is_none()
        })
    }
}

/// `[camera]`, chosen by its `type`. Positions are world coordinates
/// (right-handed, +y up); angles are degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Camera {
    /// The tutorial's camera: `ro = position`, `rd = (uv, image_plane)`, not
    /// aspect-corrected, looking down +z. As in the tutorial, `rd` is not
    /// normalized unless `normalize` is true: then `t` is a world distance
    /// and steps cannot overshoot off-axis.
    Tutorial {
        /// The rays' origin `ro`; (0, 0, -5) by default.
        #[serde(default = "tutorial_camera_position")]
        position: [f32; 3],
        /// The z of `rd`, above 0 (1 by default): larger is a narrower view.
        #[serde(default = "one")]
        image_plane: f32,
        /// Whether `rd` is normalized (false by default, as in the tutorial).
        #[serde(default)]
        normalize: bool,
    },
    /// A pinhole camera at `position` looking at `target`, `fov` degrees
    /// vertically, aspect-correct for any resolution.
    LookAt {
        /// Where the camera is.
        position: [f32; 3],
        /// The point at the image's centre; not the position.
        target: [f32; 3],
        /// Which way is up in the image; +y by default, not along the view.
        #[serde(default = "y_up")]
        up: [f32; 3],
        /// Vertical field of view in degrees, in (0, 180); 45 by default.
        #[serde(default = "default_fov")]
        fov: f32,
    },
    /// Parallel rays along the view direction; `height` world units fill the
    /// image vertically.
    Orthographic {
        /// Where the image plane's centre is.
        position: [f32; 3],
        /// A point along the view direction; not the position.
        target: [f32; 3],
        /// Which way is up in the image; +y by default, not along the view.
        #[serde(default = "y_up")]
        up: [f32; 3],
        /// World units the image spans vertically, above 0.
        height: f32,
    },
    /// A look-at camera circling `target` at `radius`, `elevation` degrees
    /// above the plane through the target perpendicular to `up`, once every
    /// `period` seconds (a negative period turns the other way); see
    /// `Camera::at_time` for the angle convention.
    Orbit {
        /// The point circled and looked at.
        target: [f32; 3],
        /// Distance from the target, above 0.
        radius: f32,
        /// Degrees above the target's horizontal plane, in (-90, 90); 0 by
        /// default.
        #[serde(default)]
        elevation: f32,
        /// Vertical field of view in degrees, as for `look-at`; 45 by default.
        #[serde(default = "default_fov")]
        fov: f32,
        /// The axis circled around; +y by default.
        #[serde(default = "y_up")]
        up: [f32; 3],
        /// Seconds per revolution, not 0; a negative period turns the other way.
        period: f32,
        /// The angle in degrees at time 0 (0, the default, looks from -z).
        #[serde(default)]
        start_angle: f32,
    },
}

fn y_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

// The kernel's codes, stored as floats in the parameter block.
const CAMERA_TUTORIAL: f32 = kernel::TRACE_CAMERA_TUTORIAL as f32;
const CAMERA_PERSPECTIVE: f32 = kernel::TRACE_CAMERA_PERSPECTIVE as f32;
const CAMERA_ORTHOGRAPHIC: f32 = kernel::TRACE_CAMERA_ORTHOGRAPHIC as f32;

impl Camera {
    /// The right, up and forward unit vectors of a look-at frame in the
    /// right-handed world, as `gluLookAt` and Quilez's `setCamera` build
    /// them: looking down +z with +y up, world +x is on the image's left.
    fn basis(position: &[f32; 3], target: &[f32; 3], up: &[f32; 3]) -> (Vec3, Vec3, Vec3) {
        let forward = (Vec3::from_array(*target) - Vec3::from_array(*position)).normalize();
        let right = forward.cross(Vec3::from_array(*up)).normalize();
        let up = right.cross(forward);
        (right, up, forward)
    }

    /// The camera `time` seconds into the animation: an orbit becomes the
    /// look-at camera where it is then, the others stay as they are. The
    /// orbit's angle is `a = start_angle + 360 * time / period` degrees; with
    /// up = +y its position is `target + radius * (cos(el) sin(a), sin(el),
    /// -cos(el) cos(a))`: a = 0 looks from -z (as the tutorial camera does),
    /// a = 90 from +x. For another `up` the same holds in the frame whose
    /// "+y" is `up` and whose "-z" is -z (-y when `up` is along z) made
    /// perpendicular to `up`.
    pub fn at_time(&self, time: f32) -> Camera {
        let Camera::Orbit {
            target,
            radius,
            elevation,
            fov,
            up,
            period,
            start_angle,
        } = self
        else {
            return self.clone();
        };
        let target_point = Vec3::from_array(*target).as_dvec3();
        let up_axis = Vec3::from_array(*up).as_dvec3().normalize_or_zero();
        let reference = if up_axis.z.abs() > 0.999 {
            glam::DVec3::NEG_Y
        } else {
            glam::DVec3::NEG_Z
        };
        let back = (reference - reference.dot(up_axis) * up_axis).normalize_or_zero();
        let side = back.cross(up_axis);
        // Whole turns dropped before the sine, so long sequences keep precision.
        let turns = (f64::from(time) / f64::from(*period)).fract();
        let angle = (f64::from(*start_angle) + 360.0 * turns).to_radians();
        let elevation = f64::from(*elevation).to_radians();
        let offset =
            elevation.cos() * (angle.cos() * back + angle.sin() * side) + elevation.sin() * up_axis;
        Camera::LookAt {
            position: (target_point + f64::from(*radius) * offset)
                .as_vec3()
                .to_array(),
            target: *target,
            up: *up,
            fov: *fov,
        }
    }

    /// The camera's header (`CameraHeader`) for a `width x height` image
    /// at `time`.
    pub(crate) fn slots(
        &self,
        width: u32,
        height: u32,
        time: f32,
    ) -> [[f32; 4]; camera_header::SLOTS] {
        use camera_header as field;
        let aspect = width as f32 / height as f32;
        let mut header = [[0.0; 4]; camera_header::SLOTS];
        // A look-at frame with half extents `half * aspect` by `half`.
        let mut frame = |kind: f32, position: &[f32; 3], target, up, half: f32| {
            let (right, up, forward) = Self::basis(position, target, up);
            field::ORIGIN.set(&mut header, *position);
            field::KIND.set(&mut header, kind);
            field::RIGHT.set(&mut header, right);
            field::X_SCALE.set(&mut header, half * aspect);
            field::UP.set(&mut header, up);
            field::Y_SCALE.set(&mut header, half);
            field::FORWARD.set(&mut header, forward);
            // A pixel's side on the plane at distance 1 (or in world units).
            field::PIXEL_FOOTPRINT.set(&mut header, 2.0 * half / height as f32);
        };
        match self {
            Camera::Tutorial {
                position,
                image_plane,
                normalize,
            } => {
                field::ORIGIN.set(&mut header, *position);
                field::KIND.set(&mut header, CAMERA_TUTORIAL);
                field::X_SCALE.set(&mut header, *image_plane);
                field::Y_SCALE.set(&mut header, if *normalize { 1.0 } else { 0.0 });
                field::FORWARD.set(&mut header, Vec3::Z);
                // uv spans 2 across each side: the wider pixel side, at
                // distance `image_plane` where rays are normalized.
                let side = 2.0 / width.min(height) as f32;
                field::PIXEL_FOOTPRINT.set(
                    &mut header,
                    if *normalize {
                        side / *image_plane
                    } else {
                        side
                    },
                );
            }
            Camera::LookAt {
                position,
                target,
                up,
                fov,
            } => frame(
                CAMERA_PERSPECTIVE,
                position,
                target,
                up,
                (0.5 * fov).to_radians().tan(),
            ),
            Camera::Orthographic {
                position,
                target,
                up,
                height: view_height,
            } => frame(CAMERA_ORTHOGRAPHIC, position, target, up, 0.5 * view_height),
            Camera::Orbit { .. } => return self.at_time(time).slots(width, height, time),
        }
        header
    }

    fn validate(&self) -> Result<(), InvalidValue> {
        match self {
            Camera::Orbit {
                target,
                radius,
                elevation,
                period,
                start_angle,
                ..
            } => {
                finite3(&["camera", "target"], target)?;
                positive(&["camera", "radius"], *radius)?;
                if !(elevation.is_finite() && elevation.abs() < 90.0) {
                    return Err(InvalidValue::at(
                        &["camera", "elevation"],
                        format!("must be between -90 and 90 degrees (exclusive), got {elevation}"),
                    ));
                }
                if !(period.is_finite() && *period != 0.0) {
                    return Err(InvalidValue::at(
                        &["camera", "period"],
                        format!("must be a finite, non-zero number of seconds, got {period}"),
                    ));
                }
                if !start_angle.is_finite() {
                    return Err(InvalidValue::at(
                        &["camera", "start_angle"],
                        format!("must be a finite number of degrees, got {start_angle}"),
                    ));
                }
                // Valid at one time, valid at all: the turn changes neither
                // the distance to the target nor the angle to `up`.
                self.at_time(0.0).validate()
            }
            Camera::Tutorial {
                position,
                image_plane,
                ..
            } => {
                finite3(&["camera", "position"], position)?;
                positive(&["camera", "image_plane"], *image_plane)
            }
            Camera::LookAt {
                position,
                target,
                up,
                ..
            }
            | Camera::Orthographic {
                position,
                target,
                up,
                ..
            } => {
                finite3(&["camera", "position"], position)?;
                finite3(&["camera", "target"], target)?;
                finite3(&["camera", "up"], up)?;
                let view = Vec3::from_array(*target) - Vec3::from_array(*position);
                if view.length() <= 1e-6 {
                    return Err(InvalidValue::at(
                        &["camera", "target"],
                        "must differ from the camera's position",
                    ));
                }
                let up_vector = Vec3::from_array(*up);
                if up_vector.length() <= 1e-6
                    || view.normalize().cross(up_vector.normalize()).length() <= 1e-4
                {
                    return Err(InvalidValue::at(
                        &["camera", "up"],
                        "must not be zero or parallel to the view direction",
                    ));
                }
                match self {
                    Camera::LookAt { fov, .. }
                        if !(fov.is_finite() && *fov > 0.0 && *fov < 180.0) =>
                    {
                        Err(InvalidValue::at(
                            &["camera", "fov"],
                            format!("must be between 0 and 180 degrees (exclusive), got {fov}"),
                        ))
                    }
                    Camera::Orthographic { height, .. } => positive(&["camera", "height"], *height),
                    _ => Ok(()),
                }
            }
        }
    }
}

fn tutorial_camera_position() -> [f32; 3] {
    [0.0, 0.0, -5.0]
}

fn one() -> f32 {
    1.0
}

impl Default for Camera {
    fn default() -> Self {
        Camera::Tutorial {
            position: tutorial_camera_position(),
            image_plane: 1.0,
            normalize: false,
        }
    }
}

/// `shading.model`: how a hit is coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShadingModel {
    /// `color` wherever a ray hits.
    Flat,
    /// The normal as a colour, `n * 0.5 + 0.5`.
    Normals,
    /// `color * sum of intensity * max(0, dot(n, normalize(p - light)))` over
    /// the lights, exactly as the tutorial writes it for its one light (the
    /// vector points from the light to the surface).
    TutorialDiffuse,
    /// Lambert diffuse plus a Blinn-Phong specular lobe from every light,
    /// with optional shadows, ambient light with occlusion.
    Lit,
}

/// `[shading]`: how hits and misses are coloured. Colours are linear RGB,
/// each channel at least 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Shading {
    /// The shading model; `"tutorial-diffuse"` by default.
    pub model: ShadingModel,
    /// The albedo of primitives that name no material.
    pub color: [f32; 3],
    /// Where rays miss; the bottom of the gradient when `background_top` is set.
    pub background: [f32; 3],
    /// The top of a vertical background gradient.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub background_top: Option<[f32; 3]>,
    /// Light from everywhere, scaled by the albedo and the occlusion (`lit`).
    pub ambient: [f32; 3],
    /// How normals are estimated.
    pub normals: NormalMethod,
    /// Offset of the evaluations that estimate normals.
    pub normal_epsilon: f32,
    /// Shadow rays towards every light (`lit`); absent, none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shadows: Option<Shadows>,
    /// Ambient occlusion along the normal (`lit`); absent, none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ao: Option<AmbientOcclusion>,
    /// Exponential distance fog over hits; absent, none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fog: Option<Fog>,
    /// An equirectangular image, relative to the scene file, behind the
    /// misses; in the lit model its irradiance replaces `ambient`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub environment: Option<String>,
    /// Degrees the environment turns about +y.
    pub environment_rotation: f32,
}

/// `shadows.mode`: how a shadow ray's result becomes visibility.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMode {
    /// Lit or not.
    Hard,
    /// Quilez's penumbra estimate, `min(k * h / t)` along the shadow ray.
    #[default]
    Soft,
}

/// `[shading.shadows]` (the `lit` model only): a shadow ray from each hit
/// towards each light.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Shadows {
    /// Hard or soft (the default) shadows.
    pub mode: ShadowMode,
    /// The penumbra's `k`: larger is sharper.
    pub sharpness: f32,
    /// Evaluations per shadow ray at most.
    pub max_steps: u32,
    /// Where along the shadow ray marching starts, off the surface.
    pub start: f32,
    /// How far a directional light's shadow ray looks for occluders.
    pub max_distance: f32,
}

impl Default for Shadows {
    fn default() -> Self {
        Self {
            mode: ShadowMode::Soft,
            sharpness: 16.0,
            max_steps: 64,
            start: 0.01,
            max_distance: 100.0,
        }
    }
}

/// `[shading.ao]` (the `lit` model only): ambient occlusion from the
/// field's values along the normal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AmbientOcclusion {
    /// Evaluations along the normal, evenly spaced up to `radius`.
    pub taps: u32,
    /// How far along the normal the last tap is, above 0.
    pub radius: f32,
    /// 1 makes a fully enclosed point black.
    pub strength: f32,
}

impl Default for AmbientOcclusion {
    fn default() -> Self {
        Self {
            taps: 5,
            radius: 0.5,
            strength: 1.0,
        }
    }
}

/// `[shading.fog]`: hits blend towards `color` with their distance from
/// the ray's origin; misses keep the background.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fog {
    /// The colour a hit infinitely far away takes.
    pub color: [f32; 3],
    /// Per world unit: a hit at distance d keeps `exp(-density * d)` of its colour.
    pub density: f32,
}

/// Most evaluations per shadow ray, and AO taps, accepted.
pub(crate) const MAX_SHADOW_STEPS: u32 = 10_000;
pub(crate) const MAX_AO_TAPS: u32 = 64;

const SHADOWS_NONE: f32 = kernel::TRACE_SHADOWS_NONE as f32;
const SHADOWS_HARD: f32 = kernel::TRACE_SHADOWS_HARD as f32;
const SHADOWS_SOFT: f32 = kernel::TRACE_SHADOWS_SOFT as f32;

impl Shading {
    /// The shading header (`ShadingHeader`). A transparent background is
    /// RGB 0, A 0, so every pixel stays premultiplied.
    fn slots(
        &self,
        transparent_background: bool,
        ambient: [f32; 3],
        environment: Option<&Environment>,
    ) -> [[f32; 4]; shading_header::SLOTS] {
        use shading_header as field;
        let (background, top, alpha) = if transparent_background {
            ([0.0; 3], [0.0; 3], 0.0)
        } else {
            (
                self.background,
                self.background_top.unwrap_or(self.background),
                1.0,
            )
        };
        let fog = self.fog.clone().unwrap_or(Fog {
            color: [0.0; 3],
            density: 0.0,
        });
        let shadows = self.shadows.clone().unwrap_or_default();
        let mode = match &self.shadows {
            None => SHADOWS_NONE,
            Some(s) if s.mode == ShadowMode::Hard => SHADOWS_HARD,
            Some(_) => SHADOWS_SOFT,
        };
        let ao_taps = self.ao.as_ref().map_or(0, |ao| ao.taps);
        let ao = self.ao.clone().unwrap_or_default();
        let gradient = if self.background_top.is_some() {
            1.0
        } else {
            0.0
        };
        let mut header = [[0.0; 4]; shading_header::SLOTS];
        field::BACKGROUND.set(&mut header, background);
        field::BACKGROUND_GRADIENT.set(&mut header, gradient);
        field::BACKGROUND_TOP.set(&mut header, top);
        field::BACKGROUND_ALPHA.set(&mut header, alpha);
        field::AMBIENT.set(&mut header, ambient);
        field::FOG_COLOR.set(&mut header, fog.color);
        field::FOG_DENSITY.set(&mut header, fog.density);
        field::SHADOW_MODE.set(&mut header, mode);
        field::SHADOW_SHARPNESS.set(&mut header, shadows.sharpness);
        field::SHADOW_MAX_STEPS.set(&mut header, shadows.max_steps as f32);
        field::SHADOW_START.set(&mut header, shadows.start);
        field::AO_TAPS.set(&mut header, ao_taps as f32);
        field::AO_RADIUS.set(&mut header, ao.radius);
        field::AO_STRENGTH.set(&mut header, ao.strength);
        field::SHADOW_MAX_DISTANCE.set(&mut header, shadows.max_distance);
        let turn = self.environment_rotation.to_radians();
        field::ENVIRONMENT_SIN.set(&mut header, turn.sin());
        field::ENVIRONMENT_COS.set(&mut header, turn.cos());
        if let Some(environment) = environment {
            field::ENVIRONMENT_LIGHT.set(&mut header, 1.0);
            let background = if transparent_background { 0.0 } else { 1.0 };
            field::ENVIRONMENT_BACKGROUND.set(&mut header, background);
            let sh = [
                field::ENVIRONMENT_SH0,
                field::ENVIRONMENT_SH1,
                field::ENVIRONMENT_SH2,
                field::ENVIRONMENT_SH3,
                field::ENVIRONMENT_SH4,
                field::ENVIRONMENT_SH5,
                field::ENVIRONMENT_SH6,
                field::ENVIRONMENT_SH7,
                field::ENVIRONMENT_SH8,
            ];
            for (slot, value) in sh.iter().zip(environment.irradiance_sh) {
                slot.set(&mut header, value.to_array());
            }
        }
        header
    }
}

/// Normals from the field's gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NormalMethod {
    /// Four evaluations at the corners of a tetrahedron (Quilez).
    #[default]
    Tetrahedron,
    /// Six evaluations, central differences on each axis (the tutorial's).
    Central,
}

impl Default for Shading {
    fn default() -> Self {
        Self {
            model: ShadingModel::TutorialDiffuse,
            color: [1.0, 0.0, 0.0],
            background: [0.0, 0.0, 0.0],
            background_top: None,
            ambient: [0.0, 0.0, 0.0],
            normals: NormalMethod::default(),
            normal_epsilon: 0.001,
            shadows: None,
            ao: None,
            fog: None,
            environment: None,
            environment_rotation: 0.0,
        }
    }
}

/// A validated, compiled scene, ready to render.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Where it was read from, for messages and metadata.
    pub(crate) source: String,
    /// The document, overrides applied and animated values at `time`.
    pub(crate) file: SceneFile,
    pub(crate) compiled: CompiledScene,
    /// Seconds into the animation that `compiled` was evaluated at.
    pub(crate) time: f32,
    origin: Arc<Origin>,
    /// The scene at the times `sample_times` picks, made once and shared by
    /// every frame: what a specialised kernel of an animated scene leaves
    /// unbaked is what differs among them.
    samples: Arc<OnceLock<Vec<Scene>>>,
}

/// What `Scene::at_time` needs to evaluate the file again: its text, for
/// error positions, the folder its WGSL files are relative to, and those
/// files once read and checked (animation changes numbers, never files, so
/// the frames of a sequence need not read and validate them again).
#[derive(Debug, PartialEq)]
struct Origin {
    text: String,
    /// The document as parsed, in one canonical TOML form (see
    /// `canonical_form`): what `content_hash` hashes.
    canonical: String,
    format: Format,
    folder: SceneFolder,
    user_code: OnceLock<(Vec<UserSource>, Vec<String>)>,
    /// The height images the tree names, each with its file's MurmurHash3.
    height_images: OnceLock<Vec<(HeightImage, u32)>>,
    /// The environment, with its path and its file's MurmurHash3.
    environment: OnceLock<Option<(Arc<Environment>, String, u32)>>,
    /// The material maps the materials name, each with its file's
    /// MurmurHash3, in descriptor array order.
    material_maps: OnceLock<Vec<(MaterialMap, u32)>>,
    /// The `--set` overrides applied to the text, as given.
    overrides: Vec<String>,
}

/// One change to a scene's document: a value replaced (or, `None`, removed)
/// by its dotted path, and the name its errors are given.
struct Edit<'k> {
    key: &'k str,
    value: Option<toml::Value>,
    source_name: String,
}

impl From<&Scene> for MarchSettings {
    /// The march settings `scene` renders with, as the diagnostics' advice
    /// names them.
    fn from(scene: &Scene) -> Self {
        let render = &scene.file.render;
        Self {
            max_steps: render.max_steps,
            hit_epsilon: render.hit_epsilon,
            max_distance: render.max_distance,
            step_scale: render.step_scale,
            lipschitz: scene.lipschitz(),
        }
    }
}

/// The folder a scene's files (WGSL, images) are relative to, and with
/// `--confine` the folder they must resolve inside, after symbolic links:
/// a scene received from someone else (a farm's submitted scenes) must not
/// read other files of the machine into the render it sends back.
#[derive(Debug, Clone, PartialEq)]
struct SceneFolder {
    base: PathBuf,
    /// The base folder made canonical, with `--confine`.
    confined_to: Option<PathBuf>,
}

impl SceneFolder {
    /// Files relative to `base`, read wherever they lead.
    fn anywhere(base: &Path) -> Self {
        Self {
            base: base.to_owned(),
            confined_to: None,
        }
    }

    /// Files relative to `base`, which they must resolve inside.
    fn confined(base: &Path) -> std::io::Result<Self> {
        let folder = if base.as_os_str().is_empty() {
            Path::new(".")
        } else {
            base
        };
        Ok(Self {
            base: base.to_owned(),
            confined_to: Some(std::fs::canonicalize(folder)?),
        })
    }

    /// The file a scene names as `named`: the path as messages show it,
    /// and the path to read. Under `--confine` an absolute path or a `..`
    /// that leaves the folder is refused before anything is looked up, and
    /// the rest are read through their canonical path, which must lie in
    /// the folder; the error says why, for a message about the key.
    fn resolve(&self, named: &Path) -> (String, Result<PathBuf, String>) {
        let joined = self.base.join(named);
        let name = joined.display().to_string();
        let Some(root) = &self.confined_to else {
            return (name, Ok(joined));
        };
        let outside = || {
            format!(
                "--confine: it is outside the scene's folder {}, the only folder a confined scene may read",
                root.display()
            )
        };
        if leaves_its_folder(named) {
            return (name, Err(outside()));
        }
        let read = match std::fs::canonicalize(&joined) {
            Ok(real) if real.starts_with(root) => Ok(real),
            Ok(_) => Err(format!("{} (through a symbolic link)", outside())),
            Err(err) => Err(err.to_string()),
        };
        (name, read)
    }
}

/// Whether the relative path `named`, taken as written, is absolute or
/// climbs out of the folder it is relative to with `..`.
fn leaves_its_folder(named: &Path) -> bool {
    let mut depth = 0usize;
    for component in named.components() {
        match component {
            std::path::Component::Normal(_) => depth += 1,
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => match depth.checked_sub(1) {
                Some(up) => depth = up,
                None => return true,
            },
            std::path::Component::RootDir | std::path::Component::Prefix(_) => return true,
        }
    }
    false
}

/// Why a scene could not be used, with where in which file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct SceneError {
    /// The file the error is in (a scene or WGSL file), or `--set KEY=VALUE`
    /// for an override.
    pub source_name: String,
    /// 1-based line, where known: not for overrides, for values of a JSON
    /// file that parse but fail validation, or for the file as a whole.
    pub line: Option<usize>,
    /// 1-based column on that line, in characters.
    pub column: Option<usize>,
    /// The dotted key path, e.g. `object.child.radius`.
    pub key: Option<String>,
    /// What is wrong, with the nearest valid name for a misspelt one.
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.source_name)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(column) = self.column {
                write!(f, ":{column}")?;
            }
        }
        if let Some(key) = &self.key {
            write!(f, ": {key}")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// Which files a scene may read (WGSL, images).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SceneFiles {
    /// Any path it names, relative to its folder.
    #[default]
    Anywhere,
    /// Only files that resolve, after symbolic links, inside the scene
    /// file's folder (`--confine`).
    Confined,
}

/// The syntax a scene file is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// TOML, the format's own syntax.
    Toml,
    /// JSON with the same structure (the extension `.json`).
    Json,
}

impl Format {
    /// JSON for a `.json` file, TOML otherwise.
    pub(crate) fn of(path: &Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some(ext) if ext.eq_ignore_ascii_case("json") => Format::Json,
            _ => Format::Toml,
        }
    }
}

/// `file` as one canonical TOML text: every value as parsed, defaults
/// written out, keys in the format's order, no comments or layout, so two
/// files that parse alike (TOML or JSON) have one form. `text` where the
/// document cannot be written as TOML.
fn canonical_form(file: &SceneFile, text: &str) -> String {
    toml::to_string(file).unwrap_or_else(|_| text.to_owned())
}

/// The text being read, for turning key paths into positions.
struct Document<'a> {
    text: &'a str,
    format: Format,
    source_name: &'a str,
}

impl Document<'_> {
    fn error(&self, key: &[String], message: impl Into<String>) -> SceneError {
        let (line, column) = match self.format {
            Format::Toml => locate::key_position(self.text, key).unzip(),
            Format::Json => (None, None),
        };
        SceneError {
            source_name: self.source_name.to_owned(),
            line,
            column,
            key: (!key.is_empty()).then(|| key.join(".")),
            message: message.into(),
        }
    }
}

impl Scene {
    /// The name it was read under (its path, or the name given to
    /// [`Scene::parse`]), as errors and file metadata show it.
    pub fn source_name(&self) -> &str {
        &self.source
    }

    /// The scene file's settings and object tree as rendered: every `--set`
    /// override and `with_*` replacement applied, and every `[[animate]]`
    /// value (the `animate` entries themselves kept) at [`Scene::time`].
    pub fn file(&self) -> &SceneFile {
        &self.file
    }

    /// The kernel's view of the scene: the field's IR and generated WGSL,
    /// the parameter slots (headers included) at [`Scene::time`], the
    /// objects and the compiler's Lipschitz bound.
    pub fn compiled(&self) -> &CompiledScene {
        &self.compiled
    }

    /// Seconds into the animation its values were evaluated at (0 for a
    /// scene just loaded; see [`Scene::at_time`]).
    pub fn time(&self) -> f32 {
        self.time
    }

    /// Reads, validates and compiles a scene file (TOML, or JSON for `.json`).
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        Self::load_reading(path, SceneFiles::Anywhere)
    }

    /// As [`Scene::load`], the files the scene names read as `files` says
    /// (`--confine`: only inside the scene file's folder).
    pub fn load_reading(path: &Path, files: SceneFiles) -> Result<Self, SceneError> {
        let source_name = path.display().to_string();
        let bytes =
            crate::input::read_bounded(path, MAX_SCENE_BYTES).map_err(|err| SceneError {
                source_name: source_name.clone(),
                line: None,
                column: None,
                key: None,
                message: format!("cannot read the scene file: {err}"),
            })?;
        let text = String::from_utf8(bytes).map_err(|err| {
            let (line, column) = locate::line_column(
                &String::from_utf8_lossy(err.as_bytes()),
                err.utf8_error().valid_up_to(),
            );
            SceneError {
                source_name: source_name.clone(),
                line: Some(line),
                column: Some(column),
                key: None,
                message: "the scene file is not valid UTF-8".into(),
            }
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let folder = match files {
            SceneFiles::Anywhere => SceneFolder::anywhere(base),
            SceneFiles::Confined => SceneFolder::confined(base).map_err(|err| SceneError {
                source_name: source_name.clone(),
                line: None,
                column: None,
                key: None,
                message: format!(
                    "--confine: cannot resolve the scene's folder {}: {err}",
                    base.display()
                ),
            })?,
        };
        Self::parse_with(&text, &source_name, Format::of(path), folder)
    }

    /// Parses TOML text whose WGSL files, if any, are relative to the
    /// current folder; `source_name` names it in errors.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, SceneError> {
        Self::parse_in(text, source_name, Format::Toml, Path::new("."))
    }

    /// Parses `text`; WGSL files named in it are relative to `base`.
    pub fn parse_in(
        text: &str,
        source_name: &str,
        format: Format,
        base: &Path,
    ) -> Result<Self, SceneError> {
        Self::parse_with(text, source_name, format, SceneFolder::anywhere(base))
    }

    fn parse_with(
        text: &str,
        source_name: &str,
        format: Format,
        folder: SceneFolder,
    ) -> Result<Self, SceneError> {
        let syntax_error = |line: Option<usize>,
                            column: Option<usize>,
                            key: Option<Vec<String>>,
                            message: &str| {
            let mut message = suggest::with_suggestion(message.trim()).replace('\n', " ");
            let key = key.filter(|k| !k.is_empty()).map(|k| k.join("."));
            if let Some(stripped) = key
                .as_ref()
                .and_then(|k| message.strip_prefix(&format!("{k}: ")))
            {
                message = stripped.to_owned();
            }
            if message.contains("recurs") {
                message.push_str(&format!(
                    "; the document nests too deeply (an object tree may nest at most {} levels)",
                    node::MAX_DEPTH
                ));
            }
            SceneError {
                source_name: source_name.to_owned(),
                line,
                column,
                key,
                message,
            }
        };
        // serde names the variants but not the key of an unknown one.
        let about_variant = |message: &str| message.contains("variant");
        let file: SceneFile = match format {
            Format::Toml => toml::from_str(text).map_err(|err| {
                let at = err.span().map(|span| span.start);
                let mut message = err.message().to_owned();
                if let Some(span) = err.span().filter(|_| message == "duplicate key") {
                    let name = text.get(span).unwrap_or_default().trim();
                    if !name.is_empty() && name.len() <= 64 && !name.contains('\n') {
                        message = format!("duplicate key `{name}`");
                    }
                }
                // Blame needs the text as a tree; where it is not one (a
                // number too large for it), the position names the key.
                let key = match toml::from_str::<toml::Value>(text).ok().and_then(|tree| {
                    blame::blame::<SceneFile, _>(tree, &message, about_variant(&message))
                }) {
                    Some(key) => Some(key).filter(|key| !key.is_empty()),
                    None => at.and_then(|offset| locate::key_at(text, offset)),
                };
                let position = if message.starts_with("unknown field") {
                    locate::key_name_position
                } else {
                    locate::key_position
                };
                let (line, column) = key
                    .as_deref()
                    .and_then(|key| position(text, key))
                    .or_else(|| at.map(|offset| locate::line_column(text, offset)))
                    .unzip();
                syntax_error(line, column, key, &message)
            })?,
            Format::Json => serde_json::from_str(text).map_err(|err| {
                let message = err.to_string();
                // serde_json appends " at line L column C"; the position is shown already.
                let message = message
                    .rsplit_once(" at line ")
                    .map_or(message.as_str(), |(m, _)| m);
                let key = err
                    .is_data()
                    .then(|| serde_json::from_str::<serde_json::Value>(text).ok())
                    .flatten()
                    .and_then(|tree| {
                        blame::blame::<SceneFile, _>(tree, message, about_variant(message))
                    });
                syntax_error(Some(err.line()), Some(err.column()), key, message)
            })?,
        };
        let origin = Arc::new(Origin {
            text: text.to_owned(),
            canonical: canonical_form(&file, text),
            format,
            folder,
            user_code: OnceLock::new(),
            height_images: OnceLock::new(),
            environment: OnceLock::new(),
            material_maps: OnceLock::new(),
            overrides: Vec::new(),
        });
        Self::from_file(file, source_name, origin, 0.0)
    }

    /// The scene `time` seconds into its animation: every `[[animate]]`
    /// value and the orbit camera evaluated then, the rest (resolution
    /// overrides included) as in this scene.
    pub fn at_time(&self, time: f32) -> Result<Self, SceneError> {
        if !time.is_finite() {
            return Err(SceneError {
                source_name: self.source.clone(),
                line: None,
                column: None,
                key: None,
                message: format!("the time must be a finite number of seconds, got {time}"),
            });
        }
        let mut scene = Self::from_file(
            self.file.clone(),
            &self.source,
            Arc::clone(&self.origin),
            time,
        )?;
        scene.samples = Arc::clone(&self.samples);
        Ok(scene)
    }

    /// Replaces values by their dotted paths, as `--set` does: each is typed
    /// and validated exactly as the file's own value would be, and an error
    /// it causes names the override (`--set KEY=VALUE: ...`).
    pub fn with_overrides(self, overrides: &[overrides::Override]) -> Result<Self, SceneError> {
        let edits: Vec<Edit<'_>> = overrides
            .iter()
            .map(|o| Edit {
                key: &o.key,
                value: Some(o.value.clone()),
                source_name: format!("--set {}", o.text),
            })
            .collect();
        let recorded: Vec<String> = overrides.iter().map(|o| o.text.clone()).collect();
        self.edited(&edits, &recorded)
    }

    /// Replaces values by their dotted paths, as a flag does
    /// (`("render.width", 160.into())` is `--width 160`): each is typed and
    /// validated exactly as the file's own value would be, and an error it
    /// causes has its key and no line of the file. Unlike `--set`, they are
    /// not recorded among the scene's overrides.
    pub fn with_values(self, values: &[(&str, toml::Value)]) -> Result<Self, SceneError> {
        let edits: Vec<Edit<'_>> = values
            .iter()
            .map(|(key, value)| Edit {
                key,
                value: Some(value.clone()),
                source_name: self.source.clone(),
            })
            .collect();
        self.edited(&edits, &[])
    }

    /// Removes values by their dotted paths, so that they take their
    /// defaults as if the file did not name them (`output.deep`: no deep
    /// output); a key the scene does not hold is left as it is.
    pub fn without_values(self, keys: &[&str]) -> Result<Self, SceneError> {
        let edits: Vec<Edit<'_>> = keys
            .iter()
            .map(|key| Edit {
                key,
                value: None,
                source_name: self.source.clone(),
            })
            .collect();
        self.edited(&edits, &[])
    }

    /// The scene with `edits` made to its document, typed, validated and
    /// compiled again; `recorded` joins its overrides.
    fn edited(self, edits: &[Edit<'_>], recorded: &[String]) -> Result<Self, SceneError> {
        if edits.is_empty() {
            return Ok(self);
        }
        let named = |edit: &Edit<'_>, message: String| SceneError {
            source_name: edit.source_name.clone(),
            line: None,
            column: None,
            key: Some(edit.key.to_owned()),
            message,
        };
        let written_out = self.file.lights_written_out(edits.iter().map(|e| e.key));
        let mut document = toml::Value::try_from(&written_out).map_err(|err| SceneError {
            source_name: self.source.clone(),
            line: None,
            column: None,
            key: None,
            message: format!("the scene cannot be edited by --set: {err}"),
        })?;
        let mut file = self.file.clone();
        for edit in edits {
            match &edit.value {
                Some(value) => overrides::apply(&mut document, edit.key, value.clone()),
                None => overrides::remove(&mut document, edit.key),
            }
            .map_err(|m| named(edit, m))?;
            file = document
                .clone()
                .try_into()
                .map_err(|err: toml::de::Error| {
                    named(edit, suggest::with_suggestion(err.message().trim()))
                })?;
        }
        // Values outside the tree, the shading and the materials name no
        // file: what was loaded for the scene still holds.
        fn section<'k>(edit: &Edit<'k>) -> &'k str {
            edit.key.split('.').next().unwrap_or_default()
        }
        let same_files = edits
            .iter()
            .all(|edit| matches!(section(edit), "render" | "output" | "camera"));
        fn kept<T: Clone>(lock: &OnceLock<T>, same_files: bool) -> OnceLock<T> {
            if same_files {
                lock.clone()
            } else {
                OnceLock::new()
            }
        }
        let origin = Arc::new(Origin {
            text: self.origin.text.clone(),
            canonical: self.origin.canonical.clone(),
            format: self.origin.format,
            folder: self.origin.folder.clone(),
            user_code: kept(&self.origin.user_code, same_files),
            height_images: kept(&self.origin.height_images, same_files),
            environment: kept(&self.origin.environment, same_files),
            material_maps: kept(&self.origin.material_maps, same_files),
            overrides: [self.origin.overrides.as_slice(), recorded].concat(),
        });
        let mut scene = Self::from_file(file, &self.source, origin, self.time).map_err(|err| {
            let culprit = err.key.as_deref().and_then(|key| {
                edits
                    .iter()
                    .rev()
                    .find(|edit| overrides::concerns(edit.key, key))
            });
            match culprit {
                Some(edit) => SceneError {
                    source_name: edit.source_name.clone(),
                    line: None,
                    column: None,
                    ..err
                },
                None => err,
            }
        })?;
        // The output's settings leave every parameter slot as it was.
        if edits.iter().all(|edit| section(edit) == "output") {
            scene.samples = Arc::clone(&self.samples);
        }
        Ok(scene)
    }

    /// The `--set` overrides this scene was made with, as given.
    pub(crate) fn overrides(&self) -> &[String] {
        &self.origin.overrides
    }

    /// Validates and compiles `file` with its animations evaluated at `time`.
    fn from_file(
        file: SceneFile,
        source_name: &str,
        origin: Arc<Origin>,
        time: f32,
    ) -> Result<Self, SceneError> {
        let doc = Document {
            text: &origin.text,
            format: origin.format,
            source_name,
        };
        let invalid = |err: InvalidValue| doc.error(&err.key, err.message);
        if file.version != FORMAT_VERSION {
            return Err(invalid(InvalidValue::at(
                &["version"],
                format!(
                    "scene format version {} is not supported; this vkmarch reads version {FORMAT_VERSION}",
                    file.version
                ),
            )));
        }
        if file.animate.is_empty() {
            return Self::compile_file(file, &doc, &origin, time);
        }
        // JSON, which the animation works on, has no NaN or infinity: such a
        // value would turn into null and be blamed on the animation. (The
        // keyframes themselves are checked by animate::check.)
        if let Some(key) = toml::Value::try_from(&file).ok().and_then(|mut tree| {
            if let Some(table) = tree.as_table_mut() {
                table.remove("animate");
            }
            first_non_finite(&tree, &mut Vec::new())
        }) {
            return Err(doc.error(
                &key,
                "must be a finite number (nan and inf are refused in a scene with [[animate]])",
            ));
        }
        let not_serializable =
            |err: serde_json::Error| doc.error(&["animate".into()], err.to_string());
        let written_out = file.lights_written_out(file.animate.iter().map(|a| a.path.as_str()));
        let mut document = serde_json::to_value(&written_out).map_err(not_serializable)?;
        animate::check(&file.animate, &document).map_err(invalid)?;
        animate::apply(&file.animate, &mut document, time);
        let animated = serde_json::from_value(document).map_err(not_serializable)?;
        Self::compile_file(animated, &doc, &origin, time).map_err(|err| {
            let Some(key) = err.key.clone() else {
                return err;
            };
            let mut culprits = animate::responsible(&file.animate, &key);
            if culprits.is_empty() {
                // No entry animates the key: if the file's own values fail
                // the same way (a bad value, an override's), the animation
                // has nothing to do with it.
                let still = Self::compile_file(file.clone(), &doc, &origin, time);
                if still.is_err_and(|still| still.key.as_ref() == Some(&key)) {
                    return err;
                }
                // A value made invalid by another one (a camera position
                // reaching its target): the entries animating its section,
                // or any entry where none does.
                let section = key.split('.').next().unwrap_or_default();
                culprits = animate::responsible(&file.animate, section);
                if culprits.is_empty() {
                    culprits = (0..file.animate.len()).collect();
                }
            }
            if let [one] = culprits.as_slice() {
                return doc.error(
                    &["animate".into(), one.to_string(), "keys".into()],
                    format!("at t = {time} s, {key}: {}", err.message),
                );
            }
            let named = culprits
                .iter()
                .map(|i| format!("animate.{i}"))
                .collect::<Vec<_>>()
                .join(", ");
            SceneError {
                message: format!("at t = {time} s (animated by {named}): {}", err.message),
                ..err
            }
        })
    }

    /// Validates and compiles `file`, whose values are final.
    fn compile_file(
        file: SceneFile,
        doc: &Document<'_>,
        origin: &Arc<Origin>,
        time: f32,
    ) -> Result<Self, SceneError> {
        let invalid = |err: InvalidValue| doc.error(&err.key, err.message);
        let base = &origin.folder;
        check_settings(&file).map_err(invalid)?;
        let object_path = vec!["object".to_owned()];
        file.object
            .validate(&object_path)
            .map_err(|err| doc.error(&err.path, err.message))?;
        check_materials(&file.object, &object_path, &file.materials).map_err(invalid)?;
        let (user_sources, user_functions) = match origin.user_code.get() {
            Some(code) => code.clone(),
            None => {
                let code = load_user_code(&file.object, &object_path, doc, base)?;
                // Another thread may have filled it first, with the same files.
                origin.user_code.get_or_init(|| code.clone());
                code
            }
        };
        let height_images: Vec<HeightImage> = match origin.height_images.get() {
            Some(images) => images.iter().map(|(image, _)| image.clone()).collect(),
            None => {
                let images = load_height_images(&file.object, &object_path, doc, base)?;
                let loaded = images.iter().map(|(image, _)| image.clone()).collect();
                origin.height_images.get_or_init(|| images);
                loaded
            }
        };
        let environment = match origin.environment.get() {
            Some(loaded) => loaded.clone(),
            None => {
                let loaded = load_environment(&file.shading, doc, base)?;
                origin.environment.get_or_init(|| loaded.clone());
                loaded
            }
        };
        let material_maps: Vec<MaterialMap> = match origin.material_maps.get() {
            Some(maps) => maps.iter().map(|(map, _)| map.clone()).collect(),
            None => {
                let maps = load_material_maps(&file.materials, doc, base)?;
                let loaded = maps.iter().map(|(map, _)| map.clone()).collect();
                origin.material_maps.get_or_init(|| maps);
                loaded
            }
        };
        let shading = compile::ShadingInputs {
            camera: file
                .camera
                .slots(file.render.width, file.render.height, time),
            settings: file
                .shading
                .slots(
                    file.render.background_is_transparent(&file.shading),
                    file.ambient_in_use(),
                    environment.as_ref().map(|(e, _, _)| &**e),
                )
                .to_vec(),
            default_material: Material {
                color: Some(file.shading.color),
                specular: 0.0,
                exponent: default_exponent(),
                albedo_map: None,
                specular_map: None,
                projection: None,
                scale: None,
                sharpness: None,
            }
            .slots([None, None]),
            materials: file
                .materials
                .iter()
                .map(|(name, m)| {
                    let index = |key: &Option<String>, encoding| {
                        key.as_ref().map(|key| {
                            material_maps
                                .iter()
                                .position(|loaded| {
                                    loaded.key == *key && loaded.encoding == encoding
                                })
                                .expect("every material's map is loaded")
                        })
                    };
                    let maps = [
                        index(&m.albedo_map, Encoding::Colour),
                        index(&m.specular_map, Encoding::Data),
                    ];
                    (name.clone(), m.slots(maps))
                })
                .collect(),
            lights: file.lights_in_use().iter().map(Light::slots).collect(),
        };
        let compiled = compile::compile(
            &file.object,
            user_sources,
            &user_functions,
            &height_images,
            &shading,
            file.render.cull.min_data_children(),
        )
        .map_err(|err| doc.error(&object_path, err.to_string()))?;
        Ok(Self {
            source: doc.source_name.to_owned(),
            file,
            compiled,
            time,
            origin: Arc::clone(origin),
            samples: Arc::default(),
        })
    }

    /// Whether its kernel logs every beauty sample's march, for a deep
    /// output (`output.deep`): the renderer then hands each band's march
    /// beside its AOVs.
    pub fn logs_march(&self) -> bool {
        self.file.output.deep.is_some()
    }

    /// The deep output's path (`output.deep`), `None` for none.
    pub fn deep_output(&self) -> Option<&Path> {
        self.file.output.deep.as_deref()
    }

    /// Whether its values change with time: keyframes or an orbit camera.
    pub fn is_animated(&self) -> bool {
        !self.file.animate.is_empty() || matches!(self.file.camera, Camera::Orbit { .. })
    }

    /// Whether its renders get a specialised kernel (`render.specialize`
    /// is not `never`, and the values it bakes in can be: see
    /// `CompiledScene::bakes`).
    pub fn specializes(&self) -> bool {
        self.file.render.specialize != Specialize::Never
            && self.compiled.bakes(&self.varying_slots())
    }

    /// The parameter slots a specialised kernel of this scene reads from the
    /// block rather than bakes in: none for a still, or with `always`; for
    /// `auto`, those whose values differ across the animation's samples.
    pub fn varying_slots(&self) -> Vec<bool> {
        if self.file.render.specialize != Specialize::Auto {
            return Vec::new();
        }
        let mut varying = vec![false; self.compiled.params.len()];
        for sample in self.animation_samples() {
            for (slot, (a, b)) in sample
                .compiled
                .params
                .iter()
                .zip(&self.compiled.params)
                .enumerate()
            {
                varying[slot] |= a.map(f32::to_bits) != b.map(f32::to_bits);
            }
        }
        varying
    }

    /// The scene at each of `sample_times` (those where it is valid): empty
    /// for a still. Made once per scene file and shared by its frames.
    pub(crate) fn animation_samples(&self) -> &[Scene] {
        self.samples.get_or_init(|| {
            self.sample_times()
                .into_iter()
                .filter_map(|time| {
                    let mut sample = Self::from_file(
                        self.file.clone(),
                        &self.source,
                        Arc::clone(&self.origin),
                        time,
                    )
                    .ok()?;
                    sample.samples = Arc::default();
                    Some(sample)
                })
                .collect()
        })
    }

    /// Times that tell the values an animation changes from those it does
    /// not: every key, points between keys at fractions no period shares
    /// with a whole turn, and an orbit's period likewise; at most
    /// `MAX_ANIMATION_SAMPLES` of them. They depend on the file alone, so
    /// every frame of a sequence, on any machine, makes the same kernel.
    fn sample_times(&self) -> Vec<f32> {
        if !self.is_animated() {
            return Vec::new();
        }
        const FRACTIONS: [f64; 2] = [std::f64::consts::FRAC_1_PI, std::f64::consts::FRAC_1_SQRT_2];
        let mut keys: Vec<f64> = self
            .file
            .animate
            .iter()
            .flat_map(|animation| animation.keys.iter().map(|key| f64::from(key.0)))
            .chain([0.0])
            .collect();
        keys.sort_by(f64::total_cmp);
        keys.dedup();
        let mut times = keys.clone();
        for pair in keys.windows(2) {
            times.extend(FRACTIONS.map(|f| pair[0] + (pair[1] - pair[0]) * f));
        }
        if let Camera::Orbit { period, .. } = self.file.camera {
            times.extend(FRACTIONS.map(|f| f64::from(period) * f));
        }
        if times.len() > MAX_ANIMATION_SAMPLES {
            let stride = times.len().div_ceil(MAX_ANIMATION_SAMPLES);
            times = times.into_iter().step_by(stride).collect();
        }
        times
            .into_iter()
            .map(|t| t as f32)
            .filter(|t| t.is_finite())
            .collect()
    }

    /// MurmurHash3 of the scene as parsed (its canonical form, so that a
    /// comment, the layout or a default written out changes nothing),
    /// followed (where it names any) by each WGSL file's name and text and
    /// then by its `--set` overrides, as hex: tells renders of different
    /// versions of a scene apart, an edited WGSL file or another override
    /// included.
    pub(crate) fn content_hash(&self) -> String {
        let mut bytes = self.origin.canonical.as_bytes().to_vec();
        if let Some((sources, _)) = self.origin.user_code.get() {
            for source in sources {
                bytes.push(0);
                bytes.extend_from_slice(source.name.as_bytes());
                bytes.push(0);
                bytes.extend_from_slice(source.text.as_bytes());
            }
        }
        if let Some(images) = self.origin.height_images.get() {
            for (image, file_hash) in images {
                bytes.push(0);
                bytes.extend_from_slice(image.name.as_bytes());
                bytes.push(0);
                bytes.extend_from_slice(&file_hash.to_le_bytes());
            }
        }
        if let Some(Some((_, name, file_hash))) = self.origin.environment.get() {
            bytes.push(0);
            bytes.extend_from_slice(name.as_bytes());
            bytes.push(0);
            bytes.extend_from_slice(&file_hash.to_le_bytes());
        }
        for (map, file_hash) in self.origin.material_maps.get().into_iter().flatten() {
            bytes.push(0);
            bytes.extend_from_slice(map.name.as_bytes());
            bytes.push(0);
            bytes.extend_from_slice(&file_hash.to_le_bytes());
        }
        for text in &self.origin.overrides {
            bytes.extend_from_slice(b"\n--set ");
            bytes.extend_from_slice(text.as_bytes());
        }
        format!("{:08x}", crate::hash::murmur3_32(&bytes, 0))
    }

    /// The images the materials name (`albedo_map`, `specular_map`),
    /// decoded, in the order
    /// of the kernel's descriptor array of them.
    pub fn material_maps(&self) -> impl Iterator<Item = &MaterialMap> {
        self.origin
            .material_maps
            .get()
            .into_iter()
            .flatten()
            .map(|(map, _)| map)
    }

    /// The environment `[shading] environment` names, decoded, and its
    /// path as resolved.
    pub fn environment(&self) -> Option<(&Arc<Environment>, &str)> {
        self.origin
            .environment
            .get()
            .and_then(Option::as_ref)
            .map(|(environment, name, _)| (environment, name.as_str()))
    }

    /// The Lipschitz bound the tracer divides its steps by.
    pub fn lipschitz(&self) -> f32 {
        self.file
            .render
            .lipschitz
            .unwrap_or(self.compiled.lipschitz)
    }

    /// What each step multiplies the field's value by.
    pub fn step_multiplier(&self) -> f32 {
        self.file.render.step_scale / self.lipschitz()
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.file.render.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.file.render.height
    }
}

/// The key path of the first NaN or infinite number in `value`.
fn first_non_finite(value: &toml::Value, path: &mut Vec<String>) -> Option<Vec<String>> {
    let mut descend = |key: String, inner: &toml::Value| {
        path.push(key);
        let found = first_non_finite(inner, path);
        path.pop();
        found
    };
    match value {
        toml::Value::Float(x) if !x.is_finite() => Some(path.clone()),
        toml::Value::Table(table) => table.iter().find_map(|(k, v)| descend(k.clone(), v)),
        toml::Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, v)| descend(i.to_string(), v)),
        _ => None,
    }
}

/// A value that parsed but cannot be used; `key` is its path in the document.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {message}", key.join("."))]
pub struct InvalidValue {
    /// The value's key path, one entry per key or array index, e.g.
    /// `["render", "spp"]`.
    pub key: Vec<String>,
    /// What is wrong with it and what would be accepted.
    pub message: String,
}

impl InvalidValue {
    fn at(key: &[&str], message: impl Into<String>) -> Self {
        Self {
            key: key.iter().map(|k| (*k).to_owned()).collect(),
            message: message.into(),
        }
    }
}

fn check_resolution(width: u32, height: u32) -> Result<(), InvalidValue> {
    for (key, side) in [("width", width), ("height", height)] {
        one_to(&["render", key], side, MAX_SIDE, " pixels")?;
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_PIXELS {
        return Err(InvalidValue::at(
            &["render", "width"],
            format!("{width}x{height} is {pixels} pixels; at most {MAX_PIXELS} are supported"),
        ));
    }
    Ok(())
}

fn positive(key: &[&str], value: f32) -> Result<(), InvalidValue> {
    checked(key, Check::Positive, &[value])
}

/// `value` against `check`, blamed on `key`.
fn checked(key: &[&str], check: Check, value: &[f32]) -> Result<(), InvalidValue> {
    check
        .apply(value)
        .map_err(|message| InvalidValue::at(key, message))
}

fn finite3(key: &[&str], value: &[f32; 3]) -> Result<(), InvalidValue> {
    checked(key, Check::Finite, value)
}

fn non_negative3(key: &[&str], value: &[f32; 3]) -> Result<(), InvalidValue> {
    checked(key, Check::NonNegativeAll, value)
}

fn check_miss_depth(depth: f32) -> Result<(), InvalidValue> {
    if depth > 0.0 {
        Ok(())
    } else {
        Err(InvalidValue::at(
            &["render", "miss_depth"],
            format!("must be above 0 (inf for +infinity), got {depth}"),
        ))
    }
}

fn check_settings(file: &SceneFile) -> Result<(), InvalidValue> {
    let render = &file.render;
    check_resolution(render.width, render.height)?;
    one_to(
        &["render", "max_steps"],
        render.max_steps,
        MAX_STEPS_LIMIT,
        "",
    )?;
    positive(&["render", "hit_epsilon"], render.hit_epsilon)?;
    positive(&["render", "max_distance"], render.max_distance)?;
    check_miss_depth(render.miss_depth)?;
    if !(render.step_scale.is_finite() && render.step_scale > 0.0 && render.step_scale <= 1.0) {
        return Err(InvalidValue::at(
            &["render", "step_scale"],
            format!("must be in (0, 1], got {}", render.step_scale),
        ));
    }
    if let Some(lipschitz) = render.lipschitz {
        positive(&["render", "lipschitz"], lipschitz)?;
    }
    one_to(&["render", "spp"], render.spp, MAX_SPP, "")?;
    check_tracer(render)?;
    file.camera.validate()?;
    check_shading(&file.shading)?;
    for (name, material) in &file.materials {
        check_material_map(name, material)?;
        if let Some(color) = &material.color {
            non_negative3(&["materials", name, "color"], color)?;
        }
        non_negative(&["materials", name, "specular"], material.specular)?;
        if !(material.exponent.is_finite() && material.exponent >= 1.0) {
            return Err(InvalidValue::at(
                &["materials", name, "exponent"],
                format!(
                    "must be a finite number of at least 1, got {}",
                    material.exponent
                ),
            ));
        }
    }
    if file.lights.len() > MAX_LIGHTS {
        return Err(InvalidValue::at(
            &["lights"],
            format!("at most {MAX_LIGHTS} lights, got {}", file.lights.len()),
        ));
    }
    for (i, light) in file.lights.iter().enumerate() {
        check_light(light, &i.to_string())?;
    }
    check_exposure(file.output.exposure)?;
    match &file.output.deep {
        Some(path) => check_deep(path),
        None => Ok(()),
    }
}

/// A deep output is an EXR: readers go by the extension.
fn check_deep(path: &Path) -> Result<(), InvalidValue> {
    let is_exr = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if is_exr {
        Ok(())
    } else {
        Err(InvalidValue::at(
            &["output", "deep"],
            format!(
                "{} must end in .exr: vkmarch writes a deep OpenEXR there",
                path.display()
            ),
        ))
    }
}

/// A count from 1 to `max` (`unit` after the bound, as " pixels").
fn one_to(key: &[&str], value: u32, max: u32, unit: &str) -> Result<(), InvalidValue> {
    if (1..=max).contains(&value) {
        Ok(())
    } else {
        Err(InvalidValue::at(
            key,
            format!("must be between 1 and {max}{unit}, got {value}"),
        ))
    }
}

fn check_tracer(render: &RenderSection) -> Result<(), InvalidValue> {
    let w = render.over_relaxation;
    if !(w.is_finite() && (1.0..MAX_OVER_RELAXATION).contains(&w)) {
        return Err(InvalidValue::at(
            &["render", "over_relaxation"],
            format!("must be in [1, {MAX_OVER_RELAXATION}), got {w}"),
        ));
    }
    non_negative(&["render", "pixel_cone"], render.pixel_cone)
}

fn check_exposure(exposure: f32) -> Result<(), InvalidValue> {
    if exposure.is_finite() && exposure.abs() <= 64.0 {
        Ok(())
    } else {
        Err(InvalidValue::at(
            &["output", "exposure"],
            format!("must be a number of stops between -64 and 64, got {exposure}"),
        ))
    }
}

fn non_negative(key: &[&str], value: f32) -> Result<(), InvalidValue> {
    checked(key, Check::NonNegative, &[value])
}

fn check_shading(shading: &Shading) -> Result<(), InvalidValue> {
    non_negative3(&["shading", "color"], &shading.color)?;
    non_negative3(&["shading", "background"], &shading.background)?;
    if let Some(top) = &shading.background_top {
        non_negative3(&["shading", "background_top"], top)?;
    }
    non_negative3(&["shading", "ambient"], &shading.ambient)?;
    if shading
        .environment
        .as_ref()
        .is_some_and(|e| e.trim().is_empty())
    {
        return Err(InvalidValue::at(
            &["shading", "environment"],
            "names no file".to_owned(),
        ));
    }
    if !shading.environment_rotation.is_finite() {
        return Err(InvalidValue::at(
            &["shading", "environment_rotation"],
            format!("must be finite, got {}", shading.environment_rotation),
        ));
    }
    positive(&["shading", "normal_epsilon"], shading.normal_epsilon)?;
    let lit_only = |key: &str, what: &str| {
        InvalidValue::at(
            &["shading", key],
            format!("{what} computed by the lit model only: set shading.model = \"lit\""),
        )
    };
    if let Some(shadows) = &shading.shadows {
        if shading.model != ShadingModel::Lit {
            return Err(lit_only("shadows", "shadows are"));
        }
        positive(&["shading", "shadows", "sharpness"], shadows.sharpness)?;
        positive(&["shading", "shadows", "start"], shadows.start)?;
        positive(
            &["shading", "shadows", "max_distance"],
            shadows.max_distance,
        )?;
        one_to(
            &["shading", "shadows", "max_steps"],
            shadows.max_steps,
            MAX_SHADOW_STEPS,
            "",
        )?;
    }
    if let Some(ao) = &shading.ao {
        if shading.model != ShadingModel::Lit {
            return Err(lit_only("ao", "ambient occlusion is"));
        }
        one_to(&["shading", "ao", "taps"], ao.taps, MAX_AO_TAPS, "")?;
        positive(&["shading", "ao", "radius"], ao.radius)?;
        non_negative(&["shading", "ao", "strength"], ao.strength)?;
    }
    if let Some(fog) = &shading.fog {
        non_negative3(&["shading", "fog", "color"], &fog.color)?;
        non_negative(&["shading", "fog", "density"], fog.density)?;
    }
    Ok(())
}

fn check_light(light: &Light, index: &str) -> Result<(), InvalidValue> {
    let (kind, wanted, given, unwanted, other) = match light.kind {
        LightKind::Point => (
            "point",
            "position",
            light.position,
            "direction",
            light.direction,
        ),
        LightKind::Directional => (
            "directional",
            "direction",
            light.direction,
            "position",
            light.position,
        ),
    };
    if other.is_some() {
        return Err(InvalidValue::at(
            &["lights", index, unwanted],
            format!("a {kind} light has no {unwanted}; give it a {wanted}"),
        ));
    }
    let Some(vector) = given else {
        return Err(InvalidValue::at(
            &["lights", index],
            format!("a {kind} light needs a {wanted}"),
        ));
    };
    finite3(&["lights", index, wanted], &vector)?;
    if light.kind == LightKind::Directional && Vec3::from_array(vector).length() <= 1e-6 {
        return Err(InvalidValue::at(
            &["lights", index, "direction"],
            "must not be zero",
        ));
    }
    non_negative3(&["lights", index, "color"], &light.color)?;
    non_negative(&["lights", index, "intensity"], light.intensity)
}

/// Reads every WGSL file the tree names, checks each on its own (so naga's
/// diagnostics point into the user's file) and that it defines the function
/// the node calls, as `fn NAME(p: vec3<f32>) -> f32`. Returns the files, each
/// once, and the functions they define.
fn load_user_code(
    root: &Node,
    root_path: &[String],
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<(Vec<UserSource>, Vec<String>), SceneError> {
    let mut wgsl_nodes = Vec::new();
    collect_nodes(root, root_path.to_vec(), &mut wgsl_nodes, &|node| {
        matches!(node, Node::Serde(SerdeNode::Wgsl { .. }))
    });
    if wgsl_nodes.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    let library: Vec<String> = shader::validate(&shader::library())
        .map(|(module, _)| {
            shader::global_names(&module)
                .into_iter()
                .map(|(name, _)| name)
                .collect()
        })
        .unwrap_or_default();
    let mut sources: Vec<UserSource> = Vec::new();
    // Every user function, and whether it has the signature of a distance.
    let mut functions: Vec<(String, bool)> = Vec::new();
    for (path, node) in wgsl_nodes {
        let Node::Serde(SerdeNode::Wgsl { file, function, .. }) = node else {
            continue;
        };
        let (name, resolved) = base.resolve(Path::new(file));
        let key = |k: &str| {
            let mut key = path.clone();
            key.push(k.to_owned());
            key
        };
        if !sources.iter().any(|s| s.name == name) {
            let text = resolved
                .and_then(|resolved| {
                    crate::input::read_bounded_text(&resolved, MAX_WGSL_BYTES)
                        .map_err(|err| err.to_string())
                })
                .map_err(|err| doc.error(&key("file"), format!("cannot read {name}: {err}")))?;
            let mut segments = shader::library();
            segments.push(Segment {
                name: name.clone(),
                text: text.clone(),
            });
            let (module, _) = shader::validate(&segments).map_err(|err| {
                // A file that is not WGSL may be any file of the machine:
                // where its parse stops at a token it cannot take ("...,
                // found X"), the error points at the line and column but
                // quotes none of its text. Errors about the names of a
                // file that parses as far as declarations (a redefinition,
                // a recursion) keep the names.
                let unexpected = err.message.contains(", found ");
                let message = if err.file == name && unexpected && !shader::parses(&segments) {
                    without_quotes_of(&err.message, &err.source_line)
                } else {
                    err.message.clone()
                };
                SceneError {
                    source_name: err.file.clone(),
                    line: (err.line > 0).then_some(err.line),
                    column: (err.line > 0).then_some(err.column),
                    key: None,
                    message,
                }
            })?;
            check_user_module(&module, &segments, &library)?;
            for (_, f) in module.functions.iter() {
                let Some(fname) = &f.name else { continue };
                if library.contains(fname) {
                    continue;
                }
                let takes_point = f.arguments.len() == 1
                    && matches!(
                        module.types[f.arguments[0].ty].inner,
                        naga::TypeInner::Vector {
                            size: naga::VectorSize::Tri,
                            scalar: naga::Scalar::F32
                        }
                    );
                let returns_distance = f.result.as_ref().is_some_and(|r| {
                    matches!(
                        module.types[r.ty].inner,
                        naga::TypeInner::Scalar(naga::Scalar::F32)
                    )
                });
                functions.push((fname.clone(), takes_point && returns_distance));
            }
            sources.push(UserSource {
                name: name.clone(),
                text,
            });
        }
        match functions.iter().find(|(f, _)| f == function) {
            Some((_, true)) => {}
            Some((_, false)) => {
                return Err(doc.error(
                    &key("function"),
                    format!("{function} in {name} must have the signature fn {function}(p: vec3<f32>) -> f32"),
                ))
            }
            None => {
                return Err(doc.error(
                    &key("function"),
                    format!("{name} defines no function {function}"),
                ))
            }
        }
    }
    let distances = functions
        .into_iter()
        .filter_map(|(f, is_distance)| is_distance.then_some(f))
        .collect();
    Ok((sources, distances))
}

/// `message` with every fragment it quotes (in "", '' or ``) that is text
/// of `line` replaced by an ellipsis.
fn without_quotes_of(message: &str, line: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(start) = rest.find(['"', '\'', '`']) {
        let quote = rest[start..].chars().next().expect("a quote was found");
        let after = &rest[start + 1..];
        let Some(length) = after.find(quote) else {
            break;
        };
        let quoted = &after[..length];
        let unescaped = quoted.replace("\\\"", "\"").replace("\\\\", "\\");
        out.push_str(&rest[..start]);
        if !quoted.is_empty() && (line.contains(quoted) || line.contains(unescaped.as_str())) {
            out.push('…');
        } else {
            out.push_str(&rest[start..start + 1 + length + 1]);
        }
        rest = &after[length + 1..];
    }
    out.push_str(rest);
    out
}

/// A user file is compiled into the kernel's module, so it must leave the
/// kernel's names, bindings and entry point alone: it may declare functions,
/// types, constants, overrides and `var<private>` globals of its own. (A
/// `var<workgroup>` would also be shared between pixels, and lavapipe takes
/// many minutes to compile a large one.)
fn check_user_module(
    module: &naga::Module,
    segments: &[Segment],
    library: &[String],
) -> Result<(), SceneError> {
    let fail = |offset: Option<usize>, message: String| {
        let err = match offset {
            Some(offset) => shader::error_at(segments, offset, message),
            None => shader::ShaderError {
                file: segments.last().map(|s| s.name.clone()).unwrap_or_default(),
                line: 0,
                column: 0,
                message,
                source_line: String::new(),
            },
        };
        SceneError {
            source_name: err.file,
            line: (err.line > 0).then_some(err.line),
            column: (err.line > 0).then_some(err.column),
            key: None,
            message: err.message,
        }
    };
    if let Some(entry) = module.entry_points.first() {
        return Err(fail(
            None,
            format!(
                "declares the entry point {}; the kernel has its own, and a user file may only define functions for it to call",
                entry.name
            ),
        ));
    }
    for (handle, var) in module.global_variables.iter() {
        if var.space != naga::AddressSpace::Private {
            let name = var.name.clone().unwrap_or_default();
            let offset = module.global_variables.get_span(handle).to_range();
            let kind = match var.space {
                naga::AddressSpace::Uniform => "a var<uniform>".to_owned(),
                naga::AddressSpace::Storage { .. } => "a var<storage>".to_owned(),
                naga::AddressSpace::Handle => "a texture or sampler".to_owned(),
                naga::AddressSpace::WorkGroup => "a var<workgroup>".to_owned(),
                naga::AddressSpace::Immediate => "a var<immediate>".to_owned(),
                other => format!("a {other:?} variable"),
            };
            return Err(fail(
                offset.map(|r| r.start),
                format!(
                    "`{name}` is {kind}; a user file may only declare var<private> globals (the kernel owns every binding and the workgroup memory)"
                ),
            ));
        }
    }
    for (name, offset) in shader::global_names(module) {
        if library.contains(&name) {
            continue;
        }
        let generated = ["scene_", "SCENE_", "FEATURE_"]
            .iter()
            .any(|prefix| name.starts_with(prefix));
        if generated || kernel::TRACE_KERNEL_NAMES.contains(&name.as_str()) {
            return Err(fail(
                offset,
                format!(
                    "`{name}` is a name the kernel declares (shaders/trace.wgsl, or the generated scene_*, SCENE_* and FEATURE_* names); rename it"
                ),
            ));
        }
    }
    Ok(())
}

/// A material without an albedo map needs a colour, a specular map a
/// specular weight to scale, and the maps' settings need a map (sharpness
/// a triplanar one); scale and sharpness are positive.
fn check_material_map(name: &str, material: &Material) -> Result<(), InvalidValue> {
    let key = |k: &'static str| ["materials", name, k];
    if material.albedo_map.is_none() && material.color.is_none() {
        return Err(InvalidValue::at(
            &["materials", name],
            "needs a color (or an albedo_map)",
        ));
    }
    if material.specular_map.is_some() && material.specular <= 0.0 {
        return Err(InvalidValue::at(
            &key("specular_map"),
            "scales the material's specular weight, which is 0: give `specular` (its weight where the map is 1)",
        ));
    }
    if material.albedo_map.is_none() && material.specular_map.is_none() {
        for (field, given) in [
            ("projection", material.projection.is_some()),
            ("scale", material.scale.is_some()),
            ("sharpness", material.sharpness.is_some()),
        ] {
            if given {
                return Err(InvalidValue::at(
                    &key(field),
                    format!("{field} places an albedo_map, and the material has none"),
                ));
            }
        }
    }
    if material.sharpness.is_some()
        && material
            .projection
            .is_some_and(|p| p != Projection::Triplanar)
    {
        return Err(InvalidValue::at(
            &key("sharpness"),
            "sharpness weighs the projections of a triplanar map only",
        ));
    }
    if let Some(scale) = material.scale {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(InvalidValue::at(
                &key("scale"),
                format!("must be a finite number above 0 (repeats per world unit), got {scale}"),
            ));
        }
    }
    if let Some(sharpness) = material.sharpness {
        if !(sharpness.is_finite() && (1.0..=64.0).contains(&sharpness)) {
            return Err(InvalidValue::at(
                &key("sharpness"),
                format!("must be a number from 1 to 64, got {sharpness}"),
            ));
        }
    }
    Ok(())
}

/// Every `material = "NAME"` must name a `[materials.NAME]` table.
fn check_materials(
    node: &Node,
    path: &[String],
    materials: &std::collections::BTreeMap<String, Material>,
) -> Result<(), InvalidValue> {
    if let Some(name) = node.material() {
        if !materials.contains_key(name) {
            let known: Vec<&str> = materials.keys().map(String::as_str).collect();
            let listed = if known.is_empty() {
                "the scene defines no [materials]".to_owned()
            } else {
                suggest::with_suggestion(&format!(
                    "unknown material `{name}`, expected one of {}",
                    known
                        .iter()
                        .map(|k| format!("`{k}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            };
            let mut key: Vec<String> = path.to_vec();
            key.push("material".into());
            return Err(InvalidValue {
                key,
                message: format!("no material named {name:?}: {listed}"),
            });
        }
    }
    for (key, child) in node.children() {
        let mut child_path = path.to_vec();
        child_path.extend(key);
        check_materials(child, &child_path, materials)?;
    }
    Ok(())
}

/// Reads and decodes the environment `shading` names, with its path as
/// resolved and its file's MurmurHash3; an error at `shading.environment`.
fn load_environment(
    shading: &Shading,
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<Option<(Arc<Environment>, String, u32)>, SceneError> {
    let Some(image) = &shading.environment else {
        return Ok(None);
    };
    let (name, resolved) = base.resolve(Path::new(image));
    let key = ["shading".to_owned(), "environment".to_owned()];
    let fail = |why: String| doc.error(&key, format!("cannot use the environment {name}: {why}"));
    let bytes =
        crate::input::read_bounded(&resolved.map_err(fail)?, crate::environment::MAX_FILE_BYTES)
            .map_err(|err| fail(err.to_string()))?;
    let environment = Environment::decode(&bytes).map_err(|err| fail(err.to_string()))?;
    let hash = crate::hash::murmur3_32(&bytes, 0);
    Ok(Some((Arc::new(environment), name, hash)))
}

/// An image a material names, decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialMap {
    /// As the material's key writes it.
    pub key: String,
    /// What its 8-bit values stand for: colour for an albedo map, data for
    /// a specular map.
    pub encoding: Encoding,
    /// As written in messages: the path resolved.
    pub name: String,
    /// Its texels.
    pub texture: Arc<Texture>,
}

/// Reads and decodes every image the materials name, each once per
/// encoding (an albedo map is colour, a specular map data), with its
/// file's MurmurHash3 (for `sceneHash`), at most [`texture::MAX_MAPS`]; an
/// image that cannot be read, decoded or used is an error at the
/// material's `albedo_map` or `specular_map` key.
fn load_material_maps(
    materials: &std::collections::BTreeMap<String, Material>,
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<Vec<(MaterialMap, u32)>, SceneError> {
    let mut maps: Vec<(MaterialMap, u32)> = Vec::new();
    let named = materials.iter().flat_map(|(material, settings)| {
        [
            (
                material,
                "albedo_map",
                &settings.albedo_map,
                Encoding::Colour,
            ),
            (
                material,
                "specular_map",
                &settings.specular_map,
                Encoding::Data,
            ),
        ]
    });
    for (material, field, image, encoding) in named {
        let Some(image) = image else {
            continue;
        };
        if maps
            .iter()
            .any(|(loaded, _)| loaded.key == *image && loaded.encoding == encoding)
        {
            continue;
        }
        let (name, resolved) = base.resolve(Path::new(image));
        let key = ["materials".to_owned(), material.clone(), field.to_owned()];
        let fail =
            |why: String| doc.error(&key, format!("cannot use the material map {name}: {why}"));
        if maps.len() == texture::MAX_MAPS {
            return Err(fail(format!(
                "a scene may name at most {} material maps",
                texture::MAX_MAPS
            )));
        }
        let bytes = crate::input::read_bounded(&resolved.map_err(fail)?, texture::MAX_FILE_BYTES)
            .map_err(|err| fail(err.to_string()))?;
        let decoded = Texture::decode(&bytes, encoding).map_err(|err| fail(err.to_string()))?;
        maps.push((
            MaterialMap {
                key: image.clone(),
                encoding,
                name,
                texture: Arc::new(decoded),
            },
            crate::cryptomatte::murmur3_32(&bytes, 0),
        ));
    }
    Ok(maps)
}

/// Reads and decodes every height image the tree names, each once, with
/// its file's MurmurHash3 (for `sceneHash`). An image that cannot be read,
/// decoded or used is an error at the node's `image` key.
fn load_height_images(
    root: &Node,
    root_path: &[String],
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<Vec<(HeightImage, u32)>, SceneError> {
    let mut nodes = Vec::new();
    collect_nodes(root, root_path.to_vec(), &mut nodes, &|node| {
        matches!(node, Node::Serde(SerdeNode::Heightfield { .. }))
    });
    let mut images: Vec<(HeightImage, u32)> = Vec::new();
    for (path, node) in nodes {
        let Node::Serde(SerdeNode::Heightfield { image, .. }) = node else {
            continue;
        };
        if images.iter().any(|(loaded, _)| loaded.key == *image) {
            continue;
        }
        let (name, resolved) = base.resolve(Path::new(image));
        let mut key = path.clone();
        key.push("image".to_owned());
        let fail =
            |why: String| doc.error(&key, format!("cannot use the height image {name}: {why}"));
        let bytes =
            crate::input::read_bounded(&resolved.map_err(fail)?, heightfield::MAX_FILE_BYTES)
                .map_err(|err| fail(err.to_string()))?;
        let map = HeightMap::decode(&bytes).map_err(|err| fail(err.to_string()))?;
        images.push((
            HeightImage {
                key: image.clone(),
                name,
                map: Arc::new(map),
            },
            crate::hash::murmur3_32(&bytes, 0),
        ));
    }
    Ok(images)
}

fn collect_nodes<'a>(
    node: &'a Node,
    path: Vec<String>,
    out: &mut Vec<(Vec<String>, &'a Node)>,
    wanted: &dyn Fn(&Node) -> bool,
) {
    if wanted(node) {
        out.push((path.clone(), node));
    }
    for (key, child) in node.children() {
        let mut child_path = path.clone();
        child_path.extend(key);
        collect_nodes(child, child_path, out, wanted);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_look_at_or_orbit_camera_without_fov_sees_45_degrees() {
        let sphere = "[object]\ntype = \"sphere\"\nradius = 1.0\n";
        let look_at = "version = 1\n[camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\n";
        let scene = Scene::parse(&format!("{look_at}{sphere}"), "s.toml").unwrap();
        assert_eq!(
            scene.file.camera,
            Camera::LookAt {
                position: [0.0, 0.0, -5.0],
                target: [0.0; 3],
                up: [0.0, 1.0, 0.0],
                fov: 45.0
            }
        );
        // Same slots as a camera that says 45.
        let said = Scene::parse(&format!("{look_at}fov = 45.0\n{sphere}"), "s.toml").unwrap();
        assert_eq!(scene.compiled.params, said.compiled.params);
        let orbit = "version = 1\n[camera]\ntype = \"orbit\"\ntarget = [0.0, 0.0, 0.0]\nradius = 5.0\nperiod = 4.0\n";
        let scene = Scene::parse(&format!("{orbit}{sphere}"), "s.toml").unwrap();
        assert!(matches!(scene.file.camera, Camera::Orbit { fov, .. } if fov == 45.0));
    }

    const DISPLACED: &str = r#"
version = 1
[object]
type = "displace"
pattern = "sines"
frequency = 5.0
amplitude = 0.25
[object.child]
type = "sphere"
radius = 1.0
"#;

    #[test]
    fn defaults_are_the_tutorial_but_for_the_step_budget() {
        let scene = Scene::parse(DISPLACED, "s.toml").unwrap();
        assert_eq!(scene.file.render, RenderSection::default());
        assert_eq!(scene.file.render.max_steps, 256);
        // sines displacement: 1 + amplitude * frequency * sqrt(3)
        let expected = 1.0 + 0.25 * 5.0 * 3f32.sqrt();
        assert!((scene.lipschitz() - expected).abs() < 1e-6);
        // displacement, sphere, the tutorial camera (origin and kind, image
        // plane, normalize flag, +z and a pixel's width per unit of t: 2
        // over the 720 rows), black background, no ambient, fog,
        // shadows, AO or environment, the tutorial's white point light, the
        // red material
        assert_eq!(
            scene.compiled.params,
            vec![
                [5.0, 0.25, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, -5.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 2.0 / 720.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 16.0, 64.0, 0.01],
                [0.0, 0.5, 1.0, 100.0],
                // No environment, turned by 0 degrees (cosine 1).
                [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [2.0, -5.0, 3.0, 0.0],
                [1.0, 1.0, 1.0, 1.0],
                [1.0, 0.0, 0.0, 0.0],
                // No albedo map (so projection 0, triplanar), scale 1,
                // sharpness 4.
                [32.0, 0.0, 0.0, 1.0],
                [4.0, 0.0, 0.0, 0.0]
            ]
        );
    }

    #[test]
    fn misspelt_names_get_a_suggestion() {
        let err =
            Scene::parse(&DISPLACED.replace("\"sphere\"", "\"spehre\""), "s.toml").unwrap_err();
        assert!(err.message.contains("did you mean `sphere`?"), "{err}");
        let err =
            Scene::parse(&DISPLACED.replace("radius = 1.0", "radis = 1.0"), "s.toml").unwrap_err();
        assert!(err.message.contains("did you mean `radius`?"), "{err}");
    }

    #[test]
    fn json_reads_the_same_structs() {
        let toml_scene = Scene::parse(DISPLACED, "s.toml").unwrap();
        let json = serde_json::to_string(&toml_scene.file).unwrap();
        let json_scene = Scene::parse_in(&json, "s.json", Format::Json, Path::new(".")).unwrap();
        assert_eq!(json_scene.file, toml_scene.file);
        let err = Scene::parse_in(
            "{\"version\": 1,\n \"objekt\": {}}",
            "s.json",
            Format::Json,
            Path::new("."),
        )
        .unwrap_err();
        assert_eq!(err.line, Some(2), "{err}");
    }

    #[test]
    fn syntax_error_has_line_and_column() {
        let err = Scene::parse("version = 1\n[render\n", "bad.toml").unwrap_err();
        assert_eq!((err.line, err.column), (Some(2), Some(8)), "{err}");
        assert!(err.to_string().starts_with("bad.toml:2:8: "), "{err}");
    }

    #[test]
    fn unknown_field_is_named_with_its_line() {
        let text = "version = 1\n[render]\nwidht = 3\n[object]\ntype = \"sphere\"\nradius = 1.0\n";
        let err = Scene::parse(text, "s.toml").unwrap_err();
        assert!(err.message.contains("widht"), "{err}");
        assert_eq!(err.line, Some(3), "{err}");
    }

    #[test]
    fn invalid_value_points_at_its_key() {
        let text = DISPLACED.replace("radius = 1.0", "radius = -2.0");
        let err = Scene::parse(&text, "s.toml").unwrap_err();
        assert_eq!(err.key.as_deref(), Some("object.child.radius"));
        assert_eq!(err.line, Some(10), "{err}");
        assert!(err.message.contains("above 0"), "{err}");
    }

    #[test]
    fn zero_and_oversized_resolutions_are_rejected() {
        for (w, h) in [(0, 10), (10, 0), (MAX_SIDE + 1, 1), (MAX_SIDE, MAX_SIDE)] {
            let text = format!("[render]\nwidth = {w}\nheight = {h}\n{DISPLACED}");
            let text = text.replacen("\nversion = 1", "", 1);
            let text = format!("version = 1\n{text}");
            let err = Scene::parse(&text, "s.toml").unwrap_err();
            assert!(err.key.as_deref().unwrap().starts_with("render."), "{err}");
        }
    }

    #[test]
    fn nan_is_rejected() {
        let text = DISPLACED.replace("amplitude = 0.25", "amplitude = nan");
        let err = Scene::parse(&text, "s.toml").unwrap_err();
        assert_eq!(err.key.as_deref(), Some("object.amplitude"), "{err}");
    }

    #[test]
    fn wrong_version_is_rejected() {
        let err = Scene::parse(&DISPLACED.replace("version = 1", "version = 7"), "s").unwrap_err();
        assert_eq!(err.key.as_deref(), Some("version"));
        assert_eq!(err.line, Some(2));
    }
}
