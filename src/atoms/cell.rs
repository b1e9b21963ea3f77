//! A crystal's cell is the period of its sites, not the common period of the functions that
//! placed them: the zero set of X2 (the planes x, y, z ∈ ℤ) repeats every cell although X2
//! repeats every two. [`reduce`] finds, along each cell vector, the shortest fraction of it
//! that maps the site set (with species) onto itself, and cuts the cell down to it.
//!
//! The reduction is along the cell vectors only, so the cell keeps its orientation, origin
//! and shape: a cubic crystal keeps a cubic (conventional) cell, with any centring
//! translations (I, F, C, …) left inside it, rather than becoming a primitive rhombohedral
//! cell. [`Reduction::translations`] counts those centring translations, so a report can say
//! how many sites a primitive cell would hold.

use super::crystal::{tidy, wrap, Crystal, Site};

/// The tightest tolerance [`site_tolerance`] gives: two sites closer than this per axis, in
/// fractions of the cell being reduced, are always one site.
pub const SAME_SITE: f64 = 1e-6;

/// How close (per axis, in fractions of the searched cell of `period` model cells) two sites
/// of a search on `res` samples per model cell must be to be one site: a quarter of a
/// voxel, well above the accuracy of a sampled focus (a parabola through its neighbours) or
/// of a modulation cut, and half the distance below which the search merges its sites.
/// A tolerance tighter than the search's accuracy would make the cell depend on --res.
pub fn site_tolerance(res: u32, period: [u32; 3]) -> f64 {
    let cells = period.iter().copied().max().unwrap_or(1).max(1) as f64;
    (0.25 / (res.max(1) as f64 * cells)).max(SAME_SITE)
}

/// Bases larger than this are not searched for centring translations (the search is
/// quadratic in the sites); [`Reduction::translations`] is then `None`.
pub const MAX_CENTRING_SITES: usize = 20_000;

/// How a cell was cut down to the period of its sites.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reduction {
    /// Along each cell vector, how many periods of the sites the original cell held.
    pub divisions: [u32; 3],
    /// The translations within the reduced cell (the identity included) that map the sites
    /// onto themselves: 1 for a primitive cell, 2 for a body-centred one, 4 for a
    /// face-centred one; `None` for bases above [`MAX_CENTRING_SITES`].
    pub translations: Option<usize>,
}

impl Default for Reduction {
    /// No reduction: the cell was the period of its sites.
    fn default() -> Self {
        Reduction {
            divisions: [1; 3],
            translations: None,
        }
    }
}

impl Reduction {
    /// True when the cell was already the period of its sites.
    pub fn is_identity(&self) -> bool {
        self.divisions == [1, 1, 1]
    }
}

