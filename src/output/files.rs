//! Files that appear complete or not at all: bytes go to a hidden temporary
//! file in the target folder, are synced, and are renamed into place only when
//! every output of a render is ready. A staged file that is dropped uncommitted
//! removes its temporary; one left by a killed process is removed by the next
//! process that writes the same destination.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{self, File, OpenOptions};
use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};

use super::OutputError;

fn file_name(dest: &Path) -> String {
    dest.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn temporary_name(name: &str, pid: u32) -> String {
    format!(".{name}.vkmarch-{pid}.tmp")
}

fn temporary_path(dest: &Path) -> PathBuf {
    dest.with_file_name(temporary_name(&file_name(dest), std::process::id()))
}

/// The process id in `entry` if it is the temporary name of `name`.
fn temporary_pid(entry: &str, name: &str) -> Option<u32> {
    let digits = entry
        .strip_prefix('.')?
        .strip_prefix(name)?
        .strip_prefix(".vkmarch-")?
        .strip_suffix(".tmp")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let pid: u32 = digits.parse().ok()?;
    // Only the spelling this module writes, so no other file can match.
    (temporary_name(name, pid) == entry).then_some(pid)
}

/// Whether the writer of a temporary is gone. This process writes each
/// destination through one `StagedFile` at a time, and checks and cleans
/// before it creates, so a temporary bearing its own id was left by an
/// earlier process that had the same id (containers reuse ids, starting
/// from the same one on every restart). Elsewhere only Linux's `/proc`
/// says; without it no process counts as gone.
fn writer_gone(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    proc.join("self").exists() && !proc.join(pid.to_string()).exists()
}

/// Removes the temporaries of `dests` whose writers are gone (killed before
/// they could remove them); returns how many. Each folder is read once; only
/// names of exactly this module's pattern for one of `dests` are touched,
/// and failures are ignored: nothing that follows depends on them.
pub fn remove_stale_temporaries<'a>(dests: impl IntoIterator<Item = &'a Path>) -> usize {
    let mut folders: BTreeMap<&Path, BTreeSet<String>> = BTreeMap::new();
    for dest in dests {
        folders
            .entry(parent_dir(dest))
            .or_default()
            .insert(file_name(dest));
    }
    let mut removed = 0;
    for (folder, names) in folders {
        let Ok(entries) = fs::read_dir(folder) else {
            continue;
        };
        for entry in entries.filter_map(Result::ok) {
            let entry_name = entry.file_name();
            let Some(entry_name) = entry_name.to_str() else {
                continue;
            };
            // The destination's name is what lies between the leading dot
            // and the last ".vkmarch-".
            let Some((name, _)) = entry_name
                .strip_prefix('.')
                .and_then(|rest| rest.rsplit_once(".vkmarch-"))
            else {
                continue;
            };
            let stale = names.contains(name)
                && temporary_pid(entry_name, name).is_some_and(writer_gone)
                && entry.file_type().is_ok_and(|t| t.is_file());
            if stale && fs::remove_file(entry.path()).is_ok() {
                removed += 1;
            }
        }
    }
    removed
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
        // Missing folders are made when the render writes (see
        // `OutputFolders`): here the nearest one that exists must be a
        // folder that accepts new entries.
        let existing = nearest_existing(dir).map_err(|message| OutputError::Path {
            path: dir.to_owned(),
            message,
        })?;
        return probe_folder(path, &existing, dir);
    }
    let probe = temporary_path(path);
    let create = || OpenOptions::new().write(true).create_new(true).open(&probe);
    let created = match create() {
        // An earlier process with this one's id left it.
        Err(err) if err.kind() == ErrorKind::AlreadyExists => {
            remove_stale_temporaries([path]);
            create()
        }
        other => other,
    };
    match created {
        Ok(_) => {
            let _ = fs::remove_file(&probe);
            Ok(())
        }
        Err(err)
            if matches!(
                err.kind(),
                ErrorKind::StorageFull | ErrorKind::QuotaExceeded
            ) =>
        {
            Err(OutputError::io(path, err))
        }
        Err(err) => Err(fail(format!(
            "the folder {} is not writable: {err}",
            dir.display()
        ))),
    }
}

