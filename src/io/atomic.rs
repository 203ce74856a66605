//! Files written completely or not at all ([`doc::formats`, "Errors"](crate::doc::formats#errors)): every file the crate
//! and the `wmps` command write goes through [`AtomicFile`].
//!
//! A file is written to a temporary file in the target's own folder (so that the final
//! rename stays within one file system), flushed and synced to the disk, and only then
//! renamed over the target — a rename within a folder is atomic, so a reader (or a
//! crash, or a kill) sees the old file or the complete new one, never a part. On any
//! error, and whenever the writer is dropped before [`AtomicFile::commit`], the
//! temporary file is removed. Several files that belong together (a dataset and its
//! truth) are written all or none by [`write_files_atomic`].
//!
//! Temporary names are `.NAME.PID-K.tmp.EXT` beside `NAME.EXT` (hidden on Unix; the
//! extension is kept for writers that infer the format from it).

use super::IoError;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temporary sibling of `target`: `.NAME.PID-K.tmp.EXT` in the same folder.
fn temp_sibling(target: &Path) -> Result<PathBuf, IoError> {
    let name = target
        .file_name()
        .ok_or_else(|| IoError::File {
            path: target.display().to_string(),
            reason: "not a file name".into(),
        })?
        .to_string_lossy()
        .into_owned();
    let k = COUNTER.fetch_add(1, Ordering::Relaxed);
    let pid = std::process::id();
    let temp = match target.extension() {
        Some(ext) => format!(".{name}.{pid}-{k}.tmp.{}", ext.to_string_lossy()),
        None => format!(".{name}.{pid}-{k}.tmp"),
    };
    Ok(target.with_file_name(temp))
}

