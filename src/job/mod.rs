//! One render from scene to files: check every output path first, stream
//! each band of the render to one writer thread per file while the next band
//! traces, and only then move every output into place together, so a
//! failure at any point leaves no output file behind.

mod metadata;
mod stale;

pub use stale::Stale;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use std::io::BufWriter;

use crate::diagnostics::{Diagnostics, DiagnosticsTally, MarchSettings};
use crate::film::{Aov, AovSet, Frame};
use crate::job_field::{Field, PlanError};
use crate::march::MarchBand;
use crate::output::{
    self, write_exr, ExrFormat, ExrLayout, ExrMetadata, SequenceFrame, StagedFile,
};
use crate::render::{RenderOptions, Renderer, Tile, Traced};
use crate::scene::{Scene, Tracer};
use crate::stats::{DeepStats, RenderStats};
use crate::vk::{Device, DeviceSelector, Instance, InstanceOptions};
use crate::Error;
use metadata::{exr_metadata, scene_file_name, settings_metadata};
use stale::{header_difference, whole_png};

/// The most pixels an output that needs the whole frame may have (64 Mpix,
/// about 5 GiB with every AOV); everything else streams.
pub const WHOLE_FRAME_PIXELS: u64 = 64 * 1024 * 1024;

/// What to render and where the files go.
#[derive(Debug, Clone)]
pub struct RenderRequest {
    /// The scene, at the time to render.
    pub scene: Scene,
    /// The AOVs the EXR holds (the views and the contact sheet draw from them).
    pub aovs: AovSet,
    /// The EXR file (for split AOVs, the base of each AOV's file name).
    pub exr: PathBuf,
    /// The beauty as PNG.
    pub png: Option<PathBuf>,
    /// Extra PNG views, written as `<base>.<aov>.png` beside the PNG (or EXR).
    pub png_views: Vec<Aov>,
    /// Each view's legend too, as `<base>.<aov>.legend.png` (`--png-legend`).
    pub png_legend: bool,
    /// The step-count views' range (`--heatmap-range`), on the contact sheet too.
    pub heatmap_range: output::HeatmapRange,
    /// Where to write the render statistics as JSON.
    pub stats: Option<PathBuf>,
    /// Compression and half-float channels of the EXR.
    pub exr_format: ExrFormat,
    /// One EXR per AOV, `<base>.<aov>.exr`, instead of one with them all.
    pub split_aovs: bool,
    /// Every AOV side by side in one labelled PNG.
    pub contact_sheet: Option<PathBuf>,
    /// Render only these pixels of the image (`--region`).
    pub region: Option<Tile>,
    /// The frame of a sequence this is, for the EXR's `framesPerSecond`
    /// and `timeCode`; `None` for a still.
    pub frame: Option<SequenceFrame>,
    /// The [`UserKernel::content_hash`](crate::render::UserKernel::content_hash)
    /// of the user kernel the renderer traces with (`--kernel`, `--spirv`),
    /// which the EXR records as `vkmarch/userKernelHash`; `None` for
    /// shaders/trace.wgsl.
    pub user_kernel_hash: Option<String>,
}

impl RenderRequest {
    /// `aovs` of `scene` into the EXR at `exr` and nothing else, in the
    /// default format; the other outputs are fields to set.
    pub fn new(scene: Scene, aovs: AovSet, exr: PathBuf) -> Self {
        Self {
            scene,
            aovs,
            exr,
            png: None,
            png_views: Vec::new(),
            png_legend: false,
            heatmap_range: output::HeatmapRange::Auto,
            stats: None,
            exr_format: ExrFormat::default(),
            split_aovs: false,
            contact_sheet: None,
            region: None,
            frame: None,
            user_kernel_hash: None,
        }
    }

    /// Where the PNG view of `aov` goes.
    pub fn view_path(&self, aov: Aov) -> PathBuf {
        let base = self.png.as_deref().unwrap_or(&self.exr);
        let stem = base
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        base.with_file_name(format!("{stem}.{}.png", aov.name()))
    }

    /// Where the legend of the view of `aov` goes (`--png-legend`).
    pub fn legend_path(&self, aov: Aov) -> PathBuf {
        let view = self.view_path(aov);
        view.with_extension("legend.png")
    }

