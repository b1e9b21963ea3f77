//! VTK XML ImageData `.vti` files, as ParaView and VTK read them.
//!
//! Version 1.0 with `header_type="UInt64"`, `byte_order="LittleEndian"`, `WholeExtent
//! 0 nx-1 0 ny-1 0 nz-1`, `Origin 0 0 0`, `Spacing = cell / res` per axis, and one point array
//! `phi` of Float32 in raw appended binary: after `<AppendedData encoding="raw">` and `_` come a
//! UInt64 byte count and the values. VTK orders points x fastest, so point `(i, j, k)` is value
//! `i + nx * (j + ny * k)`; tiles are transposed to that order before writing, and tiles cut
//! across z are single writes.

use std::path::Path;

use super::{BinarySink, FieldError, FieldMeta};

/// The XML up to and including the `_` that starts the appended data, followed by the UInt64
/// byte count of the values.
pub fn header(shape: [u64; 3], spacing: [f64; 3]) -> Vec<u8> {
    let [nx, ny, nz] = shape;
    let extent = format!("0 {} 0 {} 0 {}", nx - 1, ny - 1, nz - 1);
    let [sx, sy, sz] = spacing;
    let mut h = format!(
        concat!(
            "<?xml version=\"1.0\"?>\n",
            "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
            "  <ImageData WholeExtent=\"{e}\" Origin=\"0 0 0\" Spacing=\"{sx} {sy} {sz}\">\n",
            "    <Piece Extent=\"{e}\">\n",
            "      <PointData Scalars=\"phi\">\n",
            "        <DataArray type=\"Float32\" Name=\"phi\" NumberOfComponents=\"1\" format=\"appended\" offset=\"0\"/>\n",
            "      </PointData>\n",
            "      <CellData>\n",
            "      </CellData>\n",
            "    </Piece>\n",
            "  </ImageData>\n",
            "  <AppendedData encoding=\"raw\">\n",
            "   _",
        ),
        e = extent,
        sx = sx,
        sy = sy,
        sz = sz,
    )
    .into_bytes();
    h.extend_from_slice(&(nx * ny * nz * 4).to_le_bytes());
    h
}

/// What follows the values.
pub const TRAILER: &[u8] = b"\n  </AppendedData>\n</VTKFile>\n";

/// Opens a `.vti` sink (tiles cut across z are single writes).
pub(super) fn create(path: &Path, meta: &FieldMeta) -> Result<BinarySink, FieldError> {
    super::check_cell(path, meta)?;
    let shape = meta.domain.shape();
    let spacing = [0, 1, 2].map(|a| meta.cell[a] / meta.domain.res[a] as f64);
    BinarySink::create(path, shape, &header(shape, spacing), TRAILER, true)
}

