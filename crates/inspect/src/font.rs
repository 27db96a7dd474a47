//! A tiny 5 × 7 bitmap font for raster labels: digits, `.`, `-`, `m` and
//! space, drawn at an integer scale.

/// Glyph width and height in font pixels.
pub const GLYPH_SIZE: (u32, u32) = (5, 7);
/// Font pixels between glyphs.
pub const GLYPH_SPACING: u32 = 1;

/// The rows of a glyph, top first; bit 4 is the leftmost pixel.
pub fn glyph(c: char) -> Option<[u8; 7]> {
    Some(match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        'm' => [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11],
        ' ' => [0; 7],
        _ => return None,
    })
}

/// Width of `text` in image pixels at `scale` (characters without a glyph
/// take a glyph's width too, drawn blank).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 {
        0
    } else {
        (n * (GLYPH_SIZE.0 + GLYPH_SPACING) - GLYPH_SPACING) * scale
    }
}

/// Calls `set(x, y)` for every lit image pixel of `text` drawn with its top
/// left corner at (`x0`, `y0`) and `scale` image pixels per font pixel.
///
/// ```
/// let mut lit = 0;
/// inspect::font::render("1", 0, 0, 1, |_, _| lit += 1);
/// assert_eq!(lit, 10); // the flag (1 + 2), the stem (4) and the foot (3) of a 5 × 7 "1"
/// ```
pub fn render(text: &str, x0: u32, y0: u32, scale: u32, mut set: impl FnMut(u32, u32)) {
    let mut x = x0;
    for c in text.chars() {
        if let Some(rows) = glyph(c) {
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..GLYPH_SIZE.0 {
                    if bits & (0x10 >> col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                set(x + col * scale + dx, y0 + r as u32 * scale + dy);
                            }
                        }
                    }
                }
            }
        }
        x += (GLYPH_SIZE.0 + GLYPH_SPACING) * scale;
    }
}
