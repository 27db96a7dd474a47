//! Line and marker charts as PNG rasters: error against range, measured
//! against predicted. Tick labels are numbers only (the tiny font has
//! digits); titles and legends belong in the document that shows the chart.

use crate::font;
use crate::quicklook::{PixelRect, RgbImage};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesStyle {
    /// Straight segments between consecutive points.
    Line,
    /// A filled square at each point.
    Markers,
}

/// One data series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// (x, y) in data units.
    pub points: Vec<[f64; 2]>,
    /// RGB colour.
    pub colour: [u8; 3],
    /// Line or markers.
    pub style: SeriesStyle,
}

/// A chart: series on linear axes that start at zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The series, drawn in order.
    pub series: Vec<Series>,
}

/// A drawn chart and where its plot area is.
#[derive(Debug, Clone, PartialEq)]
pub struct ChartImage {
    /// The image.
    pub image: RgbImage,
    /// The plot area (inside the axes).
    pub plot: PixelRect,
    /// Data x at the plot's left and right edges.
    pub x_range: [f64; 2],
    /// Data y at the plot's bottom and top edges.
    pub y_range: [f64; 2],
}

impl ChartImage {
    /// The pixel of a data point (clipped to the plot area's bounds).
    pub fn pixel_of(&self, x: f64, y: f64) -> (u32, u32) {
        let p = self.plot;
        let fx = (x - self.x_range[0]) / (self.x_range[1] - self.x_range[0]);
        let fy = (y - self.y_range[0]) / (self.y_range[1] - self.y_range[0]);
        let px = f64::from(p.x) + fx.clamp(0.0, 1.0) * f64::from(p.width - 1);
        let py = f64::from(p.y + p.height - 1) - fy.clamp(0.0, 1.0) * f64::from(p.height - 1);
        (px.round() as u32, py.round() as u32)
    }
}

/// A "nice" tick step (1, 2 or 5 × 10ⁿ) giving about `ticks` intervals over `span`.
fn nice_step(span: f64, ticks: f64) -> f64 {
    let raw = (span / ticks).max(f64::MIN_POSITIVE);
    let magnitude = 10f64.powf(raw.log10().floor());
    let f = raw / magnitude;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

/// Formats a tick value with as many decimals as its step needs.
fn tick_label(value: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{value:.decimals$}")
}

/// Draws `chart`: white background, grey grid, black axes, numbered ticks.
///
/// ```
/// use inspect::chart::{Chart, Series, SeriesStyle, render_chart};
/// let chart = Chart {
///     width: 400,
///     height: 300,
///     series: vec![Series {
///         points: vec![[0.0, 0.0], [10.0, 5.0]],
///         colour: [200, 0, 0],
///         style: SeriesStyle::Line,
///     }],
/// };
/// let drawn = render_chart(&chart);
/// let (x, y) = drawn.pixel_of(10.0, 5.0);
/// assert_eq!(drawn.image.get(x, y), Some([200, 0, 0]));
/// ```
pub fn render_chart(chart: &Chart) -> ChartImage {
    let (w, h) = (chart.width.max(120), chart.height.max(90));
    let mut image = RgbImage::new(w, h, [255, 255, 255]);
    let all = chart.series.iter().flat_map(|s| s.points.iter());
    let (mut x_max, mut y_max) = (0.0f64, 0.0f64);
    for p in all {
        if p[0].is_finite() && p[1].is_finite() {
            x_max = x_max.max(p[0]);
            y_max = y_max.max(p[1]);
        }
    }
    let x_step = nice_step(if x_max > 0.0 { x_max } else { 1.0 }, 6.0);
    let y_step = nice_step(if y_max > 0.0 { y_max } else { 1.0 }, 5.0);
    let x_top = (x_max / x_step).ceil().max(1.0) * x_step;
    let y_top = (y_max / y_step).ceil().max(1.0) * y_step;
    let scale = 2;
    let label_h = font::GLYPH_SIZE.1 * scale;
    let widest = (0..=((y_top / y_step).round() as i64))
        .map(|k| font::text_width(&tick_label(k as f64 * y_step, y_step), scale))
        .max()
        .unwrap_or(0);
    let left = widest + 16;
    let bottom = label_h + 16;
    let plot = PixelRect {
        x: left,
        y: 10,
        width: w.saturating_sub(left + 20).max(10),
        height: h.saturating_sub(bottom + 10).max(10),
    };
    let drawn = ChartImage {
        image: RgbImage::new(1, 1, [0; 3]),
        plot,
        x_range: [0.0, x_top],
        y_range: [0.0, y_top],
    };
    // Grid and tick labels.
    let grey = [225, 225, 225];
    let black = [0, 0, 0];
    let mut k = 0.0;
    while k * x_step <= x_top + 1e-9 * x_top {
        let (px, _) = drawn.pixel_of(k * x_step, 0.0);
        image.fill_rect(
            PixelRect {
                x: px,
                y: plot.y,
                width: 1,
                height: plot.height,
            },
            grey,
        );
        let label = tick_label(k * x_step, x_step);
        let lw = font::text_width(&label, scale);
        font::render(
            &label,
            px.saturating_sub(lw / 2),
            plot.y + plot.height + 6,
            scale,
            |x, y| image.set(x, y, black),
        );
        k += 1.0;
    }
    let mut k = 0.0;
    while k * y_step <= y_top + 1e-9 * y_top {
        let (_, py) = drawn.pixel_of(0.0, k * y_step);
        image.fill_rect(
            PixelRect {
                x: plot.x,
                y: py,
                width: plot.width,
                height: 1,
            },
            grey,
        );
        let label = tick_label(k * y_step, y_step);
        let lw = font::text_width(&label, scale);
        font::render(
            &label,
            plot.x.saturating_sub(lw + 6),
            py.saturating_sub(label_h / 2),
            scale,
            |x, y| image.set(x, y, black),
        );
        k += 1.0;
    }
    // Axes.
    image.fill_rect(
        PixelRect {
            x: plot.x,
            y: plot.y,
            width: 2,
            height: plot.height,
        },
        black,
    );
    image.fill_rect(
        PixelRect {
            x: plot.x,
            y: plot.y + plot.height - 1,
            width: plot.width,
            height: 2,
        },
        black,
    );
    for s in &chart.series {
        let pixels: Vec<(u32, u32)> = s
            .points
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|p| drawn.pixel_of(p[0], p[1]))
            .collect();
        match s.style {
            SeriesStyle::Markers => {
                for &(x, y) in &pixels {
                    image.fill_rect(
                        PixelRect {
                            x: x.saturating_sub(3),
                            y: y.saturating_sub(3),
                            width: 7,
                            height: 7,
                        },
                        s.colour,
                    );
                }
            }
            SeriesStyle::Line => {
                for pair in pixels.windows(2) {
                    draw_segment(&mut image, pair[0], pair[1], s.colour);
                }
                if let [only] = pixels[..] {
                    image.set(only.0, only.1, s.colour);
                }
            }
        }
    }
    ChartImage { image, ..drawn }
}

