//! The space group of a crystal's basis, found by moyo (a spglib successor in Rust).

use super::Crystal;
use moyo::base::{Cell, Lattice};
use moyo::MoyoDataset;
use nalgebra::{Matrix3, Vector3};

/// A space group: its international number and Hermann–Mauguin symbol.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpaceGroup {
    /// International Tables number, 1–230.
    pub number: i32,
    /// Hermann–Mauguin symbol.
    pub symbol: String,
}

/// The space group of `crystal`, with positions equal within `symprec` Å; `None` when moyo
/// finds none (which it does only for degenerate input, such as two atoms on one site).
pub fn space_group(crystal: &Crystal, symprec: f64) -> Option<SpaceGroup> {
    let c = &crystal.cell;
    let lattice = Lattice::new(Matrix3::new(
        c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2], c[2][0], c[2][1], c[2][2],
    ));
    let positions = crystal
        .sites
        .iter()
        .map(|s| Vector3::new(s.frac[0], s.frac[1], s.frac[2]))
        .collect();
    let numbers = crystal.sites.iter().map(|s| s.kind as i32).collect();
    let cell = Cell::new(lattice, positions, numbers);
    let d = MoyoDataset::with_default(&cell, symprec).ok()?;
    // moyo spaces the symbol out ("P m -3 m"); crystallographers write it "Pm-3m".
    Some(SpaceGroup {
        number: d.number,
        symbol: d.hm_symbol.replace(' ', ""),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_structures() {
        let mut cscl = Crystal::orthorhombic([4.12; 3]);
        cscl.push("Cs", [0.0; 3]);
        cscl.push("Cl", [0.5; 3]);
        assert_eq!(
            space_group(&cscl, 1e-4),
            Some(SpaceGroup {
                number: 221,
                symbol: "Pm-3m".into()
            })
        );
        let mut bcc = Crystal::orthorhombic([2.87; 3]);
        bcc.push("Fe", [0.0; 3]);
        bcc.push("Fe", [0.5; 3]);
        assert_eq!(space_group(&bcc, 1e-4).map(|g| g.number), Some(229));
    }
}
