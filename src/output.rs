//! Files that appear only when complete: [`AtomicFile`]; outputs checked before work starts:
//! [`check_paths`]; and no temporary file left behind by a signal: [`clean_up_on_signals`].
//!
//! Output is written under a hidden temporary name beside its final path and renamed onto
//! that path by [`AtomicFile::commit`]. A rename within one directory is atomic, so a reader
//! (or a user after a crash or Ctrl-C) sees either the previous file or the finished one,
//! never a half-written file. Every temporary name that exists is held in one registry of the
//! process; [`clean_up_on_signals`] removes them all on SIGINT, SIGTERM or SIGHUP and exits
//! with 128 + the signal's number (130, 143, 129), as a shell reports a run killed by it.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, ErrorKind, Write};
use std::os::fd::FromRawFd;
use std::os::unix::ffi::{OsStrExt, OsStringExt};
use std::os::unix::fs::{FileExt, MetadataExt};
use std::path::{Component, Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// The longest file name (in bytes) that the common Linux and macOS file systems take
/// (`NAME_MAX`); temporary names are cut to fit it.
pub const NAME_MAX: usize = 255;

/// An output file that cannot be created, written or put in place. Each variant names the
/// path the user asked for (not the temporary name) and, where it can tell, what to do.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The file could not be created.
    #[error("cannot create `{}`: {}{}", .path.display(), os_message(.io), create_hint(.io))]
    Create {
        /// The path asked for.
        path: PathBuf,
        /// The underlying failure.
        io: io::Error,
    },
    /// Writing to the file (under its temporary name) failed.
    #[error("cannot write `{}`: {}{}", .path.display(), os_message(.io), write_hint(.io))]
    Write {
        /// The path asked for.
        path: PathBuf,
        /// The underlying failure.
        io: io::Error,
    },
    /// An output is the same file as an input, or as another output of the same run.
    #[error(
        "`{}` ({flag}) is the same file as {what} `{}`: {why}; give {flag} another path",
        .path.display(),
        .other.display()
    )]
    Clash {
        /// The output asked for.
        path: PathBuf,
        /// The option that names it, e.g. `-o`.
        flag: String,
        /// The input or output it clashes with.
        other: PathBuf,
        /// What that other path is, e.g. "the model file" or "the output of --curves".
        what: String,
        /// What writing it would do.
        why: &'static str,
    },
    /// The finished file could not be renamed onto its path.
    #[error("cannot move the finished file into place at `{}`: {}", .path.display(), os_message(.io))]
    Commit {
        /// The path asked for.
        path: PathBuf,
        /// The underlying failure.
        io: io::Error,
    },
}

/// The OS message without its " (os error N)" suffix, which tells users nothing.
pub(crate) fn os_message(e: &io::Error) -> String {
    let s = e.to_string();
    match s.rfind(" (os error ") {
        Some(at) => s[..at].to_string(),
        None => s,
    }
}

fn create_hint(e: &io::Error) -> &'static str {
    match e.kind() {
        ErrorKind::NotFound => " (create the directory first)",
        ErrorKind::PermissionDenied => {
            " (the directory is not writable: choose another output path or change its permissions)"
        }
        ErrorKind::NotADirectory => " (a parent of the path is a file, not a directory)",
        ErrorKind::IsADirectory => " (give the path of a file, not of a directory)",
        ErrorKind::ReadOnlyFilesystem => " (the file system is read-only: write somewhere else)",
        ErrorKind::StorageFull => " (the disk is full: free some space)",
        _ => "",
    }
}

fn write_hint(e: &io::Error) -> &'static str {
    match e.kind() {
        ErrorKind::StorageFull => " (the disk is full: free some space or write elsewhere)",
        ErrorKind::QuotaExceeded => " (the disk quota is exceeded: free some space or write elsewhere)",
        _ => "",
    }
}

