//! `render --movie OUT.mp4|OUT.gif`: a preview of a sequence, made from its
//! beauty PNGs by ffmpeg once every frame is written. ffmpeg is a program
//! of its own (Debian's package `ffmpeg`), so the binary runs it, as the
//! bench runs Python; the PNG files are piped to it in order (any frame
//! numbers, a step included), and the movie is written under a temporary
//! name and renamed into place when ffmpeg succeeds.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use anyhow::{bail, Context as _};

use vkmarch::plan::Movie;

/// The ffmpeg to run: `$VKMARCH_FFMPEG`, or `ffmpeg` on the PATH.
fn ffmpeg() -> PathBuf {
    std::env::var_os("VKMARCH_FFMPEG").map_or_else(|| "ffmpeg".into(), PathBuf::from)
}

/// Fails, naming the Debian package, where ffmpeg does not run: checked
/// before any frame renders.
pub fn check_ffmpeg() -> anyhow::Result<()> {
    let program = ffmpeg();
    match Command::new(&program)
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
    {
        Ok(status) if status.success() => Ok(()),
        Ok(status) => bail!(
            "{} -version exited with {status}; the movie needs a working ffmpeg (Debian: apt-get install ffmpeg)",
            program.display()
        ),
        Err(err) => bail!(
            "the movie is made by ffmpeg, which cannot be run here ({}: {err}): install Debian's package `ffmpeg` (apt-get install ffmpeg), or set VKMARCH_FFMPEG to its path",
            program.display()
        ),
    }
}

/// Makes `movie` from its PNG frames, which must all exist.
pub fn make(movie: &Movie, quiet: bool) -> anyhow::Result<()> {
    let context = || format!("--movie {}", movie.path.display());
    let frames: Vec<Vec<u8>> = movie
        .frames
        .iter()
        .map(|png| std::fs::read(png).with_context(|| format!("reading {}", png.display())))
        .collect::<anyhow::Result<_>>()
        .with_context(context)?;
    let folders =
        vkmarch::output::OutputFolders::create([movie.path.as_path()]).with_context(context)?;
    let (staged, file) = vkmarch::output::StagedFile::create(&movie.path).with_context(context)?;
    drop(file);
    let codec: &[&str] = if movie.is_gif() {
        // One palette for the whole movie, from every frame.
        &[
            "-filter_complex",
            "split[a][b];[a]palettegen[p];[b][p]paletteuse",
            "-f",
            "gif",
        ]
    } else {
        // H.264 in 4:2:0 needs even sizes: pad by a pixel where odd.
        &[
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-f",
            "mp4",
        ]
    };
    let mut child = Command::new(ffmpeg())
        .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
        .args(["-f", "image2pipe", "-c:v", "png", "-framerate"])
        .arg(movie.fps.to_string())
        .args(["-i", "-"])
        .args(codec)
        .arg(staged.temporary())
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("running {}", ffmpeg().display()))
        .with_context(context)?;
    let mut stdin = child.stdin.take().expect("stdin was piped");
    // Written on a thread of its own: ffmpeg's stderr is read meanwhile,
    // and a full pipe either way would stop both.
    let writer = std::thread::spawn(move || -> std::io::Result<()> {
        for frame in &frames {
            stdin.write_all(frame)?;
        }
        Ok(())
    });
    let output = child.wait_with_output().with_context(context)?;
    let written = writer.join().expect("the frame writer does not panic");
    if !output.status.success() {
        bail!(
            "{}: ffmpeg failed ({}): {}",
            context(),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    written.with_context(|| format!("{}: piping the frames to ffmpeg", context()))?;
    staged.commit().with_context(context)?;
    folders.keep();
    if !quiet {
        eprintln!(
            "vkmarch: movie {}: {} frames at {} fps",
            movie.path.display(),
            movie.frames.len(),
            vkmarch::progress::significant(f64::from(movie.fps))
        );
    }
    Ok(())
}
