//! NumPy `.npy` files: format version 1.0, dtype `<f4`, C order, shape `(nx, ny, nz)`, so
//! `numpy.load(path)[i, j, k]` is the field at sample `(i, j, k)`.
//!
//! The header is the dict NumPy itself writes, padded with spaces and ended by `'\n'` so that
//! the data starts at a multiple of 64 bytes, as the format specification asks. Version 2.0
//! (a 4-byte header length) is used only if the header would not fit 65535 bytes, which a
//! three-axis shape never needs.

use std::path::Path;

use super::{BinarySink, FieldError, FieldMeta};

pub(super) const MAGIC: &[u8] = b"\x93NUMPY";
const ALIGN: usize = 64;

/// The header dict for a C-order `<f4` array of `shape`, exactly as NumPy writes it.
pub fn header_dict(shape: [u64; 3]) -> String {
    format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}, {}), }}",
        shape[0], shape[1], shape[2]
    )
}

/// The whole header (magic, version, length and padded dict) for a C-order `<f4` array.
pub fn header(shape: [u64; 3]) -> Vec<u8> {
    header_from_dict(&header_dict(shape))
}

/// The whole header (magic, version, length and padded dict) for the header dict `dict`.
pub fn header_from_dict(dict: &str) -> Vec<u8> {
    // Magic and version, then a 2-byte (v1) or 4-byte (v2) length, then the dict and '\n'.
    let (version, len_bytes) = if 10 + dict.len() + 1 + ALIGN <= 0xffff {
        (1u8, 2)
    } else {
        (2u8, 4)
    };
    let unpadded = MAGIC.len() + 2 + len_bytes + dict.len() + 1;
    let pad = (ALIGN - unpadded % ALIGN) % ALIGN;
    let text_len = dict.len() + pad + 1;
    let mut h = Vec::with_capacity(unpadded + pad);
    h.extend_from_slice(MAGIC);
    h.extend_from_slice(&[version, 0]);
    if version == 1 {
        h.extend_from_slice(&(text_len as u16).to_le_bytes());
    } else {
        h.extend_from_slice(&(text_len as u32).to_le_bytes());
    }
    h.extend_from_slice(dict.as_bytes());
    h.resize(h.len() + pad, b' ');
    h.push(b'\n');
    h
}

/// Opens a `.npy` sink (tiles cut across x are single writes).
pub(super) fn create(path: &Path, meta: &FieldMeta) -> Result<BinarySink, FieldError> {
    let shape = meta.domain.shape();
    BinarySink::create(path, shape, &header(shape), &[], false)
}

/// Reads a three-axis `.npy` array of dtype `<f4` or `<f8` (converted to f32) in C order,
/// returning its shape and values in C order.
///
/// # Errors
/// [`FieldError::Read`] when the file cannot be read, [`FieldError::Malformed`] when it is not
/// a valid `.npy` file, and [`FieldError::Unsupported`] for another dtype, Fortran order or
/// another number of axes.
pub fn read_npy(path: &Path) -> Result<([usize; 3], Vec<f32>), FieldError> {
    let bytes = super::read_all(path)?;
    let bad = |what: &str| FieldError::Malformed {
        path: path.to_path_buf(),
        format: "NumPy .npy",
        what: what.into(),
    };
    let unsupported = |what: String| FieldError::Unsupported {
        path: path.to_path_buf(),
        what,
    };
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(bad("it does not start with the NumPy magic string"));
    }
    let (text_len, text_start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => {
            return Err(unsupported(format!(
                "NumPy format version {v}.{} is not supported",
                bytes[7]
            )))
        }
    };
    let data_start = text_start + text_len;
    let text = bytes
        .get(text_start..data_start)
        .ok_or_else(|| bad("the header is truncated"))?;
    let text = std::str::from_utf8(text).map_err(|_| bad("the header is not text"))?;

    let descr = dict_value(text, "descr").ok_or_else(|| bad("the header has no 'descr'"))?;
    let item = match descr.trim_matches(|c| c == '\'' || c == '"') {
        "<f4" => 4,
        "<f8" => 8,
        other => {
            return Err(unsupported(format!(
                "dtype '{other}' is not supported: save it as little-endian float32 or float64 (numpy: a.astype('<f4'))"
            )))
        }
    };
    match dict_value(text, "fortran_order") {
        Some("False") => {}
        Some("True") => {
            return Err(unsupported(
                "the array is in Fortran order: save it in C order (numpy.ascontiguousarray)".into(),
            ))
        }
        _ => return Err(bad("the header has no valid 'fortran_order'")),
    }
    let shape_text = dict_value(text, "shape").ok_or_else(|| bad("the header has no 'shape'"))?;
    let dims: Vec<usize> = shape_text
        .trim_start_matches('(')
        .trim_end_matches(')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad("the 'shape' is not a tuple of integers"))?;
    let shape: [usize; 3] = dims
        .as_slice()
        .try_into()
        .map_err(|_| unsupported(format!("the array has {} axes: a field has 3 (x, y, z)", dims.len())))?;

    let count = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| bad("the shape is too large"))?;
    let data = &bytes[data_start..];
    if Some(data.len()) != count.checked_mul(item) {
        return Err(bad(&format!(
            "the shape {shape:?} needs {} data bytes but the file holds {}",
            count * item,
            data.len()
        )));
    }
    let values = if item == 4 {
        data.chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    } else {
        data.chunks_exact(8)
            .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32)
            .collect()
    };
    Ok((shape, values))
}

