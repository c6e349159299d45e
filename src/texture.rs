//! Material maps: the images a `[materials.NAME]` table names
//! (`albedo_map`, `specular_map`), decoded once per scene to linear RGBA,
//! rounded to the half floats the device holds them in, with their mip
//! chain; and the trilinear, repeating lookup at a level chosen from the
//! pixel's footprint that the kernel's `textureSampleLevel` makes through
//! its sampler, which the CPU reference repeats on the same halves.
//!
//! The device's image is `R16G16B16A16_SFLOAT`: linear filtering of it is
//! a format feature every Vulkan device has (32-bit floats' is optional),
//! one format takes 8-bit, 16-bit and HDR images alike, and an 8-bit
//! sRGB image decoded on the host needs no `_SRGB` format, whose decode
//! the CPU reference would have to match bit for bit.
//!
//! Each mip level is the one above it sampled bilinearly at its texel
//! centres, clamped at the edges: for an even side the mean of 2x2 texels,
//! and exactly what `vkCmdBlitImage` with a linear filter computes, so the
//! chain means the same whether the host or the device makes it.

use glam::{Vec2, Vec3, Vec4};

use crate::input::{decode_linear_image, Encoding, ImageDecodeError, ReadError};

/// The widest (and tallest) material map read.
pub const MAX_SIDE: u32 = 8192;

/// The largest material map file read.
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// The most material maps a scene may name: the length of the kernel's
/// descriptor array of them (binding 7).
pub const MAX_MAPS: usize = 8;

/// The largest value a half float holds.
const HALF_MAX: f32 = 65504.0;

/// How far an oblique view stretches a pixel's footprint on a projection's
/// plane at most: beyond it the level stops rising, as an isotropic
/// filter's would without bound until the map is one colour.
pub const MAX_STRETCH: f32 = 8.0;

/// Rec. 709 luma weights: how a specular map's colour becomes its weight.
pub const LUMA: Vec3 = Vec3::new(0.2126, 0.7152, 0.0722);

/// Why a material map cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TextureError {
    /// The file cannot be read.
    #[error("{0}")]
    Read(#[from] ReadError),
    /// The bytes are no image the decoders know.
    #[error(
        "it is not an image vkmarch can decode (PNG, JPEG, TGA, TIFF, Radiance HDR or EXR): {0}"
    )]
    Decode(String),
    /// The image is wider or taller than [`MAX_SIDE`].
    #[error("it is {width}x{height}; a material map is at most {MAX_SIDE}x{MAX_SIDE}")]
    TooLarge {
        /// Its width in texels.
        width: u32,
        /// Its height in texels.
        height: u32,
    },
    /// A texel is negative, infinite, NaN or beyond a half float.
    #[error("it holds a value that is negative, not finite or above {HALF_MAX} (the largest half float) at column {column}, row {row}")]
    BadValue {
        /// Its column, from the left.
        column: u32,
        /// Its row, from the top.
        row: u32,
    },
}

impl From<ImageDecodeError> for TextureError {
    fn from(error: ImageDecodeError) -> Self {
        match error {
            ImageDecodeError::Decode(message) => Self::Decode(message),
            ImageDecodeError::TooLarge { width, height } => Self::TooLarge { width, height },
        }
    }
}

/// One mip level: linear RGBA half floats (held as the f32s they are
/// exactly), row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    /// Texels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// RGBA texels, row by row from the top.
    pub texels: Vec<[f32; 4]>,
}

impl Level {
    fn at(&self, x: u32, y: u32) -> Vec4 {
        Vec4::from_array(self.texels[(y * self.width + x) as usize])
    }