/// The deepest of `dir` and its ancestors that exists, which must be a
/// folder: the folder every missing one below it is made in.
fn nearest_existing(dir: &Path) -> Result<PathBuf, String> {
    let mut at = dir;
    loop {
        match fs::metadata(at) {
            Ok(meta) if meta.is_dir() => return Ok(at.to_owned()),
            Ok(_) => {
                return Err(format!(
                    "cannot create this folder: {} is a file, not a folder",
                    at.display()
                ))
            }
            // Not there, or below a file: the file is found further up.
            Err(err)
                if matches!(err.kind(), ErrorKind::NotFound | ErrorKind::NotADirectory)
                    && at != Path::new(".") => {}
            Err(err) => {
                return Err(format!(
                    "cannot create this folder: cannot read {}: {err}",
                    at.display()
                ))
            }
        }
        at = match at.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent,
            _ => Path::new("."),
        };
    }
}

/// Checks that a folder can be made in `existing` (for `missing`, which
/// `path` is written in): a probe file is made there and removed.
fn probe_folder(path: &Path, existing: &Path, missing: &Path) -> Result<(), OutputError> {
    let probe = existing.join(temporary_name(&file_name(path), std::process::id()));
    match OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = fs::remove_file(&probe);
            Ok(())
        }
        Err(err) if err.kind() == ErrorKind::AlreadyExists => Ok(()),
        Err(err) => Err(OutputError::Path {
            path: missing.to_owned(),
            message: format!(
                "cannot create this folder: {} is not writable: {err}",
                existing.display()
            ),
        }),
    }
}

/// The folders made for a render's outputs, as Blender makes them: every
/// missing folder above each output, outermost first. Unless `keep` is
/// called, the folders it made are removed again when it is dropped (those
/// still empty, innermost first), so a render that fails leaves nothing,
/// not even an empty folder.
#[derive(Debug, Default)]
pub struct OutputFolders {
    made: Vec<PathBuf>,
    kept: bool,
}

impl OutputFolders {
    /// Makes the missing folders of every path in `outputs`; an error names
    /// the folder that could not be made.
    pub fn create<'a>(outputs: impl IntoIterator<Item = &'a Path>) -> Result<Self, OutputError> {
        let mut folders = Self::default();
        for output in outputs {
            let dir = parent_dir(output);
            if dir.is_dir() {
                continue;
            }
            let mut missing: Vec<&Path> = dir
                .ancestors()
                .take_while(|d| !d.as_os_str().is_empty() && !d.is_dir())
                .collect();
            missing.reverse();
            for folder in missing {
                match fs::create_dir(folder) {
                    Ok(()) => folders.made.push(folder.to_owned()),
                    // Made meanwhile by another render of the same folder.
                    Err(err) if err.kind() == ErrorKind::AlreadyExists && folder.is_dir() => {}
                    Err(err) => {
                        return Err(OutputError::Path {
                            path: folder.to_owned(),
                            message: format!("cannot create this folder: {err}"),
                        })
                    }
                }
            }
        }
        Ok(folders)
    }

    /// The folders made, outermost first.
    pub fn made(&self) -> &[PathBuf] {
        &self.made
    }

    /// Keeps the folders: the outputs are in them.
    pub fn keep(mut self) {
        self.kept = true;
    }
}

impl Drop for OutputFolders {
    fn drop(&mut self) {
        if !self.kept {
            for folder in self.made.iter().rev() {
                // Only an empty folder goes; anything else put there stays.
                let _ = fs::remove_dir(folder);
            }
        }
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
    /// Writes `bytes` to a temporary beside `dest` and syncs it; the file
    /// appears at `dest` only on [`commit`](Self::commit).
    pub fn write(dest: &Path, bytes: &[u8]) -> Result<Self, OutputError> {
        let (staged, mut file) = Self::create(dest)?;
        file.write_all(bytes).map_err(|e| staged.io_error(e))?;
        file.sync_all().map_err(|e| staged.io_error(e))?;
        Ok(staged)
    }

    /// Creates the temporary file to stream into; the caller syncs it
    /// before committing.
    pub fn create(dest: &Path) -> Result<(Self, File), OutputError> {
        remove_stale_temporaries([dest]);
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
        OutputError::io(&self.dest, source)
    }

    /// Where the file goes on commit.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// The size of what has been written to it so far, in bytes (0 if
    /// it cannot be read).
    pub fn bytes_written(&self) -> u64 {
        fs::metadata(&self.temporary).map_or(0, |m| m.len())
    }

    /// The temporary it is written under, for a program that writes the
    /// file itself (ffmpeg, for `render --movie`).
    pub fn temporary(&self) -> &Path {
        &self.temporary
    }

    /// Renames the file into place and syncs its folder.
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        fs::rename(&self.temporary, &self.dest).map_err(|source| self.io_error(source))?;
        self.committed = true;
        // The rename is durable once the folder's entry is; not every
        // filesystem supports syncing a folder, so a failure here is ignored.
        if let Ok(dir) = File::open(parent_dir(&self.dest)) {
            let _ = dir.sync_all();
        }
        Ok(self.dest.clone())
    }
}