    /// The PNG views and, with `--png-legend`, their legends.
    fn view_files(&self) -> Vec<PathBuf> {
        self.png_views
            .iter()
            .flat_map(|aov| {
                let legend = self.png_legend.then(|| self.legend_path(*aov));
                std::iter::once(self.view_path(*aov)).chain(legend)
            })
            .collect()
    }

    /// What the views and the contact sheet need besides the frame.
    pub fn view_settings(&self) -> output::ViewSettings {
        output::ViewSettings {
            heatmap_range: self.heatmap_range,
            miss_depth: self.scene.file.render.miss_depth,
            objects: self.scene.compiled.objects.clone(),
        }
    }

    /// The EXR files and the AOVs each holds.
    pub fn exr_files(&self) -> Vec<(PathBuf, Option<Aov>)> {
        if !self.split_aovs {
            return vec![(self.exr.clone(), None)];
        }
        let stem = self
            .exr
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        self.aovs
            .iter()
            .map(|aov| {
                let name = format!("{stem}.{}.exr", aov.name());
                (self.exr.with_file_name(name), Some(aov))
            })
            .collect()
    }

    /// The deep march file, the scene's `output.deep` (which `--deep`
    /// sets): it asks the kernel to log every beauty sample's march.
    pub fn deep(&self) -> Option<&Path> {
        self.scene.deep_output()
    }

    /// Every file the request will write.
    pub fn output_paths(&self) -> Vec<PathBuf> {
        self.outputs_by_field()
            .into_iter()
            .map(|(_, p)| p)
            .collect()
    }

    /// Every file the request will write, with the field that asks for it.
    pub(crate) fn outputs_by_field(&self) -> Vec<(Field, PathBuf)> {
        let mut paths: Vec<(Field, PathBuf)> = self
            .exr_files()
            .into_iter()
            .map(|(p, _)| (Field::Output, p))
            .collect();
        paths.extend(self.deep().map(|p| (Field::Deep, p.to_owned())));
        paths.extend(self.png.clone().map(|p| (Field::Png, p)));
        paths.extend(self.view_files().into_iter().map(|p| (Field::PngAov, p)));
        paths.extend(self.contact_sheet.clone().map(|p| (Field::ContactSheet, p)));
        paths.extend(self.stats.clone().map(|p| (Field::Stats, p)));
        paths
    }

    /// Whether the files this request would write exist and were rendered
    /// from the same scene with the same settings, so `--skip-existing` may
    /// keep them; otherwise why not. Each EXR's header must record the same
    /// scene hash (the scene file and its WGSL files), vkmarch version, size,
    /// region, channels (AOVs, half), compression, frame rate and every
    /// `vkmarch/*` setting (tracer, steps, samples, time, PNG exposure and
    /// tone curve...) but the device, and be whole; so must the deep march
    /// file's, with its own channels. PNGs and the stats JSON
    /// record no settings: they are written and renamed into place with the
    /// EXR, which vouches for them; each must still be a whole PNG (or a
    /// JSON naming the same outputs).
    pub fn up_to_date(&self) -> Result<(), Stale> {
        let name = |path: &Path| path.display().to_string();
        for path in self.output_paths() {
            if !path.is_file() {
                return Err(Stale::Missing(name(&path)));
            }
        }
        let metadata = settings_metadata(self);
        let region = self.region_or_whole();
        for (path, only) in self.exr_files() {
            let layout = self.exr_layout(region, only);
            let want = output::RecordedHeader::of(&layout, &metadata, &self.exr_format);
            let found = output::RecordedHeader::read(&path)
                .map_err(|why| Stale::Unreadable(format!("{} {why}", name(&path))))?;
            if let Some(what) = header_difference(&want, &found) {
                return Err(Stale::Differs(format!("{}: {what}", name(&path))));
            }
        }
        if let (Some(path), Some(compression)) = (self.deep(), self.deep_compression()) {
            let layout = self.exr_layout(region, None);
            let want = output::RecordedHeader::of_deep(&layout, &metadata, compression);
            let found = output::RecordedHeader::read_deep(path)
                .map_err(|why| Stale::Unreadable(format!("{} {why}", name(path))))?;
            if let Some(what) = header_difference(&want, &found) {
                return Err(Stale::Differs(format!("{}: {what}", name(path))));
            }
        }
        let pngs = self
            .png
            .iter()
            .cloned()
            .chain(self.view_files())
            .chain(self.contact_sheet.iter().cloned());
        for path in pngs {
            whole_png(&path).map_err(|why| Stale::Unreadable(format!("{} {why}", name(&path))))?;
        }
        if let Some(path) = &self.stats {
            let outputs: Vec<String> = self.output_paths().iter().map(|p| name(p)).collect();
            let json: Option<serde_json::Value> = std::fs::read(path)
                .ok()
                .and_then(|bytes| serde_json::from_slice(&bytes).ok());
            if json.as_ref().and_then(|j| j.get("outputs")) != Some(&serde_json::json!(outputs)) {
                return Err(Stale::Unreadable(format!(
                    "{} is not the stats of these outputs",
                    name(path)
                )));
            }
        }
        Ok(())
    }

