//! Progress on stderr while rendering: bars for the frames of a sequence and
//! the tiles of the frame in flight when stderr is a terminal; otherwise
//! (a farm's log file) a plain line at most about once a second and after
//! the last frame; nothing at all with `--quiet`. Summary lines go through
//! here too so that they are silenced by `--quiet` and never tear a bar.

use std::cell::Cell;
use std::io::IsTerminal as _;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How often a log line may be written when stderr is not a terminal.
const LINE_INTERVAL: Duration = Duration::from_secs(1);

enum Display {
    Quiet,
    Lines,
    Bars(MultiProgress),
}

/// One render's progress (a still or a sequence). Methods take `&self` so
/// the tile and frame callbacks of `sequence::render` can share it.
pub struct Progress {
    display: Display,
    started: Instant,
    last_line: Cell<Instant>,
    frames: Option<ProgressBar>,
    tiles: Option<ProgressBar>,
    sequence: bool,
    frame_count: usize,
    frames_done: Cell<usize>,
}

impl Progress {
    /// Progress for `frame_count` frames; `sequence` says whether to count
    /// frames at all (a still only has tiles).
    pub fn new(quiet: bool, frame_count: usize, sequence: bool) -> anyhow::Result<Self> {
        let display = if quiet {
            Display::Quiet
        } else if std::io::stderr().is_terminal() {
            Display::Bars(MultiProgress::with_draw_target(ProgressDrawTarget::stderr()))
        } else {
            Display::Lines
        };
        let mut progress = Self {
            display,
            started: Instant::now(),
            last_line: Cell::new(Instant::now()),
            frames: None,
            tiles: None,
            sequence,
            frame_count,
            frames_done: Cell::new(0),
        };
        if let Display::Bars(multi) = &progress.display {
            if sequence {
                let style = ProgressStyle::with_template(
                    "vkmarch: [{bar:30}] {pos}/{len} frames, {per_sec}, ETA {eta}",
                )?
                .progress_chars("=> ");
                progress.frames =
                    Some(multi.add(ProgressBar::new(frame_count as u64).with_style(style)));
            }
            let style = ProgressStyle::with_template(
                "vkmarch: [{bar:30}] {pos}/{len} tiles, {per_sec}, ETA {eta}",
            )?
            .progress_chars("=> ");
            progress.tiles = Some(multi.add(ProgressBar::new(0).with_style(style)));
        }
        Ok(progress)
    }

    /// Whether a throttled log line may be written now.
    fn line_due(&self) -> bool {
        if self.last_line.get().elapsed() < LINE_INTERVAL {
            return false;
        }
        self.last_line.set(Instant::now());
        true
    }

    /// `done` of `total` tiles of the frame in flight are finished.
    pub fn tile(&self, done: usize, total: usize) {
        match &self.display {
            Display::Quiet => {}
            Display::Bars(_) => {
                if let Some(bar) = &self.tiles {
                    if done <= 1 {
                        bar.reset();
                        bar.set_length(total as u64);
                    }
                    bar.set_position(done as u64);
                }
            }
            // One-tile frames say enough through their frame lines.
            Display::Lines if total > 1 && done < total && self.line_due() => {
                let frame = if self.sequence {
                    format!(
                        "frame {}/{}: ",
                        self.frames_done.get() + 1,
                        self.frame_count
                    )
                } else {
                    String::new()
                };
                eprintln!(
                    "vkmarch: {frame}tile {done}/{total} ({:.0}%)",
                    100.0 * done as f64 / total as f64
                );
            }
            Display::Lines => {}
        }
    }

    /// `done` of the frames are finished.
    pub fn frame(&self, done: usize) {
        self.frames_done.set(done);
        let total = self.frame_count;
        let elapsed = self.started.elapsed().as_secs_f64();
        let rate = done as f64 / elapsed.max(1e-9);
        let eta = total.saturating_sub(done) as f64 / rate.max(1e-9);
        match &self.display {
            Display::Quiet => {}
            Display::Bars(_) => {
                if let Some(bar) = &self.frames {
                    bar.set_position(done as u64);
                }
            }
            Display::Lines if done == total || self.line_due() => {
                eprintln!(
                    "vkmarch: frame {done}/{total} ({:.0}%) {rate:.1} frames/s, ETA {eta:.0} s",
                    100.0 * done as f64 / total.max(1) as f64
                );
            }
            Display::Lines => {}
        }
    }

    /// A summary line, printed unless quiet.
    pub fn note(&self, line: &str) {
        match &self.display {
            Display::Quiet => {}
            Display::Lines => eprintln!("vkmarch: {line}"),
            Display::Bars(multi) => {
                if multi.println(format!("vkmarch: {line}")).is_err() {
                    eprintln!("vkmarch: {line}");
                }
            }
        }
    }

    /// Removes the bars; later notes print as plain lines.
    pub fn finish(&mut self) {
        for bar in [self.frames.take(), self.tiles.take()]
            .into_iter()
            .flatten()
        {
            bar.finish_and_clear();
        }
        if let Display::Bars(_) = self.display {
            self.display = Display::Lines;
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}
