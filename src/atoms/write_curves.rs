//! Curves (polylines) as OBJ lines and as glTF 2.0 line primitives (GLB).

use super::curves::Polyline;
use crate::output::AtomicFile;
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// Why curves could not be written.
#[derive(Debug, thiserror::Error)]
pub enum CurveWriteError {
    #[error("cannot tell the curve format of `{path}`: use .obj (lines) or .glb (glTF lines)")]
    /// The file name names no curve format.
    UnknownFormat {
        /// The path given.
        path: String,
    },
    #[error("writing `{path}`: {source}")]
    /// Writing the file failed.
    Io {
        /// The file written.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The output file could not be created or committed.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

/// Checks that `path`'s extension names a curve format (`.obj` or `.glb`), so a run can
/// refuse a bad name before any work.
///
/// # Errors
/// [`CurveWriteError::UnknownFormat`], listing the known extensions.
pub fn check_curve_path(path: &Path) -> Result<(), CurveWriteError> {
    curve_format(path).map(|_| ())
}

/// `true` for GLB, `false` for OBJ.
fn curve_format(path: &Path) -> Result<bool, CurveWriteError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("obj") => Ok(false),
        Some("glb") => Ok(true),
        _ => Err(CurveWriteError::UnknownFormat {
            path: path.display().to_string(),
        }),
    }
}

/// Writes `lines` (cell units) scaled by `cell` to `path`: `.obj` or `.glb` from the name.
///
/// # Errors
/// [`CurveWriteError`] for an unknown extension or an unwritable path; no partial file is left.
pub fn write_curves(path: &Path, lines: &[Polyline], cell: [f64; 3]) -> Result<(), CurveWriteError> {
    let bytes = match curve_format(path)? {
        false => obj(lines, cell),
        true => glb(lines, cell),
    };
    let mut file = AtomicFile::create(path)?;
    file.file().write_all(&bytes).map_err(|source| CurveWriteError::Io {
        path: path.display().to_string(),
        source,
    })?;
    file.commit()?;
    Ok(())
}

fn scaled(p: [f64; 3], cell: [f64; 3]) -> [f64; 3] {
    [p[0] * cell[0], p[1] * cell[1], p[2] * cell[2]]
}

/// OBJ: the points as `v`, each polyline as one `l` element.
pub fn obj(lines: &[Polyline], cell: [f64; 3]) -> Vec<u8> {
    let mut out = Vec::new();
    let _ = writeln!(out, "# cand-gpu loci by modulation: {} curves", lines.len());
    for p in lines.iter().flatten() {
        let q = scaled(*p, cell);
        let _ = writeln!(out, "v {:.6} {:.6} {:.6}", q[0], q[1], q[2]);
    }
    let mut first = 1;
    for l in lines {
        let idx: Vec<String> = (first..first + l.len()).map(|i| i.to_string()).collect();
        let _ = writeln!(out, "l {}", idx.join(" "));
        first += l.len();
    }
    out
}

/// GLB: one buffer of f32 positions and u32 index pairs, one primitive of mode LINES.
pub fn glb(lines: &[Polyline], cell: [f64; 3]) -> Vec<u8> {
    let points: Vec<[f32; 3]> = lines
        .iter()
        .flatten()
        .map(|p| scaled(*p, cell).map(|x| x as f32))
        .collect();
    let mut indices: Vec<u32> = Vec::new();
    let mut first = 0u32;
    for l in lines {
        for k in 1..l.len() as u32 {
            indices.extend([first + k - 1, first + k]);
        }
        first += l.len() as u32;
    }
    let mut bin: Vec<u8> = points.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
    let vbytes = bin.len() as u64;
    bin.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    let ibytes = bin.len() as u64 - vbytes;
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in &points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let mut root = json::Root {
        asset: json::Asset {
            generator: Some("cand-gpu".into()),
            version: "2.0".into(),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut node = json::Node::default();
    if !indices.is_empty() {
        let buffer = root.push(json::Buffer {
            byte_length: USize64(bin.len() as u64),
            uri: None,
            name: None,
            extensions: None,
            extras: None,
        });
        let view = |root: &mut json::Root, offset: u64, len: u64, target| {
            root.push(json::buffer::View {
                buffer,
                byte_length: USize64(len),
                byte_offset: Some(USize64(offset)),
                byte_stride: None,
                name: None,
                target: Some(Valid(target)),
                extensions: None,
                extras: None,
            })
        };
        let vview = view(&mut root, 0, vbytes, json::buffer::Target::ArrayBuffer);
        let iview = view(&mut root, vbytes, ibytes, json::buffer::Target::ElementArrayBuffer);
        use json::accessor::{ComponentType, GenericComponentType, Type};
        let accessor = |view, count: usize, ty, component, min_max: Option<([f32; 3], [f32; 3])>| json::Accessor {
            buffer_view: Some(view),
            byte_offset: Some(USize64(0)),
            count: USize64(count as u64),
            component_type: Valid(GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Valid(ty),
            min: min_max.map(|(l, _)| json::Value::from(l.to_vec())),
            max: min_max.map(|(_, h)| json::Value::from(h.to_vec())),
            name: None,
            normalized: false,
            sparse: None,
        };
        let positions = root.push(accessor(
            vview,
            points.len(),
            Type::Vec3,
            ComponentType::F32,
            Some((lo, hi)),
        ));
        let idx = root.push(accessor(iview, indices.len(), Type::Scalar, ComponentType::U32, None));
        let mut attributes = BTreeMap::new();
        attributes.insert(Valid(json::mesh::Semantic::Positions), positions);
        let mesh = root.push(json::Mesh {
            extensions: None,
            extras: None,
            name: Some("loci by modulation".into()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: None,
                indices: Some(idx),
                material: None,
                mode: Valid(json::mesh::Mode::Lines),
                targets: None,
            }],
            weights: None,
        });
        node.mesh = Some(mesh);
    }
    let node = root.push(node);
    root.push(json::Scene {
        extensions: None,
        extras: None,
        name: None,
        nodes: vec![node],
    });
    root.scene = Some(json::Index::new(0));
    let mut text = json::serialize::to_vec(&root).unwrap_or_default();
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    if !bin.is_empty() {
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_and_glb_hold_the_lines() {
        let lines = vec![
            vec![[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.5, 0.0]],
            vec![[0.1, 0.2, 0.3], [0.2, 0.2, 0.3]],
        ];
        let o = String::from_utf8(obj(&lines, [2.0; 3])).unwrap();
        assert!(o.contains("v 1.000000 1.000000 0.000000\n"));
        assert!(o.contains("l 1 2 3\nl 4 5\n"));
        let g = glb(&lines, [1.0; 3]);
        assert_eq!(&g[..4], b"glTF");
        assert_eq!(u32::from_le_bytes(g[8..12].try_into().unwrap()) as usize, g.len());
        let jlen = u32::from_le_bytes(g[12..16].try_into().unwrap()) as usize;
        let root: json::Root = json::deserialize::from_slice(&g[20..20 + jlen]).unwrap();
        assert_eq!(root.accessors[1].count.0, 6, "three segments, two indices each");
        assert_eq!(jlen % 4, 0);
    }
}
