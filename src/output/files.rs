//! Files that appear complete or not at all: bytes go to a hidden temporary
//! file in the target folder, are synced, and are renamed into place only when
//! every output of a render is ready. A staged file that is dropped uncommitted
//! removes its temporary.

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use super::OutputError;

fn temporary_path(dest: &Path) -> PathBuf {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dest.with_file_name(format!(".{name}.vkmarch-{}.tmp", std::process::id()))
}

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    }
}

/// Checks, before any rendering, that `path` can be written: its folder
/// exists and accepts new files, and the path is not a folder.
pub fn check_output_path(path: &Path) -> Result<(), OutputError> {
    let fail = |message: String| OutputError::Path {
        path: path.to_owned(),
        message,
    };
    if path.file_name().is_none() {
        return Err(fail("names no file".into()));
    }
    if path.is_dir() {
        return Err(fail("is a folder, not a file".into()));
    }
    // `out.exr/` has a file name, but no file can be renamed onto it.
    if path
        .as_os_str()
        .to_string_lossy()
        .ends_with(std::path::MAIN_SEPARATOR)
    {
        return Err(fail(
            "ends with a path separator, so it names a folder".into(),
        ));
    }
    // The output is renamed into place, which would replace a device, pipe
    // or socket (run as root, `-o /dev/null` would delete /dev/null).
    if path.exists() && !path.is_file() {
        return Err(fail(
            "exists and is not a regular file (a device, pipe or socket), which writing the output would replace"
                .into(),
        ));
    }
    let dir = parent_dir(path);
    if !dir.is_dir() {
        return Err(fail(format!("the folder {} does not exist", dir.display())));
    }
    let probe = temporary_path(path);
    match OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = fs::remove_file(&probe);
            Ok(())
        }
        Err(err) => Err(fail(format!(
            "the folder {} is not writable: {err}",
            dir.display()
        ))),
    }
}

/// Bytes written and synced under a temporary name, waiting to be renamed.
#[derive(Debug)]
pub struct StagedFile {
    temporary: PathBuf,
    dest: PathBuf,
    committed: bool,
}

impl StagedFile {
    pub fn write(dest: &Path, bytes: &[u8]) -> Result<Self, OutputError> {
        let (staged, mut file) = Self::create(dest)?;
        file.write_all(bytes).map_err(|e| staged.io_error(e))?;
        file.sync_all().map_err(|e| staged.io_error(e))?;
        Ok(staged)
    }

    /// Creates the temporary file to stream into; the caller syncs it
    /// before committing.
    pub fn create(dest: &Path) -> Result<(Self, File), OutputError> {
        let staged = Self {
            temporary: temporary_path(dest),
            dest: dest.to_owned(),
            committed: false,
        };
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&staged.temporary)
            .map_err(|e| staged.io_error(e))?;
        Ok((staged, file))
    }

    /// An I/O failure on this file, named by its destination.
    pub fn io_error(&self, source: std::io::Error) -> OutputError {
        OutputError::Io {
            path: self.dest.clone(),
            source,
        }
    }

    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Renames the file into place and syncs its folder.
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        fs::rename(&self.temporary, &self.dest).map_err(|source| OutputError::Io {
            path: self.dest.clone(),
            source,
        })?;
        self.committed = true;
        // The rename is durable once the folder's entry is; not every
        // filesystem supports syncing a folder, so a failure here is ignored.
        if let Ok(dir) = File::open(parent_dir(&self.dest)) {
            let _ = dir.sync_all();
        }
        Ok(self.dest.clone())
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_file(&self.temporary);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vkmarch-files-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn staged_file_appears_only_on_commit() {
        let dir = scratch("commit");
        let dest = dir.join("out.exr");
        let staged = StagedFile::write(&dest, b"data").unwrap();
        assert!(!dest.exists());
        staged.commit().unwrap();
        assert_eq!(fs::read(&dest).unwrap(), b"data");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1, "no temporary left");
    }

    #[test]
    fn dropped_staged_file_leaves_nothing() {
        let dir = scratch("drop");
        drop(StagedFile::write(&dir.join("out.png"), b"data").unwrap());
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0);
    }

    #[test]
    fn missing_folder_and_folder_as_file_are_refused() {
        let dir = scratch("check");
        let err = check_output_path(&dir.join("nope/out.exr")).unwrap_err();
        assert!(err.to_string().contains("does not exist"), "{err}");
        let err = check_output_path(&dir).unwrap_err();
        assert!(err.to_string().contains("is a folder"), "{err}");
        check_output_path(&dir.join("fine.exr")).unwrap();
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0, "probe removed");
    }
}
