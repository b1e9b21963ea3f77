//! Sampled scalar fields written to files tile by tile, so memory stays bounded by a tile.
//!
//! [`create_sink`] opens a [`FieldSink`] for a path, the format taken from its extension
//! ([`FieldFormat`]); tiles are then written in any order and [`FieldSink::finish`] renames the
//! complete file into place (see [`crate::output::AtomicFile`]). Every format stores sample
//! `(i, j, k)` of the [`Domain`], at `(i / res[0], j / res[1], k / res[2])` cell lengths from
//! the origin:
//!
//! - `.npy`: NumPy array, dtype `<f4`, C order, shape `(nx, ny, nz)` ([`npy`]).
//! - `.vti`: VTK XML ImageData, one Float32 point array `phi` ([`vti`]).
//! - `.cube`: Gaussian cube text, lengths in Bohr ([`cube`]).
//! - `.raw`: bare little-endian f32 in C order ([`raw`]).
//! - `.zarr`: a Zarr v3 store (a directory), float32 C order `(nx, ny, nz)`, written shard by
//!   shard and in parts ([`zarr`]; not a [`FieldFormat`]: `eval` opens it itself).
//!
//! Binary values are written as they are, NaN and infinities included.
//!
//! Each format fixes the byte offset of every sample, so sinks use positioned writes: a tile
//! cut across the sink's [`FieldSink::slab_axis`] is one contiguous write, any other tile a
//! few shorter ones.

pub mod cube;
pub mod npy;
pub mod points;
pub mod raw;
pub mod vti;
pub mod zarr;

pub use cube::{read_cube, CubeField};
pub use npy::read_npy;
pub use raw::read_raw;
pub use vti::read_vti;

use std::io;
use std::path::{Path, PathBuf};

use crate::grid::{Domain, Tile, TilePlan};
use crate::output::{AtomicFile, OutputError};

/// A file format for sampled fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FieldFormat {
    /// NumPy `.npy`.
    Npy,
    /// VTK XML ImageData `.vti`.
    Vti,
    /// Gaussian cube `.cube`.
    Cube,
    /// Headerless little-endian f32 `.raw`.
    Raw,
}

impl FieldFormat {
    /// Every format, in the order they are listed to users.
    pub const ALL: [FieldFormat; 4] = [FieldFormat::Npy, FieldFormat::Vti, FieldFormat::Cube, FieldFormat::Raw];

    /// The format named by `path`'s extension (case-insensitive).
    ///
    /// # Errors
    /// [`FieldError::UnknownFormat`], listing the supported extensions.
    pub fn from_path(path: &Path) -> Result<Self, FieldError> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        Self::ALL
            .into_iter()
            .find(|f| f.extension().eq_ignore_ascii_case(ext))
            .ok_or_else(|| FieldError::UnknownFormat {
                path: path.to_path_buf(),
            })
    }

    /// The file extension, without the dot: `"npy"`, `"vti"`, `"cube"` or `"raw"`.
    pub fn extension(self) -> &'static str {
        match self {
            FieldFormat::Npy => "npy",
            FieldFormat::Vti => "vti",
            FieldFormat::Cube => "cube",
            FieldFormat::Raw => "raw",
        }
    }
}

/// Where a sampled field goes, tile by tile.
pub trait FieldSink: Send {
    /// The axis (0 = x, 2 = z) whose slabs this sink wants tiles cut across, so that each tile
    /// is one contiguous run of the file (2 for VTI, 0 for C-order formats).
    fn slab_axis(&self) -> usize;

    /// Writes one tile's values (C order within the tile, `tile.len()` values). Tiles may
    /// arrive in any order, but every sample arrives exactly once.
    ///
    /// # Errors
    /// [`FieldError::BadTile`] for a tile outside the domain or a wrong number of values;
    /// [`FieldError::Output`] when writing fails.
    fn write_tile(&mut self, tile: &Tile, values: &[f32]) -> Result<(), FieldError>;

