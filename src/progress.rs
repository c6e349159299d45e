//! The arithmetic and wording of progress output, apart from any terminal:
//! rates and times as people read them ("1.85 frames/s", "2.5 s/frame",
//! "36.4 s", "1 min 12 s", "850 ms"), and [`Eta`], which estimates the time
//! left of a still or a sequence from what its finished tiles and frames
//! cost. Times are passed in (as durations since the render began), so the
//! estimate is a pure function of the timings it was told.

use std::time::Duration;

/// `value` to about three significant digits, trailing zeros dropped:
/// 1.8461 -> "1.85", 36.441 -> "36.4", 47.0 -> "47", 1234.6 -> "1235".
pub fn significant(value: f64) -> String {
    if !value.is_finite() {
        return "?".into();
    }
    let magnitude = value.abs();
    let decimals = if magnitude >= 100.0 || magnitude == 0.0 {
        0
    } else {
        // Digits before the point (0 or less below 0.1).
        let before = magnitude.log10().floor() as i32 + 1;
        (3 - before).clamp(0, 6) as usize
    };
    let mut text = format!("{value:.decimals$}");
    if text.contains('.') {
        text = text.trim_end_matches('0').trim_end_matches('.').to_owned();
    }
    if text == "-0" {
        text = "0".into();
    }
    text
}

/// A duration as people read it: "850 ms", "8.5 ms", "36.4 s", "1 min 12 s",
/// "2 h 5 min".
pub fn duration(time: Duration) -> String {
    let seconds = time.as_secs_f64();
    if time.is_zero() {
        return "0 s".into();
    }
    // Rounded as shown first, so 59.97 s reads "1 min", never "60 s".
    if seconds < 1.0 {
        let ms = seconds * 1e3;
        if significant(ms).parse::<f64>().unwrap_or(ms) < 1000.0 {
            return format!("{} ms", significant(ms));
        }
    }
    if seconds < 60.0 && significant(seconds).parse::<f64>().unwrap_or(seconds) < 60.0 {
        return format!("{} s", significant(seconds.max(1.0)));
    }
    let whole = seconds.round() as u64;
    if whole < 3600 {
        let (min, sec) = (whole / 60, whole % 60);
        return if sec == 0 {
            format!("{min} min")
        } else {
            format!("{min} min {sec} s")
        };
    }
    let minutes = (seconds / 60.0).round() as u64;
    let (h, min) = (minutes / 60, minutes % 60);
    if min == 0 {
        format!("{h} h")
    } else {
        format!("{h} h {min} min")
    }
}

/// How fast `count` things (`unit`, singular: "frame", "tile") were done in
/// `elapsed`: "1.85 frames/s" from one a second up, "2.5 s/frame" below (a
/// slow render reads better as the time each thing takes), "1 min 12 s/frame"
/// past a minute. `None` before anything is done.
pub fn rate(count: f64, elapsed: Duration, unit: &str) -> Option<String> {
    let seconds = elapsed.as_secs_f64();
    if count <= 0.0 || !count.is_finite() || seconds <= 0.0 {
        return None;
    }
    let per_second = count / seconds;
    if per_second >= 1.0 {
        Some(format!("{} {unit}s/s", significant(per_second)))
    } else {
        let each = seconds / count;
        let text = if each < 60.0 {
            format!("{} s", significant(each))
        } else {
            duration(Duration::from_secs_f64(each))
        };
        Some(format!("{text}/{unit}"))
    }
}

/// Estimates the time left of a render of `frames` frames (1 for a still)
/// from what finished work cost: within a frame, the mean time per finished
/// tile since the frame's tiles began (so the kernel's compilation is not
/// counted as tile work); across frames, the mean time per finished frame.
/// The bars and log lines print it; it never reads a clock itself.
#[derive(Debug, Clone, Default)]
pub struct Eta {
    frames: usize,
    frames_done: usize,
    /// Sum of the finished frames' times.
    frame_time: Duration,
    /// When the last frame finished.
    last_frame: Option<Duration>,
    /// When the current frame's tiles began, and how many it has.
    tiles_began: Option<Duration>,
    tiles_total: usize,
    /// Tiles of the current frame done, and when the last one finished.
    tiles_done: usize,
    last_tile: Duration,
}

impl Eta {
    /// An estimate for `frames` frames (0 counts as 1), nothing done yet.
    pub fn new(frames: usize) -> Self {
        Self {
            frames: frames.max(1),
            ..Self::default()
        }
    }

