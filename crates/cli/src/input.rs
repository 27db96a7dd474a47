//! Opening input files: memory-mapped, so parsers borrow from the file.

use std::fs::File;
use std::path::Path;

use anyhow::{Context, Result};

/// A whole input file, memory-mapped (or read, for empty files).
pub enum InputBytes {
    Mapped(memmap2::Mmap),
    Empty,
}

impl InputBytes {
    pub fn open(path: &Path) -> Result<InputBytes> {
        let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let metadata = file
            .metadata()
            .with_context(|| format!("cannot stat {}", path.display()))?;
        if metadata.is_dir() {
            anyhow::bail!("{}: is a directory, not a capture or log", path.display());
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
        let map = unsafe { memmap2::Mmap::map(&file) }
            .with_context(|| format!("cannot map {}", path.display()))?;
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
