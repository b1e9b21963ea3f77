//! Atom writers, streamed: extended XYZ, LAMMPS data, CIF, POSCAR and PDB.
//!
//! Each writer takes a [`Supercell`] and an `impl Write`; atoms are formatted in parallel in
//! blocks and written in order, so memory stays at a few blocks whatever the atom count.

mod cif;
mod lammps;
mod pdb;
mod poscar;
mod xyz;

use super::crystal::{Atom, Supercell};
use crate::output::AtomicFile;
use rayon::prelude::*;
use std::io::Write;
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
        match self {
            AtomFormat::Extxyz => xyz::write(out, cell, comment, source),
            AtomFormat::Lammps => lammps::write(out, cell, comment, source),
            AtomFormat::Cif => cif::write(out, cell, comment, source),
            AtomFormat::Poscar => poscar::write(out, cell, comment, source),
            AtomFormat::Pdb => pdb::write(out, cell, comment, source),
        }
    }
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

/// Atoms computed elsewhere (on a device), handed to a writer in order, batch by batch.
pub trait AtomBatches {
    /// The next atoms of the supercell, continuing where the last batch ended; `None` after
    /// the last one.
    ///
    /// # Errors
    /// The source's failure, as an I/O error that carries it.
    fn next_batch(&mut self) -> std::io::Result<Option<&[Atom]>>;
}

/// Where a writer takes its atoms from: `None` computes each from its index
/// ([`Supercell::atom`]) in the formatting threads.
pub type Source<'s> = Option<&'s mut (dyn AtomBatches + 's)>;

const BLOCK: u64 = 1 << 15;

/// Formats every atom with `line` (given its index and the atom) in parallel blocks and
/// writes the blocks in order. `line` returns false to refuse an atom it cannot represent.
fn write_atoms(
    out: &mut impl Write,
    cell: &Supercell,
    source: Source<'_>,
    line: impl Fn(&mut Vec<u8>, u64, &Atom) -> bool + Sync,
) -> std::io::Result<()> {
    let n = cell.len();
    if let Some(source) = source {
        return write_batches(out, n, source, line);
    }
    let blocks: Vec<u64> = (0..n.div_ceil(BLOCK)).collect();
    // A few blocks per thread at a time keeps memory bounded and both cores busy.
    for group in blocks.chunks(4 * rayon::current_num_threads().max(1)) {
        let texts: Vec<Option<Vec<u8>>> = group
            .par_iter()
            .map(|&b| {
                let mut buf = Vec::with_capacity(BLOCK as usize * 48);
                for i in b * BLOCK..((b + 1) * BLOCK).min(n) {
                    if !line(&mut buf, i, &cell.atom(i)) {
                        return None;
                    }
                }
                Some(buf)
            })
            .collect();
        for t in texts {
            match t {
                Some(t) => out.write_all(&t)?,
                None => {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        "an atom lies outside the format's coordinate range",
                    ))
                }
            }
        }
    }
    Ok(())
}

/// Formats the batches of `source` (atoms 0..n in order) in parallel blocks, in order.
fn write_batches(
    out: &mut impl Write,
    n: u64,
    source: &mut dyn AtomBatches,
    line: impl Fn(&mut Vec<u8>, u64, &Atom) -> bool + Sync,
) -> std::io::Result<()> {
    let mut first = 0u64;
    while let Some(batch) = source.next_batch()? {
        if first + batch.len() as u64 > n {
            break;
        }
        let texts: Vec<Option<Vec<u8>>> = batch
            .par_chunks(BLOCK as usize)
            .enumerate()
            .map(|(b, atoms)| {
                let mut buf = Vec::with_capacity(atoms.len() * 48);
                let start = first + b as u64 * BLOCK;
                for (j, a) in atoms.iter().enumerate() {
                    if !line(&mut buf, start + j as u64, a) {
                        return None;
                    }
                }
                Some(buf)
            })
            .collect();
        for t in texts {
            match t {
                Some(t) => out.write_all(&t)?,
                None => {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        "an atom lies outside the format's coordinate range",
                    ))
                }
            }
        }
        first += batch.len() as u64;
    }
    if first != n {
        return Err(std::io::Error::other(format!(
            "the atom source gave {first} or more atoms for a supercell of {n}"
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
