//! Single-part deep scanline OpenEXR files (OpenEXR 2.0 deep data), written
//! and read as OpenEXR's file layout lays them out, since the exr crate
//! handles flat images only. A file is the magic number, a version field
//! with the non-image bit, one header of attributes (with `type =
//! deepscanline`, `chunkCount`, `maxSamplesPerPixel` and `deepImageState`),
//! the offset table and one chunk per scanline block: its y, the packed
//! sizes of its sample-count table and sample data, the sample data's
//! unpacked size, then the table (each scanline's running sample counts,
//! pixel by pixel) and the data (each scanline's channels in name order,
//! each channel's samples pixel by pixel), each compressed with NONE, RLE or
//! ZIPS, or stored raw where compressing would not shrink it. (The layout
//! document also lists ZIP, 16 scanlines a block, for deep data; the
//! OpenEXR library, which defines the format, refuses it.) Writing streams:
//! lines come in order, are compressed on every core and appended, and the
//! offset table and the largest sample count are filled in at the end.

use std::io::{Read, Seek, SeekFrom, Write};

use super::exr_codec;

/// The first four bytes of every OpenEXR file.
const MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];
/// File format version 2.
const FORMAT_VERSION: u32 = 2;
/// The version field's long-names bit: names up to 255 bytes, not 31.
const LONG_NAMES: u32 = 0x400;
/// The version field's non-image bit: the file holds deep data.
const NON_IMAGE: u32 = 0x800;
/// The bits a single-part deep scanline file may set besides the version.
const TILED_OR_MULTIPART: u32 = 0x200 | 0x1000;

/// How a channel's samples are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SampleType {
    /// 32-bit unsigned integers (ids).
    Uint,
    /// 16-bit half floats.
    Half,
    /// 32-bit floats.
    Float,
}

impl SampleType {
    fn code(self) -> i32 {
        match self {
            SampleType::Uint => 0,
            SampleType::Half => 1,
            SampleType::Float => 2,
        }
    }

    fn of_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(SampleType::Uint),
            1 => Some(SampleType::Half),
            2 => Some(SampleType::Float),
            _ => None,
        }
    }

    /// Bytes of one sample.
    pub fn size(self) -> usize {
        match self {
            SampleType::Half => 2,
            SampleType::Uint | SampleType::Float => 4,
        }
    }

    /// `uint`, `half` or `float`, as `inspect` names them.
    pub fn name(self) -> &'static str {
        match self {
            SampleType::Uint => "uint",
            SampleType::Half => "half",
            SampleType::Float => "float",
        }
    }
}

/// One channel: its name and how its samples are stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct DeepChannel {
    pub name: String,
    pub sample_type: SampleType,
}

/// The codecs OpenEXR allows deep data, one scanline a chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DeepCompression {
    None,
    Rle,
    Zips,
}

impl DeepCompression {
    fn code(self) -> u8 {
        match self {
            DeepCompression::None => 0,
            DeepCompression::Rle => 1,
            DeepCompression::Zips => 2,
        }
    }

    fn of_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(DeepCompression::None),
            1 => Some(DeepCompression::Rle),
            2 => Some(DeepCompression::Zips),
            _ => None,
        }
    }

    /// Its name as `--exr-compression` spells it.
    pub fn name(self) -> &'static str {
        match self {
            DeepCompression::None => "none",
            DeepCompression::Rle => "rle",
            DeepCompression::Zips => "zips",
        }
    }

    fn pack(self, raw: Vec<u8>) -> Vec<u8> {
        let packed = match self {
            DeepCompression::None => return raw,
            DeepCompression::Rle => exr_codec::rle(&raw),
            DeepCompression::Zips => exr_codec::zip(&raw),
        };
        // Stored raw where compressing does not shrink it: a reader tells
        // by the packed size equalling the unpacked one.
        if packed.len() < raw.len() {
            packed
        } else {
            raw
        }
    }

    fn unpack(self, packed: &[u8], size: usize) -> Option<Vec<u8>> {
        if packed.len() == size {
            return Some(packed.to_vec());
        }
        match self {
            DeepCompression::None => None,
            DeepCompression::Rle => exr_codec::unrle(packed, size),
            DeepCompression::Zips => exr_codec::unzip(packed, size),
        }
    }
}

/// OpenEXR's `deepImageState`: what a reader may assume of each pixel's
/// samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DeepImageState {
    /// Samples in any order.
    Messy = 0,
    /// Sorted by Z, then ZBack; samples may overlap (share a depth).
    Sorted = 1,
}