/// A 2-pixel-wide straight segment.
fn draw_segment(image: &mut RgbImage, a: (u32, u32), b: (u32, u32), colour: [u8; 3]) {
    let (dx, dy) = (
        f64::from(b.0) - f64::from(a.0),
        f64::from(b.1) - f64::from(a.1),
    );
    let steps = dx.abs().max(dy.abs()).max(1.0) as u32;
    for i in 0..=steps {
        let t = f64::from(i) / f64::from(steps);
        let x = (f64::from(a.0) + t * dx).round() as u32;
        let y = (f64::from(a.1) + t * dy).round() as u32;
        image.set(x, y, colour);
        image.set(x + 1, y, colour);
        image.set(x, y + 1, colour);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_are_one_two_five() {
        assert_eq!(nice_step(10.0, 5.0), 2.0);
        assert_eq!(nice_step(0.7, 6.0), 0.2);
        assert_eq!(nice_step(42.0, 6.0), 10.0);
        assert_eq!(tick_label(0.4, 0.2), "0.4");
        assert_eq!(tick_label(20.0, 10.0), "20");
    }

    #[test]
    fn markers_land_on_their_data_points_and_axes_start_at_zero() {
        let chart = Chart {
            width: 500,
            height: 300,
            series: vec![Series {
                points: vec![[5.0, 1.0], [40.0, 9.0]],
                colour: [0, 0, 255],
                style: SeriesStyle::Markers,
            }],
        };
        let c = render_chart(&chart);
        assert_eq!(c.x_range, [0.0, 40.0]);
        assert_eq!(c.y_range, [0.0, 10.0]);
        for (x, y) in [(5.0, 1.0), (40.0, 9.0)] {
            let (px, py) = c.pixel_of(x, y);
            assert_eq!(c.image.get(px, py), Some([0, 0, 255]));
        }
        // The origin is the plot's bottom-left corner.
        assert_eq!(
            c.pixel_of(0.0, 0.0),
            (c.plot.x, c.plot.y + c.plot.height - 1)
        );
    }
}
