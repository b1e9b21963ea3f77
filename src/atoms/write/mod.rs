//! Atom writers, streamed: extended XYZ, LAMMPS data, CIF, POSCAR and PDB.
//!
//! Each format is three pieces: the bytes before the atoms (the header), one line per atom
//! and the bytes after them (the footer). A writer takes a [`Supercell`] and an `impl Write`;
//! atoms are formatted in parallel in blocks and written in order, so memory stays at a few
//! blocks whatever the atom count. The parts of an atom file ([`super::parts`]) are made of
//! the same pieces, so that joined they are the whole file byte for byte.

mod cif;
mod lammps;
mod pdb;
mod poscar;
mod xyz;

use super::crystal::{Atom, Supercell};
pub use crate::crystal::{AtomBatches, AtomRanges};
use crate::output::AtomicFile;
use rayon::prelude::*;
use std::io::Write;
use std::ops::Range;
use std::path::Path;

/// A file format for atoms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AtomFormat {
    /// Extended XYZ (ASE, OVITO): `.xyz`, `.extxyz`.
    Extxyz,
    /// LAMMPS data file, atomic style: `.lmp`, `.data`.
    Lammps,
    /// CIF in P1: `.cif`.
    Cif,
    /// VASP POSCAR, direct coordinates: `.vasp` or a file named POSCAR.
    Poscar,
    /// Protein Data Bank with CRYST1: `.pdb`.
    Pdb,
}

/// What went wrong writing atoms.
#[derive(Debug, thiserror::Error)]
pub enum AtomWriteError {
    #[error("cannot tell the atom format of `{path}` from its name: use .xyz/.extxyz, .lmp/.data, .cif, .vasp (or POSCAR), .pdb, or give --format")]
    /// The file name names no atom format.
    UnknownFormat {
        /// The path given.
        path: String,
    },
    #[error("{format} cannot hold this structure: {why}")]
    /// The format cannot hold the structure (e.g. a cell it cannot express).
    Unrepresentable {
        /// The format's name.
        format: &'static str,
        /// What it cannot hold.
        why: String,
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
    /// A job cut into more parts than its supercell has cell planes along a.
    #[error("{count} parts is more than the {planes} cell planes along a (--cells {planes},…): give at most {planes} parts, or more cells along a")]
    TooManyParts {
        /// Parts asked for.
        count: u32,
        /// Cells along a.
        planes: u32,
    },
    /// A part's output that is not a regular file.
    #[error("`{path}` is not a regular file: a part's byte counts are filled in after its atoms are written, so it goes to a file; give -o the path of a file")]
    PartNotAFile {
        /// The path given.
        path: String,
    },
}

impl AtomFormat {
    /// The format a file name asks for.
    ///
    /// # Errors
    /// [`AtomWriteError::UnknownFormat`] when the name says nothing known.
    pub fn from_path(path: &Path) -> Result<Self, AtomWriteError> {
        // The extension first, so that `POSCAR.xyz` is the XYZ file its extension says.
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("xyz" | "extxyz") => Ok(AtomFormat::Extxyz),
            Some("lmp" | "data") => Ok(AtomFormat::Lammps),
            Some("cif") => Ok(AtomFormat::Cif),
            Some("vasp" | "poscar") => Ok(AtomFormat::Poscar),
            Some("pdb") => Ok(AtomFormat::Pdb),
            _ if name == "POSCAR" || name == "CONTCAR" || name.starts_with("POSCAR") => Ok(AtomFormat::Poscar),
            _ => Err(AtomWriteError::UnknownFormat {
                path: path.display().to_string(),
            }),
        }
    }

    /// Writes `cell` in this format; `comment` goes where the format has room for one.
    ///
    /// # Errors
    /// I/O errors, and structures the format cannot hold (PDB past its coordinate range).
    pub fn write(self, out: &mut impl Write, cell: &Supercell, comment: &str) -> Result<(), std::io::Error> {
        self.write_from(out, cell, comment, None)
    }

