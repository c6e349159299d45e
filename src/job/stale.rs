//! `--skip-existing`'s judgement of an existing output: why a request
//! renders again ([`Stale`]), from what the file's header records against
//! what a render now would write.

use std::path::Path;

use super::metadata::USER_KERNEL_HASH;
use crate::output::{self, HeaderValue};

/// Why `--skip-existing` renders a request again.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Stale {
    /// An output does not exist.
    Missing(String),
    /// An output cannot be trusted: torn, foreign, not what vkmarch writes.
    Unreadable(String),
    /// An EXR records another scene or other settings: what differs.
    Differs(String),
}

impl std::fmt::Display for Stale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stale::Missing(path) => write!(f, "{path} is missing"),
            Stale::Unreadable(why) | Stale::Differs(why) => f.write_str(why),
        }
    }
}

fn describe(value: &HeaderValue) -> String {
    match value {
        HeaderValue::Text(text) => text.clone(),
        HeaderValue::Int(v) => v.to_string(),
        HeaderValue::Float(v) => v.to_string(),
    }
}

/// The first way `found` differs from `want`, in words; `None` if the
/// file records what a render now would (the device aside).
pub(super) fn header_difference(
    want: &output::RecordedHeader,
    found: &output::RecordedHeader,
) -> Option<String> {
    let changed = |what: &str, was: String, now: String| Some(format!("{what} {was}, now {now}"));
    if let (Some(HeaderValue::Text(now)), was) = (
        want.attributes.get("sceneHash"),
        found.attributes.get("sceneHash"),
    ) {
        match was {
            Some(HeaderValue::Text(was)) if was == now => {}
            Some(was) => {
                return changed("the scene changed: sceneHash", describe(was), now.clone())
            }
            None => return Some("records no vkmarch/sceneHash (not a vkmarch render)".into()),
        }
    }
    if want.software != found.software {
        return changed(
            "rendered by",
            found
                .software
                .clone()
                .unwrap_or_else(|| "another program".into()),
            want.software.clone().unwrap_or_default(),
        );
    }
    if (want.size, want.origin, want.display) != (found.size, found.origin, found.display) {
        let window = |h: &output::RecordedHeader| {
            let (w, ht) = h.display;
            if h.size == h.display && h.origin == (0, 0) {
                format!("{w}x{ht}")
            } else {
                format!(
                    "{w}x{ht} region {}x{} at {},{}",
                    h.size.0, h.size.1, h.origin.0, h.origin.1
                )
            }
        };
        return changed("size", window(found), window(want));
    }
    // Checked both ways: a file traced with a user kernel is not what the
    // shipped tracer renders now, though a render without one records none.
    let kernel = |h: &output::RecordedHeader| {
        h.attributes
            .get(USER_KERNEL_HASH)
            .map_or("none (shaders/trace.wgsl)".into(), describe)
    };
    if kernel(want) != kernel(found) {
        return changed(
            "the kernel changed: userKernelHash",
            kernel(found),
            kernel(want),
        );
    }
    for (name, now) in &want.attributes {
        match found.attributes.get(name) {
            Some(was) if was == now => {}
            Some(was) => return changed(name, describe(was), describe(now)),
            None => return changed(name, "not recorded".into(), describe(now)),
        }
    }
    if want.channels != found.channels {
        let list = |h: &output::RecordedHeader| {
            h.channels
                .iter()
                .map(|(n, half)| {
                    if *half {
                        format!("{n} (half)")
                    } else {
                        n.clone()
                    }
                })
                .collect::<Vec<_>>()
                .join(" ")
        };
        return changed("channels", list(found), list(want));
    }
    if want.compression != found.compression {
        return changed(
            "compression",
            output::compression_name(found.compression),
            output::compression_name(want.compression),
        );
    }
    if want.frames_per_second != found.frames_per_second {
        let rate = |r: Option<(i32, u32)>| r.map_or("none".into(), |(n, d)| format!("{n}/{d}"));
        return changed(
            "framesPerSecond",
            rate(found.frames_per_second),
            rate(want.frames_per_second),
        );
    }
    None
}

/// Checks that `path` is a whole PNG: its signature first, its IEND chunk last.
pub(super) fn whole_png(path: &Path) -> Result<(), String> {
    use std::io::{Read, Seek, SeekFrom};
    const SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];
    const IEND: [u8; 12] = [0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xae, 0x42, 0x60, 0x82];
    let mut file = std::fs::File::open(path).map_err(|err| format!("cannot be read: {err}"))?;
    let (mut start, mut end) = ([0u8; 8], [0u8; 12]);
    file.read_exact(&mut start)
        .map_err(|_| "is not a PNG".to_owned())?;
    if start != SIGNATURE {
        return Err("is not a PNG".into());
    }
    file.seek(SeekFrom::End(-12))
        .and_then(|_| file.read_exact(&mut end))
        .map_err(|_| "is not a whole PNG (cut short)".to_owned())?;
    if end != IEND {
        return Err("is not a whole PNG (cut short)".into());
    }
    Ok(())
}
