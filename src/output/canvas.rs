//! A small RGB drawing surface for PNG views: pixels, text in the
//! public-domain 8x8 bitmap font of `font8x8`, and colour-map legends.

use super::colormap;

/// Rows a legend takes under a heatmap: its bar and a line of text.
pub const LEGEND: u32 = 18;
/// The colour of text.
pub const TEXT: [u8; 3] = [235, 235, 235];

/// An RGB image being drawn.
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            rgb: vec![24; (width * height * 3) as usize],
        }
    }

    /// An image of `colours`, row by row `width` wide, with `extra_rows`
    /// blank rows under it for a legend or key.
    pub fn with_colours(width: u32, colours: &[[u8; 3]], extra_rows: u32) -> Self {
        let height = colours.len() as u32 / width.max(1);
        let mut canvas = Self::new(width, height + extra_rows);
        canvas.rgb[..colours.len() * 3].copy_from_slice(colours.as_flattened());
        canvas
    }

    pub fn put(&mut self, x: u32, y: u32, colour: [u8; 3]) {
        if x < self.width && y < self.height {
            let at = ((y * self.width + x) * 3) as usize;
            self.rgb[at..at + 3].copy_from_slice(&colour);
        }
    }

    pub fn text(&mut self, x: u32, y: u32, text: &str) {
        for (i, c) in text.chars().enumerate() {
            let glyph = font8x8::legacy::BASIC_LEGACY
                .get(c as usize)
                .copied()
                .unwrap_or([0; 8]);
            for (row, bits) in glyph.iter().enumerate() {
                for column in 0..8 {
                    if bits & (1 << column) != 0 {
                        self.put(x + 8 * i as u32 + column, y + row as u32, TEXT);
                    }
                }
            }
        }
    }

    /// A colour key `width` wide at (x, y): a swatch and a word per entry,
    /// as far as they fit; `LEGEND` rows in all.
    pub fn key(&mut self, x: u32, y: u32, width: u32, entries: &[([u8; 3], &str)]) {
        let mut at = x;
        for (colour, word) in entries {
            let needed = 10 + 8 * word.len() as u32 + 8;
            if at + needed > x + width {
                break;
            }
            for dy in 2..10 {
                for dx in 0..8 {
                    self.put(at + dx, y + dy, *colour);
                }
            }
            self.text(at + 10, y + 2, word);
            at += needed;
        }
    }

    /// A Turbo bar `width` wide at (x, y), with `text` (cut to fit) under it:
    /// `LEGEND` rows in all.
    pub fn legend(&mut self, x: u32, y: u32, width: u32, text: &str) {
        for dx in 0..width {
            let colour = colormap::turbo_rgb8(dx as f32 / (width - 1).max(1) as f32);
            for dy in 2..7 {
                self.put(x + dx, y + dy, colour);
            }
        }
        let fits = (width / 8).max(1) as usize;
        self.text(x, y + 9, &text.chars().take(fits).collect::<String>());
    }
}
