//! Gaussian cube `.cube` files, in the layout VESTA, VMD and ASE (`ase.io.read(path)`,
//! `ase.io.cube.read_cube_data`) read; ASE's reader was checked to give back the grid, the
//! cell and every value.
//!
//! Layout:
//! 1. the comment ([`FieldMeta::comment`], on one line);
//! 2. `OUTER LOOP: X, MIDDLE LOOP: Y, INNER LOOP: Z`, which ASE reads as the axis order;
//! 3. `natoms ox oy oz`: one atom, origin `0 0 0`;
//! 4. three lines `n vx vy vz`: samples along the axis and the voxel vector in Bohr
//!    (`cell / res / 0.529177210903` Å per Bohr); a positive `n` means Bohr, the unit VESTA
//!    reads correctly;
//! 5. the atom, `0 0.0 0.0 0.0 0.0`: a ghost (atomic number 0, the dummy element `X` of
//!    ASE's and VMD's element tables) at the origin. The file holds no atoms of its own, but some readers refuse a cube
//!    with zero atoms, so a single ghost is the common way to write a pure volumetric field;
//! 6. the values in C order (x slowest, z fastest), each `%13.5E` (six significant digits),
//!    six to a line, with a new line started at the end of every z-row.
//!
//! Every finite f32 formats to exactly 13 characters (its decimal exponent has two digits),
//! so each value's byte offset is fixed: tiles may arrive in any order and are written in
//! place like the binary formats. NaN and infinities are written as C's `%13.5E` writes them,
//! `NAN`, `INF` and `-INF` right-aligned; ASE and [`read_cube`] read them back, other readers
//! may not.

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use super::{check_tile, for_each_run, FieldError, FieldMeta, FieldSink};
use crate::grid::Tile;
use crate::output::AtomicFile;

/// Ångström per Bohr (CODATA 2018), the length unit of cube files.
pub const BOHR_ANGSTROM: f64 = 0.529177210903;

/// Characters per value.
const WIDTH: u64 = 13;
/// Values per line.
const PER_LINE: u64 = 6;

/// A cube file read back by [`read_cube`].
#[derive(Clone, Debug, PartialEq)]
pub struct CubeField {
    /// The first comment line.
    pub comment: String,
    /// Origin of sample (0, 0, 0), in Bohr.
    pub origin: [f64; 3],
    /// The step between neighbouring samples along each axis, in Bohr.
    pub voxel: [[f64; 3]; 3],
    /// Samples along each axis.
    pub shape: [usize; 3],
    /// Values in C order (`[i, j, k]` at `(i * ny + j) * nz + k`).
    pub values: Vec<f32>,
}

/// The header, through the atom line, for `meta`.
pub fn header(meta: &FieldMeta) -> String {
    let comment: String = meta
        .comment
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    let comment = if comment.trim().is_empty() {
        "cand-gpu field"
    } else {
        comment.trim()
    };
    let shape = meta.domain.shape();
    // ` {:11.6}` prints like Gaussian's `%12.6f` yet keeps a separating space for any size.
    let mut h = format!(
        "{comment}\nOUTER LOOP: X, MIDDLE LOOP: Y, INNER LOOP: Z\n{:5} {:11.6} {:11.6} {:11.6}\n",
        1, 0.0, 0.0, 0.0
    );
    for a in 0..3 {
        let mut v = [0.0; 3];
        v[a] = meta.cell[a] / meta.domain.res[a] as f64 / BOHR_ANGSTROM;
        h += &format!("{:5} {:11.6} {:11.6} {:11.6}\n", shape[a], v[0], v[1], v[2]);
    }
    h += &format!("{:5} {:11.6} {:11.6} {:11.6} {:11.6}\n", 0, 0.0, 0.0, 0.0, 0.0);
    h
}

/// Writes `v` as C's `%13.5E` would into `out[..13]`.
pub fn format_value(v: f32, out: &mut [u8]) {
    let out = &mut out[..WIDTH as usize];
    let a = (v as f64).abs();
    let decimal = if !v.is_finite() {
        None
    } else if a == 0.0 {
        Some((0, 0))
    } else {
        six_digits(a)
    };
    match decimal {
        Some((digits, exponent)) => put_fields(out, v.is_sign_negative(), digits, exponent),
        None => format_exact(v, out),
    }
}