/// `crystal` in the smallest cell, cut along its own cell vectors, whose translations map its
/// sites (with species) onto themselves, sites within `tol` (per axis, in fractions of
/// `crystal`'s cell; see [`site_tolerance`]) being one; each site of the cut cell is the
/// average of the sites that map onto it. The basis is sorted. A crystal without sites
/// comes back unchanged.
pub fn reduce(crystal: &Crystal, tol: f64) -> (Crystal, Reduction) {
    let lookup = Lookup::new(crystal, tol);
    let mut divisions = [1u32; 3];
    if !crystal.sites.is_empty() {
        // A period of 1/m of the cell splits every species into m equal parts.
        let g = crystal
            .counts()
            .into_iter()
            .filter(|&n| n > 0)
            .fold(0usize, gcd)
            .min(u32::MAX as usize) as u32;
        for (a, d) in divisions.iter_mut().enumerate() {
            // If 1/m and 1/m' are periods, so is 1/lcm(m, m'): the largest m that works is it.
            *d = (1..=g)
                .rev()
                .filter(|m| g % m == 0)
                .find(|&m| {
                    let mut t = [0.0; 3];
                    t[a] = 1.0 / m as f64;
                    lookup.maps_onto_itself(t)
                })
                .unwrap_or(1);
        }
    }
    let mut out = Crystal {
        cell: [0, 1, 2].map(|a| crystal.cell[a].map(|x| x / divisions[a] as f64)),
        kinds: crystal.kinds.clone(),
        sites: Vec::with_capacity(crystal.sites.len()),
    };
    let tol = divisions.map(|d| tol * d as f64);
    let mut mapped: Vec<Site> = crystal
        .sites
        .iter()
        .map(|s| Site {
            kind: s.kind,
            frac: [0, 1, 2].map(|a| tidy(wrap(s.frac[a] * divisions[a] as f64))),
        })
        .collect();
    mapped.sort_by(|a, b| a.kind.cmp(&b.kind).then(a.frac[0].total_cmp(&b.frac[0])));
    // Sorted by kind and x, a site's duplicates are among the last kept ones within the
    // tolerance in x, or, near x = 1, among the first ones of its kind near x = 0.
    // Each kept site sums the (nearest-image) offsets of the sites that map onto it.
    let mut sums: Vec<([f64; 3], usize)> = Vec::new();
    let mut first_of_kind = 0;
    for s in mapped {
        if out.sites.last().is_some_and(|l| l.kind != s.kind) {
            first_of_kind = out.sites.len();
        }
        let kept = &out.sites[first_of_kind..];
        let back = kept
            .iter()
            .enumerate()
            .rev()
            .take_while(|(_, q)| s.frac[0] - q.frac[0] < tol[0])
            .find(|(_, q)| periodic_close(q.frac, s.frac, tol))
            .map(|(i, _)| i);
        let front = || {
            kept.iter()
                .enumerate()
                .take_while(|(_, q)| q.frac[0] < s.frac[0] + tol[0] - 1.0)
                .find(|(_, q)| periodic_close(q.frac, s.frac, tol))
                .map(|(i, _)| i)
        };
        let same = back.or_else(|| if s.frac[0] > 1.0 - tol[0] { front() } else { None });
        match same {
            Some(i) => {
                let q = out.sites[first_of_kind + i].frac;
                let sum = &mut sums[first_of_kind + i];
                for a in 0..3 {
                    let d = s.frac[a] - q[a];
                    sum.0[a] += d - d.round();
                }
                sum.1 += 1;
            }
            None => {
                out.sites.push(s);
                sums.push(([0.0; 3], 1));
            }
        }
    }
    for (site, (sum, n)) in out.sites.iter_mut().zip(&sums) {
        site.frac = [0, 1, 2].map(|a| tidy(wrap(site.frac[a] + sum[a] / *n as f64)));
    }
    let cells: usize = divisions.iter().map(|&d| d as usize).product();
    if out.sites.len() * cells != crystal.sites.len() {
        // Not a clean period after all (sites within the tolerance of two others): keep the cell.
        let mut same = crystal.clone();
        same.sort();
        return (same, Reduction::default());
    }
    out.sort();
    let translations = centring(&out, tol.iter().copied().fold(SAME_SITE, f64::max));
    (
        out,
        Reduction {
            divisions,
            translations,
        },
    )
}

/// The translations within the cell that map the sites of `c` onto themselves.
fn centring(c: &Crystal, tol: f64) -> Option<usize> {
    if c.sites.is_empty() || c.sites.len() > MAX_CENTRING_SITES {
        return None;
    }
    let lookup = Lookup::new(c, tol);
    let counts = c.counts();
    let rare = (0..c.kinds.len())
        .filter(|&k| counts[k] > 0)
        .min_by_key(|&k| counts[k])?;
    let of_kind: Vec<&Site> = c.sites.iter().filter(|s| s.kind == rare).collect();
    let s0 = of_kind[0].frac;
    Some(
        of_kind
            .iter()
            .filter(|s| lookup.maps_onto_itself([0, 1, 2].map(|a| s.frac[a] - s0[a])))
            .count(),
    )
}

/// The sites of a crystal, per kind, sorted by x for lookups within `tol`.
struct Lookup<'a> {
    crystal: &'a Crystal,
    by_kind: Vec<Vec<[f64; 3]>>,
    tol: f64,
}

