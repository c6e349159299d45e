//! The environment: an equirectangular image behind the misses whose
//! irradiance lights the `lit` model in place of the ambient term. It is
//! decoded once per scene, its 9-coefficient spherical-harmonic projection
//! computed then, and the kernel reads its texels from the environment
//! image (binding 6) with `textureLoad` and the bilinear arithmetic of
//! [`Environment::radiance`], so CPU and GPU misses agree to float
//! precision.

use std::f32::consts::PI;

use glam::Vec3;

use crate::input::{decode_linear_image, Encoding, ImageDecodeError, ReadError};

/// The widest (and tallest) environment image read.
pub const MAX_SIDE: u32 = 8192;

/// The largest environment image file read.
pub const MAX_FILE_BYTES: u64 = 512 << 20;

/// Why an environment image cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum EnvironmentError {
    /// The file cannot be read.
    #[error("{0}")]
    Read(#[from] ReadError),
    /// The bytes are no image the decoders know.
    #[error(
        "it is not an image vkmarch can decode (PNG, JPEG, TGA, TIFF, Radiance HDR or EXR): {0}"
    )]
    Decode(String),
    /// The image is wider or taller than [`MAX_SIDE`].
    #[error("it is {width}x{height}; an environment is at most {MAX_SIDE}x{MAX_SIDE}")]
    TooLarge {
        /// Its width in texels.
        width: u32,
        /// Its height in texels.
        height: u32,
    },
    /// A texel is negative, infinite or NaN.
    #[error("it holds a value that is negative or not finite at column {column}, row {row}")]
    BadValue {
        /// Its column, from the left.
        column: u32,
        /// Its row, from the top.
        row: u32,
    },
}

impl From<ImageDecodeError> for EnvironmentError {
    fn from(error: ImageDecodeError) -> Self {
        match error {
            ImageDecodeError::Decode(message) => Self::Decode(message),
            ImageDecodeError::TooLarge { width, height } => Self::TooLarge { width, height },
        }
    }
}

/// A decoded environment: linear RGB radiance, row 0 straight up.
#[derive(Debug, Clone, PartialEq)]
pub struct Environment {
    /// Texels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// RGBA texels (A is 1), row by row from the top, as the kernel's image
    /// holds them.
    pub texels: Vec<[f32; 4]>,
    /// The irradiance over pi (the term that scales albedo) as 9 real
    /// spherical-harmonic coefficients, bands 0 to 2, by [`sh_basis`]'s order.
    pub irradiance_sh: [Vec3; 9],
}

/// The real spherical harmonics of bands 0 to 2 at the unit vector `d`.
pub fn sh_basis(d: Vec3) -> [f32; 9] {
    [
        0.282_095,
        0.488_603 * d.y,
        0.488_603 * d.z,
        0.488_603 * d.x,
        1.092_548 * d.x * d.y,
        1.092_548 * d.y * d.z,
        0.315_392 * (3.0 * d.z * d.z - 1.0),
        1.092_548 * d.x * d.z,
        0.546_274 * (d.x * d.x - d.y * d.y),
    ]
}

/// The direction the texel-space point (s, t) of a `width` x `height`
/// equirectangular image looks along (the inverse of the mapping).
fn direction_at(s: f32, t: f32, width: u32, height: u32) -> Vec3 {
    let u = s / width as f32;
    let v = t / height as f32;
    let phi = (u - 0.5) * 2.0 * PI;
    let theta = v * PI;
    // u = 0.5 + atan2(d.x, -d.z) / 2 pi, v = acos(d.y) / pi.
    Vec3::new(
        theta.sin() * phi.sin(),
        theta.cos(),
        -theta.sin() * phi.cos(),
    )
}

impl Environment {
    /// Decodes an image file's bytes: 8-bit images are sRGB and decoded to
    /// linear; 16-bit, Radiance HDR and EXR values are linear as they are.
    pub fn decode(bytes: &[u8]) -> Result<Self, EnvironmentError> {
        let image = decode_linear_image(bytes, MAX_SIDE, Encoding::Colour)?;
        let rgb: Vec<[f32; 3]> = image.rgba.iter().map(|&[r, g, b, _]| [r, g, b]).collect();
        Self::from_rgb(image.width, image.height, &rgb)
    }