/// The temporary files and scratch directories that exist, by the number in their names, with
/// the paths they will take. One lock guards them, so a file is never created, renamed or
/// removed while the signal path cleans up; that path keeps the lock until the process exits,
/// so a thread that asks for it afterwards waits for the exit.
struct Registry {
    live: BTreeMap<u64, (PathBuf, PathBuf)>,
    dirs: BTreeMap<u64, PathBuf>,
    next: u64,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    live: BTreeMap::new(),
    dirs: BTreeMap::new(),
    next: 0,
});

/// The registry, also after a panic elsewhere: its data stays consistent under the lock.
fn registry() -> MutexGuard<'static, Registry> {
    REGISTRY.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The temporary files of this process that exist now, each with the path it will take.
pub fn live_temp_files() -> Vec<(PathBuf, PathBuf)> {
    registry().live.values().cloned().collect()
}

/// The hidden temporary name for an output called `name`: `.NAME.PID.N.tmp`, with `NAME` cut
/// (at a character boundary where the name is UTF-8) so that the whole fits in [`NAME_MAX`]
/// bytes.
fn temp_name(name: &std::ffi::OsStr, n: u64) -> OsString {
    let suffix = format!(".{}.{n}.tmp", std::process::id());
    let room = NAME_MAX - 1 - suffix.len();
    let bytes = name.as_bytes();
    let mut cut = bytes.len().min(room);
    while cut > 0 && cut < bytes.len() && bytes[cut] & 0xC0 == 0x80 {
        cut -= 1;
    }
    let mut tmp = Vec::with_capacity(NAME_MAX);
    tmp.push(b'.');
    tmp.extend_from_slice(&bytes[..cut]);
    tmp.extend_from_slice(suffix.as_bytes());
    OsString::from_vec(tmp)
}

/// A file written under a temporary name in the same directory and renamed onto its path when
/// complete; dropped without [`commit`](Self::commit), it is removed, so a failed run leaves
/// nothing half-written.
///
/// An output that is a symlink is written through the link: the temporary file goes beside the
/// link's target and replaces the target, so the link stays. An output that exists and is not
/// a regular file (a device such as `/dev/null`, a FIFO) is written straight to, with no
/// temporary file and no rename, so the device node is kept; what a failed run wrote there
/// cannot be taken back.
///
/// It supports both sequential writes, through the buffered [`writer`](Self::writer), and
/// positioned writes ([`write_at`](Self::write_at), or [`FileExt`] on [`file`](Self::file)),
/// which let a writer fill a file in any order. Positioned writes bypass the buffer, so keep
/// them off the byte ranges written through the writer: buffered bytes reach the file when the
/// buffer fills or at `commit`.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    /// The temporary file, renamed onto `target` at commit; `None` for an output that is not a
    /// regular file (a device, a FIFO), which is written in place.
    tmp: Option<PathBuf>,
    target: PathBuf,
    id: u64,
    writer: BufWriter<File>,
    committed: bool,
}

