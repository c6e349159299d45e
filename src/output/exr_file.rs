//! Single-part scanline EXR with every AOV as `layer.channel`s: float32, or
//! half for the beauty and normals on request, in the compression asked for.
//! Files are written as a stream of row bands, top first, each compressed
//! block by block on every core and written as soon as it is done, so an
//! image far larger than memory can be written while it is being traced.

use std::io::{Cursor, Seek, SeekFrom, Write};

use exr::block::chunk::{Chunk, CompressedBlock, CompressedScanLineBlock};
use exr::block::writer::ChunksWriter as _;
use exr::block::{BlockIndex, UncompressedBlock};
use exr::meta::attribute::{Chromaticities, TimeCode};
use exr::meta::header::Header;
use exr::meta::{BlockDescription, Headers};
use exr::prelude::*;
use std::result::Result;

use super::OutputError;
use crate::film::{Aov, Frame, AOVS};

/// The EXR compressions `--exr-compression` offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ExrCompression {
    /// Uncompressed.
    None,
    /// Run-length encoding, one block per scanline.
    Rle,
    /// Zlib, one scanline per block: the default, fast to read back in parts.
    #[default]
    Zips,
    /// Zlib, 16 scanlines per block.
    Zip,
    /// Wavelet; best on noisy float data.
    Piz,
}

impl ExrCompression {
    pub(crate) fn codec(self) -> Compression {
        match self {
            ExrCompression::None => Compression::Uncompressed,
            ExrCompression::Rle => Compression::RLE,
            ExrCompression::Zips => Compression::ZIP1,
            ExrCompression::Zip => Compression::ZIP16,
            ExrCompression::Piz => Compression::PIZ,
        }
    }
}

/// How the pixels are stored.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExrFormat {
    /// The block compression.
    pub compression: ExrCompression,
    /// AOVs stored as 16-bit half floats; only those whose
    /// [`AovSpec::half`](crate::film::AovSpec::half) is set may be.
    pub half: Vec<Aov>,
}

/// The AOVs whose precision is a matter of taste (the AOV table's `half`
/// flag): every other channel is data (counts, ids, positions) and stays
/// float32.
pub(crate) const HALF_AOVS: [Aov; half_count()] = {
    let mut half = [Aov::Beauty; half_count()];
    let (mut row, mut found) = (0, 0);
    while row < AOVS.len() {
        if AOVS[row].half {
            half[found] = AOVS[row].aov;
            found += 1;
        }
        row += 1;
    }
    half
};

const fn half_count() -> usize {
    let (mut row, mut count) = (0, 0);
    while row < AOVS.len() {
        count += AOVS[row].half as usize;
        row += 1;
    }
    count
}

/// Header attributes beside the pixels.
#[derive(Debug, Clone, Default)]
pub struct ExrMetadata {
    /// Further `vkmarch/<name>` attributes (settings, device, scene).
    pub attributes: Vec<(String, HeaderValue)>,
    /// OpenEXR's standard `worldToCamera` (RenderMan camera space, +z the
    /// viewing direction), 16 floats in OpenEXR's (row-vector) order.
    pub world_to_camera: Option<[f32; 16]>,
    /// OpenEXR's `worldToNDC` (to `[0, 1]²`, y down), in the same order.
    pub world_to_ndc: Option<[f32; 16]>,
    /// The standard `screenWindowWidth`: the display window's width on the
    /// plane at distance 1 (perspective) or in world units (orthographic).
    /// Absent, OpenEXR's default of 1.
    pub screen_window_width: Option<f32>,
    /// The standard `pixelAspectRatio`: a pixel's width over its height.
    /// Absent, 1.
    pub pixel_aspect: Option<f32>,
    /// A sequence frame's number and rate, for `framesPerSecond` and
    /// `timeCode`.
    pub frame: Option<SequenceFrame>,
    /// Attributes under their own names, written only with the channels
    /// they describe, such as Cryptomatte's.
    pub named_text: Vec<NamedText>,
}

/// An attribute that describes some of the file's channels: written only
/// when a channel whose name starts with `channel_prefix` is in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedText {
    /// The attribute's name, e.g. `cryptomatte/<key>/name`.
    pub name: String,
    /// Its text.
    pub value: String,
    /// Written only when a channel name starts with this.
    pub channel_prefix: &'static str,
}

/// A header value, typed as compositors read it: numbers as numbers.
#[derive(Debug, Clone, PartialEq)]
pub enum HeaderValue {
    /// An OpenEXR `string`.
    Text(String),
    /// An OpenEXR `int`.
    Int(i32),
    /// An OpenEXR `float`.
    Float(f32),
}

impl From<&str> for HeaderValue {
    fn from(text: &str) -> Self {
        HeaderValue::Text(text.to_owned())
    }
}

impl From<String> for HeaderValue {
    fn from(text: String) -> Self {
        HeaderValue::Text(text)
    }
}

impl From<f32> for HeaderValue {
    fn from(value: f32) -> Self {
        HeaderValue::Float(value)
    }
}

