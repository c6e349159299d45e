//! `--contact-sheet`: every AOV of a frame side by side in one labelled PNG,
//! for a quick look without an EXR viewer. Each tile is the AOV's
//! `--png-aov` view (the same colours, the same `--heatmap-range` rule),
//! with its colour bar and range, or key, under it; the labels' font grows
//! with the sheet.

use super::canvas::{font_scale, legend_height, Canvas};
use super::png_file::{beauty_colours, encode_rgb8};
use super::views::{self, Scale, ViewSettings};
use super::OutputError;
use super::OutputSection;
use crate::film::{Aov, AovSet, Frame};

/// Widest a tile gets; larger frames are shown at every n-th pixel.
const TILE_WIDTH: u32 = 320;
const COLUMNS: u32 = 4;
const GAP: u32 = 6;

/// Rows a label takes at font scale `s`.
fn label_height(s: u32) -> u32 {
    12 * s
}

/// One tile: a label, a colour per pixel, what goes under it.
struct Tile {
    label: String,
    pixels: Vec<[u8; 3]>,
    /// Under the tile: the bar with this range, or a key.
    scale: Option<(Scale, String)>,
}

fn tile(frame: &Frame, aov: Aov, output: &OutputSection, settings: &ViewSettings) -> Option<Tile> {
    let layer = frame.layer(aov)?;
    if aov == Aov::Beauty {
        return Some(Tile {
            label: aov.name().into(),
            pixels: beauty_colours(layer, output),
            scale: None,
        });
    }
    let picture = views::picture(frame, aov, settings)?;
    let label = match aov {
        Aov::Cryptomatte => "cryptomatte rank 0".into(),
        _ => aov.name().to_owned(),
    };
    Some(Tile {
        label,
        pixels: picture.pixels,
        scale: picture.scale.map(|s| (s, picture.range)),
    })
}

/// The font scale of a sheet whose tiles are `tile_w` x `tile_h` in
/// `columns` columns: text about 1/80 of the sheet's width, and at least
/// 2% of a tile's height.
pub(super) fn sheet_font_scale(tile_w: u32, tile_h: u32, columns: u32) -> u32 {
    font_scale(columns * (tile_w + GAP)).max((tile_h * 2).div_ceil(100 * 8))
}

