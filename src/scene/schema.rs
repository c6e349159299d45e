//! The scene file's serde schema: the sections a scene document is made
//! of (render, camera, shading, output), their defaults, and the header
//! packing of the shading settings the kernel reads.

use super::*;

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
    pub(super) fn lights_written_out<'a>(
        &self,
        mut paths: impl Iterator<Item = &'a str>,
    ) -> SceneFile {
        let mut file = self.clone();
        if self.lights.is_empty() && paths.any(|path| path.split('.').next() == Some("lights")) {
            file.shading.ambient = self.ambient_in_use();
            file.lights = self.lights_in_use().into_owned();
        }
        file
    }
}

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
pub(super) const MAX_ANIMATION_SAMPLES: usize = 64;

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

pub(super) fn default_fov() -> f32 {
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

pub(super) const SHADOWS_NONE: f32 = kernel::TRACE_SHADOWS_NONE as f32;
pub(super) const SHADOWS_HARD: f32 = kernel::TRACE_SHADOWS_HARD as f32;
pub(super) const SHADOWS_SOFT: f32 = kernel::TRACE_SHADOWS_SOFT as f32;

impl Shading {
    /// The shading header (`ShadingHeader`). A transparent background is
    /// RGB 0, A 0, so every pixel stays premultiplied.
    pub(super) fn slots(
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
