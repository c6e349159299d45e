//! Reading the files a user names (scenes, WGSL, manifests) with a bound on
//! their size, so that a device file such as /dev/zero or a runaway
//! generated file is refused at once instead of filling memory or never
//! ending.

use std::io::Read as _;
use std::path::Path;

/// Why a file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Opening or reading failed, or the text is not UTF-8.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The file holds more than `limit` bytes.
    #[error("is larger than {limit} bytes, the most vkmarch reads from such a file")]
    TooLarge {
        /// The most bytes read, as given.
        limit: u64,
    },
}

/// The bytes of the file at `path`, if it holds at most `limit` of them.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    let file = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge { limit });
    }
    Ok(bytes)
}

/// As `read_bounded`, as UTF-8 text.
pub fn read_bounded_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    String::from_utf8(read_bounded(path, limit)?).map_err(|_| {
        ReadError::Io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "stream did not contain valid UTF-8",
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_file_is_refused_at_the_limit() {
        let err = read_bounded(Path::new("/dev/zero"), 1 << 16).unwrap_err();
        assert!(matches!(err, ReadError::TooLarge { limit } if limit == 1 << 16));
    }

    #[test]
    fn a_small_file_is_read_whole() {
        let path = std::env::temp_dir().join(format!("vkmarch-input-{}", std::process::id()));
        std::fs::write(&path, b"abc").unwrap();
        assert_eq!(read_bounded(&path, 3).unwrap(), b"abc");
        assert!(read_bounded(&path, 2).is_err());
        std::fs::remove_file(&path).unwrap();
    }
}

/// Why an image file's bytes gave no image.
#[derive(Debug)]
pub enum ImageDecodeError {
    /// No decoder knows the bytes, or they are damaged: the decoder's words.
    Decode(String),
    /// The image is wider or taller than the caller's limit.
    TooLarge {
        /// Its width in texels.
        width: u32,
        /// Its height in texels.
        height: u32,
    },
}

/// An image decoded to linear RGBA, row 0 at the top.
pub struct LinearImage {
    /// Texels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` texels.
    pub rgba: Vec<[f32; 4]>,
}

/// sRGB's decoding of an 8-bit value.
fn srgb_to_linear(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// What an image's 8-bit values stand for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// Colour: sRGB-encoded, decoded to linear (alpha is linear).
    Colour,
    /// Data (a specular weight, a height): the value over 255, with no
    /// colour decoding.
    Data,
}

/// Decodes an image file's bytes (PNG, JPEG, TGA, TIFF, Radiance HDR or
/// EXR) as they are, refusing one wider or taller than `max_side` from its
/// header, before its texels are decoded.
pub fn decode_bounded(
    bytes: &[u8],
    max_side: u32,
) -> Result<image::DynamicImage, ImageDecodeError> {
    let decode_error = |err: image::ImageError| ImageDecodeError::Decode(err.to_string());
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|err| ImageDecodeError::Decode(err.to_string()))
    };
    let (width, height) = reader()?.into_dimensions().map_err(decode_error)?;
    if width > max_side || height > max_side {
        return Err(ImageDecodeError::TooLarge { width, height });
    }
    reader()?.decode().map_err(decode_error)
}

/// Decodes an image file's bytes as [`decode_bounded`] does, to linear
/// RGBA: 8-bit values as `encoding` says; 16-bit, HDR and EXR values are
/// linear as they are.
pub fn decode_linear_image(
    bytes: &[u8],
    max_side: u32,
    encoding: Encoding,
) -> Result<LinearImage, ImageDecodeError> {
    let image = decode_bounded(bytes, max_side)?;
    let (width, height) = (image.width(), image.height());
    let rgba = match &image {
        image::DynamicImage::ImageLuma8(_)
        | image::DynamicImage::ImageLumaA8(_)
        | image::DynamicImage::ImageRgb8(_)
        | image::DynamicImage::ImageRgba8(_) => image
            .to_rgba8()
            .pixels()
            .map(|p| {
                let [r, g, b, a] = p.0;
                if encoding == Encoding::Data {
                    return p.0.map(|v| f32::from(v) / 255.0);
                }
                [
                    srgb_to_linear(r),
                    srgb_to_linear(g),
                    srgb_to_linear(b),
                    f32::from(a) / 255.0,
                ]
            })
            .collect(),
        _ => image.to_rgba32f().pixels().map(|p| p.0).collect(),
    };
    Ok(LinearImage {
        width,
        height,
        rgba,
    })
}
