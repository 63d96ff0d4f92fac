//! A minimal PNG writer (8-bit RGB, zlib "stored" blocks) and line charts for training curves,
//! so the run directory gets pictures without an image dependency.
use std::io::Write;
use std::path::Path;

use super::error::EnvError;

fn crc32(data: &[u8]) -> u32 {
    let mut table = [0u32; 256];
    for (i, t) in table.iter_mut().enumerate() {
        let mut c = i as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
        *t = c;
    }
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        let idx = ((crc ^ b as u32) & 0xFF) as usize;
        crc = table.get(idx).copied().unwrap_or(0) ^ (crc >> 8);
    }
    crc ^ 0xFFFF_FFFF
}

fn adler32(data: &[u8]) -> u32 {
    let (mut a, mut b) = (1u32, 0u32);
    for &x in data {
        a = (a + x as u32) % 65521;
        b = (b + a) % 65521;
    }
    (b << 16) | a
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let mut body = Vec::with_capacity(4 + data.len());
    body.extend_from_slice(kind);
    body.extend_from_slice(data);
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc32(&body).to_be_bytes());
}

/// Encodes an RGB image (`rgb.len() == 3·w·h`) as PNG bytes.
pub fn encode_rgb(width: u32, height: u32, rgb: &[u8]) -> Vec<u8> {
    let stride = width as usize * 3;
    let mut raw = Vec::with_capacity((stride + 1) * height as usize);
    for row in rgb.chunks(stride.max(1)).take(height as usize) {
        raw.push(0);
        raw.extend_from_slice(row);
    }
    let mut z = vec![0x78, 0x01];
    let mut blocks = raw.chunks(65_535).peekable();
    if blocks.peek().is_none() {
        z.extend_from_slice(&[1, 0, 0, 0xFF, 0xFF]);
    }
    while let Some(block) = blocks.next() {
        let last = blocks.peek().is_none();
        z.push(if last { 1 } else { 0 });
        let len = block.len() as u16;
        z.extend_from_slice(&len.to_le_bytes());
        z.extend_from_slice(&(!len).to_le_bytes());
        z.extend_from_slice(block);
    }
    z.extend_from_slice(&adler32(&raw).to_be_bytes());
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// 3×5 pixel glyphs, one row per entry (bit 2 = left pixel): digits, upper-case letters and the
/// punctuation of metric names and numbers. Text is drawn upper-case; other characters as `?`.
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_uppercase() {
        '0' => [0b111, 0b101, 0b101, 0b101, 0b111],
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '5' => [0b111, 0b100, 0b111, 0b001, 0b111],
        '6' => [0b111, 0b100, 0b111, 0b101, 0b111],
        '7' => [0b111, 0b001, 0b001, 0b001, 0b001],
        '8' => [0b111, 0b101, 0b111, 0b101, 0b111],
        '9' => [0b111, 0b101, 0b111, 0b001, 0b111],
        'A' => [0b010, 0b101, 0b111, 0b101, 0b101],
        'B' => [0b110, 0b101, 0b110, 0b101, 0b110],
        'C' => [0b011, 0b100, 0b100, 0b100, 0b011],
        'D' => [0b110, 0b101, 0b101, 0b101, 0b110],
        'E' => [0b111, 0b100, 0b110, 0b100, 0b111],
        'F' => [0b111, 0b100, 0b110, 0b100, 0b100],
        'G' => [0b011, 0b100, 0b101, 0b101, 0b011],
        'H' => [0b101, 0b101, 0b111, 0b101, 0b101],
        'I' => [0b111, 0b010, 0b010, 0b010, 0b111],
        'J' => [0b001, 0b001, 0b001, 0b101, 0b010],
        'K' => [0b101, 0b101, 0b110, 0b101, 0b101],
        'L' => [0b100, 0b100, 0b100, 0b100, 0b111],
        'M' => [0b101, 0b111, 0b111, 0b101, 0b101],
        'N' => [0b110, 0b101, 0b101, 0b101, 0b101],
        'O' => [0b010, 0b101, 0b101, 0b101, 0b010],
        'P' => [0b110, 0b101, 0b110, 0b100, 0b100],
        'Q' => [0b010, 0b101, 0b101, 0b110, 0b011],
        'R' => [0b110, 0b101, 0b110, 0b101, 0b101],
        'S' => [0b011, 0b100, 0b010, 0b001, 0b110],
        'T' => [0b111, 0b010, 0b010, 0b010, 0b010],
        'U' => [0b101, 0b101, 0b101, 0b101, 0b111],
        'V' => [0b101, 0b101, 0b101, 0b101, 0b010],
        'W' => [0b101, 0b101, 0b111, 0b111, 0b101],
        'X' => [0b101, 0b101, 0b010, 0b101, 0b101],
        'Y' => [0b101, 0b101, 0b010, 0b010, 0b010],
        'Z' => [0b111, 0b001, 0b010, 0b100, 0b111],
        '.' => [0b000, 0b000, 0b000, 0b000, 0b010],
        '-' => [0b000, 0b000, 0b111, 0b000, 0b000],
        '+' => [0b000, 0b010, 0b111, 0b010, 0b000],
        '_' => [0b000, 0b000, 0b000, 0b000, 0b111],
        '/' => [0b001, 0b001, 0b010, 0b100, 0b100],
        ':' => [0b000, 0b010, 0b000, 0b010, 0b000],
        ' ' => [0; 5],
        _ => [0b111, 0b001, 0b010, 0b000, 0b010],
    }
}

