//! Periodic neighbour lists by cell lists, coordination statistics, and bridging atoms.

use super::crystal::Crystal;

/// A bond from site `i` to site `j` in the cell shifted by `shift` lattice vectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bond {
    /// The site it starts from (an index into the crystal's sites).
    pub i: usize,
    /// The site it ends at.
    pub j: usize,
    /// The lattice translation of the cell that holds site `j`.
    pub shift: [i32; 3],
    /// Length, Å.
    pub length: f64,
}

/// A neighbour list that would not fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BondsError {
    /// More bonds than the caller allows.
    #[error(
        "more than {max} bonds are shorter than {cutoff} Å ({} B each): give a cutoff a little over the \
         nearest-neighbour distance, or raise --max-memory",
        crate::budget::BOND_BYTES
    )]
    TooMany {
        /// The cutoff, Å.
        cutoff: f64,
        /// The most bonds allowed.
        max: u64,
    },
    /// The allocator refused to grow the list.
    #[error("out of memory after {bonds} bonds shorter than {cutoff} Å: give a smaller cutoff")]
    OutOfMemory {
        /// The cutoff, Å.
        cutoff: f64,
        /// Bonds found when the allocation failed.
        bonds: u64,
    },
}

/// Every pair of sites (over all periodic images) closer than `cutoff` Å, each listed once.
///
/// Sites are binned into cells of at least `cutoff` across where the crystal cell allows; a
/// site looks only into the bins within reach, with periodic wrap and the image shift that
/// the wrap implies, so the cost grows with the number of sites, not its square. Where the
/// count is not known to be small, use [`neighbours_at_most`].
pub fn neighbours(crystal: &Crystal, cutoff: f64) -> Vec<Bond> {
    match neighbours_at_most(crystal, cutoff, u64::MAX) {
        Ok(bonds) => bonds,
        // Only an allocation failure gets here; the allocator's own rule is to abort.
        Err(_) => std::alloc::handle_alloc_error(std::alloc::Layout::new::<Bond>()),
    }
}

