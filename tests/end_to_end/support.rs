//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The built `lidar-georef` binary.
pub fn binary() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lidar-georef"))
}

/// Runs the binary with arguments and returns its output.
pub fn run(args: &[&str]) -> Output {
    binary().args(args).output().expect("the binary runs")
}

/// A file the project ships in tests/fixtures (real captures and logs with
/// their provenance in tests/fixtures/PROVENANCE.md, and files it made).
pub fn fixture(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures")
        .join(relative)
}

/// A fresh temporary directory, removed when dropped.
pub fn temp_dir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// Parses stdout as JSON, with the stderr in the panic message.
pub fn json_stdout(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

/// Reads a LAS/LAZ file's points with the `las` crate.
pub fn read_cloud(path: &Path) -> (las::Header, Vec<las::Point>) {
    let mut reader =
        las::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = reader.header().clone();
    let points = reader
        .read_all()
        .expect("points")
        .points()
        .map(|p| p.expect("point"))
        .collect();
    (header, points)
}

/// The Python interpreter with the peer tools, when the environment names one.
///
/// Returns `None` (and prints that the test skipped) when unset, and panics
/// when `LIDAR_GEOREF_REQUIRE_PEERS=1` demands the cross-checks run (CI).
pub fn peer_python(test: &str) -> Option<PathBuf> {
    match std::env::var_os("LIDAR_GEOREF_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None => {
            assert!(
                std::env::var("LIDAR_GEOREF_REQUIRE_PEERS").as_deref() != Ok("1"),
                "{test}: LIDAR_GEOREF_REQUIRE_PEERS=1 but LIDAR_GEOREF_PYTHON is not set"
            );
            eprintln!(
                "{test}: skipped (set LIDAR_GEOREF_PYTHON to a python with the tools of tests/python/requirements.txt)"
            );
            None
        }
    }
}
