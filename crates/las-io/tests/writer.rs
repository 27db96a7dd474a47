//! `las_io::writer::CloudWriter` read back by the `las` crate (its own
//! reader and the `laz` decompressor, independent of our packing and
//! streaming code), raw header bytes checked against the LAS 1.4 R15 rules,
//! and, when `LIDAR_GEOREF_PYTHON` names a Python with laspy + lazrs, by
//! laspy (tests/python/check_las.py).

use std::fs::File;
use std::path::{Path, PathBuf};

use las::{GpsTimeType, Reader};
use las_io::Error;
use las_io::extra_bytes::{AZIMUTH, ExtraDimension, ExtraType, RANGE, RING};
use las_io::packer::CloudPoints;
use las_io::writer::{CloudOptions, CloudWriter, LAZ_CHUNK_POINTS, LasTime};

const WKT: &str = "PROJCS[\"WGS 84 / UTM zone 33N\",GEOGCS[\"WGS 84\",DATUM[\"WGS_1984\",\
SPHEROID[\"WGS 84\",6378137,298.257223563]],PRIMEM[\"Greenwich\",0],UNIT[\"degree\",\
0.0174532925199433]],PROJECTION[\"Transverse_Mercator\"],PARAMETER[\"latitude_of_origin\",0],\
PARAMETER[\"central_meridian\",15],PARAMETER[\"scale_factor\",0.9996],\
PARAMETER[\"false_easting\",500000],PARAMETER[\"false_northing\",0],UNIT[\"metre\",1],\
AUTHORITY[\"EPSG\",\"32633\"]]";

/// A scratch directory removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("georef-las-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    fn entries(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Deterministic xorshift noise in [0, 1).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One point as the test wrote it (extra bytes as ring, azimuth, range).
#[derive(Debug, Clone, Copy)]
struct Truth {
    x: f64,
    y: f64,
    z: f64,
    time_s: f64,
    intensity: u16,
    return_number: u8,
    number_of_returns: u8,
    classification: u8,
    scan_angle_deg: f32,
    user_data: u8,
    point_source_id: u16,
    ring: u16,
    azimuth: f32,
    range: f32,
}

const OFFSET: [f64; 3] = [500_000.0, 5_550_000.0, 200.0];

fn truth(count: usize, seed: u64) -> Vec<Truth> {
    let mut noise = Noise(seed | 1);
    (0..count)
        .map(|i| {
            let returns = 1 + (i % 15) as u8;
            Truth {
                x: OFFSET[0] + 400.0 * (noise.next() - 0.5),
                y: OFFSET[1] + 300.0 * (noise.next() - 0.5),
                z: OFFSET[2] + 50.0 * noise.next(),
                time_s: 1.4e9 + i as f64 * 2.304e-6,
                intensity: (noise.next() * 65535.0) as u16,
                return_number: 1 + (i % usize::from(returns)) as u8,
                number_of_returns: returns,
                // 0..=22 but 12, which the `las` reader turns into the overlap flag.
                classification: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 17, 22][i % 15],
                scan_angle_deg: (noise.next() * 360.0 - 180.0) as f32,
                user_data: (i % 256) as u8,
                point_source_id: (i % 7) as u16,
                ring: (i % 16) as u16,
                azimuth: (noise.next() * 360.0) as f32,
                range: (1.0 + 100.0 * noise.next()) as f32,
            }
        })
        .collect()
}

fn columns(points: &[Truth]) -> CloudPoints {
    let mut c = CloudPoints::default();
    for p in points {
        c.x.push(p.x);
        c.y.push(p.y);
        c.z.push(p.z);
        c.time_s.push(p.time_s);
        c.intensity.push(p.intensity);
        c.return_number.push(p.return_number);
        c.number_of_returns.push(p.number_of_returns);
        c.classification.push(p.classification);
        c.scan_angle_deg.push(p.scan_angle_deg);
        c.user_data.push(p.user_data);
        c.point_source_id.push(p.point_source_id);
        c.extra.extend_from_slice(&p.ring.to_le_bytes());
        c.extra.extend_from_slice(&p.azimuth.to_le_bytes());
        c.extra.extend_from_slice(&p.range.to_le_bytes());
    }
    c
}