/// Pixels per glyph pixel.
const TEXT_SCALE: i64 = 2;
/// Horizontal advance of one character in pixels (3 glyph pixels + 1 of space, scaled).
const TEXT_ADVANCE: i64 = 4 * TEXT_SCALE;
/// Height of a line of text in pixels.
const TEXT_HEIGHT: i64 = 5 * TEXT_SCALE;

/// Width in pixels of `text` drawn with [`draw_text`].
fn text_width(text: &str) -> i64 {
    (text.chars().count() as i64 * TEXT_ADVANCE - TEXT_SCALE).max(0)
}

/// Draws `text` with its top-left corner at (x, y).
fn draw_text(put: &mut impl FnMut(i64, i64, [u8; 3]), x: i64, y: i64, text: &str, c: [u8; 3]) {
    for (i, ch) in text.chars().enumerate() {
        let gx = x + i as i64 * TEXT_ADVANCE;
        for (row, bits) in glyph(ch).iter().enumerate() {
            for col in 0..3 {
                if bits & (0b100 >> col) == 0 {
                    continue;
                }
                for dy in 0..TEXT_SCALE {
                    for dx in 0..TEXT_SCALE {
                        put(
                            gx + col * TEXT_SCALE + dx,
                            y + row as i64 * TEXT_SCALE + dy,
                            c,
                        );
                    }
                }
            }
        }
    }
}

/// An axis label of at most 8 characters: plain decimals between 0.01 and 99 999 (up to 3
/// decimals, trailing zeros dropped), scientific notation outside.
pub fn format_tick(v: f64) -> String {
    if !v.is_finite() {
        return "?".into();
    }
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e5).contains(&a) {
        return format!("{v:.1e}").to_ascii_uppercase();
    }
    let decimals = if a >= 100.0 {
        0
    } else if a >= 10.0 {
        1
    } else if a >= 1.0 {
        2
    } else {
        3
    };
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s == "-0" { "0".into() } else { s }
}

