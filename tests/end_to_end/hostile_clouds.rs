//! Hostile clouds through the binary (issue 16, items 4, 5, 6, 17): a
//! decoded shipped capture with one declared size patched makes `filter`,
//! `quicklook` and `compare` exit 1 with a message naming the file and the
//! byte offset, in bounded memory (the child runs under `ulimit -v`, 1 GB).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::support::{fixture, run};

/// Virtual memory the child may map, KiB (`ulimit -v`).
const MEMORY_LIMIT_KIB: u64 = 1_000_000;

/// Runs the binary with `args` under `ulimit -v MEMORY_LIMIT_KIB`.
fn run_bounded(args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {MEMORY_LIMIT_KIB}; exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_lidar-georef"))
        .args(args)
        .output()
        .expect("sh runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `vlp16_room.pcap` decoded to `dir/name` (LAS or LAZ by extension).
fn decoded(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    let r = run(&["decode", s(&fixture("vlp16_room.pcap")), "-o", s(&out)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    out
}

/// A copy of `from` at `to` with `bytes` written at byte `at`.
fn patched(from: &Path, to: &Path, at: usize, bytes: &[u8]) -> PathBuf {
    let mut b = std::fs::read(from).unwrap();
    b[at..at + bytes.len()].copy_from_slice(bytes);
    std::fs::write(to, b).unwrap();
    to.to_path_buf()
}

fn u32_at(path: &Path, at: usize) -> usize {
    let b = std::fs::read(path).unwrap();
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize
}

/// Asserts exit code 1 and an error naming `bad` once, with `needle`.
fn assert_refused(out: &Output, bad: &Path, needle: &str, what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{what}: {stderr}");
    assert!(stderr.contains(needle), "{what}: {stderr}");
    assert_eq!(
        stderr.matches(&bad.display().to_string()).count(),
        1,
        "{what}: the file is named once: {stderr}"
    );
}

/// filter, quicklook and compare (as A and as the reference B) on `bad`.
fn every_reader(dir: &Path, bad: &Path, good: &Path, needle: &str) {
    let png = dir.join("q.png");
    let filtered = dir.join("f.las");
    let cases: [(&str, Vec<&str>); 4] = [
        (
            "filter",
            vec!["filter", s(bad), "-o", s(&filtered), "--ghosts"],
        ),
        ("quicklook", vec!["quicklook", s(bad), "-o", s(&png)]),
        ("compare A", vec!["compare", s(bad), s(good)]),
        ("compare B", vec!["compare", s(good), s(bad)]),
    ];
    for (what, args) in cases {
        assert_refused(&run_bounded(&args), bad, needle, what);
    }
}

#[test]
fn laz_chunk_table_declaring_4g_chunks_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let good = decoded(dir.path(), "small.laz");
    let start = u32_at(&good, 96);
    let table = u32_at(&good, start);
    let bad = patched(
        &good,
        &dir.path().join("chunks.laz"),
        table + 4,
        &u32::MAX.to_le_bytes(),
    );
    let needle = format!("byte {}: LAZ number of chunks", table + 4);
    every_reader(dir.path(), &bad, &good, &needle);
}

#[test]
fn las_declaring_2_62_points_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let good = decoded(dir.path(), "small.las");
    let bad = patched(
        &good,
        &dir.path().join("many.las"),
        247,
        &(1u64 << 62).to_le_bytes(),
    );
    every_reader(dir.path(), &bad, &good, "byte 247: number of point records");
}

#[test]
fn las_with_65535_byte_records_is_an_error_not_gigabytes_resident() {
    let dir = tempfile::tempdir().unwrap();
    let good = decoded(dir.path(), "small.las");
    let bad = patched(
        &good,
        &dir.path().join("long.las"),
        105,
        &u16::MAX.to_le_bytes(),
    );
    every_reader(dir.path(), &bad, &good, "records of 65535 bytes");
}

#[test]
fn a_directory_as_a_cloud_says_it_is_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    let good = decoded(dir.path(), "small.las");
    let folder = dir.path().join("folder.las");
    std::fs::create_dir(&folder).unwrap();
    every_reader(dir.path(), &folder, &good, "is a directory");
    // Captures are memory-mapped: the same words, not `No such device`.
    let out = run_bounded(&["decode", s(&folder), "-o", s(&dir.path().join("x.las"))]);
    assert_refused(&out, &folder, "is a directory", "decode");
}