fn options() -> CloudOptions {
    CloudOptions {
        offset: OFFSET,
        wkt: Some(WKT.to_owned()),
        system_identifier: "VLP-16".into(),
        file_source_id: 3,
        ..CloudOptions::default()
    }
}

/// Writes `points` in slabs of the given sizes (cycled), returns the summary.
fn write(path: &Path, options: CloudOptions, points: &[Truth], slabs: &[usize]) -> [[f64; 3]; 2] {
    let mut writer = CloudWriter::create(path, options).unwrap();
    let mut at = 0;
    let mut sizes = slabs.iter().cycle();
    while at < points.len() {
        let len = (*sizes.next().unwrap()).min(points.len() - at);
        writer.write(&columns(&points[at..at + len])).unwrap();
        at += len;
        assert_eq!(writer.points_written(), at as u64);
    }
    let summary = writer.finish().unwrap();
    assert_eq!(summary.points, points.len() as u64);
    [summary.min, summary.max]
}

/// The stored coordinate that `v` becomes at 1 mm (the spec's integer, scaled back).
fn stored(v: f64, axis: usize) -> f64 {
    ((v - OFFSET[axis]) / 0.001).round() * 0.001 + OFFSET[axis]
}

/// Reads everything back with the `las` crate and compares every field.
fn check_read_back(path: &Path, points: &[Truth], summary: [[f64; 3]; 2]) {
    let mut reader = Reader::from_path(path).unwrap();
    let header = reader.header().clone();
    assert_eq!(header.number_of_points(), points.len() as u64);
    assert_eq!(header.version(), las::Version::new(1, 4));
    assert_eq!(header.point_format().to_u8().unwrap(), 6);
    assert_eq!(header.point_format().extra_bytes, 10);
    assert_eq!(
        header.point_format().is_compressed,
        path.extension().unwrap() == "laz"
    );
    assert_eq!(header.gps_time_type(), GpsTimeType::Standard);
    assert_eq!(header.system_identifier(), "VLP-16");
    assert_eq!(header.file_source_id(), 3);
    assert!(header.has_wkt_crs());
    assert_eq!(header.get_wkt_crs_bytes().unwrap(), WKT.as_bytes());
    let extra_vlr = header
        .vlrs()
        .iter()
        .find(|v| v.user_id == "LASF_Spec" && v.record_id == 4)
        .expect("extra bytes VLR");
    assert_eq!(extra_vlr.data.len(), 3 * 192);
    for (k, (name, code)) in [("ring", 3u8), ("azimuth", 9), ("range", 9)]
        .iter()
        .enumerate()
    {
        let d = &extra_vlr.data[k * 192..(k + 1) * 192];
        assert_eq!(d[2], *code, "{name} type");
        assert_eq!(&d[4..4 + name.len()], name.as_bytes());
        assert_eq!(d[4 + name.len()], 0);
    }
    // Counts by return, independent of the writer's own bookkeeping.
    let mut by_return = [0u64; 16];
    for p in points {
        by_return[usize::from(p.return_number)] += 1;
    }
    for r in 1..=15u8 {
        let expected = by_return[usize::from(r)];
        let got = header.number_of_points_by_return(r).unwrap_or(0);
        assert_eq!(got, expected, "return {r}");
    }

    let read: Vec<las::Point> = reader
        .read_all()
        .unwrap()
        .points()
        .map(|p| p.unwrap())
        .collect();
    assert_eq!(read.len(), points.len());
    let mut min = [f64::INFINITY; 3];
    let mut max = [f64::NEG_INFINITY; 3];
    for (i, (got, want)) in read.iter().zip(points).enumerate() {
        let coords = [got.x, got.y, got.z];
        let wanted = [want.x, want.y, want.z];
        for a in 0..3 {
            assert!(
                (coords[a] - wanted[a]).abs() <= 0.0005 + 1e-9,
                "point {i} axis {a}: {} vs {}",
                coords[a],
                wanted[a]
            );
            assert!((coords[a] - stored(wanted[a], a)).abs() < 1e-6);
            min[a] = min[a].min(coords[a]);
            max[a] = max[a].max(coords[a]);
        }
        assert_eq!(got.intensity, want.intensity, "point {i}");
        assert_eq!(got.return_number, want.return_number, "point {i}");
        assert_eq!(got.number_of_returns, want.number_of_returns, "point {i}");
        assert_eq!(
            u8::from(got.classification),
            want.classification,
            "point {i}"
        );
        assert_eq!(got.user_data, want.user_data, "point {i}");
        assert_eq!(got.point_source_id, want.point_source_id, "point {i}");
        assert!(
            (got.scan_angle - want.scan_angle_deg).abs() <= 0.003 + 1e-4,
            "point {i}: scan angle {} vs {}",
            got.scan_angle,
            want.scan_angle_deg
        );
        assert_eq!(got.gps_time, Some(want.time_s - 1e9), "point {i}");
        let mut extra = Vec::new();
        extra.extend_from_slice(&want.ring.to_le_bytes());
        extra.extend_from_slice(&want.azimuth.to_le_bytes());
        extra.extend_from_slice(&want.range.to_le_bytes());
        assert_eq!(got.extra_bytes, extra, "point {i}");
        assert!(!got.is_synthetic && !got.is_key_point && !got.is_withheld);
        assert!(!got.is_overlap && !got.is_edge_of_flight_line);
    }
    let bounds = header.bounds();
    if points.is_empty() {
        assert!(summary[0][0].is_nan() && summary[1][2].is_nan());
    } else {
        let (hmin, hmax) = (
            [bounds.min.x, bounds.min.y, bounds.min.z],
            [bounds.max.x, bounds.max.y, bounds.max.z],
        );
        for a in 0..3 {
            assert!((hmin[a] - min[a]).abs() < 1e-6, "min {a}");
            assert!((hmax[a] - max[a]).abs() < 1e-6, "max {a}");
            assert!((summary[0][a] - min[a]).abs() < 1e-6, "summary min {a}");
            assert!((summary[1][a] - max[a]).abs() < 1e-6, "summary max {a}");
        }
    }
    check_raw_header(path, points.len() as u64, &by_return);
}