impl<'a> Lookup<'a> {
    fn new(crystal: &'a Crystal, tol: f64) -> Self {
        let mut by_kind = vec![Vec::new(); crystal.kinds.len()];
        for s in &crystal.sites {
            by_kind[s.kind].push(s.frac.map(wrap));
        }
        for v in &mut by_kind {
            v.sort_by(|a, b| a[0].total_cmp(&b[0]));
        }
        Lookup { crystal, by_kind, tol }
    }

    /// Whether a site of `kind` lies within the tolerance of `p` (periodically).
    fn has(&self, kind: usize, p: [f64; 3]) -> bool {
        let v = &self.by_kind[kind];
        let p = p.map(wrap);
        let t = self.tol;
        let tol = [t; 3];
        let scan = |lo: f64, hi: f64| {
            let start = v.partition_point(|q| q[0] < lo);
            v[start..]
                .iter()
                .take_while(|q| q[0] <= hi)
                .any(|q| periodic_close(*q, p, tol))
        };
        scan(p[0] - t, p[0] + t)
            || (p[0] < t && scan(1.0 + p[0] - t, 1.0))
            || (p[0] > 1.0 - t && scan(0.0, p[0] + t - 1.0))
    }

    /// Whether translating every site by `t` (fractions of the cell) lands on a site of the
    /// same kind.
    fn maps_onto_itself(&self, t: [f64; 3]) -> bool {
        self.crystal
            .sites
            .iter()
            .all(|s| self.has(s.kind, [0, 1, 2].map(|a| s.frac[a] + t[a])))
    }
}

/// Whether `a` and `b` (cell fractions) are within `tol` of each other along every axis,
/// periodically.
pub(crate) fn periodic_close(a: [f64; 3], b: [f64; 3], tol: [f64; 3]) -> bool {
    (0..3).all(|i| {
        let d = (a[i] - b[i]).rem_euclid(1.0);
        d.min(1.0 - d) < tol[i]
    })
}