/// A header attribute's value, in the types vkmarch writes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Attribute {
    /// `string`.
    Text(String),
    /// `int`.
    Int(i32),
    /// `float`.
    Float(f32),
    /// `v2f`.
    V2f([f32; 2]),
    /// `m44f`, in OpenEXR's (row-vector) order.
    M44f([f32; 16]),
    /// `rational`.
    Rational(i32, u32),
    /// `chromaticities`: red, green, blue and white, x then y.
    Chromaticities([f32; 8]),
    /// Any other type, as its name and bytes.
    Other(String, Vec<u8>),
}

impl Attribute {
    fn type_name(&self) -> &str {
        match self {
            Attribute::Text(_) => "string",
            Attribute::Int(_) => "int",
            Attribute::Float(_) => "float",
            Attribute::V2f(_) => "v2f",
            Attribute::M44f(_) => "m44f",
            Attribute::Rational(..) => "rational",
            Attribute::Chromaticities(_) => "chromaticities",
            Attribute::Other(name, _) => name,
        }
    }

    fn bytes(&self) -> Vec<u8> {
        let floats = |v: &[f32]| v.iter().flat_map(|f| f.to_le_bytes()).collect();
        match self {
            Attribute::Text(text) => text.as_bytes().to_vec(),
            Attribute::Int(v) => v.to_le_bytes().to_vec(),
            Attribute::Float(v) => v.to_le_bytes().to_vec(),
            Attribute::V2f(v) => floats(v),
            Attribute::M44f(v) => floats(v),
            Attribute::Chromaticities(v) => floats(v),
            Attribute::Rational(n, d) => [n.to_le_bytes(), d.to_le_bytes()].concat(),
            Attribute::Other(_, bytes) => bytes.clone(),
        }
    }

    fn parse(type_name: &str, bytes: &[u8]) -> Self {
        let word = |i: usize| -> [u8; 4] { bytes[4 * i..4 * i + 4].try_into().expect("4 bytes") };
        let floats = |n: usize| {
            (0..n)
                .map(|i| f32::from_le_bytes(word(i)))
                .collect::<Vec<_>>()
        };
        match (type_name, bytes.len()) {
            ("string", _) => Attribute::Text(String::from_utf8_lossy(bytes).into_owned()),
            ("int", 4) => Attribute::Int(i32::from_le_bytes(word(0))),
            ("float", 4) => Attribute::Float(f32::from_le_bytes(word(0))),
            ("v2f", 8) => Attribute::V2f(floats(2).try_into().expect("2 floats")),
            ("m44f", 64) => Attribute::M44f(floats(16).try_into().expect("16 floats")),
            ("chromaticities", 32) => {
                Attribute::Chromaticities(floats(8).try_into().expect("8 floats"))
            }
            ("rational", 8) => {
                Attribute::Rational(i32::from_le_bytes(word(0)), u32::from_le_bytes(word(1)))
            }
            _ => Attribute::Other(type_name.to_owned(), bytes.to_vec()),
        }
    }
}

/// What a deep file holds: its channels, where its pixels are, how they
/// are compressed, and its other attributes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DeepHeader {
    /// Sorted by name, as OpenEXR stores them.
    pub channels: Vec<DeepChannel>,
    /// The data window's top-left pixel in the display window.
    pub origin: (i32, i32),
    /// The data window's size.
    pub width: u32,
    pub height: u32,
    /// The display window's size (from (0, 0)).
    pub display: (u32, u32),
    pub compression: DeepCompression,
    pub state: DeepImageState,
    /// Every other attribute by name (`software`, `vkmarch/*`...); written
    /// in name order, read in file order.
    pub attributes: Vec<(String, Attribute)>,
}

impl DeepHeader {
    /// Chunks of the file: one per scanline.
    pub fn chunk_count(&self) -> u32 {
        self.height
    }

    /// Bytes of one sample of every channel.
    fn sample_bytes(&self) -> usize {
        self.channels.iter().map(|c| c.sample_type.size()).sum()
    }

    /// The attribute named `name`.
    pub fn attribute(&self, name: &str) -> Option<&Attribute> {
        self.attributes
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, value)| value)
    }

    /// Index of the channel named `name`.
    pub fn channel(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c.name == name)
    }
}

/// One scanline's samples: each pixel's count, and each channel's samples
/// (little-endian, pixel by pixel) in the header's channel order.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct DeepLine {
    pub counts: Vec<u32>,
    pub channels: Vec<Vec<u8>>,
}

impl DeepLine {
    /// The samples of the line.
    pub fn samples(&self) -> usize {
        self.counts.iter().map(|&c| c as usize).sum()
    }

    /// Channel `index`'s samples as floats (ids as their value); `None`
    /// for a channel the header does not have.
    pub fn floats(&self, header: &DeepHeader, index: usize) -> Option<Vec<f32>> {
        let bytes = self.channels.get(index)?;
        Some(match header.channels.get(index)?.sample_type {
            SampleType::Float => bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
                .collect(),
            SampleType::Uint => bytes
                .chunks_exact(4)
                .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as f32)
                .collect(),
            SampleType::Half => bytes
                .chunks_exact(2)
                .map(|b| exr::prelude::f16::from_le_bytes([b[0], b[1]]).to_f32())
                .collect(),
        })
    }
}