    /// The pixels to render: `--region`, or the whole image.
    pub fn region_or_whole(&self) -> Tile {
        self.region.unwrap_or(Tile {
            x: 0,
            y: 0,
            width: self.scene.width(),
            height: self.scene.height(),
        })
    }

    /// The layout of the EXR of `region` holding `only` that AOV, or all.
    fn exr_layout(&self, region: Tile, only: Option<Aov>) -> ExrLayout {
        ExrLayout {
            width: region.width,
            height: region.height,
            origin: (region.x, region.y),
            display: (self.scene.width(), self.scene.height()),
            aovs: self
                .aovs
                .iter()
                .filter(|a| only.is_none_or(|o| o == *a))
                .collect(),
        }
    }

    /// The AOVs traced for it: its own and those the diagnostics read
    /// ([`crate::diagnostics::LINT_AOVS`]), which reach the lint and the
    /// views' masks but no file, so every render gets the lint whatever AOVs
    /// it writes. With a user's kernel, only the first plane's (which every
    /// kernel writes) are added.
    pub fn traced_aovs(&self, user_kernel: bool) -> AovSet {
        let lint = crate::diagnostics::LINT_AOVS
            .into_iter()
            .filter(|aov| !user_kernel || aov.spec().group == 0);
        AovSet::new(self.aovs.iter().chain(lint))
    }

    /// An empty frame of `region` with every AOV, for the outputs that
    /// need the whole frame, and the termination codes (traced whether
    /// asked for or not), which the views mask misses and rays out of
    /// steps by.
    fn whole_frame(&self, region: Tile) -> Frame {
        let aovs = AovSet::new(self.aovs.iter().chain([Aov::Termination]));
        let mut frame = Frame::zeroed(region.width, region.height, &aovs);
        frame.origin = (region.x, region.y);
        frame.display = (self.scene.width(), self.scene.height());
        frame
    }

    /// Whether an output needs the whole frame in memory: the PNG views
    /// other than the beauty, and the contact sheet.
    pub fn needs_whole_frame(&self) -> bool {
        !self.png_views.is_empty() || self.contact_sheet.is_some()
    }

    /// Checks settings and output paths without touching the GPU; an
    /// error names the field of the render job at fault.
    pub fn check(&self) -> Result<(), PlanError> {
        self.check_aovs()?;
        self.check_half()?;
        self.check_views()?;
        self.check_deep()?;
        self.check_outputs()
    }

    /// A deep output's codec: OpenEXR's deep data takes three of them.
    fn check_deep(&self) -> Result<(), PlanError> {
        if self.deep().is_some() && self.deep_compression().is_none() {
            return Err(PlanError::conflict(
                Field::ExrCompression,
                Field::Deep,
                "the deep file shares the flat one's codec, and the OpenEXR library reads deep data compressed with none, rle or zips only; pick one of those",
            ));
        }
        Ok(())
    }

    /// The deep file's codec: the flat file's, where deep data may use it.
    fn deep_compression(&self) -> Option<output::DeepCompression> {
        output::deep_compression(self.exr_format.compression)
    }