/// [`neighbours`], stopping with an error once more than `max` bonds are found or the list
/// cannot grow, so that a cutoff far past the nearest neighbours costs at most `max` bonds.
///
/// # Errors
/// [`BondsError::TooMany`] past `max` bonds, [`BondsError::OutOfMemory`] when the allocator
/// refuses to grow the list.
pub fn neighbours_at_most(crystal: &Crystal, cutoff: f64, max: u64) -> Result<Vec<Bond>, BondsError> {
    let c = &crystal.cell;
    let cross = |u: [f64; 3], v: [f64; 3]| {
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    };
    let norm = |u: [f64; 3]| (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let volume = {
        let x = cross(c[1], c[2]);
        (c[0][0] * x[0] + c[0][1] * x[1] + c[0][2] * x[2]).abs()
    };
    // The cell's width across each pair of faces bounds how many bins fit and how far to look.
    let width = [
        volume / norm(cross(c[1], c[2])),
        volume / norm(cross(c[0], c[2])),
        volume / norm(cross(c[0], c[1])),
    ];
    let bins = width.map(|w| ((w / cutoff).floor() as i64).clamp(1, 64));
    let reach = [0, 1, 2].map(|a| (cutoff / (width[a] / bins[a] as f64)).ceil() as i64);
    let bin_of = |f: [f64; 3]| [0, 1, 2].map(|a| ((f[a] * bins[a] as f64) as i64).clamp(0, bins[a] - 1));
    let flat = |b: [i64; 3]| ((b[0] * bins[1] + b[1]) * bins[2] + b[2]) as usize;
    let mut members = vec![Vec::new(); (bins[0] * bins[1] * bins[2]) as usize];
    for (n, s) in crystal.sites.iter().enumerate() {
        members[flat(bin_of(s.frac))].push(n);
    }
    let mut out = Vec::new();
    for (i, si) in crystal.sites.iter().enumerate() {
        let bi = bin_of(si.frac);
        for d0 in -reach[0]..=reach[0] {
            for d1 in -reach[1]..=reach[1] {
                for d2 in -reach[2]..=reach[2] {
                    let raw = [bi[0] + d0, bi[1] + d1, bi[2] + d2];
                    let wrapped = [0, 1, 2].map(|a| raw[a].rem_euclid(bins[a]));
                    let shift = [0, 1, 2].map(|a| raw[a].div_euclid(bins[a]) as i32);
                    for &j in &members[flat(wrapped)] {
                        // Each pair once: i < j, or an image of i itself in a positive direction.
                        if j < i || (j == i && shift <= [0, 0, 0]) {
                            continue;
                        }
                        let f = [0, 1, 2].map(|a| crystal.sites[j].frac[a] + shift[a] as f64 - si.frac[a]);
                        let length = norm(crystal.to_cartesian(f));
                        if length < cutoff && length > 1e-9 {
                            if out.len() as u64 >= max {
                                return Err(BondsError::TooMany { cutoff, max });
                            }
                            if out.len() == out.capacity() {
                                out.try_reserve(out.len().max(64))
                                    .map_err(|_| BondsError::OutOfMemory {
                                        cutoff,
                                        bonds: out.len() as u64,
                                    })?;
                            }
                            out.push(Bond { i, j, shift, length });
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Coordination numbers per site.
pub fn coordination(crystal: &Crystal, bonds: &[Bond]) -> Vec<usize> {
    let mut n = vec![0; crystal.sites.len()];
    for b in bonds {
        n[b.i] += 1;
        n[b.j] += 1;
    }
    n
}

/// One line per species: its coordination numbers and bond lengths.
pub fn summary(crystal: &Crystal, bonds: &[Bond]) -> Vec<String> {
    let coord = coordination(crystal, bonds);
    let (lmin, lmax) = bonds
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x.length), b.max(x.length)));
    let mut lines = vec![if bonds.is_empty() {
        "no bonds within the cutoff".to_string()
    } else {
        format!("{} bonds per cell, {lmin:.3}–{lmax:.3} Å", bonds.len())
    }];
    for (k, name) in crystal.kinds.iter().enumerate() {
        let cs: Vec<usize> = crystal
            .sites
            .iter()
            .zip(&coord)
            .filter(|(s, _)| s.kind == k)
            .map(|(_, &c)| c)
            .collect();
        let (min, max) = (
            cs.iter().min().copied().unwrap_or(0),
            cs.iter().max().copied().unwrap_or(0),
        );
        let mean = cs.iter().sum::<usize>() as f64 / cs.len().max(1) as f64;
        lines.push(format!("{name}: coordination {min}–{max}, mean {mean:.2}"));
    }
    lines
}

/// A copy of `crystal` with an atom of `species` at the midpoint of every bond (O between Si
/// in a silicate framework, say).
pub fn bridge(crystal: &Crystal, bonds: &[Bond], species: &str) -> Crystal {
    let mut out = crystal.clone();
    for b in bonds {
        let (fi, fj) = (crystal.sites[b.i].frac, crystal.sites[b.j].frac);
        out.push(species, [0, 1, 2].map(|a| 0.5 * (fi[a] + fj[a] + b.shift[a] as f64)));
    }
    out.sort();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bcc(n: usize) -> Crystal {
        // A BCC lattice written as an n×n×n supercell basis, so the bins are exercised.
        let a = 2.87;
        let mut c = Crystal::orthorhombic([a * n as f64; 3]);
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let f = [i, j, k].map(|x| x as f64 / n as f64);
                    c.push("Fe", f);
                    c.push("Fe", f.map(|x| x + 0.5 / n as f64));
                }
            }
        }
        c
    }

    #[test]
    fn bcc_has_eight_nearest_and_six_next_neighbours() {
        for n in [1, 2, 5] {
            let c = bcc(n);
            let near = neighbours(&c, 2.6);
            assert_eq!(near.len(), 8 * c.sites.len() / 2, "n = {n}");
            assert!(coordination(&c, &near).iter().all(|&k| k == 8));
            let second = neighbours(&c, 3.0);
            assert!(coordination(&c, &second).iter().all(|&k| k == 14), "n = {n}");
            assert!(near.iter().all(|b| (b.length - 2.87 * 3f64.sqrt() / 2.0).abs() < 1e-9));
        }
    }

    #[test]
    fn a_bond_cap_stops_the_search() {
        let c = bcc(2);
        assert_eq!(neighbours_at_most(&c, 2.6, 64).unwrap().len(), 64);
        let e = neighbours_at_most(&c, 2.6, 63).unwrap_err();
        assert_eq!(e, BondsError::TooMany { cutoff: 2.6, max: 63 });
        assert!(e.to_string().contains("--max-memory"), "{e}");
        // A cutoff of a kilometre stops after the cap, not after 10²⁷ bonds.
        assert!(neighbours_at_most(&c, 1e13, 1000).is_err());
    }

    #[test]
    fn bridging_atoms_sit_at_midpoints() {
        let c = bcc(1);
        let bonds = neighbours(&c, 2.6);
        let b = bridge(&c, &bonds, "O");
        assert_eq!(b.sites.len(), 2 + 8);
        let o: Vec<_> = b.sites.iter().filter(|s| b.kinds[s.kind] == "O").collect();
        assert!(
            o.iter().all(|s| s.frac.iter().all(|&f| f == 0.25 || f == 0.75)),
            "{o:?}"
        );
    }
}