    /// Completes the file (renames it into place).
    ///
    /// # Errors
    /// [`FieldError::Incomplete`] when fewer samples than the domain holds were written (the
    /// file is then removed); [`FieldError::Output`] when flushing or renaming fails.
    fn finish(self: Box<Self>) -> Result<(), FieldError>;
}

/// What a file needs to know about the field besides its values.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldMeta {
    /// The sampled domain; its shape is the array shape.
    pub domain: Domain,
    /// Physical length of one cell along x, y and z (Å for cube files; any unit for VTI, whose
    /// spacing is `cell / res`). Unused by `.npy` and `.raw`.
    pub cell: [f64; 3],
    /// A one-line description (the first line of a cube file; unused by other formats).
    pub comment: String,
}

/// A field that cannot be written or read. Each variant names the file and says what to do.
#[derive(Debug, thiserror::Error)]
pub enum FieldError {
    /// The extension names no supported format.
    #[error("cannot tell the field format of `{}` from its extension: use one of .npy, .vti, .cube, .raw", .path.display())]
    UnknownFormat {
        /// The path given.
        path: PathBuf,
    },
    /// Creating, writing or committing the file failed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The metadata cannot be written in this format.
    #[error("cannot write `{}`: {what}", .path.display())]
    BadMeta {
        /// The file being written.
        path: PathBuf,
        /// What is wrong and what is expected.
        what: String,
    },
    /// A tile that does not belong to the sink's domain: a bug in the caller.
    #[error("cannot write `{}`: {what} (tiles must come from a TilePlan of the sink's domain)", .path.display())]
    BadTile {
        /// The file being written.
        path: PathBuf,
        /// What is wrong with the tile.
        what: String,
    },
    /// [`write_field`] was given a field of the wrong size.
    #[error("cannot write `{}`: the field has {got} values but its domain has {expected} samples", .path.display())]
    FieldLength {
        /// The file that was not written.
        path: PathBuf,
        /// Values given.
        got: u64,
        /// Samples in the domain.
        expected: u64,
    },
    /// The sink was finished before every sample was written.
    #[error("`{}` was not written: only {written} of its {expected} samples arrived (every tile of the plan must be written before finish)", .path.display())]
    Incomplete {
        /// The file that was not written.
        path: PathBuf,
        /// Samples written.
        written: u64,
        /// Samples in the domain.
        expected: u64,
    },
    /// Reading a file failed.
    #[error("cannot read `{}`: {io}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying failure.
        io: io::Error,
    },
    /// A file that is not valid in its format (truncated, or not that format at all).
    #[error("`{}` is not a valid {format} file: {what}", .path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// The format it was read as.
        format: &'static str,
        /// What is wrong.
        what: String,
    },
    /// A valid file whose content this crate does not read (e.g. an integer dtype).
    #[error("cannot read `{}`: {what}", .path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What is unsupported and how to convert it.
        what: String,
    },
}

/// Opens a sink for `path`, format from the extension.
///
/// # Errors
/// [`FieldError::UnknownFormat`], [`FieldError::BadMeta`] (a cell length that is not positive
/// and finite, for formats that store it) or [`FieldError::Output`] when the file cannot be
/// created.
pub fn create_sink(path: &Path, meta: &FieldMeta) -> Result<Box<dyn FieldSink>, FieldError> {
    Ok(match FieldFormat::from_path(path)? {
        FieldFormat::Npy => Box::new(npy::create(path, meta)?),
        FieldFormat::Vti => Box::new(vti::create(path, meta)?),
        FieldFormat::Cube => Box::new(cube::create(path, meta)?),
        FieldFormat::Raw => Box::new(raw::create(path, meta)?),
    })
}

