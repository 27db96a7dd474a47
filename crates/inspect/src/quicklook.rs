//! A top-down raster of a cloud (x right = east, y up = north): each pixel
//! holds the highest z of its points (for height) or the mean of the chosen
//! dimension, coloured by viridis over the 0.1th–99.9th percentile of the
//! filled pixels (their minimum and maximum when those percentiles are
//! equal), on a dark background, with a legend bar (top = high), a
//! scale bar of a round length and, when given, the trajectory as a line.

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::colormap::viridis;
use crate::error::{Error, Result};
use crate::font;
use las_io::reader::{CloudReader, DEFAULT_SLAB_POINTS, Dimension};

/// Empty pixels and margins.
pub const BACKGROUND: [u8; 3] = [18, 18, 22];
/// Labels, the scale bar and the legend frame.
pub const FOREGROUND: [u8; 3] = [235, 235, 235];
/// The trajectory line.
pub const TRAJECTORY: [u8; 3] = [255, 60, 120];
/// Image pixels per font pixel of the labels.
pub const FONT_SCALE: u32 = 2;
const MARGIN: u32 = 12;
const GAP: u32 = 16;
const BAR_WIDTH: u32 = 16;
const LABEL_GAP: u32 = 6;
const MIN_LEGEND_HEIGHT: u32 = 64;
/// The largest map side, pixels.
pub const MAX_MAP_SIDE: u32 = 20_000;

/// What a pixel's colour shows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Colouring {
    /// The highest z of the pixel's points, metres.
    Height,
    /// Mean intensity.
    Intensity,
    /// Mean laser ring (extra bytes `ring`).
    Ring,
    /// Mean return number.
    Return,
    /// Mean of a dimension by name (see [`CloudReader::dimension`](las_io::reader::CloudReader::dimension)).
    Dimension(String),
}

impl Colouring {
    /// `height`, `intensity`, `ring`, `return`, or any other dimension name.
    pub fn parse(name: &str) -> Colouring {
        match name {
            "height" => Colouring::Height,
            "intensity" => Colouring::Intensity,
            "ring" => Colouring::Ring,
            "return" => Colouring::Return,
            other => Colouring::Dimension(other.to_owned()),
        }
    }
}

/// How to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct QuicklookOptions {
    /// What the colour shows.
    pub colouring: Colouring,
    /// Pixel size, metres; when `None`, the longer side of the cloud's
    /// bounds gets `size_px` pixels.
    pub pixel_m: Option<f64>,
    /// Map pixels along the cloud's longer side when `pixel_m` is `None`.
    pub size_px: u32,
    /// A polyline to draw (east, north metres in the cloud's frame).
    pub trajectory: Vec<[f64; 2]>,
    /// Points read per slab.
    pub slab_points: usize,
}

impl Default for QuicklookOptions {
    fn default() -> Self {
        QuicklookOptions {
            colouring: Colouring::Height,
            pixel_m: None,
            size_px: 1000,
            trajectory: Vec::new(),
            slab_points: DEFAULT_SLAB_POINTS,
        }
    }
}

/// An 8-bit RGB image, rows top first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width × height × 3` bytes, row-major.
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// An image filled with one colour.
    pub fn new(width: u32, height: u32, fill: [u8; 3]) -> RgbImage {
        let n = width as usize * height as usize;
        let mut pixels = Vec::with_capacity(n * 3);
        for _ in 0..n {
            pixels.extend_from_slice(&fill);
        }
        RgbImage {
            width,
            height,
            pixels,
        }
    }

    fn offset(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height)
            .then(|| (y as usize * self.width as usize + x as usize) * 3)
    }

    /// The colour at (x, y) (`None` outside).
    pub fn get(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        let o = self.offset(x, y)?;
        Some([self.pixels[o], self.pixels[o + 1], self.pixels[o + 2]])
    }

    /// Sets (x, y) (ignored outside).
    pub fn set(&mut self, x: u32, y: u32, c: [u8; 3]) {
        if let Some(o) = self.offset(x, y) {
            self.pixels[o..o + 3].copy_from_slice(&c);
        }
    }

    /// Fills a rectangle (clipped).
    pub fn fill_rect(&mut self, r: PixelRect, c: [u8; 3]) {
        for y in r.y..r.y.saturating_add(r.height) {
            for x in r.x..r.x.saturating_add(r.width) {
                self.set(x, y, c);
            }
        }
    }

    /// Writes the image as an 8-bit RGB PNG, through a temporary file
    /// beside `path` renamed into place.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let io = |source| Error::Io {
            path: tmp.clone(),
            source,
        };
        let png_err = |e: png::EncodingError| Error::Png {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let file = std::fs::File::create(&tmp).map_err(io)?;
        let written = (|| {
            let mut encoder = png::Encoder::new(BufWriter::new(file), self.width, self.height);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(png_err)?;
            writer.write_image_data(&self.pixels).map_err(png_err)?;
            writer.finish().map_err(png_err)?;
            std::fs::rename(&tmp, path).map_err(|source| Error::Io {
                path: path.to_path_buf(),
                source,
            })
        })();
        if written.is_err() {
            // A full disk must not leave `q.png.tmp` behind.
            let _ = std::fs::remove_file(&tmp);
        }
        written
    }
}