/// Why a deep file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub(crate) enum DeepError {
    /// The stream failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// What was written does not fit the header (a caller's bug), or what
    /// was read is not a deep scanline file vkmarch can read.
    #[error("{0}")]
    Format(String),
}

fn format_error<T>(message: impl Into<String>) -> Result<T, DeepError> {
    Err(DeepError::Format(message.into()))
}

/// A null-terminated name, as attribute names and types are written.
fn put_name(out: &mut Vec<u8>, name: &str) {
    out.extend_from_slice(name.as_bytes());
    out.push(0);
}

fn put_attribute(out: &mut Vec<u8>, name: &str, type_name: &str, value: &[u8]) {
    put_name(out, name);
    put_name(out, type_name);
    out.extend_from_slice(&(value.len() as i32).to_le_bytes());
    out.extend_from_slice(value);
}

/// The header's bytes after the magic number and version field, and the
/// offset in them of `maxSamplesPerPixel`'s value, filled in at the end.
fn header_bytes(header: &DeepHeader) -> (Vec<u8>, usize) {
    let mut chlist = Vec::new();
    for channel in &header.channels {
        put_name(&mut chlist, &channel.name);
        chlist.extend_from_slice(&channel.sample_type.code().to_le_bytes());
        // pLinear, three reserved bytes, x and y sampling.
        chlist.extend_from_slice(&[0, 0, 0, 0]);
        chlist.extend_from_slice(&1i32.to_le_bytes());
        chlist.extend_from_slice(&1i32.to_le_bytes());
    }
    chlist.push(0);
    let window = |x0: i32, y0: i32, width: u32, height: u32| -> Vec<u8> {
        let (x1, y1) = (x0 + width as i32 - 1, y0 + height as i32 - 1);
        [x0, y0, x1, y1]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect()
    };
    let (x, y) = header.origin;
    let standard: Vec<(&str, &str, Vec<u8>)> = vec![
        ("channels", "chlist", chlist),
        (
            "chunkCount",
            "int",
            (header.chunk_count() as i32).to_le_bytes().to_vec(),
        ),
        (
            "compression",
            "compression",
            vec![header.compression.code()],
        ),
        (
            "dataWindow",
            "box2i",
            window(x, y, header.width, header.height),
        ),
        ("deepImageState", "deepImageState", vec![header.state as u8]),
        (
            "displayWindow",
            "box2i",
            window(0, 0, header.display.0, header.display.1),
        ),
        // Increasing y.
        ("lineOrder", "lineOrder", vec![0]),
        ("maxSamplesPerPixel", "int", (-1i32).to_le_bytes().to_vec()),
        ("name", "string", b"deep".to_vec()),
        ("type", "string", b"deepscanline".to_vec()),
        ("version", "int", 1i32.to_le_bytes().to_vec()),
    ];
    let defaults: [(&str, Attribute); 3] = [
        ("pixelAspectRatio", Attribute::Float(1.0)),
        ("screenWindowCenter", Attribute::V2f([0.0, 0.0])),
        ("screenWindowWidth", Attribute::Float(1.0)),
    ];
    let mut others: Vec<(&str, Attribute)> = header
        .attributes
        .iter()
        .map(|(name, value)| (name.as_str(), value.clone()))
        .collect();
    for (name, value) in defaults {
        if !others.iter().any(|(n, _)| *n == name) {
            others.push((name, value));
        }
    }
    let other_bytes: Vec<(&str, String, Vec<u8>)> = others
        .iter()
        .map(|(name, value)| (*name, value.type_name().to_owned(), value.bytes()))
        .collect();
    let mut all: Vec<(&str, &str, &[u8])> = standard
        .iter()
        .map(|(name, type_name, value)| (*name, *type_name, value.as_slice()))
        .chain(
            other_bytes
                .iter()
                .map(|(name, type_name, value)| (*name, type_name.as_str(), value.as_slice())),
        )
        .collect();
    all.sort_by(|a, b| a.0.cmp(b.0));
    let mut out = Vec::new();
    let mut max_samples_at = 0;
    for (name, type_name, value) in all {
        put_attribute(&mut out, name, type_name, value);
        if name == "maxSamplesPerPixel" {
            max_samples_at = out.len() - 4;
        }
    }
    out.push(0);
    (out, max_samples_at)
}

/// The version field: deep, and long names if any name needs them.
fn version_field(header: &DeepHeader) -> u32 {
    let long = header
        .channels
        .iter()
        .map(|c| c.name.len())
        .chain(
            header
                .attributes
                .iter()
                .map(|(n, v)| n.len().max(v.type_name().len())),
        )
        .any(|len| len > 31);
    FORMAT_VERSION | NON_IMAGE | if long { LONG_NAMES } else { 0 }
}