/// Writes a whole in-memory field (C order) through a sink; convenient for tests and small
/// fields.
///
/// # Errors
/// [`FieldError::FieldLength`] when `values` does not hold one value per sample (no file is
/// created then), or any error of [`create_sink`] and the sink.
pub fn write_field(path: &Path, meta: &FieldMeta, values: &[f32]) -> Result<(), FieldError> {
    let expected = meta.domain.len();
    if values.len() as u64 != expected {
        return Err(FieldError::FieldLength {
            path: path.to_path_buf(),
            got: values.len() as u64,
            expected,
        });
    }
    let mut sink = create_sink(path, meta)?;
    let shape = meta.domain.shape();
    let mut buf = Vec::new();
    for tile in TilePlan::new(meta.domain, 1 << 20, sink.slab_axis()).tiles {
        extract(shape, &tile, values, &mut buf);
        sink.write_tile(&tile, &buf)?;
    }
    sink.finish()
}

/// Copies `tile`'s values out of a whole C-order field of `shape` into `out`.
fn extract(shape: [u64; 3], tile: &Tile, field: &[f32], out: &mut Vec<f32>) {
    out.clear();
    for i in 0..tile.size[0] {
        for j in 0..tile.size[1] {
            let row = (((tile.start[0] + i) * shape[1] + tile.start[1] + j) * shape[2] + tile.start[2]) as usize;
            out.extend_from_slice(&field[row..row + tile.size[2] as usize]);
        }
    }
}

/// Checks that `tile` lies in a domain of `shape` and that `len` values came with it.
fn check_tile(path: &Path, shape: [u64; 3], tile: &Tile, len: usize) -> Result<(), FieldError> {
    let bad = |what: String| {
        Err(FieldError::BadTile {
            path: path.to_path_buf(),
            what,
        })
    };
    if (0..3).any(|a| tile.start[a].checked_add(tile.size[a]).is_none_or(|end| end > shape[a])) {
        return bad(format!(
            "tile {tile:?} reaches outside the {}×{}×{} samples",
            shape[0], shape[1], shape[2]
        ));
    }
    if len as u64 != tile.len() {
        return bad(format!(
            "tile {tile:?} holds {} samples but {len} values came with it",
            tile.len()
        ));
    }
    Ok(())
}

/// Calls `f(file_index, tile_index, len)` for each maximal run of a tile that is contiguous in
/// a file storing `dims` in C order; `start` and `size` are in the same axis order as `dims`,
/// and so is the order of the tile's values that `tile_index` counts in.
fn for_each_run<E>(
    dims: [u64; 3],
    start: [u64; 3],
    size: [u64; 3],
    mut f: impl FnMut(u64, usize, usize) -> Result<(), E>,
) -> Result<(), E> {
    let index = |a: u64, b: u64| ((start[0] + a) * dims[1] + start[1] + b) * dims[2] + start[2];
    let row = size[2] as usize;
    if size[2] == dims[2] && size[1] == dims[1] {
        return f(index(0, 0), 0, row * size[1] as usize * size[0] as usize);
    }
    if size[2] == dims[2] {
        let layer = row * size[1] as usize;
        return (0..size[0]).try_for_each(|a| f(index(a, 0), a as usize * layer, layer));
    }
    for a in 0..size[0] {
        for b in 0..size[1] {
            f(index(a, b), (a * size[1] + b) as usize * row, row)?;
        }
    }
    Ok(())
}

/// Checks that the cell lengths a format stores are usable.
fn check_cell(path: &Path, meta: &FieldMeta) -> Result<(), FieldError> {
    if meta.cell.iter().all(|c| c.is_finite() && *c > 0.0) {
        return Ok(());
    }
    Err(FieldError::BadMeta {
        path: path.to_path_buf(),
        what: format!("cell lengths must be positive and finite (got {:?})", meta.cell),
    })
}

