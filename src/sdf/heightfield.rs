//! The `heightfield` primitive: a height image decoded once per scene, the
//! bilinear surface between its texel centres, and the Lipschitz factor its
//! steepest texel step gives the field, which is not a distance.
//!
//! The kernel reads the same values from the heightfield-data image
//! (binding 5, [`DATA_WIDTH`] values to a row, every heightfield of the
//! scene one after another) with `textureLoad` and interpolates them by
//! hand with the arithmetic of [`heightfield`], so CPU and GPU fields agree
//! to float precision: a sampler's fixed-point filter weights would not.

use std::path::Path;

use glam::{Vec2, Vec3};

use super::catalogue::sd_box;
use crate::input::{decode_bounded, ImageDecodeError, ReadError};

/// Values per row of the heightfield-data image.
pub const DATA_WIDTH: usize = 4096;

/// The widest and tallest height image a scene may name.
pub const MAX_SIDE: u32 = 4096;

/// The largest height image file read.
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// Why a height image cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum HeightMapError {
    /// The file cannot be read.
    #[error("{0}")]
    Read(#[from] ReadError),
    /// The bytes are no image the decoders know.
    #[error(
        "it is not an image vkmarch can decode (PNG, JPEG, TGA, TIFF, Radiance HDR or EXR): {0}"
    )]
    Decode(String),
    #[error("it is {width}x{height}; a height image is at most {MAX_SIDE}x{MAX_SIDE}")]
    /// The image is wider or taller than [`MAX_SIDE`].
    TooLarge {
        /// Its width in texels.
        width: u32,
        /// Its height in texels.
        height: u32,
    },
    #[error("it holds a value that is negative or not finite ({value}) at column {column}, row {row}; heights are values of at least 0")]
    /// A value is negative, infinite or NaN.
    BadValue {
        /// The value.
        value: f32,
        /// Its column, from the left.
        column: u32,
        /// Its row, from the top.
        row: u32,
    },
}

/// A decoded height image: one value per texel, row by row from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightMap {
    /// Texels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Raw samples over 255 or 65535 (floats as they are); RGB by luminance.
    pub values: Vec<f32>,
    /// The largest value.
    pub max_value: f32,
    /// The largest |difference| between neighbours along a row, and along
    /// a column.
    pub step_x: f32,
    /// See `step_x`.
    pub step_z: f32,
}

impl From<ImageDecodeError> for HeightMapError {
    fn from(error: ImageDecodeError) -> Self {
        match error {
            ImageDecodeError::Decode(message) => Self::Decode(message),
            ImageDecodeError::TooLarge { width, height } => Self::TooLarge { width, height },
        }
    }
}

/// Rec. 709 luminance of raw (undecoded) channel values.
fn luminance(r: f32, g: f32, b: f32) -> f32 {
    (0.2126 * f64::from(r) + 0.7152 * f64::from(g) + 0.0722 * f64::from(b)) as f32
}

impl HeightMap {
    /// Reads and decodes the image at `path`.
    pub fn load(path: &Path) -> Result<Self, HeightMapError> {
        Self::decode(&crate::input::read_bounded(path, MAX_FILE_BYTES)?)
    }