/// Reads the first point array (the one named `phi` if there is one) of a `.vti` file in raw
/// appended binary, Float32 or Float64 (converted to f32), returning the number of points
/// along x, y and z, the spacing, and the values in C order (`[i, j, k]` at
/// `(i * ny + j) * nz + k`).
///
/// # Errors
/// [`FieldError::Read`] when the file cannot be read, [`FieldError::Malformed`] when it is not
/// valid ImageData, and [`FieldError::Unsupported`] for compressed, base64, ASCII, big-endian or
/// multi-component data.
// Callers destructure the (shape, spacing, values) triple at once; a named type would add
// nothing.
#[allow(clippy::type_complexity)]
pub fn read_vti(path: &Path) -> Result<([usize; 3], [f64; 3], Vec<f32>), FieldError> {
    let bytes = super::read_all(path)?;
    let bad = |what: &str| FieldError::Malformed {
        path: path.to_path_buf(),
        format: "VTK ImageData .vti",
        what: what.into(),
    };
    let unsupported = |what: &str| {
        FieldError::Unsupported {
        path: path.to_path_buf(),
        what: format!("{what}: only uncompressed raw appended data is read (save it from ParaView with Data Mode Appended, Encode Appended Data off, no compression)"),
    }
    };
    let appended = find(&bytes, b"<AppendedData").ok_or_else(|| bad("it has no <AppendedData> section"))?;
    let xml = std::str::from_utf8(&bytes[..appended]).map_err(|_| bad("the XML is not UTF-8"))?;

    let file_tag = tag(xml, "VTKFile").ok_or_else(|| bad("it has no <VTKFile> element"))?;
    if attr(file_tag, "type") != Some("ImageData") {
        return Err(bad("it is not ImageData"));
    }
    if attr(file_tag, "byte_order") != Some("LittleEndian") {
        return Err(unsupported("the data is big-endian"));
    }
    if attr(file_tag, "compressor").is_some() {
        return Err(unsupported("the data is compressed"));
    }
    let count_bytes = match attr(file_tag, "header_type").unwrap_or("UInt32") {
        "UInt64" => 8,
        "UInt32" => 4,
        other => return Err(bad(&format!("header_type {other} is not UInt32 or UInt64"))),
    };

    let image = tag(xml, "ImageData").ok_or_else(|| bad("it has no <ImageData> element"))?;
    let extent = numbers::<i64>(attr(image, "WholeExtent").ok_or_else(|| bad("it has no WholeExtent"))?)
        .filter(|e| e.len() == 6 && (0..3).all(|a| e[2 * a + 1] >= e[2 * a]))
        .ok_or_else(|| bad("its WholeExtent is not six integers lo hi lo hi lo hi"))?;
    let shape: [usize; 3] = [0, 1, 2].map(|a| (extent[2 * a + 1] - extent[2 * a] + 1) as usize);
    let spacing = match attr(image, "Spacing") {
        None => [1.0; 3],
        Some(s) => numbers::<f64>(s)
            .and_then(|v| <[f64; 3]>::try_from(v).ok())
            .ok_or_else(|| bad("its Spacing is not three numbers"))?,
    };

    let point_data = xml.find("<PointData").ok_or_else(|| bad("it has no <PointData>"))?;
    let point_data = &xml[point_data
        ..xml[point_data..]
            .find("</PointData>")
            .map_or(xml.len(), |e| point_data + e)];
    let arrays = tags(point_data, "DataArray");
    let array = arrays
        .iter()
        .find(|t| attr(t, "Name") == Some("phi"))
        .or(arrays.first())
        .ok_or_else(|| bad("its <PointData> holds no <DataArray>"))?;
    if attr(array, "format") != Some("appended") {
        return Err(unsupported("the point array is not in appended format"));
    }
    if attr(array, "NumberOfComponents").unwrap_or("1") != "1" {
        return Err(unsupported("the point array has several components"));
    }
    let item = match attr(array, "type") {
        Some("Float32") => 4,
        Some("Float64") => 8,
        other => {
            return Err(unsupported(&format!(
                "the point array's type {} is not Float32 or Float64",
                other.unwrap_or("(none)")
            )))
        }
    };
    let offset: usize = attr(array, "offset")
        .and_then(|o| o.trim().parse().ok())
        .ok_or_else(|| bad("the point array has no offset"))?;

    let section = &bytes[appended..];
    let open_end = find(section, b">").ok_or_else(|| bad("the <AppendedData> tag is not closed"))?;
    if !std::str::from_utf8(&section[..open_end]).is_ok_and(|t| attr(t, "encoding") == Some("raw")) {
        return Err(unsupported("the appended data is not raw (base64?)"));
    }
    let underscore = find(&section[open_end..], b"_").ok_or_else(|| bad("the appended data has no leading '_'"))?;
    let base = appended + open_end + underscore + 1;
    let count_at = base + offset;
    let count = bytes
        .get(count_at..count_at + count_bytes)
        .map(|b| b.iter().rev().fold(0u64, |n, &x| (n << 8) | x as u64))
        .ok_or_else(|| bad("the appended data is truncated"))?;
    let (n, need) = shape
        .iter()
        .try_fold(1usize, |p, &x| p.checked_mul(x))
        .and_then(|n| Some((n, n.checked_mul(item)?)))
        .ok_or_else(|| bad("its extent has more points than can be counted"))?;
    if count != need as u64 {
        return Err(bad(&format!(
            "the point array holds {count} bytes, not {need} for {n} points"
        )));
    }
    let start = count_at + count_bytes;
    let data = start
        .checked_add(need)
        .and_then(|end| bytes.get(start..end))
        .ok_or_else(|| bad("the appended data is truncated"))?;
    let x_fastest: Vec<f32> = if item == 4 {
        data.chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    } else {
        data.chunks_exact(8)
            .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32)
            .collect()
    };
    let [nx, ny, nz] = shape;
    let mut values = Vec::with_capacity(n);
    for i in 0..nx {
        for j in 0..ny {
            values.extend((0..nz).map(|k| x_fastest[i + nx * (j + ny * k)]));
        }
    }
    Ok((shape, spacing, values))
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Every start tag `<name ...>` in `xml`, without the angle brackets.
fn tags<'a>(xml: &'a str, name: &str) -> Vec<&'a str> {
    let open = format!("<{name}");
    xml.match_indices(&open)
        .filter_map(|(at, _)| {
            let rest = &xml[at + open.len()..];
            let next = rest.chars().next()?;
            (next.is_whitespace() || next == '>' || next == '/').then(|| &rest[..rest.find('>').unwrap_or(rest.len())])
        })
        .collect()
}