impl From<u32> for HeaderValue {
    fn from(value: u32) -> Self {
        i32::try_from(value).map_or(HeaderValue::Float(value as f32), HeaderValue::Int)
    }
}

/// One frame of a sequence: its number and the sequence's rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceFrame {
    /// The frame number.
    pub number: u32,
    /// Frames per second of the sequence.
    pub fps: f32,
}

impl SequenceFrame {
    /// The rate as OpenEXR's rational: whole rates over 1, NTSC's
    /// 24000/1001 family exactly, anything else to a thousandth.
    pub fn rate(&self) -> (i32, u32) {
        let whole = self.fps.round();
        if (self.fps - whole).abs() < 1e-4 {
            return (whole as i32, 1);
        }
        let ntsc = (self.fps * 1.001).round();
        if (ntsc * 1000.0 / 1001.0 - self.fps).abs() < 1e-3 {
            return ((ntsc * 1000.0) as i32, 1001);
        }
        ((self.fps * 1000.0).round() as i32, 1000)
    }

    /// SMPTE non-drop-frame time code at the rate rounded to whole frames,
    /// hours wrapping at 24; `None` above 30 frames a second, which the
    /// time code's frame field cannot count.
    pub fn time_code(&self) -> Option<TimeCode> {
        let nominal = self.fps.round() as u32;
        if !(1..=30).contains(&nominal) {
            return None;
        }
        let seconds = self.number / nominal;
        Some(TimeCode {
            hours: ((seconds / 3600) % 24) as u8,
            minutes: ((seconds / 60) % 60) as u8,
            seconds: (seconds % 60) as u8,
            frame: (self.number % nominal) as u8,
            drop_frame: false,
            color_frame: false,
            field_phase: false,
            binary_group_flags: [false; 3],
            binary_groups: [0; 8],
        })
    }
}

/// A string as OpenEXR text: its UTF-8 bytes, as the OpenEXR and
/// Cryptomatte specifications say (the exr crate's `Text::from` panics past
/// U+00FF and writes U+0080..U+00FF as Latin-1).
pub(crate) fn utf8_text(text: &str) -> Text {
    Text::from_slice_unchecked(text.as_bytes())
}

/// OpenEXR text read back as UTF-8 (invalid bytes replaced).
pub(crate) fn text_string(text: &Text) -> String {
    String::from_utf8_lossy(text.as_slice()).into_owned()
}

/// Rec. ITU-R BT.709 primaries and D65 white: the beauty's linear colours.
pub const REC709: Chromaticities = Chromaticities {
    red: Vec2(0.64, 0.33),
    green: Vec2(0.30, 0.60),
    blue: Vec2(0.15, 0.06),
    white: Vec2(0.3127, 0.3290),
};

/// What an EXR holds and where: the bands streamed into it must be as wide
/// as its data window and come top first.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ExrLayout {
    pub width: u32,
    pub height: u32,
    /// The data window's top-left pixel inside the display window.
    pub origin: (u32, u32),
    pub display: (u32, u32),
    pub aovs: Vec<Aov>,
}

impl ExrLayout {
    /// The layout of `frame`, with every AOV it holds.
    pub fn of(frame: &Frame) -> Self {
        Self {
            width: frame.width,
            height: frame.height,
            origin: frame.origin,
            display: frame.display,
            aovs: frame.layers.iter().map(|layer| layer.aov).collect(),
        }
    }
}

/// One channel of the file: its EXR name, where its samples come from and
/// whether it is stored as half.
struct ChannelSource {
    name: &'static str,
    aov: Aov,
    index: usize,
    half: bool,
}

/// The file's channels, sorted by name as OpenEXR requires.
fn channel_sources(layout: &ExrLayout, format: &ExrFormat) -> Vec<ChannelSource> {
    let mut sources: Vec<ChannelSource> = layout
        .aovs
        .iter()
        .flat_map(|aov| {
            aov.channels()
                .iter()
                .enumerate()
                .map(|(index, name)| ChannelSource {
                    name,
                    aov: *aov,
                    index,
                    half: format.half.contains(aov),
                })
        })
        .collect();
    sources.sort_by_key(|source| source.name);
    sources
}

