//! Points in, values out: the `.npy` files of `cand-gpu eval --at`.
//!
//! A points file is a NumPy array of shape `(n, 3)`, one row of x, y, z (cell units) per
//! point, in C order, dtype little-endian float64 (`<f8`) or float32 (`<f4`, widened exactly).
//! [`PointsFile::open`] reads and checks the header against the file's size before any data
//! is read, so a header that claims more points than the file holds is refused without an
//! allocation; [`PointsFile::read`] then reads no more than the file's size and refuses
//! non-finite coordinates, naming the first row that holds one. An empty array (`(0, 3)`) is
//! valid.
//!
//! [`write_values`] writes a C-order `<f8` array of any shape through
//! [`crate::output::AtomicFile`] (temporary file, then rename).

use std::fs::File;
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::npy::{dict_value, header_from_dict, MAGIC};
use super::FieldError;
use crate::output::AtomicFile;

/// The longest header text read: NumPy's own readers refuse headers past 10,000 bytes by
/// default; a (n, 3) array needs under 128.
pub const MAX_HEADER: usize = 1 << 16;

/// The checked header of a points file, with the file held open for [`PointsFile::read`].
#[derive(Debug)]
pub struct PointsFile {
    path: PathBuf,
    file: File,
    /// Points (rows).
    n: usize,
    /// Bytes per coordinate: 4 or 8.
    item: usize,
    /// Where the data starts.
    data_start: u64,
}

impl PointsFile {
    /// Opens `path` and checks its header: magic, version, dtype `<f8` or `<f4`, C order,
    /// shape `(n, 3)`, and that the file holds exactly the `n · 3` values the shape claims.
    ///
    /// # Errors
    /// [`FieldError::Read`] when the file cannot be read or is not a regular file (a pipe has
    /// no size to check the header against), [`FieldError::Malformed`] for a file that is not
    /// a valid `.npy` (bad magic, truncated header or data), [`FieldError::Unsupported`] for
    /// another dtype, Fortran order or another shape; each names the file and the fix.
    pub fn open(path: &Path) -> Result<PointsFile, FieldError> {
        let read_err = |io| FieldError::Read {
            path: path.to_path_buf(),
            io,
        };
        let bad = |what: String| FieldError::Malformed {
            path: path.to_path_buf(),
            format: "NumPy .npy",
            what,
        };
        let unsupported = |what: String| FieldError::Unsupported {
            path: path.to_path_buf(),
            what,
        };
        let not_regular = || {
            read_err(io::Error::other(
                "it is not a regular file (a pipe or a device has no size to check the header against): save the points to a file first",
            ))
        };
        // Asked of the path before it is opened: opening a FIFO would wait for a writer.
        if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
            return Err(not_regular());
        }
        let mut file = File::open(path).map_err(read_err)?;
        let meta = file.metadata().map_err(read_err)?;
        if !meta.is_file() {
            return Err(not_regular());
        }
        let size = meta.len();
        let mut prefix = [0u8; 12];
        let got = read_up_to(&mut file, &mut prefix).map_err(read_err)?;
        if got < 10 || prefix[..6] != *MAGIC {
            return Err(bad(
                "it does not start with the NumPy magic string (write it with numpy.save)".into(),
            ));
        }
        let (text_len, text_start) = match prefix[6] {
            1 => (u16::from_le_bytes([prefix[8], prefix[9]]) as usize, 10usize),
            2 | 3 if got == 12 => (
                u32::from_le_bytes([prefix[8], prefix[9], prefix[10], prefix[11]]) as usize,
                12,
            ),
            2 | 3 => return Err(bad("the header is truncated".into())),
            v => {
                return Err(unsupported(format!(
                    "NumPy format version {v}.{} is not supported (write it with numpy.save)",
                    prefix[7]
                )))
            }
        };
        if (text_start + text_len) as u64 > size {
            return Err(bad(format!(
                "the header claims {text_len} bytes but the file holds {size} in all: the file is truncated"
            )));
        }
        if text_len > MAX_HEADER {
            return Err(unsupported(format!(
                "its header is {text_len} bytes long; a points array needs under 128 and at most {MAX_HEADER} are read \
                 (write it with numpy.save)"
            )));
        }
        let mut text = vec![0u8; text_len];
        file.seek(SeekFrom::Start(text_start as u64)).map_err(read_err)?;
        file.read_exact(&mut text).map_err(read_err)?;
        let text = std::str::from_utf8(&text).map_err(|_| bad("the header is not text".into()))?;

