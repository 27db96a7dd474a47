//! Writing the accuracy report: Markdown tables and PNG plots.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{Result, io_at};
use inspect::chart::{Chart, Series, SeriesStyle, render_chart};
use inspect::{Colouring, QuicklookOptions, render_quicklook};
use las_io::extra_bytes::{ExtraDimension, ExtraType};
use las_io::packer::CloudPoints;
use las_io::writer::{CloudOptions, CloudWriter};

use crate::{CorrectionRow, RangeBin, Reference, Session, StudyOptions, StudyResults};

/// Within this ratio a measured effect "agrees" with its closed form.
pub const AGREEMENT: f64 = 0.10;

const ERROR_MM: ExtraDimension = ExtraDimension {
    name: "error_mm",
    kind: ExtraType::F32,
    description: "distance to the true point, mm",
};

/// The folder of the report's images: `<report stem>/` beside it.
fn image_dir(options: &StudyOptions) -> PathBuf {
    let stem = options
        .report
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "accuracy".into());
    options.report.parent().unwrap_or(Path::new(".")).join(stem)
}

/// A top view of a reference cloud coloured by each point's error to its
/// true point (`<images>/<name>.png`).
pub(super) fn top_view(
    session: &Session,
    reference: &Reference<'_>,
    options: &StudyOptions,
    name: &str,
) -> Result<()> {
    let dir = image_dir(options);
    std::fs::create_dir_all(&dir).map_err(io_at(&dir))?;
    let points = (0..reference.cloud.len()).filter_map(|i| {
        let t = reference.truth[i]?;
        let p = reference.cloud.xyz[i];
        Some((
            p,
            reference.cloud.time_gps_s[i],
            reference.cloud.intensity[i],
            ((p - t.position).norm() * 1e3) as f32,
        ))
    });
    value_map(
        points,
        ERROR_MM,
        &session.dir.join(format!("{name}.las")),
        &dir.join(format!("{name}.png")),
    )
}

/// A top view of points coloured by one value each: (position, GPS time,
/// intensity, value) written as a cloud with `dimension` at `las`, drawn by
/// quicklook into `image`, the cloud removed.
pub(super) fn value_map(
    points: impl Iterator<Item = (nalgebra::Vector3<f64>, f64, u16, f32)>,
    dimension: ExtraDimension,
    las: &Path,
    image: &Path,
) -> Result<()> {
    let mut cloud = CloudPoints::default();
    for (p, time_s, intensity, value) in points {
        cloud.x.push(p.x);
        cloud.y.push(p.y);
        cloud.z.push(p.z);
        cloud.time_s.push(time_s);
        cloud.intensity.push(intensity);
        cloud.return_number.push(1);
        cloud.number_of_returns.push(1);
        cloud.classification.push(0);
        cloud.scan_angle_deg.push(0.0);
        cloud.user_data.push(0);
        cloud.point_source_id.push(0);
        cloud.extra.extend_from_slice(&value.to_le_bytes());
    }
    let name = dimension.name;
    let mut writer = CloudWriter::create(
        las,
        CloudOptions {
            extra: vec![dimension],
            ..CloudOptions::default()
        },
    )?;
    writer.write(&cloud)?;
    writer.finish()?;
    let look = render_quicklook(
        las,
        &QuicklookOptions {
            colouring: Colouring::Dimension(name.into()),
            size_px: 900,
            ..QuicklookOptions::default()
        },
    )?;
    look.image.write_png(image)?;
    std::fs::remove_file(las).ok();
    Ok(())
}

const COLOURS: [[u8; 3]; 4] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
];

/// Measured (markers) against predicted (lines), one colour per sweep value.
fn bins_chart(bins: &[RangeBin], path: &Path) -> Result<Vec<String>> {
    let mut sweeps: Vec<String> = Vec::new();
    for b in bins {
        if !sweeps.contains(&b.sweep) {
            sweeps.push(b.sweep.clone());
        }
    }
    let mut series = Vec::new();
    for (k, s) in sweeps.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let of: Vec<&RangeBin> = bins.iter().filter(|b| &b.sweep == s).collect();
        series.push(Series {
            points: of.iter().map(|b| [b.range_m, b.predicted_mm]).collect(),
            colour,
            style: SeriesStyle::Line,
        });
        series.push(Series {
            points: of.iter().map(|b| [b.range_m, b.measured_mm]).collect(),
            colour,
            style: SeriesStyle::Markers,
        });
    }
    let chart = render_chart(&Chart {
        width: 720,
        height: 420,
        series,
    });
    chart.image.write_png(path)?;
    Ok(sweeps)
}

fn colour_name(k: usize) -> &'static str {
    ["blue", "red", "green", "purple"][k % 4]
}