/// Reads a whole file for the readers, which load fields that fit in memory: no more than the
/// size the file has when opened (what a run's plan counted), so a file that grows while it is
/// read, or a pipe, which has no size, is refused instead of read without bound.
fn read_all(path: &Path) -> Result<Vec<u8>, FieldError> {
    use std::io::Read;
    let fail = |io| FieldError::Read {
        path: path.to_path_buf(),
        io,
    };
    // Asked of the path first: opening a FIFO would wait for a writer.
    let not_regular = || {
        fail(io::Error::other(
            "it is not a regular file (a pipe or a device has no size to plan for): save the field to a file first",
        ))
    };
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        return Err(not_regular());
    }
    let file = std::fs::File::open(path).map_err(fail)?;
    let meta = file.metadata().map_err(fail)?;
    if !meta.is_file() {
        return Err(not_regular());
    }
    let planned = meta.len();
    let mut bytes = Vec::new();
    file.take(planned.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(fail)?;
    if bytes.len() as u64 > planned {
        return Err(fail(io::Error::other(format!(
            "it grew past the {planned} bytes it had when opened: wait until whatever writes it is done"
        ))));
    }
    Ok(bytes)
}

/// The binary formats (npy, raw, vti): a header, f32 samples in C order of either (x, y, z) or
/// (z, y, x), and a trailer, all at offsets fixed when the file is created. The file grows
/// with the tiles (which come in file order) and gets its trailer at `finish`: it is never
/// sized ahead of what was written, so an interrupted run leaves no full-size sparse file.
struct BinarySink {
    file: AtomicFile,
    shape: [u64; 3],
    x_fastest: bool,
    data_start: u64,
    trailer: Vec<u8>,
    written: u64,
    transposed: Vec<f32>,
    bytes: Vec<u8>,
}

impl BinarySink {
    fn create(
        path: &Path,
        shape: [u64; 3],
        header: &[u8],
        trailer: &[u8],
        x_fastest: bool,
    ) -> Result<Self, FieldError> {
        let file = AtomicFile::create(path)?;
        let data_start = header.len() as u64;
        file.write_at(0, header)?;
        Ok(BinarySink {
            file,
            shape,
            x_fastest,
            data_start,
            trailer: trailer.to_vec(),
            written: 0,
            transposed: Vec::new(),
            bytes: Vec::new(),
        })
    }
}

impl FieldSink for BinarySink {
    fn slab_axis(&self) -> usize {
        if self.x_fastest {
            2
        } else {
            0
        }
    }

