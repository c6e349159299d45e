//! Materials and lights as a scene names them, their defaults, and their
//! headers (`MaterialHeader`, `LightHeader`) in the parameter block.

use super::*;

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
    pub(super) fn kernel_value(self) -> u32 {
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

pub(super) fn default_exponent() -> f32 {
    32.0
}

impl Material {
    /// The material's header (`MaterialHeader`); `maps` are the descriptor
    /// array indices of its albedo and specular maps.
    pub(super) fn slots(&self, maps: [Option<usize>; 2]) -> [[f32; 4]; material_header::SLOTS] {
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

pub(super) fn white() -> [f32; 3] {
    [1.0, 1.0, 1.0]
}

/// Most lights a scene may have.
pub(crate) const MAX_LIGHTS: usize = 64;

pub(super) fn tutorial_lights() -> Vec<Light> {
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
pub(super) fn default_sun() -> Light {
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

impl Light {
    /// The light's header (`LightHeader`).
    pub(super) fn slots(&self) -> [[f32; 4]; light_header::SLOTS] {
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

pub(super) const LIGHT_POINT: f32 = kernel::TRACE_LIGHT_POINT as f32;
pub(super) const LIGHT_DIRECTIONAL: f32 = kernel::TRACE_LIGHT_DIRECTIONAL as f32;
