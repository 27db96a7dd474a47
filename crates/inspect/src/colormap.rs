//! Perceptual colormaps for rasters: viridis (matplotlib's, CC0), sampled
//! every 16 of its 256 entries and interpolated linearly between them.

/// Viridis at entries 0, 16, …, 240 and 255 of matplotlib's 256-entry
/// table, RGB in 0–1.
const VIRIDIS: [[f32; 3]; 17] = [
    [0.267004, 0.004874, 0.329415],
    [0.282327, 0.094955, 0.417331],
    [0.278826, 0.175490, 0.483397],
    [0.258965, 0.251537, 0.524736],
    [0.229739, 0.322361, 0.545706],
    [0.199430, 0.387607, 0.554642],
    [0.172719, 0.448791, 0.557885],
    [0.149039, 0.508051, 0.557250],
    [0.127568, 0.566949, 0.550556],
    [0.120638, 0.625828, 0.533488],
    [0.157851, 0.683765, 0.501686],
    [0.246070, 0.738910, 0.452024],
    [0.369214, 0.788888, 0.382914],
    [0.515992, 0.831158, 0.294279],
    [0.678489, 0.863742, 0.189503],
    [0.845561, 0.887322, 0.099702],
    [0.993248, 0.906157, 0.143936],
];

/// Table index (0–255 scale) of each stop.
fn stop_index(i: usize) -> f32 {
    if i == VIRIDIS.len() - 1 {
        255.0
    } else {
        (i * 16) as f32
    }
}

/// The viridis colour of `t` in [0, 1] (clamped; NaN → 0), 8-bit sRGB.
///
/// ```
/// assert_eq!(inspect::colormap::viridis(0.0), [68, 1, 84]);
/// assert_eq!(inspect::colormap::viridis(1.0), [253, 231, 37]);
/// ```
pub fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) } as f32;
    let x = t * 255.0;
    let mut i = 0;
    while i + 2 < VIRIDIS.len() && stop_index(i + 1) <= x {
        i += 1;
    }
    let (x0, x1) = (stop_index(i), stop_index(i + 1));
    let f = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let c = |k: usize| {
        ((a[k] + (b[k] - a[k]) * f) * 255.0)
            .round()
            .clamp(0.0, 255.0) as u8
    };
    [c(0), c(1), c(2)]
}