    /// An environment of linear `rgb` texels, `width` to a row.
    pub fn from_rgb(width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<Self, EnvironmentError> {
        assert_eq!(rgb.len(), width as usize * height as usize);
        if let Some(i) = rgb
            .iter()
            .position(|c| !c.iter().all(|v| v.is_finite() && *v >= 0.0))
        {
            return Err(EnvironmentError::BadValue {
                column: i as u32 % width,
                row: i as u32 / width,
            });
        }
        // Radiance projected on the basis, each texel weighted by its solid
        // angle (2 pi / width)(pi / height) sin(theta), in f64.
        let mut projected = [[0.0f64; 3]; 9];
        for row in 0..height {
            for column in 0..width {
                let d = direction_at(column as f32 + 0.5, row as f32 + 0.5, width, height);
                let theta = (row as f64 + 0.5) / f64::from(height) * std::f64::consts::PI;
                let weight = 2.0 * std::f64::consts::PI / f64::from(width)
                    * (std::f64::consts::PI / f64::from(height))
                    * theta.sin();
                let c = rgb[(row * width + column) as usize];
                for (k, y) in sh_basis(d).iter().enumerate() {
                    for channel in 0..3 {
                        projected[k][channel] += f64::from(c[channel]) * f64::from(*y) * weight;
                    }
                }
            }
        }
        // Irradiance E = sum A_l L_lm Y_lm with A = (pi, 2 pi / 3, pi / 4)
        // (Ramamoorthi and Hanrahan); over pi, so a uniform environment of
        // radiance L scales albedo by L.
        let band = [
            1.0,
            2.0 / 3.0,
            2.0 / 3.0,
            2.0 / 3.0,
            0.25,
            0.25,
            0.25,
            0.25,
            0.25,
        ];
        let irradiance_sh = std::array::from_fn(|k| {
            let [r, g, b] = projected[k].map(|v| (v * band[k]) as f32);
            Vec3::new(r, g, b)
        });
        Ok(Self {
            width,
            height,
            texels: rgb.iter().map(|[r, g, b]| [*r, *g, *b, 1.0]).collect(),
            irradiance_sh,
        })
    }

    /// The radiance seen along the unit direction `d` of the environment's
    /// own frame: the equirectangular lookup, bilinear between texel
    /// centres, wrapping in u and clamped in v. The kernel's
    /// `environment_at` is the same arithmetic.
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        let (w, h) = (self.width, self.height);
        let u = 0.5 + d.x.atan2(-d.z) / (2.0 * PI);
        let v = d.y.clamp(-1.0, 1.0).acos() / PI;
        let s = u * w as f32 - 0.5;
        let t = (v * h as f32 - 0.5).max(0.0).min(h as f32 - 1.0);
        let (s0, t0) = (s.floor(), t.floor());
        let (fs, ft) = (s - s0, t - t0);
        let wrap = |x: f32| (x as i32).rem_euclid(w as i32) as u32;
        let x0 = wrap(s0);
        let x1 = wrap(s0 + 1.0);
        let y0 = (t0 as u32).min(h - 1);
        let y1 = (y0 + 1).min(h - 1);
        let at = |x: u32, y: u32| {
            let [r, g, b, _] = self.texels[(y * w + x) as usize];
            Vec3::new(r, g, b)
        };
        let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fs;
        let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fs;
        top + (bottom - top) * ft
    }

    /// The irradiance over pi at the unit normal `n` of the environment's
    /// own frame. The kernel's `environment_irradiance` is the same sum.
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        irradiance(&self.irradiance_sh, n)
    }
}

/// The sum of `sh` on [`sh_basis`] at `n`, clamped at 0.
pub fn irradiance(sh: &[Vec3; 9], n: Vec3) -> Vec3 {
    let y = sh_basis(n);
    let mut e = Vec3::ZERO;
    for k in 0..9 {
        e += sh[k] * y[k];
    }
    e.max(Vec3::ZERO)
}