fn header(layout: &ExrLayout, metadata: &ExrMetadata, format: &ExrFormat) -> Header {
    let channels: SmallVec<[ChannelDescription; 5]> = channel_sources(layout, format)
        .iter()
        .map(|source| {
            let sample_type = if source.half {
                SampleType::F16
            } else {
                SampleType::F32
            };
            ChannelDescription::named(source.name, sample_type)
        })
        .collect();
    let mut attributes = LayerAttributes {
        software_name: Some(utf8_text(&format!("vkmarch {}", env!("CARGO_PKG_VERSION")))),
        ..LayerAttributes::default()
    };
    for (name, value) in &metadata.attributes {
        let value = match value {
            HeaderValue::Text(text) => AttributeValue::Text(utf8_text(text)),
            HeaderValue::Int(value) => AttributeValue::I32(*value),
            HeaderValue::Float(value) => AttributeValue::F32(*value),
        };
        attributes
            .other
            .insert(utf8_text(&format!("vkmarch/{name}")), value);
    }
    let channel_names: Vec<&str> = channel_sources(layout, format)
        .iter()
        .map(|source| source.name)
        .collect();
    for named in &metadata.named_text {
        if channel_names
            .iter()
            .any(|name| name.starts_with(named.channel_prefix))
        {
            attributes.other.insert(
                utf8_text(&named.name),
                AttributeValue::Text(utf8_text(&named.value)),
            );
        }
    }
    attributes.layer_position = Vec2(layout.origin.0 as i32, layout.origin.1 as i32);
    attributes.world_to_camera = metadata.world_to_camera;
    attributes.world_to_normalized_device = metadata.world_to_ndc;
    if let Some(width) = metadata.screen_window_width {
        attributes.screen_window_width = width;
    }
    attributes.frames_per_second = metadata.frame.map(|frame| frame.rate());
    // A region render is the data window inside the whole image's display
    // window, so parts from many machines line up in any EXR tool.
    let display = IntegerBounds::new(
        (0, 0),
        (layout.display.0 as usize, layout.display.1 as usize),
    );
    let mut shared = ImageAttributes::new(display);
    if let Some(aspect) = metadata.pixel_aspect {
        shared.pixel_aspect = aspect;
    }
    shared.time_code = metadata.frame.and_then(|frame| frame.time_code());
    if layout.aovs.contains(&Aov::Beauty) {
        shared.chromaticities = Some(REC709);
    }
    Header::new(
        Text::from(""),
        (layout.width as usize, layout.height as usize),
        channels,
    )
    .with_encoding(
        format.compression.codec(),
        BlockDescription::ScanLines,
        LineOrder::Increasing,
    )
    .with_attributes(attributes)
    .with_shared_attributes(shared)
}

/// Writes an EXR of `layout` to `out` from `bands`: frames as wide as the
/// layout, top first, together as tall as it. Only a partial block's rows
/// are held back between bands.
pub(crate) fn write_exr<W, B>(
    out: W,
    layout: &ExrLayout,
    metadata: &ExrMetadata,
    format: &ExrFormat,
    bands: impl IntoIterator<Item = B>,
) -> Result<(), OutputError>
where
    W: Write + Seek,
    B: std::ops::Deref<Target = Frame>,
{
    let headers: Headers = std::iter::once(header(layout, metadata, format)).collect();
    let sources = channel_sources(layout, format);
    let lines_per_block = format.compression.codec().scan_lines_per_block();
    let (width, height) = (layout.width as usize, layout.height as usize);
    let mut failure = None;
    let out = FixedHeader::new(out, &headers[0])?;
    let written = exr::block::write(out, headers.clone(), true, |_, chunks| {
        // Rows are gathered into whole blocks as they come; a band's whole
        // blocks are compressed together, a partial one waits for the next band.
        let line_bytes: usize = sources
            .iter()
            .map(|source| if source.half { 2 } else { 4 })
            .sum::<usize>()
            * width;
        let block_bytes = line_bytes * lines_per_block;
        let (mut block_data, mut block_lines) = (Vec::with_capacity(block_bytes), 0usize);
        let (mut whole_blocks, mut first_line, mut next_block) = (Vec::new(), 0usize, 0usize);
        let mut write_blocks = |data: Vec<Vec<u8>>, first_line: usize| {
            let blocks: Vec<UncompressedBlock> = data
                .into_iter()
                .enumerate()
                .map(|(i, data)| {
                    let y = first_line + i * lines_per_block;
                    UncompressedBlock {
                        index: BlockIndex {
                            layer: 0,
                            pixel_position: Vec2(0, y),
                            pixel_size: Vec2(width, lines_per_block.min(height - y)),
                            level: Vec2(0, 0),
                        },
                        data,
                    }
                })
                .collect();
            for chunk in compress_in_parallel(blocks, &headers) {
                chunks.write_chunk(next_block, chunk?)?;
                next_block += 1;
            }
            Ok::<(), exr::error::Error>(())
        };
        for band in bands {
            let rows_so_far = first_line + block_lines;
            if band.width != layout.width || rows_so_far + band.height as usize > height {
                failure = Some(format!(
                    "a band {}x{} after {rows_so_far} rows does not fit an EXR {}x{}",
                    band.width, band.height, layout.width, layout.height
                ));
                return Err(exr::error::Error::Aborted);
            }
            for row in 0..band.height as usize {
                append_line(&mut block_data, &band, &sources, row);
                block_lines += 1;
                if block_lines == lines_per_block {
                    whole_blocks.push(std::mem::replace(
                        &mut block_data,
                        Vec::with_capacity(block_bytes),
                    ));
                    block_lines = 0;
                }
            }
            if !whole_blocks.is_empty() {
                let count = whole_blocks.len();
                write_blocks(std::mem::take(&mut whole_blocks), first_line)?;
                first_line += count * lines_per_block;
            }
        }
        if first_line + block_lines != height {
            failure = Some(format!(
                "bands of {} rows in all for an EXR {height} tall",
                first_line + block_lines
            ));
            return Err(exr::error::Error::Aborted);
        }
        if block_lines > 0 {
            write_blocks(vec![block_data], first_line)?;
        }
        Ok(())
    });
    written.map_err(|err| match failure {
        Some(message) => OutputError::Band(message),
        None => OutputError::Exr(err),
    })
}