    fn write_tile(&mut self, tile: &Tile, values: &[f32]) -> Result<(), FieldError> {
        check_tile(self.file.path(), self.shape, tile, values.len())?;
        let (dims, start, size, values) = if self.x_fastest {
            let [sx, sy, sz] = tile.size;
            self.transposed.clear();
            for k in 0..sz {
                for j in 0..sy {
                    self.transposed
                        .extend((0..sx).map(|i| values[tile.local_offset(i, j, k)]));
                }
            }
            let rev = |a: [u64; 3]| [a[2], a[1], a[0]];
            (rev(self.shape), rev(tile.start), rev(tile.size), &self.transposed[..])
        } else {
            (self.shape, tile.start, tile.size, values)
        };
        let bytes: &[u8] = if cfg!(target_endian = "little") {
            bytemuck::cast_slice(values)
        } else {
            self.bytes.clear();
            self.bytes.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            &self.bytes
        };
        let (file, data_start) = (&self.file, self.data_start);
        for_each_run(dims, start, size, |at, from, len| {
            file.write_at(data_start + at * 4, &bytes[from * 4..(from + len) * 4])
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
        let data_end = self.data_start + expected * 4;
        self.file.write_at(data_end, &self.trailer)?;
        Ok(self.file.commit()?)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::fs;

    /// A value that differs for every sample and has a sign, so misplaced or mis-signed
    /// samples cannot go unnoticed.
    pub(crate) fn sample_value(i: u64, j: u64, k: u64) -> f32 {
        let v = (i * 10_000 + j * 100 + k) as f32 + 0.25;
        if (i + j + k) % 2 == 1 {
            -v
        } else {
            v
        }
    }

    pub(crate) fn test_field(shape: [u64; 3]) -> Vec<f32> {
        let mut v = Vec::new();
        for i in 0..shape[0] {
            for j in 0..shape[1] {
                for k in 0..shape[2] {
                    v.push(sample_value(i, j, k));
                }
            }
        }
        v
    }

    pub(crate) fn meta(cells: [u32; 3], res: [u32; 3]) -> FieldMeta {
        FieldMeta {
            domain: Domain::new(cells, res).unwrap(),
            cell: [1.5, 2.0, 0.7],
            comment: "test field".into(),
        }
    }

    /// Deterministic Fisher–Yates, so a failing order can be reproduced.
    fn shuffle<T>(v: &mut [T], mut seed: u64) {
        for n in (1..v.len()).rev() {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            v.swap(n, ((seed >> 33) % (n as u64 + 1)) as usize);
        }
    }

    fn write_tiled(path: &Path, meta: &FieldMeta, budget: u64, axis: Option<usize>, seed: Option<u64>) {
        let field = test_field(meta.domain.shape());
        let mut sink = create_sink(path, meta).unwrap();
        let axis = axis.unwrap_or(sink.slab_axis());
        let mut tiles = TilePlan::new(meta.domain, budget, axis).tiles;
        if let Some(seed) = seed {
            shuffle(&mut tiles, seed);
        }
        let mut buf = Vec::new();
        for t in &tiles {
            extract(meta.domain.shape(), t, &field, &mut buf);
            sink.write_tile(t, &buf).unwrap();
        }
        sink.finish().unwrap();
    }

    /// Reads any format back as (shape, C-order values).
    fn read_back(path: &Path, shape: [u64; 3]) -> ([usize; 3], Vec<f32>) {
        match FieldFormat::from_path(path).unwrap() {
            FieldFormat::Npy => read_npy(path).unwrap(),
            FieldFormat::Vti => {
                let (s, _, v) = read_vti(path).unwrap();
                (s, v)
            }
            FieldFormat::Cube => {
                let c = read_cube(path).unwrap();
                (c.shape, c.values)
            }
            FieldFormat::Raw => {
                let s = shape.map(|n| n as usize);
                (s, read_raw(path, s).unwrap())
            }
        }
    }

    /// What a format stores for `v`: cube files keep six significant digits.
    fn stored(format: FieldFormat, v: f32) -> f32 {
        match format {
            FieldFormat::Cube => {
                let mut b = [0u8; 13];
                cube::format_value(v, &mut b);
                std::str::from_utf8(&b).unwrap().trim().parse().unwrap()
            }
            _ => v,
        }
    }

    fn assert_same(path: &Path, meta: &FieldMeta, what: &str) {
        let shape = meta.domain.shape();
        let format = FieldFormat::from_path(path).unwrap();
        let (s, got) = read_back(path, shape);
        assert_eq!(s, shape.map(|n| n as usize), "{what}");
        let want = test_field(shape);
        for (n, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(
                g.to_bits(),
                stored(format, *w).to_bits(),
                "{what}: sample {n}: {g} vs {w}"
            );
        }
        assert_eq!(got.len(), want.len(), "{what}");
    }

    fn only_file(dir: &Path) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    }

    #[test]
    fn every_format_round_trips_every_tiling_and_order() {
        let shapes = [
            ([1, 1, 1], [5, 3, 7]),
            ([2, 1, 3], [2, 5, 3]),
            ([1, 1, 1], [1, 1, 13]),
            ([1, 1, 1], [9, 1, 1]),
        ];
        let dir = tempfile::tempdir().unwrap();
        for format in FieldFormat::ALL {
            let path = dir.path().join(format!("f.{}", format.extension()));
            for (cells, res) in shapes {
                let meta = meta(cells, res);
                for budget in [1, 2, 7, 21, 40, 1000] {
                    for axis in [None, Some(0), Some(1), Some(2)] {
                        for seed in [None, Some(budget * 31 + 7)] {
                            write_tiled(&path, &meta, budget, axis, seed);
                            let what = format!(
                                "{format:?} {:?} budget {budget} axis {axis:?} shuffled {seed:?}",
                                meta.domain.shape()
                            );
                            assert_same(&path, &meta, &what);
                            assert!(
                                only_file(dir.path()).iter().all(|f| !f.starts_with('.')),
                                "no temporary file left"
                            );
                        }
                    }
                }
                write_field(&path, &meta, &test_field(meta.domain.shape())).unwrap();
                assert_same(&path, &meta, "write_field");
            }
        }
    }

    #[test]
    fn slab_tiles_are_single_writes_for_every_format() {
        // The slab axis each sink asks for is the one its file is slowest along.
        let m = meta([1; 3], [4, 3, 2]);
        let dir = tempfile::tempdir().unwrap();
        for (format, axis) in [
            (FieldFormat::Npy, 0),
            (FieldFormat::Raw, 0),
            (FieldFormat::Cube, 0),
            (FieldFormat::Vti, 2),
        ] {
            let sink = create_sink(&dir.path().join(format!("a.{}", format.extension())), &m).unwrap();
            assert_eq!(sink.slab_axis(), axis, "{format:?}");
        }
        let mut runs = 0;
        for_each_run::<()>([4, 3, 2], [1, 0, 0], [2, 3, 2], |at, from, len| {
            assert_eq!((at, from, len), (6, 0, 12));
            runs += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(runs, 1);
    }

    /// The size of the one temporary file that is being written to `path`.
    fn temp_len(path: &Path) -> u64 {
        let tmp: Vec<_> = crate::output::live_temp_files()
            .into_iter()
            .filter(|(_, out)| out == path)
            .collect();
        assert_eq!(tmp.len(), 1, "{tmp:?}");
        fs::metadata(&tmp[0].0).unwrap().len()
    }

    #[test]
    fn files_grow_with_their_tiles_and_are_never_sized_ahead() {
        let dir = tempfile::tempdir().unwrap();
        for format in FieldFormat::ALL {
            // 6400³ samples would be 1 TB: creating the sink writes the header alone.
            let path = dir.path().join(format!("huge.{}", format.extension()));
            let sink = create_sink(&path, &meta([100; 3], [64; 3])).unwrap();
            assert!(temp_len(&path) < 4096, "{format:?}: {} bytes", temp_len(&path));
            drop(sink);
            let path = dir.path().join(format!("slab.{}", format.extension()));
            let m = meta([1; 3], [8, 8, 8]);
            let mut sink = create_sink(&path, &m).unwrap();
            let header = temp_len(&path);
            let mut size = [8; 3];
            size[sink.slab_axis()] = 1;
            let tile = Tile { start: [0; 3], size };
            sink.write_tile(&tile, &vec![1.0; 64]).unwrap();
            let after = temp_len(&path);
            let per_sample = if format == FieldFormat::Cube { 14 } else { 4 };
            assert!(
                after > header && after <= header + 64 * per_sample,
                "{format:?}: {header} then {after} bytes"
            );
            drop(sink);
        }
        assert!(only_file(dir.path()).is_empty());
    }

    #[test]
    fn dropped_sink_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let m = meta([1; 3], [5, 3, 7]);
        for format in FieldFormat::ALL {
            let path = dir.path().join(format!("f.{}", format.extension()));
            let mut sink = create_sink(&path, &m).unwrap();
            let tile = TilePlan::new(m.domain, 21, sink.slab_axis()).tiles[0];
            sink.write_tile(&tile, &vec![1.0; tile.len() as usize]).unwrap();
            drop(sink);
            assert!(only_file(dir.path()).is_empty(), "{format:?}");
        }
    }

    #[test]
    fn unfinished_field_is_an_error_and_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let m = meta([1; 3], [5, 3, 7]);
        for format in FieldFormat::ALL {
            let path = dir.path().join(format!("f.{}", format.extension()));
            let mut sink = create_sink(&path, &m).unwrap();
            let tile = TilePlan::new(m.domain, 21, sink.slab_axis()).tiles[0];
            sink.write_tile(&tile, &vec![1.0; tile.len() as usize]).unwrap();
            let err = sink.finish().unwrap_err();
            let n = tile.len();
            assert!(
                matches!(err, FieldError::Incomplete { written, expected: 105, .. } if written == n),
                "{err}"
            );
            assert!(err.to_string().contains("f."), "{err}");
            assert!(only_file(dir.path()).is_empty(), "{format:?}");
        }
    }

    #[test]
    fn bad_tiles_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let m = meta([1; 3], [5, 3, 7]);
        for format in FieldFormat::ALL {
            let path = dir.path().join(format!("f.{}", format.extension()));
            let mut sink = create_sink(&path, &m).unwrap();
            let outside = Tile {
                start: [4, 0, 0],
                size: [2, 3, 7],
            };
            let err = sink.write_tile(&outside, &[0.0; 42]).unwrap_err();
            assert!(err.to_string().contains("reaches outside the 5×3×7 samples"), "{err}");
            let short = Tile {
                start: [0, 0, 0],
                size: [1, 3, 7],
            };
            let err = sink.write_tile(&short, &[0.0; 20]).unwrap_err();
            assert!(err.to_string().contains("holds 21 samples but 20 values"), "{err}");
        }
    }

    #[test]
    fn missing_directory_error_names_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let m = meta([1; 3], [2; 3]);
        for format in FieldFormat::ALL {
            let path = dir.path().join("missing").join(format!("f.{}", format.extension()));
            let err = create_sink(&path, &m).err().expect("no sink in a missing directory");
            let msg = err.to_string();
            assert!(msg.contains(&format!("`{}`", path.display())), "{msg}");
            assert!(msg.contains("create the directory first"), "{msg}");
        }
    }