/// `d` turned by the rotation's inverse (sine, cosine) about +y: the
/// direction of the environment's own frame that world direction `d`
/// looks along when the environment is turned by that angle.
pub fn unrotate(d: Vec3, sin: f32, cos: f32) -> Vec3 {
    Vec3::new(cos * d.x - sin * d.z, d.y, sin * d.x + cos * d.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mapping_puts_row_0_up_and_the_centre_column_towards_minus_z() {
        // 4x2: the top row red, the bottom blue; column 2's left edge is u = 0.5.
        let mut rgb = vec![[1.0, 0.0, 0.0]; 4];
        rgb.extend(vec![[0.0, 0.0, 1.0]; 4]);
        let env = Environment::from_rgb(4, 2, &rgb).unwrap();
        assert_eq!(env.radiance(Vec3::Y), Vec3::X);
        assert_eq!(env.radiance(-Vec3::Y), Vec3::Z);
        // One texel green in the middle row of a 3x3 map: the centre column
        // (u = 0.5) at the horizon is -z.
        let mut rgb = vec![[0.0; 3]; 9];
        rgb[4] = [0.0, 1.0, 0.0];
        let env = Environment::from_rgb(3, 3, &rgb).unwrap();
        assert!((env.radiance(-Vec3::Z) - Vec3::Y).length() < 1e-6);
        assert!(env.radiance(Vec3::Z).length() < 1e-6);
        // +x is u = 0.75.
        assert!((0.5 + 1f32.atan2(0.0) / (2.0 * PI) - 0.75).abs() < 1e-6);
    }

    #[test]
    fn u_wraps_and_v_clamps() {
        let rgb = [
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
        ];
        let env = Environment::from_rgb(4, 1, &rgb).unwrap();
        // At u = 0 (looking along +z, the seam), halfway between the first
        // and last columns' centres.
        assert!((env.radiance(Vec3::Z).x - 2.0).abs() < 1e-5);
    }

    #[test]
    fn a_uniform_environment_scales_albedo_by_its_radiance() {
        let env = Environment::from_rgb(64, 32, &vec![[0.5, 1.0, 2.0]; 64 * 32]).unwrap();
        for n in [
            Vec3::Y,
            -Vec3::Y,
            Vec3::X,
            Vec3::new(0.3, -0.5, 0.8).normalize(),
        ] {
            let e = env.irradiance(n);
            assert!(
                (e - Vec3::new(0.5, 1.0, 2.0)).abs().max_element() < 2e-3,
                "{e}"
            );
        }
    }

    #[test]
    fn a_sky_over_black_ground_gives_the_lambertian_irradiance() {
        // Radiance 1 above the horizon: E(n)/pi = (1 + n.y) / 2 exactly; the
        // band-limited SH reaches it within a few percent.
        let (w, h) = (128, 64);
        let rgb: Vec<[f32; 3]> = (0..w * h)
            .map(|i| if i / w < h / 2 { [1.0; 3] } else { [0.0; 3] })
            .collect();
        let env = Environment::from_rgb(w, h, &rgb).unwrap();
        for (n, expected) in [(Vec3::Y, 1.0), (-Vec3::Y, 0.0), (Vec3::X, 0.5)] {
            let e = env.irradiance(n).x;
            assert!((e - expected).abs() < 0.07, "{n}: {e} vs {expected}");
        }
    }

    #[test]
    fn eight_bit_images_are_srgb_and_bad_ones_refused() {
        let rgb = image::RgbImage::from_pixel(1, 1, image::Rgb([188, 0, 255]));
        let mut bytes = Vec::new();
        rgb.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .unwrap();
        let env = Environment::decode(&bytes).unwrap();
        let [r, g, b, a] = env.texels[0];
        assert!(
            (r - 0.5029).abs() < 1e-3 && g == 0.0 && b == 1.0 && a == 1.0,
            "{r}"
        );
        let err = Environment::decode(b"nothing").unwrap_err();
        assert!(err.to_string().contains("not an image"), "{err}");
        assert!(Environment::from_rgb(1, 1, &[[f32::INFINITY, 0.0, 0.0]]).is_err());
    }
}
