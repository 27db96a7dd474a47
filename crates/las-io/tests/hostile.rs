//! Hostile and damaged clouds (issue 16, items 4, 5, 6 and 17): each is a
//! cloud written by our own `CloudWriter` (so its layout is known) with one
//! declared size patched; opening it is an error naming the file and the
//! byte offset of the field, found before anything is allocated from it.

use std::path::{Path, PathBuf};

use las_io::Error;
use las_io::extra_bytes::{AZIMUTH, RANGE, RING};
use las_io::header::check;
use las_io::packer::CloudPoints;
use las_io::reader::{CloudReader, read_points};
use las_io::writer::{CloudOptions, CloudWriter, LAZ_CHUNK_POINTS};

/// Byte offset of the LAS 1.4 64-bit point count.
const POINT_COUNT_AT: u64 = 247;
/// Byte offset of the point data record length (u16).
const RECORD_LENGTH_AT: usize = 105;
/// Byte offset of the offset to point data (u32).
const POINT_DATA_AT: usize = 96;

/// `n` points on a line, 1 mm apart, with `ring`, `azimuth`, `range`.
fn points(n: usize) -> CloudPoints {
    let mut p = CloudPoints::default();
    for i in 0..n {
        p.x.push(i as f64 * 0.001);
        p.y.push(2.0);
        p.z.push(-1.0);
        p.time_s.push(1.3e9 + i as f64 * 1e-5);
        p.intensity.push(256);
        p.return_number.push(1);
        p.number_of_returns.push(1);
        p.classification.push(0);
        p.scan_angle_deg.push(0.0);
        p.user_data.push(0);
        p.point_source_id.push(0);
        p.extra.extend_from_slice(&(i as u16 % 16).to_le_bytes());
        p.extra.extend_from_slice(&(i as f32).to_le_bytes());
        p.extra.extend_from_slice(&3.5f32.to_le_bytes());
    }
    p
}

/// Writes a cloud of `n` points to `dir/name` (LAZ by extension).
fn cloud(dir: &Path, name: &str, n: usize) -> PathBuf {
    let path = dir.join(name);
    let options = CloudOptions {
        extra: vec![RING, AZIMUTH, RANGE],
        ..CloudOptions::default()
    };
    let mut w = CloudWriter::create(&path, options).unwrap();
    w.write(&points(n)).unwrap();
    w.finish().unwrap();
    path
}

fn patch(path: &Path, at: usize, bytes: &[u8]) {
    let mut b = std::fs::read(path).unwrap();
    b[at..at + bytes.len()].copy_from_slice(bytes);
    std::fs::write(path, b).unwrap();
}