    /// As [`AtomFormat::write`], with the atoms' positions from `source` when given (computed
    /// on a device) instead of [`Supercell::atom`].
    ///
    /// # Errors
    /// As [`AtomFormat::write`], and the source's errors; a source that ends early or late is
    /// an error, never a short file.
    pub fn write_from(
        self,
        out: &mut impl Write,
        cell: &Supercell,
        comment: &str,
        source: Source<'_>,
    ) -> Result<(), std::io::Error> {
        let pieces = self.pieces(cell, comment)?;
        out.write_all(&pieces.header)?;
        write_atoms(out, cell, 0..cell.len(), source, &pieces.line)?;
        out.write_all(&pieces.footer)
    }

    /// The three pieces of this format's file of `cell`.
    pub(crate) fn pieces<'c>(self, cell: &'c Supercell<'_>, comment: &str) -> std::io::Result<Pieces<'c>> {
        match self {
            AtomFormat::Extxyz => xyz::pieces(cell, comment),
            AtomFormat::Lammps => lammps::pieces(cell, comment),
            AtomFormat::Cif => cif::pieces(cell, comment),
            AtomFormat::Poscar => poscar::pieces(cell, comment),
            AtomFormat::Pdb => pdb::pieces(cell, comment),
        }
    }
}

/// Formats atom `n` (given its index and the atom) onto the buffer; false refuses an atom the
/// format cannot represent.
pub(crate) type Line<'c> = Box<dyn Fn(&mut Vec<u8>, u64, &Atom) -> bool + Sync + 'c>;

/// A format's file of one supercell: `header`, then `line` of every atom in index order, then
/// `footer`.
pub(crate) struct Pieces<'c> {
    /// The bytes before the first atom.
    pub(crate) header: Vec<u8>,
    /// The bytes after the last atom.
    pub(crate) footer: Vec<u8>,
    /// One atom's line, with its global index (ids, serials and labels count from it).
    pub(crate) line: Line<'c>,
}

/// Writes `cell` to `path` in `format` (from the name when `None`), under a temporary name
/// renamed when complete.
///
/// # Errors
/// [`AtomWriteError`]: an unknown format, an unwritable path, a structure the format cannot hold.
pub fn write_file(
    path: &Path,
    format: Option<AtomFormat>,
    cell: &Supercell,
    comment: &str,
) -> Result<(), AtomWriteError> {
    write_file_from(path, format, cell, comment, None)
}

/// As [`write_file`], with positions from `source` when given (see [`AtomFormat::write_from`]).
///
/// # Errors
/// As [`write_file`]; the source's errors as [`AtomWriteError::Io`].
pub fn write_file_from(
    path: &Path,
    format: Option<AtomFormat>,
    cell: &Supercell,
    comment: &str,
    source: Source<'_>,
) -> Result<(), AtomWriteError> {
    let format = match format {
        Some(f) => f,
        None => AtomFormat::from_path(path)?,
    };
    let mut file = AtomicFile::create(path)?;
    let io = |source| AtomWriteError::Io {
        path: path.display().to_string(),
        source,
    };
    {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file.file());
        format.write_from(&mut w, cell, comment, source).map_err(|e| {
            if e.kind() == std::io::ErrorKind::InvalidData {
                AtomWriteError::Unrepresentable {
                    format: format.name(),
                    why: e.to_string(),
                }
            } else {
                io(e)
            }
        })?;
        w.flush().map_err(io)?;
    }
    file.commit()?;
    Ok(())
}

impl AtomFormat {
    /// The format's name on the command line (`--format`) and in part files: `extxyz`,
    /// `lammps`, `cif`, `poscar`, `pdb`.
    pub fn key(self) -> &'static str {
        match self {
            AtomFormat::Extxyz => "extxyz",
            AtomFormat::Lammps => "lammps",
            AtomFormat::Cif => "cif",
            AtomFormat::Poscar => "poscar",
            AtomFormat::Pdb => "pdb",
        }
    }

    /// The format of a [`key`](Self::key), `None` for any other text.
    pub fn from_key(key: &str) -> Option<AtomFormat> {
        [
            AtomFormat::Extxyz,
            AtomFormat::Lammps,
            AtomFormat::Cif,
            AtomFormat::Poscar,
            AtomFormat::Pdb,
        ]
        .into_iter()
        .find(|f| f.key() == key)
    }

    /// The format's name in messages.
    pub fn name(self) -> &'static str {
        match self {
            AtomFormat::Extxyz => "extended XYZ",
            AtomFormat::Lammps => "LAMMPS data",
            AtomFormat::Cif => "CIF",
            AtomFormat::Poscar => "POSCAR",
            AtomFormat::Pdb => "PDB",
        }
    }
}

