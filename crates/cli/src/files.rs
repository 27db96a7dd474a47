//! The files a command reads and writes, and the temporary files it makes.
//!
//! - [`FileRoles`]: every command that writes registers its inputs and
//!   outputs before it opens anything; an output that is the same file as
//!   an input or as another output is a usage error naming both paths.
//!   Files are compared by identity, not by spelling: device and inode for
//!   an existing file (so `./a.las`, `a.las`, a hard link and a symlink are
//!   one file), canonical parent directory and name for a file yet to be
//!   made.
//! - [`Temporary`]: a path of our own (unique name) that is removed when the
//!   guard drops, on every error path, and by [`remove_temporaries_on_signals`]
//!   on SIGINT/SIGTERM.
//! - [`UsageError`]: an error the command line's user made (exit code 2).

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Result;

/// A mistake in the command line (exit code 2, DESIGN §4), as opposed to a
/// runtime error (exit code 1).
#[derive(Debug)]
pub struct UsageError(pub String);

impl fmt::Display for UsageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A usage error (exit code 2) with this message.
pub fn usage(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UsageError(message.into()))
}

/// Whether an error (anywhere in its chain) is a usage error.
pub fn is_usage_error(error: &anyhow::Error) -> bool {
    error.chain().any(|e| e.is::<UsageError>())
}

/// A usage error unless `path` ends in one of `extensions` (any case):
/// a file is written in the format its name says.
pub fn require_extension(path: &Path, what: &str, extensions: &[&str]) -> Result<()> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    if ext.as_deref().is_some_and(|e| extensions.contains(&e)) {
        return Ok(());
    }
    let list: Vec<String> = extensions.iter().map(|e| format!(".{e}")).collect();
    Err(usage(format!(
        "{what} {}: the name must end in {} (the format follows the extension)",
        path.display(),
        list.join(" or ")
    )))
}

/// A usage error unless `path` names a LAS or LAZ cloud.
pub fn require_cloud_extension(path: &Path) -> Result<()> {
    require_extension(path, "output cloud", &["las", "laz"])
}

/// What identifies a file whatever the path's spelling.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Identity {
    /// An existing file: device and inode (symlinks followed).
    Existing { device: u64, inode: u64 },
    /// A file yet to be made: its canonical parent directory joined with its name.
    New(PathBuf),
}

fn identity(path: &Path) -> Identity {
    if let Ok(meta) = std::fs::metadata(path) {
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            return Identity::Existing {
                device: meta.dev(),
                inode: meta.ino(),
            };
        }
        #[cfg(not(unix))]
        {
            let _ = meta;
            if let Ok(canonical) = path.canonicalize() {
                return Identity::New(canonical);
            }
        }
    }
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match (parent.canonicalize(), path.file_name()) {
        (Ok(dir), Some(name)) => Identity::New(dir.join(name)),
        _ => Identity::New(path.to_path_buf()),
    }
}

/// Whether a file is read or written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Input,
    Output,
}

/// The inputs and outputs of one command, checked before anything is opened.
#[derive(Debug, Default)]
pub struct FileRoles {
    files: Vec<(Role, PathBuf)>,
}

impl FileRoles {
    /// No files yet.
    pub fn new() -> Self {
        FileRoles::default()
    }

    /// A file the command reads.
    pub fn input(mut self, path: impl AsRef<Path>) -> Self {
        self.files.push((Role::Input, path.as_ref().to_path_buf()));
        self
    }

    /// A file the command reads, when given.
    pub fn input_opt(self, path: Option<impl AsRef<Path>>) -> Self {
        match path {
            Some(p) => self.input(p),
            None => self,
        }
    }

    /// A file the command writes.
    pub fn output(mut self, path: impl AsRef<Path>) -> Self {
        self.files.push((Role::Output, path.as_ref().to_path_buf()));
        self
    }

    /// A file the command writes, when given.
    pub fn output_opt(self, path: Option<impl AsRef<Path>>) -> Self {
        match path {
            Some(p) => self.output(p),
            None => self,
        }
    }

    /// A usage error when an output is an input or another output (the
    /// same input given twice is fine: `--imu X --gnss X`).
    pub fn check(&self) -> Result<()> {
        let ids: Vec<Identity> = self.files.iter().map(|(_, p)| identity(p)).collect();
        for (i, (role, path)) in self.files.iter().enumerate() {
            if *role != Role::Output {
                continue;
            }
            for (j, (other_role, other)) in self.files.iter().enumerate() {
                if i == j || ids[i] != ids[j] || (*other_role == Role::Output && j > i) {
                    continue;
                }
                let what = match other_role {
                    Role::Input => "the input",
                    Role::Output => "the output",
                };
                return Err(usage(format!(
                    "the output {} is the same file as {what} {}: refusing to overwrite it",
                    path.display(),
                    other.display()
                )));
            }
        }
        Ok(())
    }
}