    /// The current frame's `total` tiles began at `at`.
    pub fn tiles_began(&mut self, at: Duration, total: usize) {
        self.tiles_began = Some(at);
        self.tiles_total = total;
        self.tiles_done = 0;
        self.last_tile = at;
    }

    /// `done` of the current frame's `total` tiles are finished at `at`.
    pub fn tile(&mut self, at: Duration, done: usize, total: usize) {
        if self.tiles_began.is_none() || total != self.tiles_total || done < self.tiles_done {
            // Told of tiles without their start: count from the last frame.
            let began = self.last_frame.unwrap_or(Duration::ZERO);
            self.tiles_began(began.min(at), total);
        }
        self.tiles_done = done.min(total);
        self.last_tile = at;
    }

    /// `done` frames are finished at `at`. A frame's time runs from the
    /// previous frame's end (its writing included), the first frame's from
    /// when its tiles began.
    pub fn frame(&mut self, at: Duration, done: usize) {
        let began = match (self.last_frame, self.tiles_began) {
            (Some(last), _) => last,
            (None, Some(tiles)) => tiles,
            (None, None) => Duration::ZERO,
        };
        if done > self.frames_done {
            self.frame_time += at.saturating_sub(began);
            self.frames_done = done;
        }
        self.last_frame = Some(at);
        self.tiles_began = None;
        self.tiles_done = 0;
        self.tiles_total = 0;
    }

    /// Mean time of a finished tile of the current frame.
    pub fn per_tile(&self) -> Option<Duration> {
        let began = self.tiles_began?;
        (self.tiles_done > 0).then(|| self.last_tile.saturating_sub(began) / self.tiles_done as u32)
    }

    /// Mean time of a frame: of the finished ones, or before any finished,
    /// the current frame's tiles at their mean cost.
    pub fn per_frame(&self) -> Option<Duration> {
        if self.frames_done > 0 {
            return Some(self.frame_time / self.frames_done as u32);
        }
        self.per_tile().map(|tile| tile * self.tiles_total as u32)
    }

    /// Share of the current frame done, by its tiles.
    fn current_fraction(&self) -> f64 {
        if self.tiles_total == 0 {
            0.0
        } else {
            self.tiles_done as f64 / self.tiles_total as f64
        }
    }

    /// Time left of the current frame's tiles.
    pub fn frame_left(&self) -> Option<Duration> {
        let tile = self.per_tile()?;
        Some(tile * self.tiles_total.saturating_sub(self.tiles_done) as u32)
    }