/// The greatest common divisor.
pub(crate) fn gcd(mut x: usize, mut y: usize) -> usize {
    while y != 0 {
        (x, y) = (y, x % y);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atoms::Supercell;

    /// A small deterministic generator (SplitMix64), so the tests need no seed crate.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The crystal `reps` repeated, as one crystal in the big cell.
    fn repeated(c: &Crystal, reps: [u32; 3]) -> Crystal {
        let s = Supercell::new(c, reps);
        let mut big = Crystal {
            cell: s.cell(),
            kinds: c.kinds.clone(),
            sites: Vec::new(),
        };
        for n in 0..s.len() {
            let a = s.atom(n);
            big.push(&c.kinds[a.kind], a.frac);
        }
        big
    }

    #[test]
    fn a_repeated_random_basis_reduces_back_to_the_basis() {
        let mut rng = Rng(7);
        for trial in 0..40 {
            // A random (not orthogonal) cell and a random basis of one to six sites of up to
            // three species: random sites have no translational symmetry of their own.
            let cell = [0, 1, 2].map(|a| [0, 1, 2].map(|b| if a == b { 3.0 + 5.0 * rng.next() } else { rng.next() }));
            let mut basis = Crystal {
                cell,
                kinds: Vec::new(),
                sites: Vec::new(),
            };
            let sites = 1 + trial % 6;
            for i in 0..sites {
                let f = [rng.next(), rng.next(), rng.next()];
                basis.push(["Si", "O", "Na"][i % 3], f);
            }
            basis.sort();
            let reps = [
                1 + trial as u32 % 3,
                1 + (trial as u32 / 3) % 4,
                1 + (trial as u32 / 12) % 2,
            ];
            let (back, r) = reduce(&repeated(&basis, reps), SAME_SITE);
            assert_eq!(r.divisions, reps, "trial {trial}");
            assert_eq!(r.translations, Some(1), "trial {trial}");
            assert_eq!(back.sites.len(), basis.sites.len(), "trial {trial}");
            for a in 0..3 {
                for b in 0..3 {
                    assert!((back.cell[a][b] - basis.cell[a][b]).abs() < 1e-12, "trial {trial}");
                }
            }
            for (x, y) in back.sites.iter().zip(&basis.sites) {
                assert_eq!(x.kind, y.kind, "trial {trial}");
                assert!(
                    periodic_close(x.frac, y.frac, [1e-7; 3]),
                    "trial {trial}: {x:?} vs {y:?}"
                );
            }
        }
    }

    #[test]
    fn sites_as_accurate_as_a_search_reduce_and_are_averaged() {
        // A basis repeated 2×2×1 with each copy off by up to a tenth of a voxel of a --res 32
        // search (what a sampled focus's parabola gives): one period, each site the mean.
        let mut basis = Crystal::orthorhombic([2.0; 3]);
        basis.push("Si", [0.1, 0.2, 0.3]);
        basis.push("O", [0.6, 0.7, 0.8]);
        let mut big = repeated(&basis, [2, 2, 1]);
        let mut rng = Rng(3);
        for s in &mut big.sites {
            for f in &mut s.frac {
                *f += (rng.next() - 0.5) * 0.2 / 64.0;
            }
        }
        let tol = site_tolerance(32, [1, 1, 1]);
        let (c, r) = reduce(&big, tol);
        assert_eq!(r.divisions, [2, 2, 1]);
        assert_eq!(c.sites.len(), 2);
        // The mean of the four copies, in the reduced cell's fractions.
        for site in &c.sites {
            let want = basis.sites.iter().find(|b| b.kind == site.kind).unwrap().frac;
            assert!(periodic_close(site.frac, want, [0.1 / 32.0; 3]), "{site:?} vs {want:?}");
        }
        let copies: Vec<_> = big.sites.iter().filter(|s| s.kind == 0).collect();
        let mean_x = copies.iter().map(|s| (s.frac[0] * 2.0).rem_euclid(1.0)).sum::<f64>() / 4.0;
        let si = c.sites.iter().find(|s| s.kind == 0).unwrap();
        assert!((si.frac[0] - mean_x).abs() < 1e-12, "{} vs {mean_x}", si.frac[0]);
        // The exact tolerance keeps the inexact copies apart: the cell stays.
        assert!(reduce(&big, SAME_SITE).1.is_identity());
    }

    #[test]
    fn body_centring_stays_inside_a_cubic_cell() {
        let mut bcc = Crystal::orthorhombic([2.87; 3]);
        bcc.push("Fe", [0.0; 3]);
        bcc.push("Fe", [0.5; 3]);
        let (c, r) = reduce(&repeated(&bcc, [2, 3, 1]), SAME_SITE);
        assert_eq!(r.divisions, [2, 3, 1]);
        assert_eq!(r.translations, Some(2));
        assert_eq!(c.sites.len(), 2);
        assert_eq!(c.lengths_angles().1, [90.0; 3]);
    }

    #[test]
    fn species_break_a_translation() {
        // Two halves with the same positions but different species: no period of ½ along x.
        let mut c = Crystal::orthorhombic([4.0, 2.0, 2.0]);
        c.push("Cs", [0.1, 0.0, 0.0]);
        c.push("Cl", [0.6, 0.0, 0.0]);
        let (same, r) = reduce(&c, SAME_SITE);
        assert!(r.is_identity());
        assert_eq!(same.sites.len(), 2);
        c.push("Cl", [0.1, 0.5, 0.5]);
        c.push("Cs", [0.6, 0.5, 0.5]);
        assert_eq!(reduce(&c, SAME_SITE).1.divisions, [1, 1, 1]);
    }

    #[test]
    fn an_empty_crystal_is_left_alone() {
        let c = Crystal::orthorhombic([1.0; 3]);
        assert_eq!(
            reduce(&c, SAME_SITE),
            (
                c,
                Reduction {
                    divisions: [1; 3],
                    translations: None
                }
            )
        );
    }
}