/// The chunk of scanline `y`.
fn encode_chunk(header: &DeepHeader, y: i32, line: &DeepLine) -> Vec<u8> {
    let mut table = Vec::with_capacity(header.width as usize * 4);
    let mut running = 0i32;
    for &count in &line.counts {
        running += count as i32;
        table.extend_from_slice(&running.to_le_bytes());
    }
    let data = line.channels.concat();
    let unpacked = data.len() as u64;
    let table = header.compression.pack(table);
    let data = header.compression.pack(data);
    let mut chunk = Vec::with_capacity(28 + table.len() + data.len());
    chunk.extend_from_slice(&y.to_le_bytes());
    chunk.extend_from_slice(&(table.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&(data.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&unpacked.to_le_bytes());
    chunk.extend_from_slice(&table);
    chunk.extend_from_slice(&data);
    chunk
}

/// Writes a deep file scanline by scanline: the header first, each chunk
/// as its line comes, the offset table and `maxSamplesPerPixel` on
/// [`DeepWriter::finish`].
pub(crate) struct DeepWriter<W: Write + Seek> {
    out: W,
    header: DeepHeader,
    start: u64,
    table_at: u64,
    max_samples_at: u64,
    offsets: Vec<u64>,
    lines: u32,
    max_samples: u32,
    samples: u64,
}

impl<W: Write + Seek> DeepWriter<W> {
    /// Starts the file `header` describes at `out`'s position.
    pub fn new(mut out: W, header: DeepHeader) -> Result<Self, DeepError> {
        let mut sorted = header.channels.clone();
        sorted.sort_by(|a, b| a.name.cmp(&b.name));
        if sorted != header.channels || header.channels.is_empty() {
            return format_error("a deep file's channels must be named, sorted by name");
        }
        let start = out.stream_position()?;
        let (bytes, max_samples_at) = header_bytes(&header);
        out.write_all(&MAGIC)?;
        out.write_all(&version_field(&header).to_le_bytes())?;
        out.write_all(&bytes)?;
        let table_at = start + 8 + bytes.len() as u64;
        out.write_all(&vec![0u8; header.chunk_count() as usize * 8])?;
        Ok(Self {
            out,
            start,
            table_at,
            max_samples_at: start + 8 + max_samples_at as u64,
            offsets: Vec::with_capacity(header.chunk_count() as usize),
            lines: 0,
            max_samples: 0,
            samples: 0,
            header,
        })
    }

    /// Appends `lines`, the next scanlines from the top, compressed on
    /// every core.
    pub fn write_lines(&mut self, lines: Vec<DeepLine>) -> Result<(), DeepError> {
        use rayon::prelude::*;
        if self.lines as usize + lines.len() > self.header.height as usize {
            return format_error(format!(
                "more than the {} scanlines of the deep file",
                self.header.height
            ));
        }
        for line in &lines {
            self.check(line)?;
        }
        let (header, first) = (&self.header, self.lines);
        let chunks: Vec<Vec<u8>> = lines
            .par_iter()
            .enumerate()
            .map(|(i, line)| {
                encode_chunk(header, header.origin.1 + (first as usize + i) as i32, line)
            })
            .collect();
        for chunk in chunks {
            self.offsets.push(self.out.stream_position()? - self.start);
            self.out.write_all(&chunk)?;
        }
        self.lines += lines.len() as u32;
        Ok(())
    }

    fn check(&mut self, line: &DeepLine) -> Result<(), DeepError> {
        if line.counts.len() != self.header.width as usize
            || line.channels.len() != self.header.channels.len()
        {
            return format_error(format!(
                "a scanline of {} pixels and {} channels in a {}-pixel-wide deep file of {} channels",
                line.counts.len(),
                line.channels.len(),
                self.header.width,
                self.header.channels.len()
            ));
        }
        let samples = line.samples();
        for (bytes, channel) in line.channels.iter().zip(&self.header.channels) {
            if bytes.len() != samples * channel.sample_type.size() {
                return format_error(format!(
                    "channel {} holds {} bytes for {samples} samples",
                    channel.name,
                    bytes.len()
                ));
            }
        }
        if samples > i32::MAX as usize {
            return format_error("a scanline of more than 2^31 samples");
        }
        self.max_samples = self
            .max_samples
            .max(line.counts.iter().copied().max().unwrap_or(0));
        self.samples += samples as u64;
        Ok(())
    }

    /// Samples written so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Writes the offset table and the largest sample count of a pixel;
    /// fails unless every scanline was written.
    pub fn finish(mut self) -> Result<W, DeepError> {
        if self.lines != self.header.height {
            return format_error(format!(
                "{} of the {} scanlines of the deep file were written",
                self.lines, self.header.height
            ));
        }
        let end = self.out.stream_position()?;
        self.out.seek(SeekFrom::Start(self.table_at))?;
        let table: Vec<u8> = self.offsets.iter().flat_map(|o| o.to_le_bytes()).collect();
        self.out.write_all(&table)?;
        self.out.seek(SeekFrom::Start(self.max_samples_at))?;
        self.out
            .write_all(&(self.max_samples as i32).to_le_bytes())?;
        self.out.seek(SeekFrom::Start(end))?;
        Ok(self.out)
    }
}

/// The most bytes a header may take (vkmarch's are a few KiB).
const MAX_HEADER_BYTES: u64 = 16 * 1024 * 1024;
/// The most bytes one chunk may unpack to: a scanline of 16384 pixels of
/// 1000 samples of 40 bytes is 655 MB.
const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// The most one packed byte unpacks to (deflate: 1032; RLE: 64).
const MAX_EXPANSION: u64 = 1100;

/// A deep scanline file opened for reading: its header and offset table;
/// chunks are read on demand.
pub(crate) struct DeepReader<R: Read + Seek> {
    pub header: DeepHeader,
    /// `maxSamplesPerPixel` as the file states it (-1 if unknown).
    pub max_samples_per_pixel: i32,
    offsets: Vec<u64>,
    input: R,
    len: u64,
}

/// A cursor over header bytes that fails, rather than panics, past the end.
struct Bytes<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Bytes<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], DeepError> {
        match self.bytes.get(self.at..self.at + n) {
            Some(taken) => {
                self.at += n;
                Ok(taken)
            }
            None => format_error("the header is cut short"),
        }
    }

    fn i32(&mut self) -> Result<i32, DeepError> {
        Ok(i32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }

    fn name(&mut self) -> Result<&'a str, DeepError> {
        let rest = &self.bytes[self.at.min(self.bytes.len())..];
        let Some(end) = rest.iter().position(|&b| b == 0) else {
            return format_error("the header is cut short");
        };
        let name = std::str::from_utf8(&rest[..end])
            .map_err(|_| DeepError::Format("a name in the header is not UTF-8".into()))?;
        self.at += end + 1;
        Ok(name)
    }
}

