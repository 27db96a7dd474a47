//! Distances against closed forms, ICP against a known motion, the
//! histogram's bookkeeping, and the quicklook's pixels.

use std::path::Path;

use inspect::icp::rotation_angle;
use inspect::quicklook::{BACKGROUND, FOREGROUND, TRAJECTORY};
use inspect::{
    CompareOptions, DistanceAccumulator, IcpOptions, PointTree, QuicklookOptions, RigidTransform,
    align, cloud_to_cloud, cloud_to_surface, colormap::viridis, font, render_quicklook,
};
use nalgebra::{Unit, UnitQuaternion, Vector3};

/// Writes points as a LAS 1.4 point format 6 file at 0.1 mm scale, with
/// intensity = index mod 65536.
fn write_cloud(path: &Path, points: &[[f64; 3]]) {
    let mut builder = las::Builder::from((1, 4));
    builder.point_format = las::point::Format::new(6).unwrap();
    let t = las::Transform {
        scale: 0.0001,
        offset: 0.0,
    };
    builder.transforms = las::Vector { x: t, y: t, z: t };
    let header = builder.into_header().unwrap();
    let mut writer = las::Writer::from_path(path, header).unwrap();
    for (i, p) in points.iter().enumerate() {
        writer
            .write_point(las::Point {
                x: p[0],
                y: p[1],
                z: p[2],
                intensity: (i % 65536) as u16,
                return_number: 1,
                number_of_returns: 1,
                gps_time: Some(0.0),
                ..Default::default()
            })
            .unwrap();
    }
    writer.close().unwrap();
}

/// A coordinate on the 0.1 mm storage grid, computed as the `las` reader
/// computes it (integer × scale + offset), so the file holds it exactly.
fn stored(c: f64) -> f64 {
    (c / 0.0001).round() * 0.0001 + 0.0
}

/// A square grid of `n × n` points at `spacing_m`, at height `z`, on the storage grid.
fn grid(n: usize, spacing_m: f64, z: f64) -> Vec<[f64; 3]> {
    (0..n * n)
        .map(|i| [(i % n) as f64 * spacing_m, (i / n) as f64 * spacing_m, z].map(stored))
        .collect()
}

/// Deterministic uniform numbers in [0, 1) (64-bit LCG, top 53 bits).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_cloud(n: usize, size: [f64; 3], seed: u64) -> Vec<[f64; 3]> {
    let mut rng = Lcg(seed);
    (0..n)
        .map(|_| {
            [
                rng.next() * size[0],
                rng.next() * size[1],
                rng.next() * size[2],
            ]
        })
        .collect()
}

#[test]
fn plane_against_its_copy_shifted_by_3_mm_is_3_mm_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.las");
    write_cloud(&a, &grid(50, 0.1, 0.003));
    let b = PointTree::new(grid(50, 0.1, 0.0)).unwrap();
    let options = CompareOptions {
        slab_points: 777, // several slabs
        ..CompareOptions::default()
    };
    let r = cloud_to_cloud(&a, &b, &options).unwrap();
    let s = &r.stats;
    assert_eq!(s.count, 2500);
    assert_eq!(r.points_read, 2500);
    for v in [s.mean_m, s.rms_m, s.p50_m, s.p95_m, s.p99_m, s.max_m] {
        assert!((v - 0.003).abs() < 1e-12, "{v}");
    }
    assert_eq!(r.coverage, 1.0);
    let full: Vec<_> = s.histogram.iter().filter(|b| b.count > 0).collect();
    assert_eq!(full.len(), 1);
    assert_eq!(full[0].count, 2500);
    assert!(full[0].from_m <= 0.003 + 1e-12 && full[0].to_m.unwrap() > 0.003);

    // The same plane against the surface z = 0 in closed form.
    let r = cloud_to_surface(&a, |p| p[2].abs(), &options).unwrap();
    assert!((r.stats.rms_m - 0.003).abs() < 1e-12);
    assert_eq!(r.coverage, 1.0);
    let tight = CompareOptions {
        tolerance_m: 0.002,
        ..CompareOptions::default()
    };
    assert_eq!(
        cloud_to_surface(&a, |p| p[2].abs(), &tight)
            .unwrap()
            .coverage,
        0.0
    );
}

