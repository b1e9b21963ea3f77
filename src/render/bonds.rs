//! Bonds to draw: the basis pairs closer than a cutoff (the cell lists of
//! [`crate::atoms::bonds::neighbours`]), refused before the search when the cutoff would give
//! more bonds per cell than the device can hold.

use super::error::RenderError;
use super::renderer::MAX_INSTANCES_PER_DRAW;
use super::uniforms;
use crate::atoms::bonds::{neighbours, Bond};
use crate::atoms::Crystal;

/// The most bonds per cell for a device whose storage bindings hold `binding` bytes: each
/// bond is one record of the bond buffer and one instance of a cell's draw.
pub fn max_bonds_per_cell(binding: u64) -> u64 {
    (binding / std::mem::size_of::<uniforms::Bond>() as u64).min(MAX_INSTANCES_PER_DRAW)
}

/// Bonds the CPU reference ray caster draws per cell at most: it tests every bond per pixel.
pub const MAX_BONDS_CPU: u64 = 1 << 16;

/// About how many bonds per cell `cutoff` gives: half the atoms in a ball of that radius, per
/// site, at the crystal's mean density. Exact for none, but cheap, and close for large
/// cutoffs, where the search itself would take too long.
/// The estimate of every resource plan ([`crate::budget::bonds_per_cell`]).
pub fn estimate_bonds(crystal: &Crystal, cutoff: f64) -> f64 {
    crate::budget::bonds_per_cell(crystal.sites.len() as u64, volume(crystal), cutoff)
}

fn volume(c: &Crystal) -> f64 {
    crate::budget::cell_volume(&c.cell)
}

/// The bonds of `crystal` shorter than `cutoff` Å, at most `limit` per cell.
///
/// # Errors
/// [`RenderError::Bonds`] for a cutoff that is not a positive number, or one that would give
/// over `limit` bonds per cell (estimated before the search, counted after it).
pub fn lattice_bonds(crystal: &Crystal, cutoff: f64, limit: u64) -> Result<Vec<Bond>, RenderError> {
    if !(cutoff.is_finite() && cutoff > 0.0) {
        return Err(RenderError::Bonds(format!(
            "the cutoff must be a positive length in Å, not {cutoff}; give e.g. --bonds 3.0"
        )));
    }
    let spacing = (volume(crystal) / crystal.sites.len().max(1) as f64).cbrt();
    let too_many = |n: f64| {
        RenderError::Bonds(format!(
            "a cutoff of {cutoff} Å gives about {n:.0} bonds per cell, over the {limit} this device can draw; \
             the atoms here are about {spacing:.2} Å apart, so give a cutoff a little over the nearest-neighbour \
             distance (e.g. --bonds {:.1})",
            1.2 * spacing
        ))
    };
    // Checked first: the search's time and memory grow with the cube of the cutoff.
    let estimate = estimate_bonds(crystal, cutoff);
    if estimate > 2.0 * limit as f64 {
        return Err(too_many(estimate));
    }
    let bonds = neighbours(crystal, cutoff);
    if bonds.len() as u64 > limit {
        return Err(too_many(bonds.len() as f64));
    }
    Ok(bonds)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bcc(a: f64) -> Crystal {
        let mut c = Crystal::orthorhombic([a; 3]);
        c.push("Fe", [0.0; 3]);
        c.push("Fe", [0.5; 3]);
        c
    }

    #[test]
    fn bcc_bonds_are_the_eight_nearest_neighbours() {
        // Eight neighbours at √3/2 a per site, each bond counted once: 8 per cell of 2 sites.
        let bonds = lattice_bonds(&bcc(2.87), 2.6, 1 << 20).unwrap();
        assert_eq!(bonds.len(), 8);
        assert!(bonds.iter().all(|b| (b.length - 2.87 * 3f64.sqrt() / 2.0).abs() < 1e-9));
    }

    #[test]
    fn bad_and_absurd_cutoffs_are_refused_with_a_fix() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = lattice_bonds(&bcc(2.87), bad, 1 << 20).unwrap_err().to_string();
            assert!(e.contains("positive length"), "{e}");
        }
        let e = lattice_bonds(&bcc(2.87), 1000.0, 1 << 20).unwrap_err().to_string();
        assert!(
            e.contains("over the 1048576 this device can draw") && e.contains("--bonds"),
            "{e}"
        );
        // Counted exactly when the estimate lets it through: 8 bonds, a limit of 4.
        let e = lattice_bonds(&bcc(2.87), 2.6, 4).unwrap_err().to_string();
        assert!(e.contains("about 8 bonds per cell"), "{e}");
    }

    #[test]
    fn limits_follow_the_binding_size() {
        let per = std::mem::size_of::<uniforms::Bond>() as u64;
        assert_eq!(max_bonds_per_cell(per * 10), 10);
        assert_eq!(max_bonds_per_cell(u64::MAX), MAX_INSTANCES_PER_DRAW);
    }
}