/// Where a single-part file's attributes start: after the magic number and
/// the version field.
const ATTRIBUTES_START: u64 = 8;

/// `W` with the header's attributes replaced, as the exr crate writes them,
/// by the same attributes in a fixed order: the crate writes the ones it
/// has no field for (every `vkmarch/*` one) from a `HashMap`, whose order
/// changes from process to process, so the same render made different
/// bytes each time. An attribute's bytes do not depend on where it stands,
/// so the header keeps its length and everything after it its offset.
struct FixedHeader<W> {
    inner: W,
    attributes: Vec<u8>,
    position: u64,
}

impl<W> FixedHeader<W> {
    fn new(inner: W, header: &Header) -> Result<Self, OutputError> {
        let is_other = |name: &[u8]| {
            header
                .own_attributes
                .other
                .keys()
                .chain(header.shared_attributes.other.keys())
                .any(|key| key.as_slice() == name)
        };
        let mut named: Vec<_> = header.all_named_attributes().collect();
        // Stable: the crate's own attributes keep its order, the others
        // follow by name.
        named.sort_by(|(a, _), (b, _)| match (is_other(a), is_other(b)) {
            (true, true) => a.cmp(b),
            (x, y) => x.cmp(&y),
        });
        let mut attributes = Vec::new();
        for (name, value) in &named {
            exr::meta::attribute::write(name, value, &mut attributes)?;
        }
        Ok(Self {
            inner,
            attributes,
            position: 0,
        })
    }
}

impl<W: Write> Write for FixedHeader<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let (start, end) = (self.position, self.position + buf.len() as u64);
        let (from, to) = (
            ATTRIBUTES_START,
            ATTRIBUTES_START + self.attributes.len() as u64,
        );
        if end <= from || start > to {
            let written = self.inner.write(buf)?;
            self.position += written as u64;
            return Ok(written);
        }
        let mut fixed = buf.to_vec();
        let (lo, hi) = (start.max(from), end.min(to));
        if hi > lo {
            fixed[(lo - start) as usize..(hi - start) as usize]
                .copy_from_slice(&self.attributes[(lo - from) as usize..(hi - from) as usize]);
        }
        // The header's closing null must follow the attributes exactly.
        if (start..end).contains(&to) && buf[(to - start) as usize] != 0 {
            return Err(std::io::Error::other(
                "the EXR header is not as long as its attributes",
            ));
        }
        self.inner.write_all(&fixed)?;
        self.position = end;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for FixedHeader<W> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.position = self.inner.seek(to)?;
        Ok(self.position)
    }
}

/// Appends row `row` of `band` as OpenEXR lays out a scanline: each
/// channel's samples in turn, in native byte order (as the exr crate takes them).
fn append_line(out: &mut Vec<u8>, band: &Frame, sources: &[ChannelSource], row: usize) {
    let width = band.width as usize;
    for source in sources {
        let layer = band
            .layer(source.aov)
            .expect("bands hold every AOV of the layout");
        let samples = &layer.channels[source.index][row * width..(row + 1) * width];
        // Sized once and filled in place: extending byte by byte from an
        // iterator ran at a fifth of memory speed.
        let start = out.len();
        if source.half {
            out.resize(start + 2 * width, 0);
            for (bytes, v) in out[start..].chunks_exact_mut(2).zip(samples) {
                bytes.copy_from_slice(&f16::from_f32(*v).to_ne_bytes());
            }
        } else {
            out.resize(start + 4 * width, 0);
            for (bytes, v) in out[start..].chunks_exact_mut(4).zip(samples) {
                bytes.copy_from_slice(&v.to_ne_bytes());
            }
        }
    }
}

/// Compresses blocks on every core, returning the chunks in block order;
/// each block is a task for rayon's work stealing, so blocks that deflate
/// slowly (noisy AOVs) do not hold up a thread's fixed share.
fn compress_in_parallel(
    blocks: Vec<UncompressedBlock>,
    headers: &Headers,
) -> Vec<exr::error::Result<Chunk>> {
    use rayon::prelude::*;
    blocks
        .into_par_iter()
        .map(|block| compress_block(block, headers))
        .collect()
}

