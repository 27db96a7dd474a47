//! Arbitrary bytes as a LAS/LAZ file through `las_io::reader::CloudReader`
//! (the header, VLR, EVLR and chunk-table check, then the `las` and `laz`
//! crates): an error or points, never a panic, an abort or an allocation
//! the file's length does not bound (run with `-rss_limit_mb=2048`).
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use las_io::reader::{CloudReader, Dimension};
use libfuzzer_sys::fuzz_target;

/// The one scratch file of this process.
fn scratch() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| std::env::temp_dir().join(format!("las-reader-fuzz-{}", std::process::id())))
}

fuzz_target!(|data: &[u8]| {
    let path = scratch();
    if std::fs::write(path, data).is_err() {
        return;
    }
    let Ok(mut reader) = CloudReader::open(path) else {
        return;
    };
    let dimension = reader
        .info()
        .extra
        .first()
        .map(|f| Dimension::Extra(f.clone()))
        .unwrap_or(Dimension::GpsTime);
    let (mut xyz, mut values) = (Vec::new(), Vec::new());
    // Small slabs: many reads per file, each bounded.
    for _ in 0..64 {
        match reader.read_with(4096, &dimension, &mut xyz, &mut values) {
            Ok(0) | Err(_) => break,
            Ok(n) => assert_eq!(values.len(), n),
        }
    }
});
