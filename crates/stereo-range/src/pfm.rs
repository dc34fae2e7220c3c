//! Portable float maps, as Middlebury ships ground-truth disparities: a text header
//! `Pf\n<width> <height>\n<scale>\n`, then 32-bit floats row by row **from the bottom row
//! up**, little-endian when the scale is negative. Middlebury marks pixels without ground
//! truth as +∞; here that is NaN in memory. Pure byte conversions: the caller reads and
//! writes the files.

use thiserror::Error;

/// Why bytes are not a greyscale PFM.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PfmError {
    #[error("not a greyscale PFM (it must start with \"Pf\")")]
    Magic,
    #[error("header: {0}")]
    Header(&'static str),
    #[error("{found} bytes of floats for a {width}×{height} map, expected {}", width * height * 4)]
    Truncated {
        found: usize,
        width: usize,
        height: usize,
    },
    #[error("{len} values for a {width}×{height} map")]
    ValueCount {
        len: usize,
        width: usize,
        height: usize,
    },
}

/// A float map, row-major, top row first (as everywhere else in the crate).
#[derive(Debug, Clone, PartialEq)]
pub struct FloatMap {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
}

/// The little-endian PFM of `values` (`width` × `height`, top row first); values that are
/// not finite are written as +∞ (Middlebury's "no ground truth").
pub fn encode(width: usize, height: usize, values: &[f32]) -> Result<Vec<u8>, PfmError> {
    if values.len() != width * height || width == 0 || height == 0 {
        return Err(PfmError::ValueCount {
            len: values.len(),
            width,
            height,
        });
    }
    let mut out = format!("Pf\n{width} {height}\n-1.0\n").into_bytes();
    out.reserve(values.len() * 4);
    for row in values.chunks_exact(width).rev() {
        for &v in row {
            let v = if v.is_finite() { v } else { f32::INFINITY };
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}

/// The map in a PFM (either byte order); infinities and NaNs become NaN.
pub fn decode(bytes: &[u8]) -> Result<FloatMap, PfmError> {
    let mut rest = bytes.strip_prefix(b"Pf").ok_or(PfmError::Magic)?;
    let mut token = |what: &'static str| -> Result<&str, PfmError> {
        let start = rest
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .ok_or(PfmError::Header(what))?;
        let len = rest[start..]
            .iter()
            .position(|b| b.is_ascii_whitespace())
            .ok_or(PfmError::Header(what))?;
        let text =
            std::str::from_utf8(&rest[start..start + len]).map_err(|_| PfmError::Header(what))?;
        // Exactly one whitespace byte ends the header's last token.
        rest = &rest[start + len + 1..];
        Ok(text)
    };
    let size = |t: &str| t.parse::<usize>().ok().filter(|&n| n > 0 && n < 1 << 20);
    let width = size(token("width")?).ok_or(PfmError::Header("width must be 1 … 2^20"))?;
    let height = size(token("height")?).ok_or(PfmError::Header("height must be 1 … 2^20"))?;
    let scale: f32 = token("scale")?
        .parse()
        .ok()
        .filter(|s: &f32| s.is_finite() && *s != 0.0)
        .ok_or(PfmError::Header("scale must be a non-zero number"))?;
    let floats = rest;
    if floats.len() < width * height * 4 {
        return Err(PfmError::Truncated {
            found: floats.len(),
            width,
            height,
        });
    }
    let read = |b: &[u8]| {
        let b = [b[0], b[1], b[2], b[3]];
        let v = if scale < 0.0 {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        };
        if v.is_finite() {
            v
        } else {
            f32::NAN
        }
    };
    let mut values = Vec::with_capacity(width * height);
    for row in floats[..width * height * 4].chunks_exact(width * 4).rev() {
        values.extend(row.chunks_exact(4).map(read));
    }
    Ok(FloatMap {
        width,
        height,
        values,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bottom_row_comes_first_little_endian_with_infinity_for_none() {
        let bytes = encode(2, 2, &[1.0, 2.0, 3.0, f32::NAN]).unwrap();
        let header = b"Pf\n2 2\n-1.0\n";
        assert_eq!(&bytes[..header.len()], header);
        let floats: Vec<f32> = bytes[header.len()..]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(floats[..3], [3.0, f32::INFINITY, 1.0]);
        let back = decode(&bytes).unwrap();
        assert_eq!((back.width, back.height), (2, 2));
        assert_eq!(back.values[..3], [1.0, 2.0, 3.0]);
        assert!(back.values[3].is_nan());
    }

    #[test]
    fn big_endian_and_bad_headers() {
        let mut bytes = b"Pf\n1 2\n1.0\n".to_vec();
        bytes.extend_from_slice(&5.0f32.to_be_bytes());
        bytes.extend_from_slice(&6.0f32.to_be_bytes());
        assert_eq!(decode(&bytes).unwrap().values, [6.0, 5.0]);
        assert_eq!(decode(b"PF\n1 1\n-1\n0000"), Err(PfmError::Magic));
        assert!(matches!(
            decode(b"Pf\n0 1\n-1\n0000"),
            Err(PfmError::Header(_))
        ));
        assert!(matches!(
            decode(b"Pf\n1 1\n0\n0000"),
            Err(PfmError::Header(_))
        ));
        assert!(matches!(
            decode(b"Pf\n2 1\n-1\n0000"),
            Err(PfmError::Truncated { .. })
        ));
        assert!(matches!(decode(b"Pf\n2"), Err(PfmError::Header(_))));
        assert!(encode(2, 2, &[0.0; 3]).is_err());
    }
}