fn u32_at(path: &Path, at: usize) -> u32 {
    let b = std::fs::read(path).unwrap();
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

fn i64_at(path: &Path, at: usize) -> i64 {
    let b = std::fs::read(path).unwrap();
    i64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// The error's message and every source below it, as `{:#}` prints them.
fn chain(e: &Error) -> String {
    let mut text = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

#[test]
fn a_cloud_as_written_passes_the_check_with_its_layout() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["ok.las", "ok.laz"] {
        let n = LAZ_CHUNK_POINTS + 17;
        let path = cloud(dir.path(), name, n);
        let layout = check(&path, &mut std::fs::File::open(&path).unwrap()).unwrap();
        assert_eq!(layout.points, n as u64);
        assert_eq!(layout.record_len, 30 + 10);
        assert_eq!(layout.point_format, 6);
        assert_eq!(layout.version_minor, 4);
        assert_eq!(layout.compressed, name.ends_with(".laz"));
        assert_eq!(
            u64::from(u32_at(&path, POINT_DATA_AT)),
            layout.point_data_offset
        );
        assert!(
            layout
                .vlrs
                .iter()
                .any(|v| v.user_id == "LASF_Spec" && v.record_id == 4 && v.data_len == 3 * 192)
        );
        let mut reader = CloudReader::open(&path).unwrap();
        let mut xyz = Vec::new();
        let mut total = 0;
        while reader.read_xyz(20_000, &mut xyz).unwrap() > 0 {
            total += xyz.len();
        }
        assert_eq!(total, n);
        assert_eq!(read_points(&path, None).unwrap().len(), n);
    }
}

#[test]
fn laz_chunk_table_declaring_4g_chunks_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let path = cloud(dir.path(), "chunks.laz", 2 * LAZ_CHUNK_POINTS + 5);
    let start = u32_at(&path, POINT_DATA_AT) as usize;
    let table = i64_at(&path, start) as usize;
    assert_eq!(u32_at(&path, table + 4), 3, "three chunks written");
    patch(&path, table + 4, &u32::MAX.to_le_bytes());
    let e = CloudReader::open(&path).unwrap_err();
    match &e {
        Error::Malformed { offset, field, .. } => {
            assert_eq!(*offset, table as u64 + 4);
            assert_eq!(*field, "LAZ number of chunks");
        }
        other => panic!("{other:?}"),
    }
    let text = e.to_string();
    assert!(
        text.starts_with(&format!("{}: byte {}: ", path.display(), table + 4)),
        "{text}"
    );
    assert!(text.contains("4294967295 chunks"), "{text}");
    // A table offset past the end of the file is one too.
    let path = cloud(dir.path(), "offset.laz", 10);
    patch(&path, start, &(1i64 << 40).to_le_bytes());
    let e = CloudReader::open(&path).unwrap_err();
    assert!(
        matches!(e, Error::Malformed { offset, field: "LAZ chunk table offset", .. } if offset == start as u64),
        "{e:?}"
    );
}

#[test]
fn las_declaring_2_62_points_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let path = cloud(dir.path(), "many.las", 1000);
    patch(&path, POINT_COUNT_AT as usize, &(1u64 << 62).to_le_bytes());
    // As `compare` reads a reference cloud: all of its points.
    let e = read_points(&path, None).unwrap_err();
    match &e {
        Error::Malformed { offset, .. } => assert_eq!(*offset, POINT_COUNT_AT),
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("4611686018427387904"), "{e}");
    // The same count in a LAZ: more than its one chunk holds.
    let path = cloud(dir.path(), "many.laz", 1000);
    patch(&path, POINT_COUNT_AT as usize, &(1u64 << 62).to_le_bytes());
    let e = read_points(&path, None).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Malformed {
                offset: POINT_COUNT_AT,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn las_with_65535_byte_records_is_an_error_not_gigabytes_resident() {
    let dir = tempfile::tempdir().unwrap();
    let path = cloud(dir.path(), "long.las", 30_000);
    patch(&path, RECORD_LENGTH_AT, &u16::MAX.to_le_bytes());
    let e = CloudReader::open(&path).unwrap_err();
    match &e {
        Error::Malformed {
            offset, message, ..
        } => {
            assert_eq!(*offset, POINT_COUNT_AT);
            assert!(
                message.contains("30000 records of 65535 bytes"),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
    // A record length shorter than point format 6's 30 bytes.
    patch(&path, RECORD_LENGTH_AT, &29u16.to_le_bytes());
    let e = CloudReader::open(&path).unwrap_err();
    assert!(matches!(e, Error::Malformed { offset: 105, .. }), "{e:?}");
}

#[test]
fn truncated_las_names_the_file_and_offset_once() {
    let dir = tempfile::tempdir().unwrap();
    let path = cloud(dir.path(), "cut.las", 1000);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
    let e = CloudReader::open(&path).unwrap_err();
    let text = chain(&e);
    assert!(
        text.starts_with(&format!("{}: byte {POINT_COUNT_AT}: ", path.display())),
        "{text}"
    );
    assert_eq!(
        text.matches(&path.display().to_string()).count(),
        1,
        "{text}"
    );
    // Cut inside the header: the header's own size is checked first.
    std::fs::write(&path, &bytes[..200]).unwrap();
    let e = CloudReader::open(&path).unwrap_err();
    assert!(matches!(e, Error::Malformed { offset: 0, .. }), "{e:?}");
    // Cut inside the VLRs.
    std::fs::write(&path, &bytes[..400]).unwrap();
    let e = CloudReader::open(&path).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Malformed {
                offset: 96,
                field: "offset to point data",
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn a_directory_as_a_cloud_says_it_is_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    let e = CloudReader::open(dir.path()).unwrap_err();
    assert!(matches!(e, Error::IsDirectory { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        format!(
            "{}: is a directory, not a LAS/LAZ file",
            dir.path().display()
        )
    );
}

#[test]
fn vlr_running_past_the_point_data_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = cloud(dir.path(), "vlr.las", 10);
    // The first VLR's length after header (u16 at 375 + 20).
    patch(&path, 375 + 20, &u16::MAX.to_le_bytes());
    let e = CloudReader::open(&path).unwrap_err();
    assert!(matches!(e, Error::Malformed { offset: 395, .. }), "{e:?}");
}