        let descr = dict_value(text, "descr").ok_or_else(|| bad("the header has no 'descr'".into()))?;
        let item = match descr.trim_matches(|c| c == '\'' || c == '"') {
            "<f8" => 8,
            "<f4" => 4,
            other => {
                return Err(unsupported(format!(
                    "dtype '{other}' is not supported: points are little-endian float64 or float32 \
                     (numpy: numpy.save(path, a.astype('<f8')))"
                )))
            }
        };
        match dict_value(text, "fortran_order") {
            Some("False") => {}
            Some("True") => {
                return Err(unsupported(
                    "the array is in Fortran order: save it in C order (numpy: numpy.save(path, numpy.ascontiguousarray(a)))"
                        .into(),
                ))
            }
            _ => return Err(bad("the header has no valid 'fortran_order'".into())),
        }
        let shape_text = dict_value(text, "shape").ok_or_else(|| bad("the header has no 'shape'".into()))?;
        let dims: Vec<u64> = shape_text
            .trim_start_matches('(')
            .trim_end_matches(')')
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<u64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("the 'shape' is not a tuple of integers".into()))?;
        let n = match dims.as_slice() {
            [n, 3] => *n,
            _ => {
                return Err(unsupported(format!(
                    "the array has shape {shape_text}: points are an (n, 3) array, one row of x, y, z per point \
                     (numpy: a.reshape(-1, 3))"
                )))
            }
        };
        let data_start = (text_start + text_len) as u64;
        let held = size - data_start;
        let need = n.checked_mul(3 * item as u64);
        if need != Some(held) {
            let need = need.map_or_else(|| "more than 2^64".to_string(), |b| b.to_string());
            return Err(bad(format!(
                "the shape ({n}, 3) needs {need} data bytes but the file holds {held}: the file is truncated or its header is wrong"
            )));
        }
        let n = usize::try_from(n).map_err(|_| bad(format!("{n} points do not fit this machine's address space")))?;
        Ok(PointsFile {
            path: path.to_path_buf(),
            file,
            n,
            item,
            data_start,
        })
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the file holds no points.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The dtype: `"<f8"` or `"<f4"`.
    pub fn dtype(&self) -> &'static str {
        if self.item == 8 {
            "<f8"
        } else {
            "<f4"
        }
    }

    /// Bytes of the whole file.
    pub fn file_bytes(&self) -> u64 {
        self.data_start + (self.n * 3 * self.item) as u64
    }

    /// Reads the points, widened to f64.
    ///
    /// # Errors
    /// [`FieldError::Read`] when reading fails or the file changed size since it was opened,
    /// [`FieldError::Unsupported`] naming the first row with a coordinate that is NaN or ±∞.
    pub fn read(mut self) -> Result<Vec<[f64; 3]>, FieldError> {
        let path = self.path.clone();
        let read_err = |io| FieldError::Read { path: path.clone(), io };
        let mut points = Vec::new();
        points
            .try_reserve_exact(self.n)
            .map_err(|_| read_err(io::Error::other(format!("no memory for {} points", self.n))))?;
        self.file.seek(SeekFrom::Start(self.data_start)).map_err(read_err)?;
        let row = 3 * self.item;
        let mut buf = vec![0u8; row * 8192];
        let mut left = self.n;
        while left > 0 {
            let rows = left.min(8192);
            let chunk = &mut buf[..rows * row];
            self.file.read_exact(chunk).map_err(|e| {
                read_err(io::Error::new(
                    e.kind(),
                    format!("{e} (the file is shorter than when it was opened: wait until whatever writes it is done)"),
                ))
            })?;
            for r in chunk.chunks_exact(row) {
                let v = |a: usize| {
                    if self.item == 8 {
                        f64::from_le_bytes(r[8 * a..8 * a + 8].try_into().expect("8 bytes"))
                    } else {
                        f32::from_le_bytes(r[4 * a..4 * a + 4].try_into().expect("4 bytes")) as f64
                    }
                };
                points.push([v(0), v(1), v(2)]);
            }
            left -= rows;
        }
        if let Some((i, p)) = points
            .iter()
            .enumerate()
            .find(|(_, p)| p.iter().any(|c| !c.is_finite()))
        {
            return Err(FieldError::Unsupported {
                path: self.path.clone(),
                what: format!(
                    "row {i} holds a coordinate that is not a finite number ({}, {}, {}): every point needs finite \
                     x, y, z (numpy: a = a[numpy.isfinite(a).all(axis=1)])",
                    p[0], p[1], p[2]
                ),
            });
        }
        Ok(points)
    }
}

/// Reads into `buf` until it is full or the file ends; returns the bytes read.
fn read_up_to(file: &mut File, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match file.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// The header dict of a C-order `<f8` array of `shape`, as NumPy writes it (`(5,)` for one
/// axis).
pub fn f8_dict(shape: &[u64]) -> String {
    let dims = match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")),
    };
    format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {dims}, }}")
}