    /// Decodes an image file's bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, HeightMapError> {
        let image = decode_bounded(bytes, MAX_SIDE)?;
        let (width, height) = (image.width(), image.height());
        let values: Vec<f32> = match image {
            image::DynamicImage::ImageLuma8(grey) => {
                grey.pixels().map(|p| f32::from(p.0[0]) / 255.0).collect()
            }
            image::DynamicImage::ImageLumaA8(grey) => {
                grey.pixels().map(|p| f32::from(p.0[0]) / 255.0).collect()
            }
            image::DynamicImage::ImageLuma16(grey) => {
                grey.pixels().map(|p| f32::from(p.0[0]) / 65535.0).collect()
            }
            image::DynamicImage::ImageLumaA16(grey) => {
                grey.pixels().map(|p| f32::from(p.0[0]) / 65535.0).collect()
            }
            image::DynamicImage::ImageRgb8(_) | image::DynamicImage::ImageRgba8(_) => image
                .to_rgb8()
                .pixels()
                .map(|p| {
                    let [r, g, b] = p.0.map(|c| f32::from(c) / 255.0);
                    luminance(r, g, b)
                })
                .collect(),
            image::DynamicImage::ImageRgb16(_) | image::DynamicImage::ImageRgba16(_) => image
                .to_rgb16()
                .pixels()
                .map(|p| {
                    let [r, g, b] = p.0.map(|c| f32::from(c) / 65535.0);
                    luminance(r, g, b)
                })
                .collect(),
            // Floats (Radiance HDR, EXR) are heights as they are.
            other => other
                .to_rgb32f()
                .pixels()
                .map(|p| luminance(p.0[0], p.0[1], p.0[2]))
                .collect(),
        };
        Self::from_values(width, height, values)
    }

    /// A map of `values`, `width` to a row.
    pub fn from_values(width: u32, height: u32, values: Vec<f32>) -> Result<Self, HeightMapError> {
        assert_eq!(values.len(), width as usize * height as usize);
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(HeightMapError::TooLarge { width, height });
        }
        if let Some(i) = values.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(HeightMapError::BadValue {
                value: values[i],
                column: i as u32 % width,
                row: i as u32 / width,
            });
        }
        let at = |x: u32, y: u32| values[(y * width + x) as usize];
        let (mut step_x, mut step_z) = (0.0f32, 0.0f32);
        for y in 0..height {
            for x in 0..width {
                if x + 1 < width {
                    step_x = step_x.max((at(x + 1, y) - at(x, y)).abs());
                }
                if y + 1 < height {
                    step_z = step_z.max((at(x, y + 1) - at(x, y)).abs());
                }
            }
        }
        let max_value = values.iter().copied().fold(0.0, f32::max);
        Ok(Self {
            width,
            height,
            values,
            max_value,
            step_x,
            step_z,
        })
    }

    /// The Lipschitz factor of the field of this map at `size`.
    ///
    /// The field is max(q.y - size.y v(q.xz), box) with v bilinear between
    /// texel centres size.x / width apart along x. Within a cell
    /// dv/ds = (1 - t)(b - a) + t(d - c) in texel units, at most `step_x`
    /// in magnitude (and 0 where the edge is clamped), so
    /// |dh/dx| <= gx = size.y step_x width / size.x, likewise gz, and the
    /// gradient (-dh/dx, 1, -dh/dz) is at most sqrt(1 + gx^2 + gz^2) long.
    /// The box is an exact distance (factor 1) and a max keeps the larger
    /// factor. Computed in f64 and rounded up.
    pub fn lipschitz(&self, size: Vec3) -> f32 {
        let gx =
            f64::from(size.y) * f64::from(self.step_x) * f64::from(self.width) / f64::from(size.x);
        let gz =
            f64::from(size.y) * f64::from(self.step_z) * f64::from(self.height) / f64::from(size.z);
        let exact = (1.0 + gx * gx + gz * gz).sqrt();
        let mut factor = exact as f32;
        if f64::from(factor) < exact {
            factor = factor.next_up();
        }
        factor
    }
}

/// Where a heightfield's values lie in the heightfield-data image, and the
/// largest of them: what the generated code passes as constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct HeightfieldRef {
    /// Index of its first value.
    pub first: u32,
    /// The map's width.
    pub width: u32,
    /// The map's height.
    pub height: u32,
    /// The bits of the map's largest value.
    pub max_value_bits: u32,
}

impl HeightfieldRef {
    /// The map's largest value.
    pub fn max_value(&self) -> f32 {
        f32::from_bits(self.max_value_bits)
    }
}