fn fmt_mm(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A Markdown table cell: pipes inside it escaped.
fn cell(text: &str) -> String {
    text.replace('|', "\\|")
}

fn row_line(r: &CorrectionRow) -> String {
    let agree = match r.agreement() {
        Some(a) => format!(
            "{:.3} {}",
            a,
            if (a - 1.0).abs() <= AGREEMENT {
                "✓"
            } else {
                "✗"
            }
        ),
        None => "—".into(),
    };
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        cell(&r.correction),
        cell(&r.scenario),
        fmt_mm(r.without_mm),
        fmt_mm(r.with_mm),
        if r.reduces_error() { "yes" } else { "**no**" },
        r.effect_mm.map(fmt_mm).unwrap_or_else(|| "—".into()),
        r.predicted_mm.map(fmt_mm).unwrap_or_else(|| "—".into()),
        agree,
        cell(&r.formula),
    )
}

fn bins_table(out: &mut String, bins: &[RangeBin], measured: &str) {
    let _ = writeln!(
        out,
        "| sweep | range bin (m) | points | measured {measured} (mm) | predicted (mm) | ratio |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    for b in bins {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {:.3} |",
            b.sweep,
            b.range_m,
            b.points,
            fmt_mm(b.measured_mm),
            fmt_mm(b.predicted_mm),
            b.measured_mm / b.predicted_mm
        );
    }
}

