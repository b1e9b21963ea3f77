//! Crystals: a cell and its sites ([`Crystal`]), replicated into supercells ([`Supercell`],
//! each atom computed from its index), the streams of atoms a backend hands to the writers
//! ([`AtomBatches`], [`AtomRanges`]) and the space group ([`symmetry`]). Plain data below
//! every stage: what the searches make, the backends replicate and the writers read.

//! A supercell's atoms are generated on demand, so that millions never sit in memory.

pub mod symmetry;

/// A periodic crystal: cell vectors, species and a basis in fractional coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Crystal {
    /// Rows are the cell vectors a, b, c, in Å.
    pub cell: [[f64; 3]; 3],
    /// The distinct element symbols, in order of first appearance.
    pub kinds: Vec<String>,
    /// The basis: each site's kind (index into `kinds`) and fractional position in [0, 1).
    pub sites: Vec<Site>,
}

/// One site of a basis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Site {
    /// Index of its species in [`Crystal::kinds`].
    pub kind: usize,
    /// Fractional position in the cell, in [0, 1).
    pub frac: [f64; 3],
}

impl Crystal {
    /// An orthorhombic crystal with cell lengths `lengths` (Å).
    pub fn orthorhombic(lengths: [f64; 3]) -> Self {
        let mut cell = [[0.0; 3]; 3];
        for a in 0..3 {
            cell[a][a] = lengths[a];
        }
        Crystal {
            cell,
            kinds: Vec::new(),
            sites: Vec::new(),
        }
    }

    /// Adds a site of element `symbol` at fractional `frac` (wrapped into [0, 1)).
    pub fn push(&mut self, symbol: &str, frac: [f64; 3]) {
        let kind = self.kinds.iter().position(|k| k == symbol).unwrap_or_else(|| {
            self.kinds.push(symbol.to_string());
            self.kinds.len() - 1
        });
        self.sites.push(Site {
            kind,
            frac: frac.map(wrap),
        });
    }

    /// Sorts the basis by kind, then by position, so output is the same on every run.
    pub fn sort(&mut self) {
        self.sites.sort_by(|a, b| {
            a.kind
                .cmp(&b.kind)
                .then(a.frac.partial_cmp(&b.frac).unwrap_or(std::cmp::Ordering::Equal))
        });
    }

    /// Cartesian position (Å) of fractional `f`.
    #[inline]
    pub fn to_cartesian(&self, f: [f64; 3]) -> [f64; 3] {
        let c = &self.cell;
        [0, 1, 2].map(|x| f[0] * c[0][x] + f[1] * c[1][x] + f[2] * c[2][x])
    }

    /// The number of sites of each kind.
    pub fn counts(&self) -> Vec<usize> {
        let mut n = vec![0; self.kinds.len()];
        for s in &self.sites {
            n[s.kind] += 1;
        }
        n
    }

    /// The cell's lengths a, b, c (Å) and angles α, β, γ (degrees).
    pub fn lengths_angles(&self) -> ([f64; 3], [f64; 3]) {
        let c = &self.cell;
        let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        let len = [0, 1, 2].map(|i| dot(c[i], c[i]).sqrt());
        let angle = |i: usize, j: usize| {
            (dot(c[i], c[j]) / (len[i] * len[j]))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        };
        (len, [angle(1, 2), angle(0, 2), angle(0, 1)])
    }
}

/// x mod 1 in [0, 1), with values a rounding error below 1 taken to 0.
pub fn wrap(x: f64) -> f64 {
    let w = x - x.floor();
    if w >= 1.0 - 1e-12 {
        0.0
    } else {
        w
    }
}

/// `x` wrapped into [0, 1), and snapped to the nearest multiple of 10⁻⁶ when within 5·10⁻⁸ of
/// it: refined sites converge only to about √ε where surfaces touch, and a site a hair off ¼
/// should print, sort and compare as ¼ on every grid.
pub fn tidy(x: f64) -> f64 {
    let snapped = (x * 1e6).round() / 1e6;
    wrap(if (snapped - x).abs() < 5e-8 { snapped } else { x })
}

/// A crystal repeated n1 × n2 × n3 times. Atoms are listed grouped by kind (as POSCAR needs),
/// then by cell in C order, then by site: atom `n` is computed from `n` alone, so writers can
/// format ranges of atoms in parallel and in order.
#[derive(Clone, Debug)]
pub struct Supercell<'a> {
    /// The crystal replicated.
    pub crystal: &'a Crystal,
    /// Copies of its cell along each lattice vector.
    pub reps: [u32; 3],
    /// Per kind: the sites of that kind, in basis order.
    by_kind: Vec<Vec<[f64; 3]>>,
    /// Per kind: the index of its first atom.
    starts: Vec<u64>,
}