/// A line chart of `(x, y)` points: white background, `title` above the plot, the y range
/// (min, middle, max) on the left with light grid lines, the x range below with `x_name`
/// between, a grey frame, the zero line when the range spans 0, and the curve in blue.
pub fn line_chart(
    points: &[(f64, f64)],
    width: u32,
    height: u32,
    title: &str,
    x_name: &str,
) -> Vec<u8> {
    let (w, h) = (width as i64, height as i64);
    let mut img = vec![255u8; (w * h * 3) as usize];
    let mut put = |x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && x < w && y < h {
            let i = ((y * w + x) * 3) as usize;
            if let Some(px) = img.get_mut(i..i + 3) {
                px.copy_from_slice(&c);
            }
        }
    };
    const INK: [u8; 3] = [40, 40, 40];
    const FRAME: [u8; 3] = [160, 160, 160];
    const GRID: [u8; 3] = [232, 232, 232];
    const ZERO: [u8; 3] = [200, 200, 200];
    const CURVE: [u8; 3] = [31, 119, 180];
    // Plot area [left, right) × [top, bottom).
    let (left, right) = (8 + 8 * TEXT_ADVANCE + 4, w - 8);
    let (top, bottom) = (6 + TEXT_HEIGHT + 6, h - 6 - TEXT_HEIGHT - 6);
    draw_text(&mut put, left, 6, title, INK);
    let finite: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let mut range = None;
    if let Some(first) = finite.first() {
        let (mut x0, mut x1, mut y0, mut y1) = (first.0, first.0, first.1, first.1);
        for &(x, y) in &finite {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x1 - x0 < 1e-12 {
            x1 = x0 + 1.0;
        }
        if y1 - y0 < 1e-12 {
            y1 = y0 + 1.0;
            y0 -= 1.0;
        }
        range = Some((x0, x1, y0, y1));
    }
    let px = |x: f64, (x0, x1): (f64, f64)| {
        left + 1 + ((x - x0) / (x1 - x0) * (right - left - 3) as f64).round() as i64
    };
    let py = |y: f64, (y0, y1): (f64, f64)| {
        bottom - 3 - ((y - y0) / (y1 - y0) * (bottom - top - 5) as f64).round() as i64
    };
    if let Some((x0, x1, y0, y1)) = range {
        for (k, v) in [y0, 0.5 * (y0 + y1), y1].into_iter().enumerate() {
            let yy = py(v, (y0, y1));
            if k == 1 {
                for x in left..right {
                    put(x, yy, GRID);
                }
            }
            let label = format_tick(v);
            let ty = (yy - TEXT_HEIGHT / 2).clamp(top, bottom - TEXT_HEIGHT);
            draw_text(&mut put, left - 4 - text_width(&label), ty, &label, INK);
        }
        if y0 < 0.0 && y1 > 0.0 {
            for x in left..right {
                put(x, py(0.0, (y0, y1)), ZERO);
            }
        }
        let ty = bottom + 6;
        draw_text(&mut put, left, ty, &format_tick(x0), INK);
        let hi = format_tick(x1);
        draw_text(&mut put, right - text_width(&hi), ty, &hi, INK);
        draw_text(
            &mut put,
            (left + right - text_width(x_name)) / 2,
            ty,
            x_name,
            INK,
        );
    }
    for x in left..right {
        put(x, top, FRAME);
        put(x, bottom - 1, FRAME);
    }
    for y in top..bottom {
        put(left, y, FRAME);
        put(right - 1, y, FRAME);
    }
    if let Some((x0, x1, y0, y1)) = range {
        let mut prev: Option<(i64, i64)> = None;
        for &(x, y) in &finite {
            let p = (px(x, (x0, x1)), py(y, (y0, y1)));
            if let Some(q) = prev {
                let steps = (p.0 - q.0).abs().max((p.1 - q.1).abs()).max(1);
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let xx = q.0 + ((p.0 - q.0) as f64 * t).round() as i64;
                    let yy = q.1 + ((p.1 - q.1) as f64 * t).round() as i64;
                    put(xx, yy, CURVE);
                    put(xx, yy + 1, CURVE);
                }
            } else {
                put(p.0, p.1, CURVE);
            }
            prev = Some(p);
        }
    }
    img
}

