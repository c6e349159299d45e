//! The false-colour map for step counts: Google's Turbo, through its published
//! polynomial fit (Mikhailov 2019, "Turbo, An Improved Rainbow Colormap").
//! Fixed, so heatmaps from different renders compare by eye.

const RED4: [f64; 4] = [0.135_721_38, 4.615_392_6, -42.660_322_58, 132.131_082_34];
const GREEN4: [f64; 4] = [0.091_402_61, 2.194_188_39, 4.842_966_58, -14.185_033_33];
const BLUE4: [f64; 4] = [0.106_673_3, 12.641_946_08, -60.582_048_36, 110.362_767_71];
const RED2: [f64; 2] = [-152.942_393_96, 59.286_379_43];
const GREEN2: [f64; 2] = [4.277_298_57, 2.829_566_04];
const BLUE2: [f64; 2] = [-89.903_109_12, 27.348_249_73];

/// Turbo at `x` in [0, 1] (clamped), as linear-looking display RGB in [0, 1].
pub fn turbo(x: f32) -> [f32; 3] {
    let x = if x.is_nan() {
        0.0
    } else {
        f64::from(x.clamp(0.0, 1.0))
    };
    let v4 = [1.0, x, x * x, x * x * x];
    let v2 = [v4[2] * v4[2], v4[3] * v4[2]];
    let channel = |c4: [f64; 4], c2: [f64; 2]| {
        let value: f64 = v4.iter().zip(c4).map(|(a, b)| a * b).sum::<f64>()
            + v2.iter().zip(c2).map(|(a, b)| a * b).sum::<f64>();
        value.clamp(0.0, 1.0) as f32
    };
    [
        channel(RED4, RED2),
        channel(GREEN4, GREEN2),
        channel(BLUE4, BLUE2),
    ]
}

/// Turbo as 8-bit RGB.
pub fn turbo_rgb8(x: f32) -> [u8; 3] {
    turbo(x).map(|c| (c * 255.0).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_are_dark_blue_and_dark_red() {
        assert_eq!(turbo_rgb8(0.0), [35, 23, 27]);
        assert_eq!(turbo_rgb8(1.0), [144, 13, 0]);
        let mid = turbo(0.5);
        assert!(mid[1] > 0.9 && mid[0] < 0.7, "{mid:?}");
    }
}