/// The lowest power of ten in [`POW10`].
const POW10_MIN: i32 = -34;

/// `10^p` for `p` in -34..=51 (every scale an f32 needs), each literal correctly rounded.
#[rustfmt::skip]
const POW10: [f64; 86] = [
    1e-34, 1e-33, 1e-32, 1e-31, 1e-30, 1e-29, 1e-28, 1e-27, 1e-26, 1e-25,
    1e-24, 1e-23, 1e-22, 1e-21, 1e-20, 1e-19, 1e-18, 1e-17, 1e-16, 1e-15,
    1e-14, 1e-13, 1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5,
    1e-4, 1e-3, 1e-2, 1e-1, 1e0, 1e1, 1e2, 1e3, 1e4, 1e5,
    1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22, 1e23, 1e24, 1e25,
    1e26, 1e27, 1e28, 1e29, 1e30, 1e31, 1e32, 1e33, 1e34, 1e35,
    1e36, 1e37, 1e38, 1e39, 1e40, 1e41, 1e42, 1e43, 1e44, 1e45,
    1e46, 1e47, 1e48, 1e49, 1e50, 1e51,
];

/// `a` (a positive f32) rounded to six significant digits, as `(digits, exponent)` with
/// `digits` in 100000..=999999, computed in f64. The scaled value is within 1e-9 of exact,
/// so rounding is decided correctly unless it lies near a tie; there `None` sends the value
/// to the exact formatter, which also settles exact ties as C does.
fn six_digits(a: f64) -> Option<(u32, i32)> {
    let scaled = |e: i32| POW10.get((5 - e - POW10_MIN) as usize).map(|p| a * p);
    let binary_exponent = ((a.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    // floor(binary_exponent · log10 2): floor(log10 a) or one less.
    let mut e = (binary_exponent * 78913) >> 18;
    let mut y = scaled(e)?;
    if y >= 1e6 {
        e += 1;
        y = scaled(e)?;
    }
    if !(1e5..1e6).contains(&y) {
        return None;
    }
    // Truncation is floor here, and much cheaper than f64::floor without SSE4.1.
    let whole = y as u32;
    let fraction = y - whole as f64;
    if (fraction - 0.5).abs() < 1e-6 {
        return None;
    }
    let n = whole + (fraction > 0.5) as u32;
    Some(if n == 1_000_000 { (100_000, e + 1) } else { (n, e) })
}

/// Lays out ` -d.dddddE+xx` right-aligned.
fn put_fields(out: &mut [u8], negative: bool, digits: u32, exponent: i32) {
    out[0] = b' ';
    out[1] = if negative { b'-' } else { b' ' };
    out[2] = b'0' + (digits / 100_000) as u8;
    out[3] = b'.';
    let mut rest = digits % 100_000;
    for at in (4..9).rev() {
        out[at] = b'0' + (rest % 10) as u8;
        rest /= 10;
    }
    out[9] = b'E';
    out[10] = if exponent < 0 { b'-' } else { b'+' };
    // An f32's decimal exponent lies in -45..=38: two digits.
    let e = exponent.unsigned_abs();
    out[11] = b'0' + (e / 10 % 10) as u8;
    out[12] = b'0' + (e % 10) as u8;
}

/// The exact (and slow) path: Rust's correctly rounded formatting, reshaped to C's layout.
fn format_exact(v: f32, out: &mut [u8]) {
    out.fill(b' ');
    if !v.is_finite() {
        let text: &[u8] = if v.is_nan() {
            b"NAN"
        } else if v > 0.0 {
            b"INF"
        } else {
            b"-INF"
        };
        out[WIDTH as usize - text.len()..].copy_from_slice(text);
        return;
    }
    // Rust writes `-1.23456E-1`; C pads the exponent to two digits and signs it.
    let mut tmp = [0u8; 24];
    let len = {
        let mut cursor = &mut tmp[..];
        let _ = write!(cursor, "{v:.5E}");
        24 - cursor.len()
    };
    let text = &tmp[..len];
    let e = text.iter().position(|&c| c == b'E').unwrap_or(len);
    let (mantissa, exponent) = (&text[..e], text.get(e + 1..).unwrap_or(&[]));
    let (negative, digits) = match exponent.split_first() {
        Some((b'-', d)) => (true, d),
        _ => (false, exponent),
    };
    out[12] = digits.last().copied().unwrap_or(b'0');
    out[11] = if digits.len() >= 2 {
        digits[digits.len() - 2]
    } else {
        b'0'
    };
    out[10] = if negative { b'-' } else { b'+' };
    out[9] = b'E';
    out[9 - mantissa.len()..9].copy_from_slice(mantissa);
}

/// Bytes of a z-row of `nz` values.
fn row_len(nz: u64) -> u64 {
    nz * WIDTH + nz.div_ceil(PER_LINE)
}

/// Bytes before value `k` of a row (for `k == nz`, the whole row).
fn row_offset(k: u64, nz: u64) -> u64 {
    if k == nz {
        row_len(nz)
    } else {
        k * WIDTH + k / PER_LINE
    }
}

/// Formats `values`, the first at column `k0` of a row of `nz`, filling `out` exactly.
fn format_values(out: &mut [u8], values: &[f32], k0: u64, nz: u64) {
    let mut at = 0;
    let mut k = k0;
    for &v in values {
        format_value(v, &mut out[at..]);
        at += WIDTH as usize;
        if k % PER_LINE == PER_LINE - 1 || k == nz - 1 {
            out[at] = b'\n';
            at += 1;
        }
        k = if k == nz - 1 { 0 } else { k + 1 };
    }
    debug_assert_eq!(at, out.len());
}

/// Formats a run of values starting at column `k0` into `buf`: whole rows in parallel.
fn format_run(buf: &mut Vec<u8>, values: &[f32], k0: u64, nz: u64) {
    let len = values.len() as u64;
    buf.clear();
    if k0 == 0 && len % nz == 0 {
        let rows = len / nz;
        buf.resize((rows * row_len(nz)) as usize, 0);
        // Enough rows per task to outweigh scheduling.
        let per_task = (4096 / nz).max(1) as usize;
        buf.par_chunks_mut(per_task * row_len(nz) as usize)
            .zip(values.par_chunks(per_task * nz as usize))
            .for_each(|(out, v)| format_values(out, v, 0, nz));
    } else {
        buf.resize((row_offset(k0 + len, nz) - row_offset(k0, nz)) as usize, 0);
        format_values(buf, values, k0, nz);
    }
}

/// A cube sink (tiles cut across x are single writes).
pub struct CubeSink {
    file: AtomicFile,
    shape: [u64; 3],
    data_start: u64,
    written: u64,
    buf: Vec<u8>,
}

/// Opens a `.cube` sink.
pub(super) fn create(path: &Path, meta: &FieldMeta) -> Result<CubeSink, FieldError> {
    super::check_cell(path, meta)?;
    let shape = meta.domain.shape();
    let header = header(meta);
    let file = AtomicFile::create(path)?;
    file.write_at(0, header.as_bytes())?;
    // Not sized up front: the file grows with the tiles, so an interrupted run leaves no
    // full-size sparse file.
    let data_start = header.len() as u64;
    Ok(CubeSink {
        file,
        shape,
        data_start,
        written: 0,
        buf: Vec::new(),
    })
}

impl FieldSink for CubeSink {
    fn slab_axis(&self) -> usize {
        0
    }

    fn write_tile(&mut self, tile: &Tile, values: &[f32]) -> Result<(), FieldError> {
        check_tile(self.file.path(), self.shape, tile, values.len())?;
        let CubeSink {
            file,
            shape,
            data_start,
            buf,
            ..
        } = self;
        let nz = shape[2];
        for_each_run(*shape, tile.start, tile.size, |at, from, len| {
            let k0 = at % nz;
            format_run(buf, &values[from..from + len], k0, nz);
            file.write_at(*data_start + (at / nz) * row_len(nz) + row_offset(k0, nz), buf)
        })?;
        self.written += tile.len();
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), FieldError> {
        let expected = self.shape.iter().product();
        if self.written != expected {
            return Err(FieldError::Incomplete {
                path: self.file.path().to_path_buf(),
                written: self.written,
                expected,
            });
        }
        Ok(self.file.commit()?)
    }
}

/// Reads a single-valued cube file: Bohr or Ångström (negative counts) voxels, any number of
/// atoms (skipped), values in the standard order (x slowest, z fastest).
///
/// # Errors
/// [`FieldError::Read`] when the file cannot be read, [`FieldError::Malformed`] when it is not
/// a valid cube file, and [`FieldError::Unsupported`] for several values per point.
pub fn read_cube(path: &Path) -> Result<CubeField, FieldError> {
    let bytes = super::read_all(path)?;
    let bad = |what: &str| FieldError::Malformed {
        path: path.to_path_buf(),
        format: "Gaussian cube",
        what: what.into(),
    };
    let text = std::str::from_utf8(&bytes).map_err(|_| bad("it is not text"))?;
    let mut rest = text;
    let mut line = || next_line(&mut rest);
    let comment = line().ok_or_else(|| bad("it is empty"))?.to_string();
    line().ok_or_else(|| bad("it has no second comment line"))?;

    let counts = line().ok_or_else(|| bad("it has no atom count line"))?;
    let fields: Vec<&str> = counts.split_whitespace().collect();
    let natoms: i64 = fields
        .first()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad("the atom count is not an integer"))?;
    let origin = floats3(&fields, 1).ok_or_else(|| bad("the origin is not three numbers"))?;
    if fields.get(4).is_some_and(|&n| n != "1") {
        return Err(FieldError::Unsupported {
            path: path.to_path_buf(),
            what: format!(
                "it holds {} values per point; only single-valued cube files are read",
                fields[4]
            ),
        });
    }

    let mut shape = [0usize; 3];
    let mut voxel = [[0.0; 3]; 3];
    for a in 0..3 {
        let l = line().ok_or_else(|| bad("it has fewer than three axis lines"))?;
        let f: Vec<&str> = l.split_whitespace().collect();
        let n: i64 = f
            .first()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| bad("an axis line does not start with a count"))?;
        let v = floats3(&f, 1).ok_or_else(|| bad("an axis line does not give a vector"))?;
        // A negative count means the vector is in Ångström.
        let unit = if n < 0 { 1.0 / BOHR_ANGSTROM } else { 1.0 };
        shape[a] = n.unsigned_abs() as usize;
        voxel[a] = v.map(|x| x * unit);
    }
    for _ in 0..natoms.unsigned_abs() {
        line().ok_or_else(|| bad("it has fewer atom lines than its atom count"))?;
    }
    if natoms < 0 {
        // Orbital cubes list their orbitals after the atoms: `m id1 .. idm`.
        let ids = line().ok_or_else(|| bad("it has no orbital line"))?;
        if ids.split_whitespace().next() != Some("1") {
            return Err(FieldError::Unsupported {
                path: path.to_path_buf(),
                what: "it holds several orbitals; only single-valued cube files are read".into(),
            });
        }
    }

    let n = shape
        .iter()
        .try_fold(1usize, |p, &x| p.checked_mul(x))
        .ok_or_else(|| bad("its grid has more points than can be counted"))?;
    // The header's count is a claim; each value takes two bytes of text at least.
    let mut values = Vec::with_capacity(n.min(rest.len() / 2 + 1));
    for word in rest.split_ascii_whitespace() {
        values.push(
            word.parse::<f32>()
                .map_err(|_| bad(&format!("`{word}` is not a number")))?,
        );
    }
    if values.len() != n {
        return Err(bad(&format!(
            "its {}×{}×{} grid needs {n} values but it holds {}",
            shape[0],
            shape[1],
            shape[2],
            values.len()
        )));
    }
    Ok(CubeField {
        comment,
        origin,
        voxel,
        shape,
        values,
    })
}

