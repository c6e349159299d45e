//! Material maps: the images a `[materials.NAME]` table names
//! (`albedo_map`), decoded once per scene to linear RGBA and rounded to
//! the half floats the device holds them in, and the bilinear, repeating
//! lookup at level 0 that the kernel's `textureSampleLevel` makes through
//! its sampler, which the CPU reference repeats on the same halves.
//!
//! The device's image is `R16G16B16A16_SFLOAT`: linear filtering of it is
//! a format feature every Vulkan device has (32-bit floats' is optional),
//! one format takes 8-bit, 16-bit and HDR images alike, and an 8-bit
//! sRGB image decoded on the host needs no `_SRGB` format, whose decode
//! the CPU reference would have to match bit for bit.

use glam::{Vec2, Vec3, Vec4};

use crate::input::{decode_linear_image, ImageDecodeError, ReadError};

/// The widest (and tallest) material map read.
pub const MAX_SIDE: u32 = 8192;

/// The largest material map file read.
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// The most material maps a scene may name: the length of the kernel's
/// descriptor array of them (binding 7).
pub const MAX_MAPS: usize = 8;

/// The largest value a half float holds.
const HALF_MAX: f32 = 65504.0;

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

/// A decoded material map: linear RGBA, row 0 at the top, each value a
/// half float (held as the f32 it is exactly).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Texels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// RGBA texels, row by row from the top.
    pub texels: Vec<[f32; 4]>,
}

impl Texture {
    /// Decodes an image file's bytes: 8-bit colour is sRGB and decoded to
    /// linear (alpha is linear), 16-bit, Radiance HDR and EXR values are
    /// linear as they are.
    pub fn decode(bytes: &[u8]) -> Result<Self, TextureError> {
        let image = decode_linear_image(bytes, MAX_SIDE)?;
        Self::from_linear(image.width, image.height, &image.rgba)
    }

    /// A map of linear `rgba` texels, `width` to a row, rounded to half
    /// floats.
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
            width,
            height,
            texels,
        })
    }

    /// The texels as `R16G16B16A16_SFLOAT` bytes, row by row.
    pub fn half_bytes(&self) -> Vec<u8> {
        self.texels
            .iter()
            .flatten()
            .flat_map(|v| half::f16::from_f32(*v).to_le_bytes())
            .collect()
    }

    /// The map at texture coordinates `uv` (u along the columns, v down the
    /// rows, one repeat per unit): bilinear between texel centres at level
    /// 0, repeating in both directions, as a linear, repeating sampler
    /// filters it (Vulkan's arithmetic: i = floor(u w - 1/2) and its
    /// neighbour, wrapped, weighted by the fraction).
    pub fn sample(&self, uv: Vec2) -> Vec4 {
        let (w, h) = (self.width, self.height);
        // Wrapped first, then scaled, as lavapipe's sampler does.
        let s = (uv.x - uv.x.floor()) * w as f32 - 0.5;
        let t = (uv.y - uv.y.floor()) * h as f32 - 0.5;
        let (s0, t0) = (s.floor(), t.floor());
        let (fs, ft) = (s - s0, t - t0);
        let wrap = |x: f32, n: u32| (x as i64).rem_euclid(i64::from(n)) as u32;
        let (x0, x1) = (wrap(s0, w), wrap(s0 + 1.0, w));
        let (y0, y1) = (wrap(t0, h), wrap(t0 + 1.0, h));
        let at = |x: u32, y: u32| Vec4::from_array(self.texels[(y * w + x) as usize]);
        let top = at(x0, y0) * (1.0 - fs) + at(x1, y0) * fs;
        let bottom = at(x0, y1) * (1.0 - fs) + at(x1, y1) * fs;
        top * (1.0 - ft) + bottom * ft
    }
}

/// The albedo of `material` (its [`MaterialHeader`] slots) at `p` with
/// unit normal `n`: its colour times its map's where it has one, looked up
/// as [`WGSL`]'s `scene_albedo` does, in the same order of operations.
///
/// [`MaterialHeader`]: crate::shader::kernel::material_header
pub fn albedo(material: &[[f32; 4]], maps: &[&Texture], p: Vec3, n: Vec3) -> Vec3 {
    use crate::shader::kernel::{self as shaders, material_header as field};
    let color = field::ALBEDO.get(material);
    let map = field::ALBEDO_MAP.get(material);
    if map == 0.0 {
        return color;
    }
    let map = maps[map as usize - 1];
    let lookup = |uv: Vec2| map.sample(uv).truncate();
    let q = p * field::MAP_SCALE.get(material);
    let projected = match field::MAP_PROJECTION.get(material) as u32 {
        shaders::TRACE_PROJECTION_PLANAR_XY => lookup(Vec2::new(q.x, q.y)),
        shaders::TRACE_PROJECTION_PLANAR_XZ => lookup(Vec2::new(q.x, q.z)),
        shaders::TRACE_PROJECTION_PLANAR_YZ => lookup(Vec2::new(q.y, q.z)),
        _ => {
            let sharpness = field::MAP_SHARPNESS.get(material);
            let w = n.abs().powf(sharpness);
            let total = w.x + w.y + w.z;
            (lookup(Vec2::new(q.y, q.z)) * w.x
                + lookup(Vec2::new(q.x, q.z)) * w.y
                + lookup(Vec2::new(q.x, q.y)) * w.z)
                / total
        }
    };
    color * projected
}