/// A rectangle of image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PixelRect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// A drawn quicklook and where things are in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Quicklook {
    /// The image.
    pub image: RgbImage,
    /// The map area.
    pub map: PixelRect,
    /// Pixel size, metres.
    pub pixel_m: f64,
    /// World x of the map's left edge and y of its top edge, metres.
    pub top_left_m: [f64; 2],
    /// The values at the bottom and top of the legend (0.1th and 99.9th
    /// percentile of the filled pixels, or their extremes when those are
    /// equal), in the dimension's unit.
    pub value_range: [f64; 2],
    /// The legend's colour bar (top = high).
    pub legend: PixelRect,
    /// The scale bar.
    pub scale_bar: PixelRect,
    /// The scale bar's length, metres.
    pub scale_bar_m: f64,
    /// Points read.
    pub points: u64,
    /// Points outside the header bounds or without a value, not drawn.
    pub points_skipped: u64,
    /// Map pixels with at least one point.
    pub filled_pixels: u64,
}

impl Quicklook {
    /// The image pixel (column, row) of a world point, if on the map.
    pub fn pixel_of(&self, east_m: f64, north_m: f64) -> Option<(u32, u32)> {
        let c = ((east_m - self.top_left_m[0]) / self.pixel_m).floor();
        let r = ((self.top_left_m[1] - north_m) / self.pixel_m).floor();
        if !(c >= 0.0
            && r >= 0.0
            && c < f64::from(self.map.width)
            && r < f64::from(self.map.height))
        {
            return None;
        }
        Some((self.map.x + c as u32, self.map.y + r as u32))
    }
}

/// Reads a trajectory CSV with `east_m` and `north_m` columns (the
/// `convert --trajectory-out` format), metres; `#` lines and blank lines
/// are skipped.
pub fn read_trajectory_csv(path: &Path) -> Result<Vec<[f64; 2]>> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |line: usize, message: String| Error::Trajectory {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut columns: Option<(usize, usize)> = None;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        match columns {
            None => {
                let find = |name: &str| fields.iter().position(|f| *f == name);
                match (find("east_m"), find("north_m")) {
                    (Some(e), Some(n)) => columns = Some((e, n)),
                    _ => {
                        return Err(bad(
                            i + 1,
                            "the header has no east_m and north_m columns".into(),
                        ));
                    }
                }
            }
            Some((e, n)) => {
                let value = |k: usize| -> Result<f64> {
                    fields
                        .get(k)
                        .and_then(|s| s.parse::<f64>().ok())
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| bad(i + 1, format!("column {} is not a number", k + 1)))
                };
                out.push([value(e)?, value(n)?]);
            }
        }
    }
    Ok(out)
}

/// A round length (1, 2 or 5 × 10^k metres) of at most `target_m` (at
/// least one pixel), and its label.
fn scale_length(target_m: f64, pixel_m: f64) -> (f64, String) {
    let target = target_m.max(pixel_m);
    let k = target.log10().floor() as i32;
    let base = 10f64.powi(k);
    let m = [5.0, 2.0, 1.0]
        .into_iter()
        .find(|m| m * base <= target * (1.0 + 1e-12))
        .unwrap_or(1.0);
    let length = m * base;
    let label = if k >= 0 {
        format!("{length:.0}m")
    } else {
        format!("{length:.*}m", (-k) as usize)
    };
    (length, label)
}

/// A legend label with as many decimals as the value range needs.
fn format_value(v: f64, range: f64, unit: &str) -> String {
    let decimals = if range > 0.0 {
        (2 - range.log10().floor() as i32).clamp(0, 4)
    } else {
        2
    } as usize;
    let s = format!("{v:.decimals$}");
    let s = if s.starts_with('-') && s.trim_start_matches(['-', '0', '.']).is_empty() {
        s[1..].to_owned()
    } else {
        s
    };
    format!("{s}{unit}")
}

/// Nearest-rank percentile of sorted values.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
    sorted[rank - 1]
}