impl AtomicFile {
    /// Creates the temporary file beside `path` (beside its target, when `path` is a symlink),
    /// or opens `path` for writing in place when it is a device or a FIFO. An existing file at
    /// `path` is left alone until `commit` replaces it.
    ///
    /// # Errors
    /// [`OutputError::Create`] naming `path`, e.g. when its directory is missing or not
    /// writable.
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        let fail = |io| OutputError::Create {
            path: path.to_path_buf(),
            io,
        };
        if path.is_dir() {
            return Err(fail(io::Error::new(ErrorKind::IsADirectory, "it is a directory")));
        }
        let target = write_target(path);
        if let Ok(m) = fs::metadata(&target) {
            if !m.is_file() {
                // Not under the registry's lock: opening a FIFO waits for its reader.
                let file = OpenOptions::new().write(true).open(&target).map_err(fail)?;
                return Ok(AtomicFile {
                    path: path.to_path_buf(),
                    tmp: None,
                    target,
                    id: u64::MAX,
                    writer: BufWriter::new(file),
                    committed: false,
                });
            }
        }
        let name = target.file_name().ok_or_else(|| {
            fail(io::Error::new(
                ErrorKind::InvalidInput,
                "the path has no file name (give the path of a file)",
            ))
        })?;
        // Several files may be in flight at once (threads, or one path written twice): the pid
        // and a counter keep their temporary names apart. The file is created under the
        // registry's lock, so the signal path either sees it or stops it from being made.
        let mut reg = registry();
        let id = reg.next;
        reg.next += 1;
        let tmp = target.with_file_name(temp_name(name, id));
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(fail)?;
        reg.live.insert(id, (tmp.clone(), path.to_path_buf()));
        drop(reg);
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp: Some(tmp),
            target,
            id,
            writer: BufWriter::new(file),
            committed: false,
        })
    }

    /// The path the file will have once committed.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The underlying file, for positioned writes (see the type's note on mixing them with
    /// [`writer`](Self::writer)).
    pub fn file(&mut self) -> &mut File {
        self.writer.get_mut()
    }

    /// A buffered writer for sequential writes from the current position.
    pub fn writer(&mut self) -> &mut BufWriter<File> {
        &mut self.writer
    }

    /// Writes all of `bytes` at byte `offset`, growing the file as needed.
    ///
    /// # Errors
    /// [`OutputError::Write`] naming the file's path.
    pub fn write_at(&self, offset: u64, bytes: &[u8]) -> Result<(), OutputError> {
        self.writer
            .get_ref()
            .write_all_at(bytes, offset)
            .map_err(|io| self.write_error(io))
    }

    /// Wraps an I/O failure from [`file`](Self::file) or [`writer`](Self::writer) so that it
    /// names the file's path.
    pub fn write_error(&self, io: io::Error) -> OutputError {
        OutputError::Write {
            path: self.path.clone(),
            io,
        }
    }

    /// Flushes the buffer and renames the file onto its path, replacing any file there. The
    /// data is not fsynced: this guards against failed runs, not against power loss.
    ///
    /// # Errors
    /// [`OutputError::Write`] when the flush fails, [`OutputError::Commit`] when the rename
    /// does; either way the temporary file is removed.
    pub fn commit(mut self) -> Result<(), OutputError> {
        self.writer.flush().map_err(|io| self.write_error(io))?;
        let Some(tmp) = &self.tmp else {
            self.committed = true;
            return Ok(());
        };
        let mut reg = registry();
        fs::rename(tmp, &self.target).map_err(|io| OutputError::Commit {
            path: self.path.clone(),
            io,
        })?;
        reg.live.remove(&self.id);
        self.committed = true;
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let (false, Some(tmp)) = (self.committed, &self.tmp) {
            let mut reg = registry();
            // Best effort: a drop cannot report failure, and the name is hidden anyway.
            let _ = fs::remove_file(tmp);
            reg.live.remove(&self.id);
        }
    }
}

/// The path an output at `path` is written to: `path` itself, or, where it is a symlink, the
/// file the link leads to (also when that does not exist yet), so that the write goes through
/// the link.
fn write_target(path: &Path) -> PathBuf {
    let mut target = path.to_path_buf();
    // As the kernel does, give up on a chain of more than 40 links.
    for _ in 0..40 {
        match fs::symlink_metadata(&target) {
            Ok(m) if m.file_type().is_symlink() => match fs::read_link(&target) {
                Ok(to) => {
                    let base = target.parent().unwrap_or(Path::new(""));
                    target = base.join(to);
                }
                Err(_) => break,
            },
            _ => break,
        }
    }
    target
}

/// The signals after which [`clean_up_on_signals`] removes the temporary files: Ctrl-C, `kill`
/// and a closed terminal.
pub const CLEANUP_SIGNALS: [i32; 3] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
];