/// The heightfield's field at `q`, relative to the centre of its base:
/// below the bilinear surface of values `heights[map.first..]` scaled by
/// `size.y`, within its footprint `size.x` by `size.z`, above its base.
/// The WGSL of [`WGSL`] is the same arithmetic.
pub fn heightfield(q: Vec3, size: Vec3, map: &HeightfieldRef, heights: &[f32]) -> f32 {
    let (w, h) = (map.width, map.height);
    let dims = Vec2::new(w as f32, h as f32);
    let uv = Vec2::new(q.x / size.x, q.z / size.z);
    let st = ((uv + 0.5) * dims - 0.5).max(Vec2::ZERO).min(dims - 1.0);
    let cell = st.floor();
    let f = st - cell;
    let x0 = (cell.x as u32).min(w - 1);
    let y0 = (cell.y as u32).min(h - 1);
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    let at = |x: u32, y: u32| heights[(map.first + y * w + x) as usize];
    let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * f.x;
    let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * f.x;
    let value = top + (bottom - top) * f.y;
    let surface = q.y - size.y * value;
    let half = Vec3::new(0.5 * size.x, 0.5 * size.y * map.max_value(), 0.5 * size.z);
    surface.max(sd_box(q - Vec3::new(0.0, half.y, 0.0), half))
}

/// The kernel's heightfield functions, declared when a scene has one.
pub const WGSL: &str = "@group(0) @binding(5) var heightfield_data: texture_2d<f32>;

fn vkm_height_at(i: u32) -> f32 {
    return textureLoad(heightfield_data, vec2<u32>(i % DATA_WIDTHu, i / DATA_WIDTHu), 0).x;
}

fn vkm_heightfield(q: vec3<f32>, size: vec3<f32>, first: u32, w: u32, h: u32, max_value: f32) -> f32 {
    let dims = vec2<f32>(f32(w), f32(h));
    let uv = vec2<f32>(q.x / size.x, q.z / size.z);
    let st = min(max((uv + 0.5) * dims - 0.5, vec2<f32>(0.0)), dims - 1.0);
    let cell = floor(st);
    let f = st - cell;
    let x0 = min(u32(cell.x), w - 1u);
    let y0 = min(u32(cell.y), h - 1u);
    let x1 = min(x0 + 1u, w - 1u);
    let y1 = min(y0 + 1u, h - 1u);
    let a = vkm_height_at(first + y0 * w + x0);
    let b = vkm_height_at(first + y0 * w + x1);
    let c = vkm_height_at(first + y1 * w + x0);
    let d = vkm_height_at(first + y1 * w + x1);
    let top = a + (b - a) * f.x;
    let bottom = c + (d - c) * f.x;
    let value = top + (bottom - top) * f.y;
    let surface = q.y - size.y * value;
    let half = vec3<f32>(0.5 * size.x, 0.5 * size.y * max_value, 0.5 * size.z);
    return max(surface, sd_box(q - vec3<f32>(0.0, half.y, 0.0), half));
}
";