/// One block as a chunk. ZIP is done here rather than by the exr crate,
/// which deflates at level 4: level 1 is 2.3 times faster on vkmarch's AOVs
/// for 3% more bytes (1080p, default AOVs: 1.08 s against 2.55 s on one
/// core), and deflating is what bounds a streamed render. The format is
/// OpenEXR's (see `exr_codec`), over little-endian samples.
fn compress_block(block: UncompressedBlock, headers: &Headers) -> exr::error::Result<Chunk> {
    let header = &headers[block.index.layer];
    // Native byte order is the file's little-endian order only on
    // little-endian machines; elsewhere the exr crate swaps and deflates.
    let little_endian = cfg!(target_endian = "little");
    if !(little_endian && matches!(header.compression, Compression::ZIP1 | Compression::ZIP16)) {
        return block.compress_to_chunk(headers);
    }
    let raw = block.data;
    let compressed = super::exr_codec::zip(&raw);
    // OpenEXR stores a block raw when deflating does not make it smaller.
    let pixels = if compressed.len() < raw.len() {
        compressed
    } else {
        raw
    };
    let y = block.index.pixel_position.y() as i32 + header.own_attributes.layer_position.y();
    Ok(Chunk {
        layer_index: block.index.layer,
        compressed_block: CompressedBlock::ScanLine(CompressedScanLineBlock {
            y_coordinate: y,
            compressed_pixels_le: pixels,
        }),
    })
}