/// The raw text of `key`'s value in a header dict: a quoted string, a tuple or a word.
pub(super) fn dict_value<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    let at = text
        .find(&format!("'{key}'"))
        .or_else(|| text.find(&format!("\"{key}\"")))?;
    let rest = text[at + key.len() + 2..].trim_start().strip_prefix(':')?.trim_start();
    let end = match rest.chars().next()? {
        '(' => rest.find(')')? + 1,
        q @ ('\'' | '"') => rest[1..].find(q)? + 2,
        _ => rest.find([',', '}']).unwrap_or(rest.len()),
    };
    Some(rest[..end].trim())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::tests::{meta, test_field};
    use crate::field::write_field;
    use std::fs;

    #[test]
    fn header_is_numpys_dict_aligned_to_64_bytes() {
        for shape in [[5, 3, 7], [1, 1, 1], [4096, 4096, 4096], [123456789, 1, 22]] {
            let h = header(shape);
            assert_eq!(h.len() % 64, 0, "{shape:?}");
            assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
            assert_eq!(u16::from_le_bytes([h[8], h[9]]) as usize, h.len() - 10);
            assert_eq!(h.last(), Some(&b'\n'));
            let text = std::str::from_utf8(&h[10..]).unwrap();
            assert_eq!(text.trim_end_matches('\n').trim_end_matches(' '), header_dict(shape));
        }
        assert_eq!(
            header_dict([5, 3, 7]),
            "{'descr': '<f4', 'fortran_order': False, 'shape': (5, 3, 7), }"
        );
        let h = header([5, 3, 7]);
        assert_eq!(h.len(), 128, "10 + 64-byte dict does not fit 64 bytes");
    }

    #[test]
    fn file_is_header_then_c_order_f32() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.npy");
        let m = meta([1; 3], [5, 3, 7]);
        let field = test_field([5, 3, 7]);
        write_field(&path, &m, &field).unwrap();
        let bytes = fs::read(&path).unwrap();
        let h = header([5, 3, 7]);
        assert_eq!(&bytes[..h.len()], &h[..]);
        let data: Vec<f32> = bytes[h.len()..]
            .chunks(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(data, field);
    }

    fn npy_with(dict: &str, data: &[u8]) -> Vec<u8> {
        let mut text = dict.to_string();
        while (10 + text.len() + 1) % 64 != 0 {
            text.push(' ');
        }
        text.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(text.len() as u16).to_le_bytes());
        b.extend_from_slice(text.as_bytes());
        b.extend_from_slice(data);
        b
    }

    #[test]
    fn reads_f8_and_refuses_what_it_cannot_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        let f8: Vec<u8> = [1.5f64, -2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        fs::write(
            &path,
            npy_with("{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2, 1), }", &f8),
        )
        .unwrap();
        assert_eq!(read_npy(&path).unwrap(), ([1, 2, 1], vec![1.5, -2.0]));

        let cases = [
            (
                "{'descr': '<i4', 'fortran_order': False, 'shape': (1, 1, 1), }",
                4,
                "dtype '<i4' is not supported",
            ),
            (
                "{'descr': '>f4', 'fortran_order': False, 'shape': (1, 1, 1), }",
                4,
                "dtype '>f4' is not supported",
            ),
            (
                "{'descr': '<f4', 'fortran_order': True, 'shape': (1, 1, 1), }",
                4,
                "Fortran order",
            ),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }",
                16,
                "has 2 axes",
            ),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2, 2), }",
                16,
                "needs 32 data bytes but the file holds 16",
            ),
        ];
        for (dict, n, msg) in cases {
            fs::write(&path, npy_with(dict, &vec![0; n])).unwrap();
            let err = read_npy(&path).unwrap_err().to_string();
            assert!(err.contains(msg) && err.contains("a.npy"), "{dict}: {err}");
        }
        fs::write(&path, b"not numpy at all").unwrap();
        assert!(read_npy(&path).unwrap_err().to_string().contains("magic"));
    }
}