#[test]
fn random_points_against_themselves_are_zero_and_fully_covered() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.las");
    // On the 0.1 mm storage grid so that the file holds the points exactly.
    let points: Vec<[f64; 3]> = random_cloud(5000, [20.0, 20.0, 5.0], 7)
        .into_iter()
        .map(|p| p.map(stored))
        .collect();
    write_cloud(&a, &points);
    let b = PointTree::new(points).unwrap();
    let r = cloud_to_cloud(&a, &b, &CompareOptions::default()).unwrap();
    let s = &r.stats;
    assert_eq!(s.count, 5000);
    assert_eq!(s.max_m, 0.0);
    assert_eq!(s.rms_m, 0.0);
    assert_eq!(s.p99_m, 0.0);
    assert_eq!(r.coverage, 1.0);
    assert_eq!(s.histogram[0].count, 5000);

    // --max-points: every k-th point only.
    let sub = CompareOptions {
        max_points: Some(1000),
        ..CompareOptions::default()
    };
    let r = cloud_to_cloud(&a, &b, &sub).unwrap();
    assert_eq!(r.stats.count, 1000);
    assert_eq!(r.points_read, 5000);
}

#[test]
fn coverage_counts_the_reference_points_with_no_measured_point_near() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.las");
    let reference = grid(100, 0.1, 0.0);
    // A lacks a 2 m × 2 m patch (20 × 20 grid points) in one corner.
    let measured: Vec<[f64; 3]> = reference
        .iter()
        .copied()
        .filter(|p| !(p[0] < 1.95 && p[1] < 1.95))
        .collect();
    assert_eq!(measured.len(), 10_000 - 400);
    write_cloud(&a, &measured);
    let b = PointTree::new(reference).unwrap();
    let r = cloud_to_cloud(&a, &b, &CompareOptions::default()).unwrap();
    assert_eq!(r.stats.max_m, 0.0);
    assert!((r.coverage - 0.96).abs() < 1e-12, "{}", r.coverage);
    // A tolerance reaching the neighbours across the patch's edge covers one more row and column.
    let wide = CompareOptions {
        tolerance_m: 0.1 + 1e-6,
        ..CompareOptions::default()
    };
    let r = cloud_to_cloud(&a, &b, &wide).unwrap();
    assert!((r.coverage - (10_000.0 - 19.0 * 19.0) / 10_000.0).abs() < 1e-12);
}

#[test]
fn icp_recovers_a_2_degree_rotation_and_a_30_cm_translation() {
    let b = random_cloud(20_000, [12.0, 9.0, 6.0], 11);
    let axis = Unit::new_normalize(Vector3::new(0.3, -0.4, 1.0));
    let rotation = UnitQuaternion::from_axis_angle(&axis, 2f64.to_radians()).to_rotation_matrix();
    let translation = Vector3::new(0.2, -0.2, 0.1).normalize() * 0.3;
    // A = truth⁻¹(B), so that aligning A onto B must find `truth`.
    let a: Vec<[f64; 3]> = b
        .iter()
        .map(|p| {
            let q = rotation.inverse() * (Vector3::from(*p) - translation);
            [q.x, q.y, q.z]
        })
        .collect();
    let tree = PointTree::new(b).unwrap();
    let found = align(&a, &tree, &IcpOptions::default()).unwrap();
    let angle_error = rotation_angle(&(found.transform.rotation.inverse() * rotation));
    let translation_error = (found.transform.translation - translation).norm();
    assert!(angle_error < 1e-6, "{angle_error} rad");
    assert!(translation_error < 1e-6, "{translation_error} m");
    assert!(found.rms_before_m > 0.05, "{}", found.rms_before_m);
    assert!(found.rms_after_m < 1e-6, "{}", found.rms_after_m);
    assert!(found.converged, "{} iterations", found.iterations);
    assert!((found.transform.angle_deg() - 2.0).abs() < 1e-6);
    // The reported roll/pitch/yaw rebuild the rotation.
    let t = found.transform.translation;
    let rebuilt = RigidTransform::from_rpy_deg(found.transform.rpy_deg(), [t.x, t.y, t.z]);
    assert!(rotation_angle(&(rebuilt.rotation.inverse() * rotation)) < 1e-6);
}

