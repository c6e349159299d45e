//! `--contact-sheet`: every AOV of a frame side by side in one labelled PNG,
//! for a quick look without an EXR viewer. Scalar AOVs are Turbo heatmaps
//! over their finite range, with a legend bar and the range written under
//! them.

use super::canvas::{Canvas, LEGEND};
use super::png_file::{
    beauty_colours, encode_rgb8, finite_range, heatmap_colours, hit_depths, normal_colours,
    quantize, termination_colours, TERMINATION_KEY,
};
use super::OutputError;
use crate::film::{Aov, Frame};
use crate::scene::OutputSection;

/// Widest a tile gets; larger frames are shown at every n-th pixel.
const TILE_WIDTH: u32 = 320;
const COLUMNS: u32 = 4;
const LABEL: u32 = 12;
const GAP: u32 = 6;

/// One AOV drawn for the eye: a colour per pixel, and the value range its
/// colour map spans, if it has one.
struct View {
    label: String,
    pixels: Vec<[u8; 3]>,
    legend: Option<(f32, f32)>,
    /// A colour key under the tile instead of a legend bar.
    key: Option<&'static [([u8; 3], &'static str)]>,
}

fn view(
    frame: &Frame,
    aov: Aov,
    output: &OutputSection,
    max_steps: u32,
    miss_depth: f32,
) -> Option<View> {
    let layer = frame.layer(aov)?;
    let n = frame.pixel_count();
    let label = aov.name().to_owned();
    let channels = &layer.channels;
    let view = match aov {
        Aov::Beauty => View {
            label,
            pixels: beauty_colours(layer, output),
            legend: None,
            key: None,
        },
        Aov::Normal => View {
            label,
            pixels: normal_colours(layer),
            legend: None,
            key: None,
        },
        Aov::Termination => View {
            label,
            pixels: termination_colours(&channels[0]),
            legend: None,
            key: Some(&TERMINATION_KEY),
        },
        Aov::Steps => View {
            label,
            pixels: heatmap_colours(&channels[0], 0.0, max_steps as f32),
            legend: Some((0.0, max_steps as f32)),
            key: None,
        },
        Aov::Depth => {
            let hits = hit_depths(&channels[0], miss_depth);
            let (lo, hi) = finite_range(&hits);
            let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 0.0) };
            View {
                label,
                pixels: heatmap_colours(&hits, lo, hi),
                legend: Some((lo, hi)),
                key: None,
            }
        }
        Aov::Cryptomatte => View {
            label: "cryptomatte rank 0".into(),
            // The id's own bits as a colour, as compositors preview mattes.
            pixels: channels[0]
                .iter()
                .map(|id| {
                    let bits = id.to_bits();
                    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
                })
                .collect(),
            legend: None,
            key: None,
        },
        _ if channels.len() == 3 => {
            let ranges: Vec<(f32, f32)> = channels.iter().map(|c| finite_range(c)).collect();
            View {
                label: format!("{label} (per axis)"),
                pixels: (0..n)
                    .map(|i| {
                        [0, 1, 2].map(|c| {
                            let (lo, hi) = ranges[c];
                            quantize((channels[c][i] - lo) / (hi - lo).max(f32::MIN_POSITIVE))
                        })
                    })
                    .collect(),
                legend: None,
                key: None,
            }
        }
        _ => {
            let (lo, hi) = finite_range(&channels[0]);
            let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 0.0) };
            View {
                label,
                pixels: heatmap_colours(&channels[0], lo, hi),
                legend: Some((lo, hi)),
                key: None,
            }
        }
    };
    Some(view)
}

/// Every AOV of `frame` in a grid of labelled tiles, as PNG bytes.
pub fn encode_contact_sheet(
    frame: &Frame,
    output: &OutputSection,
    max_steps: u32,
    miss_depth: f32,
) -> Result<Vec<u8>, OutputError> {
    let views: Vec<View> = frame
        .layers
        .iter()
        .filter_map(|layer| view(frame, layer.aov, output, max_steps, miss_depth))
        .collect();
    let stride = frame.width.div_ceil(TILE_WIDTH).max(1);
    let (tile_w, tile_h) = (frame.width.div_ceil(stride), frame.height.div_ceil(stride));
    let columns = COLUMNS.min(views.len() as u32).max(1);
    let rows = (views.len() as u32).div_ceil(columns).max(1);
    let cell_w = tile_w.max(8 * 20) + GAP;
    let cell_h = LABEL + tile_h + LEGEND + GAP;
    let mut canvas = Canvas::new(columns * cell_w + GAP, rows * cell_h + GAP);
    for (index, view) in views.iter().enumerate() {
        let (x0, y0) = (
            GAP + (index as u32 % columns) * cell_w,
            GAP + (index as u32 / columns) * cell_h,
        );
        let fits = ((cell_w - GAP) / 8) as usize;
        canvas.text(x0, y0, &view.label.chars().take(fits).collect::<String>());
        for y in 0..tile_h {
            for x in 0..tile_w {
                let source = (y * stride).min(frame.height - 1) * frame.width
                    + (x * stride).min(frame.width - 1);
                canvas.put(x0 + x, y0 + LABEL + y, view.pixels[source as usize]);
            }
        }
        if let Some((lo, hi)) = view.legend {
            canvas.legend(x0, y0 + LABEL + tile_h, tile_w, &format!("{lo} .. {hi}"));
        }
        if let Some(key) = view.key {
            canvas.key(x0, y0 + LABEL + tile_h, cell_w - GAP, key);
        }
    }
    encode_rgb8(canvas.width, canvas.height, &canvas.rgb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::AovSet;
    use crate::output::colormap;

    #[test]
    fn tiles_labels_and_legends_land_where_expected() {
        let mut frame = Frame::zeroed(16, 8, &AovSet::new([Aov::Steps, Aov::Depth]));
        frame.layer_mut(Aov::Steps).unwrap().channels[0] = vec![32.0; 128];
        frame.layer_mut(Aov::Depth).unwrap().channels[0] = (0..128).map(|i| i as f32).collect();
        let png = encode_contact_sheet(&frame, &OutputSection::default(), 32, 1e10).unwrap();
        let sheet = image::load_from_memory(&png).unwrap().to_rgb8();
        let cell_w = 8 * 20 + GAP;
        assert_eq!(sheet.width(), 2 * cell_w + GAP);
        assert_eq!(sheet.height(), LABEL + 8 + LEGEND + 2 * GAP);
        // Steps at the full budget: Turbo's top colour, then its legend bar.
        let (x0, y0) = (GAP, GAP + LABEL);
        assert_eq!(sheet.get_pixel(x0, y0).0, colormap::turbo_rgb8(1.0));
        assert_eq!(sheet.get_pixel(x0, y0 + 8 + 2).0, colormap::turbo_rgb8(0.0));
        // Depth spans 0 .. 127: its first pixel is the bottom of the map.
        assert_eq!(
            sheet.get_pixel(x0 + cell_w, y0).0,
            colormap::turbo_rgb8(0.0)
        );
        // The label row has text in it.
        let lit = (0..cell_w)
            .filter(|x| sheet.get_pixel(GAP + x, GAP + 3).0 == [235, 235, 235])
            .count();
        assert!(lit > 4, "{lit}");
    }
}
