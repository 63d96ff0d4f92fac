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

/// A line chart of `(x, y)` points: white background, grey frame and zero line, blue curve.
pub fn line_chart(points: &[(f64, f64)], width: u32, height: u32) -> Vec<u8> {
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
    let m = 8i64;
    for x in m..w - m {
        put(x, m, [160; 3]);
        put(x, h - m - 1, [160; 3]);
    }
    for y in m..h - m {
        put(m, y, [160; 3]);
        put(w - m - 1, y, [160; 3]);
    }
    let finite: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    if let (Some(first), Some(_)) = (finite.first(), finite.last()) {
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
        let px = |x: f64| m + 1 + ((x - x0) / (x1 - x0) * (w - 2 * m - 3) as f64).round() as i64;
        let py =
            |y: f64| h - m - 2 - ((y - y0) / (y1 - y0) * (h - 2 * m - 3) as f64).round() as i64;
        if y0 < 0.0 && y1 > 0.0 {
            for x in m..w - m {
                put(x, py(0.0), [210; 3]);
            }
        }
        let mut prev: Option<(i64, i64)> = None;
        for &(x, y) in &finite {
            let p = (px(x), py(y));
            if let Some(q) = prev {
                let steps = (p.0 - q.0).abs().max((p.1 - q.1).abs()).max(1);
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let xx = q.0 + ((p.0 - q.0) as f64 * t).round() as i64;
                    let yy = q.1 + ((p.1 - q.1) as f64 * t).round() as i64;
                    put(xx, yy, [31, 119, 180]);
                    put(xx, yy + 1, [31, 119, 180]);
                }
            } else {
                put(p.0, p.1, [31, 119, 180]);
            }
            prev = Some(p);
        }
    }
    img
}

/// Writes a line chart as a PNG file.
pub fn write_chart(path: &Path, points: &[(f64, f64)]) -> Result<(), EnvError> {
    let (w, h) = (480, 240);
    let bytes = encode_rgb(w, h, &line_chart(points, w, h));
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
}