/// Writes `values` as a C-order `<f8` `.npy` array of `shape` (temporary file, then rename).
///
/// # Errors
/// [`FieldError::FieldLength`] when `values` does not hold the shape's count,
/// [`FieldError::Output`] when the file cannot be created, written or renamed.
pub fn write_values(path: &Path, shape: &[u64], values: &[f64]) -> Result<(), FieldError> {
    let count = shape.iter().try_fold(1u64, |n, &d| n.checked_mul(d));
    if count != Some(values.len() as u64) {
        return Err(FieldError::FieldLength {
            path: path.to_path_buf(),
            got: values.len() as u64,
            expected: count.unwrap_or(u64::MAX),
        });
    }
    let mut file = AtomicFile::create(path)?;
    let header = header_from_dict(&f8_dict(shape));
    let w = file.writer();
    let mut result = w.write_all(&header);
    let mut bytes = Vec::with_capacity(8 * 8192);
    for chunk in values.chunks(8192) {
        if result.is_err() {
            break;
        }
        bytes.clear();
        bytes.extend(chunk.iter().flat_map(|v| v.to_le_bytes()));
        result = w.write_all(&bytes);
    }
    result.map_err(|io| file.write_error(io))?;
    file.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    fn npy(dict: &str, data: &[u8]) -> Vec<u8> {
        let mut b = header_from_dict(dict);
        b.extend_from_slice(data);
        b
    }

    fn f8(v: &[f64]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn reads_f8_and_f4_rows() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.npy");
        fs::write(&path, npy(&f8_dict(&[2, 3]), &f8(&[0.1, 0.2, 0.3, -1.0, 2.5, 1e-300]))).unwrap();
        let p = PointsFile::open(&path).unwrap();
        assert_eq!((p.len(), p.dtype()), (2, "<f8"));
        assert_eq!(p.read().unwrap(), vec![[0.1, 0.2, 0.3], [-1.0, 2.5, 1e-300]]);
        let f4: Vec<u8> = [0.5f32, 0.25, -3.0].iter().flat_map(|x| x.to_le_bytes()).collect();
        fs::write(
            &path,
            npy("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 3), }", &f4),
        )
        .unwrap();
        assert_eq!(
            PointsFile::open(&path).unwrap().read().unwrap(),
            vec![[0.5, 0.25, -3.0]]
        );
        fs::write(&path, npy(&f8_dict(&[0, 3]), &[])).unwrap();
        let p = PointsFile::open(&path).unwrap();
        assert!(p.is_empty());
        assert!(p.read().unwrap().is_empty());
    }

    #[test]
    fn refuses_what_is_not_an_n_by_3_float_array() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.npy");
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (
                npy("{'descr': '<i8', 'fortran_order': False, 'shape': (1, 3), }", &[0; 24]),
                "dtype '<i8'",
            ),
            (
                npy("{'descr': '>f8', 'fortran_order': False, 'shape': (1, 3), }", &[0; 24]),
                "dtype '>f8'",
            ),
            (
                npy("{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }", &[0; 48]),
                "Fortran order",
            ),
            (npy(&f8_dict(&[3, 2]), &[0; 48]), "(n, 3)"),
            (npy(&f8_dict(&[6]), &[0; 48]), "(n, 3)"),
            (npy(&f8_dict(&[1, 1, 3]), &[0; 24]), "(n, 3)"),
            (npy(&f8_dict(&[2, 3]), &[0; 40]), "truncated"),
            (
                npy(&f8_dict(&[1_000_000_000_000, 3]), &[0; 24]),
                "needs 24000000000000 data bytes",
            ),
            (npy(&f8_dict(&[u64::MAX / 2, 3]), &[0; 24]), "more than 2^64"),
            (npy(&f8_dict(&[1, 3]), &[0; 32]), "holds 32"),
            (b"\x93NUMPY\x01\x00\xff\x7f{'descr'".to_vec(), "truncated"),
            (b"\x93NUMPY\x02\x00\xff\xff\xff\x7f".to_vec(), "truncated"),
            (b"not numpy".to_vec(), "magic"),
            (Vec::new(), "magic"),
        ];
        for (bytes, needle) in cases {
            fs::write(&path, &bytes).unwrap();
            let err = PointsFile::open(&path).unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains("p.npy"), "{needle}: {err}");
        }
        fs::write(
            &path,
            npy(
                &f8_dict(&[3, 3]),
                &f8(&[0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 0.0, f64::NAN, 0.0]),
            ),
        )
        .unwrap();
        let err = PointsFile::open(&path).unwrap().read().unwrap_err().to_string();
        assert!(
            err.contains("row 2") && err.contains("NaN") && err.contains("isfinite"),
            "{err}"
        );
    }

    #[test]
    fn values_are_numpys_f8_layout() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.npy");
        write_values(&path, &[2, 2], &[1.0, 2.0, 3.0, 4.5]).unwrap();
        let bytes = fs::read(&path).unwrap();
        let h = header_from_dict("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2), }");
        assert_eq!(&bytes[..h.len()], &h[..]);
        assert_eq!(h.len() % 64, 0);
        assert_eq!(&bytes[h.len()..], &f8(&[1.0, 2.0, 3.0, 4.5])[..]);
        assert_eq!(
            f8_dict(&[5]),
            "{'descr': '<f8', 'fortran_order': False, 'shape': (5,), }"
        );
        assert_eq!(
            f8_dict(&[0]),
            "{'descr': '<f8', 'fortran_order': False, 'shape': (0,), }"
        );
        assert!(write_values(&path, &[3], &[1.0]).is_err());
    }
}