/// The kernel's `scene_albedo` for a scene without material maps.
pub const PLAIN_WGSL: &str =
    "fn scene_albedo(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    return material.albedo;
}
";

/// The kernel's `scene_albedo` for a scene with material maps: the maps
/// are binding 7, an array of [`MAX_MAPS`] sampled images indexed by
/// constants (a material's index varies from pixel to pixel, and a
/// non-constant index into a descriptor array needs a device feature),
/// sampled at level 0 through the linear, repeating sampler of binding 8.
/// [`albedo`] is the same arithmetic.
pub const WGSL: &str =
    "@group(0) @binding(7) var material_maps: binding_array<texture_2d<f32>, MAX_MAPS>;
@group(0) @binding(8) var material_sampler: sampler;

fn vkm_material_map(map: u32, uv: vec2<f32>) -> vec3<f32> {
    switch map {
CASES        default: {
            return vec3<f32>(1.0);
        }
    }
}

fn scene_albedo(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    if (material.albedo_map == 0.0) {
        return material.albedo;
    }
    let map = u32(material.albedo_map) - 1u;
    let q = p * material.map_scale;
    var projected: vec3<f32>;
    switch u32(material.map_projection) {
        case PROJECTION_PLANAR_XY: {
            projected = vkm_material_map(map, q.xy);
        }
        case PROJECTION_PLANAR_XZ: {
            projected = vkm_material_map(map, q.xz);
        }
        case PROJECTION_PLANAR_YZ: {
            projected = vkm_material_map(map, q.yz);
        }
        default: {
            let w = pow(abs(n), vec3<f32>(material.map_sharpness));
            let total = w.x + w.y + w.z;
            projected = (vkm_material_map(map, q.yz) * w.x
                + vkm_material_map(map, q.xz) * w.y
                + vkm_material_map(map, q.xy) * w.z) / total;
        }
    }
    return material.albedo * projected;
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
                "        case {i}u: {{\n            return textureSampleLevel(material_maps[{i}], material_sampler, uv, 0.0).xyz;\n        }}\n"
            )
        })
        .collect();
    WGSL.replace("MAX_MAPS", &MAX_MAPS.to_string())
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
        let map = Texture::decode(&png(rgba.into())).unwrap();
        let [r, g, b, a] = map.texels[0];
        assert!((r - 0.5029).abs() < 5e-4, "{r}");
        assert_eq!((g, b), (0.0, 1.0));
        assert!((a - 0.2).abs() < 1e-3, "{a}");
        let grey = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(
            1,
            1,
            image::Luma([32768]),
        );
        let map = Texture::decode(&png(grey.into())).unwrap();
        assert!((map.texels[0][0] - 0.5).abs() < 1e-3);
        assert_eq!(map.texels[0][3], 1.0);
    }

    #[test]
    fn the_lookup_is_bilinear_between_texel_centres_and_repeats() {
        // Two columns, 0 and 1, one row: centres at u = 0.25 and 0.75.
        let map = Texture::from_linear(2, 1, &[[0.0; 4], [1.0; 4]]).unwrap();
        assert_eq!(map.sample(Vec2::new(0.25, 0.5)).x, 0.0);
        assert_eq!(map.sample(Vec2::new(0.75, 0.5)).x, 1.0);
        assert_eq!(map.sample(Vec2::new(0.5, 0.5)).x, 0.5);
        // Past the last centre it blends back towards the first.
        assert_eq!(map.sample(Vec2::new(1.0, 0.5)).x, 0.5);
        assert_eq!(map.sample(Vec2::new(-0.25, 7.5)).x, 1.0);
        assert_eq!(map.sample(Vec2::new(3.25, -2.5)).x, 0.0);
    }

    #[test]
    fn values_are_half_floats_and_bad_ones_refused() {
        let map = Texture::from_linear(1, 1, &[[0.1, 1.0, 2.0, 1.0]]).unwrap();
        assert_eq!(map.texels[0][0], half::f16::from_f32(0.1).to_f32());
        assert_eq!(map.half_bytes().len(), 8);
        assert!(Texture::from_linear(1, 1, &[[-1.0, 0.0, 0.0, 1.0]]).is_err());
        assert!(Texture::from_linear(1, 1, &[[1e6, 0.0, 0.0, 1.0]]).is_err());
        let err = Texture::decode(b"nothing").unwrap_err();
        assert!(err.to_string().contains("not an image"), "{err}");
        let wide = image::GrayImage::new(MAX_SIDE + 1, 1);
        let err = Texture::decode(&png(wide.into())).unwrap_err();
        assert!(err.to_string().contains("8193x1"), "{err}");
    }
}
