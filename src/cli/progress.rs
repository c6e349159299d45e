//! Progress on stderr while rendering: bars for the frames of a sequence and
//! the tiles of the frame in flight when stderr is a terminal; otherwise
//! (a farm's log file) a plain line at most about once a second and after
//! the last frame; nothing at all with `--quiet`. Summary lines go through
//! here too so that they are silenced by `--quiet` and never tear a bar, and
//! so do the signal thread's notices ([`notice`]), printed above the bars.
//!
//! Rates and times read as `vkmarch::progress` words them; the time left is
//! its [`Eta`], estimated from the cost of the finished tiles and frames.

use std::cell::{Cell, RefCell};
use std::io::IsTerminal as _;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use vkmarch::progress::{duration, rate, Eta};

/// How often a log line may be written when stderr is not a terminal.
const LINE_INTERVAL: Duration = Duration::from_secs(1);

/// The bars on screen now, if any, for [`notice`] to print above.
static ON_SCREEN: Mutex<Option<MultiProgress>> = Mutex::new(None);

/// Prints `line` on stderr from any thread (the signal thread's "stopping
/// after the tile in flight"): above the bars while they are drawn, so they
/// neither draw over it nor stay behind on screen; a plain line otherwise.
pub fn notice(line: &str) {
    let bars = ON_SCREEN.lock().ok().and_then(|bars| bars.clone());
    match bars {
        Some(multi) if multi.println(line).is_ok() => {}
        _ => eprintln!("{line}"),
    }
}

/// Prints the library's `log` records — the validation layer's messages —
/// as `vulkan error (VALIDATION): …`, through [`notice`] so that they never
/// tear a bar.
struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        metadata.target() == vkmarch::vk::LOG_TARGET && metadata.level() <= log::Level::Warn
    }

    fn log(&self, record: &log::Record<'_>) {
        if self.enabled(record.metadata()) {
            let level = match record.level() {
                log::Level::Error => "error",
                _ => "warning",
            };
            notice(&format!("{} {level} {}", record.target(), record.args()));
        }
    }

    fn flush(&self) {}
}

/// Installs the logger that prints the validation layer's messages.
pub fn install_logger() {
    static LOGGER: StderrLogger = StderrLogger;
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
}

/// Clears the bars off the screen before the process exits without
/// unwinding (a second signal).
pub fn abandon() {
    let bars = ON_SCREEN.lock().ok().and_then(|mut bars| bars.take());
    if let Some(multi) = bars {
        let _ = multi.clear();
    }
}

/// Columns left free at the end of each bar: a Ctrl-C's echo ("^C") lands
/// there, on the bar's own line, which the next redraw clears.
const ECHO_ROOM: u16 = 2;

/// Stderr for the bars, a little narrower than the terminal. indicatif
/// fills each line to the width it is told and lets the terminal wrap; at
/// the true width the cursor then waits past the last column, so a "^C"
/// echoed there starts a line of its own and every later redraw clears one
/// line too low, leaving a bar behind and writing over the notices. Told
/// ECHO_ROOM columns less, this breaks the lines itself where indicatif
/// expects the wrap, and the cursor stays on the last bar's line.
#[derive(Debug)]
struct Narrowed {
    term: console::Term,
    /// Visible columns written on the current line.
    column: Mutex<usize>,
}

impl Narrowed {
    fn stderr() -> Self {
        Self {
            term: console::Term::buffered_stderr(),
            column: Mutex::new(0),
        }
    }

    fn set_column(&self, column: usize) {
        if let Ok(mut at) = self.column.lock() {
            *at = column;
        }
    }
}

impl indicatif::TermLike for Narrowed {
    fn width(&self) -> u16 {
        self.term.size().1.saturating_sub(ECHO_ROOM).max(1)
    }

    fn height(&self) -> u16 {
        self.term.size().0
    }

    fn move_cursor_up(&self, n: usize) -> std::io::Result<()> {
        self.term.move_cursor_up(n)
    }

    fn move_cursor_down(&self, n: usize) -> std::io::Result<()> {
        self.term.move_cursor_down(n)
    }

    fn move_cursor_right(&self, n: usize) -> std::io::Result<()> {
        self.set_column(self.column.lock().map_or(0, |c| *c) + n);
        self.term.move_cursor_right(n)
    }

    fn move_cursor_left(&self, n: usize) -> std::io::Result<()> {
        self.set_column(self.column.lock().map_or(0, |c| c.saturating_sub(n)));
        self.term.move_cursor_left(n)
    }

    fn write_line(&self, s: &str) -> std::io::Result<()> {
        self.write_str(s)?;
        self.set_column(0);
        self.term.write_str("\n")
    }

    fn write_str(&self, s: &str) -> std::io::Result<()> {
        let width = usize::from(indicatif::TermLike::width(self));
        let mut column = self.column.lock().map_or(0, |c| *c);
        let mut out = String::with_capacity(s.len() + 8);
        let mut chars = s.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '\x1b' => {
                    // An escape sequence takes no columns.
                    out.push(c);
                    if chars.next_if_eq(&'[').is_some() {
                        out.push('[');
                        for p in chars.by_ref() {
                            out.push(p);
                            if p.is_ascii_alphabetic() {
                                break;
                            }
                        }
                    }
                }
                '\r' | '\n' => {
                    column = 0;
                    out.push(c);
                }
                c => {
                    if column >= width {
                        out.push_str("\r\n");
                        column = 0;
                    }
                    out.push(c);
                    column += 1;
                }
            }
        }
        self.set_column(column);
        self.term.write_str(&out)
    }

    fn clear_line(&self) -> std::io::Result<()> {
        self.set_column(0);
        self.term.clear_line()
    }

    fn flush(&self) -> std::io::Result<()> {
        self.term.flush()
    }
}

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
    eta: RefCell<Eta>,
}