    /// Bilinear between texel centres at texel coordinates (`s`, `t`) (the
    /// texture coordinate times the size, less one half), its neighbours
    /// found by `index` along each axis.
    fn bilinear(&self, s: f32, t: f32, index: impl Fn(i64, u32) -> u32) -> Vec4 {
        let (s0, t0) = (s.floor(), t.floor());
        let (fs, ft) = (s - s0, t - t0);
        let (x0, x1) = (
            index(s0 as i64, self.width),
            index(s0 as i64 + 1, self.width),
        );
        let (y0, y1) = (
            index(t0 as i64, self.height),
            index(t0 as i64 + 1, self.height),
        );
        let top = self.at(x0, y0) * (1.0 - fs) + self.at(x1, y0) * fs;
        let bottom = self.at(x0, y1) * (1.0 - fs) + self.at(x1, y1) * fs;
        top * (1.0 - ft) + bottom * ft
    }

    /// The level at texture coordinates `uv`, repeating (Vulkan's
    /// arithmetic: i = floor(u w - 1/2) and its neighbour, wrapped, weighted
    /// by the fraction).
    fn sample(&self, uv: Vec2) -> Vec4 {
        // Wrapped first, then scaled, as lavapipe's sampler does.
        let s = (uv.x - uv.x.floor()) * self.width as f32 - 0.5;
        let t = (uv.y - uv.y.floor()) * self.height as f32 - 0.5;
        self.bilinear(s, t, |i, n| i.rem_euclid(i64::from(n)) as u32)
    }

    /// The next level down: half the size (at least 1), each texel this one
    /// sampled bilinearly at its centre, clamped at the edges, rounded to
    /// half floats.
    fn halved(&self) -> Level {
        let (width, height) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let (sx, sy) = (
            self.width as f32 / width as f32,
            self.height as f32 / height as f32,
        );
        let clamp = |i: i64, n: u32| i.clamp(0, i64::from(n) - 1) as u32;
        let texels = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| {
                let s = (x as f32 + 0.5) * sx - 0.5;
                let t = (y as f32 + 0.5) * sy - 0.5;
                self.bilinear(s, t, clamp)
                    .to_array()
                    .map(|v| half::f16::from_f32(v).to_f32())
            })
            .collect();
        Level {
            width,
            height,
            texels,
        }
    }

    /// The texels as `R16G16B16A16_SFLOAT` bytes, row by row.
    pub fn half_bytes(&self) -> Vec<u8> {
        self.texels
            .iter()
            .flatten()
            .flat_map(|v| half::f16::from_f32(*v).to_le_bytes())
            .collect()
    }
}

/// A decoded material map and its mip chain, made on the host when first
/// asked for (a renderer that makes it on the device never asks).
#[derive(Debug, Clone)]
pub struct Texture {
    base: Level,
    /// Levels 1 and on, each half the size of the one before (at least 1),
    /// down to 1x1: Vulkan's full chain.
    below: std::sync::OnceLock<Vec<Level>>,
}

/// The chain is a function of level 0.
impl PartialEq for Texture {
    fn eq(&self, other: &Self) -> bool {
        self.base == other.base
    }
}

impl Texture {
    /// Decodes an image file's bytes: 8-bit values as `encoding` says
    /// (colour is sRGB, decoded to linear, alpha linear; data is the value
    /// over 255), 16-bit, Radiance HDR and EXR values are linear as they
    /// are.
    pub fn decode(bytes: &[u8], encoding: Encoding) -> Result<Self, TextureError> {
        let image = decode_linear_image(bytes, MAX_SIDE, encoding)?;
        Self::from_linear(image.width, image.height, &image.rgba)
    }