/// The header fields LAS 1.4 R15 fixes for point format 6, from the bytes.
fn check_raw_header(path: &Path, count: u64, by_return: &[u64; 16]) {
    let raw = las::raw::Header::read_from(File::open(path).unwrap()).unwrap();
    assert_eq!(raw.header_size, 375);
    // Legacy counts are zero for point formats 6-10.
    assert_eq!(raw.number_of_point_records, 0);
    assert_eq!(raw.number_of_points_by_return, [0; 5]);
    let large = raw.large_file.expect("LAS 1.4 64-bit counts");
    assert_eq!(large.number_of_point_records, count);
    assert_eq!(large.number_of_points_by_return[..], by_return[1..16]);
    // Bit 0: adjusted standard GPS time; bit 4: WKT (required for formats 6+).
    assert_eq!(raw.global_encoding & 0b1_0001, 0b1_0001);
    assert_eq!(raw.point_data_record_length, 40);
    if count == 0 {
        assert_eq!(
            [
                raw.min_x, raw.max_x, raw.min_y, raw.max_y, raw.min_z, raw.max_z
            ],
            [0.0; 6]
        );
    }
    let file_len = std::fs::metadata(path).unwrap().len();
    if raw.point_data_record_format & 0x80 == 0 {
        assert_eq!(file_len, u64::from(raw.offset_to_point_data) + 40 * count);
    }
}

#[test]
fn las_and_laz_read_back_every_field() {
    let dir = Scratch::new("fields");
    let points = truth(120_000, 7);
    for name in ["cloud.las", "cloud.laz"] {
        let path = dir.path(name);
        let summary = write(&path, options(), &points, &[40_000]);
        check_read_back(&path, &points, summary);
    }
    assert_eq!(
        dir.entries(),
        ["cloud.las", "cloud.laz"],
        "no partial files left"
    );
}

#[test]
fn empty_cloud_is_a_valid_file() {
    let dir = Scratch::new("empty");
    for name in ["empty.las", "empty.laz"] {
        let path = dir.path(name);
        let mut writer = CloudWriter::create(&path, options()).unwrap();
        writer.write(&CloudPoints::default()).unwrap();
        let summary = writer.finish().unwrap();
        assert_eq!(summary.points, 0);
        check_read_back(&path, &[], [summary.min, summary.max]);
    }
}