/// Bytes written between two early syncs of a [`SyncingAhead`] file.
const SYNC_AHEAD_BYTES: u64 = 16 << 20;

/// A staged file that starts its writeback while it is still being
/// written: every [`SYNC_AHEAD_BYTES`], a thread of its own syncs what has
/// been written so far, so the sync a staged file needs before its commit
/// waits only for the last bytes instead of the whole file (300 ms for a
/// 1080p EXR of the default AOVs, uncompressed, on these machines' disks).
/// The early syncs are only a head start: their errors are the final sync's
/// too, which [`finish`](Self::finish) reports.
pub struct SyncingAhead {
    file: File,
    unsynced: u64,
    early: Option<(std::sync::mpsc::Sender<()>, std::thread::JoinHandle<()>)>,
}

impl SyncingAhead {
    /// Wraps `file`; without a second handle to it (`try_clone` failed)
    /// every byte waits for the final sync, as a plain file's do.
    pub fn new(file: File) -> Self {
        let early = file.try_clone().ok().and_then(|twin| {
            let (ticks, received) = std::sync::mpsc::channel::<()>();
            std::thread::Builder::new()
                .name("vkmarch sync-ahead".into())
                .spawn(move || {
                    while received.recv().is_ok() {
                        // Ticks that came during a sync are covered by the next one.
                        while received.try_recv().is_ok() {}
                        let _ = twin.sync_data();
                    }
                })
                .ok()
                .map(|thread| (ticks, thread))
        });
        Self {
            file,
            unsynced: 0,
            early,
        }
    }

    /// Waits for the early syncs and syncs the rest: the file is durable
    /// once this returns `Ok`.
    pub fn finish(mut self) -> std::io::Result<()> {
        if let Some((ticks, thread)) = self.early.take() {
            drop(ticks);
            let _ = thread.join();
        }
        self.file.sync_all()
    }
}

impl Write for SyncingAhead {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let written = self.file.write(buf)?;
        self.unsynced += written as u64;
        if self.unsynced >= SYNC_AHEAD_BYTES {
            self.unsynced = 0;
            if let Some((ticks, _)) = &self.early {
                let _ = ticks.send(());
            }
        }
        Ok(written)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl std::io::Seek for SyncingAhead {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.file.seek(to)
    }
}

