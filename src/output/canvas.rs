//! A small RGB drawing surface for PNG views: pixels, text in the
//! public-domain 8x8 bitmap font of `font8x8`, and colour-map legends.

/// Rows a legend takes under a heatmap at font scale 1: its bar and a
/// line of text.
pub const LEGEND: u32 = 18;

/// Rows a legend takes with text `scale` times the 8-pixel font.
pub fn legend_height(scale: u32) -> u32 {
    LEGEND * scale.max(1)
}

/// The font scale for text across `width` pixels: the 8-pixel font grown
/// by whole steps so a line of text is about 1/80 of the width (16 pixels
/// on a 1280-pixel-wide sheet), never less than 1.
pub fn font_scale(width: u32) -> u32 {
    ((width as f32 / 80.0 / 8.0).round() as u32).max(1)
}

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

    pub fn put(&mut self, x: u32, y: u32, colour: [u8; 3]) {
        if x < self.width && y < self.height {
            let at = ((y * self.width + x) * 3) as usize;
            self.rgb[at..at + 3].copy_from_slice(&colour);
        }
    }

    /// `text` with each font pixel drawn as a `scale` x `scale` square.
    pub fn text_scaled(&mut self, x: u32, y: u32, text: &str, scale: u32) {
        let s = scale.max(1);
        for (i, c) in text.chars().enumerate() {
            let glyph = font8x8::legacy::BASIC_LEGACY
                .get(c as usize)
                .copied()
                .unwrap_or([0; 8]);
            for (row, bits) in glyph.iter().enumerate() {
                for column in 0..8 {
                    if bits & (1 << column) != 0 {
                        let (px, py) = (x + (8 * i as u32 + column) * s, y + row as u32 * s);
                        for dy in 0..s {
                            for dx in 0..s {
                                self.put(px + dx, py + dy, TEXT);
                            }
                        }
                    }
                }
            }
        }
    }

    /// A colour key `width` wide at (x, y): a swatch and a word per entry,
    /// as far as they fit; `legend_height(scale)` rows in all.
    pub fn key(&mut self, x: u32, y: u32, width: u32, entries: &[([u8; 3], String)], scale: u32) {
        let width_at = |s: u32| {
            entries
                .iter()
                .map(|(_, word)| (10 + 8 * word.len() as u32 + 8) * s)
                .sum::<u32>()
        };
        // The largest font up to `scale` at which the whole key fits.
        let s = (1..=scale.max(1))
            .rev()
            .find(|s| width_at(*s) <= width + 8 * s)
            .unwrap_or(1);
        let mut at = x;
        for (colour, word) in entries {
            let needed = (10 + 8 * word.len() as u32 + 8) * s;
            if at + needed > x + width + 8 * s {
                break;
            }
            for dy in 2 * s..10 * s {
                for dx in 0..8 * s {
                    self.put(at + dx, y + dy, *colour);
                }
            }
            self.text_scaled(at + 10 * s, y + 2 * s, word, s);
            at += needed;
        }
    }

    /// A colour key `width` wide at (x, y) at font `scale`, a swatch and a
    /// word per entry, on as many lines of 12 * `scale` rows as it needs
    /// (`key_lines` of them).
    pub fn wrapped_key(
        &mut self,
        x: u32,
        y: u32,
        width: u32,
        entries: &[([u8; 3], String)],
        scale: u32,
    ) {
        let s = scale.max(1);
        for (line, entries) in key_lines(width, entries, s).into_iter().enumerate() {
            let y = y + line as u32 * 12 * s;
            let mut at = x;
            for (colour, word) in entries {
                for dy in 2 * s..10 * s {
                    for dx in 0..8 * s {
                        self.put(at + dx, y + dy, *colour);
                    }
                }
                self.text_scaled(at + 10 * s, y + 2 * s, word, s);
                at += (10 + 8 * word.chars().count() as u32 + 8) * s;
            }
        }
    }

    /// A bar `width` wide at (x, y) coloured by `colour` from 0 at its left
    /// to 1 at its right, with `text` (cut to `text_width`) under it:
    /// `legend_height(scale)` rows in all.
    pub fn legend_bar(
        &mut self,
        x: u32,
        y: u32,
        (width, text_width): (u32, u32),
        text: &str,
        colour: fn(f32) -> [u8; 3],
        scale: u32,
    ) {
        let s = scale.max(1);
        for dx in 0..width {
            let c = colour(dx as f32 / (width - 1).max(1) as f32);
            for dy in 2 * s..7 * s {
                self.put(x + dx, y + dy, c);
            }
        }
        self.line(x, y + 9 * s, text_width.max(width), text, s);
    }

    /// `text` cut to what fits in `width` at (x, y).
    pub fn line(&mut self, x: u32, y: u32, width: u32, text: &str, scale: u32) {
        let fits = (width / (8 * scale.max(1))).max(1) as usize;
        self.text_scaled(x, y, &text.chars().take(fits).collect::<String>(), scale);
    }
}

/// `entries` broken into lines of a key `width` wide at font `scale`: as
/// many entries to a line as fit, and always one.
pub fn key_lines(
    width: u32,
    entries: &[([u8; 3], String)],
    scale: u32,
) -> Vec<&[([u8; 3], String)]> {
    let s = scale.max(1);
    let mut lines = Vec::new();
    let (mut start, mut used) = (0, 0);
    for (index, (_, word)) in entries.iter().enumerate() {
        let needed = (10 + 8 * word.chars().count() as u32 + 8) * s;
        if index > start && used + needed > width + 8 * s {
            lines.push(&entries[start..index]);
            (start, used) = (index, 0);
        }
        used += needed;
    }
    if start < entries.len() {
        lines.push(&entries[start..]);
    }
    lines
}