/// Removes every temporary file of the process when SIGINT, SIGTERM or SIGHUP arrives, says so
/// on stderr, and exits with 128 + the signal's number: 130, 143 or 129. A second signal during
/// the cleanup ends the process at once, with 128 + its number, leaving what is not yet removed.
///
/// The signals are taken by `signal-hook`, whose handler only wakes a thread started here;
/// that thread does the cleanup in ordinary code. It holds the registry's lock from the
/// cleanup to the exit, so no output is created or renamed into place after it. A program
/// calls this once, at start, before it creates outputs; a library that embeds cand-gpu and
/// handles signals itself leaves it out.
///
/// # Errors
/// The OS error when the handlers cannot be installed or the thread cannot start.
pub fn clean_up_on_signals() -> io::Result<()> {
    let mut signals = signal_hook::iterator::Signals::new(CLEANUP_SIGNALS)?;
    std::thread::Builder::new().name("cand-signals".into()).spawn(move || {
        if let Some(signal) = signals.forever().next() {
            // A second signal ends the process at once, so a cleanup that hangs (a file system
            // that does not answer) can still be interrupted.
            let now = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
            for s in CLEANUP_SIGNALS {
                let _ = signal_hook::flag::register_conditional_shutdown(s, 128 + s, now.clone());
            }
            let removed = remove_all_temp_files();
            let name = match signal {
                signal_hook::consts::SIGINT => "SIGINT",
                signal_hook::consts::SIGTERM => "SIGTERM",
                _ => "SIGHUP",
            };
            // Straight to file descriptor 2, not through `io::stderr()`: the thread that is
            // interrupted may hold that handle's lock for its whole run.
            // SAFETY: the Rust runtime opens descriptors 0 to 2 (on /dev/null if need be)
            // before `main`, so 2 is an open descriptor; `ManuallyDrop` leaves it open.
            let mut err = std::mem::ManuallyDrop::new(unsafe { File::from_raw_fd(2) });
            // Below a progress line, when one is drawn.
            if std::io::IsTerminal::is_terminal(&*err) {
                let _ = writeln!(err);
            }
            let _ = write!(err, "interrupted by {name}");
            if !removed.is_empty() {
                let names: Vec<String> = removed.iter().map(|p| format!("`{}`", p.display())).collect();
                let _ = write!(err, ": removed the unfinished {}", names.join(", "));
            }
            let _ = writeln!(err);
            // `_exit`: no at-exit hooks run while other threads still hold the device.
            signal_hook::low_level::exit(128 + signal);
        }
    })?;
    Ok(())
}

/// Removes every temporary file and scratch directory; returns the outputs they were for.
/// The registry's lock is kept (leaked) until the process exits, so no new one is made.
fn remove_all_temp_files() -> Vec<PathBuf> {
    let mut reg = registry();
    let mut outputs = Vec::new();
    for (tmp, path) in reg.live.values() {
        if fs::remove_file(tmp).is_ok() {
            outputs.push(path.clone());
        }
    }
    reg.live.clear();
    for dir in reg.dirs.values() {
        let _ = fs::remove_dir_all(dir);
    }
    reg.dirs.clear();
    std::mem::forget(reg);
    outputs
}

/// A directory for scratch files in the system's temporary directory, removed with all it
/// holds when dropped, and by the signal cleanup of [`clean_up_on_signals`].
#[derive(Debug)]
pub struct ScratchDir {
    path: PathBuf,
    id: u64,
}

impl ScratchDir {
    /// Creates `PREFIX-PID-N` in the system's temporary directory.
    ///
    /// # Errors
    /// The OS error when the directory cannot be created.
    pub fn new(prefix: &str) -> io::Result<Self> {
        let mut reg = registry();
        let id = reg.next;
        reg.next += 1;
        let path = std::env::temp_dir().join(format!("{prefix}-{}-{id}", std::process::id()));
        fs::create_dir(&path)?;
        reg.dirs.insert(id, path.clone());
        Ok(ScratchDir { path, id })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let mut reg = registry();
        // Best effort, as for an unfinished AtomicFile.
        let _ = fs::remove_dir_all(&self.path);
        reg.dirs.remove(&self.id);
    }
}