/// [`WGSL`] with its constants filled in.
pub fn wgsl() -> String {
    WGSL.replace("DATA_WIDTH", &DATA_WIDTH.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn map(width: u32, height: u32, values: &[f32]) -> (HeightMap, HeightfieldRef) {
        let m = HeightMap::from_values(width, height, values.to_vec()).unwrap();
        let r = HeightfieldRef {
            first: 0,
            width,
            height,
            max_value_bits: m.max_value.to_bits(),
        };
        (m, r)
    }

    #[test]
    fn the_surface_is_bilinear_between_texel_centres_and_clamped_at_the_edges() {
        // 2x2 texels over a 4x4 footprint: centres at x, z = -1 and +1.
        let (m, r) = map(2, 2, &[0.0, 1.0, 0.5, 0.25]);
        let size = Vec3::new(4.0, 2.0, 4.0);
        // On the surface the field is 0, and 0.01 above it 0.01.
        let on_surface = |x: f32, z: f32, height: f32| {
            let at = |y: f32| heightfield(Vec3::new(x, y, z), size, &r, &m.values);
            at(height).abs() < 1e-6 && (at(height + 0.01) - 0.01).abs() < 1e-5
        };
        // At texel centres, the values times size.y.
        assert!(on_surface(-1.0, -1.0, 0.0));
        assert!(on_surface(1.0, -1.0, 2.0));
        assert!(on_surface(-1.0, 1.0, 1.0));
        assert!(on_surface(1.0, 1.0, 0.5));
        // Midway: the mean of the four.
        assert!(on_surface(0.0, 0.0, 2.0 * 0.4375));
        // Past the last centre the edge value holds.
        assert!(on_surface(1.9, -1.9, 2.0));
    }

    #[test]
    fn row_0_is_towards_minus_z_and_column_0_towards_minus_x() {
        let (m, r) = map(2, 1, &[1.0, 0.0]);
        let size = Vec3::new(2.0, 1.0, 2.0);
        // Just under the surface at the -x texel is inside; at +x outside.
        assert!(heightfield(Vec3::new(-0.5, 0.9, 0.0), size, &r, &m.values) < 0.0);
        assert!(heightfield(Vec3::new(0.5, 0.9, 0.0), size, &r, &m.values) > 0.0);
        let (m, r) = map(1, 2, &[1.0, 0.0]);
        assert!(heightfield(Vec3::new(0.0, 0.9, -0.5), size, &r, &m.values) < 0.0);
        assert!(heightfield(Vec3::new(0.0, 0.9, 0.5), size, &r, &m.values) > 0.0);
    }

    #[test]
    fn the_lipschitz_factor_bounds_every_finite_difference() {
        let values: Vec<f32> = (0..64)
            .map(|i| ((i * 37 % 17) as f32 / 16.0).powi(2))
            .collect();
        let (m, r) = map(8, 8, &values);
        let size = Vec3::new(3.0, 1.5, 2.0);
        let factor = m.lipschitz(size);
        assert!(factor > 1.0);
        let mut steepest = 0.0f32;
        for i in 0..4000 {
            let t = i as f32 * 0.618;
            let p = Vec3::new(
                (t.sin() * 1.8).clamp(-1.6, 1.6),
                (t * 1.3).cos() * 1.2 + 0.5,
                ((t * 0.7).sin() * 1.2).clamp(-1.1, 1.1),
            );
            let dir = Vec3::new((t * 2.1).cos(), (t * 0.3).sin(), (t * 1.7).sin()).normalize();
            let e = 1e-3;
            let a = heightfield(p, size, &r, &m.values);
            let b = heightfield(p + dir * e, size, &r, &m.values);
            steepest = steepest.max((b - a).abs() / e);
        }
        assert!(steepest <= factor * 1.01, "{steepest} > {factor}");
        // The bound is not loose by much for such a rough map.
        assert!(steepest > 0.5 * factor, "{steepest} vs {factor}");
    }

    #[test]
    fn grey_16_bit_values_are_raw_over_65535_and_rgb_is_luminance() {
        let mut grey = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(2, 1);
        grey.put_pixel(0, 0, image::Luma([65535]));
        grey.put_pixel(1, 0, image::Luma([13107]));
        let mut bytes = Vec::new();
        grey.write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png)
            .unwrap();
        let m = HeightMap::decode(&bytes).unwrap();
        assert_eq!(m.values, vec![1.0, 0.2]);
        let rgb = image::RgbImage::from_pixel(1, 1, image::Rgb([255, 0, 0]));
        let mut bytes = Vec::new();
        rgb.write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png)
            .unwrap();
        assert!((HeightMap::decode(&bytes).unwrap().values[0] - 0.2126).abs() < 1e-6);
    }

    #[test]
    fn bad_images_are_refused_with_reasons() {
        let err = HeightMap::decode(b"not an image").unwrap_err();
        assert!(err.to_string().contains("not an image"), "{err}");
        let err = HeightMap::from_values(1, 1, vec![f32::NAN]).unwrap_err();
        assert!(err.to_string().contains("not finite"), "{err}");
        let grey = image::GrayImage::new(MAX_SIDE + 1, 1);
        let mut bytes = Vec::new();
        grey.write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png)
            .unwrap();
        let err = HeightMap::decode(&bytes).unwrap_err();
        assert!(err.to_string().contains("4097x1"), "{err}");
    }
}