    /// A map of linear `rgba` texels, `width` to a row, rounded to half
    /// floats, with its chain.
    pub fn from_linear(width: u32, height: u32, rgba: &[[f32; 4]]) -> Result<Self, TextureError> {
        assert_eq!(rgba.len(), width as usize * height as usize);
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(TextureError::TooLarge { width, height });
        }
        if let Some(i) = rgba.iter().position(|c| {
            !c.iter()
                .all(|v| v.is_finite() && (0.0..=HALF_MAX).contains(v))
        }) {
            return Err(TextureError::BadValue {
                column: i as u32 % width,
                row: i as u32 / width,
            });
        }
        let texels = rgba
            .iter()
            .map(|c| c.map(|v| half::f16::from_f32(v).to_f32()))
            .collect();
        Ok(Self {
            base: Level {
                width,
                height,
                texels,
            },
            below: std::sync::OnceLock::new(),
        })
    }

    /// Level 0's width in texels.
    pub fn width(&self) -> u32 {
        self.base.width
    }

    /// Level 0's height in texels.
    pub fn height(&self) -> u32 {
        self.base.height
    }

    /// Levels in the full chain: down to 1x1.
    pub fn level_count(&self) -> usize {
        self.width().max(self.height()).ilog2() as usize + 1
    }

    /// Level `index` of the chain (0 is the image), below level 0 made on
    /// the first call.
    pub fn level(&self, index: usize) -> &Level {
        match index {
            0 => &self.base,
            _ => &self.below()[index - 1],
        }
    }

    fn below(&self) -> &[Level] {
        self.below.get_or_init(|| {
            let mut below: Vec<Level> = Vec::with_capacity(self.level_count() - 1);
            while below.len() + 1 < self.level_count() {
                let next = below.last().unwrap_or(&self.base).halved();
                below.push(next);
            }
            below
        })
    }

    /// The level of detail for a footprint `spread` texture-coordinate
    /// units wide: log2 of the texels it covers along the longer side, 0
    /// at least (magnified, level 0).
    pub fn lod(&self, spread: f32) -> f32 {
        (spread * self.width().max(self.height()) as f32)
            .log2()
            .max(0.0)
    }

    /// The map at texture coordinates `uv` (u along the columns, v down the
    /// rows, one repeat per unit) and level of detail `lod`: bilinear
    /// between texel centres, repeating in both directions, and linear
    /// between the two levels around `lod` (clamped to the chain), as a
    /// linear, repeating sampler's `textureSampleLevel` filters it.
    pub fn sample(&self, uv: Vec2, lod: f32) -> Vec4 {
        let last = (self.level_count() - 1) as f32;
        let d = lod.clamp(0.0, last);
        let below = d.floor();
        let fraction = d - below;
        let near = self.level(below as usize).sample(uv);
        if fraction == 0.0 {
            return near;
        }
        let far = self
            .level((below as usize + 1).min(last as usize))
            .sample(uv);
        near * (1.0 - fraction) + far * fraction
    }
}

/// The map `map` placed on a surface as `material`'s projection, scale and
/// sharpness say, at `p` with unit normal `n`, for a pixel `footprint`
/// world units wide there; as [`WGSL`]'s `vkm_projected`, in the same
/// order of operations.
fn projected(material: &[[f32; 4]], map: &Texture, p: Vec3, n: Vec3, footprint: f32) -> Vec3 {
    use crate::shader::kernel::{self as shaders, material_header as field};
    let scale = field::MAP_SCALE.get(material);
    let spread = footprint * scale;
    let lookup = |uv: Vec2, facing: f32| {
        let lod = map.lod(spread / facing.abs().max(1.0 / MAX_STRETCH));
        map.sample(uv, lod).truncate()
    };
    let q = p * scale;
    match field::MAP_PROJECTION.get(material) as u32 {
        shaders::TRACE_PROJECTION_PLANAR_XY => lookup(Vec2::new(q.x, q.y), n.z),
        shaders::TRACE_PROJECTION_PLANAR_XZ => lookup(Vec2::new(q.x, q.z), n.y),
        shaders::TRACE_PROJECTION_PLANAR_YZ => lookup(Vec2::new(q.y, q.z), n.x),
        _ => {
            let sharpness = field::MAP_SHARPNESS.get(material);
            let w = n.abs().powf(sharpness);
            let total = w.x + w.y + w.z;
            (lookup(Vec2::new(q.y, q.z), n.x) * w.x
                + lookup(Vec2::new(q.x, q.z), n.y) * w.y
                + lookup(Vec2::new(q.x, q.y), n.z) * w.z)
                / total
        }
    }
}

