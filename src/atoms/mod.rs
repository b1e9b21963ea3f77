//! Atoms from surfaces (§4, §5 of the paper): crystals, supercells and their file formats.

pub mod bonds;
pub mod build;
pub mod cell;
pub use crate::crystal;
pub mod curves;
pub mod elements;
pub use crate::cpu::foci;
pub mod format;
pub use crate::cpu::isolation;
use crate::cpu::linalg;
pub mod loci;
pub mod parts;
pub mod report;
pub mod sets;
pub use crate::crystal::symmetry;
pub mod write;
pub mod write_curves;

pub use crystal::{Atom, Crystal, Site, Supercell};
pub use write::{AtomFormat, AtomWriteError};