/// Syncs the folder holding `path`, so that a rename survives a power cut (Unix; a
/// no-op where folders cannot be opened).
fn sync_parent(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// A file being written in place of its target: a temporary file beside it (named
/// `.NAME.PID-K.tmp.EXT`), written through [`Write`] (buffered), synced and renamed over
/// the target by [`commit`](Self::commit), removed if dropped before (see
/// [`crate::io`], "Files written completely or not at all"). A process killed with
/// `SIGKILL` cannot remove its temporary file, but never leaves a partial target.
///
/// ```
/// use std::io::Write;
/// let dir = std::env::temp_dir().join(format!("wmps-atomic-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir)?;
/// let target = dir.join("out.txt");
/// let mut f = wmps::io::AtomicFile::create(&target)?;
/// write!(f, "complete")?;
/// assert!(!target.exists()); // nothing visible before the commit
/// f.commit()?;
/// assert_eq!(std::fs::read_to_string(&target)?, "complete");
/// # std::fs::remove_dir_all(&dir)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    temp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Creates the temporary file beside `target` (which is not touched yet).
    ///
    /// # Errors
    /// [`IoError::File`] naming `target` when the temporary file cannot be created (a
    /// missing or unwritable folder, a path without a file name).
    pub fn create(target: &Path) -> Result<Self, IoError> {
        let temp = temp_sibling(target)?;
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp)
            .map_err(|e| IoError::file(target, &e))?;
        Ok(Self {
            target: target.to_path_buf(),
            temp,
            file: Some(BufWriter::new(file)),
        })
    }

    /// The target.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary file, for a writer that must be given a path (it may truncate and
    /// rewrite it; [`commit`](Self::commit) then syncs what it wrote).
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    /// Flushes and syncs the temporary file and closes it, ready to be renamed: a
    /// [`StagedFile`].
    ///
    /// # Errors
    /// [`IoError::File`] naming the target when the data cannot be written or synced;
    /// the temporary file is then removed.
    pub fn stage(mut self) -> Result<StagedFile, IoError> {
        let target = self.target.clone();
        let err = |e: std::io::Error| IoError::file(&target, &e);
        let Some(w) = self.file.take() else {
            return Err(IoError::File {
                path: target.display().to_string(),
                reason: "already staged".into(),
            });
        };
        // On failure the temporary file is removed here: `Drop` no longer sees it open.
        let temp = self.temp.clone();
        let fail = |e: IoError| {
            let _ = std::fs::remove_file(&temp);
            e
        };
        let file = w.into_inner().map_err(|e| fail(err(e.into_error())))?;
        file.sync_all().map_err(|e| fail(err(e)))?;
        drop(file);
        let staged = StagedFile {
            target: std::mem::take(&mut self.target),
            temp: std::mem::take(&mut self.temp),
            done: false,
        };
        Ok(staged)
    }

    /// [`stage`](Self::stage), then renames the temporary file over the target.
    ///
    /// # Errors
    /// As [`stage`](Self::stage) and [`StagedFile::commit`]; no temporary file is left.
    pub fn commit(self) -> Result<(), IoError> {
        self.stage()?.commit()
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.file {
            Some(f) => f.write(buf),
            None => Err(std::io::Error::other("file already staged")),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(f) = self.file.take() {
            // Not committed: the partial file goes.
            drop(f.into_parts());
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// A complete, synced temporary file waiting to be renamed over its target
/// ([`AtomicFile::stage`]). Removed if dropped before [`commit`](Self::commit).
#[derive(Debug)]
pub struct StagedFile {
    target: PathBuf,
    temp: PathBuf,
    done: bool,
}

impl StagedFile {
    /// The target.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Renames the temporary file over the target.
    ///
    /// # Errors
    /// [`IoError::File`] naming the target when the rename fails (the target is then
    /// untouched and the temporary file removed).
    pub fn commit(mut self) -> Result<(), IoError> {
        std::fs::rename(&self.temp, &self.target).map_err(|e| IoError::file(&self.target, &e))?;
        self.done = true;
        sync_parent(&self.target);
        Ok(())
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `path` atomically ([`AtomicFile`]).
///
/// # Errors
/// [`IoError::File`] naming `path`; the target is then untouched and no temporary file
/// is left.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|e| IoError::file(path, &e))?;
    f.commit()
}

/// Writes several files all or none: the paths are checked to be distinct
/// ([`check_distinct`], each named by its label), every file is written and synced to
/// its temporary file, and only then are they renamed, in order; if a rename fails, the
/// targets already renamed are removed (so none of the set is left — a target that
/// existed before is then gone, never half-replaced) and the other temporary files too.
///
/// # Errors
/// [`IoError::SameFile`] for two paths naming one file; [`IoError::File`] naming the
/// file that could not be written.
pub fn write_files_atomic(files: &[(&str, &Path, &[u8])]) -> Result<(), IoError> {
    let labelled: Vec<(&str, &Path)> = files.iter().map(|(l, p, _)| (*l, *p)).collect();
    check_distinct(&labelled)?;
    let mut staged = Vec::with_capacity(files.len());
    for (_, path, bytes) in files {
        let mut f = AtomicFile::create(path)?;
        f.write_all(bytes).map_err(|e| IoError::file(path, &e))?;
        staged.push(f.stage()?);
    }
    let mut committed: Vec<PathBuf> = Vec::with_capacity(staged.len());
    for s in staged {
        let target = s.target().to_path_buf();
        if let Err(e) = s.commit() {
            // The rest of `staged` is dropped with the iterator: their temporaries go.
            for t in &committed {
                let _ = std::fs::remove_file(t);
            }
            return Err(e);
        }
        committed.push(target);
    }
    Ok(())
}

/// The canonical spelling of `path`: the whole path resolved when it exists (symbolic
/// links followed), else its folder resolved and its file name appended.
fn canonical(path: &Path) -> PathBuf {
    if let Ok(c) = std::fs::canonicalize(path) {
        return c;
    }
    let parent = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    match (std::fs::canonicalize(parent), path.file_name()) {
        (Ok(d), Some(name)) => d.join(name),
        _ => path.to_path_buf(),
    }
}

/// Whether `a` and `b` name the same file, whatever their spelling (`./x`, `d/../x`, a
/// symbolic link, on Unix a hard link): the canonical folder and file name are compared,
/// and, when both exist, the files' identities.
pub fn same_file(a: &Path, b: &Path) -> bool {
    if canonical(a) == canonical(b) {
        return true;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    false
}

/// Refuses two of the labelled paths that name the same file ([`same_file`]): outputs
/// that would overwrite each other, or an output that would overwrite an input.
///
/// ```
/// use std::path::Path;
/// let e = wmps::io::check_distinct(&[("--out", Path::new("a.json")), ("--truth", Path::new("./a.json"))])
///     .unwrap_err();
/// assert_eq!(e.to_string(), "--out a.json and --truth ./a.json name the same file");
/// ```
///
/// # Errors
/// [`IoError::SameFile`] naming the first such pair.
pub fn check_distinct(paths: &[(&str, &Path)]) -> Result<(), IoError> {
    for (i, (la, a)) in paths.iter().enumerate() {
        for (lb, b) in &paths[i + 1..] {
            if same_file(a, b) {
                return Err(IoError::SameFile {
                    first: format!("{la} {}", a.display()),
                    second: format!("{lb} {}", b.display()),
                });
            }
        }
    }
    Ok(())
}