/// The albedo of `material` (its [`MaterialHeader`] slots) at `p` with
/// unit normal `n`, for a pixel `footprint` world units wide: its colour
/// times its albedo map's where it has one, as [`WGSL`]'s `scene_albedo`.
///
/// [`MaterialHeader`]: crate::shader::kernel::material_header
pub fn albedo(material: &[[f32; 4]], maps: &[&Texture], p: Vec3, n: Vec3, footprint: f32) -> Vec3 {
    use crate::shader::kernel::material_header as field;
    let color = field::ALBEDO.get(material);
    match field::ALBEDO_MAP.get(material) {
        0.0 => color,
        map => color * projected(material, maps[map as usize - 1], p, n, footprint),
    }
}

/// The Blinn-Phong lobe's weight of `material` at `p`: its `specular`
/// times the luma of its specular map where it has one, as [`WGSL`]'s
/// `scene_specular`.
pub fn specular(material: &[[f32; 4]], maps: &[&Texture], p: Vec3, n: Vec3, footprint: f32) -> f32 {
    use crate::shader::kernel::material_header as field;
    let weight = field::SPECULAR.get(material);
    match field::SPECULAR_MAP.get(material) {
        0.0 => weight,
        map => weight * projected(material, maps[map as usize - 1], p, n, footprint).dot(LUMA),
    }
}

/// The kernel's `scene_albedo` and `scene_specular` for a scene without
/// material maps.
pub const PLAIN_WGSL: &str =
    "fn scene_albedo(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>, footprint: f32) -> vec3<f32> {
    return material.albedo;
}

fn scene_specular(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>, footprint: f32) -> f32 {
    return material.specular;
}
";

/// The kernel's `scene_albedo` and `scene_specular` for a scene with
/// material maps: the maps are binding 7, an array of [`MAX_MAPS`] sampled
/// images indexed by constants (a material's index varies from pixel to
/// pixel, and a non-constant index into a descriptor array needs a device
/// feature), sampled through the trilinear, repeating sampler of binding 8
/// at the level [`Texture::lod`] gives. [`albedo`] and [`specular`] are
/// the same arithmetic.
pub const WGSL: &str =
    "@group(0) @binding(7) var material_maps: binding_array<texture_2d<f32>, MAX_MAPS>;
@group(0) @binding(8) var material_sampler: sampler;

// The level of detail of a footprint `spread` texture-coordinate units wide.
fn vkm_lod(spread: f32, size: vec2<u32>) -> f32 {
    return max(log2(spread * f32(max(size.x, size.y))), 0.0);
}

// Map `map` at `uv`, for a footprint `spread` wide on a plane whose normal's
// component along the view of it is `facing`.
fn vkm_material_map(map: u32, uv: vec2<f32>, spread: f32, facing: f32) -> vec3<f32> {
    let stretched = spread / max(abs(facing), 1.0 / MAX_STRETCH);
    switch map {
CASES        default: {
            return vec3<f32>(1.0);
        }
    }
}

fn vkm_projected(map: u32, material: MaterialHeader, p: vec3<f32>, n: vec3<f32>, footprint: f32) -> vec3<f32> {
    let spread = footprint * material.map_scale;
    let q = p * material.map_scale;
    switch u32(material.map_projection) {
        case PROJECTION_PLANAR_XY: {
            return vkm_material_map(map, q.xy, spread, n.z);
        }
        case PROJECTION_PLANAR_XZ: {
            return vkm_material_map(map, q.xz, spread, n.y);
        }
        case PROJECTION_PLANAR_YZ: {
            return vkm_material_map(map, q.yz, spread, n.x);
        }
        default: {
            let w = pow(abs(n), vec3<f32>(material.map_sharpness));
            let total = w.x + w.y + w.z;
            return (vkm_material_map(map, q.yz, spread, n.x) * w.x
                + vkm_material_map(map, q.xz, spread, n.y) * w.y
                + vkm_material_map(map, q.xy, spread, n.z) * w.z) / total;
        }
    }
}

