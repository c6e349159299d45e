//! The images a render samples, uploaded once and held while the scene's
//! stay the same: the scene data of culled unions, heightfield values, the
//! environment and the material maps with their mip chains.

use super::*;

/// How long an image's upload (scene data, height images, the environment)
/// may take, whatever `--timeout` says of a tile.
pub(super) const UPLOAD_TIMEOUT: Duration = Duration::from_secs(60);

/// The width and height of an image holding `count` texels in rows of at
/// most `row`.
pub(super) fn rows_of(count: usize, row: usize) -> (usize, usize) {
    (count.min(row), count.div_ceil(row))
}

/// Uploads a material map as `R16G16B16A16_SFLOAT` with its full mip
/// chain, made as `chain` says (by the host, or blitted on the device from
/// level 0 alone), waited for up to `timeout`: what a renderer does with
/// each map a scene names.
pub fn upload_texture(
    device: &Arc<Device>,
    texture: &Texture,
    chain: MipChain,
    timeout: Duration,
) -> Result<Arc<SampledImage>, VkError> {
    let given = match chain {
        MipChain::Uploaded => texture.level_count(),
        MipChain::Blitted => 1,
    };
    let bytes: Vec<Vec<u8>> = (0..given).map(|i| texture.level(i).half_bytes()).collect();
    let levels: Vec<ImageLevel<'_>> = bytes
        .iter()
        .enumerate()
        .map(|(i, texels)| ImageLevel {
            width: texture.level(i).width,
            height: texture.level(i).height,
            texels,
        })
        .collect();
    let format = vk::Format::R16G16B16A16_SFLOAT;
    SampledImage::upload(device, format, 8, &levels, chain, timeout)
}