#[test]
fn histogram_counts_sum_to_the_count_and_percentiles_follow_the_ranks() {
    let mut acc = DistanceAccumulator::new(0.05);
    // 0.001, 0.002, … 1.000 m, plus zeros, a far outlier and a NaN.
    for i in 1..=1000 {
        acc.push(f64::from(i) * 0.001);
    }
    acc.push(0.0);
    acc.push(2500.0);
    acc.push(f64::NAN);
    let s = acc.finish();
    assert_eq!(s.count, 1002);
    assert_eq!(s.unmeasured, 1);
    assert_eq!(s.histogram.iter().map(|b| b.count).sum::<u64>(), s.count);
    assert_eq!(s.max_m, 2500.0);
    // Nearest rank: p50 is the 501st of 1002 sorted values, 0.500 m; within a bin's 0.1 %.
    assert!((s.p50_m - 0.500).abs() <= 0.0005, "{}", s.p50_m);
    assert!((s.p95_m - 0.951).abs() <= 0.001, "{}", s.p95_m);
    assert!((s.p99_m - 0.991).abs() <= 0.001, "{}", s.p99_m);
    assert_eq!(s.within_tolerance, 51); // 0 and 0.001 … 0.050
    assert_eq!(s.histogram.last().unwrap().to_m, None);
    assert_eq!(s.histogram.last().unwrap().count, 1);
    // Bins tile the line without gaps.
    for w in s.histogram.windows(2) {
        assert_eq!(w[0].to_m, Some(w[1].from_m));
    }
}

#[test]
fn quicklook_colours_known_pixels_and_draws_legend_scale_bar_and_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = dir.path().join("c.las");
    write_cloud(
        &cloud,
        &[
            [0.0, 0.0, 0.0],
            [5.0, 5.0, 5.0],
            [10.0, 10.0, 10.0],
            [10.0, 10.0, 7.0],
        ],
    );
    let options = QuicklookOptions {
        pixel_m: Some(0.5),
        trajectory: vec![[0.0, 2.0], [10.0, 2.0]],
        ..QuicklookOptions::default()
    };
    let q = render_quicklook(&cloud, &options).unwrap();
    assert_eq!((q.map.width, q.map.height), (21, 21));
    assert_eq!(q.points, 4);
    assert_eq!(q.filled_pixels, 3);
    assert_eq!(q.value_range, [0.0, 10.0]);
    let at = |x: f64, y: f64| {
        let (c, r) = q.pixel_of(x, y).unwrap();
        q.image.get(c, r).unwrap()
    };
    assert_eq!(at(0.0, 0.0), viridis(0.0));
    assert_eq!(at(5.0, 5.0), viridis(0.5));
    assert_eq!(at(10.0, 10.0), viridis(1.0)); // the highest of the pixel's two points
    assert_eq!(at(7.0, 8.0), BACKGROUND);
    assert_eq!(at(3.0, 2.0), TRAJECTORY);
    // The legend bar runs from high (top) to low (bottom).
    let l = q.legend;
    assert_eq!(q.image.get(l.x, l.y).unwrap(), viridis(1.0));
    assert_eq!(
        q.image.get(l.x + l.width - 1, l.y + l.height - 1).unwrap(),
        viridis(0.0)
    );
    // Its labels are drawn right of it.
    let labels = (l.x + l.width..q.image.width)
        .flat_map(|x| (l.y..l.y + l.height).map(move |y| (x, y)))
        .filter(|&(x, y)| q.image.get(x, y) == Some(FOREGROUND))
        .count();
    assert!(labels > 100, "{labels} label pixels");
    // 21 px × 0.5 m / 4 = 2.6 m → a 2 m scale bar of 4 px.
    assert_eq!(q.scale_bar_m, 2.0);
    assert_eq!(q.scale_bar.width, 4);
    for x in q.scale_bar.x..q.scale_bar.x + q.scale_bar.width {
        assert_eq!(q.image.get(x, q.scale_bar.y + 1).unwrap(), FOREGROUND);
    }

    // Written as a PNG and read back: the same size and pixels.
    let png_path = dir.path().join("q.png");
    q.image.write_png(&png_path).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&png_path).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut buf).unwrap();
    assert_eq!((frame.width, frame.height), (q.image.width, q.image.height));
    assert_eq!(frame.color_type, png::ColorType::Rgb);
    assert_eq!(&buf[..frame.buffer_size()], &q.image.pixels[..]);
    assert!(!dir.path().join("q.png.tmp").exists());

    // Intensity (index 0 … 3): the mean per pixel; pixel (10, 10) holds 2 and 3.
    let by_intensity = QuicklookOptions {
        colouring: inspect::Colouring::Intensity,
        pixel_m: Some(0.5),
        ..QuicklookOptions::default()
    };
    let q = render_quicklook(&cloud, &by_intensity).unwrap();
    assert_eq!(q.value_range, [0.0, 2.5]);
    let (c, r) = q.pixel_of(5.0, 5.0).unwrap();
    assert_eq!(q.image.get(c, r).unwrap(), viridis(1.0 / 2.5));
    // An unknown dimension names the ones there are.
    let bad = QuicklookOptions {
        colouring: inspect::Colouring::Dimension("colour".into()),
        ..QuicklookOptions::default()
    };
    let e = render_quicklook(&cloud, &bad).unwrap_err().to_string();
    assert!(e.contains("colour") && e.contains("intensity"), "{e}");
}