/// Where a writer takes its atoms from: `None` computes each from its index
/// ([`Supercell::atom`]) in the formatting threads.
pub type Source<'s> = Option<&'s mut (dyn AtomBatches + 's)>;

const BLOCK: u64 = 1 << 15;

/// The error of an atom that a format cannot represent.
fn unrepresentable() -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        "an atom lies outside the format's coordinate range",
    )
}

/// Formats atoms `atoms` with `line` (given its index and the atom) in parallel blocks and
/// writes the blocks in order; from `source` when given, which must yield exactly those atoms.
/// `line` returns false to refuse an atom it cannot represent.
pub(crate) fn write_atoms(
    out: &mut impl Write,
    cell: &Supercell,
    atoms: Range<u64>,
    source: Source<'_>,
    line: &Line<'_>,
) -> std::io::Result<()> {
    if let Some(source) = source {
        return write_batches(out, atoms, source, line);
    }
    let blocks: Vec<u64> = (0..(atoms.end.saturating_sub(atoms.start)).div_ceil(BLOCK)).collect();
    // A few blocks per thread at a time keeps memory bounded and both cores busy.
    for group in blocks.chunks(4 * rayon::current_num_threads().max(1)) {
        let texts: Vec<Option<Vec<u8>>> = group
            .par_iter()
            .map(|&b| {
                let mut buf = Vec::with_capacity(BLOCK as usize * 48);
                let first = atoms.start + b * BLOCK;
                for i in first..(first + BLOCK).min(atoms.end) {
                    if !line(&mut buf, i, &cell.atom(i)) {
                        return None;
                    }
                }
                Some(buf)
            })
            .collect();
        for t in texts {
            out.write_all(&t.ok_or_else(unrepresentable)?)?;
        }
    }
    Ok(())
}

/// Formats the batches of `source` (the atoms `atoms`, in order) in parallel blocks, in order.
fn write_batches(
    out: &mut impl Write,
    atoms: Range<u64>,
    source: &mut dyn AtomBatches,
    line: &Line<'_>,
) -> std::io::Result<()> {
    let mut first = atoms.start;
    while let Some(batch) = source.next_batch()? {
        if first + batch.len() as u64 > atoms.end {
            first += batch.len() as u64;
            break;
        }
        let texts: Vec<Option<Vec<u8>>> = batch
            .par_chunks(BLOCK as usize)
            .enumerate()
            .map(|(b, chunk)| {
                let mut buf = Vec::with_capacity(chunk.len() * 48);
                let start = first + b as u64 * BLOCK;
                for (j, a) in chunk.iter().enumerate() {
                    if !line(&mut buf, start + j as u64, a) {
                        return None;
                    }
                }
                Some(buf)
            })
            .collect();
        for t in texts {
            out.write_all(&t.ok_or_else(unrepresentable)?)?;
        }
        first += batch.len() as u64;
    }
    if first != atoms.end {
        let (got, due) = (first - atoms.start, atoms.end - atoms.start);
        let over = if got > due { " or more" } else { "" };
        return Err(std::io::Error::other(format!(
            "the atom source gave {got}{over} atoms where {due} were due (atoms {}..{})",
            atoms.start, atoms.end
        )));
    }
    Ok(())
}

/// Appends three fixed-point numbers, space-separated, after a space.
fn push_xyz(buf: &mut Vec<u8>, v: [f64; 3], decimals: u32) {
    for x in v {
        buf.push(b' ');
        super::format::push_fixed(buf, x, decimals);
    }
}

#[cfg(test)]
pub(crate) mod read;

#[cfg(test)]
mod tests;