/// Each AOV of `aovs` in `frame` in a grid of labelled tiles, as PNG bytes.
pub(crate) fn encode_contact_sheet(
    frame: &Frame,
    aovs: &AovSet,
    output: &OutputSection,
    settings: &ViewSettings,
) -> Result<Vec<u8>, OutputError> {
    let tiles: Vec<Tile> = aovs
        .iter()
        .filter_map(|aov| tile(frame, aov, output, settings))
        .collect();
    let stride = frame.width.div_ceil(TILE_WIDTH).max(1);
    let (tile_w, tile_h) = (frame.width.div_ceil(stride), frame.height.div_ceil(stride));
    let columns = COLUMNS.min(tiles.len() as u32).max(1);
    let rows = (tiles.len() as u32).div_ceil(columns).max(1);
    let s = sheet_font_scale(tile_w, tile_h, columns);
    // A bar with a key beside it (rays out of steps) takes a line more.
    let keyed = tiles
        .iter()
        .any(|t| matches!(&t.scale, Some((Scale::BarAndKey(..), _))));
    let (label, legend) = (
        label_height(s),
        legend_height(s) + if keyed { 12 * s } else { 0 },
    );
    let cell_w = tile_w.max(8 * s * 20) + GAP;
    let cell_h = label + tile_h + legend + GAP;
    let mut canvas = Canvas::new(columns * cell_w + GAP, rows * cell_h + GAP);
    for (index, tile) in tiles.iter().enumerate() {
        let (x0, y0) = (
            GAP + (index as u32 % columns) * cell_w,
            GAP + (index as u32 / columns) * cell_h,
        );
        canvas.line(x0, y0, cell_w - GAP, &tile.label, s);
        for y in 0..tile_h {
            for x in 0..tile_w {
                let source = (y * stride).min(frame.height - 1) * frame.width
                    + (x * stride).min(frame.width - 1);
                canvas.put(x0 + x, y0 + label + y, tile.pixels[source as usize]);
            }
        }
        let under = y0 + label + tile_h;
        match &tile.scale {
            Some((Scale::Key(key), _)) => canvas.key(x0, under, cell_w - GAP, key, s),
            Some((scale, words)) => {
                let colour = scale.bar().expect("a scale other than a key has a bar");
                canvas.legend_bar(x0, under, (tile_w, cell_w - GAP), words, colour, s);
                // A key beside the bar goes on the line under its words.
                canvas.key(x0, under + legend_height(s), cell_w - GAP, scale.key(), s);
            }
            None => {}
        }
    }
    encode_rgb8(canvas.width, canvas.height, &canvas.rgb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::colormap;

    #[test]
    fn tiles_labels_and_legends_land_where_expected() {
        let mut frame = Frame::zeroed(16, 8, &AovSet::new([Aov::Steps, Aov::Depth]));
        frame.layer_mut(Aov::Steps).unwrap().channels[0] = vec![32.0; 128];
        frame.layer_mut(Aov::Depth).unwrap().channels[0] = (0..128).map(|i| i as f32).collect();
        let settings = ViewSettings {
            heatmap_range: views::HeatmapRange::Fixed(0.0, 32.0),
            ..ViewSettings::default()
        };
        let aovs = AovSet::new([Aov::Steps, Aov::Depth]);
        let png =
            encode_contact_sheet(&frame, &aovs, &OutputSection::default(), &settings).unwrap();
        let sheet = image::load_from_memory(&png).unwrap().to_rgb8();
        let cell_w = 8 * 20 + GAP;
        assert_eq!(sheet.width(), 2 * cell_w + GAP);
        let (label, legend) = (label_height(1), legend_height(1));
        assert_eq!(sheet.height(), label + 8 + legend + 2 * GAP);
        // Steps at the top of the range: Turbo's top colour, then its legend bar.
        let (x0, y0) = (GAP, GAP + label);
        assert_eq!(sheet.get_pixel(x0, y0).0, colormap::turbo_rgb8(1.0));
        assert_eq!(sheet.get_pixel(x0, y0 + 8 + 2).0, colormap::turbo_rgb8(0.0));
        // Depth's nearest pixel is white, as in its PNG view.
        assert_eq!(sheet.get_pixel(x0 + cell_w, y0).0, [255; 3]);
        // The label row has text in it.
        let lit = (0..cell_w)
            .filter(|x| sheet.get_pixel(GAP + x, GAP + 3).0 == [235, 235, 235])
            .count();
        assert!(lit > 4, "{lit}");
    }

    /// Rows of the label band over the tile at `(x0, y0)` with text in them.
    fn text_rows(sheet: &image::RgbImage, x0: u32, y0: u32, width: u32, rows: u32) -> u32 {
        (y0..y0 + rows)
            .filter(|y| {
                (x0..x0 + width).any(|x| sheet.get_pixel(x, *y).0 == super::super::canvas::TEXT)
            })
            .count() as u32
    }

    #[test]
    fn a_large_sheets_labels_are_bigger_than_the_8_pixel_font() {
        let aovs = AovSet::new([Aov::Steps, Aov::Depth, Aov::Normal, Aov::Termination]);
        let frame = Frame::zeroed(1280, 720, &aovs);
        let png = encode_contact_sheet(
            &frame,
            &aovs,
            &OutputSection::default(),
            &ViewSettings::default(),
        )
        .unwrap();
        let sheet = image::load_from_memory(&png).unwrap().to_rgb8();
        let s = sheet_font_scale(320, 180, 4);
        assert_eq!(s, 2);
        // "depth" (ascender and descender) stands more than 8 rows tall.
        let cell_w = 320 + GAP;
        let rows = text_rows(&sheet, GAP + cell_w, GAP, cell_w - GAP, label_height(s));
        assert!(rows > 8, "{rows}");
        assert!(rows as f32 >= 0.02 * 180.0, "{rows}");
        // A small sheet keeps the 8-pixel font.
        assert_eq!(sheet_font_scale(16, 8, 2), 1);
        // A huge tile's labels are at least 2% of its height.
        assert!(8 * sheet_font_scale(320, 2000, 1) >= 40);
    }
}
