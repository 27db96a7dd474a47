//! Opening input files: memory-mapped, so parsers borrow from the file.

use std::fs::File;
use std::path::Path;

use anyhow::{Context, Result, bail};
use georef::navigation_input::{LogFile, LogOpener, NavigationSource};

/// A whole input file, memory-mapped (or read, for empty files).
pub enum InputBytes {
    Mapped(memmap2::Mmap),
    Empty,
}

impl InputBytes {
    pub fn open(path: &Path) -> Result<InputBytes> {
        InputBytes::map(path).with_context(|| format!("cannot open {}", path.display()))
    }

    /// Maps `path` (the operating system's error when it cannot; a
    /// directory is refused as such).
    pub fn map(path: &Path) -> std::io::Result<InputBytes> {
        let file = File::open(path)?;
        let metadata = file.metadata()?;
        if metadata.is_dir() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "is a directory, not a capture or log",
            ));
        }
        let len = metadata.len();
        if len == 0 {
            return Ok(InputBytes::Empty);
        }
        // SAFETY: the map is read-only and lives as long as the parsers that
        // borrow from it. Another process truncating the file while we read
        // it would fault; that is the usual contract of memory-mapped input
        // (as in ripgrep), accepted for zero-copy parsing of large captures.
        #[allow(unsafe_code)]
        let map = unsafe { memmap2::Mmap::map(&file) }?;
        // Read-ahead for the sequential passes (a hint; failure is harmless).
        let _ = map.advise(memmap2::Advice::Sequential);
        Ok(InputBytes::Mapped(map))
    }

    /// Lets the kernel drop the pages before byte `upto` (already processed)
    /// from this process's resident set, so memory stays bounded on captures
    /// of any length; a later read of them faults the same bytes back in.
    pub fn release_before(&self, upto: u64) {
        if let InputBytes::Mapped(map) = self {
            const PAGE: usize = 4096;
            let len = (upto.min(map.len() as u64) as usize) / PAGE * PAGE;
            if len > 0 {
                // SAFETY: the map is a read-only mapping of a file we do not
                // write; MADV_DONTNEED only discards resident pages, and any
                // later access re-reads the identical file contents, so every
                // live borrow of these bytes keeps seeing the same values.
                #[allow(unsafe_code)]
                let _ = unsafe {
                    map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, 0, len)
                };
            }
        }
    }

    pub fn bytes(&self) -> &[u8] {
        match self {
            InputBytes::Mapped(m) => m,
            InputBytes::Empty => &[],
        }
    }
}

impl LogFile for InputBytes {
    fn bytes(&self) -> &[u8] {
        InputBytes::bytes(self)
    }

    fn release_before(&self, upto: u64) {
        InputBytes::release_before(self, upto)
    }
}

/// Opens navigation logs and sessions memory-mapped, releasing the pages
/// behind the reader (an hour's session is larger than the memory budget).
#[derive(Debug, Clone, Copy, Default)]
pub struct MappedFiles;

impl LogOpener for MappedFiles {
    type File = InputBytes;

    fn open(&self, path: &Path) -> std::io::Result<InputBytes> {
        InputBytes::map(path)
    }
}

/// The navigation files of `--session`, or of `--imu` and `--gnss`.
pub fn navigation_source<'a>(
    session: Option<&'a Path>,
    imu: Option<&'a Path>,
    gnss: Option<&'a Path>,
) -> Result<NavigationSource<'a>> {
    match (session, imu, gnss) {
        (Some(session), _, _) => Ok(NavigationSource::Session(session)),
        (None, Some(imu), Some(gnss)) => Ok(NavigationSource::Logs { imu, gnss }),
        _ => bail!("give --session, or --imu and --gnss"),
    }
}