fn parse_channels(bytes: &[u8]) -> Result<Vec<DeepChannel>, DeepError> {
    let mut cursor = Bytes { bytes, at: 0 };
    let mut channels = Vec::new();
    loop {
        let name = cursor.name()?;
        if name.is_empty() {
            return Ok(channels);
        }
        let code = cursor.i32()?;
        let sample_type = SampleType::of_code(code).ok_or_else(|| {
            DeepError::Format(format!("channel {name} has an unknown pixel type {code}"))
        })?;
        cursor.take(4)?;
        let (x, y) = (cursor.i32()?, cursor.i32()?);
        if (x, y) != (1, 1) {
            return format_error(format!(
                "channel {name} is subsampled ({x}, {y}), which deep data cannot be"
            ));
        }
        channels.push(DeepChannel {
            name: name.to_owned(),
            sample_type,
        });
    }
}

fn read_exact(input: &mut impl Read, n: usize) -> Result<Vec<u8>, DeepError> {
    let mut bytes = vec![0u8; n];
    input
        .read_exact(&mut bytes)
        .map_err(|err| match err.kind() {
            std::io::ErrorKind::UnexpectedEof => DeepError::Format("the file is cut short".into()),
            _ => DeepError::Io(err),
        })?;
    Ok(bytes)
}

/// Refuses a file whose first 8 bytes are not those of a single-part deep
/// scanline OpenEXR file.
fn check_start(start: &[u8]) -> Result<(), DeepError> {
    if start[..4] != MAGIC {
        return format_error("not an OpenEXR file");
    }
    let version = u32::from_le_bytes(start[4..8].try_into().expect("4 bytes"));
    if version & NON_IMAGE == 0 {
        return format_error("not a deep OpenEXR file (it holds flat images)");
    }
    if version & TILED_OR_MULTIPART != 0 {
        return format_error(
            "a multi-part or tiled deep file: only single-part deep scanline files are read",
        );
    }
    Ok(())
}