/// `R32G32B32A32_SFLOAT` texels as bytes.
fn vec4_bytes(texels: &[[f32; 4]]) -> Vec<u8> {
    texels
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

/// An upload's error, an unsupported image's beginning with `what` it was
/// for.
pub(super) fn with_purpose(err: VkError, what: &str) -> VkError {
    match err {
        VkError::Unsupported(why) => VkError::Unsupported(format!("{what}: {why}")),
        other => other,
    }
}

impl Renderer {
    /// Uploads one level of `width` x `height` texels of `format`
    /// (`texel_bytes` each, rows padded with zeros to whole rows), named
    /// `name`; an image the device cannot hold is an error that begins with
    /// what it was for.
    pub(super) fn upload_image(
        &self,
        format: vk::Format,
        texel_bytes: u64,
        (width, height): (usize, usize),
        mut bytes: Vec<u8>,
        what: &str,
        name: &str,
    ) -> Result<Arc<SampledImage>, RenderError> {
        bytes.resize(width * height * texel_bytes as usize, 0);
        let level = ImageLevel {
            width: width as u32,
            height: height as u32,
            texels: &bytes,
        };
        let image = SampledImage::upload(
            &self.device,
            format,
            texel_bytes,
            &[level],
            MipChain::Uploaded,
            self.upload_timeout(),
        )
        .map_err(|err| with_purpose(err, what))?;
        Ok(image.named(name))
    }

    /// A material map and its mip chain, as [`Self::upload_image`] names
    /// and fails.
    pub(super) fn upload_texture(
        &self,
        texture: &Texture,
        what: &str,
        name: &str,
    ) -> Result<Arc<SampledImage>, RenderError> {
        let image = upload_texture(
            &self.device,
            texture,
            self.options.mip_chain,
            self.upload_timeout(),
        )
        .map_err(|err| with_purpose(err, what))?;
        Ok(image.named(name))
    }

    /// `--timeout` bounds a tile's trace; an upload is no tile.
    pub(super) fn upload_timeout(&self) -> Duration {
        self.options.timeout.max(UPLOAD_TIMEOUT)
    }

    /// The scene-data image of `scene` (one texel for a scene without
    /// culled unions, which reads none), uploaded unless the last render's
    /// held the same texels.
    pub(super) fn scene_data(&mut self, scene: &Scene) -> Result<Arc<SampledImage>, RenderError> {
        let texels: &[[f32; 4]] = match scene.compiled.data.as_slice() {
            [] => &[[0.0; 4]],
            data => data,
        };
        if let Some((image, held)) = &self.scene_data {
            if held.as_slice() == texels {
                return Ok(Arc::clone(image));
            }
        }
        self.scene_data = None;
        let (width, height) = rows_of(texels.len(), DATA_WIDTH);
        let bytes = vec4_bytes(texels);
        let image = self.upload_image(
            vk::Format::R32G32B32A32_SFLOAT,
            16,
            (width, height),
            bytes,
            &format!(
                "the scene's culled unions need {} texels of scene data ({width}x{height})",
                texels.len()
            ),
            &format!("{} scene data", scene.source),
        )?;
        self.scene_data = Some((Arc::clone(&image), texels.to_vec()));
        Ok(image)
    }

    /// The heightfield-data image of `scene` (one texel for a scene without
    /// heightfields, which reads none), uploaded unless the last render's
    /// held the same values.
    pub(super) fn heights(&mut self, scene: &Scene) -> Result<Arc<SampledImage>, RenderError> {
        let values: &[f32] = match &*scene.compiled.heights {
            [] => &[0.0],
            values => values,
        };
        if let Some((image, held)) = &self.heights {
            if **held == *values {
                return Ok(Arc::clone(image));
            }
        }
        self.heights = None;
        let (width, height) = rows_of(values.len(), heightfield::DATA_WIDTH);
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let image = self.upload_image(
            vk::Format::R32_SFLOAT,
            4,
            (width, height),
            bytes,
            &format!(
                "the scene's heightfields need {} values of height data ({width}x{height})",
                values.len()
            ),
            &format!("{} heightfield data", scene.source),
        )?;
        self.heights = Some((Arc::clone(&image), Arc::from(values)));
        Ok(image)
    }

    /// The environment image of `scene` (one black texel without one),
    /// uploaded unless the last render's was made from the same.
    pub(super) fn environment(&mut self, scene: &Scene) -> Result<Arc<SampledImage>, RenderError> {
        let wanted = scene.environment().map(|(e, _)| Arc::clone(e));
        if let Some((image, held)) = &self.environment {
            let same = match (held, &wanted) {
                (None, None) => true,
                (Some(a), Some(b)) => Arc::ptr_eq(a, b) || a == b,
                _ => false,
            };
            if same {
                return Ok(Arc::clone(image));
            }
        }
        self.environment = None;
        let black = [[0.0f32; 4]];
        let (width, height, texels) = match &wanted {
            Some(e) => (e.width, e.height, e.texels.as_slice()),
            None => (1, 1, &black[..]),
        };
        let bytes = vec4_bytes(texels);
        let image = self.upload_image(
            vk::Format::R32G32B32A32_SFLOAT,
            16,
            (width as usize, height as usize),
            bytes,
            &format!("the scene's {width}x{height} environment"),
            &format!("{} environment", scene.source),
        )?;
        self.environment = Some((Arc::clone(&image), wanted));
        Ok(image)
    }

    /// The material-map array of `scene` ([`texture::MAX_MAPS`] images, a
    /// white texel for each the scene leaves unused), uploaded unless the
    /// last render's was made from the same maps.
    pub(super) fn material_maps(
        &mut self,
        scene: &Scene,
    ) -> Result<Vec<Arc<SampledImage>>, RenderError> {
        let wanted: Vec<Arc<Texture>> = scene
            .material_maps()
            .map(|map| Arc::clone(&map.texture))
            .collect();
        if let Some((images, held)) = &self.material_maps {
            let same = held.len() == wanted.len()
                && held
                    .iter()
                    .zip(&wanted)
                    .all(|(a, b)| Arc::ptr_eq(a, b) || a == b);
            if same {
                return Ok(images.clone());
            }
        }
        self.material_maps = None;
        let white = Texture::from_linear(1, 1, &[[1.0; 4]]).expect("white is a texel");
        let mut images = Vec::with_capacity(texture::MAX_MAPS);
        for (index, map) in scene.material_maps().enumerate() {
            let texture = &map.texture;
            images.push(self.upload_texture(
                texture,
                &format!(
                    "the material map {} ({}x{})",
                    map.name,
                    texture.width(),
                    texture.height()
                ),
                &format!("{} material map {index}", scene.source),
            )?);
        }
        if images.len() < texture::MAX_MAPS {
            let unused = self.upload_texture(
                &white,
                "an unused material map",
                &format!("{} unused material maps", scene.source),
            )?;
            images.resize(texture::MAX_MAPS, unused);
        }
        self.material_maps = Some((images.clone(), wanted));
        Ok(images)
    }
}
