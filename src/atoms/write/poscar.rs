//! VASP POSCAR: atoms grouped by species, direct (fractional) coordinates.

use super::{push_xyz, write_atoms, Source};
use crate::atoms::crystal::Supercell;
use std::io::Write;

pub fn write(out: &mut impl Write, cell: &Supercell, comment: &str, source: Source<'_>) -> std::io::Result<()> {
    writeln!(out, "{}", comment.replace('\n', " "))?;
    writeln!(out, "1.0")?;
    for v in cell.cell() {
        writeln!(out, "  {:.10} {:.10} {:.10}", v[0], v[1], v[2])?;
    }
    let kinds = &cell.crystal.kinds;
    writeln!(out, "  {}", kinds.join(" "))?;
    let counts: Vec<String> = cell.counts().iter().map(u64::to_string).collect();
    writeln!(out, "  {}", counts.join(" "))?;
    writeln!(out, "Direct")?;
    write_atoms(out, cell, source, |buf, _, a| {
        push_xyz(buf, a.frac, 8);
        buf.push(b'\n');
        true
    })
}
