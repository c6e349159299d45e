//! Image comparison: how far one render's beauty is from another's, as PSNR,
//! for tests and benchmarks that trade tracer accuracy for steps.

use crate::film::{Aov, Frame};

/// Why two frames cannot be compared.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CompareError {
    #[error("the {0} frame has no beauty AOV")]
    NoBeauty(&'static str),
    #[error("the frames differ in size: {0}x{1} against {2}x{3}")]
    SizeDiffers(u32, u32, u32, u32),
}

/// The peak signal-to-noise ratio of `b`'s beauty against `a`'s, in dB:
/// `10 log10(1 / MSE)`, the mean squared error taken over R, G and B of
/// every pixel, with a peak of 1.0 (linear values, unclamped; alpha left
/// out). Identical beauties give infinity.
pub fn beauty_psnr(a: &Frame, b: &Frame) -> Result<f64, CompareError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(CompareError::SizeDiffers(
            a.width, a.height, b.width, b.height,
        ));
    }
    let (a, b) = (rgb(a, "first")?, rgb(b, "second")?);
    let mut squared = 0.0f64;
    let mut count = 0usize;
    for (x, y) in a.iter().zip(b) {
        squared += x
            .iter()
            .zip(y)
            .map(|(p, q)| (f64::from(*p) - f64::from(*q)).powi(2))
            .sum::<f64>();
        count += x.len();
    }
    let mse = squared / count.max(1) as f64;
    Ok(10.0 * (1.0 / mse).log10())
}

fn rgb<'a>(frame: &'a Frame, which: &'static str) -> Result<&'a [Vec<f32>], CompareError> {
    frame
        .layer(Aov::Beauty)
        .map(|layer| &layer.channels[..3])
        .ok_or(CompareError::NoBeauty(which))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::AovSet;

    fn grey(width: u32, height: u32, value: f32) -> Frame {
        let mut frame = Frame::zeroed(width, height, &AovSet::new([Aov::Beauty]));
        for channel in &mut frame.layer_mut(Aov::Beauty).unwrap().channels[..3] {
            channel.fill(value);
        }
        frame
    }

    #[test]
    fn psnr_of_a_known_error() {
        let a = grey(4, 2, 0.5);
        assert_eq!(beauty_psnr(&a, &a), Ok(f64::INFINITY));
        // Every sample 0.1 off: MSE 0.01, 20 dB.
        let psnr = beauty_psnr(&a, &grey(4, 2, 0.6)).unwrap();
        assert!((psnr - 20.0).abs() < 1e-5, "{psnr}");
        // One sample of 24 off by 1: MSE 1/24.
        let mut b = a.clone();
        b.layer_mut(Aov::Beauty).unwrap().channels[1][5] = 1.5;
        // Alpha does not count.
        b.layer_mut(Aov::Beauty).unwrap().channels[3][0] = 1.0;
        let psnr = beauty_psnr(&a, &b).unwrap();
        assert!((psnr - 10.0 * 24f64.log10()).abs() < 1e-9, "{psnr}");
    }

    #[test]
    fn frames_that_cannot_be_compared() {
        assert_eq!(
            beauty_psnr(&grey(4, 2, 0.5), &grey(2, 4, 0.5)),
            Err(CompareError::SizeDiffers(4, 2, 2, 4))
        );
        let steps = Frame::zeroed(4, 2, &AovSet::new([Aov::Steps]));
        assert_eq!(
            beauty_psnr(&grey(4, 2, 0.5), &steps),
            Err(CompareError::NoBeauty("second"))
        );
    }
}