    /// Time left of the whole render.
    pub fn left(&self) -> Option<Duration> {
        let frames_left = self.frames.saturating_sub(self.frames_done);
        if frames_left == 0 {
            return Some(Duration::ZERO);
        }
        if self.frames_done == 0 {
            // The first frame: its tiles, then as many frames again.
            let current = self.frame_left()?;
            let whole = self.per_frame()?;
            return Some(current + whole * (frames_left - 1) as u32);
        }
        let per_frame = self.per_frame()?.as_secs_f64();
        let frames = frames_left as f64 - self.current_fraction();
        Some(Duration::from_secs_f64(per_frame * frames.max(0.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(seconds: f64) -> Duration {
        Duration::from_secs_f64(seconds)
    }

    #[test]
    fn numbers_keep_three_significant_digits() {
        assert_eq!(significant(1.8461), "1.85");
        assert_eq!(significant(36.441), "36.4");
        assert_eq!(significant(47.0), "47");
        assert_eq!(significant(0.54), "0.54");
        assert_eq!(significant(0.123456), "0.123");
        assert_eq!(significant(123.4), "123");
        assert_eq!(significant(1234.6), "1235");
        assert_eq!(significant(0.054321), "0.0543");
        assert_eq!(significant(0.0), "0");
        assert_eq!(significant(f64::NAN), "?");
    }

    #[test]
    fn durations_read_like_people_write_them() {
        assert_eq!(duration(s(36.441)), "36.4 s");
        assert_eq!(duration(s(72.0)), "1 min 12 s");
        assert_eq!(duration(s(0.85)), "850 ms");
        assert_eq!(duration(s(0.0085)), "8.5 ms");
        assert_eq!(duration(s(1.0)), "1 s");
        assert_eq!(duration(s(9.96)), "9.96 s");
        assert_eq!(duration(s(0.9996)), "1 s");
        assert_eq!(duration(s(59.97)), "1 min");
        assert_eq!(duration(s(120.4)), "2 min");
        assert_eq!(duration(s(3599.6)), "1 h");
        assert_eq!(duration(s(3600.0 * 2.0 + 5.0 * 60.0)), "2 h 5 min");
        assert_eq!(duration(Duration::ZERO), "0 s");
        assert_eq!(duration(s(0.0004)), "0.4 ms");
    }

    #[test]
    fn rates_turn_into_time_per_thing_when_slow() {
        assert_eq!(rate(12.0, s(6.5), "frame").unwrap(), "1.85 frames/s");
        assert_eq!(rate(100.0, s(2.0), "tile").unwrap(), "50 tiles/s");
        assert_eq!(rate(1.0, s(0.54), "frame").unwrap(), "1.85 frames/s");
        assert_eq!(rate(2.0, s(5.0), "frame").unwrap(), "2.5 s/frame");
        assert_eq!(rate(1.0, s(72.0), "frame").unwrap(), "1 min 12 s/frame");
        assert_eq!(rate(0.0, s(5.0), "frame"), None);
        assert_eq!(rate(3.0, Duration::ZERO, "frame"), None);
    }

    /// A still of 100 tiles whose first 40 (sky) cost 0.1 s and the rest
    /// 0.5 s, after 3 s of kernel compilation.
    #[test]
    fn a_stills_eta_comes_from_its_tiles_cost() {
        let mut eta = Eta::new(1);
        assert_eq!(eta.left(), None);
        eta.tiles_began(s(3.0), 100);
        assert_eq!(eta.left(), None, "nothing to estimate from yet");
        let mut at = 3.0;
        for done in 1..=100 {
            at += if done <= 40 { 0.1 } else { 0.5 };
            eta.tile(s(at), done, 100);
            let left = eta.left().unwrap().as_secs_f64();
            let mean = (at - 3.0) / done as f64;
            assert!((left - mean * (100 - done) as f64).abs() < 1e-6, "{done}");
        }
        assert_eq!(eta.left(), Some(Duration::ZERO));
        // Uniform tiles give the true time left at once, compilation aside.
        let mut eta = Eta::new(1);
        eta.tiles_began(s(5.0), 50);
        eta.tile(s(5.25), 1, 50);
        assert!((eta.left().unwrap().as_secs_f64() - 49.0 * 0.25).abs() < 1e-6);
        eta.tile(s(5.0 + 0.25 * 30.0), 30, 50);
        assert!((eta.left().unwrap().as_secs_f64() - 20.0 * 0.25).abs() < 1e-6);
    }

    /// A sequence of 10 frames of 4 tiles, each frame taking 2 s (1.6 s of
    /// tiles and 0.4 s of writing), the first after 3 s of compilation.
    #[test]
    fn a_sequences_eta_comes_from_its_frames_cost() {
        let mut eta = Eta::new(10);
        let mut at = 3.0;
        let mut estimates = Vec::new();
        for frame in 0..10 {
            eta.tiles_began(s(at), 4);
            for tile in 1..=4 {
                at += 0.4;
                eta.tile(s(at), tile, 4);
                let left = eta.left().unwrap().as_secs_f64();
                estimates.push((frame, tile, left));
            }
            at += 0.4;
            eta.frame(s(at), frame + 1);
            let left = eta.left().unwrap().as_secs_f64();
            assert!(
                (left - 2.0 * (9 - frame) as f64).abs() < 1e-6,
                "after frame {frame}: {left}"
            );
        }
        // In the first frame only tiles are known: 1.6 s a frame.
        let (_, _, first) = estimates[0];
        assert!((first - (1.2 + 1.6 * 9.0)).abs() < 1e-6, "{first}");
        // Later, the frames' own time, writing included, falls steadily.
        for window in estimates[4..].windows(2) {
            let ((_, _, a), (_, _, b)) = (window[0], window[1]);
            assert!(b < a, "{estimates:?}");
            assert!((a - b - 0.5).abs() < 1e-6, "{estimates:?}");
        }
        assert_eq!(eta.per_frame(), Some(Duration::from_secs(2)));
    }

    #[test]
    fn tiles_told_without_their_start_count_from_the_last_frame() {
        let mut eta = Eta::new(2);
        eta.frame(s(2.0), 1);
        eta.tile(s(3.0), 1, 2);
        assert_eq!(eta.per_tile(), Some(s(1.0)));
        assert_eq!(eta.left(), Some(s(2.0 * 0.5)));
    }
}