/// The most bytes [`read_cube_shape`] reads of a file's start.
const HEAD_BYTES: u64 = 64 << 10;

/// The grid a cube file's header claims, from its first six lines only (the start of the file,
/// at most 64 KiB): cheap, for a plan made before the file is read whole. `None` where the
/// file cannot be opened or does not start with six whole lines of a cube header. A claim, not
/// a fact: [`read_cube`] checks it against the values the file holds.
pub fn read_cube_shape(path: &Path) -> Option<[usize; 3]> {
    use std::io::Read;
    let mut head = Vec::new();
    std::fs::File::open(path)
        .ok()?
        .take(HEAD_BYTES)
        .read_to_end(&mut head)
        .ok()?;
    cube_shape(&String::from_utf8_lossy(&head))
}

/// The grid of a cube header's axis lines (lines 4 to 6: a count first, negative for Ångström),
/// when `text` holds them whole (each ended by a new line).
pub fn cube_shape(text: &str) -> Option<[usize; 3]> {
    let lines: Vec<&str> = text.splitn(7, '\n').collect();
    if lines.len() < 7 {
        return None;
    }
    let mut shape = [0usize; 3];
    for (a, n) in shape.iter_mut().enumerate() {
        let count: i64 = lines[3 + a].split_whitespace().next()?.parse().ok()?;
        *n = usize::try_from(count.unsigned_abs()).ok()?;
    }
    Some(shape)
}

