//! Progress output on a terminal, as a person sees it: the real binary runs
//! in a pseudo-terminal (util-linux `script`, from Debian's essential
//! bsdutils), a Ctrl-C goes in mid-sequence through the terminal's line
//! discipline, and a small screen model (cursor moves, line clears, auto
//! wrap as xterm does it) replays what was written. The final screen must
//! hold the "stopping after the tile in flight" notice whole on a line of
//! its own, the error line, and no bar left behind; while rendering, the
//! bars' rates and times read as people write them. Every wait is bounded.

mod common;

use std::io::{Read as _, Write as _};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const COLUMNS: usize = 100;
const ROWS: usize = 60;

/// A terminal screen: what escape sequences and text leave on it.
struct Screen {
    rows: Vec<Vec<char>>,
    row: usize,
    col: usize,
    /// The cursor stands past the last column: the next character wraps.
    pending_wrap: bool,
}

impl Screen {
    fn new() -> Self {
        Self {
            rows: vec![vec![' '; COLUMNS]; ROWS],
            row: 0,
            col: 0,
            pending_wrap: false,
        }
    }

    fn line_feed(&mut self) {
        if self.row + 1 == ROWS {
            self.rows.remove(0);
            self.rows.push(vec![' '; COLUMNS]);
        } else {
            self.row += 1;
        }
    }

    fn put(&mut self, c: char) {
        if self.pending_wrap {
            self.col = 0;
            self.line_feed();
            self.pending_wrap = false;
        }
        self.rows[self.row][self.col] = c;
        if self.col + 1 == COLUMNS {
            self.pending_wrap = true;
        } else {
            self.col += 1;
        }
    }

    fn csi(&mut self, params: &str, action: char) {
        let private = params.starts_with('?');
        let numbers: Vec<usize> = params
            .trim_start_matches('?')
            .split(';')
            .map(|p| p.parse().unwrap_or(0))
            .collect();
        let n = numbers.first().copied().unwrap_or(0);
        let count = n.max(1);
        if private {
            return; // cursor visibility and the like
        }
        self.pending_wrap = false;
        match action {
            'A' => self.row = self.row.saturating_sub(count),
            'B' => self.row = (self.row + count).min(ROWS - 1),
            'C' => self.col = (self.col + count).min(COLUMNS - 1),
            'D' => self.col = self.col.saturating_sub(count),
            'G' => self.col = (count - 1).min(COLUMNS - 1),
            'H' | 'f' => {
                self.row = (count - 1).min(ROWS - 1);
                let col = numbers.get(1).copied().unwrap_or(1).max(1);
                self.col = (col - 1).min(COLUMNS - 1);
            }
            'K' => {
                let line = &mut self.rows[self.row];
                let range = match n {
                    0 => self.col..COLUMNS,
                    1 => 0..self.col + 1,
                    _ => 0..COLUMNS,
                };
                line[range].fill(' ');
            }
            'J' => {
                let from = match n {
                    0 => self.row,
                    _ => 0,
                };
                if n == 0 {
                    self.rows[self.row][self.col..].fill(' ');
                }
                for row in &mut self.rows[from + usize::from(n == 0)..] {
                    row.fill(' ');
                }
            }
            'm' => {}
            other => panic!("the screen model does not know CSI {params}{other}"),
        }
    }

    /// Replays `output` onto the screen.
    fn feed(&mut self, output: &str) {
        let mut chars = output.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '\r' => {
                    self.col = 0;
                    self.pending_wrap = false;
                }
                '\n' => {
                    self.line_feed();
                    self.pending_wrap = false;
                }
                '\x08' => {
                    self.col = self.col.saturating_sub(1);
                    self.pending_wrap = false;
                }
                // Two-character sequences (save cursor...) leave no text.
                '\x1b' => {
                    if chars.next() == Some('[') {
                        let mut params = String::new();
                        while let Some(p) =
                            chars.next_if(|p| p.is_ascii_digit() || *p == ';' || *p == '?')
                        {
                            params.push(p);
                        }
                        if let Some(action) = chars.next() {
                            self.csi(&params, action);
                        }
                    }
                }
                c if c.is_control() => {}
                c => self.put(c),
            }
        }
    }

    /// The non-empty lines, right-trimmed.
    fn lines(&self) -> Vec<String> {
        self.rows
            .iter()
            .map(|row| row.iter().collect::<String>().trim_end().to_owned())
            .filter(|line| !line.is_empty())
            .collect()
    }
}

