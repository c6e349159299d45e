//! Reading the files a user names (scenes, WGSL, manifests) with a bound on
//! their size, so that a device file such as /dev/zero or a runaway
//! generated file is refused at once instead of filling memory or never
//! ending.

use std::io::Read as _;
use std::path::Path;

/// Why a file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Opening or reading failed, or the text is not UTF-8.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The file holds more than `limit` bytes.
    #[error("is larger than {limit} bytes, the most vkmarch reads from such a file")]
    TooLarge {
        /// The most bytes read, as given.
        limit: u64,
    },
}

/// The bytes of the file at `path`, if it holds at most `limit` of them.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    let file = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge { limit });
    }
    Ok(bytes)
}

/// As `read_bounded`, as UTF-8 text.
pub fn read_bounded_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    String::from_utf8(read_bounded(path, limit)?).map_err(|_| {
        ReadError::Io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "stream did not contain valid UTF-8",
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_file_is_refused_at_the_limit() {
        let err = read_bounded(Path::new("/dev/zero"), 1 << 16).unwrap_err();
        assert!(matches!(err, ReadError::TooLarge { limit } if limit == 1 << 16));
    }

    #[test]
    fn a_small_file_is_read_whole() {
        let path = std::env::temp_dir().join(format!("vkmarch-input-{}", std::process::id()));
        std::fs::write(&path, b"abc").unwrap();
        assert_eq!(read_bounded(&path, 3).unwrap(), b"abc");
        assert!(read_bounded(&path, 2).is_err());
        std::fs::remove_file(&path).unwrap();
    }
}