impl Drop for SyncingAhead {
    fn drop(&mut self) {
        if let Some((ticks, thread)) = self.early.take() {
            drop(ticks);
            let _ = thread.join();
        }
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

    /// Above Linux's largest possible process id (`PID_MAX_LIMIT`, 2^22),
    /// so never a live process.
    const DEAD_PID: u32 = (1 << 22) + 1;

    #[test]
    #[cfg(target_os = "linux")]
    fn temporaries_of_dead_writers_are_removed_by_the_next_writer() {
        let dir = scratch("stale");
        let dest = dir.join("out.exr");
        let own = std::process::id();
        // The parent (cargo's test harness or a shell) is alive while this runs.
        let live = std::os::unix::process::parent_id();
        let stale = [
            temporary_name("out.exr", DEAD_PID),
            temporary_name("out.exr", DEAD_PID + 7),
        ];
        let kept = [
            temporary_name("out.exr", live),
            temporary_name("other.exr", DEAD_PID),
            format!(".out.exr.vkmarch-{DEAD_PID}.tmp.bak"),
            format!("out.exr.vkmarch-{DEAD_PID}.tmp"),
            ".out.exr.vkmarch-.tmp".into(),
            ".out.exr.vkmarch-12a.tmp".into(),
            format!(".out.exr.vkmarch-0{DEAD_PID}.tmp"),
            "out.exr.bak".into(),
        ];
        for name in stale.iter().chain(&kept) {
            fs::write(dir.join(name), b"partial").unwrap();
        }
        assert_eq!(remove_stale_temporaries([dest.as_path()]), 2);
        let mut left = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect::<Vec<_>>();
        left.sort();
        let mut want = kept.to_vec();
        want.sort();
        assert_eq!(left, want);

        // A write of the destination cleans as it starts; its own
        // temporary is the only one of its name while it writes.
        fs::write(dir.join(&stale[0]), b"partial").unwrap();
        let (staged, _file) = StagedFile::create(&dest).unwrap();
        assert!(!dir.join(&stale[0]).exists());
        assert!(dir.join(temporary_name("out.exr", own)).exists());
        assert!(dir.join(&kept[0]).exists(), "a live writer's file is kept");
        drop(staged);
        assert!(!dir.join(temporary_name("out.exr", own)).exists());

        // Many destinations in two folders at once.
        let other = scratch("stale-other");
        let dests = [dir.join("a.png"), dir.join("b.json"), other.join("c.exr")];
        for dest in &dests {
            fs::write(
                temporary_path(dest).with_file_name(temporary_name(&file_name(dest), DEAD_PID)),
                b"x",
            )
            .unwrap();
        }
        fs::write(other.join(temporary_name("d.exr", DEAD_PID)), b"x").unwrap();
        assert_eq!(
            remove_stale_temporaries(dests.iter().map(PathBuf::as_path)),
            3
        );
        assert!(
            other.join(temporary_name("d.exr", DEAD_PID)).exists(),
            "not asked for"
        );
    }

    #[test]
    fn a_temporary_left_under_this_process_id_does_not_block_the_check() {
        // A killed run in a restarted container had the same id as this one.
        let dir = scratch("reused-pid");
        let dest = dir.join("out.exr");
        fs::write(temporary_path(&dest), b"partial").unwrap();
        check_output_path(&dest).unwrap();
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0, "stale file removed");
        fs::write(temporary_path(&dest), b"partial").unwrap();
        StagedFile::write(&dest, b"data").unwrap().commit().unwrap();
        assert_eq!(fs::read(&dest).unwrap(), b"data");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1);
    }

    #[test]
    fn missing_folders_are_made_and_removed_again_unless_kept() {
        let dir = scratch("folders");
        let outputs = [
            dir.join("a/b/out.exr"),
            dir.join("a/c/out.png"),
            dir.join("top.json"),
        ];
        for output in &outputs {
            check_output_path(output).unwrap();
        }
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            0,
            "checking makes nothing"
        );
        let folders = OutputFolders::create(outputs.iter().map(PathBuf::as_path)).unwrap();
        assert_eq!(
            folders.made(),
            [dir.join("a"), dir.join("a/b"), dir.join("a/c")]
        );
        drop(folders);
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            0,
            "a failed render leaves none"
        );
        let folders = OutputFolders::create(outputs.iter().map(PathBuf::as_path)).unwrap();
        folders.keep();
        assert!(dir.join("a/b").is_dir() && dir.join("a/c").is_dir());
        // Made already: nothing to make.
        let again = OutputFolders::create(outputs.iter().map(PathBuf::as_path)).unwrap();
        assert!(again.made().is_empty());
    }

    #[test]
    fn a_folder_that_cannot_be_made_is_named() {
        let dir = scratch("blocked");
        fs::write(dir.join("file"), b"x").unwrap();
        let blocked = dir.join("file/sub/out.exr");
        let err = check_output_path(&blocked).unwrap_err().to_string();
        assert_eq!(
            err,
            format!(
                "{}: cannot create this folder: {} is a file, not a folder",
                dir.join("file/sub").display(),
                dir.join("file").display()
            )
        );
        let err = check_output_path(&dir.join("file/out.png"))
            .unwrap_err()
            .to_string();
        assert!(err.ends_with("is a file, not a folder"), "{err}");
        let err = OutputFolders::create([blocked.as_path()])
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with(&format!(
                "{}: cannot create this folder: ",
                dir.join("file").display()
            )),
            "{err}"
        );
    }

    #[test]
    fn folder_as_file_is_refused() {
        let dir = scratch("check");
        let err = check_output_path(&dir).unwrap_err();
        assert!(err.to_string().contains("is a folder"), "{err}");
        check_output_path(&dir.join("fine.exr")).unwrap();
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0, "probe removed");
    }
}