#[test]
fn the_screen_model_follows_indicatif_redraws() {
    let mut screen = Screen::new();
    let bar = |text: &str| format!("{text}{}", " ".repeat(COLUMNS - text.len()));
    // Two bars filled to the last column, as indicatif draws them, redrawn
    // in place: up one line, clear both, up again, draw.
    screen.feed(&format!("{}{}", bar("frames 1/4"), bar("tiles 3/9")));
    screen.feed("\x1b[1A\r\x1b[2K\x1b[1B\r\x1b[2K\x1b[1A");
    screen.feed(&format!("{}{}", bar("frames 2/4"), bar("tiles 1/9")));
    assert_eq!(screen.lines(), ["frames 2/4", "tiles 1/9"]);
    // A line printed above the bars, then the bars cleared.
    screen.feed("\x1b[1A\r\x1b[2K\x1b[1B\r\x1b[2K\x1b[1A");
    screen.feed(&format!(
        "notice\r\n{}{}",
        bar("frames 2/4"),
        bar("tiles 2/9")
    ));
    screen.feed("\x1b[1A\r\x1b[2K\x1b[1B\r\x1b[2K\x1b[1A");
    assert_eq!(screen.lines(), ["notice"]);
}

/// The texts of the terminal's output that mention `what`, cut at the
/// escape sequences and carriage returns of the redraws and at the spaces
/// that fill a bar to the terminal's width.
fn bar_texts(raw: &str, what: &str) -> Vec<String> {
    let mut plain = String::new();
    let mut chars = raw.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\x1b' {
            if chars.next_if_eq(&'[').is_some() {
                while chars.next_if(|p| !p.is_ascii_alphabetic()).is_some() {}
                chars.next();
            } else {
                chars.next();
            }
            plain.push('\n');
        } else if c == '\r' {
            plain.push('\n');
        } else {
            plain.push(c);
        }
    }
    // Bars filled to the terminal's width follow one another unbroken.
    plain
        .lines()
        .flat_map(|l| l.split("  "))
        .map(str::trim)
        // Notes (a sequence's frame count and last time) are not bars.
        .filter(|l| l.contains(what) && !l.starts_with("vkmarch: "))
        .map(str::to_owned)
        .collect()
}

#[test]
fn readable_numbers_and_times_are_told_apart() {
    for good in ["1.85", "36.4", "850", "0.54", "47", "0.4", "1235"] {
        assert!(common::readable_number(good), "{good}");
    }
    for bad in ["1.8461", "36441.0", "2.50", "", "1e3"] {
        assert!(!common::readable_number(bad), "{bad}");
    }
    for good in ["850 ms", "36.4 s", "1 min 12 s", "2 h 5 min", "1 min"] {
        assert!(common::readable_time(good), "{good}");
    }
    for bad in ["36441.0 ms", "1.8461 s", "72s", "1 min 75 s"] {
        assert!(!common::readable_time(bad), "{bad}");
    }
}

/// Checks a bar's "..., RATE, ETA TIME" tail.
fn assert_readable_bar(line: &str, unit: &str) {
    let (_, tail) = line
        .split_once(&format!(" {unit}s, "))
        .unwrap_or_else(|| panic!("no rate in {line:?}"));
    let (rate, eta) = tail
        .split_once(", ETA ")
        .unwrap_or_else(|| panic!("no ETA in {line:?}"));
    let rate_ok = if let Some(n) = rate.strip_suffix(&format!(" {unit}s/s")) {
        common::readable_number(n)
    } else if let Some(time) = rate.strip_suffix(&format!("/{unit}")) {
        common::readable_time(time)
    } else {
        false
    };
    assert!(rate_ok, "rate {rate:?} in {line:?}");
    assert!(common::readable_time(eta.trim()), "ETA {eta:?} in {line:?}");
}

/// The output of `script` running `command` in a pseudo-terminal of
/// COLUMNS x ROWS, a Ctrl-C typed once `interrupt_when` holds of the output
/// so far; with the exit status. Panics past `limit`.
fn run_in_terminal(
    command: &str,
    interrupt_when: impl Fn(&str) -> bool,
    limit: Duration,
) -> (String, Option<i32>) {
    let shell = format!("stty cols {COLUMNS} rows {ROWS}; exec {command}");
    let mut child = Command::new("script")
        .args(["-qfec", &shell, "/dev/null"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .env("TERM", "xterm")
        .env_remove("CI")
        .spawn()
        .expect("util-linux script runs");
    let mut stdout = child.stdout.take().unwrap();
    let (sender, received) = mpsc::channel();
    std::thread::spawn(move || {
        let mut buffer = [0u8; 4096];
        while let Ok(n @ 1..) = stdout.read(&mut buffer) {
            if sender.send(buffer[..n].to_vec()).is_err() {
                break;
            }
        }
    });
    let mut stdin = child.stdin.take();
    let deadline = Instant::now() + limit;
    let mut output = Vec::new();
    let mut interrupted = false;
    loop {
        match received.recv_timeout(Duration::from_millis(50)) {
            Ok(bytes) => output.extend(bytes),
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        if !interrupted && interrupt_when(&String::from_utf8_lossy(&output)) {
            // Ctrl-C, as typed: the terminal sends SIGINT to the render.
            let stdin = stdin.as_mut().unwrap();
            stdin.write_all(b"\x03").unwrap();
            stdin.flush().unwrap();
            interrupted = true;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "no exit within {limit:?}; output so far: {:?}",
                String::from_utf8_lossy(&output)
            );
        }
    }
    drop(stdin);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "script did not exit");
        std::thread::sleep(Duration::from_millis(20));
    };
    (String::from_utf8_lossy(&output).into_owned(), status.code())
}