#[test]
fn many_uneven_slabs_cross_laz_chunks() {
    let dir = Scratch::new("slabs");
    // 2.6 chunks: slabs of odd sizes, some empty, straddling chunk borders.
    let points = truth(LAZ_CHUNK_POINTS * 2 + 31_337, 11);
    let sizes = [0, 1, 7, 999, 13_001, 0, 49_999, 2, 50_000, 3_333];
    for name in ["slabs.las", "slabs.laz"] {
        let path = dir.path(name);
        let mut writer = CloudWriter::create(&path, options()).unwrap();
        let mut at = 0;
        let mut slabs = 0;
        for &len in sizes.iter().cycle() {
            if at == points.len() {
                break;
            }
            let len = len.min(points.len() - at);
            writer.write(&columns(&points[at..at + len])).unwrap();
            at += len;
            slabs += 1;
        }
        assert!(slabs > 10);
        let summary = writer.finish().unwrap();
        check_read_back(&path, &points, [summary.min, summary.max]);
    }
}

#[test]
fn large_counts_all_fifteen_returns() {
    let dir = Scratch::new("large");
    // 1.1 M points (22 LAZ chunks, more than the writer keeps in flight).
    let points = truth(1_100_000, 13);
    for name in ["large.las", "large.laz"] {
        let path = dir.path(name);
        let summary = write(&path, options(), &points, &[98_304]);
        check_read_back(&path, &points, summary);
    }
}

