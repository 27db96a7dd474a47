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
        let len = file
            .metadata()
            .with_context(|| format!("cannot stat {}", path.display()))?
            .len();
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
        Ok(InputBytes::Mapped(map))
    }

    pub fn bytes(&self) -> &[u8] {
        match self {
            InputBytes::Mapped(m) => m,
            InputBytes::Empty => &[],
        }
    }
}