fn binary() -> &'static str {
    env!("CARGO_BIN_EXE_vkmarch")
}

#[test]
fn a_sequence_interrupted_on_a_terminal_leaves_a_clean_screen() {
    if !common::tool_installed("script") || !common::vulkan_available() {
        assert!(!common::in_ci(), "CI needs util-linux script and Vulkan");
        eprintln!("skipped: needs util-linux script and Vulkan");
        return;
    }
    let dir = common::scratch_dir("tty-interrupt");
    let exr = dir.join("f_####.exr");
    let command = format!(
        "{} render {} --frames 0..400 --width 96 --height 72 --tile 16 -o {}",
        binary(),
        common::repo_path("examples/orbit.toml").display(),
        exr.display()
    );
    // Interrupt once two frames are written and the bars show a rate.
    let first = dir.join("f_0001.exr");
    let (raw, status) = run_in_terminal(
        &command,
        |out| Path::new(&first).exists() && out.contains("frames, "),
        Duration::from_secs(180),
    );
    let mut screen = Screen::new();
    screen.feed(&raw);
    let lines = screen.lines();
    let shown = lines.join("\n");
    assert_eq!(status, Some(130), "{shown}\n{raw:?}");

    // While it ran, the bars' rates and times read as people write them.
    let frames = bar_texts(&raw, " frames, ");
    let tiles = bar_texts(&raw, " tiles, ");
    assert!(!frames.is_empty() && !tiles.is_empty(), "{raw:?}");
    for line in &frames {
        assert_readable_bar(line, "frame");
    }
    for line in &tiles {
        assert_readable_bar(line, "tile");
    }

    // The notice whole on a line of its own, the error after it, no bar left.
    let notice =
        "vkmarch: SIGINT: stopping after the tile in flight (send it again to exit at once)";
    let at = lines
        .iter()
        .position(|l| l == notice || l == &format!("^C{notice}"))
        .unwrap_or_else(|| panic!("no whole notice line:\n{shown}\n{raw:?}"));
    let error = lines
        .iter()
        .position(|l| l.starts_with("vkmarch: error: interrupted by SIGINT: "))
        .unwrap_or_else(|| panic!("no error line:\n{shown}"));
    // Nothing but the sequence's note (wrapped at the terminal's width)
    // and a "^C" echo before the notice, the error right after it.
    let before: Vec<&str> = lines[..at]
        .iter()
        .filter(|l| *l != "^C")
        .map(|l| l.trim())
        .collect();
    assert_eq!(
        before.join(" "),
        "vkmarch: frames 0..400 at 24 fps: 400 frames, the last (399) at t = 16.6 s; the range excludes its end: 0..=400 would end at t = 16.7 s",
        "{shown}\n{raw:?}"
    );
    assert_eq!(error, at + 1, "{shown}");
    assert!(
        lines.iter().all(|l| !l.contains("vkmarch: [")),
        "bars left on the screen:\n{shown}\n{raw:?}"
    );
}

#[test]
fn a_finished_still_on_a_terminal_leaves_its_summary_only() {
    if !common::tool_installed("script") || !common::vulkan_available() {
        assert!(!common::in_ci(), "CI needs util-linux script and Vulkan");
        eprintln!("skipped: needs util-linux script and Vulkan");
        return;
    }
    let dir = common::scratch_dir("tty-still");
    let command = format!(
        "{} render {} --width 96 --height 72 --tile 16 -o {}",
        binary(),
        common::repo_path("examples/orbit.toml").display(),
        dir.join("still.exr").display()
    );
    let (raw, status) = run_in_terminal(&command, |_| false, Duration::from_secs(120));
    let mut screen = Screen::new();
    screen.feed(&raw);
    let lines = screen.lines();
    let shown = lines.join("\n");
    assert_eq!(status, Some(0), "{shown}\n{raw:?}");
    assert!(
        lines.iter().all(|l| !l.contains("vkmarch: [")),
        "bars left on the screen:\n{shown}"
    );
    let summary = lines
        .iter()
        .find(|l| l.starts_with("vkmarch: rendered 96x72 on "))
        .unwrap_or_else(|| panic!("{shown}"));
    // "... in 412 ms, GPU 120 ms: out.exr"
    let (_, after) = summary.split_once(" in ").unwrap();
    let (total, rest) = after.split_once(", GPU ").unwrap();
    let (gpu, _) = rest.split_once(": ").unwrap();
    assert!(common::readable_time(total), "{summary}");
    assert!(common::readable_time(gpu), "{summary}");
}