    #[test]
    fn formats_come_from_extensions() {
        assert_eq!(FieldFormat::from_path(Path::new("a/b.npy")).unwrap(), FieldFormat::Npy);
        assert_eq!(FieldFormat::from_path(Path::new("b.VTI")).unwrap(), FieldFormat::Vti);
        assert_eq!(FieldFormat::from_path(Path::new("b.cube")).unwrap(), FieldFormat::Cube);
        assert_eq!(FieldFormat::from_path(Path::new("b.raw")).unwrap(), FieldFormat::Raw);
        for p in ["out/x.txt", "x", "x.npy.gz"] {
            let err = FieldFormat::from_path(Path::new(p)).unwrap_err();
            assert_eq!(
                err.to_string(),
                format!("cannot tell the field format of `{p}` from its extension: use one of .npy, .vti, .cube, .raw")
            );
        }
        for f in FieldFormat::ALL {
            assert_eq!(
                FieldFormat::from_path(Path::new(&format!("x.{}", f.extension()))).unwrap(),
                f
            );
        }
    }

    #[test]
    fn write_field_checks_the_length_before_creating_anything() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.npy");
        let err = write_field(&path, &meta([1; 3], [2; 3]), &[0.0; 7]).unwrap_err();
        assert!(
            matches!(
                err,
                FieldError::FieldLength {
                    got: 7,
                    expected: 8,
                    ..
                }
            ),
            "{err}"
        );
        assert!(only_file(dir.path()).is_empty());
    }

    #[test]
    fn unusable_cells_are_refused_where_stored() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = meta([1; 3], [2; 3]);
        m.cell = [1.0, 0.0, f64::NAN];
        for ext in ["vti", "cube"] {
            let err = create_sink(&dir.path().join(format!("f.{ext}")), &m)
                .err()
                .expect("refused");
            assert!(
                err.to_string().contains("cell lengths must be positive and finite"),
                "{err}"
            );
        }
        assert!(only_file(dir.path()).is_empty());
        // Formats that do not store the cell do not care.
        write_field(&dir.path().join("f.npy"), &m, &[0.0; 8]).unwrap();
    }

    #[test]
    fn non_finite_values_are_kept_in_binary_formats() {
        let dir = tempfile::tempdir().unwrap();
        let m = meta([1; 3], [1, 1, 4]);
        let v = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0];
        for ext in ["npy", "vti", "raw"] {
            let path = dir.path().join(format!("f.{ext}"));
            write_field(&path, &m, &v).unwrap();
            let (_, got) = read_back(&path, [1, 1, 4]);
            assert_eq!(
                got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                v.map(f32::to_bits),
                "{ext}"
            );
        }
    }
}