/// Encodes `frame` as an EXR file in memory (increasing Y).
pub fn encode_exr(
    frame: &Frame,
    metadata: &ExrMetadata,
    format: &ExrFormat,
) -> Result<Vec<u8>, OutputError> {
    let mut bytes = Cursor::new(Vec::new());
    let layout = ExrLayout::of(frame);
    write_exr(&mut bytes, &layout, metadata, format, [frame])?;
    Ok(bytes.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{Aov, AovSet};

    fn read_back(bytes: Vec<u8>) -> Image<Layer<AnyChannels<FlatSamples>>> {
        read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
            .unwrap()
    }

    #[test]
    fn bands_of_any_height_make_the_same_file_as_the_whole_frame() {
        let aovs = AovSet::new([Aov::Beauty, Aov::Steps, Aov::Normal]);
        let mut frame = Frame::zeroed(5, 37, &aovs);
        for layer in &mut frame.layers {
            for (c, channel) in layer.channels.iter_mut().enumerate() {
                for (i, v) in channel.iter_mut().enumerate() {
                    *v = (i * 7 + c) as f32 * 0.25;
                }
            }
        }
        let metadata = ExrMetadata::default();
        for compression in [
            ExrCompression::Zips,
            ExrCompression::Zip,
            ExrCompression::Piz,
        ] {
            let format = ExrFormat {
                compression,
                half: vec![Aov::Normal],
            };
            let whole = encode_exr(&frame, &metadata, &format).unwrap();
            for band_height in [1, 5, 16, 33] {
                let bands: Vec<Frame> = (0..frame.height)
                    .step_by(band_height)
                    .map(|y| {
                        let height = (band_height as u32).min(frame.height - y);
                        let mut band = Frame::zeroed(frame.width, height, &aovs);
                        for (dst, src) in band.layers.iter_mut().zip(&frame.layers) {
                            for (d, s) in dst.channels.iter_mut().zip(&src.channels) {
                                let start = (y * frame.width) as usize;
                                let len = d.len();
                                d.copy_from_slice(&s[start..start + len]);
                            }
                        }
                        band
                    })
                    .collect();
                let mut streamed = Cursor::new(Vec::new());
                let layout = ExrLayout::of(&frame);
                write_exr(&mut streamed, &layout, &metadata, &format, &bands).unwrap();
                assert_eq!(
                    streamed.into_inner(),
                    whole,
                    "{compression:?}, bands of {band_height}"
                );
            }
        }
    }

    #[test]
    fn bands_that_do_not_fit_are_an_error() {
        let frame = Frame::zeroed(4, 4, &AovSet::new([Aov::Steps]));
        let short = Frame::zeroed(4, 3, &AovSet::new([Aov::Steps]));
        let narrow = Frame::zeroed(3, 4, &AovSet::new([Aov::Steps]));
        let layout = ExrLayout::of(&frame);
        let (metadata, format) = (ExrMetadata::default(), ExrFormat::default());
        let write = |band: &Frame| {
            write_exr(Cursor::new(Vec::new()), &layout, &metadata, &format, [band])
                .unwrap_err()
                .to_string()
        };
        assert!(
            write(&short).contains("bands of 3 rows"),
            "{}",
            write(&short)
        );
        assert!(write(&narrow).contains("a band 3x4"), "{}", write(&narrow));
    }

    /// The attribute names of a single-part file's header, in file order.
    fn header_names(bytes: &[u8]) -> Vec<String> {
        let mut names = Vec::new();
        let mut at = ATTRIBUTES_START as usize;
        while bytes[at] != 0 {
            let name_end = at + bytes[at..].iter().position(|b| *b == 0).unwrap();
            let kind_end =
                name_end + 1 + bytes[name_end + 1..].iter().position(|b| *b == 0).unwrap();
            let size = u32::from_le_bytes(bytes[kind_end + 1..kind_end + 5].try_into().unwrap());
            names.push(String::from_utf8(bytes[at..name_end].to_vec()).unwrap());
            at = kind_end + 5 + size as usize;
        }
        names
    }

    #[test]
    fn the_same_frame_makes_the_same_bytes_every_time() {
        let frame = Frame::zeroed(4, 3, &AovSet::new([Aov::Beauty, Aov::Steps]));
        let metadata = ExrMetadata {
            attributes: (0..12)
                .map(|i| (format!("setting{i:02}"), i.to_string().into()))
                .collect(),
            named_text: vec![NamedText {
                name: "cryptomatte/abc/name".into(),
                value: "CryptoObject".into(),
                channel_prefix: "",
            }],
            world_to_camera: Some([1.0; 16]),
            ..ExrMetadata::default()
        };
        // Each encoding fills a new HashMap, seeded anew: before the header
        // was put in order, 12 attributes came out in a different order
        // almost every time.
        let first = encode_exr(&frame, &metadata, &ExrFormat::default()).unwrap();
        for _ in 0..8 {
            assert!(encode_exr(&frame, &metadata, &ExrFormat::default()).unwrap() == first);
        }
        let names = header_names(&first);
        let others = &names[names.len() - 13..];
        let mut sorted = others.to_vec();
        sorted.sort();
        assert_eq!(others, sorted, "{names:?}");
        assert_eq!(others[0], "cryptomatte/abc/name");
        assert_eq!(
            &names[..3],
            ["chunkCount", "channels", "compression"],
            "{names:?}"
        );
        let other = read_back(first).layer_data.attributes.other;
        assert_eq!(other.len(), 13);
        assert_eq!(
            other.get(&Text::from("vkmarch/setting07")),
            Some(&AttributeValue::Text(Text::from("7")))
        );
    }

    #[test]
    fn channels_and_attributes_read_back() {
        let mut frame = Frame::zeroed(3, 2, &AovSet::new([Aov::Beauty, Aov::Steps]));
        frame.layer_mut(Aov::Steps).unwrap().channels[0] = vec![1.0, 2.0, 3.0, 4.0, 5.0, 32.0];
        frame.layer_mut(Aov::Beauty).unwrap().channels[3][4] = 1.0;
        let metadata = ExrMetadata {
            attributes: vec![
                ("maxSteps".into(), 32u32.into()),
                ("scene".into(), "scène 名前.toml".into()),
            ],
            world_to_camera: Some(std::array::from_fn(|i| i as f32)),
            named_text: vec![NamedText {
                name: "cryptomatte/abc/manifest".into(),
                value: "{\"ραβ\":\"00000000\"}".into(),
                channel_prefix: "CryptoObject",
            }],
            ..ExrMetadata::default()
        };
        let bytes = encode_exr(&frame, &metadata, &ExrFormat::default()).unwrap();
        let image = read_back(bytes);
        let layer = &image.layer_data;
        assert_eq!(layer.encoding.compression, Compression::ZIP1);
        let names: Vec<String> = layer
            .channel_data
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        assert_eq!(names, ["A", "B", "G", "R", "steps.Y"]);
        let steps = &layer.channel_data.list[4].sample_data;
        assert!(matches!(steps, FlatSamples::F32(_)));
        assert_eq!(
            steps.values_as_f32().collect::<Vec<_>>(),
            [1.0, 2.0, 3.0, 4.0, 5.0, 32.0]
        );
        let a = layer.channel_data.list[0]
            .sample_data
            .values_as_f32()
            .collect::<Vec<_>>();
        assert_eq!(a, [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let other = &layer.attributes.other;
        assert_eq!(
            other.get(&Text::from("vkmarch/maxSteps")),
            Some(&AttributeValue::I32(32))
        );
        let Some(AttributeValue::Text(scene)) = other.get(&Text::from("vkmarch/scene")) else {
            panic!("no scene attribute: {other:?}");
        };
        assert_eq!(scene.as_slice(), "scène 名前.toml".as_bytes());
        assert_eq!(text_string(scene), "scène 名前.toml");
        // Without Cryptomatte channels, no Cryptomatte attributes.
        assert!(!other.contains_key(&Text::from("cryptomatte/abc/manifest")));
        assert_eq!(image.attributes.chromaticities, Some(REC709));
        assert_eq!(layer.attributes.frames_per_second, None);
        assert_eq!(image.attributes.time_code, None);
        assert_eq!(
            layer.attributes.world_to_camera,
            Some(std::array::from_fn(|i| i as f32))
        );
        assert_eq!(layer.attributes.world_to_normalized_device, None);

        let half = ExrFormat {
            compression: ExrCompression::Piz,
            half: vec![Aov::Beauty],
        };
        let bytes = encode_exr(&frame, &metadata, &half).unwrap();
        let image = read_back(bytes);
        let layer = &image.layer_data;
        assert_eq!(layer.encoding.compression, Compression::PIZ);
        assert!(matches!(
            layer.channel_data.list[0].sample_data,
            FlatSamples::F16(_)
        ));
        assert!(matches!(
            layer.channel_data.list[4].sample_data,
            FlatSamples::F32(_)
        ));
        assert_eq!(
            other.get(&Text::from("renderTimeSeconds")),
            None,
            "no wall time: the same render makes the same bytes"
        );
    }
}

/// What an EXR's header records about how it was rendered, as
/// `--skip-existing` compares it: read from the header alone, after a
/// check that the file holds every block its offset table names.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RecordedHeader {
    /// `software`, e.g. `vkmarch 0.1.0`.
    pub software: Option<String>,
    /// The `vkmarch/<name>` attributes, by name.
    pub attributes: std::collections::BTreeMap<String, HeaderValue>,
    /// The data window's size and origin, and the display window's size.
    pub size: (u32, u32),
    pub origin: (i32, i32),
    pub display: (u32, u32),
    /// Channel names, sorted, each with whether it is half.
    pub channels: Vec<(String, bool)>,
    pub compression: Compression,
    /// `framesPerSecond`, for a frame of a sequence.
    pub frames_per_second: Option<(i32, u32)>,
}

/// A compression by the name `--exr-compression` gives it (OpenEXR's
/// for the ones vkmarch does not write).
pub(crate) fn compression_name(compression: Compression) -> String {
    match compression {
        Compression::Uncompressed => "none".into(),
        Compression::RLE => "rle".into(),
        Compression::ZIP1 => "zips".into(),
        Compression::ZIP16 => "zip".into(),
        Compression::PIZ => "piz".into(),
        Compression::PXR24 => "pxr24".into(),
        Compression::B44 => "b44".into(),
        Compression::B44A => "b44a".into(),
        Compression::DWAA(_) => "dwaa".into(),
        Compression::DWAB(_) => "dwab".into(),
        other => format!("{other:?}").to_lowercase(),
    }
}

impl RecordedHeader {
    /// What a file of `layout`, `metadata` and `format` written now records.
    pub fn of(layout: &ExrLayout, metadata: &ExrMetadata, format: &ExrFormat) -> Self {
        Self {
            software: Some(format!("vkmarch {}", env!("CARGO_PKG_VERSION"))),
            attributes: metadata.attributes.iter().cloned().collect(),
            size: (layout.width, layout.height),
            origin: (layout.origin.0 as i32, layout.origin.1 as i32),
            display: layout.display,
            channels: channel_sources(layout, format)
                .iter()
                .map(|source| (source.name.to_owned(), source.half))
                .collect(),
            compression: format.compression.codec(),
            frames_per_second: metadata.frame.map(|frame| frame.rate()),
        }
    }

    /// Reads the header of the EXR at `path`; a file that is not a whole
    /// single-part scanline EXR (torn, foreign, not an EXR) is an error
    /// saying why.
    pub fn read(path: &std::path::Path) -> Result<Self, String> {
        let meta = exr::meta::MetaData::read_from_file(path, false)
            .map_err(|err| format!("not a readable EXR: {err}"))?;
        let [header] = meta.headers.as_slice() else {
            return Err(format!(
                "has {} parts; vkmarch writes one",
                meta.headers.len()
            ));
        };
        if header.blocks != BlockDescription::ScanLines || header.deep {
            return Err("is not a flat scanline EXR, which vkmarch writes".into());
        }
        check_whole(path, header.chunk_count)?;
        let attributes = header
            .own_attributes
            .other
            .iter()
            .filter_map(|(name, value)| {
                let name = text_string(name).strip_prefix("vkmarch/")?.to_owned();
                let value = match value {
                    AttributeValue::Text(text) => HeaderValue::Text(text_string(text)),
                    AttributeValue::I32(v) => HeaderValue::Int(*v),
                    AttributeValue::F32(v) => HeaderValue::Float(*v),
                    _ => return None,
                };
                Some((name, value))
            })
            .collect();
        let display = header.shared_attributes.display_window.size;
        Ok(Self {
            software: header
                .own_attributes
                .software_name
                .as_ref()
                .map(text_string),
            attributes,
            size: (header.layer_size.0 as u32, header.layer_size.1 as u32),
            origin: (
                header.own_attributes.layer_position.0,
                header.own_attributes.layer_position.1,
            ),
            display: (display.0 as u32, display.1 as u32),
            channels: header
                .channels
                .list
                .iter()
                .map(|c| (text_string(&c.name), c.sample_type == SampleType::F16))
                .collect(),
            compression: header.compression,
            frames_per_second: header.own_attributes.frames_per_second,
        })
    }
}

impl RecordedHeader {
    /// What the deep march file of `layout`, `metadata` and `compression`
    /// written now records.
    pub fn of_deep(
        layout: &ExrLayout,
        metadata: &ExrMetadata,
        compression: super::DeepCompression,
    ) -> Self {
        let header = super::deep_header(layout, metadata, compression, String::new());
        Self {
            channels: header
                .channels
                .iter()
                .map(|c| (c.name.clone(), false))
                .collect(),
            compression: deep_codec(compression),
            ..Self::of(layout, metadata, &ExrFormat::default())
        }
    }

    /// Reads the header of the deep EXR at `path`; a file that is not a
    /// whole single-part deep scanline EXR is an error saying why.
    pub fn read_deep(path: &std::path::Path) -> Result<Self, String> {
        use super::deep_exr::{Attribute, DeepReader};
        let file = std::fs::File::open(path).map_err(|err| format!("cannot be read: {err}"))?;
        let mut reader = DeepReader::open(std::io::BufReader::new(file))
            .map_err(|err| format!("is not a readable deep EXR: {err}"))?;
        reader.check_whole().map_err(|err| err.to_string())?;
        let header = &reader.header;
        let mut recorded = Self {
            software: None,
            attributes: std::collections::BTreeMap::new(),
            size: (header.width, header.height),
            origin: header.origin,
            display: header.display,
            channels: header
                .channels
                .iter()
                .map(|c| {
                    (
                        c.name.clone(),
                        c.sample_type == super::deep_exr::SampleType::Half,
                    )
                })
                .collect(),
            compression: deep_codec(header.compression),
            frames_per_second: None,
        };
        for (name, value) in &header.attributes {
            match (name.as_str(), value) {
                ("software", Attribute::Text(text)) => recorded.software = Some(text.clone()),
                ("framesPerSecond", Attribute::Rational(n, d)) => {
                    recorded.frames_per_second = Some((*n, *d));
                }
                _ => {}
            }
            let Some(setting) = name.strip_prefix("vkmarch/") else {
                continue;
            };
            let value = match value {
                Attribute::Text(text) => HeaderValue::Text(text.clone()),
                Attribute::Int(v) => HeaderValue::Int(*v),
                Attribute::Float(v) => HeaderValue::Float(*v),
                _ => continue,
            };
            recorded.attributes.insert(setting.to_owned(), value);
        }
        Ok(recorded)
    }
}

/// The flat codec of the same name as a deep one.
fn deep_codec(compression: super::DeepCompression) -> Compression {
    match compression {
        super::DeepCompression::None => Compression::Uncompressed,
        super::DeepCompression::Rle => Compression::RLE,
        super::DeepCompression::Zips => Compression::ZIP1,
    }
}

/// Checks that a single-part scanline EXR holds every block its offset
/// table names: each offset inside the file, and the last block ending
/// where the file ends (a file cut short loses its last blocks first).
fn check_whole(path: &std::path::Path, chunk_count: usize) -> Result<(), String> {
    use std::io::{BufReader, Read};
    let torn = |what: &str| format!("is not whole ({what})");
    let file = std::fs::File::open(path).map_err(|err| format!("cannot be read: {err}"))?;
    let length = file
        .metadata()
        .map_err(|err| format!("cannot be read: {err}"))?
        .len();
    let mut reader = BufReader::new(file);
    fn read(reader: &mut impl Read, bytes: &mut [u8]) -> Result<(), String> {
        reader
            .read_exact(bytes)
            .map_err(|_| "is not whole (it ends in its header)".to_owned())
    }
    let mut word = [0u8; 4];
    read(&mut reader, &mut [0u8; 8])?;
    // Attributes: name, type (both NUL-terminated), size, value; an empty
    // name ends the header.
    let mut header_bytes = 8u64;
    loop {
        let mut name_length = 0;
        loop {
            let mut byte = [0u8; 1];
            read(&mut reader, &mut byte)?;
            header_bytes += 1;
            if byte[0] == 0 {
                break;
            }
            name_length += 1;
        }
        if name_length == 0 {
            break;
        }
        loop {
            let mut byte = [0u8; 1];
            read(&mut reader, &mut byte)?;
            header_bytes += 1;
            if byte[0] == 0 {
                break;
            }
        }
        read(&mut reader, &mut word)?;
        let size = i32::from_le_bytes(word);
        let size = u64::try_from(size).map_err(|_| torn("an attribute's size is negative"))?;
        if header_bytes + 4 + size > length {
            return Err(torn("it ends in its header"));
        }
        std::io::copy(&mut (&mut reader).take(size), &mut std::io::sink())
            .map_err(|err| format!("cannot be read: {err}"))?;
        header_bytes += 4 + size;
    }
    let table_end = header_bytes + 8 * chunk_count as u64;
    if table_end > length {
        return Err(torn("it ends in its offset table"));
    }
    let mut last = 0u64;
    for _ in 0..chunk_count {
        let mut offset = [0u8; 8];
        reader
            .read_exact(&mut offset)
            .map_err(|_| torn("it ends in its offset table"))?;
        let offset = u64::from_le_bytes(offset);
        if offset < table_end || offset + 8 > length {
            return Err(torn("a block lies past its end"));
        }
        last = last.max(offset);
    }
    let mut file = reader.into_inner();
    file.seek(SeekFrom::Start(last + 4))
        .map_err(|err| format!("cannot be read: {err}"))?;
    file.read_exact(&mut word)
        .map_err(|_| torn("its last block is cut"))?;
    let size = u64::from(u32::from_le_bytes(word));
    if last + 8 + size != length {
        return Err(torn(&format!(
            "its last block ends at byte {}, the file at {length}",
            last + 8 + size
        )));
    }
    Ok(())
}