    /// The AOVs, and the pixels: the region, and the outputs' memory.
    fn check_aovs(&self) -> Result<(), PlanError> {
        if self.aovs.is_empty() {
            return Err(PlanError::sentence(Field::Aov, "--aov names no AOV".into()));
        }
        if self.png.is_some() && !self.aovs.contains(Aov::Beauty) {
            return Err(PlanError::sentence(
                Field::Png,
                "--png writes the beauty, which --aov leaves out; add beauty to --aov".into(),
            ));
        }
        if let Some(region) = self.region {
            let (width, height) = (self.scene.width(), self.scene.height());
            if region.width == 0
                || region.height == 0
                || region.x + region.width > width
                || region.y + region.height > height
            {
                return Err(PlanError::invalid(
                    Field::Region,
                    format!(
                        "{},{},{},{} is not a non-empty part of the {width}x{height} image",
                        region.x,
                        region.y,
                        region.x + region.width,
                        region.y + region.height
                    ),
                ));
            }
        }
        let pixels = self.region.map_or_else(
            || u64::from(self.scene.width()) * u64::from(self.scene.height()),
            |r| u64::from(r.width) * u64::from(r.height),
        );
        if self.needs_whole_frame() && pixels > WHOLE_FRAME_PIXELS {
            let field = if self.contact_sheet.is_some() {
                Field::ContactSheet
            } else {
                Field::PngAov
            };
            return Err(PlanError::invalid(
                field,
                format!("needs the whole frame in memory, and {pixels} pixels is more than the {WHOLE_FRAME_PIXELS} allowed; render it with --region in parts, or leave it out (the EXR and the beauty PNG stream)"),
            ));
        }
        Ok(())
    }

    /// The AOVs stored as half floats.
    fn check_half(&self) -> Result<(), PlanError> {
        for aov in &self.exr_format.half {
            if !output::HALF_AOVS.contains(aov) {
                return Err(PlanError::invalid(
                    Field::Half,
                    format!(
                        "{aov} is data and stays float32; only {} can be half",
                        output::HALF_AOVS.map(Aov::name).join(" and ")
                    ),
                ));
            }
            if !self.aovs.contains(*aov) {
                return Err(PlanError::sentence(
                    Field::Half,
                    format!("--half {aov}: the {aov} AOV is not being written (see --aov)"),
                ));
            }
        }
        Ok(())
    }

    /// The PNG views and their legends.
    fn check_views(&self) -> Result<(), PlanError> {
        if self.png_legend && self.png_views.is_empty() {
            return Err(PlanError::sentence(
                Field::PngLegend,
                "--png-legend writes the legends of the --png-aov views, and none is asked for"
                    .into(),
            ));
        }
        for aov in &self.png_views {
            if !output::views::has_view(*aov) {
                return Err(PlanError::invalid(
                    Field::PngAov,
                    format!(
                        "there is no PNG view of {aov}; the views are: {}",
                        output::views::view_names()
                    ),
                ));
            }
            if !self.aovs.contains(*aov) {
                return Err(PlanError::sentence(
                    Field::PngAov,
                    format!("--png-aov {aov} needs the {aov} AOV, which --aov leaves out"),
                ));
            }
        }
        Ok(())
    }

