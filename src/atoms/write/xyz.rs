//! Extended XYZ as ASE and OVITO read it.

use super::{push_xyz, write_atoms, Source};
use crate::atoms::crystal::Supercell;
use std::io::Write;

pub fn write(out: &mut impl Write, cell: &Supercell, comment: &str, source: Source<'_>) -> std::io::Result<()> {
    let c = cell.cell();
    let lattice: Vec<String> = c.iter().flatten().map(|x| format!("{x:.8}")).collect();
    writeln!(out, "{}", cell.len())?;
    let comment = comment.replace(['"', '\n'], " ");
    writeln!(
        out,
        "Lattice=\"{}\" Properties=species:S:1:pos:R:3 pbc=\"T T T\" comment=\"{comment}\"",
        lattice.join(" ")
    )?;
    let kinds = &cell.crystal.kinds;
    write_atoms(out, cell, source, |buf, _, a| {
        buf.extend_from_slice(kinds[a.kind].as_bytes());
        push_xyz(buf, a.pos, 6);
        buf.push(b'\n');
        true
    })
}