fn draw_line(image: &mut RgbImage, clip: PixelRect, a: (i64, i64), b: (i64, i64), c: [u8; 3]) {
    let (mut x, mut y) = a;
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = (
        if a.0 < b.0 { 1 } else { -1 },
        if a.1 < b.1 { 1 } else { -1 },
    );
    let mut err = dx + dy;
    let inside = |x: i64, y: i64| {
        x >= i64::from(clip.x)
            && y >= i64::from(clip.y)
            && x < i64::from(clip.x + clip.width)
            && y < i64::from(clip.y + clip.height)
    };
    // Bounded: a segment longer than the map is walked at most this far.
    let max_steps = (dx - dy + 1).min(4 * i64::from(MAX_MAP_SIDE));
    for _ in 0..max_steps {
        if inside(x, y) {
            image.set(x as u32, y as u32, c);
        }
        if x == b.0 && y == b.1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// Reads the cloud in slabs and draws its quicklook.
pub fn render_quicklook(path: &Path, options: &QuicklookOptions) -> Result<Quicklook> {
    let mut reader = CloudReader::open(path)?;
    let info = reader.info().clone();
    if info.points == 0 {
        return Err(Error::EmptyCloud { path: path.into() });
    }
    let (dimension, unit, max_mode) = match &options.colouring {
        Colouring::Height => (Dimension::Z, "m", true),
        Colouring::Intensity => (Dimension::Intensity, "", false),
        Colouring::Ring => (reader.dimension("ring")?, "", false),
        Colouring::Return => (Dimension::ReturnNumber, "", false),
        Colouring::Dimension(name) => {
            let d = reader.dimension(name)?;
            let unit = if matches!(name.as_str(), "z" | "range") {
                "m"
            } else {
                ""
            };
            (d, unit, false)
        }
    };
    let (min, max) = (info.min, info.max);
    let span = [(max[0] - min[0]).max(0.0), (max[1] - min[1]).max(0.0)];
    if !(span[0].is_finite() && span[1].is_finite()) {
        return Err(Error::InvalidOption {
            name: "cloud bounds",
            message: format!("header bounds {min:?} – {max:?} are not finite"),
        });
    }
    let pixel_m = match options.pixel_m {
        Some(p) if p.is_finite() && p > 0.0 => p,
        Some(p) => {
            return Err(Error::InvalidOption {
                name: "pixel",
                message: format!("{p} m: must be > 0"),
            });
        }
        None => {
            if options.size_px == 0 {
                return Err(Error::InvalidOption {
                    name: "width",
                    message: "must be ≥ 1 pixel".into(),
                });
            }
            let longer = span[0].max(span[1]);
            if longer > 0.0 {
                longer / f64::from(options.size_px)
            } else {
                1.0
            }
        }
    };
    let cols = (span[0] / pixel_m).floor() + 1.0;
    let rows = (span[1] / pixel_m).floor() + 1.0;
    if cols > f64::from(MAX_MAP_SIDE) || rows > f64::from(MAX_MAP_SIDE) {
        return Err(Error::InvalidOption {
            name: "pixel",
            message: format!(
                "{pixel_m} m makes a {cols} × {rows} map, more than {MAX_MAP_SIDE} pixels a side"
            ),
        });
    }
    let (cols, rows) = (cols as u32, rows as u32);
    let cells = cols as usize * rows as usize;
    let mut value = vec![if max_mode { f64::NEG_INFINITY } else { 0.0 }; cells];
    let mut count = vec![0u32; cells];
    let (mut points, mut skipped) = (0u64, 0u64);
    let (mut xyz, mut values) = (Vec::new(), Vec::new());
    while reader.read_with(
        options.slab_points.max(1),
        &dimension,
        &mut xyz,
        &mut values,
    )? > 0
    {
        for (p, v) in xyz.iter().zip(&values) {
            points += 1;
            let c = ((p[0] - min[0]) / pixel_m).floor();
            let r = ((max[1] - p[1]) / pixel_m).floor();
            if !(v.is_finite()
                && c >= 0.0
                && r >= 0.0
                && c < f64::from(cols)
                && r < f64::from(rows))
            {
                skipped += 1;
                continue;
            }
            let i = r as usize * cols as usize + c as usize;
            if max_mode {
                value[i] = value[i].max(*v);
            } else {
                value[i] += v;
            }
            count[i] = count[i].saturating_add(1);
        }
    }
    if !max_mode {
        for (v, n) in value.iter_mut().zip(&count) {
            if *n > 0 {
                *v /= f64::from(*n);
            }
        }
    }
    let mut filled: Vec<f64> = value
        .iter()
        .zip(&count)
        .filter(|(_, n)| **n > 0)
        .map(|(v, _)| *v)
        .collect();
    filled.sort_unstable_by(f64::total_cmp);
    let value_range = match (filled.first(), filled.last()) {
        (Some(&lo), Some(&hi)) => {
            let robust = [percentile(&filled, 0.001), percentile(&filled, 0.999)];
            if robust[1] > robust[0] {
                robust
            } else {
                [lo, hi]
            }
        }
        _ => [0.0, 0.0],
    };
    let colour_of = |v: f64| {
        let (lo, hi) = (value_range[0], value_range[1]);
        viridis(if hi > lo { (v - lo) / (hi - lo) } else { 0.5 })
    };

    // Layout.
    let glyph_h = font::GLYPH_SIZE.1 * FONT_SCALE;
    let range = value_range[1] - value_range[0];
    let labels = [
        format_value(value_range[1], range, unit),
        format_value((value_range[0] + value_range[1]) / 2.0, range, unit),
        format_value(value_range[0], range, unit),
    ];
    let label_w = labels
        .iter()
        .map(|l| font::text_width(l, FONT_SCALE))
        .max()
        .unwrap_or(0);
    let legend_h = rows.max(MIN_LEGEND_HEIGHT);
    let map = PixelRect {
        x: MARGIN,
        y: MARGIN,
        width: cols,
        height: rows,
    };
    let legend = PixelRect {
        x: MARGIN + cols + GAP,
        y: MARGIN,
        width: BAR_WIDTH,
        height: legend_h,
    };
    let (scale_bar_m, scale_label) = scale_length(f64::from(cols) * pixel_m / 4.0, pixel_m);
    let bar_px = ((scale_bar_m / pixel_m).round() as u32).max(1);
    let bar_y = MARGIN + legend_h + GAP;
    let scale_bar = PixelRect {
        x: MARGIN,
        y: bar_y,
        width: bar_px,
        height: 4,
    };
    let width = (legend.x + BAR_WIDTH + LABEL_GAP + label_w + MARGIN)
        .max(MARGIN + bar_px + 8 + font::text_width(&scale_label, FONT_SCALE) + MARGIN);
    let height = bar_y + glyph_h + MARGIN;
    let mut image = RgbImage::new(width, height, BACKGROUND);

    // The map.
    for r in 0..rows {
        for c in 0..cols {
            let i = r as usize * cols as usize + c as usize;
            if count[i] > 0 {
                image.set(map.x + c, map.y + r, colour_of(value[i]));
            }
        }
    }
    let top_left_m = [min[0], max[1]];
    let to_px = |p: &[f64; 2]| {
        (
            i64::from(map.x) + ((p[0] - top_left_m[0]) / pixel_m).floor().clamp(-1e9, 1e9) as i64,
            i64::from(map.y) + ((top_left_m[1] - p[1]) / pixel_m).floor().clamp(-1e9, 1e9) as i64,
        )
    };
    for w in options.trajectory.windows(2) {
        draw_line(&mut image, map, to_px(&w[0]), to_px(&w[1]), TRAJECTORY);
    }
    if let [only] = options.trajectory[..] {
        let p = to_px(&only);
        draw_line(&mut image, map, p, p, TRAJECTORY);
    }

    // The legend: a colour bar, top = high, and three labels.
    for r in 0..legend_h {
        let t = if legend_h > 1 {
            1.0 - f64::from(r) / f64::from(legend_h - 1)
        } else {
            0.5
        };
        for c in 0..BAR_WIDTH {
            image.set(legend.x + c, legend.y + r, viridis(t));
        }
    }
    let label_x = legend.x + BAR_WIDTH + LABEL_GAP;
    let label_ys = [
        legend.y,
        legend.y + legend_h / 2 - glyph_h / 2,
        legend.y + legend_h - glyph_h,
    ];
    for (label, y) in labels.iter().zip(label_ys) {
        font::render(label, label_x, y, FONT_SCALE, |x, y| {
            image.set(x, y, FOREGROUND)
        });
    }

    // The scale bar with end ticks and its length.
    image.fill_rect(scale_bar, FOREGROUND);
    for x in [scale_bar.x, scale_bar.x + bar_px - 1] {
        image.fill_rect(
            PixelRect {
                x: x.saturating_sub(1),
                y: bar_y.saturating_sub(4),
                width: 2,
                height: 12,
            },
            FOREGROUND,
        );
    }
    font::render(
        &scale_label,
        MARGIN + bar_px + 8,
        (bar_y + 2).saturating_sub(glyph_h / 2),
        FONT_SCALE,
        |x, y| image.set(x, y, FOREGROUND),
    );

    Ok(Quicklook {
        image,
        map,
        pixel_m,
        top_left_m,
        value_range,
        legend,
        scale_bar,
        scale_bar_m,
        points,
        points_skipped: skipped,
        filled_pixels: filled.len() as u64,
    })
}