/// Paths of temporaries alive now (removed on SIGINT/SIGTERM).
static TEMPORARIES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Makes temporary names unique within the process.
static NEXT_TEMPORARY: AtomicU64 = AtomicU64::new(0);

fn registry() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    TEMPORARIES.lock().unwrap_or_else(|e| e.into_inner())
}

fn remove_path(path: &Path) {
    if path.is_dir() {
        let _ = std::fs::remove_dir_all(path);
    } else {
        let _ = std::fs::remove_file(path);
    }
}

/// A temporary file or directory: removed (and forgotten) when dropped,
/// unless [`Temporary::keep`] was called; removed on SIGINT/SIGTERM while
/// alive.
#[derive(Debug)]
pub struct Temporary {
    path: PathBuf,
    keep: bool,
}

impl Temporary {
    /// A fresh name beside `near` (same directory, so same filesystem):
    /// `.NAME.TAG-PID-N.EXT`, hidden, with `near`'s extension so that the
    /// format follows it. Nothing is created.
    pub fn beside(near: &Path, tag: &str) -> Temporary {
        let name = near.file_name().unwrap_or_default().to_string_lossy();
        let n = NEXT_TEMPORARY.fetch_add(1, Ordering::Relaxed);
        let mut file = format!(".{name}.{tag}-{}-{n}", std::process::id());
        if let Some(ext) = near.extension() {
            file.push('.');
            file.push_str(&ext.to_string_lossy());
        }
        Temporary::register(near.with_file_name(file))
    }

    /// Takes charge of a path something else will create (a library's
    /// partial file): removed on drop and on signals.
    pub fn register(path: PathBuf) -> Temporary {
        registry().push(path.clone());
        Temporary { path, keep: false }
    }

    /// Takes charge of a path another part will create (a library's partial
    /// file), unless a file of that name exists already (then it is not ours
    /// to remove).
    pub fn register_if_absent(path: PathBuf) -> Option<Temporary> {
        (!path.exists()).then(|| Temporary::register(path))
    }

    /// The path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Leaves the file in place when dropped (it became a result).
    pub fn keep(mut self) {
        self.keep = true;
    }
}

impl Drop for Temporary {
    fn drop(&mut self) {
        if !self.keep {
            remove_path(&self.path);
        }
        let mut reg = registry();
        if let Some(i) = reg.iter().position(|p| *p == self.path) {
            reg.swap_remove(i);
        }
    }
}

/// On SIGINT or SIGTERM: removes every live [`Temporary`], then exits with
/// 128 + the signal's number (as a shell reports a death by signal). For
/// the commands that do not handle these signals themselves (`record` and
/// `replay` stop cleanly on them).
pub fn remove_temporaries_on_signals() -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])?;
    std::thread::Builder::new()
        .name("signal-cleanup".into())
        .spawn(move || {
            if let Some(signal) = signals.forever().next() {
                for path in registry().iter() {
                    remove_path(path);
                }
                std::process::exit(128 + signal);
            }
        })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_over_an_input_is_refused_by_identity_not_spelling() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.las");
        std::fs::write(&a, b"x").unwrap();
        let link = dir.path().join("b.las");
        std::fs::hard_link(&a, &link).unwrap();
        let dotted = dir.path().join(".").join("a.las");
        for out in [&a, &link, &dotted] {
            let err = FileRoles::new().input(&a).output(out).check().unwrap_err();
            assert!(is_usage_error(&err));
            let text = err.to_string();
            assert!(
                text.contains(&out.display().to_string())
                    && text.contains(&a.display().to_string()),
                "{text}"
            );
        }
        // Two new outputs spelt differently.
        let new = dir.path().join("c.laz");
        let new_dotted = dir.path().join(".").join("c.laz");
        let err = FileRoles::new()
            .input(&a)
            .output(&new)
            .output(&new_dotted)
            .check()
            .unwrap_err();
        assert!(is_usage_error(&err), "{err}");
        // Distinct files, and one input given twice, are fine.
        FileRoles::new()
            .input(&a)
            .input(&link)
            .output(&new)
            .output(dir.path().join("t.csv"))
            .check()
            .unwrap();
    }

    #[test]
    fn temporaries_are_removed_on_drop_unless_kept() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("c.laz");
        let t = Temporary::beside(&out, "unfiltered");
        let name = t.path().file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with(".c.laz.unfiltered-") && name.ends_with(".laz"),
            "{name}"
        );
        assert_ne!(t.path(), Temporary::beside(&out, "unfiltered").path());
        std::fs::write(t.path(), b"x").unwrap();
        let path = t.path().to_path_buf();
        assert!(registry().contains(&path));
        drop(t);
        assert!(!path.exists());
        assert!(!registry().contains(&path));
        let kept = Temporary::register(dir.path().join("kept"));
        std::fs::write(kept.path(), b"x").unwrap();
        let path = kept.path().to_path_buf();
        kept.keep();
        assert!(path.exists());
    }
}
