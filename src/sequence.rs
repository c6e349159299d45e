//! Image sequences: frame ranges as the command line writes them, output
//! paths whose `#` runs become the frame number, and the render request of
//! every frame, all built and checked before the first frame is rendered so
//! that bad input costs no render time. Frames differ only in parameter
//! values, so one `Session` renders them all with one compiled kernel (as
//! long as no animated value is one the compiler bakes into the code).

use std::collections::HashSet;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::job::{RenderRequest, Session};
use crate::job_field::{Field, PlanError};
use crate::output::SequenceFrame;
use crate::stats::RenderStats;
use crate::Error;

/// Frames rendered when no rate is given.
pub const DEFAULT_FPS: f32 = 24.0;

/// Most frames one sequence may have (69 minutes at 24 fps). Every frame's
/// request is built and checked before the first is rendered, which takes
/// time and memory for each, so `--frames 0..4294967295` must be refused
/// rather than planned for days.
pub const MAX_FRAMES: usize = 100_000;

/// Frames `start..end`, half-open as in Rust, every `step`th.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRange {
    /// The first frame.
    pub start: u32,
    /// One past the last frame.
    pub end: u32,
    /// Frames from one rendered to the next: 1 for every frame.
    pub step: u32,
}

/// Why a `--frames` value was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct FrameRangeError(String);

impl FromStr for FrameRange {
    type Err = FrameRangeError;

    /// `A..B` (half-open), `A..=B` (inclusive) or a single frame `N`;
    /// either range with `:S` renders every S-th frame from A.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let number = |s: &str| {
            s.trim().parse::<u32>().map_err(|_| {
                FrameRangeError(format!(
                    "expected A..B, A..=B or N with whole frame numbers, and :S for every S-th frame (0..24:2), got {text:?}"
                ))
            })
        };
        let whole = text;
        let (text, step) = match text.split_once(':') {
            Some((range, step)) if range.contains("..") => {
                let step = number(step)?;
                if step == 0 {
                    return Err(FrameRangeError(format!(
                        "{whole}: the step must be at least 1 frame"
                    )));
                }
                (range, step)
            }
            Some(_) => return Err(number("x").unwrap_err()),
            None => (text, 1),
        };
        let (start, end) = if let Some((a, b)) = text.split_once("..=") {
            let (start, last) = (number(a)?, number(b)?);
            let end = last.checked_add(1).ok_or_else(|| {
                FrameRangeError(format!("frame {last} is past the last frame number"))
            })?;
            (start, end)
        } else if let Some((a, b)) = text.split_once("..") {
            (number(a)?, number(b)?)
        } else {
            let frame = number(text)?;
            (frame, frame.saturating_add(1))
        };
        if end <= start {
            return Err(FrameRangeError(format!(
                "{whole} has no frames: the end must be past the start (A..B excludes B)"
            )));
        }
        Ok(Self { start, end, step })
    }
}

impl fmt::Display for FrameRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.frames().next_back() {
            Some(last) if self.step > 1 => write!(f, "{}..={last}:{}", self.start, self.step),
            _ => write!(f, "{}..{}", self.start, self.end),
        }
    }
}

impl FrameRange {
    /// The frame numbers, in order.
    pub fn frames(&self) -> std::iter::StepBy<std::ops::Range<u32>> {
        (self.start..self.end).step_by(self.step.max(1) as usize)
    }
}

/// Seconds into the animation of `frame` at `fps` frames per second.
pub fn frame_time(frame: u32, fps: f32) -> f32 {
    frame as f32 / fps
}

/// Whether the file name of `path` has a `#` run for the frame number.
fn has_frame_number(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n.contains('#'))
}

/// `template` with each run of `#` in its file name replaced by `frame`,
/// zero-padded to the run's length (`out_####.exr` -> `out_0007.exr`).
fn frame_path(template: &Path, frame: u32) -> PathBuf {
    let Some(name) = template.file_name().and_then(|n| n.to_str()) else {
        return template.to_owned();
    };
    let mut expanded = String::with_capacity(name.len() + 4);
    let mut chars = name.chars().peekable();
    while let Some(c) = chars.next() {
        if c != '#' {
            expanded.push(c);
            continue;
        }
        let mut width = 1;
        while chars.next_if_eq(&'#').is_some() {
            width += 1;
        }
        expanded.push_str(&format!("{frame:0width$}"));
    }
    template.with_file_name(expanded)
}