/// ", 1.85 frames/s, ETA 36.4 s" from a cost per `unit` and a time left.
fn rate_and_eta(each: Option<Duration>, unit: &str, left: Option<Duration>) -> String {
    let mut text = String::new();
    if let Some(rate) = each.and_then(|each| rate(1.0, each, unit)) {
        text.push_str(&format!(", {rate}"));
    }
    if let Some(left) = left {
        text.push_str(&format!(", ETA {}", duration(left)));
    }
    text
}

impl Progress {
    /// Progress for `frame_count` frames; `sequence` says whether to count
    /// frames at all (a still only has tiles).
    pub fn new(quiet: bool, frame_count: usize, sequence: bool) -> anyhow::Result<Self> {
        let display = if quiet {
            Display::Quiet
        } else if std::io::stderr().is_terminal() {
            Display::Bars(MultiProgress::with_draw_target(
                ProgressDrawTarget::term_like_with_hz(Box::new(Narrowed::stderr()), 20),
            ))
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
            eta: RefCell::new(Eta::new(if sequence { frame_count } else { 1 })),
        };
        if let Display::Bars(multi) = &progress.display {
            if sequence {
                let style =
                    ProgressStyle::with_template("vkmarch: [{bar:30}] {pos}/{len} frames{msg}")?
                        .progress_chars("=> ");
                progress.frames =
                    Some(multi.add(ProgressBar::new(frame_count as u64).with_style(style)));
            }
            let style = ProgressStyle::with_template("vkmarch: [{bar:30}] {pos}/{len} tiles{msg}")?
                .progress_chars("=> ");
            progress.tiles = Some(multi.add(ProgressBar::new(0).with_style(style)));
            if let Ok(mut on_screen) = ON_SCREEN.lock() {
                *on_screen = Some(multi.clone());
            }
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

    /// `done` of `total` tiles of the frame in flight are finished; 0 when
    /// they begin.
    pub fn tile(&self, done: usize, total: usize) {
        let now = self.started.elapsed();
        {
            let mut eta = self.eta.borrow_mut();
            if done == 0 {
                eta.tiles_began(now, total);
            } else {
                eta.tile(now, done, total);
            }
        }
        let eta = self.eta.borrow();
        match &self.display {
            Display::Quiet => {}
            Display::Bars(_) => {
                if let Some(bar) = &self.tiles {
                    if done == 0 || bar.length() != Some(total as u64) {
                        bar.reset();
                        bar.set_length(total as u64);
                    }
                    bar.set_position(done as u64);
                    bar.set_message(rate_and_eta(eta.per_tile(), "tile", eta.frame_left()));
                }
                if let Some(bar) = &self.frames {
                    bar.set_message(rate_and_eta(eta.per_frame(), "frame", eta.left()));
                }
            }
            // One-tile frames say enough through their frame lines.
            Display::Lines if total > 1 && done > 0 && done < total && self.line_due() => {
                let frame = if self.sequence {
                    format!(
                        "frame {}/{}: ",
                        self.frames_done.get() + 1,
                        self.frame_count
                    )
                } else {
                    String::new()
                };
                let left = if self.sequence {
                    eta.frame_left()
                } else {
                    eta.left()
                };
                let left =
                    left.map_or_else(String::new, |left| format!(", ETA {}", duration(left)));
                eprintln!(
                    "vkmarch: {frame}tile {done}/{total} ({:.0}%){left}",
                    100.0 * done as f64 / total as f64
                );
            }
            Display::Lines => {}
        }
    }

    /// `done` of the frames are finished.
    pub fn frame(&self, done: usize) {
        self.frames_done.set(done);
        self.eta.borrow_mut().frame(self.started.elapsed(), done);
        let eta = self.eta.borrow();
        let total = self.frame_count;
        match &self.display {
            Display::Quiet => {}
            Display::Bars(_) => {
                if let Some(bar) = &self.frames {
                    bar.set_position(done as u64);
                    bar.set_message(rate_and_eta(eta.per_frame(), "frame", eta.left()));
                }
            }
            Display::Lines if done == total || self.line_due() => {
                let rate = eta
                    .per_frame()
                    .and_then(|each| rate(1.0, each, "frame"))
                    .map_or_else(String::new, |rate| format!(" {rate},"));
                let left = eta.left().map_or_else(String::new, duration);
                eprintln!(
                    "vkmarch: frame {done}/{total} ({:.0}%){rate} ETA {left}",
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

    /// Removes the bars from the screen, finished or abandoned; later notes
    /// print as plain lines.
    pub fn finish(&mut self) {
        if let Display::Bars(multi) = &self.display {
            if let Ok(mut on_screen) = ON_SCREEN.lock() {
                *on_screen = None;
            }
            for bar in [self.frames.take(), self.tiles.take()]
                .into_iter()
                .flatten()
            {
                bar.finish_and_clear();
            }
            let _ = multi.clear();
            self.display = Display::Lines;
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}