fn tag<'a>(xml: &'a str, name: &str) -> Option<&'a str> {
    tags(xml, name).into_iter().next()
}

/// The value of attribute `name` in a start tag's text.
fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!("{name}=");
    let mut from = 0;
    while let Some(at) = tag[from..].find(&key).map(|a| a + from) {
        from = at + key.len();
        // `type=` must not match inside `header_type=`.
        if at == 0 || !tag[..at].ends_with(|c: char| c.is_whitespace()) {
            continue;
        }
        let rest = &tag[from..];
        let quote = rest.chars().next().filter(|&q| q == '"' || q == '\'')?;
        return rest[1..].find(quote).map(|end| &rest[1..end + 1]);
    }
    None
}

fn numbers<T: std::str::FromStr>(s: &str) -> Option<Vec<T>> {
    s.split_whitespace().map(|w| w.parse().ok()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::tests::{meta, test_field};
    use crate::field::write_field;
    use std::fs;

    #[test]
    fn header_states_the_contract() {
        let h = header([5, 3, 7], [0.3, 0.4, 0.1]);
        let (xml, count) = h.split_at(h.len() - 8);
        let xml = std::str::from_utf8(xml).unwrap();
        for part in [
            r#"<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt64">"#,
            r#"<ImageData WholeExtent="0 4 0 2 0 6" Origin="0 0 0" Spacing="0.3 0.4 0.1">"#,
            r#"<Piece Extent="0 4 0 2 0 6">"#,
            r#"<DataArray type="Float32" Name="phi" NumberOfComponents="1" format="appended" offset="0"/>"#,
        ] {
            assert!(xml.contains(part), "{part}");
        }
        assert!(xml.ends_with("<AppendedData encoding=\"raw\">\n   _"));
        assert_eq!(u64::from_le_bytes(count.try_into().unwrap()), 5 * 3 * 7 * 4);
    }

    #[test]
    fn values_are_x_fastest_and_spacing_is_cell_over_res() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.vti");
        let m = meta([2, 1, 3], [2, 5, 3]); // cell [1.5, 2.0, 0.7]
        let shape = m.domain.shape();
        let field = test_field(shape);
        write_field(&path, &m, &field).unwrap();
        let bytes = fs::read(&path).unwrap();
        let h = header(shape, [0.75, 0.4, 0.7 / 3.0]);
        assert_eq!(&bytes[..h.len()], &h[..]);
        assert!(bytes.ends_with(TRAILER));
        let data = &bytes[h.len()..bytes.len() - TRAILER.len()];
        let [nx, ny, nz] = shape;
        for (n, b) in data.chunks(4).enumerate() {
            let n = n as u64;
            let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
            assert_eq!(
                f32::from_le_bytes(b.try_into().unwrap()),
                field[((i * ny + j) * nz + k) as usize]
            );
        }
        let (s, spacing, v) = read_vti(&path).unwrap();
        assert_eq!(s, [4, 5, 9]);
        assert_eq!(spacing, [0.75, 0.4, 0.7 / 3.0]);
        assert_eq!(v, field);
    }

    #[test]
    fn attributes_are_matched_whole() {
        let t = r#"VTKFile type="ImageData" header_type="UInt64""#;
        assert_eq!(attr(t, "type"), Some("ImageData"));
        assert_eq!(attr(t, "header_type"), Some("UInt64"));
        assert_eq!(attr(r#"X header_type="UInt64""#, "type"), None);
    }

    #[test]
    fn refuses_what_it_cannot_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.vti");
        write_field(&path, &meta([1; 3], [2, 2, 2]), &[0.0; 8]).unwrap();
        let good = fs::read(&path).unwrap();
        let swap = |from: &str, to: &str| {
            let s = String::from_utf8_lossy(&good[..good.len() - 32 - 8 - TRAILER.len()]).replace(from, to);
            let mut b = s.into_bytes();
            b.extend_from_slice(&good[good.len() - 32 - 8 - TRAILER.len()..]);
            b
        };
        for (from, to, msg) in [
            ("LittleEndian", "BigEndian", "big-endian"),
            (
                "header_type=",
                "compressor=\"vtkZLibDataCompressor\" header_type=",
                "compressed",
            ),
            ("encoding=\"raw\"", "encoding=\"base64\"", "not raw"),
            ("Float32", "Int32", "Int32 is not Float32"),
            ("ImageData", "PolyData", "not ImageData"),
        ] {
            fs::write(&path, swap(from, to)).unwrap();
            let err = read_vti(&path).unwrap_err().to_string();
            assert!(err.contains(msg) && err.contains("f.vti"), "{from}: {err}");
        }
        fs::write(&path, &good[..good.len() - 40]).unwrap();
        assert!(read_vti(&path).unwrap_err().to_string().contains("truncated"));
    }
}