/// What a path names, for telling whether writing one path destroys another: the device and
/// inode of an existing file (through symlinks, `./a` and `a`), else the absolute path with
/// `.`, `..` and symlinks of its existing directories resolved.
///
/// A file with several hard links also carries its canonical path, so that two of its links
/// differ: an output is written to a temporary file and renamed onto its own name, which
/// replaces that one link and leaves the file, and so the input read through another link,
/// untouched.
#[derive(Debug, PartialEq, Eq)]
enum Identity {
    Inode(u64, u64, Option<PathBuf>),
    Path(PathBuf),
}

/// `None` for an existing file that is neither a regular file nor a directory (a terminal, a
/// device, a FIFO): such a file is not destroyed by being written, and `/dev/stdin` and
/// `/dev/stdout` on one terminal are one inode.
fn identity(path: &Path) -> Option<Identity> {
    if let Ok(m) = fs::metadata(path) {
        let link = (m.nlink() > 1).then(|| fs::canonicalize(path).ok()).flatten();
        return (m.is_file() || m.is_dir()).then(|| Identity::Inode(m.dev(), m.ino(), link));
    }
    Some(identity_of_new(path))
}

/// A file that does not exist yet: the longest prefix of its absolute path, as written, that
/// exists, resolved by the OS (symlinks, then `..` after them, as the kernel walks a path),
/// then the rest with `.` and `..` resolved as text, since nothing there exists to follow.
fn identity_of_new(path: &Path) -> Identity {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let components: Vec<Component> = absolute.components().collect();
    let (mut base, rest) = (1..=components.len())
        .rev()
        .find_map(|k| {
            let prefix: PathBuf = components[..k].iter().collect();
            fs::canonicalize(prefix).ok().map(|real| (real, &components[k..]))
        })
        .unwrap_or((PathBuf::new(), &components[..]));
    for c in rest {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                base.pop();
            }
            other => base.push(other),
        }
    }
    Identity::Path(base)
}

/// Refuses, before any work, an output whose directory is missing, is not a directory or is
/// not writable, with the message that [`AtomicFile::create`] would give after the work. An
/// output that exists and is not a regular file (a device, a FIFO) is written in place and
/// needs no writable directory.
fn check_directory(path: &Path) -> Result<(), OutputError> {
    let fail = |io| OutputError::Create {
        path: path.to_path_buf(),
        io,
    };
    let target = write_target(path);
    if fs::metadata(&target).is_ok_and(|m| !m.is_file()) {
        return Ok(());
    }
    let dir = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match fs::metadata(dir) {
        Err(io) => return Err(fail(io)),
        Ok(m) if !m.is_dir() => {
            return Err(fail(io::Error::new(ErrorKind::NotADirectory, "Not a directory")));
        }
        Ok(_) => {}
    }
    rustix::fs::access(dir, rustix::fs::Access::WRITE_OK).map_err(|e| fail(e.into()))
}