/// Writes the Markdown report and its charts.
pub(super) fn write(results: &StudyResults, options: &StudyOptions) -> Result<()> {
    let dir = image_dir(options);
    std::fs::create_dir_all(&dir).map_err(io_at(&dir))?;
    let rel = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let azimuth_sweeps = bins_chart(&results.azimuth_bins, &dir.join("azimuth_vs_range.png"))?;
    let time_sweeps = bins_chart(&results.time_bins, &dir.join("time_vs_range.png"))?;
    bins_chart(&results.noise.by_range, &dir.join("noise_vs_range.png"))?;
    let legend = |sweeps: &[String]| -> String {
        sweeps
            .iter()
            .enumerate()
            .map(|(k, s)| format!("{} = {s}", colour_name(k)))
            .collect::<Vec<_>>()
            .join(", ")
    };

    let mut md = String::new();
    let _ = writeln!(md, "# Accuracy report\n");
    let _ = writeln!(
        md,
        "Generated by `lidar-georef simulate --study{}` in {:.0} s; every number below \
         comes from that run. Each scenario is simulated ({} s drives unless said), \
         georeferenced by the product's own `convert` with every correction on and \
         again with one correction off, and each point is compared with the true point \
         of its firing (`truth_points.bin`). Errors are RMS 3-D distances to the truth in \
         millimetres, after the LAS file's 1 mm quantisation.\n",
        if results.quick { " --quick" } else { "" },
        results.elapsed_s,
        results.duration_s
    );
    let _ = writeln!(
        md,
        "Regenerate: `cargo run --release -p lidar-georef-cli -- simulate --study -o target/study \
         --report docs/accuracy.md` (add `--quick` for the short version CI runs, \
         `--json` for the numbers as JSON).\n"
    );
    let _ = writeln!(md, "## Corrections, one at a time\n");
    let _ = writeln!(
        md,
        "*effect* is the RMS distance between the two clouds, point by point (the same \
         returns of the same packets); *predicted* is the closed form evaluated at each \
         point's own geometry (range r from the spin axis, firing index k, interpolation \
         fraction t, velocity), RMS over the points; *ratio* = effect ÷ predicted, ✓ when \
         within {:.0} %.\n",
        AGREEMENT * 100.0
    );
    let _ = writeln!(
        md,
        "| correction | scenario | error without (mm) | error with (mm) | reduces error | effect (mm) | predicted (mm) | ratio | closed form |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for r in &results.rows {
        let _ = writeln!(md, "{}", row_line(r));
    }
    let n = &results.noise;
    let _ = writeln!(
        md,
        "| Datasheet noise (propagated) | figure-eight 5 m/s, linear position blend | {} | {} (noise-free floor) | — | — | {} | {:.3} {} | see below |",
        fmt_mm(n.measured_mm),
        fmt_mm(n.floor_mm),
        fmt_mm(n.predicted_mm),
        n.measured_mm / n.predicted_mm,
        if (n.measured_mm / n.predicted_mm - 1.0).abs() <= AGREEMENT {
            "✓"
        } else {
            "✗"
        }
    );

    let _ = writeln!(md, "\n## Per-firing azimuth, by range and rotor speed\n");
    let _ = writeln!(
        md,
        "The seed placed every firing of a sequence at the sequence's azimuth. Firing k \
         fires k·2.304 µs after the first, while the rotor turns by α = 2πf·k·2.304 µs, \
         so the point lands on the chord r·√(2(1−cos α)) away (r: distance from the spin \
         axis, the thesis's d). Mean effect per range bin (±1 m at 5 and 10 m, ±2 m at \
         20 m, ±4 m at 40 m):\n"
    );
    bins_table(&mut md, &results.azimuth_bins, "mean");
    let _ = writeln!(
        md,
        "\n![per-firing azimuth: measured (markers) and the chord (lines) against range, mm]({rel}/azimuth_vs_range.png)\n\n\
         *Mean displacement (mm, y) against range (m, x); markers measured, lines the \
         closed form; {}.*\n",
        legend(&azimuth_sweeps)
    );
    let _ = writeln!(
        md,
        "Below the 0.01° rounding: the sensor rounds block azimuths to 0.01° \
         (σ = 0.0029° uniform), but the rotor turns smoothly, so the line fitted over 5 \
         packets recovers each firing's azimuth far more finely. Measured on packets \
         encoded at 600 rpm with each firing's exact azimuth known, decoded: \
         **{:.5}°** RMS from the rounded block azimuths, **{:.5}°** RMS with the \
         rotor fit ({:.0}× finer). At 100 m the fit's residual is \
         {:.2} mm, against {:.1} mm from the rounding.\n",
        results.rotor_fit[0],
        results.rotor_fit[1],
        results.rotor_fit[0] / results.rotor_fit[1].max(1e-12),
        results.rotor_fit[1].to_radians() * 1e5,
        results.rotor_fit[0].to_radians() * 1e5
    );

    let _ = writeln!(md, "## Per-point time, by range and speed\n");
    let _ = writeln!(
        md,
        "With one time per packet, a point fired Δt after its packet's stamp (up to \
         1.33 ms) is placed with the pose of the stamp; to first order it moves by \
         |v + ω×w|·Δt, v the vehicle's velocity, ω its turn rate and w the point's offset \
         from the vehicle reference point. RMS per range bin:\n"
    );
    bins_table(&mut md, &results.time_bins, "RMS");
    let _ = writeln!(
        md,
        "\n![per-point time: measured and predicted against range]({rel}/time_vs_range.png)\n\n\
         *RMS displacement (mm) against range (m); {}.*\n",
        legend(&time_sweeps)
    );

    let _ = writeln!(md, "## SLERP against the linear blend of rotated points\n");
    let _ = writeln!(
        md,
        "The seed rotated each point by both surrounding attitudes and blended the two \
         results linearly: the point lands on the chord instead of the arc. Between \
         samples that differ by α, at fraction t, the blend misses by \
         h·|(1−t) + t·e^(iα) − e^(itα)|, h the point's distance from the turn's axis; at \
         t = ½ that is the thesis's d·(1−cos(α/2)). RMS per bin of h:\n"
    );
    bins_table(&mut md, &results.interpolation_bins, "RMS");
    let _ = writeln!(
        md,
        "\nAt mid-interval (t = ½ ± 0.02, h > 5 m): measured effect ÷ h = {:.3e}, \
         1 − cos(α/2) = {:.3e} (ratio {:.3}).\n",
        results.interpolation_midpoint[0],
        results.interpolation_midpoint[1],
        results.interpolation_midpoint[0] / results.interpolation_midpoint[1].max(1e-300)
    );

    let _ = writeln!(md, "## Clock synchronisation\n");
    let _ = writeln!(
        md,
        "Free-running sensor clocks (LiDAR +0.25 s and +30 ppm, IMU −0.7 s and −20 ppm, \
         GNSS +0.13 s and +10 ppm), each message received by the host after a latency \
         with jitter; the last row is the same drive with every clock on GPS time.\n"
    );
    let _ = writeln!(md, "| timing | RMS error (mm) | points |");
    let _ = writeln!(md, "|---|---|---|");
    for c in &results.clock_modes {
        let _ = writeln!(md, "| {} | {} | {} |", c.mode, fmt_mm(c.rms_mm), c.points);
    }
    let _ = writeln!(md);

    let h = &results.heading;
    let _ = writeln!(md, "## Heading calibration\n");
    let _ = writeln!(
        md,
        "The IMU's heading is biased by {}° (the rig says 0°). `calibrate heading` \
         compares the IMU heading with the GNSS course over ground on straight, fast \
         stretches of the whole shuttle drive ({} segments, both directions: {}) and \
         finds **{:.4}° ± {:.4}°** for the rig's `heading_offset_deg` (the truth is \
         {}°, error {:.4}°). With it, the cloud's error is {} mm; the same drive with \
         an unbiased IMU gives {} mm (IMU heading noise 0.05°, GNSS 1 cm); without it, \
         {} mm.\n",
        h.bias_deg,
        h.segments,
        if h.both_directions { "yes" } else { "no" },
        h.estimate_deg,
        h.sigma_deg,
        -h.bias_deg,
        (h.estimate_deg + h.bias_deg).abs(),
        fmt_mm(
            results
                .rows
                .iter()
                .find(|r| r.correction.starts_with("Heading"))
                .map_or(f64::NAN, |r| r.with_mm)
        ),
        fmt_mm(h.unbiased_mm),
        fmt_mm(
            results
                .rows
                .iter()
                .find(|r| r.correction.starts_with("Heading"))
                .map_or(f64::NAN, |r| r.without_mm)
        ),
    );
    let g = &results.ghosts;
    let _ = writeln!(md, "## Ghost points\n");
    let _ = writeln!(
        md,
        "A polished panel reflects part of the beams on to a building behind it: the \
         sensor reports the whole path along the original beam, so those returns lie \
         far behind the panel (the thesis's polished wall edge). The simulator knows \
         which returns are ghosts. `filter --ghosts` (a return of a ring far behind the \
         returns the same laser saw just before and just after) removes **{} of {} \
         ghosts ({:.2} %)** and **{} of {} true points ({:.3} %)**. RMS distance to the \
         scene's surfaces: {} mm before, {} mm after; the true returns alone: {} mm.\n",
        g.ghosts_removed,
        g.ghosts,
        100.0 * g.ghosts_removed as f64 / g.ghosts.max(1) as f64,
        g.true_points_removed,
        g.true_points,
        100.0 * g.true_points_removed as f64 / g.true_points.max(1) as f64,
        fmt_mm(g.rms_to_surface_before_mm),
        fmt_mm(g.rms_to_surface_after_mm),
        fmt_mm(g.rms_to_surface_true_only_mm)
    );

    let _ = writeln!(md, "## Datasheet noise, propagated\n");
    let _ = writeln!(
        md,
        "Noises simulated at the datasheet values: VLP-16 range σ = {:.0} mm, IMU roll and \
         pitch σ = {}°, heading σ = {}°, RTK GNSS σ = {:.0} mm per axis (white, independent \
         per sample). Propagation, per point, from its own geometry (first order):\n",
        n.range_sigma_m * 1e3,
        n.roll_pitch_sigma_deg,
        n.heading_sigma_deg,
        n.gnss_sigma_m * 1e3
    );
    let _ = writeln!(
        md,
        "- range noise moves the point along its beam: σ_r²;\n\
         - an attitude error δφ turns the point about the antenna (the fix holds the \
         antenna where it is): roll about the body x axis, pitch about body y, heading \
         about the vertical, each moving it by |axis × w|·δ, w = point − antenna;\n\
         - GNSS noise moves it as it is: 3σ_g²;\n\
         - SLERP and the linear position blend weigh two independent samples by (1−t) and \
         t: the variance shrinks by (1−t)² + t², 2/3 on average over the interval;\n\
         - the noise-free floor of the same drive and options ({} mm: range and LAS \
         quantisation, the linear position blend's chord on the curves) adds in quadrature.\n\n\
         σ² = σ_r² + ⅔·[σ_rp²(|x_b×w|² + |y_b×w|²) + σ_h²|z×w|²] + ⅔·3σ_g² + floor²\n",
        fmt_mm(n.floor_mm)
    );
    let _ = writeln!(
        md,
        "Measured RMS **{} mm** over {} points; propagated **{} mm** (ratio {:.3}). Each term \
         alone: range {} mm, roll/pitch {} mm, heading {} mm, GNSS {} mm.\n",
        fmt_mm(n.measured_mm),
        n.points,
        fmt_mm(n.predicted_mm),
        n.measured_mm / n.predicted_mm,
        fmt_mm(n.terms_mm[0]),
        fmt_mm(n.terms_mm[1]),
        fmt_mm(n.terms_mm[2]),
        fmt_mm(n.terms_mm[3])
    );
    bins_table(&mut md, &n.by_range, "RMS");
    let _ = writeln!(
        md,
        "\n![datasheet noise: measured and propagated RMS against range]({rel}/noise_vs_range.png)\n\n\
         *RMS error (mm) against range (m); markers measured, line propagated.*\n"
    );
    let _ = writeln!(
        md,
        "![top view of the noisy cloud coloured by error]({rel}/top_view_noise.png)\n\n\
         *Top view of the figure-eight cloud with datasheet noise, coloured by each point's \
         distance to its true point (legend in mm): heading noise grows with range.*\n"
    );
    let _ = writeln!(
        md,
        "![top view of the noise-free cloud coloured by error]({rel}/top_view_noise_free.png)\n\n\
         *The same drive noise-free, every correction on: what is left is the format's \
         quantisation.*\n"
    );
    let tmp = options.report.with_extension("md.tmp");
    std::fs::write(&tmp, md).map_err(io_at(&tmp))?;
    std::fs::rename(&tmp, &options.report).map_err(io_at(&options.report))?;
    Ok(())
}
