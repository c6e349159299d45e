//! Single-part scanline EXR with every AOV as `layer.channel`s: float32, or
//! half for the beauty and normals on request, in the compression asked for.

use std::io::Cursor;

use exr::prelude::*;
use std::result::Result;

use super::OutputError;
use crate::film::{Aov, Frame};

/// The EXR compressions `--exr-compression` offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ExrCompression {
    None,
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
    fn codec(self) -> Compression {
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
    pub compression: ExrCompression,
    /// AOVs stored as 16-bit half floats; only `HALF_AOVS` may be.
    pub half: Vec<Aov>,
}

/// The AOVs whose precision is a matter of taste: every other channel is
/// data (counts, ids, positions) and stays float32.
pub const HALF_AOVS: [Aov; 2] = [Aov::Beauty, Aov::Normal];

/// Header attributes beside the pixels.
#[derive(Debug, Clone, Default)]
pub struct ExrMetadata {
    /// Wall time of the render, written as `renderTimeSeconds` (as pbrt does).
    pub render_seconds: f32,
    /// Further `vkmarch/<name>` text attributes (settings, device, scene).
    pub attributes: Vec<(String, String)>,
    /// OpenEXR's standard `worldToCamera` and `worldToNDC`, 16 floats each
    /// in OpenEXR's (row-vector) order.
    pub world_to_camera: Option<[f32; 16]>,
    pub world_to_ndc: Option<[f32; 16]>,
    /// Text attributes under their own names, such as Cryptomatte's.
    pub named_text: Vec<(String, String)>,
}

/// Encodes `frame` as an EXR file in memory (increasing Y).
pub fn encode_exr(
    frame: &Frame,
    metadata: &ExrMetadata,
    format: &ExrFormat,
) -> Result<Vec<u8>, OutputError> {
    let size = (frame.width as usize, frame.height as usize);
    let mut channels: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    for layer in &frame.layers {
        for (name, samples) in layer.aov.channels().iter().zip(&layer.channels) {
            let samples = if format.half.contains(&layer.aov) {
                FlatSamples::F16(samples.iter().map(|v| f16::from_f32(*v)).collect())
            } else {
                FlatSamples::F32(samples.clone())
            };
            channels.push(AnyChannel::new(*name, samples));
        }
    }
    let mut attributes = LayerAttributes {
        software_name: Some(Text::from(
            format!("vkmarch {}", env!("CARGO_PKG_VERSION")).as_str(),
        )),
        ..LayerAttributes::default()
    };
    attributes.other.insert(
        Text::from("renderTimeSeconds"),
        AttributeValue::F32(metadata.render_seconds),
    );
    for (name, value) in &metadata.attributes {
        attributes.other.insert(
            Text::from(format!("vkmarch/{name}").as_str()),
            AttributeValue::Text(Text::from(value.as_str())),
        );
    }
    for (name, value) in &metadata.named_text {
        attributes.other.insert(
            Text::from(name.as_str()),
            AttributeValue::Text(Text::from(value.as_str())),
        );
    }
    attributes.layer_position = Vec2(frame.origin.0 as i32, frame.origin.1 as i32);
    attributes.world_to_camera = metadata.world_to_camera;
    attributes.world_to_normalized_device = metadata.world_to_ndc;
    let encoding = Encoding {
        compression: format.compression.codec(),
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let layer = Layer::new(size, attributes, encoding, AnyChannels::sort(channels));
    // A region render is the data window inside the whole image's display
    // window, so parts from many machines line up in any EXR tool.
    let display = IntegerBounds::new((0, 0), (frame.display.0 as usize, frame.display.1 as usize));
    let image = Image::new(ImageAttributes::new(display), layer);
    let mut bytes = Vec::new();
    image.write().to_buffered(Cursor::new(&mut bytes))?;
    Ok(bytes)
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
    fn channels_and_attributes_read_back() {
        let mut frame = Frame::zeroed(3, 2, &AovSet::new([Aov::Beauty, Aov::Steps]));
        frame.layer_mut(Aov::Steps).unwrap().channels[0] = vec![1.0, 2.0, 3.0, 4.0, 5.0, 32.0];
        frame.layer_mut(Aov::Beauty).unwrap().channels[3][4] = 1.0;
        let metadata = ExrMetadata {
            render_seconds: 0.5,
            attributes: vec![("maxSteps".into(), "32".into())],
            world_to_camera: Some(std::array::from_fn(|i| i as f32)),
            world_to_ndc: None,
            named_text: vec![],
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
            Some(&AttributeValue::Text(Text::from("32")))
        );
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
            Some(&AttributeValue::F32(0.5))
        );
    }
}