fn scene_albedo(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>, footprint: f32) -> vec3<f32> {
    if (material.albedo_map == 0.0) {
        return material.albedo;
    }
    return material.albedo * vkm_projected(u32(material.albedo_map) - 1u, material, p, n, footprint);
}

fn scene_specular(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>, footprint: f32) -> f32 {
    if (material.specular_map == 0.0) {
        return material.specular;
    }
    let map = vkm_projected(u32(material.specular_map) - 1u, material, p, n, footprint);
    return material.specular * dot(map, vec3<f32>(LUMA));
}
";

/// [`WGSL`] with its constants filled in and a case for each of the
/// scene's `maps` (lavapipe runs the lookup at half the speed with a case
/// for every element of the array), or [`PLAIN_WGSL`] for none.
pub fn wgsl(maps: usize) -> String {
    if maps == 0 {
        return PLAIN_WGSL.to_owned();
    }
    let cases: String = (0..maps.min(MAX_MAPS))
        .map(|i| {
            format!(
                "        case {i}u: {{\n            let lod = vkm_lod(stretched, textureDimensions(material_maps[{i}], 0));\n            return textureSampleLevel(material_maps[{i}], material_sampler, uv, lod).xyz;\n        }}\n"
            )
        })
        .collect();
    WGSL.replace("MAX_MAPS", &MAX_MAPS.to_string())
        .replace("MAX_STRETCH", &format!("{MAX_STRETCH:?}"))
        .replace("LUMA", &format!("{:?}, {:?}, {:?}", LUMA.x, LUMA.y, LUMA.z))
        .replace("CASES", &cases)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(image: image::DynamicImage) -> Vec<u8> {
        let mut bytes = Vec::new();
        image
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .unwrap();
        bytes
    }

    #[test]
    fn eight_bit_colour_is_srgb_alpha_and_sixteen_bit_are_linear() {
        let rgba = image::RgbaImage::from_pixel(1, 1, image::Rgba([188, 0, 255, 51]));
        let map = Texture::decode(&png(rgba.into()), Encoding::Colour).unwrap();
        let [r, g, b, a] = map.level(0).texels[0];
        assert!((r - 0.5029).abs() < 5e-4, "{r}");
        assert_eq!((g, b), (0.0, 1.0));
        assert!((a - 0.2).abs() < 1e-3, "{a}");
        let grey = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(
            1,
            1,
            image::Luma([32768]),
        );
        let map = Texture::decode(&png(grey.into()), Encoding::Colour).unwrap();
        assert!((map.level(0).texels[0][0] - 0.5).abs() < 1e-3);
        assert_eq!(map.level(0).texels[0][3], 1.0);
    }

    #[test]
    fn the_lookup_is_bilinear_between_texel_centres_and_repeats() {
        // Two columns, 0 and 1, one row: centres at u = 0.25 and 0.75.
        let map = Texture::from_linear(2, 1, &[[0.0; 4], [1.0; 4]]).unwrap();
        assert_eq!(map.sample(Vec2::new(0.25, 0.5), 0.0).x, 0.0);
        assert_eq!(map.sample(Vec2::new(0.75, 0.5), 0.0).x, 1.0);
        assert_eq!(map.sample(Vec2::new(0.5, 0.5), 0.0).x, 0.5);
        // Past the last centre it blends back towards the first.
        assert_eq!(map.sample(Vec2::new(1.0, 0.5), 0.0).x, 0.5);
        assert_eq!(map.sample(Vec2::new(-0.25, 7.5), 0.0).x, 1.0);
        assert_eq!(map.sample(Vec2::new(3.25, -2.5), 0.0).x, 0.0);
    }

    #[test]
    fn values_are_half_floats_and_bad_ones_refused() {
        let map = Texture::from_linear(1, 1, &[[0.1, 1.0, 2.0, 1.0]]).unwrap();
        assert_eq!(map.level(0).texels[0][0], half::f16::from_f32(0.1).to_f32());
        assert_eq!(map.level(0).half_bytes().len(), 8);
        assert!(Texture::from_linear(1, 1, &[[-1.0, 0.0, 0.0, 1.0]]).is_err());
        assert!(Texture::from_linear(1, 1, &[[1e6, 0.0, 0.0, 1.0]]).is_err());
        let err = Texture::decode(b"nothing", Encoding::Colour).unwrap_err();
        assert!(err.to_string().contains("not an image"), "{err}");
        let wide = image::GrayImage::new(MAX_SIDE + 1, 1);
        let err = Texture::decode(&png(wide.into()), Encoding::Colour).unwrap_err();
        assert!(err.to_string().contains("8193x1"), "{err}");
    }
    #[test]
    fn data_maps_are_the_value_over_255() {
        let rgba = image::RgbaImage::from_pixel(1, 1, image::Rgba([188, 0, 255, 51]));
        let map = Texture::decode(&png(rgba.into()), Encoding::Data).unwrap();
        let [r, g, b, a] = map.level(0).texels[0];
        assert!((r - 188.0 / 255.0).abs() < 5e-4, "{r}");
        assert_eq!((g, b), (0.0, 1.0));
        assert!((a - 0.2).abs() < 1e-3, "{a}");
    }

    #[test]
    fn the_chain_halves_down_to_one_texel_averaging_even_sides() {
        // A 4x2 map: 4x2, 2x1, 1x1.
        let values = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let rgba: Vec<[f32; 4]> = values.iter().map(|&v| [v, v, v, 1.0]).collect();
        let map = Texture::from_linear(4, 2, &rgba).unwrap();
        let sizes: Vec<_> = (0..map.level_count())
            .map(|i| (map.level(i).width, map.level(i).height))
            .collect();
        assert_eq!(sizes, [(4, 2), (2, 1), (1, 1)]);
        let red =
            |level: usize| -> Vec<f32> { map.level(level).texels.iter().map(|t| t[0]).collect() };
        // Each texel the mean of the 2x2 above it.
        assert_eq!(red(1), [2.5, 4.5]);
        assert_eq!(red(2), [3.5]);
        // An odd side samples bilinearly at the centres, clamped: 3 -> 1
        // reads the middle texel.
        let row = Texture::from_linear(3, 1, &[[0.0; 4], [1.0; 4], [5.0; 4]]).unwrap();
        assert_eq!(row.level(1).texels, [[1.0; 4]]);
    }

    #[test]
    fn the_level_follows_the_footprint_and_blends_between_levels() {
        // Columns 0 and 1 of a 2x2 checker: level 0 alternates, level 1 is
        // their mean.
        let rgba = [[0.0; 4], [1.0; 4], [1.0; 4], [0.0; 4]];
        let map = Texture::from_linear(2, 2, &rgba).unwrap();
        // A footprint of one texel or less is level 0; of two texels level 1.
        assert_eq!(map.lod(0.25), 0.0);
        assert_eq!(map.lod(0.5), 0.0);
        assert_eq!(map.lod(1.0), 1.0);
        let centre = Vec2::new(0.25, 0.25);
        assert_eq!(map.sample(centre, 0.0).x, 0.0);
        assert_eq!(map.sample(centre, 1.0).x, 0.5);
        assert_eq!(map.sample(centre, 0.5).x, 0.25);
        // Past the chain's end, its last level.
        assert_eq!(map.sample(centre, 7.0).x, 0.5);
    }
}