/// Writes a line chart as a PNG file (480 × 240; see [`line_chart`]).
pub fn write_chart(
    path: &Path,
    title: &str,
    x_name: &str,
    points: &[(f64, f64)],
) -> Result<(), EnvError> {
    let (w, h) = (480, 240);
    let bytes = encode_rgb(w, h, &line_chart(points, w, h, title, x_name));
    let io = |e: std::io::Error| EnvError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(&bytes).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_and_adler_match_known_values() {
        // Standard check values of CRC-32 and Adler-32 for "123456789" and "Wikipedia".
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(adler32(b"Wikipedia"), 0x11E6_0398);
    }

    /// Pixel (x, y) of an RGB image is not white.
    fn inked(img: &[u8], w: i64, x: i64, y: i64) -> bool {
        let i = ((y * w + x) * 3) as usize;
        img[i..i + 3] != [255, 255, 255]
    }

    #[test]
    fn text_draws_the_hand_drawn_glyph_scaled() {
        // "1" at scale 2: rows .X. / XX. / .X. / .X. / XXX, each glyph pixel a 2×2 block.
        let want = [".#.", "##.", ".#.", ".#.", "###"];
        let (w, h) = (10i64, 14i64);
        let mut img = vec![255u8; (w * h * 3) as usize];
        let mut put = |x: i64, y: i64, c: [u8; 3]| {
            let i = ((y * w + x) * 3) as usize;
            img[i..i + 3].copy_from_slice(&c);
        };
        draw_text(&mut put, 1, 2, "1", [0, 0, 0]);
        for y in 0..h {
            for x in 0..w {
                let (gx, gy) = ((x - 1).div_euclid(2), (y - 2).div_euclid(2));
                let on = (0..3).contains(&gx)
                    && (0..5).contains(&gy)
                    && want[gy as usize].as_bytes()[gx as usize] == b'#';
                assert_eq!(inked(&img, w, x, y), on, "pixel ({x}, {y})");
            }
        }
        assert_eq!(text_width("1"), 6);
        assert_eq!(text_width("10"), 14);
        // Lower case is drawn as upper case; unknown characters as '?'.
        assert_eq!(glyph('e'), glyph('E'));
        assert_eq!(glyph('é'), glyph('?'));
    }

    #[test]
    fn ticks_are_short_and_exact_where_decimal() {
        assert_eq!(format_tick(0.0), "0");
        assert_eq!(format_tick(-0.0001), "-1.0E-4");
        assert_eq!(format_tick(0.25), "0.25");
        assert_eq!(format_tick(0.1234), "0.123");
        assert_eq!(format_tick(2.5), "2.5");
        assert_eq!(format_tick(-12.34), "-12.3");
        assert_eq!(format_tick(2207.0), "2207");
        assert_eq!(format_tick(18_079_744.0), "1.8E7");
        assert_eq!(format_tick(f64::NAN), "?");
        for v in [1e-9, -3.3e-3, 0.5, 99.99, 12345.6, -99_999.0, 2.0e12] {
            assert!(format_tick(v).len() <= 8, "{v}: {}", format_tick(v));
        }
    }

    #[test]
    fn chart_has_title_labels_and_the_curve_inside_the_frame() {
        let (w, h) = (480i64, 240i64);
        let pts: Vec<(f64, f64)> = (0..=100)
            .map(|i| (i as f64, (i as f64 * 0.1).sin()))
            .collect();
        let img = line_chart(&pts, w as u32, h as u32, "mean_reward", "iteration");
        let (left, right) = (8 + 8 * TEXT_ADVANCE + 4, w - 8);
        let (top, bottom) = (6 + TEXT_HEIGHT + 6, h - 6 - TEXT_HEIGHT - 6);
        let ink_in = |x0: i64, x1: i64, y0: i64, y1: i64| {
            (y0..y1).any(|y| (x0..x1).any(|x| inked(&img, w, x, y)))
        };
        // The title sits above the plot, the y labels left of it, the x labels below it.
        assert!(ink_in(
            left,
            left + text_width("MEAN_REWARD"),
            6,
            6 + TEXT_HEIGHT
        ));
        assert!(!ink_in(left + text_width("MEAN_REWARD") + 1, w, 0, top));
        assert!(ink_in(0, left, top, bottom));
        assert!(ink_in(left, right, bottom + 6, bottom + 6 + TEXT_HEIGHT));
        // Curve pixels only inside the frame.
        let blue = |x: i64, y: i64| {
            let i = ((y * w + x) * 3) as usize;
            img[i..i + 3] == [31, 119, 180]
        };
        let mut curve = 0;
        for y in 0..h {
            for x in 0..w {
                if blue(x, y) {
                    assert!(
                        x > left && x < right - 1 && y > top && y < bottom - 1,
                        "({x}, {y})"
                    );
                    curve += 1;
                }
            }
        }
        assert!(curve > 300, "{curve} curve pixels");
        // An empty series still gives the framed, titled chart.
        let empty = line_chart(&[], w as u32, h as u32, "x", "iteration");
        assert_eq!(empty.len(), (w * h * 3) as usize);
    }
}