/// Takes the next line off `rest`.
fn next_line<'a>(rest: &mut &'a str) -> Option<&'a str> {
    if rest.is_empty() {
        return None;
    }
    let (line, after) = rest.split_once('\n').unwrap_or((rest, ""));
    *rest = after;
    Some(line.trim_end_matches('\r'))
}

fn floats3(fields: &[&str], from: usize) -> Option<[f64; 3]> {
    let mut v = [0.0; 3];
    for (n, x) in v.iter_mut().enumerate() {
        *x = fields.get(from + n)?.parse().ok()?;
    }
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::tests::{meta, test_field};
    use crate::field::write_field;
    use std::fs;

    fn fmt(v: f32) -> String {
        let mut b = [0u8; 13];
        format_value(v, &mut b);
        String::from_utf8(b.to_vec()).unwrap()
    }

    #[test]
    fn header_shapes_come_from_the_axis_lines() {
        let head = "c\nOUTER\n1 0 0 0\n4 0.1 0 0\n-5 0 0.1 0\n6 0 0 0.1\n0 0.0 0.0 0.0 0.0\n";
        assert_eq!(cube_shape(head), Some([4, 5, 6]));
        assert_eq!(
            cube_shape("c\nc\n1 0 0 0\n4 0.1 0 0\n5 0 0.1 0\n6 0 0 0.1\n"),
            Some([4, 5, 6])
        );
        // A last axis line cut short could read as a smaller count: none.
        assert_eq!(cube_shape("c\nc\n1 0 0 0\n4 0.1 0 0\n5 0 0.1 0\n600"), None);
        assert_eq!(cube_shape("c\nc\n1 0 0 0\nfour 0.1 0 0\n5 0 0.1 0\n6 0 0 0.1\n"), None);
        assert_eq!(cube_shape(""), None);
    }

    #[test]
    fn values_format_like_c_13_5e() {
        for (v, s) in [
            (0.0, "  0.00000E+00"),
            (1.0, "  1.00000E+00"),
            (-1.5, " -1.50000E+00"),
            (0.1, "  1.00000E-01"),
            (123456.7, "  1.23457E+05"),
            (-0.000123456, " -1.23456E-04"),
            (f32::MAX, "  3.40282E+38"),
            (f32::MIN_POSITIVE, "  1.17549E-38"),
            (1e-45, "  1.40130E-45"),
            (-0.0, " -0.00000E+00"),
            (f32::NAN, "          NAN"),
            (f32::INFINITY, "          INF"),
            (f32::NEG_INFINITY, "         -INF"),
        ] {
            assert_eq!(fmt(v), s, "{v}");
        }
    }

    #[test]
    fn fast_formatting_matches_the_exact_path() {
        let (mut fast, mut exact) = ([0u8; 13], [0u8; 13]);
        let mut check = |v: f32| {
            format_value(v, &mut fast);
            format_exact(v, &mut exact);
            assert_eq!(fast, exact, "{v:e} ({:#x})", v.to_bits());
        };
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..300_000 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            check(f32::from_bits((seed >> 32) as u32));
        }
        // Powers of ten, exact ties and their neighbours, where rounding is hardest.
        for e in -45..=38 {
            for m in [1.0f32, 9.999995, 9.999994, 9.999996, 1.000005, 5.0, 2.5] {
                let v: f32 = format!("{m}e{e}").parse().unwrap();
                for bits in v.to_bits().saturating_sub(2)..=v.to_bits() + 2 {
                    check(f32::from_bits(bits));
                    check(-f32::from_bits(bits));
                }
            }
        }
        for v in [
            10000.25f32,
            0.5,
            1.5,
            2.5e-5,
            999999.5,
            99999.95,
            1e-45,
            3e-45,
            f32::MAX,
            f32::MIN_POSITIVE,
        ] {
            check(v);
            check(-v);
        }
    }

    #[test]
    fn header_follows_gaussian_layout() {
        let mut m = meta([2, 1, 1], [5, 3, 7]); // cell [1.5, 2.0, 0.7] Å
        m.comment = "phi of gyroid\nsecond line".into();
        let want = concat!(
            "phi of gyroid second line\n",
            "OUTER LOOP: X, MIDDLE LOOP: Y, INNER LOOP: Z\n",
            "    1    0.000000    0.000000    0.000000\n",
            "   10    0.566918    0.000000    0.000000\n",
            "    3    0.000000    1.259817    0.000000\n",
            "    7    0.000000    0.000000    0.188973\n",
            "    0    0.000000    0.000000    0.000000    0.000000\n",
        );
        assert_eq!(header(&m), want);
    }

    #[test]
    fn rows_break_every_six_values_and_at_each_row_end() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.cube");
        for (nz, per_row) in [
            (7, vec![6, 1]),
            (6, vec![6]),
            (12, vec![6, 6]),
            (1, vec![1]),
            (13, vec![6, 6, 1]),
        ] {
            let m = meta([1; 3], [2, 2, nz]);
            let field = test_field(m.domain.shape());
            write_field(&path, &m, &field).unwrap();
            let text = fs::read_to_string(&path).unwrap();
            assert!(text.ends_with('\n'));
            let lines: Vec<&str> = text.lines().skip(7).collect();
            let counts: Vec<usize> = lines.iter().map(|l| l.len() / 13).collect();
            assert_eq!(counts, per_row.repeat(4), "nz {nz}");
            assert!(lines.iter().all(|l| l.len() % 13 == 0));
            let first: Vec<String> = field[..per_row[0]].iter().map(|&v| fmt(v)).collect();
            assert_eq!(lines[0], first.concat());
        }
    }

    #[test]
    fn reads_back_shape_voxels_and_comment() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.cube");
        let m = meta([2, 1, 1], [5, 3, 7]);
        write_field(&path, &m, &test_field(m.domain.shape())).unwrap();
        let c = read_cube(&path).unwrap();
        assert_eq!(c.comment, "test field");
        assert_eq!(c.shape, [10, 3, 7]);
        assert_eq!(c.origin, [0.0; 3]);
        let want = [1.5 / 5.0, 2.0 / 3.0, 0.7 / 7.0];
        for (a, length) in want.iter().enumerate() {
            for b in 0..3 {
                let w = if a == b { length / BOHR_ANGSTROM } else { 0.0 };
                assert!((c.voxel[a][b] - w).abs() < 1e-6, "{a}{b}");
            }
        }
    }

    #[test]
    fn non_finite_values_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.cube");
        write_field(
            &path,
            &meta([1; 3], [1, 1, 3]),
            &[f32::NAN, f32::INFINITY, f32::NEG_INFINITY],
        )
        .unwrap();
        let v = read_cube(&path).unwrap().values;
        assert!(v[0].is_nan() && v[1] == f32::INFINITY && v[2] == f32::NEG_INFINITY);
    }

    #[test]
    fn reads_angstrom_voxels_and_refuses_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.cube");
        let body = "c\nc\n    2    0.0 0.0 0.0\n   -1  1.0 0.0 0.0\n    1 0.0 1.0 0.0\n    2 0.0 0.0 1.0\n    8 0.0 0.0 0.0 0.0\n    1 0.0 1.0 1.0 1.0\n 1.0 2.0\n";
        fs::write(&path, body).unwrap();
        let c = read_cube(&path).unwrap();
        assert_eq!((c.shape, c.values), ([1, 1, 2], vec![1.0, 2.0]));
        assert!((c.voxel[0][0] - 1.0 / BOHR_ANGSTROM).abs() < 1e-12);
        fs::write(&path, body.replace(" 1.0 2.0\n", " 1.0\n")).unwrap();
        let err = read_cube(&path).unwrap_err().to_string();
        assert!(
            err.contains("needs 2 values but it holds 1") && err.contains("a.cube"),
            "{err}"
        );
        fs::write(&path, body.replace("0.0 0.0 0.0\n   -1", "0.0 0.0 0.0 3\n   -1")).unwrap();
        assert!(read_cube(&path).unwrap_err().to_string().contains("3 values per point"));
        fs::write(&path, "just a comment\n").unwrap();
        assert!(matches!(read_cube(&path), Err(FieldError::Malformed { .. })));
    }
}