/// One frame of a sequence and what rendering it writes.
#[derive(Debug, Clone)]
pub struct FrameRequest {
    /// The frame number.
    pub frame: u32,
    /// The scene at that frame's time and the files it writes.
    pub request: RenderRequest,
}

/// The requests of `frames` at `fps`: `template`'s scene at each frame's
/// time and its output paths with the frame number. Every frame's scene is
/// evaluated and every path checked here, before anything is rendered; an
/// error names the field of the render job at fault.
pub fn frame_requests(
    template: &RenderRequest,
    frames: FrameRange,
    fps: f32,
) -> Result<Vec<FrameRequest>, PlanError> {
    check_sequence(template, frames, fps)?;
    let mut seen = HashSet::new();
    frames
        .frames()
        .map(|frame| {
            let request = frame_request(template, frame, fps)?;
            request.check()?;
            for (field, path) in request.outputs_by_field() {
                if !seen.insert(path.clone()) {
                    return Err(PlanError::sentence(
                        field,
                        format!(
                            "frame {frame} would overwrite {}, written by an earlier frame",
                            path.display()
                        ),
                    ));
                }
            }
            Ok(FrameRequest { frame, request })
        })
        .collect()
}

/// The rate, the number of frames and, for more than one, a frame number
/// in every output's name.
fn check_sequence(template: &RenderRequest, frames: FrameRange, fps: f32) -> Result<(), PlanError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(PlanError::invalid(
            Field::Fps,
            format!("must be a positive number of frames per second, got {fps}"),
        ));
    }
    let count = frames.frames().len();
    if count > MAX_FRAMES {
        return Err(PlanError::invalid(
            Field::Frames,
            format!("{frames} is {count} frames; at most {MAX_FRAMES} are rendered by one run (split the range, e.g. between --shard runs of smaller ranges)"),
        ));
    }
    if count > 1 {
        let deep = template.deep().map(Path::to_path_buf);
        let outputs = [
            (Field::Output, Some(&template.exr)),
            (Field::Deep, deep.as_ref()),
            (Field::Png, template.png.as_ref()),
            (Field::Stats, template.stats.as_ref()),
        ];
        for (field, path) in outputs {
            if let Some(path) = path.filter(|p| !has_frame_number(p)) {
                let stem = path
                    .file_stem()
                    .map_or_else(|| "out".into(), |stem| stem.to_string_lossy().into_owned());
                let example = match path.extension() {
                    Some(ext) => format!("{stem}_####.{}", ext.to_string_lossy()),
                    None => format!("{stem}_####"),
                };
                return Err(PlanError::invalid(
                    field,
                    format!(
                        "{count} frames would all write {}; put a run of # in the file name for the frame number, e.g. {example}",
                        path.display()
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// `template` as frame `frame` at `fps`: the scene at its time, the frame
/// number in the output paths.
fn frame_request(
    template: &RenderRequest,
    frame: u32,
    fps: f32,
) -> Result<RenderRequest, PlanError> {
    let scene = template
        .scene
        .at_time(frame_time(frame, fps))
        .map_err(|error| PlanError::Scene {
            field: Field::Frames,
            error,
        })?;
    let scene = match template.deep() {
        Some(deep) => {
            let path = frame_path(deep, frame);
            let path =
                toml::Value::try_from(&path).map_err(|err| PlanError::invalid(Field::Deep, err))?;
            scene
                .with_values(&[("output.deep", path)])
                .map_err(|err| PlanError::invalid(Field::Deep, err.message))?
        }
        None => scene,
    };
    Ok(RenderRequest {
        scene,
        aovs: template.aovs.clone(),
        exr: frame_path(&template.exr, frame),
        png: template.png.as_deref().map(|p| frame_path(p, frame)),
        png_views: template.png_views.clone(),
        png_legend: template.png_legend,
        heatmap_range: template.heatmap_range,
        stats: template.stats.as_deref().map(|p| frame_path(p, frame)),
        exr_format: template.exr_format.clone(),
        split_aovs: template.split_aovs,
        contact_sheet: template
            .contact_sheet
            .as_deref()
            .map(|p| frame_path(p, frame)),
        region: template.region,
        frame: Some(SequenceFrame { number: frame, fps }),
        user_kernel_hash: template.user_kernel_hash.clone(),
    })
}

/// Renders `frames` in order in `session`, calling `on_tile` after each
/// tile with (tiles done, tiles in the frame) and `done` after each frame
/// with how many are done and that frame's statistics. A failure names its
/// frame; the frames before it stay written.
pub fn render(
    session: &mut Session,
    frames: &[FrameRequest],
    on_tile: &mut dyn FnMut(usize, usize),
    mut done: impl FnMut(usize, &FrameRequest, &RenderStats),
) -> Result<(), Error> {
    for (i, frame) in frames.iter().enumerate() {
        let stats = session
            .render_to_files_with(&frame.request, on_tile)
            .map_err(|source| Error::Frame {
                frame: frame.frame,
                time: frame.request.scene.time,
                source: Box::new(source),
            })?;
        done(i + 1, frame, &stats);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(text: &str) -> Result<(u32, u32), String> {
        text.parse::<FrameRange>()
            .map(|r| (r.start, r.end))
            .map_err(|e| e.to_string())
    }

    #[test]
    fn a_step_renders_every_nth_frame_from_the_start() {
        let frames =
            |text: &str| -> Vec<u32> { text.parse::<FrameRange>().unwrap().frames().collect() };
        assert_eq!(frames("0..24:6"), [0, 6, 12, 18]);
        assert_eq!(frames("0..=24:6"), [0, 6, 12, 18, 24]);
        assert_eq!(frames("3..10:3"), [3, 6, 9]);
        assert_eq!(frames("0..4:1"), [0, 1, 2, 3]);
        assert_eq!("0..24:2".parse::<FrameRange>().unwrap().frames().len(), 12);
        assert_eq!(
            "0..24:2".parse::<FrameRange>().unwrap().to_string(),
            "0..=22:2"
        );
        assert!(range("0..24:0").unwrap_err().contains("at least 1"));
        assert!(range("0..24:x").is_err());
        assert!(range("5:2").is_err());
    }

    #[test]
    fn ranges_parse_like_rust() {
        assert_eq!(range("0..120"), Ok((0, 120)));
        assert_eq!(range("3..=5"), Ok((3, 6)));
        assert_eq!(range("7"), Ok((7, 8)));
        assert_eq!(range(" 2 .. 4 "), Ok((2, 4)));
        assert!(range("5..2").unwrap_err().contains("no frames"));
        assert!(range("2..2").unwrap_err().contains("no frames"));
        assert!(range("-1..3").unwrap_err().contains("whole frame numbers"));
        assert!(range("a..b").is_err());
        assert!(range("").is_err());
        assert!(range("4294967295..=4294967295").is_err());
        assert_eq!("0..120".parse::<FrameRange>().unwrap().frames().len(), 120);
    }

    #[test]
    fn hashes_become_padded_frame_numbers() {
        let path = |t: &str, f| frame_path(Path::new(t), f).display().to_string();
        assert_eq!(path("out/f_####.exr", 7), "out/f_0007.exr");
        assert_eq!(path("f#.exr", 12), "f12.exr");
        assert_eq!(path("a##_b###.png", 5), "a05_b005.png");
        assert_eq!(path("f_##.exr", 12345), "f_12345.exr");
        assert_eq!(path("dir#/f.exr", 3), "dir#/f.exr");
        assert!(has_frame_number(Path::new("x/f_#.exr")));
        assert!(!has_frame_number(Path::new("x#/f.exr")));
    }

    #[test]
    fn frame_times_divide_by_the_rate() {
        assert_eq!(frame_time(12, 24.0), 0.5);
        assert_eq!(frame_time(0, 30.0), 0.0);
    }
}