/// One atom of a supercell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Atom {
    /// Index of its species in [`Crystal::kinds`].
    pub kind: usize,
    /// Fractional position within the supercell, in [0, 1).
    pub frac: [f64; 3],
    /// Cartesian position, Å.
    pub pos: [f64; 3],
}

impl<'a> Supercell<'a> {
    /// `crystal` repeated `reps` times along its cell vectors.
    pub fn new(crystal: &'a Crystal, reps: [u32; 3]) -> Self {
        let mut by_kind = vec![Vec::new(); crystal.kinds.len()];
        for s in &crystal.sites {
            by_kind[s.kind].push(s.frac);
        }
        let cells: u64 = reps.iter().map(|&r| r as u64).product();
        let mut starts = Vec::with_capacity(by_kind.len());
        let mut n = 0;
        for k in &by_kind {
            starts.push(n);
            n += k.len() as u64 * cells;
        }
        Supercell {
            crystal,
            reps,
            by_kind,
            starts,
        }
    }

    /// Number of atoms.
    pub fn len(&self) -> u64 {
        self.crystal.sites.len() as u64 * self.reps.iter().map(|&r| r as u64).product::<u64>()
    }

    /// True when there are no atoms.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Atoms of each kind.
    pub fn counts(&self) -> Vec<u64> {
        let cells: u64 = self.reps.iter().map(|&r| r as u64).product();
        self.by_kind.iter().map(|k| k.len() as u64 * cells).collect()
    }

    /// The supercell's cell vectors (rows), Å.
    pub fn cell(&self) -> [[f64; 3]; 3] {
        let c = &self.crystal.cell;
        [0, 1, 2].map(|i| c[i].map(|x| x * self.reps[i] as f64))
    }

    /// The fractional positions of the sites of `kind`, in basis order (empty for an unknown
    /// kind).
    pub fn sites_of(&self, kind: usize) -> &[[f64; 3]] {
        self.by_kind.get(kind).map_or(&[], Vec::as_slice)
    }

    /// The index of the first atom of `kind` (atoms are grouped by kind; `len()` past the
    /// last kind).
    pub fn first_of(&self, kind: usize) -> u64 {
        self.starts.get(kind).copied().unwrap_or_else(|| self.len())
    }

    /// Atom `n` (0-based, `n < len()`).
    #[inline]
    pub fn atom(&self, n: u64) -> Atom {
        let kind = self.starts.partition_point(|&s| s <= n) - 1;
        let sites = &self.by_kind[kind];
        let local = n - self.starts[kind];
        let (cell, site) = (local / sites.len() as u64, (local % sites.len() as u64) as usize);
        let [_, r1, r2] = self.reps.map(u64::from);
        let idx = [cell / (r1 * r2), cell / r2 % r1, cell % r2];
        let f = sites[site];
        let cf = [0, 1, 2].map(|a| f[a] + idx[a] as f64);
        let frac = [0, 1, 2].map(|a| cf[a] / self.reps[a] as f64);
        Atom {
            kind,
            frac,
            pos: self.crystal.to_cartesian(cf),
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

/// Atoms computed elsewhere (on a device) for any range of a supercell's indices: the writer
/// of a part ([`crate::atoms::parts`]) asks for the atoms of each kind in the part's cells.
pub trait AtomRanges {
    /// The atoms `atoms` of the supercell, in order, batch by batch.
    ///
    /// # Errors
    /// The source's failure, as an I/O error that carries it.
    fn range(&mut self, atoms: std::ops::Range<u64>) -> std::io::Result<Box<dyn AtomBatches + '_>>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn supercell_atoms_are_grouped_by_kind_and_cover_every_cell() {
        let mut c = Crystal::orthorhombic([2.0, 3.0, 4.0]);
        c.push("Cs", [0.0, 0.0, 0.0]);
        c.push("Cl", [0.5, 0.5, 0.5]);
        c.push("Cs", [0.25, 0.0, 1.0]);
        let s = Supercell::new(&c, [2, 3, 1]);
        assert_eq!(s.len(), 18);
        assert_eq!(s.counts(), vec![12, 6]);
        let atoms: Vec<Atom> = (0..s.len()).map(|n| s.atom(n)).collect();
        assert!(atoms[..12].iter().all(|a| a.kind == 0) && atoms[12..].iter().all(|a| a.kind == 1));
        assert_eq!(atoms[12].pos, [1.0, 1.5, 2.0]);
        assert_eq!(atoms[17].pos, [3.0, 7.5, 2.0]);
        assert_eq!(atoms[1].pos, [0.5, 0.0, 0.0], "the site at z = 1 wraps to 0");
        assert!(atoms.iter().all(|a| a.frac.iter().all(|&f| (0.0..1.0).contains(&f))));
        assert_eq!(s.cell()[1], [0.0, 9.0, 0.0]);
        let (l, ang) = c.lengths_angles();
        assert_eq!((l, ang), ([2.0, 3.0, 4.0], [90.0, 90.0, 90.0]));
    }
}