/// The offset table after the header (which ends at `header_end`): one
/// offset per chunk, each inside the file of `len` bytes.
fn read_offsets(
    input: &mut (impl Read + Seek),
    header_end: u64,
    chunks: u32,
    len: u64,
) -> Result<Vec<u64>, DeepError> {
    if header_end + u64::from(chunks) * 8 > len {
        return format_error("the file is cut short (in its offset table)");
    }
    input.seek(SeekFrom::Start(header_end))?;
    let table = read_exact(input, chunks as usize * 8)?;
    let offsets: Vec<u64> = table
        .chunks_exact(8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        .collect();
    let table_end = header_end + table.len() as u64;
    if let Some(bad) = offsets.iter().position(|&o| o < table_end || o + 28 > len) {
        return format_error(format!(
            "the file is not whole: chunk {bad} of {chunks} lies outside it"
        ));
    }
    Ok(offsets)
}

impl<R: Read + Seek> DeepReader<R> {
    /// Reads the header and the offset table of the deep scanline file at
    /// the start of `input`; every offset must lie inside the file.
    pub fn open(mut input: R) -> Result<Self, DeepError> {
        let len = input.seek(SeekFrom::End(0))?;
        input.seek(SeekFrom::Start(0))?;
        check_start(&read_exact(&mut input, 8)?)?;
        let header_len = (len - 8).min(MAX_HEADER_BYTES) as usize;
        let bytes = read_exact(&mut input, header_len)?;
        let mut cursor = Bytes {
            bytes: &bytes,
            at: 0,
        };
        let mut channels = None;
        let (mut compression, mut data_window, mut display_window) = (None, None, None);
        let (mut kind, mut chunk_count, mut max_samples, mut state) = (None, None, -1, None);
        let mut attributes = Vec::new();
        loop {
            let name = cursor.name()?;
            if name.is_empty() {
                break;
            }
            let type_name = cursor.name()?.to_owned();
            let size = cursor.i32()?;
            let value = cursor.take(usize::try_from(size).map_err(|_| {
                DeepError::Format(format!("attribute {name} has a negative size"))
            })?)?;
            let int = || value.try_into().ok().map(i32::from_le_bytes);
            let window = || {
                (value.len() == 16).then(|| {
                    let v: Vec<i32> = value
                        .chunks_exact(4)
                        .map(|b| i32::from_le_bytes(b.try_into().expect("4 bytes")))
                        .collect();
                    (v[0], v[1], v[2], v[3])
                })
            };
            match (name, type_name.as_str()) {
                ("channels", "chlist") => channels = Some(parse_channels(value)?),
                ("compression", "compression") => {
                    compression = value.first().map(|&code| {
                        DeepCompression::of_code(code).ok_or_else(|| {
                            DeepError::Format(format!(
                                "compression {code} is not one deep data may use (none, rle, zips)"
                            ))
                        })
                    })
                }
                ("dataWindow", "box2i") => data_window = window(),
                ("displayWindow", "box2i") => display_window = window(),
                ("type", "string") => kind = Some(String::from_utf8_lossy(value).into_owned()),
                ("chunkCount", "int") => chunk_count = int(),
                ("maxSamplesPerPixel", "int") => max_samples = int().unwrap_or(-1),
                ("deepImageState", "deepImageState") => state = value.first().copied(),
                ("lineOrder" | "name" | "version", _) => {}
                _ => attributes.push((name.to_owned(), Attribute::parse(&type_name, value))),
            }
        }
        let header_end = 8 + cursor.at as u64;
        if kind.as_deref() != Some("deepscanline") {
            return format_error(format!(
                "its type is {}, not deepscanline",
                kind.unwrap_or_else(|| "not stated".into())
            ));
        }
        let missing = |what: &str| DeepError::Format(format!("the header has no {what}"));
        let channels = channels.ok_or_else(|| missing("channels"))?;
        let compression = compression.ok_or_else(|| missing("compression"))??;
        let (x0, y0, x1, y1) = data_window.ok_or_else(|| missing("dataWindow"))?;
        let (dx0, dy0, dx1, dy1) = display_window.ok_or_else(|| missing("displayWindow"))?;
        let size = |lo: i32, hi: i32| {
            u32::try_from(i64::from(hi) - i64::from(lo) + 1)
                .ok()
                .filter(|&n| (1..=1 << 20).contains(&n))
        };
        let (Some(width), Some(height)) = (size(x0, x1), size(y0, y1)) else {
            return format_error("its data window is empty or too large");
        };
        let (Some(display_width), Some(display_height)) = (size(dx0, dx1), size(dy0, dy1)) else {
            return format_error("its display window is empty or too large");
        };
        let header = DeepHeader {
            channels,
            origin: (x0, y0),
            width,
            height,
            display: (display_width, display_height),
            compression,
            state: match state {
                Some(1) => DeepImageState::Sorted,
                _ => DeepImageState::Messy,
            },
            attributes,
        };
        let chunks = header.chunk_count();
        if chunk_count.is_some_and(|n| n != chunks as i32) {
            return format_error(format!(
                "its chunkCount is {}, but its data window takes {chunks} chunks",
                chunk_count.unwrap_or_default()
            ));
        }
        let offsets = read_offsets(&mut input, header_end, chunks, len)?;
        Ok(Self {
            header,
            max_samples_per_pixel: max_samples,
            offsets,
            input,
            len,
        })
    }

    /// Whether the last chunk ends where the file does: a file cut short
    /// loses its last chunks first, and one appended to is not vkmarch's.
    pub fn check_whole(&mut self) -> Result<(), DeepError> {
        let Some(&last) = self.offsets.iter().max() else {
            return Ok(());
        };
        self.input.seek(SeekFrom::Start(last))?;
        let fixed = read_exact(&mut self.input, 28)?;
        let size = |i: usize| {
            u64::from_le_bytes(fixed[4 + 8 * i..12 + 8 * i].try_into().expect("8 bytes"))
        };
        let end = last
            .checked_add(28 + size(0))
            .and_then(|e| e.checked_add(size(1)));
        if end != Some(self.len) {
            return format_error(
                "the file is not whole: its last chunk does not end where the file does",
            );
        }
        Ok(())
    }

    /// Scanline `y`, counted from the data window's top.
    pub fn read_line(&mut self, y: u32) -> Result<DeepLine, DeepError> {
        if y >= self.header.height {
            return format_error(format!("scanline {y} is outside the data window"));
        }
        let index = y as usize;
        self.input.seek(SeekFrom::Start(self.offsets[index]))?;
        let fixed = read_exact(&mut self.input, 28)?;
        let chunk_y = i32::from_le_bytes(fixed[..4].try_into().expect("4 bytes"));
        let word = |i: usize| {
            u64::from_le_bytes(fixed[4 + 8 * i..12 + 8 * i].try_into().expect("8 bytes"))
        };
        let (table_size, data_size, unpacked) = (word(0), word(1), word(2));
        let wanted = i64::from(self.header.origin.1) + i64::from(y);
        if i64::from(chunk_y) != wanted {
            return format_error(format!(
                "chunk {index} holds scanline {chunk_y}, not {wanted}"
            ));
        }
        let end = self.offsets[index] + 28;
        if table_size > self.len - end || data_size > self.len - end - table_size {
            return format_error(format!("chunk {index} runs past the end of the file"));
        }
        let width = self.header.width as usize;
        // A block is stored raw where packing would not shrink it, and no
        // codec expands a byte more than deflate's 1032 times.
        if unpacked > MAX_CHUNK_BYTES
            || data_size > unpacked
            || unpacked > data_size.saturating_mul(MAX_EXPANSION)
            || table_size > (width * 4) as u64
        {
            return format_error(format!(
                "chunk {index}'s sizes ({table_size} and {data_size} bytes packed, {unpacked} unpacked) are not those of a deep chunk"
            ));
        }
        let table = read_exact(&mut self.input, table_size as usize)?;
        let table = self
            .header
            .compression
            .unpack(&table, width * 4)
            .ok_or_else(|| {
                DeepError::Format(format!("chunk {index}'s sample counts do not decode"))
            })?;
        let mut counts = Vec::with_capacity(width);
        let mut previous = 0i32;
        for word in table.chunks_exact(4) {
            let running = i32::from_le_bytes(word.try_into().expect("4 bytes"));
            if running < previous {
                return format_error(format!("chunk {index}'s sample counts fall"));
            }
            counts.push((running - previous) as u32);
            previous = running;
        }
        let total = previous as u64;
        let sample_bytes = self.header.sample_bytes() as u64;
        if total * sample_bytes != unpacked {
            return format_error(format!(
                "chunk {index} holds {unpacked} bytes for {total} samples of {sample_bytes} bytes"
            ));
        }
        let data = read_exact(&mut self.input, data_size as usize)?;
        let data = self
            .header
            .compression
            .unpack(&data, unpacked as usize)
            .ok_or_else(|| DeepError::Format(format!("chunk {index}'s samples do not decode")))?;
        let mut at = 0;
        let channels = self
            .header
            .channels
            .iter()
            .map(|channel| {
                let n = total as usize * channel.sample_type.size();
                let bytes = data[at..at + n].to_vec();
                at += n;
                bytes
            })
            .collect();
        Ok(DeepLine { counts, channels })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn header(compression: DeepCompression, height: u32) -> DeepHeader {
        DeepHeader {
            channels: vec![
                DeepChannel {
                    name: "A".into(),
                    sample_type: SampleType::Float,
                },
                DeepChannel {
                    name: "Z".into(),
                    sample_type: SampleType::Float,
                },
                DeepChannel {
                    name: "id".into(),
                    sample_type: SampleType::Uint,
                },
            ],
            origin: (2, 3),
            width: 5,
            height,
            display: (10, 40),
            compression,
            state: DeepImageState::Sorted,
            // In name order, as they are written and read back.
            attributes: vec![
                ("pixelAspectRatio".into(), Attribute::Float(0.75)),
                ("screenWindowCenter".into(), Attribute::V2f([0.0, 0.0])),
                ("screenWindowWidth".into(), Attribute::Float(2.0)),
                ("software".into(), Attribute::Text("test".into())),
                ("vkmarch/maxSteps".into(), Attribute::Int(32)),
                ("worldToCamera".into(), Attribute::M44f([0.5; 16])),
            ],
        }
    }

    /// Scanline `y` of a test image: pixel x has (x + y) % 4 samples,
    /// sample s at depth y + x / 8 + s.
    fn line(y: u32) -> DeepLine {
        let counts: Vec<u32> = (0..5).map(|x| (x + y) % 4).collect();
        let mut alpha = Vec::new();
        let mut depth = Vec::new();
        let mut id = Vec::new();
        for (x, &count) in counts.iter().enumerate() {
            for s in 0..count {
                alpha.extend_from_slice(&(s as f32 * 0.25).to_le_bytes());
                depth.extend_from_slice(&(y as f32 + x as f32 / 8.0 + s as f32).to_le_bytes());
                id.extend_from_slice(&(x as u32 * 1000 + s).to_le_bytes());
            }
        }
        DeepLine {
            counts,
            channels: vec![alpha, depth, id],
        }
    }

    fn write(compression: DeepCompression, height: u32, batches: &[u32]) -> Vec<u8> {
        let mut writer =
            DeepWriter::new(Cursor::new(Vec::new()), header(compression, height)).unwrap();
        let mut y = 0;
        for &n in batches {
            writer.write_lines((y..y + n).map(line).collect()).unwrap();
            y += n;
        }
        writer.finish().unwrap().into_inner()
    }

    #[test]
    fn every_codec_reads_back_what_was_written_in_any_batches() {
        for compression in [
            DeepCompression::None,
            DeepCompression::Rle,
            DeepCompression::Zips,
        ] {
            let bytes = write(compression, 37, &[1, 20, 0, 16]);
            assert_eq!(bytes, write(compression, 37, &[37]), "{compression:?}");
            assert_eq!(&bytes[..4], &MAGIC);
            assert_eq!(u32::from_le_bytes(bytes[4..8].try_into().unwrap()), 0x802);
            let mut reader = DeepReader::open(Cursor::new(bytes)).unwrap();
            assert_eq!(reader.header, header(compression, 37));
            assert_eq!(reader.max_samples_per_pixel, 3);
            for y in 0..37 {
                assert_eq!(reader.read_line(y).unwrap(), line(y), "{compression:?} {y}");
            }
        }
    }

    #[test]
    fn a_writer_refuses_what_does_not_fit_its_header() {
        let mut writer =
            DeepWriter::new(Cursor::new(Vec::new()), header(DeepCompression::Zips, 2)).unwrap();
        let mut short = line(0);
        short.counts.pop();
        assert!(writer.write_lines(vec![short]).is_err());
        let mut wrong = line(1);
        wrong.channels[2].pop();
        assert!(writer.write_lines(vec![wrong]).is_err());
        assert!(writer.write_lines(vec![line(0), line(1), line(2)]).is_err());
        writer.write_lines(vec![line(0)]).unwrap();
        assert!(writer.finish().is_err(), "a scanline missing");
        let mut unsorted = header(DeepCompression::Zips, 2);
        unsorted.channels.swap(0, 1);
        assert!(DeepWriter::new(Cursor::new(Vec::new()), unsorted).is_err());
    }

    #[test]
    fn a_reader_refuses_cut_and_corrupt_files_without_panicking() {
        let bytes = write(DeepCompression::Zips, 37, &[37]);
        for cut in [0, 4, 8, 30, 200, bytes.len() / 2, bytes.len() - 1] {
            let result = DeepReader::open(Cursor::new(bytes[..cut].to_vec()))
                .and_then(|mut r| (0..37).try_for_each(|y| r.read_line(y).map(|_| ())));
            assert!(result.is_err(), "cut at {cut}");
        }
        let mut state = 7u32;
        for _ in 0..300 {
            let mut bad = bytes.clone();
            for _ in 0..4 {
                state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let at = (state >> 8) as usize % bad.len();
                bad[at] ^= (state >> 24) as u8 | 1;
            }
            if let Ok(mut reader) = DeepReader::open(Cursor::new(bad)) {
                for y in 0..reader.header.height {
                    let _ = reader.read_line(y);
                }
            }
        }
        let flat = crate::output::encode_exr(
            &crate::film::Frame::zeroed(2, 2, &crate::film::AovSet::new([crate::film::Aov::Steps])),
            &crate::output::ExrMetadata::default(),
            &crate::output::ExrFormat::default(),
        )
        .unwrap();
        let err = DeepReader::open(Cursor::new(flat)).err().unwrap();
        assert!(err.to_string().contains("not a deep OpenEXR file"), "{err}");
    }
}