    /// Every output path: named once, writable, with its format's extension.
    fn check_outputs(&self) -> Result<(), PlanError> {
        let paths = self.outputs_by_field();
        for (i, (field, path)) in paths.iter().enumerate() {
            if let Some((first, _)) = paths[..i].iter().find(|(_, p)| p == path) {
                return Err(PlanError::invalid(
                    *field,
                    format!(
                        "{} is named as two different outputs (also by {first})",
                        path.display()
                    ),
                ));
            }
            output::check_output_path(path).map_err(|err| PlanError::invalid(*field, err))?;
        }
        // Readers (Nuke, OIIO, browsers) go by the extension: an EXR named
        // .png would be taken for a broken PNG.
        let formats = [
            (Field::Output, Some(&self.exr), "exr", "OpenEXR"),
            (
                Field::Deep,
                self.scene.file.output.deep.as_ref(),
                "exr",
                "a deep OpenEXR",
            ),
            (Field::Png, self.png.as_ref(), "png", "PNG"),
            (
                Field::ContactSheet,
                self.contact_sheet.as_ref(),
                "png",
                "PNG",
            ),
        ];
        for (field, path, extension, format) in formats {
            let Some(path) = path else { continue };
            let matches = path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case(extension));
            if !matches {
                return Err(PlanError::invalid(
                    field,
                    format!(
                        "{} must end in .{extension}: vkmarch writes {format} there",
                        path.display()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// An instance, a device and a renderer, made once and reused across renders.
pub struct Session {
    /// The renderer on the chosen device, with its pipeline cache.
    pub renderer: Renderer,
    /// The instance, for its validation counts.
    pub instance: Arc<Instance>,
    /// How long making the instance, the device and the renderer took.
    pub startup: Duration,
}

impl Session {
    /// Makes the instance with `instance_options`, picks the device
    /// `selector` names and makes a renderer on it with `render_options`.
    pub fn new(
        instance_options: &InstanceOptions,
        selector: &DeviceSelector,
        render_options: RenderOptions,
    ) -> Result<Self, Error> {
        let started = Instant::now();
        let instance = Instance::new(instance_options)?;
        let device = Device::new(
            Arc::clone(&instance),
            selector,
            render_options.device_memory_limit,
        )?;
        let renderer = Renderer::new(device, render_options)?;
        Ok(Self {
            renderer,
            instance,
            startup: started.elapsed(),
        })
    }

    fn check_validation(&self) -> Result<(), Error> {
        match self.instance.validation_errors() {
            0 => Ok(()),
            n => Err(Error::Validation(n)),
        }
    }

    /// Renders `request` and writes its files; returns the statistics.
    pub fn render_to_files(&mut self, request: &RenderRequest) -> Result<RenderStats, Error> {
        self.render_to_files_with(request, &mut |_, _| {})
    }

    /// As `render_to_files`, telling `on_tile` of each finished tile as
    /// (tiles done, tiles in the frame), and first as (0, tiles in the
    /// frame) when the tiles begin, after the kernel is ready.
    ///
    /// Each finished row of tiles goes at once to one writer thread per EXR
    /// (and one for the beauty PNG), which compress it while the GPU traces
    /// the next row, so the frame is never held whole; only the PNG views
    /// other than the beauty and the contact sheet, which need the whole
    /// frame, keep a copy of it.
    pub fn render_to_files_with(
        &mut self,
        request: &RenderRequest,
        on_tile: &mut dyn FnMut(usize, usize),
    ) -> Result<RenderStats, Error> {
        let started = Instant::now();
        request.check()?;
        let region = request.region_or_whole();
        let metadata = exr_metadata(request, self);
        let mut whole = request
            .needs_whole_frame()
            .then(|| request.whole_frame(region));
        let mut tally = DiagnosticsTally::new(MarchSettings::from(&request.scene));
        let (mut staged, streams) = StagedOutputs::create(request, region)?;
        let (traced, stream_encode, deep_samples) =
            self.trace_streaming(request, region, &metadata, streams, on_tile, |band| {
                tally.add(band);
                if let Some(frame) = &mut whole {
                    frame.paste_rows(band);
                }
            });
        let traced = traced?;
        self.check_validation()?;
        let encode_started = Instant::now();
        if let Some(frame) = &whole {
            staged
                .files
                .extend(encode_whole_frame_outputs(request, frame)?);
        }
        let encode = stream_encode + encode_started.elapsed();
        let diagnostics = tally.with_summary(&traced.summary).finish();
        let mut stats = self.stats(request, &traced, encode, diagnostics);
        stats.deep = request.deep().map(|path| {
            let pixels = u64::from(region.width) * u64::from(region.height);
            DeepStats {
                path: path.display().to_string(),
                samples: deep_samples,
                samples_per_pixel: deep_samples as f64 / pixels.max(1) as f64,
                bytes: staged.size_of(path),
                tile_log_mb: traced.march_log_tile_bytes as f64 / (1024.0 * 1024.0),
            }
        });
        if let Some(path) = &request.stats {
            stats.total_ms = millis(started.elapsed());
            let json = serde_json::to_vec_pretty(&stats).expect("stats serialise");
            staged.files.push(StagedFile::write(path, &json)?);
        }
        staged.commit()?;
        stats.total_ms = millis(started.elapsed());
        Ok(stats)
    }

    /// Traces `region` in bands, handing each to `on_band` and then to one
    /// writer thread per streamed file, which encode it while the next band
    /// traces; returns the trace's result, or the first writer failure, and
    /// the longest a writer was busy.
    fn trace_streaming(
        &mut self,
        request: &RenderRequest,
        region: Tile,
        metadata: &ExrMetadata,
        streams: Streams,
        on_tile: &mut dyn FnMut(usize, usize),
        mut on_band: impl FnMut(&Frame),
    ) -> (Result<Traced, Error>, Duration, u64) {
        let deep_samples = std::sync::atomic::AtomicU64::new(0);
        std::thread::scope(|scope| {
            let mut senders = Vec::new();
            let mut writers = Vec::new();
            let mut march_sender = None;
            if let Some((handle, path)) = streams.deep {
                let (sender, bands) = std::sync::mpsc::sync_channel::<Arc<MarchBand>>(1);
                march_sender = Some(sender);
                let header = output::deep_header(
                    &request.exr_layout(region, None),
                    metadata,
                    request
                        .deep_compression()
                        .expect("checked with the request"),
                    crate::cryptomatte::manifest(&request.scene.compiled.objects),
                );
                let settings = output::MarchSamples {
                    ids: request
                        .scene
                        .compiled
                        .objects
                        .iter()
                        .map(|name| crate::cryptomatte::name_hash(name))
                        .collect(),
                    max_distance: request.scene.file.render.max_distance,
                };
                let deep_samples = &deep_samples;
                writers.push(scope.spawn(move || {
                    let bands = Awaited::new(bands, region.height);
                    stream_into(handle, &path, bands, |out, bands| {
                        let samples = output::write_deep_march(out, header, &settings, bands)?;
                        deep_samples.store(samples, std::sync::atomic::Ordering::Relaxed);
                        Ok(())
                    })
                }));
            }
            for (layout, handle, path) in streams.exr_files {
                let (sender, bands) = std::sync::mpsc::sync_channel::<Arc<Frame>>(1);
                senders.push(sender);
                let format = &request.exr_format;
                writers.push(scope.spawn(move || {
                    let bands = Awaited::new(bands, region.height);
                    stream_into(handle, &path, bands, |out, bands| {
                        write_exr(out, &layout, metadata, format, bands)
                    })
                }));
            }
            if let Some((handle, path)) = streams.beauty_png {
                let (sender, bands) = std::sync::mpsc::sync_channel::<Arc<Frame>>(1);
                senders.push(sender);
                let settings = &request.scene.file.output;
                writers.push(scope.spawn(move || {
                    let bands = Awaited::new(bands, region.height);
                    let (width, height) = (region.width, region.height);
                    stream_into(handle, &path, bands, |out, bands| {
                        output::write_beauty_png(out, width, height, settings, bands)
                    })
                }));
            }
            let traced = self.renderer.render_strips(
                &request.scene,
                &request.traced_aovs(self.renderer.has_user_kernel()),
                region,
                on_tile,
                |band, march| {
                    on_band(&band);
                    // A writer that stopped has failed; its join says why.
                    for sender in &senders {
                        if sender.send(Arc::clone(&band)).is_err() {
                            return Err(Error::WriterStopped);
                        }
                    }
                    if let (Some(sender), Some(march)) = (&march_sender, march) {
                        if sender.send(Arc::new(march)).is_err() {
                            return Err(Error::WriterStopped);
                        }
                    }
                    Ok(())
                },
            );
            drop(senders);
            drop(march_sender);
            let (writer_error, encode) = join_writers(writers);
            let traced = match (traced, writer_error) {
                (Err(Error::WriterStopped), Some(err)) | (Ok(_), Some(err)) => Err(err),
                (traced, _) => traced,
            };
            let samples = deep_samples.load(std::sync::atomic::Ordering::Relaxed);
            (traced, encode, samples)
        })
    }

    fn stats(
        &self,
        request: &RenderRequest,
        traced: &Traced,
        encode: Duration,
        diagnostics: Diagnostics,
    ) -> RenderStats {
        let (summary, timings) = (&traced.summary, &traced.timings);
        let info = self.renderer.device().info();
        let render = &request.scene.file.render;
        let enhanced = render.tracer == Tracer::Enhanced;
        RenderStats {
            vkmarch_version: env!("CARGO_PKG_VERSION"),
            scene: scene_file_name(&request.scene),
            scene_path: request.scene.source.clone(),
            overrides: request.scene.overrides().to_vec(),
            width: request.scene.width(),
            height: request.scene.height(),
            device: info.name.clone(),
            driver: info.driver.clone(),
            tiles: timings.tiles,
            max_steps: request.scene.file.render.max_steps,
            lipschitz: request.scene.lipschitz(),
            compiler_lipschitz: request.scene.compiled.lipschitz,
            culled_unions: request.scene.compiled.culled.clone(),
            tracer: render.tracer.name(),
            over_relaxation: enhanced.then_some(render.over_relaxation),
            pixel_cone: enhanced.then_some(render.pixel_cone),
            startup_ms: millis(self.startup),
            kernel: kernel_name(traced.kernel.specialized),
            naga_ms: traced.kernel.compile.map(|(naga, _)| millis(naga)),
            pipeline_ms: traced.kernel.compile.map(|(_, pipeline)| millis(pipeline)),
            jit_ms: traced.kernel.first_dispatch.map(millis),
            gpu_ms: timings.gpu.map(millis),
            tile_gpu_ms: crate::stats::Spread::of_millis(&timings.tile_gpu),
            compute_invocations: timings.invocations,
            readback_ms: millis(timings.readback),
            peak_resident_mb: crate::stats::peak_resident_mb(),
            encode_ms: millis(encode),
            total_ms: 0.0,
            mean_steps: summary.mean_steps(),
            max_steps_used: summary.max_steps_used,
            hit_fraction: summary.hit_fraction(),
            out_of_steps_fraction: summary.out_of_steps_fraction(),
            diagnostics,
            outputs: request
                .output_paths()
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
            deep: None,
        }
    }
}

/// The files a render streams into as it traces: each EXR with its
/// layout, and the beauty PNG, each staged and opened.
struct Streams {
    exr_files: Vec<(ExrLayout, std::fs::File, PathBuf)>,
    deep: Option<(std::fs::File, PathBuf)>,
    beauty_png: Option<(std::fs::File, PathBuf)>,
}

/// Every output of a request, staged beside its destination, and the
/// folders made for them: dropped uncommitted, it removes both.
struct StagedOutputs {
    // Before the folders, so that it drops first: a failure removes the
    // temporaries, then the folders made for them.
    files: Vec<StagedFile>,
    folders: output::OutputFolders,
}

impl StagedOutputs {
    /// Makes the output folders and stages the EXRs and the beauty PNG,
    /// which the render streams into.
    fn create(request: &RenderRequest, region: Tile) -> Result<(Self, Streams), Error> {
        let folders =
            output::OutputFolders::create(request.output_paths().iter().map(PathBuf::as_path))?;
        let mut staged = Self {
            files: Vec::new(),
            folders,
        };
        let mut exr_files = Vec::new();
        for (path, aov) in request.exr_files() {
            let (file, handle) = StagedFile::create(&path)?;
            exr_files.push((request.exr_layout(region, aov), handle, path));
            staged.files.push(file);
        }
        let mut stage = |path: Option<&Path>| -> Result<_, Error> {
            let Some(path) = path else { return Ok(None) };
            let (file, handle) = StagedFile::create(path)?;
            staged.files.push(file);
            Ok(Some((handle, path.to_owned())))
        };
        let deep = stage(request.deep())?;
        let beauty_png = stage(request.png.as_deref())?;
        let streams = Streams {
            exr_files,
            deep,
            beauty_png,
        };
        Ok((staged, streams))
    }

    /// The bytes written so far to the staged file for `dest`; 0 if none.
    fn size_of(&self, dest: &Path) -> u64 {
        self.files
            .iter()
            .find(|file| file.dest() == dest)
            .map_or(0, StagedFile::bytes_written)
    }

    /// Moves every file into place, and keeps the folders.
    fn commit(self) -> Result<(), Error> {
        for file in self.files {
            file.commit()?;
        }
        self.folders.keep();
        Ok(())
    }
}

/// The PNG views (and legends) and the contact sheet, drawn from the
/// whole `frame` once it is traced, staged.
fn encode_whole_frame_outputs(
    request: &RenderRequest,
    frame: &Frame,
) -> Result<Vec<StagedFile>, Error> {
    let mut staged = Vec::new();
    let views = request.view_settings();
    for aov in &request.png_views {
        let (view, legend) = output::encode_view_png(frame, *aov, &views, request.png_legend)?;
        staged.push(StagedFile::write(&request.view_path(*aov), &view)?);
        if let Some(legend) = legend {
            staged.push(StagedFile::write(&request.legend_path(*aov), &legend)?);
        }
    }
    if let Some(path) = &request.contact_sheet {
        let settings = &request.scene.file.output;
        let sheet = output::encode_contact_sheet(frame, &request.aovs, settings, &views)?;
        staged.push(StagedFile::write(path, &sheet)?);
    }
    Ok(staged)
}

/// Waits for every writer; returns the failure to report, if any, and
/// the longest a writer was busy. A writer whose bands stopped coming
/// fails only because another writer (or the render) did: the first
/// failure of its own is the one to report, whichever thread it was on.
fn join_writers(
    writers: Vec<std::thread::ScopedJoinHandle<'_, Written>>,
) -> (Option<Error>, Duration) {
    let mut encode = Duration::ZERO;
    let (mut writer_error, mut starved_error) = (None, None);
    for writer in writers {
        let written = writer.join().expect("an output writer thread panicked");
        encode = encode.max(written.busy);
        if let Err(err) = written.result {
            let slot = if written.starved {
                &mut starved_error
            } else {
                &mut writer_error
            };
            slot.get_or_insert(err);
        }
    }
    (writer_error.or(starved_error), encode)
}

/// A writer's bands as they arrive, timing the waits between them, so
/// its busy time can be told apart from the time it spent waiting, and
/// counting their rows, so a writer whose bands stopped coming early can
/// be told from one that failed by itself.
struct Awaited<T> {
    bands: std::sync::mpsc::IntoIter<Arc<T>>,
    started: Instant,
    waiting: Duration,
    rows: u32,
    height: u32,
    ended: bool,
}

/// Streams `bands` into the staged `file` with `encode`, then syncs it;
/// errors name `path`.
fn stream_into<T: Rows>(
    file: std::fs::File,
    path: &Path,
    mut bands: Awaited<T>,
    encode: impl FnOnce(
        &mut BufWriter<output::SyncingAhead>,
        &mut Awaited<T>,
    ) -> Result<(), output::OutputError>,
) -> Written {
    let write = || {
        let mut out = BufWriter::new(output::SyncingAhead::new(file));
        encode(&mut out, &mut bands).map_err(|e| e.writing(path))?;
        out.into_inner()
            .map_err(|e| io_error(path, e.into_error()))?
            .finish()
            .map_err(|e| io_error(path, e))
    };
    let result = write();
    bands.finish(result)
}

/// What a writer thread did.
struct Written {
    result: Result<(), Error>,
    busy: Duration,
    /// Its bands ended before all its rows came.
    starved: bool,
}

/// A band of rows a writer receives.
trait Rows {
    fn rows(&self) -> u32;
}

impl Rows for Frame {
    fn rows(&self) -> u32 {
        self.height
    }
}

impl Rows for MarchBand {
    fn rows(&self) -> u32 {
        self.height
    }
}

impl<T: Rows> Awaited<T> {
    fn new(bands: std::sync::mpsc::Receiver<Arc<T>>, height: u32) -> Self {
        Self {
            bands: bands.into_iter(),
            started: Instant::now(),
            waiting: Duration::ZERO,
            rows: 0,
            height,
            ended: false,
        }
    }

    /// The writer's `result`, with its time since it started less the
    /// waits for bands.
    fn finish(self, result: Result<(), Error>) -> Written {
        Written {
            result,
            busy: self.started.elapsed().saturating_sub(self.waiting),
            starved: self.ended && self.rows < self.height,
        }
    }
}

impl<T: Rows> Iterator for Awaited<T> {
    type Item = Arc<T>;

    fn next(&mut self) -> Option<Self::Item> {
        let asked = Instant::now();
        let band = self.bands.next();
        self.waiting += asked.elapsed();
        match &band {
            Some(band) => self.rows += band.rows(),
            None => self.ended = true,
        }
        band
    }
}

fn io_error(path: &Path, source: std::io::Error) -> Error {
    Error::Output(output::OutputError::io(path, source))
}

/// How `--stats` and the EXR header name the kernel a render used.
fn kernel_name(specialized: bool) -> &'static str {
    if specialized {
        "specialized"
    } else {
        "generic"
    }
}

fn millis(duration: Duration) -> f64 {
    duration.as_secs_f64() * 1e3
}