#[test]
fn the_bitmap_font_renders_every_digit_distinctly() {
    let chars = "0123456789.-m";
    let mut seen = Vec::new();
    for c in chars.chars() {
        let rows = font::glyph(c).unwrap();
        assert!(rows.iter().any(|r| *r != 0), "{c} is blank");
        assert!(rows.iter().all(|r| *r < 0x20), "{c} is wider than 5");
        assert!(!seen.contains(&rows), "{c} looks like another glyph");
        seen.push(rows);
    }
    assert!(font::glyph('x').is_none());
    let lit_one = |s: &str, scale: u32| {
        let mut n = 0;
        font::render(s, 3, 4, scale, |_, _| n += 1);
        n
    };
    // At scale 2 every font pixel is 4 image pixels; "10m" is its glyphs' sum.
    assert_eq!(
        lit_one("10m", 2),
        4 * (lit_one("1", 1) + lit_one("0", 1) + lit_one("m", 1))
    );
    assert_eq!(font::text_width("10m", 2), (3 * 6 - 1) * 2);
    // "8" lights exactly where its rows say, offset by the origin.
    let mut pixels = Vec::new();
    font::render("8", 3, 4, 1, |x, y| pixels.push((x, y)));
    assert!(pixels.contains(&(4, 4)) && pixels.contains(&(3, 5)) && !pixels.contains(&(3, 4)));
}

/// One Extra Bytes VLR descriptor (LAS 1.4 R15 table 24), 192 bytes.
fn descriptor(data_type: u8, name: &str, scale_offset: Option<(f64, f64)>) -> Vec<u8> {
    let mut d = vec![0u8; 192];
    d[2] = data_type;
    d[4..4 + name.len()].copy_from_slice(name.as_bytes());
    if let Some((scale, offset)) = scale_offset {
        d[3] = 0x18;
        d[112..120].copy_from_slice(&scale.to_le_bytes());
        d[136..144].copy_from_slice(&offset.to_le_bytes());
    }
    d
}

#[test]
fn named_extra_bytes_are_read_by_their_descriptors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("extra.las");
    let mut builder = las::Builder::from((1, 4));
    let mut format = las::point::Format::new(6).unwrap();
    format.extra_bytes = 2 + 4 + 2; // ring u16, range f32, temperature i16 scaled
    builder.point_format = format;
    let mut vlr_data = descriptor(3, "ring", None);
    vlr_data.extend(descriptor(9, "range", None));
    vlr_data.extend(descriptor(4, "temperature", Some((0.01, 20.0))));
    builder.vlrs.push(las::Vlr {
        user_id: "LASF_Spec".into(),
        record_id: 4,
        description: "extra bytes".into(),
        data: vlr_data,
    });
    let header = builder.into_header().unwrap();
    let mut writer = las::Writer::from_path(&path, header).unwrap();
    for i in 0..3u16 {
        let mut extra = Vec::new();
        extra.extend((i + 7).to_le_bytes());
        extra.extend((f32::from(i) * 1.5 + 2.0).to_le_bytes());
        extra.extend((-(i as i16) * 100).to_le_bytes());
        writer
            .write_point(las::Point {
                x: f64::from(i),
                gps_time: Some(0.0),
                return_number: 1,
                number_of_returns: 1,
                extra_bytes: extra,
                ..Default::default()
            })
            .unwrap();
    }
    writer.close().unwrap();

    let reader = las_io::reader::CloudReader::open(&path).unwrap();
    let names: Vec<&str> = reader
        .info()
        .extra
        .iter()
        .map(|f| f.name.as_str())
        .collect();
    assert_eq!(names, ["ring", "range", "temperature"]);
    let (mut xyz, mut values) = (Vec::new(), Vec::new());
    let mut read = |name: &str| {
        let mut r = las_io::reader::CloudReader::open(&path).unwrap();
        let d = r.dimension(name).unwrap();
        r.read_with(10, &d, &mut xyz, &mut values).unwrap();
        values.clone()
    };
    assert_eq!(read("ring"), [7.0, 8.0, 9.0]);
    assert_eq!(read("range"), [2.0, 3.5, 5.0]);
    let t = read("temperature");
    for (got, want) in t.iter().zip([20.0, 19.0, 18.0]) {
        assert!((got - want).abs() < 1e-12, "{got}");
    }
    assert!(reader.dimension("colour").is_err());
}