#[test]
fn coordinates_at_the_integer_limits() {
    let dir = Scratch::new("limits");
    let mut points = truth(4, 17);
    // i32::MAX and i32::MIN millimetres from the offset are still storable.
    points[0].x = OFFSET[0] + f64::from(i32::MAX) * 0.001;
    points[1].x = OFFSET[0] + f64::from(i32::MIN) * 0.001;
    points[2].z = OFFSET[2] - 0.0004999;
    for name in ["limits.las", "limits.laz"] {
        let path = dir.path(name);
        let summary = write(&path, options(), &points, &[4]);
        check_read_back(&path, &points, summary);
        let reader = Reader::from_path(&path).unwrap();
        let raw_x = (reader.header().bounds().max.x - OFFSET[0]) / 0.001;
        assert!((raw_x - f64::from(i32::MAX)).abs() < 1e-3);
    }
    let mut writer = CloudWriter::create(&dir.path("over.las"), options()).unwrap();
    let mut over = points.clone();
    over[3].y = OFFSET[1] + (f64::from(i32::MAX) + 2.0) * 0.001;
    match writer.write(&columns(&over)) {
        Err(Error::CoordinateOutOfRange {
            index: 3,
            axis: "y",
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_bad_point_rejects_its_whole_slab_and_nothing_else() {
    let dir = Scratch::new("reject");
    let good = truth(60_000, 19);
    for name in ["reject.las", "reject.laz"] {
        let path = dir.path(name);
        let mut writer = CloudWriter::create(&path, options()).unwrap();
        writer.write(&columns(&good[..30_000])).unwrap();
        let mut bad = good[30_000..45_000].to_vec();
        bad[12_345].z = f64::NAN;
        match writer.write(&columns(&bad)) {
            Err(Error::CoordinateOutOfRange {
                index: 42_345,
                axis: "z",
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        let mut far = good[30_000..45_000].to_vec();
        far[5].x = 1.0e8; // 1e11 mm from the offset
        assert!(matches!(
            writer.write(&columns(&far)),
            Err(Error::CoordinateOutOfRange {
                index: 30_005,
                axis: "x",
                ..
            })
        ));
        assert_eq!(writer.points_written(), 30_000);
        writer.write(&columns(&good[30_000..])).unwrap();
        let summary = writer.finish().unwrap();
        check_read_back(&path, &good, [summary.min, summary.max]);
    }
}

#[test]
fn unequal_columns_are_an_error() {
    let dir = Scratch::new("columns");
    let mut writer = CloudWriter::create(&dir.path("c.las"), options()).unwrap();
    let mut c = columns(&truth(10, 23));
    c.intensity.pop();
    assert!(matches!(writer.write(&c), Err(Error::Layout { .. })));
    let mut c = columns(&truth(10, 23));
    c.extra.push(0);
    assert!(matches!(writer.write(&c), Err(Error::Layout { .. })));
    assert_eq!(writer.points_written(), 0);
}

#[test]
fn a_dropped_writer_leaves_no_file() {
    let dir = Scratch::new("drop");
    let points = truth(3 * LAZ_CHUNK_POINTS, 29);
    for name in ["gone.las", "gone.laz"] {
        let path = dir.path(name);
        let mut writer = CloudWriter::create(&path, options()).unwrap();
        // Chunks are being compressed when the writer goes away.
        writer.write(&columns(&points)).unwrap();
        assert_eq!(dir.entries().len(), 1, "the partial file exists meanwhile");
        assert!(dir.entries()[0].starts_with(&format!(".{name}.partial-")));
        drop(writer);
        assert!(dir.entries().is_empty(), "{:?}", dir.entries());
    }
}

#[test]
fn finish_replaces_an_existing_file_atomically() {
    let dir = Scratch::new("replace");
    let path = dir.path("again.las");
    std::fs::write(&path, b"old contents").unwrap();
    let mut writer = CloudWriter::create(&path, options()).unwrap();
    writer.write(&columns(&truth(5, 31))).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"old contents");
    writer.finish().unwrap();
    assert_eq!(
        Reader::from_path(&path)
            .unwrap()
            .header()
            .number_of_points(),
        5
    );
}

#[test]
fn long_wkt_goes_to_an_evlr_after_the_points() {
    let dir = Scratch::new("evlr");
    let long = format!("{WKT}{}", " ".repeat(70_000));
    let points = truth(1000, 37);
    for name in ["evlr.las", "evlr.laz"] {
        let path = dir.path(name);
        let options = CloudOptions {
            wkt: Some(long.clone()),
            ..options()
        };
        write(&path, options, &points, &[300]);
        let reader = Reader::from_path(&path).unwrap();
        assert_eq!(reader.header().number_of_points(), 1000);
        assert_eq!(reader.header().evlrs().len(), 1);
        assert_eq!(
            reader.header().get_wkt_crs_bytes().unwrap(),
            long.as_bytes()
        );
        let raw = las::raw::Header::read_from(File::open(&path).unwrap()).unwrap();
        let evlr = raw.evlr.expect("EVLR pointer");
        assert_eq!(evlr.number_of_evlrs, 1);
        let len = std::fs::metadata(&path).unwrap().len();
        assert_eq!(evlr.start_of_first_evlr, len - 60 - long.len() as u64);
    }
}

#[test]
fn other_extra_layouts_and_week_time() {
    let dir = Scratch::new("layouts");
    let points = truth(2000, 41);
    for extra in [
        vec![],
        vec![RING],
        vec![
            RANGE,
            ExtraDimension {
                name: "quality",
                kind: ExtraType::U8,
                description: "fit quality",
            },
            ExtraDimension {
                name: "depth",
                kind: ExtraType::F64,
                description: "depth, m",
            },
            AZIMUTH,
        ],
    ] {
        let extra_len: usize = extra.iter().map(|d| d.kind.size()).sum();
        for name in ["l.las", "l.laz"] {
            let path = dir.path(name);
            let mut c = columns(&points);
            c.extra = (0..points.len() * extra_len)
                .map(|b| (b * 7) as u8)
                .collect();
            let options = CloudOptions {
                extra: extra.clone(),
                time: LasTime::WeekOrRelative,
                offset: OFFSET,
                ..CloudOptions::default()
            };
            let mut writer = CloudWriter::create(&path, options).unwrap();
            writer.write(&c).unwrap();
            writer.finish().unwrap();
            let mut reader = Reader::from_path(&path).unwrap();
            assert_eq!(reader.header().gps_time_type(), GpsTimeType::Week);
            assert_eq!(
                usize::from(reader.header().point_format().extra_bytes),
                extra_len
            );
            for (i, p) in reader.read_all().unwrap().points().enumerate() {
                let p = p.unwrap();
                assert_eq!(p.gps_time, Some(points[i].time_s), "no 1e9 shift");
                assert_eq!(p.extra_bytes, c.extra[i * extra_len..(i + 1) * extra_len]);
            }
        }
    }
}

/// laspy (+ lazrs) reads what we wrote: extra dimensions by name and type,
/// the WKT, adjusted GPS time and the global-encoding bits, every value.
#[test]
fn laspy_reads_our_files() {
    let require = std::env::var("LIDAR_GEOREF_REQUIRE_PEERS").as_deref() == Ok("1");
    let python = match std::env::var("LIDAR_GEOREF_PYTHON") {
        Ok(p) if !p.is_empty() => p,
        _ => {
            assert!(
                !require,
                "LIDAR_GEOREF_REQUIRE_PEERS=1 but LIDAR_GEOREF_PYTHON is not set"
            );
            println!("skipped: set LIDAR_GEOREF_PYTHON to a Python with laspy[lazrs]");
            return;
        }
    };
    let dir = Scratch::new("laspy");
    let points = truth(LAZ_CHUNK_POINTS + 5_000, 43);
    let list = |f: &dyn Fn(&Truth) -> String| -> String {
        points.iter().map(f).collect::<Vec<_>>().join(",")
    };
    let mut by_return = [0u64; 15];
    for p in &points {
        by_return[usize::from(p.return_number) - 1] += 1;
    }
    let expect = format!(
        "{{\"points\": {}, \"wkt\": {:?}, \"scale\": [0.001, 0.001, 0.001], \
         \"offset\": [{:?}, {:?}, {:?}], \"by_return\": {:?}, \
         \"gps_time\": [{}], \"ring\": [{}], \"azimuth\": [{}], \"range\": [{}], \
         \"x\": [{}], \"y\": [{}], \"z\": [{}]}}",
        points.len(),
        WKT,
        OFFSET[0],
        OFFSET[1],
        OFFSET[2],
        by_return,
        list(&|p| format!("{:?}", p.time_s - 1e9)),
        list(&|p| p.ring.to_string()),
        list(&|p| format!("{:?}", p.azimuth)),
        list(&|p| format!("{:?}", p.range)),
        list(&|p| format!("{:?}", p.x)),
        list(&|p| format!("{:?}", p.y)),
        list(&|p| format!("{:?}", p.z)),
    );
    let expect_path = dir.path("expect.json");
    std::fs::write(&expect_path, expect).unwrap();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/python/check_las.py"
    );
    for name in ["peer.las", "peer.laz"] {
        let path = dir.path(name);
        write(&path, options(), &points, &[20_000]);
        let out = std::process::Command::new(&python)
            .arg(script)
            .arg(&path)
            .arg(&expect_path)
            .output()
            .expect("run python");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        if !out.status.success() && stderr.contains("No module named") {
            assert!(!require, "laspy or lazrs missing for {python}: {stderr}");
            println!("skipped: laspy[lazrs] is not installed for {python}");
            return;
        }
        assert!(
            out.status.success(),
            "check_las.py failed on {name}:\n{stdout}\n{stderr}"
        );
        assert_eq!(stdout.trim(), format!("ok: {} points", points.len()));
        println!("{name}: {}", stdout.trim());
    }
}

/// The `laz` crate's decompressor, run over the LAZ file's point data,
/// gives back exactly the point records of the LAS file written from the
/// same points: every byte of every record, across partial and full chunks.
#[test]
fn laz_records_decompress_to_the_las_files_bytes() {
    use std::io::{Read, Seek, SeekFrom};
    let dir = Scratch::new("bytes");
    let points = truth(LAZ_CHUNK_POINTS * 2 + 777, 23);
    let record_len = 30 + 10;
    let mut raw = Vec::new();
    for name in ["bytes.las", "bytes.laz"] {
        let path = dir.path(name);
        write(&path, options(), &points, &[65_536, 3, 12_345]);
        let mut file = File::open(&path).unwrap();
        let mut head = [0u8; 375];
        file.read_exact(&mut head).unwrap();
        let offset = u32::from_le_bytes(head[96..100].try_into().unwrap());
        file.seek(SeekFrom::Start(u64::from(offset))).unwrap();
        let mut records = vec![0u8; points.len() * record_len];
        if name.ends_with(".las") {
            file.read_exact(&mut records).unwrap();
        } else {
            let header = Reader::from_path(&path).unwrap().header().clone();
            let vlr = header.laz_vlr().unwrap();
            let mut decompressor = laz::LasZipDecompressor::new(file, vlr).unwrap();
            decompressor.decompress_many(&mut records).unwrap();
        }
        raw.push(records);
    }
    assert!(raw[0] == raw[1], "LAZ records differ from the LAS file's");
}