/// Checks, before any work, that no output of a run is one of its inputs or another of its
/// outputs: writing it would destroy the input, or one output would replace the other.
///
/// `inputs` pairs each input path with what it is ("the model file"); `outputs` pairs each
/// output path with the option that names it (`-o`, `--curves`). Two paths are one file when
/// they reach the same device and inode (through symlinks, `./a` and `a`), but not when they
/// are two hard links of one file, since the output's rename only replaces its own link; for
/// files that do not exist yet, when their normalised absolute paths agree. An output that is
/// a symlink is compared as the file the write reaches through it. Files that are neither
/// regular files nor directories (terminals, devices, FIFOs) are never a clash. It also checks
/// that each output's directory exists and is writable.
///
/// # Errors
/// [`OutputError::Clash`] naming the output, its option, the other path and the fix;
/// [`OutputError::Create`] with the fix when an output's directory is missing or not writable.
pub fn check_paths(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> Result<(), OutputError> {
    for (_, path) in outputs {
        check_directory(path)?;
    }
    let inputs: Vec<_> = inputs.iter().map(|(what, p)| (*what, *p, identity(p))).collect();
    let outputs: Vec<_> = outputs
        .iter()
        .map(|(flag, p)| (*flag, *p, identity(&write_target(p))))
        .collect();
    for (i, (flag, path, id)) in outputs.iter().enumerate() {
        if id.is_none() {
            continue;
        }
        let clash = |other: &Path, what: String, why| OutputError::Clash {
            path: path.to_path_buf(),
            flag: flag.to_string(),
            other: other.to_path_buf(),
            what,
            why,
        };
        if let Some((what, other, _)) = inputs.iter().find(|(_, _, input)| input == id) {
            return Err(clash(other, what.to_string(), "writing it would destroy the input"));
        }
        if let Some((other_flag, other, _)) = outputs[..i].iter().find(|(_, _, o)| o == id) {
            return Err(clash(
                other,
                format!("the output of {other_flag}"),
                "one output would replace the other",
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn commit_puts_the_file_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bin");
        let mut f = AtomicFile::create(&path).unwrap();
        f.writer().write_all(b"head").unwrap();
        f.write_at(6, b"tail").unwrap();
        f.write_at(4, b"--").unwrap();
        assert_eq!(
            entries(dir.path()).len(),
            1,
            "only the temporary file exists before commit"
        );
        assert!(!path.exists());
        f.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"head--tail");
        assert_eq!(entries(dir.path()), ["a.bin"]);
    }

    #[test]
    fn commit_replaces_an_existing_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        fs::write(&path, "old contents, longer").unwrap();
        let mut f = AtomicFile::create(&path).unwrap();
        f.writer().write_all(b"new").unwrap();
        assert_eq!(
            fs::read(&path).unwrap(),
            b"old contents, longer",
            "old file kept until commit"
        );
        f.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"new");
    }

    #[test]
    fn drop_without_commit_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bin");
        {
            let mut f = AtomicFile::create(&path).unwrap();
            f.writer().write_all(&[1; 10_000]).unwrap();
            f.write_at(0, b"x").unwrap();
        }
        assert!(entries(dir.path()).is_empty());
    }

    #[test]
    fn two_files_for_one_path_do_not_collide() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bin");
        let a = AtomicFile::create(&path).unwrap();
        let b = AtomicFile::create(&path).unwrap();
        a.write_at(0, b"a").unwrap();
        b.write_at(0, b"b").unwrap();
        a.commit().unwrap();
        b.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"b");
        assert_eq!(entries(dir.path()), ["a.bin"]);
    }

    #[test]
    fn missing_directory_error_names_the_path_and_the_fix() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out").join("x.npy");
        let err = AtomicFile::create(&path).unwrap_err();
        assert!(matches!(err, OutputError::Create { .. }));
        let msg = err.to_string();
        assert_eq!(
            msg,
            format!(
                "cannot create `{}`: No such file or directory (create the directory first)",
                path.display()
            )
        );
    }

    #[test]
    fn a_directory_is_not_a_file_name() {
        let dir = tempfile::tempdir().unwrap();
        let err = AtomicFile::create(dir.path()).unwrap_err();
        assert!(err.to_string().contains("is a directory"), "{err}");
        assert!(entries(dir.path()).is_empty());
    }

    #[test]
    fn temp_names_fit_name_max_whatever_the_output_name() {
        let dir = tempfile::tempdir().unwrap();
        for name in [
            "a".repeat(254),
            format!("{}.npy", "é".repeat(125)),
            "b".repeat(NAME_MAX),
        ] {
            let path = dir.path().join(&name);
            let tmp = temp_name(path.file_name().unwrap(), u64::MAX);
            assert!(tmp.len() <= NAME_MAX, "{} bytes", tmp.len());
            assert!(tmp.to_str().is_some(), "cut inside a character: {tmp:?}");
            let mut f = AtomicFile::create(&path).unwrap();
            f.writer().write_all(b"x").unwrap();
            f.commit().unwrap();
            assert_eq!(entries(dir.path()), [name.clone()]);
            fs::remove_file(&path).unwrap();
        }
    }

    #[test]
    fn the_registry_holds_each_temp_file_until_commit_or_drop() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.bin");
        let live = |p: &Path| live_temp_files().iter().filter(|(_, out)| out == p).count();
        let a = AtomicFile::create(&path).unwrap();
        let b = AtomicFile::create(&path).unwrap();
        assert_eq!(live(&path), 2);
        let tmp: Vec<PathBuf> = live_temp_files()
            .into_iter()
            .filter(|(_, o)| o == &path)
            .map(|t| t.0)
            .collect();
        assert!(tmp.iter().all(|t| t.exists() && t.parent() == Some(dir.path())));
        a.commit().unwrap();
        assert_eq!(live(&path), 1);
        drop(b);
        assert_eq!(live(&path), 0);
        assert_eq!(entries(dir.path()), ["r.bin"]);
    }

    #[test]
    fn an_output_may_not_be_an_input_or_another_output() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let model = d.join("m.toml");
        fs::write(&model, "x").unwrap();
        std::os::unix::fs::symlink(&model, d.join("link.toml")).unwrap();
        fs::hard_link(&model, d.join("hard.toml")).unwrap();
        fs::create_dir(d.join("sub")).unwrap();
        let input = [("the model file", model.as_path())];
        for same in [
            model.clone(),
            d.join("link.toml"),
            d.join("sub/../m.toml"),
            d.join("./m.toml"),
        ] {
            let e = check_paths(&input, &[("-o", &same)]).unwrap_err().to_string();
            assert_eq!(
                e,
                format!(
                    "`{}` (-o) is the same file as the model file `{}`: writing it would destroy the input; \
                     give -o another path",
                    same.display(),
                    model.display()
                )
            );
        }
        // Outputs that do not exist yet, named two ways.
        let (a, b) = (d.join("o.obj"), d.join("sub/../o.obj"));
        let e = check_paths(&input, &[("--curves", &a), ("-o", &b)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("(-o) is the same file as the output of --curves"), "{e}");
        assert!(e.contains("one output would replace the other"), "{e}");
        check_paths(&input, &[("--curves", &a), ("-o", &d.join("o.xyz"))]).unwrap();
        check_paths(&[], &[("-o", &d.join("sub/m.toml"))]).unwrap();
        // A hard link is replaced by the output's rename; the input keeps its data.
        check_paths(&input, &[("-o", &d.join("hard.toml"))]).unwrap();
        let mut f = AtomicFile::create(&d.join("hard.toml")).unwrap();
        f.writer().write_all(b"new").unwrap();
        f.commit().unwrap();
        assert_eq!(fs::read(&model).unwrap(), b"x");
    }

    #[test]
    fn relative_paths_are_compared_as_absolute_ones() {
        let cwd = std::env::current_dir().unwrap();
        let name = format!("not-there-{}.npy", std::process::id());
        let (a, b) = (PathBuf::from(&name), PathBuf::from(format!("./{name}")));
        assert_eq!(identity(&a), identity(&b));
        assert_eq!(identity(&a), identity(&cwd.join(&name)));
        assert!(identity(&a).is_some());
        assert!(check_paths(&[("the field", &a)], &[("-o", &b)]).is_err());
    }

    #[test]
    fn a_device_or_a_fifo_is_written_in_place_not_replaced() {
        use std::os::unix::fs::FileTypeExt;
        let mut f = AtomicFile::create(Path::new("/dev/null")).unwrap();
        f.writer().write_all(b"gone").unwrap();
        f.commit().unwrap();
        assert!(fs::metadata("/dev/null").unwrap().file_type().is_char_device());
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
        assert!(made.success());
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || fs::read(fifo).unwrap())
        };
        let mut f = AtomicFile::create(&fifo).unwrap();
        f.writer().write_all(b"through the pipe").unwrap();
        f.commit().unwrap();
        assert_eq!(reader.join().unwrap(), b"through the pipe");
        assert!(fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
        assert_eq!(entries(dir.path()), ["pipe"]);
        check_paths(&[], &[("-o", &fifo), ("--curves", Path::new("/dev/null"))]).unwrap();
    }

    #[test]
    fn a_symlinked_output_is_written_through_the_link() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        fs::create_dir(d.join("real")).unwrap();
        fs::write(d.join("real/a.txt"), "old").unwrap();
        std::os::unix::fs::symlink("real/a.txt", d.join("link")).unwrap();
        std::os::unix::fs::symlink("real/new.txt", d.join("dangling")).unwrap();
        for (link, target) in [("link", "real/a.txt"), ("dangling", "real/new.txt")] {
            let mut f = AtomicFile::create(&d.join(link)).unwrap();
            f.writer().write_all(b"new").unwrap();
            f.commit().unwrap();
            assert!(fs::symlink_metadata(d.join(link)).unwrap().file_type().is_symlink());
            assert_eq!(fs::read(d.join(target)).unwrap(), b"new");
        }
        assert_eq!(entries(d), ["dangling", "link", "real"]);
        assert_eq!(entries(&d.join("real")), ["a.txt", "new.txt"]);
        // What is compared is what is written: the link's target, existing or not.
        fs::remove_file(d.join("real/new.txt")).unwrap();
        let e = check_paths(
            &[],
            &[("--curves", &d.join("real/new.txt")), ("-o", &d.join("dangling"))],
        );
        assert!(matches!(e, Err(OutputError::Clash { .. })), "{e:?}");
    }

    #[test]
    fn a_missing_or_unusable_directory_is_refused_before_work() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        fs::write(d.join("file"), "x").unwrap();
        let missing = d.join("nod/x.png");
        let e = check_paths(&[], &[("-o", &missing)]).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "cannot create `{}`: No such file or directory (create the directory first)",
                missing.display()
            )
        );
        let e = check_paths(&[], &[("-o", &d.join("file/x.png"))])
            .unwrap_err()
            .to_string();
        assert!(e.contains("a parent of the path is a file, not a directory"), "{e}");
        check_paths(&[], &[("-o", &d.join("x.png"))]).unwrap();
        assert_eq!(entries(d), ["file"]);
    }

    #[test]
    fn dot_dot_after_a_symlink_is_resolved_as_the_os_does() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        fs::create_dir_all(d.join("real/deep")).unwrap();
        std::os::unix::fs::symlink("real/deep", d.join("l")).unwrap();
        // `l/..` is `real`, not `d`.
        check_paths(&[], &[("--curves", &d.join("l/../o.obj")), ("-o", &d.join("o.obj"))]).unwrap();
        let e = check_paths(
            &[],
            &[("--curves", &d.join("l/../x.obj")), ("-o", &d.join("real/x.obj"))],
        );
        assert!(matches!(e, Err(OutputError::Clash { .. })), "{e:?}");
        // `..` past what exists is resolved as text.
        assert_eq!(identity(&d.join("new/../x.obj")), identity(&d.join("x.obj")));
    }

    #[test]
    fn a_scratch_dir_goes_with_everything_in_it() {
        let dir = ScratchDir::new("cand-gpu-test-scratch").unwrap();
        let path = dir.path().to_path_buf();
        fs::write(path.join("a"), "x").unwrap();
        fs::create_dir(path.join("b")).unwrap();
        assert!(registry().dirs.values().any(|d| d == &path));
        drop(dir);
        assert!(!path.exists());
        assert!(!registry().dirs.values().any(|d| d == &path));
    }
}
